"""Treadmill trials: detection and belt velocity.

On a treadmill the walker stays in place and each stance foot is carried
backwards by its belt. slippipe measures gait relative to the belt: a belt
velocity ``v_b`` (m/s, along the walker's forward axis, negative when the
belt runs backwards under the walker) turns a lab position ``x`` into a belt
position ``x - v_b t``. Step lengths, speeds, slip coordinates, slip
distances and slip velocities are measured that way
(:mod:`slippipe.gait.events`), so a slip is the foot moving relative to its
belt. Overground, ``v_b = 0`` and nothing changes.

Belt velocity
-------------
Per foot (split-belt treadmills have two belts), :func:`belt_velocity`: for
its heel and its toe marker, the forward velocity in the middle of the
marker's grounded phases (within ``flat_height_m``, 3 cm, of its low height,
vertical speed below 0.1 m/s); the more backward of the two. A standing foot
rolls forwards over its sole, so the marker that is not the pivot creeps
forwards (1-5 cm/s overground on the public walks); the pivot moves with the
ground or the belt. Overground this gives 0.00-0.02 m/s; the spread (median
absolute deviation over the grounded phases) is stored as well.

Detection
---------
In order:

1. ``treadmill=True`` / ``False`` given: used (``source="option"``).
2. The stance feet move: the belt velocity of both feet is backwards, faster
   than ``min_belt_speed_m_s`` (0.15 m/s), while the pelvis's mean forward
   speed is below half of that belt speed (``source="markers"``). Overground
   the stance foot is still and the pelvis travels at walking speed; on a
   treadmill the pelvis stays and the stance feet run back.
3. When the markers cannot decide (no flat stance frames, too short), a
   C3D entry that says so (any provenance text containing "treadmill") or
   the plates of an instrumented treadmill (two plates at least 1.5 m long,
   at least 2.5 times as long as wide, parallel and side by side) make it a
   treadmill (``source="c3d"`` or ``"plates"``). Plates alone never
   overrule the markers: labs keep their treadmill plates declared in
   overground trials.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..trial import SIDES, Group, Trial

__all__ = ["TreadmillResult", "belt_velocity", "treadmill_plates", "detect_treadmill"]


@dataclass(frozen=True)
class TreadmillResult:
    """Outcome of :func:`detect_treadmill`.

    Parameters
    ----------
    treadmill : bool
        Whether the trial is on a treadmill.
    source : str
        What decided: ``"option"``, ``"markers"``, ``"c3d"``, ``"plates"``
        or ``"default"`` (overground when nothing says otherwise).
    reason : str
        One-line human-readable account.
    belt_velocity_m_s : dict of str to float
        Per side, the belt velocity used along the walker's forward axis,
        m/s (negative: backwards); 0.0 overground.
    measured_velocity_m_s : dict of str to float
        Per side, the stance-foot velocity measured (NaN when no flat stance
        frame), m/s.
    spread_m_s : dict of str to float
        Per side, the median absolute deviation of the stance-foot velocity,
        m/s.
    n_frames : dict of str to int
        Per side, the flat stance frames used.
    pelvis_speed_m_s : float
        Mean forward speed of the pelvis over the trial, m/s.
    plates : list of str
        Names of the plates that look like a treadmill's.
    """

    treadmill: bool
    source: str
    reason: str
    belt_velocity_m_s: dict[str, float] = field(default_factory=lambda: {s: 0.0 for s in SIDES})
    measured_velocity_m_s: dict[str, float] = field(default_factory=lambda: {s: float("nan") for s in SIDES})
    spread_m_s: dict[str, float] = field(default_factory=lambda: {s: float("nan") for s in SIDES})
    n_frames: dict[str, int] = field(default_factory=lambda: {s: 0 for s in SIDES})
    pelvis_speed_m_s: float = float("nan")
    plates: list = field(default_factory=list)

    @property
    def belt_speed_m_s(self) -> float:
        """Mean belt speed over the two sides (m/s, positive backwards under the walker)."""
        return float(-np.mean([self.belt_velocity_m_s[s] for s in SIDES]))

    def to_group(self) -> Group:
        """The ``/kinematics/treadmill`` group (attributes only)."""
        attrs: dict[str, object] = {"treadmill": bool(self.treadmill), "source": self.source, "reason": self.reason,
                                    "pelvis_speed_m_s": float(self.pelvis_speed_m_s),
                                    "belt_speed_m_s": self.belt_speed_m_s, "plates": ",".join(self.plates),
                                    "unit": "m/s", "frame": "sagittal (walker's forward axis; negative = backwards)"}
        for s in SIDES:
            attrs[f"belt_velocity_{s}_m_s"] = float(self.belt_velocity_m_s[s])
            attrs[f"measured_velocity_{s}_m_s"] = float(self.measured_velocity_m_s[s])
            attrs[f"spread_{s}_m_s"] = float(self.spread_m_s[s])
            attrs[f"n_frames_{s}"] = int(self.n_frames[s])
        return Group({}, attrs)

    @classmethod
    def from_group(cls, group: Group) -> "TreadmillResult":
        """Inverse of :meth:`to_group`.

        Parameters
        ----------
        group : Group
            As written by :meth:`to_group` (possibly read back from HDF5).

        Returns
        -------
        TreadmillResult
        """
        a = group.attrs
        plates = str(a.get("plates", ""))
        return cls(treadmill=bool(a["treadmill"]), source=str(a["source"]), reason=str(a["reason"]),
                   belt_velocity_m_s={s: float(a[f"belt_velocity_{s}_m_s"]) for s in SIDES},
                   measured_velocity_m_s={s: float(a[f"measured_velocity_{s}_m_s"]) for s in SIDES},
                   spread_m_s={s: float(a[f"spread_{s}_m_s"]) for s in SIDES},
                   n_frames={s: int(a[f"n_frames_{s}"]) for s in SIDES},
                   pelvis_speed_m_s=float(a["pelvis_speed_m_s"]), plates=plates.split(",") if plates else [])


def belt_velocity(time: np.ndarray, heel: np.ndarray, toe: np.ndarray, *, flat_height_m: float = 0.03,
                  flat_vertical_speed_m_s: float = 0.1) -> tuple[float, float, int]:
    """Forward velocity of one foot while it stands flat.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    heel, toe : ndarray, shape (n, 3)
        Heel and toe points in the walker's sagittal frame (x forward, y up),
        m, filtered.
    flat_height_m : float, default 0.03
        Largest height of a marker above its 5th percentile for a grounded
        frame, m.
    flat_vertical_speed_m_s : float, default 0.1
        Largest vertical speed of a marker for a grounded frame, m/s.

    Returns
    -------
    velocity_m_s : float
        Forward velocity of the planted foot: for the heel and for the toe
        marker, the median (weighted by frames) over its grounded runs of at
        least 8 frames (within ``flat_height_m`` of its low height, vertical
        speed below ``flat_vertical_speed_m_s``) of the least-squares slope
        of its x over the central half of the run (away from the landing and
        the lift-off, where a 6 Hz filter smears the swing velocity in); the
        smaller (more backward) of the two. A standing foot rolls forwards
        over its sole, and the marker that is not the pivot creeps forwards
        by 1-5 cm/s overground. m/s; NaN without a run.
    spread_m_s : float
        Median absolute deviation of that marker's run slopes, m/s.
    n_frames : int
        Frames used (central halves) for that marker.
    """
    time = np.asarray(time, dtype=float)
    best = (float("nan"), float("nan"), 0)
    for marker in (heel, toe):
        v, spread, n = _planted_velocity(time, np.asarray(marker, dtype=float), flat_height_m=flat_height_m,
                                         flat_vertical_speed_m_s=flat_vertical_speed_m_s)
        if np.isfinite(v) and not v >= best[0]:
            best = (v, spread, n)
    return best


def _planted_velocity(time, p, *, flat_height_m, flat_vertical_speed_m_s):
    """Weighted median of the forward slopes of one marker over the central halves of its grounded runs."""
    if time.size < 5 or not np.isfinite(p[:, 1]).any():
        return float("nan"), float("nan"), 0
    v = np.gradient(p, time, axis=0)
    with np.errstate(invalid="ignore"):
        low = ((p[:, 1] <= np.nanpercentile(p[:, 1], 5) + flat_height_m)
               & (np.abs(v[:, 1]) < flat_vertical_speed_m_s) & np.isfinite(v[:, 0]))
    slopes, weights = [], []
    d = np.diff(np.concatenate(([0], low.astype(np.int8), [0])))
    for i0, i1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        m = i1 - i0
        if m < 8:
            continue
        c0, c1 = i0 + m // 4, i1 - m // 4  # the central half: away from the landing and the lift-off
        tt = time[c0:c1] - time[c0:c1].mean()
        slopes.append(float(np.polyfit(tt, p[c0:c1, 0], 1)[0]))
        weights.append(c1 - c0)
    if not slopes:
        return float("nan"), float("nan"), 0
    slopes = np.asarray(slopes)
    order = np.argsort(slopes)
    cw = np.cumsum(np.asarray(weights, dtype=float)[order])
    loc = float(slopes[order][np.searchsorted(cw, 0.5 * cw[-1])])  # weighted median
    return loc, float(np.median(np.abs(slopes - loc))), int(np.sum(weights))


def treadmill_plates(plates, *, min_length_m: float = 1.5, min_aspect: float = 2.5,
                     max_gap_m: float = 0.1) -> list[str]:
    """Names of force plates that look like an instrumented treadmill's.

    Two plates count when each is at least ``min_length_m`` long and
    ``min_aspect`` times as long as wide, their long axes are parallel
    (within 10 degrees) and they lie side by side (closer than ``max_gap_m``
    across, overlapping along).

    Parameters
    ----------
    plates : sequence of ForcePlate
        With ``corners`` (4, 3) in m, lab frame (y up).
    min_length_m : float, default 1.5
        Shortest treadmill plate, m (instrumented treadmills: 1.7-2.0 m;
        large overground plates: up to 1.2 m).
    min_aspect : float, default 2.5
        Smallest length / width ratio.
    max_gap_m : float, default 0.1
        Largest gap between the two plates across the belts, m.

    Returns
    -------
    list of str
        The names of a matching pair, or ``[]``.
    """
    info = []
    for p in plates:
        c = np.asarray(p.corners, dtype=float)[:, [0, 2]]
        e1, e2 = c[1] - c[0], c[2] - c[1]
        l1, l2 = np.hypot(*e1), np.hypot(*e2)
        if not (l1 > 0 and l2 > 0):   # degenerate corners (a synthetic plate): no treadmill belt
            continue
        long_axis, length, width = (e1 / l1, l1, l2) if l1 >= l2 else (e2 / l2, l2, l1)
        if width > 0 and length >= min_length_m and length / width >= min_aspect:
            info.append((p.name, c.mean(axis=0), long_axis, length, width))
    for i in range(len(info)):
        for j in range(i + 1, len(info)):
            n1, c1, a1, len1, w1 = info[i]
            n2, c2, a2, len2, w2 = info[j]
            if abs(float(a1 @ a2)) < np.cos(np.radians(10.0)):
                continue
            d = c2 - c1
            along = abs(float(d @ a1))
            across = abs(float(d[0] * a1[1] - d[1] * a1[0]))
            if along < 0.5 * min(len1, len2) and across - 0.5 * (w1 + w2) < max_gap_m:
                return [n1, n2]
    return []


def _mentions_treadmill(value) -> bool:
    if isinstance(value, str):
        return "treadmill" in value.lower()
    if isinstance(value, Mapping):
        return any(_mentions_treadmill(k) or _mentions_treadmill(v) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return any(_mentions_treadmill(v) for v in value)
    return False


def detect_treadmill(
    trial: Trial,
    *,
    time: np.ndarray,
    heel: Mapping[str, np.ndarray],
    toe: Mapping[str, np.ndarray],
    pelvis: np.ndarray,
    override: bool | None = None,
    min_belt_speed_m_s: float = 0.15,
) -> TreadmillResult:
    """Decide whether a trial is on a treadmill and measure the belt velocity.

    Parameters
    ----------
    trial : Trial
        For its force plates and provenance.
    time : ndarray, shape (n,)
        Frame times, s.
    heel, toe : mapping of side to ndarray, shape (n, 3)
        Heel and toe points per side in the walker's sagittal frame
        (:meth:`slippipe.gait.sagittal.Sagittal.in_plane`), m.
    pelvis : ndarray, shape (n, 3)
        Pelvis centre in the same frame, m.
    override : bool or None, default None
        True / False: treadmill or overground whatever the evidence.
    min_belt_speed_m_s : float, default 0.15
        Slowest belt the markers detect, m/s.

    Returns
    -------
    TreadmillResult
    """
    time = np.asarray(time, dtype=float)
    meas, spread, nfr = {}, {}, {}
    for s in SIDES:
        meas[s], spread[s], nfr[s] = belt_velocity(time, heel[s], toe[s])
    px = np.asarray(pelvis, dtype=float)[:, 0]
    ok = np.flatnonzero(np.isfinite(px))
    duration = float(time[ok[-1]] - time[ok[0]]) if ok.size >= 2 else 0.0
    pelvis_speed = float((px[ok[-1]] - px[ok[0]]) / duration) if duration > 0 else float("nan")
    plates = treadmill_plates(trial.forceplates) if trial.forceplates else []
    says = _mentions_treadmill(dict(trial.provenance))
    belt_meas = {s: (meas[s] if np.isfinite(meas[s]) else float(np.nanmean([meas[x] for x in SIDES])))
                 for s in SIDES} if any(np.isfinite(meas[x]) for x in SIDES) else {s: float("nan") for s in SIDES}
    common = dict(measured_velocity_m_s=meas, spread_m_s=spread, n_frames=nfr, pelvis_speed_m_s=pelvis_speed,
                  plates=plates)
    desc = (f"stance feet {', '.join(f'{s} {meas[s]:+.2f}' for s in SIDES)} m/s, pelvis {pelvis_speed:+.2f} m/s")

    def result(is_tm: bool, source: str, reason: str) -> TreadmillResult:
        if is_tm:
            if not all(np.isfinite(belt_meas[s]) for s in SIDES):
                reason += "; belt velocity unknown (no flat stance frame): 0 used"
            belt = {s: (belt_meas[s] if np.isfinite(belt_meas[s]) else 0.0) for s in SIDES}
        else:
            belt = {s: 0.0 for s in SIDES}
        return TreadmillResult(is_tm, source, reason, belt_velocity_m_s=belt, **common)

    if override is not None:
        return result(bool(override), "option", f"{'treadmill' if override else 'overground'} by option ({desc})")
    known = all(np.isfinite(meas[s]) for s in SIDES) and np.isfinite(pelvis_speed) and duration >= 1.0
    if known:
        back = all(meas[s] < -min_belt_speed_m_s for s in SIDES)
        belt_speed = -float(np.mean([meas[s] for s in SIDES]))
        if back and abs(pelvis_speed) < 0.5 * belt_speed:
            return result(True, "markers", f"the stance feet move backwards with a belt ({desc})")
        if not back and abs(pelvis_speed) >= min_belt_speed_m_s:
            note = f"; plates {'/'.join(plates)} look like a treadmill's but the walker travels" if plates else ""
            return result(False, "markers", f"overground: the stance feet stand still and the pelvis travels ({desc})"
                          + note)
    if says:
        return result(True, "c3d", f"the file says treadmill ({desc})")
    if plates:
        return result(True, "plates", f"plates {'/'.join(plates)} are side-by-side treadmill plates ({desc})")
    return result(False, "default", f"no treadmill evidence ({desc})")
