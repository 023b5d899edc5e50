"""AffordancePlanner: the LeafSystem that chooses the next action from the belief (Algorithm 1), and
WorldModel, the robot's model of the world that it shares with the state estimator.

    belief           (abstract relaff_drake.estimator.Belief or None) --> +-------------------+ --> command (ActionCommand or None)
    executor_status  (abstract ExecutionStatus)                       --> | AffordancePlanner | --> done    [1.0] when the loop is over
                                                                          +-------------------+ --> report  (LoopReport)

Whenever a belief arrives that includes the effect of the last command (``belief.command_id``), the
planner decides once: stop when the goal holds under the belief (in GOAL_BELIEF = 80% of the weight of its
particles) or the action budget is spent, else plan from the belief's particles and send the best
action to the executor, on the object's believed pose. The planning horizon is d or the actions
left in the budget, whichever is fewer: a plan that needs more actions than are left is worth no
more than none (with one action left, the action likeliest to reach the goal at once is best).

An action whose stroke never happened (the executor's IK refused it: phase "unreachable"; or the
force trigger stopped the approach), or was cut short because the arm could not follow it to its end
(planning.motor_skills.STROKE_CUT_SHORT), blocks its family (``Block.covers``): every action on the same
object, of the same kind, whose hands include the failed hand (tap(o,left,20) blocks tap(o,left,10)
as well, whose approach is the same path; push(o,left,25) blocks push(o,left,*) and push(o,both,*);
a failed push(o,both,*) blocks push(o,both,*) only, since either hand may have been the one). The
block holds, whatever else is carried out, until the situation around the object has changed
(``Block.lifted``): the object, or an object that was within NEIGHBOUR_CM of it, has moved by more
than MOVED_CM in the belief since the failure. A force stop on the retreat blocks nothing (the
stroke happened). It never reads the simulator's state.
Its mode, the command it sent and the steps taken live in abstract state, updated by a periodic
unrestricted event; every random number comes from a generator in that state.
"""

from __future__ import annotations

import copy
import enum
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from planning.action_executor import ActionCommand, ExecutionStatus
from planning.domain import Domain, build_domain
from planning.goals import Goal
from planning.motor_skills import STROKE_CUT_SHORT, ObjectBelief
from planning.planner import DEFAULT_EPISODES, DEFAULT_HORIZON, DEFAULT_PLANNER, PLANNERS, plan_with
from relaff_drake.actions import Action, parse_action
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.errors import UserError
from relaff_drake.estimator import DEFAULT_PARTICLES, Belief, ParticleFilter
from relaff_drake.observation import ObservedObject
from relaff_drake.scene import Scene, SceneObject

DEFAULT_MAX_ACTIONS = 4
UPDATE_PERIOD_S = 0.05
# The goal "holds" for the robot when it holds in at least this share of the belief. Below it, with
# actions left, the robot goes on acting: in the physics evaluation 4 of the 7 episodes that stopped
# at a goal belief in [0.5, 0.8) had not reached the goal (a relation at its border); at 0.8 two of
# them then did and none of the others broke (docs/benchmarks.md, issue 7).
GOAL_BELIEF = 0.8
# The catalogue model the robot assumes for a shape when perception gives no model hint.
SHAPE_DEFAULT_MODEL = {"sprism": "sprism_a", "bprism": "bprism_a", "lbar": "lbar"}
# A blocked action's neighbourhood (centre to centre): where an object can be in its hand's way. The
# hand comes down 2 cm beside the object's face (3 cm further back at most) and every point of the
# paddle is within 11 cm of its contact point (planning/motor_skills.py): for a tap on a 4 cm wide
# prism, a box centred 20 cm away is out of reach; a long side (a bprism's push, an L-bar) can let a
# farther one touch, and that one moving away does not lift the block.
NEIGHBOUR_CM = 20.0
# A block is lifted when the object or a neighbour moved by more than this: the paper's ±2 cm
# perceptual tolerance; an untouched object's belief drifts by tenths of a cm between snapshots,
# so a re-estimate alone does not make the same stroke worth trying again.
MOVED_CM = 2.0


