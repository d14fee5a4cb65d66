"""Tests of slippipe.gait.sagittal and slippipe.gait.markersets: joint centres, segment angles, q1..q7."""

import json
import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.errors import InputFileError, MarkerSetError, SlippipeWarning
from slippipe.gait.markersets import find_label, load_markerset, resolve_markers
from slippipe.gait.pipeline import compute_kinematics
from slippipe.gait.sagittal import (
    KinematicsParameterError,
    KinematicsParams,
    compute_sagittal,
    hip_joint_centres,
    q_from_segment_angles,
    segment_angle_forward,
    segment_angle_up,
    wrap_angle,
)
from slippipe.methods.filtering import FilterParams
from slippipe.trial import Channel, Event, Stream, Subject, Trial

RATE = 100.0
NOFILTER = FilterParams(cutoff_hz=None)


def e(b):
    """Body up axis e(b) = (-sin b, cos b, 0) (model.md §1.1), shape (n, 3)."""
    b = np.asarray(b, dtype=float)
    return np.stack([-np.sin(b), np.cos(b), np.zeros_like(b)], axis=-1)


def rot2(b, v):
    """Rot(b) @ v for a 2-D foot-frame vector v, embedded in 3-D (z = 0)."""
    b = np.asarray(b, dtype=float)
    c, s = np.cos(b), np.sin(b)
    return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], np.zeros_like(b)], axis=-1)


def make_trial(markers, *, rate=RATE, events=(), trial_id="synthetic"):
    labels = list(markers)
    xyz = np.stack([markers[k] for k in labels], axis=1)
    time = np.arange(xyz.shape[0]) / rate
    points = Stream(time, {"xyz": Channel(xyz, "m", "lab", ("x", "y", "z"), {"labels": labels})}, rate,
                    {"labels": labels})
    return Trial(trial_id, points, None, (), tuple(events), Subject(), np.eye(3))


def random_betas(n, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "pelvis": rng.uniform(-0.3, 0.1, n),
        "hat": rng.uniform(-0.2, 0.2, n),
        "left_thigh": rng.uniform(-0.5, 0.6, n), "right_thigh": rng.uniform(-0.5, 0.6, n),
        "left_shank": rng.uniform(-0.6, 0.6, n), "right_shank": rng.uniform(-0.6, 0.6, n),
        "left_foot": rng.uniform(-0.5, 0.5, n), "right_foot": rng.uniform(-0.5, 0.5, n),
    }


def build_markers(beta, *, medial=True, knee_width=0.10, ankle_width=0.07, marker_d=0.014, psis=True):
    """Plug-in Gait markers of a pose with known sagittal segment angles, pelvis moving along +x."""
    n = beta["pelvis"].size
    origin = np.stack([0.5 + 0.012 * np.arange(n), np.full(n, 0.95), np.zeros(n)], axis=1)
    pw, pd = 0.24, 0.16
    bp = beta["pelvis"]
    fwd = np.stack([np.cos(bp), np.sin(bp), np.zeros(n)], axis=1)  # pelvis x axis (tilt about z)
    zhat = np.array([0.0, 0.0, 1.0])
    m = {
        "LASI": origin - 0.5 * pw * zhat,
        "RASI": origin + 0.5 * pw * zhat,
    }
    if psis:
        m["LPSI"] = origin - pd * fwd - 0.045 * zhat
        m["RPSI"] = origin - pd * fwd + 0.045 * zhat
    else:
        m["SACR"] = origin - pd * fwd
    hips = hip_joint_centres(m["LASI"], m["RASI"], origin - pd * fwd)
    mid_hip = 0.5 * (hips["left"] + hips["right"])
    top = mid_hip + 0.5 * e(beta["hat"])
    m["C7"] = top + np.array([-0.06, 0.0, 0.0])
    m["CLAV"] = top + np.array([0.06, 0.0, 0.0])
    for side, s, sign in (("left", "L", -1.0), ("right", "R", 1.0)):
        knee = hips[side] - 0.43 * e(beta[f"{side}_thigh"])
        ankle = knee - 0.43 * e(beta[f"{side}_shank"])
        lateral = sign * zhat
        if medial:
            m[f"{s}KNE"] = knee + 0.05 * lateral
            m[f"{s}KNM"] = knee - 0.05 * lateral
            m[f"{s}ANK"] = ankle + 0.035 * lateral
            m[f"{s}MED"] = ankle - 0.035 * lateral
        else:
            m[f"{s}KNE"] = knee + (0.5 * knee_width + 0.5 * marker_d) * lateral
            m[f"{s}ANK"] = ankle + (0.5 * ankle_width + 0.5 * marker_d) * lateral
        heel = ankle + rot2(beta[f"{side}_foot"], (-0.06, -0.05))
        m[f"{s}HEE"] = heel
        m[f"{s}TOE"] = heel + rot2(beta[f"{side}_foot"], (0.20, 0.0))
    return m


