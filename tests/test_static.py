"""Static calibration trials (slippipe.gait.static)."""

import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_PUBLIC, read_public_trial

from slippipe.errors import SlippipeWarning
from slippipe.gait.sagittal import KinematicsParams, compute_sagittal
from slippipe.gait.static import (
    Calibration,
    compute_static_calibration,
    find_static_trial,
    is_static_trial,
)
from slippipe.io.hdf5 import read_group, write_trial_file
from slippipe.methods.filtering import FilterParams
from tests.test_kinematics import build_markers, make_trial, random_betas

# (static trial, walks of the same session)
SESSIONS = [("btkdata/PiG_Calibration-FlatFoot-Full.c3d", ["btkdata/PiG_Motion-FlatFoot-Full.c3d"]),
            ("biomechzoo/HC002D02.c3d", ["biomechzoo/HC002D06.c3d", "biomechzoo/HC002D25.c3d"])]


def _standing(n=30, *, trial_id="synthetic"):
    """Zero segment angles, the pelvis gliding 0.012 m per frame (build_markers): a walk by its data."""
    beta = {k: np.zeros(n) for k in random_betas(n)}
    return make_trial(build_markers(beta), trial_id=trial_id), beta


def test_is_static_by_name_bids_and_data():
    walk, _ = _standing(trial_id="sub-01_ses-01_task-walk_run-01")
    assert not is_static_trial(walk)[0]  # a walk by its BIDS task, although the synthetic poses move 0.35 m
    for name in ("sub-01_task-static_run-01", "S01_Static", "PiG_Calibration-FlatFoot-Full", "cal02", "standing"):
        ok, why = is_static_trial(_standing(trial_id=name)[0])
        assert ok, (name, why)
    # by data: a trial that does not travel or step
    beta = {k: np.zeros(20) for k in random_betas(20)}
    still = {k: np.repeat(v[:1], 20, axis=0) for k, v in build_markers(beta).items()}
    ok, why = is_static_trial(make_trial(still, trial_id="trial07"))
    assert ok and why.startswith("data")
    assert not is_static_trial(make_trial(build_markers(random_betas(40)), trial_id="trial08"))[0]  # travels 0.47 m
    t, why = find_static_trial([make_trial(build_markers(random_betas(40)), trial_id="trial08"),
                                make_trial(still, trial_id="trial07")])
    assert t.trial_id == "trial07"


def test_foot_offset_analytic():
    """Feet pitched toes-down by 6 and 9 degrees in standing: the offsets are +6 and +9 degrees, and a walk's
    foot angle is its heel-toe pitch plus the offset."""
    n = 20
    beta = {k: np.zeros(n) for k in random_betas(n)}
    beta["left_foot"][:] = np.radians(-6.0)
    beta["right_foot"][:] = np.radians(-9.0)
    still = {k: np.repeat(v[:1], n, axis=0) for k, v in build_markers(beta).items()}
    cal = compute_static_calibration(make_trial(still, trial_id="static"),
                                     params=KinematicsParams(filter=FilterParams(cutoff_hz=None)))
    np.testing.assert_allclose(cal.foot_pitch_offset_rad, np.radians([6.0, 9.0]), atol=1e-12)
    # segment lengths of build_markers: thigh = shank = 0.43 m, foot (heel-toe) = 0.20 m
    for side in ("left", "right"):
        assert cal.segment_lengths_m[f"{side}_thigh"] == pytest.approx(0.43, abs=1e-12)
        assert cal.segment_lengths_m[f"{side}_shank"] == pytest.approx(0.43, abs=1e-12)
        assert cal.segment_lengths_m[f"{side}_foot"] == pytest.approx(0.20, abs=1e-12)
    walk_beta = random_betas(30, seed=9)
    walk = make_trial(build_markers(walk_beta))
    params = cal.apply(KinematicsParams(filter=FilterParams(cutoff_hz=None)))
    assert params.calibration_source == "static"
    sag = compute_sagittal(walk, params=params)
    np.testing.assert_allclose(sag.angles["left_foot"], walk_beta["left_foot"] + np.radians(6.0), atol=1e-12)
    np.testing.assert_allclose(sag.angles["right_foot"], walk_beta["right_foot"] + np.radians(9.0), atol=1e-12)
    assert sag.to_group().attrs["params"]["kinematics"]["calibration_source"] == "static"


