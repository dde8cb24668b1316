"""``posetrack-eval coco GT.json RESULTS.json``: COCO keypoint AP/AR (OKS), own implementation.

Prints the ten summary numbers in pycocotools' order; ``--output-json`` also writes them.
Exit codes: 0 success, 2 invalid input (every problem printed first).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import Report

_LABELS = {
    "AP": "Average Precision  (AP) @[ OKS=0.50:0.95 | area=   all | maxDets= 20 ]",
    "AP50": "Average Precision  (AP) @[ OKS=0.50      | area=   all | maxDets= 20 ]",
    "AP75": "Average Precision  (AP) @[ OKS=0.75      | area=   all | maxDets= 20 ]",
    "APm": "Average Precision  (AP) @[ OKS=0.50:0.95 | area=medium | maxDets= 20 ]",
    "APl": "Average Precision  (AP) @[ OKS=0.50:0.95 | area= large | maxDets= 20 ]",
    "AR": "Average Recall     (AR) @[ OKS=0.50:0.95 | area=   all | maxDets= 20 ]",
    "AR50": "Average Recall     (AR) @[ OKS=0.50      | area=   all | maxDets= 20 ]",
    "AR75": "Average Recall     (AR) @[ OKS=0.75      | area=   all | maxDets= 20 ]",
    "ARm": "Average Recall     (AR) @[ OKS=0.50:0.95 | area=medium | maxDets= 20 ]",
    "ARl": "Average Recall     (AR) @[ OKS=0.50:0.95 | area= large | maxDets= 20 ]",
}


@click.command("coco")
@click.argument("gt_path", metavar="GT.json", type=click.Path(path_type=Path))
@click.argument("results_path", metavar="RESULTS.json", type=click.Path(path_type=Path))
@click.option("--output-json", "output_json", type=click.Path(path_type=Path), default=None,
              help="Also write the summary as JSON here.")
def coco_command(gt_path: Path, results_path: Path, output_json: Path | None) -> None:
    """COCO keypoint evaluation (OKS AP/AR, default COCO sigmas) of RESULTS.json against GT.json."""
    from ..formats.coco import read_coco_ground_truth, read_coco_results
    from ..formats.jsonio import dumps, write_atomic
    from ..metrics.oks import COCO_SIGMAS, coco_keypoint_eval

    report = Report()
    gt = read_coco_ground_truth(gt_path, report)
    detections = read_coco_results(results_path, gt, report) if gt is not None else None
    if gt is None or detections is None or not report.ok:
        for problem in report.errors:
            click.echo(str(problem), err=True)
        sys.exit(2)
    stats = coco_keypoint_eval(gt, detections, COCO_SIGMAS).stats
    for name, label in _LABELS.items():
        click.echo(f" {label} = {stats[name]:0.3f}")
    if output_json is not None:
        document = {
            "protocol": "coco-keypoints",
            "gt": str(gt_path),
            "results": str(results_path),
            "sigmas": COCO_SIGMAS.tolist(),
            "stats": stats,
        }
        write_atomic(output_json, dumps(document))
