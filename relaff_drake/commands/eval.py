"""`relaff eval`: run the closed loop on every scene of a list; results.json, Table 8, Figure 13."""

from __future__ import annotations

import sys
from pathlib import Path

from relaff_drake.errors import UserError
from relaff_drake.evaluation.records import PLANNERS


def add_arguments(parser) -> None:
    parser.add_argument("--scenes", required=True, help="scene list (JSON array of scenes, each with a goal)")
    parser.add_argument("--world", choices=("physics", "model"), default="physics",
                        help="physics: the Drake simulation; model: sample from the learned program "
                             "(the paper's perfect world)")
    parser.add_argument("--perception", choices=("stereo", "truth"), default=None,
                        help="stereo cameras, or the true poses (ablation); default: stereo in physics, "
                             "truth in the model world (which has no cameras)")
    parser.add_argument("--model", default=None, metavar="M.dc",
                        help="the affordance program to plan with (default: the loop's, models/affordances/default.dc)")
    parser.add_argument("--max-actions", type=int, default=4, help="action budget per episode (default 4)")
    parser.add_argument("--seed", type=int, default=0, help="run seed; each episode's seed derives from it "
                                                           "and the scene index")
    parser.add_argument("--planner", choices=PLANNERS, default=PLANNERS[0],
                        help="flat: the paper's Algorithm 1 (default); search: open-loop search over action sequences")
    parser.add_argument("--faults", default=None,
                        help="perception-noise=SIGMA_CM,friction=±R,missed-detection=P,action-noise=SIGMA_CM")
    parser.add_argument("--timeout", type=float, default=900.0,
                        help="seconds an episode may take before it is recorded as timed out (default 900); "
                             "an episode stuck in native code, which the timeout cannot interrupt, is recorded as "
                             "timed out 60 s after it and its worker killed (a Dask worker: restarted by its nanny)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="episodes in parallel (default: the number of cores; 1 runs in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://HOST:8786")
    parser.add_argument("--backend", choices=("process", "dask"), default="process",
                        help="process pool (default) or a Dask LocalCluster of --workers workers")
    parser.add_argument("--resume", action="store_true", help="go on with the run in --out, skipping finished episodes")
    parser.add_argument("--retry-errors", action="store_true",
                        help="with --resume: run again the episodes that raised or timed out (their records "
                             "move to episodes.retried.jsonl)")
    parser.add_argument("--episode-fn", default=None, metavar="MODULE:FUNCTION",
                        help="evaluate another loop: FUNCTION(scene, goal, options) -> episode record")
    parser.add_argument("--perfect-world", default=None, metavar="DIR",
                        help="a model-world result folder for the Table 8 'Perfect world' row")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="result folder")


def _command(args) -> list[str]:
    """The command line equivalent to this run, every setting spelled out (kept in run.json)."""
    cmd = ["relaff", "eval", "--scenes", args.scenes, "--world", args.world, "--perception", args.perception,
           "--max-actions", str(args.max_actions), "--seed", str(args.seed), "--timeout", f"{args.timeout:g}",
           "--planner", args.planner]
    if args.model:
        cmd += ["--model", args.model]
    if args.faults:
        cmd += ["--faults", args.faults]
    if args.scheduler:
        cmd += ["--scheduler", args.scheduler]
    else:
        cmd += ["--backend", args.backend] + (["--workers", str(args.workers)] if args.workers else [])
    if args.episode_fn:
        cmd += ["--episode-fn", args.episode_fn]
    if args.perfect_world:
        cmd += ["--perfect-world", args.perfect_world]
    if args.resume:
        cmd.append("--resume")
    if args.retry_errors:
        cmd.append("--retry-errors")
    return cmd + ["--out", args.out]


def run(args) -> int:
    from relaff_drake.evaluation.faults import parse_faults
    from relaff_drake.evaluation.loops import check_faults, resolve_episode_fn
    from relaff_drake.evaluation.resultdir import load_result_dir, write_results
    from relaff_drake.evaluation.runner import EPISODES_FILE, RunConfig, run_episodes
    from relaff_drake.evaluation.tables import table8
    from relaff_drake.scene import load_scene_list

    if args.perception is None:
        args.perception = "truth" if args.world == "model" else "stereo"
    if args.world == "model" and args.perception != "truth":
        raise UserError("--world model samples the program's own outcomes and sees the true state, with no "
                        "cameras: --perception stereo is for --world physics")
    faults = parse_faults(args.faults)
    config = RunConfig(seed=args.seed, max_actions=args.max_actions, world=args.world,
                       perception=args.perception, faults=faults, timeout_s=args.timeout, planner=args.planner,
                       model=str(Path(args.model).resolve()) if args.model else None, episode_fn=args.episode_fn)
    if args.model and not Path(args.model).is_file():
        raise UserError(f"--model {args.model}: no such file")
    scenes = load_scene_list(args.scenes)
    for i, s in enumerate(scenes):
        if s.goal is None:
            raise UserError(f"{args.scenes}[{i}]: scene has no 'goal'; every scene of an evaluation needs one (1-4)")
    perfect = None
    if args.perfect_world:
        perfect = load_result_dir(args.perfect_world)
        if perfect.world != "model":
            raise UserError(f"--perfect-world {args.perfect_world}: that folder is a {perfect.world}-world run, "
                            "not a model-world one")
    episode_fn = resolve_episode_fn(args.world, args.episode_fn)
    check_faults(episode_fn, faults)
    out = Path(args.out)
    try:
        records = run_episodes(scenes, episode_fn, out, config=config, workers=args.workers,
                               backend=args.backend, scheduler=args.scheduler, resume=args.resume,
                               retry_errors=args.retry_errors,
                               progress=not args.no_progress, command=_command(args))
    except KeyboardInterrupt:
        print(f"relaff eval: interrupted; finished episodes are kept in {out / EPISODES_FILE}: "
              "run the same command with --resume to go on", file=sys.stderr)
        raise
    summary = write_results(out, records, perfect.summary if perfect else None)
    print(table8(summary, perfect.summary if perfect else None))
    print(f"wrote {out}/results.json, table8.md, figure13.png")
    return 0
