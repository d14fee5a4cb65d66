"""Contact modes S1-S4 by one bordered (KKT) solve, friction checks and guards (model.md §2.3-2.4).

A mode says, for each foot, whether it sticks (both contact rows enforced),
slides (only the normal row enforced; Coulomb friction ``F_x = -mu s F_n``
with ``s`` the sign of the slip velocity) or is free (swing foot in the air):

=======  ============  ============  ==========================================
mode     stance foot   swing foot    paper
=======  ============  ============  ==========================================
S1       stick         free          Eq. 1 (7-DOF slice; same solution)
S2       stick         stick         Eq. 3, 5 (double stance)
S3       slide         free          Eq. 10-11 (single-stance slip)
S4i      stick         slide         Eq. 12 case (i) (non-slip leg = stance)
S4ii     slide         slide         Sec. 3.3 case (ii)
=======  ============  ============  ==========================================

Any ``(stance_state, swing_state)`` tuple is also accepted. The solve is

    [[D, -E_all^T C_f], [K_c, 0]] [qddot; lambda] = [B u - C qdot - G; -Kdot_c qdot]

with ``E_all = [E_st; E_sw]`` (rows 0 stance x, 1 stance y, 2 swing x,
3 swing y: stance first; the paper's Eq. 3/12 ordering is trailing first),
``K_c`` the enforced rows and ``F = C_f lambda`` the four contact forces on the
feet ``[F_x_st, F_n_st, F_x_sw, F_n_sw]`` in N. Eq. 5's last block is taken as
``Edot qdot`` (the paper prints ``E qdot``; Eq. 12 is right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _kernels as _k
from ._checks import params as _params, vector
from .params import BipedParams, ModelParameterError

__all__ = [
    "MODES",
    "FOOT_STATES",
    "ContactResult",
    "GuardValues",
    "resolve_mode",
    "mode_name",
    "mode_matrices",
    "contact_solve",
    "contact_rhs",
    "evaluate_guards",
    "guard_events",
    "stick_test",
    "project_to_constraints",
    "p_matrix_ok",
]

FOOT_STATES = ("stick", "slide", "free")
MODES = {
    "S1": ("stick", "free"),
    "S2": ("stick", "stick"),
    "S3": ("slide", "free"),
    "S4i": ("stick", "slide"),
    "S4ii": ("slide", "slide"),
}
_NAMES = {v: k for k, v in MODES.items()}

# Tolerances of the validity checks (documented in ContactResult).
_FORCE_TOL = 1e-9  # times body weight, N
_VEL_TOL = 1e-9  # m/s
_ACC_TOL = 1e-9  # m/s^2
_CLEARANCE_TOL = 1e-6  # m


def resolve_mode(mode) -> tuple[str, str]:
    """``(stance_state, swing_state)`` of a mode name or tuple.

    Parameters
    ----------
    mode : str or tuple of str
        One of :data:`MODES` or ``(stance, swing)`` with states in
        :data:`FOOT_STATES` (the stance foot cannot be "free").

    Returns
    -------
    tuple of str
    """
    if isinstance(mode, str):
        if mode not in MODES:
            raise ModelParameterError(f"mode: unknown mode {mode!r}. Allowed: {', '.join(MODES)} or (stance, swing).")
        return MODES[mode]
    try:
        st, sw = mode
    except (TypeError, ValueError):
        raise ModelParameterError(f"mode: expected a name or a (stance, swing) pair, got {mode!r}.") from None
    if st not in ("stick", "slide") or sw not in FOOT_STATES:
        raise ModelParameterError(
            f"mode: got {mode!r}; the stance foot is 'stick' or 'slide', the swing foot 'stick', 'slide' or 'free'."
        )
    return (st, sw)


def mode_name(mode) -> str | tuple[str, str]:
    """The name (``"S1"`` ...) of a mode, or its ``(stance, swing)`` tuple if it has none.

    Parameters
    ----------
    mode : str or tuple of str
        See :func:`resolve_mode`.

    Returns
    -------
    str or tuple of str
    """
    states = resolve_mode(mode)
    return _NAMES.get(states, states)


def mode_matrices(mode, *, mu: float = 0.0, slip_sign_st: float = 0.0, slip_sign_sw: float = 0.0):
    """Enforced rows ``K_c`` and force basis ``C_f`` of a mode (model.md §2.3 table).

    Parameters
    ----------
    mode : str or tuple
        See :func:`resolve_mode`.
    mu : float, default 0.0
        Kinetic friction coefficient of sliding feet.
    slip_sign_st, slip_sign_sw : float, default 0.0
        ``s = +1`` (forward) or ``-1`` of each sliding foot (ignored otherwise).

    Returns
    -------
    rows : ndarray of int64, shape (k,)
        Rows of ``E_all`` enforced kinematically.
    Cf : ndarray, shape (4, k)
        ``F = Cf @ lambda``.
    """
    st, sw = resolve_mode(mode)
    rows: list[int] = []
    cols: list[np.ndarray] = []
    for state, s, (rx, ry) in ((st, slip_sign_st, (0, 1)), (sw, slip_sign_sw, (2, 3))):
        if state == "stick":
            for r in (rx, ry):
                col = np.zeros(4)
                col[r] = 1.0
                rows.append(r)
                cols.append(col)
        elif state == "slide":
            col = np.zeros(4)
            col[ry] = 1.0
            col[rx] = -mu * s
            rows.append(ry)
            cols.append(col)
    return np.array(rows, dtype=np.int64), np.ascontiguousarray(np.stack(cols, axis=1))


def _check_mu(mu: float, name: str = "mu") -> float:
    mu = float(mu)
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ModelParameterError(f"{name}: friction coefficient must be finite and >= 0, got {mu!r}.")
    return mu


def p_matrix_ok(W: np.ndarray) -> bool:
    """True if every principal minor of the square matrix ``W`` is positive (a P-matrix).

    ``W = K_c D^{-1} E^T C_f`` maps contact multipliers to constraint
    accelerations (or velocities, for impulses). With sliding feet it is not
    symmetric; when it is not a P-matrix the Coulomb mode is inconsistent or
    ambiguous (Painleve's paradox: too much friction for the inertia seen at
    the contact).

    Parameters
    ----------
    W : ndarray, shape (k, k)
        Contact compliance matrix in 1/kg (all rows are contact-point motions).

    Returns
    -------
    bool
    """
    k = W.shape[0]
    for mask in range(1, 1 << k):
        idx = [i for i in range(k) if mask >> i & 1]
        if np.linalg.det(W[np.ix_(idx, idx)]) <= 0.0:
            return False
    return True


def _slip_signs(states, qdot, E, slip_sign_st, slip_sign_sw):
    v = E @ qdot
    out = []
    for state, given, vx, label in ((states[0], slip_sign_st, v[0], "st"), (states[1], slip_sign_sw, v[2], "sw")):
        if state != "slide":
            out.append(0.0)
            continue
        if given is None:
            if abs(vx) <= 1e-12:
                raise ModelParameterError(
                    f"slip_sign_{label}: the sliding foot has no tangential velocity ({vx:.3g} m/s); "
                    f"pass slip_sign_{label}=+1 or -1 (at slip onset use the sign from stick_test)."
                )
            out.append(math.copysign(1.0, vx))
        else:
            if given not in (1, -1, 1.0, -1.0):
                raise ModelParameterError(f"slip_sign_{label}: expected +1 or -1, got {given!r}.")
            out.append(float(given))
    return out


@dataclass(frozen=True)
class ContactResult:
    """Accelerations and contact forces of one contact-mode solve.

    Attributes
    ----------
    qddot : ndarray, shape (9,)
        Accelerations of ``[q1..q7, x_s, y_s]`` (rad/s^2, m/s^2).
    forces : ndarray, shape (4,)
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]`` in N on the feet, world frame
        (0 for a free foot).
    multipliers : ndarray, shape (k,)
        ``lambda`` of the solve (``F = C_f lambda``).
    mode : tuple of str
        ``(stance_state, swing_state)``.
    slip_sign : ndarray, shape (2,)
        ``s`` of the stance and swing foot (0 unless sliding).
    contact_velocity : ndarray, shape (4,)
        ``E_all qdot`` (m/s).
    contact_acceleration : ndarray, shape (4,)
        ``E_all qddot + Edot_all qdot`` (m/s^2); zero on enforced rows.
    friction_margin : ndarray, shape (2,)
        ``mu_s F_n - |F_x|`` (N) of sticking feet, NaN otherwise.
    swing_height : float
        Swing clearance ``g_sw,y`` (m).
    valid : bool
        True when every check passed: ``F_n >= -1e-9 M g`` on loaded feet,
        ``|F_x| <= mu_s F_n`` (+1e-9 M g) on sticking feet, a sliding foot
        moves (or, at rest, accelerates) in the direction ``s`` (1e-9 m/s,
        1e-9 m/s^2), with sliding feet ``K_c D^-1 E^T C_f`` is a P-matrix
        (no Painleve inconsistency, see :func:`p_matrix_ok`), and a free swing
        foot is not below the floor (1e-6 m).
    message : str
        "ok" or every failed check, separated by "; ".
    """

    qddot: np.ndarray
    forces: np.ndarray
    multipliers: np.ndarray
    mode: tuple
    slip_sign: np.ndarray
    contact_velocity: np.ndarray
    contact_acceleration: np.ndarray
    friction_margin: np.ndarray
    swing_height: float
    valid: bool
    message: str


def contact_solve(
    q: np.ndarray,
    qdot: np.ndarray,
    u: np.ndarray,
    p: BipedParams,
    *,
    mode,
    mu: float,
    mu_s: float | None = None,
    slip_sign_st: float | None = None,
    slip_sign_sw: float | None = None,
) -> ContactResult:
    """Accelerations and contact forces in a contact mode (paper Eq. 3, 5, 10-12; model.md §2.3).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    u : ndarray, shape (6,)
        Joint torques in N*m (conjugate to q2..q7).
    p : BipedParams
        Model parameters.
    mode : str or tuple
        See the module table / :func:`resolve_mode`.
    mu : float
        Friction coefficient of the floor: kinetic coefficient of sliding feet
        and, unless ``mu_s`` is given, the static one of the friction-cone check.
    mu_s : float, optional
        Static coefficient for the friction-cone check of sticking feet;
        default ``mu``.
    slip_sign_st, slip_sign_sw : {+1, -1}, optional
        Slip direction ``s`` of a sliding foot. Default: the sign of its
        current tangential contact velocity (an error if that is zero).

    Returns
    -------
    ContactResult
    """
    q = vector(q, 9, "q")
    qdot = vector(qdot, 9, "qdot")
    u = vector(u, 6, "u")
    pa = _params(p)
    mu = _check_mu(mu)
    mu_s = mu if mu_s is None else _check_mu(mu_s, "mu_s")
    states = resolve_mode(mode)
    D, h, G = _k.dhg(q, qdot, pa)
    gvec, E, edq = _k.contact_terms(q, qdot, pa, 0.0, 0.0)
    s_st, s_sw = _slip_signs(states, qdot, E, slip_sign_st, slip_sign_sw)
    rows, Cf = mode_matrices(states, mu=mu, slip_sign_st=s_st, slip_sign_sw=s_sw)
    dyn = -h - G
    dyn[1:7] += u
    qdd, lam = _k.kkt_solve(D, dyn, E, edq, rows, Cf, np.zeros(rows.shape[0]))
    forces = Cf @ lam
    vel = E @ qdot
    acc = E @ qdd + edq
    weight = p.total_mass * p.gravity
    ftol = _FORCE_TOL * weight
    problems = []
    margin = np.full(2, np.nan)
    for i, (state, s, label) in enumerate(((states[0], s_st, "stance"), (states[1], s_sw, "swing"))):
        fx, fn, vx, ax = forces[2 * i], forces[2 * i + 1], vel[2 * i], acc[2 * i]
        if state == "free":
            continue
        if fn < -ftol:
            problems.append(f"{label} normal force F_n = {fn:.6g} N < 0 (the foot would lift off)")
        if state == "stick":
            margin[i] = mu_s * fn - abs(fx)
            if margin[i] < -ftol:
                ratio = abs(fx) / fn if fn > 0 else math.inf
                problems.append(
                    f"{label} foot needs |F_x|/F_n = {ratio:.4g} > mu_s = {mu_s:.4g} "
                    f"(it would slip with s = {-math.copysign(1.0, fx):+.0f})"
                )
        else:  # slide
            if s * vx < -_VEL_TOL or (abs(vx) <= _VEL_TOL and s * ax < -_ACC_TOL):
                problems.append(
                    f"{label} foot slides against the assumed direction s = {s:+.0f} "
                    f"(v = {vx:.4g} m/s, a = {ax:.4g} m/s^2)"
                )
    if "slide" in states and not p_matrix_ok(E[rows] @ np.linalg.solve(D, E.T @ Cf)):
        problems.append(
            "Painleve inconsistency: K_c D^-1 E^T C_f is not a P-matrix (too much friction for a sliding foot)"
        )
    if states[1] == "free" and gvec[3] < -_CLEARANCE_TOL:
        problems.append(f"swing foot is {-gvec[3]:.4g} m below the floor")
    return ContactResult(
        qddot=qdd,
        forces=forces,
        multipliers=lam,
        mode=states,
        slip_sign=np.array([s_st, s_sw]),
        contact_velocity=vel,
        contact_acceleration=acc,
        friction_margin=margin,
        swing_height=float(gvec[3]),
        valid=not problems,
        message="ok" if not problems else "; ".join(problems),
    )


def contact_rhs(
    x: np.ndarray,
    u: np.ndarray,
    p: BipedParams,
    *,
    mode,
    mu: float = 0.0,
    slip_sign_st: float | None = None,
    slip_sign_sw: float | None = None,
) -> np.ndarray:
    """Right-hand side ``[qdot; qddot]`` (18,) of a contact mode, without checks (fast path).

    Parameters
    ----------
    x : ndarray, shape (18,)
        State ``[q_e, qdot_e]`` (rad, m, rad/s, m/s).
    u : ndarray, shape (6,)
        Joint torques in N*m.
    p : BipedParams
        Model parameters.
    mode, mu, slip_sign_st, slip_sign_sw
        As in :func:`contact_solve`.

    Returns
    -------
    ndarray, shape (18,)
    """
    x = vector(x, 18, "x")
    u = vector(u, 6, "u")
    pa = _params(p)
    states = resolve_mode(mode)
    if (states[0] == "slide" and slip_sign_st is None) or (states[1] == "slide" and slip_sign_sw is None):
        _, E, _ = _k.contact_terms(x[:9], x[9:], pa, 0.0, 0.0)
        slip_sign_st, slip_sign_sw = _slip_signs(states, x[9:], E, slip_sign_st, slip_sign_sw)
    rows, Cf = mode_matrices(states, mu=_check_mu(mu), slip_sign_st=slip_sign_st or 0.0,
                             slip_sign_sw=slip_sign_sw or 0.0)
    return _k.contact_rhs(x, u, pa, rows, Cf)


@dataclass(frozen=True)
class GuardValues:
    """Values of the mode guards of model.md §2.4 at one state (each crosses 0 at its event).

    Attributes
    ----------
    swing_height : float
        ``g_sw,y`` in m; touchdown (impact) when it reaches 0 decreasing with
        ``swing_ahead > 0`` (S1, S3).
    swing_ahead : float
        Swing minus stance contact-point abscissa, m.
    normal_force_st, normal_force_sw : float
        ``F_n`` in N (NaN for a free foot). ``< 0`` is flight (invalid) in
        S1/S3; in S2/S4 ``F_n = 0`` is the force-based toe-off guard.
    stick_margin_st, stick_margin_sw : float
        ``mu_s F_n - |F_x|`` in N for sticking feet (NaN otherwise); < 0 starts a
        slip with ``s = -sign(F_x)`` (S1 -> S3, S2 -> S4).
    slip_velocity_st, slip_velocity_sw : float
        Tangential contact-point velocity in m/s; for a sliding foot, 0 is the
        stick test (S3 -> S1 or reversal).
    """

    swing_height: float
    swing_ahead: float
    normal_force_st: float
    normal_force_sw: float
    stick_margin_st: float
    stick_margin_sw: float
    slip_velocity_st: float
    slip_velocity_sw: float


def evaluate_guards(
    q: np.ndarray,
    qdot: np.ndarray,
    u: np.ndarray,
    p: BipedParams,
    *,
    mode,
    mu: float,
    mu_s: float | None = None,
    slip_sign_st: float | None = None,
    slip_sign_sw: float | None = None,
    phi0_st: float = 0.0,
) -> GuardValues:
    """Evaluate every guard of model.md §2.4 for a state in a mode.

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates and rates (SI).
    u : ndarray, shape (6,)
        Joint torques in N*m.
    p : BipedParams
        Model parameters.
    mode, mu, mu_s, slip_sign_st, slip_sign_sw
        As in :func:`contact_solve`.
    phi0_st : float, default 0.0
        Stance foot angle at touchdown, rad (positions of the contact points).

    Returns
    -------
    GuardValues
    """
    res = contact_solve(q, qdot, u, p, mode=mode, mu=mu, mu_s=mu_s, slip_sign_st=slip_sign_st,
                        slip_sign_sw=slip_sign_sw)
    st, sw = res.mode
    q = vector(q, 9, "q")
    pa = _params(p)
    O = _k.circle_centre(q, pa, float(phi0_st))
    r, _, _, _, _ = _k.body_states(q, np.zeros(9), pa, float(phi0_st))
    return GuardValues(
        swing_height=res.swing_height,
        swing_ahead=float(r[7, 0] - O[0]),
        normal_force_st=float(res.forces[1]),
        normal_force_sw=float(res.forces[3]) if sw != "free" else math.nan,
        stick_margin_st=float(res.friction_margin[0]),
        stick_margin_sw=float(res.friction_margin[1]),
        slip_velocity_st=float(res.contact_velocity[0]),
        slip_velocity_sw=float(res.contact_velocity[2]),
    )


def guard_events(
    p: BipedParams,
    *,
    mode,
    mu: float,
    torque=None,
    mu_s: float | None = None,
    slip_sign_st: float | None = None,
    slip_sign_sw: float | None = None,
):
    """Terminal event functions for ``scipy.integrate.solve_ivp`` implementing the guards of §2.4.

    Parameters
    ----------
    p : BipedParams
        Model parameters.
    mode : str or tuple
        Contact mode being integrated.
    torque : callable ``(t, x) -> u (6,)``, optional
        Joint torques in N*m; default zero.
    mu, mu_s : float
        As in :func:`contact_solve`.
    slip_sign_st, slip_sign_sw : {+1, -1}
        Required for sliding feet (the sign is fixed within a mode).

    Returns
    -------
    list of callable
        Each ``event(t, x)`` takes the 18-state ``[q_e, qdot_e]`` (a 14-state
        ``[q_a, qdot_a]`` is accepted in S1) and has ``terminal = True``,
        ``direction`` and ``name`` attributes. Names: ``swing_touchdown``
        (free swing foot reaches the floor ahead of the stance foot),
        ``<foot>_slip`` (sticking foot leaves the friction cone),
        ``<foot>_stop`` (sliding foot's slip velocity reaches 0),
        ``<foot>_lift`` (normal force reaches 0), with ``<foot>`` = stance/swing.
    """
    st, sw = resolve_mode(mode)
    for state, s, label in ((st, slip_sign_st, "st"), (sw, slip_sign_sw, "sw")):
        if state == "slide" and s not in (1, -1, 1.0, -1.0):
            raise ModelParameterError(f"slip_sign_{label}: a sliding foot needs +1 or -1, got {s!r}.")
    zero = np.zeros(6)

    def guards(t, x):
        x = np.asarray(x, dtype=float)
        if x.shape == (14,):
            q = np.concatenate([x[:7], [0.0, 0.0]])
            qd = np.concatenate([x[7:], [0.0, 0.0]])
        else:
            q, qd = x[:9], x[9:]
        u = zero if torque is None else torque(t, x)
        return evaluate_guards(q, qd, u, p, mode=(st, sw), mu=mu, mu_s=mu_s, slip_sign_st=slip_sign_st,
                               slip_sign_sw=slip_sign_sw)

    def make(name, fn, direction):
        def event(t, x):
            return fn(guards(t, x))

        event.terminal = True
        event.direction = direction
        event.name = name
        return event

    events = []
    for state, label, idx in ((st, "stance", 0), (sw, "swing", 1)):
        sfx = "st" if idx == 0 else "sw"
        if state == "stick":
            events.append(make(f"{label}_slip", lambda g, a=sfx: getattr(g, f"stick_margin_{a}"), -1))
        if state == "slide":
            events.append(make(f"{label}_stop", lambda g, a=sfx: getattr(g, f"slip_velocity_{a}"), 0))
        if state != "free":
            events.append(make(f"{label}_lift", lambda g, a=sfx: getattr(g, f"normal_force_{a}"), -1))
    if sw == "free":
        # Gate: only a foot ahead of the stance foot can touch down.
        events.append(make(
            "swing_touchdown",
            lambda g: g.swing_height if g.swing_ahead > 0.0 else abs(g.swing_height) + 1e-3,
            -1,
        ))
    return events


def stick_test(
    q: np.ndarray,
    qdot: np.ndarray,
    u: np.ndarray,
    p: BipedParams,
    *,
    mode,
    mu: float,
    foot: str = "st",
    mu_s: float | None = None,
    slip_sign_st: float | None = None,
    slip_sign_sw: float | None = None,
) -> tuple[str, float]:
    """Decide whether a foot at rest sticks or slides (model.md §2.4: S3 at ``xdot_s = 0``, S1 slip onset).

    The mode is solved with ``foot`` sticking; if its force is inside the
    friction cone (``mu_s``) it sticks, otherwise it slides with
    ``s = -sign(F_x)`` of the sticking solution.

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        State (SI); the tested foot should have zero tangential velocity.
    u : ndarray, shape (6,)
        Joint torques in N*m.
    p : BipedParams
        Model parameters.
    mode : str or tuple
        Current mode (the other foot keeps its state).
    foot : {"st", "sw"}, default "st"
        Foot to test.
    mu, mu_s, slip_sign_st, slip_sign_sw
        As in :func:`contact_solve` (the tested foot's sign is ignored).

    Returns
    -------
    state : {"stick", "slide"}
    sign : float
        0.0 when sticking, else the slip direction ``s``.
    """
    if foot not in ("st", "sw"):
        raise ModelParameterError(f"foot: expected 'st' or 'sw', got {foot!r}.")
    st, sw = resolve_mode(mode)
    mode_stick = ("stick", sw) if foot == "st" else (st, "stick")
    res = contact_solve(q, qdot, u, p, mode=mode_stick, mu=mu, mu_s=mu_s,
                        slip_sign_st=None if foot == "st" else slip_sign_st,
                        slip_sign_sw=None if foot == "sw" else slip_sign_sw)
    i = 0 if foot == "st" else 1
    if res.friction_margin[i] >= -_FORCE_TOL * p.total_mass * p.gravity:
        return "stick", 0.0
    return "slide", -math.copysign(1.0, res.forces[2 * i])


def project_to_constraints(
    q: np.ndarray,
    qdot: np.ndarray,
    p: BipedParams,
    *,
    mode,
    phi0_st: float = 0.0,
    phi0_sw: float = 0.0,
    g_target: np.ndarray | None = None,
    tol: float = 1e-12,
    max_iter: int = 20,
):
    """Project a state onto the contact constraints of a mode (model.md §2.3 notes).

    Positions: minimum-norm Gauss-Newton on the enforced rows of
    ``g = [g_st; g_sw]`` (y rows to 0, x rows to ``g_target`` or their current
    value). Velocities: the ``D``-metric projection (a plastic correction)
    ``qdot <- qdot - D^{-1} K^T (K D^{-1} K^T)^{-1} K qdot``.

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        State to project (SI).
    p : BipedParams
        Model parameters.
    mode : str or tuple
        Contact mode (rows as in :func:`mode_matrices`).
    phi0_st, phi0_sw : float, default 0.0
        Foot touchdown angles, rad (they define ``g``'s x rows).
    g_target : ndarray, shape (4,), optional
        Targets of the x rows of sticking feet (m); NaN or None keeps the current value.
    tol : float, default 1e-12
        Position residual in m.
    max_iter : int, default 20
        Newton iterations.

    Returns
    -------
    q, qdot : ndarray, shape (9,)
        Projected state.
    """
    q = vector(q, 9, "q").copy()
    qdot = vector(qdot, 9, "qdot").copy()
    pa = _params(p)
    rows, _ = mode_matrices(mode, slip_sign_st=1.0, slip_sign_sw=1.0)
    g0, _, _ = _k.contact_terms(q, qdot, pa, float(phi0_st), float(phi0_sw))
    target = g0.copy()
    target[[1, 3]] = 0.0
    if g_target is not None:
        gt = vector(g_target, 4, "g_target")
        target = np.where(np.isnan(gt), target, gt)
    for _ in range(max_iter):
        g, E, _ = _k.contact_terms(q, qdot, pa, float(phi0_st), float(phi0_sw))
        r = g[rows] - target[rows]
        if np.max(np.abs(r)) <= tol:
            break
        K = E[rows]
        q -= K.T @ np.linalg.solve(K @ K.T, r)
    D, _, _ = _k.dhg(q, qdot, pa)
    _, E, _ = _k.contact_terms(q, qdot, pa, float(phi0_st), float(phi0_sw))
    K = E[rows]
    DinvKt = np.linalg.solve(D, K.T)
    qdot = qdot - DinvKt @ np.linalg.solve(K @ DinvKt, K @ qdot)
    return q, qdot