def expected_q(beta, stance):
    q = np.full((stance.size, 7), np.nan)
    for s, w in (("left", "right"), ("right", "left")):
        k = stance == s
        ss, st, sf = beta[f"{s}_shank"][k], beta[f"{s}_thigh"][k], beta[f"{s}_foot"][k]
        ws, wt, wf = beta[f"{w}_shank"][k], beta[f"{w}_thigh"][k], beta[f"{w}_foot"][k]
        hat = beta["hat"][k]
        q[k] = np.column_stack([ss, st - ss, st - hat, wt - hat, wt - ws, wf - ws, sf - ss])
    return q


EVENTS = (
    Event(0.20, "foot_strike", "left", "test"), Event(0.30, "foot_off", "right", "test"),
    Event(0.60, "foot_strike", "right", "test"), Event(0.70, "foot_off", "left", "test"),
)


def stance_of(time):
    # before the first (left) strike the right leg stands; left from 0.20, right from 0.60
    return np.where(time < 0.20 - 1e-12, "right", np.where(time < 0.60 - 1e-12, "left", "right"))


# ------------------------------------------------------------------------------------------------
def test_harrington_hip_centre_by_hand():
    # Axis-aligned pelvis: pelvis frame = lab frame, so the regression applies component-wise.
    # PW = 0.24 m, PD = 0.16 m. Exact arithmetic: only rounding error.
    lasi = np.array([[0.0, 1.0, -0.12]])
    rasi = np.array([[0.0, 1.0, 0.12]])
    post = np.array([[-0.16, 1.0, 0.0]])
    hips = hip_joint_centres(lasi, rasi, post)
    assert hips["pw_m"] == pytest.approx(0.24) and hips["pd_m"] == pytest.approx(0.16)
    right = [-0.24 * 0.16 - 0.0099, 1.0 - 0.30 * 0.24 - 0.0109, 0.33 * 0.24 + 0.0073]
    left = [right[0], right[1], -right[2]]
    assert np.allclose(hips["right"][0], right, atol=1e-12)
    assert np.allclose(hips["left"][0], left, atol=1e-12)


def test_segment_angle_signs():
    # model.md §1.1: e(b) = (-sin b, cos b); a shank whose knee is behind the ankle (walker moving +x) is > 0.
    ankle = np.array([[0.0, 0.1, 0.0]])
    knee = np.array([[-0.1, 0.5, 0.0]])
    assert segment_angle_up(ankle, knee)[0] == pytest.approx(np.arctan2(0.1, 0.4))
    assert segment_angle_up(ankle, knee)[0] > 0
    # toes up: positive foot angle
    assert segment_angle_forward(np.array([[0, 0, 0.0]]), np.array([[0.2, 0.05, 0.0]]))[0] > 0
    assert wrap_angle(np.array([np.pi + 0.1]))[0] == pytest.approx(-np.pi + 0.1)