class WorldModel:
    """The model in the robot's head: the goal and affordance program, assembled for the objects it
    has seen (their ids and perceived shapes) into a planning Domain and a ParticleFilter.

    The domain depends only on the objects' ids and models (the coordinates come from the belief), so
    it is built once per set of objects and cached: a pure function of the first snapshot, which both
    the estimator and the planner call with the same result.

    Args:
        goal: the goal (planning.goals.load_goal).
        model: the affordance program (default models/affordances/default.dc).
        n_particles: the belief's particle count.
        reachable: passed to build_domain (default: the IK maps).
    """

    def __init__(self, goal: Goal, model=None, n_particles: int = DEFAULT_PARTICLES, reachable=None):
        self.goal = goal
        self.model = model
        self.n_particles = n_particles
        self.reachable = reachable
        self._cache: dict = {}

    @staticmethod
    def believed_scene(observations: list[ObservedObject], colours: dict | None = None) -> Scene:
        """The scene as the robot perceives it: every detected object with its perceived model."""
        objs = []
        for o in observations:
            if not o.detected:
                continue
            m = o.model if o.model in CATALOGUE else SHAPE_DEFAULT_MODEL[o.shape]
            colour = tuple((colours or {}).get(o.id, (0.5, 0.5, 0.5)))
            objs.append(SceneObject(o.id, m, float(o.x), float(o.y), float(o.yaw_deg or 0.0), colour))
        return Scene(tuple(objs), source="<perceived scene>")

    def key(self, scene: Scene) -> tuple:
        return tuple((o.id, o.model) for o in scene.objects)

    def get(self, scene: Scene) -> tuple[Domain, ParticleFilter]:
        """(Domain, ParticleFilter) for the objects of ``scene`` (built on first use)."""
        k = self.key(scene)
        if k not in self._cache:
            try:
                domain = build_domain(scene, self.goal, self.model, reachable=self.reachable)
            except UserError as e:
                seen = ", ".join(f"{o.id} {o.shape}" for o in scene.objects)
                raise UserError(f"{e} [the robot perceived: {seen}]") from None
            self._cache[k] = (domain, ParticleFilter(domain.engine, scene.ids, self.n_particles, model_key=k))
        return self._cache[k]

    def lookup(self, belief: Belief) -> tuple[Domain, ParticleFilter]:
        """The (Domain, ParticleFilter) a belief's particles belong to (built by ``get``)."""
        return self._cache[belief.model_key]


@dataclass(frozen=True)
class Block:
    """An action whose stroke never happened, and every object's believed centre (cm) just after.

    Attributes:
        action: the failed action.
        centres: ((id, x, y), ...) from the belief that includes the failure.
    """

    action: Action
    centres: tuple[tuple[str, float, float], ...]

    @classmethod
    def after(cls, action: Action, belief: Belief) -> "Block":
        return cls(action, tuple((i, float(e.mean[0]), float(e.mean[1])) for i, e in belief.objects.items()))

    def covers(self, a: Action) -> bool:
        """Whether ``a`` would meet what stopped the failed action: the same object and kind, and a
        hand of the failed action (a failed two-arm push covers two-arm pushes only: either of its
        hands may have been the one, so the single-arm pushes stay)."""
        f = self.action
        if a.obj != f.obj or a.kind != f.kind:
            return False
        return a.arm == "both" if f.arm == "both" else f.arm in a.arms_used

    def lifted(self, belief: Belief) -> bool:
        """Whether the situation around the object has changed since: the object, or an object then
        within NEIGHBOUR_CM of it, has moved by more than MOVED_CM in ``belief``."""
        then = {i: (x, y) for i, x, y in self.centres}
        ox, oy = then[self.action.obj]
        for i, (x, y) in then.items():
            if i != self.action.obj and math.hypot(x - ox, y - oy) > NEIGHBOUR_CM:
                continue
            now = belief.objects.get(i)
            if now is None:  # no longer believed in: the situation is not the one that failed
                return True
            if math.hypot(now.mean[0] - x, now.mean[1] - y) > MOVED_CM:
                return True
        return False


class Phase(enum.Enum):
    WAITING = "waiting"  # for a belief that includes the last command's effect
    FINISHED = "finished"


