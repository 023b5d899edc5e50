"""A DC program: clauses with their source positions, includes, scene facts, and the checks that
make a program meaningful before any engine runs it (time use, definitions, stratification).

Layers. A clause head without time is *static* (facts, background rules, and random variables of a
plain DC program). A head ``:0`` belongs to the prior, ``:t+1`` to the transition, ``:t`` to the
same-time clauses evaluated at every time. A predicate defined by ``:0``/``:t+1`` heads is a *state*
predicate (its ground atoms are what a particle carries); one defined by ``:t`` heads is a *same-time*
predicate (recomputed at each time from the state); a predicate may not be both.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from relaff_drake.dc.errors import DCError
from relaff_drake.dc.parser import Item, parse_text
from relaff_drake.dc.terms import Atom, Struct, Timed, functor_key

# Predicates the engines implement themselves: (name, arity).
BUILTINS = {
    ("true", 0), ("fail", 0), ("false", 0), ("\\+", 1), ("~=", 2), (",", 2),
    ("is", 2), ("=", 2), ("\\=", 2), ("==", 2), ("\\==", 2), ("<", 2), (">", 2), ("=<", 2),
    (">=", 2), ("=:=", 2), ("=\\=", 2), ("between", 3), ("member", 2), ("length", 2), ("findall", 3),
}
DISTRIBUTIONS = {"gaussian": 2, "finite": 1, "uniform": 1, "contUniform": 2, "val": 1, "bool": 1,
                 "poisson": 1, "beta": 2, "gamma": 2}


@dataclass(frozen=True)
class Clause:
    head: object  # the head term without its time
    time: str | None  # None (static), '0', 't', 't+1'
    dist: object  # distribution term, or None for a deterministic clause
    body: tuple
    source: str
    line: int

    @property
    def where(self) -> str:
        return f"{self.source}:{self.line}"

    @property
    def key(self) -> tuple[str, int]:
        return functor_key(self.head)

    def __str__(self) -> str:
        h = f"{self.head}" + (f":{self.time}" if self.time else "")
        if self.dist is not None:
            h += f" ~ {self.dist}"
        return h + (" := " + ", ".join(str(b) for b in self.body) if self.body else "") + "."


@lru_cache(maxsize=64)
def _parse_cached(text: str, source: str) -> tuple:
    """Parsed items of a program text (immutable); a learned model re-read for every scene of an
    evaluation is parsed once."""
    return tuple(parse_text(text, source))


def literal_time(goal) -> tuple[object, str | None]:
    """(term, time) of a body literal or random-variable reference."""
    if isinstance(goal, Timed):
        return goal.term, goal.time
    return goal, None


@dataclass
class Program:
    clauses: list[Clause] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # skipped directives etc., one line each

    # ---- building -------------------------------------------------------------------------------
    @classmethod
    def from_text(cls, text: str, source: str = "<text>") -> "Program":
        p = cls()
        p.add_text(text, source)
        return p

    @classmethod
    def from_file(cls, path: str | Path) -> "Program":
        p = cls()
        p.add_file(path)
        return p

    def add_file(self, path: str | Path, _seen: tuple = ()) -> None:
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise DCError(f"cannot read program {path}: {e.strerror}") from None
        self.add_text(text, str(path), _seen + (path.resolve(),))

    def add_text(self, text: str, source: str = "<text>", _seen: tuple = ()) -> None:
        for item in _parse_cached(text, source):
            if item.kind == "directive":
                self._directive(item, source, _seen)
            else:
                self._add_item(item, source)

    def _directive(self, item: Item, source: str, seen: tuple) -> None:
        goal = item.body[0] if len(item.body) == 1 else None
        if isinstance(goal, Struct) and goal.functor == "include" and len(goal.args) == 1:
            arg = goal.args[0]
            if not isinstance(arg, Atom):
                raise DCError(f"{source}:{item.line}: include takes a quoted file name, got {arg}")
            base = Path(source).parent if not source.startswith("<") else Path.cwd()
            target = (base / arg.name)
            if target.resolve() in seen:
                raise DCError(f"{source}:{item.line}: include of {arg.name} is circular")
            if not target.exists():
                raise DCError(f"{source}:{item.line}: included file {target} does not exist")
            self.add_file(target, seen)
            return
        what = ", ".join(str(g) for g in item.body)
        self.notes.append(f"{source}:{item.line}: note: skipped directive ':- {what}.'")

    def _add_item(self, item: Item, source: str) -> None:
        head, time = literal_time(item.head)
        where = f"{source}:{item.line}"
        if not isinstance(head, (Atom, Struct)) or (isinstance(head, Struct) and head.functor in {",", "~="}):
            raise DCError(f"{where}: a clause head must be an atom or compound term, got {item.head}")
        if functor_key(head) in BUILTINS:
            raise DCError(f"{where}: cannot redefine the built-in {head.functor if isinstance(head, Struct) else head.name}/"
                          f"{functor_key(head)[1]}")
        dist = item.dist
        if dist is not None:
            if not (isinstance(dist, Struct) and dist.functor in DISTRIBUTIONS
                    and len(dist.args) == DISTRIBUTIONS[dist.functor]):
                known = ", ".join(f"{k}/{v}" for k, v in DISTRIBUTIONS.items())
                raise DCError(f"{where}: unknown distribution {dist}; known: {known}")
        self.clauses.append(Clause(head, time, dist, tuple(item.body), source, item.line))

    def add_scene(self, scene) -> None:
        """The scene's facts: object(Id), shape(Id, Shape), coordX(Id):0 ~ val(X), coordY(Id):0 ~ val(Y)."""
        lines = []
        for o in scene.objects:
            lines.append(f"object({o.id}). shape({o.id}, {o.shape}). "
                         f"coordX({o.id}):0 ~ val({o.x!r}). coordY({o.id}):0 ~ val({o.y!r}).")
        self.add_text("\n".join(lines), getattr(scene, "source", "<scene>"))

    def copy(self) -> "Program":
        return Program(list(self.clauses), list(self.notes))

    def warn_notes(self, stream=None) -> None:
        for n in self.notes:
            print(n, file=stream or sys.stderr)
