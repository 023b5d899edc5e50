"""The planner's speed (Algorithm 1, N_e = 1000, d = 4) against the number of objects and of
applicable first actions, and its success in the model world on the four goals.

    .venv/bin/python benchmarks/bench_planner.py                 # timing table + model-world sweep
    .venv/bin/python benchmarks/bench_planner.py --no-sweep --objects 2 3 6
    .venv/bin/python benchmarks/bench_planner.py --no-timing --configs 10 [--planner search]
    .venv/bin/python benchmarks/bench_planner.py --no-timing --no-sweep --ablation   # optimise off vs on

Timing: first, scenes with the anchors' numbers of applicable first actions (8, 12, 16 for 2, 3, 6
objects: the original DC system took 4.3 s, 9.5 s, 21 s there; the goal is 10, 15, 30 ms); then
random scenes of n objects (sprism/bprism, seeded), goal 4 (rarely reached, so nearly
every episode runs the full horizon: the slow case), the hand-written paper-style model
tests/fixtures/planner/paper_model.dc, the shipped IK maps. Per scene: the first planning step
(cold: it compiles the engine's plans), then repeated warm steps; CPU time of this process (the
fairer number on a shared machine) as median and best, and wall median. The fit at the end is
best-CPU ms = a + b * (first actions) on the six-object anchor scene with its first actions
restricted to 1, 2, 4, ... 16 of them (growth in the number of first actions alone). One core (single-threaded numpy).

Sweep: the evaluation's own scene generator (relaff_drake.evaluation.scenegen, as `relaff scenes
--reachable`: every object reachable by some arm), goals 1-4 with 2, 3 (and 6) objects, each scene one model-world episode (planning.model_world.run_episode, budget 4).
"""

from __future__ import annotations

import argparse
import colorsys
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from planning.domain import build_domain  # noqa: E402
from planning.goals import load_goal  # noqa: E402
from planning.planner import DEFAULT_PLANNER, PLANNERS, plan  # noqa: E402
from relaff_drake.errors import UserError  # noqa: E402
from relaff_drake.scene import footprint_penetration, parse_scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "tests" / "fixtures" / "planner" / "paper_model.dc"
MODELS = ("sprism_a", "sprism_b", "bprism_a", "bprism_b")


def random_scene(n: int, seed: int):
    """n objects, both shapes, footprints >= 1 cm apart, in x [-35, 35], y [18, 65] cm (seeded)."""
    rng = np.random.default_rng([seed, n])
    for _attempt in range(200):
        objs, placed = [], []
        for i in range(n):
            model = MODELS[i % 2 * 2 + int(rng.integers(2))]  # alternate sprism / bprism
            for _try in range(500):
                x, y = float(rng.uniform(-35, 35)), float(rng.uniform(18, 65))
                hue = i / max(n, 1)
                obj = {"id": f"o{i + 1}", "model": model, "x": round(x, 1), "y": round(y, 1),
                       "color": [round(c, 3) for c in colorsys.hsv_to_rgb(hue, 0.9, 0.9)]}
                try:
                    cand = parse_scene({"objects": [obj]}, "bench").objects[0]
                except UserError:
                    continue
                if all(footprint_penetration(cand.footprint(), p.footprint()) <= -1.0 for p in placed):
                    objs.append(obj)
                    placed.append(cand)
                    break
            else:
                break
        if len(objs) == n:
            return parse_scene({"frame": "table", "objects": objs}, f"bench n={n} seed={seed}")
    raise RuntimeError(f"could not place {n} objects")


def first_action_count(scene) -> int:
    """The applicable first actions, as planning/applicability.dc derives them for the scene (whole
    strokes in the IK action spaces, occlusion, room for the hand): the domain's own count."""
    domain = build_domain(scene, load_goal(4), MODEL)
    rng = np.random.default_rng(0)
    _names, mask = domain.engine.applicable(domain.engine.prior(1, rng), domain.applicable_pattern, rng)
    return int(mask.sum())


def anchor_scene(n: int, k: int):
    """The first random scene of n objects with exactly k applicable first actions (the anchors'
    8, 12, 16 for 2, 3, 6 objects)."""
    for seed in range(1000, 6000):
        scene = random_scene(n, seed)
        if first_action_count(scene) == k:
            return scene
    raise RuntimeError(f"no scene of {n} objects with {k} first actions")


