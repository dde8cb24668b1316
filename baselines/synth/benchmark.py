"""The synthetic benchmark: sizes, per-sequence generation and the folder layout on disk.

Layout written by :func:`generate_benchmark`::

    DIR/benchmark.json                       {"size", "seed", "generator_version", "splits"}
    DIR/{train,val,test}/gt/<seq>.json       PoseTrack 2018 GT (evaluator.formats.write_sequence)
    DIR/{train,val,test}/evidence/<seq>.npz  detector evidence (baselines.evidence)

Every sequence draws from its own generator seeded by ``(seed, size, split, index)``, so the same
seed gives the same bytes and a sequence does not change when other splits grow.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import orjson

from evaluator.formats import write_sequence
from evaluator.model import Sequence

from ..evidence import EXTENSION, Evidence, evidence_path, write_evidence
from .detector import simulate_evidence
from .groundtruth import ground_truth, image_ids, sequence_name
from .labeling import labeled_frames
from .scene import Scene, SceneSpec, sample_scene

GENERATOR_VERSION = "1"
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class BenchmarkSize:
    counts: dict[str, int]  # sequences per split
    spec: SceneSpec


SIZES: dict[str, BenchmarkSize] = {
    # Tests and CI: a second or two.
    "tiny": BenchmarkSize({"train": 2, "val": 3, "test": 3}, SceneSpec(frames=(20, 40), people=(2, 5))),
    # The server demo.
    "small": BenchmarkSize({"train": 8, "val": 8, "test": 8}, SceneSpec(frames=(40, 100), people=(2, 10))),
    # PoseTrack-val scale: 170 val sequences of 80-150 frames (20-38 labeled), 2-16 people.
    "val": BenchmarkSize({"train": 30, "val": 170, "test": 30}, SceneSpec(frames=(80, 150), people=(2, 16))),
}


@dataclass(frozen=True, eq=False)
class SyntheticSequence:
    scene: Scene
    gt: Sequence
    evidence: Evidence


def sequence_seed(seed: int, size: str, split: str, index: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), list(SIZES).index(size), SPLITS.index(split), int(index)])


def generate_sequence(size: str, seed: int, split: str, index: int, vid: int) -> SyntheticSequence:
    """Scene, GT and evidence of one sequence (``index`` within its split, ``vid`` its video id)."""
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; expected one of {sorted(SIZES)}")
    rng = np.random.default_rng(sequence_seed(seed, size, split, index))
    scene = sample_scene(rng, SIZES[size].spec)
    labeled = labeled_frames(scene.num_frames, split, rng)
    gt = ground_truth(scene, labeled, vid, split)
    evidence = simulate_evidence(scene, gt.name, image_ids(vid, scene.num_frames), rng)
    return SyntheticSequence(scene, gt, evidence)


def split_plan(size: str) -> list[tuple[str, int, int]]:
    """(split, index, vid) of every sequence; video ids run over train, val, test from 1."""
    plan = []
    vid = 1
    for split in SPLITS:
        for index in range(SIZES[size].counts[split]):
            plan.append((split, index, vid))
            vid += 1
    return plan


def generate_benchmark(size: str, seed: int, out_dir: Path, *, progress=None) -> Path:
    """Write the whole benchmark under ``out_dir`` and return it.

    GT and evidence files of other sequences already in ``out_dir`` (an earlier run of another
    size) are removed, so the folders hold exactly the sequences of ``benchmark.json``.
    """
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; expected one of {sorted(SIZES)}")
    out_dir = Path(out_dir)
    plan = split_plan(size)
    names: dict[str, list[str]] = {split: [] for split in SPLITS}
    planned = {(split, sequence_name(vid, split)) for split, _, vid in plan}
    for split in SPLITS:
        for folder, suffix in (("gt", ".json"), ("evidence", EXTENSION)):
            (out_dir / split / folder).mkdir(parents=True, exist_ok=True)
            # A previous run of another size or seed must not leave sequences behind.
            for stale in (out_dir / split / folder).glob(f"*{suffix}"):
                if (split, stale.name.removesuffix(suffix)) not in planned:
                    stale.unlink()
    items = progress(plan) if progress is not None else plan
    for split, index, vid in items:
        synthetic = generate_sequence(size, seed, split, index, vid)
        name = synthetic.gt.name
        write_sequence(synthetic.gt, out_dir / split / "gt" / f"{name}.json")
        write_evidence(synthetic.evidence, evidence_path(out_dir, split, name))
        names[split].append(name)
    meta = {"size": size, "seed": int(seed), "generator_version": GENERATOR_VERSION, "splits": names}
    (out_dir / "benchmark.json").write_bytes(orjson.dumps(meta, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS) + b"\n")
    return out_dir


__all__ = ["GENERATOR_VERSION", "SIZES", "SPLITS", "generate_benchmark", "generate_sequence", "sequence_name"]
