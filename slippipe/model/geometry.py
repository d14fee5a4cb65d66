"""Kinematics of the 7-link biped with rolling circular feet (paper Sec. 2.1, model.md §1).

Coordinates (0-based in code; model.md's 1-based names in brackets):
``q[0]`` (q1) stance shank angle from vertical, ``q[1]`` (q2) stance knee,
``q[2]`` (q3) stance hip, ``q[3]`` (q4) swing hip, ``q[4]`` (q5) swing knee,
``q[5]`` (q6) swing ankle, ``q[6]`` (q7) stance ankle, ``q[7]`` (row 8) ``x_s``,
``q[8]`` (row 9) ``y_s``. Angles in rad, counter-clockwise positive seen from
+z; positions in m in the sagittal world frame (x walking direction, y up;
the lab frame's (x, y) components). Absolute angles ``beta = A q_a`` in the
order SS, ST, HAT, WT, WS, WF, SF (stance shank, stance thigh, HAT, swing
thigh, swing shank, swing foot, stance foot).

The stance circle centre is ``O = (x_s - R (beta_SF - phi0_st), y_s + R)``;
``phi0_st`` (and ``phi0_sw`` for the swing foot's slipping vector) is the
foot angle at that foot's touchdown (model.md §1.3, §8.11). They only shift
x positions and default to 0.
"""

from __future__ import annotations

import numpy as np

from . import _kernels as _k
from ._checks import batch, params as _params, vector
from .params import BipedParams, ModelParameterError

__all__ = [
    "A_MATRIX",
    "RELABEL_MATRIX",
    "POINT_NAMES",
    "absolute_angles",
    "forward_kinematics",
    "foot_circle_points",
    "contact_jacobians",
    "contact_vectors",
    "relabel",
]

#: ``beta = A q_a``: rows SS, ST, HAT, WT, WS, WF, SF (model.md §1.2).
A_MATRIX = _k.A_MATRIX.copy()
A_MATRIX.flags.writeable = False

#: Leg-swap relabeling ``q_a_new = T q_a_old`` (model.md §1.2); ``T @ T = I``.
RELABEL_MATRIX = np.array(
    [
        [1, 1, -1, 1, -1, 0, 0],  # q1_new = beta_WS_old
        [0, 0, 0, 0, 1, 0, 0],  # q2 <-> q5
        [0, 0, 0, 1, 0, 0, 0],  # q3 <-> q4
        [0, 0, 1, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 1],  # q6 <-> q7
        [0, 0, 0, 0, 0, 1, 0],
    ],
    dtype=np.float64,
)
RELABEL_MATRIX.flags.writeable = False

#: Keys of :func:`forward_kinematics`.
POINT_NAMES = (
    "circle_centre_st", "contact_st", "ankle_st", "heel_st", "toe_st", "knee_st", "hip", "shoulder",
    "knee_sw", "ankle_sw", "heel_sw", "toe_sw", "circle_centre_sw", "contact_sw",
    "com_shank_st", "com_thigh_st", "com_hat", "com_thigh_sw", "com_shank_sw", "com_foot_sw", "com_foot_st",
    "com",
)


def absolute_angles(q: np.ndarray) -> np.ndarray:
    """Absolute segment angles ``beta = A q_a``.

    Parameters
    ----------
    q : ndarray, shape (7,), (9,) or (n, 7|9)
        Joint coordinates in rad (extra slip coordinates are ignored).

    Returns
    -------
    ndarray, shape (7,) or (n, 7)
        SS, ST, HAT, WT, WS, WF, SF angles in rad from the world vertical.
    """
    q = np.asarray(q, dtype=float)
    return q[..., :7] @ A_MATRIX.T


def _rot(beta: np.ndarray, w) -> np.ndarray:
    """Rot(beta) @ w for beta (...,) and a constant 2-vector w -> (..., 2)."""
    c, s = np.cos(beta), np.sin(beta)
    return np.stack([c * w[0] - s * w[1], s * w[0] + c * w[1]], axis=-1)


