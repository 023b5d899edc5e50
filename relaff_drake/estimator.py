"""The affordance state estimator: the DC particle filter of the paper's section 2.2. Knows no Drake.

The belief is a set of particles over the objects' coordinates (``coordX(O):t``, ``coordY(O):t``,
table frame, cm) held in a ``relaff_drake.dc.ParticleSet`` of a ``VectorEngine`` that runs the
affordance program (the state transition plus the learned clauses). One step of the filter:

1. predict: every particle moves by the program's transition model given the executed action
   (``engine.step``), so the particles are samples of P(x_t | z_1:t-1, a_1:t);
2. check the effect (the paper's "motor skills success", section 6.3): is each observed object
   where the model said it could be?  The observation's density under the predictive distribution
   (the particles convolved with the perception noise, at least EFFECT_KERNEL_MIN_CM wide) is
   compared with the densities of samples
   drawn from that same distribution; the fraction of samples that are less likely than the
   observation is a p-value, and the effect counts as predicted when it is >= ``alpha``;
3. weight: Gaussian perception likelihood N(z; x, sigma^2 I) with each ObservedObject's sigma_cm,
   object by object (a factored filter: each object's coordinates are weighted and resampled by
   its own observation). Weighting the joint state by all observations at once left six-object
   beliefs with an effective sample size of a few particles (median 15 of 1000 after an action in
   the physics evaluation, below 2 in one six-object step of ten), and an object's belief sat on the
   one particle that fitted the others best, 0.5-0.7 cm off its sighting with a spread of 0.15 cm:
   two goals believed reached that were not. The objects' correlations that a step creates (a box
   pushed ahead of another) are given up; the sightings pin each object far closer than they.
   An object not seen (missed detection) keeps its prediction. An object whose
   effect the model did not predict is re-initialised around its observation instead (the model's
   particles hold no mass there; weighting by it would collapse the set onto one particle);
4. resample (systematic, per object) and jitter the coordinates by a small kernel (a regularised
   particle filter: without it, objects that did not move keep only a handful of distinct values).

The likelihood is computed here in numpy rather than as DC observation clauses because each
snapshot brings its own sigma per object; the transition is the program's own. All randomness comes
from the generator seeded at construction.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from relaff_drake.dc import ParticleSet, VectorEngine
from relaff_drake.errors import UserError
from relaff_drake.observation import ObservedObject

DEFAULT_PARTICLES = 1000
# An effect is "predicted" when the observation is at least this likely under the predictive
# distribution, as a p-value (1% of the predictive samples are less likely than it).
DEFAULT_ALPHA = 0.01
# Samples drawn from the predictive distribution to compute that p-value (and components kept).
PVALUE_SAMPLES = 256
# The smallest perception sigma the filter accepts (cm): a perfect observation (truth perception)
# would make every weight but one zero.
MIN_SIGMA_CM = 0.2
# The effect check's kernel is at least this wide (cm): then an object the model leaves in place but
# that moved less than ~1.5 cm (the learner's "moved" threshold, 3.03 sigma = the 2-D 1% radius)
# still counts as predicted, as in exploration, however precise the perception.
EFFECT_KERNEL_MIN_CM = 0.5
# The transition model's own error (cm): after an action, each object's coordinates are the
# program's prediction plus N(0, PROCESS_NOISE_CM^2) per axis, the spread the effect check allows.
# The program's bounds (a struck box ends no nearer than touching: max/min in transition.dc) have no
# spread of their own, and without this term a sighting beyond such a bound could not pull the
# belief past it: in the physics evaluation an episode (g4_n3_c00, session 7) stopped on a goal
# that did not hold, an object believed 0.74 cm (3 sigma) off its sighting on 4 effective particles.
PROCESS_NOISE_CM = 0.5
# The loops (diagrams/estimator_system.py, planning/model_world.py) look again, up to this many
# more snapshots, for an object missing from the snapshot after an action (the arm is home, nothing
# moves meanwhile); each object's first sighting goes into the update. Without them the belief keeps
# an unseen object at its prediction: in the fault evaluation (10% missed detections) two of the
# five episodes that ended on a goal that did not hold had an object unseen at the end, its belief
# 6-23 cm off where an unpredicted push had put it.
LOOK_AGAIN_TRIES = 3


@dataclass(frozen=True)
class ObjectEstimate:
    """One object's belief: mean (cm), 2x2 covariance (cm^2) and what was last seen of it."""

    id: str
    mean: tuple[float, float]
    cov: np.ndarray
    seen: bool  # observed in the latest snapshot
    last_observation: ObservedObject | None
    effect_pvalue: float | None = None  # None: no action before this update, or not seen

    def to_dict(self) -> dict:
        return {"id": self.id, "x": round(self.mean[0], 2), "y": round(self.mean[1], 2),
                "std_x": round(float(np.sqrt(self.cov[0, 0])), 3), "std_y": round(float(np.sqrt(self.cov[1, 1])), 3),
                "seen": self.seen,
                "seen_x": round(self.last_observation.x, 2) if self.seen else None,
                "seen_y": round(self.last_observation.y, 2) if self.seen else None,
                "seen_sigma": round(self.last_observation.sigma_cm, 2) if self.seen else None,
                "seen_flags": list(self.last_observation.flags) if self.seen else [],
                # the yaw the executor acts on (planning/planner_system.object_belief): the last
                # sighting's, seen in this snapshot or before; so that a record replays as it stood
                "last_seen_yaw_deg": (None if self.last_observation is None or self.last_observation.yaw_deg is None
                                      else round(self.last_observation.yaw_deg, 2)),
                "effect_pvalue": None if self.effect_pvalue is None else round(self.effect_pvalue, 4)}


