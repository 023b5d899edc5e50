"""The closed loop's memory of strokes that never happened: AffordancePlanner's blocks (a failed
action's family, kept until the object or a near neighbour moved) and the estimator's notes."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.systems.analysis import Simulator  # noqa: E402

from diagrams.estimator_system import SETTLE_S, AffordanceStateEstimator  # noqa: E402
from planning.action_executor import ActionCommand, ExecutionStatus  # noqa: E402
from planning.goals import load_goal  # noqa: E402
from planning.motor_skills import ObjectBelief  # noqa: E402
from planning.planner_system import (MOVED_CM, NEIGHBOUR_CM, AffordancePlanner, Block,  # noqa: E402
                                     WorldModel, _State)
from relaff_drake.actions import parse_action  # noqa: E402
from relaff_drake.observation import ObservedObject  # noqa: E402

MODEL = Path(__file__).parent / "fixtures" / "planner" / "paper_model.dc"


def anywhere(*args):
    """Every object is in every action space (works for reachable/4 and reachable/6)."""
    return np.ones(np.shape(args[-1]), bool)


def obs(oid, x, y):
    return ObservedObject(oid, "sprism", x, y, 0.0, 11.3, sigma_cm=0.3, model="sprism_a")


# o2 with a neighbour o1 17.5 cm to its left (x +, beyond the pushing paddles' reach) and a far
# object o3 (32 cm away); none occludes another (no object in front of another within 10 cm in x).
O1, O2, O3 = (17.5, 40.0), (0.0, 40.0), (-25.0, 60.0)


def scene(o1=O1, o2=O2, o3=O3):
    return [obs("o1", *o1), obs("o2", *o2), obs("o3", *o3)]


@pytest.fixture(scope="module")
def world():
    return WorldModel(load_goal(1), MODEL, 200, reachable=anywhere)


def belief(world, observations, update_id, command_id, seed=0):
    _domain, pf = world.get(WorldModel.believed_scene(observations))
    return replace(pf.initialize(observations, np.random.default_rng(seed)),
                   update_id=update_id, command_id=command_id)


class Loop:
    """The planner alone, its last command reported finished each time, on beliefs we give it."""

    def __init__(self, world, failed: str):
        self.planner = AffordancePlanner(world, max_actions=8, episodes=20, horizon=2, seed=1)
        self.ctx = self.planner.CreateDefaultContext()
        # as if the planner had just sent ``failed`` (command 1) on the starting belief
        cmd = ActionCommand(parse_action(failed), ObjectBelief(*O2, 0.0, (4, 8, 8)), 1)
        self.ctx.get_mutable_abstract_state(0).set_value(
            _State(command=cmd, last_update_id=0, rng=np.random.default_rng(1)))
        self.world = world
        self.sim = Simulator(self.planner, self.ctx)
        self.t = 0.0

    def report(self, status: ExecutionStatus, observations, seed=0):
        """The executor finished the last command with ``status``; the belief is on ``observations``.
        Returns the decision's LoopStep."""
        n = len(self.planner.GetOutputPort("report").Eval(self.ctx).steps)
        cid = status.command_id
        self.planner.GetInputPort("belief").FixValue(self.ctx, belief(self.world, observations, cid, cid, seed))
        self.planner.GetInputPort("executor_status").FixValue(self.ctx, status)
        self.t += 0.1
        self.sim.AdvanceTo(self.t)
        steps = self.planner.GetOutputPort("report").Eval(self.ctx).steps
        assert len(steps) == n + 1
        return steps[-1]

    @property
    def command_id(self):
        return self.planner.GetOutputPort("command").Eval(self.ctx).command_id


def taps(step, obj, arm):
    return [a for a in step.q_table if a.startswith(f"tap({obj},{arm},")]


