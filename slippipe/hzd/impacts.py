"""Impacts between gait phases on the zero-dynamics surfaces: invariance, impulsive torques, gait construction.

Hybrid invariance (paper Eq. 20 and 29) asks that the impact map sends the
pre-impact state on ``Z_from`` to a state on ``Z_to``:

- positions: ``alpha_to[:, 0] = H0 T q^-`` and ``theta+_to = c T q^-``
  (``T`` the relabeling, model.md §1.2);
- velocities: ``eta2+ = J_y^to(theta+) qdot_a^+ = 0``.

The velocity condition is met by impulsive joint torques
``M_imp = B_e tau_imp`` (model.md §3), linear in ``qdot^-`` so that the
zero-dynamics impact maps stay linear. Two constructions:

- :func:`hybrid_invariant_gait` (a pre-impact state of one direction, e.g. the
  end of a non-slip phase): impulsive torques at the two ankles cancel the
  ankle rows of ``eta2+`` with the template's ankle ``alpha_1``, and the other
  four rows of ``alpha_1`` follow Westervelt's formula
  ``alpha_1 = alpha_0 + (Dtheta/M) H0 w+ / (c w+)``;
- :func:`invariance_torques` with all six joints (a pre-impact state with a slip
  velocity, e.g. the end of a slip phase): six impulsive torques solve
  ``eta2+ = 0`` for any ``qdot^-``.

Internal torques do not change the angular momentum about the new contact
point, so ``xi2+`` (and in a slip impact ``x2s+``) does not depend on
``tau_imp``: the zero-dynamics maps (:mod:`.chain`) are exact for any
hybrid-invariant choice of torques.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import model as _m
from ..model import BipedParams, RELABEL_MATRIX
from ..model import fast as _fast
from .gait import H0, Gait, HzdError

__all__ = [
    "ImpactOnSurface",
    "invariance_torques",
    "impact_on_surface",
    "hybrid_invariant_gait",
    "InvariantGaitInfo",
    "check_invariance",
    "ANKLE_JOINTS",
    "touchdown_end",
    "touchdown_by_knee",
    "touchdown_at_end",
    "TOUCHDOWN_MAX_CLEARANCE_M",
    "TOUCHDOWN_WINDOW",
]

#: Indices in ``u`` / ``tau_imp`` of the swing (q6) and stance (q7) ankle torques.
ANKLE_JOINTS = (4, 5)


def _qe(q_a, x_s=0.0):
    q = np.zeros(9)
    q[:7] = q_a
    q[7] = x_s
    return q


def _impact(q9, qdot9, p, *, mu, mu_s, leading, tau=None, trailing="free"):
    # relabel=True: in the zero-dynamics chains every touchdown hands the stance to the touching-down foot;
    # a trailing foot that stays down (4-row impact) toes off at once (Eq. 8, double support neglected, Sec. 4)
    return _m.impact_map(q9, qdot9, p, mu=mu, mu_s=mu_s, tau_imp=tau, leading=leading, trailing=trailing,
                         relabel=True)


def _resolve_trailing(q9, qdot9, p, *, mu, mu_s, leading, trailing):
    """Fix the trailing outcome of "auto" from the impact without torques (so torques do not switch it)."""
    if trailing != "auto":
        return trailing
    return _impact(q9, qdot9, p, mu=mu, mu_s=mu_s, leading=leading, trailing="auto").trailing


def invariance_torques(
    q_minus: np.ndarray,
    qdot_minus: np.ndarray,
    gait_to: Gait,
    p: BipedParams,
    *,
    mu: float,
    mu_s: float | None = None,
    leading: str = "stick",
    joints=(0, 1, 2, 3, 4, 5),
    rows=None,
    trailing: str = "free",
) -> np.ndarray:
    """Impulsive joint torques that put the post-impact velocity on ``Z_to`` (``eta2+ = 0``).

    Solves ``(J_y^to T (Delta qdot^- + Delta_tau tau))[rows] = 0`` for the
    torques of ``joints`` (model.md §3), with the impact outcome that
    :func:`slippipe.model.impact_map` chooses for ``qdot^-``.

    Parameters
    ----------
    q_minus : ndarray, shape (9,)
        Pre-impact coordinates (rad, m), swing foot on the floor.
    qdot_minus : ndarray, shape (9,)
        Pre-impact rates (rad/s, m/s).
    gait_to : Gait
        Constraints of the phase after the impact (new labels).
    p : BipedParams
        Model parameters.
    mu : float
        Kinetic friction coefficient (sliding outcome).
    mu_s : float, optional
        Static coefficient (cone checks); default ``mu``.
    leading : {"stick", "slide"}, default "stick"
        Outcome of the touching-down foot.
    joints : sequence of int, default all six
        Entries of ``tau_imp`` that are free (0..5: q2..q7 joints).
    rows : sequence of int, optional
        Output rows to cancel; default ``joints`` (the same number as joints).
    trailing : {"free", "auto", "stick", "slide"}, default "free"
        Outcome of the pre-impact stance foot: ``"free"`` lifts it off (paper Eq. 6, Sec. 4);
        ``"auto"`` applies the model's rule (4-row impact when the 2-row one would push the
        trailing foot into the floor), followed by an immediate toe-off (Eq. 8, identity).

    Returns
    -------
    ndarray, shape (6,)
        ``tau_imp`` in N*m*s (zero outside ``joints``).
    """
    joints = list(joints)
    rows = list(joints if rows is None else rows)
    if len(rows) != len(joints):
        raise HzdError(f"rows: expected as many output rows as joints ({len(joints)}), got {len(rows)}.")
    if trailing == "auto":
        trailing = _resolve_trailing(q_minus, qdot_minus, p, mu=mu, mu_s=mu_s, leading=leading, trailing=trailing)
    res = _impact(q_minus, qdot_minus, p, mu=mu, mu_s=mu_s, leading=leading, trailing=trailing)
    q_plus = RELABEL_MATRIX @ q_minus[:7]
    Jy = gait_to.output_jacobian(gait_to.theta_of(q_plus))
    base = Jy @ (RELABEL_MATRIX @ (res.delta @ qdot_minus)[:7])
    gain = Jy @ (RELABEL_MATRIX @ res.delta_tau[:7])
    tau = np.zeros(6)
    if joints:
        A = gain[np.ix_(rows, joints)]
        cond = np.linalg.cond(A)
        if not np.isfinite(cond) or cond > 1e12:
            raise HzdError(f"impulsive torques for gait {gait_to.name!r}: singular system (cond {cond:.3g}).")
        tau[joints] = np.linalg.solve(A, -base[rows])
    return tau


@dataclass(frozen=True)
class ImpactOnSurface:
    """One impact from a state on ``Z_from`` (or any state) to the next phase.

    Attributes
    ----------
    q_plus, qdot_plus : ndarray, shape (9,)
        Post-impact coordinates and rates in the new labels (``x_s`` is the new
        contact abscissa; the zero dynamics reset it to 0, paper Eq. 30).
    tau_imp : ndarray, shape (6,)
        Impulsive joint torques used, N*m*s.
    eta1, eta2 : ndarray, shape (6,)
        Output error (rad) and rate (rad/s) of ``gait_to`` after the impact.
    impact : slippipe.model.ImpactResult
        The model's impact result (impulses, outcome, validity).
    """

    q_plus: np.ndarray
    qdot_plus: np.ndarray
    tau_imp: np.ndarray
    eta1: np.ndarray
    eta2: np.ndarray
    impact: object

    @property
    def valid(self) -> bool:
        """The model's checks of the impact outcome passed."""
        return bool(self.impact.valid)

    @property
    def message(self) -> str:
        """The model's message ("ok" or the failed checks)."""
        return str(self.impact.message)


