"""Slips: the model's forward heel slips, every slide of a foot in both directions, and ``x_s``.

* :func:`detect_slips`: the forward heel slides of at least 3 cm from the strike that the model's
  S3/S4 phases are made of (the paper's slips). The slip distance is reported both as heel-marker
  displacement and as the change of ``x_s = x_o + R (phi - phi0)`` (docs/model.md §5), which
  stays constant for a foot rolling without slipping.
* :func:`detect_slides`: every slide of a foot in contact, forwards or backwards, in every phase
  of its stance (strike, stance, double stance, push-off), on the contact coordinate ``x_s``;
  the fragments of a stick-slip slide are joined into one slide (and kept); each slide gets its
  class (no slip, microslip, slide, slip; docs/slips.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError

__all__ = ["SlipResult", "Slide", "SlideFragment", "SLIP_CLASSES", "DEFAULT_CLASS_THRESHOLDS_M", "slip_class",
           "detect_slips", "detect_slides", "slip_coordinate"]

#: Slip classes by distance (docs/slips.md): below the first threshold, between the first and second, ...
SLIP_CLASSES = ("no slip", "microslip", "slide", "slip")
#: Class boundaries in m: 1 cm, 3 cm, 10 cm (Liu et al. 2013 PLOS ONE 8:e68989 after Leamon & Li 1990 and
#: Lockhart et al. 2003).
DEFAULT_CLASS_THRESHOLDS_M = (0.01, 0.03, 0.10)
#: Phases of a foot's stance in which a slide can start (docs/slips.md).
SLIDE_PHASES = ("strike", "stance", "double stance", "push-off")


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
    h = _HeelSignals.of(time, heel, direction)
    strikes = np.sort(np.asarray(strikes, dtype=float))
    offs = np.sort(np.asarray(offs, dtype=float))
    out: list[SlipResult] = []
    for j, ts in enumerate(strikes):
        later_offs = offs[offs > ts]
        te = later_offs[0] if later_offs.size else np.inf
        if j + 1 < strikes.size:
            te = min(te, strikes[j + 1])
        window = _heel_window(h, ts, te, heel_lift_m, gap_trim_frames)
        if window is None:
            continue
        k0, a, b, gap_end = window
        found = _heel_slides(h, a, b, gap_end, stop_velocity_m_s, slip_velocity_m_s, min_distance_m)
        for on, end in found:
            m = _slip_result(h, side, float(ts), k0, on, end, direction, x_s, min_distance_m)
            if m is not None:
                out.append(m)
    return out


@dataclass(frozen=True)
class _HeelSignals:
    """The heel's forward position ``x`` and height ``y`` (m) and their velocities (m/s) for :func:`detect_slips`."""

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    v: np.ndarray    # central differences of x
    vf: np.ndarray   # forward difference: velocity after frame k (NaN at the last frame)
    vyf: np.ndarray  # the same of y

    @classmethod
    def of(cls, time: np.ndarray, heel: np.ndarray, direction: float) -> _HeelSignals:
        x = direction * heel[:, 0]
        y = heel[:, 1]
        dt = np.diff(time)
        return cls(time, x, y, np.gradient(x, time), np.append(np.diff(x) / dt, np.nan),
                   np.append(np.diff(y) / dt, np.nan))


def _heel_window(h: _HeelSignals, ts: float, te: float, heel_lift_m: float,
                 gap_trim_frames: int) -> tuple[int, int, int, bool] | None:
    """The heel's grounded run ``[a, b)`` in the stance from ``ts`` to ``te`` (s): ``(k0, a, b, gap_end)`` with
    ``k0`` the strike's frame and ``gap_end`` whether the run ends in a marker gap or the recording's end; None
    when the stance has no usable heel data."""
    time, x, y = h.time, h.x, h.y
    n = time.size
    k0 = int(np.searchsorted(time, ts))
    k1 = int(np.searchsorted(time, te)) if np.isfinite(te) else n
    if k1 - k0 < 3:
        return None
    yw = y[k0:k1]
    if not np.any(np.isfinite(yw)):
        return None
    with np.errstate(invalid="ignore"):
        ground = yw <= np.nanmin(yw) + heel_lift_m
        landed = ground & (h.vyf[k0:k1] >= 0.0)
    # touchdown of the heel: the first grounded frame where it no longer descends
    first = int(np.argmax(landed)) if landed.any() else int(np.argmax(ground))
    run_end = first + int(np.argmax(~ground[first:])) if not ground[first:].all() else ground.size
    a, b = k0 + first, k0 + run_end  # grounded run [a, b)
    # a run cut short by a marker gap (or the end of the data) is not trusted up to its end: the last
    # reconstructed frames before a dropout are often off, and the filter rings there
    gap_end = b >= n or not np.isfinite(y[b]) or not np.isfinite(x[b])
    if gap_end:
        b = max(a, b - gap_trim_frames)
    seg_v = h.v[a:b]
    if b - a < 2 or not np.any(np.isfinite(seg_v)):
        return None
    return k0, a, b, gap_end


