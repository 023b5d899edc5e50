"""Does a tap tip the box it strikes over? Lone boxes tapped in physics across an arm's action space.

    .venv/bin/python benchmarks/tap_tipping.py [--cells 16] [--seed 0] [--workers 1]
        [--cases bprism_b:tap(o1,right,20) ...] [--at=X,Y ...] [--max-down-tilt-deg 5 90]

For each case (a catalogue model and a tap of o1), ``--cells`` cells of the arm's action space for
that action (the reachability maps, table cm, on a 4 cm grid) are drawn with ``--seed``; a lone
box of the model is put there, upright at yaw 0, and the tap is simulated (diagrams/run_action.py,
the true pose as belief); ``--at`` names the cells instead. A box counts as tipped when its centre
ends more than 1 cm below its upright height (a box on its side: half its 4 cm thickness instead of
half its 8 cm height).

``--max-down-tilt-deg`` runs every case once per value of planning.motor_skills.TAP_MAX_DOWN_TILT_DEG:
how far below the horizontal the palm's normal may point before IK falls back to the whole
30-degree cone. 90 asks nothing first, which is how taps were planned before the limit (the first
IK pass is then the former one, restarts and all). The face-normal columns are read off every tap
posture the executor's IK returned for the action (the most it pointed below and above the
horizontal), so the cells where IK had to fall back on the cone show; "IK s" is the time the
executor spent in ArmIK.solve for the action (its approach, stroke and retreat: two searches where
a tap posture has no level solution). Prints one markdown table.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_CASES = ["bprism_b:tap(o1,right,20)", "bprism_b:tap(o1,right,10)", "sprism_b:tap(o1,right,20)",
                 "bprism_b:tap(o1,left,20)"]
GRID_X_CM = range(-30, 32, 4)
GRID_Y_CM = range(26, 62, 4)
TIPPED_DROP_CM = 1.0


def cells(model: str, action_text: str, n: int, seed: int) -> list[tuple[float, float]]:
    """``n`` cells (table cm) of the 4 cm grid in the action's space, drawn with ``seed``."""
    import numpy as np

    from planning.reachability import reachable
    from relaff_drake.actions import parse_action
    from relaff_drake.catalogue import model as catalogue_model

    action = parse_action(action_text)
    size = catalogue_model(model).size_cm
    pts = [(float(x), float(y)) for x, y in itertools.product(GRID_X_CM, GRID_Y_CM)
           if reachable(action.arm, action.kind, float(x), float(y), distance_cm=action.distance_cm,
                        size_cm=size[:2])]
    if not pts:
        raise SystemExit(f"{model} {action_text}: no cell of the grid is in the action space")
    rng = np.random.default_rng(seed)
    return [pts[i] for i in sorted(rng.choice(len(pts), size=min(n, len(pts)), replace=False))]


def face_tilt_deg(ik, arm: str, kind: str, q) -> float:
    """How far the ``kind`` face's normal points below the horizontal at q (deg; negative: above)."""
    import math

    from models import robot as R

    n_W = ik.hand_pose_W(arm, q).rotation().matrix() @ R.contact_normal_H(arm, kind)
    return math.degrees(math.asin(max(-1.0, min(1.0, -n_W[2]))))


