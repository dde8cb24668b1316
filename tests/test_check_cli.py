"""``posetrack-eval check``: exit codes and messages."""

from __future__ import annotations

import json

from click.testing import CliRunner

from evaluator.cli import cli

REFERENCE = {"evaluator_version": "0.1.0", "baselines": {"ljpa": {"ap": {"total": 60.5}, "mota": {"total": 10.0}}}}


def _run(tmp_path, results, *extra, reference=REFERENCE):
    ref = tmp_path / "reference.json"
    res = tmp_path / "results.json"
    ref.write_text(json.dumps(reference) if not isinstance(reference, str) else reference)
    res.write_text(json.dumps(results) if not isinstance(results, str) else results)
    return CliRunner().invoke(cli, ["check", "--reference", str(ref), "--results", str(res), *extra])


def test_exit_0_when_all_metrics_match(tmp_path):
    result = _run(tmp_path, REFERENCE)
    assert result.exit_code == 0
    assert "OK: 2 metric(s) within tolerance 1e-06" in result.output


def test_exit_3_names_each_drifted_metric(tmp_path):
    drifted = {"evaluator_version": "0.1.0", "baselines": {"ljpa": {"ap": {"total": 61.0}, "mota": {"total": 9.0}}}}
    result = _run(tmp_path, drifted)
    assert result.exit_code == 3
    assert "drift: baselines.ljpa.ap.total: reference 60.5, result 61, difference +0.5" in result.output
    assert "drift: baselines.ljpa.mota.total: reference 10, result 9, difference -1" in result.output
    assert "FAIL: 2 of 2 metric(s) drifted" in result.output


def test_tolerance_option_widens_the_check(tmp_path):
    drifted = {"evaluator_version": "0.1.0", "baselines": {"ljpa": {"ap": {"total": 60.6}, "mota": {"total": 10.0}}}}
    assert _run(tmp_path, drifted, "--tolerance", "0.2").exit_code == 0


def test_exit_2_on_invalid_json_naming_the_file(tmp_path):
    result = _run(tmp_path, "{not json")
    assert result.exit_code == 2
    assert "results.json" in result.output
    assert "a valid UTF-8 JSON document" in result.output


def test_exit_2_when_reference_has_no_metrics(tmp_path):
    result = _run(tmp_path, REFERENCE, reference={"evaluator_version": "0.1.0"})
    assert result.exit_code == 2
    assert "reference scores with numeric leaves" in result.output


def test_json_report_lists_drifts(tmp_path):
    out = tmp_path / "check.json"
    drifted = {"evaluator_version": "0.1.0", "baselines": {"ljpa": {"ap": {"total": 61.0}, "mota": {"total": 10.0}}}}
    _run(tmp_path, drifted, "--json", str(out))
    report = json.loads(out.read_text())
    assert report["ok"] is False
    assert report["drifts"][0]["path"] == "baselines.ljpa.ap.total"
    assert report["drifts"][0]["difference"] == 0.5
