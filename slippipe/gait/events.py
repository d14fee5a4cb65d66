"""Gait events, force-plate contacts, slips, phases and the per-step table.

Events
------
Foot strike and foot off come, per foot, from the best source available:

1. an in-shoe normal-force signal, if given (:func:`detect_force_events`,
   threshold 20 N by default);
2. accepted force-plate contacts (:func:`assign_plate_contacts`: one foot on
   one plate; each rejected contact says why): a plate contact gives the
   strike and the off of the foot that stood on it;
3. otherwise marker kinematics after Zeni, Richards & Higginson (2008,
   *Gait Posture* 27:710-714): foot strike at the maxima of
   ``heel_x - pelvis_x``, foot off at the minima of ``toe_x - pelvis_x``
   (:func:`detect_kinematic_events`), x along the walker's facing direction
   (the body heading, so a treadmill works); by default the strikes are then
   moved to the heel's landing from its velocity, relative to the belt on a
   treadmill (:func:`refine_foot_strikes`, ``kinematic_method``).

Kinematic events are computed for every foot; a force event of the same
foot and kind within ``match_window_s`` (0.1 s) replaces the kinematic one
(source ``"force"``), otherwise it is added. The events stored in the C3D
file are kept unchanged for comparison, as rows of the one ``/events`` table
with ``source = "c3d"``.

Where both kinematic and accepted plate events exist, the kinematic ones are
scored against the plate's (:func:`slippipe.gait.eventscore.match_events`) and
the bias is stored (``EventsResult.kinematic_check``, ``/events`` attribute
``kinematic_vs_plate``).

Slips
-----
See :func:`detect_slips`. On a treadmill every position is taken relative to
the foot's belt (:mod:`slippipe.gait.treadmill`). The slip distance is reported both as heel-marker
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
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import find_peaks

from ..errors import ShapeError, SlippipeError
from .markersets import KEYS_FEET, MarkerSet, resolve_markers
from .eventscore import EventScore, match_events
from .sagittal import Q_NAMES, compute_sagittal, q_from_segment_angles
from ..trial import EVENT_KINDS, SIDES, Channel, Event, Group, Table, Trial

__all__ = [
    "PlateContact",
    "SlipResult",
    "EventParams",
    "EventsResult",
    "assign_plate_contacts",
    "detect_force_events",
    "detect_kinematic_events",
    "refine_foot_strikes",
    "detect_slips",
    "slip_coordinate",
    "compute_events",
    "compute_phases",
    "stance_side",
    "PHASES",
    "EventParameterError",
]

STAGE_VERSION = 2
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
        True when one foot was on one plate for the whole contact (the tests
        of :func:`assign_plate_contacts`).
    plate_index : int
        Index of the plate in ``Trial.forceplates``.
    note : str
        Why the contact is not clean, one reason per failed test separated
        by ``"; "`` (empty when clean).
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
    edge_margin_m: float = 0.06,
    cop_tolerance_m: float = 0.08,
    other_foot_m: float = 0.05,
    cop_inside_m: float = 0.01,
    standing_speed_m_s: float = 0.5,
    standing_height_m: float = 0.03,
    min_stance_s: float = 0.2,
) -> list[PlateContact]:
    """Find the foot contacts on every force plate and say whose foot it was.

    A contact is a run of vertical force ``force[:, 1] >= threshold_n``
    (see :func:`detect_force_events` for the bridging of short dips). It is
    given to the foot whose heel-toe marker segment (horizontal x-z plane) is
    nearest to the plate's centre of pressure, median over the motion frames
    of the contact (where the COP is undefined, the distance to the plate
    centre is used). Markers are used unfiltered; frames where a marker is
    not seen are skipped.

    A contact is accepted (``clean``) when one foot is on one plate, i.e.
    every test below passes; each failed test is named in ``note``. The COP
    tests use the *reliable* frames, where the force is at least 20 % of the
    contact's peak:

    * the contact is complete: not loaded at the first or last analog
      sample, and at least ``min_stance_s`` long (a walking stance lasts
      0.4-1 s; shorter loads are taps, shuffles or a foot brushing the plate);
    * the COP is inside the plate (at most ``cop_inside_m`` outside its
      outline): a COP outside means a wrong plate geometry or calibration;
    * the COP is under the foot: within ``cop_tolerance_m`` of its heel-toe
      segment (on the public walks clean contacts stay within 5 cm);
    * only one foot is near: the other foot, where it is planted (moving
      slower than ``standing_speed_m_s`` and less than ``standing_height_m``
      above its lowest height), stays farther than ``other_foot_m`` from the
      COP (two feet on one plate put the COP between them; a trailing heel
      over the plate's outline that does not load it does not count);
    * the foot is on the plate, not straddling its edge: its heel at the
      strike and its toe at the off are over the plate within
      ``edge_margin_m`` (markers sit 1-3 cm behind the heel's and ahead of
      the toe's contact), and no other plate is loaded at the same time with
      its COP under this foot.

    Parameters
    ----------
    trial : Trial
        With ``forceplates`` (forces on ``trial.analog.time``) and markers.
    threshold_n : float, default 20.0
        Vertical force threshold, N.
    markers : MarkerSet, str, mapping or None, default None
        Marker set for the heel and toe markers (None: chosen from the labels).
    min_contact_s : float, default 0.05
        Shortest contact kept, s.
    min_gap_s : float, default 0.01
        Shortest unloaded gap between two contacts, s.
    edge_margin_m : float, default 0.06
        Tolerance (m), outwards, of the heel-at-strike and toe-at-off tests.
    cop_tolerance_m : float, default 0.08
        Largest COP distance from the assigned foot's heel-toe segment, m.
    other_foot_m : float, default 0.05
        Smallest COP distance from the other, planted, foot's heel-toe
        segment, m.
    cop_inside_m : float, default 0.01
        Largest COP distance outside the plate outline, m.
    standing_speed_m_s : float, default 0.5
        Horizontal marker speed below which a foot counts as planted, m/s.
    standing_height_m : float, default 0.03
        Height above the marker's lowest height below which a foot counts as
        planted, m.
    min_stance_s : float, default 0.2
        Shortest accepted contact, s.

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
    raw: list[tuple[PlateContact, list[str], np.ndarray, np.ndarray]] = []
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
            if k.size == 0:
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip,
                                             "no motion frame during the contact"))
                continue
            ia = np.clip(np.searchsorted(atime, ptime[k]), i_on, i_off - 1)
            cop_raw = cop[ia][:, [0, 2]]
            cop_xz = np.where(np.isfinite(cop_raw), cop_raw, centre_xz)
            peak = np.nanmax(fy[i_on:i_off])
            reliable = (fy[ia] >= 0.2 * peak) & np.all(np.isfinite(cop_raw), axis=1)
            dist = {s: _segment_distance(cop_xz, feet[s]["heel"][k][:, [0, 2]], feet[s]["toe"][k][:, [0, 2]])
                    for s in SIDES}
            med = {s: (np.nanmedian(dist[s]) if np.any(np.isfinite(dist[s])) else np.inf) for s in SIDES}
            if not np.isfinite(med["left"]) and not np.isfinite(med["right"]):
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip,
                                             "no foot marker visible during the contact"))
                continue
            side = "left" if med["left"] <= med["right"] else "right"
            other = "right" if side == "left" else "left"
            notes: list[str] = []
            if i_on == 0:
                notes.append("loaded at the start of the recording")
            if i_off >= n_an:
                notes.append("loaded at the end of the recording")
            if t_off - t_on < min_stance_s:
                notes.append(f"{t_off - t_on:.2f} s long, shorter than a stance ({min_stance_s:g} s)")
            if reliable.any():
                inside = _polygon_signed_distance(corners_xz, cop_raw[reliable])
                if np.min(inside) < -cop_inside_m:
                    notes.append(f"COP {-np.min(inside):.2f} m outside the plate")
                d_rel = dist[side][reliable]
                if np.any(np.isfinite(d_rel)) and np.nanmax(d_rel) > cop_tolerance_m:
                    notes.append(f"COP up to {np.nanmax(d_rel):.2f} m from the {side} foot "
                                 f"(> {cop_tolerance_m:g} m)")
                kr = k[reliable]
                with np.errstate(invalid="ignore"):
                    planted = np.zeros(kr.size, dtype=bool)
                    for m in ("heel", "toe"):
                        planted |= ((speeds[other][m][kr] < standing_speed_m_s)
                                    & (feet[other][m][kr, 1] < lowest[other][m] + standing_height_m))
                    near = planted & (dist[other][reliable] < other_foot_m)
                if np.any(near):
                    notes.append(f"{other} foot at the COP ({np.nanmin(dist[other][reliable][near]):.2f} m)")
            else:
                notes.append("no reliable COP")
            heel0 = feet[side]["heel"][k[0]][[0, 2]]
            toe1 = feet[side]["toe"][k[-1]][[0, 2]]
            for what, pnt in ((f"{side} heel at the strike", heel0), (f"{side} toe at the off", toe1)):
                if not np.all(np.isfinite(pnt)):
                    notes.append(f"{what} not seen")
                else:
                    d_edge = _polygon_signed_distance(corners_xz, pnt[None])[0]
                    if d_edge < -edge_margin_m:
                        notes.append(f"{what} {-d_edge:.2f} m off the plate")
            pc = PlateContact(side, plate.name, int(i_on), int(i_off), t_on, t_off, False, ip, "")
            raw.append((pc, notes, k, cop_xz))
    # a foot loading two plates at once straddles them: neither sees its whole load
    for i, (pc, notes, k, _) in enumerate(raw):
        for j, (qc, _, kq, cq) in enumerate(raw):
            if i == j or qc.side != pc.side or qc.plate_index == pc.plate_index:
                continue
            overlap = min(pc.t_off, qc.t_off) - max(pc.t_on, qc.t_on)
            if overlap <= 0.2 * (pc.t_off - pc.t_on):
                continue
            common = np.intersect1d(k, kq)
            if common.size == 0:
                continue
            cq_common = cq[np.searchsorted(kq, common)]
            d = _segment_distance(cq_common, feet[pc.side]["heel"][common][:, [0, 2]],
                                  feet[pc.side]["toe"][common][:, [0, 2]])
            if np.any(np.isfinite(d)) and np.nanmedian(d) < cop_tolerance_m:
                notes.append(f"the {pc.side} foot also loads {qc.plate}")
    for pc, notes, _, _ in raw:
        contacts.append(PlateContact(pc.side, pc.plate, pc.i_on, pc.i_off, pc.t_on, pc.t_off, not notes,
                                     pc.plate_index, "; ".join(notes)))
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
    direction: float | None = None,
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
    direction : float or None, default None
        +1 if the walker faces +x, -1 if -x; None takes the sign of the
        pelvis's net x travel, which is meaningless on a treadmill (pass the
        body's facing direction there, as :func:`compute_events` does).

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
    if direction is None:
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


