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
    """The box that classifies the samples best, found by coordinate ascent from the prior.

    Each face in turn moves to the candidate position (half-way between neighbouring samples, or
    the prior's face) with the most samples classified right, less PRIOR_WEIGHT if it leaves the
    prior's face, the others held; among equally good positions the one nearest the prior's face wins, so where the data is silent the geometry
    stands, and where samples constrain a face it sits half-way between the last moved and the
    first still sample (maximum margin). Maximising accuracy rather than wrapping every moved
    sample keeps one mislabelled sample (perception noise above the moved threshold) from
    stretching the box.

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
    prior_faces = list(faces)
    cands = []
    for x in (u, u, v, v):
        xs = np.unique(x)
        cands.append(np.concatenate([(xs[1:] + xs[:-1]) / 2.0, [xs[0] - 1.0, xs[-1] + 1.0]]))

    def inside(f):
        return (u > f[0]) & (u < f[1]) & (v > f[2]) & (v < f[3])

    for _ in range(20):
        changed = False
        for k in range(4):
            c = np.concatenate([cands[k], [prior_faces[k]]])
            x = u if k < 2 else v
            lo, hi = (k // 2) * 2, (k // 2) * 2 + 1
            other = faces.copy()
            # Inside on the other axis, independent of this face:
            other[k] = -np.inf if k in (0, 2) else np.inf
            base = inside(other)
            if k in (0, 2):
                c = c[c < faces[hi]]
                ins = base[:, None] & (x[:, None] > c[None, :])
            else:
                c = c[c > faces[lo]]
                ins = base[:, None] & (x[:, None] < c[None, :])
            # Samples classified right, less the price of leaving the prior's face.
            score = (ins == moved[:, None]).sum(axis=0) - PRIOR_WEIGHT * (c != prior_faces[k])
            best = np.flatnonzero(score >= score.max() - 1e-9)
            pick = c[best[np.argmin(np.abs(c[best] - prior_faces[k]))]]
            if pick != faces[k]:
                faces[k] = float(pick)
                changed = True
        if not changed:
            break
    return Box(*faces)


def accuracy(box: Box, u: np.ndarray, v: np.ndarray, moved: np.ndarray) -> float:
    """Fraction of samples the box classifies right (inside = moves)."""
    if len(u) == 0:
        return float("nan")
    return float(np.mean(box.contains(u, v) == np.asarray(moved, bool)))
