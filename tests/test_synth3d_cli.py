"""The 3D tasks' synthetic splits end to end: generate, run the baseline, evaluate."""

from __future__ import annotations

import json

from click.testing import CliRunner

from baselines.cli import cli as baselines_cli
from evaluator.cli import cli as eval_cli


def test_hand_split_through_hand25d_and_hand3d(tmp_path):
    runner = CliRunner()
    out = tmp_path / "hands"
    assert runner.invoke(baselines_cli, ["synth3d", "--task", "hand-3d", "--out", str(out), "--sequences", "2", "--frames", "5"]).exit_code == 0
    assert runner.invoke(baselines_cli, ["hand25d", str(out / "evidence"), str(out / "pred")]).exit_code == 0
    result = runner.invoke(eval_cli, ["hand3d", str(out / "gt"), str(out / "pred"), "--output-json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "r.json").read_text())
    # Root-relative 3D error of the 2.5D reconstruction is small; absolute error reflects hand size.
    rel = doc["epe3d_mean"]["root_relative"]["total"]
    assert 0 < rel < 40
    assert doc["epe3d_mean"]["absolute"]["total"] > rel


def test_body_split_through_lift3d_and_pose3d(tmp_path):
    runner = CliRunner()
    out = tmp_path / "bodies"
    assert runner.invoke(baselines_cli, ["synth3d", "--task", "body-3d", "--out", str(out), "--sequences", "1", "--frames", "6"]).exit_code == 0
    assert runner.invoke(baselines_cli, ["lift3d", str(out / "evidence"), str(out / "pred"), "--motions-per-kind", "1"]).exit_code == 0
    result = runner.invoke(eval_cli, ["pose3d", str(out / "gt"), str(out / "pred"), "--output-json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    doc = json.loads((tmp_path / "r.json").read_text())
    assert 0 < doc["pa_mpjpe"]["total"] < 100  # mm, after similarity alignment
