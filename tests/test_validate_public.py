"""The validate stage on the real public walking trials with force plates (issue 12 tests).

The default run validates one trial end to end through the stage (ingest -> validate -> /model in
the file); the slow run validates every public walk with plates and kinematics and checks the
issue's goals over the set. Measured figures: docs/validate.md.
"""

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import SHARED_PUBLIC as PUBLIC

pytestmark = pytest.mark.skipif(not PUBLIC.is_dir(), reason="shared public data not available")

#: Walking trials with force plates whose ingest gives sagittal kinematics (q) and recorded phases, one file
#: per capture: c3d.org's TYPE-4a is the capture of TYPE-2a with another plate type (the same markers), so
#: pooling both would count its phases twice; the reader tests cover both plate types.
WALKS = ["btkdata/PiG_Motion-FlatFoot-Full.c3d", "btkdata/PiG_Motion3_FF.c3d", "btkdata/FunctionalWalk.c3d",
         "biomechzoo/HC002D06.c3d", "biomechzoo/HC002D25.c3d", "c3dorg/PlugInC3D.c3d", "c3dorg/TYPE-2a.c3d",
         "c3dorg/TYPE-3.c3d", "btkdata/Gait.c3d", "c3dorg/Walk1.c3d"]


def _ingest_and_validate(tmp_path, rel, **params):
    from slippipe.runner import IngestOptions, apply_stages, ingest_file
    from slippipe.stages.validate import ValidateParams

    out = tmp_path / (Path(rel).stem + "_desc-slippipe_trial.h5")
    r = ingest_file(PUBLIC / rel, out, trial_id=Path(rel).stem, options=IngestOptions())
    assert r.status == "ok", r.to_dict()
    res = apply_stages(out, ["validate"], params={"validate": ValidateParams(**params)})
    return out, res


def test_flatfoot_walk_through_the_stage(tmp_path):
    out, res = _ingest_and_validate(tmp_path, "btkdata/PiG_Motion-FlatFoot-Full.c3d", dt=0.004)
    assert res.status == "ok", res.to_dict()
    with h5py.File(out, "r") as f:
        g = f["model"]
        for name in ("params", "constraints", "predicted/time", "predicted/q", "predicted/qdot", "predicted/grf",
                     "predicted/phase", "metrics"):
            assert name in g, name
        assert g["predicted/q"].shape[1] == 7 and g["predicted/grf"].shape[1] == 4
        assert g["predicted/q"].attrs["unit"] == "rad" and g["predicted/grf"].attrs["unit"] == "N"
        cons = g["constraints"]
        first = cons[sorted(cons)[0]]
        assert first["alpha"].shape == (6, 13)  # order 12 by default
        for a in ("theta_range", "gamma", "rmse_rad"):
            assert a in first.attrs
        m = dict(g["metrics"].attrs)
        assert len(m["q_rmse_deg"]) == 7 and len(m["q_r"]) == 7
        assert m["status"] in ("ok", "failed")
        # the subject: mass and height from the C3D, the trial's foot-frame circle fit (well conditioned here)
        p = dict(g["params"].attrs)
        assert p["source_mass"].startswith(("trial", "/subject: c3d")) and p["mass_kg"] == pytest.approx(47.5)
        assert p["source_foot"].startswith("trial circle fit")
        assert 0.35 < p["param_thigh_length"] < 0.45
    # the per-trial goals that hold on this trial (measured: docs/validate.md)
    ss = m["ss_completed_fraction_ok"]
    assert ss >= 0.9
    assert m["q_mean_rmse_deg"] <= 4.0 and max(m["q_rmse_deg"]) <= 15.0
    # measured 3.22 deg and 0.93; before single stances kept their recorded rates at the start (order 9, gamma
    # 3e-5) the model's single stance ran 37 % fast here: 6.26 deg and 0.63
    assert m["q1_rmse_time_deg"] <= 6.0
    assert 0.7 <= m["duration_ratio"] <= 1.3
    assert m["status"] == "ok", m["failure"]
    # Fn: the 0.25 BW is a goal for the median over trials; this trial gives 0.15-0.27 BW depending
    # on the upstream foot-circle fit (0.26 with R = 0.20 m), and stays within 0.1 BW of inverse dynamics
    assert m["fn_rmse_bw"] <= 0.35
    assert abs(m["fn_rmse_bw"] - m["fn_rmse_bw_id"]) <= 0.1
    assert m["fn_rmse_bw_com"] < m["fn_rmse_bw_id"]  # the plates agree with the markers' COM
    # issue 22: the model's peak F_n is a force the body produces (measured 1.63 BW against the plates' 1.07 BW:
    # the end of single stance S1_02; 2.34 BW when the double stances started from the impact map), impacts
    # are stored as impulses, the slide is its own series
    with h5py.File(out, "r") as f:
        g = f["model"]
        assert "impacts" in g and g["impacts/impulse_n_n_s"].attrs["unit"] == "N*s"
        sd = g["predicted/slip_distance"]
        assert sd.attrs["unit"] == "m" and sd.attrs["frame"] == "sagittal"
        assert np.all(np.nan_to_num(sd[()]) == 0.0)  # no slip on this walk
        assert not np.isinf(g["predicted/rcof"][()]).any()
    assert m["fn_peak_bw"] < 3.0 and m["fn_peak_ratio"] < 1.6