def impact_on_surface(
    q_minus: np.ndarray,
    qdot_minus: np.ndarray,
    gait_to: Gait,
    p: BipedParams,
    *,
    mu: float,
    mu_s: float | None = None,
    leading: str = "stick",
    tau_imp: np.ndarray | None = None,
    joints=(0, 1, 2, 3, 4, 5),
    trailing: str = "free",
) -> ImpactOnSurface:
    """Apply the impact with hybrid-invariant impulsive torques and measure ``eta+`` of the next gait.

    Parameters
    ----------
    q_minus, qdot_minus : ndarray, shape (9,)
        Pre-impact state (rad, m; rad/s, m/s).
    gait_to : Gait
        Next phase.
    p : BipedParams
        Model parameters.
    mu : float
        Kinetic friction coefficient.
    mu_s : float, optional
        Static coefficient; default ``mu``.
    leading : {"stick", "slide"}, default "stick"
        Outcome of the touching-down foot.
    tau_imp : ndarray, shape (6,), optional
        Torques to use; default :func:`invariance_torques` on ``joints``.
    joints : sequence of int, default all six
        Free torques when ``tau_imp`` is not given.
    trailing : {"free", "auto", "stick", "slide"}, default "free"
        Outcome of the pre-impact stance foot; ``"auto"`` takes the first of free, stick, slide
        whose impact with its own invariance torques passes the model's checks.

    Returns
    -------
    ImpactOnSurface
    """
    q_minus = np.asarray(q_minus, dtype=float)
    qdot_minus = np.asarray(qdot_minus, dtype=float)
    first = None
    errors = []
    for trail in (("free", "stick", "slide") if trailing == "auto" else (trailing,)):
        try:
            tau = (invariance_torques(q_minus, qdot_minus, gait_to, p, mu=mu, mu_s=mu_s, leading=leading,
                                      joints=joints, trailing=trail)
                   if tau_imp is None else np.asarray(tau_imp, dtype=float))
        except HzdError as e:
            if trailing != "auto":
                raise
            errors.append(f"trailing {trail}: {e}")
            continue
        res = _impact(q_minus, qdot_minus, p, mu=mu, mu_s=mu_s, leading=leading, tau=tau, trailing=trail)
        eta1, eta2 = gait_to.eta(res.q_plus[:7], res.qdot_plus[:7])
        out = ImpactOnSurface(res.q_plus, res.qdot_plus, tau, eta1, eta2, res)
        if res.valid:
            return out
        first = out if first is None else first
    if first is None:
        raise HzdError("; ".join(errors))
    return first


