"""The flat Monte-Carlo planner (Algorithm 1) on hand-made programs whose Q table is known.

Rewards: -1 for each action taken in a state where the goal does not hold, so Q = -(actions until
the goal holds), capped at the horizon d; p_goal = P(goal within d actions).
"""

import numpy as np
import pytest

from planning.domain import build_domain
from planning.goals import load_goal
from planning.planner import plan, q_table, uniform_choice
from relaff_drake.scene import parse_scene

# One object. tap right/left move it by exactly +-10 in x; the pushes are applicable only at the start
# (x < 5, y < 40): push(o1,right,25) moves it 25 cm away, push(o1,left,25) sends it to y > 70, where
# nothing is applicable any more.
LINE_WORLD = """
:- include('{transition}').
displX(O):t ~ val(10) := action(tap(O, right, 10)).
displX(O):t ~ val(-10) := action(tap(O, left, 10)).
displY(O):t ~ val(25) := action(push(O, right, 25)).
displY(O):t ~ val(50) := action(push(O, left, 25)).
usable(O):t := object(O), coordY(O):t ~= Y, Y < 70.
applicable(tap(O, right, 10)):t := usable(O):t.
applicable(tap(O, left, 10)):t := usable(O):t, {left_tap}.
at_start(O):t := coordX(O):t ~= X, X < 5, coordY(O):t ~= Y, Y < 40.
applicable(push(O, right, 25)):t := usable(O):t, at_start(O):t.
applicable(push(O, left, 25)):t := usable(O):t, at_start(O):t.
{extra}
"""
TRANSITION = "models/affordances/transition.dc"


def everywhere(arm, kind, distance_cm, shape, x, y):  # reachable/6
    return np.ones(np.shape(x), bool)


def make_domain(tmp_path, goal_text, left_tap="fail", x=0.0, y=30.0, extra=""):
    from pathlib import Path

    model = tmp_path / "line_world.dc"
    model.write_text(LINE_WORLD.format(transition=Path(TRANSITION).resolve(), left_tap=left_tap, extra=extra))
    goal_file = tmp_path / "goal.dc"
    goal_file.write_text(goal_text)
    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": x, "y": y}]}, "test")
    return build_domain(scene, load_goal(goal_file=goal_file), model, applicability=None, reachable=everywhere)


def test_two_step_goal_with_deterministic_effects_gives_exact_q(tmp_path):
    # x > 15 needs two right taps. After the first action only the right tap is applicable (no left
    # tap; pushes only in front of the shelf line), so every episode is the same and Q is exact.
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.")
    r = plan(d, episodes=50, horizon=4, rng=1, p_goal_all=True)
    assert r.q == {"tap(o1,right,10)": -2.0, "push(o1,right,25)": -3.0, "push(o1,left,25)": -4.0}
    assert r.best == "tap(o1,right,10)" and r.p_goal == 1.0
    assert r.p_goal_by_action == {"tap(o1,right,10)": 1.0, "push(o1,right,25)": 1.0, "push(o1,left,25)": 0.0}
    assert all(se == 0.0 for se in r.q_stderr.values())
    # Horizon 2: the push still needs three actions, so it misses the goal; the left push is stuck.
    r2 = plan(d, episodes=20, horizon=2, rng=1, p_goal_all=True)
    assert r2.q == {"tap(o1,right,10)": -2.0, "push(o1,right,25)": -2.0, "push(o1,left,25)": -2.0}
    assert r2.best == "tap(o1,right,10)"  # equal Q: the one that reaches the goal wins
    assert r2.p_goal_by_action["push(o1,right,25)"] == 0.0


def test_last_action_is_sampled_only_for_the_best_first_actions(tmp_path):
    # Q does not depend on the last action; by default only the best first action's p_goal is kept.
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.", left_tap="true")
    fast, full = plan(d, episodes=3000, rng=5), plan(d, episodes=3000, rng=5, p_goal_all=True)
    assert fast.best == full.best == "tap(o1,right,10)"
    assert set(fast.p_goal_by_action) == {"tap(o1,right,10)"} and len(full.p_goal_by_action) == 4
    for a in full.q:
        assert abs(fast.q[a] - full.q[a]) < 4 * (fast.q_stderr[a] + full.q_stderr[a]) + 1e-9
    assert abs(fast.p_goal - full.p_goal) < 0.04
    assert " -" in q_table(fast).splitlines()[-1]  # p_goal not estimated for that row


