"""Action recognition (`relaff recognize-eval`) on a small hand-written affordance program."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("relaff_drake.dc")

from relaff_drake.actions import paper_actions, parse_action  # noqa: E402
from relaff_drake.cli import main  # noqa: E402
from relaff_drake.evaluation.recognition import (  # noqa: E402
    Domain, NoiseModel, confusion_table, generate_setting, kde_loglik, predict, predictive_loglik,
    recognition_table, summarize_recognition, trial,
)

TRANSITION = Path(__file__).resolve().parents[1] / "models" / "affordances" / "transition.dc"
# Every action of the repertoire has its own effect on the main object (variances in cm^2).
PROGRAM = f""":- include('{TRANSITION}').
displX(M):t ~ gaussian(10, 0.5) := action(tap(M, right, 10)).
displX(M):t ~ gaussian(19, 0.5) := action(tap(M, right, 20)).
displX(M):t ~ gaussian(-10, 0.5) := action(tap(M, left, 10)).
displX(M):t ~ gaussian(-19, 0.5) := action(tap(M, left, 20)).
displY(M):t ~ gaussian(14, 0.5) := action(push(M, Arm, 15)).
displY(M):t ~ gaussian(24, 0.5) := action(push(M, Arm, 25)).
displX(M):t ~ gaussian(3, 0.5) := action(push(M, left, D)).
displX(M):t ~ gaussian(-3, 0.5) := action(push(M, right, D)).
"""


@pytest.fixture
def program(tmp_path):
    path = tmp_path / "affordances.dc"
    path.write_text(PROGRAM)
    return path


def test_an_object_the_program_leaves_in_place_has_the_perception_noise_exactly():
    samples = np.full((50, 2), [3.0, 4.0])
    got = kde_loglik(samples, np.array([3.5, 4.0]), sigma_cm=0.5)
    assert got == pytest.approx(-0.5 * 1.0 - math.log(2 * math.pi * 0.25))


def test_kde_of_a_gaussian_clause_is_that_gaussian_widened_by_noise_and_scott_smoothing():
    rng = np.random.default_rng(0)
    n, var, sigma = 4000, 2.0, 0.5
    samples = np.column_stack([rng.normal(13.0, math.sqrt(var), n), np.zeros(n)])  # y deterministic
    obs = np.array([15.0, 0.2])
    got = kde_loglik(samples, obs, sigma)
    vx = var * (1 + n ** (-2 / 5)) + sigma ** 2  # Scott's factor with one random coordinate
    expected = (-0.5 * (2.0 ** 2 / vx + 0.2 ** 2 / sigma ** 2) - math.log(2 * math.pi)
                - 0.5 * math.log(vx * sigma ** 2))
    assert got == pytest.approx(expected, abs=0.05)


def test_every_object_counts_and_an_unexplained_move_costs_a_bounded_penalty():
    before = np.array([[0.0, 30.0], [10.0, 45.0]])
    stays = np.broadcast_to(before, (20, 2, 2)).copy()
    observed = before.copy()
    noise = NoiseModel(sigma_cm=0.5, outlier_p=0.02, outlier_sd_cm=15.0)
    still = predictive_loglik(stays, observed, before, noise)
    observed[1] += [6.0, 0.0]  # the second object moved, the candidate says it stays
    moved = predictive_loglik(stays, observed, before, noise)
    assert still - moved > 5  # the neighbour's move is evidence against the candidate ...
    no_outliers = predictive_loglik(stays, observed, before, NoiseModel(0.5, 0.0, 15.0))
    assert moved - no_outliers > 50  # ... but does not overrule every other object (72 nats without)
    pushed = stays.copy()
    pushed[:, 1] += [6.0, 0.0]
    assert predictive_loglik(pushed, observed, before, noise) > still - 1  # a candidate that moves it


def test_predictions_marginalise_as_the_paper_does():
    a = {parse_action("tap(o1,right,10)"): math.log(0.4), parse_action("push(o2,left,15)"): math.log(0.35),
         parse_action("push(o3,left,15)"): math.log(0.1), parse_action("push(o3,right,15)"): math.log(0.15)}
    p = predict(a)
    assert str(p.pair) == "tap(o1,right,10)" and p.pair_p == pytest.approx(0.4)
    assert p.action == "push(left,15)" and p.action_p == pytest.approx(0.45)  # summed over objects
    assert p.kind == "push(15)" and p.kind_p == pytest.approx(0.6)  # summed over objects and arms
    assert p.obj == "o1" and p.obj_p == pytest.approx(0.4)
    assert p.obj_kind == ("o1", "tap(10)") and p.obj_kind_p == pytest.approx(0.4)


def test_summary_counts_the_confusion_of_actions():
    def rec(executed, predicted, ok):
        return {"error": None, "executed": executed, "predicted_action": predicted, "candidates": 4,
                "object_ok": True, "kind_ok": True, "object_kind_ok": True, "action_ok": ok, "both_ok": ok,
                "arm_ok": ok, "p_object": 1.0, "p_kind": 0.9, "p_object_kind": 0.9, "p_action": 0.5,
                "p_pair": 0.5, "before": {}, "after": {}}
    recs = [rec("push(o1,left,15)", "push(left,15)", True), rec("push(o2,left,15)", "push(right,15)", False),
            rec("tap(o1,right,10)", "tap(right,10)", True), {"error": "no applicable action", "candidates": 0}]
    s = summarize_recognition(recs)
    assert s["recognised"] == 3 and s["skipped"] == 1 and s["random_choice"] == pytest.approx(0.25)
    assert s["action"]["success"] == 2 and s["kind"]["accuracy"] == 1.0 and s["arm"]["success"] == 2
    assert s["action_confusion"] == {"push(left,15)": {"push(left,15)": 1, "push(right,15)": 1},
                                     "tap(right,10)": {"tap(right,10)": 1}}
    table = confusion_table(s)
    assert "| push(left,15) | 1 | 1 | . | 2 | 50% |" in table and "| tap(right,10) | . | . | 1 | 1 | 100% |" in table
    assert "| A (kind, distance) | 3 | 3 | 100.0% | 90.0% |" in recognition_table(s)


def test_settings_have_objects_in_front_and_behind():
    s = generate_setting(3, 6, seed=1)
    assert len(s.objects) == 6 and sum(o.y < 34 for o in s.objects) == 3
    assert generate_setting(3, 6, seed=1) == s and generate_setting(4, 6, seed=1) != s


def test_model_world_recognition_is_accurate_and_reproducible(program):
    # 12 settings: in one (setting 2) a left push's paddle sweeps the box beside the pushed one
    # (transition.dc), both move forward, and the program reads it as the other's push
    recs = [trial(i, generate_setting(i, 6, 0), program, world="model", samples=200, noise=NoiseModel(),
                  perception_noise_cm=0.0, seed=0) for i in range(12)]
    s = summarize_recognition(recs)
    assert s["recognised"] == 12 and s["candidates_mean"] == 60
    assert s["object"]["accuracy"] >= 0.85 and s["action"]["accuracy"] >= 0.85 and s["both"]["accuracy"] >= 0.75
    again = trial(5, generate_setting(5, 6, 0), program, world="model", samples=200, noise=NoiseModel(),
                  perception_noise_cm=0.0, seed=0)
    assert again == recs[5]


def test_recognize_eval_command(program, tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["recognize-eval", "--model", str(program), "--world", "model", "--settings", "3",
                 "--objects", "4", "--samples", "100", "--candidates", "all", "--no-progress", "--out", str(out)]) == 0
    assert "| ObjMain | 3 |" in capsys.readouterr().out
    data = json.loads((out / "recognition.json").read_text())
    assert len(data["trials"]) == 3 and data["command"].startswith("relaff recognize-eval --model")
    # which code made it, as `relaff eval` records in run.json (None outside a git checkout)
    from relaff_drake.evaluation.provenance import git_commit
    assert "git" in data and data["git"] == git_commit()
    assert "| ObjMain and A (kind, distance) | 3 |" in (out / "recognition.md").read_text()
    assert main(["recognize-eval", "--model", str(program), "--world", "model", "--settings", "3",
                 "--objects", "4", "--samples", "100", "--candidates", "all", "--no-progress", "--workers", "2",
                 "--out", str(out / "w2")]) == 0
    assert json.loads((out / "w2" / "recognition.json").read_text())["trials"] == data["trials"]
    # the default candidates: the robot's applicability clauses (action spaces, occlusion)
    assert main(["recognize-eval", "--model", str(program), "--world", "model", "--settings", "2",
                 "--objects", "6", "--samples", "100", "--no-progress", "--out", str(out / "app")]) == 0
    app = json.loads((out / "app" / "recognition.json").read_text())
    assert "--candidates applicable" in app["command"] and app["summary"]["candidates_mean"] < 60
    assert "Confusion of actions" in (out / "app" / "recognition.md").read_text()
    page = tmp_path / "results.md"
    assert main(["report", str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert "## `rec`: action recognition" in text and "| ObjMain and A (kind, distance) | 3 |" in text
    assert "relaff recognize-eval --model" in text
    assert main(["recognize-eval", "--model", str(tmp_path / "none.dc"), "--world", "model"]) == 2
    assert "no such file" in capsys.readouterr().err
    # without --model, the shipped program (the command names none)
    assert main(["recognize-eval", "--world", "model", "--settings", "1", "--samples", "100", "--no-progress",
                 "--out", str(out / "default")]) == 0
    default = json.loads((out / "default" / "recognition.json").read_text())
    assert default["command"].startswith("relaff recognize-eval --model models/affordances/default.dc ")


@pytest.mark.slow
def test_physics_recognition_runs_one_setting(program):
    pytest.importorskip("diagrams.run_action", reason="needs the station's simulate_action (issue 2)")
    from relaff_drake.commands.recognize_eval import physics_executor, robot_domain

    rec = trial(0, generate_setting(0, 6, 0), program, world="physics", samples=200, noise=NoiseModel(),
                perception_noise_cm=0.0, seed=0, execute=physics_executor(), domain=robot_domain())
    assert rec["error"] is None, rec["error"]
    assert rec["executed"] in {str(a) for a in paper_actions([f"o{i}" for i in range(1, 7)])}


def test_candidates_are_the_domains_applicable_actions_and_one_of_them_is_executed(program, tmp_path):
    rules = tmp_path / "applicability.dc"
    rules.write_text("applicable(tap(O, right, 10)):t := object(O), coordX(O):t ~= X, X > 0.\n"
                     "applicable(push(O, left, 15)):t := object(O), coordX(O):t ~= X, X =< 0.\n")
    scene = generate_setting(2, 6, 0)
    rec = trial(2, scene, program, world="model", samples=100, noise=NoiseModel(), perception_noise_cm=0.0,
                seed=0, domain=Domain(str(rules)))
    expected = {f"tap({o.id},right,10)" if o.x > 0 else f"push({o.id},left,15)" for o in scene.objects}
    assert rec["error"] is None and rec["candidates"] == 6 and rec["executed"] in expected
    assert rec["both_ok"]


def _pushes_abort(scene, action):
    """A world in which every push's approach is stopped and a tap moves its object by +8 cm in x."""
    from relaff_drake.evaluation.recognition import Executed

    after = {o.id: (o.x + (8.0 if o.id == action.obj else 0.0), o.y) for o in scene.objects}
    if action.kind == "push":
        return Executed(after, performed=False, note="force stop on approach")
    return Executed(after)


def test_an_action_whose_stroke_never_happened_is_followed_by_another(program):
    rec = trial(1, generate_setting(1, 6, 0), program, world="physics", samples=100, noise=NoiseModel(),
                perception_noise_cm=0.0, seed=0, execute=_pushes_abort)
    assert rec["error"] is None and rec["executed"].startswith("tap(")
    assert all(a.startswith("push(") and "force stop" in a for a in rec["aborted"])
    assert summarize_recognition([rec])["aborted_attempts"] == len(rec["aborted"])
