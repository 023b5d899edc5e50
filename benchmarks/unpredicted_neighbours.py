"""Where the neighbours stood that moved when the model said they would stay: a table by action kind.

    .venv/bin/python benchmarks/unpredicted_neighbours.py eval/physics eval/physics_seed1 [...]

Offline, from the folders' episode records (episodes.jsonl, scenes.json): every object other than
the one acted on that the estimator noted as moved where the model did not predict it (the notes of
the step after the action, as benchmarks/eval_failures.py reads them), placed by its true centre before
the action relative to the acted-on object's (along the stroke, across it) and the two footprints
(yaw 0, transition.dc's footprint/3):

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

With --predicted, a second table checks the learned program on every box in the path of every
stroke that was made, and every box ahead of one in the path face on that it would strike in turn
(not only those noted as unpredicted, which would pick the misses): its
predicted travel along the stroke (transition.dc and the learned clauses, sampled from the true
centres before the action) beside the true travel, and how often the truth fell outside the
prediction's 10-90% range (20% if the program were calibrated). Rows split the boxes by whether
the struck or the striking box was turned more than 20 degrees from square, which the program's
footprints assume ("unknown": records written before the true yaws were, in session 11).

The same event seen in several folders (the same scene, state and action: a re-run at other code
or seed) counts once. Each row gives the count, how many were in failed episodes, and the median
distance moved (cm, truth).
"""

from __future__ import annotations

import argparse
import math
import zlib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from relaff_drake.actions import Action, parse_action
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.estimator import unpredicted_object  # the estimator's notes, read back
from relaff_drake.evaluation.records import read_records
from relaff_drake.scene import Scene, load_scene_list

from bench_contact import footprints, paddle_spans  # transition.dc's footprint/3 and paddle_span/3
from eval_failures import MOVED_CM, TURNED_DEG, turn_from_square_deg  # benchmarks/eval_failures.py

FOOTPRINT = footprints()
TAP_PADDLE_ACROSS_CM = (-11.0, 4.0)  # table y from the object's centre, both arms
PUSH_PADDLE_ACROSS_CM = paddle_spans()  # table x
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


@dataclass(frozen=True)
class Event:
    scene: Scene
    action: Action
    neighbour: str
    kind: str  # one of KINDS
    moved_cm: float
    failed: bool  # the episode failed
    before: dict  # true centres {id: [x, y]} before the action, cm
    after: dict
    yaw_deg: dict | None  # true yaws before the action (records since session 11), else None


def _action_steps(folders: list[Path]):
    """(episode record, scene, shapes by id, step, next step, action) for every recorded action."""
    for folder in folders:
        scenes = {s.name: s for s in load_scene_list(folder / "scenes.json")}
        for e in read_records(folder / "episodes.jsonl"):
            scene = scenes[e["name"]]
            shapes = {o.id: CATALOGUE[o.model].shape for o in scene.objects}
            for step, after in zip(e["steps"], e["steps"][1:]):
                if step.get("action"):
                    yield e, scene, shapes, step, after, parse_action(step["action"])


def _event_key(name: str, action: str, oid: str, before: dict) -> tuple:
    """The same scene, state, action and neighbour: one event, whichever run it recurs in."""
    return name, str(action), oid, tuple((o, tuple(c)) for o, c in sorted(before.items()))


def events(folders: list[Path]):
    """Every unpredicted neighbour move of the folders' records, once each (Event)."""
    seen = set()
    for e, scene, shapes, step, after, action in _action_steps(folders):
        before, now = step["truth"], after["truth"]
        moved = {o: math.hypot(now[o][0] - before[o][0], now[o][1] - before[o][1]) for o in before}
        for note in after["belief"].get("notes", []):
            oid = unpredicted_object(note)
            key = _event_key(e["name"], step["action"], oid, before)
            if oid is None or oid == action.obj or moved[oid] <= MOVED_CM or key in seen:
                continue
            seen.add(key)
            movers = [(before[p], FOOTPRINT[shapes[p]]) for p in before
                      if p not in (oid, action.obj) and moved[p] > MOVED_CM]
            kind = where(action, before[action.obj], before[oid], FOOTPRINT[shapes[action.obj]],
                         FOOTPRINT[shapes[oid]], movers)
            yield Event(scene, action, oid, kind, moved[oid], not e["success"], before, now,
                        step.get("truth_yaw_deg"))


# The stroke's notes that say it was not made as planned (planning/motor_skills.py, the executor).
NOT_MADE = ("was not executed", "stopped the approach", "stroke cut short")
# Boxes further ahead than this along the stroke are out of the longest stroke's reach (25 cm).
AHEAD_CM = 35.0


# A box clear of the stroke's path that lies face on ahead of a box that is in it, face on: where a
# struck box would strike it in turn. transition.dc carries only the struck box; a variant that
# carried this one too predicted worse (docs/benchmarks.md, session 12).
SECOND_LINK = "ahead of a box struck face on, face on"


