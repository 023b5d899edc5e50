"""The learned model as a readable DC program in the dialect of the DC-language issue.

Per action (kind, parameter, arm): the main object's displX/displY per main shape, then per shape
pair the secondary's displX/displY (Equation 1's form) and its approx_ok region. Every clause has a
comment with its sample count and fit. ``gaussian(Mean, Variance)``: the second argument is the
variance (cm^2), as in DC. The program includes transition.dc (coordinates at t+1, frame rules,
distX/distY), so with a scene's facts added it runs a rollout on its own.
"""

from __future__ import annotations

import math
from pathlib import Path

import models.affordances
from relaff_drake.learning.lcg import PRIOR_PSEUDO_SAMPLES, degrees_of_freedom
from relaff_drake.learning.model import (MIRROR, OWN, PRIOR_CONTACT_VARIANCE, PRIOR_SEC, ActionModel,
                                        AffordanceModel, EffectFit, PairModel)

TRANSITION_DC = Path(models.affordances.__file__).resolve().parent / "transition.dc"


def num(v: float) -> str:
    """A number as DC source: at most 4 decimals, no trailing zeros, never '-0'."""
    s = f"{v:.4f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _param(p: float) -> str:
    # As actions.Action prints it, so action(tap(o1,right,10)) unifies with the clause's term.
    return str(int(p)) if float(p).is_integer() else num(p)


def _linear(c0: float, cx: float, cy: float) -> str:
    out = num(c0)
    for c, var in ((cx, "DX"), (cy, "DY")):
        out += f" - {num(-c)} * {var}" if c < 0 else f" + {num(c)} * {var}"
    return out


def _leverage_variance(fit: EffectFit) -> str:
    """The clause's predictive variance at its (DX, DY): noise x (1 + x^T (X^T X)^-1 x), the
    leverage written as a sum of squares of the fit's leverage rows."""
    squares = " + ".join(f"({_linear(*r)}) ** 2" for r in fit.dist.leverage_rows)
    return f"{num(fit.noise_variance)} * (1 + {squares})"


def _fit_comment(fit: EffectFit, what: str) -> str:
    d = fit.dist
    sd = math.sqrt(d.variance)
    nu = degrees_of_freedom(d, fit.prior_variance)
    if fit.noise_variance is not None:
        written = (f"variance Var: Student-t predictive, {nu} dof, as a Gaussian of equal 95% interval, "
                   f"{num(fit.noise_variance)} x (1 + leverage x^T (X^T X)^-1 x at DX, DY; at the average "
                   f"leverage p/n: {num(fit.variance)}")
    else:
        written = f"written variance {num(fit.variance)} (Student-t predictive, {nu} dof, as a Gaussian of equal 95% interval"
    written += f"; shrunk towards the action's pooled {num(fit.prior_variance)})" if fit.prior_variance is not None else ")"
    if fit.source == PRIOR_SEC:
        return (f"% {what}: {PRIOR_SEC}; variance {num(fit.variance)}: the guess {num(fit.prior_variance)} "
                f"(the main object's plus {num(PRIOR_CONTACT_VARIANCE)}, worth {PRIOR_PSEUDO_SAMPLES} samples) "
                f"checked on the action's {d.n} samples inside this region (posterior {num(d.variance)}), "
                f"Student-t {PRIOR_PSEUDO_SAMPLES + d.n} dof as a Gaussian of equal 95% interval")
    if fit.source == MIRROR:
        return (f"% {what}: {MIRROR} (fitted there on n={d.n}, ML sd {sd:.2f} cm; variance {num(fit.variance)}, "
                "made there as its comment says)")
    pooled = "" if fit.source == OWN else f"; {fit.source} (this configuration alone: n={fit.n_own})"
    return f"% {what}: n={d.n}, {d.n_params} parameters, ML fit, residual sd {sd:.2f} cm{pooled}; {written}"


def _main_clauses(am: ActionModel, act: str) -> list[str]:
    out = []
    for shape, fits in am.main.items():
        for var, fit in zip(("displX", "displY"), fits):
            if fit is None:
                out.append(f"% {var} of a main {shape}: no clause (too few samples even pooled over all main shapes)")
                continue
            out.append(_fit_comment(fit, f"{var} of the main {shape}"))
            out.append(f"{var}(M):t ~ gaussian({num(fit.dist.intercept)}, {num(fit.variance)}) := "
                       f"action({act}), shape(M, {shape}).")
    return out


