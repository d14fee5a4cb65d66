"""The recovery chain of a trial's recorded slip, built from its fitted phases (model.md §4.4).

:func:`recovery_chain` maps the recorded phases onto a :class:`~slippipe.hzd.chain.RecoveryChain`, in
named steps:

1. :func:`slip_friction`: the slip's kinetic friction (measured median ``|RCOF|`` or the parameter);
2. :func:`force_check_policy`: whether the chain's force checks decide the verdict (validate's model
   ``F_n`` error on the recorded motion against ``grf_tolerance_bw``);
3. :func:`recorded_entry`: a slip that began in double stance (S4) enters the chain at its toe-off state;
4. :func:`continuation_and_recovery`: the S1 that continues the slip's stance, and the recovery gait
   (the normal gait where no recovery step is recorded);
5. :func:`invariant_chain_gaits`: the hybrid-invariant construction of the chain's gaits (``invariant``);
6. :func:`recovery_double_stance`: the recovery touchdown through the double stance recorded before it;
7. :func:`chain_description`: the chain in one line (``chain_info["chain"]``).

A trial whose slip the chain does not describe raises :class:`NotApplicable` (the reason is in the problems).
"""

from __future__ import annotations

import numpy as np

from .. import model as _m
from ..model import RELABEL_MATRIX, BipedParams
from .chain import RecoveryChain
from .construction import end_at_touchdown, make_invariant, positions_invariant
from .gait import Gait
from .trial_model import double_stance_before, double_stance_exit, recorded_phases

__all__ = ["NotApplicable", "recovery_chain"]

#: Without a recorded recovery step (the trial ends, or the walker fell and was caught) the chain asks
#: whether the normal gait would have recovered: the recovery gait is the normal one.
NO_RECOVERY_STEP = "the recording has no recovery step after the slip (the trial ends or the walker falls)"


class NotApplicable(Exception):
    """The recovery chain does not describe this trial's slip (reason already in the problems)."""


def recovery_chain(phases, i_s, s1, normal, p: BipedParams, params, *, constraints, mu_slip_measured, grf_error_bw,
                   problems, double_stances=None, periodic=None, ds_law=None):
    """The recovery chain of the trial's recorded slip: gaits, entry, friction and force-check policy.

    ``double_stances`` (``{"normal": DoubleStance}``, the map through the recorded double stance) also
    sends the recovery touchdown through the double stance recorded before the recovery gait, if any.

    Returns
    -------
    (RecoveryChain, dict)
        The chain and its ``chain_info`` (friction source, force-check policy, entry, chain description).

    Raises
    ------
    NotApplicable
        The chain does not describe the recorded slip.
    """
    info: dict = {}
    mu_slip = slip_friction(params, mu_slip_measured, problems, info)
    grf_checks = force_check_policy(params, grf_error_bw, info)
    slip, entry = recorded_entry(phases, i_s, p, constraints, problems, info)
    slip_sign = 1.0 if entry is None or entry[2] > 0 else -1.0
    after = steps_after(phases, [i for i in s1 if i > i_s], problems)
    continuation, rec_g, recovery_is_normal = continuation_and_recovery(phases, after, slip, normal, problems, info)
    rec_fitted = rec_g
    slip, continuation, rec_g = invariant_chain_gaits(params, p, normal, slip, continuation, rec_g, entry=entry,
                                                      mu_slip=mu_slip, problems=problems)
    rec_g, double_stances, ds_rec = recovery_double_stance(double_stances, constraints, rec_fitted, rec_g, p,
                                                           recovery_is_normal=recovery_is_normal, problems=problems)
    chain = RecoveryChain(normal, slip, rec_g, p, mu_slip=mu_slip, mu_floor=params.mu_floor,
                          mu_slip_static=params.mu_slip_static, trailing=params.trailing, entry=entry,
                          continuation=continuation, grf_checks=grf_checks, slip_sign=slip_sign,
                          double_stances=double_stances, ds_law=ds_law,
                          periodic=periodic if double_stances is not None else None)
    info["chain"] = chain_description(normal, slip, continuation, rec_g, entry=entry, ds_rec=ds_rec,
                                      double_stances=double_stances)
    return chain, info


