"""The paper's two skill criteria (section 6.3), computed against the ground truth, which only the
evaluation reads. A closed loop calls these to fill ``motor_ok`` / ``perception_ok`` (and the
per-step lists) of its episode record, so every loop judges them the same way.

- Perceptual skills: every observed object centre and size within ±2 cm of the truth.
- Motor skills: every action's effect is one seen during exploration. An effect is the main
  object's displacement and the displacement of every other object that moved (more than the
  learner's "moved" threshold); it was seen when it lies inside the box of the true displacements
  that exploration recorded for the same action, arm, distance and shapes, widened by a margin.
  A rotation of the main object above 30° is an unseen effect too (the paper's example (ii)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from relaff_drake.actions import Action
from relaff_drake.errors import UserError
from relaff_drake.learning.model import DEFAULT_MOVED_CM

PERCEPTION_TOLERANCE_CM = 2.0
ENVELOPE_MARGIN_CM = 1.0
MAX_ROTATION_DEG = 30.0
MOVED_CM = DEFAULT_MOVED_CM  # what "the secondary moved" means to the learner, so the same here

Config = tuple[str, str, float, str]  # (kind, arm, distance, main shape)


def perception_ok(observed: dict[str, tuple], truth: dict[str, tuple],
                  tolerance_cm: float = PERCEPTION_TOLERANCE_CM) -> bool:
    """One perception snapshot judged as the paper does.

    Args:
        observed: {object id: (centre, size)} as perceived, cm (any matching lengths, e.g. centre
            (x, y) or (x, y, z), size (x, y, z)); an object not seen is simply absent.
        truth: the same for the true objects.
        tolerance_cm: the admissible error on every coordinate.
    Returns:
        True when every observed object is a true one and each coordinate is within tolerance.
    """
    for oid, (centre, size) in observed.items():
        if oid not in truth:
            return False
        t_centre, t_size = truth[oid]
        for got, want in ((centre, t_centre), (size, t_size)):
            got, want = np.asarray(got, float), np.asarray(want, float)
            if got.shape != want.shape:
                raise ValueError(f"object {oid}: observed {got.shape} vs true {want.shape} values")
            if np.any(np.abs(got - want) > tolerance_cm):
                return False
    return True


@dataclass
class EffectEnvelope:
    """The effects exploration observed: per action configuration, boxes of true displacements."""

    main: dict[Config, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    secondary: dict[tuple[Config, str], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    margin_cm: float = ENVELOPE_MARGIN_CM

    @classmethod
    def from_rows(cls, rows, margin_cm: float = ENVELOPE_MARGIN_CM) -> "EffectEnvelope":
        """From exploration rows (relaff_drake.learning.schema.ExplorationRow) that ran."""
        mains: dict = {}
        secs: dict = {}
        for r in rows:
            if not r.in_action_space or r.displX_main_true is None:
                continue
            key = (r.action, r.arm, float(r.param), r.main_shape)
            mains.setdefault(key, []).append((r.displX_main_true, r.displY_main_true))
            d = (r.displX_sec_true, r.displY_sec_true)
            if None not in d and np.hypot(*d) > MOVED_CM:
                secs.setdefault((key, r.sec_shape), []).append(d)
        if not mains:
            raise UserError("no executed exploration rows: the motor criterion needs what exploration observed")
        box = lambda pts: (np.min(pts, axis=0), np.max(pts, axis=0))  # noqa: E731
        return cls({k: box(np.array(v)) for k, v in mains.items()},
                   {k: box(np.array(v)) for k, v in secs.items()}, margin_cm)

    @classmethod
    def from_csv(cls, path: str | Path, margin_cm: float = ENVELOPE_MARGIN_CM) -> "EffectEnvelope":
        from relaff_drake.learning.schema import read_exploration_csv

        return cls.from_rows(read_exploration_csv(path), margin_cm)

    def _inside(self, b, d) -> bool:
        lo, hi = b
        d = np.asarray(d, float)
        return bool(np.all(d >= lo - self.margin_cm) and np.all(d <= hi + self.margin_cm))

    def effect_observed(self, action: Action, main_shape: str, main_displacement, others=(),
                        main_rotation_deg: float = 0.0) -> bool:
        """Whether one executed action's effect is one exploration saw.

        Args:
            action: the executed action.
            main_shape: the shape of the object acted on.
            main_displacement: its true (dx, dy), cm.
            others: (shape, (dx, dy)) of every other object; those that moved at most MOVED_CM are
                no effect.
            main_rotation_deg: the main object's true rotation.
        """
        key = (action.kind, action.arm, float(action.distance_cm), main_shape)
        if key not in self.main or abs(main_rotation_deg) > MAX_ROTATION_DEG:
            return False
        if not self._inside(self.main[key], main_displacement):
            return False
        for shape, d in others:
            if np.hypot(*d) <= MOVED_CM:
                continue
            box = self.secondary.get((key, shape))
            if box is None or not self._inside(box, d):
                return False
        return True
