"""`relaff plan`: one planning step (Algorithm 1) on a scene: the Q table and the best action, without
simulating anything."""

from __future__ import annotations

import json

from relaff_drake.errors import UserError
from relaff_drake.evaluation.records import PLANNERS


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene file (JSON, docs/scene-format.md)")
    parser.add_argument("--goal", type=int, default=None,
                        help="goal 1-4 of the goal library (default: the scene's own 'goal')")
    parser.add_argument("--goal-file", default=None, metavar="FILE.dc",
                        help="your own goal: a DC file defining goal:t (near/left/inshelf are available)")
    parser.add_argument("--model", default=None, metavar="M.dc",
                        help="affordance program (default models/affordances/default.dc)")
    parser.add_argument("--episodes", type=int, default=None, help="N_e, episodes per first action (default 1000)")
    parser.add_argument("--horizon", type=int, default=None, help="d, actions per episode (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the planner's generator (default 0)")
    parser.add_argument("--planner", choices=PLANNERS, default=PLANNERS[0],
                        help="flat: the paper's Algorithm 1 (default); search: open-loop search over action sequences, "
                             "Q from each first action's best continuation (N_e does not apply)")
    parser.add_argument("--json", action="store_true",
                        help='print {"q": {...}, "q_stderr": {...}, "p_goal_by_action": {...}, "best": ..., '
                             '"p_goal": ..., "plan": [...], "seconds": ...} (null: not evaluated)')


def run(args) -> int:
    import time

    from planning.domain import build_domain
    from planning.goals import load_goal
    from planning.planner import DEFAULT_EPISODES, DEFAULT_HORIZON, plan, plan_with, q_table
    from relaff_drake.scene import load_scene

    episodes = DEFAULT_EPISODES if args.episodes is None else args.episodes
    horizon = DEFAULT_HORIZON if args.horizon is None else args.horizon
    if episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {episodes}")
    if horizon < 1:
        raise UserError(f"--horizon must be at least 1, got {horizon}")
    scene = load_scene(args.scene)
    number = args.goal
    if number is None and args.goal_file is None:
        if scene.goal is None:
            raise UserError(f"{args.scene}: the scene has no 'goal'; pass --goal 1..4 or --goal-file FILE.dc")
        number = scene.goal
    goal = load_goal(number, args.goal_file)
    t0 = time.perf_counter()
    domain = build_domain(scene, goal, args.model)
    built = time.perf_counter() - t0
    # the table shows p_goal for every first action (one more step); the JSON needs the best's only
    if args.planner == "flat":
        result = plan(domain, episodes=episodes, horizon=horizon, rng=args.seed, p_goal_all=not args.json)
    else:
        result = plan_with(args.planner, domain, episodes=episodes, horizon=horizon, rng=args.seed)
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    setting = f"N_e = {episodes}" if args.planner == "flat" else f"open-loop search, {result.episodes} samples a sequence"
    print(f"{args.scene}: {len(scene.objects)} objects, {goal.name}; {len(result.q)} applicable first actions; "
          f"{setting}, d = {horizon}, seed {args.seed}")
    if result.goal_holds:
        print("the goal already holds in this scene")
    print(q_table(result))
    if result.best is not None:
        print(f"best: {result.best}  Q = {result.q[result.best]:.3f}, goal within {horizon} actions "
              f"with p = {result.p_goal:.3f}")
        if result.plan:
            print(f"plan: {' -> '.join(result.plan)}")
    print(f"planned in {result.seconds:.3f} s (program assembled and compiled in {built:.3f} s)")
    return 0
