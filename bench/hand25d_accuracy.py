"""2.5D hand reconstruction: root choice, exactness, accuracy versus noise, and speed.

    python bench/hand25d_accuracy.py [--hands 100000] [--seed 0]

Prints (1) how often the thesis's "+" root is the true one and how often both roots lie in front
of the camera, (2) wrong-root rates of the bone-length choice with the true lengths and with the
built-in mean lengths, and the reconstruction errors, (3) 3D errors (absolute and root-relative)
versus Gaussian noise on the 2D keypoints and on the normalised depths, with both root choices,
(4) the speed of the vectorised reconstruction relative to a per-hand loop with ``np.roots``
measured in the same run. Metrics come from ``evaluator.pose3d.metrics``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.hands.reconstruct import (
    back_project,
    normalised_rays,
    quadratic_coefficients,
    quadratic_roots,
    reconstruct,
)
from baselines.hands.synthetic import generate_hands
from evaluator.pose3d.metrics import auc, joint_errors, root_relative

ROOT = np.eye(21)[0]


def true_zeta(h):
    s = np.linalg.norm(h.keypoints_3d[:, 5] - h.keypoints_3d[:, 0], axis=1)
    return h.keypoints_3d[:, 0, 2] / s, s


def spurious_root(h, zeta):
    """The noise-free quadratic's root that is not the true depth."""
    roots = quadratic_roots(*quadratic_coefficients(normalised_rays(h.keypoints_25d[..., :2], h.cameras), h.keypoints_25d[..., 2]))
    return np.where(np.abs(roots[:, 0] - zeta) > np.abs(roots[:, 1] - zeta), roots[:, 0], roots[:, 1])


def wrong_root(rec, zeta, spurious):
    """The final root depth is nearer the noise-free quadratic's spurious root than the true depth."""
    return np.abs(rec.root_depth - zeta) > np.abs(rec.root_depth - spurious)


def errors_3d(gt, pred):
    absolute = joint_errors(gt, pred)
    relative = joint_errors(root_relative(gt, ROOT), root_relative(pred, ROOT))
    return absolute, relative


