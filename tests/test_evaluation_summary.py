"""Summary statistics, Table 8, Figure 13 and docs/results.md on hand-made episode records."""

import json

import pytest

from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults, parse_faults
from relaff_drake.evaluation.records import append_record, make_record
from relaff_drake.evaluation.results_doc import write_results_doc
from relaff_drake.evaluation.resultdir import write_results
from relaff_drake.evaluation.summary import summarize
from relaff_drake.evaluation.tables import objects_label, table8

# The paper's Table 8 goal successes, per goal, for 2, 3 and 6 objects (10 configurations each):
# rows 72.5 (9.57), 57.5 (17.07), 55 (23.8).
PAPER_SUCCESSES = {2: (8, 7, 8, 6), 3: (8, 6, 5, 4), 6: (8, 7, 4, 3)}


def paper_like_records(error_cell=None):
    """120 records reproducing the paper's goal-success pattern; actions = goal number, motor ok
    on the first 5 of 10, perception ok on the first 8; per-step flags on every action."""
    recs, index = [], 0
    for n, per_goal in PAPER_SUCCESSES.items():
        for goal, wins in zip((1, 2, 3, 4), per_goal):
            for c in range(10):
                if (goal, n, c) == error_cell:
                    recs.append(make_record(index, index, None, goal, n, result=None, status="error",
                                            error="RuntimeError: boom"))
                else:
                    k = goal
                    recs.append(make_record(index, index, f"g{goal}_n{n}_c{c}", goal, n, seconds=2.0, result={
                        "success": c < wins, "actions": ["push(o1,both,15)"] * k,
                        "motor_ok": c < 5, "perception_ok": c < 8, "plan_seconds": [0.01 * n] * k,
                        "motor_ok_steps": [c < 5] + [True] * (k - 1), "perception_ok_steps": [c < 8] * (k + 1)}))
                index += 1
    return recs


def test_rows_are_means_and_stds_over_the_goal_means_as_in_the_paper():
    s = summarize(paper_like_records())
    two, three, six = (s["by_objects"][k]["goal_success"] for k in ("2", "3", "6"))
    assert two["mean"] == pytest.approx(0.725) and two["std"] == pytest.approx(0.0957, abs=5e-5)
    assert three["mean"] == pytest.approx(0.575) and three["std"] == pytest.approx(0.1708, abs=5e-5)
    assert six["mean"] == pytest.approx(0.55) and six["std"] == pytest.approx(0.2380, abs=5e-5)
    overall = s["all_goals"]["goal_success"]
    assert overall["mean"] == pytest.approx(0.61667, abs=1e-5) and overall["std"] == pytest.approx(0.18007, abs=1e-5)
    assert s["by_objects"]["2"]["actions"]["mean"] == pytest.approx(2.5)
    assert s["by_objects"]["2"]["actions"]["std"] == pytest.approx(1.29099, abs=1e-5)
    assert s["all_goals"]["motor_success"]["mean"] == pytest.approx(0.5)
    assert s["all_goals"]["motor_success"]["std"] == pytest.approx(0.0)
    assert s["all_goals"]["perception_success"]["mean"] == pytest.approx(0.8)
    # per action: 300 actions, of which the 60 first actions of episodes c >= 5 failed
    assert s["per_action"]["motor_success"] == {"success": pytest.approx(240 / 300), "count": 300}
    assert s["per_action"]["perception_success"]["count"] == 420
    assert s["plan_seconds"]["by_objects"]["6"]["median"] == pytest.approx(0.06)
    assert s["episode_seconds"]["total"] == pytest.approx(240.0)
    assert (s["episodes"], s["errors"], s["timeouts"]) == (120, 0, 0)
    assert s["stop_reasons"] == {"not given": 120}


def test_an_episode_that_raised_is_a_goal_failure_and_unknown_for_the_skills():
    s = summarize(paper_like_records(error_cell=(1, 2, 0)))  # a success in the paper pattern
    cell = next(c for c in s["cells"] if (c["goal"], c["objects"]) == (1, 2))
    assert cell["goal_success"] == pytest.approx(0.7) and cell["errors"] == 1
    assert cell["motor_success"] == pytest.approx(4 / 9)  # 4 of the 9 known
    assert cell["actions"] == pytest.approx(0.9)  # the raised one executed none
    assert s["errors"] == 1
    recs = paper_like_records(error_cell=(1, 2, 0))
    for r in recs[1:]:
        r["stop_reason"] = "goal" if r["success"] else "budget"
    assert summarize(recs)["stop_reasons"] == {"goal": 73, "budget": 46, "error": 1}
    assert "Stops: goal 73, budget 46, error 1." in table8(summarize(recs))


