"""OpenSim export, checked by OpenSim 4.6 itself (file adapters, IK solver, ID tool).

Needs the optional ``opensim`` package (``pip install 'slippipe[opensim]'``).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

osim = pytest.importorskip("opensim")

from conftest import SHARED_PUBLIC as PUBLIC

from slippipe.export import export_trial  # noqa: E402
from slippipe.export.opensim import (  # noqa: E402
    COORDINATES,
    q_from_opensim,
    segment_angles_from_opensim,
)
from slippipe.io.hdf5 import read_group  # noqa: E402
from slippipe.runner import IngestOptions, ingest_batch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RAW = REPO / "raw"
# Public Plug-in Gait walks that are not among the samples: Vicon Workstation 120 Hz lower body (no trunk:
# q3, q4 undefined), and a turning walk (full body) that exercises the per-frame heading.
PIG_WALKS = (PUBLIC / "btkdata" / "FunctionalWalk.c3d", PUBLIC / "biomechzoo" / "HC002D25.c3d")

osim.Logger.setLevelString("error")
osim.Logger.removeFileSink()  # OpenSim would otherwise write opensim.log into the working directory


def _ingest(paths, out):
    res = ingest_batch([Path(p) for p in paths], Path(out), options=IngestOptions(force=True))
    bad = [r for r in res if r.status != "ok"]
    assert not bad, [(r.trial_id, r.status, getattr(r, "message", "")) for r in bad]
    return sorted(Path(out).rglob("*_trial.h5"))


def _ingest_and_export(base, c3d_files):
    files = _ingest(c3d_files, base / "processed")
    return [(f, export_trial(f, base / "opensim", to="opensim")) for f in files]


@pytest.fixture(scope="module")
def one_sample(tmp_path_factory):
    """The first sample trial of raw/ (trunk markers, plates, shoes), ingested and exported (metres)."""
    if not RAW.is_dir():
        pytest.skip("raw/ sample trials absent")
    return _ingest_and_export(tmp_path_factory.mktemp("h16_one"), sorted(RAW.rglob("*.c3d"))[:1])


@pytest.fixture(scope="module")
def samples(tmp_path_factory, one_sample):
    """All the sample trials of raw/, ingested and exported (metres)."""
    rest = sorted(RAW.rglob("*.c3d"))[1:]
    return one_sample + _ingest_and_export(tmp_path_factory.mktemp("h16_samples"), rest)


def _trc_markers(path):
    table = osim.TimeSeriesTableVec3(str(path))
    t = np.array(table.getIndependentColumn())
    labels = list(table.getColumnLabels())
    flat = table.flatten()  # columns <marker>_1, _2, _3
    mat = flat.getMatrix().to_numpy()
    data = {lab: mat[:, 3 * j:3 * j + 3] for j, lab in enumerate(labels)}
    assert list(flat.getColumnLabels())[:3] == [f"{labels[0]}_{k}" for k in (1, 2, 3)]
    return t, data, table


def _sto(path):
    table = osim.TimeSeriesTable(str(path))
    t = np.array(table.getIndependentColumn())
    labels = list(table.getColumnLabels())
    mat = table.getMatrix().to_numpy()
    return t, {lab: mat[:, j] for j, lab in enumerate(labels)}


# ----------------------------------------------------------------------------------------------
# Round trips through OpenSim's file adapters
# ----------------------------------------------------------------------------------------------
def _sagittal(h5):
    """slippipe's own sagittal frame of a trial (Sagittal.in_plane), independent of the exporter."""
    from slippipe.gait.sagittal import Sagittal
    from slippipe.io.hdf5 import read_group

    return Sagittal.from_group(read_group(h5, "kinematics"))


def _affine(sag):
    """(R, b) per frame with p_sag = R p_lab + b, from Sagittal.in_plane of two probe points."""
    n = sag.time.size
    probe = dataclasses.replace(sag, points={**sag.points, "o": np.zeros((n, 3)), "ex": np.tile([1.0, 0, 0], (n, 1))})
    b = probe.in_plane("o")
    return np.asarray(sag.rotation), b


