"""Held-out validation of an affordance program against exploration rows.

Predictions come from the DC program itself, as the planner will use it: for each held-out row a
two-object scene (the main object where it was, the secondary at the perceived distance from it) is
added to the program, the action is applied by one DDC step, and the displacements are read off the
coordinates at t+1. So what is validated includes the transition and frame rules, not just the fits.

Metrics per action (kind, parameter, arm) and over all rows:
    main      RMSE (cm, both axes pooled), mean log-likelihood per axis (nats, Gaussian with the
              predictive mean and variance), coverage of the central 95% predictive interval
    secondary RMSE over all rows (a secondary predicted to stay is predicted at 0); on the rows where
              the program predicts it moves: RMSE, mean log-likelihood, 95% coverage
    region    accuracy of "the secondary moves" (predicted in at least half the samples; observed
              above the moved threshold), and the share of rows where it is observed to move
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from relaff_drake.errors import UserError
from relaff_drake.learning.model import failed_execution
from relaff_drake.learning.schema import ExplorationRow
from relaff_drake.scene import Scene, SceneObject

# A predictive variance below this (cm^2) is a point prediction: the log-likelihood uses this floor
# (a 1 mm standard deviation), which perception noise exceeds anyway.
MIN_PREDICTIVE_VARIANCE = 0.01
EFFECTS = ("displX_main", "displY_main", "displX_sec", "displY_sec")


@dataclass
class Predictions:
    rows: list[ExplorationRow]
    samples: dict[str, np.ndarray]  # effect name -> (n_rows, n_samples) predicted displacements
    observed: dict[str, np.ndarray]  # effect name -> (n_rows,)
    undefined_actions: list[str] = field(default_factory=list)  # no clause of the program applies


def row_scene(row: ExplorationRow) -> Scene:
    """The two objects as the robot saw them: o1 at its true place, o2 at the perceived distance."""
    mx, my = float(row.main_x), float(row.main_y)
    main = SceneObject(row.main_id, row.main_model, mx, my)
    sec = SceneObject(row.sec_id, row.sec_model, mx + float(row.distX), my + float(row.distY))
    return Scene((main, sec), source=f"episode {row.episode}")


def make_engine(program, engine: str, action: str):
    """A DC engine on ``program`` able to step ``action``: "vectorized", "reference", or "auto"
    (vectorized, or the reference sampler with a warning for a program it cannot vectorise)."""
    import sys

    from relaff_drake.dc import ReferenceEngine, VectorEngine, VectorizeError

    if engine == "reference":
        return ReferenceEngine(program)
    try:
        return VectorEngine(program, actions=[action])
    except VectorizeError as e:
        if engine == "vectorized":
            raise
        print(f"warning: {e}; using the reference engine", file=sys.stderr)
        return ReferenceEngine(program)


def predict(model_path: str | Path, rows: list[ExplorationRow], n_samples: int, seed: int,
            truth: bool = False, engine: str = "auto", keep_failed: bool = False) -> Predictions:
    """Predictive samples of the four displacements for every usable row.

    Args:
        model_path: the DC program.
        rows: held-out rows; those not executed or not fully perceived are left out.
        n_samples: samples per row.
        seed: for the engine's generator.
        truth: compare with the true (not perceived) effects.
        engine: see make_engine.
        keep_failed: also rows whose stroke never happened (model.failed_execution).
    """
    from relaff_drake.dc.parser import parse_single
    from relaff_drake.dc.program import Program

    base = Program.from_file(model_path)
    if not any(c.key in (("coordX", 1), ("coordY", 1)) and c.time == "t+1" for c in base.clauses):
        # without them no action moves anything: every prediction would be undefined
        raise UserError(f"{model_path}: defines no coordX(O):t+1 or coordY(O):t+1 clause, so it cannot say "
                        "where an action leaves the objects; an affordance program includes "
                        "models/affordances/transition.dc for that, as models/affordances/default.dc does")
    rng = np.random.default_rng(seed)
    used = [r for r in rows if r.observed(truth) is not None and r.observed(False) is not None
            and (keep_failed or not failed_execution(r))]
    samples = {e: np.zeros((len(used), n_samples)) for e in EFFECTS}
    observed = {e: np.zeros(len(used)) for e in EFFECTS}
    per_action: dict = {}
    undefined = []
    for i, row in enumerate(used):
        key = (row.action, row.arm, row.param)
        if key not in per_action:
            per_action[key] = _for_action(base, *key)
            if not any(_is_effect(c) and not _other_action(c, *key) for c in base.clauses):
                undefined.append(f"{row.action}({_p(row.param)}, {row.arm})")
        program = per_action[key].copy()
        scene = row_scene(row)
        program.add_scene(scene)
        action = f"{row.action}({row.main_id},{row.arm},{_p(row.param)})"
        eng = make_engine(program, engine, action)
        parts = eng.step(eng.prior(n_samples, rng), action, rng)
        obs = row.observed(truth)
        for who, o in (("main", scene.objects[0]), ("sec", scene.objects[1])):
            for axis, start in (("X", o.x), ("Y", o.y)):
                vals, defined, _ = eng.value(parts, parse_single(f"coord{axis}({o.id}):t", "term"), rng)
                if not defined.all():
                    raise UserError(f"{model_path}: coord{axis}({o.id}):t+1 is undefined after {action} "
                                    f"(held-out episode {row.episode}) in {int((~defined).sum())} of "
                                    f"{defined.size} samples: its coordX/coordY:t+1 clauses do not cover "
                                    "this action")
                samples[f"displ{axis}_{who}"][i] = vals - start
                observed[f"displ{axis}_{who}"][i] = obs[f"displ{axis}_{who}"]
    return Predictions(used, samples, observed, undefined)


def _is_effect(clause) -> bool:
    """An affordance clause: a displacement under an action. transition.dc's contact and sweep
    clauses apply to any tap or push, so they do not make a program model an action."""
    from relaff_drake.dc.terms import Struct

    return clause.key in (("displX", 1), ("displY", 1)) and any(
        isinstance(lit, Struct) and lit.functor == "action" for lit in clause.body)


def _other_action(clause, kind: str, arm: str, param: float) -> bool:
    """The clause's body requires ``action(...)`` of another kind, arm or parameter."""
    from relaff_drake.dc.terms import Atom, Num, Struct

    for lit in clause.body:
        if isinstance(lit, Struct) and lit.functor == "action" and len(lit.args) == 1:
            a = lit.args[0]
            if not isinstance(a, Struct):
                continue
            if a.functor != kind or len(a.args) != 3:
                return True
            if isinstance(a.args[1], Atom) and a.args[1].name != arm:
                return True
            if isinstance(a.args[2], Num) and float(a.args[2].value) != float(param):
                return True
    return False


