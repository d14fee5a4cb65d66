"""The gaits of the analysis built from the fitted constraints: re-fit, touchdown, hybrid invariance.

validate fits its constraints for tracking; the analysis needs regular closed-form zero dynamics and
impacts that are hybrid invariant (model.md §3, §4.1). :func:`regular_gaits` re-fits the single-stance
constraints at :data:`HZD_ORDER`; :func:`end_at_touchdown` ends a gait at the model's heel strike;
:func:`make_invariant` (``invariant = "make"``) and :func:`positions_invariant` (``"positions"``) give a
gait the start that an impact hands it.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.fit import fit_eq9
from ..model import BipedParams
from .gait import H0, Gait, HzdError, bezier_eval
from .impacts import TOUCHDOWN_WINDOW, hybrid_invariant_gait, touchdown_at_end, touchdown_by_knee, touchdown_end
from .nonslip import NonslipZeroDynamics

__all__ = ["HZD_ORDER", "HZD_GAMMA", "SMOOTHING_GAMMAS", "regular_gaits", "make_invariant", "positions_invariant",
           "constraint_change", "end_at_touchdown"]



#: The gait of the HZD analysis: each fitted single-stance constraint re-fitted by Eq. 9 to its own curve at
#: this order and weight (the fit that the analysis was validated with, second session: order 9, gamma 3e-5).
#: validate fits its constraints for tracking, with as little smoothing as its closed loop allows (order 12,
#: gamma ``auto``, docs/validate.md); the closed-form zero dynamics need ``I(theta) = D_s[0,:] q'(theta)`` of one
#: sign, and hybrid invariance sets ``alpha_1`` from the impact, which bends the first ``1/M`` of the phase: on
#: the simulated walks validate's own constraints gave ``I(theta)`` sign changes at the start of single stance.
HZD_ORDER = 9
HZD_GAMMA = 3e-5

#: Larger Eq. 9 weights tried, in order, where a gait's zero dynamics are still singular (a necessary condition
#: of the analysis, not a choice of outcome).
SMOOTHING_GAMMAS = (1e-4, 3e-4, 1e-3)


def regular_gaits(phases, p: BipedParams, problems: list, *, gamma: float = HZD_GAMMA) -> list:
    """The HZD gaits of the fitted single-stance constraints (:data:`HZD_ORDER`, :data:`HZD_GAMMA`).

    Each non-slip gait of order above :data:`HZD_ORDER` is re-fitted by Eq. 9
    (:func:`slippipe.control.fit.fit_eq9`) to its own curve, same end points, at that order and ``gamma``
    (a lower-order gait is used as fitted); one whose zero dynamics are still singular
    (``I(theta)`` changes sign, model.md §4.1) gets the next of :data:`SMOOTHING_GAMMAS` that makes them
    regular. The largest change of each curve goes to ``problems``. Slip gaits (S3) are kept as fitted.
    """
    s = np.linspace(0.0, 1.0, 401)
    out = []
    for name, mode, gait in phases:
        if mode != "S1":
            out.append((name, mode, gait))
            continue
        curve = bezier_eval(gait.alpha, s)
        order = min(gait.order, HZD_ORDER)
        new = None
        first = (gamma,) if gait.order > HZD_ORDER or gamma != HZD_GAMMA else (None,)
        for g in first + tuple(x for x in SMOOTHING_GAMMAS if x > gamma):
            if g is None:  # a gait of order <= HZD_ORDER is used as fitted when its zero dynamics are regular
                try:
                    NonslipZeroDynamics(gait, p)
                except HzdError:
                    continue
                new = gait
                break
            cand = gait.replace(alpha=fit_eq9(s, curve, order=order, gamma=g).alpha)
            try:
                NonslipZeroDynamics(cand, p)
            except HzdError:
                continue
            new = cand
            break
        if new is None:
            out.append((name, mode, gait))  # the analysis reports the singularity
            continue
        if new is gait:
            out.append((name, mode, gait))
            continue
        change = float(np.max(np.abs(bezier_eval(new.alpha, s) - curve)))
        problems.append(f"hzd: gait {name!r}: re-fitted at order {order}, gamma {g:g} (largest change "
                        f"{math.degrees(change):.2f} deg)")
        out.append((name, mode, new))
    return out


def make_invariant(gait: Gait, p, *, previous, leading, mu, xdot_s=0.0, problems=None, trailing="free"):
    if gait.order < 3:
        raise HzdError(f"gait {gait.name!r}: order {gait.order} < 3 cannot be made invariant")
    gait = end_at_touchdown(gait, p, problems if problems is not None else [])
    new, info = hybrid_invariant_gait(gait.alpha, theta_minus=gait.theta_minus, p=p, mu=mu, previous=previous,
                                      previous_xdot_s=xdot_s, leading=leading, name=gait.name, trailing=trailing)
    change = float(np.max(np.abs(new.alpha[:, :2] - gait.alpha[:, :2])))
    return new, info, change


def positions_invariant(gait: Gait, q_plus: np.ndarray) -> tuple[Gait, float]:
    """``alpha_0 = H0 q+``, ``theta+ = c q+``, the fitted start slope ``h'(theta+)`` kept (alpha_1 moved with it).

    The velocity part of hybrid invariance is left to the six impulsive joint torques of the
    chain's impacts, which cancel ``eta2+`` for any ``alpha_1`` without changing ``xi2+``.
    Returns the gait and the largest change of ``alpha_0``, ``alpha_1`` (rad).
    """
    a = np.array(gait.alpha)
    M = gait.order
    theta_plus = float(gait.c @ np.asarray(q_plus, dtype=float)[:7])
    if abs(gait.theta_minus - theta_plus) < 1e-6 or np.sign(gait.theta_minus - theta_plus) != np.sign(
            gait.delta_theta):
        raise HzdError(f"gait {gait.name!r}: the pre-impact configuration gives theta+ = {theta_plus:.4f} rad, "
                       f"not before theta- = {gait.theta_minus:.4f} rad")
    slope = (a[:, 1] - a[:, 0]) * M / gait.delta_theta
    a[:, 0] = np.asarray(q_plus, dtype=float)[:7] @ H0.T
    a[:, 1] = a[:, 0] + slope * (gait.theta_minus - theta_plus) / M
    new = gait.replace(alpha=a, theta_plus=theta_plus)
    return new, float(np.max(np.abs(a[:, :2] - gait.alpha[:, :2])))


def constraint_change(fitted: Gait, new: Gait) -> float:
    """Largest output change (rad) between two constraints over the overlap of their theta ranges."""
    lo = max(min(fitted.theta_plus, fitted.theta_minus), min(new.theta_plus, new.theta_minus))
    hi = min(max(fitted.theta_plus, fitted.theta_minus), max(new.theta_plus, new.theta_minus))
    if hi <= lo:
        return float("inf")
    th = np.linspace(lo, hi, 60)
    return float(np.max(np.abs(new.outputs(th) - fitted.outputs(th))))


def end_at_touchdown(gait: Gait, p, problems):
    """End the gait at the model's heel strike.

    At the model's first touchdown when it is within :data:`~slippipe.hzd.impacts.TOUCHDOWN_WINDOW` of the fitted end
    (the recorded strike); else at the fitted end with the swing leg moved so that the foot touches
    (:func:`~slippipe.hzd.impacts.touchdown_at_end`, clearances up to
    :data:`~slippipe.hzd.impacts.TOUCHDOWN_MAX_CLEARANCE_M`): a touchdown further away comes from a clearance error
    of a few mm (filtered kinematics, the fitted foot circle) while the foot lands slowly, and moving the end there
    extrapolates the fitted curve (measured on the simulated walks, docs/hzd.md "The heel strike at the recorded
    end"); else at the model's first touchdown, or with the swing knee shifted so that it touches down.
    """
    td = touchdown_end(gait, p)
    near = td is not None and abs(td - gait.theta_minus) <= TOUCHDOWN_WINDOW * abs(gait.delta_theta)
    at_end = None if near else touchdown_at_end(gait, p)
    if at_end is not None:
        moved, shift, clearance = at_end
        if abs(clearance) > 1e-9:
            problems.append(f"hzd: gait {gait.name!r}: the model's swing foot is {1e3 * clearance:+.1f} mm from the floor "
                            f"at the recorded heel strike; swing hip, knee, ankle ends shifted by "
                            f"{', '.join(f'{v:+.4f}' for v in shift)} rad to touch down there")
        return moved
    if td is None:
        moved = touchdown_by_knee(gait, p)
        if moved is None:
            raise HzdError(f"gait {gait.name!r}: the model's swing foot does not reach the floor near the end of the "
                           "phase; no heel strike to map")
        gait, shift = moved
        problems.append(f"hzd: gait {gait.name!r}: the model's swing foot misses the floor; swing-knee end "
                        f"shifted by {shift:+.4f} rad to touch down at theta- = {gait.theta_minus:.4f} rad")
        return gait
    if abs(td - gait.theta_minus) > 1e-12:
        problems.append(f"hzd: gait {gait.name!r} ends at the model's touchdown theta- = {td:.4f} rad "
                        f"(fitted {gait.theta_minus:.4f} rad)")
        gait = gait.restrict(td)
    return gait
