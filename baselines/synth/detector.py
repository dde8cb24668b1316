"""Simulated detector evidence: joint candidates, person boxes and a dense-correspondence cue.

Joint candidates (a multi-person heatmap detector after non-maximum suppression), per joint inside
the image of every present person (crowd members included, they are in ignore regions):

- detected with probability ``DETECT[j] * (0.7 if occluded) * clip((s - 4) / 12, 0.3, 1)``
  (``s`` = head size in px: small people are missed more);
- localised with Gaussian noise ``sigma = sqrt((SIGMA[j] s (1 + 0.8 occ) d)^2 + 1.5^2)`` px,
  ``d`` a per person-frame difficulty (log-normal, blur), 4x sigma for gross errors (3%, 8% if
  occluded), the 1.5 px floor for the heatmap stride;
- typed as the mirrored joint (left/right confusion) with probability ``0.02 + 0.06 |sin yaw|``
  for limbs (profile views are the ambiguous ones);
- scored ``sigmoid(2.2 - 3 e / 0.42 - occ - 0.8 (1 - small) - 0.5 swapped + N(0, 0.7))`` with ``e`` the error in
  head sizes, so confidence is informative but imperfect;
- plus duplicates (20%, offset 0.35 s, lower score), extra mirror-type candidates on limbs (8%),
  and clutter per frame (Poisson ``2 + 0.3 n_people``, half on people, half on background).

Person boxes: per person with >= 3 joints inside the image, the joints' box padded by 5% (+0.15 s)
and jittered by 5%; detected with probability ``0.95 (1 - 0.5 occluded fraction) small(s)``, 0.75x if
truncated; duplicates (5%), false positives (Poisson 0.4 per frame) and merged boxes around two
overlapping people (20% of strongly overlapping pairs).

Correspondences (DeepMatching-like) between candidates of the same joint type 1..3 frames apart:
a square of side ``1.6 s`` around each candidate; the square of ``a`` is moved by the true motion
of what ``a`` lies on (its person's joint, or the background flow of the camera) and compared with
the square of ``b``:

    value = IoU(moved square a, square b) * q * U(0.75, 1) + N(0, 0.03),   kept when >= 0.05,

``q = 0.9 * 0.93^(gap - 1)``, times 0.6 when either joint is occluded, 0.5 on clutter and 0.08
across a shot cut. Overlapping people therefore give ambiguous cues, as real flow does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX, MIRROR, NUM_JOINTS

from .. import fpmath
from ..evidence import MAX_CORRESPONDENCE_GAP, Evidence, quantise_cue
from .scene import Scene

J = JOINT_INDEX
_BY_PART = {"ankle": 0.90, "knee": 0.93, "hip": 0.94, "wrist": 0.90, "elbow": 0.94, "shoulder": 0.97}
_SIGMA_BY_PART = {"ankle": 0.14, "knee": 0.12, "hip": 0.15, "wrist": 0.16, "elbow": 0.12, "shoulder": 0.10}
DETECT = np.array([_BY_PART.get(n.split("_")[-1], 0.98) for n in J])
SIGMA = np.array([_SIGMA_BY_PART.get(n.split("_")[-1], 0.08) for n in J])
IS_LIMB = np.arange(NUM_JOINTS) != MIRROR
CORRECT_RADIUS = 0.42  # PCKh@0.5 in head sizes: 0.5 * 0.6 * head-box diagonal (1.39 s)
SIDE_PER_HEAD = 1.6
MIN_CORRESPONDENCE = 0.05  # weaker cues are noise (DeepMatching finds no support): not stored


def _sigmoid(x):
    return 1.0 / (1.0 + fpmath.exp(-x))


def _small_factor(s):
    return np.clip((s - 4.0) / 12.0, 0.3, 1.0)


VISIBLE_JOINT, OCCLUDED_JOINT, CLUTTER = 0, 1, 2  # Candidates.kind


@dataclass(frozen=True, eq=False)
class Candidates:
    """Simulated joint candidates with their hidden source (known to the simulation only)."""

    frame: np.ndarray  # (C,) intp
    label: np.ndarray  # (C,) joint type the detector reports
    xy: np.ndarray  # (C, 2) px
    score: np.ndarray  # (C,)
    person: np.ndarray  # (C,) scene person it lies on, -1 for background clutter
    joint: np.ndarray  # (C,) true joint it lies on (moves with), -1 for background clutter
    kind: np.ndarray  # (C,) int8 VISIBLE_JOINT, OCCLUDED_JOINT or CLUTTER
    side: np.ndarray  # (C,) px, side of the square the correspondence cue compares

    FIELDS = ("frame", "label", "xy", "score", "person", "joint", "kind", "side")

    def take(self, index: np.ndarray) -> Candidates:
        return Candidates(*(getattr(self, name)[index] for name in self.FIELDS))


def _candidates(scene: Scene, rng: np.random.Generator) -> Candidates:
    """All joint candidates with their hidden source: person, true joint, occlusion, box side."""
    inside = scene.in_image()
    f, p, j = np.nonzero(inside)
    s = scene.head_size[f, p]
    occ = scene.occluded[f, p, j].astype(np.float64)
    small = _small_factor(s)
    detected = rng.random(f.size) < DETECT[j] * np.where(occ > 0, 0.7, 1.0) * small
    difficulty = fpmath.exp(rng.normal(0, 0.3, size=scene.present.shape))[f, p]
    sigma = np.hypot(SIGMA[j] * s * (1 + 0.8 * occ) * difficulty, 1.5)
    gross = rng.random(f.size) < np.where(occ > 0, 0.08, 0.03)
    sigma = np.where(gross, 4 * sigma, sigma)
    true_xy = scene.joints[f, p, j]
    xy = true_xy + rng.normal(size=(f.size, 2)) * sigma[:, None]
    err = np.linalg.norm(xy - true_xy, axis=1) / s
    profile = np.abs(np.sin(scene.yaw_to_camera[f, p]))
    swapped = IS_LIMB[j] & (rng.random(f.size) < 0.02 + 0.06 * profile)
    label = np.where(swapped, MIRROR[j], j)
    logit = 2.2 - 3.0 * err / CORRECT_RADIUS - occ - 0.8 * (1 - small) - 0.5 * swapped + rng.normal(0, 0.7, f.size)
    score = _sigmoid(logit)
    keep = detected
    kind = np.where(occ > 0, OCCLUDED_JOINT, VISIBLE_JOINT).astype(np.int8)
    parts = [Candidates(f[keep], label[keep], xy[keep], score[keep], p[keep], j[keep], kind[keep], SIDE_PER_HEAD * s[keep])]

    # Duplicates near the true joint (NMS leftovers), weaker.
    dup = keep & (rng.random(f.size) < 0.20)
    n = int(dup.sum())
    parts.append(Candidates(
        f[dup], label[dup], true_xy[dup] + rng.normal(0, 0.35, (n, 2)) * s[dup, None],
        score[dup] * rng.uniform(0.3, 0.8, n), p[dup], j[dup], kind[dup], SIDE_PER_HEAD * s[dup],
    ))
    # The other side's heatmap firing on this limb joint.
    mir = IS_LIMB[j] & (rng.random(f.size) < 0.08)
    n = int(mir.sum())
    parts.append(Candidates(
        f[mir], MIRROR[j[mir]], true_xy[mir] + rng.normal(0, 0.15, (n, 2)) * s[mir, None],
        _sigmoid(rng.normal(-0.8, 1.0, n)), p[mir], j[mir], kind[mir], SIDE_PER_HEAD * s[mir],
    ))

    # Clutter: half on people (moves with the nearest joint), half on the background.
    width, height = scene.image_size
    n_people = scene.present.sum(1)
    counts = rng.poisson(2.0 + 0.3 * n_people)
    cf = np.repeat(np.arange(scene.num_frames), counts)
    m = cf.size
    on_person = rng.random(m) < 0.5
    cxy = rng.uniform([0, 0], [width, height], size=(m, 2))
    cperson = np.full(m, -1)
    cjoint = np.full(m, -1)
    cside = SIDE_PER_HEAD * rng.uniform(15, 60, m)
    pf, pp = np.nonzero(inside.any(-1))
    if pf.size:
        choice_of_frame = np.searchsorted(pf, np.arange(scene.num_frames + 1))
        lo, hi = choice_of_frame[cf], choice_of_frame[cf + 1]
        has = on_person & (hi > lo)
        pick = lo[has] + (rng.random(int(has.sum())) * (hi[has] - lo[has])).astype(int)
        person = pp[pick]
        joint = rng.integers(NUM_JOINTS, size=person.size)
        sp = scene.head_size[cf[has], person]
        base = scene.joints[cf[has], person, joint]
        ok = np.isfinite(base).all(1)
        cxy[has] = np.where(ok[:, None], base + rng.normal(0, 1.0, (person.size, 2)) * sp[:, None], cxy[has])
        cperson[has] = np.where(ok, person, -1)
        cjoint[has] = np.where(ok, joint, -1)
        cside[has] = np.where(ok, SIDE_PER_HEAD * sp, cside[has])
    parts.append(Candidates(
        cf, rng.integers(NUM_JOINTS, size=m), cxy, rng.beta(1.2, 6.0, m), cperson, cjoint,
        np.full(m, CLUTTER, dtype=np.int8), cside,
    ))
    cand = Candidates(*(np.concatenate([getattr(c, name) for c in parts]) for name in Candidates.FIELDS))
    xy = np.clip(cand.xy, 0, [width - 1e-3, height - 1e-3])
    order = np.lexsort((xy[:, 0], cand.label, cand.frame))
    cand = cand.take(order)
    # Round to the on-disk precision now, so files read back bit-identical.
    return dataclasses.replace(
        cand,
        xy=xy[order].astype(np.float32).astype(np.float64),
        score=np.maximum(np.clip(cand.score, 1e-4, 1.0).astype(np.float32), np.float32(1e-4)).astype(np.float64),
    )


def pairs_within_frames(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs a < b with ``frame[a] == frame[b]`` of a frame-sorted array."""
    n = frame.size
    end = np.searchsorted(frame, frame, side="right")
    per = end - np.arange(n) - 1
    a = np.repeat(np.arange(n), per)
    start = np.repeat(np.cumsum(per) - per, per)
    b = a + 1 + (np.arange(a.size) - start)
    return a, b


