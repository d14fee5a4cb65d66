"""The virtual constraints of the walking controller: Bezier curves, their fit to a template and their blends."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .template import GaitTemplate

__all__ = ["Bezier", "fit_bezier", "VirtualConstraints", "build_constraints", "DS_OUTPUTS", "PHASE_VECTOR"]


@dataclass(frozen=True)
class Bezier:
    """Bezier polynomials of degree M, one row of coefficients per output.

    Attributes
    ----------
    alpha : ndarray, shape (n_out, M + 1)
        Coefficients (rad).
    """

    alpha: np.ndarray

    def __post_init__(self):
        a = np.asarray(self.alpha, dtype=float)
        M = a.shape[1] - 1
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "_terms", (
            (a * _binom(M), M),
            (M * np.diff(a, axis=1) * _binom(M - 1), M - 1),
            (M * (M - 1) * np.diff(a, 2, axis=1) * _binom(M - 2), M - 2),
        ))

    def __call__(self, s: float):
        """Value, d/ds and d2/ds2 at ``s``; before 0 the curve is evaluated at 0, after 1 it holds its end."""
        a = self.alpha
        if s >= 1.0:
            return a[:, -1].copy(), np.zeros(a.shape[0]), np.zeros(a.shape[0])
        s = max(s, 0.0)
        out = []
        for coef, M in self._terms:
            k = np.arange(M + 1)
            out.append(coef @ (s**k * (1.0 - s) ** (M - k)))
        return out[0], out[1], out[2]


def _binom(M):
    return np.array([math.comb(M, i) for i in range(M + 1)], dtype=float)


def fit_bezier(s: np.ndarray, y: np.ndarray, degree: int, *, match_slopes: bool = True) -> Bezier:
    """Least-squares Bezier fit with both endpoints (and end slopes) fixed to the data.

    Parameters
    ----------
    s : ndarray, shape (n,)
        Curve parameter in [0, 1], increasing.
    y : ndarray, shape (n, n_out)
        Values to fit.
    degree : int
        Polynomial degree M (>= 4 with ``match_slopes``).
    match_slopes : bool, default True
        Also fix ``alpha_1`` and ``alpha_{M-1}`` from the one-sided slopes of
        the data at the ends, so that the curve leaves and reaches the data
        with its velocity.

    Returns
    -------
    Bezier
    """
    M = degree
    k = np.arange(M + 1)
    B = np.array([math.comb(M, int(i)) for i in k]) * s[:, None] ** k * (1 - s[:, None]) ** (M - k)
    alpha = np.empty((y.shape[1], M + 1))
    nfix = 2 if match_slopes else 1
    for j in range(y.shape[1]):
        fixed = {0: y[0, j], M: y[-1, j]}
        if match_slopes:
            d0 = (y[2, j] - y[0, j]) / (s[2] - s[0])
            d1 = (y[-1, j] - y[-3, j]) / (s[-1] - s[-3])
            fixed[1] = y[0, j] + d0 / M
            fixed[M - 1] = y[-1, j] - d1 / M
        free = [i for i in range(M + 1) if i not in fixed]
        rhs = y[:, j] - sum(B[:, i] * v for i, v in fixed.items())
        inner, *_ = np.linalg.lstsq(B[:, free], rhs, rcond=None)
        alpha[j, free] = inner
        for i, v in fixed.items():
            alpha[j, i] = v
    del nfix
    return Bezier(alpha)


@dataclass(frozen=True)
class VirtualConstraints:
    """Virtual constraints of the walking controller.

    Attributes
    ----------
    single : Bezier
        ``q2..q7 = h(s)``, ``s = (theta - theta_plus) / (theta_minus - theta_plus)``.
    theta_plus, theta_minus : float
        Phase ``theta = -q1`` at the start and end of template single stance, rad.
    double : Bezier
        Leading-leg ``[q1 q2 q3 q5 q7]`` in ``s = (t - t_td) / T_ds``.
    double_stance_s : float
        ``T_ds``, s.
    c : ndarray, shape (9,)
        Phase variable ``theta = c q``: ``-(q1 + q2 / 2)``, close to the angle of
        the stance ankle-hip line, which advances more evenly than the shank
        angle ``-q1`` when the knee extends in mid-stance (``[H0; c]`` stays
        invertible because ``c[0] != 0``).
    """

    single: Bezier
    theta_plus: float
    theta_minus: float
    double: Bezier
    double_stance_s: float
    c: np.ndarray
    double_q4: Bezier | None = None


DS_OUTPUTS = (0, 1, 2, 4, 6)
#: Phase variable of single stance, ``theta = PHASE_VECTOR @ q``.
PHASE_VECTOR = np.array([-1.0, -0.5, 0, 0, 0, 0, 0, 0, 0])


def build_constraints(tp: GaitTemplate, *, degree_single: int = 8, degree_double: int = 6,
                      phase_slip_gain_rad_per_m: float = 0.0) -> VirtualConstraints:
    """Fit the virtual constraints to a template step.

    Parameters
    ----------
    tp : GaitTemplate
        Template step.
    degree_single, degree_double : int, default 8, 6
        Bezier degrees of the single- and double-stance constraints.
    phase_slip_gain_rad_per_m : float, default 0.0
        ``k`` of the phase ``theta = -(q1 + q2/2) + k (x_s - x_s,lift-off)``,
        rad/m. 0 is the walking phase. With ``k`` about one over the leg
        length the phase follows the hip's progress over the floor, and the
        single-stance decoupling matrix stays regular while the stance foot
        slides (S3): with ``k = 0`` its determinant changes sign in
        mid-stance on the walking templates (the zero dynamics of a sliding
        stance are singular there; raw/README.md, Skating). In S1 the slip
        term is constant (0) and the phase is the walking one.

    Returns
    -------
    VirtualConstraints
    """
    ds = tp.time <= tp.double_stance_s + 1e-12
    ss = tp.time >= tp.double_stance_s - 1e-12
    c = PHASE_VECTOR
    if phase_slip_gain_rad_per_m != 0.0:
        c = PHASE_VECTOR.copy()
        c[7] = float(phase_slip_gain_rad_per_m)
    th = tp.q[ss] @ c
    if np.any(np.diff(th) <= 0):
        raise ValueError("template: theta = -(q1 + q2/2) is not increasing through single stance")
    s_ss = (th - th[0]) / (th[-1] - th[0])
    single = fit_bezier(s_ss, tp.q[ss, 1:7], degree_single)
    s_ds = tp.time[ds] / tp.double_stance_s
    double = fit_bezier(s_ds, tp.q[ds][:, DS_OUTPUTS], degree_double)
    double_q4 = fit_bezier(s_ds, tp.q[ds][:, [3]], degree_double)
    return VirtualConstraints(single, float(th[0]), float(th[-1]), double, tp.double_stance_s, c, double_q4)


def _blend(tau, T):
    """1 - smoothstep(tau / T) and its first two derivatives in tau."""
    if tau >= T:
        return 0.0, 0.0, 0.0
    x = max(tau, 0.0) / T
    S = x**3 * (10 - 15 * x + 6 * x * x)
    dS = 30 * x**2 * (1 - x) ** 2 / T
    ddS = 60 * x * (1 - x) * (1 - 2 * x) / T**2
    return 1.0 - S, -dS, -ddS


def _add_swing_offset(h, hs, hss, s, dq4):
    """h(s) + dq4 * S(s) on the swing hip (q4), S a smoothstep from s = 0.2 to 1, and its s-derivatives."""
    x = (s - 0.2) / 0.8
    h, hs, hss = h.copy(), hs.copy(), hss.copy()
    if x <= 0.0:
        return h, hs, hss
    if x >= 1.0:
        h[2] += dq4
        return h, hs, hss
    S = x**3 * (10 - 15 * x + 6 * x * x)
    dS = 30 * x**2 * (1 - x) ** 2 / 0.8
    ddS = 60 * x * (1 - x) * (1 - 2 * x) / 0.8**2
    h[2] += dq4 * S
    hs[2] += dq4 * dS
    hss[2] += dq4 * ddS
    return h, hs, hss

def _bezier_extrap(bz: Bezier, s: float):
    """Bezier value and derivatives, extended beyond [0, 1] by its end tangents' quadratic."""
    if 0.0 <= s <= 1.0:
        return bz(min(max(s, 1e-12), 1 - 1e-12))
    s0 = 1e-12 if s < 0 else 1 - 1e-12
    h, hs, hss = bz(s0)
    ds = s - s0
    return h + hs * ds + 0.5 * hss * ds**2, hs + hss * ds, hss
