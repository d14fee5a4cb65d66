"""Closed-loop hybrid simulation through a trial's phase sequence (paper Secs. 2-3; model.md §2.4-2.5, §3).

The state is always the 9-DOF extended ``[q_e, qdot_e]`` (model.md §2.1); every phase runs
the output controller of :mod:`slippipe.control.controllers` in its contact mode and is
integrated with a fixed-step classical Runge-Kutta scheme (the step is shortened to land
exactly on the phase end; constrained coordinates are re-projected after every step).

Switching (``switch``):

- ``"events"`` (default): a single-stance phase ends when its phase variable reaches the
  recorded value at the recorded event (``theta = theta_minus``, ``s = 1``); a double-stance
  (time-parametrized) phase lasts its recorded duration. The simulation clock may therefore
  run ahead of or behind the trial clock; the duration ratio measures it;
- ``"guards"``: the model's own guards end a phase (model.md §2.4): swing touchdown
  ``g_sw,y = 0`` (ahead of the stance foot) ends S1/S3, the trailing foot's ``F_n = 0``
  ends S2/S4, a sliding stance foot's ``xdot_s = 0`` ends S3 (past ``s = 1`` the
  constraint holds its end values).

Either way a phase that has not ended after ``guard_time_factor`` times its recorded
duration fails ("did not complete"), with the fraction of the phase it reached.

Transitions, decided from the recorded phase kinds and stance sides:

- single -> double stance: the touchdown impact map (Eq. 6/13), trailing foot kept on the
  floor; leading foot sticking (S2) or sliding (S4); legs relabelled when the recorded
  stance side changes (S4 keeps the non-slipping trailing leg as stance, paper Sec. 3.3);
- double -> single stance, and slip start/stop: the identity (Eq. 8), relabelled when the
  recorded stance side changes (S4 -> S3).

Failures, with time and phase: ``F_n < 0`` on a loaded foot, the friction cone of a sticking
foot violated (``mu_s``), a singular decoupling matrix, a fall (hip below half the leg length
or ``|q1| > 1.2 rad``), a non-finite state. With ``restart=True`` the next phase then starts
again from the measured state, so that every phase is measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slippipe.control import _qp_kernel
from slippipe.control.constraints import VirtualConstraint
from slippipe.control.controllers import Gains, PhaseController
from slippipe.errors import ParameterError
from slippipe.model import BipedParams, impact_map, project_to_constraints, relabel
from slippipe.model import fast as _k  # unchecked fast path (slippipe.model.fast)

__all__ = ["PhaseSpec", "HybridOptions", "PhaseRecord", "HybridResult", "simulate_hybrid",
           "DS_KINDS", "SS_KINDS"]

SS_KINDS = ("S1", "S3")
DS_KINDS = ("S2", "S4")


@dataclass(frozen=True)
class PhaseSpec:
    """One recorded phase to simulate.

    Parameters
    ----------
    name : str
        Unique name (``"S1_02"``).
    kind : {"S1", "S2", "S3", "S4"}
        Recorded phase.
    mode : str or tuple
        Model contact mode (``"S1"``, ``"S2"``, ``"S3"``, ``"S4i"``, ``"S4ii"``, or a tuple).
    t_start, t_end : float
        Recorded phase start and end, s.
    stance_side : str
        Recorded stance leg (``"left"``/``"right"``).
    constraint : VirtualConstraint
        Fitted outputs of the phase.
    q0, qdot0 : numpy.ndarray, shape (9,)
        Measured state at ``t_start`` (used for the first phase and restarts).
    mu : float, default 0.0
        Kinetic friction coefficient of sliding feet in this phase.
    slip_sign_st, slip_sign_sw : float, default 0.0
        Recorded slip directions (used when the model's foot starts at rest).
    r_u : numpy.ndarray, optional
        Torque-constraint direction(s) for phases with fewer than 6 outputs.
    alternatives : tuple of VirtualConstraint
        Tried in order when the phase fails with ``constraint`` (``--gamma auto``).
    torque_weights : numpy.ndarray, shape (6,), optional
        Weighted minimum-norm torques instead of ``r_u`` (see ``PhaseController``); with
        ``law="qp"`` the weights of its torque regularization.
    law : {"exact", "qp"}, default "exact"
        Torque law of the phase (see ``PhaseController``): ``"qp"`` is the contact-consistent
        least-squares law (double stance on measured data).
    output_weights : numpy.ndarray, optional
        Output weights of ``law="qp"``.
    damping : float, default 1.0
        Torque regularization of ``law="qp"``.
    unload_swing : bool, default False
        ``law="qp"`` double stance: the trailing foot's load capped by ``m g (1 - s)``.
    force_target : callable, optional
        ``law="qp"``, time-parametrized phase: measured contact forces as a function of the phase's
        normalized time (see ``PhaseController``); pins the double stance's free internal force.
    force_weight : float, default 100.0
        Weight of ``force_target`` (rad/s^2 per body weight).
    impulse_gain : numpy.ndarray, shape (6,), optional
        Impulsive joint torques of the strike entering this phase from a single stance (trailing
        foot free), per rad/s of pre-impact ``thetadot = -q1dot``: ``tau = impulse_gain thetadot^-``
        (N*m*s; the hybrid-invariant ankle torques of :mod:`slippipe.validation.invariant`).
    refit : callable, optional
        ``refit(vc, q_a, qdot_a) -> VirtualConstraint``: the constraint re-fitted with its
        start tied to the state entering the phase (``y = 0``, ``ydot = 0``); applied to every
        candidate after a transition (not at the first phase or a restart, whose state is
        the measured one).
    """

    name: str
    kind: str
    mode: object
    t_start: float
    t_end: float
    stance_side: str
    constraint: VirtualConstraint
    q0: np.ndarray
    qdot0: np.ndarray
    mu: float = 0.0
    slip_sign_st: float = 0.0
    slip_sign_sw: float = 0.0
    r_u: np.ndarray | None = None
    alternatives: tuple = ()
    refit: object = None
    torque_weights: np.ndarray | None = None
    law: str = "exact"
    output_weights: np.ndarray | None = None
    damping: float = 1.0
    unload_swing: bool = False
    impulse_gain: np.ndarray | None = None
    force_target: object = None
    force_weight: float = 100.0

    @property
    def candidates(self) -> tuple:
        """``(constraint, *alternatives)``: tried in order until the phase completes (``--gamma auto``)."""
        return (self.constraint, *self.alternatives)

    @property
    def duration(self) -> float:
        """Recorded duration, s."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class HybridOptions:
    """Options of :func:`simulate_hybrid`.

    Parameters
    ----------
    gains : Gains
        PD gains of the outputs.
    switch : {"events", "guards"}
        Phase switching.
    dt : float, default 2e-3
        Integration step, s.
    mu_s : float, default 0.8
        Static friction coefficient of the friction-cone check of sticking feet.
    max_condition : float, default 1e8
        Largest accepted condition number of the decoupling matrix.
    restart : bool, default True
        After a failure, start the next phase from its measured state.
    guard_time_factor : float, default 1.6
        Longest phase (guards mode) in recorded durations.
    fn_tol_bw : float, default 1e-6
        Tolerance of the ``F_n >= 0`` and friction checks, body weights.
    cone_min_fn_bw : float, default 0.1
        The friction cone is checked where the foot carries more than this many body weights
        (the RCOF threshold of model.md §5; at touchdown and toe-off ``F_x/F_n`` is undefined).
    ankle_impulse : bool, default True
        Impulsive ankle torques at touchdown (see ``_Integrator.ankle_impulse``).
    start_measured : tuple of str, default ()
        Phase kinds (``"S1"``, ``"S3"``, ...) that always start from their measured state
        instead of the simulated end of the previous phase (phase-by-phase validation: each such
        phase is a prediction from the recording; its ``restarted`` flag is set and its
        ``transition`` says so). The transition into the other kinds is still simulated.
    compiled_qp : bool, default False
        Evaluate the ``law="qp"`` phases with the compiled kernel (``PhaseController(compiled=True)``: the
        same numbers up to rounding, several times faster; the hzd stage's double stance uses it).
    max_rate_rad_s : float, default 50.0
        A sample whose joint rate ``|qdot_1..7|`` exceeds this has diverged, and fails the phase ("the closed
        loop diverged"). Twice the fastest human joint rotation (the knee's ~25 rad/s in the swing of a sprint);
        over the 1,259 phases validate simulated on five batteries and the sample trials (2026-12-25) the
        largest rate of a phase was 6.4 rad/s at the median and 10.5 rad/s at the 99th percentile. One S4 phase
        then reached 2.8e5 rad/s in its last 4 ms step (q6 jumped by 31 rad) and was accepted as a slip stop,
        with F_n peaks of 8.6e6 body weights in its metrics.
    """

    gains: Gains = field(default_factory=Gains)
    switch: str = "events"
    dt: float = 2e-3
    mu_s: float = 0.8
    max_condition: float = 1e8
    restart: bool = True
    guard_time_factor: float = 1.6
    fn_tol_bw: float = 1e-6
    ankle_impulse: bool = True
    cone_min_fn_bw: float = 0.1
    start_measured: tuple = ()
    compiled_qp: bool = False
    max_rate_rad_s: float = 50.0

    def __post_init__(self):
        if self.switch not in ("events", "guards"):
            raise ParameterError(f"switch: expected 'events' or 'guards', got {self.switch!r}")
        if not (0 < float(self.dt) <= 0.01):
            raise ParameterError(f"dt: expected 0 < dt <= 0.01 s, got {self.dt!r}")


@dataclass
class PhaseRecord:
    """What happened in one simulated phase."""

    name: str
    kind: str
    mode: str
    t_start_recorded: float
    t_end_recorded: float
    t_start: float
    t_end: float
    completed_fraction: float
    status: str
    failure: str = ""
    failure_time: float = float("nan")
    restarted: bool = False
    theta_progress: float = float("nan")
    max_condition: float = float("nan")
    transition: str = ""
    touchdown_clearance_m: float = float("nan")
    end_reason: str = ""
    candidate: int = 0
    tried: str = ""
    tracking_rms: float = float("nan")
    output_rms: float = float("nan")

    @property
    def duration_ratio(self) -> float:
        """Simulated over recorded duration (guards), or the phase-variable progression ratio (events)."""
        rec = self.t_end_recorded - self.t_start_recorded
        if self.status == "ok":
            return (self.t_end - self.t_start) / rec
        if np.isfinite(self.theta_progress) and self.theta_progress > 0:
            return 1.0 / self.theta_progress
        return float("nan")


@dataclass
class HybridResult:
    """Closed-loop trajectory through the phases.

    Attributes
    ----------
    time : numpy.ndarray, shape (n,)
        Simulation time, s (the trial clock in events mode).
    q, qdot : numpy.ndarray, shape (n, 9)
    u : numpy.ndarray, shape (n, 6)
        Joint torques, N*m.
    forces : numpy.ndarray, shape (n, 4)
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]``, N (on the feet, world frame).
    y : numpy.ndarray, shape (n, 7)
        Outputs (padded with NaN for phases with fewer), rad.
    tracking_residual : numpy.ndarray, shape (n,)
        RMS output-acceleration residual of the torque law (rad/s^2; 0 for exact tracking).
    condition : numpy.ndarray, shape (n,)
    contact_x : numpy.ndarray, shape (n, 2)
        Abscissa of the stance and swing contact points (``g_st,x``, ``g_sw,x``), m.
    phase_index : numpy.ndarray of int, shape (n,)
        Index into ``phases``.
    phases : list of PhaseRecord
    constraints : list of VirtualConstraint
        The constraint each phase ran with (after ``refit`` and the ``--gamma auto`` choice).
    impacts : list of dict
        One per simulated foot strike (impact map), in order: ``time`` (s, simulation clock), ``phase``
        (the phase entered), ``q`` (9, on the floor), ``qdot_minus``, ``qdot_plus`` (9 each, pre-impact
        labels), ``impulses`` (4: ``[dF_x, dF_n]`` of the trailing then the leading foot, N*s, on the feet,
        world frame), ``tau`` (6 impulsive joint torques, N*m*s), ``relabel``, ``outcome``
        (``"trailing/leading"``), ``message`` and ``used``: True when the simulation continued from
        ``qdot_plus``, False when the next phase started from its recorded state (``start_measured``; the
        impact of the simulated strike is then kept for the record). Impulses are not sampled into
        ``forces``: ``D(q) (qdot_plus - qdot_minus) = E_all^T impulses + B tau``.
    """

    time: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    y: np.ndarray
    condition: np.ndarray
    contact_x: np.ndarray
    phase_index: np.ndarray
    phases: list
    constraints: list = field(default_factory=list)
    tracking_residual: np.ndarray | None = None
    impacts: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no phase failed."""
        return all(r.status == "ok" for r in self.phases)

    @property
    def failures(self) -> list:
        """``"<phase> at t = ... s: <what>"`` for every failed phase."""
        return [f"{r.name} at t = {r.failure_time:.3f} s: {r.failure}" for r in self.phases if r.status != "ok"]


def _mode_name(mode) -> str:
    return mode if isinstance(mode, str) else "/".join(mode)


def _mode_states(mode):
    from slippipe.model import resolve_mode

    return resolve_mode(mode)


class _PhaseRun:
    """The state of one phase being integrated (:meth:`_Integrator.run_phase`): its contact mode, controller,
    contact references, clock and samples, and the steps of the integration as methods."""

    def __init__(self, integ, spec: PhaseSpec, q, qd, t0, phi0_st, phi0_sw, rec: PhaseRecord, out, vc):
        p, opts = integ.p, integ.opts
        self.p, self.opts, self.weight, self.leg = p, opts, integ.weight, integ.leg
        self.spec, self.rec, self.out = spec, rec, out
        self.phi0_st, self.phi0_sw = phi0_st, phi0_sw
        self.vc = vc = spec.constraint if vc is None else vc
        self.st_state, self.sw_state = _mode_states(spec.mode)
        # slip signs from the state (or the recording when at rest)
        _, E, _ = _k.contact_terms(q, qd, p.array, 0.0, 0.0)
        v = E @ qd
        self.s_st = self.s_sw = 0.0
        if self.st_state == "slide":
            self.s_st = math.copysign(1.0, v[0]) if abs(v[0]) > 1e-3 else (spec.slip_sign_st or 1.0)
        if self.sw_state == "slide":
            self.s_sw = math.copysign(1.0, v[2]) if abs(v[2]) > 1e-3 else (spec.slip_sign_sw or 1.0)
        self.offset = (spec.t_start - t0) if vc.parametrization == "time" else 0.0
        self.ctrl = self.make_controller()
        self.T = spec.duration
        self.guards = opts.switch == "guards"
        self.theta_phase = vc.parametrization == "theta"
        t_max = t0 + (opts.guard_time_factor * self.T if (self.guards or self.theta_phase) else self.T)
        self.n_steps = max(1, int(math.ceil((t_max - t0) / opts.dt - 1e-9)))
        self.h = (t_max - t0) / self.n_steps
        self.g_ref, _, _ = _k.contact_terms(q, qd, p.array, phi0_st, phi0_sw)
        self.theta0 = vc.theta(q[:7], t0 + self.offset) if vc.parametrization == "theta" else None
        self.t0 = self.t = t0
        self.x = np.concatenate([q, qd])
        self.failed = False

    def make_controller(self):
        spec, opts = self.spec, self.opts
        return PhaseController(self.vc, self.p, mode=(self.st_state, self.sw_state), gains=opts.gains, mu=spec.mu,
                               slip_sign_st=self.s_st, slip_sign_sw=self.s_sw, r_u=spec.r_u,
                               time_offset=self.offset, torque_weights=spec.torque_weights, law=spec.law,
                               output_weights=spec.output_weights, damping=spec.damping, mu_s=opts.mu_s,
                               unload_swing=spec.unload_swing, force_target=spec.force_target,
                               force_weight=spec.force_weight, compiled=opts.compiled_qp)

    def rhs(self, tt, xx):
        r = self.ctrl.evaluate(tt, xx[:9], xx[9:], condition=False)
        return np.concatenate([xx[9:], r.qddot])

    def step(self, k: int, qddot):
        """Step ``k`` (from ``self.t``, ``self.x``): the new state, its time and the controller's sample there.

        ``qddot``: the controller's accelerations at ``(self.t, self.x)`` when already evaluated there (the
        sample just recorded; the condition number does not change them), else None. With ``compiled_qp``
        and both feet down, the step and the sample are one compiled call.
        """
        t_new = self.t0 + (k + 1) * self.h
        if qddot is not None and self.ctrl_args() is not None and np.all(np.isfinite(self.x)):
            try:
                x_new, theta, out = _qp_kernel.rk4_qp(self.t, self.x, self.h, qddot, t_new, *self.ctrl_args())
                return x_new, t_new, self.ctrl.result_of_kernel(float(theta), out)
            except (np.linalg.LinAlgError, ZeroDivisionError, ValueError):  # a diverging step: the numpy path
                pass
        x_new = self.rk4(self.t, self.x, qddot)
        return x_new, t_new, self.ctrl.evaluate(t_new, x_new[:9], x_new[9:])

    def rk4(self, t, x, qddot=None):
        """One classical Runge-Kutta step of ``h`` from ``(t, x)``, re-projected on the constraints.

        ``qddot``: the controller's accelerations at ``(t, x)`` when already evaluated there, else None.
        """
        h = self.h
        k1 = self.rhs(t, x) if qddot is None else np.concatenate([x[9:], qddot])
        k2 = self.rhs(t + h / 2, x + h / 2 * k1)
        k3 = self.rhs(t + h / 2, x + h / 2 * k2)
        k4 = self.rhs(t + h, x + h * k3)
        return self.project(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    def ctrl_args(self):
        """The compiled step's arguments (``compiled_qp``, ``law="qp"``, both feet on the floor), or None."""
        ka = getattr(self.ctrl, "_kernel_args", None)
        if ka is None or "free" in (self.st_state, self.sw_state):
            return None
        if getattr(self, "_ctrl_args_for", None) is not self.ctrl:
            from slippipe.model import mode_matrices

            tgt = np.full(4, np.nan)
            if self.st_state == "stick":
                tgt[0] = self.g_ref[0]
            if self.sw_state == "stick":
                tgt[2] = self.g_ref[2]
            prow, _ = mode_matrices((self.st_state, self.sw_state), slip_sign_st=1.0, slip_sign_sw=1.0)
            self._ctrl_args = (self.p.array, np.ascontiguousarray(prow, dtype=np.int64), float(self.phi0_st),
                               float(self.phi0_sw), tgt, float(self.ctrl.time_offset)) + ka
            self._ctrl_args_for = self.ctrl
        return self._ctrl_args

    def project(self, xx):
        st_state, sw_state, g_ref = self.st_state, self.sw_state, self.g_ref
        qq, qv = xx[:9].copy(), xx[9:].copy()
        if st_state == "stick" and sw_state == "free":
            qq[7:9] = g_ref[0:2]
            qv[7:9] = 0.0
        elif st_state == "slide" and sw_state == "free":
            qq[8] = 0.0
            qv[8] = 0.0
        else:
            tgt = np.full(4, np.nan)
            if st_state == "stick":
                tgt[0] = g_ref[0]
            if sw_state == "stick":
                tgt[2] = g_ref[2]
            qq, qv = project_to_constraints(qq, qv, self.p, mode=(st_state, sw_state), phi0_st=self.phi0_st,
                                            phi0_sw=self.phi0_sw, g_target=tgt, tol=1e-11)
        return np.concatenate([qq, qv])

    def record(self, tt, xx, r):
        g, _, _ = _k.contact_terms(xx[:9], xx[9:], self.p.array, self.phi0_st, self.phi0_sw)
        self.out.append((tt, xx[:9].copy(), xx[9:].copy(), r.u.copy(), r.forces.copy(),
                         np.concatenate([r.y, np.full(7 - r.y.size, np.nan)]), r.condition,
                         np.array([g[0], g[2]]), r.tracking_residual))

    def check(self, tt, xx, r) -> str:
        """Why the sample fails (a lifting or out-of-cone foot, a singularity, a fall), or ``""``."""
        opts = self.opts
        if r.active.startswith("infeasible"):
            return r.active
        if not (np.all(np.isfinite(xx)) and np.all(np.isfinite(r.u))):
            return "non-finite state or torques (singular decoupling matrix)"
        rate = float(np.max(np.abs(xx[9:16])))
        if rate > opts.max_rate_rad_s:
            return (f"the closed loop diverged: a joint rate of {rate:.3g} rad/s > {opts.max_rate_rad_s:g} rad/s "
                    "(no body moves so)")
        if not np.isfinite(r.condition) or r.condition > opts.max_condition:
            return f"singular decoupling matrix (condition {r.condition:.3g} > {opts.max_condition:.3g})"
        tol = opts.fn_tol_bw * self.weight
        for i, (state, label) in enumerate(((self.st_state, "stance"), (self.sw_state, "swing"))):
            if state == "free":
                continue
            fx, fn = r.forces[2 * i], r.forces[2 * i + 1]
            if fn < -tol:
                return f"{label} foot F_n = {fn:.4g} N < 0 (lifts off)"
            if state == "stick" and fn > opts.cone_min_fn_bw * self.weight and abs(fx) > opts.mu_s * fn + tol:
                return (f"{label} foot friction cone violated: |F_x|/F_n = {abs(fx) / max(fn, 1e-300):.3g} "
                        f"> mu_s = {opts.mu_s:.3g}")
        hip_y = _hip_height(xx[:9], self.p)
        if abs(xx[0]) > 1.2:
            return f"fall: |q1| = {abs(xx[0]):.3g} rad > 1.2 rad"
        if np.isfinite(hip_y) and hip_y < 0.5 * self.leg:
            return f"fall: hip {hip_y:.3f} m above the floor (< half the leg length)"
        return ""

    def guard_value(self, xx, r):
        if not self.guards:
            return None
        if self.sw_state == "free":
            g, _, _ = _k.contact_terms(xx[:9], xx[9:], self.p.array, self.phi0_st, self.phi0_sw)
            return g[3]
        if self.sw_state != "free" and self.st_state != "free":
            return r.forces[3] if self.spec.kind == "S2" else r.forces[1]
        return None

    def stopped(self, x_new) -> bool:
        """A sliding foot that stopped at ``x_new`` (its slip velocity reached zero)."""
        if "slide" not in (self.st_state, self.sw_state):
            return False
        _, E_new, _ = _k.contact_terms(x_new[:9], x_new[9:], self.p.array, 0.0, 0.0)
        vel = E_new @ x_new[9:]
        return ((self.st_state == "slide" and self.s_st * vel[0] <= 0)
                or (self.sw_state == "slide" and self.s_sw * vel[2] <= 0))

    def stick_stance(self):
        """Events mode, S3: the stance foot sticks for the rest of the phase (S3 -> S1 dynamics)."""
        self.st_state = "stick"
        self.ctrl = self.make_controller()
        x = self.x
        self.g_ref, _, _ = _k.contact_terms(x[:9], x[9:], self.p.array, self.phi0_st, self.phi0_sw)
        self.x = self.project(x)
        self.rec.transition += "; slip stopped (model) at t = %.3f s" % self.t

    def guard_crossed(self, gprev, gv) -> bool:
        """The guard went from positive to at most zero after 30 % of the phase (a swing foot ahead of the stance)."""
        x = self.x
        if not (self.guards and gv is not None and gprev is not None and (self.t - self.t0) > 0.3 * self.T):
            return False
        ahead = True
        if self.sw_state == "free":
            pts = _k.body_states(x[:9], np.zeros(9), self.p.array, self.phi0_st)[0]
            O = _k.circle_centre(x[:9], self.p.array, self.phi0_st)
            ahead = pts[7, 0] - O[0] > 0
        return gprev > 0 >= gv and ahead

    def integrate(self) -> tuple[str, str]:
        """Step to the phase's end; returns (failure or "", end reason)."""
        t0, vc = self.t0, self.vc
        r = self.ctrl.evaluate(self.t, self.x[:9], self.x[9:])
        self.record(self.t, self.x, r)
        failure = self.check(self.t, self.x, r)
        self.rec.max_condition = r.condition
        gprev = self.guard_value(self.x, r)
        k = 0
        qddot = r.qddot  # the controller at (t, x), reused by the step's first stage
        while not failure and k < self.n_steps:
            x_new, t_new, r = self.step(k, qddot)
            # a sliding foot that stops: slip ends (S3 -> stick; in S4 the phase ends)
            stopped = self.stopped(x_new)
            failure = self.check(t_new, x_new, r)
            if failure:
                # the failing sample is not recorded: its forces (and after a diverged step, its state) are
                # not a motion of the model, and would enter the metrics (a step through a singularity
                # once gave q1 = 9000 rad); the phase ends at its last valid sample
                self.t = t_new
                break
            self.x, self.t = x_new, t_new
            qddot = r.qddot
            k += 1
            self.record(self.t, self.x, r)
            self.rec.max_condition = max(self.rec.max_condition, r.condition)
            if stopped:
                if self.guards or self.st_state != "slide" or self.sw_state != "free":
                    return failure, "guard" if self.guards else "slip_stop"
                self.stick_stance()
                qddot = None  # new controller and re-projected state
            if self.theta_phase and not self.guards and (vc.theta(self.x[:7]) - vc.theta_plus) / vc.dtheta >= 1.0:
                return failure, "theta"
            gv = self.guard_value(self.x, r)
            if self.guard_crossed(gprev, gv):
                return failure, "guard"
            gprev = gv
        return failure, "events"

    def finish(self, failure: str, end_reason: str):
        """The phase record: times, tracking, progress, status and completed fraction."""
        rec, out, vc, x, t, t0, T = self.rec, self.out, self.vc, self.x, self.t, self.t0, self.T
        rec.t_start, rec.t_end = t0, t
        res_all = np.array([o[8] for o in out], dtype=float)
        y_all = np.array([o[5] for o in out], dtype=float)
        rec.tracking_rms = float(np.sqrt(np.nanmean(res_all**2))) if res_all.size else float("nan")
        rec.output_rms = float(np.sqrt(np.nanmean(y_all**2))) if np.isfinite(y_all).any() else float("nan")
        if vc.parametrization == "theta" and self.theta0 is not None:
            th_end = vc.theta(x[:7])
            rec.theta_progress = (th_end - self.theta0) / vc.dtheta
        elif vc.parametrization == "time":
            rec.theta_progress = (t - t0) / T
        if not failure and end_reason == "events" and (self.theta_phase or self.guards):
            failure = (f"did not complete within {self.opts.guard_time_factor:g} x the recorded duration "
                       f"({rec.theta_progress:.0%} of the phase variable range)")
        if failure:
            rec.status = "failed"
            rec.failure = failure
            rec.failure_time = t
            rec.end_reason = "failure"
        else:
            rec.status = "ok"
            rec.end_reason = end_reason
        if rec.status == "ok":
            rec.completed_fraction = 1.0
        elif self.theta_phase and np.isfinite(rec.theta_progress):
            rec.completed_fraction = float(min(1.0, max(0.0, rec.theta_progress)))
        else:
            rec.completed_fraction = min(1.0, (t - t0) / T) if T > 0 else 1.0
        self.failed = bool(failure)