def test_calibration_group_round_trip(tmp_path):
    cal = Calibration("static01", (0.05, -0.02), {"left_thigh": 0.41, "right_thigh": 0.4}, {"left": 0.85},
                      float("nan"), "no force plates", 1.52, "head markers", 40)
    back = Calibration.from_group(cal.to_group())
    path = write_trial_file(tmp_path / "t.h5", {"calibration": cal.to_group()}, root_attrs={"trial_id": "t"})
    back2 = Calibration.from_group(read_group(path, "calibration"))
    for b in (back, back2):
        assert b.foot_pitch_offset_rad == cal.foot_pitch_offset_rad and b.segment_lengths_m == cal.segment_lengths_m
        assert b.leg_length_m == cal.leg_length_m and np.isnan(b.mass_kg) and b.height_m == cal.height_m
        assert b.source == cal.source and b.n_frames == 40


@pytest.mark.parametrize("static_rel, walks", SESSIONS)
def test_public_session_calibration(static_rel, walks):
    static = read_public_trial(static_rel)
    assert is_static_trial(static)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        cal = compute_static_calibration(static)
    subj = static.subject
    print(f"\n{static_rel}: mass {cal.mass_kg:.1f} kg (C3D {subj.mass_kg:.1f}), height {cal.height_m:.3f} m "
          f"(C3D {subj.height_m:.3f}), leg {cal.leg_length_m}, foot offsets "
          f"{np.degrees(cal.foot_pitch_offset_rad).round(1)} deg")
    # mass from the plates within 4 % of the C3D's body mass (measured 2.8 % and 3.2 % under)
    assert abs(cal.mass_kg - subj.mass_kg) / subj.mass_kg < 0.04
    # height from the head markers within 2 cm of the C3D's (measured +1.4 and -1.4 cm)
    assert abs(cal.height_m - subj.height_m) < 0.02
    for w in walks:
        trial = read_public_trial(w)
        assert not is_static_trial(trial)[0]
        ch = trial.points.channels["angles"]
        labels = [lab.rsplit(":", 1)[-1] for lab in ch.attrs["labels"]]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SlippipeWarning)
            without = compute_sagittal(trial).flexion
            with_cal = compute_sagittal(trial, params=cal.apply()).flexion
        for side, s in (("left", "L"), ("right", "R")):
            pig = ch.data[:, labels.index(f"{s}AnkleAngles"), 0]
            ok = np.isfinite(pig) & (pig != 0) & np.isfinite(without[f"{side}_ankle"])
            d0 = np.degrees(without[f"{side}_ankle"][ok] - pig[ok])
            d1 = np.degrees(with_cal[f"{side}_ankle"][ok] - pig[ok])
            r0, r1 = np.sqrt(np.mean(d0 ** 2)), np.sqrt(np.mean(d1 ** 2))
            print(f"{w} {side} ankle: RMSE {r0:.2f} -> {r1:.2f} deg with the static trial; offset-free "
                  f"{np.std(d0):.2f} -> {np.std(d1):.2f}")
            assert np.std(d1) == pytest.approx(np.std(d0), abs=1e-9)  # a constant offset: the shape is unchanged
            if w == "btkdata/PiG_Motion-FlatFoot-Full.c3d" and side == "left":
                # this ankle's error is not an offset (offset-free 4.2 deg): the static trial does not help it
                assert r1 < r0 + 0.5
            else:
                assert r1 < 2.0 and r1 < r0 - 1.5


# ----------------------------------------------------------------------------------------------
# The session's static trial, searched across its folders (slippipe.runner.session_calibrations)
# ----------------------------------------------------------------------------------------------
ZOO = SHARED_PUBLIC / "biomechzoo"


def _zoo_layout(root: Path) -> dict:
    """biomechzoo's layout upstream: HC002D/Static/HC002D02.c3d beside HC002D/Straight/ and HC002D/Turn/."""
    if not (ZOO / "HC002D02.c3d").exists():
        pytest.skip(f"public data not found: {ZOO}")
    import shutil

    files = {}
    for sub, name in (("Static", "HC002D02.c3d"), ("Straight", "HC002D06.c3d"), ("Turn", "HC002D25.c3d")):
        d = root / "study" / "HC002D" / sub
        d.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ZOO / name, d / name)
        files[sub] = d / name
    return files


