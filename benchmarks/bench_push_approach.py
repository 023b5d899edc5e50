"""Pushes and taps of the closed loop replayed in physics, before and after a change of the motor skills.

    .venv/bin/python benchmarks/bench_push_approach.py [--before REV] [--pushes 30] [--taps 20]

The cases are the first decisions (step 0) of the committed physics evaluation
(eval/physics/episodes.jsonl, scenes eval/paper.json): the scene rebuilt at the step's true poses,
the executor given what the closed loop gave it (the believed centre, yaw 0, the catalogue size of
the shape). Every case is run twice in one go, with the motor skills of git revision REV (exported
with ``git archive`` into a temporary folder, so the working tree is not touched) and with those of
the working tree, each in its own process. Per case it records the force stop, the first hand
contact (which body the paddle touched, in which phase), the target's true displacement and how far
the most disturbed neighbour moved. Also the first in-action-space pushes of the exploration
(data/exploration1200.csv, the true poses), the displacement difference between the two runs where
both made the stroke (what the learned model describes), and the paper's unit actions on one small
prism alone.

Prints a markdown table; --json FILE also writes every case.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The paper's unit actions on one small prism, where the arm reaches the whole stroke: (action, x, y).
UNIT_ACTIONS = [("tap(o1,right,10)", 0.0, 40.0), ("tap(o1,right,20)", 0.0, 40.0), ("push(o1,right,15)", 0.0, 40.0),
                ("push(o1,right,25)", 0.0, 30.0), ("push(o1,both,15)", 0.0, 40.0)]


# ---- choosing the cases (no Drake) --------------------------------------------------------------------
def select_exploration(csv_path: Path, pushes: int) -> list[dict]:
    """The first in-action-space pushes of an exploration run (two objects, true poses; the
    exploration acted on the truth), in file order."""
    import csv

    out = []
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            if len(out) >= pushes:
                break
            if row["action"] != "push" or row["in_action_space"] != "1":
                continue
            scene = {"frame": "table", "objects": [
                {"id": row[f"{r}_id"], "model": row[f"{r}_model"], "x": float(row[f"{r}_x"]),
                 "y": float(row[f"{r}_y"])} for r in ("main", "sec")]}
            out.append({"name": f"exploration row {row['episode']}", "kind": "exploration push",
                        "action": f"push({row['main_id']},{row['arm']},{row['param']})", "scene": scene,
                        "belief_xy": None, "eval_force_stop": "force stop on approach" in row["exec_note"]})
    return out


def select_cases(episodes: Path, scenes: Path, pushes: int, taps: int) -> list[dict]:
    """Step-0 push and tap decisions of the evaluation, in file order, the executed ones only.

    Step 0 is taken because its true poses are exact (yaw 0 as generated); later steps' yaws were
    not recorded.
    """
    by_name = {s["name"]: s for s in json.loads(scenes.read_text())}
    want = {"push": pushes, "tap": taps}
    out = []
    for line in episodes.read_text().splitlines():
        e = json.loads(line)
        steps = e["steps"]
        if len(steps) < 2 or not steps[0]["action"]:
            continue
        action = steps[0]["action"]
        kind = action[:action.index("(")]
        notes = steps[1]["belief"]["notes"]
        if want.get(kind, 0) <= 0 or any(n.startswith(action) and "not executed" in n for n in notes):
            continue
        obj = action[action.index("(") + 1:action.index(",")]
        seen = {o["id"]: o for o in steps[0]["belief"]["objects"]}[obj]
        scene = dict(by_name[e["name"]])
        scene["objects"] = [dict(o, x=steps[0]["truth"][o["id"]][0], y=steps[0]["truth"][o["id"]][1])
                            for o in scene["objects"]]
        out.append({"name": e["name"], "kind": kind, "action": action, "scene": scene,
                    "belief_xy": [seen["x"], seen["y"]],
                    "eval_force_stop": any(n.startswith(action) and "force trigger" in n for n in notes)})
        want[kind] -= 1
    for a, x, y in UNIT_ACTIONS:
        scene = {"frame": "table", "objects": [{"id": "o1", "model": "sprism_a", "x": x, "y": y}]}
        out.append({"name": f"unit at ({x:g}, {y:g})", "kind": "unit", "action": a, "scene": scene,
                    "belief_xy": None, "eval_force_stop": None})
    return out


# ---- one case in physics (runs inside the code tree being measured) ---------------------------------------
def run_case(case: dict) -> dict:
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    from diagrams.run_action import build_action_diagram, motor_skills
    from diagrams.station import StationScenario, object_poses_cm
    from planning.action_executor import ActionCommand
    from planning.motor_skills import ObjectBelief
    from relaff_drake.actions import parse_action
    from relaff_drake.catalogue import CATALOGUE
    from relaff_drake.scene import parse_scene

    scene = parse_scene(case["scene"], case["name"])
    action = parse_action(case["action"])
    o = scene.object(action.obj)
    x, y = case["belief_xy"] or (o.x, o.y)
    belief = ObjectBelief(x, y, 0.0, CATALOGUE[o.model].size_cm)
    t0 = time.perf_counter()
    diagram, station, _ = build_action_diagram(StationScenario(scene, seed=0), None, motor_skills(0))
    plant = station.GetSubsystemByName("plant")
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    diagram.GetInputPort("executor.command").FixValue(root, ActionCommand(action, belief, 1))
    status_port = diagram.GetOutputPort("executor.status")
    contacts_port = station.GetOutputPort("plant.contact_results")
    query_port = station.GetOutputPort("scene_graph.query_object")
    sctx = station.GetMyContextFromRoot(root)
    first = {}  # the first body each hand touched: (phase, body, time)
    max_force = {}  # phase -> the largest hand force seen

    def monitor(context):
        st = status_port.Eval(context)
        f = station.GetOutputPort("robot.hand_force").Eval(sctx)
        max_force[st.phase] = max(max_force.get(st.phase, 0.0), float(max(f)))
        if max(f) > 0.0 and not first:
            inspector = query_port.Eval(sctx).inspector()
            results = contacts_port.Eval(sctx)
            for i in range(results.num_hydroelastic_contacts()):
                s = results.hydroelastic_contact_info(i).contact_surface()
                names = [inspector.GetName(inspector.GetFrameId(g)) for g in (s.id_M(), s.id_N())]
                hands = [n for n in names if n.startswith("robot::")]
                if hands:
                    other = [n for n in names if not n.startswith("robot::")][0].split("::")[0]
                    first.update(phase=st.phase, body=other, t=round(context.get_time(), 3))
        if st.finished:
            return EventStatus.ReachedTermination(diagram, "done")
        return EventStatus.DidNothing()

    sim.set_monitor(monitor)
    sim.Initialize()
    pctx = plant.GetMyContextFromRoot(root)
    before = object_poses_cm(plant, pctx, scene.ids)
    sim.AdvanceTo(14.0)
    sim.clear_monitor()
    sim.AdvanceTo(root.get_time() + 0.1)
    after = object_poses_cm(plant, pctx, scene.ids)
    st = status_port.Eval(root)
    d = {k: float(np.hypot(after[k][0] - before[k][0], after[k][1] - before[k][1])) for k in scene.ids}
    others = [v for k, v in d.items() if k != action.obj]
    return {"phase": st.phase, "force_stop": st.stopped_by_force,
            "displ": [round(after[action.obj][0] - before[action.obj][0], 2),
                      round(after[action.obj][1] - before[action.obj][1], 2)],
            "moved_cm": round(d[action.obj], 2), "neighbour_moved_cm": round(max(others, default=0.0), 2),
            "first_contact": first or None, "max_force": {k: round(v, 1) for k, v in max_force.items()},
            "sim_s": round(root.get_time(), 2), "wall_s": round(time.perf_counter() - t0, 2),
            "notes": list(st.notes), "code": str(Path(sys.modules["planning.motor_skills"].__file__).parent)}


def worker(cases_file: str) -> None:
    for case in json.loads(Path(cases_file).read_text()):
        try:
            r = run_case(case)
        except Exception as e:  # an unreachable pose: the closed loop reports it, so do we
            r = {"phase": "error", "error": f"{type(e).__name__}: {e}"}
        print(json.dumps(r), flush=True)


# ---- the comparison -----------------------------------------------------------------------------------
def export_tree(rev: str, dest: Path) -> None:
    """The files of git revision ``rev`` under ``dest`` (git archive: the repository is only read)."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", rev], check=True,
                          capture_output=True).stdout
    tar_path = dest / "tree.tar"
    tar_path.write_bytes(data)
    with tarfile.open(tar_path) as tar:
        tar.extractall(dest, filter="data")


