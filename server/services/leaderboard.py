"""Leaderboards: public, visible, evaluated submissions of one split, ranked by a headline metric.

Rows carry the method card, team, baseline flag, headline metrics (joint "total") and per-joint
metrics. Rendered responses are cached per process and keyed by the split's
``leaderboard_version``, which every change that can alter a row bumps. The version is re-read
at most every ``ttl`` seconds, in the background while the previous body is still served (changes
made by other processes, e.g. a Celery worker finishing, show up within that time plus one
refresh); changes committed by this process invalidate at once.
"""

from __future__ import annotations

import csv
import io
import logging
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass

import orjson
from sqlalchemy import and_, or_, select
from sqlalchemy.orm import Session

from evaluator.errors import Problem
from evaluator.joints import JOINT_NAMES

from ..db import Database
from ..models import Challenge, Evaluation, GtVersion, ResultRow, Split, Submission, Task, Team, as_utc
from . import tasks3d
from .catalog import find_split
from .errors import InvalidUpload

log = logging.getLogger(__name__)

# Headline metric -> stored metric name, per task. The 3D names are the evaluator's keys
# (evaluator/pose3d/evaluate.py); hand-3d headlines are root-relative unless named otherwise.
HEADLINES: dict[str, dict[str, str]] = {
    "pose-estimation": {"ap": "pose_estimation.ap", "precision": "pose_estimation.precision",
                        "recall": "pose_estimation.recall"},
    "pose-tracking": {"mota": "pose_tracking.mota", "motp": "pose_tracking.motp",
                      "precision": "pose_tracking.precision", "recall": "pose_tracking.recall"},
    "body-3d": {"mpjpe": "mpjpe", "mpjpe_root_aligned": "mpjpe_root_aligned", "pa_mpjpe": "pa_mpjpe",
                "pck3d_150": "pck3d_150", "auc3d_0_150": "auc3d_0_150"},
    "hand-3d": {"epe3d_mean": "epe3d_mean.root_relative", "epe3d_median": "epe3d_median.root_relative",
                "auc3d_20_50": "auc3d_20_50.root_relative", "epe3d_mean_absolute": "epe3d_mean.absolute",
                "epe2d_mean": "epe2d_mean.absolute"},
}
# Errors in mm / px: smaller is better, so these sort ascending unless ``:desc`` is asked for.
LOWER_IS_BETTER: dict[str, frozenset[str]] = {
    "body-3d": frozenset({"mpjpe", "mpjpe_root_aligned", "pa_mpjpe"}),
    "hand-3d": frozenset({"epe3d_mean", "epe3d_median", "epe3d_mean_absolute", "epe2d_mean"}),
}
DEFAULT_SORT = {"pose-estimation": "ap", "pose-tracking": "mota", "body-3d": "mpjpe", "hand-3d": "epe3d_mean"}
PER_JOINT = {"pose-estimation": ("ap",), "pose-tracking": ("mota",), "body-3d": ("mpjpe",), "hand-3d": ("epe3d_mean",)}
CARD_FIELDS = ("submission_id", "method_name", "team", "is_baseline", "description", "paper_url",
               "code_url", "extra_data", "submitted_at")


def lower_is_better(task: str, metric: str) -> bool:
    return metric in LOWER_IS_BETTER.get(task, ())


def fixed_joint_names(task: str) -> tuple[str, ...] | None:
    """The per-joint columns of a task, or ``None`` for body-3d (they depend on the GT's
    skeleton, so they are the joints found in the stored results)."""
    if task == "body-3d":
        return None
    if task == "hand-3d":
        return tasks3d.joint_names(task)
    return JOINT_NAMES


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
        allowed = set(HEADLINES.get(task, {})) | {"submitted_at", "method_name"}
        name, direction = split_sort(sort, DEFAULT_SORT.get(task, "submitted_at"), sorted(allowed))
        default_desc = name in HEADLINES.get(task, {}) and not lower_is_better(task, name)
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


