"""Foot contacts from force signals: threshold contacts on one force signal, and plate contacts.

A plate contact is one foot on one plate (:func:`assign_plate_contacts`); a contact that cannot be
attributed to one foot, or whose foot leaves the plate, says why and is not clean. The contacts
give the force events of :func:`slippipe.gait.events.compute_events`.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError
from .belts import BELT_MAX_NOISE_N, BELT_MAX_OFFSET_N, belt_threshold_n, correct_belts  # noqa: F401 - re-exported
from .footline import foot_points as _foot_points
from .footline import segment_distance as _segment_distance
from .markersets import MarkerSet
from .treadmill import treadmill_plates
from ..trial import SIDES, Trial

__all__ = ["PlateContact", "assign_plate_contacts", "belt_corrected_trial", "belt_correction_memo", "detect_force_events",
           "true_runs"]


# ----------------------------------------------------------------------------------------------
# Threshold contacts on one force signal
# ----------------------------------------------------------------------------------------------
def true_runs(mask: np.ndarray, *, min_len: int, min_gap: int) -> list[tuple[int, int]]:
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


def _forcetrue_runs(time: np.ndarray, fn: np.ndarray, *, threshold_n: float, min_contact_s: float,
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
    return true_runs(loaded, min_len=max(1, int(round(min_contact_s / dt))),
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
    runs = _forcetrue_runs(time, fn, threshold_n=threshold_n, min_contact_s=min_contact_s, min_gap_s=min_gap_s)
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
    belts: "Sequence[str] | None" = None,
    belt_correction: bool = True,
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

    The belts of an instrumented treadmill (:func:`slippipe.gait.treadmill.treadmill_plates`, or
    `belts`) carry the stance foot backwards and can hold both feet, so their contacts are found and
    tested as :func:`belt_threshold_n` and :func:`_belt_tests` say: the threshold counts from the
    belt's unloaded level, the COP is tested where the load is at least half its peak and by its
    median distance from the foot, and a contact during which the other foot is down on the same
    belt is refused ("both feet on belt ..."): the belt's load is then the two feet's together (see
    ``docs/performance.md`` and ``tests/test_treadmill.py`` for why it is not split), and so is a
    contact whose vertical peak exceeds 1.5 times the belt's median stance peak (a spike, or more
    than one foot). The belts are tested on their corrected wrench (`belt_correction`).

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
    belts : sequence of str, optional
        Names of the plates that are treadmill belts; default: the pair
        :func:`slippipe.gait.treadmill.treadmill_plates` finds by geometry.
    belt_correction : bool, default True
        Test the belts' contacts on their corrected wrench and COP
        (:func:`belt_corrected_trial`: vibration filtered, unloaded level
        removed, the COP offset and sensor depth estimated from the feet).

    Returns
    -------
    list of PlateContact
        Ordered by onset time.

    Raises
    ------
    MarkerSetError
        If the heel and toe markers of both feet are not in the trial.
    """
    if not trial.forceplates or trial.analog is None:
        return []
    belts = list(treadmill_plates(trial.forceplates) if belts is None else belts)
    tests = {"threshold_n": threshold_n, "markers": markers, "min_contact_s": min_contact_s,
             "min_gap_s": min_gap_s, "edge_margin_m": edge_margin_m, "cop_tolerance_m": cop_tolerance_m,
             "other_foot_m": other_foot_m, "cop_inside_m": cop_inside_m, "standing_speed_m_s": standing_speed_m_s,
             "standing_height_m": standing_height_m, "min_stance_s": min_stance_s}
    if belts and belt_correction:
        trial, _ = belt_corrected_trial(trial, belts=belts, threshold_n=threshold_n, markers=markers)
    return _assign(trial, belts=belts, **tests)


def belt_corrected_trial(trial: Trial, *, belts: "Sequence[str] | None" = None, threshold_n: float = 20.0,
                         markers: "MarkerSet | str | Mapping | None" = None) -> tuple[Trial, dict]:
    """The trial with its treadmill belts corrected (:func:`slippipe.gait.belts.correct_belts`), and what was done.

    The COP offset is estimated from the clean contacts of the belts after the filter and the zeroing,
    tested as :func:`assign_plate_contacts` tests them; overground plates are unchanged. Deterministic:
    the events and the kinetics stages get the same plates from the same trial.

    Parameters
    ----------
    trial : Trial
        With force plates and foot markers.
    belts : sequence of str, optional
        Belt plate names; default :func:`slippipe.gait.treadmill.treadmill_plates`.
    threshold_n : float, default 20.0
        Contact threshold, N.
    markers : MarkerSet, str, mapping or None, default None
        Marker set of the heel and toe markers.

    Returns
    -------
    trial : Trial
        The corrected copy (the same object without belts).
    corrections : dict of str to BeltCorrection
        Per belt plate.
    """

    belts = list(treadmill_plates(trial.forceplates) if belts is None else belts) if trial.forceplates else []
    if not belts or trial.analog is None:
        return trial, {}
    memo = _BELT_MEMO.get()
    if memo is None:
        return _belt_corrected(trial, belts, threshold_n, markers)
    # the result depends on `markers` only through the heel and toe positions they resolve to
    key = (tuple(belts), type(threshold_n), threshold_n)
    feet = _foot_points(trial, markers)
    for seen, seen_key, seen_feet, (out, corrections) in memo:
        if seen is trial and seen_key == key and _same_feet(seen_feet, feet):
            return out, dict(corrections)
    out, corrections = _belt_corrected(trial, belts, threshold_n, markers)
    memo.append((trial, key, feet, (out, dict(corrections))))
    return out, corrections


