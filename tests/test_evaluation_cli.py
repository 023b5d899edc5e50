"""`relaff eval` and `relaff report` as a user runs them."""

import json

import pytest

from relaff_drake.cli import main

SCENE = {"frame": "table", "goal": 1, "objects": [
    {"id": "o1", "model": "sprism_a", "x": -20, "y": 30}, {"id": "o2", "model": "bprism_a", "x": 10, "y": 45}]}


@pytest.fixture
def scene_list(tmp_path):
    path = tmp_path / "list.json"
    assert main(["scenes", "--goals", "1,2", "--objects", "2,3", "--configs", "2", "--seed", "4",
                 "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize("world", ["physics", "model"])
def test_eval_refuses_when_the_loop_is_missing(scene_list, tmp_path, capsys, monkeypatch, world):
    # Both loops exist (running them is the slow tests' job); a broken install or a missing loop
    # module must still be refused before anything runs, naming what is missing.
    from relaff_drake.evaluation import loops

    missing = "no_such_loop_module:run_episode"
    monkeypatch.setitem(loops.LOOPS, world, missing)
    out = tmp_path / "run"
    code = main(["eval", "--scenes", str(scene_list), "--world", world, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and missing in err and "nothing was run" in err
    assert not out.exists()


def test_eval_refuses_a_malformed_scene_list_naming_the_scene(tmp_path, capsys):
    bad = dict(SCENE, objects=[SCENE["objects"][0], dict(SCENE["objects"][0], id="o2", x=-19)])
    (tmp_path / "list.json").write_text(json.dumps([SCENE, bad]))
    assert main(["eval", "--scenes", str(tmp_path / "list.json"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "list.json[1]: object 'o2': overlaps object 'o1'" in err
    (tmp_path / "list.json").write_text(json.dumps([SCENE, {k: v for k, v in SCENE.items() if k != "goal"}]))
    assert main(["eval", "--scenes", str(tmp_path / "list.json"), "--out", str(tmp_path / "r")]) == 2
    assert "list.json[1]: scene has no 'goal'" in capsys.readouterr().err
    (tmp_path / "list.json").write_text("[" + json.dumps(SCENE) + ",\n{]")
    assert main(["eval", "--scenes", str(tmp_path / "list.json"), "--out", str(tmp_path / "r")]) == 2
    assert "list.json:2:2: not valid JSON" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--faults", "friction=2"], "--faults: friction=±2: the range must be below 1"),
    (["--max-actions", "0"], "max-actions must be at least 1"),
    (["--model", "nope.dc"], "--model nope.dc: no such file"),
    (["--episode-fn", "nosuchmodule:run"], "no module 'nosuchmodule'"),
    (["--episode-fn", "evaluation_loops:nothing"], "evaluation_loops has no function 'nothing'"),
    (["--episode-fn", "evaluation_loops"], "expected MODULE:FUNCTION"),
    (["--episode-fn", "evaluation_loops:perception_faults_only_loop", "--faults", "friction=0.3,missed-detection=0.1"],
     "perception_faults_only_loop does not apply friction_range (it applies: missed_detection, perception_noise_cm)"),
    (["--world", "model", "--perception", "stereo"], "--perception stereo is for --world physics"),
    (["--workers", "0"], "workers must be at least 1, got 0"),
    (["--retry-errors"], "it goes with --resume"),
    (["--scheduler", "notanaddress"], "--scheduler notanaddress: not a Dask scheduler address"),
])
def test_eval_refuses_bad_options(scene_list, tmp_path, capsys, args, message):
    assert main(["eval", "--scenes", str(scene_list), *args, "--out", str(tmp_path / "r")]) == 2
    assert message in capsys.readouterr().err


def test_eval_with_a_users_loop_then_report(scene_list, tmp_path, capsys):
    run, model = tmp_path / "physics_run", tmp_path / "model_run"
    assert main(["eval", "--scenes", str(scene_list), "--episode-fn", "evaluation_loops:seeded_loop",
                 "--workers", "1", "--seed", "3", "--faults", "missed-detection=0.1", "--no-progress",
                 "--out", str(run)]) == 0
    out = capsys.readouterr().out
    assert "| Two objects |" in out and "| Three objects |" in out and "| All goals |" in out
    results = json.loads((run / "results.json").read_text())
    assert len(results["episodes"]) == 8 and results["summary"]["episodes"] == 8
    assert results["episodes"][0]["faults_seen"]["missed_detection"] == 0.1
    cmd = results["run"]["commands"][0]["command"]
    assert cmd.startswith("relaff eval --scenes ") and "--faults missed-detection=0.1" in cmd
    assert results["run"]["machine"]["cores"] >= 1
    assert (run / "figure13.png").stat().st_size > 10000 and "# Table 8" in (run / "table8.md").read_text()
    # Resuming with another loop would mix two loops' episodes in one run.
    assert main(["eval", "--scenes", str(scene_list), "--episode-fn", "evaluation_loops:paced_loop",
                 "--workers", "1", "--seed", "3", "--faults", "missed-detection=0.1", "--no-progress",
                 "--resume", "--out", str(run)]) == 2
    assert ("settings differ from the run there: episode_fn: 'evaluation_loops:seeded_loop' there, "
            "'evaluation_loops:paced_loop' now") in capsys.readouterr().err
    # A physics run is no perfect world.
    assert main(["eval", "--scenes", str(scene_list), "--episode-fn", "evaluation_loops:seeded_loop",
                 "--perfect-world", str(run), "--out", str(tmp_path / "x")]) == 2
    assert "not a model-world one" in capsys.readouterr().err
    # the model world perceives the truth without being told so
    assert main(["eval", "--scenes", str(scene_list), "--world", "model",
                 "--episode-fn", "evaluation_loops:seeded_loop", "--workers", "1", "--no-progress",
                 "--out", str(model)]) == 0
    assert json.loads((model / "run.json").read_text())["config"]["perception"] == "truth"
    assert main(["eval", "--scenes", str(scene_list), "--episode-fn", "evaluation_loops:seeded_loop",
                 "--workers", "1", "--no-progress", "--perfect-world", str(model),
                 "--out", str(tmp_path / "clean")]) == 0
    assert "| Perfect world |" in (tmp_path / "clean" / "table8.md").read_text()
    capsys.readouterr()
    page = tmp_path / "docs" / "results.md"
    assert main(["report", str(tmp_path / "clean"), str(run), str(model), "--out", str(page)]) == 0
    text = page.read_text()
    assert "Goal success under faults" in text and "missed-detection=0.1" in text
    assert f"| `clean` | `{scene_list}` | physics |" in text  # the runs at a glance name each run's list
    assert text.count("![Figure 13") == 3 and (tmp_path / "docs" / "results_figures" / "faults.png").exists()
    assert main(["report", str(tmp_path / "nothing"), "--out", str(page)]) == 2


@pytest.mark.parametrize("command", ["scenes", "learn", "report"])
def test_an_out_path_through_a_file_is_one_line_before_the_work(tmp_path, capsys, command):
    # The folder of --out is made (or refused) first: scenes --solvable draws for minutes and
    # learn fits for seconds before they write, and a path through a file ended in a traceback.
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    out = str(blocked / "x.out")
    argv = {"scenes": ["scenes", "--goals", "1", "--objects", "2", "--configs", "1"],
            "learn": ["learn", str(tmp_path / "no_such.csv")],  # refused before the data is read
            "report": ["report", str(tmp_path / "no_such_run")]}[command]
    assert main([*argv, "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--out {out}: {blocked} is a file, not a folder" in err
    if command == "scenes":  # and a folder that does not exist yet is made
        fresh = tmp_path / "new" / "deeper" / "list.json"
        assert main([*argv, "--out", str(fresh)]) == 0 and fresh.exists()
