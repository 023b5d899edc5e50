"""The vectorised engine: a DC / DDC program compiled, over its finite domain, into straight-line
numpy code that runs on N particles at once.

Compilation ("grounding") walks the clauses symbolically. A logical variable is bound either to a
ground term (the same for every particle: objects, program constants, the action of a group) or to a
*register*, an (N,) array that differs between particles (a coordinate, a distance, a sampled value).
Each proof path of a body becomes a branch with a boolean mask register (the particles where that
path holds). Comparisons and definedness become mask operations, distributions become masked
samplers, and a ground random variable is computed once per plan, when first needed. The result is
a list of small closures (a *plan*) cached per context: the prior, one DDC step per action term,
one query. Running a plan costs only numpy calls.

What it refuses (VectorizeError, with the reason): recursion through predicates whose truth depends
on random values, findall over such goals, multivariate gaussians, clause heads whose arguments take
continuous random values. The reference engine runs those.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relaff_drake.dc import builtins as bi
from relaff_drake.dc.check import analyse, walk
from relaff_drake.dc.errors import DCError, VectorizeError
from relaff_drake.dc.parser import parse_single, parse_term
from relaff_drake.dc.program import Program, literal_time
from relaff_drake.dc.query import normalise_evidence
from relaff_drake.dc.reference import Prover, _user_var, deref, resolve
from relaff_drake.dc.terms import (Atom, LList, Num, Struct, Timed, Var, functor_key, is_ground, rename,
                                   term_vars)


class Reg:
    """A register: an (N,) array computed at run time. kind: 'num' (float), 'sym' (codes into the
    engine's symbol table), 'bool'. support: the finite set of values it can take, if known."""

    __slots__ = ("i", "kind", "support")

    def __init__(self, i, kind, support=None):
        self.i, self.kind, self.support = i, kind, support

    def __repr__(self):
        return f"<r{self.i}:{self.kind}>"


# ---- substitution helpers that know registers -------------------------------------------------------
# (walking and resolving substitutions is the reference engine's deref/resolve: a register is a
# leaf term to them, like a number)
def _has_reg(t) -> bool:
    if isinstance(t, Reg):
        return True
    if isinstance(t, Struct):
        return any(_has_reg(a) for a in t.args)
    if isinstance(t, LList):
        return any(_has_reg(a) for a in t.items)
    if isinstance(t, Timed):
        return _has_reg(t.term)
    return False


def _unify(a, b, s, conds):
    """Unify; equalities that involve registers are appended to ``conds`` (checked per particle)."""
    a, b = deref(a, s), deref(b, s)
    if isinstance(a, Var):
        return s if a == b else {**s, a: b}
    if isinstance(b, Var):
        return {**s, b: a}
    if isinstance(a, Reg) or isinstance(b, Reg):
        if a is b:
            return s
        conds.append((a, b))
        return s
    if isinstance(a, Struct) and isinstance(b, Struct):
        if a.functor != b.functor or len(a.args) != len(b.args):
            return None
        for x, y in zip(a.args, b.args):
            s = _unify(x, y, s, conds)
            if s is None:
                return None
        return s
    if isinstance(a, LList) and isinstance(b, LList):
        if len(a.items) != len(b.items):
            return None
        for x, y in zip(a.items, b.items):
            s = _unify(x, y, s, conds)
            if s is None:
                return None
        return s
    return s if a == b else None


@dataclass
class Env:
    """What a plan sees when it runs."""

    n: int
    rng: np.random.Generator
    value: np.ndarray  # (V, n) state values at the current time
    defined: np.ndarray  # (V, n)
    ev: dict  # evidence key -> value (float or symbol code)
    act: np.ndarray | None = None  # (free positions, n) a template plan's per-particle action arguments


@dataclass
class Plan:
    ops: list
    nreg: int
    writes: list = field(default_factory=list)  # (row, def, value) state outputs
    result: object = None  # plan-specific: mask / (def, value) / [(term, mask)]
    logw: list = field(default_factory=list)  # registers of log-weight increments
    version: int = 0
    # per op, the registers no later op reads and no output needs: dropped after it, so a run's
    # working set is its live registers, not all of them (a 185-op plan on 4,000 particles holds
    # 6 MB otherwise, far more than the core's cache)
    frees: list | None = None

    def run(self, env: Env) -> list:
        R = [None] * self.nreg
        with np.errstate(all="ignore"):
            # freeing costs a Python loop per op: only worth it when the registers outgrow the cache
            if self.frees is None or env.n * self.nreg < FREE_ABOVE:
                for op in self.ops:
                    op(R, env)
            else:
                for op, dead in zip(self.ops, self.frees):
                    op(R, env)
                    for i in dead:
                        R[i] = None
        return R

    def plan_frees(self, reads: list) -> "Plan":
        """Set ``frees`` from each op's read registers (reads[k] for ops[k]); returns self."""
        keep: set = set()
        _collect_regs((self.writes, self.result, self.logw), keep)
        last: dict = {}
        for k, rs in enumerate(reads):
            for i in rs:
                last[i] = k
        frees = [[] for _ in self.ops]
        for i, k in last.items():
            if i not in keep:
                frees[k].append(i)
        self.frees = [tuple(f) for f in frees]
        return self


def _get(R, x):
    return R[x.i] if isinstance(x, Reg) else x


def _collect_regs(x, out: set) -> None:
    """The indices of every register in a nest of tuples / lists / dicts."""
    if isinstance(x, Reg):
        out.add(x.i)
    elif isinstance(x, (tuple, list)):
        for y in x:
            _collect_regs(y, out)
    elif isinstance(x, dict):
        for y in x.values():
            _collect_regs(y, out)


@dataclass
class ParticleSet:
    """N particles at time ``t``: each ground state variable (a row, see VectorEngine.state_names)
    has a value and a defined flag per particle; ``log_weights`` are the particles' log-weights."""

    t: int
    value: np.ndarray  # (V, N) float64; symbolic values are codes into VectorEngine.symbols
    defined: np.ndarray  # (V, N) bool
    log_weights: np.ndarray  # (N,)

    @property
    def n(self) -> int:
        return self.log_weights.shape[0]

    def take(self, idx) -> "ParticleSet":
        """The particles at ``idx`` (e.g. resampling indices)."""
        # np.take along an axis is about twice as fast as fancy indexing value[:, idx]
        return ParticleSet(self.t, np.take(self.value, idx, axis=1), np.take(self.defined, idx, axis=1),
                           self.log_weights[idx])

    def weights(self) -> np.ndarray:
        """Normalised weights (sum 1)."""
        lw = self.log_weights
        if not np.isfinite(lw).any():
            raise DCError("every particle has weight zero")
        w = np.exp(lw - lw[np.isfinite(lw)].max())
        return w / w.sum()


# A run drops dead registers when particles x registers exceed this (x 8 bytes: ~1 MB, the L2 cache).
FREE_ABOVE = 131_072

# Plans run on blocks of at most this many particles: (CHUNK,) float arrays (64 KB) stay in cache and
# on the allocator's heap; larger temporaries would be fresh pages, page-faulted on every operation.
CHUNK = 8192


def _chunks(lo: int, hi: int):
    for a in range(lo, hi, CHUNK):
        yield slice(a, min(a + CHUNK, hi))


class Compiler:
    """Builds one plan. ctx: 'prior' | 'step' | 'eval'."""

    def __init__(self, eng: "VectorEngine", ctx: str, action=None, time0: bool = False, ev_keys=frozenset(),
                 full_rows=frozenset(), template=None):
        self.eng, self.an, self.ctx = eng, eng.an, ctx
        self.full_rows = full_rows  # state rows defined in every particle: their masks are None
        self.action, self.time0 = action, time0 or ctx == "prior"
        self.ev_keys = ev_keys
        self.ops: list = []
        self.reads: list = []  # per op, the registers it reads (liveness: Plan.frees)
        self.nreg = 0
        self.memo: dict = {}  # (layer, ground) -> (def, value)
        self.enum_memo: dict = {}
        self.active: list = []  # ground variables / predicates being computed (recursion check)
        self.logw: list = []
        self.state_keys = self.an.state_keys()
        # mask register -> the set of (register, polarity) literals it is the conjunction of; lets
        # provably disjoint clause bodies (a frame rule's D vs \+ D) skip their runtime overlap check
        self.lits: dict = {}
        self.cse: dict = {}  # (f, kind, support, inputs) -> register
        self.neg: dict = {}  # register of "not x" -> register of x
        self.filtered: dict = {}  # id(clause list) -> (the list, its clauses that the action allows)
        self.eqc: dict = {}  # mask register of "x == constant" -> (register of x, constant's code)
        if template is not None:
            self.action = self.template_action(template)

    def template_action(self, template):
        """The action term of a template plan: its free arguments are registers loaded from Env.act
        (row j of it for the j-th free position), so clauses on e.g. action(tap(M, right, 10))
        become masks. template: (functor, (('c', term) | ('r', kind, support), ...))."""
        functor, spec = template
        args, j = [], 0
        for part in spec:
            if part[0] == "c":
                args.append(part[1])
                continue
            r = self.reg(part[1], part[2])
            ri, row = r.i, j

            def op(R, E, ri=ri, row=row):
                R[ri] = E.act[row]
            self.emit(op)
            args.append(r)
            j += 1
        return Struct(functor, tuple(args))

    # ---- registers and ops ------------------------------------------------------------------------
    def reg(self, kind, support=None) -> Reg:
        r = Reg(self.nreg, kind, support)
        self.nreg += 1
        return r

    def emit(self, op, reads=()) -> None:
        """Append an op; ``reads``: the indices of the registers it reads (all of them: a register
        is dropped after its last reader)."""
        self.ops.append(op)
        self.reads.append(tuple(reads))

    def fn(self, f, args, kind="num", support=None) -> Reg:
        """A register computed as f(*args) (args: registers or constants). f is pure, so the same
        computation on the same inputs is reused (common subexpressions, e.g. XO - 10 for every S)."""
        try:
            key = (f, kind, support, tuple(("r", x.i) if isinstance(x, Reg) else ("c", x) for x in args))
            hash(key)
        except TypeError:
            key = None
        if key is not None and key in self.cse:
            return self.cse[key]
        o = self._fn(f, args, kind, support)
        if key is not None:
            self.cse[key] = o
        return o

    def _fn(self, f, args, kind, support) -> Reg:
        o = self.reg(kind, support)
        oi = o.i
        if len(args) == 2 and isinstance(args[0], Reg) and isinstance(args[1], Reg):
            a, b = args[0].i, args[1].i

            def op(R, E):
                R[oi] = f(R[a], R[b])
        elif len(args) == 2 and isinstance(args[0], Reg):
            a, b = args[0].i, args[1]

            def op(R, E):
                R[oi] = f(R[a], b)
        elif len(args) == 2 and isinstance(args[1], Reg):
            a, b = args[0], args[1].i

            def op(R, E):
                R[oi] = f(a, R[b])
        elif len(args) == 1 and isinstance(args[0], Reg):
            a = args[0].i

            def op(R, E):
                R[oi] = f(R[a])
        else:
            regs = [(j, x.i) for j, x in enumerate(args) if isinstance(x, Reg)]
            base = list(args)

            def op(R, E):
                vals = list(base)
                for j, i in regs:
                    vals[j] = R[i]
                R[oi] = f(*vals)
        self.emit(op, [x.i for x in args if isinstance(x, Reg)])
        return o

    # masks: None = every particle, False = none, Reg = some
    def m_and(self, a, b):
        if a is False or b is False:
            return False
        if a is None:
            return b
        if b is None:
            return a
        if a is b:
            return a
        o = self.fn(np.logical_and, [a, b], "bool")
        self.lits[o.i] = self._lits(a) | self._lits(b)
        return o

    def _lits(self, m) -> frozenset:
        return self.lits.get(m.i, frozenset()) | {(m.i, True)}

    def disjoint(self, a, b) -> bool:
        """True when masks a and b can never hold in the same particle (x and not x as conjuncts)."""
        if a is False or b is False:
            return True
        if a is None or b is None:
            return False
        la, lb = self._lits(a), self._lits(b)
        if any((r, not pol) in lb for r, pol in la):
            return True
        # x == c1 and x == c2 with c1 != c2 (a template's arm = left vs arm = right)
        ea = {self.eqc[r] for r, pol in la if pol and r in self.eqc}
        return any(self.eqc[r][0] == x and self.eqc[r][1] != c for r, pol in lb if pol and r in self.eqc
                   for x, c in ea)

    def m_or(self, ms):
        ms = [m for m in ms if m is not False]
        if not ms:
            return False
        if any(m is None for m in ms):
            return None
        ids = {m.i for m in ms}
        if any(self.neg.get(i) in ids for i in ids):
            return None  # x or not x (a frame rule's two clauses): defined everywhere
        out = ms[0]
        for m in ms[1:]:
            out = self.fn(np.logical_or, [out, m], "bool")
        return out

    def m_not(self, m):
        if m is None:
            return False
        if m is False:
            return None
        o = self.fn(np.logical_not, [m], "bool")
        self.lits[o.i] = frozenset({(m.i, False)})
        self.neg[o.i] = m.i
        return o

    def eq(self, x, y):
        """Mask where x == y (registers or ground terms)."""
        if not isinstance(x, Reg):
            x, y = y, x
        if not isinstance(x, Reg):
            return None if _same(x, y) else False
        if isinstance(y, Reg):
            if x.kind != y.kind:
                return False
            return self.fn(np.equal, [x, y], "bool")
        if x.kind == "num":
            if not isinstance(y, Num) or (x.support is not None and not any(_same(y, v) for v in x.support)):
                return False
            return self._eq_const(x, float(y.value))
        if x.support is not None and not any(_same(y, v) for v in x.support):
            return False
        return self._eq_const(x, float(self.eng.code(y)))

    def _eq_const(self, x, c):
        o = self.fn(np.equal, [x, c], "bool")
        self.eqc[o.i] = (x.i, c)
        return o

    def conds_mask(self, m, conds):
        for x, y in conds:
            m = self.m_and(m, self.eq(x, y))
            if m is False:
                return False
        return m

    # ---- arithmetic --------------------------------------------------------------------------------
    def arith(self, t, s, where):
        t = deref(t, s)
        if isinstance(t, Reg):
            if t.kind == "num":
                return t
            raise VectorizeError(f"{where}: a symbolic random value is used in arithmetic")
        if isinstance(t, Num):
            return float(t.value)
        if isinstance(t, Var):
            raise DCError(f"{where}: unbound variable {_user_var(t)} in arithmetic")
        if isinstance(t, Atom) and t.name in bi.CONSTANTS:
            return bi.CONSTANTS[t.name]
        if isinstance(t, Struct) and bi.is_arith_op(t.functor, len(t.args)):
            args = [self.arith(a, s, where) for a in t.args]
            f = bi.BINARY[t.functor] if len(args) == 2 else bi.UNARY[t.functor]
            if not any(isinstance(a, Reg) for a in args):
                return float(bi.apply_op(t.functor, args))
            return self.fn(f, args)
        raise DCError(f"{where}: {resolve(t, s)} is not a number or arithmetic expression")

    # ---- bodies ------------------------------------------------------------------------------------
    def solve(self, goals, branches, where):
        for g in goals:
            out = []
            for b in branches:
                out.extend(self.goal(g, b, where))
            branches = out
            if not branches:
                break
        return branches

    def goal(self, g, b, where):
        s, m = b
        term, time = literal_time(deref(g, s))
        term = deref(term, s)
        if isinstance(term, Var):
            raise DCError(f"{where}: unbound variable {_user_var(term)} called as a goal")
        if isinstance(term, Reg):
            raise VectorizeError(f"{where}: a random value is called as a goal")
        key = functor_key(term)
        args = term.args if isinstance(term, Struct) else ()
        f = key[0]
        if time is not None:
            return self.timed_goal(term, time, key, b, where)
        if f == ",":
            return self.solve(args, [b], where)
        if key == ("true", 0):
            return [b]
        if key in (("fail", 0), ("false", 0)):
            return []
        if key == ("\\+", 1):
            sub = self.solve((args[0],), [(s, None)], where)
            nm = self.m_and(m, self.m_not(self.m_or([bm for _, bm in sub])))
            return [] if nm is False else [(s, nm)]
        if key == ("~=", 2):
            rv, rtime = literal_time(deref(args[0], s))
            out = []
            for s2, m2, val in self.rv_matches(rv, rtime, (s, m), where):
                conds = []
                s3 = _unify(args[1], val, s2, conds)
                if s3 is not None:
                    m3 = self.conds_mask(m2, conds)
                    if m3 is not False:
                        out.append((s3, m3))
            return out
        if key == ("is", 2):
            return self.unify_branch(args[0], self._num_term(self.arith(args[1], s, where)), s, m)
        if f in bi.COMPARE and len(args) == 2:
            x, y = self.arith(args[0], s, where), self.arith(args[1], s, where)
            if not isinstance(x, Reg) and not isinstance(y, Reg):
                return [b] if bool(bi.COMPARE[f](x, y)) else []
            nm = self.m_and(m, self.fn(bi.COMPARE[f], [x, y], "bool"))
            return [] if nm is False else [(s, nm)]
        if key == ("=", 2):
            return self.unify_branch(args[0], args[1], s, m)
        if key in (("\\=", 2), ("==", 2), ("\\==", 2)):
            # eq: mask where the two sides are equal (None: always, False: never)
            if f == "\\=":
                conds = []
                if _unify(args[0], args[1], s, conds) is None:
                    return [b]
                eq = self.conds_mask(None, conds)
            else:
                x, y = resolve(args[0], s), resolve(args[1], s)
                conds = []
                r = _unify(x, y, {}, conds) if (_has_reg(x) or _has_reg(y)) else None
                if r is not None and not r:
                    eq = self.conds_mask(None, conds)
                else:
                    eq = None if x == y else False
            nm = self.m_and(m, eq if f == "==" else self.m_not(eq))
            return [] if nm is False else [(s, nm)]
        if self.eng.registry is not None and key in self.eng.registry:
            return self.registered(term, b, where)
        if key in (("between", 3), ("member", 2), ("length", 2), ("findall", 3)):
            return self.static_call(term, b, where, builtin=True)
        if key == ("action", 1):
            out = []
            if self.action is not None:
                conds = []
                s2 = _unify(args[0], self.action, s, conds)
                if s2 is not None:
                    m2 = self.conds_mask(m, conds)
                    if m2 is not False:
                        out.append((s2, m2))
            return out + self.inline(term, self.an.static.get(key, ()), b, where)
        if key in self.an.static_rv:
            return [(s2, m2) for s2, m2, _ in self.rv_matches(term, None, b, where)]
        if key in self.an.pure_static and not _has_reg(resolve(term, s)):
            return self.static_call(term, b, where)
        return self.inline(term, self.an.static.get(key, ()), b, where)

    def timed_goal(self, term, time, key, b, where):
        self.check_time(time, term, where)
        s, m = b
        if key in self.an.timed_rv:
            return [(s2, m2) for s2, m2, _ in self.rv_matches(term, time, b, where)]
        if key in self.state_keys:
            if self.ctx == "prior":
                return self.inline(term, self.an.prior.get(key, ()), b, where, "c")
            return [(s2, m2) for s2, m2, _ in self.rv_matches(term, time, b, where)]
        return self.inline(term, self.an.same.get(key, ()), b, where, "c")

    def check_time(self, time, term, where):
        if time == "t+1":
            raise DCError(f"{where}: {term}:t+1 cannot be used in a body or query")
        if time == "0" and not self.time0:
            raise DCError(f"{where}: {term}:0 refers to time 0, but the particles are at a later time")

    def unify_branch(self, x, y, s, m):
        conds = []
        s2 = _unify(x, y, s, conds)
        if s2 is None:
            return []
        m2 = self.conds_mask(m, conds)
        return [] if m2 is False else [(s2, m2)]

    @staticmethod
    def _num_term(v):
        return v if isinstance(v, Reg) else Num(v)

    def inline(self, term, clauses, b, where, layer="s"):
        """Unfold a deterministic predicate: the union of its clauses' branches. A ground call is
        computed once per plan (its mask is memoised)."""
        s, m = b
        ground = resolve(term, s)
        if is_ground(ground) and not _has_reg(ground):
            k = ("det", layer, ground)
            if k not in self.memo:
                self.memo[k] = self.m_or([bm for _s, bm in self._inline(ground, clauses, ({}, None), where)])
            nm = self.m_and(m, self.memo[k])
            return [] if nm is False else [(s, nm)]
        return self._inline(term, clauses, b, where)

    def _inline(self, term, clauses, b, where):
        key = functor_key(term)
        if key in self.active:
            raise VectorizeError(f"{where}: {key[0]}/{key[1]} is recursive and depends on random values; "
                                 "the vectorised engine cannot unfold it (use the reference engine)")
        self.active.append(key)
        try:
            s, m = b
            call = resolve(term, s)
            out = []
            for c in self.with_action(clauses):
                if c.dist is not None or not _may_match(c.head, call):
                    continue
                mp: dict = {}
                conds = []
                s2 = _unify(term, rename(c.head, mp), s, conds)
                if s2 is None:
                    continue
                m2 = self.conds_mask(m, conds)
                if m2 is False:
                    continue
                out.extend(self.solve(tuple(rename(g, mp) for g in c.body), [(s2, m2)], c.where))
            return out
        finally:
            self.active.pop()

    def static_call(self, term, b, where, builtin=False):
        """A goal independent of random values, answered once by the Prolog prover."""
        s, m = b
        goal = resolve(term, s)
        if _has_reg(goal):
            raise VectorizeError(f"{where}: {term.functor}/{len(term.args)} is called with a random value "
                                 "as argument; the vectorised engine needs it ground")
        if builtin and goal.functor == "findall":
            for _k, t, time, _n in walk(goal.args[1]):
                k = functor_key(t) if isinstance(t, (Atom, Struct)) else None
                if time is not None or (k not in self.an.pure_static and k not in _PURE_BUILTINS):
                    raise VectorizeError(f"{where}: findall over {t} collects a different list in each particle; "
                                         "the vectorised engine cannot do that (the planner uses "
                                         "VectorEngine.applicable instead)")
        out = []
        for binding in self.eng.static_solutions(goal, where):
            conds = []
            s2 = _unify(goal, binding, s, conds)
            if s2 is not None:
                out.append((s2, m))
        return out

    def registered(self, term, b, where):
        pred = self.eng.registry.get(functor_key(term))
        out = []
        for s, m in self.split(term, b, where, only_sym=True):
            vals = []
            for i, a in enumerate(term.args):
                a = resolve(a, s)
                if isinstance(a, Reg):
                    vals.append(a)
                elif isinstance(a, Num):
                    vals.append(float(a.value))
                elif isinstance(a, Atom):
                    vals.append(a.name)
                elif is_ground(a):
                    vals.append(str(a))
                else:
                    raise DCError(f"{where}: argument {i + 1} of {pred.name}/{pred.arity} is unbound")
            regs = [(j, v.i) for j, v in enumerate(vals) if isinstance(v, Reg)]
            o = self.reg("bool")
            oi = o.i

            def op(R, E, vals=vals, regs=regs, oi=oi):
                args = list(vals)
                for j, i in regs:
                    args[j] = R[i]
                R[oi] = bi.call_registered(pred, args, E.n)
            self.emit(op, [i for _j, i in regs])
            nm = self.m_and(m, o)
            if nm is not False:
                out.append((s, nm))
        return out

    def split(self, term, b, where, only_sym=False):
        """Branches in which every variable of ``term`` bound to a register is replaced by each value
        of that register's finite support."""
        branches = [b]
        for v in term_vars(_unwrap(term)):
            nxt = []
            for s, m in branches:
                x = deref(v, s)
                if not isinstance(x, Reg) or (only_sym and x.kind == "num"):
                    nxt.append((s, m))
                    continue
                if x.support is None:
                    raise VectorizeError(f"{where}: {_user_var(v)} takes continuous random values where a ground "
                                         "term is needed; the vectorised engine needs it finite")
                for val in x.support:
                    m2 = self.m_and(m, self.eq(x, val))
                    if m2 is not False:
                        nxt.append(({**s, _var_of(v, s): val}, m2))
            branches = nxt
        return branches

    # ---- random variables ---------------------------------------------------------------------------
    def rv_matches(self, rv, time, b, where):
        """[(subst, mask, value)] for every ground random variable (or state fact) matching ``rv``."""
        layer = "s" if time is None else "c"
        if time is not None:
            self.check_time(time, rv, where)
        key = functor_key(rv)
        out = []
        for s, m in self.split(rv, b, where):
            pat = resolve(rv, s)
            grounds = [pat] if is_ground(pat) else [g for g in self.enumerate(layer, key) if _unify(pat, g, {}, []) is not None]
            for g in grounds:
                s2 = _unify(pat, g, s, [])
                if s2 is None:
                    continue
                d, val = self.variable(layer, g, where)
                m2 = self.m_and(m, d)
                if m2 is not False:
                    out.append((s2, m2, val))
        return out

    def source(self, layer, key):
        """'state' (load from the particles), or the clauses that compute it in this plan."""
        if layer == "s":
            return self.an.static.get(key, []) if self.ctx == "prior" else "state"
        if key in self.state_keys:
            return self.an.prior.get(key, []) if self.ctx == "prior" else "state"
        return self.an.same.get(key, [])

    def enumerate(self, layer, key):
        """Every ground head this plan can produce or load for ``key`` (first-seen order)."""
        k = (layer, key)
        if k in self.enum_memo:
            return self.enum_memo[k]
        src = self.source(layer, key)
        if src == "state":
            found = [g for (ly, g) in self.eng.state_names if ly == layer and functor_key(g) == key]
        else:
            saved = (self.ops, self.reads, self.memo, self.logw, self.cse)
            self.ops, self.reads, self.memo, self.logw, self.cse = [], [], dict(self.memo), [], dict(self.cse)
            try:
                found = []
                for c, s, _m in self.clause_branches(src, None):
                    for s2, _m2 in self.split(c.head, (s, None), c.where):
                        g = resolve(c.head, s2)
                        if not is_ground(g):
                            v = [x for x in term_vars(g)][0]
                            raise DCError(f"{c.where}: head {g} is not ground: variable {_user_var(v)} is not bound by the body")
                        if g not in found:
                            found.append(g)
            finally:
                self.ops, self.reads, self.memo, self.logw, self.cse = saved
        self.enum_memo[k] = found
        return found

    def clause_branches(self, clauses, ground):
        """(clause, subst, mask) for each proof path of each clause (head unified with ``ground``)."""
        out = []
        for c in self.with_action(clauses):
            # a cheap filter before renaming the clause: the head must match the ground variable
            if ground is not None and not _may_match(c.head, ground):
                continue
            mp: dict = {}
            head = rename(c.head, mp)
            s0 = {} if ground is None else _unify(head, ground, {}, [])
            if s0 is None:
                continue
            body = tuple(rename(g, mp) for g in c.body)
            renamed = _Renamed(c, head, mp)
            for s, m in self.solve(body, [(s0, None)], c.where):
                out.append((renamed, s, m))
        return out

    def with_action(self, clauses) -> list:
        """The clauses whose body literals action(P) can match this plan's action (none: no step and
        no action facts), filtered once per clause list and plan."""
        hit = self.filtered.get(id(clauses))
        if hit is None:
            hit = self.filtered[id(clauses)] = (clauses, [c for c in clauses if self.action_may_hold(c)])
        return hit[1]

    def action_may_hold(self, c) -> bool:
        if self.eng.static_actions:
            return True  # action/1 facts in the program: any clause may apply at any time
        for pat in self.eng.clause_actions(c):
            if self.action is None or _unify(pat, self.action, {}, []) is None:
                return False
        return True

    def variable(self, layer, g, where):
        """(defined mask, value) of the ground variable g in this plan (computed once)."""
        k = (layer, g)
        if k in self.memo:
            return self.memo[k]
        key = functor_key(g)
        src = self.source(layer, key)
        if src == "state":
            res = self.load(layer, g)
        else:
            if k in self.active:
                raise VectorizeError(f"{where}: {g} depends on itself at one time; the vectorised engine "
                                     "cannot compute it (use the reference engine)")
            self.active.append(k)
            try:
                pieces = self.clause_branches(src, g)
                rv = key in (self.an.static_rv if layer == "s" else self.an.timed_rv)
                res = self.combine(layer, g, pieces) if rv else (self.m_or([m for _c, _s, m in pieces]), None)
            finally:
                self.active.pop()
        self.memo[k] = res
        return res

    def load(self, layer, g):
        row = self.eng.state_index.get((layer, g))
        if row is None:
            return (False, None)
        kind, support = self.eng.state_kind[row], self.eng.state_support[row]
        if row in self.full_rows:
            if kind == "bool":
                return (None, None)
            v = self.reg(kind, support)
            vi = v.i

            def op(R, E):
                R[vi] = E.value[row]
            self.emit(op)
            return (None, v)
        d, v = self.reg("bool"), self.reg(kind, support)
        di, vi = d.i, v.i

        def op(R, E):
            if row < E.value.shape[0]:
                R[di], R[vi] = E.defined[row], E.value[row]
            else:
                R[di], R[vi] = np.zeros(E.n, bool), np.zeros(E.n)
        self.emit(op)
        return (d, v if kind != "bool" else None)

    def combine(self, layer, g, pieces):
        """Sample each proof path's distribution on its particles and merge them into one variable;
        two clauses applying in one particle is an error naming both."""
        if not pieces:
            return (False, None)
        evk = (layer, g) if (layer, g) in self.ev_keys else None
        samples = []
        for c, s, m in pieces:
            samples.append((c, m) + self.distribution(c, s, evk, m))
        # conflicts between clauses (and one clause with different parameters) in one particle
        for i in range(len(samples)):
            for j in range(i + 1, len(samples)):
                ci, mi, _vi, pi, _ = samples[i][:5]
                cj, mj, _vj, pj, _ = samples[j][:5]
                if (ci.clause is cj.clause and _same_params(pi, pj)) or self.disjoint(mi, mj):
                    continue
                both = self.m_and(mi, mj)
                if both is False:
                    continue
                if ci.clause is not cj.clause:
                    msg = f"{cj.clause.where}: {g} is defined by two clauses in one world: {ci.clause.where} and {cj.clause.where}"
                    self.emit_check(both, msg)
                else:
                    diff = self.m_or([self.m_not(self.eq_param(x, y)) for x, y in zip(pi, pj)])
                    self.emit_check(self.m_and(both, diff),
                                    f"{ci.clause.where}: {g} is defined twice by this clause with different parameters")
        kinds = {sm[2].kind if isinstance(sm[2], Reg) else _const_kind(sm[2]) for sm in samples}
        if len(kinds) > 1:
            raise VectorizeError(f"{samples[0][0].clause.where}: {g} takes both numbers and symbols; the "
                                 "vectorised engine needs one kind per variable")
        kind = kinds.pop()
        d = self.m_or([sm[1] for sm in samples])
        if len(samples) == 1:
            val = samples[0][2]
        else:
            val = samples[-1][2]
            for c, m, v, _p, _lp in reversed(samples[:-1]):
                if m is None:
                    val = v
                    continue
                vv = v if isinstance(v, Reg) else self._const_value(v, kind)
                acc = val if isinstance(val, Reg) else self._const_value(val, kind)
                support = _union_support([v, val])
                val = self.fn(np.where, [m, vv, acc], kind, support)
        if evk is not None:
            # likelihood weight: log density of the observed value where defined, -inf elsewhere
            lps = [(m, lp) for _c, m, _v, _p, lp in samples]
            total = 0.0
            for m, lp in lps:
                term = lp if m is None else self.fn(np.where, [m, lp, 0.0])
                total = term if isinstance(total, float) and total == 0.0 else self.fn(np.add, [total, term])
            if d is not None:
                total = self.fn(np.where, [d, total, -np.inf]) if d is not False else -np.inf
            self.logw.append(total)
        return (d, val)

    def _const_value(self, v, kind):
        return float(v.value) if kind == "num" else float(self.eng.code(v))

    def eq_param(self, x, y):
        if isinstance(x, Reg) or isinstance(y, Reg):
            return self.fn(np.equal, [x, y], "bool")
        return None if x == y else False

    def emit_check(self, mask, msg):
        if mask is False:
            return
        if mask is None:
            raise DCError(msg)
        mi = mask.i

        def op(R, E):
            if np.any(R[mi]):
                raise DCError(msg)
        self.emit(op, [mi])

    def distribution(self, rc, s, evk, mask=None):
        """(value, params, logpdf) of one proof path's distribution; with evidence, the value is the
        observation and logpdf its log density."""
        c = rc.clause
        dist = rename(c.dist, rc.mp)
        name, args, where = dist.functor, dist.args, c.where
        ev_val = None
        if evk is not None:
            # the observed value, as this variable's kind codes it (a number, or a symbol code);
            # a symbol observed for a numeric variable is NaN and gets weight zero
            ev_val = self.reg("num" if name in bi.NUMERIC else "sym")
            ei = ev_val.i
            key = evk
            eng = self.eng

            def op(R, E):
                v = E.ev[key]
                if ev_val.kind == "num":
                    R[ei] = np.full(E.n, float(v.value) if isinstance(v, Num) else np.nan)
                else:
                    R[ei] = np.full(E.n, float(eng.code(v)))
            self.emit(op)
        if name == "val":
            v = deref(args[0], s)
            if isinstance(v, Struct) and bi.is_arith_op(v.functor, len(v.args)):
                v = self._num_term(self.arith(v, s, where))
            else:
                v = resolve(v, s)
            if not isinstance(v, Reg) and not is_ground(v):
                raise DCError(f"{where}: val({v}) is not ground")
            params = (v,)
            if ev_val is None:
                return v, params, None
            kind = v.kind if isinstance(v, Reg) else _const_kind(v)
            ev_val.kind = kind
            eq = self.eq_value(ev_val, v, kind)
            return ev_val, params, self.fn(np.where, [eq, 0.0, -np.inf]) if isinstance(eq, Reg) else (0.0 if eq is None else -np.inf)
        if name in ("finite", "uniform", "bool"):
            probs, values = self.finite_parts(name, args, s, where, mask)
            kind = "num" if all(isinstance(v, Num) for v in values) else "sym"
            table = np.array([float(v.value) if kind == "num" else float(self.eng.code(v)) for v in values])
            params = tuple(probs) + tuple(values)
            # probabilities that are random values are read from their registers at run time
            pregs = [(j, p.i) for j, p in enumerate(probs) if isinstance(p, Reg)]

            def current_probs(R):
                ps = list(probs)
                for j, i in pregs:
                    ps[j] = R[i]
                return ps

            if ev_val is not None:
                ev_val.kind = kind
                ev_val.support = tuple(values)
                ei = ev_val.i
                o = self.reg("num")
                oi = o.i

                def op(R, E):
                    ps = current_probs(R)
                    x = R[ei]
                    tot = 0.0
                    for q, v in zip(ps, table):
                        tot = tot + np.where(x == v, q, 0.0)
                    with np.errstate(divide="ignore"):
                        R[oi] = np.log(tot) * np.ones(E.n)
                self.emit(op, [i for _j, i in pregs] + [ei])
                return ev_val, params, o
            if len(values) == 1:
                return values[0], params, None
            o = self.reg(kind, tuple(values))
            oi = o.i

            def op(R, E):
                ps = current_probs(R)
                R[oi] = table[bi.sample_index(ps, E.rng, E.n)]
            self.emit(op, [i for _j, i in pregs])
            return o, params, None
        if name == "gaussian" and isinstance(deref(args[0], s), LList):
            raise VectorizeError(f"{where}: multivariate gaussian is not vectorised (use the reference engine)")
        params = [self.arith(a, s, where) for a in args]
        relevant = _CHECKED_PARAMS.get(name, ())
        if not any(isinstance(params[j], Reg) for j in relevant):
            bi.check_numeric_params(name, [0.0 if isinstance(p, Reg) else p for p in params], where)
        else:
            self.runtime_check(lambda ps: bi.check_numeric_params(name, ps, where), params, mask)
        if ev_val is not None:
            lp = self.fn(lambda x, *p: np.nan_to_num(bi.logpdf_numeric(name, list(p), x), nan=-np.inf),
                         [ev_val] + params)
            return ev_val, tuple(params), lp
        o = self.reg("num")
        oi = o.i
        pregs = [(j, p.i) for j, p in enumerate(params) if isinstance(p, Reg)]
        pbase = list(params)
        mi = mask.i if isinstance(mask, Reg) else None

        def op(R, E):
            ps = list(pbase)
            for j, i in pregs:
                ps[j] = R[i]
            if mi is None:
                R[oi] = bi.sample_numeric(name, ps, E.rng, E.n)
                return
            # draw only for the particles where this clause applies (values elsewhere are unused)
            idx = np.flatnonzero(_full(R[mi], E.n))
            out = np.zeros(E.n)
            if idx.size == E.n:
                out = bi.sample_numeric(name, ps, E.rng, E.n)
            elif idx.size:
                out[idx] = bi.sample_numeric(name, [p[idx] if isinstance(p, np.ndarray) and p.ndim else p for p in ps],
                                             E.rng, idx.size)
            R[oi] = out
        self.emit(op, [i for _j, i in pregs] + ([] if mi is None else [mi]))
        return o, tuple(params), None

    def eq_value(self, ev_reg, v, kind):
        if isinstance(v, Reg):
            return self.fn(np.equal, [ev_reg, v], "bool")
        target = float(v.value) if kind == "num" else float(self.eng.code(v))
        return self.fn(lambda x, t: np.isclose(x, t, rtol=1e-9, atol=1e-9), [ev_reg, target], "bool")

    def runtime_check(self, check, params, mask):
        """Parameters that vary per particle are checked when the plan runs, on the particles where the
        clause applies (elsewhere the registers hold values of undefined inputs)."""
        pregs = [(j, p.i) for j, p in enumerate(params) if isinstance(p, Reg)]
        pbase = list(params)
        mi = mask.i if isinstance(mask, Reg) else None

        def op(R, E):
            sel = None if mi is None else _full(R[mi], E.n)
            if sel is not None and not sel.any():
                return
            ps = list(pbase)
            for j, i in pregs:
                x = _full(R[i], E.n)
                ps[j] = x if sel is None else x[sel]
            check(ps)
        self.emit(op, [i for _j, i in pregs] + ([] if mi is None else [mi]))

    def finite_parts(self, name, args, s, where, mask=None):
        lst = resolve(args[0], s)
        if name == "bool":
            p = self.arith(args[0], s, where)
            probs, values = [p, (1 - p) if not isinstance(p, Reg) else self.fn(np.subtract, [1.0, p])], [Atom("true"), Atom("false")]
        elif name == "uniform":
            if not isinstance(lst, LList) or not lst.items:
                raise DCError(f"{where}: uniform takes a non-empty list of values, got {lst}")
            values = list(lst.items)
            probs = [1.0 / len(values)] * len(values)
        else:
            if not isinstance(lst, LList) or not all(isinstance(i, Struct) and i.functor == ":" for i in lst.items):
                raise DCError(f"{where}: finite takes a list [P1:V1, ...], got {lst}")
            probs = [self.arith(i.args[0], s, where) for i in lst.items]
            values = [i.args[1] for i in lst.items]
        for i, v in enumerate(values):
            if isinstance(v, Struct) and bi.is_arith_op(v.functor, len(v.args)):
                v = self._num_term(self.arith(v, s, where))
            if isinstance(v, Reg) or not is_ground(v):
                raise VectorizeError(f"{where}: a value of {name} is not a constant; the vectorised engine needs a "
                                     "finite support known at grounding")
            values[i] = v
        if any(isinstance(p, Reg) for p in probs):
            self.runtime_check(lambda ps: bi.check_probabilities(ps, where), probs, mask)
        else:
            bi.check_probabilities(probs, where)
        return probs, values

    # ---- state outputs --------------------------------------------------------------------------------
    def state_writes(self, layer, g, d, val, kind_hint=None):
        kind = "bool" if val is None else (val.kind if isinstance(val, Reg) else _const_kind(val))
        support = None if val is None else (val.support if isinstance(val, Reg) else (val,))
        row = self.eng.state_row((layer, g), kind, support)
        if val is not None and not isinstance(val, Reg):
            val = self._const_value(val, kind)
        return (row, d, val)


class _Renamed:
    """A clause with its head renamed for one use (keeps the variable mapping for its distribution)."""

    __slots__ = ("clause", "head", "mp")

    def __init__(self, clause, head, mp):
        self.clause, self.head, self.mp = clause, head, mp

    @property
    def where(self):
        return self.clause.where


_PURE_BUILTINS = {("is", 2), ("=", 2), ("\\=", 2), ("==", 2), ("\\==", 2), ("<", 2), (">", 2), ("=<", 2),
                  (">=", 2), ("=:=", 2), ("=\\=", 2), ("between", 3), ("member", 2), ("length", 2),
                  ("true", 0), ("fail", 0), ("false", 0), (",", 2), ("\\+", 1), ("findall", 3)}


# the parameters check_numeric_params looks at, per distribution
_CHECKED_PARAMS = {"gaussian": (1,), "contUniform": (0, 1), "poisson": (0,), "beta": (0, 1), "gamma": (0, 1)}


def _may_match(head, call) -> bool:
    """False when a clause head cannot unify with a call because two constant arguments differ (a
    conservative test without renaming: variables are never compared)."""
    if isinstance(head, Struct) and isinstance(call, Struct):
        if head.functor != call.functor or len(head.args) != len(call.args):
            return False
        for a, b in zip(head.args, call.args):
            if isinstance(a, (Atom, Num)) and isinstance(b, (Atom, Num)) and a != b:
                return False
            if isinstance(a, Struct) and isinstance(b, Struct) and not _may_match(a, b):
                return False
        return True
    if isinstance(head, Atom) and isinstance(call, Atom):
        return head == call
    return not (isinstance(head, (Atom, Num)) and isinstance(call, (Atom, Num)))


def _unwrap(t):
    return t.term if isinstance(t, Timed) else t


def _var_of(v, s):
    """The last variable of a binding chain (the one bound to the register)."""
    while True:
        nxt = s.get(v)
        if isinstance(nxt, Var):
            v = nxt
        else:
            return v


def _same(a, b) -> bool:
    return a == b


def _const_kind(v) -> str:
    return "num" if isinstance(v, Num) else "sym"


def _same_params(a, b) -> bool:
    if len(a) != len(b):
        return False
    return all((x is y) or (not isinstance(x, Reg) and not isinstance(y, Reg) and x == y) for x, y in zip(a, b))


def _union_support(vals):
    out = []
    for v in vals:
        sup = v.support if isinstance(v, Reg) else (v,)
        if sup is None:
            return None
        for x in sup:
            if x not in out:
                out.append(x)
    return tuple(out)


class VectorEngine:
    """The vectorised DC / DDC engine.

    Args:
        program: a Program (parsed, with scene facts added).
        actions: the ground action terms a step can take (text like "tap(o1,right,10)" or terms);
            ``step`` takes indices into this list.
        registry: the PredicateRegistry of vectorised built-ins (default: the global one).
    """

    name = "vectorized"

    def __init__(self, program: Program, actions=(), registry=None, templates: bool = True):
        self.program = program
        # a step with several actions of one template (same functor and first argument, e.g. the
        # taps of o1 with either arm and distance) runs one plan for all of them (see _templates)
        self.templates = templates
        self.registry = registry if registry is not None else bi.REGISTRY
        self.an = analyse(program, self.registry)
        self.actions = [parse_single(a, "action") if isinstance(a, str) else a for a in actions]
        self.action_names = [str(a) for a in self.actions]
        self.symbols: list = []
        self._codes: dict = {}
        self.state_names: list = []  # (layer, ground term); layer 's' static, 'c' current time
        self.state_index: dict = {}
        self.state_kind: list = []
        self.state_support: list = []
        self._version = 0  # bumps when the state layout or a support grows: dependent plans recompile
        self._plans: dict = {}
        self._static_memo: dict = {}
        self._prover = Prover(self.an, None)
        self.static_actions = ("action", 1) in self.an.static
        self._clause_actions: dict = {}
        self._tmpl: tuple = (-1, {}, [])  # (len(actions) it was built for, action -> template id, templates)
        self._name_cache: tuple = ((), [])
        self._bad_templates: set = set()  # (build, template id) whose plan could not be compiled
        self._plan_prior(frozenset())  # compile now: refusals and program errors surface at build

    # ---- symbols and state layout ----------------------------------------------------------------------
    def code(self, term) -> int:
        c = self._codes.get(term)
        if c is None:
            c = self._codes[term] = len(self.symbols)
            self.symbols.append(term)
        return c

    def state_row(self, name, kind, support) -> int:
        row = self.state_index.get(name)
        if row is None:
            row = self.state_index[name] = len(self.state_names)
            self.state_names.append(name)
            self.state_kind.append(kind)
            self.state_support.append(support)
            self._version += 1
            return row
        if self.state_kind[row] != kind:
            raise VectorizeError(f"{name[1]} takes both {self.state_kind[row]} and {kind} values")
        old = self.state_support[row]
        new = None if old is None or support is None else tuple(dict.fromkeys(old + support))
        if new != old:
            self.state_support[row] = new
            self._version += 1
        return row

    def clause_actions(self, c) -> list:
        """The patterns P of the literals action(P) in a clause's body (top level, not negated)."""
        hit = self._clause_actions.get(id(c))
        if hit is None:
            hit = [g.args[0] for g in c.body
                   if isinstance(g, Struct) and g.functor == "action" and len(g.args) == 1]
            self._clause_actions[id(c)] = hit
        return hit

    def static_solutions(self, goal, where):
        """Solutions of a goal that depends on no random variable (memoised): instances of ``goal``."""
        hit = self._static_memo.get(goal)
        if hit is None:
            hit = [resolve(goal, s) for s in self._prover.solve((goal,), {}, where)]
            self._static_memo[goal] = hit
        return hit

    # ---- plans ---------------------------------------------------------------------------------------
    def _plan_prior(self, evk):
        key = ("prior", evk)
        if key in self._plans:
            return self._plans[key]
        cp = Compiler(self, "prior", ev_keys=evk)
        writes = []
        for layer, keys in (("s", sorted(self.an.static_rv)), ("c", sorted(self.an.prior))):
            for key_ in keys:
                for g in cp.enumerate(layer, key_):
                    d, v = cp.variable(layer, g, "prior")
                    writes.append(cp.state_writes(layer, g, d, v))
        plan = Plan(cp.ops, cp.nreg, writes, logw=cp.logw).plan_frees(cp.reads)
        self._plans[key] = plan
        return plan

    def _plan_step(self, k: int, evk, full=frozenset()):
        key = ("step", k, evk, full)
        plan = self._plans.get(key)
        # a plan reads the state rows that existed when it was compiled: recompile once rows were added
        # (e.g. by this very plan: y:t+1 appears, and the next step's z:t+1 := y:t ~= Y needs its row)
        if plan is not None and plan.version == self._version:
            return plan
        version = self._version
        cp = Compiler(self, "step", action=self.actions[k], ev_keys=evk, full_rows=full)
        plan = self._compile_step(cp, version)
        self._plans[key] = plan
        return plan

    def _compile_step(self, cp, version):
        """Every :t+1 clause compiled for the compiler's action (a ground term or a template's)."""
        tables: dict = {}
        for key_, cs in sorted(self.an.trans.items()):
            for rc, s, m in cp.clause_branches(cs, None):
                for s2, m2 in cp.split(rc.head, (s, m), rc.where):
                    g = resolve(rc.head, s2)
                    if not is_ground(g):
                        v = term_vars(g)[0]
                        raise DCError(f"{rc.where}: head {g} is not ground: variable {_user_var(v)} is not bound by the body")
                    tables.setdefault(g, []).append((rc, s2, m2))
        writes = []
        for g, pieces in tables.items():
            if functor_key(g) in self.an.timed_rv:
                d, v = cp.combine("c", g, pieces)
            else:
                d, v = cp.m_or([m for _c, _s, m in pieces]), None
            writes.append(cp.state_writes("c", g, d, v))
        return Plan(cp.ops, cp.nreg, writes, logw=cp.logw, version=version).plan_frees(cp.reads)

    def _templates(self):
        """Action templates: actions with the same functor, arity and first argument (the main
        object) whose other arguments are atoms or numbers form one template when they differ; its
        plan takes those arguments per particle (registers with the finite support of the values the
        members use). Returns (action index -> template id, [(template key, values)] by id), where
        values is a float (free positions, n actions) table of each member's arguments (symbols as
        codes; NaN for non-members). Rebuilt when actions are added (plans are cached per build and
        id, so a step never hashes the nested key)."""
        if self._tmpl[0] == len(self.actions):
            return self._tmpl[1], self._tmpl[2]
        members: dict = {}
        for k, t in enumerate(self.actions):
            if not isinstance(t, Struct) or len(t.args) < 2:
                continue
            shape = tuple("a" if isinstance(a, Atom) else "n" if isinstance(a, Num) else a for a in t.args[1:])
            members.setdefault((t.functor, t.args[0], shape), []).append(k)
        of, specs = {}, []
        for key, ks in members.items():
            functor, first, _shape = key
            spec, rows = [("c", first)], []
            for j in range(1, len(self.actions[ks[0]].args)):
                vals = list(dict.fromkeys(self.actions[k].args[j] for k in ks))
                if len(vals) == 1:
                    spec.append(("c", vals[0]))
                    continue
                kind = "num" if isinstance(vals[0], Num) else "sym"
                spec.append(("r", kind, tuple(vals)))
                rows.append(j)
            if not rows:
                continue  # one member, or members that differ only in compound arguments
            values = np.full((len(rows), len(self.actions)), np.nan)
            for r, j in enumerate(rows):
                for k in ks:
                    a = self.actions[k].args[j]
                    values[r, k] = float(a.value) if isinstance(a, Num) else float(self.code(a))
            for k in ks:
                of[k] = len(specs)
            specs.append(((functor, tuple(spec)), values))
        self._tmpl = (len(self.actions), of, specs)
        return of, specs

    def _plan_template(self, tid, evk, full=frozenset()):
        """The step plan of template ``tid`` (None if it cannot be compiled: the group's actions
        then run their own plans, which report any error of the program themselves)."""
        gen, _of, specs = self._tmpl
        if (gen, tid) in self._bad_templates:
            return None
        key = ("tstep", gen, tid, evk, full)
        plan = self._plans.get(key)
        if plan is not None and plan.version == self._version:
            return plan
        version = self._version
        try:
            cp = Compiler(self, "step", ev_keys=evk, full_rows=full, template=specs[tid][0])
            plan = self._compile_step(cp, version)
        except DCError:  # VectorizeError is a DCError
            self._bad_templates.add((gen, tid))
            return None
        self._plans[key] = plan
        return plan

    def _plan_eval(self, what, body_key, build, time0, evk, full=frozenset()):
        key = ("eval", what, body_key, time0, evk, full)
        plan = self._plans.get(key)
        if plan is not None and plan.version == self._version:
            return plan
        version = self._version
        cp = Compiler(self, "eval", time0=time0, ev_keys=evk, full_rows=full)
        for layer, g in sorted(evk, key=str):  # evidence weights every particle, whatever the query reads
            d, _v = cp.variable(layer, g, "evidence")
            if d is False:
                cp.logw.append(-np.inf)
        result = build(cp)
        plan = Plan(cp.ops, cp.nreg, result=result, logw=cp.logw, version=version).plan_frees(cp.reads)
        self._plans[key] = plan
        return plan

    # ---- running ---------------------------------------------------------------------------------------
    def _ev_values(self, evd: dict) -> dict:
        return dict(evd)  # terms; each plan converts them to its variable's kind

    def _logw(self, plan, R, n):
        out = np.zeros(n)
        for lw in plan.logw:
            out = out + _get(R, lw)
        return out

    def prior(self, n: int, rng: np.random.Generator, evidence=None) -> ParticleSet:
        """N particles from the :0 prior (and static random variables); evidence on them weights."""
        evd = {k: v for k, v in normalise_evidence(evidence).items()
               if k[0] == "s" or functor_key(k[1]) in self.an.state_keys()}
        plan = self._plan_prior(frozenset(evd))
        V = len(self.state_names)
        value, defined, logw = np.zeros((V, n)), np.zeros((V, n), bool), np.zeros(n)
        evv = self._ev_values(evd)
        for sl in _chunks(0, n):
            m = sl.stop - sl.start
            R = plan.run(Env(m, rng, np.zeros((0, m)), np.zeros((0, m), bool), evv))
            self._write(plan, R, value, defined, sl)
            logw[sl] = self._logw(plan, R, m)
        return ParticleSet(0, value, defined, logw + self._missing_evidence(evd, defined))

    def _missing_evidence(self, evd, defined):
        out = np.zeros(defined.shape[1])
        for k in evd:
            row = self.state_index.get(k)
            if row is None:
                out[:] = -np.inf
        return out

    @staticmethod
    def _full_rows(ps: ParticleSet) -> frozenset:
        """Rows defined in every particle (usually all): plans compiled for them skip those masks."""
        if ps.n == 0:
            return frozenset()
        return frozenset(np.flatnonzero(ps.defined.all(axis=1)).tolist())

    def _new_state(self, ps, pv, pd):
        """Arrays for the next state (all undefined), static random variables carried over."""
        V, n = len(self.state_names), pv.shape[1]
        value, defined = np.zeros((V, n)), np.zeros((V, n), bool)
        srows = [r for r, (ly, _g) in enumerate(self.state_names) if ly == "s" and r < pv.shape[0]]
        if srows:
            value[srows], defined[srows] = pv[srows], pd[srows]
        return value, defined

    @staticmethod
    def _write(plan, R, value, defined, idx):
        for row, d, v in plan.writes:
            if d is False:
                continue
            dv = True if d is None else R[d.i]
            defined[row, idx] = dv
            if v is not None:
                value[row, idx] = _get(R, v)

    def action_index(self, action) -> int:
        """Index of an action term (text or term) in ``actions``, adding it if new."""
        t = parse_single(action, "action") if isinstance(action, str) else action
        try:
            return self.actions.index(t)
        except ValueError:
            self.actions.append(t)
            self.action_names.append(str(t))
            return len(self.actions) - 1

    def step(self, ps: ParticleSet, actions, rng: np.random.Generator, evidence=None) -> ParticleSet:
        """One DDC step: the particle set at t+1 after each particle's action.

        Args:
            ps: particles at time t.
            actions: an int (N,) array of indices into ``self.actions``, one int, one action term/text,
                or a sequence of N action texts/terms.
            rng: the random generator.
            evidence: about state variables at t+1 (likelihood weighting), e.g. {"coordX(o1):t": 3.2}.
        Returns:
            a new ParticleSet at t+1 (log-weights carried over, plus evidence).
        """
        n = ps.n
        if isinstance(actions, (str, Struct, Atom)):
            actions = self.action_index(actions)
        acts = np.asarray(actions)
        if acts.dtype.kind in "UO":  # action texts or terms, one per particle
            acts = np.array([self.action_index(a) for a in acts.ravel()], dtype=np.intp).reshape(acts.shape)
        single = acts.ndim == 0
        if single:
            acts = np.full(n, int(acts))
        if acts.shape != (n,) or (n and (acts.min() < 0 or acts.max() >= len(self.actions))):
            raise DCError(f"step: actions must be {n} indices into the {len(self.actions)} action terms")
        evd = normalise_evidence(evidence)
        evk = frozenset(evd)
        evv = self._ev_values(evd)
        if not single and n and (acts == acts[0]).all():
            single = True
        if single:
            plan = self._plan_step(int(acts[0]), evk, self._full_rows(ps))
            value, defined = self._new_state(ps, ps.value, ps.defined)
            logw = ps.log_weights.copy()
            for sl in _chunks(0, n):
                m = sl.stop - sl.start
                R = plan.run(Env(m, rng, ps.value[:, sl], ps.defined[:, sl], evv))
                self._write(plan, R, value, defined, sl)
                logw[sl] += self._logw(plan, R, m)
        else:
            # sort the particles by action once so that each action's group is a contiguous slice
            # (views, not copies); undo the permutation at the end
            full = self._full_rows(ps)
            unit, plans = self._step_units(acts, evk, full)
            # a stable sort of 16-bit keys is a radix sort (10x faster than on int32 / intp keys)
            order = np.argsort(unit[acts].astype(np.int16 if len(plans) < 2 ** 15 else np.int32), kind="stable")
            sorted_acts = acts[order]
            sorted_units = unit[sorted_acts]
            bounds = np.concatenate(([0], np.flatnonzero(np.diff(sorted_units)) + 1, [n]))
            pv = np.take(ps.value, order, axis=1)
            # rows defined everywhere read the same in any order (usually all of them): no gather
            pd = ps.defined if len(full) == ps.defined.shape[0] else np.take(ps.defined, order, axis=1)
            sv, sd = self._new_state(ps, pv, pd)
            slw = np.zeros(n)
            for lo, hi in zip(bounds[:-1], bounds[1:]):
                plan, values = plans[int(sorted_units[lo])]
                for sl in _chunks(int(lo), int(hi)):
                    m = sl.stop - sl.start
                    act = None if values is None else values[:, sorted_acts[sl]]
                    R = plan.run(Env(m, rng, pv[:, sl], pd[:, sl], evv, act))
                    self._write(plan, R, sv, sd, sl)
                    slw[sl] = self._logw(plan, R, m)
            inv = np.empty(n, np.intp)
            inv[order] = np.arange(n)
            value = np.take(sv, inv, axis=1)
            defined = sd if sd.all() else np.take(sd, inv, axis=1)
            logw = ps.log_weights + slw[inv]
        for k in evd:
            row = self.state_index.get(k)
            if row is None:
                logw[:] = -np.inf
            else:
                logw[~defined[row]] = -np.inf
        return ParticleSet(ps.t + 1, value, defined, logw)

    def _step_units(self, acts, evk, full):
        """How a mixed step runs: unit[a] is the plan run of action a, plans[u] = (plan, per-action
        argument table or None). The actions of one template run as one template plan when that is
        cheaper by _run_cost than their own plans (a template of the paper model's taps: 185 ops for
        all four against ~110 each; of a learned program, whose clauses name each arm and distance,
        about the sum of its members' ops on all their particles: then not). Steps with evidence
        keep one plan per action."""
        sizes = np.bincount(acts, minlength=len(self.actions))
        present = np.flatnonzero(sizes).tolist()
        of, specs = self._templates() if self.templates and not evk else ({}, [])
        members: dict = {}
        for a in present:
            if a in of:
                members.setdefault(of[a], []).append(a)
        unit = np.zeros(len(self.actions), np.intp)
        plans, done = [], set()
        for a in present:
            if a in done:
                continue
            group = members.get(of.get(a), ())
            if len(group) > 1:
                own = [self._plan_step(b, evk, full) for b in group]
                tplan = self._plan_template(of[a], evk, full)
                n = int(sizes[group].sum())
                if tplan is not None and _run_cost(tplan, n) < sum(_run_cost(pl, int(sizes[b])) for pl, b in zip(own, group)):
                    unit[group] = len(plans)
                    plans.append((tplan, specs[of[a]][1]))
                else:
                    for pl, b in zip(own, group):
                        unit[b] = len(plans)
                        plans.append((pl, None))
                done.update(group)
                continue
            unit[a] = len(plans)
            plans.append((self._plan_step(a, evk, full), None))
        return unit, plans

    def _eval(self, ps, what, text, build, rng, evidence):
        evd = {k: v for k, v in normalise_evidence(evidence).items()
               if k[0] == "c" and functor_key(k[1]) in self.an.same}
        plan = self._plan_eval(what, text, build, ps.t == 0, frozenset(evd), self._full_rows(ps))
        evv, runs, lw = self._ev_values(evd), [], np.zeros(ps.n)
        for sl in _chunks(0, ps.n):
            m = sl.stop - sl.start
            R = plan.run(Env(m, rng, ps.value[:, sl], ps.defined[:, sl], evv))
            runs.append((sl, m, R))
            lw[sl] = self._logw(plan, R, m)
        return plan, runs, lw

    def holds(self, ps: ParticleSet, body, rng: np.random.Generator, evidence=None):
        """Where ``body`` (text like "goal:t", or literals) holds: (bool (N,), log-weight increments (N,))
        from evidence on same-time variables."""
        goals = parse_term(body, "query") if isinstance(body, str) else tuple(body)

        def build(cp):
            return cp.m_or([m for _s, m in cp.solve(goals, [({}, None)], "query")])
        plan, runs, lw = self._eval(ps, "holds", goals, build, rng, evidence)
        out = np.zeros(ps.n, bool)
        for sl, m, R in runs:
            out[sl] = _mask(plan.result, R, m)
        return out, lw

    def observe(self, ps: ParticleSet, evidence, rng: np.random.Generator) -> ParticleSet:
        """The particle filter's update: ``ps`` with log-weights increased by the log-likelihood of
        evidence on same-time variables, e.g. {"obsX(o1):t": 3.2} for an observation model
        ``obsX(O):t ~ gaussian(X, 0.25) := coordX(O):t ~= X.`` (values and state are unchanged)."""
        evd = normalise_evidence(evidence)
        for layer, g in evd:
            if not (layer == "c" and functor_key(g) in self.an.same):
                raise DCError(f"observe: {g} is not a same-time (:t) random variable; observations are "
                              "written as same-time clauses, e.g. obsX(O):t ~ gaussian(X, V) := coordX(O):t ~= X")
        _ok, lw = self.holds(ps, "true", rng, evidence=evd)
        return ParticleSet(ps.t, ps.value, ps.defined, ps.log_weights + lw)

    def value(self, ps: ParticleSet, term, rng: np.random.Generator, evidence=None):
        """(values (N,), defined (N,), log-weight increments) of a ground numeric random variable."""
        t = parse_single(term, "term") if isinstance(term, str) else term
        rv, time = literal_time(t)

        def build(cp):
            ms = cp.rv_matches(rv, time, ({}, None), "expect")
            if not ms:
                return (False, 0.0)
            _s, d, v = ms[0]
            if isinstance(v, Reg) and v.kind != "num" or (not isinstance(v, Reg) and not isinstance(v, Num)):
                raise DCError(f"{t} has symbolic values; expectation needs numbers")
            return (d, v if isinstance(v, Reg) else float(v.value))
        plan, runs, lw = self._eval(ps, "value", t, build, rng, evidence)
        d, v = plan.result
        vals, dfn = np.zeros(ps.n), np.zeros(ps.n, bool)
        for sl, m, R in runs:
            vals[sl] = np.broadcast_to(np.asarray(_get(R, v), float), (m,))
            dfn[sl] = _mask(d, R, m)
        return vals, dfn, lw

    def applicable(self, ps: ParticleSet, pattern="applicable(A):t", rng=None, actions=None):
        """The applicability matrix.

        Args:
            ps: particles.
            pattern: a literal with one unbound variable, the action, e.g. ``applicable(A):t``.
            rng: needed only if applicability depends on same-time random variables.
            actions: order the columns by this list of action terms (default: the ground terms the
                program derives, in grounding order).
        Returns:
            (list of action texts, bool matrix (N, n_actions)).
        """
        lit = parse_single(pattern, "pattern") if isinstance(pattern, str) else pattern
        vs = term_vars(lit)
        if len(vs) != 1:
            raise DCError(f"applicable: {pattern} must have exactly one variable (the action)")
        a = vs[0]

        def build(cp):
            table: dict = {}
            for s, m in cp.solve((lit,), [({}, None)], "applicable"):
                for s2, m2 in cp.split(a, (s, m), "applicable"):
                    g = resolve(a, s2)
                    if not is_ground(g):
                        raise DCError(f"applicable: {pattern} leaves the action {g} unbound")
                    table.setdefault(g, []).append(m2)
            return [(g, cp.m_or(ms)) for g, ms in table.items()]
        plan, runs, _lw = self._eval(ps, "applicable", lit, build, rng or np.random.default_rng(0), None)
        terms = [g for g, _m in plan.result]
        if actions is not None:
            cols = [parse_single(x, "action") if isinstance(x, str) else x for x in actions]
        else:
            cols = terms
        mat = np.zeros((len(cols), ps.n), bool)  # filled by contiguous rows, returned as its (N, n) transpose
        by = {g: m for g, m in plan.result}
        rows: dict = {}  # mask register (None: every particle) -> the columns it fills (e.g. both distances)
        for j, g in enumerate(cols):
            m = by.get(g, False)
            if m is not False:
                rows.setdefault(None if m is None else m.i, []).append(j)
        for mi, js in rows.items():
            if mi is None:
                mat[js] = True
                continue
            for sl, _m, R in runs:
                mat[js, sl] = R[mi]  # broadcasts one mask into all its columns at once
        return self._names(cols), mat.T

    def _names(self, terms) -> list[str]:
        """Texts of action terms (the applicability matrix's columns); the last list's are kept, so
        a caller passing the same term objects each time (the planner) does not re-format them."""
        last, names = self._name_cache
        if len(last) != len(terms) or any(a is not b for a, b in zip(last, terms)):
            last, names = tuple(terms), [str(g) for g in terms]
            self._name_cache = (last, names)
        return list(names)

    def get(self, ps: ParticleSet, name):
        """(values, defined) of a state variable, e.g. "coordX(o1):t" (symbols decode via ``symbols``)."""
        t = parse_single(name, "state variable") if isinstance(name, str) else name
        rv, time = literal_time(t)
        row = self.state_index.get(("s" if time is None else "c", rv))
        if row is None or row >= ps.value.shape[0]:
            raise DCError(f"{name} is not a state variable (state: {', '.join(self.state_text())})")
        return ps.value[row], ps.defined[row]

    def state_text(self) -> list[str]:
        return [str(g) + ("" if ly == "s" else ":t") for ly, g in self.state_names]


# The cost of running a plan: a fixed cost per numpy op plus a cost per particle per op. Template
# against per-action plans on 400-4,000 particles (paper-style and learned programs) put the break
# even at 500-2,000 particles per op; the lower end keeps learned programs (whose templates hold
# about the sum of their members' ops) on per-action plans, where templates measured 5-15% slower.
# RUN_OPS: the step's own work per run (gathering the action table, writing the state rows) in ops.
RUN_PARTICLES = 500
RUN_OPS = 20


def _run_cost(plan, n):
    """A plan run's cost on n particles, in units of one op's fixed cost."""
    return (len(plan.ops) + RUN_OPS) * (1.0 + n / RUN_PARTICLES)


def _mask(m, R, n):
    if m is None:
        return np.ones(n, bool)
    if m is False:
        return np.zeros(n, bool)
    return _full(R[m.i], n).copy()


def _full(x, n):
    """x as an (n,) array: registers nearly always are one (np.broadcast_to costs ~3 us a call)."""
    return x if getattr(x, "shape", None) == (n,) else np.broadcast_to(x, (n,))
