"""The evaluator's metrics: each public function states its formula and shows a small example.

    from evaluator.metrics import average_precision, mota, idf1_values, hota_result, ...

Inputs are the per-sequence structures of ``metrics.inputs`` (``DetectionInput``,
``TrackingInput``); statistics types merge over sequences (``metrics.mergeable``). Names are
imported on first use (PEP 562), so importing one metric module does not import them all.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "average_precision": ("APResult", "average_precision", "joint_totals", "merge_detections", "nanmean_total", "voc_ap"),
    "bootstrap": ("bootstrap_ci", "headline_cis", "headline_values", "hota_ci", "idf1_ci", "map_ci", "mota_ci",
                  "percentile_interval", "resample_weights", "weighted_total_map"),
    "clear_mot": ("MotCounts", "clear_mot", "mot_metrics", "mota"),
    "clear_mot_sweep": ("clear_mot_sweep",),
    "hota": ("HotaStats", "hota_result", "hota_stats", "hota_values"),
    "idf1": ("IdStats", "idf1_result", "idf1_stats", "idf1_values"),
    "inputs": ("DetectionInput", "TrackingInput"),
    "oks_stats": ("OksStats", "oks_sequence_stats", "oks_summary"),
    "pckh": ("PckhCounts", "pckh_counts", "pckh_total", "pckh_values"),
    "trajectories": ("TrajectoryCounts", "trajectory_counts"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
