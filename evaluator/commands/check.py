"""``posetrack-eval check``: fail loudly when fresh scores drift from a stored reference.

Exit codes: 0 all metrics within tolerance, 3 drift (each drifted metric printed), 2 invalid input.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import Report
from ..reference_check import compare, load_scores


@click.command("check")
@click.option("--reference", "reference_path", required=True, type=click.Path(path_type=Path),
              help="Stored reference-scores JSON.")
@click.option("--results", "results_path", required=True, type=click.Path(path_type=Path),
              help="Fresh results JSON in the same shape.")
@click.option("--tolerance", default=1e-6, show_default=True, type=float,
              help="Largest allowed absolute difference per metric (in the metric's unit).")
@click.option("--json", "json_out", type=click.Path(path_type=Path), default=None,
              help="Also write the comparison as JSON here.")
def check_command(reference_path: Path, results_path: Path, tolerance: float, json_out: Path | None) -> None:
    """Compare RESULTS against REFERENCE; exit 3 naming every metric that drifted."""
    report = Report()
    reference = load_scores(reference_path, report, "reference")
    results = load_scores(results_path, report, "results")
    if not (tolerance >= 0 and tolerance == tolerance and tolerance != float("inf")):
        report.error("--tolerance", "", repr(tolerance), "a finite number >= 0")
    if not report.ok:
        for problem in report.errors:
            click.echo(str(problem), err=True)
        sys.exit(2)
    assert reference is not None and results is not None  # a failed load left an error in the report
    result = compare(reference, results, tolerance=tolerance)
    if json_out is not None:
        from ..formats.jsonio import dumps, write_atomic

        write_atomic(json_out, dumps(result.to_dict()))
    for change in result.metadata_changes:
        click.echo(f"note: metadata {change}", err=True)
    if result.new_paths:
        click.echo(f"note: {len(result.new_paths)} metric(s) only in the results (not checked)", err=True)
    if result.drifts:
        for drift in result.drifts:
            click.echo(f"drift: {drift}", err=True)
        click.echo(
            f"FAIL: {len(result.drifts)} of {result.compared} metric(s) drifted beyond tolerance {tolerance:g}",
            err=True,
        )
        sys.exit(3)
    click.echo(f"OK: {result.compared} metric(s) within tolerance {tolerance:g}")