def _boxes(scene: Scene, rng: np.random.Generator):
    width, height = scene.image_size
    inside = scene.in_image()
    counts = inside.sum(-1)
    f, p = np.nonzero(counts >= 3)
    pts = np.where(inside[f, p][..., None], scene.joints[f, p], np.nan)
    lo, hi = np.nanmin(pts, 1), np.nanmax(pts, 1)
    s = scene.head_size[f, p]
    size = hi - lo
    pad = 0.05 * size + 0.15 * s[:, None]
    lo = lo - pad
    hi = hi + pad
    lo[:, 1] -= 0.2 * s  # hair above head_top
    occ_frac = (scene.occluded[f, p] & inside[f, p]).sum(-1) / counts[f, p]
    truncated = counts[f, p] < 12
    small = _small_factor(s)
    p_det = 0.95 * (1 - 0.5 * occ_frac) * small * np.where(truncated, 0.75, 1.0)
    det = rng.random(f.size) < p_det
    box = np.concatenate([lo, hi], 1)
    box += rng.normal(0, 0.05, (f.size, 4)) * np.concatenate([size, size], 1)
    score = _sigmoid(2.5 - 3 * occ_frac - 2 * (1 - small) + rng.normal(0, 0.8, f.size))
    frames = [f[det]]
    boxes = [box[det]]
    scores = [score[det]]
    # Duplicates.
    dup = det & (rng.random(f.size) < 0.05)
    frames.append(f[dup])
    boxes.append(box[dup] + rng.normal(0, 0.12, (int(dup.sum()), 4)) * np.concatenate([size[dup], size[dup]], 1))
    scores.append(score[dup] * rng.uniform(0.3, 0.7, int(dup.sum())))
    # Merged boxes around two strongly overlapping people of the same frame.
    a, b = pairs_within_frames(f)
    if a.size:
        inter = np.clip(np.minimum(hi[a], hi[b]) - np.maximum(lo[a], lo[b]), 0, None).prod(-1)
        area = (hi - lo).prod(-1)
        iou = inter / (area[a] + area[b] - inter)
        merge = (iou > 0.3) & (rng.random(a.size) < 0.2)
        a, b = a[merge], b[merge]
        frames.append(f[a])
        boxes.append(np.concatenate([np.minimum(lo[a], lo[b]), np.maximum(hi[a], hi[b])], 1))
        scores.append(_sigmoid(rng.normal(0.0, 1.0, a.size)))
    # False positives anywhere.
    counts_fp = rng.poisson(0.4, scene.num_frames)
    ff = np.repeat(np.arange(scene.num_frames), counts_fp)
    h = rng.uniform(0.1, 0.6, ff.size) * height
    w = h * rng.uniform(0.3, 0.7, ff.size)
    x1 = rng.uniform(0, 1, ff.size) * (width - w)
    y1 = rng.uniform(0, 1, ff.size) * (height - h)
    frames.append(ff)
    boxes.append(np.stack([x1, y1, x1 + w, y1 + h], 1))
    scores.append(rng.beta(1.5, 4.0, ff.size))

    frame = np.concatenate(frames)
    xyxy = np.concatenate(boxes)
    xyxy = np.clip(xyxy, 0, [width, height, width, height])
    # Keep boxes valid after jitter and clipping.
    xyxy[:, 2:] = np.maximum(xyxy[:, 2:], xyxy[:, :2] + 1.0)
    score = np.clip(np.concatenate(scores), 1e-4, 1.0)
    order = np.lexsort((xyxy[:, 0], frame))
    return (
        frame[order].astype(np.intp),
        xyxy[order].astype(np.float32).astype(np.float64),
        np.maximum(score[order].astype(np.float32), np.float32(1e-4)).astype(np.float64),
    )


