"""Realistic synthetic in-shoe force logs built from real force-plate trials.

The shoe of each foot sees the load between the ground and that foot. Where
the foot stands on a force plate (a clean contact), that load *is* the plate
wrench, so :func:`synthesize_forcelog` takes it from the plate, moves it into
the foot (ankle) frame that follows the foot markers, then into the sensor
frame of a mounting (rotation + translation), adds sensor noise, samples it
at the logger's own rate on the logger's own clock (a known offset and
drift), and drops packets (isolated losses, bursts and long dropouts).

What the plates do not see has to be made up, and this is stated in the
truth object (``source`` per sample):

* swing (``source 0``): zero load plus sensor noise;
* stance on plate (``source 1``): the plate wrench (truth, exact);
* stance off the plates (``source 2``): a *plausible* stance: the same
  foot's plate stance in its ankle frame (or the other foot's, mirrored
  left/right), time-warped to the stance duration and scaled by a few
  percent. Stance intervals come from the kinematic foot strikes/offs of the
  trial (Zeni et al.), and outside the capture window (the logger starts
  ``pre_s`` before and stops ``post_s`` after it) from the gait continued
  with the trial's stride time and ``stride_cv`` variability. Without any
  clean plate contact a parametric double-hump stance is used.

These synthesized stances make the log look like a real walk (the sync must
not lock onto them), but nothing is tested against them.

:func:`repeat_gait` builds a long trial (e.g. 60 s on a split-belt
instrumented treadmill: one plate per foot) by repeating a real trial's
plate stances with stride-to-stride variability: every stance is then on a
plate, which is what makes clock drift identifiable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import SyncError
from .frames import Transform, foot_frames
from .shoe.sync import foot_points
from .trial import SIDES, Channel, Event, ForcePlate, Stream, Subject, Trial

__all__ = ["SyntheticLog", "synthesize_forcelog", "repeat_gait", "add_trigger_channel", "default_mounting",
           "gait_stances"]

_EDGE_S = 0.03  # plate samples kept before the strike and after the foot off (the foot is already touching)
_MIRROR_F = np.array([1.0, 1.0, -1.0])   # reflection z -> -z of a polar vector
_MIRROR_M = np.array([-1.0, -1.0, 1.0])  # ... and of an axial vector


def default_mounting(foot: str) -> Transform:
    """A realistic sensor mounting: sensor z along the sole normal, origin under the ankle.

    The sensor frame has x forward, y to the foot's left, z up (usual for
    6-axis load cells), tilted 3 deg about its x axis and 4 deg about its y
    axis; its origin is 3 cm in front of and 5.5 cm below the ankle origin
    (in the sole), 1 cm medial.

    Parameters
    ----------
    foot : str
        ``"left"`` or ``"right"``.

    Returns
    -------
    Transform
        ``"sensor_<foot>" -> "ankle_<foot>"``.
    """
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # columns: sensor x, y, z in ankle axes
    a, b = math.radians(3.0), math.radians(4.0)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    medial = -0.01 if foot == "right" else 0.01  # ankle z points to the walker's right
    return Transform(f"sensor_{foot}", f"ankle_{foot}", base @ rx @ ry, np.array([0.03, -0.055, medial]))


@dataclass(frozen=True)
class SyntheticLog:
    """A synthetic force log and its truth.

    Parameters
    ----------
    time : ndarray, shape (n_rows,)
        Logger-clock time stamps of the rows kept (dropped packets removed), s.
    sensors : dict of str to (force, moment)
        Per sensor, (n_rows, 3) arrays in the sensor frame: N and N*m about
        the sensor origin, load on the foot.
    trigger : ndarray or None
        Trigger column (n_rows,), V.
    rate_hz : float
        Logger rate, Hz.
    mounting : dict of str to Transform
        Sensor -> ankle transforms.
    offset_s, drift_ppm : float
        The clock truth: ``t_mocap = (1 + drift_ppm 1e-6) t_log + offset_s``.
    grid : ndarray, shape (n,)
        Full logger grid (before dropping), s.
    dropped : ndarray, shape (n_dropped,)
        Indices into ``grid`` of the dropped rows.
    wrench_ankle : dict of str to ndarray
        Per foot, noise-free (n, 6) load in the ankle frame on ``grid``
        (N, then N*m about the ankle origin).
    source : dict of str to ndarray
        Per foot, (n,) int on ``grid``: 0 swing, 1 plate stance, 2 synthesized
        stance.
    stances : dict of str to list of tuple
        Per foot, (t_on, t_off, kind) on the mocap clock; kind ``"plate"`` or
        ``"synthetic"``.
    trigger_times : ndarray
        Mocap-clock times of the trigger's rising edges, s.
    params : dict
        The generator's parameters.
    """

    time: np.ndarray
    sensors: dict[str, tuple[np.ndarray, np.ndarray]]
    trigger: np.ndarray | None
    rate_hz: float
    mounting: dict[str, Transform]
    offset_s: float
    drift_ppm: float
    grid: np.ndarray
    dropped: np.ndarray
    wrench_ankle: dict[str, np.ndarray]
    source: dict[str, np.ndarray]
    stances: dict[str, list]
    trigger_times: np.ndarray = field(default_factory=lambda: np.array([]))
    params: dict = field(default_factory=dict)

    def write_kwargs(self) -> dict:
        """Keyword arguments for :func:`slippipe.io.forcelog.write_forcelog`."""
        kw = {"time": self.time, "sensors": self.sensors, "rate_hz": self.rate_hz, "mounting": self.mounting,
              "extra": {"synthetic": {"offset_s": self.offset_s, "drift_ppm": self.drift_ppm,
                                      "n_dropped": int(self.dropped.size), **{k: v for k, v in self.params.items()
                                                                              if isinstance(v, (int, float, str))}}}}
        if self.trigger is not None:
            kw["trigger"] = self.trigger
        return kw


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _interp_rows(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column; NaN outside and next to NaN samples."""
    x = np.asarray(x, dtype=float)
    out = np.empty((t.size,) + x.shape[1:])
    flat = x.reshape(x.shape[0], -1)
    o = out.reshape(t.size, -1)
    for j in range(flat.shape[1]):
        col = flat[:, j]
        ok = np.isfinite(col)
        o[:, j] = np.interp(t, t_src, np.where(ok, col, 0.0), left=np.nan, right=np.nan)
        bad = np.interp(t, t_src, (~ok).astype(float), left=1.0, right=1.0) > 0
        o[bad, j] = np.nan
    return out


