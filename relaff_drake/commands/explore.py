"""`relaff explore --actions 150 [--seed S] [--workers K] [--resume] [--out data/exploration.csv]`:
behavioural exploration (the paper's section 4.1), one CSV row per exploratory action."""

from __future__ import annotations

import time

from relaff_drake.errors import UserError

DEFAULT_OUT = "data/exploration.csv"


def add_arguments(parser) -> None:
    parser.add_argument("--actions", type=int, default=150, help="exploratory actions in the run (default 150)")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed: same seed, same file (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"the CSV (default {DEFAULT_OUT})")
    parser.add_argument("--simulator", default="drake", choices=("drake", "kinematic"),
                        help="drake: the physics station with stereo perception (default); kinematic: "
                             "a geometric stand-in for dry runs, no physics")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from relaff_drake.exploration import EpisodeFailed, run_exploration

    t0 = time.perf_counter()
    try:
        rows = run_exploration(args.actions, args.seed, args.out, workers=args.workers, resume=args.resume,
                               simulator=args.simulator, progress=not args.no_progress)
    except KeyboardInterrupt:
        raise UserError(f"interrupted; the finished rows are in {args.out}: continue with the same "
                        f"command and --resume") from None
    except EpisodeFailed as e:
        raise UserError(f"{e}; the finished rows are in {args.out} (--resume continues)") from None
    executed = sum(r.in_action_space for r in rows)
    seen = sum(r.observed() is not None for r in rows)
    print(f"{len(rows)} exploratory actions in {args.out} ({executed} in the action space, {seen} fully "
          f"perceived); {time.perf_counter() - t0:.1f} s")
    return 0
