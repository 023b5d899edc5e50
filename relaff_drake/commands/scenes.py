"""`relaff scenes`: write a scene list of starting configurations for the evaluation."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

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


# --solvable: samples per candidate sequence; enough that p >= 0.8 is not one lucky draw
SOLVABLE_SAMPLES = 16
# load_solvable's belief (belief_sd_cm > 0): this many start particles.
BELIEF_PARTICLES = 1000


def load_solvable(spec, model: str | None, threshold: float, belief_sd_cm: float = 0.0):
    """The robot-solvability test of ``--solvable``: an open-loop search on the learned program, with
    the robot's action spaces, for a plan of at most ``spec.max_actions`` actions that reaches the
    goal with probability >= ``threshold`` (planning/sequence_search.py). Seeded per scene name, so
    the same list comes out every time.

    With ``belief_sd_cm`` > 0 the search starts from a belief like the robot's instead of the
    scene's exact coordinates: BELIEF_PARTICLES particles with every centre drawn N(truth, sd^2)
    (``relaff scenes --solvable-belief-sd``, benchmarks/solvable_share.py --belief-sd).

    Raises:
        UserError: planning cannot be imported, or the model or the maps are missing.
    """
    import zlib

    try:
        from planning.domain import build_domain, model_path
        from planning.goals import load_goal
        from planning.sequence_search import shortest_plan
    except ImportError as e:
        raise UserError(f"--solvable needs the planning package ({e})") from None
    model_file = model_path(model)
    goals = {}

    def solvable(scene) -> bool:
        goal = goals.setdefault(scene.goal, load_goal(scene.goal))
        domain = build_domain(scene, goal, model_file)
        key = zlib.crc32(scene.name.encode())
        rng = np.random.default_rng([spec.seed, key])
        start = None
        if belief_sd_cm > 0:  # its own stream, so the search's draws are those of the exact scene's
            start = _belief(domain, scene, belief_sd_cm, np.random.default_rng([spec.seed, key, 1]))
        found = shortest_plan(domain, start, depth=spec.max_actions, samples=SOLVABLE_SAMPLES, threshold=threshold,
                              rng=rng)
        return found.sequence is not None

    return solvable


def _belief(domain, scene, sd_cm: float, rng):
    """BELIEF_PARTICLES particles around the scene's centres, each coordinate N(centre, sd_cm^2)."""
    from planning.model_world import coordinate_rows

    rows = coordinate_rows(domain)
    ps = domain.engine.prior(BELIEF_PARTICLES, rng)
    for o in scene.objects:
        for row, v in zip(rows[o.id], (o.x, o.y)):
            ps.value[row] = v + sd_cm * rng.standard_normal(BELIEF_PARTICLES)
    return ps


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
    parser.add_argument("--solvable", action="store_true",
                        help="keep only scenes the robot has a plan for within --max-actions: an open-loop search with "
                             "the IK action spaces on --model (implies --reachable)")
    parser.add_argument("--solvable-p", type=float, default=0.8, metavar="P",
                        help="--solvable: the probability the robot's best plan must reach the goal with (default 0.8: "
                             "a scene a person would set as solvable, not one that takes luck)")
    parser.add_argument("--solvable-belief-sd", type=float, default=0.0, metavar="CM",
                        help="--solvable: search from a belief like the robot's, every centre N(truth, CM^2), instead "
                             "of the exact scene (default 0; the stereo belief's sd is about 0.25): a plan that needs "
                             "an action at the very edge of an arm's reach then does not count")
    parser.add_argument("--model", default=None,
                        help="the affordance program --solvable searches with (default: the learned "
                             "models/affordances/default.dc; models/affordances/idealised.dc: every action does exactly "
                             "what it says, so the robot's model does not judge its own scenes)")
    parser.add_argument("--out", required=True, help="the scene list to write (JSON)")


def run(args) -> int:
    from relaff_drake.commands._output import prepare_output
    from relaff_drake.evaluation.scenegen import GenerationSpec, generate_scenes
    from relaff_drake.scene import load_scene_list, save_scene_list

    spec = GenerationSpec(goals=_int_list(args.goals, "--goals"), objects=_int_list(args.objects, "--objects"),
                          configs=args.configs, seed=args.seed, max_actions=args.max_actions,
                          shapes=tuple(s.strip() for s in args.shapes.split(",")))
    if not 0.0 < args.solvable_p <= 1.0:
        raise UserError(f"--solvable-p must be in (0, 1], got {args.solvable_p}")
    if not args.solvable_belief_sd >= 0.0:
        raise UserError(f"--solvable-belief-sd must be 0 or more (cm), got {args.solvable_belief_sd}")
    out = prepare_output(args.out, "--out")  # before the draws, which --solvable makes take minutes
    reach = load_arm_reach() if args.reachable or args.solvable else None
    solvable = load_solvable(spec, args.model, args.solvable_p, args.solvable_belief_sd) if args.solvable else None
    made = generate_scenes(spec, reach, solvable, progress=solvable is not None)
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