def test_trc_equals_trial_markers(one_sample):
    for h5, res in one_sample:
        t, data, table = _trc_markers(res.files["trc"])
        assert table.getTableMetaDataAsString("Units") == "m"
        sag = _sagittal(h5)
        with h5py.File(h5) as f:
            xyz = read_group(h5, "raw/points/xyz").data     # SI, lab frame (format 3 stores the C3D's words)
            labels = list(f["raw/points/labels"].asstr()[()])
        np.testing.assert_allclose(t, sag.time, rtol=0, atol=1e-12)
        # OpenSim ground = slippipe's lab axes (x fwd, y up, z right); positions in slippipe's path frame
        for name in ("mid_hip", "left_knee", "right_ankle", "left_toe"):
            np.testing.assert_allclose(data[f"slp_{name}"], sag.in_plane(name), rtol=0, atol=1e-9, equal_nan=True)
        n = sag.time.size
        raw = dataclasses.replace(sag, points={**sag.points, **{f"raw{i}": xyz[:, i] for i in range(len(labels))}})
        for i, lab in enumerate(labels):
            name = lab.replace(":", "_").replace(" ", "_")
            np.testing.assert_array_equal(np.isnan(data[name]).any(axis=1), np.isnan(xyz[:, i]).any(axis=1))
            np.testing.assert_allclose(data[name], raw.in_plane(f"raw{i}"), rtol=0, atol=1e-9, equal_nan=True)
        assert n == len(t)


@pytest.mark.slow
def test_lab_frame_option_writes_lab_coordinates(one_sample, tmp_path):
    h5, _ = one_sample[0]
    res = export_trial(h5, tmp_path, to="opensim", frame="lab")
    _, data, _ = _trc_markers(res.files["trc"])
    with h5py.File(h5) as f:
        xyz = read_group(h5, "raw/points/xyz").data
        labels = list(f["raw/points/labels"].asstr()[()])
    for i, lab in enumerate(labels[:10]):
        np.testing.assert_allclose(data[lab.replace(":", "_").replace(" ", "_")], xyz[:, i], atol=1e-9,
                                   rtol=0, equal_nan=True)


def test_trc_in_millimetres(one_sample, tmp_path):
    h5, res_m = one_sample[0]
    res = export_trial(h5, tmp_path, to="opensim", units="mm")
    _, mm, table = _trc_markers(res.files["trc"])
    _, m, _ = _trc_markers(res_m.files["trc"])
    assert table.getTableMetaDataAsString("Units") == "mm"
    for k in m:
        np.testing.assert_allclose(mm[k] / 1000.0, m[k], rtol=1e-15, atol=1e-12, equal_nan=True)


def test_mot_equals_trial_forces(one_sample):
    for h5, res in one_sample:
        t, cols = _sto(res.files["grf_plates"])
        sag = _sagittal(h5)
        with h5py.File(h5) as f:
            np.testing.assert_allclose(t, f["raw/analog/time"][()], rtol=0, atol=1e-12)
            for name, g in read_group(h5, "raw/forceplates").items.items():     # rebuilt on read (format 3)
                force, cop, moment, centre = g["force"].data, g["cop"].data, g["moment"].data, g["centre"].data
                # compare at the analog samples that fall on frames, with that frame's map
                R, b = _affine(sag)
                k = np.searchsorted(t, sag.time)
                k = np.clip(k, 0, t.size - 1)
                on = np.abs(t[k] - sag.time) < 1e-9
                k, R, b = k[on], R[on], b[on]
                force, cop, moment = force[k], cop[k], moment[k]
                force, moment = (np.einsum("nij,nj->ni", R, a) for a in (force, moment))
                cop = np.einsum("nij,nj->ni", R, cop) + b
                centre = np.einsum("nij,j->ni", R, centre) + b
                cols_k = {c: v[k] for c, v in cols.items()}
                loaded = np.all(np.isfinite(cop), axis=1)
                assert loaded.any()
                for i, c in enumerate("xyz"):
                    np.testing.assert_allclose(cols_k[f"{name}_ground_force_v{c}"][loaded], force[loaded, i],
                                               rtol=0, atol=1e-9)
                    np.testing.assert_allclose(cols_k[f"{name}_ground_force_p{c}"][loaded], cop[loaded, i],
                                               rtol=0, atol=1e-9)
                    assert np.all(cols_k[f"{name}_ground_force_v{c}"][~loaded] == 0.0)
                # torque about the COP: the moment about the plate centre moved to the COP
                torque = np.column_stack([cols_k[f"{name}_ground_torque_{c}"] for c in "xyz"])
                pos = np.column_stack([cols_k[f"{name}_ground_force_p{c}"] for c in "xyz"]) - centre
                fv = np.column_stack([cols_k[f"{name}_ground_force_v{c}"] for c in "xyz"])
                np.testing.assert_allclose((torque + np.cross(pos, fv))[loaded], moment[loaded], rtol=0, atol=1e-9)
                # only the free moment is left: no horizontal torque at the COP of a plate surface
                assert np.nanmax(np.abs(torque[loaded][:, [0, 2]])) < 1e-6 * np.nanmax(np.abs(moment))
            if "grf_shoes" in res.files:
                ts, sc = _sto(res.files["grf_shoes"])
                for side in ("left", "right"):
                    if f"forces/{side}" not in f:
                        continue
                    force, cop = f[f"forces/{side}/force"][()], f[f"forces/{side}/cop"][()]
                    R, b = _affine(sag)
                    force, cop = np.einsum("nij,nj->ni", R, force), np.einsum("nij,nj->ni", R, cop) + b
                    ok = np.all(np.isfinite(cop), axis=1) & np.all(np.isfinite(force), axis=1)
                    for i, c in enumerate("xyz"):
                        np.testing.assert_allclose(sc[f"shoe_{side}_ground_force_v{c}"][ok], force[ok, i],
                                                   rtol=0, atol=1e-9)
                        np.testing.assert_allclose(sc[f"shoe_{side}_ground_force_p{c}"][ok], cop[ok, i],
                                                   rtol=0, atol=1e-9)


