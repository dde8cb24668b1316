"""The numba GAEC + Kernighan-Lin against the numpy oracle: identical labels, exactly."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baselines.cli import cli as baselines_cli
from baselines.evidence import evidence_path, read_evidence
from baselines.multicut import (
    SOLVERS,
    MulticutProblem,
    compiled,
    connected_relabel,
    gaec,
    kernighan_lin,
    solve,
)
from baselines.multicut.kl_numpy import _adjacency_csr, _move_pass
from baselines.pairwise import train_from_benchmark
from baselines.runner import split_sequences
from baselines.stgraph import build_graph, build_window, partition
from baselines.synth import generate_benchmark


@st.composite
def problems(draw, max_nodes: int = 40):
    """Random graphs; integer weights (many exact ties and exactly cancelling sums) or floats."""
    n = draw(st.integers(0, max_nodes))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    iu, ju = np.triu_indices(n, 1)
    keep = rng.random(iu.size) < draw(st.floats(0.0, 1.0))
    iu, ju = iu[keep], ju[keep]
    kind = draw(st.sampled_from(["int", "int-positive", "float", "negative"]))
    if kind == "int":
        w = rng.integers(-3, 4, iu.size).astype(float)
    elif kind == "int-positive":
        w = rng.integers(-1, 4, iu.size).astype(float)
    elif kind == "float":
        w = rng.normal(0.3, 1.0, iu.size)
    else:
        w = -rng.random(iu.size)
    return MulticutProblem.from_pairs(n, iu, ju, w)


def _assert_same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype.kind == b.dtype.kind == "i"
    assert a.tolist() == b.tolist()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_gaec_and_kernighan_lin_labels_equal_numpy(problem):
    labels = gaec(problem)
    _assert_same(compiled.gaec(problem), labels)
    _assert_same(compiled.kernighan_lin(problem, labels), kernighan_lin(problem, labels))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(), st.integers(1, 16))
def test_move_pass_labels_and_gain_equal_numpy(problem, patience):
    if problem.num_nodes == 0:
        return
    start = connected_relabel(problem, gaec(problem))
    expected, expected_total = _move_pass(_adjacency_csr(problem), start, patience)
    labels, total = compiled.move_pass(problem, start, patience)
    _assert_same(labels, expected)
    assert total == expected_total  # the same float, not approximately


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_nodes=30), st.integers(0, 2**32 - 1))
def test_solve_with_fixed_clusters_equals_numpy(problem, seed):
    rng = np.random.default_rng(seed)
    n = problem.num_nodes
    fixed = np.where(rng.random(n) < 0.3, rng.integers(0, 4, n), -1)
    _assert_same(solve(problem, solver="numba", fixed_labels=fixed),
                 solve(problem, solver="numpy", fixed_labels=fixed))


def test_empty_graphs_and_graphs_without_positive_edges():
    empty = MulticutProblem(0, np.zeros((0, 2), dtype=np.intp), np.zeros(0))
    assert solve(empty, solver="numba").tolist() == []
    assert compiled.gaec(empty).tolist() == []
    assert compiled.kernighan_lin(empty, np.zeros(0, dtype=np.intp)).tolist() == []
    no_edges = MulticutProblem(4, np.zeros((0, 2), dtype=np.intp), np.zeros(0))
    assert solve(no_edges, solver="numba").tolist() == [0, 1, 2, 3]
    iu, ju = np.triu_indices(6, 1)
    repulsive = MulticutProblem.from_pairs(6, iu, ju, -np.arange(1.0, iu.size + 1))
    assert solve(repulsive, solver="numba").tolist() == list(range(6))
    zero = MulticutProblem.from_pairs(6, iu, ju, np.zeros(iu.size))
    _assert_same(solve(zero, solver="numba"), solve(zero, solver="numpy"))


def test_gaec_pool_compaction_keeps_the_labels():
    # A pool barely larger than the initial lists forces compactions of the adjacency pool.
    compactions = 0
    kernels = compiled._k()
    for seed in range(60):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(20, 200))
        iu, ju = np.triu_indices(n, 1)
        keep = rng.random(iu.size) < 0.3
        problem = MulticutProblem.from_pairs(n, iu[keep], ju[keep], rng.integers(-2, 4, int(keep.sum())).astype(float))
        eu, ev, ew = compiled._arrays(problem)
        labels, count = kernels._gaec(n, eu, ev, ew, 2 * eu.size + 4 * n + 64)
        assert labels.tolist() == gaec(problem).tolist()
        compactions += count
    assert compactions > 0


def test_kernighan_lin_leaves_the_reused_gain_buffer_zero():
    # The buffer is reused across windows; a dirty cell would change the next window's gains.
    rng = np.random.default_rng(5)
    for n in (60, 25, 90):
        iu, ju = np.triu_indices(n, 1)
        problem = MulticutProblem.from_pairs(n, iu, ju, rng.integers(-3, 4, iu.size).astype(float))
        labels = gaec(problem)
        _assert_same(compiled.kernighan_lin(problem, labels), kernighan_lin(problem, labels))
        buffer = compiled._buffers.gains
        assert buffer is not None and buffer.shape[0] >= n and not buffer.any()


def test_unsorted_edges_give_the_same_labels():
    # from_pairs sorts edges; a hand-built problem may not: CSR rows are then sorted explicitly.
    rng = np.random.default_rng(11)
    iu, ju = np.triu_indices(25, 1)
    base = MulticutProblem.from_pairs(25, iu, ju, rng.integers(-3, 4, iu.size).astype(float))
    order = rng.permutation(base.edges.shape[0])
    shuffled = MulticutProblem(25, base.edges[order], base.weights[order])
    labels = gaec(shuffled)
    _assert_same(compiled.gaec(shuffled), labels)
    _assert_same(compiled.kernighan_lin(shuffled, labels), kernighan_lin(shuffled, labels))


def test_solver_falls_back_to_numpy_without_numba(monkeypatch):
    problem = MulticutProblem.from_pairs(5, np.array([0, 1, 3]), np.array([1, 2, 4]), np.array([1.0, 2.0, -1.0]))
    monkeypatch.setattr(compiled, "available", lambda: False)

    def fail(*args, **kwargs):
        raise AssertionError("compiled solver called although numba is unavailable")

    monkeypatch.setattr(compiled, "kernighan_lin", fail)
    assert solve(problem, solver="numba").tolist() == solve(problem, solver="numpy").tolist() == [0, 0, 0, 1, 2]


def test_unknown_solver_names_the_choices():
    problem = MulticutProblem(1, np.zeros((0, 2), dtype=np.intp), np.zeros(0))
    with pytest.raises(ValueError, match="numba"):
        solve(problem, solver="cplex")


def test_cli_help_lists_the_solvers():
    for command in ("run", "reference"):
        result = CliRunner().invoke(baselines_cli, [command, "--help"])
        assert result.exit_code == 0
        text = " ".join(result.output.split())  # help lines wrap anywhere
        assert "[" + "|".join(SOLVERS) + "]" in text
        assert "default: numba" in text


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    benchmark = generate_benchmark("tiny", 0, tmp_path_factory.mktemp("tiny"))
    return benchmark, train_from_benchmark(benchmark)


def test_stgraph_windows_of_tiny_give_identical_labels(tiny):
    benchmark, models = tiny
    windows = 0
    for split in ("val", "test"):
        for name in split_sequences(benchmark, split):
            graph = build_graph(read_evidence(evidence_path(benchmark, split, name)), models)
            # Whole sequences: later windows hold fixed clusters decided by earlier ones.
            labels = partition(graph, models, solver="numpy")
            _assert_same(partition(graph, models, solver="numba"), labels)
            for start in range(0, int(graph.frame.max()) + 1 if graph.num_nodes else 0, 31):
                window = build_window(graph, models, labels, start)
                problem = window.problem
                start_labels = gaec(problem)
                _assert_same(compiled.gaec(problem), start_labels)
                _assert_same(compiled.kernighan_lin(problem, start_labels), kernighan_lin(problem, start_labels))
                windows += 1
    assert windows >= 4
