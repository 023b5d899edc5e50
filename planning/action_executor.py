"""ActionExecutor: a LeafSystem that turns an action command into arm joint targets.

Ports
    input  command        abstract ActionCommand or None. A command with a new ``command_id``
                          starts an action; the executor acts on the *believed* object pose in it.
    input  robot_state    [q, v] of the robot's 14 joints (station port robot.state)
    input  hand_force     |contact force| on [left, right] hand, N (station port robot.hand_force)
    output desired_state  [q_d, v_d] for the plant's PD actuators (station port robot.desired_state)
    output done           [1.0] when no action is running, else [0.0]
    output status         abstract ExecutionStatus (command id, phase, force stop, notes)

With ``action_noise_cm`` > 0 (the evaluation's action-noise fault) each command's hand strokes
have their start and end points moved by N(0, sigma^2) cm in the table plane
(motor_skills.perturb_strokes), drawn from a generator seeded by (``seed``, command id): the
same command perturbs the same way in every run, whatever ran before. The status notes say how.

An action runs as the MotorSkills segments approach -> stroke -> release -> retreat. The approach
and the retreat are guarded: a hand force above ``force_threshold_n`` stops them (the paper's force
trigger). A stopped approach skips the stroke and retreats from where the hand is; a stopped
retreat holds the arm where it is and ends the action. The mode, plan and timing live in abstract
state, updated by a periodic unrestricted event.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from planning.motor_skills import ActionUnreachable, MotorSkills, ObjectBelief, hand_strokes, perturb_strokes
from relaff_drake.actions import Action
from relaff_drake.frames import world_to_table_point

FORCE_THRESHOLD_N = 3.0
UPDATE_PERIOD_S = 0.01
# A guard ignores the first moments of its segment (the hand may still be leaving a contact).
GUARD_DELAY_S = 0.05
# Tells the action-noise generator's seed apart from the run's other streams of the same seed.
ACTION_NOISE_STREAM = 7002


@dataclass(frozen=True)
class ActionCommand:
    """One action to run, with the object's believed pose and size (table frame: cm, degrees) and
    the other objects' (the hand's way to the object keeps off them)."""

    action: Action
    belief: ObjectBelief
    command_id: int
    neighbours: tuple[ObjectBelief, ...] = ()


@dataclass(frozen=True)
class ExecutionStatus:
    command_id: int = -1  # the last command taken (-1: none yet)
    phase: str = "idle"  # idle | approach | stroke | release | retreat | done | unreachable
    stopped_by_force: str | None = None  # "approach" | "retreat" when the force trigger fired
    notes: tuple[str, ...] = ()

    @property
    def finished(self) -> bool:
        return self.phase in ("idle", "done", "unreachable")


class _Frozen(list):
    """A list that Drake's abstract-state copies share instead of deep-copying (never mutated)."""

    def __deepcopy__(self, memo):
        return self


@dataclass
class _Mode:
    status: ExecutionStatus = field(default_factory=ExecutionStatus)
    segments: list = field(default_factory=list)  # planning.motor_skills.Segment
    trajectories: list = field(default_factory=list)
    index: int = 0  # current segment
    t_start: float = 0.0  # when the current segment started
    q_hold: np.ndarray | None = None  # target when no segment runs


class ActionExecutor:
    """Factory wrapper so that importing this module does not import Drake.

    Args:
        skills: the motor skills (IK) to plan with.
        force_threshold_n: the guard's force trigger (N).
        q_initial: the arm's joint targets before the first command (default home).
        action_noise_cm: sigma of the stroke perturbation (cm, >= 0; 0: strokes as planned).
        seed: with the command id, seeds the perturbation (>= 0).
    """

    def __new__(cls, skills: MotorSkills | None = None, force_threshold_n: float = FORCE_THRESHOLD_N,
                q_initial=None, action_noise_cm: float = 0.0, seed: int = 0):
        if not (np.isfinite(action_noise_cm) and action_noise_cm >= 0):
            raise ValueError(f"action_noise_cm must be a finite number >= 0, got {action_noise_cm!r}")
        if int(seed) < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        return _make_executor(skills or MotorSkills(), force_threshold_n, q_initial, float(action_noise_cm),
                              int(seed))


def noisy_strokes(cmd: ActionCommand, sigma_cm: float, seed: int):
    """The command's hand strokes perturbed by the action-noise fault, and a note saying how.

    Returns:
        (strokes, note); (None, None) when sigma_cm is 0 (the plan then makes the nominal strokes).
    """
    if not sigma_cm:
        return None, None
    rng = np.random.default_rng([seed, ACTION_NOISE_STREAM, int(cmd.command_id) % 2**32])
    nominal = hand_strokes(cmd.action, cmd.belief)
    strokes = perturb_strokes(nominal, sigma_cm, rng)
    moved = []
    for a, b in zip(nominal, strokes):
        ds = (world_to_table_point(b.start_W) - world_to_table_point(a.start_W))[:2]
        de = (world_to_table_point(b.end_W) - world_to_table_point(a.end_W))[:2]
        moved.append(f"{a.arm} start ({ds[0]:+.1f}, {ds[1]:+.1f}), end ({de[0]:+.1f}, {de[1]:+.1f})")
    return strokes, f"action noise {sigma_cm:g} cm: {'; '.join(moved)} cm"