def _heel_slides(h: _HeelSignals, a: int, b: int, gap_end: bool, stop_velocity_m_s: float,
                 slip_velocity_m_s: float, min_distance_m: float) -> list[tuple[int, int]]:
    """Candidate (onset, end) frames of forward heel slides in the grounded run ``[a, b)`` (:func:`detect_slips`)."""
    x, v, vf = h.x, h.v, h.vf
    found: list[tuple[int, int]] = []
    with np.errstate(invalid="ignore"):
        stopped = np.flatnonzero(v[a:b] <= stop_velocity_m_s)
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
    return found


def _slip_result(h: _HeelSignals, side: str, ts: float, k0: int, on: int, end: int, direction: float,
                 x_s: np.ndarray | None, min_distance_m: float) -> SlipResult | None:
    """The slip from frame ``on`` to ``end``, or None when the heel or the contact point slid less than
    ``min_distance_m``."""
    x, v, time = h.x, h.v, h.time
    dist = float(x[end] - x[on])
    if not (dist >= min_distance_m):
        return None
    dxs = float(direction * (x_s[end] - x_s[k0])) if x_s is not None else float("nan")
    if x_s is not None and np.isfinite(dxs) and not dxs >= min_distance_m:
        return None  # the heel moved, but the contact point did not: the foot rolled, it did not slide
    vs = v[on:end + 1]
    peak = float(np.max(vs[np.isfinite(vs)])) if np.any(np.isfinite(vs)) else float("nan")
    return SlipResult(side, ts, int(on), int(end), float(time[on]), float(time[end]), dist, dxs, peak)




# ----------------------------------------------------------------------------------------------
# Slides in both directions, in every phase
# ----------------------------------------------------------------------------------------------
def slip_class(distance_m: float, thresholds_m: Sequence[float] = DEFAULT_CLASS_THRESHOLDS_M) -> str:
    """Class of a slide by its distance (docs/slips.md).

    Parameters
    ----------
    distance_m : float
        Slide distance, m (its sign is ignored).
    thresholds_m : sequence of 3 float, default (0.01, 0.03, 0.10)
        Boundaries, m: ``|d| < t0`` no slip, ``t0 <= |d| < t1`` microslip,
        ``t1 <= |d| < t2`` slide, ``|d| >= t2`` slip.

    Returns
    -------
    str
        One of :data:`SLIP_CLASSES`; ``""`` for a NaN distance.

    Raises
    ------
    SlippipeError
        If the thresholds are not three increasing positive distances.
    """
    t = check_class_thresholds(thresholds_m)
    d = abs(float(distance_m))
    if not np.isfinite(d):
        return ""
    return SLIP_CLASSES[int(np.searchsorted(np.asarray(t, dtype=float), d, side="right"))]


def check_class_thresholds(thresholds_m: Sequence[float]) -> tuple[float, float, float]:
    """The three class boundaries as floats, refused unless 0 < t0 < t1 < t2 (m)."""
    from ..errors import SlippipeError

    try:
        t = tuple(float(x) for x in thresholds_m)
    except (TypeError, ValueError):
        t = ()
    if len(t) != 3 or not (0.0 < t[0] < t[1] < t[2]) or not all(np.isfinite(t)):
        raise SlippipeError(f"slip class thresholds must be three increasing distances in m (no slip < t0 <= "
                            f"microslip < t1 <= slide < t2 <= slip), got {thresholds_m!r}. Example: 0.01,0.03,0.10")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class SlideFragment:
    """One fragment of a stick-slip slide: the contact point moving without a stop.

    Parameters
    ----------
    i_onset, i_end : int
        Frames of its onset (last frame at rest) and end (first frame at rest again, or the last
        frame of the contact).
    onset_s, end_s : float
        Their times, s.
    distance_m : float
        Signed displacement of the contact coordinate along the walking direction, m.
    """

    i_onset: int
    i_end: int
    onset_s: float
    end_s: float
    distance_m: float


