"""body-3d and hand-3d evaluation: files in, result dictionaries out (the server's 3D tasks).

Each sequence reduces to per-pose, per-joint error arrays (:class:`BodyErrors`,
:class:`HandErrors`); these merge by concatenation, and every reported number is a function of
the merged arrays, so per-sequence tables and the totals come from one code path.

Body (mm unless noted), for poses matched by (frame_id, track_id):
  ``mpjpe``               mean_n,j ||P - G||                       (camera coordinates)
  ``mpjpe_root_aligned``  the same after subtracting each pose's root (pelvis / hip midpoint)
  ``pa_mpjpe``            the same after similarity Procrustes of P onto G
  ``pck3d_150``           percent of root-aligned joint errors <= 150 mm
  ``auc3d_0_150``         normalised area under the root-aligned PCK curve on [0, 150] mm (fraction)
Hands, for hands matched by (frame_id, side), each under ``absolute`` and ``root_relative``
(keypoint 0 subtracted from GT and prediction): ``epe2d_mean``/``epe2d_median`` (px),
``epe3d_mean``/``epe3d_median`` (mm), ``auc2d_0_30`` (px) and ``auc3d_20_50`` (mm) (fractions).
Every metric is ``{"total": value over all joints of all poses, "<joint name>": value, ...}``;
the root joint is included (its root-relative error is 0 by construction, as in H3.6M protocol 1).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from evaluator.errors import Report

from .formats import BodySequence, HandSequence, read_body3d, read_hand3d
from .metrics import auc, joint_errors, pck, pck_curve, root_relative, similarity_procrustes
from .pairing import body_keys, hand_keys, pair_sequences
from .skeletons import HAND_KEYPOINT_NAMES, HAND_ROOT, NUM_HAND_KEYPOINTS, SKELETONS

PCK3D_BODY_THRESHOLD = 150.0
AUC3D_BODY_RANGE = (0.0, 150.0)
AUC2D_HAND_RANGE = (0.0, 30.0)
AUC3D_HAND_RANGE = (20.0, 50.0)
BODY_CURVE_THRESHOLDS = np.arange(0.0, 151.0, 5.0)
HAND_CURVE_2D_THRESHOLDS = np.arange(0.0, 31.0, 2.5)
HAND_CURVE_3D_THRESHOLDS = np.arange(20.0, 51.0, 2.5)


def _pair_single_files(gt: dict, pred: dict, gt_path, pred_path) -> dict:
    """One GT file against one prediction file pairs them whatever their names."""
    if Path(gt_path).is_file() and Path(pred_path).is_file() and len(gt) == 1 and len(pred) == 1:
        return {next(iter(gt)): next(iter(pred.values()))}
    return pred


def _unreadable(report: Report) -> frozenset[str]:
    """Sequence names (file stems) of prediction files that already have an error."""
    return frozenset(Path(p.file).stem for p in report.errors)


def _per_joint(values_total: float, values_joint: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    out = {"total": float(values_total)}
    out.update({name: float(v) for name, v in zip(names, values_joint)})
    return out


def _reduce(errors: np.ndarray, how) -> tuple[float, np.ndarray]:
    if errors.shape[0] == 0:
        return float("nan"), np.full(errors.shape[1], np.nan)
    return how(errors, None), how(errors, 0)


def _mean(e, axis):
    return np.mean(e, axis=axis)


def _median(e, axis):
    return np.median(e, axis=axis)


def _concat(items: list, cls):
    return cls(**{f.name: np.concatenate([getattr(i, f.name) for i in items]) for f in fields(cls)})


class _ErrorArrays:
    """Serialisation of per-sequence error arrays (for map/reduce evaluation across workers)."""

    __dataclass_fields__: ClassVar[dict[str, Any]]  # every subclass is a dataclass

    def to_bytes(self) -> bytes:
        buffer = io.BytesIO()
        np.savez(buffer, **{f.name: getattr(self, f.name) for f in fields(self)})
        return buffer.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes):
        with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
            return cls(**{f.name: arrays[f.name] for f in fields(cls)})


# ---- body ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BodyErrors(_ErrorArrays):
    """Per matched pose and joint (mm): absolute, root-aligned and Procrustes-aligned errors."""

    absolute: np.ndarray  # (N, J)
    root_aligned: np.ndarray  # (N, J)
    procrustes: np.ndarray  # (N, J)


def body_errors(gt: np.ndarray, pred: np.ndarray, root_weights: np.ndarray) -> BodyErrors:
    """Errors of predicted poses ``pred`` (N, J, 3) against ``gt`` (N, J, 3)."""
    return BodyErrors(
        absolute=joint_errors(gt, pred),
        root_aligned=joint_errors(root_relative(gt, root_weights), root_relative(pred, root_weights)),
        procrustes=joint_errors(gt, similarity_procrustes(pred, gt)),
    )


def merge_body_errors(items: list[BodyErrors]) -> BodyErrors:
    return _concat(items, BodyErrors)


def summarize_body(errors: BodyErrors, joint_names: tuple[str, ...]) -> dict:
    """The metric dictionary of merged body errors (see the module docstring)."""
    out: dict = {"num_poses": int(errors.absolute.shape[0])}
    for key, e in (("mpjpe", errors.absolute), ("mpjpe_root_aligned", errors.root_aligned), ("pa_mpjpe", errors.procrustes)):
        out[key] = _per_joint(*_reduce(e, _mean), joint_names)
    ra = errors.root_aligned
    out["pck3d_150"] = _per_joint(*_reduce(ra, lambda e, axis: pck(e, PCK3D_BODY_THRESHOLD, axis)), joint_names)
    out["auc3d_0_150"] = _per_joint(*_reduce(ra, lambda e, axis: auc(e, *AUC3D_BODY_RANGE, axis)), joint_names)
    out["pck3d_curve"] = {"thresholds": BODY_CURVE_THRESHOLDS.tolist(), "total": pck_curve(ra, BODY_CURVE_THRESHOLDS).tolist()}
    return out


def _skeleton_of(gt: dict[str, BodySequence], pred: dict[str, BodySequence], report: Report) -> str | None:
    names = sorted({s.skeleton for s in gt.values()})
    if len(names) > 1:
        report.error("GT", "skeleton", f"several skeletons {names}", "one skeleton for all GT sequences")
        return None
    skeleton = names[0] if names else None
    for name, p in pred.items():
        if name in gt and p.skeleton != skeleton:
            report.error(p.source, "skeleton", repr(p.skeleton), f"{skeleton!r} as in the GT")
    return skeleton


def _body_inputs(gt_path: str | Path, pred_path: str | Path, report: Report):
    """Read and pair body-3d GT and predictions, adding every problem to ``report`` (reading,
    skeleton, pairing together); returns (gt, pred, pairs, skeleton), pairs None when the GT is
    unreadable."""
    gt, gt_report = read_body3d(gt_path, require=("joints_3d",))
    pred, pred_report = read_body3d(pred_path, require=("joints_3d",))
    report.extend(gt_report.problems)
    report.extend(pred_report.problems)
    if gt_report.errors:
        return gt, pred, None, None  # nothing to pair against
    pred = _pair_single_files(gt, pred, gt_path, pred_path)
    skeleton = _skeleton_of(gt, pred, report)
    pairs = pair_sequences(gt, pred, body_keys, "person", str(pred_path), report, _unreadable(pred_report))
    if gt and not any(s.num_persons for s in gt.values()):
        report.error(str(gt_path), "frames", "no people", "at least one GT person")
    return gt, pred, pairs, skeleton


def validate_body3d(gt_path: str | Path, pred_path: str | Path) -> tuple[Report, int]:
    """Every problem of body-3d predictions against GT at once, no metrics computed; returns the
    report and the number of sequences that would be evaluated."""
    report = Report()
    _gt, _pred, pairs, _skeleton = _body_inputs(gt_path, pred_path, report)
    return report, len(pairs or {})


def evaluate_body3d(gt_path: str | Path, pred_path: str | Path, *, per_sequence: bool = True) -> dict:
    """Evaluate body-3d predictions against GT (files or folders); raises InvalidInput with every problem."""
    report = Report()
    gt, pred, pairs, skeleton = _body_inputs(gt_path, pred_path, report)
    report.raise_if_errors()
    sk = SKELETONS[skeleton]
    per_seq = {name: body_errors(gt[name].joints_3d, pred[name].joints_3d[rows], sk.root_weights) for name, rows in pairs.items()}
    result = {"task": "body-3d", "skeleton": skeleton, "num_sequences": len(per_seq)}
    result.update(summarize_body(merge_body_errors(list(per_seq.values())), sk.joint_names))
    if per_sequence:
        result["per_sequence"] = {name: summarize_body(e, sk.joint_names) for name, e in per_seq.items()}
    result["warnings"] = [str(p) for p in report.warnings]
    return result


# ---- hands -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class HandErrors(_ErrorArrays):
    """Per matched hand and keypoint: 2D (px) and 3D (mm) errors, absolute and root-relative."""

    absolute_2d: np.ndarray  # (N, 21)
    root_relative_2d: np.ndarray
    absolute_3d: np.ndarray
    root_relative_3d: np.ndarray


def hand_errors(gt: HandSequence, pred: HandSequence, rows: np.ndarray) -> HandErrors:
    """Errors of ``pred``'s hands ``rows`` (one per GT hand) against ``gt``."""
    root = np.zeros(NUM_HAND_KEYPOINTS)
    root[HAND_ROOT] = 1.0
    g2, p2 = gt.keypoints_2d, pred.keypoints_2d[rows]
    g3, p3 = gt.keypoints_3d, pred.keypoints_3d[rows]
    return HandErrors(
        absolute_2d=joint_errors(g2, p2),
        root_relative_2d=joint_errors(root_relative(g2, root), root_relative(p2, root)),
        absolute_3d=joint_errors(g3, p3),
        root_relative_3d=joint_errors(root_relative(g3, root), root_relative(p3, root)),
    )


