"""Gait-event evidence of a sync: the shoe's contact events against the capture's kinematic events.

Shoe contact onsets/ends (:func:`shoe_events`) and kinematic foot strikes/offs (:func:`kinematic_events`, Zeni
et al. 2008, with the slips of :func:`kinematic_slips` set aside), checked against each other at a candidate
clock mapping (:func:`event_evidence`, issue 22); each clean plate contact's onset against the shoe's
(:func:`plate_onsets`); and the ``"events"`` sync method, which finds the mapping from the events alone by a
vote over candidate offsets (coarser: kinematic events carry biases of a frame or two).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SyncError
from ..trial import SIDES, Table, Trial
from .clock import SyncResult, decide_drift, fit_clock, quality_score
from .feet import foot_points, log_feet, pelvis_centre

__all__ = ["EventEvidence", "estimate_events_sync", "event_evidence", "kinematic_events", "kinematic_slips",
           "plate_onsets", "shoe_events"]

_KINEMATIC_BIAS_S = 0.015  # s: typical bias of marker-based gait events against force-plate events
_EVENT_FILTER_HZ = 6.0  # Hz: marker low-pass before the kinematic events (the events stage filters at 4-15 Hz)
_EVENT_GUARD_S = 0.4  # s: kinematic extrema this close to the trial's ends are cut by it (ktk walk: a strike 0.39 s from the end +44 ms late)
_UNPAIRED_S = 0.15  # s: beyond this from any counterpart an event is missed by a detector, not mis-timed
_MAX_UNPAIRED = 1  # events without a counterpart allowed in a trial (inside the kinematic events' span) ...
_MAX_UNPAIRED_FRACTION = 0.05  # ... or this fraction of the matched ones (the detector misses 4 %)
_EVENT_COVER_S = 0.04  # s: a shoe event next to a log gap (or a gap around a kinematic event) is not checked
#: m: a heel-marker slide this long is a slip. The heel marker of a foot rolling over a rounded shoe slides
#: 2.2-3.3 cm in every stance of the simulated walks (98 stances of 20 subjects, 1.55-1.95 m) and up to 3.0 cm
#: on the public walks (58 stances), 3.5 cm at most in the normal stances of slip trials; the marker slides of
#: the 2026-12-25 battery's slips of 1.4-2.6 cm are 3.8-5.0 cm (the slide adds to the roll). At 5 cm, the limit
#: before, the kinematic foot offs after 5 of those slips were checked, 94-121 ms late against the simulator's
#: truth, and refused the right log (docs/forcelog.md, "Slip trials").
_SLIP_M = 0.04
_SLIP_AFTER_S = 0.1  # s: the other foot's events are set aside until this long after a slip's end
_KINDS = ("foot_strike", "foot_off")


def _event_filter(rate_hz: float):
    from ..methods.filtering import lowpass

    if rate_hz <= 4 * _EVENT_FILTER_HZ:
        return lambda x: x
    return lambda x: lowpass(x, cutoff_hz=_EVENT_FILTER_HZ, fs_hz=rate_hz, short_runs="keep")


def kinematic_events(trial: Trial, *, markers=None) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Foot strikes and foot offs of each foot from the markers, as slippipe's events stage finds them.

    Zeni et al. (2008) extrema (:func:`slippipe.gait.kinematic_events.detect_kinematic_events`) on markers
    low-passed at 6 Hz (zero-lag Butterworth, order 4), strikes moved to the heel's landing
    (:func:`slippipe.gait.kinematic_events.refine_foot_strikes`, the ``zeni-velocity`` method): against 25
    accepted plate contacts of 13 public walks, strikes -2.8 +- 17.2 ms, offs +4.3 +- 16.8 ms (docs/accuracy.md).

    Returns
    -------
    dict of side to (strikes, offs) or None
        Times in s on the motion-capture clock; None when the foot or pelvis markers are missing.
    """
    from ..errors import MarkerSetError
    from ..gait.kinematic_events import detect_kinematic_events, refine_foot_strikes

    tm = np.asarray(trial.points.time, dtype=float)
    if tm.size < 10:
        return None
    filt = _event_filter(float(trial.points.rate_hz))
    try:
        pelvis = filt(pelvis_centre(trial, markers))
        out = {}
        for f in SIDES:
            pts = foot_points(trial, f, markers=markers)
            heel, toe = filt(pts["heel"]), filt(pts["toe"])
            fs, fo = detect_kinematic_events(tm, heel, toe, pelvis)
            out[f] = (refine_foot_strikes(tm, heel, fs), np.asarray(fo, dtype=float))
    except (KeyError, ValueError, MarkerSetError):
        return None
    return out


