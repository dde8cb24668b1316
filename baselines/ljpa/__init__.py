"""L-JPA: local joint-to-person association inside one person box (thesis ch. 4), and argmax-only.

Candidates d of all joint types inside the box (score >= tau = 0.2, at most N = 5 per joint type)
get node variables v_d and pair variables s_dd'. With unary costs ``c_d = log((1 - p_d) / p_d)`` and
pairwise costs ``c_dd' = log((1 - p_dd') / p_dd')`` (p_dd': same-person probability) the **full**
formulation is

    min  sum_d c_d v_d + sum_{d<d'} c_dd' s_dd'
    s.t. s_dd' <= v_d,  s_dd' <= v_d'                          (pairs only between kept detections)
         s_dd' + s_d'd'' - 1 <= s_dd''  (all three rotations)   (transitivity)
         v_d + v_d' - 1 <= s_dd'                               (all kept detections: primary person)
         v, s binary.

The primary-person rows force ``s_dd' = v_d * v_d'``, which makes transitivity redundant: the
problem is the quadratic pseudo-boolean program ``min c.v + sum c_dd' v_d v_d'``. The **reduced**
formulation linearises it with y_dd' = v_d v_d' and keeps only the rows that can bind:
``y >= v_d + v_d' - 1`` where c_dd' > 0 and ``y <= v_d, y <= v_d'`` where c_dd' < 0 (pairs with
c_dd' = 0 are dropped). The reduced program is solved exactly by a compiled branch and bound
(:mod:`baselines.ljpa.search`, the default), by its numpy version (:mod:`baselines.ljpa.oracle`,
the test oracle) or by HiGHS (``scipy.optimize.milp``); the full formulation only for
small instances (its transitivity rows grow as n^3) to check that the optima agree.
"""

from .boxes import (
    MAX_PER_JOINT,
    TAU,
    BoxAssociation,
    PersonPose,
    argmax_pose,
    associate_box,
    best_by_joint,
    box_problem,
    merge_by_joint,
    select_in_box,
)
from .milp import reduced_linearisation, solve_full, solve_milp
from .oracle import BNB_MAX_NODES, branch_and_bound
from .problem import PROB_CLIP, LjpaProblem, cost_from_probability, cost_matrix, fix_persistent, objective
from .solve import COMPILED_MAX_NODES, SOLVERS, solve_reduced

__all__ = [
    "BNB_MAX_NODES", "COMPILED_MAX_NODES", "MAX_PER_JOINT", "PROB_CLIP", "SOLVERS", "TAU", "BoxAssociation",
    "LjpaProblem", "PersonPose", "argmax_pose", "associate_box", "best_by_joint", "box_problem", "branch_and_bound",
    "cost_from_probability", "cost_matrix", "fix_persistent", "merge_by_joint", "objective", "reduced_linearisation",
    "select_in_box", "solve_full", "solve_milp", "solve_reduced",
]
