"""The per-node sums both compiled L-JPA searches carry (:mod:`baselines.ljpa.search`,
:mod:`baselines.ljpa.flow`).

For every candidate d: ``kp[d]``, the sum of its pair costs to the kept candidates (so its cost
given them is ``c_d + kp[d]``), and ``on[d] <= 0`` / ``op[d] >= 0``, the sums of its negative and
of its positive pair costs to the open candidates. Fixing a candidate updates them in O(n).
"""

from __future__ import annotations

from ..jit import jit


def init_sums(neg, pos, kp, on, op):  # pragma: no cover - compiled
    """The sums with every candidate open; ``neg`` / ``pos``: the (n, n) negative / positive parts
    of the pair costs."""
    for d in range(neg.shape[0]):
        kp[d] = 0.0
        on[d] = neg[d].sum()
        op[d] = pos[d].sum()


def fix_sums(cost, neg, pos, kp, on, op, d, value):  # pragma: no cover - compiled
    """Candidate d has just been fixed to ``value`` (1 kept, 0 dropped)."""
    n = cost.shape[0]
    if value == 1:
        for e in range(n):
            kp[e] += cost[e, d]
    for e in range(n):
        on[e] -= neg[e, d]
        op[e] -= pos[e, d]


init_sums = jit(init_sums)
fix_sums = jit(fix_sums)
