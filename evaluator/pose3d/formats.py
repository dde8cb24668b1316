"""Readers and writers for the ``body-3d`` and ``hand-3d`` JSON formats (pairing GT and
predictions: ``pairing``).

body-3d (one file per sequence, GT and predictions alike)::

    {"skeleton": "h36m17" | "posetrack15", "camera": {"fx", "fy", "cx", "cy"},
     "frames": [{"frame_id": int, "people": [{"track_id": int,
                 "joints_3d": J x [X, Y, Z] (mm, camera), "joints_2d": J x [x, y] (px)}]}]}

hand-3d (one file per sequence)::

    {"frames": [{"frame_id": int, "camera": {"fx", "fy", "cx", "cy"},
                 "hands": [{"side": "left" | "right", "keypoints_2d": 21 x [x, y],
                            "keypoints_3d": 21 x [X, Y, Z], "keypoints_25d": 21 x [x, y, z_rel]}]}]}

A path is one ``.json`` file or a folder of them (sequence name = file stem, sorted by name).
Fields a reader is not asked to ``require`` may be omitted and become NaN. Every problem names
the file, the JSON path, what was found and what was expected, and all are collected together.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from evaluator.errors import Report

from .skeletons import NUM_HAND_KEYPOINTS, SKELETONS

CAMERA_KEYS = ("fx", "fy", "cx", "cy")
BODY_FIELDS = {"joints_3d": 3, "joints_2d": 2}
HAND_FIELDS = {"keypoints_2d": 2, "keypoints_3d": 3, "keypoints_25d": 3}
HAND_SIDES = ("left", "right")


@dataclass(frozen=True, eq=False)
class BodySequence:
    """A body-3d file: N persons over all frames, sorted as in the file."""

    name: str
    source: str
    skeleton: str
    camera: np.ndarray  # (4,) fx, fy, cx, cy
    frame_list: np.ndarray  # (F,) int64 frame ids in file order (frames without people kept)
    frame_ids: np.ndarray  # (N,) int64
    track_ids: np.ndarray  # (N,) int64
    joints_3d: np.ndarray  # (N, J, 3) mm, NaN where the file omits the field
    joints_2d: np.ndarray  # (N, J, 2) px, NaN where omitted

    @property
    def num_persons(self) -> int:
        return int(self.track_ids.shape[0])


@dataclass(frozen=True, eq=False)
class HandSequence:
    """A hand-3d file: N hands over all frames; the frame's camera is copied to each hand."""

    name: str
    source: str
    frame_list: np.ndarray  # (F,) int64
    frame_cameras: np.ndarray  # (F, 4) fx, fy, cx, cy
    frame_ids: np.ndarray  # (N,) int64
    sides: np.ndarray  # (N,) "left" / "right"
    cameras: np.ndarray  # (N, 4)
    keypoints_2d: np.ndarray  # (N, 21, 2) px
    keypoints_3d: np.ndarray  # (N, 21, 3) mm
    keypoints_25d: np.ndarray  # (N, 21, 3) x px, y px, z_rel (normalised)

    @property
    def num_hands(self) -> int:
        return int(self.frame_ids.shape[0])


