"""``posetrack-eval convert IN OUT --to posetrack18|posetrack17|posetrack21``."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..formats import load_collection, write_sequence
from .common import EXIT_INVALID, format_option, guarded, print_problems


@click.command("convert")
@click.argument("source", type=click.Path(exists=True, path_type=Path))
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--to", "target", type=click.Choice(["posetrack18", "posetrack17", "posetrack21"]), required=True,
              help="Output format.")
@click.option("--role", type=click.Choice(["gt", "pred"]), default="pred", show_default=True,
              help="Validate the input as GT (stricter) or predictions.")
@format_option
@guarded
def convert_command(source, out_dir, target, role, input_format):
    """Convert PoseTrack files between the 2017, 2018 and PoseTrack21 formats (one file per sequence)."""
    collection, report = load_collection(source, role, format=input_format)
    print_problems(report)
    if not report.ok:
        sys.exit(EXIT_INVALID)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, seq in collection.items():
        write_sequence(seq, out_dir / f"{name}.json", format=target)
    click.echo(f"wrote {len(collection)} sequence file(s) in {target} format to {out_dir}")
