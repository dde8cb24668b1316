"""Spatio-temporal graph partitioning for joint pose estimation and tracking (thesis ch. 5).

Nodes are the joint candidates with detector score >= tau = 0.2. Edges, with attractive weights
``w = log(p / (1 - p))``:

* spatial: between all candidates of one frame, p from the spatial model (scale = mean of the two
  candidates' person-height proxies);
* temporal: between same-type candidates up to 3 frames apart, for head_top, head_bottom and the
  shoulders, p from the temporal model (dense-correspondence cue, displacement, confidences).

The video is cut into windows of k = 31 frames. Window [s, s + k) also holds the nodes of frames
[s - 3, s), whose clusters were decided by the previous window: they are fixed (contracted first,
never merged with each other), so a person's cluster, and with it its track id, continues. Each
window is a multicut solved by GAEC + Kernighan-Lin (:mod:`baselines.multicut`).

Node costs enter after partitioning: a node is dropped when keeping it costs more than it gains,
``c_d - sum_{d' in C(d)} w_dd' > 0`` (c_d = log((1 - p_d) / p_d), p_d the calibrated unary
probability). Partitions present in fewer than 7 frames or with fewer than 6 nodes per frame on
average are removed. Same-type detections of one partition in one frame are merged by the
confidence-weighted mean (:func:`baselines.ljpa.boxes.merge_by_joint`); partition = track id.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX

from .frame_pairs import same_frame_pairs
from .ljpa import TAU, cost_from_probability, merge_by_joint
from .multicut import DEFAULT_SOLVER, MulticutProblem, solve
from .pairwise import candidate_scales

WINDOW = 31
TEMPORAL_GAP = 3
TEMPORAL_JOINTS = tuple(
    JOINT_INDEX[n] for n in ("head_top", "head_bottom", "right_shoulder", "left_shoulder")
)
MIN_FRAMES = 7
MIN_NODES_PER_FRAME = 6.0


def _logit(p: np.ndarray) -> np.ndarray:
    return -cost_from_probability(p)


@dataclass(frozen=True, eq=False)
class Graph:
    """Node data of one sequence (candidates kept by tau) and its temporal edges."""

    cand: np.ndarray  # (n,) candidate index of each node
    frame: np.ndarray  # (n,) intp, sorted
    joint: np.ndarray  # (n,) intp
    xy: np.ndarray  # (n, 2)
    unary_p: np.ndarray  # (n,) calibrated probability of a true joint
    scale: np.ndarray  # (n,) px
    temporal_u: np.ndarray  # (T,) node ids, earlier frame
    temporal_v: np.ndarray  # (T,) node ids, later frame
    temporal_w: np.ndarray  # (T,) attractive weights

    @property
    def num_nodes(self) -> int:
        return int(self.cand.shape[0])


def build_graph(evidence, models, *, tau: float = TAU) -> Graph:
    keep = evidence.cand_score >= tau
    cand = np.flatnonzero(keep)
    node_of = np.full(evidence.cand_score.shape[0], -1, dtype=np.intp)
    node_of[cand] = np.arange(cand.size)
    joint = evidence.cand_joint[cand].astype(np.intp)
    scale = candidate_scales(evidence)[cand]
    unary_p = models.unary_probability(joint, evidence.cand_score[cand])
    a, b = node_of[evidence.corr_a], node_of[evidence.corr_b]
    use = (a >= 0) & (b >= 0) & np.isin(evidence.cand_joint[evidence.corr_a], TEMPORAL_JOINTS)
    gap = evidence.cand_frame[evidence.corr_b] - evidence.cand_frame[evidence.corr_a]
    use &= (gap >= 1) & (gap <= TEMPORAL_GAP)
    a, b = a[use], b[use]
    p = models.temporal_probability(
        evidence.corr_value[use], gap[use], evidence.cand_xy[cand[a]], evidence.cand_xy[cand[b]],
        evidence.cand_score[cand[a]], evidence.cand_score[cand[b]], 0.5 * (scale[a] + scale[b]),
    )
    return Graph(cand, evidence.cand_frame[cand].astype(np.intp), joint, evidence.cand_xy[cand], unary_p,
                 scale, a, b, _logit(p))


def spatial_edges(graph: Graph, models, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All same-frame pairs among ``nodes`` (sorted by frame) with their attractive weights."""
    u, v = same_frame_pairs(nodes, graph.frame[nodes])
    if not u.size:
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
    p = models.spatial_probability(graph.joint[u], graph.xy[u], graph.joint[v], graph.xy[v],
                                   0.5 * (graph.scale[u] + graph.scale[v]))
    return u, v, _logit(p)