def test_a_walk_alone_finds_its_sessions_static_trial_in_a_sibling_folder(tmp_path):
    from slippipe.io.paths import unique_trial_ids
    from slippipe.runner import session_calibrations

    f = _zoo_layout(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # the search raises no Python warning of its own
        cals = session_calibrations(unique_trial_ids([f["Turn"]]))
    sc = cals[str(f["Turn"])]
    assert Path(sc.static_path).resolve() == f["Static"].resolve() and "'Static/'" in sc.reason
    assert sc.calibration is not None and sc.calibration.has_static
    assert any(x.endswith("Static/") for x in sc.looked) and any(x.endswith("Straight/") for x in sc.looked)
    from slippipe.io.c3d import read_trial

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        walk = read_trial(f["Turn"])
    applied, line = sc.applies_to(walk, f["Turn"])
    assert applied and line.startswith("calibration: ") and "HC002D02.c3d applied" in line
    # both feet stand on plate 1 (heels and toes inside its outline; plate 2 reads 0 N): the mass is measured
    assert "mass 31.1 kg" in line and "foot pitch offsets" in line


def test_no_static_trial_says_where_it_looked_and_static_option_gives_one(tmp_path):
    from slippipe.io.paths import unique_trial_ids
    from slippipe.runner import session_calibrations

    f = _zoo_layout(tmp_path)
    alone = tmp_path / "elsewhere" / "P7" / "walk01.c3d"
    alone.parent.mkdir(parents=True)
    alone.write_bytes(f["Straight"].read_bytes())
    sc = session_calibrations(unique_trial_ids([alone]))[str(alone)]
    applied, line = sc.applies_to(None, alone)
    assert not applied and sc.static_path == ""
    assert line.startswith("static calibration: none found (looked in P7/") and "--static FILE" in line
    cals = session_calibrations(unique_trial_ids([alone]), static=f["Static"])
    sc = cals[str(alone)]
    assert sc.explicit and sc.reason == "given with --static" and sc.calibration is not None
    assert str(f["Static"]) in cals                                  # the static trial is its own session's


@pytest.mark.slow
def test_ingest_of_the_lab_layout_applies_and_records_the_static_trial(tmp_path):
    """Ingest of the layout: each walk's /calibration is HC002D02's; the static trial lists the walks that used
    it; processed/ mirrors the folders; the ingest table says which static trial each walk got."""
    import h5py

    from slippipe.cli import main
    from slippipe.io.hdf5 import _read_attrs, read_group

    f = _zoo_layout(tmp_path)
    out = tmp_path / "processed"
    assert main(["ingest", str(tmp_path / "study" / "HC002D" / "Static"), str(tmp_path / "study" / "HC002D" /
                                                                              "Straight"), "-o", str(out),
                 "--no-progress"]) == 0
    static_h5 = out / "HC002D" / "Static" / "HC002D02_desc-slippipe_trial.h5"
    walk_h5 = out / "HC002D" / "Straight" / "HC002D06_desc-slippipe_trial.h5"
    assert static_h5.exists() and walk_h5.exists()
    cal = read_group(walk_h5, "calibration")
    assert Path(cal.attrs["static_trial"]).name == "HC002D02.c3d"
    with h5py.File(static_h5) as h:
        root = _read_attrs(h)
    assert root["calibration_role"].startswith("static")
    assert [w["trial_id"] for w in root["calibration_used_by"]] == ["HC002D06"]
    summary = root["calibration_summary"]
    assert summary["role"] == "static" and summary["mass_kg"] == pytest.approx(31.1, abs=0.05)
    assert summary["mass_source"].startswith("plates") and len(summary["foot_pitch_offset_deg"]) == 2
    # the Turn walk, ingested alone later into the same folder: found, applied, recorded
    assert main(["ingest", str(f["Turn"]), "-o", str(out), "--no-progress"]) == 0
    assert (out / "HC002D" / "Turn" / "HC002D25_desc-slippipe_trial.h5").exists()   # beside its session's trials
    with h5py.File(static_h5) as h:
        assert [w["trial_id"] for w in _read_attrs(h)["calibration_used_by"]] == ["HC002D06", "HC002D25"]
