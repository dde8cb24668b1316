"""The PoseTrack 2017 reader's fast path builds exactly what the precise reader builds, and
leaves every file it does not take to the precise reader (issue 16.3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluator.errors import Report
from evaluator.formats.posetrack17 import read_posetrack17
from evaluator.formats.posetrack17_fast import read_fast
from test_convert_roundtrip import sequence17

FIELDS = ("image_ids", "frame_ids", "is_labeled", "person_frame", "track_ids", "keypoints", "visibility",
          "joint_scores", "person_scores", "head_boxes", "boxes")
PT17 = Path(__file__).parent / "data" / "poseval" / "basic_pt17"


def both(doc, role):
    fast_report, slow_report = Report(), Report()
    fast = read_posetrack17(doc, "f.json", "000007_mpii_test", fast_report, role=role)
    slow = read_posetrack17(doc, "f.json", "000007_mpii_test", slow_report, role=role, exact_types=True)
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


def base():
    return json.loads(sorted((PT17 / "pred").glob("*.json"))[0].read_text())


MUTATIONS = {
    "negative track id": lambda d: d["annolist"][0]["annorect"][0].update(track_id=[-1]),
    "float track id": lambda d: d["annolist"][0]["annorect"][0].update(track_id=[1.0]),
    "duplicate track id": lambda d: d["annolist"][0]["annorect"][1].update(track_id=d["annolist"][0]["annorect"][0]["track_id"]),
    "joint id out of range": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0].update(id=[15]),
    "joint twice": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][1].update(
        id=d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0]["id"]),
    "string x": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0].update(x=["1"]),
    "missing y": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0].pop("y"),
    "bare boolean score": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0].update(score=True),
    "null score": lambda d: d["annolist"][0]["annorect"][0].update(score=None),
    "string person score": lambda d: d["annolist"][0]["annorect"][0].update(score=["high"]),
    "point not an object": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"].append(3),
    "frame not an object": lambda d: d["annolist"].append([]),
    "annorect null": lambda d: d["annolist"][0].update(annorect=None),
    "two-element x": lambda d: d["annolist"][0]["annorect"][0]["annopoints"][0]["point"][0].update(x=[1, 2]),
}


@pytest.mark.parametrize("role", ["gt", "pred"])
@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_mutated_files_agree(name, role):
    doc = base()
    MUTATIONS[name](doc)
    assert_same(doc, role)
