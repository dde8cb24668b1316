"""Validation problems as values: each names the file, the JSON path, what was found and expected.

Readers and validators collect every problem of an input into a :class:`Report` and raise
:class:`InvalidInput` once, so a user sees all of them together.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Literal

Severity = Literal["error", "warning"]


@dataclass(frozen=True)
class Problem:
    file: str
    path: str  # JSON path, e.g. "annotations[3].keypoints"; "" for the file itself
    found: str
    expected: str
    severity: Severity = "error"

    def __str__(self) -> str:
        where = f"{self.file}: {self.path}" if self.path else self.file
        return f"{self.severity}: {where}: found {self.found}; expected {self.expected}"

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


@dataclass
class Report:
    problems: list[Problem] = field(default_factory=list)

    def error(self, file: str, path: str, found: str, expected: str) -> None:
        self.problems.append(Problem(file, path, found, expected, "error"))

    def warning(self, file: str, path: str, found: str, expected: str) -> None:
        self.problems.append(Problem(file, path, found, expected, "warning"))

    def extend(self, problems: Iterable[Problem]) -> None:
        self.problems.extend(problems)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def raise_if_errors(self) -> None:
        if self.errors:
            raise InvalidInput(self)


class InvalidInput(Exception):
    """Raised with every problem of an input at once."""

    def __init__(self, report: Report):
        self.report = report
        errors = report.errors
        head = "; ".join(str(p) for p in errors[:3])
        more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
        super().__init__(f"{len(errors)} validation error(s): {head}{more}")

    @property
    def problems(self) -> list[Problem]:
        return self.report.problems
