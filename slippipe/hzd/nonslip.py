"""Zero dynamics of the non-slip single-stance phase and its restricted Poincaré map (model.md §4.1-4.2).

On the constraint surface ``Z`` of a :class:`~slippipe.hzd.gait.Gait`
(``eta = 0``, ``qdot = q'(theta) thetadot``) the closed loop reduces to
(paper Eq. 16-17, model.md §4.1)

    thetadot = xi2 / I(theta),        xi2dot = A(theta) thetadot^2 / 2 - G1(theta),

with ``xi2 = D_s[0, :] qdot`` (angular momentum about the stance contact point,
kg*m^2/s), ``I = D_s[0, :] q'``, ``A = q'^T (dD_s/dq1) q' = 2 dT/dq1|_{qdot=q'}``
and ``G1 = G_s[0]``. With ``zeta = xi2^2 / 2`` (kg^2*m^4/s^2) the dynamics are
linear in ``theta``, ``dzeta/dtheta = (A/I) zeta - G1 I``, and have the exact
closed form

    zeta(theta) = (zeta+ - V(theta)) / F(theta),
    F = exp(-int_{theta+}^{theta} A/I),   V = int_{theta+}^{theta} F G1 I,

(the integrating factor ``F`` is 1 for point feet; rolling feet break the
cyclicity of ``q1``). ``F`` and ``V`` are tabulated once per gait with a
composite Simpson rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson
from scipy.interpolate import CubicSpline

from ..model import BipedParams
from ._kernels import zero_dynamics_rows as _zd_rows
from .gait import Gait, HzdError

__all__ = ["zero_dynamics_terms", "NonslipZeroDynamics", "surface_state"]


def _qe(q_a: np.ndarray) -> np.ndarray:
    q = np.zeros(9)
    q[:7] = q_a
    return q


def zero_dynamics_terms(gait: Gait, p: BipedParams, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``I(theta)``, ``A(theta)`` and ``G1(theta)`` from the model, without tabulation.

    Parameters
    ----------
    gait : Gait
        Virtual constraints.
    p : BipedParams
        Model parameters.
    theta : float or ndarray, shape (n,)
        Phase variable, rad.

    Returns
    -------
    I : ndarray, shape (n,)
        ``D_s[0, :] q'(theta)`` in kg*m^2 (per rad of theta).
    A : ndarray, shape (n,)
        ``q'^T (dD_s/dq1) q'`` in kg*m^2.
    G1 : ndarray, shape (n,)
        Gravity torque on q1, N*m.
    """
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    out = _terms(gait, p, th)
    return out[0], out[1], out[2]


def _terms(gait, p, th):
    qs = np.ascontiguousarray(gait.q(th), dtype=float)
    dqs = np.ascontiguousarray(gait.dq(th), dtype=float)
    # the model's rows on the whole grid in one compiled loop (the kernels of dynamics_vectors and
    # kinetic_energy_gradient, without their per-call checks); the products stay numpy's
    D0, D7, D8, dT1, G0 = _zd_rows(qs, dqs, np.ascontiguousarray(p.array, dtype=float))
    out = np.empty((5, th.size))
    for i in range(th.size):
        out[0, i] = D0[i] @ dqs[i]
        out[3, i] = D7[i] @ dqs[i]  # M xdot_com per rad/s of thetadot
        out[4, i] = D8[i] @ dqs[i]  # M ydot_com per rad/s of thetadot
    out[1] = 2.0 * dT1
    out[2] = G0
    return out


def surface_state(gait: Gait, theta: float, thetadot: float) -> tuple[np.ndarray, np.ndarray]:
    """Full state on the surface: ``q_a(theta)``, ``q'(theta) thetadot`` (rad, rad/s)."""
    return gait.q(float(theta)), gait.dq(float(theta)) * float(thetadot)


@dataclass(frozen=True)
class _Table:
    theta: np.ndarray
    I: np.ndarray
    A: np.ndarray
    G1: np.ndarray
    F: np.ndarray
    V: np.ndarray


