"""``posetrack-baselines reference --benchmark DIR --out FILE``: reference-scores JSON."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..multicut import DEFAULT_SOLVER, SOLVERS
from . import bad_input_exits_2


@click.command("reference")
@click.option("--benchmark", "benchmark_dir", required=True, type=click.Path(path_type=Path, file_okay=False),
              help="Benchmark folder written by 'posetrack-baselines synth'.")
@click.option("--out", "out_file", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Reference-scores JSON to write.")
@click.option("--split", type=click.Choice(["val", "test"]), default="test", show_default=True)
@click.option("--protocol", type=click.Choice(["posetrack", "poseval"]), default="posetrack", show_default=True)
@click.option("--predictions", "predictions_dir", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Keep each baseline's predictions under this folder (default: a temporary one).")
@click.option("--solver", type=click.Choice(SOLVERS), default=DEFAULT_SOLVER, show_default=True)
@click.option("--progress/--no-progress", default=None, help="Progress bars (default: when stderr is a terminal).")
@bad_input_exits_2
def reference_command(benchmark_dir: Path, out_file: Path, split: str, protocol: str,
                      predictions_dir: Path | None, solver: str, progress: bool | None) -> None:
    """Run every baseline on the split, evaluate it, write baseline name -> metrics."""
    import orjson

    from evaluator.formats.jsonio import write_atomic

    from ..reference import reference_scores

    if progress is None:
        progress = sys.stderr.isatty()
    doc = reference_scores(benchmark_dir, split=split, protocol=protocol, predictions_dir=predictions_dir,
                           solver=solver, progress=progress)
    # Indented, sorted keys: the stored reference file is reviewed in diffs.
    write_atomic(out_file, orjson.dumps(doc, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS | orjson.OPT_SERIALIZE_NUMPY) + b"\n")
    for name, metrics in doc["baselines"].items():
        ap = metrics["pose_estimation"]["ap"]["total"]
        mota = metrics["pose_tracking"]["mota"]["total"]
        click.echo(f"{name:10s} mAP {ap if ap is None else f'{ap:6.2f}'}  MOTA {mota if mota is None else f'{mota:6.2f}'}")
    click.echo(f"reference scores written to {out_file}")
