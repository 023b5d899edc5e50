"""Random small DC / DDC programs for the engine-agreement tests (tests/test_dc_engines.py)."""

from __future__ import annotations

import numpy as np


def _num(rng, lo, hi) -> str:
    return f"{rng.uniform(lo, hi):.2f}"


def _dist(rng, mean: str = "0") -> str:
    k = int(rng.integers(5))
    if k == 0:
        return f"gaussian({mean}, {_num(rng, 0.3, 3)})"
    if k == 1:
        return f"contUniform({mean} - 2, {mean} + {_num(rng, 0.5, 3)})"
    if k == 2:
        p = rng.dirichlet([1, 1, 1])
        return f"finite([{p[0]:.3f}: -1, {p[1]:.3f}:0.5, {1 - round(p[0], 3) - round(p[1], 3):.3f}:2])"
    if k == 3:
        return "uniform([-1, 0, 1, 3])"
    return f"gaussian({mean} * {_num(rng, 0.5, 1.5)}, {_num(rng, 0.3, 2)})"


def static_program(rng) -> tuple[str, str, list]:
    """(program, query, evidence) of a random static DC program over objects p, q, r."""
    objs = ["p", "q", "r"][: int(rng.integers(1, 4))]
    lines = [" ".join(f"obj({o})." for o in objs)]
    lines.append(f"a(O) ~ {_dist(rng)} := obj(O).")
    th = _num(rng, -1, 1)
    lines.append(f"b(O) ~ {_dist(rng, 'A')} := a(O) ~= A, A > {th}.")
    if rng.random() < 0.6:
        lines.append(f"b(O) ~ val({_num(rng, -2, 2)}) := a(O) ~= A, A =< {th}.")
    lines.append(f"c(O) := b(O) ~= B, B > {_num(rng, -1, 1.5)}.")
    lines.append("d(O) := obj(O), \\+ b(O) ~= _.")
    lines.append(f"e ~ bool({_num(rng, 0.1, 0.9)}).")
    lines.append("f(O) := c(O), e ~= true.")
    lines.append("f(O) := d(O), e ~= false.")
    o = objs[int(rng.integers(len(objs)))]
    queries = [f"c({o})", f"d({o})", f"f({o})", "f(X)", f"a({o}) ~= A, b({o}) ~= B, A + B > 0.5",
               f"\\+ c({o}), e ~= true"]
    q = queries[int(rng.integers(len(queries)))]
    ev = []
    if rng.random() < 0.4:
        ev.append(f"e ~= {'true' if rng.random() < 0.5 else 'false'}")
    return "\n".join(lines), q, ev


def ddc_program(rng) -> tuple[str, str, list, tuple]:
    """(program, query, evidence, actions) of a random DDC over objects p, q."""
    lines = ["obj(p). obj(q).",
             f"x(O):0 ~ gaussian({_num(rng, -1, 1)}, {_num(rng, 0.2, 2)}) := obj(O).",
             f"kick(O):t ~ {_dist(rng, '1')} := action(kick(O)).",
             f"drift:t ~ gaussian(0, {_num(rng, 0.1, 1)}) := action(wait)."]
    th = _num(rng, -1, 1)
    lines.append("x(O):t+1 ~ val(Y) := x(O):t ~= X, kick(O):t ~= K, Y is X + K.")
    lines.append("x(O):t+1 ~ val(Y) := x(O):t ~= X, \\+ kick(O):t ~= _, drift:t ~= D, Y is X + D.")
    lines.append("x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ kick(O):t ~= _, \\+ drift:t ~= _.")
    lines.append(f"hot(O):t+1 := x(O):t ~= X, X > {th}.")
    lines.append("hot(O):t+1 := hot(O):t.")
    lines.append(f"far:t := x(p):t ~= A, x(q):t ~= B, abs(A - B) > {_num(rng, 0.2, 1.5)}.")
    acts = tuple(["kick(p)", "kick(q)", "wait", "rest"][int(rng.integers(4))] for _ in range(int(rng.integers(1, 4))))
    queries = ["far:t", "hot(p):t", "\\+ hot(q):t, far:t", f"x(p):t ~= X, X > {th}"]
    return "\n".join(lines), queries[int(rng.integers(len(queries)))], [], acts


def random_cases(seed: int, n: int) -> list:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        if rng.random() < 0.5:
            text, q, ev = static_program(rng)
            out.append((text, q, ev, ()))
        else:
            out.append(ddc_program(rng))
    return out
