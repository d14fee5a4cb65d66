"""The slides of both feet of a trial in both directions (the two-way detector), joined to the model's slips."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..trial import SIDES
from .outcome import find_harness_channel, harness_catch_time
from .slips import (
    Slide,
    SlideFragment,
    SlipResult,
    _runs,
    detect_slides,
    slip_class,
    slip_coordinate,
)

__all__ = ["FOOT_MARKER_HEIGHT_M", "MIN_REST_SAMPLES", "REST_SPEED_M_S", "TOE_REACH_M", "floor_height",
           "harness_drags", "trial_catch_time", "two_way_slides"]


#: Lowest foot-marker height above the floor taken for a lab whose origin is not on the floor, m (a toe
#: marker on the shoe at the metatarsal heads: its centre is 1.5-3 cm above the sole).
FOOT_MARKER_HEIGHT_M = 0.02


#: Speed below which a foot marker counts as at rest (a standing foot), m/s: a standing foot's markers move a few
#: mm/s (marker noise after the kinematics' filter), a swinging foot's 1-5 m/s, landing at 0.5-1 m/s.
REST_SPEED_M_S = 0.1
#: Fewest resting samples (heel and toe, both feet) the floor is taken from; with fewer, every sample.
MIN_REST_SAMPLES = 10
#: How far the toes reach ahead of the toe marker (on the shoe over the metatarsal heads), m: the ball of the foot
#: lies at about 73 % of foot length from the heel, so the toes of a 22-28 cm foot reach 6-7.5 cm further. A foot
#: plantarflexed by an angle a standing on its toes lifts that marker by up to this times sin(a).
TOE_REACH_M = 0.06
#: The harness criterion of the outcome stage's defaults (docs/slips.md): a fall is a load above 30 % of body weight
#: held for 20 ms.
_CATCH_THRESHOLD_BW, _CATCH_HOLD_S = 0.30, 0.02


def floor_height(sag, heel: dict | None = None, toe: dict | None = None) -> float:
    """Floor height (lab y, m) for the contact velocity, from the feet's markers while they stand.

    The lab origin's y = 0 (capture systems are calibrated with the origin on the floor) when the lowest heel or
    toe marker at rest (its 1st percentile over the frames it moves slower than :data:`REST_SPEED_M_S`) is 0-15 cm
    above it (Plug-in-Gait shoes: 2-3 cm; the simulated walker's markers: 6-11 cm); otherwise that height minus
    :data:`FOOT_MARKER_HEIGHT_M`. The floor is what a standing foot rests on: a foot passing a height (a swing, a
    foot that the data put through the floor in a collapse, 27-32 cm below it in two simulated slip-falls) says
    nothing of it, and taken for the floor it turns every rotation of a standing foot into a slide of
    ``dphi (y_M - floor)`` (docs/slips.md). Without :data:`MIN_REST_SAMPLES` resting samples, every sample. The
    force plates' declared corners are not used: on an instrumented treadmill they can lie below the belt
    (17.5 cm in a public treadmill trial).

    Parameters
    ----------
    sag : Sagittal
        The kinematics (its ``time`` and, without ``heel``/``toe``, its in-plane heel and toe markers).
    heel, toe : dict of side to ndarray (n, 2 or 3), optional
        The markers to use instead (belt-relative on a treadmill, so that a standing foot is at rest), m.

    Returns
    -------
    float
        Floor height, m.
    """
    time = np.asarray(sag.time, dtype=float)
    ys, rest = [], []
    for s in SIDES:
        for m, given in (("heel", heel), ("toe", toe)):
            try:
                xy = np.asarray(given[s] if given is not None else sag.in_plane(f"{s}_{m}"), dtype=float)[:, :2]
            except (KeyError, ValueError, TypeError):
                continue
            y, y_rest = _heights(time, xy)
            ys.append(y)
            rest.append(y_rest)
    y = np.concatenate(ys) if ys else np.zeros(0)
    y_rest = np.concatenate(rest) if rest else np.zeros(0)
    if y_rest.size >= MIN_REST_SAMPLES:
        y = y_rest
    if not y.size:
        return 0.0
    low = float(np.percentile(y, 1.0))
    return 0.0 if -0.005 <= low <= 0.15 else low - FOOT_MARKER_HEIGHT_M


def _heights(time: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A marker's finite heights (m), all and those of the frames it moves slower than :data:`REST_SPEED_M_S`."""
    ok = np.all(np.isfinite(xy), axis=1)
    if time.size != xy.shape[0] or time.size < 3:
        return xy[ok, 1], np.zeros(0)
    with np.errstate(invalid="ignore"):
        speed = np.hypot(*np.gradient(xy, time, axis=0).T)
        return xy[ok, 1], xy[ok & (speed <= REST_SPEED_M_S), 1]


def _standing_height(time: np.ndarray, xy: np.ndarray) -> float:
    """The height of a foot marker when its foot stands (m): the 1st percentile of its heights at rest (of all its
    heights with fewer than :data:`MIN_REST_SAMPLES` at rest); NaN without data."""
    y, y_rest = _heights(time, np.asarray(xy, dtype=float)[:, :2])
    y = y_rest if y_rest.size >= MIN_REST_SAMPLES else y
    return float(np.percentile(y, 1.0)) if y.size else float("nan")


def _down_frames(time: np.ndarray, heel: np.ndarray, toe: np.ndarray, lift_m: float) -> np.ndarray:
    """Per frame, whether the foot is on the floor: its heel or toe marker at most ``lift_m`` above that marker's
    standing height (:func:`_standing_height`)."""
    down = np.zeros(time.size, dtype=bool)
    for xy in (heel, toe):
        y0 = _standing_height(time, xy)
        if np.isfinite(y0):
            with np.errstate(invalid="ignore"):
                down |= np.asarray(xy, dtype=float)[:, 1] <= y0 + lift_m
    return down


def two_way_slides(trial, time, sag, kinds, x_s, heel, toe, ankle, direction, params, slips, onset=None):
    """The slides of both feet (:func:`detect_slides`), each with whether it is a model slip and which.

    A model slip is one of ``slips`` (:func:`detect_slips`), or a two-way slide forwards from the strike of at least
    ``min_distance_m`` both as slid (``distance_m``) and on x_s: the heel criterion of :func:`detect_slips` ends its
    window when the heel marker has risen 2 cm, which a foot rolling forwards on its circle while it slides (the
    simulated slip-fall) does before its contact point has slid 3 cm. Returns the rows and these added model slips.

    ``onset``: per foot, the onset markers (:func:`slippipe.gait.slide_markers.onset_markers`, belt-relative) or
    None.

    The slip coordinate is also taken over a contact under way when the recording starts (before
    the foot's first strike, when its first event is a foot off; ``phi0`` its first foot angle):
    ``/coordinates`` keeps x_s from the strikes only. That contact lasts while the foot is on the floor
    (:func:`_down_frames`, within ``heel_lift_m``), to the foot off at the latest: a foot that leaves the floor
    before its first detected foot off (a toe-off at the start the events did not see, then a swing) is no longer
    in contact, and its swing would be taken for a slide.
    """
    out = []
    promoted: list[SlipResult] = []
    floor_y = floor_height(sag, heel, toe)
    t_catch = trial_catch_time(trial)
    for s in SIDES:
        o = "right" if s == "left" else "left"
        strikes = kinds.get(("foot_strike", s), np.array([]))
        offs = kinds.get(("foot_off", s), np.array([]))
        xd = np.array(x_s[s], dtype=float, copy=True)
        phi = sag.angles[f"{s}_foot"]
        if offs.size and (not strikes.size or offs[0] < strikes[0]):
            k1 = int(np.searchsorted(time, offs[0]))
            ok = np.flatnonzero(np.isfinite(phi[:k1]) & np.isfinite(ankle[s][:k1, 0]))
            down = _down_frames(time, heel[s], toe[s], params.heel_lift_m)
            if ok.size and down[ok[0]]:
                k_air = int(ok[0]) + int(np.argmin(down[ok[0]:k1])) if not down[ok[0]:k1].all() else k1
                seg = slice(int(ok[0]), k_air)
                xd[seg] = slip_coordinate(ankle[s][seg, 0], phi[seg], phi0=float(phi[ok[0]]),
                                          radius_m=params.foot_radius_m, centre_m=params.foot_centre_m)
        found = detect_slides(time, xd, heel[s], toe[s], phi, strikes, offs, floor_y=floor_y,
                              other_strikes=kinds.get(("foot_strike", o), []),
                              other_offs=kinds.get(("foot_off", o), []), side=s, direction=direction,
                              heel_lift_m=params.heel_lift_m, stop_velocity_m_s=params.stop_velocity_m_s,
                              slide_velocity_m_s=params.slide_velocity_m_s, join_gap_s=params.join_gap_s,
                              report_min_m=params.slide_report_min_m, toe_check=params.toe_check,
                              class_thresholds_m=params.slip_classes_m,
                              onset_markers=None if onset is None else onset[s])
        model = [m for m in slips if m.side == s]
        if t_catch is not None:
            found = _harness_rows(time, heel[s], toe[s], phi, found, t_catch=t_catch, floor_y=floor_y, side=s,
                                  direction=direction, strikes=strikes, params=params, offs=offs)
        used: set[int] = set()
        for sd in found:
            hit = next((j for j, m in enumerate(model) if j not in used and sd.direction == "forward"
                        and sd.onset_s <= m.t_end and m.t_start <= sd.end_s), None)
            if hit is not None:
                used.add(hit)
                out.append((sd, True, model[hit]))
            elif (sd.direction == "forward" and sd.phase == "strike" and sd.distance_m >= params.min_distance_m
                  and sd.distance_xs_m >= params.min_distance_m):
                # a model slip the heel criterion missed: the heel marker rose over min_distance_m... before the
                # contact point had slid far (a foot rolling forwards on its circle while it slides, as in a fall)
                k0 = int(np.searchsorted(time, sd.strike_time))
                xs0 = x_s[s][min(k0, time.size - 1)]
                m = SlipResult(s, sd.strike_time, sd.i_onset, sd.i_end, sd.onset_s, sd.end_s, sd.distance_heel_m,
                               float(direction * (x_s[s][sd.i_end] - xs0)) if np.isfinite(xs0) else sd.distance_xs_m,
                               abs(sd.peak_velocity_m_s))
                promoted.append(m)
                out.append((sd, True, m))
            else:
                out.append((sd, False, None))
        # a model slip the two-way detector did not see (its heel criterion differs): a row of its own
        out += [(None, True, m) for j, m in enumerate(model) if j not in used]
    out.sort(key=lambda r: (r[0].onset_s if r[0] is not None else r[2].t_start))
    return out, promoted


# ----------------------------------------------------------------------------------------------
# After the harness catch: the feet dragging over the floor
# ----------------------------------------------------------------------------------------------
def trial_catch_time(trial) -> float | None:
    """When the harness rope became taut before it caught a fall (:func:`slippipe.gait.outcome.harness_catch_time`,
    with the outcome stage's default channel and criterion: a label naming a harness, 30 % of body weight held for
    20 ms), s; None without a harness channel in N, a body mass in the C3D, or a fall."""
    from .bodymass import GRAVITY_M_S2

    an = getattr(trial, "analog", None)
    mass = float(getattr(getattr(trial, "subject", None), "mass_kg", np.nan))
    if an is None or not (np.isfinite(mass) and mass > 0):
        return None
    labels, units = list(an.attrs.get("labels", ())), list(an.attrs.get("units", ()))
    i = find_harness_channel(labels)
    if i is None or (i < len(units) and units[i] not in ("N", "n", "")):
        return None
    data = np.asarray(an.channels["data"].data, dtype=float)
    hold = max(1, round(_CATCH_HOLD_S * float(an.rate_hz)))
    return harness_catch_time(np.asarray(an.time, dtype=float), data[:, i], mass * GRAVITY_M_S2,
                              threshold_bw=_CATCH_THRESHOLD_BW, min_samples=hold)


def _standing_before(time: np.ndarray, xy: np.ndarray, t_catch: float) -> float:
    """A marker's standing height (:func:`_standing_height`) from the frames before the catch (the gait), from all
    frames when those have fewer than :data:`MIN_REST_SAMPLES` at rest."""
    pre = time < t_catch
    _, rest = _heights(time[pre], xy[pre, :2]) if pre.sum() >= 3 else (None, np.zeros(0))
    return _standing_height(time[pre], xy[pre]) if rest.size >= MIN_REST_SAMPLES else _standing_height(time, xy)


def _drag_contact(time, heel, toe, phi, direction: float, lift_m: float, floor_y: float, t_catch: float):
    """Per frame, whether the foot is on the floor after the catch, which marker carries the contact coordinate
    (True: the heel), that coordinate's increments (m) from the frame before, and that marker's height above its
    standing height (m) (:func:`harness_drags`)."""
    hy0, ty0 = _standing_before(time, heel, t_catch), _standing_before(time, toe, t_catch)
    with np.errstate(invalid="ignore"):
        down = np.asarray(phi[np.abs(heel[:, 1] - hy0) <= lift_m], dtype=float)
        phi_flat = float(np.nanmedian(down)) if np.isfinite(down).any() else 0.0
        plantar = np.clip(-direction * (phi - phi_flat), 0.0, np.pi / 2)
        rel_h, rel_t = heel[:, 1] - hy0, toe[:, 1] - ty0
        use_heel = rel_h <= lift_m
        rel = np.where(use_heel, rel_h, rel_t)
        # a marker more than lift_m under its standing height: the data put the foot through the floor
        on = (rel_h >= -lift_m) & (rel_t >= -lift_m) & (rel <= lift_m + TOE_REACH_M * np.sin(plantar))
    # the increment from frame k-1 to k on the marker of frame k-1 (both ends on one marker)
    u = use_heel[:-1]
    dx = np.where(u, np.diff(heel[:, 0]), np.diff(toe[:, 0]))
    ym = np.where(u, heel[1:, 1] + heel[:-1, 1], toe[1:, 1] + toe[:-1, 1]) * 0.5
    dc = direction * (dx + np.diff(phi) * (ym - floor_y))
    return on & np.isfinite(rel), use_heel, np.concatenate(([0.0], np.where(np.isfinite(dc), dc, 0.0))), rel


def harness_drags(time, heel, toe, phi, *, t_catch: float, floor_y: float, busy, side: str, direction: float,
                  strike_time: float, params, t_open: float | None = None) -> list[Slide]:
    """The slides of one foot dragged over the floor after the harness catch (phase ``harness``; docs/slips.md).

    After the catch the rope holds the body and the feet drag over the floor under a few % of body weight: the
    events take that light foot for a foot in swing. From the catch on, a frame is **on the floor** when the foot's
    lower marker (the heel while it is within ``heel_lift_m`` of its standing height, else the toe) is at most
    ``heel_lift_m`` below its standing height (lower, the data have put the foot through the floor; the other
    marker neither) and at most
    ``heel_lift_m + TOE_REACH_M sin(a)`` above it, ``a`` the plantarflexion from flat (a foot on its toes lifts the
    toe marker). A drag is a run of such frames (not ``busy``: frames of the foot's other slides) with the contact
    coordinate (:func:`slippipe.gait.slips.detect_slides`' formula, that marker; the standing heights are those of
    the gait before the catch) moving one way faster than
    ``stop_velocity_m_s`` and reaching ``slide_velocity_m_s``; it starts at the last frame at rest (or the first
    free frame) and ends at the first frame at rest, off the floor, or the recording's last frame (then its
    distance is a lower bound, as the truth's). Drags separated by at most ``join_gap_s`` are one slide.

    ``t_open``: when the drags are looked for from, s (default ``t_catch``; earlier for a foot that landed in the
    collapse before the catch, :func:`_landing_before_catch`).
    """
    time, heel, toe, phi = (np.asarray(a, dtype=float) for a in (time, heel, toe, phi))
    n = time.size
    if n < 3:
        return []
    on, use_heel, dc, _ = _drag_contact(time, heel, toe, phi, direction, params.heel_lift_m, floor_y, t_catch)
    c = np.cumsum(dc)
    v = np.gradient(c, time)
    free = on & ~np.asarray(busy, dtype=bool) & (time >= (t_catch if t_open is None else t_open) - 1e-9)
    frags = []
    for sign in (1.0, -1.0):
        for r0, r1 in _runs(free & (sign * v > params.stop_velocity_m_s)):
            if not np.nanmax(sign * v[r0:r1]) >= params.slide_velocity_m_s:
                continue
            k0 = r0 - 1 if r0 > 0 and free[r0 - 1] else r0
            frags.append((k0, min(r1, n - 1), int(sign)))
    frags.sort()
    groups: list[list[tuple[int, int, int]]] = []
    for f in frags:
        g = groups[-1] if groups else None
        if g and g[-1][2] == f[2] and time[f[0]] - time[g[-1][1]] <= params.join_gap_s + 1e-9:
            g.append(f)
        else:
            groups.append([f])
    hv = direction * np.gradient(heel[:, 0], time)
    out = []
    for g in groups:
        k0, k1, sign = g[0][0], g[-1][1], g[0][2]
        dist = float(c[k1] - c[k0])
        if not abs(dist) >= params.slide_report_min_m or np.sign(dist) != sign:
            continue
        ip = k0 + int(np.nanargmax(sign * v[k0:k1 + 1]))
        out.append(Slide(
            side=side, strike_time=float(strike_time), i_onset=int(k0), i_end=int(k1), onset_s=float(time[k0]),
            end_s=float(time[k1]), direction="forward" if sign > 0 else "backward", phase="harness",
            contact="heel" if use_heel[k0] else "toe", distance_m=dist, distance_xs_m=float("nan"),
            distance_heel_m=float(direction * (heel[k1, 0] - heel[k0, 0])),
            distance_toe_m=float(direction * (toe[k1, 0] - toe[k0, 0])), duration_s=float(time[k1] - time[k0]),
            i_peak=int(ip), peak_velocity_s=float(time[ip]), peak_velocity_m_s=float(v[ip]),
            heel_speed_at_onset_m_s=float(hv[k0]), heel_speed_at_peak_m_s=float(hv[ip]),
            foot_angle_deg_at_onset=float(np.degrees(phi[k0])), foot_angle_deg_at_peak=float(np.degrees(phi[ip])),
            slip_class=slip_class(dist, params.slip_classes_m),
            fragments=tuple(SlideFragment(int(a), int(b), float(time[a]), float(time[b]), float(c[b] - c[a]))
                            for a, b, _ in g)))
    return out


def _cut_at_catch(sd: Slide, t_catch: float, thresholds, v: np.ndarray, time: np.ndarray, phi: np.ndarray,
                  hv: np.ndarray) -> Slide | None:
    """A slide of the two-way detector with its fragments that start after the catch left to the harness drags:
    None when it starts after the catch, itself when no fragment does, else the slide up to its last fragment
    before the catch (distance from those fragments; end, duration, class and, when it was in a fragment left
    out, the peak of the contact velocity ``v`` again)."""
    if sd.onset_s >= t_catch - 1e-9:
        return None
    keep = [f for f in sd.fragments if f.onset_s < t_catch - 1e-9]
    if len(keep) == len(sd.fragments):
        return sd
    last = keep[-1]
    dist = float(sum(f.distance_m for f in keep))
    ip = sd.i_peak
    if ip > last.i_end:
        sign = 1.0 if sd.direction == "forward" else -1.0
        ip = sd.i_onset + int(np.nanargmax(sign * v[sd.i_onset:last.i_end + 1]))
    return dataclasses.replace(sd, i_end=last.i_end, end_s=last.end_s, distance_m=dist,
                               duration_s=float(last.end_s - sd.onset_s), fragments=tuple(keep),
                               slip_class=slip_class(dist, thresholds), i_peak=int(ip),
                               peak_velocity_s=float(time[ip]), peak_velocity_m_s=float(v[ip]),
                               heel_speed_at_peak_m_s=float(hv[ip]), foot_angle_deg_at_peak=float(np.degrees(phi[ip])))


def _landing_before_catch(time: np.ndarray, rel: np.ndarray, on: np.ndarray, busy: np.ndarray, v: np.ndarray,
                          strikes, offs, t_catch: float, stop_velocity_m_s: float) -> float:
    """When a foot that landed in the collapse touched the floor (s), or ``t_catch`` (:func:`_harness_rows`).

    A foot whose last strike before the catch comes after its last foot off is in contact at the catch. Its drags
    are looked for from its landing, not from the catch, when no slide of the other rules starts at or after that
    strike (the detector does not analyse a foot plantarflexed past its rocker, as a foot landing on its toes in
    the collapse is), the foot is on the floor (``on``) from the strike to the catch, and its contact coordinate
    (velocity ``v``, m/s) moves one way faster than ``stop_velocity_m_s`` from the landing to the catch: a drag
    under way at the catch that began at the landing. A foot that landed and stuck (the committed slip-fall's) is
    left as it was. The events place that strike -10 to +70 ms from the landing (a foot landing at 2-3 m/s). The
    landing is where the contact marker's descent from the top of the swing (its highest point from the foot off
    to the strike) ends: the first frame after that top at which the marker sinks faster than
    :data:`REST_SPEED_M_S` starts the descent, and the frame before the first one after it at which it sinks
    slower is the landing (the last frame in the air, as a drag starts at the last frame at rest). ``rel`` is the
    contact marker's height above its standing height (m).
    """
    st, of = np.asarray(strikes, dtype=float), np.asarray(offs, dtype=float)
    st = st[st < t_catch]
    if not st.size:
        return t_catch
    ts = float(st[-1])
    prior = of[of < ts]
    if of[(of >= ts) & (of < t_catch)].size or not prior.size:
        return t_catch
    ka, ks, kc = (int(np.searchsorted(time, t)) for t in (float(prior[-1]), ts, t_catch))
    if not (ka < ks <= kc < time.size) or busy[ks:].any() or not on[ks:kc + 1].all():
        return t_catch
    k_top = ka + int(np.argmax(np.where(np.isfinite(rel[ka:ks + 1]), rel[ka:ks + 1], -np.inf)))
    with np.errstate(invalid="ignore"):
        sink = np.gradient(rel, time)[k_top:kc + 1] < -REST_SPEED_M_S
    falling = np.flatnonzero(sink)
    stopped = np.flatnonzero(~sink[falling[0]:]) if falling.size else np.zeros(0, dtype=int)
    if not stopped.size:
        return t_catch
    k_land = k_top + int(falling[0]) + int(stopped[0]) - 1
    # the drag under way at the catch began at the landing only if the foot has slid one way since, without a stop
    w = v[k_land + 1:kc + 1]
    one_way = w.size and (np.all(w > stop_velocity_m_s) or np.all(w < -stop_velocity_m_s))
    return float(time[k_land]) if one_way else t_catch


def _harness_rows(time, heel, toe, phi, found: list[Slide], *, t_catch: float, floor_y: float, side: str,
                  direction: float, strikes, params, offs=()) -> list[Slide]:
    """One foot's slides with the harness phase: its slides cut at the catch (:func:`_cut_at_catch`), and its
    drags after it, or after its landing in the collapse (:func:`_landing_before_catch`), in the frames those
    slides leave free (:func:`harness_drags`)."""
    time, heel, toe, phi = (np.asarray(a, dtype=float) for a in (time, heel, toe, phi))
    on, _, dc, rel = _drag_contact(time, heel, toe, phi, direction, params.heel_lift_m, floor_y, t_catch)
    c = np.cumsum(dc)
    v = np.gradient(c, time)
    hv = direction * np.gradient(heel[:, 0], time)
    kept = [k for k in (_cut_at_catch(sd, t_catch, params.slip_classes_m, v, time, phi, hv) for sd in found)
            if k is not None]
    busy = np.zeros(time.size, dtype=bool)
    for sd in kept:
        busy[sd.i_onset:sd.i_end] = True
    st = np.asarray(strikes, dtype=float)
    ts = float(st[st <= t_catch][-1]) if np.any(st <= t_catch) else float(t_catch)
    t_open = _landing_before_catch(time, rel, on, busy, v, strikes, offs, t_catch, params.stop_velocity_m_s)
    drags = harness_drags(time, heel, toe, phi, t_catch=t_catch, floor_y=floor_y, busy=busy, side=side,
                          direction=direction, strike_time=ts, params=params, t_open=t_open)
    out = []
    for dr in drags:
        # a drag that goes on from a slide the same way after a stop of at most join_gap_s is more of that slide
        # (the slide under way at the catch, ended early by the recording's edge rule)
        j = next((i for i, sd in enumerate(kept) if sd.direction == dr.direction and sd.i_end <= dr.i_onset
                  and dr.onset_s - sd.end_s <= params.join_gap_s + 1e-9), None)
        if j is None:
            out.append(dr)
            continue
        sd = kept[j]
        dist = float(sd.distance_m + (c[dr.i_end] - c[sd.i_end]))
        kept[j] = dataclasses.replace(sd, i_end=dr.i_end, end_s=dr.end_s, distance_m=dist,
                                      duration_s=float(dr.end_s - sd.onset_s), fragments=sd.fragments + dr.fragments,
                                      slip_class=slip_class(dist, params.slip_classes_m),
                                      distance_heel_m=float(direction * (heel[dr.i_end, 0] - heel[sd.i_onset, 0])),
                                      distance_toe_m=float(direction * (toe[dr.i_end, 0] - toe[sd.i_onset, 0])))
    return sorted(kept + out, key=lambda sd: sd.onset_s)
