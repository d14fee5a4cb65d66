"""Falls, harness catches and unmodelled slides: a model phase that falls where the recording falls, or reaches the
catch, or the start of a slide the model does not have, with it."""

from __future__ import annotations

import numpy as np

#: The closed loop's fall guard on the stance-leg angle (slippipe.control.hybrid: ``|q1| > 1.2 rad``).
FALL_Q1_RAD = 1.2

#: The model falls where the recording falls when its guard time is within this of the recording's crossing
#: of ``|q1| = 1.2 rad`` (linear between frames). At the recorded 4-5.5 rad/s of q1 there, 20 ms is about
#: 0.1 rad of q1 (8 % of the guard). Measured on the 2026-12-25 battery (/tmp/h6_bat): the five model falls
#: in a phase whose recording falls are 2.6-7.5 ms from it, the sixth 537 ms (docs/validate.md "Falls").
FALL_TIME_TOL_S = 0.02

#: Status of a phase whose model falls where the recording falls (its comparison ends at the recorded fall).
FELL = "fell"

#: Status of a phase whose comparison ends at the harness catch: the model is with the recording there (q1
#: within :data:`CATCH_Q1_TOL_RAD`), or the phase starts after it (the model has no harness: not compared).
CAUGHT = "caught"

#: The harness catches the body when its load cell carries this share of body weight above its offset (the
#: offset is the median: an unloaded harness reads it most of the time). 5 % BW is 22-54 N for 45-110 kg, 20-50
#: times the simulated cell's 1 N noise; the outcome stage's fall threshold is 30 % (Yang & Pai 2011).
CATCH_THRESHOLD_BW = 0.05

#: q1 of the model and the recording at the catch: the q1 equivalent of :data:`FALL_TIME_TOL_S` (20 ms at the
#: 4-5.5 rad/s of a fall).
CATCH_Q1_TOL_RAD = 0.1

#: Status of a phase whose comparison ends where the recording starts a slide the model does not have (a foot in
#: contact sliding :data:`UNMODELLED_SLIDE_M` or more outside the model's slip phases, while the model's foot
#: sticks), the model being with the recording there (q1 within :data:`CATCH_Q1_TOL_RAD`).
UNMODELLED = "unmodelled"

#: A slide of the slip class (10 cm, Leamon & Li 1990; ``/slips`` class thresholds) that is not a model slip (S3/S4)
#: ends the comparison. On the 2026-12-25 battery the falls after a microslip: the collapsing stance foot slides
#: back 16-24 cm, the model's foot sticks, and the model's q1 was within 0.001-0.007 rad of the recording's at the
#: slide's start in all 10 slip-falls that failed validate (docs/validate.md, "Falls").
UNMODELLED_SLIDE_M = 0.10

#: Phase statuses that are not failures.
NOT_FAILED = ("ok", FELL, CAUGHT, UNMODELLED)


def harness_catch_time(harness, body_weight_n: float, threshold_bw: float = CATCH_THRESHOLD_BW) -> float:
    """First time the harness carries ``threshold_bw`` body weights above its offset, s; NaN when it never does.

    Parameters
    ----------
    harness : (time, force) or None
        The load cell (s, N; tension or compression: the larger excursion from the median).
    body_weight_n : float
        N.
    threshold_bw : float

    Returns
    -------
    float
    """
    if harness is None or not (np.isfinite(body_weight_n) and body_weight_n > 0):
        return float("nan")
    t, f = (np.asarray(a, dtype=float) for a in harness)
    ok = np.isfinite(t) & np.isfinite(f)
    if ok.sum() < 2:
        return float("nan")
    t, f = t[ok], f[ok] - float(np.median(f[ok]))
    if -f.min() > f.max():
        f = -f
    over = np.flatnonzero(f > threshold_bw * body_weight_n)
    return float(t[over[0]]) if over.size else float("nan")


def _model_q1_at(sim, rec, t_query: float) -> float:
    """The model's q1 of phase ``rec`` at recorded time ``t_query`` (its clock started with the recording's)."""
    k = next(i for i, r in enumerate(sim.phases) if r is rec)
    rows = np.flatnonzero(np.asarray(sim.phase_index) == k)
    if rows.size < 2:
        return float("nan")
    tt = rec.t_start_recorded + (np.asarray(sim.time)[rows] - rec.t_start)
    if not (tt[0] - 1e-9 <= t_query <= tt[-1] + 1e-9):
        return float("nan")
    return float(np.interp(t_query, tt, np.asarray(sim.q)[rows, 0]))


