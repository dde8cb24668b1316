"""``posetrack-eval pose3d GT PRED``: 3D body pose metrics (MPJPE, root-aligned, PA-MPJPE, PCK, AUC)."""

from __future__ import annotations

from pathlib import Path

from .output3d import gt_pred_command, run_evaluation, table

_COLUMNS = (
    ("MPJPE mm", "mpjpe"),
    ("root-al. mm", "mpjpe_root_aligned"),
    ("PA mm", "pa_mpjpe"),
    ("PCK150 %", "pck3d_150"),
    ("AUC0-150", "auc3d_0_150"),
)


def _render(result: dict) -> str:
    from evaluator.pose3d.skeletons import SKELETONS

    names = SKELETONS[result["skeleton"]].joint_names
    lines = [f"body-3d, skeleton {result['skeleton']}: {result['num_poses']} poses in {result['num_sequences']} sequence(s)"]
    lines.append(table([(label, result[key]) for label, key in _COLUMNS], names, digits=3))
    if "per_sequence" in result:
        lines.append("")
        lines.append("per sequence (total)".ljust(28) + "".join(label.rjust(13) for label, _ in _COLUMNS))
        for name, seq in result["per_sequence"].items():
            cells = "".join(f"{seq[key]['total']:13.3f}" for _, key in _COLUMNS)
            lines.append(name[:27].ljust(28) + cells)
    return "\n".join(lines)


@gt_pred_command("pose3d")
def pose3d_command(gt: Path, pred: Path, output_json: Path | None, per_sequence: bool) -> None:
    """Evaluate body-3d predictions PRED against ground truth GT (a .json file or a folder).

    Exit codes: 0 success, 2 invalid input (every problem printed), 1 internal error.
    """
    from evaluator.pose3d.evaluate import evaluate_body3d

    run_evaluation(lambda: evaluate_body3d(gt, pred, per_sequence=per_sequence), output_json, _render)
