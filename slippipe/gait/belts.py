"""Instrumented-treadmill belts: the belt's vibration and unloaded level out of its wrench, its COP offset from the feet.

A treadmill belt is a force plate whose frame carries a running belt and its motor. On the public
treadmill walks (``docs/accuracy.md``, "Treadmills") three things put its COP away from the stance
foot, and :func:`correct_belts` removes each when the data show it:

1. **Vibration.** The belt drive shakes the plate: fukuchi_WBDS19walkT01's left belt has 56 % of
   its fore-aft force power in a line at 124 Hz, which at the 150 Hz motion frames aliases into COP
   jumps of 10-15 cm between frames at full load. The belt's force and moment are low-pass filtered
   (zero-lag 4th-order Butterworth, :data:`BELT_CUTOFF_HZ`; walking GRF lies below 15 Hz) before its
   COP is computed.
2. **Unloaded level.** The reader removes a plate's unloaded baseline only when its unloaded
   samples are quiet (SD below 5 N); a belt never is, so its level (-20 and +34 N on
   vanderzee_p10_trial3) and its moment stay in the COP (``M0 / F``: 5 cm at 100 N for 5 N*m). After
   the filter, the mean force and moment over the belt's unloaded samples (its swing phases, below
   :func:`belt_threshold_n`, 50 ms away from a loaded sample) are removed.
3. **Sensor position.** The COP comes from the moments about the sensor origin, which
   FORCE_PLATFORM:ORIGIN places relative to the belt surface. An ORIGIN that is missing (all zero on
   vanderzee) or wrong puts the COP at a constant horizontal offset (its x, y) and at a height below
   the belt surface (its z, the depth z0: the COP then misses ``z0 F_h / F_v``). The horizontal
   offset is estimated per belt by least squares: the distance of the COP from the stance foot's
   heel-toe segment, over the frames of the clean single-foot stances where the load is at least 20 %
   of the stance's peak, robust (soft-L1, 2 cm scale), within :data:`OFFSET_BOUND_M`; it is applied
   only when the evidence holds (:func:`estimate_cop_offset`). The depth is fitted the same way
   (within :data:`DEPTH_BOUNDS_M`) and reported, but **never applied**: the feet do not identify it.
   A depth moves the COP by ``z0 F_x / F_y`` (at most 0.2 z0 in walking), forwards at the strike and
   backwards at push-off, i.e. it squeezes the COP path; a real COP path starts behind the heel
   marker's contact and ends past the toe marker, so the segment distance prefers a depth that
   squeezes it inside the markers (planted 0.06 and 0.15 m: fitted 0.00,
   ``tests/test_treadmill_kinetics.py``). The COP error a missing depth leaves is at most 0.2 z0.

Overground plates are not touched.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..trial import ForcePlate, Trial
from .footline import foot_points as _foot_points
from .footline import segment_distance as _segment_distance

__all__ = ["BeltCorrection", "cop_on_surface", "correct_belts", "estimate_cop_offset", "filter_belt"]

#: Low-pass cutoff of a belt's force and moment, Hz (walking GRF content is below 15 Hz).
BELT_CUTOFF_HZ = 20.0
#: Largest horizontal COP offset estimated, m (the sensor origin within a belt's half width).
OFFSET_BOUND_M = 0.15
#: Bounds of the sensor depth below the belt surface, m (instrumented treadmills: 0-0.2 m).
DEPTH_BOUNDS_M = (0.0, 0.2)
#: Fewest clean single-foot stances an offset is estimated from.
MIN_STANCES = 8
#: Largest difference of the offset fitted on the odd and on the even stances, m.
MAX_HALF_DIFFERENCE_M = 0.03
#: Unloaded samples this close (s) to a loaded one are not used for the belt's level.
GUARD_S = 0.05


@dataclass(frozen=True)
class BeltCorrection:
    """What :func:`correct_belts` did to one belt.

    Attributes
    ----------
    plate : str
        Plate name.
    cutoff_hz : float
        Low-pass cutoff of force and moment, Hz.
    level_n, level_n_m : ndarray, shape (3,)
        Unloaded force (N) and moment (N*m) removed, lab frame.
    n_unloaded : int
        Unloaded samples the level comes from.
    offset_m : ndarray, shape (2,)
        Horizontal COP offset estimated (lab x, z), m; zeros when not applied.
    depth_m : float
        Sensor depth applied, m: always 0 (the stated ORIGIN's); see the module docstring.
    depth_fitted_m : float
        Sensor depth the COP-to-foot fit gives, m (reported, not applied; NaN when not fitted).
    n_stances, n_frames : int
        Clean single-foot stances and frames the estimate comes from.
    rms_before_m, rms_after_m : float
        RMS distance of the COP from the heel-toe segment before and after the offset, m.
    half_difference_m : float
        Largest difference of the offset fitted on odd and on even stances, m.
    applied : bool
        Whether the offset was applied.
    reason : str
        One line: the estimate and its evidence, or why it was not applied.
    """

    plate: str
    cutoff_hz: float
    level_n: np.ndarray
    level_n_m: np.ndarray
    n_unloaded: int
    offset_m: np.ndarray
    depth_m: float
    depth_fitted_m: float = float("nan")
    n_stances: int = 0
    n_frames: int = 0
    rms_before_m: float = float("nan")
    rms_after_m: float = float("nan")
    half_difference_m: float = float("nan")
    applied: bool = False
    reason: str = ""

    def attrs(self) -> dict:
        """Flat attributes (``belt_<plate>_...``) for a stage group."""
        p = f"belt_{self.plate}_"
        return {p + "cutoff_hz": self.cutoff_hz, p + "level_n": self.level_n.tolist(),
                p + "level_n_m": self.level_n_m.tolist(), p + "n_unloaded": self.n_unloaded,
                p + "cop_offset_m": self.offset_m.tolist(), p + "sensor_depth_m": self.depth_m,
                p + "sensor_depth_fitted_m": self.depth_fitted_m,
                p + "n_stances": self.n_stances, p + "rms_before_m": self.rms_before_m,
                p + "rms_after_m": self.rms_after_m, p + "half_difference_m": self.half_difference_m,
                p + "applied": self.applied, p + "reason": self.reason}


def cop_on_surface(force: np.ndarray, moment: np.ndarray, centre: np.ndarray, *, fz_min_n: float) -> np.ndarray:
    """COP (lab, m) on the horizontal surface through `centre` of a wrench about `centre` (lab, y up).

    With ``r = (dx, 0, dz)`` from the centre, ``M = r x F + T y``: ``Mx = -dz Fy`` and ``Mz = dx Fy``.
    NaN where ``|Fy| < fz_min_n``.
    """
    fy = force[:, 1]
    ok = np.abs(fy) >= fz_min_n
    safe = np.where(ok, fy, 1.0)
    cop = np.column_stack([centre[0] + moment[:, 2] / safe, np.full(fy.shape, centre[1]),
                           centre[2] - moment[:, 0] / safe])
    cop[~ok] = np.nan
    return cop


#: Largest unloaded level (N) and noise SD (N) of a belt that :func:`belt_threshold_n` corrects for.
BELT_MAX_OFFSET_N, BELT_MAX_NOISE_N = 50.0, 20.0


def belt_threshold_n(fy: np.ndarray, threshold_n: float) -> float:
    """Contact threshold of a treadmill belt: `threshold_n` above its unloaded level, and above its noise.

    A belt is unloaded while its foot swings (35-40 % of a walk), so the lowest 15 % of its vertical
    force samples are unloaded ones, the lower tail of the unloaded cluster: starting from their median
    and MAD, the cluster is the samples within ``max(4 s, threshold_n)`` of the level, three times, and
    its median is the belt's unloaded level b and 1.4826 x its MAD the noise SD s. The threshold is
    ``b + max(threshold_n, 5 s)``. The public split-belt walk (vanderzee_p10_trial3, 12-bit analog,
    baseline not removed) has levels near -20 and +34 N: with 20 N above zero its right belt counted
    one 60 s contact. A level beyond
    ``BELT_MAX_OFFSET_N`` or noise beyond ``BELT_MAX_NOISE_N`` (a belt never unloaded) leaves
    `threshold_n`.
    """
    f = fy[np.isfinite(fy)]
    if f.size < 10:
        return threshold_n
    low = f[f <= np.percentile(f, 15)]
    b = float(np.median(low))
    sd = 1.4826 * float(np.median(np.abs(low - b)))
    for _ in range(3):   # the lowest 15 % are the unloaded cluster's lower tail: re-centre on the whole cluster
        cluster = f[np.abs(f - b) <= max(4.0 * sd, threshold_n)]
        b = float(np.median(cluster))
        sd = 1.4826 * float(np.median(np.abs(cluster - b)))
    if not (abs(b) <= BELT_MAX_OFFSET_N and sd <= BELT_MAX_NOISE_N):
        return threshold_n
    return b + max(threshold_n, 5.0 * sd)


def filter_belt(plate: ForcePlate, rate_hz: float, threshold_n: float,
                cutoff_hz: float = BELT_CUTOFF_HZ) -> tuple[ForcePlate, np.ndarray, np.ndarray, int]:
    """The belt low-passed, its unloaded level removed and its COP recomputed; (plate, level N, level N*m, n)."""
    from ..methods.filtering import lowpass

    force = np.asarray(plate.force, dtype=float)
    moment = np.asarray(plate.moment, dtype=float)
    if not (np.all(np.isfinite(force)) and np.all(np.isfinite(moment))) or cutoff_hz >= 0.5 * rate_hz:
        return plate, np.zeros(3), np.zeros(3), 0
    f = lowpass(force, cutoff_hz=cutoff_hz, fs_hz=rate_hz)
    m = lowpass(moment, cutoff_hz=cutoff_hz, fs_hz=rate_hz)
    loaded = f[:, 1] >= belt_threshold_n(f[:, 1], threshold_n)
    g = max(1, round(GUARD_S * rate_hz))
    near = np.convolve(loaded.astype(float), np.ones(2 * g + 1), mode="same") > 0
    unloaded = ~near
    n0 = int(unloaded.sum())
    lf = f[unloaded].mean(axis=0) if n0 >= g else np.zeros(3)
    lm = m[unloaded].mean(axis=0) if n0 >= g else np.zeros(3)
    f, m = f - lf, m - lm
    cop = cop_on_surface(f, m, np.asarray(plate.centre, dtype=float), fz_min_n=plate.fz_min_n)
    free = m[:, 1] - (cop[:, 2] - plate.centre[2]) * f[:, 0] + (cop[:, 0] - plate.centre[0]) * f[:, 2]
    return dataclasses.replace(plate, force=f, moment=m, cop=cop, free_moment=free), lf, lm, (n0 if n0 >= g else 0)


def _shifted(cop_xz, f, q):
    return cop_xz + q[:2] + q[2] * f[:, [0, 2]] / f[:, 1:2]


def _fit(cop_xz, f, heel, toe, depth: bool = True):
    """(x offset, z offset, depth) minimising the robust COP-to-segment distance; depth 0 when not fitted."""
    from scipy.optimize import least_squares


    b = OFFSET_BOUND_M
    if depth:
        def fun(q):
            return _segment_distance(_shifted(cop_xz, f, q), heel, toe)
        q = least_squares(fun, np.zeros(3), bounds=([-b, -b, DEPTH_BOUNDS_M[0]], [b, b, DEPTH_BOUNDS_M[1]]),
                          loss="soft_l1", f_scale=0.02).x
        return q

    def fun2(q):
        return _segment_distance(cop_xz + q, heel, toe)
    q = least_squares(fun2, np.zeros(2), bounds=([-b, -b], [b, b]), loss="soft_l1", f_scale=0.02).x
    return np.array([q[0], q[1], 0.0])


def _fit_halves(cop_xz, force, heel, toe, stance, ids, depth):
    """The fit on all stances and the largest odd/even difference of (offset, depth)."""
    q = _fit(cop_xz, force, heel, toe, depth)
    halves = [np.isin(stance, ids[j::2]) for j in (0, 1)]
    qh = [_fit(cop_xz[h], force[h], heel[h], toe[h], depth) for h in halves]
    diff = np.abs(qh[0] - qh[1])
    return q, float(np.max(diff[:2])), float(diff[2])


def estimate_cop_offset(cop_xz: np.ndarray, force: np.ndarray, heel_xz: np.ndarray, toe_xz: np.ndarray,
                        stance: np.ndarray) -> dict:
    """COP offset (x, z) of one belt from its single-foot stances, the evidence, and the depth fit (reported).

    Parameters
    ----------
    cop_xz : ndarray, shape (n, 2)
        COP on the belt, lab x and z, m, at the stance frames used.
    force : ndarray, shape (n, 3)
        GRF at those frames, lab, N (``force[:, 1]`` > 0).
    heel_xz, toe_xz : ndarray, shape (n, 2)
        The stance foot's heel and toe markers, m.
    stance : ndarray of int, shape (n,)
        Stance number of each frame.

    Returns
    -------
    dict
        ``offset_m`` (2,), ``depth_m`` (0: applied), ``depth_fitted_m`` (reported), ``rms_before_m``,
        ``rms_after_m``, ``half_difference_m``, ``n_stances``, ``n_frames``, ``applied`` and ``reason``.
        The offset is applied when it comes from at least :data:`MIN_STANCES` stances, the fits on the
        odd and on the even stances agree within :data:`MAX_HALF_DIFFERENCE_M`, no component sits at
        its bound and the RMS distance falls.
    """

    ok = np.all(np.isfinite(np.column_stack([cop_xz, force, heel_xz, toe_xz])), axis=1) & (force[:, 1] > 0)
    cop_xz, force, heel_xz, toe_xz, stance = cop_xz[ok], force[ok], heel_xz[ok], toe_xz[ok], stance[ok]
    ids = np.unique(stance)
    out = {"offset_m": np.zeros(2), "depth_m": 0.0, "depth_fitted_m": float("nan"), "rms_before_m": float("nan"),
           "rms_after_m": float("nan"), "half_difference_m": float("nan"), "n_stances": int(ids.size),
           "n_frames": int(stance.size), "applied": False}
    if ids.size < MIN_STANCES:
        out["reason"] = f"{ids.size} clean single-foot stances, fewer than {MIN_STANCES}: no COP offset estimated"
        return out
    depth = float(_fit(cop_xz, force, heel_xz, toe_xz, True)[2])   # reported only: the feet do not identify it
    q, d_off, _ = _fit_halves(cop_xz, force, heel_xz, toe_xz, stance, ids, False)
    d0 = _segment_distance(cop_xz, heel_xz, toe_xz)
    d1 = _segment_distance(cop_xz + q[:2], heel_xz, toe_xz)
    out.update(rms_before_m=float(np.sqrt(np.mean(d0 ** 2))), rms_after_m=float(np.sqrt(np.mean(d1 ** 2))),
               half_difference_m=d_off, depth_fitted_m=depth)
    what = (f"COP offset ({q[0]:+.3f}, {q[1]:+.3f}) m (lab x, z) from {ids.size} single-foot stances "
            f"({stance.size} frames): COP-to-foot RMS {out['rms_before_m']:.3f} -> {out['rms_after_m']:.3f} m, "
            f"odd/even stances agree within {d_off:.3f} m; sensor depth fitted {depth:.3f} m, not applied "
            "(not identified by the feet), 0 used")
    if d_off > MAX_HALF_DIFFERENCE_M:
        out["reason"] = what + f"; offset halves > {MAX_HALF_DIFFERENCE_M:g} m apart: not applied"
    elif np.any(np.abs(q[:2]) >= OFFSET_BOUND_M - 1e-6):
        out["reason"] = what + f"; offset at the {OFFSET_BOUND_M:g} m bound: not applied"
    elif not out["rms_after_m"] < out["rms_before_m"]:
        out["reason"] = what + "; no improvement: offset not applied"
    else:
        out.update(offset_m=q[:2].copy(), applied=True, reason=what + "; offset applied")
    return out


def correct_belts(trial: Trial, belts: Sequence[str], stances: Callable, *, threshold_n: float = 20.0,
                  cutoff_hz: float = BELT_CUTOFF_HZ) -> tuple[Trial, dict]:
    """The trial with its belts filtered, zeroed and their COP offset applied; and what was done per belt.

    Parameters
    ----------
    trial : Trial
        With force plates on ``trial.analog``.
    belts : sequence of str
        Names of the belt plates.
    stances : callable
        ``stances(trial) -> list of (plate_index, side, motion frames, analog samples)``, the clean
        single-foot contacts of a trial (:func:`slippipe.gait.contacts.assign_plate_contacts` without
        the correction).
    threshold_n : float, default 20.0
        Contact threshold above the belt's unloaded level, N.
    cutoff_hz : float, default :data:`BELT_CUTOFF_HZ`
        Low-pass cutoff, Hz.

    Returns
    -------
    trial : Trial
        A copy with the corrected belt plates (the same object when there is no belt).
    corrections : dict of str to BeltCorrection
    """

    names = set(belts)
    if not names or trial.analog is None:
        return trial, {}
    rate = float(trial.analog.rate_hz)
    plates, levels = list(trial.forceplates), {}
    for i, p in enumerate(plates):
        if p.name in names:
            plates[i], lf, lm, n0 = filter_belt(p, rate, threshold_n, cutoff_hz)
            levels[p.name] = (lf, lm, n0)
    filtered = dataclasses.replace(trial, forceplates=tuple(plates))
    feet = _foot_points(filtered, None)
    per_plate: dict[int, list] = {}
    for ip, side, k, ia in stances(filtered):
        if plates[ip].name in names:
            per_plate.setdefault(ip, []).append((side, k, ia))
    out = {}
    for i, p in enumerate(plates):
        if p.name not in names:
            continue
        rows = per_plate.get(i, [])
        cols = [[], [], [], [], []]
        for j, (side, k, ia) in enumerate(rows):
            f = p.force[ia]
            keep = f[:, 1] >= 0.2 * np.nanmax(p.force[ia[0]:ia[-1] + 1, 1])
            for c, v in zip(cols, (p.cop[ia][keep][:, [0, 2]], f[keep], feet[side]["heel"][k[keep]][:, [0, 2]],
                                   feet[side]["toe"][k[keep]][:, [0, 2]], np.full(int(keep.sum()), j))):
                c.append(v)
        est = estimate_cop_offset(*[np.concatenate(c) if c else np.empty((0, w)) for c, w in
                                    zip(cols[:4], (2, 3, 2, 2))],
                                  np.concatenate(cols[4]) if cols[4] else np.empty(0, dtype=int))
        if est["applied"]:
            cop = p.cop.copy()
            cop[:, [0, 2]] += est["offset_m"]
            plates[i] = dataclasses.replace(p, cop=cop)
        lf, lm, n0 = levels[p.name]
        out[p.name] = BeltCorrection(
            p.name, cutoff_hz, lf, lm, n0, est["offset_m"], est["depth_m"], est["depth_fitted_m"], est["n_stances"],
            est["n_frames"], est["rms_before_m"], est["rms_after_m"], est["half_difference_m"], est["applied"],
            est["reason"])
    return dataclasses.replace(trial, forceplates=tuple(plates)), out
