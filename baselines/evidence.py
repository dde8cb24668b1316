"""Simulated detector evidence of one sequence: what every baseline reads (never the GT).

On disk each sequence is one ``.npz`` file (``DIR/<split>/evidence/<sequence>.npz``), written
uncompressed with fixed zip timestamps, so equal evidence gives equal bytes on every machine.
Members (``np.load`` reads them):

==================  ==============  =========================================================
member              dtype (shape)   meaning
==================  ==============  =========================================================
``format_version``  int64 ()        :data:`FORMAT_VERSION`
``sequence``        str ()          GT sequence name (file stem)
``image_size``      int64 (2,)      width, height in pixels
``image_ids``       int64 (F,)      the GT file's image ids, in frame order
``cand_frame``      int32 (C,)      frame index of each joint candidate (sorted ascending)
``cand_joint``      int8 (C,)       joint type, internal order of ``evaluator.joints``
``cand_xy``         float32 (C, 2)  pixel coordinates
``cand_score``      float32 (C,)    detector confidence in (0, 1]
``box_frame``       int32 (B,)      frame index of each person box (sorted ascending)
``box_xyxy``        float32 (B, 4)  x1, y1, x2, y2
``box_score``       float32 (B,)    in (0, 1]
``corr_count``      uint16 (C,)     correspondences starting at each candidate (``corr_a`` run
                                    lengths: the pairs are stored sorted by ``(a, b)``)
``corr_step``       int16 (E,)      ``corr_b - corr_a`` (int32 when a step does not fit)
``corr_value_q``    uint16 (E,)     ``round(corr_value * 65535)``
==================  ==============  =========================================================

In memory (:class:`Evidence`) indices are ``intp`` and reals ``float64``; the generator rounds its
values to the stored precision first (float32, and multiples of 1/65535 for the cue), so reading a
file gives back exactly what was generated.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluator.errors import InvalidInput, Report
from evaluator.joints import NUM_JOINTS

FORMAT_VERSION = 2
CUE_LEVELS = 65535  # corr_value is stored as round(value * CUE_LEVELS) in uint16
EXTENSION = ".npz"
MAX_CORRESPONDENCE_GAP = 3
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed member timestamps: same evidence, same bytes

# Members stored as they are: member -> (in-memory dtype, on-disk dtype, trailing shape).
_ARRAYS: dict[str, tuple[type, type, tuple[int, ...]]] = {
    "image_ids": (np.int64, np.int64, ()),
    "cand_frame": (np.intp, np.int32, ()),
    "cand_joint": (np.int8, np.int8, ()),
    "cand_xy": (np.float64, np.float32, (2,)),
    "cand_score": (np.float64, np.float32, ()),
    "box_frame": (np.intp, np.int32, ()),
    "box_xyxy": (np.float64, np.float32, (4,)),
    "box_score": (np.float64, np.float32, ()),
}
_CORR_MEMBERS = ("corr_count", "corr_step", "corr_value_q")


@dataclass(frozen=True, eq=False)
class Evidence:
    """One sequence's simulated detector output, all frames (labeled or not)."""

    sequence: str  # == the GT sequence name (file stem)
    image_size: tuple[int, int]  # (width, height) in pixels
    image_ids: np.ndarray  # (F,) int64, identical to the GT file's image ids, in frame order
    cand_frame: np.ndarray  # (C,) intp frame index 0..F-1 of each joint candidate
    cand_joint: np.ndarray  # (C,) int8 joint type, internal order of evaluator/joints.py (0..14)
    cand_xy: np.ndarray  # (C, 2) float64 pixel coordinates
    cand_score: np.ndarray  # (C,) float64 detector confidence in (0, 1]
    box_frame: np.ndarray  # (B,) intp frame index of each person box
    box_xyxy: np.ndarray  # (B, 4) float64 x1, y1, x2, y2
    box_score: np.ndarray  # (B,) float64 in (0, 1]
    corr_a: np.ndarray  # (E,) intp candidate index in an earlier frame
    corr_b: np.ndarray  # (E,) intp candidate index of the same joint type 1..3 frames later
    corr_value: np.ndarray  # (E,) float64 fraction of matched points between boxes around the two

    @property
    def num_frames(self) -> int:
        return int(self.image_ids.shape[0])

    def candidate_slices(self) -> np.ndarray:
        """(F + 1,) offsets: candidates of frame f are ``offsets[f]:offsets[f + 1]``."""
        return np.searchsorted(self.cand_frame, np.arange(self.num_frames + 1), side="left")