def test_table8_markdown():
    s = summarize(paper_like_records())
    perfect = summarize([dict(r, success=True, motor_ok=True, perception_ok=True) for r in paper_like_records()])
    text = table8(s, perfect)
    lines = text.splitlines()
    assert lines[0].startswith("|  | Goal success (%) (± std. dev.) | Average # of actions")
    assert "| Two objects | 72.50 (9.57) | 2.50 (1.29) | 50.00 (0.00) | 80.00 (0.00) |" in lines
    assert "| Six objects | 55.00 (23.80) |" in text
    assert "| All goals | 61.67 (18.01) |" in text
    assert "| Perfect world | 100.00 (0.00) | 2.50 (1.17) | 100.00 (0.00) | 100.00 (0.00) |" in lines
    assert "| Per action exec. | - | - | 80.00 | " in text
    assert "120 episodes (0 raised, 0 timed out)" in text
    assert "Perfect world" not in table8(s)


def test_single_goal_rows_have_no_std():
    recs = [r for r in paper_like_records() if r["goal"] == 1]
    text = table8(summarize(recs))
    assert "| Two objects | 80.00 | 1.00 | 50.00 | 80.00 |" in text


def fill_dir(path, records, config, scenes_sha256="abc", git="0123abc"):
    path.mkdir(parents=True)
    (path / "run.json").write_text(json.dumps({
        "config": config, "scenes_sha256": scenes_sha256, "n_scenes": 120,
        "commands": [{"command": f"relaff eval --out {path.name}", "started_utc": "2026-12-12T14:00:00+00:00",
                      "git": git}],
        "machine": {"platform": "Linux-test", "cpu": "Test CPU", "cores": 2, "python": "3.11"}}))
    for r in records:
        append_record(path / "episodes.jsonl", r)