class _Integrator:
    def __init__(self, p: BipedParams, opts: HybridOptions):
        self.p = p
        self.opts = opts
        self.weight = p.total_mass * p.gravity
        self.leg = p.thigh_length + p.shank_length
        self.last_impact = None  # the impact of the last transition that had one (see HybridResult.impacts)

    # -- one phase -----------------------------------------------------------------------
    def run_phase(self, spec: PhaseSpec, q, qd, t0, phi0_st, phi0_sw, rec: PhaseRecord, out, vc=None):
        """Integrate one phase from ``(q, qd)`` at ``t0``; samples are appended to ``out``, the outcome to ``rec``.

        Returns ``(q, qd, t, phi0_st, phi0_sw, ok)`` at the phase's last valid sample.
        """
        run = _PhaseRun(self, spec, q, qd, t0, phi0_st, phi0_sw, rec, out, vc)
        failure, end_reason = run.integrate()
        run.finish(failure, end_reason)
        x = run.x
        return x[:9].copy(), x[9:].copy(), run.t, phi0_st, phi0_sw, not run.failed

    # -- transitions -----------------------------------------------------------------------
    def ankle_impulse(self, res, qd_minus, nxt: PhaseSpec, swap: bool):
        """Impulsive ankle torques (the paper's ``M``, model.md §3): both ankles at the next phase's rates, or as near
        as the friction cones of both feet's impulses allow (trailing foot kept down).

        ``qdot^+ = delta qdot^- + delta_tau tau`` is linear in ``tau``; the two ankle torques
        (``u6``, ``u7``, conjugate to q6, q7) are solved so that the post-impact ankle rates
        equal the measured rates at the start of the next phase (in the new labels). Without
        them a light rolling foot "slaps": the impact spins its ankle at tens of rad/s.
        """
        target = np.asarray(nxt.qdot0, dtype=float)
        # prelabel coordinates 5 (swing ankle) and 6 (stance ankle); after a leg swap they are
        # the new stance (q7) and swing (q6) ankles
        want = np.array([target[6], target[5]]) if swap else np.array([target[5], target[6]])
        if not np.all(np.isfinite(want)):
            return None
        A = res.delta_tau[[5, 6]][:, [4, 5]]
        b = want - (res.delta @ qd_minus)[[5, 6]]
        try:
            x = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            return None
        tau = np.zeros(6)
        tau[4:6] = x
        # both feet stay down through the impact only with impulses inside their friction cones (the
        # normal impulse >= 0): the ankle impulses are the ones closest to the measured ankle rates for
        # which both impulses are physical (a 2-variable QP; unconstrained it is the solve above)
        if res.trailing == "stick" and res.leading == "stick" and res.impulse_map is not None:
            from slippipe.control.controllers import solve_qp

            mu = self.opts.mu_s
            imp0 = res.impulse_map[:, :9] @ qd_minus
            Ji = res.impulse_map[:, 9 + 4:9 + 6]
            G, h = [], []
            for ix, iy in ((0, 1), (2, 3)):
                for sgn in (1.0, -1.0):
                    G.append(sgn * Ji[ix] - mu * Ji[iy])
                    h.append(-(sgn * imp0[ix] - mu * imp0[iy]))
            H = A.T @ A
            H = H + 1e-12 * np.trace(H) * np.eye(2)
            x2, _ = solve_qp(H, -(A.T @ b), np.array(G), np.array(h))
            if np.all(np.isfinite(x2)):
                tau[4:6] = x2
        return tau

    def _keep_impact(self, q_td, qd_minus, res, tau, swap, prev: PhaseSpec, nxt: PhaseSpec):
        self.last_impact = {
            "phase": nxt.name, "phase_before": prev.name, "stance_side_before": prev.stance_side, "q": np.asarray(q_td, dtype=float).copy(),
            "qdot_minus": np.asarray(qd_minus, dtype=float).copy(),
            "qdot_plus": np.asarray(res.qdot_plus_prelabel, dtype=float).copy(),
            "impulses": np.asarray(res.impulses, dtype=float).copy(),
            "tau": np.zeros(6) if tau is None else np.asarray(tau, dtype=float).copy(),
            "relabel": bool(swap), "outcome": f"{res.trailing}/{res.leading}", "message": res.message}

    def transition(self, prev: PhaseSpec, nxt: PhaseSpec, q, qd, phi0_st, phi0_sw, rec: PhaseRecord):
        p = self.p
        self.last_impact = None
        swap = prev.stance_side != nxt.stance_side
        if prev.kind in SS_KINDS and nxt.kind in DS_KINDS:
            g, _, _ = _k.contact_terms(q, qd, p.array, phi0_st, phi0_sw)
            rec.touchdown_clearance_m = float(g[3])
            # put the touching-down foot on the floor (positions only; the impact sets the velocities)
            q_td, _ = project_to_constraints(q, qd, p, mode=("stick", "stick"), phi0_st=phi0_st, phi0_sw=phi0_sw)
            lead = "slide" if (_mode_states(nxt.mode)[1 if not swap else 0] == "slide") else "stick"
            trail = "stick"
            if _mode_states(nxt.mode)[0 if not swap else 1] == "slide":
                trail = "slide"
            res = impact_map(q_td, qd, p, mu=nxt.mu, mu_s=self.opts.mu_s, leading=lead, trailing=trail,
                             relabel=swap, phi0_st=phi0_st)
            tau_note = ""
            if self.opts.ankle_impulse:
                tau = self.ankle_impulse(res, qd, nxt, swap)
                if tau is not None:
                    res = impact_map(q_td, qd, p, mu=nxt.mu, mu_s=self.opts.mu_s, leading=lead, trailing=trail,
                                     relabel=swap, phi0_st=phi0_st, tau_imp=tau)
                    tau_note = f"; ankle impulses {tau[4]:.3g}, {tau[5]:.3g} N*m*s"
            rec.transition = f"impact ({res.trailing}/{res.leading}): {res.message}{tau_note}"
            self._keep_impact(q_td, qd, res, tau if self.opts.ankle_impulse else None, swap, prev, nxt)
            return res.q_plus, res.qdot_plus, res.phi0_st_after, res.phi0_sw_after
        if prev.kind in SS_KINDS and nxt.kind in SS_KINDS and swap:
            # a step without recorded double stance: plastic impact, trailing foot free
            q_td, _ = project_to_constraints(q, qd, p, mode=("stick", "stick"), phi0_st=phi0_st, phi0_sw=phi0_sw)
            lead = "slide" if _mode_states(nxt.mode)[0] == "slide" else "stick"
            tau = None
            if nxt.impulse_gain is not None:
                tau = np.asarray(nxt.impulse_gain, dtype=float) * float(-qd[0])
            res = impact_map(q_td, qd, p, mu=nxt.mu, mu_s=self.opts.mu_s, leading=lead, trailing="free",
                             relabel=True, phi0_st=phi0_st, tau_imp=tau)
            rec.transition = f"impact (free/{res.leading}): {res.message}"
            self._keep_impact(q_td, qd, res, tau, True, prev, nxt)
            if tau is not None:
                rec.transition += f"; invariant ankle impulses {tau[4]:.3g}, {tau[5]:.3g} N*m*s"
            return res.q_plus, res.qdot_plus, res.phi0_st_after, res.phi0_sw_after
        if swap:
            q2, qd2 = relabel(q, qd, p, phi0_st=phi0_st, phi0_sw=phi0_sw)
            rec.transition = "relabel (identity map, Eq. 8)"
            return q2, qd2, phi0_sw, phi0_st
        rec.transition = "identity (Eq. 8)"
        return q, qd, phi0_st, phi0_sw


