"""Starting configurations for the evaluation (issue 7, item 1): random scenes in the paper's
workspace in which the goal does not hold yet but that a person could solve within the action
budget.

"A person could solve it" is judged by an idealised count of actions (`estimate_actions`): each
action moves one object by exactly what the paper's repertoire offers (a tap 10 or 20 cm along x,
either way; a push 15 or 25 cm away from the robot), with no secondary effects and no reachability
limits. It is the count a person placing the objects by hand would make; the planner's real
difficulty shows in the evaluation itself.

That count ignores which arm reaches where, occlusion, and which way each arm taps, so some scenes
it accepts have no plan the robot could carry out (an object only the right arm reaches that must
move right). `relaff scenes --solvable` therefore also asks the robot's own domain: a scene is kept
only when an open-loop search on the learned program (planning/sequence_search.py) finds a sequence
within the budget that reaches the goal with probability >= --solvable-p (0.8, re-estimated on
fresh samples). With `--model models/affordances/idealised.dc` the search runs on the robot's
actions with their idealised effects (each moves its object exactly the stroke less the hand's
approach gap; a box struck face on is carried along, one struck on the corner carried or passed as
often as in exploration) instead of the learned ones: the scenes a person who knows the robot's
arms would set, judged without the model the evaluation tests. The hook is passed in by the command
layer, so this core module imports no upper layer.

Every scene is built as a docs/scene-format.md dict and validated by `relaff_drake.scene.parse_scene`
(on the table, no overlaps). Each configuration draws from its own generator seeded by
(seed, goal, objects, index), so asking for more configurations keeps the first ones unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from relaff_drake.catalogue import CATALOGUE, SHAPES, SHELF_Y_CM
from relaff_drake.errors import UserError
from relaff_drake.evaluation.goals import NEAR_CM, Placed, goal_holds
from relaff_drake.scene import GOALS, Scene, SceneObject, footprint_penetration, parse_scene

# The paper's workspace (section 6.3): centres are drawn in this box (cm, table frame).
WORKSPACE_X_CM = (-30.0, 30.0)
WORKSPACE_Y_CM = (20.0, 60.0)
TAP_CM = (10.0, 20.0)
PUSH_CM = (15.0, 25.0)
# A person leaves room between objects for a finger; footprints at least this far apart.
MIN_GAP_CM = 1.0
# Goals are met with this much to spare in the count, so a 1 cm error does not undo them.
MARGIN_CM = 2.0
MAX_TRIES = 20000


@dataclass(frozen=True)
class GenerationSpec:
    """What `generate_scenes` makes: every (goal, number of objects) cell gets `configs` scenes."""

    goals: tuple[int, ...] = (1, 2, 3, 4)
    objects: tuple[int, ...] = (2, 3, 6)
    configs: int = 10
    seed: int = 0
    max_actions: int = 4
    shapes: tuple[str, ...] = ("sprism", "bprism")

    def __post_init__(self):
        for g in self.goals:
            if g not in GOALS:
                raise UserError(f"goal {g!r} is not one of {list(GOALS)}")
        for n in self.objects:
            if not 2 <= n <= 18:
                raise UserError(f"number of objects {n!r} must be between 2 and 18 (the palette has 18 colours)")
        if self.configs < 1:
            raise UserError(f"--configs must be at least 1, got {self.configs}")
        if self.max_actions < 1:
            raise UserError(f"--max-actions must be at least 1, got {self.max_actions}")
        for s in self.shapes:
            if s not in SHAPES:
                raise UserError(f"unknown shape {s!r}; known shapes: {', '.join(SHAPES)}")
        if any(g >= 2 for g in self.goals) and not {"sprism", "bprism"} <= set(self.shapes):
            raise UserError("goals 2-4 need both 'sprism' and 'bprism' among the shapes")


def _sums(steps: tuple[float, ...], k: int) -> set[float]:
    """All relative displacements reachable by k moves, each +/- one of ``steps``."""
    out = {0.0}
    for _ in range(k):
        out = {s + sign * d for s in out for d in steps for sign in (1, -1)}
    return out


def _pair_near_actions(a: Placed, b: Placed, budget: int) -> int | None:
    """Fewest idealised actions (<= budget) bringing a and b within NEAR_CM - MARGIN_CM, else None.

    Taps on either object change the relative x by +/-10 or 20, pushes on either object the
    relative y by +/-15 or 25 (push the nearer one, or the farther one).
    """
    dx, dy = a.x - b.x, a.y - b.y
    target = NEAR_CM - MARGIN_CM
    for k in range(0, budget + 1):
        for kx in range(k + 1):
            xs, ys = _sums(TAP_CM, kx), _sums(PUSH_CM, k - kx)
            if any(math.hypot(dx + sx, dy + sy) < target for sx in xs for sy in ys):
                return k
    return None


def _moves(distance: float, step: float) -> int:
    """Actions of at most ``step`` cm needed to move ``distance`` cm (0 when distance <= 0)."""
    return 0 if distance <= 0 else math.ceil(distance / step)


def _shelf_pushes(o: Placed) -> int:
    return 0 if o.y > SHELF_Y_CM else _moves(SHELF_Y_CM + MARGIN_CM - o.y, max(PUSH_CM))


def _order_taps(objs: list[Placed]) -> int:
    """Fewest taps putting every sprism left of (greater x than) every bprism, over split lines."""
    s = [o.x for o in objs if o.shape == "sprism"]
    b = [o.x for o in objs if o.shape == "bprism"]
    if not s or not b or min(s) > max(b):
        return 0
    best = math.inf
    for t in np.arange(WORKSPACE_X_CM[0] - 20, WORKSPACE_X_CM[1] + 20.5, 0.5):
        half = MARGIN_CM / 2
        cost = sum(_moves(t + half - x, max(TAP_CM)) for x in s if x <= t + half - 1e-9)
        cost += sum(_moves(x - (t - half), max(TAP_CM)) for x in b if x >= t - half + 1e-9)
        best = min(best, cost)
    return int(best)


def estimate_actions(goal: int, objs: list[Placed], budget: int = 4) -> int | None:
    """The idealised number of actions a person needs for ``goal`` (0 if it holds), None if > budget."""
    if goal_holds(goal, objs):
        return 0
    if goal == 1:
        counts = [c for i, a in enumerate(objs) for b in objs[i + 1:]
                  if (c := _pair_near_actions(a, b, budget)) is not None]
        n = min(counts) if counts else None
    elif goal == 2:
        n = _order_taps(objs)
    elif goal == 3:
        n = math.inf
        for s in (o for o in objs if o.shape == "sprism"):
            for b in (o for o in objs if o.shape == "bprism"):
                taps = _moves(MARGIN_CM - (s.x - b.x), max(TAP_CM))
                n = min(n, _shelf_pushes(s) + _shelf_pushes(b) + taps)
        n = None if n == math.inf else int(n)
    else:
        n = sum(_shelf_pushes(o) for o in objs) + _order_taps(objs)
    return n if n is not None and n <= budget else None


def _pick_models(rng: np.random.Generator, goal: int, n: int, shapes: tuple[str, ...]) -> list[str]:
    """Models for n objects; goals 2-4 get at least one sprism and one bprism."""
    forced = ["sprism", "bprism"] if goal >= 2 else []
    chosen = forced + [shapes[i] for i in rng.integers(len(shapes), size=n - len(forced))]
    rng.shuffle(chosen)
    by_shape = {s: sorted(m for m, e in CATALOGUE.items() if e.shape == s) for s in shapes}
    return [by_shape[s][rng.integers(len(by_shape[s]))] for s in chosen]


def _separated(scene: Scene) -> bool:
    objs = scene.objects
    return all(footprint_penetration(a.footprint(), b.footprint()) <= -MIN_GAP_CM
               for i, a in enumerate(objs) for b in objs[i + 1:])


def generate_scene(goal: int, n: int, index: int, spec: GenerationSpec,
                   reach: Callable[[SceneObject], bool] | None = None,
                   solvable: Callable[[Scene], bool] | None = None) -> tuple[Scene, int]:
    """One starting configuration and its idealised action count.

    Args:
        reach: when given, every object must pass it (e.g. lie in some arm's action space).
        solvable: when given, the scene must pass it too (e.g. the robot has a plan within the
            budget with its own action spaces and the learned effects; checked last: it is the
            costly test).

    Raises:
        UserError: when no acceptable configuration was found in MAX_TRIES draws.
    """
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, goal, n, index]))
    name = f"g{goal}_n{n}_c{index:02d}"
    for _ in range(MAX_TRIES):
        models = _pick_models(rng, goal, n, spec.shapes)
        xs = rng.uniform(*WORKSPACE_X_CM, size=n)
        ys = rng.uniform(*WORKSPACE_Y_CM, size=n)
        objs = [Placed(CATALOGUE[m].shape, float(x), float(y)) for m, x, y in zip(models, xs, ys)]
        count = estimate_actions(goal, objs, spec.max_actions)
        if not count:  # 0: the goal already holds; None: beyond the budget
            continue
        data = {"frame": "table", "name": name, "goal": goal,
                "objects": [{"id": f"o{i + 1}", "model": m, "x": round(float(x), 1), "y": round(float(y), 1)}
                            for i, (m, x, y) in enumerate(zip(models, xs, ys))]}
        try:
            scene = parse_scene(data, name)
        except UserError:
            continue  # off the table or overlapping: draw again
        if not _separated(scene) or (reach is not None and not all(reach(o) for o in scene.objects)):
            continue
        # Rounding to 1 mm may change the goal at a boundary: recheck on the stored numbers.
        stored = [Placed(o.shape, o.x, o.y) for o in scene.objects]
        if estimate_actions(goal, stored, spec.max_actions) != count:
            continue
        if solvable is not None and not solvable(scene):
            continue
        return scene, count
    raise UserError(
        f"could not place {n} objects for goal {goal} within {spec.max_actions} actions "
        f"in {MAX_TRIES} draws (configuration {index}); try fewer objects or a larger --max-actions"
    )


def generate_scenes(spec: GenerationSpec, reach: Callable[[SceneObject], bool] | None = None,
                    solvable: Callable[[Scene], bool] | None = None,
                    progress: bool = False) -> list[tuple[Scene, int]]:
    """All scenes of ``spec`` (goal-major, then number of objects, then index) with their counts.
    ``progress``: a tqdm bar on stderr (worth it with ``solvable``, ~1-3 s a candidate)."""
    from tqdm import tqdm

    cells = [(g, n, c) for g in spec.goals for n in spec.objects for c in range(spec.configs)]
    return [generate_scene(g, n, c, spec, reach, solvable)
            for g, n, c in tqdm(cells, desc="scenes", unit="scene", disable=not progress)]


def arm_reach(reachable: Callable[..., bool]) -> Callable[[SceneObject], bool]:
    """An object passes when some arm can tap or push it the paper's shortest distance.

    Args:
        reachable: ``reachable(arm, kind, x, y, size_cm=, yaw_deg=)`` of the IK action spaces
            (planning.reachability.reachable with its maps; the command layer resolves it, so this
            core module imports no upper layer).
    """

    def ok(o: SceneObject) -> bool:
        return any(bool(reachable(arm, kind, o.x, o.y, size_cm=o.size_cm, yaw_deg=o.yaw_deg))
                   for kind, arms in (("tap", ("left", "right")), ("push", ("left", "right")))
                   for arm in arms)

    return ok
