"""The DC particle filter (relaff_drake/estimator.py) on the hand-made tap program of the fixtures."""

from pathlib import Path

import numpy as np
import pytest

from relaff_drake.dc import Program, VectorEngine
from relaff_drake.errors import UserError
from relaff_drake.estimator import ParticleFilter, predictive_pvalue, systematic_resample
from relaff_drake.observation import ObservedObject
from relaff_drake.scene import parse_scene

TAP_MODEL = Path(__file__).parent / "fixtures" / "dc" / "tap_model.dc"
TAP = "tap(o1,right,10)"


def make_filter(objects, n=1000):
    scene = parse_scene({"objects": [{"id": i, "model": "sprism_a", "x": x, "y": y} for i, x, y in objects]})
    prog = Program.from_file(TAP_MODEL)
    prog.add_scene(scene)
    return ParticleFilter(VectorEngine(prog, actions=[TAP]), scene.ids, n_particles=n)


def seen(oid, x, y, sigma=0.5):
    return ObservedObject(oid, "sprism", x, y, sigma_cm=sigma)


def started(objects, seed, sigma=0.5, n=1000):
    """A filter over ``objects`` [(id, x, y)], its first belief from each object seen where it
    stands with sd ``sigma``, and the seeded generator the test goes on with."""
    pf = make_filter(objects, n=n)
    rng = np.random.default_rng(seed)
    return pf, pf.initialize([seen(oid, x, y, sigma) for oid, x, y in objects], rng), rng


def test_tracks_a_known_motion():
    # o1 is tapped three times; the true displacements are what the world did (within the model's
    # N(10.33, 0.52)); perception sees them with 0.5 cm noise.
    rng_world = np.random.default_rng(7)
    pf, b, rng = started([("o1", -30, 35), ("o2", 12, 60)], 0)
    truth = np.array([-30.0, 35.0])
    assert b.step == 0 and b.effect_predicted is None
    for k, d in enumerate((10.8, 9.6, 10.2), start=1):
        predicted_x = b.mean("o1")[0] + 10.33
        truth = truth + [d, 0.0]
        z = truth + rng_world.normal(0, 0.5, 2)
        b = pf.update(b, TAP, [seen("o1", *z), seen("o2", 12, 60)], rng)
        assert b.step == k and b.action == TAP
        assert b.effect_predicted is True
        est = np.array(b.mean("o1"))
        # The posterior sits between the prediction and the observation, close to the truth.
        assert np.linalg.norm(est - truth) < 0.6, (k, est, truth)
        assert min(predicted_x, z[0]) - 0.3 < est[0] < max(predicted_x, z[0]) + 0.3
        # Fusing the prediction (sd 0.72 with the prior) and the observation (sd 0.5) narrows the belief.
        assert np.sqrt(b.objects["o1"].cov[0, 0]) < 0.5
    assert abs(b.mean("o2")[0] - 12) < 0.3 and abs(b.mean("o2")[1] - 60) < 0.3


def test_missed_detection_keeps_the_prediction():
    # o2 sits in the interaction region of o1's tap: the model moves it by 7.05 + 0.57*8 + 0.02*2.
    pf, b, rng = started([("o1", 0, 35), ("o2", 8, 37)], 1)
    b = pf.update(b, TAP, [seen("o1", 10.3, 35), ObservedObject.missing("o2")], rng)
    o2 = b.objects["o2"]
    assert not o2.seen and o2.effect_pvalue is None
    assert abs(o2.mean[0] - (8 + 11.65)) < 0.5 and abs(o2.mean[1] - 37) < 0.5
    # Its spread is the prediction's (0.5 from the start, the effect's sqrt(0.41), the distX term),
    # not the narrow posterior of a seen object.
    assert 0.6 < np.sqrt(o2.cov[0, 0]) < 1.2
    assert any("not seen: o2" in n for n in b.notes)
    assert b.objects["o2"].last_observation.x == 8  # what was last seen stays available
    # An object left out of the list altogether is missed too.
    b2 = pf.update(b, TAP, [seen("o1", 20.6, 35)], rng)
    assert not b2.objects["o2"].seen