@dataclass(frozen=True)
class InvariantGaitInfo:
    """How a hybrid-invariant gait was built.

    Attributes
    ----------
    tau_gain : ndarray, shape (6,)
        Impulsive torques per rad/s of pre-impact ``thetadot`` (N*m*s per rad/s),
        nonzero at the ankles only: ``tau_imp = tau_gain * thetadot^-``.
    q_minus : ndarray, shape (7,)
        Pre-impact configuration (rad).
    w_plus : ndarray, shape (7,)
        Post-impact joint rates per rad/s of pre-impact ``thetadot`` (new labels).
    eta2_per_thetadot : ndarray, shape (6,)
        ``eta2+`` per rad/s of pre-impact ``thetadot`` of the built gait (rad/s per rad/s; ~1e-16).
    impact_valid : bool
        The model's impact checks at ``thetadot^- = 1 rad/s`` passed.
    impact_message : str
        Their message.
    """

    tau_gain: np.ndarray
    q_minus: np.ndarray
    w_plus: np.ndarray
    eta2_per_thetadot: np.ndarray
    impact_valid: bool
    impact_message: str


def hybrid_invariant_gait(alpha, *, trailing: str = "free", **kwargs):
    """Make a gait hybrid invariant: its end points and impulsive ankle torques (model.md §3, paper Eq. 20, 29).

    See :func:`_hybrid_invariant_gait` for the parameters; ``trailing="auto"``
    tries the trailing outcomes free, stick, slide and returns the first whose
    impact (with the built torques) passes the model's checks.
    """
    if trailing != "auto":
        return _hybrid_invariant_gait(alpha, trailing=trailing, **kwargs)
    first = None
    errors = []
    for trail in ("free", "stick", "slide"):
        try:
            out = _hybrid_invariant_gait(alpha, trailing=trail, **kwargs)
        except HzdError as e:
            errors.append(f"trailing {trail}: {e}")
            continue
        if out[1].impact_valid:
            return out
        first = out if first is None else first
    if first is None:
        raise HzdError("; ".join(errors))
    return first


