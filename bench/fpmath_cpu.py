"""How often numpy's float64 loops and the C library disagree on this CPU, and what the
CPU-independent replacements (``baselines/fpmath.py``) cost.

    python bench/fpmath_cpu.py [--size 1000000]

For each function: the share of inputs whose numpy result differs in any bit from the C
library's (``baselines.fpmath``, equal to :mod:`math` element by element), and the time of the
fpmath call as a ratio to numpy's in the same run. With AVX-512 numpy takes SVML-derived loops
and the share is above zero; without it numpy calls the C library and the share is 0.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from baselines import fpmath


def _best(function, inputs, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function(*inputs)
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1_000_000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    x = rng.uniform(-20, 20, args.size)
    positive = rng.uniform(1e-6, 5, args.size)
    probability = rng.uniform(1e-6, 1 - 1e-6, args.size)
    cases = [
        ("exp", np.exp, fpmath.exp, (x,)),
        ("log", np.log, fpmath.log, (positive,)),
        ("log1p", np.log1p, fpmath.log1p, (-probability,)),
        ("arctan2", np.arctan2, fpmath.arctan2, (x, positive - 2.5)),
        ("power", np.power, fpmath.power, (positive, np.full(args.size, 1.7))),
        ("angle", lambda a: np.angle(np.exp(1j * a)), fpmath.wrapped_angle, (x,)),
    ]
    from numpy._core._multiarray_umath import __cpu_features__  # what numpy's dispatch found on this CPU

    avx512 = "yes" if __cpu_features__.get("AVX512F") else "no"
    print(f"numpy {np.__version__}; AVX-512 on this CPU: {avx512}")
    print(f"{'function':10s} {'numpy != libm':>14s} {'fpmath time / numpy':>20s}")
    for name, numpy_function, replacement, inputs in cases:
        differ = float(np.mean(numpy_function(*inputs) != replacement(*inputs)))
        ratio = _best(replacement, inputs) / _best(numpy_function, inputs)
        print(f"{name:10s} {differ:13.2%} {ratio:19.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
