"""The planning domain: one DC program and its vectorised engine for one scene.

    model program (affordances + transition.dc)      --model M.dc (default models/affordances/default.dc)
  + applicability clauses                            planning/applicability.dc (applicable(A):t)
  + goal clauses                                     planning/goals.py (goal:t)
  + near/left/inshelf                                planning/goals/relations.dc (unless already included)
  + scene facts                                      object/1, shape/2, coordX/coordY:0
  + reachable/6 (and /4) built-ins                   the IK action spaces of planning/reachability.py

The engine knows every ground action the applicability clauses can derive for the scene's objects
(``Domain.actions``), so the planner can step any of them. No Drake is imported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from relaff_drake.actions import PAPER_DISTANCES_CM
from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.dc import DCError, PredicateRegistry, Program, REGISTRY, VectorEngine, VectorizeError
from relaff_drake.dc.parser import parse_single, parse_term
from relaff_drake.errors import UserError
from relaff_drake.scene import Scene

from planning.goals import Goal, check_goal

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MODEL = ROOT / "models" / "affordances" / "default.dc"
APPLICABILITY_DC = Path(__file__).resolve().parent / "applicability.dc"
# near/left/inshelf: always part of the domain, so a user's goal file can use them without an include.
RELATIONS_DC = Path(__file__).resolve().parent / "goals" / "relations.dc"
APPLICABLE = "applicable(A):t"
GOAL = "goal:t"
# The actions the open-loop search is wary of and both planners report (planning/applicability.dc: a
# push whose paddle would sweep a neighbour). A program without sweeps/1 clauses has none.
SWEEPS = "sweeps(A):t"
# Object centres are looked up on this grid (cm) of precomputed action spaces: one index per particle
# instead of one per stroke sample. The IK maps themselves are on a 2 cm grid.
REACH_GRID_CM = 0.5


@dataclass
class Domain:
    """Everything the planner needs for one scene.

    Attributes:
        scene: the scene whose objects are the program's constants.
        goal: the goal (its clauses are in ``program``).
        program: the assembled program.
        engine: its vectorised engine (plans compiled lazily and cached: reuse the domain).
        actions: every ground action term ``applicable(A):t`` can derive, in grounding order; their
            indices in ``engine.actions`` are ``action_index``.
        action_terms, goal_query, applicable_pattern: the same, parsed once (parsing a query costs
            more than running it).
        sweeps_pattern: ``SWEEPS`` parsed, or None when the program has no sweeps/1 clause.
    """

    scene: Scene
    goal: Goal
    program: Program
    engine: VectorEngine
    actions: list[str]
    action_index: np.ndarray
    action_terms: list = field(default_factory=list)
    goal_query: tuple = ()
    applicable_pattern: object = None
    sweeps_pattern: object = None

    def sweeping(self, ps, rng) -> np.ndarray:
        """(n_actions,) bool: which of ``actions`` sweep a neighbour in at least half of the
        particles ``ps`` (by weight); all False without sweeps/1 clauses."""
        if self.sweeps_pattern is None:
            return np.zeros(len(self.actions), bool)
        _names, m = self.engine.applicable(ps, self.sweeps_pattern, rng, actions=self.action_terms)
        return ps.weights() @ m >= 0.5


class ActionSpaces:
    """The IK action spaces as table lookups, for the engines' reachable built-ins:

    ``reachable(Arm, Kind, D, Shape, X, Y)`` (reachable/6, what planning/applicability.dc asks):
        an object of ``Shape`` centred at (X, Y) cm is in ``Arm``'s action space for the action
        Kind(D): every point of the whole stroke of length D, from the pre-action pose next to the
        object, has an IK solution, for every catalogue model of that shape (a shape's models differ
        in size, and the program knows only the shape). A stroke the arm cannot finish is cut short
        by the executor and moves the object less than the model learned (exploration kept such
        actions out of its action space, issue 5), so it is not applicable.
    ``reachable(Arm, Kind, X, Y)`` (reachable/4): the start of the action's space only, the kind's
        shortest stroke on the sprism_a footprint (planning.reachability.reachable's defaults): a
        coarse "can that arm get at it" for users' programs and queries.

    Both are planning.reachability.reachable tabulated on a REACH_GRID_CM grid of object centres.
    """

    def __init__(self, maps: dict | None = None, step_cm: float = REACH_GRID_CM):
        from planning.reachability import MapsMissing, load_maps, reachable

        try:
            maps = maps or load_maps()
        except MapsMissing as e:
            raise UserError(str(e)) from None
        self.x0, self.y0, self.step = float(maps["x"][0]), float(maps["y"][0]), step_cm
        gx = np.arange(self.x0, float(maps["x"][-1]) + 1e-9, step_cm)
        gy = np.arange(self.y0, float(maps["y"][-1]) + 1e-9, step_cm)
        X, Y = np.meshgrid(gx, gy)
        self.nx = len(gx) + 2  # a False border: centres off the grid clip onto it
        self.ny = len(gy) + 2

        def table(arm, kind, **kw):
            padded = np.zeros((self.ny, self.nx), bool)
            padded[1:-1, 1:-1] = reachable(arm, kind, X, Y, maps=maps, **kw)
            return padded.ravel()

        spaces = (("left", "tap"), ("right", "tap"), ("left", "push"), ("right", "push"), ("both", "push"))
        self.tables = {}  # (arm, kind): reachable/4; (arm, kind, distance_cm, shape): reachable/6
        for arm, kind in spaces:
            self.tables[(arm, kind)] = table(arm, kind)
            for d in PAPER_DISTANCES_CM[kind]:
                for shape in SHAPES:
                    sizes = {m.size_cm[:2] for m in CATALOGUE.values() if m.shape == shape}
                    self.tables[(arm, kind, d, shape)] = np.logical_and.reduce(
                        [table(arm, kind, distance_cm=d, size_cm=size) for size in sorted(sizes)])
        # every action space in one table, a bit each: one lookup per object answers them all
        self.bit = {key: i for i, key in enumerate(self.tables)}
        assert len(self.bit) <= 64
        self.packed = np.zeros(self.ny * self.nx, np.uint64)
        for key, i in self.bit.items():
            self.packed |= self.tables[key].astype(np.uint64) << np.uint64(i)
        self.start_only = StartOfActionSpaces(self)

    def __call__(self, arm, kind, distance_cm, shape, x, y):
        """Whether objects of ``shape`` centred at (x, y) cm are in ``arm``'s action space for
        kind(distance_cm) (reachable/6)."""
        return self.test(arm, kind, distance_cm, shape, self.prepare(x, y))

    def cells(self, x, y) -> np.ndarray:
        """Flat table indices of the grid points nearest to (x, y)."""
        # nearest grid point, shifted by the border; + 1.5 then truncation rounds half up (in place
        # on fresh copies: this runs once per object and block of particles)
        fx = np.array(x, float)
        fx -= self.x0
        fx *= 1.0 / self.step
        fx += 1.5
        fy = np.array(y, float)
        fy -= self.y0
        fy *= 1.0 / self.step
        fy += 1.5
        iy = np.clip(fy, 0, self.ny - 1, out=fy).astype(np.intp)
        ix = np.clip(fx, 0, self.nx - 1, out=fx).astype(np.intp)
        return iy * self.nx + ix  # (not in place: x or y may be one number)

    # reachable(Arm, Kind, D, Shape, X, Y) == test(Arm, Kind, D, Shape, prepare(X, Y)): the vectorised
    # engine computes prepare once per plan for the same X, Y registers (relaff_drake.dc.vectorized,
    # Compiler.registered), so each action's test is a mask of bits already looked up
    prepared = (4, 5)

    def prepare(self, x, y) -> np.ndarray:
        """The action-space bits (uint64, one per action space) of objects centred at (x, y) cm."""
        return self.packed[self.cells(x, y)]

    def test(self, arm, kind, distance_cm, shape, bits):
        """Whether ``bits`` (from ``prepare``) say the action space of (arm, kind, distance, shape)
        holds them; no such space (a two-arm tap, a distance or shape of none of the paper's) is empty.
        The distance is a number or, per particle, an array (the engines pass either)."""
        d = np.asarray(distance_cm, float)
        if d.ndim == 0:
            return self._test(self.bit.get((arm, kind, float(d), shape)), bits)
        d, bits = np.broadcast_arrays(d, np.asarray(bits))
        out = np.zeros(d.shape, bool)
        for value in np.unique(d):
            here = d == value
            out[here] = self._test(self.bit.get((arm, kind, float(value), shape)), bits[here])
        return out

    @staticmethod
    def _test(k, bits):
        if k is None:
            return np.zeros(np.shape(bits), bool)
        out = (np.asarray(bits) & np.uint64(1 << k)) != 0  # one op and a compare give the bool array
        return out if out.ndim else bool(out)

    def builtin(self):
        """``reachable/6`` for the engines: the ActionSpaces itself (see ``prepared``): an object's
        grid cells are computed once per plan for all its action spaces, by the engine's common
        subexpressions rather than a cache of the last arrays seen."""
        return self


class StartOfActionSpaces:
    """``reachable(Arm, Kind, X, Y)`` (reachable/4) on an ActionSpaces' packed table."""

    prepared = (2, 3)

    def __init__(self, spaces: ActionSpaces):
        self.spaces = spaces

    def __call__(self, arm, kind, x, y):
        return self.test(arm, kind, self.prepare(x, y))

    def prepare(self, x, y) -> np.ndarray:
        return self.spaces.prepare(x, y)

    def test(self, arm, kind, bits):
        return ActionSpaces._test(self.spaces.bit.get((arm, kind)), bits)


_SPACES: ActionSpaces | None = None


def action_spaces() -> ActionSpaces:
    """The shipped maps' action spaces, built once per process."""
    global _SPACES
    if _SPACES is None:
        _SPACES = ActionSpaces()
    return _SPACES


def planning_registry(reachable=None, arities=(4, 6)) -> PredicateRegistry:
    """The default built-ins plus ``reachable/6`` (default: the shipped IK maps' ActionSpaces) and,
    with the shipped maps, ``reachable/4``.

    Args:
        reachable: a vectorised ``fn(arm, kind, distance_cm, shape, x, y) -> bool`` for reachable/6
            instead of the IK maps (tests, other robots).
        arities: which of the two to register (a program defining one of them keeps its own).
    """
    reg = REGISTRY.copy()
    spaces = action_spaces() if reachable is None else None
    if 6 in arities:
        reg.register("reachable", 6, reachable or spaces.builtin(),
                     "reachable(Arm, Kind, D, Shape, X, Y): an object of Shape at table (X, Y) cm is in "
                     "Arm's action space for Kind(D), the whole stroke")
    if spaces is not None and 4 in arities:
        reg.register("reachable", 4, spaces.start_only,
                     "reachable(Arm, Kind, X, Y): an object at table (X, Y) cm is in Arm's action space for "
                     "the start of Kind (its shortest stroke, the sprism_a footprint)")
    return reg


def model_path(model: str | Path | None) -> Path:
    """The affordance program to plan with; a clear error when there is none."""
    if model is None:
        if not DEFAULT_MODEL.exists():
            raise UserError(f"no default affordance model {DEFAULT_MODEL.relative_to(ROOT)} yet: learn one "
                            "(relaff learn) or pass --model FILE.dc, e.g. tests/fixtures/planner/paper_model.dc")
        return DEFAULT_MODEL
    p = Path(model)
    if not p.is_file():
        raise UserError(f"--model {p}: no such file")
    return p


def build_domain(scene: Scene, goal: Goal, model: str | Path | None = None,
                 applicability: str | Path | None = APPLICABILITY_DC, reachable=None) -> Domain:
    """Assemble the program for ``scene`` and compile its engine.

    Args:
        scene: the objects (their ids, shapes and start coordinates become facts).
        goal: from planning.goals.load_goal; checked against the scene here.
        model: the affordance program (default models/affordances/default.dc).
        applicability: the applicability clauses; None when ``model`` defines applicable(A):t itself.
        reachable: a vectorised ``fn(arm, kind, distance_cm, shape, x, y) -> bool`` for reachable/6
            (default: the IK maps' ActionSpaces).
    Returns:
        The Domain.
    Raises:
        UserError: a missing file, a program error (file:line and reason), a bad goal.
    """
    check_goal(goal, scene)
    program = Program()
    try:
        program.add_file(model_path(model))
        if applicability is not None:
            program.add_file(applicability)
        program.clauses.extend(goal.program.clauses)
        if not any(Path(c.source).resolve() == RELATIONS_DC for c in program.clauses if not c.source.startswith("<")):
            program.add_file(RELATIONS_DC)
        program.add_scene(scene)
        engine = VectorEngine(program, registry=planning_registry(reachable))
        start = engine.prior(1, np.random.default_rng(0))
        names, _ = engine.applicable(start, APPLICABLE)
    except (DCError, VectorizeError) as e:
        raise UserError(str(e)) from None
    if not any(c.key == ("applicable", 1) and c.time == "t" for c in program.clauses):
        raise UserError("the program defines no applicable(A):t clause (planning/applicability.dc does)")
    index = np.array([engine.action_index(a) for a in names], dtype=np.intp)
    sweeps = any(c.key == ("sweeps", 1) and c.time == "t" for c in program.clauses)
    return Domain(scene, goal, program, engine, names, index, [engine.actions[i] for i in index],
                  parse_term(GOAL, "goal"), parse_single(APPLICABLE, "pattern"),
                  parse_single(SWEEPS, "pattern") if sweeps else None)
