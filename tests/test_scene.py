import json

import numpy as np
import pytest

from relaff_drake import frames
from relaff_drake.scene import SceneError, footprint_corners, load_scene, load_scene_list, parse_scene


def scene(*objects, **extra):
    return {"frame": "table", "objects": list(objects), **extra}


def test_paper_scene_loads_with_palette_colours():
    s = parse_scene(scene(
        {"id": "o1", "model": "sprism_a", "x": -22.3, "y": 37.5},
        {"id": "o2", "model": "bprism_a", "x": -10.5, "y": 43.2},
        {"id": "o3", "model": "bprism_b", "x": 9.6, "y": 41.5, "color": [0.1, 0.3, 0.9]},
    ))
    assert [o.shape for o in s.objects] == ["sprism", "bprism", "bprism"]
    assert s.objects[2].color == (0.1, 0.3, 0.9)
    assert s.objects[0].color != s.objects[1].color


@pytest.mark.parametrize("obj, message", [
    ({"id": "O1", "model": "sprism_a", "x": 0, "y": 40}, "not a lowercase identifier"),
    ({"id": "o1", "model": "cube", "x": 0, "y": 40}, "unknown model 'cube'"),
    ({"id": "o1", "model": "sprism_a", "x": "0", "y": 40}, "x must be a finite number"),
    ({"id": "o1", "model": "sprism_a", "x": 0}, "missing field 'y'"),
    ({"id": "o1", "model": "sprism_a", "x": 80, "y": 40}, "lies off the table"),
    ({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "colour": [1, 0, 0]}, "unknown field"),
    ({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "color": [2, 0, 0]}, "color must be"),
    # perception could not segment it: refused here, not when the loop starts
    ({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "color": [0.6, 0.58, 0.52]}, "too grey or dark"),
    ({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "color": [0.1, 0.1, 0.15]}, "too grey or dark"),
])
def test_bad_objects_are_refused_naming_the_reason(obj, message):
    with pytest.raises(SceneError, match=message):
        parse_scene(scene(obj), "s.json")


def test_repeated_id_and_overlap_are_refused():
    with pytest.raises(SceneError, match="'o1': id repeats"):
        parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40},
                          {"id": "o1", "model": "sprism_a", "x": 10, "y": 40}))
    with pytest.raises(SceneError, match="'o2': overlaps object 'o1'"):
        parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40},
                          {"id": "o2", "model": "sprism_a", "x": 3, "y": 40}))
    # touching is allowed: sprism is 4 cm wide in x
    parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40},
                      {"id": "o2", "model": "sprism_a", "x": 4, "y": 40}))


def test_two_objects_of_one_colour_are_refused():
    # perception tells objects apart by colour alone: the same (or a nearly the same) hue twice
    # would let it swap them; a palette colour given explicitly to another object counts too
    from relaff_drake.catalogue import palette_color

    with pytest.raises(SceneError, match=r"'o2': its color .* 0.0 degrees of hue from object 'o1'"):
        parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "color": [0.8, 0.1, 0.1]},
                          {"id": "o2", "model": "bprism_a", "x": 10, "y": 40, "color": [0.9, 0.2, 0.2]}))
    with pytest.raises(SceneError, match="'o2': its color"):
        parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40},
                          {"id": "o2", "model": "bprism_a", "x": 10, "y": 40, "color": list(palette_color(0))}))
    # 10 degrees of hue apart is enough
    parse_scene(scene({"id": "o1", "model": "sprism_a", "x": 0, "y": 40, "color": [0.9, 0.09, 0.09]},
                      {"id": "o2", "model": "bprism_a", "x": 10, "y": 40, "color": [0.9, 0.24, 0.09]}))


def test_yaw_turns_the_footprint_ccw_from_above():
    # A lbar (27 x 6) turned 90 degrees lies along y.
    c = footprint_corners(0, 40, 27, 6, 90)
    assert np.ptp(c[:, 0]) == pytest.approx(6) and np.ptp(c[:, 1]) == pytest.approx(27)
    # CCW from above moves the far end (+y) towards the robot's left (+x in the table frame).
    tip = footprint_corners(0, 0, 0.0, 2.0, 10)[2]
    assert tip[0] > 0


def test_frames_round_trip_and_mirror():
    X, Y = frames.table_to_world_xy(10.0, 35.0)
    assert (X, Y) == (-0.1, 0.35)  # robot's left is world -X
    assert frames.world_to_table_xy(X, Y) == pytest.approx((10.0, 35.0))
    pts = frames.world_to_table_point(np.array([[0.1, 0.2, 0.03], [0, 0, 0]]))
    assert pts[0] == pytest.approx([-10, 20, 3])


def test_scene_list_names_the_bad_index(tmp_path):
    good = scene({"id": "o1", "model": "lbar", "x": 0, "y": 40}, goal=1)
    bad = scene({"id": "o1", "model": "lbar", "x": 0, "y": 40}, goal=7)
    p = tmp_path / "list.json"
    p.write_text(json.dumps([good, bad]))
    with pytest.raises(SceneError, match=r"list.json\[1\]: goal must be one of"):
        load_scene_list(p)
    p.write_text("[1,")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(p)
