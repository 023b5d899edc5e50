"""Perception's pieces without Drake: camera geometry, segmentation, the box fit on synthetic
silhouettes, the paper's size with its 2/sqrt(3) correction, landmarks, the observation record."""

import math

import numpy as np
import pytest

from perception import segmentation as seg
from perception.box_fit import (box_corners_W, eye_evidence, fit_box, signed_distance, silhouette,
                                silhouette_mask)
from perception.camera import PinholeCamera, StereoRig
from perception.landmarks import landmarks
from perception.pipeline import expected_size_cm, shape_from_size
from perception.size_shape import ELLIPSE_TO_RECTANGLE, moment_ellipse, paper_size_cm
from perception.stereo import check_rectified, points_from_disparity, triangulate
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.frames import table_to_world_point, world_to_table_point
from relaff_drake.observation import FLAG_MISSING, ObservedObject
from relaff_drake.scene import footprint_corners


def _eyes(pitch_deg=55.0, mid=(0.0, -0.05, 0.55), f=376.7, w=640, h=480) -> StereoRig:
    """Two parallel eyes looking forward-down, like diagrams/cameras.py (no Drake needed)."""
    p = math.radians(pitch_deg)
    z = np.array([0.0, math.cos(p), -math.sin(p)])
    x = np.array([1.0, 0.0, 0.0])
    R = np.column_stack([x, np.cross(z, x), z])
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    eyes = []
    for dx in (-0.034, 0.034):  # left eye at world -X (the robot's left)
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R, np.array(mid) + [dx, 0, 0]
        eyes.append(PinholeCamera(K, X, w, h))
    return StereoRig(*eyes)


RIG = _eyes()


def test_project_and_backproject_round_trip():
    p = table_to_world_point(10.0, 40.0, 0.0)
    uv = RIG.left.project(p)
    assert RIG.left.in_image(uv)
    back = RIG.left.backproject_to_plane(uv[None], 0.0)[0]
    assert np.allclose(back, p, atol=1e-9)


def test_triangulate_recovers_a_point():
    p = table_to_world_point(-12.0, 33.0, 4.0)
    got = triangulate(RIG, RIG.left.project(p)[None], RIG.right.project(p)[None])[0]
    assert np.allclose(got, p, atol=1e-6)


def test_disparity_to_point_is_the_inverse_of_projection():
    check_rectified(RIG)
    p = table_to_world_point(5.0, 50.0, 3.0)
    uv_l, uv_r = RIG.left.project(p), RIG.right.project(p)
    d = uv_l[0] - uv_r[0]
    assert d > 0 and abs(uv_l[1] - uv_r[1]) < 1e-9
    assert np.allclose(points_from_disparity(RIG, uv_l[None], np.array([d]))[0], p, atol=1e-9)


def test_rectification_is_checked():
    tilted = StereoRig(RIG.left, _eyes(pitch_deg=50.0).right)
    with pytest.raises(ValueError, match="rectified"):
        check_rectified(tilted)


def test_box_corners_match_the_scene_footprint():
    corners = box_corners_W(3.0, 40.0, 25.0, (4.0, 8.0, 8.0))
    fp = footprint_corners(3.0, 40.0, 4.0, 8.0, 25.0)
    assert np.allclose(world_to_table_point(corners[:4])[:, :2], fp)
    assert np.allclose(corners[4:, 2], 0.08) and np.allclose(corners[:4, 2], 0.0)


def test_signed_distance_inside_negative_outside_positive():
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    d = signed_distance(np.array([[5.0, 5.0], [12.0, 5.0], [5.0, -3.0]]), square)
    assert np.allclose(d, [-5.0, 2.0, 3.0])
    assert np.allclose(signed_distance(np.array([[12.0, 5.0]]), square[::-1]), [2.0])  # either orientation


def _synthetic_region(cam, x, y, yaw, dims):
    """The pixel mask a renderer would draw for a box (pixel centres inside the silhouette)."""
    poly = silhouette(cam, box_corners_W(x, y, yaw, dims))
    h, w = cam.height, cam.width
    u0, v0 = np.floor(poly.min(axis=0)).astype(int) - 2
    u1, v1 = np.ceil(poly.max(axis=0)).astype(int) + 2
    uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    pts = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    inside = signed_distance(pts, poly) < 0
    mask = np.zeros((h, w), np.uint8)
    sel = pts[inside].astype(int)
    mask[sel[:, 1], sel[:, 0]] = 1
    return mask


@pytest.mark.parametrize("model,x,y,yaw", [("sprism_a", -10.0, 30.0, 0.0), ("bprism_b", 12.0, 48.0, 18.0),
                                           ("lbar", 0.0, 55.0, -7.0)])
def test_box_fit_finds_the_centre_on_the_table(model, x, y, yaw):
    dims = CATALOGUE[model].size_cm
    evidence = []
    for cam in (RIG.left, RIG.right):
        mask = _synthetic_region(cam, x, y, yaw, dims)
        evidence.append(eye_evidence(cam, mask, np.zeros_like(mask)))
    fit = fit_box(evidence, dims, (x + 1.5, y - 1.5, 0.0))  # start off by 2 cm, as a centroid is
    assert math.hypot(fit.x - x, fit.y - y) < 0.1
    assert abs(fit.yaw_deg - yaw) < 1.0
    assert fit.rms_px < 1.0


