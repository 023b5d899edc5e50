"""Perception of boxes a push knocked over or tilted (issue 7): rendered in the station at full poses.

A pushed prism (4 cm thick, 8-9 cm tall) may topple onto its side; no upright box explains its
outline, and the upright fit was 2-7 cm off. These tests pose the boxes in the station's plant the way
physics leaves them and check that a lying box is found where it is, and that a box no resting pose
explains reports a sigma its error respects.
"""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from perception.pipeline import StereoPerceiver, is_upright  # noqa: E402
from relaff_drake.catalogue import CATALOGUE  # noqa: E402
from relaff_drake.frames import table_to_world_point, world_to_table_point  # noqa: E402
from relaff_drake.observation import FLAG_POOR_FIT  # noqa: E402
from relaff_drake.scene import parse_scene  # noqa: E402

SCENE = parse_scene({"objects": [
    {"id": "a", "model": "bprism_b", "x": -12, "y": 50, "color": [0.9, 0.1, 0.1]},
    {"id": "b", "model": "sprism_a", "x": 14, "y": 34, "yaw_deg": 10, "color": [0.1, 0.8, 0.1]},
    {"id": "c", "model": "bprism_a", "x": 12, "y": 55, "color": [0.1, 0.1, 0.9]},
]}, "poor-fit test scene")


def perceive_posed(poses: dict):
    """Render the station with objects at full poses {id: (RigidTransform in the world)}, perceive.

    Returns:
        (result, truth): the PerceptionResult and {id: (x, y) cm} of the bodies' centres.
    """
    from diagrams import cameras
    from diagrams.station import MakeStation, StationScenario

    diagram = MakeStation(StationScenario(SCENE, cameras=True))
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    truth = {}
    for o in SCENE.objects:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(o.id))
        if o.id in poses:
            plant.SetFreeBodyPose(plant_context, body, poses[o.id])
        t = world_to_table_point(plant.EvalBodyPoseInWorld(plant_context, body).translation())
        truth[o.id] = (float(t[0]), float(t[1]))
    rig = cameras.stereo_rig(plant, plant_context)
    left, right = (np.array(diagram.GetOutputPort(f"{eye}.color_image").Eval(context).data[:, :, :3])
                   for eye in cameras.EYE_NAMES)
    return StereoPerceiver(rig, {o.id: o.color for o in SCENE.objects}).perceive(left, right), truth


def _pose(x_cm, y_cm, z_cm, rpy_deg):
    from pydrake.math import RigidTransform, RollPitchYaw

    return RigidTransform(RollPitchYaw(*np.radians(rpy_deg)), table_to_world_point(x_cm, y_cm, z_cm))


@pytest.fixture(scope="module")
def toppled():
    # "a" lies on its side (its 4 cm x axis vertical), as the physics loop's pushes left prisms;
    # "c" is upright, turned by 30 degrees.
    sx = CATALOGUE["bprism_b"].size_cm[0]
    return perceive_posed({"a": _pose(-12, 50, sx / 2, (0, 90, 0)), "c": _pose(12, 55, 4.5, (0, 0, 30))})


def test_a_toppled_prism_is_found_lying_where_it_is(toppled):
    result, truth = toppled
    a = result.object("a")
    assert math.hypot(a.x - truth["a"][0], a.y - truth["a"][1]) < 0.3
    assert a.model == "bprism_b" and a.shape == "bprism"
    assert FLAG_POOR_FIT not in a.flags
    fit = result.fits["a"]
    assert not is_upright("bprism_b", fit)
    assert fit.dims_cm[2] == CATALOGUE["bprism_b"].size_cm[0]  # 4 cm high, lying on its side
    # The landmarks lie on the footprint as it rests (8 x 16 cm), not the upright 4 x 16 cm one.
    lm = np.array(list(a.landmarks.values()))
    reach = np.max(np.hypot(lm[:, 0] - a.x, lm[:, 1] - a.y))
    assert reach == pytest.approx(max(fit.dims_cm[:2]) / 2, abs=0.05)


def test_upright_neighbours_are_unchanged(toppled):
    result, truth = toppled
    for oid in ("b", "c"):
        o = result.object(oid)
        assert math.hypot(o.x - truth[oid][0], o.y - truth[oid][1]) < 0.3
        assert o.model == SCENE.object(oid).model
        assert is_upright(o.model, result.fits[oid])
        assert o.sigma_cm <= 0.8


@pytest.mark.parametrize("tilt_deg", [30.0, 45.0])
def test_a_tilted_box_reports_a_sigma_its_error_respects(tilt_deg):
    # "c" leans by tilt_deg about its long axis's normal, propped up (no physics here): no box
    # resting on the table explains it. Its centre's height follows from the tilt.
    sx, sy, sz = CATALOGUE["bprism_a"].size_cm
    t = math.radians(tilt_deg)
    z = (sz * math.cos(t) + sx * math.sin(t)) / 2
    result, truth = perceive_posed({"c": _pose(12, 55, z, (0, tilt_deg, 0))})
    c = result.object("c")
    err = math.hypot(c.x - truth["c"][0], c.y - truth["c"][1])
    assert err <= 2.0 * c.sigma_cm, (err, c.sigma_cm, c.flags)
    if err > 1.0:
        assert FLAG_POOR_FIT in c.flags
        assert c.sigma_cm >= 0.5 * CATALOGUE[c.model].size_cm[2] - 1e-9
