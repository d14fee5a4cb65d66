"""Gait events, force-plate contacts, slips, phases and the per-step table.

Events
------
Foot strike and foot off come, per foot, from the best source available:

1. an in-shoe normal-force signal, if given (:func:`detect_force_events`,
   threshold 20 N by default);
2. clean force-plate contacts (:func:`assign_plate_contacts`): a plate
   contact gives the strike and the off of the foot that stood on it;
3. otherwise marker kinematics after Zeni, Richards & Higginson (2008,
   *Gait Posture* 27:710-714): foot strike at the maxima of
   ``heel_x - pelvis_x``, foot off at the minima of ``toe_x - pelvis_x``
   (:func:`detect_kinematic_events`), x along the walking direction.

Kinematic events are computed for every foot; a force event of the same
foot and kind within ``match_window_s`` (0.1 s) replaces the kinematic one
(source ``"force"``), otherwise it is added. The events stored in the C3D
file are kept unchanged for comparison (``/events/c3d``).

Slips
-----
See :func:`detect_slips`. The slip distance is reported both as heel-marker
displacement and as the model-consistent slip coordinate of
``docs/model.md`` §5: ``x_s = x_o + R (phi - phi0)``, ``x_o = ankle +
Rot(phi) c``, ``phi`` the foot angle, ``phi0`` its value at that foot's
strike (defaults ``R = 0.22 m``, ``c = (0.015, 0.096) m``, the paper's).

Phases
------
Per motion frame (paper Fig. 2): ``S1`` single stance without slip, ``S2``
double stance without slip, ``S3`` single stance while the stance foot
slips, ``S4`` double stance while either foot slips; ``""`` where no foot
is on the ground or the events do not cover the frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.signal import find_peaks

from .errors import ShapeError, SlippipeWarning
from .markersets import KEYS_EVENTS, KEYS_FEET, MarkerSet, resolve_markers
from .trial import SIDES, Channel, Event, Group, Table, Trial

__all__ = [
    "PlateContact",
    "SlipResult",
    "EventParams",
    "EventsResult",
    "assign_plate_contacts",
    "detect_force_events",
    "detect_kinematic_events",
    "detect_slips",
    "slip_coordinate",
    "compute_events",
    "compute_phases",
    "stance_side",
    "PHASES",
]

#: Phase labels of paper Fig. 2, in code order 1..4 (0 = none).
PHASES = ("S1", "S2", "S3", "S4")


# ----------------------------------------------------------------------------------------------
# Threshold contacts on one force signal
# ----------------------------------------------------------------------------------------------
def _intervals(mask: np.ndarray, *, min_len: int, min_gap: int) -> list[tuple[int, int]]:
    """Runs of True in ``mask`` as ``(i_on, i_off)`` with ``i_off`` exclusive.

    Gaps of fewer than ``min_gap`` False samples between runs are bridged;
    runs shorter than ``min_len`` samples are dropped.
    """
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    runs: list[list[int]] = []
    for a, b in zip(starts, stops):
        if runs and a - runs[-1][1] < min_gap:
            runs[-1][1] = int(b)
        else:
            runs.append([int(a), int(b)])
    return [(a, b) for a, b in runs if b - a >= min_len]


def _force_intervals(time: np.ndarray, fn: np.ndarray, *, threshold_n: float, min_contact_s: float,
                     min_gap_s: float) -> list[tuple[int, int]]:
    time = np.asarray(time, dtype=float)
    fn = np.asarray(fn, dtype=float)
    if time.ndim != 1 or fn.shape != time.shape:
        raise ShapeError(f"time and fn must both be (n,); got {time.shape} and {fn.shape}")
    if time.size < 2:
        return []
    dt = float(np.median(np.diff(time)))
    with np.errstate(invalid="ignore"):
        loaded = np.nan_to_num(fn, nan=-np.inf) >= threshold_n
    return _intervals(loaded, min_len=max(1, int(round(min_contact_s / dt))),
                      min_gap=max(1, int(round(min_gap_s / dt))))


def detect_force_events(time: np.ndarray, fn: np.ndarray, *, threshold_n: float = 20.0,
                        min_contact_s: float = 0.03, min_gap_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Contact onsets and ends of one normal-force signal.

    A contact is a run of samples with ``fn >= threshold_n``. Dips below the
    threshold shorter than ``min_gap_s`` are bridged and contacts shorter than
    ``min_contact_s`` are ignored (noise). NaN counts as unloaded.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Sample times in s, increasing.
    fn : ndarray, shape (n,)
        Normal (vertical) force in N, positive when loaded (a force plate's
        ``force[:, 1]`` in the lab frame, or an in-shoe sensor).
    threshold_n : float, default 20.0
        Contact threshold in N.
    min_contact_s : float, default 0.03
        Shortest contact kept, s.
    min_gap_s : float, default 0.01
        Shortest unloaded gap that separates two contacts, s.

    Returns
    -------
    on_times : ndarray, shape (n_on,)
        Time (s) of the first sample at or above the threshold of each
        contact; a contact already loaded at the first sample has no onset.
    off_times : ndarray, shape (n_off,)
        Time (s) of the first sample below the threshold after each contact;
        a contact still loaded at the last sample has no end.

    Raises
    ------
    ShapeError
        If ``time`` and ``fn`` are not both 1-D of the same length.
    """
    time = np.asarray(time, dtype=float)
    runs = _force_intervals(time, fn, threshold_n=threshold_n, min_contact_s=min_contact_s, min_gap_s=min_gap_s)
    n = time.size
    on = np.array([time[a] for a, _ in runs if a > 0], dtype=float)
    off = np.array([time[b] for _, b in runs if b < n], dtype=float)
    return on, off


