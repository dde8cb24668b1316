"""``posetrack-eval evaluate GT PRED``: mAP and per-joint MOT tables, JSON and CSV files."""

from __future__ import annotations

import sys
from pathlib import Path

import click
import numpy as np

from ..errors import Report
from ..evaluate import DEFAULT_BOOTSTRAP, TASKS, evaluate, normalise_tasks
from ..formats import load_collection
from ..protocols import PROTOCOLS
from ..report import format_tables, write_csv, write_json
from ..validation import validate_submission
from .common import (
    EXIT_INVALID,
    format_option,
    guarded,
    print_problems,
    progress_factory,
    progress_option,
    want_progress,
)


def load_pair(gt_path: Path, pred_path: Path, protocol: str, tasks, progress: bool, fmt: str = "auto"):
    """Read and validate GT and predictions; exit 2 after printing every problem."""
    gt, gt_report = load_collection(gt_path, "gt", progress=progress_factory(progress, "reading GT"), format=fmt)
    pred, pred_report = load_collection(pred_path, "pred", progress=progress_factory(progress, "reading predictions"),
                                        format=fmt)
    if not gt_report.ok and looks_swapped(gt_path, pred_path, gt_report, fmt):
        print_problems(swapped_report(gt_path, pred_path, gt_report))
        sys.exit(EXIT_INVALID)
    report = Report()
    report.extend(gt_report.problems)
    report.extend(pred_report.problems)
    if not pred and not pred_report.ok:
        pass  # nothing was read from PRED: its own problems say why; no per-sequence "missing" list
    elif gt_report.ok:
        report.extend(
            validate_submission(gt, pred, protocol=protocol, tasks=tasks, pred_root=str(pred_path), read_report=pred_report).problems
        )
    if not gt and gt_report.ok:
        report.error(str(gt_path), "", "no GT sequences", "at least one GT sequence")
    print_problems(report)
    if not report.ok:
        sys.exit(EXIT_INVALID)
    return gt, pred


def looks_swapped(gt_path: Path, pred_path: Path, gt_report: Report, fmt: str = "auto") -> bool:
    """GT fails as ground truth, has no head box at all and reads cleanly as predictions, while
    PRED reads cleanly as GT: the arguments are most likely in the wrong order (predictions have
    no head boxes, so a swapped call gives one bbox_head error per person and nothing else)."""
    if gt_report.ok:
        return False
    gt_as_pred, as_pred = load_collection(gt_path, "pred", format=fmt)
    if not as_pred.ok or any(not np.isnan(seq.head_boxes).all() for seq in gt_as_pred.values()):
        return False  # a GT with some head boxes is a GT with problems, not a prediction
    pred_as_gt, as_gt = load_collection(pred_path, "gt", format=fmt)
    return as_gt.ok and bool(pred_as_gt)


def swapped_report(gt_path: Path, pred_path: Path, gt_report: Report) -> Report:
    report = Report()
    report.error(
        str(gt_path), "",
        f"predictions, not ground truth: read as GT it has {len(gt_report.errors)} error(s) (e.g. "
        f"{gt_report.errors[0].path}: found {gt_report.errors[0].found}), while {pred_path} reads as GT",
        "the ground truth first: posetrack-eval evaluate GT PRED (the arguments look swapped)",
    )
    return report


def parse_tasks(ctx, param, value):
    try:
        return normalise_tasks(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


@click.command("evaluate")
@click.argument("gt", type=click.Path(exists=True, path_type=Path))
@click.argument("pred", type=click.Path(exists=True, path_type=Path))
@click.option("--protocol", type=click.Choice(sorted(PROTOCOLS)), default="posetrack", show_default=True,
              help="posetrack: defects of the official evaluator fixed; poseval: bit-compatible with it.")
@click.option("--tasks", default=",".join(TASKS), show_default=True, callback=parse_tasks,
              help="Comma-separated subset of pose-estimation,pose-tracking.")
@click.option("--per-sequence", is_flag=True, help="Also evaluate each sequence on its own.")
@click.option("--output-json", type=click.Path(dir_okay=False, path_type=Path), help="Write the full result as JSON.")
@click.option("--output-csv", type=click.Path(dir_okay=False, path_type=Path), help="Write every table as CSV rows.")
@click.option("--threshold", type=click.FloatRange(min=0, min_open=True), default=0.5, show_default=True,
              help="PCKh threshold as a fraction of the head size (0.5 = 30% of the head-box diagonal).")
@click.option("--bootstrap", type=click.IntRange(min=0), default=DEFAULT_BOOTSTRAP, show_default=True,
              help="Bootstrap resamples over sequences for the 95% intervals (0: none).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap resampling.")
@click.option("--basic", is_flag=True,
              help="Only the official metrics (mAP, CLEAR MOT); no OKS-AP, PCKh, HOTA, IDF1, sweep, intervals.")
@click.option("--quiet", "-q", is_flag=True, help="Do not print the tables.")
@format_option
@progress_option
@guarded
def evaluate_command(gt, pred, protocol, tasks, per_sequence, output_json, output_csv, threshold, bootstrap, seed,
                     basic, quiet, input_format, progress):
    """Evaluate predictions PRED against ground truth GT (folders of per-sequence PoseTrack
    2017/2018/21 JSON files, or single files). A PoseTrack21 GT also gets the PoseTrack21 kit's
    keypoint HOTA table (docs/formats.md).

    Exit codes: 0 success, 2 invalid input (every problem printed), 1 internal error.
    """
    show = want_progress(progress)
    gt_seqs, pred_seqs = load_pair(gt, pred, protocol, tasks, show, input_format)
    result = evaluate(
        gt_seqs, pred_seqs, protocol=protocol, tasks=tasks, per_sequence=per_sequence,
        progress=progress_factory(show, "evaluating"), threshold=threshold,
        bootstrap=0 if basic else bootstrap, seed=seed, extended=not basic,
    )
    if output_json:
        write_json(result, output_json)
    if output_csv:
        write_csv(result, output_csv)
    if not quiet:
        click.echo(format_tables(result))
