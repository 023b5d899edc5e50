"""Exploration speed: seconds per exploratory action with 1 and 2 worker processes, in one run.

    .venv/bin/python benchmarks/bench_exploration.py [--actions 20] [--seed 100]

Runs the same episodes (the same seed) with --workers 1 and --workers 2 into temporary files, checks
that the two files are identical, and prints wall time per action, the ratio, and the projected
time for the paper's 150 actions. A stage breakdown for one worker (perception before, simulation,
perception after) is timed on the first episodes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from relaff_drake.exploration import plan_episode, run_exploration


def stage_times(seed: int, n: int) -> dict[str, float]:
    """Mean seconds of each stage of one episode, in this process."""
    from diagrams.exploration import perceive_centres
    from diagrams.run_action import simulate_action
    from planning.motor_skills import ActionUnreachable

    out = {"perceive (before)": 0.0, "simulate": 0.0, "perceive (after)": 0.0}
    for i in range(n):
        ep = plan_episode(seed, i)
        t0 = time.perf_counter()
        perceive_centres(ep.scene)
        t1 = time.perf_counter()
        try:
            res = simulate_action(ep.scene, ep.action, check_reach=False)
        except ActionUnreachable:
            res = None
        t2 = time.perf_counter()
        if res is not None:
            perceive_centres(ep.scene.with_poses(res.after))
        t3 = time.perf_counter()
        out["perceive (before)"] += (t1 - t0) / n
        out["simulate"] += (t2 - t1) / n
        out["perceive (after)"] += (t3 - t2) / n
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=20)
    ap.add_argument("--seed", type=int, default=100)
    args = ap.parse_args(argv)
    from diagrams.exploration import simulate_episode
    from relaff_drake.commands.explore import load_reachable

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for workers in (1, 2):
            path = Path(tmp) / f"w{workers}.csv"
            t0 = time.perf_counter()
            run_exploration(args.actions, args.seed, path, workers=workers, progress=False,
                            simulate=simulate_episode, reachable=load_reachable())
            rows.append((workers, (time.perf_counter() - t0) / args.actions))
            files[workers] = path.read_text()
        same = files[1] == files[2]
    print(f"{args.actions} exploratory actions, seed {args.seed}; files identical for 1 and 2 workers: {same}")
    print(f"{'workers':>7} {'s/action':>9} {'x 1 worker':>10} {'150 actions (min)':>18}")
    for workers, per in rows:
        print(f"{workers:>7} {per:>9.2f} {rows[0][1] / per:>10.2f} {150 * per / 60:>18.1f}")
    stages = stage_times(args.seed, min(5, args.actions))
    print("stages (one process, mean of 5 episodes): " + ", ".join(f"{k} {v:.2f} s" for k, v in stages.items()))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
