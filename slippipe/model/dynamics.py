"""Dynamics of the 9-DOF extended biped: D, C, G, B (paper Eq. 1, 3, 10; model.md §2.1-2.2).

Equation of motion of the extended model ``q_e = [q1..q7, x_s, y_s]``:

    D(q) qddot + C(q, qdot) qdot + G(q) = B u + E_all^T F        (paper Eq. 3, 10)

with ``D`` the 9x9 mass matrix (kg*m^2, kg*m, kg blocks), ``C`` the
Jacobian-form Coriolis matrix (``Ddot - 2C`` skew), ``G`` the gravity vector,
``B = [0_{1x6}; I_6; 0_{2x6}]`` (each torque ``u_k`` is conjugate to
``q_{k+2}`` in 0-based code, model.md's ``q_{k+1}``) and the contact forces
``F`` on the feet (:mod:`.contact`). ``D, C, G`` do not depend on ``x_s, y_s``;
rows/columns 7, 8 (model.md's 8, 9) have ``D_77 = D_88 = M``, ``D_78 = 0``,
``G_7 = 0``, ``G_8 = M g``.

The evaluation is compiled with numba (``cache=True``); the first call in a
fresh environment compiles for a few seconds. The plain-numpy reference of
the same quantities is :mod:`slippipe.model.reference`.
"""

from __future__ import annotations

import numpy as np

from . import _kernels as _k
from ._checks import params as _params, vector
from .params import BipedParams

__all__ = [
    "INPUT_MATRIX",
    "mass_matrix",
    "dynamics_terms",
    "dynamics_vectors",
    "single_stance_terms",
    "single_stance_rhs",
    "single_stance_grf",
    "kinetic_energy_gradient",
    "energy",
    "center_of_mass",
    "com_acceleration",
    "angular_momentum",
]

#: ``B_e`` (9, 6): joint torques u (q2..q7 in model.md numbering) -> generalized forces.
INPUT_MATRIX = np.zeros((9, 6))
INPUT_MATRIX[1:7, :] = np.eye(6)
INPUT_MATRIX.flags.writeable = False


def mass_matrix(q: np.ndarray, p: BipedParams) -> np.ndarray:
    """Mass matrix ``D(q)`` of the extended model (model.md §2.1).

    Parameters
    ----------
    q : ndarray, shape (9,)
        ``[q1..q7, x_s, y_s]`` in rad and m.
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (9, 9)
        Symmetric positive definite; SI units of the coordinate pairs.
    """
    D, _, _ = _k.dhg(vector(q, 9, "q"), np.zeros(9), _params(p))
    return D


def dynamics_terms(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """``D``, ``C`` and ``G`` of the extended model (paper Eq. 3, 10; model.md §2.1).

    Parameters
    ----------
    q : ndarray, shape (9,)
        ``[q1..q7, x_s, y_s]`` in rad and m.
    qdot : ndarray, shape (9,)
        Rates in rad/s and m/s.
    p : BipedParams
        Model parameters.

    Returns
    -------
    D : ndarray, shape (9, 9)
        Mass matrix.
    C : ndarray, shape (9, 9)
        Jacobian-form Coriolis matrix ``sum_i m_i J_i^T Jdot_i`` (``Ddot - 2C``
        is skew; ``C qdot`` equals the Christoffel form).
    G : ndarray, shape (9,)
        Gravity vector ``dV/dq`` in N*m (angles) and N (``x_s``, ``y_s``).
    """
    return _k.dcg(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p))


def dynamics_vectors(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """``D``, ``C qdot`` and ``G`` without forming ``C`` (faster).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    D : ndarray, shape (9, 9)
    c_qdot : ndarray, shape (9,)
        Coriolis and centrifugal generalized forces ``C qdot``.
    G : ndarray, shape (9,)
    """
    return _k.dhg(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p))


def single_stance_terms(q_a: np.ndarray, qdot_a: np.ndarray, p: BipedParams):
    """Non-slip single-stance ``D_s, C_s, G_s`` (paper Eq. 1; model.md §2.2 S1).

    The 7-DOF slice of the extended model at ``qdot_s = 0``:
    ``D_s = D[:7, :7]``, ``C_s = C[:7, :7]``, ``G_s = G[:7]``; ``B_s = INPUT_MATRIX[:7]``.

    Parameters
    ----------
    q_a, qdot_a : ndarray, shape (7,)
        Joint coordinates q1..q7 (rad) and rates (rad/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    D_s : ndarray, shape (7, 7)
    C_s : ndarray, shape (7, 7)
    G_s : ndarray, shape (7,)
    """
    q = np.zeros(9)
    qd = np.zeros(9)
    q[:7] = vector(q_a, 7, "q_a")
    qd[:7] = vector(qdot_a, 7, "qdot_a")
    D, C, G = _k.dcg(q, qd, _params(p))
    return D[:7, :7].copy(), C[:7, :7].copy(), G[:7].copy()


