"""Small L-JPA problems for the solver tests: random ones, crowded boxes of several people, and
the optimum by enumerating every selection."""

from __future__ import annotations

import numpy as np

from baselines.ljpa import LjpaProblem, cost_from_probability

# Ways to group the candidates (at most one selected per group), by name: (n, rng) -> group ids.
GROUPINGS = {
    "singletons": lambda n, rng: np.arange(n),
    "joint types of <= 5": lambda n, rng: rng.integers(0, (n + 2) // 3, n),
    "one oversized group": lambda n, rng: np.where(np.arange(n) < 8, 0, 1 + np.arange(n) % 3),
    "all in one group": lambda n, rng: np.zeros(n, dtype=int),
}


def random_problem(n: int, seed: int) -> LjpaProblem:
    rng = np.random.default_rng(seed)
    member = rng.random(n) < 0.5
    unary = cost_from_probability(np.where(member, rng.uniform(0.5, 0.95, n), rng.uniform(0.1, 0.6, n)))
    same = member[:, None] & member[None, :]
    p = np.where(same, rng.uniform(0.4, 0.95, (n, n)), rng.uniform(0.05, 0.6, (n, n)))
    return LjpaProblem.complete(unary, cost_from_probability(np.triu(p, 1) + np.triu(p, 1).T))


def crowd_problem(n: int, seed: int, people: int = 3) -> LjpaProblem:
    """Candidates of several people plus clutter: attractive within a person, repulsive across,
    so the first solution the search dives into is often not the optimum and a bound that
    over-estimates prunes it (this catches a wrong bound; 2-people problems rarely do)."""
    rng = np.random.default_rng(seed)
    person = rng.integers(0, people + 1, n)  # label ``people``: clutter
    real = person < people
    unary = cost_from_probability(np.where(real, rng.uniform(0.4, 0.95, n), rng.uniform(0.1, 0.5, n)))
    same = (person[:, None] == person[None, :]) & real[:, None]
    p = np.where(same, rng.uniform(0.5, 0.97, (n, n)), rng.uniform(0.03, 0.55, (n, n)))
    return LjpaProblem.complete(unary, cost_from_probability(np.triu(p, 1) + np.triu(p, 1).T))


def enumerated_optimum(problem: LjpaProblem) -> np.ndarray:
    n = problem.size
    masks = ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(np.float64)
    values = masks @ problem.unary + ((masks[:, problem.pair_i] * masks[:, problem.pair_j]) @ problem.pair_cost)
    return masks[int(np.argmin(values))] > 0.5
