"""Size and read time of chord chunk statistics (``SequenceStats.to_bytes`` / ``from_bytes``):
the grouped, deflated layout against one npz member per array and sequence (the layout before,
which ``from_bytes`` still reads), on 1,700 small sequences (6 frames, 3 labeled) made in memory
by ``bench/eval_speed.py``'s generator.

    python bench/stats_bytes.py [--sequences 1700] [--chunk 64]
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def per_array_layout(stats) -> bytes:
    """The earlier layout: every record's arrays as ``i/field.array`` members, uncompressed."""
    from evaluator import __version__
    from evaluator.stats import _record_arrays

    arrays = {f"{i}/{key}": value for i, rec in enumerate(stats.records) for key, value in _record_arrays(rec).items()}
    meta = {"protocol": stats.protocol, "tasks": list(stats.tasks), "names": list(stats.names), "version": __version__,
            "threshold": stats.threshold}
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def main() -> None:
    from eval_speed import make_sequence

    from evaluator.evaluate import batch_stats
    from evaluator.stats import SequenceStats

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sequences", type=int, default=1700)
    parser.add_argument("--chunk", type=int, default=64)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    gt, pred = {}, {}
    for vid in range(1, args.sequences + 1):
        people = int(rng.integers(2, 5))
        state = (rng.uniform(100, 1100, (people, 2)), rng.normal(0, 2, (people, 2)), rng.uniform(0.6, 1.6, people))
        gt[f"{vid:06d}"] = make_sequence(rng, vid, 6, 3, False, people, state)
        pred[f"{vid:06d}"] = make_sequence(rng, vid, 6, 3, True, people, state)
    names = sorted(gt)
    chunks = [batch_stats([(gt[n], pred.get(n)) for n in names[i:i + args.chunk]], protocol="posetrack",
                          tasks=("pose-tracking",)) for i in range(0, len(names), args.chunk)]
    for label, write in (("one member per array (before)", per_array_layout), ("grouped + deflated (now)", None)):
        started = time.process_time()
        blobs = [write(c) if write else c.to_bytes() for c in chunks]
        written = time.process_time() - started
        started = time.process_time()
        back = [SequenceStats.from_bytes(b) for b in blobs]
        read = time.process_time() - started
        assert [s.names for s in back] == [c.names for c in chunks]
        print(f"{label:32s} {len(chunks)} chunks of {args.chunk}: {sum(map(len, blobs)) / 1e6:6.1f} MB, "
              f"written in {written:.2f} s, read in {read:.2f} s CPU")


if __name__ == "__main__":
    main()
