"""Estimate a force log's clock against the motion-capture clock: the choice of evidence and the acceptance rules.

The house of the sync (issue 24): :mod:`slippipe.shoe.clock` (the clock model, ``SyncResult``, the fit),
:mod:`slippipe.shoe.sync_trigger`, :mod:`slippipe.shoe.sync_xcorr` and :mod:`slippipe.shoe.sync_events` (the three
kinds of evidence and the gait-event check), :mod:`slippipe.shoe.groups` (``/forces``, ``/raw/forcelog``). This
module chooses the method, runs it and refuses what the evidence does not support; every public name of those
modules stays importable from here.

Clock model (``docs/forcelog.md``)::

    t_mocap = (1 + drift_ppm * 1e-6) * t_log + offset_s

Three kinds of evidence, chosen automatically in this order (``method=`` forces one):

``"trigger"``
    A shared trigger line recorded both by the C3D analog channels and by the
    log's ``trigger`` column. Edges are found at the mid level (or a given
    threshold) with sub-sample linear interpolation and paired by a vote over
    candidate offsets; a linear fit of the pairs gives offset and (with two or
    more edges) drift.
``"xcorr"``
    The shoe force magnitude ``|F|`` (frame-independent, so the unknown foot
    orientation does not matter) against the force-plate ``|F|`` while that
    foot stands on a plate (clean contacts of
    :func:`slippipe.gait.contacts.assign_plate_contacts`), with the foot known to be
    unloaded for ``swing_margin_s`` before the strike and after the foot off.
    Coarse: a normalized cross-correlation at ``coarse_rate_hz`` over the
    search window; fine: per contact a sub-sample local lag (bounded Brent
    search of the normalized correlation with linear interpolation of the
    log), then a weighted linear fit of the local lags against logger time
    gives offset and drift.
``"events"``
    Shoe contact onsets/offsets (:func:`slippipe.gait.contacts.detect_force_events`
    on the ankle-frame normal force) matched to kinematic foot strikes/offs
    (:func:`slippipe.gait.kinematic_events.detect_kinematic_events`, Zeni et al. 2008) by a
    vote over candidate offsets; coarser (kinematic events carry biases of a
    frame or two).

Whatever the method, the result must pass the gait-event check (:func:`event_evidence`, issue 22): every
shoe contact onset/end inside the capture pairs with a kinematic foot strike/off of the same foot and kind
within ``event_check_tolerance_s`` (after a bounded common bias per kind) and vice versa, at least
``min_events`` of them on both feet; otherwise the sync is refused ("its contacts do not match the capture's
gait events"). One plate contact plus a correlation is one piece of evidence; a log of another trial of the
same subject correlates with a plate contact as well as the right log does. With a trigger the check only
refuses a clear contradiction. Events of a slip's stance are set aside (:func:`kinematic_slips`: after a heel
marker slide of 4 cm or more Zeni's foot off is no gait event to check against, nor either foot off of the
recovery step), and so are shoe events before the
first or after the last kinematic event of their foot and kind (extrema cut by the record's ends). A plate
cross-correlation must also put the shoe's contact onset within ``plate_onset_tolerance_s`` (20 ms) of every
clean plate contact's (:func:`plate_onsets`). ``/sync`` records ``n_events_matched``, ``n_events_checked``,
``n_events_unpaired``, ``event_tolerance_s`` and ``event_residual_rms_s``.

The search window is ``offset_guess_s +- search_s`` (default guess: log start
aligned with the trial start). With ``log_covers_trial`` (default) only
offsets where the log spans the whole trial are considered: loggers run
before and after the capture. Ambiguity (a second candidate nearly as good as
the best, ratio above ``ambiguity_ratio``) raises :class:`SyncError`: periodic
gait gives equally good alignments one stride apart, and the code refuses to
pick one.

Drift is only identifiable over long spans: a 200 ppm clock error moves
times by 0.6 ms over a 3 s trial. It is estimated when at least two matches
exist and the predicted drift uncertainty is below half of
``drift_bound_ppm``; otherwise it is fixed at 0 and the message says so (the
offset uncertainty then includes ``drift_bound_ppm`` times the distance of
the evidence from ``t_log = 0``).

Quality (0..1) = fit x distinctness. Fit: xcorr, the mean normalized
correlation of the contacts at the solution; trigger/events, the fraction of
edges/events matched times ``1 - rms/tolerance``. Distinctness:
``min(1, 2 (1 - rho))`` with ``rho`` the ratio of the second-best candidate
to the best (0 when there is none).

Acceptance tolerances. ``event_check_tolerance_s`` = 40 ms = 4 frames at 100 Hz: 2.3 times the 17 ms
standard deviation of slippipe's kinematic events against plate contacts (docs/accuracy.md); on the 28 genuine
logs of the same-subject battery the worst matched pair of a log lies 31-39 ms from its kind's bias in 3 of them
(residual rms 2-19 ms), so 30 ms would refuse them. ``event_bias_max_s`` = 30 ms (docs/accuracy.md: HC002D06
strikes -27 ms; -30 to +25 ms on the acceptance set's genuine logs); a larger bound lets a log of another trial
whose stances last longer pass (40 ms passed one at 177 ms from its clock). ``plate_onset_tolerance_s`` = 20 ms:
genuine logs differ by 14 ms at worst on the same-subject battery (42 of 44 contacts within 8 ms), 18 ms on the
issue-10 set (200 Hz logs, at a ktk walk contact the generator times from the markers); 15 ms refused 5 of its 84
genuine logs, 25 ms accepted one of them a stride off (+21 ms at a PiG_Motion3_FF plate).

Resampling (:func:`forces_group`): zero-phase Butterworth low-pass (order 8,
``sosfiltfilt``) at ``cutoff_hz`` (default 0.4 x the motion-capture rate, i.e.
80 % of its Nyquist frequency; about -31 dB at Nyquist), then linear
interpolation at the logger times of the motion-capture frames. Because the
mapping has a fractional offset and a drift, this replaces ``resample_poly``
even when the rates are integer-related. Each finite run of the log is
filtered separately; long gaps stay NaN.
"""