# ---- shared parsing helpers ------------------------------------------------------------------
def json_files(path: str | Path, report: Report) -> list[Path]:
    """The ``.json`` files of ``path`` (a file or a folder), sorted by name."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix == ".json" and p.is_file())
        if not files:
            report.error(str(path), "", "a folder without .json files", "one .json file per sequence")
        return files
    if path.is_file():
        return [path]
    report.error(str(path), "", "no such file or folder", "a .json file or a folder of them")
    return []


def _load(file: Path, report: Report):
    try:
        return orjson.loads(file.read_bytes())
    except orjson.JSONDecodeError as exc:
        report.error(str(file), "", f"invalid JSON ({exc})", "a JSON document")
    except OSError as exc:
        report.error(str(file), "", f"unreadable file ({exc})", "a readable file")
    return None


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _points(value, n: int, dim: int, file: str, path: str, report: Report) -> np.ndarray | None:
    """``n`` x ``dim`` finite numbers, or None after recording why not."""
    expected = f"a list of {n} lists of {dim} finite numbers"
    if not isinstance(value, list):
        report.error(file, path, type(value).__name__, expected)
        return None
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        report.error(file, path, "non-numeric or ragged entries", expected)
        return None
    if array.shape != (n, dim):
        report.error(file, path, f"shape {array.shape}", expected)
        return None
    if not np.isfinite(array).all():
        bad = int(np.argwhere(~np.isfinite(array))[0, 0])
        report.error(file, f"{path}[{bad}]", "a non-finite value", expected)
        return None
    return array


def _camera(value, file: str, path: str, report: Report) -> np.ndarray | None:
    expected = 'an object {"fx", "fy", "cx", "cy"} of finite numbers with fx, fy > 0'
    if not isinstance(value, dict):
        report.error(file, path, type(value).__name__ if value is not None else "nothing", expected)
        return None
    out = np.empty(4)
    ok = True
    for i, key in enumerate(CAMERA_KEYS):
        v = value.get(key)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) or (i < 2 and v <= 0):
            report.error(file, f"{path}.{key}", repr(v), "a finite number" + (" > 0" if i < 2 else ""))
            ok = False
        else:
            out[i] = v
    return out if ok else None


def _frames(doc, file: str, report: Report) -> list:
    if not isinstance(doc, dict):
        report.error(file, "", type(doc).__name__, "a JSON object with a 'frames' list")
        return []
    frames = doc.get("frames")
    if not isinstance(frames, list):
        report.error(file, "frames", type(frames).__name__ if frames is not None else "nothing", "a list of frames")
        return []
    return frames


def _has_frame_id(frame: Any, file: str, path: str, report: Report) -> bool:
    """Whether ``frame`` is an object with an integer ``frame_id``; an error otherwise."""
    if isinstance(frame, dict) and _is_int(frame.get("frame_id")):
        return True
    found = frame.get("frame_id") if isinstance(frame, dict) else frame
    report.error(file, f"{path}.frame_id", repr(found), "an integer")
    return False


def _entries(frame: dict, key: str, file: str, path: str, report: Report) -> list | None:
    """The frame's list of people or hands (``key``); an error and None when it is not a list."""
    entries = frame.get(key)
    if isinstance(entries, list):
        return entries
    report.error(file, f"{path}.{key}", type(entries).__name__ if entries is not None else "nothing", f"a list of {key}")
    return None


def _fields(entry: dict, fields: dict[str, int], n: int, require: Iterable[str], file: str, path: str,
            report: Report) -> dict[str, np.ndarray] | None:
    out: dict[str, np.ndarray] = {}
    ok = True
    for key, dim in fields.items():
        if key not in entry:
            if key in require:
                report.error(file, f"{path}.{key}", "nothing", f"{n} x {dim} numbers (required here)")
                ok = False
            out[key] = np.full((n, dim), np.nan)
            continue
        array = _points(entry[key], n, dim, file, f"{path}.{key}", report)
        if array is None:
            ok = False
        else:
            out[key] = array
    return out if ok else None


def _stack(rows: list[np.ndarray], n: int, dim: int) -> np.ndarray:
    return np.stack(rows) if rows else np.empty((0, n, dim))


def _read_all(path: str | Path, require: tuple[str, ...], read_file) -> tuple[dict, Report]:
    """Every file under ``path`` read by ``read_file``; sequences by name and all problems."""
    report = Report()
    sequences: dict = {}
    for file in json_files(path, report):
        seq = read_file(file, require, report)
        if seq is not None:
            sequences[seq.name] = seq
    return sequences, report