def kinematic_slips(trial: Trial, kin: dict, *,
                    markers=None) -> list[tuple[str, float, float, float, float]]:
    """Heel-marker slides of at least 4 cm in the capture, from the markers alone: (foot, strike, slide end,
    next strike, recovery foot off).

    :func:`slippipe.gait.slips.detect_slips` on the heel low-passed at 6 Hz, in the pelvis's direction of
    travel, with the stances of ``kin`` (:func:`kinematic_events`). The kinematic foot offs after a slip are
    no gait events to check a log against: Zeni's toe-off is an extremum of the toe against a pelvis that the
    slip has slowed, 94 ms late in the sample slip trial sub-sim02, 94-121 ms after the slips of the
    2026-12-25 battery. The perturbation lasts through the recovery step: at the other foot's foot off that
    ends its first stance after the slip (the recovery foot off, the last element; inf when the capture has
    none) both detectors move, in 8 of the battery's 20 slip recoveries: the kinematic one 40-49 ms late and
    the shoe's 29-77 ms early against the simulator's truth (the foot unloads slowly, under the 20 N contact
    threshold well before it leaves the floor), 41-92 ms apart after the kind's bias, so the right log was
    refused. 4 cm keeps the 2.2-3.5 cm slides of a heel marker rolling over a rounded shoe as ordinary
    stances (:data:`_SLIP_M`).
    """
    from ..gait.slips import detect_slips

    tm = np.asarray(trial.points.time, dtype=float)
    filt = _event_filter(float(trial.points.rate_hz))
    try:
        px = pelvis_centre(trial, markers)[:, 0]
    except (KeyError, ValueError):
        return []
    dpx = np.diff(px)
    direction = float(np.sign(np.nanmean(dpx))) if np.isfinite(dpx).any() else 1.0
    out = []
    for f, (fs, fo) in kin.items():
        try:
            heel = filt(foot_points(trial, f, markers=markers)["heel"])
        except (KeyError, ValueError):
            continue
        for s in detect_slips(tm, heel, fs, fo, side=f, direction=direction or 1.0, min_distance_m=_SLIP_M):
            later = np.asarray(fs, dtype=float)[np.asarray(fs, dtype=float) > s.strike_time + 0.05]
            out.append((f, float(s.strike_time), float(s.t_end), float(later[0]) if later.size else math.inf,
                        _recovery_off(kin, f, float(s.strike_time))))
    return out


def _recovery_off(kin: dict, f: str, t_strike: float) -> float:
    """The other foot's first kinematic foot off after its first strike after ``t_strike`` (inf without one)."""
    other = [g for g in kin if g != f]
    if not other:
        return math.inf
    strikes, offs = (np.asarray(a, dtype=float) for a in kin[other[0]])
    s1 = strikes[strikes > t_strike]
    o1 = offs[offs > s1[0]] if s1.size else offs[:0]
    return float(o1[0]) if o1.size else math.inf