#: The belt corrections computed inside :func:`belt_correction_memo` (None outside one).
_BELT_MEMO: contextvars.ContextVar = contextvars.ContextVar("belt_correction_memo", default=None)


@contextlib.contextmanager
def belt_correction_memo() -> Iterator[None]:
    """Inside this block, :func:`belt_corrected_trial` corrects each trial's belts once.

    The events stage and the kinetics stage (twice: the foot and the shank frames) correct the same
    trial's belts; inside the block a call with the same trial object, belts and threshold, whose
    markers give the same heel and toe positions bit for bit, returns the first call's result (the
    same corrected trial, a copy of its dict). The trial's arrays must not change inside the block.
    Used around the stages of one trial (:func:`slippipe.runner.ingest.ingest_file`).
    """
    token = _BELT_MEMO.set([])
    try:
        yield
    finally:
        _BELT_MEMO.reset(token)


def _same_feet(a: dict, b: dict) -> bool:
    """Whether two :func:`~slippipe.gait.footline.foot_points` results hold the same bits."""
    return all(a[s][m].shape == b[s][m].shape and a[s][m].dtype == b[s][m].dtype
               and a[s][m].tobytes() == b[s][m].tobytes() for s in SIDES for m in ("heel", "toe"))


def _belt_corrected(trial: Trial, belts: list, threshold_n: float, markers) -> tuple[Trial, dict]:
    """:func:`belt_corrected_trial` computed."""

    def stances(tr):
        atime, ptime = np.asarray(tr.analog.time, dtype=float), np.asarray(tr.points.time, dtype=float)
        out = []
        for c in _assign(tr, belts=belts, threshold_n=threshold_n, markers=markers):
            if c.clean and c.plate in belts:
                k = np.flatnonzero((ptime >= c.t_on) & (ptime < c.t_off))
                out.append((c.plate_index, c.side, k, np.clip(np.searchsorted(atime, ptime[k]), c.i_on, c.i_off - 1)))
        return out

    return correct_belts(trial, belts, stances, threshold_n=threshold_n)


def _assign(trial: Trial, *, belts, threshold_n: float = 20.0, markers=None, min_contact_s: float = 0.05,
            min_gap_s: float = 0.01, edge_margin_m: float = 0.06, cop_tolerance_m: float = 0.08,
            other_foot_m: float = 0.05, cop_inside_m: float = 0.01, standing_speed_m_s: float = 0.5,
            standing_height_m: float = 0.03, min_stance_s: float = 0.2) -> list[PlateContact]:
    """:func:`assign_plate_contacts` on the plates as they are."""
    contacts: list[PlateContact] = []
    atime = np.asarray(trial.analog.time, dtype=float)
    ptime = np.asarray(trial.points.time, dtype=float)
    feet = _foot_points(trial, markers)
    ctx = _FootContext(feet=feet, ptime=ptime, n_an=atime.size,
                       speeds={s: {m: _speed_xz(feet[s][m], ptime) for m in ("heel", "toe")} for s in SIDES},
                       lowest={s: {m: (np.nanmin(feet[s][m][:, 1]) if np.any(np.isfinite(feet[s][m][:, 1]))
                                       else np.nan) for m in ("heel", "toe")} for s in SIDES})
    tol = dict(cop_tolerance_m=cop_tolerance_m, other_foot_m=other_foot_m, cop_inside_m=cop_inside_m,
               standing_speed_m_s=standing_speed_m_s, standing_height_m=standing_height_m, min_stance_s=min_stance_s,
               edge_margin_m=edge_margin_m)
    belts = set(belts)
    raw: list[tuple[PlateContact, list[str], np.ndarray, np.ndarray]] = []
    for ip, plate in enumerate(trial.forceplates):
        fy = np.asarray(plate.force, dtype=float)[:, 1]
        thr = belt_threshold_n(fy, threshold_n) if plate.name in belts else threshold_n
        runs = _forcetrue_runs(atime, fy, threshold_n=thr, min_contact_s=min_contact_s, min_gap_s=min_gap_s)
        for i_on, i_off in runs:
            t_on = float(atime[i_on])
            t_off = float(atime[i_off]) if i_off < ctx.n_an else float(atime[-1])
            k = np.flatnonzero((ptime >= t_on) & (ptime < t_off))
            if k.size == 0:
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip,
                                             "no motion frame during the contact"))
                continue
            side, notes, cop_xz = _contact_tests(ctx, plate, fy, atime, i_on, i_off, k, belt=plate.name in belts, **tol)
            if side == "":
                contacts.append(PlateContact("", plate.name, i_on, i_off, t_on, t_off, False, ip, notes[0]))
                continue
            raw.append((PlateContact(side, plate.name, int(i_on), int(i_off), t_on, t_off, False, ip, ""), notes, k,
                        cop_xz))
    _straddle_notes(raw, feet, cop_tolerance_m)
    _belt_peak_notes(raw, trial.forceplates, belts)
    for pc, notes, _, _ in raw:
        contacts.append(PlateContact(pc.side, pc.plate, pc.i_on, pc.i_off, pc.t_on, pc.t_off, not notes,
                                     pc.plate_index, "; ".join(notes)))
    contacts.sort(key=lambda c: (c.t_on, c.plate_index))
    return contacts


