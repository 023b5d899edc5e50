"""What the robot's hands touch while one action runs: the first contact of every pair of bodies.

    .venv/bin/python benchmarks/approach_contacts.py SCENE.json --action "push(o2,left,25)"
    .venv/bin/python benchmarks/approach_contacts.py --step eval/physics g3_n2_c09 1

(--step: the action of step 1 of episode g3_n2_c09 in that `relaff eval` folder, on the true
poses the step was decided on: its record's "truth" and "truth_yaw_deg". Records written before the
yaws were recorded, in session 11, replay step 0 only.)

`relaff act` says only that the hand's force trigger stopped the approach; this says on what. It
simulates the action as `relaff act` does (diagrams/run_action.py: the station and the
ActionExecutor, the object's true pose as the belief) and, at every simulator step where a hand
feels a force, lists each new pair of geometries in contact (hydroelastic or point contact) with
the time, where (table frame, cm) and the force, then the executor's final status and how far
each object moved once the boxes settled (as `relaff act` reports it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def recorded_step(folder: Path, episode: str, step: int):
    """The true scene and the action of ``step`` of ``episode`` in a relaff eval result folder."""
    from relaff_drake.actions import parse_action
    from relaff_drake.evaluation.records import read_records
    from relaff_drake.scene import parse_scene

    scenes = {s["name"]: s for s in json.loads((folder / "scenes.json").read_text())}
    found = [r for r in read_records(folder / "episodes.jsonl") if r["name"] == episode]
    if episode not in scenes or not found:
        raise SystemExit(f"{folder}: no episode {episode!r}")
    steps = found[-1]["steps"]
    if not 0 <= step < len(steps) or not steps[step].get("action"):
        raise SystemExit(f"{folder}: episode {episode} has no action at step {step} "
                         f"(its actions: {found[-1]['actions']})")
    rec = steps[step]
    yaws = rec.get("truth_yaw_deg")
    if yaws is None and step > 0:
        raise SystemExit(f"{folder}: episode {episode}'s record has no true yaws (written before they were "
                         f"recorded): only step 0, the scene as listed, replays as it stood")
    scene = dict(scenes[episode])
    objects = []
    for o in scene["objects"]:
        o = dict(o, x=rec["truth"][o["id"]][0], y=rec["truth"][o["id"]][1])
        if yaws is not None:
            o["yaw_deg"] = yaws[o["id"]]
        objects.append(o)
    scene["objects"] = objects
    scene.pop("goal", None)
    return parse_scene(scene, f"{folder}/episodes.jsonl: {episode} step {step}"), parse_action(rec["action"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", help="a scene file (JSON, docs/scene-format.md)")
    ap.add_argument("--action", help='e.g. "push(o2,left,25)"')
    ap.add_argument("--step", nargs=3, metavar=("FOLDER", "EPISODE", "STEP"),
                    help="instead of a scene and an action: a step of a relaff eval run, as it stood")
    ap.add_argument("--max-time", type=float, default=8.0, help="simulated seconds at most (default 8)")
    args = ap.parse_args(argv)

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    import diagrams.run_action as run_action
    from diagrams.station import StationScenario, object_poses_cm
    from relaff_drake.actions import parse_action
    from relaff_drake.frames import world_to_table_point
    from relaff_drake.scene import load_scene

    if args.step:
        if args.scene or args.action:
            ap.error("give either SCENE and --action or --step")
        scene, action = recorded_step(Path(args.step[0]), args.step[1], int(args.step[2]))
        print(f"{args.step[1]} step {args.step[2]}: {action}\n")
    elif args.scene and args.action:
        scene, action = load_scene(args.scene), parse_action(args.action)
    else:
        ap.error("give SCENE and --action, or --step")
    scenario = StationScenario(scene)
    diagram, station, _executor = run_action.build_action_diagram(scenario, None,
                                                                  run_action.motor_skills(scenario.seed))
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    others = tuple(run_action.belief_from_truth(scene, o) for o in scene.ids if o != action.obj)
    command = run_action.ActionCommand(action, run_action.belief_from_truth(scene, action.obj), 1, others)
    diagram.GetInputPort("executor.command").FixValue(root, command)
    hand_force = station.GetOutputPort("robot.hand_force")
    status = diagram.GetOutputPort("executor.status")
    seen: set = set()
    print("| t (s) | contact | where (table x, y, z cm) | force (N) | hand force left, right (N) |")
    print("|---|---|---|---|---|")

    def report(context, pair, point_W, force_N, hands):
        if pair in seen:
            return
        seen.add(pair)
        x, y, z = world_to_table_point(point_W)
        print(f"| {context.get_time():.3f} | {pair[0]} / {pair[1]} | ({x:.1f}, {y:.1f}, {z:.1f}) | {force_N:.1f} "
              f"| {hands[0]:.1f}, {hands[1]:.1f} |")

    def monitor(context):
        hands = hand_force.Eval(station.GetMyContextFromRoot(context))
        if max(hands) > 0.0:
            results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(context))
            for i in range(results.num_hydroelastic_contacts()):
                info = results.hydroelastic_contact_info(i)
                surface = info.contact_surface()
                report(context, (inspector.GetName(surface.id_M()), inspector.GetName(surface.id_N())),
                       surface.centroid(), float(np.linalg.norm(info.F_Ac_W().translational())), hands)
            for i in range(results.num_point_pair_contacts()):
                info = results.point_pair_contact_info(i)
                pair = (plant.get_body(info.bodyA_index()).name(), plant.get_body(info.bodyB_index()).name())
                report(context, pair, info.contact_point(), float(np.linalg.norm(info.contact_force())), hands)
        if status.Eval(context).finished:
            return EventStatus.ReachedTermination(diagram, "action finished")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    plant_context = plant.GetMyContextFromRoot(root)
    before = object_poses_cm(plant, plant_context, scene.ids)
    simulator.Initialize()
    simulator.AdvanceTo(args.max_time)
    print(f"\n{status.Eval(root)}")
    # What the action did, as `relaff act` reports it: the boxes left to settle after the retreat.
    simulator.clear_monitor()
    simulator.AdvanceTo(root.get_time() + run_action.SETTLE_TIME_S)
    after = object_poses_cm(plant, plant_context, scene.ids)
    print("\n| object | moved x, y (cm) | yaw before -> after (deg) |\n|---|---|---|")
    for oid in scene.ids:
        (xb, yb, wb), (xa, ya, wa) = before[oid], after[oid]
        print(f"| {oid} | {xa - xb:+.2f}, {ya - yb:+.2f} | {wb:.1f} -> {wa:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
