"""The reference sampler: the possible-world semantics of DC / DDC followed literally, one world
at a time. It is short and slow on purpose: it is the oracle the vectorised engine is tested against.

Generation of a world at one time (paper section 2.2): start from the state (the random variables
and facts a particle carries), then for each stratum, repeat until nothing changes: for every
distributional clause and every proof of its body in the partial world, sample the head variable
(once) and add it. Deterministic predicates are proved top-down (Prolog) against the partial world;
stratification guarantees that a negated goal only looks at complete lower strata.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from relaff_drake.dc import builtins as bi
from relaff_drake.dc.check import Analysis, analyse, walk
from relaff_drake.dc.errors import DCError
from relaff_drake.dc.program import Clause, Program, literal_time
from relaff_drake.dc.terms import (Atom, LList, Num, Struct, Timed, Var, functor_key, is_ground, rename,
                                   term_vars)

TRUE_ATOM, FALSE_ATOM = Atom("true"), Atom("false")


# ---- substitutions ------------------------------------------------------------------------------
def deref(t, s):
    while isinstance(t, Var) and t in s:
        t = s[t]
    return t


def resolve(t, s):
    t = deref(t, s)
    if isinstance(t, Struct):
        return Struct(t.functor, tuple(resolve(a, s) for a in t.args))
    if isinstance(t, LList):
        return LList(tuple(resolve(a, s) for a in t.items))
    if isinstance(t, Timed):
        return Timed(resolve(t.term, s), t.time)
    return t


def unify(a, b, s):
    """Most general unifier extending ``s`` (a new dict), or None."""
    a, b = deref(a, s), deref(b, s)
    if isinstance(a, Var):
        if a == b:
            return s
        return {**s, a: b}
    if isinstance(b, Var):
        return {**s, b: a}
    if isinstance(a, Struct) and isinstance(b, Struct):
        if a.functor != b.functor:
            return None
        xs, ys = a.args, b.args
    elif isinstance(a, LList) and isinstance(b, LList):
        xs, ys = a.items, b.items
    else:
        return s if a == b else None
    if len(xs) != len(ys):
        return None
    for x, y in zip(xs, ys):
        s = unify(x, y, s)
        if s is None:
            return None
    return s


def eval_arith(t, s, where: str) -> float:
    """Value of an arithmetic expression as a float; DCError for unbound variables and non-numbers."""
    t = deref(t, s)
    if isinstance(t, Num):
        return float(t.value)
    if isinstance(t, Var):
        raise DCError(f"{where}: unbound variable {_user_var(t)} in arithmetic")
    if isinstance(t, Atom) and t.name in bi.CONSTANTS:
        return bi.CONSTANTS[t.name]
    if isinstance(t, Struct) and bi.is_arith_op(t.functor, len(t.args)):
        return float(bi.apply_op(t.functor, [eval_arith(a, s, where) for a in t.args]))
    raise DCError(f"{where}: {resolve(t, s)} is not a number or arithmetic expression")


def _user_var(v: Var) -> str:
    """A variable's name as the user wrote it (renaming appends _<n>)."""
    name = v.name
    return name.rsplit("_", 1)[0] if "_" in name and name.rsplit("_", 1)[1].isdigit() and not name.startswith("_G") else name


