"""One meaning per perception fault: the physics loop's PerceptionFaults system (diagrams/closed_loop.py)
applies relaff_drake/evaluation/faults.py's Faults methods, as the model world does
(planning/model_world.py): missed detection drops an object, perception noise moves its centre
and its size."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from relaff_drake.evaluation.faults import Faults  # noqa: E402
from relaff_drake.observation import ObservedObject  # noqa: E402

SEED = 4
SEEN = [
    ObservedObject("o1", "sprism", 10.0, 40.0, 5.0, 9.0, {"left": (14.0, 40.0)}, (), 0.5, "sprism_a"),
    ObservedObject("o2", "bprism", -12.0, 35.0, 0.0, None, {}, (), 0.5, "bprism_a"),  # size not measured
    ObservedObject.missing("o3"),  # perception itself missed it
    ObservedObject("o4", "sprism", 0.0, 50.0, -10.0, 8.5, {}, (), 0.5, "sprism_b"),
]


def through_system(faults: Faults, time_s: float) -> list[ObservedObject]:
    from diagrams.closed_loop import _make_perception_faults

    system = _make_perception_faults(faults, SEED)
    context = system.CreateDefaultContext()
    context.SetTime(time_s)
    system.get_input_port().FixValue(context, SEEN)
    return system.get_output_port().Eval(context)


def by_the_faults_methods(faults: Faults, time_s: float) -> list[ObservedObject]:
    """What the Faults methods give on the same stream (the run seed and the snapshot's time)."""
    rng = np.random.default_rng([SEED, int(round(time_s * 1000))])
    out = []
    for o in SEEN:
        if not o.detected:
            out.append(o)
        elif not faults.detected(rng):
            out.append(ObservedObject.missing(o.id))
        else:
            c, s = faults.perturb_observation((o.x, o.y), o.size_cm or 0.0, rng)
            out.append((o.id, float(c[0]), float(c[1]), None if o.size_cm is None else float(s)))
    return out


def test_the_loop_applies_the_faults_methods_centre_and_size():
    faults = Faults(perception_noise_cm=1.5, missed_detection=0.3)
    seen_any_missed = False
    for t in (0.0, 1.25, 2.5, 7.0):
        got, want = through_system(faults, t), by_the_faults_methods(faults, t)
        assert [o.id for o in got] == [o.id if isinstance(o, ObservedObject) else o[0] for o in want]
        for g, w in zip(got, want):
            if isinstance(w, ObservedObject):
                assert not g.detected
                seen_any_missed |= w.id != "o3"
                continue
            assert (g.x, g.y) == pytest.approx(w[1:3])
            assert g.size_cm == (None if w[3] is None else pytest.approx(w[3]))
            src = next(o for o in SEEN if o.id == g.id)
            assert (g.shape, g.yaw_deg, g.landmarks, g.model) == (src.shape, src.yaw_deg, src.landmarks, src.model)
            assert g.sigma_cm == pytest.approx(np.hypot(0.5, 1.5))
            if src.size_cm is None:
                assert g.size_cm is None  # an unmeasured size stays unmeasured
            else:
                assert g.size_cm != src.size_cm  # the size is perturbed too, as in the model world
    assert seen_any_missed  # P = 0.3 over 9 detections: the drop happened (fixed seed)
    # The same snapshot time gives the same output (cache-safe, reproducible).
    assert [vars(o) for o in through_system(faults, 1.25)] == [vars(o) for o in through_system(faults, 1.25)]


def test_no_faults_pass_the_observation_through():
    got = through_system(Faults(), 3.0)
    assert [(o.id, o.x, o.y, o.size_cm) for o in got] == [(o.id, o.x, o.y, o.size_cm) for o in SEEN]
