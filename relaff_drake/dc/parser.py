"""Text -> clauses. The grammar is ``grammar.lark`` (LALR); this module turns lark's tree into the
terms of ``terms.py`` and lark's errors into one-line messages naming file:line:column."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import lark

from relaff_drake.dc.errors import DCSyntaxError
from relaff_drake.dc.terms import Atom, LList, Num, Struct, Timed, Var

_GRAMMAR = Path(__file__).with_name("grammar.lark")

# Readable names for lark's terminal names in "expected ..." messages.
_TERMINAL_NAMES = {
    "NAME": "an atom", "VAR": "a variable", "NUMBER": "a number", "QUOTED": "a quoted atom",
    "NECK": "':='", "DOT": "'.'", "COMMA": "','", "LPAR": "'('", "RPAR": "')'", "LSQB": "'['",
    "RSQB": "']'", "TILDE": "'~'", "COMPARE": "a comparison", "ADDOP": "'+' or '-'",
    "MULOP": "'*' or '/'", "POWOP": "'**'", "TIME": "a time (:0, :t, :t+1)", "COLON": "':'",
    "DIRECTIVE": "':-'", "$END": "end of input", "__ANON_0": "'~='", "__ANON_1": "'\\+'",
}


@dataclass(frozen=True)
class Item:
    """One parsed clause or directive with its position."""

    kind: str  # "clause" | "directive"
    head: object = None  # clause head term (maybe Timed)
    dist: object = None  # distribution term of a distributional clause, else None
    body: tuple = ()  # literals
    line: int = 0
    column: int = 0


@lru_cache(maxsize=1)
def _parser() -> lark.Lark:
    return lark.Lark(_GRAMMAR.read_text(), parser="lalr", propagate_positions=True, maybe_placeholders=False)


def _flatten(goal) -> tuple:
    if isinstance(goal, Struct) and goal.functor == "," and goal.args:
        out = ()
        for g in goal.args:
            out += _flatten(g)
        return out
    return (goal,)


class _ToTerms(lark.Transformer):
    def number(self, c):
        s = str(c[0])
        return Num(int(s)) if s.isdigit() else Num(float(s))

    def var(self, c):
        return Var(str(c[0]))

    def atom(self, c):
        return Atom(str(c[0]))

    def quoted(self, c):
        s = str(c[0])[1:-1]
        return Atom(s.encode("utf-8").decode("unicode_escape") if "\\" in s else s)

    def compound(self, c):
        return Struct(str(c[0]), tuple(c[1]))

    def args(self, c):
        return list(c)

    def timed(self, c):
        return Timed(c[0], "".join(str(c[1])[1:].split()))

    def list(self, c):
        return LList(tuple(c))

    def pair(self, c):
        return Struct(":", (c[0], c[1]))

    def signed(self, c):
        sign, x = str(c[0]), c[1]
        if sign == "+":
            return x
        if isinstance(x, Num):
            return Num(-x.value)
        return Struct("-", (x,))

    def binop(self, c):
        op = "**" if str(c[1]) == "^" else str(c[1])
        return Struct(op, (c[0], c[2]))

    def compare(self, c):
        return Struct(str(c[1]), (c[0], c[2]))

    def value_of(self, c):
        return Struct("~=", (c[0], c[1]))

    def naf(self, c):
        return Struct("\\+", (c[0],))

    def conj(self, c):
        return Struct(",", tuple(c)) if len(c) > 1 else c[0]

    def dist_head(self, c):
        return ("~", c[0], c[1])


def _describe_expected(names) -> str:
    readable = sorted({_TERMINAL_NAMES.get(n, repr(n)) for n in names})
    return ", ".join(readable) if readable else "nothing"


_PARSE_ERRORS = (lark.UnexpectedCharacters, lark.UnexpectedToken, lark.UnexpectedEOF)


def _syntax_error(e: lark.UnexpectedInput, text: str) -> tuple[int, int, str, str, bool]:
    """(line, column, what was unexpected, what was expected, whether the text ended too early) of
    lark's error ``e`` on ``text``."""
    if isinstance(e, lark.UnexpectedCharacters):
        return e.line, e.column, f"character {text[e.pos_in_stream]!r}", _describe_expected(e.allowed or ()), False
    if isinstance(e, lark.UnexpectedToken):
        at_end = e.token.type == "$END"
        tok = "end of input" if at_end else repr(str(e.token))
        line, col = (e.line, e.column) if e.line not in (None, -1) else _end_position(text)
        return line, col, tok, _describe_expected(e.expected), at_end
    line, col = _end_position(text)
    return line, col, "end of input", _describe_expected(e.expected), True