@dataclass(frozen=True)
class _FootContext:
    """The foot markers of a trial and what the contact tests derive from them."""

    feet: dict          # side -> {"heel", "toe"} -> (n_frames, 3), m, lab
    ptime: np.ndarray   # motion frame times, s
    n_an: int           # analog samples
    speeds: dict        # side -> marker -> horizontal speed, m/s
    lowest: dict        # side -> marker -> lowest height, m


def _contact_tests(ctx: _FootContext, plate, fy, atime, i_on, i_off, k, *, belt: bool, cop_tolerance_m, other_foot_m,
                   cop_inside_m, standing_speed_m_s, standing_height_m, min_stance_s, edge_margin_m):
    """(side, failed tests, COP (x, z) per frame) of one contact; side "" when no foot is visible."""
    feet = ctx.feet
    corners_xz = np.asarray(plate.corners, dtype=float)[:, [0, 2]]
    centre_xz = np.asarray(plate.centre, dtype=float)[[0, 2]]
    t_on, t_off = float(atime[i_on]), (float(atime[i_off]) if i_off < ctx.n_an else float(atime[-1]))
    ia = np.clip(np.searchsorted(atime, ctx.ptime[k]), i_on, i_off - 1)
    cop_raw = np.asarray(plate.cop, dtype=float)[ia][:, [0, 2]]
    cop_xz = np.where(np.isfinite(cop_raw), cop_raw, centre_xz)
    peak = np.nanmax(fy[i_on:i_off])
    # a belt's COP is tested where the load is at least half its peak (BELT_RELIABLE; see _belt_tests)
    reliable = (fy[ia] >= (BELT_RELIABLE if belt else 0.2) * peak) & np.all(np.isfinite(cop_raw), axis=1)
    dist = {s: _segment_distance(cop_xz, feet[s]["heel"][k][:, [0, 2]], feet[s]["toe"][k][:, [0, 2]]) for s in SIDES}
    med = {s: (np.nanmedian(dist[s]) if np.any(np.isfinite(dist[s])) else np.inf) for s in SIDES}
    if not np.isfinite(med["left"]) and not np.isfinite(med["right"]):
        return "", ["no foot marker visible during the contact"], cop_xz
    side = "left" if med["left"] <= med["right"] else "right"
    other = "right" if side == "left" else "left"
    notes: list[str] = []
    if i_on == 0:
        notes.append("loaded at the start of the recording")
    if i_off >= ctx.n_an:
        notes.append("loaded at the end of the recording")
    if t_off - t_on < min_stance_s:
        notes.append(f"{t_off - t_on:.2f} s long, shorter than a stance ({min_stance_s:g} s)")
    if reliable.any():
        inside = _polygon_signed_distance(corners_xz, cop_raw[reliable])
        if np.min(inside) < -cop_inside_m:
            notes.append(f"COP {-np.min(inside):.2f} m outside the plate")
        if belt:
            notes += _belt_tests(ctx, corners_xz, k[reliable], dist[side][reliable], side, other, plate.name,
                                 cop_tolerance_m=cop_tolerance_m, standing_height_m=standing_height_m)
        else:
            d_rel = dist[side][reliable]
            if np.any(np.isfinite(d_rel)) and np.nanmax(d_rel) > cop_tolerance_m:
                notes.append(f"COP up to {np.nanmax(d_rel):.2f} m from the {side} foot (> {cop_tolerance_m:g} m)")
            kr = k[reliable]
            with np.errstate(invalid="ignore"):
                planted = np.zeros(kr.size, dtype=bool)
                for m in ("heel", "toe"):
                    planted |= ((ctx.speeds[other][m][kr] < standing_speed_m_s)
                                & (feet[other][m][kr, 1] < ctx.lowest[other][m] + standing_height_m))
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
    return side, notes, cop_xz


