"""Exploration rows drawn from a known LCG: the ground truth for testing the learner.

Each action has a main-object Gaussian per axis and, per shape pair, a box region where the
secondary moves by a linear Gaussian in (distX, distY); outside it the secondary stays (up to the
perception noise, added to the "perceived" columns only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relaff_drake.catalogue import CATALOGUE
from relaff_drake.learning.geometry import frame_for
from relaff_drake.learning.schema import ExplorationRow

# Equation 1 of the paper: tap(10), right arm, two small prisms.
EQUATION_1 = (7.05, 0.57, 0.02, 0.41)


@dataclass(frozen=True)
class TrueAction:
    """The generating model of one action: (mean, variance) of the main per axis; the secondary's
    (c0, cx, cy, variance) per axis, the same for every shape pair; the region is the geometric prior
    of each pair (so it is known exactly)."""

    kind: str
    param: float
    arm: str
    main_x: tuple[float, float]
    main_y: tuple[float, float]
    sec_x: tuple[float, float, float, float]
    sec_y: tuple[float, float, float, float]

    def region(self, main_shape: str, sec_shape: str) -> tuple[tuple[float, float], tuple[float, float]]:
        f = frame_for(self.kind, main_shape, sec_shape)
        (ou, su), (ov, sv) = f.axis_maps()
        u, v = (ou, ou + su * self.param), (ov - sv, ov + sv)
        return (u, v) if self.kind == "tap" else (v, u)


TAP10 = TrueAction("tap", 10, "right", (10.3, 0.52), (-0.5, 0.3), EQUATION_1, (-0.8, 0.05, -0.1, 0.3))
PUSH15 = TrueAction("push", 15, "right", (0.4, 0.35), (14.6, 0.6), (0.2, 0.05, 0.02, 0.3), (9.0, 0.03, 0.4, 0.5))


def synthetic_rows(true: TrueAction, n: int, seed: int, pairs=(("sprism_a", "sprism_a"),),
                   perception_sd: float = 0.0, first_episode: int = 0) -> list[ExplorationRow]:
    """``n`` executed rows of action ``true`` on the given (main model, secondary model) pairs, cycled.

    Positions: the main at (0, 40); the secondary uniformly around it (about half inside the region),
    never overlapping the main.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        mm, sm = pairs[i % len(pairs)]
        ms, ss = CATALOGUE[mm].shape, CATALOGUE[sm].shape
        (x_lo, x_hi), (y_lo, y_hi) = true.region(ms, ss)
        half_x = (CATALOGUE[mm].size_cm[0] + CATALOGUE[sm].size_cm[0]) / 2
        half_y = (CATALOGUE[mm].size_cm[1] + CATALOGUE[sm].size_cm[1]) / 2
        while True:
            dx = rng.uniform(min(x_lo, -half_x) - 6, x_hi + 6)
            dy = rng.uniform(min(y_lo, -half_y) - 6, y_hi + 6)
            if abs(dx) >= half_x or abs(dy) >= half_y:
                break
        mx = rng.normal(true.main_x[0], np.sqrt(true.main_x[1]))
        my = rng.normal(true.main_y[0], np.sqrt(true.main_y[1]))
        if x_lo < dx < x_hi and y_lo < dy < y_hi:
            sx = rng.normal(true.sec_x[0] + true.sec_x[1] * dx + true.sec_x[2] * dy, np.sqrt(true.sec_x[3]))
            sy = rng.normal(true.sec_y[0] + true.sec_y[1] * dx + true.sec_y[2] * dy, np.sqrt(true.sec_y[3]))
        else:
            sx = sy = 0.0
        noise = rng.normal(0.0, perception_sd, 6) if perception_sd else np.zeros(6)
        rows.append(ExplorationRow(
            episode=first_episode + i, seed=seed, main_id="o1", main_model=mm, main_shape=ms,
            sec_id="o2", sec_model=sm, sec_shape=ss, action=true.kind, arm=true.arm, param=float(true.param),
            main_x=0.0, main_y=40.0, sec_x=dx, sec_y=40.0 + dy,
            distX=dx + noise[0], distY=dy + noise[1], distX_true=dx, distY_true=dy, in_action_space=True,
            displX_main=mx + noise[2], displY_main=my + noise[3], displX_sec=sx + noise[4], displY_sec=sy + noise[5],
            displX_main_true=mx, displY_main_true=my, displX_sec_true=sx, displY_sec_true=sy,
        ))
    return rows
