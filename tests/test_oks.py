"""OKS-AP: the COCO conformance case, live pycocotools on random files, validation, PoseTrack variant."""

from __future__ import annotations

import contextlib
import copy
import io
import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import data_path
from hypothesis import given, settings
from hypothesis import strategies as st
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from evaluator.cli import cli
from evaluator.errors import Report
from evaluator.formats.coco import read_coco_ground_truth, read_coco_results
from evaluator.joints import JOINT_INDEX, NUM_JOINTS
from evaluator.metrics.oks import (
    COCO_SIGMAS,
    POSETRACK_SIGMAS,
    STAT_NAMES,
    coco_keypoint_eval,
)
from evaluator.metrics.oks_posetrack import posetrack_oks_ap
from evaluator.model import Sequence


def pycocotools_stats(gt_doc: dict, results: list) -> dict[str, float]:
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = copy.deepcopy(gt_doc)
        coco_gt.createIndex()
        coco_dt = coco_gt.loadRes(copy.deepcopy(results))
        ev = COCOeval(coco_gt, coco_dt, "keypoints")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return dict(zip(STAT_NAMES, (float(v) for v in ev.stats)))


def own_stats(tmp_path, gt_doc: dict, results: list) -> dict[str, float]:
    (tmp_path / "gt.json").write_text(json.dumps(gt_doc))
    (tmp_path / "res.json").write_text(json.dumps(results))
    report = Report()
    gt = read_coco_ground_truth(tmp_path / "gt.json", report)
    det = read_coco_results(tmp_path / "res.json", gt, report)
    assert report.ok, report.problems
    return coco_keypoint_eval(gt, det).stats


def random_coco(rng: np.random.Generator, num_images: int = 6, crowd: bool = True, boxes: bool = False):
    """Random GT and results: varied sizes (all area ranges), crowds, unlabeled persons, >20 dets, tied scores."""
    images = [{"id": int(i)} for i in rng.choice(10_000, size=num_images, replace=False)]
    categories = [{"id": 1, "name": "person"}, {"id": 3, "name": "other"}]
    anns, results = [], []
    for image in images:
        for _ in range(int(rng.integers(0, 5))):
            scale = float(rng.choice([20.0, 60.0, 150.0]))
            centre = rng.uniform(0, 400, size=2)
            xy = centre + rng.normal(0, scale / 3, size=(17, 2))
            v = rng.choice([0, 1, 2], size=17, p=[0.3, 0.2, 0.5])
            if rng.random() < 0.1:
                v[:] = 0
            kp = np.concatenate([np.where(v[:, None] > 0, xy, 0), v[:, None]], axis=1).ravel()
            anns.append({
                "id": len(anns) + 1, "image_id": image["id"], "category_id": int(rng.choice([1, 1, 1, 3])),
                "keypoints": kp.tolist(), "num_keypoints": int((v > 0).sum()),
                "area": float(scale * scale * rng.uniform(0.5, 1.5)),
                "bbox": [float(centre[0] - scale), float(centre[1] - scale), 2 * scale, 2 * scale],
                "iscrowd": int(crowd and rng.random() < 0.1),
            })
            for _ in range(int(rng.integers(0, 4))):
                noisy = xy + rng.normal(0, scale * rng.choice([0.02, 0.1, 0.3]), size=(17, 2))
                results.append(_result(rng, image["id"], noisy, boxes, anns[-1]["category_id"]))
        for _ in range(int(rng.integers(0, 25 if rng.random() < 0.3 else 3))):
            clutter = rng.uniform(0, 400, size=2) + rng.normal(0, 30, size=(17, 2))
            results.append(_result(rng, image["id"], clutter, boxes, 1))
    doc = {"images": images, "annotations": anns, "categories": categories}
    return doc, results


