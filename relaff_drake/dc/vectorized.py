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

A compiled op list is then tightened without changing a number it computes (same random stream;
VectorEngine(optimise=False) runs it as compiled): pure ops nothing reads are dropped, a masked
sampler computes its parameters only where it draws (_fold_samplers) and a masked displacement with
its frame rule is one op (_fold_updates), and small runs execute a version in which isomorphic ops of
different groundings (distX(M, S) for every S, occlusion for every pair) are one call on stacked
rows (_batch_ops).

What it refuses (VectorizeError, with the reason): recursion through predicates whose truth depends
on random values, findall over such goals, multivariate gaussians, clause heads whose arguments take
continuous random values. The reference engine runs those.
"""

from __future__ import annotations

import math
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
    # the rows of particles its ops process per particle (a batched op of k ufuncs counts k): with
    # len(ops), the plan's cost (_run_cost)
    width: int = 0
    # the same plan with isomorphic ops batched (_batch_ops), for runs on at most small_n particles
    small: "Plan | None" = None
    small_n: int = 0
    write_spec: tuple | None = None  # VectorEngine._write's grouping of ``writes``

    def for_n(self, n: int) -> "Plan":
        """The op list a run on n particles executes: batched ops pay where the fixed cost of a numpy
        call dominates; on many particles their stacked (k, n) arrays outgrow the cache and the
        allocator's reused memory."""
        return self.small if n <= self.small_n else self

    def run(self, env: Env) -> list:
        """The registers after running the plan on ``env``'s particles."""
        return self.for_n(env.n).execute(env)

    def execute(self, env: Env) -> list:
        """Run this op list as it is (``run`` picks the op list)."""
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


# Runs execute a plan's batched ops (Plan.small) when its largest batch holds at most this many
# elements ((k, n) float64: 256 KB, inside the allocator's reused memory and the core's L2 cache).
BATCH_ELEMS = 32768

# A run drops dead registers when particles x registers exceed this (x 8 bytes: ~1 MB, the L2 cache).
FREE_ABOVE = 131_072

# Plans run on blocks of at most this many particles. Registers of 16,384 floats (128 KB) still come
# from the allocator's reused memory (page faults per planning step unchanged at 8,192 vs 16,384),
# and the planner's 16,000-particle queries (16 first actions) are one run instead of two: paired
# planner runs 0.88-0.90x the time at 6-20 objects (paper-style model), no slower with a learned one.
CHUNK = 16384


def _chunks(lo: int, hi: int):
    for a in range(lo, hi, CHUNK):
        yield slice(a, min(a + CHUNK, hi))


# ---- batching: isomorphic ufunc ops of different groundings run as one op -------------------------
def _batchable(f) -> bool:
    """Elementwise functions: on stacked rows they compute what they compute row by row."""
    return isinstance(f, np.ufunc) or f is np.where


