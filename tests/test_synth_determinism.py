"""Same seed, same bytes; different seeds, different data (GT and evidence)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from baselines.synth import generate_benchmark


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def seed7_twice(tmp_path_factory):
    a = generate_benchmark("tiny", 7, tmp_path_factory.mktemp("a"))
    b = generate_benchmark("tiny", 7, tmp_path_factory.mktemp("b"))
    return _digests(a), _digests(b)


def test_same_seed_writes_identical_bytes(seed7_twice):
    first, second = seed7_twice
    assert len(first) == 1 + 2 * (2 + 3 + 3)  # benchmark.json + GT and evidence of 8 sequences
    assert first == second


def test_different_seed_changes_every_gt_and_evidence_file(seed7_twice, tmp_path):
    first, _ = seed7_twice
    other = _digests(generate_benchmark("tiny", 8, tmp_path))
    assert sorted(other) == sorted(first)  # same layout and names
    changed = [name for name in first if name != "benchmark.json" and first[name] != other[name]]
    assert len(changed) == 16


def test_sequence_does_not_depend_on_other_sizes_or_splits():
    from baselines.synth import generate_sequence

    a = generate_sequence("tiny", 3, "val", 1, vid=4)
    b = generate_sequence("tiny", 3, "val", 1, vid=4)
    c = generate_sequence("tiny", 3, "test", 1, vid=4)
    assert (a.gt.keypoints.tobytes(), a.evidence.cand_xy.tobytes()) == (b.gt.keypoints.tobytes(), b.evidence.cand_xy.tobytes())
    assert a.evidence.cand_xy.tobytes() != c.evidence.cand_xy.tobytes()
