"""relaff act SCENE.json --action "tap(o1,right,10)": simulate one action, print every object's pose
before and after (table frame, cm, degrees)."""

from __future__ import annotations

import json
import sys


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene file (JSON, docs/scene-format.md)")
    parser.add_argument("--action", required=True, help='the action, e.g. "tap(o1,right,10)" or "push(o2,both,15)"')
    parser.add_argument("--json", action="store_true", help="print {action, before, after} as JSON")
    parser.add_argument("--meshcat", action="store_true",
                        help="show the run in Meshcat (prints the URL) and keep serving until Ctrl-C")
    parser.add_argument("--record", metavar="RUN.html",
                        help="write a standalone Meshcat replay of the run (opens offline)")


def _table(outcome) -> str:
    lines = [f"{outcome.action}: {outcome.status.phase}"
             + (f", stopped by the force trigger during the {outcome.status.stopped_by_force}"
                if outcome.status.stopped_by_force else "")]
    lines += [f"  note: {n}" for n in outcome.status.notes]
    lines.append(f"{'object':<10} {'x before':>9} {'y before':>9} {'yaw before':>10}   "
                 f"{'x after':>8} {'y after':>8} {'yaw after':>9}   {'dx':>6} {'dy':>6}")
    for oid, b in outcome.before.items():
        a = outcome.after[oid]
        lines.append(f"{oid:<10} {b[0]:9.2f} {b[1]:9.2f} {b[2]:10.1f}   {a[0]:8.2f} {a[1]:8.2f} {a[2]:9.1f}   "
                     f"{a[0] - b[0]:6.2f} {a[1] - b[1]:6.2f}")
    lines.append(f"(table frame: cm, degrees; {outcome.sim_time_s:.2f} s simulated in {outcome.wall_time_s:.2f} s)")
    return "\n".join(lines)


def run(args) -> int:
    from relaff_drake.actions import parse_action
    from relaff_drake.commands._meshcat import open_meshcat, serve_until_interrupted
    from relaff_drake.commands._output import prepare_output
    from relaff_drake.errors import UserError
    from relaff_drake.scene import load_scene

    scene = load_scene(args.scene)  # SceneError (a UserError) names the object and the reason
    action = parse_action(args.action)
    if action.obj not in scene.ids:
        raise UserError(f"{args.scene}: action {action}: no object {action.obj!r} (objects: {', '.join(scene.ids)})")

    from diagrams.run_action import check_reachable, simulate_action

    check_reachable(scene, action)  # refuse before building anything
    if args.record:
        prepare_output(args.record, "--record")
    meshcat = open_meshcat(args.meshcat, args.record)
    if meshcat is not None:
        # Look at the table from above the robot's right shoulder (world: m).
        meshcat.SetCameraPose(camera_in_world=[0.7, -0.4, 0.8], target_in_world=[0.0, 0.35, 0.0])
    outcome = simulate_action(scene, action, meshcat=meshcat, record_html=args.record, check_reach=False)
    if args.json:
        print(json.dumps(outcome.to_dict(), indent=2))
    else:
        print(_table(outcome))
    if args.record:
        print(f"wrote {args.record}", file=sys.stderr)
    if args.meshcat:
        serve_until_interrupted()
    return 0
