"""``posetrack-baselines synth3d --task hand-3d|body-3d --out DIR``: the 3D tasks' synthetic splits."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("synth3d")
@click.option("--task", type=click.Choice(["hand-3d", "body-3d"]), required=True)
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Writes OUT/gt (full GT) and OUT/evidence (the baseline's noisy input).")
@click.option("--sequences", type=click.IntRange(min=1), default=None, help="Number of sequences (default per task).")
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Frames per sequence (default per task).")
@click.option("--seed", type=int, default=None, help="Seed (default per task; the body default keeps its motions out of the lifting library).")
def synth3d_command(task, out_dir, sequences, frames, seed):
    """Generate a synthetic hand-3d split (random hands, wrist poses and cameras; 2.5D evidence)
    or body-3d split (held-out synthetic motions seen by random cameras; noisy 2D evidence)."""
    kwargs = {k: v for k, v in (("num_sequences", sequences), ("frames_per_sequence", frames), ("seed", seed)) if v is not None}
    if task == "hand-3d":
        from baselines.hands.synthetic import write_hand_split

        gt_dir, ev_dir = write_hand_split(out_dir, **kwargs)
    else:
        from baselines.lift3d.heldout import write_body_split

        gt_dir, ev_dir = write_body_split(out_dir, **kwargs)
    click.echo(f"wrote {task} GT to {gt_dir} and evidence to {ev_dir}")
