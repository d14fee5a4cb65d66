"""Hip range-of-motion calibration: functional hip centres fixed in the pelvis-marker frame (slippipe.gait.static).

Injected truths: synthetic calibration trials whose thighs rotate rigidly about known hip centres, with the
pelvis markers statically misplaced (as skin offsets are) and 0.5 mm marker noise; the simulated
``task-hiprom`` trials of ``raw/sub-sim0*`` against their ``*_rom-truth.json``; and the slip trial's q1..q7
against its truth with and without the session's calibration.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.gait.sagittal import (
    KinematicsParameterError,
    KinematicsParams,
    Sagittal,
    compute_sagittal,
    hip_joint_centres,
    q_from_segment_angles,
)
from slippipe.gait.static import (
    Calibration,
    HipCalibration,
    compute_hip_calibration,
    compute_static_calibration,
    find_hip_rom_trial,
    hip_rom_name_reason,
    is_hip_rom_trial,
    is_static_trial,
)
from slippipe.methods.filtering import FilterParams
from tests.test_kinematics import make_trial

REPO = Path(__file__).resolve().parents[1]
RAW = REPO / "raw"
RATE = 100.0
L_THIGH = 0.43
# ISB pelvis frame of the *true* marker places: origin mid-ASIS, PW 0.24 m, PD 0.16 m
PW, PD = 0.24, 0.16


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def session_markers(flex, abd=None, *, hip_local=None, asis_offset=(0.004, 0.0, 0.0), psis_offset=(0.0, 0.003, 0.0),
                    travel_m_per_frame=0.0, tilt=np.radians(-10.0), noise_m=0.0005, seed=0, medial=False):
    """Plug-in Gait markers of a trial whose thighs rotate rigidly about known hip centres.

    The pelvis frame of the true marker places is the lab's translated to ``(1 + travel * i, 0.95, 0)`` and
    tilted about z by ``tilt``. ``hip_local`` gives each hip in that frame (default: the Harrington regression of
    the true places shifted 5 mm anterior and 3 mm inferior, so that the regression is not the answer). The
    thigh's pose relative to the pelvis is Rz(flexion) Rx(abduction); the knee marker sits 0.057 m lateral of
    the knee centre, the shank hangs in line with the thigh. Then the ASIS markers are moved by ``asis_offset``
    and the PSIS markers by ``psis_offset`` (m, pelvis frame, static: skin offsets), and white noise is added.

    Returns
    -------
    markers : dict of str to ndarray (n, 3), m, lab
    truth : dict
        ``"hip_marker_frame"``: each hip in the pelvis frame of the *misplaced* markers (what a calibration must
        find), ``"thigh_beta"``: the sagittal thigh angles (rad), ``"pelvis_beta"``.
    """
    n = flex["left"].size
    rng = np.random.default_rng(seed)
    origin = np.stack([1.0 + travel_m_per_frame * np.arange(n), np.full(n, 0.95), np.zeros(n)], axis=1)
    A = _rz(np.full(n, tilt))  # columns: pelvis axes in the lab
    to_lab = lambda loc: origin + np.einsum("nij,nj->ni", A, np.broadcast_to(loc, (n, 3))) if np.ndim(loc) == 1 \
        else origin + np.einsum("nij,nj->ni", A, loc)  # noqa: E731
    ref = {"LASI": np.array([0.0, 0.0, -PW / 2]), "RASI": np.array([0.0, 0.0, PW / 2]),
           "LPSI": np.array([-PD, 0.0, -0.045]), "RPSI": np.array([-PD, 0.0, 0.045])}
    if hip_local is None:
        reg = hip_joint_centres(ref["LASI"][None], ref["RASI"][None], (0.5 * (ref["LPSI"] + ref["RPSI"]))[None])
        hip_local = {s: reg[s][0] + np.array([0.005, -0.003, 0.0]) for s in ("left", "right")}
    m = {}
    for k, v in ref.items():
        m[k] = to_lab(v + np.asarray(asis_offset if "ASI" in k else psis_offset))
    abd = abd or {s: np.zeros(n) for s in ("left", "right")}
    thigh_beta = {}
    for side, P, sz in (("left", "L", -1.0), ("right", "R", 1.0)):
        R = _rz(flex[side]) @ _rx(-sz * abd[side])  # abduction moves the knee laterally
        rot = lambda v: np.einsum("nij,j->ni", R, np.asarray(v, dtype=float))  # noqa: E731
        h = hip_local[side]
        knee = h + rot([0.0, -L_THIGH, 0.0])
        m[f"{P}KNE"] = to_lab(h + rot([0.0, -L_THIGH, sz * 0.057]))
        if medial:
            m[f"{P}KNM"] = to_lab(h + rot([0.0, -L_THIGH, -sz * 0.043]))
        m[f"{P}ANK"] = to_lab(h + rot([0.0, -2 * L_THIGH, sz * 0.042]))
        m[f"{P}HEE"] = to_lab(h + rot([-0.06, -2 * L_THIGH - 0.05, 0.0]))
        m[f"{P}TOE"] = to_lab(h + rot([0.14, -2 * L_THIGH - 0.05, 0.0]))
        d = to_lab(h) - to_lab(knee)  # distal -> proximal
        thigh_beta[side] = np.arctan2(-d[:, 0], d[:, 1])
    m["C7"] = to_lab(np.array([-0.10, 0.50, 0.0]))
    m["CLAV"] = to_lab(np.array([0.06, 0.45, 0.0]))
    # the truth a calibration must find: each hip in the frame of the misplaced markers
    la, ra = m["LASI"], m["RASI"]
    post = 0.5 * (m["LPSI"] + m["RPSI"])
    z = (ra - la) / np.linalg.norm(ra - la, axis=1, keepdims=True)
    o = 0.5 * (la + ra)
    x = (o - post) - np.sum((o - post) * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    axes = np.stack([x, np.cross(z, x), z], axis=-1)
    hm = {s: np.einsum("nji,nj->ni", axes, to_lab(hip_local[s]) - o)[0] for s in ("left", "right")}
    for k in m:
        m[k] = m[k] + rng.normal(0.0, noise_m, m[k].shape)
    return m, {"hip_marker_frame": hm, "thigh_beta": thigh_beta, "pelvis_beta": np.full(n, tilt)}


def rom_flexion(n, lo_deg=-20.0, hi_deg=60.0, period_s=2.0):
    """Both thighs swinging between lo and hi (deg) in antiphase, rad."""
    t = np.arange(n) / RATE
    mid, amp = np.radians(0.5 * (hi_deg + lo_deg)), np.radians(0.5 * (hi_deg - lo_deg))
    return {"left": mid + amp * np.sin(2 * np.pi * t / period_s),
            "right": mid + amp * np.sin(2 * np.pi * t / period_s + np.pi)}


def _rom_trial(n=1200, *, trial_id="sub-01_ses-01_task-hiprom_run-01", **kw):
    flex = kw.pop("flex", None) or rom_flexion(n)
    m, truth = session_markers(flex, **kw)
    return make_trial(m, trial_id=trial_id), truth


# ----------------------------------------------------------------------------------------------
# recognising the trial
# ----------------------------------------------------------------------------------------------
def test_hip_rom_trial_names():
    for name in ("sub-01_ses-01_task-hiprom_run-01", "S01_hipROM.c3d", "S01_ROM02.c3d", "functional_hip_01",
                 "P3 Star Arc.c3d", "SCoRE01", "sub-02_task-functional_run-01"):
        assert hip_rom_name_reason(name), name
    for name in ("FunctionalWalk.c3d", "sub-01_task-walk_run-01", "start_trial", "romberg", "S01_static",
                 "sub-star01_ses-01_task-walk_run-01", "room_gait_02"):
        assert not hip_rom_name_reason(name), name
    # a static trial is not a range-of-motion one, and a ROM named "cal..." is not taken as the static trial
    rom, _ = _rom_trial(200, trial_id="S01_hipcal")
    assert not is_static_trial(rom)[0]


def test_hip_rom_trial_by_data():
    rom, _ = _rom_trial(600, trial_id="trial12")
    ok, why = is_hip_rom_trial(rom)
    assert ok and why.startswith("data"), why
    import re

    assert 75 <= float(re.search(r"through (\d+) deg", why).group(1)) <= 81, why  # 80 deg, the 6 Hz filter trims peaks
    still, _ = _rom_trial(300, trial_id="trial13", flex={s: np.zeros(300) for s in ("left", "right")})
    assert not is_hip_rom_trial(still)[0]  # standing: no arc
    walk, _ = _rom_trial(300, trial_id="trial14", travel_m_per_frame=0.012)
    ok, why = is_hip_rom_trial(walk)
    assert not ok and "travels" in why
    t, why = find_hip_rom_trial([walk, still, rom])
    assert t is rom, why


# ----------------------------------------------------------------------------------------------
# the fit: injected truths
# ----------------------------------------------------------------------------------------------
def test_functional_centre_recovered_from_a_synthetic_rom_trial():
    """Thighs swinging -20..+60 deg about known centres, pelvis markers misplaced by 3-4 mm, 0.5 mm noise.

    Tolerance 0.5 mm on the sagittal position: the centre is a least-squares fit over 1200 frames, its standard
    error about 0.05 mm (reported, and checked to cover the error); 0.5 mm is the marker noise itself. The
    regression, blind to the misplacement, is several mm off.
    """
    rom, truth = _rom_trial()
    hip = compute_hip_calibration(rom)
    assert hip.success, hip.message
    for i, side in enumerate(("left", "right")):
        rec = hip.sides[side]
        assert rec["used"] == "calibrated", rec
        c = np.asarray(hip.centre_pelvis_m[i])
        err = c[:2] - truth["hip_marker_frame"][side][:2]
        assert np.all(np.abs(err) < 0.0005), err
        assert np.linalg.norm(err) <= 4 * rec["se_m"] + 1e-4, (err, rec["se_m"])
        assert rec["lateral"] == "regression" and c[2] == pytest.approx(rec["regression_centre_pelvis_m"][2])
        reg_err = np.asarray(rec["regression_centre_pelvis_m"][:2]) - truth["hip_marker_frame"][side][:2]
        assert np.linalg.norm(reg_err) > 0.004, reg_err  # 5 mm anterior + the markers' 4 / 3 mm
        assert np.degrees(rec["arc_rad"]) == pytest.approx(80.0, abs=2.0)
        assert rec["rms_m"] < 0.0005
        assert rec["radius_m"] == pytest.approx(np.hypot(L_THIGH, 0.057), abs=0.001)  # the knee marker's
    # the same with medial knee markers (the mid-knee is the rigid point)
    rom_m, truth_m = _rom_trial(medial=True, seed=3)
    hip_m = compute_hip_calibration(rom_m)
    for i, side in enumerate(("left", "right")):
        assert np.all(np.abs(np.asarray(hip_m.centre_pelvis_m[i])[:2] - truth_m["hip_marker_frame"][side][:2])
                      < 0.0005)


def test_star_arc_gives_the_lateral_position_too():
    """Flexion and +-25 deg abduction (a star arc): the lateral position is fitted, 3-D error < 1 mm."""
    n = 1500
    t = np.arange(n) / RATE
    flex = rom_flexion(n, -15.0, 45.0)
    abd = {"left": np.radians(12.5) + np.radians(12.5) * np.sin(2 * np.pi * t / 1.3),
           "right": np.radians(12.5) + np.radians(12.5) * np.sin(2 * np.pi * t / 1.3 + 1.0)}
    base = hip_joint_centres(np.array([[0.0, 0, -PW / 2]]), np.array([[0.0, 0, PW / 2]]), np.array([[-PD, 0, 0]]))
    hip_local = {s: base[s][0] + np.array([0.004, -0.002, sz * 0.008]) for s, sz in (("left", -1), ("right", 1))}
    rom, truth = _rom_trial(n, flex=flex, abd=abd, hip_local=hip_local, seed=5)
    hip = compute_hip_calibration(rom)
    for i, side in enumerate(("left", "right")):
        rec = hip.sides[side]
        assert rec["used"] == "calibrated" and rec["lateral"] == "fitted", rec
        err = np.asarray(hip.centre_pelvis_m[i]) - truth["hip_marker_frame"][side]
        assert np.linalg.norm(err) < 0.001, err
        # the regression's lateral position is 8 mm off here
        assert abs(rec["regression_centre_pelvis_m"][2] - truth["hip_marker_frame"][side][2]) > 0.006


def test_refused_on_a_walk_range_and_on_a_walk():
    """A walk's range (-10..+30 deg) does not determine the centre along the thigh: refused, the regression kept."""
    rom, _ = _rom_trial(flex=rom_flexion(1200, -10.0, 30.0))
    hip = compute_hip_calibration(rom, source="S01_hipROM.c3d")
    assert not hip.success
    for side in ("left", "right"):
        assert hip.sides[side]["used"].startswith("refused: thigh arc 40.") and "too small a range" in \
            hip.sides[side]["used"], hip.sides[side]
    kp = Calibration.from_hip(hip).apply(KinematicsParams(filter=FilterParams(cutoff_hz=None)))
    assert kp.hip_centre == "harrington" and kp.hip_calibration["success"] is False
    assert kp.hip_calibration["source"] == "S01_hipROM.c3d"
    # the refusal is recorded in /kinematics, and the regression is used
    sag = compute_sagittal(rom, params=kp)
    g = sag.to_group()
    assert g.attrs["params"]["kinematics"]["hip_calibration"]["sides"]["left"]["used"].startswith("refused")
    assert g.attrs["info"]["hip_centre"]["method"] == "harrington"
    assert g.attrs["info"]["hip_centre"]["calibration"]["success"] is False
    reg = compute_sagittal(rom, params=KinematicsParams(filter=FilterParams(cutoff_hz=None)))
    assert np.array_equal(sag.points["left_hip"], reg.points["left_hip"], equal_nan=True)
    # a walk is not a calibration trial, whatever its name
    walk, _ = _rom_trial(300, travel_m_per_frame=0.012)
    hip_w = compute_hip_calibration(walk)
    assert not hip_w.success and "travels" in hip_w.message
    # a centre implausibly far from the regression (40 mm) is refused
    base = hip_joint_centres(np.array([[0.0, 0, -PW / 2]]), np.array([[0.0, 0, PW / 2]]), np.array([[-PD, 0, 0]]))
    far = {s: base[s][0] + np.array([0.040, 0.0, 0.0]) for s in ("left", "right")}
    rom_far, _ = _rom_trial(hip_local=far)
    hip_f = compute_hip_calibration(rom_far)
    assert all("from the regression's" in hip_f.sides[s]["used"] for s in ("left", "right")), hip_f.message
    # markers that move on the thigh (5 mm of noise, soft tissue) fail the residual check
    rom_n, _ = _rom_trial(noise_m=0.006, seed=9)
    hip_n = compute_hip_calibration(rom_n, params=KinematicsParams(filter=FilterParams(cutoff_hz=None)))
    assert all("RMS residual" in hip_n.sides[s]["used"] for s in ("left", "right")), hip_n.message


