"""Unary, spatial and temporal probability models trained on the train split's detector evidence.

Three scikit-learn models, deterministic (fixed seeds, lbfgs), each queried in one vectorised call:

* **unary** p(candidate is a true joint): logistic regression on ``phi = (logit s, s)`` of the
  detector score s with one intercept per joint type (calibration; the simulated detector's scores
  are not probabilities);
* **spatial** p(two candidates of one frame belong to the same person | both are true joints):
  gradient-boosted trees (``HistGradientBoostingClassifier``, 100 trees, fixed seed) on the joint
  types (categorical, unordered pair, the lower type first) and the offset ``(dx, dy) =
  (x_b - x_a, y_b - y_a) / scale`` from the lower type to the higher (scale ~ person height from
  the person boxes) with its length r; for same-type pairs ``(|dx|, |dy|, r)`` (direction carries
  no meaning). On the tiny benchmark the trees reach a val AUC of 0.96 against 0.90 for per-pair
  logistic regressions on quadratic offset features (:class:`SpatialLogistic`, kept for hand-set
  models in tests). The trees are tabulated once on a 0.1-height offset grid per type pair
  (:class:`SpatialGrid`), so a query is a bilinear lookup. L-JPA asks about pairs inside one
  person box, where the prior of "same person" is higher than among all pairs of a frame; it adds
  ``logit(prior_box) - logit(prior_frame)`` (both measured on the train split) to the log-odds,
  and likewise to the unary log-odds (a candidate inside a box is more often a true joint);
* **temporal** p(two same-type candidates in frames f < f' <= f + 3 are the same joint): one model
  on ``phi = (m, m^2, r, r^2, min(s_a, s_b), s_a s_b, m r, [f' - f == 1], [== 2], [== 3])`` with m the
  dense-correspondence cue and r the displacement over the scale.

Labels come from the train GT only: a candidate matches the GT person whose joint of its type is
nearest in head-normalised distance, if within the PCKh threshold 0.5 (head size = 0.6 x head-box
diagonal). The unary model learns matched vs unmatched; the spatial and temporal models are trained
on pairs of matched candidates only, so they give p(same person | both are true joints), and a
pair is positive when both match the same track id.

Models are trained deterministically on demand from the benchmark's train split (a few seconds),
not shipped: they belong to the generator version and seed that made the evidence, and a shipped
file would silently go stale when the generator changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evaluator.joints import NUM_JOINTS

from .logistic import fit_logistic_l2, linear_predictor
from .pairwise_features import (  # noqa: F401  (re-exported: the models' feature set)
    SPATIAL_DIM,
    TEMPORAL_DIM,
    UNARY_DIM,
    _logit,
    candidate_scales,
    quadratic_features,
    spatial_offsets,
    temporal_features,
    tree_features,
    unary_features,
)
from .pairwise_labels import (  # noqa: F401  (re-exported: the training labels)
    PCKH_THRESHOLD,
    _box_pair_labels,
    _frame_pairs,
    _in_box_candidates,
    match_candidates,
)

TRAIN_TAU = 0.2  # train on the candidates the baselines keep
MAX_SAMPLES = 40_000  # per logistic model; larger sets are subsampled with a fixed seed
MAX_TREE_SAMPLES = 200_000


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


# --------------------------------------------------------------------------- models


@dataclass(frozen=True, eq=False)
class SpatialLogistic:
    """Per joint-type pair logistic regression on :func:`quadratic_features`."""

    coef: np.ndarray  # (15, 15, 9), used at [lo, hi] with lo <= hi
    intercept: np.ndarray  # (15, 15)

    def probability(self, lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> np.ndarray:
        z = self.intercept[lo, hi] + np.einsum("nk,nk->n", self.coef[lo, hi], quadratic_features(lo, hi, d))
        return _sigmoid(z)


GRID_HALF_WIDTH = 1.5  # offsets tabulated over [-1.5, 1.5] person heights in x and y
GRID_STEP = 0.1


@dataclass(frozen=True, eq=False)
class SpatialGrid:
    """The trees' probability tabulated per type pair on an offset grid, read bilinearly.

    ``table[lo, hi, iy, ix]`` = p at ``(dx, dy) = (-1.5 + 0.1 ix, -1.5 + 0.1 iy)``; offsets beyond
    the grid take the border value. Tabulating once makes a query a gather (microseconds for a box)
    instead of a walk down 100 trees; the step is a tenth of the person height.
    """

    table: np.ndarray  # (15, 15, G, G)

    def probability(self, lo: np.ndarray, hi: np.ndarray, d: np.ndarray) -> np.ndarray:
        same = lo == hi
        dx = np.where(same, np.abs(d[:, 0]), d[:, 0])
        dy = np.where(same, np.abs(d[:, 1]), d[:, 1])
        g = self.table.shape[-1]
        fx = np.clip((dx + GRID_HALF_WIDTH) / GRID_STEP, 0.0, g - 1.0)
        fy = np.clip((dy + GRID_HALF_WIDTH) / GRID_STEP, 0.0, g - 1.0)
        x0 = np.minimum(fx.astype(np.intp), g - 2)
        y0 = np.minimum(fy.astype(np.intp), g - 2)
        tx, ty = fx - x0, fy - y0
        t = self.table
        return ((1 - ty) * ((1 - tx) * t[lo, hi, y0, x0] + tx * t[lo, hi, y0, x0 + 1])
                + ty * ((1 - tx) * t[lo, hi, y0 + 1, x0] + tx * t[lo, hi, y0 + 1, x0 + 1]))

    @staticmethod
    def from_trees(model) -> SpatialGrid:
        axis = -GRID_HALF_WIDTH + GRID_STEP * np.arange(int(round(2 * GRID_HALF_WIDTH / GRID_STEP)) + 1)
        g = axis.size
        gy, gx = np.meshgrid(axis, axis, indexing="ij")
        lo_idx, hi_idx = np.triu_indices(NUM_JOINTS)
        k = lo_idx.size
        lo = np.repeat(lo_idx, g * g)
        hi = np.repeat(hi_idx, g * g)
        d = np.column_stack([np.tile(gx.ravel(), k), np.tile(gy.ravel(), k)])
        with _single_thread():
            p = model.predict_proba(tree_features(lo, hi, d))[:, 1]
        table = np.zeros((NUM_JOINTS, NUM_JOINTS, g, g))
        table[lo_idx, hi_idx] = p.reshape(k, g, g)
        return SpatialGrid(table)


def _single_thread():
    """One OpenMP thread: the project runs single-process, and on a shared machine threads only
    oversubscribe the cores (measured: 10x slower predictions)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)


