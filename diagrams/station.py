"""The station: MultibodyPlant + SceneGraph with the robot, the table and a scene's objects, the arm
controllers, optional cameras and Meshcat, as one named Diagram.

    station = MakeStation(StationScenario(scene))

Exported ports (``<instance>.<signal>``):
    inputs   robot.desired_state   [q_d, v_d] of the 14 arm joints (actuator order = ArmIK's q order)
    outputs  robot.state           [q, v] of the robot's joints
             robot.hand_force      |net contact force| on the [left, right] hand (N)
             plant.state, plant.body_poses, plant.contact_results, scene_graph.query_object
             plus whatever diagrams/cameras.py returns when ``scenario.cameras`` is true.

The arms are tracked by the plant's own PD actuators (gains in the robot SDF) with gravity
compensation from ``InverseDynamics`` on a robot-only plant added on the actuation port. Contact:
hydroelastic with compliant boxes at a 5 ms step (docs/field-notes.md); the friction is in the SDFs, an
object's scaled per scenario by ``friction_factors`` (the evaluation's friction fault).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from models import robot as R
from models.objects import friction_mu, object_sdf_text
from relaff_drake.catalogue import TABLE_THICKNESS_CM
from relaff_drake.errors import UserError
from relaff_drake.frames import (table_to_world_point, world_to_table_xy, yaw_table_to_world,
                                 yaw_world_to_table)
from relaff_drake.scene import Scene

TABLE_URL = f"package://{R.PACKAGE_NAME}/table/table.sdf"
RESERVED_INSTANCE_NAMES = {"robot", "table", "world", "plant", "scene_graph", "WorldModelInstance",
                           "DefaultModelInstance"}


@dataclass(frozen=True)
class StationScenario:
    """Everything MakeStation needs.

    Attributes:
        scene: the objects and their initial poses (table frame, cm).
        time_step: the discrete plant's step (s).
        contact_model: MultibodyPlantConfig.contact_model.
        contact_approximation: "lagged" or "sap" (SAP needs the short relaxation times in the SDFs).
        seed: for anything random downstream (IK restarts of the executor).
        cameras: add the two eye cameras (diagrams/cameras.py) and export their ports.
        friction_factors: {object id: factor} making that object's friction with the table the
            factor times normal (models/objects.py friction_mu; the evaluation's friction fault);
            objects left out, and None, keep normal friction; the table and hands never change.
    """

    scene: Scene
    time_step: float = 0.005
    contact_model: str = "hydroelastic_with_fallback"
    contact_approximation: str = "lagged"
    seed: int = 0
    cameras: bool = False
    friction_factors: dict[str, float] | None = None

    def __post_init__(self):
        check_friction_factors(self.scene, self.friction_factors)


def check_friction_factors(scene: Scene, factors: dict | None) -> None:
    """Refuse friction factors for objects not in ``scene`` or outside (0, max_friction_factor()).

    Raises:
        UserError: naming the scene, the object and the reason.
    """
    if factors is None:
        return
    if not isinstance(factors, dict):
        raise UserError(f"{scene.source}: friction factors must be a dict {{object id: factor}}, "
                        f"got {type(factors).__name__}")
    for oid, f in factors.items():
        if oid not in scene.ids:
            raise UserError(f"{scene.source}: friction factor for {oid!r}: no such object "
                            f"(objects: {', '.join(scene.ids)})")
        try:
            friction_mu(f)
        except ValueError as e:
            raise UserError(f"{scene.source}: object {oid!r}: {e}") from None


def package_map_add(parser) -> None:
    """Make package://relaff_models/... resolve to models/ in this parser's PackageMap."""
    if not parser.package_map().Contains(R.PACKAGE_NAME):
        parser.package_map().Add(R.PACKAGE_NAME, str(R.MODELS_DIR))


@functools.lru_cache(maxsize=1)
def home_positions() -> tuple[float, ...]:
    """The robot's home joint angles (IK, cached per process)."""
    from planning.motor_skills import ArmIK

    return tuple(ArmIK().q_home)


@functools.lru_cache(maxsize=1)
def robot_only_plant():
    """A finalized continuous MultibodyPlant of the robot alone, shared per process.

    InverseDynamics keeps a pointer to its plant, so the plant must outlive every station: a
    process-wide instance does.
    """
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    package_map_add(parser)
    parser.AddModels(url=R.ROBOT_URL)
    plant.Finalize()
    return plant


def add_robot_table_objects(plant, scene: Scene, friction_factors: dict[str, float] | None = None):
    """Parse the robot, the table and the scene's objects into ``plant`` (not finalized).

    Args:
        friction_factors: per object id, its friction with the table relative to normal
            (StationScenario.friction_factors; checked by check_friction_factors).
    Returns:
        (robot instance, table instance, {object id: model instance}).
    """
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.multibody.parsing import Parser

    check_friction_factors(scene, friction_factors)  # before anything is added to the plant
    parser = Parser(plant)
    package_map_add(parser)
    (robot,) = parser.AddModels(url=R.ROBOT_URL)
    (table,) = parser.AddModels(url=TABLE_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("top", table),
                     RigidTransform([0.0, 0.40, -TABLE_THICKNESS_CM / 200.0]))
    factors = friction_factors or {}
    objects = {}
    for o in scene.objects:
        if o.id in RESERVED_INSTANCE_NAMES:
            raise UserError(f"{scene.source}: object {o.id!r}: that id is reserved for the station's own models")
        (inst,) = parser.AddModelsFromString(
            object_sdf_text(o.model, o.id, o.color, factors.get(o.id, 1.0)), "sdf")
        X_WB = RigidTransform(RollPitchYaw(0, 0, yaw_table_to_world(o.yaw_deg)),
                              table_to_world_point(o.x, o.y, o.size_cm[2] / 2.0))
        plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName("body", inst), X_WB)
        objects[o.id] = inst
    return robot, table, objects


