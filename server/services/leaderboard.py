"""Leaderboards: public, visible, evaluated submissions of one split, ranked by a headline metric.

What a task's rows hold is its :class:`server.tasks.TaskSpec`: the method card, team, baseline flag,
every metric column (joint "total", joint-group means), the bootstrap interval of each column that
has one and the per-joint values; JSON and CSV exports carry all of it, and ``sort=`` takes any
metric column. Rendered responses are cached per process and keyed by the split's
``leaderboard_version``, which every change that can alter a row bumps. The version is re-read
at most every ``ttl`` seconds, in the background while the previous body is still served (changes
made by other processes, e.g. a Celery worker finishing, show up within that time plus one
refresh); changes committed by this process invalidate at once.
"""

from __future__ import annotations

import csv
import gzip
import io
import logging
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass

import orjson
from sqlalchemy import JSON, and_, cast, func, null, or_, select
from sqlalchemy.orm import Session

from evaluator.errors import Problem
from evaluator.report import COLUMNS, column_values

from ..db import Database
from ..models import Challenge, Evaluation, GtVersion, ResultRow, Split, Submission, Task, Team, as_utc
from ..tasks import MetricColumn, TaskSpec, spec
from . import tasks3d
from .catalog import find_split
from .errors import InvalidUpload
from .summaries import intervals_of

log = logging.getLogger(__name__)

CARD_FIELDS = ("submission_id", "method_name", "team", "is_baseline", "description", "paper_url",
               "code_url", "extra_data", "submitted_at")
TEXT_SORTS = ("method_name", "team", "submitted_at")
# Row keys the CSV writes in their own way; any other top-level scalar of a row (fields added to
# rows later) becomes a CSV column after the card.
_STRUCTURED = {"rank", *CARD_FIELDS, "metrics", "ci95", "per_joint"}


def _metrics(task: str) -> tuple[MetricColumn, ...]:
    found = spec(task)
    return found.metrics if found else ()


def lower_is_better(task: str, metric: str) -> bool:
    found = spec(task)
    return found is not None and metric in found.lower_is_better


def sortable(task: str) -> list[str]:
    """Every key ``sort=`` accepts: each metric column of the task, then the text columns."""
    return [m.key for m in _metrics(task)] + list(TEXT_SORTS)


def fixed_joint_names(task: str) -> tuple[str, ...] | None:
    """The per-joint columns of a task, or ``None`` when they depend on the GT's skeleton
    (body-3d: then they are the joints found in the stored results)."""
    found = spec(task)
    return tuple(found.entry("joints")) if found and found.joints else None


def _seen_joint_names(task: str, seen: set[str]) -> tuple[str, ...]:
    names = fixed_joint_names(task)
    if names is not None:
        return names
    return tuple(j for j in tasks3d.joint_names(task) if j in seen)  # skeleton order


@dataclass(frozen=True)
class SortKey:
    metric: str
    descending: bool

    @staticmethod
    def parse(task: str, sort: str | None) -> SortKey:
        """``sort=mota`` (descending, the default direction), ``sort=mota:asc``, ``sort=submitted_at``."""
        found = spec(task)
        name, direction = split_sort(sort, found.headline if found else "submitted_at", sortable(task))
        default_desc = name not in TEXT_SORTS and not lower_is_better(task, name)
        return SortKey(name, default_desc if not direction else direction == "desc")


def split_sort(sort: str | None, default: str, allowed: list[str]) -> tuple[str, str]:
    """``KEY`` or ``KEY:asc`` / ``KEY:desc`` -> (KEY, "" | "asc" | "desc"); InvalidUpload naming
    an unknown key (listing ``allowed`` in the given order) and a bad direction together."""
    name, _, direction = (sort or default).strip().partition(":")
    problems = []
    if name not in allowed:
        problems.append(Problem("query", "sort", repr(name), f"one of {', '.join(allowed)}"))
    if direction not in ("", "asc", "desc"):
        problems.append(Problem("query", "sort", repr(direction), "'asc' or 'desc' after ':'"))
    if problems:
        raise InvalidUpload("invalid sort", problems)
    return name, direction


