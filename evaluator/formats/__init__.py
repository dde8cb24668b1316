"""File formats at the edge: read PoseTrack 2017/2018/21 folders or merged files into Sequences.

``load_collection(path, role)`` accepts a folder of per-sequence ``*.json`` files or one file (a
single sequence, or a merged file holding several sequences, split by the image folder names).
The format of each file is detected from its content, or named (``format=``, the CLI's
``--format``): one of ``FORMATS``.
"""

from __future__ import annotations

import posixpath
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..errors import Report
from ..model import Collection, Sequence
from .jsonio import FAILED, dumps, gc_paused, read_json_scanned, write_atomic
from .posetrack17 import read_posetrack17, sequence_to_posetrack17
from .posetrack18 import read_posetrack18, sequence_to_posetrack18
from .posetrack21 import looks_like_posetrack21, read_posetrack21, sequence_to_posetrack21

__all__ = [
    "FORMATS",
    "detect_format",
    "load_collection",
    "read_sequence_document",
    "sequence_document",
    "sequence_files",
    "write_sequence",
]


# Input formats a caller may name; "auto" detects each file's format from its content.
FORMATS = ("auto", "posetrack18", "posetrack17", "posetrack21")


def detect_format(doc: Any) -> str | None:
    if isinstance(doc, dict):
        if "annolist" in doc:
            return "posetrack17"
        if "images" in doc or "annotations" in doc:
            return "posetrack21" if looks_like_posetrack21(doc) else "posetrack18"
    return None


def read_sequence_document(doc: Any, file: str, name: str, report: Report, *, role: str,
                           exact_types: bool = False, format: str = "auto") -> Sequence | None:
    """``exact_types``: also run the precise per-item checks on input the fast numeric path
    accepted (it reads a JSON ``true`` among numbers as 1.0). ``format``: "auto" (detected from
    the content) or the format every file must be read as (a PoseTrack 2018 file named
    ``posetrack21`` reads as PoseTrack21 without its extra fields, and the reverse drops them)."""
    if format not in FORMATS:
        raise ValueError(f"unknown format {format!r}; expected one of {list(FORMATS)}")
    detected = detect_format(doc)
    fmt = detected if format == "auto" else format
    if fmt == "posetrack17" and detected == "posetrack17":
        return read_posetrack17(doc, file, name, report, role=role)
    if fmt == "posetrack18" and detected in ("posetrack18", "posetrack21"):
        return read_posetrack18(doc, file, name, report, role=role, exact_types=exact_types)
    if fmt == "posetrack21" and detected in ("posetrack18", "posetrack21"):
        return read_posetrack21(doc, file, name, report, role=role, exact_types=exact_types)
    if format != "auto":
        report.error(file, "", describe_top(doc), f"a {_DESCRIPTION[format]} (--format {format})")
        return None
    report.error(
        file, "", describe_top(doc),
        "a PoseTrack 2018 object ('images', 'annotations', 'categories') or a PoseTrack 2017 object ('annolist')",
    )
    return None


_DESCRIPTION = {
    "posetrack18": "PoseTrack 2018 object ('images', 'annotations', 'categories')",
    "posetrack21": "PoseTrack21 object ('images', 'annotations', 'categories'; the 2018 layout)",
    "posetrack17": "PoseTrack 2017 object ('annolist')",
}


def describe_top(doc: Any) -> str:
    if isinstance(doc, dict):
        keys = sorted(doc)[:6]
        return f"an object with keys {keys}" if keys else "an empty object"
    from .jsonio import describe

    return describe(doc)


def sequence_files(folder: Path) -> list[Path]:
    """Per-sequence JSON files of a folder, in file-name order (the order every protocol uses)."""
    return sorted((p for p in folder.iterdir() if p.suffix == ".json" and p.is_file()), key=lambda p: p.name)


