"""Learning the two-arm relational affordance model from exploration rows (the paper's section 4.2).

For each right-arm or two-arm action (kind, parameter, arm) found in the data:

- the main object's displX/displY: a Gaussian per main shape (Figure 9: they depend on the action
  and the main shape only), fitted on every executed row of that action and main shape;
- per shape pair (main, secondary): the interaction region approx_ok (region.py), and the
  secondary's displX/displY, each a Gaussian with mean linear in distX and distY (Equation 1),
  fitted on the rows inside the region.

Pooling, when a configuration has too few samples for a clause (lcg.required_samples): the main
object's Gaussian falls back from its main shape to all main shapes of the action; the region and
the secondary's fits fall back from the shape pair to all pairs with that main shape, then to all
pairs of the action, in the geometry-normalised coordinates of geometry.py (so pairs of different
sizes share what does not depend on size). The last resorts are priors from the contact geometry:
the region spans from touching to the main object's travel across the faces' overlap, and a
secondary in it is carried to the end of that travel. Every clause's comment says which.

The left arm is generated from the right arm by the mirror through the plane x = 0
(``mirror_left``), never fitted.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from relaff_drake.catalogue import SHAPES
from relaff_drake.learning import region as rg
from relaff_drake.learning.geometry import frame_for
from relaff_drake.learning.lcg import (MIN_VARIANCE, PRIOR_PSEUDO_SAMPLES, LinearGaussian, fit_gaussian,
                                      fit_linear_gaussian, interval_variance, t_interval_factor)
from relaff_drake.learning.schema import ExplorationRow

# The secondary "moved" (the label the region is learned from) when its displacement exceeds this.
DEFAULT_MOVED_CM = 1.5

OWN = "own data"
POOL_SEC = "pooled over secondary shapes"
POOL_ALL = "pooled over all shape pairs of the action"
POOL_MAIN_ALL = "pooled over all main shapes of the action"
PRIOR = "prior: contact geometry (too few samples to learn)"
PRIOR_SEC = "prior: carried to the end of the main object's travel (too few interacting samples)"
# The prior clause's guessed variance (its inverse-gamma prior, checked on data in _prior_secondary):
# the main object's along the stroke plus this much for the contact.
PRIOR_CONTACT_VARIANCE = 1.0
MIRROR = "mirror of the right arm"

ActionKey = tuple[str, float, str]  # (kind, param, arm)


@dataclass(frozen=True)
class EffectFit:
    """One fitted clause: its ML distribution (weights on (distX, distY) for the secondary), the
    predictive variance written into the clause (lcg.interval_variance), and its origin."""

    dist: LinearGaussian
    n_own: int  # samples of this exact configuration (for the secondary: inside its region)
    source: str  # OWN, POOL_*, or MIRROR
    variance: float = float("nan")  # written into the clause
    prior_variance: float | None = None  # the action's pooled ML variance it was shrunk towards
    # A linear clause's variance at zero leverage: the written one is this x (1 + leverage at the
    # clause's (distX, distY)); ``variance`` is then its value at the average leverage p/n.
    noise_variance: float | None = None


@dataclass(frozen=True)
class RegionFit:
    """approx_ok as raw bounds on distX/distY (cm) and where it came from."""

    dx: tuple[float, float]
    dy: tuple[float, float]
    source: str
    n_rows: int  # rows it was learned from (0 for the prior)
    n_moved: int
    accuracy: float  # on those rows (nan for the prior)

    def contains(self, dx, dy) -> np.ndarray:
        dx, dy = np.asarray(dx, float), np.asarray(dy, float)
        return (dx > self.dx[0]) & (dx < self.dx[1]) & (dy > self.dy[0]) & (dy < self.dy[1])


@dataclass
class PairModel:
    region: RegionFit
    displX: EffectFit | None
    displY: EffectFit | None
    n_own: int  # executed rows of this pair and action
    note: str = ""  # why a clause is missing


@dataclass
class ActionModel:
    kind: str
    param: float
    arm: str
    main: dict[str, tuple[EffectFit | None, EffectFit | None]] = field(default_factory=dict)
    pairs: dict[tuple[str, str], PairModel] = field(default_factory=dict)

    @property
    def key(self) -> ActionKey:
        return (self.kind, self.param, self.arm)


@dataclass
class AffordanceModel:
    actions: dict[ActionKey, ActionModel]
    n_rows: int  # rows in the file
    n_used: int  # executed rows with every value needed
    truth: bool  # fitted on true (not perceived) effects
    moved_cm: float
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class _Sample:
    """One usable row, in the arrays the fits need."""

    main_shape: str
    sec_shape: str
    dx: float
    dy: float
    main: tuple[float, float]  # displX, displY of the main object
    sec: tuple[float, float]
    moved: bool


def failed_execution(row: ExplorationRow) -> bool:
    """The force trigger stopped the hand on its approach: the stroke never happened, so the row
    says nothing about the action's effect (a motor failure; see docs/learning.md)."""
    return "force stop on approach" in row.exec_note