@dataclass(frozen=True)
class EventEvidence:
    """The shoe's own contacts against the capture's kinematic gait events at a candidate clock mapping.

    Parameters
    ----------
    n_matched : int
        Pairs (same foot, same kind) within ``tolerance_s`` of the kind's common bias.
    n_checked : int
        Events checked: the shoe's contact events inside the checked window and the kinematic events there
        (a matched pair counts once), minus the events without any counterpart (``n_unpaired``).
    n_shoe, n_kinematic : int
        Events of each source inside the window.
    tolerance_s : float
        Largest |residual| of a matched pair after the kind's bias, s.
    residual_rms_s : float
        RMS residual of the matched pairs after the bias, s (NaN without pairs).
    bias_s : dict of str to float
        Per kind (``"foot_strike"``, ``"foot_off"``), kinematic minus shoe time, s.
    feet_matched : tuple of str
        Feet with at least one matched pair.
    exchanged : bool
        Strikes and offs of the kinematic rule read the other way round (treadmill).
    unmatched : tuple of (str, str, str, float, float)
        Events left unpaired: source (``"shoe"`` or ``"kinematic"``), foot, kind, mocap time (s) and the
        residual to the nearest event of the other source after the bias (s; NaN without one).
    n_unpaired : int
        Unmatched events with no counterpart of their foot and kind within 0.15 s (a kinematic event the
        detector missed, 4 % on the public walks, or an extra one): not in ``n_checked``.
    pairs : tuple of (str, str, float, float)
        Matched pairs: foot, kind, kinematic time (s, mocap clock) and residual after the kind's bias (s).
    n_excluded : int
        Events set aside around a slip (:func:`kinematic_slips`).
    """

    n_matched: int
    n_checked: int
    n_shoe: int
    n_kinematic: int
    tolerance_s: float
    residual_rms_s: float
    bias_s: dict
    feet_matched: tuple
    exchanged: bool = False
    unmatched: tuple = ()
    n_unpaired: int = 0
    pairs: tuple = ()
    n_excluded: int = 0

    def passes(self, min_events: int) -> bool:
        """Every checked event matched, at least ``min_events`` of them, on both feet of the log."""
        return (self.n_matched == self.n_checked and self.n_matched >= min_events and len(self.feet_matched) == 2
                and self.n_unpaired <= max(_MAX_UNPAIRED, _MAX_UNPAIRED_FRACTION * self.n_matched))

    def describe(self) -> str:
        return (f"{self.n_matched} of {self.n_checked} gait events within {1e3 * self.tolerance_s:.0f} ms "
                f"({self.n_shoe} shoe, {self.n_kinematic} kinematic, {self.n_unpaired} without a counterpart, "
                f"{self.n_excluded} set aside at slips; rms {1e3 * self.residual_rms_s:.3g} ms; bias "
                + ", ".join(f"{k} {1e3 * v:+.3g} ms" for k, v in self.bias_s.items()) + ")")


def _covered(t_log_grid: np.ndarray, valid: np.ndarray, t: np.ndarray, half_s: float) -> np.ndarray:
    """Whether the log has valid samples all along [t - half_s, t + half_s] (logger clock)."""
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    bad = np.concatenate([[0], np.cumsum(~valid)])
    i0 = np.searchsorted(t_log_grid, t - half_s, side="left")
    i1 = np.searchsorted(t_log_grid, t + half_s, side="right")
    inside = (t - half_s >= t_log_grid[0]) & (t + half_s <= t_log_grid[-1])
    return inside & (bad[i1] - bad[i0] == 0)


@dataclass(frozen=True)
class _ShoeEvents:
    """A log's contact onsets/ends per foot (logger clock), with its sample grid and valid samples."""

    time: np.ndarray
    valid: dict
    events: dict  # (foot, kind) -> logger times


def shoe_events(log, *, threshold_n: float = 20.0) -> _ShoeEvents:
    """The shoe's contact onsets and ends (:func:`slippipe.gait.contacts.detect_force_events` on the
    ankle-frame normal force, at the log's rate), per foot, on the logger's clock."""
    from ..gait.contacts import detect_force_events

    t_log = np.asarray(log.time, dtype=float)
    valid, events = {}, {}
    for f in log_feet(log):
        force, _ = log.foot_wrench(f)
        fn = np.asarray(force[:, 1], dtype=float)
        on, off = (np.asarray(x, dtype=float) for x in detect_force_events(t_log, fn, threshold_n=threshold_n))
        valid[f] = np.isfinite(fn)
        events[(f, "foot_strike")], events[(f, "foot_off")] = on, off
    return _ShoeEvents(t_log, valid, events)


