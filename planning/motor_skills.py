"""Motor skills (paper sections 3.1 and 4.1): tap, push and the two-arm push as IK-planned hand paths.

An action starts at the object's landmark point for its direction (the side point for a tap, the
near point for a push), taken from what the robot *believes* about the object (``ObjectBelief``:
table frame, cm, degrees). The hand's contact point is placed ``PRE_ACTION_GAP_CM`` before that
point (further where the belief is uncertain: ``approach_gap_cm``), then moves in a straight
Cartesian line to where the action's distance takes it from there, releases and retreats home.
Between home and the object the paddles travel above the boxes and come down over the pre-action
pose, checked by forward kinematics (they must not touch the object, a neighbour or the
table before the stroke: a touch fires the force trigger). Joint targets come from Drake's
``InverseKinematics`` (SNOPT) on a robot-only plant, solved at knots along each path and joined by
cubic splines; the plant's PD actuators track them.

A plan is a list of ``Segment``s (joint-space knots and times); the ActionExecutor
(planning/action_executor.py) plays them and stops a guarded segment on unexpected contact.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from models import robot as R
from relaff_drake.actions import Action
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.errors import UserError
from relaff_drake.frames import (table_to_world_point, table_to_world_vector, world_to_table_xy,
                                 yaw_table_to_world)
from relaff_drake.scene import footprint_corners

# Where the hand meets the object: height of the contact point above the table, and how far before
# the landmark point the pre-action pose puts it (the paper's "pre-action position next to the object").
CONTACT_HEIGHT_M = 0.05
PRE_ACTION_GAP_CM = 2.0
# Where the believed position is uncertain the hand keeps further off, so that it does not come down
# on the object: the gap is at least APPROACH_SIGMAS standard deviations of the believed face (along
# the stroke) plus APPROACH_MARGIN_CM. In the fault evaluation (perception noise 1 cm, belief sigma
# about 0.9 cm) the force trigger stopped 21 of the 39 approaches whose believed face lay more than
# 1 cm beyond the true one, and 13 of the 211 whose believed face lay less than 0.5 cm beyond it (or
# short of it): about 1.3 cm of the 2 cm gap is slack.
# With the clean stereo belief (sigma 0.26 cm on average) the gap stays 2 cm. The stroke grows by
# as much as the gap, so that it ends where it would have (the effect the model learned).
APPROACH_SIGMAS = 2.5
APPROACH_MARGIN_CM = 0.7
# The hand comes down onto the pre-action pose from up to this far above and behind it; after the
# stroke it releases (backs off) and lifts before going home.
APPROACH_LIFT_M = 0.14
APPROACH_BACK_M = 0.03
RELEASE_BACK_M = 0.02
RETREAT_LIFT_M = 0.10
# The hands move between home and above the object with their contact point this high over the
# table (m): every point of the paddle is within 0.112 m of it, so whatever the hand's orientation
# it clears the tallest box (9 cm) by more than 4 cm. Their speed there (m/s).
TRANSIT_HEIGHT_M = 0.26
TRANSIT_SPEED_M_S = 0.8
# Outside the column above the pre-action pose, the paddle's lowest corner stays this high (m): the
# tallest box of the catalogue and 2 cm.
CLEAR_OF_BOXES_M = max(m.size_cm[2] for m in CATALOGUE.values()) / 100.0 + 0.02
# A move between two postures is cut into at most 2**MOVE_SPLITS joint-space pieces, through IK
# postures with the hands high, until no piece takes the paddle below its floor (less this
# tolerance); its knots are at most MOVE_KNOT_RAD apart in every joint.
MOVE_SPLITS = 4
MOVE_TOLERANCE_M = 0.01
MOVE_KNOT_RAD = 0.15
# The heights (m) a midpoint posture's hands are raised to, tried in turn (0: where they are).
MOVE_MID_HEIGHTS_M = (TRANSIT_HEIGHT_M, 0.22, 0.18, 0.0)
# Two-arm push: hand centres spaced by the object's width less one hand, at least this (cm).
TWO_ARM_MIN_SPACING_CM = 7.5
HAND_WIDTH_CM = R.HAND_WIDTH_M * 100
# Speeds: the stroke (hand, m/s) and joint-space moves (rad/s, the largest joint).
STROKE_SPEED_M_S = 0.25
JOINT_SPEED_RAD_S = 4.0
# Durations (s) of the short Cartesian pieces: the descent onto the pre-action pose, the release
# off the object.
DESCENT_S = 0.3
RELEASE_S = 0.2
MIN_SEGMENT_S = 0.3
KNOT_SPACING_M = 0.02
# The shortest knot step a free (position-only) line tries before it gives up.
MIN_FREE_STEP_M = 0.004
# A hand rising beside the object may reach this much further towards it than where it started (m).
BEHIND_SLACK_M = 0.003
# Consecutive knots of a Cartesian line may differ by at most this in any joint (no branch jumps).
MAX_KNOT_JUMP_RAD = 0.5
# IK tolerances: contact point within 2 mm; the face normal within 30 degrees of the stroke
# direction (tilted up or down) but turned at most 5 degrees sideways (a sideways turn strikes the
# box with a corner and spins it); fingers within 10-12 degrees of level or of straight down, so
# that the paddle's lower edge meets a box face along a level line (a sloping edge strikes with one
# corner).
POSITION_TOL_M = 0.002
# Each knot of a stroke is solved from the one before, so with a box centred on its target the
# contact point settles on the box's near side: every stroke ended 2 mm short of its end. A
# stroke's box therefore lies ahead of its target along the stroke (ArmIK.solve's ``lead``): the
# contact point reaches the target, and may pass it by at most 2 * POSITION_TOL_M. At the edge of
# the arm's reach, where it cannot, the centred box is taken (the action space is unchanged).
NORMAL_CONE_DEG = 30.0
NORMAL_SIDEWAYS_DEG = 5.0
# A tap's face tilted downwards (its normal below the horizontal) meets the box with its upper edge,
# near the top of the 8 cm slab, and tips it over its leading bottom edge: a 20 cm tap of a lone big
# prism tipped it at 3 of 16 cells of either arm's action space. So a tap's IK first asks for the
# normal at most this far below the horizontal (a level face, or one whose lower edge leads), and
# only where no such posture exists takes the whole cone: the action space stays the same. With it
# none of 64 taps tipped a box (benchmarks/tap_tipping.py, which prints each tap's normal). At the
# cells where IK falls back (2-3 in 16, e.g. the far reach) a tap can still tip one. The limit was
# 5 degrees until issue 7's session 17: IK sat at it, the narrow box leaned 5 degrees against the
# paddle and fell back when the stroke ended, and taps carried their box 0.4 cm short. With 0 they
# carry it 0.2-0.3 cm further and tip none either.
TAP_MAX_DOWN_TILT_DEG = 0.0
# The finger axis's angle from straight down (deg) in each mode, tried in this order: "down" first,
# as a hanging paddle covers 2 x 6 cm of table and a level one 2 x 14 cm (less likely to land on a
# neighbour).
FINGER_MODES = {"down": (0.0, 12.0), "level": (80.0, 100.0)}
IK_RESTARTS = 6
# Every paddle corner stays this far above the table top.
TABLE_CLEARANCE_M = 0.008
PADDLE_CORNERS_H = [np.array([sx * R.HAND_THICKNESS_M / 2, sy * R.HAND_WIDTH_M / 2, z])
                    for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, -R.HAND_M)]
# Points on the paddle's surface (hand frame), for checking it against the object acted on.
PADDLE_POINTS_H = np.array([[x, y, z] for x in np.linspace(-1, 1, 3) * R.HAND_THICKNESS_M / 2
                            for y in np.linspace(-1, 1, 4) * R.HAND_WIDTH_M / 2
                            for z in np.linspace(0.0, -R.HAND_M, 8)])
# On the way to the pre-action pose the paddle keeps this far from the believed box (m).
TARGET_MARGIN_M = 0.005
# Home: both hands raised beside the shoulders, out of the workspace.
HOME_CONTACT_W = {"right": (0.42, 0.20, 0.22), "left": (-0.42, 0.20, 0.22)}


def _table_cm(p_W) -> str:
    """A world point's table-frame (x, y) as "x, y" in cm with one decimal, for error messages."""
    x, y = world_to_table_xy(p_W[0], p_W[1])
    return f"{x:.1f}, {y:.1f}"


