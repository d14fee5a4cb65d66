"""Output-tracking controllers of the biped in every contact mode (paper Secs. 2.2, 3.2, 3.3; model.md §3).

Every law uses the bordered (KKT) contact solve of model.md §2.3, which is affine in the
joint torques:

    qddot = a0 + A_u u,        F = f0 + F_u u

(``a0``, ``f0`` with ``u = 0``; one factorization, seven right-hand sides). With the outputs
``y = H0 q - h_d`` of a :class:`~slippipe.control.constraints.VirtualConstraint`,

    yddot = J_y qddot + b,    b = -h_d'' (c qdot)^2  (theta phases)  or  -h_d''(t)  (time phases)

so ``L_g L_f h = J_y A_u`` and ``L_f^2 h = J_y a0 + b``.

- **Feedback linearization, S1 and S3** (6 outputs q2..q7): ``u = (J_y A_u)^{-1} (v - J_y a0 - b)``
  with ``v = -K_p y - K_d ydot``. In S3 the contact solve has the sliding stance foot
  (Coulomb, ``F_x = -mu s F_n``); ``J_y`` has a zero ``x_s`` column, so ``q1`` and ``x_s``
  are the unactuated coordinates.
- **Double stance, over-actuated (Eq. 4)**: 5 outputs ``q_di`` and the torque constraint
  ``r_u^T u = 0``: ``[J_y A_u; r_u^T] u = [v - J_y a0 - b; 0]``.
- **Double-stance slip, fully actuated (Sec. 3.3)**: 6 outputs ``q_i``:
  ``u = (S D_ext^{-1} B_ext)^{-1} (qddot_i* + S D_ext^{-1} [C qdot + G; Kdot qdot])``. This is
  the law above with ``A_u = S D_ext^{-1} B_ext`` and ``a0 = -S D_ext^{-1}[C qdot + G; Kdot qdot]``;
  it corrects the paper's sign and missing inverse (model.md §3, §8.4).

- **Contact-consistent least squares (``law="qp"``; double stance on measured data)**: any number
  of outputs ``k`` (7 in double stance: every joint coordinate, although the closed chain leaves
  5 degrees of freedom), torques from the small quadratic program

      min_u  |W_y^(1/2) (J_y qddot(u) + b - v)|^2 + damping^2 sum_j (u_j / u_ref_j)^2
      s.t.   F_n,i(u) >= 0,  |F_x,i(u)| <= mu_s F_n,i(u)   (every sticking foot; F_n >= 0 for sliding)

  so the model's contact forces are physical by construction and the output accelerations are
  the best the closed chain allows; the residual ``J_y qddot + b - v`` is returned
  (``ControlResult.tracking_residual``). In double stance the vertical split of the load
  between the feet is fixed by the motion (angular momentum about a contact point), so a
  measured motion that does not close the model's chain cannot be tracked exactly with
  ``F_n >= 0``: the program trades output accuracy for physical forces, and says how much.

The condition number of the square decoupling matrix is returned with every torque; the
hybrid simulation stops at a singular one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slippipe.control.constraints import VirtualConstraint
from slippipe.errors import ParameterError
from slippipe.model import INPUT_MATRIX, BipedParams, mode_matrices
from slippipe.model import fast as _k  # unchecked fast path (slippipe.model.fast)

__all__ = ["Gains", "AffineDynamics", "affine_dynamics", "ControlResult", "PhaseController",
           "torque_direction", "torque_constraint_condition", "solve_qp", "contact_constraints", "LAWS",
           "force_target_of"]

#: Torque laws of :class:`PhaseController`.
LAWS = ("exact", "qp")


@dataclass(frozen=True)
class Gains:
    """PD gains of the output dynamics ``yddot = -kp y - kd ydot``.

    Parameters
    ----------
    kp : float, default 400.0
        Proportional gain, 1/s^2.
    kd : float, default 40.0
        Derivative gain, 1/s (critically damped at ``kd = 2 sqrt(kp)``).
    """

    kp: float = 400.0
    kd: float = 40.0

    def __post_init__(self):
        for name in ("kp", "kd"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"Gains.{name}: must be finite and >= 0, got {v!r}")
            object.__setattr__(self, name, v)


@dataclass(frozen=True)
class AffineDynamics:
    """``qddot = a0 + A_u u`` and ``F = f0 + F_u u`` of one contact mode at one state.

    Attributes
    ----------
    a0 : numpy.ndarray, shape (9,)
    A_u : numpy.ndarray, shape (9, 6)
    f0 : numpy.ndarray, shape (4,)
        Contact forces ``[F_x_st, F_n_st, F_x_sw, F_n_sw]`` (N) at ``u = 0``.
    F_u : numpy.ndarray, shape (4, 6)
    E : numpy.ndarray, shape (4, 9)
        Contact Jacobian.
    """

    a0: np.ndarray
    A_u: np.ndarray
    f0: np.ndarray
    F_u: np.ndarray
    E: np.ndarray


def affine_dynamics(q, qdot, p: BipedParams, *, mode, mu: float = 0.0, slip_sign_st: float = 0.0,
                    slip_sign_sw: float = 0.0, _matrices=None) -> AffineDynamics:
    """Affine dependence of accelerations and contact forces on the torques (model.md §2.3).

    Parameters
    ----------
    q, qdot : array_like, shape (9,)
        Extended state (rad, m; rad/s, m/s).
    p : BipedParams
        Model parameters.
    mode : str or tuple
        Contact mode (``"S1"``, ``"S2"``, ``"S3"``, ``"S4i"``, ``"S4ii"`` or a tuple).
    mu : float
        Kinetic friction coefficient of sliding feet.
    slip_sign_st, slip_sign_sw : float
        Slip direction ``s`` (+1/-1) of sliding feet.

    Returns
    -------
    AffineDynamics
    """
    q = np.ascontiguousarray(q, dtype=float)
    qdot = np.ascontiguousarray(qdot, dtype=float)
    if q.shape != (9,) or qdot.shape != (9,):
        raise ParameterError(f"affine_dynamics: q and qdot must be (9,), got {q.shape}, {qdot.shape}")
    pa = p.array
    D, hq, G = _k.dynamics_terms(q, qdot, pa)
    _, E, edq = _k.contact_terms(q, qdot, pa, 0.0, 0.0)
    if _matrices is None:
        rows, Cf = mode_matrices(mode, mu=mu, slip_sign_st=slip_sign_st, slip_sign_sw=slip_sign_sw)
    else:
        rows, Cf = _matrices
    k = rows.shape[0]
    K = np.zeros((9 + k, 9 + k))
    K[:9, :9] = D
    K[:9, 9:] = -E.T @ Cf
    K[9:, :9] = E[rows]
    rhs = np.zeros((9 + k, 7))
    rhs[:9, 0] = -hq - G
    rhs[9:, 0] = -edq[rows]
    rhs[:9, 1:] = INPUT_MATRIX
    sol = np.linalg.solve(K, rhs)
    lam = sol[9:]
    forces = Cf @ lam
    return AffineDynamics(a0=sol[:9, 0], A_u=sol[:9, 1:], f0=forces[:, 0], F_u=forces[:, 1:], E=E)


@dataclass(frozen=True)
class ControlResult:
    """Torques and diagnostics of one controller evaluation.

    Attributes
    ----------
    u : numpy.ndarray, shape (6,)
        Joint torques, N*m.
    qddot : numpy.ndarray, shape (9,)
        Closed-loop accelerations.
    forces : numpy.ndarray, shape (4,)
        Contact forces ``[F_x_st, F_n_st, F_x_sw, F_n_sw]``, N.
    y, ydot : numpy.ndarray, shape (k,)
        Outputs (rad) and their rates (rad/s).
    condition : float
        2-norm condition number of the square decoupling matrix (``law="qp"``: of the
        weighted, damped least-squares matrix).
    theta : float
        Phase variable.
    tracking_residual : float
        RMS over the outputs of ``J_y qddot + b - v`` (rad/s^2): 0 when the law tracks exactly.
    active : str
        Contact constraints active in the ``law="qp"`` solution (``"stance F_n"``, ...), or ``""``.
    """

    u: np.ndarray
    qddot: np.ndarray
    forces: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    condition: float
    theta: float
    tracking_residual: float = 0.0
    active: str = ""


def force_target_of(table):
    """``s -> (4,)``: linear interpolation of a measured-force table of a time-parametrized phase, or None.

    Parameters
    ----------
    table : array_like, shape (N, 5), or None
        Columns ``s`` (the phase's normalized time, increasing over [0, 1]) and ``F_x_st, F_n_st, F_x_sw,
        F_n_sw`` (N, on the feet, sagittal frame, the phase's labels): validate's ``/model/constraints/<phase>/
        grf_measured``.

    Returns
    -------
    callable or None
        The ``force_target`` of :class:`PhaseController` (clamped to the table's ends outside [0, 1]).
    """
    if table is None:
        return None
    tab = np.asarray(table, dtype=float)
    if tab.ndim != 2 or tab.shape[1] != 5 or tab.shape[0] < 2 or np.any(np.diff(tab[:, 0]) <= 0):
        raise ParameterError(f"force_target_of: expected an (N >= 2, 5) table with increasing s, got {tab.shape}")
    s_grid, F = tab[:, 0].copy(), tab[:, 1:5].copy()

    def target(s: float) -> np.ndarray:
        return np.array([np.interp(s, s_grid, F[:, j]) for j in range(4)])

    target.table = (s_grid, np.ascontiguousarray(F))  # for the compiled law (PhaseController(compiled=True))
    return target


def torque_direction(U) -> np.ndarray:
    """``r_u``: the right singular vector of stacked single-stance torques with the smallest singular value.

    The direction in torque space the single-stance torque profiles use least (model.md §3
    proposal for the paper's "determined by the SS torque profiles").

    Parameters
    ----------
    U : array_like, shape (N, 6)
        Joint torques (N*m) of single-stance samples, ``N >= 6``.

    Returns
    -------
    numpy.ndarray, shape (6,)
        Unit vector (sign fixed so that its largest entry is positive).
    """
    U = np.asarray(U, dtype=float)
    U = U[np.all(np.isfinite(U), axis=1)]
    if U.ndim != 2 or U.shape[1] != 6 or U.shape[0] < 6:
        raise ParameterError(f"torque_direction: need at least 6 finite torque samples (N x 6), got {U.shape}")
    _, _, vt = np.linalg.svd(U, full_matrices=False)
    r = vt[-1]
    return r * np.sign(r[np.argmax(np.abs(r))])


def torque_constraint_condition(M5, r_u) -> float:
    """``|r_u^T n|`` with ``n`` the unit null vector of the 5x6 map ``J_y A_u``.

    The paper's equivalence of ``r_u^T u = 0`` with minimizing ``(r_u^T u)^2`` holds iff this
    is nonzero (model.md §3).
    """
    _, _, vt = np.linalg.svd(np.asarray(M5, dtype=float))
    return float(abs(np.asarray(r_u, dtype=float) @ vt[-1]))


def contact_constraints(f0, F_u, states, *, mu_s: float):
    """Linear inequalities ``G u <= h`` that keep the contact forces ``F = f0 + F_u u`` physical.

    A sticking foot gets the two sides of its friction cone, ``F_x - mu_s F_n <= 0`` and
    ``-F_x - mu_s F_n <= 0`` (together they imply ``F_n >= 0``); a sliding foot, whose tangential
    force is already ``-mu s F_n`` (Coulomb), gets ``-F_n <= 0``; a free foot nothing.

    Parameters
    ----------
    f0 : numpy.ndarray, shape (4,)
        Contact forces at ``u = 0`` (N), ``[F_x_st, F_n_st, F_x_sw, F_n_sw]``.
    F_u : numpy.ndarray, shape (4, 6)
        Their dependence on the torques (N per N*m).
    states : tuple of str
        ``(stance, swing)`` foot states, each ``"stick"``, ``"slide"`` or ``"free"``.
    mu_s : float
        Static friction coefficient (> 0).

    Returns
    -------
    G : numpy.ndarray, shape (m, 6)
    h : numpy.ndarray, shape (m,)
    labels : list of str
        What each row keeps (``"stance cone +"``, ``"swing F_n"`` ...).
    """
    plan = _cone_plan(tuple(states))
    if plan is not None:  # sticking and free feet only: the same rows in one vectorised expression, bit for bit
        ix, iy, sgn, labels = plan
        if not labels:
            return np.zeros((0, 6)), np.zeros(0), []
        return (sgn[:, None] * F_u[ix] - mu_s * F_u[iy], -(sgn * f0[ix] - mu_s * f0[iy]), list(labels))
    G, h, labels = [], [], []
    for i, (state, name) in enumerate(zip(states, ("stance", "swing"))):
        ix, iy = 2 * i, 2 * i + 1
        if state == "stick":
            for sgn, tag in ((1.0, "+"), (-1.0, "-")):
                G.append(sgn * F_u[ix] - mu_s * F_u[iy])
                h.append(-(sgn * f0[ix] - mu_s * f0[iy]))
                labels.append(f"{name} cone {tag}")
        elif state == "slide":
            G.append(-F_u[iy])
            h.append(f0[iy])
            labels.append(f"{name} F_n")
    if not G:
        return np.zeros((0, 6)), np.zeros(0), labels
    return np.array(G), np.array(h), labels


_CONE_PLANS: dict = {}


def _cone_plan(states: tuple):
    """Rows of :func:`contact_constraints` for feet that stick or are free: ``(ix, iy, sgn, labels)``, or None
    where a foot slides (the loop builds those rows)."""
    if states not in _CONE_PLANS:
        if any(x not in ("stick", "free") for x in states):
            _CONE_PLANS[states] = None
        else:
            ix, iy, sgn, labels = [], [], [], []
            for i, (state, name) in enumerate(zip(states, ("stance", "swing"))):
                if state == "stick":
                    for sg, tag in ((1.0, "+"), (-1.0, "-")):
                        ix.append(2 * i), iy.append(2 * i + 1), sgn.append(sg), labels.append(f"{name} cone {tag}")
            _CONE_PLANS[states] = (np.array(ix, dtype=int), np.array(iy, dtype=int), np.array(sgn), tuple(labels))
    return _CONE_PLANS[states]


def _well_conditioned(S) -> bool:
    """True when the small square ``S`` (1 x 1 or 2 x 2) surely has a 2-norm condition number below 1e10, decided
    without an SVD; False means "not decided" (the caller computes ``np.linalg.cond``).

    1 x 1: a finite non-zero ``S`` has condition exactly 1. 2 x 2: ``cond = s1 / s2 = s1^2 / |det S| <=
    |S|_F^2 / |det S|``; where that bound is below 1e10 the rounding of ``det`` (relative error at most a few
    ``eps |S|_F^2 / |det S|``, below 1e-5 there) cannot move the condition past the solver's 1e12, so the test
    ``cond > 1e12`` has the answer it has with the SVD: the active-set iterations are unchanged, bit for bit.
    """
    n = S.shape[0]
    if n == 1:
        v = float(S[0, 0])
        return math.isfinite(v) and v != 0.0
    if n == 2:
        a, b, c, d = float(S[0, 0]), float(S[0, 1]), float(S[1, 0]), float(S[1, 1])
        det = a * d - b * c
        fro2 = a * a + b * b + c * c + d * d
        return math.isfinite(fro2) and math.isfinite(det) and det != 0.0 and fro2 < 1e10 * abs(det)
    return False


def solve_qp(H, g, G, h, *, tol: float = 1e-9, max_iter: int = 30):
    """``min 1/2 u^T H u + g^T u`` subject to ``G u <= h`` (H positive definite; a few variables).

    Dual active-set iterations from the unconstrained minimum (Goldfarb-Idnani order: add the
    most violated constraint, drop constraints with negative multipliers); when they do not
    settle, every active set of up to ``min(4, n)`` constraints is tried and the KKT point kept.

    Parameters
    ----------
    H : numpy.ndarray, shape (n, n)
        Positive-definite Hessian.
    g : numpy.ndarray, shape (n,)
    G : numpy.ndarray, shape (m, n)
    h : numpy.ndarray, shape (m,)
    tol : float, default 1e-9
        Feasibility tolerance relative to ``max(1, |h|_inf, |G u|_inf)``.
    max_iter : int, default 30

    Returns
    -------
    u : numpy.ndarray, shape (n,)
        The minimizer, or NaN when the constraints admit no point.
    active : list of int
        Indices of the active constraints.
    """
    import itertools

    H = np.asarray(H, dtype=float)
    g = np.asarray(g, dtype=float)
    Hi_g = np.linalg.solve(H, g)
    u = -Hi_g
    m = G.shape[0]
    if m == 0:
        return u, []
    Hi_Gt = np.linalg.solve(H, G.T)
    scale = max(1.0, float(np.max(np.abs(h))), float(np.max(np.abs(G @ u))))
    eps = tol * scale

    def kkt(act):
        if not act:
            return -Hi_g, np.zeros(0)
        S = G[act] @ Hi_Gt[:, act]
        rhs = -(h[act] + G[act] @ Hi_g)
        try:
            if not _well_conditioned(S) and np.linalg.cond(S) > 1e12:
                return None, None
            lam = np.linalg.solve(S, rhs)
        except np.linalg.LinAlgError:
            return None, None
        return -(Hi_g + Hi_Gt[:, act] @ lam), lam

    active: list = []
    for _ in range(max_iter):
        viol = G @ u - h
        if active:
            viol[active] = -np.inf
        j = int(np.argmax(viol))
        if viol[j] <= eps:
            return u, active
        trial = active + [j]
        while True:
            uu, lam = kkt(trial)
            if uu is None:
                break
            if lam.size == 0 or lam.min() >= -eps:
                break
            trial.pop(int(np.argmin(lam)))
        if uu is None:
            break
        active, u = trial, uu
    # fallback: enumerate active sets (strictly convex: the KKT point is unique)
    best = None
    for size in range(0, min(4, G.shape[1], m) + 1):
        for act in itertools.combinations(range(m), size):
            uu, lam = kkt(list(act))
            if uu is None or (lam.size and lam.min() < -eps) or np.max(G @ uu - h) > eps:
                continue
            val = 0.5 * uu @ H @ uu + g @ uu
            if best is None or val < best[0]:
                best = (val, uu, list(act))
        if best is not None:
            return best[1], best[2]
    return np.full(H.shape[0], np.nan), []


class PhaseController:
    """Output-tracking controller of one phase.

    Parameters
    ----------
    constraint : VirtualConstraint
        Outputs and desired trajectory.
    p : BipedParams
        Model parameters.
    mode : str or tuple
        Contact mode of the phase.
    gains : Gains
        PD gains.
    mu : float, default 0.0
        Kinetic friction coefficient of sliding feet.
    slip_sign_st, slip_sign_sw : float, default 0.0
        Slip directions of sliding feet.
    r_u : array_like, shape (6,), optional
        Torque-constraint direction; required when the constraint has fewer than 6 outputs.
    time_offset : float, default 0.0
        Added to the simulation time to get the constraint's time (time phases), s.
    torque_weights : array_like, shape (6,), optional
        With fewer than 6 outputs, solve the weighted minimum-norm problem
        ``min sum_j w_j u_j^2`` subject to the output equations instead of ``r_u^T u = 0``
        (model.md §3 fallback). It is the same as the constraint ``r^T u = 0`` with the
        state-dependent ``r = W n_w``, ``n_w`` the ``W``-weighted null vector of ``J_y A_u``,
        which is always well posed; ``r_u`` is then not needed. With ``law="qp"``: the torque
        regularization ``damping^2 sum_j w_j u_j^2`` (default: all 1/(100 N*m)^2).
    law : {"exact", "qp"}, default "exact"
        ``"exact"``: the decoupling laws above (exact output tracking; at most 6 outputs).
        ``"qp"``: the contact-consistent least-squares law of the module docstring (any number
        of outputs; ``F_n >= 0`` and the friction cone of sticking feet held by construction).
    output_weights : array_like, shape (k,), optional
        ``W_y`` of ``law="qp"`` (default all 1).
    damping : float, default 1.0
        Torque regularization of ``law="qp"``, rad/s^2 of output acceleration per unit of
        ``sqrt(w_j) u_j`` (small: the outputs win wherever the closed chain allows them).
    mu_s : float, default 0.8
        Static friction coefficient of the friction cone in ``law="qp"``.
    unload_swing : bool, default False
        ``law="qp"``, time-parametrized double stance: also ``F_n,sw <= m g (1 - s)``. The swing
        label is the trailing foot (relabelled at the strike); its recorded lift-off at ``s = 1``
        is where its load must have vanished (complementarity at the lift-off event), so the
        load leaves it by the recorded toe-off instead of jumping onto the stance foot there.
        Not applied when ``force_target`` pins the forces (the measured load decides).
    force_target : callable, optional
        ``law="qp"``, time-parametrized phase: ``force_target(s) -> (4,)``, the measured contact forces
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]`` (N, on the feet, sagittal frame, the phase's labels) at the
        phase's normalized time ``s`` in [0, 1]; NaN entries are not pinned. The objective gains
        ``force_weight^2 |(F(u) - F_meas(s)) / (m g)|^2``: with both feet down the motion leaves one
        internal force (the squeeze between the feet) free, and this term fixes it from the data
        instead of from the torque weights; the other three force components trade against the output
        accelerations (least squares with the dynamics), so the angular momentum the double stance
        transfers follows the measured forces (docs/validate.md, "Pinned double stance").
    force_weight : float, default 100.0
        rad/s^2 of output acceleration per body weight of force error (``law="qp"`` with
        ``force_target``).
    compiled : bool, default False
        ``law="qp"``: evaluate with the compiled kernel (:mod:`slippipe.control._qp_kernel`; the same
        numbers up to rounding, several times faster). Used for a ``force_target`` only when it comes
        from :func:`force_target_of`; a non-finite state takes the numpy path.
    """

    def __init__(self, constraint: VirtualConstraint, p: BipedParams, *, mode, gains: Gains = Gains(),
                 mu: float = 0.0, slip_sign_st: float = 0.0, slip_sign_sw: float = 0.0, r_u=None,
                 time_offset: float = 0.0, torque_weights=None, law: str = "exact", output_weights=None,
                 damping: float = 1.0, mu_s: float = 0.8, unload_swing: bool = False, force_target=None,
                 force_weight: float = 100.0, compiled: bool = False):
        self.constraint = constraint
        self.p = p
        self.mode = mode
        self.gains = gains
        self.mu = float(mu)
        self.slip_sign_st = float(slip_sign_st)
        self.slip_sign_sw = float(slip_sign_sw)
        self.time_offset = float(time_offset)
        k = constraint.H0.shape[0]
        if law not in LAWS:
            raise ParameterError(f"PhaseController: law must be one of {LAWS}, got {law!r}")
        self.law = law
        self.damping = float(damping)
        self.mu_s = float(mu_s)
        self.unload_swing = bool(unload_swing) and constraint.parametrization == "time"
        self.force_target = force_target if constraint.parametrization == "time" else None
        self.force_weight = float(force_weight)
        if self.force_target is not None and not (math.isfinite(self.force_weight) and self.force_weight > 0):
            raise ParameterError(f"PhaseController: force_weight must be > 0, got {force_weight!r}")
        if law == "qp":
            if not (math.isfinite(self.damping) and self.damping > 0):
                raise ParameterError(f"PhaseController: damping must be > 0, got {damping!r}")
            if not (math.isfinite(self.mu_s) and self.mu_s > 0):
                raise ParameterError(f"PhaseController: mu_s must be > 0, got {mu_s!r}")
            wy = np.ones(k) if output_weights is None else np.asarray(output_weights, dtype=float).reshape(-1)
            if wy.shape != (k,) or not np.all(np.isfinite(wy)) or np.any(wy < 0):
                raise ParameterError(f"PhaseController: output_weights must be {k} numbers >= 0, got {wy}")
            self.output_weights = wy
            wu = np.full(6, 1e-4) if torque_weights is None else np.asarray(torque_weights, dtype=float).reshape(-1)
            if wu.shape != (6,) or not np.all(np.isfinite(wu)) or np.any(wu <= 0):
                raise ParameterError(f"PhaseController: torque_weights must be 6 positive numbers, got {wu}")
            self.torque_weights = wu
            self.r_u = np.zeros((0, 6))
            self._J9 = np.zeros((k, 9))
            self._states = _resolve(mode)
            self._matrices = mode_matrices(mode, mu=self.mu, slip_sign_st=self.slip_sign_st,
                                           slip_sign_sw=self.slip_sign_sw)
            self._kernel_args = self._compiled_args() if compiled else None
            return
        if k > 6:
            raise ParameterError(f"PhaseController: {k} outputs exceed the 6 actuators (use law='qp')")
        self.torque_weights = None
        if torque_weights is not None and k < 6:
            w = np.asarray(torque_weights, dtype=float).reshape(-1)
            if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise ParameterError(f"PhaseController: torque_weights must be 6 positive numbers, got {w}")
            self.torque_weights = w
            self.r_u = np.zeros((0, 6))
        elif k < 6:
            if r_u is None:
                raise ParameterError(
                    f"PhaseController {constraint.phase!r}: {k} outputs need {6 - k} torque constraint(s) r_u")
            r = np.atleast_2d(np.asarray(r_u, dtype=float))
            if r.shape != (6 - k, 6):
                raise ParameterError(f"PhaseController: r_u must be ({6 - k}, 6), got {r.shape}")
            self.r_u = r
        else:
            self.r_u = np.zeros((0, 6))
        self._J9 = np.zeros((k, 9))
        self._matrices = mode_matrices(mode, mu=self.mu, slip_sign_st=self.slip_sign_st,
                                       slip_sign_sw=self.slip_sign_sw)

    def _compiled_args(self):
        """The constant arguments of the compiled ``law="qp"`` kernel, or None where it does not apply."""
        from slippipe.control import _qp_kernel

        if self.force_target is not None and getattr(self.force_target, "table", None) is None:
            return None
        vc = self.constraint
        c0, c1, c2 = vc._power
        s_tab, F_tab = (np.zeros(0), np.zeros((0, 4))) if self.force_target is None else self.force_target.table
        rows, Cf = self._matrices
        states = np.array([_qp_kernel.STATE_CODES[x] for x in self._states], dtype=np.int64)
        _, _, labels = contact_constraints(np.zeros(4), np.zeros((4, 6)), self._states, mu_s=self.mu_s)
        self._labels = labels + ["swing unloading"]
        return (np.ascontiguousarray(rows, dtype=np.int64), np.ascontiguousarray(Cf, dtype=float),
                vc.parametrization == "time", np.ascontiguousarray(vc.c), np.ascontiguousarray(vc.H0),
                np.ascontiguousarray(c0), np.ascontiguousarray(c1), np.ascontiguousarray(c2), vc.theta_plus,
                vc.dtheta, self.gains.kp, self.gains.kd, np.ascontiguousarray(self.output_weights),
                np.ascontiguousarray(self.torque_weights), self.damping, states, self.mu_s,
                self.p.total_mass * self.p.gravity, self.unload_swing, np.ascontiguousarray(s_tab, dtype=float),
                np.ascontiguousarray(F_tab, dtype=float), self.force_weight)

    def _evaluate_compiled(self, t: float, q, qdot, condition: bool) -> ControlResult:
        """``law="qp"`` with the compiled kernel (same numbers as :meth:`_evaluate_qp` up to rounding)."""
        from slippipe.control._qp_kernel import qp_law

        a = self._kernel_args
        theta = self.constraint.theta(q[:7], t + self.time_offset)
        return self.result_of_kernel(theta, qp_law(q, qdot, self.p.array, a[0], a[1], theta, *a[2:], condition))

    def result_of_kernel(self, theta: float, out) -> ControlResult:
        """The :class:`ControlResult` of the compiled kernel's outputs ``out`` (:func:`~slippipe.control._qp_kernel.qp_law`)
        at the phase variable ``theta``."""
        u, qddot, forces, y, ydot, cond, resid, act, na, _ = out
        if not np.all(np.isfinite(u)):
            return ControlResult(u=u, qddot=np.full(9, np.nan), forces=np.full(4, np.nan), y=y, ydot=ydot,
                                 condition=float("inf"), theta=theta, tracking_residual=float("nan"),
                                 active="infeasible: no torques keep the contact forces in the friction cone")
        return ControlResult(u=u, qddot=qddot, forces=forces, y=y, ydot=ydot, condition=float(cond), theta=theta,
                             tracking_residual=float(resid), active=", ".join(self._labels[i] for i in act[:na]))

    def evaluate(self, t: float, q, qdot, *, condition: bool = True) -> ControlResult:
        """Torques at time ``t`` (s) and state ``(q, qdot)`` (9 each).

        ``condition=False`` skips the condition number (NaN; an SVD costs more than the rest).
        """
        q = np.ascontiguousarray(q, dtype=float)
        qdot = np.ascontiguousarray(qdot, dtype=float)
        if getattr(self, "_kernel_args", None) is not None and np.isfinite(q).all() and np.isfinite(qdot).all():
            return self._evaluate_compiled(t, q, qdot, condition)
        vc = self.constraint
        tc = t + self.time_offset
        aff = affine_dynamics(q, qdot, self.p, mode=self.mode, _matrices=self._matrices)
        theta = vc.theta(q[:7], tc)
        h, dh, ddh = vc.h_all(theta)
        if vc.parametrization == "theta":
            J = vc.H0 - np.outer(dh, vc.c)
            y = vc.H0 @ q[:7] - h
            ydot = J @ qdot[:7]
            b = -ddh * float(vc.c @ qdot[:7]) ** 2
        else:
            J = vc.H0
            y = vc.H0 @ q[:7] - h
            ydot = J @ qdot[:7] - dh
            b = -ddh
        J9 = self._J9
        J9[:, :7] = J
        v = -self.gains.kp * y - self.gains.kd * ydot
        M = J9 @ aff.A_u
        rhs = v - J9 @ aff.a0 - b
        if self.law == "qp":
            return self._evaluate_qp(aff, M, rhs, y, ydot, theta, condition)
        if self.torque_weights is not None:
            Winv = 1.0 / self.torque_weights
            AW = M * Winv  # A W^-1
            N = AW @ M.T
            # condition of the weighted decoupling matrix A W^-1/2 (N is its Gram matrix)
            cond = float(np.sqrt(np.linalg.cond(N))) if condition else float("nan")
            try:
                u = Winv * (M.T @ np.linalg.solve(N, rhs))
            except np.linalg.LinAlgError:
                u = np.full(6, np.nan)
                cond = float("inf")
        else:
            if self.r_u.shape[0]:
                M = np.vstack([M, self.r_u])
                rhs = np.concatenate([rhs, np.zeros(self.r_u.shape[0])])
            cond = float(np.linalg.cond(M)) if condition else float("nan")
            try:
                u = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                u = np.full(6, np.nan)
                cond = float("inf")
        return ControlResult(u=u, qddot=aff.a0 + aff.A_u @ u, forces=aff.f0 + aff.F_u @ u, y=y, ydot=ydot,
                             condition=cond, theta=theta)

    def _evaluate_qp(self, aff: AffineDynamics, M, rhs, y, ydot, theta, condition) -> ControlResult:
        """The contact-consistent least-squares law (``law="qp"``)."""
        wy = self.output_weights
        Mw = M * wy[:, None]
        reg = getattr(self, "_regularization", None)
        if reg is None:  # damping^2 W, the same array at every evaluation
            reg = self._regularization = self.damping**2 * np.diag(self.torque_weights)
        H = M.T @ Mw + reg
        g = -(Mw.T @ rhs)
        G, h, labels = contact_constraints(aff.f0, aff.F_u, self._states, mu_s=self.mu_s)
        s = min(max((theta - self.constraint.theta_plus) / self.constraint.dtheta, 0.0), 1.0)
        weight = self.p.total_mass * self.p.gravity
        pinned = False
        if self.force_target is not None:
            target = np.asarray(self.force_target(s), dtype=float)
            m = np.isfinite(target)
            if m.any():
                pinned = True
                Fw = aff.F_u[m] * (self.force_weight / weight)
                H = H + Fw.T @ Fw
                g = g + Fw.T @ ((aff.f0[m] - target[m]) * (self.force_weight / weight))
        if self.unload_swing and not pinned and self._states[1] != "free":
            cap = weight * (1.0 - s)
            G = np.vstack([G, aff.F_u[3]])
            h = np.append(h, cap - aff.f0[3])
            labels = labels + ["swing unloading"]
        u, act = solve_qp(H, g, G, h)
        cond = float(np.sqrt(np.linalg.cond(H))) if condition else float("nan")
        if not np.all(np.isfinite(u)):
            return ControlResult(u=u, qddot=np.full(9, np.nan), forces=np.full(4, np.nan), y=y, ydot=ydot,
                                 condition=float("inf"), theta=theta, tracking_residual=float("nan"),
                                 active="infeasible: no torques keep the contact forces in the friction cone")
        res = M @ u - rhs
        return ControlResult(u=u, qddot=aff.a0 + aff.A_u @ u, forces=aff.f0 + aff.F_u @ u, y=y, ydot=ydot,
                             condition=cond, theta=theta,
                             tracking_residual=float(np.sqrt(np.mean(res**2))) if res.size else 0.0,
                             active=", ".join(labels[i] for i in act))


def _resolve(mode):
    from slippipe.model import resolve_mode

    return resolve_mode(mode)