def _hip_height(q, p: BipedParams) -> float:
    """Hip height above the floor, m (model.md §1.3: O_y - (Rot(beta_SF) c)_y + l_s cos beta_SS + l_t cos beta_ST)."""
    ss, st, sf = q[0], q[0] + q[1], q[0] + q[6]
    ankle_y = q[8] + p.foot_radius - (math.sin(sf) * p.foot_centre_x + math.cos(sf) * p.foot_centre_y)
    return ankle_y + p.shank_length * math.cos(ss) + p.thigh_length * math.cos(st)


def _start_state(spec: PhaseSpec, p: BipedParams):
    """Measured state of a phase projected onto its contact constraints."""
    q = np.asarray(spec.q0, dtype=float).copy()
    qd = np.asarray(spec.qdot0, dtype=float).copy()
    st, sw = _mode_states(spec.mode)
    beta = _k.absolute_angles(q)
    phi0_st, phi0_sw = float(beta[6]), float(beta[5])
    q[7:9] = 0.0
    if st == "stick":
        qd[7:9] = 0.0
    else:
        qd[8] = 0.0
    if sw != "free":
        tgt = np.full(4, np.nan)
        q, qd = project_to_constraints(q, qd, p, mode=(st, sw), phi0_st=phi0_st, phi0_sw=phi0_sw, g_target=tgt)
    return q, qd, phi0_st, phi0_sw


