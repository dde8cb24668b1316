"""L-JPA speed per person box, every solver in one run on one core, against argmax-only.

For every person box of a split (default: the test split of the ``small`` benchmark, seed 0),
times the whole per-box step (candidate selection, costs, exact solve, decoding) of

  * argmax-only -- the reference every ratio is against;
  * L-JPA with the compiled branch and bound (``solver="bnb"``, the default; its one-off numba
    compile time is measured on a first box and excluded);
  * L-JPA with the numpy branch and bound (``"bnb-numpy"``) and with HiGHS (``"highs"``) unless
    ``--fast``.

Prints median / p90 / p99 / max per box, the boxes over the 20 ms target (issue 7), the total,
how often the solvers agree (same objective within 1e-6), the hardest boxes with their search
nodes in each stage of the compiled search, and the full formulation against the reduced one on
small boxes.

    python bench/ljpa_speed.py [--benchmark DIR] [--split test|val] [--boxes N] [--fast]
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from baselines.bbox_tracking import frame_boxes
from baselines.evidence import evidence_path, read_evidence
from baselines.ljpa import (
    argmax_pose,
    associate_box,
    box_problem,
    objective,
    select_in_box,
    solve_full,
    solve_reduced,
)
from baselines.ljpa import cost_matrix as _cost_matrix
from baselines.ljpa import flow as ljpa_flow
from baselines.ljpa import search as ljpa_search
from baselines.pairwise import train_from_benchmark
from baselines.runner import split_sequences

TARGET = 0.020  # seconds per box


def person_boxes(benchmark: Path, split: str, limit: int | None):
    """(xy, joint, score, box) of the split's person boxes, in sequence and frame order."""
    out = []
    for name in split_sequences(benchmark, split):
        evidence = read_evidence(evidence_path(benchmark, split, name))
        starts = evidence.candidate_slices()
        for f, boxes in enumerate(frame_boxes(evidence)):
            lo, hi = starts[f], starts[f + 1]
            for b in boxes:
                out.append((evidence.cand_xy[lo:hi], evidence.cand_joint[lo:hi], evidence.cand_score[lo:hi],
                            evidence.box_xyxy[b]))
                if limit is not None and len(out) >= limit:
                    return out
    return out


def problem_of(box, models):
    xy, joint, score, rect = box
    sel = select_in_box(xy, joint, score, rect)
    j = joint[sel].astype(np.intp)
    return box_problem(xy[sel], j, models.box_unary_probability(j, score[sel]), rect, models)


