"""The interaction region approx_ok: where the secondary object moves at all, as a box.

The paper writes it as box bounds on distX/distY (``DX > 4, DX < 14, DY > -8, DY < 8``). We learn
the box in the geometry-normalised coordinates (u, v) of geometry.py: the tightest box around the
samples where the secondary moved, each face then pushed out half-way to the nearest sample beyond it
where the secondary stayed (a maximum-margin box), by at most a cap; a face with no such sample
beyond it is pushed out by the cap. Where data is too scarce, the prior box is pure geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Four bounds; the box is learned from at least 2 samples per bound that moved and as many again in
# total, so a single odd sample cannot define it.
MIN_MOVED = 4
MIN_ROWS = 8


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


def learn_box(u: np.ndarray, v: np.ndarray, moved: np.ndarray, cap_u: float, cap_v: float) -> Box | None:
    """The maximum-margin box around the moved samples; None if there are too few samples.

    Args:
        u, v: normalised coordinates of the secondary (N,).
        moved: (N,) bool, the secondary moved.
        cap_u, cap_v: the most a face is pushed out beyond the outermost moved sample.
    """
    u, v, moved = np.asarray(u, float), np.asarray(v, float), np.asarray(moved, bool)
    if moved.sum() < MIN_MOVED or len(u) < MIN_ROWS:
        return None
    lo_u, hi_u = u[moved].min(), u[moved].max()
    lo_v, hi_v = v[moved].min(), v[moved].max()
    still = ~moved
    # Samples that stayed and lie level with the box (within the cap of it) along the other axis: a
    # face stops half-way to them. Using the capped range also keeps a sample off a corner outside.
    in_v = still & (v > lo_v - cap_v) & (v < hi_v + cap_v)
    in_u = still & (u > lo_u - cap_u) & (u < hi_u + cap_u)

    def push_out(face: float, beyond: np.ndarray, sign: float, cap: float) -> float:
        gaps = sign * (beyond - face)
        gaps = gaps[gaps > 0]
        margin = min(cap, gaps.min() / 2.0) if len(gaps) else cap
        return face + sign * margin

    return Box(
        push_out(lo_u, u[in_v], -1.0, cap_u), push_out(hi_u, u[in_v], +1.0, cap_u),
        push_out(lo_v, v[in_u], -1.0, cap_v), push_out(hi_v, v[in_u], +1.0, cap_v),
    )


def accuracy(box: Box, u: np.ndarray, v: np.ndarray, moved: np.ndarray) -> float:
    """Fraction of samples the box classifies right (inside = moves)."""
    if len(u) == 0:
        return float("nan")
    return float(np.mean(box.contains(u, v) == np.asarray(moved, bool)))
