"""What ``posetrack-submit`` prints: problems (as the server sends them), result tables (the
evaluator's own renderers), leaderboards and small listings."""

from __future__ import annotations

import math
import sys

import click

from evaluator.errors import Problem


def problem_line(problem: dict | Problem) -> str:
    """One problem in the evaluator's wording (``error: FILE: PATH: found ...; expected ...``)."""
    if isinstance(problem, dict):
        problem = Problem(str(problem.get("file", "")), str(problem.get("path", "")), str(problem.get("found", "")),
                          str(problem.get("expected", "")), problem.get("severity", "error"))
    return str(problem)


def echo_err(text: str = "") -> None:
    click.echo(text, err=True)


def _nan_for_none(value):
    """Served results have NaN as null (orjson); the evaluator's renderers expect NaN."""
    if value is None:
        return math.nan
    if isinstance(value, dict):
        return {k: _nan_for_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_for_none(v) for v in value]
    return value


def results_text(task: str, results: dict) -> str:
    """The tables ``posetrack-eval`` prints for the same result document."""
    if task == "body-3d":
        from evaluator.commands.pose3d import _render

        return _render(_nan_for_none(results))
    if task == "hand-3d":
        from evaluator.commands.hand3d import _render

        return _render(_nan_for_none(results))
    from evaluator.report import format_tables

    return format_tables(results)


def _column_format(values: list) -> str:
    numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
    return ".3f" if numbers and max(abs(v) for v in numbers) <= 1.0 else ".1f"


def table(header: list[str], rows: list[list], right: set[int] = frozenset()) -> str:
    cells = [[("" if v is None else str(v)) for v in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(header)]

    def line(values):
        return "  ".join(v.rjust(w) if i in right else v.ljust(w) for i, (v, w) in enumerate(zip(values, widths))).rstrip()

    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in cells])


def leaderboard_text(board: dict, own_team: str | None = None) -> str:
    headline = list(board.get("headline") or [])
    rows = board.get("rows") or []
    formats = {m: _column_format([r["metrics"].get(m) for r in rows]) for m in headline}

    def fmt(metric, value):
        return "n/a" if value is None else format(value, formats[metric])

    out = []
    for row in rows:
        marks = ("B" if row.get("is_baseline") else "") + ("*" if own_team and row.get("team") == own_team else "")
        out.append([row.get("rank"), marks, row.get("method_name"), row.get("team"),
                    *(fmt(m, row["metrics"].get(m)) for m in headline), row.get("submission_id")])
    header = ["rank", "", "method", "team", *headline, "id"]
    right = {0} | set(range(4, 5 + len(headline)))
    lower = set(board.get("lower_is_better") or [])
    title = f"{board.get('challenge')} / {board.get('task')} / {board.get('split')}: {len(rows)} row(s), sorted by {board.get('sort')}"
    notes = []
    if lower:
        notes.append(f"lower is better: {', '.join(sorted(lower))}")
    if any(r.get("is_baseline") for r in rows):
        notes.append("B = baseline")
    if own_team and any(r.get("team") == own_team for r in rows):
        notes.append(f"* = your team ({own_team})")
    text = title + "\n" + (table(header, out, right) if rows else "(no finished public submissions yet)")
    return text + ("\n" + "; ".join(notes) if notes else "")


def status_line(view: dict) -> str:
    where = f"{view.get('challenge')}/{view.get('task')}/{view.get('split')}"
    line = (f"submission {view.get('id')}: {view.get('status')} ({where}, method {view.get('method_name')!r}, "
            f"team {view.get('team')}, {'public' if view.get('public') else 'private'}, submitted {view.get('created_at')})")
    if view.get("error"):
        line += f"\n  error: {view['error']}"
    return line


class LiveLine:
    """One status line on stderr, rewritten in place on a terminal; elsewhere (logs, CI) a new
    line only when the text changes."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.last = ""

    def show(self, text: str, changed_key: str) -> None:
        if self.tty:
            self.stream.write("\r\x1b[2K" + text)
            self.stream.flush()
        elif changed_key != self.last:
            self.stream.write(text + "\n")
            self.stream.flush()
        self.last = changed_key

    def done(self) -> None:
        if self.tty and self.last:
            self.stream.write("\n")
            self.stream.flush()
