"""The action vocabulary of the paper (section 4.1): parameterised taps and pushes.

    tap(Obj, Arm, D)   Arm in {left, right}; the right arm moves the object right-to-left (+x),
                       the left arm left-to-right (-x); D in cm (paper: 10 or 20).
    push(Obj, Arm, D)  Arm in {left, right, both}; away from the robot (+y); D in cm (paper: 15 or 25).
                       `both` is the simultaneous two-arm push.

The text form ``tap(o1,right,10)`` is the same term the DC programs use inside ``action(...)``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from relaff_drake.errors import UserError

ARMS = {"tap": ("left", "right"), "push": ("left", "right", "both")}
PAPER_DISTANCES_CM = {"tap": (10.0, 20.0), "push": (15.0, 25.0)}
# Distances outside this range are refused: shorter moves do not reach past contact slack, longer
# ones leave the workspace of docs/scene-format.md.
DISTANCE_RANGE_CM = (2.0, 40.0)

_ACTION_RE = re.compile(
    r"^\s*(?P<kind>[a-z]+)\s*\(\s*(?P<obj>[a-z][a-z0-9_]*)\s*,\s*(?P<arm>[a-z]+)\s*,\s*"
    r"(?P<d>[-+]?\d+(?:\.\d+)?)\s*\)\s*$"
)


@dataclass(frozen=True, order=True)
class Action:
    kind: str  # "tap" | "push"
    obj: str  # object id
    arm: str  # "left" | "right" | "both"
    distance_cm: float

    def __str__(self) -> str:
        d = self.distance_cm
        return f"{self.kind}({self.obj},{self.arm},{int(d) if float(d).is_integer() else d})"

    @property
    def direction(self) -> tuple[float, float]:
        """Unit direction of the hand's stroke in the table frame (x left, y away)."""
        if self.kind == "push":
            return (0.0, 1.0)
        return (1.0, 0.0) if self.arm == "right" else (-1.0, 0.0)

    @property
    def arms_used(self) -> tuple[str, ...]:
        return ("left", "right") if self.arm == "both" else (self.arm,)


def parse_action(text: str) -> Action:
    """``tap(o1,right,10)`` -> Action; UserError says what is wrong with the text."""
    m = _ACTION_RE.match(text)
    if not m:
        raise UserError(f"cannot read action {text!r}: expected KIND(OBJECT,ARM,DISTANCE), e.g. tap(o1,right,10)")
    kind, obj, arm, d = m["kind"], m["obj"], m["arm"], float(m["d"])
    if kind not in ARMS:
        raise UserError(f"action {text!r}: unknown action {kind!r}; known: {', '.join(ARMS)}")
    if arm not in ARMS[kind]:
        raise UserError(f"action {text!r}: {kind} takes arm {' or '.join(ARMS[kind])}, not {arm!r}")
    lo, hi = DISTANCE_RANGE_CM
    if not lo <= d <= hi:
        raise UserError(f"action {text!r}: distance {d:g} cm is outside [{lo:g}, {hi:g}] cm")
    return Action(kind, obj, arm, d)


def paper_actions(object_ids) -> list[Action]:
    """The paper's repertoire on each object: 4 taps, 6 pushes (before applicability)."""
    out = []
    for o in object_ids:
        for kind in ("tap", "push"):
            for arm in ARMS[kind]:
                for d in PAPER_DISTANCES_CM[kind]:
                    out.append(Action(kind, o, arm, d))
    return out
