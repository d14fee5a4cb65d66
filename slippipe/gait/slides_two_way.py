"""The slides of both feet of a trial in both directions (the two-way detector), joined to the model's slips."""

from __future__ import annotations

import numpy as np

from ..trial import SIDES
from .slips import SlipResult, detect_slides, slip_coordinate

__all__ = ["FOOT_MARKER_HEIGHT_M", "MIN_REST_SAMPLES", "REST_SPEED_M_S", "floor_height", "two_way_slides"]


#: Lowest foot-marker height above the floor taken for a lab whose origin is not on the floor, m (a toe
#: marker on the shoe at the metatarsal heads: its centre is 1.5-3 cm above the sole).
FOOT_MARKER_HEIGHT_M = 0.02


#: Speed below which a foot marker counts as at rest (a standing foot), m/s: a standing foot's markers move a few
#: mm/s (marker noise after the kinematics' filter), a swinging foot's 1-5 m/s, landing at 0.5-1 m/s.
REST_SPEED_M_S = 0.1
#: Fewest resting samples (heel and toe, both feet) the floor is taken from; with fewer, every sample.
MIN_REST_SAMPLES = 10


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