def test_an_approach_stop_blocks_the_family_until_o2_or_a_neighbour_moves(world):
    loop = Loop(world, "tap(o2,left,20)")
    s1 = loop.report(ExecutionStatus(1, "done", "approach"), scene())
    # neither tap(o2,left,*) (the same approach), the right-arm taps and other objects' actions stay
    assert taps(s1, "o2", "left") == []
    assert sorted(taps(s1, "o2", "right")) == ["tap(o2,right,10)", "tap(o2,right,20)"]
    assert "tap(o1,left,10)" in s1.q_table and "push(o2,left,15)" in s1.q_table
    assert s1.blocked == ("tap(o2,left,20)",) and s1.action not in ("tap(o2,left,10)", "tap(o2,left,20)")
    assert not s1.retried  # other actions were left: the blocks held

    # another action was carried out and moved only the far object: the block stays
    s2 = loop.report(ExecutionStatus(loop.command_id, "done"), scene(o3=(-25.0, 72.0)), seed=1)
    assert taps(s2, "o2", "left") == [] and s2.blocked == ("tap(o2,left,20)",)
    # the belief's own drift (well under MOVED_CM) changes nothing either
    s3 = loop.report(ExecutionStatus(loop.command_id, "done"), scene(o1=(18.0, 40.3), o3=(-25.0, 72.0)), seed=2)
    assert taps(s3, "o2", "left") == []

    # the near neighbour o1 moved by 3 cm: the hand's way may be clear now
    s4 = loop.report(ExecutionStatus(loop.command_id, "done"), scene(o1=(20.5, 40.0), o3=(-25.0, 72.0)), seed=3)
    assert sorted(taps(s4, "o2", "left")) == ["tap(o2,left,10)", "tap(o2,left,20)"] and s4.blocked == ()


def test_the_block_is_lifted_when_the_object_itself_moves(world):
    loop = Loop(world, "tap(o2,left,10)")
    s1 = loop.report(ExecutionStatus(1, "done", "approach"), scene())
    assert taps(s1, "o2", "left") == []
    s2 = loop.report(ExecutionStatus(loop.command_id, "done"), scene(o2=(0.0, 43.0)), seed=1)
    assert len(taps(s2, "o2", "left")) == 2


def test_an_ik_refusal_blocks_push_families_by_hand(world):
    # push(o2,left,25) not executed: push(o2,left,*) and push(o2,both,*) are blocked, push(o2,right,*) stays
    loop = Loop(world, "push(o2,left,25)")
    s1 = loop.report(ExecutionStatus(1, "unreachable", None, ("no IK solution",)), scene())
    pushes = sorted(a for a in s1.q_table if a.startswith("push(o2,"))
    assert pushes == ["push(o2,right,15)", "push(o2,right,25)"]
    assert len(taps(s1, "o2", "left")) == 2  # another kind: not blocked

    # a failed two-arm push blocks the two-arm pushes only (either hand may have been the one)
    loop = Loop(world, "push(o2,both,15)")
    s1 = loop.report(ExecutionStatus(1, "done", "approach"), scene())
    pushes = sorted(a for a in s1.q_table if a.startswith("push(o2,"))
    assert pushes == ["push(o2,left,15)", "push(o2,left,25)", "push(o2,right,15)", "push(o2,right,25)"]


def test_a_stroke_cut_short_blocks_its_family(world):
    # g4_n6_c04: push(o1,both,15) cut short at the edge of the arms' reach, sent three times
    from planning.motor_skills import STROKE_CUT_SHORT

    loop = Loop(world, "push(o2,both,15)")
    s1 = loop.report(ExecutionStatus(1, "done", None, (STROKE_CUT_SHORT,)), scene())
    assert s1.blocked == ("push(o2,both,15)",)
    assert not any(a.startswith("push(o2,both,") for a in s1.q_table)
    # another note (e.g. the action-noise fault's) is no failure
    loop = Loop(world, "push(o2,both,15)")
    s1 = loop.report(ExecutionStatus(1, "done", None, ("hand strokes perturbed",)), scene())
    assert s1.blocked == () and "push(o2,both,15)" in s1.q_table


