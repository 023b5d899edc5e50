"""The closed loop in physics (diagrams/closed_loop.py) and `relaff run`."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pydrake")

from diagrams.closed_loop import LoopOptions, run_episode, run_loop  # noqa: E402
from planning.goals import load_goal  # noqa: E402
from relaff_drake.cli import main  # noqa: E402
from relaff_drake.evaluation.records import EpisodeOptions, check_episode_result  # noqa: E402
from relaff_drake.scene import parse_scene, save_scene  # noqa: E402

MODEL = str(Path(__file__).parent / "fixtures" / "planner" / "paper_model.dc")
# The paper's section 5.3 example: two small prisms at (10, 35) and (12, 55); Goal 1 (near).
PAPER = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": 10, "y": 35},
                                 {"id": "o2", "model": "sprism_b", "x": 12, "y": 55}]})


def test_closed_loop_reaches_goal_1_on_two_objects():
    steps = []
    r = run_loop(PAPER, load_goal(1), LoopOptions(perception="truth", model=MODEL, episodes=300, seed=0),
                 on_step=steps.append)
    assert r.success and r.reason == "goal"
    assert 1 <= len(r.actions) <= 2
    # Every step was reported as it happened; the last is the stop on the goal.
    assert [s["index"] for s in steps] == list(range(len(r.actions) + 1))
    assert steps[-1]["action"] is None and steps[-1]["goal_belief"] >= 0.5
    first = steps[0]
    assert first["action"] == r.actions[0] and first["q"] == max(first["q_table"].values())
    # The belief followed the objects: each decision's belief is within 1 cm of the truth.
    for s in steps:
        for o in s["belief"]["objects"]:
            tx, ty = s["truth"][o["id"]]
            assert abs(o["x"] - tx) < 1.0 and abs(o["y"] - ty) < 1.0, (s["index"], o, s["truth"])
    # The true yaws are recorded beside the centres, so that a step can be replayed as it stood.
    assert steps[0]["truth_yaw_deg"] == {"o1": 0.0, "o2": 0.0}
    assert all(s["truth_yaw_deg"].keys() == s["truth"].keys() for s in steps)
    # and how far each box leans from upright: these stay standing
    assert all(s["truth_tilt_deg"].keys() == s["truth"].keys() for s in steps)
    assert all(t < 3.0 for s in steps for t in s["truth_tilt_deg"].values())
    # The objects really ended near each other (the harness's truth).
    (x1, y1, _), (x2, y2, _) = r.final["o1"], r.final["o2"]
    assert (x1 - x2) ** 2 + (y1 - y2) ** 2 < 100
    assert len(r.motor_ok_steps) == len(r.actions) and len(r.perception_ok_steps) == len(r.actions) + 1
    assert all(r.perception_ok_steps)  # truth perception is within 2 cm by construction


def test_the_diagram_is_wired_with_named_systems():
    from diagrams.closed_loop import build_closed_loop

    loop = build_closed_loop(PAPER, load_goal(1), LoopOptions(perception="stereo", model=MODEL,
                                                              missed_detection=0.1))
    names = {s.get_name() for s in loop.diagram.GetSystems()}
    assert {"station", "stereo_perception", "perception_faults", "affordance_state_estimator",
            "affordance_planner", "action_executor"} <= names
    # The estimator and the planner are fed only by perception and the executor: never the plant.
    for system in (loop.estimator, loop.planner):
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            sources = [src.get_name() for (dst, dst_port), (src, _) in loop.diagram.connection_map().items()
                       if dst.get_name() == system.get_name() and dst_port == port.get_index()]
            assert len(sources) == 1, (port.get_name(), sources)
            assert sources[0] in ("perception_faults", "action_executor", "affordance_planner",
                                  "affordance_state_estimator"), (port.get_name(), sources)


def test_each_loop_reseeds_the_ik_restarts_so_an_episode_does_not_depend_on_the_ones_before():
    # The MotorSkills (and their IK's random-restart generator) are one per process: a loop must
    # start them from its own seed, or what a worker ran before changes its strokes.
    from diagrams.closed_loop import build_closed_loop
    from diagrams.run_action import motor_skills

    motor_skills().ik.rng.uniform(size=17)  # as if earlier episodes had drawn restarts
    build_closed_loop(PAPER, load_goal(1), LoopOptions(perception="truth", model=MODEL, seed=7))
    assert motor_skills().ik.rng.bit_generator.state == np.random.default_rng(7).bit_generator.state


def test_no_applicable_action_ends_cleanly(tmp_path, capsys):
    # Far corners of the table: outside every arm's action space (planning/reachability.py).
    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": -46, "y": 70},
                                     {"id": "o2", "model": "sprism_a", "x": 46, "y": 70}]})
    path = tmp_path / "corners.json"
    save_scene(scene, path)
    code = main(["run", str(path), "--goal", "1", "--perception", "truth", "--model", MODEL, "--json"])
    out = capsys.readouterr()
    assert code == 0
    result = json.loads(out.out)
    assert result["success"] is False and result["actions"] == [] and result["reason"] == "no applicable action"
    assert len(result["steps"]) == 1
    assert "no applicable action" in out.err


def test_objects_never_seen_end_the_loop_cleanly():
    # every detection dropped: no belief can start, so nothing is planned or done, and no exception
    options = LoopOptions(perception="truth", model=MODEL, episodes=50, missed_detection=1.0)
    r = run_loop(PAPER, load_goal(1), options)
    assert r.reason == "objects not seen" and not r.success and r.actions == [] and r.steps == []
    assert "did not see o1, o2" in r.notes[0] and r.perception_ok_steps == [False]
    from relaff_drake.evaluation.faults import Faults

    rec = run_episode(PAPER, 1, EpisodeOptions(seed=0, world="physics", perception="truth", model=MODEL,
                                               faults=Faults(missed_detection=1.0)))
    check_episode_result(rec)
    assert rec["stop_reason"] == "objects not seen" and rec["success"] is False and not rec["perception_ok"]


def test_bad_goal_and_missing_model_are_one_clear_line(tmp_path, capsys):
    path = tmp_path / "paper.json"
    save_scene(PAPER, path)
    assert main(["run", str(path), "--goal", "2", "--model", MODEL]) == 2
    err = capsys.readouterr().err
    assert "bprism" in err and err.count("\n") == 1
    assert main(["run", str(path), "--goal", "1", "--model", str(tmp_path / "nope.dc")]) == 2
    assert "nope.dc: no such file" in capsys.readouterr().err
    assert main(["run", str(path)]) == 2
    assert "give a goal" in capsys.readouterr().err


def _fake_loop(calls):
    """A stand-in for run_loop that writes the replay where the real one does: after the loop."""
    import types

    def run_loop(scene, goal, options, meshcat=None, record_html=None, on_step=None):
        calls.append(record_html)
        Path(record_html).write_text("<html></html>")
        return types.SimpleNamespace(reason="goal", success=True, actions=[], notes=[], sim_seconds=0.0,
                                     wall_seconds=0.0, to_json=lambda: {"success": True})
    return run_loop


def test_run_and_demo_make_the_folder_of_the_replay_before_the_loop(tmp_path, capsys, monkeypatch):
    import types

    import diagrams.closed_loop
    import pydrake.geometry
    from relaff_drake.commands import _meshcat

    calls = []
    monkeypatch.setattr(diagrams.closed_loop, "run_loop", _fake_loop(calls))
    monkeypatch.setattr(_meshcat, "open_meshcat", lambda show, record: None)
    monkeypatch.setattr(pydrake.geometry, "Meshcat", lambda: types.SimpleNamespace(web_url=lambda: "http://x"))
    path = tmp_path / "paper.json"
    save_scene(PAPER, path)
    replay = tmp_path / "nodir" / "x.html"
    assert main(["run", str(path), "--goal", "1", "--perception", "truth", "--model", MODEL, "--json",
                 "--record", str(replay)]) == 0
    assert replay.read_text() == "<html></html>"
    demo_replay = tmp_path / "other" / "nodir" / "d.html"
    assert main(["demo", "--model", MODEL, "--record", str(demo_replay)]) == 0
    assert demo_replay.read_text() == "<html></html>" and f"replay saved to {demo_replay}" in capsys.readouterr().out
    # a folder that cannot be made is one line before the loop runs
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    for argv in (["run", str(path), "--goal", "1", "--model", MODEL], ["demo", "--model", MODEL]):
        assert main([*argv, "--record", str(blocked / "r.html")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{blocked} is a file, not a folder" in err
    assert len(calls) == 2


@pytest.mark.slow
def test_run_episode_with_stereo_perception_gives_a_valid_record():
    # The harness's entry point on the robot's eyes.
    rec = check_episode_result(run_episode(PAPER, 1, EpisodeOptions(seed=1, perception="stereo", model=MODEL)))
    assert rec["success"] is True and rec["actions"]
    assert len(rec["motor_ok_steps"]) == len(rec["actions"])
    assert len(rec["plan_seconds"]) == len(rec["actions"])
    # The eyes put every centre within 2 cm of the truth at every snapshot. (perception_ok also
    # checks the paper's size, which stereo overestimates for far prisms: not asserted here.)
    for step in rec["steps"]:
        for o in step["belief"]["objects"]:
            tx, ty = step["truth"][o["id"]]
            assert o["seen"] and abs(o["seen_x"] - tx) < 2 and abs(o["seen_y"] - ty) < 2
            # the yaw the executor acts on, kept for replays (a box's yaw is defined modulo 180)
            assert abs((o["last_seen_yaw_deg"] - step["truth_yaw_deg"][o["id"]] + 90) % 180 - 90) < 5


def test_motor_criterion_judges_true_effects_against_exploration():
    import numpy as np

    from diagrams.closed_loop import _motor_ok
    from relaff_drake.evaluation.criteria import EffectEnvelope

    class B:  # the part of a Belief the criterion reads
        def __init__(self, action, predicted=True):
            self.action, self.effect_predicted = action, predicted

    env = EffectEnvelope({("push", "left", 15.0, "sprism"): (np.array([-1.0, 12.0]), np.array([1.0, 15.0]))})
    before = {"belief": B(None), "truth": {"o1": (10, 35, 0), "o2": (12, 55, 0)}}
    pushed = {"belief": B("push(o1,left,15)"), "truth": {"o1": (10.2, 48.5, 3), "o2": (12, 55, 0)}}
    assert _motor_ok(PAPER, before, pushed, env)
    short = {"belief": B("push(o1,left,15)"), "truth": {"o1": (10.2, 40, 3), "o2": (12, 55, 0)}}
    assert not _motor_ok(PAPER, before, short, env)  # moved less than exploration ever saw
    spun = {"belief": B("push(o1,left,15)"), "truth": {"o1": (10.2, 48.5, 45), "o2": (12, 55, 0)}}
    assert not _motor_ok(PAPER, before, spun, env)  # turned by more than 30 degrees
    hit = {"belief": B("push(o1,left,15)"), "truth": {"o1": (10.2, 48.5, 3), "o2": (12, 60, 0)}}
    assert not _motor_ok(PAPER, before, hit, env)  # a secondary effect exploration never saw
    assert not _motor_ok(PAPER, before, {"belief": B(None), "truth": before["truth"]}, env)  # not executed
    # A left-arm action is judged by the mirror image of what the right arm did in exploration.
    env.main[("tap", "right", 10.0, "sprism")] = (np.array([9.0, -1.0]), np.array([11.0, 1.0]))
    tapped = {"belief": B("tap(o1,left,10)"), "truth": {"o1": (0.0, 35, -5), "o2": (12, 55, 0)}}
    assert _motor_ok(PAPER, before, tapped, env)
    wrong_way = {"belief": B("tap(o1,left,10)"), "truth": {"o1": (20.0, 35, -5), "o2": (12, 55, 0)}}
    assert not _motor_ok(PAPER, before, wrong_way, env)
    # Without exploration data: the estimator's verdict.
    assert _motor_ok(PAPER, before, short, None) and not _motor_ok(PAPER, before, {**short, "belief": B("x", False)}, None)


@pytest.mark.slow
def test_demo_command(tmp_path, capsys):
    # What a user runs: the shipped learned model (the fixture only until one ships).
    from planning.domain import DEFAULT_MODEL

    replay = tmp_path / "demo.html"
    model = [] if DEFAULT_MODEL.exists() else ["--model", MODEL]
    assert main(["demo", *model, "--record", str(replay)]) == 0
    out = capsys.readouterr().out
    assert "watch it live: http://" in out and f"replay saved to {replay}" in out
    assert "goal REACHED" in out
    assert replay.stat().st_size > 500_000


def test_a_users_goal_file_is_planned_for_and_judged_on_the_truth(tmp_path):
    from diagrams.closed_loop import true_goal_holds

    goal_file = tmp_path / "o1_in_shelf.dc"
    goal_file.write_text(":- include('%s').\ngoal:t := inshelf(o1):t.\n"
                         % (Path(__file__).parents[1] / "planning" / "goals" / "relations.dc"))
    goal = load_goal(goal_file=goal_file)
    assert not true_goal_holds(goal, PAPER, {"o1": (10, 35, 0), "o2": (12, 55, 0)})
    assert true_goal_holds(goal, PAPER, {"o1": (10, 45, 0), "o2": (12, 55, 0)})
    r = run_loop(PAPER, goal, LoopOptions(perception="truth", model=MODEL, episodes=200))
    assert r.success and r.reason == "goal" and r.final["o1"][1] > 40


@pytest.mark.slow
def test_a_physics_episode_is_the_same_after_another_episode_in_the_process():
    # The audit's case: eval/paper.json's g4_n6_c00 failed after g1_n2_c00 in the same worker and
    # succeeded alone, because the IK's restarts went on from the first episode's draws.
    from relaff_drake.scene import load_scene_list

    scenes = {s.name: s for s in load_scene_list(Path(__file__).parent.parent / "eval" / "paper.json")}
    seeds = {"g4_n6_c00": 2433002481, "g1_n2_c00": 2968811710}  # their seeds in `relaff eval --seed 0`

    def episode(name):
        rec = run_episode(scenes[name], scenes[name].goal, EpisodeOptions(seed=seeds[name], planner="search"))
        steps = [{k: v for k, v in step.items() if k != "plan_seconds"} for step in rec["steps"]]  # wall time
        return {"steps": steps, **{k: rec[k] for k in ("success", "actions", "sim_seconds", "motor_ok_steps")}}

    first = episode("g4_n6_c00")
    episode("g1_n2_c00")
    assert episode("g4_n6_c00") == first
