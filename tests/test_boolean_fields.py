"""A JSON true/false is never a number: every integer and numeric field of the PoseTrack 2018,
PoseTrack 2017 and COCO readers rejects it with an error naming the field (issue 20.6), when
validating and when evaluating."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from posetrack_builders import person, sequence, write

from evaluator.cli import cli
from evaluator.errors import Report
from evaluator.formats import load_collection
from evaluator.formats.coco import read_coco_ground_truth, read_coco_results

SEQ = "000001_mpii_test"
COCO = Path(__file__).parent / "data" / "coco"


def doc18():
    return sequence([[person(1, 100, 100), person(2, 300, 100, score=0.8)] for _ in range(2)])


def set_path(doc, path, value):
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return doc


CASES_18 = [
    (("annotations", 0, "track_id"), True, "annotations[0].track_id"),
    (("annotations", 1, "track_id"), False, "annotations[1].track_id"),
    (("annotations", 0, "keypoints", 0), True, "annotations[0].keypoints[0]"),
    (("annotations", 0, "scores", 3), False, "annotations[0].scores[3]"),
    (("annotations", 1, "score"), True, "annotations[1].score"),
    (("annotations", 0, "bbox_head", 2), True, "annotations[0].bbox_head[2]"),
    (("images", 0, "id"), True, "images[0].id"),
    (("images", 1, "frame_id"), True, "images[1].frame_id"),
]


@pytest.mark.parametrize("role", ["gt", "pred"])
@pytest.mark.parametrize("path,value,where", CASES_18, ids=[c[2] for c in CASES_18])
def test_posetrack18_boolean_is_an_error(tmp_path, role, path, value, where):
    if role == "gt" and "scores" in path:
        pytest.skip("GT scores are not read")
    doc = set_path(doc18(), path, value)
    if path[:2] == ("images", 0) and path[2] == "id":
        doc["annotations"] = [a for a in doc["annotations"] if a["image_id"] != doc["images"][1]["id"]]
    write(tmp_path / "in", {SEQ: doc})
    collection, report = load_collection(tmp_path / "in", role)  # the default, as evaluate reads
    assert any(p.path == where and "boolean" in p.found for p in report.errors), report.problems
    assert SEQ not in collection


def test_boolean_image_id_of_an_annotation_does_not_pass_as_image_1(tmp_path):
    doc = doc18()
    doc["images"][0]["id"] = doc["images"][0]["frame_id"] = 1
    for a in doc["annotations"]:
        a["image_id"] = 1 if a["image_id"] == doc["annotations"][0]["image_id"] else a["image_id"]
    doc["annotations"][0]["image_id"] = True
    write(tmp_path / "in", {SEQ: doc})
    _, report = load_collection(tmp_path / "in", "pred")
    assert any(p.path == "annotations[0].image_id" and "boolean" in p.found for p in report.errors)


def test_cli_evaluate_and_validate_reject_a_boolean_track_id(tmp_path):
    write(tmp_path / "gt", {SEQ: doc18()})
    write(tmp_path / "pred", {SEQ: set_path(doc18(), ("annotations", 2, "track_id"), True)})
    for args in (["evaluate", str(tmp_path / "gt"), str(tmp_path / "pred"), "--basic"],
                 ["validate", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt")]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2
        assert "annotations[2].track_id: found the boolean true; expected a non-negative integer track id" in result.output


def doc17():
    def point(j):
        return {"id": [j], "x": [10.0 * j], "y": [5.0 * j], "score": [0.5]}
    def rect(t):
        return {"track_id": [t], "x1": [0], "y1": [0], "x2": [20], "y2": [30], "score": [0.9],
                          "annopoints": [{"point": [point(j) for j in range(15)]}]}
    return {"annolist": [{"image": [{"name": f"images/val/{SEQ}/{f:06d}.jpg"}], "annorect": [rect(0), rect(1)]}
                         for f in range(2)]}


CASES_17 = [
    (("annolist", 0, "annorect", 0, "track_id"), [True], "annolist[0].annorect[0].track_id"),
    (("annolist", 0, "annorect", 1, "score"), [True], "annolist[0].annorect[1].score"),
    (("annolist", 1, "annorect", 0, "x1"), [True], "annolist[1].annorect[0].x1"),
    (("annolist", 0, "annorect", 0, "annopoints", 0, "point", 2, "id"), [True], "annolist[0].annorect[0].annopoints[0].point[2].id"),
    (("annolist", 0, "annorect", 0, "annopoints", 0, "point", 3, "x"), [True], "annolist[0].annorect[0].annopoints[0].point[3].x/y"),
    (("annolist", 0, "annorect", 0, "annopoints", 0, "point", 4, "y"), False, "annolist[0].annorect[0].annopoints[0].point[4].x/y"),
    (("annolist", 0, "annorect", 0, "annopoints", 0, "point", 5, "score"), [False], "annolist[0].annorect[0].annopoints[0].point[5].score"),
]


@pytest.mark.parametrize("path,value,where", CASES_17, ids=[c[2] for c in CASES_17])
def test_posetrack17_boolean_is_an_error(tmp_path, path, value, where):
    role = "gt" if path[-1] == "x1" else "pred"
    doc = set_path(doc17(), path, value)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / f"{SEQ}.json").write_text(json.dumps(doc))
    collection, report = load_collection(tmp_path / "in", role)  # the default, as evaluate reads
    assert any(p.path == where and "boolean" in p.found for p in report.errors), report.problems
    assert SEQ not in collection


def coco_docs():
    return json.loads((COCO / "example_coco_val.json").read_text()), json.loads((COCO / "example_coco_preds.json").read_text())


@pytest.mark.parametrize("where", ["gt keypoints", "gt num_keypoints", "gt area", "gt bbox", "gt image_id",
                                   "result keypoints", "result score", "result image_id", "result category_id"])
def test_coco_boolean_is_an_error(tmp_path, where):
    gt, results = coco_docs()
    side, field = where.split()
    target = gt["annotations"][0] if side == "gt" else results[0]
    if field == "keypoints":
        target["keypoints"][4] = True
    elif field == "bbox":
        target["bbox"][1] = False
    else:
        target[field] = True
    (tmp_path / "gt.json").write_text(json.dumps(gt))
    (tmp_path / "res.json").write_text(json.dumps(results))
    report = Report()
    ground_truth = read_coco_ground_truth(tmp_path / "gt.json", report)
    if side == "result":
        assert ground_truth is not None, report.problems
        assert read_coco_results(tmp_path / "res.json", ground_truth, report) is None
    else:
        assert ground_truth is None
    prefix = "annotations[0]." if side == "gt" else "[0]."
    path = prefix + field + {"keypoints": "[4]", "bbox": "[1]"}.get(field, "")
    assert any(p.path == path and "boolean" in p.found for p in report.errors), report.problems
