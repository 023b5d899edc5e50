"""Maximum-likelihood fits of the Linear Conditional Gaussian of the paper's Figure 9.

For one configuration of the discrete parents, a continuous child X with continuous parents Y is
    X | Y = y  ~  N(M + W^T y, sigma^2)
(the paper's section 4.2, after Lauritzen). The ML estimates are least squares for (M, W) and the
mean squared residual for sigma^2 (divide by n, not n - p: that is what maximum likelihood gives,
and what BNT, which the paper used, returns).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A perfect fit (noise-free synthetic data, or two identical samples) would give variance 0, which
# no Gaussian clause can carry; 1e-4 cm^2 is a 0.1 mm standard deviation, below anything we measure.
MIN_VARIANCE = 1e-4
# A clause is fitted on at least this many samples per parameter (mean, weights and variance all
# count). The hard floor is 1 per parameter; 2 keeps the variance estimate from collapsing.
SAMPLES_PER_PARAMETER = 2


@dataclass(frozen=True)
class LinearGaussian:
    """N(intercept + weights . y, variance); ``weights`` is empty for a plain Gaussian."""

    intercept: float
    weights: tuple[float, ...]
    variance: float
    n: int  # samples it was fitted on (0 for a generated/mirrored one: see its source)
    # Rows r_i with x^T (X^T X)^-1 x = sum_i (r_i . [1, y])^2 (a Cholesky factor of the fit's
    # (X^T X)^-1): the leverage of parents y, which makes a prediction's parameter uncertainty.
    leverage_rows: tuple[tuple[float, ...], ...] | None = None

    @property
    def n_params(self) -> int:
        return 1 + len(self.weights) + 1

    def mean(self, y: np.ndarray | None = None) -> np.ndarray | float:
        """The mean for continuous parents ``y`` (shape (N, len(weights))), or the intercept."""
        if not self.weights:
            return self.intercept if y is None else np.full(len(y), self.intercept)
        return self.intercept + np.asarray(y, float) @ np.asarray(self.weights)

    def leverage(self, y: np.ndarray) -> np.ndarray:
        """x^T (X^T X)^-1 x for parents ``y`` (N, len(weights)), x = [1, y]."""
        z = np.column_stack([np.ones(len(y)), np.asarray(y, float)])
        return np.sum((z @ np.asarray(self.leverage_rows).T) ** 2, axis=1)


def required_samples(n_params: int) -> int:
    return SAMPLES_PER_PARAMETER * n_params


# The written variance is predictive, not the bare ML one: with 5 samples the ML variance is often
# a tenth of the spread of new data (held-out 95% coverage 37% in our first run). Two standard
# corrections: an inverse-gamma prior on the variance centred on the action's pooled variance,
# worth this many samples, and the parameter-uncertainty factor (1 + p/n) of a prediction.
PRIOR_PSEUDO_SAMPLES = 4


def predictive_variance(fit: LinearGaussian, prior_variance: float | None) -> float:
    """The variance to write for ``fit``: its ML variance shrunk towards ``prior_variance`` (the
    pooled variance of the action; None: no shrinkage), times (1 + p/n) with p mean parameters."""
    n, p = fit.n, 1 + len(fit.weights)
    v = fit.variance
    if prior_variance is not None:
        v = (PRIOR_PSEUDO_SAMPLES * prior_variance + n * v) / (PRIOR_PSEUDO_SAMPLES + n)
    return max(v * (1.0 + p / n), MIN_VARIANCE)


def degrees_of_freedom(fit: LinearGaussian, prior_variance: float | None) -> int:
    """Degrees of freedom of the variance estimate behind ``predictive_variance``: the fit's residual
    ones (n - p mean parameters) plus the prior's pseudo-samples when it was shrunk."""
    k = PRIOR_PSEUDO_SAMPLES if prior_variance is not None else 0
    return max(k + fit.n - (1 + len(fit.weights)), 1)


def interval_variance(fit: LinearGaussian, prior_variance: float | None, leverage: float | None = None) -> float:
    """The variance to write so that the clause's 95% interval is the fit's Student-t predictive one.

    With the variance itself estimated from few samples, a new sample's predictive distribution is
    a Student t with ``degrees_of_freedom`` (normal-inverse-gamma posterior), scale^2 = the unbiased
    posterior variance ((k s0^2 + RSS) / (k + n - p), i.e. ``predictive_variance`` times
    (k + n) / (k + n - p)) times (1 + p/n), p/n the average leverage x^T (X^T X)^-1 x of the fit's
    own points. DC writes Gaussians, so the written variance is that scale^2 times
    (t_0.975 / z_0.975)^2: equal central 95% intervals (with 8 samples and 3 weights, 1.72 x).
    ``leverage``: x^T (X^T X)^-1 x of one point instead of the average p/n (0: the noise alone).
    """
    k = PRIOR_PSEUDO_SAMPLES if prior_variance is not None else 0
    nu = degrees_of_freedom(fit, prior_variance)
    p = 1 + len(fit.weights)
    unbiased = predictive_variance(fit, prior_variance) * (k + fit.n) / nu
    if leverage is not None:
        unbiased *= (1.0 + leverage) / (1.0 + p / fit.n)
    return max(unbiased * t_interval_factor(nu), MIN_VARIANCE)


def t_interval_factor(dof: float) -> float:
    """(t_0.975(dof) / z_0.975)^2: the variance factor that gives a Gaussian the central 95%
    interval of a Student t with ``dof`` degrees of freedom and the same scale."""
    from scipy.stats import norm, t  # only when learning: scipy.stats costs every import ~0.3 s

    return float((t.ppf(0.975, dof) / norm.ppf(0.975)) ** 2)


def fit_gaussian(x: np.ndarray) -> LinearGaussian | None:
    """ML Gaussian of samples ``x``; None when there are too few samples for its 2 parameters."""
    x = np.asarray(x, float)
    if len(x) < required_samples(2):
        return None
    return LinearGaussian(float(x.mean()), (), max(float(x.var()), MIN_VARIANCE), len(x))


def fit_linear_gaussian(x: np.ndarray, y: np.ndarray) -> LinearGaussian | None:
    """ML linear Gaussian of ``x`` (N,) given parents ``y`` (N, k).

    Returns None when there are fewer samples than ``required_samples(k + 2)`` or the parents do not
    vary enough to determine the weights (rank-deficient design), so the caller pools instead.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    k = y.shape[1] if y.ndim == 2 else 1
    if len(x) < required_samples(k + 2):
        return None
    y = y.reshape(len(x), k)
    design = np.column_stack([np.ones(len(x)), y])
    coef, _, rank, sv = np.linalg.lstsq(design, x, rcond=None)
    # Condition check: a near-constant parent makes its weight arbitrary.
    if rank < k + 1 or sv[-1] < 1e-6 * sv[0]:
        return None
    resid = x - design @ coef
    # (X^T X)^-1 = L L^T, so x^T (X^T X)^-1 x = |L^T x|^2: the rows of L^T.
    chol = np.linalg.cholesky(np.linalg.inv(design.T @ design))
    return LinearGaussian(float(coef[0]), tuple(float(c) for c in coef[1:]),
                          max(float(np.mean(resid**2)), MIN_VARIANCE), len(x),
                          tuple(tuple(float(c) for c in row) for row in chol.T))
