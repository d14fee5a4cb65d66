"""The two-way slide detector's floor height, its contact under way at the recording's start, and backward slides
continued into the forefoot rocker (docs/slips.md), on analytic rigid feet."""

from types import SimpleNamespace

import numpy as np
import pytest

from slippipe.gait.events import EventParams
from slippipe.gait.slides_two_way import floor_height, two_way_slides
from slippipe.gait.slips import detect_slides

FS = 100.0


def _rot(phi, r):
    """Points ``r`` (2,) of a foot rotated by ``phi`` (n,) counter-clockwise, (n, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * r[0] - s * r[1], s * r[0] + c * r[1]], axis=1)


def _pivot_foot(t, xc, phi):
    """Heel and toe markers of a rigid foot whose toe tip (on the floor, y = 0) is at ``xc`` (n,), at foot angle
    ``phi`` (n,, toes up positive): the toe marker 3 cm behind and 4 cm above the tip, the heel marker 22 cm behind
    and 6 cm above it (foot flat at phi = 0). The contact point's velocity is d(xc)/dt."""
    p = np.stack([xc, np.zeros_like(xc)], axis=1)
    return p + _rot(phi, (-0.22, 0.06)), p + _rot(phi, (-0.03, 0.04))


def _ramp(t, t0, t1):
    """0 before t0, 1 after t1, a raised cosine between."""
    tau = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * tau))


def _rocker_slide(distance_m):
    """A foot flat at rest from its strike at 0.3 s, then from 0.6 s to 1.0 s plantarflexing to -0.9 rad about its
    toe tip while the tip slides ``distance_m`` (raised cosine; 0 m: a pivot), at rest again to its off at 1.5 s.
    The foot passes the rocker's 0.5 rad at 0.81 s."""
    t = np.arange(0.0, 1.8, 1.0 / FS)
    xc = 0.5 + distance_m * _ramp(t, 0.6, 1.0)
    phi = -0.9 * _ramp(t, 0.6, 1.0)
    heel, toe = _pivot_foot(t, xc, phi)
    x_s = np.where((t >= 0.3) & (t < 1.5), xc, np.nan)
    return t, x_s, heel, toe, phi


def test_a_backward_slide_goes_on_into_the_rocker():
    t, x_s, heel, toe, phi = _rocker_slide(-0.15)
    found = detect_slides(t, x_s, heel, toe, phi, [0.3], [1.5])
    assert len(found) == 1
    s = found[0]
    assert s.direction == "backward"
    # the whole slide (exact rigid-body markers: the error is the central differences', under 1 mm); cut at the
    # rocker (0.81 s) it was -0.087 m
    assert abs(s.distance_m + 0.15) <= 0.002
    assert abs(s.end_s - 1.0) <= 1.0 / FS + 1e-9
    # the rocker part is a fragment of its own, from the last analysed frame (the foot 0.5 rad from flat)
    assert len(s.fragments) == 2
    k_cut = int(np.flatnonzero(phi < -0.5)[0])
    assert s.fragments[1].i_onset == k_cut - 1
    assert abs(s.fragments[0].distance_m + s.fragments[1].distance_m - s.distance_m) <= 1e-12


def test_a_pivot_into_the_rocker_is_no_slide():
    """The toes stick: the toe marker moves forwards and up, the heel rises; no slide, in or before the rocker."""
    t, x_s, heel, toe, phi = _rocker_slide(0.0)
    assert np.all(np.diff(toe[:, 0]) >= -1e-12)  # what the rule reads: the toe marker never moves backwards
    assert detect_slides(t, x_s, heel, toe, phi, [0.3], [1.5]) == []


def test_a_forward_slide_is_not_continued_into_the_rocker():
    """A pivot over the toes moves the toe marker forwards: a forward slide ends where the rocker begins."""
    t, x_s, heel, toe, phi = _rocker_slide(0.15)
    found = detect_slides(t, x_s, heel, toe, phi, [0.3], [1.5])
    assert [s.direction for s in found] == ["forward"]
    k_cut = int(np.flatnonzero(phi < -0.5)[0])
    assert found[0].i_end == k_cut - 1
    assert len(found[0].fragments) == 1
    assert abs(found[0].distance_m - (x_s[k_cut - 1] - x_s[found[0].i_onset])) <= 0.002