def object_poses_cm(plant, plant_context, ids=None) -> dict[str, tuple[float, float, float]]:
    """True table-frame poses {id: (x_cm, y_cm, yaw_deg)} of the objects read from a plant context.

    Args:
        plant: the station's plant.
        plant_context: its context (e.g. ``plant.GetMyContextFromRoot(root_context)``).
        ids: object ids (model-instance names); None = every free body's model instance.
    """
    if ids is None:
        ids = [plant.GetModelInstanceName(plant.get_body(b).model_instance())
               for b in plant.GetFloatingBaseBodies()]
    out = {}
    for oid in ids:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(oid))
        out[oid] = table_pose_cm(plant.EvalBodyPoseInWorld(plant_context, body))
    return out


def object_tilts_deg(plant, plant_context, ids) -> dict[str, float]:
    """How far each object's box leans from upright {id: degrees}: the angle between its body's z
    axis and world Z (0 standing, about 90 on its side). The table-frame poses hold no tilt
    (object_poses_cm); a toppled box there still gets a centre and a yaw."""
    out = {}
    for oid in ids:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(oid))
        z = plant.EvalBodyPoseInWorld(plant_context, body).rotation().matrix()[2, 2]
        out[oid] = float(np.degrees(np.arccos(np.clip(z, -1.0, 1.0))))
    return out


def table_pose_cm(X_WB) -> tuple[float, float, float]:
    """A body's world pose (RigidTransform) as its table-frame (x_cm, y_cm, yaw_deg)."""
    x, y = world_to_table_xy(*X_WB.translation()[:2])
    # Yaw of the body's x axis about world Z (boxes stay upright; a toppled box still gets a yaw).
    R = X_WB.rotation().matrix()
    yaw = yaw_world_to_table(float(np.arctan2(R[1, 0], R[0, 0])))
    return (float(x), float(y), float(yaw))


def object_heights_cm(plant, plant_context, ids) -> dict[str, float]:
    """Height of each object's centre above the table (cm): tells a toppled or sunk box."""
    out = {}
    for oid in ids:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(oid))
        out[oid] = float(plant.EvalBodyPoseInWorld(plant_context, body).translation()[2] * 100.0)
    return out