@dataclass(frozen=True)
class Belief:
    """What the estimator believes after an update.

    Attributes:
        particles: the resampled ParticleSet (equal weights) of the engine the filter runs on; the
            planner starts its episodes from these.
        objects: {id: ObjectEstimate} in the scene's order.
        step: how many actions have been folded in (0 after the first snapshot).
        action: the action folded in by this update (None for the first snapshot).
        effect_predicted: every seen object's effect had p-value >= alpha (None on the first snapshot).
        ess: the effective sample size of the weights before resampling: the smallest of the
            objects' (each is weighted by its own sighting); the particle count when none was.
        update_id: a counter that grows with every update (systems use it to see a new belief).
        command_id: the executor command whose effect this belief includes (-1: none).
        model_key: names the model the particles belong to (ParticleFilter.model_key).
    """

    particles: ParticleSet
    objects: dict[str, ObjectEstimate]
    step: int
    action: str | None
    effect_predicted: bool | None
    ess: float
    update_id: int = 0
    command_id: int = -1
    notes: tuple[str, ...] = field(default_factory=tuple)
    model_key: tuple = ()

    def mean(self, object_id: str) -> tuple[float, float]:
        return self.objects[object_id].mean

    def to_dict(self) -> dict:
        return {"step": self.step, "action": self.action, "effect_predicted": self.effect_predicted,
                "ess": round(self.ess, 1), "objects": [o.to_dict() for o in self.objects.values()],
                "notes": list(self.notes)}


def unpredicted_note(object_id: str, x: float, y: float, action, pvalue: float) -> str:
    """The belief's note when an observed effect was not one the model predicts (the object's belief
    was reset to its observation at (x, y) cm). ``unpredicted_object`` reads it back."""
    return (f"{object_id}: observed at ({x:.1f}, {y:.1f}), which the model did not predict "
            f"after {action} (p = {pvalue:.3f}); belief reset to the observation")


_UNPREDICTED = re.compile(r"^(\S+): observed at \(.*\), which the model did not predict after ")


