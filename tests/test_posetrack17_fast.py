"""The PoseTrack 2017 reader's fast path builds exactly what the precise reader builds, and
leaves every file it does not take to the precise reader (issue 16.3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_convert_roundtrip import sequence17

from evaluator.errors import Report
from evaluator.formats.jsonio import gc_paused
from evaluator.formats.posetrack17 import read_posetrack17, read_posetrack17_precise
from evaluator.formats.posetrack17_fast import read_fast

FIELDS = ("image_ids", "frame_ids", "is_labeled", "person_frame", "track_ids", "keypoints", "visibility",
          "joint_scores", "person_scores", "head_boxes", "boxes")
PT17 = Path(__file__).parent / "data" / "poseval" / "basic_pt17"


def both(doc, role):
    fast_report, slow_report = Report(), Report()
    fast = read_posetrack17(doc, "f.json", "000007_mpii_test", fast_report, role=role)
    slow = read_posetrack17_precise(doc, "f.json", "000007_mpii_test", slow_report, role=role)
    return (fast, fast_report), (slow, slow_report)


def assert_same(doc, role):
    (fast, fast_report), (slow, slow_report) = both(doc, role)
    assert fast_report.problems == slow_report.problems
    assert (fast is None) == (slow is None)
    if fast is not None:
        for field in FIELDS:
            a, b = getattr(fast, field), getattr(slow, field)
            assert a.dtype == b.dtype and a.shape == b.shape, field
            np.testing.assert_array_equal(a, b, err_msg=field)
        assert fast.file_names == slow.file_names and fast.has_occlusion_flags == slow.has_occlusion_flags
        assert all(len(x) == len(y) and all(np.array_equal(p, q) for p, q in zip(x, y))
                   for x, y in zip(fast.ignore_regions, slow.ignore_regions))


@pytest.mark.parametrize("role", ["gt", "pred"])
def test_conformance_files_take_the_fast_path_and_agree(role):
    for path in sorted((PT17 / role).glob("*.json")):
        doc = json.loads(path.read_text())
        assert read_fast(doc["annolist"], role == "gt") is not None, path
        assert_same(doc, role)


def unwrap(doc):
    """The same file with bare scalars instead of one-element lists."""
    if isinstance(doc, dict):
        return {k: (v[0] if isinstance(v, list) and len(v) == 1 and not isinstance(v[0], (dict, list)) else unwrap(v))
                for k, v in doc.items()}
    if isinstance(doc, list):
        return [unwrap(v) for v in doc]
    return doc


@settings(max_examples=60, deadline=None)
@given(doc=sequence17(False), bare=st.booleans(), drop_ids=st.booleans())
def test_generated_predictions_agree(doc, bare, drop_ids):
    if drop_ids:
        for frame in doc["annolist"]:
            for rect in frame["annorect"]:
                rect.pop("track_id")
    assert_same(unwrap(doc) if bare else doc, "pred")


@settings(max_examples=60, deadline=None)
@given(doc=sequence17(True))
def test_generated_gt_agrees(doc):
    assert_same(doc, "gt")


def base(role="pred"):
    """A conformance file whose first two frames hold two persons or more."""
    doc = json.loads(sorted((PT17 / role).glob("*.json"))[0].read_text())
    doc["annolist"].sort(key=lambda frame: len(frame["annorect"]) < 2)
    return doc


def rect(d, r=0, f=0):
    return d["annolist"][f]["annorect"][r]


def point(d, p=0, r=0):
    return rect(d, r)["annopoints"][0]["point"][p]


MUTATIONS = {
    "negative track id": lambda d: rect(d).update(track_id=[-1]),
    "float track id": lambda d: rect(d).update(track_id=[1.0]),
    "boolean track id": lambda d: rect(d).update(track_id=[True]),
    "null track id": lambda d: rect(d).update(track_id=None),
    "wrapped null track id": lambda d: rect(d).update(track_id=[None]),
    "no track id": lambda d: rect(d).pop("track_id"),
    "duplicate track id": lambda d: rect(d, 1).update(track_id=rect(d)["track_id"]),
    "same track id, another frame": lambda d: (rect(d).update(track_id=[9999]), rect(d, 0, 1).update(track_id=[9999])),
    "joint id out of range": lambda d: point(d).update(id=[15]),
    "boolean joint id": lambda d: point(d).update(id=[True]),
    "joint twice": lambda d: point(d, 1).update(id=point(d)["id"]),
    "string x": lambda d: point(d).update(x=["1"]),
    "boolean x among numbers": lambda d: point(d).update(x=[True]),
    "bare x among wrapped ones": lambda d: point(d).update(x=point(d)["x"][0]),
    "nested x": lambda d: point(d).update(x=[point(d)["x"]]),
    "empty x": lambda d: point(d).update(x=[]),
    "empty x, two-element y": lambda d: point(d).update(x=[], y=[1.0, 2.0]),
    "missing y": lambda d: point(d).pop("y"),
    "missing id": lambda d: point(d).pop("id"),
    "bare boolean score": lambda d: point(d).update(score=True),
    "wrapped boolean joint score": lambda d: point(d).update(score=[False]),
    "null joint score": lambda d: point(d).update(score=None),
    "string is_visible": lambda d: point(d).update(is_visible=["no"]),
    "boolean is_visible": lambda d: point(d).update(is_visible=[False]),
    "null score": lambda d: rect(d).update(score=None),
    "string person score": lambda d: rect(d).update(score=["high"]),
    "boolean person score": lambda d: rect(d).update(score=[True]),
    "point not an object": lambda d: rect(d)["annopoints"][0]["point"].append(3),
    "no point list": lambda d: rect(d)["annopoints"][0].pop("point"),
    "empty point list": lambda d: rect(d)["annopoints"][0].update(point=[]),
    "frame not an object": lambda d: d["annolist"].append([]),
    "no image name": lambda d: d["annolist"][0].update(image=[{}]),
    "annorect null": lambda d: d["annolist"][0].update(annorect=None),
    "rect not an object": lambda d: d["annolist"][0]["annorect"].append("person"),
    "two-element x": lambda d: point(d).update(x=[1, 2]),
    "head box": lambda d: rect(d).update(x1=[1.0], y1=[2.0], x2=[30], y2=[40.5]),
    "bare head box": lambda d: rect(d).update(x1=1.0, y1=2.0, x2=30, y2=40.5),
    "empty head box": lambda d: rect(d).update(x1=[1.0], y1=[2.0], x2=[1.0], y2=[2.0]),
    "string head corner": lambda d: rect(d).update(x1=["1"], y1=[2.0], x2=[30], y2=[40.5]),
    "boolean head corner": lambda d: rect(d).update(x1=[True], y1=[2.0], x2=[30], y2=[40.5]),
    "three head corners": lambda d: (rect(d).update(x1=[1.0], y1=[2.0], x2=[30]), rect(d).pop("y2", None)),
    "person box": lambda d: rect(d).update(bbox=[1, 2.5, 30, 40]),
    "null person box": lambda d: rect(d).update(bbox=None),
    "wrapped person box": lambda d: rect(d).update(bbox=[[1], [2.5], [30], [40]]),
    "boolean in person box": lambda d: rect(d).update(bbox=[True, 2.5, 30, 40]),
    "short person box": lambda d: rect(d).update(bbox=[1, 2.5, 30]),
    "is_labeled flag": lambda d: d["annolist"][0].update(is_labeled=[0]),
    "ignore region": lambda d: d["annolist"][0].update(ignore_regions=[{"point": [{"x": [1], "y": [2.5]}]}]),
    "bad ignore region": lambda d: d["annolist"][0].update(ignore_regions=[{"point": [{"x": ["1"], "y": [2.5]}]}]),
}


@pytest.mark.parametrize("role", ["gt", "pred"])
@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_mutated_files_agree(name, role):
    doc = base(role)
    MUTATIONS[name](doc)
    assert_same(doc, role)


# Valid files the fast path leaves to the precise reader (only slower): a field wrapped in some
# places and bare in others, a wrapped null, and prediction fields the precise reader ignores.
PRECISE_ONLY = {"bare x among wrapped ones", "bare head box", "wrapped null track id", "string is_visible",
                "boolean head corner", "string head corner"}


@pytest.mark.parametrize("role", ["gt", "pred"])
def test_valid_mutations_take_the_fast_path(role):
    taken = set()
    for name, mutate in MUTATIONS.items():
        doc = base(role)
        mutate(doc)
        valid = read_posetrack17_precise(doc, "f.json", "s", Report(), role=role) is not None
        if read_fast(doc["annolist"], role == "gt") is not None:
            assert valid or name == "bad ignore region", name  # regions: read by the precise code
            taken.add(name)
        elif valid:
            assert name in PRECISE_ONLY, name
    assert {"head box", "person box", "null person box", "boolean is_visible", "null score",
            "null joint score", "ignore region", "is_labeled flag", "same track id, another frame",
            "empty point list", "no point list"} <= taken


def test_a_boolean_among_numbers_needs_no_byte_scan():
    """The fast path checks types exactly, so a JSON ``true`` in a list is an error even when
    the reader is called on a parsed document (no file text to scan)."""
    doc = base()
    point(doc).update(x=[True])
    report = Report()
    assert read_posetrack17(doc, "f.json", "000007_mpii_test", report, role="pred") is None
    assert [p.path for p in report.errors] == ["annolist[0].annorect[0].annopoints[0].point[0].x/y"]
    assert "boolean" in report.errors[0].found


def test_gc_paused_restores_the_collector_state():
    import gc

    assert gc.isenabled()
    with pytest.raises(RuntimeError), gc_paused():
        assert not gc.isenabled()
        raise RuntimeError
    assert gc.isenabled()
    gc.disable()
    try:
        with gc_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()
