"""A pinhole camera in numpy: what perception knows about each eye (no Drake here).

Conventions (Drake's camera frame C is OpenCV's): +z out of the lens, +x right, +y down in the
image; pixel (u, v) = column, row with the centre of pixel (0, 0) at (0, 0). Poses are world-frame
(metres): ``X_WC`` is the 4x4 homogeneous pose of the camera in the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics K (3x3, pixels), pose X_WC (4x4, metres) and image size of one eye."""

    K: np.ndarray
    X_WC: np.ndarray
    width: int
    height: int

    @cached_property
    def X_CW(self) -> np.ndarray:
        return np.linalg.inv(self.X_WC)

    @property
    def position_W(self) -> np.ndarray:
        return self.X_WC[:3, 3]

    def projection_matrix(self) -> np.ndarray:
        """P (3x4) with [u v 1]^T ~ P [p_W 1]^T, as cv2.triangulatePoints wants."""
        return self.K @ self.X_CW[:3, :]

    def project(self, p_W: np.ndarray) -> np.ndarray:
        """World points (..., 3) in metres to pixels (..., 2). Points behind the camera give nan."""
        pc = np.asarray(p_W, dtype=float) @ self._R_CW_T + self._t_CW
        z = pc[..., 2:3]
        return pc[..., :2] / np.where(z > 1e-9, z, np.nan) * self._f + self._c

    @cached_property
    def _R_CW_T(self):
        return np.ascontiguousarray(self.X_CW[:3, :3].T)

    @cached_property
    def _t_CW(self):
        return self.X_CW[:3, 3].copy()

    @cached_property
    def _f(self):
        return np.array([self.K[0, 0], self.K[1, 1]])

    @cached_property
    def _c(self):
        return np.array([self.K[0, 2], self.K[1, 2]])

    def rays_W(self, uv: np.ndarray) -> np.ndarray:
        """Unit directions (N, 3) in the world of the rays through pixels uv (N, 2)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        d_C = np.column_stack([(uv[:, 0] - self.K[0, 2]) / self.K[0, 0],
                               (uv[:, 1] - self.K[1, 2]) / self.K[1, 1], np.ones(len(uv))])
        d_W = d_C @ self.X_WC[:3, :3].T
        return d_W / np.linalg.norm(d_W, axis=1, keepdims=True)

    def backproject_to_plane(self, uv: np.ndarray, z_W: float) -> np.ndarray:
        """Where the rays through pixels uv (N, 2) meet the horizontal plane Z = z_W: (N, 3) m."""
        d = self.rays_W(uv)
        o = self.position_W
        s = (z_W - o[2]) / np.where(np.abs(d[:, 2]) > 1e-12, d[:, 2], np.nan)
        return o + s[:, None] * d

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether pixels uv (..., 2) lie inside the image, ``margin`` pixels from its border."""
        uv = np.asarray(uv)
        return ((uv[..., 0] >= -0.5 + margin) & (uv[..., 0] <= self.width - 0.5 - margin)
                & (uv[..., 1] >= -0.5 + margin) & (uv[..., 1] <= self.height - 0.5 - margin))


@dataclass(frozen=True)
class StereoRig:
    """The two eyes, as the robot knows them (intrinsics and its own head pose)."""

    left: PinholeCamera
    right: PinholeCamera

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.left.position_W - self.right.position_W))
