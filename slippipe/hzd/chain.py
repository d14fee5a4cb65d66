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

Recorded slips (stage ``hzd`` on fitted constraints) may differ from Eq. 28 in
two ways that the chain follows: a slip that begins in double stance (S4 is
fully actuated, so the chain starts in S3 at the recorded toe-off state,
``entry`` / :meth:`RecoveryChain.evaluate_entry`), and a stance that goes on
without slip on other constraints after the slip stops (``continuation``; the
momenta are continuous at the junction). ``grf_checks=False`` reports the force
checks without letting them decide (constraints whose model GRF is not
accurate enough).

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


def _impulse_checks_only(message: str) -> bool:
    """Whether an invalid impact failed only on its impulses (a normal impulse < 0, an impulse outside the friction
    cone): the impulsive force checks, which the chain's ``grf_checks`` governs as it does a stance's F_n."""
    parts = [x.strip() for x in message.removeprefix("heel strike: ").split(";")]
    return all(("normal impulse" in x and "< 0" in x) or "outside the friction cone" in x for x in parts)


def _trailing_stays(message: str) -> bool:
    """Whether an invalid touchdown failed only because the trailing foot would be pushed into the floor: the
    swing foot lands (it does not move up), and the impact with the trailing foot leaving the floor (Eq. 32-33)
    is not the touchdown; it stays down, and a double stance begins, which the chain has no phase for unless a
    double stance is recorded there (event ``double_stance_touchdown``: the chain does not decide)."""
    return "trailing foot would move into the floor" in message and "moves up" not in message

#: With the force checks off (``grf_checks=False``: validate's model F_n error on the recorded motion above
#: ``grf_tolerance_bw``, 0.05 BW) a single stance that needs ``F_n`` below minus this many body weights still fails
#: (``lift_off``): 20 times the tolerance, not an error of the fits' second derivatives. Measured 2026-12-25 on a
#: fresh slip-fall (1.55 m, 45 kg, mu 0.03) whose recovery step needs F_n = -2.1e5 N (-470 BW) and was "recovered".
GROSS_FN_BW = 1.0
#: ... but a pull between :data:`GROSS_FN_BW` and this many body weights does not decide the verdict either way
#: (event ``undecided_pull``: no verdict). On the fresh batteries of 2026-12-25 (107 slips) the chain needed pulls,
#: at their deepest, of 1.26 BW (seed 9700) and 4.42 BW (seed 9812, in the recovery step) in two recoveries, and of
#: 1.48 BW (seed 9539) in a fall: pulls of that size carry no sign of the outcome. The gross ones were beyond:
#: -109, -470 and -1.9e5 BW, all falls. The limit is set an order of magnitude above the body weight, between the
#: two groups (a limit from few cases: a recovery that needs a larger pull would show it).
DECISIVE_FN_BW = 10.0
#: Events that can end a chain in failure.
FAILURE_EVENTS = ("fall_back", "lift_off", "friction", "invalid_impact", "double_stance_touchdown", "undecided_pull",
                  "reverse_slip", "timeout", "singular", "solver_failure", "outside_region", "unstable_gait")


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


def _stick_tables(gait: Gait, p: BipedParams, n_grid: int):
    """Non-slip zero dynamics of a slip gait (used after the slip stops), or the HzdError that refused them."""
    try:
        return NonslipZeroDynamics(gait, p, n_grid=n_grid)
    except HzdError as e:
        return e