def test_external_loads_and_model_load_in_opensim(one_sample):
    for _, res in one_sample:
        model = osim.Model(str(res.files["osim"]))
        model.initSystem()
        names = [model.getCoordinateSet().get(i).getName() for i in range(model.getCoordinateSet().getSize())]
        assert tuple(names) == COORDINATES
        loads = osim.ExternalLoads(str(res.files["external_loads"]), True)
        assert loads.getSize() >= 1
        for i in range(loads.getSize()):
            ef = loads.get(i)
            assert ef.get_applied_to_body().startswith("foot_")
            assert ef.get_force_expressed_in_body() == "ground"


def test_model_mass_and_joint_conventions(one_sample):
    """Total mass equals the subject's; a +0.3 rad knee coordinate flexes the knee (model.md q2 > 0)."""
    h5, res = one_sample[0]
    model = osim.Model(str(res.files["osim"]))
    state = model.initSystem()
    with h5py.File(h5) as f:
        mass = float(f.attrs["subject_mass_kg"])
    assert model.getTotalMass(state) == pytest.approx(mass, rel=1e-12)
    cs = model.getCoordinateSet()
    cs.get("knee_flexion_l").setValue(state, 0.3)
    cs.get("ankle_flexion_l").setValue(state, 0.2)
    cs.get("hip_flexion_l").setValue(state, 0.1)
    model.realizePosition(state)
    shank = model.getBodySet().get("shank_l").getTransformInGround(state).R().convertRotationToBodyFixedXYZ()
    thigh = model.getBodySet().get("thigh_l").getTransformInGround(state).R().convertRotationToBodyFixedXYZ()
    foot = model.getBodySet().get("foot_l").getTransformInGround(state).R().convertRotationToBodyFixedXYZ()
    beta = segment_angles_from_opensim({"hat_tilt": 0.0, "hip_flexion_l": 0.1, "knee_flexion_l": 0.3,
                                        "ankle_flexion_l": 0.2, "hip_flexion_r": 0.0, "knee_flexion_r": 0.0,
                                        "ankle_flexion_r": 0.0})
    assert thigh.get(2) == pytest.approx(float(beta["left_thigh"]), abs=1e-12)  # beta_T = 0.1
    assert shank.get(2) == pytest.approx(float(beta["left_shank"]), abs=1e-12)  # beta_S = 0.1 - 0.3
    assert foot.get(2) == pytest.approx(float(beta["left_foot"]), abs=1e-12)   # beta_F = beta_S + 0.2
    assert shank.get(2) == pytest.approx(-0.2, abs=1e-12)