def slip_friction(params, mu_slip_measured: float | None, problems: list, info: dict) -> float:
    """Kinetic friction of the slip: the measured one (``mu_slip_source = "measured"``) if any, else ``mu_slip``."""
    mu_slip = params.mu_slip
    info["mu_slip_source"] = "param"
    if params.mu_slip_source == "measured":
        if mu_slip_measured is not None and np.isfinite(mu_slip_measured):
            mu_slip = float(mu_slip_measured)
            info["mu_slip_source"] = "measured |RCOF| of the sliding foot during the recorded slip (median)"
        else:
            problems.append(f"hzd: no measured friction of the slip (/slips, /kinetics); mu_slip = {mu_slip:g} "
                            "(parameter)")
    info["mu_slip"] = mu_slip
    return mu_slip


def force_check_policy(params, grf_error_bw: float | None, info: dict) -> bool:
    """Force checks decide the verdict only when the model's ``F_n`` on the recorded motion is accurate enough."""
    grf_checks = True
    if grf_error_bw is not None and np.isfinite(grf_error_bw) and grf_error_bw > params.grf_tolerance_bw:
        grf_checks = False
        info["grf_note"] = (f"the model's F_n on the recorded motion is off by {grf_error_bw:.3g} BW RMS "
                            f"(> grf_tolerance_bw = {params.grf_tolerance_bw:g}), so the chain's force checks "
                            "(F_n > 0, friction cone, stick test) are reported in the phase messages but do not "
                            "decide the verdict")
    info["grf_checked"] = grf_checks
    return grf_checks


def recorded_entry(phases, i_s, p: BipedParams, constraints, problems: list, info: dict):
    """The slip gait and, for a slip that began in double stance (S4), its S3 entry ``(theta+, thetadot, xdot_s)``.

    S4 is fully actuated (no zero dynamics): the chain starts at the toe-off state of the fitted S4
    constraints (identity map, then the sliding foot becomes the stance foot, Eq. 8), and the slip gait's
    ``alpha_0``, ``theta+`` are set from it. Without a recorded S4 before the slip the entry is None.

    Raises
    ------
    NotApplicable
        The double stance gives no exit state, has no slip (S2), or the foot does not slide at toe-off.
    """
    slip = phases[i_s][2]
    names = [n for n, _ in recorded_phases(constraints)] if constraints is not None else []
    slip_name = phases[i_s][0]
    prev_name = names[names.index(slip_name) - 1] if slip_name in names and names.index(slip_name) > 0 else None
    prev_kind = str(constraints.items[prev_name].attrs.get("kind", prev_name.split("_")[0])) if prev_name else ""
    if prev_kind not in ("S2", "S4"):
        return slip, None
    ex = double_stance_exit(constraints.items[prev_name])
    if ex is None:
        problems.append(f"hzd: the slip single stance {slip_name} follows the double stance {prev_name}, whose "
                        "constraints give no exit state; no recovery verdict")
        raise NotApplicable
    if prev_kind == "S2":
        problems.append(f"hzd: the slip single stance {slip_name} follows a double stance without slip "
                        f"({prev_name}); the slip start is not recorded as a slip impact; no recovery verdict")
        raise NotApplicable
    q9 = np.zeros(9)
    qd9 = np.zeros(9)
    q9[:7], qd9[:7] = ex
    # toe-off of the trailing (sticking) stance foot: identity map, then the sliding foot is the stance (Eq. 8)
    qn, qdn = _m.relabel(q9, qd9, p)
    gap = float(np.max(np.abs(qn[:7] - slip.q(slip.theta_plus))))
    slip, change = positions_invariant(slip, qn[:7])
    thd = float(slip.c @ qdn[:7])
    xd = float(qdn[7])
    entry = (slip.theta_plus, thd, xd)
    info["entry"] = (f"recorded double-stance slip {prev_name} (S4, fully actuated: no zero dynamics) -> toe-off "
                     f"-> {slip_name}: S3 entry thetadot = {thd:.4g} rad/s, xdot_s = {xd:.4g} m/s")
    problems.append(f"hzd: the recorded slip starts in double stance ({prev_name}); the chain starts at its "
                    f"toe-off state (thetadot = {thd:.4g} rad/s, xdot_s = {xd:.4g} m/s; {slip_name} start "
                    f"{gap:.3g} rad away, alpha_0 moved by {change:.3g} rad)")
    if xd == 0.0 or not np.isfinite(xd):
        problems.append(f"hzd: the foot does not slide at the toe-off of {prev_name}; no recovery verdict")
        raise NotApplicable
    return slip, entry