def _batch_ops(ops, meta, regs, keep):
    """Schedule a compiled op list so that isomorphic elementwise ops run as one numpy call.

    A grounded body repeats one computation per grounding (distX(M, S) for every S, the occlusion
    test for every pair of objects, the same comparison in every template branch). Ops that apply
    the same ufunc (or np.where) with the same constants, whose register arguments come from the
    same kind of place (rows of one earlier batch, full state rows, or other registers of one
    kind), and that are at the same depth of the op graph (so none needs another's result) become
    one op on (k, n) arrays, whose row j is member j's register (a view). Which ops those are
    follows from the op graph alone, never from predicate names. Ops that draw random numbers or
    raise keep their relative order, so the batched plan computes exactly what the op list does,
    random stream included.

    Args:
        ops, meta: the compiler's ops and their (reads, writes, desc, ordered).
        regs: the compiler's registers (Reg), by index.
        keep: registers the plan's outputs read (always written).
    Returns:
        (ops, reads per op, number of registers, width, rows of the largest batch): the scheduled plan.
    """
    prod = {r: k for k, m in enumerate(meta) for r in m[1]}
    level, last = [0] * len(ops), -1
    for k, (rs, _ws, _d, ordered) in enumerate(meta):
        lv = max((level[prod[r]] + 1 for r in rs if r in prod), default=0)
        if ordered:
            lv = last = max(lv, last + 1)
        level[k] = lv
    by_level: dict = {}
    for k, lv in enumerate(level):
        by_level.setdefault(lv, []).append(k)
    # where a register comes from: ("b", batch, row) a batch's row, ("l", row) a full state row
    home = {m[1][0]: ("l", m[2][1]) for m in meta if m[2] is not None and m[2][0] == "load"}
    batches, member_of = [], {}
    for lv in sorted(by_level):
        groups: dict = {}
        for k in by_level[lv]:
            d = meta[k][2]
            if d is None or d[0] != "fn" or not _batchable(d[1]):
                continue
            parts = []
            for a in d[2]:
                h = home.get(a[1]) if a[0] == "r" else None
                parts.append(a if a[0] == "c" else h[:2] if h is not None and h[0] == "b" else
                             ("l",) if h is not None else ("s", regs[a[1]].kind))
            key = (d[1], tuple(parts))
            try:
                hash(key)
            except TypeError:
                continue
            groups.setdefault(key, []).append(k)
        for (f, parts), ks in groups.items():
            if len(ks) < 2:
                continue
            # members in the order of the rows their first batched argument comes from, so that
            # argument is the source batch itself (or a slice of it), not a gathered copy
            for p, part in enumerate(parts):
                if part[0] in ("b", "l"):
                    ks.sort(key=lambda k: home[meta[k][2][2][p][1]][-1])
                    break
            pos, varying = [], False
            for p, part in enumerate(parts):
                if part[0] == "c":
                    pos.append(part)
                    continue
                rs = [meta[k][2][2][p][1] for k in ks]
                if all(r == rs[0] for r in rs):
                    pos.append(("r", rs[0]))  # the same register in every member: broadcast
                    continue
                varying = True
                if part[0] == "l":
                    pos.append(("l", [home[r][1] for r in rs]))
                elif part[0] == "b":
                    pos.append(("b", part[1], [home[r][2] for r in rs]))
                else:
                    pos.append(("s", rs))
            if not varying:
                continue
            b = len(batches)
            for j, k in enumerate(ks):
                member_of[k] = b
                home[meta[k][1][0]] = ("b", b, j)
            batches.append((f, ks, pos))
    if not batches:
        return ops, [m[0] for m in meta], len(regs), len(ops), 1
    # registers read one by one (not as rows of a batch) are written as views of their batch
    needed = set(keep)
    for k, m in enumerate(meta):
        if k not in member_of:
            needed.update(m[0])
    for _f, _ks, pos in batches:
        for p in pos:
            if p[0] == "r":
                needed.add(p[1])
            elif p[0] == "s":
                needed.update(p[1])
    slot0 = len(regs)
    sizes = [len(ks) for _f, ks, _p in batches]
    out_ops, out_reads, done, width = [], [], set(), 0
    for lv in sorted(by_level):
        for k in by_level[lv]:
            b = member_of.get(k)
            if b is None:
                out_ops.append(ops[k])
                out_reads.append(meta[k][0])
                width += 1
            elif b not in done:
                done.add(b)
                f, ks, pos = batches[b]
                views = [(j, meta[m][1][0]) for j, m in enumerate(ks) if meta[m][1][0] in needed]
                op, reads = _batch_op(f, pos, slot0 + b, views, slot0, sizes)
                out_ops.append(op)
                out_reads.append(reads)
                width += len(ks)
    return out_ops, out_reads, slot0 + len(batches), width, max(sizes)


def _fetch(p, slot0, sizes):
    """(function (R, E) -> the argument's (k, n) rows or broadcastable value, registers it reads)."""
    kind = p[0]
    if kind == "c":
        v = p[1]
        return (lambda R, E: v), ()
    if kind == "r":
        i = p[1]
        return (lambda R, E: R[i]), (i,)
    if kind == "s":
        rs = tuple(p[1])
        return (lambda R, E: np.stack([_full(R[i], E.n) for i in rs])), rs
    rows = p[-1]
    lo, hi = rows[0], rows[-1] + 1
    contiguous = rows == list(range(lo, hi))
    idx = np.array(rows, np.intp)
    if kind == "l":
        if contiguous:
            return (lambda R, E: E.value[lo:hi]), ()
        return (lambda R, E: E.value[idx]), ()  # a strided view: fancy indexing beats np.take
    src = slot0 + p[1]
    if contiguous and lo == 0 and hi == sizes[p[1]]:
        return (lambda R, E: R[src]), (src,)
    if contiguous:
        return (lambda R, E: R[src][lo:hi]), (src,)
    return (lambda R, E: np.take(R[src], idx, axis=0)), (src,)


