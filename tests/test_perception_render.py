"""Perception on scenes rendered by RenderEngineVtk (the camera rig), with known truth.

Each render costs ~0.2-0.4 s; renders are shared by module-scoped fixtures.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from diagrams import camera_rig, cameras  # noqa: E402
from perception.box_fit import box_corners_W, silhouette  # noqa: E402
from perception.pipeline import StereoPerceiver, expected_size_cm  # noqa: E402
from relaff_drake.frames import world_to_table_point  # noqa: E402
from relaff_drake.observation import (FLAG_BORDER, FLAG_MERGED, FLAG_MISSING, FLAG_OCCLUDED,  # noqa: E402
                                      FLAG_ONE_EYE)
from relaff_drake.scene import parse_scene  # noqa: E402

FIVE = {"objects": [
    {"id": "a", "model": "sprism_a", "x": -10, "y": 30},
    {"id": "b", "model": "bprism_a", "x": 10, "y": 45, "yaw_deg": 20},
    {"id": "c", "model": "lbar", "x": 0, "y": 58},
    {"id": "d", "model": "sprism_b", "x": 22, "y": 25, "yaw_deg": -10},
    {"id": "e", "model": "bprism_b", "x": -25, "y": 50},
]}
# Spread over the workspace, none touching another: for the bias test.
SPREAD = [
    {"objects": [{"id": f"o{i}", "model": m, "x": x, "y": y, "yaw_deg": yaw}
                 for i, (m, x, y, yaw) in enumerate(objs)]}
    for objs in (
        [("sprism_a", -25, 25, 5), ("bprism_b", 0, 28, -8), ("sprism_b", 25, 24, 12), ("lbar", -5, 55, 3)],
        [("bprism_a", -22, 45, -15), ("sprism_a", 2, 42, 20), ("bprism_b", 24, 46, 0), ("sprism_b", -8, 22, -3)],
        [("sprism_b", -28, 58, 0), ("sprism_a", 28, 58, -20), ("bprism_a", 10, 30, 10), ("bprism_b", -12, 34, 6)],
    )
]


def _perceive(scene_dict, colours=None, same_colour=None):
    scene = parse_scene(scene_dict)
    if same_colour is not None:
        # A scene file cannot give two objects one hue (relaff_drake/scene.py refuses it, as
        # docs/scene-format.md asks); the perceiver, told such colours directly, must still flag
        # what it cannot tell apart. So those objects are painted one colour after parsing.
        scene = dataclasses.replace(scene, objects=tuple(
            dataclasses.replace(o, color=tuple(same_colour[o.id])) if o.id in same_colour else o
            for o in scene.objects))
    images = camera_rig.render(scene)
    colours = colours or {o.id: o.color for o in scene.objects}
    return scene, images, StereoPerceiver(images.rig, colours).perceive(images.left_rgb, images.right_rgb)


@pytest.fixture(scope="module")
def five():
    return _perceive(FIVE)


@pytest.fixture(scope="module")
def spread():
    return [_perceive(s) for s in SPREAD]


def test_vtk_principal_point_is_half_a_pixel_off_camera_info(five):
    """The rendered mask's centroid matches the projected silhouette with intrinsics(), and is
    0.5 px off with CameraInfo's own principal point (docs/field-notes.md, re-measured)."""
    scene, images, _ = five
    o = scene.object("a")
    mask = images.left_label == images.labels["a"]
    vs, us = np.nonzero(mask)
    centroid = np.array([us.mean(), vs.mean()])
    poly = silhouette(images.rig.left, box_corners_W(o.x, o.y, o.yaw_deg, o.size_cm))
    a = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]) / 2
    cx = np.sum((poly[:, 0] + np.roll(poly[:, 0], -1)) * (poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])) / (6 * a)
    cy = np.sum((poly[:, 1] + np.roll(poly[:, 1], -1)) * (poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])) / (6 * a)
    assert np.all(np.abs(centroid - [cx, cy]) < 0.1)
    info = np.array(cameras.camera_info().intrinsic_matrix())
    assert abs(info[0, 2] - images.rig.left.K[0, 2] - 0.5) < 1e-9


def test_both_eyes_see_the_whole_workspace():
    rig = cameras.stereo_rig_from_poses()
    from relaff_drake.frames import table_to_world_point

    for x in (-36, 0, 36):
        for y in (14, 40, 66):
            for z in (0, 9):
                for cam in (rig.left, rig.right):
                    assert cam.in_image(cam.project(table_to_world_point(x, y, z)), margin=10)


