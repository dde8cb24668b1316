"""exp, log, log1p, arctan2 and power with the same bits on every x86-64 CPU.

numpy chooses its float64 loops for these functions by the CPU it runs on: with AVX-512 it uses
SVML-derived kernels whose last bit differs from the C library's on some of the inputs, without
AVX-512 it calls the C library (``python bench/fpmath_cpu.py`` prints how often they differ on
the machine it runs on, and what these functions cost against numpy's). The synthetic benchmark
and the baselines must be the same files on every machine, so they call these instead: the C
library's function (glibc's libm, what :mod:`math` calls) on each element, compiled with numba.
``tests/test_fpmath.py`` checks the bits against :mod:`math` and keeps numpy's versions out of
``baselines/``.
"""

from __future__ import annotations

import math

from numba import vectorize


def _elementwise(*signatures):
    return vectorize(list(signatures), cache=True)


@_elementwise("float64(float64)")
def exp(x):
    return math.exp(x)


@_elementwise("float64(float64)")
def log(x):
    return math.log(x) if x > 0.0 else (-math.inf if x == 0.0 else math.nan)


@_elementwise("float64(float64)")
def log1p(x):
    return math.log1p(x) if x > -1.0 else (-math.inf if x == -1.0 else math.nan)


@_elementwise("float64(float64, float64)")
def arctan2(y, x):
    return math.atan2(y, x)


@_elementwise("float64(float64, float64)")
def power(x, y):
    return math.pow(x, y) if x >= 0.0 or y == math.floor(y) else math.nan


@_elementwise("float64(float64)")
def wrapped_angle(angle):
    """``angle`` wrapped into [-pi, pi]: ``np.angle(np.exp(1j * angle))`` (the C library's complex
    exp is cos + i sin, its angle atan2) without numpy's CPU-chosen arctan2 loop."""
    return math.atan2(math.sin(angle), math.cos(angle))
