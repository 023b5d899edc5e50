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

`--stroke-sd CM` judges with models/affordances/idealised_hand.dc, its strokes scattered N(0, CM^2)
along and across (the file's own is 0.77 cm, the robot's when the list was drawn; it prints the
shipped program's; `--model
models/affordances/idealised.dc` is the exact hand): how many scenes of a list count on a move a
few millimetres from a neighbour or from a goal's line, for a hand of each precision.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import re
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

from relaff_drake.commands.scenes import load_solvable
from relaff_drake.errors import UserError
from relaff_drake.scene import load_scene_list

AFFORDANCES = Path(__file__).resolve().parents[1] / "models" / "affordances"
HAND_JUDGE = AFFORDANCES / "idealised_hand.dc"
HAND_VAR = "stroke_var(0.6)."  # idealised_hand.dc's stroke variance, cm^2 (sd 0.77 cm)
# how `relaff learn` comments a fitted clause of the acted-on object (the left arm's are mirrors)
FITTED_MAIN = re.compile(r"% displ[XY] of the main (sprism|bprism): n=(\d+), \d+ parameters, ML fit, "
                         r"residual sd ([\d.]+) cm")


def robot_stroke_sd(program: Path = AFFORDANCES / "default.dc") -> tuple[float, int]:
    """The n-weighted root mean square of a learned program's residual sds of the acted-on prism,
    over its fitted clauses (every action, both axes), and how many clauses: the robot's stroke
    precision that idealised_hand.dc takes."""
    fits = [(int(n), float(sd)) for _, n, sd in FITTED_MAIN.findall(program.read_text())]
    if not fits:
        raise UserError(f"{program}: no fitted clause of an acted-on prism (comments '{FITTED_MAIN.pattern}')")
    return math.sqrt(sum(n * sd ** 2 for n, sd in fits) / sum(n for n, _ in fits)), len(fits)


def hand_judge(stroke_sd_cm: float, folder: Path) -> Path:
    """idealised_hand.dc with its strokes scattered N(0, sd^2) instead, written to ``folder`` (its
    includes made absolute, so that they still find models/affordances)."""
    text = HAND_JUDGE.read_text()
    if text.count(HAND_VAR) != 1 or text.count(":- include('") != 2:
        raise UserError(f"{HAND_JUDGE}: --stroke-sd expects one fact {HAND_VAR} and two includes "
                        "(benchmarks/solvable_share.py HAND_VAR); update them together")
    text = text.replace(HAND_VAR, f"stroke_var({stroke_sd_cm ** 2:g}).")
    text = text.replace(":- include('", f":- include('{AFFORDANCES}/")
    out = folder / f"idealised_hand_sd{stroke_sd_cm:g}.dc"
    out.write_text(text)
    return out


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
    ap.add_argument("--stroke-sd", type=float, default=None, metavar="CM",
                    help="judge with models/affordances/idealised_hand.dc, its acted-on box ending N(0, CM^2) off "
                         "the stroke's end, along and across it (instead of --model)")
    ap.add_argument("--results", type=Path, nargs="*", default=[],
                    help="relaff eval folders run on this list: their successes per band")
    args = ap.parse_args(argv)
    if args.stroke_sd is None:
        return report(args, args.model)
    if args.model is not None:
        ap.error("--stroke-sd judges with a variant of idealised_hand.dc; leave out --model")
    if not args.stroke_sd > 0:
        ap.error(f"--stroke-sd must be more than 0 cm, got {args.stroke_sd}")
    sd, clauses = robot_stroke_sd()
    print(f"the robot's stroke sd (models/affordances/default.dc, {clauses} fitted clauses of the acted-on prism, "
          f"n-weighted RMS): {sd:.2f} cm\n")
    with tempfile.TemporaryDirectory() as folder:
        return report(args, str(hand_judge(args.stroke_sd, Path(folder))))


def report(args, model: str | None) -> int:
    """Judge every scene of args.scenes with ``model`` and print the tables."""
    thresholds = sorted(args.thresholds, reverse=True)
    scenes = load_scene_list(args.scenes)
    t0 = time.monotonic()
    band = {}  # scene name -> index of the highest threshold it passes (len(thresholds): none)
    passed, total = collections.Counter(), collections.Counter()
    for t_index, threshold in enumerate(thresholds):
        solvable = load_solvable(SimpleNamespace(seed=args.seed, max_actions=args.max_actions), model, threshold,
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
    judge = (f"idealised_hand.dc, strokes N(0, {args.stroke_sd:g}^2 cm^2)" if args.stroke_sd
             else model or "the shipped program")
    start = f"a belief of sd {args.belief_sd:g} cm around each centre" if args.belief_sd else "the exact scene"
    print(f"{args.scenes}: plans of <= {args.max_actions} actions on {judge}, "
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