def refine_foot_strikes(time: np.ndarray, heel: np.ndarray, strikes: Sequence[float], *,
                        speed_fraction: float = 0.15, descent_m_s: float = 0.05, swing_window_s: float = 0.4,
                        search_s: float = 0.3, max_lag_s: float = 0.05) -> np.ndarray:
    """Move Zeni foot strikes to the heel's landing, from the heel's velocity.

    Zeni's strike (heel farthest ahead of the pelvis) comes before the heel
    lands: 44 ± 22 ms early against the 25 clean plate contacts of 13 public
    walks from 9 labs. From each Zeni strike the landing is the mean of two
    times within ``search_s`` after it: (a) the heel's forward velocity falls
    below ``speed_fraction`` of its peak in the preceding ``swing_window_s``
    (the swing), and (b) the heel stops descending (vertical velocity above
    ``-descent_m_s``). On those contacts this gives -3 ± 17 ms (a: -8 ± 23,
    b: +2 ± 23; fractions 0.10 and 0.20 give +4 and -7 ms). When (a) comes
    more than ``max_lag_s`` after (b), the heel has landed but keeps sliding
    (a slip from touchdown): (b) alone is used. A strike whose landing is not
    found keeps Zeni's time.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    heel : ndarray, shape (n, 3)
        Heel point (x forward, y up), filtered, m, in the frame of the ground
        or of the belt (on a treadmill: ``x - v_belt t``).
    strikes : sequence of float
        Zeni strike times of this foot, s.
    speed_fraction : float, default 0.15
        Fraction of the swing's peak forward heel velocity, 1.
    descent_m_s : float, default 0.05
        Vertical heel velocity above which the heel has stopped descending, m/s.
    swing_window_s : float, default 0.4
        Window before the Zeni strike in which the swing peak is taken, s.
    search_s : float, default 0.3
        Window after the Zeni strike in which the landing is searched, s.
    max_lag_s : float, default 0.05
        Largest lag of (a) after (b) for a normal landing, s.

    Returns
    -------
    ndarray, shape (n_strikes,)
        Refined strike times, s (frame times).
    """
    time = np.asarray(time, dtype=float)
    heel = np.asarray(heel, dtype=float)
    out = []
    if time.size < 3:
        return np.asarray(strikes, dtype=float)
    vx = np.gradient(heel[:, 0], time)
    vy = np.gradient(heel[:, 1], time)
    for ts in strikes:
        k0 = int(np.searchsorted(time, ts))
        w0 = np.flatnonzero((time >= ts - swing_window_s) & (time <= ts))
        w = np.flatnonzero((time >= ts) & (time <= ts + search_s))
        if w0.size == 0 or w.size == 0 or not np.any(np.isfinite(vx[w0])):
            out.append(float(ts))
            continue
        peak = float(np.nanmax(vx[w0]))
        with np.errstate(invalid="ignore"):
            a = w[vx[w] < speed_fraction * peak] if peak > 0 else np.array([], dtype=int)
            b = w[vy[w] > -descent_m_s]
        if b.size and (not a.size or time[a[0]] - time[b[0]] > max_lag_s):
            out.append(float(time[b[0]]))  # landed, but the heel keeps sliding forwards: a slip; (b) alone
        elif a.size and b.size and k0 < time.size:
            out.append(float(0.5 * (time[a[0]] + time[b[0]])))
        else:
            out.append(float(ts))
    return np.asarray(out, dtype=float)


