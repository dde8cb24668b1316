"""PoseTrack21: reading its layout, every metric on it, and the PoseTrack21 kit's keypoint HOTA.

Conformance: tests/data/posetrack21/<case>/kit*.json and kit*_summary.txt were produced by the
PoseTrack21 evaluation kit itself on the case's files (README.md beside them).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from evaluator.cli import cli
from evaluator.errors import Report
from evaluator.evaluate import batch_stats, evaluate
from evaluator.formats import detect_format, load_collection, read_sequence_document, write_sequence
from evaluator.metrics.hota_pt21 import (
    PRINT_ORDER,
    Pt21HotaStats,
    format_pt21_summary,
    format_pt21_table,
    pt21_hota_fields,
    pt21_hota_result,
    pt21_hota_stats,
)
from evaluator.prepare_pt21 import kit_frames
from evaluator.results import finalize
from evaluator.stats import SequenceStats

DATA = Path(__file__).parent / "data" / "posetrack21"


def load(case: str, fmt: str = "auto"):
    gt, gt_report = load_collection(DATA / case / "gt", "gt", format=fmt)
    pred, pred_report = load_collection(DATA / case / "pred", "pred", format=fmt)
    assert gt_report.ok and pred_report.ok, (gt_report.problems, pred_report.problems)
    return gt, pred


def kit_fields(gt, pred) -> dict[str, np.ndarray]:
    stats = Pt21HotaStats.merge([pt21_hota_stats(kit_frames(gt[n], pred.get(n))) for n in sorted(gt)])
    return pt21_hota_fields(stats)


def read_doc(case: str, sub: str, name: str) -> dict:
    return json.loads((DATA / case / sub / f"{name}.json").read_text())


# --- reading -------------------------------------------------------------------------------

def test_posetrack21_files_are_detected_and_keep_their_fields():
    gt, pred = load("basic")
    seq = gt["000001_bonn_test"]
    assert seq.format == "posetrack21"
    doc = read_doc("basic", "gt", "000001_bonn_test")
    assert detect_format(doc) == "posetrack21"
    # person_id in the sequence's person order (by frame, file order within a frame)
    by_frame = {}
    for ann in doc["annotations"]:
        by_frame.setdefault(ann["image_id"], []).append(ann["person_id"])
    expected = [pid for image in doc["images"] for pid in by_frame.get(image["id"], [])]
    assert seq.extra["person_ids"].tolist() == expected
    assert seq.extra["has_labeled_person"].tolist() == [im["has_labeled_person"] for im in doc["images"]]
    # box-only persons (no keypoints) are read as persons without joints
    box_only = [all(v == 0 for v in a["keypoints"]) for a in doc["annotations"]]
    assert sum(box_only) > 0
    assert int(np.isnan(seq.keypoints[:, :, 0]).all(axis=1).sum()) == sum(box_only)
    # predictions carry person_id too, so they are PoseTrack21 files as well
    assert pred["000001_bonn_test"].format == "posetrack21"


def test_a_2018_file_is_not_posetrack21_and_format_can_be_named():
    doc = read_doc("basic", "gt", "000002_mpii_test")
    plain = copy.deepcopy(doc)
    for image in plain["images"]:
        del image["has_labeled_person"]
    for ann in plain["annotations"]:
        del ann["person_id"]
    assert detect_format(plain) == "posetrack18"
    report = Report()
    as21 = read_sequence_document(plain, "f.json", "s", report, role="gt", format="posetrack21")
    as18 = read_sequence_document(doc, "f.json", "s", report, role="gt", format="posetrack18")
    assert report.ok and as21.format == "posetrack21" and as18.format == "posetrack18"
    assert not as21.extra["has_person_id"].any()
    bad = read_sequence_document(doc, "f.json", "s", report, role="gt", format="posetrack17")
    assert bad is None and "--format posetrack17" in report.errors[0].expected


@pytest.mark.parametrize(("where", "value", "path"), [
    ("annotations", "1024", "annotations[0].person_id"),
    ("annotations", True, "annotations[0].person_id"),
    ("annotations", 2**70, "annotations[0].person_id"),
    ("images", "yes", "images[0].has_labeled_person"),
])
def test_invalid_posetrack21_fields_are_named(where, value, path):
    doc = read_doc("basic", "gt", "000002_mpii_test")
    key = "person_id" if where == "annotations" else "has_labeled_person"
    doc[where][0][key] = value
    report = Report()
    assert read_sequence_document(doc, "f.json", "s", report, role="gt") is None
    assert [p.path for p in report.errors] == [path]


def test_gt_box_only_person_needs_its_head_box_as_the_kit_reads_it():
    doc = read_doc("basic", "gt", "000002_mpii_test")
    k = next(i for i, a in enumerate(doc["annotations"]) if not any(a["keypoints"]))
    del doc["annotations"][k]["bbox_head"]
    report = Report()
    assert read_sequence_document(doc, "f.json", "s", report, role="gt") is None
    assert report.errors[0].path == f"annotations[{k}].bbox_head"


# --- the kit's keypoint HOTA -----------------------------------------------------------------

@pytest.mark.parametrize(("case", "reference"), [
    ("basic", "kit.json"), ("crowded", "kit.json"), ("empty_frames", "kit_fixed.json"),
])
def test_kit_hota_fields_match_the_kit(case, reference):
    """Every field, every alpha, every column, against the kit (empty_frames: the kit with its
    empty-frame FN count fixed; see README.md). ``crowded`` has persons closer than the gate, so
    most of its frames go through the Hungarian assignment."""
    ours = kit_fields(*load(case))
    kit = json.loads((DATA / case / reference).read_text())
    assert set(kit) >= set(PRINT_ORDER)
    for name in PRINT_ORDER:
        np.testing.assert_allclose(ours[name], np.asarray(kit[name]), rtol=0, atol=1e-12, err_msg=name)


def test_crowded_case_needs_the_hungarian():
    """Most frame-joints of ``crowded`` have positive pairs that share a person (the fast path
    does not apply), so its conformance covers the kit's per-frame assignment."""
    from evaluator.metrics.hota_pt21 import _similarity

    gt, pred = load("crowded")
    conflicted = 0
    for name in gt:
        for f in kit_frames(gt[name], pred[name]):
            gt_ok = (f.gt_xy[:, :, 0] > 0) & (f.gt_xy[:, :, 1] > 0)
            pr_ok = (f.pr_xy[:, :, 0] > 0) & (f.pr_xy[:, :, 1] > 0)
            positive = _similarity(f.gt_xy, gt_ok, f.gt_head, f.pr_xy, pr_ok) > 0
            conflicted += int(((positive.sum(axis=1) > 1).any(axis=0) | (positive.sum(axis=0) > 1).any(axis=0)).sum())
    assert conflicted >= 50
    # its ignore region holds two GT and two predicted persons whole: the kit drops them
    seq = gt["000004_mpii_test"]
    frame = kit_frames(seq, pred["000004_mpii_test"])[2]
    assert seq.ignore_regions[2] and (frame.gt_ids.size, frame.pr_ids.size) == (2, 2)
    assert np.diff(seq.frame_slices())[2] == 4 and np.diff(pred["000004_mpii_test"].frame_slices())[2] == 4