def _result(rng, image_id, xy, boxes, category):
    score = float(rng.choice([0.5, 0.9])) if rng.random() < 0.2 else float(rng.random())
    kp = np.concatenate([xy, rng.random((17, 1))], axis=1).ravel().tolist()
    res = {"image_id": image_id, "category_id": category, "keypoints": kp, "score": score}
    if boxes:
        x0, y0 = xy.min(axis=0)
        x1, y1 = xy.max(axis=0)
        res["bbox"] = [float(x0), float(y0), float(x1 - x0) * 1.1, float(y1 - y0) * 1.1]
    return res


def test_conformance_case_matches_expected_and_live_pycocotools():
    folder = data_path("coco")
    expected = json.loads((folder / "expected.json").read_text())["stats"]
    report = Report()
    gt = read_coco_ground_truth(folder / "example_coco_val.json", report)
    det = read_coco_results(folder / "example_coco_preds.json", gt, report)
    assert report.ok
    stats = coco_keypoint_eval(gt, det).stats
    live = pycocotools_stats(
        json.loads((folder / "example_coco_val.json").read_text()),
        json.loads((folder / "example_coco_preds.json").read_text()),
    )
    for name in STAT_NAMES:
        assert stats[name] == pytest.approx(expected[name], abs=1e-9)
        assert stats[name] == pytest.approx(live[name], abs=1e-9)
    assert stats["AP"] == pytest.approx(0.8608896054440609, abs=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_random_files_match_live_pycocotools(tmp_path, seed):
    rng = np.random.default_rng(seed)
    gt_doc, results = random_coco(rng, boxes=seed % 3 == 2)
    assert results, "pycocotools cannot load an empty results list: every seed here must give results"
    live = pycocotools_stats(gt_doc, results)
    ours = own_stats(tmp_path, gt_doc, results)
    for name in STAT_NAMES:
        assert ours[name] == pytest.approx(live[name], abs=1e-9), name


def test_perfect_detections_give_ap_one(tmp_path):
    gt_doc, _ = random_coco(np.random.default_rng(4), crowd=False)
    results = [
        {"image_id": a["image_id"], "category_id": a["category_id"], "keypoints": a["keypoints"], "score": 1.0}
        for a in gt_doc["annotations"] if a["num_keypoints"] > 0
    ]
    stats = own_stats(tmp_path, gt_doc, results)
    assert stats["AP"] == pytest.approx(1.0) and stats["AR"] == pytest.approx(1.0)


def test_empty_results_give_zero_ap(tmp_path):
    gt_doc, _ = random_coco(np.random.default_rng(5), crowd=False)
    stats = own_stats(tmp_path, gt_doc, [])
    assert stats["AP"] == 0.0 and stats["AR"] == 0.0


def test_only_crowd_gt_gives_undefined_minus_one(tmp_path):
    kp = [10.0, 10.0, 2.0] * 17
    gt_doc = {
        "images": [{"id": 1}], "categories": [{"id": 1}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "keypoints": kp, "num_keypoints": 17,
                         "area": 100.0, "bbox": [0, 0, 20, 20], "iscrowd": 1}],
    }
    results = [{"image_id": 1, "category_id": 1, "keypoints": kp, "score": 0.9}]
    assert own_stats(tmp_path, gt_doc, results)["AP"] == -1.0
    assert pycocotools_stats(gt_doc, results)["AP"] == -1.0


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_far_away_false_positive_never_raises_ap(seed):
    rng = np.random.default_rng(seed)
    gt_doc, results = random_coco(rng, num_images=3, crowd=False)
    gt, det = _sets(gt_doc, results)
    far = results + [{"image_id": gt_doc["images"][0]["id"], "category_id": 1,
                      "keypoints": [1e6, 1e6, 1.0] * 17, "score": 1.0}]
    gt2, det2 = _sets(gt_doc, far)
    before, after = coco_keypoint_eval(gt, det).stats, coco_keypoint_eval(gt2, det2).stats
    assert after["AP"] <= before["AP"] + 1e-12 or before["AP"] == -1.0


