"""Compiled (numba) loops of the hzd tables: the model's terms of the non-slip and slip zero dynamics on a grid."""

from __future__ import annotations

import numpy as np
from numba import njit

from slippipe.model import fast as _mk  # the model's compiled kernels


@njit(cache=True)
def model_rows(qs, dqs, pa, slip):
    """Rows ``D[0]``, ``D[7]``, ``D[8]``, ``G[0]`` and ``dT/dq1`` of the extended model on a grid.

    One compiled loop for both tables (:mod:`.nonslip` and :mod:`.slip`), so the model's kernels are
    linked into one function only (each numba function that calls them compiles them again).

    Parameters
    ----------
    qs, dqs : ndarray, shape (n, 7)
        ``q_a(theta)`` (rad) and ``q_a'(theta)`` (rad per rad of theta) at the grid points.
    pa : ndarray
        ``BipedParams.array``.
    slip : bool
        Also ``dT/dq1`` at ``qdot = q' + e_x`` and at ``qdot = e_x`` (``e_x`` the unit rate of ``x_s``).

    Returns
    -------
    D0, D7, D8 : ndarray, shape (n, 9)
        The mass matrix rows at ``q = (q_a, 0, 0)``.
    G0 : ndarray, shape (n,)
        Gravity torque on q1, N*m.
    f_w, f_wx, f_x : ndarray, shape (n,)
        ``dT/dq1`` (J/rad) at ``qdot = q'``, ``q' + e_x`` and ``e_x`` (the last two zero without ``slip``).
        The same kernels as :func:`slippipe.model.dynamics_vectors` (at ``qdot = 0``) and
        :func:`slippipe.model.kinetic_energy_gradient`, so the same numbers.
    """
    n = qs.shape[0]
    D0 = np.empty((n, 9))
    D7 = np.empty((n, 9))
    D8 = np.empty((n, 9))
    G0 = np.empty(n)
    f_w = np.zeros(n)
    f_wx = np.zeros(n)
    f_x = np.zeros(n)
    zero = np.zeros(9)
    ex = np.zeros(9)
    ex[7] = 1.0
    q = np.zeros(9)
    qd = np.zeros(9)
    for i in range(n):
        q[:7] = qs[i]
        qd[:7] = dqs[i]
        D, _, G = _mk.dhg(q, zero, pa)
        D0[i] = D[0]
        D7[i] = D[7]
        D8[i] = D[8]
        G0[i] = G[0]
        f_w[i] = _mk.kinetic_gradient(q, qd, pa)[0]
        if slip:
            f_wx[i] = _mk.kinetic_gradient(q, qd + ex, pa)[0]
            f_x[i] = _mk.kinetic_gradient(q, ex, pa)[0]
    return D0, D7, D8, G0, f_w, f_wx, f_x


def zero_dynamics_rows(qs, dqs, pa):
    """Rows ``D[0, :7]``, ``D[7, :7]``, ``D[8, :7]``, ``dT/dq1`` and ``G[0]`` of the extended model on a grid.

    Parameters
    ----------
    qs, dqs : ndarray, shape (n, 7)
        ``q_a(theta)`` (rad) and ``q_a'(theta)`` (rad per rad of theta) at the grid points.
    pa : ndarray
        ``BipedParams.array``.

    Returns
    -------
    D0, D7, D8 : ndarray, shape (n, 7)
    dT1, G0 : ndarray, shape (n,)
        ``dT/dq1`` at ``qdot = q'`` (J/rad per (rad/s)^2) and the gravity torque on q1 (N*m), from
        :func:`model_rows`.
    """
    D0, D7, D8, G0, f_w, _, _ = model_rows(np.ascontiguousarray(qs, dtype=float),
                                           np.ascontiguousarray(dqs, dtype=float),
                                           np.ascontiguousarray(pa, dtype=float), False)
    return (np.ascontiguousarray(D0[:, :7]), np.ascontiguousarray(D7[:, :7]), np.ascontiguousarray(D8[:, :7]),
            f_w, G0)
