"""``posetrack-baselines lift3d IN OUT``: 3D body poses from 2D by MoCap retrieval (thesis ch. 8 baseline).

Reads body-3d files (``joints_2d`` and ``camera`` required), writes them with ``joints_3d`` (mm,
camera coordinates). The library is built from the given BVH clips (CMU skeleton) or, without
``--library``, from the synthetic motion library. Exit codes: 0 ok, 2 invalid input, 1 internal error.
"""

from __future__ import annotations

from pathlib import Path

import click

from evaluator.commands.common import guarded


def run(in_path: Path, out_path: Path, libraries: tuple[Path, ...], step: int, k: int, eps: float, alpha: float,
        seed: int, motions_per_kind: int = 4) -> dict:
    from dataclasses import replace

    import numpy as np

    from baselines.lift3d.library import build_library
    from baselines.lift3d.lifter import LiftConfig, lift
    from baselines.lift3d.motions import load_bvh_poses, synthetic_library_poses
    from evaluator.pose3d.formats import read_body3d, write_body3d

    sequences, report = read_body3d(in_path, require=("joints_2d",))
    report.raise_if_errors()
    config = LiftConfig(k=k, eps=eps, alpha=alpha)
    built: dict = {}
    single_file = in_path.is_file()
    if not single_file:
        out_path.mkdir(parents=True, exist_ok=True)
    stats = {"poses": 0, "library_entries": {}}
    for seq in sequences.values():
        if seq.skeleton not in built:
            if libraries:
                poses = np.concatenate([load_bvh_poses(p, seq.skeleton, step=step) for p in libraries])
            else:
                poses, _ = synthetic_library_poses(seq.skeleton, seed=seed, motions_per_kind=motions_per_kind)
            built[seq.skeleton] = build_library(poses, seq.skeleton)
            stats["library_entries"][seq.skeleton] = built[seq.skeleton].size
        if seq.num_persons:
            intrinsics = np.broadcast_to(seq.camera, (seq.num_persons, 4))
            result = lift(built[seq.skeleton], seq.joints_2d, intrinsics, config)
            seq = replace(seq, joints_3d=result.poses_3d)
            stats["poses"] += seq.num_persons
        write_body3d(seq, out_path if single_file else out_path / f"{seq.name}.json")
    return stats


@click.command("lift3d")
@click.argument("in_path", metavar="IN", type=click.Path(exists=True, path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--library", "libraries", multiple=True, type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="CMU-skeleton BVH clip for the MoCap library (repeatable); default: synthetic motions.")
@click.option("--step", default=4, show_default=True, help="Use every STEP-th BVH frame (120 fps clips: 4 -> 30 fps).")
@click.option("--k", default=256, show_default=True, help="Retrieved neighbours.")
@click.option("--eps", default=0.1, show_default=True, help="kd-tree approximation factor.")
@click.option("--alpha", default=1.0, show_default=True, help="Weight of the PCA prior.")
@click.option("--seed", default=0, show_default=True, help="Seed of the synthetic motion library.")
@click.option("--motions-per-kind", default=4, show_default=True,
              help="Synthetic library size: clips per motion kind (6 kinds x 120 frames each).")
@guarded
def lift3d_command(in_path: Path, out_path: Path, libraries: tuple[Path, ...], step: int, k: int, eps: float,
                   alpha: float, seed: int, motions_per_kind: int) -> None:
    """Lift the 2D poses of IN (body-3d file or folder) to 3D, writing OUT."""
    stats = run(in_path, out_path, libraries, step, k, eps, alpha, seed, motions_per_kind)
    sizes = ", ".join(f"{s}: {n} entries" for s, n in stats["library_entries"].items())
    click.echo(f"{stats['poses']} poses lifted (library {sizes})")
