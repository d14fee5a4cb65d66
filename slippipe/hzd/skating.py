"""The skating gait: a periodic slip gait S3(alpha_k) -> H_s^s -> S3(alpha_k) (paper Sec. 4.3, 5, Fig. 11a).

Every step is a slip phase of the 4-D zero dynamics; the touching-down foot
slides too (leading "slide"), with six impulsive joint torques keeping the
state on ``Z_s`` (hybrid invariance, Eq. 29). With the section just after the
impact (``x_s = 0``, Eq. 30) the return map acts on ``(xi2s, x2s)``. Two facts
shape it:

- a sliding impact keeps ``x2s = M (xdot_com + mu s ydot_com)`` (the impulses
  obey ``dF_x = -mu s dF_n``) and ``xi2s`` (angular momentum about the
  contact point), and during the phase ``x2s_dot = -mu s M g``. So with
  ``mu > 0`` a forward slip (``s = +1``) loses ``mu M g T`` of ``x2s`` every
  step and has no fixed point: sustained forward sliding needs ``mu = 0`` or
  a foot sliding backward (``s = -1``, friction propels);
- with ``mu = 0`` ``x2s`` is conserved: the fixed points form a family
  parametrized by ``x2s`` (one multiplier is exactly 1), and the map of
  ``xi2s`` at given ``x2s`` decides stability.

The first point holds for either sign ``s``: over one step ``x2s`` changes by
``-mu s M g T_step`` and the impact keeps it, so a gait that slides in one
direction during the whole step has no fixed point for any ``mu > 0`` (the
horizontal impulse balance of a period, ``sum F_x = -mu s sum F_n = -mu s M g T``,
cannot vanish). :func:`skating_fixed_point` refuses that case with the reason.
A periodic slip gait with friction needs the slip to stop within the step:
with ``mu_static`` the slip phase may end in a stick, the step goes on in S1 on
the same constraints (static friction checked), and the next touchdown slides
again (paper Sec. 5: "both slipping and walking gaits"). Its return map is
effectively one-dimensional (the state after a stick is ``xi2`` alone), so one
multiplier is 0 and the other decides stability.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

from ..model import BipedParams
from .gait import Gait, HzdError
from .impacts import impact_on_surface
from .nonslip import NonslipZeroDynamics
from .slip import SlipZeroDynamics

__all__ = ["SkatingResult", "skating_step", "skating_fixed_point"]


@dataclass(frozen=True)
class SkatingResult:
    """Periodic skating orbit (python-control style).

    Attributes
    ----------
    fixed_point : ndarray, shape (2,)
        ``(xi2s+, x2s+)`` just after the impact (kg*m^2/s, kg*m/s); NaN if not found.
    jacobian : ndarray, shape (2, 2)
        Derivative of the return map at the fixed point (central differences).
    multipliers : ndarray, shape (2,)
        Its eigenvalues.
    stable : bool
        Every multiplier with a modulus < 1, except the exactly neutral ``x2s``
        direction when ``mu = 0`` (then the ``xi2s`` multiplier decides).
    step_time : float
        Duration of the periodic step, s.
    slip_distance : float
        ``x_s`` at the end of the step, m.
    n_iter : int
    success : bool
    message : str
    """

    fixed_point: np.ndarray
    jacobian: np.ndarray
    multipliers: np.ndarray
    stable: bool
    step_time: float
    slip_distance: float
    n_iter: int
    success: bool
    message: str


def skating_step(szd: SlipZeroDynamics, state: np.ndarray, p: BipedParams, *, mu_static: float | None = None,
                 nonslip: NonslipZeroDynamics | None = None):
    """One skating step: slip phase from ``(theta+, xi2s, 0, x2s)`` then a sliding touchdown.

    Parameters
    ----------
    szd : SlipZeroDynamics
        Slip zero dynamics of the skating gait.
    state : ndarray, shape (2,)
        ``(xi2s+, x2s+)`` after the previous impact.
    p : BipedParams
        Model parameters.
    mu_static : float, optional
        Static friction after the slip stops. None (default): the foot must slide until the
        touchdown (a stick ends the step in failure). Otherwise the stick test
        ``|F_x| <= mu_static F_n`` is applied, the step goes on in S1 on the same constraints
        (every sample checked against ``mu_static`` and ``F_n > 0``) and ends in a sliding touchdown.
    nonslip : NonslipZeroDynamics, optional
        Non-slip tables of the gait (built if needed).

    Returns
    -------
    next_state : ndarray, shape (2,) or None
        ``(xi2s+, x2s+)`` after this step's impact; None if the step failed.
    phase : SlipPhaseResult
    message : str
    """
    g = szd.gait
    x0 = np.array([g.theta_plus, state[0], 0.0, state[1]])
    res = szd.integrate(x0)
    if res.event == "stick" and mu_static is not None:
        nzd = NonslipZeroDynamics(g, p) if nonslip is None else nonslip
        th_st, thd_st = float(res.theta[-1]), float(res.thetadot[-1])
        z0 = 0.5 * (nzd.terms(th_st)[0] * thd_st) ** 2
        fx, fn = nzd.ground_reaction(th_st, z0)
        if fn <= 0 or abs(fx) > mu_static * fn:
            return None, res, (f"the slip stops at t = {res.duration:.4g} s but the foot fails the stick test "
                               f"(|F_x|/F_n = {abs(fx) / max(fn, 1e-9):.3g} > mu_static = {mu_static:.3g})")
        done, th_end, z_end = nzd.phase_end(z0, th_st)
        if not done:
            return None, res, f"after the stick: thetadot reaches 0 at theta = {th_end:.4f} rad (falls back)"
        th = np.linspace(th_st, g.theta_minus, 200)
        fx, fn = nzd.ground_reaction(th, nzd.zeta_from(th, th_st, z0))
        if np.any(fn[:-1] <= 0) or np.any(np.abs(fx) > mu_static * fn):
            return None, res, (f"after the stick: F_n > 0 or |F_x| <= mu_static F_n fails (min F_n {fn.min():.4g} N, "
                               f"max |F_x|/F_n {np.max(np.abs(fx) / np.maximum(fn, 1e-9)):.3g})")
        thd_e = np.sign(g.delta_theta) * np.sqrt(2.0 * z_end) / abs(nzd.I_minus)
        q = np.zeros(9)
        qd = np.zeros(9)
        q[:7] = g.q(g.theta_minus)
        q[7] = float(res.x_s[-1])
        qd[:7] = g.dq(g.theta_minus) * thd_e
    elif res.event != "step":
        return None, res, f"slip phase ended by {res.event}: {res.message}"
    else:
        th, xi2s, xs, x2s = res.end_state
        thd, xd = szd.rates(th, xi2s, x2s)
        q, qd = szd.full_state(th, thd, xs, xd)
    imp = impact_on_surface(q, qd, g, p, mu=szd.mu, leading="slide")
    if not imp.valid:
        return None, res, f"touchdown: {imp.message}"
    if szd.mu > 0 and imp.impact.slip_sign[1] != szd.s:
        return None, res, f"the new foot slides with s = {imp.impact.slip_sign[1]:+.0f}, not {szd.s:+.0f}"
    q_plus = imp.q_plus.copy()
    q_plus[7] = 0.0
    z = szd.state_from_full(q_plus, imp.qdot_plus)
    return np.array([z[1], z[3]]), res, "ok"


def skating_fixed_point(gait: Gait, p: BipedParams, *, mu: float, slip_sign: float = 1.0,
                        guess: np.ndarray, tol: float = 1e-9, max_iter: int = 20,
                        szd: SlipZeroDynamics | None = None, mu_static: float | None = None) -> SkatingResult:
    """Fixed point of the skating return map by Newton's method (finite-difference Jacobian).

    Parameters
    ----------
    gait : Gait
        Skating gait; its positions should be periodic (``alpha_0 = H0 T q-``).
    p : BipedParams
        Model parameters.
    mu : float
        Kinetic friction of the ice/floor.
    slip_sign : {+1, -1}, default +1
        Slip direction.
    guess : ndarray, shape (2,)
        Start ``(xi2s+, x2s+)``; with ``mu = 0`` its ``x2s`` selects the member of the family.
    tol : float, default 1e-9
        Relative tolerance on the residual.
    max_iter : int, default 20
    szd : SlipZeroDynamics, optional
        Tables (built if omitted).
    mu_static : float, optional
        Static friction after a stop: the slip may end within the step (:func:`skating_step`).
        Without it and with ``mu > 0`` there is no periodic orbit and the result says why.

    Returns
    -------
    SkatingResult
    """
    nan2 = np.full(2, np.nan)
    if mu > 0 and mu_static is None:
        return SkatingResult(nan2, np.full((2, 2), np.nan), nan2, False, np.nan, np.nan, 0, False,
                             f"no periodic orbit can slide in one direction through the whole step with mu = {mu:g} "
                             "> 0: x2s changes by -mu s M g T_step each step and the sliding impact keeps it "
                             "(horizontal impulse of a period -mu s M g T != 0); give mu_static to let the slip "
                             "stop within the step")
    szd = SlipZeroDynamics(gait, p, mu=mu, slip_sign=slip_sign) if szd is None else szd
    nzd = NonslipZeroDynamics(gait, p) if mu_static is not None else None
    x = np.asarray(guess, dtype=float).copy()
    neutral = mu == 0.0 and mu_static is None

    def F(v):
        nxt, _, msg = skating_step(szd, v, p, mu_static=mu_static, nonslip=nzd)
        if nxt is None:
            raise HzdError(msg)
        return nxt

    try:
        for it in range(1, max_iter + 1):
            fx = F(x)
            r = fx - x
            if abs(r[0]) <= tol * abs(x[0]) and (neutral or abs(r[1]) <= tol * max(abs(x[1]), 1.0)):
                break
            h = 1e-6 * np.maximum(np.abs(x), 1.0)
            J = np.column_stack([(F(x + h[j] * e) - F(x - h[j] * e)) / (2 * h[j]) for j, e in enumerate(np.eye(2))])
            if neutral:  # x2s conserved: solve for xi2s at fixed x2s
                x[0] -= r[0] / (J[0, 0] - 1.0)
            else:
                x -= np.linalg.solve(J - np.eye(2), r)
        else:
            return SkatingResult(nan2, np.full((2, 2), np.nan), nan2, False, np.nan, np.nan, max_iter, False,
                                 f"Newton did not converge in {max_iter} iterations (residual {r})")
    except (HzdError, np.linalg.LinAlgError) as e:
        return SkatingResult(nan2, np.full((2, 2), np.nan), nan2, False, np.nan, np.nan, 0, False,
                             f"no periodic skating orbit from the guess: {e}")
    h = 1e-6 * np.maximum(np.abs(x), 1.0)
    J = np.column_stack([(F(x + h[j] * e) - F(x - h[j] * e)) / (2 * h[j]) for j, e in enumerate(np.eye(2))])
    ev = np.linalg.eigvals(J)
    if neutral:
        stable = bool(abs(J[0, 0]) < 1.0)
    else:
        stable = bool(np.all(np.abs(ev) < 1.0))
    _, res, _ = skating_step(szd, x, p, mu_static=mu_static, nonslip=nzd)
    step_time = float(res.duration)
    if res.event == "stick":  # + the non-slip rest of the step, t = integral dtheta / thetadot
        th_st, thd_st = float(res.theta[-1]), float(res.thetadot[-1])
        z0 = 0.5 * (nzd.terms(th_st)[0] * thd_st) ** 2
        th = np.linspace(th_st, gait.theta_minus, 2001)
        thd = np.sqrt(2.0 * np.maximum(nzd.zeta_from(th, th_st, z0), 1e-300)) / np.abs(nzd.terms(th)[0])
        step_time += float(trapezoid(1.0 / thd, th) * np.sign(gait.delta_theta))
    return SkatingResult(x, J, ev, stable, step_time, float(res.x_s[-1]), it, True,
                         f"periodic skating orbit: multipliers {np.round(ev, 6)}"
                         + (" (mu = 0: x2s is conserved, the xi2s multiplier decides)" if neutral else ""))
