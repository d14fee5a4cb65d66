"""Measured trajectories in zero-dynamics coordinates (paper Figs. 10-11; model.md §5 "HZD-level")."""

from __future__ import annotations

import numpy as np

from .. import model as _m
from ..model import BipedParams
from .gait import C_DEFAULT, HzdError

__all__ = ["measured_zero_dynamics"]


def measured_zero_dynamics(time: np.ndarray, q: np.ndarray, p: BipedParams, *, x_s: np.ndarray | None = None,
                           c: np.ndarray = C_DEFAULT) -> dict[str, np.ndarray]:
    """Map a measured trajectory to ``(theta, xi2, x_s)`` with the model's ``D``.

    ``theta = c q``, ``xi2 = D[0, :8](q) [qdot; xdot_s]`` (Eq. 16, 23: the
    angular momentum about the stance contact point; with ``xdot_s = 0`` it is
    the non-slip ``xi2``). Rates are central differences of the samples
    (``numpy.gradient``, second order); filter ``q`` beforehand. NaN samples
    give NaN.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Sample times, s, strictly increasing.
    q : ndarray, shape (n, 7)
        Joint coordinates q1..q7 in model conventions (rad), stance/swing
        relabelled at each step.
    p : BipedParams
        Model parameters of the subject.
    x_s : ndarray, shape (n,), optional
        Stance-foot slip coordinate (m) from the touchdown of that foot; default 0.
    c : ndarray, shape (7,), default [-1, 0, 0, 0, 0, 0, 0]
        Phase variable row.

    Returns
    -------
    dict
        ``theta`` (rad), ``xi2`` (kg*m^2/s), ``x_s`` (m), ``thetadot`` (rad/s), each shape (n,).
    """
    t = np.asarray(time, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 7 or q.shape[0] != t.size:
        raise HzdError(f"q: expected shape ({t.size}, 7) matching time, got {q.shape}.")
    if t.size < 3 or np.any(np.diff(t) <= 0):
        raise HzdError("time: expected at least 3 strictly increasing samples.")
    xs = np.zeros(t.size) if x_s is None else np.asarray(x_s, dtype=float).reshape(-1)
    if xs.size != t.size:
        raise HzdError(f"x_s: expected {t.size} samples, got {xs.size}.")
    qd = np.gradient(q, t, axis=0)
    xsd = np.gradient(xs, t)
    xi2 = np.full(t.size, np.nan)
    for i in range(t.size):
        if not (np.all(np.isfinite(q[i])) and np.all(np.isfinite(qd[i])) and np.isfinite(xsd[i])):
            continue
        qe = np.zeros(9)
        qe[:7] = q[i]
        D = _m.mass_matrix(qe, p)
        xi2[i] = D[0, :7] @ qd[i] + D[0, 7] * xsd[i]
    c = np.asarray(c, dtype=float)
    return {"theta": q @ c, "xi2": xi2, "x_s": xs, "thetadot": qd @ c}
