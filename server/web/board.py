"""The leaderboard section of a challenge page: columns, ordered rows and plots for one task and
split, assembled from the leaderboard service's rows and the stored results' summaries.

Cached per process, rendered HTML included, and rebuilt off the request path when a split's
``leaderboard_version`` changes (see :class:`BoardCache`).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from urllib.parse import urlencode

import orjson

from evaluator.errors import Problem
from evaluator.joints import JOINT_NAMES

from ..services.errors import InvalidUpload, NotFound
from ..services.leaderboard import split_sort
from ..services.readmodel import split_versions
from ..services.summaries import SUMMARIES, ResultSummary
from ..tasks import TASKS, TaskSpec
from . import plots

DEFAULT_ROWS = 100


@dataclass(frozen=True)
class Column:
    key: str
    label: str
    title: str  # what the number means, shown as the header's tooltip and in the legend
    numeric: bool = True
    ci: str = ""  # key of its bootstrap interval in ``ci95``, when the evaluator reports one
    lower_is_better: bool = False  # errors (mm, px): ascending by default
    digits: int = 1  # shown decimals (AUCs are fractions)

    @property
    def default_descending(self) -> bool:
        return self.numeric and self.key != "rank" and not self.lower_is_better


CARD_COLUMNS = [Column("rank", "#", "Rank by the task's headline metric; ties share a rank"),
                Column("method_name", "Method", "Method name; open the card for details", numeric=False),
                Column("team", "Team", "Submitting team", numeric=False)]
TAIL_COLUMNS = [Column("submitted_at", "Submitted", "Upload time (UTC)", numeric=False)]


def columns_for(task: str) -> list[Column]:
    """The card, every metric column of the task's spec (the leaderboard service's row keys, so
    page and exports agree), the upload time."""
    found = TASKS.get(task)
    metrics = [Column(m.key, m.label, m.title, ci=m.ci, lower_is_better=m.lower_is_better, digits=m.digits)
               for m in (found.metrics if found else ())]
    return CARD_COLUMNS + metrics + TAIL_COLUMNS


def caption_note(task: str) -> str:
    """What the numbers of a board are, for its caption."""
    found = TASKS.get(task)
    return found.caption if found else ""


@dataclass(frozen=True)
class BoardRow:
    submission_id: int
    values: dict
    intervals: dict  # column key -> (low, high)
    is_baseline: bool
    description: str
    paper_url: str
    code_url: str
    extra_data: str
    scored_by: str = ""  # "evaluator 0.2.0, GT 1a2b3c4d5e6f": what produced the numbers shown


@dataclass(frozen=True)
class Board:
    challenge: str
    task: str
    split: str
    columns: list[Column]
    rows: list[BoardRow]  # the shown rows, in display order
    total_rows: int
    sort_key: str
    descending: bool
    complete: bool  # every row is shown, so the browser may re-sort without a reload
    note: str  # the caption's explanation of the numbers
    plots: dict[str, str]  # name -> inline SVG
    links: dict[str, str]


def parse_sort(task: str, sort: str | None, columns: list[Column]) -> tuple[str, bool]:
    """``sort=KEY`` or ``KEY:asc`` / ``KEY:desc`` over any column; scores default to descending,
    errors (lower is better) and text to ascending."""
    keys = {c.key: c for c in columns}
    found = TASKS.get(task)
    name, direction = split_sort(sort, found.headline if found else "submitted_at", list(keys))
    descending = keys[name].default_descending if not direction else direction == "desc"
    return name, descending


def _row_values(row: dict) -> dict:
    values = {"rank": row["rank"], "method_name": row["method_name"], "team": row["team"],
              "submitted_at": row["submitted_at"][:16].replace("T", " ")}
    values.update(row["metrics"])
    return values


def _ordered(rows: list[BoardRow], key: str, descending: bool) -> list[BoardRow]:
    """Stable; missing values last in either direction; earlier submissions first among equals."""
    present = [r for r in rows if r.values.get(key) is not None]
    missing = [r for r in rows if r.values.get(key) is None]
    present.sort(key=lambda r: (r.values["submitted_at"], r.submission_id))
    present.sort(key=lambda r: r.values[key], reverse=descending)
    return present + missing


def _plots(task_spec: TaskSpec, split: str, ordered: list[BoardRow], partner_rows: list[dict],
           summaries: dict[int, ResultSummary]) -> dict[str, str]:
    if task_spec.partner is None:
        return _plots_3d(task_spec, ordered, summaries)
    partner = TASKS[task_spec.partner]
    out = {}
    # mAP vs MOTA: a method is the same (team, method name) on both tasks of this split; its
    # best-ranked submission of each task stands for it.
    own = {}
    for r in sorted(ordered, key=lambda r: r.values["rank"]):
        own.setdefault((r.values["team"], r.values["method_name"]), r)
    other = {}
    for r in sorted(partner_rows, key=lambda r: r["rank"]):
        other.setdefault((r["team"], r["method_name"]), r)
    points = []
    for ident, r in own.items():
        if ident not in other:
            continue
        mine, theirs = r.values.get(task_spec.headline), other[ident]["metrics"].get(partner.headline)
        x, y = (mine, theirs) if task_spec.scatter_axis == "x" else (theirs, mine)
        points.append(plots.Point(f"{ident[1]} ({ident[0]})", x, y, r.is_baseline, f"/submissions/{r.submission_id}"))
    x_spec, y_spec = (task_spec, partner) if task_spec.scatter_axis == "x" else (partner, task_spec)
    x_name, y_name = x_spec.headline_label, y_spec.headline_label
    out["scatter"] = plots.scatter(points, title=f"{x_name} vs {y_name} on {split}", x_label=f"{x_name} ({x_spec.unit})",
                                   y_label=f"{y_name} ({y_spec.unit})")

    # Difficulty: sequences by the mean of the evaluator's per-sequence headline over all submissions.
    metric = task_spec.headline_label
    means = _sequence_means(ordered, summaries)
    shown = means[:20]
    out["difficulty"] = plots.bars([plots.Bar(name, mean) for mean, name in shown],
                                   title=f"Sequence difficulty ({len(shown)} hardest of {len(means)})",
                                   value_label=f"mean {metric} over {len(ordered)} submissions ({task_spec.unit})",
                                   kind="difficulty")
    if any(summary.curve for summary in summaries.values()):  # the tracking results' score sweep
        series = []
        for r in ordered:
            curve = summaries.get(r.submission_id).curve if summaries.get(r.submission_id) else None
            if curve is None:
                continue
            best = max(range(len(curve.mota)), key=lambda i: -1e18 if curve.mota[i] is None else curve.mota[i])
            series.append(plots.Series(f"{r.values['method_name']} (best {curve.best_mota or 0:.1f} at "
                                       f"t={curve.best_threshold if curve.best_threshold is not None else 0:g})",
                                       curve.thresholds, curve.mota, best))
            if len(series) == 6:
                break
        out["threshold"] = plots.curves(series, title="MOTA vs person-score threshold (first rows in this order)",
                                        x_label="score threshold", y_label="MOTA (%)")
    if ordered:
        leader = ordered[0]
        per_joint_metric = task_spec.per_joint.upper()
        joints = leader.values.get("_per_joint", {})
        out["joints"] = plots.bars([plots.Bar(j, joints.get(j)) for j in JOINT_NAMES],
                                   title=f"Per-joint {per_joint_metric} of {leader.values['method_name']}",
                                   value_label=f"{per_joint_metric} ({task_spec.unit})", kind="joints")
    return out


def _sequence_means(ordered: list[BoardRow], summaries: dict[int, ResultSummary], *,
                    largest_first: bool = False) -> list[tuple[float, str]]:
    """(mean, sequence) of each sequence's per-sequence headline over the rows' submissions
    (missing values left out), smallest mean first unless ``largest_first``."""
    by_sequence: dict[str, list[float]] = {}
    for r in ordered:
        summary = summaries.get(r.submission_id)
        for name, value in (summary.per_sequence.items() if summary else ()):
            if value is not None:
                by_sequence.setdefault(name, []).append(value)
    return sorted(((sum(v) / len(v), name) for name, v in by_sequence.items()), reverse=largest_first)


def _plots_3d(task_spec: TaskSpec, ordered: list[BoardRow], summaries: dict[int, ResultSummary]) -> dict[str, str]:
    """3D boards: sequence difficulty (mean per-sequence headline error, largest first) and the
    first row's per-joint error; no mAP/MOTA scatter (no partner task)."""
    label = task_spec.metric(task_spec.per_joint).label
    unit = task_spec.unit
    means = _sequence_means(ordered, summaries, largest_first=True)
    shown = means[:20]
    out = {"difficulty": plots.bars([plots.Bar(name, mean) for mean, name in shown],
                                    title=f"Sequence difficulty ({len(shown)} hardest of {len(means)})",
                                    value_label=f"mean {label} over {len(ordered)} submissions ({unit})",
                                    kind="difficulty")}
    if ordered:
        leader = ordered[0]
        joints = leader.values.get("_per_joint", {})
        out["joints"] = plots.bars([plots.Bar(j, v) for j, v in joints.items()],
                                   title=f"Per-joint {label} of {leader.values['method_name']}",
                                   value_label=f"{label} ({unit})", kind="joints")
    return out


