"""Closed-loop hybrid simulation of the 9-DOF biped walking and slipping.

The physics is :mod:`slippipe.model` only: ``D, C qdot, G`` and the contact
Jacobians (the same bordered KKT solve as :func:`slippipe.model.contact_solve`,
whose mode matrices it uses), :func:`slippipe.model.impact_map` at every
touchdown, :func:`slippipe.model.stick_test` when a sliding foot stops, and
:func:`slippipe.model.relabel` when the non-slipping stance foot lifts off in
double-stance slip (model.md §8.2).

Controller (model.md §3, written here independently of the ``validate``
controllers):

* single stance, sticking (S1) or sliding (S3): feedback linearization of the
  Bezier virtual constraints ``q2..q7 = h(theta)``, ``theta = -(q1 + q2/2)``
  (``u = (L_g L_f h)^-1 (v - L_f^2 h)`` with the accelerations of the
  mode's KKT solve);
* double stance (S2) and double-stance slip (S4i, S4ii): the leading leg's
  ``[q1 q2 q3 q5 q7]`` (leading-leg labels) track Bezier curves in the
  normalized time since touchdown (fully actuated, paper Eq. 4). The one
  torque direction left over moves nothing; it sets the internal floor force
  between the feet, chosen so that both feet have the same ``F_x / F_n``. The
  trailing foot lifts off when its normal force reaches 0 (force-based
  guard, model.md §2.4).

Weight transfer (S2): the trailing knee is traded, in least squares, against a smooth ramp of the trailing
foot's normal force from its post-impact value to zero at the end of the template double stance, so that
the foot unloads before it lifts. Double-stance slip (S4i, the leading heel slides while the trailing foot
sticks): the same least-squares trade goes on (``SLIP_WEIGHT_TRANSFER``; the subject keeps transferring the
weight until the response to the slip), which lets the slipping heel run on; the torque direction left over
keeps the slipping heel loaded (at least 5 % of body weight). Measured at 1.75 m, 70 kg, mu 0.04 (2026-12-15,
before the friction-sign fix of a sliding foot whose velocity reverses; since then 4.9 cm on mu 0.04 and
6.6 cm on mu 0.03, the scenario's default): the heel slid 7.0 cm (3.1 cm with the least-torque choice alone), the recovery needs at most 3.9 N*m/kg; the trailing
knee's tracking limits the trade, and the trailing foot still carries about one body weight when it lifts at
the end of S4i.

Failure (a failed recovery): the controller's torques exceed the subject's strength
(``TORQUE_LIMIT_NM_PER_KG``) for ``SATURATION_FAIL_S``, the hip drops below the fall height, the phase
rate becomes <= 0 (the walker falls back; the paper's xi2 crossing zero) or the controller diverges.
The failure is recorded (time, reason, contact mode) and the simulation goes on with viscous joints only:
the body collapses until the hip has dropped the harness slack (``HARNESS_DROP_M`` at 1.75 m, in proportion to
the leg: :func:`~.body.harness_slack_m`) below its height at the failure, where the harness rope becomes taut
(``harness_catch``). From then on the rope pulls the hip up (vertically: the rope
runs to a trolley on an overhead rail that follows the subject) as a stiff spring-damper
(``HARNESS_STRETCH_M``, ``HARNESS_DAMPING_RATIO``; :func:`harness_force`), a generalized force
``J_hip^T (0, F)`` in the dynamics, for ``HARNESS_HOLD_S`` or until the feet leave the floor (the body hangs
in the harness), which ends the recording. The rope force of every sample is in ``HybridLog.harness``
(0 while slack: walks and recovered slips).

Mode switches: touchdown when the swing clearance reaches 0 while the swing
contact point moves down, in the second half of the step (phase s > 0.5); a
sticking foot slides when its friction margin ``mu F_n - |F_x|`` reaches 0
(``s = -sign F_x``); a sliding foot is tested with
:func:`~slippipe.model.stick_test` when its slip velocity crosses 0 (it sticks if the static cone holds it,
else it slides on the other way with its friction sign flipped: ``slip_reversal``). A foot that starts to
slide from rest (slip onset, or a reversal) and moves against its slip sign within the first step slides the
other way from the start of that step (the step is redone); if it moves against either sign, its friction
takes the sign of its velocity at the end of the step. So every sliding foot's kinetic friction opposes its
velocity at every sample.
Events are located by bisection of the RK4 step to 1e-9 of a step.

Slippery-floor pieces (opt-in; the walking scenarios use none of them; the skating scenario uses the slip phase,
the lift-off blend, the sliding trailing impacts, the gliding double stance and the consistent slip outcomes):
a phase with a slip term (``build_constraints(
phase_slip_gain_rad_per_m=)``; the S3 decoupling matrix of the walking phase is singular in mid-stance), a
blend of the single-stance reference after each lift-off (``liftoff_blend_s``), sliding or lifting trailing
feet under a touchdown impact (``trailing_slide_impacts``), the stride tracked when both feet slide
(``glide_double_stance``), a step-to-step speed feedback on the swing hip (``speed_feedback``) and
closed-loop consistent slip outcomes (``consistent_slip_sign``: the slip direction at an onset and the
outcome of a stop are chosen so that the foot accelerates in its slip direction under the controller's
torques of the new mode, or stays in its cone; without it they are the open-loop choices, and a wrong one is
corrected by the re-decision from rest above).

Periodic orbits (:mod:`.periodic`): ``simulate_hybrid(start=SectionStart(...))`` starts just before a touchdown
from a state on the Poincare section (:func:`section_state`), ``stop_at_touchdown`` ends just before the n-th
touchdown with the section state in the log, and ``step_control`` is an event-based controller called with the
section state at every touchdown (the swing-hip offset of the next single stance).

The rooms: this module is the integrator loop (RK4 on the sample grid, guards, event bisection, failure and
harness checks) and its log; :mod:`.constraints` the virtual constraints (Bezier fits and blends);
:mod:`.plant` the controller glue (contact modes, the KKT-affine plant, the control law); :mod:`.transitions`
the contact and impact transitions; :mod:`.body` the floor, the contact and hip geometry and the harness. The
names other code imports from here are re-exported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model import (
    BipedParams,
    contact_jacobians,
    contact_vectors,
    dynamics_vectors,
    mode_name,
)
from .body import (  # noqa: F401 - re-exported: importers use slippipe.simulate.hybrid
    HARNESS_DAMPING_RAMP_M,
    HARNESS_DAMPING_RATIO,
    HARNESS_DROP_M,
    HARNESS_HOLD_S,
    HARNESS_STRETCH_M,
    Floor,
    _contact_x,
    _hip_height,
    harness_force,
    harness_generalized_force,
    harness_slack_m,
    harness_stretch_m,
    hip_jacobian,
)
from .constraints import (  # noqa: F401 - re-exported
    DS_OUTPUTS,
    PHASE_VECTOR,
    Bezier,
    VirtualConstraints,
    _add_swing_offset,
    _bezier_extrap,
    _binom,
    _blend,
    build_constraints,
    fit_bezier,
)
from .plant import (  # noqa: F401 - re-exported
    _H0,
    _I9,
    _MODE_CACHE,
    _T9,
    COLLAPSE_DAMPING_NMS_PER_KG,
    HEEL_LOAD_FRACTION,
    KNEE_SIGMA_RAD_S2,
    LOAD_SIGMA_END,
    LOAD_SIGMA_FRACTION,
    SLIP_WEIGHT_TRANSFER,
    TORQUE_LIMIT_LEG_M,
    TORQUE_LIMIT_NM_PER_KG,
    SimulationFailed,
    _copy,
    _liftoff_offset,
    _Mode,
    _mode_key,
    _mode_mats,
    _mode_mats_uncached,
    _perp,
    _Plant,
    _set_liftoff,
    _set_transition,
    _slip_accel,
    _speed_offset,
    torque_limit_nm,
)
from .template import GaitTemplate
from .transitions import (  # noqa: F401 - re-exported
    REST_SPEED_M_S,
    SLIP_ACCEL_TOL_M_S2,
    _align_slip_signs,
    _consistent_stop,
    _transition,
)

__all__ = ["Bezier", "fit_bezier", "VirtualConstraints", "build_constraints", "Floor", "HybridLog",
           "simulate_hybrid", "SimulationFailed", "SectionStart", "section_state", "harness_force", "hip_jacobian"]

#: The collapse after a failure is given up when a rate exceeds this, rad/s or m/s (the model has left its valid
#: range: measured 2026-12-24, a slip-fall at 1.65 m on mu 0.1 slid 4e11 m without this bound).
COLLAPSE_MAX_RATE = 50.0
#: ... or when a foot's floor force exceeds this many body weights. A rigid sliding foot under Coulomb friction
#: can jam (Painleve's paradox: the normal force that keeps it on the floor grows without bound as the
#: contact's normal compliance through the friction tends to 0), and the force of that jam is not one a shoe
#: sensor would record: measured 2026-12-25, a slip-fall at 1.95 m, 52 kg, mu 0.03 (seed 3019), 0.27 s into its
#: collapse, a flailing foot that landed on the dry floor slid with 31.9 body weights (20 kN in the shoe log)
#: for 4 ms. The largest foot force of an accepted walk, slip or collapse is 3.3 body weights (2026-12-25).
COLLAPSE_MAX_FOOT_FORCE_BW = 6.0
#: A recovery fails when the controller's torques stay saturated for this long, s.
SATURATION_FAIL_S = 0.004


@dataclass
class HybridLog:
    """Samples and events of one closed-loop simulation (model coordinates; SI).

    Attributes
    ----------
    time : ndarray, shape (n,)
        s.
    q, qdot : ndarray, shape (n, 9)
        State in the labels of each sample.
    u : ndarray, shape (n, 6)
        Joint torques, N*m.
    forces : ndarray, shape (n, 4)
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]`` on the feet, N.
    stance_right : ndarray of bool, shape (n,)
        True where the stance label is the right leg.
    mode : list of str
        Contact mode per sample.
    phi0 : ndarray, shape (n, 2)
        ``phi0_st, phi0_sw`` per sample, rad.
    events : list of dict
        ``{"time", "kind", "side", ...}``: foot_strike, foot_off, slip_start,
        slip_end, fall.
    outcome : str
        "completed" or "fall" (with the reason in ``message``).
    message : str
    section, section_mode
        The section state and stance mode of ``stop_at_touchdown``.
    harness : ndarray, shape (n,)
        Tension of the harness rope on the hip, N (0 while it is slack).
    """

    time: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    stance_right: np.ndarray
    mode: list
    phi0: np.ndarray
    events: list = field(default_factory=list)
    outcome: str = "completed"
    message: str = ""
    section: np.ndarray | None = None
    section_mode: tuple | None = None
    harness: np.ndarray | None = None


def section_state(q: np.ndarray, qd: np.ndarray, xs_ref: float) -> np.ndarray:
    """State on the Poincare section just before a touchdown, in the stance labels of the ending step.

    ``[q1..q7 (rad), x_s - x_s,lift-off (m), q1dot..q7dot (rad/s), x_s dot (m/s)]``, shape (16,). The
    floor is uniform, so the absolute stance abscissa does not enter the closed loop (the model's
    ``D, C, G`` do not depend on ``x_s``; the phase only on its change since the lift-off); ``y_s`` and
    its rate are 0 on the floor.
    """
    return np.concatenate([q[:7], [q[7] - xs_ref], qd[:7], [qd[7]]])


def _rk4(plant, t, x, h, m):
    def f(tt, xx):
        u, qdd, _ = plant.control(tt, xx[:9], xx[9:], m)
        return np.concatenate([xx[9:], qdd])
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate_hybrid(p: BipedParams, vc: VirtualConstraints, tp: GaitTemplate, *, floor: Floor, duration_s: float,
                    dt_s: float = 1e-3, kp: float = 400.0, kd: float = 40.0, fall_hip_height_m: float | None = None,
                    start_side: str = "right", load_sigma_end: float | None = None,
                    liftoff_blend_s: float | None = None, trailing_slide_impacts: bool = False,
                    glide_double_stance: bool = False, speed_feedback: tuple | None = None,
                    consistent_slip_sign: bool = False, start=None, stop_at_touchdown: int | None = None,
                    step_control=None) -> HybridLog:
    """Run the closed loop from the template's touchdown state (or from a state just before a touchdown).

    Parameters
    ----------
    p : BipedParams
        Model parameters.
    vc : VirtualConstraints
        Controller constraints.
    tp : GaitTemplate
        Template (initial state: its touchdown configuration and velocity).
    floor : Floor
        Friction of the contacts.
    duration_s : float
        Simulated time, s.
    dt_s : float, default 1e-3
        RK4 step and sample interval, s.
    kp, kd : float, default 400.0, 40.0
        Output PD gains, 1/s^2 and 1/s.
    fall_hip_height_m : float, optional
        A fall is declared when the hip drops below this height (default 0.6 of the leg length).
    start_side : {"right", "left"}, default "right"
        Stance leg of the first double stance.
    load_sigma_end : float, optional
        Weight transfer: the trailing foot's force scale at the end of double
        stance as a fraction of ``LOAD_SIGMA_FRACTION`` (default
        ``LOAD_SIGMA_END``; 1 keeps it constant, a gentler transfer).
    liftoff_blend_s : float, optional
        If given, the single-stance reference starts at the outputs and rates
        just after each lift-off and blends into ``h(theta)`` over this time
        (s), as the double-stance reference does after a touchdown; None (the
        walking scenarios) tracks ``h(theta)`` with the PD loop from the
        lift-off on.
    trailing_slide_impacts : bool, default False
        Let the trailing foot slide under a touchdown impact when no outcome
        with it sticking is consistent (a uniformly slippery floor); False
        refuses such a touchdown.
    glide_double_stance : bool, default False
        With both feet sliding in double stance (S4ii) also track the trailing
        hip, so that the stride keeps the template's; False leaves that degree
        of freedom to the least-torque choice.
    speed_feedback : (float, float), optional
        ``(v_ref_m_s, gain_rad_per_m_s)``: at each lift-off the swing hip's
        end-of-step angle is offset by ``gain (v - v_ref)`` (clipped to 0.3 rad;
        ``v`` = phase rate x leg length), a longer step when faster (foot
        placement, which brakes a sliding gait); None: no offset.
    consistent_slip_sign : bool, default False
        Choose the outcome of a slip onset or of a sliding foot coming to rest
        so that it is consistent with the closed loop (the controller's
        torques change with the contact mode): a sliding foot accelerates in
        its slip direction, a sticking one stays in its friction cone. False
        keeps the open-loop choice (``s = -sign F_x`` of the sticking
        solution, :func:`~slippipe.model.stick_test` with the torques of the
        moment); a foot that then moves against its slip sign from rest is
        re-decided either way (module docstring).
    start : SectionStart, optional
        Start just before a touchdown from this state on the Poincare section
        (:func:`section_state`; the touchdown impact is applied at t = 0)
        instead of from the template's touchdown state. The uniform floor
        ``floor.mu`` is assumed (no patches).
    stop_at_touchdown : int, optional
        End the simulation just before the n-th touchdown after the start
        (not counting the one applied to ``start``); the state there is in
        ``HybridLog.section`` (:func:`section_state`) with the contact mode
        of the stance foot in ``HybridLog.section_mode``.
    step_control : callable, optional
        Step-to-step (event-based) controller: called with the section state
        just before every touchdown (:func:`section_state`); it returns the
        swing-hip offset (rad, :func:`_add_swing_offset`) of the single
        stance after that touchdown. Replaces ``speed_feedback``.

    Returns
    -------
    HybridLog
        ``outcome="fall"`` after a failed recovery: the ``fall`` event
        (time, reason, contact mode, touchdowns so far, hip height) and, at
        the end of the collapse, a ``harness_catch`` event.
    """
    plant = _Plant(p, vc, kp, kd, load_sigma_end=load_sigma_end, liftoff_blend_s=liftoff_blend_s,
                   trailing_slide_impacts=trailing_slide_impacts, glide_double_stance=glide_double_stance,
                   speed_feedback=speed_feedback, consistent_slip_sign=consistent_slip_sign,
                   step_control=step_control)
    leg = p.thigh_length + p.shank_length
    fall_h = 0.6 * leg if fall_hip_height_m is None else fall_hip_height_m
    x, m = _template_start(p, vc, tp, floor, start_side)
    run = _Run(p=p, vc=vc, tp=tp, floor=floor, plant=plant, dt_s=dt_s, fall_h=fall_h,
               stop_at_touchdown=stop_at_touchdown, x=x, m=m)
    if start is not None:
        run.x, run.m, evs = _start_at_section(start, p, plant, floor, tp)
        run.events.extend(evs)
    # a starting contact that already needs more than its friction slides at once
    run.settle()
    run.record(run.t, run.x, run.m)
    run.n_steps = int(round(duration_s / dt_s))
    while run.k < run.n_steps:
        if not run.step():
            break
    return run.log()


def _template_start(p: BipedParams, vc: VirtualConstraints, tp: GaitTemplate, floor: Floor, start_side: str):
    """State and mode at the template's touchdown: double stance, the velocity projected on its constraints."""
    # initial state: template touchdown, double stance (velocity from the template's differences)
    q0 = tp.q[0].copy()
    qd0 = (-3 * tp.q[0] + 4 * tp.q[1] - tp.q[2]) / (tp.time[2] - tp.time[0])  # second-order one-sided
    qd0[7:] = 0.0
    m = _Mode("stick", "stick", lead_is_stance=True, t_td=0.0, stance_side=start_side, phi0_st=tp.phi0,
              phi0_sw=0.0, mu_st=floor.mu, mu_sw=floor.mu)
    # the trailing foot's phi0 so that its x_s is its contact abscissa -L
    _, g_sw = contact_vectors(q0, p, phi0_st=m.phi0_st, phi0_sw=0.0)
    m.phi0_sw = (g_sw[0] + tp.step_length_m) / p.foot_radius
    xc0 = _contact_x(q0, p, m)
    m.mu_st, m.edge_st, m.mus_st = floor.at(xc0[0]), floor.next_edge(xc0[0]), floor.static_at(xc0[0])
    m.mu_sw, m.edge_sw, m.mus_sw = floor.at(xc0[1]), floor.next_edge(xc0[1]), floor.static_at(xc0[1])
    E, _ = contact_jacobians(q0, qd0, p)
    # project the velocity on the double-stance constraints (D-metric)
    D, _, _ = dynamics_vectors(q0, qd0, p)
    DinvKt = np.linalg.solve(D, E.T)
    qd0 = qd0 - DinvKt @ np.linalg.solve(E @ DinvKt, E @ qd0)
    _set_transition(m, q0, qd0, vc)
    return np.concatenate([q0, qd0]), m


