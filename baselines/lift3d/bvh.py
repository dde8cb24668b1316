"""BVH motion files: a strict reader and forward kinematics vectorised over frames.

Forward kinematics (BVH convention): a joint's local rotation is the product of its rotation
channels in file order, ``R_local = R_c1 R_c2 R_c3`` (e.g. ``Zrotation Yrotation Xrotation`` gives
``Rz Ry Rx``, degrees); ``R_j = R_parent R_local`` and ``p_j = p_parent + R_parent o_j`` with o_j the
joint's OFFSET; the root adds its position channels to its offset. End sites become extra points
named ``<parent>_end``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluator.errors import InvalidInput, Report

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True, eq=False)
class BvhMotion:
    names: tuple[str, ...]  # joints and end sites, parents before children
    parents: np.ndarray  # (J,) intp, -1 for the root
    offsets: np.ndarray  # (J, 3) file units
    channels: tuple[tuple[str, ...], ...]  # per joint, e.g. ("Zrotation", "Yrotation", "Xrotation")
    channel_start: np.ndarray  # (J,) first column of the joint's channels in ``motion``
    motion: np.ndarray  # (F, C) channel values per frame
    frame_time: float  # seconds

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])


def read_bvh(path: str | Path) -> BvhMotion:
    """Parse a BVH file; raises InvalidInput naming the file, the line and what was expected."""
    path = Path(path)
    report = Report()
    try:
        tokens_by_line = [line.split() for line in path.read_text().splitlines()]
    except OSError as exc:
        report.error(str(path), "", f"unreadable ({exc})", "a BVH file")
        raise InvalidInput(report) from exc

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    pending: tuple[str, int] | None = None  # (name, parent) awaiting its "{"
    line_no = 0

    def fail(found: str, expected: str) -> None:
        report.error(str(path), f"line {line_no + 1}", found, expected)
        raise InvalidInput(report)

    lines = iter(enumerate(tokens_by_line))
    for line_no, tokens in lines:  # noqa: B007 -- fail() reports the current line_no
        if not tokens:
            continue
        head = tokens[0]
        if head == "HIERARCHY":
            continue
        if head in ("ROOT", "JOINT"):
            if (head == "ROOT") != (not names) or len(tokens) != 2:
                fail(" ".join(tokens), "one ROOT <name> first, then JOINT <name> inside it")
            pending = (tokens[1], stack[-1] if stack else -1)
        elif head == "End" and tokens[1:] == ["Site"]:
            if not stack:
                fail("End Site outside a joint", "End Site inside a joint")
            pending = (f"{names[stack[-1]]}_end", stack[-1])
        elif head == "{":
            if pending is None:
                fail("{", "ROOT, JOINT or End Site before '{'")
            names.append(pending[0])
            parents.append(pending[1])
            offsets.append([np.nan] * 3)
            channels.append(())
            stack.append(len(names) - 1)
            pending = None
        elif head == "}":
            if not stack:
                fail("}", "a matching '{'")
            stack.pop()
        elif head == "OFFSET":
            try:
                offsets[stack[-1]] = [float(v) for v in tokens[1:4]]
            except (ValueError, IndexError):
                fail(" ".join(tokens), "OFFSET x y z")
        elif head == "CHANNELS":
            try:
                count = int(tokens[1])
            except (ValueError, IndexError):
                fail(" ".join(tokens), "CHANNELS <n> <names>")
            names_ = tuple(tokens[2:])
            valid = all(len(c) == 9 and c[0] in _AXES and c[1:] in ("position", "rotation") for c in names_)
            if count != len(names_) or not valid:
                fail(" ".join(tokens), "CHANNELS n followed by n of [XYZ]position / [XYZ]rotation")
            channels[stack[-1]] = names_
        elif head == "MOTION":
            break
        else:
            fail(" ".join(tokens), "HIERARCHY, ROOT, JOINT, End Site, OFFSET, CHANNELS, braces or MOTION")
    else:
        fail("end of file", "a MOTION section")
    if stack or not names:
        fail("unbalanced braces or no joints", "a complete hierarchy")

    counts = np.array([len(c) for c in channels])
    channel_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    header: dict[str, str] = {}
    for line_no, tokens in lines:  # noqa: B007 -- fail() reports the current line_no
        if tokens:
            key, _, value = " ".join(tokens).partition(":")
            header[key.strip()] = value.strip()
            if len(header) == 2:
                break
    try:
        num_frames = int(header["Frames"])
        frame_time = float(header["Frame Time"])
    except (KeyError, ValueError):
        fail(repr(header), "'Frames: <n>' and 'Frame Time: <seconds>'")
    rows = [t for _, t in lines if t]
    try:
        motion = np.array(rows, dtype=np.float64)
    except ValueError:
        fail("ragged or non-numeric motion rows", f"{num_frames} rows of {int(counts.sum())} numbers")
    if motion.shape != (num_frames, int(counts.sum())):
        fail(f"motion of shape {motion.shape}", f"{num_frames} rows of {int(counts.sum())} numbers")
    return BvhMotion(tuple(names), np.array(parents, dtype=np.intp), np.array(offsets), tuple(channels),
                     channel_start, motion, frame_time)


def axis_rotation(axis: int, degrees: np.ndarray) -> np.ndarray:
    """(F,) angles -> (F, 3, 3) rotations about coordinate axis 0/1/2."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = [k for k in range(3) if k != axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def forward_kinematics(motion: BvhMotion, frames: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (F, J, 3) in file units and rotations (F, J, 3, 3) of every joint and end site."""
    values = motion.motion[frames]
    f = values.shape[0]
    j = len(motion.names)
    positions = np.zeros((f, j, 3))
    rotations = np.zeros((f, j, 3, 3))
    for k in range(j):
        local = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
        translation = np.zeros((f, 3))
        for c, name in enumerate(motion.channels[k]):
            column = values[:, motion.channel_start[k] + c]
            if name.endswith("rotation"):
                local = local @ axis_rotation(_AXES[name[0]], column)
            else:
                translation[:, _AXES[name[0]]] = column
        parent = motion.parents[k]
        if parent < 0:
            positions[:, k] = motion.offsets[k] + translation
            rotations[:, k] = local
        else:
            positions[:, k] = positions[:, parent] + rotations[:, parent] @ motion.offsets[k] + translation
            rotations[:, k] = rotations[:, parent] @ local
    return positions, rotations