def evidence_path(benchmark_dir: str | Path, split: str, sequence: str) -> Path:
    return Path(benchmark_dir) / split / "evidence" / f"{sequence}{EXTENSION}"


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    # np.ascontiguousarray would turn 0-d members into 1-d ones.
    np.lib.format.write_array(buffer, np.array(array, order="C", copy=None), allow_pickle=False)
    return buffer.getvalue()


def quantise_cue(values: np.ndarray) -> np.ndarray:
    """Correspondence values rounded to the stored precision (multiples of 1 / CUE_LEVELS)."""
    return np.rint(np.clip(values, 0.0, 1.0) * CUE_LEVELS) / CUE_LEVELS


def _correspondence_members(evidence: Evidence) -> dict[str, np.ndarray]:
    """``corr_a`` as run lengths, ``corr_b`` as steps, the cue quantised; pairs sorted by (a, b)."""
    a = np.asarray(evidence.corr_a, dtype=np.int64)
    b = np.asarray(evidence.corr_b, dtype=np.int64)
    order = np.lexsort((b, a))
    a, b = a[order], b[order]
    value = np.asarray(evidence.corr_value, dtype=np.float64)[order]
    C = int(np.asarray(evidence.cand_frame).shape[0])
    if a.size and (a.min() < 0 or a.max() >= C):
        raise ValueError(f"{evidence.sequence}: corr_a holds indices outside [0, {C - 1}]; expected candidate indices")
    if value.size and not (np.all(value >= 0) and np.all(value <= 1)):
        raise ValueError(f"{evidence.sequence}: corr_value outside [0, 1]; expected cues in [0, 1]")
    counts = np.bincount(a, minlength=C)
    step = b - a
    small = step.size == 0 or (step.min() >= np.iinfo(np.int16).min and step.max() <= np.iinfo(np.int16).max)
    return {
        "corr_count": counts.astype(np.uint16 if counts.max(initial=0) <= np.iinfo(np.uint16).max else np.uint32),
        "corr_step": step.astype(np.int16 if small else np.int32),
        "corr_value_q": np.rint(value * CUE_LEVELS).astype(np.uint16),
    }


def write_evidence(evidence: Evidence, path: str | Path) -> None:
    """Write ``evidence`` as a deterministic ``.npz`` (fixed member order and timestamps).

    Correspondences are stored sorted by ``(corr_a, corr_b)``, which is how they read back.
    """
    members: dict[str, np.ndarray] = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "sequence": np.array(evidence.sequence),
        "image_size": np.array(evidence.image_size, dtype=np.int64),
    }
    for name, (_, disk_dtype, _) in _ARRAYS.items():
        members[name] = np.asarray(getattr(evidence, name)).astype(disk_dtype, copy=False)
    members.update(_correspondence_members(evidence))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, array in members.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, _npy_bytes(array))
    tmp.replace(path)


def _check(arrays: dict[str, np.ndarray], file: str, report: Report) -> bool:
    """Shapes and ranges; every problem goes into ``report``. False when shapes are wrong."""
    F = arrays["image_ids"].shape[0]
    lengths = {"cand": arrays["cand_frame"].shape[0], "box": arrays["box_frame"].shape[0]}
    for name, (_, _, tail) in _ARRAYS.items():
        a = arrays[name]
        prefix = name.split("_")[0]
        n = F if name == "image_ids" else lengths[prefix]
        if a.shape != (n, *tail):
            report.error(file, name, f"shape {a.shape}", f"shape {(n, *tail)} (one row per {prefix} entry)")
    if not report.ok:
        return False
    for name in ("cand_frame", "box_frame"):
        frames = arrays[name]
        if frames.size and (frames.min() < 0 or frames.max() >= F):
            report.error(file, name, f"values in [{frames.min()}, {frames.max()}]", f"frame indices in [0, {F - 1}]")
        if np.any(np.diff(frames) < 0):
            report.error(file, name, "frame indices out of order", "entries sorted by frame")
    joints = arrays["cand_joint"]
    if joints.size and (joints.min() < 0 or joints.max() >= NUM_JOINTS):
        report.error(file, "cand_joint", f"values in [{joints.min()}, {joints.max()}]", f"joint types in [0, {NUM_JOINTS - 1}]")
    for name in ("cand_score", "box_score"):
        s = arrays[name]
        if s.size and not (np.all(s > 0) and np.all(s <= 1)):
            report.error(file, name, f"values in [{np.nanmin(s)}, {np.nanmax(s)}]", "confidences in (0, 1]")
    for name in ("cand_xy", "box_xyxy"):
        if not np.all(np.isfinite(arrays[name])):
            report.error(file, name, "non-finite values", "finite numbers")
    return True


