"""The four goals of docs/scene-format.md as plain Python predicates over table-frame positions (cm).

This is the harness's own statement of the goals, independent of the DC goal library
(`planning/goals/goal*.dc`): the scene generator uses it to keep only starting configurations in
which the goal does not hold yet, and a test checks that the DC clauses agree with it.

    near(A, B):   centre distance < 10 cm (A != B)
    inshelf(A):   y(A) > 40 cm (SHELF_Y_CM)
    left(A, B):   x(A) > x(B)  (x is towards the robot's left)

    1. any two objects near each other;
    2. all sprism to the left of all bprism (holds vacuously when either shape is absent);
    3. a sprism and a bprism both in the shelf, the sprism left of the bprism;
    4. all objects in the shelf, all sprism left of all bprism.
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple

from relaff_drake.catalogue import SHELF_Y_CM
from relaff_drake.scene import GOALS, Scene

NEAR_CM = 10.0


class Placed(NamedTuple):
    """An object as the goals see it: its shape and centre (cm, table frame)."""

    shape: str
    x: float
    y: float


def placed(scene: Scene) -> list[Placed]:
    """The scene's objects as Placed tuples."""
    return [Placed(o.shape, o.x, o.y) for o in scene.objects]


def near(a: Placed, b: Placed) -> bool:
    return math.hypot(a.x - b.x, a.y - b.y) < NEAR_CM


def inshelf(a: Placed) -> bool:
    return a.y > SHELF_Y_CM


def left(a: Placed, b: Placed) -> bool:
    return a.x > b.x


def _of_shape(objs: Iterable[Placed], shape: str) -> list[Placed]:
    return [o for o in objs if o.shape == shape]


def goal1(objs: list[Placed]) -> bool:
    return any(near(a, b) for i, a in enumerate(objs) for b in objs[i + 1:])


def goal2(objs: list[Placed]) -> bool:
    return all(left(s, b) for s in _of_shape(objs, "sprism") for b in _of_shape(objs, "bprism"))


def goal3(objs: list[Placed]) -> bool:
    return any(inshelf(s) and inshelf(b) and left(s, b)
               for s in _of_shape(objs, "sprism") for b in _of_shape(objs, "bprism"))


def goal4(objs: list[Placed]) -> bool:
    return all(inshelf(o) for o in objs) and goal2(objs)


_GOALS = {1: goal1, 2: goal2, 3: goal3, 4: goal4}


def goal_holds(goal: int, objs: Scene | list[Placed]) -> bool:
    """Whether goal 1-4 holds for a scene (or a list of Placed objects)."""
    if goal not in _GOALS:
        raise ValueError(f"goal must be one of {list(GOALS)}, got {goal!r}")
    if isinstance(objs, Scene):
        objs = placed(objs)
    return _GOALS[goal](list(objs))