def _plate_wrench_ankle(trial: Trial, contact, t: np.ndarray, feet_pts: Mapping[str, Mapping[str, np.ndarray]],
                        pitch_offset_rad: float = 0.0) -> np.ndarray:
    """Plate load of one contact at mocap times t, in the foot's ankle frame about the ankle: (n, 6)."""
    plate = trial.forceplates[contact.plate_index]
    at = np.asarray(trial.analog.time, dtype=float)
    F = _interp_rows(at, plate.force, t)
    Mc = _interp_rows(at, plate.moment, t)
    pts = feet_pts[contact.side]
    pt = np.asarray(trial.points.time, dtype=float)
    a, h, o = (_interp_rows(pt, pts[k], t) for k in ("ankle", "heel", "toe"))
    tr = foot_frames(a, h, o, pitch_offset_rad=pitch_offset_rad)
    Ma = Mc + np.cross(np.asarray(plate.centre, dtype=float) - a, F)  # moment about the ankle, lab axes
    inv = tr.inverse()
    return np.hstack([inv.apply_vector(F), inv.apply_vector(Ma)])


def _plate_wrench_lab(trial: Trial, contact, t: np.ndarray, feet_pts: Mapping[str, Mapping[str, np.ndarray]]
                      ) -> np.ndarray:
    """Plate load of one contact at mocap times t, in lab axes about the ankle: (n, 6).

    The form used for stance templates: a ground reaction is vertical-ish in the lab whatever the
    foot's pitch, so a template replayed at another time is rotated into that time's foot frame.
    """
    plate = trial.forceplates[contact.plate_index]
    at = np.asarray(trial.analog.time, dtype=float)
    F = _interp_rows(at, plate.force, t)
    Mc = _interp_rows(at, plate.moment, t)
    a = _interp_rows(np.asarray(trial.points.time, dtype=float), feet_pts[contact.side]["ankle"], t)
    return np.hstack([F, Mc + np.cross(np.asarray(plate.centre, dtype=float) - a, F)])


def _kinematic_stances(trial: Trial, foot: str, markers) -> list[tuple[float, float]]:
    from .gait.events import detect_kinematic_events
    from .shoe.sync import _pelvis

    try:
        pelvis = _pelvis(trial, markers)
        pts = foot_points(trial, foot, markers=markers)
    except (KeyError, ValueError):
        return []
    fs, fo = detect_kinematic_events(np.asarray(trial.points.time, dtype=float), pts["heel"], pts["toe"], pelvis)
    out = []
    for s in fs:
        later = fo[fo > s]
        if later.size and (later[0] - s) < 1.2:
            out.append((float(s), float(later[0])))
    return out