# ---- body-3d ---------------------------------------------------------------------------------
def read_body3d(path: str | Path, *, require: Iterable[str] = ("joints_3d",)) -> tuple[dict[str, BodySequence], Report]:
    """Read every body-3d file under ``path``; returns sequences by name and all problems."""
    return _read_all(path, tuple(require), _read_body_file)


def _read_body_file(file: Path, require: tuple[str, ...], report: Report) -> BodySequence | None:
    name, doc = str(file), _load(file, report)
    if doc is None:
        return None
    before = len(report.errors)
    skeleton = doc.get("skeleton") if isinstance(doc, dict) else None
    if skeleton not in SKELETONS:
        report.error(name, "skeleton", repr(skeleton), f"one of {sorted(SKELETONS)}")
        num_joints = None
    else:
        num_joints = SKELETONS[skeleton].num_joints
    camera = _camera(doc.get("camera") if isinstance(doc, dict) else None, name, "camera", report)
    frame_list, frame_ids, track_ids = [], [], []
    rows: dict[str, list[np.ndarray]] = {k: [] for k in BODY_FIELDS}
    seen: dict[tuple[int, int], str] = {}
    for f, frame in enumerate(_frames(doc, name, report)):
        fpath = f"frames[{f}]"
        if not _has_frame_id(frame, name, fpath, report):
            continue
        frame_list.append(frame["frame_id"])
        people = _entries(frame, "people", name, fpath, report)
        if people is None:
            continue
        for p, person in enumerate(people):
            ppath = f"{fpath}.people[{p}]"
            if not isinstance(person, dict) or not _is_int(person.get("track_id")):
                found = person.get("track_id") if isinstance(person, dict) else person
                report.error(name, f"{ppath}.track_id", repr(found), "an integer")
                continue
            key = (frame["frame_id"], person["track_id"])
            if key in seen:
                report.error(name, f"{ppath}.track_id", f"track {key[1]} again in frame {key[0]} (first at {seen[key]})",
                             "each track at most once per frame")
                continue
            seen[key] = ppath
            if num_joints is None:
                continue
            values = _fields(person, BODY_FIELDS, num_joints, require, name, ppath, report)
            if values is None:
                continue
            frame_ids.append(key[0])
            track_ids.append(key[1])
            for k in BODY_FIELDS:
                rows[k].append(values[k])
    if len(report.errors) > before:
        return None
    # Without errors the skeleton was known and the camera valid (each reports one otherwise).
    assert skeleton is not None and camera is not None and num_joints is not None
    j = num_joints
    return BodySequence(
        name=file.stem, source=name, skeleton=skeleton, camera=camera,
        frame_list=np.asarray(frame_list, dtype=np.int64),
        frame_ids=np.asarray(frame_ids, dtype=np.int64), track_ids=np.asarray(track_ids, dtype=np.int64),
        joints_3d=_stack(rows["joints_3d"], j, 3), joints_2d=_stack(rows["joints_2d"], j, 2),
    )


def _round_list(array: np.ndarray, digits: int) -> list:
    return np.round(array, digits).tolist()


def body3d_document(seq: BodySequence, *, digits: int = 6) -> dict:
    """The JSON object of a body sequence; fields that are all NaN for a person are left out."""
    frames: dict[int, list[dict[str, Any]]] = {int(f): [] for f in seq.frame_list}
    for i in range(seq.num_persons):
        person: dict[str, Any] = {"track_id": int(seq.track_ids[i])}
        for key in BODY_FIELDS:
            values = getattr(seq, key)[i]
            if np.isfinite(values).all():
                person[key] = _round_list(values, digits)
        frames.setdefault(int(seq.frame_ids[i]), []).append(person)
    camera = dict(zip(CAMERA_KEYS, (float(v) for v in seq.camera)))
    return {"skeleton": seq.skeleton, "camera": camera,
            "frames": [{"frame_id": f, "people": people} for f, people in frames.items()]}


def write_body3d(seq: BodySequence, path: str | Path) -> None:
    Path(path).write_bytes(orjson.dumps(body3d_document(seq)))


