"""Geometry-normalised coordinates of a secondary object relative to the main one.

The paper's interaction region for tap(10) on two small prisms, DX in (4, 14) and DY in (-8, 8),
is geometry: the centres are at least the sum of the half-widths apart when the boxes touch (4 cm),
the hand travels the action distance past that (10 cm), and the boxes overlap across the stroke while
|DY| is below the sum of half-depths (8 cm). The same holds for every shape pair with other sizes. So
we measure a secondary's position in coordinates where that geometry is factored out:

    along the stroke:  u = (d_stroke - s_stroke)     the gap between the faces, cm (0 = touching)
    across it:         v = d_across / s_across       overlap fraction (|v| < 1 = the faces overlap)

with s_* the sums of half-sizes of the two shapes. In these coordinates data from different shape
pairs can be pooled, a prior region is (0, D) x (-1, 1) for every pair, and a model linear in (u, v)
is linear in (distX, distY) for each pair, so every written clause keeps the paper's form.

Only right-arm and two-arm actions are learned (the left arm is mirrored, see model.py); for them the
stroke is +x (tap) or +y (push).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from relaff_drake.catalogue import CATALOGUE


@lru_cache(maxsize=None)
def shape_half_size(shape: str) -> tuple[float, float]:
    """Half the (x, y) size of a shape, cm: the mean over the catalogue's models of that shape."""
    sizes = [m.size_cm for m in CATALOGUE.values() if m.shape == shape]
    if not sizes:
        raise KeyError(f"no catalogue model has shape {shape!r}")
    return (float(np.mean([s[0] for s in sizes])) / 2.0, float(np.mean([s[1] for s in sizes])) / 2.0)


@dataclass(frozen=True)
class Frame:
    """The affine map between (distX, distY) and (u, v) for one action kind and shape pair.

    distX = ox + sx * u_x,   distY = oy + sy * u_y   where (u_x, u_y) is (u, v) for taps and (v, u)
    for pushes.
    """

    kind: str
    ox: float
    sx: float
    oy: float
    sy: float

    def to_uv(self, dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ux = (np.asarray(dx, float) - self.ox) / self.sx
        uy = (np.asarray(dy, float) - self.oy) / self.sy
        return (ux, uy) if self.kind == "tap" else (uy, ux)

    def axis_maps(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((offset, scale) for u, (offset, scale) for v) in raw cm: raw = offset + scale * coordinate."""
        x, y = (self.ox, self.sx), (self.oy, self.sy)
        return (x, y) if self.kind == "tap" else (y, x)

    def linear_to_raw(self, a: float, bu: float, bv: float) -> tuple[float, float, float]:
        """a + bu*u + bv*v as c0 + cx*distX + cy*distY: returns (c0, cx, cy)."""
        (ou, su), (ov, sv) = self.axis_maps()
        wu, wv = bu / su, bv / sv
        c0 = a - wu * ou - wv * ov
        return (c0, wu, wv) if self.kind == "tap" else (c0, wv, wu)


@lru_cache(maxsize=None)
def frame_for(kind: str, main_shape: str, sec_shape: str) -> Frame:
    """The normalised frame of a right-arm or two-arm action ``kind`` for a shape pair."""
    mx, my = shape_half_size(main_shape)
    sx_, sy_ = shape_half_size(sec_shape)
    sum_x, sum_y = mx + sx_, my + sy_
    if kind == "tap":  # stroke +x: u = distX - sum_x; v = distY / sum_y
        return Frame(kind, ox=sum_x, sx=1.0, oy=0.0, sy=sum_y)
    if kind == "push":  # stroke +y: u = distY - sum_y; v = distX / sum_x
        return Frame(kind, ox=0.0, sx=sum_x, oy=sum_y, sy=1.0)
    raise ValueError(f"unknown action kind {kind!r}")