def gait_stances(trial: Trial, contacts: Sequence, *, t_start: float, t_end: float, stride_cv: float = 0.02,
                 rng: np.random.Generator, markers=None) -> dict[str, list[tuple[float, float, str, int]]]:
    """Stance intervals of each foot over ``[t_start, t_end]`` (mocap clock).

    Clean plate contacts first, then kinematic stances that do not overlap
    them, then the gait continued before and after with the median stride
    time (stride-to-stride coefficient of variation ``stride_cv``).

    Parameters
    ----------
    trial : Trial
        The real trial.
    contacts : sequence of PlateContact
        Its plate contacts.
    t_start, t_end : float
        Interval to cover, s (mocap clock).
    stride_cv : float, default 0.02
        Coefficient of variation of the stride time outside the known range.
    rng : numpy.random.Generator
        Random numbers.
    markers : MarkerSet, str, mapping or None, default None
        Marker set.

    Returns
    -------
    dict of str to list of (t_on, t_off, kind, contact_index)
        ``kind`` is ``"plate"`` (``contact_index`` into ``contacts``) or
        ``"synthetic"`` (``contact_index`` -1), sorted by time.
    """
    out: dict[str, list] = {}
    strides = []
    kin = {f: _kinematic_stances(trial, f, markers) for f in SIDES}
    for f in SIDES:
        st = [(float(c.t_on), float(c.t_off), "plate", i) for i, c in enumerate(contacts) if c.clean and c.side == f]
        for a, b in kin[f]:
            if all(b < s[0] - 0.05 or a > s[1] + 0.05 for s in st):
                st.append((a, b, "synthetic", -1))
        st.sort()
        out[f] = st
        on = [s[0] for s in st]
        strides += [d for d in np.diff(on) if 0.7 < d < 1.8]
    stride = float(np.median(strides)) if strides else 1.1
    durations = [s[1] - s[0] for f in SIDES for s in out[f]]
    stance = float(np.median(durations)) if durations else 0.62 * stride
    # phase of the right foot relative to the left
    for f in SIDES:
        other = "right" if f == "left" else "left"
        st = out[f]
        if not st:
            ref = out[other]
            if not ref:
                st = [(t_start + 0.1, t_start + 0.1 + stance, "synthetic", -1)]
            else:
                st = [(ref[0][0] + 0.5 * stride, ref[0][0] + 0.5 * stride + stance, "synthetic", -1)]
        while st[0][0] > t_start - stride:
            T = stride * (1 + stride_cv * rng.standard_normal())
            d = (st[0][1] - st[0][0]) * T / stride
            st.insert(0, (st[0][0] - T, st[0][0] - T + d, "synthetic", -1))
        while st[-1][0] < t_end + stride:
            T = stride * (1 + stride_cv * rng.standard_normal())
            d = (st[-1][1] - st[-1][0]) * T / stride
            st.append((st[-1][0] + T, st[-1][0] + T + d, "synthetic", -1))
        out[f] = [s for s in st if s[1] > t_start - 0.5 and s[0] < t_end + 0.5]
    return out


def _parametric_stance(s: np.ndarray, *, weight_n: float) -> np.ndarray:
    """A generic walking stance in lab axes about the ankle (n, 6) at normalized times s in [0, 1].

    Vertical force with the usual two peaks (1.1 and 1.05 body weights at 25 % and 75 %, a 0.8 valley),
    rising in the first 6 % and falling in the last 8 % of the stance; braking then propulsive shear
    (0.18 body weights); the COP rolling from 6 cm behind to 16 cm in front of the ankle, 7 cm below it.
    """
    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    env = smooth(s / 0.06) * smooth((1 - s) / 0.08)
    fy = weight_n * env * (1.1 * np.exp(-((s - 0.25) / 0.13) ** 2) + 1.05 * np.exp(-((s - 0.75) / 0.13) ** 2)
                           + 0.45 * np.exp(-((s - 0.5) / 0.2) ** 2))
    fx = -weight_n * 0.18 * np.sin(2 * np.pi * s) * env
    fz = weight_n * 0.04 * np.sin(np.pi * s) * env
    p = np.column_stack([-0.06 + 0.22 * s, np.full_like(s, -0.07), np.zeros_like(s)])
    F = np.column_stack([fx, fy, fz])
    return np.hstack([F, np.cross(p, F)])


def _pulse_train(t: np.ndarray, edges: np.ndarray, width_s: float, high: float) -> np.ndarray:
    out = np.zeros_like(t)
    for e in edges:
        out[(t >= e) & (t < e + width_s)] = high
    return out


