"""Solver speed and optimality of the 2D baselines, measured in one run on one core.

Prints, for the 31-frame windows of the benchmark's test split closest to the thesis's size
(~2,090 nodes): the time per window of the numpy GAEC (the reference every ratio is against), numpy
GAEC + Kernighan-Lin and bioimage-cpp GAEC + KLj; the exact cutting-plane ILP's time, bound and
status under a time limit; and each heuristic's gap to the best ILP bound,
``gap = (obj_heuristic - bound) / |bound|`` with obj the thesis ILP's edge term ``sum_e c_e s_e``.
Because the full windows rarely finish, the same is done on 3-frame sub-windows of at most 220
nodes, where the ILP proves optimality within its limit. Then GAEC + KL on every window of the split
against the 0.2 s target, and L-JPA per person box -- branch and bound, and the HiGHS MILP it
replaced, on the same boxes -- against argmax-only, and the full formulation on small boxes.
The dict-contraction GAEC (the bookkeeping before the numpy rows) is timed beside the numpy one.

    python bench/solver_speed.py [--benchmark DIR] [--windows 4] [--ilp-time 60]

Without --benchmark it generates the ``small`` benchmark (seed 0) in a temporary folder.
Targets (issue 7): heuristic <= 0.2 s per window, within 0.5 % of the ILP optimum where it
finishes; L-JPA <= 20 ms per box.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the targets say

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from baselines.bbox_tracking import frame_boxes  # noqa: E402
from baselines.evidence import evidence_path, read_evidence  # noqa: E402
from baselines.ljpa import argmax_pose, associate_box, box_problem, objective, select_in_box, solve_full, solve_reduced  # noqa: E402
from baselines.multicut import (  # noqa: E402
    MulticutProblem, _first_occurrence_ids, _gaec_dict, bioimage_available, gaec, join_cost, kernighan_lin, solve,
)
from baselines.multicut_ilp import solve_ilp  # noqa: E402
from baselines.pairwise import train_from_benchmark  # noqa: E402
from baselines.runner import split_sequences  # noqa: E402
from baselines.stgraph import build_graph, build_window  # noqa: E402


THESIS_NODES = 2090
SUB_WINDOW_NODES = 220


def timed(func, *args, repeat: int = 3, **kwargs):
    """(result, median seconds over ``repeat`` runs)."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = func(*args, **kwargs)
        times.append(time.perf_counter() - start)
    return result, float(np.median(times))


def windows_of(benchmark: Path, split: str, models, frames: int):
    """(name, window) for the first window of each sequence, starting at frame 0."""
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
    return _first_occurrence_ids(roots)


def heuristics(problem: MulticutProblem):
    rows = {}
    labels, t = timed(gaec, problem)
    rows["gaec (numpy)"] = (join_cost(problem, labels), t)
    dict_labels, t = timed(gaec_dict, problem)
    assert np.array_equal(dict_labels, labels), "dict and numpy GAEC disagree"
    rows["gaec (dict contraction)"] = (join_cost(problem, dict_labels), t)
    labels, t = timed(lambda p: kernighan_lin(p, gaec(p)), problem)
    rows["gaec+kl (numpy)"] = (join_cost(problem, labels), t)
    if bioimage_available():
        labels, t = timed(solve, problem, solver="bioimage")
        rows["gaec+klj (bioimage-cpp)"] = (join_cost(problem, labels), t)
    return rows


def report_window(title: str, problem: MulticutProblem, ilp_time: float) -> dict:
    rows = heuristics(problem)
    offset = float(problem.weights.sum())
    ilp = solve_ilp(problem, time_limit=ilp_time)
    bound = ilp.bound - offset
    ref_t = rows["gaec (numpy)"][1]
    print(f"\n{title}: {problem.num_nodes} nodes, {problem.edges.shape[0]} edges")
    status = "optimal" if ilp.optimal else f"not finished in {ilp_time:g} s"
    print(f"  ILP: {status}, {ilp.seconds:.2f} s ({ilp.seconds / ref_t:,.0f}x gaec), bound {bound:.4f}, "
          f"best {ilp.energy - offset:.4f}, {ilp.num_cycle_constraints} cycle rows, {ilp.rounds} rounds")
    gaps = {}
    for name, (obj, t) in rows.items():
        gap = (obj - bound) / abs(bound) if np.isfinite(bound) and bound != 0 else float("nan")
        gaps[name] = gap
        print(f"  {name:24s} {t * 1e3:8.1f} ms  ({t / ref_t:5.2f}x gaec)  objective {obj:.4f}  "
              f"gap to bound {100 * gap:7.3f} %")
    return {"optimal": ilp.optimal, "gaps": gaps, "times": {k: v[1] for k, v in rows.items()}}