def test_unpredicted_effect_is_reported_and_followed():
    pf, b, rng = started([("o1", -30, 35), ("o2", 12, 60)], 2)
    # The tap did nothing (the hand missed): o1 is still where it was.
    b = pf.update(b, TAP, [seen("o1", -30, 35), seen("o2", 12, 60)], rng)
    assert b.effect_predicted is False
    assert b.objects["o1"].effect_pvalue < 0.01 and b.objects["o2"].effect_pvalue > 0.1
    assert abs(b.mean("o1")[0] + 30) < 0.3  # the belief follows the perception
    assert any("did not predict" in n for n in b.notes)
    # the records' readers find which object it was from the note itself
    from relaff_drake.estimator import unpredicted_object

    assert [unpredicted_object(n) for n in b.notes] == ["o1"]
    assert unpredicted_object("not seen: o2 (kept at the prediction)") is None


def test_a_small_bump_of_a_neighbour_is_still_a_predicted_effect():
    pf, b, rng = started([("o1", -30, 35), ("o2", 12, 60)], 4, sigma=0.25)
    # o2 (no effect in the model) was nudged by 1 cm: within what exploration calls "not moved".
    b1 = pf.update(b, TAP, [seen("o1", -19.7, 35, 0.25), seen("o2", 13, 60, 0.25)], rng)
    assert b1.effect_predicted is True
    # Pushed by 3 cm, it is an effect the model does not predict.
    b2 = pf.update(b, TAP, [seen("o1", -19.7, 35, 0.25), seen("o2", 15, 60, 0.25)], rng)
    assert b2.effect_predicted is False and b2.objects["o2"].effect_pvalue < 0.01


def test_no_action_update_only_weighs():
    pf, b, rng = started([("o1", -30, 35), ("o2", 12, 60)], 3)
    b2 = pf.update(b, None, [seen("o1", -29.5, 35), seen("o2", 12, 60)], rng)
    assert b2.step == 0 and b2.action is None and b2.update_id == 1
    assert -29.9 < b2.mean("o1")[0] < -29.5


def test_same_seed_same_belief():
    def run(seed):
        pf, b, rng = started([("o1", 0, 35), ("o2", 8, 37)], seed, n=300)
        return pf.update(b, TAP, [seen("o1", 10.3, 35), seen("o2", 19.5, 37)], rng)

    a, b = run(5), run(5)
    assert np.array_equal(a.particles.value, b.particles.value)
    assert not np.array_equal(a.particles.value, run(6).particles.value)


def test_bad_input_is_refused():
    pf = make_filter([("o1", 0, 35), ("o2", 8, 37)], n=50)
    rng = np.random.default_rng(0)
    with pytest.raises(UserError, match="did not see o2"):
        pf.initialize([seen("o1", 0, 35), ObservedObject.missing("o2")], rng)
    with pytest.raises(UserError, match="'o9'"):
        pf.initialize([seen("o1", 0, 35), seen("o2", 8, 37), seen("o9", 1, 1)], rng)
    with pytest.raises(UserError, match="sigma_cm"):
        pf.initialize([seen("o1", 0, 35), ObservedObject("o2", "sprism", 8, 37)], rng)
    with pytest.raises(UserError, match="no state variable coordX\\(o7\\)"):
        ParticleFilter(pf.engine, ["o1", "o7"])


def test_systematic_resample():
    rng = np.random.default_rng(0)
    assert set(systematic_resample(np.array([0.0, 1.0, 0.0]), rng)) == {1}
    w = rng.dirichlet(np.ones(20))
    total = np.zeros(20)
    for _ in range(200):
        counts = np.bincount(systematic_resample(w, rng), minlength=20)
        # Systematic resampling: every count is N * w rounded down or up, never further off.
        assert np.all((counts >= np.floor(20 * w)) & (counts <= np.ceil(20 * w)))
        total += counts
    assert np.allclose(total / 200, 20 * w, atol=0.25)


def test_predictive_pvalue():
    rng = np.random.default_rng(0)
    samples = rng.normal(0, 1, (500, 2))
    w = np.full(500, 1 / 500)
    assert predictive_pvalue(samples, w, np.array([0.2, -0.1]), 0.5, rng) > 0.5
    assert predictive_pvalue(samples, w, np.array([6.0, 0.0]), 0.5, rng) < 0.01


