"""Why closed-loop episodes failed: a table per `relaff eval` result folder, from its episode records.

    .venv/bin/python benchmarks/eval_failures.py eval/physics eval/physics_flat [...]

For each folder (its episodes.jsonl; notes as the AffordanceStateEstimator writes them):
- episodes, successes, and how the failures stopped (budget, a wrong "goal", no applicable action);
- the steps whose stroke never happened or was cut short: not executed (the executor's IK refused),
  stopped by the force trigger on the approach, cut short by the arm's reach, planned with no way
  down that keeps off the neighbours (motor_skills.NO_CLEAR_DESCENT, noted since ab24c3b); and how
  many failed and successful episodes had at least one approach stop;
- the effects the model did not predict (the estimator's "did not predict" notes), of the object
  acted on and of the others, and of the others how many moved (> 1.5 cm in truth) while the model
  says a non-interacting object stays put;
- where the records keep the true yaws (since session 11), how many failed and successful episodes
  had a box turned more than TURNED_DEG from square at some decision, and where they keep the
  tilts (since session 13), how many had a box tipped over (leaning more than TIPPED_DEG);
- with two folders or more, how many episodes of each took the same actions as in the first folder
  and ended the same way (success or not): a re-run of the same command at other code;
- with --beliefs, how the estimator's beliefs sat: the median effective sample after an action by
  number of objects, and how far each seen object's belief ended from its sighting where the effect
  was predicted (median, 99th percentile, the count beyond 0.5 cm, of which with a sighting sd
  under 1 cm).
Nothing is simulated; it reads the records only (their notes as diagrams/estimator_system.py
writes them).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from diagrams.estimator_system import executed_note, force_stop_note, not_executed_note
from planning.motor_skills import NO_CLEAR_DESCENT, STROKE_CUT_SHORT
from relaff_drake.actions import parse_action
from relaff_drake.estimator import unpredicted_object

MOVED_CM = 1.5


def unpredicted(before: dict, after: dict, main: str) -> tuple[bool, list[bool]]:
    """The effects of the action between two recorded steps that the model did not predict (the
    estimator's notes in ``after``): whether one was of the object acted on (``main``), and for each
    other object with one whether it moved (> MOVED_CM in truth) rather than staying put."""
    on_main, others = False, []
    for note in after["belief"]["notes"]:
        oid = unpredicted_object(note)
        if oid is None:
            continue
        if oid == main:
            on_main = True
        else:
            t0, t1 = before["truth"][oid], after["truth"][oid]
            others.append(math.hypot(t1[0] - t0[0], t1[1] - t0[1]) > MOVED_CM)
    return on_main, others


# A box turned further than this from square (yaw 0 or 180) at a decision: the program's footprints
# (transition.dc's footprint/3, at yaw 0) no longer describe it.
TURNED_DEG = 20.0
# A box leaning further than this from upright has tipped over (records keep the tilt since session 13).
TIPPED_DEG = 30.0


def turn_from_square_deg(yaw_deg: float) -> float:
    """How far a box is turned from the square placement the program assumes, degrees (0-90)."""
    return abs((yaw_deg + 90.0) % 180.0 - 90.0)


def analyse(folder: Path) -> Counter:
    c: Counter = Counter()
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        e = json.loads(line)
        c["episodes"] += 1
        c["success"] += bool(e["success"])
        if not e["success"]:
            c[f"failed: {e.get('stop_reason')}"] += 1
        steps = e.get("steps") or []
        stopped_episode = False
        if any("truth_yaw_deg" in st for st in steps):
            c["episodes with true yaws"] += 1
            yaws = [y for st in steps for y in st.get("truth_yaw_deg", {}).values()]
            if any(turn_from_square_deg(y) > TURNED_DEG for y in yaws):
                c["successful episodes with a box turned" if e["success"] else "failed episodes with a box turned"] += 1
        if any(t > TIPPED_DEG for st in steps for t in st.get("truth_tilt_deg", {}).values()):
            c["successful episodes with a box tipped over" if e["success"] else "failed episodes with a box tipped over"] += 1
        for before, after in zip(steps, steps[1:]):
            action = before.get("action")
            if not action:
                continue
            main = parse_action(action).obj
            notes = after["belief"]["notes"]
            c["actions"] += 1
            c["not executed"] += any(n.startswith(not_executed_note(action, "")) for n in notes)
            stop = executed_note(action, force_stop_note("approach")) in notes
            c["stopped on the approach"] += stop
            stopped_episode |= stop
            c["cut short by reach"] += executed_note(action, STROKE_CUT_SHORT) in notes
            c["planned with no clear way down"] += executed_note(action, NO_CLEAR_DESCENT) in notes
            on_main, others = unpredicted(before, after, main)
            c["unpredicted: the object acted on"] += on_main
            c["unpredicted: another object that moved"] += sum(others)
            c["unpredicted: another object, still"] += len(others) - sum(others)
        if stopped_episode:
            c["failed episodes with an approach stop" if not e["success"] else
              "successful episodes with an approach stop"] += 1
    return c


def beliefs(folder: Path) -> dict:
    ess: dict = {}
    offsets, precise = [], []
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        e = json.loads(line)
        for step in (e.get("steps") or [])[1:]:
            b = step["belief"]
            ess.setdefault(e["objects"], []).append(b["ess"])
            for o in b["objects"]:
                if o["seen"] and o.get("effect_pvalue") is not None and o["effect_pvalue"] >= 0.01:
                    d = math.hypot(o["x"] - o["seen_x"], o["y"] - o["seen_y"])
                    offsets.append(d)
                    precise.append(o["seen_sigma"] < 1.0)
    off = np.array(offsets)
    far = off > 0.5
    out = {f"median effective sample, {n} objects": f"{np.median(v):.0f}" for n, v in sorted(ess.items())}
    out.update({"beliefs of seen objects (predicted effects)": str(off.size),
                "belief to sighting, median cm": f"{np.median(off):.2f}",
                "belief to sighting, 99th percentile cm": f"{np.quantile(off, 0.99):.2f}",
                "beyond 0.5 cm": str(int(far.sum())),
                "beyond 0.5 cm with a sighting sd < 1 cm": str(int((far & np.array(precise)).sum()))})
    return out


ROWS = ["episodes", "success", "failed: budget", "failed: goal", "failed: no applicable action",
        "failed: objects not seen", "actions", "not executed", "stopped on the approach", "cut short by reach",
        "planned with no clear way down",
        "failed episodes with an approach stop", "successful episodes with an approach stop",
        "unpredicted: the object acted on", "unpredicted: another object that moved",
        "unpredicted: another object, still", "failed episodes with a box turned",
        "successful episodes with a box turned", "failed episodes with a box tipped over",
        "successful episodes with a box tipped over"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="relaff eval result folders (with episodes.jsonl)")
    ap.add_argument("--beliefs", action="store_true", help="also tabulate the estimator's beliefs (physics runs)")
    args = ap.parse_args(argv)
    for f in args.folders:
        if not (f / "episodes.jsonl").is_file():
            print(f"{f}: no episodes.jsonl (not a relaff eval result folder)", file=sys.stderr)
            return 2
        first = json.loads((f / "episodes.jsonl").read_text().splitlines()[0])
        if "belief" not in ((first.get("steps") or [{}])[0]):
            print(f"{f}: its episode records have no estimator beliefs (a model-world run?); this table "
                  "reads the physics loop's", file=sys.stderr)
            return 2
    counts = [analyse(f) for f in args.folders]
    print("| | " + " | ".join(str(f) for f in args.folders) + " |")
    print("|---|" + "---|" * len(args.folders))
    for row in ROWS:
        if any(c[row] for c in counts) or row in ("episodes", "success"):
            turned_row = row.endswith("with a box turned")  # "-": records without the true yaws
            print(f"| {row} | " + " | ".join(str(c[row]) if c["episodes with true yaws"] or not turned_row else "-"
                                            for c in counts) + " |")
    if len(args.folders) > 1:
        runs = [{e["name"]: e for e in map(json.loads, (f / "episodes.jsonl").read_text().splitlines())}
                for f in args.folders]
        for row, same in (("same actions as the first", lambda a, b: a["actions"] == b["actions"]),
                          ("same outcome as the first", lambda a, b: a["success"] == b["success"])):
            cells = ["-"] + [str(sum(n in r and same(runs[0][n], r[n]) for n in runs[0])) for r in runs[1:]]
            print(f"| {row} | " + " | ".join(cells) + " |")
    if args.beliefs:
        tables = [beliefs(f) for f in args.folders]
        print("\n| | " + " | ".join(str(f) for f in args.folders) + " |")
        print("|---|" + "---|" * len(args.folders))
        for row in dict.fromkeys(r for t in tables for r in t):
            print(f"| {row} | " + " | ".join(t.get(row, "-") for t in tables) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
