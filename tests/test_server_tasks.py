"""server/tasks.py is the one definition of a task: its specs agree with the evaluator, and the
modules that used to restate task knowledge name no task."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from server.tasks import JOINT_GROUPS, SPECS, TASKS

ROOT = Path(__file__).resolve().parents[1]
TASK_LITERAL = re.compile(r"""["'](pose-estimation|pose-tracking|body-3d|hand-3d)["']""")


def test_joint_groups_are_the_evaluators_table_columns():
    from evaluator.report import COLUMNS

    assert list(JOINT_GROUPS) == COLUMNS


def test_2d_tasks_are_the_evaluators_tasks_and_3d_tasks_name_their_functions():
    from evaluator.evaluate import TASKS as EVALUATOR_TASKS

    assert [s.name for s in SPECS if not s.is_3d] == list(EVALUATOR_TASKS)
    for spec in SPECS:
        assert callable(spec.entry("evaluator"))
        if spec.is_3d:
            assert callable(spec.entry("validator")) and callable(spec.entry("reader"))
        if spec.joints:
            assert len(spec.entry("joints")) > 0


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_each_spec_is_consistent(spec):
    keys = [m.key for m in spec.metrics]
    assert len(keys) == len(set(keys))
    assert spec.headline in keys and spec.per_joint in keys
    assert spec.metric(spec.per_joint).stored  # per-joint values are read from the stored results
    for m in spec.metrics:
        assert bool(m.stored) != bool(m.group_of), m.key  # a column is stored or derived, never both
        if m.group_of:
            assert m.group_of in keys and m.group in JOINT_GROUPS
    if spec.partner is not None:
        partner = TASKS[spec.partner]
        assert partner.partner == spec.name and {spec.scatter_axis, partner.scatter_axis} == {"x", "y"}
    assert ("PCKh" in spec.footer) == (not spec.is_3d)


def test_models_and_demo_read_the_specs():
    from server import demo, models

    assert tuple(TASKS) == models.TASK_KINDS
    assert set(demo.TASKS + demo.TASKS_3D) == set(TASKS)


@pytest.mark.parametrize("path", ["server/web/board.py", "server/services/leaderboard.py",
                                  "server/services/summaries.py", "server/models.py"])
def test_modules_that_read_the_specs_name_no_task(path):
    assert TASK_LITERAL.findall((ROOT / path).read_text()) == []


def test_stored_metrics_are_what_the_evaluator_writes():
    """Every stored column of a 2D spec is a result-row name the server stores for the
    evaluator's output on a conformance case (so no column is silently always empty)."""
    from conftest import data_path

    from evaluator.evaluate import evaluate
    from evaluator.formats import load_collection
    from server.services.evaluation import flatten_results

    case = data_path("poseval", "basic")
    (gt, _), (pred, _) = load_collection(case / "gt", "gt"), load_collection(case / "pred", "pred")
    result = evaluate(gt, pred, bootstrap=0)
    stored = {metric for metric, joint, _ in flatten_results(result) if joint == "total"}
    for spec in SPECS:
        if not spec.is_3d:
            assert set(spec.stored_metrics.values()) <= stored, spec.name
