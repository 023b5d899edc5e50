"""The closed loop: perceive, update the belief, plan, act, until the goal holds or the budget is spent.

    station (plant + scene graph + eyes) --> StereoPerception ------> AffordanceStateEstimator --> AffordancePlanner
         ^            (or TruePerception with --perception truth)      (belief)                     | command
         |                                                                                          v
         +------------------------------- desired_state --------------------------------- ActionExecutor

Every system is named (``station``, ``stereo_perception`` / ``true_perception``, ``perception_faults``,
``affordance_state_estimator``, ``affordance_planner``, ``action_executor``, and with Meshcat
``belief_visualizer``: a pin in each object's colour at its believed centre). The estimator and the
planner never read the simulator's state: only perception does (through the cameras, or the true
poses for the ``truth`` ablation), and only this module's harness reads ground truth, to report.

    from diagrams.closed_loop import LoopOptions, run_loop
    result = run_loop(load_scene("scene.json"), load_goal(1), LoopOptions(perception="truth"))
    result.success, result.actions, result.steps

``run_episode(scene, goal, options)`` is the evaluation harness's entry point (`relaff eval
--world physics`): it returns relaff_drake/evaluation/records.py's record.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults
from relaff_drake.evaluation.records import PERCEPTIONS, PLANNERS
from relaff_drake.observation import ObservedObject
from relaff_drake.scene import Scene

# What exploration observed (relaff explore), for the motor-skill criterion when it exists.
DEFAULT_EXPLORATION = Path(__file__).resolve().parents[1] / "data" / "exploration.csv"
# The truth ablation reports exact poses with this sigma: the filter needs some spread.
TRUTH_SIGMA_CM = 0.3
# Simulated time allowed per action (the executor normally ends one in 3-5 s) and for the start.
TIME_PER_ACTION_S = 14.0
START_TIME_S = 1.0
# Where Meshcat's camera looks from and at (world frame, m): across the table towards the robot.
CAMERA_W = (0.75, 1.25, 0.75)
CAMERA_TARGET_W = (0.0, 0.25, 0.1)
# Tells the episode's friction-fault generator apart from its other streams of the same seed.
FRICTION_STREAM = 7001
# The belief is drawn as a pin topped by a ball this big this far above the table at each believed centre.
BELIEF_BALL_M = 0.012
BELIEF_BALL_HEIGHT_CM = 16.0


@dataclass(frozen=True)
class LoopOptions:
    """How to run the loop.

    Attributes:
        perception: "stereo" (the eyes) or "truth" (the true poses, for ablations).
        max_actions: the action budget (the paper: 4).
        episodes, horizon: the planner's N_e and d.
        planner: "flat" (Algorithm 1, the default) or "search" (planning/sequence_search.py).
        particles: the belief's particle count.
        seed: every random number of the run (planner, filter, faults) derives from it.
        model: the affordance program (default models/affordances/default.dc).
        perception_noise_cm, missed_detection: perception faults (relaff_drake/evaluation/faults.py).
        friction_factors: physics fault: {object id: factor} on each object's friction with the
            table (StationScenario.friction_factors); None: normal friction.
        action_noise_cm: physics fault: sigma (cm) of the executor's stroke start/end perturbation.
        exploration: the exploration CSV whose true effects define motor-skill success (default
            data/exploration.csv when it exists, else the estimator's model-prediction check).
    """

    perception: str = "stereo"
    max_actions: int = 4
    episodes: int = 1000
    horizon: int = 4
    planner: str = PLANNERS[0]
    particles: int = 1000
    seed: int = 0
    model: str | None = None
    perception_noise_cm: float = 0.0
    missed_detection: float = 0.0
    friction_factors: dict[str, float] | None = None
    action_noise_cm: float = 0.0
    exploration: str | None = None

    def __post_init__(self):
        if self.perception not in PERCEPTIONS:
            raise UserError(f"--perception must be one of {', '.join(PERCEPTIONS)}, got {self.perception!r}")
        if self.max_actions < 0:
            raise UserError(f"--max-actions must be >= 0, got {self.max_actions}")


@dataclass
class LoopResult:
    """What a closed-loop run did (table frame, cm).

    Attributes:
        success: the goal holds in the true final state.
        reason: why the loop stopped: "goal" (the belief says the goal holds), "budget",
            "no applicable action", "objects not seen" (perception never saw some object, so no
            belief could start; nothing was done).
        actions: the commanded actions in order; steps: the planner's decisions (LoopStep.to_dict()
            plus, per step, the true poses at its snapshot under "truth").
        initial, final: true poses {id: (x, y, yaw_deg)}; sim_seconds, wall_seconds.
        motor_ok_steps: per action, the paper's motor-skill success (see ``motor_criterion``);
        perception_ok_steps: per snapshot, every seen object's centre and size within 2 cm.
        motor_criterion: "exploration envelope" (true effects inside what exploration saw) or
            "model prediction" (the estimator's p-value check, when there is no exploration data).
        record_path: the replay written, if any.
    """

    success: bool
    reason: str | None
    actions: list[str]
    steps: list[dict]
    initial: dict
    final: dict
    motor_ok_steps: list[bool]
    perception_ok_steps: list[bool]
    plan_seconds: list[float]
    sim_seconds: float
    wall_seconds: float
    notes: list[str] = field(default_factory=list)
    record_path: str | None = None
    motor_criterion: str = "model prediction"

    def to_json(self) -> dict:
        def poses(d):
            return {k: {"x": round(v[0], 2), "y": round(v[1], 2), "yaw_deg": round(v[2], 1)} for k, v in d.items()}

        return {"success": self.success, "actions": self.actions, "steps": self.steps, "reason": self.reason,
                "initial": poses(self.initial), "final": poses(self.final),
                "motor_ok_steps": self.motor_ok_steps, "perception_ok_steps": self.perception_ok_steps,
                "plan_seconds": [round(s, 4) for s in self.plan_seconds],
                "sim_seconds": round(self.sim_seconds, 3), "wall_seconds": round(self.wall_seconds, 2),
                "motor_criterion": self.motor_criterion, "notes": self.notes, "record": self.record_path}


# ---- perception stand-ins ---------------------------------------------------------------------------
def _make_true_perception(plant, scene: Scene):
    """TruePerception: the objects' true poses as ObservedObjects (the ``--perception truth`` ablation)."""
    from pydrake.common.value import AbstractValue, Value
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import LeafSystem

    from diagrams.station import table_pose_cm
    from perception.pipeline import expected_size_cm

    bodies = {o.id: plant.GetBodyByName("body", plant.GetModelInstanceByName(o.id)).index() for o in scene.objects}
    sizes = {o.id: expected_size_cm(o.model) for o in scene.objects}

    class TruePerception(LeafSystem):
        def __init__(self):
            super().__init__()
            self.set_name("true_perception")
            self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
            self.DeclareAbstractOutputPort("observed_objects", lambda: Value[object]([]), self._calc)

        def _calc(self, context, output):
            poses = self._poses.Eval(context)
            out = []
            for o in scene.objects:
                x, y, yaw = table_pose_cm(poses[int(bodies[o.id])])
                yaw = (yaw + 90.0) % 180.0 - 90.0  # a box's yaw is defined modulo 180 degrees
                out.append(ObservedObject(o.id, o.shape, x, y, yaw, sizes[o.id],
                                          sigma_cm=TRUTH_SIGMA_CM, model=o.model))
            output.set_value(out)

    return TruePerception()


def _make_perception_faults(faults: Faults, seed: int):
    """PerceptionFaults: perception made worse (evaluation faults), through the Faults methods, so a
    fault means here what it means in the model world (planning/model_world.py): an object is left
    out with probability P (`Faults.detected`), and a detected object's centre and size each get
    N(0, SIGMA^2) noise (`Faults.perturb_observation`; the paper's perceptual criterion judges both).
    The noise of a snapshot is drawn from a generator seeded by the run seed and the snapshot's time,
    so the output is a function of the context (cache-safe) and a run is reproducible."""
    from pydrake.common.value import Value
    from pydrake.systems.framework import LeafSystem

    class PerceptionFaults(LeafSystem):
        def __init__(self):
            super().__init__()
            self.set_name("perception_faults")
            self._in = self.DeclareAbstractInputPort("observed_objects", Value[object]([]))
            self.DeclareAbstractOutputPort("observed_objects", lambda: Value[object]([]), self._calc)

        def _calc(self, context, output):
            rng = np.random.default_rng([seed, int(round(context.get_time() * 1000))])
            out = []
            for o in self._in.Eval(context):
                if not o.detected:
                    out.append(o)
                elif not faults.detected(rng):
                    out.append(ObservedObject.missing(o.id))
                else:
                    # A size perception could not measure stays unmeasured (its draw is still made,
                    # so the other objects' noise does not depend on it).
                    centre, size = faults.perturb_observation((o.x, o.y), 0.0 if o.size_cm is None else o.size_cm,
                                                              rng)
                    out.append(ObservedObject(o.id, o.shape, float(centre[0]), float(centre[1]), o.yaw_deg,
                                              None if o.size_cm is None else float(size), o.landmarks, o.flags,
                                              float(np.hypot(o.sigma_cm, faults.perception_noise_cm)), o.model))
            output.set_value(out)

    return PerceptionFaults()


def _make_belief_visualizer(meshcat, colours: dict, period_s: float = 0.1):
    """BeliefVisualizer: a pin with a ball in each object's colour standing where the robot believes
    the object's centre is (Meshcat path /belief/<id>), live and in the recording. It only draws."""
    from pydrake.common.value import Value
    from pydrake.geometry import Cylinder, Rgba, Sphere
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import LeafSystem

    from relaff_drake.frames import table_to_world_point

    class BeliefVisualizer(LeafSystem):
        def __init__(self):
            super().__init__()
            self.set_name("belief_visualizer")
            self._belief = self.DeclareAbstractInputPort("belief", Value[object](None))
            top = BELIEF_BALL_HEIGHT_CM / 100.0
            for oid, rgb in colours.items():
                # A pin from the table up to a ball: the frame /belief/<id> sits on the table.
                meshcat.SetObject(f"/belief/{oid}/ball", Sphere(BELIEF_BALL_M), Rgba(*rgb, 0.8))
                meshcat.SetTransform(f"/belief/{oid}/ball", RigidTransform([0.0, 0.0, top]))
                meshcat.SetObject(f"/belief/{oid}/pin", Cylinder(0.002, top), Rgba(*rgb, 0.8))
                meshcat.SetTransform(f"/belief/{oid}/pin", RigidTransform([0.0, 0.0, top / 2]))
                meshcat.SetProperty(f"/belief/{oid}", "visible", False)
            self.DeclarePeriodicPublishEvent(period_s, 0.0, self._publish)
            self.DeclareForcedPublishEvent(self._publish)  # the last belief, drawn when the loop ends

        def _publish(self, context):
            belief = self._belief.Eval(context)
            if belief is None:
                return
            t = context.get_time()
            for oid, est in belief.objects.items():
                p = table_to_world_point(est.mean[0], est.mean[1], 0.0)
                meshcat.SetTransform(f"/belief/{oid}", RigidTransform(p), time_in_recording=t)
                meshcat.SetProperty(f"/belief/{oid}", "visible", True, time_in_recording=t)

    return BeliefVisualizer()


# ---- the diagram ------------------------------------------------------------------------------------
@dataclass
class ClosedLoop:
    """The built diagram and its named parts."""

    diagram: object
    station: object
    perception: object
    estimator: object
    planner: object
    executor: object
    world: object  # planning.planner_system.WorldModel


def build_closed_loop(scene: Scene, goal, options: LoopOptions, meshcat=None) -> ClosedLoop:
    """The perceive-plan-act diagram for ``scene`` (its poses are the true start state).

    Args:
        scene: the world as it really is (the station is built from it; the robot's systems get only
            the object ids and colours).
        goal: a planning.goals.Goal.
        options: LoopOptions.
        meshcat: a Meshcat to draw the station into, or None.
    """
    from pydrake.systems.framework import DiagramBuilder

    from diagrams.cameras import add_stereo_perception
    from diagrams.estimator_system import AffordanceStateEstimator
    from diagrams.run_action import motor_skills
    from diagrams.station import MakeStation, StationScenario
    from planning.action_executor import ActionExecutor
    from planning.planner_system import AffordancePlanner, WorldModel

    stereo = options.perception == "stereo"
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", MakeStation(StationScenario(scene, seed=options.seed, cameras=stereo,
                                               friction_factors=options.friction_factors), meshcat))
    colours = {o.id: o.color for o in scene.objects}
    if stereo:
        perception = add_stereo_perception(builder, station, colours)
    else:
        perception = builder.AddSystem(_make_true_perception(station.GetSubsystemByName("plant"), scene))
        builder.Connect(station.GetOutputPort("plant.body_poses"), perception.get_input_port())
    observed = perception.GetOutputPort("observed_objects")
    if options.perception_noise_cm or options.missed_detection:
        faults = builder.AddSystem(_make_perception_faults(
            Faults(perception_noise_cm=options.perception_noise_cm, missed_detection=options.missed_detection),
            options.seed))
        builder.Connect(observed, faults.get_input_port())
        observed = faults.get_output_port()

    world = WorldModel(goal, options.model, options.particles)
    estimator = builder.AddSystem(AffordanceStateEstimator(world, colours, seed=options.seed + 1))
    planner = builder.AddSystem(AffordancePlanner(world, options.max_actions, options.episodes, options.horizon,
                                                  seed=options.seed + 2, planner=options.planner))
    # the IK's random restarts are reseeded for each loop, as for each `relaff act` action: the
    # MotorSkills are one per process, and without it an episode depended on the episodes before it
    executor = builder.AddSystem(ActionExecutor(motor_skills(options.seed), action_noise_cm=options.action_noise_cm,
                                                seed=options.seed))

    builder.Connect(observed, estimator.GetInputPort("observed_objects"))
    builder.Connect(executor.GetOutputPort("status"), estimator.GetInputPort("executor_status"))
    builder.Connect(planner.GetOutputPort("command"), estimator.GetInputPort("command"))
    builder.Connect(estimator.GetOutputPort("belief"), planner.GetInputPort("belief"))
    builder.Connect(executor.GetOutputPort("status"), planner.GetInputPort("executor_status"))
    builder.Connect(planner.GetOutputPort("command"), executor.GetInputPort("command"))
    builder.Connect(station.GetOutputPort("robot.state"), executor.GetInputPort("robot_state"))
    builder.Connect(station.GetOutputPort("robot.hand_force"), executor.GetInputPort("hand_force"))
    builder.Connect(executor.GetOutputPort("desired_state"), station.GetInputPort("robot.desired_state"))
    if meshcat is not None:
        shown = builder.AddSystem(_make_belief_visualizer(meshcat, colours))
        builder.Connect(estimator.GetOutputPort("belief"), shown.get_input_port())
    builder.ExportOutput(planner.GetOutputPort("report"), "planner.report")
    builder.ExportOutput(planner.GetOutputPort("done"), "planner.done")
    builder.ExportOutput(estimator.GetOutputPort("belief"), "estimator.belief")
    diagram = builder.Build()
    diagram.set_name("closed_loop")
    return ClosedLoop(diagram, station, perception, estimator, planner, executor, world)