def _pair(tk: np.ndarray, ts: np.ndarray, bias: float, tol: float):
    """One-to-one pairs (i, j, residual) of kinematic ``tk`` and shoe ``ts`` within ``tol`` of ``bias``."""
    if not tk.size or not ts.size:
        return []
    r = (tk[:, None] - ts[None, :]) - bias
    used_k, used_s, out = set(), set(), []
    for flat in np.argsort(np.abs(r), axis=None):
        i, j = np.unravel_index(flat, r.shape)
        if abs(r[i, j]) > tol:
            break
        if i in used_k or j in used_s:
            continue
        used_k.add(i)
        used_s.add(j)
        out.append((int(i), int(j), float(r[i, j])))
    return out


def event_evidence(trial: Trial, log, res: SyncResult, *, threshold_n: float = 20.0, markers=None,
                   tolerance_s: float = 0.04, bias_max_s: float = 0.03, kin=None, shoe=None,
                   slips=None) -> EventEvidence | None:
    """Check the shoe's contacts against the capture's kinematic events at the mapping of ``res``.

    Inside the window where both can be seen (the trial minus 0.3 s at each end, where the log covers it),
    every shoe contact onset/end (:func:`shoe_events`, mapped with ``res``) must pair with a kinematic event
    of the same foot and kind (:func:`kinematic_events`), and every kinematic event with a shoe event; the
    counterpart may lie outside the window. Shoe events next to a gap of the log, kinematic events during
    one, and the events of a slip's stance (the slipping foot's off, the other foot's events until 0.1 s
    after the slide, and its foot off of the recovery step, :func:`kinematic_slips`) are not checked. Kinematic events of a trial carry a common
    bias per kind (docs/accuracy.md: e.g. HC002D06 strikes -27 ms, offs +22 ms): per kind, the median of
    the nearest-pair differences within ``bias_max_s + tolerance_s``, clipped to ``+-bias_max_s``, is
    removed, and a pair matches when its residual is within ``tolerance_s``. Pairing is one-to-one, nearest
    first. ``kin``, ``shoe`` and ``slips`` may be given precomputed (a scan over candidate offsets).

    Returns
    -------
    EventEvidence or None
        None when the markers give no kinematic events.
    """
    kin = kinematic_events(trial, markers=markers) if kin is None else kin
    if kin is None:
        return None
    shoe = shoe_events(log, threshold_n=threshold_n) if shoe is None else shoe
    slips = kinematic_slips(trial, kin, markers=markers) if slips is None else slips
    checked = _checked_events(trial, kin, shoe, slips, res)
    straight = _score(checked, False, tolerance_s=tolerance_s, bias_max_s=bias_max_s)
    # without a travelling pelvis (treadmill) the kinematic rule may take strikes for offs: both readings there
    if _pelvis_travel_m(trial, markers) < 0.5:
        exchanged = _score(checked, True, tolerance_s=tolerance_s, bias_max_s=bias_max_s)
        if (exchanged.n_matched - exchanged.n_checked, exchanged.n_matched) > \
                (straight.n_matched - straight.n_checked, straight.n_matched):
            return exchanged
    return straight


def _pelvis_travel_m(trial: Trial, markers) -> float:
    """How far the pelvis centre moves along x over the trial, m (0 without pelvis markers)."""
    try:
        px = pelvis_centre(trial, markers)[:, 0]
        return float(np.nanmax(px) - np.nanmin(px)) if np.isfinite(px).any() else 0.0
    except (KeyError, ValueError):
        return 0.0


@dataclass(frozen=True)
class _Checked:
    """The events of both sources per (foot, kind), on the mocap clock, and which of them are checked."""

    feet: list
    a: float                 # the checked window [a, b], s (mocap clock)
    b: float
    shoe_all: dict           # (foot, kind) -> shoe event times (the counterparts)
    shoe_checked: dict       # (foot, kind) -> bool mask of the checked ones
    kin_all: dict
    kin_checked: dict
    n_excluded: int          # events set aside at slips


