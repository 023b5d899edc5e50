"""The paper's examples as fixtures, on both engines (vectorised with many samples, reference with
fewer). Tolerances are ~4 standard errors of the Monte-Carlo estimate."""

from pathlib import Path

import numpy as np
import pytest

from relaff_drake.dc import Program, ReferenceEngine, VectorEngine, expectation, probability
from relaff_drake.scene import parse_scene

FIX = Path(__file__).parent / "fixtures" / "dc"


def scene(*objs):
    return parse_scene({"frame": "table", "objects": [
        {"id": i, "model": m, "x": x, "y": y} for i, m, x, y in objs]}, "<test scene>")


def tap_program(*objs) -> Program:
    p = Program.from_file(FIX / "tap_model.dc")
    p.add_scene(scene(*objs))
    return p


TABLE3 = (("or", "sprism_a", -10.11, 42.70), ("ol", "sprism_b", -3.17, 44.60))


def test_push_displacement_tail_probability():
    # displ(o1) ~ N(3, variance 1): P(displ > 6) = 1 - Phi(3) = 0.00135
    p = Program.from_file(FIX / "push_displ.dc")
    pv = probability(VectorEngine(p), "displ(o1) ~= D, D > 6", n=400_000, seed=1)
    assert abs(pv - 0.00135) < 4 * np.sqrt(0.00135 / 400_000)
    # the reference agrees on a wider event (its samples are slow)
    pr = probability(ReferenceEngine(p), "displ(o1) ~= D, D > 4", n=3000, seed=2)
    assert abs(pr - 0.158655) < 4 * np.sqrt(0.16 * 0.84 / 3000)


def test_gaussian_second_argument_is_the_variance():
    p = Program.from_text("x ~ gaussian(0, 4).")
    eng = VectorEngine(p)
    ps = eng.prior(200_000, np.random.default_rng(0))
    x, _ = eng.get(ps, "x")
    assert abs(x.std() - 2.0) < 0.02


@pytest.mark.parametrize("engine_cls,n", [(VectorEngine, 100_000), (ReferenceEngine, 800)])
def test_table3_right_tap_main_object(engine_cls, n):
    # Table 3: coordX(o_r) goes from -10.11 to -10.11 + 10.33 = 0.22
    eng = engine_cls(tap_program(*TABLE3))
    e = expectation(eng, "coordX(or):t", n=n, seed=3, actions=["tap(or,right,10)"])
    assert abs(e - 0.22) < 4 * np.sqrt(0.52 / n)


@pytest.mark.parametrize("engine_cls,n", [(VectorEngine, 100_000), (ReferenceEngine, 800)])
def test_equation1_secondary_object(engine_cls, n):
    # o_l is within approx_ok of o_r: displX ~ N(7.05 + 0.57 DX + 0.02 DY, 0.41)
    eng = engine_cls(tap_program(*TABLE3))
    dx, dy = -3.17 - -10.11, 44.60 - 42.70
    want = -3.17 + 7.05 + 0.57 * dx + 0.02 * dy
    e = expectation(eng, "coordX(ol):t", n=n, seed=4, actions=["tap(or,right,10)"])
    assert abs(e - want) < 4 * np.sqrt(0.41 / n)
    # y is untouched by a tap: the frame rule for coordY
    assert expectation(eng, "coordY(ol):t", n=200, seed=5, actions=["tap(or,right,10)"]) == pytest.approx(44.60)


def test_left_arm_mirror():
    # tap(ol, left, 10): main -10.33; secondary or at DX = -6.94 gets -7.05 + 0.57 DX - 0.02 DY
    eng = VectorEngine(tap_program(*TABLE3))
    dx, dy = -10.11 - -3.17, 42.70 - 44.60
    assert expectation(eng, "coordX(ol):t", n=50_000, seed=6, actions=["tap(ol,left,10)"]) == pytest.approx(-3.17 - 10.33, abs=0.03)
    want = -10.11 + (-7.05 + 0.57 * dx - 0.02 * dy)
    assert expectation(eng, "coordX(or):t", n=50_000, seed=7, actions=["tap(ol,left,10)"]) == pytest.approx(want, abs=0.03)