@dataclass(frozen=True, eq=False)
class Window:
    """One window's multicut: ``nodes`` (graph node ids, fixed ones first) and fixed labels."""

    start: int
    nodes: np.ndarray  # (m,) graph node ids
    fixed_labels: np.ndarray  # (m,) cluster id of fixed nodes, -1 for free ones
    problem: MulticutProblem
    num_spatial: int
    num_temporal: int


def build_window(graph: Graph, models, labels: np.ndarray, start: int, window: int = WINDOW) -> Window:
    """Window [start, start + window) plus the fixed nodes of the previous TEMPORAL_GAP frames."""
    lo = np.searchsorted(graph.frame, start - TEMPORAL_GAP if start > 0 else 0)
    mid = np.searchsorted(graph.frame, start)
    hi = np.searchsorted(graph.frame, start + window)
    nodes = np.arange(lo, hi)
    fixed = labels[nodes].copy()
    fixed[nodes >= mid] = -1
    local = np.full(graph.num_nodes, -1, dtype=np.intp)
    local[nodes] = np.arange(nodes.size)
    su, sv, sw = spatial_edges(graph, models, np.arange(mid, hi))
    tu, tv = local[graph.temporal_u], local[graph.temporal_v]
    # Temporal edges of the window: both ends present, at least one end free (decided here).
    t_use = (tu >= 0) & (tv >= 0) & ((graph.temporal_u >= mid) | (graph.temporal_v >= mid))
    problem = MulticutProblem.from_pairs(
        nodes.size,
        np.concatenate([local[su], tu[t_use]]),
        np.concatenate([local[sv], tv[t_use]]),
        np.concatenate([sw, graph.temporal_w[t_use]]),
    )
    return Window(start, nodes, fixed, problem, int(su.size), int(t_use.sum()))


def partition(graph: Graph, models, *, window: int = WINDOW, solver: str = DEFAULT_SOLVER,
              progress: bool = False) -> np.ndarray:
    """(n,) cluster id of every node over the whole sequence, window by window."""
    labels = np.full(graph.num_nodes, -1, dtype=np.int64)
    if graph.num_nodes == 0:
        return labels
    last = int(graph.frame.max())
    starts = range(0, last + 1, window)
    if progress:
        from tqdm import tqdm

        starts = tqdm(starts, desc="stgraph windows", unit="win", leave=False)
    next_id = 0
    for start in starts:
        win = build_window(graph, models, labels, start, window)
        if win.nodes.size == 0:
            continue
        fixed = win.fixed_labels
        window_labels = solve(win.problem, solver=solver, fixed_labels=fixed)
        free = fixed < 0
        # Free nodes that joined no fixed cluster form this window's new clusters.
        new = free & ~np.isin(window_labels, fixed[fixed >= 0])
        # Fresh clusters of this window get ids after every id used so far.
        if new.any():
            _, inverse = np.unique(window_labels[new], return_inverse=True)
            window_labels = window_labels.copy()
            window_labels[new] = next_id + inverse
            next_id = int(window_labels[new].max()) + 1
        labels[win.nodes[free]] = window_labels[free]
    return labels


