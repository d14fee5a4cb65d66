"""The recovery verdict of a slide that stops within the double stance: the normal gait decides (issue 26, "say which").

The events stage makes an S3/S4 phase only from a forward heel slide of ``min_distance_m`` (3 cm by default,
``/slips`` attr ``params``); shorter slides are kept in ``/slips`` as their class (``microslip``: 1-3 cm) with
``model_phase`` False. On the simulated batteries these slides begin at the heel strike and end 20-50 ms after
the trailing toe-off: they happen in the double stance, which the model has no zero dynamics for (both
feet down, six joint torques: fully actuated), so the single stance after them is a step of the normal gait.
The same holds for a model slip (3 cm or more) that stops within its double stance: an S4 phase with no S3 after
it (2 of the 41 slips of the 2026-12-25 battery), which the recovery chain (entered at an S3) does not cover.

:func:`microslip_recovery` then gives the recovery verdict from the normal gait's map through the double stance
(:mod:`.double_stance`): the recorded angular momentum about the stance contact at the end of the slid double
stance (validate's ``xi2_end_rec``) starts the normal gait's single stance at the recorded toe-off ``theta``;
``success`` when that step reaches the heel strike with ``zeta-`` inside the invariant region of the stable
fixed point, ``failure`` when it falls back or ends outside it. No verdict (and the reason in the problems) when
the normal gait has no stable admissible orbit, the slide did not start in a recorded double stance, no slide is a
forward one at the strike, or the recording slides on after it by the slip class (10 cm): on the falls of the
2026-12-25 battery a 1.3-3.0 cm microslip at the strike was followed by the stance foot sliding back 16-24 cm as
the subject collapsed (the simulated subject's strength gave out), which the normal gait cannot have.
"""

from __future__ import annotations

import numpy as np

from ..trial import Group
from .chain import RecoveryResult
from .gait import HzdError
from .nonslip import NonslipZeroDynamics
from .trial_model import double_stance_exit, recorded_phases

__all__ = ["microslip_recovery", "MICROSLIP_CHAIN", "DS_SLIP_CHAIN"]

#: ``chain_info["chain"]`` (``/hzd`` attr ``recovery_chain``) of a verdict decided by the normal gait.
MICROSLIP_CHAIN = "microslip: normal gait (no model slip phase)"
#: The same for a model slip that stopped within its double stance (an S4 with no S3 after it).
DS_SLIP_CHAIN = "double-stance slip: normal gait (S4, no S3)"
#: Slack on the slide onset against the recorded double stance's start, s (the strike is found at the mocap rate).
ONSET_SLACK_S = 0.02


def _columns(node) -> dict:
    """The columns of a table node: a :class:`~slippipe.trial.Table` or a group of channels (as read back)."""
    cols = getattr(node, "columns", None)
    if cols is None:
        cols = {k: v.data for k, v in node.items.items()}
    return {k: np.asarray(v) for k, v in cols.items()}


def _slides(slips, *, model_slips: bool = False) -> list[dict]:
    """The ``/slips`` rows that reach the first class threshold (1 cm by default): not the model slips, unless
    ``model_slips`` (a row's ``"model"`` says which it is)."""
    col = _columns(slips) if slips is not None else {}
    n = len(col.get("distance_m", ()))
    if not n:
        return []
    t0 = float(np.asarray(slips.attrs.get("class_thresholds_m", [0.01]), dtype=float).reshape(-1)[0])
    model = np.asarray(col.get("model_phase", np.zeros(n, bool)), dtype=bool)
    classes = col.get("class", np.full(n, ""))
    phases = col.get("phase", np.full(n, "strike"))   # files written before the column held the strike's slides
    out = []
    for i in range(n):
        d = float(col["distance_m"][i])
        if (model_slips or not model[i]) and np.isfinite(d) and abs(d) >= t0:
            out.append({"side": str(col["side"][i]), "onset_s": float(col["onset_s"][i]),
                        "end_s": float(col["end_s"][i]), "distance_m": d, "class": str(classes[i]),
                        "phase": str(phases[i]), "model": bool(model[i])})
    return out


def _describe(s: dict) -> str:
    return f"the {s['side']} foot {100 * s['distance_m']:+.1f} cm in {s['phase']} at {s['onset_s']:.2f} s"


def _slid_double_stance(model: Group, onset_s: float, kind: str = "S2"):
    """``(name, xi2_start_rec, xi2_end_rec)`` of the recorded double stance of ``kind`` (S2, or the slip's S4) in
    which the slide began, or None."""
    if "phases" not in model:
        return None
    col = _columns(model["phases"])
    if "xi2_end_rec" not in col:
        return None
    for k in range(col["name"].size):
        if str(col["kind"][k]) != kind:
            continue
        a, b = float(col["t_start_recorded"][k]), float(col["t_end_recorded"][k])
        if a - ONSET_SLACK_S <= onset_s < b:
            return str(col["name"][k]), float(col["xi2_start_rec"][k]), float(col["xi2_end_rec"][k])
    return None