#: Fraction of a belt contact's peak force above which its COP frames are tested (0.2 on other plates).
BELT_RELIABLE = 0.5
#: Shortest part of a belt contact's reliable frames with the other foot down on the same belt that refuses it.
BELT_SHARED_FRACTION = 0.10


def _belt_tests(ctx: _FootContext, corners_xz, kr, d_side, side, other, plate, *, cop_tolerance_m,
                standing_height_m) -> list[str]:
    """The one-foot tests of a treadmill belt: the other foot is not down on it, the COP follows this foot.

    On a belt the stance foot moves with the belt (0.5-0.7 m/s on the public treadmill walks), so the
    overground "planted" speed test cannot see it; the other foot shares the belt when its heel or toe
    marker is down (within ``standing_height_m`` of its lowest height) inside the belt's outline. It is
    refused when that holds in at least ``BELT_SHARED_FRACTION`` of the reliable frames: the belt's
    load is then the two feet's together. The COP is checked by its median distance from the foot's
    heel-toe segment, not its largest, and the COP frames of a belt are those at ``BELT_RELIABLE``
    (half) of the contact's peak force, not 20 %. These rules date from before the belt correction
    (:func:`belt_corrected_trial`), when the belts' vibration, unloaded level and COP offset put the
    COP of a single foot 10-33 cm from it at moderate loads; they also select the stances the
    correction is estimated from. After it, on the public treadmill walks, the COP at >= 20 % of the
    peak lies within 3.4 cm (fukuchi) and 9 cm (vanderzee, whose toe marker is the lateral 5th
    metatarsal head) of the foot, median 0.5-0.7 cm (``tests/test_treadmill_kinetics.py``).
    """
    notes = []
    with np.errstate(invalid="ignore"):
        down = np.zeros(kr.size, dtype=bool)
        for m in ("heel", "toe"):
            p = ctx.feet[other][m][kr]
            down |= ((p[:, 1] < ctx.lowest[other][m] + standing_height_m)
                     & (_polygon_signed_distance(corners_xz, p[:, [0, 2]]) > 0.0))
    shared = float(np.mean(down)) if kr.size else 0.0
    if shared >= BELT_SHARED_FRACTION:
        notes.append(f"both feet on belt {plate} ({other} foot down on it in {100 * shared:.0f} % of the contact): "
                     "the belt's load is the two feet's together")
    if np.any(np.isfinite(d_side)) and np.nanmedian(d_side) > cop_tolerance_m:
        notes.append(f"COP a median {np.nanmedian(d_side):.2f} m from the {side} foot (> {cop_tolerance_m:g} m)")
    return notes


#: Largest stance peak on a belt, as a multiple of the median peak of its clean stances.
BELT_MAX_PEAK_RATIO = 1.5


def _belt_peak_notes(raw, plates, belts) -> None:
    """A belt stance whose vertical peak is beyond what a walking body gives is refused: a spike or two feet.

    Walking loads one foot to 1.0-1.3 body weights; the median peak of a belt's otherwise clean
    stances stands for it (vanderzee_p10_trial3: 0.99-1.00 BW), and a stance above
    ``BELT_MAX_PEAK_RATIO`` times it (up to 2.9 BW there) is not one foot's walking load.
    """
    peaks = [float(np.nanmax(np.asarray(plates[pc.plate_index].force, dtype=float)[pc.i_on:pc.i_off, 1]))
             if pc.plate in belts else np.nan for pc, _, _, _ in raw]
    ref = [p for p, (pc, notes, _, _) in zip(peaks, raw) if np.isfinite(p) and not notes]
    if len(ref) < 5:
        return
    med = float(np.median(ref))
    for p, (pc, notes, _, _) in zip(peaks, raw):
        if np.isfinite(p) and p > BELT_MAX_PEAK_RATIO * med:
            notes.append(f"vertical force peak {p:.0f} N, {p / med:.1f} x the belt's median stance peak ({med:.0f} N): "
                         "more than one walking foot loads")


def _straddle_notes(raw, feet, cop_tolerance_m) -> None:
    """A foot loading two plates at once straddles them, and neither sees its whole load: say so in its notes."""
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