def section_roots(n, seed):
    cases = (("random hands", 0.0, 2.0), ("bone within 2 deg of the viewing ray", 1.0, 2.0),
             ("bone within 0.01 deg of the viewing ray", 1.0, 0.01))
    for label, fraction, angle in cases:
        h = generate_hands(n if fraction == 0 else n // 10, seed, along_ray_fraction=fraction, max_ray_angle_deg=angle)
        zeta, s = true_zeta(h)
        spurious = spurious_root(h, zeta)
        plus = reconstruct(h.keypoints_25d, h.cameras, h.bone_lengths, root_choice="plus")
        exact = reconstruct(h.keypoints_25d, h.cameras, h.bone_lengths, prior_sigma=1e-15)
        exact_loose = reconstruct(h.keypoints_25d, h.cameras, h.bone_lengths)
        mean = reconstruct(h.keypoints_25d, h.cameras)
        print(f"\n== {label}: {h.num_hands} hands (seed {seed})")
        print(f"both roots in front of the camera: {100 * exact.ambiguous.mean():.3f} %")
        print(f'"+" root is the true one:          {100 * (1 - wrong_root(plus, zeta, spurious).mean()):.3f} %')
        print(f"wrong root, true-length prior:     {100 * wrong_root(exact, zeta, spurious).mean():.4f} %")
        print(f"wrong root, mean-length prior:     {100 * wrong_root(mean, zeta, spurious).mean():.4f} %  "
              f"(of the ambiguous: {100 * wrong_root(mean, zeta, spurious)[mean.ambiguous].mean():.3f} %)")
        print(f"choice differs from '+' (mean prior): {100 * (~mean.chose_plus).mean():.3f} %")
        for name, rec in (("true lengths, prior_sigma 1e-15", exact), ("true lengths, prior_sigma 0.05", exact_loose)):
            print(f"{name}: max |normalised error| {np.abs(rec.normalised_3d - h.keypoints_3d / s[:, None, None]).max():.2e}, "
                  f"max |3D error| {np.abs(rec.keypoints_3d - h.keypoints_3d).max():.2e} mm")
        mean_plus = reconstruct(h.keypoints_25d, h.cameras, root_choice="plus")
        for name, rec in (("prior root", mean), ('"+" root', mean_plus)):
            a, r = errors_3d(h.keypoints_3d, rec.keypoints_3d)
            print(f"{name:>10}, mean lengths: EPE3D absolute mean {a.mean():8.2f} / median {np.median(a):7.2f} mm, "
                  f"root-relative mean {r.mean():6.2f} / median {np.median(r):6.2f} mm")


def section_noise(n, seed):
    h = generate_hands(n, seed + 1)
    zeta, _ = true_zeta(h)
    spurious = spurious_root(h, zeta)
    rng = np.random.default_rng(seed + 2)
    unit = rng.normal(size=h.keypoints_25d.shape)
    print(f"\n== accuracy versus noise, {n} random hands, mean-length prior (prior choice | '+' root)")
    print(f"{'sigma_2d px':>11} {'sigma_z':>8} | {'abs mean':>9} {'abs med':>8} {'rel mean':>9} {'rel med':>8} "
          f"{'AUC20-50 abs':>12} {'AUC20-50 rel':>12} {'wrong root %':>12} | {'abs mean +':>10} {'wrong root + %':>14}")
    grid = [(s, 0.0) for s in (0.0, 1.0, 2.0, 5.0, 10.0)] + [(0.0, z) for z in (0.01, 0.02, 0.05, 0.1)] + [(2.0, 0.02), (5.0, 0.05)]
    for sigma_2d, sigma_z in grid:
        noisy = h.keypoints_25d + unit * np.array([sigma_2d, sigma_2d, sigma_z])
        prior = reconstruct(noisy, h.cameras)
        plus = reconstruct(noisy, h.cameras, root_choice="plus")
        a, r = errors_3d(h.keypoints_3d, prior.keypoints_3d)
        ap, _ = errors_3d(h.keypoints_3d, plus.keypoints_3d)
        print(f"{sigma_2d:11.1f} {sigma_z:8.3f} | {a.mean():9.2f} {np.median(a):8.2f} {r.mean():9.2f} {np.median(r):8.2f} "
              f"{auc(a, 20, 50):12.3f} {auc(r, 20, 50):12.3f} {100 * wrong_root(prior, zeta, spurious).mean():12.3f} | "
              f"{ap.mean():10.2f} {100 * wrong_root(plus, zeta, spurious).mean():14.3f}")


def section_speed(seed):
    h = generate_hands(20000, seed + 3)
    start = time.perf_counter()
    reconstruct(h.keypoints_25d, h.cameras)
    vectorised = (time.perf_counter() - start) / h.num_hands
    m = 2000
    rays = normalised_rays(h.keypoints_25d[:m, :, :2], h.cameras[:m])
    z = h.keypoints_25d[:m, :, 2]
    start = time.perf_counter()
    a, b, c = quadratic_coefficients(rays, z)
    for i in range(m):  # reference: the obvious per-hand loop
        roots = np.roots([a[i], b[i], c[i]]).real
        back_project(rays[i:i + 1], z[i:i + 1], roots[:1])
    loop = (time.perf_counter() - start) / m
    print(f"\n== speed: vectorised {1e6 * vectorised:.2f} us/hand (both roots, prior, scale); "
          f"per-hand np.roots loop {1e6 * loop:.2f} us/hand; ratio {loop / vectorised:.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hands", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    section_roots(args.hands, args.seed)
    section_noise(min(args.hands, 20_000), args.seed)
    section_speed(args.seed)


if __name__ == "__main__":
    main()