# ---- running it ----------------------------------------------------------------------------------------
def true_goal_holds(goal, scene: Scene, poses: dict) -> bool:
    """The harness's verdict: does the goal hold in the true state ``poses``?

    Goals 1-4 use the evaluation's own statement of them (relaff_drake/evaluation/goals.py); a user's
    goal file is evaluated by the DC program on the true coordinates and true shapes.
    """
    from relaff_drake.evaluation.goals import goal_holds

    truth = scene.with_poses(poses)
    number = _goal_number(goal)
    if number is not None:
        return goal_holds(number, truth)
    return _dc_goal_on_truth(goal, truth)


def _goal_number(goal):
    from planning.goals import GOALS_DIR

    try:
        if goal.path.resolve().parent == GOALS_DIR.resolve() and goal.path.stem.startswith("goal"):
            return int(goal.path.stem[4:])
    except ValueError:
        return None
    return None


def _dc_goal_on_truth(goal, truth: Scene) -> bool:
    from relaff_drake.dc import Program, VectorEngine

    program = Program()
    program.clauses.extend(goal.program.clauses)
    program.add_scene(truth)
    eng = VectorEngine(program)
    rng = np.random.default_rng(0)
    ok, _ = eng.holds(eng.prior(1, rng), "goal:t", rng)
    return bool(ok[0])