def test_empty_frame_fix_is_the_only_difference_from_the_unpatched_kit():
    gt, pred = load("empty_frames")
    ours = kit_fields(gt, pred)
    kit = {k: np.asarray(v) for k, v in json.loads((DATA / "empty_frames" / "kit.json").read_text()).items()}
    # Frame 1 of the sequence has no predictions: the kit adds the whole sequence's GT keypoints
    # to FN there instead of the frame's own.
    seq = gt["000003_bonn_test"]
    frames = kit_frames(seq, pred["000003_bonn_test"])
    empty = [f for f in frames if f.pr_ids.size == 0]
    assert len(empty) == 1
    whole = sum(((f.gt_xy[:, :, 0] > 0) & (f.gt_xy[:, :, 1] > 0)).sum() for f in frames)
    own = ((empty[0].gt_xy[:, :, 0] > 0) & (empty[0].gt_xy[:, :, 1] > 0)).sum()
    np.testing.assert_array_equal(kit["HOTA_FN"][:, -1] - ours["HOTA_FN"][:, -1], whole - own)
    np.testing.assert_array_equal(kit["HOTA_TP"], ours["HOTA_TP"])
    np.testing.assert_allclose(kit["AssA"], ours["AssA"], atol=1e-12)
    assert kit["HOTA"][:, -1].mean() < ours["HOTA"][:, -1].mean()