def _batch_op(f, pos, slot, views, slot0, sizes):
    """One op computing f on the stacked arguments of a batch's members into R[slot] (k, n), and
    the members' registers that are read one by one as views of its rows."""
    fetch, reads = [], []
    for p in pos:
        g, rs = _fetch(p, slot0, sizes)
        fetch.append(g)
        reads.extend(rs)
    views = tuple(views)
    if len(fetch) == 2:
        g0, g1 = fetch

        def op(R, E):
            B = R[slot] = f(g0(R, E), g1(R, E))
            for j, i in views:
                R[i] = B[j]
    else:
        def op(R, E):
            B = R[slot] = f(*[g(R, E) for g in fetch])
            for j, i in views:
                R[i] = B[j]
    return op, tuple(reads)


class Compiler:
    """Builds one plan. ctx: 'prior' | 'step' | 'eval'."""

    def __init__(self, eng: "VectorEngine", ctx: str, action=None, time0: bool = False, ev_keys=frozenset(),
                 full_rows=frozenset(), template=None):
        self.eng, self.an, self.ctx = eng, eng.an, ctx
        self.full_rows = full_rows  # state rows defined in every particle: their masks are None
        self.action, self.time0 = action, time0 or ctx == "prior"
        self.ev_keys = ev_keys
        self.ops: list = []
        # per op, (registers it reads, registers it writes, what it computes, ordered): liveness
        # (Plan.frees) and batching (_batch_ops); desc is ("fn", f, args) for f(*args), ("load", row)
        # for a full state row, None for anything else; ordered ops (random draws, checks) keep
        # their order
        self.meta: list = []
        self.nreg = 0
        self.regs: list = []  # the registers, by index
        self.memo: dict = {}  # (layer, ground) -> (def, value)
        self.enum_memo: dict = {}
        self.active: list = []  # ground variables / predicates being computed (recursion check)
        self.logw: list = []
        self.state_keys = self.an.state_keys()
        # mask register -> the set of (register, polarity) literals it is the conjunction of; lets
        # provably disjoint clause bodies (a frame rule's D vs \+ D) skip their runtime overlap check
        self.lits: dict = {}
        self.cse: dict = {}  # (f, kind, support, inputs) -> register
        self.defs: dict = {}  # register index -> (f, args) it was computed by (fn)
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
            self.emit(op, writes=(ri,))
            args.append(r)
            j += 1
        return Struct(functor, tuple(args))

    # ---- registers and ops ------------------------------------------------------------------------
    def reg(self, kind, support=None) -> Reg:
        r = Reg(self.nreg, kind, support)
        self.nreg += 1
        self.regs.append(r)
        return r

    def emit(self, op, reads=(), writes=(), desc=None, ordered=False) -> None:
        """Append an op. Args: ``reads``/``writes``: the indices of all the registers it reads (a
        register is dropped after its last reader) and writes; ``desc``: see ``meta``; ``ordered``:
        it draws random numbers or raises (batching keeps such ops in their order, so a plan's random
        stream and first error are the same batched or not)."""
        self.ops.append(op)
        self.meta.append((tuple(reads), tuple(writes), desc, ordered))

    def finish(self, writes=None, result=None, logw=None, version=0) -> "Plan":
        """The plan of the ops emitted so far (unless the engine says not to: samplers' parameters
        folded into them, _fold_samplers, and a batched version for small runs, _batch_ops)."""
        writes, logw = writes or [], logw or []
        keep: set = set()
        _collect_regs((writes, result, logw), keep)
        ops, meta = self.ops, self.meta
        if self.eng.optimise:
            ops, meta = _fold_updates(*_fold_samplers(*_drop_dead(ops, meta, keep), keep), keep)
        plan = Plan(ops, self.nreg, writes, result, logw, version, width=len(ops))
        plan.plan_frees([m[0] for m in meta])
        if self.eng.optimise:
            flat = ops
            ops, reads, nreg, width, rows = _batch_ops(flat, meta, self.regs, keep)
            if len(ops) < len(flat):
                plan.small = Plan(ops, nreg, writes, result, logw, version, width=width).plan_frees(reads)
                plan.small_n = BATCH_ELEMS // rows
        return plan

    def fn(self, f, args, kind="num", support=None) -> Reg:
        """A register computed as f(*args) (args: registers or constants). f is pure, so the same
        computation on the same inputs is reused (common subexpressions, e.g. XO - 10 for every S),
        and computations whose result is known exactly take no op: x - 0.0, x * 1.0, x / 1.0 are x,
        and |b - a| is |a - b| (IEEE subtraction is exact under swapping the operands but for the
        sign), e.g. one |XS - XO| for the occlusion tests of both (O, S) and (S, O)."""
        same = self._known(f, args, kind)
        if same is not None:
            return same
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
            self.defs[o.i] = (f, tuple(args))
        return o

    def _known(self, f, args, kind):
        """A register that already holds f(*args) exactly (see fn), or None."""
        if kind != "num" or len(args) not in (1, 2):
            return None
        a, b = args[0], args[-1]
        num = [isinstance(x, Reg) and x.kind == "num" for x in args]
        if f is np.subtract and num[0] and isinstance(b, float) and b == 0.0 and math.copysign(1.0, b) > 0:
            return a  # x - (+0.0) == x, -0.0 included (x + 0.0 is not: -0.0 + 0.0 is +0.0)
        if f is np.multiply and num[0] and isinstance(b, float) and b == 1.0:
            return a
        if f is np.multiply and num[-1] and isinstance(a, float) and a == 1.0:
            return b
        if f is np.true_divide and num[0] and isinstance(b, float) and b == 1.0:
            return a
        if f is np.absolute and num[0]:
            d = self.defs.get(a.i)
            if d is not None and d[0] is np.subtract and all(isinstance(x, Reg) for x in d[1]):
                swapped = self.cse.get((np.subtract, "num", None, (("r", d[1][1].i), ("r", d[1][0].i))))
                if swapped is not None:
                    return self.cse.get((np.absolute, "num", None, (("r", swapped.i),)))
        return None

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
        self.emit(op, [x.i for x in args if isinstance(x, Reg)], (oi,),
                  ("fn", f, tuple(("r", x.i) if isinstance(x, Reg) else ("c", x) for x in args)))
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
        """A registered built-in: a mask op per branch. A built-in whose function has ``prepared``
        (argument positions) and ``prepare``/``test`` methods, with fn(*args) == test(*other args,
        prepare(*prepared args)), has its preparation computed as a common subexpression: once per
        plan for the same argument registers (e.g. reachable/6's grid cell of one object's (X, Y)
        for every arm and kind), not once per call."""
        pred = self.eng.registry.get(functor_key(term))
        prepared = tuple(getattr(pred.fn, "prepared", ()))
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
            call = pred
            if prepared:
                key = self.fn(pred.fn.prepare, [vals[j] for j in prepared], "prepared")
                vals = [v for j, v in enumerate(vals) if j not in prepared] + [key]
                call = bi.RegisteredPredicate(pred.name, pred.arity, pred.fn.test, pred.doc)
            regs = [(j, v.i) for j, v in enumerate(vals) if isinstance(v, Reg)]
            o = self.reg("bool")
            oi = o.i

            def op(R, E, vals=vals, regs=regs, oi=oi, call=call):
                args = list(vals)
                for j, i in regs:
                    args[j] = R[i]
                R[oi] = bi.call_registered(call, args, E.n)
            self.emit(op, [i for _j, i in regs], (oi,))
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
            saved = (self.ops, self.meta, self.memo, self.logw, self.cse)
            self.ops, self.meta, self.memo, self.logw, self.cse = [], [], dict(self.memo), [], dict(self.cse)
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
                self.ops, self.meta, self.memo, self.logw, self.cse = saved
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
            self.emit(op, writes=(vi,), desc=("load", row))
            return (None, v)
        d, v = self.reg("bool"), self.reg(kind, support)
        di, vi = d.i, v.i

        def op(R, E):
            if row < E.value.shape[0]:
                R[di], R[vi] = E.defined[row], E.value[row]
            else:
                R[di], R[vi] = np.zeros(E.n, bool), np.zeros(E.n)
        self.emit(op, writes=(di, vi))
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
        self.emit(op, [mi], ordered=True)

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
            self.emit(op, writes=(ei,))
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
                self.emit(op, [i for _j, i in pregs] + [ei], (oi,))
                return ev_val, params, o
            if len(values) == 1:
                return values[0], params, None
            o = self.reg(kind, tuple(values))
            oi = o.i

            def op(R, E):
                ps = current_probs(R)
                R[oi] = table[bi.sample_index(ps, E.rng, E.n)]
            self.emit(op, [i for _j, i in pregs], (oi,), ordered=True)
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
        pregs = tuple((j, p.i) for j, p in enumerate(params) if isinstance(p, Reg))
        pbase = tuple(params)
        if not isinstance(mask, Reg):
            def op(R, E):
                ps = list(pbase)
                for j, i in pregs:
                    ps[j] = R[i]
                R[oi] = bi.sample_numeric(name, ps, E.rng, E.n)
            self.emit(op, [i for _j, i in pregs], (oi,), ordered=True)
        else:
            spec = (name, pbase, pregs, mask.i, oi, (), (), None)
            self.emit(_masked_sampler(*spec), [i for _j, i in pregs] + [mask.i], (oi,), ("sample",) + spec, True)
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
        self.emit(op, [i for _j, i in pregs] + ([] if mi is None else [mi]), ordered=True)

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