# ---- distributions on one world -----------------------------------------------------------------
def eval_distribution(dist: Struct, s, where: str):
    """(name, params) with numbers as floats and finite supports as [(prob, value term)]."""
    name, args = dist.functor, dist.args
    if name == "val":
        v = resolve(args[0], s)
        if not is_ground(v):
            raise DCError(f"{where}: val({v}) is not ground")
        if isinstance(v, Struct) and bi.is_arith_op(v.functor, len(v.args)):
            v = Num(eval_arith(v, s, where))
        return name, [v]
    if name == "finite":
        lst = resolve(args[0], s)
        if not isinstance(lst, LList) or not all(isinstance(i, Struct) and i.functor == ":" for i in lst.items):
            raise DCError(f"{where}: finite takes a list [P1:V1, ...], got {lst}")
        pairs = [(eval_arith(i.args[0], s, where), resolve(i.args[1], s)) for i in lst.items]
        bi.check_probabilities([p for p, _ in pairs], where)
        return name, pairs
    if name == "uniform":
        lst = resolve(args[0], s)
        if not isinstance(lst, LList) or not lst.items:
            raise DCError(f"{where}: uniform takes a non-empty list of values, got {lst}")
        k = len(lst.items)
        return "finite", [(1.0 / k, v) for v in lst.items]
    if name == "bool":
        p = eval_arith(args[0], s, where)
        bi.check_probabilities([p, 1 - p], where)
        return "finite", [(p, TRUE_ATOM), (1 - p, FALSE_ATOM)]
    if name == "gaussian" and isinstance(deref(args[0], s), LList):
        mean = [eval_arith(m, s, where) for m in deref(args[0], s).items]
        cov = [eval_arith(c, s, where) for c in deref(args[1], s).items]
        d = len(mean)
        if len(cov) != d * d:
            raise DCError(f"{where}: a {d}-dimensional gaussian needs {d * d} covariance entries, got {len(cov)}")
        c = np.array(cov).reshape(d, d)
        if not np.allclose(c, c.T) or np.min(np.linalg.eigvalsh(c)) < -1e-12:
            raise DCError(f"{where}: gaussian covariance {cov} is not symmetric positive semi-definite")
        return "mvgaussian", [np.array(mean), c]
    params = [eval_arith(a, s, where) for a in args]
    bi.check_numeric_params(name, params, where)
    return name, params


def sample_value(name, params, rng):
    if name == "val":
        return params[0]
    if name == "finite":
        return params[int(bi.sample_index([p for p, _ in params], rng, 1)[0])][1]
    if name == "mvgaussian":
        return LList(tuple(Num(float(x)) for x in rng.multivariate_normal(params[0], params[1])))
    return Num(float(bi.sample_numeric(name, params, rng, 1)[0]))


def log_density(name, params, value) -> float:
    if name == "val":
        return 0.0 if _same_value(params[0], value) else -np.inf
    if name == "finite":
        p = sum(q for q, v in params if _same_value(v, value))
        return float(np.log(p)) if p > 0 else -np.inf
    if name == "mvgaussian":
        x = np.array([float(i.value) for i in value.items]) - params[0]
        c = params[1]
        return float(-0.5 * x @ np.linalg.solve(c, x) - 0.5 * np.log(np.linalg.det(2 * np.pi * c)))
    if not isinstance(value, Num):
        return -np.inf
    return float(bi.logpdf_numeric(name, params, float(value.value)))


def _same_value(a, b) -> bool:
    if isinstance(a, Num) and isinstance(b, Num):
        return abs(float(a.value) - float(b.value)) <= 1e-9 * max(1.0, abs(float(a.value)))
    return a == b


# ---- worlds -------------------------------------------------------------------------------------
@dataclass
class State:
    """What one particle carries from one time to the next."""

    t: int
    static_rv: dict  # ground term -> value
    rv: dict  # ground term -> value (state random variables at time t)
    facts: set  # ground atoms of state predicates at time t


@dataclass
class World:
    state: State
    cur_clauses: dict  # key -> [Clause] consulted top-down / forward-chained at the current time
    action: object = None
    static_rv: dict = field(default_factory=dict)
    cur_rv: dict = field(default_factory=dict)  # sampled at the current time
    defined_by: dict = field(default_factory=dict)  # (layer, ground) -> (clause, params)
    logw: float = 0.0