def test_result_folder_and_results_page(tmp_path):
    physics = tmp_path / "physics"
    fill_dir(physics, paper_like_records(), {"world": "physics", "perception": "stereo", "faults": {}})
    summary = write_results(physics, paper_like_records())
    results = json.loads((physics / "results.json").read_text())
    assert results["summary"] == json.loads(json.dumps(summary)) and len(results["episodes"]) == 120
    assert "| Three objects | 57.50 (17.08) |" in (physics / "table8.md").read_text()
    png = (physics / "figure13.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000

    model = tmp_path / "model"
    fill_dir(model, [dict(r, success=True) for r in paper_like_records()],
             {"world": "model", "perception": "truth", "faults": {}})
    faulty = tmp_path / "noisy"
    fill_dir(faulty, [dict(r, success=r["scene_index"] % 2 == 0) for r in paper_like_records()[:60]],
             {"world": "physics", "perception": "stereo", "faults": Faults(perception_noise_cm=1).to_dict()})
    out = tmp_path / "docs" / "results.md"
    write_results_doc([physics, model, faulty], out, argv=["relaff", "report", "physics", "model", "noisy"])
    page = out.read_text()
    assert "    relaff report physics model noisy" in page
    assert "## `physics`: physics world, stereo perception, flat Monte-Carlo planner (Algorithm 1), faults: none" in page
    assert "| Perfect world | 100.00 (0.00) |" in page and "Perfect world row from `model`" in page
    assert "**Incomplete run**: 60 of 120 episodes finished." in page
    assert "Test CPU, 2 cores, Linux-test" in page
    assert "relaff eval --out physics    # 2026-12-12T14:00:00+00:00, git 0123abc" in page
    assert "## Goal success under faults, beside the clean run" in page
    assert "| `noisy` | perception-noise=1 | 50.0 | 50.0 | - | 50.0 | 60 | 0 | 0 |" in page
    glance = page.split("## The runs at a glance: goal success (%)\n")[1].split("## ")[0]
    assert ("| `physics` | sha256 abc | physics | stereo | flat | none | 0 | 72.5 | 57.5 | 55.0 | 61.7 | 120 | 0123abc |"
            in glance)
    assert ("| `noisy` | sha256 abc | physics | stereo | flat | perception-noise=1 | 0 | 50.0 | 50.0 | - | 50.0 "
            "| 60 of 120 | 0123abc |" in glance)
    for name in ("physics_figure13.png", "model_figure13.png", "noisy_figure13.png", "faults.png"):
        assert (tmp_path / "docs" / "results_figures" / name).stat().st_size > 10000
        assert f"(results_figures/{name})" in page


def test_the_perfect_world_row_comes_from_the_model_world_run_of_the_same_planner(tmp_path):
    records = paper_like_records()
    fill_dir(tmp_path / "physics", records, {"world": "physics", "perception": "stereo", "faults": {},
                                            "planner": "search"})
    fill_dir(tmp_path / "model_flat", [dict(r, success=False) for r in records],
             {"world": "model", "perception": "truth", "faults": {}, "planner": "flat"})
    fill_dir(tmp_path / "model", [dict(r, success=True) for r in records],
             {"world": "model", "perception": "truth", "faults": {}, "planner": "search"})
    out = tmp_path / "results.md"
    write_results_doc([tmp_path / "physics", tmp_path / "model_flat", tmp_path / "model"], out)
    page = out.read_text()
    assert "## `physics`: physics world, stereo perception, search planner, faults: none" in page
    assert "Perfect world row from `model`." in page and "| Perfect world | 100.00 (0.00) |" in page


def test_report_refuses_a_folder_that_is_not_a_result_folder(tmp_path):
    with pytest.raises(UserError, match="no run.json"):
        write_results_doc([tmp_path], tmp_path / "r.md")
    with pytest.raises(UserError, match="no such directory"):
        write_results_doc([tmp_path / "missing"], tmp_path / "r.md")


@pytest.mark.parametrize("spec, expected", [
    ("perception-noise=1,friction=±0.3,missed-detection=0.1", Faults(1.0, 0.3, 0.1, 0.0)),
    ("friction=+-30%, action-noise=0.5", Faults(0.0, 0.3, 0.0, 0.5)),
    ("none", Faults()),
    (None, Faults()),
])
def test_faults_parse(spec, expected):
    assert parse_faults(spec) == expected


@pytest.mark.parametrize("spec, message", [
    ("gravity=2", "unknown fault 'gravity'"),
    ("perception-noise", "expected KEY=VALUE"),
    ("perception-noise=-1", "must be a finite number >= 0"),
    ("perception-noise=abc", "not a number"),
    ("friction=±1.5", "range must be below 1"),
    ("missed-detection=1.2", "a probability is at most 1"),
    ("action-noise=1,action-noise=2", "given twice"),
])
def test_faults_refused_with_reason(spec, message):
    with pytest.raises(UserError, match=message):
        parse_faults(spec)


def test_faults_text_round_trip():
    f = parse_faults("perception-noise=1,friction=±30%,missed-detection=0.1")
    assert str(f) == "perception-noise=1,friction=±0.3,missed-detection=0.1"
    assert parse_faults(str(f)) == f and Faults.from_dict(f.to_dict()) == f
    assert Faults().clean and not f.clean and str(Faults()) == "none"


def test_faults_applied_from_a_seed():
    import numpy as np

    f = parse_faults("perception-noise=1,friction=±0.3,missed-detection=0.25,action-noise=0.5")
    rng = np.random.default_rng(0)
    factors = f.friction_factors([f"o{i}" for i in range(2000)], rng)
    values = np.array(list(factors.values()))
    assert values.min() >= 0.7 and values.max() <= 1.3 and abs(values.mean() - 1) < 0.02
    seen = np.mean([f.detected(rng) for _ in range(4000)])
    assert seen == pytest.approx(0.75, abs=0.03)
    centres = np.array([f.perturb_observation([10, 40, 4], [4, 8, 8], rng)[0] for _ in range(4000)])
    assert np.std(centres, axis=0) == pytest.approx([1, 1, 1], abs=0.05)
    assert np.std(f.perturb_waypoints(np.zeros((4000, 3)), rng), axis=0) == pytest.approx([0.5] * 3, abs=0.03)
    a = f.friction_factors(["o1", "o2"], np.random.default_rng(5))
    assert a == f.friction_factors(["o1", "o2"], np.random.default_rng(5))
    clean = Faults()
    assert clean.friction_factors(["o1"], rng) == {"o1": 1.0} and clean.detected(rng)
    c, s = clean.perturb_observation([1, 2, 3], [4, 5, 6], rng)
    assert c.tolist() == [1, 2, 3] and s.tolist() == [4, 5, 6]


def test_a_recognition_folder_gives_tables_5_and_6_and_the_confusion_of_actions(tmp_path):
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "eval" / "recognition"  # the committed run
    out = tmp_path / "results.md"
    write_results_doc([folder], out)
    page = out.read_text()
    assert "## `recognition`: action recognition (the paper's Tables 5 and 6)" in page
    assert "| ObjMain and A (kind, distance) |" in page
    assert "Confusion of actions (executed rows, predicted columns" in page and "| tap(left,10) |" in page


def test_runs_on_several_seeds_are_pooled_by_their_settings(tmp_path):
    records = paper_like_records()
    model = {"world": "model", "perception": "truth", "faults": {}, "planner": "search"}
    fill_dir(tmp_path / "model", records, dict(model, seed=0))  # the paper's 74 of 120
    fill_dir(tmp_path / "model_seed1", [dict(r, success=True) for r in records], dict(model, seed=1))
    # the same seeds with another planner, and a run cut short: neither joins the group
    fill_dir(tmp_path / "model_flat", records, dict(model, planner="flat", seed=0))
    fill_dir(tmp_path / "model_seed2", [dict(r, success=True) for r in records[:60]], dict(model, seed=2))
    out = tmp_path / "results.md"
    write_results_doc([tmp_path / n for n in ("model", "model_flat", "model_seed1", "model_seed2")], out)
    page = out.read_text()
    section = page.split("## The same settings on several seeds\n")[1]
    assert section.count("### ") == 1 and "### model world, truth perception, search planner" in section
    assert "faults: none, scenes sha256 abc\n" in section  # which list (here no --scenes in the command)
    assert "| `model` | 0 | 0123abc | 29/40 = 72.5% | 23/40 = 57.5% | 22/40 = 55.0% | 74/120 = 61.7% |" in section
    assert "| `model_seed1` | 1 | 0123abc | 40/40 = 100.0% |" in section
    # 194 of 240: p = 0.808, binomial standard error sqrt(p (1 - p) / 240) = 2.5 points
    assert "| **pooled** | 0, 1 | 0123abc | 69/80 = 86.2% | 63/80 = 78.8% | 62/80 = 77.5% | **194/240 = 80.8%** (± 2.5) |" in section
    assert "model_flat" not in section and "model_seed2" not in section
    # a second run of seed 0 is not pooled (its episodes would count twice); a run without a seed
    # key is seed 0 (the default), so it is such a run too
    fill_dir(tmp_path / "model_again", records, dict(model, seed=0))
    no_seed = {k: v for k, v in model.items()}
    fill_dir(tmp_path / "model_old", records, no_seed)
    names = ("model", "model_seed1", "model_again", "model_old")
    write_results_doc([tmp_path / n for n in names], out)
    section = out.read_text().split("## The same settings on several seeds\n")[1]
    assert "**194/240 = 80.8%**" in section
    assert "Not pooled, their seed being in already: `model_again` (seed 0), `model_old` (seed 0)." in section
    # a pool of runs made by two codes says so in its code column
    fill_dir(tmp_path / "model_seed3", records, dict(model, seed=3), git="4567def")
    write_results_doc([tmp_path / n for n in ("model", "model_seed1", "model_seed3")], out)
    section = out.read_text().split("## The same settings on several seeds\n")[1]
    assert "| **pooled** | 0, 1, 3 | 0123abc, 4567def |" in section


def test_the_perfect_world_row_comes_from_the_model_world_run_of_the_same_seed(tmp_path):
    records = paper_like_records()
    search = {"faults": {}, "planner": "search"}
    fill_dir(tmp_path / "model", records, dict(search, world="model", perception="truth", seed=0))
    fill_dir(tmp_path / "model_seed1", [dict(r, success=True) for r in records],
             dict(search, world="model", perception="truth", seed=1))
    fill_dir(tmp_path / "physics_seed1", records, dict(search, world="physics", perception="stereo", seed=1))
    out = tmp_path / "results.md"
    write_results_doc([tmp_path / n for n in ("model", "model_seed1", "physics_seed1")], out)
    physics = out.read_text().split("## `physics_seed1`")[1]
    assert "Perfect world row from `model_seed1`." in physics and "| Perfect world | 100.00 (0.00) |" in physics


def test_single_fault_runs_are_tabled_against_their_size_beside_the_clean_run(tmp_path):
    records = paper_like_records()
    search = {"world": "physics", "perception": "stereo", "planner": "search", "seed": 0}
    fill_dir(tmp_path / "physics", [dict(r, success=True) for r in records], dict(search, faults={}))
    fill_dir(tmp_path / "noise_2", [dict(r, success=False) for r in records],
             dict(search, faults=Faults(action_noise_cm=2).to_dict()))
    fill_dir(tmp_path / "noise_1", records, dict(search, faults=Faults(action_noise_cm=1).to_dict()))
    # a run that records its loop (episode_fn, since session 11) is set beside one from before that
    fill_dir(tmp_path / "seen_1", records, dict(search, faults=Faults(perception_noise_cm=1).to_dict(), episode_fn=None))
    # neither joins: two faults at once; a planner with no clean run to compare with
    fill_dir(tmp_path / "both", records, dict(search, faults=Faults(1, 0.3).to_dict()))
    fill_dir(tmp_path / "flat_1", records, dict(search, planner="flat", faults=Faults(action_noise_cm=1).to_dict()))
    names = ("physics", "noise_2", "noise_1", "seen_1", "both", "flat_1")
    out = tmp_path / "results.md"
    write_results_doc([tmp_path / n for n in names], out)
    section = out.read_text().split("## Goal success against the size of one fault\n")[1]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "Fault" not in line]
    assert rows == [
        "| action-noise | 0 | `physics` | 0123abc | 100.0 | 100.0 | 100.0 | 100.0 | 2.50 |",
        "| action-noise | 1 | `noise_1` | 0123abc | 72.5 | 57.5 | 55.0 | 61.7 | 2.50 |",
        "| action-noise | 2 | `noise_2` | 0123abc | 0.0 | 0.0 | 0.0 | 0.0 | 2.50 |",
        "| perception-noise | 0 | `physics` | 0123abc | 100.0 | 100.0 | 100.0 | 100.0 | 2.50 |",
        "| perception-noise | 1 | `seen_1` | 0123abc | 72.5 | 57.5 | 55.0 | 61.7 | 2.50 |",
    ]
    assert (tmp_path / "results_figures" / "fault_sizes.png").stat().st_size > 10000
    # a fault run with other settings than the clean run (here its budget) is not set beside it
    fill_dir(tmp_path / "noise_1_budget3", records, dict(search, max_actions=3, faults=Faults(action_noise_cm=1).to_dict()))
    write_results_doc([tmp_path / n for n in names + ("noise_1_budget3",)], out)
    assert "noise_1_budget3`" not in out.read_text().split("## Goal success against the size of one fault\n")[1]
    # the same fault on another seed is a series of its own, named so
    fill_dir(tmp_path / "physics_seed1", records, dict(search, seed=1, faults={}))
    fill_dir(tmp_path / "noise_1_seed1", records, dict(search, seed=1, faults=Faults(action_noise_cm=1).to_dict()))
    write_results_doc([tmp_path / n for n in names + ("physics_seed1", "noise_1_seed1")], out)
    section = out.read_text().split("## Goal success against the size of one fault\n")[1]
    assert "| action-noise (beside `physics`) | 2 | `noise_2` |" in section
    assert "| action-noise (beside `physics_seed1`) | 1 | `noise_1_seed1` |" in section
    assert Faults(1, 0.3).single() is None and Faults().single() is None
    assert Faults(missed_detection=0.1).single() == ("missed-detection", 0.1)


