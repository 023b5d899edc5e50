"""AffordanceStateEstimator: the LeafSystem around the DC particle filter (relaff_drake/estimator.py).

    observed_objects (abstract list[ObservedObject]) --> +---------------------------+
    executor_status  (abstract ExecutionStatus)      --> | AffordanceStateEstimator  | --> belief (Belief or None)
    command          (abstract ActionCommand or None)--> +---------------------------+

It takes a perception snapshot (evaluates ``observed_objects``, which renders the eyes and runs
stereo perception only then) at the first update, to start the belief, and again each time the
executor has finished a command whose effect the belief does not include yet, ``settle_s`` after the
executor reported it finished (a pushed box may still slide): it predicts with that command's action
and weighs by the snapshot (an object missing from it is looked for in up to LOOK_AGAIN_TRIES more
snapshots, one per period). A command the executor could not start (phase "unreachable") changed
nothing: only the snapshot is folded in. What the executor's status says about a command (its notes,
a force stop) is added to the belief's notes as "<action>: <note>", so episode records show it. The
belief and the filter's generator are its abstract state, updated by a periodic unrestricted event;
it never reads the simulator's state.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem

from planning.action_executor import ExecutionStatus
from planning.planner_system import WorldModel
from relaff_drake.errors import UserError
from relaff_drake.estimator import LOOK_AGAIN_TRIES, Belief

UPDATE_PERIOD_S = 0.05
SETTLE_S = 0.3
# An object the robot knows (by its colour) but does not see in the first snapshot is looked for in
# this many more snapshots, one per period, before the estimator gives up.
FIRST_SIGHTING_TRIES = 4


# The notes an action leaves in the belief (and so in episode records); readers of the records
# (benchmarks/eval_failures.py, bench_blocking_replay.py) match them with these same functions.
def not_executed_note(action, why: str) -> str:
    """The executor could not start ``action`` (no IK solution): nothing moved."""
    return f"{action} was not executed: {why}"


def executed_note(action, note: str) -> str:
    """What the executor said about an executed ``action`` (e.g. force_stop_note, a stroke cut short)."""
    return f"{action}: {note}"


def looked_again_note(looks: int, seen: list[str]) -> str:
    """Objects were missing after an action: ``looks`` more snapshots were taken; ``seen``: every
    object seen in one of them or the first."""
    return f"looked again {looks} time(s) for objects missing after the action; seen: {', '.join(seen) or 'none'}"


def force_stop_note(phase: str) -> str:
    """The force trigger stopped the hand in ``phase`` ("approach": the stroke never happened)."""
    return f"the hand's force trigger stopped the {phase}"


class ObjectsNotSeen(UserError):
    """Perception saw some objects of the scene in none of the first snapshots, so no belief can start.
    The closed loop ends there (``run_loop``: reason "objects not seen"), it does not crash."""

    def __init__(self, ids: list[str], snapshots: int):
        self.ids = list(ids)
        super().__init__(f"the first {snapshots} perception snapshots did not see {', '.join(ids)}: "
                         "the state estimator needs a first sighting of every object to start its belief")


@dataclass(frozen=True)
class _State:
    belief: Belief | None = None
    rng: np.random.Generator | None = None
    finished_since: float | None = None  # when the executor was first seen finished with a new command
    snapshots: int = 0
    # before the first belief, and after an action: each object's first sighting in the snapshots
    # looked at so far (after an action: ``looks`` of them since it ended)
    looks: int = 0
    sightings: tuple = ()

    def __deepcopy__(self, memo):
        # Drake clones abstract state (deepcopy) at every update; this state is never mutated in
        # place (each update makes a new one and copies the generator before drawing), so copies
        # can share it.
        return self


class AffordanceStateEstimator(LeafSystem):
    """The belief over the objects' coordinates from perception snapshots and executed actions.

    Args:
        world: the WorldModel shared with the AffordancePlanner (it builds the program for the
            objects of the first snapshot).
        colours: object id -> RGB: the objects the robot knows it should find (it looks again when
            one is missing from the first snapshot); not used for inference.
        seed: the seed of the filter's generator.
        settle_s: how long after an action ends the snapshot is taken.
        period_s: how often it looks at its inputs.
    """

    def __init__(self, world: WorldModel, colours: dict | None = None, seed: int = 0,
                 settle_s: float = SETTLE_S, period_s: float = UPDATE_PERIOD_S):
        super().__init__()
        self.set_name("affordance_state_estimator")
        self.world = world
        self.colours = dict(colours or {})
        self.settle_s = float(settle_s)
        self._observed = self.DeclareAbstractInputPort("observed_objects", Value[object]([]))
        self._status = self.DeclareAbstractInputPort("executor_status", Value[object](ExecutionStatus()))
        self._command = self.DeclareAbstractInputPort("command", Value[object](None))
        self._state = self.DeclareAbstractState(Value[object](_State(rng=np.random.default_rng(seed))))
        # The belief depends on the state alone (no direct feedthrough: no algebraic loop).
        self.DeclareAbstractOutputPort("belief", lambda: Value[object](None), self._calc_belief,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)

    def _st(self, context) -> _State:
        return context.get_abstract_state(self._state).get_value()

    def _calc_belief(self, context, output):
        output.set_value(self._st(context).belief)

    def _update(self, context, state):
        st = self._st(context)
        new = self.step(st, context)
        if new is not st:
            state.get_mutable_abstract_state(self._state).set_value(new)

    def step(self, st: _State, context) -> _State:
        """The next state: the first belief, a belief with the finished command folded in, or ``st``."""
        t = context.get_time()
        if st.belief is None:
            # nothing moves before the first action: each object's first sighting in any of these
            # snapshots starts it (one snapshot seeing all six is rarer: 0.9^6 = 53% at a 10% miss)
            sightings = dict(st.sightings)
            for o in self._observed.Eval(context):
                if o.detected and o.id not in sightings:
                    sightings[o.id] = o
            unseen = sorted(set(self.colours) - set(sightings))
            if unseen and st.snapshots < FIRST_SIGHTING_TRIES:
                return replace(st, snapshots=st.snapshots + 1, sightings=tuple(sightings.items()))  # look again
            if unseen:
                raise ObjectsNotSeen(unseen, st.snapshots + 1)
            # in the robot's own order of its objects, whichever was seen first: the program built for
            # the believed scene, and the order its particles are drawn in, depend on the order
            rank = {oid: i for i, oid in enumerate(self.colours)}
            observations = sorted(sightings.values(), key=lambda o: rank.get(o.id, len(rank)))
            scene = WorldModel.believed_scene(observations, self.colours)
            _domain, pf = self.world.get(scene)
            rng = copy.deepcopy(st.rng)
            return _State(pf.initialize(observations, rng), rng, None, st.snapshots + 1)
        status: ExecutionStatus = self._status.Eval(context)
        if not status.finished or status.command_id <= st.belief.command_id:
            return st if st.finished_since is None else replace(st, finished_since=None, looks=0, sightings=())
        if st.finished_since is None:
            return replace(st, finished_since=t)
        if t - st.finished_since < self.settle_s - 1e-9:
            return st
        command = self._command.Eval(context)
        if command is None or command.command_id != status.command_id:
            raise RuntimeError(f"estimator: the executor finished command {status.command_id} but the "
                               f"command input holds {None if command is None else command.command_id}")
        action = None if status.phase == "unreachable" else str(command.action)
        sightings = dict(st.sightings)
        for o in self._observed.Eval(context):
            if o.detected and o.id not in sightings:
                sightings[o.id] = o
        if set(st.belief.objects) - set(sightings) and st.looks < LOOK_AGAIN_TRIES:
            return replace(st, looks=st.looks + 1, sightings=tuple(sightings.items()), snapshots=st.snapshots + 1)
        observations = list(sightings.values())
        _domain, pf = self.world.lookup(st.belief)
        rng = copy.deepcopy(st.rng)
        belief = pf.update(st.belief, action, observations, rng, command_id=command.command_id)
        if action is None:
            belief = replace(belief, notes=belief.notes + (
                not_executed_note(command.action, "; ".join(status.notes) or "unreachable"),))
        else:
            # what the executor said about an executed action (a force stop, a stroke cut short by the
            # arm's reach, the action-noise fault's perturbation) goes into the episode record
            said = ((force_stop_note(status.stopped_by_force),) if status.stopped_by_force else ()) + tuple(status.notes)
            belief = replace(belief, notes=belief.notes + tuple(executed_note(command.action, n) for n in said))
        if st.looks:
            belief = replace(belief, notes=belief.notes + (looked_again_note(st.looks, sorted(sightings)),))
        return _State(belief, rng, None, st.snapshots + 1)