def test_first_actions_can_be_restricted(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.")
    r = plan(d, episodes=20, rng=0, first_actions=["push(o1,right,25)", "tap(o1,left,10)"])
    assert r.q == {"push(o1,right,25)": -3.0}  # the left tap is not applicable here


def test_unreachable_goal_gives_minus_horizon(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 1000.")
    for horizon in (1, 3, 4):
        r = plan(d, episodes=30, horizon=horizon, rng=2)
        assert set(r.q.values()) == {-float(horizon)}
        assert r.p_goal == 0.0


def test_goal_already_holding_gives_zero(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X < 5.")
    r = plan(d, episodes=10, rng=0)
    assert r.goal_holds and set(r.q.values()) == {0.0} and r.p_goal == 1.0


def exact_q(x, y, first, goal, horizon, left_tap):
    """Q by enumerating every policy branch of the line world (uniform over applicable actions)."""
    moves = {"tap(o1,right,10)": (10, 0), "tap(o1,left,10)": (-10, 0), "push(o1,right,25)": (0, 25),
             "push(o1,left,25)": (0, 50)}

    def applicable(x, y):
        if y >= 70:
            return []
        acts = ["tap(o1,right,10)"] + (["tap(o1,left,10)"] if left_tap else [])
        return acts + (["push(o1,right,25)", "push(o1,left,25)"] if x < 5 and y < 40 else [])

    def value(x, y, steps_left, action=None):
        if goal(x, y):
            return 0.0
        if steps_left == 0:
            return 0.0
        acts = [action] if action else applicable(x, y)
        if not acts:
            return -float(steps_left)
        return -1.0 + np.mean([value(x + moves[a][0], y + moves[a][1], steps_left - 1) for a in acts])

    return value(x, y, horizon, first)


def test_uniform_default_policy_matches_exact_enumeration(tmp_path):
    # With the left tap applicable too, the policy is random: compare with the exact expectation.
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.", left_tap="true")
    r = plan(d, episodes=4000, horizon=4, rng=3)
    assert len(r.q) == 4
    for a, q in r.q.items():
        want = exact_q(0.0, 30.0, a, lambda x, y: x > 15, 4, True)
        assert abs(q - want) < 4 * r.q_stderr[a] + 1e-9, (a, q, want, r.q_stderr[a])
    assert r.best == "tap(o1,right,10)"
    assert q_table(r).splitlines()[2].startswith("tap(o1,right,10)")


def test_planning_is_reproducible_under_a_seed(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.", left_tap="true")
    a, b = plan(d, episodes=200, rng=7), plan(d, episodes=200, rng=7)
    assert a.q == b.q and a.best == b.best
    assert plan(d, episodes=200, rng=8).q != a.q


def test_no_applicable_action(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.", y=70.0)
    r = plan(d, episodes=10, rng=0)
    assert r.q == {} and r.best is None and r.p_goal is None
    assert q_table(r) == "no applicable action"
    assert r.to_json()["best"] is None


def test_uniform_choice_is_uniform_over_true_columns():
    rng = np.random.default_rng(0)
    mask = np.array([[True, False, True, True], [False, True, False, False], [True, True, True, True]])
    picks = uniform_choice(np.repeat(mask, 4000, axis=0), rng).reshape(3, 4000)
    assert set(picks[1]) == {1}
    counts = [np.bincount(p, minlength=4) / 4000 for p in picks]
    assert np.allclose(counts[0], [1 / 3, 0, 1 / 3, 1 / 3], atol=0.03)
    assert np.allclose(counts[2], 0.25, atol=0.03)


def test_belief_start_uses_its_particles(tmp_path):
    # A belief split between x = 0 and x = 10 (weights 3:1): one right tap reaches x > 15 only from 10.
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.")
    ps = d.engine.prior(2, np.random.default_rng(0))
    x, _defined = d.engine.get(ps, "coordX(o1):t")
    x[:] = [0.0, 10.0]  # a view into the particles
    ps.log_weights[:] = np.log([0.75, 0.25])
    r = plan(d, ps, episodes=4000, horizon=4, rng=4)
    # from x = 10: Q = -1; from x = 0: Q = -2 -> -1.75 expected
    assert r.q["tap(o1,right,10)"] == pytest.approx(-1.75, abs=0.03)
    assert r.p_goal == 1.0


@pytest.mark.parametrize("episodes, horizon", [(0, 4), (10, 0)])
def test_bad_parameters(tmp_path, episodes, horizon):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 15.")
    with pytest.raises(ValueError):
        plan(d, episodes=episodes, horizon=horizon)


def test_all_first_actions_share_one_particle_array(tmp_path, monkeypatch):
    # Algorithm 1 vectorised: one engine step per depth for every episode of every first action; the
    # episodes stuck after push(o1,left,25) (nothing applicable at y > 70) leave the array.
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 1000.", left_tap="true")
    sizes = []
    real = d.engine.step
    monkeypatch.setattr(d.engine, "step", lambda ps, a, rng, **k: sizes.append(ps.n) or real(ps, a, rng, **k))
    plan(d, episodes=100, horizon=3, rng=0)
    assert sizes[:2] == [400, 300] and len(sizes) == 3 and sizes[2] < 300




def test_action_spaces_lookup_agrees_with_the_ik_reachability():
    # reachable/4 and /6 are planning.reachability.reachable tabulated on a 0.5 cm grid: exact on the
    # grid, and off it wrong only within a quarter grid step of an action space's border.
    from planning.domain import action_spaces
    from planning.reachability import reachable
    from relaff_drake.catalogue import CATALOGUE

    spaces = action_spaces()
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-50, 50, 20000), rng.uniform(5, 75, 20000)
    gx, gy = np.round(x * 2) / 2, np.round(y * 2) / 2
    start = spaces.start_only
    for key in spaces.tables:
        if len(key) == 2:  # reachable/4: the shortest stroke on the sprism_a footprint
            assert (start(*key, gx, gy) == reachable(*key, gx, gy)).all(), key
            assert (start(*key, x, y) == reachable(*key, x, y)).mean() > 0.97, key
            continue
        arm, kind, d, shape = key  # reachable/6: the whole stroke, for every model of the shape
        want = np.logical_and.reduce([reachable(arm, kind, gx, gy, distance_cm=d, size_cm=m.size_cm)
                                      for m in CATALOGUE.values() if m.shape == shape])
        assert (spaces(arm, kind, d, shape, gx, gy) == want).all(), key
    assert not start("left", "tap", np.array([400.0]), np.array([-90.0]))[0]  # off the grid: unreachable
    assert not start("both", "tap", 0.0, 30.0).any()  # no two-arm tap
    assert not spaces("right", "tap", 15, "sprism", 0.0, 30.0).any()  # not a paper distance: no space
    # the engine's form of the built-ins: one packed lookup per object, a bit test per action space
    bits = spaces.prepare(x, y)
    for key in spaces.tables:
        test = start.test if len(key) == 2 else spaces.test
        assert (test(*key, bits) == spaces.tables[key][spaces.cells(x, y)]).all(), key
    assert spaces.builtin().prepared == (4, 5) and start.prepared == (2, 3)


def test_the_whole_stroke_and_the_shape_decide_the_action_space():
    # Issue 7: in the physics evaluation 26 of 30 taps that moved their object far less than the
    # model predicts had a stroke the arm could not finish (the executor cut it short), and 12 of 13
    # pushes the executor refused were of big prisms, whose pre-action pose is nearer the robot.
    from planning.domain import action_spaces

    spaces = action_spaces()
    x, y = np.meshgrid(np.arange(-40, 41, 1.0), np.arange(10, 70, 1.0))
    for arm, kind, short, long in (("right", "tap", 10, 20), ("left", "push", 15, 25), ("both", "push", 15, 25)):
        s, l = spaces(arm, kind, short, "sprism", x, y), spaces(arm, kind, long, "sprism", x, y)
        assert l.sum() < s.sum() and not (l & ~s).any(), (arm, kind)
        assert (spaces.start_only(arm, kind, x, y) & ~l).any()  # reachable/4 lets those through
    small, big = spaces("right", "push", 15, "sprism", x, y), spaces("right", "push", 15, "bprism", x, y)
    # a bprism's push starts 3-4 cm nearer the robot: in front of the robot (x = 0) its space begins
    # further out by about that
    middle = x[0] == 0
    assert 2 <= y[:, middle][big[:, middle]].min() - y[:, middle][small[:, middle]].min() <= 5


def test_uniform_choice_picks_the_drawn_true_column_in_either_layout():
    # the r-th True column of each row, r = floor(u * count), for C-ordered and transposed matrices
    from planning.planner import row_counts

    rng = np.random.default_rng(3)
    for k in (1, 7, 60, 300):
        mask = rng.random((500, k)) < 0.3
        mask[np.arange(500), rng.integers(0, k, 500)] = True
        u = np.random.default_rng(9).random(500)
        want = [np.flatnonzero(row)[int(x * row.sum())] for row, x in zip(mask, u)]
        for m in (mask, np.ascontiguousarray(mask.T).T):
            assert row_counts(m).tolist() == mask.sum(axis=1).tolist()
            assert uniform_choice(m, np.random.default_rng(9)).tolist() == want


def _applicable_at_start(objects):
    """The default applicability (planning/applicability.dc) on a scene, every action space open."""
    scene = parse_scene({"objects": [{"id": f"o{i + 1}", "model": m, "x": x, "y": y}
                                     for i, (m, x, y) in enumerate(objects)]}, "test")
    d = build_domain(scene, load_goal(1), "tests/fixtures/planner/paper_model.dc", reachable=everywhere)
    rng = np.random.default_rng(0)
    names, mask = d.engine.applicable(d.engine.prior(4, rng), "applicable(A):t", rng)
    return {a for a, ok in zip(names, mask.all(axis=0)) if ok}


def test_both_planners_report_the_first_actions_that_sweep_and_choose_by_q(tmp_path):
    # The model predicts where a swept box goes (transition.dc's swept_to/1), so Q already holds
    # what a sweep costs: sweeps(A):t only marks the Q table.
    from planning.planner import plan_with

    # y > 50: either push gets there in one action (Q = -1 both); the right one sweeps; the tie goes
    # to the first in action order, as without the sweeps clause
    sweeps_right = "sweeps(push(O, right, 25)):t := usable(O):t."
    for planner, kw in (("search", {}), ("flat", {"episodes": 20})):
        d = make_domain(tmp_path, "goal:t := coordY(o1):t ~= Y, Y > 50.", extra=sweeps_right)
        r = plan_with(planner, d, horizon=3, rng=0, **kw)
        assert r.q["push(o1,right,25)"] == r.q["push(o1,left,25)"] == -1.0, planner
        assert r.best == "push(o1,right,25)" and r.sweeping == ("push(o1,right,25)",), planner
        assert "sweeps a neighbour" in q_table(r)
    assert plan_with("search", make_domain(tmp_path, "goal:t := coordY(o1):t ~= Y, Y > 50."),
                     horizon=3, rng=0).sweeping == ()


def test_a_tap_needs_room_for_the_hand_beside_the_object():
    # o2 6 cm to o1's -x side (the right arm's hand side), level with it: no room for the right hand
    ok = _applicable_at_start([("sprism_a", 0, 40), ("sprism_a", -7, 40)])
    assert not {"tap(o1,right,10)", "tap(o1,right,20)"} & ok
    assert {"tap(o1,left,10)", "push(o1,right,15)", "tap(o2,right,10)"} <= ok
    assert "tap(o2,left,10)" not in ok  # o1 is on o2's +x side, the left hand's
    # the neighbour further off (face 7 cm away), or overlapping by less than 2 cm across: room enough
    for far in ([("sprism_a", 0, 40), ("sprism_a", -11.5, 40)], [("sprism_a", 0, 40), ("sprism_a", -7, 47)]):
        assert "tap(o1,right,10)" in _applicable_at_start(far)
    # a big prism's longer side counts (its footprint, not the small prism's)
    assert "tap(o1,right,10)" not in _applicable_at_start([("sprism_a", 0, 40), ("bprism_a", -7, 49)])
    assert "tap(o1,right,10)" in _applicable_at_start([("sprism_a", 0, 40), ("sprism_a", -7, 49)])


def test_a_push_needs_room_for_the_paddle_to_come_down_behind_the_object():
    # o1's back face at y 35.75: the paddle comes down over y 29.75-35.25, x -11..3 of o1 (right
    # arm), -3..11 (left), -15..15 (both). o2 a big prism 12 cm to the right, its footprint reaching
    # y 25.4-40.6: in the right and both paddles' way, not the left's.
    ok = _applicable_at_start([("sprism_a", 0, 40), ("bprism_a", -12, 33)])
    assert not {"push(o1,right,15)", "push(o1,right,25)", "push(o1,both,15)", "push(o1,both,25)"} & ok
    assert {"push(o1,left,15)", "push(o1,left,25)", "tap(o1,right,10)"} <= ok
    # beyond the span (a big prism's side 0.5 cm past the right paddle's end), or past where the
    # paddle comes down (its near face at y 35.9): room enough
    assert "push(o1,right,15)" in _applicable_at_start([("sprism_a", 0, 40), ("bprism_a", -13.5, 33)])
    assert "push(o1,both,15)" not in _applicable_at_start([("sprism_a", 0, 40), ("bprism_a", -13.5, 33)])
    assert "push(o1,right,15)" in _applicable_at_start([("sprism_a", 0, 40), ("bprism_a", -12, 43.5)])
    # or short of it, nearer the robot (its far face at y 29.25): room enough
    assert "push(o1,right,15)" in _applicable_at_start([("sprism_a", 0, 40), ("sprism_a", -12, 25)])


def _sweeping_at_start(objects):
    """The default applicability's sweeps(A):t on a scene (applicable or not)."""
    scene = parse_scene({"objects": [{"id": f"o{i + 1}", "model": m, "x": x, "y": y}
                                     for i, (m, x, y) in enumerate(objects)]}, "test")
    d = build_domain(scene, load_goal(1), "tests/fixtures/planner/paper_model.dc", reachable=everywhere)
    rng = np.random.default_rng(0)
    return {a for a, s in zip(d.actions, d.sweeping(d.engine.prior(1, rng), rng)) if s}


def test_a_push_whose_paddle_would_sweep_a_neighbour_is_flagged_not_left_out():
    # o2 beside o1 on its -x side, where the right arm's paddle reaches (x in [-11, 3] of o1's centre)
    objects = [("sprism_a", 0, 40), ("sprism_a", -7, 40)]
    sweeping = _sweeping_at_start(objects)
    assert {"push(o1,right,15)", "push(o1,right,25)", "push(o1,both,15)", "push(o1,both,25)"} <= sweeping
    assert not {"push(o1,left,15)", "push(o1,left,25)"} & sweeping  # the left paddle reaches only 3 cm to -x
    assert not any(a.startswith("tap(") for a in sweeping)
    assert "push(o1,right,15)" in _applicable_at_start(objects)  # still applicable
    # behind o1, in its shadow: the model's secondary clauses say what happens
    assert not {"push(o1,right,15)", "push(o1,both,25)"} & _sweeping_at_start([("sprism_a", 0, 40), ("sprism_a", 0, 52)])
    # beside but beyond the end of the hand's travel: not swept; within a 25 cm push's travel: swept
    sweeping = _sweeping_at_start([("sprism_a", 0, 40), ("sprism_a", -7, 57)])
    assert "push(o1,right,15)" not in sweeping and "push(o1,right,25)" in sweeping
    assert "push(o1,right,25)" not in _sweeping_at_start([("sprism_a", 0, 40), ("sprism_a", -7, 66)])
    # a long bar's paddle lies within its own shadow: a neighbour beside the bar is not swept
    assert "push(o1,right,15)" not in _sweeping_at_start([("lbar", 0, 40), ("sprism_a", -18, 40)])


def test_applicability_footprints_are_the_catalogues_mean_per_shape():
    import re

    from relaff_drake.learning.dcwriter import TRANSITION_DC
    from relaff_drake.catalogue import CATALOGUE, SHAPES

    facts = {m[0]: (float(m[1]), float(m[2])) for m in
             re.findall(r"^footprint\((\w+), ([\d.]+), ([\d.]+)\)\.", TRANSITION_DC.read_text(), re.M)}
    assert set(facts) == set(SHAPES)
    for shape, (x, y) in facts.items():
        sizes = [m.size_cm for m in CATALOGUE.values() if m.shape == shape]
        assert (x, y) == pytest.approx((np.mean([s[0] for s in sizes]), np.mean([s[1] for s in sizes])))