def test_mass_from_the_walk_when_nothing_else_gives_one(tmp_path):
    # no mass in the C3D, no participants.tsv, no static trial: the one clean plate stance gives the
    # impulse-momentum estimate (issue 22), flagged with its uncertainty, and the model uses that mass
    out, res = _ingest_and_validate(tmp_path, "c3dorg/analogfpscale03.c3d")
    with h5py.File(out, "r") as f:
        from slippipe.io.hdf5 import _read_attrs

        subj = _read_attrs(f["subject"])
        params = _read_attrs(f["model/params"]) if "model/params" in f else {}
    assert subj["mass_source"] == "walking trial estimate" and subj["mass_is_estimate"]
    # a 606 N peak vertical force on one plate: a 45-70 kg walker (peaks of 1.0-1.3 body weights)
    assert 45.0 < subj["mass_kg"] < 70.0 and subj["mass_uncertainty_kg"] >= 0.02 * subj["mass_kg"]
    if res.status == "ok":
        assert params["mass_kg"] == subj["mass_kg"] and "estimate" in params["source_mass"]


def test_no_mass_is_invented(tmp_path):
    # no plates, no mass in the C3D: /subject says the mass is unknown and why (never a guess), and validate
    # refuses the trial (no kinetics to fit against; build_subject's own "--mass" refusal: test_validate.py)
    out, res = _ingest_and_validate(tmp_path, "c3dorg/test1.c3d")
    with h5py.File(out, "r") as f:
        from slippipe.io.hdf5 import _read_attrs

        subj = _read_attrs(f["subject"])
        problems = list(_read_attrs(f).get("problems", []))
    assert np.isnan(subj["mass_kg"]) and subj["mass_source"] == "unknown"
    assert any("body mass unknown" in p and "--mass" in p and "no force plates" in p for p in problems)
    assert res.status == "refused"


def _validate_all(tmp_path, **params):
    rows = []
    for rel in WALKS:
        if not (PUBLIC / rel).is_file():
            continue
        out, res = _ingest_and_validate(tmp_path, rel, **params)
        if res.status != "ok":
            continue
        with h5py.File(out, "r") as f:
            m = dict(f["model/metrics"].attrs)
            table = {k: f["model/phases"][k][()] for k in ("kind", "completed_fraction", "status")}
            pred = {k: f["model/predicted"][k][()] for k in ("grf", "phase", "tracking_residual")}
            assert f["model/predicted/tracking_residual"].attrs["unit"] == "rad/s^2"
        rows.append((rel, m, table, pred))
    return rows


