"""Baselines end to end on the tiny synthetic benchmark: predictions, determinism, reference scores."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from baselines.cli import cli as baselines_cli
from baselines.pairwise import train_from_benchmark
from baselines.reference import reference_scores
from baselines.runner import BASELINE_NAMES, run_baseline
from baselines.synth import generate_benchmark
from evaluator.formats import load_collection
from evaluator.reference_check import compare
from evaluator.validation import validate_submission


@pytest.fixture(scope="module")
def tiny_benchmark(tmp_path_factory):
    return generate_benchmark("tiny", 0, tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def models(tiny_benchmark):
    return train_from_benchmark(tiny_benchmark)


@pytest.fixture(scope="module")
def blind_benchmark(tiny_benchmark, tmp_path_factory):
    """A copy without val/test GT: a baseline that reads it fails."""
    copy = tmp_path_factory.mktemp("blind") / "bench"
    shutil.copytree(tiny_benchmark, copy)
    shutil.rmtree(copy / "val" / "gt")
    shutil.rmtree(copy / "test" / "gt")
    return copy


def test_baseline_names():
    assert BASELINE_NAMES == ("argmax", "ljpa", "bbox-ljpa", "stgraph")


@pytest.mark.parametrize("name", ["argmax", "stgraph"])
def test_predictions_are_valid_and_read_no_val_gt(name, tiny_benchmark, blind_benchmark, models, tmp_path):
    out = run_baseline(name, blind_benchmark, "val", tmp_path / name, models=models)
    gt, _ = load_collection(tiny_benchmark / "val" / "gt", "gt")
    pred, report = load_collection(out, "pred")
    assert report.ok
    assert sorted(pred) == sorted(gt)
    assert validate_submission(gt, pred).ok
    assert sum(seq.num_persons for seq in pred.values()) > 0
    for seq in pred.values():
        assert np.isfinite(seq.person_scores).all()
        present = np.isfinite(seq.keypoints[:, :, 0])
        assert np.isfinite(seq.joint_scores[present]).all()


def test_stgraph_predictions_are_byte_identical_across_runs(tiny_benchmark, models, tmp_path):
    a = run_baseline("stgraph", tiny_benchmark, "test", tmp_path / "a", models=models)
    b = run_baseline("stgraph", tiny_benchmark, "test", tmp_path / "b", models=models)
    for path in sorted(a.iterdir()):
        assert path.read_bytes() == (b / path.name).read_bytes()


def test_training_is_deterministic(tiny_benchmark, models):
    again = train_from_benchmark(tiny_benchmark)
    assert np.array_equal(again.spatial.table, models.spatial.table)
    assert np.array_equal(again.unary_coef, models.unary_coef)
    assert np.array_equal(again.temporal_coef, models.temporal_coef)


def test_reference_document_records_benchmark_and_protocol(tiny_benchmark, tmp_path):
    doc = reference_scores(tiny_benchmark, names=("argmax",))
    assert doc["benchmark"] == {"size": "tiny", "seed": 0, "generator_version": doc["benchmark"]["generator_version"]}
    assert doc["protocol"] == "posetrack" and doc["split"] == "test"
    metrics = doc["baselines"]["argmax"]
    assert 0.0 < metrics["pose_estimation"]["ap"]["total"] <= 100.0
    assert compare(doc, json.loads(json.dumps(doc))).ok


def test_run_command_writes_one_file_per_sequence(tiny_benchmark, tmp_path):
    result = CliRunner().invoke(baselines_cli, ["run", "argmax", "--benchmark", str(tiny_benchmark), "--split", "test",
                                                "--out", str(tmp_path / "pred"), "--no-progress"])
    assert result.exit_code == 0, result.output
    names = json.loads((tiny_benchmark / "benchmark.json").read_text())["splits"]["test"]
    assert sorted(p.stem for p in (tmp_path / "pred").iterdir()) == sorted(names)


def test_run_command_exits_2_on_a_missing_benchmark(tmp_path):
    result = CliRunner().invoke(baselines_cli, ["run", "argmax", "--benchmark", str(tmp_path / "nope"),
                                                "--out", str(tmp_path / "pred"), "--no-progress"])
    assert result.exit_code == 2
    assert "nope/benchmark.json" in result.output


def test_a_sequence_without_persons_is_written_and_reads_back_empty(tiny_benchmark, tmp_path):
    from baselines.evidence import evidence_path, read_evidence
    from baselines.predictions import prediction_sequence, write_prediction

    evidence = read_evidence(evidence_path(tiny_benchmark, "val", "000003_synth_val"))
    empty = prediction_sequence(evidence, "val", np.zeros(0), np.zeros(0), np.zeros((0, 15, 2)), np.zeros((0, 15)),
                                np.zeros(0))
    pred, report = load_collection(write_prediction(empty, tmp_path), "pred")
    assert report.ok
    assert pred["000003_synth_val"].num_persons == 0
    assert pred["000003_synth_val"].num_frames == evidence.num_frames
