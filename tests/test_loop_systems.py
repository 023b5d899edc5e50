"""The loop's own LeafSystems alone, with fixed inputs: AffordanceStateEstimator and AffordancePlanner."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.systems.analysis import Simulator  # noqa: E402

from diagrams.estimator_system import SETTLE_S, AffordanceStateEstimator, looked_again_note  # noqa: E402
from planning.action_executor import ActionCommand, ExecutionStatus  # noqa: E402
from planning.goals import load_goal  # noqa: E402
from planning.motor_skills import ObjectBelief  # noqa: E402
from planning.planner_system import AffordancePlanner, WorldModel  # noqa: E402
from relaff_drake.actions import parse_action  # noqa: E402
from relaff_drake.observation import ObservedObject  # noqa: E402

MODEL = Path(__file__).parent / "fixtures" / "planner" / "paper_model.dc"


def workspace(arm, kind, distance_cm, shape, x, y):
    """A stand-in reachable/6 (the IK maps are tested elsewhere): the paper's workspace."""
    return (np.abs(np.asarray(x)) < 30) & (np.asarray(y) > 20) & (np.asarray(y) < 60)


def nowhere(arm, kind, distance_cm, shape, x, y):
    return np.zeros(np.shape(x), bool)


def obs(oid, x, y, shape="sprism", model="sprism_a", sigma=0.5):
    return ObservedObject(oid, shape, x, y, 0.0, 11.3, sigma_cm=sigma, model=model)


# The paper's section 5.3 example: two small prisms at (10, 35) and (12, 55).
PAPER = [obs("o1", 10, 35), obs("o2", 12, 55)]


def world(goal=1, reachable=workspace, particles=300):
    return WorldModel(load_goal(goal), MODEL, particles, reachable=reachable)


def idle_estimator(seed=3):
    """An estimator seeing PAPER, no command sent yet: (system, context, simulator)."""
    est = AffordanceStateEstimator(world(), seed=seed)
    ctx = est.CreateDefaultContext()
    est.GetInputPort("observed_objects").FixValue(ctx, PAPER)
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus())
    est.GetInputPort("command").FixValue(ctx, None)
    return est, ctx, Simulator(est, ctx)


def test_estimator_alone_starts_then_folds_in_a_finished_action():
    est, ctx, sim = idle_estimator()
    assert est.GetOutputPort("belief").Eval(ctx) is None
    sim.AdvanceTo(0.01)  # the update at t = 0 takes the first snapshot
    b0 = est.GetOutputPort("belief").Eval(ctx)
    assert b0.step == 0 and b0.command_id == -1
    assert abs(b0.mean("o1")[0] - 10) < 0.2 and abs(b0.mean("o2")[1] - 55) < 0.2

    # An action is running: nothing changes.
    tap = parse_action("tap(o1,right,10)")
    cmd = ActionCommand(tap, ObjectBelief(10, 35, 0, (4, 8, 8)), 1)
    est.GetInputPort("command").FixValue(ctx, cmd)
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "stroke"))
    sim.AdvanceTo(1.0)
    assert est.GetOutputPort("belief").Eval(ctx).update_id == b0.update_id

    # It finished: after the settle time the snapshot is taken and the tap folded in.
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "done"))
    est.GetInputPort("observed_objects").FixValue(ctx, [obs("o1", 20.4, 35.1), obs("o2", 12, 55)])
    sim.AdvanceTo(1.0 + SETTLE_S / 2)
    assert est.GetOutputPort("belief").Eval(ctx).command_id == -1  # still settling
    sim.AdvanceTo(1.0 + SETTLE_S + 0.1)
    b1 = est.GetOutputPort("belief").Eval(ctx)
    assert b1.command_id == 1 and b1.step == 1 and b1.action == "tap(o1,right,10)"
    assert b1.effect_predicted is True
    assert abs(b1.mean("o1")[0] - 20.4) < 0.5

    # An action the executor could not start: the snapshot alone is folded in.
    cmd2 = ActionCommand(parse_action("push(o2,right,25)"), ObjectBelief(12, 55, 0, (4, 8, 8)), 2)
    est.GetInputPort("command").FixValue(ctx, cmd2)
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(2, "unreachable", None, ("no IK",)))
    sim.AdvanceTo(2.5)
    b2 = est.GetOutputPort("belief").Eval(ctx)
    assert b2.command_id == 2 and b2.step == 1 and b2.action is None
    assert any("was not executed: no IK" in n for n in b2.notes)
    assert abs(b2.mean("o2")[1] - 55) < 0.5