def _masked_sampler(name, pbase, pregs, mi, oi, cone=(), leaves=(), base=None):
    """The op drawing ``name``(params) only for the particles where mask register ``mi`` holds (values
    elsewhere are unused: 0). ``cone``: ops computing the parameters that only this sampler reads
    (_fold_samplers); they run here on those particles alone (``leaves``: the registers they read),
    or not at all where the clause applies to none, the common case of a secondary effect.
    ``base``: a register B; the op then computes where(mask, B + draw, B), a coordinate moved by
    its displacement where one is defined (_fold_updates)."""
    def op(R, E):
        m = _full(R[mi], E.n)
        if not m.any():  # usually (a secondary effect)
            R[oi] = np.zeros(E.n) if base is None else R[base]
            return
        idx = np.flatnonzero(m)
        full = len(idx) == E.n
        S = R
        if cone:
            S = list(R)
            if not full:
                for i in leaves:
                    S[i] = _full(R[i], E.n)[idx]
            for c in cone:
                c(S, E)
        ps = list(pbase)
        for j, i in pregs:
            ps[j] = S[i]
        if full:
            draw = bi.sample_numeric(name, ps, E.rng, E.n)
        elif not cone:
            ps = [p[idx] if isinstance(p, np.ndarray) and p.ndim else p for p in ps]
        if not full:
            draw = bi.sample_numeric(name, ps, E.rng, idx.size)
        if base is None:
            if full:
                R[oi] = draw
            else:
                R[oi] = out = np.zeros(E.n)
                out[idx] = draw
            return
        b = _full(R[base], E.n)
        if full:
            R[oi] = b + draw
        else:
            R[oi] = out = b.copy()
            out[idx] = b[idx] + draw
    return op