from __future__ import annotations

import math

import numpy as np

from ..errors import SyncError
from ..trial import Trial
from .clock import SyncResult, replace_result, search_window
from .cop import compute_shoe_cop
from .feet import foot_points, log_feet
from .groups import forces_group, raw_forcelog_group
from .resample import resample_to_mocap
from .sync_events import (
    _EVENT_GUARD_S,
    _UNPAIRED_S,
    EventEvidence,
    estimate_events_sync,
    event_evidence,
    kinematic_events,
    kinematic_slips,
    plate_onsets,
    shoe_events,
)
from .sync_trigger import estimate_trigger_sync, find_trigger_edges, mocap_trigger
from .sync_xcorr import estimate_xcorr_sync, shoe_magnitude

__all__ = [
    "SYNC_METHODS",
    "EventEvidence",
    "SyncResult",
    "compute_shoe_cop",
    "estimate_sync",
    "event_evidence",
    "find_trigger_edges",
    "foot_points",
    "forces_group",
    "kinematic_events",
    "kinematic_slips",
    "plate_onsets",
    "raw_forcelog_group",
    "resample_to_mocap",
    "shoe_events",
]

# compute_shoe_cop, forces_group, raw_forcelog_group, resample_to_mocap, foot_points and the event checks are
# re-exported (issues 9 and 24): every public name of the shoe modules stays importable from here.

#: Methods accepted by :func:`estimate_sync` (``"auto"`` chooses).
SYNC_METHODS = ("auto", "trigger", "xcorr", "events")