def test_estimator_looks_again_for_an_object_missing_from_the_first_snapshot():
    from relaff_drake.errors import UserError

    colours = {"o1": (1, 0, 0), "o2": (0, 1, 0)}
    est = AffordanceStateEstimator(world(), colours)
    ctx = est.CreateDefaultContext()
    est.GetInputPort("observed_objects").FixValue(ctx, [PAPER[0], ObservedObject.missing("o2")])
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus())
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.11)  # two looks: o2 still missing, no belief yet
    assert est.GetOutputPort("belief").Eval(ctx) is None
    est.GetInputPort("observed_objects").FixValue(ctx, PAPER)  # there it is
    sim.AdvanceTo(0.16)
    assert est.GetOutputPort("belief").Eval(ctx).objects["o2"].seen

    est = AffordanceStateEstimator(world(), colours)
    ctx = est.CreateDefaultContext()
    est.GetInputPort("observed_objects").FixValue(ctx, [PAPER[0], ObservedObject.missing("o2")])
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus())
    with pytest.raises(UserError, match="did not see o2"):
        Simulator(est, ctx).AdvanceTo(1.0)


def test_estimator_starts_from_sightings_in_different_first_snapshots():
    # no snapshot sees both (a missed detection each time): each object's first sighting starts it
    colours = {"o1": (1, 0, 0), "o2": (0, 1, 0)}
    est = AffordanceStateEstimator(world(), colours)
    ctx = est.CreateDefaultContext()
    est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus())
    est.GetInputPort("observed_objects").FixValue(ctx, [obs("o1", 10, 35), ObservedObject.missing("o2")])
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.06)
    assert est.GetOutputPort("belief").Eval(ctx) is None
    # now o2 is seen and o1 missed
    est.GetInputPort("observed_objects").FixValue(ctx, [ObservedObject.missing("o1"), obs("o2", -10, 45)])
    sim.AdvanceTo(0.11)
    belief = est.GetOutputPort("belief").Eval(ctx)
    assert belief is not None and belief.objects["o1"].seen and belief.objects["o2"].seen
    assert abs(belief.mean("o1")[0] - 10) < 0.3 and abs(belief.mean("o2")[0] + 10) < 0.3
    # o2 seen first this time: the belief (its program, its particles) is the same as above
    est2 = AffordanceStateEstimator(world(), colours)
    ctx2 = est2.CreateDefaultContext()
    est2.GetInputPort("executor_status").FixValue(ctx2, ExecutionStatus())
    est2.GetInputPort("observed_objects").FixValue(ctx2, [ObservedObject.missing("o1"), obs("o2", -10, 45)])
    sim2 = Simulator(est2, ctx2)
    sim2.AdvanceTo(0.06)
    est2.GetInputPort("observed_objects").FixValue(ctx2, [obs("o1", 10, 35), ObservedObject.missing("o2")])
    sim2.AdvanceTo(0.11)
    belief2 = est2.GetOutputPort("belief").Eval(ctx2)
    assert list(belief2.objects) == list(belief.objects) == ["o1", "o2"]
    assert np.array_equal(belief2.particles.value, belief.particles.value)


def test_estimator_looks_again_for_an_object_missing_after_an_action():
    from diagrams.estimator_system import UPDATE_PERIOD_S
    from relaff_drake.estimator import LOOK_AGAIN_TRIES

    def run(later_snapshot):
        est, ctx, sim = idle_estimator()
        sim.AdvanceTo(0.01)
        b0 = est.GetOutputPort("belief").Eval(ctx)
        # o2 pushed to y = 65, then missing from the snapshot after the action
        est.GetInputPort("command").FixValue(ctx, ActionCommand(parse_action("push(o2,right,25)"),
                                                                ObjectBelief(12, 55, 0, (4, 8, 8)), 1))
        est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "stroke"))
        sim.AdvanceTo(1.0)
        est.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "done"))
        est.GetInputPort("observed_objects").FixValue(ctx, [obs("o1", 10, 35), ObservedObject.missing("o2")])
        t_first = 1.0 + SETTLE_S  # about when the first snapshot after the action is looked at
        sim.AdvanceTo(t_first + UPDATE_PERIOD_S * 1.5)
        assert est.GetOutputPort("belief").Eval(ctx).update_id == b0.update_id  # looking again, not updated
        est.GetInputPort("observed_objects").FixValue(ctx, later_snapshot)
        sim.AdvanceTo(t_first + UPDATE_PERIOD_S * (LOOK_AGAIN_TRIES + 2))
        return est.GetOutputPort("belief").Eval(ctx)

    # seen in a later look: that sighting is folded in with the action, once
    b = run([obs("o1", 10, 35), obs("o2", 12, 66)])
    assert b.command_id == 1 and b.step == 1 and b.action == "push(o2,right,25)"
    assert b.objects["o2"].seen and abs(b.mean("o2")[1] - 66) < 0.6
    assert any(n.startswith("looked again") and "o2" in n for n in b.notes)
    # never seen: after LOOK_AGAIN_TRIES more looks the update goes ahead without it
    b = run([obs("o1", 10, 35), ObservedObject.missing("o2")])
    assert b.command_id == 1 and not b.objects["o2"].seen
    assert looked_again_note(LOOK_AGAIN_TRIES, ["o1"]) in b.notes, b.notes


