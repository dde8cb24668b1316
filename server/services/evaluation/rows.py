"""The evaluator's JSON as (metric, joint, value) rows, the form leaderboards sort and filter by."""

from __future__ import annotations

from .. import tasks3d


def _joint_names(task: str | None, results: dict) -> set[str]:
    from evaluator.joints import JOINT_NAMES

    if task is not None and tasks3d.is_3d(task):
        return set(tasks3d.joint_names(task, results)) | {"total"}
    return set(JOINT_NAMES) | {"total"}


def flatten_results(results: dict, task: str | None = None) -> list[tuple[str, str, float | None]]:
    """(metric, joint, value) rows of the numeric leaves:
    ``{"pose_estimation": {"ap": {"nose": 70.1, "total": 75.0}}}`` gives ("pose_estimation.ap",
    "nose", 70.1) and ("pose_estimation.ap", "total", 75.0); ``{"counts": {"nose": {"misses": 3}}}``
    gives ("...counts.misses", "nose", 3); a leaf outside any joint gets joint "total".
    ``per_sequence`` and non-numeric leaves stay in the JSON only.

    3D results (``task`` body-3d / hand-3d) have their metrics at the top level and the task's
    joints (the skeleton's, or the 21 hand keypoints): ``{"mpjpe": {"pelvis": 12.0, "total": 40.1}}``
    gives ("mpjpe", "pelvis", 12.0), ``{"epe3d_mean": {"root_relative": {"total": 9.1}}}`` gives
    ("epe3d_mean.root_relative", "total", 9.1), and the top-level counts (``num_poses``) become
    (key, "total") rows."""
    joints = _joint_names(task, results)
    rows: list[tuple[str, str, float | None]] = []

    def number(value) -> float | None:
        if value is None:
            return None
        value = float(value)
        return None if value != value else value  # NaN is stored as NULL

    def walk(prefix: str, node: dict, joint: str | None) -> None:
        for key, value in node.items():
            numeric = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))
            if joint is None and key in joints:
                if isinstance(value, dict):
                    walk(prefix, value, key)
                elif numeric:
                    rows.append((prefix, key, number(value)))
            elif isinstance(value, dict):
                walk(f"{prefix}.{key}", value, joint)
            elif numeric:
                rows.append((f"{prefix}.{key}", joint or "total", number(value)))

    is_3d = task is not None and tasks3d.is_3d(task)
    for section, node in results.items():
        if section != "per_sequence" and isinstance(node, dict):
            walk(section, node, None)
        elif is_3d and isinstance(node, (int, float)) and not isinstance(node, bool):
            rows.append((section, "total", number(node)))
    return rows