@pytest.mark.parametrize(("case", "table"), [
    ("basic", "kit_sequences.txt"), ("crowded", "kit_sequences.txt"), ("empty_frames", "kit_fixed_sequences.txt"),
])
def test_per_sequence_table_is_the_kits(case, table):
    """The kit's per-sequence rows: each sequence's Total column before combining (means over the
    joints, DetA and HOTA included), which the Summary does not reproduce for one sequence."""
    from evaluator.metrics.hota_pt21 import format_pt21_sequences

    gt, pred = load(case)
    result = evaluate(gt, pred, bootstrap=0)
    ours = format_pt21_sequences(result["posetrack21_hota_sequences"]).splitlines()
    kit = (DATA / case / table).read_text().splitlines()
    assert [line.rstrip() for line in ours] == [line.rstrip() for line in kit]
    assert set(result["posetrack21_hota_sequences"]) == set(gt)


@pytest.mark.parametrize(("case", "summary", "results"), [
    ("basic", "kit_summary.txt", "kit_pose_hota_results.txt"),
    ("crowded", "kit_summary.txt", "kit_pose_hota_results.txt"),
    ("empty_frames", "kit_fixed_summary.txt", "kit_fixed_pose_hota_results.txt"),
])
def test_printed_tables_are_the_kits(case, summary, results):
    gt, pred = load(case)
    result = evaluate(gt, pred, bootstrap=0)["posetrack21_hota"]
    kit_lines = (DATA / case / summary).read_text().splitlines()[1:]  # below its title line
    assert [line.rstrip() for line in format_pt21_table(result).splitlines()] == [line.rstrip() for line in kit_lines]
    assert format_pt21_summary(result) == (DATA / case / results).read_text().rstrip("\n")


def test_kit_hota_merges_over_sequences_and_serialises():
    gt, pred = load("basic")
    whole = batch_stats([(gt[n], pred[n]) for n in sorted(gt)])
    parts = [batch_stats([(gt[n], pred[n])]) for n in sorted(gt)]
    merged = SequenceStats.from_bytes(whole.to_bytes())
    one = finalize(whole, bootstrap=0)["posetrack21_hota"]
    assert finalize(merged, bootstrap=0)["posetrack21_hota"] == one
    from evaluator.stats import merge_stats

    assert finalize(merge_stats(parts), bootstrap=0)["posetrack21_hota"] == one
    per_seq = finalize(whole, bootstrap=0, per_sequence=True)["per_sequence"]
    for n in sorted(gt):  # a sequence's block: the kit run on that sequence alone
        alone = pt21_hota_result(pt21_hota_stats(kit_frames(gt[n], pred[n])))
        assert per_seq[n]["posetrack21_hota"] == alone


# --- treatment of ears, box-only persons, other formats --------------------------------------

def _without_box_only(collection):
    from dataclasses import replace

    out = {}
    for name, seq in collection.items():
        keep = ~np.isnan(seq.keypoints[:, :, 0]).all(axis=1)
        persons = {f: getattr(seq, f)[keep] for f in ("person_frame", "track_ids", "keypoints", "visibility",
                                                      "joint_scores", "person_scores", "head_boxes", "boxes")}
        out[name] = replace(seq, **persons, extra={k: seq.extra[k][keep] for k in ("person_ids", "has_person_id")})
    return out