def test_centre_shape_and_size_on_a_rendered_scene(five):
    scene, _, result = five
    for o in scene.objects:
        seen = result.object(o.id)
        assert seen.shape == o.shape, o.id
        assert math.hypot(seen.x - o.x, seen.y - o.y) < 0.3, o.id
        if not seen.flags:  # an occluded object looks shorter
            assert abs(seen.size_cm - expected_size_cm(o.model)) < 2.5, o.id
        assert seen.yaw_deg == pytest.approx(o.yaw_deg, abs=2.0)
        assert seen.landmarks["left"][0] > seen.x > seen.landmarks["right"][0]
        assert seen.landmarks["near"][1] < seen.y
    assert result.object("c").flags == (FLAG_OCCLUDED,)  # the bar behind b
    assert all(not result.object(i).flags for i in "abde")


def test_biases_are_corrected_not_tuned(spread):
    """The triangulated region centroid sits in front of the body centre (negative y); the
    table-plane fit's signed errors average out near zero."""
    fit_err, centroid_err = [], []
    for scene, _, result in spread:
        for o in scene.objects:
            seen = result.object(o.id)
            fit_err.append((seen.x - o.x, seen.y - o.y))
            c = world_to_table_point(result.centroid_W[o.id])
            centroid_err.append((c[0] - o.x, c[1] - o.y))
    fit_err, centroid_err = np.array(fit_err), np.array(centroid_err)
    assert np.mean(centroid_err[:, 1]) < -0.2
    assert np.all(np.abs(fit_err.mean(axis=0)) < 0.05)
    assert np.median(np.hypot(*fit_err.T)) < 0.1


def test_border_and_one_eye_objects_are_flagged():
    scene, _, result = _perceive({"objects": [
        {"id": "a", "model": "sprism_a", "x": 46, "y": 9},
        {"id": "b", "model": "sprism_b", "x": 0, "y": 40},
    ]})
    a = result.object("a")
    assert FLAG_BORDER in a.flags and FLAG_ONE_EYE in a.flags
    assert a.sigma_cm > result.object("b").sigma_cm
    assert result.object("b").flags == ()


def test_touching_same_colour_objects_are_flagged_merged():
    red = [0.9, 0.1, 0.1]
    scene, _, result = _perceive({"objects": [
        {"id": "a", "model": "sprism_a", "x": 0, "y": 40},
        {"id": "b", "model": "sprism_a", "x": 4, "y": 40},
        {"id": "c", "model": "bprism_a", "x": -20, "y": 35},
    ]}, same_colour={"a": red, "b": red})
    assert FLAG_MERGED in result.object("a").flags and FLAG_MERGED in result.object("b").flags
    # One region for both: one of them is reported there, the other missing; nothing is silent.
    assert sorted(result.object(i).x is None for i in "ab") == [False, True]
    assert FLAG_MERGED not in result.object("c").flags


def test_apart_same_colour_objects_are_both_found():
    red = [0.9, 0.1, 0.1]
    scene, _, result = _perceive({"objects": [
        {"id": "a", "model": "sprism_a", "x": -15, "y": 40},
        {"id": "b", "model": "sprism_a", "x": 15, "y": 40},
    ]}, same_colour={"a": red, "b": red})
    seen = sorted((result.object(i).x for i in "ab"))
    assert seen == pytest.approx([-15, 15], abs=0.3)  # which id is which cannot be told by colour
    assert all(FLAG_MERGED not in result.object(i).flags for i in "ab")


def test_partly_occluded_object_is_flagged_and_still_located():
    scene, _, result = _perceive({"objects": [
        {"id": "front", "model": "bprism_a", "x": 0, "y": 30, "yaw_deg": 90},
        {"id": "back", "model": "sprism_b", "x": 0, "y": 38},
    ]})
    back = result.object("back")
    assert FLAG_OCCLUDED in back.flags
    assert math.hypot(back.x - 0, back.y - 38) < 1.5
    assert back.sigma_cm > result.object("front").sigma_cm or FLAG_OCCLUDED in result.object("front").flags


def test_a_hidden_object_is_reported_missing(five):
    """An object the robot was told about but that nothing in the images shows: missing, no crash."""
    scene, images, _ = five
    colours = {o.id: o.color for o in scene.objects}
    colours["ghost"] = (0.55, 0.1, 0.9)  # a violet no rendered object has
    result = StereoPerceiver(images.rig, colours).perceive(images.left_rgb, images.right_rgb)
    ghost = result.object("ghost")
    assert ghost.x is None and ghost.flags == (FLAG_MISSING,)
    assert result.object("a").x == pytest.approx(-10, abs=0.3)


