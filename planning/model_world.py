"""The paper's "perfect world" (section 6.3): the closed loop with the world replaced by the learned
program itself. Each executed action's effect is one sample of the program's own transition model,
and the robot sees the true coordinates (full observability), so the loop fails only where the
planner does. `relaff eval --world model` runs this episode function:

    run_episode(scene, goal, options) -> dict      (the record of relaff_drake/evaluation/records.py)

Faults (`--faults`) that make sense here are applied to what the robot sees, through the methods of
relaff_drake/evaluation/faults.py that the physics loop's PerceptionFaults system uses too (one
meaning in both worlds): ``perception-noise`` (Gaussian noise on every observed centre and size) and
``missed-detection`` (an object not seen keeps its last observed coordinates). ``friction`` and
``action-noise`` act on the physics and are refused.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from pathlib import Path

import numpy as np

from relaff_drake.dc import ParticleSet
from relaff_drake.estimator import LOOK_AGAIN_TRIES
from relaff_drake.evaluation.criteria import perception_ok as perception_within_tolerance
from relaff_drake.scene import Scene

from planning.domain import Domain, build_domain, model_path
from planning.goals import Goal, load_goal
from planning.planner import DEFAULT_EPISODES, DEFAULT_HORIZON, DEFAULT_PLANNER, plan_with


def coordinate_rows(domain: Domain) -> dict[str, tuple[int, int]]:
    """object id -> (row of coordX, row of coordY) in the engine's particle arrays."""
    index = {name: i for i, name in enumerate(domain.engine.state_text())}
    return {oid: (index[f"coordX({oid}):t"], index[f"coordY({oid}):t"]) for oid in domain.scene.ids}


def coordinates(domain: Domain, ps: ParticleSet, k: int = 0) -> dict[str, tuple[float, float]]:
    """The (x, y) cm of every object in particle ``k``."""
    return {oid: (float(ps.value[rx, k]), float(ps.value[ry, k]))
            for oid, (rx, ry) in coordinate_rows(domain).items()}


def with_coordinates(domain: Domain, ps: ParticleSet, coords: dict[str, tuple[float, float]]) -> ParticleSet:
    """A one-particle copy of ``ps``'s first particle with the objects moved to ``coords``."""
    out = ps.take(np.array([0]))
    for oid, (rx, ry) in coordinate_rows(domain).items():
        out.value[rx, 0], out.value[ry, 0] = coords[oid]
    return out


def _goal(goal) -> Goal:
    return goal if isinstance(goal, Goal) else load_goal(int(goal))


# Compiling a domain's plans takes seconds for six objects and a learned program (tens of ms per
# action plan), more than the episode itself. Episodes whose objects have the same ids and shapes
# share one domain: the program depends on nothing else, and an episode writes its own start
# coordinates into its start particle instead of reading the program's :0 facts.
_DOMAINS: OrderedDict = OrderedDict()
MAX_CACHED_DOMAINS = 8


def _file_key(path: Path) -> tuple:
    return (str(path.resolve()), path.stat().st_mtime_ns)


def episode_domain(scene: Scene, goal: Goal, model) -> Domain:
    """The (cached) planning domain for the objects of ``scene``."""
    path = model_path(model)
    key = (_file_key(path), _file_key(goal.path), tuple((o.id, o.shape) for o in scene.objects))
    domain = _DOMAINS.get(key)
    if domain is None:
        domain = build_domain(scene, goal, path)
        _DOMAINS[key] = domain
        if len(_DOMAINS) > MAX_CACHED_DOMAINS:
            _DOMAINS.popitem(last=False)
    _DOMAINS.move_to_end(key)
    return domain


def run_episode(scene: Scene, goal, options, *, model: str | Path | None = None,
                episodes: int = DEFAULT_EPISODES, horizon: int = DEFAULT_HORIZON) -> dict:
    """One closed-loop episode in the model world.

    Args:
        scene: the start configuration.
        goal: 1-4, or a planning.goals.Goal.
        options: a relaff_drake.evaluation.records.EpisodeOptions (seed, max_actions, faults); an
            ``options.model`` attribute, when present, names the affordance program.
        model: the affordance program (default: ``options.model``, else models/affordances/default.dc).
        episodes, horizon: the planner's N_e and d.
    Returns:
        The episode record: success, actions, motor_ok, perception_ok, plan_seconds,
        motor_ok_steps, perception_ok_steps, and per step the chosen action, its Q and p_goal; the
        reason the loop stopped ("goal", "budget", "no applicable action") and the final coordinates.
    """
    faults = options.faults
    if faults.friction_range or faults.action_noise_cm:
        raise ValueError("the model world has no physics: the faults friction and action-noise apply to "
                         "--world physics only")
    rng = np.random.default_rng(options.seed)
    domain = episode_domain(scene, _goal(goal), model or getattr(options, "model", None))
    eng = domain.engine
    # the world's state: one particle, at this scene's coordinates (the domain may be another scene's)
    truth = with_coordinates(domain, eng.prior(1, rng), {o.id: (o.x, o.y) for o in scene.objects})
    seen = coordinates(domain, truth)
    sizes = {o.id: np.array(o.size_cm) for o in scene.objects}
    actions, plan_seconds, steps, perception_steps = [], [], [], []
    reason = "budget"
    while True:
        true_xy = coordinates(domain, truth)
        snapshot = {}
        # after an action a missed object is looked for again, as the physics loop's estimator does
        # (before the first action one missed keeps the scene's coordinates)
        looks = 1 + (LOOK_AGAIN_TRIES if actions else 0)
        for oid, xy in true_xy.items():  # what the robot sees (full observability unless faults)
            if any(faults.detected(rng) for _ in range(looks)):
                centre, size = faults.perturb_observation(xy, sizes[oid], rng)
                seen[oid] = (float(centre[0]), float(centre[1]))
                snapshot[oid] = (centre, size)
        perception_steps.append(perception_within_tolerance(
            snapshot, {oid: (np.array(xy), sizes[oid]) for oid, xy in true_xy.items()}))
        believed = with_coordinates(domain, truth, seen)
        if eng.holds(believed, domain.goal_query, rng)[0][0]:
            reason = "goal"
            break
        if len(actions) >= options.max_actions:
            break
        t0 = time.perf_counter()
        # the episodes never look past the budget (as the AffordancePlanner of the physics loop)
        result = plan_with(getattr(options, "planner", DEFAULT_PLANNER), domain, believed, episodes=episodes,
                           horizon=min(horizon, options.max_actions - len(actions)), rng=rng)
        plan_seconds.append(round(time.perf_counter() - t0, 6))
        if result.best is None:
            reason = "no applicable action"
            break
        steps.append({"action": result.best, "q": round(result.q[result.best], 4),
                      "p_goal": round(result.p_goal, 4), "applicable": len(result.q)})
        actions.append(result.best)
        truth = eng.step(truth, result.best, rng)  # the effect: a sample of the model itself
    success = bool(eng.holds(truth, domain.goal_query, rng)[0][0])
    return {"success": success, "actions": actions, "motor_ok": True, "perception_ok": all(perception_steps),
            "plan_seconds": plan_seconds, "motor_ok_steps": [True] * len(actions),
            "perception_ok_steps": perception_steps, "steps": steps, "stop_reason": reason,
            "final": {oid: [round(x, 3), round(y, 3)] for oid, (x, y) in coordinates(domain, truth).items()}}


# The harness refuses other faults before running anything (relaff_drake/evaluation/loops.py): the
# model world has no physics for friction or action noise to act on.
run_episode.supported_faults = {"perception_noise_cm", "missed_detection"}
