"""The planner on the paper's section 5.3 example, the model-world episode and `relaff plan`.

The example: two small prisms, o1 at (10, 35) and o2 at (12, 55), Goal 1 (any two objects near each
other), d = 4. o2 stands behind o1 within 10 cm in x, so it is possibly occluded and only o1 is acted
on (the paper's Table 4); a push of o1 away from the robot brings it near o2.
"""

import json

import numpy as np
import pytest

from planning.domain import build_domain
from planning.goals import load_goal
from planning.model_world import run_episode
from planning.planner import plan
from relaff_drake.cli import main
from relaff_drake.evaluation.faults import Faults
from relaff_drake.evaluation.records import EpisodeOptions, check_episode_result
from relaff_drake.scene import parse_scene

MODEL = "tests/fixtures/planner/paper_model.dc"
PAPER = {"frame": "table", "objects": [{"id": "o1", "model": "sprism_a", "x": 10, "y": 35},
                                       {"id": "o2", "model": "sprism_a", "x": 12, "y": 55}]}


@pytest.fixture(scope="module")
def paper_domain():
    return build_domain(parse_scene(PAPER, "paper"), load_goal(1), MODEL)


def test_paper_example_reaches_goal_1(paper_domain):
    r = plan(paper_domain, rng=0)
    assert r.q, "no applicable first action in the paper's example (reachability maps changed?)"
    assert all("(o1," in a for a in r.q), "o2 is possibly occluded by o1: only o1 is acted on"
    assert r.best.startswith("push(o1,")
    assert r.q[r.best] > -1.5 and r.p_goal > 0.9
    assert all(q >= -4.0 for q in r.q.values())
    # a push brings o1 near o2; a tap moves it away along x
    assert max(q for a, q in r.q.items() if a.startswith("tap")) < r.q[r.best] - 1


def test_model_world_episode_reaches_goal_1():
    rec = run_episode(parse_scene(PAPER, "paper"), 1, EpisodeOptions(seed=5, world="model", perception="truth"),
                      model=MODEL, episodes=200)
    check_episode_result(rec)
    assert rec["success"] and rec["stop_reason"] == "goal"
    assert 1 <= len(rec["actions"]) <= 4 and rec["actions"][0].startswith("push(o1,")
    assert rec["motor_ok"] and rec["perception_ok"] and len(rec["plan_seconds"]) == len(rec["actions"])
    json.dumps(rec)


def test_model_world_is_reproducible_and_applies_perception_faults():
    scene = parse_scene(PAPER, "paper")
    noisy = EpisodeOptions(seed=4, world="model", faults=Faults(perception_noise_cm=3.0, missed_detection=0.3))
    a = run_episode(scene, 1, noisy, model=MODEL, episodes=100)
    b = run_episode(scene, 1, noisy, model=MODEL, episodes=100)
    strip = lambda r: {k: v for k, v in r.items() if k != "plan_seconds"}  # noqa: E731
    assert strip(a) == strip(b)
    assert not a["perception_ok"]  # 3 cm noise: some centre is off by more than 2 cm
    with pytest.raises(ValueError, match="physics"):
        run_episode(scene, 1, EpisodeOptions(seed=0, faults=Faults(friction_range=0.3)), model=MODEL)


def test_model_world_no_applicable_action():
    # far corner objects: no arm reaches them
    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": 45, "y": 70},
                                     {"id": "o2", "model": "sprism_a", "x": -45, "y": 70}]}, "corners")
    rec = run_episode(scene, 1, EpisodeOptions(seed=0, world="model"), model=MODEL, episodes=10)
    assert rec == {**rec, "success": False, "actions": [], "stop_reason": "no applicable action"}


