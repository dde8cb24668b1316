"""Cost of the PoseTrack21 kit's keypoint HOTA at PoseTrack-val scale, as ratios measured in one run.

    python bench/pt21_speed.py [--cache DIR] [--sequences 170]

Uses ``bench/eval_speed.py``'s data (170 sequences of 100 frames, 30 labeled, 5-10 people, noisy
tracked predictions on every frame), read once; then, in the same run, CPU time of
  basic      ``batch_stats(extended=False)`` of every sequence (mAP + CLEAR MOT), the reference
  kit_hota   the kit's HOTA alone (``kit_frames`` + ``pt21_hota_stats``) of every sequence
  full       ``batch_stats()`` with the extended metrics (project HOTA, IDF1, OKS-AP, ...)
and prints kit_hota and full as ratios to basic.
"""

from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from eval_speed import cpu, generate  # noqa: E402

from evaluator.evaluate import batch_stats  # noqa: E402
from evaluator.formats import load_collection  # noqa: E402
from evaluator.metrics.hota_pt21 import pt21_hota_stats  # noqa: E402
from evaluator.prepare_pt21 import kit_frames  # noqa: E402


def timed(func) -> float:
    gc.collect()
    start = cpu()
    func()
    return cpu() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=Path("/tmp/posetrack-bench-speed"))
    parser.add_argument("--sequences", type=int, default=170)
    args = parser.parse_args()
    gt_dir, pred_dir = generate(args.cache, args.sequences)
    gt, _ = load_collection(gt_dir, "gt")
    pred, _ = load_collection(pred_dir, "pred")
    pairs = [(gt[n], pred.get(n)) for n in sorted(gt)]
    basic = timed(lambda: batch_stats(pairs, extended=False))
    kit = timed(lambda: [pt21_hota_stats(kit_frames(g, p)) for g, p in pairs])
    full = timed(lambda: batch_stats(pairs))
    print(f"{len(pairs)} sequences: basic {basic:.2f} s CPU (reference)")
    print(f"kit_hota  {kit:.2f} s  = {kit / basic:.2f} x basic")
    print(f"full      {full:.2f} s  = {full / basic:.2f} x basic")


if __name__ == "__main__":
    main()