def _set_aside(slips, f: str, k: str, t: np.ndarray) -> np.ndarray:
    """Events of foot ``f`` and kind ``k`` at ``t`` that a slip's stance sets aside (:func:`kinematic_slips`)."""
    out = np.zeros(t.shape, dtype=bool)
    for sf, t_strike, t_end, t_next, t_recovery_off in slips:
        if sf == f and k == "foot_off":
            out |= (t > t_strike) & (t < t_next)
        elif sf != f:
            out |= (t > t_strike) & (t < t_end + _SLIP_AFTER_S)
            if k == "foot_off":   # the recovery step's foot off, the shoe's as far before it as a counterpart
                out |= (t > t_strike) & (t <= t_recovery_off + _UNPAIRED_S)
    return out


def _checked_events(trial: Trial, kin: dict, shoe: _ShoeEvents, slips, res: SyncResult) -> _Checked:
    """All events (counterparts) and the checked ones: inside the window, away from log gaps and slips."""
    tm = np.asarray(trial.points.time, dtype=float)
    a, b = tm[0] + _EVENT_GUARD_S, tm[-1] - _EVENT_GUARD_S
    feet = [f for f in SIDES if f in shoe.valid]
    sh_all, sh_chk, kn_all, kn_chk = {}, {}, {}, {}
    n_excl = 0
    for f in feet:
        for k in _KINDS:
            tl = shoe.events[(f, k)]
            ts = res.to_mocap(tl)
            ok = _covered(shoe.time, shoe.valid[f], tl, _EVENT_COVER_S) & (ts >= a) & (ts <= b)
            ex = _set_aside(slips, f, k, ts) & ok
            sh_all[(f, k)], sh_chk[(f, k)] = ts, ok & ~ex
            tk = np.asarray(kin.get(f, ((), ()))[_KINDS.index(k)], dtype=float)
            okk = (tk >= a) & (tk <= b) & _covered(shoe.time, shoe.valid[f], res.to_log(tk), _EVENT_COVER_S)
            exk = _set_aside(slips, f, k, tk) & okk
            kn_all[(f, k)], kn_chk[(f, k)] = tk, okk & ~exk
            n_excl += int(ex.sum() + exk.sum())
    return _Checked(feet, a, b, sh_all, sh_chk, kn_all, kn_chk, n_excl)


_SWAP = {"foot_strike": "foot_off", "foot_off": "foot_strike"}


def _kind_bias(ch: _Checked, k: str, kk: str, *, tolerance_s: float, bias_max_s: float) -> float:
    """The common bias of kinematic kind ``kk`` against shoe kind ``k``: the median nearest-pair difference
    within ``bias_max_s + tolerance_s``, clipped to ``+-bias_max_s`` (0 without one)."""
    diffs = []
    for f in ch.feet:
        tk, ts = ch.kin_all[(f, kk)], ch.shoe_all[(f, k)]
        if ts.size:
            for t in tk[ch.kin_checked[(f, kk)]]:
                j = int(np.argmin(np.abs(ts - t)))
                diffs.append(float(t - ts[j]))
    d = np.array(diffs)
    gated = d[np.abs(d) <= bias_max_s + tolerance_s] if d.size else d
    return float(np.clip(np.median(gated), -bias_max_s, bias_max_s)) if gated.size else 0.0


def _unmatched(ch: _Checked, f: str, k: str, tk, ts, ck, cs, used_k: set, used_s: set, bk: float) -> list:
    """The checked events of foot ``f`` left unpaired: (source, foot, kind, time, residual to the nearest)."""
    out = []
    for src, t_own, chk, used, t_oth, sgn in (("kinematic", tk, ck, used_k, ts, 1.0),
                                              ("shoe", ts, cs, used_s, tk, -1.0)):
        for i in np.flatnonzero(chk):
            if i in used:
                continue
            near = sgn * (t_own[i] - t_oth) - bk if t_oth.size else np.array([math.nan])
            j = int(np.argmin(np.abs(near)))
            # a kinematic event within 0.3 s of the trial's ends may pair, but it does not count
            # against a shoe event: extrema there are cut by the record's end (ktk walk: +59 ms)
            if src == "shoe" and t_oth.size and not ch.a <= t_oth[j] <= ch.b:
                near = np.array([math.nan])
                j = 0
            out.append((src, f, k, float(t_own[i]), float(near[j])))
    return out