def merge_hand_errors(items: list[HandErrors]) -> HandErrors:
    return _concat(items, HandErrors)


def summarize_hand(errors: HandErrors) -> dict:
    """The metric dictionary of merged hand errors (see the module docstring)."""
    names = HAND_KEYPOINT_NAMES
    protocols = {
        "absolute": (errors.absolute_2d, errors.absolute_3d),
        "root_relative": (errors.root_relative_2d, errors.root_relative_3d),
    }
    reducers = {
        "epe2d_mean": (0, _mean),
        "epe2d_median": (0, _median),
        "epe3d_mean": (1, _mean),
        "epe3d_median": (1, _median),
        "auc2d_0_30": (0, lambda e, axis: auc(e, *AUC2D_HAND_RANGE, axis)),
        "auc3d_20_50": (1, lambda e, axis: auc(e, *AUC3D_HAND_RANGE, axis)),
    }
    out: dict = {"num_hands": int(errors.absolute_2d.shape[0])}
    for key, (dim, how) in reducers.items():
        out[key] = {p: _per_joint(*_reduce(e[dim], how), names) for p, e in protocols.items()}
    out["pck2d_curve"] = {"thresholds": HAND_CURVE_2D_THRESHOLDS.tolist()}
    out["pck3d_curve"] = {"thresholds": HAND_CURVE_3D_THRESHOLDS.tolist()}
    for p, (e2, e3) in protocols.items():
        out["pck2d_curve"][p] = pck_curve(e2, HAND_CURVE_2D_THRESHOLDS).tolist()
        out["pck3d_curve"][p] = pck_curve(e3, HAND_CURVE_3D_THRESHOLDS).tolist()
    return out


