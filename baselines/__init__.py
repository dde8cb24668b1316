"""Reference baselines and the synthetic PoseTrack-like benchmark they are scored on.

Baselines read only simulated detector evidence, never the ground truth; metrics come from
``evaluator``.
"""
