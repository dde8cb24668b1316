"""The one numba set-up of the compiled baselines (numba is a declared, hard dependency).

    fast = jit(slow)                    # numba.njit(cache=True)(slow)
    helper = jit(inline="always")(f)    # options pass through to numba.njit

Compiled functions are cached on disk next to their module (numba's ``cache=True``), so a
process compiles a kernel only the first time its source changes.
"""

from __future__ import annotations

from numba import njit


def jit(function=None, **options):
    """``numba.njit(cache=True, **options)``, as a decorator or applied to ``function``."""
    if function is None:
        return lambda f: njit(cache=True, **options)(f)
    return njit(cache=True, **options)(function)