@dataclass(frozen=True)
class LoopStep:
    """One decision of the planner: the belief it saw and what it chose (table frame, cm)."""

    index: int
    belief: dict  # Belief.to_dict()
    action: str | None
    q: float | None
    q_table: dict
    p_goal: float | None
    goal_belief: float  # share of the belief in which the goal holds
    plan_seconds: float | None
    command_id: int | None
    blocked: tuple[str, ...] = ()  # failed actions whose families were set aside
    retried: bool = False  # every applicable action was blocked, so this step planned without the blocks

    def to_dict(self) -> dict:
        return {"index": self.index, "belief": self.belief, "action": self.action,
                "q": None if self.q is None else round(self.q, 4),
                "q_table": {a: round(v, 4) for a, v in self.q_table.items()},
                "p_goal": None if self.p_goal is None else round(self.p_goal, 4),
                "goal_belief": round(self.goal_belief, 4),
                "plan_seconds": None if self.plan_seconds is None else round(self.plan_seconds, 4),
                "command_id": self.command_id, "blocked": list(self.blocked), "retried": self.retried}


@dataclass(frozen=True)
class LoopReport:
    """What the planner has done so far: its steps and, once finished, why it stopped."""

    steps: tuple[LoopStep, ...] = ()
    finished: bool = False
    reason: str | None = None  # "goal" | "budget" | "no applicable action"

    @property
    def actions(self) -> list[str]:
        return [s.action for s in self.steps if s.action is not None]


@dataclass(frozen=True)
class _State:
    phase: Phase = Phase.WAITING
    command: ActionCommand | None = None
    report: LoopReport = field(default_factory=LoopReport)
    last_update_id: int = -1
    rng: np.random.Generator | None = None
    # Blocks of actions whose stroke never happened (no IK solution for the believed pose, or a
    # force stop on the approach) or was cut short: their families are not chosen until the block
    # is lifted (the object or a near neighbour moved in the belief; see Block).
    blocked: tuple[Block, ...] = ()

    def __deepcopy__(self, memo):
        # Drake clones abstract state (deepcopy) at every update; this state is never mutated in
        # place (each update makes a new one and copies the generator before drawing), so copies
        # can share it.
        return self


def object_belief(belief: Belief, scene: Scene, object_id: str) -> ObjectBelief:
    """What the executor acts on: the believed centre and its uncertainty, the last perceived yaw and
    the model's size."""
    est = belief.objects[object_id]
    obs = est.last_observation
    model = obs.model if obs is not None and obs.model in CATALOGUE else scene.object(object_id).model
    yaw = obs.yaw_deg if obs is not None and obs.yaw_deg is not None else scene.object(object_id).yaw_deg
    std = (float(np.sqrt(est.cov[0, 0])), float(np.sqrt(est.cov[1, 1])))
    return ObjectBelief(est.mean[0], est.mean[1], float(yaw), CATALOGUE[model].size_cm, std)