def test_box_fit_ignores_the_outline_an_occluder_makes():
    dims = CATALOGUE["sprism_a"].size_cm
    evidence = []
    for cam in (RIG.left, RIG.right):
        mask = _synthetic_region(cam, 5.0, 40.0, 0.0, dims)
        # Another object covers the lower half of the region in the image.
        rows = np.nonzero(mask.any(axis=1))[0]
        cut = rows[len(rows) // 2]
        others = np.zeros_like(mask)
        others[cut:rows[-1] + 5] = 1
        mask[cut:] = 0
        evidence.append(eye_evidence(cam, mask, others))
    fit = fit_box(evidence, dims, (6.0, 38.0, 0.0))
    assert math.hypot(fit.x - 5.0, fit.y - 40.0) < 0.3
    pred = silhouette_mask(RIG.left, fit, (480, 640))
    assert pred.sum() > evidence[0].n_boundary  # the fitted silhouette is the whole box, not the visible part


def test_moment_ellipse_of_a_rectangle_is_2_over_sqrt3_longer():
    mask = np.zeros((200, 300), np.uint8)
    mask[90:110, 50:250] = 1  # 200 px long, 20 px high
    e = moment_ellipse(seg.Region(mask, 0, 0, mask.shape))
    assert abs(2 * e.a - 200 * 2 / math.sqrt(3)) < 1.0
    assert abs(2 * e.a * ELLIPSE_TO_RECTANGLE - 200) < 1.0
    assert abs(abs(e.major[0]) - 1.0) < 1e-6


def test_paper_size_of_a_fronto_parallel_bar():
    # A bar 20 cm long at 0.6 m, seen square on: constant disparity f*b/Z over its region.
    cam = PinholeCamera(np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]]), np.eye(4), 640, 480)
    right = PinholeCamera(cam.K, np.array([[1, 0, 0, 0.068], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), 640, 480)
    rig = StereoRig(cam, right)
    Z, length_px = 0.6, 400.0 * 0.20 / 0.6
    mask = np.zeros((480, 640), np.uint8)
    u0 = int(round(319.5 - length_px / 2))
    mask[230:250, u0:u0 + int(round(length_px))] = 1
    disp = np.full((480, 640), np.nan, np.float32)
    disp[mask > 0] = 400.0 * 0.068 / Z
    size, _ = paper_size_cm(seg.Region(mask, 0, 0, mask.shape), disp, rig)
    assert abs(size - 20.0) < 0.3


def test_shape_from_size_uses_the_catalogue():
    for name in CATALOGUE:
        assert shape_from_size(expected_size_cm(name)) == CATALOGUE[name].shape
    assert shape_from_size(None) is None
    assert shape_from_size(11.0) == "sprism" and shape_from_size(18.0) == "bprism" and shape_from_size(26.0) == "lbar"


def test_colour_classes_keep_bands_apart():
    classes = seg.colour_classes({"a": (0.9, 0.1, 0.1), "b": (0.9, 0.3, 0.1), "c": (0.1, 0.1, 0.9)})
    assert seg.hue_distance(classes["a"].hue_deg, classes["b"].hue_deg) >= classes["a"].tol_deg + classes["b"].tol_deg - 1e-9
    assert classes["c"].tol_deg == seg.MAX_HUE_TOL_DEG
    with pytest.raises(ValueError, match="grey"):
        seg.colour_classes({"g": (0.5, 0.5, 0.5)})
    groups = seg.same_colour_groups(seg.colour_classes({"a": (0.9, 0.1, 0.1), "b": (0.9, 0.12, 0.1), "c": (0.1, 0.9, 0.1)}))
    assert sorted(map(sorted, groups)) == [["a", "b"], ["c"]]


def test_segmentation_finds_a_red_patch_across_hue_zero():
    rgb = np.full((60, 80, 3), (170, 160, 150), np.uint8)  # table-like grey-beige
    rgb[10:30, 10:30] = (230, 20, 40)   # hue just below 360
    rgb[35:50, 50:70] = (120, 20, 10)   # a darker face of the same red, hue just above 0
    rgb[0:3, 0:3] = (230, 20, 40)       # a speck: dropped
    cls = seg.colour_classes({"r": (0.9, 0.09, 0.09)})["r"]
    pieces = seg.regions(seg.colour_mask(seg.to_hsv(rgb), cls))
    assert [p.area for p in pieces] == [400, 300]
    whole = seg.union(pieces, rgb.shape[:2])
    assert whole.area == 700 and not whole.touches_border()


def test_landmarks_of_an_aligned_and_a_turned_box():
    lm = landmarks(10.0, 40.0, 0.0, 4.0, 8.0)
    assert lm == {"left": (12.0, 40.0), "right": (8.0, 40.0), "near": (10.0, 36.0)}
    lm = landmarks(0.0, 40.0, 30.0, 4.0, 8.0)
    corners = footprint_corners(0.0, 40.0, 4.0, 8.0, 30.0)
    for name, (x, y) in lm.items():  # on the footprint's boundary, on the right side of the centre
        assert abs(_boundary_distance(corners, np.array([x, y]))) < 1e-9
    assert lm["left"][0] > 0 > lm["right"][0] and lm["near"][1] < 40.0


def _boundary_distance(poly, p):
    d = []
    for i in range(4):
        a, b = poly[i], poly[(i + 1) % 4]
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        d.append(np.linalg.norm(a + t * (b - a) - p))
    return min(d)


def test_observed_object_record():
    o = ObservedObject("o1", "sprism", 1.234, 40.0, 2.0, 11.1, {"left": (3.2, 40.0)}, ("occluded",), 0.5, "sprism_a")
    d = o.to_dict()
    assert d["x"] == 1.23 and d["flags"] == ["occluded"] and d["landmarks"]["left"] == [3.2, 40.0]
    m = ObservedObject.missing("o2")
    assert not m.detected and m.flags == (FLAG_MISSING,) and m.to_dict()["x"] is None