def test_clinical_signs_analytic_pose():
    # Upright pelvis, thigh forward 0.5 rad (hip flexion), shank with knee flexed by 0.3 rad and the
    # foot 0.1 rad dorsiflexed relative to the shank: all positive by the clinical convention.
    n = 5
    beta = {k: np.zeros(n) for k in random_betas(n)}
    beta["left_thigh"][:] = 0.5          # knee ahead of the hip: thigh up axis points back
    beta["left_shank"][:] = 0.5 - 0.3    # knee flexion = thigh - shank = 0.3
    beta["left_foot"][:] = 0.2 + 0.1     # dorsiflexion = foot - shank = 0.1
    trial = make_trial(build_markers(beta))
    res = compute_kinematics(trial, events=EVENTS[:1], params=KinematicsParams(filter=NOFILTER))
    assert np.allclose(res.flexion["left_hip"], 0.5, atol=1e-9)
    assert np.allclose(res.flexion["left_knee"], 0.3, atol=1e-9)
    assert np.allclose(res.flexion["left_ankle"], 0.1, atol=1e-9)
    assert np.allclose(res.flexion["right_hip"], 0.0, atol=1e-9)


@pytest.mark.parametrize("medial", [True, False])
@pytest.mark.parametrize("psis", [True, False])
def test_q_analytic_poses(medial, psis):
    # Markers built from known segment angles; q1..q7 follow model.md §1.2 exactly. Tolerance 1e-9 rad:
    # the construction and the computation are exact up to floating-point rounding (~1e-15).
    n = 100
    beta = random_betas(n, seed=3)
    trial = make_trial(build_markers(beta, medial=medial, psis=psis), events=EVENTS)
    res = compute_kinematics(trial, events=EVENTS, params=KinematicsParams(filter=NOFILTER))
    stance = stance_of(trial.points.time)
    assert np.array_equal(res.stance, stance)
    assert np.allclose(res.q, expected_q(beta, stance), atol=1e-9, rtol=0)
    for k in ("hat", "pelvis", "left_thigh", "right_shank", "right_foot"):
        assert np.allclose(res.sagittal.angles[k], beta[k], atol=1e-9)


@pytest.mark.parametrize("heading", [0.7, -2.0, np.pi])
def test_q_rotated_translated_lab(heading):
    # The same poses in a lab frame rotated about the vertical by `heading` and translated:
    # plane="progression" recovers the walker's sagittal plane, so q is unchanged (1e-9 rad, rounding).
    n = 60
    beta = random_betas(n, seed=5)
    markers = build_markers(beta)
    c, s = np.cos(heading), np.sin(heading)
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    shift = np.array([3.0, 0.2, -7.5])
    moved = {k: v @ ry.T + shift for k, v in markers.items()}
    params = KinematicsParams(filter=NOFILTER, plane="progression")
    ref = compute_kinematics(make_trial(markers), events=EVENTS, params=KinematicsParams(filter=NOFILTER))
    res = compute_kinematics(make_trial(moved), events=EVENTS, params=params)
    assert np.allclose(res.q, ref.q, atol=1e-9, rtol=0)
    assert np.allclose(res.q, expected_q(beta, stance_of(ref.time)), atol=1e-9, rtol=0)
    # translation alone changes nothing in the plain lab plane either
    shifted = compute_kinematics(make_trial({k: v + shift for k, v in markers.items()}), events=EVENTS,
                                 params=KinematicsParams(filter=NOFILTER))
    assert np.allclose(shifted.q, ref.q, atol=1e-9, rtol=0)


def test_walking_towards_minus_x_warns_in_lab_plane_only():
    n = 20
    beta = random_betas(n, seed=1)
    markers = {k: v * np.array([-1.0, 1.0, -1.0]) for k, v in build_markers(beta).items()}  # turned 180°
    with pytest.warns(SlippipeWarning, match="--plane body"):
        compute_sagittal(make_trial(markers), params=KinematicsParams(filter=NOFILTER, plane="lab"))
    # the body plane faces the walker's way: the angles are those of the unturned walk, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sag = compute_sagittal(make_trial(markers), params=KinematicsParams(filter=NOFILTER))
    assert np.allclose(sag.heading, np.pi) or np.allclose(sag.heading, -np.pi)
    for k in ("left_thigh", "right_shank", "left_foot", "pelvis", "hat"):
        np.testing.assert_allclose(sag.angles[k], beta[k], atol=1e-9)