@dataclass(frozen=True)
class Slide:
    """One slide of one foot (any direction, any phase), with its fragments.

    Parameters
    ----------
    side : str
        ``"left"`` or ``"right"``.
    strike_time : float
        Strike of the stance it happened in, s.
    i_onset, i_end, onset_s, end_s
        Slip start (SS) and end: frames and times (s).
    direction : str
        ``"forward"`` or ``"backward"`` (along the walking direction; relative to the belt on a
        treadmill).
    phase : str
        One of ``strike`` (from the strike to the other foot's off), ``stance`` (single
        support), ``double stance`` (the trailing foot, after the other foot's strike, heel
        down), ``push-off`` (the heel lifted: a toe slide).
    contact : str
        ``"heel"`` (heel marker down at onset) or ``"toe"``.
    distance_m : float
        Signed distance the contact point slid from onset to end, m (the integral of the
        contact velocity; with ``signal="x_s"`` the change of x_s).
    distance_xs_m : float
        The change of ``x_s`` over the slide, m (the model-consistent distance: equal to
        ``distance_m`` for a rigid foot rolling on the model's circle).
    distance_heel_m, distance_toe_m : float
        Signed heel- and toe-marker displacements over the slide, m.
    duration_s : float
        ``end_s - onset_s``, s.
    i_peak, peak_velocity_s, peak_velocity_m_s
        Peak sliding speed (PSS): frame, time (s) and signed contact velocity (m/s).
    heel_speed_at_onset_m_s, heel_speed_at_peak_m_s : float
        Forward heel-marker velocity at SS and PSS, m/s (signed).
    foot_angle_deg_at_onset, foot_angle_deg_at_peak : float
        Foot (shoe sole) angle to the floor at SS and PSS, deg (toes up positive).
    slip_class : str
        One of :data:`SLIP_CLASSES`.
    fragments : tuple of SlideFragment
        The stick-slip fragments joined into this slide (one for a slide without a stop).
    """

    side: str
    strike_time: float
    i_onset: int
    i_end: int
    onset_s: float
    end_s: float
    direction: str
    phase: str
    contact: str
    distance_m: float
    distance_xs_m: float
    distance_heel_m: float
    distance_toe_m: float
    duration_s: float
    i_peak: int
    peak_velocity_s: float
    peak_velocity_m_s: float
    heel_speed_at_onset_m_s: float
    heel_speed_at_peak_m_s: float
    foot_angle_deg_at_onset: float
    foot_angle_deg_at_peak: float
    slip_class: str
    fragments: tuple[SlideFragment, ...]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the True runs of a boolean array."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2], d[1::2]))