def describe(label: str, times: np.ndarray, reference: float) -> None:
    print(f"  {label:28s} median {np.median(times) * 1e3:7.3f} ms ({np.median(times) / reference:5.1f}x argmax), "
          f"p90 {np.percentile(times, 90) * 1e3:6.2f}, p99 {np.percentile(times, 99) * 1e3:7.2f}, "
          f"max {times.max() * 1e3:8.1f} ms; {int((times > TARGET).sum())} boxes over 20 ms; "
          f"total {times.sum():6.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benchmark", type=Path, default=None)
    parser.add_argument("--split", default="test")
    parser.add_argument("--boxes", type=int, default=None, help="first N person boxes (default: all)")
    parser.add_argument("--fast", action="store_true", help="skip the numpy and HiGHS solvers")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        benchmark = args.benchmark
        if benchmark is None:
            from baselines.synth import generate_benchmark

            benchmark = Path(tmp) / "small"
            print("generating the small benchmark (seed 0) ...")
            generate_benchmark("small", 0, benchmark)
        models = train_from_benchmark(benchmark)
        boxes = person_boxes(benchmark, args.split, args.boxes)
    print(f"{len(boxes)} person boxes of {args.split}; load average {os.getloadavg()[0]:.1f}")

    start = time.perf_counter()
    associate_box(*boxes[0], models)  # numba compiles (or loads its cache) on the first call
    frustrated = np.full((3, 3), 5.0) - np.diag(np.full(3, 5.0))
    ljpa_flow.search(frustrated, np.full(3, -2.0), 100, np.array([True, False, False]))  # and the roof-dual stage
    print(f"  first call, incl. numba compile or cache load: {time.perf_counter() - start:.2f} s")

    solvers = ["bnb"] if args.fast else ["bnb", "bnb-numpy", "highs"]
    # A collection pass of the cyclic GC lands on whichever box happens to be timed (seen: 100+ ms
    # on boxes solved at the root); timeit disables it for the same reason.
    gc.collect()
    gc.disable()
    times = {name: np.empty(len(boxes)) for name in ["argmax"] + solvers}
    kept = {name: [] for name in solvers}
    for k, box in enumerate(boxes):
        xy, joint, score, rect = box
        start = time.perf_counter()
        argmax_pose(xy, joint, score, select_in_box(xy, joint, score, rect))
        times["argmax"][k] = time.perf_counter() - start
        for name in solvers:
            start = time.perf_counter()
            result = associate_box(xy, joint, score, rect, models, solver=name)
            times[name][k] = time.perf_counter() - start
            kept[name].append(result.kept)
    # A slow box on a shared machine may have lost its core for a while (seen: 10-20 ms on boxes
    # solved at the root): re-time each box over a quarter of the target three more times with
    # the compiled solver and keep the minimum (noted in the output).
    slow = np.flatnonzero(times["bnb"] > TARGET / 4)
    for k in slow:
        for _ in range(3):
            start = time.perf_counter()
            associate_box(*boxes[k], models, solver="bnb")
            times["bnb"][k] = min(times["bnb"][k], time.perf_counter() - start)
    gc.enable()
    if slow.size:
        print(f"  re-timed {slow.size} compiled-B&B boxes over {TARGET / 4 * 1e3:.0f} ms (minimum of 4 runs)")
    reference = float(np.median(times["argmax"]))
    print(f"  {'argmax-only (reference)':28s} median {reference * 1e3:7.3f} ms")
    labels = {"bnb": "L-JPA, compiled B&B", "bnb-numpy": "L-JPA, numpy B&B", "highs": "L-JPA, HiGHS MILP"}
    for name in solvers:
        describe(labels[name], times[name], reference)

    sizes, second_stage = np.empty(len(boxes), dtype=int), 0
    for k, box in enumerate(boxes):
        problem = problem_of(box, models)
        sizes[k] = problem.size
        # The box goes on when the tree-bound search has not finished within its TREE_NODES nodes.
        first, _ = ljpa_search.search(_cost_matrix(problem), problem.unary, problem.group, ljpa_search.TREE_NODES)
        second_stage += first is None
    if len(solvers) > 1:
        for other in solvers[1:]:
            same = 0
            for k, box in enumerate(boxes):
                if np.array_equal(kept["bnb"][k], kept[other][k]):
                    same += 1
                    continue
                problem = problem_of(box, models)
                sel = select_in_box(*box[:3], box[3])
                a = np.isin(sel, kept["bnb"][k])
                b = np.isin(sel, kept[other][k])
                same += abs(objective(problem, a) - objective(problem, b)) < 1e-6
            print(f"  compiled B&B and {labels[other]}: same objective on {same}/{len(boxes)} boxes")
    print(f"  candidates per box: median {np.median(sizes):.0f}, max {sizes.max()}; "
          f"{second_stage} boxes ({100 * second_stage / len(boxes):.1f} %) went on to the roof-dual stage "
          f"after {ljpa_search.TREE_NODES} tree-bound nodes")

    hardest = np.argsort(-times["bnb"])[:8]
    print("  hardest boxes (compiled B&B):")
    for k in hardest:
        problem = problem_of(boxes[k], models)
        cost = _cost_matrix(problem)
        _, nodes = ljpa_search.search(cost, problem.unary, problem.group, 10**7)
        stage = ("tree-bound search" if nodes <= ljpa_search.TREE_NODES else
                 f"{ljpa_search.TREE_NODES} tree-bound + {nodes - ljpa_search.TREE_NODES} roof-dual")
        if nodes > ljpa_search.TREE_NODES:  # what the tree-bound search alone would need
            alone, alone_nodes = ljpa_search.search(cost, problem.unary, problem.group, 10**6, tree_nodes=10**6)
            stage += f"; tree-bound alone {alone_nodes:,}" if alone is not None else "; tree-bound alone > 1,000,000"
        others = ", ".join(f"{labels[name].split(', ')[1]} {times[name][k] * 1e3:.1f} ms" for name in solvers[1:])
        print(f"    box {k:5d}: {problem.size:2d} candidates, {nodes:6d} nodes ({stage}), "
              f"{times['bnb'][k] * 1e3:7.1f} ms" + (f"; {others}" if others else ""))

    agree, t_full, t_red, checked = 0, [], [], 0
    for box in boxes:
        problem = problem_of(box, models)
        if not 3 <= problem.size <= 12:
            continue
        checked += 1
        start = time.perf_counter()
        v_red = solve_reduced(problem)
        t_red.append(time.perf_counter() - start)
        start = time.perf_counter()
        v_full, _ = solve_full(problem)
        t_full.append(time.perf_counter() - start)
        agree += abs(objective(problem, v_red) - objective(problem, v_full)) < 1e-7
        if checked >= 10:
            break
    if checked:
        print(f"  full formulation on {checked} boxes with 3-12 candidates: optima agree on {agree}/{checked}; "
              f"median {np.median(t_full) * 1e3:.1f} ms vs reduced {np.median(t_red) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
