"""Particle-steps per second of the DC engines on a six-object DDC transition in the paper's style.

    .venv/bin/python benchmarks/bench_dc.py [--quick]

The program is tests/fixtures/dc/tap_model.dc (Equation 1 with approx_ok for every pair, its left-arm
mirror, pushes, explicit frame rules for coordX and coordY) on a six-object scene. One run measures
the vectorised engine with every particle taking the same action (the planner's first step) and with
a random action per particle out of 18 (default-policy rollouts), and the reference engine on the
same program, and prints the ratios. Single-threaded numpy (one core).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from relaff_drake.dc import Program, ReferenceEngine, VectorEngine  # noqa: E402
from relaff_drake.scene import parse_scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE = {"frame": "table", "objects": [
    {"id": "o1", "model": "sprism_a", "x": -22.0, "y": 35.0},
    {"id": "o2", "model": "sprism_b", "x": -14.0, "y": 36.0},
    {"id": "o3", "model": "sprism_a", "x": -4.0, "y": 33.0},
    {"id": "o4", "model": "bprism_a", "x": 6.0, "y": 40.0},
    {"id": "o5", "model": "bprism_b", "x": 14.0, "y": 42.0},
    {"id": "o6", "model": "sprism_b", "x": 24.0, "y": 36.0},
]}


def program() -> Program:
    p = Program.from_file(ROOT / "tests" / "fixtures" / "dc" / "tap_model.dc")
    p.add_scene(parse_scene(SCENE, "<bench scene>"))
    return p


def actions() -> list[str]:
    out = []
    for o in (f"o{i}" for i in range(1, 7)):
        out += [f"tap({o},right,10)", f"tap({o},left,10)", f"push({o},right,15)"]
    return out


def time_steps(fn, min_time: float) -> tuple[float, float]:
    """(median, best) seconds per call of fn, over calls repeated for min_time (the first call, which
    compiles the plan, is not counted). The machine is shared: the best call is the uncontended cost."""
    fn()
    times, t_end = [], time.perf_counter() + min_time
    while time.perf_counter() < t_end or len(times) < 3:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter timings")
    args = ap.parse_args()
    min_time = 0.5 if args.quick else 2.0
    acts = actions()
    vec = VectorEngine(program(), actions=acts)
    rng = np.random.default_rng(0)
    rows = []
    for n in (10_000, 100_000):
        ps = vec.prior(n, rng)
        same = np.full(n, acts.index("tap(o2,right,10)"))
        mixed = rng.integers(0, len(acts), n)
        for label, a in (("same action", same), (f"random of {len(acts)} actions", mixed)):
            rows.append((f"vectorized step, {label}", n, time_steps(lambda: vec.step(ps, a, rng), min_time)))
        rows.append(("vectorized goal:t", n, time_steps(lambda: vec.holds(ps, "goal:t", rng), min_time)))
        rows.append(("vectorized applicability matrix (18 actions)", n,
                     time_steps(lambda: vec.applicable(ps, "applicable(A):t", rng), min_time)))
    ref = ReferenceEngine(program())
    nref = 50 if args.quick else 200
    rps = ref.prior(nref, rng)
    ref_t = time_steps(lambda: ref.step(rps, "tap(o2,right,10)", rng), min_time)
    ref_rate = nref / ref_t[0]
    rows.append(("reference step, same action", nref, ref_t))

    print(f"# DC engines, six objects, {platform.processor() or platform.machine()}, numpy {np.__version__}, "
          f"{os.cpu_count()} cores visible, single-threaded")
    print("| engine, workload | particles | ms per call (median / best) | particle-steps/s (median / best) | x reference (median) |")
    print("|---|---:|---:|---:|---:|")
    for label, n, (med, best) in rows:
        print(f"| {label} | {n} | {med * 1e3:.3g} / {best * 1e3:.3g} | {n / med:,.0f} / {n / best:,.0f} | "
              f"{n / med / ref_rate:,.0f} |")


if __name__ == "__main__":
    main()
