"""The episode runner: records, failures, timeouts, resume, and the same results on every backend."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import evaluation_loops as loops
from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults
from relaff_drake.evaluation.records import read_records
from relaff_drake.evaluation.runner import RunConfig, episode_seed, run_episodes
from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes
from relaff_drake.scene import parse_scene

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def scenes():
    return [s for s, _ in generate_scenes(GenerationSpec(goals=(1, 2), objects=(2, 3), configs=2, seed=3))]


def outcome(records):
    """What must not depend on the backend: everything but the timings."""
    return [{k: v for k, v in r.items() if k not in ("episode_seconds",)} for r in records]


def test_serial_run_writes_one_record_per_scene(scenes, tmp_path):
    recs = run_episodes(scenes, loops.seeded_loop, tmp_path, config=RunConfig(seed=7, max_actions=3),
                        workers=1, progress=False)
    assert [r["scene_index"] for r in recs] == list(range(len(scenes)))
    assert all(r["status"] == "ok" and r["error"] is None for r in recs)
    assert [r["seed"] for r in recs] == [episode_seed(7, i) for i in range(len(scenes))]
    assert all(1 <= r["n_actions"] <= 3 and r["goal"] == s.goal and r["objects"] == len(s.objects)
               for r, s in zip(recs, scenes))
    on_disk = read_records(tmp_path / "episodes.jsonl")
    assert sorted(outcome(on_disk), key=lambda r: r["scene_index"]) == outcome(recs)
    assert json.loads((tmp_path / "run.json").read_text())["n_scenes"] == len(scenes)


def test_episode_seeds_depend_on_run_seed_and_index_only():
    assert episode_seed(1, 5) == episode_seed(1, 5)
    assert len({episode_seed(1, i) for i in range(100)} | {episode_seed(2, i) for i in range(100)}) == 200


def test_failures_are_recorded_and_counted_not_raised(scenes, tmp_path):
    recs = run_episodes(scenes, loops.flaky_loop, tmp_path, workers=1, progress=False)
    by_index = {r["scene_index"]: r for r in recs}
    assert by_index[1]["status"] == "error" and "RuntimeError: the hand slipped on" in by_index[1]["error"]
    assert "flaky_loop" in by_index[1]["traceback"]
    assert by_index[1]["success"] is False and by_index[1]["motor_ok"] is None
    assert by_index[5]["status"] == "error" and "bad episode record" in by_index[5]["error"]
    assert by_index[0]["status"] == "ok"
    assert len(recs) == len(scenes)


def test_an_episode_past_the_timeout_is_a_failure_and_the_run_goes_on(scenes, tmp_path):
    start = time.monotonic()
    recs = run_episodes(scenes[:3], loops.slow_loop, tmp_path, config=RunConfig(timeout_s=0.5),
                        workers=1, progress=False)
    assert time.monotonic() - start < 10
    assert recs[0]["status"] == "timeout" and "0.5 s" in recs[0]["error"]
    assert [r["status"] for r in recs[1:]] == ["ok", "ok"]


def test_interrupted_run_resumes_without_losing_or_repeating(scenes, tmp_path):
    config = RunConfig(seed=11)
    with pytest.raises(KeyboardInterrupt):
        run_episodes(scenes, loops.interrupting_loop, tmp_path, config=config, workers=1, progress=False)
    kept = read_records(tmp_path / "episodes.jsonl")
    assert [r["scene_index"] for r in kept] == [0, 1, 2]
    # A torn last line (the process killed mid-write) is dropped on resume.
    with open(tmp_path / "episodes.jsonl", "ab") as f:
        f.write(b'{"scene_index": 3, "se')
    with pytest.raises(UserError, match="--resume"):
        run_episodes(scenes, loops.seeded_loop, tmp_path, config=config, workers=1, progress=False)
    calls = []

    def counting(scene, goal, options):
        calls.append(options.scene_index)
        return loops.seeded_loop(scene, goal, options)

    recs = run_episodes(scenes, counting, tmp_path, config=config, workers=1, progress=False, resume=True)
    assert calls == list(range(3, len(scenes)))
    lines = read_records(tmp_path / "episodes.jsonl")
    assert sorted(r["scene_index"] for r in lines) == list(range(len(scenes)))
    fresh = run_episodes(scenes, loops.seeded_loop, tmp_path / "fresh", config=config, workers=1, progress=False)
    assert outcome(recs) == outcome(fresh)


def test_retry_errors_runs_the_failed_episodes_again_and_keeps_their_old_records(scenes, tmp_path):
    from relaff_drake.evaluation.runner import RETRIED_FILE

    first = run_episodes(scenes, loops.flaky_loop, tmp_path, workers=1, progress=False)
    failed = sorted(r["scene_index"] for r in first if r["status"] == "error")
    assert failed and len(failed) < len(scenes)
    with pytest.raises(UserError, match="goes with --resume"):
        run_episodes(scenes, loops.seeded_loop, tmp_path / "x", workers=1, progress=False, retry_errors=True)
    calls = []

    def fixed(scene, goal, options):  # the user's loop with its bug fixed
        calls.append(options.scene_index)
        return loops.seeded_loop(scene, goal, options)

    recs = run_episodes(scenes, fixed, tmp_path, workers=1, progress=False, resume=True, retry_errors=True)
    assert calls == failed  # only the failed ones ran again
    assert all(r["status"] == "ok" for r in recs) and len(recs) == len(scenes)
    on_disk = read_records(tmp_path / "episodes.jsonl")
    assert sorted(r["scene_index"] for r in on_disk) == list(range(len(scenes)))  # one record each
    assert [r for r in on_disk if r["scene_index"] not in failed] == \
        [r for r in first if r["scene_index"] not in failed]  # the finished ones untouched
    retried = read_records(tmp_path / RETRIED_FILE)
    assert sorted(r["scene_index"] for r in retried) == failed and all(r["status"] == "error" for r in retried)
    # a plain resume afterwards finds everything finished
    calls.clear()
    run_episodes(scenes, fixed, tmp_path, workers=1, progress=False, resume=True, retry_errors=True)
    assert calls == []


def test_resume_refuses_other_settings_or_scenes(scenes, tmp_path):
    run_episodes(scenes[:2], loops.seeded_loop, tmp_path, config=RunConfig(seed=1), workers=1, progress=False)
    # the message names the setting that differs, not two whole settings dicts
    with pytest.raises(UserError, match=r"settings differ from the run there: seed: 1 there, 2 now$"):
        run_episodes(scenes[:2], loops.seeded_loop, tmp_path, config=RunConfig(seed=2), workers=1,
                     progress=False, resume=True)
    with pytest.raises(UserError, match=r"scene list is not the one of the run there \(2 scenes there, 3 now"):
        run_episodes(scenes[:3], loops.seeded_loop, tmp_path, config=RunConfig(seed=1), workers=1,
                     progress=False, resume=True)


def test_an_empty_list_and_no_workers_are_refused(scenes, tmp_path):
    with pytest.raises(UserError, match="scene list is empty"):
        run_episodes([], loops.seeded_loop, tmp_path / "empty", workers=1, progress=False)
    with pytest.raises(UserError, match="workers must be at least 1, got 0"):
        run_episodes(scenes[:1], loops.seeded_loop, tmp_path / "none", workers=0, progress=False)
    assert not (tmp_path / "empty").exists() and not (tmp_path / "none").exists()


def test_scene_without_goal_is_refused(tmp_path):
    s = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": 0, "y": 30}]}, "list.json[0]")
    with pytest.raises(UserError, match=r"list.json\[0\].*no 'goal'"):
        run_episodes([s], loops.seeded_loop, tmp_path, workers=1, progress=False)


def test_process_pool_matches_serial_and_survives_a_dying_worker(scenes, tmp_path):
    config = RunConfig(seed=5, faults=Faults(perception_noise_cm=1.0))
    serial = run_episodes(scenes, loops.seeded_loop, tmp_path / "serial", config=config, workers=1, progress=False)
    pool = run_episodes(scenes, loops.seeded_loop, tmp_path / "pool", config=config, workers=2, progress=False)
    assert outcome(pool) == outcome(serial)
    assert pool[0]["faults_seen"]["perception_noise_cm"] == 1.0
    crashed = run_episodes(scenes[:4], loops.crashing_loop, tmp_path / "crash", config=config, workers=2,
                           progress=False)
    assert [r["status"] for r in crashed] == ["ok", "ok", "error", "ok"]
    assert "worker process died" in crashed[2]["error"]
    assert outcome([crashed[i] for i in (0, 1, 3)]) == outcome([serial[i] for i in (0, 1, 3)])


def test_dask_local_cluster_matches_process_pool(scenes, tmp_path):
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(loops)  # the workers cannot import the tests folder
    try:
        config = RunConfig(seed=9)
        pool = run_episodes(scenes, loops.flaky_loop, tmp_path / "pool", config=config, workers=2, progress=False)
        dask = run_episodes(scenes, loops.flaky_loop, tmp_path / "dask", config=config, workers=2,
                            backend="dask", progress=False)
        from distributed import LocalCluster

        with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
            remote = run_episodes(scenes[:3], loops.flaky_loop, tmp_path / "remote", config=config,
                                  scheduler=cluster.scheduler_address, progress=False)
    finally:
        cloudpickle.unregister_pickle_by_value(loops)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "traceback"} for r in outcome(rs)]  # noqa: E731
    assert strip(dask) == strip(pool)
    assert strip(remote) == strip(pool[:3])
    assert sum(r["status"] == "error" for r in dask) == sum(r["status"] == "error" for r in pool) > 0


def test_ctrl_c_on_a_pool_run_keeps_finished_episodes_and_resume_completes(tmp_path):
    """A user's Ctrl-C on `relaff eval` with the process pool; then the same command with --resume."""
    env = {**os.environ, "PYTHONPATH": f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "RELAFF_TEST_EPISODE_S": "0.4"}
    subprocess.run([sys.executable, "-m", "relaff_drake.cli", "scenes", "--goals", "1,4", "--objects", "2,3",
                    "--configs", "3", "--out", str(tmp_path / "list.json")], check=True, env=env,
                   capture_output=True)
    cmd = [sys.executable, "-m", "relaff_drake.cli", "eval", "--scenes", str(tmp_path / "list.json"),
           "--episode-fn", "evaluation_loops:paced_loop", "--workers", "2", "--no-progress",
           "--out", str(tmp_path / "run")]
    # A shell starts background jobs with SIGINT ignored, and Python keeps an inherited SIG_IGN, so
    # under `pytest &` (or a CI runner that does so) the Ctrl-C would never arrive. Give the child
    # the default a terminal's foreground job has.
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    log = tmp_path / "run" / "episodes.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(read_records(log)) < 3:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as the terminal does on Ctrl-C
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert b"--resume" in err
    kept = read_records(log)
    assert 3 <= len(kept) < 12
    done = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    final = read_records(log)
    assert sorted(r["scene_index"] for r in final) == list(range(12))
    assert final[:len(kept)] == kept
    results = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [e["scene_index"] for e in results["episodes"]] == list(range(12))
    assert [c["command"].endswith("--resume --out " + str(tmp_path / "run"))
            for c in results["run"]["commands"]] == [False, True]


