"""The object's centre on the table from its silhouettes: fit a catalogue box standing on Z = 0.

Why a fit and not the triangulated centroid: the centroid of the visible surface sits above and in
front of the body centre, and each eye sees more of its own side, so triangulating two region
centroids is biased along the viewing ray (docs/field-notes.md). A box of known size standing on the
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

MAX_POINTS_PER_EYE = 50   # boundary points used per eye (evenly subsampled)
NEAR_OTHER_PX = 2         # a boundary pixel this close to another object is not free outline
BORDER_PX = 1             # ... nor one this close to the image border
INSIDE_PX = 0.5           # pixel centres on a region's boundary lie this far inside the outline


@dataclass(frozen=True)
class EyeEvidence:
    """What one eye shows of one object: its free outline points, in full-image pixels."""

    camera: PinholeCamera
    free_points: np.ndarray  # (N, 2) outline pixels that are the object's own outline
    n_boundary: int          # how many outline pixels there were in all


@dataclass(frozen=True)
class BoxFit:
    """A fitted pose of one catalogue box."""

    x: float
    y: float
    yaw_deg: float
    dims_cm: tuple[float, float, float]
    rms_px: float             # robust size of the outline residuals (median based)
    cost_px: float            # root of the mean Huber cost per point: compares models
    cov_xy_cm2: np.ndarray    # 2x2 covariance of (x, y) from the fit's Jacobian
    n_points: int
    evaluations: int = 0      # batched residual evaluations the fit took (its work, load-free)


def box_corners_W(x, y, yaw_deg, dims_cm) -> np.ndarray:
    """The eight corners in the world (m) of boxes of ``dims_cm`` standing on the table.

    x, y, yaw_deg may be scalars (result (8, 3)) or arrays of B poses (result (B, 8, 3)); the
    footprint follows scene.footprint_corners (bottom four corners first, then the top four).
    """
    x, y, yaw = (np.asarray(v, float) for v in (x, y, yaw_deg))
    sx, sy, sz = dims_cm
    lx = np.array([-sx, sx, sx, -sx]) / 2.0
    ly = np.array([-sy, -sy, sy, sy]) / 2.0
    r = np.radians(yaw)[..., None]
    c, s = np.cos(r), np.sin(r)
    fx = x[..., None] + c * lx + s * ly
    bottom = table_to_world_point(fx, y[..., None] - s * lx + c * ly, np.zeros_like(fx))
    out = np.empty(x.shape + (8, 3))
    for i in range(2):
        out[..., :4, i] = bottom[i]
        out[..., 4:, i] = bottom[i]
    out[..., :4, 2] = 0.0
    out[..., 4:, 2] = table_to_world_point(0.0, 0.0, sz)[2]
    return out


def silhouette(camera: PinholeCamera, corners_W: np.ndarray) -> np.ndarray:
    """The silhouette polygon (K, 2) in pixels: the convex hull of the projected corners.

    The hull is chosen in float32 (OpenCV's need) but the vertices stay float64, so that the fit's
    finite differences are not lost to rounding.
    """
    uv = camera.project(corners_W)
    idx = cv2.convexHull(uv.astype(np.float32), clockwise=False, returnPoints=False)[:, 0]
    return uv[idx]


def signed_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance (px) of points (N, 2) to convex polygons (K, 2) or (B, K, 2) of one
    orientation: negative inside, positive outside; result (N,) or (B, N).

    Uses the largest half-plane distance, exact inside and next to edges (all that matters here).
    """
    poly = polygon[None] if polygon.ndim == 2 else polygon
    nxt = np.arange(1, poly.shape[1] + 1) % poly.shape[1]
    e = poly[:, nxt] - poly                                      # edges (B, K, 2)
    p0, e0 = poly[0], e[0]
    area2 = float(np.sum(p0[:, 0] * e0[:, 1] - p0[:, 1] * e0[:, 0]))
    sign = 1.0 if area2 >= 0 else -1.0                           # outward for either orientation
    length = np.sqrt(e[..., 0] ** 2 + e[..., 1] ** 2) + 1e-12
    nx, ny = sign * e[..., 1] / length, -sign * e[..., 0] / length   # (B, K)
    off = nx * poly[..., 0] + ny * poly[..., 1]                  # (B, K)
    d = (points[None, :, 0:1] * nx[:, None, :] + points[None, :, 1:2] * ny[:, None, :]
         - off[:, None, :])                                      # (B, N, K)
    out = d.max(axis=2)
    return out[0] if polygon.ndim == 2 else out


def eye_evidence(camera: PinholeCamera, mask: np.ndarray, others: np.ndarray,
                 offset=(0, 0), image_shape=None) -> EyeEvidence | None:
    """The free outline of a region.

    Args:
        camera: the eye.
        mask: 0/1 uint8 mask of the object's region (the full image, or a crop of it at ``offset``).
        others: 0/1 uint8 mask of every other object's region, the same crop.
        offset: (u0, v0) of the crop's top-left pixel in the image.
        image_shape: (H, W) of the full image (default: the mask's, i.e. no crop).
    Returns:
        None when the region is empty.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    pts = np.concatenate([c[:, 0, :] for c in contours]).astype(int)
    k = 2 * NEAR_OTHER_PX + 1
    near_other = cv2.dilate(others, np.ones((k, k), np.uint8))[pts[:, 1], pts[:, 0]] > 0
    pts = pts + np.asarray(offset, int)
    h, w = mask.shape if image_shape is None else image_shape[:2]
    near_border = ((pts[:, 0] < BORDER_PX) | (pts[:, 1] < BORDER_PX)
                   | (pts[:, 0] >= w - BORDER_PX) | (pts[:, 1] >= h - BORDER_PX))
    free = pts[~near_border & ~near_other].astype(float)
    if len(free) > MAX_POINTS_PER_EYE:
        free = free[np.linspace(0, len(free) - 1, MAX_POINTS_PER_EYE).astype(int)]
    return EyeEvidence(camera, free, len(pts))


# Finite-difference steps of (x cm, y cm, yaw deg): small against a pixel (~0.17 cm here).
_STEPS = np.array([1e-3, 1e-3, 1e-2])
HUBER_PX = 1.0   # residuals beyond this get less weight (segmentation outliers)


class _OutlineResiduals:
    """Residuals of B poses against the free outline points of all eyes, in one vectorised pass.

    Per eye, the silhouette's hull vertex order is chosen on the first pose of the batch, so that
    nearby poses (the Jacobian's) are compared on the same polygon; the eyes' half-planes are
    padded to one count by repeating one, which leaves the largest distance unchanged.
    """

    def __init__(self, eyes: list[EyeEvidence], dims_cm):
        self.dims = dims_cm
        self.eyes = eyes
        self.R_T = np.stack([e.camera._R_CW_T for e in eyes])      # (E, 3, 3)
        self.t = np.stack([e.camera._t_CW for e in eyes])          # (E, 3)
        self.f = np.stack([e.camera._f for e in eyes])             # (E, 2)
        self.c = np.stack([e.camera._c for e in eyes])             # (E, 2)
        self.points = np.concatenate([e.free_points for e in eyes])            # (N, 2)
        self.eye_of = np.concatenate([np.full(len(e.free_points), i) for i, e in enumerate(eyes)])

    def __call__(self, params: np.ndarray) -> np.ndarray:
        corners = box_corners_W(params[:, 0], params[:, 1], params[:, 2], self.dims)  # (B, 8, 3)
        pc = np.einsum("bkj,eji->beki", corners, self.R_T) + self.t[None, :, None, :]   # (B, E, 8, 3)
        uv = pc[..., :2] / pc[..., 2:3] * self.f[None, :, None, :] + self.c[None, :, None, :]
        planes = []
        for i in range(len(self.eyes)):
            idx = cv2.convexHull(uv[0, i].astype(np.float32), clockwise=False, returnPoints=False)[:, 0]
            planes.append(_half_planes(uv[:, i, idx]))                  # (B, K_i, 3)
        k_max = max(p.shape[1] for p in planes)
        planes = np.stack([np.concatenate([p, np.repeat(p[:, -1:], k_max - p.shape[1], axis=1)], axis=1)
                           for p in planes], axis=1)                      # (B, E, K, 3)
        hp = planes[:, self.eye_of]                                       # (B, N, K, 3)
        d = self.points[None, :, None, 0] * hp[..., 0] + self.points[None, :, None, 1] * hp[..., 1] - hp[..., 2]
        return d.max(axis=2) + INSIDE_PX                                  # (B, N)


def _half_planes(poly: np.ndarray) -> np.ndarray:
    """Outward unit normals and offsets (B, K, 3) = (nx, ny, n.p) of convex polygons (B, K, 2)."""
    nxt = np.arange(1, poly.shape[1] + 1) % poly.shape[1]
    e = poly[:, nxt] - poly
    p0, e0 = poly[0], e[0]
    sign = 1.0 if float(np.sum(p0[:, 0] * e0[:, 1] - p0[:, 1] * e0[:, 0])) >= 0 else -1.0
    length = np.sqrt(e[..., 0] ** 2 + e[..., 1] ** 2) + 1e-12
    nx, ny = sign * e[..., 1] / length, -sign * e[..., 0] / length
    return np.stack([nx, ny, nx * poly[..., 0] + ny * poly[..., 1]], axis=-1)


def _huber_cost(r, delta=HUBER_PX):
    a = np.abs(r)
    return float(np.sum(np.where(a <= delta, 0.5 * r * r, delta * (a - 0.5 * delta))))


def fit_box(eyes: list[EyeEvidence], dims_cm, x0: tuple[float, float, float], iterations: int = 15) -> BoxFit | None:
    """Fit the pose (x, y cm, yaw deg) of a box of ``dims_cm`` to the free outlines of 1 or 2 eyes.

    Levenberg-Marquardt with Huber weights; a hand-written loop for 3 parameters with the
    Jacobian's poses evaluated in one batch costs a fraction of a general solver.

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
    residuals = _OutlineResiduals(eyes, dims_cm)

    calls = [0]

    def evaluate(q):
        """Residuals and their Jacobian at pose q, in one batch of 4 poses."""
        calls[0] += 1
        rb = residuals(np.vstack([q, q + np.diag(_STEPS)]))
        return rb[0], ((rb[1:] - rb[0]) / _STEPS[:, None]).T

    p = np.array(x0, float)
    lam = 1e-3
    r, J = evaluate(p)
    # The Huber scale starts wide (far from the answer most residuals are large, and down-weighting
    # them all would only shorten the steps) and narrows to HUBER_PX as the fit closes in.
    delta = max(HUBER_PX, 2.0 * float(np.median(np.abs(r))))
    cost = _huber_cost(r, delta)
    tries = 0
    for _ in range(iterations + 6):
        w = np.minimum(1.0, delta / np.maximum(np.abs(r), 1e-12))
        JtW = J.T * w
        H, g = JtW @ J, JtW @ r
        try:
            step = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-9), g)
        except np.linalg.LinAlgError:
            break
        r_new, J_new = evaluate(p + step)
        c_new = _huber_cost(r_new, delta)
        if c_new < cost:
            p, r, J, lam = p + step, r_new, J_new, max(lam / 5, 1e-6)
            delta = max(HUBER_PX, min(delta, 2.0 * float(np.median(np.abs(r)))))
            cost = _huber_cost(r, delta)
            tries += 1
            if tries >= iterations or np.all(np.abs(step) < [1e-2, 1e-2, 1e-1]):
                break
        else:
            lam *= 10
            if lam > 1e4:
                break
    cost = _huber_cost(r, HUBER_PX)
    rms = float(np.sqrt(np.median(r ** 2)) * 1.4826)
    try:
        cov = np.linalg.inv(J.T @ J) * max(rms, 0.3) ** 2
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    yaw = (p[2] + 90.0) % 180.0 - 90.0  # a box is the same turned by 180 degrees
    return BoxFit(float(p[0]), float(p[1]), float(yaw), tuple(dims_cm), rms,
                  float(np.sqrt(2.0 * cost / len(r))), cov[:2, :2], n, calls[0])


def silhouette_mask(camera: PinholeCamera, fit: BoxFit, shape, offset=(0, 0)) -> np.ndarray:
    """0/1 uint8 mask of the fitted box's silhouette in an image (or a crop at ``offset``) of ``shape``."""
    poly = silhouette(camera, box_corners_W(fit.x, fit.y, fit.yaw_deg, fit.dims_cm)) - np.asarray(offset, float)
    out = np.zeros(shape[:2], np.uint8)
    cv2.fillConvexPoly(out, np.round(poly * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return out
