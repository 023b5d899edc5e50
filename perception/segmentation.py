"""Colour segmentation of the known objects in one image, by fixed HSV thresholds around each colour.

Why HSV thresholds and not the paper's edge-detector + mean-shift segmentation: the robot is told
each object's colour, the renderer keeps a face's hue under any shading, and the probe in
docs/field-notes.md found thresholds 10x faster with the same accuracy. Shading changes value (and a
little saturation), so the test is on hue, with loose saturation and value floors.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import cv2
import numpy as np

from relaff_drake.catalogue import (MIN_HUE_SEPARATION_DEG, MIN_SEGMENTABLE_SATURATION, MIN_SEGMENTABLE_VALUE,
                                    hue_distance, segmentable)

MAX_HUE_TOL_DEG = 12.0     # widest hue band accepted around an object's hue
MIN_SATURATION = 0.35      # the table and the background are below this
MIN_VALUE = 0.12           # darker than this the hue is noise
MIN_REGION_PX = 25         # smaller connected pieces are noise, not objects
SAME_COLOUR_DEG = MIN_HUE_SEPARATION_DEG  # hues closer than this cannot be told apart


@dataclass(frozen=True)
class ColourClass:
    """The HSV band of one object colour."""

    hue_deg: float
    tol_deg: float
    min_s: float


def colour_classes(colours: dict[str, tuple[float, float, float]]) -> dict[str, ColourClass]:
    """One HSV band per object: at most MAX_HUE_TOL_DEG, and at most half-way to the nearest other
    distinguishable colour, so two objects' bands never overlap.

    Raises:
        ValueError: a colour too grey or dark for colour segmentation (a scene file cannot hold one:
            relaff_drake/scene.py refuses it).
    """
    hues = {}
    for oid, rgb in colours.items():
        if not segmentable(rgb):
            raise ValueError(f"object {oid!r}: colour {list(rgb)} is too grey or dark to segment (needs HSV "
                             f"saturation >= {MIN_SEGMENTABLE_SATURATION} and value >= {MIN_SEGMENTABLE_VALUE})")
        h, s, _ = colorsys.rgb_to_hsv(*rgb)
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


@dataclass(frozen=True)
class Region:
    """An object's pixels in one image, kept as a crop (0/1 uint8) and its top-left pixel."""

    mask: np.ndarray
    u0: int
    v0: int
    image_shape: tuple[int, int]

    @staticmethod
    def empty(image_shape) -> "Region":
        return Region(np.zeros((0, 0), np.uint8), 0, 0, tuple(image_shape[:2]))

    @property
    def area(self) -> int:
        return int(cv2.countNonZero(self.mask)) if self.mask.size else 0

    @property
    def offset(self) -> tuple[int, int]:
        return (self.u0, self.v0)

    def centroid(self) -> np.ndarray | None:
        """Mean pixel (u, v) in the full image, None when empty."""
        if not self.mask.size:
            return None
        m = cv2.moments(self.mask, binaryImage=True)
        if m["m00"] == 0:
            return None
        return np.array([m["m10"] / m["m00"] + self.u0, m["m01"] / m["m00"] + self.v0])

    def touches_border(self) -> bool:
        if not self.area:
            return False
        h, w = self.image_shape
        m = self.mask
        return bool((self.v0 == 0 and m[0].any()) or (self.u0 == 0 and m[:, 0].any())
                    or (self.v0 + m.shape[0] == h and m[-1].any())
                    or (self.u0 + m.shape[1] == w and m[:, -1].any()))

    def full(self) -> np.ndarray:
        """The region as a full-image 0/1 mask."""
        out = np.zeros(self.image_shape, np.uint8)
        if self.mask.size:
            out[self.v0:self.v0 + self.mask.shape[0], self.u0:self.u0 + self.mask.shape[1]] = self.mask
        return out


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """An RGB uint8 image as OpenCV HSV (H in [0, 180), S and V in [0, 255])."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def colour_mask(hsv: np.ndarray, cls: ColourClass) -> np.ndarray:
    """Full-image 0/255 mask of the pixels within the class's HSV band."""
    lo, hi = (cls.hue_deg - cls.tol_deg) / 2.0, (cls.hue_deg + cls.tol_deg) / 2.0
    s_lo, v_lo = int(np.ceil(cls.min_s * 255)), int(np.ceil(MIN_VALUE * 255))
    # The hue band may wrap around 0 (red).
    bands = [(lo, hi)] if 0 <= lo and hi < 180 else [(lo % 180, 180), (0, hi % 180)]
    mask = None
    for a, b in bands:
        m = cv2.inRange(hsv, (int(np.ceil(a)), s_lo, v_lo), (int(np.floor(b)), 255, 255))
        mask = m if mask is None else (mask | m)
    return mask


def coloured_box(hsv: np.ndarray) -> tuple[int, int, int, int]:
    """(u, v, w, h): the bounding box of every pixel saturated and bright enough to be an object's.

    The table, the background and the robot are grey, so this box holds the objects and nothing
    more; the per-object bands need only look inside it.
    """
    s_lo, v_lo = int(np.ceil(MIN_SATURATION * 255)), int(np.ceil(MIN_VALUE * 255))
    return cv2.boundingRect(cv2.inRange(hsv, (0, s_lo, v_lo), (180, 255, 255)))


def regions(mask: np.ndarray, offset=(0, 0), image_shape=None) -> list[Region]:
    """The connected pieces of a mask of at least MIN_REGION_PX pixels, largest first.

    Args:
        mask: a full-image mask, or a crop of one whose top-left pixel is at ``offset`` (u, v).
        image_shape: (H, W) of the full image (default: the mask's).
    """
    image_shape = tuple(mask.shape[:2] if image_shape is None else image_shape[:2])
    u, v, w, h = cv2.boundingRect(mask)
    if w == 0 or h == 0:
        return []
    crop = mask[v:v + h, u:u + w]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
    out = []
    for i in sorted(range(1, n), key=lambda i: -stats[i, cv2.CC_STAT_AREA]):
        if stats[i, cv2.CC_STAT_AREA] < MIN_REGION_PX:
            break
        x, y, ww, hh = (int(stats[i, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        piece = (labels[y:y + hh, x:x + ww] == i).astype(np.uint8)
        out.append(Region(piece, offset[0] + u + x, offset[1] + v + y, image_shape))
    return out


def union(pieces: list[Region], image_shape) -> Region:
    """One Region holding all ``pieces`` (an object split in two by an occluder is one object)."""
    pieces = [p for p in pieces if p.mask.size]
    if not pieces:
        return Region.empty(image_shape)
    if len(pieces) == 1:
        return pieces[0]
    u0 = min(p.u0 for p in pieces)
    v0 = min(p.v0 for p in pieces)
    u1 = max(p.u0 + p.mask.shape[1] for p in pieces)
    v1 = max(p.v0 + p.mask.shape[0] for p in pieces)
    m = np.zeros((v1 - v0, u1 - u0), np.uint8)
    for p in pieces:
        m[p.v0 - v0:p.v0 - v0 + p.mask.shape[0], p.u0 - u0:p.u0 - u0 + p.mask.shape[1]] |= p.mask
    return Region(m, u0, v0, tuple(image_shape[:2]))