def not_used_note(n: int) -> str:
    """The note on rows without an effect to fit or compare with (ExplorationRow.observed is None),
    as learn and validate report them."""
    return f"{n} row(s) not used: action not in the action space, or an object not perceived"


def _samples(rows: list[ExplorationRow], truth: bool, moved_cm: float) -> dict[ActionKey, list[_Sample]]:
    out: dict[ActionKey, list[_Sample]] = {}
    for r in rows:
        obs = r.observed(truth)
        if obs is None:
            continue
        moved = bool(np.hypot(obs["displX_sec"], obs["displY_sec"]) > moved_cm)
        out.setdefault((r.action, r.param, r.arm), []).append(_Sample(
            r.main_shape, r.sec_shape, obs["distX"], obs["distY"],
            (obs["displX_main"], obs["displY_main"]), (obs["displX_sec"], obs["displY_sec"]), moved))
    return out


def _uv(kind: str, samples: list[_Sample]) -> tuple[np.ndarray, np.ndarray]:
    """Normalised coordinates of each sample, each in its own pair's frame."""
    u = np.empty(len(samples))
    v = np.empty(len(samples))
    for i, s in enumerate(samples):
        u[i], v[i] = frame_for(kind, s.main_shape, s.sec_shape).to_uv(s.dx, s.dy)
    return u, v


def _learn_region(kind: str, travel: float, main: str, sec: str, levels) -> RegionFit:
    """approx_ok for one pair; ``travel``: how far the main object moves along the stroke (its
    fitted mean, else the action distance), the prior's extent along the stroke."""
    frame = frame_for(kind, main, sec)
    (ou, su), (ov, sv) = frame.axis_maps()
    box, source, used = None, PRIOR, []
    for source, pool in levels:
        u, v = _uv(kind, pool)
        moved = np.array([s.moved for s in pool], bool)
        box = rg.learn_box(u, v, moved, rg.prior_box(travel))
        if box is not None:
            used = pool
            break
    if box is None:
        box, source = rg.prior_box(travel), PRIOR
    u_raw = sorted((ou + su * box.u_lo, ou + su * box.u_hi))
    v_raw = sorted((ov + sv * box.v_lo, ov + sv * box.v_hi))
    dx, dy = (u_raw, v_raw) if kind == "tap" else (v_raw, u_raw)
    if used:
        u, v = _uv(kind, used)
        acc = rg.accuracy(box, u, v, np.array([s.moved for s in used]))
        return RegionFit(tuple(dx), tuple(dy), source, len(used), sum(s.moved for s in used), acc)
    return RegionFit(tuple(dx), tuple(dy), PRIOR, 0, 0, float("nan"))


def _prior_secondary(kind: str, main: str, sec: str, axis: int, main_fit: EffectFit | None,
                     region: RegionFit, pool: list[_Sample]) -> EffectFit | None:
    """No data to fit: a secondary in the way is carried to the end of the main object's travel.
    Along the stroke its mean is the main's displacement minus the gap between the faces (u), which
    is linear in (distX, distY) for the pair; across the stroke 0.

    Variance: the geometric guess (the main's along the stroke plus PRIOR_CONTACT_VARIANCE) as an
    inverse-gamma prior worth lcg.PRIOR_PSEUDO_SAMPLES, updated by the prior mean's squared errors
    on the action's samples (``pool``, all pairs) that fall inside this pair's region: too few to
    fit 3 weights, enough to check a guess (nothing is fitted, so each is a degree of freedom).
    Written as the Gaussian of the Student-t's 95% interval, like every fitted clause."""
    along = 0 if kind == "tap" else 1
    if main_fit is None:
        return None
    frame = frame_for(kind, main, sec)
    travel = main_fit.dist.intercept
    if axis == along:
        c0, cx, cy = frame.linear_to_raw(travel, -1.0, 0.0)
    else:
        c0, cx, cy = 0.0, 0.0, 0.0
    guess = main_fit.variance + PRIOR_CONTACT_VARIANCE
    u_b, v_b = frame.to_uv(np.array(region.dx), np.array(region.dy))
    box = rg.Box(min(u_b), max(u_b), min(v_b), max(v_b))
    u, v = _uv(kind, pool)
    inside = box.contains(u, v)
    x = np.array([s_.sec[axis] for s_ in pool])[inside]
    err = x - (travel - u[inside] if axis == along else 0.0)
    k, m = PRIOR_PSEUDO_SAMPLES, len(err)
    posterior = (k * guess + float(np.sum(err**2))) / (k + m)
    var = max(posterior * t_interval_factor(k + m), MIN_VARIANCE)
    return EffectFit(LinearGaussian(c0, (cx, cy), posterior, m), m, PRIOR_SEC, var, guess)