def planner_context(planner, belief, status=ExecutionStatus()):
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("belief").FixValue(ctx, belief)
    planner.GetInputPort("executor_status").FixValue(ctx, status)
    return ctx


def first_belief(w, observations, seed=0):
    scene = WorldModel.believed_scene(observations)
    _domain, pf = w.get(scene)
    return pf.initialize(observations, np.random.default_rng(seed))


def test_planner_alone_commands_the_best_action_on_the_belief():
    w = world()
    planner = AffordancePlanner(w, episodes=200, seed=1)
    ctx = planner_context(planner, first_belief(w, PAPER))
    assert planner.GetOutputPort("command").Eval(ctx) is None
    Simulator(planner, ctx).AdvanceTo(0.01)
    cmd = planner.GetOutputPort("command").Eval(ctx)
    report = planner.GetOutputPort("report").Eval(ctx)
    assert cmd is not None and cmd.command_id == 1
    step = report.steps[0]
    assert str(cmd.action) == step.action and step.q == max(step.q_table.values())
    # From (10, 35) and (12, 55) one push of o1 (15 cm) brings the two together: Goal 1 in one step.
    assert step.q == pytest.approx(-1.0, abs=0.05) and step.p_goal > 0.95
    assert cmd.action.obj == "o1" and cmd.action.kind == "push"
    # The executor acts on the believed pose, the perceived yaw and the perceived model's size.
    assert abs(cmd.belief.x - 10) < 0.3 and cmd.belief.size_cm == (4.0, 8.0, 8.0)
    assert planner.GetOutputPort("done").Eval(ctx)[0] == 0.0
    # It waits while the command runs (the executor has not reported it finished).
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "approach"))
    sim = Simulator(planner, ctx)
    sim.AdvanceTo(0.5)
    assert len(planner.GetOutputPort("report").Eval(ctx).steps) == 1
    # The arm could not start it (no IK solution): on the next belief it chooses another action.
    b = first_belief(w, PAPER)
    planner.GetInputPort("belief").FixValue(ctx, replace(b, update_id=1, command_id=1))
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "unreachable"))
    sim.AdvanceTo(0.6)
    cmd2 = planner.GetOutputPort("command").Eval(ctx)
    assert cmd2.command_id == 2 and str(cmd2.action) != str(cmd.action)
    assert planner.GetOutputPort("report").Eval(ctx).actions == [str(cmd.action), str(cmd2.action)]


def test_planner_does_not_repeat_an_action_the_force_trigger_stopped_on_approach():
    w = world()
    planner = AffordancePlanner(w, episodes=200, seed=1)
    ctx = planner_context(planner, first_belief(w, PAPER))
    sim = Simulator(planner, ctx)
    sim.AdvanceTo(0.01)
    first = planner.GetOutputPort("command").Eval(ctx)
    # the hand touched something on its way: nothing moved, the belief comes back unchanged
    planner.GetInputPort("belief").FixValue(ctx, replace(first_belief(w, PAPER), update_id=1, command_id=1))
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "done", "approach"))
    sim.AdvanceTo(0.1)
    second = planner.GetOutputPort("command").Eval(ctx)
    assert second.command_id == 2 and str(second.action) != str(first.action)
    # a stroke that did happen (a force stop on the retreat) blocks nothing new, and lifts nothing:
    # around o1 nothing has moved
    planner.GetInputPort("belief").FixValue(ctx, replace(first_belief(w, PAPER), update_id=2, command_id=2))
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(2, "done", "retreat"))
    sim.AdvanceTo(0.2)
    third = planner.GetOutputPort("command").Eval(ctx)
    assert third.command_id == 3
    # o1 moved 3 cm: the situation the approach failed in is gone, so the action is back
    moved = [obs("o1", 13, 35), PAPER[1]]
    planner.GetInputPort("belief").FixValue(ctx, replace(first_belief(w, moved), update_id=3, command_id=3))
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(3, "done"))
    sim.AdvanceTo(0.3)
    steps = planner.GetOutputPort("report").Eval(ctx).steps
    assert str(second.action) in steps[2].q_table
    assert str(first.action) not in steps[1].q_table and str(first.action) not in steps[2].q_table
    assert str(first.action) in steps[3].q_table


