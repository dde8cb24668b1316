"""PCKh, trajectory measures, the MOTA-vs-threshold sweep, OKS merging, analysis and properties."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from posetrack_builders import person, sequence, write
from test_clear_mot_motmetrics import random_scene

from evaluator.errors import Report
from evaluator.evaluate import THRESHOLDS, evaluate
from evaluator.formats import load_collection
from evaluator.formats.posetrack18 import read_posetrack18
from evaluator.matching import filter_predictions, frame_pairs, tracking_input
from evaluator.metrics.clear_mot import clear_mot
from evaluator.metrics.clear_mot_sweep import clear_mot_sweep
from evaluator.metrics.oks_posetrack import posetrack_oks_ap
from evaluator.prepare import prepare
from evaluator.protocols import POSETRACK

SEQ = "000001_mpii_test"


def seq_of(doc, role, name=SEQ):
    report = Report()
    seq = read_posetrack18(doc, f"{name}.json", name, report, role=role)
    assert report.ok, report.problems
    return seq


def evaluate_docs(gt_docs, pred_docs, **kwargs):
    gt = {n: seq_of(d, "gt", n) for n, d in gt_docs.items()}
    pred = {n: seq_of(d, "pred", n) for n, d in pred_docs.items()}
    return evaluate(gt, pred, **kwargs)


def test_trajectory_measures_of_a_track_that_vanishes_and_returns():
    # 10 frames; the prediction is absent in frames 3-4 and 7: tracked 7/10 -> partially tracked,
    # two interruptions inside the tracked span -> 2 fragmentations; a second GT track is never
    # predicted (mostly lost); a third is tracked throughout (mostly tracked).
    gt = sequence([[person(1, 100, 100), person(2, 400, 100), person(3, 700, 100)] for _ in range(10)])
    pred = sequence([
        ([person(11, 100, 100)] if f not in (3, 4, 7) else []) + [person(13, 700, 100)] for f in range(10)
    ])
    result = evaluate_docs({SEQ: gt}, {SEQ: pred})
    traj = result["pose_tracking"]["trajectories"]["nose"]
    assert traj == {"trajectories": 3, "mostly_tracked": 1, "partially_tracked": 1, "mostly_lost": 1, "fragmentations": 2}


def test_pckh_over_matched_persons_and_its_occlusion_aware_variant():
    # Matched person: 13 of 15 joints within the threshold; nose off by 20 px (> 15 px), head_top
    # missing. GT flags head_top and nose occluded: occlusion-aware, the missing head_top counts
    # as correct, the wrong nose stays wrong.
    gt = sequence([[person(1, 100, 100, visibility=2, occluded=("nose", "head_top")), person(2, 500, 100)]])
    doc = sequence([[person(1, 100, 100, drop=("head_top",))]])
    nose = 3 * 0  # nose is keypoint 0 in the 2018 order
    doc["annotations"][0]["keypoints"][nose] += 20.0
    result = evaluate_docs({SEQ: gt}, {SEQ: doc})
    pckh = result["pose_estimation"]["pckh"]
    assert pckh["nose"] == 0.0 and pckh["head_top"] == 0.0 and pckh["left_knee"] == 100.0
    assert pckh["total"] == pytest.approx(100 * 13 / 15)  # only the matched person counts
    occ = result["pose_estimation_occlusion"]["pckh"]
    assert occ["head_top"] == 100.0 and occ["nose"] == 0.0
    assert occ["total"] == pytest.approx(100 * 14 / 15)


def test_threshold_option_changes_what_counts_as_correct():
    gt = sequence([[person(1, 100, 100)]])
    pred = sequence([[person(1, 100, 100, shift=(12.0, 0.0))]])  # d = 12 / 30 = 0.4
    assert evaluate_docs({SEQ: gt}, {SEQ: pred})["pose_estimation"]["ap"]["total"] == 100.0
    strict = evaluate_docs({SEQ: gt}, {SEQ: pred}, threshold=1 / 3)  # 20 % of the diagonal
    assert strict["pose_estimation"]["ap"]["total"] == 0.0
    assert strict["pose_tracking"]["mota"]["total"] == -100.0  # 1 miss + 1 FP per joint


def test_mota_sweep_keeps_confident_predictions_only():
    gt = sequence([[person(1, 100, 100)] for _ in range(4)])
    # A correct track (score 0.9) and a false-positive track far away (score 0.3).
    pred = sequence([[person(1, 100, 100, score=0.9), person(2, 600, 400, score=0.3)] for _ in range(4)])
    sweep = evaluate_docs({SEQ: gt}, {SEQ: pred})["pose_tracking"]["mota_vs_threshold"]
    mota = dict(zip(sweep["thresholds"], sweep["mota"]))
    assert mota[0.0] == 0.0 and mota[0.3] == 0.0  # FP kept while t <= 0.3
    assert mota[0.35] == 100.0 and mota[0.9] == 100.0
    assert mota[0.95] == 0.0  # everything filtered: all misses
    assert sweep["best_threshold"] == 0.35 and sweep["best_mota"] == 100.0
    assert sweep["mean_mota"] == pytest.approx(100 * 12 / 20)


def test_all_predictions_below_every_threshold():
    gt = sequence([[person(1, 100, 100)] for _ in range(3)])
    pred = sequence([[person(1, 100, 100, score=0.01)] for _ in range(3)])
    sweep = evaluate_docs({SEQ: gt}, {SEQ: pred})["pose_tracking"]["mota_vs_threshold"]
    assert sweep["mota"][0] == 100.0 and all(v == 0.0 for v in sweep["mota"][1:])


@pytest.mark.parametrize("seed", range(6))
def test_sweep_equals_clear_mot_on_filtered_predictions(seed):
    rng = np.random.default_rng(100 + seed)
    docs = []
    for s in range(3):
        gt_frames, pred_frames = random_scene(rng, frames=10)
        for people in pred_frames:
            for ann in people:
                ann["score"] = float(rng.uniform(0, 1))
            if people and rng.random() < 0.5:  # crowd the scene: a near-duplicate causes conflicts
                dup = copy.deepcopy(people[0])
                dup["track_id"] = 5000 + len(people)
                dup["keypoints"] = [v + 2.0 if i % 3 != 2 and v else v for i, v in enumerate(dup["keypoints"])]
                dup["score"] = float(rng.uniform(0, 1))
                people.append(dup)
        docs.append((seq_of(sequence(gt_frames, vid=s + 1), "gt", f"s{s}"), seq_of(sequence(pred_frames, vid=s + 1), "pred", f"s{s}")))
    inputs = [tracking_input(ep := prepare(g, p, POSETRACK), frame_pairs(ep), dummy_entries=False) for g, p in docs]
    sweep = clear_mot_sweep(inputs, THRESHOLDS)
    for k, thr in enumerate(THRESHOLDS):
        filtered, _ = clear_mot([filter_predictions(t, ~(t.pred_score < thr)) for t in inputs])
        for field in filtered.FIELDS:
            np.testing.assert_allclose(getattr(sweep, field)[:, k], getattr(filtered, field), err_msg=f"{field} at {thr}")


def test_oks_ap_merged_over_sequences_equals_one_collection_evaluation(tmp_path):
    rng = np.random.default_rng(3)
    gt_docs, pred_docs = {}, {}
    for v in range(1, 4):
        gt_frames, pred_frames = random_scene(rng, frames=6)
        for people in pred_frames:
            for ann in people:
                ann["score"] = float(np.round(rng.uniform(0, 1), 1))  # ties across sequences
        gt_docs[f"00000{v}_mpii_test"] = sequence(gt_frames, vid=v)
        pred_docs[f"00000{v}_mpii_test"] = sequence(pred_frames, vid=v)
    write(tmp_path / "gt", gt_docs)
    write(tmp_path / "pred", pred_docs)
    gt, _ = load_collection(tmp_path / "gt", "gt")
    pred, _ = load_collection(tmp_path / "pred", "pred")
    assert evaluate(gt, pred)["oks_ap"] == posetrack_oks_ap(gt, pred)


def test_analysis_ranks_sequences_by_mota_and_correlates_map():
    gt_docs, pred_docs = {}, {}
    for v, noise in ((1, 0.0), (2, 13.0), (3, 20.0)):
        gt_docs[f"s{v}"] = sequence([[person(1, 100, 100), person(2, 400, 100)] for _ in range(4)], vid=v)
        pred_docs[f"s{v}"] = sequence(
            [[person(1, 100, 100, shift=(noise, 0)), person(2, 400, 100, shift=(0, noise * (f % 2) * 1.3))] for f in range(4)], vid=v
        )
    analysis = evaluate_docs(gt_docs, pred_docs)["analysis"]
    ranking = [row["sequence"] for row in analysis["difficulty_ranking"]]
    assert ranking == ["s3", "s2", "s1"]  # hardest first
    assert analysis["map_mota_correlation"]["num_sequences"] == 3
    assert analysis["map_mota_correlation"]["pearson"] > 0.5


def test_bootstrap_intervals_are_seeded_and_contain_the_estimate(tmp_path):
    rng = np.random.default_rng(9)
    gt_docs, pred_docs = {}, {}
    for v in range(1, 6):
        gt_frames, pred_frames = random_scene(rng, frames=6)
        gt_docs[f"s{v}"] = sequence(gt_frames, vid=v)
        pred_docs[f"s{v}"] = sequence(pred_frames, vid=v)
    a = evaluate_docs(gt_docs, pred_docs, bootstrap=200, seed=1)
    b = evaluate_docs(gt_docs, pred_docs, bootstrap=200, seed=1)
    assert a["ci95"] == b["ci95"]
    low, high = a["ci95"]["mota"]
    assert low <= a["pose_tracking"]["mota"]["total"] <= high


# --- properties ------------------------------------------------------------------------------

scene_seeds = st.integers(min_value=0, max_value=10_000)


def _scene(seed):
    rng = np.random.default_rng(seed)
    gt_frames, pred_frames = random_scene(rng, frames=5)
    for people in pred_frames:
        for ann in people:
            ann["score"] = float(rng.uniform(0, 1))
    return gt_frames, pred_frames


def _headlines(result):
    pe, pt = result["pose_estimation"], result["pose_tracking"]
    return {
        "ap": pe["ap"]["total"], "mota": pt["mota"]["total"], "hota": pt["hota"]["hota"]["total"],
        "idf1": pt["idf1"]["idf1"]["total"], "pckh": pe["pckh"]["total"], "motp": pt["motp"]["total"],
        "best_mota": pt["mota_vs_threshold"]["best_mota"],
    }


def _someone_passes_for_another(gt_frames) -> bool:
    """Whether, in some frame, every joint of one GT person lies within PCKh@0.5 of another's
    (the person assignment of AP, poseval's, then keeps the lower GT index for both copies)."""
    for people in gt_frames:
        for a in people:
            ka = np.array(a["keypoints"], float).reshape(-1, 3)
            head = 0.6 * np.hypot(*a["bbox_head"][2:])
            for b in people:
                if b is a:
                    continue
                kb = np.array(b["keypoints"], float).reshape(-1, 3)
                both = (ka[:, 2] > 0) & (kb[:, 2] > 0)
                if both.any() and np.all(np.hypot(*(ka[both, :2] - kb[both, :2]).T) <= 0.5 * head):
                    return True
    return False


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene_seeds)
def test_perfect_predictions_give_100_everywhere(seed):
    gt_frames, _ = _scene(seed)
    assume(not _someone_passes_for_another(gt_frames))  # see the next test
    pred_frames = [[{**copy.deepcopy(a), "track_id": a["track_id"] + 50, "score": 1.0} for a in people] for people in gt_frames]
    heads = _headlines(evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(pred_frames)}))
    for name, value in heads.items():
        assert value == pytest.approx(100.0), name


