"""posetrack-eval as a user runs it: exit codes, JSON shape, CSV, convert round trip."""

from __future__ import annotations

import csv
import json

from click.testing import CliRunner
from posetrack_builders import person, sequence, write

from evaluator.cli import cli
from evaluator.evaluate import SequenceStats, evaluate, finalize, merge_stats, sequence_stats
from evaluator.formats import load_collection
from evaluator.joints import JOINT_NAMES


def make_case(tmp_path):
    gt = {f"00000{v}_mpii_test": sequence([[person(1, 100, 100), person(2, 300, 100)] for _ in range(4)], vid=v) for v in (1, 2)}
    pred = {
        f"00000{v}_mpii_test": sequence(
            [[person(1, 100, 100, shift=(v * 3.0, 0)), person(5, 300, 100, shift=(0, 9.0 * (f % 2)))] for f in range(4)], vid=v
        )
        for v in (1, 2)
    }
    return write(tmp_path / "gt", gt), write(tmp_path / "pred", pred)


def test_evaluate_writes_json_and_csv_and_exits_0(tmp_path):
    gt, pred = make_case(tmp_path)
    out_json, out_csv = tmp_path / "r.json", tmp_path / "r.csv"
    result = CliRunner().invoke(cli, ["evaluate", str(gt), str(pred), "--per-sequence", "--output-json", str(out_json), "--output-csv", str(out_csv)])
    assert result.exit_code == 0, result.output
    assert "Head" in result.output and "MOTA" in result.output and "Total" in result.output
    doc = json.loads(out_json.read_text())
    assert doc["protocol"] == "posetrack"
    assert set(doc["pose_estimation"]["ap"]) == set(JOINT_NAMES) | {"total"}
    assert set(doc["pose_tracking"]) >= {"mota", "motp", "precision", "recall", "counts"}
    assert set(doc["pose_tracking"]["counts"]["nose"]) == {"objects", "matches", "misses", "false_positives", "switches"}
    assert sorted(doc["per_sequence"]) == ["000001_mpii_test", "000002_mpii_test"]
    rows = list(csv.DictReader(out_csv.open()))
    scopes = {r["scope"] for r in rows}
    assert scopes == {"total", "000001_mpii_test", "000002_mpii_test"}
    ap_total = next(r for r in rows if r["scope"] == "total" and r["metric"] == "ap")
    assert float(ap_total["total"]) == doc["pose_estimation"]["ap"]["total"]


def test_tasks_option_limits_output(tmp_path):
    gt, pred = make_case(tmp_path)
    out_json = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["evaluate", str(gt), str(pred), "--tasks", "pose-estimation", "--output-json", str(out_json), "-q"])
    assert result.exit_code == 0
    doc = json.loads(out_json.read_text())
    assert "pose_estimation" in doc and "pose_tracking" not in doc
    bad = CliRunner().invoke(cli, ["evaluate", str(gt), str(pred), "--tasks", "dancing"])
    assert bad.exit_code == 2 and "unknown task" in bad.output


def test_missing_path_exits_2(tmp_path):
    result = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "nope"), str(tmp_path)])
    assert result.exit_code == 2


def test_internal_error_exits_1(tmp_path, monkeypatch):
    gt, pred = make_case(tmp_path)
    import evaluator.commands.evaluate as command

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(command, "evaluate", broken)
    result = CliRunner().invoke(cli, ["evaluate", str(gt), str(pred)])
    assert result.exit_code == 1 and "internal error" in result.output


def test_chunked_statistics_merge_to_the_single_process_result(tmp_path):
    gt_dir, pred_dir = make_case(tmp_path)
    gt, _ = load_collection(gt_dir, "gt")
    pred, _ = load_collection(pred_dir, "pred")
    whole = evaluate(gt, pred, per_sequence=True)
    parts = [SequenceStats.from_bytes(sequence_stats(gt[n], pred[n]).to_bytes()) for n in reversed(sorted(gt))]
    assert finalize(merge_stats(parts), per_sequence=True) == whole


def test_convert_round_trip_2018_to_2017_and_back_gives_equal_results(tmp_path):
    gt, pred = make_case(tmp_path)
    runner = CliRunner()
    assert runner.invoke(cli, ["convert", str(pred), str(tmp_path / "p17"), "--to", "posetrack17"]).exit_code == 0
    assert runner.invoke(cli, ["convert", str(tmp_path / "p17"), str(tmp_path / "p18"), "--to", "posetrack18"]).exit_code == 0
    g, _ = load_collection(gt, "gt")
    results = [evaluate(g, load_collection(p, "pred")[0]) for p in (pred, tmp_path / "p17", tmp_path / "p18")]
    assert results[0] == results[1] == results[2]


def test_merged_single_file_equals_folder(tmp_path):
    gt, pred = make_case(tmp_path)
    merged = {"images": [], "annotations": [], "categories": None}
    for f in sorted(pred.iterdir()):
        doc = json.loads(f.read_text())
        merged["images"] += doc["images"]
        merged["annotations"] += doc["annotations"]
        merged["categories"] = doc["categories"]
    (tmp_path / "merged.json").write_text(json.dumps(merged))
    g, _ = load_collection(gt, "gt")
    p1, _ = load_collection(pred, "pred")
    p2, report = load_collection(tmp_path / "merged.json", "pred")
    assert report.ok and sorted(p2) == sorted(p1)
    assert evaluate(g, p1) == evaluate(g, p2)


def test_validate_command(tmp_path):
    gt, pred = make_case(tmp_path)
    ok = CliRunner().invoke(cli, ["validate", str(pred), "--gt", str(gt)])
    assert ok.exit_code == 0 and "valid: 2 sequence(s)" in ok.output
    (pred / "000001_mpii_test.json").write_text("{}")
    bad = CliRunner().invoke(cli, ["validate", str(pred), "--gt", str(gt)])
    assert bad.exit_code == 2 and "000001_mpii_test.json" in bad.output


def test_plot_writes_non_empty_figures_and_rejects_other_json(tmp_path):
    gt, pred = make_case(tmp_path)
    out_json = tmp_path / "r.json"
    assert CliRunner().invoke(cli, ["evaluate", str(gt), str(pred), "-q", "--output-json", str(out_json)]).exit_code == 0
    result = CliRunner().invoke(cli, ["plot", str(out_json), "--out", str(tmp_path / "plots"), "--format", "svg"])
    assert result.exit_code == 0, result.output
    files = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert files == ["map_vs_mota.svg", "mota_vs_threshold.svg", "per_joint.svg"]
    assert all((tmp_path / "plots" / f).stat().st_size > 1000 for f in files)
    (tmp_path / "other.json").write_text("[1, 2]")
    bad = CliRunner().invoke(cli, ["plot", str(tmp_path / "other.json"), "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "expected a file written by evaluate" in bad.output


def test_writer_round_trips_a_sequence_without_persons(tmp_path):
    import dataclasses

    from evaluator.formats import write_sequence
    from evaluator.model import Sequence

    gt, _ = make_case(tmp_path)
    seq = load_collection(gt, "gt")[0]["000001_mpii_test"]
    empty = dataclasses.replace(seq, **Sequence.empty_persons(0))
    write_sequence(empty, tmp_path / "out" / "000001_mpii_test.json")
    back, report = load_collection(tmp_path / "out", "pred")
    assert report.ok and back["000001_mpii_test"].num_persons == 0
    assert back["000001_mpii_test"].num_frames == seq.num_frames
