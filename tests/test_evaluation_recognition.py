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
    generate_setting, predict, predictive_loglik, summarize_recognition, trial,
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


def test_predictive_loglik_is_the_blurred_sample_density():
    samples = np.zeros((4, 1, 2))
    samples[2:, 0, 0] = 2.0  # half the samples at (0, 0), half at (2, 0)
    got = predictive_loglik(samples, np.array([[0.0, 0.0]]), sigma_cm=1.0)
    expected = math.log(0.5 * (1 + math.exp(-2.0)) / (2 * math.pi))
    assert got == pytest.approx(expected)


def test_predictions_marginalise_as_the_paper_does():
    a = {parse_action("tap(o1,right,10)"): math.log(0.4), parse_action("push(o2,left,15)"): math.log(0.35),
         parse_action("push(o3,left,15)"): math.log(0.25)}
    p = predict(a)
    assert str(p.pair) == "tap(o1,right,10)" and p.pair_p == pytest.approx(0.4)
    assert p.action == "push(left,15)" and p.action_p == pytest.approx(0.6)  # summed over objects
    assert p.obj == "o1" and p.obj_p == pytest.approx(0.4)


def test_settings_have_objects_in_front_and_behind():
    s = generate_setting(3, 6, seed=1)
    assert len(s.objects) == 6 and sum(o.y < 34 for o in s.objects) == 3
    assert generate_setting(3, 6, seed=1) == s and generate_setting(4, 6, seed=1) != s


def test_model_world_recognition_is_accurate_and_reproducible(program):
    recs = [trial(i, generate_setting(i, 6, 0), program, world="model", samples=200, sigma_cm=1.0,
                  perception_noise_cm=0.0, seed=0) for i in range(6)]
    s = summarize_recognition(recs)
    assert s["recognised"] == 6 and s["candidates_mean"] == 60
    assert s["object"]["accuracy"] >= 0.85 and s["action"]["accuracy"] >= 0.85 and s["both"]["accuracy"] >= 0.75
    again = trial(5, generate_setting(5, 6, 0), program, world="model", samples=200, sigma_cm=1.0,
                  perception_noise_cm=0.0, seed=0)
    assert again == recs[5]


def test_recognize_eval_command(program, tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["recognize-eval", "--model", str(program), "--world", "model", "--settings", "3",
                 "--objects", "4", "--samples", "100", "--no-progress", "--out", str(out)]) == 0
    assert "| ObjMain | 3 |" in capsys.readouterr().out
    data = json.loads((out / "recognition.json").read_text())
    assert len(data["trials"]) == 3 and data["command"].startswith("relaff recognize-eval --model")
    assert "| ObjMain and A | 3 |" in (out / "recognition.md").read_text()
    assert main(["recognize-eval", "--model", str(program), "--world", "model", "--settings", "3",
                 "--objects", "4", "--samples", "100", "--no-progress", "--workers", "2", "--out", str(out / "w2")]) == 0
    assert json.loads((out / "w2" / "recognition.json").read_text())["trials"] == data["trials"]
    page = tmp_path / "results.md"
    assert main(["report", str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert "## `rec`: action recognition" in text and "| ObjMain and A | 3 |" in text
    assert "relaff recognize-eval --model" in text
    assert main(["recognize-eval", "--model", str(tmp_path / "none.dc"), "--world", "model"]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.slow
def test_physics_recognition_runs_one_setting(program):
    pytest.importorskip("diagrams.run_action", reason="needs the station's simulate_action (issue 2)")
    from relaff_drake.commands.recognize_eval import physics_executor

    rec = trial(0, generate_setting(0, 6, 0), program, world="physics", samples=200, sigma_cm=1.0,
                perception_noise_cm=0.0, seed=0, execute=physics_executor())
    assert rec["error"] is None, rec["error"]
    assert rec["executed"] in {str(a) for a in paper_actions([f"o{i}" for i in range(1, 7)])}