def test_osim_bodies_equal_biped_params(tmp_path):
    """Every mass, centre of mass, sagittal inertia and joint offset of the .osim is slippipe's BipedParams."""
    from slippipe.export.opensim import build_model
    from slippipe.io.opensim import write_osim
    from slippipe.model.params import from_height_mass

    p = from_height_mass(1.62, 58.0, table="deleva_f")
    path = write_osim(tmp_path / "m.osim", build_model(p, name="check", hip_half_width_m=0.08))
    model = osim.Model(str(path))
    state = model.initSystem()
    assert model.getTotalMass(state) == pytest.approx(p.total_mass, rel=1e-14)
    assert model.getGravity().to_numpy() == pytest.approx([0.0, -p.gravity, 0.0])
    bodies = model.getBodySet()
    expect = {"hat": (p.hat_mass, (0.0, p.hat_com), p.hat_inertia)}
    for s in "lr":
        expect[f"thigh_{s}"] = (p.thigh_mass, (0.0, -p.thigh_com), p.thigh_inertia)
        expect[f"shank_{s}"] = (p.shank_mass, (0.0, -p.shank_com), p.shank_inertia)
        expect[f"foot_{s}"] = (p.foot_mass, (p.foot_com_x, p.foot_com_y), p.foot_inertia)
    for name, (m, c, izz) in expect.items():
        b = bodies.get(name)
        assert b.getMass() == m
        np.testing.assert_array_equal(b.getMassCenter().to_numpy()[:2], c)
        assert b.getInertia().getMoments().to_numpy()[2] == izz
    joints = model.getJointSet()
    for s in "lr":
        assert joints.get(f"knee_{s}").get_frames(0).get_translation().to_numpy()[1] == -p.thigh_length
        assert joints.get(f"ankle_{s}").get_frames(0).get_translation().to_numpy()[1] == -p.shank_length
    # forward kinematics: the posed OpenSim model has slippipe.model's 7-link geometry (left leg = stance)
    from slippipe.gait.sagittal import q_from_segment_angles
    from slippipe.model import forward_kinematics

    cs = model.getCoordinateSet()
    pose = {"hat_tilt": 0.1, "hip_tx": 0.3, "hip_ty": 0.9, "hip_flexion_l": 0.4, "knee_flexion_l": 0.7,
            "ankle_flexion_l": -0.2, "hip_flexion_r": -0.3, "knee_flexion_r": 0.1, "ankle_flexion_r": 0.15}
    for k, v in pose.items():
        cs.get(k).setValue(state, v)
    model.realizePosition(state)
    beta = segment_angles_from_opensim({k: np.array([v]) for k, v in pose.items()})
    q = q_from_segment_angles(beta, np.array(["left"]))[0]
    fk = forward_kinematics(np.r_[q, 0.0, 0.0], p)
    markers = model.getMarkerSet()
    hip = markers.get("m7_mid_hip").getLocationInGround(state).to_numpy()[:2]
    for name, key in (("trunk_top", "shoulder"), ("left_knee", "knee_st"), ("left_ankle", "ankle_st"),
                      ("left_toe", "toe_st"), ("right_heel", "heel_sw"), ("right_knee", "knee_sw")):
        loc = markers.get(f"m7_{name}").getLocationInGround(state).to_numpy()[:2]
        np.testing.assert_allclose(loc - hip, fk[key] - fk["hip"], atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Inverse kinematics
# ----------------------------------------------------------------------------------------------
def _ik(model_file, trc_file, prefix, *, every=1):
    """OpenSim's InverseKinematicsSolver on the markers whose names start with `prefix`."""
    model = osim.Model(str(model_file))
    state = model.initSystem()
    table = osim.TimeSeriesTableVec3(str(trc_file))
    for lab in list(table.getColumnLabels()):
        if not lab.startswith(prefix):
            table.removeColumn(lab)
    weights = osim.SetMarkerWeights()
    for lab in table.getColumnLabels():
        weights.cloneAndAppend(osim.MarkerWeight(lab, 1.0))
    solver = osim.InverseKinematicsSolver(model, osim.MarkersReference(table, weights),
                                          osim.SimTKArrayCoordinateReference(), np.inf)
    solver.setAccuracy(1e-10)
    times = np.array(table.getIndependentColumn())
    idx = np.arange(0, times.size, every)
    out = {c: np.full(times.size, np.nan) for c in COORDINATES}
    cs = model.getCoordinateSet()
    for k, i in enumerate(idx):
        state.setTime(float(times[i]))
        solver.assemble(state) if k == 0 or every > 1 else solver.track(state)
        for c in COORDINATES:
            out[c][i] = cs.get(c).getValue(state)
    return times, out


def _check_ik_reproduces_q(h5, res, *, tol_deg=0.5):
    times, coords = _ik(res.files["osim"], res.files["trc"], "m7_")
    with h5py.File(h5) as f:
        q = f["coordinates/q"][()]
        stance = f["coordinates/stance"].asstr()[()]
        np.testing.assert_allclose(times, f["coordinates/time"][()], atol=1e-12)
    q_os = q_from_opensim(coords, stance)
    both = np.isfinite(q) & np.isfinite(q_os)
    # every coordinate slippipe has is compared on most of its frames
    assert np.all(both.sum(axis=0) >= 0.8 * np.isfinite(q).sum(axis=0))
    err = np.degrees(np.abs(q_os - q))[both]
    assert err.max() < tol_deg, err.max()
    return float(err.max())


@pytest.mark.slow
def test_opensim_ik_reproduces_q_on_samples(samples):
    """OpenSim IK of the exported model on the exported (7-link chain) joint-centre markers gives slippipe's q."""
    worst = max(_check_ik_reproduces_q(h5, res) for h5, res in samples)
    assert worst < 1e-3  # solver accuracy 1e-10: the chain markers are exact, so the match is too


@pytest.mark.slow
@pytest.mark.parametrize("c3d", PIG_WALKS, ids=lambda p: p.stem)
def test_opensim_ik_reproduces_q_on_public_pig_walk(tmp_path, c3d):
    if not c3d.is_file():
        pytest.skip("shared public data absent")
    (h5,) = _ingest([c3d], tmp_path / "p")
    res = export_trial(h5, tmp_path / "o", to="opensim")
    assert _check_ik_reproduces_q(h5, res) < 1e-3


@pytest.mark.slow
def test_ik_tool_from_the_exported_setup(one_sample, tmp_path):
    """``opensim-cmd run-tool <id>_ik_setup.xml`` path: the tool's result equals the solver's on the same markers.

    (The issue's std::bad_alloc: ``InverseKinematicsTool.setModel(model)``
    keeps a raw pointer; a Python ``Model`` collected before ``run()`` leaves
    it dangling (a segfault or bad_alloc here). The setup file names the model
    file, so the tool owns the model it loads.)
    """
    h5, res = one_sample[0]
    work = tmp_path / "ik"
    shutil.copytree(res.files["osim"].parent, work)
    cwd = os.getcwd()
    try:
        os.chdir(work)
        assert osim.InverseKinematicsTool(res.files["ik_setup"].name).run()
    finally:
        os.chdir(cwd)
    table = osim.TimeSeriesTable(str(work / f"{res.trial_id}_ik.mot"))
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    t = np.array(table.getIndependentColumn())
    mat = table.getMatrix().to_numpy()
    tool = {lab: mat[:, j] for j, lab in enumerate(table.getColumnLabels())}
    times, ref = _ik(res.files["osim"], res.files["trc"], "m7_")    # the setup tracks the chain markers
    idx = np.abs(times[:, None] - t[None, :]).argmin(axis=0)
    for c in COORDINATES:
        if c in ("hip_tx", "hip_ty"):
            np.testing.assert_allclose(tool[c], ref[c][idx], atol=1e-5)
        else:
            np.testing.assert_allclose(tool[c], np.degrees(ref[c][idx]), atol=1e-3)


def _numpy_ik(res, h5, frames):
    """Independent IK: scipy least squares of the same chain on the slp_ markers (no OpenSim)."""
    from scipy.optimize import least_squares

    model = osim.Model(str(res.files["osim"]))
    model.initSystem()
    ms = model.getMarkerSet()
    loc = {ms.get(i).getName(): ms.get(i).get_location().to_numpy() for i in range(ms.getSize())}
    from slippipe.model.params import from_height_mass

    p = from_height_mass(1.7, 70.0).replace(
        thigh_length=float(np.linalg.norm(model.getJointSet().get("knee_l").get_frames(0).get_translation()
                                          .to_numpy())),
        shank_length=float(np.linalg.norm(model.getJointSet().get("ankle_l").get_frames(0).get_translation()
                                          .to_numpy())),
        hat_length=float(loc["m7_trunk_top"][1]),
        heel_x=float(loc["m7_left_heel"][0]), heel_y=float(loc["m7_left_heel"][1]),
        toe_x=float(loc["m7_left_toe"][0]), toe_y=float(loc["m7_left_toe"][1]))
    _, data, _ = _trc_markers(res.files["trc"])
    names = ["mid_hip", "trunk_top"] + [f"{s}_{k}" for s in ("left", "right")
                                        for k in ("hip", "knee", "ankle", "heel", "toe")]
    sol = {}
    x0 = None
    for i in frames:
        target = {n: data[f"slp_{n}"][i, :2] for n in names}

        def resid(x):
            # forward kinematics written here (model.md 1.1: e(beta) = (-sin beta, cos beta) points up a segment)
            up = lambda b: np.array([-np.sin(b), np.cos(b)])  # noqa: E731
            rot = lambda b, v: np.array([np.cos(b) * v[0] - np.sin(b) * v[1], np.sin(b) * v[0] + np.cos(b) * v[1]])  # noqa: E731,E501
            hip = np.array([x[1], x[2]])
            pts = {"mid_hip": hip, "trunk_top": hip + p.hat_length * up(x[0])}
            for j, s in enumerate(("left", "right")):
                th = x[0] + x[3 + 3 * j]
                sh = th - x[4 + 3 * j]
                ft = sh + x[5 + 3 * j]
                knee = hip - p.thigh_length * up(th)
                ankle = knee - p.shank_length * up(sh)
                pts.update({f"{s}_hip": hip, f"{s}_knee": knee, f"{s}_ankle": ankle,
                            f"{s}_heel": ankle + rot(ft, (p.heel_x, p.heel_y)),
                            f"{s}_toe": ankle + rot(ft, (p.toe_x, p.toe_y))})
            return np.concatenate([pts[n] - target[n] for n in names])

        if x0 is None:
            x0 = np.r_[0.0, target["mid_hip"], np.zeros(6)]
        r = least_squares(resid, x0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        x0 = r.x
        sol[i] = r.x
    return sol


@pytest.mark.slow
def test_opensim_ik_on_measured_joint_centres_matches_independent_ik(samples):
    """On slippipe's measured joint centres (slp_), OpenSim IK equals a scipy least-squares IK of the same chain.

    This checks that OpenSim reads the model's geometry and markers as
    exported; how far that least-squares pose is from slippipe's
    direction-based q is reported in docs/opensim.md.
    """
    h5, res = next((h, r) for h, r in samples if "coordinates" in r.files)  # a trial with trunk markers
    times, coords = _ik(res.files["osim"], res.files["trc"], "slp_")
    frames = np.flatnonzero(np.all(np.isfinite(np.column_stack(list(coords.values()))), axis=1))[::25]
    ref = _numpy_ik(res, h5, frames)
    for i in frames:
        got = np.array([coords[c][i] for c in COORDINATES])
        np.testing.assert_allclose(np.degrees(got[[0, 3, 4, 5, 6, 7, 8]]),
                                   np.degrees(ref[i][[0, 3, 4, 5, 6, 7, 8]]), atol=0.01)
        np.testing.assert_allclose(got[1:3], ref[i][1:3], atol=1e-5)


# ----------------------------------------------------------------------------------------------
# Inverse dynamics
# ----------------------------------------------------------------------------------------------
def _cross(r, f):
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


def _up(beta):
    return np.stack([-np.sin(beta), np.cos(beta)], axis=-1)


def _rot(beta, v):
    c, s = np.cos(beta), np.sin(beta)
    return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]], axis=-1)


