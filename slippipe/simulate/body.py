"""The contact mode, the floor, contact-point and hip geometry and the safety harness of the hybrid simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import A_MATRIX, contact_vectors

__all__ = ["Floor", "hip_jacobian", "harness_force", "harness_generalized_force", "HARNESS_DROP_M",
           "HARNESS_STRETCH_M", "HARNESS_DAMPING_RATIO", "HARNESS_DAMPING_RAMP_M", "HARNESS_HOLD_S",
           "HARNESS_LEG_M", "harness_slack_m", "harness_stretch_m"]

#: Hip drop (m) below its height at the failure at which the harness rope becomes taut (its slack), for the leg
#: length ``HARNESS_LEG_M``; a subject's is :func:`harness_slack_m`.
HARNESS_DROP_M = 0.15
#: Stretch of the taut harness (rope, straps and the soft tissue under them) under one body weight, m, for the leg
#: length ``HARNESS_LEG_M``: the rope's stiffness is body weight / :func:`harness_stretch_m`.
HARNESS_STRETCH_M = 0.10
#: Leg length (thigh + shank, m) of the paper's subject (Winter's 0.245 + 0.246 of 1.75 m), at which the harness has
#: ``HARNESS_DROP_M`` and ``HARNESS_STRETCH_M``. A lab adjusts the harness to the subject: the rope's length (its
#: slack) and the stretch of rope and straps scale with the leg, so that every subject's collapse reaches the taut
#: rope after the same drop in leg lengths (0.155 l) and the catch has the same natural time in sqrt(l / g).
HARNESS_LEG_M = (0.245 + 0.246) * 1.75
#: Damping ratio of the taut harness with the whole body mass (its damping ramps in over the first
#: ``HARNESS_DAMPING_RAMP_M`` of stretch, so that the rope force starts from 0 when it becomes taut).
HARNESS_DAMPING_RATIO = 0.3
HARNESS_DAMPING_RAMP_M = 0.01
#: The recording goes on this long after the rope becomes taut (unless the feet leave the floor first), s.
HARNESS_HOLD_S = 0.4



@dataclass
class _Mode:
    st: str  # "stick" / "slide"
    sw: str  # "stick" / "slide" / "free"
    s_st: float = 0.0
    s_sw: float = 0.0
    lead_is_stance: bool = True  # in double stance: the stance label is the leading (latest) foot
    t_td: float = 0.0  # time of the latest touchdown
    stance_side: str = "right"
    phi0_st: float = 0.0
    phi0_sw: float = 0.0
    mu_st: float = 0.8
    mu_sw: float = 0.8
    edge_st: float = math.inf  # next patch edge ahead of each contact point (m)
    edge_sw: float = math.inf
    mus_st: float = 0.8  # sticking limits (static coefficients in effect)
    mus_sw: float = 0.8
    e0: np.ndarray | None = None  # double-stance output error and rate just after touchdown
    de0: np.ndarray | None = None
    fn0: float | None = None  # trailing normal force just after touchdown (weight-transfer ramp), N
    t_lo: float = 0.0  # time of the latest lift-off (single-stance blend, skating controller)
    e_ss0: np.ndarray | None = None  # single-stance output error and rate just after lift-off (skating controller)
    de_ss0: np.ndarray | None = None
    e0_4: float = 0.0  # leading-leg q4 error and rate just after touchdown (gliding double stance)
    de0_4: float = 0.0
    dq4: float = 0.0  # speed feedback: swing-hip offset at the end of this single stance, rad
    xs_ref: float = 0.0  # stance slip coordinate at the latest lift-off (phase with a slip term), m

def _leg_ratio(p) -> float:
    """The subject's leg length over ``HARNESS_LEG_M``, rounded to 1e-9 (exactly 1 for the paper's subject)."""
    return round((p.thigh_length + p.shank_length) / HARNESS_LEG_M, 9)


def harness_slack_m(p) -> float:
    """The subject's harness slack: the hip drop below its height at the failure at which the rope is taut, m."""
    return HARNESS_DROP_M * _leg_ratio(p)


def harness_stretch_m(p) -> float:
    """The subject's harness stretch under one body weight, m (stiffness = body weight / this)."""
    return HARNESS_STRETCH_M * _leg_ratio(p)