def _sets(gt_doc, results):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        (folder / "gt.json").write_text(json.dumps(gt_doc))
        (folder / "res.json").write_text(json.dumps(results))
        report = Report()
        gt = read_coco_ground_truth(folder / "gt.json", report)
        det = read_coco_results(folder / "res.json", gt, report)
    assert report.ok
    return gt, det


def test_bad_gt_file_names_file_path_and_expectation(tmp_path):
    doc = {"images": [{"id": 1}], "categories": [{"id": 1}],
           "annotations": [{"image_id": 2, "category_id": 1, "keypoints": [1, 2, 3], "area": -1, "bbox": [0, 0, 1]}]}
    (tmp_path / "gt.json").write_text(json.dumps(doc))
    report = Report()
    assert read_coco_ground_truth(tmp_path / "gt.json", report) is None
    paths = {p.path: p for p in report.errors}
    assert set(paths) == {"annotations[0].image_id", "annotations[0].keypoints", "annotations[0].area", "annotations[0].bbox"}
    assert paths["annotations[0].keypoints"].expected.startswith("a list of 51 finite numbers")
    assert all(p.file == str(tmp_path / "gt.json") for p in report.errors)


def test_results_must_be_a_list(tmp_path):
    folder = data_path("coco")
    report = Report()
    gt = read_coco_ground_truth(folder / "example_coco_val.json", report)
    (tmp_path / "res.json").write_text(json.dumps({"annotations": []}))
    assert read_coco_results(tmp_path / "res.json", gt, report) is None
    assert report.errors[0].found == "an object" and "list of keypoint results" in report.errors[0].expected


def test_cli_prints_summary_and_writes_json(tmp_path):
    folder = data_path("coco")
    out = tmp_path / "out.json"
    result = CliRunner().invoke(cli, ["coco", str(folder / "example_coco_val.json"),
                                      str(folder / "example_coco_preds.json"), "--output-json", str(out)])
    assert result.exit_code == 0, result.output
    assert "maxDets= 20 ] = 0.861" in result.output
    assert json.loads(out.read_text())["stats"]["AP50"] == pytest.approx(0.993145468392993, abs=1e-12)


def test_cli_exits_2_with_every_problem(tmp_path):
    folder = data_path("coco")
    (tmp_path / "res.json").write_text(json.dumps([{"image_id": -5, "category_id": 1, "keypoints": [0] * 51},
                                                    {"image_id": 785, "category_id": 1, "keypoints": [0] * 50, "score": 1}]))
    result = CliRunner().invoke(cli, ["coco", str(folder / "example_coco_val.json"), str(tmp_path / "res.json")])
    assert result.exit_code == 2
    assert "[0].image_id" in result.output and "[0].score" in result.output and "[1].keypoints" in result.output


# --- PoseTrack collections -----------------------------------------------------------------


def sequence(name: str, frames: list[list[tuple[int, np.ndarray]]], *, scores=None, boxes: bool = True,
             regions: tuple = ()) -> Sequence:
    """Sequence with one labeled frame per entry; each person (track id, (15, 2) joints, NaN = absent)."""
    persons = [(f, tid, pts) for f, people in enumerate(frames) for tid, pts in people]
    n = len(persons)
    arrays = Sequence.empty_persons(n)
    for i, (f, tid, pts) in enumerate(persons):
        arrays["person_frame"][i] = f
        arrays["track_ids"][i] = tid
        arrays["keypoints"][i] = pts
        arrays["visibility"][i] = np.where(np.isnan(pts[:, 0]), 0, 2)
        arrays["joint_scores"][i] = np.where(np.isnan(pts[:, 0]), np.nan, 0.8)
        if scores is not None:
            arrays["person_scores"][i] = scores[i]
        if boxes and not np.isnan(pts).all():
            x0, y0 = np.nanmin(pts, axis=0)
            x1, y1 = np.nanmax(pts, axis=0)
            arrays["boxes"][i] = (x0, y0, x1 - x0, y1 - y0)
    num_frames = len(frames)
    return Sequence(
        name=name, source=f"{name}.json", image_ids=np.arange(num_frames, dtype=np.int64) + 1000,
        frame_ids=np.arange(num_frames, dtype=np.int64), file_names=tuple(f"{k}.jpg" for k in range(num_frames)),
        is_labeled=np.ones(num_frames, dtype=bool),
        ignore_regions=tuple(regions[k] if k < len(regions) else () for k in range(num_frames)), **arrays,
    )


