"""Multicut solver speed and optimality of the spatio-temporal graph baseline, in one run on one core.

Times, on the same 31-frame windows of the benchmark's test split: numpy GAEC + Kernighan-Lin
(the reference every ratio is against), the same GAEC + KL compiled with numba (labels asserted
identical to numpy's on every window), and bioimage-cpp GAEC + KLj. The compiled solver's first
call (numba compilation, or loading its on-disk cache) is timed once and excluded from the
per-window times.

1. The windows closest to the thesis's size (~2,090 nodes): GAEC alone (numpy rows, dicts,
   numba) and the three heuristics, with the exact cutting-plane ILP's time, bound and status under
   a time limit and each heuristic's gap to the best ILP bound,
   ``gap = (obj_heuristic - bound) / |bound|`` with obj the thesis ILP's edge term ``sum_e c_e s_e``.
2. Because full windows rarely finish, the same on 3-frame sub-windows of at most 220 nodes, where
   the ILP proves optimality within its limit.
3. Every window of the split against the 0.2 s target: per-window time of each solver, how many
   are within 0.2 s, the worst.

    python bench/solver_speed.py [--benchmark DIR] [--windows 4] [--ilp-time 60] [--warm-cache]

Without --benchmark it generates the ``small`` benchmark (seed 0) in a temporary folder. Without
--warm-cache numba compiles into a fresh temporary cache, so the first-call time is the compile time.
Targets (issue 7): heuristic <= 0.2 s per window, within 0.5 % of the ILP optimum where it finishes.
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the targets say
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
if "--warm-cache" not in sys.argv and "NUMBA_CACHE_DIR" not in os.environ:
    # Before numba is imported: a fresh cache makes the first call a real compilation.
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="solver_speed_numba_")
    atexit.register(shutil.rmtree, os.environ["NUMBA_CACHE_DIR"], True)

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from baselines.evidence import evidence_path, read_evidence
from baselines.multicut import (
    MulticutProblem,
    bioimage_available,
    compiled,
    first_occurrence_ids,
    gaec,
    join_cost,
    kernighan_lin,
    solve,
)
from baselines.multicut.gaec_numpy import _gaec_dict
from baselines.multicut.ilp import solve_ilp
from baselines.pairwise import train_from_benchmark
from baselines.runner import split_sequences
from baselines.stgraph import build_graph, build_window

THESIS_NODES = 2090
SUB_WINDOW_NODES = 220
TARGET = 0.2  # s per 31-frame window (issue 7)
REFERENCE = "gaec+kl (numpy)"


def timed(func, *args, repeat: int = 3, **kwargs):
    """(result, median seconds over ``repeat`` runs)."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = func(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return result, float(np.median(times))


def windows_of(benchmark: Path, split: str, models, frames: int):
    """(name, start, window) for every window of every sequence of the split (labels all free)."""
    for name in split_sequences(benchmark, split):
        evidence = read_evidence(evidence_path(benchmark, split, name))
        graph = build_graph(evidence, models)
        labels = np.full(graph.num_nodes, -1, dtype=np.int64)
        for start in range(0, int(graph.frame.max()) + 1 if graph.num_nodes else 0, 31):
            window = build_window(graph, models, labels, start, frames)
            yield name, start, window


def gaec_dict(problem: MulticutProblem) -> np.ndarray:
    """GAEC with the dict-of-dicts contraction (the pre-numpy bookkeeping; same labels)."""
    roots = np.asarray(_gaec_dict(problem), dtype=np.intp)
    while not np.array_equal(roots[roots], roots):
        roots = roots[roots]
    return first_occurrence_ids(roots)


def numpy_solver(problem: MulticutProblem) -> np.ndarray:
    return kernighan_lin(problem, gaec(problem))


def numba_solver(problem: MulticutProblem) -> np.ndarray:
    return compiled.kernighan_lin(problem, compiled.gaec(problem))


def bioimage_solver(problem: MulticutProblem) -> np.ndarray:
    return solve(problem, solver="bioimage")