def simulate_hybrid(phases, p: BipedParams, *, options: HybridOptions = HybridOptions()) -> HybridResult:
    """Integrate the closed loop through a sequence of recorded phases.

    Parameters
    ----------
    phases : sequence of PhaseSpec
        Consecutive recorded phases (each starts where the previous ended).
    p : BipedParams
        Model parameters.
    options : HybridOptions
        Gains, switching, step, friction and failure thresholds.

    Returns
    -------
    HybridResult
    """
    phases = list(phases)
    if not phases:
        raise ParameterError("simulate_hybrid: no phases to simulate")
    integ = _Integrator(p, options)
    impacts: list = []
    out: list = []
    idx: list = []
    records = []
    used: list = []
    q, qd, phi0_st, phi0_sw = _start_state(phases[0], p)
    t = phases[0].t_start
    alive = True
    for i, spec in enumerate(phases):
        rec = PhaseRecord(name=spec.name, kind=spec.kind, mode=_mode_name(spec.mode),
                          t_start_recorded=spec.t_start, t_end_recorded=spec.t_end, t_start=t, t_end=t,
                          completed_fraction=0.0, status="skipped")
        if i > 0 and spec.kind in options.start_measured:
            if alive and records[-1].status == "ok" and phases[i - 1].kind in SS_KINDS and spec.kind in DS_KINDS:
                # the strike of the simulated single stance is still an impact of the model: its impulses are
                # kept (HybridResult.impacts, used=False), although the phase starts from its recorded state
                try:
                    integ.transition(phases[i - 1], spec, q, qd, phi0_st, phi0_sw, PhaseRecord(**{**rec.__dict__}))
                except Exception:  # noqa: BLE001 -- no consistent impact: nothing to keep
                    integ.last_impact = None
                if integ.last_impact is not None:
                    impacts.append({**integ.last_impact, "time": t, "used": False})
            q, qd, phi0_st, phi0_sw = _start_state(spec, p)
            t = spec.t_start
            rec.restarted = True
            rec.transition = "started from its measured state (start_measured)"
            alive = True
        elif i > 0:
            if alive:
                t_strike = t
                try:
                    q, qd, phi0_st, phi0_sw = integ.transition(phases[i - 1], spec, q, qd, phi0_st, phi0_sw, rec)
                    if integ.last_impact is not None:
                        impacts.append({**integ.last_impact, "time": t_strike, "used": True})
                except Exception as exc:  # a transition that has no solution is a failure of this phase
                    alive = False
                    rec.failure = f"transition failed: {exc}"
            if not alive:
                if not options.restart:
                    rec.status = "skipped"
                    rec.failure = rec.failure or "not reached (an earlier phase failed)"
                    records.append(rec)
                    used.append(None)
                    continue
                q, qd, phi0_st, phi0_sw = _start_state(spec, p)
                t = spec.t_start  # a restart re-synchronizes the clock with the recording
                rec.restarted = True
        best = None
        tried = []
        cands = spec.candidates
        if spec.refit is not None and i > 0 and not rec.restarted:
            tied = []
            for vc in cands:
                try:
                    tied.append(spec.refit(vc, q[:7], qd[:7]))
                except (ParameterError, np.linalg.LinAlgError) as exc:
                    rec.transition += f"; start not tied ({exc})"
                    tied.append(vc)
            cands = tuple(tied)
        for ci, vc in enumerate(cands):
            trial_rec = PhaseRecord(**{**rec.__dict__})
            buf: list = []
            res = integ.run_phase(spec, q, qd, t, phi0_st, phi0_sw, trial_rec, buf, vc=vc)
            trial_rec.candidate = ci
            tried.append(f"{ci}:{trial_rec.status}@{trial_rec.completed_fraction:.2f}")
            if best is None or trial_rec.completed_fraction > best[0].completed_fraction + 1e-12:
                best = (trial_rec, buf, res)
            if trial_rec.status == "ok":
                best = (trial_rec, buf, res)
                break
        rec, buf, (q, qd, t, phi0_st, phi0_sw, alive) = best
        if rec.failure.startswith("transition failed") and rec.status == "ok":
            # the phase ran (from its measured state) but the chain broke at its transition: not a success
            rec.status = "failed"
            rec.failure_time = rec.t_start
            rec.failure += "; the phase was restarted from its measured state"
        used.append(cands[rec.candidate])
        rec.tried = ", ".join(tried) if len(spec.candidates) > 1 else ""
        out.extend(buf)
        idx.extend([i] * len(buf))
        records.append(rec)
    if not out:
        raise ParameterError("simulate_hybrid: nothing was simulated")
    cols = list(zip(*out))
    return HybridResult(time=np.array(cols[0]), q=np.array(cols[1]), qdot=np.array(cols[2]), u=np.array(cols[3]),
                        forces=np.array(cols[4]), y=np.array(cols[5]), condition=np.array(cols[6]),
                        contact_x=np.array(cols[7]), phase_index=np.array(idx, dtype=int), phases=records,
                        constraints=used, tracking_residual=np.array(cols[8]), impacts=impacts)
