"""Closed-loop success in the model world for several values of the search planner's miss penalty.

    .venv/bin/python benchmarks/bench_miss_penalty.py --names g2_n6_c01,g2_n6_c08 --seeds 20 --penalties 0 20

Every named scene of the list (all of them without --names) is run as a `relaff eval --world model
--planner search` episode (planning/model_world.run_episode) on seeds seed0 .. seed0 + seeds - 1,
once per penalty (planning/sequence_search.MISS_PENALTY: what a sequence that misses the goal costs
beyond -(d + 1)). The same seeds for every penalty: the world's first draws are common, so the
columns differ by the planner's choices and not by the scenes. Prints successes per scene and
penalty, the totals and the mean number of actions.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time

import numpy as np

import planning.sequence_search as sequence_search
from planning import model_world
from relaff_drake.evaluation.records import EpisodeOptions
from relaff_drake.scene import load_scene_list

_PLAN_OPEN_LOOP = sequence_search.plan_open_loop


def episode(job: tuple[str, int, int, float]) -> tuple[int, float, bool, int]:
    scenes_path, index, seed, penalty = job
    # planning.planner.plan_with looks plan_open_loop up in its module at each call
    sequence_search.plan_open_loop = functools.partial(_PLAN_OPEN_LOOP, miss_penalty=penalty)
    scene = load_scene_list(scenes_path)[index]
    r = model_world.run_episode(scene, scene.goal, EpisodeOptions(seed=seed, world="model", perception="truth",
                                                                  planner="search"))
    return index, penalty, bool(r["success"]), len(r["actions"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="eval/paper.json")
    ap.add_argument("--names", help="comma-separated scene names (default: every scene of the list)")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=2000)
    ap.add_argument("--penalties", type=float, nargs="+", default=[0.0, sequence_search.MISS_PENALTY])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    scenes = load_scene_list(args.scenes)
    names = args.names.split(",") if args.names else [s.name for s in scenes]
    index = {s.name: i for i, s in enumerate(scenes)}
    unknown = [n for n in names if n not in index]
    if unknown:
        ap.error(f"{args.scenes} has no scene named {', '.join(unknown)}")
    jobs = [(args.scenes, index[n], args.seed0 + k, p) for p in args.penalties for n in names
            for k in range(args.seeds)]
    t0 = time.monotonic()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        out = pool.map(episode, jobs, chunksize=1)
    won = {(i, p): 0 for i in index.values() for p in args.penalties}
    acts = {p: [] for p in args.penalties}
    for i, p, ok, n in out:
        won[i, p] += ok
        acts[p].append(n)
    print(f"{len(names)} scenes x {args.seeds} seeds ({args.seed0}..), model world, search planner; "
          f"{time.monotonic() - t0:.0f} s\n")
    print("| scene | " + " | ".join(f"penalty {p:g}" for p in args.penalties) + " |")
    print("|---|" + "---|" * len(args.penalties))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{won[index[n], p]}/{args.seeds}" for p in args.penalties) + " |")
    total = len(names) * args.seeds
    print("| **all** | " + " | ".join(f"**{sum(won[index[n], p] for n in names)}/{total}**"
                                    for p in args.penalties) + " |")
    print("| mean actions | " + " | ".join(f"{np.mean(acts[p]):.2f}" for p in args.penalties) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