class NonslipZeroDynamics:
    """Tabulated non-slip zero dynamics of one gait (model.md §4.1).

    Parameters
    ----------
    gait : Gait
        Virtual constraints of the phase.
    p : BipedParams
        Model parameters.
    n_grid : int, default 801
        Grid points on ``[theta+, theta-]`` (odd, >= 101) for ``I, A, G1`` and
        the Simpson quadrature of ``F`` and ``V``.

    Attributes
    ----------
    table : _Table
        The grid (rad) and ``I, A, G1, F, V`` on it.
    """

    def __init__(self, gait: Gait, p: BipedParams, *, n_grid: int = 801):
        if n_grid < 101:
            raise HzdError(f"n_grid: expected >= 101 grid points, got {n_grid}.")
        if n_grid % 2 == 0:
            n_grid += 1
        self.gait = gait
        self.params = p
        if not (np.isfinite(gait.theta_plus) and np.isfinite(gait.theta_minus) and gait.theta_minus > gait.theta_plus):
            # theta is the phase variable: a phase whose theta does not increase (a walker falling back) has no
            # zero dynamics parametrised by it
            raise HzdError(f"gait {gait.name!r}: theta does not increase over the phase (theta+ = "
                           f"{gait.theta_plus:.4f} rad, theta- = {gait.theta_minus:.4f} rad); it is not a phase "
                           "variable here, so there are no zero dynamics to analyse.")
        th = np.linspace(gait.theta_plus, gait.theta_minus, n_grid)
        I, A, G1, Px, Py = _terms(gait, p, th)
        if np.any(I == 0.0) or np.any(np.sign(I) != np.sign(I[0])):
            k = int(np.argmax(np.sign(I) != np.sign(I[0])))
            raise HzdError(
                f"gait {gait.name!r}: I(theta) = D_s[0,:] q'(theta) changes sign near theta = {th[k]:.4f} rad; "
                "the zero dynamics are singular there (choose other virtual constraints)."
            )
        a = A / I
        F = np.exp(-cumulative_simpson(a, x=th, initial=0.0))
        V = cumulative_simpson(F * G1 * I, x=th, initial=0.0)
        self.table = _Table(th, I, A, G1, F, V)
        self._spl = CubicSpline(th, np.column_stack([I, A, G1, F, V]))
        self._mom = CubicSpline(th, np.column_stack([I, Px, Py]))
        self.weight = p.total_mass * p.gravity

    # --------------------------------------------------------------- functions
    def terms(self, theta):
        """Interpolated ``I, A, G1, F, V`` at ``theta`` (each float or ndarray)."""
        v = self._spl(np.asarray(theta, dtype=float))
        return tuple(v[..., i] for i in range(5))

    @property
    def I_minus(self) -> float:
        """``I(theta-)``, kg*m^2."""
        return float(self.table.I[-1])

    @property
    def F_minus(self) -> float:
        """``F(theta-)`` (dimensionless)."""
        return float(self.table.F[-1])

    @property
    def V_minus(self) -> float:
        """``V(theta-)`` in kg^2*m^4/s^2."""
        return float(self.table.V[-1])

    @property
    def V_max(self) -> float:
        """``max V`` over ``[theta+, theta-]`` (kg^2*m^4/s^2), the least ``zeta+`` that completes the phase."""
        return float(np.max(self.table.V))

    @property
    def theta_V_max(self) -> float:
        """Phase variable (rad) where ``V`` is largest: where a too slow step stops."""
        return float(self.table.theta[int(np.argmax(self.table.V))])

    def zeta(self, theta, zeta_plus: float):
        """Closed form ``zeta(theta) = (zeta+ - V(theta)) / F(theta)`` (negative where the phase cannot reach)."""
        _, _, _, F, V = self.terms(theta)
        return (float(zeta_plus) - V) / F

    def xi2(self, theta, xi2_plus: float):
        """Closed-form ``xi2(theta)`` (same sign as ``xi2_plus``), NaN where the phase cannot reach."""
        z = self.zeta(theta, 0.5 * float(xi2_plus) ** 2)
        with np.errstate(invalid="ignore"):
            return np.where(z >= 0, np.sign(xi2_plus) * np.sqrt(2.0 * np.maximum(z, 0.0)), np.nan)

    def thetadot(self, theta, xi2_plus: float):
        """Closed-form ``thetadot(theta) = xi2 / I`` (rad/s)."""
        I = self.terms(theta)[0]
        return self.xi2(theta, xi2_plus) / I

    def zeta_from(self, theta, theta0: float, zeta0: float):
        """Closed form from any start ``(theta0, zeta0)``: ``(F(theta0) zeta0 + V(theta0) - V(theta)) / F(theta)``."""
        _, _, _, F0, V0 = self.terms(float(theta0))
        _, _, _, F, V = self.terms(theta)
        return (F0 * float(zeta0) + V0 - V) / F

    def phase_end(self, zeta0: float, theta0: float | None = None) -> tuple[bool, float, float]:
        """Whether a phase started at ``(theta0, zeta0)`` reaches ``theta-``.

        Parameters
        ----------
        zeta0 : float
            ``xi2^2 / 2`` at ``theta0`` (kg^2*m^4/s^2), with ``xi2`` of the walking sign.
        theta0 : float, optional
            Start of the phase, rad; default ``theta+``.

        Returns
        -------
        completed : bool
            True if ``zeta(theta) > 0`` from ``theta0`` to ``theta-``.
        theta_end : float
            ``theta-`` if completed, else where ``zeta`` reaches 0 (``thetadot = 0``:
            the walker falls back), by linear interpolation on the grid.
        zeta_end : float
            ``zeta(theta-)`` if completed, else 0.
        """
        g = self.gait
        th0 = g.theta_plus if theta0 is None else float(theta0)
        _, _, _, F0, V0 = self.terms(th0)
        c0 = F0 * float(zeta0) + V0
        th = self.table.theta
        sel = (th - th0) * np.sign(g.delta_theta) > 0
        ths = np.concatenate([[th0], th[sel]])
        z = np.concatenate([[float(zeta0)], (c0 - self.table.V[sel]) / self.table.F[sel]])
        bad = np.nonzero(z <= 0.0)[0]
        if bad.size == 0:
            _, _, _, Fm, Vm = self.terms(g.theta_minus)
            return True, g.theta_minus, float((c0 - Vm) / Fm)
        k = int(bad[0])
        if k == 0:
            return False, th0, 0.0
        t0 = ths[k - 1] + (ths[k] - ths[k - 1]) * z[k - 1] / (z[k - 1] - z[k])
        return False, float(t0), 0.0

    def ground_reaction(self, theta, zeta) -> tuple[np.ndarray, np.ndarray]:
        """Stance-foot force ``(F_x, F_n)`` in N on the surface at ``(theta, zeta)`` (model.md §2.2 S1).

        ``M xdot_com = Px(theta) thetadot``, ``M ydot_com = Py(theta) thetadot``,
        ``thetadot^2 = 2 zeta / I^2`` and ``thetaddot = d(zeta / I^2)/dtheta``
        with ``dzeta/dtheta = (A/I) zeta - G1 I``; ``F = M a_com + (0, M g)``.

        Parameters
        ----------
        theta, zeta : float or ndarray
            Phase variable (rad) and ``xi2^2/2`` (kg^2*m^4/s^2).

        Returns
        -------
        F_x, F_n : ndarray
            Tangential and normal force on the foot, N, world frame.
        """
        th = np.asarray(theta, dtype=float)
        zeta = np.asarray(zeta, dtype=float)
        I, A, G1, _, _ = self.terms(th)
        v = self._mom(th)
        dv = self._mom(th, 1)
        dI, Px, Py, dPx, dPy = dv[..., 0], v[..., 1], v[..., 2], dv[..., 1], dv[..., 2]
        thd2 = 2.0 * zeta / I**2
        dzeta = A / I * zeta - G1 * I
        thdd = dzeta / I**2 - 2.0 * zeta * dI / I**3
        return dPx * thd2 + Px * thdd, dPy * thd2 + Py * thdd + self.weight

    # ---------------------------------------------------------- 2-D ODE (direct)
    def rhs_direct(self, t: float, x: np.ndarray) -> np.ndarray:
        """Right-hand side of the 2-D zero dynamics from the model (no tabulation), for ``solve_ivp``.

        Parameters
        ----------
        t : float
            Time, s (unused: autonomous).
        x : ndarray, shape (2,)
            ``(theta, xi2)`` in rad and kg*m^2/s.

        Returns
        -------
        ndarray, shape (2,)
        """
        I, A, G1 = zero_dynamics_terms(self.gait, self.params, x[0])
        thd = x[1] / I[0]
        return np.array([thd, 0.5 * A[0] * thd * thd - G1[0]])

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """Right-hand side of the 2-D zero dynamics from the tables (fast), for ``solve_ivp``."""
        I, A, G1, _, _ = self.terms(x[0])
        thd = x[1] / I
        return np.array([thd, 0.5 * A * thd * thd - G1])
