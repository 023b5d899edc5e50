"""Behavioural exploration (the paper's section 4.1): episodes, their outcomes as CSV rows, and the
resumable, parallel run. Knows no Drake: the simulator and the action spaces are passed in as
functions (the command layer resolves them: relaff_drake/commands/explore.py).

An episode places a pair of objects (main ``o1``, secondary ``o2``) and executes one random action
on the main object: tap(10|20) or push(15|25) with the right arm, or the two-arm push(15|25); the left
arm is learned by symmetry. Everything random in episode ``i`` of a run with seed ``s`` comes from
``numpy.random.default_rng([s, i])``, so the file is the same whatever the number of workers and
however often the run was interrupted and resumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from relaff_drake.actions import Action
from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.errors import UserError
from relaff_drake.learning import schema
from relaff_drake.learning.geometry import frame_for
from relaff_drake.scene import Scene, SceneError, parse_scene

# The exploratory repertoire: right arm and two-arm only (the paper's section 4.1).
ACTION_TYPES: tuple[tuple[str, str, float], ...] = (
    ("tap", "right", 10.0), ("tap", "right", 20.0), ("push", "right", 15.0), ("push", "right", 25.0),
    ("push", "both", 15.0), ("push", "both", 25.0),
)
SHAPE_PAIRS = tuple((a, b) for a in SHAPES for b in SHAPES)
MODELS_BY_SHAPE = {s: tuple(m for m, o in CATALOGUE.items() if o.shape == s) for s in SHAPES}

# Where the main object is placed (table frame, cm): the paper's workspace, right half widened a
# little into the middle (the right arm's side is x < 0). Objects the arm cannot reach are part of
# the data: the row records that the action was not in the action space.
MAIN_X_CM = (-30.0, 12.0)
MAIN_Y_CM = (22.0, 48.0)
# Share of episodes whose secondary is placed near the main object's interaction zone; the others
# anywhere within SECONDARY_RANGE_CM of the main object. With 0.65 and a wider zone only 3 of 17
# executed tap(10)s moved the secondary in 150 actions: too few to learn its clause from.
NEAR_SHARE = 0.8
SECONDARY_RANGE_CM = 25.0


@dataclass(frozen=True)
class Episode:
    """One exploratory action: the scene (o1 is the main object, o2 the secondary) and the action."""

    index: int
    seed: int
    scene: Scene
    action: Action


@dataclass(frozen=True)
class Outcome:
    """What a simulator reports for one episode. Positions are (x, y) in cm, table frame.

    Attributes:
        executed: the arm(s) had IK solutions and the action ran.
        true_before, true_after: true centres per object id (``true_after`` None if not executed).
        seen_before, seen_after: perceived centres per id, None for an object perception missed
            (``seen_after`` None if not executed).
        note: what the executor reported besides success (force stop, stroke cut short), if anything.
    """

    executed: bool
    true_before: dict[str, tuple[float, float]]
    true_after: dict[str, tuple[float, float]] | None
    seen_before: dict[str, tuple[float, float] | None]
    seen_after: dict[str, tuple[float, float] | None] | None
    note: str = ""


def _place(rng: np.random.Generator, kind: str, distance: float, main_model: str, sec_model: str,
           reachable: Callable[[str, str, float, float], bool] | None, arm: str) -> tuple[float, float, float, float]:
    """Main and secondary centres (x, y) for one episode."""
    ms, ss = CATALOGUE[main_model].shape, CATALOGUE[sec_model].shape
    for _ in range(200):
        mx, my = rng.uniform(*MAIN_X_CM), rng.uniform(*MAIN_Y_CM)
        if reachable is not None and rng.random() < 0.9 and not reachable(
                arm, kind, mx, my, distance_cm=distance, size_cm=CATALOGUE[main_model].size_cm):
            continue  # mostly inside the action space; a tenth anywhere, to record its edge
        if rng.random() < NEAR_SHARE:
            # In the normalised coordinates of learning/geometry.py: from touching to a little past
            # the end of the stroke, and a little wider than the faces' overlap.
            u, v = rng.uniform(-0.5, distance + 1.0), rng.uniform(-1.3, 1.3)
            (ou, su), (ov, sv) = frame_for(kind, ms, ss).axis_maps()
            a, b = ou + su * u, ov + sv * v
            dx, dy = (a, b) if kind == "tap" else (b, a)
        else:
            dx, dy = rng.uniform(-SECONDARY_RANGE_CM, SECONDARY_RANGE_CM, 2)
        return (mx, my, mx + dx, my + dy)
    raise RuntimeError("could not place a main object in the action space in 200 tries")


def plan_episode(seed: int, index: int, reachable=None) -> Episode:
    """Episode ``index`` of the run with ``seed``: random shape pair, models, action and positions.

    Args:
        reachable: optional planning.reachability.reachable (the IK action spaces); with it, most
            main objects are placed where the arm can act.
    """
    rng = np.random.default_rng([seed, index])
    kind, arm, distance = ACTION_TYPES[rng.integers(len(ACTION_TYPES))]
    # Shape pairs in turn, so every pair is covered evenly; the model within a shape at random.
    ms, ss = SHAPE_PAIRS[index % len(SHAPE_PAIRS)]
    mm, sm = rng.choice(MODELS_BY_SHAPE[ms]), rng.choice(MODELS_BY_SHAPE[ss])
    for _ in range(500):
        mx, my, sx, sy = _place(rng, kind, distance, mm, sm, reachable, arm)
        try:
            scene = parse_scene({"objects": [
                {"id": "o1", "model": str(mm), "x": float(mx), "y": float(my)},
                {"id": "o2", "model": str(sm), "x": float(sx), "y": float(sy)},
            ]}, f"episode {index}")
        except SceneError:
            continue  # overlapping or off the table: draw again
        return Episode(index, seed, scene, Action(kind, "o1", arm, distance))
    raise RuntimeError(f"episode {index}: no valid placement in 500 tries")


def outcome_row(ep: Episode, out: Outcome) -> schema.ExplorationRow:
    """The CSV row of one episode (distances and displacements are secondary minus main, cm)."""
    m, s = ep.scene.object("o1"), ep.scene.object("o2")
    tb = out.true_before
    sb = out.seen_before
    seen_dist = (None, None)
    if sb.get("o1") is not None and sb.get("o2") is not None:
        seen_dist = (sb["o2"][0] - sb["o1"][0], sb["o2"][1] - sb["o1"][1])
    kw = dict(
        episode=ep.index, seed=ep.seed, main_id=m.id, main_model=m.model, main_shape=m.shape,
        sec_id=s.id, sec_model=s.model, sec_shape=s.shape, action=ep.action.kind, arm=ep.action.arm,
        param=float(ep.action.distance_cm), main_x=tb["o1"][0], main_y=tb["o1"][1], sec_x=tb["o2"][0],
        sec_y=tb["o2"][1], distX=seen_dist[0], distY=seen_dist[1], distX_true=tb["o2"][0] - tb["o1"][0],
        distY_true=tb["o2"][1] - tb["o1"][1], in_action_space=out.executed, exec_note=out.note,
    )
    if out.executed:
        ta = out.true_after
        for oid, name in (("o1", "main"), ("o2", "sec")):
            kw[f"displX_{name}_true"] = ta[oid][0] - tb[oid][0]
            kw[f"displY_{name}_true"] = ta[oid][1] - tb[oid][1]
            before, after = sb.get(oid), out.seen_after.get(oid)
            if before is not None and after is not None:
                kw[f"displX_{name}"] = after[0] - before[0]
                kw[f"displY_{name}"] = after[1] - before[1]
    return schema.ExplorationRow(**kw)


# -- simulators ---------------------------------------------------------------------------------
# A simulator maps an Episode to an Outcome. The physics one (diagrams/exploration.py) is resolved by
# name in the command layer (relaff_drake/commands/explore.py) and passed in: the core never imports
# the upper layers. It must be a module-level function, so spawned workers can unpickle it.

# The kinematic stand-in's perception noise (cm, one sigma per coordinate).
KINEMATIC_SEEN_SD_CM = 0.4


def kinematic_episode(ep: Episode) -> Outcome:
    """A geometric stand-in for the physics, for dry runs and tests (``--simulator kinematic``): the
    main object travels the action distance along the stroke; a secondary whose faces overlap the
    main's across the stroke and that lies within reach is carried to the main's far face. No
    friction, rotation or action spaces (everything is executed). Perception adds Gaussian noise."""
    rng = np.random.default_rng([ep.seed, ep.index, 1])
    m, s = ep.scene.object("o1"), ep.scene.object("o2")
    d = ep.action.distance_cm
    stroke = np.array(ep.action.direction)
    half = (np.array(m.size_cm[:2]) + np.array(s.size_cm[:2])) / 2.0
    rel = np.array([s.x - m.x, s.y - m.y])
    along, across = (0, 1) if stroke[0] else (1, 0)
    sign = math.copysign(1.0, stroke[along])
    gap = sign * rel[along] - half[along]
    main_move = stroke * d
    sec_move = np.zeros(2)
    if abs(rel[across]) < half[across] and 0.0 <= gap < d:
        sec_move = stroke * (d - gap)
    true_before = {"o1": (m.x, m.y), "o2": (s.x, s.y)}
    true_after = {"o1": (m.x + main_move[0], m.y + main_move[1]), "o2": (s.x + sec_move[0], s.y + sec_move[1])}

    def seen(p):
        n = rng.normal(0.0, KINEMATIC_SEEN_SD_CM, 4)
        return {k: (v[0] + n[2 * i], v[1] + n[2 * i + 1]) for i, (k, v) in enumerate(sorted(p.items()))}

    return Outcome(True, true_before, true_after, seen(true_before), seen(true_after))


# -- the run ------------------------------------------------------------------------------------
_worker_sim: Callable | None = None
_worker_reach = None


def _init_worker(simulate: Callable[[Episode], Outcome], reachable: Callable | None) -> None:
    global _worker_sim, _worker_reach
    _worker_sim = simulate
    _worker_reach = reachable


class EpisodeFailed(RuntimeError):
    """A simulator error in one episode; the message names it so it can be reproduced alone."""


def _run_one(args: tuple[int, int]) -> schema.ExplorationRow:
    seed, index = args
    ep = plan_episode(seed, index, _worker_reach)
    try:
        return outcome_row(ep, _worker_sim(ep))
    except (KeyboardInterrupt, UserError):
        raise
    except Exception as e:  # noqa: BLE001 - re-raised with the episode named
        raise EpisodeFailed(f"episode {index} of seed {seed} ({ep.action} on {ep.scene.object('o1').model} "
                            f"and {ep.scene.object('o2').model}): {type(e).__name__}: {e}") from e


def existing_episodes(out: Path, seed: int) -> list[schema.ExplorationRow]:
    """Rows already in ``out`` (after cutting a partial last line); refuses another run's file."""
    schema.repair_partial_line(out)
    rows = schema.read_exploration_csv(out)
    other = {r.seed for r in rows} - {seed}
    if other:
        raise UserError(f"{out}: was written with --seed {sorted(other)[0]}, not {seed}; "
                        "resume with the same seed or write another --out")
    return rows