def person(x: float, y: float, size: float = 100.0, rng=None) -> np.ndarray:
    rng = rng or np.random.default_rng(int(x * 7 + y))
    return np.array([x, y]) + rng.uniform(0, size, size=(NUM_JOINTS, 2))


def test_posetrack_sigmas_document_head_joints():
    assert POSETRACK_SIGMAS[JOINT_INDEX["head_top"]] == 0.06
    assert POSETRACK_SIGMAS[JOINT_INDEX["head_bottom"]] == 0.08
    assert POSETRACK_SIGMAS[JOINT_INDEX["nose"]] == COCO_SIGMAS[0]
    assert POSETRACK_SIGMAS[JOINT_INDEX["left_hip"]] == COCO_SIGMAS[11]


def test_posetrack_perfect_predictions_give_100():
    frames = [[(1, person(0, 0)), (2, person(300, 0))], [(1, person(5, 5)), (2, person(310, 0))]]
    gt = {"a": sequence("a", frames)}
    pred = {"a": sequence("a", frames, scores=[0.9, 0.8, 0.7, 0.6], boxes=False)}
    result = posetrack_oks_ap(gt, pred)
    assert result["AP"] == pytest.approx(100.0) and result["AR"] == pytest.approx(100.0)


def test_posetrack_missing_sequence_and_far_predictions_give_zero():
    frames = [[(1, person(0, 0))]]
    gt = {"a": sequence("a", frames), "b": sequence("b", frames)}
    pred = {"a": sequence("a", [[(5, person(5000, 5000))]], scores=[0.9])}
    result = posetrack_oks_ap(gt, pred)
    assert result["AP"] == 0.0 and result["AR"] == 0.0


def test_posetrack_missing_predicted_joints_lower_oks():
    pts = person(0, 0)
    partial = pts.copy()
    partial[:7] = np.nan  # 7 of 15 joints missing: OKS = 8/15 < 0.55
    gt = {"a": sequence("a", [[(1, pts)]])}
    pred = {"a": sequence("a", [[(1, partial)]], scores=[1.0])}
    result = posetrack_oks_ap(gt, pred)
    # Matched only at thresholds 0.50 (OKS 0.533 >= 0.5): 1 of 10 thresholds.
    assert result["AP50"] == pytest.approx(100.0)
    assert result["AP75"] == 0.0
    assert result["AP"] == pytest.approx(10.0)


def test_posetrack_ignore_regions_remove_gt_and_predicted_joints_inside():
    a, b = person(0, 0), person(300, 0)
    square = np.array([[-10.0, -10.0], [150.0, -10.0], [150.0, 150.0], [-10.0, 150.0]])
    clutter_square = np.array([[590.0, 590.0], [800.0, 590.0], [800.0, 800.0], [590.0, 800.0]])
    pred = {"a": sequence("a", [[(7, b), (8, person(600, 600))]], scores=[0.9, 0.95], boxes=False)}
    without = posetrack_oks_ap({"a": sequence("a", [[(1, a), (2, b)]])}, pred)
    regions = ((square, clutter_square),)
    with_regions = posetrack_oks_ap({"a": sequence("a", [[(1, a), (2, b)]], regions=regions)}, pred)
    # Without regions: person a is missed and the clutter is a false positive ahead of b.
    assert without["AR"] == pytest.approx(50.0)
    # With them: a is ignored (no joints left) and the clutter inside a region is dropped.
    assert with_regions["AP"] == pytest.approx(100.0) and with_regions["AR"] == pytest.approx(100.0)
