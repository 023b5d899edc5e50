"""Arithmetic, distributions and user-registered predicates, shared by both engines.

Every function here works on Python floats and on numpy arrays alike, so the reference sampler
(one world at a time) and the vectorised engine (N particles at once) compute the same thing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from relaff_drake.dc.errors import DCError

# ---- arithmetic -----------------------------------------------------------------------------------
BINARY = {
    "+": np.add, "-": np.subtract, "*": np.multiply, "/": np.true_divide, "**": np.power,
    "min": np.minimum, "max": np.maximum, "atan2": np.arctan2,
}
UNARY = {"-": np.negative, "abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "log": np.log,
         "sin": np.sin, "cos": np.cos}
CONSTANTS = {"pi": math.pi, "e": math.e, "inf": math.inf}
COMPARE = {"<": np.less, ">": np.greater, "=<": np.less_equal, ">=": np.greater_equal,
           "=:=": np.equal, "=\\=": np.not_equal}


def apply_op(op: str, args: list):
    """``op`` on numbers or arrays (NaN/inf instead of exceptions, the same in both engines)."""
    with np.errstate(all="ignore"):
        if len(args) == 2 and op in BINARY:
            return BINARY[op](np.asarray(args[0], float), np.asarray(args[1], float))
        if len(args) == 1 and op in UNARY:
            return UNARY[op](np.asarray(args[0], float))
    raise KeyError(op)


def is_arith_op(op: str, arity: int) -> bool:
    return (arity == 2 and op in BINARY) or (arity == 1 and op in UNARY)


# ---- user-registered vectorised predicates --------------------------------------------------------
@dataclass(frozen=True)
class RegisteredPredicate:
    name: str
    arity: int
    fn: Callable  # fn(*args) -> bool array; numbers arrive as float arrays or floats, atoms as str
    doc: str = ""


class PredicateRegistry:
    """Built-in predicates backed by vectorised Python functions, e.g. ``reachable/6`` from the IK
    maps. A registered predicate is a test: every argument must be bound when it is called."""

    def __init__(self):
        self._preds: dict[tuple[str, int], RegisteredPredicate] = {}

    def register(self, name: str, arity: int, fn: Callable, doc: str = "") -> None:
        """Register ``name/arity``. ``fn`` takes one argument per position (numpy float arrays of
        shape (N,) or Python floats for numbers, str for atoms) and returns bools broadcastable to (N,)."""
        self._preds[(name, arity)] = RegisteredPredicate(name, arity, fn, doc)

    def __contains__(self, key) -> bool:
        return key in self._preds

    def get(self, key) -> RegisteredPredicate:
        return self._preds[key]

    def copy(self) -> "PredicateRegistry":
        r = PredicateRegistry()
        r._preds = dict(self._preds)
        return r


REGISTRY = PredicateRegistry()  # the default registry both engines use


def register_predicate(name: str, arity: int, fn: Callable, doc: str = "") -> None:
    """Register a vectorised built-in in the default registry (see PredicateRegistry.register)."""
    REGISTRY.register(name, arity, fn, doc)


def call_registered(pred: RegisteredPredicate, args: list, n: int) -> np.ndarray:
    out = np.asarray(pred.fn(*args), dtype=bool)
    return np.broadcast_to(out, (n,)) if out.shape != (n,) else out


# ---- distributions --------------------------------------------------------------------------------
CONTINUOUS = {"gaussian", "contUniform", "beta", "gamma"}
NUMERIC = CONTINUOUS | {"poisson"}
DISCRETE_SUPPORT = {"finite", "uniform", "bool", "val"}


def check_numeric_params(name: str, p: list, where: str) -> None:
    """Refuse parameters that define no distribution (works on floats or arrays: any bad value)."""
    def bad(cond):
        return bool(np.any(cond))

    with np.errstate(invalid="ignore"):
        if name == "gaussian" and bad(~(np.asarray(p[1]) >= 0)):
            raise DCError(f"{where}: gaussian variance must be >= 0, got {_show(p[1])}")
        if name == "contUniform" and bad(~(np.asarray(p[1]) > np.asarray(p[0]))):
            raise DCError(f"{where}: contUniform(A, B) needs A < B, got A={_show(p[0])}, B={_show(p[1])}")
        if name == "poisson" and bad(~(np.asarray(p[0]) >= 0)):
            raise DCError(f"{where}: poisson rate must be >= 0, got {_show(p[0])}")
        if name in ("beta", "gamma") and bad(~((np.asarray(p[0]) > 0) & (np.asarray(p[1]) > 0))):
            raise DCError(f"{where}: {name} parameters must be > 0, got {_show(p[0])}, {_show(p[1])}")


def _show(x) -> str:
    a = np.asarray(x, float)
    if a.ndim == 0:
        return f"{float(a):g}"
    bad = a[~np.isfinite(a) | (a < 0)] if a.size else a
    return f"{float(bad[0] if bad.size else a.flat[0]):g} (in some particles)"


def sample_numeric(name: str, p: list, rng: np.random.Generator, n: int) -> np.ndarray:
    """n draws (float array) of a numeric distribution; parameters are floats or (n,) arrays."""
    if name == "gaussian":
        return p[0] + np.sqrt(p[1]) * rng.standard_normal(n)
    if name == "contUniform":
        return p[0] + (np.asarray(p[1]) - p[0]) * rng.random(n)
    if name == "poisson":
        return rng.poisson(np.broadcast_to(p[0], (n,))).astype(float)
    if name == "beta":
        return rng.beta(np.broadcast_to(p[0], (n,)), np.broadcast_to(p[1], (n,)))
    if name == "gamma":
        return rng.gamma(np.broadcast_to(p[0], (n,)), np.broadcast_to(p[1], (n,)))
    raise KeyError(name)


def _gammaln(x):
    # scipy.special costs ~0.2 s to import: only programs with poisson/beta/gamma evidence pay it.
    from scipy.special import gammaln

    return gammaln(x)


def logpdf_numeric(name: str, p: list, x) -> np.ndarray:
    """log density (continuous) or log mass (poisson) at x."""
    x = np.asarray(x, float)
    with np.errstate(all="ignore"):
        if name == "gaussian":
            var = np.asarray(p[1], float)
            return np.where(var > 0, -0.5 * (x - p[0]) ** 2 / var - 0.5 * np.log(2 * np.pi * var),
                            np.where(x == p[0], 0.0, -np.inf))
        if name == "contUniform":
            a, b = np.asarray(p[0], float), np.asarray(p[1], float)
            return np.where((x >= a) & (x <= b), -np.log(b - a), -np.inf)
        if name == "poisson":
            lam = np.asarray(p[0], float)
            ok = (x >= 0) & (x == np.floor(x))
            return np.where(ok, x * np.log(lam) - lam - _gammaln(x + 1), -np.inf)
        if name == "beta":
            a, b = p
            ok = (x > 0) & (x < 1)
            return np.where(ok, (a - 1) * np.log(x) + (b - 1) * np.log1p(-x) + _gammaln(a + b) - _gammaln(a) - _gammaln(b), -np.inf)
        if name == "gamma":
            k, th = p
            return np.where(x > 0, (k - 1) * np.log(x) - x / th - _gammaln(k) - k * np.log(th), -np.inf)
    raise KeyError(name)


def check_probabilities(probs: list, where: str) -> None:
    """Probabilities of a finite distribution: each in [0, 1], summing to 1 (floats or arrays)."""
    total = np.zeros(())
    for q in probs:
        q = np.asarray(q, float)
        if np.any(~((q >= 0) & (q <= 1))):
            raise DCError(f"{where}: finite probability {_show(q)} is not in [0, 1]")
        total = total + q
    if np.any(np.abs(total - 1.0) > 1e-6):
        raise DCError(f"{where}: finite probabilities sum to {_show(total if total.ndim == 0 else total[np.argmax(np.abs(total - 1))])}, not 1")


def sample_index(probs: list, rng: np.random.Generator, n: int) -> np.ndarray:
    """Index of the drawn alternative (int array (n,)) for probabilities given as floats or arrays."""
    u = rng.random(n)
    idx = np.zeros(n, dtype=np.int64)
    cum = np.zeros(n)
    for q in probs[:-1]:
        cum = cum + q
        idx += u >= cum
    return idx