def run_tree(tree: Path, cases_file: Path) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", str(cases_file)],
                         cwd=tree, env=env, check=True, capture_output=True, text=True)
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def summarize(cases: list[dict], results: list[dict], kind: str) -> dict:
    rows = [r for c, r in zip(cases, results) if c["kind"] == kind and r["phase"] != "error"]
    if not rows:
        return {}
    moved = [r["moved_cm"] for r in rows]
    contacts = {}
    for r in rows:
        fc = r["first_contact"]
        if fc and fc["phase"] != "stroke":
            key = f"{fc['body'] if fc['body'] in ('table',) else 'object'} in {fc['phase']}"
            contacts[key] = contacts.get(key, 0) + 1
    return {"n": len(rows), "errors": sum(1 for c, r in zip(cases, results) if c["kind"] == kind) - len(rows),
            "approach_stop": sum(r["force_stop"] == "approach" for r in rows),
            "retreat_stop": sum(r["force_stop"] == "retreat" for r in rows),
            "median_moved": statistics.median(moved), "under_1cm": sum(m < 1.0 for m in moved),
            "neighbours_moved": sum(r["neighbour_moved_cm"] > 1.0 for r in rows),
            "early_contacts": contacts, "wall_s": statistics.median(r["wall_s"] for r in rows),
            "sim_s": statistics.median(r["sim_s"] for r in rows)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default=None, help="git revision of the 'before' motor skills (none: only the tree)")
    ap.add_argument("--episodes", default=str(ROOT / "eval/physics/episodes.jsonl"))
    ap.add_argument("--scenes", default=str(ROOT / "eval/paper.json"))
    ap.add_argument("--pushes", type=int, default=30)
    ap.add_argument("--taps", type=int, default=20)
    ap.add_argument("--exploration", default=str(ROOT / "data/exploration1200.csv"))
    ap.add_argument("--exploration-pushes", type=int, default=30)
    ap.add_argument("--json", default=None, help="write every case's result here")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker)
        return 0
    cases = select_cases(Path(args.episodes), Path(args.scenes), args.pushes, args.taps)
    if args.exploration_pushes:
        cases += select_exploration(Path(args.exploration), args.exploration_pushes)
    variants = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cases_file = tmp / "cases.json"
        cases_file.write_text(json.dumps(cases))
        if args.before:
            (tmp / "before").mkdir()
            export_tree(args.before, tmp / "before")
            variants[f"before ({args.before})"] = run_tree(tmp / "before", cases_file)
        variants["after (working tree)"] = run_tree(ROOT, cases_file)
    print(f"{sum(c['kind'] == 'push' for c in cases)} pushes and {sum(c['kind'] == 'tap' for c in cases)} taps: "
          f"step 0 of {args.episodes}; the evaluation itself force-stopped "
          f"{sum(bool(c['eval_force_stop']) for c in cases if c['kind'] == 'push')} of the pushes, "
          f"{sum(bool(c['eval_force_stop']) for c in cases if c['kind'] == 'tap')} of the taps; "
          f"{sum(c['kind'] == 'exploration push' for c in cases)} exploration pushes ({args.exploration}; "
          f"{sum(bool(c['eval_force_stop']) for c in cases if c['kind'] == 'exploration push')} force-stopped there)\n")
    print("| code | kind | n | force stop on approach | on retreat | median displacement cm | moved < 1 cm "
          "| a neighbour moved > 1 cm | first hand contact before the stroke | median sim s | median wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, results in variants.items():
        for kind in ("push", "tap", "exploration push"):
            s = summarize(cases, results, kind)
            if not s:
                continue
            early = ", ".join(f"{k}: {v}" for k, v in sorted(s["early_contacts"].items())) or "none"
            print(f"| {name} | {kind} | {s['n']} | {s['approach_stop']} ({100 * s['approach_stop'] / s['n']:.0f}%) "
                  f"| {s['retreat_stop']} | {s['median_moved']:.1f} | {s['under_1cm']} | {s['neighbours_moved']} "
                  f"| {early} | {s['sim_s']:.2f} | {s['wall_s']:.2f} |")
    if len(variants) == 2:
        print("\nSame cases, both runs made the stroke (no force stop): how much the pushed object's "
              "displacement differs between them (cm)")
        print("| kind | cases | median difference | 90th percentile | differ by > 2 cm |")
        print("|---|---|---|---|---|")
        (_, before), (_, after) = variants.items()
        for kind in ("push", "tap", "exploration push"):
            diffs = [math.hypot(a["displ"][0] - b["displ"][0], a["displ"][1] - b["displ"][1])
                     for c, b, a in zip(cases, before, after)
                     if c["kind"] == kind and "displ" in a and "displ" in b
                     and not a["force_stop"] and not b["force_stop"]]
            if diffs:
                diffs.sort()
                p90 = diffs[min(len(diffs) - 1, int(round(0.9 * (len(diffs) - 1))))]
                print(f"| {kind} | {len(diffs)} | {statistics.median(diffs):.2f} | {p90:.2f} "
                      f"| {sum(d > 2.0 for d in diffs)} |")
    print("\nUnit actions on one sprism_a alone: (displX, displY) cm")
    print("| action | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for i, c in enumerate(cases):
        if c["kind"] == "unit":
            cells = []
            for results in variants.values():
                r = results[i]
                cells.append(r.get("error", "")[:60] if r["phase"] == "error" else
                             f"({r['displ'][0]:+.1f}, {r['displ'][1]:+.1f})"
                             + (f" stop: {r['force_stop']}" if r["force_stop"] else "")
                             + "".join(f"; {n}" for n in r["notes"]))
            print(f"| `{c['action']}` {c['name'][5:]} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps({"cases": cases, "results": variants}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
