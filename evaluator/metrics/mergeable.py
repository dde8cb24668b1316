"""What every per-sequence statistics type provides, so that ``evaluator.stats`` can merge and
serialise any of them without knowing it: one new metric is one module plus one field.

    to_arrays()         -> dict of named numpy arrays (what goes over the wire)
    from_arrays(arrays) -> the statistics back (classmethod)
    merge(items)        -> the statistics of several sequences together (classmethod)

``Additive`` implements them for frozen dataclasses whose array fields add over sequences.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any, cast

import numpy as np


class Additive:
    """Mixin for dataclasses of arrays that merge by element-wise addition over sequences."""

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {f.name: np.asarray(getattr(self, f.name)) for f in fields(cast(Any, self))}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]):
        return cls(**{f.name: arrays[f.name] for f in fields(cast(Any, cls))})

    @classmethod
    def merge(cls, items: Sequence):
        if not items:
            raise ValueError(f"{cls.__name__}.merge needs at least one item")
        # np.sum over the stacked items adds them in sequence order, one after the other.
        return cls(**{f.name: np.sum([getattr(item, f.name) for item in items], axis=0) for f in fields(cast(Any, cls))})
