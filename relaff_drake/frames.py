"""The one module that converts between the table frame (cm, degrees) and Drake's world (m, rad).

Table frame T (docs/scene-format.md): x towards the robot's *left*, y away from the robot, origin on the
table surface on the robot's mid-sagittal plane, yaw counter-clockwise seen from above. That frame
is left-handed, so Drake's world W is its mirror in x:

    W: X towards the robot's right, Y away from the robot, Z up (right-handed), origin = T's origin.

    p_W = (-x_cm / 100, y_cm / 100, z_m)        yaw_W = +yaw_deg (CCW seen from above is +Z)

The table top is the plane Z = 0. Every other module goes through these functions.
"""

from __future__ import annotations

import math

import numpy as np

CM_PER_M = 100.0


def table_to_world_xy(x_cm: float, y_cm: float) -> tuple[float, float]:
    """Table-frame (x, y) in cm to world (X, Y) in metres."""
    return (-x_cm / CM_PER_M, y_cm / CM_PER_M)


def world_to_table_xy(X_m: float, Y_m: float) -> tuple[float, float]:
    """World (X, Y) in metres to table-frame (x, y) in cm."""
    return (-X_m * CM_PER_M, Y_m * CM_PER_M)


def table_to_world_point(x_cm: float, y_cm: float, z_cm: float = 0.0) -> np.ndarray:
    """A table-frame point (cm, z up from the table top) as a world point p_W in metres."""
    return np.array([-x_cm / CM_PER_M, y_cm / CM_PER_M, z_cm / CM_PER_M])


def world_to_table_point(p_W) -> np.ndarray:
    """World point(s) in metres, shape (3,) or (N, 3), as table-frame (x, y, z) in cm."""
    p = np.array(p_W, dtype=float) * CM_PER_M
    p[..., 0] *= -1.0
    return p


def table_to_world_vector(dx_cm: float, dy_cm: float, dz_cm: float = 0.0) -> np.ndarray:
    """A table-frame displacement (cm) as a world displacement (m)."""
    return np.array([-dx_cm / CM_PER_M, dy_cm / CM_PER_M, dz_cm / CM_PER_M])


def yaw_table_to_world(yaw_deg: float) -> float:
    """Yaw in the table frame (degrees, CCW from above) to a rotation about world +Z (radians)."""
    return math.radians(yaw_deg)


def yaw_world_to_table(yaw_rad: float) -> float:
    """Rotation about world +Z (radians) to table-frame yaw in degrees, wrapped to (-180, 180]."""
    deg = math.degrees(yaw_rad)
    deg = (deg + 180.0) % 360.0 - 180.0
    return 180.0 if deg == -180.0 else deg
