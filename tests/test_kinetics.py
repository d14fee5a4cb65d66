"""Tests of slippipe.gait.kinetics: ankle-frame COP, RCOF, per-step RCOF and the stage group."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from conftest import SHARED_PUBLIC as DATA

from slippipe.errors import FrameError, ShapeError, SlippipeError, SlippipeWarning
from slippipe.frames import Transform, foot_frames, rotation_about_y
from slippipe.gait.events import PlateContact
from slippipe.gait.kinetics import (
    GRAVITY_M_S2,
    compute_cop_ankle,
    compute_kinetics,
    compute_rcof,
    compute_stance_kinetics,
    estimate_body_weight_n,
    foot_heading,
    normal_force,
    resample_transform,
    split_steps,
)
from slippipe.methods.circlefit import fit_circle_pooled
from slippipe.trial import Channel, ForcePlate, Group, Stream, Subject, Table, Trial

# Paper Fig. 4(a) foot: R = 0.22 m, centre (0.015, 0.096) m in the ankle frame.
R_TRUE = 0.22
C_TRUE = np.array([0.015, 0.096])
HEEL_F = np.array([-0.08, -0.05])  # heel and toe markers in the foot frame (same height: x axis = heel->toe)
TOE_F = np.array([0.15, -0.05])


def _rot2(b):
    c, s = np.cos(b), np.sin(b)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rolling_trial(*, psi=0.0, shift=(0.0, 0.0, 0.0), mass_kg=72.0, beta0=np.deg2rad(20.0), beta1=np.deg2rad(-50.0),
                  t0=0.2, stance_s=0.62, cop_noise_m=0.0, outlier_fraction=0.0, marker_noise_m=0.0, seed=0,
                  side="left", subject_mass=True):
    """A trial with one stance of a circular foot rolling without slip on the floor y = 0.

    The foot frame rotates by beta(t) (counter-clockwise positive, toes up at strike) and the ankle moves
    so that the circle (radius R_TRUE, centre C_TRUE in the foot frame) rolls on y = 0: the circle centre
    is O = (x0 - R (beta - beta0), R), the contact point (= COP) is (O_x, 0) and the ankle is
    A = O - Rot(beta) C_TRUE (docs/model.md 1.3). Sagittal coordinates are embedded at z = 0.1 m, and
    then the whole lab is turned by `psi` about the vertical and shifted by `shift`.
    Markers are sampled at 100 Hz, forces at 1000 Hz. Optional white noise: `cop_noise_m` on the COP in
    the floor plane, `marker_noise_m` on every marker coordinate; `outlier_fraction` of the COP samples
    jump 2-5 cm along the walkway.
    """
    rng = np.random.default_rng(seed)
    bw = mass_kg * GRAVITY_M_S2
    ptime = np.arange(0.0, 1.2, 0.01)
    atime = np.arange(0.0, 1.2, 0.001)

    def pose(t):
        s = np.clip((t - t0) / stance_s, 0.0, 1.0)
        beta = beta0 + (beta1 - beta0) * (3 * s**2 - 2 * s**3)
        ox = 0.5 - R_TRUE * (beta - beta0)
        centre = np.column_stack([ox, np.full_like(ox, R_TRUE)])
        rot = _rot2(beta)
        ankle = centre - np.einsum("nij,j->ni", rot, C_TRUE)
        heel = ankle + np.einsum("nij,j->ni", rot, HEEL_F)
        toe = ankle + np.einsum("nij,j->ni", rot, TOE_F)
        contact = np.column_stack([ox, np.zeros_like(ox)])
        return s, ankle, heel, toe, contact

    rot_lab = rotation_about_y(psi)
    shift = np.asarray(shift, dtype=float)

    def to3(p2, z=0.1):
        p = np.column_stack([p2, np.full(len(p2), z)])
        return p @ rot_lab.T + shift

    _, ankle, heel, toe, _ = pose(ptime)
    xyz = np.stack([to3(ankle), to3(heel), to3(toe)], axis=1)
    if marker_noise_m:
        xyz = xyz + rng.normal(0.0, marker_noise_m, xyz.shape)
    s, _, _, _, contact = pose(atime)
    in_stance = (atime > t0) & (atime < t0 + stance_s)
    # double-hump vertical force, braking then propulsive shear, some lateral shear
    fn = np.where(in_stance, bw * (0.95 * np.sin(np.pi * s) + 0.25 * np.sin(3 * np.pi * s)), 0.0)
    fx = np.where(in_stance, -0.2 * bw * np.sin(2 * np.pi * s) * np.sin(np.pi * s), 0.0)
    fz = np.where(in_stance, 0.05 * bw * np.sin(np.pi * s), 0.0)
    force = np.column_stack([fx, fn, fz]) @ rot_lab.T
    cop2 = contact.copy()
    if cop_noise_m:
        cop2[:, 0] += rng.normal(0.0, cop_noise_m, len(cop2))
    cop = to3(cop2, 0.1)
    if cop_noise_m:
        cop += (np.column_stack([np.zeros(len(cop)), np.zeros(len(cop)), rng.normal(0.0, cop_noise_m, len(cop))])
                @ rot_lab.T)
    if outlier_fraction:
        k = rng.random(len(cop)) < outlier_fraction
        jump = rng.uniform(0.02, 0.05, k.sum()) * rng.choice([-1.0, 1.0], k.sum())
        cop[k] += np.column_stack([jump, np.zeros(k.sum()), np.zeros(k.sum())]) @ rot_lab.T
    cop[fn < 20.0] = np.nan
    plate = ForcePlate(name="fp1", plate_type=2, force=force, moment=np.zeros_like(force), cop=cop,
                       free_moment=np.zeros(len(atime)), corners=np.zeros((4, 3)), centre=shift.copy(),
                       fz_min_n=20.0)
    labels = {"left": ("LANK", "LHEE", "LTOE"), "right": ("RANK", "RHEE", "RTOE")}[side]
    trial = Trial(
        trial_id="synthetic-rolling",
        points=Stream(ptime, {"xyz": Channel(xyz, "m", "lab", ("x", "y", "z"))}, 100.0, {"labels": labels}),
        analog=Stream(atime, {"data": Channel(np.zeros((len(atime), 0)), "V")}, 1000.0, {"labels": ()}),
        forceplates=(plate,),
        events=(),
        subject=Subject(mass_kg=mass_kg if subject_mass else float("nan")),
        lab_rotation=np.eye(3),
    )
    on = np.flatnonzero(fn >= 20.0)
    i_on, i_off = int(on[0]), int(on[-1]) + 1
    contacts = [PlateContact(side, "fp1", i_on, i_off, float(atime[i_on]), float(atime[i_off]), True, 0, "")]
    frames = {side: foot_frames(xyz[:, 0], xyz[:, 1], xyz[:, 2])}
    return trial, contacts, frames


# ---------------------------------------------------------------------------
# synthetic rolling foot


def test_rolling_cop_lies_on_the_circle_in_the_ankle_frame():
    trial, contacts, frames = rolling_trial()
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0)
    cop = g["left/cop_ankle"].data
    ok = np.all(np.isfinite(cop), axis=1)
    assert ok.sum() > 400
    # Exact geometry except for the 100 Hz -> 1 kHz interpolation of the foot frame, whose error is
    # ~ a dt^2 / 8 ~ 1e-5 m for ankle accelerations of a few m/s^2: 0.1 mm is generous.
    dist = np.hypot(*(cop[ok] - C_TRUE).T)
    np.testing.assert_allclose(dist, R_TRUE, atol=1e-4)
    circle = g["left/circle"].attrs
    assert circle["success"] == 1 and circle["well_conditioned"] == 1
    assert abs(circle["radius_m"] - R_TRUE) < 1e-4
    np.testing.assert_allclose(circle["center_m"], C_TRUE, atol=1e-4)
    assert circle["rms_m"] < 1e-4
    # the valid samples span the stance except where Fn < 10 % BW at strike and toe-off
    assert 0.8 < circle["stance_fraction_used"] < 1.0


def test_rolling_with_noise_and_outliers_recovers_circle_within_2mm():
    # One stance. COP noise 1 mm RMS in the floor plane (force-plate COP noise under body-weight load is
    # ~1 mm), 0.2 mm RMS white noise on every marker coordinate (optical marker noise; it tilts the foot
    # frame by ~1 mrad), and 3 % COP outliers displaced 2-5 cm along the walkway. The tolerance
    # is 2 mm on radius and centre; over 40 seeds the largest error of this set-up was 1.0 mm (radius
    # std 0.5 mm); the seed is fixed here.
    trial, contacts, frames = rolling_trial(cop_noise_m=0.001, marker_noise_m=0.0002, outlier_fraction=0.03,
                                            seed=3)
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0)
    circle = g["left/circle"].attrs
    assert circle["success"] == 1 and circle["well_conditioned"] == 1
    assert abs(circle["radius_m"] - R_TRUE) < 0.002
    assert np.all(np.abs(circle["center_m"] - C_TRUE) < 0.002)
    # the robust spread reflects the ~1 mm noise (mostly tangential near the sole), not the outliers
    assert circle["median_abs_residual_m"] < 0.001
    assert circle["rms_m"] > circle["median_abs_residual_m"]
    assert circle["arc_span_rad"] > np.deg2rad(55.0)


def test_pooled_over_trials_with_bootstrap_ci():
    # Five stances (one per trial, different arcs), 0.5 mm marker noise, 1 mm COP noise, 3 % outliers.
    # Over 10 replications the pooled radius error had std 0.6 mm, max 1.2 mm; the 95 % percentile
    # bootstrap over only 5 steps under-covers (6/10 intervals held the truth), so the check on the
    # truth allows 1 mm beyond the interval.
    steps = {}
    for k in range(5):
        trial, contacts, frames = rolling_trial(cop_noise_m=0.001, marker_noise_m=0.0005, outlier_fraction=0.03,
                                                seed=10 + k, beta0=np.deg2rad(18.0 + k),
                                                beta1=np.deg2rad(-45.0 - 2 * k))
        g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0)
        steps[f"trial{k}"] = split_steps(g["left/cop_ankle"].data, g["left/contact"].data)
    assert all(len(v) == 1 and v[0].shape[0] > 400 for v in steps.values())
    fit = fit_circle_pooled(steps, n_boot=100, seed=1)
    assert fit.n_steps == 5 and fit.n_boot == 100
    assert abs(fit.radius_m - R_TRUE) < 0.002
    assert np.all(np.abs(fit.center_m - C_TRUE) < 0.002)
    assert fit.radius_ci_m[0] <= fit.radius_m <= fit.radius_ci_m[1]
    assert np.all(fit.center_ci_m[:, 0] <= fit.center_m) and np.all(fit.center_m <= fit.center_ci_m[:, 1])
    assert fit.radius_ci_m[0] - 0.001 <= R_TRUE <= fit.radius_ci_m[1] + 0.001
    assert 0.0 < np.diff(fit.radius_ci_m)[0] < 0.01
    # same seed, same intervals
    again = fit_circle_pooled(steps, n_boot=100, seed=1)
    np.testing.assert_array_equal(again.radius_ci_m, fit.radius_ci_m)


# ---------------------------------------------------------------------------
# RCOF


def test_rcof_exact_on_constant_force():
    n = 50
    f = np.tile([-120.0, 600.0, 30.0], (n, 1))
    rcof, shear = compute_rcof(f, fn_min_n=70.0)
    # exact up to one rounding of the division
    np.testing.assert_allclose(rcof, -0.2, rtol=1e-15)
    np.testing.assert_allclose(shear, np.hypot(120.0, 30.0) / 600.0, rtol=1e-15)


def test_rcof_exact_on_linear_forces_and_masked_below_threshold():
    t = np.linspace(0.0, 0.5, 501)
    fx = -50.0 + 300.0 * t
    fn = 10.0 + 1600.0 * t
    fz = 20.0 - 40.0 * t
    f = np.column_stack([fx, fn, fz])
    thr = 70.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division warnings anywhere, including the masked part
        rcof, shear = compute_rcof(f, fn_min_n=thr)
    valid = fn >= thr
    assert valid.sum() < len(t) and valid.any()
    np.testing.assert_allclose(rcof[valid], fx[valid] / fn[valid], rtol=1e-14)
    np.testing.assert_allclose(shear[valid], np.hypot(fx, fz)[valid] / fn[valid], rtol=1e-14)
    assert np.all(np.isnan(rcof[~valid])) and np.all(np.isnan(shear[~valid]))


def test_rcof_sagittal_uses_heading_and_2d_forces():
    f = np.array([[100.0, 500.0, 100.0]])
    h = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    rcof, shear = compute_rcof(f, fn_min_n=10.0, heading=h)
    np.testing.assert_allclose(rcof, [200.0 / np.sqrt(2.0) / 500.0])
    np.testing.assert_allclose(shear, [np.sqrt(2.0) * 100.0 / 500.0])
    rcof2, shear2 = compute_rcof(np.array([[-60.0, 300.0], [5.0, 0.0]]), fn_min_n=10.0)
    np.testing.assert_allclose(rcof2, [-0.2, np.nan])
    np.testing.assert_allclose(shear2, [0.2, np.nan])


def _kinetics(**kw):
    trial, contacts, frames = rolling_trial(**kw)
    return compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0)


def test_rcof_and_cop_ankle_invariant_under_lab_rotation_and_translation():
    a = _kinetics(cop_noise_m=0.001, seed=5)
    b = _kinetics(cop_noise_m=0.001, seed=5, psi=np.deg2rad(37.0), shift=(2.5, 0.4, -1.3))
    for name in ("rcof", "rcof_shear", "cop_ankle"):
        x, y = a[f"left/{name}"].data, b[f"left/{name}"].data
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
        # only rounding differs (rotations and shifts of O(1) numbers): 1e-9 absolute
        np.testing.assert_allclose(x[np.isfinite(x)], y[np.isfinite(y)], atol=1e-9)
    for col in ("peak_rcof", "peak_rcof_x", "mean_rcof", "mean_rcof_x"):
        np.testing.assert_allclose(a["steps"].columns[col], b["steps"].columns[col], atol=1e-12)
    np.testing.assert_allclose(a["left/circle"].attrs["radius_m"], b["left/circle"].attrs["radius_m"], atol=1e-9)
    # the lab-frame GRF itself does rotate
    assert not np.allclose(np.nan_to_num(a["left/grf"].data), np.nan_to_num(b["left/grf"].data))


def test_masking_no_value_below_threshold_and_no_warnings():
    trial, contacts, frames = rolling_trial()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0, threshold_bw=0.1)
    fn = g["left/grf"].data[:, 1]
    thr = g.attrs["fn_min_n"]
    np.testing.assert_allclose(thr, 0.1 * 72.0 * GRAVITY_M_S2)
    with np.errstate(invalid="ignore"):
        low = ~(fn >= thr)  # NaN (no contact) counts as low
    for name in ("rcof", "rcof_shear"):
        assert np.all(np.isnan(g[f"left/{name}"].data[low]))
        assert np.all(np.isfinite(g[f"left/{name}"].data[~low]))
    for name in ("cop_ankle", "cop"):
        assert np.all(np.isnan(g[f"left/{name}"].data[low]))
    # the right foot has no contact: everything NaN, circle not fitted, and no warning for it
    assert np.all(np.isnan(g["right/rcof"].data))
    assert g["right/circle"].attrs["success"] == 0
    assert "no clean plate contact" in g["right/circle"].attrs["message"]


# ---------------------------------------------------------------------------
# per-step RCOF and the stage group


def test_step_table_peak_in_weight_acceptance_window():
    trial, contacts, frames = rolling_trial()
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0, available_cof=0.2)
    steps = g["steps"]
    assert isinstance(steps, Table) and steps.n_rows == 1
    row = {k: v[0] for k, v in steps.columns.items()}
    assert row["side"] == "left" and row["clean"]
    # reference: brute force over the window [strike, strike + 0.25 stance] with Fn >= 10 % BW
    t = trial.analog.time
    f = trial.forceplates[0].force
    c = contacts[0]
    thr = 0.1 * 72.0 * GRAVITY_M_S2
    w = (t >= c.t_on) & (t <= c.t_on + 0.25 * (c.t_off - c.t_on)) & (f[:, 1] >= thr)
    ref = np.max(np.hypot(f[w, 0], f[w, 2]) / f[w, 1])
    assert row["peak_rcof"] == pytest.approx(ref, rel=1e-12)
    assert c.t_on <= row["t_peak_rcof"] <= c.t_on + 0.25 * (c.t_off - c.t_on)
    # braking: the signed sagittal peak is negative
    assert row["peak_rcof_x"] < 0
    s = np.isfinite(g["left/rcof_shear"].data)
    assert row["mean_rcof"] == pytest.approx(np.mean(g["left/rcof_shear"].data[s]), rel=1e-12)
    assert row["exceeds_available"] == (row["peak_rcof"] > 0.2)
    g2 = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0, available_cof=0.01)
    assert bool(g2["steps"].columns["exceeds_available"][0]) and g2.attrs["n_predicted_slips"] == 1


def test_stage_group_layout_units_and_frames():
    trial, contacts, frames = rolling_trial(cop_noise_m=0.001, seed=2)
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=20)
    assert isinstance(g, Group)
    n = trial.analog.n_samples
    side = g["left"]
    assert side["cop_ankle"].data.shape == (n, 2) and side["cop_ankle"].unit == "m"
    assert side["cop_ankle"].frame == "ankle_left" and side["cop_ankle"].components == ("x", "y")
    assert side["grf"].data.shape == (n, 3) and side["grf"].unit == "N" and side["grf"].frame == "lab"
    assert side["rcof"].data.shape == (n,) and side["rcof"].unit == "1"
    attrs = side["circle"].attrs
    for key in ("radius_m", "center_m", "rms_m", "n_samples", "radius_ci_m", "center_ci_m",
                "stance_fraction_used", "success", "message"):
        assert key in attrs
    assert np.shape(attrs["center_m"]) == (2,) and np.shape(attrs["center_ci_m"]) == (2, 2)
    # one step only: no bootstrap over steps
    assert np.all(np.isnan(attrs["radius_ci_m"])) and "at least 2" in attrs["message"]
    assert g.attrs["body_weight_source"] == "trial subject mass"
    assert g["circle"].attrs["feet"] == "left+right"
    assert g.attrs["params"]["threshold_bw"] == 0.1


def test_body_weight_estimated_when_mass_unknown():
    trial, contacts, frames = rolling_trial(subject_mass=False)
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0)
    peak = np.nanmax(trial.forceplates[0].force[:, 1])
    assert g.attrs["body_weight_n"] == pytest.approx(peak)
    # the source says what a user can do about it
    assert g.attrs["body_weight_source"] == (
        "estimated: median peak vertical force of 1 clean contacts (no body mass for this trial; "
        "give `slippipe ingest --mass KG` or a participants.tsv)")
    g2 = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=0, body_mass_kg=80.0)
    assert g2.attrs["fn_min_n"] == pytest.approx(0.1 * 80.0 * GRAVITY_M_S2)
    assert estimate_body_weight_n([np.array([1.0, 700.0]), np.array([800.0]), np.array([np.nan, 900.0])]) == 800.0
    assert np.isnan(estimate_body_weight_n([]))


def test_unclean_contact_gives_nan_row_and_no_samples():
    trial, contacts, frames = rolling_trial()
    c = contacts[0]
    dirty = [PlateContact(c.side, c.plate, c.i_on, c.i_off, c.t_on, c.t_off, False, 0, "right toe on the plate")]
    g = compute_kinetics(trial, contacts=dirty, ankle_frames=frames, n_boot=0)
    assert not g["steps"].columns["clean"][0]
    assert np.isnan(g["steps"].columns["peak_rcof"][0])
    assert np.all(np.isnan(g["left/grf"].data)) and np.all(g["left/contact"].data == -1)


def test_missing_ankle_frame_keeps_resultant_rcof():
    trial, contacts, _ = rolling_trial()
    g = compute_kinetics(trial, contacts=contacts, ankle_frames={}, n_boot=0)
    assert np.all(np.isnan(g["left/cop_ankle"].data)) and np.all(np.isnan(g["left/rcof"].data))
    assert np.isfinite(g["steps"].columns["peak_rcof"][0])
    assert "no ankle frame" in g["left/circle"].attrs["message"]


def test_option_errors():
    trial, contacts, frames = rolling_trial()
    with pytest.raises(SlippipeError, match="Did you mean 'left'"):
        compute_kinetics(trial, contacts=contacts, ankle_frames={"lfet": frames["left"]})
    with pytest.raises(SlippipeError, match="threshold_bw"):
        compute_kinetics(trial, contacts=contacts, ankle_frames=frames, threshold_bw=1.5)
    with pytest.raises(SlippipeError, match="fit_window"):
        compute_kinetics(trial, contacts=contacts, ankle_frames=frames, fit_window=(0.5, 0.2))
    with pytest.raises(SlippipeError, match="available_cof"):
        compute_kinetics(trial, contacts=contacts, ankle_frames=frames, available_cof=-0.1)
    with pytest.raises(ShapeError, match="frames_time"):
        compute_kinetics(trial, contacts=contacts, ankle_frames=frames, frames_time=np.arange(5.0))
    bad = Transform("ankle", "world", np.eye(3), np.zeros(3))
    with pytest.raises(FrameError, match="'lab'"):
        compute_kinetics(trial, contacts=contacts, ankle_frames={"left": bad})
    with pytest.raises(ShapeError):
        compute_rcof(np.zeros((3, 4)), fn_min_n=10.0)
    with pytest.raises(SlippipeError, match="fn_min_n"):
        compute_rcof(np.zeros((3, 3)), fn_min_n=0.0)


# ---------------------------------------------------------------------------
# building blocks


def test_resample_transform_interpolates_and_stays_orthonormal():
    ts = np.arange(0.0, 1.0, 0.01)
    ang = 2.0 * ts  # 2 rad/s about z
    c, s = np.cos(ang), np.sin(ang)
    rot = np.zeros((len(ts), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    tf = Transform("ankle", "lab", rot, np.column_stack([ts, np.zeros_like(ts), np.zeros_like(ts)]))
    tf.translation[50] = np.nan
    td = np.arange(0.0, 1.2, 0.001)
    out = resample_transform(tf, time_src=ts, time_dst=td)
    ok = np.isfinite(out.translation[:, 0])
    # NaN next to the missing frame (0.49 < t < 0.51) and after the last frame (0.99 s)
    assert not ok[(td > 0.49) & (td < 0.51)].any() and not ok[td > 0.99 + 1e-9].any()
    assert ok[(td < 0.49)].all()
    np.testing.assert_allclose(out.translation[ok, 0], td[ok], atol=1e-12)
    err = np.einsum("nji,njk->nik", out.rotation[ok], out.rotation[ok]) - np.eye(3)
    assert np.abs(err).max() < 1e-12
    # angle error of chord interpolation: (2 rad/s * 0.01 s)^2 / 8 = 5e-5 rad at most
    got = np.arctan2(out.rotation[ok, 1, 0], out.rotation[ok, 0, 0])
    assert np.abs(np.unwrap(got) - 2.0 * td[ok]).max() < 6e-5


def test_foot_heading_and_cop_ankle_basics():
    rot = rotation_about_y(np.deg2rad(30.0))
    tf = Transform("ankle", "lab", rot, np.array([1.0, 0.1, 0.0]))
    h = foot_heading(tf)
    np.testing.assert_allclose(h, rot[:, 0], atol=1e-15)
    cop = np.array([[1.0 + np.cos(np.deg2rad(30.0)) * 0.1, 0.0, -np.sin(np.deg2rad(30.0)) * 0.1]])
    np.testing.assert_allclose(compute_cop_ankle(cop, tf), [[0.1, -0.1]], atol=1e-15)
    assert normal_force(np.array([[1.0, 2.0, 3.0]]))[0] == 2.0
    with pytest.raises(ShapeError):
        compute_cop_ankle(cop, Transform("ankle", "lab", np.tile(rot, (2, 1, 1)), np.zeros((2, 3))))


def test_stance_function_takes_plain_arrays():
    # the shoe-sensor path: arrays and a transform, no Trial
    n = 200
    t = np.linspace(0.0, 0.6, n)
    s = t / 0.6
    f = np.column_stack([-100.0 * np.sin(2 * np.pi * s), 700.0 * np.sin(np.pi * s) + 1.0, np.zeros(n)])
    cop = np.column_stack([np.linspace(0.0, 0.25, n), np.zeros(n), np.zeros(n)])
    tf = Transform("ankle", "lab", np.eye(3), np.array([0.05, 0.1, 0.0]))
    st = compute_stance_kinetics(t, f, cop, tf, fn_min_n=70.0)
    assert st.n_valid == np.count_nonzero(f[:, 1] >= 70.0)
    np.testing.assert_allclose(st.cop_ankle[st.valid], cop[st.valid, :2] - [0.05, 0.1], atol=1e-15)
    assert st.wa_end == pytest.approx(0.15)
    # here |F_x / F_n| = (200/700) |cos(pi s)| / (1 + 1/(700 sin(pi s))) only falls after the threshold
    # crossing: with the transient rule there is no peak; without it the peak is the first valid sample
    assert np.isnan(st.peak_rcof_x) and np.isnan(st.peak_rcof)
    raw = compute_stance_kinetics(t, f, cop, tf, fn_min_n=70.0, skip_transient=False)
    first = np.flatnonzero(raw.valid)[0]
    assert raw.peak_rcof_x == raw.rcof[first] < -0.25
    assert raw.t_peak_rcof == t[first]


def test_peak_skips_heel_strike_transient():
    # a ratio that starts high at the threshold crossing, falls, then rises to the braking peak
    t = np.linspace(0.0, 0.6, 601)
    fn = np.minimum(6000.0 * t, 700.0) + 1.0
    ratio = np.where(t < 0.02, 0.6 - 25.0 * t, 0.1 + 0.15 * np.sin(np.pi * np.clip((t - 0.02) / 0.1, 0, 1)))
    f = np.column_stack([-ratio * fn, fn, np.zeros_like(t)])
    cop = np.zeros((len(t), 3))
    st = compute_stance_kinetics(t, f, cop, None, fn_min_n=70.0)
    # braking peak 0.25 at t = 0.07 s; the transient (0.6 - 25 t at t ~ 0.012 s, i.e. 0.3) is skipped
    assert st.peak_rcof == pytest.approx(0.25, abs=1e-4) and st.t_peak_rcof == pytest.approx(0.07, abs=1.5e-3)
    raw = compute_stance_kinetics(t, f, cop, None, fn_min_n=70.0, skip_transient=False)
    assert raw.peak_rcof > 0.29
    # without an ankle frame only the resultant is defined
    assert np.all(np.isnan(st.cop_ankle)) and np.isnan(st.heading).all() and np.isnan(st.peak_rcof_x)
    tf = Transform("ankle", "lab", np.eye(3), np.zeros(3))
    st = compute_stance_kinetics(t, f, cop, tf, fn_min_n=70.0)
    assert st.peak_rcof_x == pytest.approx(-0.25, abs=1e-4)


def test_group_round_trips_through_hdf5(tmp_path):
    from slippipe.io.hdf5 import read_group, write_trial_file

    trial, contacts, frames = rolling_trial(cop_noise_m=0.001, seed=1)
    g = compute_kinetics(trial, contacts=contacts, ankle_frames=frames, n_boot=10, available_cof=0.5)
    path = write_trial_file(tmp_path / "t.h5", {"kinetics": g}, root_attrs={"trial_id": "synthetic"})
    back = read_group(path, "kinetics")
    np.testing.assert_array_equal(back["left/cop_ankle"].data, g["left/cop_ankle"].data)
    assert back["left/cop_ankle"].frame == "ankle_left" and back["left/cop_ankle"].unit == "m"
    attrs = back["left/circle"].attrs
    assert attrs["radius_m"] == g["left/circle"].attrs["radius_m"]
    np.testing.assert_array_equal(attrs["center_m"], g["left/circle"].attrs["center_m"])
    assert list(back["steps"].columns["side"]) == ["left"]
    assert back.attrs["params"]["available_cof"] == 0.5


# ---------------------------------------------------------------------------
# real public walking trials

REAL_TRIALS = (
    "btkdata/PiG_Motion-FlatFoot-Full.c3d",
    "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d",
    "biomechzoo/HC002D06.c3d",
    "btkdata/PiG_Motion3_FF.c3d",
    "btkdata/FunctionalWalk.c3d",
    "c3dorg/PlugInC3D.c3d",
)  # Plug-in Gait markers (with heel markers) and force plates; c3dorg/gait-pig.c3d has no LHEE/RHEE


@pytest.fixture(scope="module")
def real_results():
    if not DATA.is_dir():
        pytest.skip(f"public test data not found at {DATA}")
    from slippipe.frames import to_local
    from slippipe.gait.events import assign_plate_contacts
    from slippipe.gait.kinetics import shank_frames
    from slippipe.gait.sagittal import compute_sagittal
    from slippipe.io.c3d import read_trial

    out = {}
    for name in REAL_TRIALS:
        path = DATA / name
        if not path.exists():
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            trial = read_trial(path)
            sag = compute_sagittal(trial)  # filtered markers and joint centres (slippipe.gait.sagittal)
            pts = sag.points
            contacts = assign_plate_contacts(trial)
            foot = {s: foot_frames(pts[f"{s}_ankle"], pts[f"{s}_heel"], pts[f"{s}_toe"]) for s in ("left", "right")}
            shank = {s: shank_frames(pts[f"{s}_ankle"], pts[f"{s}_knee"], pts[f"{s}_heel"], pts[f"{s}_toe"])
                     for s in ("left", "right")}
            g_foot = compute_kinetics(trial, contacts=contacts, ankle_frames=foot, n_boot=50)
            g_shank = compute_kinetics(trial, contacts=contacts, ankle_frames=shank, n_boot=50, fit_window=(0.0, 0.8))
        heel = {}
        for kind, frames in (("foot", foot), ("shank", shank)):
            for s in ("left", "right"):
                heel[kind, s] = np.nanmedian(to_local(frames[s], pts[f"{s}_heel"])[:, :2], axis=0)
        out[name] = {"foot": g_foot, "shank": g_shank, "warnings": caught, "heel": heel}
    if not out:
        pytest.skip("none of the real walking trials is present")
    return out


def _fits(results, kind):
    for name, r in results.items():
        g = r[kind]
        for side in ("left", "right"):
            a = g[f"{side}/circle"].attrs
            if a["n_clean_contacts"]:
                yield name, side, a, g[f"{side}/cop_ankle"].data, r["heel"][kind, side]


def _print_table(results, kind):
    print(f"\n{kind}-frame circle fits (paper Fig. 4a: R = 0.22 m, centre (0.015, 0.096) m)")
    for name, side, a, _, _ in _fits(results, kind):
        ci = a["radius_ci_m"]
        print(f"  {name:46s} {side:5s} R={a['radius_m']:.3f} m  c=({a['center_m'][0]:+.3f}, {a['center_m'][1]:+.3f}) m"
              f"  rms={1000 * a['rms_m']:.1f} mm  arc={np.degrees(a['arc_span_rad']):.0f} deg  n={a['n_samples']}"
              f"  steps={a['n_steps']}  CI=[{ci[0]:.3f}, {ci[1]:.3f}]  well_conditioned={a['well_conditioned']}")


@pytest.mark.parametrize("kind", ["foot", "shank"])
def test_real_walking_circle_fits(real_results, kind):
    # Issue criterion: radius 0.1-0.6 m, centre above the sole and in front of the heel. It is checked on
    # every per-foot fit that is well conditioned (arc >= 30 deg, >= 20 samples); the others must have
    # been flagged with a SlippipeWarning that carries no fit-dependent number (it becomes a problem line),
    # and a flat one (arc < 5 deg) stores NaN, never a radius of kilometres. In the foot-fixed frame the COP of a real foot runs mostly
    # along the flat sole (9 of 10 feet: arcs of 2-27 deg, radii 0.37-5.3 m), so most foot-frame fits are
    # flagged; the shank-based roll-over frame (heel contact to ~opposite heel contact = 80 % of stance)
    # gives well-conditioned arcs for 6 of 10 feet (R 0.20-0.31 m).
    _print_table(real_results, kind)
    n_well = 0
    for name, side, a, cop, heel in _fits(real_results, kind):
        assert a["success"] == 1, (name, side, a["message"])
        assert a["conditioning"] in ("well_conditioned", "poorly_conditioned", "flat"), (name, side)
        if a["conditioning"] == "flat":
            assert np.isnan(a["radius_m"]) and np.all(np.isnan(a["center_m"])), (name, side)
            assert np.all(np.isnan(a["radius_ci_m"])) and a["reason"].startswith("flat ("), (name, side)
        else:
            assert 0.05 < a["radius_m"] < 50.0, (name, side, a["radius_m"])
        ok = np.all(np.isfinite(cop), axis=1)
        # the COP path runs below the ankle (sole 2-13 cm below the ankle centre; in the shank frame it rises
        # towards push-off as the shank leans forward, hence the lower decile) and along the foot
        assert -0.13 < np.percentile(cop[ok, 1], 10) < -0.02, (name, side)
        assert np.ptp(cop[ok, 0]) > 0.1, (name, side)
        if a["well_conditioned"]:
            n_well += 1
            assert 0.1 <= a["radius_m"] <= 0.6, (name, side, a["radius_m"])
            assert a["center_m"][1] > np.max(cop[ok, 1]), (name, side)  # above the sole
            assert a["center_m"][0] > heel[0], (name, side)  # in front of the heel marker
        else:
            msgs = [str(w.message) for w in real_results[name]["warnings"] if issubclass(w.category, SlippipeWarning)]
            assert any(a["reason"] in m for m in msgs), (name, side, a["reason"])
            assert not [m for m in msgs if "circle fit" in m and re.search(r"\d\.\d", m)], msgs
    # not vacuous: measured 1 (foot) and 6 (shank) well-conditioned per-foot fits over these trials
    assert n_well >= (1 if kind == "foot" else 5)


def test_real_walking_peak_rcof_in_normal_range(real_results):
    print("\npeak RCOF in weight acceptance (first 25 % of stance), mean RCOF over stance")
    n = 0
    for name, r in real_results.items():
        steps = r["foot"]["steps"].columns
        # numpy RuntimeWarnings (division, NaN means) must never appear
        assert not [w for w in r["warnings"] if issubclass(w.category, RuntimeWarning)]
        for i in np.flatnonzero(steps["clean"]):
            n += 1
            dt = steps["t_peak_rcof"][i] - steps["t_strike"][i]
            print(f"  {name:46s} {steps['side'][i]:5s} peak={steps['peak_rcof'][i]:.3f} at {1000 * dt:.0f} ms "
                  f"(sagittal {steps['peak_rcof_x'][i]:+.3f})  mean={steps['mean_rcof'][i]:.3f}")
            # issue criterion for normal walking
            assert 0.05 <= steps["peak_rcof"][i] <= 0.35, (name, i)
            assert 0.0 < dt <= 0.25 * (steps["t_off"][i] - steps["t_strike"][i])
            assert steps["mean_rcof"][i] < steps["peak_rcof"][i]
            assert abs(steps["peak_rcof_x"][i]) <= steps["peak_rcof"][i] + 1e-12
        # the resultant RCOF does not depend on the frame; the signed sagittal one only through the heading
        # (foot axis vs shank-based x axis, a few degrees apart in yaw: cos 5 deg = 0.996)
        np.testing.assert_array_equal(r["shank"]["steps"].columns["peak_rcof"], steps["peak_rcof"])
        np.testing.assert_allclose(r["shank"]["steps"].columns["peak_rcof_x"], steps["peak_rcof_x"], atol=0.01)
    assert n >= 5