# ----------------------------------------------------------------------------------------------
# Plate contacts
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlateContact:
    """One foot contact on one force plate.

    Parameters
    ----------
    side : str
        ``"left"`` or ``"right"``: the foot whose heel-toe line is nearest to
        the centre of pressure during the contact. ``""`` only when neither
        foot has visible markers during the contact (then ``clean`` is
        False).
    plate : str
        Plate name (``ForcePlate.name``, e.g. ``"fp1"``).
    i_on : int
        First analog sample (index into ``Trial.analog.time``) with vertical
        force at or above the threshold (inclusive).
    i_off : int
        First analog sample after the contact with force below the threshold
        (exclusive end: the contact is ``force[i_on:i_off]``). Equal to the
        number of analog samples when the contact lasts to the end of the
        recording.
    t_on : float
        ``analog.time[i_on]``, s.
    t_off : float
        ``analog.time[i_off]`` (s), or the last sample time when the contact
        is open at the end.
    clean : bool
        True when only this foot was on the plate for the whole contact and
        the contact starts and ends on the plate: loaded neither at the first
        nor at the last analog sample, the foot's heel over the plate at the
        start and its toe at the end, the other foot never standing on the
        plate during the contact, and the centre of pressure never farther
        than ``cop_tolerance_m`` from the foot.
    plate_index : int
        Index of the plate in ``Trial.forceplates``.
    note : str
        Why the contact is not clean (empty when clean).
    """

    side: str
    plate: str
    i_on: int
    i_off: int
    t_on: float
    t_off: float
    clean: bool
    plate_index: int = 0
    note: str = ""