def _split_merged(doc: Any) -> dict[str, Any] | None:
    """A merged document as {sequence name: document}, or None when it holds one sequence."""
    fmt = detect_format(doc)
    if fmt in ("posetrack18", "posetrack21") and isinstance(doc.get("images"), list):
        folder_of = {}
        for image in doc["images"]:
            if isinstance(image, dict) and isinstance(image.get("file_name"), str):
                folder_of[image.get("id")] = posixpath.basename(posixpath.dirname(image["file_name"].replace("\\", "/")))
        names = sorted(set(folder_of.values()))
        if len(names) <= 1 or not all(names):
            return None
        parts: dict[str, Any] = {n: {**doc, "images": [], "annotations": []} for n in names}
        for image in doc["images"]:
            parts[folder_of[image.get("id")]]["images"].append(image)
        for ann in doc.get("annotations") or []:
            key = folder_of.get(ann.get("image_id")) if isinstance(ann, dict) else None
            if key is None:
                return None  # let the single-sequence reader report it precisely
            parts[key]["annotations"].append(ann)
        return parts
    if fmt == "posetrack17" and isinstance(doc.get("annolist"), list):
        parts = {}
        for frame in doc["annolist"]:
            try:
                image = frame["image"][0] if isinstance(frame["image"], list) else frame["image"]
                name = posixpath.basename(posixpath.dirname(image["name"].replace("\\", "/")))
            except (KeyError, TypeError, IndexError):
                return None
            parts.setdefault(name, {"annolist": []})["annolist"].append(frame)
        if len(parts) <= 1 or not all(parts):
            return None
        return dict(sorted(parts.items()))
    return None


def iter_documents(path: Path, report: Report, *, scan: bool = False) -> Iterator[tuple[str, str, Any, bool]]:
    """(file, sequence name, parsed document, may hold array booleans) for each sequence under
    ``path``; the last is always False unless ``scan``."""
    if path.is_dir():
        files = sequence_files(path)
        if not files:
            report.error(str(path), "", "a folder without *.json files", "one PoseTrack JSON file per sequence")
        for file in files:
            doc, suspicious = read_json_scanned(file, report, scan=scan)
            if doc is not FAILED:
                yield str(file), file.stem, doc, suspicious
    elif path.is_file():
        doc, suspicious = read_json_scanned(path, report, scan=scan)
        if doc is FAILED:
            return
        parts = _split_merged(doc)
        if parts is None:
            yield str(path), path.stem, doc, suspicious
        else:
            for name, part in parts.items():
                yield f"{path}#{name}", name, part, suspicious
    else:
        report.error(str(path), "", "no such file or folder", "a PoseTrack JSON file or a folder of them")


def load_collection(
    path: str | Path,
    role: str = "pred",
    *,
    progress: Callable[[Iterator], Iterator] | None = None,
    exact_types: bool = True,
    format: str = "auto",
) -> tuple[Collection, Report]:
    """Read every sequence under ``path``; problems are collected in the returned report.

    ``role`` is "gt" (stricter: head boxes, track ids and categories required) or "pred".
    Sequences that fail to read are left out of the collection and explained in the report.
    ``exact_types`` (on by default, evaluation included): a file whose text may hold a JSON
    ``true``/``false`` as an array element also gets the precise per-item checks, so a boolean
    keypoint is an error instead of the number 1 (a few memory-speed scans of the bytes per file;
    ``bench/eval_speed.py`` measures the reader with them).
    ``format``: one of ``FORMATS`` ("auto": each file's own, detected from its content).
    """
    if role not in ("gt", "pred"):
        raise ValueError(f"role must be 'gt' or 'pred', not {role!r}")
    if format not in FORMATS:
        raise ValueError(f"unknown format {format!r}; expected one of {list(FORMATS)}")
    report = Report()
    collection: Collection = {}
    documents = iter_documents(Path(path), report, scan=exact_types)
    if progress is not None:
        documents = progress(documents)
    with gc_paused():
        for file, name, doc, suspicious in documents:
            if name in collection:
                report.error(file, "", f"a second file for sequence {name!r}", "one file per sequence")
                continue
            seq = read_sequence_document(doc, file, name, report, role=role, exact_types=suspicious, format=format)
            if seq is not None:
                collection[name] = seq
    return dict(sorted(collection.items())), report


def sequence_document(seq: Sequence, format: str = "posetrack18") -> dict:
    if format == "posetrack18":
        return sequence_to_posetrack18(seq)
    if format == "posetrack17":
        return sequence_to_posetrack17(seq)
    if format == "posetrack21":
        return sequence_to_posetrack21(seq)
    raise ValueError(f"unknown format {format!r}; expected 'posetrack18', 'posetrack17' or 'posetrack21'")


def write_sequence(seq: Sequence, path: str | Path, format: str = "posetrack18") -> None:
    """Write one sequence file atomically (deterministic bytes for equal input)."""
    write_atomic(Path(path), dumps(sequence_document(seq, format)))
