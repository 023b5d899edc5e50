"""IK action spaces: the shipped maps, the paper's pattern, the vectorised query, agreement with IK."""

import numpy as np
import pytest

from planning import reachability as rb

pytestmark = pytest.mark.skipif(not rb.MAPS_PATH.exists(), reason="no maps: relaff reach --regenerate")


def both_sides(kind, x, y):
    return bool(rb.reachable("left", kind, x, y)), bool(rb.reachable("right", kind, x, y))


@pytest.mark.parametrize("kind", ["tap", "push"])
def test_papers_pattern_middle_both_sides_one_far_corners_none(kind):
    y_mid, x_side = (40.0, 22.0) if kind == "tap" else (30.0, 30.0)
    assert both_sides(kind, 0.0, y_mid) == (True, True)  # the middle: both arms
    assert both_sides(kind, x_side, y_mid) == (True, False)  # the robot's left side: left arm only
    assert both_sides(kind, -x_side, y_mid) == (False, True)  # its right side: right arm only
    for x in (-30.0, 30.0):
        assert both_sides(kind, x, 60.0) == (False, False)  # the far corners: neither


def test_two_arm_push_in_the_middle_only():
    assert rb.reachable("both", "push", 0.0, 30.0)
    assert not rb.reachable("both", "push", 40.0, 30.0)
    assert not rb.reachable("both", "push", 0.0, 65.0)


def test_query_is_vectorised_and_broadcasts():
    x = np.linspace(-30, 30, 7)
    y = np.array([[30.0], [45.0]])
    out = rb.reachable("right", "tap", x, y)
    assert out.shape == (2, 7) and out.dtype == bool
    for i in range(2):
        for j in range(7):
            assert out[i, j] == rb.reachable("right", "tap", float(x[j]), float(y[i, 0]))
    assert isinstance(rb.reachable("left", "push", 0.0, 30.0), np.bool_)


def test_left_map_is_the_right_map_mirrored():
    m = rb.load_maps()
    for kind in rb.KINDS:
        np.testing.assert_array_equal(m[("left", kind)], m[("right", kind)][:, ::-1])
        x = np.linspace(-30, 30, 13)
        np.testing.assert_array_equal(rb.reachable("left", kind, x, 35.0), rb.reachable("right", kind, -x, 35.0))


def test_longer_strokes_and_bigger_objects_shrink_the_space():
    x, y = np.meshgrid(np.arange(-40, 41, 2.0), np.arange(10, 70, 2.0))
    short = rb.reachable("right", "tap", x, y, distance_cm=10)
    long = rb.reachable("right", "tap", x, y, distance_cm=20)
    assert long.sum() < short.sum() and not np.any(long & ~short)
    bar = rb.reachable("right", "tap", x, y, size_cm=(27, 6))
    assert bar.sum() != short.sum()


def test_two_arm_push_needs_both_hands():
    x, y = np.meshgrid(np.arange(-30, 31, 2.0), np.arange(15, 60, 2.0))
    both = rb.reachable("both", "push", x, y, size_cm=(27, 6))
    starts = rb.stroke_starts("both", "push", x, y, (27, 6), 0.0)
    left = rb.pose_reachable("left", "push", *starts["left"])
    right = rb.pose_reachable("right", "push", *starts["right"])
    assert not np.any(both & ~(left & right))


def test_stroke_starts_match_the_motor_skills():
    pytest.importorskip("pydrake")
    from planning.motor_skills import ObjectBelief, hand_strokes
    from relaff_drake.actions import parse_action

    b = ObjectBelief(3.0, 35.0, 30.0, (4.0, 14.5, 9.0))
    for text in ("tap(o,right,10)", "tap(o,left,10)", "push(o,left,15)", "push(o,both,15)"):
        a = parse_action(text)
        strokes = {s.arm: s for s in hand_strokes(a, b)}
        starts = rb.stroke_starts(a.arm, a.kind, b.x, b.y, b.size_cm[:2], b.yaw_deg)
        for arm, (hx, hy) in starts.items():
            p = strokes[arm].start_W
            np.testing.assert_allclose([hx, hy], [-p[0] * 100, p[1] * 100], atol=1e-9)


def test_stored_postures_put_the_hand_where_the_map_says():
    pytest.importorskip("pydrake")
    from planning.motor_skills import CONTACT_HEIGHT_M, ArmIK

    ik = ArmIK()
    m = rb.load_maps()
    rng = np.random.default_rng(0)
    for arm in ("left", "right"):
        for kind in rb.KINDS:
            iy, ix = np.nonzero(m[(arm, kind)])
            for k in rng.choice(len(iy), 4, replace=False):
                q = ik.q_home.copy()
                q[ik.arm_index[arm]] = m[(arm, kind, "q")][iy[k], ix[k]]
                p = ik.contact_point_W(arm, kind, q)
                np.testing.assert_allclose([-p[0] * 100, p[1] * 100, p[2] * 100],
                                           [m["x"][ix[k]], m["y"][iy[k]], CONTACT_HEIGHT_M * 100], atol=0.3)


def test_bad_arguments():
    with pytest.raises(ValueError, match="kind"):
        rb.reachable("right", "grasp", 0, 40)
    with pytest.raises(ValueError, match="both"):
        rb.reachable("both", "tap", 0, 40)


def test_reach_cli_draws_the_map(tmp_path, capsys):
    from relaff_drake.cli import main

    assert main(["reach", "--arm", "right", "--action", "tap"]) == 0
    out = capsys.readouterr().out
    assert "tap with the right arm, 10 cm" in out and "#" in out
    rows = [line for line in out.splitlines() if line.startswith("y=")]
    assert len(rows) == 29  # y from 75 down to 5 cm in 2.5 cm steps
    png = tmp_path / "map.png"
    assert main(["reach", "--arm", "both", "--action", "push", "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["reach", "--arm", "both", "--action", "tap"]) == 2
    assert "two-arm push" in capsys.readouterr().err


def test_reach_cli_makes_the_folder_of_the_png(tmp_path):
    from relaff_drake.cli import main

    png = tmp_path / "nodir" / "deeper" / "m.png"
    assert main(["reach", "--arm", "right", "--action", "tap", "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("distance", ["-5", "1", "40.5", "500"])
def test_reach_cli_refuses_distances_act_refuses(capsys, distance):
    from relaff_drake.actions import parse_action
    from relaff_drake.cli import main
    from relaff_drake.errors import UserError

    assert main(["reach", "--arm", "right", "--action", "tap", "--distance", distance]) == 2
    out = capsys.readouterr()
    assert out.out == "" and f"distance {float(distance):g} cm is outside [2, 40] cm" in out.err
    with pytest.raises(UserError, match=r"is outside \[2, 40\] cm"):  # what `relaff act` says of it
        parse_action(f"tap(o1,right,{distance})")