def _hybrid_invariant_gait(
    alpha: np.ndarray,
    *,
    theta_minus: float,
    p: BipedParams,
    mu: float,
    mu_s: float | None = None,
    previous: Gait | None = None,
    previous_xdot_s: float = 0.0,
    leading: str = "stick",
    ankle_torques: bool = True,
    name: str = "",
    trailing: str = "free",
) -> tuple[Gait, InvariantGaitInfo]:
    """Make a gait hybrid invariant: its end points and impulsive ankle torques (model.md §3, paper Eq. 20, 29).

    The last control points ``alpha[:, M-1:]`` and ``theta_minus`` (of the
    previous gait, or of this one for a periodic gait) fix the pre-impact
    state per unit ``thetadot^-``. The returned gait has

    - ``alpha[:, 0] = H0 T q^-``, ``theta+ = c T q^-`` (positions invariant);
    - ankle rows of ``alpha[:, 1]`` as given, the ankle impulsive torques
      chosen so that the ankle rows of ``eta2+`` vanish (``ankle_torques``);
    - the other rows of ``alpha[:, 1] = alpha_0 + (Dtheta/M) H0 w+ / (c w+)``
      (all six rows if ``ankle_torques`` is False: Westervelt's construction).

    Parameters
    ----------
    alpha : ndarray, shape (6, M + 1), M >= 3
        Template control points (rad); columns 0 and 1 are overwritten as above.
    theta_minus : float
        End of this gait's phase, rad.
    p : BipedParams
        Model parameters.
    mu : float
        Kinetic friction coefficient of the floor.
    mu_s : float, optional
        Static coefficient; default ``mu``.
    previous : Gait, optional
        Gait before the impact; default: this gait (periodic walking).
    previous_xdot_s : float, default 0.0
        Slip rate per rad/s of ``thetadot`` at the end of ``previous`` (m/rad);
        nonzero only if the previous phase was sliding.
    leading : {"stick", "slide"}, default "stick"
        Outcome of the touching-down foot.
    ankle_torques : bool, default True
        Use the ankle impulses (model.md §3 fix) or not.
    name : str, default ""
        Label of the built gait.
    trailing : {"free", "auto", "stick", "slide"}, default "free"
        Outcome of the pre-impact stance foot (see :func:`invariance_torques`).

    Returns
    -------
    gait : Gait
    info : InvariantGaitInfo
    """
    alpha = np.array(alpha, dtype=float)
    if alpha.ndim != 2 or alpha.shape[0] != 6 or alpha.shape[1] < 4:
        raise HzdError(f"alpha: expected shape (6, M+1) with M >= 3, got {alpha.shape}.")
    M = alpha.shape[1] - 1
    tm = float(theta_minus)
    if previous is None:
        prev = Gait(alpha, theta_plus=tm - 0.5, theta_minus=tm, name=name)  # theta+ fixed below
        # the end of a periodic gait does not depend on theta+ except through Dtheta: iterate once exactly
        q_minus = prev.q(tm)
        theta_plus = float(prev.c @ (RELABEL_MATRIX @ q_minus))
        prev = Gait(alpha, theta_plus=theta_plus, theta_minus=tm, name=name)
    else:
        prev = previous
        q_minus = prev.q(prev.theta_minus)
        theta_plus = float(prev.c @ (RELABEL_MATRIX @ q_minus))
    q_plus = RELABEL_MATRIX @ q_minus
    alpha[:, 0] = H0 @ q_plus
    w_minus = np.zeros(9)
    w_minus[:7] = prev.dq(prev.theta_minus)
    w_minus[7] = previous_xdot_s
    q9 = _qe(q_minus)
    trial = Gait(alpha, theta_plus=theta_plus, theta_minus=tm, name=name)
    res0 = _impact(q9, w_minus, p, mu=mu, mu_s=mu_s, leading=leading, trailing=trailing)
    tau = np.zeros(6)
    if ankle_torques:
        tau = invariance_torques(q9, w_minus, trial, p, mu=mu, mu_s=mu_s, leading=leading, joints=ANKLE_JOINTS,
                                 trailing=trailing)
    w_plus = RELABEL_MATRIX @ (res0.delta @ w_minus + res0.delta_tau @ tau)[:7]
    cw = float(trial.c @ w_plus)
    if abs(cw) < 1e-9:
        raise HzdError(f"gait {name!r}: the impact leaves thetadot+ = 0 (c w+ = {cw:.3g}); no invariant alpha_1.")
    free_rows = [r for r in range(6) if not (ankle_torques and r in ANKLE_JOINTS)]
    slope = (H0 @ w_plus) / cw
    alpha[free_rows, 1] = alpha[free_rows, 0] + (tm - theta_plus) / M * slope[free_rows]
    gait = Gait(alpha, theta_plus=theta_plus, theta_minus=tm, name=name)
    if previous is None:
        # periodic: the pre-impact direction is that of the built gait (alpha[:, M-1:] unchanged, same Dtheta)
        w_chk = np.zeros(9)
        w_chk[:7] = gait.dq(tm)
        if not np.allclose(w_chk, w_minus, rtol=0, atol=1e-12):
            raise HzdError(f"gait {name!r}: order M = {M} too low, alpha_1 changes the end velocity.")
    res = _impact(q9, w_minus, p, mu=mu, mu_s=mu_s, leading=leading, tau=tau, trailing=trailing)
    _, eta2 = gait.eta(res.q_plus[:7], res.qdot_plus[:7])
    info = InvariantGaitInfo(tau_gain=tau, q_minus=q_minus, w_plus=w_plus, eta2_per_thetadot=eta2,
                             impact_valid=bool(res.valid), impact_message=str(res.message))
    return gait, info


