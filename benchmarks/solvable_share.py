"""How much of a scene list the robot itself can solve: the share that `relaff scenes --solvable` keeps.

    .venv/bin/python benchmarks/solvable_share.py eval/reachable.json --thresholds 0.8 0.1 \
        --results eval/model_reachable eval/physics_reachable

For every scene of the list, the open-loop search of `--solvable` (relaff_drake/commands/scenes.py:
load_solvable, the same samples and per-scene seed) on the shipped affordance program, with the
robot's action spaces, for a plan of at most --max-actions actions that reaches the goal with
probability >= each threshold. Prints, per goal and number of objects, how many scenes pass each
threshold, the scenes of each lower band and those that pass none by name (to run again with
`bench_search_variants.py --names`), and, for each `relaff eval` result folder of --results, the
episodes that reached the goal among the scenes of each band (passing the highest threshold; the
next one but not that; ...; none). Run on a list made without --solvable (e.g. `relaff scenes ...
--reachable`), it says how many of the scenes a person could set are ones the robot has a sure plan
for, and how the loop does on the others.
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path
from types import SimpleNamespace

from relaff_drake.commands.scenes import load_solvable
from relaff_drake.scene import load_scene_list


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", help="a scene list (JSON array of scenes with goals)")
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.8],
                    help="--solvable-p values, highest first (default 0.8)")
    ap.add_argument("--max-actions", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0, help="the seed --solvable was (or would be) run with")
    ap.add_argument("--model", default=None,
                    help="the program the search judges with, as relaff scenes --model (default: the shipped "
                         "models/affordances/default.dc; models/affordances/idealised.dc: a person's exact moves)")
    ap.add_argument("--belief-sd", type=float, default=0.0, metavar="CM",
                    help="judge from a belief like the robot's: every centre N(truth, CM^2) (default 0: the "
                         "exact scene, as --solvable does; the stereo belief's sd is about 0.25)")
    ap.add_argument("--results", type=Path, nargs="*", default=[],
                    help="relaff eval folders run on this list: their successes per band")
    args = ap.parse_args(argv)
    thresholds = sorted(args.thresholds, reverse=True)
    scenes = load_scene_list(args.scenes)
    t0 = time.monotonic()
    band = {}  # scene name -> index of the highest threshold it passes (len(thresholds): none)
    passed, total = collections.Counter(), collections.Counter()
    for t_index, threshold in enumerate(thresholds):
        solvable = load_solvable(SimpleNamespace(seed=args.seed, max_actions=args.max_actions), args.model, threshold,
                                 args.belief_sd)
        for s in scenes:
            if s.name in band:
                continue
            if solvable(s):
                band[s.name] = t_index
    for s in scenes:
        band.setdefault(s.name, len(thresholds))
        total[s.goal, len(s.objects)] += 1
        for t_index in range(len(thresholds)):
            passed[s.goal, len(s.objects), t_index] += band[s.name] <= t_index
    start = f"a belief of sd {args.belief_sd:g} cm around each centre" if args.belief_sd else "the exact scene"
    print(f"{args.scenes}: plans of <= {args.max_actions} actions on {args.model or 'the shipped program'}, "
          f"from {start} ({time.monotonic() - t0:.0f} s)\n")
    heads = [f"p >= {t:g}" for t in thresholds]
    print("| goal | objects | " + " | ".join(heads) + " |")
    print("|---|---|" + "---|" * len(heads))
    for goal, n in sorted(total):
        print(f"| {goal} | {n} | " + " | ".join(f"{passed[goal, n, i]}/{total[goal, n]}" for i in range(len(thresholds)))
              + " |")
    print("| all | | " + " | ".join(f"{sum(band[s.name] <= i for s in scenes)}/{len(scenes)}"
                                  for i in range(len(thresholds))) + " |")
    print("\npassing none: " + (", ".join(n for n, b in band.items() if b == len(thresholds)) or "-"))
    for t_index in range(1, len(thresholds)):  # the scenes of each lower band, to run again by name
        print(f"passing p >= {thresholds[t_index]:g} but not {thresholds[t_index - 1]:g}: "
              + (",".join(n for n, b in band.items() if b == t_index) or "-"))
    if args.results:
        names = [f"p >= {thresholds[0]:g}"] + [f"{lo:g} <= p < {hi:g}" for hi, lo in zip(thresholds, thresholds[1:])]
        names.append(f"p < {thresholds[-1]:g}")
        print("\n| run | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(names))
        for folder in args.results:
            records = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
            won, seen = collections.Counter(), collections.Counter()
            for r in records:
                seen[band[r["name"]]] += 1
                won[band[r["name"]]] += bool(r["success"])
            print(f"| `{folder}` | " + " | ".join(f"{won[b]}/{seen[b]}" for b in range(len(names))) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