def detect_slides(
    time: np.ndarray,
    x_s: np.ndarray,
    heel: np.ndarray,
    toe: np.ndarray,
    phi: np.ndarray,
    strikes: Sequence[float],
    offs: Sequence[float],
    *,
    other_strikes: Sequence[float] = (),
    other_offs: Sequence[float] = (),
    side: str = "",
    direction: float = 1.0,
    heel_lift_m: float = 0.02,
    stop_velocity_m_s: float = 0.05,
    slide_velocity_m_s: float = 0.1,
    join_gap_s: float = 0.1,
    report_min_m: float = 0.005,
    toe_check: bool = True,
    onset_backup_frames: int = 3,
    rest_velocity_m_s: float = 0.02,
    onset_markers: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    reversal_rest_m: float = 0.001,
    signal: str = "contact",
    floor_y: float = 0.0,
    toe_bend_rad: float | None = 0.5,
    edge_frames: int = 2,
    class_thresholds_m: Sequence[float] = DEFAULT_CLASS_THRESHOLDS_M,
) -> list[Slide]:
    """Every slide of one foot in both directions and in every phase of its stances.

    The contact point's velocity along the walking direction is that of the slip coordinate
    ``x_s`` (docs/model.md §5), which a foot rolling on its circle without slipping keeps
    constant: ``v = d(direction * x_s)/dt`` (central differences). Within a contact (the
    frames where ``x_s`` is defined, strike to foot off):

    * a *fragment* is a run of frames with ``|v| > stop_velocity_m_s`` of one sign whose peak
      ``|v|`` reaches ``slide_velocity_m_s``; it starts at the last frame at rest before the run
      and ends at the first frame at rest after it (or the contact's last frame);
    * fragments of one sign separated by a stop of at most ``join_gap_s`` are one slide
      (stick-slip): the slide runs from the first fragment's onset to the last one's end and
      keeps its fragments;
    * a slide is reported when ``|x_s(end) - x_s(onset)| >= report_min_m``, with its class
      (:func:`slip_class`).

    With ``toe_check`` a slide starting with the heel lifted (``push-off``) counts only when the
    toe marker moved the same way: a toe slide carries the toes, a pivot over them does not.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    x_s : ndarray, shape (n,)
        Slip coordinate of this foot (m, sagittal x; relative to the belt on a treadmill), NaN
        outside its contacts.
    heel, toe : ndarray, shape (n, 2) or (n, 3)
        Heel and toe markers (x forward, y up), m, sagittal frame (belt-relative x).
    phi : ndarray, shape (n,)
        Foot angle, rad (counter-clockwise positive, toes up).
    strikes, offs : sequence of float
        This foot's strikes and offs, s.
    other_strikes, other_offs : sequence of float, default ()
        The other foot's, s (for the phase).
    side : str, default ""
        Stored in the results.
    direction : float, default 1.0
        +1 when walking towards +x, -1 towards -x.
    heel_lift_m : float, default 0.02
        Heel height above its stance minimum that counts as lifted (toe contact), m.
    stop_velocity_m_s : float, default 0.05
        Contact speed at or below which the foot is at rest, m/s.
    slide_velocity_m_s : float, default 0.1
        Peak contact speed a fragment must reach, m/s.
    join_gap_s : float, default 0.1
        Longest stop between two fragments of one slide, s.
    report_min_m : float, default 0.005
        Smallest slide reported, m.
    toe_check : bool, default True
        Require a push-off slide to move the toe marker the same way.
    signal : {"contact", "x_s"}, default "contact"
        The contact velocity: ``"contact"`` from a foot marker by rigid-body kinematics,
        ``v_C = dx_M/dt + dphi/dt (y_M - floor_y)`` (the heel marker while the heel is down,
        else the toe marker), which holds for any sole shape (heel rocker, foot flat, a pivot
        over the metatarsal heads below the toe marker) and equals ``d(x_s)/dt`` for a foot
        rolling on the model's circle; ``"x_s"``: ``d(x_s)/dt``, exact only when the foot is
        that circle.
    floor_y : float, default 0.0
        Floor height in the frame of ``heel`` and ``toe``, m.
    toe_bend_rad : float or None, default 0.5
        Frames where the foot is plantarflexed more than this from its flat angle (the median
        foot angle with the heel down) are not analysed: the forefoot rocker (docs/slips.md).
        None: no limit.
    edge_frames : int, default 2
        A slide starting within this many frames of the recording's first frame, or ending
        within them of its last, is not reported (its onset or end is outside the data, and
        the marker filter rings there).
    onset_backup_frames : int, default 3
        The onset is backed up from the frame before the first moving frame along the decreasing
        speed while it is above ``rest_velocity_m_s``, by at most this many frames; a fragment
        that starts this close to the contact's first frame and moves the same way since then
        starts at the contact's first frame (a slide from touchdown).
    rest_velocity_m_s : float, default 0.02
        Contact speed at or below which a frame before a fragment is at rest (the onset), m/s.
    onset_markers : (heel, toe, phi) or None, default None
        The same markers and foot angle filtered less (:func:`slippipe.gait.slide_markers.onset_markers`).
        A fragment that reverses a motion the other way starts, on the filtered speed, at its
        zero crossing, inside the stop; with these its onset is the last frame (at most 4
        after it) at which their contact coordinate is within ``reversal_rest_m`` of its
        turning point. None: the zero crossing.
    reversal_rest_m : float, default 0.001
        See ``onset_markers``, m (3 noise sigmas of the less filtered contact coordinate).
    class_thresholds_m : sequence of 3 float, default (0.01, 0.03, 0.10)
        See :func:`slip_class`.

    Returns
    -------
    list of Slide
        In time order.
    """
    d = _SlideSetup.of(time, x_s, heel, toe, phi, strikes, other_strikes, other_offs, direction=direction,
                       side=side, heel_lift_m=heel_lift_m, stop_velocity_m_s=stop_velocity_m_s,
                       slide_velocity_m_s=slide_velocity_m_s, join_gap_s=join_gap_s, report_min_m=report_min_m,
                       toe_check=toe_check, onset_backup_frames=onset_backup_frames, signal=signal,
                       floor_y=floor_y, edge_frames=edge_frames, class_thresholds_m=class_thresholds_m,
                       rest_velocity_m_s=rest_velocity_m_s, onset_markers=onset_markers,
                       reversal_rest_m=reversal_rest_m)
    if d.n < 3:
        return []
    if signal not in ("contact", "x_s"):
        raise ValueError(f"signal must be 'contact' or 'x_s', got {signal!r}")
    out: list[Slide] = []
    for a, b, y_min, r_end in _slide_contacts(d, toe_bend_rad):
        if b - a < 3:
            continue
        _contact_signal(d, a, b, y_min)
        ts = d.strike_before(a)
        for g in _join_fragments(d, _fragments(d, a, b)):
            sl = _slide_of(d, _through_rocker(d, g, b, r_end), ts, y_min)
            if sl is not None:
                out.append(sl)
    out.sort(key=lambda s: s.onset_s)
    return out