def forward_kinematics(q: np.ndarray, p: BipedParams, *, phi0_st: float = 0.0) -> dict:
    """World positions of every joint, landmark and centre of mass (model.md §1.3).

    Parameters
    ----------
    q : ndarray, shape (9,) or (n, 9)
        Extended coordinates ``[q1..q7, x_s, y_s]`` in rad and m.
    p : BipedParams
        Model parameters.
    phi0_st : float, default 0.0
        Stance foot angle at its touchdown, rad (offset of the rolling
        abscissa; the swing foot's ``phi0_sw`` enters only ``g_sw``).

    Returns
    -------
    dict of str to ndarray, each shape (2,) or (n, 2)
        Keys in :data:`POINT_NAMES`: ``circle_centre_st`` (O), ``contact_st``
        (lowest circle point, ``(O_x, y_s)``), ``ankle_st``, ``heel_st``,
        ``toe_st``, ``knee_st``, ``hip``, ``shoulder`` (hip + ``hat_length``
        along the HAT), ``knee_sw``, ``ankle_sw``, ``heel_sw``, ``toe_sw``,
        ``circle_centre_sw`` (O_w), ``contact_sw`` (``O_w - (0, R)``), the seven
        segment centres of mass ``com_*`` and the whole-body ``com``; m,
        sagittal world frame.
    """
    q = batch(q, 9, "q")
    _params(p)
    b = absolute_angles(q)
    ss, st, hat, wt, ws, wf, sf = (b[..., i] for i in range(7))
    R = p.foot_radius
    c = (p.foot_centre_x, p.foot_centre_y)
    f = (p.foot_com_x, p.foot_com_y)
    up = lambda d: (0.0, d)  # noqa: E731  e(beta) d = Rot(beta) (0, d)
    O = np.stack([q[..., 7] - R * (sf - phi0_st), q[..., 8] + R], axis=-1)
    ankle_st = O - _rot(sf, c)
    knee_st = ankle_st + _rot(ss, up(p.shank_length))
    hip = knee_st + _rot(st, up(p.thigh_length))
    knee_sw = hip - _rot(wt, up(p.thigh_length))
    ankle_sw = knee_sw - _rot(ws, up(p.shank_length))
    O_w = ankle_sw + _rot(wf, c)
    down = np.array([0.0, R])
    pts = {
        "circle_centre_st": O,
        "contact_st": np.stack([O[..., 0], q[..., 8]], axis=-1),
        "ankle_st": ankle_st,
        "heel_st": ankle_st + _rot(sf, (p.heel_x, p.heel_y)),
        "toe_st": ankle_st + _rot(sf, (p.toe_x, p.toe_y)),
        "knee_st": knee_st,
        "hip": hip,
        "shoulder": hip + _rot(hat, up(p.hat_length)),
        "knee_sw": knee_sw,
        "ankle_sw": ankle_sw,
        "heel_sw": ankle_sw + _rot(wf, (p.heel_x, p.heel_y)),
        "toe_sw": ankle_sw + _rot(wf, (p.toe_x, p.toe_y)),
        "circle_centre_sw": O_w,
        "contact_sw": O_w - down,
        "com_shank_st": knee_st - _rot(ss, up(p.shank_com)),
        "com_thigh_st": hip - _rot(st, up(p.thigh_com)),
        "com_hat": hip + _rot(hat, up(p.hat_com)),
        "com_thigh_sw": hip - _rot(wt, up(p.thigh_com)),
        "com_shank_sw": knee_sw - _rot(ws, up(p.shank_com)),
        "com_foot_sw": ankle_sw + _rot(wf, f),
        "com_foot_st": ankle_st + _rot(sf, f),
    }
    masses = {
        "com_shank_st": p.shank_mass, "com_thigh_st": p.thigh_mass, "com_hat": p.hat_mass,
        "com_thigh_sw": p.thigh_mass, "com_shank_sw": p.shank_mass,
        "com_foot_sw": p.foot_mass, "com_foot_st": p.foot_mass,
    }
    pts["com"] = sum(m * pts[k] for k, m in masses.items()) / p.total_mass
    return pts


def foot_circle_points(
    q: np.ndarray, p: BipedParams, *, foot: str = "st", angles: np.ndarray | None = None, phi0_st: float = 0.0
) -> np.ndarray:
    """Points of a foot's contact circle (the rolling sole), in the world frame.

    Parameters
    ----------
    q : ndarray, shape (9,)
        Extended coordinates in rad and m.
    p : BipedParams
        Model parameters.
    foot : {"st", "sw"}, default "st"
        Stance or swing foot.
    angles : ndarray, shape (k,), optional
        Angles on the circle in rad, measured in the foot frame from the
        foot's -y axis (0 = the sole point below the centre in neutral
        standing, positive towards the toes). Default: 41 points over
        [-0.6, 0.6] rad.
    phi0_st : float, default 0.0
        Stance foot angle at touchdown, rad.

    Returns
    -------
    ndarray, shape (k, 2)
        Circle points in m, sagittal world frame.
    """
    q = vector(q, 9, "q")
    if foot not in ("st", "sw"):
        raise ModelParameterError(f"foot: expected 'st' or 'sw', got {foot!r}.")
    a = np.linspace(-0.6, 0.6, 41) if angles is None else np.asarray(angles, dtype=float)
    pts = forward_kinematics(q, p, phi0_st=phi0_st)
    centre = pts["circle_centre_st" if foot == "st" else "circle_centre_sw"]
    b = absolute_angles(q)[6 if foot == "st" else 5]
    local = np.stack([p.foot_radius * np.sin(a), -p.foot_radius * np.cos(a)], axis=-1)
    c, s = np.cos(b), np.sin(b)
    return centre + np.stack([c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]], axis=-1)


