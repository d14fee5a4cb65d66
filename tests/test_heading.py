"""Tests of slippipe.gait.heading and the body-following sagittal plane of compute_sagittal."""

import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.errors import SlippipeWarning
from slippipe.gait.heading import (
    estimate_heading,
    feet_heading,
    heading_from_vectors,
    pelvis_heading,
)
from slippipe.gait.sagittal import (
    KinematicsParams,
    compute_sagittal,
    rotation_about_vertical,
)
from slippipe.trial import Channel, Stream, Trial


def _with_points(trial, xyz):
    pts = trial.points
    ch = pts.channels["xyz"]
    channels = dict(pts.channels)
    channels["xyz"] = Channel(xyz, ch.unit, ch.frame, ch.components, ch.attrs)
    return Trial(trial.trial_id, Stream(pts.time, channels, pts.rate_hz, pts.attrs), trial.analog, trial.forceplates,
                 trial.events, trial.subject, trial.lab_rotation, trial.provenance)


def _rotate_about_vertical(xyz, theta, centre):
    """Rotate every marker of every frame k by theta[k] (rad, right-handed about +y) about `centre`."""
    ry = np.swapaxes(rotation_about_vertical(theta), -1, -2)  # Ry(theta)
    return np.einsum("nij,nmj->nmi", ry, xyz - centre) + centre