def _sag(t, heel, toe):
    """What :func:`floor_height` reads of a Sagittal: its time and the in-plane heel and toe markers."""
    pts = {f"{s}_{m}": (heel if m == "heel" else toe)[s] for s in ("left", "right") for m in ("heel", "toe")}
    return SimpleNamespace(time=t, in_plane=lambda name: pts[name])


def _walk_with_a_foot_through_the_floor(offset_m=0.0):
    """The left foot stands (heel and toe markers 6 cm up); the right stands for 1 s, then its markers pass 2.5 m/s
    forwards and down to 27 cm below the floor and back (the simulated slip-falls' swing foot in the collapse)."""
    t = np.arange(0.0, 1.6, 1.0 / FS)
    stand = np.stack([np.full_like(t, 0.3), np.full_like(t, 0.06)], axis=1)
    dip = -0.33 * np.sin(np.pi * np.clip((t - 1.0) / 0.5, 0.0, 1.0))
    moving = np.stack([0.5 + 2.5 * np.clip(t - 1.0, 0.0, None), 0.06 + dip], axis=1)
    heel = {"left": stand + [0.0, offset_m], "right": moving + [0.0, offset_m]}
    toe = {"left": stand + [0.2, offset_m], "right": moving + [0.2, offset_m]}
    return t, heel, toe


def test_the_floor_is_where_the_feet_stand():
    t, heel, toe = _walk_with_a_foot_through_the_floor()
    y = np.concatenate([a[:, 1] for a in (*heel.values(), *toe.values())])
    # the 1st percentile of every marker sample lies 26 cm under the floor: taken for the floor (minus 2 cm), it
    # turned the standing feet's rotations into slides (two slip-falls of the battery)
    assert np.percentile(y, 1.0) < -0.25
    assert floor_height(_sag(t, heel, toe), heel, toe) == 0.0
    assert floor_height(_sag(t, heel, toe)) == 0.0  # the same markers read from the kinematics


def test_a_lab_origin_off_the_floor_is_still_found():
    t, heel, toe = _walk_with_a_foot_through_the_floor(offset_m=0.4)
    # the standing markers at 0.46 m: the floor 2 cm (FOOT_MARKER_HEIGHT_M) below them
    assert floor_height(_sag(t, heel, toe)) == pytest.approx(0.44, abs=1e-9)


def _swing_at_the_start():
    """The right foot ends its push-off when the recording starts (toe marker on the floor, heel up), lifts off,
    swings 60 cm forwards (up to 4.1 m/s, 12 cm up), lands flat at 0.35 s and stands; its events: a foot off at 0.39 s (a
    spurious one, the toe-off at the start was not seen) and its strike at 0.40 s. The left foot stands."""
    t = np.arange(0.0, 1.2, 1.0 / FS)
    xc = 0.2 + 0.6 * _ramp(t, 0.1, 0.33)
    lift = 0.12 * (_ramp(t, 0.02, 0.12) - _ramp(t, 0.25, 0.35))
    phi = -0.3 * (1.0 - _ramp(t, 0.0, 0.15))
    heel, toe = _pivot_foot(t, xc, phi)
    heel[:, 1] += lift
    toe[:, 1] += lift
    ankle = heel + [0.05, 0.03]
    left_heel = np.stack([np.full_like(t, 0.6), np.full_like(t, 0.06)], axis=1)
    return t, {"right": (heel, toe, ankle, phi), "left": (left_heel, left_heel + [0.2, 0.0], left_heel + [0.05, 0.03],
                                                         np.zeros_like(t))}


def test_no_contact_at_the_start_once_the_foot_has_left_the_floor():
    t, feet = _swing_at_the_start()
    heel = {s: f[0] for s, f in feet.items()}
    toe = {s: f[1] for s, f in feet.items()}
    ankle = {s: f[2] for s, f in feet.items()}
    sag = SimpleNamespace(time=t, angles={f"{s}_foot": f[3] for s, f in feet.items()},
                          in_plane=lambda name: {"heel": heel, "toe": toe}[name.split("_")[1]][name.split("_")[0]])
    kinds = {("foot_off", "right"): np.array([0.39]), ("foot_strike", "right"): np.array([0.40])}
    x_s = {"right": np.where(t >= 0.40, ankle["right"][:, 0], np.nan), "left": np.full(t.size, np.nan)}
    rows, promoted = two_way_slides(None, t, sag, kinds, x_s, heel, toe, ankle, 1.0, EventParams(), [])
    # the swing (60 cm forwards) was a contact under way from the start: a 0.5 m forward "slip"
    assert rows == [] and promoted == []