# ----------------------------------------------------------------------------------------------
# Slips
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SlipResult:
    """One detected slip of one foot.

    Parameters
    ----------
    side : str
        ``"left"`` or ``"right"``.
    strike_time : float
        Strike (touchdown) of the stance in which the slip happened, s.
    i_start, i_end : int
        Motion-frame indices of slip onset and end (``i_end`` inclusive: the
        first frame at which the heel has stopped again, or the last grounded
        frame).
    t_start, t_end : float
        Their times, s.
    distance_heel_m : float
        Forward heel-marker displacement from onset to end, m.
    distance_xs_m : float
        Model-consistent slip distance ``x_s(t_end) - x_s(t_strike)``, m
        (docs/model.md §5); NaN without ankle/foot data.
    peak_velocity_m_s : float
        Largest forward heel velocity between onset and end, m/s.
    """

    side: str
    strike_time: float
    i_start: int
    i_end: int
    t_start: float
    t_end: float
    distance_heel_m: float
    distance_xs_m: float
    peak_velocity_m_s: float


def slip_coordinate(ankle_x: np.ndarray, phi: np.ndarray, *, phi0: float, radius_m: float = 0.22,
                    centre_m: tuple[float, float] = (0.015, 0.096)) -> np.ndarray:
    """Model-consistent slip coordinate of one foot (docs/model.md §1.3, §5).

    ``x_o = ankle_x + (Rot(phi) c)_x`` is the x of the foot circle's centre,
    and ``x_s = x_o + R (phi - phi0)``. For a foot rolling without slipping
    on a circle of radius R, ``x_s`` stays constant; a slide moves it.

    Parameters
    ----------
    ankle_x : ndarray, shape (n,)
        Ankle joint centre x in m, sagittal frame (forward).
    phi : ndarray, shape (n,)
        Foot angle in rad (counter-clockwise positive, toes up).
    phi0 : float
        Foot angle at this foot's touchdown, rad.
    radius_m : float, default 0.22
        Foot circle radius R, m (paper).
    centre_m : tuple of float, default (0.015, 0.096)
        Circle centre c in the foot frame (x to the toes, y up), m (paper).

    Returns
    -------
    ndarray, shape (n,)
        ``x_s`` in m.
    """
    cx, cy = centre_m
    phi = np.asarray(phi, dtype=float)
    return np.asarray(ankle_x, dtype=float) + np.cos(phi) * cx - np.sin(phi) * cy + radius_m * (phi - phi0)


def detect_slips(
    time: np.ndarray,
    heel: np.ndarray,
    strikes: Sequence[float],
    offs: Sequence[float],
    *,
    side: str = "",
    direction: float = 1.0,
    x_s: np.ndarray | None = None,
    heel_lift_m: float = 0.02,
    stop_velocity_m_s: float = 0.05,
    slip_velocity_m_s: float = 0.2,
    min_distance_m: float = 0.03,
    gap_trim_frames: int = 2,
) -> list[SlipResult]:
    """Detect forward heel slides during the stances of one foot.

    For each stance (a strike to the next foot off of this foot, or the next
    strike / the end of the recording) the heel's forward velocity ``v``
    (central differences of the heel x, signed by ``direction``) is examined
    while the heel is on the ground: from its touchdown (the first frame at
    most ``heel_lift_m`` above the heel's lowest point in that stance at
    which the heel no longer descends; event detectors such as Zeni's often
    mark the strike a few frames before it) to the frame where it rises
    more than ``heel_lift_m`` above that lowest point (heel off).

    * The heel has *stopped* at the first frame with ``v <= stop_velocity``.
      If it never stops, or has already slid ``min_distance_m`` when it stops,
      the slip starts at touchdown (the paper's slips "start immediately when
      the foot touches down").
    * Otherwise a later slip starts where ``v`` next exceeds
      ``slip_velocity``, backed up to the last frame at which the heel was
      at rest (the frame after the preceding minimum of the forward-difference
      velocity ``(x[k+1] - x[k]) / dt``), and ends at the first frame
      after it with ``v <= stop_velocity`` again (or at heel off).
    * A slide counts as a slip when the heel moved at least
      ``min_distance_m`` forwards between onset and end and, when ``x_s``
      is given, the contact point did too: ``x_s`` (constant for a foot
      rolling without slipping) moved at least ``min_distance_m`` from the
      strike to the end. A heel that rolls forwards over a rounded shoe
      moves the heel marker, not the contact point.

    Defaults: 3 cm separates slips from the sub-3 cm "microslips" of normal
    walking (Perkins 1978; Leamon & Li 1990; used as the slip criterion by
    Lockhart et al. 2003, *Ergonomics* 46:1136-1160); slip onset at the heel's
    forward-velocity minimum after touchdown follows the heel-kinematics
    definitions of slip start in Lockhart et al. (2003) and Moyer et al.
    (2006, *Ergonomics* 49:329-343). The 0.05 m/s "stopped" and 0.2 m/s
    "sliding" velocities are slippipe's choices (above marker noise after
    a 6 Hz filter, below slip velocities of ~0.5-2 m/s); change them here.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    heel : ndarray, shape (n, 3) or (n, 2)
        Heel marker (x forward, y up; filtered) in m, sagittal frame.
    strikes, offs : sequence of float
        Foot-strike and foot-off times of this foot, s.
    side : str, default ""
        Stored in the results.
    direction : float, default 1.0
        +1 if walking towards +x, -1 towards -x.
    x_s : ndarray, shape (n,), optional
        Slip coordinate of this foot (reset at every strike); gives
        ``distance_xs_m``.
    heel_lift_m : float, default 0.02
        Heel height above its stance minimum that counts as lifted, m.
    stop_velocity_m_s : float, default 0.05
        Forward heel velocity at or below which the heel has stopped, m/s.
    slip_velocity_m_s : float, default 0.2
        Forward heel velocity above which a stopped heel slides again, m/s.
    min_distance_m : float, default 0.03
        Smallest slide reported as a slip, m.
    gap_trim_frames : int, default 2
        When the heel data end in a gap (or the recording ends) during the
        stance, this many frames before it are ignored, and a slide still
        under way there is not reported (its end is unknown).

    Returns
    -------
    list of SlipResult
        In time order.
    """
    time = np.asarray(time, dtype=float)
    heel = np.asarray(heel, dtype=float)
    n = time.size
    if heel.shape[0] != n or heel.ndim != 2 or heel.shape[1] < 2:
        raise ShapeError(f"heel must be ({n}, 2 or 3), got {heel.shape}")
    if n < 3:
        return []
    x = direction * heel[:, 0]
    y = heel[:, 1]
    v = np.gradient(x, time)
    dt = np.diff(time)
    vf = np.append(np.diff(x) / dt, np.nan)   # forward difference: velocity after frame k
    vyf = np.append(np.diff(y) / dt, np.nan)
    strikes = np.sort(np.asarray(strikes, dtype=float))
    offs = np.sort(np.asarray(offs, dtype=float))
    out: list[SlipResult] = []
    for j, ts in enumerate(strikes):
        later_offs = offs[offs > ts]
        te = later_offs[0] if later_offs.size else np.inf
        if j + 1 < strikes.size:
            te = min(te, strikes[j + 1])
        k0 = int(np.searchsorted(time, ts))
        k1 = int(np.searchsorted(time, te)) if np.isfinite(te) else n
        if k1 - k0 < 3:
            continue
        yw = y[k0:k1]
        if not np.any(np.isfinite(yw)):
            continue
        with np.errstate(invalid="ignore"):
            ground = yw <= np.nanmin(yw) + heel_lift_m
            landed = ground & (vyf[k0:k1] >= 0.0)
        # touchdown of the heel: the first grounded frame where it no longer descends
        first = int(np.argmax(landed)) if landed.any() else int(np.argmax(ground))
        run_end = first + int(np.argmax(~ground[first:])) if not ground[first:].all() else ground.size
        a, b = k0 + first, k0 + run_end  # grounded run [a, b)
        # a run cut short by a marker gap (or the end of the data) is not trusted up to its end: the last
        # reconstructed frames before a dropout are often off, and the filter rings there
        gap_end = b >= n or not np.isfinite(y[b]) or not np.isfinite(x[b])
        if gap_end:
            b = max(a, b - gap_trim_frames)
        seg_v = v[a:b]
        if b - a < 2 or not np.any(np.isfinite(seg_v)):
            continue
        found: list[tuple[int, int]] = []
        with np.errstate(invalid="ignore"):
            stopped = np.flatnonzero(seg_v <= stop_velocity_m_s)
        if stopped.size == 0:
            if not gap_end:
                found.append((a, b - 1))
            k = b
        else:
            k_set = a + int(stopped[0])
            if x[k_set] - x[a] >= min_distance_m:
                found.append((a, k_set))
            k = k_set
        while k < b - 1:
            with np.errstate(invalid="ignore"):
                go = np.flatnonzero(v[k + 1:b] > slip_velocity_m_s)
            if go.size == 0:
                break
            k_go = k + 1 + int(go[0])
            # back up along the rise of the forward-difference velocity to its last minimum: the heel
            # is last at rest at the frame after it
            on = min(k_go, b - 2)
            while on - 1 >= k and vf[on - 1] < vf[on]:
                on -= 1
            on = min(on + 1, k_go) if on < k_go else on
            with np.errstate(invalid="ignore"):
                stop = np.flatnonzero(v[k_go + 1:b] <= stop_velocity_m_s)
            if not stop.size and gap_end:
                break  # the slide runs into a marker gap: its end and distance are unknown
            end = k_go + 1 + int(stop[0]) if stop.size else b - 1
            found.append((on, end))
            k = end
        for on, end in found:
            dist = float(x[end] - x[on])
            if not (dist >= min_distance_m):
                continue
            dxs = float(direction * (x_s[end] - x_s[k0])) if x_s is not None else float("nan")
            if x_s is not None and np.isfinite(dxs) and not dxs >= min_distance_m:
                continue  # the heel moved, but the contact point did not: the foot rolled, it did not slide
            vs = v[on:end + 1]
            peak = float(np.max(vs[np.isfinite(vs)])) if np.any(np.isfinite(vs)) else float("nan")
            out.append(SlipResult(side, float(ts), int(on), int(end), float(time[on]), float(time[end]), dist,
                                  dxs, peak))
    return out