def test_box_only_persons_change_nothing_under_the_posetrack_protocol_and_the_kit():
    gt, pred = load("basic")
    stripped = _without_box_only(gt)
    assert sum(s.num_persons for s in stripped.values()) < sum(s.num_persons for s in gt.values())
    a = evaluate(gt, pred, bootstrap=0)
    b = evaluate(stripped, pred, bootstrap=0)
    for key in ("pose_estimation", "pose_tracking", "posetrack21_hota"):
        assert a[key] == b[key], key


def test_box_only_persons_make_unlabeled_frames_count_under_poseval():
    """poseval keeps every frame with a GT person (its converter gives a box-only person an empty
    point list, which it counts as a person), so frames holding only box-only persons are
    evaluated and their predictions are false positives; the posetrack protocol and the kit
    evaluate the is_labeled frames only."""
    gt, pred = load("basic")
    with_boxes = evaluate(gt, pred, protocol="poseval", bootstrap=0, extended=False)
    without = evaluate(_without_box_only(gt), pred, protocol="poseval", bootstrap=0, extended=False)
    fp = with_boxes["pose_tracking"]["counts"]["total"]["false_positives"]
    assert fp > without["pose_tracking"]["counts"]["total"]["false_positives"]


def test_ear_values_are_never_read():
    gt, pred = load("basic")
    docs = {n: read_doc("basic", "pred", n) for n in pred}
    for doc in docs.values():
        for ann in doc["annotations"]:
            for ear in (3, 4):
                ann["keypoints"][3 * ear : 3 * ear + 3] = [999.0, 999.0, 1]
                ann["scores"][ear] = 1.0
    report = Report()
    moved = {n: read_sequence_document(d, n, n, report, role="pred") for n, d in docs.items()}
    assert report.ok
    assert evaluate(gt, moved, bootstrap=0) == evaluate(gt, pred, bootstrap=0)


def test_reading_as_posetrack18_changes_no_other_output():
    """The PoseTrack21 section is added; nothing else depends on the format."""
    gt21, pred21 = load("basic")
    gt18, pred18 = load("basic", "posetrack18")
    a = evaluate(gt21, pred21, bootstrap=50, per_sequence=True)
    b = evaluate(gt18, pred18, bootstrap=50, per_sequence=True)
    assert "posetrack21_hota" in a and "posetrack21_hota" not in b and "posetrack21_hota_sequences" not in b
    del a["posetrack21_hota"], a["posetrack21_hota_sequences"]
    for block in a["per_sequence"].values():
        del block["posetrack21_hota"]
    assert a == b


def test_convert_keeps_posetrack21_fields_and_metrics(tmp_path):
    gt, pred = load("basic")
    for name, seq in gt.items():
        write_sequence(seq, tmp_path / f"{name}.json", format="posetrack21")
    again, report = load_collection(tmp_path, "gt")
    assert report.ok
    for name, seq in gt.items():
        assert again[name].format == "posetrack21"
        assert again[name].extra["person_ids"].tolist() == seq.extra["person_ids"].tolist()
        assert again[name].extra["has_person_id"].tolist() == seq.extra["has_person_id"].tolist()
        assert again[name].extra["has_labeled_person"].tolist() == seq.extra["has_labeled_person"].tolist()
    assert evaluate(again, pred, bootstrap=0) == evaluate(gt, pred, bootstrap=0)


# --- command line ------------------------------------------------------------------------------

