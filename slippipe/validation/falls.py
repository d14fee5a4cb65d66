"""Falls and harness catches: a model phase that falls where the recording falls, or reaches the catch with it."""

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

#: Phase statuses that are not failures.
NOT_FAILED = ("ok", FELL, CAUGHT)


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


def _judge_catch(sim, rec, time, q1, t_catch: float) -> str | None:
    """The catch's verdict on a failed phase: a note when its comparison ends at the catch, else None."""
    if not np.isfinite(t_catch) or t_catch > rec.t_end_recorded:
        return None
    if rec.t_start_recorded >= t_catch - 1e-9:
        rec.end_reason = f"after the harness catch at {t_catch:.3f} s (the model has no harness): not compared"
        rec.status, rec.failure, rec.completed_fraction = CAUGHT, "", float("nan")
        return f"{rec.name}: starts after the harness catch at {t_catch:.3f} s: not compared"
    if not float(rec.failure_time) >= t_catch:
        return None
    q_mod = _model_q1_at(sim, rec, t_catch)
    q_rec = float(np.interp(t_catch, np.asarray(time, dtype=float), q1))
    gap = abs(q_mod - q_rec)
    if not gap <= CATCH_Q1_TOL_RAD:
        rec.failure += (f" (at the harness catch, {t_catch:.3f} s, the model's q1 is {gap:.2f} rad from the "
                        f"recording's, tolerance {CATCH_Q1_TOL_RAD} rad)")
        return f"{rec.name}: at the harness catch ({t_catch:.3f} s) the model's q1 is {gap:.2f} rad off: a failure"
    rec.end_reason = (f"harness catch at {t_catch:.3f} s (model q1 {gap:.3f} rad from the recording's there); the "
                      f"model failed after it: {rec.failure}")
    rec.status, rec.failure, rec.completed_fraction = CAUGHT, "", 1.0
    return (f"{rec.name}: the model reaches the harness catch at {t_catch:.3f} s with the recording (q1 {gap:.3f} rad "
            "apart): the phase's comparison ends there")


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


def judge_falls(sims, time, q1, tol: float = FALL_TIME_TOL_S, t_catch: float = float("nan")) -> list[str]:
    """Mark each model fall (``|q1|`` guard) that the recording shows at the same time; say why for the others.

    A phase whose model hits the ``|q1| > 1.2 rad`` guard within ``tol`` of the recording's own crossing in
    that phase agrees with the recording: its status becomes :data:`FELL`, its failure is cleared, its
    ``end_reason`` says where both fell and its ``completed_fraction`` is the share of the recorded interval up
    to the recorded fall that the model covered (at most 1). A fall earlier or later than the recording's, or
    in a phase whose recording does not fall, stays a failure, with the recording's q1 in its message, unless
    the harness caught the recorded body first (``t_catch``): a failed phase that starts after the catch is not
    compared (status :data:`CAUGHT`), and one that fails after the catch ends its comparison there when the
    model's q1 is within :data:`CATCH_Q1_TOL_RAD` of the recording's at the catch.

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
                note = _judge_catch(sim, rec, time, q1, t_catch)
                if note:
                    notes.append(note)
                continue
            t_rec = recorded_fall_time(time, q1, rec.t_start_recorded, rec.t_end_recorded)
            t_mod = float(rec.failure_time)
            if not (np.isfinite(t_rec) and abs(t_mod - t_rec) <= tol):
                note = _judge_catch(sim, rec, time, q1, t_catch)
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