def test_the_model_reaches_the_episode_and_is_part_of_the_run(scenes, tmp_path):
    def model_of(scene, goal, options):
        return dict(loops.seeded_loop(scene, goal, options), model_seen=options.model)

    recs = run_episodes(scenes[:2], model_of, tmp_path, config=RunConfig(model="/m/a.dc"), workers=1, progress=False)
    assert [r["model_seen"] for r in recs] == ["/m/a.dc", "/m/a.dc"]
    with pytest.raises(UserError, match="settings differ"):
        run_episodes(scenes[:2], model_of, tmp_path, config=RunConfig(model="/m/b.dc"), workers=1,
                     progress=False, resume=True)


def test_an_episode_stuck_in_native_code_is_killed_in_the_pool(scenes, tmp_path):
    start = time.monotonic()
    recs = run_episodes(scenes[:4], loops.native_hang_loop, tmp_path, config=RunConfig(seed=2, timeout_s=0.5),
                        workers=2, progress=False, hard_grace_s=1.0)
    assert time.monotonic() - start < 30
    assert recs[1]["status"] == "timeout" and "worker was killed" in recs[1]["error"]
    assert [r["status"] for r in recs[:1] + recs[2:]] == ["ok", "ok", "ok"]
    fresh = run_episodes(scenes[:4], loops.seeded_loop, tmp_path / "fresh", config=RunConfig(seed=2),
                         workers=1, progress=False)
    assert outcome([recs[i] for i in (0, 2, 3)]) == outcome([fresh[i] for i in (0, 2, 3)])


