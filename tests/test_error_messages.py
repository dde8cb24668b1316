"""Messages for the mistakes real users make (issue 16.8)."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from posetrack_builders import person, sequence, write

from evaluator.cli import cli
from evaluator.formats import load_collection
from evaluator.report import format_tables

CASES = Path(__file__).parent / "data" / "poseval"
SEQ = "000001_mpii_test"


def test_swapped_gt_and_predictions_are_said_first_and_alone():
    case = CASES / "basic"
    result = CliRunner().invoke(cli, ["evaluate", str(case / "pred"), str(case / "gt"), "--basic"])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert lines[0].startswith(f"error: {case / 'pred'}: found predictions, not ground truth")
    assert "the arguments look swapped" in lines[0]
    assert len(lines) == 2 and lines[1] == "1 error(s), 0 warning(s)"  # not one bbox_head line per person


def test_a_real_gt_problem_is_not_called_a_swap(tmp_path):
    gt = sequence([[person(1, 100, 100, head=False), person(2, 300, 100)]])
    write(tmp_path / "gt", {SEQ: gt})
    write(tmp_path / "pred", {SEQ: sequence([[person(1, 100, 100), person(2, 300, 100)]])})
    result = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "gt"), str(tmp_path / "pred")])
    assert result.exit_code == 2 and "swapped" not in result.output and "bbox_head" in result.output


def test_deleted_keypoints_say_found_no_keypoints(tmp_path):
    doc = sequence([[person(1, 100, 100), person(2, 300, 100)]])
    del doc["annotations"][1]["keypoints"]
    write(tmp_path / "p", {SEQ: doc})
    _, report = load_collection(tmp_path / "p", "pred")
    (problem,) = report.errors
    assert problem.path == "annotations[1].keypoints" and problem.found == "no keypoints"


def test_null_track_id_among_tracked_persons_names_its_index(tmp_path):
    doc = sequence([[person(1, 100, 100), person(2, 300, 100)], [person(1, 100, 100), person(2, 300, 100)]])
    doc["annotations"][2]["track_id"] = None
    write(tmp_path / "p", {SEQ: doc})
    _, report = load_collection(tmp_path / "p", "pred")
    (problem,) = report.errors
    assert problem.path == "annotations[2].track_id" and problem.found.startswith("null (1 person(s) without track_id")


def test_null_track_id_in_gt_names_its_index(tmp_path):
    doc = sequence([[person(1, 100, 100), person(2, 300, 100)]])
    doc["annotations"][1]["track_id"] = None
    write(tmp_path / "g", {SEQ: doc})
    _, report = load_collection(tmp_path / "g", "gt")
    assert [p.path for p in report.errors] == ["annotations[1].track_id"]


def test_a_folder_of_the_wrong_kind_as_pred_gives_one_message(tmp_path):
    wrong = tmp_path / "images"
    (wrong / f"{SEQ}").mkdir(parents=True)
    (wrong / f"{SEQ}" / "000000.jpg").write_bytes(b"\xff\xd8")
    case = CASES / "basic"
    for args in (["evaluate", str(case / "gt"), str(wrong)], ["validate", str(wrong), "--gt", str(case / "gt")]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2
        errors = [line for line in result.output.splitlines() if line.startswith("error:")]
        assert errors == [f"error: {wrong}: found a folder without *.json files; expected one PoseTrack JSON file per sequence"]


def test_poseval_table_prints_nan_where_the_json_has_null(tmp_path):
    out = tmp_path / "r.json"
    case = CASES / "all_pred_empty"
    result = CliRunner().invoke(cli, ["evaluate", str(case / "gt"), str(case / "pred"), "--protocol", "poseval",
                                      "--basic", "--output-json", str(out)])
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    mota = doc["pose_tracking"]["mota"]
    head = [mota[j] for j in ("head_top", "head_bottom", "nose")]
    table = format_tables(doc)
    row = next(line for line in table.splitlines() if line.startswith("MOTA"))
    head_cell = row.split("|")[1].strip()
    if any(v is None for v in head):
        assert head_cell == "n/a"
    else:
        assert head_cell == f"{sum(head) / 3:.1f}"


def test_poseval_column_is_undefined_when_one_of_its_joints_is():
    from evaluator.joints import JOINT_NAMES
    from evaluator.report import column_values

    per_joint = {name: 100.0 for name in JOINT_NAMES} | {"total": 100.0, "head_bottom": None}
    assert column_values(per_joint)[0] == 100.0  # posetrack: the defined joints' mean
    head = column_values(per_joint, undefined_propagates=True)[0]
    assert head != head  # poseval: nan, as its getCum's plain mean gives