def test_the_faults_figure_leaves_single_fault_runs_and_other_scene_lists_out(tmp_path, monkeypatch):
    import relaff_drake.evaluation.results_doc as results_doc

    drawn = []
    real = results_doc.faults_figure

    def faults_figure(rows, path):
        drawn.extend(label for label, _ in rows)
        return real(rows, path)

    monkeypatch.setattr(results_doc, "faults_figure", faults_figure)
    records = paper_like_records()
    search = {"world": "physics", "perception": "stereo", "planner": "search", "seed": 0}
    fill_dir(tmp_path / "physics", records, dict(search, faults={}))
    fill_dir(tmp_path / "noise_1", records, dict(search, faults=Faults(action_noise_cm=1).to_dict()))
    fill_dir(tmp_path / "both", records, dict(search, faults=Faults(1, 0.3).to_dict()))
    # a clean run on another scene list is no baseline for these faults: neither drawn nor tabled
    fill_dir(tmp_path / "other_list", records, dict(search, faults={}), scenes_sha256="def")
    write_results_doc([tmp_path / n for n in ("physics", "noise_1", "both", "other_list")], tmp_path / "results.md")
    assert [label.split(" ")[0] for label in drawn] == ["physics", "both"]
    page = (tmp_path / "results.md").read_text()
    assert "| `other_list` |" not in page.split("## Goal success under faults")[1]
    # the table of the faults section still lists it, and the size section draws it
    assert "| `noise_1` | action-noise=1 |" in page.split("## Goal success under faults")[1]
    assert (tmp_path / "results_figures" / "faults.png").exists()
    assert (tmp_path / "results_figures" / "fault_sizes.png").exists()


def test_row_labels_say_object_in_the_singular():
    assert objects_label(1) == "One object" and objects_label(6) == "Six objects" and objects_label(20) == "20 objects"