class Prover:
    """Top-down proofs against a (partial) world; the world may be None for pure static goals."""

    def __init__(self, an: Analysis, world: World | None = None):
        self.an = an
        self.world = world
        self.registry = an.registry

    def solve(self, goals: tuple, s: dict, where: str, depth: int = 0):
        if not goals:
            yield s
            return
        if depth > 2000:
            raise DCError(f"{where}: proof deeper than 2000 calls (infinite recursion?)")
        g, rest = deref(goals[0], s), goals[1:]
        for s2 in self._goal(g, s, where, depth):
            yield from self.solve(rest, s2, where, depth)

    def _goal(self, g, s, where, depth):
        term, time = literal_time(g)
        term = deref(term, s)
        if isinstance(term, Var):
            raise DCError(f"{where}: unbound variable {_user_var(term)} called as a goal")
        key = functor_key(term)
        args = term.args if isinstance(term, Struct) else ()
        f = key[0]
        if time is None:
            if key == (",", len(args)):
                yield from self.solve(args, s, where, depth + 1)
                return
            if key == ("true", 0):
                yield s
                return
            if key in (("fail", 0), ("false", 0)):
                return
            if key == ("\\+", 1):
                for _ in self.solve((args[0],), s, where, depth + 1):
                    return
                yield s
                return
            if key == ("~=", 2):
                rv, rtime = literal_time(deref(args[0], s))
                for ground, value in self._rv_items(rv, rtime, s, where):
                    s2 = unify(rv, ground, s)
                    if s2 is not None:
                        s2 = unify(args[1], value, s2)
                        if s2 is not None:
                            yield s2
                return
            if key == ("is", 2):
                s2 = unify(args[0], Num(eval_arith(args[1], s, where)), s)
                if s2 is not None:
                    yield s2
                return
            if f in bi.COMPARE and len(args) == 2:
                if bool(bi.COMPARE[f](eval_arith(args[0], s, where), eval_arith(args[1], s, where))):
                    yield s
                return
            if key == ("=", 2):
                s2 = unify(args[0], args[1], s)
                if s2 is not None:
                    yield s2
                return
            if key == ("\\=", 2):
                if unify(args[0], args[1], s) is None:
                    yield s
                return
            if key in (("==", 2), ("\\==", 2)):
                same = resolve(args[0], s) == resolve(args[1], s)
                if same == (f == "=="):
                    yield s
                return
            if key == ("between", 3):
                lo, hi = int(eval_arith(args[0], s, where)), int(eval_arith(args[1], s, where))
                x = deref(args[2], s)
                if isinstance(x, Var):
                    for i in range(lo, hi + 1):
                        yield {**s, x: Num(i)}
                elif isinstance(x, Num) and lo <= x.value <= hi and float(x.value).is_integer():
                    yield s
                return
            if key == ("member", 2):
                lst = resolve(args[1], s)
                if not isinstance(lst, LList):
                    raise DCError(f"{where}: member/2 needs a list, got {lst}")
                for item in lst.items:
                    s2 = unify(args[0], item, s)
                    if s2 is not None:
                        yield s2
                return
            if key == ("length", 2):
                lst = deref(args[0], s)
                if isinstance(lst, LList):
                    s2 = unify(args[1], Num(len(lst.items)), s)
                    if s2 is not None:
                        yield s2
                    return
                n = deref(args[1], s)
                if isinstance(lst, Var) and isinstance(n, Num):
                    yield {**s, lst: LList(tuple(Var(f"_L{i}_{id(s)}") for i in range(int(n.value))))}
                    return
                raise DCError(f"{where}: length/2 needs a list or a length")
            if key == ("findall", 3):
                found = [resolve(args[0], s2) for s2 in self.solve((args[1],), s, where, depth + 1)]
                s2 = unify(args[2], LList(tuple(found)), s)
                if s2 is not None:
                    yield s2
                return
            if self.registry is not None and key in self.registry:
                yield from self._registered(term, s, where)
                return
            if key == ("action", 1) and self.world is not None and self.world.action is not None:
                s2 = unify(args[0], self.world.action, s)
                if s2 is not None:
                    yield s2
            if key in self.an.static_rv:
                yield from self._defined(term, None, s, where)
                return
            for c in self.an.static.get(key, ()):
                yield from self._clause(c, term, s, where, depth)
            return
        # timed literal at the current time
        if key in self.an.timed_rv:
            yield from self._defined(term, time, s, where)
            return
        w = self.world
        if w is None:
            raise DCError(f"{where}: {term}:{time} needs a world")
        for fact in w.state.facts:
            if functor_key(fact) == key:
                s2 = unify(term, fact, s)
                if s2 is not None:
                    yield s2
        for c in w.cur_clauses.get(key, ()):
            yield from self._clause(c, term, s, where, depth)

    def _clause(self, c: Clause, term, s, where, depth):
        m: dict = {}
        head = rename(c.head, m)
        s2 = unify(term, head, s)
        if s2 is None:
            return
        body = tuple(rename(b, m) for b in c.body)
        yield from self.solve(body, s2, c.where, depth + 1)

    def _defined(self, term, time, s, where):
        for ground, _v in self._rv_items(term, time, s, where):
            s2 = unify(term, ground, s)
            if s2 is not None:
                yield s2

    def _rv_items(self, rv, time, s, where):
        w = self.world
        if w is None:
            raise DCError(f"{where}: {rv} is a random variable; it needs a world")
        rv = resolve(rv, s)
        key = functor_key(rv)
        tables = (w.static_rv,) if time is None else (w.state.rv, w.cur_rv)
        for table in tables:
            if is_ground(rv):
                if rv in table:
                    yield rv, table[rv]
                continue
            for g, v in list(table.items()):
                if functor_key(g) == key:
                    yield g, v

    def _registered(self, term, s, where):
        pred = self.registry.get(functor_key(term))
        vals = []
        for i, a in enumerate(term.args):
            a = resolve(a, s)
            if not is_ground(a):
                raise DCError(f"{where}: argument {i + 1} of {pred.name}/{pred.arity} is unbound")
            if isinstance(a, Num):
                vals.append(np.array([float(a.value)]))
            elif isinstance(a, Atom):
                vals.append(a.name)
            else:
                vals.append(str(a))
        if bool(bi.call_registered(pred, vals, 1)[0]):
            yield s


