"""Compiled (numba) loops of the hzd tables: the model's terms of the non-slip zero dynamics on a grid."""

from __future__ import annotations

import numpy as np
from numba import njit

from slippipe.model import fast as _mk  # the model's compiled kernels


@njit(cache=True)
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
        ``dT/dq1`` at ``qdot = q'`` (J/rad per (rad/s)^2) and the gravity torque on q1 (N*m): the same
        kernels as :func:`slippipe.model.dynamics_vectors` and :func:`slippipe.model.kinetic_energy_gradient`
        at ``qdot = 0`` and ``qdot = q'``, so the same numbers.
    """
    n = qs.shape[0]
    D0 = np.empty((n, 7))
    D7 = np.empty((n, 7))
    D8 = np.empty((n, 7))
    dT1 = np.empty(n)
    G0 = np.empty(n)
    zero = np.zeros(9)
    q = np.zeros(9)
    qd = np.zeros(9)
    for i in range(n):
        q[:7] = qs[i]
        qd[:7] = dqs[i]
        D, _, G = _mk.dhg(q, zero, pa)
        D0[i] = D[0, :7]
        D7[i] = D[7, :7]
        D8[i] = D[8, :7]
        G0[i] = G[0]
        dT1[i] = _mk.kinetic_gradient(q, qd, pa)[0]
    return D0, D7, D8, dT1, G0