@dataclass
class _Samples:
    """The samples of a run so far, one list entry per sample (the columns of :class:`HybridLog`)."""

    times: list = field(default_factory=list)
    qs: list = field(default_factory=list)
    qds: list = field(default_factory=list)
    us: list = field(default_factory=list)
    fs: list = field(default_factory=list)
    sides: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    phis: list = field(default_factory=list)
    ropes: list = field(default_factory=list)


@dataclass
class _Run:
    """One closed-loop run of :func:`simulate_hybrid`: the model and plant, and the loop's state and log so far.

    ``t``, ``x``, ``m``: time (s), state and contact mode; ``k``: samples taken; ``n_td``: touchdowns so far;
    ``n_sat``: consecutive samples with a saturated torque; ``x_prev_guard``: the guard values at ``t``;
    ``redecided``: foot index -> time of its latest slip direction re-decided from rest; ``failure``: time and
    hip height of a failed recovery (empty while it holds), and the time the harness rope became taut.
    """

    p: BipedParams
    vc: VirtualConstraints
    tp: GaitTemplate
    floor: Floor
    plant: _Plant
    dt_s: float
    fall_h: float
    stop_at_touchdown: int | None
    x: np.ndarray
    m: _Mode
    t: float = 0.0
    k: int = 0
    n_steps: int = 0
    n_td: int = 0
    n_sat: int = 0
    x_prev_guard: dict = field(default_factory=dict)
    redecided: dict = field(default_factory=dict)
    failure: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    outcome: str = "completed"
    message: str = ""
    section: np.ndarray | None = None
    section_mode: tuple | None = None
    samples: _Samples = field(default_factory=_Samples)

    def record(self, tt, xx, mm):
        """Append the sample at ``tt`` (the controller's torques and floor forces, the rope's tension)."""
        u, _, F = self.plant.control(tt, xx[:9], xx[9:], mm)
        s = self.samples
        s.times.append(tt)
        s.qs.append(xx[:9].copy())
        s.qds.append(xx[9:].copy())
        s.us.append(u)
        s.fs.append(F)
        s.sides.append(mm.stance_side == "right")
        s.modes.append(str(mode_name((mm.st, mm.sw))))
        s.phis.append((mm.phi0_st, mm.phi0_sw))
        s.ropes.append(harness_force(xx[:9], xx[9:], self.p, self.plant.harness_y))

    def guards(self, tt, xx, mm):
        """Event functions (each crosses zero downward at its event)."""
        p, vc = self.p, self.vc
        q, qd = xx[:9], xx[9:]
        _, _, F = self.plant.control(tt, q, qd, mm)
        E, _ = contact_jacobians(q, qd, p)
        v = E @ qd
        out = {}
        if mm.sw == "free":
            _, g_sw = contact_vectors(q, p, phi0_st=mm.phi0_st, phi0_sw=mm.phi0_sw)
            s = (float(vc.c @ q) - vc.c[7] * mm.xs_ref - vc.theta_plus) / (vc.theta_minus - vc.theta_plus)
            out["touchdown"] = g_sw[1] if ((s > 0.5 or self.plant.collapsed) and v[3] < 0) else 1.0
        else:
            # either foot lifts when its normal force reaches zero: the trailing one at toe-off, the
            # leading one if a landing or slipping heel is unloaded again
            out["liftoff_st"] = F[1]
            out["liftoff_sw"] = F[3]
        xc = _contact_x(q, p, mm)
        for i, (state, edge) in enumerate(((mm.st, mm.edge_st), (mm.sw, mm.edge_sw))):
            if state != "free" and math.isfinite(edge):
                out[f"edge{i}"] = edge - xc[i]
        for i, (state, s_, mu_) in enumerate(((mm.st, mm.s_st, mm.mus_st), (mm.sw, mm.s_sw, mm.mus_sw))):
            if state == "stick":
                out[f"slip{i}"] = mu_ * F[2 * i + 1] - abs(F[2 * i])
            elif state == "slide":
                out[f"stop{i}"] = s_ * v[2 * i]
        return out, F

    def fail(self, tt, xx, mm, reason):
        """The recovery has failed: record why and where, and let the body collapse into the harness."""
        self.outcome, self.message = "fall", f"{reason} at t = {tt:.3f} s"
        self.failure.update(time=tt, hip_m=_hip_height(xx[:9], self.p, mm))
        self.events.append({"time": tt, "kind": "fall", "side": "", "reason": reason,
                            "mode": mode_name((mm.st, mm.sw)), "stance_side": mm.stance_side,
                            "touchdowns": self.n_td, "hip_height_m": self.failure["hip_m"]})
        self.plant.collapsed = True

    def stop(self, tt, reason):
        """The end of the simulation (the rope's becoming taut is the harness_catch event)."""
        self.events.append({"time": tt, "kind": "end", "side": "", "reason": reason})
        self.message = f"{self.message}; {reason}" if self.message else reason

    def settle(self):
        """After a mode switch at ``t``: a sticking foot of the new mode that already needs more than its friction
        slides at once (up to three switches), and a sliding foot that already moves against its slip sign slides
        the way it moves."""
        self.x_prev_guard, _ = self.guards(self.t, self.x, self.m)
        for _ in range(3):
            late = [n for n in ("liftoff_sw", "liftoff_st", "slip0", "slip1") if self.x_prev_guard.get(n, 1.0) < 0]
            if not late:
                break
            self.x, self.m, evs = _transition(late[0], self.t, self.x, self.m, self.p, self.plant, self.floor,
                                              self.n_td, self.tp)
            self.events.extend(evs)
            self.x_prev_guard, _ = self.guards(self.t, self.x, self.m)
        self.m, evs = _align_slip_signs(self.t, self.x, self.m, self.p)
        if evs:
            self.events.extend(evs)
            self.x_prev_guard, _ = self.guards(self.t, self.x, self.m)

    def step(self) -> bool:
        """One RK4 step to the next sample, or to the earliest event within it; False ends the run."""
        t_next = (self.k + 1) * self.dt_s
        h = t_next - self.t
        try:
            with np.errstate(over="raise", invalid="raise"):
                x_new = _rk4(self.plant, self.t, self.x, h, self.m)
                g_new, F_new = self.guards(t_next, x_new, self.m)
        except (np.linalg.LinAlgError, OverflowError, FloatingPointError) as exc:
            if self.failure:
                self.stop(self.t, f"the collapsing model leaves its valid range ({exc}) at t = {self.t:.3f} s")
                return False
            m = self.m
            self.fail(self.t, self.x, m,
                      f"the controller's posture demand diverges in mode {mode_name((m.st, m.sw))} ({exc})")
            self.x_prev_guard, _ = self.guards(self.t, self.x, self.m)
            return True
        # a sliding foot's velocity crossing zero (stop guard s v from > REST_SPEED_M_S to <= 0) is an event
        # (bisected below); a foot that entered its slide at rest (|v| <= REST_SPEED_M_S: slip onset, or the
        # reversal of a stop) and moves against its slip sign has no crossing to bisect: its slip direction
        # was wrong from the start of the step
        prev = self.x_prev_guard
        fired = [name for name in g_new if name in prev
                 and prev[name] > (REST_SPEED_M_S if name.startswith("stop") else 0.0) >= g_new[name]]
        from_rest = [name for name in g_new if name.startswith("stop") and name in prev
                     and abs(prev[name]) <= REST_SPEED_M_S and g_new[name] < 0.0]
        if from_rest and self._from_rest(from_rest, fired, t_next, x_new):
            return True
        if not fired:
            return self._advance(t_next, x_new, g_new, F_new)
        return self._event(fired, h)

    def _from_rest(self, from_rest, fired, t_next, x_new) -> bool:
        """A foot that entered its slide at rest moves against its slip sign within the step.

        The first time at this instant it slides the other way from ``t`` (the step is redone); if it moves
        against either direction and no other event fired, the step is taken and its friction takes the sign of
        its velocity. True when handled here; False when another event within the step is to be located first
        (this foot keeps its redone direction).
        """
        p = self.p
        i = int(from_rest[0][-1])
        m = self.m
        side = m.stance_side if i == 0 else ("left" if m.stance_side == "right" else "right")
        v_new = float((contact_jacobians(x_new[:9], x_new[9:], p)[0] @ x_new[9:])[2 * i])
        m = self.m = _copy(m)
        if self.redecided.get(i) != self.t:
            # first time at this instant: the foot slides the other way from t (the step is redone)
            self.redecided[i] = self.t
            if i == 0:
                m.s_st = -m.s_st
            else:
                m.s_sw = -m.s_sw
            self.events.append({"time": self.t, "kind": "slip_reversal", "side": side,
                                "cause": "moves against its slip direction from rest"})
            self.x_prev_guard, _ = self.guards(self.t, self.x, m)
            return True
        if not fired:
            # it moves against either slip direction from rest: take the step; the foot now moves, and its
            # kinetic friction opposes its velocity from here on (Coulomb)
            self.t, self.x = t_next, x_new
            self.k += 1
            if i == 0:
                m.s_st = math.copysign(1.0, v_new)
            else:
                m.s_sw = math.copysign(1.0, v_new)
            self.events.append({"time": self.t, "kind": "slip_reversal", "side": side,
                                "cause": "moves against either slip direction from rest"})
            self.m, evs = _align_slip_signs(self.t, self.x, m, p)
            self.events.extend(evs)
            self.x_prev_guard, _ = self.guards(self.t, self.x, self.m)
            self.record(self.t, self.x, self.m)
            return True
        # another event within the step: locate it first, this foot keeps its redone direction
        return False

    def _advance(self, t_next, x_new, g_new, F_new) -> bool:
        """Take a step without an event, then check the collapse (after a failure) or for a failure."""
        bw = self.p.total_mass * self.p.gravity
        f_max = float(np.max(np.abs(F_new))) / bw
        if self.failure and f_max > COLLAPSE_MAX_FOOT_FORCE_BW:
            # the jam of a rigid sliding foot (Painleve): the sample is not recorded, the collapse ends here; in
            # the catch (the rope taut) the recording ends with it, before the rope, the catch so far recorded
            jam = f"a foot force of {f_max:.1f} body weights, above {COLLAPSE_MAX_FOOT_FORCE_BW:g}: the jam of a rigid sliding foot"
            if self.plant.harness_y is not None:
                self.stop(self.t, f"harness catch: the recording ends {self.t - self.failure['t_taut']:.3f} s after "
                          f"the rope became taut, where the collapse leaves the model's range ({jam}) at "
                          f"t = {t_next:.3f} s")
            else:
                self.stop(self.t, f"the collapsing model leaves its valid range ({jam}) at t = {t_next:.3f} s")
            return False
        self.t, self.x = t_next, x_new
        self.k += 1
        hip_y = _hip_height(self.x[:9], self.p, self.m)
        self.x_prev_guard = g_new
        self.record(self.t, self.x, self.m)
        if self.failure:
            return self._collapse_goes_on(hip_y, F_new)
        return self._recovery_holds(hip_y, F_new)

    def _collapse_goes_on(self, hip_y: float, F_new) -> bool:
        """After a failure: the rope becomes taut, the body hangs or is held, or the model leaves its range."""
        t, x, m, p, plant, failure = self.t, self.x, self.m, self.p, self.plant, self.failure
        if not np.all(np.abs(x[9:]) <= COLLAPSE_MAX_RATE):
            self.stop(t, f"the collapsing model leaves its valid range (a rate above {COLLAPSE_MAX_RATE:g} rad/s "
                      f"or m/s) at t = {t:.3f} s")
            return False
        slack = harness_slack_m(p)
        if plant.harness_y is None and hip_y < failure["hip_m"] - slack:
            # the rope becomes taut: from here on it pulls the hip up (harness_force)
            plant.harness_y = failure["hip_m"] - slack
            failure["t_taut"] = t
            self.events.append({"time": t, "kind": "harness_catch", "side": "",
                                "reason": f"harness catch: the rope is taut at hip {hip_y:.3f} m, "
                                          f"{slack:.2f} m below its height at the failure"})
            self.x_prev_guard, _ = self.guards(t, x, m)
            return True
        if F_new[1] < -1e-6 * p.total_mass * p.gravity and (m.sw == "free" or F_new[3] < 0):
            self.stop(t, f"harness catch: the body hangs in the harness (the feet leave the floor at t = {t:.3f} s)"
                      if plant.harness_y is not None else
                      f"the body leaves the floor at t = {t:.3f} s before the harness rope is taut")
            return False
        if plant.harness_y is not None and t - failure["t_taut"] >= HARNESS_HOLD_S - 1e-9:
            self.stop(t, f"harness catch: the harness holds the body ({HARNESS_HOLD_S:.1f} s after the rope "
                      "became taut)")
            return False
        return True

    def _recovery_holds(self, hip_y: float, F_new) -> bool:
        """The failure checks of a sample: saturated torques, a low hip, a falling-back phase, a lifted stance."""
        t, x, m, p, plant = self.t, self.x, self.m, self.p, self.plant
        u_now = self.samples.us[-1]
        self.n_sat = self.n_sat + 1 if np.any(np.abs(u_now) > plant.u_max) else 0
        if self.n_sat * self.dt_s >= SATURATION_FAIL_S - 1e-12:
            j = int(np.argmax(np.abs(u_now)))
            self.fail(t, x, m, f"the recovery needs more than the subject's joint strength (q{j + 2} torque above "
                      f"{plant.u_max:.0f} N*m = {plant.u_max / p.total_mass:.3g} N*m/kg for "
                      f"{SATURATION_FAIL_S * 1e3:.0f} ms)")
        elif hip_y < self.fall_h:
            self.fail(t, x, m, f"hip height {hip_y:.3f} m < {self.fall_h:.3f} m")
        elif m.sw == "free" and float(self.vc.c @ x[9:]) <= 0.0:
            self.fail(t, x, m, "the walker stops and falls back (theta rate <= 0)")
        elif F_new[1] < -1e-6 * p.total_mass * p.gravity and m.sw == "free":
            self.fail(t, x, m, f"stance normal force {F_new[1]:.1f} N < 0 (the stance foot is pulled off the floor)")
            self.stop(t, "the model cannot continue without a stance foot")
            return False
        return True

    def _event(self, fired, h) -> bool:
        """Locate the earliest event of the step, apply it (or stop at the section) and settle the new mode."""
        located = self._locate(fired, h)
        if located is None:
            return False
        te, xe, ge = located
        name = min(fired, key=lambda n: ge.get(n, 1.0))
        name = next((n for n in fired if ge.get(n, 1.0) <= 0), name)
        m = self.m
        if name == "touchdown" and not self.failure:
            z_sec = section_state(xe[:9], xe[9:], m.xs_ref)
            if self.stop_at_touchdown is not None and self.n_td + 1 >= self.stop_at_touchdown:
                self.section, self.section_mode = z_sec, (m.st, m.s_st)
                self.record(te, xe, m)
                self.stop(te, f"section: just before touchdown {self.n_td + 1}")
                return False
            if self.plant.step_control is not None:
                self.plant.next_dq4 = float(self.plant.step_control(z_sec))
        try:
            self.x, self.m, evs = _transition(name, te, xe, m, self.p, self.plant, self.floor, self.n_td, self.tp)
        except SimulationFailed as exc:
            if not self.failure:
                self.fail(te, xe, m, str(exc))
            self.stop(te, f"no consistent contact outcome ({exc})")
            return False
        if name == "touchdown":
            self.n_td += 1
        self.events.extend(evs)
        self.t = te
        # a new mode whose sticking foot already needs more than its friction slides at once, and a sliding
        # foot of the new mode that already moves against its slip sign slides the way it moves
        self.settle()
        return True

    def _locate(self, fired, h):
        """Time, state and guards of the earliest event of the step (bisection of the step length); None when the
        model leaves its valid range meanwhile (the run ends)."""
        t, x, m = self.t, self.x, self.m
        lo, hi = 0.0, h
        try:
            with np.errstate(over="raise", invalid="raise"):
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    xm = _rk4(self.plant, t, x, mid, m)
                    gm, _ = self.guards(t + mid, xm, m)
                    if any(self.x_prev_guard[n] > 0 >= gm[n] for n in fired if n in gm):
                        hi = mid
                    else:
                        lo = mid
                xe = _rk4(self.plant, t, x, hi, m)
                te = t + hi
                ge, _ = self.guards(te, xe, m)
        except (np.linalg.LinAlgError, OverflowError, FloatingPointError) as exc:
            if not self.failure:
                self.fail(t, x, m, f"the controller's posture demand diverges in mode {mode_name((m.st, m.sw))} "
                          f"({exc})")
            self.stop(t, f"the model leaves its valid range while locating an event ({exc}) at t = {t:.3f} s")
            return None
        return te, xe, ge

    def log(self) -> HybridLog:
        """The run's samples and events."""
        s = self.samples
        return HybridLog(
            time=np.array(s.times), q=np.array(s.qs), qdot=np.array(s.qds), u=np.array(s.us), forces=np.array(s.fs),
            stance_right=np.array(s.sides), mode=s.modes, phi0=np.array(s.phis), events=self.events,
            outcome=self.outcome, message=self.message or "ok", section=self.section, section_mode=self.section_mode,
            harness=np.array(s.ropes),
        )