def test_q_from_segment_angles_unknown_stance_is_nan():
    beta = {k: np.zeros(3) for k in ("hat", "left_thigh", "left_shank", "left_foot", "right_thigh",
                                      "right_shank", "right_foot")}
    q = q_from_segment_angles(beta, np.array(["", "left", "right"]))
    assert np.all(np.isnan(q[0])) and np.allclose(q[1:], 0.0)


def test_kinematics_group_layout():
    n = 40
    beta = random_betas(n, seed=2)
    trial = make_trial(build_markers(beta))
    res = compute_kinematics(trial, events=EVENTS)  # default filter: 6 Hz, order 4
    g = res.to_group()
    assert g["time"].unit == "s" and g["time"].data.shape == (n,)
    assert "q" not in g and "stance_side" not in g  # q needs the stance side: /coordinates (events stage)
    for side in ("left", "right"):
        for joint in ("hip", "knee", "ankle"):
            ch = g[f"flexion/{side}_{joint}"]
            assert ch.unit == "rad" and ch.data.shape == (n,)
    assert g["joint_centres/left_hip"].frame == "lab" and g["joint_centres/left_hip"].unit == "m"
    assert g["heading"].unit == "rad" and g["sagittal_rotation"].data.shape == (n, 3, 3)
    params = g.attrs["params"]
    assert params["filter"]["cutoff_hz"] == 6.0 and params["filter"]["order_total"] == 4
    assert params["filter"]["max_gap_frames"] == 10 and params["filter"]["cutoff_design_hz"] > 6.0
    assert params["markers_used"]["left.knee_medial"] == ["LKNM"]
    groups = res.groups()
    assert {"kinematics", "events", "phases", "steps", "coordinates"} <= set(groups)
    ev = groups["events"]
    assert list(ev.columns) == ["time", "kind", "side", "source"]
    assert list(ev.columns["kind"]) == ["foot_strike", "foot_off", "foot_strike", "foot_off"]
    assert ev.units["time"] == "s"
    co = groups["coordinates"]
    assert co["q"].unit == "rad" and co["q"].data.shape == (n, 7) and co["q"].components[0] == "q1"
    np.testing.assert_array_equal(co["q"].data, res.q)
    assert co["stance"].data.shape == (n,) and co["x_s/left"].unit == "m"


def _assert_sagittal_equal(a, b):
    np.testing.assert_array_equal(a.time, b.time)
    assert set(a.points) == set(b.points) and set(a.angles) == set(b.angles)
    for k in a.points:
        np.testing.assert_array_equal(a.points[k], b.points[k])
    for k in a.angles:
        np.testing.assert_array_equal(a.angles[k], b.angles[k])
    np.testing.assert_array_equal(a.rotation, b.rotation)
    np.testing.assert_array_equal(a.heading, b.heading)
    assert set(a.flags) == set(b.flags)
    for k in a.flags:
        np.testing.assert_array_equal(a.flags[k], b.flags[k])
    assert a.direction == b.direction and a.rate_hz == b.rate_hz
    assert a.params.to_attrs() == b.params.to_attrs()
    assert a.params.filter == b.params.filter
    assert a.resolved.indices == b.resolved.indices and a.resolved.labels == b.resolved.labels
    assert a.resolved.markerset.to_attrs() == b.resolved.markerset.to_attrs()
    np.testing.assert_array_equal(list(a.pelvis_size_m.values()), list(b.pelvis_size_m.values()))
    assert list(a.gap_report.columns) == list(b.gap_report.columns)
    for k in a.gap_report.columns:
        np.testing.assert_array_equal(a.gap_report.columns[k], b.gap_report.columns[k])
    ta, tb = a.treadmill.to_group().attrs, b.treadmill.to_group().attrs
    assert ta.keys() == tb.keys()
    for k in ta:
        assert ta[k] == tb[k] or (np.isnan(ta[k]) and np.isnan(tb[k])), k


