"""The parts of a stored evaluator result that pages show beyond the leaderboard service's rows:
HOTA / IDF1 totals, bootstrap confidence intervals, the MOTA-vs-score-threshold curve and the
per-sequence headline numbers (for the difficulty ranking).

Numbers are read from ``Evaluation.results_json`` exactly as the evaluator wrote them; nothing is
recomputed here. A finished evaluation's JSON only changes when it is re-run, which also changes
``finished_at``, so summaries are cached per process on (evaluation id, finished_at) and a new
leaderboard version only parses the results it has not seen.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import orjson
from sqlalchemy import select

from ..db import Database
from ..models import Evaluation, Submission
from ..tasks import TASKS, is_3d


@dataclass(frozen=True)
class ThresholdCurve:
    """``pose_tracking.mota_vs_threshold``: MOTA (%) at every person-score threshold."""

    thresholds: tuple[float, ...]
    mota: tuple[float | None, ...]
    best_threshold: float | None
    best_mota: float | None
    mean_mota: float | None


@dataclass(frozen=True)
class ResultSummary:
    hota: float | None = None
    idf1: float | None = None
    ci95: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)
    ci_level: float | None = None
    curve: ThresholdCurve | None = None
    sequence_metric: str = ""
    per_sequence: dict[str, float | None] = field(default_factory=dict)


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and value == value else None


def _per_sequence_3d(results: dict) -> tuple[str, dict[str, float | None]]:
    """A 3D result's per-sequence value of the task's per-joint headline (``mpjpe`` for body-3d,
    root-relative ``epe3d_mean`` for hand-3d), read from the evaluator's ``per_sequence``."""
    task_spec = TASKS[results["task"]]
    metric = task_spec.per_joint
    path = task_spec.metric(metric).stored.split(".")
    out = {}
    for name, seq in (results.get("per_sequence") or {}).items():
        node = seq
        for key in path:
            node = node.get(key) if isinstance(node, dict) else None
        out[name] = _number(node.get("total")) if isinstance(node, dict) else None
    return metric, out


def intervals_of(ci: dict) -> dict[str, tuple[float | None, float | None]]:
    """The [low, high] pairs of an evaluator ``ci95`` block (its ``level`` left out)."""
    return {key: (_number(pair[0]), _number(pair[1])) for key, pair in ci.items()
            if isinstance(pair, list) and len(pair) == 2}


def summarize(results: dict) -> ResultSummary:
    """Pick the displayed extras out of one evaluator result document (missing parts stay empty)."""
    if is_3d(results.get("task", "")):
        metric, per_sequence = _per_sequence_3d(results)
        return ResultSummary(sequence_metric=metric, per_sequence=per_sequence)
    tracking = results.get("pose_tracking") or {}
    hota = ((tracking.get("hota") or {}).get("hota") or {}).get("total")
    idf1 = ((tracking.get("idf1") or {}).get("idf1") or {}).get("total")
    ci = results.get("ci95") or {}
    intervals = intervals_of(ci)
    curve = None
    sweep = tracking.get("mota_vs_threshold")
    if isinstance(sweep, dict) and sweep.get("thresholds"):
        curve = ThresholdCurve(tuple(float(t) for t in sweep["thresholds"]),
                               tuple(_number(m) for m in sweep.get("mota", ())),
                               _number(sweep.get("best_threshold")), _number(sweep.get("best_mota")),
                               _number(sweep.get("mean_mota")))
    analysis = results.get("analysis") or {}
    metric = analysis.get("ranked_by") or ""
    per_sequence = {entry["sequence"]: _number(entry.get(metric)) for entry in analysis.get("difficulty_ranking") or ()
                    if isinstance(entry, dict) and "sequence" in entry}
    return ResultSummary(_number(hota), _number(idf1), intervals, _number(ci.get("level")), curve, metric, per_sequence)


class SummaryCache:
    """Per-process summaries of the current evaluation of submissions, keyed by (database URL,
    submission id)."""

    def __init__(self):
        self._items: dict[tuple[str, int], tuple[tuple[int, object], ResultSummary]] = {}
        self._lock = threading.Lock()

    def for_split(self, db: Database, split_id: int) -> dict[int, ResultSummary]:
        """Summaries of every evaluated submission of the split (the board picks its rows)."""
        with db.read_session() as session:
            stamps = session.execute(
                select(Submission.id, Evaluation.id, Evaluation.finished_at)
                .join(Evaluation, Evaluation.id == Submission.current_evaluation_id)
                .where(Submission.split_id == split_id)).all()
            stale = [(sid, (eid, finished)) for sid, eid, finished in stamps
                     if self._items.get((db.url, sid), (None,))[0] != (eid, finished)]
            fresh: dict[tuple[str, int], tuple[tuple[int, object], ResultSummary]] = {}
            for start in range(0, len(stale), 500):  # bounded IN lists
                chunk = dict(stale[start:start + 500])
                evaluation_ids = {eid: sid for sid, (eid, _) in chunk.items()}
                for eid, text in session.execute(select(Evaluation.id, Evaluation.results_json)
                                                 .where(Evaluation.id.in_(list(evaluation_ids)))).all():
                    sid = evaluation_ids[eid]
                    fresh[(db.url, sid)] = (chunk[sid], summarize(orjson.loads(text)) if text else ResultSummary())
        with self._lock:
            self._items.update(fresh)
            return {sid: self._items[(db.url, sid)][1] for sid, _, _ in stamps if (db.url, sid) in self._items}


SUMMARIES = SummaryCache()
