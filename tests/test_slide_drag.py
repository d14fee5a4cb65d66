"""The slides after the harness catch: a foot dragged over the floor (slippipe.gait.slides_two_way.harness_drags)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from slippipe.gait.events import EventParams
from slippipe.gait.outcome import harness_catch_time
from slippipe.gait.slides_two_way import _harness_rows, harness_drags

RATE = 100.0
T = np.arange(0.0, 2.0, 1.0 / RATE)
T_CATCH, T_ON, T_OFF = 1.0, 1.2, 1.8   # the rope taut; the drag from rest to rest
SPEED = 1.0                             # m/s, the collapses' 0.8-1.9 m/s
HEEL_Y, TOE_Y = 0.09, 0.01              # standing heights of the markers, m (the simulator's walker)


def _drag_x() -> np.ndarray:
    """Forward position of a foot at rest until T_ON, dragged at SPEED (0.1 s cosine ramps) and at rest from T_OFF."""
    v = np.zeros_like(T)
    up = (T >= T_ON) & (T < T_ON + 0.1)
    v[up] = 0.5 * SPEED * (1 - np.cos(np.pi * (T[up] - T_ON) / 0.1))
    v[(T >= T_ON + 0.1) & (T < T_OFF - 0.1)] = SPEED
    dn = (T >= T_OFF - 0.1) & (T < T_OFF)
    v[dn] = 0.5 * SPEED * (1 + np.cos(np.pi * (T[dn] - (T_OFF - 0.1)) / 0.1))
    return np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / RATE)))


def _markers(x: np.ndarray, lift: np.ndarray, seed: int = 0):
    """Heel and toe markers (n, 2) of a flat foot at ``x`` lifted by ``lift`` (m), with 0.5 mm noise filtered at
    6 Hz as the kinematics do."""
    rng = np.random.default_rng(seed)
    b, a = butter(2, 6.0 / (RATE / 2))

    def noisy(y):
        return filtfilt(b, a, y + rng.normal(0.0, 0.0005, y.size))

    heel = np.column_stack([noisy(x), noisy(HEEL_Y + lift)])
    toe = np.column_stack([noisy(x + 0.18), noisy(TOE_Y + lift)])
    return heel, toe


def _drags(heel, toe, phi=None, t_catch=T_CATCH):
    return harness_drags(T, heel, toe, np.zeros(T.size) if phi is None else phi, t_catch=t_catch, floor_y=0.0,
                         busy=np.zeros(T.size, dtype=bool), side="left", direction=1.0, strike_time=0.5,
                         params=EventParams())


def test_a_drag_after_the_catch_is_found_with_its_onset_and_distance():
    x = _drag_x()
    heel, toe = _markers(x, np.zeros(T.size))
    (d,) = _drags(heel, toe)
    # the onset is the last frame at rest (contact speed <= 0.05 m/s): within 2 frames of T_ON, as the end of T_OFF
    # (the 6 Hz filter spreads the 0.1 s ramps); the distance gains the filter's undershoot before the start and its
    # overshoot after the stop, 1.4 mm each without noise (2.1-2.9 mm over five noise seeds): 4 mm
    assert d.phase == "harness" and d.direction == "forward"
    assert abs(d.onset_s - T_ON) <= 2.0 / RATE + 1e-9
    assert abs(d.end_s - T_OFF) <= 2.0 / RATE + 1e-9
    true_d = x[-1] - x[0]  # 0.5 m
    assert d.distance_m == pytest.approx(true_d, abs=0.004)
    assert d.slip_class == "slip"


def test_a_foot_lifted_3_cm_at_the_same_speed_is_no_slide():
    # heel_lift_m (2 cm) above its standing height the foot is off the floor: a swing, not a drag
    heel, toe = _markers(_drag_x(), np.where(T > T_CATCH, 0.03, 0.0))
    assert _drags(heel, toe) == []


def test_a_foot_through_the_floor_is_no_slide():
    # the data put the foot 5 cm under the floor (two simulated collapses did): it is not standing on it
    heel, toe = _markers(_drag_x(), np.where(T > T_CATCH, -0.05, 0.0))
    assert _drags(heel, toe) == []


def test_before_the_catch_nothing_is_a_drag():
    # the same drag, with the rope taut only after it ended: the detector's other rules own that part of the trial
    heel, toe = _markers(_drag_x(), np.zeros(T.size))
    assert _drags(heel, toe, t_catch=T_OFF + 0.05) == []


def test_a_foot_on_its_toes_lifts_the_toe_marker_and_still_drags():
    # a rigid foot tips onto its toes before the catch (0.8-1.0 s, pivoting 60 deg about the toe tip 6 cm ahead of
    # the toe marker, at rest on the floor), then is dragged on them: its toe marker 4.7 cm above its standing
    # height (under 2 cm + 6 cm sin 60 deg)
    x = _drag_x()
    tip = np.clip((T - 0.8) / 0.2, 0.0, 1.0)
    phi = -np.radians(60.0) * 0.5 * (1 - np.cos(np.pi * tip))
    c, s = np.cos(phi), np.sin(phi)
    heel, toe = _markers(x, np.zeros(T.size))
    for m, (px, py) in ((heel, (-0.24, HEEL_Y)), (toe, (-0.06, TOE_Y))):   # marker from the tip, foot flat
        m[:, 0] += (c * px - s * py) - px + 0.0
        m[:, 1] += (s * px + c * py) - py
    (d,) = _drags(heel, toe, phi=phi)
    assert d.contact == "toe"
    assert toe[T > T_ON, 1].min() - TOE_Y > 0.04   # off the flat foot's 2 cm band: the toe reach admits it
    assert d.distance_m == pytest.approx(x[-1] - x[0], abs=0.004)


def test_the_catch_is_when_the_rope_leaves_its_noise():
    rate = 500.0
    t = np.arange(0.0, 2.0, 1.0 / rate)
    bw = 700.0
    f = 4.0 + np.random.default_rng(1).normal(0.0, 1.0, t.size)   # offset 4 N, noise 1 N
    taut = 1.3
    f += np.where(t >= taut, np.minimum((t - taut) * 8000.0, 1.9 * bw), 0.0)   # the rope loads at 8 kN/s
    tc = harness_catch_time(t, f, bw, min_samples=10)
    assert tc is not None and abs(tc - taut) <= 2.0 / rate   # 5 noise sigmas = 5 N: 0.6 ms of loading
    # 29 % of body weight is no fall: no catch
    assert harness_catch_time(t, np.minimum(f, 4.0 + 0.29 * bw), bw, min_samples=10) is None


T_LAND = 0.85   # a foot landing in the collapse (after its foot off at 0.6 s, before the catch)


def _landing_foot(stick: bool = False):
    """Markers of a flat foot that leaves the floor at 0.6 s (its markers 1.8 cm up at 0.7-0.78 s), comes down at
    0.26 m/s (the collapses' toe markers: 0.2-0.35 m/s) and lands at T_LAND moving forward at 2.5 m/s, then slides
    on, slowing to 0.5 m/s at the catch and on at 0.5 m/s to the end (``stick``: it stops 0.1 s after landing,
    before the catch); its x (m) too."""
    lift = np.interp(T, [0.6, 0.7, 0.78, T_LAND], [0.0, 0.018, 0.018, 0.0])
    v = np.interp(T, [0.0, 0.5, 0.6, T_LAND, T_CATCH], [0.0, 0.0, 1.0, 2.5, 0.5])
    if stick:
        v = np.where(T < T_LAND, v, np.interp(T, [T_LAND, T_LAND + 0.1], [2.5, 0.0]))
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / RATE)))
    heel, toe = _markers(x, lift, seed=3)
    return heel, toe, x


def _rows(heel, toe, strikes=(0.3, 0.92), offs=(0.6,)):
    return _harness_rows(T, heel, toe, np.zeros(T.size), [], t_catch=T_CATCH, floor_y=0.0, side="left",
                         direction=1.0, strikes=list(strikes), params=EventParams(), offs=list(offs))


def test_a_foot_that_landed_before_the_catch_drags_from_its_landing():
    # the events' strike (0.92 s) is 70 ms after the landing, as in the collapses; the drag under way at the catch
    # began at the landing: the marker's descent (0.26 m/s) ends there. Onset within one frame (the 6 Hz filter
    # rounds the stop of the descent: 0.86 s here); from its onset the distance is the foot's travel, within the
    # 4 mm of the drag after the catch (+1.7 to +3.0 mm over five noise seeds)
    heel, toe, x = _landing_foot()
    (d,) = _rows(heel, toe)
    assert d.phase == "harness" and d.direction == "forward"
    assert abs(d.onset_s - T_LAND) <= 1.0 / RATE + 1e-9
    assert d.distance_m == pytest.approx(x[d.i_end] - x[d.i_onset], abs=0.004)
    # without the strike after the foot off the foot is not in contact by the events: drags from the catch only
    (d,) = _rows(heel, toe, strikes=(0.3,))
    assert d.onset_s >= T_CATCH - 1e-9


def test_a_foot_that_landed_and_stuck_before_the_catch_is_left_to_the_catch():
    # it stopped 0.1 s after landing: no drag is under way at the catch, so the landing opens nothing
    heel, toe, _ = _landing_foot(stick=True)
    assert all(d.onset_s >= T_CATCH - 1e-9 for d in _rows(heel, toe))