def _score(ch: _Checked, exchange: bool, *, tolerance_s: float, bias_max_s: float) -> EventEvidence:
    """Pair the events per foot and kind (kinds exchanged when ``exchange``) and count what matched."""
    n_match = n_kin = n_shoe = 0
    pairs, bias, feet_ok, unmatched = [], {}, set(), []
    for k in _KINDS:
        kk = _SWAP[k] if exchange else k
        bk = bias[k] = _kind_bias(ch, k, kk, tolerance_s=tolerance_s, bias_max_s=bias_max_s)
        for f in ch.feet:
            tk, ts = ch.kin_all[(f, kk)], ch.shoe_all[(f, k)]
            ck, cs = ch.kin_checked[(f, kk)], ch.shoe_checked[(f, k)]
            n_kin += int(ck.sum())
            n_shoe += int(cs.sum())
            used_k, used_s = set(), set()
            for i, j, r in _pair(tk, ts, bk, tolerance_s):
                used_k.add(i)
                used_s.add(j)
                if ck[i] or cs[j]:
                    n_match += 1
                    pairs.append((f, k, float(tk[i]), r))
                    feet_ok.add(f)
            unmatched += _unmatched(ch, f, k, tk, ts, ck, cs, used_k, used_s, bk)
    # a matched pair with both events checked was counted once above; events outside the window
    # matched to a checked one are fine
    rms = float(np.sqrt(np.mean(np.square([p[3] for p in pairs])))) if pairs else math.nan
    # an event with no counterpart of its foot and kind within `_UNPAIRED_S` is a kinematic event missed
    # (or an extra one), not a mis-timed one: set aside and counted, not checked
    far = [u for u in unmatched if not abs(u[4]) <= _UNPAIRED_S]
    near = [u for u in unmatched if abs(u[4]) <= _UNPAIRED_S]

    def beyond(u) -> bool:
        # a shoe event before the first or after the last kinematic event of its foot and kind: the
        # markers' extrema at the ends of a record are missed (long walks: 3-5 of ~250 events)
        tk = ch.kin_all[(u[1], _SWAP[u[2]] if exchange else u[2])]
        return u[0] == "shoe" and (not tk.size or u[3] < tk.min() or u[3] > tk.max())

    n_far = sum(not beyond(u) for u in far)
    return EventEvidence(n_match, n_match + len(near), n_shoe, n_kin, tolerance_s, rms, bias,
                         tuple(f for f in ch.feet if f in feet_ok), exchange, tuple(near + far), n_far,
                         tuple(sorted(pairs, key=lambda p: p[2])), ch.n_excluded)


def plate_onsets(log, res: SyncResult, contacts, *, shoe: _ShoeEvents) -> list[tuple[str, float, float]]:
    """Each clean plate contact's onset against the shoe's nearest contact onset of that foot at ``res``.

    Returns (foot, plate onset on the mocap clock, shoe onset minus plate onset) in s, for the contacts of
    instrumented feet where the log has valid samples within 40 ms of both onsets (NaN without a shoe onset).
    The same heel impact crosses the 20 N threshold of both sensors: on the 28 genuine logs of the same-subject
    battery the onsets agree within 8 ms at 42 of 44 contacts, 14 ms at worst (docs/forcelog.md §8).
    """
    out = []
    for c in contacts or ():
        if not c.clean or c.side not in shoe.valid:
            continue
        tl = shoe.events[(c.side, "foot_strike")]
        ok = _covered(shoe.time, shoe.valid[c.side], tl, _EVENT_COVER_S)
        if not _covered(shoe.time, shoe.valid[c.side], res.to_log(np.array([c.t_on])), _EVENT_COVER_S)[0]:
            continue
        on = res.to_mocap(tl)
        if not on.size:
            out.append((c.side, float(c.t_on), math.nan))
            continue
        j = int(np.argmin(np.abs(on - c.t_on)))
        if ok[j]:
            out.append((c.side, float(c.t_on), float(on[j] - c.t_on)))
    return out


