"""Issue 6 (loop): what a step of the closed loop costs.

    .venv/bin/python benchmarks/bench_loop.py [--model M.dc] [--particles 1000] [--no-physics]

1. The state estimator alone (relaff_drake/estimator.py): one ParticleFilter.update (predict with the
   program, the motor-skill p-value, weighting, systematic resampling, jitter) for 2, 3 and 6 objects,
   median of repeated updates on one core.
2. Whole closed-loop runs in physics (diagrams/closed_loop.py): the paper's two-object example with
   true-pose and stereo perception, and the demo scene (three objects, goal 2) with stereo: wall
   and simulated time, actions, success, planning time per step.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "planner" / "paper_model.dc"
LAYOUTS = {  # (id, model, x, y): reachable, not occluded, the first two touching in y
    2: [("o1", "sprism_a", 10, 35), ("o2", "sprism_b", 12, 55)],
    3: [("o1", "sprism_a", -12, 36), ("o2", "bprism_a", 2, 48), ("o3", "sprism_b", 16, 34)],
    6: [("o1", "sprism_a", -20, 30), ("o2", "bprism_a", -8, 45), ("o3", "sprism_b", 5, 28),
        ("o4", "bprism_b", 18, 42), ("o5", "sprism_a", 26, 55), ("o6", "lbar", -2, 62)],
}


def bench_estimator(model: Path, particles: int, repeats: int = 20) -> list[str]:
    from planning.goals import load_goal
    from planning.planner_system import WorldModel
    from relaff_drake.observation import ObservedObject

    rows = ["| objects | particles | update ms (median) | of which predict ms | action |", "|---|---|---|---|---|"]
    for n, layout in LAYOUTS.items():
        obs = [ObservedObject(i, m.split("_")[0], x, y, 0.0, None, sigma_cm=0.3, model=m) for i, m, x, y in layout]
        world = WorldModel(load_goal(1), model, particles)
        domain, pf = world.get(WorldModel.believed_scene(obs))
        rng = np.random.default_rng(0)
        belief = pf.initialize(obs, rng)
        action = f"tap({layout[0][0]},right,10)"
        moved = [ObservedObject(o.id, o.shape, o.x + (10.3 if k == 0 else 0.0), o.y, 0.0, None,
                                sigma_cm=0.3, model=o.model) for k, o in enumerate(obs)]
        pf.update(belief, action, moved, rng)  # compile the step's plan once
        total, predict = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            pf.predict(belief, action, rng)
            t1 = time.perf_counter()
            pf.update(belief, action, moved, rng)
            t2 = time.perf_counter()
            predict.append((t1 - t0) * 1e3)
            total.append((t2 - t1) * 1e3)
        rows.append(f"| {n} | {particles} | {statistics.median(total):.1f} | {statistics.median(predict):.1f} | {action} |")
    return rows


def bench_loops(model: Path) -> list[str]:
    from diagrams.closed_loop import LoopOptions, run_loop
    from planning.goals import load_goal
    from relaff_drake.scene import parse_scene

    rows = ["| scene | goal | perception | success | actions | sim s | wall s | wall/sim | plan ms per step |",
            "|---|---|---|---|---|---|---|---|---|"]
    runs = [(2, 1, "truth"), (2, 1, "stereo"), (3, 2, "stereo")]
    for n, goal, perception in runs:
        scene = parse_scene({"objects": [{"id": i, "model": m, "x": x, "y": y} for i, m, x, y in LAYOUTS[n]]})
        r = run_loop(scene, load_goal(goal), LoopOptions(perception=perception, model=str(model)))
        plan_ms = ", ".join(f"{s * 1e3:.0f}" for s in r.plan_seconds) or "-"
        rows.append(f"| {n} objects | {goal} | {perception} | {r.success} | {', '.join(r.actions) or '-'} | "
                    f"{r.sim_seconds:.1f} | {r.wall_seconds:.1f} | {r.wall_seconds / r.sim_seconds:.2f} | {plan_ms} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None,
                    help="affordance program (default models/affordances/default.dc, else the test fixture)")
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--no-physics", action="store_true", help="only the estimator timings")
    args = ap.parse_args()
    default = ROOT / "models" / "affordances" / "default.dc"
    model = args.model or (default if default.exists() else FIXTURE)
    print(f"model: {model.relative_to(ROOT) if model.is_relative_to(ROOT) else model}\n")
    print("\n".join(bench_estimator(model, args.particles)))
    if not args.no_physics:
        print()
        print("\n".join(bench_loops(model)))


if __name__ == "__main__":
    main()
