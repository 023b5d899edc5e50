"""Terms of the DC language: variables, atoms, numbers, compound terms, lists, timed terms.

Terms are immutable and hashable so ground terms can key dictionaries (a ground random variable is
its term plus its time). Numbers compare by value (``10 == 10.0``) as in Prolog arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import count

_fresh = count()


@dataclass(frozen=True)
class Var:
    name: str

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class Atom:
    name: str

    def __str__(self) -> str:
        n = self.name
        if n == "[]" or (n[:1].islower() and n.replace("_", "a").isalnum()):
            return n
        return "'" + n.replace("'", "\\'") + "'"


@dataclass(frozen=True)
class Num:
    value: float  # int or float; 10 and 10.0 are the same number

    def __str__(self) -> str:
        v = self.value
        if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
            return str(int(v))
        return repr(v)


@dataclass(frozen=True)
class Struct:
    functor: str
    args: tuple

    def __str__(self) -> str:
        if self.functor in _INFIX and len(self.args) == 2:
            return f"{self.args[0]} {self.functor} {self.args[1]}"
        if self.functor == "\\+" and len(self.args) == 1:
            return f"\\+ {self.args[0]}"
        return f"{Atom(self.functor)}({','.join(str(a) for a in self.args)})"


@dataclass(frozen=True)
class LList:
    """A proper list ``[a, b, c]`` (the dialect has no ``[H|T]``)."""

    items: tuple

    def __str__(self) -> str:
        return "[" + ",".join(str(i) for i in self.items) + "]"


@dataclass(frozen=True)
class Timed:
    """``term:time`` with time one of '0', 't', 't+1'."""

    term: object
    time: str

    def __str__(self) -> str:
        return f"{self.term}:{self.time}"


_INFIX = {"is", "=", "\\=", "==", "\\==", "<", ">", "=<", ">=", "=:=", "=\\=", "~=", "+", "-", "*", "/",
          "**", ":", ","}
TIMES = ("0", "t", "t+1")
TRUE = Atom("true")
NIL = LList(())


def functor_key(term) -> tuple[str, int]:
    """(name, arity) of an atom or compound term."""
    if isinstance(term, Atom):
        return (term.name, 0)
    if isinstance(term, Struct):
        return (term.functor, len(term.args))
    raise TypeError(f"not a callable term: {term}")


def is_ground(term) -> bool:
    if isinstance(term, Var):
        return False
    if isinstance(term, Struct):
        return all(is_ground(a) for a in term.args)
    if isinstance(term, LList):
        return all(is_ground(a) for a in term.items)
    if isinstance(term, Timed):
        return is_ground(term.term)
    return True


def subterms(term):
    """``term`` and every term inside it, depth first: a compound's arguments, a list's items, a
    timed term's term."""
    yield term
    if isinstance(term, Struct):
        inner = term.args
    elif isinstance(term, LList):
        inner = term.items
    elif isinstance(term, Timed):
        inner = (term.term,)
    else:
        return
    for t in inner:
        yield from subterms(t)


def term_vars(term, out: list | None = None) -> list:
    """The variables of ``term`` in order of first appearance."""
    out = [] if out is None else out
    for t in subterms(term):
        if isinstance(t, Var) and t not in out:
            out.append(t)
    return out


def term_atoms(term, out: set | None = None) -> set:
    """The atoms (constants) occurring in ``term``, added to ``out``."""
    out = set() if out is None else out
    out.update(t for t in subterms(term) if isinstance(t, Atom))
    return out


def rename(term, mapping: dict):
    """A copy of ``term`` with every variable replaced by a fresh one (consistently via ``mapping``);
    ``_`` becomes a new variable at each occurrence."""
    if isinstance(term, Var):
        if term.name == "_":
            return Var(f"_G{next(_fresh)}")
        v = mapping.get(term)
        if v is None:
            v = mapping[term] = Var(f"{term.name}_{next(_fresh)}")
        return v
    if isinstance(term, Struct):
        return Struct(term.functor, tuple(rename(a, mapping) for a in term.args))
    if isinstance(term, LList):
        return LList(tuple(rename(a, mapping) for a in term.items))
    if isinstance(term, Timed):
        return Timed(rename(term.term, mapping), term.time)
    return term