def test_cli_plan_json_and_table(tmp_path, capsys):
    f = tmp_path / "paper.json"
    f.write_text(json.dumps(PAPER))
    assert main(["plan", str(f), "--goal", "1", "--model", MODEL, "--episodes", "200", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"q", "q_stderr", "p_goal_by_action", "best", "p_goal", "plan", "seconds"}
    assert out["plan"] is None  # Algorithm 1 makes no sequence
    assert out["best"] in out["q"] and out["q"][out["best"]] == max(out["q"].values())
    assert 0.9 < out["p_goal"] <= 1.0 and out["seconds"] > 0
    assert main(["plan", str(f), "--goal", "1", "--model", MODEL, "--episodes", "200"]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0].startswith(f"{f}: 2 objects, goal 1;") and "applicable first actions" in lines[0]
    assert lines[3].endswith("<- best")  # best first
    assert f"best: {out['best']}" in text


def test_cli_no_applicable_action(tmp_path, capsys):
    f = tmp_path / "corners.json"
    f.write_text(json.dumps({"objects": [{"id": "o1", "model": "sprism_a", "x": 45, "y": 70},
                                         {"id": "o2", "model": "bprism_a", "x": -45, "y": 60}], "goal": 2}))
    assert main(["plan", str(f), "--model", MODEL, "--episodes", "10"]) == 0  # the scene's own goal
    assert "no applicable action" in capsys.readouterr().out
    assert main(["plan", str(f), "--model", MODEL, "--episodes", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["q"] == {} and out["best"] is None and out["p_goal"] is None


@pytest.mark.parametrize("extra, message", [
    (["--goal", "2"], "names the shape 'bprism', but no object in the scene is a bprism"),
    (["--goal", "7"], "goals 1, 2, 3, 4"),
    ([], "the scene has no 'goal'"),
    (["--goal", "1", "--episodes", "0"], "--episodes must be at least 1"),
    (["--goal", "1", "--model", "nope.dc"], "--model nope.dc: no such file"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, extra, message):
    f = tmp_path / "paper.json"
    f.write_text(json.dumps(PAPER))
    args = ["plan", str(f)] + extra + ([] if "--model" in extra else ["--model", MODEL])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_planning_step_reuses_compiled_plans(paper_domain):
    # a second planning step on the same domain compiles nothing new (what the closed loop relies on)
    plan(paper_domain, episodes=50, rng=1)
    n = len(paper_domain.engine._plans)
    plan(paper_domain, episodes=50, rng=2)
    assert len(paper_domain.engine._plans) == n
    assert np.isfinite(list(plan(paper_domain, episodes=50, rng=3).q.values())).all()


def test_cli_goal_file_and_goal_already_holding(tmp_path, capsys):
    f = tmp_path / "paper.json"
    f.write_text(json.dumps(PAPER))
    g = tmp_path / "o1_shelf.dc"
    g.write_text("% o1 in the shelf, to the left of o2\ngoal:t := inshelf(o1):t, left(o1, o2):t.\n")
    assert main(["plan", str(f), "--goal-file", str(g), "--model", MODEL, "--episodes", "100", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["best"] is not None and all("(o1," in a for a in out["q"])
    near = tmp_path / "near.json"
    near.write_text(json.dumps({"objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 30},
                                            {"id": "o2", "model": "sprism_a", "x": 5, "y": 30}]}))
    assert main(["plan", str(near), "--goal", "1", "--model", MODEL, "--episodes", "10"]) == 0
    assert "the goal already holds in this scene" in capsys.readouterr().out


def test_model_world_episodes_share_a_domain_without_changing_results():
    from planning import model_world

    a = parse_scene(PAPER, "paper")
    b = parse_scene({"objects": [{"id": "o1", "model": "sprism_b", "x": -5, "y": 30},
                                 {"id": "o2", "model": "sprism_a", "x": 8, "y": 52}]}, "other")
    opts = EpisodeOptions(seed=4, world="model")
    strip = lambda r: {k: v for k, v in r.items() if k != "plan_seconds"}  # noqa: E731
    model_world._DOMAINS.clear()
    cold_b = run_episode(b, 1, opts, model=MODEL, episodes=100)
    model_world._DOMAINS.clear()
    rec_a = run_episode(a, 1, opts, model=MODEL, episodes=100)  # builds the domain b then reuses
    warm_b = run_episode(b, 1, opts, model=MODEL, episodes=100)
    assert len(model_world._DOMAINS) == 1
    assert strip(warm_b) == strip(cold_b)  # b starts from its own coordinates, not a's
    assert warm_b["final"] != rec_a["final"]


def test_the_loops_never_plan_past_the_action_budget(monkeypatch):
    # d = 4, budget 2: the first step plans 2 actions ahead, the second 1 (a plan that needs more
    # actions than are left is worth no more than none)
    import planning.model_world as model_world

    horizons = []
    real = model_world.plan_with

    def spy(planner, domain, start, **kw):
        horizons.append(kw["horizon"])
        return real(planner, domain, start, **kw)

    monkeypatch.setattr(model_world, "plan_with", spy)
    far = {"frame": "table", "objects": [{"id": "o1", "model": "sprism_a", "x": 10, "y": 25},
                                         {"id": "o2", "model": "sprism_a", "x": -25, "y": 55}]}
    rec = run_episode(parse_scene(far, "far"), 1, EpisodeOptions(seed=1, world="model", max_actions=2),
                      model=MODEL, episodes=50, horizon=4)
    assert rec["actions"] and horizons == [2, 1][:len(rec["actions"])] and len(horizons) == len(rec["actions"])


def test_model_world_episode_with_the_search_planner():
    rec = run_episode(parse_scene(PAPER, "paper"), 1,
                      EpisodeOptions(seed=5, world="model", perception="truth", planner="search"), model=MODEL)
    check_episode_result(rec)
    assert rec["success"] and rec["actions"][0].startswith("push(o1,")