def drop_costly_nodes(graph: Graph, models, labels: np.ndarray) -> np.ndarray:
    """Labels with -1 for nodes whose marginal cost ``c_d - sum_{d' in C(d)} w_dd'`` is positive.

    Only spatial edges (same frame) and temporal edges count, as in the objective.
    """
    out = labels.copy()
    gain = np.zeros(graph.num_nodes)
    frames = graph.frame
    starts = np.flatnonzero(np.r_[True, frames[1:] != frames[:-1]])
    ends = np.r_[starts[1:], frames.size]
    for s, e in zip(starts, ends):
        u, v, w = spatial_edges(graph, models, np.arange(s, e))
        same = labels[u] == labels[v]
        np.add.at(gain, u[same], w[same])
        np.add.at(gain, v[same], w[same])
    same = labels[graph.temporal_u] == labels[graph.temporal_v]
    np.add.at(gain, graph.temporal_u[same], graph.temporal_w[same])
    np.add.at(gain, graph.temporal_v[same], graph.temporal_w[same])
    out[cost_from_probability(graph.unary_p) - gain > 0] = -1
    return out


def filter_partitions(graph: Graph, labels: np.ndarray, *, min_frames: int = MIN_FRAMES,
                      min_nodes_per_frame: float = MIN_NODES_PER_FRAME) -> np.ndarray:
    """Labels with -1 for partitions in fewer than ``min_frames`` frames or sparser on average."""
    out = labels.copy()
    valid = labels >= 0
    if not valid.any():
        return out
    k = int(labels[valid].max()) + 1
    nodes = np.bincount(labels[valid], minlength=k)
    pair = np.unique(labels[valid] * (int(graph.frame.max()) + 1) + graph.frame[valid])
    frames = np.bincount(pair // (int(graph.frame.max()) + 1), minlength=k)
    bad = (frames < min_frames) | (nodes < min_nodes_per_frame * np.maximum(frames, 1))
    out[valid & bad[np.where(valid, labels, 0)]] = -1
    return out


@dataclass(frozen=True, eq=False)
class Persons:
    """Decoded persons of a sequence (one row per partition and frame)."""

    frame: np.ndarray  # (N,) intp
    track: np.ndarray  # (N,) int64
    keypoints: np.ndarray  # (N, 15, 2)
    scores: np.ndarray  # (N, 15)
    person_score: np.ndarray  # (N,)


def decode(graph: Graph, labels: np.ndarray) -> Persons:
    valid = np.flatnonzero(labels >= 0)
    order = valid[np.lexsort((labels[valid], graph.frame[valid]))]
    key = np.stack([graph.frame[order], labels[order]], axis=1)
    if order.size == 0:
        return Persons(np.zeros(0, np.intp), np.zeros(0, np.int64), np.zeros((0, 15, 2)), np.zeros((0, 15)), np.zeros(0))
    cut = np.flatnonzero(np.any(key[1:] != key[:-1], axis=1)) + 1
    groups = np.split(order, cut)
    frame, track, kps, scores, pscore = [], [], [], [], []
    # Track ids renumbered 0.. in order of first appearance.
    first_seen: dict[int, int] = {}
    for g in groups:
        pose = merge_by_joint(graph.joint[g], graph.xy[g], graph.unary_p[g])
        lab = int(labels[g[0]])
        track.append(first_seen.setdefault(lab, len(first_seen)))
        frame.append(int(graph.frame[g[0]]))
        kps.append(pose.keypoints)
        scores.append(pose.scores)
        pscore.append(pose.score)
    return Persons(np.array(frame, np.intp), np.array(track, np.int64), np.array(kps), np.array(scores),
                   np.array(pscore))


def stgraph_sequence(evidence, models, *, window: int = WINDOW, solver: str = DEFAULT_SOLVER,
                     progress: bool = False) -> Persons:
    """The whole method on one sequence."""
    graph = build_graph(evidence, models)
    labels = partition(graph, models, window=window, solver=solver, progress=progress)
    labels = drop_costly_nodes(graph, models, labels)
    labels = filter_partitions(graph, labels)
    return decode(graph, labels)