def test_a_force_stop_on_the_retreat_blocks_nothing(world):
    loop = Loop(world, "tap(o2,left,20)")
    s1 = loop.report(ExecutionStatus(1, "done", "retreat"), scene())
    assert len(taps(s1, "o2", "left")) == 2 and s1.blocked == ()
    assert s1.to_dict()["blocked"] == []


def test_block_rules_by_hand_and_by_distance():
    tap_l = Block(parse_action("tap(o2,left,20)"), (("o1", 12.0, 40.0), ("o2", 0.0, 40.0), ("o3", -25.0, 60.0)))
    assert tap_l.covers(parse_action("tap(o2,left,10)")) and not tap_l.covers(parse_action("tap(o2,right,20)"))
    assert not tap_l.covers(parse_action("tap(o1,left,20)")) and not tap_l.covers(parse_action("push(o2,left,15)"))
    push_r = Block(parse_action("push(o2,right,15)"), tap_l.centres)
    assert push_r.covers(parse_action("push(o2,both,25)")) and not push_r.covers(parse_action("push(o2,left,25)"))

    class Est:  # what Block.lifted reads of a belief's objects
        def __init__(self, x, y):
            self.mean = (x, y)

    class B:
        def __init__(self, **moved):
            start = {"o1": (12.0, 40.0), "o2": (0.0, 40.0), "o3": (-25.0, 60.0)}
            self.objects = {i: Est(*moved.get(i, p)) for i, p in start.items()}

    assert not tap_l.lifted(B())
    assert not tap_l.lifted(B(o2=(0.0, 40.0 + MOVED_CM - 0.1)))
    assert tap_l.lifted(B(o2=(0.0, 40.0 + MOVED_CM + 0.1)))
    assert tap_l.lifted(B(o1=(12.0 + MOVED_CM + 0.1, 40.0)))  # 12 cm away: a neighbour
    assert not tap_l.lifted(B(o3=(-25.0, 90.0)))  # 32 cm > NEIGHBOUR_CM away: not
    assert NEIGHBOUR_CM == 20.0


def test_estimator_notes_what_the_executor_said_about_an_executed_action(world):
    est = AffordanceStateEstimator(world, seed=3)
    ctx = est.CreateDefaultContext()
    est.GetInputPort("observed_objects").FixValue(ctx, scene())
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus())
    est.GetInputPort("command").FixValue(ctx, None)
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.01)
    cmd = ActionCommand(parse_action("push(o3,right,15)"), ObjectBelief(*O3, 0.0, (4, 8, 8)), 1)
    est.GetInputPort("command").FixValue(ctx, cmd)
    cut = "stroke cut short: the hand left the arm's reach"
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "done", None, (cut,)))
    est.GetInputPort("observed_objects").FixValue(ctx, scene(o3=(-25.0, 74.0)))
    sim.AdvanceTo(SETTLE_S + 0.2)
    b = est.GetOutputPort("belief").Eval(ctx)
    assert b.command_id == 1 and b.action == "push(o3,right,15)"
    assert f"push(o3,right,15): {cut}" in b.notes

    # a force stop on the retreat and a note: both, the force stop first
    cmd2 = ActionCommand(parse_action("push(o1,left,15)"), ObjectBelief(*O1, 0.0, (4, 8, 8)), 2)
    est.GetInputPort("command").FixValue(ctx, cmd2)
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(2, "done", "retreat", ("noise",)))
    sim.AdvanceTo(2 * SETTLE_S + 0.5)
    notes = est.GetOutputPort("belief").Eval(ctx).notes
    mine = [n for n in notes if n.startswith("push(o1,left,15)")]
    assert mine == ["push(o1,left,15): the hand's force trigger stopped the retreat", "push(o1,left,15): noise"]
