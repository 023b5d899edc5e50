"""How much of a scene list the robot itself can solve: the share that `relaff scenes --solvable` keeps.

    .venv/bin/python benchmarks/solvable_share.py eval/reachable.json [--threshold 0.8]

For every scene of the list, the open-loop search of `--solvable` (relaff_drake/commands/scenes.py:
load_solvable, the same samples and per-scene seed) on the shipped affordance program, with the
robot's action spaces, for a plan of at most --max-actions actions that reaches the goal with
probability >= --threshold. Prints, per goal and number of objects, how many scenes pass, and the
scenes that do not. Run on a list made without --solvable (e.g. `relaff scenes ... --reachable`),
it says how many of the scenes a person could set are ones the robot has a sure plan for.
"""

from __future__ import annotations

import argparse
import collections
import time
from types import SimpleNamespace

from relaff_drake.commands.scenes import load_solvable
from relaff_drake.scene import load_scene_list


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", help="a scene list (JSON array of scenes with goals)")
    ap.add_argument("--threshold", type=float, default=0.8, help="--solvable-p (default 0.8)")
    ap.add_argument("--max-actions", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0, help="the seed --solvable was (or would be) run with")
    args = ap.parse_args(argv)
    scenes = load_scene_list(args.scenes)
    solvable = load_solvable(SimpleNamespace(seed=args.seed, max_actions=args.max_actions), None, args.threshold)
    t0 = time.monotonic()
    passed, total, failing = collections.Counter(), collections.Counter(), []
    for s in scenes:
        cell = (s.goal, len(s.objects))
        total[cell] += 1
        if solvable(s):
            passed[cell] += 1
        else:
            failing.append(s.name)
    print(f"{args.scenes}: {sum(passed.values())}/{len(scenes)} scenes have a plan of <= {args.max_actions} "
          f"actions reaching the goal with p >= {args.threshold:g} ({time.monotonic() - t0:.0f} s)\n")
    print("| goal | objects | pass |")
    print("|---|---|---|")
    for cell in sorted(total):
        print(f"| {cell[0]} | {cell[1]} | {passed[cell]}/{total[cell]} |")
    print("\nnot passing: " + (", ".join(failing) or "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
