"""What perception tells the rest of the robot about one object (issue 3). Knows no Drake.

Every number is in the table frame of docs/scene-format.md, in centimetres: x towards the robot's left,
y away from it. The estimator consumes these; it never sees the simulator's true state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# The flags perception may raise on an object instead of failing silently.
FLAG_MISSING = "missing"        # not found in either eye (fully hidden, out of view, wrong colour)
FLAG_ONE_EYE = "one_eye"        # found in one eye only: position from one eye and the table plane
FLAG_BORDER = "border"          # the region touches an image border: the object may be cut
FLAG_OCCLUDED = "occluded"      # part of the fitted silhouette is covered by another object
FLAG_MERGED = "merged"          # the region may hold two same-coloured objects touching
FLAG_POOR_FIT = "poor_fit"      # no catalogue box explains the region well
FLAGS = (FLAG_MISSING, FLAG_ONE_EYE, FLAG_BORDER, FLAG_OCCLUDED, FLAG_MERGED, FLAG_POOR_FIT)

LANDMARKS = ("left", "right", "near")


@dataclass(frozen=True)
class ObservedObject:
    """One object as perceived from the two eyes.

    Attributes:
        id: the object's id (the robot knows ids and colours, not positions).
        shape: "sprism", "bprism" or "lbar"; None when the object was not seen.
        x, y: centre of the object's footprint on the table (cm, table frame); None when missing.
        yaw_deg: yaw of the fitted box (degrees, CCW from above, in (-90, 90]); None when missing.
        size_cm: the paper's size (§3.1): the 3D length of the region's major axis, corrected for
            the same-moment ellipse's 2/sqrt(3) overestimate; None when it could not be measured.
        landmarks: action start points {"left", "right", "near"} -> (x, y) cm on the footprint
            boundary (the paper's Figure 3): "left" is the side with the largest x (a left-to-right
            tap starts there), "right" the smallest x, "near" the smallest y (pushes start there).
        flags: any of FLAGS; empty for a clean detection.
        sigma_cm: a one-sigma uncertainty of x and y (cm) the estimator can use.
        model: the catalogue model that fits best (a hint; the shape is what the paper uses).
    """

    id: str
    shape: str | None
    x: float | None
    y: float | None
    yaw_deg: float | None = None
    size_cm: float | None = None
    landmarks: dict[str, tuple[float, float]] = field(default_factory=dict)
    flags: tuple[str, ...] = ()
    sigma_cm: float = float("inf")
    model: str | None = None

    @property
    def detected(self) -> bool:
        return self.x is not None

    def to_dict(self) -> dict:
        """A JSON-ready dict (floats rounded to 0.01 cm / 0.1 degree)."""
        r = lambda v, n=2: None if v is None else round(float(v), n)  # noqa: E731
        return {
            "id": self.id, "shape": self.shape, "model": self.model,
            "x": r(self.x), "y": r(self.y), "yaw_deg": r(self.yaw_deg, 1), "size_cm": r(self.size_cm),
            "landmarks": {k: [r(v[0]), r(v[1])] for k, v in self.landmarks.items()},
            "flags": list(self.flags), "sigma_cm": r(self.sigma_cm, 3),
        }

    @staticmethod
    def missing(object_id: str) -> "ObservedObject":
        return ObservedObject(object_id, None, None, None, flags=(FLAG_MISSING,))
