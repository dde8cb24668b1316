"""The 3D tasks (``body-3d``, ``hand-3d``): GT checks and evaluation, all done by the evaluator's 3D
readers and ``evaluate_body3d`` / ``evaluate_hand3d`` -- nothing is computed here.

The 3D evaluator has no mergeable per-sequence statistics (its merge is a concatenation of error
arrays inside one call), so these tasks are always evaluated as one task, never as a chord.

Upload validation, 2D and 3D, is ``upload_validation``.
"""

from __future__ import annotations

from pathlib import Path

from evaluator.errors import InvalidInput, Problem

from ..tasks import TASKS, is_3d  # noqa: F401 - is_3d is this module's public test of a task
from .errors import InvalidUpload


def _evaluate(task: str):
    return TASKS[task].entry("evaluator")


def _reader(task: str):
    # The readers' default ``require`` is exactly what the evaluator requires of GT.
    return TASKS[task].entry("reader")


def check_gt(task: str, gt_dir: Path) -> int:
    """Number of sequences of a 3D GT folder; InvalidUpload with every problem otherwise.

    Format problems come from the reader (once per file); GT-level rules (one skeleton for all
    body sequences, at least one person / hand) from the evaluator run on the GT against itself.
    """
    sequences, report = _reader(task)(gt_dir)
    if report.errors:
        raise InvalidUpload(f"{len(report.errors)} problem(s) in the GT", report.errors)
    try:
        _evaluate(task)(gt_dir, gt_dir, per_sequence=False)
    except InvalidInput as exc:
        raise InvalidUpload(f"{len(exc.report.errors)} problem(s) in the GT", exc.report.errors) from exc
    return len(sequences)


def _strip(text: str, folder: Path) -> str:
    """A problem's file names the uploaded member (``seq.json``), not where the server stored it."""
    for root in (str(folder.resolve()), str(folder)):
        text = text.replace(root + "/", "").replace(root, "upload")
    return text


def relative_problem(problem: Problem, folder: Path) -> Problem:
    return Problem(_strip(problem.file, folder), problem.path, problem.found, problem.expected, problem.severity)


def evaluate(task: str, gt_dir: Path, pred_dir: Path) -> dict:
    """What ``posetrack-eval pose3d|hand3d GT PRED`` computes on the same folders (per sequence
    included); only the warnings' file names are made relative to the upload."""
    result = _evaluate(task)(gt_dir, pred_dir, per_sequence=True)
    result["warnings"] = [_strip(w, pred_dir) for w in result.get("warnings", [])]
    return result


def joint_names(task: str, results: dict | None = None) -> tuple[str, ...]:
    """The joints of a 3D result: the skeleton's (body-3d; all skeletons' when ``results`` is not
    given) or the 21 hand keypoints."""
    from evaluator.pose3d.skeletons import SKELETONS

    if TASKS[task].joints:  # a fixed set (the 21 hand keypoints)
        return tuple(TASKS[task].entry("joints"))
    if results is not None and results.get("skeleton") in SKELETONS:
        return SKELETONS[results["skeleton"]].joint_names
    names: list[str] = []
    for skeleton in SKELETONS.values():
        names += [n for n in skeleton.joint_names if n not in names]
    return tuple(names)
