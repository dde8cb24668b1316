"""``posetrack-eval plot RESULT.json --out DIR``: figures of a result document (matplotlib)."""

from __future__ import annotations

import sys
from pathlib import Path

import click
import orjson

from ..joints import JOINT_NAMES
from .common import EXIT_INVALID, guarded


def _figures(result: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {}
    panels = []
    if "pose_estimation" in result:
        panels.append(("AP", result["pose_estimation"]["ap"]))
    if "pose_tracking" in result:
        panels.append(("MOTA", result["pose_tracking"]["mota"]))
    if panels:
        fig, axes = plt.subplots(len(panels), 1, figsize=(9, 3.2 * len(panels)), squeeze=False)
        for ax, (label, values) in zip(axes[:, 0], panels):
            ys = [values[n] if values[n] is not None else float("nan") for n in JOINT_NAMES]
            ax.bar(range(len(JOINT_NAMES)), ys, color="#3b6ea5")
            ax.set_xticks(range(len(JOINT_NAMES)), [n.replace("_", " ") for n in JOINT_NAMES], rotation=45, ha="right", fontsize=8)
            ax.set_ylabel(f"{label} (%)")
            total = values.get("total")
            if total is not None:
                ax.axhline(total, color="#c0392b", linewidth=1, label=f"Total {total:.1f}")
                ax.legend(loc="lower right", fontsize=8)
        fig.suptitle(f"Per-joint results ({result['protocol']} protocol)")
        fig.tight_layout()
        figures["per_joint"] = fig
    sweep = result.get("pose_tracking", {}).get("mota_vs_threshold")
    if sweep:
        fig, ax = plt.subplots(figsize=(6, 4))
        ys = [v if v is not None else float("nan") for v in sweep["mota"]]
        ax.plot(sweep["thresholds"], ys, marker="o", color="#3b6ea5")
        if sweep["best_threshold"] is not None:
            ax.axvline(sweep["best_threshold"], color="#c0392b", linestyle="--", linewidth=1,
                       label=f"best {sweep['best_mota']:.1f} at t = {sweep['best_threshold']:.2f}")
            ax.legend(fontsize=8)
        ax.set_xlabel("person score threshold t")
        ax.set_ylabel("MOTA (%)")
        ax.set_title(f"MOTA vs threshold (mean {sweep['mean_mota']:.1f})" if sweep["mean_mota"] is not None else "MOTA vs threshold")
        fig.tight_layout()
        figures["mota_vs_threshold"] = fig
    ranking = result.get("analysis", {}).get("difficulty_ranking", [])
    points = [(r["map"], r["mota"]) for r in ranking if r.get("map") is not None and r.get("mota") is not None]
    if points:
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.scatter([p[0] for p in points], [p[1] for p in points], s=14, color="#3b6ea5")
        corr = result["analysis"].get("map_mota_correlation", {})
        title = "Per-sequence mAP vs MOTA"
        if corr.get("pearson") is not None:
            title += f" (Pearson r = {corr['pearson']:.2f})"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("mAP (%)")
        ax.set_ylabel("MOTA (%)")
        fig.tight_layout()
        figures["map_vs_mota"] = fig
    return figures


@click.command("plot")
@click.argument("result_json", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--format", "fmt", type=click.Choice(["png", "svg"]), default="png", show_default=True)
@guarded
def plot_command(result_json, out_dir, fmt):
    """Write per-joint bars, the MOTA-vs-threshold curve and the per-sequence mAP–MOTA scatter
    of a result file written by ``evaluate --output-json``."""
    try:
        result = orjson.loads(result_json.read_bytes())
        result["protocol"]
    except (orjson.JSONDecodeError, KeyError, TypeError):
        click.echo(f"error: {result_json}: found no evaluate result; expected a file written by evaluate --output-json", err=True)
        sys.exit(EXIT_INVALID)
    figures = _figures(result)
    out_dir.mkdir(parents=True, exist_ok=True)
    import matplotlib.pyplot as plt

    for name, fig in figures.items():
        path = out_dir / f"{name}.{fmt}"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        click.echo(str(path))
