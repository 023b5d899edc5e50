"""`relaff run SCENE.json --goal G`: the closed loop in physics -- perceive, update the belief, plan,
act -- until the goal holds (in the robot's belief) or the action budget is spent. Each step prints
what the robot perceives and believes and the action it chose with its Q; the end says whether the
goal really holds (the simulator's truth, for the user)."""

from __future__ import annotations

import json
import sys

from relaff_drake.errors import UserError
from relaff_drake.evaluation.records import PLANNERS


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene file (JSON, docs/scene-format.md): the true start state")
    goal = parser.add_mutually_exclusive_group()
    goal.add_argument("--goal", type=int, help="a goal of the library, 1-4 (default: the scene's own \"goal\")")
    goal.add_argument("--goal-file", metavar="FILE.dc", help="your own goal: a DC file defining goal:t")
    parser.add_argument("--model", metavar="M.dc",
                        help="the affordance program (default models/affordances/default.dc)")
    parser.add_argument("--perception", choices=("stereo", "truth"), default="stereo",
                        help="stereo: the robot's eyes (default); truth: the true poses (an ablation)")
    parser.add_argument("--max-actions", type=int, default=4, help="the action budget (default 4, as in the paper)")
    parser.add_argument("--episodes", type=int, default=1000, help="planner episodes per first action (default 1000)")
    parser.add_argument("--horizon", type=int, default=4, help="planner horizon d (default 4)")
    parser.add_argument("--planner", choices=PLANNERS, default=PLANNERS[0],
                        help="flat: the paper's Algorithm 1 (default); search: open-loop search over action sequences")
    parser.add_argument("--particles", type=int, default=1000, help="particles of the belief (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    parser.add_argument("--meshcat", action="store_true",
                        help="show the run live in Meshcat (prints the URL) and keep serving until Ctrl-C")
    parser.add_argument("--record", metavar="FILE.html", help="write a standalone Meshcat replay (opens offline)")
    parser.add_argument("--json", action="store_true",
                        help='print {"success": bool, "actions": [...], "steps": [...], ...} at the end')


def resolve_goal(args, scene):
    """The goal from --goal / --goal-file or the scene's own, checked against the scene's shapes."""
    from planning.goals import check_goal, load_goal

    if args.goal is None and args.goal_file is None:
        if scene.goal is None:
            raise UserError(f"{args.scene}: give a goal: --goal 1..4 or --goal-file FILE.dc (the scene names none)")
        args.goal = scene.goal
    goal = load_goal(args.goal, args.goal_file)
    check_goal(goal, scene)
    return goal


def format_step(step: dict) -> str:
    """One step as a person reads it: the belief (and what was seen) and the decision."""
    b = step["belief"]
    head = f"step {step['index']}"
    if b["action"] is not None:
        effect = {True: "an effect the model predicts", False: "an effect the model did NOT predict",
                  None: "-"}[b["effect_predicted"]]
        head += f" (after {b['action']}: {effect})"
    lines = [head, f"  {'object':<8} {'seen at x':>9} {'y':>7} {'sigma':>5}   {'believed x':>10} {'y':>7} {'sd':>5}"]
    for o in b["objects"]:
        sd = max(o["std_x"], o["std_y"])
        if o["seen"]:
            seen = f"{o['seen_x']:9.2f} {o['seen_y']:7.2f} {o['seen_sigma']:5.2f}"
        else:
            seen = f"{'not seen':>23}"
        flags = f"   ({', '.join(o['seen_flags'])})" if o.get("seen_flags") else ""
        lines.append(f"  {o['id']:<8} {seen}   {o['x']:10.2f} {o['y']:7.2f} {sd:5.2f}{flags}")
    for note in b["notes"]:
        lines.append(f"  note: {note}")
    lines.append(f"  goal holds in {100 * step['goal_belief']:.0f}% of the belief")
    if step["action"] is not None:
        lines.append(f"  -> {step['action']}   Q = {step['q']:.2f}, P(goal within the horizon) = {step['p_goal']:.2f}, "
                     f"{len(step['q_table'])} applicable actions, planned in {step['plan_seconds'] * 1000:.0f} ms")
    return "\n".join(lines)


def format_end(result) -> str:
    why = {"goal": "the robot believes the goal holds",
           "budget": f"the action budget is spent ({len(result.actions)} actions)",
           "no applicable action": "no applicable action: no arm can act on any object (out of reach or occluded)",
           "objects not seen": "objects not seen: " + "; ".join(result.notes)}
    lines = [f"stopped: {why.get(result.reason, result.reason)}",
             f"goal {'REACHED' if result.success else 'NOT reached'} (true final state); actions: "
             f"{', '.join(result.actions) or 'none'}; {result.sim_seconds:.1f} s simulated in {result.wall_seconds:.1f} s"]
    return "\n".join(lines)


def run(args) -> int:
    from relaff_drake.scene import load_scene

    scene = load_scene(args.scene)
    goal = resolve_goal(args, scene)
    for name, minimum in (("max_actions", 0), ("episodes", 1), ("horizon", 1), ("particles", 2)):
        if getattr(args, name) < minimum:
            raise UserError(f"--{name.replace('_', '-')} must be at least {minimum}, got {getattr(args, name)}")

    from diagrams.closed_loop import LoopOptions, run_loop
    from planning.domain import model_path
    from relaff_drake.commands._meshcat import open_meshcat, serve_until_interrupted
    from relaff_drake.commands._output import prepare_output

    model_path(args.model)  # a missing model is one clear line before anything is built
    if args.record:
        prepare_output(args.record, "--record")  # the replay is written after the whole loop
    options = LoopOptions(perception=args.perception, max_actions=args.max_actions, episodes=args.episodes,
                          horizon=args.horizon, particles=args.particles, seed=args.seed, model=args.model,
                          planner=args.planner)
    meshcat = open_meshcat(args.meshcat, args.record)
    out = sys.stderr if args.json else sys.stdout
    result = run_loop(scene, goal, options, meshcat=meshcat, record_html=args.record,
                      on_step=lambda step: print(format_step(step), file=out, flush=True))
    print(format_end(result), file=out)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    if args.record:
        print(f"wrote {args.record} (a standalone replay: open it in a browser)", file=sys.stderr)
    if args.meshcat:
        serve_until_interrupted()
    return 0