# ---- hand-3d ---------------------------------------------------------------------------------
def read_hand3d(
    path: str | Path, *, require: Iterable[str] = ("keypoints_2d", "keypoints_3d")
) -> tuple[dict[str, HandSequence], Report]:
    """Read every hand-3d file under ``path``; returns sequences by name and all problems."""
    return _read_all(path, tuple(require), _read_hand_file)


def _read_hand_file(file: Path, require: tuple[str, ...], report: Report) -> HandSequence | None:
    name, doc = str(file), _load(file, report)
    if doc is None:
        return None
    before = len(report.errors)
    n = NUM_HAND_KEYPOINTS
    frame_list, frame_cameras, frame_ids, sides, cameras = [], [], [], [], []
    rows: dict[str, list[np.ndarray]] = {k: [] for k in HAND_FIELDS}
    seen: dict[tuple[int, str], str] = {}
    for f, frame in enumerate(_frames(doc, name, report)):
        fpath = f"frames[{f}]"
        if not _has_frame_id(frame, name, fpath, report):
            continue
        camera = _camera(frame.get("camera"), name, f"{fpath}.camera", report)
        hands = _entries(frame, "hands", name, fpath, report)
        if hands is None:
            continue
        if camera is None:
            continue
        frame_list.append(frame["frame_id"])
        frame_cameras.append(camera)
        for h, hand in enumerate(hands):
            hpath = f"{fpath}.hands[{h}]"
            side = hand.get("side") if isinstance(hand, dict) else None
            if side not in HAND_SIDES:
                report.error(name, f"{hpath}.side", repr(side), '"left" or "right"')
                continue
            key = (frame["frame_id"], side)
            if key in seen:
                report.error(name, f"{hpath}.side", f"a second {side} hand in frame {key[0]} (first at {seen[key]})",
                             "at most one left and one right hand per frame")
                continue
            seen[key] = hpath
            values = _fields(hand, HAND_FIELDS, n, require, name, hpath, report)
            if values is None:
                continue
            frame_ids.append(key[0])
            sides.append(side)
            cameras.append(camera)
            for k in HAND_FIELDS:
                rows[k].append(values[k])
    if len(report.errors) > before:
        return None
    return HandSequence(
        name=file.stem, source=name,
        frame_list=np.asarray(frame_list, dtype=np.int64),
        frame_cameras=np.asarray(frame_cameras, dtype=np.float64).reshape(-1, 4),
        frame_ids=np.asarray(frame_ids, dtype=np.int64), sides=np.asarray(sides, dtype="<U5"),
        cameras=np.asarray(cameras, dtype=np.float64).reshape(-1, 4),
        keypoints_2d=_stack(rows["keypoints_2d"], n, 2), keypoints_3d=_stack(rows["keypoints_3d"], n, 3),
        keypoints_25d=_stack(rows["keypoints_25d"], n, 3),
    )


def hand3d_document(seq: HandSequence, *, digits: int = 9) -> dict:
    """The JSON object of a hand sequence; fields that are all NaN for a hand are left out."""
    frames = []
    by_frame: dict[int, list] = {}
    for f, camera in zip(seq.frame_list, seq.frame_cameras):
        hands: list = []
        by_frame[int(f)] = hands
        frames.append({"frame_id": int(f), "camera": dict(zip(CAMERA_KEYS, (float(v) for v in camera))), "hands": hands})
    for i in range(seq.num_hands):
        hand: dict[str, Any] = {"side": str(seq.sides[i])}
        for key in HAND_FIELDS:
            values = getattr(seq, key)[i]
            if np.isfinite(values).all():
                hand[key] = _round_list(values, digits)
        by_frame[int(seq.frame_ids[i])].append(hand)
    return {"frames": frames}


def write_hand3d(seq: HandSequence, path: str | Path) -> None:
    Path(path).write_bytes(orjson.dumps(hand3d_document(seq)))