def steps_after(phases, after: list, problems: list) -> list:
    """The recorded single stances after the slip that are steps: up to the first over which theta does not increase.

    A stance whose fitted ``theta-`` is not beyond its ``theta+`` is not a step of the walker: after a fall
    the body collapses over the stance foot (sub-sim04: S1_10 from 1.550 to 1.539 rad, the trunk near the
    horizontal) and theta is no phase variable there. That stance and the ones after it are left out, so the
    chain tries the normal gait as the recovery step (:func:`continuation_and_recovery`), as for a slip with no
    recorded step after it.
    """
    steps = []
    for i in after:
        name, _, g = phases[i]
        if not g.theta_minus > g.theta_plus:
            problems.append(f"hzd: {name} after the slip is not a step (theta from {g.theta_plus:.4g} to "
                            f"{g.theta_minus:.4g} rad does not increase: the walker has fallen); it is not the "
                            "recovery step")
            break
        steps.append(i)
    return steps


def continuation_and_recovery(phases, after: list, slip: Gait, normal: Gait, problems: list, info: dict):
    """The S1 that continues the slip's stance leg (recorded S3 -> S1 without a touchdown) and the recovery gait.

    ``after`` are the indices of the single stances (S1) after the slip. The continuation starts at the
    slip's ``theta-`` with the slip's outputs there (the junction: both fits share the sample). Without a
    recorded recovery step the recovery gait is the normal gait (:data:`NO_RECOVERY_STEP`).

    Returns
    -------
    (Gait or None, Gait, bool)
        The continuation, the recovery gait, and whether the recovery gait is the normal one.
    """
    continuation = None
    rec_g = phases[after[0]][2] if after else normal
    recovery_is_normal = not after
    if after and abs(rec_g.theta_plus - slip.theta_minus) < 1e-6:
        cont = rec_g.replace(theta_plus=slip.theta_minus)
        a = np.array(cont.alpha)
        a[:, 0] = slip.outputs(slip.theta_minus)  # the junction: the same position (fits share the sample)
        continuation = cont.replace(alpha=a)
        problems.append(f"hzd: {slip.name} stops slipping and continues as {rec_g.name} on the same leg "
                        f"(junction {float(np.max(np.abs(a[:, 0] - rec_g.alpha[:, 0]))):.3g} rad apart)")
        rec_g = phases[after[1]][2] if len(after) > 1 else normal
        recovery_is_normal = len(after) < 2
    if recovery_is_normal:
        problems.append(f"hzd: {NO_RECOVERY_STEP}; the recovery chain tries the normal gait {normal.name!r} as the "
                        "recovery step (a prediction of the model, not a recorded step)")
        info["recovery_gait"] = "normal (no recovery step recorded)"
    return continuation, rec_g, recovery_is_normal


