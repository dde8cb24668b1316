"""Every validation problem names the file, the JSON path, what was found and what was expected."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from posetrack_builders import person, sequence, write

from evaluator.cli import cli
from evaluator.formats import load_collection
from evaluator.validation import validate_submission

SEQ = "000001_mpii_test"


def gt_doc():
    return sequence([[person(1, 100, 100), person(2, 300, 100)] for _ in range(3)])


def pred_doc():
    return sequence([[person(1, 100, 100), person(2, 300, 100)] for _ in range(3)])


def problems_of(tmp_path, pred, gt=None, *, protocol="posetrack", tasks=None):
    write(tmp_path / "gt", {SEQ: gt or gt_doc()})
    folder = tmp_path / "pred"
    folder.mkdir(exist_ok=True)
    for name, doc in pred.items():
        data = doc if isinstance(doc, (bytes, str)) else json.dumps(doc)
        (folder / f"{name}.json").write_bytes(data.encode() if isinstance(data, str) else data)
    gt_c, gt_report = load_collection(tmp_path / "gt", "gt")
    pred_c, report = load_collection(folder, "pred")
    report.extend(
        validate_submission(gt_c, pred_c, protocol=protocol, tasks=tasks, pred_root=str(folder), read_report=report).problems
    )
    return gt_report.problems + report.problems


def only(problems, severity="error"):
    chosen = [p for p in problems if p.severity == severity]
    assert len(chosen) >= 1, problems
    return chosen


def test_missing_prediction_file(tmp_path):
    problems = only(problems_of(tmp_path, {}))
    (p,) = [q for q in problems if q.file.endswith(f"pred/{SEQ}.json")]
    assert "no prediction file" in p.found and "one per GT sequence" in p.expected


def test_extra_prediction_file_is_a_warning(tmp_path):
    problems = problems_of(tmp_path, {SEQ: pred_doc(), "000099_mpii_test": pred_doc()})
    assert not [p for p in problems if p.severity == "error"]
    (w,) = only(problems, "warning")
    assert w.file.endswith("000099_mpii_test.json") and "not in the GT" in w.found


def test_frame_count_mismatch_under_poseval(tmp_path):
    doc = sequence([[person(1, 100, 100)] for _ in range(2)])
    (p,) = only(problems_of(tmp_path, {SEQ: doc}, protocol="poseval"))
    assert p.file.endswith(f"{SEQ}.json") and p.path == "images"
    assert p.found == "2 frames" and "3 frames" in p.expected


def test_frame_id_mismatch_under_posetrack(tmp_path):
    doc = pred_doc()
    for image in doc["images"]:
        image["id"] += 500
        image["frame_id"] += 500
        image["file_name"] = image["file_name"].replace("images", "other")
    for ann in doc["annotations"]:
        ann["image_id"] += 500
    problems = only(problems_of(tmp_path, {SEQ: doc}))
    assert any(p.path == "images" and "labeled GT frame" in p.found and "image id" in p.expected for p in problems)
    assert any("not in the GT sequence" in p.found for p in problems)


def test_duplicate_track_ids_in_a_frame(tmp_path):
    doc = pred_doc()
    doc["annotations"][1]["track_id"] = doc["annotations"][0]["track_id"]
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert p.path == "annotations[1].track_id"
    assert "again" in p.found and "unique track ids within a frame" in p.expected


def test_keypoints_of_wrong_length(tmp_path):
    doc = pred_doc()
    doc["annotations"][2]["keypoints"] = doc["annotations"][2]["keypoints"][:-3]
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert p.path == "annotations[2].keypoints"
    assert "list of 48" in p.found and "51 numbers" in p.expected


def test_non_finite_coordinates(tmp_path):
    doc = pred_doc()
    doc["annotations"][0]["keypoints"][0] = float("nan")
    text = json.dumps(doc)  # Python writes NaN, which is not JSON
    (p,) = only(problems_of(tmp_path, {SEQ: text}))
    assert p.file.endswith(f"{SEQ}.json")
    assert "non-finite" in p.found and "finite numbers" in p.expected


def test_scores_that_are_not_numbers(tmp_path):
    doc = pred_doc()
    doc["annotations"][3]["scores"][4] = "0.9"
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert p.path == "annotations[3].scores[4]"
    assert p.found == "the string '0.9'" and p.expected == "a number"


def test_unknown_joint_names(tmp_path):
    doc = pred_doc()
    doc["categories"][0]["keypoints"][0] = "snout"
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert p.path == "categories[0].keypoints"
    assert "snout" in p.found and "missing joint name(s) ['nose']" in p.found
    assert "PoseTrack keypoint names" in p.expected


def test_missing_head_box_in_gt(tmp_path):
    gt = gt_doc()
    del gt["annotations"][4]["bbox_head"]
    problems = only(problems_of(tmp_path, {SEQ: pred_doc()}, gt=gt))
    p = problems[0]
    assert p.file.endswith(f"gt/{SEQ}.json") and p.path == "annotations[4].bbox_head"
    assert p.found == "no bbox_head" and "head box" in p.expected


def test_annotation_referencing_unknown_image(tmp_path):
    doc = pred_doc()
    doc["annotations"][0]["image_id"] = 42
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert p.path == "annotations[0].image_id" and p.found == "the number 42"
    assert "image listed in 'images'" in p.expected


def test_missing_track_ids_for_tracking(tmp_path):
    doc = pred_doc()
    for ann in doc["annotations"]:
        del ann["track_id"]
    (p,) = only(problems_of(tmp_path, {SEQ: doc}))
    assert "without a track id" in p.found and "pose tracking" in p.expected
    assert not [q for q in problems_of(tmp_path, {SEQ: doc}, tasks="pose-estimation") if q.severity == "error"]


@pytest.mark.parametrize(
    "data, found",
    [(b"", "an empty file"), (b"{\"images\": [", "invalid JSON"), (b"\xff\xfe{}", "not UTF-8"), (b"[1, 2]", "a list of 2")],
)
def test_unreadable_files(tmp_path, data, found):
    problems = only(problems_of(tmp_path, {SEQ: data}))
    assert len(problems) == 1, problems  # not also reported as a missing file
    assert found in problems[0].found and problems[0].file.endswith(f"{SEQ}.json")


def test_all_problems_are_reported_together(tmp_path):
    doc = pred_doc()
    doc["annotations"][0]["scores"][0] = "0.5"  # null is "no score" (issue 16.2)
    doc["annotations"][1]["keypoints"] = "oops"
    doc["annotations"][2]["score"] = "high"
    paths = {p.path for p in only(problems_of(tmp_path, {SEQ: doc}))}
    assert {"annotations[0].scores[0]", "annotations[1].keypoints", "annotations[2].score"} <= paths


def test_cli_exits_2_after_printing_every_problem(tmp_path):
    doc = pred_doc()
    doc["annotations"][0]["scores"][0] = "0.5"  # null is "no score" (issue 16.2)
    doc["annotations"][1]["track_id"] = -3
    write(tmp_path / "gt", {SEQ: gt_doc()})
    write(tmp_path / "pred", {SEQ: doc})
    result = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "gt"), str(tmp_path / "pred")])
    assert result.exit_code == 2
    assert "annotations[0].scores[0]" in result.output and "annotations[1].track_id" in result.output
    assert "2 error(s)" in result.output


def test_images_disagreeing_with_nframes_is_a_warning(tmp_path):
    # Real files do it (issue 16.1); the listed images are the frames. tests/test_formats_realworld.py
    # evaluates such files end to end.
    doc = gt_doc()
    del doc["images"][-1]
    doc["annotations"] = [a for a in doc["annotations"] if a["image_id"] in {i["id"] for i in doc["images"]}]
    problems = problems_of(tmp_path, {SEQ: doc}, gt=doc)
    assert not [p for p in problems if p.severity == "error"], problems
    assert any(p.severity == "warning" and p.path == "images" and p.found.startswith("2 frame(s) listed")
               and "nframes says 3" in p.found for p in problems)


def test_json_null_document_is_named_as_such(tmp_path):
    (p,) = only(problems_of(tmp_path, {SEQ: "null"}))
    assert p.file.endswith(f"{SEQ}.json") and p.found == "null" and "PoseTrack 2018 object" in p.expected


def test_may_hold_array_booleans_only_flags_booleans_that_can_be_array_elements():
    from evaluator.formats.jsonio import may_hold_array_booleans

    assert not may_hold_array_booleans(b'{"images": [{"is_labeled": true}, {"is_labeled":false}], "a": [1, 2.5]}')
    assert not may_hold_array_booleans(b'{"keypoints": [1, 2, 0]}')
    assert may_hold_array_booleans(b'{"keypoints": [1, true, 0]}')
    assert may_hold_array_booleans(b'{"keypoints": [false,2,0], "is_labeled": true}')
    assert may_hold_array_booleans(b'{"file_name": "true_story.jpg"}')  # conservative: precise checks decide


def test_boolean_keypoint_is_an_error_when_validating_and_when_evaluating(tmp_path):
    doc = pred_doc()
    doc["annotations"][1]["keypoints"][4] = True
    doc["annotations"][2]["scores"][0] = False
    for image in doc["images"]:
        image["is_labeled"] = True  # object values: harmless, must not trigger anything
    folder = tmp_path / "pred"
    folder.mkdir()
    (folder / f"{SEQ}.json").write_text(json.dumps(doc))
    collection, report = load_collection(folder, "pred", exact_types=True)
    paths = sorted(p.path for p in report.errors)
    assert paths == ["annotations[1].keypoints[4]", "annotations[2].scores[0]"], report.problems
    assert [p.found for p in sorted(report.errors, key=lambda p: p.path)] == ["the boolean true", "the boolean false"]
    assert all(p.expected == "a number" for p in report.errors)
    assert SEQ not in collection
    # Evaluation reads with the same byte scan (the default since issue 20.6); only an explicit
    # exact_types=False lets numpy take the boolean as a number.
    collection, report = load_collection(folder, "pred")
    assert not report.ok and SEQ not in collection
    collection, report = load_collection(folder, "pred", exact_types=False)
    assert report.ok and SEQ in collection
    # The CLI's validate command is the exact one.
    write(tmp_path / "gt", {SEQ: gt_doc()})
    result = CliRunner().invoke(cli, ["validate", str(folder), "--gt", str(tmp_path / "gt")])
    assert result.exit_code == 2 and "annotations[1].keypoints[4]" in result.output


def test_exact_types_changes_nothing_for_clean_files_with_object_booleans(tmp_path):
    doc = pred_doc()
    for image in doc["images"]:
        image["is_labeled"] = True
    folder = tmp_path / "pred"
    folder.mkdir()
    doc["info"] = {"note": "true, false"}  # the words inside a string: scanned as suspicious, found clean
    (folder / f"{SEQ}.json").write_text(json.dumps(doc))
    exact, exact_report = load_collection(folder, "pred", exact_types=True)
    fast, fast_report = load_collection(folder, "pred")
    assert exact_report.problems == fast_report.problems == []
    assert exact[SEQ].keypoints.tobytes() == fast[SEQ].keypoints.tobytes()