# ---- the engine ---------------------------------------------------------------------------------
def _strata(an: Analysis) -> dict:
    """Stratum number of each (layer, key) node: >= for positive, > for negative dependencies."""
    edges = []
    for c in an.program.clauses:
        if c.time == "t+1":
            continue
        hn = ("s" if c.time is None else "c",) + c.key
        for _k, term, time, neg in (x for g in c.body for x in walk(g)):
            if isinstance(term, (Atom, Struct)):
                key = functor_key(term)
                if time is None and key not in an.static:
                    continue
                edges.append((hn, ("s" if time is None else "c",) + key, neg))
    level: dict = {}
    for _ in range(len(edges) + 2):
        changed = False
        for h, b, neg in edges:
            need = level.get(b, 0) + (1 if neg else 0)
            if level.get(h, 0) < need:
                level[h] = need
                changed = True
        if not changed:
            break
    return level


class ReferenceEngine:
    """Literal possible-world sampling. Same query interface as the vectorised engine."""

    name = "reference"

    def __init__(self, program: Program, registry=None):
        self.program = program
        self.an = analyse(program, registry if registry is not None else bi.REGISTRY)
        level = _strata(self.an)
        self._rv_clauses = {}  # layer -> [(stratum, [clauses])]
        self._fresh_clauses: dict = {}  # id(clause) -> (clause, its copy with fresh variables)
        for layer, groups in (("static", [self.an.static]), ("prior", [self.an.prior, self.an.same]),
                              ("cur", [self.an.same])):
            by: dict = {}
            for g in groups:
                for key, cs in g.items():
                    for c in cs:
                        if c.dist is not None:
                            node = ("s" if c.time is None else "c",) + key
                            by.setdefault(level.get(node, 0), []).append(c)
            self._rv_clauses[layer] = sorted(by.items())

    # -- world generation --
    def _fresh(self, c: Clause) -> Clause:
        """The clause with each ``_`` its own variable, as the prover's calls rename them (in
        action(tap(M, left, _)), footprint(S, W, _) the two must not be one). Made once per clause."""
        hit = self._fresh_clauses.get(id(c))
        if hit is None:
            m: dict = {}
            hit = self._fresh_clauses[id(c)] = (c, replace(
                c, head=rename(c.head, m), body=tuple(rename(b, m) for b in c.body),
                dist=None if c.dist is None else rename(c.dist, m)))
        return hit[1]

    def _fixpoint(self, w: World, layer: str, rng, evidence: dict, apply_ev) -> None:
        for _level, clauses in self._rv_clauses[layer]:
            changed = True
            while changed:
                changed = False
                for c in map(self._fresh, clauses):
                    prover = Prover(self.an, w)
                    for s in list(prover.solve(c.body, {}, c.where)):
                        if self._define(w, c, s, rng, evidence, apply_ev):
                            changed = True

    def _define(self, w: World, c: Clause, s, rng, evidence, apply_ev) -> bool:
        head = resolve(c.head, s)
        if not is_ground(head):
            v = term_vars(head)[0]
            raise DCError(f"{c.where}: head {head} is not ground: variable {_user_var(v)} is not bound by the body")
        name, params = eval_distribution(c.dist, s, c.where)
        layer = "s" if c.time is None else "c"
        table = w.static_rv if c.time is None else w.cur_rv
        prev = w.defined_by.get((layer, head))
        if prev is not None:
            pc, pparams = prev
            if pc is not c:
                raise DCError(f"{c.where}: {head} is defined by two clauses in one world: {pc.where} and {c.where}")
            if not _same_params(pparams, (name, params)):
                raise DCError(f"{c.where}: {head} is defined twice by this clause with different parameters")
            return False
        w.defined_by[(layer, head)] = (c, (name, params))
        ev_key = (layer, head)
        if ev_key in evidence and apply_ev(c):
            value = evidence[ev_key]
            w.logw += log_density(name, params, value)
        else:
            value = sample_value(name, params, rng)
        table[head] = value
        return True

    def _materialise(self, w: World, clauses_by_key: dict, rng, evidence, facts: set, rvs: dict) -> None:
        """Evaluate next-state (or prior) clauses once on a complete world."""
        defined: dict = {}
        for key, cs in clauses_by_key.items():
            for c in map(self._fresh, cs):
                for s in list(Prover(self.an, w).solve(c.body, {}, c.where)):
                    head = resolve(c.head, s)
                    if not is_ground(head):
                        v = term_vars(head)[0]
                        raise DCError(f"{c.where}: head {head} is not ground: variable {_user_var(v)} is not bound by the body")
                    if c.dist is None:
                        facts.add(head)
                        continue
                    name, params = eval_distribution(c.dist, s, c.where)
                    if head in defined:
                        pc, pp = defined[head]
                        if pc is not c:
                            raise DCError(f"{c.where}: {head} is defined by two clauses in one world: {pc.where} and {c.where}")
                        if not _same_params(pp, (name, params)):
                            raise DCError(f"{c.where}: {head} is defined twice by this clause with different parameters")
                        continue
                    defined[head] = (c, (name, params))
                    if ("c", head) in evidence:
                        rvs[head] = evidence[("c", head)]
                        w.logw += log_density(name, params, rvs[head])
                    else:
                        rvs[head] = sample_value(name, params, rng)

    def _prior_one(self, rng, evidence):
        st = State(0, {}, {}, set())
        cur = {k: [c for c in cs if c.dist is None] for k, cs in list(self.an.prior.items()) + list(self.an.same.items())}
        w = World(st, {k: v for k, v in cur.items() if v})
        w.static_rv = st.static_rv
        state_keys = self.an.state_keys()
        self._fixpoint(w, "static", rng, evidence, lambda c: True)
        self._fixpoint(w, "prior", rng, evidence, lambda c: c.key in state_keys)
        for g, v in w.cur_rv.items():
            if functor_key(g) in state_keys:
                st.rv[g] = v
        for key, cs in self.an.prior.items():
            for c in cs:
                if c.dist is None:
                    for s in list(Prover(self.an, w).solve(c.body, {}, c.where)):
                        st.facts.add(resolve(c.head, s))
        return st, w.logw

    def _query_world(self, st: State, rng, ev) -> tuple[World, float]:
        """The current time's same-time variables built on ``st`` with evidence applied, and the
        world's log-weight (-inf where evidence names a same-time variable the world leaves undefined)."""
        same = set(self.an.same)
        w = self._world(st, None, rng, ev, lambda c: c.key in same)
        for (layer, g) in ev:
            if layer == "c" and functor_key(g) in same and g not in w.cur_rv:
                return w, -np.inf
        return w, w.logw

    def _world(self, st: State, action, rng, evidence, apply_ev) -> World:
        cur = {k: [c for c in cs if c.dist is None] for k, cs in self.an.same.items()}
        w = World(st, {k: v for k, v in cur.items() if v}, action=action)
        w.static_rv = st.static_rv
        self._fixpoint(w, "cur", rng, evidence, apply_ev)
        return w

    # -- the interface shared with the vectorised engine --
    def prior(self, n: int, rng, evidence=None):
        ev = _evidence_keys(evidence)
        out, logw = [], np.zeros(n)
        for i in range(n):
            st, lw = self._prior_one(rng, ev)
            out.append(st)
            logw[i] = lw
        return RefParticles(out, logw + self._missing(out, ev, "prior"))

    def step(self, parts: "RefParticles", actions, rng, evidence=None):
        ev = _evidence_keys(evidence)
        acts = _action_list(actions, len(parts.states))
        out, logw = [], parts.log_weights.copy()
        for i, st in enumerate(parts.states):
            w = self._world(st, acts[i], rng, {}, lambda c: False)
            nst = State(st.t + 1, st.static_rv, {}, set())
            self._materialise(w, self.an.trans, rng, ev, nst.facts, nst.rv)
            logw[i] += w.logw
            out.append(nst)
        return RefParticles(out, logw + self._missing(out, ev, "step"))

    def _missing(self, states, ev, when) -> np.ndarray:
        """-inf where a piece of state evidence is undefined."""
        out = np.zeros(len(states))
        for (layer, g) in ev:
            key = functor_key(g)
            if layer == "s" and when == "prior":
                out[[g not in st.static_rv for st in states]] = -np.inf
            elif layer == "c" and key in self.an.state_keys():
                out[[g not in st.rv for st in states]] = -np.inf
        return out

    def holds(self, parts: "RefParticles", body, rng, evidence=None):
        """(bool array, log-weight increments) of ``body`` at the particles' time; evidence on
        same-time variables is applied by likelihood weighting."""
        body = _as_body(body)
        _check_time0(body, parts)
        ev = _evidence_keys(evidence)
        res, lw = np.zeros(len(parts.states), bool), np.zeros(len(parts.states))
        for i, st in enumerate(parts.states):
            w, lw[i] = self._query_world(st, rng, ev)
            if parts.log_weights[i] + lw[i] > -np.inf:  # a world the evidence excludes is not looked at
                res[i] = any(True for _ in Prover(self.an, w).solve(body, {}, "query"))
        return res, lw

    def value(self, parts: "RefParticles", term, rng, evidence=None):
        """(values float array, defined bool array, log-weight increments) of a ground random variable."""
        if isinstance(term, str):
            from relaff_drake.dc.parser import parse_single
            term = parse_single(term, "term")
        rv, time = literal_time(term)
        _check_time0((term,), parts)
        ev = _evidence_keys(evidence)
        vals, dfn, lw = np.zeros(len(parts.states)), np.zeros(len(parts.states), bool), np.zeros(len(parts.states))
        for i, st in enumerate(parts.states):
            w, lw[i] = self._query_world(st, rng, ev)
            table = w.static_rv if time is None else {**st.rv, **w.cur_rv}
            if rv in table and parts.log_weights[i] + lw[i] > -np.inf:
                v = table[rv]
                if not isinstance(v, Num):
                    raise DCError(f"{term} has the non-numeric value {v}; expectation needs numbers")
                vals[i], dfn[i] = float(v.value), True
        return vals, dfn, lw