# ----------------------------------------------------------------------------------------------
# applied to the session's walks
# ----------------------------------------------------------------------------------------------
def test_calibration_applied_across_the_session(tmp_path):
    """The centres of the ROM trial, fixed in the pelvis-marker frame, make a walk's thigh angles right."""
    rom, _ = _rom_trial(seed=11)
    hip = compute_hip_calibration(rom, source="raw/sub-01/ses-01/motion/sub-01_ses-01_task-hiprom_run-01.c3d",
                                  reason="BIDS task 'hiprom'")
    n = 200
    t = np.arange(n) / RATE
    flex = {"left": np.radians(10 + 25 * np.sin(2 * np.pi * t)), "right": np.radians(10 - 25 * np.sin(2 * np.pi * t))}
    m, truth = session_markers(flex, travel_m_per_frame=0.012, seed=12)  # the same misplaced pelvis markers
    walk = make_trial(m, trial_id="sub-01_ses-01_task-walk_run-01")
    nofilter = KinematicsParams(filter=FilterParams(cutoff_hz=None))
    kp = Calibration.from_hip(hip).apply(nofilter)
    assert kp.hip_centre == "calibrated" and kp.calibration_source == ""  # no static trial: no foot offsets
    sag_c = compute_sagittal(walk, params=kp)
    sag_r = compute_sagittal(walk, params=nofilter)
    for side in ("left", "right"):
        err_c = np.degrees(sag_c.angles[f"{side}_thigh"] - truth["thigh_beta"][side])
        err_r = np.degrees(sag_r.angles[f"{side}_thigh"] - truth["thigh_beta"][side])
        # 0.5 mm noise on a 0.43 m thigh: 0.1 deg per frame; the regression's error (5 mm anterior, 3 mm inferior
        # and the misplaced markers') tilts the thigh by about 0.3-0.4 deg on this arc
        assert abs(np.mean(err_c)) < 0.03 and np.sqrt(np.mean(err_c ** 2)) < 0.15, (np.mean(err_c), side)
        assert abs(np.mean(err_r)) > 0.25, np.mean(err_r)
    # what /kinematics records: the method, the file, the figures; and it reads back
    g = sag_c.to_group()
    params = g.attrs["params"]["kinematics"]
    assert params["hip_centre"] == "calibrated" and params["hip_calibration"]["source"].endswith("hiprom_run-01.c3d")
    assert params["hip_calibration"]["sides"]["left"]["used"] == "calibrated"
    assert "se_m" in params["hip_calibration"]["sides"]["right"]
    assert g.attrs["info"]["hip_centre"]["method"] == "calibrated"
    assert g["joint_centres"].attrs["hip"].startswith("calibrated")
    back = Sagittal.from_group(g)
    assert back.params.hip_centre_pelvis_m == kp.hip_centre_pelvis_m
    # the /calibration group round trip, and a static trial's offsets together with the hip centres
    cal = Calibration.from_hip(hip)
    again = Calibration.from_group(cal.to_group())
    assert again.hip.centre_pelvis_m == hip.centre_pelvis_m and not again.has_static
    assert HipCalibration.from_attrs(hip.to_attrs()) == hip
    beta0 = {s: np.zeros(30) for s in ("left", "right")}
    still, _ = session_markers(beta0, seed=13, noise_m=0.0)
    static = compute_static_calibration(make_trial(still, trial_id="S01_static"), params=nofilter).with_hip(hip)
    both = static.apply(nofilter)
    assert both.hip_centre == "calibrated" and both.calibration_source == "S01_static"
    with pytest.raises(KinematicsParameterError, match="hip_centre_pelvis_m"):
        KinematicsParams(hip_centre="calibrated")