@dataclass(frozen=True)
class ObjectBelief:
    """What the robot believes about the object it acts on (table frame: cm, degrees)."""

    x: float
    y: float
    yaw_deg: float
    size_cm: tuple[float, float, float]
    std_cm: tuple[float, float] = (0.0, 0.0)  # standard deviation of the believed x and y


def approach_gap_cm(action_dir: tuple[float, float], belief: ObjectBelief) -> float:
    """How far before the landmark point the hand comes down (cm): PRE_ACTION_GAP_CM, or more where
    the belief is uncertain along the stroke (see APPROACH_SIGMAS)."""
    u = np.array(action_dir, dtype=float)
    sigma = float(np.hypot(u[0] * belief.std_cm[0], u[1] * belief.std_cm[1]))
    return max(PRE_ACTION_GAP_CM, APPROACH_MARGIN_CM + APPROACH_SIGMAS * sigma)


@dataclass(frozen=True)
class BoxObstacle:
    """A box standing on the table (world, m): centre of its footprint, yaw about Z, half sizes."""

    centre_W: np.ndarray
    yaw_rad: float
    half_m: np.ndarray

    @staticmethod
    def from_belief(belief: ObjectBelief, margin_m: float = TARGET_MARGIN_M) -> "BoxObstacle":
        sx, sy, sz = (v / 100.0 for v in belief.size_cm)
        return BoxObstacle(table_to_world_point(belief.x, belief.y, 0.0), yaw_table_to_world(belief.yaw_deg),
                           np.array([sx / 2 + margin_m, sy / 2 + margin_m, sz + margin_m]))

    def contains_any(self, p_W: np.ndarray) -> bool:
        """Whether any of the points (rows, world) lies inside the box (its height: 0 to half_m[2])."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        d = p_W - self.centre_W
        x = c * d[:, 0] + s * d[:, 1]
        y = -s * d[:, 0] + c * d[:, 1]
        inside = (np.abs(x) < self.half_m[0]) & (np.abs(y) < self.half_m[1]) & (d[:, 2] < self.half_m[2])
        return bool(inside.any())


@dataclass(frozen=True)
class HandStroke:
    """One hand's straight stroke: contact point at the pre-action pose, direction and length (world, m)."""

    arm: str
    kind: str
    start_W: np.ndarray
    direction_W: np.ndarray
    distance_m: float

    @property
    def end_W(self) -> np.ndarray:
        return self.start_W + self.direction_W * self.distance_m


def landmark_cm(action_dir: tuple[float, float], belief: ObjectBelief) -> np.ndarray:
    """The object's landmark point (table x, y cm) for a stroke in ``action_dir``: the point of its
    footprint boundary, on the line through its centre, that the hand meets first."""
    u = np.array(action_dir, dtype=float)
    corners = footprint_corners(belief.x, belief.y, belief.size_cm[0], belief.size_cm[1], belief.yaw_deg)
    c = np.array([belief.x, belief.y])
    back = float(np.min((corners - c) @ u))  # <= 0: how far the footprint reaches against u
    return c + u * back


def face_shifts_cm(belief: ObjectBelief, first: float = 1.0) -> list[float]:
    """The FACE_SHIFTS_CM a tap may make along the face it strikes (table y): those within a quarter
    of the face's extent, smallest first, at each size the one of ``first``'s sign before the other."""
    face_cm = footprint_extent_cm(belief, (0.0, 1.0))
    return sorted((s for s in FACE_SHIFTS_CM if abs(s) <= face_cm / 4), key=lambda s: (abs(s), s * first < 0))


def footprint_extent_cm(belief: ObjectBelief, axis: tuple[float, float]) -> float:
    corners = footprint_corners(belief.x, belief.y, belief.size_cm[0], belief.size_cm[1], belief.yaw_deg)
    proj = corners @ np.array(axis, dtype=float)
    return float(proj.max() - proj.min())


def hand_strokes(action: Action, belief: ObjectBelief, extra_gap_cm: float = 0.0,
                 face_shift_cm: float = 0.0) -> list[HandStroke]:
    """The hand stroke(s) of ``action`` on an object believed to be at ``belief``.

    Args:
        action: tap/push with arm and distance (cm).
        belief: the object's believed centre, yaw, size and uncertainty (table frame, cm).
        extra_gap_cm: start this much further back still (LEAN_EXTRA_GAPS_CM).
        face_shift_cm: start this much aside, across the stroke (table +y for a tap, +x for a
            push; FACE_SHIFTS_CM).
    Returns:
        One HandStroke per arm used (left first for the two-arm push). The stroke starts
        approach_gap_cm (+ extra_gap_cm) before the landmark point and ends where it would from
        PRE_ACTION_GAP_CM.
    """
    u = action.direction  # table frame unit vector
    lm = landmark_cm(u, belief)
    gap = approach_gap_cm(u, belief) + extra_gap_cm
    across = np.array([abs(u[1]), abs(u[0])])  # +y for a tap (along x), +x for a push (along y)
    start = lm - np.array(u) * gap + across * face_shift_cm
    d_W = table_to_world_vector(u[0], u[1])
    d_W = d_W / np.linalg.norm(d_W)
    D = (action.distance_cm + gap - PRE_ACTION_GAP_CM) / 100.0
    if action.arm != "both":
        return [HandStroke(action.arm, action.kind, table_to_world_point(start[0], start[1], CONTACT_HEIGHT_M * 100),
                           d_W, D)]
    width = footprint_extent_cm(belief, (1.0, 0.0))
    spacing = max(width - HAND_WIDTH_CM, TWO_ARM_MIN_SPACING_CM)
    out = []
    for arm, side in (("left", +1.0), ("right", -1.0)):  # the left hand on the table's +x side
        p = start + np.array([side * spacing / 2, 0.0])
        out.append(HandStroke(arm, action.kind, table_to_world_point(p[0], p[1], CONTACT_HEIGHT_M * 100), d_W, D))
    return out


