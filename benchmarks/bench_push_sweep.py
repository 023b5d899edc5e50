"""Which recorded pushes the applicability's sweeps/1 flags (the paddle would sweep a neighbour),
and whether those moved a neighbour the model did not predict.

    .venv/bin/python benchmarks/bench_push_sweep.py eval/physics [eval/physics_flat ...]

Offline, no physics: for every push of the folders' episode records (episodes.jsonl, scenes.json)
it asks planning/applicability.dc (sweeps(A):t, Domain.sweeping), on the believed centres the
planner had when it chose the push, whether the push sweeps a neighbour, and reads from the next
step's estimator notes whether another object then moved (> 1.5 cm in truth) where the model did
not predict it. The table counts pushes by (flagged, not) x (moved a neighbour, did not).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from planning.domain import build_domain
from planning.goals import load_goal
from relaff_drake.actions import parse_action
from relaff_drake.dc.parser import parse_single
from relaff_drake.scene import Scene, SceneObject, load_scene_list

from eval_failures import unpredicted  # benchmarks/eval_failures.py: the same reading of the notes



def everywhere(*args):
    return np.ones(np.shape(args[-1]), bool)


class Sweeps:
    """The default applicability's sweeps/1 on believed centres, one domain per (goal, objects) met."""

    def __init__(self):
        self._domains: dict = {}
        self._rng = np.random.default_rng(0)

    def sweeping(self, scene: Scene, goal: int, centres: dict[str, tuple[float, float]]) -> set[str]:
        key = (goal, tuple((o.id, o.model) for o in scene.objects))
        if key not in self._domains:
            self._domains[key] = build_domain(scene, load_goal(goal), reachable=everywhere)
        domain = self._domains[key]
        engine = domain.engine
        ps = engine.prior(1, self._rng)
        for oid, (x, y) in centres.items():
            for axis, v in (("coordX", x), ("coordY", y)):
                ps.value[engine.state_index[("c", parse_single(f"{axis}({oid})"))], 0] = v
        return {a for a, s in zip(domain.actions, domain.sweeping(ps, self._rng)) if s}


def analyse(folder: Path, rules: Sweeps) -> Counter:
    scenes = load_scene_list(folder / "scenes.json")
    c: Counter = Counter()
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        e = json.loads(line)
        scene = scenes[e["scene_index"]]
        for before, after in zip(e["steps"], e["steps"][1:]):
            action = before.get("action")
            if not action or not action.startswith("push("):
                continue
            main = parse_action(action).obj
            centres = {o["id"]: (o["x"], o["y"]) for o in before["belief"]["objects"]}
            believed = Scene(tuple(SceneObject(o.id, o.model, *centres[o.id], 0.0, o.color)
                                   for o in scene.objects))
            flagged = action in rules.sweeping(believed, scene.goal, centres)
            moved = any(unpredicted(before, after, main)[1])
            c[("flagged" if flagged else "not", "moved a neighbour" if moved else "did not")] += 1
    return c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="`relaff eval` result folders")
    args = ap.parse_args(argv)
    rules = Sweeps()
    total: Counter = Counter()
    print("| folder | pushes | flagged: moved a neighbour | flagged: did not | not flagged: moved a neighbour | not flagged: did not |")
    print("|---|---|---|---|---|---|")
    for folder in args.folders:
        c = analyse(folder, rules)
        total += c
        cells = [c[(k, m)] for k in ("flagged", "not") for m in ("moved a neighbour", "did not")]
        print(f"| {folder} | {sum(cells)} | " + " | ".join(str(v) for v in cells) + " |")
    if len(args.folders) > 1:
        cells = [total[(k, m)] for k in ("flagged", "not") for m in ("moved a neighbour", "did not")]
        print(f"| all | {sum(cells)} | " + " | ".join(str(v) for v in cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