def _tables_or_raise(zd):
    """The tables of :func:`_stick_tables`, or its error raised: the stance after the stop needs them."""
    if isinstance(zd, HzdError):
        raise HzdError(f"the slip stops, and the stance after it has no zero dynamics: {zd}")
    return zd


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
    continuation : Gait, optional
        Constraints that follow ``slip`` on the same stance leg (recorded S3 -> S1 without a
        touchdown): starts at ``slip.theta_minus`` in the same position. At the junction the
        zero-dynamics momenta are continuous (the joint impulses that put the state on the new
        surface do not change ``xi2``, ``xi2s`` or ``x2s``); the recovery touchdown follows it.
    grf_checks : bool, default True
        Apply the force checks of the non-slip phases (``F_n > 0``, friction cone) and the stick
        test. False (constraints fitted to data whose model GRF is not accurate enough to decide
        them) notes the violations in the phase messages and goes on; the stick test is then
        assumed passed. The slip phase's own ``F_n = 0`` event is always applied.
    entry : (float, float, float), optional
        ``(theta+, thetadot, xdot_s)`` (rad, rad/s, m/s) where a recorded slip enters the slip
        single stance from double stance (S4 -> toe-off -> S3); see :meth:`evaluate_entry`.
    double_stances : dict, optional
        Recorded double stances (:class:`~slippipe.hzd.double_stance.DoubleStance`) that follow the
        ``"recovery"`` touchdown (before ``recovery``) and the ``"normal"`` touchdown (before
        ``normal``). A touchdown with one is the heel strike with both feet down, the closed-loop
        double stance and toe-off (:func:`~slippipe.hzd.double_stance.double_stance_step`); the next
        gait must start at that double stance's recorded exit configuration. Without one the
        touchdown is the impact of Eq. 32-33.
    ds_law : DoubleStanceLaw, optional
        The double stances' closed loop.
    periodic : PoincareResult, optional
        The normal gait's map to use (e.g. :func:`~slippipe.hzd.double_stance.poincare_map_ds` when the
        normal touchdown has a double stance); default :func:`~.poincare.poincare_map`.
    """

    def __init__(self, normal: Gait, slip: Gait, recovery: Gait, p: BipedParams, *, mu_slip: float,
                 mu_floor: float = 0.8, mu_slip_static: float | None = None, slip_sign: float = 1.0,
                 n_grid: int = 801, trailing: str = "free", entry=None, continuation: Gait | None = None,
                 grf_checks: bool = True, double_stances: dict | None = None, ds_law=None,
                 periodic: PoincareResult | None = None):
        self.normal, self.slip, self.recovery = normal, slip, recovery
        self.entry = None if entry is None else tuple(float(v) for v in entry)
        if self.entry is not None and (len(self.entry) != 3 or not np.all(np.isfinite(self.entry))):
            raise HzdError(f"entry: expected finite (theta, thetadot, xdot_s), got {entry!r}.")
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
        # the non-slip tables of a slip gait are needed only after the slip stops: one whose I(theta) changes sign
        # fails the chain only if it gets there (a fall back or lift-off in the slip is decided without them)
        self.zd_slip_stick = _stick_tables(slip, p, n_grid)
        self.slip_zd = SlipZeroDynamics(slip, p, mu=self.mu_slip, slip_sign=self.slip_sign, n_grid=n_grid)
        self.continuation = continuation
        self.grf_checks = bool(grf_checks)
        self.zd_cont = self.cont_slip_zd = None
        if continuation is not None:
            if abs(continuation.theta_plus - slip.theta_minus) > 1e-9:
                raise HzdError(f"continuation: gait {continuation.name!r} starts at theta+ = "
                               f"{continuation.theta_plus:.6g} rad, the slip gait ends at {slip.theta_minus:.6g} rad.")
            gap = float(np.max(np.abs(continuation.q(continuation.theta_plus) - slip.q(slip.theta_minus))))
            if gap > 1e-8:
                raise HzdError(f"continuation: gait {continuation.name!r} starts {gap:.3g} rad away from the end of "
                               f"{slip.name!r}; the junction must be continuous in position.")
            self.zd_cont = _stick_tables(continuation, p, n_grid)
            self.cont_slip_zd = SlipZeroDynamics(continuation, p, mu=self.mu_slip, slip_sign=self.slip_sign,
                                                 n_grid=n_grid)
        self.double_stances = {k: v for k, v in (double_stances or {}).items() if v is not None}
        unknown = set(self.double_stances) - {"recovery", "normal"}
        if unknown:
            raise HzdError(f"double_stances: expected keys 'recovery' and 'normal', got {sorted(unknown)}.")
        self.ds_law = ds_law
        self.periodic: PoincareResult = periodic if periodic is not None else poincare_map(
            normal, p, mu=self.mu_floor, zd=self.zd_normal, trailing=trailing)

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
        note = ""
        bw = self.params.total_mass * self.params.gravity
        if not self.grf_checks and np.any(fn[:-1] < -GROSS_FN_BW * bw):
            k = int(np.argmin(fn[:-1]))
            if fn[k] < -DECISIVE_FN_BW * bw:
                return PhaseRecord(name, "S1", g.name, "lift_off", False,
                                   message=f"F_n = {fn[k]:.4g} N ({fn[k] / bw:.3g} body weights) at theta = "
                                           f"{th[k]:.4f} rad: a pull on the floor beyond {DECISIVE_FN_BW:g} body "
                                           "weights, far outside the model's F_n error that turned the force checks "
                                           "off (decided anyway)", **rec), None
            return PhaseRecord(name, "S1", g.name, "undecided_pull", False,
                               message=f"F_n = {fn[k]:.4g} N ({fn[k] / bw:.3g} body weights) at theta = {th[k]:.4f} "
                                       f"rad: a pull on the floor beyond {GROSS_FN_BW:g} body weight but within "
                                       f"{DECISIVE_FN_BW:g}, with the force checks off (the model's F_n error): "
                                       "pulls this size came after falls and after a recovery, so it does not "
                                       "decide", **rec), None
        if not self.grf_checks:
            bad_n = fn[:-1] <= 0
            bad_x = np.abs(fx) > mu * fn
            if bad_n.any() or bad_x.any():
                pos = fn > 0
                ratio = float(np.max(np.abs(fx[pos]) / fn[pos])) if pos.any() else np.nan
                note = (f"; unchecked (grf_checks=False): min F_n {fn.min():.4g} N, max |F_x|/F_n {ratio:.3g} "
                        f"where F_n > 0 (mu {mu:.3g})")
            fn = np.abs(fn) + 1.0
            fx = np.zeros_like(fx)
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
                               message=f"thetadot reaches 0 at theta = {th_end:.4f} rad (falls back)" + note,
                               **rec), None
        return PhaseRecord(name, "S1", g.name, "step", True, message="step completed" + note, **rec), z_end

    def _impact(self, name, q9, qd9, gait_to, *, mu, leading):
        imp = impact_on_surface(q9, qd9, gait_to, self.params, mu=mu, leading=leading, trailing=self.trailing)
        if not imp.valid and not self.grf_checks and _impulse_checks_only(imp.message):
            # the impulses' checks are force checks: with the force checks off (the model's F_n error) they are
            # reported, as a single stance's F_n and friction are, and the touchdown stands
            rec = PhaseRecord(name, "impact", gait_to.name, "ok", True,
                              message=f"unchecked (grf_checks=False): {imp.message}")
            return rec, imp
        event = "ok" if imp.valid else ("double_stance_touchdown" if _trailing_stays(imp.message)
                                        else "invalid_impact")
        rec = PhaseRecord(name, "impact", gait_to.name, event, imp.valid, message=imp.message)
        return rec, imp

    def _touchdown(self, name, which, q9, qd9, gait_to):
        """A touchdown into ``gait_to``: ``(record, theta0, xi2+)`` or ``(record, None, None)`` if it fails.

        With a recorded double stance for ``which`` the touchdown is the heel strike, the closed-loop
        double stance and toe-off; else the impact of Eq. 32-33 with hybrid-invariant torques.
        """
        ds = self.double_stances.get(which)
        if ds is None:
            rec, imp = self._impact(name, q9, qd9, gait_to, mu=self.mu_floor, leading="stick")
            if not rec.success:
                return rec, None, None
            return rec, gait_to.theta_plus, xi2_after_impact(imp.q_plus, imp.qdot_plus, self.params)
        from .double_stance import double_stance_step

        st = double_stance_step(q9, qd9, ds, self.params, law=self.ds_law)
        finite = bool(np.all(np.isfinite(st.q_exit)))
        ok = bool(st.valid and finite)
        # the heel strike's impulse checks are force checks (see _impact): with them off they are reported
        unchecked = (not ok and finite and not self.grf_checks and "double stance '" not in st.message
                     and _impulse_checks_only(st.message))
        ok = ok or unchecked
        if ok:
            message = (f"heel strike, double stance {ds.name} ({ds.duration_s:.3f} s) and toe-off: xi2 = "
                       f"{st.xi2_exit:.4g} kg*m^2/s, exit {st.exit_error:.3g} rad from the recorded")
            if unchecked:
                message = f"unchecked (grf_checks=False): {st.message}; {message}"
        else:
            message = st.message
        rec = PhaseRecord(name, "impact+S2", f"{ds.name}->{gait_to.name}", "ok" if ok else "invalid_impact", ok,
                          message=message)
        if not ok:
            return rec, None, None
        return rec, float(gait_to.c @ st.q_exit), st.xi2_exit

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
        phases: list[PhaseRecord] = []
        zn, gn, gs = self.zd_normal, self.normal, self.slip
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
        return self._from_slip(x0, phases, xi2_minus, beta_b, dense)

    # ------------------------------------------------------- entry in S3
    def slip_entry_state(self, scale: float = 1.0) -> np.ndarray:
        """Slip zero-dynamics state ``(theta, xi2s, 0, x2s)`` of the recorded S3 entry, rates scaled by ``scale``.

        Parameters
        ----------
        scale : float, default 1.0
            Factor on ``(thetadot, xdot_s)`` of the entry (a faster or slower double-stance slip).

        Returns
        -------
        ndarray, shape (4,)
        """
        if self.entry is None:
            raise HzdError("slip_entry_state: the chain has no recorded S3 entry (entry=None).")
        th, thd, xd = self.entry
        xi2s, x2s = self.slip_zd.momenta(th, float(scale) * thd, float(scale) * xd)
        return np.array([th, xi2s, 0.0, x2s])

    def evaluate_entry(self, scale: float = 1.0, *, beta_b: float = 0.0, dense: bool = True) -> RecoveryResult:
        """Run the chain from the recorded entry into the slip single stance (a slip that began in S4).

        A slip that starts in double stance (S1 -> H -> S4 -> toe-off -> S3) has no zero
        dynamics in S4 (6 DOF, 6 joint torques: fully actuated, paper Sec. 3.3), so the state at
        the toe-off is the one of the recorded S4 constraints, whatever the pre-slip state. The
        chain then starts in S3 on ``Z_s`` with ``(theta+, thetadot, x_s = 0, xdot_s)`` of the
        entry (toe-off is the identity map, Eq. 8) and goes on as :meth:`evaluate`.

        Parameters
        ----------
        scale : float, default 1.0
            Factor on the entry's ``(thetadot, xdot_s)`` (the S4 phase run faster or slower in time:
            the same path, rates times ``scale``).
        beta_b : float, default 0.0
            ``D_a b_n`` added at the recovery touchdown, kg*m^2/s.
        dense : bool, default True
            Sample the slip phase on 80 points.

        Returns
        -------
        RecoveryResult
            ``xi2_minus`` holds the entry's ``xi2s`` (kg*m^2/s). The entry does not start from the normal
            gait's fixed point, so the slip, the recovery step and the first normal step run whether or not
            the normal gait has a stable fixed point; its orbit is needed only at the last test (the region
            R): without a stable one the chain that got that far fails there (``"region"``,
            ``"unstable_gait"``), and a fall in an earlier phase is reported as that phase's failure.
        """
        x0 = self.slip_entry_state(scale)
        return self._from_slip(x0, [], float(x0[1]), beta_b, dense)

    def _from_slip(self, x0, phases, xi2_minus, beta_b, dense):
        """Steps 2-6 of the chain from the slip zero-dynamics state ``x0`` just after the slip impact."""
        p = self.params
        zn, zr = self.zd_normal, self.zd_recovery
        gn, gs, gr = self.normal, self.slip, self.recovery
        # 2. slip stance Psi_s (Eq. 31): S3 on alpha_s (then on the same-leg continuation), S1 after a stick
        pieces = [(gs, self.slip_zd, self.zd_slip_stick)]
        if self.continuation is not None:
            pieces.append((self.continuation, self.cont_slip_zd, self.zd_cont))
        names = "+".join(g.name for g, _, _ in pieces)
        acc = {k: [] for k in ("theta", "xi2", "x_s", "time")}
        domains = []
        t_acc = 0.0
        sliding = True
        x = np.asarray(x0, dtype=float).copy()
        z_end = None
        xs_e = 0.0
        stick_note = ""

        def portrait():
            return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in acc.items()}

        for k, (g, szd, nzd) in enumerate(pieces):
            last = k == len(pieces) - 1
            if sliding:
                if k > 0:  # junction inside the stance: positions continuous, (xi2s, x2s) conserved (Eq. 23)
                    x[0] = g.theta_plus
                res = szd.integrate(x, dense_points=80 if dense else 0)
                for key, val in (("theta", res.theta), ("xi2", res.xi2s), ("x_s", res.x_s),
                                 ("time", res.time + t_acc)):
                    acc[key].append(val)
                domains.append("S3")
                t_acc += res.duration
                if res.event in ("fall_back", "lift_off", "timeout", "singular", "solver_failure"):
                    return self._fail(phases, PhaseRecord("slip", "S3", g.name, res.event, False, message=res.message,
                                                          **portrait()), xi2_minus, beta_b)
                if res.event == "step":
                    x = np.array(res.end_state, dtype=float)
                    if not last:
                        continue
                    th_e, xi2s_e, xs_e, x2s_e = x
                    thd_e, xd_e = szd.rates(th_e, xi2s_e, x2s_e)
                    break
                # stick: S1 on the same constraints from the stick point if the foot stays (static friction)
                nzd = _tables_or_raise(nzd)
                th_st = float(res.theta[-1])
                thd_st = float(res.thetadot[-1])
                xs_e = float(res.x_s[-1])
                z0 = 0.5 * (nzd.terms(th_st)[0] * thd_st) ** 2
                fx, fn = nzd.ground_reaction(th_st, z0)
                if self.grf_checks and (fn <= 0 or abs(fx) > self.mu_slip_static * fn):
                    return self._fail(phases, PhaseRecord(
                        "slip", "S3", g.name, "reverse_slip", False,
                        message=f"the slip stops at t = {t_acc:.4f} s but the foot fails the stick test "
                                f"(|F_x|/F_n = {abs(fx) / max(fn, 1e-9):.3g} > mu_s = {self.mu_slip_static:.3g}); "
                                "a reversed slip is not modelled", **portrait()), xi2_minus, beta_b)
                sliding = False
                stick_note = f"slip stopped at t = {t_acc:.4f} s, x_s = {xs_e:.4g} m; "
                theta0 = th_st
            else:  # junction without slip: xi2 (angular momentum about the contact point) is continuous
                nzd = _tables_or_raise(nzd)
                theta0, z0 = g.theta_plus, z_end
            st_rec, z_end = self._nonslip_phase(nzd, "slip", theta0, z0, self.mu_slip_static)
            acc["theta"].append(st_rec.theta)
            acc["xi2"].append(st_rec.xi2)
            acc["x_s"].append(np.full(st_rec.theta.size, xs_e))
            acc["time"].append(st_rec.time)
            domains.append("S1")
            if z_end is None:
                return self._fail(phases, PhaseRecord("slip", "+".join(domains), g.name, st_rec.event, False,
                                                      message=stick_note + st_rec.message, **portrait()),
                                  xi2_minus, beta_b)
            if last:
                th_e = g.theta_minus
                thd_e = np.sign(g.delta_theta) * np.sqrt(2 * z_end) / abs(nzd.I_minus)
                xd_e = 0.0
        phases.append(PhaseRecord("slip", "+".join(domains), names, "step", True,
                                  message=stick_note + ("step completed without slip" if not sliding else
                                                        "slip phase completed the step"), **portrait()))
        gs = pieces[-1][0]
        # 3. recovery touchdown delta_s^n (Eq. 32) with b_n
        q9 = self._q9(gs.q(th_e), xs_e)
        qd9 = self._q9(gs.dq(th_e) * thd_e)
        qd9[7] = xd_e
        rec, th_r0, xi2_p = self._touchdown("recovery_impact", "recovery", q9, qd9, gr)
        if th_r0 is None:
            return self._fail(phases, rec, xi2_minus, beta_b)
        phases.append(rec)
        xi2_p = xi2_p + float(beta_b)
        if xi2_p / zr.terms(th_r0)[0] * np.sign(gr.delta_theta) <= 0:
            return self._fail(phases, PhaseRecord("recovery", "S1", gr.name, "fall_back", False,
                                                  message=f"xi2+ = {xi2_p:.4g} kg*m^2/s after the touchdown has the "
                                                          "falling-back sign"), xi2_minus, beta_b)
        # 4. recovery step Phi_alpha_r
        rrec, z_end = self._nonslip_phase(zr, "recovery", th_r0, 0.5 * xi2_p**2, self.mu_floor)
        if z_end is None:
            return self._fail(phases, rrec, xi2_minus, beta_b)
        phases.append(rrec)
        # 5. normal touchdown delta_n^n (Eq. 33)
        thd_r = np.sign(gr.delta_theta) * np.sqrt(2 * z_end) / abs(zr.I_minus)
        q9 = self._q9(gr.q(gr.theta_minus))
        qd9 = self._q9(gr.dq(gr.theta_minus) * thd_r)
        rec, th_n0, xi2_p = self._touchdown("normal_impact", "normal", q9, qd9, gn)
        if th_n0 is None:
            return self._fail(phases, rec, xi2_minus, beta_b)
        phases.append(rec)
        if xi2_p / zn.terms(th_n0)[0] * np.sign(gn.delta_theta) <= 0:
            return self._fail(phases, PhaseRecord("normal", "S1", gn.name, "fall_back", False,
                                                  message=f"xi2+ = {xi2_p:.4g} kg*m^2/s after the touchdown has the "
                                                          "falling-back sign"), xi2_minus, beta_b)
        # 6. first normal step Phi_alpha_n
        nrec, z_end = self._nonslip_phase(zn, "normal", th_n0, 0.5 * xi2_p**2, self.mu_floor)
        if z_end is None:
            return self._fail(phases, nrec, xi2_minus, beta_b)
        phases.append(nrec)
        xi2_final = float(np.sign(zn.I_minus) * np.sign(gn.delta_theta) * np.sqrt(2 * z_end))
        if not (self.periodic.exists and self.periodic.stable):  # 7. R needs a stable fixed point
            phases.append(PhaseRecord("region", "S1", gn.name, "unstable_gait", False, message=self.periodic.message))
            return RecoveryResult(False, "failure", "region", "unstable_gait", f"region: {self.periodic.message}",
                                  float(xi2_minus), float(beta_b), xi2_final, float(z_end), tuple(phases))
        zmin = self.periodic.invariant_region_zeta_min
        zmax = self.periodic.invariant_region_zeta_max
        region = f"R (zeta- > {zmin:.6g})" if not np.isfinite(zmax) else f"R ({zmin:.6g} < zeta- < {zmax:.6g})"
        if not zmin < z_end < zmax:
            phases.append(PhaseRecord("region", "S1", gn.name, "outside_region", False,
                                      message=f"zeta- = {z_end:.6g} is outside {region}"))
            return RecoveryResult(False, "failure", "region", "outside_region", phases[-1].message,
                                  float(xi2_minus), float(beta_b), xi2_final, float(z_end), tuple(phases))
        return RecoveryResult(True, "success", "", "", f"recovered: zeta- = {z_end:.6g} in {region}",
                              float(xi2_minus), float(beta_b), xi2_final, float(z_end), tuple(phases))