def build_rows(session: Session, split_id: int, task: str) -> list[dict]:
    submissions = session.execute(
        select(Submission, Team.name)
        .join(Team, Team.id == Submission.team_id)
        .where(Submission.split_id == split_id, Submission.is_public.is_(True), Submission.hidden.is_(False),
               Submission.status != "cancelled", Submission.current_evaluation_id.is_not(None))
    ).all()
    by_evaluation = {s.current_evaluation_id: (s, team) for s, team in submissions}
    headlines = HEADLINES.get(task, {})
    stored_to_short = {v: k for k, v in headlines.items()}
    metrics: dict[int, dict] = {e: {} for e in by_evaluation}
    per_joint: dict[int, dict] = {e: {} for e in by_evaluation}
    wanted = {headlines[m] for m in PER_JOINT.get(task, ()) if m in headlines}
    if by_evaluation:
        # Only what a row shows: every headline's total, and per joint only the per-joint metrics.
        results = session.execute(
            select(ResultRow.evaluation_id, ResultRow.metric, ResultRow.joint, ResultRow.value)
            .where(ResultRow.evaluation_id.in_(list(by_evaluation)),
                   or_(and_(ResultRow.metric.in_(list(headlines.values())), ResultRow.joint == "total"),
                       ResultRow.metric.in_(list(wanted))))
        ).all()
        for evaluation_id, metric, joint, value in results:
            short = stored_to_short[metric]
            if joint == "total":
                metrics[evaluation_id][short] = value
            if metric in wanted and joint != "total":
                per_joint[evaluation_id].setdefault(short, {})[joint] = value
    joints = _seen_joint_names(task, {j for by_metric in per_joint.values() for js in by_metric.values() for j in js})
    # What produced each number shown: evaluator version and GT version (content hash prefix).
    versions = {e: (v, h[:12]) for e, v, h in session.execute(
        select(Evaluation.id, Evaluation.evaluator_version, GtVersion.content_hash)
        .join(GtVersion, GtVersion.id == Evaluation.gt_version_id)
        .where(Evaluation.id.in_(list(by_evaluation))))} if by_evaluation else {}
    rows = []
    for evaluation_id, (s, team) in by_evaluation.items():
        rows.append({
            "submission_id": s.id, "method_name": s.method_name, "team": team, "is_baseline": s.is_baseline,
            "description": s.description, "paper_url": s.paper_url, "code_url": s.code_url,
            "extra_data": s.extra_data, "submitted_at": as_utc(s.created_at).isoformat(),
            "evaluator_version": versions[evaluation_id][0], "gt_version": versions[evaluation_id][1],
            "metrics": {name: metrics[evaluation_id].get(name) for name in headlines},
            "per_joint": {name: {j: per_joint[evaluation_id].get(name, {}).get(j) for j in joints}
                          for name in PER_JOINT.get(task, ())},
        })
    return rows


def sort_rows(rows: list[dict], key: SortKey) -> list[dict]:
    """Stable sort; missing (NaN) metrics go last whatever the direction; ties share a rank."""
    def value(row):
        if key.metric in ("submitted_at", "method_name"):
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


def to_csv(rows: list[dict], task: str) -> str:
    headline = list(HEADLINES.get(task, {}))
    joints = fixed_joint_names(task)
    if joints is None:  # body-3d: the skeleton's joints, as build_rows found them
        joints = tuple(dict.fromkeys(j for row in rows for by_joint in row["per_joint"].values() for j in by_joint))
    joint_columns = [(m, j) for m in PER_JOINT.get(task, ()) for j in joints]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["rank", *CARD_FIELDS, *headline, *(f"{m}.{j}" for m, j in joint_columns)])
    for row in rows:
        def fmt(v):
            return "" if v is None else repr(v) if isinstance(v, float) else v
        writer.writerow([row["rank"], *(fmt(row[f]) for f in CARD_FIELDS),
                         *(fmt(row["metrics"].get(m)) for m in headline),
                         *(fmt(row["per_joint"][m].get(j)) for m, j in joint_columns)])
    return buffer.getvalue()


