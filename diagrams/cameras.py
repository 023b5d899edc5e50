"""The robot's two eyes: RgbdSensor colour cameras on the head, rendered with RenderEngineVtk.

Intrinsics (both eyes): 640 x 480 pixels, 65 degrees vertical field of view (fx = fy = 376.72 px,
horizontal field of view 80.7 degrees), principal point (319, 239) as rendered (see the VTK pitfall
below), no distortion. Eyes 68 mm apart, parallel (the images come rectified).

Where the eyes look from (a recommendation for the robot model; ``eye_poses_from_head`` computes it):
the midpoint between the eyes at table (x, y, z) = (0, -5, 55) cm, pitched 55 degrees down. From there
both eyes see the whole workspace of docs/scene-format.md (x in [-30, 30], y in [20, 60] cm) with margin:
every point with x in [-36, 36], y in [14, 66] cm and height 0 to 9 cm lies >= 14 px inside both
images (so an object whose centre is in the workspace is seen whole, up to lbars near the side edges).

Eye frames: ``left_eye`` and ``right_eye`` are *optical* frames (Drake's camera convention, which is
OpenCV's): +z out of the lens, +x to the image's right, +y to the image's bottom. A robot model whose
eye frames follow another convention passes ``X_EC`` (the optical frame in the eye frame).

VTK pitfall (docs/field-notes.md, re-measured here: see tests/test_perception_render.py): the renderer
behaves as if the principal point were 0.5 px smaller in both coordinates than ``CameraInfo`` says;
``intrinsics()`` returns the K that matches the rendered pixels.
"""

from __future__ import annotations

import math

import numpy as np

from models.robot import EYE_BASELINE_M, EYE_PITCH_DEG, eye_rotation_W
from perception.camera import PinholeCamera, StereoRig
from relaff_drake.frames import table_to_world_point

IMAGE_WIDTH = 640
IMAGE_HEIGHT = 480
FOV_Y_DEG = 65.0
EYE_NAMES = ("left_eye", "right_eye")
RENDERER_NAME = "relaff_vtk"
# Recommended head: eye midpoint in the table frame (cm) and pitch down from horizontal (degrees).
# The pitch and the eyes' baseline are the robot model's (models/robot.py), so the camera rig without
# a robot sees what the robot's eyes see; the midpoint is models.robot.EYES_MIDPOINT_W in cm.
HEAD_EYES_MIDPOINT_CM = (0.0, -5.0, 55.0)
HEAD_PITCH_DEG = EYE_PITCH_DEG
# The VTK renderer's principal point, relative to CameraInfo's (see the module docstring).
VTK_PRINCIPAL_POINT_SHIFT_PX = -0.5
CLIPPING_M = (0.05, 5.0)


def camera_info():
    """Drake's CameraInfo of each eye."""
    from pydrake.systems.sensors import CameraInfo

    return CameraInfo(IMAGE_WIDTH, IMAGE_HEIGHT, math.radians(FOV_Y_DEG))


def intrinsics() -> np.ndarray:
    """K (3x3) that matches the pixels RenderEngineVtk draws (principal point corrected)."""
    K = np.array(camera_info().intrinsic_matrix(), dtype=float)
    K[0, 2] += VTK_PRINCIPAL_POINT_SHIFT_PX
    K[1, 2] += VTK_PRINCIPAL_POINT_SHIFT_PX
    return K


def eye_poses_from_head(midpoint_cm=HEAD_EYES_MIDPOINT_CM, pitch_deg=HEAD_PITCH_DEG) -> dict:
    """World poses X_WE (4x4, metres) of the two optical eye frames for a head looking forward-down.

    Args:
        midpoint_cm: the point between the eyes, table frame (x, y, z) cm.
        pitch_deg: how far the optical axes point below the horizontal.
    Returns:
        {"left_eye": X_WE, "right_eye": X_WE}; the left eye sits at the robot's left (table +x).
    """
    R = eye_rotation_W(pitch_deg)  # looking away from the robot, down; image right = world +X
    mid = table_to_world_point(*midpoint_cm)
    poses = {}
    for name, side in zip(EYE_NAMES, (+1.0, -1.0)):
        X = np.eye(4)
        X[:3, :3] = R
        X[:3, 3] = mid + table_to_world_point(side * EYE_BASELINE_M * 50.0, 0.0)  # +-3.4 cm in x
        poses[name] = X
    return poses


def render_engine_params():
    """VTK parameters: a room-like light set so that every face of a box keeps its hue.

    Drake's default single headlight leaves faces seen at a grazing angle almost black, and black
    has no hue to segment; a soft light from above and two from the sides keep them coloured.
    """
    from pydrake.geometry import LightParameter, RenderEngineVtkParams

    lights = [
        LightParameter(type="directional", frame="camera", direction=[0, 0, 1], intensity=0.45),
        LightParameter(type="directional", frame="world", direction=[0.2, 0.6, -1.0], intensity=0.45),
        LightParameter(type="directional", frame="world", direction=[1.0, 0.3, -0.4], intensity=0.3),
        LightParameter(type="directional", frame="world", direction=[-1.0, 0.3, -0.4], intensity=0.3),
    ]
    return RenderEngineVtkParams(lights=lights)


