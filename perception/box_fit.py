"""The object's centre on the table from its silhouettes: fit a catalogue box standing on Z = 0.

Why a fit and not the triangulated centroid: the centroid of the visible surface sits above and in
front of the body centre, and each eye sees more of its own side, so triangulating two region
centroids is biased along the viewing ray (field-notes.md). A box of known size standing on the
table plane, posed at (x, y, yaw), has one exact silhouette in each eye: the convex hull of its eight
projected corners. We choose the pose whose silhouettes pass through the observed region boundaries
in both eyes. Boundary pixels next to another object or the image border are not the object's own
outline (an occluder or the border cuts it there), so only the free boundary is used: occlusion and
border cuts shrink the evidence but do not bias it.

Pixels of a region are the pixels whose centres fall inside the silhouette, so the outermost pixel
centres lie on average half a pixel inside the true outline; the residual accounts for that.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.camera import PinholeCamera
from relaff_drake.frames import table_to_world_point
from relaff_drake.scene import footprint_corners

MAX_POINTS_PER_EYE = 90   # boundary points used per eye (evenly subsampled)
NEAR_OTHER_PX = 2         # a boundary pixel this close to another object is not free outline
BORDER_PX = 1             # ... nor one this close to the image border
INSIDE_PX = 0.5           # pixel centres on a region's boundary lie this far inside the outline


@dataclass(frozen=True)
class EyeEvidence:
    """What one eye shows of one object: its free outline points and where others are."""

    camera: PinholeCamera
    free_points: np.ndarray  # (N, 2) pixel coordinates of outline pixels that are the object's own
    n_boundary: int          # how many outline pixels there were in all


@dataclass(frozen=True)
class BoxFit:
    """A fitted pose of one catalogue box."""

    x: float
    y: float
    yaw_deg: float
    dims_cm: tuple[float, float, float]
    rms_px: float             # robust size of the outline residuals
    cov_xy_cm2: np.ndarray    # 2x2 covariance of (x, y) from the fit's Jacobian
    n_points: int


def box_corners_W(x: float, y: float, yaw_deg: float, dims_cm) -> np.ndarray:
    """The eight corners (8, 3) in the world (m) of a box of ``dims_cm`` standing on the table."""
    fp = footprint_corners(x, y, dims_cm[0], dims_cm[1], yaw_deg)
    xs = np.concatenate([fp[:, 0], fp[:, 0]])
    ys = np.concatenate([fp[:, 1], fp[:, 1]])
    zs = np.concatenate([np.zeros(4), np.full(4, dims_cm[2])])
    return table_to_world_point(xs, ys, zs).T


def silhouette(camera: PinholeCamera, corners_W: np.ndarray) -> np.ndarray:
    """The silhouette polygon (K, 2) in pixels: the convex hull of the projected corners.

    The hull is chosen in float32 (OpenCV's need) but the vertices stay float64, so that the fit's
    finite differences are not lost to rounding.
    """
    uv = camera.project(corners_W)
    idx = cv2.convexHull(uv.astype(np.float32), clockwise=False, returnPoints=False)[:, 0]
    return uv[idx]


def signed_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance (px) of points (N, 2) to a convex polygon: negative inside, positive outside.

    Uses the largest half-plane distance, exact inside and next to edges (all that matters here).
    """
    e = np.roll(polygon, -1, axis=0) - polygon
    n = np.column_stack([e[:, 1], -e[:, 0]])
    area2 = np.sum(polygon[:, 0] * np.roll(polygon[:, 1], -1) - np.roll(polygon[:, 0], -1) * polygon[:, 1])
    n *= np.sign(area2) if area2 != 0 else 1.0  # outward for either orientation
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    d = (points[:, None, :] - polygon[None, :, :]) * n[None, :, :]
    return d.sum(axis=2).max(axis=1)


def eye_evidence(camera: PinholeCamera, mask: np.ndarray, others: np.ndarray) -> EyeEvidence | None:
    """The free outline of a region.

    Args:
        camera: the eye.
        mask: 0/1 uint8 mask of the object's region (full image).
        others: 0/1 uint8 mask of every other object's region in the same image.
    Returns:
        None when the region is empty.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    pts = np.concatenate([c[:, 0, :] for c in contours]).astype(int)
    h, w = mask.shape
    near_border = ((pts[:, 0] < BORDER_PX) | (pts[:, 1] < BORDER_PX)
                   | (pts[:, 0] >= w - BORDER_PX) | (pts[:, 1] >= h - BORDER_PX))
    k = 2 * NEAR_OTHER_PX + 1
    near_other = cv2.dilate(others, np.ones((k, k), np.uint8))[pts[:, 1], pts[:, 0]] > 0
    free = pts[~near_border & ~near_other].astype(float)
    if len(free) > MAX_POINTS_PER_EYE:
        free = free[np.linspace(0, len(free) - 1, MAX_POINTS_PER_EYE).astype(int)]
    return EyeEvidence(camera, free, len(pts))


def _residuals(params, dims, eyes):
    corners = box_corners_W(params[0], params[1], params[2], dims)
    res = [signed_distance(e.free_points, silhouette(e.camera, corners)) + INSIDE_PX for e in eyes]
    return np.concatenate(res)


# Finite-difference steps of (x cm, y cm, yaw deg): small against a pixel (~0.17 cm here).
_STEPS = np.array([1e-3, 1e-3, 1e-2])
HUBER_PX = 1.0   # residuals beyond this get less weight (segmentation outliers)


def fit_box(eyes: list[EyeEvidence], dims_cm, x0: tuple[float, float, float], iterations: int = 12) -> BoxFit | None:
    """Fit the pose (x, y cm, yaw deg) of a box of ``dims_cm`` to the free outlines of 1 or 2 eyes.

    Levenberg-Marquardt with Huber weights (a 3-parameter problem: a hand-written loop costs a
    fraction of scipy's general solver per iteration).

    Args:
        eyes: evidence from the eyes that see the object.
        dims_cm: the box's (x, y, z) size at yaw 0.
        x0: the starting pose.
        iterations: at most this many Gauss-Newton steps.
    Returns:
        The fit, or None with fewer than 8 free outline points in all (too little to pose a box).
    """
    eyes = [e for e in eyes if len(e.free_points)]
    n = sum(len(e.free_points) for e in eyes)
    if n < 8:
        return None
    p = np.array(x0, float)
    lam = 1e-3

    def weighted_cost(r):
        a = np.abs(r)
        return float(np.sum(np.where(a <= HUBER_PX, 0.5 * r * r, HUBER_PX * (a - 0.5 * HUBER_PX))))

    r = _residuals(p, dims_cm, eyes)
    cost = weighted_cost(r)
    J = None
    for _ in range(iterations):
        J = np.column_stack([(_residuals(p + np.eye(3)[k] * _STEPS[k], dims_cm, eyes) - r) / _STEPS[k]
                             for k in range(3)])
        w = np.minimum(1.0, HUBER_PX / np.maximum(np.abs(r), 1e-12))
        JtW = J.T * w
        H, g = JtW @ J, JtW @ r
        improved = False
        for _ in range(6):
            try:
                step = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-9), g)
            except np.linalg.LinAlgError:
                break
            r_new = _residuals(p + step, dims_cm, eyes)
            c_new = weighted_cost(r_new)
            if c_new < cost:
                p, r, cost, lam, improved = p + step, r_new, c_new, max(lam / 5, 1e-6), True
                break
            lam *= 10
        if not improved or np.all(np.abs(step) < [1e-3, 1e-3, 1e-2]):
            break
    rms = float(np.sqrt(np.median(r ** 2)) * 1.4826)
    try:
        cov = np.linalg.inv(J.T @ J) * max(rms, 0.3) ** 2
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    yaw = (p[2] + 90.0) % 180.0 - 90.0  # a box is the same turned by 180 degrees
    return BoxFit(float(p[0]), float(p[1]), float(yaw), tuple(dims_cm), rms, cov[:2, :2], n)


def silhouette_mask(camera: PinholeCamera, fit: BoxFit, shape) -> np.ndarray:
    """0/1 uint8 mask of the fitted box's silhouette in an image of ``shape`` (H, W)."""
    poly = silhouette(camera, box_corners_W(fit.x, fit.y, fit.yaw_deg, fit.dims_cm))
    out = np.zeros(shape[:2], np.uint8)
    cv2.fillConvexPoly(out, np.round(poly * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return out
