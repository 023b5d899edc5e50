"""The SDFormat models: robot structure and limits, eye frames, table, objects with instance colours."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from models import robot as R  # noqa: E402
from models.objects import object_sdf_path, object_sdf_text  # noqa: E402
from relaff_drake.catalogue import CATALOGUE, TABLE_X_CM, TABLE_Y_CM  # noqa: E402


def _robot_plant():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().Add(R.PACKAGE_NAME, str(R.MODELS_DIR))
    parser.AddModels(url=R.ROBOT_URL)
    plant.Finalize()
    return plant


def test_generated_robot_sdf_is_up_to_date():
    # The committed SDF is what models/robot.py generates (regenerate with `python -m models.robot`).
    assert R.ROBOT_SDF.read_text() == R.robot_sdf_text()


def test_objects_sdfs_are_up_to_date():
    from models.objects import generated_sdf_text

    for name in CATALOGUE:
        assert object_sdf_path(name).read_text() == generated_sdf_text(name)


def test_robot_has_two_seven_dof_arms_with_icub_limits():
    plant = _robot_plant()
    assert plant.num_positions() == 14
    assert plant.num_actuators() == 14
    for arm in R.ARMS:
        for suffix, name in zip(R.JOINT_SUFFIXES, R.joint_names(arm)):
            joint = plant.GetJointByName(name)
            lo, hi = R.JOINT_LIMITS_DEG[suffix]
            assert math.degrees(joint.position_lower_limits()[0]) == pytest.approx(lo, abs=1e-3)
            assert math.degrees(joint.position_upper_limits()[0]) == pytest.approx(hi, abs=1e-3)
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()]
    assert names == R.joint_names("left") + R.joint_names("right")


def test_link_lengths_are_the_icubs_scaled():
    plant = _robot_plant()
    ctx = plant.CreateDefaultContext()
    for arm in R.ARMS:
        a = arm[0]
        p = {b: plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(f"{a}_{b}")).translation()
             for b in ("upper_arm", "forearm", "hand")}
        assert np.linalg.norm(p["forearm"] - p["upper_arm"]) == pytest.approx(0.152 * R.SCALE, abs=1e-6)
        assert np.linalg.norm(p["hand"] - p["forearm"]) == pytest.approx(0.137 * R.SCALE, abs=1e-6)


def test_arms_are_mirror_images():
    plant = _robot_plant()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    for _ in range(5):
        q7 = rng.uniform(lo[:7], hi[:7])
        plant.SetPositions(ctx, np.concatenate([q7, q7]))
        pl = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("l_hand")).multiply(R.contact_point_H("left", "tap"))
        pr = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("r_hand")).multiply(R.contact_point_H("right", "tap"))
        np.testing.assert_allclose(pl, pr * np.array([-1, 1, 1]), atol=1e-9)


def test_eye_frames_are_optical_68mm_apart_looking_at_the_workspace():
    plant = _robot_plant()
    ctx = plant.CreateDefaultContext()
    X = {e: plant.GetFrameByName(e).CalcPoseInWorld(ctx) for e in ("left_eye", "right_eye")}
    assert plant.GetFrameByName("left_eye").body().name() == "head"
    d = X["right_eye"].translation() - X["left_eye"].translation()
    assert np.linalg.norm(d) == pytest.approx(0.068, abs=1e-9)
    assert d[0] > 0  # the left eye is on the robot's left (world -X)
    for e, Xe in X.items():
        Rm = Xe.rotation().matrix()
        assert 0.40 <= Xe.translation()[2] <= 0.56
        np.testing.assert_allclose(Rm[:, 0], [1, 0, 0], atol=1e-9)  # image right = world +X
        z = Rm[:, 2]  # optical axis: forward and down
        assert z[1] > 0.3 and z[2] < -0.5
        # The optical axis meets the table inside the workspace (y in [20, 60] cm).
        p = Xe.translation()
        t = -p[2] / z[2]
        assert 0.2 <= p[1] + t * z[1] <= 0.6


def test_object_sdf_gets_instance_name_and_colour():
    text = object_sdf_text("bprism_a", "o7", (0.1, 0.2, 0.3))
    assert '<model name="o7">' in text
    assert "0.1 0.2 0.3 1" in text
    assert "0.5 0.5 0.5 1" not in text
    with pytest.raises(KeyError, match="unknown model"):
        object_sdf_text("cylinder", "o1", (1, 0, 0))


def test_station_models_load_with_sizes_masses_friction():
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from diagrams.station import add_robot_table_objects
    from relaff_drake.scene import parse_scene

    scene = parse_scene({"objects": [{"id": m, "model": m, "x": -36 + 18 * i, "y": 50}
                                     for i, m in enumerate(CATALOGUE)]})
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.005)
    _, table, objects = add_robot_table_objects(plant, scene)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    for oid, inst in objects.items():
        body = plant.GetBodyByName("body", inst)
        assert body.default_mass() == pytest.approx(CATALOGUE[oid].mass_kg)
        (gid,) = plant.GetCollisionGeometriesForBody(body)
        size = np.array(inspector.GetShape(gid).size()) * 100
        np.testing.assert_allclose(size, CATALOGUE[oid].size_cm, atol=1e-9)
        props = inspector.GetProximityProperties(gid)
        assert props.GetProperty("material", "coulomb_friction").dynamic_friction() == pytest.approx(0.4)
        assert props.HasProperty("hydroelastic", "hydroelastic_modulus")
    (tid,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("top", table))
    tsize = np.array(inspector.GetShape(tid).size()) * 100
    assert tsize[0] == pytest.approx(TABLE_X_CM[1] - TABLE_X_CM[0])
    assert tsize[1] == pytest.approx(TABLE_Y_CM[1] - TABLE_Y_CM[0])
    assert isinstance(scene_graph, SceneGraph)
