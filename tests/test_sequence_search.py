"""The open-loop search (planning/sequence_search.py) on hand-made programs whose answer is known,
and its two uses: `relaff plan --planner search` and `relaff scenes --solvable`."""

import json

import numpy as np
import pytest

from planning.planner import plan_with
from planning.sequence_search import MISS_PENALTY, plan_open_loop, shortest_plan
from relaff_drake.cli import main
from relaff_drake.evaluation.runner import RunConfig
from relaff_drake.errors import UserError
import tests.test_planner as line_world
from tests.test_planner import make_domain

X_ABOVE_15 = "goal:t := coordX(o1):t ~= X, X > 15."


def coin_domain(tmp_path, monkeypatch):
    """The line world with a coin for a left tap: it moves o1 by +20 half of the time, else not at
    all; two right taps (+10 each) always reach x > 15."""
    coin = line_world.LINE_WORLD.replace("displX(O):t ~ val(-10) := action(tap(O, left, 10)).",
                                         "displX(O):t ~ finite([0.5:20, 0.5:0]) := action(tap(O, left, 10)).")
    assert coin != line_world.LINE_WORLD
    monkeypatch.setattr(line_world, "LINE_WORLD", coin)
    return make_domain(tmp_path, X_ABOVE_15, left_tap="true")


def test_shortest_plan_finds_the_two_right_taps(tmp_path):
    d = make_domain(tmp_path, X_ABOVE_15)
    r = shortest_plan(d, depth=4, rng=0)
    assert r.sequence == ("tap(o1,right,10)", "tap(o1,right,10)") and r.p_goal == 1.0
    assert r.exhaustive and not r.goal_holds
    # with a budget of one action there is no plan
    none = shortest_plan(d, depth=1, rng=0)
    assert none.sequence is None and none.length is None and none.p_goal == 0.0


def test_shortest_plan_when_the_goal_holds_or_cannot_hold(tmp_path):
    assert shortest_plan(make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X < 5."), rng=0).sequence == ()
    r = shortest_plan(make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 1000."), depth=3, rng=0)
    assert r.sequence is None and r.p_goal == 0.0


def test_a_level_beyond_max_sequences_is_subsampled_and_says_so(tmp_path):
    d = make_domain(tmp_path, "goal:t := coordX(o1):t ~= X, X > 1000.", left_tap="true")
    r = shortest_plan(d, depth=3, max_sequences=5, rng=0)
    assert not r.exhaustive and r.sequences <= 15


def test_the_threshold_decides_whether_a_coin_flip_is_a_plan(tmp_path, monkeypatch):
    # one left tap reaches x > 15 with p = 0.5; two right taps reach it surely
    d = coin_domain(tmp_path, monkeypatch)
    lucky = shortest_plan(d, depth=2, samples=400, threshold=0.4, rng=1)
    assert lucky.sequence == ("tap(o1,left,10)",) and lucky.p_goal == pytest.approx(0.5, abs=0.08)
    sure = shortest_plan(d, depth=2, samples=400, threshold=0.9, rng=1)
    assert sure.length == 2 and sure.p_goal >= 0.9


def test_a_sequence_that_passed_by_luck_is_caught_by_its_re_estimate(tmp_path, monkeypatch):
    # on one sample, the coin reaches the goal half of the time; its re-estimate (p = .5) fails 0.9
    d = coin_domain(tmp_path, monkeypatch)
    for seed in range(6):
        r = shortest_plan(d, depth=2, samples=1, threshold=0.9, rng=seed)
        assert r.sequence == ("tap(o1,right,10)", "tap(o1,right,10)") and r.p_goal == 1.0


def test_open_loop_q_is_the_best_continuations_return(tmp_path):
    # Q = -T: the push that strands the object never reaches the goal: -(d + 1) - MISS_PENALTY
    d = make_domain(tmp_path, X_ABOVE_15)
    r = plan_open_loop(d, horizon=4, rng=0)
    assert r.q == {"tap(o1,right,10)": -2.0, "push(o1,right,25)": -3.0, "push(o1,left,25)": -5.0 - MISS_PENALTY}
    assert r.best == "tap(o1,right,10)" and r.p_goal == 1.0
    assert r.plan[:2] == ("tap(o1,right,10)", "tap(o1,right,10)")
    restricted = plan_open_loop(d, horizon=4, rng=0, first_actions=["push(o1,right,25)"])
    assert list(restricted.q) == ["push(o1,right,25)"] and restricted.best == "push(o1,right,25)"


def test_with_the_papers_return_a_quick_coin_beats_two_sure_steps(tmp_path, monkeypatch):
    # horizon 2, miss_penalty 0. Two coins: the goal after 1 action with p .5, after 2 with p .25,
    # never (-3) with p .25: Q = -1.75. Two right taps: -2 surely. A coin then a right tap: -2.
    d = coin_domain(tmp_path, monkeypatch)
    r = plan_open_loop(d, horizon=2, rng=3, rerank_samples=4000, miss_penalty=0)
    assert r.best == "tap(o1,left,10)" and r.plan == ("tap(o1,left,10)", "tap(o1,left,10)")
    assert r.q[r.best] == pytest.approx(-1.75, abs=0.05) and r.p_goal == pytest.approx(0.75, abs=0.03)
    assert r.q["tap(o1,right,10)"] == -2.0


def test_the_miss_penalty_puts_two_sure_steps_before_the_quick_coin(tmp_path, monkeypatch):
    # the same choice by default: the coins miss one time in four, at -(3 + MISS_PENALTY)
    d = coin_domain(tmp_path, monkeypatch)
    r = plan_open_loop(d, horizon=2, rng=3, rerank_samples=4000)
    assert r.best == "tap(o1,right,10)" and r.q[r.best] == -2.0 and r.p_goal == 1.0
    assert r.q["tap(o1,left,10)"] == pytest.approx(-(0.5 * 1 + 0.25 * 2 + 0.25 * (3 + MISS_PENALTY)), abs=0.4)


def test_plan_with_names_the_planner(tmp_path):
    d = make_domain(tmp_path, X_ABOVE_15)
    assert plan_with("flat", d, episodes=20, rng=0).best == plan_with("search", d, rng=0).best
    with pytest.raises(ValueError, match="unknown planner 'uct'"):
        plan_with("uct", d)
    with pytest.raises(UserError, match="planner must be one of"):
        RunConfig(planner="uct")


def test_relaff_plan_search_prints_the_plan(tmp_path, capsys):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"objects": [{"id": "o1", "model": "sprism_a", "x": 10, "y": 35},
                                             {"id": "o2", "model": "sprism_a", "x": 12, "y": 55}]}))
    assert main(["plan", str(scene), "--goal", "1", "--planner", "search",
                 "--model", "tests/fixtures/planner/paper_model.dc"]) == 0
    out = capsys.readouterr().out
    assert "open-loop search" in out and "plan: " in out and "<- best" in out