def _color_and_depth_cameras(X_EC):
    from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                                  RenderCameraCore)

    core = RenderCameraCore(RENDERER_NAME, camera_info(), ClippingRange(*CLIPPING_M), X_EC)
    return ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(CLIPPING_M[0] + 0.01, CLIPPING_M[1] - 0.01))


class StereoCameraPorts(dict):
    """The eyes' output ports by exported name ("left_eye.color_image", ...), iterable as a dict of
    ports to export; ``sensors`` holds the two RgbdSensor systems by eye name."""

    def __init__(self, ports: dict, sensors: dict):
        super().__init__(ports)
        self.sensors = sensors


def add_stereo_cameras(builder, plant, scene_graph, head_body: str = "head", X_EC=None) -> StereoCameraPorts:
    """Register a RenderEngineVtk and add the two eye cameras on the robot's head.

    Args:
        builder: the DiagramBuilder holding ``plant`` and ``scene_graph``.
        plant: a MultibodyPlant (not yet finalized or finalized) with body ``head_body`` and frames
            ``left_eye`` / ``right_eye`` fixed to it.
        scene_graph: the plant's SceneGraph.
        head_body: the name of the head body.
        X_EC: the optical frame in each eye frame (a RigidTransform); identity by default.
    Returns:
        StereoCameraPorts: {"left_eye.color_image": OutputPort, "right_eye.color_image": ..., plus
        "<eye>.depth_image" and "<eye>.label_image" (ground truth, for tests only)}, with
        ``.sensors`` = {"left_eye": RgbdSensor, "right_eye": RgbdSensor}.
    """
    from pydrake.geometry import MakeRenderEngineVtk
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import RgbdSensor

    if not scene_graph.HasRenderer(RENDERER_NAME):
        scene_graph.AddRenderer(RENDERER_NAME, MakeRenderEngineVtk(render_engine_params()))
    X_EC = RigidTransform() if X_EC is None else X_EC
    body = plant.GetBodyByName(head_body)
    parent_id = plant.GetBodyFrameIdOrThrow(body.index())
    color_camera, depth_camera = _color_and_depth_cameras(X_EC)
    sensors, ports = {}, {}
    for name in EYE_NAMES:
        frame = plant.GetFrameByName(name, body.model_instance())
        if frame.body().index() != body.index():
            raise ValueError(f"frame {name!r} is not fixed to body {head_body!r}")
        X_BE = frame.GetFixedPoseInBodyFrame()
        sensor = builder.AddSystem(RgbdSensor(parent_id, X_BE, color_camera, depth_camera))
        sensor.set_name(f"{name}_camera")
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        sensors[name] = sensor
        ports[f"{name}.color_image"] = sensor.color_image_output_port()
        ports[f"{name}.depth_image"] = sensor.depth_image_32F_output_port()
        ports[f"{name}.label_image"] = sensor.label_image_output_port()
    return StereoCameraPorts(ports, sensors)


def stereo_rig(plant, plant_context, head_body: str = "head", X_EC=None) -> StereoRig:
    """The two eyes as perception's PinholeCameras, posed from the robot's own head kinematics.

    Args:
        plant: the MultibodyPlant with the head and its eye frames.
        plant_context: the plant's context (the head pose is read from it: the robot knows it).
        head_body: the name of the head body.
        X_EC: as in ``add_stereo_cameras``.
    """
    from pydrake.math import RigidTransform

    X_EC = RigidTransform() if X_EC is None else X_EC
    body = plant.GetBodyByName(head_body)
    K = intrinsics()
    eyes = []
    for name in EYE_NAMES:
        frame = plant.GetFrameByName(name, body.model_instance())
        X_WC = frame.CalcPoseInWorld(plant_context) @ X_EC
        eyes.append(PinholeCamera(K, X_WC.GetAsMatrix4(), IMAGE_WIDTH, IMAGE_HEIGHT))
    return StereoRig(*eyes)


def stereo_rig_from_poses(poses: dict | None = None) -> StereoRig:
    """The two eyes as PinholeCameras from optical-frame world poses (default: the recommended head)."""
    poses = eye_poses_from_head() if poses is None else poses
    K = intrinsics()
    return StereoRig(*(PinholeCamera(K, np.asarray(poses[n], float), IMAGE_WIDTH, IMAGE_HEIGHT)
                       for n in EYE_NAMES))


def add_stereo_perception(builder, station, colours: dict, plant_context=None):
    """Add a StereoPerception fed by the station's exported eye images.

    Args:
        builder: the DiagramBuilder that holds ``station`` (a Diagram built with cameras on).
        station: the station Diagram; its subsystem "plant" has the head and eye frames.
        colours: object id -> RGB in [0, 1] (the robot knows ids and colours, not positions).
        plant_context: where to read the head pose from (default: the plant's default context;
            the head is fixed to the torso, so that is where it always is).
    Returns:
        The StereoPerception system (named "stereo_perception"); its output "observed_objects"
        is the list of relaff_drake.observation.ObservedObject.
    """
    from perception.stereo_perception_system import StereoPerception

    plant = station.GetSubsystemByName("plant")
    context = plant.CreateDefaultContext() if plant_context is None else plant_context
    perception = builder.AddSystem(StereoPerception(stereo_rig(plant, context), colours))
    builder.Connect(station.GetOutputPort("left_eye.color_image"), perception.left_image_input_port())
    builder.Connect(station.GetOutputPort("right_eye.color_image"), perception.right_image_input_port())
    return perception