def _group_values(task_spec: TaskSpec, metrics: dict, per_joint: dict) -> None:
    """Fill the joint-group columns (Head ... Ankl: mean over the column's joints, by the
    evaluator's own grouping) from a row's per-joint values."""
    groups = [m for m in task_spec.metrics if m.group_of]
    by_metric: dict[str, dict] = {}
    for m in groups:
        if m.group_of not in by_metric:
            joints = per_joint.get(m.group_of) or {}
            values = column_values({**joints, "total": metrics.get(m.group_of)}) if any(
                v is not None for v in joints.values()) else [None] * (len(COLUMNS) + 1)
            by_metric[m.group_of] = {c: (None if v is None or v != v else v) for c, v in zip(COLUMNS, values)}
        metrics[m.key] = by_metric[m.group_of].get(m.group)


def build_rows(session: Session, split_id: int, task: str) -> list[dict]:
    """The rows of a board: method card, every metric column of the task's spec, the bootstrap
    interval of each column that has one and the per-joint values of the per-joint metric."""
    task_spec = spec(task)
    with_ci = [m for m in (task_spec.metrics if task_spec else ()) if m.ci]
    submissions = session.execute(
        select(Submission, Team.name, _ci_block(session, bool(with_ci)))
        .join(Team, Team.id == Submission.team_id)
        .join(Evaluation, Evaluation.id == Submission.current_evaluation_id)
        .where(Submission.split_id == split_id, Submission.is_public.is_(True), Submission.hidden.is_(False),
               Submission.status != "cancelled", Submission.current_evaluation_id.is_not(None))
    ).all()
    by_evaluation = {s.current_evaluation_id: (s, team) for s, team, _ in submissions}
    intervals = {s.current_evaluation_id: _intervals_of(ci) for s, _, ci in submissions if ci is not None}
    stored = task_spec.stored_metrics if task_spec else {}
    stored_to_short = {v: k for k, v in stored.items()}
    per_joint_key = task_spec.per_joint if task_spec else ""
    metrics: dict[int, dict] = {e: {} for e in by_evaluation}
    per_joint: dict[int, dict] = {e: {} for e in by_evaluation}
    wanted = stored.get(per_joint_key)
    if by_evaluation and stored:
        # Only what a row shows: every column's total, and per joint only the per-joint metric.
        results = session.execute(
            select(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint, ResultRow.value)
            .where(ResultRow.evaluation_id.in_(list(by_evaluation)),
                   or_(and_(ResultRow.metric.in_(list(stored.values())), ResultRow.joint == "total"),
                       ResultRow.metric == wanted))
        ).all()
        for evaluation_id, metric, joint, value in results:
            short = stored_to_short[metric]
            if joint == "total":
                metrics[evaluation_id][short] = value
            elif metric == wanted:
                per_joint[evaluation_id].setdefault(short, {})[joint] = value
    joints = _seen_joint_names(task, {j for by_metric in per_joint.values() for js in by_metric.values() for j in js})
    # What produced each number shown: evaluator version and GT version (content hash prefix).
    versions = {e: (v, h[:12]) for e, v, h in session.execute(
        select(Evaluation.id, Evaluation.evaluator_version, GtVersion.content_hash)
        .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
        .where(Evaluation.id.in_(list(by_evaluation))))} if by_evaluation else {}
    rows = []
    for evaluation_id, (s, team) in by_evaluation.items():
        row_joints = {per_joint_key: {j: per_joint[evaluation_id].get(per_joint_key, {}).get(j) for j in joints}} \
            if per_joint_key else {}
        row_metrics = {key: metrics[evaluation_id].get(key) for key in stored}
        if task_spec is not None:
            _group_values(task_spec, row_metrics, row_joints)
            row_metrics = {m.key: row_metrics.get(m.key) for m in task_spec.metrics}  # the spec's order
        ci = intervals.get(evaluation_id, {})
        rows.append({
            "submission_id": s.id, "method_name": s.method_name, "team": team, "is_baseline": s.is_baseline,
            "description": s.description, "paper_url": s.paper_url, "code_url": s.code_url,
            "extra_data": s.extra_data, "submitted_at": as_utc(s.created_at).isoformat(),
            "evaluator_version": versions[evaluation_id][0], "gt_version": versions[evaluation_id][1],
            "metrics": row_metrics,
            "ci95": {m.key: (list(ci[m.ci]) if m.ci in ci else None) for m in with_ci},
            "per_joint": row_joints,
        })
    return rows


