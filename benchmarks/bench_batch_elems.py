"""The flat planner's step time for several values of the engine's BATCH_ELEMS, alternated in one process.

    .venv/bin/python benchmarks/bench_batch_elems.py 32768 131072 [--repeats 4]

BATCH_ELEMS (relaff_drake/dc/vectorized.py) is the largest (k, n) batch a plan run executes as
batched ops; above it a run executes the plan's unbatched ops. For each value, in turn and
`--repeats` times, a fresh domain of each anchor scene of bench_planner.py (2, 3, 6 objects with 8,
12, 16 first actions; goal 4) is timed by bench_planner.time_scene: the best CPU ms of 8 planning
steps (N_e = 1000, d = 4) after a first one. Prints the times per value and anchor, one column per
alternation. A value that moves runs between the batched and the unbatched ops changes the
planner's results slightly (measured in session 7: docs/benchmarks.md): compare the episodes before
adopting one.
"""

from __future__ import annotations

import argparse

import relaff_drake.dc.vectorized as vectorized
from bench_planner import anchor_scene, time_scene

ANCHORS = ((2, 8), (3, 12), (6, 16))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("values", type=int, nargs="+", help="BATCH_ELEMS values to compare")
    ap.add_argument("--repeats", type=int, default=4, help="alternations of all values")
    args = ap.parse_args(argv)
    scenes = {n: anchor_scene(n, k) for n, k in ANCHORS}
    original = vectorized.BATCH_ELEMS
    times: dict = {}
    try:
        for _ in range(args.repeats):
            for value in args.values:
                vectorized.BATCH_ELEMS = value  # read when a plan is compiled: each domain is fresh
                for n, scene in scenes.items():
                    best = time_scene(scene, goal=4, repeats=8, episodes=1000, horizon=4)["cpu_best_ms"]
                    times.setdefault((value, n), []).append(best)
    finally:
        vectorized.BATCH_ELEMS = original
    print("| BATCH_ELEMS | objects | CPU best ms, per alternation |")
    print("|---|---|---|")
    for (value, n), ts in times.items():
        print(f"| {value} | {n} | " + " / ".join(f"{t:.1f}" for t in ts) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
