"""Motor skills alone: stroke geometry, IK postures, plans, and the ActionExecutor with fixed inputs."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from models import robot as R  # noqa: E402
from planning import motor_skills as M  # noqa: E402
from relaff_drake.actions import parse_action  # noqa: E402
from relaff_drake.catalogue import CATALOGUE  # noqa: E402

SPRISM = (4.0, 8.0, 8.0)


@pytest.fixture(scope="module")
def skills():
    return M.MotorSkills(seed=0)


def test_landmarks_are_the_side_and_near_points():
    b = M.ObjectBelief(0.0, 40.0, 0.0, SPRISM)
    np.testing.assert_allclose(M.landmark_cm((1.0, 0.0), b), [-2.0, 40.0])  # right arm's tap: right side
    np.testing.assert_allclose(M.landmark_cm((-1.0, 0.0), b), [2.0, 40.0])
    np.testing.assert_allclose(M.landmark_cm((0.0, 1.0), b), [0.0, 36.0])  # push: the near point
    turned = M.ObjectBelief(0.0, 40.0, 90.0, SPRISM)  # a quarter turn swaps the footprint's sides
    np.testing.assert_allclose(M.landmark_cm((1.0, 0.0), turned), [-4.0, 40.0], atol=1e-9)


def test_hand_strokes_follow_the_papers_directions():
    b = M.ObjectBelief(5.0, 40.0, 0.0, SPRISM)
    (s,) = M.hand_strokes(parse_action("tap(o1,right,10)"), b)
    np.testing.assert_allclose(s.direction_W, [-1, 0, 0])  # table +x is world -X
    np.testing.assert_allclose(s.start_W * 100, [-(5 - 2 - M.PRE_ACTION_GAP_CM), 40, M.CONTACT_HEIGHT_M * 100])
    assert s.distance_m == pytest.approx(0.10)
    (s,) = M.hand_strokes(parse_action("tap(o1,left,20)"), b)
    np.testing.assert_allclose(s.direction_W, [1, 0, 0])
    (s,) = M.hand_strokes(parse_action("push(o1,left,15)"), b)
    np.testing.assert_allclose(s.direction_W, [0, 1, 0])
    np.testing.assert_allclose(s.start_W[:2] * 100, [-5, 40 - 4 - M.PRE_ACTION_GAP_CM])


def test_uncertain_belief_moves_the_start_back_not_the_end():
    sure = M.ObjectBelief(5.0, 40.0, 0.0, SPRISM, (0.2, 0.2))
    unsure = M.ObjectBelief(5.0, 40.0, 0.0, SPRISM, (1.2, 0.2))  # uncertain along x only
    for text in ("tap(o1,right,10)", "push(o1,both,25)"):
        action = parse_action(text)
        for a, b in zip(M.hand_strokes(action, M.ObjectBelief(5.0, 40.0, 0.0, SPRISM)), M.hand_strokes(action, sure)):
            np.testing.assert_allclose(b.start_W, a.start_W)  # a sure belief keeps the 2 cm gap
            assert b.distance_m == pytest.approx(a.distance_m)
    tap = parse_action("tap(o1,right,10)")
    (a,), (b,) = M.hand_strokes(tap, sure), M.hand_strokes(tap, unsure)
    gap = M.APPROACH_MARGIN_CM + M.APPROACH_SIGMAS * 1.2
    assert M.approach_gap_cm(tap.direction, unsure) == pytest.approx(gap)
    np.testing.assert_allclose((b.start_W - a.start_W) * 100, [gap - M.PRE_ACTION_GAP_CM, 0, 0], atol=1e-9)
    np.testing.assert_allclose(b.end_W, a.end_W, atol=1e-12)  # the stroke ends where it would have
    (p,) = M.hand_strokes(parse_action("push(o1,left,15)"), unsure)  # a push runs along y: sure there
    (q,) = M.hand_strokes(parse_action("push(o1,left,15)"), sure)
    np.testing.assert_allclose(p.start_W, q.start_W)


def test_a_wider_gap_out_of_reach_falls_back_to_the_nominal_gap(skills):
    # Near the robot a push's start 5.7 cm before the face (sigma 2 cm along y) is out of reach, the
    # nominal 2 cm one is not.
    action = parse_action("push(o1,right,15)")
    unsure = M.ObjectBelief(-10.0, 25.0, 0.0, SPRISM, (0.2, 2.0))
    assert skills._solve_starts(M.hand_strokes(action, unsure), skills.q_home)[1] is not None
    plan = skills.plan(action, unsure, skills.q_home)
    assert M.NOMINAL_GAP in plan.notes
    (nominal,) = M.hand_strokes(action, M.ObjectBelief(-10.0, 25.0, 0.0, SPRISM))
    q = plan.segments[1].knots[0]  # the stroke starts at the nominal pre-action pose
    np.testing.assert_allclose(skills.ik.contact_point_W("right", "push", q), nominal.start_W, atol=M.POSITION_TOL_M)


def test_two_arm_push_spaces_hands_by_the_object_size():
    bar = M.ObjectBelief(0.0, 40.0, 0.0, (27.0, 6.0, 5.0))
    left, right = M.hand_strokes(parse_action("push(o1,both,15)"), bar)
    assert (left.arm, right.arm) == ("left", "right")
    spacing = (right.start_W[0] - left.start_W[0]) * 100  # the left hand at world -X
    assert spacing == pytest.approx(27.0 - M.HAND_WIDTH_CM)
    small = M.ObjectBelief(0.0, 40.0, 0.0, SPRISM)
    left, right = M.hand_strokes(parse_action("push(o1,both,15)"), small)
    assert (right.start_W[0] - left.start_W[0]) * 100 == pytest.approx(M.TWO_ARM_MIN_SPACING_CM)


def test_ik_posture_meets_position_and_orientation(skills):
    ik = skills.ik
    p = np.array([-0.05, 0.40, M.CONTACT_HEIGHT_M])
    d = np.array([-1.0, 0.0, 0.0])
    q = ik.solve("right", "tap", p, d, ik.q_home)
    assert q is not None
    assert np.all(q >= ik.lower - 1e-6) and np.all(q <= ik.upper + 1e-6)
    np.testing.assert_allclose(ik.contact_point_W("right", "tap", q), p, atol=M.POSITION_TOL_M * 1.8)
    np.testing.assert_allclose(q[ik.arm_index["left"]], ik.q_home[ik.arm_index["left"]])  # other arm kept
    ik.plant.SetPositions(ik.context, q)
    Rm = ik.plant.CalcRelativeTransform(ik.context, ik.plant.world_frame(), ik.hand_frame["right"]).rotation().matrix()
    n = Rm @ R.contact_normal_H("right", "tap")
    assert math.degrees(math.acos(np.clip(n @ d, -1, 1))) <= M.NORMAL_CONE_DEG + 0.5
    f = Rm @ R.FINGER_AXIS_H
    assert abs(f[2]) <= math.sin(math.radians(10.5)) or -f[2] >= math.cos(math.radians(12.5))  # level or down


def test_unreachable_pose_has_no_solution(skills):
    ik = skills.ik
    far = np.array([0.45, 0.75, M.CONTACT_HEIGHT_M])  # the far right corner of the table
    assert ik.solve("left", "tap", far, np.array([1.0, 0, 0]), ik.q_home, restarts=2) is None


def test_plan_has_the_four_phases_and_a_straight_stroke(skills):
    b = M.ObjectBelief(0.0, 40.0, 0.0, SPRISM)
    plan = skills.plan(parse_action("tap(o1,right,10)"), b, skills.q_home)
    assert [s.name for s in plan.segments] == ["approach", "stroke", "release", "retreat"]
    assert [s.guarded for s in plan.segments] == [True, False, False, True]
    np.testing.assert_allclose(plan.segments[0].knots[0], skills.q_home)
    np.testing.assert_allclose(plan.segments[-1].knots[-1], skills.q_home)
    stroke = plan.segments[1]
    pts = np.array([skills.ik.contact_point_W("right", "tap", q) for q in stroke.knots])
    (s,) = M.hand_strokes(plan.action, b)
    np.testing.assert_allclose(pts[0], s.start_W, atol=0.004)
    np.testing.assert_allclose(pts[-1], s.end_W, atol=0.004)
    off_line = np.linalg.norm(np.cross(pts - s.start_W, s.direction_W), axis=1)
    assert off_line.max() < 0.005  # a straight Cartesian line
    traj = stroke.trajectory()
    np.testing.assert_allclose(traj.EvalDerivative(0.0, 1).ravel(), 0, atol=1e-9)
    np.testing.assert_allclose(traj.EvalDerivative(traj.end_time(), 1).ravel(), 0, atol=1e-9)


def test_a_stroke_reaches_its_end_not_the_ik_tolerance_short_of_it(skills):
    # Each knot of a stroke is solved from the one before: with the IK's box centred on the target,
    # the contact point settled on its near side and every stroke ended 2 mm short. Now it ends at
    # its end or up to 2 * POSITION_TOL_M past it.
    cases = [("tap(o1,right,10)", (0.0, 40.0)), ("tap(o1,left,10)", (0.0, 40.0)), ("push(o1,right,15)", (0.0, 35.0))]
    for text, (x, y) in cases:
        action = parse_action(text)
        b = M.ObjectBelief(x, y, 0.0, SPRISM)
        plan = skills.plan(action, b, skills.q_home)
        (s,) = M.hand_strokes(action, b)
        stroke = next(g for g in plan.segments if g.name == "stroke")
        end = skills.ik.contact_point_W(action.arm, action.kind, stroke.knots[-1])
        assert -1e-4 < (end - s.end_W) @ s.direction_W < 2 * M.POSITION_TOL_M + 1e-4, text
    # Exploration's episode 374: this tap ends 10.8 cm across the midline, where the right arm
    # reaches its end but not 2 mm past it. The stroke is still made in full (the centred box).
    b = M.ObjectBelief(4.81, 45.07, 0.0, CATALOGUE["sprism_b"].size_cm)
    plan = skills.plan(parse_action("tap(o1,right,10)"), b, skills.q_home)
    assert M.STROKE_CUT_SHORT not in plan.notes


def test_a_tap_strikes_with_its_face_level_or_lower_edge_first(skills):
    # A big prism far out mid-table (table (-14, 50) cm), where the first posture IK found for the
    # right arm's 20 cm tap had the palm's normal 26 degrees down: its upper edge struck the top of
    # the 8 cm slab and tipped it over. Now no knot of the stroke has the normal below the
    # horizontal (TAP_MAX_DOWN_TILT_DEG = 0; tilted up is allowed: the lower edge leads).
    b = M.ObjectBelief(-14.0, 50.0, 0.0, CATALOGUE["bprism_b"].size_cm)
    plan = skills.plan(parse_action("tap(o1,right,20)"), b, skills.q_home)
    stroke = next(s for s in plan.segments if s.name == "stroke")
    ik = skills.ik
    for q in stroke.knots:
        ik.plant.SetPositions(ik.context, q)
        Rm = ik.plant.CalcRelativeTransform(ik.context, ik.plant.world_frame(), ik.hand_frame["right"]).rotation().matrix()
        n = Rm @ R.contact_normal_H("right", "tap")
        assert n[2] >= -math.sin(math.radians(M.TAP_MAX_DOWN_TILT_DEG + 0.5)), n


def test_a_20cm_tap_of_a_big_prism_far_out_leaves_it_upright():
    # The same cell in physics: struck with the palm 26 degrees down the box was tipped onto its
    # side (its centre 2 cm high) and slid 21 cm; struck level it stays upright and slides 17 cm.
    from diagrams.run_action import simulate_action
    from relaff_drake.scene import parse_scene

    scene = parse_scene({"objects": [{"id": "o1", "model": "bprism_b", "x": -14.0, "y": 50.0}]}, "s")
    out = simulate_action(scene, parse_action("tap(o1,right,20)"))
    assert out.heights_cm["o1"] == pytest.approx(4.0, abs=0.3)
    assert 15.0 < out.displacement("o1")[0] < 19.0


def test_plan_refuses_an_unreachable_object(skills):
    b = M.ObjectBelief(40.0, 70.0, 0.0, SPRISM)  # far left corner, the right arm
    with pytest.raises(M.ActionUnreachable, match="right arm"):
        skills.plan(parse_action("tap(o1,right,10)"), b, skills.q_home)


def _executor_run(skills, force, t_end):
    from pydrake.systems.analysis import Simulator

    from planning.action_executor import ActionCommand, ActionExecutor

    ex = ActionExecutor(skills)
    sim = Simulator(ex)
    ctx = sim.get_mutable_context()
    ex.GetInputPort("robot_state").FixValue(ctx, np.concatenate([skills.q_home, np.zeros(14)]))
    ex.GetInputPort("hand_force").FixValue(ctx, np.array([0.0, force]))
    cmd = ActionCommand(parse_action("tap(o1,right,10)"), M.ObjectBelief(0.0, 40.0, 0.0, SPRISM), 7)
    ex.GetInputPort("command").FixValue(ctx, cmd)
    phases = []
    t = 0.0
    while t < t_end:
        t += 0.05
        sim.AdvanceTo(t)
        st = ex.GetOutputPort("status").Eval(ctx)
        phases.append(st.phase)
    return ex, ctx, phases, st


def test_executor_plays_the_plan_and_reports_done(skills):
    ex, ctx, phases, st = _executor_run(skills, force=0.0, t_end=6.0)
    seen = list(dict.fromkeys(phases))
    assert seen == ["approach", "stroke", "release", "retreat", "done"]
    assert st.command_id == 7 and st.stopped_by_force is None
    assert ex.GetOutputPort("done").Eval(ctx)[0] == 1.0
    desired = ex.GetOutputPort("desired_state").Eval(ctx)
    np.testing.assert_allclose(desired[:14], skills.q_home, atol=1e-9)


def test_executor_force_trigger_stops_the_approach(skills):
    ex, ctx, phases, st = _executor_run(skills, force=50.0, t_end=3.0)
    assert "stroke" not in phases  # the approach was cut, no stroke was made
    assert st.stopped_by_force in ("approach", "retreat")
    assert st.phase == "done"


# --- the approach and the retreat keep the paddle off the boxes and the table (issue 7) ---------------------
# A step of the physics evaluation whose push the force trigger stopped: the old joint-space move from
# home swept the right paddle through the neighbour o1 on its way to o2 (eval/physics, g1_n2_c07).
NEAR_PUSH = [("o1", "bprism_a", -25.1, 28.0), ("o2", "bprism_a", 24.4, 21.2)]


def _samples(skills, segment, arm, n=120):
    traj = segment.trajectory()
    for t in np.linspace(0.0, segment.duration, n):
        q = traj.value(t).ravel()
        yield q, skills._corners_W(arm, q), skills.ik.contact_point_W(arm, "push", q)


def test_approach_stays_above_the_boxes_until_over_the_pre_action_pose(skills):
    action = parse_action("push(o2,right,15)")
    b = M.ObjectBelief(24.4, 21.2, 0.0, (4.0, 14.5, 9.0))
    plan = skills.plan(action, b, skills.q_home)
    (stroke,) = M.hand_strokes(action, b)
    target = M.BoxObstacle.from_belief(b, margin_m=0.0)
    for q, corners, p in _samples(skills, plan.segments[0], "right"):
        assert corners[:, 2].min() > M.TABLE_CLEARANCE_M - 0.002  # never into the table
        assert not skills._hits([stroke], q, (target,))  # never into the object it will push
        if corners[:, 2].min() < M.CLEAR_OF_BOXES_M - M.MOVE_TOLERANCE_M:
            # Low only in the column above the pre-action pose, where the descent is.
            assert np.linalg.norm((p - stroke.start_W)[:2]) < 0.06, p


def test_retreat_lifts_before_it_goes_home(skills):
    action = parse_action("push(o2,right,15)")
    b = M.ObjectBelief(24.4, 21.2, 0.0, (4.0, 14.5, 9.0))
    plan = skills.plan(action, b, skills.q_home)
    retreat = plan.segments[-1]
    start = skills.ik.contact_point_W("right", "push", retreat.knots[0])
    for q, corners, p in _samples(skills, retreat, "right"):
        if corners[:, 2].min() < M.CLEAR_OF_BOXES_M - M.MOVE_TOLERANCE_M:
            assert np.linalg.norm((p - start)[:2]) < 0.06, p  # low only right above where it pushed
    np.testing.assert_allclose(retreat.knots[-1], skills.q_home)


def test_high_move_goes_over_what_a_joint_interpolation_sweeps_through(skills):
    # Home to a posture above the table's right front: the straight joint-space path dips low.
    (s,) = M.hand_strokes(parse_action("push(o2,right,15)"), M.ObjectBelief(24.4, 21.2, 0.0, (4.0, 14.5, 9.0)))
    q_pre = skills._solve_start(s, skills.q_home)
    line = [skills.q_home + (q_pre - skills.q_home) * t for t in np.linspace(0, 1, 21)]
    assert min(skills._lowest_m([s], q) for q in line[:-4]) < M.CLEAR_OF_BOXES_M - 0.03  # the old sweep
    up = skills._free_line([s], q_pre, skills._up([s], q_pre, M.TRANSIT_HEIGHT_M), "approach")
    move = skills._high_move([s], skills.q_home, up.knots[-1], "approach")
    low = [skills._lowest_m([s], q) for q, _, _ in _samples(skills, move, "right")]
    assert min(low) > min(M.CLEAR_OF_BOXES_M, skills._lowest_m([s], up.knots[-1])) - M.MOVE_TOLERANCE_M - 0.005


def test_the_way_to_the_pre_action_pose_keeps_off_the_neighbours(skills):
    # The physics evaluation's g2_n6_c00: pushing o5 with the left arm, the hand rising from behind
    # o5 towards the move over swept through the top of o3, 2 cm beside the pre-action pose's column.
    action = parse_action("push(o5,left,25)")
    o5 = M.ObjectBelief(9.3, 24.0, 0.0, SPRISM)
    o3 = M.ObjectBelief(16.0, 25.0, 0.0, SPRISM)
    (stroke,) = M.hand_strokes(action, o5)
    o3_box = (M.BoxObstacle.from_belief(o3, margin_m=0.0),)

    def brushes(plan):
        return any(skills._hits([stroke], q, o3_box) for q, _, _ in _samples(skills, plan.segments[0], "left"))

    assert brushes(skills.plan(action, o5, skills.q_home))  # keeping off o5 alone
    kept_off = skills.plan(action, o5, skills.q_home, neighbours=[o3])
    assert not brushes(kept_off)
    # and it still comes down onto the same pre-action pose
    start = skills.ik.contact_point_W("left", "push", kept_off.segments[1].knots[0])
    assert np.abs(start - stroke.start_W).max() < M.POSITION_TOL_M + 1e-4  # IK: within 2 mm on each axis


def test_a_tap_comes_straight_down_where_coming_from_behind_would_brush_a_neighbour(skills):
    # The physics evaluation's g2_n6_c06: tapping o5 with the right arm, the paddle coming down from
    # 3 cm behind the pre-action pose brushed the top of o4, 7.4 cm off o5's face on that side. Since
    # a tap's face is kept level (TAP_MAX_DOWN_TILT_DEG) that o4 is clear; 2 cm nearer, as here,
    # it is not.
    action = parse_action("tap(o5,right,10)")
    o5 = M.ObjectBelief(-16.6, 34.9, 0.0, (4.0, 9.0, 7.5))
    o4 = M.ObjectBelief(-26.0, 35.9, 0.0, (4.0, 14.5, 9.0))
    (stroke,) = M.hand_strokes(action, o5)
    o4_box = (M.BoxObstacle.from_belief(o4, margin_m=0.0),)

    def brushes(plan):
        return any(skills._hits([stroke], q, o4_box) for q, _, _ in _samples(skills, plan.segments[0], "right", n=300))

    assert brushes(skills.plan(action, o5, skills.q_home))
    assert not brushes(skills.plan(action, o5, skills.q_home, neighbours=[o4]))


def test_keep_out_plane_is_the_face_the_point_lies_furthest_outside_of():
    box = M.BoxObstacle(np.array([0.10, 0.40, 0.0]), 0.0, np.array([0.02, 0.08, 0.09]))
    u, limit = M.keep_out_plane(np.array([0.13, 0.42, 0.05]), box)  # 1 cm beyond the +X face
    np.testing.assert_allclose(u, [-1, 0, 0])
    assert limit == pytest.approx(-(0.12 + M.KEEP_OUT_SLACK_M))  # points with X >= 0.122 m
    u, limit = M.keep_out_plane(np.array([0.11, 0.30, 0.05]), box)  # 2 cm short of the -Y face
    np.testing.assert_allclose(u, [0, 1, 0])
    assert limit == pytest.approx(0.32 - M.KEEP_OUT_SLACK_M)
    turned = M.BoxObstacle(box.centre_W, math.pi / 2, box.half_m)  # its x axis along world Y
    u, _ = M.keep_out_plane(np.array([0.10, 0.44, 0.05]), turned)
    np.testing.assert_allclose(u, [0, -1, 0], atol=1e-12)
    assert M.keep_out_plane(np.array([0.10, 0.40, 0.05]), box) is None  # inside its footprint


def test_a_tap_paddle_that_would_come_down_on_a_neighbour_is_turned_to_keep_off_it(skills):
    # The physics evaluations' g3_n2_c09 (the idealised list, both seeds): tapping o1 towards the
    # robot's right with the left arm, the level paddle's far end reached over the near corner of
    # the big prism o2 beside the hand, straight down as from behind, and the force trigger stopped
    # the approach on o2's top edge. The paddle is now kept behind o2's near face and the tap is made.
    # (With a tap's face kept level, TAP_MAX_DOWN_TILT_DEG, that o2 is clear; 0.5 cm nearer it is not.)
    from diagrams.run_action import simulate_action
    from relaff_drake.scene import parse_scene

    action = parse_action("tap(o1,left,10)")
    o1 = M.ObjectBelief(12.9, 33.3, 0.0, (4.0, 9.0, 7.5), (0.25, 0.25))
    o2 = M.ObjectBelief(19.6, 45.11, 0.0, (4.0, 16.0, 8.0), (0.25, 0.25))
    (stroke,) = M.hand_strokes(action, o1)
    o2_box = (M.BoxObstacle.from_belief(o2, margin_m=0.0),)
    plan = skills.plan(action, o1, skills.q_home, neighbours=[o2])
    assert plan.notes == [M.KEPT_OFF]
    assert not any(skills._hits([stroke], q, o2_box) for q, _, _ in _samples(skills, plan.segments[0], "left", n=300))
    start = skills.ik.contact_point_W("left", "tap", plan.segments[1].knots[0])
    assert np.abs(start - stroke.start_W).max() < M.POSITION_TOL_M + 1e-4  # the same pre-action pose
    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_b", "x": 12.9, "y": 33.3},
                                     {"id": "o2", "model": "bprism_b", "x": 19.6, "y": 45.11}]}, "s")
    out = simulate_action(scene, action)
    assert out.status.stopped_by_force is None  # was "approach"
    assert -10.0 < out.displacement("o1")[0] < -6.0
    assert np.hypot(*out.displacement("o2")) < 0.5


def test_a_tap_whose_pre_action_pose_is_just_out_of_reach_comes_down_along_the_face(skills):
    # The physics evaluations' g3_n2_c08 (eval/idealised_belief.json, every seed): the left tap of
    # the big prism o1 at (-5.49, 27.3) was refused (no IK solution for its pre-action pose, where
    # the 2 cm IK map said yes). The hand now comes down 1 cm further along the face and the tap is
    # made; where the nominal pose is reachable nothing changes.
    action = parse_action("tap(o1,left,10)")
    edge = M.ObjectBelief(-5.49, 27.3, 0.0, (4.0, 16.0, 8.0), (0.25, 0.25))
    plan = skills.plan(action, edge, skills.q_home)
    assert plan.notes == [M.SHIFTED_ALONG_FACE.format(1.0)]
    (nominal,) = M.hand_strokes(action, edge)
    start = skills.ik.contact_point_W("left", "tap", plan.segments[1].knots[0])
    assert start - nominal.start_W == pytest.approx([0.0, 0.01, 0.0], abs=M.POSITION_TOL_M + 1e-4)  # +1 cm in y
    inside = M.ObjectBelief(-5.49, 31.3, 0.0, (4.0, 16.0, 8.0), (0.25, 0.25))
    assert skills.plan(action, inside, skills.q_home).notes == []
    # a shift is across the stroke: table +y for a tap
    (two,) = M.hand_strokes(action, edge, face_shift_cm=2.0)
    assert two.start_W - nominal.start_W == pytest.approx([0.0, 0.02, 0.0])


def test_a_tap_paddle_that_no_turn_keeps_off_a_neighbour_comes_down_along_the_face(skills):
    # The physics evaluations' g2_n3_c07 (eval/idealised_belief.json, seeds 0 and 1, and
    # eval/idealised.json's), on its true poses: the small prism o1, turned 82 degrees by a
    # neighbour, tapped by the right arm, the level paddle's far end 0.9 cm past the near face of
    # the big prism o2 beside the hand. No turn of the paddle keeps off o2 (KEPT_OFF's IK has no
    # solution), and the hand came down on o2's corner. It now comes down 1 cm along o1's face, away
    # from o2, and the tap is made. (In those runs o2 had toppled, and perceived 5 degrees off its
    # yaw it lay clear of the paddle in the belief: they planned as before.)
    from diagrams.run_action import simulate_action
    from relaff_drake.scene import parse_scene

    action = parse_action("tap(o1,right,20)")
    poses = {"o1": ("sprism_b", -7.34, 45.2, -81.7), "o2": ("bprism_b", -11.82, 55.84, -0.5),
             "o3": ("bprism_b", -5.17, 56.91, -5.2)}
    beliefs = {o: M.ObjectBelief(x, y, yaw, CATALOGUE[m].size_cm) for o, (m, x, y, yaw) in poses.items()}
    plan = skills.plan(action, beliefs["o1"], skills.q_home, neighbours=[beliefs["o2"], beliefs["o3"]])
    assert plan.notes == [M.SHIFTED_OFF_NEIGHBOUR.format(-1.0), M.KEPT_OFF]
    o2_box = (M.BoxObstacle.from_belief(beliefs["o2"], margin_m=0.0),)
    (nominal,) = M.hand_strokes(action, beliefs["o1"])
    assert not any(skills._hits([nominal], q, o2_box) for q, _, _ in _samples(skills, plan.segments[0], "right", n=300))
    start = skills.ik.contact_point_W("right", "tap", plan.segments[1].knots[0])
    assert start - nominal.start_W == pytest.approx([0.0, -0.01, 0.0], abs=M.POSITION_TOL_M + 1e-4)  # -1 cm in y
    scene = parse_scene({"objects": [{"id": o, "model": m, "x": x, "y": y, "yaw_deg": yaw}
                                     for o, (m, x, y, yaw) in poses.items()]}, "s")
    out = simulate_action(scene, action, check_reach=False)
    assert out.status.stopped_by_force is None
    assert 14.0 < out.displacement("o1")[0] < 20.0
    assert np.hypot(*out.displacement("o2")) < 0.5
    # Where no shift within a quarter of the face keeps off either, the hand comes down as before
    # and the plan says so (a left tap whose paddle would reach 2.2 cm into the big prism beside it).
    o1 = M.ObjectBelief(12.9, 33.3, 0.0, (4.0, 9.0, 7.5), (0.25, 0.25))
    o2 = M.ObjectBelief(19.6, 42.6, 0.0, (4.0, 16.0, 8.0), (0.25, 0.25))
    assert skills.plan(parse_action("tap(o1,left,10)"), o1, skills.q_home, neighbours=[o2]).notes == [M.NO_CLEAR_DESCENT]


def test_near_push_is_not_stopped_and_moves_its_object():
    from diagrams.run_action import simulate_action
    from relaff_drake.scene import parse_scene

    scene = parse_scene({"objects": [dict(zip(("id", "model", "x", "y"), o)) for o in NEAR_PUSH]})
    out = simulate_action(scene, parse_action("push(o2,right,15)"), check_reach=False)
    assert out.status.stopped_by_force is None  # was "approach": the paddle hit o1 on the way
    dx, dy = out.displacement("o2")
    assert 10.0 < dy < 18.0
    assert np.hypot(*out.displacement("o1")) < 0.5  # the neighbour is left alone


def test_applicability_paddle_spans_match_the_pushing_hands(skills):
    # transition.dc's paddle_span/3 facts (the level paddle's reach across a push, from the object's
    # centre in table x; the applicability's sweeps/1 and the model's swept_to/1 use them) against
    # forward kinematics of the planned stroke's start.
    import re

    from relaff_drake.frames import world_to_table_point
    from relaff_drake.learning.dcwriter import TRANSITION_DC

    facts = {m[0]: (float(m[1]), float(m[2])) for m in
             re.findall(r"^paddle_span\((\w+), (-?[\d.]+), (-?[\d.]+)\)\.", TRANSITION_DC.read_text(), re.M)}
    assert set(facts) == {"left", "right", "both"}
    for x, y in ((-15.0, 35.0), (0.0, 40.0), (15.0, 35.0)):
        belief = M.ObjectBelief(x, y, 0.0, SPRISM)
        for arm, (lo, hi) in facts.items():
            action = parse_action(f"push(o1,{arm},15)")
            q = skills.plan(action, belief, skills.q_home).segments[1].knots[0]
            skills.ik.plant.SetPositions(skills.ik.context, q)
            xs = []
            for s in M.hand_strokes(action, belief):
                X_WH = skills.ik.plant.CalcRelativeTransform(skills.ik.context, skills.ik.plant.world_frame(),
                                                             skills.ik.hand_frame[s.arm])
                xs += [world_to_table_point(p)[0] - x for p in X_WH.multiply(M.PADDLE_POINTS_H.T).T]
            assert min(xs) == pytest.approx(lo, abs=1.0) and max(xs) == pytest.approx(hi, abs=1.0), (arm, x, y)


def test_applicability_push_room_matches_the_descending_paddle(skills):
    # planning/applicability.dc's push_blocked/2 (where a pushing paddle comes down, from the
    # object's back face along the stroke) against forward kinematics of the planned descent: every
    # paddle point lower than the lowest box of the catalogue lies in that band.
    import re

    from planning.domain import APPLICABILITY_DC
    from relaff_drake.frames import world_to_table_point

    near, far = map(float, re.search(r"YS - DS / 2 < YO - DO / 2 - ([\d.]+), YS \+ DS / 2 > YO - DO / 2 - ([\d.]+)",
                                     APPLICABILITY_DC.read_text()).groups())
    lowest_box_cm = min(m.size_cm[2] for m in CATALOGUE.values())
    for x, y in ((-15.0, 35.0), (0.0, 40.0), (15.0, 35.0), (-8.0, 50.0)):
        belief = M.ObjectBelief(x, y, 0.0, SPRISM)
        back = y - SPRISM[1] / 2
        for arm in ("left", "right", "both"):
            action = parse_action(f"push(o1,{arm},15)")
            approach = skills.plan(action, belief, skills.q_home).segments[0]
            trajectory = approach.trajectory()
            ys = []
            for t in np.linspace(approach.duration - M.DESCENT_S, approach.duration, 30):
                skills.ik.plant.SetPositions(skills.ik.context, trajectory.value(t).ravel())
                for s in M.hand_strokes(action, belief):
                    X_WH = skills.ik.plant.CalcRelativeTransform(skills.ik.context, skills.ik.plant.world_frame(),
                                                                 skills.ik.hand_frame[s.arm])
                    p = world_to_table_point(X_WH.multiply(M.PADDLE_POINTS_H.T).T)
                    ys += list(p[p[:, 2] < lowest_box_cm, 1] - back)
            assert ys and -far < min(ys) and max(ys) < -near, (arm, x, y, min(ys), max(ys))


def test_a_paddle_leaning_past_the_face_comes_down_further_back(skills):
    # The left arm pushing a big prism near the robot on the right side must fold: at the nominal
    # pre-action pose its paddle leaned 0.4 cm past the box's back face and came down on the box's
    # top edge, and the force trigger stopped the approach (eval/physics g3_n3_c02, in every
    # physics run). The hand now comes down further back and the stroke is made.
    from diagrams.run_action import simulate_action
    from relaff_drake.scene import parse_scene

    belief = M.ObjectBelief(-16.5, 25.1, 0.0, (4.0, 14.5, 9.0))
    action = parse_action("push(o1,left,25)")
    strokes = M.hand_strokes(action, belief)
    assert skills._leans_past_face(strokes, skills._solve_starts(strokes, skills.q_home)[0], action, belief)
    plan = skills.plan(action, belief, skills.q_home)
    assert plan.notes == [M.LEANED_BACK.format(1.0)]
    scene = parse_scene({"objects": [{"id": "o1", "model": "bprism_a", "x": -16.5, "y": 25.1}]}, "s")
    out = simulate_action(scene, action)
    assert out.status.stopped_by_force is None
    assert 20.0 < out.displacement("o1")[1] < 26.0
    # an ordinary push keeps the nominal gap
    assert skills.plan(parse_action("push(o1,left,15)"), M.ObjectBelief(0.0, 40.0, 0.0, SPRISM), skills.q_home).notes == []
