"""Colour segmentation of the known objects in one image, by fixed HSV thresholds around each colour.

Why HSV thresholds and not the paper's edge-detector + mean-shift segmentation: the robot is told
each object's colour, the renderer keeps a face's hue under any shading, and the probe in
field-notes.md found thresholds 10x faster with the same accuracy. Shading changes value (and a
little saturation), so the test is on hue, with loose saturation and value floors.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import cv2
import numpy as np

MAX_HUE_TOL_DEG = 12.0     # widest hue band accepted around an object's hue
MIN_SATURATION = 0.35      # the table and the background are below this
MIN_VALUE = 0.12           # darker than this the hue is noise
MIN_REGION_PX = 25         # smaller connected pieces are noise, not objects
SAME_COLOUR_DEG = 8.0      # hues closer than this cannot be told apart (field-notes.md)


@dataclass(frozen=True)
class ColourClass:
    """The HSV band of one object colour."""

    hue_deg: float
    tol_deg: float
    min_s: float


def hue_deg(rgb) -> float:
    return colorsys.rgb_to_hsv(*rgb)[0] * 360.0


def hue_distance(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def colour_classes(colours: dict[str, tuple[float, float, float]]) -> dict[str, ColourClass]:
    """One HSV band per object: at most MAX_HUE_TOL_DEG, and at most half-way to the nearest other
    distinguishable colour, so two objects' bands never overlap.

    Raises:
        ValueError: a colour too grey for colour segmentation (saturation below 0.4).
    """
    hues = {}
    for oid, rgb in colours.items():
        h, s, v = colorsys.rgb_to_hsv(*rgb)
        if s < 0.4 or v < 0.2:
            raise ValueError(f"object {oid!r}: colour {list(rgb)} is too grey or dark to segment "
                             "(needs HSV saturation >= 0.4 and value >= 0.2)")
        hues[oid] = (h * 360.0, s)
    classes = {}
    for oid, (h, s) in hues.items():
        tol = MAX_HUE_TOL_DEG
        for other, (h2, _) in hues.items():
            d = hue_distance(h, h2)
            if other != oid and d >= SAME_COLOUR_DEG:
                tol = min(tol, d / 2.0)
        classes[oid] = ColourClass(h, tol, max(MIN_SATURATION, 0.5 * s))
    return classes


def same_colour_groups(classes: dict[str, ColourClass]) -> list[list[str]]:
    """Objects whose hues are closer than SAME_COLOUR_DEG (one colour region may hold any of them)."""
    groups: list[list[str]] = []
    for oid in classes:
        for g in groups:
            if any(hue_distance(classes[oid].hue_deg, classes[o].hue_deg) < SAME_COLOUR_DEG for o in g):
                g.append(oid)
                break
        else:
            groups.append([oid])
    return groups


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """An RGB uint8 image as OpenCV HSV (H in [0, 180), S and V in [0, 255])."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def colour_mask(hsv: np.ndarray, cls: ColourClass) -> np.ndarray:
    """uint8 mask (0/1) of the pixels within the class's HSV band, small specks removed."""
    lo, hi = (cls.hue_deg - cls.tol_deg) / 2.0, (cls.hue_deg + cls.tol_deg) / 2.0
    s_lo, v_lo = int(np.ceil(cls.min_s * 255)), int(np.ceil(MIN_VALUE * 255))
    # The hue band may wrap around 0 (red).
    bands = [(lo, hi)] if 0 <= lo and hi < 180 else [(lo % 180, 180), (0, hi % 180)]
    mask = np.zeros(hsv.shape[:2], np.uint8)
    for a, b in bands:
        mask |= cv2.inRange(hsv, (int(np.ceil(a)), s_lo, v_lo), (int(np.floor(b)), 255, 255))
    return remove_specks(mask)


def remove_specks(mask: np.ndarray) -> np.ndarray:
    """Drop connected pieces smaller than MIN_REGION_PX; returns a 0/1 uint8 mask."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = np.zeros(n, np.uint8)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= MIN_REGION_PX
    return keep[labels]


def components(mask: np.ndarray) -> list[np.ndarray]:
    """The connected regions (0/1 uint8 masks) of ``mask``, largest first."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    order = sorted(range(1, n), key=lambda i: -stats[i, cv2.CC_STAT_AREA])
    return [(labels == i).astype(np.uint8) for i in order]
