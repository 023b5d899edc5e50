"""Template plans: a mixed step runs one plan for all actions of one template (functor and main
object, the other arguments per particle). They must give what one plan per action gives: the same
values on deterministic programs, the same distributions on random ones."""

from pathlib import Path

import numpy as np
import pytest

from relaff_drake.dc import DCError, Program, VectorEngine
from relaff_drake.dc import vectorized

# the engine picks a template only where its cost model says it pays; these tests exercise the
# template path itself, so they make particles free (op counts alone decide)
@pytest.fixture
def templates_whenever_fewer_ops(monkeypatch):
    monkeypatch.setattr(vectorized, "RUN_PARTICLES", 1e12)

FIXTURES = Path(__file__).parent / "fixtures"


def _engines(text_or_program, actions):
    p = Program.from_text(text_or_program) if isinstance(text_or_program, str) else text_or_program
    return VectorEngine(p, actions=actions), VectorEngine(p, actions=actions, templates=False)


def _template_keys(eng):
    return [k for k in eng._plans if k[0] == "tstep"]


def _runs_a_template(eng, ps, acts):
    """Whether a step of ``ps`` with ``acts`` runs some template plan (the engine's choice by cost)."""
    _unit, plans = eng._step_units(np.asarray(acts), frozenset(), eng._full_rows(ps))
    return any(values is not None for _plan, values in plans)


# every clause kind a template must turn into masks: a constant argument (right), a variable one (D)
# in arithmetic, in a comparison, in a static fact and in a same-time clause; a negated action literal
DETERMINISTIC = """
obj(a). obj(b).
gain(left, -1). gain(right, 1).
x(O):0 ~ val(0) := obj(O).
shift(O):t ~ val(V) := action(move(O, Arm, D)), gain(Arm, G), V is G * D.
x(O):t+1 ~ val(Y) := x(O):t ~= X, shift(O):t ~= S, Y is X + S.
x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ shift(O):t ~= _.
far:t+1 := action(move(_, right, D)), D > 15.
still(O):t+1 := obj(O), \\+ action(move(O, _, _)).
"""
DET_ACTIONS = ["move(a,left,10)", "move(a,right,10)", "move(a,right,20)", "move(b,left,20)", "move(b,right,10)",
               "wait"]


def test_template_step_gives_the_values_of_per_action_plans(templates_whenever_fewer_ops):
    tm, per = _engines(DETERMINISTIC, DET_ACTIONS)
    rng = np.random.default_rng(0)
    acts = rng.integers(0, len(DET_ACTIONS), 4000)
    ps_t, ps_p = tm.prior(4000, rng), per.prior(4000, rng)
    for _ in range(3):
        assert _runs_a_template(tm, ps_t, acts) and not _runs_a_template(per, ps_p, acts)
        ps_t, ps_p = tm.step(ps_t, acts, rng), per.step(ps_p, acts, rng)
        acts = rng.permutation(acts)
    assert sorted(tm.state_text()) == sorted(per.state_text())  # rows may come in another order
    for name in tm.state_text():
        (vt, dt), (vp, dp) = tm.get(ps_t, name), per.get(ps_p, name)
        np.testing.assert_array_equal(dt, dp, err_msg=name)
        np.testing.assert_array_equal(np.where(dt, vt, 0), np.where(dp, vp, 0), err_msg=name)
    # and by hand: one step of move(a,left,10) from 0 is -10, of move(b,right,10) leaves a at 0
    one = tm.step(tm.prior(2, rng), np.array([0, 4]), rng)
    assert tm.get(one, "x(a):t")[0].tolist() == [-10, 0]
    assert tm.get(one, "x(b):t")[0].tolist() == [0, 10]
    assert tm.holds(one, "still(b):t", rng)[0].tolist() == [True, False]


def test_a_template_that_cannot_be_compiled_falls_back_to_per_action_plans(templates_whenever_fewer_ops):
    # path/2 is recursive: with the target a per-particle register the engine cannot unfold it, so the
    # template is refused and each action runs its own (ground) plan -- with the same answer
    text = ("e(a, b). e(b, c). path(X, Y) := e(X, Y). path(X, Y) := e(X, Z), path(Z, Y). "
            "x:0 ~ val(0). x:t+1 ~ val(1) := action(go(a, T)), path(a, T). "
            "x:t+1 ~ val(2) := action(go(a, T)), \\+ path(a, T).")
    tm, per = _engines(text, ["go(a,b)", "go(a,c)", "go(a,d)"])
    rng = np.random.default_rng(1)
    acts = np.array([0, 1, 2, 2, 1, 0])
    out_t = tm.get(tm.step(tm.prior(6, rng), acts, rng), "x:t")[0]
    out_p = per.get(per.step(per.prior(6, rng), acts, rng), "x:t")[0]
    assert out_t.tolist() == out_p.tolist() == [1, 1, 2, 2, 1, 1]
    assert tm._bad_templates and not _template_keys(tm)


