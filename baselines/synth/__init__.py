"""Deterministic synthetic PoseTrack benchmark: scenes, ground truth and detector evidence.

``generate_benchmark(size, seed, out_dir)`` writes ``out_dir/{train,val,test}/{gt,evidence}`` and
``out_dir/benchmark.json``; see ``docs/benchmark.md``.
"""

from __future__ import annotations

from .benchmark import GENERATOR_VERSION, SIZES, SPLITS, generate_benchmark, generate_sequence

__all__ = ["GENERATOR_VERSION", "SIZES", "SPLITS", "generate_benchmark", "generate_sequence"]
