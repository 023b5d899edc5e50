"""Static checks of a program, shared by both engines: time use, definitions, and stratification.

Produces an ``Analysis``: the clauses by layer, which predicates are random variables, which are
state predicates, which static ones are *pure* (independent of any random variable, so a Prolog
solver can answer them once for all particles).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from relaff_drake.dc.errors import DCError, UndefinedPredicate
from relaff_drake.dc.program import BUILTINS, Clause, Program, literal_time
from relaff_drake.dc.terms import Atom, Struct, Var, functor_key

ALLOWED_BODY_TIMES = {None: {None}, "0": {None, "0"}, "t": {None, "t"}, "t+1": {None, "t"}}


def walk(goal, negative: bool = False):
    """Yield (kind, term, time, negative) for every predicate use inside a goal; kind is 'call'
    (a literal) or 'value' (the random variable of ``T ~= V``). Descends into \\+, findall and ','."""
    if isinstance(goal, Struct):
        f, n = goal.functor, len(goal.args)
        if f == "\\+" and n == 1:
            yield from walk(goal.args[0], True)
            return
        if f == "," :
            for g in goal.args:
                yield from walk(g, negative)
            return
        if f == "findall" and n == 3:
            yield from walk(goal.args[1], True)  # findall is not monotone: treat like negation
            return
        if f == "~=" and n == 2:
            term, time = literal_time(goal.args[0])
            yield ("value", term, time, negative)
            return
    term, time = literal_time(goal)
    yield ("call", term, time, negative)


@dataclass
class Analysis:
    program: Program
    static: dict = field(default_factory=dict)  # key -> [Clause] (no time)
    prior: dict = field(default_factory=dict)  # key -> [Clause] (:0 heads)
    trans: dict = field(default_factory=dict)  # key -> [Clause] (:t+1 heads)
    same: dict = field(default_factory=dict)  # key -> [Clause] (:t heads)
    static_rv: set = field(default_factory=set)  # static keys defined by distributional clauses
    timed_rv: set = field(default_factory=set)  # timed keys defined by distributional clauses
    pure_static: set = field(default_factory=set)  # static keys that depend on no random variable
    registry: object = None

    def state_keys(self) -> set:
        return set(self.prior) | set(self.trans)

    def timed_defined(self, key) -> bool:
        return key in self.prior or key in self.trans or key in self.same


def _kind(c: Clause) -> str:
    return "random variable" if c.dist is not None else "deterministic predicate"


def _name(key) -> str:
    return f"{key[0]}/{key[1]}"


def analyse(program: Program, registry) -> Analysis:
    """Check ``program`` and index it. Raises DCError naming file:line and the reason."""
    a = Analysis(program, registry=registry)
    layers = {None: a.static, "0": a.prior, "t+1": a.trans, "t": a.same}
    for c in program.clauses:
        layers[c.time].setdefault(c.key, []).append(c)

    # A timed predicate is either a state predicate (:0 / :t+1) or a same-time one (:t).
    for key, cs in a.same.items():
        other = a.prior.get(key) or a.trans.get(key)
        if other:
            raise DCError(f"{cs[0].where}: {_name(key)} is defined at :t here and at :{other[0].time} at "
                          f"{other[0].where}; a predicate is either state (:0/:t+1) or same-time (:t), not both")
    # A predicate is either a random variable or a deterministic predicate.
    for group, rvset in (([a.static], a.static_rv), ([a.prior, a.trans, a.same], a.timed_rv)):
        seen: dict = {}
        for layer in group:
            for key, cs in layer.items():
                for c in cs:
                    if key in seen and (seen[key].dist is None) != (c.dist is None):
                        s = seen[key]
                        raise DCError(f"{c.where}: {_name(key)} is a {_kind(c)} here but a {_kind(s)} at {s.where}")
                    seen.setdefault(key, c)
                    if c.dist is not None:
                        rvset.add(key)

    for c in program.clauses:
        for kind, term, time, _neg in _walk_body(c.body):
            check_use(a, kind, term, time, ALLOWED_BODY_TIMES[c.time], c.where, c.time)

    _stratify(a)
    _pure_static(a)
    return a


def _walk_body(body):
    for g in body:
        yield from walk(g)


def check_use(a: Analysis, kind, term, time, allowed, where, head_time) -> None:
    """One predicate use: its time is allowed here and something defines it."""
    if isinstance(term, Var):
        raise DCError(f"{where}: a variable ({term}) cannot be called as a goal")
    if not isinstance(term, (Atom, Struct)):
        raise DCError(f"{where}: {term} is not a goal")
    if time not in allowed:
        ctx = f"a clause with head time :{head_time}" if head_time else ("a clause without time" if head_time is None else "")
        ok = ", ".join(":" + t if t else "no time" for t in sorted(allowed, key=str))
        raise DCError(f"{where}: {term}:{time if time else ''} uses time :{time} in {ctx}; allowed here: {ok}"
                      if time else f"{where}: {term} has no time in {ctx}")
    key = functor_key(term)
    if time is None:
        if kind == "call" and (key in BUILTINS or (a.registry is not None and key in a.registry)):
            return
        if key == ("action", 1):
            return
        if key not in a.static:
            raise _unknown(a, key, f"{where}: unknown predicate {_name(key)}")
        if kind == "value" and key not in a.static_rv:
            raise DCError(f"{where}: {term} ~= ... but {_name(key)} is not a random variable "
                          f"(no distributional clause defines it)")
    else:
        if not a.timed_defined(key):
            raise _unknown(a, key, f"{where}: unknown predicate {_name(key)}:{time}")
        if kind == "value" and key not in a.timed_rv:
            raise DCError(f"{where}: {term}:{time} ~= ... but {_name(key)} is not a random variable "
                          f"(no distributional clause defines it)")


def _unknown(a: Analysis, key, message: str) -> DCError:
    """The error for a use of ``key`` that nothing defines as used: defined only with (or only
    without) a time is a DCError saying so; defined nowhere is an UndefinedPredicate."""
    if key in a.static:
        return DCError(message + " with a time (it is defined without time)")
    if a.timed_defined(key):
        return DCError(message + " without time (it is defined with a time suffix)")
    return UndefinedPredicate(message + " (no clause defines it)", _name(key))


def _stratify(a: Analysis) -> None:
    """Refuse negation through recursion at one time: a cycle of same-time dependencies that
    passes through \\+ (or findall)."""
    edges: dict = {}
    where: dict = {}
    for c in a.program.clauses:
        if c.time == "t+1":
            continue  # its body is the previous time: no same-time dependency
        hn = ("s" if c.time is None else "c",) + c.key
        edges.setdefault(hn, set())
        for _kind, term, time, neg in _walk_body(c.body):
            if not isinstance(term, (Atom, Struct)):
                continue
            key = functor_key(term)
            if time is None and key not in a.static:
                continue  # builtin or registered
            bn = ("s" if time is None else "c",) + key
            edges[hn].add((bn, neg))
            where.setdefault((hn, bn, neg), c.where)
    comp = _scc(edges)
    for (u, v, neg), w in where.items():
        if neg and comp.get(u) is not None and comp.get(u) == comp.get(v):
            members = sorted(n for n, k in comp.items() if k == comp[u])
            cyc = ", ".join(_node(n) for n in members)
            raise DCError(f"{w}: negation is not stratified: {_node(u)} depends on \\+ {_node(v)}, which depends "
                          f"on {_node(u)} again (cycle through {cyc})")


def _node(n) -> str:
    return f"{n[1]}/{n[2]}" + (":t" if n[0] == "c" else "")


def _scc(edges: dict) -> dict:
    """Tarjan's strongly connected components: node -> component id."""
    index, low, comp, stack, on = {}, {}, {}, [], set()
    counter = [0]
    nodes = set(edges) | {v for vs in edges.values() for v, _ in vs}

    def visit(root):
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = counter[0]; counter[0] += 1
        stack.append(root); on.add(root)
        while work:
            node, it = work[-1]
            advanced = False
            for v, _neg in it:
                if v not in index:
                    index[v] = low[v] = counter[0]; counter[0] += 1
                    stack.append(v); on.add(v)
                    work.append((v, iter(sorted(edges.get(v, ())))))
                    advanced = True
                    break
                if v in on:
                    low[node] = min(low[node], index[v])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                while True:
                    w = stack.pop(); on.discard(w)
                    comp[w] = node
                    if w == node:
                        break

    for n in sorted(nodes):
        if n not in index:
            visit(n)
    return comp


def _pure_static(a: Analysis) -> None:
    """Static predicates whose truth depends on no random variable (fixpoint from below)."""
    impure = set(a.static_rv) | {("action", 1)}
    changed = True
    while changed:
        changed = False
        for key, cs in a.static.items():
            if key in impure:
                continue
            for c in cs:
                if any(kind == "value" or time is not None or (functor_key(t) in impure if isinstance(t, (Atom, Struct)) else False)
                       for kind, t, time, _ in _walk_body(c.body)):
                    impure.add(key)
                    changed = True
                    break
    a.pure_static = set(a.static) - impure