@dataclass(frozen=True)
class _SlideSetup:
    """The signals and settings of :func:`detect_slides`, positions along the walking direction (m).

    ``v`` and ``c`` (the contact velocity, m/s, and its integral per contact, m) are filled contact by contact.
    """

    time: np.ndarray
    x: np.ndarray    # direction * x_s
    hx: np.ndarray
    tx: np.ndarray
    hy: np.ndarray
    ty: np.ndarray
    phi: np.ndarray
    hv: np.ndarray   # heel-marker velocity (central differences)
    v: np.ndarray
    c: np.ndarray
    strikes: np.ndarray
    o_str: np.ndarray
    o_off: np.ndarray
    direction: float
    side: str
    heel_lift_m: float
    stop_velocity_m_s: float
    slide_velocity_m_s: float
    join_gap_s: float
    report_min_m: float
    toe_check: bool
    onset_backup_frames: int
    signal: str
    floor_y: float
    edge_frames: int
    thresholds: tuple[float, float, float]
    rest_velocity_m_s: float = 0.02
    reversal_rest_m: float = 0.001
    #: the onset markers (direction * heel x, direction * toe x, heel y, toe y, phi) and their contact coordinate
    onset: tuple[np.ndarray, ...] | None = None
    oc: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.time.size

    @classmethod
    def of(cls, time, x_s, heel, toe, phi, strikes, other_strikes, other_offs, *, direction: float,
           **settings) -> _SlideSetup:
        """Checked arrays (:class:`ShapeError` naming the argument) and the settings (the class thresholds checked by
        :func:`check_class_thresholds`)."""
        time = np.asarray(time, dtype=float)
        n = time.size
        x_s = np.asarray(x_s, dtype=float)
        heel = np.asarray(heel, dtype=float)
        toe = np.asarray(toe, dtype=float)
        phi = np.asarray(phi, dtype=float)
        for name, a in (("x_s", x_s), ("phi", phi)):
            if a.shape != (n,):
                raise ShapeError(f"{name} must be ({n},), got {a.shape}")
        for name, a in (("heel", heel), ("toe", toe)):
            if a.ndim != 2 or a.shape[0] != n or a.shape[1] < 2:
                raise ShapeError(f"{name} must be ({n}, 2 or 3), got {a.shape}")
        thresholds = check_class_thresholds(settings.pop("class_thresholds_m"))
        om = settings.pop("onset_markers")
        onset = None
        if om is not None:
            oh, ot, ophi = (np.asarray(x, dtype=float) for x in om)
            for name, a in (("onset_markers heel", oh), ("onset_markers toe", ot)):
                if a.ndim != 2 or a.shape[0] != n or a.shape[1] < 2:
                    raise ShapeError(f"{name} must be ({n}, 2 or 3), got {a.shape}")
            if ophi.shape != (n,):
                raise ShapeError(f"onset_markers phi must be ({n},), got {ophi.shape}")
            onset = (direction * oh[:, 0], direction * ot[:, 0], oh[:, 1], ot[:, 1], ophi)
        hx = direction * heel[:, 0]
        return cls(time=time, x=direction * x_s, hx=hx, tx=direction * toe[:, 0], hy=heel[:, 1], ty=toe[:, 1],
                   phi=phi, hv=np.gradient(hx, time) if n >= 2 else np.full(n, np.nan), v=np.full(n, np.nan),
                   c=np.full(n, np.nan), strikes=np.sort(np.asarray(strikes, dtype=float)),
                   o_str=np.sort(np.asarray(other_strikes, dtype=float)),
                   o_off=np.sort(np.asarray(other_offs, dtype=float)), direction=direction, thresholds=thresholds,
                   onset=onset, oc=None if onset is None else np.full(n, np.nan), **settings)

    def strike_before(self, a: int) -> float:
        """The strike of the stance that frame ``a`` is in (the frame's time without one before it), s."""
        before = self.strikes[self.strikes <= self.time[a] + 1e-9]
        return float(before[-1]) if before.size else float(self.time[a])