# ----------------------------------------------------------------------------------------------
# public entry
# ----------------------------------------------------------------------------------------------
def estimate_sync(trial: Trial, log, *, method: str = "auto", contacts=None, offset_guess_s: float | None = None,
                  search_s: float = 2.0, log_covers_trial: bool = True, ambiguity_ratio: float = 0.9,
                  estimate_drift: bool | None = None, drift_bound_ppm: float = 200.0, swing_margin_s: float = 0.25,
                  coarse_rate_hz: float = 200.0, trigger_channel: str | None = None,
                  trigger_threshold: float | None = None, threshold_n: float = 20.0,
                  event_tolerance_s: float = 0.06, event_ambiguity_ratio: float = 0.7, markers=None,
                  min_quality: float = 0.3, distinct_ratio: float = 4.0, gain_tolerance: float = 0.25,
                  min_evidence: int = 2, load_range_bw: tuple[float, float] = (0.5, 3.0),
                  event_check_tolerance_s: float = 0.04, event_bias_max_s: float = 0.03,
                  min_events: int = 3, plate_onset_tolerance_s: float = 0.02) -> SyncResult:
    """Estimate offset and drift of a force log's clock against the motion-capture clock.

    Parameters
    ----------
    trial : Trial
        The motion-capture trial (points, analog, force plates).
    log : ForceLog
        As returned by :func:`slippipe.io.forcelog.read_forcelog` (any
        object with its attributes ``time``, ``rate_hz``, ``feet``,
        ``trigger``, ``trigger_info``, ``path`` and method ``foot_wrench``).
    method : {"auto", "trigger", "xcorr", "events"}, default "auto"
        Evidence to use; ``"auto"`` takes the first available of trigger
        (both sides have one), xcorr (a clean plate contact of an
        instrumented foot), events (foot markers). Ambiguity is never
        resolved by falling back.
    contacts : list of PlateContact, optional
        Plate contacts; default :func:`slippipe.gait.contacts.assign_plate_contacts`
        with ``threshold_n`` and ``markers``.
    offset_guess_s : float, optional
        Centre of the search window, s. Default: the offset that aligns the
        log's first sample with the trial's first frame.
    search_s : float, default 2.0
        Half-width of the search window, s.
    log_covers_trial : bool, default True
        Only consider offsets at which the log spans the whole trial (the
        logger was started before and stopped after the capture).
    ambiguity_ratio : float, default 0.9
        Refuse (SyncError) when the second-best candidate scores at least
        this fraction of the best.
    estimate_drift : bool or None, default None
        None: estimate when identifiable (see module docstring); True:
        whenever two or more matches exist; False: fix at 0.
    drift_bound_ppm : float, default 200.0
        Clock tolerance, ppm: the drift uncertainty reported when the drift
        is not estimated, and the margin of the coverage test.
    swing_margin_s : float, default 0.25
        xcorr: time before a plate strike and after a plate foot off during
        which that foot is taken as unloaded (swing), s.
    coarse_rate_hz : float, default 200.0
        xcorr: rate of the coarse correlation, Hz.
    trigger_channel : str, optional
        trigger: C3D analog channel label; default the sidecar's
        ``trigger.c3d_channel``, else the first label containing "sync",
        "trig" or "ttl".
    trigger_threshold : float, optional
        trigger: level of the C3D channel's edges (default mid level).
    threshold_n : float, default 20.0
        Contact threshold on normal force, N (plate contacts, shoe events).
    event_tolerance_s : float, default 0.06
        events: largest mismatch of a matched event pair, s.
    event_ambiguity_ratio : float, default 0.7
        events: refuse when another offset (more than two tolerances away)
        pairs at least this fraction of the share of events the best one
        pairs. Stricter than ``ambiguity_ratio`` because event counts are
        small and kinematic events are coarse.
    markers : MarkerSet, str, mapping or None, default None
        Marker set for the foot and pelvis markers (None: Plug-in Gait).
    min_quality : float, default 0.3
        Below this quality the sync is refused.
    distinct_ratio : float, default 4.0
        xcorr: the best match must leave at least this many times less residual
        (``sum (plate - g shoe)^2 / sum plate^2`` over the plate contacts) than
        the best rival: another offset more than 0.1 s away, or the feet
        exchanged.
    gain_tolerance : float, default 0.25
        xcorr: each contact's plate/shoe gain must lie within a factor
        ``1 + gain_tolerance`` of 1.
    min_evidence : int, default 2
        xcorr: independent pieces of evidence that must agree: each plate
        contact whose lag fits the clock model, plus the kinematic event
        sequence (foot strikes/offs from the markers matched by shoe events).
    load_range_bw : (float, float), default (0.5, 3.0)
        Every shoe's stance peak (99th percentile of ``|F|``) must lie in this
        range of body weights (of the median plate peak without a body mass).
    event_check_tolerance_s : float, default 0.04
        Every shoe contact onset/end inside the capture must pair with a kinematic foot strike/off of the same
        foot and kind within this (after the kind's common bias), and every kinematic event with a shoe event
        (:func:`event_evidence`), s. Why 40 ms: the module docstring, "Acceptance tolerances".
    event_bias_max_s : float, default 0.03
        Largest common bias per kind of the kinematic events against the shoe's, s (see there).
    min_events : int, default 3
        Matched gait events needed, on both feet (xcorr and events).
    plate_onset_tolerance_s : float, default 0.02
        xcorr: the shoe's contact onset must lie within this of every clean plate contact's onset
        (:func:`plate_onsets`), s (see there).

    Returns
    -------
    SyncResult
        Always ``success=True``: every refusal raises.

    Raises
    ------
    SyncError
        The refusal, with its reason: no usable evidence, evidence outside the
        window, ambiguity, feet swapped, amplitudes that do not fit the trial,
        too little independent evidence, a shoe contact sequence that does not
        follow the markers, or a quality below ``min_quality``.
    ValueError
        Unknown ``method`` (with the allowed values).
    """
    _check_arguments(method, search_s, ambiguity_ratio, event_ambiguity_ratio)
    guess, lo, hi, cover = search_window(trial, log, offset_guess_s, search_s, log_covers_trial, drift_bound_ppm)
    params = {"method_requested": method, "offset_guess_s": guess, "search_s": search_s, "window_s": [lo, hi],
              "log_covers_trial": log_covers_trial, "ambiguity_ratio": ambiguity_ratio,
              "event_ambiguity_ratio": event_ambiguity_ratio, "drift_bound_ppm": drift_bound_ppm,
              "estimate_drift": "auto" if estimate_drift is None else estimate_drift}
    chosen, contacts = _choose_method(trial, log, method, contacts, trigger_channel=trigger_channel,
                                      threshold_n=threshold_n, markers=markers)
    if chosen == "trigger":
        res = estimate_trigger_sync(trial, log, lo=lo, hi=hi, trigger_channel=trigger_channel,
                                    trigger_threshold=trigger_threshold, ambiguity_ratio=ambiguity_ratio,
                                    estimate_drift=estimate_drift, drift_bound_ppm=drift_bound_ppm, params=params)
    elif chosen == "xcorr":
        contacts = _plate_contacts(trial, contacts, threshold_n=threshold_n, markers=markers)
        res = estimate_xcorr_sync(trial, log, contacts, lo=lo, hi=hi, cover=cover, ambiguity_ratio=ambiguity_ratio,
                                  estimate_drift=estimate_drift, drift_bound_ppm=drift_bound_ppm,
                                  margin_s=swing_margin_s, coarse_rate_hz=coarse_rate_hz,
                                  distinct_ratio=distinct_ratio, gain_tolerance=gain_tolerance, params=params)
    else:
        res = estimate_events_sync(trial, log, lo=lo, hi=hi, event_ambiguity_ratio=event_ambiguity_ratio,
                                   estimate_drift=estimate_drift, drift_bound_ppm=drift_bound_ppm,
                                   threshold_n=threshold_n, markers=markers, event_tolerance_s=event_tolerance_s,
                                   params=params)
    res = _check_belongs(trial, log, res, threshold_n=threshold_n, markers=markers,
                         tolerance_s=event_check_tolerance_s, min_evidence=min_evidence, load_range_bw=load_range_bw,
                         min_events=min_events, bias_max_s=event_bias_max_s,
                         contacts=contacts if res.method == "xcorr" else None,
                         onset_tolerance_s=plate_onset_tolerance_s)
    if res.quality < min_quality:
        raise SyncError(f"{res.method}: quality {res.quality:.2f} is below min_quality {min_quality:g}. {res.message}")
    return replace_result(res, message=f"auto -> {res.message}") if method == "auto" else res


