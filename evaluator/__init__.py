"""posetrack-bench evaluator: a pure library (formats, validation, matching, metrics, reports).

It imports nothing from ``server`` or ``baselines``; it is the single source of metric truth.
"""

__version__ = "0.3.0"