def test_frame_rule_keeps_far_objects_in_place():
    # o3 is 30 cm away: approx_ok fails, no displX(o3) is defined, the \+ frame rule copies coordX
    eng = VectorEngine(tap_program(*TABLE3, ("o3", "sprism_a", 25.0, 30.0)))
    rng = np.random.default_rng(8)
    ps = eng.step(eng.prior(1000, rng), "tap(or,right,10)", rng)
    x, d = eng.get(ps, "coordX(o3):t")
    assert d.all() and np.all(x == 25.0)
    ok, _ = eng.holds(ps, "displX(o3):t ~= _", rng)
    assert not ok.any()


def test_occluded_and_applicable():
    # o2 stands in front of o1 (smaller y, within 10 cm in x): o1 is possibly occluded
    p = tap_program(("o1", "sprism_a", 0.0, 50.0), ("o2", "bprism_a", 5.0, 30.0), ("o3", "sprism_b", -25.0, 45.0))
    for eng in (VectorEngine(p), ReferenceEngine(p)):
        rng = np.random.default_rng(0)
        ps = eng.prior(3, rng)
        occ = [eng.holds(ps, f"occluded({o}):t", rng)[0].all() for o in ("o1", "o2", "o3")]
        assert occ == [True, False, False]
    eng = VectorEngine(p)
    rng = np.random.default_rng(0)
    names, m = eng.applicable(eng.prior(4, rng), "applicable(A):t", rng)
    got = {n for n, col in zip(names, m.T) if col.all()}
    assert got == {"tap(o3,right,10)", "tap(o3,left,10)", "push(o2,right,15)", "push(o3,right,15)"}
    assert "tap(o1,right,10)" in names and not m[:, names.index("tap(o1,right,10)")].any()
    # columns in a given order, unknown actions all False
    names2, m2 = eng.applicable(eng.prior(2, rng), "applicable(A):t", rng, actions=["push(o3,right,15)", "tap(o2,left,10)"])
    assert names2 == ["push(o3,right,15)", "tap(o2,left,10)"] and m2[:, 0].all() and not m2[:, 1].any()


def test_goal_clauses_left_inshelf_near():
    p = tap_program(("s1", "sprism_a", 7.0, 42.0), ("b1", "bprism_a", 2.0, 35.0), ("s2", "sprism_b", -20.0, 45.0))
    for eng in (VectorEngine(p), ReferenceEngine(p)):
        rng = np.random.default_rng(0)
        ps = eng.prior(2, rng)
        h = lambda body: bool(eng.holds(ps, body, rng)[0].all())  # noqa: E731
        assert h("left(s1, b1):t") and not h("left(b1, s1):t")
        assert h("inshelf(s1):t") and not h("inshelf(b1):t")
        assert h("near(s1, b1):t") and h("near(b1, s1):t") and not h("near(s1, s2):t")  # 5^2 + 7^2 < 100
        assert not h("near(s1, s1):t")
        assert not h("goal:t")  # s2 is right of b1


@pytest.mark.parametrize("engine_cls,n", [(VectorEngine, 100_000), (ReferenceEngine, 2000)])
def test_equation1_query_with_continuous_evidence(engine_cls, n):
    # Mu = 7.05 + 0.57 * 7 + 0.02 * 2 = 11.08, variance 0.41: P(displX > 11) = Phi(0.08 / 0.6403) = 0.5497
    eng = engine_cls(Program.from_file(FIX / "equation1.dc"))
    ev = ["distX(o1, o2) ~= 7", "distY(o1, o2) ~= 2"]
    p = probability(eng, "displX(o2) ~= D, D > 11", ev, n=n, seed=9)
    assert abs(p - 0.5497) < 4 * np.sqrt(0.25 / n)
    assert probability(eng, "displX(o2) ~= D, D > 5", ev, n=n, seed=10) == pytest.approx(1.0)
    # out of approx_ok's range the secondary object is not displaced at all
    assert probability(eng, "displX(o2) ~= _", ["distX(o1, o2) ~= 16", "distY(o1, o2) ~= 2"], n=200, seed=11) == 0.0
