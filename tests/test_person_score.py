"""The person score of the MOTA-vs-threshold sweep is an exact mean (issue 16.7)."""

from __future__ import annotations

import json
import math

import numpy as np
from click.testing import CliRunner
from posetrack_builders import person, sequence, write

from evaluator.cli import cli
from evaluator.metrics.exact_mean import nan_row_mean


def test_equal_scores_give_exactly_that_score():
    for value in (0.3, 0.1, 0.7, 0.95, 1 / 3):
        for n in range(1, 18):
            row = np.full((1, 15), np.nan)
            row[0, :min(n, 15)] = value
            assert nan_row_mean(row)[0] == value
    assert np.nansum([0.3] * 15) / 15 < 0.3  # the naive mean that dropped persons one step early


def test_agrees_with_fsum_row_by_row():
    rng = np.random.default_rng(7)
    rows = rng.uniform(0, 1, (20000, 15))
    rows[rng.random(rows.shape) < 0.3] = np.nan
    rows[:2000] = np.round(rows[:2000], 2)  # scores of few digits, like real files
    rows[2000:4000] *= 10.0 ** rng.integers(-8, 8, (2000, 15))
    got = nan_row_mean(rows)
    for row, mean in zip(rows, got):
        given = row[~np.isnan(row)].tolist()
        expected = math.fsum(given) / len(given) if given else math.nan
        assert (math.isnan(mean) and math.isnan(expected)) or mean == min(max(expected, min(given)), max(given))


def test_rows_without_scores_are_nan():
    out = nan_row_mean(np.array([[np.nan, np.nan], [0.5, np.nan]]))
    assert np.isnan(out[0]) and out[1] == 0.5


def test_mota_at_threshold_030_keeps_a_person_scored_030_everywhere(tmp_path):
    # The case: 1 frame, 1 GT person, the same person predicted with scores [0.3] * 17.
    gt = sequence([[person(1, 100, 100)]])
    pred = sequence([[person(1, 100, 100)]])
    for ann in pred["annotations"]:
        ann["scores"] = [0.3] * 17
        ann.pop("score", None)
    write(tmp_path / "gt", {"000001_mpii_test": gt})
    write(tmp_path / "pred", {"000001_mpii_test": pred})
    out = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["evaluate", str(tmp_path / "gt"), str(tmp_path / "pred"), "--bootstrap", "0",
                                      "--output-json", str(out), "-q"])
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    sweep = doc["pose_tracking"]["mota_vs_threshold"]
    at = dict(zip(sweep["thresholds"], sweep["mota"]))
    assert at[0.25] == 100.0 and at[0.3] == 100.0 and at[0.35] == 0.0