def ljpa_boxes(benchmark: Path, split: str, models, limit: int = 300):
    """(xy, joint, score, box) of up to ``limit`` person boxes of the split."""
    out = []
    for name in split_sequences(benchmark, split):
        evidence = read_evidence(evidence_path(benchmark, split, name))
        starts = evidence.candidate_slices()
        for f, boxes in enumerate(frame_boxes(evidence)):
            lo, hi = starts[f], starts[f + 1]
            for b in boxes:
                out.append((evidence.cand_xy[lo:hi], evidence.cand_joint[lo:hi], evidence.cand_score[lo:hi],
                            evidence.box_xyxy[b]))
                if len(out) >= limit:
                    return out
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benchmark", type=Path, default=None)
    parser.add_argument("--split", default="test")
    parser.add_argument("--windows", type=int, default=4, help="largest full windows to report")
    parser.add_argument("--ilp-time", type=float, default=60.0, help="ILP time limit per full window (s)")
    parser.add_argument("--sub-windows", type=int, default=6, help="3-frame sub-windows solved exactly")
    parser.add_argument("--sub-time", type=float, default=120.0, help="ILP time limit per sub-window (s)")
    parser.add_argument("--boxes", type=int, default=300, help="person boxes for L-JPA (first N of the split)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        benchmark = args.benchmark
        if benchmark is None:
            from baselines.synth import generate_benchmark

            benchmark = generate_benchmark("small", 0, Path(tmp) / "small")
            print(f"generated the 'small' benchmark (seed 0) in {benchmark}")
        models = train_from_benchmark(benchmark)

        # Windows closest in size to the thesis's (2,090 nodes); the synthetic crowds make larger ones too.
        full = sorted(windows_of(benchmark, args.split, models, 31),
                      key=lambda w: abs(w[2].problem.num_nodes - THESIS_NODES))
        sizes = sorted(w[2].problem.num_nodes for w in full)
        print(f"== multicut on the {args.windows} 31-frame windows of {args.split} closest to {THESIS_NODES} nodes "
              f"(of {len(full)}, {sizes[0]}-{sizes[-1]} nodes, median {int(np.median(sizes))}; "
              f"bioimage-cpp {'available' if bioimage_available() else 'not installed'})")
        summary = []
        for name, start, window in full[: args.windows]:
            summary.append(report_window(f"{name} frames {start}-{start + 30} "
                                         f"({window.num_spatial} spatial, {window.num_temporal} temporal edges)",
                                         window.problem, args.ilp_time))
        # Every window of the split against the 0.2 s target (GAEC + KL, median of 3 runs each).
        totals = np.array([timed(lambda p: kernighan_lin(p, gaec(p)), w[2].problem)[1] for w in full])
        nodes = np.array([w[2].problem.num_nodes for w in full])
        print(f"\n== gaec+kl (numpy) on all {len(full)} windows: median {np.median(totals) * 1e3:.0f} ms, "
              f"max {totals.max() * 1e3:.0f} ms ({nodes[np.argmax(totals)]} nodes); "
              f"{int((totals <= 0.2).sum())}/{len(full)} within 0.2 s; "
              f"windows over 0.2 s have {', '.join(str(k) for k in sorted(nodes[totals > 0.2])) or 'none'} nodes")
        small = sorted(windows_of(benchmark, args.split, models, 3), key=lambda w: -w[2].problem.num_nodes)
        # Sub-windows of about 200 nodes: the size the exact ILP proves within its time limit.
        small = [w for w in small if w[2].problem.num_nodes <= SUB_WINDOW_NODES]
        print(f"\n== multicut on {args.sub_windows} 3-frame sub-windows of <= {SUB_WINDOW_NODES} nodes "
              f"(exact ILP, {args.sub_time:g} s limit)")
        sub = []
        for name, start, window in small[: args.sub_windows]:
            sub.append(report_window(f"{name} frames {start}-{start + 2}", window.problem, args.sub_time))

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

        boxes = ljpa_boxes(benchmark, args.split, models, limit=args.boxes)
        print(f"\n== L-JPA on {len(boxes)} person boxes of {args.split}")
        start = time.perf_counter()
        for xy, joint, score, box in boxes:
            argmax_pose(xy, joint, score, select_in_box(xy, joint, score, box))
        t_argmax = (time.perf_counter() - start) / max(len(boxes), 1)
        per_box = {"bnb": [], "highs": []}
        sizes, agree_solvers = [], 0
        for xy, joint, score, box in boxes:
            kept = {}
            for solver in ("highs", "bnb"):  # HiGHS: the pre-branch-and-bound solver, same run
                start = time.perf_counter()
                result = associate_box(xy, joint, score, box, models, solver=solver)
                per_box[solver].append(time.perf_counter() - start)
                kept[solver] = result.kept
            sizes.append(result.candidates.size)
            agree_solvers += np.array_equal(kept["bnb"], kept["highs"])
        print(f"  argmax-only (reference)  {t_argmax * 1e3:7.3f} ms/box")
        for solver, label in (("highs", "L-JPA, HiGHS MILP     "), ("bnb", "L-JPA, branch & bound ")):
            t = np.array(per_box[solver])
            print(f"  {label}   median {np.median(t) * 1e3:6.2f} ms/box ({np.median(t) / t_argmax:,.0f}x argmax), "
                  f"p90 {np.percentile(t, 90) * 1e3:.2f} ms, p99 {np.percentile(t, 99) * 1e3:.2f} ms, "
                  f"max {t.max() * 1e3:.2f} ms, {int((t > 0.02).sum())} boxes over 20 ms")
        print(f"  same kept candidates with both solvers on {agree_solvers}/{len(boxes)} boxes; "
              f"candidates per box median {np.median(sizes):.0f}, max {max(sizes)}")
        agree, t_full, t_red = 0, [], []
        checked = 0
        for xy, joint, score, box in boxes:
            sel = select_in_box(xy, joint, score, box)
            if not 3 <= sel.size <= 12 or checked >= 10:
                continue
            checked += 1
            j = joint[sel].astype(np.intp)
            problem = box_problem(xy[sel], j, models.unary_probability(j, score[sel]), box, models)
            v_red, tr = timed(solve_reduced, problem, repeat=1)
            (v_full, _), tf = timed(solve_full, problem, repeat=1)
            agree += abs(objective(problem, v_red) - objective(problem, v_full)) < 1e-7
            t_red.append(tr)
            t_full.append(tf)
        if checked:
            print(f"  full formulation on {checked} boxes with 3-12 candidates: optima agree on {agree}/{checked}; "
                  f"median {np.median(t_full) * 1e3:.1f} ms vs reduced {np.median(t_red) * 1e3:.1f} ms "
                  f"({np.median(t_full) / np.median(t_red):.1f}x)")


if __name__ == "__main__":
    main()
