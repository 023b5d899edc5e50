"""Motor skills (paper sections 3.1 and 4.1): tap, push and the two-arm push as IK-planned hand paths.

An action starts at the object's landmark point for its direction (the side point for a tap, the
near point for a push), taken from what the robot *believes* about the object (``ObjectBelief``:
table frame, cm, degrees). The hand's contact point is placed ``PRE_ACTION_GAP_CM`` before that
point, then moves in a straight Cartesian line by the action's distance, releases and retreats
home. Joint targets come from Drake's ``InverseKinematics`` (SNOPT) on a robot-only plant, solved
at knots along each path and joined by cubic splines; the plant's PD actuators track them.

A plan is a list of ``Segment``s (joint-space knots and times); the ActionExecutor
(planning/action_executor.py) plays them and stops a guarded segment on unexpected contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from models import robot as R
from relaff_drake.actions import Action
from relaff_drake.errors import UserError
from relaff_drake.frames import table_to_world_point, table_to_world_vector, world_to_table_xy
from relaff_drake.scene import footprint_corners

# Where the hand meets the object: height of the contact point above the table, and how far before
# the landmark point the pre-action pose puts it (the paper's "pre-action position next to the object").
CONTACT_HEIGHT_M = 0.05
PRE_ACTION_GAP_CM = 2.0
# The hand comes down onto the pre-action pose from up to this far above and behind it; after the
# stroke it releases (backs off) and lifts before going home.
APPROACH_LIFT_M = 0.14
APPROACH_BACK_M = 0.03
RELEASE_BACK_M = 0.02
RETREAT_LIFT_M = 0.10
# Joint-space moves between home and the table pass the hands this high over the table (m).
TRANSIT_HEIGHT_M = 0.26
# Two-arm push: hand centres spaced by the object's width less one hand, at least this (cm).
TWO_ARM_MIN_SPACING_CM = 7.5
HAND_WIDTH_CM = R.HAND_WIDTH_M * 100
# Speeds: the stroke (hand, m/s) and joint-space moves (rad/s, the largest joint).
STROKE_SPEED_M_S = 0.25
JOINT_SPEED_RAD_S = 4.0
# Durations (s) of the short Cartesian pieces: the descent onto the pre-action pose, the release
# off the object, the lift that starts the retreat.
DESCENT_S = 0.3
RELEASE_S = 0.2
LIFT_S = 0.3
MIN_SEGMENT_S = 0.3
KNOT_SPACING_M = 0.02
# Consecutive knots of a Cartesian line may differ by at most this in any joint (no branch jumps).
MAX_KNOT_JUMP_RAD = 0.5
# IK tolerances: contact point within 2 mm; the face normal within 30 degrees of the stroke
# direction (tilted up or down) but turned at most 5 degrees sideways (a sideways turn strikes the
# box with a corner and spins it); fingers within 10-12 degrees of level or of straight down, so
# that the paddle's lower edge meets a box face along a level line (a sloping edge strikes with one
# corner).
POSITION_TOL_M = 0.002
NORMAL_CONE_DEG = 30.0
NORMAL_SIDEWAYS_DEG = 5.0
# The finger axis's angle from straight down (deg) in each mode, tried in this order: "down" first,
# as a hanging paddle covers 2 x 6 cm of table and a level one 2 x 14 cm (less likely to land on a
# neighbour).
FINGER_MODES = {"down": (0.0, 12.0), "level": (80.0, 100.0)}
IK_RESTARTS = 6
# Every paddle corner stays this far above the table top.
TABLE_CLEARANCE_M = 0.008
PADDLE_CORNERS_H = [np.array([sx * R.HAND_THICKNESS_M / 2, sy * R.HAND_WIDTH_M / 2, z])
                    for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, -R.HAND_M)]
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


def footprint_extent_cm(belief: ObjectBelief, axis: tuple[float, float]) -> float:
    corners = footprint_corners(belief.x, belief.y, belief.size_cm[0], belief.size_cm[1], belief.yaw_deg)
    proj = corners @ np.array(axis, dtype=float)
    return float(proj.max() - proj.min())


def hand_strokes(action: Action, belief: ObjectBelief) -> list[HandStroke]:
    """The hand stroke(s) of ``action`` on an object believed to be at ``belief``.

    Args:
        action: tap/push with arm and distance (cm).
        belief: the object's believed centre, yaw and size (table frame, cm).
    Returns:
        One HandStroke per arm used (left first for the two-arm push).
    """
    u = action.direction  # table frame unit vector
    lm = landmark_cm(u, belief)
    start = lm - np.array(u) * PRE_ACTION_GAP_CM
    d_W = table_to_world_vector(u[0], u[1])
    d_W = d_W / np.linalg.norm(d_W)
    D = action.distance_cm / 100.0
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

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def trajectory(self):
        """A C2 cubic spline through the knots with zero end velocities (pydrake PiecewisePolynomial)."""
        from pydrake.trajectories import PiecewisePolynomial

        n = self.knots.shape[1]
        if len(self.times) < 2:
            return PiecewisePolynomial(self.knots[0].reshape(n, 1))
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            self.times, self.knots.T, np.zeros(n), np.zeros(n))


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
              ) -> np.ndarray | None:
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
        Returns:
            14 joint angles, or None when no solution was found.
        """
        from pydrake.solvers import Solve

        modes = [None] if d_W is None else ([finger_mode] if finger_mode else list(FINGER_MODES))
        mine = self.arm_index[arm]
        for mode in modes:
            prog, q = self._program(arm, kind, p_WC, d_W, q_seed, mode)
            for attempt in range(1 + restarts):
                guess = np.array(q_seed, dtype=float)
                if attempt > 0:
                    guess[mine] = self.rng.uniform(self.lower[mine], self.upper[mine])
                prog.SetInitialGuess(q, guess)
                result = Solve(prog)
                if result.is_success():
                    return result.GetSolution(q)
        return None

    def _program(self, arm, kind, p_WC, d_W, q_seed, mode):
        from pydrake.multibody.inverse_kinematics import InverseKinematics

        ik = InverseKinematics(self.plant, with_joint_limits=True)
        q = ik.q()
        H = self.hand_frame[arm]
        W = self.plant.world_frame()
        p_HC = R.contact_point_H(arm, kind or "tap")
        ik.AddPositionConstraint(H, p_HC, W, p_WC - POSITION_TOL_M, p_WC + POSITION_TOL_M)
        if d_W is not None:
            n_H = R.contact_normal_H(arm, kind)
            ik.AddAngleBetweenVectorsConstraint(W, d_W, H, n_H, 0.0, math.radians(NORMAL_CONE_DEG))
            side_W = np.cross([0.0, 0.0, 1.0], d_W)
            ik.AddAngleBetweenVectorsConstraint(W, side_W / np.linalg.norm(side_W), H, n_H,
                                                math.radians(90 - NORMAL_SIDEWAYS_DEG),
                                                math.radians(90 + NORMAL_SIDEWAYS_DEG))
            ik.AddAngleBetweenVectorsConstraint(W, np.array([0.0, 0.0, -1.0]), H, R.FINGER_AXIS_H,
                                                *np.radians(FINGER_MODES[mode]))
        # Every corner of the paddle clear of the table top.
        for corner in PADDLE_CORNERS_H:
            ik.AddPositionConstraint(H, corner, W, np.array([-np.inf, -np.inf, TABLE_CLEARANCE_M]),
                                     np.array([np.inf, np.inf, np.inf]))
        prog = ik.get_mutable_prog()
        other = self.arm_index["left" if arm == "right" else "right"]
        prog.AddBoundingBoxConstraint(q_seed[other], q_seed[other], q[other])
        prog.AddQuadraticErrorCost(np.eye(len(q)), q_seed, q)
        return prog, q

    def finger_mode(self, arm: str, q: np.ndarray) -> str:
        """Which FINGER_MODES posture ``arm`` is in at q ("down" or "level")."""
        self.plant.SetPositions(self.context, q)
        X_WH = self.plant.CalcRelativeTransform(self.context, self.plant.world_frame(), self.hand_frame[arm])
        f = X_WH.rotation().matrix() @ R.FINGER_AXIS_H
        return "down" if -f[2] > math.cos(math.radians(45)) else "level"

    def contact_point_W(self, arm: str, kind: str, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the contact point of ``arm``'s ``kind`` face at q (world, m)."""
        self.plant.SetPositions(self.context, q)
        X_WH = self.plant.CalcRelativeTransform(self.context, self.plant.world_frame(), self.hand_frame[arm])
        return X_WH.multiply(R.contact_point_H(arm, kind))


class MotorSkills:
    """Plans the paper's actions as joint-space segments (approach, stroke, release, retreat)."""

    def __init__(self, ik: ArmIK | None = None, seed: int = 0):
        self.ik = ik or ArmIK(seed)

    @property
    def q_home(self) -> np.ndarray:
        return self.ik.q_home

    def _line(self, strokes: list[HandStroke], starts: dict, ends: dict, q0: np.ndarray,
              duration: float, name: str, guarded: bool, allow_short: bool = False,
              keep_face: bool = True) -> tuple[Segment, bool]:
        """Straight Cartesian lines of every stroke's hand from starts[arm] to ends[arm] (world).

        With ``allow_short`` a line that leaves the arm's reach ends at its last reachable knot
        (the flag returned says so); ``keep_face`` keeps the action's face orientation.
        """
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
                sol = self.ik.solve(s.arm, s.kind, p, s.direction_W if keep_face else None, q, restarts=1,
                                    finger_mode=modes[s.arm])
                if sol is None and keep_face:
                    sol = self._from_map(s, p, q)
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

    def _from_map(self, s: HandStroke, p_W: np.ndarray, q: np.ndarray) -> np.ndarray | None:
        """IK at p_W started from the reachability map's posture there; refused if it jumps."""
        from planning.reachability import seed_posture

        seed7 = seed_posture(s.arm, s.kind, *world_to_table_xy(p_W[0], p_W[1]))
        if seed7 is None:
            return None
        guess = q.copy()
        guess[self.ik.arm_index[s.arm]] = seed7
        sol = self.ik.solve(s.arm, s.kind, p_W, s.direction_W, guess, restarts=0)
        if sol is None or np.max(np.abs(sol - q)) > MAX_KNOT_JUMP_RAD:
            return None
        return sol

    def _solve_start(self, s: HandStroke, q: np.ndarray) -> np.ndarray | None:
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
            sol = self.ik.solve(s.arm, s.kind, s.start_W, s.direction_W, guess, restarts=2, finger_mode=mode)
            if sol is None:
                continue
            first = first if first is not None else sol
            if self.ik.solve(s.arm, s.kind, s.end_W, s.direction_W, sol, restarts=2, finger_mode=mode) is not None:
                return sol
        return first

    def _joint_move(self, q0: np.ndarray, q1: np.ndarray, name: str, guarded: bool,
                    arms: tuple[str, ...] = (), via: str = "end") -> Segment:
        """A joint-space move q0 -> q1 (minimum-jerk timing). For the hands in ``arms`` it passes
        through a posture with those hands TRANSIT_HEIGHT_M above the table over the move's table
        end (``via`` "end": over q1's hands, "start": over q0's), so that the paddles clear other
        objects (a plain joint interpolation can sweep low)."""
        mid = self._transit_posture(q0, q1, arms, via) if arms else None
        path = [q0, q1] if mid is None else [q0, mid, q1]
        dq = sum(float(np.max(np.abs(b - a))) for a, b in zip(path[:-1], path[1:]))
        T = max(MIN_SEGMENT_S, 1.5 * dq / JOINT_SPEED_RAD_S)
        taus = np.linspace(0.0, 1.0, 9)
        s = min_jerk(taus)
        if mid is None:
            knots = q0[None, :] + (q1 - q0)[None, :] * s[:, None]
        else:  # piecewise-linear in joint space through mid, timed by s
            d1 = float(np.max(np.abs(mid - q0)))
            frac = d1 / max(dq, 1e-9)
            knots = np.array([q0 + (mid - q0) * (v / frac) if v < frac else
                              mid + (q1 - mid) * (v - frac) / max(1 - frac, 1e-9) for v in s])
        return Segment(name, taus * T, knots, guarded)

    def _transit_posture(self, q0, q1, arms, via):
        q_table = q1 if via == "end" else q0
        q = q_table.copy()
        for arm in arms:
            p = self.ik.contact_point_W(arm, "tap", q_table)
            p[2] = max(p[2], TRANSIT_HEIGHT_M)
            sol = self.ik.solve(arm, None, p, None, q, restarts=1)
            if sol is None:
                return None
            q = sol
        return q

    def plan(self, action: Action, belief: ObjectBelief, q_now: np.ndarray,
             strokes: list[HandStroke] | None = None) -> ActionPlan:
        """The whole action from the robot's current joint angles back to home.

        Args:
            strokes: the hand strokes to make instead of ``hand_strokes(action, belief)`` (e.g.
                perturbed by ``perturb_strokes``).
        Raises:
            ActionUnreachable: the pre-action pose or the stroke's start has no IK solution.
        """
        strokes = hand_strokes(action, belief) if strokes is None else strokes
        q_now = np.asarray(q_now, dtype=float)
        segments: list[Segment] = []
        notes: list[str] = []

        # Pre-action pose first: if it is unreachable nothing moves.
        q_pre = q_now.copy()
        for s in strokes:
            sol = self._solve_start(s, q_pre)
            if sol is None:
                raise ActionUnreachable(
                    f"{action}: object {action.obj!r} is outside the {s.arm} arm's action space for "
                    f"{action.kind} (no IK solution for the pre-action pose at table "
                    f"({_table_cm(s.start_W)}) cm)")
            q_pre = sol
        # The descent onto the pre-action pose is planned backwards, lifting from q_pre in its own
        # posture branch as far as the arm reaches (up to APPROACH_LIFT_M), then reversed.
        starts = {s.arm: s.start_W for s in strokes}
        above = {s.arm: s.start_W + np.array([0, 0, APPROACH_LIFT_M]) - s.direction_W * APPROACH_BACK_M
                 for s in strokes}
        lift, _ = self._line(strokes, starts, above, q_pre, DESCENT_S, "approach", guarded=True, allow_short=True)
        T = lift.duration
        descent_times = T - lift.times[::-1] if len(lift.times) > 1 else np.array([0.0])
        descent_knots = lift.knots[::-1]
        approach_1 = self._joint_move(q_now, descent_knots[0], "approach", guarded=True,
                                      arms=action.arms_used)
        t1 = approach_1.duration
        segments.append(Segment("approach", np.concatenate([approach_1.times, t1 + descent_times[1:]]),
                                np.vstack([approach_1.knots, descent_knots[1:]]), True))
        q = segments[-1].knots[-1]

        D = action.distance_cm / 100.0
        stroke, short = self._line(strokes, {s.arm: s.start_W for s in strokes},
                                   {s.arm: s.end_W for s in strokes}, q,
                                   max(MIN_SEGMENT_S, 1.5 * D / STROKE_SPEED_M_S), "stroke",
                                   guarded=False, allow_short=True)
        if short:
            notes.append("stroke cut short: the hand left the arm's reach")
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
        """Lift the acting hands straight up, then move every joint home (guarded)."""
        here = {s.arm: self.ik.contact_point_W(s.arm, s.kind, q_now) for s in strokes}
        up = {a: p + np.array([0, 0, RETREAT_LIFT_M]) for a, p in here.items()}
        lift, _ = self._line(strokes, here, up, q_now, LIFT_S, "retreat", guarded=True, allow_short=True,
                             keep_face=False)
        home = self._joint_move(lift.knots[-1], self.q_home, "retreat", guarded=True,
                                arms=tuple(s.arm for s in strokes), via="start")
        t1 = lift.duration
        return [Segment("retreat", np.concatenate([lift.times, t1 + home.times[1:]]),
                        np.vstack([lift.knots, home.knots[1:]]), True)]