def _bottom_up(model_file, coords_file, grf_file, side):
    """Planar Newton-Euler from the foot up, with the geometry read back from the .osim (no slippipe code).

    The coordinates and their first two derivatives come from the quintic GCV
    splines that OpenSim's ID tool fits (``GCVSplineSet(5, ...)``), so both
    computations see the same kinematics; everything else (segment kinematics,
    Newton-Euler, the loads) is written out here.

    Returns the frame times and the generalized forces of the side's ankle,
    knee and hip coordinates (N*m).
    """
    g = 9.81
    model = osim.Model(str(model_file))
    model.initSystem()
    S = side[0]
    body = {k: model.getBodySet().get(f"{k}_{S}") for k in ("thigh", "shank", "foot")}
    mass = {k: b.getMass() for k, b in body.items()}
    com = {k: b.getMassCenter().to_numpy()[:2] for k, b in body.items()}
    inertia = {k: b.getInertia().getMoments().to_numpy()[2] for k, b in body.items()}
    l_t = -model.getJointSet().get(f"knee_{S}").get_frames(0).get_translation().to_numpy()[1]
    l_s = -model.getJointSet().get(f"ankle_{S}").get_frames(0).get_translation().to_numpy()[1]
    t, _ = _sto(coords_file)
    splines = osim.GCVSplineSet(5, osim.Storage(str(coords_file)))

    def spl(name):
        sp = splines.get(name)
        out = np.empty((3, t.size))
        for i, ti in enumerate(t):
            x = osim.Vector(1, float(ti))
            out[:, i] = (sp.calcValue(x), sp.calcDerivative(osim.StdVectorInt([0]), x),
                         sp.calcDerivative(osim.StdVectorInt([0, 0]), x))
        return out

    hat, X, Y = spl("hat_tilt"), spl("hip_tx"), spl("hip_ty")
    bt = hat + spl(f"hip_flexion_{S}")                # thigh: pin about +z
    bs = bt - spl(f"knee_flexion_{S}")                # knee frames turned: flexion rotates the shank by -angle
    bf = bs + spl(f"ankle_flexion_{S}")

    def rot(b, w):
        """Rot(beta) w and its second time derivative, (n, 2) each."""
        c, s_ = np.cos(b[0]), np.sin(b[0])
        r = np.stack([c * w[0] - s_ * w[1], s_ * w[0] + c * w[1]], axis=-1)
        sr = np.stack([-r[:, 1], r[:, 0]], axis=-1)   # S Rot(beta) w
        return r, b[2][:, None] * sr - (b[1] ** 2)[:, None] * r

    H, Ha = np.column_stack([X[0], Y[0]]), np.column_stack([X[2], Y[2]])
    rt, rta = rot(bt, (0.0, 1.0))
    rs, rsa = rot(bs, (0.0, 1.0))
    K, Ka = H - l_t * rt, Ha - l_t * rta
    A, Aa = K - l_s * rs, Ka - l_s * rsa
    (wt, wta), (ws, wsa), (wf, wfa) = rot(bt, com["thigh"]), rot(bs, com["shank"]), rot(bf, com["foot"])
    ct, cs, cf = H + wt, K + ws, A + wf
    at, as_, af = Ha + wta, Ka + wsa, Aa + wfa
    tg, grf = _sto(grf_file)
    k = np.abs(tg[:, None] - t[None, :]).argmin(axis=0)
    F = np.column_stack([grf[f"{side}_ground_force_vx"][k], grf[f"{side}_ground_force_vy"][k]])
    P = np.column_stack([grf[f"{side}_ground_force_px"][k], grf[f"{side}_ground_force_py"][k]])
    Tz = grf[f"{side}_ground_torque_z"][k]
    Fa = mass["foot"] * (af + [0, g]) - F                  # force of the shank on the foot
    Ma = inertia["foot"] * bf[2] - _cross(P - cf, F) - Tz - _cross(A - cf, Fa)
    Fk = mass["shank"] * (as_ + [0, g]) + Fa               # force of the thigh on the shank
    Mk = inertia["shank"] * bs[2] + Ma - _cross(A - cs, -Fa) - _cross(K - cs, Fk)
    Fh = mass["thigh"] * (at + [0, g]) + Fk
    Mh = inertia["thigh"] * bt[2] + Mk - _cross(K - ct, -Fk) - _cross(H - ct, Fh)
    return t, {"ankle": Ma, "knee": -Mk, "hip": Mh}


