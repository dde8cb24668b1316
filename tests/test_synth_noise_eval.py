"""'GT + Gaussian noise' predictions on the synthetic val split: sensible, monotone numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import orjson
import pytest
from click.testing import CliRunner

from baselines.synth import generate_benchmark
from evaluator.cli import cli as eval_cli
from evaluator.evaluate import evaluate
from evaluator.formats import load_collection, write_sequence
from evaluator.model import ABSENT, VISIBLE

SIGMAS = (0.0, 0.1, 0.2, 0.3, 0.5)  # noise std in head sizes (0.6 x head-box diagonal)


@pytest.fixture(scope="module")
def val_gt(tmp_path_factory):
    root = generate_benchmark("small", 4, tmp_path_factory.mktemp("small"))
    gt, report = load_collection(root / "val" / "gt", role="gt")
    assert report.ok
    return root, gt


def noisy_predictions(gt, sigma: float, seed: int = 0):
    """Every annotated GT joint moved by N(0, (sigma h)^2) per axis; scores 1, GT track ids."""
    rng = np.random.default_rng(seed)
    pred = {}
    for name, seq in gt.items():
        head = 0.6 * np.hypot(seq.head_boxes[:, 2] - seq.head_boxes[:, 0], seq.head_boxes[:, 3] - seq.head_boxes[:, 1])
        present = ~np.isnan(seq.keypoints[..., 0])
        keypoints = seq.keypoints + rng.normal(size=seq.keypoints.shape) * sigma * head[:, None, None]
        pred[name] = dataclasses.replace(
            seq,
            keypoints=keypoints,
            visibility=np.where(present, VISIBLE, ABSENT).astype(np.int8),
            joint_scores=np.where(present, 1.0, np.nan),
            person_scores=np.ones(seq.num_persons),
            has_occlusion_flags=False,
        )
    return pred


@pytest.fixture(scope="module")
def results(val_gt):
    _, gt = val_gt
    return [evaluate(gt, noisy_predictions(gt, s)) for s in SIGMAS]


def test_noise_free_predictions_score_100(results):
    assert results[0]["pose_estimation"]["ap"]["total"] == pytest.approx(100.0)
    assert results[0]["pose_tracking"]["mota"]["total"] == pytest.approx(100.0)


def test_more_noise_lowers_map(results):
    maps = [r["pose_estimation"]["ap"]["total"] for r in results]
    assert all(a > b for a, b in zip(maps, maps[1:]))
    assert maps[-1] < 40.0


def test_more_noise_lowers_mota(results):
    motas = [r["pose_tracking"]["mota"]["total"] for r in results]
    assert all(a > b for a, b in zip(motas, motas[1:]))
    assert motas[-1] < 0.0  # wrong joints count as both a miss and a false positive


def test_posetrack_eval_cli_agrees_on_noisy_predictions(val_gt, tmp_path, results):
    root, gt = val_gt
    pred_dir = tmp_path / "pred"
    pred_dir.mkdir()
    for name, seq in noisy_predictions(gt, 0.2).items():
        write_sequence(seq, pred_dir / f"{name}.json")
    out = tmp_path / "result.json"
    run = CliRunner().invoke(eval_cli, ["evaluate", str(root / "val" / "gt"), str(pred_dir), "--output-json", str(out), "-q"])
    assert run.exit_code == 0, run.output
    result = orjson.loads(out.read_bytes())
    assert result["pose_estimation"]["ap"]["total"] == pytest.approx(results[2]["pose_estimation"]["ap"]["total"], abs=1e-6)
    assert result["pose_tracking"]["mota"]["total"] == pytest.approx(results[2]["pose_tracking"]["mota"]["total"], abs=1e-6)


def test_noisy_predictions_pass_submission_validation(val_gt):
    from evaluator.validation import validate_submission

    _, gt = val_gt
    report = validate_submission(gt, noisy_predictions(gt, 0.3))
    assert report.errors == []
