"""The station whole: resting boxes, the paper's actions moving objects as they should, the CLI."""

import json

import numpy as np
import pytest

pytest.importorskip("pydrake")

from diagrams.run_action import simulate_action  # noqa: E402
from diagrams.station import (MakeStation, StationScenario, home_positions, object_poses_cm,  # noqa: E402
                              object_tilts_deg)
from relaff_drake.actions import parse_action  # noqa: E402
from relaff_drake.cli import main  # noqa: E402
from relaff_drake.scene import parse_scene  # noqa: E402


def scene(*objects):
    return parse_scene({"objects": [dict(zip(("id", "model", "x", "y"), o)) for o in objects]})


def act(sc, text):
    out = simulate_action(sc, parse_action(text))
    assert out.status.phase == "done"
    return out


def test_station_ports_are_named_instance_signal():
    station = MakeStation(StationScenario(scene(("o1", "sprism_a", 0, 40))))
    assert station.get_name() == "station"
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert inputs == {"robot.desired_state"}
    assert {"robot.state", "robot.hand_force", "plant.body_poses", "plant.contact_results",
            "scene_graph.query_object"} <= outputs
    plant = station.GetSubsystemByName("plant")
    ctx = plant.GetMyContextFromRoot(station.CreateDefaultContext())
    assert object_poses_cm(plant, ctx) == {"o1": pytest.approx((0.0, 40.0, 0.0), abs=1e-9)}
    # standing, then on its side: the tilt is the body's z axis from world Z
    assert object_tilts_deg(plant, ctx, ["o1"]) == {"o1": pytest.approx(0.0, abs=1e-9)}
    from pydrake.math import RigidTransform, RollPitchYaw

    body = plant.GetBodyByName("body", plant.GetModelInstanceByName("o1"))
    X = plant.EvalBodyPoseInWorld(ctx, body)
    plant.SetFreeBodyPose(ctx, body, RigidTransform(RollPitchYaw(np.pi / 2, 0.0, 0.3), X.translation()))
    assert object_tilts_deg(plant, ctx, ["o1"]) == {"o1": pytest.approx(90.0)}


def test_resting_objects_stay_within_2mm_over_5s():
    from pydrake.systems.analysis import Simulator

    sc = scene(("a", "sprism_a", -20, 30), ("b", "sprism_b", -16, 30),  # touching side by side
               ("c", "bprism_a", 5, 45), ("d", "lbar", 15, 62), ("e", "bprism_b", 30, 30))
    station = MakeStation(StationScenario(sc))
    sim = Simulator(station)
    root = sim.get_mutable_context()
    station.GetInputPort("robot.desired_state").FixValue(root, np.concatenate([home_positions(), np.zeros(14)]))
    plant = station.GetSubsystemByName("plant")
    pc = plant.GetMyContextFromRoot(root)

    def positions():
        return {o: plant.EvalBodyPoseInWorld(pc, plant.GetBodyByName("body", plant.GetModelInstanceByName(o)))
                .translation().copy() for o in sc.ids}

    start = positions()
    sim.AdvanceTo(5.0)
    end = positions()
    for o in sc.ids:
        assert np.linalg.norm(end[o] - start[o]) < 0.002, o  # no sinking, creeping or falling


def test_right_tap_moves_a_small_prism_about_10cm_left():
    out = act(scene(("o1", "sprism_a", 0, 40)), "tap(o1,right,10)")
    dx, dy = out.displacement("o1")
    assert 6 <= dx <= 14 and abs(dy) < 2
    assert out.heights_cm["o1"] == pytest.approx(4.0, abs=0.3)  # still upright


def test_left_tap_mirrors_the_right():
    right = act(scene(("o1", "sprism_a", 0, 40)), "tap(o1,right,10)").displacement("o1")
    left = act(scene(("o1", "sprism_a", 0, 40)), "tap(o1,left,10)").displacement("o1")
    assert -14 <= left[0] <= -6 and abs(left[1]) < 2
    assert abs(left[0] + right[0]) < 1.5


def test_push_moves_a_small_prism_about_15cm_away():
    out = act(scene(("o1", "sprism_a", -10, 30)), "push(o1,right,15)")
    dx, dy = out.displacement("o1")
    assert 10 <= dy <= 20 and abs(dx) < 3


def test_two_arm_push_moves_a_big_prism_away():
    out = act(scene(("o1", "bprism_a", 0, 30)), "push(o1,both,15)")
    dx, dy = out.displacement("o1")
    assert dy >= 8 and abs(dx) < 3


