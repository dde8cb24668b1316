"""Typed, mergeable per-sequence statistics: what ``evaluate.batch_stats`` computes and
``results.finalize`` turns into the result document.

A :class:`SequenceRecord` holds one sequence's statistics, one field per metric, each of a type
from ``evaluator.metrics`` that knows how to merge and serialise itself (``metrics.mergeable``).
A :class:`SequenceStats` is the records of several sequences (sorted by name) with the protocol,
tasks and threshold they were computed under; it serialises to bytes, so a server can map
sequences over workers and reduce the merged statistics to the same numbers as one process.
Adding a metric: a module in ``evaluator/metrics`` with its statistics type, one field here.
"""

from __future__ import annotations

import dataclasses
import io
import json
import typing
from collections.abc import Iterable
from collections.abc import Sequence as Seq
from dataclasses import dataclass

import numpy as np

from . import __version__
from .matching import THRESHOLD
from .metrics.clear_mot import MotCounts
from .metrics.hota import HotaStats
from .metrics.hota_pt21 import Pt21HotaStats
from .metrics.idf1 import IdStats
from .metrics.inputs import DetectionInput
from .metrics.oks_stats import OksStats
from .metrics.pckh import PckhCounts
from .metrics.trajectories import TrajectoryCounts

THRESHOLDS = np.round(np.arange(0.0, 0.96, 0.05), 2)  # person-score thresholds of the MOTA sweep
DEFAULT_BOOTSTRAP = 1000  # resamples of the ci95 intervals, for the CLI, the server and the API alike
STANDARD_GATE = 0.5  # HOTA and IDF1 are defined with the 0.5 gate


@dataclass(frozen=True, eq=False)
class SequenceRecord:
    """Statistics of one sequence (or, merged, of several); None: not computed (task or
    ``--basic``), or for the ``*_occlusion`` fields, a GT without occlusion flags."""

    occlusion: bool  # the GT flags occluded joints (the occlusion-aware variants apply)
    detections: DetectionInput | None = None  # AP
    detections_occlusion: DetectionInput | None = None  # occlusion-aware AP
    pckh: PckhCounts | None = None
    pckh_occlusion: PckhCounts | None = None
    oks: OksStats | None = None  # OKS-AP
    mot: MotCounts | None = None  # CLEAR MOT, (1, 15)
    mot_occlusion: MotCounts | None = None  # occlusion-aware CLEAR MOT, (1, 15)
    mota_sweep: MotCounts | None = None  # CLEAR MOT at every person-score threshold, (T, 15)
    trajectories: TrajectoryCounts | None = None  # MT / PT / ML / FM
    hota: HotaStats | None = None
    idf1: IdStats | None = None
    posetrack21_hota: Pt21HotaStats | None = None  # the PoseTrack21 kit's HOTA (PoseTrack21 GT only)


def _statistics_types() -> dict[str, typing.Any]:
    """Field name -> statistics type of every ``SequenceRecord`` field but ``occlusion``."""
    hints = typing.get_type_hints(SequenceRecord)
    out = {}
    for f in dataclasses.fields(SequenceRecord):
        if f.name != "occlusion":
            out[f.name] = next(t for t in typing.get_args(hints[f.name]) if t is not type(None))
    return out


STATISTICS = _statistics_types()


def merge_records(records: Seq[SequenceRecord]) -> SequenceRecord:
    """The statistics of all records together (a field is kept only when every record has it)."""
    values: dict = {"occlusion": bool(records) and all(r.occlusion for r in records)}
    for name, kind in STATISTICS.items():
        items = [getattr(r, name) for r in records]
        if items and all(item is not None for item in items):
            values[name] = kind.merge(items)
    return SequenceRecord(**values)


def _record_arrays(record: SequenceRecord) -> dict[str, np.ndarray]:
    out = {"occlusion": np.array(record.occlusion)}
    for name in STATISTICS:
        value = getattr(record, name)
        if value is not None:
            out.update({f"{name}.{key}": array for key, array in value.to_arrays().items()})
    return out


def _record_of(arrays: dict[str, np.ndarray]) -> SequenceRecord:
    parts: dict[str, dict[str, np.ndarray]] = {}
    for key, array in arrays.items():
        if key != "occlusion":
            name, sub = key.split(".", 1)
            parts.setdefault(name, {})[sub] = array
    unknown = sorted(set(parts) - set(STATISTICS))
    if unknown:
        raise ValueError(f"serialised statistics: unknown field(s) {unknown}; expected some of {sorted(STATISTICS)}")
    return SequenceRecord(
        occlusion=bool(arrays["occlusion"]), **{n: STATISTICS[n].from_arrays(a) for n, a in parts.items()}
    )


