"""Where the neighbours stood that moved when the model said they would stay: a table by action kind.

    .venv/bin/python benchmarks/unpredicted_neighbours.py eval/physics eval/physics_seed1 [...]

Offline, from the folders' episode records (episodes.jsonl, scenes.json): every object other than
the one acted on that the estimator noted as moved where the model did not predict it (the notes of
the step after the action, as benchmarks/eval_failures.py reads them), placed by its true centre before
the action relative to the acted-on object's (along the stroke, across it) and the two footprints
(yaw 0, transition.dc's footprint/2):

- behind: not ahead along the stroke;
- in the path, face on: ahead, and one centre lies across the other's face (transition.dc's
  ahead/2 carries it along);
- in the path, corner: ahead, footprints overlapping across the stroke, neither centre across the
  other's face (left to the learned clauses);
- beside, under the paddle: clear of the path, but its footprint reaches into the paddle's span
  across the stroke (a tap's level paddle: 11 cm on the robot's side of the object's centre to
  4 cm on the far side, forward kinematics; a push's: transition.dc's paddle_span/3);
- beside, touching a mover: clear of the path and of the paddle, but within 1 cm of another
  object that also moved (> 1.5 cm) in that step: pushed on by it (a chain of contacts);
- beside, other: none of these.

The same event seen in several folders (the same scene, state and action: a re-run at other code
or seed) counts once. Each row gives the count, how many were in failed episodes, and the median
distance moved (cm, truth).
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

from relaff_drake.actions import parse_action
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.estimator import unpredicted_object  # the estimator's notes, read back

from eval_failures import MOVED_CM  # benchmarks/eval_failures.py: what counts as moved

FOOTPRINT = {"sprism": (4.0, 8.5), "bprism": (4.0, 15.25), "lbar": (27.0, 6.0)}  # transition.dc
TAP_PADDLE_ACROSS_CM = (-11.0, 4.0)  # table y from the object's centre, both arms
PUSH_PADDLE_ACROSS_CM = {"right": (-11.0, 3.0), "left": (-3.0, 11.0), "both": (-15.0, 15.0)}  # table x
TOUCHING_CM = 1.0

KINDS = ("behind", "in the path, face on", "in the path, corner", "beside, under the paddle",
         "beside, touching a mover", "beside, other")


def _gap_cm(a, fa, b, fb) -> float:
    """The larger of the x and y gaps between two yaw-0 footprints (negative: they overlap)."""
    return max(abs(a[0] - b[0]) - (fa[0] + fb[0]) / 2, abs(a[1] - b[1]) - (fa[1] + fb[1]) / 2)


def where(action, main, other, f_main, f_other, movers) -> str:
    """The class of KINDS of ``other`` (true centre before, cm) for ``action`` on ``main``."""
    ux, uy = action.direction
    dx, dy = other[0] - main[0], other[1] - main[1]
    along = dx * ux + dy * uy
    # across the stroke: table y for a tap, table x for a push; footprint sizes along that axis
    across, w_main, w_other = (dy, f_main[1], f_other[1]) if action.kind == "tap" else (dx, f_main[0], f_other[0])
    if along <= 0:
        return "behind"
    if abs(across) < (w_main + w_other) / 2:
        return "in the path, face on" if abs(across) < max(w_main, w_other) / 2 else "in the path, corner"
    lo, hi = TAP_PADDLE_ACROSS_CM if action.kind == "tap" else PUSH_PADDLE_ACROSS_CM[action.arm]
    if across - w_other / 2 < hi and across + w_other / 2 > lo:
        return "beside, under the paddle"
    if any(_gap_cm(other, f_other, p, fp) < TOUCHING_CM for p, fp in movers):
        return "beside, touching a mover"
    return "beside, other"


def events(folders: list[Path]):
    """(action kind, class, moved cm, episode failed) of every unpredicted neighbour move, once each."""
    seen = set()
    for folder in folders:
        scenes = {s["name"]: s for s in json.loads((folder / "scenes.json").read_text())}
        for line in (folder / "episodes.jsonl").read_text().splitlines():
            e = json.loads(line)
            shapes = {o["id"]: CATALOGUE[o["model"]].shape for o in scenes[e["name"]]["objects"]}
            for step, after in zip(e["steps"], e["steps"][1:]):
                if not step.get("action"):
                    continue
                action = parse_action(step["action"])
                before, now = step["truth"], after["truth"]
                moved = {o: math.hypot(now[o][0] - before[o][0], now[o][1] - before[o][1]) for o in before}
                for note in after["belief"].get("notes", []):
                    oid = unpredicted_object(note)
                    if oid is None or oid == action.obj or moved[oid] <= MOVED_CM:
                        continue
                    key = (e["name"], step["action"], oid, tuple((o, tuple(c)) for o, c in sorted(before.items())))
                    if key in seen:
                        continue
                    seen.add(key)
                    movers = [(before[p], FOOTPRINT[shapes[p]]) for p in before
                              if p not in (oid, action.obj) and moved[p] > MOVED_CM]
                    kind = where(action, before[action.obj], before[oid], FOOTPRINT[shapes[action.obj]],
                                 FOOTPRINT[shapes[oid]], movers)
                    yield action.kind, kind, moved[oid], not e["success"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="relaff eval result folders")
    args = ap.parse_args(argv)
    rows = defaultdict(list)
    for action_kind, kind, moved, failed in events(args.folders):
        rows[action_kind, kind].append((moved, failed))
    total = sum(len(v) for v in rows.values())
    print(f"{total} unpredicted neighbour moves (> {MOVED_CM} cm), each once, in {len(args.folders)} folder(s)\n")
    print("| action | where the neighbour stood | moves | in failed episodes | median moved (cm) |")
    print("|---|---|---|---|---|")
    for action_kind in ("tap", "push"):
        for kind in KINDS:
            v = rows.get((action_kind, kind), [])
            if v:
                moved = sorted(m for m, _ in v)
                median = moved[len(moved) // 2] if len(moved) % 2 else (moved[len(moved) // 2 - 1] + moved[len(moved) // 2]) / 2
                print(f"| {action_kind} | {kind} | {len(v)} | {sum(f for _, f in v)} | {median:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