def perturb_strokes(strokes: list[HandStroke], sigma_cm: float, rng: np.random.Generator) -> list[HandStroke]:
    """The strokes with each start and end point moved by independent N(0, sigma^2) cm along the
    table's x and y (the evaluation's action-noise fault, as Faults.perturb_waypoints defines it):
    the hand then starts off its pre-action pose and strokes in a slightly wrong direction and length.

    Args:
        strokes: hand_strokes(...) output.
        sigma_cm: the noise's standard deviation (cm); 0 returns ``strokes`` itself, drawing nothing.
        rng: where the noise comes from (four draws per stroke: start dx, dy, end dx, dy).
    Returns:
        New HandStrokes (same arms, kinds and contact height).
    """
    if not sigma_cm:
        return strokes
    out = []
    for s in strokes:
        d = rng.normal(0.0, sigma_cm, 4)
        start = s.start_W + table_to_world_vector(d[0], d[1])
        end = s.end_W + table_to_world_vector(d[2], d[3])
        length = float(np.linalg.norm(end - start))
        # A stroke shrunk to (almost) nothing by huge noise keeps its direction: a face needs one.
        direction = (end - start) / length if length > 1e-4 else s.direction_W
        out.append(HandStroke(s.arm, s.kind, start, direction, length))
    return out


@dataclass
class Segment:
    """A joint-space path: knots q (N, 14) at times t (N,) from the segment's start."""

    name: str
    times: np.ndarray
    knots: np.ndarray
    guarded: bool  # stop on unexpected contact (approach and retreat)
    # "c2": a C2 cubic spline (smooth; it can overshoot between unevenly timed knots: the stroke,
    # the release); "shape": shape-preserving cubic, every joint monotone between knots (it stays
    # on the checked path: the approach and the retreat).
    interpolation: str = "c2"

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def trajectory(self):
        """The knots as a pydrake PiecewisePolynomial with zero end velocities (``interpolation``)."""
        from pydrake.trajectories import PiecewisePolynomial

        n = self.knots.shape[1]
        if len(self.times) < 2:
            return PiecewisePolynomial(self.knots[0].reshape(n, 1))
        if self.interpolation == "shape":
            return PiecewisePolynomial.CubicShapePreserving(self.times, self.knots.T,
                                                            zero_end_point_derivatives=True)
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            self.times, self.knots.T, np.zeros(n), np.zeros(n))


# The plan's note when the arm cannot follow the stroke to its end (IK fails along the line): the
# object moves less than the action says. Exploration leaves such rows out of the action space; the
# closed loop does not try the action again until the object's surroundings change.
STROKE_CUT_SHORT = "stroke cut short: the hand left the arm's reach"
# The plan's note when the wider gap of an uncertain belief (approach_gap_cm) put the pre-action
# pose out of reach and the nominal PRE_ACTION_GAP_CM was used.
NOMINAL_GAP = "the uncertain belief's wider gap was out of reach: the nominal gap was used"
# Where the arm must fold to reach (the tall big prisms near the robot, pushed by the arm of the
# other side), the paddle at the pre-action pose can lean past the object's face although its
# contact point is the gap behind it; it then came down on the box's top back edge and the force
# trigger stopped the approach (benchmarks/approach_contacts.py: 5 such pushes, 8 stops in the
# physics evaluations of sessions 9-10; docs/benchmarks.md). Then the hand comes down further back
# by the first of these that the arm reaches with the paddle behind the face (the stroke grows by
# as much, so it ends where it would). Leans of up to LEAN_TOLERANCE_CM are common (7% of push poses
# on a 4 cm grid lean at all, most by less, far from the robot too) and stopped nothing; the ones
# that stopped leaned 0.3-0.8 cm. The wider gap moves the descent that much beyond push_blocked/2's
# band in planning/applicability.dc.
LEAN_EXTRA_GAPS_CM = (1.0, 2.0)
LEAN_TOLERANCE_CM = 0.2
LEANED_BACK = "the paddle leaned past the object's face at the pre-action pose: the hand came down {:g} cm further back"
# A tap's paddle, level and 14 cm long, runs from 11 cm on the robot's side of the object's centre
# to 3.5 cm on the far side and turns by up to 10 degrees about the vertical: at the pre-action
# pose, or coming down onto it from behind or straight, it can reach over a neighbour beside the
# hand and come down on its top edge (5 of the 6 stopped tap approaches of the physics evaluations
# at 98aa6b6 that replay from their records; benchmarks/approach_contacts.py, docs/benchmarks.md).
# Then (for a push as for a tap) the pre-action pose and a straight descent are solved again with
# every paddle corner behind the face of each such neighbour that the contact point lies furthest
# outside of (keep_out_plane), where the arm can; elsewhere nothing changes.
KEPT_OFF = "the paddle would have come down on a neighbour: it was turned to keep off it"
# The action spaces are IK maps on a 2 cm grid (planning/reachability.py), so at the edge of an arm's
# reach a cell can say yes where the pre-action pose itself has no IK solution: a left tap of a big
# prism in eval/idealised_belief.json's g3_n2_c08 was refused at table (-1.5, 27.3) cm in every
# physics run, and every plan the search found for that scene needs it. Then a tap comes down at
# the first of these shifts along the object's face (table y, away from the robot first: the arms
# reach further there) that the arm reaches, no more than a quarter of the face's length off its
# centre: the level paddle still strikes the face, 1 cm off-centre on g3_n2_c08's 16 cm face.
# (Strokes given to plan(), as the action-noise fault's, are made as given.)
FACE_SHIFTS_CM = (1.0, -1.0, 2.0, -2.0)
SHIFTED_ALONG_FACE = "the pre-action pose was out of reach: the hand came down {:+g} cm along the object's face"
# A tap's paddle can reach over a neighbour's corner where no turn keeps it off (KEPT_OFF's IK has no
# solution): eval/idealised_belief.json's g2_n3_c07 on its true poses, o1 (a small prism turned 82
# degrees by a neighbour) tapped by the right arm, the level paddle's far end 0.9 cm past the near
# face of the big prism o2 beside the hand. (In two of three physics runs the force trigger stopped
# that approach on o2's corner; there o2 had toppled, and perceived 5 degrees off its yaw it lay
# clear of the paddle in the belief.) Then the tap tries FACE_SHIFTS_CM along the face as above,
# away from the neighbours it would meet first, within a quarter of the face, each with the same
# ways down.
SHIFTED_OFF_NEIGHBOUR = "the paddle would have come down on a neighbour: the hand came down {:+g} cm along the object's face"
# Where nothing keeps off, the hand comes down as it would have, and the plan says so.
NO_CLEAR_DESCENT = "the paddle may come down on a neighbour: no way down found that keeps off it"
# The plane lies this much beyond the box's margin, so that IK's solutions on it (the cost pulls the
# paddle there) count as clear of the box within the solver's tolerance.
KEEP_OUT_SLACK_M = 0.002


