"""Fast, strict JSON reading and deterministic writing shared by every format module."""

from __future__ import annotations

import gc
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
import orjson

from ..errors import Report

MAX_JSON_BYTES = 2 * 1024**3  # a single file larger than this is refused, not parsed


FAILED = object()  # read_json's result for a file that could not be parsed (None is JSON null)


@contextmanager
def gc_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while JSON documents are parsed and read.

    A parsed document is millions of dicts and lists, each counted towards the collector's
    thresholds, so the collector runs over and over on the growing (acyclic, never collectable)
    document: most of a big file's parse time (measured in ``bench/eval_speed.py``). Parsing and
    reading create no reference cycles, so pausing frees nothing later; the collector's previous
    state is restored on exit.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def read_json(path: Path, report: Report) -> Any:
    """Parse ``path``; on failure record one problem and return ``FAILED``."""
    return read_json_scanned(path, report, scan=False)[0]


def read_json_scanned(path: Path, report: Report, *, scan: bool = True) -> tuple[Any, bool]:
    """:func:`read_json`, plus whether the file may hold a JSON ``true``/``false`` as an array
    element (see :func:`may_hold_array_booleans`; False when ``scan`` is off)."""
    try:
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            report.error(str(path), "", f"a file of {size} bytes", f"at most {MAX_JSON_BYTES} bytes")
            return FAILED, False
        data = path.read_bytes()
    except OSError as exc:
        report.error(str(path), "", f"an unreadable file ({exc.strerror or exc})", "a readable JSON file")
        return FAILED, False
    if not data.strip():
        report.error(str(path), "", "an empty file", "a JSON document")
        return FAILED, False
    try:
        doc = orjson.loads(data)
    except orjson.JSONDecodeError as exc:
        message = str(exc)
        if "utf-8" in message.lower() or "surrogate" in message.lower():
            found = f"bytes that are not UTF-8 ({message})"
        elif "infinity" in message.lower() or _has_nan_literal(data, exc.pos):
            found = f"a non-finite number (NaN or Infinity) ({message})"
        else:
            found = f"invalid JSON ({message})"
        report.error(str(path), "", found, "a valid UTF-8 JSON document with finite numbers")
        return FAILED, False
    return doc, scan and may_hold_array_booleans(data)


def may_hold_array_booleans(data: bytes) -> bool:
    """False when no ``true``/``false`` in the JSON text can be an array element.

    The fast numeric readers turn a list with ``true`` among numbers into 1.0 (numpy promotes
    bools), so a boolean keypoint would pass unseen. A ``true``/``false`` that is an object value
    (``:true`` / ``: true``, as PoseTrack 2018's ``is_labeled``) is harmless. The words are found
    with vectorised byte comparisons anchored on their rarest letters ('u', 'f'), so the scan
    costs a few memory-speed passes, no per-element Python work; anything else -- a boolean in an
    array, other spacing, the word inside a string -- only sends the file to the precise checks.
    """
    text = np.frombuffer(data, dtype=np.uint8)
    starts = []
    for word, anchor in ((b"true", 2), (b"false", 0)):
        pos = np.flatnonzero(text == word[anchor]) - anchor
        pos = pos[(pos >= 2) & (pos + len(word) <= text.size)]
        for k, letter in enumerate(word):
            if k != anchor and pos.size:
                pos = pos[text[pos + k] == letter]
        starts.append(pos)
    pos = np.concatenate(starts)
    if not pos.size:
        return False
    before, two_before = text[pos - 1], text[pos - 2]
    value = (before == ord(":")) | ((before == ord(" ")) & (two_before == ord(":")))
    return not bool(value.all())


def _has_nan_literal(data: bytes, pos: int) -> bool:
    window = data[max(pos - 1, 0) : pos + 9]
    return any(token in window for token in (b"NaN", b"Infinity", b"-Infinity"))


def dumps(document: Any) -> bytes:
    """Deterministic compact JSON (NaN becomes null, numpy scalars and arrays allowed)."""
    return orjson.dumps(document, option=orjson.OPT_SERIALIZE_NUMPY)


def write_atomic(path: Path, data: bytes) -> None:
    """Write via a temporary file and rename, so a reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import: os.umask is process-wide and not thread-safe


def describe(value: Any) -> str:
    """Short description of a JSON value for error messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return f"the string {text!r}"
    if isinstance(value, list):
        return f"a list of {len(value)} item(s)"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def is_number(value: Any) -> TypeGuard[int | float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_int(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def numeric_matrix(rows: list, width: int) -> np.ndarray | None:
    """``rows`` as a float64 (len(rows), width) array, or None when any row is not ``width``
    numbers (the caller then runs its slow, precise per-item checks)."""
    if not rows:
        return np.zeros((0, width))
    try:
        array = np.array(rows)
    except (ValueError, TypeError):
        return None
    if array.ndim != 2 or array.shape[1] != width or array.dtype.kind not in "fiu":
        return None
    return array.astype(np.float64, copy=False)
