"""``posetrack-eval validate PATH [--gt GT]``: print every problem of a GT or prediction folder."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import Report
from ..formats import load_collection
from ..protocols import PROTOCOLS
from ..validation import validate_submission
from .common import EXIT_INVALID, format_option, guarded, print_problems
from .evaluate import parse_tasks


@click.command("validate")
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option("--gt", "gt_path", type=click.Path(exists=True, path_type=Path),
              help="Validate PATH as predictions for this GT.")
@click.option("--role", type=click.Choice(["auto", "gt", "pred"]), default="auto", show_default=True,
              help="What PATH holds; auto: predictions when --gt is given, else GT.")
@click.option("--protocol", type=click.Choice(sorted(PROTOCOLS)), default="posetrack", show_default=True)
@click.option("--tasks", default="pose-estimation,pose-tracking", callback=parse_tasks, show_default=True)
@format_option
@guarded
def validate_command(path, gt_path, role, protocol, tasks, input_format):
    """Check a GT or prediction folder (or file) and print every problem.

    Exit codes: 0 valid (warnings may be printed), 2 invalid, 1 internal error.
    """
    role = ("pred" if gt_path else "gt") if role == "auto" else role
    collection, report = load_collection(path, role, exact_types=True, format=input_format)
    full = Report(list(report.problems))
    if gt_path is not None:
        gt, gt_report = load_collection(gt_path, "gt", exact_types=True, format=input_format)
        full.extend(gt_report.problems)
        if gt_report.ok and (collection or report.ok):  # nothing read: PATH's own problems say why
            full.extend(validate_submission(gt, collection, protocol=protocol, tasks=tasks,
                                            pred_root=str(path), read_report=report).problems)
    print_problems(full)
    if not full.ok:
        sys.exit(EXIT_INVALID)
    frames = sum(s.num_frames for s in collection.values())
    persons = sum(s.num_persons for s in collection.values())
    click.echo(f"valid: {len(collection)} sequence(s), {frames} frame(s), {persons} person(s) ({role})")
