"""The flat Monte-Carlo planner of the paper's Algorithm 1 (section 5.3), vectorised.

For each applicable first action a0, N_e episodes of d actions are sampled from the start state:
a0, then the default policy, uniform over the actions applicable in each *sampled* state. The reward
is the paper's r(s, a | G): -1 for acting in a state where the goal does not hold, 0 once it holds
(the episode then stops). So

    Q(s0, a0) = mean return = -E[min(T, d)],  T = the number of actions until the goal holds,

Q = -1 when a0 alone reaches the goal, Q = -d when the goal is never reached within the horizon,
and p_goal(a0) = P(T <= d), the goal holds after at most d actions. An episode whose sampled state
has no applicable action cannot change any more: it pays -1 for each remaining step. (Algorithm 1's
line 4 sums r_0 .. r_d, d + 1 rewards, which is why the paper's Table 4 goes down to -4.999 for
d = 4; here the d rewards of the episode's d actions are summed, so Q = -d means "never reached".)

Q needs the states s_0 .. s_{d-1} only; the last action matters only for p_goal, so by default it is
sampled only for the episodes of the best first actions (all of them with ``p_goal_all=True``).

All episodes of all first actions are one particle array on the vectorised DC engine: each step
is one engine step (the engine groups particles by action), one goal query and one applicability
query on the episodes still running.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from relaff_drake.dc import ParticleSet
from relaff_drake.evaluation.records import PLANNERS

from planning.domain import Domain

DEFAULT_EPISODES = 1000
DEFAULT_HORIZON = 4
# "flat": Algorithm 1 (this module, the default); "search": the open-loop search of
# planning/sequence_search.py (Q from each first action's best continuation, not a random one).
# The names are the harness's (relaff_drake/evaluation/records.py), so the CLI and the loops agree.
DEFAULT_PLANNER = PLANNERS[0]


@dataclass
class PlanResult:
    """A planning step's outcome.

    Attributes:
        q: first action -> Q estimate (in the domain's action order).
        best: the argmax of Q; among equal values the one with the higher p_goal, then the first
            in action order; None without applicable actions.
        p_goal: P(goal holds within the horizon | best first action, then the uniform default policy);
            None without applicable actions. The closed loop replans after every action, so it
            usually does better than this.
        p_goal_by_action: the same for the best first actions (tied on the value ``best`` is
            chosen by), or for every first action when planned with ``p_goal_all``.
        q_stderr: the standard error of each Q estimate.
        goal_holds: the goal already holds in the start state (weighted majority of its particles).
        seconds: wall time of the planning step.
        episodes, horizon: N_e and d (for the open-loop search: samples per sequence and d).
        plan: the whole sequence the best first action starts, when the planner has one (the
            open-loop search of planning/sequence_search.py); () for Algorithm 1.
        sweeping: the first actions that would sweep a neighbour (Domain.sweeping).
    """

    q: dict[str, float]
    best: str | None
    p_goal: float | None
    p_goal_by_action: dict[str, float] = field(default_factory=dict)
    q_stderr: dict[str, float] = field(default_factory=dict)
    goal_holds: bool = False
    seconds: float = 0.0
    episodes: int = DEFAULT_EPISODES
    horizon: int = DEFAULT_HORIZON
    plan: tuple[str, ...] = ()
    sweeping: tuple[str, ...] = ()

    def to_json(self) -> dict:
        """The CLI's JSON: {"q": {...}, "q_stderr": {...}, "p_goal_by_action": {...}, "best": ...,
        "p_goal": ..., "plan": [...] or null, "seconds": ...}. A first action whose standard error or
        p_goal the planner did not estimate has null there; "plan" is the best sequence of the
        open-loop search, null for Algorithm 1 (which has none)."""
        return {"q": {a: round(v, 6) for a, v in self.q.items()},
                "q_stderr": {a: _rounded(self.q_stderr.get(a)) for a in self.q},
                "p_goal_by_action": {a: _rounded(self.p_goal_by_action.get(a)) for a in self.q},
                "best": self.best, "p_goal": _rounded(self.p_goal),
                "plan": list(self.plan) if self.plan else None,
                "seconds": round(self.seconds, 6)}


def _rounded(v: float | None) -> float | None:
    """A JSON number, or None for a value not estimated (missing or NaN: JSON has no NaN)."""
    return None if v is None or not np.isfinite(v) else round(float(v), 6)


def row_counts(mask: np.ndarray) -> np.ndarray:
    """The number of True entries in each row of a bool matrix (n, K)."""
    t = mask.T
    if mask.shape[1] < 256 and t.flags.c_contiguous:
        # the engine's matrix is the transpose of a (K, n) array: K row additions of bytes
        return t.view(np.uint8).sum(axis=0, dtype=np.uint8).astype(np.intp)
    return np.count_nonzero(mask, axis=1)


def uniform_choice(mask: np.ndarray, rng: np.random.Generator, counts: np.ndarray | None = None) -> np.ndarray:
    """For each row of a bool matrix (n, K) with at least one True, a column index drawn uniformly
    among its True entries (``counts``: its row_counts, if known)."""
    n, k = mask.shape
    counts = row_counts(mask) if counts is None else counts
    flat = np.flatnonzero(np.ascontiguousarray(mask))  # the True entries, row after row
    start = np.cumsum(counts) - counts  # where each row's entries begin in ``flat``
    return flat[start + (rng.random(n) * counts).astype(np.intp)] % k


def start_particles(domain: Domain, start: ParticleSet | None, rng: np.random.Generator) -> ParticleSet:
    """The start state as particles: the scene's (one particle) or a belief's."""
    return domain.engine.prior(1, rng) if start is None else start


def plan(domain: Domain, start: ParticleSet | None = None, *, episodes: int = DEFAULT_EPISODES,
         horizon: int = DEFAULT_HORIZON, rng: np.random.Generator | int = 0,
         p_goal_all: bool = False, first_actions=None) -> PlanResult:
    """One planning step (Algorithm 1).

    Args:
        domain: the assembled program and engine (planning.domain.build_domain).
        start: the belief over the current state (particles, weighted), or None for the scene's
            start coordinates. Episodes start from particles resampled by weight; a first action is
            applicable when it is in at least half of the belief (by weight).
        episodes: N_e, episodes per first action.
        horizon: d, actions per episode (the first included).
        rng: a Generator or a seed.
        p_goal_all: estimate p_goal for every first action (one more full step), not only the best.
        first_actions: consider only these first actions (texts; those not applicable are ignored).
    Returns:
        The PlanResult.
    """
    if episodes < 1 or horizon < 1:
        raise ValueError(f"episodes and horizon must be at least 1, got {episodes} and {horizon}")
    t0 = time.perf_counter()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    eng = domain.engine
    ps0 = start_particles(domain, start, rng)
    w0 = ps0.weights()
    _names, app0 = eng.applicable(ps0, domain.applicable_pattern, rng, actions=domain.action_terms)
    first = np.flatnonzero(w0 @ app0 >= 0.5)
    if first_actions is not None:
        wanted = set(first_actions)
        first = np.array([c for c in first if domain.actions[c] in wanted], dtype=np.intp)
    holds0, _ = eng.holds(ps0, domain.goal_query, rng)
    goal_holds = bool(w0 @ holds0 >= 0.5)
    if first.size == 0:
        return PlanResult({}, None, None, goal_holds=goal_holds, seconds=time.perf_counter() - t0,
                          episodes=episodes, horizon=horizon)
    sweeping = tuple(domain.actions[c] for c in first[domain.sweeping(ps0, rng)[first]])

    n = first.size * episodes
    src = np.zeros(n, np.intp) if ps0.n == 1 else rng.choice(ps0.n, size=n, p=w0)
    ps = ps0.take(src)
    ps = ParticleSet(ps.t, ps.value, ps.defined, np.zeros(n))
    live = np.arange(n)  # the episode each particle belongs to
    ret = np.zeros(n)
    reached = np.zeros(n, bool)
    first_cols = np.repeat(first, episodes)
    for t in range(horizon + 1):
        # at t = 0 the particles are copies of the start particles, whose goal check is done
        ok = holds0[src] if t == 0 else eng.holds(ps, domain.goal_query, rng)[0]
        if ok.any():
            reached[live[ok]] = True
            ps, live = _keep(ps, live, ~ok)
        if t == horizon or live.size == 0:
            break
        ret[live] -= 1.0  # acting in a state where the goal does not hold
        if t == horizon - 1 and not p_goal_all:
            # every reward is in, Q is final: only the best first actions' episodes go on (p_goal)
            qs = ret.reshape(first.size, episodes).mean(axis=1)
            best_rows = np.flatnonzero(qs >= qs.max() - 1e-9)
            ps, live = _keep(ps, live, np.isin(live // episodes, best_rows))
            if live.size == 0:
                break
        if t == 0:
            cols = first_cols[live]
        else:
            _names, app = eng.applicable(ps, domain.applicable_pattern, rng, actions=domain.action_terms)
            counts = row_counts(app)
            stuck = counts == 0
            if stuck.any():  # nothing can change any more: -1 for every remaining step
                ret[live[stuck]] -= horizon - 1 - t
                ps, live = _keep(ps, live, ~stuck)
                app, counts = app[~stuck], counts[~stuck]
                if live.size == 0:
                    break
            cols = uniform_choice(app, rng, counts)
        ps = eng.step(ps, domain.action_index[cols], rng)

    ret, reached = ret.reshape(first.size, episodes), reached.reshape(first.size, episodes)
    qs, ps_goal = ret.mean(axis=1), reached.mean(axis=1)
    ses = ret.std(axis=1, ddof=1) / np.sqrt(episodes) if episodes > 1 else np.full(first.size, np.nan)
    names = [domain.actions[c] for c in first]
    q = dict(zip(names, qs.tolist()))
    complete = np.ones(first.size, bool) if p_goal_all else qs >= qs.max() - 1e-9
    p = {a: v for a, v, c in zip(names, ps_goal.tolist(), complete) if c}
    se = dict(zip(names, ses.tolist()))
    best = max(p, key=lambda a: (q[a], p[a]))  # equal Q: the likelier to reach the goal, then action order
    return PlanResult(q, best, p[best], p, se, goal_holds, time.perf_counter() - t0, episodes, horizon,
                      sweeping=sweeping)


def plan_with(planner: str, domain: Domain, start: ParticleSet | None = None, *,
              episodes: int = DEFAULT_EPISODES, horizon: int = DEFAULT_HORIZON,
              rng: np.random.Generator | int = 0, first_actions=None) -> PlanResult:
    """One planning step with the planner named ``planner`` (PLANNERS). ``episodes`` is N_e for
    "flat"; "search" follows every sequence on its own sample count (sequence_search.DEFAULT_SAMPLES).

    Raises:
        ValueError: an unknown planner name.
    """
    if planner == "flat":
        return plan(domain, start, episodes=episodes, horizon=horizon, rng=rng, first_actions=first_actions)
    if planner == "search":
        from planning.sequence_search import plan_open_loop  # it imports this module

        return plan_open_loop(domain, start, horizon=horizon, rng=rng, first_actions=first_actions)
    raise ValueError(f"unknown planner {planner!r}; planners: {', '.join(PLANNERS)}")


def _keep(ps: ParticleSet, live: np.ndarray, mask: np.ndarray) -> tuple[ParticleSet, np.ndarray]:
    idx = np.flatnonzero(mask)
    return ps.take(idx), live[idx]


def q_table(result: PlanResult) -> str:
    """The Q table as a person reads it: best first, with standard errors and p_goal. A row the
    planner did not re-estimate (the open-loop search re-estimates its best sequences only) says
    "not evaluated" across both cells; a single value not estimated is "-"."""
    if not result.q:
        return "no applicable action"
    p = result.p_goal_by_action
    rows = sorted(result.q, key=lambda a: (-result.q[a], -p.get(a, 0.0)))  # stable: action order
    width = max(len("action"), *(len(a) for a in rows))
    lines = [f"{'action':<{width}}  {'Q':>7}  {'±se':>6}  {'p_goal':>6}", "-" * (width + 25)]
    for a in rows:
        mark = ("  sweeps a neighbour" if a in result.sweeping else "") + ("  <- best" if a == result.best else "")
        se, pg = _rounded(result.q_stderr.get(a)), _rounded(p.get(a))
        if se is None and pg is None:
            cells = f"{'not evaluated':>14}"  # the width of both cells and the gap between them
        else:
            cells = (f"{se:6.3f}" if se is not None else f"{'-':>6}") + "  " + \
                    (f"{pg:6.3f}" if pg is not None else f"{'-':>6}")
        lines.append(f"{a:<{width}}  {result.q[a]:7.3f}  {cells}{mark}")
    return "\n".join(lines)