def single_stance_rhs(x: np.ndarray, u: np.ndarray, p: BipedParams) -> np.ndarray:
    """Right-hand side of the non-slip single-stance dynamics S1 (paper Eq. 1, 15).

    ``xdot = [qdot_a; D_s^{-1} (B_s u - C_s qdot_a - G_s)]``.

    Parameters
    ----------
    x : ndarray, shape (14,)
        State ``[q_a, qdot_a]`` (rad, rad/s).
    u : ndarray, shape (6,)
        Joint torques in N*m, conjugate to q2..q7 (stance knee, stance hip,
        swing hip, swing knee, swing ankle, stance ankle).
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (14,)
        ``[qdot_a, qddot_a]`` (rad/s, rad/s^2).
    """
    return _k.single_stance_rhs(vector(x, 14, "x"), vector(u, 6, "u"), _params(p))


def single_stance_grf(q_a: np.ndarray, qdot_a: np.ndarray, qddot_a: np.ndarray, p: BipedParams) -> np.ndarray:
    """Ground reaction force on the stance foot in S1 from rows 8-9 (model.md §2.2).

    ``F = D[7:9, :7] qddot_a + C[7:9, :7] qdot_a + G[7:9]`` which equals
    ``M (a_com + g e_y)`` (Newton on the centre of mass).

    Parameters
    ----------
    q_a, qdot_a, qddot_a : ndarray, shape (7,)
        Joint coordinates (rad), rates (rad/s), accelerations (rad/s^2).
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (2,)
        ``(F_x, F_n)`` in N on the foot, world frame.
    """
    q = np.zeros(9)
    qd = np.zeros(9)
    q[:7] = vector(q_a, 7, "q_a")
    qd[:7] = vector(qdot_a, 7, "qdot_a")
    qdd = vector(qddot_a, 7, "qddot_a")
    D, h, G = _k.dhg(q, qd, _params(p))
    return D[7:9, :7] @ qdd + h[7:9] + G[7:9]


def kinetic_energy_gradient(q: np.ndarray, qdot: np.ndarray, p: BipedParams) -> np.ndarray:
    """``dT/dq`` with ``T = qdot^T D(q) qdot / 2`` (analytic; model.md §4.1 uses ``dT/dq1``).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (9,)
        In J/rad (angles) and J/m (zero for ``x_s``, ``y_s``).
    """
    return _k.kinetic_gradient(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p))


def energy(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """Kinetic and potential energy (J); the floor ``y = 0`` is the potential datum.

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    kinetic, potential : float
        ``qdot^T D qdot / 2`` and ``g sum_i m_i y_i`` in J.
    """
    q = vector(q, 9, "q")
    qdot = vector(qdot, 9, "qdot")
    pa = _params(p)
    D, _, _ = _k.dhg(q, np.zeros(9), pa)
    return 0.5 * float(qdot @ D @ qdot), float(_k.potential_energy(q, pa))


def center_of_mass(q: np.ndarray, qdot: np.ndarray, p: BipedParams, *, phi0_st: float = 0.0):
    """Whole-body centre of mass position and velocity.

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.
    phi0_st : float, default 0.0
        Stance foot angle at touchdown, rad.

    Returns
    -------
    position, velocity : ndarray, shape (2,)
        In m and m/s, sagittal world frame.
    """
    pos, vel, _ = _k.com_state(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p), float(phi0_st))
    return pos, vel


def com_acceleration(q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray, p: BipedParams) -> np.ndarray:
    """Centre of mass acceleration ``J_com qddot + Jdot_com qdot`` (m/s^2, world frame).

    Parameters
    ----------
    q, qdot, qddot : ndarray, shape (9,)
        Extended coordinates, rates and accelerations (SI).
    p : BipedParams
        Model parameters.

    Returns
    -------
    ndarray, shape (2,)
    """
    return _k.com_acceleration(vector(q, 9, "q"), vector(qdot, 9, "qdot"), vector(qddot, 9, "qddot"), _params(p))


def angular_momentum(q: np.ndarray, qdot: np.ndarray, p: BipedParams, point, *, phi0_st: float = 0.0) -> float:
    """Whole-body angular momentum about a fixed world point (kg*m^2/s, +z counter-clockwise).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.
    point : array_like, shape (2,)
        Reference point in m, sagittal world frame (same ``phi0_st`` convention as ``q``).
    phi0_st : float, default 0.0
        Stance foot angle at touchdown, rad.

    Returns
    -------
    float
        ``sum_i m_i (r_i - point) x v_i + I_i betadot_i``.
    """
    pt = vector(point, 2, "point")
    return float(
        _k.angular_momentum(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p), float(phi0_st), pt[0], pt[1])
    )
