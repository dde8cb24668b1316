"""The problem list of one file being read: capped, so that a hostile file cannot flood the
report (the PoseTrack 2018 and 2017 readers)."""

from __future__ import annotations

from typing import Any

from ..errors import Report

MAX_PROBLEMS_PER_FILE = 200


class FileProblems:
    """Collects problems of one file, capped so a hostile file cannot flood the report."""

    def __init__(self, file: str, report: Report):
        self.file = file
        self.report = report
        self.count = 0

    def error(self, path: str, found: str, expected: str) -> None:
        self.count += 1
        if self.count <= MAX_PROBLEMS_PER_FILE:
            self.report.error(self.file, path, found, expected)

    def warning(self, path: str, found: str, expected: str) -> None:
        """A fact worth telling that does not stop the file from being read (not counted)."""
        self.report.warning(self.file, path, found, expected)

    @classmethod
    def run(cls, read, doc: Any, file: str, name: str, report: Report, role: str, **options):
        """``read(doc, file, name, problems, role, **options)`` with this file's capped problem list."""
        problems = cls(file, report)
        try:
            return read(doc, file, name, problems, role, **options)
        finally:
            problems.finish()

    def finish(self) -> None:
        if self.count > MAX_PROBLEMS_PER_FILE:
            self.report.error(
                self.file, "", f"{self.count - MAX_PROBLEMS_PER_FILE} further problems (not listed)",
                "a file with fewer problems; fix the listed ones first",
            )
