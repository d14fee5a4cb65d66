"""Restricted Poincaré map of periodic non-slip walking, its fixed point and invariant region (paper Eq. 33, 35-37).

With the section just before heel strike and ``zeta = xi2^2 / 2``
(model.md §4.2, Eq. 36 with the absolute value):

    xi2+ = delta xi2- + beta_b,      rho(zeta-) = (delta^2 zeta- - V-) / F-     (beta_b = 0)
    zeta* = V- / (delta^2 - F-),     d rho / d xi2 (xi2*) = delta^2 / F-,
    stable iff |delta^2 / F-| < 1;   exists iff zeta* > 0 and delta^2 zeta* > V_max;
    R = {zeta- : delta^2 zeta- > V_max}  (Eq. 37: every step from R completes).

``delta`` comes from one impact of the model at the gait's end state with
hybrid-invariant impulsive torques; since internal torques do not change the
angular momentum about the new contact point, ``delta`` does not depend on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

from .. import model as _m
from ..model import BipedParams
from .gait import Gait, HzdError
from .impacts import impact_on_surface
from .nonslip import NonslipZeroDynamics

__all__ = ["PoincareResult", "poincare_map", "xi2_after_impact", "friction_summary"]


def friction_summary(fx, fn) -> tuple[float, float]:
    """``(min F_n, max |F_x| / F_n over the samples with F_n > 0)`` of a stance (N, 1; ``inf`` without such samples)."""
    fx = np.asarray(fx, dtype=float)
    fn = np.asarray(fn, dtype=float)
    pos = fn > 0
    ratio = float(np.max(np.abs(fx[pos]) / fn[pos])) if np.any(pos) else float("inf")
    return float(np.min(fn)), ratio


def xi2_after_impact(q_plus: np.ndarray, qdot_plus: np.ndarray, p: BipedParams) -> float:
    """``xi2+ = D[0, :7](q+) qdot_a+`` (paper Eq. 33), kg*m^2/s, for a sticking new stance foot."""
    D = _m.mass_matrix(np.asarray(q_plus, dtype=float), p)
    return float(D[0, :7] @ np.asarray(qdot_plus, dtype=float)[:7])


@dataclass(frozen=True)
class PoincareResult:
    """Restricted Poincaré map of a periodic gait (python-control style result).

    Attributes
    ----------
    delta : float
        ``xi2+ / xi2-`` of the heel strike (dimensionless).
    F_minus : float
        Integrating factor at ``theta-``.
    V_minus, V_max : float
        Potential at ``theta-`` and its maximum over the phase, kg^2*m^4/s^2.
    fixed_point_zeta : float
        ``zeta*`` (kg^2*m^4/s^2), NaN if ``delta^2 = F-``.
    fixed_point_xi2 : float
        ``xi2*`` (kg*m^2/s) with the walking sign, NaN if no fixed point exists.
    multiplier : float
        ``d rho / d xi2`` at the fixed point, ``delta^2 / F-``.
    stable : bool
        ``|multiplier| < 1`` and the fixed point exists.
    exists : bool
        ``zeta* > 0`` and ``delta^2 zeta* > V_max``.
    invariant_region_zeta_min : float
        ``V_max / delta^2``: R = {zeta- > this} (kg^2*m^4/s^2).
    fixed_point_thetadot : float
        ``thetadot-`` at the fixed point, rad/s.
    step_time : float
        Duration of the fixed-point step, s (NaN without fixed point).
    grf_ok : bool
        ``F_n > 0`` and ``|F_x| <= mu F_n`` along the fixed-point step.
    tau_gain : ndarray, shape (6,)
        Impulsive torques per rad/s of ``thetadot-`` used at the heel strike, N*m*s.
    eta_plus : float
        ``max |eta1+|, |eta2+|`` after the heel strike (rad, rad/s per rad/s).
    success : bool
        ``exists and stable and grf_ok``.
    message : str
    model : {"impact", "double stance"}, default "impact"
        The map: the paper's, with the double stance replaced by the heel-strike impact, or the map
        through the recorded double stance (:func:`.double_stance.poincare_map_ds`).
    invariant_region_zeta_max : float, default inf
        Upper bound of the admissible ``zeta-`` (kg^2*m^4/s^2; the double-stance map's force checks).
    double_stance : str, default ""
        Recorded double stance of the map (``model = "double stance"``).
    theta_start : float, default NaN
        Phase variable where the fixed point's single stance starts, rad: ``theta+`` of the gait for the
        impact map, the simulated toe-off ``c q_exit`` for the map through the double stance (the
        predicted portrait starts here).
    xi2_start : float, default NaN
        ``xi2`` at ``theta_start`` on the fixed point's orbit, kg*m^2/s.
    min_fn : float, default NaN
        Least normal force of the fixed point's single stance, N (the model's ``F_n`` on the constraints).
    max_friction_ratio : float, default NaN
        Largest ``|F_x| / F_n`` of that single stance over the samples with ``F_n > 0`` (1; ``inf`` if none).
    friction_mu : float, default NaN
        The friction coefficient the force check assumed (``grf_ok``).
    double_stance_pinned : bool, default False
        The map's double stance ran validate's pinned law (both feet's measured forces, ``DoubleStance.forces``).
    double_stance_note : str, default ""
        Which recorded double stance the map went through, and why (:func:`.trial_model.double_stance_for_map`).
    """

    delta: float
    F_minus: float
    V_minus: float
    V_max: float
    fixed_point_zeta: float
    fixed_point_xi2: float
    multiplier: float
    stable: bool
    exists: bool
    invariant_region_zeta_min: float
    fixed_point_thetadot: float
    step_time: float
    grf_ok: bool
    tau_gain: np.ndarray
    eta_plus: float
    success: bool
    message: str
    model: str = "impact"
    invariant_region_zeta_max: float = float("inf")
    double_stance: str = ""
    theta_start: float = float("nan")
    xi2_start: float = float("nan")
    min_fn: float = float("nan")
    max_friction_ratio: float = float("nan")
    friction_mu: float = float("nan")
    double_stance_pinned: bool = False
    double_stance_note: str = ""

    def _impact_model_only(self, what):
        if self.model != "impact":
            raise HzdError(f"{what}: the closed-form map is the impact model's; this result is the map through "
                           f"the double stance {self.double_stance!r} (slippipe.hzd.double_stance).")

    def rho(self, zeta):
        """``rho(zeta-) = (delta^2 zeta- - V-) / F-`` (kg^2*m^4/s^2); the impact model only."""
        self._impact_model_only("rho")
        return (self.delta**2 * np.asarray(zeta, dtype=float) - self.V_minus) / self.F_minus

    def rho_xi2(self, xi2, beta_b: float = 0.0):
        """The map in ``xi2``: ``xi2-_next = sign * sqrt(2 rho)``, with an optional ``beta_b`` (NaN if the step fails)."""
        self._impact_model_only("rho_xi2")
        xi2 = np.asarray(xi2, dtype=float)
        xp = self.delta * xi2 + beta_b
        z = (0.5 * xp**2 - self.V_minus) / self.F_minus
        ok = (0.5 * xp**2 > self.V_max) & (np.sign(xp) == np.sign(xi2))
        with np.errstate(invalid="ignore"):
            return np.where(ok & (z > 0), np.sign(xi2) * np.sqrt(2.0 * np.maximum(z, 0.0)), np.nan)


def poincare_map(
    gait: Gait,
    p: BipedParams,
    *,
    mu: float,
    mu_s: float | None = None,
    zd: NonslipZeroDynamics | None = None,
    tau_gain: np.ndarray | None = None,
    trailing: str = "free",
) -> PoincareResult:
    """Restricted Poincaré map of the periodic gait ``gait -> heel strike -> gait`` (Eq. 35-37).

    Parameters
    ----------
    gait : Gait
        Virtual constraints (should be hybrid invariant, see :func:`~.impacts.hybrid_invariant_gait`).
    p : BipedParams
        Model parameters.
    mu : float
        Floor friction coefficient (impact outcome and the GRF check).
    mu_s : float, optional
        Static coefficient; default ``mu``.
    zd : NonslipZeroDynamics, optional
        Tables of ``gait`` (built if omitted).
    tau_gain : ndarray, shape (6,), optional
        Impulsive torques per rad/s of ``thetadot-``; default: all six solved for ``eta2+ = 0``.
    trailing : {"free", "auto", "stick", "slide"}, default "free"
        Outcome of the trailing foot at heel strike (``"auto"``: the model's 2-row/4-row rule,
        then an immediate toe-off).

    Returns
    -------
    PoincareResult
    """
    zd = NonslipZeroDynamics(gait, p) if zd is None else zd
    mu_s = mu if mu_s is None else mu_s
    q_m = np.zeros(9)
    q_m[:7] = gait.q(gait.theta_minus)
    w = np.zeros(9)
    w[:7] = gait.dq(gait.theta_minus)
    sign = float(np.sign(gait.delta_theta))
    w *= sign  # unit forward thetadot
    imp = impact_on_surface(q_m, w, gait, p, mu=mu, mu_s=mu_s, leading="stick",
                            tau_imp=None if tau_gain is None else np.asarray(tau_gain) * sign, trailing=trailing)
    if not imp.valid:
        raise HzdError(f"gait {gait.name!r}: the heel strike is not a valid sticking impact: {imp.message}")
    xi2_m = zd.I_minus * sign
    delta = xi2_after_impact(imp.q_plus, imp.qdot_plus, p) / xi2_m
    d2 = delta**2
    F, V, Vmax = zd.F_minus, zd.V_minus, zd.V_max
    z_star = V / (d2 - F) if d2 != F else np.nan
    exists = bool(np.isfinite(z_star) and z_star > 0 and d2 * z_star > Vmax)
    mult = d2 / F
    stable = bool(exists and abs(mult) < 1.0)
    xi2_sign = float(np.sign(zd.I_minus) * sign)
    xi2_star = xi2_sign * np.sqrt(2 * z_star) if exists else np.nan
    thd = xi2_star / zd.I_minus if exists else np.nan
    step_time = np.nan
    grf_ok = False
    fn_min = ratio = np.nan
    msgs = []
    if exists:
        th = zd.table.theta
        z = (d2 * z_star - zd.table.V) / zd.table.F
        thdot = np.sqrt(2 * z) / np.abs(zd.table.I)
        step_time = float(trapezoid(1.0 / thdot, th) * sign)
        fx, fn = zd.ground_reaction(th, z)
        grf_ok = bool(np.all(fn > 0) and np.all(np.abs(fx) <= mu_s * fn))
        fn_min, ratio = friction_summary(fx, fn)
        if not grf_ok:
            msgs.append(f"the fixed-point step violates F_n > 0 or the friction cone (min F_n {fn_min:.4g} N, "
                        f"max |F_x|/F_n {ratio:.3g} where F_n > 0, vs mu {mu_s:.3g})")
    else:
        msgs.append("no admissible fixed point (zeta* <= 0 or delta^2 zeta* <= V_max)")
    if exists and not stable:
        msgs.append(f"the fixed point is unstable (|d rho/d xi2| = {abs(mult):.4g} >= 1)")
    eta = float(max(np.abs(imp.eta1).max(), np.abs(imp.eta2).max()))
    return PoincareResult(
        delta=float(delta), F_minus=F, V_minus=V, V_max=Vmax, fixed_point_zeta=float(z_star),
        fixed_point_xi2=float(xi2_star), multiplier=float(mult), stable=stable, exists=exists,
        invariant_region_zeta_min=float(Vmax / d2), fixed_point_thetadot=float(thd), step_time=step_time,
        grf_ok=grf_ok, tau_gain=imp.tau_imp * sign, eta_plus=eta, success=bool(exists and stable and grf_ok),
        message="; ".join(msgs) if msgs else "stable period-one gait",
        theta_start=float(gait.theta_plus), xi2_start=float(delta * xi2_star) if exists else np.nan,
        min_fn=float(fn_min), max_friction_ratio=float(ratio), friction_mu=float(mu_s),
    )
