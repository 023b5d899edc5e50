"""Closed-loop success in the model world for several settings of the search planner.

    .venv/bin/python benchmarks/bench_search_variants.py --names g2_n6_c01,g2_n6_c08 --seeds 20 \
        --variants miss_penalty=0 miss_penalty=20 miss_penalty=20,samples=16

Every named scene of the list (all of them without --names) is run as a `relaff eval --world model
--planner search` episode (planning/model_world.run_episode) on seeds seed0 .. seed0 + seeds - 1,
once per variant: keyword arguments of planning/sequence_search.plan_open_loop (miss_penalty: what
a sequence that misses the goal costs beyond -(d + 1); samples, rerank, rerank_samples), and
candidates=K,outcomes=M for a planner measured here and not kept (`replanned`: the search's K best
first actions, each valued by M sampled outcomes with the search planned again from each). The same
seeds for every variant, so the columns differ by the planner's settings and not by the scenes.
Prints successes per scene and variant, the totals, the mean number of actions and the planning
seconds an episode (the variant a worker runs first also pays for compiling each scene's domain).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import multiprocessing
import time

import numpy as np

import planning.sequence_search as sequence_search
from planning import model_world
from relaff_drake.evaluation.records import EpisodeOptions
from relaff_drake.scene import load_scene_list

_PLAN_OPEN_LOOP = sequence_search.plan_open_loop


KNOBS = {"miss_penalty": float, "samples": int, "rerank": int, "rerank_samples": int,
         "candidates": int, "outcomes": int}


def replanned(domain, start=None, *, horizon: int = 4, candidates: int = 3, outcomes: int = 8, rng=0,
              first_actions=None, **search):
    """The search's ``candidates`` best first actions, each valued as the closed loop plays it: its
    outcome sampled ``outcomes`` times, and from each outcome the open-loop search planned again
    with one action less (Q = the mean of -1 + that plan's Q; -(d + 1) - miss penalty where the
    action is not applicable). Measured in session 9 and not kept (docs/benchmarks.md)."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    base = _PLAN_OPEN_LOOP(domain, start, horizon=horizon, rng=rng, first_actions=first_actions, **search)
    if horizon < 2 or base.best is None or base.goal_holds:
        return base
    miss = -(horizon + 1 + search.get("miss_penalty", sequence_search.MISS_PENALTY))
    ranked = sorted(base.p_goal_by_action, key=lambda a: (-base.q[a], -base.p_goal_by_action[a]))[:candidates]
    ps0 = sequence_search.start_particles(domain, start, rng)
    eng = domain.engine
    q, p = {}, {}
    for a in ranked:
        col = domain.actions.index(a)
        ps = sequence_search._draw(ps0, outcomes, rng)
        _names, app = eng.applicable(ps, domain.applicable_pattern, rng, actions=domain.action_terms)
        moved = eng.step(ps, domain.action_index[np.full(outcomes, col)], rng)
        reached, _ = eng.holds(moved, domain.goal_query, rng)
        values, probabilities = [], []
        for j in range(outcomes):
            again = None
            if app[j, col] and not reached[j]:
                again = _PLAN_OPEN_LOOP(domain, moved.take(np.array([j])), horizon=horizon - 1, rng=rng, **search)
            if not app[j, col] or (again is not None and again.best is None):
                values.append(miss), probabilities.append(0.0)
            elif again is None:
                values.append(-1.0), probabilities.append(1.0)
            else:
                values.append(-1.0 + again.q[again.best]), probabilities.append(again.p_goal)
        q[a], p[a] = float(np.mean(values)), float(np.mean(probabilities))
    best = max(ranked, key=lambda a: (q[a], p[a]))
    return dataclasses.replace(base, q={**base.q, **q}, best=best, p_goal=p[best],
                               p_goal_by_action={**base.p_goal_by_action, **p})


def variant(text: str) -> dict:
    """'miss_penalty=20,samples=16' -> {"miss_penalty": 20.0, "samples": 16}"""
    out = {}
    for item in filter(None, text.split(",")):
        key, _, value = item.partition("=")
        if key not in KNOBS or not value:
            raise argparse.ArgumentTypeError(f"{item!r}: expected KEY=VALUE with KEY one of {', '.join(KNOBS)}")
        out[key] = KNOBS[key](value)
    return out


@functools.lru_cache(maxsize=1)
def _scenes(path: str):
    return load_scene_list(path)  # once per worker, not once per episode


def episode(job: tuple[str, int, int, int, dict]) -> tuple[int, int, bool, int, float]:
    scenes_path, index, seed, v, settings = job
    # planning.planner.plan_with looks plan_open_loop up in its module at each call
    planner = replanned if "candidates" in settings or "outcomes" in settings else _PLAN_OPEN_LOOP
    sequence_search.plan_open_loop = functools.partial(planner, **settings)
    scene = _scenes(scenes_path)[index]
    r = model_world.run_episode(scene, scene.goal, EpisodeOptions(seed=seed, world="model", perception="truth",
                                                                  planner="search"))
    return index, v, bool(r["success"]), len(r["actions"]), sum(r["plan_seconds"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="eval/paper.json")
    ap.add_argument("--names", help="comma-separated scene names (default: every scene of the list)")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=2000)
    ap.add_argument("--variants", type=variant, nargs="+", default=[{"miss_penalty": 0.0}, {}],
                    help="plan_open_loop settings, e.g. miss_penalty=0 or samples=16,rerank=64 "
                         "('' : the defaults)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    scenes = load_scene_list(args.scenes)
    names = args.names.split(",") if args.names else [s.name for s in scenes]
    index = {s.name: i for i, s in enumerate(scenes)}
    unknown = [n for n in names if n not in index]
    if unknown:
        ap.error(f"{args.scenes} has no scene named {', '.join(unknown)}")
    jobs = [(args.scenes, index[n], args.seed0 + k, v, settings) for v, settings in enumerate(args.variants)
            for n in names for k in range(args.seeds)]
    t0 = time.monotonic()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        out = pool.map(episode, jobs, chunksize=1)
    variants = range(len(args.variants))
    won = {(i, v): 0 for i in index.values() for v in variants}
    acts, secs = {v: [] for v in variants}, {v: [] for v in variants}
    for i, v, ok, n, s in out:
        won[i, v] += ok
        acts[v].append(n)
        secs[v].append(s)
    print(f"{len(names)} scenes x {args.seeds} seeds ({args.seed0}..), model world, search planner; "
          f"{time.monotonic() - t0:.0f} s\n")
    heads = [",".join(f"{k}={x:g}" for k, x in settings.items()) or "defaults" for settings in args.variants]
    print("| scene | " + " | ".join(heads) + " |")
    print("|---|" + "---|" * len(heads))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{won[index[n], v]}/{args.seeds}" for v in variants) + " |")
    total = len(names) * args.seeds
    print("| **all** | " + " | ".join(f"**{sum(won[index[n], v] for n in names)}/{total}**" for v in variants) + " |")
    print("| mean actions | " + " | ".join(f"{np.mean(acts[v]):.2f}" for v in variants) + " |")
    print("| planning s an episode | " + " | ".join(f"{np.mean(secs[v]):.2f}" for v in variants) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