# ----------------------------------------------------------------------------------------------
# Stance side and phases
# ----------------------------------------------------------------------------------------------
def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _by_kind(events: Sequence[Event]) -> dict[tuple[str, str], np.ndarray]:
    out: dict[tuple[str, str], list[float]] = {}
    for e in events:
        out.setdefault((e.kind, e.side), []).append(float(e.time))
    return {k: np.sort(np.asarray(v, dtype=float)) for k, v in out.items()}


def _contact_mask(time: np.ndarray, strikes: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """Per-frame contact state of one foot (True/False), NaN-free; unknown without events."""
    n = time.size
    ev = sorted([(t, 1) for t in strikes] + [(t, 0) for t in offs])
    if not ev:
        return np.zeros(n, dtype=bool)
    state = np.zeros(n, dtype=bool)
    current = ev[0][1] == 0  # before a first off the foot was down; before a first strike it was up
    last = 0
    for t, kind in ev:
        k = int(np.searchsorted(time, t))
        state[last:k] = current
        current = kind == 1
        last = k
    state[last:] = current
    return state


def stance_side(time: np.ndarray, events: Sequence[Event]) -> np.ndarray:
    """Stance leg of every frame, for q1..q7 (model.md §1.2, §8.2).

    The stance leg changes to a foot at its strike (relabelling at
    touchdown), except when that foot slips from a touchdown made while the
    other foot is still down (S4): then the stance stays with the other foot
    until that foot's next foot off. Before the first strike the stance leg
    is the other foot than the one that strikes first (alternating gait).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    events : sequence of Event
        With kinds ``foot_strike``, ``foot_off``, ``slip_start`` and sides
        ``left``/``right``.

    Returns
    -------
    ndarray of str, shape (n,)
        ``"left"``, ``"right"``, or ``""`` where no strike is known.
    """
    time = np.asarray(time, dtype=float)
    n = time.size
    kinds = _by_kind(events)
    changes: list[tuple[float, str]] = []
    for side in SIDES:
        for ts in kinds.get(("foot_strike", side), np.array([])):
            t_change = ts
            other_offs = kinds.get(("foot_off", _other(side)), np.array([]))
            next_other_off = other_offs[other_offs > ts]
            slips = kinds.get(("slip_start", side), np.array([]))
            own_offs = kinds.get(("foot_off", side), np.array([]))
            own_next_off = own_offs[own_offs > ts]
            t_own_off = own_next_off[0] if own_next_off.size else np.inf
            if next_other_off.size:
                t_oo = next_other_off[0]
                slipping = slips[(slips >= ts) & (slips < min(t_oo, t_own_off))]
                other_strikes = kinds.get(("foot_strike", _other(side)), np.array([]))
                other_down = not np.any((other_strikes > ts) & (other_strikes < t_oo))
                if slipping.size and other_down:
                    t_change = t_oo
            changes.append((float(t_change), side))
    out = np.full(n, "", dtype="<U5")
    if not changes:
        return out
    changes.sort()
    first_t, first_side = changes[0]
    k_first = int(np.searchsorted(time, first_t))
    out[:k_first] = _other(first_side)
    for (t, side), nxt in zip(changes, changes[1:] + [(np.inf, "")]):
        k0 = int(np.searchsorted(time, t))
        k1 = n if not np.isfinite(nxt[0]) else int(np.searchsorted(time, nxt[0]))
        out[k0:k1] = side
    return out


def compute_phases(time: np.ndarray, events: Sequence[Event]) -> tuple[np.ndarray, np.ndarray]:
    """Gait phase of every frame (paper Fig. 2).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    events : sequence of Event
        Foot strikes/offs and slip starts/ends with sides.

    Returns
    -------
    phase : ndarray of str, shape (n,)
        ``"S1"`` single stance, ``"S2"`` double stance, ``"S3"`` single
        stance with the stance foot slipping, ``"S4"`` double stance with a
        foot slipping, ``""`` no foot down (or no events for a foot).
    code : ndarray of int8, shape (n,)
        1..4 for S1..S4, 0 for ``""``.
    """
    time = np.asarray(time, dtype=float)
    n = time.size
    kinds = _by_kind(events)
    contact = {}
    slipping = {}
    for side in SIDES:
        st = kinds.get(("foot_strike", side), np.array([]))
        of = kinds.get(("foot_off", side), np.array([]))
        contact[side] = _contact_mask(time, st, of)
        s0 = kinds.get(("slip_start", side), np.array([]))
        s1 = kinds.get(("slip_end", side), np.array([]))
        m = np.zeros(n, dtype=bool)
        for t0 in s0:
            ends = s1[s1 >= t0]
            t1 = ends[0] if ends.size else time[-1] if n else t0
            m |= (time >= t0) & (time <= t1)
        slipping[side] = m & contact[side]
    known = {s: bool(kinds.get(("foot_strike", s), np.array([])).size + kinds.get(("foot_off", s), np.array([])).size)
             for s in SIDES}
    nc = contact["left"].astype(int) + contact["right"].astype(int)
    anyslip = slipping["left"] | slipping["right"]
    code = np.zeros(n, dtype=np.int8)
    code[(nc == 1) & ~anyslip] = 1
    code[(nc == 2) & ~anyslip] = 2
    code[(nc == 1) & anyslip] = 3
    code[(nc == 2) & anyslip] = 4
    if not (known["left"] and known["right"]):
        code[:] = 0
    phase = np.array(["", *PHASES], dtype="<U2")[code]
    return phase, code


# ----------------------------------------------------------------------------------------------
# The events stage
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EventParams:
    """Parameters of :func:`compute_events`.

    Parameters
    ----------
    source : {"auto", "force", "kinematic", "c3d"}, default "auto"
        ``"auto"``: kinematic events, replaced or completed by force events
        (shoe sensors, clean plate contacts) where available; ``"force"``:
        force events only; ``"kinematic"``: Zeni only; ``"c3d"``: the
        file's own foot strike / foot off events.
    threshold_n : float, default 20.0
        Vertical force threshold for contacts, N.
    match_window_s : float, default 0.1
        A force event replaces a kinematic one of the same foot and kind
        within this time, s.
    zeni_min_separation_s : float, default 0.5
        See :func:`detect_kinematic_events`.
    zeni_min_prominence_m : float, default 0.05
        See :func:`detect_kinematic_events`.
    kinematic_method : {"zeni-velocity", "zeni"}, default "zeni-velocity"
        ``"zeni"``: Zeni et al. (2008) as published; ``"zeni-velocity"``:
        its strikes moved to the heel's landing
        (:func:`refine_foot_strikes`, relative to the belt on a treadmill).
    heel_lift_m, stop_velocity_m_s, slip_velocity_m_s, min_distance_m : float
        Slip detection, see :func:`detect_slips` (0.02, 0.05, 0.2, 0.03).
    foot_radius_m : float, default 0.22
        Foot circle radius R for ``x_s``, m.
    foot_centre_m : tuple of float, default (0.015, 0.096)
        Foot circle centre c in the foot frame for ``x_s``, m.
    """

    source: str = "auto"
    threshold_n: float = 20.0
    match_window_s: float = 0.1
    zeni_min_separation_s: float = 0.5
    zeni_min_prominence_m: float = 0.05
    kinematic_method: str = "zeni-velocity"
    heel_lift_m: float = 0.02
    stop_velocity_m_s: float = 0.05
    slip_velocity_m_s: float = 0.2
    min_distance_m: float = 0.03
    foot_radius_m: float = 0.22
    foot_centre_m: tuple[float, float] = (0.015, 0.096)

    def __post_init__(self):
        allowed = ("auto", "force", "kinematic", "c3d")
        if self.source not in allowed:
            close = [a for a in allowed if a[0] == str(self.source)[:1]]
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise EventParameterError(f"source must be one of {allowed}, got {self.source!r}.{hint}")
        if not self.threshold_n > 0:
            raise EventParameterError(f"threshold_n must be > 0 N, got {self.threshold_n!r}")
        if self.kinematic_method not in ("zeni-velocity", "zeni"):
            raise EventParameterError(f"kinematic_method must be 'zeni-velocity' or 'zeni', got "
                                      f"{self.kinematic_method!r}.")


class EventParameterError(SlippipeError, ValueError):
    """An event-detection parameter is out of range."""


_C3D_KIND = {
    "foot strike": "foot_strike", "foot_strike": "foot_strike", "heel strike": "foot_strike", "hs": "foot_strike",
    "foot off": "foot_off", "foot_off": "foot_off", "toe off": "foot_off", "to": "foot_off",
}
_C3D_SIDE = {"left": "left", "right": "right", "l": "left", "r": "right"}


def _normalise_c3d_event(e: Event) -> Event | None:
    kind = _C3D_KIND.get(e.kind.strip().lower())
    side = _C3D_SIDE.get(e.side.strip().lower(), e.side)
    if kind is None:
        lab = e.kind.strip().upper()
        if lab in ("LHS", "RHS", "LFS", "RFS"):
            kind, side = "foot_strike", "left" if lab[0] == "L" else "right"
        elif lab in ("LTO", "RTO", "LFO", "RFO"):
            kind, side = "foot_off", "left" if lab[0] == "L" else "right"
    if kind is None or side not in SIDES:
        return None
    return Event(float(e.time), kind, side, "c3d")


@dataclass(frozen=True)
class EventsResult:
    """Output of :func:`compute_events`.

    Parameters
    ----------
    events : tuple of Event
        Foot strikes/offs and slip starts/ends, time-sorted; ``source`` is
        ``"force"``, ``"shoe"``, ``"kinematic"`` or ``"c3d"``.
    c3d_events : tuple of Event
        The file's own events, unchanged.
    plate_contacts : tuple of PlateContact
        All plate contacts found.
    slips : tuple of SlipResult
        Detected slips.
    time : ndarray, shape (n,)
        Motion frame times, s.
    phase : ndarray of str, shape (n,)
        Phase per frame (``S1``..``S4`` or ``""``).
    phase_code : ndarray of int8, shape (n,)
        1..4, 0 for none.
    stance : ndarray of str, shape (n,)
        Stance side per frame.
    x_s : dict of str to ndarray, shape (n,)
        Slip coordinate of each foot during its stances, m.
    steps : Table
        One row per foot strike.
    params : EventParams
        Parameters used.
    q : ndarray, shape (n, 7)
        Generalized coordinates q1..q7 in rad (model.md §1.2), stance and
        swing relabelled at each step (:func:`stance_side`).
    kinematic_check : EventScore or None
        The kinematic events scored against the accepted plate contacts of
        the same trial (signed errors kinematic - plate, within
        ``match_window_s``): the kinematic detector's bias in this trial.
        None without both.
    shoe_event_rate : mapping of side to str or None, default None
        Per foot with a shoe, where its shoe events were detected: ``"log"``
        (the log's own rate, ``shoe_events``) or ``"frames"`` (the
        frame-rate shoe force).
    """

    events: tuple[Event, ...]
    c3d_events: tuple[Event, ...]
    plate_contacts: tuple[PlateContact, ...]
    slips: tuple[SlipResult, ...]
    time: np.ndarray
    phase: np.ndarray
    phase_code: np.ndarray
    stance: np.ndarray
    x_s: dict[str, np.ndarray]
    steps: Table
    params: EventParams
    q: np.ndarray | None = None
    kinematic_check: EventScore | None = None
    shoe_event_rate: Mapping[str, str] | None = None

    def params_attrs(self) -> dict[str, object]:
        """Parameters as a JSON-able dict."""
        d = asdict(self.params)
        d["foot_centre_m"] = list(self.params.foot_centre_m)
        d["zeni"] = "Zeni et al. 2008: strike at max(heel_x - pelvis_x), off at min(toe_x - pelvis_x)"
        return d

    def events_table(self) -> Table:
        """The ``/events`` table: the events used and the C3D file's own events.

        Returns
        -------
        Table
            Columns ``time`` (s), ``kind``, ``side``, ``source``; one row per
            event, time-sorted. The events used (sources ``force``, ``shoe``,
            ``kinematic``) come with the C3D's events (``source="c3d"``,
            labels as read). With ``EventParams(source="c3d")`` the events used
            are the C3D's, and each appears once.
        """
        rows = [(float(e.time), e.kind, e.side, e.source) for e in self.events]
        seen = {r for r in rows if r[3] == "c3d"}
        rows += [r for e in self.c3d_events
                 if (r := (float(e.time), e.kind, e.side, "c3d")) not in seen]
        rows.sort(key=lambda r: (r[0], r[3] != "c3d", r[1], r[2]))
        return Table(
            columns={"time": np.array([r[0] for r in rows], dtype=float),
                     "kind": np.array([r[1] for r in rows], dtype=str),
                     "side": np.array([r[2] for r in rows], dtype=str),
                     "source": np.array([r[3] for r in rows], dtype=str)},
            units={"time": "s", "kind": "1", "side": "1", "source": "1"},
            attrs={"stage_version": STAGE_VERSION, "params": self.params_attrs(), "inputs": ["raw", "kinematics"],
                   "kinds": list(EVENT_KINDS),
                   "kinematic_vs_plate": (self.kinematic_check.to_attrs() if self.kinematic_check is not None
                                          else "not checked: no accepted plate contact or no kinematic events"),
                   "sources": "force (plate), shoe (in-shoe sensor), kinematic (markers), c3d (the file's own "
                              "events, labels as read)",
                   "shoe_events_detected_at": dict(self.shoe_event_rate or {})},
        )

    def to_groups(self) -> dict[str, object]:
        """The trees of the events stage.

        Returns
        -------
        dict
            ``"events"`` (Table, :meth:`events_table`); ``"plate_contacts"``
            (Table, one row per plate contact, with the reason it was
            rejected); ``"slips"`` (Table); ``"phases"`` (Group); ``"steps"``
            (Table, one row per foot strike); ``"coordinates"`` (Group:
            ``time`` s, ``q`` (n, 7) rad, ``stance`` side per frame,
            ``x_s/<side>`` m).
        """
        pc = self.plate_contacts
        contacts = Table(
            columns={
                "side": np.array([c.side for c in pc], dtype=str),
                "plate": np.array([c.plate for c in pc], dtype=str),
                "i_on": np.array([c.i_on for c in pc], dtype=np.int64),
                "i_off": np.array([c.i_off for c in pc], dtype=np.int64),
                "t_on": np.array([c.t_on for c in pc], dtype=float),
                "t_off": np.array([c.t_off for c in pc], dtype=float),
                "clean": np.array([c.clean for c in pc], dtype=bool),
                "note": np.array([c.note for c in pc], dtype=str),
            },
            units={"t_on": "s", "t_off": "s"},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["raw", "kinematics"],
                   "i_on": "first analog sample at or above threshold (inclusive)",
                   "i_off": "first analog sample below threshold after the contact (exclusive)",
                   "note": "why the contact was not accepted as one foot on one plate (empty when accepted)",
                   "threshold_n": float(self.params.threshold_n)},
        )
        sl = self.slips
        slips = Table(
            columns={
                "side": np.array([s.side for s in sl], dtype=str),
                "strike_time": np.array([s.strike_time for s in sl], dtype=float),
                "t_start": np.array([s.t_start for s in sl], dtype=float),
                "t_end": np.array([s.t_end for s in sl], dtype=float),
                "distance_heel": np.array([s.distance_heel_m for s in sl], dtype=float),
                "distance_xs": np.array([s.distance_xs_m for s in sl], dtype=float),
                "peak_velocity": np.array([s.peak_velocity_m_s for s in sl], dtype=float),
            },
            units={"strike_time": "s", "t_start": "s", "t_end": "s", "distance_heel": "m", "distance_xs": "m",
                   "peak_velocity": "m/s"},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["raw", "kinematics"],
                   "params": {k: v for k, v in self.params_attrs().items()
                              if k in ("heel_lift_m", "stop_velocity_m_s", "slip_velocity_m_s", "min_distance_m")}},
        )
        n = self.time.size
        q = self.q if self.q is not None else np.full((n, 7), np.nan)
        coordinates = Group(
            {"time": Channel(self.time, "s"),
             "q": Channel(q, "rad", "sagittal", Q_NAMES,
                          attrs={"convention": "docs/model.md §1.2; angles counter-clockwise positive about +z "
                                               "(seen from the walker's right); stance/swing relabelled at each "
                                               "step"}),
             "stance": Channel(np.asarray(self.stance, dtype=str), "1",
                               attrs={"definition": "stance leg per frame ('' unknown), docs/model.md §1.2, §8.2"}),
             "x_s": Group({k: Channel(v, "m", "sagittal") for k, v in self.x_s.items()},
                          attrs={"definition": "x_s = ankle_x + (Rot(phi) c)_x + R (phi - phi0), phi0 at strike "
                                               "(docs/model.md §5)",
                                 "foot_radius_m": float(self.params.foot_radius_m),
                                 "foot_centre_m": list(self.params.foot_centre_m)})},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["kinematics", "events"],
                   "params": self.params_attrs()},
        )
        # phase intervals
        rows = []
        code = self.phase_code
        if code.size:
            change = np.flatnonzero(np.diff(code) != 0) + 1
            starts = np.concatenate(([0], change))
            stops = np.concatenate((change, [code.size]))
            for a, b in zip(starts, stops):
                if code[a]:
                    t1 = self.time[b] if b < code.size else self.time[-1]
                    rows.append((PHASES[code[a] - 1], float(self.time[a]), float(t1)))
        intervals = Table(
            columns={"phase": np.array([r[0] for r in rows], dtype=str),
                     "t_start": np.array([r[1] for r in rows], dtype=float),
                     "t_end": np.array([r[2] for r in rows], dtype=float)},
            units={"t_start": "s", "t_end": "s"},
        )
        phases_group = Group(
            {"time": Channel(self.time, "s"), "phase": Channel(self.phase.astype(str), "1"),
             "code": Channel(self.phase_code, "1"), "stance_side": Channel(self.stance.astype(str), "1"),
             "intervals": intervals},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["events"], "params": self.params_attrs(),
                   "definition": "S1 single stance, S2 double stance, S3 single-stance slip, S4 double-stance slip "
                                 "(paper Fig. 2); '' no foot down or no events"},
        )
        return {"events": self.events_table(), "plate_contacts": contacts, "slips": slips, "phases": phases_group,
                "steps": Table(self.steps.columns, self.steps.units,
                               {**self.steps.attrs, "stage_version": STAGE_VERSION, "inputs": ["kinematics", "events"],
                                "params": self.params_attrs()}),
                "coordinates": coordinates}