def time_scene(scene, goal: int, repeats: int, episodes: int, horizon: int) -> dict:
    domain = build_domain(scene, load_goal(goal), MODEL)
    t0 = time.perf_counter()
    first = plan(domain, episodes=episodes, horizon=horizon, rng=0)
    cold = time.perf_counter() - t0
    cpu, wall = [], []
    for r in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        plan(domain, episodes=episodes, horizon=horizon, rng=r + 1)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return {"objects": len(scene.objects), "first_actions": len(first.q), "cold_ms": 1e3 * cold,
            "cpu_med_ms": 1e3 * float(np.median(cpu)), "cpu_best_ms": 1e3 * min(cpu),
            "wall_med_ms": 1e3 * float(np.median(wall))}


def linearity(args) -> None:
    """One scene (the six-object anchor), the first actions restricted to the first k of them: the
    time against k at a fixed number of objects."""
    scene = anchor_scene(6, 16)
    domain = build_domain(scene, load_goal(args.goal), MODEL)
    names = list(plan(domain, episodes=args.episodes, horizon=args.horizon, rng=0).q)
    print("\n| six-object anchor scene, first actions | CPU best ms | best ms / first action |")
    print("|---|---|---|")
    ks, ts = [], []
    for k in (1, 2, 4, 8, 12, 16):
        cpu = []
        for r in range(args.repeats):
            c0 = time.process_time()
            plan(domain, episodes=args.episodes, horizon=args.horizon, rng=r + 1, first_actions=names[:k])
            cpu.append(time.process_time() - c0)
        ks.append(k)
        ts.append(1e3 * min(cpu))
        print(f"| {k} | {ts[-1]:.1f} | {ts[-1] / k:.2f} |", flush=True)
    b, a = np.polyfit(ks, ts, 1)
    print(f"\nfit: best CPU ms = {a:.1f} + {b:.2f} * first actions (six objects)")


def profile(args) -> None:
    """Where a planning step's time goes (six-object anchor scene): per engine call, the plan runs
    (each compiled plan is a list of numpy ops run on one group of particles; small runs execute its
    batched version), the ops they execute, the particles per run, and CPU time inside plan runs
    versus the rest."""
    from relaff_drake.dc.vectorized import Plan

    scene = anchor_scene(6, 16)
    domain = build_domain(scene, load_goal(args.goal), MODEL)
    # Warm up until nothing compiles any more: a later call can still meet an action first, and
    # when its step widens a state row's support every dependent plan recompiles once (measured: the
    # applicability and goal plans in the 2nd-5th call after one warm-up, doubling their CPU time).
    for r in range(4):
        plan(domain, episodes=args.episodes, horizon=args.horizon, rng=1000 + r)
    stats: dict = {}
    current = ["planner"]
    real_run = Plan.execute

    def run(self, env):
        c0 = time.process_time()
        out = real_run(self, env)
        st = stats.setdefault(current[0], {"calls": 0, "runs": 0, "ops": 0, "particles": 0, "cpu": 0.0, "in_runs": 0.0})
        st["runs"] += 1
        st["ops"] += len(self.ops)
        st["particles"] += env.n
        st["in_runs"] += time.process_time() - c0
        return out

    eng = domain.engine
    wrapped = {}
    for name in ("step", "applicable", "holds"):
        f = getattr(eng, name)

        def call(*a, _f=f, _n=name, **k):
            current[0] = _n
            c0 = time.process_time()
            out = _f(*a, **k)
            st = stats.setdefault(_n, {"calls": 0, "runs": 0, "ops": 0, "particles": 0, "cpu": 0.0, "in_runs": 0.0})
            st["calls"] += 1
            st["cpu"] += time.process_time() - c0
            current[0] = "planner"
            return out
        wrapped[name] = call
    Plan.execute = run
    try:
        for name, fn in wrapped.items():
            setattr(eng, name, fn)
        c0 = time.process_time()
        reps = max(3, args.repeats)
        for r in range(reps):
            plan(domain, episodes=args.episodes, horizon=args.horizon, rng=r + 1)
        total = (time.process_time() - c0) / reps
    finally:
        Plan.execute = real_run
        for name in wrapped:
            delattr(eng, name)
    print(f"\n## Where the time goes: six-object anchor scene, goal {args.goal}, {1e3 * total:.1f} ms CPU per planning step\n")
    print("| engine call | calls | plan runs | ops run | mean particles per run | CPU ms | of it in plan runs | us per op run |")
    print("|---|---|---|---|---|---|---|---|")
    rest = total
    for name in ("step", "applicable", "holds"):
        st = stats.get(name)
        if not st:
            continue
        cpu = st["cpu"] / reps
        rest -= cpu
        print(f"| {name} | {st['calls'] / reps:.0f} | {st['runs'] / reps:.0f} | {st['ops'] / reps:.0f} | "
              f"{st['particles'] / max(st['runs'], 1):.0f} | {1e3 * cpu:.1f} | {1e3 * st['in_runs'] / reps:.1f} | "
              f"{1e6 * st['in_runs'] / max(st['ops'], 1):.1f} |")
    print(f"| planner (sampling the policy, bookkeeping) | | | | | {1e3 * rest:.1f} | | |")


