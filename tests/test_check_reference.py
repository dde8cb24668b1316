"""Pure comparison of results against reference scores (evaluator.reference_check)."""

from __future__ import annotations

import pytest

from evaluator.reference_check import compare, flatten

REFERENCE = {
    "evaluator_version": "0.1.0",
    "protocol": "posetrack",
    "baselines": {
        "ljpa": {"pose_estimation": {"ap": {"head_top": 71.25, "total": 60.5}},
                 "pose_tracking": {"mota": {"total": -12.0}}},
        "argmax": {"pose_estimation": {"ap": {"total": None}}},
    },
}


def _with(path: str, value):
    import copy

    doc = copy.deepcopy(REFERENCE)
    node = doc
    *parents, last = path.split(".")
    for key in parents:
        node = node[key]
    node[last] = value
    return doc


def test_flatten_names_nested_keys_and_list_items():
    assert flatten({"a": {"b": [1, 2]}, "c": {}}) == {"a.b[0]": 1, "a.b[1]": 2, "c": {}}


def test_identical_documents_have_no_drift():
    result = compare(REFERENCE, REFERENCE)
    assert result.ok
    assert result.compared == 5


def test_difference_within_tolerance_passes():
    assert compare(REFERENCE, _with("baselines.ljpa.pose_estimation.ap.total", 60.5 + 5e-7)).ok


def test_difference_beyond_tolerance_is_named_with_both_values():
    result = compare(REFERENCE, _with("baselines.ljpa.pose_estimation.ap.total", 60.75))
    assert [d.path for d in result.drifts] == ["baselines.ljpa.pose_estimation.ap.total"]
    drift = result.drifts[0]
    assert (drift.reference, drift.result, drift.difference) == (60.5, 60.75, 0.25)
    assert str(drift) == "baselines.ljpa.pose_estimation.ap.total: reference 60.5, result 60.75, difference +0.25"


def test_every_drifted_metric_is_reported():
    doc = _with("baselines.ljpa.pose_estimation.ap.head_top", 70.0)
    doc["baselines"]["ljpa"]["pose_tracking"]["mota"]["total"] = -11.0
    result = compare(REFERENCE, doc, tolerance=0.5)
    assert sorted(d.path for d in result.drifts) == [
        "baselines.ljpa.pose_estimation.ap.head_top",
        "baselines.ljpa.pose_tracking.mota.total",
    ]


def test_missing_metric_drifts():
    doc = _with("baselines.ljpa.pose_estimation.ap", {"total": 60.5})
    result = compare(REFERENCE, doc)
    assert [(d.path, d.missing) for d in result.drifts] == [("baselines.ljpa.pose_estimation.ap.head_top", True)]


def test_null_matches_only_null():
    assert not compare(REFERENCE, _with("baselines.argmax.pose_estimation.ap.total", 0.0)).ok
    assert compare(_with("baselines.argmax.pose_estimation.ap.total", float("nan")),
                   _with("baselines.argmax.pose_estimation.ap.total", float("nan"))).ok


def test_changed_protocol_string_drifts():
    result = compare(REFERENCE, _with("protocol", "poseval"))
    assert [d.path for d in result.drifts] == ["protocol"]


def test_evaluator_version_change_is_a_note_not_a_drift():
    result = compare(REFERENCE, _with("evaluator_version", "0.2.0"))
    assert result.ok
    assert [d.path for d in result.metadata_changes] == ["evaluator_version"]


def test_new_metrics_in_results_are_listed_not_drift():
    doc = _with("baselines.ljpa.pose_tracking.motp", {"total": 80.0})
    result = compare(REFERENCE, doc)
    assert result.ok
    assert result.new_paths == ("baselines.ljpa.pose_tracking.motp.total",)


def test_negative_tolerance_is_rejected():
    with pytest.raises(ValueError, match="tolerance"):
        compare(REFERENCE, REFERENCE, tolerance=-1.0)
