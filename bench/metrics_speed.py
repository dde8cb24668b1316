"""Speed of keypoint HOTA + IDF1 + bootstrap intervals at PoseTrack-val scale, against json.load.

Builds a random val-scale set of per-sequence metric inputs (170 sequences x 30 frames x 15 joints
x ~7 people, predictions = noisy GT with identity switches, misses and clutter), writes the
PoseTrack 2018 GT and prediction files those persons would fill, and times in the same run:

* reference: ``json.load`` of all those files (what any evaluator must at least do);
* ``hota_stats`` + ``idf1_stats`` of every sequence, and their results;
* the bootstrap intervals (1,000 resamples) of Total mAP, MOTA, HOTA and IDF1;
* and, separately, the COCO keypoint evaluation (``posetrack-eval coco``'s code) on a random
  COCO-style file pair against pycocotools on the same files (when pycocotools is installed).

Prints each time and its ratio to its reference. Usage: ``python bench/metrics_speed.py
[--sequences 170] [--repeat 3] [--coco-images 1000]`` (best of ``repeat`` for every timing).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from evaluator.joints import NUM_JOINTS
from evaluator.metrics.bootstrap import hota_ci, idf1_ci, map_ci, mota_ci
from evaluator.metrics.hota import hota_result, hota_stats, merge_hota_stats
from evaluator.metrics.idf1 import idf1_result, idf1_stats, merge_id_stats
from evaluator.metrics.inputs import DetectionInput, TrackingInput

FRAMES, PEOPLE, GATE = 30, 7, 0.5


def scene(rng: np.random.Generator, seq: int):
    """One sequence: GT (F, T, J, 2) positions in head units, predictions, presence masks, ids."""
    start = rng.uniform(0, 12, size=(PEOPLE, 2))
    velocity = rng.normal(0, 0.08, size=(PEOPLE, 2))
    centres = start[None] + np.arange(FRAMES)[:, None, None] * velocity[None]
    layout = rng.normal(0, 0.9, size=(NUM_JOINTS, 2))  # joint offsets around the person centre
    gt = centres[:, :, None, :] + layout[None, None] + rng.normal(0, 0.05, size=(FRAMES, PEOPLE, NUM_JOINTS, 2))
    gt_present = rng.random((FRAMES, PEOPLE, NUM_JOINTS)) < 0.9
    num_pred = PEOPLE + 1
    source = np.append(np.arange(PEOPLE), rng.integers(0, PEOPLE))
    pred = gt[:, source] + rng.normal(0, 0.18, size=(FRAMES, num_pred, NUM_JOINTS, 2))
    pred[:, -1] += rng.uniform(-3, 3, size=2)  # a clutter track near someone
    pred_present = rng.random((FRAMES, num_pred, NUM_JOINTS)) < 0.85
    pred_ids = np.tile(np.arange(num_pred) + 100 * seq, (FRAMES, 1))
    switch = rng.integers(5, FRAMES - 5)
    a, b = rng.choice(PEOPLE, size=2, replace=False)
    pred_ids[switch:, [a, b]] = pred_ids[switch:, [b, a]]  # an identity swap
    scores = rng.uniform(0.2, 1.0, size=(FRAMES, num_pred))
    return gt, gt_present, pred, pred_present, pred_ids, scores


def metric_inputs(rng: np.random.Generator, seq: int) -> tuple[TrackingInput, DetectionInput, tuple]:
    gt, gt_present, pred, pred_present, pred_ids, scores = scene(rng, seq)
    f, t, j = np.nonzero(gt_present)
    fp_, p, jp = np.nonzero(pred_present)
    gt_index = np.full(gt_present.shape, -1)
    gt_index[f, t, j] = np.arange(f.size)
    pred_index = np.full(pred_present.shape, -1)
    pred_index[fp_, p, jp] = np.arange(fp_.size)
    dist = np.linalg.norm(gt[:, :, None] - pred[:, None], axis=-1)  # (F, T, P, J)
    ok = (dist <= GATE) & gt_present[:, :, None] & pred_present[:, None]
    pf, pt, pp, pj = np.nonzero(ok)
    inp = TrackingInput(
        num_frames=FRAMES,
        gt_joint=j.astype(np.intp), gt_frame=f.astype(np.intp), gt_id=t.astype(np.int64) + 1,
        gt_occluded=np.zeros(f.size, dtype=bool),
        pred_joint=jp.astype(np.intp), pred_frame=fp_.astype(np.intp),
        pred_id=pred_ids[fp_, p].astype(np.int64), pred_score=scores[fp_, p],
        pair_gt=gt_index[pf, pt, pj].astype(np.intp), pair_pred=pred_index[pf, pp, pj].astype(np.intp),
        pair_dist=dist[pf, pt, pp, pj],
    )
    # AP input: a predicted joint is a TP when it lies within the gate of its source person.
    is_tp = np.zeros(fp_.size, dtype=bool)
    own = (pt == np.minimum(pp, PEOPLE - 1)) & (pp < PEOPLE)
    is_tp[pred_index[pf[own], pp[own], pj[own]]] = True
    det = DetectionInput(joint=jp.astype(np.intp), score=scores[fp_, p] * rng.uniform(0.8, 1.0, fp_.size),
                         is_tp=is_tp, num_gt=np.bincount(j, minlength=NUM_JOINTS).astype(np.int64))
    # MOT counts for the MOTA interval (objects, misses, false positives, switches), simple per joint.
    objects = np.bincount(j, minlength=NUM_JOINTS).astype(float)
    matched = np.bincount(jp[is_tp], minlength=NUM_JOINTS).astype(float)
    counts = (objects, objects - np.minimum(matched, objects),
              np.bincount(jp, minlength=NUM_JOINTS) - matched, np.full(NUM_JOINTS, 2.0))
    return inp, det, counts, (gt, gt_present, pred, pred_present, pred_ids, scores)


def posetrack_documents(seq: int, scene_arrays) -> tuple[dict, dict]:
    """The PoseTrack 2018 GT and prediction documents holding the same persons."""
    gt, gt_present, pred, pred_present, pred_ids, scores = scene_arrays
    images = [{"id": seq * 10000 + k, "file_name": f"images/val/{seq:06d}/{k:06d}.jpg", "frame_id": seq * 10000 + k,
               "vid_id": f"{seq:06d}", "is_labeled": True, "nframes": FRAMES, "ignore_regions_x": [],
               "ignore_regions_y": []} for k in range(FRAMES)]

    def annotations(points, present, ids, person_scores=None):
        out = []
        for k in range(points.shape[0]):
            for p in range(points.shape[1]):
                kp = np.zeros((17, 3))
                kp[:NUM_JOINTS, :2] = points[k, p] * 40.0
                kp[:NUM_JOINTS, 2] = present[k, p]
                ann = {"image_id": seq * 10000 + k, "track_id": int(ids[k, p]), "keypoints": np.round(kp, 2).ravel().tolist(),
                       "bbox_head": [10.0, 20.0, 24.0, 30.0], "bbox": [0.0, 0.0, 80.0, 200.0], "category_id": 1}
                if person_scores is not None:
                    ann["scores"] = np.round(np.full(17, person_scores[k, p]), 4).tolist()
                    ann["score"] = float(person_scores[k, p])
                out.append(ann)
        return out

    gt_ids = np.tile(np.arange(gt.shape[1]), (FRAMES, 1))
    categories = [{"id": 1, "name": "person", "keypoints": ["k"] * 17}]
    gt_doc = {"images": images, "annotations": annotations(gt, gt_present, gt_ids), "categories": categories}
    pred_doc = {"images": images, "annotations": annotations(pred, pred_present, pred_ids, scores), "categories": categories}
    return gt_doc, pred_doc


def coco_documents(rng: np.random.Generator, num_images: int) -> tuple[dict, list]:
    """Random COCO keypoint GT (1-6 people per image, all sizes, some crowds) and noisy results."""
    images, anns, results = [], [], []
    for i in range(num_images):
        images.append({"id": i + 1, "width": 640, "height": 480})
        for _ in range(int(rng.integers(1, 7))):
            scale = float(rng.choice([25.0, 60.0, 140.0]))
            xy = rng.uniform(0, 500, size=2) + rng.normal(0, scale / 3, size=(17, 2))
            v = rng.choice([0, 2], size=17, p=[0.25, 0.75])
            kp = np.concatenate([np.where(v[:, None] > 0, xy, 0), v[:, None]], axis=1)
            x0, y0 = xy.min(axis=0)
            x1, y1 = xy.max(axis=0)
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1, "iscrowd": int(rng.random() < 0.03),
                         "keypoints": np.round(kp, 2).ravel().tolist(), "num_keypoints": int((v > 0).sum()),
                         "area": float((x1 - x0) * (y1 - y0) * 0.6), "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]})
            for _ in range(int(rng.integers(1, 4))):
                noisy = xy + rng.normal(0, scale * 0.08, size=(17, 2))
                results.append({"image_id": i + 1, "category_id": 1, "score": float(rng.random()),
                                "keypoints": np.round(np.concatenate([noisy, np.ones((17, 1))], axis=1), 2).ravel().tolist()})
    return {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "person"}]}, results


def coco_comparison(num_images: int, repeat: int) -> None:
    import contextlib
    import io

    from evaluator.errors import Report
    from evaluator.formats.coco import read_coco_ground_truth, read_coco_results
    from evaluator.metrics.oks import coco_keypoint_eval

    try:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval
    except ImportError:
        print("COCO keypoints: pycocotools not installed, comparison skipped")
        return
    gt_doc, results = coco_documents(np.random.default_rng(7), num_images)
    with tempfile.TemporaryDirectory() as folder:
        gt_path, res_path = Path(folder) / "gt.json", Path(folder) / "res.json"
        gt_path.write_text(json.dumps(gt_doc))
        res_path.write_text(json.dumps(results))

        def ours():
            report = Report()
            gt = read_coco_ground_truth(gt_path, report)
            return coco_keypoint_eval(gt, read_coco_results(res_path, gt, report)).stats

        def theirs():
            with contextlib.redirect_stdout(io.StringIO()):
                coco_gt = COCO(str(gt_path))
                ev = COCOeval(coco_gt, coco_gt.loadRes(str(res_path)), "keypoints")
                ev.evaluate()
                ev.accumulate()
                ev.summarize()
            return ev.stats

        t_ours, stats = best_of(repeat, ours)
        t_theirs, reference = best_of(1, theirs)
    worst = max(abs(stats[name] - value) for name, value in zip(stats, reference))
    print(f"COCO keypoints, {num_images} images, {len(gt_doc['annotations'])} GT, {len(results)} results "
          f"(reading included): own {t_ours:.3f} s, pycocotools {t_theirs:.3f} s, "
          f"own / pycocotools {t_ours / t_theirs:.3f}; largest difference {worst:.1e}")


def best_of(repeat: int, fn):
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequences", type=int, default=170)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--coco-images", type=int, default=1000)
    args = parser.parse_args()
    rng = np.random.default_rng(2024)
    built = [metric_inputs(rng, s) for s in range(args.sequences)]
    inputs = [b[0] for b in built]
    detections = [b[1] for b in built]
    mot = [np.stack([b[2][i] for b in built]) for i in range(4)]

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for s, b in enumerate(built):
            gt_doc, pred_doc = posetrack_documents(s, b[3])
            (folder / f"gt_{s:06d}.json").write_text(json.dumps(gt_doc))
            (folder / f"pred_{s:06d}.json").write_text(json.dumps(pred_doc))
        files = sorted(folder.glob("*.json"))
        size_mb = sum(p.stat().st_size for p in files) / 1e6

        def load_all():
            for path in files:
                with open(path, "rb") as handle:
                    json.load(handle)

        t_json, _ = best_of(args.repeat, load_all)

    t_hota, hota = best_of(args.repeat, lambda: [hota_stats(i) for i in inputs])
    t_idf1, ids = best_of(args.repeat, lambda: [idf1_stats(i) for i in inputs])
    t_results, (h_res, i_res) = best_of(
        args.repeat, lambda: (hota_result(merge_hota_stats(hota)), idf1_result(merge_id_stats(ids)))
    )
    t_ci_map, ci_map = best_of(args.repeat, lambda: map_ci(detections))
    t_ci_mota, ci_mota = best_of(args.repeat, lambda: mota_ci(*mot))
    t_ci_hota, ci_hota = best_of(args.repeat, lambda: hota_ci(hota))
    t_ci_idf1, ci_idf1 = best_of(args.repeat, lambda: idf1_ci(ids))
    t_ci_exact, ci_exact = best_of(1, lambda: map_ci(detections, n=100, resolution=None))
    t_ci_binned100, _ = best_of(1, lambda: map_ci(detections, n=100))

    entries = sum(i.gt_joint.size + i.pred_joint.size for i in inputs)
    pairs = sum(i.pair_gt.size for i in inputs)
    print(f"val-scale set: {args.sequences} sequences, {entries} joint entries, {pairs} gated pairs, "
          f"{sum(d.joint.size for d in detections)} scored detections; JSON {size_mb:.1f} MB")
    print(f"reference json.load of the GT + prediction files: {t_json:.3f} s")
    rows = [
        ("hota_stats (all sequences)", t_hota),
        ("idf1_stats (all sequences)", t_idf1),
        ("hota_result + idf1_result", t_results),
        ("bootstrap Total mAP (1000, binned+calibrated)", t_ci_map),
        ("bootstrap MOTA (1000)", t_ci_mota),
        ("bootstrap HOTA (1000)", t_ci_hota),
        ("bootstrap IDF1 (1000)", t_ci_idf1),
    ]
    total = sum(t for _, t in rows)
    for name, t in rows:
        print(f"  {name:48s} {t:7.3f} s  {t / t_json:6.3f} x json.load")
    print(f"  {'TOTAL (HOTA + IDF1 + bootstrap)':48s} {total:7.3f} s  {total / t_json:6.3f} x json.load")
    print(f"Total HOTA {h_res['hota']['total']:.2f}, IDF1 {i_res['idf1']['total']:.2f}; ci95 mAP {ci_map}, "
          f"MOTA {ci_mota}, HOTA {ci_hota}, IDF1 {ci_idf1}")
    print(f"mAP interval with 100 resamples: exact {t_ci_exact:.3f} s {ci_exact}, binned {t_ci_binned100:.3f} s "
          f"(exact / binned time {t_ci_exact / t_ci_binned100:.1f} x)")
    if args.coco_images > 0:
        coco_comparison(args.coco_images, args.repeat)


if __name__ == "__main__":
    main()