def _slide_contacts(d: _SlideSetup, toe_bend_rad: float | None) -> list[tuple[int, int, float, int]]:
    """The analysed runs ``[a, b)`` of each contact (x_s defined) with the heel's lowest height in the contact and
    the end ``r_end`` of the forefoot-rocker frames right after the run (``b`` without them): the runs are the
    contact without the forefoot rocker, where the foot is plantarflexed more than ``toe_bend_rad`` from flat."""
    x, hy, phi = d.x, d.hy, d.phi
    contacts = []
    for a0, b0 in _runs(np.isfinite(x)):
        seg0 = slice(a0, b0)
        with np.errstate(invalid="ignore"):
            y_min0 = np.nanmin(hy[seg0]) if np.any(np.isfinite(hy[seg0])) else np.nan
            down0 = hy[seg0] <= y_min0 + d.heel_lift_m
        # the forefoot rocker: plantarflexed more than toe_bend_rad from flat, the foot bends at the toes and is no
        # longer one rigid body on the floor (the contact velocity would show the toes rolling as a slide)
        keep = np.ones(b0 - a0, dtype=bool)
        rocker = np.zeros(b0 - a0, dtype=bool)
        if toe_bend_rad is not None and np.any(down0 & np.isfinite(phi[seg0])):
            phi_flat = float(np.nanmedian(phi[seg0][down0 & np.isfinite(phi[seg0])]))
            with np.errstate(invalid="ignore"):
                rocker = d.direction * (phi[seg0] - phi_flat) < -toe_bend_rad
                keep = ~rocker
        for r0, r1 in _runs(keep):
            r_end = r1 + (int(np.argmin(rocker[r1:])) if not rocker[r1:].all() else b0 - a0 - r1) \
                if r1 < b0 - a0 else r1
            contacts.append((a0 + r0, a0 + r1, y_min0, a0 + r_end))
    return contacts


def _contact_coordinate(d: _SlideSetup, markers: tuple[np.ndarray, ...], seg: slice, down: np.ndarray) -> np.ndarray:
    """The contact coordinate over ``seg`` from 0: the integral of ``v_C = v_M + phidot (y_M - y_floor)``
    (rigid-body kinematics, any sole shape), M the heel while it is ``down``, else the toe marker."""
    hx, tx, hy, ty, phi = markers
    # increments from frame k-1 to k with the marker of frame k-1: dx_M + dphi (mean y_M - floor)
    d0 = down[:-1]
    dx = np.where(d0, np.diff(hx[seg]), np.diff(tx[seg]))
    ym = np.where(d0, 0.5 * (hy[seg][1:] + hy[seg][:-1]), 0.5 * (ty[seg][1:] + ty[seg][:-1])) - d.floor_y
    dc = dx + d.direction * np.diff(phi[seg]) * ym
    dc = np.where(np.isfinite(dc), dc, 0.0)  # a marker gap: no motion counted over it
    return np.concatenate(([0.0], np.cumsum(dc)))


def _contact_signal(d: _SlideSetup, a: int, b: int, y_min: float) -> None:
    """Fill ``d.c`` (the contact coordinate, from 0 at ``a``) and ``d.v`` (its velocity) over ``[a, b)``, and
    ``d.oc`` from the onset markers (the heel or toe chosen as for ``d.c``)."""
    seg = slice(a, b)
    with np.errstate(invalid="ignore"):
        down = d.hy[seg] <= y_min + d.heel_lift_m
    if d.signal == "x_s":
        d.c[seg] = d.x[seg]
    else:
        d.c[seg] = _contact_coordinate(d, (d.hx, d.tx, d.hy, d.ty, d.phi), seg, down)
    d.v[seg] = np.gradient(d.c[seg], d.time[seg])
    if d.oc is not None:
        d.oc[seg] = _contact_coordinate(d, d.onset, seg, down)


