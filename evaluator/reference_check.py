"""Compare a fresh results JSON against a stored reference-scores JSON (CI drift checks).

Both documents are flattened to ``dotted.path -> leaf`` (list items as ``path[i]``). Every leaf of
the reference is checked: a number drifts when ``|result - reference| > tolerance`` (absolute, in
the metric's own unit, e.g. percent for AP and MOTA); ``null`` (a NaN metric) only matches ``null``;
strings and booleans must be equal; a leaf missing from the results drifts. Leaves under
``METADATA_KEYS`` (e.g. the evaluator version) are reported but never drift, so a version bump
with unchanged numbers passes. Leaves only in the results are listed as new, never as drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import Report
from .formats.jsonio import FAILED, read_json

METADATA_KEYS = frozenset({"evaluator_version", "generated_at", "generator"})
_MISSING = object()


@dataclass(frozen=True)
class Drift:
    path: str
    reference: Any
    result: Any  # the new value; ``None`` with ``missing`` when absent from the results
    missing: bool = False

    @property
    def difference(self) -> float | None:
        """``result - reference`` when both are numbers, else None."""
        if _is_number(self.reference) and _is_number(self.result):
            return float(self.result) - float(self.reference)
        return None

    def __str__(self) -> str:
        if self.missing:
            return f"{self.path}: reference {_show(self.reference)}, missing from the results"
        diff = self.difference
        tail = f", difference {diff:+.6g}" if diff is not None else ""
        return f"{self.path}: reference {_show(self.reference)}, result {_show(self.result)}{tail}"


@dataclass(frozen=True)
class CheckResult:
    tolerance: float
    compared: int  # reference leaves checked (metadata excluded)
    drifts: tuple[Drift, ...]
    metadata_changes: tuple[Drift, ...]
    new_paths: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.drifts

    def to_dict(self) -> dict:
        return {
            "ok": self.ok,
            "tolerance": self.tolerance,
            "compared": self.compared,
            "drifts": [
                {"path": d.path, "reference": d.reference, "result": d.result, "difference": d.difference,
                 "missing": d.missing}
                for d in self.drifts
            ],
            "metadata_changes": [{"path": d.path, "reference": d.reference, "result": d.result}
                                 for d in self.metadata_changes],
            "new_paths": list(self.new_paths),
        }


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _show(value: Any) -> str:
    if value is None:
        return "null"
    if _is_number(value):
        return f"{value:.10g}"
    return repr(value)


def flatten(document: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": [1, 2]}}`` -> ``{"a.b[0]": 1, "a.b[1]": 2}``; empty containers are leaves."""
    out: dict[str, Any] = {}
    if isinstance(document, dict) and document:
        for key, value in document.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(document, list) and document:
        for i, value in enumerate(document):
            out.update(flatten(value, f"{prefix}[{i}]"))
    else:
        out[prefix] = document
    return out


def _is_metadata(path: str) -> bool:
    return any(part.split("[")[0] in METADATA_KEYS for part in path.split("."))


def _same(reference: Any, result: Any, tolerance: float) -> bool:
    if _is_number(reference) and _is_number(result):
        ref, res = float(reference), float(result)
        if math.isnan(ref) or math.isnan(res):
            return math.isnan(ref) and math.isnan(res)
        return abs(res - ref) <= tolerance
    return type(reference) is type(result) and reference == result


def compare(reference: dict, results: dict, *, tolerance: float = 1e-6) -> CheckResult:
    """Every reference leaf against the results; see the module docstring for the rules."""
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise ValueError(f"tolerance: found {tolerance}; expected a finite number >= 0")
    ref_leaves = flatten(reference)
    res_leaves = flatten(results)
    drifts, metadata = [], []
    compared = 0
    for path, ref_value in ref_leaves.items():
        res_value = res_leaves.get(path, _MISSING)
        if _is_metadata(path):
            if res_value is _MISSING or not _same(ref_value, res_value, 0.0):
                metadata.append(Drift(path, ref_value, None if res_value is _MISSING else res_value,
                                      res_value is _MISSING))
            continue
        compared += 1
        if res_value is _MISSING:
            drifts.append(Drift(path, ref_value, None, missing=True))
        elif not _same(ref_value, res_value, tolerance):
            drifts.append(Drift(path, ref_value, res_value))
    new_paths = tuple(p for p in res_leaves if p not in ref_leaves)
    return CheckResult(tolerance, compared, tuple(drifts), tuple(metadata), new_paths)


def load_scores(path: Path, report: Report, role: str) -> dict | None:
    """Read a reference or results JSON object; problems go to ``report``."""
    document = read_json(Path(path), report)
    if document is FAILED:
        return None
    if not isinstance(document, dict):
        report.error(str(path), "", f"a JSON {type(document).__name__}", f"a JSON object of {role} scores")
        return None
    if not any(_is_number(v) or v is None for p, v in flatten(document).items() if not _is_metadata(p)):
        report.error(str(path), "", "no metric values", f"a JSON object of {role} scores with numeric leaves")
        return None
    return document
