"""The outcome of a trial: no slip, a slip and its recovery, or a fall (``/outcome``).

Three sources, in this order:

1. **harness**: a harness load cell carries the falling body. A trial is a ``fall`` when the
   peak harness force exceeds a fraction of body weight, 30 % by default: the peak-force
   criterion of Yang & Pai (2011, *J Biomech* 44:2243-2249, harness load-cell criteria for falls
   in gait-slip training, validated against video). The label and the fraction are the lab's
   (``[outcome] harness_channel``, ``harness_threshold_bw``). The peak is the largest load held for
   ``harness_min_hold_s`` (20 ms, slippipe's choice): a caught body loads the harness for tenths of a
   second, a knock on the rope or an electrical spike for a few ms, which is no fall.
2. **kinematic** (no harness channel): slippipe's criterion, stated as such: the hip-joint-centre
   midpoint drops below ``hip_drop_fraction`` (85 %) of its median height over the first second
   of the trial, or descends faster than ``hip_descent_m_s`` (0.8 m/s), or the trunk leans more
   than ``trunk_lean_deg`` (60°) from the vertical. Measured: over 11 walks and recovered slips
   (real and simulated) the hips stay above 97 % of their height and descend at most at
   0.31 m/s; a simulated slip-fall caught by the harness 0.19 s after the failure reaches 83 % and
   1.46 m/s. A person caught by a harness without a load cell, or who sits down, looks the same;
   it is the recording's word, not a verdict on the person.
3. **none**: neither is possible (no harness and no hip or trunk kinematics).

Without a fall, the outcome is ``slip, recovered`` when the events stage found a slip (its
``/slips`` table) and ``no slip`` otherwise.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = ["HARNESS_PATTERN", "HARNESS_TAUT_SIGMAS", "OUTCOMES", "TrialOutcome", "find_harness_channel",
           "harness_catch_time", "harness_outcome", "kinematic_fall"]

OUTCOMES = ("no slip", "slip, recovered", "fall")
#: Analog labels taken for a harness load cell when the lab names none.
HARNESS_PATTERN = re.compile(r"harness|load[ _-]?cell|catch|tether", re.IGNORECASE)
#: The rope is taut once the harness load leaves its noise: this many robust standard deviations (1.4826 times the
#: median absolute deviation of the channel, which reads its unloaded offset most of the time) above the offset.
HARNESS_TAUT_SIGMAS = 5.0


@dataclass(frozen=True)
class TrialOutcome:
    """Outcome of one trial and the evidence for it.

    Attributes
    ----------
    outcome : str
        One of :data:`OUTCOMES`.
    source : str
        ``"harness"``, ``"kinematic"`` or ``"none"``.
    reason : str
        One sentence.
    harness_peak_bw : float
        Peak harness force over body weight (NaN without a harness).
    harness_channel : str
        The analog label used ("" without a harness).
    hip_min_fraction : float
        Lowest hip height over its initial height (NaN when unknown).
    trunk_max_lean_deg : float
        Largest trunk lean from the vertical, degrees (NaN when unknown).
    """

    outcome: str
    source: str
    reason: str
    harness_peak_bw: float = float("nan")
    harness_channel: str = ""
    hip_min_fraction: float = float("nan")
    trunk_max_lean_deg: float = float("nan")


def find_harness_channel(labels, wanted: str = "auto") -> int | None:
    """Index of the harness load-cell channel among analog `labels`, or None.

    Parameters
    ----------
    labels : sequence of str
        Analog channel labels as stored.
    wanted : str, default "auto"
        The lab's label (exact, case-insensitive), or ``"auto"``: the first label matching
        :data:`HARNESS_PATTERN`.
    """
    names = [str(s).strip() for s in labels]
    if wanted and wanted != "auto":
        low = [n.lower() for n in names]
        return low.index(wanted.strip().lower()) if wanted.strip().lower() in low else None
    for i, n in enumerate(names):
        if HARNESS_PATTERN.search(n):
            return i
    return None


def harness_outcome(force_n, body_weight_n: float, *, threshold_bw: float = 0.30, slipped: bool,
                    channel: str = "", min_samples: int = 1) -> TrialOutcome:
    """The outcome from a harness load-cell force.

    Parameters
    ----------
    force_n : array_like, shape (n,)
        Harness force, N (tension positive; the sign is taken as the larger excursion).
    body_weight_n : float
        N.
    threshold_bw : float, default 0.30
        Fall threshold, fraction of body weight (Yang & Pai 2011).
    slipped : bool
        The events stage found a slip.
    channel : str
        For the record.
    min_samples : int, default 1
        The peak is the largest load held for this many consecutive samples (the body caught by the harness
        loads it for tenths of a second; a knock on the rope or an electrical spike for a few ms); 1: the
        largest sample.
    """
    f = np.asarray(force_n, dtype=float)
    f = f[np.isfinite(f)]
    if f.size == 0 or not (np.isfinite(body_weight_n) and body_weight_n > 0):
        raise ValueError("harness force or body weight missing")
    base = float(np.median(f))             # an unloaded harness reads its offset most of the time
    excursion = f - base
    if excursion.max() < -excursion.min():
        excursion = -excursion             # a load cell wired in compression
    k = int(min(max(min_samples, 1), excursion.size))
    if k > 1:                              # the largest load held for k samples: the peak of a moving minimum
        excursion = np.lib.stride_tricks.sliding_window_view(excursion, k).min(axis=1)
    peak = float(excursion.max())
    peak_bw = peak / body_weight_n
    if peak_bw > threshold_bw:
        return TrialOutcome("fall", "harness", f"the harness carried {peak_bw:.0%} of body weight (above "
                            f"{threshold_bw:.0%}: Yang & Pai 2011)", peak_bw, channel)
    what = "slip, recovered" if slipped else "no slip"
    return TrialOutcome(what, "harness", f"the harness carried at most {peak_bw:.0%} of body weight (fall above "
                        f"{threshold_bw:.0%}); " + ("a slip was detected" if slipped else "no slip was detected"),
                        peak_bw, channel)


def harness_catch_time(time_s, force_n, body_weight_n: float, *, threshold_bw: float = 0.30,
                       min_samples: int = 1, taut_sigmas: float = HARNESS_TAUT_SIGMAS) -> float | None:
    """When the harness rope became taut before it first caught a fall, s; None without a fall.

    A fall is the criterion of :func:`harness_outcome`: a load above ``threshold_bw`` body weights held for
    ``min_samples`` samples. The catch starts at the last sample before that load at which the harness was
    within its noise (``taut_sigmas`` robust standard deviations of the channel above its offset, the
    median): the time of the next sample.

    Parameters
    ----------
    time_s, force_n : array_like, shape (n,)
        The harness channel's sample times (s) and force (N; tension positive, the sign taken as the larger
        excursion, as in :func:`harness_outcome`).
    body_weight_n : float
        N.
    threshold_bw : float, default 0.30
        Fall threshold, body weights (Yang & Pai 2011).
    min_samples : int, default 1
        Samples the load must be held (:func:`harness_outcome`).
    taut_sigmas : float, default :data:`HARNESS_TAUT_SIGMAS`
        The noise band, robust standard deviations.
    """
    t = np.asarray(time_s, dtype=float)
    f = np.asarray(force_n, dtype=float)
    ok = np.isfinite(f) & np.isfinite(t)
    if ok.sum() < 3 or not (np.isfinite(body_weight_n) and body_weight_n > 0):
        return None
    t, f = t[ok], f[ok]
    exc = f - float(np.median(f))
    if exc.max() < -exc.min():
        exc = -exc
    k = int(min(max(min_samples, 1), exc.size))
    held = np.lib.stride_tricks.sliding_window_view(exc, k).min(axis=1) if k > 1 else exc
    above = np.flatnonzero(held > threshold_bw * body_weight_n)
    if not above.size:
        return None
    band = taut_sigmas * 1.4826 * float(np.median(np.abs(exc - np.median(exc))))
    quiet = np.flatnonzero(exc[:above[0] + 1] <= band)
    return float(t[quiet[-1] + 1]) if quiet.size else float(t[0])


def kinematic_fall(time, hip_height_m, trunk_angle_rad=None, *, hip_drop_fraction: float = 0.85,
                   hip_descent_m_s: float = 0.8, trunk_lean_deg: float = 60.0, slipped: bool) -> TrialOutcome:
    """The outcome from the hip height and the trunk lean (no harness).

    Parameters
    ----------
    time : array_like, shape (n,)
        s.
    hip_height_m : array_like, shape (n,)
        Height of the hip-joint-centre midpoint above the floor, m.
    trunk_angle_rad : array_like, shape (n,), optional
        Trunk (HAT) angle from the vertical, rad.
    hip_drop_fraction : float, default 0.85
        A fall: the hip drops below this fraction of its median height over the first second.
    hip_descent_m_s : float, default 0.8
        A fall: the hip descends faster than this, m/s.
    trunk_lean_deg : float, default 60.0
        A fall: the trunk leans more than this from the vertical.
    slipped : bool
        The events stage found a slip.
    """
    t = np.asarray(time, dtype=float)
    h = np.asarray(hip_height_m, dtype=float)
    ok = np.isfinite(h)
    if ok.sum() < 10:
        return TrialOutcome("slip, recovered" if slipped else "no slip", "none",
                            "no harness channel and no hip trajectory to judge a fall")
    first = ok & (t <= t[ok][0] + 1.0)
    ref = float(np.median(h[first]))
    frac = float(np.nanmin(h) / ref) if ref > 0 else float("nan")
    v = np.gradient(np.where(ok, h, np.interp(t, t[ok], h[ok])), t)
    descent = float(-np.nanmin(v))
    lean = float("nan")
    if trunk_angle_rad is not None and np.isfinite(np.asarray(trunk_angle_rad, dtype=float)).any():
        lean = float(np.degrees(np.nanmax(np.abs(np.asarray(trunk_angle_rad, dtype=float)))))
    if frac < hip_drop_fraction:
        return TrialOutcome("fall", "kinematic", f"the hips dropped to {frac:.0%} of their initial height (fall below "
                            f"{hip_drop_fraction:.0%}; slippipe's kinematic criterion)", hip_min_fraction=frac,
                            trunk_max_lean_deg=lean)
    if descent > hip_descent_m_s:
        return TrialOutcome("fall", "kinematic", f"the hips descended at {descent:.1f} m/s (fall above "
                            f"{hip_descent_m_s:g} m/s; slippipe's kinematic criterion)", hip_min_fraction=frac,
                            trunk_max_lean_deg=lean)
    if np.isfinite(lean) and lean > trunk_lean_deg:
        return TrialOutcome("fall", "kinematic", f"the trunk leaned {lean:.0f} deg from the vertical (fall above "
                            f"{trunk_lean_deg:g} deg; slippipe's kinematic criterion)", hip_min_fraction=frac,
                            trunk_max_lean_deg=lean)
    what = "slip, recovered" if slipped else "no slip"
    return TrialOutcome(what, "kinematic", f"no harness channel; the hips stayed above {hip_drop_fraction:.0%} of "
                        f"their initial height, descended at most at {descent:.1f} m/s, and the trunk stayed upright "
                        "(slippipe's kinematic criterion); "
                        + ("a slip was detected" if slipped else "no slip was detected"),
                        hip_min_fraction=frac, trunk_max_lean_deg=lean)