def _window_pairs(sorted_keys: np.ndarray, order: np.ndarray, query: np.ndarray, radius: float):
    """Index pairs (query i, item j) with ``|key_j - query_i| <= radius`` over sorted keys."""
    lo = np.searchsorted(sorted_keys, query - radius, side="left")
    hi = np.searchsorted(sorted_keys, query + radius, side="right")
    counts = hi - lo
    i = np.repeat(np.arange(query.size), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    j = order[np.repeat(lo, counts) + (np.arange(i.size) - starts)]
    return i, j


def _correspondences(scene: Scene, cand: Candidates, rng: np.random.Generator):
    frame, label, xy, side = cand.frame, cand.label, cand.xy, cand.side
    person, joint, kind = cand.person, cand.joint, cand.kind
    F = scene.num_frames
    radius = float(side.max(initial=1.0))
    # Pairs need the same (frame, joint type) key and |dx| < radius: one sorted 1-D search over
    # key * span + x, with x kept inside its key's band by the 2-radius offset.
    span = float(scene.image_size[0]) + 4 * radius + 1
    key_b = (frame * NUM_JOINTS + label) * span + (xy[:, 0] + 2 * radius)
    order = np.argsort(key_b, kind="stable")
    sorted_b = key_b[order]
    all_a, all_b, all_v = [], [], []
    for gap in range(1, MAX_CORRESPONDENCE_GAP + 1):
        src = np.flatnonzero(frame + gap < F)
        fa, fb = frame[src], frame[src] + gap
        same_shot = scene.shot_of_frame[fa] == scene.shot_of_frame[fb]
        moved = xy[src].copy()
        on_person = person[src] >= 0
        pa, ja = person[src], joint[src]
        later = np.full((src.size, 2), np.nan)
        now = np.full((src.size, 2), np.nan)
        later[on_person] = scene.joints[fb[on_person], pa[on_person], ja[on_person]]
        now[on_person] = scene.joints[fa[on_person], pa[on_person], ja[on_person]]
        follows = on_person & np.isfinite(later).all(1) & same_shot
        moved[follows] += later[follows] - now[follows]
        background = ~follows & same_shot
        moved[background] = scene.background_flow(fa[background], fb[background], xy[src[background]])
        query = (fb * NUM_JOINTS + label[src]) * span + (np.clip(moved[:, 0], -radius, span - 3 * radius - 1) + 2 * radius)
        ia, b = _window_pairs(sorted_b, order, query, radius)
        close = np.abs(moved[ia, 1] - xy[b, 1]) < radius
        ia, b = ia[close], b[close]
        pair_order = np.lexsort((b, src[ia]))  # random draws in a fixed pair order
        ia, b = ia[pair_order], b[pair_order]
        a = src[ia]
        half_a, half_b = side[a] / 2, side[b] / 2
        overlap = np.clip(
            np.minimum(moved[ia] + half_a[:, None], xy[b] + half_b[:, None])
            - np.maximum(moved[ia] - half_a[:, None], xy[b] - half_b[:, None]),
            0, None,
        ).prod(1)
        iou = overlap / (side[a] ** 2 + side[b] ** 2 - overlap)
        q = 0.9 * fpmath.power(0.93, gap - 1.0) * np.where((kind[a] == OCCLUDED_JOINT) | (kind[b] == OCCLUDED_JOINT), 0.6, 1.0)
        q = q * np.where((kind[a] == CLUTTER) | (kind[b] == CLUTTER), 0.5, 1.0)
        q = np.where(same_shot[ia], q, 0.08)
        value = iou * q * rng.uniform(0.75, 1.0, a.size) + rng.normal(0, 0.03, a.size)
        keep = value >= MIN_CORRESPONDENCE
        all_a.append(a[keep])
        all_b.append(b[keep])
        all_v.append(np.clip(value[keep], 0, 1))
    a, b, v = np.concatenate(all_a), np.concatenate(all_b), np.concatenate(all_v)
    order = np.lexsort((b, a))
    return a[order], b[order], quantise_cue(v[order])


def simulate_evidence(scene: Scene, name: str, image_ids: np.ndarray, rng: np.random.Generator) -> Evidence:
    cand = _candidates(scene, rng)
    box_frame, box_xyxy, box_score = _boxes(scene, rng)
    corr_a, corr_b, corr_value = _correspondences(scene, cand, rng)
    return Evidence(
        sequence=name,
        image_size=tuple(int(v) for v in scene.image_size),
        image_ids=np.asarray(image_ids, dtype=np.int64),
        cand_frame=cand.frame.astype(np.intp),
        cand_joint=cand.label.astype(np.int8),
        cand_xy=cand.xy,
        cand_score=cand.score,
        box_frame=box_frame,
        box_xyxy=box_xyxy,
        box_score=box_score,
        corr_a=corr_a.astype(np.intp),
        corr_b=corr_b.astype(np.intp),
        corr_value=corr_value,
    )