@dataclass
class RefParticles:
    states: list
    log_weights: np.ndarray

    @property
    def n(self) -> int:
        return len(self.states)


def _same_params(a, b) -> bool:
    na, pa = a
    nb, pb = b
    if na != nb or len(pa) != len(pb):
        return False
    for x, y in zip(pa, pb):
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif isinstance(x, tuple) and isinstance(y, tuple):
            if x[0] != y[0] or x[1] != y[1]:
                return False
        elif x != y:
            return False
    return True


def _evidence_keys(evidence) -> dict:
    """{(layer, ground term): value term} from {term or text: value}."""
    from relaff_drake.dc.query import normalise_evidence
    return normalise_evidence(evidence)


def _action_list(actions, n):
    from relaff_drake.dc.parser import parse_single
    if actions is None:
        return [None] * n
    if isinstance(actions, (str, Struct, Atom)):
        actions = [actions] * n
    return [parse_single(a, "action") if isinstance(a, str) else a for a in actions]


def _check_time0(body, parts) -> None:
    """``:0`` in a query means time 0: refused once the particles are later (as in the vectorised engine)."""
    t = parts.states[0].t if parts.states else 0
    for g in body:
        for _k, term, time, _n in walk(g):
            if time == "0" and t > 0:
                raise DCError(f"query: {term}:0 refers to time 0, but the particles are at a later time")
            if time == "t+1":
                raise DCError(f"query: {term}:t+1 cannot be used in a body or query")


def _as_body(body) -> tuple:
    from relaff_drake.dc.parser import parse_term
    return parse_term(body, "query") if isinstance(body, str) else tuple(body)
