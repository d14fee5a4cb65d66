"""Zero dynamics of the single-stance slip phase S3 (paper Eq. 21-27, model.md §4.3).

The stance foot slides (``y_s = 0``, Coulomb ``F_x = -mu s F_n`` with
``s = sign(xdot_s)``); the six outputs are held on ``Z_s`` of a gait
(``eta = 0``), so ``qdot_es = [q'(theta) thetadot; xdot_s]``. The 4-D zero
dynamics in the corrected form of model.md §4.3 (Eq. 23 with 8 entries) are

    xi2s = D[0, :8] qdot_es                (kg*m^2/s; angular momentum about the contact point)
    x2s  = (D[7, :8] + mu s D[8, :8]) qdot_es = M (xdot_com + mu s ydot_com)   (kg*m/s)
    [thetadot; xdot_s] = K(theta)^-1 [xi2s; x2s],   K = [[I, D_07], [k21, M]]
    xi2s_dot = dT/dq1 (qdot_es on Z_s) - G1,        x2s_dot = -mu s M g (constant)

(the paper's ``k_3s(xi1s)`` is the constant ``-mu s M g``). There is no
quadrature closed form (the ``(theta, xi2s)`` subsystem is non-autonomous);
the phase is integrated numerically with terminal events: the step completed
(``theta = theta-``), ``thetadot = 0`` (fall back), ``xdot_s = 0`` (the slip
stops: stick test), ``F_n = 0`` (the foot would leave the floor) and
``theta = theta_singular`` where ``det K`` changes sign (the decoupling matrix of
the sliding closed loop is singular; model.md §4.3 does not list it).

``K``, ``dT/dq1`` coefficients, ``G1`` and the COM momentum rows are
tabulated once per gait on a uniform grid (cubic splines), so a phase costs a
few milliseconds; :meth:`SlipZeroDynamics.rhs_direct` evaluates the model
directly (test reference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .. import model as _m
from ..model import BipedParams
from ._kernels import model_rows as _model_rows
from ._tables import UniformCubic
from .gait import Gait, HzdError

__all__ = ["SlipZeroDynamics", "SlipPhaseResult", "slip_terms", "SLIP_EVENTS"]

#: Terminal events of a slip phase, in the order of ``solve_ivp``'s ``t_events``.
SLIP_EVENTS = ("step", "fall_back", "stick", "lift_off", "singular")

_COLS = ("I", "D07", "k21", "k22", "A", "Bx", "G1", "Px", "Py")


def slip_terms(gait: Gait, p: BipedParams, theta, *, mu: float, slip_sign: float) -> dict[str, np.ndarray]:
    """Coefficients of the slip zero dynamics from the model at ``theta`` (no tabulation).

    Parameters
    ----------
    gait : Gait
        Virtual constraints of the slip phase.
    p : BipedParams
        Model parameters.
    theta : float or ndarray, shape (n,)
        Phase variable, rad.
    mu : float
        Kinetic friction coefficient.
    slip_sign : {+1, -1}
        Slip direction ``s``.

    Returns
    -------
    dict of str to ndarray, shape (n,)
        ``I`` = D[0,:7] q' (kg*m^2), ``D07`` = D[0,7] (kg*m), ``k21`` =
        (D[7,:7] + mu s D[8,:7]) q' (kg*m), ``k22`` = D[7,7] + mu s D[8,7] (kg),
        ``A``, ``Bx`` with ``dT/dq1 = A thetadot^2/2 + Bx thetadot xdot_s``
        (kg*m^2, kg*m), ``G1`` (N*m), ``Px`` = D[7,:7] q' and ``Py`` = D[8,:7] q'
        (kg*m; ``M xdot_com = Px thetadot + M xdot_s``, ``M ydot_com = Py thetadot``).
    """
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    qs = np.ascontiguousarray(gait.q(th), dtype=float)
    dqs = np.ascontiguousarray(gait.dq(th), dtype=float)
    # the model's rows on the whole grid in one compiled loop (the kernels of dynamics_vectors and
    # kinetic_energy_gradient, without their per-call checks); the products stay numpy's
    D0, D7, D8, G0, f_w, f_wx, f_x = _model_rows(qs, dqs, np.ascontiguousarray(p.array, dtype=float), True)
    bad = np.abs(f_x) > 1e-9 * np.maximum(1.0, np.abs(f_w))
    if np.any(bad):
        raise HzdError("slip_terms: dT/dq1 depends on xdot_s^2 (model changed?); update the slip tables.")
    ms = mu * slip_sign
    K7 = D7[:, :7] + ms * D8[:, :7]
    out = {k: np.empty(th.size) for k in _COLS}
    for i in range(th.size):
        out["I"][i] = D0[i, :7] @ dqs[i]
        out["k21"][i] = K7[i] @ dqs[i]
        out["Px"][i] = D7[i, :7] @ dqs[i]
        out["Py"][i] = D8[i, :7] @ dqs[i]
    out["D07"][:] = D0[:, 7]
    out["k22"][:] = D7[:, 7] + ms * D8[:, 7]
    out["A"][:] = 2.0 * f_w
    out["Bx"][:] = f_wx - f_w - f_x
    out["G1"][:] = G0
    return out


@dataclass(frozen=True)
class SlipPhaseResult:
    """One integrated slip phase (python-control style: arrays plus ``success``/``message``).

    Attributes
    ----------
    time : ndarray, shape (n,)
        s from the start of the phase.
    theta, xi2s, x_s, x2s : ndarray, shape (n,)
        Zero-dynamics states: rad, kg*m^2/s, m, kg*m/s.
    thetadot, xdot_s : ndarray, shape (n,)
        rad/s and m/s.
    normal_force : ndarray, shape (n,)
        ``F_n`` of the sliding foot, N.
    event : str
        The terminal event that ended the phase: one of :data:`SLIP_EVENTS`,
        ``"timeout"`` (``t_max`` reached) or ``"solver_failure"``; an invalid start
        is reported as the event it violates, with "invalid start" in the message.
    success : bool
        True if the step completed (``event == "step"``).
    message : str
        Human-readable outcome.
    """

    time: np.ndarray
    theta: np.ndarray
    xi2s: np.ndarray
    x_s: np.ndarray
    x2s: np.ndarray
    thetadot: np.ndarray
    xdot_s: np.ndarray
    normal_force: np.ndarray
    event: str
    success: bool
    message: str

    @property
    def end_state(self) -> np.ndarray:
        """``(theta, xi2s, x_s, x2s)`` at the end, shape (4,)."""
        return np.array([self.theta[-1], self.xi2s[-1], self.x_s[-1], self.x2s[-1]])

    @property
    def duration(self) -> float:
        """Phase duration, s."""
        return float(self.time[-1])


class SlipZeroDynamics:
    """Tabulated slip zero dynamics of one gait (model.md §4.3).

    Parameters
    ----------
    gait : Gait
        Virtual constraints of the slip phase.
    p : BipedParams
        Model parameters.
    mu : float
        Kinetic friction coefficient of the sliding contact.
    slip_sign : {+1, -1}, default +1
        Slip direction ``s`` (+1: the stance foot slides forward).
    n_grid : int, default 801
        Grid points over ``[theta+, theta-]``; the table extends 25 % beyond each end.
    """

    def __init__(self, gait: Gait, p: BipedParams, *, mu: float, slip_sign: float = 1.0, n_grid: int = 801):
        if slip_sign not in (1, -1, 1.0, -1.0):
            raise HzdError(f"slip_sign: expected +1 or -1, got {slip_sign!r}.")
        if not (np.isfinite(mu) and mu >= 0):
            raise HzdError(f"mu: expected a finite friction coefficient >= 0, got {mu!r}.")
        self.gait = gait
        self.params = p
        self.mu = float(mu)
        self.s = float(slip_sign)
        self.mass = p.total_mass
        self.weight = p.total_mass * p.gravity
        dth = gait.delta_theta
        lo, hi = sorted((gait.theta_plus - 0.25 * dth, gait.theta_minus + 0.25 * dth))
        n_total = int(np.ceil(1.5 * (n_grid - 1))) + 1
        th = np.linspace(lo, hi, n_total)
        terms = slip_terms(gait, p, th, mu=self.mu, slip_sign=self.s)
        det = terms["I"] * terms["k22"] - terms["D07"] * terms["k21"]
        inside = (th >= min(gait.theta_plus, gait.theta_minus)) & (th <= max(gait.theta_plus, gait.theta_minus))
        th_in = th[inside] if dth > 0 else th[inside][::-1]
        det_in = det[inside] if dth > 0 else det[inside][::-1]
        flips = np.nonzero(np.sign(det_in) != np.sign(det_in[0]))[0]
        #: First theta (from theta+) where det K changes sign: the slip ZD are singular there (None if regular).
        self.theta_singular = None if flips.size == 0 else float(th_in[flips[0]])
        self.grid = th
        self.terms_table = terms
        self._tab = UniformCubic(th, np.column_stack([terms[k] for k in _COLS]))
        self._x2s_rate = -self.mu * self.s * self.weight
        self._last_key = None
        self._last = None

    # ------------------------------------------------------------ conversions
    def rates(self, theta: float, xi2s: float, x2s: float) -> tuple[float, float]:
        """``(thetadot, xdot_s)`` from the zero-dynamics momenta (rad/s, m/s)."""
        v, _ = self._tab(float(theta))
        I, D07, k21, k22 = v[0], v[1], v[2], v[3]
        det = I * k22 - D07 * k21
        return (k22 * xi2s - D07 * x2s) / det, (-k21 * xi2s + I * x2s) / det

    def momenta(self, theta: float, thetadot: float, xdot_s: float) -> tuple[float, float]:
        """``(xi2s, x2s)`` from the rates on ``Z_s`` (kg*m^2/s, kg*m/s)."""
        v, _ = self._tab(float(theta))
        return v[0] * thetadot + v[1] * xdot_s, v[2] * thetadot + v[3] * xdot_s

    def full_state(self, theta: float, thetadot: float, x_s: float, xdot_s: float):
        """``(q, qdot)`` of the 9-DOF model on ``Z_s`` (``y_s = 0``)."""
        q = np.zeros(9)
        qd = np.zeros(9)
        q[:7] = self.gait.q(theta)
        q[7] = x_s
        qd[:7] = self.gait.dq(theta) * thetadot
        qd[7] = xdot_s
        return q, qd

    def state_from_full(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Zero-dynamics coordinates ``(theta, xi2s, x_s, x2s)`` of any 9-DOF state (Eq. 23).

        Parameters
        ----------
        q, qdot : ndarray, shape (9,)
            Extended coordinates and rates (rad, m; rad/s, m/s).

        Returns
        -------
        ndarray, shape (4,)
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        D = _m.mass_matrix(q, self.params)
        xi2s = D[0, :8] @ qdot[:8]
        x2s = (D[7, :8] + self.mu * self.s * D[8, :8]) @ qdot[:8]
        return np.array([self.gait.theta_of(q[:7]), xi2s, q[7], x2s])

    # -------------------------------------------------------------------- RHS
    def _eval(self, x):
        th, xi2s, _, x2s = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        key = (th, xi2s, x2s)
        if key == self._last_key:
            return self._last
        v, dv = self._tab(th)
        I, D07, k21, k22, A, Bx, G1, Px, Py = v
        det = I * k22 - D07 * k21
        thd = (k22 * xi2s - D07 * x2s) / det
        xd = (-k21 * xi2s + I * x2s) / det
        xi_dot = 0.5 * A * thd * thd + Bx * thd * xd - G1
        self._last_key = key
        self._last = (v, dv, det, thd, xd, xi_dot)
        return self._last

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """Tabulated right-hand side for ``solve_ivp``; ``x = (theta, xi2s, x_s, x2s)``."""
        _, _, _, thd, xd, xi_dot = self._eval(x)
        return np.array([thd, xi_dot, xd, self._x2s_rate])

    def normal_force(self, x: np.ndarray) -> float:
        """``F_n`` on the sliding foot (N) at the zero-dynamics state ``x``."""
        v, dv, det, thd, xd, xi_dot = self._eval(x)
        D07, k22 = v[1], v[3]
        # K [thdd; xdd] = [xi_dot; x2s_dot] - K'(theta) thetadot [thd; xd]
        r1 = xi_dot - (dv[0] * thd + dv[1] * xd) * thd
        r2 = self._x2s_rate - (dv[2] * thd + dv[3] * xd) * thd
        thdd = (k22 * r1 - D07 * r2) / det
        Py, dPy = v[8], dv[8]
        return float(dPy * thd * thd + Py * thdd + self.weight)

    def rhs_direct(self, t: float, x: np.ndarray) -> np.ndarray:
        """Right-hand side from the model at every call (reference; slow)."""
        th, xi2s, _, x2s = x
        d = slip_terms(self.gait, self.params, th, mu=self.mu, slip_sign=self.s)
        d = {k: float(v[0]) for k, v in d.items()}
        det = d["I"] * d["k22"] - d["D07"] * d["k21"]
        thd = (d["k22"] * xi2s - d["D07"] * x2s) / det
        xd = (-d["k21"] * xi2s + d["I"] * x2s) / det
        return np.array([thd, 0.5 * d["A"] * thd * thd + d["Bx"] * thd * xd - d["G1"], xd, self._x2s_rate])

    # -------------------------------------------------------------- integrate
    def integrate(
        self,
        x0: np.ndarray,
        *,
        t_max: float = 3.0,
        rtol: float = 1e-10,
        atol: float | None = None,
        max_step: float = np.inf,
        dense_points: int = 0,
    ) -> SlipPhaseResult:
        """Integrate one slip phase from ``x0 = (theta, xi2s, x_s, x2s)`` to its first terminal event.

        Parameters
        ----------
        x0 : ndarray, shape (4,)
            Initial state (rad, kg*m^2/s, m, kg*m/s).
        t_max : float, default 3.0
            Longest phase, s ("timeout" after it).
        rtol : float, default 1e-10
            Relative tolerance of DOP853.
        atol : float, optional
            Absolute tolerances; default scaled to the state (1e-12 rad, m; 1e-10 momenta).
        max_step : float, default inf
            Largest time step, s.
        dense_points : int, default 0
            If > 0, return this many evenly spaced samples instead of the solver steps.

        Returns
        -------
        SlipPhaseResult
        """
        x0 = np.asarray(x0, dtype=float).reshape(4)
        g = self.gait
        fwd = 1.0 if g.delta_theta > 0 else -1.0
        thd0, xd0 = self.rates(x0[0], x0[1], x0[3])
        fn0 = self.normal_force(x0)
        frictionless = self.mu == 0.0  # no friction: the foot may slide either way, there is no stick
        if fwd * thd0 <= 0 or (self.s * xd0 <= 0 and not frictionless) or fn0 <= 0:
            why = ("thetadot has the falling-back sign" if fwd * thd0 <= 0 else
                   "the foot does not slide in the direction s" if self.s * xd0 <= 0 else
                   f"F_n = {fn0:.4g} N <= 0")
            ev = "fall_back" if fwd * thd0 <= 0 else "stick" if self.s * xd0 <= 0 else "lift_off"
            return SlipPhaseResult(np.zeros(1), x0[:1].copy(), x0[1:2].copy(), x0[2:3].copy(), x0[3:4].copy(),
                                   np.array([thd0]), np.array([xd0]), np.array([fn0]), ev, False,
                                   f"invalid start of the slip phase: {why}")

        def ev_step(t, x):
            return x[0] - g.theta_minus
        ev_step.terminal = True
        ev_step.direction = fwd

        def ev_fall(t, x):
            return self._eval(x)[3]
        ev_fall.terminal = True
        ev_fall.direction = -fwd

        def ev_stick(t, x):
            return 1.0 if frictionless else self._eval(x)[4]
        ev_stick.terminal = True
        ev_stick.direction = -self.s

        def ev_lift(t, x):
            return self.normal_force(x)
        ev_lift.terminal = True
        ev_lift.direction = -1.0

        th_sing = self.theta_singular

        def ev_sing(t, x):
            return 1.0 if th_sing is None else x[0] - th_sing
        ev_sing.terminal = True
        ev_sing.direction = fwd

        if atol is None:
            atol = np.array([1e-12, 1e-10, 1e-12, 1e-10])
        sol = solve_ivp(self.rhs, (0.0, t_max), x0, method="DOP853", rtol=rtol, atol=atol,
                        events=(ev_step, ev_fall, ev_stick, ev_lift, ev_sing), dense_output=dense_points > 0,
                        max_step=max_step)
        event = "timeout"
        if sol.status == -1:  # the step size collapsed (stiff near det K = 0 or a crossing of it)
            event = "solver_failure"
        for name, te in zip(SLIP_EVENTS, sol.t_events or ()):
            if te.size:
                event = name
        if dense_points > 0:
            t = np.linspace(0.0, sol.t[-1], dense_points)
            X = sol.sol(t)
            X[:, -1] = sol.y[:, -1]
        else:
            t, X = sol.t, sol.y
        rates = np.array([self.rates(X[0, i], X[1, i], X[3, i]) for i in range(t.size)])
        fn = np.array([self.normal_force(X[:, i]) for i in range(t.size)])
        messages = {
            "step": "slip phase completed the step (theta reached theta-)",
            "fall_back": "thetadot reached 0 during the slip: the walker falls back",
            "stick": "the slip stopped (xdot_s = 0): stick test",
            "lift_off": "F_n reached 0: the sliding foot would leave the floor",
            "singular": f"the slip reached theta = {th_sing} rad where det K = 0 (singular slip zero dynamics)",
            "timeout": f"no event within t_max = {t_max} s",
            "solver_failure": f"the integration stopped: {sol.message}",
        }
        return SlipPhaseResult(t, X[0], X[1], X[2], X[3], rates[:, 0], rates[:, 1], fn, event, event == "step",
                               messages[event])
