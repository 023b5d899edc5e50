"""Fault specifications for `relaff eval --faults` (issue 7, item 5): the world made harder than
the model, so we see how success degrades and that the loop never crashes under it.

    perception-noise=SIGMA   extra Gaussian noise on every perceived centre and size, cm (>= 0)
    friction=+-R             each object's friction scaled by a factor drawn from [1-R, 1+R]
                             (0 <= R < 1; written +-0.3, ±0.3 or ±30%)
    missed-detection=P       each object is left out of each perception snapshot with probability P
    action-noise=SIGMA       Gaussian perturbation of the hand's trajectory waypoints, cm (>= 0)

The episode function receives a `Faults` and applies it with the methods below, which fix what
each fault means; it passes a generator seeded from the episode's seed, so a faulty run is as
reproducible as a clean one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields

import numpy as np

from relaff_drake.errors import UserError

_KEYS = {
    "perception-noise": "perception_noise_cm",
    "friction": "friction_range",
    "missed-detection": "missed_detection",
    "action-noise": "action_noise_cm",
}


@dataclass(frozen=True)
class Faults:
    """What the world does differently from the model. All zero: the clean evaluation."""

    perception_noise_cm: float = 0.0
    friction_range: float = 0.0
    missed_detection: float = 0.0
    action_noise_cm: float = 0.0

    @property
    def clean(self) -> bool:
        return all(getattr(self, f.name) == 0.0 for f in fields(self))

    def to_dict(self) -> dict:
        return asdict(self)

    def single(self) -> tuple[str, float] | None:
        """(spec key, size) when exactly one fault is on, e.g. ("action-noise", 1.0); else None."""
        on = [(key, getattr(self, name)) for key, name in _KEYS.items() if getattr(self, name)]
        return on[0] if len(on) == 1 else None

    # ---- applying the faults (the episode function calls these) ---------------------------------
    def friction_factors(self, object_ids: Iterable[str], rng: np.random.Generator) -> dict[str, float]:
        """A friction multiplier per object, uniform in [1 - R, 1 + R] (1 everywhere when R = 0)."""
        r = self.friction_range
        return {oid: float(rng.uniform(1 - r, 1 + r)) if r else 1.0 for oid in object_ids}

    def detected(self, rng: np.random.Generator) -> bool:
        """Whether one object shows in one perception snapshot (False with probability P)."""
        return not (self.missed_detection and rng.random() < self.missed_detection)

    def perturb_observation(self, centre_cm, size_cm, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A perceived centre and size (cm) with independent N(0, SIGMA^2) noise on every coordinate."""
        c, s = np.asarray(centre_cm, dtype=float), np.asarray(size_cm, dtype=float)
        if not self.perception_noise_cm:
            return c, s
        return (c + rng.normal(0, self.perception_noise_cm, c.shape),
                s + rng.normal(0, self.perception_noise_cm, s.shape))

    def perturb_waypoints(self, points_cm, rng: np.random.Generator) -> np.ndarray:
        """Hand waypoints (N, 2 or 3), cm, each moved by independent N(0, SIGMA^2) per coordinate."""
        p = np.asarray(points_cm, dtype=float)
        if not self.action_noise_cm:
            return p
        return p + rng.normal(0, self.action_noise_cm, p.shape)

    @classmethod
    def from_dict(cls, data: dict) -> "Faults":
        return cls(**{f.name: float(data.get(f.name, 0.0)) for f in fields(cls)})

    def __str__(self) -> str:
        """The canonical spec text, e.g. ``perception-noise=1,friction=±0.3``; ``none`` when clean."""
        parts = []
        for key, name in _KEYS.items():
            v = getattr(self, name)
            if v:
                parts.append(f"{key}={'±' if key == 'friction' else ''}{v:g}")
        return ",".join(parts) or "none"


def _value(key: str, text: str) -> float:
    raw = text.strip()
    if key == "friction":
        for prefix in ("±", "+-", "+/-"):
            if raw.startswith(prefix):
                raw = raw[len(prefix):]
                break
    percent = raw.endswith("%")
    if percent:
        raw = raw[:-1]
    try:
        v = float(raw)
    except ValueError:
        raise UserError(f"--faults: {key}={text!r}: not a number") from None
    if percent:
        v /= 100.0
    if not math.isfinite(v) or v < 0:
        raise UserError(f"--faults: {key}={text!r}: must be a finite number >= 0")
    if key == "friction" and v >= 1:
        raise UserError(f"--faults: friction=±{v:g}: the range must be below 1 (friction stays positive)")
    if key == "missed-detection" and v > 1:
        raise UserError(f"--faults: missed-detection={text!r}: a probability is at most 1")
    return v


def parse_faults(spec: str | None) -> Faults:
    """``perception-noise=1,friction=±0.3`` -> Faults; None, '' or 'none' -> no faults.

    Raises:
        UserError: naming the bad entry and the reason (unknown key, repeated key, bad value).
    """
    if spec is None or spec.strip().lower() in ("", "none"):
        return Faults()
    values: dict[str, float] = {}
    for entry in spec.split(","):
        if "=" not in entry:
            raise UserError(f"--faults: {entry.strip()!r}: expected KEY=VALUE; keys: {', '.join(_KEYS)}")
        key, text = (s.strip() for s in entry.split("=", 1))
        if key not in _KEYS:
            raise UserError(f"--faults: unknown fault {key!r}; known: {', '.join(_KEYS)}")
        if _KEYS[key] in values:
            raise UserError(f"--faults: {key} is given twice")
        values[_KEYS[key]] = _value(key, text)
    return Faults(**values)