def check_invariance(
    gait_from: Gait,
    gait_to: Gait,
    p: BipedParams,
    *,
    thetadot_minus: float,
    xdot_s_minus: float = 0.0,
    mu: float,
    mu_s: float | None = None,
    leading: str = "stick",
    tau_imp: np.ndarray | None = None,
    joints=(0, 1, 2, 3, 4, 5),
    trailing: str = "free",
) -> ImpactOnSurface:
    """Hybrid invariance of one impact (paper Eq. 20, 29): ``eta+`` of ``gait_to`` after leaving ``gait_from``.

    Parameters
    ----------
    gait_from, gait_to : Gait
        Phases before and after the impact.
    p : BipedParams
        Model parameters.
    thetadot_minus : float
        Pre-impact ``thetadot`` (rad/s).
    xdot_s_minus : float, default 0.0
        Pre-impact slip rate of the stance foot (m/s; nonzero after a slip phase).
    mu, mu_s, leading, tau_imp, joints, trailing
        As :func:`impact_on_surface`.

    Returns
    -------
    ImpactOnSurface
        ``eta1``, ``eta2`` are zero (to rounding) when the impact is hybrid invariant.
    """
    q_minus = gait_from.q(gait_from.theta_minus)
    qd = np.zeros(9)
    qd[:7] = gait_from.dq(gait_from.theta_minus) * thetadot_minus
    qd[7] = xdot_s_minus
    return impact_on_surface(_qe(q_minus), qd, gait_to, p, mu=mu, mu_s=mu_s, leading=leading, tau_imp=tau_imp,
                             joints=joints, trailing=trailing)


