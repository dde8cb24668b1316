"""``posetrack-eval hand3d GT PRED``: hand keypoint metrics (EPE 2D/3D, AUC), absolute and root-relative."""

from __future__ import annotations

from pathlib import Path

from .output3d import gt_pred_command, run_evaluation, table

_METRICS = (
    ("EPE2D px", "epe2d_mean"),
    ("med2D px", "epe2d_median"),
    ("EPE3D mm", "epe3d_mean"),
    ("med3D mm", "epe3d_median"),
    ("AUC2D 0-30", "auc2d_0_30"),
    ("AUC3D 20-50", "auc3d_20_50"),
)
_PROTOCOLS = ("absolute", "root_relative")
_SHORT = {"absolute": "abs", "root_relative": "rel"}


def _render(result: dict) -> str:
    from evaluator.pose3d.skeletons import HAND_KEYPOINT_NAMES

    lines = [f"hand-3d: {result['num_hands']} hands in {result['num_sequences']} sequence(s)"]
    for protocol in _PROTOCOLS:
        lines.append(f"\n{protocol.replace('_', '-')}")
        lines.append(table([(label, result[key][protocol]) for label, key in _METRICS], HAND_KEYPOINT_NAMES, digits=3))
    if "per_sequence" in result:
        lines.append("")
        header = "per sequence (total)".ljust(28)
        header += "".join(f"{label} {_SHORT[p]}".rjust(18) for p in _PROTOCOLS for label, _ in _METRICS[::2])
        lines.append(header)
        for name, seq in result["per_sequence"].items():
            cells = "".join(f"{seq[key][p]['total']:18.3f}" for p in _PROTOCOLS for _, key in _METRICS[::2])
            lines.append(name[:27].ljust(28) + cells)
    return "\n".join(lines)


@gt_pred_command("hand3d")
def hand3d_command(gt: Path, pred: Path, output_json: Path | None, per_sequence: bool) -> None:
    """Evaluate hand-3d predictions PRED against ground truth GT (a .json file or a folder).

    Exit codes: 0 success, 2 invalid input (every problem printed), 1 internal error.
    """
    from evaluator.pose3d.evaluate import evaluate_hand3d

    run_evaluation(lambda: evaluate_hand3d(gt, pred, per_sequence=per_sequence), output_json, _render)