@dataclass(frozen=True, eq=False)
class PairwiseModels:
    unary_coef: np.ndarray  # (15, 2)
    unary_intercept: np.ndarray  # (15,)
    spatial: SpatialLogistic | SpatialGrid
    temporal_coef: np.ndarray  # (10,)
    temporal_intercept: float
    info: dict  # training-set sizes and the benchmark it came from
    # logit(in-box prior) - logit(in-frame prior) of "same person" among true-joint pairs: L-JPA
    # asks about pairs inside one person box, where most pairs do belong together.
    box_prior_shift: float = 0.0
    # The same correction for the unary model: a candidate inside a person box is more often true.
    box_unary_shift: float = 0.0

    def unary_probability(self, joint: np.ndarray, score: np.ndarray) -> np.ndarray:
        joint = np.asarray(joint, dtype=np.intp)
        z = self.unary_intercept[joint] + np.einsum("nk,nk->n", self.unary_coef[joint], unary_features(score))
        return _sigmoid(z)

    def spatial_probability(self, joint_a, xy_a, joint_b, xy_b, scale) -> np.ndarray:
        return self.spatial.probability(*spatial_offsets(joint_a, xy_a, joint_b, xy_b, scale))

    def box_unary_probability(self, joint: np.ndarray, score: np.ndarray) -> np.ndarray:
        """Unary probability of a candidate inside a person box (in-box prior)."""
        return _sigmoid(_logit(self.unary_probability(joint, score)) + self.box_unary_shift)

    def box_spatial_probability(self, joint_a, xy_a, joint_b, xy_b, scale) -> np.ndarray:
        """Spatial probability for two candidates inside one person box (Bayes prior correction:
        the geometry's likelihood ratio is kept, the prior becomes the in-box one)."""
        p = self.spatial_probability(joint_a, xy_a, joint_b, xy_b, scale)
        return _sigmoid(_logit(p) + self.box_prior_shift)

    def temporal_probability(self, corr, gap, xy_a, xy_b, score_a, score_b, scale) -> np.ndarray:
        feats = temporal_features(corr, gap, xy_a, xy_b, score_a, score_b, scale)
        return _sigmoid(linear_predictor(feats, self.temporal_coef, self.temporal_intercept))