def _polygon_signed_distance(corners_xz: np.ndarray, pts_xz: np.ndarray) -> np.ndarray:
    """Signed distance (m) of points to a convex polygon's boundary, positive inside."""
    c = np.asarray(corners_xz, dtype=float)
    centre = c.mean(axis=0)
    d = np.full(pts_xz.shape[0], np.inf)
    for k in range(len(c)):
        a, b = c[k], c[(k + 1) % len(c)]
        edge = b - a
        length = np.hypot(*edge)
        if length == 0:
            continue
        normal = np.array([-edge[1], edge[0]]) / length
        if np.dot(centre - a, normal) < 0:
            normal = -normal
        d = np.minimum(d, (pts_xz - a) @ normal)
    return d


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (n, 2) to segments ``a``-``b`` (n, 2), NaN-propagating."""
    ab = b - a
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.sum((p - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.hypot(*(p - proj).T)


def _foot_points(trial: Trial, markers) -> dict[str, dict[str, np.ndarray]]:
    xyz = trial.points.channels["xyz"].data
    res = resolve_markers(trial.marker_labels, markers, keys=KEYS_FEET, xyz=xyz, trial_id=trial.trial_id)
    return {s: {"heel": res.position(xyz, f"{s}.heel"), "toe": res.position(xyz, f"{s}.toe")} for s in SIDES}


def _speed_xz(pos: np.ndarray, time: np.ndarray) -> np.ndarray:
    if pos.shape[0] < 2:
        return np.zeros(pos.shape[0])
    v = np.gradient(pos, time, axis=0)
    return np.hypot(v[:, 0], v[:, 2])


def assign_plate_contacts(
    trial: Trial,
    *,
    threshold_n: float = 20.0,
    markers: "MarkerSet | str | Mapping | None" = None,
    min_contact_s: float = 0.05,
    min_gap_s: float = 0.01,
    edge_margin_m: float = 0.03,
    cop_tolerance_m: float = 0.15,
    standing_speed_m_s: float = 1.0,
    standing_height_m: float = 0.05,
) -> list[PlateContact]:
    """Find the foot contacts on every force plate and say whose foot it was.

    A contact is a run of vertical force ``force[:, 1] >= threshold_n``
    (see :func:`detect_force_events` for the bridging of short dips). It is
    given to the foot whose heel-toe marker segment (horizontal x-z plane) is
    nearest to the plate's centre of pressure, median over the motion frames
    of the contact (where the COP is undefined, the distance to the plate
    centre is used). Markers are used unfiltered; frames where a marker is
    not seen are skipped.

    The other foot counts as *standing on the plate* at a frame where its
    heel or toe marker is over the plate (within ``edge_margin_m``), moves
    slower than ``standing_speed_m_s`` horizontally and is less than
    ``standing_height_m`` above its lowest height in the trial; a swinging
    foot passing over the plate is fast and does not count.

    Parameters
    ----------
    trial : Trial
        With ``forceplates`` (forces on ``trial.analog.time``) and markers.
    threshold_n : float, default 20.0
        Vertical force threshold, N.
    markers : MarkerSet, str, mapping or None, default None
        Marker set for the heel and toe markers (None: Plug-in Gait).
    min_contact_s : float, default 0.05
        Shortest contact kept, s.
    min_gap_s : float, default 0.01
        Shortest unloaded gap between two contacts, s.
    edge_margin_m : float, default 0.03
        Tolerance (m) of the "marker over the plate" test, outwards.
    cop_tolerance_m : float, default 0.15
        Largest COP distance from the assigned foot's heel-toe segment in a
        clean contact, m (evaluated where the force is at least 20 % of the
        contact's peak, where the COP is reliable).
    standing_speed_m_s : float, default 1.0
        Horizontal marker speed below which a foot can be standing, m/s.
    standing_height_m : float, default 0.05
        Height above the marker's lowest height below which a foot can be
        standing, m.

    Returns
    -------
    list of PlateContact
        Ordered by onset time.

    Raises
    ------
    MarkerSetError
        If the heel and toe markers of both feet are not in the trial.
    """
    contacts: list[PlateContact] = []
    if not trial.forceplates or trial.analog is None:
        return contacts
    atime = np.asarray(trial.analog.time, dtype=float)
    ptime = np.asarray(trial.points.time, dtype=float)
    feet = _foot_points(trial, markers)
    speeds = {s: {m: _speed_xz(feet[s][m], ptime) for m in ("heel", "toe")} for s in SIDES}
    lowest = {s: {m: (np.nanmin(feet[s][m][:, 1]) if np.any(np.isfinite(feet[s][m][:, 1])) else np.nan)
                  for m in ("heel", "toe")} for s in SIDES}
    n_an = atime.size
    for ip, plate in enumerate(trial.forceplates):
        fy = np.asarray(plate.force, dtype=float)[:, 1]
        runs = _force_intervals(atime, fy, threshold_n=threshold_n, min_contact_s=min_contact_s,
                                min_gap_s=min_gap_s)
        corners_xz = np.asarray(plate.corners, dtype=float)[:, [0, 2]]
        cop = np.asarray(plate.cop, dtype=float)
        centre_xz = np.asarray(plate.centre, dtype=float)[[0, 2]]
        for i_on, i_off in runs:
            t_on = float(atime[i_on])
            t_off = float(atime[i_off]) if i_off < n_an else float(atime[-1])
            k = np.flatnonzero((ptime >= t_on) & (ptime < t_off))
            notes: list[str] = []
            if k.size == 0:
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip,
                                             "no motion frame during the contact"))
                continue
            ia = np.clip(np.searchsorted(atime, ptime[k]), i_on, i_off - 1)
            cop_xz = cop[ia][:, [0, 2]]
            cop_xz = np.where(np.isfinite(cop_xz), cop_xz, centre_xz)
            peak = np.nanmax(fy[i_on:i_off])
            reliable = fy[ia] >= 0.2 * peak
            dist = {}
            for s in SIDES:
                h = feet[s]["heel"][k][:, [0, 2]]
                t = feet[s]["toe"][k][:, [0, 2]]
                dist[s] = _segment_distance(cop_xz, h, t)
            med = {s: (np.nanmedian(dist[s]) if np.any(np.isfinite(dist[s])) else np.inf) for s in SIDES}
            if not np.isfinite(med["left"]) and not np.isfinite(med["right"]):
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip,
                                             "no foot marker visible during the contact"))
                continue
            side = "left" if med["left"] <= med["right"] else "right"
            other = "right" if side == "left" else "left"
            if i_on == 0:
                notes.append("loaded at the start of the recording")
            if i_off >= n_an:
                notes.append("loaded at the end of the recording")
            heel0 = feet[side]["heel"][k[0]][[0, 2]]
            toe1 = feet[side]["toe"][k[-1]][[0, 2]]
            if not (np.all(np.isfinite(heel0)) and _polygon_signed_distance(corners_xz, heel0[None])[0] >= -edge_margin_m):
                notes.append(f"{side} heel not over the plate at the start")
            if not (np.all(np.isfinite(toe1)) and _polygon_signed_distance(corners_xz, toe1[None])[0] >= -edge_margin_m):
                notes.append(f"{side} toe not over the plate at the end")
            for m in ("heel", "toe"):
                p = feet[other][m][k]
                with np.errstate(invalid="ignore"):
                    over = _polygon_signed_distance(corners_xz, p[:, [0, 2]]) >= -edge_margin_m
                    slow = speeds[other][m][k] < standing_speed_m_s
                    low = p[:, 1] < lowest[other][m] + standing_height_m
                if np.any(over & slow & low):
                    notes.append(f"{other} {m} on the plate")
                    break
            d_rel = dist[side][reliable]
            if d_rel.size and np.nanmax(np.where(np.isfinite(d_rel), d_rel, -np.inf)) > cop_tolerance_m:
                notes.append(f"COP more than {cop_tolerance_m:g} m from the {side} foot")
            contacts.append(PlateContact(side, plate.name, int(i_on), int(i_off), t_on, t_off, not notes, ip,
                                         "; ".join(notes)))
    contacts.sort(key=lambda c: (c.t_on, c.plate_index))
    return contacts


# ----------------------------------------------------------------------------------------------
# Kinematic events (Zeni et al. 2008)
# ----------------------------------------------------------------------------------------------
def _valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    return _intervals(valid, min_len=1, min_gap=1)


def detect_kinematic_events(
    time: np.ndarray,
    heel: np.ndarray,
    toe: np.ndarray,
    pelvis: np.ndarray,
    *,
    min_separation_s: float = 0.5,
    min_prominence_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Foot strikes and foot offs of one foot from markers (Zeni et al. 2008).

    Foot strike is at each maximum of ``heel_x - pelvis_x`` and foot off at
    each minimum of ``toe_x - pelvis_x``, with x the lab x axis signed along
    the walking direction (the sign of the pelvis's mean x velocity), so a
    walk towards -x works too. Extrema closer than ``min_separation_s`` or
    less prominent than ``min_prominence_m`` are ignored; NaN gaps split the
    search (extrema at a gap edge are not events).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times in s.
    heel, toe : ndarray, shape (n, 3)
        Heel and toe marker positions of one foot in m, lab frame
        (preferably low-pass filtered).
    pelvis : ndarray, shape (n, 3)
        Pelvis centre (e.g. mean of the ASIS and PSIS markers) in m, lab
        frame.
    min_separation_s : float, default 0.5
        Shortest time between two strikes (or two offs) of the same foot, s.
    min_prominence_m : float, default 0.05
        Smallest prominence of an extremum, m.

    Returns
    -------
    strike_times : ndarray, shape (n_strikes,)
        Foot-strike times in s (frame times).
    off_times : ndarray, shape (n_offs,)
        Foot-off times in s (frame times).

    Raises
    ------
    ShapeError
        If the arrays do not have matching shapes.
    """
    time = np.asarray(time, dtype=float)
    heel, toe, pelvis = (np.asarray(a, dtype=float) for a in (heel, toe, pelvis))
    n = time.size
    for name, a in (("heel", heel), ("toe", toe), ("pelvis", pelvis)):
        if a.shape != (n, 3):
            raise ShapeError(f"{name} must be ({n}, 3) to match time, got {a.shape}")
    if n < 3:
        return np.array([]), np.array([])
    dt = float(np.median(np.diff(time)))
    px = pelvis[:, 0]
    ok = np.isfinite(px)
    direction = 1.0
    if np.sum(ok) >= 2:
        idx = np.flatnonzero(ok)
        direction = 1.0 if px[idx[-1]] >= px[idx[0]] else -1.0
    dist = max(1, int(round(min_separation_s / dt)))
    out = []
    for sig, sign in ((heel[:, 0] - px, 1.0), (toe[:, 0] - px, -1.0)):
        s = direction * sign * sig
        hits: list[int] = []
        for a, b in _valid_runs(np.isfinite(s)):
            if b - a < 3:
                continue
            pk, _ = find_peaks(s[a:b], distance=dist, prominence=min_prominence_m)
            hits.extend(int(a + p) for p in pk)
        out.append(time[np.array(sorted(hits), dtype=int)] if hits else np.array([], dtype=float))
    return out[0], out[1]
