"""Stereo: triangulation of region centroids and a dense disparity map (OpenCV).

The two eyes have the same intrinsics and orientation and sit side by side (diagrams/cameras.py),
so their images are already rectified: disparity d = u_left - u_right along a row, and a left-eye
pixel (u, v) with disparity d is at depth Z_C = f * baseline / d.
"""

from __future__ import annotations

import cv2
import numpy as np

from perception.camera import StereoRig

MIN_DISPARITY = 16   # px (full resolution); the workspace lies 25-60 px of disparity away
NUM_DISPARITIES = 64  # px (full resolution), a multiple of 16
# SGBM runs on images downscaled by this factor (5x faster; the size needs no finer disparity: see
# docs/benchmarks.md); the map is returned at full resolution in full-resolution pixels.
DISPARITY_IMAGE_SCALE = 0.5
BLOCK_SIZE = 5
DISPARITY_SCALE = 16.0  # StereoSGBM returns fixed point with 4 fractional bits


def triangulate(rig: StereoRig, uv_left: np.ndarray, uv_right: np.ndarray) -> np.ndarray:
    """World points (N, 3) m from matching pixels (N, 2) in the left and right images."""
    a = np.asarray(uv_left, float).reshape(-1, 2).T
    b = np.asarray(uv_right, float).reshape(-1, 2).T
    X = cv2.triangulatePoints(rig.left.projection_matrix(), rig.right.projection_matrix(), a, b)
    return (X[:3] / X[3]).T


def check_rectified(rig: StereoRig, tol: float = 1e-6) -> None:
    """Raise ValueError unless the eyes are parallel with the same K and a baseline along image x."""
    L, R = rig.left, rig.right
    if not np.allclose(L.K, R.K) or not np.allclose(L.X_WC[:3, :3], R.X_WC[:3, :3], atol=tol):
        raise ValueError("the dense disparity needs rectified eyes: same intrinsics and orientation")
    b_C = L.X_WC[:3, :3].T @ (R.position_W - L.position_W)
    if abs(b_C[1]) > 1e-4 or abs(b_C[2]) > 1e-4 or b_C[0] <= 0:
        raise ValueError(f"the right eye must sit along the left eye's +x axis; it is at {b_C} m")


def make_matcher(scale: float = DISPARITY_IMAGE_SCALE):
    """The StereoSGBM matcher for images downscaled by ``scale`` (3-way mode: the fastest here)."""
    num = max(16, int(round(NUM_DISPARITIES * scale / 16)) * 16)
    return cv2.StereoSGBM_create(
        minDisparity=int(MIN_DISPARITY * scale), numDisparities=num, blockSize=BLOCK_SIZE,
        P1=8 * 3 * BLOCK_SIZE ** 2, P2=32 * 3 * BLOCK_SIZE ** 2, disp12MaxDiff=1,
        uniquenessRatio=5, speckleWindowSize=50, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def disparity(left_rgb: np.ndarray, right_rgb: np.ndarray, matcher=None,
              scale: float = DISPARITY_IMAGE_SCALE) -> np.ndarray:
    """Dense disparity (H, W) float32 in full-resolution px for the left image; nan where no match.

    Args:
        left_rgb, right_rgb: the two RGB uint8 images.
        matcher: from make_matcher(scale) (made when None).
        scale: the downscaling SGBM runs at (1.0: full resolution).

    Both images are padded on the left with minDisparity + numDisparities black columns, or SGBM
    leaves those columns without a match (docs/field-notes.md).
    """
    matcher = make_matcher(scale) if matcher is None else matcher
    h, w = left_rgb.shape[:2]
    gl, gr = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (left_rgb, right_rgb))
    if scale != 1.0:
        gl, gr = (cv2.resize(g, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for g in (gl, gr))
    pad = matcher.getMinDisparity() + matcher.getNumDisparities()
    gl, gr = (cv2.copyMakeBorder(g, 0, 0, pad, 0, cv2.BORDER_CONSTANT) for g in (gl, gr))
    d = matcher.compute(gl, gr)[:, pad:].astype(np.float32) / (DISPARITY_SCALE * scale)
    if scale != 1.0:
        d = cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST)
    d[d < MIN_DISPARITY] = np.nan
    return d


def points_from_disparity(rig: StereoRig, uv: np.ndarray, d: np.ndarray) -> np.ndarray:
    """World points (N, 3) m of left-image pixels uv (N, 2) with disparities d (N,) px."""
    L = rig.left
    f, cx, cy = L.K[0, 0], L.K[0, 2], L.K[1, 2]
    Z = f * rig.baseline_m / np.asarray(d, float)
    uv = np.atleast_2d(uv)
    p_C = np.column_stack([(uv[:, 0] - cx) * Z / f, (uv[:, 1] - cy) * Z / L.K[1, 1], Z])
    return p_C @ L.X_WC[:3, :3].T + L.X_WC[:3, 3]
