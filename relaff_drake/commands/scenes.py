"""`relaff scenes`: write a scene list of starting configurations for the evaluation."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from relaff_drake.errors import UserError


def _int_list(text: str, what: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"{what}: expected comma-separated integers, got {text!r}") from None
    if len(set(values)) != len(values):
        raise UserError(f"{what}: {text!r} repeats a value")
    return values


def load_arm_reach():
    """`arm_reach` on the IK reachability maps of planning/reachability.py (``--reachable``).

    Raises:
        UserError: planning.reachability cannot be imported, or the maps are not built.
    """
    from functools import partial

    from relaff_drake.evaluation.scenegen import arm_reach

    try:
        from planning.reachability import MapsMissing, load_maps, reachable
    except ImportError as e:
        raise UserError(f"--reachable needs planning.reachability ({e})") from None
    try:
        maps = load_maps()
    except MapsMissing as e:
        raise UserError(f"--reachable: {e}") from None
    return arm_reach(partial(reachable, maps=maps))


def add_arguments(parser) -> None:
    parser.add_argument("--goals", default="1,2,3,4", help="goals 1-4, comma-separated (default 1,2,3,4)")
    parser.add_argument("--objects", default="2,3,6", help="numbers of objects per scene (default 2,3,6)")
    parser.add_argument("--configs", type=int, default=10, help="configurations per goal and number of objects")
    parser.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same list")
    parser.add_argument("--max-actions", type=int, default=4,
                        help="action budget a person must be able to solve each scene within (default 4)")
    parser.add_argument("--shapes", default="sprism,bprism", help="shapes to draw (default sprism,bprism)")
    parser.add_argument("--reachable", action="store_true",
                        help="keep only scenes whose every object some arm can reach (needs the IK reachability maps)")
    parser.add_argument("--out", required=True, help="the scene list to write (JSON)")


def run(args) -> int:
    from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes
    from relaff_drake.scene import load_scene_list, save_scene_list

    spec = GenerationSpec(goals=_int_list(args.goals, "--goals"), objects=_int_list(args.objects, "--objects"),
                          configs=args.configs, seed=args.seed, max_actions=args.max_actions,
                          shapes=tuple(s.strip() for s in args.shapes.split(",")))
    made = generate_scenes(spec, load_arm_reach() if args.reachable else None)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_scene_list([s for s, _ in made], out)
    load_scene_list(out)  # what we wrote reads back under the contract
    counts = defaultdict(list)
    for scene, k in made:
        counts[(scene.goal, len(scene.objects))].append(k)
    print(f"wrote {len(made)} scenes to {out} (seed {spec.seed})")
    print("goal  objects  scenes  actions a person needs (idealised): mean [min-max]")
    for (g, n), ks in sorted(counts.items()):
        print(f"{g:>4}  {n:>7}  {len(ks):>6}  {sum(ks) / len(ks):.1f} [{min(ks)}-{max(ks)}]")
    return 0
