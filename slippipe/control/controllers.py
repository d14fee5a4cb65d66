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
# The compiled kernels behind slippipe.model.dynamics_vectors / contact_jacobians, called directly:
# the public wrappers re-validate their arguments on every call, which costs more than the
# physics inside a closed-loop right-hand side (about 10x here).
from slippipe.model import _kernels as _k

__all__ = ["Gains", "AffineDynamics", "affine_dynamics", "ControlResult", "PhaseController",
           "torque_direction", "torque_constraint_condition"]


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
    D, hq, G = _k.dhg(q, qdot, pa)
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
        2-norm condition number of the square decoupling matrix.
    theta : float
        Phase variable.
    """

    u: np.ndarray
    qddot: np.ndarray
    forces: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    condition: float
    theta: float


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
        which is always well posed; ``r_u`` is then not needed.
    """

    def __init__(self, constraint: VirtualConstraint, p: BipedParams, *, mode, gains: Gains = Gains(),
                 mu: float = 0.0, slip_sign_st: float = 0.0, slip_sign_sw: float = 0.0, r_u=None,
                 time_offset: float = 0.0, torque_weights=None):
        self.constraint = constraint
        self.p = p
        self.mode = mode
        self.gains = gains
        self.mu = float(mu)
        self.slip_sign_st = float(slip_sign_st)
        self.slip_sign_sw = float(slip_sign_sw)
        self.time_offset = float(time_offset)
        k = constraint.H0.shape[0]
        if k > 6:
            raise ParameterError(f"PhaseController: {k} outputs exceed the 6 actuators")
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

    def evaluate(self, t: float, q, qdot, *, condition: bool = True) -> ControlResult:
        """Torques at time ``t`` (s) and state ``(q, qdot)`` (9 each).

        ``condition=False`` skips the condition number (NaN; an SVD costs more than the rest).
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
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