def invariant_chain_gaits(params, p: BipedParams, normal: Gait, slip: Gait, continuation: Gait | None, rec_g: Gait,
                          *, entry, mu_slip: float, problems: list):
    """The chain's gaits with the hybrid-invariant construction of ``params.invariant``.

    ``"make"``: the slip gait made invariant for the slip impact (unless it starts at a recorded entry),
    the stance before the recovery touchdown ended at the model's touchdown, the recovery gait made
    invariant for it. ``"positions"``: the same with ``alpha_0``, ``theta+`` set from the pre-impact
    configuration. ``"check"``: the gaits as they are.

    Returns
    -------
    (Gait, Gait or None, Gait)
        Slip gait, continuation, recovery gait.
    """
    last = continuation if continuation is not None else slip
    if params.invariant == "make":
        if entry is None:
            slip, _, _ = make_invariant(slip, p, previous=normal, leading="slide", mu=mu_slip, problems=problems,
                                        trailing=params.trailing)
            last = slip if continuation is None else last
        if continuation is not None:
            continuation = end_at_touchdown(continuation, p, problems)
            last = continuation
        elif entry is not None:
            slip = end_at_touchdown(slip, p, problems)
            last = slip
        rec_g, _, _ = make_invariant(rec_g, p, previous=last, leading="stick", mu=params.mu_floor,
                                     problems=problems, trailing=params.trailing)
    elif params.invariant == "positions":
        if entry is None:
            slip = positions_invariant(slip, RELABEL_MATRIX @ normal.q(normal.theta_minus))[0]
        if continuation is not None:
            continuation = end_at_touchdown(continuation, p, problems)
            last = continuation
        else:
            slip = end_at_touchdown(slip, p, problems)
            last = slip
        rec_g = end_at_touchdown(rec_g, p, problems)
        rec_g, change = positions_invariant(rec_g, RELABEL_MATRIX @ last.q(last.theta_minus))
        problems.append(f"hzd: gait {rec_g.name!r}: alpha_0, theta+ set from the recovery touchdown "
                        f"(changed by up to {change:.3g} rad)")
    return slip, continuation, rec_g


def recovery_double_stance(double_stances, constraints, rec_fitted: Gait, rec_g: Gait, p: BipedParams, *,
                           recovery_is_normal: bool, problems: list):
    """The recovery touchdown through the double stance recorded before the recovery gait, if any.

    Only with the map through the recorded double stance (``double_stances`` given). The recovery gait
    (``rec_fitted``, as fitted) then starts at the double stance's recorded exit.

    Returns
    -------
    (Gait, dict or None, DoubleStance or None)
        The recovery gait, the chain's ``double_stances`` (with ``"recovery"``), the recovery double stance.
    """
    ds_rec = None
    if double_stances is None:
        return rec_g, None, None
    double_stances = dict(double_stances)
    ds_rec = (double_stances.get("normal") if recovery_is_normal
              else double_stance_before(constraints, rec_fitted.name))
    if ds_rec is not None:
        # the recovery touchdown goes through the recorded double stance: the gait starts at its exit
        rec_g, change = positions_invariant(end_at_touchdown(rec_fitted, p, problems), ds_rec.exit_state[0])
        double_stances["recovery"] = ds_rec
        problems.append(f"hzd: gait {rec_g.name!r}: the recovery touchdown goes through the recorded double "
                        f"stance {ds_rec.name}; alpha_0, theta+ set from its exit (changed by up to "
                        f"{change:.3g} rad)")
    return rec_g, double_stances, ds_rec


def chain_description(normal: Gait, slip: Gait, continuation: Gait | None, rec_g: Gait, *, entry, ds_rec,
                      double_stances) -> str:
    """The chain's phases in one line (``S1 normal -> slip impact -> S3 slip -> ...``)."""
    return " -> ".join(
        (["S1 " + normal.name + " -> S4 (recorded) -> toe-off"] if entry is not None
         else ["S1 " + normal.name, "slip impact"])
        + ["S3 " + slip.name] + (["S1 " + continuation.name] if continuation is not None else [])
        + ["recovery touchdown" + (f" -> S2 {ds_rec.name} (recorded)" if ds_rec is not None else ""),
           "S1 " + rec_g.name,
           "touchdown" + (f" -> S2 {double_stances['normal'].name} (recorded)" if double_stances else ""),
           "S1 " + normal.name])
