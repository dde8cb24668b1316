"""``posetrack-baselines synth``: layout, statistics, errors."""

from __future__ import annotations

import orjson
from click.testing import CliRunner

from baselines.cli import cli


def test_synth_writes_layout_and_statistics(tmp_path):
    out = tmp_path / "bench"
    run = CliRunner().invoke(cli, ["synth", "--size", "tiny", "--seed", "3", "--out", str(out), "--stats"])
    assert run.exit_code == 0, run.output
    assert "wrote 8 sequences (train 2, val 3, test 3)" in run.output
    for split, n in (("train", 2), ("val", 3), ("test", 3)):
        assert len(list((out / split / "gt").glob("*.json"))) == n
        assert len(list((out / split / "evidence").glob("*.npz"))) == n
    stats = orjson.loads((out / "stats.json").read_bytes())
    val = stats["splits"]["val"]
    assert val["sequences"] == 3
    assert 0.0 < val["occlusion_rate"] < 0.6
    assert 0.0 < val["truncation_rate"] < 0.5
    assert val["people_per_frame"]["max"] <= 5
    assert val["head_size_px"]["min"] > 0
    assert stats["splits"]["train"]["track_length_labeled_frames"]["max"] <= 30
    assert (out / "stats.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_synth_rejects_unknown_size(tmp_path):
    run = CliRunner().invoke(cli, ["synth", "--size", "huge", "--out", str(tmp_path)])
    assert run.exit_code == 2
    assert "'huge' is not one of 'tiny', 'small', 'val'" in run.output


def test_regenerating_a_smaller_size_leaves_no_stale_sequences(tmp_path):
    out = tmp_path / "bench"
    runner = CliRunner()
    assert runner.invoke(cli, ["synth", "--size", "small", "--out", str(out)]).exit_code == 0
    assert runner.invoke(cli, ["synth", "--size", "tiny", "--out", str(out)]).exit_code == 0
    meta = orjson.loads((out / "benchmark.json").read_bytes())
    for split in ("train", "val", "test"):
        assert sorted(p.stem for p in (out / split / "gt").glob("*.json")) == meta["splits"][split]
        assert sorted(p.stem for p in (out / split / "evidence").glob("*.npz")) == meta["splits"][split]