def _hand_inputs(gt_path: str | Path, pred_path: str | Path, report: Report):
    """Read and pair hand-3d GT and predictions, adding every problem to ``report``; returns
    (gt, pred, pairs), pairs None when the GT is unreadable."""
    required = ("keypoints_2d", "keypoints_3d")
    gt, gt_report = read_hand3d(gt_path, require=required)
    pred, pred_report = read_hand3d(pred_path, require=required)
    report.extend(gt_report.problems)
    report.extend(pred_report.problems)
    if gt_report.errors:
        return gt, pred, None
    pred = _pair_single_files(gt, pred, gt_path, pred_path)
    pairs = pair_sequences(gt, pred, hand_keys, "hand", str(pred_path), report, _unreadable(pred_report))
    if gt and not any(s.num_hands for s in gt.values()):
        report.error(str(gt_path), "frames", "no hands", "at least one GT hand")
    return gt, pred, pairs


def validate_hand3d(gt_path: str | Path, pred_path: str | Path) -> tuple[Report, int]:
    """Every problem of hand-3d predictions against GT at once, no metrics computed; returns the
    report and the number of sequences that would be evaluated."""
    report = Report()
    _gt, _pred, pairs = _hand_inputs(gt_path, pred_path, report)
    return report, len(pairs or {})


def evaluate_hand3d(gt_path: str | Path, pred_path: str | Path, *, per_sequence: bool = True) -> dict:
    """Evaluate hand-3d predictions against GT (files or folders); raises InvalidInput with every problem."""
    report = Report()
    gt, pred, pairs = _hand_inputs(gt_path, pred_path, report)
    report.raise_if_errors()
    per_seq = {name: hand_errors(gt[name], pred[name], rows) for name, rows in pairs.items()}
    result = {"task": "hand-3d", "num_sequences": len(per_seq)}
    result.update(summarize_hand(merge_hand_errors(list(per_seq.values()))))
    if per_sequence:
        result["per_sequence"] = {name: summarize_hand(e) for name, e in per_seq.items()}
    result["warnings"] = [str(p) for p in report.warnings]
    return result
