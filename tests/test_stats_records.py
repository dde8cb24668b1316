"""Typed per-sequence statistics: every field's type merges and serialises itself, and a
serialised round trip (what the server's chord sends between workers) loses nothing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import data_path

from evaluator.evaluate import batch_stats
from evaluator.formats import load_collection
from evaluator.stats import STATISTICS, SequenceRecord, SequenceStats, merge_records


@pytest.fixture(scope="module")
def stats() -> SequenceStats:
    folder = data_path("poseval", "basic")
    gt, _ = load_collection(folder / "gt", "gt")
    pred, _ = load_collection(folder / "pred", "pred")
    return batch_stats([(gt[n], pred.get(n)) for n in sorted(gt)], protocol="posetrack")


def test_every_field_but_occlusion_has_a_mergeable_serialisable_type():
    names = [f.name for f in dataclasses.fields(SequenceRecord)]
    assert set(STATISTICS) == set(names) - {"occlusion"}
    for kind in STATISTICS.values():
        assert callable(kind.merge) and callable(kind.from_arrays) and callable(kind.to_arrays)


def _arrays(record: SequenceRecord) -> dict[str, np.ndarray]:
    out = {"occlusion": np.array(record.occlusion)}
    for name in STATISTICS:
        value = getattr(record, name)
        if value is not None:
            out.update({f"{name}.{k}": v for k, v in value.to_arrays().items()})
    return out


def test_bytes_round_trip_keeps_every_array(stats):
    assert stats.extended and all(getattr(stats.records[0], n) is not None for n in ("detections", "oks", "hota"))
    back = SequenceStats.from_bytes(stats.to_bytes())
    assert (back.protocol, back.tasks, back.names, back.threshold) == (stats.protocol, stats.tasks, stats.names, stats.threshold)
    for a, b in zip(stats.records, back.records):
        left, right = _arrays(a), _arrays(b)
        assert left.keys() == right.keys()
        for key in left:
            assert left[key].dtype == right[key].dtype and np.array_equal(left[key], right[key]), key
        assert b.detections.joint.dtype == np.intp  # sent as int8, restored as an index


def test_merging_keeps_only_fields_every_record_has(stats):
    first, second = stats.records[:2]
    partial = dataclasses.replace(second, hota=None)
    merged = merge_records([first, partial])
    assert merged.hota is None and merged.idf1 is not None
    assert merged.detections.joint.size == first.detections.joint.size + second.detections.joint.size
    np.testing.assert_array_equal(merged.mot.objects, first.mot.objects + second.mot.objects)


def test_unknown_serialised_field_is_an_error_naming_it(stats):
    import io

    with np.load(io.BytesIO(stats.to_bytes())) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["0/bogus.x"] = np.zeros(1)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    with pytest.raises(ValueError, match=r"unknown field.*bogus"):
        SequenceStats.from_bytes(buffer.getvalue())