def _dropped(n: int, *, fraction: float, mean_burst: float, n_long: int, long_samples: tuple[int, int],
             rng: np.random.Generator) -> np.ndarray:
    drop = np.zeros(n, dtype=bool)
    if fraction > 0 and n > 20:
        n_bursts = rng.poisson(fraction * n / mean_burst)
        starts = rng.integers(5, n - 5, size=n_bursts)
        lengths = 1 + rng.geometric(1.0 / mean_burst, size=n_bursts) - 1
        for a, L in zip(starts, lengths):
            drop[a:a + max(1, int(L))] = True
    for _ in range(n_long):
        L = int(rng.integers(long_samples[0], long_samples[1] + 1))
        if n > L + 20:
            a = int(rng.integers(10, n - L - 10))
            drop[a:a + L] = True
    drop[0] = drop[-1] = False
    return np.flatnonzero(drop)


# ----------------------------------------------------------------------------------------------
# public
# ----------------------------------------------------------------------------------------------
def synthesize_forcelog(trial: Trial, *, contacts: Sequence | None = None, rate_hz: float = 1000.0,
                        offset_s: float = 0.8, drift_ppm: float = 120.0, pre_s: float = 0.4, post_s: float = 0.4,
                        mounting: Mapping[str, Transform] | None = None, feet: Sequence[str] = SIDES,
                        noise_force_n: float = 1.0, noise_moment_nm: float = 0.02, gain_error: float = 0.0,
                        drop_fraction: float = 0.003, mean_burst: float = 2.0, n_long_gaps: int = 1,
                        long_gap_samples: tuple[int, int] = (20, 60), trigger_times: Sequence[float] | None = None,
                        trigger_width_s: float = 0.05, trigger_high_v: float = 5.0, stride_cv: float = 0.02,
                        t_log_start: float | None = None, markers=None,
                        seed: int | np.random.Generator = 0) -> SyntheticLog:
    """Build an in-shoe force log from a real trial with force plates.

    Parameters
    ----------
    trial : Trial
        Real trial (markers of both feet; plates for plate-based stances).
    contacts : sequence of PlateContact, optional
        Default :func:`slippipe.gait.events.assign_plate_contacts`.
    rate_hz : float, default 1000.0
        Logger rate, Hz.
    offset_s : float, default 0.8
        Clock offset, s (``t_mocap = (1 + drift) t_log + offset_s``).
    drift_ppm : float, default 120.0
        Clock drift, ppm.
    pre_s, post_s : float, default 0.4
        The log starts ``pre_s`` before the trial's first frame and ends
        ``post_s`` after its last (mocap clock), s.
    mounting : mapping of str to Transform, optional
        Per foot, sensor -> ankle; default :func:`default_mounting`.
    feet : sequence of str, default ("left", "right")
        Instrumented feet (one sensor each, named after the foot).
    noise_force_n : float, default 1.0
        White noise standard deviation per force component, N.
    noise_moment_nm : float, default 0.02
        White noise standard deviation per moment component, N*m.
    gain_error : float, default 0.0
        Relative calibration error of each sensor (the sensor reads
        ``(1 + gain_error) x`` the load).
    drop_fraction : float, default 0.003
        Expected fraction of packets lost in short bursts.
    mean_burst : float, default 2.0
        Mean length of a burst of lost packets, samples.
    n_long_gaps : int, default 1
        Number of long dropouts.
    long_gap_samples : (int, int), default (20, 60)
        Range of the long dropouts' lengths, samples.
    trigger_times : sequence of float, optional
        Mocap-clock times of trigger pulses' rising edges (s); a ``trigger``
        column is written when given.
    trigger_width_s : float, default 0.05
        Pulse width, s.
    trigger_high_v : float, default 5.0
        Pulse level, V.
    stride_cv : float, default 0.02
        Stride-time variability of the synthesized gait outside the trial.
    t_log_start : float, optional
        Logger time of the first sample (s); default such that the logger
        clock reads ``(t_mocap - offset_s) / (1 + drift)``.
    markers : MarkerSet, str, mapping or None, default None
        Marker set for the foot markers.
    seed : int or numpy.random.Generator, default 0
        Random numbers.

    Returns
    -------
    SyntheticLog

    Raises
    ------
    MarkerSetError
        If the foot markers (ankle, heel, toe) are not in the trial.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if contacts is None:
        from .gait.events import assign_plate_contacts

        contacts = assign_plate_contacts(trial, markers=markers) if trial.forceplates else []
    scale = 1.0 + drift_ppm * 1e-6
    tm = np.asarray(trial.points.time, dtype=float)
    m0, m1 = float(tm[0]) - pre_s, float(tm[-1]) + post_s
    if t_log_start is None:
        t_log_start = (m0 - offset_s) / scale
    n = int(math.floor(((m1 - offset_s) / scale - t_log_start) * rate_hz)) + 1
    grid = t_log_start + np.arange(n) / rate_hz
    t_mk = scale * grid + offset_s
    feet_pts = {f: foot_points(trial, f, markers=markers) for f in SIDES}
    stances = gait_stances(trial, contacts, t_start=m0, t_end=m1, stride_cv=stride_cv, rng=rng, markers=markers)
    weight = 9.81 * (trial.subject.mass_kg if np.isfinite(trial.subject.mass_kg) else 70.0)

    # stance templates in lab axes about the ankle, per foot, on a normalized time; replayed stances
    # are rotated into the foot frame of their own time (a template kept in the ankle frame would tilt
    # the reaction with the foot's pitch: shear/normal ratios of 0.6 at heel strike)
    s_norm = np.linspace(0.0, 1.0, 501)
    templates: dict[str, np.ndarray] = {}
    for f in SIDES:
        for on, off, kind, ci in stances[f]:
            if kind == "plate":
                w = _plate_wrench_lab(trial, contacts[ci], on + s_norm * (off - on), feet_pts)
                if np.all(np.isfinite(w)):
                    templates[f] = w
                    break
    for f in SIDES:
        if f not in templates:
            other = "right" if f == "left" else "left"
            if other in templates:
                templates[f] = templates[other] * np.concatenate([_MIRROR_F, _MIRROR_M])
            else:
                templates[f] = _parametric_stance(s_norm, weight_n=weight)

    wrench: dict[str, np.ndarray] = {}
    source: dict[str, np.ndarray] = {}
    for f in feet:
        w = np.zeros((n, 6))
        src = np.zeros(n, dtype=np.int8)
        for on, off, kind, ci in stances[f]:
            if kind == "plate":
                sel = (t_mk >= on - _EDGE_S) & (t_mk < off + _EDGE_S)
                vals = _plate_wrench_ankle(trial, contacts[ci], t_mk[sel], feet_pts)
                good = np.all(np.isfinite(vals), axis=1)
                idx = np.flatnonzero(sel)
                w[idx[good]] = vals[good]
                src[idx[good]] = 1
                if good.all():
                    continue
                bad_idx = idx[~good]
            else:
                bad_idx = np.flatnonzero((t_mk >= on) & (t_mk < off))
            if bad_idx.size:
                amp = 1.0 + 0.03 * rng.standard_normal()
                s = (t_mk[bad_idx] - on) / (off - on)
                w_lab = amp * _interp_rows(s_norm, templates[f], np.clip(s, 0.0, 1.0))
                pt = np.asarray(trial.points.time, dtype=float)
                a, h, o = (_interp_rows(pt, feet_pts[f][k], t_mk[bad_idx]) for k in ("ankle", "heel", "toe"))
                inv = foot_frames(a, h, o).inverse()
                w_ank = np.hstack([inv.apply_vector(w_lab[:, :3]), inv.apply_vector(w_lab[:, 3:])])
                ok = np.all(np.isfinite(w_ank), axis=1)
                # where the foot markers are missing, the flat-foot (lab-aligned) template is used as is
                w[bad_idx] = np.where(ok[:, None], w_ank, w_lab)
                src[bad_idx] = 2
        wrench[f] = w
        source[f] = src

    mount = {f: (mounting or {}).get(f, default_mounting(f)) for f in feet}
    sensors_full = {}
    for f in feet:
        tr = mount[f]
        Fa, Ma = wrench[f][:, :3], wrench[f][:, 3:]
        inv = tr.inverse()
        Fs = inv.apply_vector(Fa)
        Ms = inv.apply_vector(Ma - np.cross(np.asarray(tr.translation, dtype=float), Fa))
        Fs = (1 + gain_error) * Fs + noise_force_n * rng.standard_normal(Fs.shape)
        Ms = (1 + gain_error) * Ms + noise_moment_nm * rng.standard_normal(Ms.shape)
        sensors_full[f] = (Fs, Ms)
    trig_edges = np.asarray(trigger_times if trigger_times is not None else [], dtype=float)
    trig_full = _pulse_train(t_mk, trig_edges, trigger_width_s, trigger_high_v) if trigger_times is not None else None
    if trig_full is not None:
        trig_full = trig_full + 0.01 * rng.standard_normal(n)
    dropped = _dropped(n, fraction=drop_fraction, mean_burst=mean_burst, n_long=n_long_gaps,
                       long_samples=long_gap_samples, rng=rng)
    keep = np.ones(n, dtype=bool)
    keep[dropped] = False
    params = {"rate_hz": rate_hz, "pre_s": pre_s, "post_s": post_s, "noise_force_n": noise_force_n,
              "noise_moment_nm": noise_moment_nm, "gain_error": gain_error, "drop_fraction": drop_fraction,
              "mean_burst": mean_burst, "n_long_gaps": n_long_gaps, "stride_cv": stride_cv,
              "source_trial": trial.trial_id}
    return SyntheticLog(
        time=grid[keep], sensors={f: (v[0][keep], v[1][keep]) for f, v in sensors_full.items()},
        trigger=None if trig_full is None else trig_full[keep], rate_hz=float(rate_hz), mounting=mount,
        offset_s=float(offset_s), drift_ppm=float(drift_ppm), grid=grid, dropped=dropped, wrench_ankle=wrench,
        source=source, stances={f: [(a, b, k) for a, b, k, _ in stances[f]] for f in SIDES},
        trigger_times=trig_edges, params=params)


def add_trigger_channel(trial: Trial, edges_s: Sequence[float], *, label: str = "Sync", width_s: float = 0.05,
                        high_v: float = 5.0, noise_v: float = 0.01, seed: int = 0) -> Trial:
    """A copy of a trial with one more analog channel carrying trigger pulses.

    Parameters
    ----------
    trial : Trial
        Trial with an analog stream.
    edges_s : sequence of float
        Rising-edge times, s (mocap clock).
    label : str, default "Sync"
        Channel label.
    width_s : float, default 0.05
        Pulse width, s.
    high_v : float, default 5.0
        Pulse level, V.
    noise_v : float, default 0.01
        White noise, V.
    seed : int, default 0
        Random numbers.

    Returns
    -------
    Trial

    Raises
    ------
    SyncError
        If the trial has no analog stream.
    """
    if trial.analog is None:
        raise SyncError(f"trial {trial.trial_id!r} has no analog stream to add a trigger channel to")
    rng = np.random.default_rng(seed)
    at = np.asarray(trial.analog.time, dtype=float)
    v = _pulse_train(at, np.asarray(edges_s, dtype=float), width_s, high_v) + noise_v * rng.standard_normal(at.size)
    data = trial.analog.channels["data"]
    labels = list(trial.analog.attrs.get("labels", data.attrs.get("labels", ())))
    new = np.column_stack([data.data, v])
    units = list(trial.analog.attrs.get("units", data.attrs.get("units", ())))
    ch = Channel(new, data.unit, data.frame, data.components, {**dict(data.attrs), "labels": labels + [label],
                                                               "units": units + ["V"] if units else units})
    attrs = {**dict(trial.analog.attrs), "labels": labels + [label]}
    if units:
        attrs["units"] = units + ["V"]
    analog = Stream(at, {**dict(trial.analog.channels), "data": ch}, trial.analog.rate_hz, attrs)
    return Trial(trial.trial_id, trial.points, analog, trial.forceplates, trial.events, trial.subject,
                 trial.lab_rotation, dict(trial.provenance))


def repeat_gait(trial: Trial, *, contacts: Sequence | None = None, duration_s: float = 60.0,
                stride_cv: float = 0.02, belt_speed_m_s: float | None = None, markers=None,
                seed: int | np.random.Generator = 0):
    """A long treadmill-like trial made of a real trial's plate stances.

    Each foot has its own plate (``fp_left``, ``fp_right``, as on a
    split-belt instrumented treadmill); every stance of that foot is the
    real clean plate stance of that foot, time-warped to a stride time drawn
    with coefficient of variation ``stride_cv``, its markers and centre of
    pressure moved back with the belt. The plate moments are the real ones
    transported exactly (``M_new = M + (c + delta - c_new) x F``). Swing
    markers are a smooth made-up path (the shoe is unloaded then).

    Parameters
    ----------
    trial : Trial
        Real trial with a clean plate contact of at least one foot; a foot
        without one repeats the other foot's stance mirrored left/right
        (about a plane 9 cm to its side: a 0.18 m step width).
    contacts : sequence of PlateContact, optional
        Default :func:`slippipe.gait.events.assign_plate_contacts`.
    duration_s : float, default 60.0
        Length of the new trial, s.
    stride_cv : float, default 0.02
        Stride-time coefficient of variation.
    belt_speed_m_s : float, optional
        Belt speed, m/s; default the pelvis's mean forward speed in the real
        trial (1.2 m/s when unknown or implausible).
    markers : MarkerSet, str, mapping or None, default None
        Marker set.
    seed : int or numpy.random.Generator, default 0
        Random numbers.

    Returns
    -------
    trial : Trial
        Points (ankle, heel, toe and pelvis markers, Plug-in Gait labels) at
        the real point rate, two plates on an analog stream at the real
        analog rate.
    contacts : list of PlateContact
        The plate contacts by construction (all clean).

    Raises
    ------
    SyncError
        If the trial has no clean plate contact.
    """
    from .gait.events import PlateContact, assign_plate_contacts

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if contacts is None:
        contacts = assign_plate_contacts(trial, markers=markers)
    pick = {}
    for c in contacts:
        if c.clean and c.side in SIDES and c.side not in pick:
            pick[c.side] = c
    if not pick:
        raise SyncError(f"repeat_gait: trial {trial.trial_id!r} has no clean plate contact")
    pt = np.asarray(trial.points.time, dtype=float)
    at = np.asarray(trial.analog.time, dtype=float)
    rate_p, rate_a = float(trial.points.rate_hz), float(trial.analog.rate_hz)
    feet_pts = {f: foot_points(trial, f, markers=markers) for f in SIDES}
    # per foot: the real contact it repeats and the z of the mirror plane (None: no mirroring)
    source: dict[str, tuple] = {}
    for f in SIDES:
        if f in pick:
            source[f] = (pick[f], None)
        else:
            other = "right" if f == "left" else "left"
            c = pick[other]
            z_src = float(np.nanmedian(feet_pts[other]["heel"][(pt >= c.t_on) & (pt < c.t_off), 2]))
            source[f] = (c, z_src + (0.09 if other == "left" else -0.09))  # step width 0.18 m
    if len(pick) == 2:
        step = abs(pick["right"].t_on - pick["left"].t_on)
        stride = 2.0 * step if 0.35 < step < 0.9 else 1.1
        first = "left" if pick["left"].t_on <= pick["right"].t_on else "right"
    else:
        c = next(iter(pick.values()))
        stride = float(c.t_off - c.t_on) / 0.62  # walking: stance is about 62 % of the stride
        first = next(iter(pick))
    phase = {f: (0.0 if f == first else 0.5) for f in SIDES}
    if belt_speed_m_s is None:
        v = float("nan")
        try:
            from .shoe.sync import _pelvis

            px = _pelvis(trial, markers)[:, 0]
            ok = np.isfinite(px)
            if ok.sum() > 10:
                v = abs(np.polyfit(pt[ok], px[ok], 1)[0])
        except (KeyError, ValueError):
            pass
        belt_speed_m_s = v if 0.3 < v < 2.5 else 1.2
    fwd = np.array([1.0, 0.0, 0.0])  # the standard lab frame's walking direction
    n_p = int(round(duration_s * rate_p))
    n_a = int(round(duration_s * rate_a))
    tp = np.arange(n_p) / rate_p
    ta = np.arange(n_a) / rate_a
    labels = []
    xyz_cols = []
    plates = []
    new_contacts = []
    for ip, f in enumerate(SIDES):
        c, z_mirror = source[f]
        plate = trial.forceplates[c.plate_index]
        D = float(c.t_off - c.t_on)
        pf, pm, pcop, pfree = (np.asarray(a, dtype=float) for a in (plate.force, plate.moment, plate.cop,
                                                                      plate.free_moment))
        pcentre = np.asarray(plate.centre, dtype=float).copy()
        src_pts = dict(feet_pts[c.side])
        if z_mirror is not None:  # reflect z -> 2 z_m - z: forces as polar, moments as axial vectors
            pf, pm, pfree = pf * _MIRROR_F, pm * _MIRROR_M, -pfree
            pcop = pcop * _MIRROR_F + np.array([0.0, 0.0, 2 * z_mirror])
            pcentre = pcentre * _MIRROR_F + np.array([0.0, 0.0, 2 * z_mirror])
            src_pts = {k: v * _MIRROR_F + np.array([0.0, 0.0, 2 * z_mirror]) for k, v in src_pts.items()}
        centre_new = np.array([0.0, float(pcentre[1]), float(np.nanmedian(src_pts["heel"][:, 2]))])
        # stance starts
        starts = []
        t = 0.3 + phase[f] * stride
        while t + D + _EDGE_S < duration_s - 0.3:
            T = stride * (1.0 + stride_cv * rng.standard_normal())
            starts.append((t, T))
            t += T
        F = np.zeros((n_a, 3))
        M = np.zeros((n_a, 3))
        cop = np.full((n_a, 3), np.nan)
        free = np.zeros(n_a)
        pts = {k: np.full((n_p, 3), np.nan) for k in ("ankle", "heel", "toe")}
        x_land = float(np.nanmedian(src_pts["heel"][(pt >= c.t_on) & (pt < c.t_off), 0]))
        prev_end = None
        for k, (t0, T) in enumerate(starts):
            Dk = D * T / stride
            # analog samples of this stance (with edges)
            sel = (ta >= t0 - _EDGE_S) & (ta < t0 + Dk + _EDGE_S)
            t_real = c.t_on + (ta[sel] - t0) * D / Dk
            delta = np.outer(-belt_speed_m_s * (ta[sel] - t0), fwd)  # belt moves the stance foot back
            shift = np.array([-x_land, 0.0, 0.0])                      # land at x = 0 each stride
            Fr = _interp_rows(at, pf, t_real)
            Mr = _interp_rows(at, pm, t_real)
            d_all = delta + shift
            F[sel] = np.nan_to_num(Fr)
            M[sel] = np.nan_to_num(Mr + np.cross(pcentre + d_all - centre_new, Fr))
            cop[sel] = _interp_rows(at, pcop, t_real) + d_all
            free[sel] = np.nan_to_num(_interp_rows(at, pfree[:, None], t_real)[:, 0])
            selp = (tp >= t0 - _EDGE_S) & (tp < t0 + Dk + _EDGE_S)
            tpr = c.t_on + (tp[selp] - t0) * D / Dk
            dp = np.outer(-belt_speed_m_s * (tp[selp] - t0), fwd) + shift
            for key in pts:
                pts[key][selp] = _interp_rows(pt, src_pts[key], tpr) + dp
            i_on = int(np.searchsorted(ta, t0))
            i_off = int(np.searchsorted(ta, t0 + Dk))
            new_contacts.append(PlateContact(f, f"fp_{f}", i_on, i_off, float(ta[i_on]), float(ta[min(i_off, n_a - 1)]),
                                             True, ip, ""))
            # swing from the previous stance end to this stance start
            if prev_end is not None:
                a_idx = prev_end
                b_idx = int(np.flatnonzero(selp)[0])
                if b_idx - a_idx > 1:
                    s = np.linspace(0.0, 1.0, b_idx - a_idx + 1)[1:-1]
                    smooth = s * s * (3 - 2 * s)
                    for key in pts:
                        p0, p1 = pts[key][a_idx], pts[key][b_idx]
                        path = p0[None] + smooth[:, None] * (p1 - p0)[None]
                        path[:, 1] += 0.06 * np.sin(np.pi * s)
                        pts[key][a_idx + 1:b_idx] = path
            prev_end = int(np.flatnonzero(selp)[-1])
        for key, lab in (("ankle", "ANK"), ("heel", "HEE"), ("toe", "TOE")):
            labels.append(("L" if f == "left" else "R") + lab)
            xyz_cols.append(pts[key])
        half = 0.25
        corners = np.array([[1.0, 0, centre_new[2] - half], [1.0, 0, centre_new[2] + half],
                            [-1.0, 0, centre_new[2] + half], [-1.0, 0, centre_new[2] - half]])
        corners[:, 1] = centre_new[1]
        plates.append(ForcePlate(f"fp_{f}", 2, F, M, cop, free, corners, centre_new, float(plate.fz_min_n)))
    # pelvis: steady on the treadmill, 1 m up, with a small oscillation
    z_mid = float(np.mean([p.centre[2] for p in plates]))
    for lab, z in (("LASI", z_mid - 0.12), ("RASI", z_mid + 0.12), ("LPSI", z_mid - 0.05), ("RPSI", z_mid + 0.05)):
        x = (0.1 if "ASI" in lab else -0.05) + 0.3 + 0.01 * np.sin(2 * np.pi * tp / stride)
        labels.append(lab)
        xyz_cols.append(np.column_stack([x, np.full(n_p, 1.0), np.full(n_p, z)]))
    xyz = np.stack(xyz_cols, axis=1)
    points = Stream(tp, {"xyz": Channel(xyz, "m", "lab", ("x", "y", "z"), {"labels": labels})}, rate_p,
                    {"labels": labels, "first_frame": 1, "clock": "mocap"})
    adata = np.hstack([np.hstack([p.force, p.moment]) for p in plates])
    alabels = [f"{q}{i + 1}" for i in range(2) for q in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]
    analog = Stream(ta, {"data": Channel(adata, "1", None, (), {"labels": alabels})}, rate_a,
                    {"labels": alabels, "units": ["N"] * 3 + ["N*m"] * 3 + ["N"] * 3 + ["N*m"] * 3})
    events = tuple(Event(c.t_on, "foot_strike", c.side, "synthetic") for c in new_contacts)
    new = Trial(f"{trial.trial_id}_repeat{duration_s:g}s", points, analog, tuple(plates), events,
                trial.subject if isinstance(trial.subject, Subject) else Subject(), np.eye(3),
                {"synthetic": f"repeat_gait of {trial.trial_id}", "stride_s": stride, "belt_speed_m_s": belt_speed_m_s})
    new_contacts.sort(key=lambda c: c.t_on)
    return new, new_contacts
