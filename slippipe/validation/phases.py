"""Measured inputs, options, and the recorded phases as simulation specs (issue 12; paper Secs. 2.2-2.4, 3.2-3.3).

:class:`TrialData` (measured q, phases, per-foot GRF) and :class:`ValidateOptions`; the model's inverse dynamics
of a measured motion (:func:`inverse_dynamics_grf`); :func:`build_phases`: the recorded phases fitted (Eq. 9) and
turned into :class:`~slippipe.control.hybrid.PhaseSpec` chains, with the torque weights of the double-stance law,
the slip friction and the measured forces that pin each double stance (:mod:`.ds_forces`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slippipe.control.constraints import DEFAULT_C, OUTPUTS, VirtualConstraint, selection_matrix
from slippipe.control.controllers import force_target_of, torque_direction
from slippipe.control.fit import GAMMA_GRID, fit_eq9, trapezoid_weights
from slippipe.control.hybrid import DS_KINDS, SS_KINDS, PhaseSpec
from slippipe.errors import ParameterError
from slippipe.model import INPUT_MATRIX
from slippipe.model import fast as _k  # unchecked fast path (slippipe.model.fast)
from slippipe.validation.subject import SubjectModel

from slippipe.validation.ds_forces import measured_contact_forces
from slippipe.validation.ds_start import DS_START_FRAMES, momentum_line_start, sliding_foot  # noqa: F401 (re-exported)

__all__ = ["TrialData", "ValidateOptions", "inverse_dynamics_grf", "build_phases", "surface_velocity",
           "touchdown_end_point", "MIN_PHASE_SAMPLES", "FN_LIMIT_BW", "FN_PEAK_RATIO_MAX", "RCOF_FN_MIN_BW"]

MIN_PHASE_SAMPLES = 3

#: Physiological limit of the normal ground reaction force on one foot in walking and slips, body weights.
#: Walking peaks at 1.0-1.5 BW (Keller et al. 1996, Clin. Biomech. 11:253-259: 1.2-1.5 BW up to 2.2 m/s;
#: Perry & Burnfield, Gait Analysis, 2nd ed., 2010: ~1.1 BW); even running's active peak stays near 2.5-2.8 BW
#: (Cavanagh & Lafortune 1980, J. Biomech. 13:397-406: 2.8 BW at 4.5 m/s). A predicted 3 BW in a walk or a slip
#: is not a force the body produces: it is a transient of the controller (docs/validate.md, "Forces").
FN_LIMIT_BW = 3.0
#: Predicted over measured peak F_n above which a problem line is written (and a phase flagged ``transient``).
FN_PEAK_RATIO_MAX = 1.5
#: The model's RCOF |F_x| / F_n is NaN where F_n is below this many body weights (touchdown, toe-off, swing):
#: the ratio of two small forces is not a friction demand.
RCOF_FN_MIN_BW = 0.05


@dataclass(frozen=True)
class TrialData:
    """Measured inputs of the validation (arrays; SI units).

    Parameters
    ----------
    trial_id : str
    time : numpy.ndarray, shape (n,)
        Frame times, s.
    q : numpy.ndarray, shape (n, 7)
        q1..q7 (rad, model.md §1.2, relabelled at every step; NaN unknown).
    stance : numpy.ndarray of str, shape (n,)
        Stance side per frame (``"left"``, ``"right"``, ``""``).
    intervals : sequence of (str, float, float)
        Recorded phases ``(kind, t_start, t_end)`` with kind S1..S4.
    grf : dict of str to (time, fx, fn)
        Per side, the sagittal GRF on the foot (N): forward ``F_x`` and vertical ``F_n`` at
        their own sample times (NaN where the foot is not on a plate).
    slips : sequence of dict, optional
        Recorded slips: ``side``, ``strike_time``, ``t_start``, ``t_end`` (s), ``distance_m``,
        ``peak_velocity_m_s``.
    x_s : dict of str to numpy.ndarray (n,), optional
        Measured contact abscissa per side (m), for slip velocities.
    com : numpy.ndarray, shape (n, 2), optional
        Marker-based whole-body COM in the sagittal frame (m), for the marker-COM baseline.
    grf_shoe : dict of str to (time, fx, fn), optional
        Per side, the in-shoe sensors' sagittal force on the foot (N), as ``grf``: with the plates it
        pins the double-stance law (:func:`measured_contact_forces`); the force metrics use the plates.
    harness : (time, force), optional
        The harness load cell (s, N; the C3D analog channel the outcome stage reads): from the first time it
        carries load the recorded body is held by a force the model does not have
        (:func:`slippipe.validation.falls.harness_catch_time`).
    slides : sequence of dict, optional
        Every slide of ``/slips`` (``side``, ``t_start``, ``t_end``, ``distance_m``), also those below the
        model-slip threshold: a double stance with one is not pinned by the measured forces (:func:`sliding_foot`).
    """

    trial_id: str
    time: np.ndarray
    q: np.ndarray
    stance: np.ndarray
    intervals: tuple
    grf: dict = field(default_factory=dict)
    slips: tuple = ()
    x_s: dict = field(default_factory=dict)
    com: np.ndarray | None = None
    grf_shoe: dict = field(default_factory=dict)
    harness: tuple | None = None
    slides: tuple = ()


@dataclass(frozen=True)
class ValidateOptions:
    """Options of :func:`validate_trial` (the stage's ``ValidateParams`` map onto these).

    Parameters
    ----------
    order : int
        Bezier order (default 12: see docs/validate.md, "Order and gamma").
    gamma : float or "auto"
        Eq. 9 acceleration weight (see :mod:`slippipe.control.fit`), or the smallest of
        :data:`~slippipe.control.fit.GAMMA_GRID` for which the phase completes.
    kp, kd : float
        Output PD gains (1/s^2, 1/s).
    switch : {"events", "guards"}
    mu : float
        Kinetic friction coefficient of sliding feet when the plates cannot give it.
    mu_s : float
        Static friction coefficient of the friction-cone check.
    dt : float
        Integration step, s.
    hybrid_invariant : bool
        Fit the single stances of each chain together, hybrid invariant (end points tied to the
        impact map, impulsive ankle torques; :mod:`slippipe.validation.invariant`), and simulate
        them the HZD way: the recorded double stances are dropped (instantaneous double support).
    r_u : tuple of 6 float, optional
        Double-stance torque direction; default from the inverse-dynamics torques of the
        trial's single-stance phases.
    restart : bool
        Restart from the measured state after a failed phase.
    ds_law : {"weighted", "r_u", "qp"}
        Double-stance torques: minimum ``sum (u_j / u_rms_j)^2`` with the RMS single-stance
        inverse-dynamics torques (always well posed), or the paper's ``r_u^T u = 0`` (both track
        the 5 outputs ``q_di`` exactly), or ``"qp"``: the contact-consistent least-squares law of
        :mod:`slippipe.control.controllers` on all seven joint coordinates (the measured double
        stance does not close the model's chain), with ``F_n >= 0`` and the friction cone
        (``mu_s``) held; its output-acceleration residual is reported per phase.
    ds_damping : float
        Torque regularization of the ``"qp"`` law (rad/s^2 per RMS single-stance torque).
    touchdown_end : bool
        End each single stance followed by a double stance on the touchdown surface: the smallest
        swing-leg change that puts the model's swing circle on the floor at the recorded strike
        (:func:`touchdown_end_point`), instead of the measured end point.
    tie_start : bool
        Tie ``alpha_0`` and ``alpha_1`` of each phase to the state it starts from (``y = 0``,
        ``ydot = 0`` at its start; Eq. 9 for the rest, end point still the data): a phase entered
        through a transition is re-fitted to the simulated state, a single stance started from
        its recorded state (``start="recorded"``, the first phase of a chain, a restart) is
        fitted through the measured ``q`` and ``qdot`` at its first frame. Without the tie the
        measured start is moved onto the constraint surface with the constraint's own slope
        (``qdot = h'(theta+) thetadot``), which on real walks changes the stance knee rate by up
        to 3 rad/s and the momentum of the unactuated q1 (median +16 %, up to +85 % at order 9,
        gamma 3e-5; +4 %, up to +37 % at order 12, gamma auto): the single stance then runs up to
        50 % fast (docs/validate.md). False keeps the data end points (pure Eq. 9 data mode).
    start : {"recorded", "chain"}
        ``"recorded"`` (default): every phase (S1, S2, S3, S4) starts from its recorded state (the
        impact of each simulated strike is computed and kept in ``/model/impacts``, not continued:
        started from it, a double stance re-tied to a post-impact state 5-8 rad/s off the measured
        rates asked for 3-7 BW, docs/validate.md "Forces"). Each phase is then a prediction of the
        model from the recording. On real
        walks the model's double stance cannot hand the measured state on (its circular feet cannot
        reproduce heel rise, docs/validate.md), so a chained single stance would measure the double
        stance's error, not its own; and the impact of a heel on a slippery floor has no consistent
        outcome on measured states (the trailing foot's normal impulse comes out negative), so a
        slip is predicted from its recorded onset. The hybrid-invariant mode always chains.
        ``"chain"``: each phase starts from the simulated end of the previous one through the
        transition maps, and from its recorded state only after a failure (``restart``).
    ds_forces : {"measured", "off"}
        ``"measured"`` (default): where both feet's forces are measured over a double stance (S2, S4),
        its torque law is pinned by them (``force_target`` of the controller: the squeeze between
        the feet from the data, the other components in least squares with the tracking); else, and
        with ``"off"``, the squeeze comes from the torque weights and the trailing load is capped by
        ``m g (1 - s)``. What each phase used is in ``/model/phases`` (``force_source``).
    ds_force_weight : float
        rad/s^2 of output acceleration per body weight of force error in the pinned law.
    ds_start : {"momentum-line", "gradient"}
        The rates an S2 starts from (``start="recorded"``). ``"gradient"``: the one-sided second-order
        difference at the strike frame (the rates of every other phase). ``"momentum-line"`` (default):
        the same joint rates, with the q1 rate set so that ``xi2`` is the momentum of a straight line
        through the phase's first :data:`DS_START_FRAMES` frames (:func:`momentum_line_start`): the
        ingest's low-pass filter blurs the strike's velocity jump over those frames, and the line's
        momentum is 2-4 times nearer the truth's (docs/validate.md, "The double stance's start state").
    """

    order: int = 12
    gamma: object = "auto"
    kp: float = 400.0
    kd: float = 40.0
    switch: str = "events"
    mu: float = 0.3
    mu_s: float = 0.8
    dt: float = 4e-3
    hybrid_invariant: bool = False
    r_u: tuple | None = None
    restart: bool = True
    tie_start: bool = True
    ds_law: str = "qp"
    ds_damping: float = 1.0
    touchdown_end: bool = False
    start: str = "recorded"
    ds_forces: str = "measured"
    ds_force_weight: float = 100.0
    ds_start: str = "momentum-line"

    def to_attrs(self) -> dict:
        return {k: (v if not isinstance(v, tuple) else list(v)) for k, v in self.__dict__.items()}


# ---------------------------------------------------------------------------------------------
# inverse dynamics of the measured trajectory
# ---------------------------------------------------------------------------------------------
def _derivatives(t, x):
    """First and second time derivatives by central differences (np.gradient, second order)."""
    if t.size < 3:
        return np.full_like(x, np.nan), np.full_like(x, np.nan)
    d1 = np.gradient(x, t, axis=0, edge_order=2)
    d2 = np.gradient(d1, t, axis=0, edge_order=2)
    return d1, d2


def inverse_dynamics_grf(q, qd, qdd, p, *, kind: str, r_u=None, torque_weights=None):
    """Contact forces and torques of the model that reproduce a measured motion (model.md §2.2-2.3).

    Single stance (S1): ``F = D[7:9, :7] qddot + C qdot|_{7:9} + G[7:9]`` (Newton on the COM)
    and ``u = (D qddot + C qdot + G)[1:7]``. Double stance: ``B u + E^T F = D qddot + C qdot + G``
    (9 equations, 10 unknowns: ``u`` (6) and both feet's forces (4), the stance foot
    sticking) closed by the controller's torque law: ``r_u^T u = 0``, or the weighted
    minimum norm ``min sum_j w_j u_j^2`` with ``torque_weights``.

    Parameters
    ----------
    q, qd, qdd : numpy.ndarray, shape (7,)
        Measured joint coordinates, rates, accelerations.
    p : BipedParams
    kind : {"S1", "S2", "S3", "S4"}
        S3 is treated as S1 and S4 as S2 (the measured contact-point motion is not used).
    r_u : numpy.ndarray, shape (6,), optional
    torque_weights : numpy.ndarray, shape (6,), optional
        One of the two is required in double stance (the weights win).

    Returns
    -------
    forces : numpy.ndarray, shape (4,)
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]``, N.
    u : numpy.ndarray, shape (6,)
        N*m.
    """
    qe = np.zeros(9)
    qde = np.zeros(9)
    qdde = np.zeros(9)
    qe[:7], qde[:7], qdde[:7] = q, qd, qdd
    D, hq, G = _k.dynamics_terms(qe, qde, p.array)
    tau = D @ qdde + hq + G
    if kind in SS_KINDS:
        return np.array([tau[7], tau[8], 0.0, 0.0]), tau[1:7].copy()
    _, E, _ = _k.contact_terms(qe, qde, p.array, 0.0, 0.0)
    if torque_weights is not None:
        # rows 0, 7, 8 carry no torque: E^T F = tau there fixes F up to one null direction n_F
        Er = E.T[[0, 7, 8]]  # (3, 4)
        F_p = np.linalg.lstsq(Er, tau[[0, 7, 8]], rcond=None)[0]
        n_F = np.linalg.svd(Er)[2][-1]
        u_p = (tau - E.T @ F_p)[1:7]
        d = (E.T @ n_F)[1:7]
        w = np.asarray(torque_weights, dtype=float)
        f = float(np.sum(w * u_p * d) / np.sum(w * d * d))
        F = F_p + f * n_F
        return F, (tau - E.T @ F)[1:7]
    if r_u is None:
        raise ParameterError("inverse_dynamics_grf: double stance needs r_u or torque_weights")
    A = np.zeros((10, 10))
    A[:9, :6] = INPUT_MATRIX
    A[:9, 6:] = E.T
    A[9, :6] = r_u
    b = np.concatenate([tau, [0.0]])
    z = np.linalg.solve(A, b)
    return z[6:].copy(), z[:6].copy()


# ---------------------------------------------------------------------------------------------
# phases and constraints
# ---------------------------------------------------------------------------------------------
@dataclass
class _Phase:
    name: str
    kind: str
    t0: float
    t1: float
    side: str
    idx: np.ndarray
    chain: int
    slipping: tuple = ()
    mu_source: str = ""
    force_source: str = ""
    force_table: object = None


def _phase_list(data: TrialData, notes: list | None = None):
    t, q, stance = data.time, data.q, np.asarray(data.stance).astype(str)
    dt_frame = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    phases = []
    chain = 0
    prev_end = None
    counters: dict = {}
    for kind, t0, t1 in data.intervals:
        kind = str(kind)
        if kind not in ("S1", "S2", "S3", "S4"):
            continue
        i0 = int(np.searchsorted(t, t0 - 1e-9))
        if i0 >= t.size:
            continue
        win = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        sides, counts = np.unique(stance[win], return_counts=True) if win.any() else (np.array([""]), [0])
        side = str(sides[int(np.argmax(counts))])  # an event between frames leaves one frame of the other label
        sel = np.flatnonzero(win & (stance == side) & np.all(np.isfinite(q), axis=1))
        complete = t0 > t[0] + 0.5 * dt_frame and t1 < t[-1] - 0.5 * dt_frame
        # the samples must cover the phase (to within a frame at each end): q that stops early (a marker gap
        # before the event) would be extrapolated over the gap by _phase_samples
        if not complete or side == "" or sel.size < MIN_PHASE_SAMPLES or sel[0] > i0 + 1 \
                or np.any(np.diff(sel) != 1) or t[sel[-1]] < t1 - 1.5 * dt_frame:
            if complete and notes is not None:  # a recorded phase inside the trial that is not validated: say why
                why = ("no stance side" if side == "" else
                       f"{sel.size} frames with q (need {MIN_PHASE_SAMPLES})" if sel.size < MIN_PHASE_SAMPLES else
                       "q has a gap in the phase" if sel[0] > i0 + 1 or np.any(np.diff(sel) != 1) else
                       f"q stops {t1 - t[sel[-1]]:.3f} s before the phase ends")
                notes.append(f"recorded {kind} {t0:.3f}-{t1:.3f} s not validated: {why}")
            prev_end = None
            continue
        # include the sample at t1 when the labels do not change there (toe-off, slip start/stop)
        i_end = int(np.searchsorted(t, t1 - 1e-9))
        if i_end < t.size and abs(t[i_end] - t1) < 0.5 * dt_frame and stance[i_end] == side \
                and np.all(np.isfinite(q[i_end])):
            sel = np.append(sel, i_end)
        if prev_end is None or abs(prev_end - t0) > 0.5 * dt_frame:
            chain += 1
        prev_end = t1
        counters[kind] = counters.get(kind, 0) + 1
        # a foot slides in this phase when its recorded slip covers at least half of it (a trailing foot that
        # slides for the last few ms before its toe-off does not make the double stance a two-foot slide);
        # a slip phase keeps at least the foot whose slip covers most of it
        cover = {}
        for sl in data.slips:
            ov = min(t1, sl.get("t_end", np.nan)) - max(t0, sl.get("t_start", np.nan))
            if np.isfinite(ov) and ov > 0:
                cover[sl["side"]] = max(cover.get(sl["side"], 0.0), ov)
        slipping = tuple(sd for sd, ov in cover.items() if ov >= 0.5 * (t1 - t0))
        if not slipping and cover and kind in ("S3", "S4"):
            slipping = (max(cover, key=cover.get),)
        phases.append(_Phase(name=f"{kind}_{len(phases):02d}", kind=kind, t0=float(t0), t1=float(t1), side=side,
                             idx=sel, chain=chain, slipping=slipping))
    return phases


def _mode_of(ph: _Phase):
    if ph.kind == "S1":
        return "S1"
    if ph.kind == "S2":
        return "S2"
    if ph.kind == "S3":
        return "S3"
    other = "left" if ph.side == "right" else "right"
    st = "slide" if ph.side in ph.slipping else "stick"
    sw = "slide" if (other in ph.slipping or not ph.slipping) else "stick"
    return (st, sw)


def _phase_samples(ph: _Phase, data: TrialData):
    """Times and q of a phase, extended linearly to the recorded event times when they fall between frames.

    The labels change at a strike, so the last frame of a phase can precede its event by up to one
    frame; the constraint's end (``s = 1``) is placed at the event itself, by linear extrapolation
    from the last two frames (and likewise at the start).
    """
    t = data.time[ph.idx]
    q = data.q[ph.idx]
    if t.size >= 2 and ph.t1 - t[-1] > 1e-9:
        q = np.vstack([q, q[-1] + (q[-1] - q[-2]) * (ph.t1 - t[-1]) / (t[-1] - t[-2])])
        t = np.append(t, ph.t1)
    if t.size >= 2 and t[0] - ph.t0 > 1e-9:
        q = np.vstack([q[0] - (q[1] - q[0]) * (t[0] - ph.t0) / (t[1] - t[0]), q])
        t = np.insert(t, 0, ph.t0)
    return t, q


def _outputs(kind: str, ds_law: str) -> tuple:
    """Controlled outputs (0-based indices into q_a) of a phase kind under a double-stance law."""
    if kind == "S2" and ds_law == "qp":
        return tuple(range(7))
    return OUTPUTS[kind]


def touchdown_end_point(q_end, p, *, joints=(3, 4, 5), tol: float = 1e-10, max_iter: int = 20):
    """The measured end of a single stance moved onto the touchdown surface ``g_sw,y = 0``.

    The recorded strike is where the real foot touched; the model's circular swing foot is
    then generally above or below the floor (its geometry is not the shoe's). The smallest
    change of the swing-leg joints ``joints`` (0-based; default swing hip, knee and ankle,
    q4..q6) that puts the swing circle on the floor is applied (minimum-norm Gauss-Newton on
    the single constraint), so the simulated touchdown happens at the end of the phase without
    a jump of the stance leg or trunk.

    Parameters
    ----------
    q_end : numpy.ndarray, shape (7,)
        Joint coordinates at the end of the phase, rad.
    p : BipedParams
    joints : tuple of int, default (3, 4, 5)
    tol : float, default 1e-10
        Height residual, m.
    max_iter : int, default 20

    Returns
    -------
    q : numpy.ndarray, shape (7,)
        Adjusted coordinates, rad.
    clearance : float
        Swing-foot clearance of ``q_end`` before the adjustment, m.
    """
    q = np.zeros(9)
    q[:7] = q_end
    idx = list(joints)
    g, _, _ = _k.contact_terms(q, np.zeros(9), p.array, 0.0, 0.0)
    clearance = float(g[3])
    for _ in range(max_iter):
        g, E, _ = _k.contact_terms(q, np.zeros(9), p.array, 0.0, 0.0)
        if abs(g[3]) <= tol:
            break
        row = E[3, idx]
        nn = float(row @ row)
        if nn < 1e-12:
            raise ParameterError("touchdown_end_point: the swing-leg joints do not move the swing foot vertically")
        q[idx] -= row * g[3] / nn
    return q[:7].copy(), clearance


#: Phase kinds run by the contact-consistent least-squares law (``law="qp"``, 6 outputs, torque regularization
#: by ``w_u``) instead of exact decoupling: a slip keeps its feet on the floor (``F_n >= 0``, the sticking foot's
#: friction cone) and trades output accuracy where the recorded motion asks for a pulling floor (issue 25, item 2).
SLIP_QP_KINDS = ("S3", "S4")

#: Lowest Bezier order used for a short phase (see :func:`_fit_phase`).
MIN_ORDER = 4


def surface_velocity(vc: VirtualConstraint, q, qdot, p) -> np.ndarray:
    """Joint rates on the constraint surface at ``theta+`` with the generalized momentum of q1 of ``qdot``.

    A single stance starts on its zero-dynamics surface (``y = 0``, ``ydot = 0``):
    ``qdot_a = q'(theta+) thetadot``. Joint torques (even impulsive ones) cannot change the
    momentum conjugate to the unactuated q1, ``xi2 = D_e[0, :] qdot_e`` (``B_e`` has a zero first
    row and the contact forces act on ``x_s``, ``y_s`` only; model.md §2.1, §4.1), so ``thetadot``
    is chosen to keep it: ``thetadot = xi2 / (D_e[0, :7] q'(theta+))``. When the constraint's
    slope at ``theta+`` is tied to ``qdot`` (``tie_start``) the result is ``qdot`` itself.

    Parameters
    ----------
    vc : VirtualConstraint
        Theta-parametrized constraint of the phase (6 outputs).
    q, qdot : numpy.ndarray, shape (9,)
        Start coordinates (on the surface; rad, m) and measured rates (rad/s, m/s).
    p : BipedParams

    Returns
    -------
    numpy.ndarray, shape (7,)
        ``qdot_a`` on the surface, rad/s (``q'(theta+)`` times the measured ``thetadot`` when the
        momentum does not give a forward rate).
    """
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    dq = vc.manifold_velocity(vc.theta_plus, 1.0)
    D = _k.dynamics_terms(q, np.zeros(9), p.array)[0]
    inertia = float(D[0, :7] @ dq)
    thetadot = float(vc.c @ qdot[:7])
    xi2 = float(D[0] @ qdot)
    if math.isfinite(xi2) and abs(inertia) > 1e-9 and np.sign(xi2 / inertia) == np.sign(thetadot):
        thetadot = xi2 / inertia
    return dq * thetadot


def _fit_phase(ph: _Phase, data: TrialData, *, order: int, gamma: float, start=None, outputs=None, end=None):
    """Eq. 9 fit of all seven coordinates of a phase.

    ``start = (q_a, qdot_a)``: the simulated state entering the phase; alpha_0 and alpha_1 are
    tied to it (``y = ydot = 0`` at the start). ``end``: a fixed end point (7,) instead of the
    last sample. ``outputs``: the controlled coordinates (default ``OUTPUTS[kind]``).
    """
    t, q = _phase_samples(ph, data)
    w = trapezoid_weights(t)
    kind = ph.kind
    fixed = {}
    # a Bezier curve of order M with fixed ends has M - 1 free coefficients per coordinate: keep at least two
    # samples per free coefficient, so that a short phase (a slip's double stance spans 10-15 frames at 100 Hz)
    # is fitted, not interpolated (an interpolating order-12 curve through 13 samples asks for 10^4 N)
    order = int(min(order, max(MIN_ORDER, (t.size + 1) // 2)))
    if kind in SS_KINDS:
        theta = q @ DEFAULT_C
        tp, tm, par = theta[0], theta[-1], "theta"
        if start is not None:
            tp = float(DEFAULT_C @ start[0])
        if abs(tm - tp) < 1e-3:
            raise ParameterError(f"{ph.name}: the phase variable -q1 does not progress "
                                 f"({math.degrees(tm - tp):.2f} deg)")
        s = (theta - tp) / (tm - tp)
        if start is not None:
            fixed[0] = start[0]
            thd = float(DEFAULT_C @ start[1])
            if np.sign(thd) == np.sign(tm - tp) and abs(thd) > 0.05:
                fixed[1] = start[0] + (tm - tp) / order * start[1] / thd
    else:
        tp, tm, par = t[0], t[-1], "time"
        s = (t - tp) / (tm - tp)
        if start is not None:
            fixed[0] = start[0]
            fixed[1] = start[0] + (tm - tp) / order * start[1]
    fit = fit_eq9(s, q, order=order, gamma=gamma, weights=w, fix_start=True, fixed=fixed,
                  fix_end=True if end is None else np.asarray(end, dtype=float))
    outs = OUTPUTS[kind] if outputs is None else tuple(outputs)
    vc = VirtualConstraint(H0=selection_matrix(outs), c=DEFAULT_C, alpha=fit.alpha[list(outs)], theta_plus=tp,
                           theta_minus=tm, phase=ph.name, mode=str(_mode_of(ph)), parametrization=par,
                           alpha_all=fit.alpha)
    return vc, fit


#: Fewest force samples of a sliding foot from which its kinetic friction coefficient is taken.
MIN_SLIP_FORCE_SAMPLES = 5


def _slip_friction(ph: _Phase, data: TrialData, weight: float, default: float) -> tuple[float, str]:
    """Kinetic friction coefficient of a slip phase from the trial's forces, and its source.

    While a foot slides, Coulomb friction gives ``|F_x| = mu F_n``, so the median of ``|F_x| / F_n``
    of the sliding foot over the recorded slip (where ``F_n`` > 0.1 body weight) is its kinetic
    friction. Without such forces (no plate or shoe under it) ``default`` is used.
    """
    vals = []
    for sl in data.slips:
        side = sl.get("side")
        if side not in ph.slipping or side not in data.grf:
            continue
        tg, fx, fn = (np.asarray(a, dtype=float) for a in data.grf[side])
        t0, t1 = max(ph.t0, float(sl.get("t_start", ph.t0))), min(ph.t1, float(sl.get("t_end", ph.t1)))
        m = (tg >= t0) & (tg <= t1) & np.isfinite(fx) & np.isfinite(fn) & (fn > 0.1 * weight)
        vals.extend(np.abs(fx[m]) / fn[m])
    if len(vals) >= MIN_SLIP_FORCE_SAMPLES:
        return float(np.median(vals)), f"measured: median |F_x|/F_n of the sliding foot ({len(vals)} samples)"
    return float(default), f"option mu (the trial has {len(vals)} force samples of the sliding foot)"



def check_slip_directions(data: TrialData) -> None:
    """Refuse a model slip that slides backward: the S3/S4 zero dynamics model a forward slide only.

    ``data.slips`` rows with ``direction == "backward"`` (``/slips``), or without a direction a negative
    ``distance_m``, raise :class:`~slippipe.errors.ParameterError` naming the side, onset and distance.
    """
    for sl in data.slips:
        d = float(sl.get("distance_m", np.nan))
        direction = str(sl.get("direction", "") or "")
        if direction == "backward" or (not direction and np.isfinite(d) and d < 0):
            raise ParameterError(f"validate: the {sl.get('side', '?')} slip at {float(sl.get('t_start', np.nan)):.3f} s "
                                 f"slides backward (distance {d:+.3f} m); the S3 zero dynamics model a forward slide "
                                 "only (docs/slips.md)")


def build_phases(data: TrialData, subject: SubjectModel, options: ValidateOptions, notes: list | None = None):
    """Recorded phases -> :class:`~slippipe.control.hybrid.PhaseSpec` chains, fits, ``r_u`` and ID torques.

    ``notes`` (optional list) receives one line per recorded phase inside the trial that is not validated,
    with the reason.

    Returns
    -------
    chains : list of list of PhaseSpec
    fits : dict of str to list of (gamma, VirtualConstraint, Eq9Fit)
    r_u : numpy.ndarray, shape (6,)
    r_u_source : str
    id_torques : numpy.ndarray, shape (N, 6)
    phases : list of _Phase
    """
    p = subject.params
    check_slip_directions(data)
    phases = _phase_list(data, notes)
    if not phases:
        raise ParameterError(f"{data.trial_id}: no complete recorded phase with q (need stance side, "
                             f"{MIN_PHASE_SAMPLES}+ frames, not touching the trial ends)")
    # measured derivatives within each phase (labels are constant inside)
    deriv = {}
    U = []
    # derivatives over runs of constant stance label (the labels change only at strikes), so that
    # phase ends get central differences where the data continue (toe-off, slip start/stop)
    st = np.asarray(data.stance).astype(str)
    ok = np.all(np.isfinite(data.q), axis=1) & (st != "")
    # a foot strike is an impact (the velocities jump): never difference across one, also where the stance
    # label does not change there (a double-stance slip keeps the trailing leg as stance, paper Sec. 3.3)
    strike = np.zeros(st.size, dtype=bool)
    for kind, t0, _ in data.intervals:
        if str(kind) in DS_KINDS:
            i = int(np.searchsorted(data.time, t0 - 1e-9))
            if 0 < i < st.size:
                strike[i] = True
    run_id = np.cumsum(np.r_[True, (st[1:] != st[:-1]) | (ok[1:] != ok[:-1]) | strike[1:]])
    qd_all = np.full_like(data.q, np.nan)
    qdd_all = np.full_like(data.q, np.nan)
    for r in np.unique(run_id[ok]):
        m = np.flatnonzero((run_id == r) & ok)
        if m.size >= 3:
            qd_all[m], qdd_all[m] = _derivatives(data.time[m], data.q[m])
    for ph in phases:
        qd, qdd = qd_all[ph.idx], qdd_all[ph.idx]
        deriv[ph.name] = (qd, qdd)
        if ph.kind in SS_KINDS:
            for k in range(ph.idx.size):
                U.append(inverse_dynamics_grf(data.q[ph.idx[k]], qd[k], qdd[k], p, kind="S1")[1])
    U = np.array(U) if U else np.zeros((0, 6))
    if options.r_u is not None:
        r_u = np.asarray(options.r_u, dtype=float)
        r_u = r_u / np.linalg.norm(r_u)
        r_src = "option r_u"
    elif U.shape[0] >= 6:
        r_u = torque_direction(U)
        r_src = f"smallest right singular vector of {U.shape[0]} single-stance inverse-dynamics torques"
    else:
        r_u = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        r_src = "no single-stance torques: stance-ankle torque direction (fallback)"
    gammas = list(GAMMA_GRID) if options.gamma == "auto" else [float(options.gamma)]
    # weights of the minimum-norm DS law: 1 / (RMS single-stance torque)^2 per joint
    # (leg-symmetric: in double stance the "swing" labels are the loaded trailing leg, so each joint pair --
    # knees u2/u5, hips u3/u4, ankles u6/u7 -- gets the larger of its two RMS values)
    rms = np.sqrt(np.nanmean(U**2, axis=0)) if U.shape[0] else np.ones(6)
    rms = np.where(np.isfinite(rms), rms, 0.0)
    for a, b in ((0, 3), (1, 2), (4, 5)):
        rms[a] = rms[b] = max(rms[a], rms[b])
    rms = np.where(rms > 1e-3 * max(rms.max(), 1e-9), rms, max(rms.max(), 1.0))
    w_u = 1.0 / rms**2
    fits: dict = {}
    chains: dict = {}
    touchdown_adjust: dict = {}
    for k_ph, ph in enumerate(phases):
        start = None
        end = None
        nxt = phases[k_ph + 1] if k_ph + 1 < len(phases) else None
        if options.touchdown_end and ph.kind in SS_KINDS and nxt is not None and nxt.chain == ph.chain \
                and nxt.kind in DS_KINDS:
            end, clearance = touchdown_end_point(_phase_samples(ph, data)[1][-1], p)
            touchdown_adjust[ph.name] = clearance
        cands = []
        outs = _outputs(ph.kind, options.ds_law)
        qd_first = deriv[ph.name][0][0]
        if options.tie_start and ph.kind in SS_KINDS and np.all(np.isfinite(qd_first)):
            # a single stance starts from its recorded state (always with start="recorded", else at a chain's
            # start or a restart; one entered through a transition is re-fitted by ``refit``): its constraint
            # passes through the measured q and qdot at the first frame
            start = (_phase_samples(ph, data)[1][0], qd_first)
        for g in gammas:
            vc, fit = _fit_phase(ph, data, order=options.order, gamma=g, start=start, outputs=outs, end=end)
            cands.append((g, vc, fit))
        fits[ph.name] = cands
        qd, _ = deriv[ph.name]
        q0 = np.zeros(9)
        qd0 = np.zeros(9)
        q0[:7] = _phase_samples(ph, data)[1][0]
        qd0[:7] = qd[0]
        if ph.kind in SS_KINDS:
            vc0 = cands[0][1]
            q0[:7] = vc0.manifold_point(vc0.theta_plus)
            if ph.kind == "S1":
                qd0[:7] = surface_velocity(vc0, q0, qd0, p)
            else:  # S3: q1 and x_s unactuated; thetadot kept (with tie_start the start is the measured state)
                qd0[:7] = vc0.manifold_velocity(vc0.theta_plus, float(DEFAULT_C @ qd[0]))
        if ph.kind == "S2" and options.ds_start == "momentum-line":
            qd0[:7] = momentum_line_start(data.time[ph.idx], data.q[ph.idx], qd0[:7], p)
        if ph.kind in ("S3", "S4") and ph.side in data.x_s:
            xs = np.asarray(data.x_s[ph.side], dtype=float)
            d = np.gradient(xs, data.time)
            if np.isfinite(d[ph.idx[0]]):
                qd0[7] = d[ph.idx[0]] if ph.kind == "S3" else 0.0
        mu, mu_src = (_slip_friction(ph, data, p.total_mass * p.gravity, options.mu)
                      if ph.kind in ("S3", "S4") else (options.mu, "option"))
        ph.mu_source = mu_src if ph.kind in ("S3", "S4") else ""
        gamma_of = {id(c[1]): c[0] for c in cands}
        table, ph.force_source = (measured_contact_forces(ph, data) if ph.kind in DS_KINDS else (None, ""))
        slide = sliding_foot(ph, data) if ph.kind == "S2" else ""
        if table is not None and slide:
            table, ph.force_source = None, (f"assumed: {slide}; the sticking law is not pinned by a sliding foot's "
                                            "force (the squeeze from the torque weights, the trailing load capped)")
        if options.ds_forces != "measured" and table is not None:
            table, ph.force_source = None, ("assumed (--ds-forces off): the squeeze between the feet from the torque "
                                            "weights, the trailing load capped by m g (1 - s)")
        ph.force_table = table

        def refit(vc, q_a, qdot_a, ph=ph, gamma_of=gamma_of, outs=outs, end=end):
            return _fit_phase(ph, data, order=options.order, gamma=gamma_of.get(id(vc), gammas[0]),
                              start=(np.asarray(q_a, float), np.asarray(qdot_a, float)), outputs=outs,
                              end=end)[0]

        spec = PhaseSpec(name=ph.name, kind=ph.kind, mode=_mode_of(ph), t_start=ph.t0, t_end=ph.t1,
                         stance_side=ph.side, constraint=cands[0][1], q0=q0, qdot0=qd0, mu=mu,
                         slip_sign_st=1.0 if ph.kind in ("S3", "S4") else 0.0,
                         slip_sign_sw=1.0 if ph.kind == "S4" else 0.0,
                         r_u=r_u[None, :] if len(outs) < 6 else None,
                         alternatives=tuple(c[1] for c in cands[1:]),
                         refit=refit if options.tie_start else None,
                         torque_weights=w_u if ((options.ds_law in ("weighted", "qp") and len(outs) != 6)
                                                or ph.kind in SLIP_QP_KINDS) else None,
                         law="qp" if (len(outs) > 6 or ph.kind in SLIP_QP_KINDS) else "exact",
                         damping=options.ds_damping, unload_swing=ph.kind == "S2",
                         force_target=force_target_of(table), force_weight=options.ds_force_weight)
        chains.setdefault(ph.chain, []).append(spec)
    chain_list = list(chains.values())
    if options.hybrid_invariant:
        chain_list, phases = _hybrid_invariant_chains(chain_list, phases, data, p, options, fits, deriv)
    return chain_list, fits, r_u, r_src, U, phases, deriv, w_u


def _hybrid_invariant_chains(chains, phases, data, p, options, fits, deriv):
    """``--hybrid-invariant``: the single stances of each chain fitted together (slippipe.validation.invariant).

    The model walks the HZD way: the recorded double stances are dropped (instantaneous double support,
    the trailing foot leaves the floor at the strike), each strike applies the impact map with the fitted
    invariant ankle impulses, and each phase after a strike starts on its constraint surface.
    """
    import dataclasses

    from slippipe.control.fit import Eq9Fit
    from slippipe.validation.invariant import fit_hybrid_invariant

    gamma = float(options.gamma) if options.gamma != "auto" else GAMMA_GRID[2]
    by_name = {ph.name: ph for ph in phases}
    new_chains, keep = [], []
    for chain in chains:
        ss = [sp for sp in chain if sp.kind == "S1"]
        # consecutive single stances alternate legs: split the chain where they do not (or where a slip is)
        groups, cur = [], []
        for sp in ss:
            if cur and (sp.stance_side == cur[-1].stance_side
                        or by_name[sp.name].chain != by_name[cur[-1].name].chain):
                groups.append(cur)
                cur = []
            cur.append(sp)
        if cur:
            groups.append(cur)
        for grp in groups:
            samples = []
            for sp in grp:
                t, q = _phase_samples(by_name[sp.name], data)
                samples.append((q @ DEFAULT_C, q, trapezoid_weights(t)))
            fit = fit_hybrid_invariant(samples, p, order=options.order, gamma=gamma, mu=options.mu_s)
            specs = []
            for k, (sp, g) in enumerate(zip(grp, fit.gaits)):
                M = g.alpha.shape[1] - 1
                q1_row = -(g.theta_plus + np.arange(M + 1) / M * (g.theta_minus - g.theta_plus))
                alpha_all = np.vstack([q1_row, g.alpha])
                vc = VirtualConstraint(H0=selection_matrix(OUTPUTS["S1"]), c=DEFAULT_C, alpha=g.alpha,
                                       theta_plus=g.theta_plus, theta_minus=g.theta_minus, phase=sp.name,
                                       mode=str(sp.mode), parametrization="theta", alpha_all=alpha_all)
                q0, qd0 = sp.q0.copy(), sp.qdot0.copy()
                thetadot = float(DEFAULT_C @ deriv[sp.name][0][0])
                q0[:7] = vc.manifold_point(vc.theta_plus)
                qd0[:7] = vc.manifold_velocity(vc.theta_plus, thetadot)
                specs.append(dataclasses.replace(sp, constraint=vc, alternatives=(), refit=None, q0=q0, qdot0=qd0,
                                                 impulse_gain=fit.tau_gain[k]))
                fits[sp.name] = [(gamma, vc, Eq9Fit(alpha=alpha_all, gamma=gamma, rmse=fit.rmse[k],
                                                    accel_rms=np.full(7, np.nan), cost=np.full(7, np.nan),
                                                    residuals=np.zeros((0, 7)), fixed=(), condition=float("nan")))]
                keep.append(sp.name)
            new_chains.append(specs)
    if not new_chains:
        raise ParameterError(f"{data.trial_id}: --hybrid-invariant needs single stances (S1) with q")
    return new_chains, [ph for ph in phases if ph.name in keep]