def parse_text(text: str, source: str = "<text>") -> list[Item]:
    """Parse a whole program. Raises DCSyntaxError naming ``source``:line:column."""
    try:
        tree = _parser().parse(text)
    except _PARSE_ERRORS as e:
        line, col, bad, expected, _ = _syntax_error(e, text)
        if isinstance(e, lark.UnexpectedEOF):
            expected += " (a missing '.'?)"
        raise DCSyntaxError(f"{source}:{line}:{col}: syntax error: unexpected {bad}; expected {expected}") from None
    return _items(tree)


def _items(tree) -> list[Item]:
    items = []
    tf = _ToTerms()
    for node in tree.children:
        line, col = node.meta.line, node.meta.column
        kids = [tf.transform(k) if isinstance(k, lark.Tree) else k for k in node.children]
        if node.data == "directive":
            items.append(Item("directive", body=_flatten(kids[1]), line=line, column=col))
            continue
        head = kids[0]
        dist = None
        if isinstance(head, tuple) and head[0] == "~":
            head, dist = head[1], head[2]
        body = () if node.data == "fact" else _flatten(kids[2])
        if body == (Atom("true"),):
            body = ()
        items.append(Item("clause", head=head, dist=dist, body=body, line=line, column=col))
    return items


def _end_position(text: str) -> tuple[int, int]:
    lines = text.split("\n")
    return len(lines), len(lines[-1]) + 1


# parse_term parses a body as the clause  '$q' := BODY .
_BODY_HEAD = "'$q' := "
# The kinds of text parse_term is given (its ``what``), for "unexpected end of the query".
_TEXT_KINDS = ("query", "evidence", "action", "goal", "pattern")


@lru_cache(maxsize=4096)
def parse_term(text: str, what: str = "term"):
    """One body (a conjunction), e.g. a query ``goal:t`` or evidence ``coordX(o1):0 ~= 3``.
    Cached: queries and actions repeat at every step of a planner or filter (terms are immutable).
    A syntax error names the line and column in ``text`` itself, not in the clause it is parsed as."""
    body = text.rstrip().rstrip(".")  # leading spaces stay, so columns are the user's
    clause = f"{_BODY_HEAD}{body} ."
    try:
        tree = _parser().parse(clause)
    except _PARSE_ERRORS as e:
        line, col, bad, expected, at_end = _syntax_error(e, clause)
        if line == 1:
            col -= len(_BODY_HEAD)
        end = _end_position(body)
        if at_end or (line, col) >= end:  # at the " ." added above (or a comment hid it): the text stops too early
            kind = what.split(" ", 1)[0]
            line, col, bad = *end, f"end of the {kind if kind in _TEXT_KINDS else 'text'}"
        where = f"line {line}, column {col}" if "\n" in body else f"column {col}"
        raise DCSyntaxError(f"{what}, {where}: syntax error: unexpected {bad}; expected {expected}") from None
    items = _items(tree)
    if len(items) != 1 or items[0].kind != "clause":
        raise DCSyntaxError(f"{what}: expected one body, got {text!r}")
    return items[0].body


@lru_cache(maxsize=4096)
def parse_single(text: str, what: str = "term"):
    """One term, e.g. a random variable ``coordX(o1):t`` or an action ``tap(o1,right,10)``."""
    body = parse_term(text, what)
    if len(body) != 1:
        raise DCSyntaxError(f"{what}: expected one term, got {text!r}")
    return body[0]