def _pair_clauses(am: ActionModel, main: str, sec: str, pm: PairModel, act: str) -> list[str]:
    p = _param(am.param)
    ok = f"approx_ok({am.kind}, {p}, {am.arm}, {main}, {sec}, DX, DY)"
    out = []
    for var, fit in (("displX", pm.displX), ("displY", pm.displY)):
        if fit is None:
            out.append(f"% {var} of a secondary {sec} (main {main}): no clause, {pm.note}; it stays put")
            continue
        c0, cx, cy = fit.dist.intercept, *fit.dist.weights
        out.append(_fit_comment(fit, f"{var} of the secondary {sec}, main {main}, inside approx_ok"))
        if fit.noise_variance is None:
            var_arg, var_goal = num(fit.variance), ""
        else:
            var_arg, var_goal = "Var", f"\n    Var is {_leverage_variance(fit)},"
        out.append(
            f"{var}(S):t ~ gaussian(Mu, {var_arg}) := action({act}), shape(M, {main}), "
            f"shape(S, {sec}),\n    S \\= M, distX(M, S):t ~= DX, distY(M, S):t ~= DY, {ok},{var_goal}\n"
            f"    Mu is {_linear(c0, cx, cy)}."
        )
    r = pm.region
    if r.n_rows:
        out.append(f"% approx_ok: {r.source}, learned from n={r.n_rows} rows ({r.n_moved} moved), "
                   f"training accuracy {r.accuracy:.2f}; this pair alone has n={pm.n_own}")
    else:
        out.append(f"% approx_ok: {r.source}; this pair has n={pm.n_own}")
    out.append(f"{ok} := DX > {num(r.dx[0])}, DX < {num(r.dx[1])}, DY > {num(r.dy[0])}, DY < {num(r.dy[1])}.")
    return out


def _action_header(am: ActionModel) -> list[str]:
    p = _param(am.param)
    title = f"{am.kind}({p}), {'two-arm' if am.arm == 'both' else am.arm + ' arm'}"
    out = ["", "% " + "-" * 96, f"% {title}"]
    if am.arm == "left":
        out += [
            "% Generated from the right arm by the mirror through the plane x = 0 (paper, section 4.2):",
            "% x-valued quantities (displX, distX, the x bounds of approx_ok) change sign, y-valued ones",
            "% do not. For the secondary that gives Mu_left = -c0 + cx*DX - cy*DY for displX and",
            "% c0 - cx*DX + cy*DY for displY. (The paper prints -7.05 - 0.57*DX - 0.02*DY for Equation 1's",
            "% mirror, which does not follow from its own rule.)",
        ]
    out.append("% " + "-" * 96)
    return out


def transition_include(out_path: Path) -> list[str]:
    """Include transition.dc when the program sits next to it; otherwise copy it in, so the program
    stays self-contained wherever it is written."""
    if out_path.resolve().parent == TRANSITION_DC.parent:
        return [":- include('transition.dc')."]
    text = TRANSITION_DC.read_text().rstrip("\n")
    return [f"% ---- copied from {TRANSITION_DC.name} (shipped with relaff_drake) ----", text,
            f"% ---- end of {TRANSITION_DC.name} ----"]


def write_program(model: AffordanceModel, out_path: str | Path, command: str, notes=()) -> str:
    """The program text (also written to ``out_path``).

    Args:
        model: the learned model (model.learn).
        out_path: where the program goes; decides whether transition.dc is included or copied.
        command: the command line that produced it, for the header.
        notes: more header lines (e.g. how the data was made).
    Returns:
        The program text.
    """
    out_path = Path(out_path)
    effects = "true (simulator) effects" if model.truth else "perceived effects"
    lines = [
        "% Relational affordance model (Moldovan et al., section 4.2), learned by relaff_drake.",
        f"% Produced by: {command}",
        *(f"% {n}" for n in notes),
        f"% Data: {model.n_rows} rows, {model.n_used} used ({effects}); the secondary counts as moved when",
        f"% its displacement exceeds {num(model.moved_cm)} cm. Table frame, cm. gaussian(Mean, Variance): the",
        "% second argument is the variance (cm^2), as in DC.",
    ]
    lines += [f"% Note: {n}" for n in model.notes]
    lines += [""] + transition_include(out_path)
    for am in model.actions.values():
        act = f"{am.kind}(M, {am.arm}, {_param(am.param)})"
        lines += _action_header(am)
        lines += _main_clauses(am, act)
        for (main, sec), pm in am.pairs.items():
            lines.append("")
            lines += _pair_clauses(am, main, sec, pm, act)
    text = "\n".join(lines) + "\n"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(text)
    return text