def _check_correspondences(stored: dict[str, np.ndarray], arrays: dict[str, np.ndarray], file: str, report: Report):
    """Decode corr_a, corr_b, corr_value from the stored members, or report why not."""
    counts, step, quantised = (stored[n] for n in _CORR_MEMBERS)
    C = arrays["cand_frame"].shape[0]
    before = len(report.errors)
    for name, array in zip(_CORR_MEMBERS, (counts, step, quantised)):
        if array.ndim != 1 or array.dtype.kind not in "iu":
            report.error(file, name, f"{array.dtype} array of shape {array.shape}", "a 1-d integer array")
    failed = lambda: len(report.errors) > before  # noqa: E731 - problems found in this function
    if failed():
        return None
    if counts.shape[0] != C:
        report.error(file, "corr_count", f"length {counts.shape[0]}", f"one count per candidate ({C})")
    if (counts < 0).any():
        report.error(file, "corr_count", "negative counts", "counts >= 0")
    E = int(counts.sum()) if not failed() else -1
    for name, array in (("corr_step", step), ("corr_value_q", quantised)):
        if not failed() and array.shape[0] != E:
            report.error(file, name, f"length {array.shape[0]}", f"sum(corr_count) = {E} entries")
    if not failed() and quantised.size and (quantised.min() < 0 or quantised.max() > CUE_LEVELS):
        report.error(file, "corr_value_q", f"values in [{quantised.min()}, {quantised.max()}]", f"values in [0, {CUE_LEVELS}]")
    if failed():
        return None
    a = np.repeat(np.arange(C, dtype=np.intp), counts.astype(np.intp))
    b = a + step.astype(np.intp)
    if b.size and (b.min() < 0 or b.max() >= C):
        report.error(file, "corr_step", f"targets in [{b.min()}, {b.max()}]", f"candidate indices in [0, {C - 1}]")
        return None
    if a.size:
        frames = arrays["cand_frame"]
        gap = frames[b] - frames[a]
        if gap.min() < 1 or gap.max() > MAX_CORRESPONDENCE_GAP:
            report.error(file, "corr_step", f"frame gaps in [{gap.min()}, {gap.max()}]", f"gaps of 1..{MAX_CORRESPONDENCE_GAP} frames")
        if np.any(arrays["cand_joint"][a] != arrays["cand_joint"][b]):
            report.error(file, "corr_step", "pairs of different joint types", "pairs of candidates of the same joint type")
    return a, b, quantised.astype(np.float64) / CUE_LEVELS


def read_evidence(path: str | Path) -> Evidence:
    """Read and check one evidence file; raises :class:`InvalidInput` naming every problem."""
    file = str(path)
    report = Report()
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        report.error(file, "", f"an unreadable file ({exc})", "an evidence .npz written by write_evidence")
        raise InvalidInput(report) from exc
    needed = ("format_version", "sequence", "image_size", *_ARRAYS, *_CORR_MEMBERS)
    for name in needed:
        if name not in stored:
            report.error(file, name, "no such member", f"members {list(needed)}")
    if report.ok and int(stored["format_version"]) != FORMAT_VERSION:
        report.error(file, "format_version", str(int(stored["format_version"])), f"version {FORMAT_VERSION}")
    if report.ok and stored["image_size"].shape != (2,):
        report.error(file, "image_size", f"shape {stored['image_size'].shape}", "(width, height)")
    report.raise_if_errors()
    arrays = {name: stored[name].astype(mem_dtype, copy=False) for name, (mem_dtype, _, _) in _ARRAYS.items()}
    corr = _check_correspondences(stored, arrays, file, report) if _check(arrays, file, report) else None
    report.raise_if_errors()
    corr_a, corr_b, corr_value = corr
    width, height = (int(v) for v in stored["image_size"])
    return Evidence(
        sequence=str(stored["sequence"]), image_size=(width, height),
        corr_a=corr_a, corr_b=corr_b, corr_value=corr_value, **arrays,
    )