def test_tap_on_an_object_touching_a_neighbour_moves_the_neighbour():
    sc = scene(("o1", "sprism_a", -4, 40), ("o2", "sprism_b", 0, 40))  # o2 touches o1's left side
    out = act(sc, "tap(o1,right,10)")
    assert out.displacement("o2")[0] > 3
    assert out.displacement("o1")[0] > 2


def _write(tmp_path, data):
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(data))
    return str(p)


def test_cli_act_prints_json_before_and_after(tmp_path, capsys):
    path = _write(tmp_path, {"objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 40},
                                         {"id": "o2", "model": "lbar", "x": -20, "y": 60}]})
    assert main(["act", path, "--action", "tap(o1,left,10)", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["action"] == "tap(o1,left,10)"
    assert set(out["before"]) == set(out["after"]) == {"o1", "o2"}
    assert set(out["before"]["o1"]) == {"x", "y", "yaw_deg"}
    assert out["after"]["o1"]["x"] < out["before"]["o1"]["x"] - 5
    assert abs(out["after"]["o2"]["x"] - out["before"]["o2"]["x"]) < 0.5


def test_cli_act_refuses_unreachable_action_before_simulating(tmp_path, capsys, monkeypatch):
    import diagrams.run_action as ra

    def boom(*a, **k):
        raise AssertionError("simulated an unreachable action")

    monkeypatch.setattr(ra, "build_action_diagram", boom)
    path = _write(tmp_path, {"objects": [{"id": "far", "model": "sprism_a", "x": 35, "y": 45}]})
    assert main(["act", path, "--action", "tap(far,right,10)"]) == 2
    err = capsys.readouterr().err
    assert "'far'" in err and "right arm" in err and "tap" in err


@pytest.mark.parametrize("objects, words", [
    ([{"id": "o1", "model": "cylinder", "x": 0, "y": 40}], ["'o1'", "unknown model"]),
    ([{"id": "O1", "model": "sprism_a", "x": 0, "y": 40}], ["'O1'", "identifier"]),
    ([{"id": "o1", "model": "sprism_a", "x": 0, "y": 40}, {"id": "o1", "model": "lbar", "x": 0, "y": 60}],
     ["'o1'", "repeats"]),
    ([{"id": "o1", "model": "sprism_a", "x": 0, "y": 40}, {"id": "o2", "model": "sprism_b", "x": 1, "y": 41}],
     ["'o2'", "overlaps"]),
    ([{"id": "o1", "model": "sprism_a", "x": 0, "y": 90}], ["'o1'", "off the table"]),
    ([{"id": "o1", "model": "sprism_a", "x": "0", "y": 40}], ["'o1'", "number"]),
])
def test_cli_act_refuses_bad_scenes(tmp_path, capsys, monkeypatch, objects, words):
    import diagrams.run_action as ra

    monkeypatch.setattr(ra, "build_action_diagram", lambda *a, **k: pytest.fail("simulated a bad scene"))
    path = _write(tmp_path, {"objects": objects})
    assert main(["act", path, "--action", "tap(o1,right,10)"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1  # one line, no traceback
    for w in words:
        assert w in err


def test_cli_act_makes_the_folder_of_the_replay_before_simulating(tmp_path, capsys, monkeypatch):
    import types

    import diagrams.run_action as ra
    from relaff_drake.commands import _meshcat

    def simulate(scene, action, meshcat=None, record_html=None, check_reach=True):
        with open(record_html, "w") as f:  # as the real run does at its end (station.finish_recording)
            f.write("<html></html>")
        return types.SimpleNamespace(to_dict=lambda: {"action": str(action)})

    monkeypatch.setattr(ra, "simulate_action", simulate)
    monkeypatch.setattr(_meshcat, "open_meshcat", lambda show, record: None)
    path = _write(tmp_path, {"objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 40}]})
    replay = tmp_path / "nodir" / "act.html"
    assert main(["act", path, "--action", "tap(o1,right,10)", "--json", "--record", str(replay)]) == 0
    assert replay.read_text() == "<html></html>" and f"wrote {replay}" in capsys.readouterr().err
    # a folder that cannot be made is refused before anything is simulated
    monkeypatch.setattr(ra, "simulate_action", lambda *a, **k: pytest.fail("simulated without a place to write"))
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    assert main(["act", path, "--action", "tap(o1,right,10)", "--record", str(blocked / "act.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--record {blocked / 'act.html'}: {blocked} is a file, not a folder" in err


def test_cli_act_refuses_an_unknown_object(tmp_path, capsys):
    path = _write(tmp_path, {"objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 40}]})
    assert main(["act", path, "--action", "tap(o9,right,10)"]) == 2
    assert "'o9'" in capsys.readouterr().err


def test_same_seed_same_outcome():
    sc = scene(("o1", "sprism_a", -15, 35), ("o2", "sprism_b", -11, 35))
    a = simulate_action(sc, parse_action("tap(o1,right,10)"))
    simulate_action(scene(("o1", "bprism_a", 20, 40)), parse_action("tap(o1,left,20)"))  # other work between
    b = simulate_action(sc, parse_action("tap(o1,right,10)"))
    assert a.after == b.after


@pytest.mark.slow
@pytest.mark.parametrize("model, x, y, text, dx, dy", [
    ("sprism_a", -15, 35, "tap(o1,right,20)", (13, 24), (-2, 2)),
    ("bprism_a", 20, 40, "tap(o1,left,20)", (-24, -13), (-2, 2)),
    ("sprism_b", 10, 30, "push(o1,left,25)", (-3, 3), (19, 30)),
    ("bprism_b", -20, 45, "tap(o1,right,10)", (5, 14), (-2, 2)),
    ("lbar", 0, 30, "push(o1,both,25)", (-2, 2), (19, 30)),
    ("lbar", -10, 45, "tap(o1,right,10)", (5, 14), (-2, 2)),
    ("sprism_a", -30, 30, "push(o1,right,15)", (-3, 3), (10, 20)),
    ("sprism_b", 5, 50, "tap(o1,left,10)", (-14, -4), (-2, 2)),
])
def test_paper_actions_across_the_workspace(model, x, y, text, dx, dy):
    out = act(scene(("o1", model, x, y)), text)
    ddx, ddy = out.displacement("o1")
    assert dx[0] <= ddx <= dx[1] and dy[0] <= ddy <= dy[1]
    assert out.status.stopped_by_force is None and not out.status.notes


def test_hand_force_port_sees_the_stroke_and_nothing_at_rest():
    from pydrake.systems.analysis import Simulator

    from diagrams.run_action import belief_from_truth, build_action_diagram
    from planning.action_executor import ActionCommand

    sc = scene(("o1", "sprism_a", 0, 40))
    diagram, station, _ = build_action_diagram(StationScenario(sc))
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    diagram.GetInputPort("executor.command").FixValue(
        root, ActionCommand(parse_action("tap(o1,right,10)"), belief_from_truth(sc, "o1"), 1))
    force = station.GetOutputPort("robot.hand_force")
    status = diagram.GetOutputPort("executor.status")
    peak = {}
    t = 0.0
    while t < 4.0 and not (t > 0.1 and status.Eval(root).finished):
        t += 0.02
        sim.AdvanceTo(t)
        phase = status.Eval(root).phase
        f = force.Eval(station.GetMyContextFromRoot(root))
        peak[phase] = np.maximum(peak.get(phase, np.zeros(2)), f)
    assert max(peak["approach"]) < 1.0  # nothing touched on the way
    assert peak["stroke"][1] > 1.0 and peak["stroke"][0] == 0.0  # the right hand pushes the box


def test_executor_runs_successive_commands_in_one_simulation():
    from pydrake.systems.analysis import Simulator

    from diagrams.run_action import belief_from_truth, build_action_diagram
    from planning.action_executor import ActionCommand

    sc = scene(("a", "sprism_a", -12, 35), ("b", "sprism_b", 14, 35))
    diagram, station, _ = build_action_diagram(StationScenario(sc))
    plant = station.GetSubsystemByName("plant")
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    status = diagram.GetOutputPort("executor.status")
    command = diagram.GetInputPort("executor.command")
    for cid, text in ((1, "tap(a,right,10)"), (2, "tap(b,left,10)")):
        action = parse_action(text)
        command.FixValue(root, ActionCommand(action, belief_from_truth(sc, action.obj), cid))
        t_end = root.get_time() + 8.0
        while root.get_time() < t_end:
            sim.AdvanceTo(root.get_time() + 0.1)
            st = status.Eval(root)
            if st.command_id == cid and st.finished:
                break
        assert st.command_id == cid and st.phase == "done"
    poses = object_poses_cm(plant, plant.GetMyContextFromRoot(root), sc.ids)
    assert poses["a"][0] > -12 + 5 and poses["b"][0] < 14 - 5
