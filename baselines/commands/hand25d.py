"""``posetrack-baselines hand25d IN OUT``: 3D hands from 2.5D keypoints (thesis ch. 9 baseline).

Reads hand-3d files (``keypoints_25d`` and ``camera`` required), writes them back with
``keypoints_3d`` (mm) and ``keypoints_2d`` (the 2.5D pixels). Exit codes: 0 ok, 2 invalid input
(every problem printed), 1 internal error.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import orjson

from evaluator.commands.common import guarded
from evaluator.errors import InvalidInput, Report


def read_bone_lengths(path: Path) -> np.ndarray:
    """A JSON list of 20 positive finite bone lengths (mm), bone order 1..20; InvalidInput otherwise."""
    report = Report()
    expected = "a JSON list of 20 positive numbers (mm), bones 1..20 in the documented order"
    try:
        value = orjson.loads(path.read_bytes())
    except (orjson.JSONDecodeError, OSError) as exc:
        report.error(str(path), "", f"unreadable JSON ({exc})", expected)
        raise InvalidInput(report) from exc
    if not isinstance(value, list) or len(value) != 20:
        length = len(value) if isinstance(value, list) else "-"
        report.error(str(path), "", f"{type(value).__name__} of length {length}", expected)
        raise InvalidInput(report)
    for i, v in enumerate(value):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) or v <= 0:
            report.error(str(path), f"[{i}]", repr(v), "a positive finite number (mm)")
    report.raise_if_errors()
    return np.asarray(value, dtype=np.float64)


def run(in_path: Path, out_path: Path, bone_lengths_file: Path | None, root_choice: str,
        prior_sigma: float = 0.05) -> dict:
    from dataclasses import replace

    from baselines.hands.reconstruct import reconstruct
    from evaluator.pose3d.formats import read_hand3d, write_hand3d

    prior = read_bone_lengths(bone_lengths_file) if bone_lengths_file is not None else None
    sequences, report = read_hand3d(in_path, require=("keypoints_25d",))
    report.raise_if_errors()
    single_file = in_path.is_file()
    if not single_file:
        out_path.mkdir(parents=True, exist_ok=True)
    stats = {"hands": 0, "ambiguous": 0, "not_plus_root": 0}
    for seq in sequences.values():
        if seq.num_hands:
            rec = reconstruct(seq.keypoints_25d, seq.cameras, prior, root_choice=root_choice, prior_sigma=prior_sigma)
            seq = replace(seq, keypoints_3d=rec.keypoints_3d, keypoints_2d=seq.keypoints_25d[..., :2].copy())
            stats["hands"] += seq.num_hands
            stats["ambiguous"] += int(rec.ambiguous.sum())
            stats["not_plus_root"] += int((~rec.chose_plus).sum())
        write_hand3d(seq, out_path if single_file else out_path / f"{seq.name}.json")
    return stats


@click.command("hand25d")
@click.argument("in_path", metavar="IN", type=click.Path(exists=True, path_type=Path))
@click.argument("out_path", metavar="OUT", type=click.Path(path_type=Path))
@click.option("--bone-lengths", "bone_lengths_file", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="JSON list of 20 mean bone lengths (mm); default: the built-in means.")
@click.option("--root-choice", type=click.Choice(["prior", "plus"]), default="prior", show_default=True,
              help="prior: the root whose skeleton fits the bone lengths best; plus: always the '+' root (thesis).")
@click.option("--prior-sigma", default=0.05, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Relative spread of the bone-length ratios (tiny: the lengths are the hands' own).")
@guarded
def hand25d_command(in_path: Path, out_path: Path, bone_lengths_file: Path | None, root_choice: str,
                    prior_sigma: float) -> None:
    """Reconstruct absolute 3D hands from IN (hand-3d file or folder with keypoints_25d) into OUT."""
    stats = run(in_path, out_path, bone_lengths_file, root_choice, prior_sigma)
    click.echo(f"{stats['hands']} hands reconstructed; both roots in front of the camera for {stats['ambiguous']}; "
               f"a root other than '+' chosen for {stats['not_plus_root']}")