def unmodelled_slide(slides, slips, min_distance_m: float = UNMODELLED_SLIDE_M) -> tuple[float, str]:
    """The first slide of ``min_distance_m`` or more that is not a model slip: ``(start, description)``.

    Parameters
    ----------
    slides : sequence of dict
        Every ``/slips`` row (``side``, ``t_start``, ``t_end``, ``distance_m``; the contact coordinate's distance,
        NaN where it is not known, e.g. after the harness catch).
    slips : sequence of dict
        The model's slips (S3/S4) among them (``side``, ``t_start``).
    min_distance_m : float

    Returns
    -------
    (float, str)
        Its start (s) and what it is; ``(nan, "")`` without one.
    """
    model = {(str(s["side"]), round(float(s["t_start"]), 6)) for s in slips}
    best = None
    for s in slides:
        d = float(s["distance_m"])
        if (str(s["side"]), round(float(s["t_start"]), 6)) in model or not abs(d) >= min_distance_m:
            continue
        if best is None or float(s["t_start"]) < float(best["t_start"]):
            best = s
    if best is None:
        return float("nan"), ""
    d, t0 = float(best["distance_m"]), float(best["t_start"])
    return t0, (f"the recorded {best['side']} foot slides {100 * d:+.1f} cm {'forward' if d > 0 else 'backward'} "
                f"from {t0:.3f} s, outside the model's slip phases (its foot sticks)")


def _judge_cut(sim, rec, time, q1, t_cut: float, what: str, status: str, why: str) -> str | None:
    """The verdict of a cut of the comparison (the harness catch, an unmodelled slide) on a failed phase: a note
    when its comparison ends at ``t_cut``, else None. ``what`` names the cut, ``why`` what the model lacks."""
    if not np.isfinite(t_cut) or t_cut > rec.t_end_recorded:
        return None
    if rec.t_start_recorded >= t_cut - 1e-9:
        rec.end_reason = f"after {what} ({why}): not compared"
        rec.status, rec.failure, rec.completed_fraction = status, "", float("nan")
        return f"{rec.name}: starts after {what}: not compared"
    if not float(rec.failure_time) >= t_cut:
        return None
    q_mod = _model_q1_at(sim, rec, t_cut)
    q_rec = float(np.interp(t_cut, np.asarray(time, dtype=float), q1))
    gap = abs(q_mod - q_rec)
    if not gap <= CATCH_Q1_TOL_RAD:
        rec.failure += (f" (at {what}, the model's q1 is {gap:.2f} rad from the recording's, tolerance "
                        f"{CATCH_Q1_TOL_RAD} rad)")
        return f"{rec.name}: at {what} the model's q1 is {gap:.2f} rad off: a failure"
    rec.end_reason = (f"{what} (model q1 {gap:.3f} rad from the recording's there; {why}); the model failed after it: "
                      f"{rec.failure}")
    rec.status, rec.failure, rec.completed_fraction = status, "", 1.0
    return (f"{rec.name}: the model reaches {what} with the recording (q1 {gap:.3f} rad apart): the phase's "
            "comparison ends there")


def _judge_ends(sim, rec, time, q1, t_catch: float, slide: tuple[float, str]) -> str | None:
    """The earliest cut that ends a failed phase's comparison: the harness catch, or an unmodelled slide."""
    cuts = [(t_catch, f"the harness catch at {t_catch:.3f} s", CAUGHT, "the model has no harness"),
            (slide[0], f"the slide at {slide[0]:.3f} s ({slide[1]})", UNMODELLED, "the model has no phase for it")]
    for t_cut, what, status, why in sorted((c for c in cuts if np.isfinite(c[0])), key=lambda c: c[0]):
        note = _judge_cut(sim, rec, time, q1, t_cut, what, status, why)
        if note:
            return note
    return None


def recorded_fall_time(time, q1, t0: float, t1: float, limit: float = FALL_Q1_RAD) -> float:
    """First time in ``[t0, t1]`` where the recorded ``|q1|`` passes ``limit`` (linear between frames), or NaN.

    Parameters
    ----------
    time : array_like, shape (N,)
        Recorded clock, s.
    q1 : array_like, shape (N,)
        Recorded stance-leg angle, rad (NaN where unknown).
    t0, t1 : float
        The phase's recorded interval, s.
    limit : float
        The guard, rad.

    Returns
    -------
    float
        The crossing time, s; NaN when ``|q1|`` stays at or below ``limit`` over the phase.
    """
    t = np.asarray(time, dtype=float)
    a = np.abs(np.asarray(q1, dtype=float))
    idx = np.flatnonzero((t >= t0 - 1e-9) & (t <= t1 + 1e-9) & np.isfinite(a))
    if idx.size == 0:
        return float("nan")
    over = np.flatnonzero(a[idx] > limit)
    if over.size == 0:
        return float("nan")
    j = idx[over[0]]
    if over[0] == 0 or j == 0:
        return float(t[j])
    return float(t[j - 1] + (limit - a[j - 1]) / (a[j] - a[j - 1]) * (t[j] - t[j - 1]))