def _fold_updates(ops, meta, keep):
    """A masked sampler whose draw D only ``B + D`` reads, which only ``where(mask, B + D, B)`` reads
    (the same mask: a state moved by a displacement where one is defined, else unchanged, as
    DDC frame rules write it) becomes one op (_masked_sampler's base): where the clause applies
    to no particle it costs nothing. B must exist before the sampler runs, whose place in the
    random stream is kept. Returns (ops, meta)."""
    readers: dict = {}
    for k, m in enumerate(meta):
        for r in m[0]:
            readers.setdefault(r, []).append(k)
    prod = {r: k for k, m in enumerate(meta) for r in m[1]}
    out_ops, out_meta, gone = list(ops), list(meta), set()
    for k, m in enumerate(meta):
        d = m[2]
        if d is None or d[0] != "sample" or d[-1] is not None:
            continue
        _s, name, pbase, pregs, mi, oi, cone, leaves, _base = d
        add = readers.get(oi, [])
        if oi in keep or len(add) != 1 or not _is_fn(meta[add[0]], np.add, 2):
            continue
        args = [a[1] for a in meta[add[0]][2][2] if a[0] == "r"]
        if len(args) != 2 or oi not in args:
            continue
        b = args[1] if args[0] == oi else args[0]
        s_ = meta[add[0]][1][0]
        w = readers.get(s_, [])
        if b == oi or s_ in keep or len(w) != 1 or not _is_fn(meta[w[0]], np.where, 3):
            continue
        if meta[w[0]][2][2] != (("r", mi), ("r", s_), ("r", b)) or prod.get(b, -1) >= k:
            continue
        wo = meta[w[0]][1][0]
        spec = (name, pbase, pregs, mi, wo, cone, leaves, b)
        out_ops[k] = _masked_sampler(*spec)
        out_meta[k] = (m[0] + (b,), (wo,), ("sample",) + spec, True)
        gone.update((add[0], w[0]))
    if not gone:
        return ops, meta
    return [o for j, o in enumerate(out_ops) if j not in gone], [x for j, x in enumerate(out_meta) if j not in gone]


