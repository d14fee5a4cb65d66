"""Bezier polynomials for virtual constraints (model.md §3).

A Bezier polynomial of order ``M`` with coefficients ``alpha`` (``k`` outputs, ``M + 1``
coefficients each) is

    h(s) = sum_{j=0}^{M} alpha[:, j] * C(M, j) s^j (1 - s)^(M - j),   s in [0, 1].

Its derivatives with respect to ``s`` are Bezier polynomials of lower order whose
coefficients are forward differences of ``alpha``:

    d^n h / ds^n = M! / (M - n)! * sum_{j=0}^{M-n} (Delta^n alpha)_j b_j^{M-n}(s).

With the phase variable ``theta`` normalized as ``s = (theta - theta_plus) / (theta_minus -
theta_plus)``, ``d/dtheta = (1 / Delta_theta) d/ds``.

All functions are pure and vectorized over ``s``; they accept a scalar or a 1-D array and
always return 2-D arrays with axis 0 over ``s``. ``s`` outside [0, 1] is evaluated by the
same polynomial (extrapolation), which the controllers use for small overshoots.
"""

from __future__ import annotations

import numpy as np
from scipy.special import comb

__all__ = [
    "bernstein",
    "bezier",
    "bezier_derivative",
    "derivative_coefficients",
    "bernstein_derivative",
    "normalize_phase",
    "bezier_theta",
]


def _as_s(s) -> np.ndarray:
    s = np.asarray(s, dtype=float)
    if s.ndim > 1:
        raise ValueError(f"s must be a scalar or a 1-D array, got shape {s.shape}")
    return np.atleast_1d(s)


def _as_alpha(alpha) -> np.ndarray:
    alpha = np.asarray(alpha, dtype=float)
    if alpha.ndim == 1:
        alpha = alpha[None, :]
    if alpha.ndim != 2 or alpha.shape[1] < 1:
        raise ValueError(f"alpha must be (k, order + 1), got shape {alpha.shape}")
    return alpha


def bernstein(s, order: int) -> np.ndarray:
    """Bernstein basis polynomials of degree ``order``.

    Parameters
    ----------
    s : float or array_like, shape (n,)
        Normalized phase.
    order : int
        Polynomial degree ``M >= 0``.

    Returns
    -------
    numpy.ndarray, shape (n, order + 1)
        ``b[i, j] = C(M, j) s_i^j (1 - s_i)^(M - j)``. Rows sum to 1.
    """
    order = int(order)
    if order < 0:
        raise ValueError(f"order must be >= 0, got {order}")
    s = _as_s(s)
    j = np.arange(order + 1)
    binom = comb(order, j, exact=False)
    # integer powers: exact at s = 0 and s = 1 (0**0 == 1)
    return binom[None, :] * s[:, None] ** j[None, :] * (1.0 - s[:, None]) ** (order - j)[None, :]


def derivative_coefficients(alpha, n: int = 1) -> np.ndarray:
    """Coefficients of the ``n``-th ``s``-derivative of a Bezier polynomial.

    Parameters
    ----------
    alpha : array_like, shape (k, M + 1)
        Bezier coefficients.
    n : int
        Derivative order, ``n >= 0``.

    Returns
    -------
    numpy.ndarray, shape (k, M + 1 - n)
        ``M!/(M-n)! * Delta^n alpha``; an empty second axis when ``n > M``.
    """
    alpha = _as_alpha(alpha)
    n = int(n)
    if n < 0:
        raise ValueError(f"derivative order must be >= 0, got {n}")
    order = alpha.shape[1] - 1
    if n > order:
        return np.zeros((alpha.shape[0], 0))
    factor = 1.0
    for i in range(n):
        factor *= order - i
    return factor * np.diff(alpha, n=n, axis=1)