def keep_out_plane(p_W: np.ndarray, box: BoxObstacle) -> tuple[np.ndarray, float] | None:
    """The vertical plane (u_W, limit) along the side face of ``box`` (its margin and KEEP_OUT_SLACK_M
    beyond) that the point p_W lies furthest outside of, as ArmIK.solve's ``behind`` takes it: points
    c with c . u_W <= limit lie on p_W's side. None where p_W lies inside the box's footprint."""
    c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
    axes = (np.array([c, s, 0.0]), np.array([-s, c, 0.0]))  # the box's x and y axes, world
    d = p_W - box.centre_W
    local = np.array([float(d @ axes[0]), float(d @ axes[1])])
    outside = np.abs(local) - box.half_m[:2]
    i = int(np.argmax(outside))
    if outside[i] <= 0.0:
        return None
    n = np.sign(local[i]) * axes[i]  # the face's outward normal
    return -n, -float(box.centre_W @ n + box.half_m[i] + KEEP_OUT_SLACK_M)


@dataclass
class ActionPlan:
    action: Action
    segments: list[Segment]
    notes: list[str] = field(default_factory=list)  # e.g. a stroke cut short by reach

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.segments)


class ActionUnreachable(UserError):
    """No IK solution for a pose the action needs: the object is outside that arm's action space."""


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling s(tau) on [0, 1] (the iCub's Cartesian controller profile)."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


class ArmIK:
    """Inverse kinematics of the robot's hands on a robot-only MultibodyPlant (no contact, no objects).

    Positions q are the robot's 14 joint angles in this plant's order (left arm, then right arm),
    which is also the order of the station's robot actuators.
    """

    def __init__(self, seed: int = 0):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.plant = MultibodyPlant(0.0)
        parser = Parser(self.plant)
        parser.package_map().Add(R.PACKAGE_NAME, str(R.MODELS_DIR))
        parser.AddModels(url=R.ROBOT_URL)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.lower = self.plant.GetPositionLowerLimits()
        self.upper = self.plant.GetPositionUpperLimits()
        self.arm_index = {
            arm: np.array([self.plant.GetJointByName(n).position_start() for n in R.joint_names(arm)])
            for arm in R.ARMS
        }
        self.hand_frame = {arm: self.plant.GetFrameByName(R.hand_body(arm)) for arm in R.ARMS}
        self.rng = np.random.default_rng(seed)
        self.q_home = self._solve_home()

    @property
    def num_q(self) -> int:
        return self.plant.num_positions()

    def _solve_home(self) -> np.ndarray:
        q = (self.lower + self.upper) / 2
        for arm in R.ARMS:
            sol = self.solve(arm, None, np.array(HOME_CONTACT_W[arm]), None, q)
            if sol is None:
                raise RuntimeError(f"no IK solution for the {arm} arm's home posture")
            q = sol
        return q

    def solve(self, arm: str, kind: str | None, p_WC: np.ndarray, d_W: np.ndarray | None,
              q_seed: np.ndarray, restarts: int = IK_RESTARTS, finger_mode: str | None = None,
              behind: Sequence[tuple[np.ndarray, float]] = (), lead: bool = False) -> np.ndarray | None:
        """Joint angles putting ``arm``'s contact point at p_WC with its ``kind`` face towards d_W.

        The other arm keeps its angles from ``q_seed``; the solution stays close to ``q_seed``.
        Args:
            arm: "left" | "right".
            kind: "tap" | "push" (which face; None with d_W None: position only, the tap point).
            p_WC: target contact point, world (m).
            d_W: unit stroke direction the face must look along, or None (position only).
            q_seed: 14 joint angles to start from (and stay near).
            restarts: random restarts after a failed first try (per finger mode).
            finger_mode: "level" | "down" (FINGER_MODES), or None to try both.
            behind: planes (u_W, limit): every paddle corner c keeps c . u_W <= limit (m), i.e.
                stays behind each vertical plane across its horizontal unit vector u_W.
            lead: the contact point may lead p_WC along d_W by up to 2 * POSITION_TOL_M but not
                lag it (a stroke's knots, see POSITION_TOL_M); where no posture does, the box
                centred on p_WC.
        Returns:
            14 joint angles, or None when no solution was found.
        """
        from pydrake.solvers import Solve

        modes = [None] if d_W is None else ([finger_mode] if finger_mode else list(FINGER_MODES))
        tilts = [TAP_MAX_DOWN_TILT_DEG, None] if (d_W is not None and kind == "tap") else [None]
        # Where the arm cannot lead its target (the edge of its reach) the centred box is taken, as
        # the tilt limit falls back on the cone: either way the action space stays the same.
        leads = [True, False] if (lead and d_W is not None) else [False]
        mine = self.arm_index[arm]
        for max_down_tilt_deg, lead_box in itertools.product(tilts, leads):  # a level palm first
            for mode in modes:
                prog, q = self._program(arm, kind, p_WC, d_W, q_seed, mode, behind, max_down_tilt_deg, lead_box)
                for attempt in range(1 + restarts):
                    guess = np.array(q_seed, dtype=float)
                    if attempt > 0:
                        guess[mine] = self.rng.uniform(self.lower[mine], self.upper[mine])
                    prog.SetInitialGuess(q, guess)
                    result = Solve(prog)
                    if result.is_success():
                        return result.GetSolution(q)
        return None

    def _program(self, arm, kind, p_WC, d_W, q_seed, mode, behind=(), max_down_tilt_deg=None, lead=False):
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.inverse_kinematics import InverseKinematics

        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q = ik.q()
        H = self.hand_frame[arm]
        W = self.plant.world_frame()
        p_HC = R.contact_point_H(arm, kind or "tap")
        centre_W = p_WC + POSITION_TOL_M * d_W if (lead and d_W is not None) else p_WC
        ik.AddPositionConstraint(H, p_HC, W, centre_W - POSITION_TOL_M, centre_W + POSITION_TOL_M)
        if d_W is not None:
            n_H = R.contact_normal_H(arm, kind)
            ik.AddAngleBetweenVectorsConstraint(W, d_W, H, n_H, 0.0, math.radians(NORMAL_CONE_DEG))
            side_W = np.cross([0.0, 0.0, 1.0], d_W)
            ik.AddAngleBetweenVectorsConstraint(W, side_W / np.linalg.norm(side_W), H, n_H,
                                                math.radians(90 - NORMAL_SIDEWAYS_DEG),
                                                math.radians(90 + NORMAL_SIDEWAYS_DEG))
            ik.AddAngleBetweenVectorsConstraint(W, np.array([0.0, 0.0, -1.0]), H, R.FINGER_AXIS_H,
                                                *np.radians(FINGER_MODES[mode]))
            if max_down_tilt_deg is not None:  # the face's normal at least 90 - tilt from straight down
                ik.AddAngleBetweenVectorsConstraint(W, np.array([0.0, 0.0, -1.0]), H, n_H,
                                                    math.radians(90 - max_down_tilt_deg), math.pi)
        # Every corner of the paddle clear of the table top.
        for corner in PADDLE_CORNERS_H:
            ik.AddPositionConstraint(H, corner, W, np.array([-np.inf, -np.inf, TABLE_CLEARANCE_M]),
                                     np.array([np.inf, np.inf, np.inf]))
        for u, limit in behind:
            X_WA = RigidTransform(RotationMatrix(np.column_stack([u, np.cross([0.0, 0.0, 1.0], u), [0, 0, 1.0]])),
                                  np.zeros(3))  # frame A's x axis along u
            for corner in PADDLE_CORNERS_H:
                ik.AddPositionConstraint(H, corner, W, X_WA, np.full(3, -np.inf), np.array([limit, np.inf, np.inf]))
        prog = ik.get_mutable_prog()
        other = self.arm_index["left" if arm == "right" else "right"]
        prog.AddBoundingBoxConstraint(q_seed[other], q_seed[other], q[other])
        prog.AddQuadraticErrorCost(np.eye(len(q)), q_seed, q)
        return prog, q

    def hand_pose_W(self, arm: str, q: np.ndarray):
        """Forward kinematics: the pose X_WH of ``arm``'s hand frame at q (a RigidTransform, world, m)."""
        self.plant.SetPositions(self.context, q)
        return self.plant.CalcRelativeTransform(self.context, self.plant.world_frame(), self.hand_frame[arm])

    def finger_mode(self, arm: str, q: np.ndarray) -> str:
        """Which FINGER_MODES posture ``arm`` is in at q ("down" or "level")."""
        f = self.hand_pose_W(arm, q).rotation().matrix() @ R.FINGER_AXIS_H
        return "down" if -f[2] > math.cos(math.radians(45)) else "level"

    def contact_point_W(self, arm: str, kind: str, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the contact point of ``arm``'s ``kind`` face at q (world, m)."""
        return self.hand_pose_W(arm, q).multiply(R.contact_point_H(arm, kind))


class MotorSkills:
    """Plans the paper's actions as joint-space segments (approach, stroke, release, retreat)."""

    def __init__(self, ik: ArmIK | None = None, seed: int = 0):
        self.ik = ik or ArmIK(seed)

    @property
    def q_home(self) -> np.ndarray:
        return self.ik.q_home

    def _line(self, strokes: list[HandStroke], starts: dict, ends: dict, q0: np.ndarray,
              duration: float, name: str, guarded: bool, allow_short: bool = False,
              keep_face: bool = True, behind: dict | None = None, lead: bool = False) -> tuple[Segment, bool]:
        """Straight Cartesian lines of every stroke's hand from starts[arm] to ends[arm] (world).

        With ``allow_short`` a line that leaves the arm's reach ends at its last reachable knot
        (the flag returned says so); ``keep_face`` keeps the action's face orientation;
        ``behind[arm]``: planes that hand's paddle keeps behind; ``lead``: each knot's contact
        point at or ahead of its target along the stroke, never behind it (ArmIK.solve).
        """
        behind = behind or {}
        length = max(float(np.linalg.norm(ends[s.arm] - starts[s.arm])) for s in strokes)
        n = max(2, int(math.ceil(length / KNOT_SPACING_M)) + 1)
        taus = np.linspace(0.0, 1.0, n)
        q = np.array(q0, dtype=float)
        modes = {s.arm: self.ik.finger_mode(s.arm, q) for s in strokes}
        knots, times = [q.copy()], [0.0]
        for tau in taus[1:]:
            sv = float(min_jerk(np.array(tau)))
            for s in strokes:
                p = starts[s.arm] + (ends[s.arm] - starts[s.arm]) * sv
                planes = behind.get(s.arm, ())
                sol = self.ik.solve(s.arm, s.kind, p, s.direction_W if keep_face else None, q, restarts=1,
                                    finger_mode=modes[s.arm], behind=planes, lead=lead)
                if sol is None and keep_face:
                    sol = self._from_map(s, p, q, planes, lead)
                if sol is None:
                    if allow_short:
                        return Segment(name, np.array(times), np.array(knots), guarded), True
                    raise ActionUnreachable(
                        f"no IK solution for the {s.arm} hand at table "
                        f"({_table_cm(p)}) cm during the {name}")
                q = sol
            knots.append(q.copy())
            times.append(tau * duration)
        return Segment(name, np.array(times), np.array(knots), guarded), False

    def _from_map(self, s: HandStroke, p_W: np.ndarray, q: np.ndarray,
                  behind: Sequence[tuple[np.ndarray, float]] = (), lead: bool = False) -> np.ndarray | None:
        """IK at p_W started from the reachability map's posture there; refused if it jumps."""
        from planning.reachability import seed_posture

        seed7 = seed_posture(s.arm, s.kind, *world_to_table_xy(p_W[0], p_W[1]))
        if seed7 is None:
            return None
        guess = q.copy()
        guess[self.ik.arm_index[s.arm]] = seed7
        sol = self.ik.solve(s.arm, s.kind, p_W, s.direction_W, guess, restarts=0, behind=behind, lead=lead)
        if sol is None or np.max(np.abs(sol - q)) > MAX_KNOT_JUMP_RAD:
            return None
        return sol

    def _solve_starts(self, strokes: list[HandStroke], q: np.ndarray,
                      behind: dict | None = None) -> tuple[np.ndarray, HandStroke | None]:
        """The pre-action posture of every stroke's hand in turn from q, and the first stroke whose
        pre-action pose has no IK solution (None: all have one); ``behind`` as for ``_line``."""
        behind = behind or {}
        for s in strokes:
            sol = self._solve_start(s, q, behind.get(s.arm, ()))
            if sol is None:
                return q, s
            q = sol
        return q, None

    def _solve_start(self, s: HandStroke, q: np.ndarray,
                     behind: Sequence[tuple[np.ndarray, float]] = ()) -> np.ndarray | None:
        """IK for a stroke's pre-action pose, in the finger mode that also reaches the stroke's end.

        Starts from the reachability map's stored posture there when there is one (so that the
        executor agrees with the action space), else from ``q``, with restarts.
        """
        from planning.reachability import seed_posture

        seed7 = seed_posture(s.arm, s.kind, *world_to_table_xy(s.start_W[0], s.start_W[1]))
        guess = q.copy()
        if seed7 is not None:
            guess[self.ik.arm_index[s.arm]] = seed7
        first = None
        for mode in FINGER_MODES:
            sol = self.ik.solve(s.arm, s.kind, s.start_W, s.direction_W, guess, restarts=2, finger_mode=mode,
                                behind=behind)
            if sol is None:
                continue
            first = first if first is not None else sol
            if self.ik.solve(s.arm, s.kind, s.end_W, s.direction_W, sol, restarts=2, finger_mode=mode) is not None:
                return sol
        return first

    def _free_line(self, strokes: list[HandStroke], q0: np.ndarray, ends: dict, name: str,
                   behind: bool = False, avoid: tuple[BoxObstacle, ...] = ()) -> Segment:
        """The acting hands' contact points in straight lines from where they are at q0 to ends[arm]
        (world), the face free: position-only IK, each knot from the last without restarts (so the
        hand keeps its orientation as far as it can and never jumps to another posture branch),
        the step halved down to MIN_FREE_STEP_M where the solver does not follow; the line ends
        early where the arm cannot go on. The hand moves with minimum-jerk timing, no faster
        than TRANSIT_SPEED_M_S nor its joints than JOINT_SPEED_RAD_S. With ``behind`` no paddle
        corner comes nearer the object (further along the stroke's direction) than at q0, by
        more than BEHIND_SLACK_M: a hand rising beside the object turns its fingers away from it;
        the line also ends where a paddle would enter one of the boxes ``avoid``."""
        starts = {s.arm: self.ik.contact_point_W(s.arm, s.kind, q0) for s in strokes}
        limits = {s.arm: ((s.direction_W, self._front_m(s, q0) + BEHIND_SLACK_M),) if behind else ()
                  for s in strokes}
        length = max(float(np.linalg.norm(ends[s.arm] - starts[s.arm])) for s in strokes)
        if length < 1e-3:
            return Segment(name, np.array([0.0]), np.array([q0]), True)
        q, f = np.array(q0, dtype=float), 0.0
        knots, fracs = [q], [0.0]
        step = KNOT_SPACING_M / length
        while f < 1.0 - 1e-9:
            f_next = min(1.0, f + step)
            sol = q
            for s in strokes:
                p = starts[s.arm] + (ends[s.arm] - starts[s.arm]) * f_next
                sol = self.ik.solve(s.arm, s.kind, p, None, sol, restarts=0, behind=limits[s.arm])
                if sol is None:
                    break
            if sol is None or np.max(np.abs(sol - q)) > MAX_KNOT_JUMP_RAD or self._hits(strokes, sol, avoid):
                if step * length <= MIN_FREE_STEP_M:
                    break
                step /= 2
                continue
            q, f = sol, f_next
            knots.append(q)
            fracs.append(f)
            step = KNOT_SPACING_M / length
        if len(knots) < 2:
            return Segment(name, np.array([0.0]), np.array([q0]), True)
        knots = np.array(knots)
        reached = fracs[-1] * length
        dq = float(np.sum(np.max(np.abs(np.diff(knots, axis=0)), axis=1)))
        T = max(MIN_SEGMENT_S, 1.5 * reached / TRANSIT_SPEED_M_S, 1.5 * dq / JOINT_SPEED_RAD_S)
        # The time at which the minimum-jerk profile reaches each knot's fraction of the way.
        grid = np.linspace(0.0, 1.0, 201)
        taus = np.interp(np.array(fracs) / fracs[-1], min_jerk(grid), grid)
        return Segment(name, taus * T, knots, True)

    def _up(self, strokes: list[HandStroke], q: np.ndarray, height_m: float) -> dict:
        """Each acting hand's contact point at q, raised to at least ``height_m`` (world)."""
        out = {}
        for s in strokes:
            p = self.ik.contact_point_W(s.arm, s.kind, q)
            out[s.arm] = np.array([p[0], p[1], max(p[2], height_m)])
        return out

    def plan(self, action: Action, belief: ObjectBelief, q_now: np.ndarray,
             strokes: list[HandStroke] | None = None, neighbours: Sequence[ObjectBelief] = ()) -> ActionPlan:
        """The whole action from the robot's current joint angles back to home.

        Args:
            strokes: the hand strokes to make instead of ``hand_strokes(action, belief)`` (e.g.
                perturbed by ``perturb_strokes``).
            neighbours: the other objects as the robot believes them: the way to the pre-action
                pose keeps off them as it keeps off the object itself (not the stroke: pushing a
                neighbour along is the action's effect; nor the way home, as the stroke has moved
                what they were believed to be).
        Raises:
            ActionUnreachable: the pre-action pose or the stroke's start has no IK solution.
        """
        q_now = np.asarray(q_now, dtype=float)
        segments: list[Segment] = []
        notes: list[str] = []

        # Pre-action pose first: if it is unreachable nothing moves. The wider gap an uncertain
        # belief asks for may start the hand beyond the arm's reach (the action spaces are mapped
        # for PRE_ACTION_GAP_CM): then the nominal gap is tried, and the plan says so.
        own_strokes, gap_belief, shift = strokes is None, belief, 0.0
        if own_strokes:
            strokes = hand_strokes(action, belief)
            q_pre, failed = self._solve_starts(strokes, q_now)
            if failed is not None and belief.std_cm != (0.0, 0.0):
                gap_belief = replace(belief, std_cm=(0.0, 0.0))
                nominal = hand_strokes(action, gap_belief)
                q_nominal, failed_nominal = self._solve_starts(nominal, q_now)
                if failed_nominal is None:
                    strokes, q_pre, failed = nominal, q_nominal, None
                    notes.append(NOMINAL_GAP)
            if failed is not None and action.kind == "tap":
                for shift in face_shifts_cm(belief):
                    shifted = hand_strokes(action, gap_belief, face_shift_cm=shift)
                    q_shifted, failed_shifted = self._solve_starts(shifted, q_now)
                    if failed_shifted is None:
                        strokes, q_pre, failed = shifted, q_shifted, None
                        if approach_gap_cm(action.direction, gap_belief) != approach_gap_cm(action.direction, belief):
                            notes.append(NOMINAL_GAP)  # the shift was tried at the nominal gap
                        notes.append(SHIFTED_ALONG_FACE.format(shift))
                        break
                else:
                    shift = 0.0
            if failed is None and self._leans_past_face(strokes, q_pre, action, belief):
                for extra in LEAN_EXTRA_GAPS_CM:
                    wider = hand_strokes(action, gap_belief, extra_gap_cm=extra, face_shift_cm=shift)
                    q_wide, failed_wide = self._solve_starts(wider, q_now)
                    if failed_wide is None and not self._leans_past_face(wider, q_wide, action, belief):
                        strokes, q_pre = wider, q_wide
                        notes.append(LEANED_BACK.format(extra))
                        break
        else:
            q_pre, failed = self._solve_starts(strokes, q_now)
        if failed is not None:
            raise ActionUnreachable(
                f"{action}: object {action.obj!r} is outside the {failed.arm} arm's action space for "
                f"{action.kind} (no IK solution for the pre-action pose at table "
                f"({_table_cm(failed.start_W)}) cm)")
        # The approach comes from above (a joint-space move from home swept the paddle through boxes
        # and the table: issue 7). From q_pre backwards: the descent (the action's face kept, as far
        # up as the arm reaches in the pre-action pose's posture branch, at most APPROACH_LIFT_M,
        # and APPROACH_BACK_M behind) and the climb (face free) towards TRANSIT_HEIGHT_M; from
        # q_now to the climb's top a move that keeps the paddles above the boxes (``_high_move``).
        def descent_from(strokes, q_at: np.ndarray, back_m: float, planes: dict | None = None) -> Segment:
            starts = {s.arm: s.start_W for s in strokes}
            above = {s.arm: s.start_W + np.array([0, 0, APPROACH_LIFT_M]) - s.direction_W * back_m
                     for s in strokes}
            return self._line(strokes, starts, above, q_at, DESCENT_S, "approach", guarded=True,
                              allow_short=True, behind=planes)[0]

        def hits(strokes, knots, boxes) -> bool:
            return any(self._hits(strokes, q, boxes) for q in knots)

        # The way there keeps off the neighbours too: keeping off the object only, the rise from
        # the descent's top swept through a neighbour in the physics evaluation of session 4.
        others = tuple(BoxObstacle.from_belief(n) for n in neighbours)
        avoid = (BoxObstacle.from_belief(belief),) + others

        def clear_descent(strokes, q_pre):
            """(way, behind, touched): way = (q_pre, descent, note) of a way down onto the
            pre-action pose that keeps off the neighbours, or None where none of these does;
            behind the descent from behind; touched the neighbours coming straight down meets."""
            behind = descent_from(strokes, q_pre, APPROACH_BACK_M)
            if not hits(strokes, behind.knots, others):
                return (q_pre, behind, None), behind, []
            # Coming down from behind, the tilted paddle can brush the top of a neighbour on that
            # side (3 taps of 271 actions in a physics evaluation of session 5, each stopped by the
            # force trigger): then it comes straight down, where that clears them.
            straight = descent_from(strokes, q_pre, 0.0)
            if not hits(strokes, straight.knots, others):
                return (q_pre, straight, None), behind, []
            # Else the paddle reaches over a neighbour at the pre-action pose or right above it:
            # turn it to keep off (KEPT_OFF).
            touched = [b for b in others if hits(strokes, straight.knots, (b,))]
            planes = {s.arm: tuple(p for p in (keep_out_plane(s.start_W, b) for b in touched) if p is not None)
                      for s in strokes}
            q_kept, failed = self._solve_starts(strokes, q_now, planes)
            if failed is None and not self._leans_past_face(strokes, q_kept, action, belief):
                kept = descent_from(strokes, q_kept, 0.0, planes)
                if not hits(strokes, kept.knots, others):
                    return (q_kept, kept, KEPT_OFF), behind, touched
            return None, behind, touched

        way, descent, touched = clear_descent(strokes, q_pre)
        if way is None and own_strokes and action.kind == "tap" and shift == 0.0:
            # Where no turn of the paddle keeps it off, a tap comes down along the face, away
            # from the neighbours it would come down on first (SHIFTED_OFF_NEIGHBOUR).
            touched_y = np.mean([world_to_table_xy(*b.centre_W[:2])[1] for b in touched])
            for off in face_shifts_cm(belief, first=-1.0 if touched_y > belief.y else 1.0):
                shifted = hand_strokes(action, gap_belief, face_shift_cm=off)
                q_shifted, failed_shifted = self._solve_starts(shifted, q_now)
                if failed_shifted is not None or self._leans_past_face(shifted, q_shifted, action, belief):
                    continue
                way = clear_descent(shifted, q_shifted)[0]
                if way is not None:
                    strokes = shifted
                    notes.append(SHIFTED_OFF_NEIGHBOUR.format(off))
                    break
        if way is None:
            # Nothing found keeps off: the hand comes down from behind as it would have, and the
            # plan says so; the force trigger stops it where the paddle meets a neighbour hard.
            notes.append(NO_CLEAR_DESCENT)
        else:
            q_pre, descent, note = way
            if note is not None:
                notes.append(note)
        starts = {s.arm: s.start_W for s in strokes}
        top = self._up(strokes, descent.knots[-1], TRANSIT_HEIGHT_M)
        # Rising with the fingers kept from swinging towards the object, else (near the body the
        # folded arm cannot) any way that misses it: whichever gets the paddle higher.
        climb = max((self._free_line(strokes, descent.knots[-1], top, "approach", behind=b, avoid=avoid)
                     for b in (True, False)), key=lambda c: self._lowest_m(strokes, c.knots[-1]))
        over = self._high_move(strokes, q_now, climb.knots[-1], "approach", avoid=avoid)
        segments.append(_joined("approach", True, [over, _reversed(climb), _reversed(descent)]))
        q = segments[-1].knots[-1]

        D = max(s.distance_m for s in strokes)  # the stroke's speed whatever its gap
        stroke, short = self._line(strokes, starts, {s.arm: s.end_W for s in strokes}, q,
                                   max(MIN_SEGMENT_S, 1.5 * D / STROKE_SPEED_M_S), "stroke",
                                   guarded=False, allow_short=True, lead=True)
        if short:
            notes.append(STROKE_CUT_SHORT)
        segments.append(stroke)
        q = stroke.knots[-1]

        # Release: back off the object (contact is expected here, so no guard), then retreat home.
        here = {s.arm: self.ik.contact_point_W(s.arm, s.kind, q) for s in strokes}
        back = {a: p - strokes[0].direction_W * RELEASE_BACK_M + np.array([0, 0, 0.01]) for a, p in here.items()}
        release, _ = self._line(strokes, here, back, q, RELEASE_S, "release", guarded=False, allow_short=True)
        segments.append(release)
        q = release.knots[-1]
        segments.extend(self.plan_retreat(q, strokes))
        return ActionPlan(action, segments, notes)

    def plan_retreat(self, q_now: np.ndarray, strokes: list[HandStroke]) -> list[Segment]:
        """Lift the acting hands straight up (at least RETREAT_LIFT_M, towards TRANSIT_HEIGHT_M),
        then every joint home by a move that keeps the paddles above the boxes (guarded)."""
        lift_to = {a: np.array([p[0], p[1], max(p[2] + RETREAT_LIFT_M, TRANSIT_HEIGHT_M)])
                   for a, p in self._points(strokes, q_now).items()}
        lift = self._free_line(strokes, q_now, lift_to, "retreat", behind=True)
        front = {s.arm: self._front_m(s, q_now) + BEHIND_SLACK_M for s in strokes}
        home = self._high_move(strokes, lift.knots[-1], self.q_home, "retreat", front)
        return [_joined("retreat", True, [lift, home])]

    def _points(self, strokes: list[HandStroke], q: np.ndarray) -> dict:
        """Each acting hand's contact point at q (world)."""
        return {s.arm: self.ik.contact_point_W(s.arm, s.kind, q) for s in strokes}

    def _corners_W(self, arm: str, q: np.ndarray) -> np.ndarray:
        """The eight corners of ``arm``'s paddle at q (world, m), one a row."""
        return self.ik.hand_pose_W(arm, q).multiply(np.array(PADDLE_CORNERS_H).T).T

    def _front_m(self, s: HandStroke, q: np.ndarray) -> float:
        """How far the paddle of stroke ``s``'s hand reaches along the stroke's direction at q (m)."""
        return float(np.max(self._corners_W(s.arm, q) @ s.direction_W))

    def _leans_past_face(self, strokes: list[HandStroke], q: np.ndarray, action: Action,
                         belief: ObjectBelief) -> bool:
        """Whether an acting hand's paddle at q reaches past the object's face (its landmark point,
        along the stroke) by more than LEAN_TOLERANCE_CM."""
        lm = landmark_cm(action.direction, belief)
        face_W = table_to_world_point(lm[0], lm[1], 0.0)
        return any(self._front_m(s, q) > float(face_W @ s.direction_W) + LEAN_TOLERANCE_CM / 100 for s in strokes)

    def _hits(self, strokes: list[HandStroke], q: np.ndarray, boxes: tuple[BoxObstacle, ...]) -> bool:
        """Whether an acting hand's paddle at q enters one of ``boxes``."""
        if not boxes:
            return False
        for s in strokes:
            points = self.ik.hand_pose_W(s.arm, q).multiply(PADDLE_POINTS_H.T).T
            if any(box.contains_any(points) for box in boxes):
                return True
        return False

    def _lowest_m(self, strokes: list[HandStroke], q: np.ndarray) -> float:
        """The height of the lowest paddle corner of the acting hands at q (m)."""
        return min(float(np.min(self._corners_W(s.arm, q)[:, 2])) for s in strokes)

    def _high_move(self, strokes: list[HandStroke], q0: np.ndarray, q1: np.ndarray, name: str,
                   front: dict | None = None, avoid: tuple[BoxObstacle, ...] = ()) -> Segment:
        """A joint-space move q0 -> q1 that keeps the paddles up: the lowest paddle corner stays
        above its floor, CLEAR_OF_BOXES_M (lower only towards an end that is itself lower: the
        ends' heights interpolated), and a paddle lower than that reaches no further along its
        stroke than ``front[arm]`` (m; the object is beyond) nor enters a box of ``avoid``, checked
        by forward kinematics along the way. Where a straight joint-space interpolation does not,
        it goes through an IK posture with the hands high (MOVE_MID_HEIGHTS_M) above a midpoint,
        and each half is treated the same way (up to MOVE_SPLITS times; past that, or with no
        such posture, the piece is taken as it is). Minimum-jerk timing over the whole path, no
        joint faster than JOINT_SPEED_RAD_S."""
        q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
        low0, low1 = self._lowest_m(strokes, q0), self._lowest_m(strokes, q1)

        def ok(q, u):
            floor = min(CLEAR_OF_BOXES_M, low0 + (low1 - low0) * u) - MOVE_TOLERANCE_M
            for s in strokes:
                c = self._corners_W(s.arm, q)
                low = float(np.min(c[:, 2]))
                if low < floor:
                    return False
                if front and low < CLEAR_OF_BOXES_M and float(np.max(c @ s.direction_W)) > front[s.arm]:
                    return False
            return not self._hits(strokes, q, avoid)

        def clear(a, ua, b, ub):
            return all(ok(a + (b - a) * t, ua + (ub - ua) * t) for t in np.linspace(0.0, 1.0, 11)[1:-1])

        def midpoint(a, b, u):
            # Hands above the midpoint of the ends' contact points, or above where the joint-space
            # midpoint puts them (the first can be too close to the shoulder to reach), high up.
            mid = (a + b) / 2
            pa, pb, pm = self._points(strokes, a), self._points(strokes, b), self._points(strokes, mid)
            places = [{arm: (pa[arm] + pb[arm]) / 2 for arm in pa}, pm]
            for place, height in itertools.product(places, MOVE_MID_HEIGHTS_M):
                targets = {arm: np.array([p[0], p[1], max(p[2], height)]) for arm, p in place.items()}
                for seed, restarts in ((mid, 0), (a, 0), (b, 0), (mid, 1)):
                    q = seed
                    for s in strokes:
                        q = self.ik.solve(s.arm, s.kind, targets[s.arm], None, q, restarts=restarts)
                        if q is None:
                            break
                    if q is not None and ok(q, u):
                        return q
            return None

        def split(a, ua, b, ub, depth):
            if depth == 0 or clear(a, ua, b, ub):
                return [a, b]
            um = (ua + ub) / 2
            mid = midpoint(a, b, um)
            if mid is None:
                return [a, b]
            return split(a, ua, mid, um, depth - 1)[:-1] + split(mid, um, b, ub, depth - 1)

        path = split(q0, 0.0, q1, 1.0, MOVE_SPLITS)
        # Knots at most MOVE_KNOT_RAD apart on the pieces, so the spline stays on the checked lines.
        knots = [q0]
        for a, b in zip(path[:-1], path[1:]):
            n = max(1, int(math.ceil(np.max(np.abs(b - a)) / MOVE_KNOT_RAD)))
            knots.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
        knots = np.array(knots)
        dist = np.concatenate([[0.0], np.cumsum(np.max(np.abs(np.diff(knots, axis=0)), axis=1))])
        if dist[-1] < 1e-9:
            return Segment(name, np.array([0.0]), knots[:1], True)
        T = max(MIN_SEGMENT_S, 1.5 * dist[-1] / JOINT_SPEED_RAD_S)
        grid = np.linspace(0.0, 1.0, 201)
        taus = np.interp(dist / dist[-1], min_jerk(grid), grid)
        return Segment(name, taus * T, knots, True)


def _reversed(seg: Segment) -> Segment:
    """The same path backwards in time."""
    return Segment(seg.name, seg.duration - seg.times[::-1], seg.knots[::-1].copy(), seg.guarded)


def _joined(name: str, guarded: bool, pieces: list[Segment]) -> Segment:
    """Segments played one after the other (each starts at the knot where the last one ended)."""
    times, knots = [pieces[0].times], [pieces[0].knots]
    t = pieces[0].duration
    for p in pieces[1:]:
        if len(p.times) > 1:
            times.append(t + p.times[1:])
            knots.append(p.knots[1:])
            t += p.duration
    return Segment(name, np.concatenate(times), np.vstack(knots), guarded, "shape")