def test_an_episode_stuck_in_native_code_on_dask_is_timed_out_and_its_worker_restarted(scenes, tmp_path):
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(loops)  # the workers cannot import the tests folder
    try:
        start = time.monotonic()
        recs = run_episodes(scenes[:4], loops.native_hang_loop, tmp_path, config=RunConfig(seed=2, timeout_s=0.5),
                            workers=2, backend="dask", progress=False, hard_grace_s=1.0)
    finally:
        cloudpickle.unregister_pickle_by_value(loops)
    assert time.monotonic() - start < 60  # not the 120 s the episode sleeps
    assert recs[1]["status"] == "timeout" and "Dask worker" in recs[1]["error"] and "was restarted" in recs[1]["error"]
    assert [r["status"] for r in recs[:1] + recs[2:]] == ["ok", "ok", "ok"]
    fresh = run_episodes(scenes[:4], loops.seeded_loop, tmp_path / "fresh", config=RunConfig(seed=2),
                         workers=1, progress=False)
    assert outcome([recs[i] for i in (0, 2, 3)]) == outcome([fresh[i] for i in (0, 2, 3)])


def test_a_stuck_episode_on_workers_without_a_nanny_is_timed_out_and_the_run_goes_on(scenes, tmp_path):
    # An external cluster whose workers run without a nanny cannot restart one: the episode is still
    # recorded as timed out, with that said, and the other episodes finish on the other worker.
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        recs = run_episodes(scenes[:4], loops.brief_native_hang_loop, tmp_path,
                            config=RunConfig(seed=2, timeout_s=0.5), scheduler=cluster.scheduler_address,
                            progress=False, hard_grace_s=1.0)
    assert recs[1]["status"] == "timeout" and "could not be restarted" in recs[1]["error"]
    assert [r["status"] for r in recs[:1] + recs[2:]] == ["ok", "ok", "ok"]


def test_an_episode_run_again_after_its_worker_was_restarted_is_timed_from_its_new_start(scenes, tmp_path):
    # One worker, two threads: restarting it for the stuck scene 0 also stops scene 1, which the
    # scheduler then runs again. Timed from its first start it would look stuck (3 + 1 s) too.
    distributed = pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(loops)
    try:
        with distributed.LocalCluster(n_workers=1, threads_per_worker=2, dashboard_address=None) as cluster:
            recs = run_episodes(scenes[:4], loops.busy_after_hang_loop, tmp_path,
                                config=RunConfig(seed=2, timeout_s=3.0), scheduler=cluster.scheduler_address,
                                progress=False, hard_grace_s=1.0)
    finally:
        cloudpickle.unregister_pickle_by_value(loops)
    assert [r["status"] for r in recs] == ["timeout", "ok", "ok", "ok"]