def bezier(alpha, s) -> np.ndarray:
    """Evaluate a Bezier polynomial.

    Parameters
    ----------
    alpha : array_like, shape (k, M + 1)
        Coefficients, one row per output (a 1-D array is one output).
    s : float or array_like, shape (n,)
        Normalized phase.

    Returns
    -------
    numpy.ndarray, shape (n, k)
    """
    alpha = _as_alpha(alpha)
    return bernstein(s, alpha.shape[1] - 1) @ alpha.T


def bezier_derivative(alpha, s, n: int = 1) -> np.ndarray:
    """``n``-th derivative of a Bezier polynomial with respect to ``s``.

    Parameters
    ----------
    alpha : array_like, shape (k, M + 1)
        Coefficients.
    s : float or array_like, shape (n_s,)
        Normalized phase.
    n : int
        Derivative order (0 gives :func:`bezier`).

    Returns
    -------
    numpy.ndarray, shape (n_s, k)
        Zero when ``n`` exceeds the order.
    """
    alpha = _as_alpha(alpha)
    s = _as_s(s)
    d = derivative_coefficients(alpha, n)
    if d.shape[1] == 0:
        return np.zeros((s.shape[0], alpha.shape[0]))
    return bernstein(s, d.shape[1] - 1) @ d.T


def bernstein_derivative(s, order: int, n: int = 1) -> np.ndarray:
    """Matrix mapping coefficients to the ``n``-th ``s``-derivative.

    ``bezier_derivative(alpha, s, n) == (bernstein_derivative(s, M, n) @ alpha.T)``, so a
    least-squares fit can use derivatives linearly in the coefficients.

    Parameters
    ----------
    s : float or array_like, shape (n_s,)
        Normalized phase.
    order : int
        Polynomial degree ``M``.
    n : int
        Derivative order.

    Returns
    -------
    numpy.ndarray, shape (n_s, order + 1)
    """
    order = int(order)
    s = _as_s(s)
    n = int(n)
    if n < 0:
        raise ValueError(f"derivative order must be >= 0, got {n}")
    if n > order:
        return np.zeros((s.shape[0], order + 1))
    # Delta^n as a matrix (order+1-n, order+1), scaled by M!/(M-n)!
    diff = np.eye(order + 1)
    for _ in range(n):
        diff = np.diff(diff, axis=0)
    factor = 1.0
    for i in range(n):
        factor *= order - i
    return factor * bernstein(s, order - n) @ diff


def normalize_phase(theta, *, theta_plus: float, theta_minus: float) -> np.ndarray:
    """Normalized phase ``s = (theta - theta_plus) / (theta_minus - theta_plus)``.

    Parameters
    ----------
    theta : float or array_like
        Phase variable (rad, or s for time-parametrized phases).
    theta_plus, theta_minus : float
        Phase variable at the start and the end of the phase; must differ.

    Returns
    -------
    numpy.ndarray
        Same shape as ``theta``.
    """
    dtheta = float(theta_minus) - float(theta_plus)
    if not np.isfinite(dtheta) or dtheta == 0.0:
        raise ValueError(
            f"theta_minus ({theta_minus}) must differ from theta_plus ({theta_plus})")
    return (np.asarray(theta, dtype=float) - float(theta_plus)) / dtheta


def bezier_theta(alpha, theta, *, theta_plus: float, theta_minus: float, n: int = 0) -> np.ndarray:
    """``n``-th derivative with respect to ``theta`` of ``h(s(theta))``.

    Parameters
    ----------
    alpha : array_like, shape (k, M + 1)
        Coefficients.
    theta : float or array_like, shape (n_s,)
        Phase variable.
    theta_plus, theta_minus : float
        Phase range (``s = 0`` and ``s = 1``).
    n : int
        Derivative order.

    Returns
    -------
    numpy.ndarray, shape (n_s, k)
        ``(1 / Delta_theta)^n d^n h / ds^n``.
    """
    s = normalize_phase(theta, theta_plus=theta_plus, theta_minus=theta_minus)
    dtheta = float(theta_minus) - float(theta_plus)
    return bezier_derivative(alpha, s, n) / dtheta**n
