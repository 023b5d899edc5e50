"""A small camera rig: a table, a scene's boxes and the two eyes on a fixed head (no robot, no physics).

Perception's tests and benchmark render scenes with it; ``relaff perceive`` uses it when the full
station (diagrams/station.py) is not installed. The boxes are welded at the scene's poses: only
their looks matter here. Colours, sizes and the table come from relaff_drake/catalogue.py and the
scene; every pose goes through relaff_drake/frames.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diagrams import cameras
from relaff_drake.catalogue import TABLE_THICKNESS_CM, TABLE_X_CM, TABLE_Y_CM
from relaff_drake.frames import table_to_world_point, yaw_table_to_world
from relaff_drake.scene import Scene

# A pale wood, low in saturation so that no object colour is confused with it.
TABLE_RGBA = (0.78, 0.72, 0.62, 1.0)


@dataclass
class RigImages:
    """One rendered frame pair, plus ground truth only tests and the benchmark may read."""

    left_rgb: np.ndarray   # (H, W, 3) uint8
    right_rgb: np.ndarray
    left_label: np.ndarray  # (H, W) int: body index of the plant per pixel (ground truth)
    right_label: np.ndarray
    labels: dict  # object id -> label value in the label images
    rig: "object"  # perception.camera.StereoRig


def build_rig(scene: Scene, eye_poses: dict | None = None):
    """A Diagram rendering ``scene`` from the two eyes.

    Args:
        scene: the objects to place (table frame, cm).
        eye_poses: world poses (4x4) of the optical eye frames; default cameras.eye_poses_from_head().
    Returns:
        (diagram, plant, ports, labels): ``ports`` maps "<eye>.<signal>" to the diagram's exported
        output port names; ``labels`` maps object ids to their label-image value.
    """
    from pydrake.geometry import Box
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    eye_poses = cameras.eye_poses_from_head() if eye_poses is None else eye_poses
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    plant.set_name("plant")

    def add_box(name, size_m, X_WB, rgba):
        body = plant.AddRigidBody(name, SpatialInertia.SolidBoxWithMass(1.0, *size_m))
        plant.RegisterVisualGeometry(body, RigidTransform(), Box(*size_m), name + "_visual", np.array(rgba))
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
        return body

    tx, ty = (TABLE_X_CM[1] - TABLE_X_CM[0]) / 100, (TABLE_Y_CM[1] - TABLE_Y_CM[0]) / 100
    t = TABLE_THICKNESS_CM / 100
    centre = table_to_world_point(sum(TABLE_X_CM) / 2, sum(TABLE_Y_CM) / 2, -TABLE_THICKNESS_CM / 2)
    add_box("table", (tx, ty, t), RigidTransform(centre), TABLE_RGBA)

    labels = {}
    for o in scene.objects:
        sx, sy, sz = (v / 100 for v in o.size_cm)
        X_WB = RigidTransform(RotationMatrix.MakeZRotation(yaw_table_to_world(o.yaw_deg)),
                              table_to_world_point(o.x, o.y, o.size_cm[2] / 2))
        body = add_box(o.id, (sx, sy, sz), X_WB, (*o.color, 1.0))
        labels[o.id] = int(body.index())

    # The head: a body without geometry, welded at the eyes' midpoint; eye frames fixed to it.
    head = plant.AddRigidBody("head", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    mid = (eye_poses["left_eye"][:3, 3] + eye_poses["right_eye"][:3, 3]) / 2
    X_WH = RigidTransform(mid)
    plant.WeldFrames(plant.world_frame(), head.body_frame(), X_WH)
    for name in cameras.EYE_NAMES:
        X_HE = X_WH.inverse() @ RigidTransform(eye_poses[name])
        plant.AddFrame(FixedOffsetFrame(name, head.body_frame(), X_HE))
    plant.Finalize()

    cams = cameras.add_stereo_cameras(builder, plant, scene_graph)
    ports = {}
    for port_name, port in cams.items():
        builder.ExportOutput(port, port_name)
        ports[port_name] = port_name
    diagram = builder.Build()
    diagram.set_name("camera_rig")
    return diagram, plant, ports, labels


def render(scene: Scene, eye_poses: dict | None = None) -> RigImages:
    """Render both eyes of the rig for ``scene`` (about 0.1-0.3 s including the build)."""
    diagram, plant, _, labels = build_rig(scene, eye_poses)
    context = diagram.CreateDefaultContext()

    def out(name):
        return diagram.GetOutputPort(name).Eval(context).data

    rig = cameras.stereo_rig(plant, plant.GetMyContextFromRoot(context))
    return RigImages(
        left_rgb=np.array(out("left_eye.color_image")[:, :, :3]),
        right_rgb=np.array(out("right_eye.color_image")[:, :, :3]),
        left_label=np.array(out("left_eye.label_image")[:, :, 0]),
        right_label=np.array(out("right_eye.label_image")[:, :, 0]),
        labels=labels, rig=rig,
    )