def run_case(args) -> dict:
    """One tap of a lone box at (x, y) with the tilt limit given: the box's travel and end height,
    and how far the face's normal tilted in the tap postures IK returned."""
    model, action_text, x, y, tilt = args
    import planning.motor_skills as M
    from diagrams.run_action import simulate_action
    from relaff_drake.actions import parse_action
    from relaff_drake.catalogue import model as catalogue_model
    from relaff_drake.scene import parse_scene

    M.TAP_MAX_DOWN_TILT_DEG = tilt
    tilts, ik_seconds = [], [0.0]
    solve = M.ArmIK.solve

    def recording_solve(ik, arm, kind, p_WC, d_W, *rest, **kw):  # measures, changes nothing
        t0 = time.perf_counter()
        q = solve(ik, arm, kind, p_WC, d_W, *rest, **kw)
        ik_seconds[0] += time.perf_counter() - t0
        if q is not None and kind == "tap" and d_W is not None:
            tilts.append(face_tilt_deg(ik, arm, kind, q))
        return q

    M.ArmIK.solve = recording_solve
    scene = parse_scene({"objects": [{"id": "o1", "model": model, "x": x, "y": y}]}, "tap_tipping")
    try:
        out = simulate_action(scene, parse_action(action_text))
    except M.ActionUnreachable as e:
        return {"refused": str(e)}
    finally:
        M.ArmIK.solve = solve
    upright = catalogue_model(model).size_cm[2] / 2
    dx, dy = out.displacement("o1")[:2]
    return {"travel_cm": (dx ** 2 + dy ** 2) ** 0.5, "tipped": out.heights_cm["o1"] < upright - TIPPED_DROP_CM,
            "stopped": out.status.stopped_by_force, "ik_s": ik_seconds[0],
            "tilt_down_deg": max(tilts) if tilts else None, "tilt_up_deg": -min(tilts) if tilts else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="MODEL:ACTION, e.g. bprism_b:tap(o1,right,20)")
    ap.add_argument("--cells", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--at", action="append", metavar="X,Y",
                    help="a cell (table cm) instead of --cells drawn ones; repeat for more; --at=-6.2,51.8 "
                         "for a negative x")
    ap.add_argument("--max-down-tilt-deg", type=float, nargs="+", default=[5.0, 90.0])
    a = ap.parse_args(argv)
    try:
        at = [tuple(float(v) for v in c.split(",")) for c in a.at or ()]
    except ValueError:
        raise SystemExit(f"--at: cells are X,Y in table cm, got {a.at}") from None
    if any(len(c) != 2 for c in at):
        raise SystemExit(f"--at: cells are X,Y in table cm, got {a.at}")

    jobs = []
    for case in a.cases:
        model, _, action_text = case.partition(":")
        for x, y in at or cells(model, action_text, a.cells, a.seed):
            jobs += [(model, action_text, x, y, tilt) for tilt in a.max_down_tilt_deg]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as pool:
        results = list(pool.map(run_case, jobs))
    wall = time.perf_counter() - t0

    print(f"{len(jobs)} taps, {len(at) or a.cells} cells a case, seed {a.seed}, {a.workers} worker(s), {wall:.0f} s\n")
    print("| box | action | TAP_MAX_DOWN_TILT_DEG | cells | refused | force stops | tipped | travel median (cm) "
          "| travel min-max (cm) | normal below, max (deg) | normal above, max (deg) | taps past the limit "
          "| IK s a tap, median (max) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for case in a.cases:
        model, _, action_text = case.partition(":")
        for tilt in a.max_down_tilt_deg:
            rs = [r for j, r in zip(jobs, results) if j[0] == model and j[1] == action_text and j[4] == tilt]
            made = [r for r in rs if "refused" not in r]
            travel = [r["travel_cm"] for r in made]
            span = f"{min(travel):.1f}-{max(travel):.1f}" if travel else "-"
            median = f"{statistics.median(travel):.1f}" if travel else "-"
            posed = [r for r in made if r["tilt_down_deg"] is not None]
            down = f"{max(r['tilt_down_deg'] for r in posed):.0f}" if posed else "-"
            up = f"{max(r['tilt_up_deg'] for r in posed):.0f}" if posed else "-"
            ik_s = [r["ik_s"] for r in made]
            ik = f"{statistics.median(ik_s):.2f} ({max(ik_s):.2f})" if made else "-"
            # 0.5 degrees: the solver meets an angle bound to about that
            past = sum(1 for r in posed if r["tilt_down_deg"] > tilt + 0.5)
            print(f"| {model} | {action_text} | {tilt:g} | {len(rs)} | {len(rs) - len(made)} | "
                  f"{sum(1 for r in made if r['stopped'])} | {sum(1 for r in made if r['tipped'])} | {median} | "
                  f"{span} | {down} | {up} | {past} | {ik} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
