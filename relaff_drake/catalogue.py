"""The object catalogue of docs/scene-format.md: the five boxes of the paper, their shapes and sizes.

Sizes are (x, y, z) in centimetres at yaw 0 in the table frame. This module knows no Drake; the
SDFormat models under ``models/objects/`` are generated from it (see ``models/objects.py``).
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

SHAPES = ("sprism", "bprism", "lbar")


@dataclass(frozen=True)
class ObjectModel:
    """One entry of the catalogue."""

    name: str
    shape: str
    size_cm: tuple[float, float, float]  # (x, y, z) at yaw 0
    mass_kg: float


# Masses: painted wooden boxes of these sizes (~0.5 g/cm^3), light enough that the hand drags them
# along the whole action distance, as the paper reports for its objects (section 4.2).
CATALOGUE: dict[str, ObjectModel] = {
    m.name: m
    for m in (
        ObjectModel("sprism_a", "sprism", (4.0, 8.0, 8.0), 0.13),
        ObjectModel("sprism_b", "sprism", (4.0, 9.0, 7.5), 0.135),
        ObjectModel("bprism_a", "bprism", (4.0, 14.5, 9.0), 0.26),
        ObjectModel("bprism_b", "bprism", (4.0, 16.0, 8.0), 0.256),
        ObjectModel("lbar", "lbar", (27.0, 6.0, 5.0), 0.40),
    )
}


def model(name: str) -> ObjectModel:
    """The catalogue entry called ``name``; KeyError names the known models."""
    try:
        return CATALOGUE[name]
    except KeyError:
        raise KeyError(f"unknown model {name!r}; known models: {', '.join(CATALOGUE)}") from None


# What colour segmentation can tell apart (perception/segmentation.py, docs/field-notes.md): a colour
# needs at least this HSV saturation and value, and two objects' hues at least this far apart.
MIN_SEGMENTABLE_SATURATION = 0.4
MIN_SEGMENTABLE_VALUE = 0.2
MIN_HUE_SEPARATION_DEG = 8.0


def segmentable(rgb) -> bool:
    """Whether colour segmentation can find an object of this RGB colour: HSV saturation and value
    at least MIN_SEGMENTABLE_SATURATION and MIN_SEGMENTABLE_VALUE."""
    _, sat, val = colorsys.rgb_to_hsv(*rgb)
    return sat >= MIN_SEGMENTABLE_SATURATION and val >= MIN_SEGMENTABLE_VALUE


def hue_deg(rgb) -> float:
    """An RGB colour's HSV hue, degrees in [0, 360)."""
    return colorsys.rgb_to_hsv(*rgb)[0] * 360.0


def hue_distance(a: float, b: float) -> float:
    """How far apart two hues are around the colour wheel, degrees in [0, 180]."""
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)

# Hues ordered so that the first few objects of a scene are as far apart in hue as possible
# (colour segmentation needs MIN_HUE_SEPARATION_DEG). Red-ish hues near the table's
# wood colour are avoided. 18 entries, none closer than 15 degrees to another.
_PALETTE_HUES_DEG = (
    0, 120, 240, 60, 180, 300, 30, 150, 270, 90, 210, 330, 15, 135, 255, 195, 315, 75,
)


def palette_color(index: int) -> tuple[float, float, float]:
    """The default RGB colour (each in [0, 1]) of the ``index``-th object of a scene, by id order."""
    if index < 0 or index >= len(_PALETTE_HUES_DEG):
        raise ValueError(
            f"the default palette has {len(_PALETTE_HUES_DEG)} colours; give object {index} a 'color'"
        )
    h = _PALETTE_HUES_DEG[index] / 360.0
    return tuple(round(c, 4) for c in colorsys.hsv_to_rgb(h, 0.9, 0.9))


# The table top, in the table frame (cm). The robot stands behind the near edge (y < TABLE_Y_CM[0]).
TABLE_X_CM = (-50.0, 50.0)
TABLE_Y_CM = (5.0, 75.0)
TABLE_THICKNESS_CM = 3.0
# An object is "in the shelf" when its centre has y greater than this (the paper's section 5.1).
SHELF_Y_CM = 40.0