def heuristics(problem: MulticutProblem, repeat: int):
    """name -> (objective, median seconds); the numba labels are asserted equal to numpy's."""
    rows = {}
    labels, t = timed(gaec, problem, repeat=repeat)
    rows["gaec (numpy)"] = (join_cost(problem, labels), t)
    dict_labels, t = timed(gaec_dict, problem, repeat=repeat)
    assert np.array_equal(dict_labels, labels), "dict and numpy GAEC disagree"
    rows["gaec (dict contraction)"] = (join_cost(problem, dict_labels), t)
    numba_labels, t = timed(compiled.gaec, problem, repeat=repeat)
    assert np.array_equal(numba_labels, labels), "numba and numpy GAEC disagree"
    rows["gaec (numba)"] = (join_cost(problem, numba_labels), t)
    labels, t = timed(numpy_solver, problem, repeat=repeat)
    rows[REFERENCE] = (join_cost(problem, labels), t)
    numba_labels, t = timed(numba_solver, problem, repeat=repeat)
    assert np.array_equal(numba_labels, labels), "numba and numpy GAEC+KL disagree"
    rows["gaec+kl (numba)"] = (join_cost(problem, numba_labels), t)
    if bioimage_available():
        labels, t = timed(bioimage_solver, problem, repeat=repeat)
        rows["gaec+klj (bioimage-cpp)"] = (join_cost(problem, labels), t)
    return rows


def report_window(title: str, problem: MulticutProblem, ilp_time: float, repeat: int) -> dict:
    rows = heuristics(problem, repeat)
    offset = float(problem.weights.sum())
    ilp = solve_ilp(problem, time_limit=ilp_time)
    bound = ilp.bound - offset
    ref_t = rows[REFERENCE][1]
    print(f"\n{title}: {problem.num_nodes} nodes, {problem.edges.shape[0]} edges")
    status = "optimal" if ilp.optimal else f"not finished in {ilp_time:g} s"
    print(f"  ILP: {status}, {ilp.seconds:.2f} s ({ilp.seconds / ref_t:,.0f}x numpy gaec+kl), bound {bound:.4f}, "
          f"best {ilp.energy - offset:.4f}, {ilp.num_cycle_constraints} cycle rows, {ilp.rounds} rounds")
    gaps = {}
    for name, (obj, t) in rows.items():
        gap = (obj - bound) / abs(bound) if np.isfinite(bound) and bound != 0 else float("nan")
        gaps[name] = gap
        print(f"  {name:24s} {t * 1e3:8.1f} ms  ({t / ref_t:5.2f}x numpy gaec+kl)  objective {obj:.4f}  "
              f"gap to bound {100 * gap:7.3f} %")
    return {"optimal": ilp.optimal, "gaps": gaps, "times": {k: v[1] for k, v in rows.items()}}