def test_relaff_plan_search_shows_the_plan_and_what_it_did_not_evaluate(tmp_path, capsys):
    # three objects, goal 2: the search re-estimates the best first action's sequences only
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"objects": [{"id": "o1", "model": "sprism_a", "x": -12, "y": 36},
                                             {"id": "o2", "model": "bprism_a", "x": 2, "y": 48},
                                             {"id": "o3", "model": "sprism_b", "x": 16, "y": 34}]}))
    argv = ["plan", str(scene), "--goal", "2", "--planner", "search",
            "--model", "tests/fixtures/planner/paper_model.dc"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [x for x in lines if x.startswith(("tap(", "push("))]  # the Q table's rows
    assert not any("nan" in x for x in rows) and any(x.split()[2:4] == ["not", "evaluated"] for x in rows)
    plan_line = next(x for x in lines if x.startswith("plan: "))
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    assert out["plan"] and out["plan"][0] == out["best"] and plan_line == "plan: " + " -> ".join(out["plan"])
    assert set(out["q_stderr"]) == set(out["p_goal_by_action"]) == set(out["q"])
    assert out["p_goal_by_action"][out["best"]] == out["p_goal"] and out["q_stderr"][out["best"]] is not None
    skipped = [a for a, p in out["p_goal_by_action"].items() if p is None]
    assert skipped and all(out["q_stderr"][a] is None for a in skipped)  # not evaluated: null, not NaN


def test_relaff_scenes_solvable_keeps_scenes_the_robot_can_solve(tmp_path, capsys):
    out = tmp_path / "list.json"
    assert main(["scenes", "--goals", "2", "--objects", "2", "--configs", "2", "--solvable", "--out", str(out)]) == 0
    scenes = json.loads(out.read_text())
    assert len(scenes) == 2
    # each one has a plan within the budget on the shipped model, with the robot's action spaces
    from planning.domain import build_domain
    from planning.goals import load_goal
    from relaff_drake.scene import parse_scene

    for i, data in enumerate(scenes):
        scene = parse_scene(data, f"scene {i}")
        found = shortest_plan(build_domain(scene, load_goal(2)), depth=4, samples=16, threshold=0.8,
                              rng=np.random.default_rng(i))
        assert found.sequence, f"scene {i} has no plan"
    capsys.readouterr()
    assert main(["scenes", "--solvable", "--solvable-p", "0", "--out", str(out)]) == 2
    assert "--solvable-p must be in (0, 1], got 0.0" in capsys.readouterr().err
    assert main(["scenes", "--solvable", "--solvable-belief-sd", "-1", "--out", str(out)]) == 2
    assert "--solvable-belief-sd must be 0 or more (cm), got -1.0" in capsys.readouterr().err


def test_a_particle_on_which_the_next_action_is_not_applicable_reaches_nothing_more(tmp_path, monkeypatch):
    # the pushes are applicable only at the start (x < 5): after a coin that moved o1 to x = 20, a
    # push is not applicable, so (coin, push) can only reach the goal through the coin itself
    coin = line_world.LINE_WORLD.replace(
        "displX(O):t ~ val(-10) := action(tap(O, left, 10)).",
        "displX(O):t ~ finite([0.5:20, 0.5:0]) := action(tap(O, left, 10)).")
    monkeypatch.setattr(line_world, "LINE_WORLD", coin)
    # the goal: o1 beyond y = 50 (a right push from y = 30), not reachable by taps
    d = make_domain(tmp_path, "goal:t := coordY(o1):t ~= Y, Y > 50.", left_tap="true")
    r = plan_open_loop(d, horizon=2, rng=0, rerank_samples=4000, miss_penalty=0)
    # the coin leaves x < 5 half of the time: then the push cannot follow, and the goal is missed
    assert r.best == "push(o1,right,25)" and r.q[r.best] == -1.0
    assert r.q["tap(o1,left,10)"] == pytest.approx(-(0.5 * 2 + 0.5 * 3), abs=0.06)


IDEALISED_DC = "models/affordances/idealised.dc"


def test_the_idealised_program_carries_the_object_its_stroke_less_the_hands_gap():
    # models/affordances/idealised.dc: the hand comes down PRE_ACTION_GAP_CM off the face and moves
    # D, so the object goes D - gap, exactly; the file's 2 cm must be the motor skills' gap
    from planning.motor_skills import PRE_ACTION_GAP_CM
    from relaff_drake.dc import Program, VectorEngine
    from relaff_drake.scene import parse_scene

    for action, dx, dy in (("tap(o1,right,20)", 20, 0), ("tap(o1,left,10)", -10, 0), ("push(o1,both,25)", 0, 25)):
        p = Program()
        p.add_file(IDEALISED_DC)
        p.add_scene(parse_scene({"frame": "table", "objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 30}]}, "s"))
        eng = VectorEngine(p)
        rng = np.random.default_rng(0)
        ps = eng.step(eng.prior(2, rng), action, rng)
        x, y = (eng.get(ps, f"{c}(o1):t")[0] for c in ("coordX", "coordY"))
        gap = PRE_ACTION_GAP_CM
        np.testing.assert_allclose(x, np.sign(dx) * (abs(dx) - gap) if dx else 0.0)
        np.testing.assert_allclose(y, 30 + (dy - gap if dy else 0.0))


def test_the_idealised_program_carries_a_box_struck_on_the_corner_half_of_the_time():
    # transition.dc leaves a corner contact (footprints overlapping across the stroke, neither centre
    # across the other's face) to the learned clauses; with none, the boxes would pass through each
    # other. The big prism tapped 20 cm left from x = 10 ends at -8; the small one, 9.7 cm aside,
    # is carried to touching (-8 - (4 + 4) / 2) or passed, half of the time each, as in exploration.
    # The same tap from 28.4 ends short of it.
    from relaff_drake.dc import Program, VectorEngine
    from relaff_drake.scene import parse_scene

    def after(x1):
        p = Program()
        p.add_file(IDEALISED_DC)
        p.add_scene(parse_scene({"frame": "table", "objects": [{"id": "o1", "model": "bprism_a", "x": x1, "y": 45.4},
                                                              {"id": "o2", "model": "sprism_a", "x": -1.0, "y": 55.1}]}, "s"))
        eng = VectorEngine(p)
        rng = np.random.default_rng(0)
        ps = eng.step(eng.prior(4000, rng), "tap(o1,left,20)", rng)
        return eng.get(ps, "coordX(o1):t")[0], eng.get(ps, "coordX(o2):t")[0]

    x1, x2 = after(10.0)
    np.testing.assert_allclose(x1, -8.0)
    assert set(np.round(x2, 6)) == {-12.0, -1.0} and abs((x2 == -12.0).mean() - 0.5) < 0.03
    x1, x2 = after(28.4)
    np.testing.assert_allclose(x1, 10.4)
    np.testing.assert_allclose(x2, -1.0)


HAND_DC = "models/affordances/idealised_hand.dc"


def test_the_hand_judge_scatters_the_stroke_by_the_robots_precision_and_keeps_the_contacts():
    # models/affordances/idealised_hand.dc: idealised.dc's strokes, but the acted-on box ends
    # N(0, stroke_var) off the stroke's end along and across (sd 0.77 cm, the robot's own). A big
    # prism tapped 20 cm left from x = 21.3 ends exactly 0.3 cm short of carrying the small prism
    # on its corner (idealised_contacts.dc, shared): the exact judge never moves it; with the hand's
    # scatter the tap goes 0.3 cm further a third of the time, and then carries it half of those.
    from relaff_drake.dc import Program, VectorEngine
    from relaff_drake.scene import parse_scene

    def after(model):
        p = Program()
        p.add_file(model)
        p.add_scene(parse_scene({"frame": "table", "objects": [{"id": "o1", "model": "bprism_a", "x": 21.3, "y": 45.4},
                                                              {"id": "o2", "model": "sprism_a", "x": -1.0, "y": 55.1}]}, "s"))
        eng = VectorEngine(p)
        rng = np.random.default_rng(0)
        ps = eng.step(eng.prior(20000, rng), "tap(o1,left,20)", rng)
        return [eng.get(ps, f"{c}:t")[0] for c in ("coordX(o1)", "coordY(o1)", "coordX(o2)")]

    x1, y1, x2 = after(IDEALISED_DC)
    np.testing.assert_allclose(x1, 3.3)
    np.testing.assert_allclose(x2, -1.0)
    x1, y1, x2 = after(HAND_DC)
    sd = 0.6 ** 0.5
    assert abs(x1.mean() - 3.3) < 0.02 and abs(x1.std() - sd) < 0.02
    assert abs(y1.mean() - 45.4) < 0.02 and abs(y1.std() - sd) < 0.02
    moved = x2 < -1.0
    np.testing.assert_allclose(x2[moved], x1[moved] - 4.0)  # carried to touching
    assert abs(moved.mean() - 0.5 * (x1 < 3.0).mean()) < 0.02 and 0.1 < moved.mean() < 0.25


def test_relaff_scenes_solvable_with_the_idealised_program_sees_a_blocked_row():
    # goal 2 (small prisms left of big ones, +x) with a big prism right of two small ones in a row:
    # tapping it leftwards twice would pass them if boxes went through one another; they are carried
    # along instead (transition.dc), so there is no plan in four actions. With the small prisms
    # behind it, out of its path, the taps solve the same scene.
    from types import SimpleNamespace

    from relaff_drake.commands.scenes import load_solvable
    from relaff_drake.scene import parse_scene

    solvable = load_solvable(SimpleNamespace(seed=0, max_actions=4), IDEALISED_DC, 0.8)

    def scene(y2, y3):
        return parse_scene({"frame": "table", "name": "row", "goal": 2, "objects": [
            {"id": "o1", "model": "bprism_a", "x": 24.6, "y": 48.9},
            {"id": "o2", "model": "sprism_a", "x": 19.4, "y": y2},
            {"id": "o3", "model": "sprism_a", "x": 10.5, "y": y3}]}, "row")

    assert not solvable(scene(50.8, 51.5))
    assert solvable(scene(62.0, 62.0))


def test_solvable_from_a_belief_drops_a_plan_at_the_edge_of_an_arms_reach():
    # eval/idealised.json's g2_n6_c00: its only sure plan begins with push(o4,left,25), at the very
    # edge of the left arm's action space (o4 at x 24.7). From the exact scene the idealised search
    # passes it; from a belief of 0.25 cm around each centre (the stereo belief's spread) that push
    # is applicable on a third of the particles, and the scene does not pass: in physics it failed
    # on every seed (the stroke is cut short where the arm's reach ends).
    from types import SimpleNamespace

    from relaff_drake.commands.scenes import load_solvable
    from relaff_drake.scene import parse_scene

    objects = [("o1", "bprism_a", 0.0, 51.8), ("o2", "bprism_b", -10.9, 42.2), ("o3", "sprism_a", -5.9, 30.2),
               ("o4", "sprism_a", 24.7, 22.2), ("o5", "bprism_b", -24.9, 59.8), ("o6", "sprism_a", -12.2, 56.3)]
    scene = parse_scene({"name": "g2_n6_c00", "goal": 2,
                         "objects": [dict(zip(("id", "model", "x", "y"), o)) for o in objects]}, "g2_n6_c00")
    spec = SimpleNamespace(seed=0, max_actions=4)
    assert load_solvable(spec, IDEALISED_DC, 0.8)(scene)
    assert not load_solvable(spec, IDEALISED_DC, 0.8, belief_sd_cm=0.25)(scene)
