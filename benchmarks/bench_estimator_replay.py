"""How far the state estimator's beliefs lie from the truth, replayed on an evaluation run's records.

    .venv/bin/python benchmarks/bench_estimator_replay.py eval/physics [--occluded-factors 3,1.5,1]

Offline, no physics, no perception: for every episode of the folder (episodes.jsonl, scenes.json)
it runs the AffordanceStateEstimator's particle filter (relaff_drake/estimator.py, the default
model) on the recorded snapshots (each seen object's perceived centre and sigma) and actions, seeded
by the episode's seed, and compares each belief mean after an action with the recorded true centre.
An observation flagged only ``occluded`` has its sigma rescaled from the run's factor
(``--run-factor``, perception/pipeline.py's OCCLUDED_SIGMA_FACTOR when the run was made) to each
factor asked for, so the table shows what the perception's calibration does to the beliefs. Prints a
table: belief error median, p90, p99 and how many beliefs were more than 1 and 2 cm off, over all
objects and over the occluded ones.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from planning.goals import load_goal
from planning.planner_system import WorldModel
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.observation import ObservedObject
from relaff_drake.scene import load_scene_list


def snapshot(step: dict, models: dict, occluded_scale: float) -> list[ObservedObject]:
    out = []
    for o in step["belief"]["objects"]:
        if not o["seen"]:
            out.append(ObservedObject(o["id"], None, None, None))
            continue
        sigma = o["seen_sigma"]
        if tuple(o["seen_flags"]) == ("occluded",):
            sigma *= occluded_scale
        m = models[o["id"]]
        out.append(ObservedObject(o["id"], CATALOGUE[m].shape, o["seen_x"], o["seen_y"], 0.0, sigma_cm=sigma, model=m))
    return out


def replay(folder: Path, scale: float) -> tuple[list[float], list[float]]:
    scenes = load_scene_list(folder / "scenes.json")
    worlds: dict = {}
    errors, occluded = [], []
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        e = json.loads(line)
        scene = scenes[e["scene_index"]]
        models = {o.id: o.model for o in scene.objects}
        world = worlds.setdefault(scene.goal, WorldModel(load_goal(scene.goal)))
        first = snapshot(e["steps"][0], models, scale)
        _domain, pf = world.get(WorldModel.believed_scene(first))
        rng = np.random.default_rng(e["seed"])
        belief = pf.initialize(first, rng)
        for before, after in zip(e["steps"], e["steps"][1:]):
            belief = pf.update(belief, before["action"], snapshot(after, models, scale), rng)
            for o in after["belief"]["objects"]:
                err = math.dist(belief.objects[o["id"]].mean, after["truth"][o["id"]][:2])
                errors.append(err)
                if tuple(o["seen_flags"]) == ("occluded",):
                    occluded.append(err)
    return errors, occluded


def row(name: str, errs: list[float]) -> str:
    a = np.array(errs)
    return (f"| {name} | {len(a)} | {np.median(a):.3f} | {np.percentile(a, 90):.3f} | {np.percentile(a, 99):.3f} "
            f"| {int((a > 1).sum())} | {int((a > 2).sum())} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="a `relaff eval` result folder (episodes.jsonl, scenes.json)")
    ap.add_argument("--occluded-factors", default="3,1.5,1", help="occluded sigma factors to replay")
    ap.add_argument("--run-factor", type=float, default=3.0, help="the factor the run's perception used")
    args = ap.parse_args(argv)
    print(f"{args.folder}: belief error after each action, cm (all objects, then those seen `occluded`)\n")
    print("| occluded sigma factor | beliefs | median | p90 | p99 | > 1 cm | > 2 cm |")
    print("|---|---|---|---|---|---|---|")
    for f in (float(v) for v in args.occluded_factors.split(",")):
        errs, occ = replay(args.folder, f / args.run_factor)
        print(row(f"{f:g}: all", errs))
        print(row(f"{f:g}: occluded", occ))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