# ----------------------------------------------------------------------------------------------
# the "events" method
# ----------------------------------------------------------------------------------------------
def estimate_events_sync(trial, log, *, lo, hi, event_ambiguity_ratio, estimate_drift, drift_bound_ppm,
                         threshold_n, markers, event_tolerance_s, params) -> SyncResult:
    """The ``"events"`` method: shoe contact events matched to kinematic foot strikes/offs inside ``[lo, hi]``."""
    kin, shoe = _event_lists(trial, log, markers=markers, threshold_n=threshold_n)
    scored = _vote_events(trial, log, kin, shoe, lo=lo, hi=hi, tol=event_tolerance_s)
    best, ratio, second = _best_offset(scored, tol=event_tolerance_s, event_ambiguity_ratio=event_ambiguity_ratio)
    pairs = best[2]
    ul = np.array([p[2] for p in pairs])
    um = np.array([p[3] for p in pairs])
    res0 = um - ul - best[1]
    s_each = max(float(np.std(res0)), 0.5 / trial.points.rate_hz)
    sig = np.full(ul.size, s_each)
    est, why = decide_drift(estimate_drift, ul, sig, drift_bound_ppm)
    off, d, s_off, s_d, est, res = fit_clock(ul, um - ul, sig, estimate_drift=est, drift_bound_ppm=drift_bound_ppm)
    # kinematic events (Zeni et al. 2008) carry a bias against force events of a frame or two and ~15 ms in
    # mean (strike and off biases differ); the uncertainty keeps both as a floor
    s_off = math.hypot(s_off, 1.0 / trial.points.rate_hz, _KINEMATIC_BIAS_S)
    rms = float(np.sqrt(np.mean(res**2)))
    frac = len(pairs) / max(len(kin), 1)
    q = quality_score(frac * (1.0 - min(1.0, rms / event_tolerance_s)), ratio)
    table = Table({"foot": np.array([p[0] for p in pairs]), "kind": np.array([p[1] for p in pairs]),
                   "t_log": ul, "t_mocap": um, "residual": res}, {"t_log": "s", "t_mocap": "s", "residual": "s"},
                  {"match_kind": "gait event"})
    msg = (f"events: {len(pairs)} of {len(kin)} kinematic events matched to shoe contact events (rms "
           f"{rms * 1e3:.3g} ms, second-best offset matches {second}); {why}.")
    params = dict(params, event_tolerance_s=event_tolerance_s, threshold_n=threshold_n)
    return SyncResult("events", off, d, s_off, s_d, q, len(pairs), msg, True, est, ratio, table, params)


def _event_lists(trial, log, *, markers, threshold_n: float) -> tuple[list, list]:
    """Kinematic and shoe events of the log's feet, each ``(foot, kind, time)``; raises without either."""
    feet = log_feet(log)
    pelvis_centre(trial, markers)  # raises MarkerSetError naming the missing pelvis markers
    kin_ev = kinematic_events(trial, markers=markers)
    if kin_ev is None:
        for f in feet:
            foot_points(trial, f, markers=markers)  # raises naming the missing foot markers
        raise SyncError(f"events: trial {trial.trial_id!r} gives no kinematic gait events.")
    found = shoe_events(log, threshold_n=threshold_n).events
    kin, shoe = [], []
    for f in feet:
        fs, fo = kin_ev[f]
        on, off = found[(f, "foot_strike")], found[(f, "foot_off")]
        kin += [(f, "foot_strike", t) for t in fs] + [(f, "foot_off", t) for t in fo]
        shoe += [(f, "foot_strike", t) for t in on] + [(f, "foot_off", t) for t in off]
    if not kin or not shoe:
        raise SyncError(f"events: {len(kin)} kinematic event(s) in trial {trial.trial_id!r} and {len(shoe)} shoe "
                        f"contact event(s) in {log.path}; both are needed.")
    return kin, shoe