def judge_falls(sims, time, q1, tol: float = FALL_TIME_TOL_S, t_catch: float = float("nan"),
                slide: tuple[float, str] = (float("nan"), "")) -> list[str]:
    """Mark each model fall (``|q1|`` guard) that the recording shows at the same time; say why for the others.

    A phase whose model hits the ``|q1| > 1.2 rad`` guard within ``tol`` of the recording's own crossing in
    that phase agrees with the recording: its status becomes :data:`FELL`, its failure is cleared, its
    ``end_reason`` says where both fell and its ``completed_fraction`` is the share of the recorded interval up
    to the recorded fall that the model covered (at most 1). A fall earlier or later than the recording's, or
    in a phase whose recording does not fall, stays a failure, with the recording's q1 in its message, unless
    the harness caught the recorded body first (``t_catch``): a failed phase that starts after the catch is not
    compared (status :data:`CAUGHT`), and one that fails after the catch ends its comparison there when the
    model's q1 is within :data:`CATCH_Q1_TOL_RAD` of the recording's at the catch. An unmodelled slide
    (:func:`unmodelled_slide`, ``slide``) cuts the comparison the same way (status :data:`UNMODELLED`); the
    earlier of the two cuts applies.

    Parameters
    ----------
    sims : list of slippipe.control.hybrid.HybridResult
        Modified in place (their :class:`PhaseRecord` rows).
    time, q1 : array_like
        The recorded clock (s) and stance-leg angle (rad).
    tol : float
        Largest ``|t_model - t_recorded|`` of an agreeing fall, s.
    t_catch : float
        The harness catch (:func:`harness_catch_time`), s; NaN without one.
    slide : (float, str)
        The first unmodelled slide (:func:`unmodelled_slide`); NaN without one.

    Returns
    -------
    list of str
        One line per model fall in the order met, agreeing or not.
    """
    notes = []
    q1 = np.asarray(q1, dtype=float)
    for sim in sims:
        for rec in sim.phases:
            if rec.status in NOT_FAILED:
                continue
            if not str(rec.failure).startswith("fall: |q1|"):
                note = _judge_ends(sim, rec, time, q1, t_catch, slide)
                if note:
                    notes.append(note)
                continue
            t_rec = recorded_fall_time(time, q1, rec.t_start_recorded, rec.t_end_recorded)
            t_mod = float(rec.failure_time)
            if not (np.isfinite(t_rec) and abs(t_mod - t_rec) <= tol):
                note = _judge_ends(sim, rec, time, q1, t_catch, slide)
                if note:
                    notes.append(note)
                    continue
            if not np.isfinite(t_rec):
                m = (np.asarray(time) >= rec.t_start_recorded - 1e-9) & (np.asarray(time) <= rec.t_end_recorded + 1e-9)
                q1max = float(np.nanmax(np.abs(q1[m]))) if m.any() else float("nan")
                rec.failure += f" (the recording does not fall in {rec.name}: its |q1| <= {q1max:.3g} rad)"
                notes.append(f"{rec.name}: the model falls at {t_mod:.3f} s, the recording does not")
                continue
            dt = t_mod - t_rec
            if abs(dt) > tol:
                rec.failure += (f" ({abs(dt) * 1e3:.0f} ms {'after' if dt > 0 else 'before'} the recording's fall at "
                                f"{t_rec:.3f} s)")
                notes.append(f"{rec.name}: the model falls at {t_mod:.3f} s, the recording at {t_rec:.3f} s "
                             f"({dt * 1e3:+.0f} ms, tolerance {tol * 1e3:.0f} ms): a failure")
                continue
            span = t_rec - rec.t_start_recorded
            # a recording that falls within the tolerance of the phase's start leaves nothing to compare: the
            # model, falling with it, covered all of it (0/0 gave 0 %, and the trial's completion 0 %)
            rec.completed_fraction = (1.0 if span <= tol else
                                      float(min(1.0, max(0.0, t_mod - rec.t_start) / span)))
            rec.end_reason = f"fall (recorded at {t_rec:.3f} s, model at {t_mod:.3f} s: |q1| > {FALL_Q1_RAD} rad)"
            rec.status, rec.failure = FELL, ""
            notes.append(f"{rec.name}: the model falls where the recording falls ({t_mod:.3f} s against "
                         f"{t_rec:.3f} s, |q1| > {FALL_Q1_RAD} rad): the phase's comparison ends there")
    return notes