def sort_rows(rows: list[dict], key: SortKey) -> list[dict]:
    """Stable sort; missing (NaN) metrics go last whatever the direction; ties share a rank."""
    def value(row):
        if key.metric in TEXT_SORTS:
            return row[key.metric]
        return row["metrics"].get(key.metric)

    present = [r for r in rows if value(r) is not None]
    missing = [r for r in rows if value(r) is None]
    present.sort(key=lambda r: (r["submitted_at"], r["submission_id"]))  # earlier wins ties
    present.sort(key=value, reverse=key.descending)
    ordered = present + missing
    rank, previous = 0, object()
    for position, row in enumerate(ordered, start=1):
        current = value(row)
        if current != previous or current is None:
            rank, previous = position, current
        row["rank"] = rank
    return ordered


def csv_header(rows: list[dict], task: str) -> tuple[list[str], list[str], list[str], list[tuple[str, str]]]:
    """(extra row fields, metric keys, interval keys, (metric, joint) columns) of a board's CSV."""
    extra = list(dict.fromkeys(k for row in rows for k, v in row.items()
                               if k not in _STRUCTURED and not isinstance(v, (dict, list))))
    metric_keys = [m.key for m in _metrics(task)]
    ci_keys = [m.key for m in _metrics(task) if m.ci]
    joints = fixed_joint_names(task)
    if joints is None:  # body-3d: the skeleton's joints, as build_rows found them
        joints = tuple(dict.fromkeys(j for row in rows for by_joint in row["per_joint"].values() for j in by_joint))
    found = spec(task)
    joint_columns = [(found.per_joint, j) for j in joints] if found else []
    return extra, metric_keys, ci_keys, joint_columns


def to_csv(rows: list[dict], task: str) -> str:
    """Every column of the JSON rows: card, any further row field, each metric, each interval as
    ``KEY.ci95_low`` / ``KEY.ci95_high``, each per-joint value as ``METRIC.JOINT``."""
    extra, metric_keys, ci_keys, joint_columns = csv_header(rows, task)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["rank", *CARD_FIELDS, *extra, *metric_keys,
                     *(f"{k}.ci95_{end}" for k in ci_keys for end in ("low", "high")),
                     *(f"{m}.{j}" for m, j in joint_columns)])

    def fmt(v):
        return "" if v is None else repr(v) if isinstance(v, float) else v

    for row in rows:
        intervals = [(row["ci95"].get(k) or (None, None)) for k in ci_keys]
        writer.writerow([row["rank"], *(fmt(row[f]) for f in CARD_FIELDS), *(fmt(row.get(f)) for f in extra),
                         *(fmt(row["metrics"].get(m)) for m in metric_keys),
                         *(fmt(v) for pair in intervals for v in pair),
                         *(fmt(row["per_joint"][m].get(j)) for m, j in joint_columns)])
    return buffer.getvalue()


def column_descriptions(task: str) -> list[dict]:
    """The metric columns of a task as the JSON export describes them."""
    return [{"key": m.key, "label": m.label, "title": m.title, "lower_is_better": m.lower_is_better,
             "digits": m.digits, "ci": bool(m.ci)} for m in _metrics(task)]


# Bumped after every commit in this process that changed a leaderboard (see bump_leaderboard).
_local_generation = [0]