def _run_id(res, work):
    shutil.copytree(res.files["osim"].parent, work)
    cwd = os.getcwd()
    try:
        os.chdir(work)
        tool = osim.InverseDynamicsTool(res.files["id_setup"].name)
        assert tool.run()
    finally:
        os.chdir(cwd)
    return _sto(work / f"{res.trial_id}_id.sto")


@pytest.mark.slow
def test_opensim_inverse_dynamics_equals_independent_newton_euler(samples, tmp_path):
    """OpenSim's ID with the exported ExternalLoads equals a planar Newton-Euler ID of the same model.

    Both use OpenSim's quintic GCV splines of the coordinates, so they must
    agree to rounding; a wrong knee sign, body parameter read, force column,
    COP or torque column shows as N*m to tens of N*m.
    """
    checked = 0
    for h5, res in samples:
        if "id_setup" not in res.files:
            continue
        t_id, tau = _run_id(res, tmp_path / res.trial_id)
        for side in ("left", "right"):
            t, ref = _bottom_up(res.files["osim"], res.files["coordinates"], res.files["grf_plates"], side)
            j = np.abs(t_id[:, None] - t[None, :]).argmin(axis=0)
            inner = np.zeros(t.size, bool)
            inner[10:-10] = True  # spline and difference end effects
            for joint in ("ankle", "knee", "hip"):
                got = tau[f"{joint}_flexion_{side[0]}_moment"][j]
                assert np.all(np.isfinite(got))
                d = np.abs(got - ref[joint])
                # same splined kinematics: they differ only by the .sto's 8 decimals (measured 5e-9 N*m)
                assert d.max() < 1e-7, (res.trial_id, side, joint, d.max())
            checked += 1
    assert checked >= 2