def _fragments(d: _SlideSetup, a: int, b: int) -> list[tuple[int, int, int]]:
    """(onset, end, sign) of the runs of one sign above the rest speed that reach the sliding speed in ``[a, b)``,
    sorted by onset."""
    v = d.v
    frags: list[tuple[int, int, int]] = []
    for sign in (1.0, -1.0):
        with np.errstate(invalid="ignore"):
            moving = sign * v[a:b] > d.stop_velocity_m_s
        for r0, r1 in _runs(moving):
            i0, i1 = a + r0, a + r1  # moving frames [i0, i1)
            if not np.nanmax(sign * v[i0:i1]) >= d.slide_velocity_m_s:
                continue
            # the last frame at rest before it: back from the first moving frame along the fall of the speed
            # to its minimum (the marker filter spreads a slow start over several frames below the rest speed)
            on = max(a, i0 - 1)
            while (on - 1 >= a and on > i0 - 1 - d.onset_backup_frames and sign * v[on] > d.rest_velocity_m_s
                   and 0.0 < sign * v[on - 1] < sign * v[on]):
                on -= 1
            on = _after_reversal(d, a, on, i1, sign)
            if on - a <= d.onset_backup_frames and np.all(sign * v[a:on + 1] > 0.0):
                on = a  # moving this way since the contact began: a slide from touchdown
            end = min(b - 1, i1)  # the first frame at rest after it
            frags.append((on, end, int(sign)))
    frags.sort()
    return frags


def _after_reversal(d: _SlideSetup, a: int, on: int, i1: int, sign: float, max_frames: int = 4) -> int:
    """The onset of a fragment that reverses a motion the other way (faster than the stop speed in the 3 frames
    before ``on``): the last frame, at most ``max_frames`` after ``on`` and before ``i1``, at which the onset
    markers' contact coordinate is within ``reversal_rest_m`` of its turning point (its extreme the other way
    since 2 frames before ``on``). ``on`` itself without onset markers or a reversal."""
    if d.oc is None or on <= a or not np.any(sign * d.v[max(a, on - 3):on] < -d.stop_velocity_m_s):
        return on
    oc = sign * d.oc
    k = on
    while k + 1 < min(i1, on + 1 + max_frames):
        turn = np.nanmin(oc[max(a, on - 2):k + 2])
        if not (oc[k + 1] - turn <= d.reversal_rest_m):
            break
        k += 1
    return k


def _through_rocker(d: _SlideSetup, g: list[tuple[int, int, int]], b: int,
                    r_end: int) -> list[tuple[int, int, int]]:
    """A backward slide under way where the analysed run ``[.., b)`` ends at the forefoot rocker, continued into
    the rocker frames ``[b, r_end)`` while the evidence of a slide holds, as one more fragment (docs/slips.md).

    A foot that plantarflexes over toes that stick (rolling over its sole, pivoting, or bending at the toes) carries
    the toe marker, which lies above the contact, forwards or up: ``v_T = -phidot (y_T - y_pivot) >= 0``. The toe
    marker moving backwards while the foot plantarflexes is therefore a backward slide of the contact under it. The
    slide goes on, on the same contact coordinate (toe marker), while the toe marker and the contact move backwards
    faster than ``stop_velocity_m_s`` (a foot dorsiflexing back over stuck toes moves the toe marker backwards, but
    its contact forwards or not at all), and only when the toe marker's backward speed reaches
    ``slide_velocity_m_s`` there, as a fragment's must (a public walk's push-off shows 0.05 m/s, the simulated
    falls 0.4-0.9 m/s); it ends at the first frame that fails, at a
    marker gap, or ``edge_frames + 1`` frames before the recording's end (its distance then a lower bound). On a foot
    bending at the toes the rigid-body coordinate overstates the slide by the rotation times the toe joint's height
    (about 6 mm for 0.4 rad at 1.5 cm). A forward slide is not continued: the rocker's own forward motion is what
    the rocker rule keeps out. The fragments before are unchanged; ``d.c`` and ``d.v`` are filled over the new one.
    """
    k0, sign = g[-1][1], g[-1][2]
    r_end = min(r_end, d.n - 1 - d.edge_frames)
    if sign > 0 or r_end <= b or k0 != b - 1 or not (sign * d.v[k0] > d.stop_velocity_m_s):
        return g
    seg = slice(k0, r_end)
    c = d.c[k0] + _contact_coordinate(d, (d.hx, d.tx, d.hy, d.ty, d.phi), seg, np.zeros(r_end - k0, dtype=bool))
    t = d.time[seg]
    with np.errstate(invalid="ignore"):
        v, vt = np.gradient(c, t), np.gradient(d.tx[seg], t)
        go = ((sign * v > d.stop_velocity_m_s) & (sign * vt > d.stop_velocity_m_s)
              & np.isfinite(d.tx[seg]) & np.isfinite(d.phi[seg]))
    n_go = int(np.argmin(go[1:])) if not go[1:].all() else go.size - 1
    if n_go == 0 or not np.nanmax(sign * vt[1:n_go + 1]) >= d.slide_velocity_m_s:
        return g  # the toe marker's own motion is the evidence: it must reach the sliding speed, as a fragment's
    end = k0 + 1 + n_go if k0 + 1 + n_go < r_end else r_end - 1  # the first frame at rest, or the last one
    d.c[k0 + 1:end + 1] = c[1:end - k0 + 1]
    d.v[k0 + 1:end + 1] = v[1:end - k0 + 1]
    return [*g, (k0, end, int(sign))]