@pytest.mark.parametrize("options", [(8.0, "harrington"), ("residual", "functional")])
@pytest.mark.parametrize("through_file", [False, True])
def test_sagittal_group_round_trip_exact(through_file, options, tmp_path):
    """Sagittal.from_group(to_group()) is exact to float64, in memory and through the HDF5 writer/reader."""
    from slippipe.gait.events import compute_events
    from slippipe.gait.sagittal import Sagittal

    n = 50
    markers = build_markers(random_betas(n, seed=7))
    markers["LKNE"][5:9] = np.nan  # a gap: NaN must round-trip too
    trial = make_trial(markers)
    cutoff, hip = options
    sag = compute_sagittal(trial, params=KinematicsParams(filter=FilterParams(cutoff_hz=cutoff, max_gap=3),
                                                          hip_centre=hip))
    g = sag.to_group()
    if through_file:
        from slippipe.io import hdf5
        path = hdf5.write_trial_file(tmp_path / "t.h5", {"kinematics": g}, root_attrs={"trial_id": "x"})
        g = hdf5.read_group(path, "kinematics")
    back = Sagittal.from_group(g, trial=trial)
    _assert_sagittal_equal(sag, back)
    assert back.params.filter == sag.params.filter and back.params.hip_centre == hip
    # the events stage run on the rebuilt object gives the same result as on the original
    ev0 = compute_events(trial, sagittal=sag, events=EVENTS)
    ev1 = compute_events(trial, sagittal=back, events=EVENTS)
    np.testing.assert_array_equal(ev0.q, ev1.q)
    for s in ("left", "right"):
        np.testing.assert_array_equal(ev0.x_s[s], ev1.x_s[s])


def test_sagittal_from_group_refuses_other_trial_labels():
    from slippipe.gait.sagittal import Sagittal

    markers = build_markers(random_betas(20, seed=8))
    trial = make_trial(markers)
    g = compute_sagittal(trial, params=KinematicsParams(filter=NOFILTER)).to_group()
    other = make_trial(dict(reversed(list(markers.items()))))
    with pytest.raises(KinematicsParameterError, match="recompute the kinematics"):
        Sagittal.from_group(g, trial=other)
    del g.items["sagittal_rotation"]
    with pytest.raises(KinematicsParameterError, match="sagittal_rotation"):
        Sagittal.from_group(g)


# ------------------------------------------------------------------------------------------------
# marker sets
def test_prefixed_and_duplicate_labels():
    labels = ["Subject:LASI", "Subject:RASI", "lpsi"]
    assert find_label(labels, "LASI") == 0
    assert find_label(labels, "LPSI") == 2
    assert find_label(labels, "SACR") is None
    xyz = np.full((4, 2, 3), np.nan)
    xyz[:, 1] = 1.0  # second copy is the visible one
    assert find_label(["RKNE", "RKNE"], "RKNE", xyz=xyz) == 1


def test_missing_markers_one_error_listing_keys():
    n = 5
    markers = build_markers({k: np.zeros(n) for k in random_betas(n)})
    del markers["LHEE"], markers["RTOE"], markers["LPSI"]
    with pytest.raises(MarkerSetError) as info:
        compute_sagittal(make_trial(markers, trial_id="t01"))
    msg = str(info.value)
    assert "t01" in msg and "left.heel needs LHEE" in msg and "right.toe needs RTOE" in msg
    assert "pelvis.posterior needs LPSI+RPSI or SACR" in msg
    assert "mapping file" in msg


def test_missing_trunk_is_optional_nan():
    n = 10
    beta = random_betas(n)
    markers = build_markers(beta)
    del markers["C7"], markers["CLAV"]
    res = compute_kinematics(make_trial(markers), events=EVENTS, params=KinematicsParams(filter=NOFILTER))
    assert np.all(np.isnan(res.q[:, 2:4])) and np.all(np.isfinite(res.q[:, [0, 1, 4, 5, 6]]))


