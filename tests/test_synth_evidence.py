"""Detector evidence: file format, and realism (misses, duplicates, L/R confusions, clutter, cues)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.evidence import Evidence, evidence_path, quantise_cue, read_evidence, write_evidence
from baselines.synth import generate_benchmark, generate_sequence
from evaluator.errors import InvalidInput
from evaluator.joints import MIRROR


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return generate_benchmark("tiny", 2, tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def train_sequences():
    return [generate_sequence("small", 5, "train", i, vid=1 + i) for i in range(3)]


def _match(seq, gt, radius=0.5):
    """Per candidate: (GT person, joint distance / head size) to the nearest same-frame GT joint of its type."""
    ev = seq
    hs = 0.6 * np.hypot(gt.head_boxes[:, 2] - gt.head_boxes[:, 0], gt.head_boxes[:, 3] - gt.head_boxes[:, 1])
    offsets = gt.frame_slices()
    person = np.full(ev.cand_frame.size, -1)
    dist = np.full(ev.cand_frame.size, np.inf)
    for c in range(ev.cand_frame.size):
        f, j = ev.cand_frame[c], ev.cand_joint[c]
        lo, hi = offsets[f], offsets[f + 1]
        if lo == hi:
            continue
        d = np.linalg.norm(gt.keypoints[lo:hi, j] - ev.cand_xy[c], axis=-1) / hs[lo:hi]
        d = np.where(np.isnan(d), np.inf, d)
        k = int(np.argmin(d))
        if d[k] <= radius:
            person[c], dist[c] = lo + k, d[k]
    return person, dist


def test_evidence_files_read_back_exactly_what_was_generated(tmp_path):
    ev = generate_sequence("tiny", 1, "val", 0, vid=3).evidence
    path = tmp_path / "x.npz"
    write_evidence(ev, path)
    back = read_evidence(path)
    assert back.sequence == ev.sequence and back.image_size == ev.image_size
    for field in dataclasses.fields(Evidence):
        value = getattr(ev, field.name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(back, field.name), value)
            assert getattr(back, field.name).dtype == value.dtype


def test_evidence_image_ids_equal_the_gt_file_ids(tiny):
    from evaluator.formats import load_collection

    gt, _ = load_collection(tiny / "test" / "gt", role="gt")
    for name, seq in gt.items():
        ev = read_evidence(evidence_path(tiny, "test", name))
        assert ev.sequence == name
        np.testing.assert_array_equal(ev.image_ids, seq.image_ids)
        assert np.all(np.diff(ev.cand_frame) >= 0) and np.all(np.diff(ev.box_frame) >= 0)


def test_corrupt_evidence_is_rejected_naming_file_and_field(tmp_path):
    ev = generate_sequence("tiny", 1, "val", 0, vid=3).evidence
    joints = ev.cand_joint.copy()
    joints[ev.corr_b[0]] = (joints[ev.corr_a[0]] + 1) % 15
    bad = dataclasses.replace(ev, cand_joint=joints, cand_score=np.where(np.arange(ev.cand_score.size) == 0, 1.5, ev.cand_score))
    path = tmp_path / "bad.npz"
    write_evidence(bad, path)
    with pytest.raises(InvalidInput) as info:
        read_evidence(path)
    messages = [str(p) for p in info.value.problems]
    assert any(str(path) in m and "cand_score" in m and "(0, 1]" in m for m in messages)
    assert any("corr_step" in m and "same joint type" in m for m in messages)


def test_not_an_evidence_file_is_rejected(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(InvalidInput, match=r"junk\.npz"):
        read_evidence(path)


def test_candidates_include_misses_duplicates_mirror_types_and_clutter(train_sequences):
    missed = duplicated = mirrored = clutter = joints = 0
    for s in train_sequences:
        gt, ev = s.gt, s.evidence
        labeled = gt.is_labeled[ev.cand_frame]
        person, _ = _match(ev, gt)
        # Candidates typed as the mirrored joint that sit on a GT joint of the other side.
        mirror_ev = dataclasses.replace(ev, cand_joint=MIRROR[ev.cand_joint].astype(np.int8))
        mirror_person, _ = _match(mirror_ev, gt, radius=0.3)
        limb = MIRROR[ev.cand_joint] != ev.cand_joint
        annotated = ~np.isnan(gt.keypoints[..., 0])
        hits = np.zeros_like(annotated, dtype=np.int64)
        np.add.at(hits, (person[person >= 0], ev.cand_joint[person >= 0]), 1)
        joints += int(annotated.sum())
        missed += int((annotated & (hits == 0)).sum())
        duplicated += int((hits >= 2).sum())
        mirrored += int((labeled & limb & (person < 0) & (mirror_person >= 0)).sum())
        clutter += int((labeled & (person < 0) & (mirror_person < 0)).sum())
    assert 0.05 < missed / joints < 0.5
    assert duplicated / joints > 0.05
    assert mirrored / joints > 0.02
    assert clutter / joints > 0.05


def test_correct_candidates_score_higher_than_clutter(train_sequences):
    correct, wrong = [], []
    for s in train_sequences:
        person, _ = _match(s.evidence, s.gt)
        labeled = s.gt.is_labeled[s.evidence.cand_frame]
        correct.append(s.evidence.cand_score[labeled & (person >= 0)])
        wrong.append(s.evidence.cand_score[labeled & (person < 0)])
    assert np.mean(np.concatenate(correct)) > np.mean(np.concatenate(wrong)) + 0.2


def test_person_boxes_have_misses_and_false_positives(train_sequences):
    hit_people = people = unmatched_boxes = boxes = 0
    for s in train_sequences:
        gt, ev = s.gt, s.evidence
        lab = gt.is_labeled[ev.box_frame]
        for f in np.flatnonzero(gt.is_labeled):
            g = gt.boxes[gt.person_frame == f]
            b = ev.box_xyxy[ev.box_frame == f]
            people += len(g)
            boxes += len(b)
            if not len(g) or not len(b):
                unmatched_boxes += len(b)
                continue
            lo = np.maximum(g[:, None, :2], b[None, :, :2])
            hi = np.minimum(g[:, None, 2:], b[None, :, 2:])
            inter = np.clip(hi - lo, 0, None).prod(-1)
            cover = inter / np.prod(g[:, 2:] - g[:, :2] + 1e-9, axis=-1)[:, None]
            hit_people += int((cover.max(1) > 0.7).sum())
            unmatched_boxes += int((cover.max(0) < 0.3).sum())
        assert lab.any()
    assert 0.6 < hit_people / people < 0.99
    assert unmatched_boxes / boxes > 0.03


def test_correspondence_cue_is_higher_within_a_track_but_overlaps_with_other_people(train_sequences):
    same, other = [], []
    for s in train_sequences:
        gt, ev = s.gt, s.evidence
        person, _ = _match(ev, gt)
        a, b, v = ev.corr_a, ev.corr_b, ev.corr_value
        both = (person[a] >= 0) & (person[b] >= 0)
        same_track = gt.track_ids[person[a]] == gt.track_ids[person[b]]
        same.append(v[both & same_track])
        other.append(v[both & ~same_track])
        assert np.all(ev.cand_joint[a] == ev.cand_joint[b])
        gap = ev.cand_frame[b] - ev.cand_frame[a]
        assert gap.min() == 1 and gap.max() == 3
    same, other = np.concatenate(same), np.concatenate(other)
    assert np.mean(same) > 0.3 and np.mean(other) < 0.2
    assert other.size > 0.02 * same.size and np.max(other) > 0.3  # association is not trivial


def _hand_built(n_first_frame: int) -> Evidence:
    """Candidates of joint 0: n in frame 0 and 2 in frame 1; correspondences from the first ones."""
    C = n_first_frame + 2
    frames = np.r_[np.zeros(n_first_frame, np.intp), [1, 1]]
    return Evidence(
        sequence="000001_synth_val", image_size=(640, 360), image_ids=np.array([10, 11], np.int64),
        cand_frame=frames, cand_joint=np.zeros(C, np.int8), cand_xy=np.zeros((C, 2)), cand_score=np.full(C, 0.5),
        box_frame=np.zeros(0, np.intp), box_xyxy=np.zeros((0, 4)), box_score=np.zeros(0),
        corr_a=np.array([1, 0, 0], np.intp), corr_b=np.array([C - 1, C - 1, C - 2], np.intp),
        corr_value=np.array([0.25, 1.0, 0.5]),
    )


def test_correspondences_read_back_sorted_by_pair(tmp_path):
    write_evidence(_hand_built(2), tmp_path / "e.npz")
    back = read_evidence(tmp_path / "e.npz")
    assert back.corr_a.tolist() == [0, 0, 1]
    assert back.corr_b.tolist() == [2, 3, 3]
    assert back.corr_value.tolist() == [32768 / 65535, 1.0, 16384 / 65535]  # multiples of 1 / 65535


def test_long_correspondence_steps_are_stored_exactly(tmp_path):
    ev = _hand_built(40_000)  # steps beyond the int16 range
    write_evidence(ev, tmp_path / "e.npz")
    back = read_evidence(tmp_path / "e.npz")
    assert back.corr_b.tolist() == [40_000, 40_001, 40_001]
    assert np.load(tmp_path / "e.npz")["corr_step"].dtype == np.int32


def test_correspondence_cue_fails_across_shot_cuts():
    cut_values, within_values = [], []
    for i in range(12):
        s = generate_sequence("small", 5, "val", i, vid=50 + i)
        shot = s.scene.shot_of_frame[s.evidence.cand_frame]
        across = shot[s.evidence.corr_a] != shot[s.evidence.corr_b]
        cut_values.append(s.evidence.corr_value[across])
        within_values.append(s.evidence.corr_value[~across])
    cut_values, within_values = np.concatenate(cut_values), np.concatenate(within_values)
    assert cut_values.size > 0
    assert cut_values.mean() < 0.1 < within_values.mean()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.integers(0, 40))
def test_any_valid_evidence_round_trips_exactly(tmp_path_factory, seed, frames, per_frame):
    rng = np.random.default_rng(seed)
    C = frames * per_frame
    cand_frame = np.repeat(np.arange(frames), per_frame).astype(np.intp)
    cand_joint = rng.integers(0, 3, C).astype(np.int8)
    a, b = np.nonzero((cand_frame[None, :] - cand_frame[:, None] >= 1) & (cand_frame[None, :] - cand_frame[:, None] <= 3)
                      & (cand_joint[:, None] == cand_joint[None, :]))
    keep = rng.random(a.size) < 0.5
    a, b = a[keep], b[keep]
    B = int(rng.integers(0, 5))
    ev = Evidence(
        sequence="000009_synth_test", image_size=(1280, 720), image_ids=np.arange(frames, dtype=np.int64) + 7,
        cand_frame=cand_frame, cand_joint=cand_joint,
        cand_xy=rng.uniform(0, 700, (C, 2)).astype(np.float32).astype(np.float64),
        cand_score=rng.uniform(0.01, 1, C).astype(np.float32).astype(np.float64),
        box_frame=np.sort(rng.integers(0, frames, B)).astype(np.intp),
        box_xyxy=rng.uniform(0, 500, (B, 4)).astype(np.float32).astype(np.float64),
        box_score=rng.uniform(0.01, 1, B).astype(np.float32).astype(np.float64),
        corr_a=a.astype(np.intp), corr_b=b.astype(np.intp), corr_value=quantise_cue(rng.random(a.size)),
    )
    path = tmp_path_factory.mktemp("rt") / "e.npz"
    write_evidence(ev, path)
    back = read_evidence(path)
    for field in dataclasses.fields(Evidence):
        value = getattr(ev, field.name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(back, field.name), value)