def test_each_object_is_weighted_by_its_own_sighting():
    # Six objects, each believed within sd 1 cm, each seen with sd 0.25 cm about 1 cm from its
    # belief. Weighted jointly, 1000 particles would keep an effective sample of about one (twelve
    # coordinates, each of which only a few in a hundred particles fit) and put every object where
    # that particle is; weighted object by object, each belief is the Gaussian product of its own
    # prediction and sighting: mean 0.94 of the way to the sighting, sd 0.24 cm.
    objs = [(f"o{i}", -25.0 + 10 * i, 40.0 + (i % 2) * 15) for i in range(1, 7)]
    pf, b, rng = started(objs, 3, sigma=1.0)
    b = pf.update(b, None, [seen(oid, x + 1.0, y - 1.0, sigma=0.25) for oid, x, y in objs], rng)
    assert b.ess > 30
    k = 1.0 / (1.0 + 0.25**2)  # the posterior's share of the way from the belief to the sighting
    for oid, x, y in objs:
        mx, my = b.mean(oid)
        assert mx == pytest.approx(x + k, abs=0.08) and my == pytest.approx(y - k, abs=0.08), oid
        assert np.sqrt(b.objects[oid].cov[0, 0]) == pytest.approx(np.sqrt(0.25**2 * k), abs=0.05), oid


def test_after_an_action_a_sighting_pulls_the_belief_past_the_prediction_by_the_process_noise():
    # o2, far from the tapped o1, stays put in the model: its prediction is its belief (sd 0.25).
    # It is seen 0.9 cm aside (sd 0.25): a nudge the effect check accepts. With the transition's
    # process noise q the prediction's sd is sqrt(0.25^2 + q^2), so the belief goes that share of
    # the way to the sighting, not the halfway of two equal Gaussians: a hard bound of the model
    # (all particles on one side) cannot hold the belief 3 sigma off a precise sighting.
    from relaff_drake.estimator import PROCESS_NOISE_CM as q

    pf, b, rng = started([("o1", -30, 35), ("o2", 12, 60)], 5, sigma=0.25)
    b = pf.update(b, TAP, [seen("o1", -19.7, 35, 0.25), seen("o2", 12.9, 60, 0.25)], rng)
    assert b.effect_predicted is True
    prior = 0.25**2 + q**2
    k = prior / (prior + 0.25**2)
    assert b.mean("o2")[0] == pytest.approx(12 + 0.9 * k, abs=0.06)
    assert np.sqrt(b.objects["o2"].cov[0, 0]) == pytest.approx(np.sqrt(0.25**2 * k), abs=0.04)
    # without an action nothing moved: no process noise, the plain product of belief and sighting
    m, p = b.mean("o2")[0], b.objects["o2"].cov[0, 0]
    b0 = pf.update(b, None, [seen("o1", -19.7, 35, 0.25), seen("o2", m + 0.5, 60, 0.25)], rng)
    assert b0.mean("o2")[0] == pytest.approx(m + 0.5 * p / (p + 0.25**2), abs=0.05)


def test_the_record_keeps_the_yaw_the_executor_acts_on():
    # planning/planner_system.object_belief acts on the last sighting's yaw, seen in this snapshot
    # or before; the record keeps it so that a step replays as it stood (benchmarks/replan_notes.py).
    pf, b, rng = started([("o1", 0, 35), ("o2", 12, 60)], 2)
    assert b.objects["o1"].to_dict()["last_seen_yaw_deg"] is None  # seen without a yaw
    turned = ObservedObject("o1", "sprism", 10.3, 35, yaw_deg=12.345, sigma_cm=0.5)
    b = pf.update(b, TAP, [turned, seen("o2", 12, 60)], rng)
    assert b.objects["o1"].to_dict()["last_seen_yaw_deg"] == 12.35
    b = pf.update(b, TAP, [ObservedObject.missing("o1"), seen("o2", 12, 60)], rng)
    record = b.objects["o1"].to_dict()
    assert record["seen"] is False and record["last_seen_yaw_deg"] == 12.35
