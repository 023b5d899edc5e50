"""Open-loop search over action sequences: does the robot have a plan for this scene at all?

The flat Monte-Carlo planner (planning/planner.py) estimates how good each first action is when the
rest of the episode is played by the uniform default policy. It cannot say whether a scene is
solvable: when three or four specific actions are needed, almost no random episode reaches the goal
and every Q is -d. This module answers the other question, breadth-first and exhaustively:

    the shortest sequence a1 .. ak (k <= depth) of actions, each applicable in the states it meets,
    after which the goal has held with probability >= threshold under the learned program.

Each candidate sequence is followed on ``samples`` particles (the program's outcomes are sampled,
so a sequence that works only by luck scores low). An action is applicable to a sequence when it is
applicable in at least half of its particles, as in the planner; on a particle where it is not,
the plan cannot be carried on, and that particle reaches nothing more. A particle counts as having
reached the goal once the goal held after one of its actions: the closed loop stops there.

All sequences of one length are one particle array on the vectorised engine, so a depth-4 search
over ~20 actions is a few engine steps on ~10^5-10^6 particles. When a level would exceed
``max_sequences``, a random subset of that size is kept (seeded) and the result says the search
was not exhaustive.

Two uses:
- `shortest_plan`: `relaff scenes --solvable` keeps only starting configurations the robot can solve
  within the action budget with its own action spaces (reachability, occlusion) and learned effects.
- `plan_open_loop`: a planner beside Algorithm 1 (``--planner search``). Q(s0, a0) is the mean return
  of the best open-loop continuation of a0 found by the search, instead of the uniform default
  policy's: -T when the goal first holds after T actions; a miss scores Algorithm 1's -(d + 1) less
  MISS_PENALTY, so that a surer plan beats a quicker one. The closed loop replans after every
  action, so an open-loop plan is only ever used for its first action. Because the search takes a
  maximum over many sequences of a few samples each, the best few sequences are re-estimated on
  fresh samples before one is chosen (otherwise a lucky 8-sample estimate wins).

No Drake is imported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from relaff_drake.dc import ParticleSet

from planning.domain import Domain
from planning.planner import PlanResult, start_particles

DEFAULT_SAMPLES = 8
DEFAULT_THRESHOLD = 0.5
DEFAULT_MAX_SEQUENCES = 100_000
# plan_open_loop: how many of the best sequences are re-estimated, and on how many samples each
RERANK_SEQUENCES = 32
RERANK_SAMPLES = 200
# What plan_open_loop takes off the -(d + 1) return of a sequence that misses the goal, in actions.
# With the paper's return (0) a quicker plan wins over a surer one: two actions that succeed with
# p = .9 score -2.3, three that surely do -3, and the first fails the episode one time in ten.
# Success is what the evaluation counts first; at 20, one percentage point of p_goal is worth a
# fifth of an action. Measured in the model world (docs/benchmarks.md, session 7): on the ten
# hardest scenes of eval/paper.json, 20 fresh seeds each, success 0 -> 169/200, 8 -> 189,
# 20 -> 188, 100 -> 190, for 0.11-0.27 more actions an episode.
MISS_PENALTY = 20.0


@dataclass(frozen=True)
class SearchResult:
    """The outcome of `shortest_plan`.

    Attributes:
        sequence: the best sequence found (texts), or () when the goal already holds, or None when no
            sequence of at most ``depth`` actions reaches ``threshold``.
        p_goal: its probability of reaching the goal, re-estimated on fresh samples (when
            ``sequence`` is None: the best estimate met on the way, re-estimated or not).
        goal_holds: the goal holds in the start state.
        sequences: how many sequences were followed, over all levels.
        exhaustive: every applicable sequence up to the last level searched was followed.
    """

    sequence: tuple[str, ...] | None
    p_goal: float
    goal_holds: bool
    sequences: int
    exhaustive: bool

    @property
    def length(self) -> int | None:
        return None if self.sequence is None else len(self.sequence)


def _check(depth, samples, max_sequences):
    if depth < 1 or samples < 1 or max_sequences < 1:
        raise ValueError(f"depth, samples and max_sequences must be at least 1, got {depth}, {samples}, {max_sequences}")


def _goal_holds(domain: Domain, ps: ParticleSet, rng) -> bool:
    holds, _ = domain.engine.holds(ps, domain.goal_query, rng)
    return bool(ps.weights() @ holds >= 0.5)


def _draw(ps0: ParticleSet, n: int, rng) -> ParticleSet:
    """n particles resampled from a belief by weight (copies of the scene's single particle)."""
    src = np.zeros(n, np.intp) if ps0.n == 1 else rng.choice(ps0.n, size=n, p=ps0.weights())
    ps = ps0.take(src)
    return ParticleSet(ps.t, ps.value, ps.defined, np.zeros(n))


def _levels(domain: Domain, ps0: ParticleSet, depth: int, samples: int, max_sequences: int, rng):
    """Breadth-first over action sequences. Yields, for each length L = 1..depth, (prefixes, t_reach,
    exhaustive): prefixes (G, L) the action columns of each sequence; t_reach (G, samples) the
    number of actions after which the goal first held on each particle (depth + 1: not (yet));
    whether every applicable sequence so far was followed."""
    eng = domain.engine
    ps = _draw(ps0, samples, rng)
    t_reach = np.full(samples, depth + 1)
    stuck = np.zeros(samples, bool)  # the sequence met an action not applicable on this particle
    prefixes = np.zeros((1, 0), np.intp)
    exhaustive = True
    for level in range(1, depth + 1):
        groups = prefixes.shape[0]
        _names, app = eng.applicable(ps, domain.applicable_pattern, rng, actions=domain.action_terms)
        usable = app.reshape(groups, samples, -1).mean(axis=1) >= 0.5
        g, a = np.nonzero(usable)
        if g.size == 0:
            return
        if g.size > max_sequences:
            keep = np.sort(rng.choice(g.size, size=max_sequences, replace=False))
            g, a, exhaustive = g[keep], a[keep], False
        rows = (g[:, None] * samples + np.arange(samples)).ravel()
        cols = np.repeat(a, samples)
        ps, stuck, t_reach = _follow(domain, ps.take(rows), cols, app[rows, cols], stuck[rows], t_reach[rows],
                                     level, depth, rng)
        prefixes = np.concatenate([prefixes[g], a[:, None]], axis=1)
        yield prefixes, t_reach.reshape(-1, samples), exhaustive


def _follow(domain: Domain, ps: ParticleSet, cols: np.ndarray, applicable: np.ndarray, stuck: np.ndarray,
            t_reach: np.ndarray, level: int, depth: int, rng):
    """One action of each particle's plan: the actions ``cols`` (columns of ``domain.actions``)
    stepped on ``ps``. Where its action is not ``applicable`` the robot could not carry the plan on:
    that particle keeps what it had reached so far and reaches nothing more (``stuck``). Returns the
    stepped particles, and new stuck and t_reach arrays (t_reach = ``level`` where the goal first
    holds on a particle not stuck; above ``depth``: not yet)."""
    stuck = stuck | ~applicable
    moved = domain.engine.step(ps, domain.action_index[cols], rng)
    ok, _ = domain.engine.holds(moved, domain.goal_query, rng)
    return moved, stuck, np.where(ok & ~stuck & (t_reach > depth), level, t_reach)


def shortest_plan(domain: Domain, start=None, *, depth: int = 4, samples: int = DEFAULT_SAMPLES,
                  threshold: float = DEFAULT_THRESHOLD, max_sequences: int = DEFAULT_MAX_SEQUENCES,
                  confirm: int = RERANK_SEQUENCES, confirm_samples: int = RERANK_SAMPLES,
                  rng: np.random.Generator | int = 0) -> SearchResult:
    """The shortest action sequence that reaches the domain's goal with probability >= threshold.

    A sequence passes on its re-estimate: of the many sequences of a level, some reach the threshold
    on ``samples`` draws by luck, so up to ``confirm`` of those that do are followed again on
    ``confirm_samples`` fresh particles, and the level is accepted only if one still does.

    Args:
        domain: the assembled program and engine (planning.domain.build_domain).
        start: a belief (ParticleSet), or None for the scene's start coordinates.
        depth: the longest sequence considered (the action budget).
        samples: particles per sequence.
        threshold: the probability a sequence must reach (on its re-estimate).
        confirm, confirm_samples: how many candidates of a level are re-estimated, on how many particles.
        max_sequences: the most sequences followed at one level (a random subset beyond it).
        rng: a Generator or a seed.
    Returns:
        The SearchResult; among sequences of the shortest sufficient length, the likeliest (the first
        in enumeration order on ties).
    """
    _check(depth, samples, max_sequences)
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    ps0 = start_particles(domain, start, rng)
    if _goal_holds(domain, ps0, rng):
        return SearchResult((), 1.0, True, 0, True)
    followed, exhaustive, best_p = 0, True, 0.0
    for prefixes, t_reach, exhaustive in _levels(domain, ps0, depth, samples, max_sequences, rng):
        followed += prefixes.shape[0]
        p = (t_reach <= depth).mean(axis=1)
        passing = np.argsort(-p, kind="stable")[:confirm]
        passing = passing[p[passing] >= threshold]
        if passing.size == 0:
            best_p = max(best_p, float(p.max()))
            continue
        sequences = [tuple(int(c) for c in prefixes[i]) for i in passing]
        _rets, reached = _reestimate(domain, ps0, sequences, depth, confirm_samples, rng)
        again = np.array([r.mean() for r in reached])
        i = int(np.argmax(again))
        best_p = max(best_p, float(again[i]))
        if again[i] >= threshold:
            return SearchResult(tuple(domain.actions[c] for c in sequences[i]), float(again[i]), False,
                                followed, exhaustive)
    return SearchResult(None, best_p, False, followed, exhaustive)


def plan_open_loop(domain: Domain, start=None, *, horizon: int = 4, samples: int = DEFAULT_SAMPLES,
                   max_sequences: int = DEFAULT_MAX_SEQUENCES, rerank: int = RERANK_SEQUENCES,
                   rerank_samples: int = RERANK_SAMPLES, miss_penalty: float = MISS_PENALTY,
                   rng: np.random.Generator | int = 0, first_actions=None) -> PlanResult:
    """One planning step by open-loop search: Q(a0) = the return of a0's best continuation.

    Every applicable sequence of up to ``horizon`` actions is followed on ``samples`` particles; its
    return on a particle is -T when the goal first holds after T actions, and -(d + 1) -
    ``miss_penalty`` when it never does. With ``miss_penalty`` 0 these are the d + 1 rewards r_0 ..
    r_d of Algorithm 1's line 4, -E[min(T, d + 1)]: a sequence that reaches the goal with its d-th
    action (-d) beats one that never does, which matters when the budget is d. (planning/planner.py
    sums d rewards and breaks that tie by p_goal instead.) The default penalty puts success before
    speed (MISS_PENALTY). A sequence shorter than d that has not reached the goal misses too. The
    ``rerank`` best sequences are then re-estimated on ``rerank_samples`` fresh particles each;
    Q(a0) is the best re-estimated return among a0's sequences (the search's own estimate for a
    first action none of whose sequences was re-estimated), p_goal that sequence's probability of
    reaching the goal. The best first action is the argmax of Q, then of p_goal; the
    first actions that sweep a neighbour (Domain.sweeping) are reported, as Algorithm 1 does.

    Args:
        domain, start, rng: as for planning.planner.plan.
        horizon: d, the longest sequence.
        samples, max_sequences: as for shortest_plan.
        rerank, rerank_samples: how many sequences are re-estimated, on how many particles.
        miss_penalty: what a miss costs beyond -(d + 1), in actions (0: the paper's return).
        first_actions: consider only these first actions (texts).
    Returns:
        A PlanResult (q, best, p_goal, the re-estimated p_goal of each first action's best sequence in
        p_goal_by_action, q_stderr from the re-estimate) whose ``plan`` is the best sequence.
    """
    _check(horizon, samples, max_sequences)
    t0 = time.perf_counter()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    ps0 = start_particles(domain, start, rng)
    goal_holds = _goal_holds(domain, ps0, rng)
    wanted = None if first_actions is None else {domain.actions.index(a) for a in first_actions
                                                 if a in domain.actions}
    # the best sequences of every level: (return, sequence)
    candidates: list[tuple[float, tuple[int, ...]]] = []
    best_by_first: dict[int, float] = {}
    for prefixes, t_reach, _exhaustive in _levels(domain, ps0, horizon, samples, max_sequences, rng):
        if wanted is not None:
            keep = np.isin(prefixes[:, 0], list(wanted))
            prefixes, t_reach = prefixes[keep], t_reach[keep]
            if prefixes.shape[0] == 0:
                break
        ret = _returns(t_reach, horizon, miss_penalty).mean(axis=1)
        for c in np.unique(prefixes[:, 0]):
            v = float(ret[prefixes[:, 0] == c].max())
            best_by_first[int(c)] = max(v, best_by_first.get(int(c), -np.inf))
        top = np.argsort(-ret, kind="stable")[:rerank]
        candidates.extend((float(ret[i]), tuple(int(c) for c in prefixes[i])) for i in top)
    if not best_by_first:
        return PlanResult({}, None, None, goal_holds=goal_holds, seconds=time.perf_counter() - t0, horizon=horizon)

    candidates.sort(key=lambda c: -c[0])
    chosen = list(dict.fromkeys(seq for _, seq in candidates))[:rerank]
    rets, reached = _reestimate(domain, ps0, chosen, horizon, rerank_samples, rng, miss_penalty)
    q = {domain.actions[c]: v for c, v in best_by_first.items()}
    p_by, se, plan_of = {}, {}, {}
    for seq, r, p in sorted(zip(chosen, rets, reached), key=lambda t: -t[1].mean()):
        name = domain.actions[seq[0]]
        if name not in p_by:  # the first (best) re-estimated sequence of this first action
            q[name], p_by[name] = float(r.mean()), float(p.mean())
            se[name] = float(r.std(ddof=1) / np.sqrt(r.size))
            plan_of[name] = tuple(domain.actions[c] for c in seq)
    order = [domain.actions[c] for c in sorted(best_by_first)]  # the domain's action order
    q = {a: q[a] for a in order}
    sweeps = dict(zip(domain.actions, domain.sweeping(ps0, rng).tolist()))
    best = max((a for a in order if a in p_by), key=lambda a: (q[a], p_by[a]))
    return PlanResult(q, best, p_by[best], p_by, se, goal_holds, time.perf_counter() - t0,
                      episodes=samples, horizon=horizon, plan=plan_of[best],
                      sweeping=tuple(a for a in order if sweeps[a]))


def _returns(t_reach: np.ndarray, horizon: int, miss_penalty: float) -> np.ndarray:
    """Each particle's return: -T where the goal first held after T actions, else the miss's."""
    return np.where(t_reach <= horizon, -t_reach, -(horizon + 1 + miss_penalty)).astype(float)


def _reestimate(domain: Domain, ps0: ParticleSet, sequences: list[tuple[int, ...]], horizon: int,
                samples: int, rng, miss_penalty: float = 0.0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Returns and goal indicators of each sequence on ``samples`` fresh particles, all sequences in
    one particle array. As in the search, a particle on which the sequence's next action is not
    applicable reaches nothing more."""
    eng = domain.engine
    n = len(sequences)
    ps = _draw(ps0, n * samples, rng)
    seq_of = np.repeat(np.arange(n), samples)
    t_reach = np.full(n * samples, horizon + 1)
    stuck = np.zeros(n * samples, bool)
    for level in range(1, max(len(s) for s in sequences) + 1):
        active = np.array([len(s) >= level for s in sequences])[seq_of]
        cols = np.array([s[level - 1] if len(s) >= level else -1 for s in sequences])[seq_of]
        idx = np.flatnonzero(active)
        before = ps.take(idx)
        _names, app = eng.applicable(before, domain.applicable_pattern, rng, actions=domain.action_terms)
        moved, stuck[idx], t_reach[idx] = _follow(domain, before, cols[idx], app[np.arange(idx.size), cols[idx]],
                                                  stuck[idx], t_reach[idx], level, horizon, rng)
        ps = _scatter(ps, idx, moved)
    ret = _returns(t_reach, horizon, miss_penalty)
    return ([ret[seq_of == i] for i in range(n)],
            [(t_reach[seq_of == i] <= horizon) for i in range(n)])


def _scatter(ps: ParticleSet, idx: np.ndarray, moved: ParticleSet) -> ParticleSet:
    """``ps`` with the particles at ``idx`` replaced by ``moved`` (same program, so same layout)."""
    if idx.size == ps.n:
        return moved
    value, defined = ps.value.copy(), ps.defined.copy()
    value[:, idx], defined[:, idx] = moved.value, moved.defined
    return ParticleSet(moved.t, value, defined, ps.log_weights)