def _for_action(program, kind: str, arm: str, param: float):
    """The program without the clauses whose bodies cannot hold under this action (exact: the only
    action fact is this one), so an engine proves a tenth of the bodies."""
    out = program.copy()
    kept = [c for c in out.clauses if not _other_action(c, kind, arm, param)]
    # Keep one (never applicable) clause of each predicate that would vanish, so the program's checks
    # still see it defined (the frame rules refer to displX/displY whatever the action).
    keys = {c.key for c in kept}
    for c in out.clauses:
        if c.key not in keys:
            kept.append(c)
            keys.add(c.key)
    out.clauses = kept
    return out


def _p(param: float) -> str:
    return str(int(param)) if float(param).is_integer() else repr(param)


def _gauss_stats(samples: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: squared error of the predictive mean, log-likelihood, inside the 95% interval."""
    mean = samples.mean(axis=1)
    var = np.maximum(samples.var(axis=1), MIN_PREDICTIVE_VARIANCE)
    ll = -0.5 * (np.log(2 * np.pi * var) + (observed - mean) ** 2 / var)
    lo, hi = np.quantile(samples, [0.025, 0.975], axis=1)
    # A point prediction has a zero-width interval: widen it by the floor's 95% half-width.
    half = 1.96 * np.sqrt(MIN_PREDICTIVE_VARIANCE)
    inside = (observed >= np.minimum(lo, mean - half)) & (observed <= np.maximum(hi, mean + half))
    return (observed - mean) ** 2, ll, inside


def metrics(pred: Predictions, moved_cm: float, rows_mask: np.ndarray | None = None) -> dict:
    """The metrics of the module docstring over the rows in ``rows_mask`` (default all)."""
    n = len(pred.rows)
    m = np.ones(n, bool) if rows_mask is None else rows_mask
    s, o = pred.samples, pred.observed
    out: dict = {"n": int(m.sum())}
    if not m.any():
        return out
    se_x, ll_x, in_x = _gauss_stats(s["displX_main"][m], o["displX_main"][m])
    se_y, ll_y, in_y = _gauss_stats(s["displY_main"][m], o["displY_main"][m])
    out["main_rmse"] = float(np.sqrt(np.mean(np.concatenate([se_x, se_y]))))
    out["main_rmse_x"], out["main_rmse_y"] = float(np.sqrt(se_x.mean())), float(np.sqrt(se_y.mean()))
    out["main_loglik"] = float(np.mean(np.concatenate([ll_x, ll_y])))
    out["main_coverage95"] = float(np.mean(np.concatenate([in_x, in_y])))
    sx, sy = s["displX_sec"][m], s["displY_sec"][m]
    ox, oy = o["displX_sec"][m], o["displY_sec"][m]
    pred_moves = np.mean(np.hypot(sx, sy) > 1e-9, axis=1) >= 0.5
    obs_moves = np.hypot(ox, oy) > moved_cm
    err = np.concatenate([ox - sx.mean(axis=1), oy - sy.mean(axis=1)])
    out["sec_rmse"] = float(np.sqrt(np.mean(err**2)))
    out["region_accuracy"] = float(np.mean(pred_moves == obs_moves))
    out["sec_moved_share"] = float(np.mean(obs_moves))
    out["sec_n_predicted_moving"] = int(pred_moves.sum())
    if pred_moves.any():
        k = pred_moves
        se_x, ll_x, in_x = _gauss_stats(sx[k], ox[k])
        se_y, ll_y, in_y = _gauss_stats(sy[k], oy[k])
        out["sec_moving_rmse"] = float(np.sqrt(np.mean(np.concatenate([se_x, se_y]))))
        out["sec_moving_loglik"] = float(np.mean(np.concatenate([ll_x, ll_y])))
        out["sec_moving_coverage95"] = float(np.mean(np.concatenate([in_x, in_y])))
    return out


def by_action(pred: Predictions, moved_cm: float) -> dict[str, dict]:
    """Metrics per action term (e.g. "tap(10, right)") and "all"."""
    keys = [f"{r.action}({_p(r.param)}, {r.arm})" for r in pred.rows]
    out = {k: metrics(pred, moved_cm, np.array([x == k for x in keys])) for k in sorted(set(keys))}
    out["all"] = metrics(pred, moved_cm)
    return out


def plot(pred: Predictions, out_dir: str | Path) -> list[Path]:
    """Predicted (mean and 95% interval) against simulated displacements, one PNG per action."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = [f"{r.action}_{_p(r.param)}_{r.arm}" for r in pred.rows]
    paths = []
    for key in sorted(set(keys)):
        m = np.array([k == key for k in keys])
        fig, axes = plt.subplots(2, 2, figsize=(8, 7.5))
        for ax, e in zip(axes.ravel(), EFFECTS):
            s, o = pred.samples[e][m], pred.observed[e][m]
            mean = s.mean(axis=1)
            lo, hi = np.quantile(s, [0.025, 0.975], axis=1)
            # The interval as its own line, not error bars about the mean: a two-region prediction
            # (the secondary moved or not) can have its mean outside its own 95% interval.
            ax.vlines(o, lo, hi, lw=0.8, alpha=0.7)
            ax.plot(o, mean, "o", ms=3, alpha=0.7)
            lim = [min(o.min(), lo.min()) - 1, max(o.max(), hi.max()) + 1]
            ax.plot(lim, lim, "k--", lw=0.8)
            ax.set_title(e)
            ax.set_xlabel("simulated (cm)")
            ax.set_ylabel("predicted (cm)")
        fig.suptitle(f"{key.replace('_', ' ')}: {int(m.sum())} held-out actions")
        fig.tight_layout()
        path = out_dir / f"validate_{key}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