@dataclass(frozen=True)
class SectionStart:
    """A closed-loop state just before a touchdown (the Poincare section of :mod:`.periodic`).

    Attributes
    ----------
    z : ndarray, shape (16,)
        :func:`section_state`: ``[q1..q7, x_s - x_s,lift-off, q1dot..q7dot, x_s dot]`` (rad, m, rad/s, m/s).
    stance : {"stick", "slide"}
        Contact state of the stance foot.
    slip_sign : float
        Slip direction of a sliding stance foot (+1 forward), else 0.
    stance_side : {"right", "left"}, default "right"
        Physical side of the stance leg.
    """

    z: np.ndarray
    stance: str
    slip_sign: float
    stance_side: str = "right"


def _start_at_section(start: SectionStart, p, plant, floor: Floor, tp):
    """State and mode just after the touchdown that follows ``start`` (the impact applied at t = 0)."""
    z = np.asarray(start.z, dtype=float)
    q = np.concatenate([z[:7], [z[7], 0.0]])
    qd = np.concatenate([z[8:15], [z[15], 0.0]])
    mu = floor.mu
    m = _Mode(st=start.stance, sw="free", s_st=float(start.slip_sign) if start.stance == "slide" else 0.0,
              lead_is_stance=True, t_td=-10.0, stance_side=start.stance_side, phi0_st=0.0, phi0_sw=0.0,
              mu_st=mu, mu_sw=mu, mus_st=mu, mus_sw=mu, t_lo=-10.0, xs_ref=0.0)
    if plant.step_control is not None:
        plant.next_dq4 = float(plant.step_control(z))
    return _transition("touchdown", 0.0, np.concatenate([q, qd]), m, p, plant, floor, 0, tp)