def test_default_without_calibration_trial_is_unchanged():
    """No calibration trial: the parameters' attributes are those of before (golden summaries unchanged)."""
    attrs = KinematicsParams().to_attrs()
    assert attrs["hip_centre"] == "harrington" and "hip_calibration" not in attrs
    assert "hip_centre_pelvis_m" not in attrs
    assert attrs["hip_joint_centre"] == "Harrington et al. 2007 (PW, PD regression)"


# ----------------------------------------------------------------------------------------------
# the simulated sessions (raw/sub-sim0*)
# ----------------------------------------------------------------------------------------------
ROMS = sorted(RAW.glob("sub-sim*/ses-01/motion/*_task-hiprom_*_rom-truth.json"))
needs_roms = pytest.mark.skipif(not ROMS, reason="no simulated hip calibration trials in raw/ "
                                                  "(run tools/make_sim_trials.py)")


def _read(path: Path):
    from slippipe.io.c3d import read_trial

    return read_trial(path, trial_id=path.name.split("_tracksys")[0])


@needs_roms
@pytest.mark.parametrize("truth_path", ROMS, ids=lambda p: p.name.split("_task")[0])
def test_simulated_rom_trial_recovers_its_truth(truth_path):
    """The committed task-hiprom trials: centres within 1 mm (sagittal) of the truth; the regression 3-5 mm off.

    1 mm: the 0.5 mm marker noise reaches the knee through the pelvis frame (0.16 m ASIS-PSIS lever, 0.44 m to
    the knee) and the 6 Hz filter trims the arc (0.15 mm noise-free); measured 0.2-0.7 mm, within 4 reported
    standard errors. In the walk, 1 mm of hip error is 0.13 deg of thigh angle.
    """
    truth = json.loads(truth_path.read_text())
    trial = _read(truth_path.parent / truth["files"]["c3d"])
    hip = compute_hip_calibration(trial)
    assert hip.success, hip.message
    for i, side in enumerate(("left", "right")):
        true_c = np.asarray(truth["hip_centre_pelvis_m"][side])
        err = np.asarray(hip.centre_pelvis_m[i])[:2] - true_c[:2]
        assert np.linalg.norm(err) < 0.001, (side, err)
        assert np.linalg.norm(err) < 4 * hip.sides[side]["se_m"] + 0.00015, (side, err, hip.sides[side]["se_m"])
        reg = np.asarray(hip.sides[side]["regression_centre_pelvis_m"])[:2] - true_c[:2]
        print(truth_path.name.split("_task")[0], side, "sagittal error (mm): calibrated", np.round(err * 1e3, 2),
              "regression", np.round(reg * 1e3, 2))
        if truth_path.name.startswith("sub-sim02"):
            # the bias of issue 14 (measured 2026-12-15: 4.8 / 3.6 mm, the calibration 0.6 / 0.5 mm); sub-sim01's
            # skin offsets happen to give the regression 1.1 / 1.0 mm (the calibration 0.3 / 0.7 mm)
            assert np.linalg.norm(reg) > 0.003, (side, reg)
            assert np.linalg.norm(err) < 0.25 * np.linalg.norm(reg), (side, err, reg)

