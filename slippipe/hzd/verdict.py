"""The verdict on a trial's periodic walking orbit: one word and one plain sentence (issue 22).

``periodic_verdict(per, recorded_step_time_s=...)`` is exactly one of

- ``"not analysable"``: no periodic map was computed (no touchdown, invalid heel strike, singular
  zero dynamics, ...); ``per`` is None or carries the reason;
- ``"no fixed point"``: the map was computed and has no fixed point in the range searched;
- ``"inadmissible"``: a fixed point exists, but its periodic orbit is not a walk the model can make
  (rules below); whether it is stable does not matter then;
- ``"stable"`` / ``"unstable"``: an admissible fixed point with ``|multiplier| < 1`` / ``>= 1``.

Admissibility of the fixed point's orbit (:func:`admissibility`), each rule on its own:

1. **contact**: the single stance of the orbit needs ``F_n > 0`` at every sample (the model's normal
   force on the constraints, :meth:`.nonslip.NonslipZeroDynamics.ground_reaction`); ``F_n <= 0`` anywhere
   means the stance foot would have to pull on the floor. (The double stance of the map through the
   recorded double stance keeps both feet in their cones by construction: its torque law is constrained.)
2. **friction**: ``|F_x| / F_n <= mu`` at every sample with ``F_n > 0``, ``mu`` the friction coefficient
   the map assumed (``PoincareResult.friction_mu``: the dry floor's static coefficient, 0.8 by default).
3. **step time**: the orbit's step (single stance, plus the double stance for the map through it) takes
   between ``1 / STEP_TIME_FACTOR`` and ``STEP_TIME_FACTOR`` times the recorded step of the same gait
   (heel strike to heel strike: the recorded double stance before it plus its single stance). A
   periodic orbit twice as slow or twice as fast as the walk it was fitted to is not that walk's gait
   (steady human walking varies its step time by well under 20 % within a trial). Not applied when the
   recorded step time is unknown (NaN); the reason then says so.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .poincare import PoincareResult

__all__ = ["VERDICTS", "STEP_TIME_FACTOR", "PeriodicVerdict", "admissibility", "impact_balance",
           "periodic_verdict"]

#: Every value of the ``/hzd`` attribute ``verdict``.
VERDICTS = ("stable", "unstable", "no fixed point", "inadmissible", "not analysable")

_TREND = re.compile(r"= ([0-9.]+)-([0-9.]+) where the step completes")


#: Largest factor between the orbit's step time and the recorded one for an admissible orbit (rule 3).
STEP_TIME_FACTOR = 2.0


@dataclass(frozen=True)
class PeriodicVerdict:
    """``verdict`` (one of :data:`VERDICTS`), ``reason`` (one sentence) and the admissibility checks.

    Attributes
    ----------
    verdict : str
    reason : str
    admissible : bool or None
        None where there is no fixed point to judge.
    violations : tuple of str
        The admissibility rules the orbit breaks (``"contact"``, ``"friction"``, ``"step time"``).
    step_time_ratio : float
        Orbit step time / recorded step time (NaN if either is unknown).
    """

    verdict: str
    reason: str
    admissible: bool | None = None
    violations: tuple = ()
    step_time_ratio: float = float("nan")


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def impact_balance(per: PoincareResult) -> str:
    """Where the impact map's step loses or gains ``xi2``, per phase: a clause for the verdict's sentence.

    The heel strike keeps ``|delta|`` of ``xi2``; the single stance maps ``zeta+`` to ``(zeta+ - V-) / F-``
    (model.md §4.1), so it keeps ``sqrt((zeta+ - V-) / (F- zeta+))`` of it. Both are given at the slowest step
    that completes (``zeta+ = V_max``, when the barrier is positive) and for fast steps (``1 / sqrt(F-)``: gravity's
    work negligible), with the step's ratio ``|xi2-'| / |xi2-|`` at each. "" when the numbers are not finite.
    """
    d, F, V, Vmax = (float(x) for x in (per.delta, per.F_minus, per.V_minus, per.V_max))
    if not all(map(_finite, (d, F, V, Vmax))) or F <= 0 or d == 0:
        return ""
    fast = 1.0 / math.sqrt(F)
    text = (f"; per phase: the heel strike keeps {100 * abs(d):.1f} % of xi2, the single stance "
            f"{100 * fast:.1f} % for fast steps (step ratio {abs(d) * fast:.3f})")
    if Vmax > 0 and Vmax > V:
        slow = math.sqrt((Vmax - V) / (F * Vmax))
        text += (f" and {100 * slow:.1f} % at the slowest step that passes the barrier (zeta+ = V_max = {Vmax:.4g}; "
                 f"step ratio {abs(d) * slow:.3f})")
    return text


def admissibility(per: PoincareResult, recorded_step_time_s: float = float("nan")) -> tuple[tuple, list, float]:
    """The admissibility rules (module docstring) on an existing fixed point.

    Returns
    -------
    violations : tuple of str
        Broken rules, in the order contact, friction, step time.
    clauses : list of str
        One clause per broken rule, for the verdict's sentence.
    step_time_ratio : float
        ``per.step_time / recorded_step_time_s`` (NaN if unknown).
    """
    violations, clauses = [], []
    fn_min = float(per.min_fn)
    if not _finite(fn_min) or fn_min <= 0.0:
        violations.append("contact")
        clauses.append("its single stance needs a normal force F_n <= 0 (the stance foot would have to pull on "
                       "the floor)")
    ratio = float(per.max_friction_ratio)
    mu = float(per.friction_mu)
    if not _finite(ratio) or not _finite(mu) or ratio > mu:
        violations.append("friction")
        clauses.append(f"its single stance needs more friction than the floor's mu = {mu:g} assumed"
                       if _finite(mu) else "its single stance's friction could not be checked")
    t_ratio = float("nan")
    if _finite(recorded_step_time_s) and recorded_step_time_s > 0 and _finite(per.step_time):
        t_ratio = float(per.step_time) / float(recorded_step_time_s)
        if not (1.0 / STEP_TIME_FACTOR <= t_ratio <= STEP_TIME_FACTOR):
            violations.append("step time")
            clauses.append(f"its step takes {per.step_time:.2f} s against the recorded {recorded_step_time_s:.2f} s "
                           f"(more than a factor {STEP_TIME_FACTOR:g} apart)")
    elif not _finite(per.step_time):
        violations.append("step time")
        clauses.append("its step time could not be computed")
    return tuple(violations), clauses, t_ratio


def periodic_verdict(per: PoincareResult | None, *, recorded_step_time_s: float = float("nan"),
                     analysed: bool = True, why: str = "") -> PeriodicVerdict:
    """The verdict on the periodic walking orbit of a map (:func:`_verdict`), its reason saying whether the map's
    double stance was pinned by measured forces (``PoincareResult.double_stance_note``)."""
    v = _verdict(per, recorded_step_time_s=recorded_step_time_s, analysed=analysed, why=why)
    if analysed and per is not None and per.model == "double stance" and per.double_stance_note:
        note = per.double_stance_note.split(": ", 1)[-1]
        v = PeriodicVerdict(v.verdict, f"{v.reason.rstrip('.')} (double stance {per.double_stance}: {note}).",
                            v.admissible, v.violations, v.step_time_ratio)
    return v


def _verdict(per: PoincareResult | None, *, recorded_step_time_s: float = float("nan"),
             analysed: bool = True, why: str = "") -> PeriodicVerdict:
    """The verdict on the periodic walking orbit of a map (module docstring for the rules).

    Parameters
    ----------
    per : PoincareResult or None
        The map of the normal gait (None: no map).
    recorded_step_time_s : float, default NaN
        Recorded heel-strike-to-heel-strike time of the analysed gait, s.
    analysed : bool, default True
        False when the analysis did not compute a map (``per`` is then the result object of a failed analysis,
        whose numbers are not read): the verdict is ``not analysable`` with ``why``.
    why : str, default ""
        Why no map was computed (``analysed = False``).

    Returns
    -------
    PeriodicVerdict
    """
    name = "the map through the recorded double stance" if per is not None and per.model == "double stance" \
        else "the impact map (Eq. 35-37)"
    if per is None or not analysed:
        text = (why or (per.message if per is not None else "")).strip().rstrip(".")
        parts = text.split("; gait ")
        if len(parts) > 1:  # one reason per single stance tried: the first, and how many more
            text = f"{parts[0]} (and {len(parts) - 1} more single stance{'s' if len(parts) > 2 else ''} tried, " \
                   "all refused)"
        return PeriodicVerdict("not analysable", "No periodic map could be computed for this trial's gait"
                               + (f": {text}." if text else "."))
    if not per.exists:
        if per.model == "double stance":
            m = _TREND.search(per.message or "")
            trend = ""
            if m and float(m.group(2)) < 1.0:
                trend = ": every step that completes ends with less angular momentum than it began with"
            elif m and float(m.group(1)) > 1.0:
                trend = ": every step that completes ends with more angular momentum than it began with"
            share = re.search(r"per phase at \|xi2-\| = ([0-9.eE+-]+): ([^;]*)", per.message or "")
            where = (f" (at |xi2-| = {share.group(1)} kg*m^2/s {share.group(2)})" if share else "")
            none = re.search(r"no step completes: ([^;]*)", per.message or "")
            where += f": no step completes ({none.group(1)})" if none else ""
            return PeriodicVerdict("no fixed point", f"The periodic map ({name}) has no fixed point in the range "
                                   f"searched{trend}{where}, so the fitted gait is not a periodic walk of the model.")
        return PeriodicVerdict("no fixed point", f"The periodic map ({name}) has no fixed point whose step completes "
                               f"(zeta* <= 0 or below the potential barrier){impact_balance(per)}, so the fitted gait "
                               "is not a periodic walk of the model.")
    violations, clauses, t_ratio = admissibility(per, recorded_step_time_s)
    if violations:
        return PeriodicVerdict("inadmissible", f"The periodic map ({name}) has a fixed point, but the orbit is not "
                               "a walk the model can make: " + "; ".join(clauses) + ".", False, violations, t_ratio)
    if not _finite(per.multiplier):
        return PeriodicVerdict("not analysable", f"The periodic map ({name}) has an admissible fixed point, but its "
                               "multiplier could not be computed (a neighbouring step fails).", True, (), t_ratio)
    unknown_t = "" if _finite(t_ratio) else " (the recorded step time is unknown, so it was not compared)"
    if abs(float(per.multiplier)) < 1.0:
        return PeriodicVerdict("stable", f"The periodic map ({name}) has an admissible fixed point whose multiplier "
                               f"is inside the unit circle{unknown_t}.", True, (), t_ratio)
    return PeriodicVerdict("unstable", f"The periodic map ({name}) has an admissible fixed point, but its multiplier "
                           f"is outside the unit circle: perturbations grow step by step{unknown_t}.", True, (),
                           t_ratio)