def _check_arguments(method: str, search_s: float, ambiguity_ratio: float, event_ambiguity_ratio: float) -> None:
    """Raise ValueError on an unknown method (with a suggestion) or a window / ratio out of range."""
    if method not in SYNC_METHODS:
        from difflib import get_close_matches

        close = get_close_matches(str(method), SYNC_METHODS, n=1)
        raise ValueError(f"method must be one of {SYNC_METHODS}, got {method!r}."
                         + (f" Did you mean {close[0]!r}?" if close else ""))
    if search_s <= 0 or not 0 < ambiguity_ratio < 1 or not 0 < event_ambiguity_ratio < 1:
        raise ValueError("search_s must be > 0, ambiguity_ratio and event_ambiguity_ratio in (0, 1)")


def _choose_method(trial: Trial, log, method: str, contacts, *, trigger_channel, threshold_n: float,
                   markers) -> tuple[str, list | None]:
    """The method to run and the plate contacts found on the way: ``"auto"`` takes a trigger when both sides
    have one, else xcorr when an instrumented foot has a clean plate contact, else events."""
    if method != "auto":
        return method, contacts
    info = log.trigger_info or {}
    has_log_trig = log.trigger is not None and find_trigger_edges(
        log.time, log.trigger.data, threshold=info.get("threshold")).size > 0
    has_c3d_trig = mocap_trigger(trial, trigger_channel or info.get("c3d_channel")) is not None
    if has_log_trig and has_c3d_trig:
        return "trigger", contacts
    if contacts is None and trial.forceplates:
        from ..gait.contacts import assign_plate_contacts

        contacts = assign_plate_contacts(trial, threshold_n=threshold_n, markers=markers)
    feet = log_feet(log)
    if contacts and any(c.clean and c.side in feet for c in contacts):
        return "xcorr", contacts
    return "events", contacts


