"""The exploration run: reproducible rows, resumable without lost or duplicated rows, parallel."""

import numpy as np
import pytest

from relaff_drake import exploration as ex
from relaff_drake.cli import main
from relaff_drake.commands import explore as explore_cmd
from relaff_drake.errors import UserError
from relaff_drake.learning.schema import read_exploration_csv


def test_episodes_are_seeded_per_episode_and_cover_every_shape_pair():
    a = [ex.plan_episode(7, i) for i in range(18)]
    assert ex.plan_episode(7, 5) == a[5]  # no hidden state between episodes
    assert ex.plan_episode(8, 5) != a[5]
    assert {(e.scene.object("o1").shape, e.scene.object("o2").shape) for e in a} == set(ex.SHAPE_PAIRS)
    assert all(e.action.arm in ("right", "both") for e in a)


def test_kinematic_outcome_moves_the_secondary_only_when_in_reach():
    rows = [ex.outcome_row(e, ex.kinematic_episode(e)) for e in (ex.plan_episode(1, i) for i in range(200))]
    moved = np.array([abs(r.displX_sec_true) + abs(r.displY_sec_true) > 0 for r in rows])
    assert 0.3 < moved.mean() < 0.85  # most placements aim at the contact zone, the rest anywhere
    for r in rows:
        stroke = (r.displX_main_true, r.displY_main_true)
        assert stroke == pytest.approx((r.param, 0.0) if r.action == "tap" else (0.0, r.param))
        assert abs(r.distX - r.distX_true) < 10 * ex.KINEMATIC_SEEN_SD_CM


def test_interrupted_run_resumes_without_lost_or_duplicated_rows(tmp_path):
    full = tmp_path / "full.csv"
    ex.run_exploration(25, 3, full, simulate=ex.kinematic_episode, progress=False)
    calls = []

    def flaky(ep):
        calls.append(ep.index)
        if len(calls) == 11:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the run
        return ex.kinematic_episode(ep)

    part = tmp_path / "part.csv"
    with pytest.raises(KeyboardInterrupt):
        ex.run_exploration(25, 3, part, simulate=flaky, progress=False)
    assert len(read_exploration_csv(part)) == 10
    with part.open("a") as f:
        f.write("10,3,o1,sprism_a,spri")  # and the last write was cut off
    with pytest.raises(UserError, match="exists: continue it with --resume"):
        ex.run_exploration(25, 3, part, simulate=ex.kinematic_episode, progress=False)
    with pytest.raises(UserError, match="was written with --seed 3"):
        ex.run_exploration(25, 4, part, resume=True, simulate=ex.kinematic_episode, progress=False)
    ex.run_exploration(25, 3, part, resume=True, simulate=ex.kinematic_episode, progress=False)
    assert part.read_text() == full.read_text()


def test_workers_give_the_same_file(tmp_path):
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert main(["explore", "--actions", "12", "--seed", "5", "--out", str(one), "--simulator", "kinematic",
                 "--no-progress"]) == 0
    assert main(["explore", "--actions", "12", "--seed", "5", "--out", str(two), "--simulator", "kinematic",
                 "--no-progress", "--workers", "2"]) == 0
    assert one.read_text() == two.read_text()
    assert [r.episode for r in read_exploration_csv(two)] == list(range(12))


def test_a_simulator_error_names_the_episode_and_keeps_the_rows(tmp_path, monkeypatch, capsys):
    def broken(ep):
        if ep.index == 4:
            raise ValueError("contact solver diverged")
        return ex.kinematic_episode(ep)

    monkeypatch.setattr(explore_cmd, "load_simulator", lambda name: broken)
    out = tmp_path / "e.csv"
    assert main(["explore", "--actions", "8", "--out", str(out), "--simulator", "kinematic", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "episode 4 of seed 0" in err and "ValueError: contact solver diverged" in err and "--resume" in err
    assert [r.episode for r in read_exploration_csv(out)] == [0, 1, 2, 3]