# Bumped after every commit in this process that changed a leaderboard (see bump_leaderboard).
_local_generation = [0]


def local_change_committed(_session=None) -> None:
    _local_generation[0] += 1


class LeaderboardCache:
    """Per-process cache of rendered leaderboards, valid while the split's version is unchanged."""

    def __init__(self, ttl: float = 0.5):
        self.ttl = ttl
        self._splits: dict[tuple[str, str, str], int] = {}  # splits are never deleted
        self._bodies: dict[tuple, tuple[int, bytes, float, int]] = {}  # version, body, checked, generation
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
             stale_ok: bool = False) -> bytes | None:
        """A cached body, without touching the database: within its TTL (the fast path), or with
        ``stale_ok`` also after it, as long as this process committed no change since (a local
        change always re-renders, so a writer reads its own writes)."""
        key = self._key(challenge, task, split, sort, fmt)
        cached = self._bodies.get(key) if key is not None else None
        if cached is None or cached[3] != _local_generation[0]:
            return None
        if not stale_ok and time.monotonic() - cached[2] > self.ttl:
            return None
        return cached[1]

    def refresh(self, executor, db: Database, challenge: str, task: str, split: str, sort: str | None,
                fmt: str) -> Future:
        """Re-render a board on ``executor``; the future's result is the body. At most one refresh
        per board runs at a time: a second caller gets the same future."""
        key = self._key(challenge, task, split, sort, fmt)
        with self._lock:
            running = self._refreshing.get(key)
            if running is not None:
                return running

            def refresh() -> bytes:
                try:
                    return self.render(db, challenge, task, split, sort, fmt)
                finally:
                    with self._lock:
                        self._refreshing.pop(key, None)

            future = executor.submit(refresh)
            self._refreshing[key] = future
            return future

    def render(self, db: Database, challenge: str, task: str, split: str, sort: str | None, fmt: str) -> bytes:
        if fmt not in ("json", "csv"):
            raise InvalidUpload("invalid format", [Problem("query", "format", repr(fmt), "'json' or 'csv'")])
        key_sort = SortKey.parse(task, sort)
        generation = _local_generation[0]
        with db.read_session() as session:
            split_id = self._splits.get((challenge, task, split))
            if split_id is None:
                split_id = find_split(session, challenge, task, split).split_id
                self._splits[(challenge, task, split)] = split_id
            version = session.scalar(select(Split.leaderboard_version).where(Split.id == split_id))
            key = (split_id, key_sort, fmt)
            cached = self._bodies.get(key)
            if cached is not None and cached[0] == version:
                self._bodies[key] = (version, cached[1], time.monotonic(), generation)
                return cached[1]
            rows = sort_rows(build_rows(session, split_id, task), key_sort)
        if fmt == "csv":
            body = to_csv(rows, task).encode()
        else:
            body = orjson.dumps({"challenge": challenge, "task": task, "split": split,
                                 "sort": f"{key_sort.metric}:{'desc' if key_sort.descending else 'asc'}",
                                 "headline": list(HEADLINES.get(task, {})),
                                 "lower_is_better": sorted(LOWER_IS_BETTER.get(task, ())), "rows": rows})
        with self._lock:
            self._bodies[key] = (version, body, time.monotonic(), generation)
        return body


def leaderboard_rows(db: Database, challenge: str, task: str, split: str, sort: str | None = None) -> list[dict]:
    """Uncached rows, for web pages and scripts."""
    with db.read_session() as session:
        ref = find_split(session, challenge, task, split)
        return sort_rows(build_rows(session, ref.split_id, task), SortKey.parse(task, sort))


def available_tasks(session: Session, challenge: str) -> list[tuple[str, str]]:
    return [tuple(r) for r in session.execute(
        select(Task.kind, Split.name).join(Split, Split.task_id == Task.id)
        .join(Challenge, Challenge.id == Task.challenge_id).where(Challenge.slug == challenge)).all()]