def _plate_contacts(trial: Trial, contacts, *, threshold_n: float, markers) -> list:
    """The plate contacts for xcorr (:func:`slippipe.gait.contacts.assign_plate_contacts` unless given)."""
    if trial.analog is None or not trial.forceplates:
        raise SyncError(f"xcorr: trial {trial.trial_id!r} has no force plates; use method='events' or 'trigger'.")
    if contacts is None:
        from ..gait.contacts import assign_plate_contacts

        contacts = assign_plate_contacts(trial, threshold_n=threshold_n, markers=markers)
    return contacts


# ----------------------------------------------------------------------------------------------
# does the log belong to the trial?
# ----------------------------------------------------------------------------------------------
def _check_belongs(trial, log, res: SyncResult, *, threshold_n, markers, tolerance_s, min_evidence,
                   load_range_bw, min_events: int = 3, bias_max_s: float = 0.03, contacts=None,
                   onset_tolerance_s: float = 0.02) -> SyncResult:
    """Refuse (SyncError) a result the evidence does not support; add what was checked to the message.

    The shoe's contact events must agree with the capture's kinematic events (:func:`event_evidence`) for
    plate cross-correlation and event syncs: one plate contact plus a correlation is one piece of evidence.
    A trigger is its own evidence: there the event check only refuses a clear contradiction (fewer than half
    of at least 3 checked events matched). A plate cross-correlation must also put the shoe's contact onset
    within ``onset_tolerance_s`` of every clean plate contact's (:func:`plate_onsets`).
    """
    notes = _check_amplitudes(trial, log, load_range_bw)
    shoe = shoe_events(log, threshold_n=threshold_n)
    ev = event_evidence(trial, log, res, threshold_n=threshold_n, markers=markers, tolerance_s=tolerance_s,
                        bias_max_s=bias_max_s, shoe=shoe)
    name = getattr(log, "path", "?")
    onsets = plate_onsets(log, res, contacts, shoe=shoe) if res.method == "xcorr" else []
    notes += _check_onsets(name, res, onsets, onset_tolerance_s)
    notes += _check_events(trial, name, res, ev, tolerance_s=tolerance_s, min_events=min_events)
    if res.method == "xcorr":
        notes.append(_check_independent(res, ev is not None and ev.passes(min_events), min_evidence))
    params = dict(res.params, event_check={
        "n_events_matched": ev.n_matched if ev else 0, "n_events_checked": ev.n_checked if ev else 0,
        "event_tolerance_s": tolerance_s, "event_residual_rms_s": ev.residual_rms_s if ev else math.nan,
        "event_bias_max_s": bias_max_s, "min_events": min_events, "onset_tolerance_s": onset_tolerance_s,
        "plate_onset_diffs_s": [o[2] for o in onsets],
        "bias_s": dict(ev.bias_s) if ev else {}, "n_shoe_events": ev.n_shoe if ev else 0,
        "n_kinematic_events": ev.n_kinematic if ev else 0, "n_events_unpaired": ev.n_unpaired if ev else 0,
        "exchanged": bool(ev.exchanged) if ev else False,
        "unmatched": [list(u) for u in ev.unmatched] if ev else []})
    return replace_result(res, message=res.message + " Checks: " + "; ".join(notes) + ".", params=params)