def boxes_in_path(folders: list[Path]):
    """Every box in the path (KINDS 1-2) of every stroke that was made, and every box ahead of one
    struck face on (SECOND_LINK), once each (Event)."""
    seen = set()
    for e, scene, shapes, step, after, action in _action_steps(folders):
        if any(m in n for n in after["belief"]["notes"] for m in NOT_MADE):
            continue
        before, now = step["truth"], after["truth"]
        ux, uy = action.direction

        def kind_of(striker, oid):
            kind = where(action, before[striker], before[oid], FOOTPRINT[shapes[striker]], FOOTPRINT[shapes[oid]], [])
            ahead = (before[oid][0] - before[striker][0]) * ux + (before[oid][1] - before[striker][1]) * uy
            return kind if ahead <= AHEAD_CM else None

        def face_on(striker, oid):  # and both prisms, as transition.dc's keeps_line/2
            return kind_of(striker, oid) == KINDS[1] and "lbar" not in (shapes[striker], shapes[oid])

        kinds = {oid: kind_of(action.obj, oid) for oid in before if oid != action.obj}
        struck = [oid for oid in kinds if face_on(action.obj, oid)]
        for oid, kind in kinds.items():
            if kind not in KINDS[1:3]:
                kind = SECOND_LINK if any(face_on(s, oid) for s in struck if s != oid) else None
            key = _event_key(e["name"], step["action"], oid, before)
            if kind is None or key in seen:
                continue
            seen.add(key)
            yield Event(scene, action, oid, kind, 0.0, not e["success"], before, now, step.get("truth_yaw_deg"))


class Predictor:
    """The learned program's prediction of a neighbour's travel along the stroke, from the true
    centres before the action (N particles)."""

    def __init__(self, model: str | None, n: int = 2000, seed: int = 0):
        self.model, self.n, self.seed, self._domains = model, n, seed, {}

    def travel(self, ev: Event) -> np.ndarray:
        from planning.domain import build_domain
        from planning.goals import load_goal
        from planning.model_world import coordinate_rows

        # one domain per goal and objects (lists reuse scene names for other scenes)
        key = (ev.scene.goal, tuple((o.id, o.model) for o in ev.scene.objects))
        if key not in self._domains:
            self._domains[key] = build_domain(ev.scene, load_goal(ev.scene.goal), self.model,
                                              reachable=lambda *a: np.ones(np.shape(a[-1]), bool))
        domain = self._domains[key]
        rows = coordinate_rows(domain)
        # a generator of the event's own, so that its prediction does not depend on the other events read
        event = _event_key(ev.scene.name, ev.action, ev.neighbour, ev.before)
        rng = np.random.default_rng([self.seed, zlib.crc32(repr(event).encode())])
        ps = domain.engine.prior(self.n, rng)
        for oid, (x, y) in ev.before.items():
            ps.value[rows[oid][0]], ps.value[rows[oid][1]] = x, y
        nxt = domain.engine.step(ps, str(ev.action), rng)
        ux, uy = ev.action.direction
        (rx, ry), (x0, y0) = rows[ev.neighbour], ev.before[ev.neighbour]
        return (nxt.value[rx] - x0) * ux + (nxt.value[ry] - y0) * uy


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="relaff eval result folders")
    ap.add_argument("--predicted", action="store_true",
                    help="also the program's predicted travel of every box in the path against the true one")
    ap.add_argument("--model", default=None, help="the affordance program for --predicted (default: the learned one)")
    args = ap.parse_args(argv)
    found = list(events(args.folders))
    rows = defaultdict(list)
    for ev in found:
        rows[ev.action.kind, ev.kind].append(ev)
    print(f"{len(found)} unpredicted neighbour moves (> {MOVED_CM} cm), each once, in {len(args.folders)} folder(s)\n")
    print("| action | where the neighbour stood | moves | in failed episodes | median moved (cm) |")
    print("|---|---|---|---|---|")
    for action_kind in ("tap", "push"):
        for kind in KINDS:
            v = rows.get((action_kind, kind), [])
            if v:
                print(f"| {action_kind} | {kind} | {len(v)} | {sum(ev.failed for ev in v)} "
                      f"| {np.median([ev.moved_cm for ev in v]):.1f} |")
    if not args.predicted:
        return 0
    predictor = Predictor(args.model)
    table = defaultdict(list)
    for ev in boxes_in_path(args.folders):
        t = predictor.travel(ev)
        ux, uy = ev.action.direction
        true = (ev.after[ev.neighbour][0] - ev.before[ev.neighbour][0]) * ux + \
            (ev.after[ev.neighbour][1] - ev.before[ev.neighbour][1]) * uy
        lo, hi = np.percentile(t, [10, 90])
        if ev.yaw_deg is None:
            turned = "unknown"
        else:
            turn = max(turn_from_square_deg(ev.yaw_deg[o]) for o in (ev.action.obj, ev.neighbour))
            turned = "turned" if turn > TURNED_DEG else "square"
        table[ev.action.kind, ev.kind, turned].append((float(np.mean(t)), true, not lo <= true <= hi))
    print("\nEvery box in the path of a stroke that was made: travel along the stroke (cm), the program's "
          "prediction from the true centres before against the truth.\n")
    print("| action | where | boxes | predicted (mean) | true (mean) | predicted - true (mean) "
          "| more than 3 cm off | outside the 10-90% range |")
    print("|---|---|---|---|---|---|---|---|")
    for (action_kind, kind, turned), v in sorted(table.items()):
        pred, true = np.array([r[0] for r in v]), np.array([r[1] for r in v])
        outside = sum(r[2] for r in v)
        print(f"| {action_kind} | {kind}, {turned} | {len(v)} | {pred.mean():.1f} | {true.mean():.1f} "
              f"| {np.mean(pred - true):+.1f} | {int(np.sum(np.abs(pred - true) > 3))} "
              f"| {outside} ({100 * outside / len(v):.0f}%) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
