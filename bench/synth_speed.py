"""Synthetic benchmark generation speed, as a ratio to re-serialising the same output.

    python bench/synth_speed.py [--size val] [--seed 0] [--out DIR]

Measures, in the same run and on one core (BLAS threads pinned to 1):
  generate   CPU time of ``generate_benchmark(size, seed, out)``: scenes, occlusion, GT,
             evidence, and writing every file
  reference  CPU time of writing the same GT and evidence again from memory (the
             serialisation alone: ``write_sequence`` and ``write_evidence``)
and prints generate / reference, the share of each stage, and generate against the 60 s budget
of issue 3 for the ``val`` size.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from baselines.evidence import evidence_path, write_evidence  # noqa: E402
from baselines.synth import benchmark as bm  # noqa: E402
from baselines.synth.detector import simulate_evidence  # noqa: E402
from baselines.synth.groundtruth import ground_truth, image_ids  # noqa: E402
from baselines.synth.labeling import labeled_frames  # noqa: E402
from baselines.synth.scene import sample_scene  # noqa: E402
from evaluator.formats import write_sequence  # noqa: E402

BUDGET_S = 60.0


def cpu() -> float:
    return time.process_time()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="val", choices=sorted(bm.SIZES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="benchmark folder (default: a temporary one)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "bench"
        t0, w0 = cpu(), time.perf_counter()
        bm.generate_benchmark(args.size, args.seed, out)
        generate, wall = cpu() - t0, time.perf_counter() - w0

        # Stage shares and the reference (serialisation of the same output) in one pass.
        stages = {"scene + occlusion": 0.0, "labeling + GT": 0.0, "evidence": 0.0}
        reference = 0.0
        again = Path(tmp) / "again"
        for split, index, vid in bm.split_plan(args.size):
            rng = bm.np.random.default_rng(bm.sequence_seed(args.seed, args.size, split, index))
            t = cpu()
            scene = sample_scene(rng, bm.SIZES[args.size].spec)
            stages["scene + occlusion"] += cpu() - t
            t = cpu()
            gt = ground_truth(scene, labeled_frames(scene.num_frames, split, rng), vid, split)
            stages["labeling + GT"] += cpu() - t
            t = cpu()
            evidence = simulate_evidence(scene, gt.name, image_ids(vid, scene.num_frames), rng)
            stages["evidence"] += cpu() - t
            (again / split / "gt").mkdir(parents=True, exist_ok=True)
            t = cpu()
            write_sequence(gt, again / split / "gt" / f"{gt.name}.json")
            write_evidence(evidence, evidence_path(again, split, gt.name))
            reference += cpu() - t
        size_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6

    counts = bm.SIZES[args.size].counts
    print(f"size {args.size} ({', '.join(f'{k} {v}' for k, v in counts.items())} sequences), {size_mb:.0f} MB written")
    print(f"generate   {generate:7.2f} s CPU ({wall:.2f} s wall)")
    print(f"reference  {reference:7.2f} s CPU (writing the same GT and evidence)")
    print(f"ratio generate / reference: {generate / reference:.2f}")
    total = sum(stages.values()) + reference
    print("stages: " + ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in stages.items()) + f", writing {100 * reference / total:.0f}%")
    if args.size == "val":
        print(f"ratio generate / {BUDGET_S:.0f} s budget: {generate / BUDGET_S:.2f}")


if __name__ == "__main__":
    main()