def test_mapping_files_json_and_toml(tmp_path):
    toml = tmp_path / "lab.toml"
    toml.write_text(
        'name = "lab"\noptional = ["trunk.top"]\n'
        '[pelvis]\nasis_left = "L_ASIS"\nasis_right = "R_ASIS"\nposterior = [["L_PSIS", "R_PSIS"], ["S"]]\n'
        '[left]\nknee_lateral = "L_K"\nankle_lateral = "L_A"\nheel = "L_H"\ntoe = "L_T"\n'
        '[right]\nknee_lateral = "R_K"\nankle_lateral = "R_A"\nheel = "R_H"\ntoe = "R_T"\n'
    )
    from slippipe.io.markersets import read_markerset

    ms = read_markerset(toml)
    assert ms.name == "lab" and ms.entries["pelvis.posterior"] == (("L_PSIS", "R_PSIS"), ("S",))
    res = resolve_markers(["L_ASIS", "R_ASIS", "S", "L_K", "L_A", "L_H", "L_T", "R_K", "R_A", "R_H", "R_T"], ms)
    assert res.labels["pelvis.posterior"] == ("S",) and not res.has("trunk.top")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"left": {"kne": "LKNE"}}))
    with pytest.raises(InputFileError, match="left.kne"):
        read_markerset(bad)
    with pytest.raises(InputFileError, match="built-in"):
        read_markerset(tmp_path / "nope.json")
    # the gait science reads no file: a path is refused with what to do
    with pytest.raises(InputFileError, match="read_markerset"):
        load_markerset(toml)
    assert load_markerset().name == "plug-in-gait"


def test_parameter_errors():
    with pytest.raises(KinematicsParameterError, match="progression"):
        KinematicsParams(plane="prog")


# ------------------------------------------------------------------------------------------------
# Plug-in Gait comparison on public files
#
# Bounds. PiG angles are 3-D Cardan angles between anatomical frames set up with the thigh/tibia wands,
# the knee alignment device or static-trial offsets (thigh rotation, tibial torsion, plantar-flexion
# offset) and Davis hip centres; ours are planar projections with Harrington hip centres and lateral-
# marker knee/ankle centres. Out-of-plane motion (hip ab/adduction and rotation, 5-10 deg) and a 1-2 cm
# joint-centre difference over a 0.4 m segment each make 1-3 deg, mostly as a constant offset. So:
#   hip/knee RMSE <= 6 deg; ankle RMSE <= 16 deg (PiG's static plantar-flexion offset is not available
#   without the static trial: a constant of up to ~15 deg, file-dependent); and the *centred* RMSE
#   (RMSE after removing the mean difference; shape agreement) <= 3 deg hip/knee, <= 4 deg ankle.
# Measured (deg, RMSE/centred): FlatFoot-Full knee 4.5/2.3, PlugInC3D ankle 14.6/3.1, others smaller.
PIG_FILES = [
    "btkdata/PiG_Motion-FlatFoot-Full.c3d",
    "c3dorg/PlugInC3D.c3d",
    "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d",
    "ktk/walk.c3d.zip",
    "biomechzoo/HC002D06.c3d",
    "btkdata/FunctionalWalk.c3d",
]
# Files without heel markers: the heel is replaced by the ankle marker for events, so the foot axis is
# ankle->toe and the ankle angle is not comparable; hip and knee only.
PIG_FILES_NO_HEEL = ["c3dorg/gait-pig.c3d", "c3dorg/gait-pig-nz.c3d", "c3dorg/2198928.c3d"]


def _pig_rmse(trial, res, joints):
    ch = trial.points.channels["angles"]
    labels = [lab.rsplit(":", 1)[-1] for lab in ch.attrs["labels"]]
    out = {}
    for side, s in (("left", "L"), ("right", "R")):
        for joint in joints:
            name = f"{s}{joint.capitalize()}Angles"
            if name not in labels:
                continue
            pig = ch.data[:, labels.index(name), :]
            mine = res.flexion[f"{side}_{joint}"]
            # PiG writes (0, 0, 0) where it has no output
            ok = np.isfinite(pig[:, 0]) & np.isfinite(mine) & np.any(pig != 0, axis=1)
            d = np.degrees(mine[ok] - pig[ok, 0])
            out[f"{side}_{joint}"] = (float(np.sqrt(np.mean(d ** 2))), float(np.std(d)), int(ok.sum()))
    return out