def test_an_object_seen_by_one_eye_only_is_placed_with_the_table_plane(five):
    scene, images, _ = five
    right = images.right_rgb.copy()
    right[images.right_label == images.labels["a"]] = (166, 157, 142)  # paint a out of the right eye
    result = StereoPerceiver(images.rig, {o.id: o.color for o in scene.objects}).perceive(images.left_rgb, right)
    a = result.object("a")
    assert FLAG_ONE_EYE in a.flags
    assert math.hypot(a.x + 10, a.y - 30) < 0.5


def test_perceive_cli_json_and_images(tmp_path, capsys):
    from relaff_drake.cli import main

    path = tmp_path / "scene.json"
    path.write_text(json.dumps(FIVE))
    assert main(["perceive", str(path), "--rig", "--json", "--save-images", str(tmp_path / "img")]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = {"id", "shape_true", "shape_seen", "x_true", "y_true", "x_seen", "y_seen", "size_seen", "flags"}
    assert [set(o) for o in out["objects"]] == [keys] * 5
    a = out["objects"][0]
    assert a["id"] == "a" and a["shape_seen"] == "sprism" and abs(a["x_seen"] + 10) < 0.3
    for name in ("left", "right", "segmentation", "disparity"):
        assert (tmp_path / "img" / f"{name}.png").stat().st_size > 1000


def test_perceive_cli_refuses_a_bad_scene(tmp_path, capsys):
    from relaff_drake.cli import main

    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"objects": [{"id": "a", "model": "cube", "x": 0, "y": 40}]}))
    assert main(["perceive", str(path), "--rig"]) == 2
    assert "unknown model 'cube'" in capsys.readouterr().err


def test_stereo_perception_system_on_fixed_images(five):
    """The LeafSystem's output for fixed image inputs is the pipeline's list of objects."""
    from pydrake.systems.sensors import ImageRgba8U

    from perception.stereo_perception_system import StereoPerception

    scene, images, _ = five
    system = StereoPerception(images.rig, {o.id: o.color for o in scene.objects})
    context = system.CreateDefaultContext()
    for port, rgb in ((system.left_image_input_port(), images.left_rgb),
                      (system.right_image_input_port(), images.right_rgb)):
        image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
        image.mutable_data[:, :, :3] = rgb
        image.mutable_data[:, :, 3] = 255
        port.FixValue(context, image)
    objects = system.observed_objects_output_port().Eval(context)
    assert [o.id for o in objects] == [o.id for o in scene.objects]
    for o in scene.objects:
        seen = next(s for s in objects if s.id == o.id)
        assert seen.shape == o.shape and math.hypot(seen.x - o.x, seen.y - o.y) < 0.3
    assert system.result(context).timings_ms["total"] > 0


def test_stereo_perception_in_the_station():
    """Wired to the station's eyes (robot, table and all): the same objects, through the diagram."""
    station_module = pytest.importorskip("diagrams.station")
    from pydrake.systems.framework import DiagramBuilder

    scene = parse_scene({"objects": FIVE["objects"][:3]})
    builder = DiagramBuilder()
    station = builder.AddSystem(station_module.MakeStation(station_module.StationScenario(scene, cameras=True)))
    perception = cameras.add_stereo_perception(builder, station, {o.id: o.color for o in scene.objects})
    builder.ExportOutput(perception.observed_objects_output_port(), "observed_objects")
    diagram = builder.Build()
    objects = diagram.GetOutputPort("observed_objects").Eval(diagram.CreateDefaultContext())
    for o in scene.objects:
        seen = next(s for s in objects if s.id == o.id)
        assert seen.shape == o.shape and math.hypot(seen.x - o.x, seen.y - o.y) < 0.5, o.id


def test_perceive_cli_builds_the_station(tmp_path, capsys):
    """Without --rig the command renders the station's own eyes (robot, table and all)."""
    pytest.importorskip("diagrams.station")
    from relaff_drake.cli import main

    path = tmp_path / "scene.json"
    path.write_text(json.dumps({"objects": FIVE["objects"][:2]}))
    assert main(["perceive", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["id", "shape", "true"]
    rows = {line.split()[0]: line.split() for line in lines[1:3]}
    assert rows["a"][1:3] == ["sprism", "sprism"] and rows["b"][1:3] == ["bprism", "bprism"]
    assert float(rows["a"][7]) < 0.3 and float(rows["b"][7]) < 0.3  # the error column, cm
    assert lines[-1].startswith("perception ms:")
