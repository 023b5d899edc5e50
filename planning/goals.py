"""The goal library (paper sections 5.1 and 6.3; docs/scene-format.md's four goals) and a user's own goal.

A goal is a DC file that defines ``goal:t`` (it may include ``relations.dc`` for near/left/inshelf):

    relaff plan scene.json --goal 2                  # planning/goals/goal2.dc
    relaff plan scene.json --goal-file mine.dc       # e.g.  goal:t := inshelf(o1):t, left(o1, o2):t.

Before planning, a goal is checked against the scene: it must define ``goal:t``, and every shape it
names (``shape(X, sprism)``) must be the shape of some object in the scene, and every object it names
(``inshelf(o1):t``, ``coordX(o2):t``) must be in the scene; otherwise the goal could never mean what
its author wrote (goal 2 on a scene without a bprism would hold vacuously, a goal on o7 would never
hold). Unknown predicates are refused when the assembled program is analysed (planning/domain.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from relaff_drake.catalogue import CATALOGUE
from relaff_drake.dc import DCError, Program
from relaff_drake.dc.check import walk
from relaff_drake.dc.terms import Atom, Struct
from relaff_drake.errors import UserError
from relaff_drake.scene import GOALS, Scene

GOALS_DIR = Path(__file__).resolve().parent / "goals"
KNOWN_SHAPES = sorted({m.shape for m in CATALOGUE.values()})


@dataclass(frozen=True)
class Goal:
    """A goal program: its name (for messages), its file, and its clauses (includes resolved)."""

    name: str
    path: Path
    program: Program


def goal_path(number: int) -> Path:
    if number not in GOALS:
        raise UserError(f"--goal {number}: the goal library has goals {', '.join(map(str, GOALS))} "
                        "(or pass your own with --goal-file FILE.dc)")
    return GOALS_DIR / f"goal{number}.dc"


def load_goal(number: int | None = None, goal_file: str | Path | None = None) -> Goal:
    """Goal ``number`` (1-4) from the library, or the user's ``goal_file``.

    Raises:
        UserError: neither or both given, an unreadable or unparsable file, no ``goal:t`` clause.
    """
    if (number is None) == (goal_file is None):
        raise UserError("give a goal: --goal 1..4 or --goal-file FILE.dc (not both)")
    path = goal_path(number) if goal_file is None else Path(goal_file)
    name = f"goal {number}" if goal_file is None else str(path)
    if not path.is_file():
        raise UserError(f"{path}: no such goal file")
    try:
        program = Program.from_file(path)
    except DCError as e:
        raise UserError(f"goal {name}: {e}") from None
    if not any(c.key == ("goal", 0) and c.time == "t" for c in program.clauses):
        # near/left/inshelf come with every goal (planning/domain.py adds relations.dc): no include needed
        raise UserError(f"{path}: defines no goal:t clause; write one, e.g. \"goal:t := near(o1, o2):t.\" "
                        "(near/2, left/2 and inshelf/1 are always available)")
    return Goal(name, path, program)


def named_shapes(goal: Goal) -> list[tuple[str, str]]:
    """(shape, file:line) of every ground shape named by a ``shape(_, S)`` literal of the goal."""
    out = []
    for c in goal.program.clauses:
        for body in c.body:
            for _kind, term, _time, _neg in walk(body):
                if (isinstance(term, Struct) and term.functor == "shape" and len(term.args) == 2
                        and isinstance(term.args[1], Atom)):
                    out.append((term.args[1].name, c.where))
    return out


# Predicates whose arguments are objects (shape/2: its first), for the check of named objects.
OBJECT_ARGS = {"near": 2, "left": 2, "inshelf": 1, "object": 1, "shape": 1, "coordX": 1, "coordY": 1,
               "distX": 2, "distY": 2, "displX": 1, "displY": 1}


def named_objects(goal: Goal) -> list[tuple[str, str]]:
    """(object id, file:line) of every constant in an object position of the goal's literals."""
    out = []
    for c in goal.program.clauses:
        for body in c.body:
            for _kind, term, _time, _neg in walk(body):
                if isinstance(term, Struct) and term.functor in OBJECT_ARGS:
                    for a in term.args[:OBJECT_ARGS[term.functor]]:
                        if isinstance(a, Atom):
                            out.append((a.name, c.where))
    return out


def check_goal(goal: Goal, scene: Scene) -> None:
    """Refuse a goal that names a shape no object of ``scene`` has (or no catalogue model has), or
    an object that is not in ``scene``.

    Raises:
        UserError: naming the goal's file and line, the shape or object, and what the scene has.
    """
    have = sorted({o.shape for o in scene.objects})
    for shape, where in named_shapes(goal):
        if shape not in KNOWN_SHAPES:
            raise UserError(f"{where}: {goal.name} names the shape {shape!r}, which is not a shape of the "
                            f"catalogue ({', '.join(KNOWN_SHAPES)})")
        if shape not in have:
            raise UserError(f"{where}: {goal.name} names the shape {shape!r}, but no object in the scene is a "
                            f"{shape} (the scene has {', '.join(have) or 'no objects'}); the goal would not "
                            "mean what it says")
    for oid, where in named_objects(goal):
        if oid not in scene.ids:
            raise UserError(f"{where}: {goal.name} names the object {oid!r}, which is not in the scene "
                            f"(objects: {', '.join(scene.ids)})")