def _merge(kin: np.ndarray, force: np.ndarray, window: float) -> list[tuple[float, str]]:
    """Kinematic times with force times substituted (or added) within ``window``."""
    out = [(float(t), "kinematic") for t in kin]
    for tf, src in force:
        if out:
            d = np.abs(np.array([t for t, _ in out]) - tf)
            j = int(np.argmin(d))
            if d[j] <= window and out[j][1] == "kinematic":
                out[j] = (float(tf), src)
                continue
        out.append((float(tf), src))
    return sorted(out)


_SOURCE_RANK = {"force": 0, "shoe": 1, "kinematic": 2, "c3d": 3}


def _alternate(strikes: list[tuple[float, str]], offs: list[tuple[float, str]]
               ) -> tuple[list[tuple[float, str]], list[tuple[float, str]]]:
    """Make one foot's strikes and offs alternate: of two strikes with no off between them (or two
    offs with no strike between), keep the better-sourced one (force plate, shoe, kinematic).

    A foot cannot strike twice without lifting off; such pairs come from two sources seeing the same
    contact at times further apart than ``match_window_s`` (e.g. a Zeni strike 0.14 s from the shoe's).
    """
    seq = sorted([(t, "s", src) for t, src in strikes] + [(t, "o", src) for t, src in offs])
    out: list[tuple[float, str, str]] = []
    for ev in seq:
        if out and out[-1][1] == ev[1]:
            if _SOURCE_RANK.get(ev[2], 9) < _SOURCE_RANK.get(out[-1][2], 9):
                out[-1] = ev
            continue
        out.append(ev)
    return [(t, src) for t, k, src in out if k == "s"], [(t, src) for t, k, src in out if k == "o"]


