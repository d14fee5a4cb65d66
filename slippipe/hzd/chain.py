"""The slip-recovery chain and its composite map rho_s (paper Eq. 28-34, model.md §4.4).

    S1(alpha_n) --H_n^s--> S3(alpha_s) --H_s^n--> S1(alpha_r) --H_n^n--> S1(alpha_n)

    rho_s = Phi_{alpha_n} o delta_n^n o Phi_{alpha_r} o delta_s^n o Psi_s o delta_n^s

(the first map applied is the slip impact ``delta_n^s``; the paper's Eq. 34
misprints it as ``delta_s^n``). Every impact is applied to the full state on
the surface with hybrid-invariant impulsive torques (all six joints), and the
zero-dynamics state after it is read with the model's ``D`` (Eq. 30, 32, 33):
``xi2 = D[0, :7] qdot`` after a sticking touchdown; ``(xi2s, x2s)`` of Eq. 23
after a sliding one, with ``x_s`` reset to 0 (Eq. 30). The non-slip phases use
the closed form (model.md §4.1), the slip phase the 4-D integration with
events (:mod:`.slip`). If the slip stops (``xdot_s = 0``) and the foot passes
the stick test, the slip phase continues without slip on the same ``alpha_s``.

Verdict (model.md §4.4): success when (i) no phase reaches ``thetadot = 0``,
(ii) every impact is a valid outcome of the model and every non-slip phase
keeps ``F_n > 0`` and ``|F_x| <= mu F_n``, and (iii) the final ``zeta-`` lies
in the invariant region R of the normal gait (which must have a stable
fixed point). Otherwise the first failing phase and its event are reported.

The paper's ``b_n`` (Eq. 7, "a constant vector related to M") is modelled as
a velocity jump along the recovery surface at ``H_s^n``,
``b_n = q'_r(theta+) beta_b / I_r(theta+)``, so ``xi2+ = D_a (Delta qdot^- ) + beta_b``
(Eq. 32). Joint impulses alone cannot produce it (they do not change the
angular momentum about the contact point); ``beta_b`` stands for an external
angular impulse (e.g. the trailing foot's push-off).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model import BipedParams
from .gait import Gait, HzdError
from .impacts import impact_on_surface
from .nonslip import NonslipZeroDynamics
from .poincare import PoincareResult, poincare_map, xi2_after_impact
from .slip import SlipZeroDynamics

__all__ = ["PhaseRecord", "RecoveryResult", "RecoveryChain", "FAILURE_EVENTS", "PHASES"]

#: Phase names of the chain, in order.
PHASES = ("slip_impact", "slip", "recovery_impact", "recovery", "normal_impact", "normal", "region")
#: Events that can end a chain in failure.
FAILURE_EVENTS = ("fall_back", "lift_off", "friction", "invalid_impact", "reverse_slip", "timeout",
                  "singular", "solver_failure", "outside_region", "unstable_gait")


@dataclass(frozen=True)
class PhaseRecord:
    """One phase (or impact) of a chain evaluation.

    Attributes
    ----------
    name : str
        One of :data:`PHASES`.
    domain : str
        ``"S1"``, ``"S3"``, ``"S3+S1"`` (slip that stuck) or ``"impact"``.
    gait : str
        Gait label.
    event : str
        ``"step"`` (completed), ``"ok"`` (impact), or a failure event.
    success : bool
    theta, xi2, x_s : ndarray, shape (n,)
        Portrait samples: rad, kg*m^2/s (``xi2`` or ``xi2s``), m.
    time : ndarray, shape (n,)
        s from the start of the phase (NaN for closed-form phases sampled in theta).
    message : str
    """

    name: str
    domain: str
    gait: str
    event: str
    success: bool
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xi2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    message: str = ""


@dataclass(frozen=True)
class RecoveryResult:
    """Outcome of one slip-recovery chain (python-control style).

    Attributes
    ----------
    success : bool
        True if the recovery succeeded.
    verdict : str
        ``"success"`` or ``"failure"``.
    failure_phase, failure_event : str
        First failing phase (:data:`PHASES`) and its event (:data:`FAILURE_EVENTS`); "" on success.
    message : str
    xi2_minus : float
        Pre-slip ``xi2-`` (kg*m^2/s).
    beta_b : float
        ``D_a b_n`` of the recovery touchdown (kg*m^2/s).
    xi2_final : float
        ``rho_s(xi2-)``: ``xi2-`` at the end of the chain (kg*m^2/s), NaN if it failed before.
    zeta_final : float
        ``xi2_final^2 / 2`` (kg^2*m^4/s^2), NaN if the chain failed before the end.
    phases : tuple of PhaseRecord
    """

    success: bool
    verdict: str
    failure_phase: str
    failure_event: str
    message: str
    xi2_minus: float
    beta_b: float
    xi2_final: float
    zeta_final: float
    phases: tuple

    def portrait(self) -> dict[str, np.ndarray]:
        """Concatenated ``theta`` (rad), ``xi2`` (kg*m^2/s), ``x_s`` (m) of all phases, for Figs. 10-11."""
        parts = [ph for ph in self.phases if ph.theta.size]
        if not parts:
            return {"theta": np.zeros(0), "xi2": np.zeros(0), "x_s": np.zeros(0)}
        return {k: np.concatenate([getattr(ph, k) for ph in parts]) for k in ("theta", "xi2", "x_s")}


class RecoveryChain:
    """The recovery sequence of Eq. 28 with its tables, evaluated for many pre-slip states.

    Parameters
    ----------
    normal, slip, recovery : Gait
        ``alpha_n``, ``alpha_s``, ``alpha_r``.
    p : BipedParams
        Model parameters.
    mu_slip : float
        Kinetic friction of the slippery floor (slip impact and slip phase).
    mu_floor : float, default 0.8
        Friction of the dry floor: recovery and normal touchdowns and the
        friction cone of the non-slip phases.
    mu_slip_static : float, optional
        Static friction for the stick test at the end of a slip; default ``mu_slip``.
    slip_sign : {+1, -1}, default +1
        Direction of the slip (+1 forward).
    n_grid : int, default 801
        Table size of every phase.
    trailing : {"free", "auto"}, default "free"
        Trailing foot at every touchdown: "free" lifts off (paper Sec. 4); "auto" allows the
        model's 4-row impact when lifting off is impossible, followed at once by toe-off.
    """

    def __init__(self, normal: Gait, slip: Gait, recovery: Gait, p: BipedParams, *, mu_slip: float,
                 mu_floor: float = 0.8, mu_slip_static: float | None = None, slip_sign: float = 1.0,
                 n_grid: int = 801, trailing: str = "free"):
        self.normal, self.slip, self.recovery = normal, slip, recovery
        self.params = p
        self.mu_slip = float(mu_slip)
        self.mu_floor = float(mu_floor)
        self.mu_slip_static = self.mu_slip if mu_slip_static is None else float(mu_slip_static)
        self.slip_sign = float(slip_sign)
        if trailing not in ("free", "auto"):
            raise HzdError(f"trailing: expected 'free' or 'auto', got {trailing!r}.")
        self.trailing = trailing
        self.zd_normal = NonslipZeroDynamics(normal, p, n_grid=n_grid)
        self.zd_recovery = NonslipZeroDynamics(recovery, p, n_grid=n_grid)
        self.zd_slip_stick = NonslipZeroDynamics(slip, p, n_grid=n_grid)
        self.slip_zd = SlipZeroDynamics(slip, p, mu=self.mu_slip, slip_sign=self.slip_sign, n_grid=n_grid)
        self.periodic: PoincareResult = poincare_map(normal, p, mu=self.mu_floor, zd=self.zd_normal,
                                                     trailing=trailing)

    # --------------------------------------------------------------- helpers
    @staticmethod
    def _q9(q_a, x_s=0.0):
        q = np.zeros(9)
        q[:7] = q_a
        q[7] = x_s
        return q

    def _nonslip_phase(self, zd: NonslipZeroDynamics, name: str, theta0: float, zeta0: float, mu: float,
                       n_samples: int = 60):
        """Closed-form phase from (theta0, zeta0); returns (record, zeta_end or None)."""
        g = zd.gait
        done, th_end, z_end = zd.phase_end(zeta0, theta0)
        th = np.linspace(theta0, th_end, n_samples)
        z = np.maximum(zd.zeta_from(th, theta0, zeta0), 0.0)
        I = zd.terms(th)[0]
        sign = np.sign(g.delta_theta) * np.sign(I)
        xi2 = sign * np.sqrt(2 * z)
        rec = dict(theta=th, xi2=xi2, x_s=np.zeros_like(th), time=np.full_like(th, np.nan))
        fx, fn = zd.ground_reaction(th, z)
        if np.any(fn[:-1] <= 0):
            k = int(np.argmax(fn <= 0))
            return PhaseRecord(name, "S1", g.name, "lift_off", False,
                               message=f"F_n reaches 0 at theta = {th[k]:.4f} rad", **rec), None
        if np.any(np.abs(fx) > mu * fn):
            k = int(np.argmax(np.abs(fx) > mu * fn))
            return PhaseRecord(name, "S1", g.name, "friction", False,
                               message=f"|F_x|/F_n = {abs(fx[k]) / fn[k]:.3g} > mu = {mu:.3g} at theta = "
                                       f"{th[k]:.4f} rad (the stance foot would slip)", **rec), None
        if not done:
            return PhaseRecord(name, "S1", g.name, "fall_back", False,
                               message=f"thetadot reaches 0 at theta = {th_end:.4f} rad (falls back)", **rec), None
        return PhaseRecord(name, "S1", g.name, "step", True, message="step completed", **rec), z_end

    def _impact(self, name, q9, qd9, gait_to, *, mu, leading):
        imp = impact_on_surface(q9, qd9, gait_to, self.params, mu=mu, leading=leading, trailing=self.trailing)
        rec = PhaseRecord(name, "impact", gait_to.name, "ok" if imp.valid else "invalid_impact", imp.valid,
                          message=imp.message)
        return rec, imp

    def _fail(self, phases, rec, xi2_minus, beta_b):
        phases.append(rec)
        return RecoveryResult(False, "failure", rec.name, rec.event, f"{rec.name}: {rec.message}", float(xi2_minus),
                              float(beta_b), np.nan, np.nan, tuple(phases))

    # -------------------------------------------------------------- evaluate
    def evaluate(self, xi2_minus: float, *, beta_b: float = 0.0, dense: bool = True) -> RecoveryResult:
        """Run the chain from the pre-slip state ``xi2-`` of the normal gait.

        Parameters
        ----------
        xi2_minus : float
            ``xi2`` just before the slip impact, kg*m^2/s (walking sign; e.g.
            ``periodic.fixed_point_xi2``).
        beta_b : float, default 0.0
            ``D_a b_n`` added at the recovery touchdown, kg*m^2/s.
        dense : bool, default True
            Sample the slip phase on 80 points (else the solver's steps).

        Returns
        -------
        RecoveryResult
        """
        p = self.params
        phases: list[PhaseRecord] = []
        zn, zr = self.zd_normal, self.zd_recovery
        gn, gs, gr = self.normal, self.slip, self.recovery
        if not (self.periodic.exists and self.periodic.stable):
            return self._fail(phases, PhaseRecord("region", "S1", gn.name, "unstable_gait", False,
                                                  message=self.periodic.message), xi2_minus, beta_b)
        thd_m = float(xi2_minus) / zn.I_minus
        if thd_m * np.sign(gn.delta_theta) <= 0:
            raise HzdError(f"xi2_minus: {xi2_minus:.6g} kg*m^2/s has the falling-back sign for gait {gn.name!r}.")
        # 1. slip impact delta_n^s (Eq. 30)
        q9 = self._q9(gn.q(gn.theta_minus))
        qd9 = self._q9(gn.dq(gn.theta_minus) * thd_m)
        rec, imp = self._impact("slip_impact", q9, qd9, gs, mu=self.mu_slip, leading="slide")
        if not rec.success:
            return self._fail(phases, rec, xi2_minus, beta_b)
        if imp.impact.slip_sign[1] != self.slip_sign:
            return self._fail(phases, PhaseRecord("slip_impact", "impact", gs.name, "invalid_impact", False,
                                                  message=f"the foot slides with s = {imp.impact.slip_sign[1]:+.0f}, "
                                                          f"the chain expects {self.slip_sign:+.0f}"),
                              xi2_minus, beta_b)
        phases.append(rec)
        q_plus = imp.q_plus.copy()
        q_plus[7] = 0.0  # Eq. 30: x_s+ = 0
        x0 = self.slip_zd.state_from_full(q_plus, imp.qdot_plus)
        # 2. slip phase Psi_s (Eq. 31)
        res = self.slip_zd.integrate(x0, dense_points=80 if dense else 0)
        srec = dict(theta=res.theta, xi2=res.xi2s, x_s=res.x_s, time=res.time)
        if res.event in ("fall_back", "lift_off", "timeout", "singular", "solver_failure"):
            return self._fail(phases, PhaseRecord("slip", "S3", gs.name, res.event, False, message=res.message,
                                                  **srec), xi2_minus, beta_b)
        if res.event == "step":
            phases.append(PhaseRecord("slip", "S3", gs.name, "step", True, message=res.message, **srec))
            th_e, xi2s_e, xs_e, x2s_e = res.end_state
            thd_e, xd_e = self.slip_zd.rates(th_e, xi2s_e, x2s_e)
        else:  # stick: S1 on alpha_s from the stick point if the foot stays (static friction)
            th_st = float(res.theta[-1])
            thd_st = float(res.thetadot[-1])
            xs_e = float(res.x_s[-1])
            z0 = 0.5 * (self.zd_slip_stick.terms(th_st)[0] * thd_st) ** 2
            fx, fn = self.zd_slip_stick.ground_reaction(th_st, z0)
            if fn <= 0 or abs(fx) > self.mu_slip_static * fn:
                return self._fail(phases, PhaseRecord(
                    "slip", "S3", gs.name, "reverse_slip", False,
                    message=f"the slip stops at t = {res.duration:.4f} s but the foot fails the stick test "
                            f"(|F_x|/F_n = {abs(fx) / max(fn, 1e-9):.3g} > mu_s = {self.mu_slip_static:.3g}); "
                            "a reversed slip is not modelled", **srec), xi2_minus, beta_b)
            st_rec, z_end = self._nonslip_phase(self.zd_slip_stick, "slip", th_st, z0, self.mu_slip_static)
            merged = dict(theta=np.concatenate([res.theta, st_rec.theta]),
                          xi2=np.concatenate([res.xi2s, st_rec.xi2]),
                          x_s=np.concatenate([res.x_s, np.full(st_rec.theta.size, xs_e)]),
                          time=np.concatenate([res.time, st_rec.time]))
            if z_end is None:
                return self._fail(phases, PhaseRecord("slip", "S3+S1", gs.name, st_rec.event, False,
                                                      message=f"after sticking at t = {res.duration:.4f} s: "
                                                              f"{st_rec.message}", **merged), xi2_minus, beta_b)
            phases.append(PhaseRecord("slip", "S3+S1", gs.name, "step", True,
                                      message=f"slip stopped at t = {res.duration:.4f} s, x_s = {xs_e:.4g} m; "
                                              "step completed without slip", **merged))
            th_e = gs.theta_minus
            thd_e = np.sign(gs.delta_theta) * np.sqrt(2 * z_end) / abs(self.zd_slip_stick.I_minus)
            xd_e = 0.0
        # 3. recovery touchdown delta_s^n (Eq. 32) with b_n
        q9 = self._q9(gs.q(th_e), xs_e)
        qd9 = self._q9(gs.dq(th_e) * thd_e)
        qd9[7] = xd_e
        rec, imp = self._impact("recovery_impact", q9, qd9, gr, mu=self.mu_floor, leading="stick")
        if not rec.success:
            return self._fail(phases, rec, xi2_minus, beta_b)
        phases.append(rec)
        xi2_p = xi2_after_impact(imp.q_plus, imp.qdot_plus, p) + float(beta_b)
        if xi2_p / zr.terms(gr.theta_plus)[0] * np.sign(gr.delta_theta) <= 0:
            return self._fail(phases, PhaseRecord("recovery", "S1", gr.name, "fall_back", False,
                                                  message=f"xi2+ = {xi2_p:.4g} kg*m^2/s after the touchdown has the "
                                                          "falling-back sign"), xi2_minus, beta_b)
        # 4. recovery step Phi_alpha_r
        rrec, z_end = self._nonslip_phase(zr, "recovery", gr.theta_plus, 0.5 * xi2_p**2, self.mu_floor)
        if z_end is None:
            return self._fail(phases, rrec, xi2_minus, beta_b)
        phases.append(rrec)
        # 5. normal touchdown delta_n^n (Eq. 33)
        thd_r = np.sign(gr.delta_theta) * np.sqrt(2 * z_end) / abs(zr.I_minus)
        q9 = self._q9(gr.q(gr.theta_minus))
        qd9 = self._q9(gr.dq(gr.theta_minus) * thd_r)
        rec, imp = self._impact("normal_impact", q9, qd9, gn, mu=self.mu_floor, leading="stick")
        if not rec.success:
            return self._fail(phases, rec, xi2_minus, beta_b)
        phases.append(rec)
        xi2_p = xi2_after_impact(imp.q_plus, imp.qdot_plus, p)
        # 6. first normal step Phi_alpha_n
        nrec, z_end = self._nonslip_phase(zn, "normal", gn.theta_plus, 0.5 * xi2_p**2, self.mu_floor)
        if z_end is None:
            return self._fail(phases, nrec, xi2_minus, beta_b)
        phases.append(nrec)
        xi2_final = float(np.sign(zn.I_minus) * np.sign(gn.delta_theta) * np.sqrt(2 * z_end))
        zmin = self.periodic.invariant_region_zeta_min
        if not z_end > zmin:
            phases.append(PhaseRecord("region", "S1", gn.name, "outside_region", False,
                                      message=f"zeta- = {z_end:.6g} is outside R (zeta- > {zmin:.6g})"))
            return RecoveryResult(False, "failure", "region", "outside_region", phases[-1].message,
                                  float(xi2_minus), float(beta_b), xi2_final, float(z_end), tuple(phases))
        return RecoveryResult(True, "success", "", "", f"recovered: zeta- = {z_end:.6g} in R (> {zmin:.6g})",
                              float(xi2_minus), float(beta_b), xi2_final, float(z_end), tuple(phases))