def _fit_secondary(kind: str, main: str, sec: str, region: RegionFit, levels, axis: int) -> EffectFit | None:
    """The secondary's displacement (axis 0: X, 1: Y), linear in (u, v), on the pool's rows that lie
    inside this pair's region (measured in each row's own normalised frame)."""
    frame = frame_for(kind, main, sec)
    # The region's box in normalised coordinates of this pair.
    u_b, v_b = frame.to_uv(np.array(region.dx), np.array(region.dy))
    box = rg.Box(min(u_b), max(u_b), min(v_b), max(v_b))
    own_u, own_v = _uv(kind, levels[0][1])
    n_own = int(box.contains(own_u, own_v).sum())  # this pair's own samples inside its region
    fits = []
    for source, pool in levels:
        u, v = _uv(kind, pool)
        inside = box.contains(u, v)
        x = np.array([s.sec[axis] for s in pool])[inside]
        fits.append((source, fit_linear_gaussian(x, np.column_stack([u[inside], v[inside]]))))
    prior = fits[-1][1].variance if fits[-1][1] is not None else None  # pooled over all pairs
    for source, fit in fits:
        if fit is None:
            continue
        c0, cx, cy = frame.linear_to_raw(fit.intercept, fit.weights[0], fit.weights[1])
        # [1, u, v] = A [1, distX, distY]; the leverage rows carry over as R A.
        to_uv = np.array([(1.0, 0.0, 0.0), frame.linear_to_raw(0.0, 1.0, 0.0), frame.linear_to_raw(0.0, 0.0, 1.0)])
        rows = tuple(tuple(float(c) for c in r) for r in np.asarray(fit.leverage_rows) @ to_uv)
        raw = LinearGaussian(c0, (cx, cy), fit.variance, fit.n, rows)
        # The pool over all pairs is the prior's own data: shrinking it towards itself would count
        # its samples twice (and their degrees of freedom).
        own_prior = None if source == POOL_ALL else prior
        return EffectFit(raw, n_own, source, interval_variance(raw, own_prior), own_prior,
                         interval_variance(raw, own_prior, leverage=0.0))
    return None