def test_heading_conventions():
    # heading is right-handed about +y: +x is 0, -z is +pi/2 (x -> -z under a +90 deg turn about y)
    v = np.array([[1.0, 0, 0], [0, 0, -1.0], [-1.0, 0, 0], [0, 5.0, 0]])
    h = heading_from_vectors(v)
    np.testing.assert_allclose(np.cos(h[:3]), [1.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(np.sin(h[:3]), [0.0, 1.0, 0.0], atol=1e-15)
    assert np.isnan(h[3])  # vertical: no heading
    r = rotation_about_vertical(np.array([0.3, -1.2]))
    for k, a in enumerate((0.3, -1.2)):
        np.testing.assert_allclose(r[k] @ np.array([np.cos(a), 0.0, -np.sin(a)]), [1.0, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(r[k] @ r[k].T, np.eye(3), atol=1e-15)


def test_pelvis_and_feet_heading_analytic():
    a = np.radians(np.array([0.0, 30.0, 135.0, -100.0]))
    fwd = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], axis=1)
    right = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=1)  # fwd × up
    centre = np.array([2.0, 0.9, -1.0])
    lasi, rasi = centre - 0.12 * right + 0.03 * fwd, centre + 0.12 * right + 0.03 * fwd
    post = centre - 0.13 * fwd + np.array([0, 0.05, 0])
    np.testing.assert_allclose(pelvis_heading(lasi, rasi, post), a, atol=1e-12)
    # swapped ASIS labels: the ASIS-PSIS direction alone still gives the heading
    np.testing.assert_allclose(pelvis_heading(rasi, lasi, post), a, atol=1e-12)
    toe_out = np.radians(8.0)
    heel_l, heel_r = centre - 0.1 * right, centre + 0.1 * right
    dl = np.stack([np.cos(a + toe_out), np.zeros_like(a), -np.sin(a + toe_out)], axis=1)
    dr = np.stack([np.cos(a - toe_out), np.zeros_like(a), -np.sin(a - toe_out)], axis=1)
    np.testing.assert_allclose(feet_heading(heel_l, heel_l + 0.2 * dl, heel_r, heel_r + 0.25 * dr), a, atol=1e-12)


def test_estimate_heading_unwraps_fills_and_filters():
    fs = 100.0
    t = np.arange(600) / fs
    truth = np.radians(170.0) + np.radians(40.0) * t  # crosses +-180 deg; 40 deg/s
    wobble = np.radians(5.0) * np.sin(2 * np.pi * 0.9 * t)  # pelvis rotation at stride frequency
    pel = np.mod(truth + wobble + np.pi, 2 * np.pi) - np.pi
    pel[200:230] = np.nan  # pelvis gap: the feet fill it
    feet = np.mod(truth + np.pi, 2 * np.pi) - np.pi
    r = estimate_heading(t, pelvis=pel, feet=feet, fs_hz=fs, cutoff_hz=0.5)
    # The 0.9 Hz wobble of 5 deg passes with the filter's gain: per pass 1/sqrt(1 + (0.9/0.623)^4) = 0.432
    # (design cutoff 0.5/0.802 Hz), squared for two passes = 0.187, i.e. 0.93 deg; the ramp (a steady turn)
    # passes unchanged up to the ends (odd-reflection padding).
    gain = (1 / np.sqrt(1 + (np.tan(np.pi * 0.9 / fs) / np.tan(np.pi * 0.5 / 0.80225 / fs)) ** 4)) ** 2
    assert 0.18 < gain < 0.19
    err = r.heading - truth
    # inside (the wobble is not attenuated within ~1 s of the ends); the feet-filled gap has no wobble
    assert np.max(np.abs(err[100:-100])) < np.radians(1.5)
    no_gap = estimate_heading(t, pelvis=np.mod(truth + wobble + np.pi, 2 * np.pi) - np.pi, fs_hz=fs)
    assert np.max(np.abs(no_gap.heading - truth - gain * wobble)[100:-100]) < np.radians(0.2)
    # the rate carries the attenuated wobble: 0.187 * 5 deg * 2 pi 0.9 Hz = 5.3 deg/s (5.6 measured)
    np.testing.assert_allclose(no_gap.rate[100:-100], np.radians(40.0), atol=np.radians(6.0))
    clean = estimate_heading(t, pelvis=np.mod(truth + np.pi, 2 * np.pi) - np.pi, fs_hz=fs)
    assert np.max(np.abs(clean.heading - truth)) < np.radians(0.01)
    assert (r.source[200:230] == "feet").all() and (r.source[:200] == "pelvis").all()
    assert abs(r.feet_minus_pelvis_rad) < np.radians(1.0)


@pytest.mark.parametrize("rel", ["btkdata/PiG_Motion-FlatFoot-Full.c3d", "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d",
                                 "biomechzoo/HC002D06.c3d"])
@pytest.mark.parametrize("kind", ["constant", "varying"])
def test_rotated_trial_gives_the_same_angles(rel, kind, tmp_path):
    """A public walk rotated about the vertical by a constant, or a slowly varying, heading (a curved walk)."""
    trial = read_public_trial(rel, tmp_path)
    xyz = trial.points.channels["xyz"].data
    t = trial.points.time
    if kind == "constant":
        theta = np.full(t.size, np.radians(-123.0))
    else:  # 0 -> 50 deg over the trial, smoothly (at most 50 deg / duration * pi/2: 9-30 deg/s here)
        theta = np.radians(50.0) * 0.5 * (1 - np.cos(np.pi * (t - t[0]) / (t[-1] - t[0])))
    centre = np.array([1.5, 0.0, -2.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        ref = compute_sagittal(trial)
        rot = compute_sagittal(_with_points(trial, _rotate_about_vertical(xyz, theta, centre)))
    worst = 0.0
    for k in ref.angles:
        a, b = ref.angles[k], rot.angles[k]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() == 0:
            continue
        worst = max(worst, float(np.max(np.abs(np.degrees(np.angle(np.exp(1j * (a[ok] - b[ok]))))))))
    print(f"\n{rel} {kind}: largest segment-angle change {worst:.3f} deg")
    assert worst < 1.0
    # the heading follows the rotation (smoothed: theta's curvature at the ends is slightly rounded)
    d = np.angle(np.exp(1j * (rot.heading - ref.heading - theta)))
    print(f"heading error {np.degrees(np.max(np.abs(d))):.2f} deg")
    assert np.max(np.abs(d)) < np.radians(1.1)  # measured up to 0.95 deg (FlatFoot), at the trial's ends
    assert not rot.flags["fast_turn"].any() and not rot.flags["out_of_plane"].any()


def test_turn_trial_angles_and_flags(tmp_path):
    """HC002D25 ends in a 90-degree turn: the lab plane gives hip flexion errors of ~90 deg, the body plane
    stays within a few degrees of Plug-in Gait, and the fast part of the turn is flagged."""
    trial = read_public_trial("biomechzoo/HC002D25.c3d", tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        body = compute_sagittal(trial)
        lab = compute_sagittal(trial, params=KinematicsParams(plane="lab"))
    ch = trial.points.channels["angles"]
    labels = [lab_.rsplit(":", 1)[-1] for lab_ in ch.attrs["labels"]]
    pig = ch.data[:, labels.index("RHipAngles"), 0]
    ok = np.isfinite(pig) & (pig != 0)
    err_body = np.degrees(body.flexion["right_hip"][ok] - pig[ok])
    err_lab = np.degrees(lab.flexion["right_hip"][ok] - pig[ok])
    print(f"\nturn: right hip max |error| lab {np.max(np.abs(err_lab)):.1f} deg, body {np.max(np.abs(err_body)):.1f} deg; "
          f"heading range {np.degrees(np.ptp(body.heading)):.0f} deg; fast_turn frames {body.flags['fast_turn'].sum()}")
    assert np.max(np.abs(err_lab)) > 60.0  # the failure the issue reports
    assert np.max(np.abs(err_body)) < 6.0 and np.sqrt(np.mean(err_body ** 2)) < 3.0
    assert 80.0 < np.degrees(np.ptp(body.heading)) < 110.0
    assert 20 < body.flags["fast_turn"].sum() < 100
    # the flags sit in the turn, at the end of the trial, not in the straight part
    assert not body.flags["fast_turn"][: body.time.size // 3].any()
    assert body.info["flagged_frames"]["fast_turn"] == body.flags["fast_turn"].sum()
