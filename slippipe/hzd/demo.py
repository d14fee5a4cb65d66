"""Hand-built demonstration gaits for the recovery chain (not fitted to data).

Three gaits of the paper's recovery sequence (Eq. 28) for the default
subject (``from_height_mass(1.75, 70)``), built like the prototype's template
of model.md §9 and made hybrid invariant with :func:`~.impacts.hybrid_invariant_gait`:

- ``normal`` (``alpha_n``): period-one walking on a dry floor; its own heel
  strike with ankle impulses, stable fixed point (``|d rho/d xi2| ~ 0.86``);
- ``slip`` (``alpha_s``): starts from ``normal``'s heel strike when the
  touching-down foot slides forward (``leading="slide"``, friction ``mu_slip``);
  a short, quick step with the trunk pitched forward whose slip zero dynamics stay regular (``det K`` keeps its sign);
- ``recovery`` (``alpha_r``): starts from ``slip``'s end and ends exactly like
  ``normal`` (last two control points and ``theta-``), so the impact
  ``recovery -> normal`` is the periodic one.

The interior control points of ``slip`` came from a one-off search that kept
``det K(theta) < 0`` with margin, swing clearance >= 1 cm and a forward slip
after the slip impact; they are constants here. Real gaits come from fitting
virtual constraints to a trial (validate stage, ``/model/constraints``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .. import model as _m
from ..model import BipedParams, RELABEL_MATRIX
from .gait import H0, Gait, HzdError
from .impacts import InvariantGaitInfo, hybrid_invariant_gait

__all__ = ["posture", "touchdown_posture", "DemoGaits", "demo_gaits"]


def posture(*, beta_stance_shank: float, knee_st: float, lean: float, beta_swing_thigh: float, knee_sw: float,
            ankle_sw: float, ankle_st: float) -> np.ndarray:
    """Joint coordinates q1..q7 (rad) from absolute leg/trunk angles and joint flexions (model.md §1.2).

    Parameters
    ----------
    beta_stance_shank : float
        Stance shank angle from vertical (q1), rad.
    knee_st, knee_sw : float
        Stance and swing knee flexion (q2, q5), rad.
    lean : float
        HAT angle from vertical (negative = leaning forward), rad.
    beta_swing_thigh : float
        Swing thigh angle from vertical (positive = knee ahead of the hip), rad.
    ankle_sw, ankle_st : float
        Swing and stance ankle dorsiflexion (q6, q7), rad.

    Returns
    -------
    ndarray, shape (7,)
    """
    b_st = beta_stance_shank + knee_st
    return np.array([beta_stance_shank, knee_st, b_st - lean, beta_swing_thigh - lean, knee_sw, ankle_sw, ankle_st])


def touchdown_posture(p: BipedParams, **angles) -> np.ndarray:
    """Posture of :func:`posture` with the stance shank angle solved so the swing foot touches the floor.

    Parameters
    ----------
    p : BipedParams
        Model parameters.
    **angles
        Every keyword of :func:`posture` except ``beta_stance_shank``.

    Returns
    -------
    ndarray, shape (7,)
        q1..q7 in rad with ``g_sw,y = 0`` (stance foot at ``y_s = 0``).
    """
    def clearance(b):
        q = np.zeros(9)
        q[:7] = posture(beta_stance_shank=b, **angles)
        return _m.contact_vectors(q, p)[1][1]
    try:
        b = brentq(clearance, -0.8, 0.0, xtol=1e-14)
    except ValueError:
        raise HzdError(f"touchdown_posture: no stance shank angle in [-0.8, 0] rad puts the swing foot on the "
                       f"floor for {angles}.") from None
    return posture(beta_stance_shank=b, **angles)


def _linear(a0, aM, M):
    return np.array([a0 + (aM - a0) * k / M for k in range(M + 1)]).T


@dataclass(frozen=True)
class DemoGaits:
    """The demonstration gaits and how they were made invariant.

    Attributes
    ----------
    normal, slip, recovery : Gait
    info_normal, info_slip : InvariantGaitInfo
        Ankle impulse gains of the two one-directional impacts (normal heel
        strike; slip impact).
    mu_slip : float
        Friction coefficient of the slippery floor used for ``slip``.
    """

    normal: Gait
    slip: Gait
    recovery: Gait
    info_normal: InvariantGaitInfo
    info_slip: InvariantGaitInfo
    mu_slip: float


def demo_gaits(p: BipedParams | None = None, *, mu_slip: float = 0.1, mu_floor: float = 0.8) -> DemoGaits:
    """Build the demonstration gaits ``normal``, ``slip`` and ``recovery``.

    Parameters
    ----------
    p : BipedParams, optional
        Model parameters; default ``from_height_mass(1.75, 70)`` (the gaits
        were designed for it).
    mu_slip : float, default 0.1
        Kinetic friction of the slippery floor (slip impact and phase).
    mu_floor : float, default 0.8
        Friction of the dry floor (heel strike of ``normal``).

    Returns
    -------
    DemoGaits
    """
    p = _m.from_height_mass(1.75, 70.0) if p is None else p
    M = 5
    # normal gait: heel strike posture and template
    q_n = touchdown_posture(p, knee_st=0.05, lean=-0.1, beta_swing_thigh=0.30, knee_sw=0.08, ankle_sw=0.15,
                            ankle_st=-0.2)
    a = _linear(H0 @ (RELABEL_MATRIX @ q_n), H0 @ q_n, M)
    a[3, 1:4] += (0.6, 0.9, 0.5)  # swing knee flexion for clearance
    a[0, 1:5] += 0.15  # stance knee flexion
    a[2, 4] = a[2, 5]  # swing hip at rest at heel strike (the heel moves forward: forward slip when slippery)
    a[3, 4] = a[3, 5]
    normal, info_n = hybrid_invariant_gait(a, theta_minus=-q_n[0], p=p, mu=mu_floor, name="normal")
    # slip gait: short quick step, trunk forward
    q_s = touchdown_posture(p, knee_st=0.0, lean=-0.3, beta_swing_thigh=0.2005, knee_sw=0.4, ankle_sw=0.15,
                            ankle_st=-0.1)
    a = _linear(normal.alpha[:, 0], H0 @ q_s, M)
    a[0, 2:5] += (-0.0098, -0.0071, 0.0108)
    a[1, 2:5] += (-0.0025, -0.0166, -0.0330)
    a[2, 2:5] += (0.0036, 0.0439, 0.03)
    a[3, 2:5] += (0.7511, 0.6257, 0.0)
    slip, info_s = hybrid_invariant_gait(a, theta_minus=-q_s[0], p=p, mu=mu_slip, previous=normal,
                                         leading="slide", name="slip")
    # recovery gait: from the slip gait's end (alpha_1 for a slip that stopped) to the normal gait's end
    q_rp = RELABEL_MATRIX @ slip.q(slip.theta_minus)
    a = _linear(H0 @ q_rp, normal.alpha[:, M], M)
    a[:, M - 1] = normal.alpha[:, M - 1]
    a[3, 2:4] += (0.8, 0.4)
    a[0, 2:4] += 0.1
    recovery, _ = hybrid_invariant_gait(a, theta_minus=normal.theta_minus, p=p, mu=mu_floor, previous=slip,
                                        previous_xdot_s=0.0, leading="stick", name="recovery")
    return DemoGaits(normal, slip, recovery, info_n, info_s, float(mu_slip))