def _swing_clearances(gait: Gait, p: BipedParams, theta: np.ndarray) -> np.ndarray:
    """Swing-foot clearance ``g_sw,y(q(theta))`` (m) on a grid of ``theta`` (rad), the gait evaluated once.

    The model's contact kernel without the per-call checks (``slippipe.model.fast``); the grid's
    configurations come from one vectorised :meth:`Gait.q`, which can differ from the scalar call in the
    last bit, so callers use the signs of these values to bracket and the scalar height for roots.
    """
    qs = gait.q(np.asarray(theta, dtype=float))
    pa = np.ascontiguousarray(p.array, dtype=float)
    q = np.zeros(9)
    zero = np.zeros(9)
    out = np.empty(qs.shape[0])
    for i in range(qs.shape[0]):
        q[:7] = qs[i]
        out[i] = _fast.contact_terms(q, zero, pa)[0][3]
    return out


def touchdown_end(gait: Gait, p: BipedParams, *, extend: float = 0.3, n: int = 400) -> float | None:
    """Phase variable where the swing foot first reaches the floor moving down, near the gait's end.

    A constraint fitted to data ends at the measured heel strike, where the
    model's swing circle is generally a little above or below the floor. The
    first downward zero of ``g_sw,y(q(theta))`` after mid-phase (up to
    ``extend`` times the range beyond ``theta-``) is the model's touchdown;
    :meth:`Gait.restrict` moves the end there exactly.

    Parameters
    ----------
    gait : Gait
        Constraints of the phase.
    p : BipedParams
        Model parameters.
    extend : float, default 0.3
        Search beyond ``theta-``, as a fraction of ``theta- - theta+``.
    n : int, default 400
        Search grid points.

    Returns
    -------
    float or None
        The touchdown ``theta`` (rad), or None if the swing foot does not reach the floor.
    """
    from scipy.optimize import brentq

    d = gait.delta_theta
    th = gait.theta_plus + d * np.linspace(0.5, 1.0 + extend, n)

    def height(t):
        return float(_m.contact_vectors(_qe(gait.q(t)), p)[1][1])

    h = _swing_clearances(gait, p, th)  # the grid only brackets: the root is found with height() as before
    down = np.nonzero((h[:-1] > 0) & (h[1:] <= 0))[0]
    if down.size == 0:
        return None
    k = int(down[0])
    return float(brentq(height, th[k], th[k + 1], xtol=1e-13)) if h[k + 1] < 0 else float(th[k + 1])


#: Largest swing-foot clearance (m, either sign) at the fitted end of a phase that :func:`touchdown_at_end` closes by
#: moving the swing leg instead of moving the end. The fitted end is the recorded heel strike; there the model's swing
#: circle is within +-8 mm of the floor on the simulated batteries (filtered kinematics and the fitted foot circle), and
#: the foot comes down slowly (a few cm/s), so a 3 mm clearance moves the first crossing by about 10 % of the phase.
TOUCHDOWN_MAX_CLEARANCE_M = 0.015
#: Largest distance (fraction of the phase) between the fitted end and the model's first touchdown within which the
#: end is moved to the touchdown (:func:`slippipe.hzd.construction.end_at_touchdown`): about one mocap frame of a
#: 0.37 s single stance at 100 Hz. On the truth trajectories of the simulated walk (fit ending at the last frame
#: before the strike) the touchdown is 0.2-1.1 % beyond the fitted end; on the fitted constraints of the simulated
#: batteries it is -13 % to +12 % away.
TOUCHDOWN_WINDOW = 0.02
#: Output rows (``H0 q = q2..q7``) that :func:`touchdown_at_end` moves: swing hip q4, swing knee q5, swing ankle q6.
SWING_ROWS = (2, 3, 4)