def test_perfect_copies_of_two_people_within_half_a_head_lose_ap_under_the_poseval_assignment():
    # Kept from poseval in both protocols (docs/protocols.md): each prediction keeps its best GT
    # by PCKh with ties to the lowest GT index, so the copy of person 1 also picks person 0 and
    # loses; tracking (motmetrics' minimum-distance assignment) is unaffected. Seed 1131 of the
    # property above: people 0 and 1 are 5-17 px apart with 30 px heads.
    gt_frames, _ = _scene(1131)
    assert _someone_passes_for_another(gt_frames)
    pred_frames = [[{**copy.deepcopy(a), "track_id": a["track_id"] + 50, "score": 1.0} for a in people] for people in gt_frames]
    heads = _headlines(evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(pred_frames)}))
    assert heads["ap"] < 100.0
    assert heads["mota"] == pytest.approx(100.0) and heads["pckh"] == pytest.approx(100.0)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene_seeds, st.permutations(range(8)))
def test_permuting_track_ids_changes_nothing(seed, permutation):
    gt_frames, pred_frames = _scene(seed)
    ids = sorted({a["track_id"] for people in pred_frames for a in people})
    mapping = {old: 7000 + permutation[i % 8] * 100 + i for i, old in enumerate(ids)}
    renamed = [[{**a, "track_id": mapping[a["track_id"]]} for a in people] for people in pred_frames]
    a = evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(pred_frames)})
    b = evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(renamed)})
    # Equal up to floating-point summation order (HOTA sums over ids in id order).
    assert _headlines(b) == pytest.approx(_headlines(a), rel=1e-12, abs=1e-12)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene_seeds, st.integers(min_value=0, max_value=4))
def test_a_far_away_false_positive_never_raises_a_score(seed, frame):
    gt_frames, pred_frames = _scene(seed)
    more = copy.deepcopy(pred_frames)
    more[frame].append(person(9999, 5000, 5000, score=0.5, joint_score=0.5))
    a = _headlines(evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(pred_frames)}))
    b = _headlines(evaluate_docs({SEQ: sequence(gt_frames)}, {SEQ: sequence(more)}))
    for name in ("ap", "mota", "hota", "idf1", "best_mota"):
        if a[name] is not None and b[name] is not None:
            assert b[name] <= a[name] + 1e-9, name