def run_loop(scene: Scene, goal, options: LoopOptions = LoopOptions(), *, meshcat=None,
             record_html: str | None = None, on_step=None) -> LoopResult:
    """Run the closed loop on ``scene`` until the planner stops.

    Args:
        scene: the true start state.
        goal: a planning.goals.Goal (checked against the perceived objects' shapes).
        options: LoopOptions.
        meshcat: draw into this Meshcat (live); with ``record_html`` the run is recorded and saved
            as a standalone replay (Meshcat.StaticHtml()).
        record_html: where to write the replay (a Meshcat is made if none is given).
        on_step: called with each step's dict as soon as the planner has decided it (for printing).
    Returns:
        LoopResult.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from diagrams.estimator_system import ObjectsNotSeen
    from diagrams.station import finish_recording, object_poses_cm, object_tilts_deg

    if record_html is not None and meshcat is None:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    t_wall = time.perf_counter()
    loop = build_closed_loop(scene, goal, options, meshcat)
    diagram = loop.diagram
    plant = loop.station.GetSubsystemByName("plant")
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(root)
    belief_port = diagram.GetOutputPort("estimator.belief")
    report_port = diagram.GetOutputPort("planner.report")
    done_port = diagram.GetOutputPort("planner.done")
    initial = object_poses_cm(plant, plant_context, scene.ids)

    snapshots: list[dict] = []  # the truth at each belief update and that belief (harness only)
    seen_steps = [0]

    def monitor(context):
        belief = belief_port.Eval(context)
        if belief is not None and len(snapshots) <= belief.update_id:
            snapshots.append({"truth": object_poses_cm(plant, plant_context, scene.ids),
                              "tilt": object_tilts_deg(plant, plant_context, scene.ids), "belief": belief})
        report = report_port.Eval(context)
        while seen_steps[0] < len(report.steps):
            if on_step is not None:
                on_step(_step_dict(report.steps[seen_steps[0]], snapshots))
            seen_steps[0] += 1
        if done_port.Eval(context)[0] > 0.5:
            return EventStatus.ReachedTermination(diagram, "loop finished")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    if meshcat is not None:
        meshcat.SetCameraPose(np.array(CAMERA_W), np.array(CAMERA_TARGET_W))
        meshcat.StartRecording()
    t_end = START_TIME_S + TIME_PER_ACTION_S * (options.max_actions + 1)
    try:
        simulator.AdvanceTo(t_end)
    except ObjectsNotSeen as e:
        # nothing to plan on, nothing done: the loop ends here, as it does without applicable actions
        if meshcat is not None:
            finish_recording(meshcat, record_html)
        final = object_poses_cm(plant, plant_context, scene.ids)
        return LoopResult(true_goal_holds(goal, scene, final), "objects not seen", [], [], initial, final,
                          [], [False], [], root.get_time(), time.perf_counter() - t_wall, [str(e)], record_html)
    if meshcat is not None:
        diagram.ForcedPublish(root)  # the final poses and belief, also into the recording
        finish_recording(meshcat, record_html)
    report = report_port.Eval(root)
    if not report.finished:
        raise RuntimeError(f"the closed loop did not finish within {t_end:.0f} s of simulated time "
                           f"({len(report.actions)} actions commanded)")
    final = object_poses_cm(plant, plant_context, scene.ids)
    steps = [_step_dict(s, snapshots) for s in report.steps]
    notes = [n for snap in snapshots for n in snap["belief"].notes]
    envelope = _envelope(options.exploration, notes)
    perception_ok = [_perception_ok(scene, snap["belief"], snap["truth"]) for snap in snapshots]
    motor_ok = [_motor_ok(scene, before, after, envelope) for before, after in zip(snapshots, snapshots[1:])]
    return LoopResult(true_goal_holds(goal, scene, final), report.reason, report.actions, steps, initial, final,
                      motor_ok, perception_ok, [s.plan_seconds for s in report.steps if s.plan_seconds is not None],
                      root.get_time(), time.perf_counter() - t_wall, notes, record_html,
                      "exploration envelope" if envelope is not None else "model prediction")


def _step_dict(step, snapshots) -> dict:
    """A step as JSON, with the true poses at the snapshot it was decided on (one decision per
    snapshot: step i was decided on snapshot i): centres under "truth", yaws under "truth_yaw_deg"
    (so that a step can be replayed as it stood: benchmarks/approach_contacts.py --step), and how
    far each box leans from upright under "truth_tilt_deg" (a toppled box: the station's scenes
    and the model's program know only upright ones)."""
    d = step.to_dict()
    if step.index < len(snapshots):
        truth = snapshots[step.index]["truth"]
        d["truth"] = {k: [round(v[0], 2), round(v[1], 2)] for k, v in truth.items()}
        d["truth_yaw_deg"] = {k: round(v[2], 1) for k, v in truth.items()}
        d["truth_tilt_deg"] = {k: round(v, 1) for k, v in snapshots[step.index]["tilt"].items()}
    return d


def _perception_ok(scene: Scene, belief, truth: dict) -> bool:
    """The paper's perceptual skill on one snapshot (relaff_drake/evaluation/criteria.py): every seen
    object's centre and size within 2 cm of the truth (size: perception's expected paper size of the
    true model; an object whose size could not be measured is judged on its centre)."""
    from perception.pipeline import expected_size_cm
    from relaff_drake.evaluation.criteria import perception_ok

    observed, true = {}, {}
    for o in scene.objects:
        true[o.id] = ((truth[o.id][0], truth[o.id][1]), (expected_size_cm(o.model),))
        est = belief.objects.get(o.id)
        if est is not None and est.seen:
            obs = est.last_observation
            size = obs.size_cm if obs.size_cm is not None else true[o.id][1][0]
            observed[o.id] = ((obs.x, obs.y), (size,))
    return perception_ok(observed, true)


def _motor_ok(scene: Scene, before: dict, after: dict, envelope) -> bool:
    """The paper's motor skill for the action between two snapshots: its true effect is one
    exploration saw (criteria.EffectEnvelope), or, without exploration data, the estimator's verdict
    that the observed effect is one the model predicts. An action the arm could not start fails."""
    from relaff_drake.actions import parse_action

    belief = after["belief"]
    if belief.action is None:
        return False
    if envelope is None:
        return bool(belief.effect_predicted)
    action = parse_action(belief.action)
    b, a = before["truth"], after["truth"]
    disp = {oid: (a[oid][0] - b[oid][0], a[oid][1] - b[oid][1]) for oid in scene.ids}
    turn = (a[action.obj][2] - b[action.obj][2] + 180.0) % 360.0 - 180.0
    if action.arm == "left" and (action.kind, "left", float(action.distance_cm), scene.object(action.obj).shape) \
            not in envelope.main:
        # Exploration uses the right arm (and both); the robot is mirror-symmetric, so a left-arm
        # effect was "seen" when its mirror image through x = 0 was seen for the right arm.
        action = dataclasses.replace(action, arm="right")
        disp = {oid: (-dx, dy) for oid, (dx, dy) in disp.items()}
        turn = -turn
    others = [(scene.object(oid).shape, disp[oid]) for oid in scene.ids if oid != action.obj]
    return envelope.effect_observed(action, scene.object(action.obj).shape, disp[action.obj], others, turn)


@functools.lru_cache(maxsize=4)
def _envelope_of(path: str, mtime: float):
    from relaff_drake.evaluation.criteria import EffectEnvelope

    return EffectEnvelope.from_csv(path)


def _envelope(path, notes: list):
    """The exploration effects to judge motor skills by (None: judge by the model's prediction)."""
    if path is None:
        try:
            return _envelope_of(str(DEFAULT_EXPLORATION), DEFAULT_EXPLORATION.stat().st_mtime)
        except FileNotFoundError:
            return None
        except (UserError, ValueError) as e:  # e.g. an exploration run still writing its first rows
            notes.append(f"motor skills judged by the model's prediction: {DEFAULT_EXPLORATION} is unusable ({e})")
            return None
    path = Path(path)
    if not path.is_file():
        raise UserError(f"exploration data {path}: no such file (the motor-skill criterion reads it)")
    return _envelope_of(str(path), path.stat().st_mtime)


def run_episode(scene: Scene, goal: int, options) -> dict:
    """The evaluation harness's physics loop (relaff_drake/evaluation/loops.py).

    Args:
        scene: the start state; goal: 1-4; options: relaff_drake.evaluation.records.EpisodeOptions.
    Returns:
        The episode record (records.py): success, actions, motor_ok, perception_ok, plan_seconds,
        motor_ok_steps, perception_ok_steps, steps, reason.
    """
    from planning.goals import load_goal

    faults = options.faults
    # The episode's friction draw has its own stream of the episode seed (the executor's action
    # noise and the perception faults have theirs).
    friction = (faults.friction_factors(scene.ids, np.random.default_rng([options.seed, FRICTION_STREAM]))
                if faults.friction_range else None)
    loop_options = LoopOptions(perception=options.perception, max_actions=options.max_actions, seed=options.seed,
                               model=getattr(options, "model", None),
                               planner=getattr(options, "planner", PLANNERS[0]),
                               perception_noise_cm=faults.perception_noise_cm,
                               missed_detection=faults.missed_detection,
                               friction_factors=friction, action_noise_cm=faults.action_noise_cm)
    r = run_loop(scene, load_goal(goal), loop_options)
    record = {"success": r.success, "actions": r.actions, "motor_ok": all(r.motor_ok_steps),
              "perception_ok": all(r.perception_ok_steps), "plan_seconds": r.plan_seconds,
              "motor_ok_steps": r.motor_ok_steps, "perception_ok_steps": r.perception_ok_steps,
              "steps": r.steps, "stop_reason": r.reason, "motor_criterion": r.motor_criterion,
              "sim_seconds": round(r.sim_seconds, 3)}
    if friction is not None:
        record["friction_factors"] = {k: round(v, 4) for k, v in friction.items()}
    return record


# Every fault of relaff_drake/evaluation/faults.py applies here (relaff_drake/evaluation/loops.py).
run_episode.supported_faults = {"perception_noise_cm", "missed_detection", "friction_range", "action_noise_cm"}