def _fit_trees(x: np.ndarray, y: np.ndarray, seed: int):
    """Gradient-boosted trees, joint types categorical; no early stopping (same trees every run)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    if x.shape[0] > MAX_TREE_SAMPLES:
        keep = np.sort(np.random.default_rng(seed).choice(x.shape[0], MAX_TREE_SAMPLES, replace=False))
        x, y = x[keep], y[keep]
    if x.shape[0] == 0 or y.all() or not y.any():
        raise ValueError(f"spatial model: found {x.shape[0]} training pairs with {int(y.sum())} positives; "
                         "expected both same-person and different-person pairs in the train split")
    model = HistGradientBoostingClassifier(
        max_iter=100, learning_rate=0.15, categorical_features=[0, 1], early_stopping=False, random_state=seed
    )
    with _single_thread():
        model.fit(x, y.astype(int))
    return model


def _fit_logistic(x: np.ndarray, y: np.ndarray, seed: int) -> tuple[np.ndarray, float]:
    """Standardised L2 logistic regression (C = 1), scaling folded back into the coefficients.

    Fitted by :func:`baselines.logistic.fit_logistic_l2` (no BLAS, Newton to convergence), not
    scikit-learn's lbfgs, whose BLAS products made the fit depend on the CPU's OpenBLAS kernel.
    A set with one class only yields a constant model at the smoothed rate (n+ + 1) / (n + 2).
    """
    if x.shape[0] > MAX_SAMPLES:
        keep = np.sort(np.random.default_rng(seed).choice(x.shape[0], MAX_SAMPLES, replace=False))
        x, y = x[keep], y[keep]
    positives = int(y.sum())
    if x.shape[0] == 0 or positives == 0 or positives == x.shape[0]:
        rate = (positives + 1.0) / (x.shape[0] + 2.0)
        return np.zeros(x.shape[1]), float(_logit(np.array(rate)))
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    std[std < 1e-12] = 1.0
    coef, intercept = fit_logistic_l2((x - mean) / std, y.astype(bool), c=1.0)
    coef = coef / std
    intercept = intercept - float(np.sum(coef * mean))
    return coef, intercept


def train_models(pairs_of_evidence_and_gt, *, seed: int = 0, info: dict | None = None) -> PairwiseModels:
    """Fit the three models on ``[(evidence, gt_sequence), ...]`` (the train split)."""
    ux, uy, uj = [], [], []
    sx, sy, slo, shi = [], [], [], []
    tx, ty = [], []
    box_same, box_true = [], []
    for evidence, gt in pairs_of_evidence_and_gt:
        labels = match_candidates(evidence, gt)
        labeled_frame = np.zeros(evidence.image_ids.shape[0], dtype=bool)
        labeled_ids = set(gt.image_ids[gt.is_labeled].tolist())
        labeled_frame[[i for i, v in enumerate(evidence.image_ids.tolist()) if v in labeled_ids]] = True
        usable = labeled_frame[evidence.cand_frame] & (evidence.cand_score >= TRAIN_TAU)
        scale = candidate_scales(evidence)
        ux.append(unary_features(evidence.cand_score[usable]))
        uy.append(labels[usable] >= 0)
        uj.append(evidence.cand_joint[usable].astype(np.intp))
        # Pair models are conditional on both candidates being true joints (as in DeepCut): false
        # detections are the unary model's job, and mixing them in would make every pair repulsive.
        a, b = _frame_pairs(evidence.cand_frame, usable & (labels >= 0))
        lo, hi, d = spatial_offsets(
            evidence.cand_joint[a], evidence.cand_xy[a], evidence.cand_joint[b], evidence.cand_xy[b],
            0.5 * (scale[a] + scale[b]),
        )
        feats = tree_features(lo, hi, d)
        sx.append(feats)
        box_same.append(_box_pair_labels(evidence, labels, usable & (labels >= 0)))
        in_box = _in_box_candidates(evidence, usable)
        box_true.append(labels[np.concatenate(in_box)] >= 0 if in_box else np.zeros(0, dtype=bool))
        sy.append((labels[a] >= 0) & (labels[a] == labels[b]))
        slo.append(lo)
        shi.append(hi)
        ca, cb = evidence.corr_a, evidence.corr_b
        both = usable[ca] & usable[cb] & (labels[ca] >= 0) & (labels[cb] >= 0)
        ca, cb = ca[both], cb[both]
        tx.append(temporal_features(
            evidence.corr_value[both], evidence.cand_frame[cb] - evidence.cand_frame[ca],
            evidence.cand_xy[ca], evidence.cand_xy[cb], evidence.cand_score[ca], evidence.cand_score[cb],
            0.5 * (scale[ca] + scale[cb]),
        ))
        ty.append((labels[ca] >= 0) & (labels[ca] == labels[cb]))
    ux, uy, uj = np.concatenate(ux), np.concatenate(uy), np.concatenate(uj)
    sx, sy = np.concatenate(sx), np.concatenate(sy)
    slo, shi = np.concatenate(slo), np.concatenate(shi)
    tx, ty = np.concatenate(tx), np.concatenate(ty)

    # One fit for all joint types: shared slopes on the score, one intercept per type (one-hot).
    onehot = np.eye(NUM_JOINTS)[uj]
    coef, intercept = _fit_logistic(np.hstack([ux, onehot]), uy, seed)
    unary_coef = np.tile(coef[:UNARY_DIM], (NUM_JOINTS, 1))
    unary_intercept = intercept + coef[UNARY_DIM:]
    spatial = SpatialGrid.from_trees(_fit_trees(sx, sy, seed + 100))
    temporal_coef, temporal_intercept = _fit_logistic(tx, ty, seed + 1000)
    box_same = np.concatenate(box_same)
    frame_rate = (sy.sum() + 1.0) / (sy.size + 2.0)
    box_rate = (box_same.sum() + 1.0) / (box_same.size + 2.0)
    box_prior_shift = float(_logit(np.array(box_rate)) - _logit(np.array(frame_rate)))
    box_true = np.concatenate(box_true)
    unary_box_rate = (box_true.sum() + 1.0) / (box_true.size + 2.0)
    unary_rate = (uy.sum() + 1.0) / (uy.size + 2.0)
    box_unary_shift = float(_logit(np.array(unary_box_rate)) - _logit(np.array(unary_rate)))
    details = dict(info or {})
    details.update(
        unary_samples=int(uy.size), unary_positive_rate=float(uy.mean()) if uy.size else 0.0,
        spatial_samples=int(sy.size), spatial_positive_rate=float(sy.mean()) if sy.size else 0.0,
        temporal_samples=int(ty.size), temporal_positive_rate=float(ty.mean()) if ty.size else 0.0,
        box_pairs=int(box_same.size), box_positive_rate=float(box_rate), box_prior_shift=box_prior_shift,
        box_candidates=int(box_true.size), box_true_rate=float(unary_box_rate), box_unary_shift=box_unary_shift,
    )
    return PairwiseModels(unary_coef, unary_intercept, spatial, temporal_coef, temporal_intercept, details,
                          box_prior_shift, box_unary_shift)


def train_from_benchmark(benchmark_dir: Path, *, progress: bool = False) -> PairwiseModels:
    """Train on ``DIR/train``: its evidence plus its GT (the only GT a baseline ever reads)."""
    from evaluator.formats import load_collection

    from .evidence import evidence_path, read_evidence

    benchmark_dir = Path(benchmark_dir)
    gt, report = load_collection(benchmark_dir / "train" / "gt", role="gt")
    report.raise_if_errors()
    meta = _benchmark_meta(benchmark_dir)
    names = sorted(gt)
    if progress:
        from tqdm import tqdm

        names = tqdm(names, desc="pairwise: train split", unit="seq")
    data = [(read_evidence(evidence_path(benchmark_dir, "train", name)), gt[name]) for name in names]
    if not data:
        raise ValueError(f"{benchmark_dir / 'train' / 'gt'}: found no sequences; expected the train split's GT files")
    return train_models(data, seed=int(meta.get("seed", 0)), info={
        "benchmark_seed": meta.get("seed"), "benchmark_size": meta.get("size"),
        "generator_version": meta.get("generator_version"), "train_sequences": len(data),
    })


def _benchmark_meta(benchmark_dir: Path) -> dict:
    import orjson

    path = Path(benchmark_dir) / "benchmark.json"
    try:
        return orjson.loads(path.read_bytes())
    except (OSError, orjson.JSONDecodeError) as exc:
        raise ValueError(f"{path}: found {exc}; expected the benchmark.json written by 'posetrack-baselines synth'") from exc