@dataclass(frozen=True, eq=False)
class SequenceStats:
    """Mergeable statistics of one or more sequences (records kept sorted by name)."""

    protocol: str
    tasks: tuple[str, ...]
    names: tuple[str, ...] = ()
    records: tuple[SequenceRecord, ...] = ()
    threshold: float = THRESHOLD

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "records", tuple(self.records))
        if len(self.names) != len(self.records):
            raise ValueError(f"{len(self.names)} sequence names for {len(self.records)} records")

    @property
    def extended(self) -> bool:
        """Whether the records hold the extended metrics (``batch_stats(extended=True)``)."""
        first = self.records[0] if self.records else None
        return first is not None and (first.hota is not None or first.oks is not None)

    def to_bytes(self) -> bytes:
        """An ``.npz`` archive: the records' arrays grouped by field (``g<j>.data``, every record's
        array of field j flattened and concatenated; ``g<j>.shape`` and ``g<j>.record``, each
        one's shape and record index), the rest as JSON. Grouping keeps the archive a few dozen
        members whatever the number of sequences (one member per array made 1,700 sequences
        about 85,000 members: slow to write and read, and large)."""
        groups: dict[tuple[str, str, int], list[tuple[int, np.ndarray]]] = {}
        for i, rec in enumerate(self.records):
            for key, value in _record_arrays(rec).items():
                array = np.asarray(value)
                groups.setdefault((key, array.dtype.str, array.ndim), []).append((i, array))
        arrays: dict[str, typing.Any] = {}  # savez's keyword arguments
        layout = []
        for j, ((key, dtype, ndim), members) in enumerate(groups.items()):
            arrays[f"g{j}.data"] = np.concatenate([a.ravel() for _, a in members]).astype(dtype, copy=False)
            arrays[f"g{j}.shape"] = np.array([a.shape for _, a in members], dtype=np.int64).reshape(len(members), ndim)
            arrays[f"g{j}.record"] = np.array([i for i, _ in members], dtype=np.int64)
            layout.append(key)
        meta = {
            "protocol": self.protocol, "tasks": list(self.tasks), "names": list(self.names), "version": __version__,
            "threshold": self.threshold, "groups": layout,
        }
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)  # mostly small counts in float64: deflate shrinks them ~10x
        return buffer.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> SequenceStats:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            meta = json.loads(npz["__meta__"].tobytes().decode())
            per_record: list[dict[str, np.ndarray]] = [{} for _ in meta["names"]]
            for j, key in enumerate(meta.get("groups", [])):
                flat, shapes, owners = npz[f"g{j}.data"], npz[f"g{j}.shape"], npz[f"g{j}.record"]
                ends = np.cumsum(np.prod(shapes, axis=1, dtype=np.int64))
                for k, owner in enumerate(owners.tolist()):
                    start = int(ends[k - 1]) if k else 0
                    per_record[owner][key] = flat[start:int(ends[k])].reshape(tuple(shapes[k].tolist()))
            for member in npz.files:
                if "/" in member:  # one member per array: the layout of earlier versions
                    i, name = member.split("/", 1)
                    per_record[int(i)][name] = npz[member]
        records = [_record_of(arrays) for arrays in per_record]
        return cls(meta["protocol"], tuple(meta["tasks"]), tuple(meta["names"]), tuple(records), float(meta["threshold"]))


def merge_stats(parts: Iterable[SequenceStats]) -> SequenceStats:
    """One ``SequenceStats`` of several parts of the same evaluation (disjoint sequences)."""
    parts = list(parts)
    if not parts:
        raise ValueError("merge_stats needs at least one SequenceStats")
    protocol, tasks, threshold = parts[0].protocol, parts[0].tasks, parts[0].threshold
    for p in parts[1:]:
        if (p.protocol, p.tasks, p.threshold) != (protocol, tasks, threshold):
            raise ValueError("cannot merge statistics of different protocols, tasks or thresholds")
    items = sorted(((n, r) for p in parts for n, r in zip(p.names, p.records)), key=lambda item: item[0])
    names = [n for n, _ in items]
    if len(set(names)) != len(names):
        raise ValueError("a sequence appears in more than one part")
    return SequenceStats(protocol, tasks, tuple(names), tuple(r for _, r in items), threshold)


def sequence_rows(records: Seq[SequenceRecord], name: str) -> MotCounts:
    """The (S, ...) per-sequence rows of a ``MotCounts`` field, sequences in record order."""
    counts = [getattr(r, name) for r in records]
    return MotCounts(*(np.concatenate([getattr(c, f) for c in counts]) for f in MotCounts.FIELDS))