def _make_executor(skills: MotorSkills, force_threshold_n: float, q_initial, action_noise_cm: float, seed: int):
    from pydrake.common.value import Value
    from pydrake.multibody.tree import JointActuatorIndex
    from pydrake.systems.framework import BasicVector, LeafSystem

    nq = skills.ik.num_q
    # desired_state is in q order; the plant's PD ports want actuator order: they must coincide.
    plant = skills.ik.plant
    for i in range(plant.num_actuators()):
        if plant.get_joint_actuator(JointActuatorIndex(i)).joint().position_start() != i:
            raise RuntimeError("robot model: actuator order differs from joint position order")

    class _ActionExecutor(LeafSystem):
        def __init__(self):
            super().__init__()
            self.skills = skills
            self.force_threshold_n = force_threshold_n
            self._command = self.DeclareAbstractInputPort("command", Value[object](None))
            self._state_in = self.DeclareVectorInputPort("robot_state", 2 * nq)
            self._force_in = self.DeclareVectorInputPort("hand_force", 2)
            q0 = np.array(skills.q_home if q_initial is None else q_initial, dtype=float)
            self._mode = self.DeclareAbstractState(Value[object](_Mode(q_hold=q0)))
            self.DeclareVectorOutputPort("desired_state", 2 * nq, self._calc_desired)
            self.DeclareVectorOutputPort("done", 1, self._calc_done)
            self.DeclareAbstractOutputPort("status", lambda: Value[object](ExecutionStatus()), self._calc_status)
            self.DeclarePeriodicUnrestrictedUpdateEvent(UPDATE_PERIOD_S, 0.0, self._update)

        # --- outputs ---------------------------------------------------------------------------
        def _mode_of(self, context) -> _Mode:
            return context.get_abstract_state(self._mode).get_value()

        def _calc_desired(self, context, output: BasicVector):
            m = self._mode_of(context)
            if m.status.finished or not m.trajectories:
                output.SetFromVector(np.concatenate([m.q_hold, np.zeros(nq)]))
                return
            traj = m.trajectories[m.index]
            t = min(max(context.get_time() - m.t_start, 0.0), traj.end_time())
            output.SetFromVector(np.concatenate([traj.value(t).ravel(), traj.EvalDerivative(t, 1).ravel()]))

        def _calc_done(self, context, output):
            output.SetFromVector([1.0 if self._mode_of(context).status.finished else 0.0])

        def _calc_status(self, context, output):
            output.set_value(self._mode_of(context).status)

        # --- the discrete logic ----------------------------------------------------------------
        def _update(self, context, state):
            old = self._mode_of(context)
            m = copy.copy(old)
            t = context.get_time()
            q_now = self._state_in.Eval(context)[:nq]
            cmd = self._command.Eval(context) if self._command.HasValue(context) else None
            if cmd is not None and cmd.command_id != m.status.command_id:
                m = self._start(cmd, q_now, t)
            elif not m.status.finished:
                m = self._advance(m, q_now, t, self._force_in.Eval(context), cmd)
            if m is not old:
                state.get_mutable_abstract_state(self._mode).set_value(m)

        def _start(self, cmd: ActionCommand, q_now, t) -> _Mode:
            strokes, noise_note = noisy_strokes(cmd, action_noise_cm, seed)
            noted = (noise_note,) if noise_note else ()
            try:
                plan = self.skills.plan(cmd.action, cmd.belief, q_now, strokes, cmd.neighbours)
            except ActionUnreachable as e:
                return _Mode(ExecutionStatus(cmd.command_id, "unreachable", None, (str(e),) + noted),
                             q_hold=q_now.copy())
            return _Mode(ExecutionStatus(cmd.command_id, plan.segments[0].name, None, noted + tuple(plan.notes)),
                         _Frozen(plan.segments), _Frozen(s.trajectory() for s in plan.segments), 0, t, None)

        def _advance(self, m: _Mode, q_now, t, force, cmd) -> _Mode:
            seg = m.segments[m.index]
            elapsed = t - m.t_start
            arms = cmd.action.arms_used if cmd is not None else ("left", "right")
            f = max(force[0] if "left" in arms else 0.0, force[1] if "right" in arms else 0.0)
            if seg.guarded and elapsed > GUARD_DELAY_S and f > self.force_threshold_n:
                if seg.name == "approach":
                    # Contact before the stroke: abort the stroke, retreat from here.
                    strokes = hand_strokes(cmd.action, cmd.belief)
                    segs = self.skills.plan_retreat(q_now, strokes)
                    st = ExecutionStatus(m.status.command_id, "retreat", "approach", m.status.notes)
                    return _Mode(st, _Frozen(segs), _Frozen(s.trajectory() for s in segs), 0, t, None)
                st = ExecutionStatus(m.status.command_id, "done", "retreat", m.status.notes)
                return _Mode(st, q_hold=q_now.copy())
            if elapsed < seg.duration:
                return m
            if m.index + 1 < len(m.segments):
                nxt = copy.copy(m)
                nxt.index = m.index + 1
                nxt.t_start = m.t_start + seg.duration
                nxt.status = ExecutionStatus(m.status.command_id, m.segments[nxt.index].name,
                                             m.status.stopped_by_force, m.status.notes)
                return nxt
            st = ExecutionStatus(m.status.command_id, "done", m.status.stopped_by_force, m.status.notes)
            return _Mode(st, q_hold=seg.knots[-1].copy())

    system = _ActionExecutor()
    system.set_name("action_executor")
    return system