def _steps_table(time: np.ndarray, events: Sequence[Event], heel: Mapping[str, np.ndarray],
                 pelvis_x: np.ndarray, direction: float, slips: Sequence[SlipResult]) -> Table:
    kinds = _by_kind(events)
    src = {(e.kind, e.side, float(e.time)): e.source for e in events}
    strikes = sorted((float(t), s) for s in SIDES for t in kinds.get(("foot_strike", s), []))
    cols: dict[str, list] = {k: [] for k in (
        "side", "strike_time", "off_time", "step_length", "step_time", "speed", "double_stance_fraction",
        "slip", "slip_distance_heel", "slip_distance_xs", "slip_peak_velocity", "slip_start_time", "slip_end_time",
        "strike_source", "off_source")}

    def at(arr, t):
        k = int(np.clip(np.searchsorted(time, t), 0, time.size - 1))
        return arr[k]

    for t, s in strikes:
        o = _other(s)
        offs = kinds.get(("foot_off", s), np.array([]))
        nxt = offs[offs > t]
        t_off = float(nxt[0]) if nxt.size else np.nan
        ostr = kinds.get(("foot_strike", o), np.array([]))
        prev = ostr[ostr < t]
        t_c = float(prev[-1]) if prev.size else np.nan
        step_time = t - t_c
        length = float(direction * (at(heel[s][:, 0], t) - at(heel[o][:, 0], t)))
        if np.isfinite(t_c):
            speed = float(direction * (at(pelvis_x, t) - at(pelvis_x, t_c)) / step_time)
            own_off = offs[(offs > t_c) & (offs < t)]
            dsf = float((own_off[0] - t_c) / step_time) if own_off.size else np.nan
        else:
            speed, dsf = np.nan, np.nan
        mine = [sl for sl in slips if sl.side == s and sl.strike_time == t]
        cols["side"].append(s)
        cols["strike_time"].append(t)
        cols["off_time"].append(t_off)
        cols["step_length"].append(length)
        cols["step_time"].append(step_time)
        cols["speed"].append(speed)
        cols["double_stance_fraction"].append(dsf)
        cols["slip"].append(bool(mine))
        cols["slip_distance_heel"].append(mine[0].distance_heel_m if mine else 0.0)
        cols["slip_distance_xs"].append(mine[0].distance_xs_m if mine else np.nan)
        cols["slip_peak_velocity"].append(mine[0].peak_velocity_m_s if mine else np.nan)
        cols["slip_start_time"].append(mine[0].t_start if mine else np.nan)
        cols["slip_end_time"].append(mine[0].t_end if mine else np.nan)
        cols["strike_source"].append(src.get(("foot_strike", s, t), ""))
        cols["off_source"].append(src.get(("foot_off", s, t_off), "") if np.isfinite(t_off) else "")
    arrays = {}
    for k, v in cols.items():
        if k in ("side", "strike_source", "off_source"):
            arrays[k] = np.array(v, dtype=str)
        elif k == "slip":
            arrays[k] = np.array(v, dtype=bool)
        else:
            arrays[k] = np.array(v, dtype=float)
    units = {"strike_time": "s", "off_time": "s", "step_length": "m", "step_time": "s", "speed": "m/s",
             "double_stance_fraction": "1", "slip_distance_heel": "m", "slip_distance_xs": "m",
             "slip_peak_velocity": "m/s", "slip_start_time": "s", "slip_end_time": "s"}
    return Table(arrays, units=units, attrs={
        "definition": "one row per foot strike; step = previous contralateral strike to this strike; "
                      "step_length = forward heel-to-heel distance at this strike; speed = pelvis-centre forward "
                      "displacement / step_time; double_stance_fraction = (this foot's off after the contralateral "
                      "strike - contralateral strike) / step_time; slip columns refer to the stance starting at "
                      "this strike (slip_distance_heel 0 when no slip)",
    })