@needs_roms
def test_simulated_rom_has_the_walks_skin_offsets(tmp_path):
    """The calibration trial's layout is the walk's (same seed); another seed is refused against the walk's truth."""
    from slippipe.simulate.calibration import write_hip_rom_trial

    walk_truth = next((RAW / "sub-sim02").rglob("*_task-sliprecovery_*_truth.json"))
    seed = json.loads(walk_truth.read_text())["options"]["seed"]
    out = write_hip_rom_trial(tmp_path, subject="sim02", walk_seed=seed, seed=2402, walk_truth=walk_truth)
    committed = next((RAW / "sub-sim02").rglob("*_task-hiprom_*_tracksys-vicon_motion.c3d"))
    assert out["c3d"].read_bytes() == committed.read_bytes()  # the committed file is what the generator writes
    assert out["c3d"].stat().st_size < 1_000_000
    with pytest.raises(ValueError, match="marker layout differs"):
        write_hip_rom_trial(tmp_path / "x", subject="sim02", walk_seed=seed + 1, seed=2402, walk_truth=walk_truth)


@needs_roms
def test_slip_trial_q_with_and_without_the_session_calibration():
    """sub-sim02 (slip recovery): q1..q7 RMSE < 1 deg on every joint with the session's hip calibration (issue 14).

    The ingest's kinematics (residual-analysis filter) through the library, with the truth's stance side (the
    ingest's own stance labelling is checked in test_truth_regression.py). Without the calibration the
    regression hip centre's bias (skin offsets of the pelvis markers) gives q3 and q4 above 1 deg: measured
    2026-12-15, q1..q7 0.33 1.01 1.17 1.17 1.05 0.65 0.57 deg without, 0.33 0.51 0.28 0.30 0.56 0.65 0.57 with.
    """
    stem = "sub-sim02_ses-01_task-sliprecovery_run-01"
    motion = RAW / "sub-sim02" / "ses-01" / "motion"
    truth = json.loads((motion / f"{stem}_truth.json").read_text())
    walk = _read(motion / f"{stem}_tracksys-vicon_motion.c3d")
    rom = _read(next(motion.glob("*_task-hiprom_*_tracksys-vicon_motion.c3d")))
    kp = KinematicsParams(filter=FilterParams(cutoff_hz="residual"))
    hip = compute_hip_calibration(rom, params=kp)
    stance = np.array(truth["frames"]["stance_side"])
    tq = np.array(truth["frames"]["q_rad"])
    rmse = {}
    for name, params in (("regression", kp), ("calibrated", Calibration.from_hip(hip).apply(kp))):
        sag = compute_sagittal(walk, params=params)
        q = q_from_segment_angles(sag.angles, stance)
        ok = np.all(np.isfinite(q), axis=1)
        assert ok.sum() > 0.8 * ok.size
        rmse[name] = np.degrees(np.sqrt(np.mean((q[ok] - tq[ok]) ** 2, axis=0)))
    print("q1..q7 RMSE deg, regression:", np.round(rmse["regression"], 2), "calibrated:", np.round(rmse["calibrated"], 2))
    assert np.all(rmse["calibrated"] < 1.0), rmse["calibrated"]
    assert rmse["regression"][2] > 1.0 and rmse["regression"][3] > 1.0, rmse["regression"]  # the miss it removes
    assert np.all(rmse["calibrated"][1:5] < rmse["regression"][1:5] - 0.3)