def local_change_committed(_session=None) -> None:
    _local_generation[0] += 1


class LeaderboardCache:
    """Per-process cache of rendered leaderboards, valid while the split's version is unchanged.

    Each body remembers when its version was read (``checked``, taken before the query). It is
    served unchecked for ``ttl`` seconds, then served while a background re-check runs until
    ``stale`` seconds (:meth:`serve`), and never after that: a change any process committed at
    time t is in every body served from t + ``stale`` on. ``shared`` (a :class:`board_store.SharedBoards`) supplies bodies
    other processes rendered at the version the database shows, and receives the ones rendered
    here."""

    def __init__(self, ttl: float = 0.5, stale: float | None = None, shared=None):
        self.ttl = ttl
        self.stale = max(ttl, stale if stale is not None else 4 * ttl)
        self.shared = shared
        self._splits: dict[tuple[str, str, str], int] = {}  # splits are never deleted
        # version, body, checked, generation, the body gzipped (once per body, off the event loop)
        self._bodies: dict[tuple, tuple[int, bytes, float, int, bytes]] = {}
        self._lock = threading.Lock()
        self._refreshing: dict[tuple, Future] = {}  # board -> its running refresh

    def _key(self, challenge: str, task: str, split: str, sort: str | None, fmt: str) -> tuple | None:
        split_id = self._splits.get((challenge, task, split))
        if split_id is None or fmt not in ("json", "csv"):
            return None
        try:
            return (split_id, SortKey.parse(task, sort), fmt)
        except InvalidUpload:
            return None

    def peek(self, challenge: str, task: str, split: str, sort: str | None, fmt: str, *,
             stale_ok: bool = False, gzipped: bool = False) -> bytes | None:
        """A cached body, without touching the database: within its TTL (the fast path), or with
        ``stale_ok`` also after it, up to the staleness bound, as long as this process committed
        no change since (a local change always re-renders, so a writer reads its own writes).
        ``gzipped``: the body gzip-compressed (for a client that accepts it)."""
        key = self._key(challenge, task, split, sort, fmt)
        cached = self._bodies.get(key) if key is not None else None
        if cached is None or cached[3] != _local_generation[0]:
            return None
        if time.monotonic() - cached[2] > (self.stale if stale_ok else self.ttl):
            return None
        return cached[4] if gzipped else cached[1]

    def serve(self, executor, db: Database, challenge: str, task: str, split: str, sort: str | None,
              fmt: str, *, gzipped: bool = False) -> bytes | None:
        """A body to serve now without waiting, or None (the caller must wait for a refresh).
        Within the TTL the cached body; after it, up to the staleness bound, the cached body
        too, while a re-check starts in the background (stale-while-revalidate): a reader never
        waits for the database while a body within the bound exists."""
        body = self.peek(challenge, task, split, sort, fmt, gzipped=gzipped)
        if body is None:
            body = self.peek(challenge, task, split, sort, fmt, stale_ok=True, gzipped=gzipped)
            if body is not None:
                self.refresh(executor, db, challenge, task, split, sort, fmt)
        return body

    def refresh(self, executor, db: Database, challenge: str, task: str, split: str, sort: str | None,
                fmt: str) -> Future:
        """Re-check (and if need be re-render) a board on ``executor``; the future's result is
        ``(body, gzipped body, checked)``, ``checked`` the monotonic time before its version was
        read. At most one refresh per board runs at a time: a second caller gets the same future."""
        key = self._key(challenge, task, split, sort, fmt)
        with self._lock:
            running = self._refreshing.get(key)
            if running is not None:
                return running

            def refresh() -> tuple[bytes, bytes, float]:
                try:
                    return self.checked_render(db, challenge, task, split, sort, fmt)
                except Exception:
                    # a background re-check has no reader to tell: say it here (a waiting reader
                    # gets the error too); the stale body stops being served at the bound
                    log.warning("re-checking leaderboard %s/%s/%s failed", challenge, task, split, exc_info=True)
                    raise
                finally:
                    with self._lock:
                        self._refreshing.pop(key, None)

            future = executor.submit(refresh)
            self._refreshing[key] = future
            return future

    def render(self, db: Database, challenge: str, task: str, split: str, sort: str | None, fmt: str) -> bytes:
        return self.checked_render(db, challenge, task, split, sort, fmt)[0]

    def checked_render(self, db: Database, challenge: str, task: str, split: str, sort: str | None,
                       fmt: str) -> tuple[bytes, bytes, float]:
        """(body at the split's current version, that body gzipped, monotonic time before that
        version was read)."""
        if fmt not in ("json", "csv"):
            raise InvalidUpload("invalid format", [Problem("query", "format", repr(fmt), "'json' or 'csv'")])
        key_sort = SortKey.parse(task, sort)
        generation = _local_generation[0]
        checked = time.monotonic()  # before the version is read: the body is at least this fresh
        with db.read_session() as session:
            split_id = self._splits.get((challenge, task, split))
            if split_id is None:
                split_id = find_split(session, challenge, task, split).split_id
                self._splits[(challenge, task, split)] = split_id
            version = session.scalar(select(Split.leaderboard_version).where(Split.id == split_id))
            key = (split_id, key_sort, fmt)
            cached = self._bodies.get(key)
            if cached is not None and cached[0] == version:
                return cached[1], self._store(key, version, cached[1], checked, generation), checked
            body = self.shared.get(key, version) if self.shared is not None else None
            if body is not None:
                return body, self._store(key, version, body, checked, generation), checked
            rows = sort_rows(build_rows(session, split_id, task), key_sort)
        if fmt == "csv":
            body = to_csv(rows, task).encode()
        else:
            body = orjson.dumps({"challenge": challenge, "task": task, "split": split,
                                 "sort": f"{key_sort.metric}:{'desc' if key_sort.descending else 'asc'}",
                                 "headline": [m.key for m in _metrics(task) if m.stored],
                                 "lower_is_better": sorted(m.key for m in _metrics(task) if m.lower_is_better),
                                 "columns": column_descriptions(task), "rows": rows})
        if self.shared is not None:
            self.shared.put(key, version, body)
        return body, self._store(key, version, body, checked, generation), checked

    def _store(self, key: tuple, version: int, body: bytes, checked: float, generation: int) -> bytes:
        """Keep ``body`` unless a later re-check stored one; returns it gzipped."""
        current = self._bodies.get(key)
        # a re-check that found the same version keeps the same body object: compress it once
        packed = current[4] if current is not None and current[1] is body else gzip.compress(body, 6, mtime=0)
        with self._lock:
            current = self._bodies.get(key)
            if current is None or current[2] <= checked:  # a slower, older refresh never wins
                self._bodies[key] = (version, body, checked, generation, packed)
        return packed


def _ci_block(session: Session, wanted: bool):
    """The ``ci95`` block of the current result, extracted by the database (parsing each whole
    result document here would make the refresh after a finished evaluation slower than the
    readers' stale-body budget); ``NULL`` when the task reports no intervals."""
    if not wanted:
        return null()
    if session.get_bind().dialect.name == "postgresql":
        return cast(Evaluation.results_json, JSON)["ci95"]
    return func.json_extract(Evaluation.results_json, "$.ci95")  # SQLite's JSON1


def _intervals_of(ci) -> dict[str, tuple]:
    if isinstance(ci, (str, bytes)):
        ci = orjson.loads(ci)
    return intervals_of(ci) if isinstance(ci, dict) else {}


def available_tasks(session: Session, challenge: str) -> list[tuple[str, str]]:
    return [tuple(r) for r in session.execute(
        select(Task.kind, Split.name).join(Split, Split.task_id == Task.id)
        .join(Challenge, Challenge.id == Task.challenge_id).where(Challenge.slug == challenge)).all()]
