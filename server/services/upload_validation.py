"""Upload validation, 2D and 3D: an unpacked upload checked against the current GT, every problem
reported at once (422), nothing evaluated. The API process (``submissions``), the validation pool
(``validation_pool``) and ``posetrack-submit validate`` (``server.client.offline``) all call
:func:`validate`, so an upload passes or fails the same checks wherever it is validated.

2D: the evaluator's reader (``load_collection``, exact types) and ``validate_submission``. 3D: the
evaluator's ``validate_body3d`` / ``validate_hand3d`` -- the same readers, pairing and skeleton
checks as its evaluation, so an upload it accepts is one the worker can evaluate. Problems name
the uploaded member (``000100.json``), never where the server stored it.
"""

from __future__ import annotations

import logging
from pathlib import Path

from evaluator.errors import InvalidInput, Problem

from ..tasks import TASKS, is_3d
from .errors import InvalidUpload
from .evaluation.cache import COLLECTIONS
from .tasks3d import relative_problem

log = logging.getLogger(__name__)


def validate(task: str, gt_dir: Path, files_dir: Path, protocol: str):
    """Validate in this process: ``(number of sequences, parsed 2D predictions or None)``;
    raises InvalidUpload with every problem."""
    if is_3d(task):
        return validate_3d(task, gt_dir, files_dir), None
    pred = validate_2d(gt_dir, files_dir, protocol, task)
    return len(pred), pred


def _relative_problems(problems: list[Problem], folder: Path) -> list[Problem]:
    """Problems name the uploaded member (``000100.json``), not where the server stored it."""
    prefix = str(folder.resolve())
    out = []
    for p in problems:
        file = p.file.removeprefix("./")
        for root in (prefix, str(folder)):
            if file.startswith(root):
                file = file[len(root):].lstrip("/\\") or "upload"
                break
        out.append(Problem(file, p.path, p.found, p.expected, p.severity))
    return out


def validate_2d(gt_dir: Path, files_dir: Path, protocol: str, task: str):
    """Parse the upload and check it against the GT; raises InvalidUpload with every error
    (reading and validation problems together)."""
    from evaluator.formats import load_collection
    from evaluator.validation import validate_submission

    try:
        pred, report = load_collection(files_dir, role="pred", exact_types=True)
        gt = COLLECTIONS.get(gt_dir, "gt")
        checked = validate_submission(gt, pred, protocol=protocol, tasks=(task,), pred_root=".", read_report=report)
    except InvalidInput:
        raise
    except Exception as exc:
        log.exception("reading upload %s failed", files_dir)
        raise InvalidUpload("the submission could not be read", [Problem(
            _unreadable_file(files_dir), "", f"content the reader cannot handle ({type(exc).__name__}: {exc})",
            "a PoseTrack JSON file per sequence with the documented field types")]) from exc
    problems = report.errors + checked.errors
    if problems:
        problems = _relative_problems(problems, files_dir)
        raise InvalidUpload(f"{len(problems)} validation error(s) in the submission", problems)
    return pred


def _unreadable_file(files_dir: Path) -> str:
    """The first member whose reading raises (one by one), for the error message."""
    from evaluator.formats import load_collection

    for path in sorted(files_dir.glob("*.json")):
        try:
            load_collection(path, role="pred")
        except Exception:  # noqa: BLE001
            return path.name
    return "upload"


def validate_3d(task: str, gt_dir: Path, files_dir: Path) -> int:
    """Check an unpacked 3D upload against the GT; returns its number of evaluated sequences.
    Raises InvalidUpload with every error at once (unreadable files, missing sequences and rows,
    skeleton mismatches: file, JSON path, found, expected)."""
    try:
        report, evaluated = TASKS[task].entry("validator")(gt_dir, files_dir)
    except Exception as exc:
        log.exception("reading 3D upload %s failed", files_dir)
        raise InvalidUpload("the submission could not be read", [Problem(
            "upload", "", f"content the reader cannot handle ({type(exc).__name__}: {exc})",
            TASKS[task].file_format)]) from exc
    if report.errors:
        problems = [relative_problem(p, files_dir) for p in report.errors]
        raise InvalidUpload(f"{len(problems)} validation error(s) in the submission", problems)
    return evaluated
