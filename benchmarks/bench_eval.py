"""What the evaluation harness itself costs: scene-list generation, the runner's overhead per
episode on each backend (in-process, process pool, Dask LocalCluster), and the reports.

    .venv/bin/python benchmarks/bench_eval.py [--episodes 120] [--workers 2]

The episodes here are stand-ins (no Drake): one returns at once, one burns 20 ms of CPU, so the
table shows what the harness adds to a real closed-loop episode. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from relaff_drake.evaluation.resultdir import write_results
from relaff_drake.evaluation.runner import RunConfig, run_episodes
from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes


def instant(scene, goal, options):
    rng = np.random.default_rng(options.seed)
    return {"success": bool(rng.random() < 0.7), "actions": ["tap(o1,right,10)"], "motor_ok": True,
            "perception_ok": True, "plan_seconds": [0.0]}


def cpu_20ms(scene, goal, options):
    end = time.process_time() + 0.02
    while time.process_time() < end:
        pass
    return instant(scene, goal, options)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=120)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    t = time.perf_counter()
    made = generate_scenes(GenerationSpec(seed=0, configs=10))
    gen_s = time.perf_counter() - t
    scenes = [s for s, _ in made][: args.episodes]
    while len(scenes) < args.episodes:
        scenes += scenes[: args.episodes - len(scenes)]

    rows = [("scene list, 4 goals x (2,3,6) objects x 10", "-", f"{gen_s:.2f}", "-", "-")]
    baseline = {}
    for fn in (instant, cpu_20ms):
        for label, kw in (("in-process", {"workers": 1}),
                          (f"process pool x{args.workers}", {"workers": args.workers}),
                          (f"Dask LocalCluster x{args.workers}", {"workers": args.workers, "backend": "dask"})):
            with tempfile.TemporaryDirectory() as d:
                t = time.perf_counter()
                recs = run_episodes(scenes, fn, Path(d), config=RunConfig(seed=1), progress=False, **kw)
                wall = time.perf_counter() - t
                t = time.perf_counter()
                write_results(Path(d), recs)
                rep = time.perf_counter() - t
            work = 0.02 * len(scenes) if fn is cpu_20ms else 0.0
            if label == "in-process":
                baseline[fn.__name__] = recs
            same = "yes" if [r["success"] for r in recs] == [r["success"] for r in baseline[fn.__name__]] else "NO"
            rows.append((f"{len(scenes)} episodes `{fn.__name__}`, {label}", same, f"{wall:.2f}",
                         f"{1000 * (wall - work / (kw['workers'])) / len(scenes):.1f}", f"{rep:.2f}"))
    print("| what | same results | wall s | harness ms/episode (incl. start-up) | results+table+figure s |")
    print("|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
