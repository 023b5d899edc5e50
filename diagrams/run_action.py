"""Simulate one action on a scene: the API that exploration, evaluation and `relaff act` call.

    from diagrams.run_action import simulate_action
    outcome = simulate_action(scene, parse_action("tap(o1,right,10)"))
    outcome.before["o1"], outcome.after["o1"]      # (x_cm, y_cm, yaw_deg), table frame

The diagram: the station (diagrams/station.py) + an ActionExecutor (planning/action_executor.py)
whose command input is fixed to the action and the object's *true* pose and size (the robot here
acts on ground truth; the closed loop feeds its belief instead).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from diagrams.station import (MakeStation, StationScenario, finish_recording, object_heights_cm,
                              object_poses_cm)
from planning.action_executor import ActionCommand, ActionExecutor, ExecutionStatus
from planning.motor_skills import ActionUnreachable, MotorSkills, ObjectBelief
from relaff_drake.actions import Action
from relaff_drake.errors import UserError
from relaff_drake.scene import Scene

Pose = tuple[float, float, float]  # (x_cm, y_cm, yaw_deg), table frame
# A generous bound on one action's simulated time; the executor normally ends it much earlier.
MAX_ACTION_TIME_S = 12.0
SETTLE_TIME_S = 0.1


@dataclass
class ActionOutcome:
    """What one simulated action did.

    Attributes:
        action: the action run.
        before, after: {object id: (x_cm, y_cm, yaw_deg)}, table frame, at the start and the end.
        status: the executor's final ExecutionStatus (phase "done"; ``stopped_by_force`` tells a
            force-trigger stop; ``notes`` e.g. a stroke cut short by the arm's reach).
        sim_time_s: simulated time of the action; wall_time_s: wall time of the simulation alone;
        build_time_s: building the diagram and planning nothing yet.
        heights_cm: each object's centre height after the action (a toppled box shows here).
    """

    action: Action
    before: dict[str, Pose]
    after: dict[str, Pose]
    status: ExecutionStatus
    sim_time_s: float
    wall_time_s: float
    build_time_s: float
    heights_cm: dict[str, float] = field(default_factory=dict)

    def displacement(self, object_id: str) -> tuple[float, float]:
        """(displX, displY) of one object in cm."""
        b, a = self.before[object_id], self.after[object_id]
        return (a[0] - b[0], a[1] - b[1])

    def to_dict(self) -> dict:
        def poses(d):
            return {k: {"x": round(v[0], 2), "y": round(v[1], 2), "yaw_deg": round(v[2], 2)} for k, v in d.items()}

        return {"action": str(self.action), "before": poses(self.before), "after": poses(self.after)}


_SKILLS: MotorSkills | None = None


def motor_skills(seed: int | None = None) -> MotorSkills:
    """One MotorSkills (robot-only IK plant) per process: building it costs ~0.2 s.

    Args:
        seed: when given, reseed the IK's random restarts (do it once per run or action, e.g. with
            ``StationScenario.seed``, so that a run does not depend on what the process did before).
    """
    global _SKILLS
    if _SKILLS is None:
        _SKILLS = MotorSkills()
    if seed is not None:
        _SKILLS.ik.rng = np.random.default_rng(seed)
    return _SKILLS


def belief_from_truth(scene: Scene, object_id: str) -> ObjectBelief:
    o = scene.object(object_id)
    return ObjectBelief(o.x, o.y, o.yaw_deg, o.size_cm)


def check_reachable(scene: Scene, action: Action) -> None:
    """Refuse an action outside the arm's action space (planning/reachability.py), before simulating.

    Raises:
        ActionUnreachable (a UserError) naming object, arm and action.
    """
    from planning.reachability import reachable

    o = scene.object(action.obj)
    ok = reachable(action.arm, action.kind, o.x, o.y, distance_cm=action.distance_cm,
                   size_cm=o.size_cm[:2], yaw_deg=o.yaw_deg)
    if not bool(ok):
        raise ActionUnreachable(
            f"{action}: object {action.obj!r} at ({o.x:g}, {o.y:g}) cm is outside the {action.arm} "
            f"arm's action space for {action.kind} {action.distance_cm:g} cm (no IK solution for its "
            "start or end hand pose; see `relaff reach`)")


def build_action_diagram(scenario: StationScenario, meshcat=None, skills: MotorSkills | None = None):
    """Station + ActionExecutor, wired. Returns (diagram, station, executor)."""
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat))
    executor = builder.AddNamedSystem("executor", ActionExecutor(skills or motor_skills()))
    builder.Connect(station.GetOutputPort("robot.state"), executor.GetInputPort("robot_state"))
    builder.Connect(station.GetOutputPort("robot.hand_force"), executor.GetInputPort("hand_force"))
    builder.Connect(executor.GetOutputPort("desired_state"), station.GetInputPort("robot.desired_state"))
    builder.ExportInput(executor.GetInputPort("command"), "executor.command")
    builder.ExportOutput(executor.GetOutputPort("status"), "executor.status")
    diagram = builder.Build()
    diagram.set_name("act")
    return diagram, station, executor


def simulate_action(scene: Scene, action: Action, *, belief: ObjectBelief | None = None,
                    scenario: StationScenario | None = None, meshcat=None, record_html=None,
                    check_reach: bool = True, max_time_s: float = MAX_ACTION_TIME_S) -> ActionOutcome:
    """Simulate ``action`` on ``scene`` and return every object's pose before and after.

    Args:
        scene: a validated Scene (relaff_drake.scene); its poses are the start state.
        action: e.g. ``parse_action("push(o2,both,15)")``; its object must be in the scene.
        belief: the pose/size the robot acts on; default the object's true pose and size. The
            hand's way to it keeps off the other objects' true poses.
        scenario: station settings (time step, contact, seed); default StationScenario(scene).
            Its ``scene`` is replaced by ``scene``.
        meshcat: a Meshcat to draw into (None: no drawing); the run is recorded and published
            there, so its animation controls replay it.
        record_html: with ``meshcat``, also write a standalone replay (Meshcat.StaticHtml()) here.
        check_reach: refuse actions outside the arm's action space before simulating.
        max_time_s: simulated-time bound; an action still running then is an error.
    Returns:
        ActionOutcome with ``before``/``after`` {id: (x_cm, y_cm, yaw_deg)} in the table frame.
    Raises:
        UserError: unknown object; ActionUnreachable: outside the action space (nothing simulated).
    """
    from dataclasses import replace

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    if action.obj not in scene.ids:
        raise UserError(f"{scene.source}: action {action}: no object {action.obj!r} (objects: {', '.join(scene.ids)})")
    if check_reach:
        check_reachable(scene, action)
    scenario = replace(scenario, scene=scene) if scenario is not None else StationScenario(scene)
    t0 = time.perf_counter()
    skills = motor_skills(scenario.seed)  # IK restarts: the same run for the same seed
    diagram, station, executor = build_action_diagram(scenario, meshcat, skills)
    plant = station.GetSubsystemByName("plant")
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    command = ActionCommand(action, belief or belief_from_truth(scene, action.obj), 1,
                            tuple(belief_from_truth(scene, o) for o in scene.ids if o != action.obj))
    diagram.GetInputPort("executor.command").FixValue(root, command)
    status_port = diagram.GetOutputPort("executor.status")

    def monitor(context):
        st = status_port.Eval(context)
        if st.command_id == command.command_id and st.finished:
            return EventStatus.ReachedTermination(diagram, "action finished")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    plant_context = plant.GetMyContextFromRoot(root)
    before = object_poses_cm(plant, plant_context, scene.ids)
    simulator.Initialize()
    build_time = time.perf_counter() - t0
    if meshcat is not None:
        meshcat.StartRecording()
    t1 = time.perf_counter()
    simulator.AdvanceTo(max_time_s)
    status = status_port.Eval(root)
    if not (status.command_id == command.command_id and status.finished):
        raise RuntimeError(f"{action}: still running after {max_time_s} s of simulated time ({status.phase})")
    if status.phase == "unreachable":
        raise ActionUnreachable(status.notes[0] if status.notes else f"{action}: unreachable")
    simulator.clear_monitor()
    simulator.AdvanceTo(root.get_time() + SETTLE_TIME_S)  # let a sliding box come to rest
    wall = time.perf_counter() - t1
    if meshcat is not None:
        finish_recording(meshcat, record_html)
    after = object_poses_cm(plant, plant_context, scene.ids)
    heights = object_heights_cm(plant, plant_context, scene.ids)
    return ActionOutcome(action, before, after, status, root.get_time(), wall, build_time, heights)
