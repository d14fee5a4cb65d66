"""Virtual constraints ``y = H0 q - h_d(theta)`` on Bezier polynomials (paper Sec. 2.2; model.md §3).

Two parametrizations of the phase:

- ``"theta"`` (single stance S1, single-stance slip S3): ``theta = c . q_a``, default
  ``c = [-1, 0, ..., 0]`` so ``theta = -q1`` increases through stance;
  ``s = (theta - theta_plus) / (theta_minus - theta_plus)``.
- ``"time"`` (double stance S2, double-stance slip S4; the paper's Sec. 2.2 DS fit):
  ``theta = t`` (s) and ``s = (t - t_plus) / (t_minus - t_plus)``; then ``c`` is zero.

``H0`` selects the controlled outputs from ``q_a`` (7 joint coordinates, rad):
``[0 I6]`` (q2..q7) in single stance, ``q_di = [q1 q2 q3 q5 q7]`` in double stance and
``q_i = [q1..q5 q7]`` in double-stance slip (model.md §1.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slippipe.control.bezier import bezier_derivative, normalize_phase
from slippipe.errors import ParameterError

__all__ = ["VirtualConstraint", "OUTPUTS", "selection_matrix", "DEFAULT_C", "Q_LABELS"]

Q_LABELS = ("q1", "q2", "q3", "q4", "q5", "q6", "q7")
#: Controlled outputs (0-based indices into q_a) per phase kind.
OUTPUTS = {
    "S1": (1, 2, 3, 4, 5, 6),
    "S3": (1, 2, 3, 4, 5, 6),
    "S2": (0, 1, 2, 4, 6),
    "S4": (0, 1, 2, 3, 4, 6),
}
DEFAULT_C = np.array([-1.0, 0, 0, 0, 0, 0, 0])


def selection_matrix(indices) -> np.ndarray:
    """Rows of the 7x7 identity: ``H0 q_a`` picks the coordinates ``indices`` (0-based)."""
    idx = list(indices)
    if not idx or any(i not in range(7) for i in idx) or len(set(idx)) != len(idx):
        raise ParameterError(f"selection_matrix: indices must be distinct values in 0..6, got {idx}")
    return np.eye(7)[idx]


@dataclass(frozen=True)
class VirtualConstraint:
    """One phase's virtual constraint.

    Parameters
    ----------
    H0 : numpy.ndarray, shape (k, 7)
        Output selection on ``q_a``.
    c : numpy.ndarray, shape (7,)
        Phase-variable row (``theta = c q_a``); ignored (zero) for ``parametrization="time"``.
    alpha : numpy.ndarray, shape (k, M + 1)
        Bezier coefficients of the outputs (rad).
    theta_plus, theta_minus : float
        Phase variable at ``s = 0`` and ``s = 1`` (rad, or s for time).
    phase : str
        Name of the phase (``"S1_03"`` ...).
    mode : str
        Contact mode name (``"S1"``, ``"S2"``, ``"S3"``, ``"S4i"``, ``"S4ii"``).
    parametrization : {"theta", "time"}
        Phase variable.
    alpha_all : numpy.ndarray, shape (7, M + 1), optional
        Fit of every coordinate (for time phases: the desired trajectory of all seven,
        including the dependent ones); reference only.
    """

    H0: np.ndarray
    c: np.ndarray
    alpha: np.ndarray
    theta_plus: float
    theta_minus: float
    phase: str = ""
    mode: str = "S1"
    parametrization: str = "theta"
    alpha_all: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        H0 = np.atleast_2d(np.asarray(self.H0, dtype=float))
        alpha = np.atleast_2d(np.asarray(self.alpha, dtype=float))
        c = np.asarray(self.c, dtype=float).reshape(-1)
        if H0.shape[1] != 7 or alpha.shape[0] != H0.shape[0] or c.size != 7:
            raise ParameterError(
                f"VirtualConstraint {self.phase!r}: H0 {H0.shape}, alpha {alpha.shape}, c {c.shape} "
                "do not fit (H0 k x 7, alpha k x (M+1), c 7)")
        if self.parametrization not in ("theta", "time"):
            raise ParameterError(f"VirtualConstraint {self.phase!r}: parametrization must be 'theta' or "
                                 f"'time', got {self.parametrization!r}")
        if self.parametrization == "time":
            c = np.zeros(7)
        if not np.isfinite(self.theta_minus - self.theta_plus) or self.theta_minus == self.theta_plus:
            raise ParameterError(f"VirtualConstraint {self.phase!r}: theta_plus == theta_minus "
                                 f"({self.theta_plus}); the phase does not progress")
        object.__setattr__(self, "H0", H0)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "theta_plus", float(self.theta_plus))
        object.__setattr__(self, "theta_minus", float(self.theta_minus))
        # cached power-basis coefficients of h, dh/dtheta, d2h/dtheta2 for the controllers' scalar fast path
        M = alpha.shape[1] - 1
        b2p = np.zeros((M + 1, M + 1))  # b_j^M(s) = sum_i b2p[j, i] s^i
        for j in range(M + 1):
            for i in range(j, M + 1):
                b2p[j, i] = math.comb(M, j) * math.comb(M - j, i - j) * (-1.0) ** (i - j)
        c0 = alpha @ b2p
        c1 = c0[:, 1:] * np.arange(1, M + 1) / (self.theta_minus - self.theta_plus)
        c2 = c1[:, 1:] * np.arange(1, M) / (self.theta_minus - self.theta_plus)
        object.__setattr__(self, "_power", (c0, c1, c2))

    # -- phase -----------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """Bezier order M."""
        return self.alpha.shape[1] - 1

    @property
    def dtheta(self) -> float:
        """``theta_minus - theta_plus``."""
        return self.theta_minus - self.theta_plus

    def theta(self, q_a, t: float | None = None) -> float:
        """Phase variable: ``c q_a`` (theta) or ``t`` (time)."""
        if self.parametrization == "time":
            if t is None:
                raise ParameterError(f"VirtualConstraint {self.phase!r}: time phase needs t")
            return float(t)
        return float(self.c @ np.asarray(q_a, dtype=float)[:7])

    def s(self, theta) -> np.ndarray:
        """Normalized phase of ``theta``."""
        return normalize_phase(theta, theta_plus=self.theta_plus, theta_minus=self.theta_minus)

    # -- desired outputs ---------------------------------------------------------------------
    def h_d(self, theta) -> np.ndarray:
        """Desired outputs at ``theta``: (k,) for a scalar, (n, k) for an array."""
        out = bezier_derivative(self.alpha, self.s(theta), 0)
        return out[0] if np.ndim(theta) == 0 else out

    def dh_d(self, theta) -> np.ndarray:
        """``d h_d / d theta``."""
        out = bezier_derivative(self.alpha, self.s(theta), 1) / self.dtheta
        return out[0] if np.ndim(theta) == 0 else out

    def ddh_d(self, theta) -> np.ndarray:
        """``d^2 h_d / d theta^2``."""
        out = bezier_derivative(self.alpha, self.s(theta), 2) / self.dtheta**2
        return out[0] if np.ndim(theta) == 0 else out

    def h_all(self, theta: float, *, clamp: bool = True):
        """``h_d``, ``dh_d/dtheta`` and ``d2h_d/dtheta2`` at a scalar ``theta`` (fast path of the controllers).

        With ``clamp`` (the controllers' choice) the constraint is continued linearly outside
        the phase (``s < 0`` or ``s > 1``): ``h_d`` and its first derivative stay continuous
        and the second derivative is zero, instead of extrapolating the polynomial.
        """
        s = (float(theta) - self.theta_plus) / self.dtheta
        if clamp and (s < 0.0 or s > 1.0):
            s_end = min(max(s, 0.0), 1.0)
            h0, d0, _ = self.h_all(self.theta_plus + s_end * self.dtheta, clamp=False)
            return h0 + d0 * (s - s_end) * self.dtheta, d0, np.zeros_like(d0)
        c0, c1, c2 = self._power
        pw = s ** np.arange(c0.shape[1])
        return c0 @ pw, c1 @ pw[: c1.shape[1]], c2 @ pw[: c2.shape[1]]

    # -- outputs -----------------------------------------------------------------------------
    def output(self, q_a, qdot_a, t: float | None = None):
        """Output ``y``, its rate ``ydot`` and the output Jacobian ``J_y`` (k x 7).

        ``y = H0 q - h_d(theta)``, ``J_y = H0 - h_d' c`` (theta) or ``H0`` (time),
        ``ydot = J_y qdot - [time: h_d']``.
        """
        q_a = np.asarray(q_a, dtype=float)[:7]
        qdot_a = np.asarray(qdot_a, dtype=float)[:7]
        th = self.theta(q_a, t)
        h, dh, _ = self.h_all(th)
        y = self.H0 @ q_a - h
        if self.parametrization == "theta":
            J = self.H0 - np.outer(dh, self.c)
            ydot = J @ qdot_a
        else:
            J = self.H0
            ydot = J @ qdot_a - dh
        return y, ydot, J

    def manifold_point(self, theta) -> np.ndarray:
        """``q_a(theta) = [H0; c]^{-1} [h_d(theta); theta]`` on the zero-dynamics manifold (theta phases)."""
        if self.parametrization != "theta" or self.H0.shape[0] != 6:
            raise ParameterError(f"VirtualConstraint {self.phase!r}: the manifold point needs a theta "
                                 "phase with 6 outputs")
        A = np.vstack([self.H0, self.c])
        return np.linalg.solve(A, np.concatenate([self.h_d(float(theta)), [float(theta)]]))

    def manifold_velocity(self, theta, thetadot) -> np.ndarray:
        """``qdot_a = [H0; c]^{-1} [h_d'(theta); 1] thetadot`` on the manifold."""
        A = np.vstack([self.H0, self.c])
        return np.linalg.solve(A, np.concatenate([self.dh_d(float(theta)), [1.0]])) * float(thetadot)

    def to_attrs(self) -> dict:
        """JSON-able description (stored with the coefficients)."""
        return {
            "phase": self.phase, "mode": self.mode, "parametrization": self.parametrization,
            "theta_range": [self.theta_plus, self.theta_minus],
            "outputs": [Q_LABELS[int(np.argmax(r))] for r in self.H0],
            "c": self.c.tolist(), "order": self.order,
        }