def touchdown_at_end(gait: Gait, p: BipedParams, *, max_clearance: float = TOUCHDOWN_MAX_CLEARANCE_M,
                     max_change: float = 0.1, rows=SWING_ROWS) -> tuple[Gait, np.ndarray, float] | None:
    """Put the swing foot on the floor at the fitted ``theta-`` (the recorded heel strike) with the least swing-leg change.

    The last two control points of the swing hip, knee and ankle rows are shifted together (end slopes kept) by
    the least-norm ``d`` with ``g_sw,y(q(theta-)) = 0`` (Gauss-Newton). The phase keeps its recorded end, so the
    heel strike happens in the recorded configuration, where the recorded double stance that follows starts.
    (:func:`touchdown_end` moves the end instead; with the foot landing slowly a clearance of a few mm moves it by
    10 % of the phase, beyond the fitted data when the foot is above the floor.)

    Parameters
    ----------
    gait : Gait
        Constraints of the phase (ending at a recorded heel strike).
    p : BipedParams
        Model parameters.
    max_clearance : float, default :data:`TOUCHDOWN_MAX_CLEARANCE_M`
        Largest ``|g_sw,y|`` at ``theta-`` that is closed, m.
    max_change : float, default 0.1
        Largest shift of one row, rad.
    rows : tuple of int, default :data:`SWING_ROWS`
        Output rows moved.

    Returns
    -------
    (Gait, ndarray, float) or None
        The gait, the shifts (rad, one per row) and the clearance closed (m); None where the clearance is larger,
        the shift does not converge within ``max_change``, the foot would not be moving down at ``theta-``, or it
        would cross the floor earlier in the second half of the phase.
    """
    idx = list(rows)

    def shifted(d):
        a = np.array(gait.alpha)
        a[idx, -2:] += np.asarray(d)[:, None]
        return gait.replace(alpha=a)

    def height(g, th=None):
        return float(_m.contact_vectors(_qe(g.q(g.theta_minus if th is None else th)), p)[1][1])

    h0 = height(gait)
    if not abs(h0) <= max_clearance:
        return None
    d = np.zeros(len(idx))
    h, eps = h0, 1e-6
    for _ in range(20):
        if abs(h) < 1e-11:
            break
        J = np.array([(height(shifted(d + eps * e)) - h) / eps for e in np.eye(len(idx))])
        if not np.any(J):
            return None
        d = d - h * J / float(J @ J)
        h = height(shifted(d))
    if abs(h) >= 1e-9 or np.max(np.abs(d)) > max_change:
        return None
    g = shifted(d)
    # the foot comes down at theta- and does not cross the floor before it in the second half of the phase
    th = g.theta_plus + g.delta_theta * np.linspace(0.5, 1.0, 201)[:-1]
    hs = _swing_clearances(g, p, th)
    if hs[-1] <= 0 or np.any((hs[:-1] > 0) & (hs[1:] <= 0)):
        return None
    return g, d, h0


def touchdown_by_knee(gait: Gait, p: BipedParams, *, max_change: float = 0.3) -> tuple[Gait, float] | None:
    """Put the swing foot on the floor at ``theta-`` by shifting the swing-knee end (last two control points).

    For a fitted phase whose model swing circle passes just above the floor at
    the measured heel strike (no touchdown, :func:`touchdown_end` is None):
    the swing knee's ``alpha[3, M-1:]`` are shifted by the same amount (end
    slope kept) so that ``g_sw,y(q(theta-)) = 0``.

    Parameters
    ----------
    gait : Gait
        Constraints of the phase.
    p : BipedParams
        Model parameters.
    max_change : float, default 0.3
        Largest shift, rad.

    Returns
    -------
    (Gait, float) or None
        The adjusted gait and the shift (rad), or None if no shift within ``max_change`` works.
    """
    from scipy.optimize import brentq

    def shifted(d):
        a = np.array(gait.alpha)
        a[3, -2:] += d
        return gait.replace(alpha=a)

    def height(d):
        return float(_m.contact_vectors(_qe(shifted(d).q(gait.theta_minus)), p)[1][1])

    grid = np.linspace(-max_change, max_change, 61)
    grid = grid[np.argsort(np.abs(grid))]
    h0 = height(0.0)
    for d in grid[1:]:
        if np.sign(height(d)) != np.sign(h0):
            lo, hi = sorted((0.0, d))
            root = brentq(height, lo, hi, xtol=1e-13)
            return shifted(root), float(root)
    return None