def run_exploration(n_actions: int, seed: int, out: str | Path, workers: int = 1, resume: bool = False, *,
                    simulate: Callable[[Episode], Outcome],
                    reachable: Callable[..., bool] | None = None,
                    progress: bool = True) -> list[schema.ExplorationRow]:
    """Run episodes 0..n_actions-1 that are not in ``out`` yet, appending each row as it finishes,
    then rewrite the file sorted by episode.

    Args:
        n_actions: episodes in the whole run (a resumed run counts the rows already there).
        seed: the run's seed; with it, the file is reproducible.
        out: the CSV.
        workers: parallel processes (1: in this process).
        resume: continue ``out``; without it an existing ``out`` is refused.
        simulate: Episode -> Outcome, a module-level function (workers unpickle it by name): the
            physics station's (diagrams.exploration.simulate_episode) or ``kinematic_episode``.
        reachable: ``reachable(arm, kind, x, y, distance_cm=, size_cm=)`` of the IK action spaces
            (planning.reachability.reachable), or None; with it, most main objects are placed
            where the arm can act (``plan_episode``).
    Returns:
        All rows of the file, by episode.
    """
    from tqdm import tqdm

    out = Path(out)
    if n_actions < 1:
        raise UserError(f"--actions must be at least 1, got {n_actions}")
    if workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if out.exists() and not resume:
        raise UserError(f"{out} exists: continue it with --resume, or choose another --out")
    done: list[schema.ExplorationRow] = []
    if out.exists() and out.stat().st_size:
        done = existing_episodes(out, seed)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        schema.write_header(out)
    have = {r.episode for r in done}
    todo = [(seed, i) for i in range(n_actions) if i not in have]
    rows = list(done)
    bar = tqdm(total=n_actions, initial=len(have & set(range(n_actions))), unit="action",
               desc="exploring", disable=not progress, dynamic_ncols=True)
    try:
        with out.open("a", newline="") as f:
            if workers == 1 or len(todo) <= 1:
                _init_worker(simulate, reachable)
                results = map(_run_one, todo)
                pool = None
            else:
                import multiprocessing as mp

                # spawn: a fresh interpreter per worker; Drake's threads do not survive a fork well.
                pool = mp.get_context("spawn").Pool(workers, _init_worker, (simulate, reachable))
                results = pool.imap_unordered(_run_one, todo)
            try:
                for row in results:
                    schema.append_row(f, row)
                    rows.append(row)
                    bar.update(1)
            finally:
                if pool is not None:
                    pool.terminate()
                    pool.join()
    finally:
        bar.close()
    rows.sort(key=lambda r: r.episode)
    schema.write_rows(out, rows)
    return rows
