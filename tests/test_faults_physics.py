"""The evaluation's physics faults (issue 7, item 5): per-object friction factors in the station and
perturbed hand strokes in the executor, and both wired through the closed loop's run_episode."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from diagrams.station import MakeStation, StationScenario  # noqa: E402
from models.objects import (OBJECT_MU, TABLE_MU, combined_mu, friction_mu,  # noqa: E402
                            object_sdf_text)
from planning import motor_skills as M  # noqa: E402
from relaff_drake.actions import parse_action  # noqa: E402
from relaff_drake.errors import UserError  # noqa: E402
from relaff_drake.frames import world_to_table_point  # noqa: E402
from relaff_drake.scene import parse_scene  # noqa: E402

SPRISM = (4.0, 8.0, 8.0)


def scene(*objects):
    return parse_scene({"objects": [dict(zip(("id", "model", "x", "y"), o)) for o in objects]}, "faults.json")


# ---- friction ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("f", [0.3, 0.7, 1.0, 1.3, 1.9])
def test_friction_mu_scales_the_object_table_coefficient_by_the_factor(f):
    mu = friction_mu(f)
    for i in (0, 1):  # dynamic, static
        assert combined_mu(TABLE_MU[i], mu[i]) == pytest.approx(f * combined_mu(TABLE_MU[i], OBJECT_MU[i]))
    assert mu[1] >= mu[0]  # Drake refuses static < dynamic
    assert (mu[0] < OBJECT_MU[0]) == (f < 1)


@pytest.mark.parametrize("bad", [0.0, -0.5, 2.0, 5.0, math.nan, math.inf, "0.7", None, True])
def test_friction_mu_refuses_factors_it_cannot_realise(bad):
    with pytest.raises(ValueError, match="friction factor must be a number in"):
        friction_mu(bad)


def test_object_sdf_text_writes_the_scaled_friction_and_factor_one_changes_nothing():
    plain = object_sdf_text("sprism_a", "o1", (1, 0, 0))
    assert object_sdf_text("sprism_a", "o1", (1, 0, 0), 1.0) == plain
    slick = object_sdf_text("sprism_a", "o1", (1, 0, 0), 0.7)
    assert f"<drake:mu_dynamic>{friction_mu(0.7)[0]:.6g}</drake:mu_dynamic>" in slick
    assert f"<drake:mu_static>{friction_mu(0.7)[1]:.6g}</drake:mu_static>" in slick
    assert slick.replace(f"{friction_mu(0.7)[0]:.6g}", "X").replace(f"{friction_mu(0.7)[1]:.6g}", "X") == \
        plain.replace(f"<drake:mu_dynamic>{OBJECT_MU[0]}<", "<drake:mu_dynamic>X<").replace(
            f"<drake:mu_static>{OBJECT_MU[1]}<", "<drake:mu_static>X<")  # nothing else differs


def _friction(station, instance: str, body: str):
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    out = []
    for gid in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(body, plant.GetModelInstanceByName(instance))):
        cf = inspector.GetProximityProperties(gid).GetProperty("material", "coulomb_friction")
        out.append((cf.dynamic_friction(), cf.static_friction()))
    return out


def test_station_plant_carries_the_scaled_friction_of_one_object_only():
    sc = scene(("a", "sprism_a", 0, 40), ("b", "bprism_a", 20, 40))
    normal = MakeStation(StationScenario(sc))
    faulty = MakeStation(StationScenario(sc, friction_factors={"a": 0.7}))
    assert _friction(faulty, "a", "body") == [pytest.approx(friction_mu(0.7), rel=1e-5)]
    assert _friction(faulty, "a", "body") != _friction(normal, "a", "body")
    for inst, body in (("b", "body"), ("table", "top"), ("robot", "r_hand"), ("robot", "l_hand")):
        assert _friction(faulty, inst, body) == _friction(normal, inst, body), (inst, body)
    assert _friction(normal, "table", "top") == [pytest.approx(TABLE_MU)]


@pytest.mark.parametrize("factors, words", [
    ({"c": 1.1}, "faults.json: friction factor for 'c': no such object (objects: a, b)"),
    ({"a": 0.0}, "faults.json: object 'a': a friction factor must be a number in (0, 2), got 0.0"),
    ({"b": -1}, "object 'b': a friction factor must be a number in (0, 2)"),
    ({"a": 2.5}, "object 'a': a friction factor must be a number in (0, 2)"),
    ({"a": math.nan}, "object 'a': a friction factor must be a number in (0, 2)"),
    ([("a", 0.7)], "friction factors must be a dict {object id: factor}, got list"),
])
def test_station_scenario_refuses_bad_friction_factors(factors, words):
    sc = scene(("a", "sprism_a", 0, 40), ("b", "bprism_a", 20, 40))
    with pytest.raises(UserError) as e:
        StationScenario(sc, friction_factors=factors)
    assert words in str(e.value)


def test_lower_friction_makes_the_same_tap_slide_further():  # ~3 s
    from diagrams.run_action import simulate_action

    sc = scene(("o1", "sprism_a", 0, 40))
    action = parse_action("tap(o1,right,10)")
    slid = {}
    for f in (0.05, 1.0, 1.9):
        out = simulate_action(sc, action, scenario=StationScenario(sc, friction_factors={"o1": f}))
        slid[f] = float(np.hypot(*out.displacement("o1")))
    # Measured: 8.16 / 7.97 / 7.91 cm. The level paddle carries the box to the stroke's end and
    # decelerates more gently than friction stops it, at a twentieth of its friction too, so the
    # factor shows only as a few millimetres of run-on. (With the palm tilted 5 degrees down, until
    # issue 7's session 17, the leaning box fell back by as much as friction let it: 8.3 / 7.0 / 7.0
    # at factors 0.5 / 1 / 1.5.)
    assert slid[0.05] > slid[1.0] + 0.1, slid
    assert slid[1.9] < slid[1.0], slid


# ---- action noise -----------------------------------------------------------------------------------
def test_perturb_strokes_zero_sigma_is_the_same_strokes_and_draws_nothing():
    strokes = M.hand_strokes(parse_action("push(o1,both,15)"), M.ObjectBelief(0.0, 35.0, 0.0, (12.0, 8.0, 8.0)))
    rng = np.random.default_rng(5)
    state = rng.bit_generator.state
    assert M.perturb_strokes(strokes, 0.0, rng) is strokes
    assert rng.bit_generator.state == state


def test_perturb_strokes_moves_start_and_end_in_the_table_plane_reproducibly():
    strokes = M.hand_strokes(parse_action("push(o1,both,15)"), M.ObjectBelief(0.0, 35.0, 0.0, (12.0, 8.0, 8.0)))
    a = M.perturb_strokes(strokes, 1.0, np.random.default_rng(5))
    b = M.perturb_strokes(strokes, 1.0, np.random.default_rng(5))
    c = M.perturb_strokes(strokes, 1.0, np.random.default_rng(6))
    for s, p, q, r in zip(strokes, a, b, c):
        assert (p.arm, p.kind) == (s.arm, s.kind)
        np.testing.assert_array_equal(p.start_W, q.start_W)
        np.testing.assert_array_equal(p.end_W, q.end_W)
        assert not np.allclose(p.start_W, r.start_W)
        for new, old in ((p.start_W, s.start_W), (p.end_W, s.end_W)):
            d = world_to_table_point(new) - world_to_table_point(old)
            assert d[2] == pytest.approx(0.0, abs=1e-12)  # the contact height is kept
            assert 0.0 < np.hypot(d[0], d[1]) < 5.0  # cm: sigma 1
        assert np.linalg.norm(p.direction_W) == pytest.approx(1.0)
        np.testing.assert_allclose(p.end_W, p.start_W + p.direction_W * p.distance_m, atol=1e-12)
    # Over many draws the offsets have the asked spread (cm, per coordinate).
    rng = np.random.default_rng(0)
    offs = np.array([world_to_table_point(M.perturb_strokes(strokes[:1], 2.0, rng)[0].start_W)
                     - world_to_table_point(strokes[0].start_W) for _ in range(2000)])[:, :2]
    np.testing.assert_allclose(offs.std(axis=0), 2.0, rtol=0.08)
    np.testing.assert_allclose(offs.mean(axis=0), 0.0, atol=0.15)


@pytest.fixture(scope="module")
def skills():
    return M.MotorSkills(seed=0)


def _executor_plan(skills, sigma_cm=None, seed=0, command_id=7):
    """The segments (and status notes) the executor plans for a tap on (0, 40): one update step with
    fixed inputs. sigma_cm None: the executor built without the new arguments (as before them)."""
    from pydrake.systems.analysis import Simulator

    from planning.action_executor import ActionCommand, ActionExecutor

    skills.ik.rng = np.random.default_rng(0)  # the IK restarts: the same for every call
    ex = ActionExecutor(skills) if sigma_cm is None else ActionExecutor(skills, action_noise_cm=sigma_cm, seed=seed)
    sim = Simulator(ex)
    ctx = sim.get_mutable_context()
    ex.GetInputPort("robot_state").FixValue(ctx, np.concatenate([skills.q_home, np.zeros(14)]))
    ex.GetInputPort("hand_force").FixValue(ctx, np.zeros(2))
    ex.GetInputPort("command").FixValue(ctx, ActionCommand(parse_action("tap(o1,right,10)"),
                                                           M.ObjectBelief(0.0, 40.0, 0.0, SPRISM), command_id))
    sim.AdvanceTo(0.005)  # the first periodic update (t = 0) takes the command
    mode = ctx.get_abstract_state(0).get_value()
    assert mode.status.phase == "approach"
    return mode.segments, mode.status.notes


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        x.name == y.name and np.array_equal(x.times, y.times) and np.array_equal(x.knots, y.knots) for x, y in zip(a, b))


def test_executor_without_action_noise_is_bit_identical_to_before(skills):
    before, notes0 = _executor_plan(skills)
    zero, notes1 = _executor_plan(skills, sigma_cm=0.0, seed=123)
    assert _same(before, zero) and notes0 == notes1
    assert not any("action noise" in n for n in notes1)


def test_executor_action_noise_changes_the_stroke_reproducibly_under_a_seed(skills):
    clean, _ = _executor_plan(skills, sigma_cm=0.0)
    a, notes_a = _executor_plan(skills, sigma_cm=1.0, seed=11)
    b, notes_b = _executor_plan(skills, sigma_cm=1.0, seed=11)
    c, _ = _executor_plan(skills, sigma_cm=1.0, seed=12)
    d, _ = _executor_plan(skills, sigma_cm=1.0, seed=11, command_id=8)
    assert _same(a, b) and notes_a == notes_b
    assert not _same(a, clean) and not _same(a, c) and not _same(a, d)
    (note,) = [n for n in notes_a if n.startswith("action noise 1 cm: right start (")]
    # The stroke really goes where the note says: the contact point at the stroke's end is the
    # nominal end moved by the noted offset (within the IK's 2 mm and the note's 0.05 cm rounding).
    stroke = next(s for s in a if s.name == "stroke")
    end_cm = world_to_table_point(skills.ik.contact_point_W("right", "tap", stroke.knots[-1]))[:2]
    nominal = M.hand_strokes(parse_action("tap(o1,right,10)"), M.ObjectBelief(0.0, 40.0, 0.0, SPRISM))[0]
    offset = [float(v) for v in note.split("end (")[1].split(")")[0].split(",")]
    np.testing.assert_allclose(end_cm, world_to_table_point(nominal.end_W)[:2] + offset, atol=0.3)


def test_executor_refuses_bad_noise_arguments(skills):
    from planning.action_executor import ActionExecutor

    with pytest.raises(ValueError, match="action_noise_cm must be a finite number >= 0"):
        ActionExecutor(skills, action_noise_cm=-1.0)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        ActionExecutor(skills, action_noise_cm=1.0, seed=-3)


# ---- the closed loop --------------------------------------------------------------------------------
def test_physics_loop_declares_every_fault_and_the_harness_accepts_them():
    from dataclasses import fields

    from diagrams.closed_loop import run_episode
    from relaff_drake.evaluation.faults import Faults, parse_faults
    from relaff_drake.evaluation.loops import check_faults

    assert run_episode.supported_faults == {f.name for f in fields(Faults)}
    check_faults(run_episode, parse_faults("perception-noise=1,friction=±0.3,missed-detection=0.1,action-noise=1"))


def test_closed_loop_passes_the_friction_factors_into_the_station():
    from diagrams.closed_loop import LoopOptions, build_closed_loop
    from planning.goals import load_goal

    sc = scene(("o1", "sprism_a", 0, 40), ("o2", "sprism_b", 15, 40))
    loop = build_closed_loop(sc, load_goal(1), LoopOptions(perception="truth", friction_factors={"o2": 1.25},
                                                           action_noise_cm=1.0))
    assert _friction(loop.station, "o2", "body") == [pytest.approx(friction_mu(1.25), rel=1e-5)]
    assert _friction(loop.station, "o1", "body") == [pytest.approx(OBJECT_MU)]


@pytest.mark.slow
def test_physics_episode_under_all_faults_is_reproducible_and_records_the_friction_draw():
    from diagrams.closed_loop import run_episode
    from relaff_drake.evaluation.faults import parse_faults
    from relaff_drake.evaluation.records import EpisodeOptions

    sc = scene(("o1", "sprism_a", -5, 35), ("o2", "sprism_b", 10, 40))
    faults = parse_faults("perception-noise=1,friction=±0.3,missed-detection=0.1,action-noise=1")
    opts = EpisodeOptions(seed=4, perception="truth", faults=faults, max_actions=2)
    a = run_episode(sc, 1, opts)
    b = run_episode(sc, 1, opts)
    strip = lambda r: {k: v for k, v in r.items() if k not in ("plan_seconds", "steps")}  # noqa: E731
    assert strip(a) == strip(b)
    assert set(a["friction_factors"]) == {"o1", "o2"}
    assert all(0.7 <= f <= 1.3 for f in a["friction_factors"].values())
    assert a["friction_factors"] != run_episode(sc, 1, EpisodeOptions(seed=5, perception="truth", faults=faults,
                                                                      max_actions=0))["friction_factors"]


@pytest.mark.slow
def test_physics_episode_goes_on_after_an_action_that_moved_nothing():
    from diagrams.closed_loop import run_episode
    from relaff_drake.evaluation.faults import Faults
    from relaff_drake.evaluation.records import EpisodeOptions

    # Hands up to ~10 cm off and slick boxes: strokes that miss, and boxes sliding out of reach.
    sc = scene(("o1", "sprism_a", -10, 30), ("o2", "bprism_a", 12, 45))
    rec = run_episode(sc, 2, EpisodeOptions(seed=2, perception="truth", max_actions=4,
                                            faults=Faults(friction_range=0.6, action_noise_cm=4.0)))
    assert rec["stop_reason"] in ("goal", "budget", "no applicable action")
    assert len(rec["actions"]) <= 4 and len(rec["motor_ok_steps"]) == len(rec["actions"])
    # Under this seed (measured: seed 1 did so before the approach came from above, 2 until the
    # whole-stroke action spaces and the goal belief of 0.8, 0 until the level tap palm of issue 7's
    # session 17, 2 since: its first, second and last actions) an action moves nothing by more than
    # 5 mm, and the loop goes on.
    truths = [s["truth"] for s in rec["steps"]]
    idle = [i for i in range(len(truths) - 1)
            if max(np.hypot(truths[i + 1][k][0] - truths[i][k][0], truths[i + 1][k][1] - truths[i][k][1])
                   for k in truths[i]) < 0.5]
    assert idle and idle[0] + 1 < len(rec["actions"]), (rec["actions"], truths)


def test_executor_reports_a_perturbed_action_it_cannot_reach_and_holds(skills):
    from pydrake.systems.analysis import Simulator

    from planning.action_executor import ActionCommand, ActionExecutor

    ex = ActionExecutor(skills, action_noise_cm=2.0, seed=3)
    sim = Simulator(ex)
    ctx = sim.get_mutable_context()
    ex.GetInputPort("robot_state").FixValue(ctx, np.concatenate([skills.q_home, np.zeros(14)]))
    ex.GetInputPort("hand_force").FixValue(ctx, np.zeros(2))
    # The table's far corner: outside the right arm's action space, noise or not.
    ex.GetInputPort("command").FixValue(ctx, ActionCommand(parse_action("tap(o1,right,10)"),
                                                           M.ObjectBelief(45.0, 70.0, 0.0, SPRISM), 1))
    sim.AdvanceTo(0.05)
    st = ex.GetOutputPort("status").Eval(ctx)
    assert st.phase == "unreachable" and st.finished
    assert "outside the right arm's action space" in st.notes[0]  # the reason first (relaff act prints it)
    assert st.notes[1].startswith("action noise 2 cm: right start (")
    np.testing.assert_allclose(ex.GetOutputPort("desired_state").Eval(ctx)[:14], skills.q_home)
