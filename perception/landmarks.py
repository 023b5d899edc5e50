"""The landmark points of the paper's Figure 3, where the motor skills start their actions.

The paper reads them off the segmented image (and estimates the side it cannot see). We have the
fitted footprint of the box on the table, so each point is where a ray from the footprint's centre
leaves the footprint: "left" along +x (a left-arm tap, moving left-to-right, starts there),
"right" along -x (right-arm taps), "near" along -y (pushes away from the robot).
"""

from __future__ import annotations

import math

DIRECTIONS = {"left": (1.0, 0.0), "right": (-1.0, 0.0), "near": (0.0, -1.0)}


def landmarks(x: float, y: float, yaw_deg: float, sx: float, sy: float) -> dict[str, tuple[float, float]]:
    """Landmark points (cm, table frame) of a box footprint of size (sx, sy) centred at (x, y).

    Args:
        x, y: footprint centre (cm).
        yaw_deg: the box's yaw (degrees, CCW from above; see scene.footprint_corners).
        sx, sy: the footprint's size along the box's own x and y axes (cm).
    """
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    # The box's axes in the table frame (the same rotation as scene.footprint_corners).
    ax, ay = (c, -s), (s, c)
    out = {}
    for name, (dx, dy) in DIRECTIONS.items():
        # Distance along the ray to the nearest of the two slab boundaries.
        t = math.inf
        for (ux, uy), half in ((ax, sx / 2.0), (ay, sy / 2.0)):
            proj = abs(dx * ux + dy * uy)
            if proj > 1e-12:
                t = min(t, half / proj)
        out[name] = (x + t * dx, y + t * dy)
    return out
