"""Virtual constraints of one gait phase: Bezier outputs on the phase variable (model.md §3).

A gait phase ("gait profile" ``alpha`` of the paper, Sec. 2.4 and 4.3) is the
holonomic virtual constraint

    y = H0 q_a - h_d(theta) = 0,   theta = c q_a,   s = (theta - theta+) / (theta- - theta+),
    h_d(s) = sum_k alpha[:, k] C(M, k) s^k (1 - s)^(M - k),

with ``H0 = [0 I6]`` (outputs q2..q7) and, by default, ``c = [-1 0 0 0 0 0 0]``
(``theta = -q1`` increases during stance). On the constraint surface
``q_a(theta) = [H0; c]^-1 [h_d(theta); theta]``.

The Bezier polynomials come from :mod:`slippipe.control.bezier` (validate
issue); its :class:`~slippipe.control.constraints.VirtualConstraint` objects
convert with :meth:`Gait.from_constraint`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..control.bezier import bezier_derivative
from ..errors import SlippipeError

__all__ = ["Gait", "HzdError", "H0", "C_DEFAULT", "bezier_eval"]

#: Output selection ``H0 = [0 I6]``: the outputs are q2..q7 (model.md §3).
H0 = np.hstack([np.zeros((6, 1)), np.eye(6)])
H0.flags.writeable = False
#: Default phase variable row ``theta = -q1`` (model.md §1.2).
C_DEFAULT = np.array([-1.0, 0, 0, 0, 0, 0, 0])
C_DEFAULT.flags.writeable = False


class HzdError(SlippipeError, ValueError):
    """Invalid input to the hybrid-zero-dynamics analysis (gait, option, state)."""


def bezier_eval(alpha: np.ndarray, s, n: int = 0) -> np.ndarray:
    """Bezier polynomial of order M = alpha.shape[1] - 1, or its n-th derivative in s.

    Delegates to :func:`slippipe.control.bezier.bezier_derivative` (the
    validate issue's implementation) and keeps the shape of ``s``.

    Parameters
    ----------
    alpha : ndarray, shape (k, M + 1)
        Control points (one row per output).
    s : float or ndarray, shape (m,)
        Normalized phase (any real value; the polynomial extrapolates).
    n : int, default 0
        Derivative order.

    Returns
    -------
    ndarray, shape (k,) or (m, k)
        ``d^n h / ds^n``.
    """
    out = bezier_derivative(np.asarray(alpha, dtype=float), np.asarray(s, dtype=float).reshape(-1), n)
    return out[0] if np.ndim(s) == 0 else out


@dataclass(frozen=True)
class Gait:
    """One gait phase: Bezier virtual constraints on ``[theta+, theta-]``.

    Parameters
    ----------
    alpha : ndarray, shape (6, M + 1)
        Bezier control points of the outputs q2..q7, rad.
    theta_plus, theta_minus : float
        Phase variable at the start and at the end of the phase, rad
        (``theta_minus > theta_plus`` for forward walking with the default ``c``).
    c : ndarray, shape (7,), default [-1, 0, 0, 0, 0, 0, 0]
        Phase variable row, ``theta = c q_a``; ``[H0; c]`` must be invertible.
    name : str, default ""
        Label used in messages ("normal", "slip", "recovery" ...).
    """

    alpha: np.ndarray
    theta_plus: float
    theta_minus: float
    c: np.ndarray = field(default_factory=lambda: C_DEFAULT.copy())
    name: str = ""

    def __post_init__(self):
        alpha = np.array(self.alpha, dtype=float)
        if alpha.ndim != 2 or alpha.shape[0] != 6 or alpha.shape[1] < 2:
            raise HzdError(f"gait {self.name!r}: alpha: expected shape (6, M+1) with M >= 1, got {alpha.shape}.")
        if not np.all(np.isfinite(alpha)):
            raise HzdError(f"gait {self.name!r}: alpha: contains NaN or inf.")
        c = np.array(self.c, dtype=float).reshape(-1)
        if c.shape != (7,):
            raise HzdError(f"gait {self.name!r}: c: expected 7 entries, got {c.shape}.")
        phi = np.vstack([H0, c])
        if abs(np.linalg.det(phi)) < 1e-12:
            raise HzdError(f"gait {self.name!r}: c: [H0; c] is singular (c[0] must be nonzero).")
        tp, tm = float(self.theta_plus), float(self.theta_minus)
        if not (np.isfinite(tp) and np.isfinite(tm)) or abs(tm - tp) < 1e-9:
            raise HzdError(f"gait {self.name!r}: theta range [{tp}, {tm}] is empty or not finite.")
        alpha.flags.writeable = False
        c.flags.writeable = False
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "theta_plus", tp)
        object.__setattr__(self, "theta_minus", tm)
        object.__setattr__(self, "_phi_inv", np.linalg.inv(phi))

    # ------------------------------------------------------------------ basics
    @property
    def order(self) -> int:
        """Bezier order M."""
        return self.alpha.shape[1] - 1

    @property
    def delta_theta(self) -> float:
        """``theta- - theta+`` in rad."""
        return self.theta_minus - self.theta_plus

    def phase(self, theta):
        """Normalized phase ``s`` of ``theta`` (float or ndarray)."""
        return (np.asarray(theta, dtype=float) - self.theta_plus) / self.delta_theta

    def theta_of(self, q_a: np.ndarray):
        """``theta = c q_a`` for q_a of shape (7,) or (n, 7) (extra entries ignored)."""
        q_a = np.asarray(q_a, dtype=float)
        return q_a[..., :7] @ self.c

    def outputs(self, theta, n: int = 0) -> np.ndarray:
        """``d^n h_d / dtheta^n`` at ``theta``, shape (6,) or (m, 6), rad/rad^n."""
        return bezier_eval(self.alpha, self.phase(theta), n) / self.delta_theta**n

    def q(self, theta) -> np.ndarray:
        """Configuration on the surface, ``q_a(theta)``, shape (7,) or (m, 7), rad."""
        h = self.outputs(theta, 0)
        th = np.asarray(theta, dtype=float)
        rhs = np.concatenate([h, th[..., None]], axis=-1)
        return rhs @ self._phi_inv.T

    def dq(self, theta, n: int = 1) -> np.ndarray:
        """``d^n q_a / dtheta^n`` on the surface, shape (7,) or (m, 7)."""
        h = self.outputs(theta, n)
        th = np.asarray(theta, dtype=float)
        last = np.full(th.shape + (1,), 1.0 if n == 1 else 0.0)
        return np.concatenate([h, last], axis=-1) @ self._phi_inv.T

    def eta(self, q_a: np.ndarray, qdot_a: np.ndarray):
        """Output error and its rate, ``y = H0 q - h_d(theta)``, ``ydot = (H0 - h_d' c) qdot``.

        Parameters
        ----------
        q_a, qdot_a : ndarray, shape (7,) (or longer; extra entries ignored)
            Joint coordinates (rad) and rates (rad/s).

        Returns
        -------
        y, ydot : ndarray, shape (6,)
            In rad and rad/s.
        """
        q_a = np.asarray(q_a, dtype=float)[:7]
        qdot_a = np.asarray(qdot_a, dtype=float)[:7]
        th = float(self.c @ q_a)
        y = H0 @ q_a - self.outputs(th)
        ydot = H0 @ qdot_a - self.outputs(th, 1) * float(self.c @ qdot_a)
        return y, ydot

    def output_jacobian(self, theta: float) -> np.ndarray:
        """``J_y = H0 - h_d'(theta) c``, shape (6, 7)."""
        return H0 - np.outer(self.outputs(theta, 1), self.c)

    def restrict(self, theta_minus: float) -> "Gait":
        """The same curve on ``[theta+, theta_minus]`` (exact de Casteljau subdivision or extension).

        Parameters
        ----------
        theta_minus : float
            New end of the phase, rad (inside or beyond the current range).

        Returns
        -------
        Gait
            Same order; ``q(theta)`` unchanged for every ``theta``.
        """
        s1 = float(self.phase(theta_minus))
        a = self.alpha.copy()
        M = self.order
        left = [a[:, 0].copy()]
        for _ in range(M):
            a = (1.0 - s1) * a[:, :-1] + s1 * a[:, 1:]
            left.append(a[:, 0].copy())
        return self.replace(alpha=np.column_stack(left), theta_minus=float(theta_minus))

    @classmethod
    def fit(cls, theta: np.ndarray, outputs: np.ndarray, *, order: int = 5, name: str = "") -> "Gait":
        """Least-squares Bezier constraints through sampled outputs, endpoints fixed to the first and last sample.

        Parameters
        ----------
        theta : ndarray, shape (n,)
            Phase variable samples, rad, monotonic.
        outputs : ndarray, shape (n, 6)
            q2..q7 at those samples, rad.
        order : int, default 5
            Bezier order M (n >= M + 1 distinct samples).
        name : str, default ""
            Label.

        Returns
        -------
        Gait
            On ``[theta[0], theta[-1]]``.
        """
        from ..control.bezier import bernstein

        theta = np.asarray(theta, dtype=float)
        y = np.asarray(outputs, dtype=float)
        if y.shape != (theta.size, 6) or theta.size < order + 1:
            raise HzdError(f"fit: expected outputs of shape ({theta.size}, 6) and >= {order + 1} samples.")
        s = (theta - theta[0]) / (theta[-1] - theta[0])
        B = bernstein(s, order)
        alpha = np.empty((6, order + 1))
        alpha[:, 0], alpha[:, -1] = y[0], y[-1]
        rhs = y - np.outer(B[:, 0], y[0]) - np.outer(B[:, -1], y[-1])
        alpha[:, 1:-1] = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)[0].T
        return cls(alpha, theta_plus=theta[0], theta_minus=theta[-1], name=name)

    def replace(self, **changes) -> "Gait":
        """A copy with some fields changed."""
        kw = dict(alpha=self.alpha, theta_plus=self.theta_plus, theta_minus=self.theta_minus, c=self.c,
                  name=self.name)
        kw.update(changes)
        return Gait(**kw)

    @classmethod
    def from_constraint(cls, constraint, *, name: str = "") -> "Gait":
        """Build from any object with ``alpha``, ``theta_plus``, ``theta_minus`` (and optional ``c``, ``H0``).

        This accepts :class:`slippipe.control.constraints.VirtualConstraint`
        of the validate issue without importing it.

        Parameters
        ----------
        constraint : object
            Exposes ``alpha`` (6, M+1), ``theta_plus``, ``theta_minus``;
            optionally ``c`` (7,) and ``H0`` (6, 7), which must equal ``[0 I6]``.
        name : str, default ""
            Label.

        Returns
        -------
        Gait
        """
        h0 = getattr(constraint, "H0", None)
        if h0 is not None and not np.allclose(np.asarray(h0, dtype=float), H0):
            raise HzdError(f"gait {name!r}: H0 must be [0 I6] (outputs q2..q7), got another selection.")
        c = getattr(constraint, "c", None)
        return cls(alpha=np.asarray(constraint.alpha, dtype=float), theta_plus=float(constraint.theta_plus),
                   theta_minus=float(constraint.theta_minus),
                   c=C_DEFAULT.copy() if c is None else np.asarray(c, dtype=float), name=name)