def _vote_events(trial, log, kin: list, shoe: list, *, lo: float, hi: float, tol: float) -> list:
    """Score every candidate offset: ``(share, n_pairs, -std, offset, pairs)``; raises when none pairs.

    A vote over offsets, pairing only events of the same foot and kind; a candidate scores the share of the
    events inside the overlap of both records that it pairs (matched / union), so that an alignment which only
    loses events at the edges of a shorter overlap is seen as just as good (periodic gait).
    """
    tm = np.asarray(trial.points.time, dtype=float)
    keys = sorted({(k[0], k[1]) for k in kin})
    tk_all = np.array([k[2] for k in kin])
    ts_all = np.array([s[2] for s in shoe])
    t_l0, t_l1 = float(log.time[0]), float(log.time[-1])
    guard = 0.3  # s: kinematic extrema are not detected this close to the trial's ends
    cands = np.unique([k[2] - s[2] for k in kin for s in shoe if k[:2] == s[:2]])
    cands = cands[(cands >= lo - tol) & (cands <= hi + tol)]
    scored = []
    for c in cands:
        pairs = []
        for key in keys:
            tk = np.array([k[2] for k in kin if k[:2] == key])
            ts = np.array([s[2] for s in shoe if s[:2] == key])
            if ts.size == 0:
                continue
            for t in tk:
                j = int(np.argmin(np.abs(ts + c - t)))
                if abs(ts[j] + c - t) <= tol:
                    pairs.append((key[0], key[1], ts[j], t))
        if not pairs:
            continue
        a, b = max(tm[0], t_l0 + c), min(tm[-1], t_l1 + c)
        n_kin = int(np.sum((tk_all >= a) & (tk_all <= b)))
        n_shoe = int(np.sum((ts_all + c >= max(a, tm[0] + guard)) & (ts_all + c <= min(b, tm[-1] - guard))))
        union = max(len(pairs), n_kin + n_shoe - len(pairs))
        r = np.array([p[3] - p[2] - c for p in pairs])
        scored.append((len(pairs) / union, len(pairs), -float(np.std(r)), float(c + r.mean()), pairs))
    if not scored:
        raise SyncError(f"events: no shoe contact event of {log.path} falls within {tol:g} s of a "
                        f"kinematic event of trial {trial.trial_id!r} for an offset in [{lo:.6g}, {hi:.6g}] s.")
    return scored


def _best_offset(scored: list, *, tol: float, event_ambiguity_ratio: float) -> tuple[tuple, float, int]:
    """The best candidate ``(share, offset, pairs)``, the rivals' ratio and the rivals' most pairs.

    Candidates pairing fewer than half the most pairs (or fewer than 2) are not rivals; a rival more than two
    tolerances away scoring above ``event_ambiguity_ratio`` of the best raises (periodic gait).
    """
    n_max = max(s[1] for s in scored)
    strong = [s for s in scored if s[1] >= max(2, 0.5 * n_max)] or scored
    strong.sort(key=lambda s: (s[0], s[1], s[2]), reverse=True)
    best = strong[0]
    rivals = [s for s in strong[1:] if abs(s[3] - best[3]) > 2 * tol]
    ratio = max([s[0] for s in rivals], default=0.0) / best[0]
    if ratio > event_ambiguity_ratio:
        rival = max(rivals, key=lambda s: s[0])
        raise SyncError(f"events: ambiguous: offsets {best[3]:.3f} s and {rival[3]:.3f} s pair {best[0]:.0%} and "
                        f"{rival[0]:.0%} of the gait events in the overlap (ratio {ratio:.2f} > "
                        f"{event_ambiguity_ratio:g}; "
                        "periodic gait). Use a trigger or plates, or narrow search_s / set offset_guess_s.")
    second = max([s[1] for s in rivals], default=0)
    return (best[0], best[3], best[4]), ratio, second