def _minus_belt(p: np.ndarray, time: np.ndarray, v: float, t_ref: float) -> np.ndarray:
    """Positions (n, 3) in the frame of a belt moving at ``v`` m/s along x: ``x - v (t - t_ref)``."""
    if v == 0.0:
        return p
    out = np.array(p, dtype=float, copy=True)
    out[:, 0] -= v * (np.asarray(time, dtype=float) - t_ref)
    return out


def compute_events(
    trial: Trial,
    *,
    sagittal=None,
    params: EventParams = EventParams(),
    events: Sequence[Event] | None = None,
    shoe_forces: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    shoe_events: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> EventsResult:
    """Gait events, slips, phases and steps of one trial.

    Parameters
    ----------
    trial : Trial
        Markers (m, lab frame) and force plates.
    sagittal : Sagittal or None, default None
        Output of :func:`slippipe.gait.sagittal.compute_sagittal`; computed
        with default parameters when None.
    params : EventParams, default EventParams()
        Detection options.
    events : sequence of Event or None, default None
        Use these foot strikes/offs instead of detecting them (slips are still
        detected unless slip events are given too).
    shoe_forces : mapping of side to (time, fn), optional
        In-shoe normal force per foot: time (s, already on the motion clock)
        and force (N); its events complete those of clean plate contacts
        (where both see a contact within ``match_window_s``, the plate's
        event is kept: it needs no clock synchronization).
    shoe_events : mapping of side to (on_times, off_times), optional
        In-shoe contact onsets and ends already found at the log's own rate
        (s, motion clock: ``/forces/<foot>/contact_events`` of
        :func:`slippipe.shoe.groups.forces_group`). For a side given here
        they replace the detection on ``shoe_forces``, whose anti-alias
        filter and frame sampling put a fast unloading up to two frames late.

    Returns
    -------
    EventsResult

    Raises
    ------
    MarkerSetError
        If markers needed are missing.
    """
    sag = sagittal if sagittal is not None else compute_sagittal(trial)
    time = sag.time
    direction = sag.direction
    heel = {s: sag.in_plane(f"{s}_heel") for s in SIDES}
    toe = {s: sag.in_plane(f"{s}_toe") for s in SIDES}
    ankle = {s: sag.in_plane(f"{s}_ankle") for s in SIDES}
    pelvis = sag.in_plane("pelvis_centre")
    # on a treadmill, slips, slip coordinates and speeds are measured relative to each foot's belt
    tm = getattr(sag, "treadmill", None)
    belt = {s: (float(tm.belt_velocity_m_s[s]) if tm is not None and tm.treadmill else 0.0) for s in SIDES}
    t_ref = float(time[0]) if time.size else 0.0
    heel_belt = {s: _minus_belt(heel[s], time, belt[s], t_ref) for s in SIDES}
    ankle_belt = {s: _minus_belt(ankle[s], time, belt[s], t_ref) for s in SIDES}
    c3d_events = tuple(trial.events)
    contacts: tuple[PlateContact, ...] = ()
    if trial.forceplates and trial.analog is not None:
        contacts = tuple(assign_plate_contacts(trial, threshold_n=params.threshold_n,
                                               markers=sag.resolved.markerset))

    foot_events: list[Event] = []
    kin_events: list[Event] = []
    shoe_rate: dict[str, str] = {}
    given_slips = [e for e in (events or ()) if e.kind in ("slip_start", "slip_end")]
    if events is not None:
        foot_events = [e for e in events if e.kind in ("foot_strike", "foot_off")]
    elif params.source == "c3d":
        # C3D files keep unset events at t = 0 (before the first frame): only events inside the recording
        t_lo, t_hi = (float(time[0]), float(time[-1])) if time.size else (0.0, 0.0)
        foot_events = [ne for e in c3d_events if (ne := _normalise_c3d_event(e)) is not None
                       and t_lo <= ne.time <= t_hi]
    else:
        for s in SIDES:
            fs: list[tuple[float, str]] = []
            fo: list[tuple[float, str]] = []
            for c in contacts:
                if c.side == s and c.clean:
                    fs.append((c.t_on, "force"))
                    fo.append((c.t_off, "force"))
            on = off = None
            if shoe_events and s in shoe_events:
                on, off = (np.asarray(v, dtype=float) for v in shoe_events[s])
                shoe_rate[s] = "log"
            elif shoe_forces and s in shoe_forces:
                t_sh, f_sh = shoe_forces[s]
                on, off = detect_force_events(t_sh, f_sh, threshold_n=params.threshold_n)
                shoe_rate[s] = "frames"
            if on is not None:
                # a contact seen by a clean plate and by the shoe is one event: the plate's, which is on
                # the motion-capture clock already (the shoe's carries the sync uncertainty)
                fs += [(t, "shoe") for t in on if not any(abs(t - tp) <= params.match_window_s for tp, _ in fs)]
                fo += [(t, "shoe") for t in off if not any(abs(t - tp) <= params.match_window_s for tp, _ in fo)]
            if params.source == "force":
                strikes, offs = sorted(fs), sorted(fo)
            else:
                ks, ko = detect_kinematic_events(time, heel[s], toe[s], pelvis,
                                                 min_separation_s=params.zeni_min_separation_s,
                                                 min_prominence_m=params.zeni_min_prominence_m, direction=direction)
                if params.kinematic_method == "zeni-velocity":
                    ks = refine_foot_strikes(time, heel_belt[s], ks)
                kin_events += [Event(t, "foot_strike", s, "kinematic") for t in ks]
                kin_events += [Event(t, "foot_off", s, "kinematic") for t in ko]
                if params.source == "kinematic":
                    fs, fo = [], []
                strikes = _merge(ks, sorted(fs), params.match_window_s)
                offs = _merge(ko, sorted(fo), params.match_window_s)
            strikes, offs = _alternate(strikes, offs)
            foot_events += [Event(t, "foot_strike", s, src) for t, src in strikes]
            foot_events += [Event(t, "foot_off", s, src) for t, src in offs]

    plate_events = [Event(t, k, c.side, "force") for c in contacts if c.clean
                    for t, k in ((c.t_on, "foot_strike"), (c.t_off, "foot_off"))]
    kinematic_check = match_events(kin_events, plate_events, tolerance_s=params.match_window_s) \
        if kin_events and plate_events else None
    kinds = _by_kind(foot_events)
    x_s: dict[str, np.ndarray] = {}
    for i, s in enumerate(SIDES):
        xs = np.full(time.size, np.nan)
        phi = sag.angles[f"{s}_foot"]
        strikes = kinds.get(("foot_strike", s), np.array([]))
        offs = kinds.get(("foot_off", s), np.array([]))
        for j, ts in enumerate(strikes):
            k0 = int(np.searchsorted(time, ts))
            later = offs[offs > ts]
            te = later[0] if later.size else (strikes[j + 1] if j + 1 < strikes.size else np.inf)
            k1 = int(np.searchsorted(time, te)) if np.isfinite(te) else time.size
            if k0 >= time.size:
                continue
            seg = slice(k0, max(k0 + 1, k1))
            xs[seg] = slip_coordinate(ankle_belt[s][seg, 0], phi[seg], phi0=float(phi[k0]),
                                      radius_m=params.foot_radius_m, centre_m=params.foot_centre_m)
        x_s[s] = xs
    slips: list[SlipResult] = []
    if given_slips:
        slip_events = list(given_slips)
    else:
        for s in SIDES:
            slips += detect_slips(time, heel_belt[s], kinds.get(("foot_strike", s), []),
                                  kinds.get(("foot_off", s), []),
                                  side=s, direction=direction, x_s=x_s[s], heel_lift_m=params.heel_lift_m,
                                  stop_velocity_m_s=params.stop_velocity_m_s,
                                  slip_velocity_m_s=params.slip_velocity_m_s, min_distance_m=params.min_distance_m)
        slip_events = []
        for sl in slips:
            slip_events.append(Event(sl.t_start, "slip_start", sl.side, "kinematic"))
            slip_events.append(Event(sl.t_end, "slip_end", sl.side, "kinematic"))
    all_events = tuple(sorted(foot_events + slip_events, key=lambda e: (e.time, e.kind, e.side)))
    phase, code = compute_phases(time, all_events)
    stance = stance_side(time, all_events)
    steps = _steps_table(time, all_events, heel, _minus_belt(pelvis, time, float(np.mean(list(belt.values()))),
                                                             t_ref)[:, 0], direction, slips)
    steps = Table(steps.columns, steps.units, {**steps.attrs, "treadmill": bool(tm is not None and tm.treadmill),
                                               **{f"belt_velocity_{s}_m_s": belt[s] for s in SIDES},
                                               "belt": "speeds, slip distances and slip velocities are relative to "
                                                       "the belt (x - v_belt t); step_length is heel to heel at the "
                                                       "strike, which is the belt-relative footprint distance"})
    q = q_from_segment_angles(sag.angles, stance)
    return EventsResult(events=all_events, c3d_events=c3d_events, plate_contacts=contacts, slips=tuple(slips),
                        time=time, phase=phase, phase_code=code, stance=stance, x_s=x_s, steps=steps,
                        params=params, q=q, kinematic_check=kinematic_check, shoe_event_rate=shoe_rate)