def learn(rows: list[ExplorationRow], truth: bool = False, moved_cm: float = DEFAULT_MOVED_CM,
          keep_failed: bool = False) -> AffordanceModel:
    """Fit the right-arm and two-arm model from exploration rows, then mirror the left arm.

    Args:
        rows: exploration rows (schema.read_exploration_csv).
        truth: fit the true effects instead of the perceived ones.
        moved_cm: the secondary counts as moved (inside the region) above this displacement.
        keep_failed: also fit rows whose stroke never happened (failed_execution).
    Returns:
        The model, with ``notes`` on skipped rows and clauses that could not be fitted.
    """
    notes: list[str] = []
    left = [r for r in rows if r.arm == "left"]
    if left:
        notes.append(f"{len(left)} left-arm row(s) ignored: the left arm is the mirror of the right, not fitted")
    rows = [r for r in rows if r.arm != "left"]
    failed = [r for r in rows if failed_execution(r)]
    if failed and not keep_failed:
        notes.append(f"{len(failed)} row(s) with a force stop on the approach left out (the stroke never "
                     "happened: a motor failure, not an effect of the action)")
        rows = [r for r in rows if not failed_execution(r)]
        n_left_out = len(failed)
    else:
        n_left_out = 0
    by_action = _samples(rows, truth, moved_cm)
    n_used = sum(len(v) for v in by_action.values())
    skipped = len(rows) - n_used
    if skipped:
        notes.append(not_used_note(skipped))
    actions: dict[ActionKey, ActionModel] = {}
    for (kind, param, arm), samples in sorted(by_action.items()):
        am = ActionModel(kind, param, arm)
        for m in SHAPES:
            own = [s for s in samples if s.main_shape == m]
            fits = []
            for axis in (0, 1):
                fit = None
                pooled = fit_gaussian([s.main[axis] for s in samples])
                prior = pooled.variance if pooled is not None else None
                for source, g in ((OWN, fit_gaussian([s.main[axis] for s in own])), (POOL_MAIN_ALL, pooled)):
                    if g is not None:
                        own_prior = None if source == POOL_MAIN_ALL else prior  # not its own data twice
                        fit = EffectFit(g, len(own), source, interval_variance(g, own_prior), own_prior)
                        break
                fits.append(fit)
            am.main[m] = (fits[0], fits[1])
        for m in SHAPES:
            along_fit = am.main[m][0 if kind == "tap" else 1]
            travel = along_fit.dist.intercept if along_fit is not None and along_fit.dist.intercept > 0 else param
            for s_ in SHAPES:
                own = [s for s in samples if s.main_shape == m and s.sec_shape == s_]
                levels = [(OWN, own), (POOL_SEC, [s for s in samples if s.main_shape == m]), (POOL_ALL, samples)]
                reg = _learn_region(kind, travel, m, s_, levels)
                fx = (_fit_secondary(kind, m, s_, reg, levels, 0)
                      or _prior_secondary(kind, m, s_, 0, along_fit, reg, samples))
                fy = (_fit_secondary(kind, m, s_, reg, levels, 1)
                      or _prior_secondary(kind, m, s_, 1, along_fit, reg, samples))
                note = ""
                if fx is None or fy is None:
                    note = "too few samples inside the region even when pooled over all shape pairs"
                am.pairs[(m, s_)] = PairModel(reg, fx, fy, len(own), note)
        actions[am.key] = am
    model = AffordanceModel(actions, len(rows) + len(left) + n_left_out, n_used, truth, moved_cm, notes)
    return mirror_left(model)


def _mirror_effect(fit: EffectFit | None, axis: int) -> EffectFit | None:
    """x-valued quantities change sign through the plane x = 0, y-valued ones do not.

    Main (no weights): displX -> -displX. Secondary displX = c0 + cx*DX + cy*DY becomes
    -c0 + cx*DX - cy*DY (negate the output and DX); displY becomes c0 - cx*DX + cy*DY (negate DX).
    """
    if fit is None:
        return None
    d = fit.dist
    if not d.weights:
        mean = -d.intercept if axis == 0 else d.intercept
        return replace(fit, dist=replace(d, intercept=mean), source=MIRROR)
    c0, cx, cy = d.intercept, *d.weights
    new = (-c0, cx, -cy) if axis == 0 else (c0, -cx, cy)
    # The leverage depends on the parents only: DX changes sign.
    rows = None if d.leverage_rows is None else tuple((a, -b, c) for a, b, c in d.leverage_rows)
    return replace(fit, dist=LinearGaussian(new[0], (new[1], new[2]), d.variance, d.n, rows), source=MIRROR)


def mirror_action(am: ActionModel) -> ActionModel:
    """The left-arm ActionModel generated from a right-arm one."""
    assert am.arm == "right", am.arm
    out = ActionModel(am.kind, am.param, "left")
    for shape, (fx, fy) in am.main.items():
        out.main[shape] = (_mirror_effect(fx, 0), _mirror_effect(fy, 1))
    for pair, pm in am.pairs.items():
        r = pm.region
        reg = replace(r, dx=(-r.dx[1], -r.dx[0]), source=f"{MIRROR} ({r.source})")
        out.pairs[pair] = PairModel(reg, _mirror_effect(pm.displX, 0), _mirror_effect(pm.displY, 1),
                                    pm.n_own, pm.note)
    return out


def mirror_left(model: AffordanceModel) -> AffordanceModel:
    """Add the left arm's mirror of every right-arm action (the two-arm push is its own mirror)."""
    actions = dict(model.actions)
    for (kind, param, arm), am in model.actions.items():
        if arm == "right":
            actions[(kind, param, "left")] = mirror_action(am)
    arm_order = {"right": 0, "both": 1, "left": 2}
    order = sorted(actions, key=lambda k: (arm_order[k[2]], k[0], k[1]))
    return replace(model, actions={k: actions[k] for k in order})
