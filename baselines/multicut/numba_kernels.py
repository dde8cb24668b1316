"""The numba kernels of :mod:`baselines.multicut.compiled` (imported on first use: numba's
import and the cached-code load cost about half a second, which command-line start-up should not pay):
GAEC in :mod:`.numba_gaec`, Kernighan-Lin in :mod:`.numba_kl`.
"""

from __future__ import annotations

from .numba_gaec import _connected_relabel, _first_occurrence, _gaec, _gaec_labels  # noqa: F401
from .numba_kl import _adjacency, _clear_gains, _cut_mask, _join_pass, _move_pass  # noqa: F401
