"""Queries on either engine: probability of a body and expectation of a random variable given
evidence, plus rollouts through actions. Evidence ``T ~= V`` is applied by likelihood weighting
where T is sampled (a point mass ``val`` gives weight 1 or 0)."""

from __future__ import annotations

import numpy as np

from relaff_drake.dc.errors import DCError
from relaff_drake.dc.parser import parse_single, parse_term
from relaff_drake.dc.program import literal_time
from relaff_drake.dc.terms import Num, Struct, Var, is_ground


def parse_evidence(text: str):
    """``"coordX(o1):0 ~= 3.5"`` -> (term, value term)."""
    body = parse_term(text, f"evidence {text!r}")
    if len(body) != 1 or not (isinstance(body[0], Struct) and body[0].functor == "~=") :
        raise DCError(f"evidence {text!r}: expected 'TERM ~= VALUE', e.g. 'coordX(o1):0 ~= 3.5'")
    term, value = body[0].args
    if isinstance(value, Struct) and value.functor == "-" and len(value.args) == 1 and isinstance(value.args[0], Num):
        value = Num(-value.args[0].value)
    return term, value


def normalise_evidence(evidence) -> dict:
    """{(layer, ground term): value} with layer 's' (no time) or 'c' (the current time).

    Accepts None, a list of ``"T ~= V"`` strings, or a dict {term or text: value (number, text or term)}."""
    if not evidence:
        return {}
    if isinstance(evidence, dict) and all(isinstance(k, tuple) and len(k) == 2 and k[0] in ("s", "c") for k in evidence):
        return dict(evidence)  # already normalised
    items = []
    if isinstance(evidence, dict):
        for k, v in evidence.items():
            term = parse_single(k, "evidence") if isinstance(k, str) else k
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                v = Num(v)
            elif isinstance(v, str):
                v = parse_single(v, "evidence value")
            items.append((term, v))
    else:
        items = [parse_evidence(e) if isinstance(e, str) else e for e in evidence]
    out = {}
    for term, value in items:
        rv, time = literal_time(term)
        if not is_ground(rv) or not is_ground(value):
            raise DCError(f"evidence {term} ~= {value}: both sides must be ground")
        if time == "t+1":
            raise DCError(f"evidence {term}: use :t (the time the evidence is about), not :t+1")
        out[("s" if time is None else "c", rv)] = value
    return out


def _weights(logw: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(logw).any():
        raise DCError(f"the evidence has probability zero in every one of the {len(logw)} samples ({what})")
    m = logw[np.isfinite(logw)].max()
    return np.exp(logw - m)


def _check_query(engine, body) -> tuple:
    from relaff_drake.dc.check import check_use, walk
    body = parse_term(body, f"query {body!r}") if isinstance(body, str) else tuple(body)
    for g in body:
        for kind, term, time, _ in walk(g):
            check_use(engine.an, kind, term, time, {None, "t", "0"}, "query", "query")
    return body


def _run(engine, n, seed, actions, evidence):
    """Prior, then the actions; evidence on static variables weights the prior, evidence on state
    variables weights the particles where they are sampled at the final time."""
    rng = np.random.default_rng(seed)
    actions = list(actions or ())
    ev = normalise_evidence(evidence)
    static_ev = {k: v for k, v in ev.items() if k[0] == "s"}
    parts = engine.prior(n, rng, evidence=ev if not actions else static_ev)
    for i, a in enumerate(actions):
        last = i == len(actions) - 1
        parts = engine.step(parts, a, rng, evidence={k: v for k, v in ev.items() if k[0] == "c"} if last else None)
    return parts, rng


def probability(engine, body, evidence=None, n: int = 10000, seed: int = 0, actions=()) -> float:
    """P(body | evidence) after applying ``actions`` from the :0 prior (``:t`` in body = the final time).

    Args:
        engine: a ReferenceEngine or VectorEngine.
        body: text like ``"displ(o1) ~= D, D > 6"`` or parsed literals.
        evidence: see normalise_evidence; about the final time.
        n: number of samples. seed: the random seed.
        actions: ground action terms (text) applied in order.
    Returns:
        the weighted fraction of samples in which the body holds.
    """
    return estimate(engine, body, evidence, n, seed, actions)[0]


def estimate(engine, body, evidence=None, n: int = 10000, seed: int = 0, actions=()) -> tuple[float, float]:
    """(probability, effective sample size) of ``body``; see ``probability``. The effective sample
    size (sum w)^2 / sum w^2 says how many samples the likelihood weights are worth."""
    body = _check_query(engine, body)
    _check_evidence(engine, evidence)
    parts, rng = _run(engine, n, seed, actions, evidence)
    ok, lw = engine.holds(parts, body, rng, evidence=evidence)
    w = _weights(parts.log_weights + lw, "probability")
    return float(np.sum(w * ok) / np.sum(w)), float(np.sum(w) ** 2 / np.sum(w * w))


def expectation(engine, term, evidence=None, n: int = 10000, seed: int = 0, actions=()) -> float:
    """E[term | evidence] over the samples in which the random variable ``term`` is defined."""
    t = parse_single(term, f"expect {term!r}") if isinstance(term, str) else term
    rv, time = literal_time(t)
    if not is_ground(rv):
        raise DCError(f"expect {term}: the random variable must be ground")
    _check_query(engine, (Struct("~=", (t, _FreshVar)),))
    _check_evidence(engine, evidence)
    parts, rng = _run(engine, n, seed, actions, evidence)
    vals, dfn, lw = engine.value(parts, t, rng, evidence=evidence)
    w = _weights(parts.log_weights + lw, "expectation") * dfn
    if w.sum() == 0:
        raise DCError(f"{t} is undefined in every one of the {n} samples")
    return float(np.sum(w * np.where(dfn, vals, 0.0)) / np.sum(w))


_FreshVar = Var("_V")  # stands for "any value" when checking an expectation's variable


def _check_evidence(engine, evidence) -> None:
    from relaff_drake.dc.check import check_use
    for (layer, g) in normalise_evidence(evidence):
        check_use(engine.an, "value", g, None if layer == "s" else "t", {None, "t", "0"}, f"evidence {g}", "query")

