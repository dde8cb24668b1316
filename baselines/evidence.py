"""Simulated detector evidence of one sequence: what every baseline reads (never the GT).

On disk each sequence is one ``.npz`` file (``DIR/<split>/evidence/<sequence>.npz``), written with
fixed zip timestamps so equal evidence gives equal bytes. Members (``np.load`` reads them):

==================  =========  ==============================================================
member              dtype      meaning
==================  =========  ==============================================================
``format_version``  int64 ()   :data:`FORMAT_VERSION`
``sequence``        str ()     GT sequence name (file stem)
``image_size``      int64 (2)  width, height in pixels
``image_ids``       int64 (F)  the GT file's image ids, in frame order
``cand_frame``      int32 (C)  frame index of each joint candidate (sorted ascending)
``cand_joint``      int8 (C)   joint type, internal order of ``evaluator.joints``
``cand_xy``         float32    (C, 2) pixel coordinates
``cand_score``      float32    (C,) detector confidence in (0, 1]
``box_frame``       int32 (B)  frame index of each person box (sorted ascending)
``box_xyxy``        float32    (B, 4) x1, y1, x2, y2
``box_score``       float32    (B,) in (0, 1]
``corr_a``          int32 (E)  candidate index in an earlier frame
``corr_b``          int32 (E)  candidate of the same joint type 1..3 frames later
``corr_value``      float32    (E,) dense-correspondence cue in [0, 1]
==================  =========  ==============================================================

In memory (:class:`Evidence`) indices are ``intp`` and reals ``float64``; the generator rounds its
values to float32 first, so reading a file gives back exactly what was written.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluator.errors import InvalidInput, Report
from evaluator.joints import NUM_JOINTS

FORMAT_VERSION = 1
EXTENSION = ".npz"
MAX_CORRESPONDENCE_GAP = 3
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed member timestamps: same evidence, same bytes

# member -> (in-memory dtype, on-disk dtype, trailing shape)
_ARRAYS: dict[str, tuple[type, type, tuple[int, ...]]] = {
    "image_ids": (np.int64, np.int64, ()),
    "cand_frame": (np.intp, np.int32, ()),
    "cand_joint": (np.int8, np.int8, ()),
    "cand_xy": (np.float64, np.float32, (2,)),
    "cand_score": (np.float64, np.float32, ()),
    "box_frame": (np.intp, np.int32, ()),
    "box_xyxy": (np.float64, np.float32, (4,)),
    "box_score": (np.float64, np.float32, ()),
    "corr_a": (np.intp, np.int32, ()),
    "corr_b": (np.intp, np.int32, ()),
    "corr_value": (np.float64, np.float32, ()),
}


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

    def box_slices(self) -> np.ndarray:
        """(F + 1,) offsets: boxes of frame f are ``offsets[f]:offsets[f + 1]``."""
        return np.searchsorted(self.box_frame, np.arange(self.num_frames + 1), side="left")


def evidence_path(benchmark_dir: str | Path, split: str, sequence: str) -> Path:
    return Path(benchmark_dir) / split / "evidence" / f"{sequence}{EXTENSION}"


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    # np.ascontiguousarray would turn 0-d members into 1-d ones.
    np.lib.format.write_array(buffer, np.array(array, order="C", copy=None), allow_pickle=False)
    return buffer.getvalue()


def write_evidence(evidence: Evidence, path: str | Path) -> None:
    """Write ``evidence`` as a deterministic ``.npz`` (fixed member order and timestamps)."""
    members: dict[str, np.ndarray] = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "sequence": np.array(evidence.sequence),
        "image_size": np.array(evidence.image_size, dtype=np.int64),
    }
    for name, (_, disk_dtype, _) in _ARRAYS.items():
        members[name] = np.asarray(getattr(evidence, name)).astype(disk_dtype, copy=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, array in members.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, _npy_bytes(array))
    tmp.replace(path)


def _check(arrays: dict[str, np.ndarray], file: str, report: Report) -> None:
    """Shapes, ranges and cross-references; every problem goes into ``report``."""
    F = arrays["image_ids"].shape[0]
    lengths = {"cand": arrays["cand_frame"].shape[0], "box": arrays["box_frame"].shape[0], "corr": arrays["corr_a"].shape[0]}
    for name, (_, _, tail) in _ARRAYS.items():
        a = arrays[name]
        prefix = name.split("_")[0]
        n = F if name == "image_ids" else lengths[prefix]
        if a.shape != (n, *tail):
            report.error(file, name, f"shape {a.shape}", f"shape {(n, *tail)} (one row per {prefix} entry)")
    if not report.ok:
        return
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
    for name in ("cand_xy", "box_xyxy", "corr_value"):
        if not np.all(np.isfinite(arrays[name])):
            report.error(file, name, "non-finite values", "finite numbers")
    v = arrays["corr_value"]
    if v.size and (v.min() < 0 or v.max() > 1):
        report.error(file, "corr_value", f"values in [{v.min()}, {v.max()}]", "values in [0, 1]")
    a, b, C = arrays["corr_a"], arrays["corr_b"], lengths["cand"]
    indices_ok = True
    for name, idx in (("corr_a", a), ("corr_b", b)):
        if idx.size and (idx.min() < 0 or idx.max() >= C):
            report.error(file, name, f"values in [{idx.min()}, {idx.max()}]", f"candidate indices in [0, {C - 1}]")
            indices_ok = False
    if indices_ok and a.size:
        gap = arrays["cand_frame"][b] - arrays["cand_frame"][a]
        if gap.min() < 1 or gap.max() > MAX_CORRESPONDENCE_GAP:
            report.error(file, "corr_b", f"frame gaps in [{gap.min()}, {gap.max()}]", f"gaps of 1..{MAX_CORRESPONDENCE_GAP} frames")
        if np.any(joints[a] != joints[b]):
            report.error(file, "corr_b", "pairs of different joint types", "pairs of candidates of the same joint type")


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
    needed = ("format_version", "sequence", "image_size", *_ARRAYS)
    for name in needed:
        if name not in stored:
            report.error(file, name, "no such member", f"members {list(needed)}")
    if report.ok and int(stored["format_version"]) != FORMAT_VERSION:
        report.error(file, "format_version", str(int(stored["format_version"])), f"version {FORMAT_VERSION}")
    if report.ok and stored["image_size"].shape != (2,):
        report.error(file, "image_size", f"shape {stored['image_size'].shape}", "(width, height)")
    report.raise_if_errors()
    arrays = {name: stored[name].astype(mem_dtype, copy=False) for name, (mem_dtype, _, _) in _ARRAYS.items()}
    _check(arrays, file, report)
    report.raise_if_errors()
    width, height = (int(v) for v in stored["image_size"])
    return Evidence(sequence=str(stored["sequence"]), image_size=(width, height), **arrays)
