"""Fitting Bezier virtual constraints to measured joint angles (paper Eq. 9; model.md §3).

Eq. 9 with a scaling of ``gamma`` that does not depend on the sampling rate:

    J(alpha) = mean_i (h(s_i) - y_i)^2  +  gamma * integral_0^1 (d^2 h / ds^2)^2 ds

- ``mean_i`` is the trapezoid-weighted mean over the samples of the phase (weights in the
  sample's time, normalized to sum 1), so ``J`` is a mean squared error in rad^2 whatever
  the frame rate;
- the acceleration term is the mean square of the second derivative with respect to the
  normalized phase ``s`` in [0, 1], evaluated exactly by Gauss-Legendre quadrature (the
  integrand is a polynomial of degree ``2 (M - 2)``).

With the end points fixed (``alpha_0 = y(s_first)``, ``alpha_M = y(s_last)``) the problem is
one linear least-squares solve per joint (model.md §3):

    (B0f^T W B0f + gamma B2f^T V B2f) alpha_f = B0f^T W (y - B0x alpha_x) - gamma B2f^T V B2x alpha_x

``gamma`` is dimensionless (the second derivative w.r.t. ``s`` has the unit of ``y``).
A fit that interpolates (``gamma ~ 1e-6``) bends the curve ends; on real walks
``gamma`` in 1e-5 to 1e-4 keeps feedforward accelerations physical.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slippipe.control.bezier import bernstein, bernstein_derivative
from slippipe.errors import ParameterError

__all__ = ["Eq9Fit", "fit_eq9", "eq9_cost", "trapezoid_weights", "GAMMA_GRID", "DEFAULT_GAMMA"]

#: Log grid of ``--gamma auto`` (smallest first).
GAMMA_GRID = (1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3)
#: Default acceleration weight (see docs/validate.md for the measurement behind it).
DEFAULT_GAMMA = 3e-5


def trapezoid_weights(t) -> np.ndarray:
    """Trapezoid quadrature weights over sample times, normalized to sum 1.

    Parameters
    ----------
    t : array_like, shape (n,)
        Increasing sample times (any unit); ``n >= 2``.

    Returns
    -------
    numpy.ndarray, shape (n,)
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ParameterError(f"trapezoid_weights: need at least 2 sample times, got shape {t.shape}")
    dt = np.diff(t)
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        raise ParameterError("trapezoid_weights: sample times must be finite and strictly increasing")
    w = np.zeros_like(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w / w.sum()


def _gauss_legendre_01(n: int):
    x, w = np.polynomial.legendre.leggauss(max(int(n), 1))
    return (x + 1) / 2, w / 2


@dataclass(frozen=True)
class Eq9Fit:
    """Result of an Eq. 9 fit.

    Attributes
    ----------
    alpha : numpy.ndarray, shape (k, order + 1)
        Bezier coefficients, one row per fitted signal (unit of ``y``).
    gamma : float
        Acceleration weight used (dimensionless).
    rmse : numpy.ndarray, shape (k,)
        Weighted RMS fit error per signal (unit of ``y``).
    accel_rms : numpy.ndarray, shape (k,)
        ``sqrt(integral_0^1 h''(s)^2 ds)`` per signal (unit of ``y``).
    cost : numpy.ndarray, shape (k,)
        Eq. 9 objective per signal at the solution.
    residuals : numpy.ndarray, shape (n, k)
        ``h(s_i) - y_i``.
    fixed : tuple of int
        Indices of the fixed coefficients.
    condition : float
        Condition number of the normal matrix of the free coefficients.
    """

    alpha: np.ndarray
    gamma: float
    rmse: np.ndarray
    accel_rms: np.ndarray
    cost: np.ndarray
    residuals: np.ndarray
    fixed: tuple = field(default=(0, -1))
    condition: float = float("nan")


def eq9_cost(alpha, s, y, *, gamma: float, weights) -> np.ndarray:
    """Eq. 9 objective of given coefficients (independent of the solver; used by the tests).

    Parameters
    ----------
    alpha : array_like, shape (k, M + 1)
    s : array_like, shape (n,)
        Normalized phase of the samples.
    y : array_like, shape (n, k)
    gamma : float
    weights : array_like, shape (n,)
        Sample weights summing to 1.

    Returns
    -------
    numpy.ndarray, shape (k,)
    """
    alpha = np.atleast_2d(np.asarray(alpha, dtype=float))
    y = np.asarray(y, dtype=float).reshape(len(s), -1)
    order = alpha.shape[1] - 1
    r = bernstein(s, order) @ alpha.T - y
    xg, wg = _gauss_legendre_01(order + 1)
    acc = bernstein_derivative(xg, order, 2) @ alpha.T
    return np.asarray(weights) @ r**2 + gamma * (wg @ acc**2)


def fit_eq9(s, y, *, order: int = 5, gamma: float = DEFAULT_GAMMA, weights=None,
            fix_start=True, fix_end=True, fixed=None) -> Eq9Fit:
    """Fit Bezier coefficients to samples by Eq. 9 with optional fixed end points.

    Parameters
    ----------
    s : array_like, shape (n,)
        Normalized phase of each sample (``s = 0`` at the phase start, 1 at its end;
        values need not be sorted).
    y : array_like, shape (n,) or (n, k)
        Measured signals (rad).
    order : int, default 5
        Bezier order ``M`` (>= 1).
    gamma : float, default :data:`DEFAULT_GAMMA`
        Weight of the mean squared second ``s``-derivative (>= 0).
    weights : array_like, shape (n,), optional
        Sample weights (normalized to sum 1); default uniform.
    fix_start, fix_end : bool or array_like, default True
        ``True`` fixes ``alpha_0`` (``alpha_M``) to the first (last) sample; an array of
        shape (k,) fixes it to those values; ``False`` leaves it free.
    fixed : dict of int to array_like, optional
        Further fixed coefficients ``{index: values (k,)}`` (for example ``alpha_1`` from an
        initial slope); they override ``fix_start``/``fix_end`` at the same index.

    Returns
    -------
    Eq9Fit

    Raises
    ------
    ParameterError
        Bad order or gamma, non-finite data, or too few distinct samples for the free
        coefficients.
    """
    s = np.asarray(s, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    order = int(order)
    if order < 1:
        raise ParameterError(f"fit_eq9: order must be >= 1, got {order}")
    gamma = float(gamma)
    if not (np.isfinite(gamma) and gamma >= 0):
        raise ParameterError(f"fit_eq9: gamma must be finite and >= 0, got {gamma!r}")
    if s.ndim != 1 or y.shape[0] != s.size:
        raise ParameterError(f"fit_eq9: s has shape {s.shape}, y has shape {y.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(y))):
        raise ParameterError("fit_eq9: s and y must be finite (fill or drop gaps before fitting)")
    n, k = y.shape
    w = np.full(n, 1.0 / n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,) or np.any(w < 0) or w.sum() <= 0:
        raise ParameterError("fit_eq9: weights must be (n,) non-negative with a positive sum")
    w = w / w.sum()

    fixed_vals = {}
    for idx, spec, sample in ((0, fix_start, 0), (order, fix_end, n - 1)):
        if spec is True:
            fixed_vals[idx] = y[sample]
        elif spec is not False and spec is not None:
            v = np.asarray(spec, dtype=float).reshape(-1)
            if v.size != k:
                raise ParameterError(f"fit_eq9: fixed end point needs {k} values, got {v.size}")
            fixed_vals[idx] = v
    for idx, v in (fixed or {}).items():
        idx = int(idx) % (order + 1)
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.size != k or not np.all(np.isfinite(v)):
            raise ParameterError(f"fit_eq9: fixed coefficient {idx} needs {k} finite values, got {v}")
        fixed_vals[idx] = v
    fixed = tuple(sorted(fixed_vals))
    free = [j for j in range(order + 1) if j not in fixed_vals]
    n_distinct = np.unique(np.round(s, 12)).size
    if gamma == 0 and n_distinct < len(free):
        raise ParameterError(
            f"fit_eq9: {n_distinct} distinct samples cannot determine {len(free)} free coefficients "
            f"(order {order}); lower --order or use gamma > 0")

    B0 = bernstein(s, order)
    xg, wg = _gauss_legendre_01(order + 1)
    B2 = bernstein_derivative(xg, order, 2)
    ax = np.array([fixed_vals[j] for j in fixed]).reshape(len(fixed), k)  # (nx, k)
    alpha = np.empty((k, order + 1))
    for j in fixed:
        alpha[:, j] = fixed_vals[j]
    cond = float("nan")
    if free:
        B0f, B0x = B0[:, free], B0[:, list(fixed)]
        B2f, B2x = B2[:, free], B2[:, list(fixed)]
        N = B0f.T @ (w[:, None] * B0f) + gamma * (B2f.T @ (wg[:, None] * B2f))
        rhs = B0f.T @ (w[:, None] * (y - B0x @ ax)) - gamma * (B2f.T @ (wg[:, None] * (B2x @ ax)))
        cond = float(np.linalg.cond(N))
        if not np.isfinite(cond) or cond > 1e14:
            raise ParameterError(
                f"fit_eq9: the normal equations are singular (condition {cond:.3g}); the samples do "
                f"not span the phase (order {order}, {n_distinct} distinct s values)")
        alpha[:, free] = np.linalg.solve(N, rhs).T
    res = B0 @ alpha.T - y
    acc = B2 @ alpha.T
    rmse = np.sqrt(w @ res**2)
    accel = np.sqrt(wg @ acc**2)
    return Eq9Fit(alpha=alpha, gamma=gamma, rmse=rmse, accel_rms=accel, cost=rmse**2 + gamma * accel**2,
                  residuals=res, fixed=fixed, condition=cond)
