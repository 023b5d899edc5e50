"""Object size as in the paper (§3.1, Figure 5), and the shape that follows from it.

The paper fits to each region the ellipse with the same second moments, maps the two ends of its
major axis to 3D through the disparity and takes their distance. Two corrections make that a
measurement of the object rather than of the ellipse:

- the same-moment ellipse of a rectangle of length L has a major axis of 2L/sqrt(3) (the variance
  of a uniform segment is L^2/12, of a uniform ellipse's axis a^2/4), so the distance is scaled by
  sqrt(3)/2;
- the ellipse's ends lie outside the region, where the disparity belongs to the table behind; the
  disparity at the ends is taken from a straight-line fit of the region's own disparity along the
  axis (a planar face has disparity linear in the image).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.camera import StereoRig
from perception.segmentation import Region
from perception.stereo import points_from_disparity

ELLIPSE_TO_RECTANGLE = np.sqrt(3.0) / 2.0
MIN_DISPARITY_SAMPLES = 6


@dataclass(frozen=True)
class MomentEllipse:
    centre: np.ndarray   # (2,) px
    major: np.ndarray    # (2,) unit direction of the major axis
    a: float             # semi-major axis (px)
    b: float             # semi-minor axis (px)

    def ends(self) -> np.ndarray:
        return np.array([self.centre - self.a * self.major, self.centre + self.a * self.major])


def moment_ellipse(region: Region) -> MomentEllipse | None:
    """The ellipse with the region's normalised second central moments (None for an empty region)."""
    if not region.mask.size:
        return None
    m = cv2.moments(region.mask, binaryImage=True)
    if m["m00"] < 1:
        return None
    c = np.array([m["m10"] / m["m00"] + region.u0, m["m01"] / m["m00"] + region.v0])
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"]
    w, v = np.linalg.eigh(cov)
    # A uniform ellipse with semi-axis a has variance a^2 / 4 along it.
    return MomentEllipse(c, v[:, 1], 2.0 * np.sqrt(max(w[1], 0.0)), 2.0 * np.sqrt(max(w[0], 0.0)))


def paper_size_cm(region_left: Region, disp: np.ndarray, rig: StereoRig) -> tuple[float | None, MomentEllipse | None]:
    """The object's size (cm) from its left-eye region and the disparity map, or None.

    Returns:
        (size_cm, ellipse): size None when fewer than MIN_DISPARITY_SAMPLES valid disparities lie
        along the major axis.
    """
    e = moment_ellipse(region_left)
    if e is None:
        return None, None
    mask = region_left.mask
    h, w = mask.shape
    # Samples on the major axis and on two lines beside it (a third of the minor axis away).
    t = np.tile(np.arange(-e.a, e.a + 0.5, 1.0), 3)
    off = np.repeat([0.0, -e.b / 3.0, e.b / 3.0], len(t) // 3)
    normal = np.array([-e.major[1], e.major[0]])
    uv = e.centre - region_left.offset + off[:, None] * normal + t[:, None] * e.major
    ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    ok = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    ui, vi, t = ui[ok], vi[ok], t[ok]
    inside = mask[vi, ui] > 0
    ui, vi, t = ui[inside], vi[inside], t[inside]
    d = disp[vi + region_left.v0, ui + region_left.u0]
    good = np.isfinite(d)
    ts, ds = t[good], d[good].astype(float)
    if len(ts) < MIN_DISPARITY_SAMPLES:
        return None, e
    # A robust straight line d(t): least squares, then again without points > 2.5 MAD off.
    coef = _line_fit(ts, ds)
    r = ds - (coef[0] + coef[1] * ts)
    mad = np.median(np.abs(r - np.median(r))) * 1.4826 + 1e-3
    keep = np.abs(r) < 2.5 * mad + 0.25
    if keep.sum() >= MIN_DISPARITY_SAMPLES:
        coef = _line_fit(ts[keep], ds[keep])
    d_ends = coef[0] + coef[1] * np.array([-e.a, e.a])
    if np.any(d_ends <= 1.0):
        return None, e
    p = points_from_disparity(rig, e.ends(), d_ends)
    return float(np.linalg.norm(p[1] - p[0]) * 100.0 * ELLIPSE_TO_RECTANGLE), e


def _line_fit(t: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Least-squares (intercept, slope) of d over t (closed form; a flat line when t is constant)."""
    tm, dm = t.mean(), d.mean()
    var = np.mean((t - tm) ** 2)
    slope = float(np.mean((t - tm) * (d - dm)) / var) if var > 1e-12 else 0.0
    return float(dm - slope * tm), slope
