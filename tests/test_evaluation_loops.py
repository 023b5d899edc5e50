"""The real loops behind `relaff eval` (issue 6), through the harness."""

from pathlib import Path

import pytest

from relaff_drake.evaluation.loops import resolve_episode_fn
from relaff_drake.evaluation.runner import RunConfig, run_episodes
from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes

# The planning issue's hand-checked paper-style model, so these tests need no learned default.
MODEL = str(Path(__file__).resolve().parent / "fixtures" / "planner" / "paper_model.dc")


def strip_times(records):
    return [{k: v for k, v in r.items() if k not in ("episode_seconds", "plan_seconds")} for r in records]


@pytest.fixture(scope="module")
def small_list():
    return [s for s, _ in generate_scenes(GenerationSpec(goals=(1, 2), objects=(2,), configs=1, seed=0))]


def test_model_world_is_deterministic_under_a_seed(small_list, tmp_path):
    fn = resolve_episode_fn("model")
    config = RunConfig(seed=3, world="model", perception="truth", model=MODEL)
    a = run_episodes(small_list, fn, tmp_path / "a", config=config, workers=1, progress=False)
    b = run_episodes(small_list, fn, tmp_path / "b", config=config, workers=1, progress=False)
    assert all(r["status"] == "ok" for r in a), [r["error"] for r in a]
    assert strip_times(a) == strip_times(b)


@pytest.mark.slow
def test_physics_loop_runs_through_the_harness(small_list, tmp_path):
    fn = resolve_episode_fn("physics")
    recs = run_episodes(small_list[:1], fn, tmp_path, config=RunConfig(seed=1, perception="truth", model=MODEL),
                        workers=1, progress=False)
    assert recs[0]["status"] == "ok", recs[0]["error"]
    assert len(recs[0]["plan_seconds"]) >= 1


def test_model_world_refuses_physics_faults_before_running():
    from planning.model_world import run_episode
    from relaff_drake.errors import UserError
    from relaff_drake.evaluation.faults import parse_faults
    from relaff_drake.evaluation.loops import check_faults

    check_faults(run_episode, parse_faults("perception-noise=1,missed-detection=0.1"))
    with pytest.raises(UserError, match="does not apply friction_range"):
        check_faults(run_episode, parse_faults("friction=±0.3"))