def test_cli_prints_the_kit_table_and_writes_it(tmp_path):
    out = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["evaluate", str(DATA / "basic" / "gt"), str(DATA / "basic" / "pred"),
                                      "--bootstrap", "0", "--output-json", str(out)])
    assert result.exit_code == 0, result.output
    assert "PoseTrack21 kit keypoint HOTA" in result.output
    kit_hota = (DATA / "basic" / "kit_summary.txt").read_text().splitlines()
    assert next(line for line in kit_hota if line.startswith("\tHOTA ")).rstrip() in result.output
    doc = json.loads(out.read_text())
    assert doc["posetrack21_hota"]["HOTA"]["total"] == pytest.approx(47.632, abs=5e-4)  # kit prints 47.632


def test_cli_format_option(tmp_path):
    gt, pred = str(DATA / "basic" / "gt"), str(DATA / "basic" / "pred")
    runner = CliRunner()
    as18 = runner.invoke(cli, ["evaluate", gt, pred, "--bootstrap", "0", "--format", "posetrack18"])
    assert as18.exit_code == 0 and "PoseTrack21 kit" not in as18.output
    wrong = runner.invoke(cli, ["evaluate", gt, pred, "--format", "posetrack17"])
    assert wrong.exit_code == 2 and "--format posetrack17" in wrong.output
    valid = runner.invoke(cli, ["validate", pred, "--gt", gt, "--format", "posetrack21"])
    assert valid.exit_code == 0, valid.output
    converted = runner.invoke(cli, ["convert", gt, str(tmp_path / "out"), "--to", "posetrack21", "--role", "gt"])
    assert converted.exit_code == 0, converted.output
    # a PoseTrack 2018 GT named posetrack21 gets the kit's numbers too
    poseval = Path(__file__).parent / "data" / "poseval" / "basic"
    named = runner.invoke(cli, ["evaluate", str(poseval / "gt"), str(poseval / "pred"), "--bootstrap", "0",
                                "--format", "posetrack21"])
    assert named.exit_code == 0 and "PoseTrack21 kit" in named.output


def _valid_counts(frames) -> tuple[int, int]:
    gt = sum(int(((f.gt_xy[:, :, 0] > 0) & (f.gt_xy[:, :, 1] > 0)).sum()) for f in frames)
    pr = sum(int(((f.pr_xy[:, :, 0] > 0) & (f.pr_xy[:, :, 1] > 0)).sum()) for f in frames)
    return gt, pr


@pytest.mark.parametrize("case", ["basic", "crowded", "empty_frames", "no_gt_frame"])
def test_counts_are_the_frames_own_keypoints(case):
    """With the empty-frame fix, FN = #GT keypoints - TP and FP = #predicted keypoints - TP at
    every alpha; ``no_gt_frame``: a labeled frame without GT persons (on which the kit crashes)
    adds exactly its predicted keypoints to FP."""
    from dataclasses import replace

    gt, pred = load("empty_frames" if case == "no_gt_frame" else case)
    if case == "no_gt_frame":
        seq = gt["000003_bonn_test"]
        frame = int(np.flatnonzero(seq.is_labeled)[-1])
        keep = seq.person_frame != frame
        fields = ("person_frame", "track_ids", "keypoints", "visibility", "joint_scores", "person_scores",
                  "head_boxes", "boxes")
        gt = {seq.name: replace(seq, **{f: getattr(seq, f)[keep] for f in fields})}
        assert keep.sum() < seq.num_persons
    frames = {n: kit_frames(gt[n], pred[n]) for n in gt}
    assert case != "no_gt_frame" or any(f.gt_ids.size == 0 and f.pr_ids.size for f in frames["000003_bonn_test"])
    num_gt = sum(_valid_counts(f)[0] for f in frames.values())
    num_pr = sum(_valid_counts(f)[1] for f in frames.values())
    fields = pt21_hota_fields(Pt21HotaStats.merge([pt21_hota_stats(f) for f in frames.values()]))
    tp = fields["HOTA_TP"][:, -1]
    np.testing.assert_array_equal(fields["HOTA_FN"][:, -1], num_gt - tp)
    np.testing.assert_array_equal(fields["HOTA_FP"][:, -1], num_pr - tp)