def timing(args) -> None:
    print(f"## Planning step, N_e = {args.episodes}, d = {args.horizon}, goal {args.goal}, "
          f"{args.scenes} scenes per size, {args.repeats} warm repeats each")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f} at start; python {platform.python_version()}, numpy {np.__version__}\n")
    print("| objects | first actions | cold ms | CPU median ms | CPU best ms | wall median ms | best ms / first action |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for n, k in ((2, 8), (3, 12), (6, 16)) if args.anchors else ():
        r = time_scene(anchor_scene(n, k), args.goal, args.repeats, args.episodes, args.horizon)
        rows.append(r)
        print(f"| {n} (anchor) | {r['first_actions']} | {r['cold_ms']:.0f} | {r['cpu_med_ms']:.1f} | "
              f"{r['cpu_best_ms']:.1f} | {r['wall_med_ms']:.1f} | {r['cpu_best_ms'] / r['first_actions']:.2f} |",
              flush=True)
    for n in args.objects:
        for s in range(args.scenes):
            r = time_scene(random_scene(n, s), args.goal, args.repeats, args.episodes, args.horizon)
            rows.append(r)
            per = r["cpu_best_ms"] / r["first_actions"] if r["first_actions"] else float("nan")
            print(f"| {n} | {r['first_actions']} | {r['cold_ms']:.0f} | {r['cpu_med_ms']:.1f} | "
                  f"{r['cpu_best_ms']:.1f} | {r['wall_med_ms']:.1f} | {per:.2f} |", flush=True)
    if args.anchors:
        linearity(args)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


def ablation(args) -> None:
    """The engine's plan optimisations on and off (VectorEngine.optimise: folded samplers and
    updates, batched small runs), the same scenes and seeds, timed alternately in one process."""
    print("\n| scene | first actions | optimise off: CPU best / median ms | on | on / off (best, median) |")
    print("|---|---|---|---|---|")
    for n, k in ((2, 8), (3, 12), (6, 16)):
        scene = anchor_scene(n, k)
        domains = []
        for optimise in (False, True):
            d = build_domain(scene, load_goal(args.goal), MODEL)
            d.engine.optimise = optimise
            d.engine._plans.clear()  # recompile under this setting
            plan(d, episodes=args.episodes, horizon=args.horizon, rng=0)
            domains.append(d)
        cpu = [[], []]
        for r in range(args.repeats):
            for d, acc in zip(domains, cpu):
                c0 = time.process_time()
                plan(d, episodes=args.episodes, horizon=args.horizon, rng=r + 1)
                acc.append(1e3 * (time.process_time() - c0))
        (b0, m0), (b1, m1) = ((min(c), float(np.median(c))) for c in cpu)
        print(f"| {n} (anchor) | {k} | {b0:.1f} / {m0:.1f} | {b1:.1f} / {m1:.1f} | {b1 / b0:.2f}, {m1 / m0:.2f} |",
              flush=True)


def learned_program(out: Path) -> Path:
    """A program in the learned format (relaff learn's writer) from synthetic exploration rows of a
    known model: tap 10|20 and push 15|25 of the right arm on four shape pairs, the left arm mirrored."""
    from relaff_drake.learning.dcwriter import write_program
    from relaff_drake.learning.model import learn
    from relaff_drake.learning.synthetic import PUSH15, TAP10, TrueAction, synthetic_rows

    tap20 = TrueAction("tap", 20, "right", (19.0, 0.8), (-0.5, 0.3), (12.0, 0.57, 0.02, 0.5), (-0.8, 0.05, -0.1, 0.3))
    push25 = TrueAction("push", 25, "right", (0.4, 0.35), (23.0, 0.8), (0.2, 0.05, 0.02, 0.3), (15.0, 0.03, 0.4, 0.5))
    pairs = (("sprism_a", "sprism_a"), ("sprism_a", "bprism_a"), ("bprism_a", "sprism_a"), ("bprism_a", "bprism_a"))
    rows = []
    for i, true in enumerate((TAP10, tap20, PUSH15, push25)):
        rows += synthetic_rows(true, 300, seed=i, pairs=pairs, first_episode=1000 * i)
    write_program(learn(rows, truth=True), out, "benchmarks/bench_planner.py --learned")
    return out


def learned(args) -> None:
    """Cold and warm planning steps on the anchor scenes with a learned-format program."""
    import tempfile

    global MODEL
    with tempfile.TemporaryDirectory() as tmp:
        saved, MODEL = MODEL, learned_program(Path(tmp) / "learned.dc")
        try:
            clauses = sum(1 for line in MODEL.read_text().splitlines() if ":=" in line and not line.startswith("%"))
            print(f"\n## A learned-format program ({clauses} clauses from synthetic rows), goal {args.goal}\n")
            print("| objects | first actions | cold ms | CPU median ms | CPU best ms |")
            print("|---|---|---|---|---|")
            for n, k in ((2, 8), (3, 12), (6, 16)):
                r = time_scene(anchor_scene(n, k), args.goal, args.repeats, args.episodes, args.horizon)
                print(f"| {n} (anchor) | {r['first_actions']} | {r['cold_ms']:.0f} | {r['cpu_med_ms']:.1f} | "
                      f"{r['cpu_best_ms']:.1f} |", flush=True)
        finally:
            MODEL = saved


def sweep(args) -> None:
    from planning.model_world import run_episode
    from relaff_drake.evaluation.records import EpisodeOptions
    from relaff_drake.commands.scenes import load_arm_reach
    from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes

    spec = GenerationSpec(goals=(1, 2, 3, 4), objects=tuple(args.sweep_objects), configs=args.configs, seed=0)
    scenes = [s for s, _ in generate_scenes(spec, load_arm_reach())]
    print(f"\n## Model world: {len(scenes)} scenes (relaff scenes --reachable, seed 0), planner {args.planner}, "
          f"N_e = {args.episodes}, d = {args.horizon}, budget 4\n")
    print("| goal | objects | episodes | success | mean actions | no applicable action | mean plan ms |")
    print("|---|---|---|---|---|---|---|")
    cells: dict = {}
    for i, scene in enumerate(scenes):
        rec = run_episode(scene, scene.goal, EpisodeOptions(seed=1000 + i, world="model", perception="truth",
                                                            scene_index=i, planner=args.planner),
                          model=MODEL, episodes=args.episodes, horizon=args.horizon)
        cells.setdefault((scene.goal, len(scene.objects)), []).append(rec)
    total = []
    for (goal, n), recs in sorted(cells.items()):
        total += recs
        ok = sum(r["success"] for r in recs)
        stuck = sum(r["stop_reason"] == "no applicable action" for r in recs)
        ms = [1e3 * s for r in recs for s in r["plan_seconds"]]
        print(f"| {goal} | {n} | {len(recs)} | {100 * ok / len(recs):.0f}% | "
              f"{np.mean([len(r['actions']) for r in recs]):.2f} | {stuck} | {np.mean(ms) if ms else 0:.0f} |")
    ok = sum(r["success"] for r in total)
    print(f"\noverall: {ok}/{len(total)} = {100 * ok / len(total):.1f}% (the paper's perfect world: 95.2%)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 3, 6, 10, 15, 20])
    ap.add_argument("--scenes", type=int, default=3, help="random scenes per number of objects")
    ap.add_argument("--repeats", type=int, default=7, help="warm planning steps per scene")
    ap.add_argument("--goal", type=int, default=4)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--horizon", type=int, default=4)
    ap.add_argument("--configs", type=int, default=5, help="model-world scenes per (goal, objects)")
    ap.add_argument("--planner", choices=PLANNERS, default=DEFAULT_PLANNER,
                    help="the sweep's planner: flat (Algorithm 1) or search (planning/sequence_search.py)")
    ap.add_argument("--sweep-objects", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--no-anchors", dest="anchors", action="store_false",
                    help="skip the scenes with the anchors' 8, 12, 16 first actions for 2, 3, 6 objects")
    ap.add_argument("--profile", action="store_true", help="where a six-object planning step spends its time")
    ap.add_argument("--learned", action="store_true",
                    help="also time the anchors with a program in the learned format (synthetic data)")
    ap.add_argument("--ablation", action="store_true",
                    help="also time the anchors with the engine's plan optimisations off and on")
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--no-sweep", action="store_true")
    args = ap.parse_args()
    if not args.no_timing:
        timing(args)
    if args.profile:
        profile(args)
    if args.ablation:
        ablation(args)
    if args.learned:
        learned(args)
    if not args.no_sweep:
        sweep(args)


if __name__ == "__main__":
    main()
