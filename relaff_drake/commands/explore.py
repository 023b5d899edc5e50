"""`relaff explore --actions 150 [--seed S] [--workers K] [--resume] [--out data/exploration.csv]`:
behavioural exploration (the paper's section 4.1), one CSV row per exploratory action."""

from __future__ import annotations

import importlib
import time

from relaff_drake.errors import UserError

DEFAULT_OUT = "data/exploration.csv"

# --simulator NAME -> "module:function" (Episode -> Outcome). Resolved here, in the CLI's wiring, so
# the core (relaff_drake/exploration.py) never imports the Drake layers; a module-level function,
# so spawned workers unpickle it by name and import only what it needs.
SIMULATORS = {
    "drake": "diagrams.exploration:simulate_episode",
    "kinematic": "relaff_drake.exploration:kinematic_episode",
}


def add_arguments(parser) -> None:
    parser.add_argument("--actions", type=int, default=150, help="exploratory actions in the run (default 150)")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed: same seed, same file (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"the CSV (default {DEFAULT_OUT})")
    parser.add_argument("--simulator", default="drake", choices=tuple(SIMULATORS),
                        help="drake: the physics station with stereo perception (default); kinematic: "
                             "a geometric stand-in for dry runs, no physics")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def load_simulator(name: str):
    """The simulator function of ``--simulator name``.

    Raises:
        UserError: an unknown name, or a simulator whose modules cannot be imported.
    """
    if name not in SIMULATORS:
        raise UserError(f"unknown simulator {name!r}; known: {', '.join(SIMULATORS)}")
    module, func = SIMULATORS[name].split(":")
    try:
        return getattr(importlib.import_module(module), func)
    except ImportError as e:
        raise UserError(f"simulator {name!r} is not available: {e}") from None


def load_reachable():
    """The IK action spaces as planning.reachability.reachable, or None where they are not built."""
    try:
        from planning.reachability import load_maps, reachable  # noqa: PLC0415

        load_maps()
    except (ImportError, RuntimeError, KeyError, OSError, ValueError):
        return None  # not installed, the maps not built (MapsMissing), or a map file being rebuilt
    return reachable


def run(args) -> int:
    from relaff_drake.exploration import EpisodeFailed, run_exploration

    t0 = time.perf_counter()
    simulate = load_simulator(args.simulator)
    # The kinematic stand-in has no action spaces, so its runs never depend on the maps.
    reachable = None if args.simulator == "kinematic" else load_reachable()
    try:
        rows = run_exploration(args.actions, args.seed, args.out, workers=args.workers, resume=args.resume,
                               simulate=simulate, reachable=reachable, progress=not args.no_progress)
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