def board_query(task: str, split: str, **extra) -> str:
    return urlencode({"task": task, "split": split, **{k: v for k, v in extra.items() if v}})


@dataclass(frozen=True)
class Section:
    """A built board and its rendered HTML, for the split versions it was built from."""

    board: Board
    html: str
    versions: dict
    build_ms: float


class BoardCache:
    """Built and rendered board sections, per (challenge, task, split, order, row limit).

    A section is reused while the ``leaderboard_version`` of every split it shows is unchanged
    (one indexed query per request). After a change the section is rebuilt on a background
    thread; the request waits up to ``WAIT_SECONDS`` for it when the previous build took less than
    that, and otherwise serves the previous section marked as updating (the page's script reloads
    it), so a page never waits for a large board's rebuild -- only the very first render of a
    board in a process does.
    """

    WAIT_SECONDS = 0.05

    def __init__(self):
        self._sections: dict[tuple, Section] = {}
        self._building: dict[tuple, Future] = {}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="board-build")
        self._lock = threading.Lock()

    def section(self, runtime, challenge: str, task: str, split: str, sort: str | None, rows: str | None,
                render) -> tuple[Section, bool]:
        """(section, fresh); ``render(board) -> str`` renders the HTML of a newly built board."""
        columns = columns_for(task)
        sort_key, descending = parse_sort(task, sort, columns)
        if rows not in (None, "", "all"):
            raise InvalidUpload("invalid rows", [Problem("query", "rows", repr(rows), "'all' or nothing")])
        limit = None if rows == "all" else DEFAULT_ROWS
        versions = split_versions(runtime.db, challenge, split)
        if task not in versions:
            raise NotFound(f"no split {challenge}/{task}/{split}")
        # Keyed by database too: tests and benches run several apps in one process.
        key = (runtime.db.url, challenge, task, split, sort_key, descending, limit)
        with self._lock:
            current = self._sections.get(key)
            if current is not None and current.versions == versions:
                return current, True
            future = self._building.get(key)
            if future is None:
                future = self._pool.submit(self._rebuild, key, runtime, columns, sort_key, descending, limit,
                                           versions, render)
                self._building[key] = future
        # Wait for a rebuild expected to fit the budget (small boards: always fresh); a slow one
        # is not waited for at all, because a waiting request competes for the GIL with it.
        wait = None if current is None else self.WAIT_SECONDS if current.build_ms < self.WAIT_SECONDS * 1000 else 0.0
        try:
            section = future.result(timeout=wait)
        except FutureTimeout:
            return current, False
        return section, section.versions == versions

    def prefetch(self, runtime, challenge: str, task: str, split: str, render) -> None:
        """Start building the default board when it is missing or outdated; never waits."""
        if task not in TASKS:
            return
        columns = columns_for(task)
        sort_key, descending = parse_sort(task, None, columns)
        versions = split_versions(runtime.db, challenge, split)
        key = (runtime.db.url, challenge, task, split, sort_key, descending, DEFAULT_ROWS)
        with self._lock:
            current = self._sections.get(key)
            if (current is not None and current.versions == versions) or key in self._building or task not in versions:
                return
            self._building[key] = self._pool.submit(self._rebuild, key, runtime, columns, sort_key, descending,
                                                    DEFAULT_ROWS, versions, render)

    def _rebuild(self, key, runtime, columns, sort_key, descending, limit, versions, render) -> Section:
        started = time.perf_counter()
        try:
            challenge, task, split = key[1:4]
            board = self._build(runtime, challenge, task, split, columns, sort_key, descending, limit, versions)
            section = Section(board, render(board), versions, (time.perf_counter() - started) * 1000)
            with self._lock:
                self._sections[key] = section
            return section
        finally:
            with self._lock:
                self._building.pop(key, None)

    def _build(self, runtime, challenge, task, split, columns, sort_key, descending, limit, versions) -> Board:
        task_spec = TASKS[task]
        body = runtime.leaderboards.render(runtime.db, challenge, task, split, None, "json")
        service_rows = orjson.loads(body)["rows"]
        partner_rows = []
        if task_spec.partner in versions:
            partner_rows = orjson.loads(runtime.leaderboards.render(runtime.db, challenge, task_spec.partner, split,
                                                                    None, "json"))["rows"]
        summaries = SUMMARIES.for_split(runtime.db, versions[task][0])
        built = []
        for r in service_rows:  # every number is the service row's, so the page shows what exports hold
            values = _row_values(r)
            values["_per_joint"] = r["per_joint"].get(task_spec.per_joint, {})
            intervals = {key: tuple(pair) for key, pair in r["ci95"].items() if pair is not None}
            built.append(BoardRow(r["submission_id"], values, intervals, r["is_baseline"], r["description"] or "",
                                  r["paper_url"] or "", r["code_url"] or "", r["extra_data"] or "",
                                  f"evaluator {r['evaluator_version']}, GT {r['gt_version']}"))
        ordered = _ordered(built, sort_key, descending)
        shown = ordered if limit is None else ordered[:limit]
        api = f"/api/v1/challenges/{challenge}/leaderboard?"
        order = f"{sort_key}:{'desc' if descending else 'asc'}"
        links = {"csv": api + board_query(task, split, format="csv"), "json": api + board_query(task, split, format="json"),
                 "all_rows": f"/challenges/{challenge}?" + board_query(task, split, sort=order, rows="all")}
        return Board(challenge, task, split, columns, shown, len(ordered), sort_key, descending,
                     len(shown) == len(ordered), caption_note(task),
                     _plots(task_spec, split, ordered, partner_rows, summaries), links)


BOARDS = BoardCache()
