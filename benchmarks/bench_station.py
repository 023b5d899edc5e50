"""Benchmark of the simulated world (issue 2): one action's wall time and real-time factor with 2 and
6 objects, its parts (build, IK plan, simulation), and the IK solve time.

    .venv/bin/python benchmarks/bench_station.py [--repeats 3]

Prints a table (median of the repeats). Goal: one action <= 2 s of wall time with 6 objects.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from diagrams.run_action import motor_skills, simulate_action
from planning.motor_skills import CONTACT_HEIGHT_M, ObjectBelief
from relaff_drake.actions import parse_action
from relaff_drake.scene import parse_scene

TWO = [("o1", "sprism_a", 0, 40), ("o2", "bprism_a", 22, 35)]
SIX = TWO + [("o3", "sprism_b", -20, 30), ("o4", "bprism_b", 25, 55), ("o5", "lbar", -15, 60),
             ("o6", "sprism_a", 10, 25)]
ACTIONS = ("tap(o1,right,10)", "push(o1,left,15)", "push(o1,both,15)")


def scene(objs):
    return parse_scene({"objects": [dict(zip(("id", "model", "x", "y"), o)) for o in objs]})


def bench_actions(repeats: int) -> list[tuple]:
    rows = []
    motor_skills()  # the robot-only IK plant is built once per process; not part of an action
    for label, objs in (("2 objects", TWO), ("6 objects", SIX)):
        sc = scene(objs)
        for text in ACTIONS:
            runs = []
            for _ in range(repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                out = simulate_action(sc, parse_action(text))
                total, cpu = time.perf_counter() - t0, time.process_time() - c0
                runs.append((total, out.build_time_s, out.wall_time_s, out.sim_time_s, cpu))
            total, build, wall, sim, cpu = (statistics.median(r[i] for r in runs) for i in range(5))
            rows.append((label, text, total, build, wall, sim, sim / wall, cpu))
    return rows


def bench_ik(n: int = 200) -> tuple[float, float, float]:
    """Median ms of one IK solve (first try from home, then from a neighbouring solution)."""
    ik = motor_skills().ik
    rng = np.random.default_rng(0)
    cold, warm, ok = [], [], 0
    for _ in range(n):
        x, y = rng.uniform(-20, 5), rng.uniform(28, 45)
        p = np.array([-x / 100, y / 100, CONTACT_HEIGHT_M])
        d = np.array([-1.0, 0.0, 0.0])
        t0 = time.perf_counter()
        q = ik.solve("right", "tap", p, d, ik.q_home, restarts=5)
        cold.append(time.perf_counter() - t0)
        if q is None:
            continue
        ok += 1
        t0 = time.perf_counter()
        ik.solve("right", "tap", p + np.array([-0.01, 0, 0]), d, q, restarts=0)
        warm.append(time.perf_counter() - t0)
    return 1000 * statistics.median(cold), 1000 * statistics.median(warm), ok / n


def bench_plan(repeats: int = 10) -> float:
    skills = motor_skills()
    b = ObjectBelief(0.0, 40.0, 0.0, (4.0, 8.0, 8.0))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        skills.plan(parse_action("tap(o1,right,10)"), b, skills.q_home)
        ts.append(time.perf_counter() - t0)
    return 1000 * statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = bench_actions(args.repeats)
    print("| scene | action | total wall s | total CPU s | build s | simulate wall s | simulated s | real-time factor |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | `{r[1]}` | {r[2]:.2f} | {r[7]:.2f} | {r[3]:.2f} | {r[4]:.2f} | {r[5]:.2f} | {r[6]:.2f} |")
    cold, warm, ok = bench_ik()
    print()
    print(f"IK solve (7-DOF hand pose, SNOPT): median {cold:.1f} ms from home with up to 5 restarts "
          f"({ok:.0%} of 200 random tap poses solved), {warm:.1f} ms warm-started 1 cm away; "
          f"a whole tap(10) plan: {bench_plan():.0f} ms")


if __name__ == "__main__":
    main()