def unpredicted_object(note: str) -> str | None:
    """The object an ``unpredicted_note`` is about, or None for any other note (episode records'
    readers: benchmarks/eval_failures.py)."""
    m = _UNPREDICTED.match(note)
    return m.group(1) if m else None


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of a systematic resample of normalised ``weights``: one uniform draw, ``n`` strata
    (default: as many as there are weights)."""
    n = len(weights) if n is None else int(n)
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # guard against round-off leaving the last stratum out
    return np.searchsorted(cumulative, positions, side="right").clip(0, len(weights) - 1)


def predictive_pvalue(samples: np.ndarray, weights: np.ndarray, z: np.ndarray, sigma: float,
                      rng: np.random.Generator, m: int = PVALUE_SAMPLES) -> float:
    """How typical observation ``z`` is of the mixture sum_i w_i N(samples_i, sigma^2 I).

    Args:
        samples: (N, 2) predicted positions; weights: (N,) normalised.
        z: (2,) the observation; sigma: the observation's standard deviation (cm).
        rng: the generator; m: how many samples of the mixture to compare with; the mixture itself
            is represented by at most ``m`` of its components (drawn by weight), which keeps the
            cost at m^2 kernel evaluations.
    Returns:
        The fraction of ``m`` mixture samples whose density is at most the observation's (a p-value:
        small when the observation lies where the model put almost no mass).
    """
    if len(samples) > m:
        samples = samples[systematic_resample(weights, rng, m)]
        weights = np.full(len(samples), 1.0 / len(samples))
    draws = samples[rng.choice(len(samples), size=m, p=weights)] + rng.normal(0.0, sigma, (m, 2))
    log_w = np.log(np.maximum(weights, 1e-300))[None, :]
    s2 = (samples**2).sum(axis=1)[None, :]

    def log_density(points):
        d2 = (points**2).sum(axis=1)[:, None] - 2.0 * points @ samples.T + s2  # (P, K)
        a = -0.5 * d2 / sigma**2 + log_w
        top = a.max(axis=1, keepdims=True)
        return (top + np.log(np.exp(a - top).sum(axis=1, keepdims=True)))[:, 0]

    return float(np.mean(log_density(draws) <= log_density(z[None, :])[0]))


class ParticleFilter:
    """The DC particle filter over the objects' coordinates.

    The filter holds the model (the engine) and its settings; the belief and the random generator
    are passed in and out explicitly, so that a Drake system can keep both in its state:

        b = pf.initialize(snapshot, rng)
        b = pf.update(b, "tap(o1,right,10)", snapshot_after, rng)

    Args:
        engine: a VectorEngine over the affordance program with the scene's object/shape facts and
            state variables coordX(O):t / coordY(O):t for every object; its ``actions`` include the
            actions that will be executed (others are added on first use).
        object_ids: the objects tracked (all must be state variables of the engine).
        n_particles: N.
        alpha: the p-value below which an observed effect counts as not predicted.
        model_key: stamped on every Belief, so that a consumer can find the engine it belongs to.
    """

    def __init__(self, engine: VectorEngine, object_ids, n_particles: int = DEFAULT_PARTICLES,
                 alpha: float = DEFAULT_ALPHA, model_key: tuple = ()):
        if n_particles < 2:
            raise UserError(f"the particle filter needs at least 2 particles, got {n_particles}")
        self.engine = engine
        self.ids = list(object_ids)
        self.n = int(n_particles)
        self.alpha = float(alpha)
        self.model_key = model_key
        # Rows of coordX / coordY per object: the filter reads and writes the engine's particle arrays.
        self._rows = {}
        for oid in self.ids:
            rows = []
            for axis in ("coordX", "coordY"):
                key = ("c", _ground(f"{axis}({oid})"))
                if key not in engine.state_index:
                    raise UserError(f"the affordance program has no state variable {axis}({oid}):t "
                                    f"(its state: {', '.join(engine.state_text())})")
                rows.append(engine.state_index[key])
            self._rows[oid] = tuple(rows)

    # ---- the filter --------------------------------------------------------------------------------
    def initialize(self, observations: list[ObservedObject], rng: np.random.Generator,
                   command_id: int = -1) -> Belief:
        """The first belief: particles spread around the first snapshot with each object's sigma.

        Raises:
            UserError: an object was not seen (the filter has no position to start it from).
        """
        obs = self._by_id(observations)
        unseen = [oid for oid in self.ids if oid not in obs]
        if unseen:
            raise UserError(f"the first perception snapshot did not see {', '.join(unseen)}: the state "
                            "estimator needs a first sighting of every object to start its belief")
        ps = self.engine.prior(self.n, rng)
        value = ps.value.copy()
        for oid, o in obs.items():
            s = _sigma(o)
            rx, ry = self._rows[oid]
            value[rx] = o.x + rng.normal(0.0, s, self.n)
            value[ry] = o.y + rng.normal(0.0, s, self.n)
        ps = ParticleSet(ps.t, value, ps.defined, np.zeros(self.n))
        return self._publish(None, ps, obs, {}, None, None, float(self.n), command_id, ())

    def predict(self, belief: Belief, action: str, rng: np.random.Generator) -> ParticleSet:
        """Particles after ``action`` under the transition model (not yet weighted)."""
        return self.engine.step(belief.particles, str(action), rng)

    def update(self, belief: Belief, action: str | None, observations: list[ObservedObject],
               rng: np.random.Generator, command_id: int = -1) -> Belief:
        """Fold one executed action and the snapshot taken after it into the belief.

        Args:
            belief: the belief before the action.
            action: the action executed since then, e.g. "tap(o1,right,10)"; None when nothing was
                executed (an action the arm could not start): the snapshot alone is folded in.
            observations: the snapshot after it (missing objects: ObservedObject.missing or absent).
            rng: the generator (advanced).
            command_id: the executor command this action was (carried into the Belief).
        Returns:
            The new Belief.
        """
        ps = belief.particles if action is None else self.predict(belief, action, rng)
        obs = self._by_id(observations)
        uniform = np.full(self.n, 1.0 / self.n)
        value, defined = ps.value.copy(), ps.defined.copy()
        ess = float(self.n)
        pvalues, notes = {}, []
        for oid, o in obs.items():
            s = _sigma(o)
            rx, ry = self._rows[oid]
            pred = np.column_stack([value[rx], value[ry]])
            z = np.array([o.x, o.y])
            pvalues[oid] = predictive_pvalue(pred, uniform, z, max(s, EFFECT_KERNEL_MIN_CM), rng)
            if pvalues[oid] < self.alpha:
                # Not an effect the model predicts: follow the perception for this object.
                value[rx] = o.x + rng.normal(0.0, s, self.n)
                value[ry] = o.y + rng.normal(0.0, s, self.n)
                notes.append(unpredicted_note(oid, o.x, o.y, action, pvalues[oid]))
                continue
            # Each predicted particle p spreads by the process noise q (none without an action); the
            # sighting z ~ N(x, s^2). So particle i weighs N(z; p_i, s^2 + q^2), and the object drawn
            # from it lies at p_i + g (z - p_i) with g = q^2 / (s^2 + q^2), sd s q / sqrt(s^2 + q^2)
            # (the Gaussian product: the optimal proposal of the filter for this observation).
            q2 = PROCESS_NOISE_CM**2 if action is not None else 0.0
            var = s**2 + q2
            logw = -0.5 * ((pred - z) ** 2).sum(axis=1) / var
            w = np.exp(logw - logw.max())
            w /= w.sum()
            ess = min(ess, float(1.0 / np.sum(w**2)))
            idx = systematic_resample(w, rng)
            gain, spread = q2 / var, s * np.sqrt(q2 / var)
            for r, zr in ((rx, z[0]), (ry, z[1])):
                drawn = value[r][idx]
                value[r] = drawn + gain * (zr - drawn) + rng.normal(0.0, spread, self.n)
                defined[r] = defined[r][idx]
        ps = ParticleSet(ps.t, value, defined, np.zeros(self.n))
        self._jitter(ps, rng)
        missed = [oid for oid in self.ids if oid not in obs]
        if missed:
            notes.append(f"not seen: {', '.join(missed)} (kept at the prediction)")
        effect_ok = all(p >= self.alpha for p in pvalues.values())
        return self._publish(belief, ps, obs, pvalues, None if action is None else str(action), effect_ok, ess,
                             command_id, tuple(notes))

    # ---- helpers -----------------------------------------------------------------------------------
    def _by_id(self, observations) -> dict[str, ObservedObject]:
        out = {}
        for o in observations:
            if o.id not in self._rows:
                raise UserError(f"perception reported object {o.id!r}, which the estimator does not track "
                                f"(tracked: {', '.join(self.ids)})")
            if o.detected:
                out[o.id] = o
        return out

    def _jitter(self, ps: ParticleSet, rng: np.random.Generator) -> None:
        """Regularisation after resampling: Gaussian kernel of Silverman's width on each coordinate."""
        h = (4.0 / (self.n * 4.0)) ** (1.0 / 6.0)  # d = 2 per object
        for rows in self._rows.values():
            for r in rows:
                std = float(ps.value[r].std())
                if std > 0:
                    ps.value[r] += rng.normal(0.0, h * std, self.n)

    def _publish(self, before, ps, obs, pvalues, action, effect_ok, ess, command_id, notes) -> Belief:
        previous = before.objects if before is not None else {}
        objects = {}
        for oid in self.ids:
            rx, ry = self._rows[oid]
            xy = np.vstack([ps.value[rx], ps.value[ry]])
            last = obs.get(oid) or (previous[oid].last_observation if oid in previous else None)
            objects[oid] = ObjectEstimate(oid, (float(xy[0].mean()), float(xy[1].mean())), np.cov(xy),
                                          oid in obs, last, pvalues.get(oid))
        step = 0 if before is None else before.step + (action is not None)
        update_id = 0 if before is None else before.update_id + 1
        return Belief(ps, objects, step, action, effect_ok, ess, update_id, command_id, notes, self.model_key)


def _ground(text: str):
    from relaff_drake.dc.parser import parse_single

    return parse_single(text, "state variable")


def _sigma(o: ObservedObject) -> float:
    s = float(o.sigma_cm)
    if not np.isfinite(s):
        raise UserError(f"observation of {o.id!r} has no finite sigma_cm; the estimator cannot weight it")
    return max(s, MIN_SIGMA_CM)