def _check_onsets(name, res: SyncResult, onsets: list, onset_tolerance_s: float) -> list[str]:
    """xcorr: every clean plate contact's onset within ``onset_tolerance_s`` of the shoe's, or SyncError."""
    bad = [o for o in onsets if not abs(o[2]) <= onset_tolerance_s]
    if bad:
        raise SyncError(f"shoe log {name}: at offset {res.offset_s:.4f} s (xcorr) its contact onsets miss the "
                        f"plate contacts' by more than {1e3 * onset_tolerance_s:.0f} ms ("
                        + ", ".join(f"{o[0]} at {o[1]:.3f} s: {1e3 * o[2]:+.0f} ms" for o in bad)
                        + "): the same heel impact reaches both sensors at once; the log may belong to another "
                        "trial; not synced.")
    if onsets:
        return [f"{len(onsets)} plate onset(s) within {1e3 * max(abs(o[2]) for o in onsets):.1f} ms of the shoe's"]
    return []


def _check_events(trial, name, res: SyncResult, ev: EventEvidence | None, *, tolerance_s: float,
                  min_events: int) -> list[str]:
    """The gait-event check of a result (a trigger only refuses a clear contradiction), or SyncError."""
    if ev is None:
        if res.method != "trigger":
            raise SyncError(f"shoe log {name}: the capture {trial.trial_id!r} gives no kinematic gait events "
                            f"(foot or pelvis markers missing) to check the shoe's contacts against; {res.method} "
                            "evidence alone is not enough: not synced. Use a trigger.")
        return ["no kinematic events to check the shoe's contacts"]
    if res.method == "trigger":
        if ev.n_checked >= 3 and ev.n_matched < 0.5 * ev.n_checked:
            raise SyncError(f"shoe log {name}: its contacts do not match the capture's gait events "
                            f"({ev.n_matched} of {ev.n_checked} within {1e3 * tolerance_s:.0f} ms) at the "
                            f"trigger's offset {res.offset_s:.4f} s: swapped feet, or a trigger of another "
                            "trial; not synced")
    elif not ev.passes(min_events):
        why = "" if ev.n_matched == ev.n_checked else ": the log may belong to another trial"
        if ev.n_matched == ev.n_checked and (len(ev.feet_matched) < 2 or ev.n_matched < min_events):
            why = (f": at least {min_events} events on both feet are needed" if len(ev.feet_matched) < 2 else
                   f": at least {min_events} are needed") + _short_capture(trial)
        elif ev.n_matched == ev.n_checked:
            why = f": {ev.n_unpaired} events have no counterpart within {1e3 * _UNPAIRED_S:.0f} ms"
        raise SyncError(f"shoe log {name}: its contacts do not match the capture's gait events "
                        f"({ev.n_matched} of {ev.n_checked} within {1e3 * tolerance_s:.0f} ms, both feet "
                        f"{'matched' if len(ev.feet_matched) == 2 else 'not matched'}){why}; not synced. "
                        f"At offset {res.offset_s:.4f} s ({res.method}): " + ev.describe() + "; unmatched: "
                        + ", ".join(f"{u[0]} {u[1]} {u[2]} at {u[3]:.3f} s ({1e3 * u[4]:+.0f} ms)"
                                    for u in ev.unmatched[:6]) + ".")
    return [ev.describe()]