def test_template_keeps_the_conflict_error(templates_whenever_fewer_ops):
    # two clauses defining d(o) in one world: an error with either plan kind
    text = ("obj(o). x:0 ~ val(0). d(O):t ~ gaussian(1, 1) := action(kick(O, hard)). "
            "d(O):t ~ gaussian(2, 1) := action(kick(O, _)). x:t+1 ~ val(D) := d(o):t ~= D.")
    for eng in _engines(text, ["kick(o,hard)", "kick(o,soft)"]):
        ps = eng.prior(10, np.random.default_rng(0))
        with pytest.raises(DCError, match="defined by two clauses in one world"):
            eng.step(ps, np.array([0, 1] * 5), np.random.default_rng(0))


def _tap_program(seed):
    rng = np.random.default_rng(seed)
    models = ["sprism_a", "sprism_b", "bprism_a", "sprism_a"]
    x, objs = -20.0, []
    for i, m in enumerate(models):
        objs.append({"id": f"o{i + 1}", "model": m, "x": round(x, 2), "y": round(float(rng.uniform(30, 45)), 2)})
        x += float(rng.uniform(4, 9))
    from relaff_drake.scene import parse_scene

    p = Program.from_file(FIXTURES / "planner" / "paper_model.dc")
    p.add_scene(parse_scene({"frame": "table", "objects": objs}, "<random scene>"))
    return p


PAPER_ACTIONS = [f"tap(o{i},{arm},{d})" for i in (1, 2, 3) for arm in ("left", "right") for d in (10, 20)] + \
                [f"push(o{i},{arm},{d})" for i in (1, 2) for arm in ("left", "right", "both") for d in (15, 25)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_template_steps_agree_in_distribution_on_the_paper_model(seed, templates_whenever_fewer_ops):
    # random scenes, two mixed steps of random taps and pushes (secondary effects, both arms, both
    # distances): every coordinate's mean and spread, and a relation, agree between the plan kinds
    p = _tap_program(seed)
    tm, per = _engines(p, PAPER_ACTIONS)
    n = 30_000
    rng = np.random.default_rng(seed + 10)
    a1, a2 = rng.integers(0, len(PAPER_ACTIONS), n), rng.integers(0, len(PAPER_ACTIONS), n)
    res = []
    for eng in (tm, per):
        r = np.random.default_rng(seed + 20)
        ps = eng.prior(n, r)
        assert _runs_a_template(eng, ps, a1) == (eng is tm)
        ps = eng.step(eng.step(ps, a1, r), a2, r)
        res.append((eng, ps, r))
    (e1, p1, r1), (e2, p2, r2) = res
    for o in ("o1", "o2", "o3", "o4"):
        for c in ("coordX", "coordY"):
            x1, d1 = e1.get(p1, f"{c}({o}):t")
            x2, d2 = e2.get(p2, f"{c}({o}):t")
            assert d1.all() and d2.all()
            se = np.sqrt((x1.var() + x2.var()) / n) + 1e-9
            assert abs(x1.mean() - x2.mean()) < 4.5 * se, (o, c, x1.mean(), x2.mean())
            # the spread by its sampling error (fourth moments): a rare effect (a push that moves a
            # box ahead of it in a few particles) makes it wide
            se_var = np.sqrt(sum((((x - x.mean()) ** 4).mean() - x.var() ** 2) / n for x in (x1, x2)))
            assert abs(x1.var() - x2.var()) < 4.5 * se_var + 1e-6, (o, c, x1.std(), x2.std())
    q1 = e1.holds(p1, "left(o1, o2):t", r1)[0].mean()
    q2 = e2.holds(p2, "left(o1, o2):t", r2)[0].mean()
    assert abs(q1 - q2) < 4.5 * np.sqrt(max(q1 * (1 - q1), 0.01) * 2 / n), (q1, q2)


def test_one_action_runs_the_per_action_plan_sample_for_sample():
    # a step in which every particle takes one action (the planner's first step, the filter) is not
    # a template run: with one seed, the same samples as an engine without templates
    p = _tap_program(0)
    tm, per = _engines(p, PAPER_ACTIONS)
    outs = []
    for eng in (tm, per):
        r = np.random.default_rng(5)
        outs.append(eng.step(eng.prior(500, r), np.full(500, 3), r).value)
    np.testing.assert_array_equal(outs[0], outs[1])


def test_the_cost_model_keeps_per_action_plans_where_a_template_holds_their_sum():
    # a learned-style program names each arm and distance: the template's plan is about the sum of
    # its members', so with many particles per action the per-action plans are chosen
    text = "obj(a). x(O):0 ~ val(0) := obj(O). " + " ".join(
        f"d(O):t ~ gaussian({i}, 1) := action(move(O, {arm}, {dist})). "
        for i, (arm, dist) in enumerate([(arm, dist) for arm in ("left", "right") for dist in (10, 20)])) + (
        "x(O):t+1 ~ val(Y) := x(O):t ~= X, d(O):t ~= D, Y is X + D. "
        "x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ d(O):t ~= _.")
    acts = [f"move(a,{arm},{dist})" for arm in ("left", "right") for dist in (10, 20)]
    eng = VectorEngine(Program.from_text(text), actions=acts)
    ps = eng.prior(8000, np.random.default_rng(0))
    assert not _runs_a_template(eng, ps, np.repeat(np.arange(4), 2000))
    assert _runs_a_template(eng, eng.prior(8, np.random.default_rng(0)), np.arange(8) % 4)  # few: one run pays