def microslip_recovery(result, model: Group, slips, p, problems: list) -> tuple[RecoveryResult, str] | None:
    """The recovery verdict of a trial whose slides are all under the model-slip threshold (module docstring).

    Parameters
    ----------
    result : HzdResult
        The trial's analysis (its periodic map and ``gait_record["analysed"]``, the normal gait).
    model : Group
        ``/model`` (``phases`` with validate's ``xi2_*_rec``, ``constraints``).
    slips : Table or None
        ``/slips``.
    p : BipedParams
    problems : list
        Appended with the reason where no verdict is given.

    Returns
    -------
    (RecoveryResult, str) or None
        The verdict and the chain's one-line description; None where the trial has a model slip phase, no slide of
        the first class threshold, or no verdict can be given (reason in ``problems``).
    """
    kinds = [k for _, k in recorded_phases(model["constraints"])]
    if result.recovery is not None or "S3" in kinds:
        return None
    s4_only = "S4" in kinds            # a model slip that stopped within its double stance: no S3 after it
    slides = _slides(slips, model_slips=s4_only)
    if not slides:
        return None
    limit = float((slips.attrs.get("params") or {}).get("min_distance_m", 0.03))
    at_strike = [s for s in slides if s["phase"] == "strike" and s["distance_m"] > 0 and s["model"] == s4_only]
    if not at_strike:
        problems.append(f"hzd: no recovery verdict: {_describe(max(slides, key=lambda s: abs(s['distance_m'])))}: "
                        "the model's slips are forward heel slides from the strike, and its normal gait has no "
                        "sliding foot")
        return None
    sl = max(at_strike, key=lambda s: s["distance_m"])
    if s4_only:
        what = (f"the {sl['side']} foot slid {100 * sl['distance_m']:+.1f} cm at the strike ({sl['class'] or 'slide'}), "
                "a model slip that stopped within its double stance (S4, no S3 after it)")
    else:
        what = (f"the {sl['side']} foot slid {100 * sl['distance_m']:+.1f} cm at the strike "
                f"({sl['class'] or 'slide'}, under the {100 * limit:g} cm model-slip threshold of the events stage: "
                "no S3/S4 phase)")
    # a slide of the slip class after it (on the battery's falls: the collapsing stance foot sliding back 16-24 cm,
    # then the slides in the harness) is something the normal gait does not have: it cannot decide the trial
    t_slip = float(np.asarray(slips.attrs.get("class_thresholds_m", [0.01, 0.03, 0.10]), dtype=float).reshape(-1)[-1])
    later = [s for s in slides if s is not sl and abs(s["distance_m"]) >= t_slip
             and s["onset_s"] >= sl["onset_s"] - ONSET_SLACK_S]
    if later:
        problems.append(f"hzd: no recovery verdict: {what}; the recording then slides where the model has no phase "
                        f"for it ({'; '.join(_describe(s) for s in later[:4])}: the model's slips are forward heel "
                        "slides from the strike), so the normal gait does not decide")
        return None
    v = result.verdict()
    gait = (result.gait_record or {}).get("analysed")
    per = result.periodic
    if v.verdict != "stable" or gait is None or per.model != "double stance":
        problems.append(f"hzd: no recovery verdict: {what}; the normal gait decides a slide that stops within "
                        f"the double stance, and its periodic map has no stable admissible orbit (verdict "
                        f"{v.verdict!r})")
        return None
    ds = _slid_double_stance(model, sl["onset_s"], "S4" if s4_only else "S2")
    if ds is None or not np.isfinite(ds[2]):
        problems.append(f"hzd: no recovery verdict: {what}; it did not start in a recorded double stance "
                        f"({'S4' if s4_only else 'S2'}) with validate's xi2 (the normal gait decides only a slide "
                        "within the double stance)")
        return None
    name, xi2_in, xi2_e = ds
    exit_state = double_stance_exit(model["constraints"].items[name]) if name in model["constraints"] else None
    theta_e = float(gait.c @ exit_state[0]) if exit_state is not None else float(per.theta_start)
    lo, hi = sorted((gait.theta_plus, gait.theta_minus))
    theta_e = min(max(theta_e, lo), hi)  # the recorded toe-off on the normal gait's range
    sign = float(np.sign(per.fixed_point_xi2))
    try:
        zd = NonslipZeroDynamics(gait, p)
        done, _, z_end = zd.phase_end(0.5 * xi2_e**2, theta_e) if np.sign(xi2_e) == sign else (False, 0.0, 0.0)
    except HzdError as e:
        problems.append(f"hzd: no recovery verdict: {what}; the normal gait's single stance failed: {e}")
        return None
    zmin, zmax = float(per.invariant_region_zeta_min), float(per.invariant_region_zeta_max)
    head = (f"{what} in the double stance {name} (fully actuated in the model: no zero dynamics), so the step "
            f"after it is the normal gait's: from the recorded toe-off xi2 = {xi2_e:.4g} kg*m^2/s at theta = "
            f"{theta_e:.3f} rad its single stance ")
    if not done:
        ok, event = False, "fall_back"
        msg = head + "falls back before the heel strike"
        z_end = float("nan")
    else:
        ok = bool(zmin <= z_end <= zmax)
        event = "" if ok else "outside_region"
        msg = head + (f"reaches the heel strike with zeta- = {z_end:.4g} kg^2*m^4/s^2, "
                      f"{'inside' if ok else 'outside'} the invariant region [{zmin:.4g}, {zmax:.4g}] of its stable "
                      f"fixed point (xi2* = {per.fixed_point_xi2:.4g} kg*m^2/s)")
    xi2_final = sign * float(np.sqrt(2.0 * z_end)) if done else float("nan")
    rec = RecoveryResult(success=ok, verdict="success" if ok else "failure", failure_phase="" if ok else "normal",
                         failure_event=event, message=msg, xi2_minus=float(xi2_in), beta_b=0.0, xi2_final=xi2_final,
                         zeta_final=float(z_end), phases=())
    return rec, f"{DS_SLIP_CHAIN if s4_only else MICROSLIP_CHAIN}: {name} -> {gait.name}"
