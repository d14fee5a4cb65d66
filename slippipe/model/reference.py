"""Plain-numpy reference implementation of the biped dynamics (no numba).

This is the "Jacobian form" of ``docs/model.md`` §2.1 written point by point,
kept as a readable baseline for tests and for ``benchmarks/bench_model.py``:

- ``D = sum_i m_i J_i^T J_i + A_e^T diag(I) A_e``
- ``C = sum_i m_i J_i^T Jdot_i``
- ``G = g sum_i m_i J_{i,y}^T``

with ``J_P = J_O + sum_j Rot(beta_j) S w_Pj a_j^T`` and
``Jdot_P = -sum_j Rot(beta_j) w_Pj betadot_j a_j^T``. It shares no code with
the compiled kernels (:mod:`._kernels`) except the parameter field names.
"""

from __future__ import annotations

import numpy as np

from .params import BipedParams

__all__ = [
    "dynamics_terms_reference",
    "single_stance_rhs_reference",
    "heel_strike_reference",
    "swing_contact_jacobian_reference",
]

_S = np.array([[0.0, -1.0], [1.0, 0.0]])
_A = np.zeros((7, 9))
_A[0, 0] = 1  # SS = q1
_A[1, [0, 1]] = 1  # ST = q1 + q2
_A[2, [0, 1]] = 1
_A[2, 2] = -1  # HAT = q1 + q2 - q3
_A[3] = _A[2]
_A[3, 3] = 1  # WT = HAT + q4
_A[4] = _A[3]
_A[4, 4] = -1  # WS = WT - q5
_A[5] = _A[4]
_A[5, 5] = 1  # WF = WS + q6
_A[6, [0, 6]] = 1  # SF = q1 + q7


def _rot(b: float) -> np.ndarray:
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, -s], [s, c]])


def _points(p: BipedParams):
    """Per body: (mass, inertia, angle index, {angle index: w vector})."""
    up = lambda d: np.array([0.0, d])  # noqa: E731  (e(b) = Rot(b) [0, 1])
    c = np.array([p.foot_centre_x, p.foot_centre_y])
    f = np.array([p.foot_com_x, p.foot_com_y])
    ankle = {6: -c}  # A_s = O - Rot(SF) c
    knee = {**ankle, 0: up(p.shank_length)}  # K_s = A_s + l_s e(SS)
    hip = {**knee, 1: up(p.thigh_length)}  # H = K_s + l_t e(ST)
    knee_w = {**hip, 3: up(-p.thigh_length)}  # K_w = H - l_t e(WT)
    ankle_w = {**knee_w, 4: up(-p.shank_length)}  # A_w = K_w - l_s e(WS)
    bodies = [
        (p.shank_mass, p.shank_inertia, 0, {**knee, 0: up(p.shank_length - p.shank_com)}),
        (p.thigh_mass, p.thigh_inertia, 1, {**hip, 1: up(p.thigh_length - p.thigh_com)}),
        (p.hat_mass, p.hat_inertia, 2, {**hip, 2: up(p.hat_com)}),
        (p.thigh_mass, p.thigh_inertia, 3, {**hip, 3: up(-p.thigh_com)}),
        (p.shank_mass, p.shank_inertia, 4, {**knee_w, 4: up(-p.shank_com)}),
        (p.foot_mass, p.foot_inertia, 5, {**ankle_w, 5: f}),
        (p.foot_mass, p.foot_inertia, 6, {6: f - c}),
    ]
    swing_centre = {**ankle_w, 5: c}  # O_w = A_w + Rot(WF) c
    return bodies, swing_centre


def _jacobians(w: dict, beta: np.ndarray, betadot: np.ndarray, R: float):
    J = np.zeros((2, 9))
    J[0, 7] = 1.0
    J[1, 8] = 1.0
    J[0] -= R * _A[6]  # J_O = [e_xs - R a_SF; e_ys]
    Jdot = np.zeros((2, 9))
    for j, wv in w.items():
        Rw = _rot(beta[j]) @ wv
        J += np.outer(_S @ Rw, _A[j])
        Jdot -= np.outer(Rw * betadot[j], _A[j])
    return J, Jdot


def dynamics_terms_reference(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """D (9, 9), C (9, 9), G (9,) by the plain-numpy Jacobian form (model.md §2.1).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates ``[q1..q7, x_s, y_s]`` (rad, m) and their rates.
    p : BipedParams
        Model parameters.

    Returns
    -------
    D : ndarray, shape (9, 9)
    C : ndarray, shape (9, 9)
    G : ndarray, shape (9,)
    """
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    beta = _A @ q
    betadot = _A @ qdot
    bodies, _ = _points(p)
    D = np.zeros((9, 9))
    C = np.zeros((9, 9))
    G = np.zeros(9)
    for m, inertia, k, w in bodies:
        J, Jdot = _jacobians(w, beta, betadot, p.foot_radius)
        D += m * J.T @ J + inertia * np.outer(_A[k], _A[k])
        C += m * J.T @ Jdot
        G += p.gravity * m * J[1]
    return D, C, G


def swing_contact_jacobian_reference(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """Swing contact Jacobian by the reference formulas (model.md §1.3).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    E_sw : ndarray, shape (2, 9)
    edot_qdot : ndarray, shape (2,)
        ``Edot_sw qdot`` in m/s^2.
    """
    beta = _A @ np.asarray(q, dtype=float)
    betadot = _A @ np.asarray(qdot, dtype=float)
    _, centre = _points(p)
    J, Jdot = _jacobians(centre, beta, betadot, p.foot_radius)
    J[0] += p.foot_radius * _A[5]  # E_sw = J_Ow + R [a_WF; 0]
    return J, Jdot @ qdot


def single_stance_rhs_reference(x: np.ndarray, u: np.ndarray, p: BipedParams) -> np.ndarray:
    """S1 right-hand side with numpy only (paper Eq. 1).

    Parameters
    ----------
    x : ndarray, shape (14,)
        ``[q_a, qdot_a]`` in rad and rad/s.
    u : ndarray, shape (6,)
        Joint torques in N*m.
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (14,)
        ``[qdot_a, qddot_a]``.
    """
    q = np.concatenate([x[:7], [0.0, 0.0]])
    qd = np.concatenate([x[7:], [0.0, 0.0]])
    D, C, G = dynamics_terms_reference(q, qd, p)
    rhs = -(C @ qd)[:7] - G[:7]
    rhs[1:] += u
    qdd = np.linalg.solve(D[:7, :7], rhs)
    return np.concatenate([x[7:], qdd])


def heel_strike_reference(q: np.ndarray, qdot_minus: np.ndarray, p: BipedParams):
    """Non-slip heel strike, 2 constrained rows, no impulsive torque (paper Eq. 6).

    Parameters
    ----------
    q, qdot_minus : ndarray, shape (9,)
        Pre-impact coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    qdot_plus : ndarray, shape (9,)
        Post-impact rates before relabeling.
    impulse : ndarray, shape (2,)
        ``(dF_x, dF_n)`` on the touching-down foot, N*s.
    """
    D, _, _ = dynamics_terms_reference(q, qdot_minus, p)
    E, _ = swing_contact_jacobian_reference(q, qdot_minus, p)
    K = np.block([[D, -E.T], [E, np.zeros((2, 2))]])
    sol = np.linalg.solve(K, np.concatenate([D @ qdot_minus, np.zeros(2)]))
    return sol[:9], sol[9:]
