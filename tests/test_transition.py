"""models/affordances/transition.dc, the hand-checked state transition every learned program
includes: frame rules, boxes that do not pass through one another, sweeping paddles."""

from pathlib import Path

import numpy as np
import pytest

from relaff_drake.dc import Program, ReferenceEngine, VectorEngine
from relaff_drake.scene import parse_scene

TRANSITION = Path(__file__).resolve().parents[1] / "models" / "affordances" / "transition.dc"

# Deterministic effects, so every check is exact: the acted-on object moves 20 cm along its stroke,
# and a secondary moves only where a clause below says so.
EFFECTS = f"""
:- include('{TRANSITION}').
displX(M):t ~ val(20) := action(tap(M, right, 20)).
displX(M):t ~ val(-20) := action(tap(M, left, 20)).
displY(M):t ~ val(20) := action(push(M, right, 20)).
{{secondary}}
"""


def stepped(objects, action, secondary="", engine=VectorEngine, n=3):
    """(engine, particles, generator): ``n`` particles of the scene after ``action``."""
    p = Program.from_text(EFFECTS.format(secondary=secondary))
    p.add_scene(parse_scene({"frame": "table", "objects": [
        {"id": i, "model": m, "x": x, "y": y} for i, m, x, y in objects]}, "<test scene>"))
    eng = engine(p)
    rng = np.random.default_rng(0)
    return eng, eng.step(eng.prior(n, rng), action, rng), rng


def after(objects, action, secondary="", engine=VectorEngine):
    """The coordinates (x, y) of every object after ``action``."""
    eng, ps, rng = stepped(objects, action, secondary, engine)
    out = {}
    for oid, *_ in objects:
        vals = []
        for axis in ("X", "Y"):
            if engine is VectorEngine:
                v, d = eng.get(ps, f"coord{axis}({oid}):t")
            else:
                v, d, _ = eng.value(ps, f"coord{axis}({oid}):t", rng)
            assert d.all()
            vals.append(float(v[0]))
        out[oid] = tuple(vals)
    return out


@pytest.mark.parametrize("engine", [VectorEngine, ReferenceEngine])
def test_a_prism_struck_face_on_is_pushed_ahead_to_touching(engine):
    # o1 (4 cm wide) tapped 20 cm right from x = 0 to 20; o2 10 cm ahead, 5 cm aside: its centre lies
    # across o1's 8-cm face (half the longer face, bprism 15.25 / 2 = 7.6). No clause moves o2, so
    # without the rule it would stay at 10, inside o1; it ends touching it: 20 + (4 + 4) / 2.
    objs = [("o1", "sprism_a", 0.0, 40.0), ("o2", "bprism_a", 10.0, 45.0)]
    got = after(objs, "tap(o1,right,20)", engine=engine)
    assert got["o1"] == (20.0, 40.0)
    assert got["o2"] == pytest.approx((24.0, 45.0))
    # the left arm's tap, mirrored
    objs = [("o1", "sprism_a", 0.0, 40.0), ("o2", "sprism_b", -10.0, 42.0)]
    assert after(objs, "tap(o1,left,20)", engine=engine)["o2"] == pytest.approx((-24.0, 42.0))


def test_a_push_carries_the_prism_ahead_of_it():
    # a push moves +y: o2 in front of o1 (larger y), centres 1 cm apart in x (< half of 4 cm)
    objs = [("o1", "bprism_b", 0.0, 30.0), ("o2", "sprism_a", 1.0, 45.0)]
    got = after(objs, "push(o1,right,20)")
    assert got["o1"] == (0.0, 50.0)
    assert got["o2"] == pytest.approx((1.0, 50.0 + (15.25 + 8.5) / 2))


def test_a_secondary_the_clauses_take_further_keeps_its_own_displacement():
    # the rule only keeps the struck box from ending nearer than touching
    objs = [("o1", "sprism_a", 0.0, 40.0), ("o2", "sprism_a", 10.0, 41.0)]
    far = "displX(S):t ~ val(30) := action(tap(M, right, 20)), object(S), S \\= M."
    assert after(objs, "tap(o1,right,20)", far)["o2"] == pytest.approx((40.0, 41.0))


def test_what_the_rule_leaves_to_the_clauses():
    # behind the stroke; corner to corner (footprints overlap across the stroke by 1.5 cm, but
    # neither centre is across the other's face); a bar (it turns): all stay where no clause moves them
    cases = [
        [("o1", "sprism_a", 0.0, 40.0), ("o2", "sprism_a", -10.0, 40.0)],
        [("o1", "sprism_a", 0.0, 40.0), ("o2", "sprism_a", 10.0, 47.0)],
        [("o1", "sprism_a", 0.0, 40.0), ("o2", "lbar", 25.0, 40.0)],
        [("o1", "lbar", 0.0, 40.0), ("o2", "sprism_a", 20.0, 40.0)],
    ]
    for objs in cases:
        got = after(objs, "tap(o1,right,20)")
        assert got["o2"] == (objs[1][2], objs[1][3]), objs
    # and an object not ahead along a push (beside it, 5 cm off in x) keeps its place
    objs = [("o1", "sprism_a", 0.0, 30.0), ("o2", "sprism_a", 5.0, 40.0)]
    assert after(objs, "push(o1,right,20)")["o2"] == (5.0, 40.0)


def test_a_push_sweeps_what_lies_beside_it_in_the_paddles_travel():
    # a right-arm push's paddle reaches 11 cm to the object's -x side: o2, 8 cm to that side with its
    # back face 3 cm in front of o1's, is carried forward, its back face about level with o1's after
    # the push (50 - 8.5 / 2) or beyond (swept_to/1: mean 1.87 cm, sd 6.35); o3 on the +x side, out of
    # the paddle's 3 cm there, and o4 beyond the paddle's travel stay.
    objs = [("o1", "sprism_a", 0.0, 30.0), ("o2", "sprism_a", -8.0, 33.0), ("o3", "sprism_a", 8.0, 33.0),
            ("o4", "sprism_a", -30.0, 60.0)]
    eng, ps, _ = stepped(objs, "push(o1,right,20)", n=20_000)
    y2, _ = eng.get(ps, "coordY(o2):t")
    level = 50.0 - 8.5 / 2 + 8.5 / 2  # its centre with its back face level with o1's
    assert np.mean(y2 > 33.0 + 1.5) > 0.99
    assert np.median(y2 - level) == pytest.approx(1.87, abs=0.2)
    assert y2.min() >= 33.0  # never behind where it stood
    for oid, y0 in (("o3", 33.0), ("o4", 60.0)):
        y, _ = eng.get(ps, f"coordY({oid}):t")
        assert np.all(y == y0), oid
    x2, _ = eng.get(ps, "coordX(o2):t")  # and a little aside: sd 2.43 cm
    assert x2.mean() == pytest.approx(-8.0, abs=0.1) and x2.std() == pytest.approx(2.43, abs=0.1)