@pytest.mark.slow
def test_opensim_inverse_dynamics_runs_with_external_loads(samples, tmp_path):
    h5, res = next((h, r) for h, r in samples if "id_setup" in r.files)
    t, tau = _run_id(res, tmp_path / "id")
    for c in ("hip_flexion_l_moment", "knee_flexion_l_moment", "ankle_flexion_l_moment"):
        assert np.all(np.isfinite(tau[c]))
    # stance ankle: a plantarflexor moment of the order of body weight x foot length at push-off
    with h5py.File(h5) as f:
        mass = float(f.attrs["subject_mass_kg"])
    peak = max(np.max(-tau["ankle_flexion_l_moment"]), np.max(-tau["ankle_flexion_r_moment"]))
    assert 0.5 * mass < peak < 3.0 * mass  # 0.5-3 N*m/kg: the normal adult range at push-off


@pytest.mark.slow
def test_round_trips_on_all_samples(samples):
    """The adapter round trips on every sample trial (one without trunk markers)."""
    test_trc_equals_trial_markers(samples)
    test_mot_equals_trial_forces(samples)
    test_external_loads_and_model_load_in_opensim(samples)


# ----------------------------------------------------------------------------------------------
# Bad input
# ----------------------------------------------------------------------------------------------
def test_export_errors_name_the_file_and_field(one_sample, tmp_path):
    from slippipe.errors import InputFileError, ParameterError
    from slippipe.io.hdf5 import write_trial_file
    from slippipe.trial import Group

    h5, _ = one_sample[0]
    with pytest.raises(ParameterError, match="units: expected 'm' or 'mm', got 'cm'"):
        export_trial(h5, tmp_path, to="opensim", units="cm")
    with pytest.raises(ParameterError, match="frame: expected 'sagittal' or 'lab'"):
        export_trial(h5, tmp_path, to="opensim", frame="body")
    bare = write_trial_file(tmp_path / "bare.h5", {"raw": Group({})}, root_attrs={"trial_id": "bare"})
    with pytest.raises(InputFileError, match=r"bare.h5: /kinematics: missing from the trial file"):
        export_trial(bare, tmp_path, to="opensim")
    # a second mass is refused: the trial's kinetics were normalised by /subject's
    with pytest.raises(InputFileError, match=r"/subject mass: is [0-9.]+ kg \(c3d\) and --mass 80 kg disagrees"):
        export_trial(h5, tmp_path / "second", to="opensim", mass_kg=80.0)
    # no subject mass (a file without /subject and no C3D mass): the inertial model cannot be built without it
    no_mass = tmp_path / "no_mass.h5"
    shutil.copy(h5, no_mass)
    with h5py.File(no_mass, "r+") as f:
        f.attrs["subject_mass_kg"] = np.nan
        for g in ("subject", "model"):
            if g in f:
                del f[g]
    with pytest.raises(InputFileError, match=r"no_mass.h5: /subject mass_kg: .*give --mass"):
        export_trial(no_mass, tmp_path, to="opensim")
    res = export_trial(no_mass, tmp_path / "m", to="opensim", mass_kg=61.0)
    model = osim.Model(str(res.files["osim"]))
    assert model.getTotalMass(model.initSystem()) == pytest.approx(61.0, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# `slippipe export --run ik+id`: from a processed trial to OpenSim IK in one command
# ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_run_ik_id_checks_q_and_keeps_json_clean(one_sample, tmp_path):
    """OpenSim's tools run from the exported setups; the IK result is compared with /coordinates."""
    import json
    import subprocess
    import sys

    h5, _ = one_sample[0]
    out = tmp_path / "osim"
    proc = subprocess.run([sys.executable, "-m", "slippipe", "export", str(h5), "--to", "opensim", "-o", str(out),
                           "--run", "ik+id", "--json", "--no-progress"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)          # OpenSim's own printing does not reach stdout
    (trial,) = summary["trials"]
    checks = trial["summary"]["checks"]
    # the tool's accuracy is 1e-8 and the .mot has 8 decimals (deg): the chain markers give q to < 1e-3 deg
    assert checks["ik_q_max_abs_diff_deg"] < 1e-3 and checks["ik_frames"] > 100
    files = trial["summary"]["files"]
    assert Path(files["ik"]).is_file() and Path(files["id"]).is_file()
    _, tau = _sto(files["id"])
    assert {"knee_flexion_l_moment", "ankle_flexion_r_moment"} <= set(tau)


@pytest.mark.slow
def test_run_tool_failure_is_one_clear_error(one_sample, tmp_path):
    from slippipe.errors import SlippipeError
    from slippipe.export.opensim_run import run_opensim_tools

    h5, _ = one_sample[0]
    res = export_trial(h5, tmp_path / "o", to="opensim")
    setup = res.files["ik_setup"]
    text = setup.read_text()
    start = text.index("<time_range>")
    setup.write_text(text[:start] + "<time_range>100 200</time_range>" + text[text.index("</time_range>") + 13:])
    with pytest.raises(SlippipeError, match=r"_ik_setup\.xml: OpenSim's InverseKinematicsTool failed"):
        run_opensim_tools(res, run="ik")