def all_windows(windows, repeat: int) -> None:
    """Every window against the 0.2 s target, the three solvers side by side."""
    solvers = {"numpy gaec+kl": numpy_solver, "numba gaec+kl": numba_solver}
    if bioimage_available():
        solvers["bioimage-cpp gaec+klj"] = bioimage_solver
    times = {name: [] for name in solvers}
    print(f"\n== every 31-frame window ({len(windows)}), median of {repeat} runs each; "
          f"ratio = numpy / numba")
    print(f"  {'window':28s} {'nodes':>6s} {'edges':>8s}" + "".join(f" {name:>22s}" for name in solvers)
          + "   ratio")
    for name, start, window in windows:
        problem = window.problem
        labels = {}
        for solver, func in solvers.items():
            labels[solver], t = timed(func, problem, repeat=repeat)
            times[solver].append(t)
        assert np.array_equal(labels["numba gaec+kl"], labels["numpy gaec+kl"]), (
            f"{name} frames {start}: numba and numpy labels differ")
        cells = "".join(f" {times[s][-1] * 1e3:19.1f} ms" for s in solvers)
        ratio = times["numpy gaec+kl"][-1] / times["numba gaec+kl"][-1]
        print(f"  {name + ' @' + str(start):28s} {problem.num_nodes:6d} {problem.edges.shape[0]:8d}{cells} "
              f"{ratio:6.1f}x")
    nodes = np.array([w[2].problem.num_nodes for w in windows])
    print("  labels of numba and numpy identical on every window")
    for solver in solvers:
        t = np.array(times[solver])
        worst = int(np.argmax(t))
        over = sorted(nodes[t > TARGET].tolist())
        print(f"  {solver:22s} median {np.median(t) * 1e3:6.1f} ms, worst {t[worst] * 1e3:6.1f} ms "
              f"({windows[worst][0]} @{windows[worst][1]}, {nodes[worst]} nodes); "
              f"{int((t <= TARGET).sum())}/{len(t)} within {TARGET:g} s"
              + (f"; over it: windows of {', '.join(map(str, over))} nodes" if over else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benchmark", type=Path, default=None)
    parser.add_argument("--split", default="test")
    parser.add_argument("--windows", type=int, default=4, help="full windows closest to the thesis size with ILP")
    parser.add_argument("--ilp-time", type=float, default=60.0, help="ILP time limit per full window (s)")
    parser.add_argument("--sub-windows", type=int, default=6, help="3-frame sub-windows solved exactly")
    parser.add_argument("--sub-time", type=float, default=120.0, help="ILP time limit per sub-window (s)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per solver and window (median reported)")
    parser.add_argument("--warm-cache", action="store_true",
                        help="use numba's normal on-disk cache (first call = cache load, not compilation)")
    args = parser.parse_args()
    if not compiled.available():
        sys.exit("numba is not importable: the compiled solver cannot be timed")
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}; numba cache "
          f"{'warm (normal cache)' if args.warm_cache else 'fresh: ' + os.environ.get('NUMBA_CACHE_DIR', '?')}")

    with tempfile.TemporaryDirectory() as tmp:
        benchmark = args.benchmark
        if benchmark is None:
            from baselines.synth import generate_benchmark

            benchmark = generate_benchmark("small", 0, Path(tmp) / "small")
            print(f"generated the 'small' benchmark (seed 0) in {benchmark}")
        models = train_from_benchmark(benchmark)
        full = list(windows_of(benchmark, args.split, models, 31))

        # First call: compiles every kernel (or loads the cache); excluded from all times below.
        first = full[0][2].problem
        start = time.perf_counter()
        numba_solver(first)
        first_call = time.perf_counter() - start
        print(f"numba first call ({'cache load' if args.warm_cache else 'compilation'} of all kernels, "
              f"{first.num_nodes}-node window): {first_call:.2f} s")

        # Windows closest in size to the thesis's (2,090 nodes); the synthetic crowds make larger ones too.
        closest = sorted(full, key=lambda w: abs(w[2].problem.num_nodes - THESIS_NODES))
        sizes = sorted(w[2].problem.num_nodes for w in full)
        print(f"\n== multicut on the {args.windows} 31-frame windows of {args.split} closest to {THESIS_NODES} "
              f"nodes (of {len(full)}, {sizes[0]}-{sizes[-1]} nodes, median {int(np.median(sizes))}; "
              f"bioimage-cpp {'available' if bioimage_available() else 'not installed'})")
        summary = []
        for name, start, window in closest[: args.windows]:
            summary.append(report_window(f"{name} frames {start}-{start + 30} "
                                         f"({window.num_spatial} spatial, {window.num_temporal} temporal edges)",
                                         window.problem, args.ilp_time, args.repeat))
        small = sorted(windows_of(benchmark, args.split, models, 3), key=lambda w: -w[2].problem.num_nodes)
        # Sub-windows of about 200 nodes: the size the exact ILP proves within its time limit.
        small = [w for w in small if w[2].problem.num_nodes <= SUB_WINDOW_NODES]
        print(f"\n== multicut on {args.sub_windows} 3-frame sub-windows of <= {SUB_WINDOW_NODES} nodes "
              f"(exact ILP, {args.sub_time:g} s limit)")
        sub = []
        for name, start, window in small[: args.sub_windows]:
            sub.append(report_window(f"{name} frames {start}-{start + 2}", window.problem, args.sub_time,
                                     args.repeat))

        print("\n== summary")
        for label, rows in (("31-frame windows", summary), ("3-frame sub-windows", sub)):
            if not rows:
                continue
            for solver in rows[0]["times"]:
                times = [r["times"][solver] for r in rows]
                gaps = [r["gaps"][solver] for r in rows if r["optimal"]]
                gap_text = (f"max gap to optimum {100 * max(gaps):.3f} % on {len(gaps)} solved"
                            if gaps else "no window solved to optimality")
                print(f"  {label:20s} {solver:24s} median {np.median(times) * 1e3:7.1f} ms/window, "
                      f"max {max(times) * 1e3:7.1f} ms; {gap_text}")

        all_windows(full, args.repeat)
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