def _join_fragments(d: _SlideSetup, frags: list[tuple[int, int, int]]) -> list[list[tuple[int, int, int]]]:
    """The fragments of one sign separated by stops of at most ``join_gap_s`` joined (stick-slip)."""
    groups: list[list[tuple[int, int, int]]] = []
    for f in frags:
        g = groups[-1] if groups else None
        # (sorted by onset: a fragment of the other sign in between has started a group of its own)
        if g is not None and g[-1][2] == f[2] and d.time[f[0]] - d.time[g[-1][1]] <= d.join_gap_s + 1e-9:
            g.append(f)
        else:
            groups.append([f])
    return groups


def _slide_phase(d: _SlideSetup, t_on: float, ts: float, heel_down: bool) -> str:
    """The phase of the stance starting at ``ts`` that a slide starting at ``t_on`` is in (docs/slips.md)."""
    oo = d.o_off[(d.o_off > ts - 1e-9)]
    os_ = d.o_str[(d.o_str > ts + 1e-9)]
    if not heel_down:
        return "push-off"
    if t_on < (oo[0] if oo.size else -np.inf) or t_on - ts <= 1.5 * float(np.median(np.diff(d.time))):
        return "strike"
    if os_.size and t_on >= os_[0]:
        return "double stance"
    return "stance"


def _slide_of(d: _SlideSetup, g: list[tuple[int, int, int]], ts: float, y_min: float) -> Slide | None:
    """The slide of a group of fragments, or None when it is not reported (at the recording's ends, shorter than
    ``report_min_m``, against its sign, or a pivot over the toes)."""
    time, c, v, hx, hy, tx, phi = d.time, d.c, d.v, d.hx, d.hy, d.tx, d.phi
    on, end, sign = g[0][0], g[-1][1], g[0][2]
    if on <= d.edge_frames or end >= d.n - 1 - d.edge_frames:
        return None  # at the recording's ends: the filter's edge, and an onset or end outside the data
    dist = float(c[end] - c[on])
    if not (abs(dist) >= d.report_min_m) or np.sign(dist) != sign:
        return None
    t_on = float(time[on])
    heel_down = bool(np.isfinite(hy[on]) and np.isfinite(y_min) and hy[on] <= y_min + d.heel_lift_m)
    dtoe = float(tx[end] - tx[on])
    if d.toe_check and not heel_down and not (np.isfinite(dtoe) and np.sign(dtoe) == sign):
        return None  # the heel is up and the toes did not move this way: the foot pivoted, it did not slide
    seg_v = sign * v[on:end + 1]
    ip = on + int(np.nanargmax(seg_v)) if np.any(np.isfinite(seg_v)) else on
    fragments = tuple(SlideFragment(int(f0), int(f1), float(time[f0]), float(time[f1]),
                                    float(c[f1] - c[f0])) for f0, f1, _ in g)
    return Slide(side=d.side, strike_time=ts, i_onset=int(on), i_end=int(end), onset_s=t_on,
                 end_s=float(time[end]), direction="forward" if sign > 0 else "backward",
                 phase=_slide_phase(d, t_on, ts, heel_down), contact="heel" if heel_down else "toe", distance_m=dist,
                 distance_xs_m=float(d.x[end] - d.x[on]),
                 distance_heel_m=float(hx[end] - hx[on]), distance_toe_m=dtoe,
                 duration_s=float(time[end] - time[on]), i_peak=int(ip), peak_velocity_s=float(time[ip]),
                 peak_velocity_m_s=float(v[ip]), heel_speed_at_onset_m_s=float(d.hv[on]),
                 heel_speed_at_peak_m_s=float(d.hv[ip]),
                 foot_angle_deg_at_onset=float(np.degrees(phi[on])),
                 foot_angle_deg_at_peak=float(np.degrees(phi[ip])),
                 slip_class=slip_class(dist, d.thresholds), fragments=fragments)