def _is_fn(m, f, arity) -> bool:
    return m[2] is not None and m[2][0] == "fn" and m[2][1] is f and len(m[2][2]) == arity


def _drop_dead(ops, meta, keep):
    """Without the pure ops (fn, load) whose results nothing reads, e.g. the B - A left behind when
    |B - A| turned out to be the register of |A - B|. Returns (ops, meta)."""
    live, out = set(keep), []
    for k in range(len(ops) - 1, -1, -1):
        rs, ws, d, _o = meta[k]
        if d is not None and d[0] in ("fn", "load") and not any(w in live for w in ws):
            continue
        live.update(rs)
        out.append(k)
    if len(out) == len(ops):
        return ops, meta
    out.reverse()
    return [ops[k] for k in out], [meta[k] for k in out]


def _fold_samplers(ops, meta, keep):
    """Move the elementwise ops that compute only a masked sampler's parameters into the sampler
    (_masked_sampler's cone), so they run on the particles where its clause applies, e.g. the mean
    7.05 + 0.57 * DX + 0.02 * DY of a secondary effect for the few particles inside approx_ok.
    An op moves when its result is no output and every reader of it is the sampler or another
    moved op. Returns (ops, meta)."""
    readers: dict = {}
    for k, m in enumerate(meta):
        for r in m[0]:
            readers.setdefault(r, []).append(k)
    prod = {r: k for k, m in enumerate(meta) for r in m[1]}
    moved: set = set()
    out_ops, out_meta = list(ops), list(meta)
    for k, m in enumerate(meta):
        d = m[2]
        if d is None or d[0] != "sample":
            continue
        _s, name, pbase, pregs, mi, oi, _c, _l, base = d
        up, stack = set(), [prod[i] for _j, i in pregs if i in prod]
        while stack:  # the elementwise ops upstream of the parameters
            q = stack.pop()
            dq = meta[q][2]
            if q in up or q in moved or dq is None or dq[0] != "fn" or not _batchable(dq[1]):
                continue
            up.add(q)
            stack.extend(prod[i] for i in meta[q][0] if i in prod)
        cone: set = set()
        for q in sorted(up, reverse=True):  # readers come after their producers: decided first
            o = meta[q][1][0]
            if o not in keep and o != mi and all(r == k or r in cone for r in readers.get(o, ())):
                cone.add(q)
        if not cone:
            continue
        made = {meta[q][1][0] for q in cone}
        leaves = {i for q in cone for i in meta[q][0] if i not in made} | {i for _j, i in pregs if i not in made}
        spec = (name, pbase, pregs, mi, oi, tuple(ops[q] for q in sorted(cone)), tuple(sorted(leaves)), base)
        out_ops[k] = _masked_sampler(*spec)
        out_meta[k] = (tuple(sorted(leaves | {mi})), (oi,), ("sample",) + spec, True)
        moved |= cone
    if not moved:
        return ops, meta
    keep_k = [k for k in range(len(ops)) if k not in moved]
    return [out_ops[k] for k in keep_k], [out_meta[k] for k in keep_k]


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

    def __init__(self, program: Program, actions=(), registry=None, templates: bool = True,
                 optimise: bool = True):
        self.program = program
        # plans compute masked samplers' parameters only where they are drawn (_fold_samplers) and
        # run isomorphic ops of different groundings as one op on small runs (_batch_ops); False:
        # the ops as compiled. Both compute the same numbers from the same random stream.
        self.optimise = optimise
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
        self._col_cache: tuple | None = None  # _columns' last answer
        self._bad_templates: set = set()  # (build, template id) whose plan could not be compiled
        self._buffers: dict = {}  # _scratch's work arrays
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
            # renamed: each ``_`` its own variable (action(tap(M, _, _)) matches tap(o1, left, 20))
            hit = [rename(g.args[0], {}) for g in c.body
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
        plan = cp.finish(writes, logw=cp.logw)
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
        return cp.finish(writes, logw=cp.logw, version=version)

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
        plan = cp.finish(result=result, logw=cp.logw, version=version)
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

    def _scratch(self, name, shape, dtype=float) -> np.ndarray:
        """A C-contiguous work array of ``shape`` that the next call with this name overwrites. A step's
        permuted copy of the state lives only inside the step: reusing its memory spares the page
        faults of a fresh megabyte each time (measured: ~2,400 faults, ~5 ms, per planning step)."""
        size = int(np.prod(shape))
        buf = self._buffers.get(name)
        if buf is None or buf.size < size or buf.dtype != np.dtype(dtype):
            buf = self._buffers[name] = np.empty(max(size, 1), dtype)
        return buf[:size].reshape(shape)

    def _new_state(self, ps, pv, pd, value=None):
        """Arrays for the next state (all undefined), static random variables carried over;
        ``value``: an array to fill instead of a new one."""
        V, n = len(self.state_names), pv.shape[1]
        if value is None:
            value = np.zeros((V, n))
        else:
            value.fill(0.0)
        defined = np.zeros((V, n), bool)
        srows = [r for r, (ly, _g) in enumerate(self.state_names) if ly == "s" and r < pv.shape[0]]
        if srows:
            value[srows], defined[srows] = pv[srows], pd[srows]
        return value, defined

    @staticmethod
    def _write(plan, R, value, defined, idx):
        spec = plan.write_spec
        if spec is None:
            # the rows defined wherever the plan runs (usually all of them) are set in one assignment
            live = [(row, d, v) for row, d, v in plan.writes if d is not False]
            always = sorted(row for row, d, _v in live if d is None)
            if always and always == list(range(always[0], always[-1] + 1)):
                always = slice(always[0], always[-1] + 1)
            spec = plan.write_spec = (always, [(row, d.i) for row, d, _v in live if d is not None],
                                      [(row, v) for row, _d, v in live if v is not None])
        always, masked, values = spec
        if always:
            defined[always, idx] = True
        for row, di in masked:
            defined[row, idx] = R[di]
        for row, v in values:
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
            keys = unit[acts]
            if (keys[1:] >= keys[:-1]).all():
                # already grouped (e.g. the planner's first step, its episodes by first action): the
                # particles need no permutation, and the state is written in place
                order, sorted_acts, sorted_units, pv, pd = None, acts, keys, ps.value, ps.defined
                sv, sd = self._new_state(ps, pv, pd)
            else:
                # a stable sort of 16-bit keys is a radix sort (10x faster than on int32 / intp keys)
                order = np.argsort(keys.astype(np.int16 if len(plans) < 2 ** 15 else np.int32), kind="stable")
                sorted_acts = acts[order]
                sorted_units = keys[order]
                # (mode="clip": out= without a bounds-checked buffer; the indices are a permutation)
                pv = np.take(ps.value, order, axis=1, out=self._scratch("pv", ps.value.shape), mode="clip")
                # rows defined everywhere read the same in any order (usually all of them): no gather
                pd = ps.defined if len(full) == ps.defined.shape[0] else np.take(ps.defined, order, axis=1)
                sv, sd = self._new_state(ps, pv, pd, self._scratch("sv", (len(self.state_names), n)))
            bounds = np.concatenate(([0], np.flatnonzero(np.diff(sorted_units)) + 1, [n]))
            slw = np.zeros(n)
            for lo, hi in zip(bounds[:-1], bounds[1:]):
                plan, values = plans[int(sorted_units[lo])]
                for sl in _chunks(int(lo), int(hi)):
                    m = sl.stop - sl.start
                    act = None if values is None else values[:, sorted_acts[sl]]
                    R = plan.run(Env(m, rng, pv[:, sl], pd[:, sl], evv, act))
                    self._write(plan, R, sv, sd, sl)
                    slw[sl] = self._logw(plan, R, m)
            if order is None:
                value, defined, logw = sv, sd, ps.log_weights + slw
            else:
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
        sizes = np.bincount(acts, minlength=len(self.actions)).tolist()  # Python ints: no numpy per action
        present = [a for a, c in enumerate(sizes) if c]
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
                n = sum(sizes[b] for b in group)
                if tplan is not None and _run_cost(tplan, n) < sum(_run_cost(pl, sizes[b]) for pl, b in zip(own, group)):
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
        cols, rows = self._columns(plan, actions)
        mat = np.zeros((len(cols), ps.n), bool)  # filled by contiguous rows, returned as its (N, n) transpose
        for mi, js in rows.items():
            if mi is None:
                mat[js] = True
                continue
            for sl, _m, R in runs:
                mat[js, sl] = R[mi]  # broadcasts one mask into all its columns at once
        return self._names(cols), mat.T

    def _columns(self, plan, actions):
        """(column terms, mask register (None: every particle) -> the columns it fills, e.g. both
        distances of an arm) of an applicability plan. Kept for the last plan and list of action
        terms, so a caller passing the same list each time (the planner) does not hash its terms."""
        hit = self._col_cache
        if (hit is not None and hit[0] is plan and hit[1] is actions
                and (actions is None or (len(actions) == len(hit[2]) and all(a is b for a, b in zip(actions, hit[2]))))):
            return hit[3], hit[4]
        if actions is not None:
            cols = [parse_single(x, "action") if isinstance(x, str) else x for x in actions]
        else:
            cols = [g for g, _m in plan.result]
        by = {g: m for g, m in plan.result}
        rows: dict = {}
        for j, g in enumerate(cols):
            m = by.get(g, False)
            if m is not False:
                rows.setdefault(None if m is None else m.i, []).append(j)
        self._col_cache = (plan, actions, None if actions is None else tuple(actions), cols, rows)
        return cols, rows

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
# even at 500-2,000 particles per op when every op was one numpy call. Since small runs execute
# batched plans (fewer, wider calls) and masked samplers draw only where they apply, 2,000 measured
# best in paired planner runs: 5-10% faster than 500 with the paper-style model (six objects), the
# same within noise with a learned program (benchmarks/bench_planner.py --learned).
# RUN_OPS: the step's own work per run (gathering the action table, writing the state rows) in ops.
RUN_PARTICLES = 2000
RUN_OPS = 20


def _run_cost(plan, n):
    """A plan run's cost on n particles, in units of one op's fixed cost (a batched op costs one
    fixed cost and its rows' per-particle cost)."""
    p = plan.for_n(n)
    return (len(p.ops) + RUN_OPS) + (p.width + RUN_OPS) * n / RUN_PARTICLES


def _mask(m, R, n):
    if m is None:
        return np.ones(n, bool)
    if m is False:
        return np.zeros(n, bool)
    return _full(R[m.i], n).copy()


def _full(x, n):
    """x as an (n,) array: registers nearly always are one (np.broadcast_to costs ~3 us a call)."""
    return x if getattr(x, "shape", None) == (n,) else np.broadcast_to(x, (n,))
