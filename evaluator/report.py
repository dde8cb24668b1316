"""Human and machine outputs of a result document: terminal tables, CSV rows, JSON files."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator
from pathlib import Path

from .formats.jsonio import write_atomic
from .joints import COLUMN_GROUPS, JOINT_NAMES

COLUMNS = list(COLUMN_GROUPS)  # Head, Shou, Elb, Wri, Hip, Knee, Ankl


def _value(v) -> float:
    return float("nan") if v is None else float(v)


def column_values(per_joint: dict, *, undefined_propagates: bool = False) -> list[float]:
    """The seven table columns (mean over their joints) and Total. A column's undefined joints
    are skipped, or, with ``undefined_propagates`` (the poseval protocol: poseval's ``getCum``
    takes a plain mean), make the column undefined, as poseval prints it."""
    out = []
    for joints in COLUMN_GROUPS.values():
        vals = [_value(per_joint[JOINT_NAMES[j]]) for j in joints]
        if undefined_propagates and any(math.isnan(v) for v in vals):
            out.append(float("nan"))
            continue
        vals = [v for v in vals if not math.isnan(v)]
        out.append(sum(vals) / len(vals) if vals else float("nan"))
    out.append(_value(per_joint["total"]))
    return out


def _cell(v: float) -> str:
    return "  n/a" if math.isnan(v) else f"{v:5.1f}"


def _table(title: str, header: list[str], rows: list[tuple[str, list[float]]]) -> str:
    label_width = max([len(r[0]) for r in rows] + [6])
    lines = [title, " " * label_width + " | " + " | ".join(f"{h:>5}" for h in header)]
    lines.append("-" * len(lines[-1]))
    for label, values in rows:
        lines.append(f"{label:<{label_width}} | " + " | ".join(_cell(v) for v in values))
    return "\n".join(lines)


def format_tables(result: dict) -> str:
    """The familiar PoseTrack tables (columns Head .. Ankl, Total) for every task present."""
    parts = []
    header = COLUMNS + ["Total"]
    proto = result["protocol"]

    def columns(per_joint: dict) -> list[float]:  # as the protocol's evaluator prints them
        return column_values(per_joint, undefined_propagates=proto == "poseval")

    for key, title in (("pose_estimation", "Pose estimation"), ("pose_estimation_occlusion", "Pose estimation, occlusion-aware")):
        if key in result:
            pe = result[key]
            metrics = (("AP", "ap"), ("Prec", "precision"), ("Rec", "recall"), ("PCKh", "pckh"))
            rows = [(name, columns(pe[metric])) for name, metric in metrics if metric in pe]
            parts.append(_table(f"{title} ({proto} protocol)", header, rows))
    for key, title in (("pose_tracking", "Pose tracking"), ("pose_tracking_occlusion", "Pose tracking, occlusion-aware")):
        if key not in result:
            continue
        pt = result[key]
        rows = [
            (name, columns(pt[metric]))
            for name, metric in (("MOTA", "mota"), ("MOTP", "motp"), ("Prec", "precision"), ("Rec", "recall"))
        ]
        if "hota" in pt:
            rows += [(label, columns(pt["hota"][key])) for label, key in (("HOTA", "hota"), ("DetA", "deta"), ("AssA", "assa"))]
            rows.append(("IDF1", columns(pt["idf1"]["idf1"])))
        parts.append(_table(f"{title} ({proto} protocol)", header, rows))
        if "trajectories" in pt:
            c, t = pt["counts"]["total"], pt["trajectories"]["total"]
            parts.append(
                "Tracking summary (all joints): "
                f"Rcll {_cell(_value(pt['recall']['total'])).strip()}  Prcn {_cell(_value(pt['precision']['total'])).strip()}  "
                f"MT {t['mostly_tracked']}/{t['trajectories']}  ML {t['mostly_lost']}/{t['trajectories']}  "
                f"IDs {c['switches']}  FM {t['fragmentations']}  "
                f"MOTA {_cell(_value(pt['mota']['total'])).strip()}  MOTP {_cell(_value(pt['motp']['total'])).strip()}"
            )
        sweep = pt.get("mota_vs_threshold")
        if sweep and sweep["best_threshold"] is not None:
            parts.append(
                f"MOTA vs person-score threshold: best {sweep['best_mota']:.1f} at t = {sweep['best_threshold']:.2f}, "
                f"mean over t in [0, 0.95] {sweep['mean_mota']:.1f}"
            )
    if result.get("posetrack21_hota"):
        from .metrics.hota_pt21 import format_pt21_sequences, format_pt21_table

        parts.append("PoseTrack21 kit keypoint HOTA (HOTAeypoints; empty-frame counts fixed), per sequence\n"
                     + format_pt21_sequences(result.get("posetrack21_hota_sequences") or {}))
        parts.append("PoseTrack21 kit keypoint HOTA, Summary\n" + format_pt21_table(result["posetrack21_hota"]))
    if result.get("oks_ap"):
        oks = result["oks_ap"]
        parts.append("OKS-AP (PoseTrack sigmas): " + "  ".join(f"{k} {v:.1f}" if v >= 0 else f"{k} n/a" for k, v in oks.items()))
    ci = result.get("ci95")
    if ci:
        labels = {"total_map": "Total mAP", "mota": "MOTA", "hota": "HOTA", "idf1": "IDF1"}
        values = {
            "total_map": result.get("pose_estimation", {}).get("ap", {}).get("total"),
            "mota": result.get("pose_tracking", {}).get("mota", {}).get("total"),
            "hota": result.get("pose_tracking", {}).get("hota", {}).get("hota", {}).get("total"),
            "idf1": result.get("pose_tracking", {}).get("idf1", {}).get("idf1", {}).get("total"),
        }
        cells = []
        for key, label in labels.items():
            if key in ci and ci[key][0] is not None:
                cells.append(f"{label} {_cell(_value(values[key])).strip()} [{ci[key][0]:.1f}, {ci[key][1]:.1f}]")
        parts.append(f"95% bootstrap intervals over sequences ({ci['resamples']} resamples, seed {ci['seed']}): " + "; ".join(cells))
    return "\n\n".join(parts)


def _metric_tables(result: dict) -> Iterator[tuple[str, str, dict]]:
    for task, block in result.items():
        if not isinstance(block, dict) or not task.startswith("pose_"):
            continue
        for metric, values in block.items():
            if isinstance(values, dict) and "total" in values and not isinstance(values["total"], dict):
                yield task, metric, values


def csv_text(result: dict) -> str:
    """One row per (scope, task, metric): scope is 'total' or a sequence name; joints as columns."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["scope", "task", "metric", *JOINT_NAMES, "total", *[c.lower() for c in COLUMNS]])
    scopes = [("total", result)] + sorted((result.get("per_sequence") or {}).items())
    for scope, block in scopes:
        for task, metric, values in _metric_tables(block):
            cols = column_values(values)[:-1]
            row = [values[n] for n in JOINT_NAMES] + [values["total"]] + cols
            writer.writerow([scope, task, metric, *["" if v is None or (isinstance(v, float) and math.isnan(v)) else repr(float(v)) for v in row]])
    return buffer.getvalue()


def write_json(result: dict, path: str | Path) -> None:
    import orjson

    write_atomic(Path(path), orjson.dumps(result, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY))


def write_csv(result: dict, path: str | Path) -> None:
    write_atomic(Path(path), csv_text(result).encode())