@dataclass(frozen=True)
class Floor:
    """Friction of the floor: a dry coefficient and slippery patches.

    Attributes
    ----------
    mu : float, default 0.8
        Friction coefficient of the dry floor (static = kinetic).
    patches : tuple of (float, float, float[, float]), default ()
        ``(x_start_m, x_end_m, mu[, mu_static])`` of each slippery patch along
        the walkway (world x of the contact point; ``inf`` for ice). A heel
        lands on the contaminated patch in the lubricated regime: until the
        foot's first slip on it stops, its sticking limit is the kinetic
        ``mu``; once it has come to rest the film is squeezed out and
        ``mu_static`` (default ``mu``) applies.
    """

    mu: float = 0.8
    patches: tuple = ()

    def at(self, x: float) -> float:
        """Kinetic friction coefficient under a contact point at abscissa ``x`` (m)."""
        for a, b, mu, *_ in self.patches:
            if a <= x < b:
                return mu
        return self.mu

    def static_at(self, x: float) -> float:
        """Static coefficient at ``x`` once a foot has come to rest there (m)."""
        for a, b, mu, *rest in self.patches:
            if a <= x < b:
                return rest[0] if rest else mu
        return self.mu

    def next_edge(self, x: float) -> float:
        """The nearest patch edge ahead of ``x`` (m), or inf."""
        edges = [e for a, b, *_ in self.patches for e in (a, b) if e > x]
        return min(edges) if edges else math.inf


def _contact_x(q, p, m: _Mode):
    """World abscissae of the stance and swing contact points, m."""
    _, g_sw = contact_vectors(q, p, phi0_st=m.phi0_st, phi0_sw=m.phi0_sw)
    b_sf, b_wf = q[0] + q[6], q[0] + q[1] - q[2] + q[3] - q[4] + q[5]
    x_st = q[7] - p.foot_radius * (b_sf - m.phi0_st)
    x_sw = g_sw[0] - p.foot_radius * (b_wf - m.phi0_sw)
    return x_st, x_sw


def _hip_height(q, p, m):
    """Hip height above the floor, m (model.md §1.3 point chain)."""
    b_ss, b_st, b_sf = q[0], q[0] + q[1], q[0] + q[6]
    ankle_y = q[8] + p.foot_radius - (math.sin(b_sf) * p.foot_centre_x + math.cos(b_sf) * p.foot_centre_y)
    return ankle_y + p.shank_length * math.cos(b_ss) + p.thigh_length * math.cos(b_st)


def hip_jacobian(q, p) -> np.ndarray:
    """Jacobian of the hip position (x, y) with respect to the 9 coordinates, shape (2, 9).

    The hip is the point chain of model.md §1.3 (stance circle centre, ankle, knee, hip); ``phi0_st`` shifts
    its abscissa only and drops out of the Jacobian.
    """
    b = A_MATRIX @ np.asarray(q[:7], dtype=float)
    ss, st, sf = b[0], b[1], b[6]
    cx, cy = p.foot_centre_x, p.foot_centre_y
    d_sf = np.array([-p.foot_radius + math.sin(sf) * cx + math.cos(sf) * cy, -(math.cos(sf) * cx - math.sin(sf) * cy)])
    d_ss = p.shank_length * np.array([-math.cos(ss), -math.sin(ss)])
    d_st = p.thigh_length * np.array([-math.cos(st), -math.sin(st)])
    J = np.zeros((2, 9))
    J[:, :7] = np.outer(d_ss, A_MATRIX[0]) + np.outer(d_st, A_MATRIX[1]) + np.outer(d_sf, A_MATRIX[6])
    J[0, 7] = 1.0
    J[1, 8] = 1.0
    return J


def harness_force(q, qd, p, taut_y: float | None) -> float:
    """Tension of the harness rope on the hip, N (vertical, up; 0 while slack).

    Parameters
    ----------
    q, qd : ndarray, shape (9,)
        State, rad, m, rad/s, m/s.
    p : BipedParams
    taut_y : float or None
        Hip height at which the rope becomes taut, m; None: no harness in action (0).

    Notes
    -----
    ``F = k d + c min(1, d / HARNESS_DAMPING_RAMP_M) d'`` for the stretch ``d = taut_y - y_hip > 0``,
    ``k = M g / harness_stretch_m(p)``, ``c = 2 HARNESS_DAMPING_RATIO sqrt(k M)``; a rope only pulls (``F >= 0``).
    """
    if taut_y is None:
        return 0.0
    y = _hip_height(q, p, None)
    d = taut_y - y
    if d <= 0.0:
        return 0.0
    M = p.total_mass
    k = M * p.gravity / harness_stretch_m(p)
    c = 2.0 * HARNESS_DAMPING_RATIO * math.sqrt(k * M)
    dd = -float(hip_jacobian(q, p)[1] @ qd)
    return max(0.0, k * d + c * min(1.0, d / HARNESS_DAMPING_RAMP_M) * dd)


def harness_generalized_force(q, qd, p, taut_y: float | None) -> np.ndarray:
    """``J_hip^T (0, F)`` of :func:`harness_force`, shape (9,)."""
    f = harness_force(q, qd, p, taut_y)
    return f * hip_jacobian(q, p)[1] if f > 0.0 else np.zeros(9)