def contact_vectors(q: np.ndarray, p: BipedParams, *, phi0_st: float = 0.0, phi0_sw: float = 0.0):
    """Slipping vectors ``g_st = (x_s, y_s)`` and ``g_sw`` (model.md §1.3).

    Parameters
    ----------
    q : ndarray, shape (9,)
        Extended coordinates in rad and m.
    p : BipedParams
        Model parameters.
    phi0_st, phi0_sw : float, default 0.0
        Foot angles at touchdown, rad.

    Returns
    -------
    g_st, g_sw : ndarray, shape (2,)
        In m; ``g_sw = (O_w,x + R (beta_WF - phi0_sw), O_w,y - R)``, whose y
        component is the swing foot's clearance (>= 0 off the floor).
    """
    g, _, _ = _k.contact_terms(vector(q, 9, "q"), np.zeros(9), _params(p), float(phi0_st), float(phi0_sw))
    return g[:2].copy(), g[2:].copy()


def contact_jacobians(q: np.ndarray, qdot: np.ndarray, p: BipedParams):
    """Contact Jacobians ``E_all = [E_st; E_sw]`` (4, 9) and ``Edot_all qdot`` (4,).

    ``E_st = [0 I2]`` (the stance material contact point moves with
    ``qdot_s``), ``E_sw = J_Ow + R [a_WF; 0]``,
    ``Edot_sw qdot = -sum_j Rot(beta_j) w_Ow,j betadot_j^2`` (model.md §1.3).
    Rows: 0 stance x, 1 stance y, 2 swing x, 3 swing y (stance first; the
    paper's trailing/leading order is a relabeling of this).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates (rad, m) and rates (rad/s, m/s).
    p : BipedParams
        Model parameters.

    Returns
    -------
    E : ndarray, shape (4, 9)
        Contact-point velocity Jacobian, m/rad or 1.
    edot_qdot : ndarray, shape (4,)
        ``Edot qdot`` in m/s^2.
    """
    _, E, edq = _k.contact_terms(vector(q, 9, "q"), vector(qdot, 9, "qdot"), _params(p), 0.0, 0.0)
    return E, edq


def relabel(q: np.ndarray, qdot: np.ndarray, p: BipedParams, *, phi0_st: float = 0.0, phi0_sw: float = 0.0):
    """Swap the roles of the legs (model.md §1.2).

    ``q_a_new = T q_a``, ``q_s_new = g_sw(q)``, ``qdot_a_new = T qdot_a``,
    ``qdot_s_new = E_sw qdot``. The new stance foot's ``phi0`` is the old
    ``phi0_sw`` and vice versa; with those, every body point is unchanged
    (the old swing foot's circle becomes the stance circle).

    Parameters
    ----------
    q, qdot : ndarray, shape (9,)
        Extended coordinates and rates before relabeling.
    p : BipedParams
        Model parameters.
    phi0_st, phi0_sw : float, default 0.0
        Touchdown angles of the (old) stance and swing feet, rad.

    Returns
    -------
    q_new, qdot_new : ndarray, shape (9,)
        Relabelled coordinates and rates; use ``phi0_st_new = phi0_sw``,
        ``phi0_sw_new = phi0_st``.
    """
    q = vector(q, 9, "q")
    qdot = vector(qdot, 9, "qdot")
    g, E, _ = _k.contact_terms(q, qdot, _params(p), float(phi0_st), float(phi0_sw))
    q_new = np.empty(9)
    qd_new = np.empty(9)
    q_new[:7] = RELABEL_MATRIX @ q[:7]
    qd_new[:7] = RELABEL_MATRIX @ qdot[:7]
    q_new[7:] = g[2:]
    qd_new[7:] = E[2:] @ qdot
    return q_new, qd_new