def _short_capture(trial) -> str:
    """What a capture too short for the gait-event check can do instead (slip-falls end at the harness catch)."""
    t = np.asarray(trial.points.time, dtype=float)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    if span - 2 * _EVENT_GUARD_S > 1.5:
        return ""
    return (f" (the capture lasts {span:.2f} s, and events within {_EVENT_GUARD_S:g} s of its ends are not "
            "checked: a capture this short, such as a slip-fall ending at the harness catch, needs a sync "
            "trigger in the log and the C3D, docs/forcelog.md)")


def _check_independent(res: SyncResult, events_agree: bool, min_evidence: int) -> str:
    """xcorr: at least ``min_evidence`` independent pieces of evidence (plate contacts, the event sequence)."""
    n_plate = int(res.params.get("n_contacts_agreeing", res.n_matches))
    n_ev = n_plate + int(events_agree)
    if n_ev < min_evidence:
        raise SyncError(f"xcorr: {n_plate} plate contact(s)" + (" and the kinematic event sequence"
                        if events_agree else "") + f" support offset {res.offset_s:.4f} s: fewer than "
                        f"{min_evidence} independent pieces of evidence (one stance-shaped match is not proof "
                        "that the log belongs to this trial). Use a trigger, or a trial with more plate "
                        "contacts or foot markers.")
    return f"{n_ev} independent pieces of evidence agree"


def _load_peak_n(log, foot: str) -> float:
    """Typical stance peak of a shoe: the 99th percentile of |F| over the log, N."""
    f = shoe_magnitude(log, foot)
    f = f[np.isfinite(f)]
    return float(np.percentile(f, 99)) if f.size else 0.0


def _check_amplitudes(trial: Trial, log, load_range_bw: tuple[float, float]) -> list[str]:
    """Shoe peaks against body weight (or, without a body mass, the plate peaks); raises on a mismatch."""
    notes = []
    mass = float(getattr(trial.subject, "mass_kg", float("nan")))
    peaks = {f: _load_peak_n(log, f) for f in log_feet(log)}
    if np.isfinite(mass) and mass > 0:
        ref, what = 9.81 * mass, f"body weight ({mass:.4g} kg x g = {9.81 * mass:.0f} N)"
    else:
        plate_peaks = [float(np.nanmax(np.linalg.norm(p.force, axis=1))) for p in trial.forceplates
                       if np.isfinite(p.force).any()]
        plate_peaks = [p for p in plate_peaks if p > 100.0]
        if not plate_peaks:
            notes.append("amplitude check skipped: no body mass and no loaded plate in the trial")
            return notes
        ref, what = float(np.median(plate_peaks)), f"the median plate peak ({np.median(plate_peaks):.0f} N)"
    lo, hi = load_range_bw
    for f, pk in peaks.items():
        if not lo * ref <= pk <= hi * ref:
            raise SyncError(f"the log {log.path} does not fit trial {trial.trial_id!r}: the {f} shoe peaks at "
                            f"{pk:.0f} N, {pk / ref:.2g} times {what}; a walking stance peaks at {lo:g}-{hi:g} "
                            "times that. A flat log, a log of another subject, or a wrong force unit?")
    notes.append("shoe peaks " + ", ".join(f"{f} {pk / ref:.2f}" for f, pk in peaks.items()) + f" x {what}")
    return notes