class AffordancePlanner(LeafSystem):
    """Chooses and commands the next action; see the module docstring.

    Args:
        world: the WorldModel shared with the AffordanceStateEstimator.
        max_actions: the action budget (the paper: 4).
        episodes, horizon: N_e and d of Algorithm 1.
        seed: the seed of the planner's generator.
        planner: "flat" (Algorithm 1) or "search" (planning/sequence_search.py); see planning.planner.PLANNERS.
        period_s: how often it looks at its inputs.
    """

    def __init__(self, world: WorldModel, max_actions: int = DEFAULT_MAX_ACTIONS,
                 episodes: int = DEFAULT_EPISODES, horizon: int = DEFAULT_HORIZON, seed: int = 0,
                 period_s: float = UPDATE_PERIOD_S, planner: str = DEFAULT_PLANNER):
        super().__init__()
        self.set_name("affordance_planner")
        self.world = world
        self.max_actions = int(max_actions)
        self.episodes = int(episodes)
        self.horizon = int(horizon)
        if planner not in PLANNERS:
            raise ValueError(f"unknown planner {planner!r}; planners: {', '.join(PLANNERS)}")
        self.planner = planner
        self._belief = self.DeclareAbstractInputPort("belief", Value[object](None))
        self._status = self.DeclareAbstractInputPort("executor_status", Value[object](ExecutionStatus()))
        self._state = self.DeclareAbstractState(Value[object](_State(rng=np.random.default_rng(seed))))
        # Outputs depend on the state alone (no direct feedthrough: the loop has no algebraic cycle).
        only_state = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("command", lambda: Value[object](None), self._calc_command,
                                       prerequisites_of_calc=only_state)
        self.DeclareVectorOutputPort("done", 1, self._calc_done, prerequisites_of_calc=only_state)
        self.DeclareAbstractOutputPort("report", lambda: Value[object](LoopReport()), self._calc_report,
                                       prerequisites_of_calc=only_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)

    def _st(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def _calc_command(self, context, output):
        output.set_value(self._st(context).command)

    def _calc_done(self, context, output):
        output.SetFromVector([1.0 if self._st(context).phase is Phase.FINISHED else 0.0])

    def _calc_report(self, context, output):
        output.set_value(self._st(context).report)

    def _update(self, context, state):
        st = self._st(context)
        if st.phase is Phase.FINISHED:
            return
        belief: Belief | None = self._belief.Eval(context)
        if belief is None or belief.update_id == st.last_update_id:
            return
        status: ExecutionStatus = self._status.Eval(context)
        sent = -1 if st.command is None else st.command.command_id
        if belief.command_id < sent or not (status.finished and status.command_id == sent):
            return  # the last action is still running or its effect is not in the belief yet
        failed = (status.phase == "unreachable" or status.stopped_by_force == "approach"
                  or STROKE_CUT_SHORT in status.notes)
        if st.command is not None and failed:
            # the stroke never happened or was cut short: on the same believed poses its family would
            # fail again (no IK solution, the hand touches something on its way, or the arm cannot
            # follow the stroke), so choose among the others
            st = replace(st, blocked=st.blocked + (Block.after(st.command.action, belief),))
        new = self.decide(st, belief)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def decide(self, st: _State, belief: Belief) -> _State:
        """One decision on ``belief`` (public so that it can be tested without a simulator)."""
        domain, _pf = self.world.lookup(belief)
        # blocks whose object's surroundings have changed since are lifted now
        blocks = tuple(b for b in st.blocked if not b.lifted(belief))
        st = replace(st, blocked=blocks)
        rng = copy.deepcopy(st.rng)
        ps = belief.particles
        w = ps.weights()
        holds, _ = domain.engine.holds(ps, domain.goal_query, rng)
        goal_belief = float(w @ holds)
        n_sent = len(st.report.actions)
        index = len(st.report.steps)

        def finish(reason, plan_result=None):
            step = LoopStep(index, belief.to_dict(), None, None, dict(plan_result.q) if plan_result else {},
                            None, goal_belief, plan_result.seconds if plan_result else None, None,
                            tuple(str(b.action) for b in blocks))
            report = LoopReport(st.report.steps + (step,), True, reason)
            return replace(st, phase=Phase.FINISHED, report=report, last_update_id=belief.update_id, rng=rng)

        if goal_belief >= GOAL_BELIEF:
            return finish("goal")
        if n_sent >= self.max_actions:
            return finish("budget")
        t0 = time.perf_counter()
        allowed = None if not blocks else [a for a in domain.actions
                                           if not any(b.covers(parse_action(a)) for b in blocks)]
        # the episodes never look past the budget: with one action left, only the goal after it counts
        horizon = min(self.horizon, self.max_actions - n_sent)
        result = plan_with(self.planner, domain, ps, episodes=self.episodes, horizon=horizon, rng=rng,
                           first_actions=allowed)
        retried = result.best is None and allowed is not None
        if retried:
            # every applicable action is blocked: stopping fails for certain, trying one again can
            # only spend budget that stopping forfeits, and may get through (under the action-noise
            # fault a stroke's start varies from try to try; an IK failure on the same belief will
            # not). The step's ``blocked`` still lists the families, the chosen action's among them.
            result = plan_with(self.planner, domain, ps, episodes=self.episodes, horizon=horizon, rng=rng)
        result.seconds = time.perf_counter() - t0
        if result.best is None:
            return finish("no applicable action", result)
        best = result.best
        action = parse_action(best)
        neighbours = tuple(object_belief(belief, domain.scene, o) for o in belief.objects if o != action.obj)
        command = ActionCommand(action, object_belief(belief, domain.scene, action.obj),
                                (st.command.command_id + 1) if st.command is not None else 1, neighbours)
        step = LoopStep(index, belief.to_dict(), best, result.q[best], dict(result.q),
                        result.p_goal, goal_belief, result.seconds, command.command_id,
                        tuple(str(b.action) for b in blocks), retried)
        report = LoopReport(st.report.steps + (step,), False, None)
        return _State(Phase.WAITING, command, report, belief.update_id, rng, blocks)