def _make_hand_force_system(plant, robot):
    from pydrake.common.value import Value
    from pydrake.multibody.plant import ContactResults
    from pydrake.systems.framework import LeafSystem

    hand_geoms = {arm: set(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(R.hand_body(arm), robot)))
                  for arm in ("left", "right")}
    hand_bodies = {arm: plant.GetBodyByName(R.hand_body(arm), robot).index() for arm in ("left", "right")}

    class HandContactForce(LeafSystem):
        """|net contact force| on each hand (N), from the plant's contact results: [left, right]."""

        def __init__(self):
            super().__init__()
            self._contacts = self.DeclareAbstractInputPort("contact_results", Value(ContactResults()))
            self.DeclareVectorOutputPort("hand_force", 2, self._calc)

        def _calc(self, context, output):
            results = self._contacts.Eval(context)
            f = {"left": np.zeros(3), "right": np.zeros(3)}
            for i in range(results.num_hydroelastic_contacts()):
                info = results.hydroelastic_contact_info(i)
                s = info.contact_surface()
                F = info.F_Ac_W().translational()
                for arm in f:
                    if s.id_M() in hand_geoms[arm]:
                        f[arm] += F
                    elif s.id_N() in hand_geoms[arm]:
                        f[arm] -= F
            for i in range(results.num_point_pair_contacts()):
                info = results.point_pair_contact_info(i)
                for arm in f:
                    if info.bodyB_index() == hand_bodies[arm]:
                        f[arm] += info.contact_force()
                    elif info.bodyA_index() == hand_bodies[arm]:
                        f[arm] -= info.contact_force()
            output.SetFromVector([np.linalg.norm(f["left"]), np.linalg.norm(f["right"])])

    return HandContactForce()


def MakeStation(scenario: StationScenario, meshcat=None):
    """Build the station Diagram (named "station") for ``scenario``; see the module docstring.

    Args:
        scenario: scene, time step, contact settings, seed, cameras on/off.
        meshcat: a pydrake.geometry.Meshcat to draw into, or None.
    Returns:
        The built Diagram. ``diagram.GetSubsystemByName("plant")`` is the MultibodyPlant; the
        robot's model instance is called "robot", each object's is its scene id.
    """
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.controllers import InverseDynamics
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import MatrixGain

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=scenario.time_step, contact_model=scenario.contact_model,
                             discrete_contact_approximation=scenario.contact_approximation),
        builder)
    robot, _, _ = add_robot_table_objects(plant, scenario.scene, scenario.friction_factors)
    plant.Finalize()
    plant.SetDefaultPositions(robot, np.array(home_positions()))

    # Gravity compensation on a robot-only plant (the robot is welded, so its gravity terms depend
    # on its own joints alone), mapped from generalized forces to actuators.
    control_plant = robot_only_plant()
    gravity = builder.AddNamedSystem(
        "gravity_compensation",
        InverseDynamics(control_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    to_actuation = builder.AddNamedSystem(
        "gravity_to_actuation", MatrixGain(control_plant.MakeActuationMatrix().T))
    builder.Connect(plant.get_state_output_port(robot), gravity.get_input_port_estimated_state())
    builder.Connect(gravity.get_output_port_generalized_force(), to_actuation.get_input_port())
    builder.Connect(to_actuation.get_output_port(), plant.get_actuation_input_port(robot))

    # The two paddles may come within a centimetre of each other in a two-arm push on a narrow
    # face; their contact is not part of any action (and would fire the force trigger).
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    hands = [GeometrySet(plant.GetCollisionGeometriesForBody(plant.GetBodyByName(R.hand_body(a), robot)))
             for a in R.ARMS]
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(*hands))

    hand_force = builder.AddNamedSystem("hand_force", _make_hand_force_system(plant, robot))
    builder.Connect(plant.get_contact_results_output_port(), hand_force.get_input_port())

    builder.ExportInput(plant.get_desired_state_input_port(robot), "robot.desired_state")
    builder.ExportOutput(plant.get_state_output_port(robot), "robot.state")
    builder.ExportOutput(hand_force.get_output_port(), "robot.hand_force")
    builder.ExportOutput(plant.get_state_output_port(), "plant.state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "plant.body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "plant.contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "scene_graph.query_object")

    if scenario.cameras:
        from diagrams.cameras import add_stereo_cameras

        for name, port in add_stereo_cameras(builder, plant, scene_graph).items():
            builder.ExportOutput(port, name)  # e.g. "left_eye.color_image"

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def finish_recording(meshcat, record_html: str | None = None) -> None:
    """End a Meshcat recording started with ``meshcat.StartRecording()``: publish it (the viewer's
    animation controls replay it) and, if ``record_html`` is given, save it as a standalone replay.
    """
    meshcat.StopRecording()
    meshcat.PublishRecording()
    if record_html is not None:
        with open(record_html, "w") as f:
            f.write(meshcat.StaticHtml())
