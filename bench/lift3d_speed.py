"""Lifting by retrieval: time per pose on one core, and held-out accuracy versus 2D noise.

    python bench/lift3d_speed.py [--bvh PATH] [--synthetic] [--poses 240] [--skip-accuracy]

Library: the CMU clip (``--bvh``; default ``tests/data/cmu_mocap/01_01.bvh`` in the
repository when present) at 30 fps, or the synthetic motion library. Speed, each against a
reference measured in the same run: kd-tree K = 256 with eps = 0.1 vs exact (eps = 0); the
batched camera fit vs scipy ``least_squares(method="trf")`` pose by pose on the same objective
(all K retrieved poses); the whole pipeline per pose. Accuracy: the clip is cut into 6 blocks
(synthetic: one motion per kind held out); each block's poses are seen by random perspective
cameras and lifted with the library including or excluding that block; MPJPE, root-aligned
MPJPE and PA-MPJPE (``evaluator.pose3d``) per 2D noise level.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from baselines.lift3d.fit import fit_camera, fit_pose, half_heights, initial_translation, pca_models
from baselines.lift3d.heldout import contiguous_blocks, random_views
from baselines.lift3d.library import build_library
from baselines.lift3d.lifter import LiftConfig, lift
from baselines.lift3d.motions import load_bvh_poses, synthetic_library_poses
from evaluator.pose3d.evaluate import body_errors
from evaluator.pose3d.skeletons import SKELETONS

SKELETON = "h36m17"
DEFAULT_BVH = Path(__file__).resolve().parents[1] / "tests" / "data" / "cmu_mocap" / "01_01.bvh"


def timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def library_poses(args):
    if not args.synthetic and args.bvh.exists():
        poses = load_bvh_poses(args.bvh, SKELETON, step=4)
        return f"CMU {args.bvh.name} (30 fps)", poses, contiguous_blocks(len(poses), 6)
    poses, ids = synthetic_library_poses(SKELETON, seed=0)
    # One clip per motion kind is held out in turn (ids = kind * 4 + repetition); -1: never held out.
    return "synthetic motions", poses, np.where(ids % 4 == 0, ids // 4, -1)


def speed(poses, n, rng):
    lib, t_build = timed(build_library, poses, SKELETON)
    views = random_views(poses[rng.choice(len(poses), n, replace=len(poses) < n)], SKELETON, rng)
    pts = views.points_2d + rng.normal(size=views.points_2d.shape) * 5.0
    print(f"\n== speed, one core: library {lib.size} projected poses (built in {t_build:.2f} s), {n} queries, 5 px noise")
    approx, t_approx = timed(lib.query, pts, k=256, eps=0.1)
    exact, t_exact = timed(lib.query, pts, k=256, eps=0.0)
    same = np.mean([len(np.intersect1d(a, b)) / 256 for a, b in zip(approx, exact)])
    print(f"kd-tree K=256: eps=0.1 {1e3 * t_approx / n:.2f} ms/pose, exact {1e3 * t_exact / n:.2f} ms/pose "
          f"(ratio {t_exact / t_approx:.2f}x), same neighbours {100 * same:.2f} %")

    neighbours = lib.view_aligned(approx)
    (rot_m, t_m), t_mean = timed(fit_camera, neighbours, pts, views.intrinsics)
    m = min(n, 20)
    sub = slice(0, m)
    (rot_a, t_a), t_all = timed(fit_camera, neighbours[sub], pts[sub], views.intrinsics[sub], use_mean=False)
    start = time.perf_counter()
    ref_cost, our_cost = [], []
    for i in range(m):  # reference: scipy's trust-region solver, one pose at a time, all K poses
        ys = neighbours[i].reshape(-1, 3)
        scale = half_heights(pts[i:i + 1])[0] * np.sqrt(neighbours.shape[1])
        target = np.tile(pts[i], (neighbours.shape[1], 1))

        def residual(p, ys=ys, target=target, i=i, scale=scale):
            cam = ys @ Rotation.from_rotvec(p[:3]).as_matrix().T + p[3:]
            return ((views.intrinsics[i, :2] * cam[:, :2] / cam[:, 2:] + views.intrinsics[i, 2:] - target) / scale).ravel()

        x0 = np.concatenate([np.zeros(3), initial_translation(neighbours[i:i + 1].mean(1), pts[i:i + 1], views.intrinsics[i:i + 1])[0]])
        ref = least_squares(residual, x0, method="trf", x_scale="jac")
        ref_cost.append(np.sum(ref.fun**2))
        our_cost.append(np.sum(residual(np.concatenate([Rotation.from_matrix(rot_a[i]).as_rotvec(), t_a[i]]))**2))
    t_ref = (time.perf_counter() - start) / m
    gap = np.max((np.array(our_cost) - np.array(ref_cost)) / np.array(ref_cost))
    print(f"camera fit: batched LM on the mean of K {1e3 * t_mean / n:.3f} ms/pose, batched LM on all K "
          f"{1e3 * t_all / m:.2f} ms/pose, scipy trf per pose on all K {1e3 * t_ref:.1f} ms/pose "
          f"(ratios {t_ref / (t_all / m):.1f}x and {t_ref / (t_mean / n):.0f}x); all-K LM cost minus scipy's, "
          f"relative, at most {gap:+.1e}")
    rotation_gap = np.degrees(np.linalg.norm(Rotation.from_matrix(np.swapaxes(rot_m[sub], 1, 2) @ rot_a).as_rotvec(), axis=1))
    print(f"mean-of-K vs all-K camera: median rotation difference {np.median(rotation_gap):.3f} deg, "
          f"median translation difference {np.median(np.linalg.norm(t_m[sub] - t_a, axis=1)):.1f} mm")
    (models, t_pca) = timed(pca_models, neighbours)
    _, t_pose = timed(fit_pose, models, rot_m, t_m, pts, views.intrinsics)
    print(f"PCA (80 %, mean {models.kept.mean():.1f} components) {1e3 * t_pca / n:.2f} ms/pose, pose fit {1e3 * t_pose / n:.2f} ms/pose")
    sk = SKELETONS[SKELETON]
    for label, config in (("camera on the mean of K", LiftConfig()), ("camera on all K", LiftConfig(camera_on_mean=False))):
        count = min(n, 128)  # the same poses for both variants
        out, t_total = timed(lift, lib, pts[:count], views.intrinsics[:count], config)
        err = body_errors(views.poses_cam[:count], out.poses_3d, sk.root_weights)
        print(f"whole pipeline, {label} (batches of 64, {count} poses): {1e3 * t_total / count:.2f} ms/pose "
              f"(target 20 ms: {20 / (1e3 * t_total / count):.1f}x under; thesis 600 ms: {600 / (1e3 * t_total / count):.0f}x faster); "
              f"MPJPE {err.absolute.mean():.1f}, PA-MPJPE {err.procrustes.mean():.1f} mm")


def accuracy(poses, blocks, per_block, rng):
    sk = SKELETONS[SKELETON]
    held = [b for b in np.unique(blocks) if b >= 0]
    print(f"\n== held-out accuracy: {len(held)} held-out blocks x {per_block} poses, random perspective cameras (mm)")
    print(f"{'2D noise px':>11} {'library':>9} | {'MPJPE':>7} {'root-al.':>8} {'PA-MPJPE':>8}")
    full = build_library(poses, SKELETON)
    cases = []
    for b in held:
        test = poses[blocks == b]
        test = test[np.linspace(0, len(test) - 1, min(per_block, len(test))).astype(int)]
        cases.append((random_views(test, SKELETON, rng), build_library(poses[blocks != b], SKELETON)))
    for sigma in (0.0, 5.0, 10.0, 20.0):
        noise_rng = np.random.default_rng(int(sigma) + 17)
        for label in ("including", "excluding"):
            errs = []
            for views, excl in cases:
                pts = views.points_2d + noise_rng.normal(size=views.points_2d.shape) * sigma
                out = lift(full if label == "including" else excl, pts, views.intrinsics)
                errs.append(body_errors(views.poses_cam, out.poses_3d, sk.root_weights))
            a = np.concatenate([e.absolute for e in errs])
            r = np.concatenate([e.root_aligned for e in errs])
            p = np.concatenate([e.procrustes for e in errs])
            print(f"{sigma:11.0f} {label:>9} | {a.mean():7.1f} {r.mean():8.1f} {p.mean():8.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=DEFAULT_BVH)
    parser.add_argument("--synthetic", action="store_true", help="use the synthetic motion library")
    parser.add_argument("--poses", type=int, default=512, help="queries for the timing")
    parser.add_argument("--per-block", type=int, default=40, help="held-out poses per block")
    parser.add_argument("--skip-accuracy", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    name, poses, blocks = library_poses(args)
    print(f"library source: {name}, {len(poses)} poses, skeleton {SKELETON}")
    with threadpool_limits(1):
        speed(poses, args.poses, rng)
        if not args.skip_accuracy:
            accuracy(poses, blocks, args.per_block, rng)


if __name__ == "__main__":
    main()
