"""``posetrack-baselines run NAME --benchmark DIR --split val|test --out PRED_DIR``."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..multicut import DEFAULT_SOLVER, SOLVERS
from ..runner import BASELINE_NAMES
from . import bad_input_exits_2


@click.command("run")
@click.argument("name", type=click.Choice(BASELINE_NAMES))
@click.option("--benchmark", "benchmark_dir", required=True, type=click.Path(path_type=Path, file_okay=False),
              help="Benchmark folder written by 'posetrack-baselines synth'.")
@click.option("--split", type=click.Choice(["val", "test", "train"]), default="val", show_default=True)
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path, file_okay=False),
              help="Folder for one PoseTrack 2018 prediction file per sequence.")
@click.option("--solver", type=click.Choice(SOLVERS), default=DEFAULT_SOLVER, show_default=True,
              help="Multicut heuristic of 'stgraph': GAEC+KL compiled with numba (numpy when numba is "
                   "missing), the same GAEC+KL in numpy (identical labels), or bioimage-cpp GAEC+KLj.")
@click.option("--progress/--no-progress", default=None, help="Progress bars (default: when stderr is a terminal).")
@bad_input_exits_2
def run_command(name: str, benchmark_dir: Path, split: str, out_dir: Path, solver: str, progress: bool | None) -> None:
    """Run baseline NAME on a split of the synthetic benchmark (reads evidence only)."""
    from ..runner import run_baseline

    if progress is None:
        progress = sys.stderr.isatty()
    out = run_baseline(name, benchmark_dir, split, out_dir, progress=progress, solver=solver)
    click.echo(f"{name}: predictions for split {split} written to {out}")
