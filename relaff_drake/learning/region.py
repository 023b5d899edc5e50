"""The interaction region approx_ok: where the secondary object moves at all, as a box.

The paper writes it as box bounds on distX/distY (``DX > 4, DX < 14, DY > -8, DY < 8``). We learn
the box in the geometry-normalised coordinates (u, v) of geometry.py, as the box with the best
training accuracy, starting from the geometric prior (the contact geometry: the paper's own
bounds for two small prisms) and keeping it wherever the data does not say otherwise. Where data
is too scarce, the box is the prior.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Four bounds; the box is learned from at least 2 samples per bound that moved and as many again in
# total, so a single odd sample cannot define it.
MIN_MOVED = 4
MIN_ROWS = 8
# Moving a face off the prior's costs this many correctly classified samples: one odd sample (an arm
# sweeping a box on its way, a perception false positive) cannot move a face, two can.
PRIOR_WEIGHT = 1.5


@dataclass(frozen=True)
class Box:
    """lo < u < hi and lo < v < hi (open box, as the paper's strict comparisons)."""

    u_lo: float
    u_hi: float
    v_lo: float
    v_hi: float

    def contains(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        u, v = np.asarray(u, float), np.asarray(v, float)
        return (u > self.u_lo) & (u < self.u_hi) & (v > self.v_lo) & (v < self.v_hi)


def prior_box(distance_cm: float) -> Box:
    """Geometry alone: the faces close from touching (u = 0) to the end of the stroke (u = D), and
    overlap across the stroke (|v| < 1). With two small prisms and tap(10) this is the paper's
    DX in (4, 14), DY in (-8, 8)."""
    return Box(0.0, float(distance_cm), -1.0, 1.0)


def learn_box(u: np.ndarray, v: np.ndarray, moved: np.ndarray, prior: Box) -> Box | None:
    """The box that classifies the samples best, found by ascent from the prior, an axis at a time.

    The two faces of one axis move together, the other axis held: to the pair of candidate
    positions (half-way between neighbouring samples, or the prior's faces) with the most samples
    classified right, less PRIOR_WEIGHT for each face that leaves the prior's; among equally good
    pairs the one nearest the prior's faces wins, so where the data is silent the geometry stands,
    and where samples constrain a face it sits half-way between the last moved and the first still
    sample (maximum margin). The axes alternate until neither changes. Maximising accuracy rather
    than wrapping every moved sample keeps one mislabelled sample (perception noise above the moved
    threshold) from stretching the box.

    (Moving one face at a time got stuck: with few moved samples near the main object and still
    ones further along the stroke, the near face jumped past the moved ones to cut the still ones
    out, before the far face could; the learned box was an empty sliver. Issue 7.)

    Args:
        u, v: normalised coordinates of the secondary (N,).
        moved: (N,) bool, the secondary moved.
        prior: the geometric prior box (prior_box), the starting point and tie-breaker.
    Returns:
        The box, or None when there are too few samples (MIN_MOVED, MIN_ROWS) to learn one.
    """
    u, v, moved = np.asarray(u, float), np.asarray(v, float), np.asarray(moved, bool)
    if moved.sum() < MIN_MOVED or len(u) < MIN_ROWS:
        return None
    faces = [prior.u_lo, prior.u_hi, prior.v_lo, prior.v_hi]
    for _ in range(20):
        changed = False
        for axis, (x, y) in enumerate(((u, v), (v, u))):
            k = 2 * axis
            other_lo, other_hi = faces[2 - k], faces[3 - k]
            base = (y > other_lo) & (y < other_hi)
            lo, hi = _best_pair(x, base, moved, (prior.u_lo, prior.u_hi, prior.v_lo, prior.v_hi)[k:k + 2])
            if (lo, hi) != (faces[k], faces[k + 1]):
                faces[k], faces[k + 1] = lo, hi
                changed = True
        if not changed:
            break
    return Box(*faces)


def _best_pair(x: np.ndarray, base: np.ndarray, moved: np.ndarray, prior: tuple[float, float]):
    """The faces (lo, hi) on one axis that classify best the samples (inside = base & lo < x < hi),
    less PRIOR_WEIGHT per face off the prior's; ties go to the pair nearest the prior's faces."""
    xs = np.unique(x)
    c = np.unique(np.concatenate([(xs[1:] + xs[:-1]) / 2.0, [xs[0] - 1.0, xs[-1] + 1.0], prior]))
    # right(lo, hi) = #still + sum_i inside_i * (+1 moved, -1 still): one matrix product for all pairs
    w = np.where(base, np.where(moved, 1.0, -1.0), 0.0)
    above = x[None, :] > c[:, None]  # (candidate lo, sample)
    below = x[None, :] < c[:, None]  # (candidate hi, sample)
    score = (above * w) @ below.T.astype(float) + float((~moved).sum())
    score -= PRIOR_WEIGHT * ((c != prior[0])[:, None].astype(float) + (c != prior[1])[None, :])
    score[c[:, None] >= c[None, :]] = -np.inf  # lo < hi
    best = np.argwhere(score >= score.max() - 1e-9)
    near = np.abs(c[best[:, 0]] - prior[0]) + np.abs(c[best[:, 1]] - prior[1])
    i, j = best[np.argmin(near)]
    return float(c[i]), float(c[j])


def accuracy(box: Box, u: np.ndarray, v: np.ndarray, moved: np.ndarray) -> float:
    """Fraction of samples the box classifies right (inside = moves)."""
    if len(u) == 0:
        return float("nan")
    return float(np.mean(box.contains(u, v) == np.asarray(moved, bool)))
