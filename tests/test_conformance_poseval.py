"""Every poseval conformance case reproduces the official evaluator's numbers to 1e-6."""

from __future__ import annotations

import json
import math
import os

import pytest
from conftest import DATA_ROOT, data_path

from evaluator.evaluate import evaluate
from evaluator.formats import load_collection
from evaluator.joints import COLUMN_GROUPS, JOINT_NAMES

METRICS = {
    "ap": ("pose_estimation", "ap"),
    "ap_precision": ("pose_estimation", "precision"),
    "ap_recall": ("pose_estimation", "recall"),
    "mota": ("pose_tracking", "mota"),
    "mot_precision": ("pose_tracking", "precision"),
    "mot_recall": ("pose_tracking", "recall"),
    "motp_2017": ("pose_tracking", "motp"),
}
TOLERANCE = 1e-6


def _cases() -> list[str]:
    root = DATA_ROOT / "poseval"
    if not root.is_dir():
        raise FileNotFoundError(f"conformance cases missing: {root}")
    return sorted(d for d in os.listdir(root) if (root / d / "expected.json").is_file())


def _mismatches(expected: dict, result: dict, order: list[str]) -> list[str]:
    out = []
    for key, (task, metric) in METRICS.items():
        values = result[task][metric]
        for name, want in zip(order, expected[key]):
            got = values[name]
            want = math.nan if want is None else want
            got = math.nan if got is None else got
            if not ((math.isnan(want) and math.isnan(got)) or abs(want - got) <= TOLERANCE):
                out.append(f"{key}[{name}]: expected {want}, got {got}")
    return out


def _evaluate_case(case: str) -> tuple[dict, dict]:
    folder = data_path("poseval", case)
    expected = json.loads((folder / "expected.json").read_text())
    gt, gt_report = load_collection(folder / "gt", "gt")
    pred, pred_report = load_collection(folder / "pred", "pred")
    assert gt_report.ok and pred_report.ok
    return expected, evaluate(gt, pred, protocol="poseval", per_sequence=True)


@pytest.mark.parametrize("case", _cases())
def test_case_matches_official_totals_and_per_sequence(case):
    expected, result = _evaluate_case(case)
    order = expected["index_order"]
    assert order[:-1] and set(order[:-1]) == set(JOINT_NAMES) and order[-1] == "total"
    problems = _mismatches(expected["total"], result, order)
    assert sorted(result["per_sequence"]) == sorted(expected["per_sequence"])
    for name, seq_expected in expected["per_sequence"].items():
        problems += [f"{name}: {p}" for p in _mismatches(seq_expected, result["per_sequence"][name], order)]
    assert not problems, "\n".join(problems[:20])


def _column(values: dict, column: str) -> float:
    joints = [values[JOINT_NAMES[j]] for j in COLUMN_GROUPS[column]]
    return sum(joints) / len(joints)


def test_handcrafted_tiny_hand_derived_numbers():
    # Computed by hand (tests/data/README.md): AP 60.4 on every column; MOTA Head 0,
    # Shou 0, Elb 10, Wri 10, Hip 20, Knee 20, Ankl 20, Total 10.7; MOTP 92.9 (2017).
    _, result = _evaluate_case("handcrafted_tiny")
    ap = result["pose_estimation"]["ap"]
    for column in COLUMN_GROUPS:
        assert _column(ap, column) == pytest.approx(60.416666666666664, abs=1e-9)
    assert ap["total"] == pytest.approx(725 / 12, abs=1e-9)
    mota = result["pose_tracking"]["mota"]
    expected_mota = {"Head": 0.0, "Shou": 0.0, "Elb": 10.0, "Wri": 10.0, "Hip": 20.0, "Knee": 20.0, "Ankl": 20.0}
    for column, value in expected_mota.items():
        assert _column(mota, column) == pytest.approx(value, abs=1e-9)
    assert mota["total"] == pytest.approx(160 / 15, abs=1e-9)
    assert result["pose_tracking"]["motp"]["total"] == pytest.approx(92.8888888888889, abs=1e-9)