# ----------------------------------------------------------------------------------------------
# real trials: the public data has no functional calibration trial; walks are refused
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("rel, why", [
    ("btkdata/FunctionalWalk.c3d", "travels"),  # a walk despite its name (BTKData sample)
    ("gaitkit/vanderzee_p10_trial3.c3d", "too small a range"),  # split-belt treadmill: no travel, 42 / 50 deg
])
def test_public_walks_are_refused_as_calibration_trials(rel, why):
    import warnings

    trial = read_public_trial(rel)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the calibration's notes about a walk are not under test here
        assert not hip_rom_name_reason(rel)
        assert not is_hip_rom_trial(trial)[0]
        hip = compute_hip_calibration(trial)
    assert not hip.success and why in hip.message, hip.message


@needs_roms
def test_session_discovery_applies_the_calibration_to_the_walk(tmp_path):
    """The batch's session discovery (slippipe.runner.session_calibrations) finds task-hiprom and calibrates the walk.

    The runner calls :func:`compute_hip_calibration` for the session's hip range-of-motion trial.
    """
    import shutil

    from slippipe.io.paths import unique_trial_ids
    from slippipe.runner import session_calibrations

    src = RAW / "sub-sim02" / "ses-01" / "motion"
    dst = tmp_path / "sub-sim02" / "ses-01" / "motion"
    dst.mkdir(parents=True)
    for f in src.glob("*_tracksys-vicon_motion.c3d"):
        shutil.copy2(f, dst / f.name)
    paths = sorted(dst.glob("*.c3d"))
    cals = session_calibrations(unique_trial_ids(paths))
    walk = next(str(p) for p in paths if "sliprecovery" in p.name)
    assert walk in cals, sorted(cals)
    cal = cals[walk].calibration
    assert cal is not None and cal.hip is not None and cal.hip.success, cals[walk]
    assert "task-hiprom" in cal.hip.source
    kp = cal.apply(KinematicsParams())
    assert kp.hip_centre == "calibrated"
