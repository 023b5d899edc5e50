"""The planning domain: one DC program and its vectorised engine for one scene.

    model program (affordances + transition.dc)      --model M.dc (default models/affordances/default.dc)
  + applicability clauses                            planning/applicability.dc (applicable(A):t)
  + goal clauses                                     planning/goals.py (goal:t)
  + near/left/inshelf                                planning/goals/relations.dc (unless already included)
  + scene facts                                      object/1, shape/2, coordX/coordY:0
  + reachable/4 built-in                             the IK action spaces of planning/reachability.py

The engine knows every ground action the applicability clauses can derive for the scene's objects
(``Domain.actions``), so the planner can step any of them. No Drake is imported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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


class ActionSpaces:
    """``reachable(Arm, Kind, X, Y)`` as a table lookup: for each (arm, kind), whether an object centred
    at a grid point is in that arm's action space (planning.reachability.reachable with its defaults:
    the sprism_a footprint and the kind's shortest paper distance), on a REACH_GRID_CM grid."""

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
        self.tables = {}
        # all five action spaces in one table, a bit each: one lookup per object answers all five
        self.packed = np.zeros(self.ny * self.nx, np.uint8)
        self.bit = {}
        for arm, kind in (("left", "tap"), ("right", "tap"), ("left", "push"), ("right", "push"), ("both", "push")):
            padded = np.zeros((self.ny, self.nx), bool)
            padded[1:-1, 1:-1] = reachable(arm, kind, X, Y, maps=maps)
            self.tables[(arm, kind)] = padded.ravel()
            self.bit[(arm, kind)] = len(self.bit)
            self.packed |= padded.ravel().astype(np.uint8) << self.bit[(arm, kind)]

    def __call__(self, arm, kind, x, y):
        """Whether objects centred at (x, y) cm are in ``arm``'s action space for ``kind``."""
        return self.test(arm, kind, self.prepare(x, y))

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

    # reachable(Arm, Kind, X, Y) == test(Arm, Kind, prepare(X, Y)): the vectorised engine computes
    # prepare once per plan for the same X, Y registers (relaff_drake.dc.vectorized, Compiler.registered)
    prepared = (2, 3)

    def prepare(self, x, y) -> np.ndarray:
        """The action-space bits (uint8, one per action space) of objects centred at (x, y) cm."""
        return self.packed[self.cells(x, y)]

    def test(self, arm, kind, bits):
        """Whether ``bits`` (from ``prepare``) say ``arm``'s action space for ``kind`` holds them."""
        k = self.bit.get((arm, kind))
        if k is None:
            return np.zeros(np.shape(bits), bool)  # e.g. a two-arm tap: no such action space
        out = (np.asarray(bits) >> k) & 1  # 0 or 1: a valid bool array as it is
        return out.view(bool) if out.ndim else bool(out)

    def builtin(self):
        """``reachable/4`` for the engines: the ActionSpaces itself (see ``prepared``): an object's
        grid cells are computed once per plan for its five action spaces, by the engine's common
        subexpressions rather than a cache of the last arrays seen."""
        return self


_SPACES: ActionSpaces | None = None


def action_spaces() -> ActionSpaces:
    """The shipped maps' action spaces, built once per process (~0.1 s)."""
    global _SPACES
    if _SPACES is None:
        _SPACES = ActionSpaces()
    return _SPACES


def planning_registry(reachable=None) -> PredicateRegistry:
    """The default built-ins plus ``reachable/4`` (default: the shipped IK maps)."""
    reg = REGISTRY.copy()
    reg.register("reachable", 4, reachable or action_spaces().builtin(),
                 "reachable(Arm, Kind, X, Y): an object at table (X, Y) cm is in Arm's action space for Kind")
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
        reachable: a vectorised ``fn(arm, kind, x, y) -> bool`` for reachable/4 (default: IK maps).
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
    return Domain(scene, goal, program, engine, names, index, [engine.actions[i] for i in index],
                  parse_term(GOAL, "goal"), parse_single(APPLICABLE, "pattern"))