@pytest.mark.parametrize("rel", PIG_FILES)
def test_pig_sagittal_flexion(rel, tmp_path):
    trial = read_public_trial(rel, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        res = compute_kinematics(trial)
    rmse = _pig_rmse(trial, res, ("hip", "knee", "ankle"))
    print(f"\nPiG comparison {rel}: " + ", ".join(f"{k} RMSE {v[0]:.2f} deg (centred {v[1]:.2f}, n={v[2]})"
                                                 for k, v in rmse.items()))
    assert len(rmse) == 6
    for key, (r, centred, n) in rmse.items():
        assert n > 50
        if key.endswith("ankle"):
            # centred: 4.17 deg measured on PiG_Motion-FlatFoot-Full's left ankle in the body plane (3.2 in the
            # fixed lab plane: that walk drifts 10 deg in heading, PiG's foot/tibia frames do not see a plane)
            assert r <= 16.0 and centred <= 4.2, key
        else:
            assert r <= 6.0 and centred <= 3.0, key


@pytest.mark.parametrize("rel", PIG_FILES_NO_HEEL)
def test_pig_sagittal_flexion_no_heel(rel, tmp_path):
    trial = read_public_trial(rel, tmp_path)
    mapping = {
        "name": "pig-ankle-as-heel",
        "pelvis": {"asis_left": "LASI", "asis_right": "RASI", "posterior": [["LPSI", "RPSI"], ["SACR"]]},
        "trunk": {"top": [["C7", "CLAV"], ["LSHO", "RSHO"], ["C7"]]},
        "left": {"knee_lateral": "LKNE", "ankle_lateral": "LANK", "heel": "LANK", "toe": "LTOE"},
        "right": {"knee_lateral": "RKNE", "ankle_lateral": "RANK", "heel": "RANK", "toe": "RTOE"},
        "optional": ["trunk.top"],
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        res = compute_kinematics(trial, params=KinematicsParams(markerset=mapping))
    rmse = _pig_rmse(trial, res, ("hip", "knee"))
    print(f"\nPiG comparison (no heel) {rel}: " + ", ".join(
        f"{k} RMSE {v[0]:.2f} deg (centred {v[1]:.2f}, n={v[2]})" for k, v in rmse.items()))
    assert len(rmse) == 4
    for key, (r, centred, n) in rmse.items():
        # raw RMSE up to ~10 deg here (2198928: a constant left-side offset, PiG's thigh/knee offsets);
        # the shape must still agree within 2 deg centred
        assert n > 50 and centred <= 2.0 and r <= 11.0, key


def test_groups_write_to_hdf5(tmp_path):
    # The stage trees go through the lead's writer unchanged (strings, bools, tables, JSON attrs).
    import h5py

    from slippipe.io import hdf5
    n = 30
    trial = make_trial(build_markers(random_betas(n, seed=4)))
    res = compute_kinematics(trial, events=EVENTS, params=KinematicsParams(filter=NOFILTER))
    out = hdf5.write_trial_file(tmp_path / "t.h5", res.groups(), root_attrs={"trial_id": "synthetic"})
    with h5py.File(out, "r") as f:
        assert f["coordinates/q"].shape == (n, 7) and f["coordinates/q"].attrs["unit"] == "rad"
        assert np.allclose(f["coordinates/q"][()], res.q, equal_nan=True)
        assert f["kinematics/flexion/left_knee"].attrs["unit"] == "rad"
        # random segment angles slide the feet, so slip events may come first; the given foot events follow in order
        kinds = [k.decode() for k in f["events/kind"][()]]
        assert [k for k in kinds if k.startswith("foot_")][:2] == ["foot_strike", "foot_off"]
        assert f["steps/side"].shape == (2,) and f["phases/phase"].shape == (n,)
        assert json.loads(f["kinematics"].attrs["params"])["filter"]["max_gap_frames"] == 10


# ----------------------------------------------------------------------------------------------
# functional hip centres (KinematicsParams(hip_centre="functional"))
# ----------------------------------------------------------------------------------------------
def _misplaced_pelvis(beta, *, asis_fwd=0.004, psis_up=0.003):
    """build_markers with the ASIS markers 4 mm anterior and the PSIS markers 3 mm superior of their places,
    static in the pelvis frame (as a skin offset is). The true hips are the regression's of the true markers."""
    m = build_markers(beta)
    bp = beta["pelvis"]
    fwd = np.stack([np.cos(bp), np.sin(bp), np.zeros_like(bp)], axis=1)
    up = np.stack([-np.sin(bp), np.cos(bp), np.zeros_like(bp)], axis=1)
    true = hip_joint_centres(m["LASI"], m["RASI"], 0.5 * (m["LPSI"] + m["RPSI"]))
    for k in ("LASI", "RASI"):
        m[k] = m[k] + asis_fwd * fwd
    for k in ("LPSI", "RPSI"):
        m[k] = m[k] + psis_up * up
    return m, true


def test_functional_hip_centre_is_immune_to_misplaced_pelvis_markers():
    from slippipe.gait.sagittal import functional_hip_centres

    beta = random_betas(200, seed=21)
    m, true = _misplaced_pelvis(beta)
    post = 0.5 * (m["LPSI"] + m["RPSI"])
    knees = {"left": 0.5 * (m["LKNE"] + m["LKNM"]), "right": 0.5 * (m["RKNE"] + m["RKNM"])}
    reg = hip_joint_centres(m["LASI"], m["RASI"], post)
    fh = functional_hip_centres(m["LASI"], m["RASI"], post, knees)
    for side in ("left", "right"):
        # the regression follows the misplaced markers: mm off (1.8 mm here: the pelvis turns and moves)
        assert np.median(np.linalg.norm(reg[side] - true[side], axis=1)) > 0.0015
        # the knee's sphere about the hip does not move: the fit finds the true centre (noise-free: solver
        # tolerance); the lateral position is the regression's, unchanged here (PW is unchanged)
        assert fh["info"][side]["used"] == "functional"
        assert np.max(np.linalg.norm(fh[side] - true[side], axis=1)) < 1e-6
        assert fh["info"][side]["thigh_radius_m"] == pytest.approx(0.43, abs=1e-6)
    # through compute_sagittal: the thigh angles are exact with the functional centre, biased with the regression
    trial = make_trial(m)
    sag_f = compute_sagittal(trial, params=KinematicsParams(filter=NOFILTER, hip_centre="functional"))
    sag_r = compute_sagittal(trial, params=KinematicsParams(filter=NOFILTER))
    for side in ("left", "right"):
        assert np.max(np.abs(sag_f.angles[f"{side}_thigh"] - beta[f"{side}_thigh"])) < 1e-6
        assert np.max(np.abs(sag_r.angles[f"{side}_thigh"] - beta[f"{side}_thigh"])) > 1e-3
    assert sag_f.info["hip_centre"]["method"] == "functional" and sag_r.info["hip_centre"]["method"] == "harrington"


def test_functional_hip_centre_keeps_the_regression_on_a_short_arc():
    from slippipe.gait.sagittal import functional_hip_centres

    beta = random_betas(200, seed=22)
    beta["pelvis"] = np.full(200, -0.1)  # the arc that counts is the thigh's relative to the pelvis
    for side in ("left", "right"):
        beta[f"{side}_thigh"] = np.random.default_rng(23).uniform(-0.1, 0.2, 200)  # 17 deg of flexion only
    m, _ = _misplaced_pelvis(beta)
    post = 0.5 * (m["LPSI"] + m["RPSI"])
    knees = {"left": 0.5 * (m["LKNE"] + m["LKNM"]), "right": 0.5 * (m["RKNE"] + m["RKNM"])}
    fh = functional_hip_centres(m["LASI"], m["RASI"], post, knees)
    reg = hip_joint_centres(m["LASI"], m["RASI"], post)
    for side in ("left", "right"):
        assert fh["info"][side]["used"].startswith("harrington: knee arc")
        assert np.array_equal(fh[side], reg[side])
    with pytest.raises(KinematicsParameterError, match="hip_centre"):
        KinematicsParams(hip_centre="davis")