@pytest.mark.slow
def test_public_walks_double_stance_with_the_contact_consistent_law(tmp_path):
    """The default --ds-law qp: every recorded double stance completes, with both feet's forces physical on every sample."""
    rows = _validate_all(tmp_path)  # the default law is "qp"
    assert len(rows) >= 8
    n_ds = n_res = 0
    for rel, m, table, pred in rows:
        kinds = np.asarray(table["kind"]).astype(str)
        status = np.asarray(table["status"]).astype(str)
        ds = np.isin(kinds, ["S2"])
        n_ds += int(ds.sum())
        assert np.all(status[ds] == "ok"), rel  # measured: 46 of 46 double stances complete
        names = np.asarray(pred["phase"]).astype(str)
        grf = pred["grf"]
        weight = np.nanmax(grf[:, 1] + grf[:, 3])  # at least one body weight
        in_ds = np.array([n.startswith("S2") for n in names])
        fx_st, fn_st, fx_sw, fn_sw = grf[in_ds].T
        assert np.all(fn_st >= -1e-6 * weight) and np.all(fn_sw >= -1e-6 * weight), rel
        assert np.all(np.abs(fx_st) <= 0.8 * fn_st + 1e-6 * weight), rel
        assert np.all(np.abs(fx_sw) <= 0.8 * fn_sw + 1e-6 * weight), rel
        res = pred["tracking_residual"][in_ds]
        assert np.all(np.isfinite(res)) and np.all(res >= 0)
        n_res += int(np.sum(res > 1.0))  # the measured double stance cannot be tracked exactly: it is reported
    assert n_ds >= 40
    assert n_res > 0


@pytest.mark.slow
def test_public_walks_meet_the_goals(tmp_path):
    rows = []
    for rel in WALKS:
        if not (PUBLIC / rel).is_file():
            continue
        out, res = _ingest_and_validate(tmp_path, rel)
        if res.status != "ok":
            continue
        with h5py.File(out, "r") as f:
            m = dict(f["model/metrics"].attrs)
            table = {k: f["model/phases"][k][()] for k in ("kind", "completed_fraction")}
        rows.append((rel, m, table))
    assert len(rows) >= 8
    kinds = np.concatenate([np.asarray(t["kind"]).astype(str) for _, _, t in rows])
    done = np.concatenate([t["completed_fraction"] for _, _, t in rows])
    ss = np.isin(kinds, ["S1", "S3"])
    frac_ss = float(np.mean(done[ss] >= 0.9))
    q_mean = np.array([m["q_mean_rmse_deg"] for _, m, _ in rows], dtype=float)
    q_max = np.array([np.nanmax(m["q_rmse_deg"]) for _, m, _ in rows], dtype=float)
    q1 = np.array([m["q1_rmse_time_deg"] for _, m, _ in rows], dtype=float)
    dur = np.array([m["duration_ratio"] for _, m, _ in rows], dtype=float)
    fn = np.array([m["fn_rmse_bw"] for _, m, _ in rows], dtype=float)
    fn_id = np.array([m["fn_rmse_bw_id"] for _, m, _ in rows], dtype=float)
    ok = np.isfinite(fn) & np.isfinite(fn_id)
    # the goals, per trial where the wording allows (measured with the defaults, order 12 and
    # gamma auto, single stances from their recorded rates, docs/validate.md): 42 of 42 single stances reach
    # 90 %, median mean q RMSE 1.32 deg, worst joint 4.6 deg, real-time q1 1.4-5.6 deg per trial, duration ratio
    # 0.89-1.12 per trial, median Fn RMSE 0.174 BW against the inverse dynamics' 0.172 BW, status ok on 9 of 9
    assert frac_ss >= 0.9
    assert np.nanmedian(q_mean) <= 4.0
    assert np.nanmax(q_max) <= 15.0
    assert np.nanmax(q1) <= 6.0
    assert np.all((dur >= 0.7) & (dur <= 1.3))
    assert np.median(fn[ok]) <= 0.25
    assert abs(np.median(fn[ok]) - np.median(fn_id[ok])) <= 0.1
    assert sum(m["status"] == "ok" for _, m, _ in rows) >= 8
    assert all(math.isfinite(m["completed_fraction"]) for _, m, _ in rows)