def test_planner_tries_a_blocked_action_again_when_every_action_is_blocked():
    # only right-arm taps on o1 are applicable: one approach stop blocks them all
    def right_taps_on_o1(arm, kind, distance_cm, shape, x, y):
        return np.asarray(x) < 11 if (arm, kind) == ("right", "tap") else np.zeros(np.shape(x), bool)

    w = world(reachable=right_taps_on_o1)
    planner = AffordancePlanner(w, episodes=200, seed=1)
    ctx = planner_context(planner, first_belief(w, PAPER))
    sim = Simulator(planner, ctx)
    sim.AdvanceTo(0.01)
    first = planner.GetOutputPort("command").Eval(ctx)
    assert str(first.action).startswith("tap(o1,right,")
    planner.GetInputPort("belief").FixValue(ctx, replace(first_belief(w, PAPER), update_id=1, command_id=1))
    planner.GetInputPort("executor_status").FixValue(ctx, ExecutionStatus(1, "done", "approach"))
    sim.AdvanceTo(0.1)
    second = planner.GetOutputPort("command").Eval(ctx)
    report = planner.GetOutputPort("report").Eval(ctx)
    assert not report.finished and second.command_id == 2
    assert str(second.action).startswith("tap(o1,right,") and report.steps[1].blocked
    assert report.steps[1].retried and report.steps[1].to_dict()["retried"] is True
    assert not report.steps[0].retried


def test_planner_stops_on_goal_budget_and_no_applicable_action():
    w = world()
    near = [obs("o1", 10, 35), obs("o2", 12, 41)]  # already near each other
    planner = AffordancePlanner(w, episodes=50)
    ctx = planner_context(planner, first_belief(w, near))
    Simulator(planner, ctx).AdvanceTo(0.01)
    report = planner.GetOutputPort("report").Eval(ctx)
    assert report.finished and report.reason == "goal" and report.actions == []
    assert planner.GetOutputPort("done").Eval(ctx)[0] == 1.0
    assert planner.GetOutputPort("command").Eval(ctx) is None

    planner = AffordancePlanner(w, max_actions=0, episodes=50)
    ctx = planner_context(planner, first_belief(w, PAPER))
    Simulator(planner, ctx).AdvanceTo(0.01)
    assert planner.GetOutputPort("report").Eval(ctx).reason == "budget"

    w0 = world(reachable=nowhere)
    planner = AffordancePlanner(w0, episodes=50)
    ctx = planner_context(planner, first_belief(w0, PAPER))
    Simulator(planner, ctx).AdvanceTo(0.01)
    report = planner.GetOutputPort("report").Eval(ctx)
    assert report.reason == "no applicable action" and planner.GetOutputPort("done").Eval(ctx)[0] == 1.0


def test_planner_goes_on_acting_while_the_goal_holds_in_less_than_goal_belief():
    # o1 and o2 9.6 cm apart, seen with 1 cm sigma: near/2 (< 10 cm) holds in ~60% of the belief, a
    # majority, but not enough to stop (GOAL_BELIEF)
    from planning.planner_system import GOAL_BELIEF

    w = world()
    border = [obs("o1", 10, 35, sigma=1.0), obs("o2", 10, 44.6, sigma=1.0)]
    belief = first_belief(w, border)
    planner = AffordancePlanner(w, episodes=50)
    ctx = planner_context(planner, belief)
    Simulator(planner, ctx).AdvanceTo(0.01)
    step = planner.GetOutputPort("report").Eval(ctx).steps[0]
    assert 0.5 < step.goal_belief < GOAL_BELIEF and step.action is not None  # acts, does not stop


def test_world_model_believed_scene_and_bad_goal():
    from relaff_drake.errors import UserError

    scene = WorldModel.believed_scene([obs("o1", 1, 30), ObservedObject.missing("o2"),
                                       ObservedObject("o3", "bprism", 5, 40, 10.0, 16, sigma_cm=1)])
    assert scene.ids == ["o1", "o3"] and scene.object("o3").model == "bprism_a"
    assert scene.object("o3").yaw_deg == 10.0
    with pytest.raises(UserError, match="bprism"):
        world(goal=2).get(WorldModel.believed_scene(PAPER))  # goal 2 names a bprism; none was seen
