"""slippipe summary (issue 27): curves, spatiotemporal parameters and SPM against independent computations."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from conftest import copy_samples, run_slippipe

from slippipe.io.hdf5 import read_group

ROOT = Path(__file__).resolve().parents[1]
BTK = ROOT / "raw" / "sub-btk01"


@pytest.fixture(scope="module")
def processed(samples_ingested, tmp_path_factory):
    """The sample walk sub-btk01 ingested (real trial: Vicon Nexus, Plug-in Gait, two plates)."""
    if not BTK.exists():
        pytest.skip("raw/sub-btk01 is absent")
    return copy_samples(samples_ingested, tmp_path_factory.mktemp("p") / "p", ["sub-btk01"])


@pytest.fixture(scope="module")
def summary(processed, tmp_path_factory):
    from slippipe.summary import summarise_dataset

    out = tmp_path_factory.mktemp("s")
    return summarise_dataset([processed], out, page=False), out


def _trial(processed) -> Path:
    return next(processed.rglob("*_trial.h5"))


def test_curve_equals_numpy_interp_between_stored_strikes(processed, summary):
    """Left knee flexion, first cycle: a direct numpy.interp of the stored angle between the stored strikes."""
    res, out = summary
    with h5py.File(_trial(processed)) as f:
        t = f["kinematics/time"][()]
        knee = np.degrees(f["kinematics/flexion/left_knee"][()])
        g = f["steps"]
        side = g["side"].asstr()[()]
        strikes = np.sort(g["strike_time"][()][side == "left"])
        off = g["off_time"][()][side == "left"][np.argsort(g["strike_time"][()][side == "left"])][0]
    expected = np.interp(np.linspace(strikes[0], strikes[1], 101), t, knee)
    c = pd.read_parquet(out / "dataset_curves.parquet")
    got = c[(c.variable == "knee_flexion") & (c.side == "left") & (c.cycle == 0) & (c.phase == "cycle")]
    assert len(got) == 101 and (got["unit"] == "deg").all()
    np.testing.assert_allclose(got["percent"], np.arange(101.0))
    rms = float(np.sqrt(np.mean((got["value"].to_numpy() - expected) ** 2)))
    assert rms < 1e-9, rms        # same samples and interpolation: exact (the bar is 1 deg RMS)
    stance = c[(c.variable == "knee_flexion") & (c.side == "left") & (c.cycle == 0) & (c.phase == "stance")]
    np.testing.assert_allclose(stance["value"], np.interp(np.linspace(strikes[0], off, 101), t, knee), atol=1e-9)
    # the CSV beside it holds the same rows
    csv = pd.read_csv(out / "dataset_curves.csv")
    assert len(csv) == len(c) and list(csv.columns) == list(c.columns)


def test_spatiotemporal_against_events_and_heel_marker_by_hand(processed, summary):
    """Cadence, stride time from the events; stride length from the raw RHEE marker; within 2 %."""
    res, out = summary
    st = pd.read_parquet(out / "dataset_spatiotemporal.parquet")
    row = st[st.side == "right"].iloc[0]
    with h5py.File(_trial(processed)) as f:
        g = f["steps"]
        side = g["side"].asstr()[()]
        strikes = np.sort(g["strike_time"][()][side == "right"])
        offs = np.sort(g["off_time"][()][side == "right"])
        labels = list(f["raw/points/labels"].asstr()[()])
        heel = read_group(f.filename, "raw/points/xyz").data[:, labels.index("RHEE")]   # SI, lab (format 3)
        pt = f["raw/points/time"][()]
    stride = np.diff(strikes)                       # by hand: right strike to right strike
    assert row["stride_time_s"] == pytest.approx(stride.mean(), rel=0.02)
    assert row["cadence_steps_min"] == pytest.approx(120.0 / stride.mean(), rel=0.02)
    hx = [np.interp(s, pt, heel[:, 0]) for s in strikes]
    hz = [np.interp(s, pt, heel[:, 2]) for s in strikes]
    length = np.hypot(np.diff(hx), np.diff(hz)).mean()   # raw marker, not the filtered joint centre
    assert row["stride_length_m"] == pytest.approx(length, rel=0.02)
    stance = np.mean([(o - s) / (e - s) * 100 for s, e, o in zip(strikes[:-1], strikes[1:], offs) if s < o < e])
    assert row["stance_pct"] == pytest.approx(stance, rel=0.02)
    # a stride is the sum of its two steps (Nexus' step length)
    both = st.set_index("side")
    assert both.loc["left", "step_length_m"] + both.loc["right", "step_length_m"] == pytest.approx(
        0.5 * (both.loc["left", "stride_length_m"] + both.loc["right", "stride_length_m"]), rel=0.03)


def _smooth_curves(rng, n: int, offset: float = 0.0) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    x = gaussian_filter1d(rng.normal(size=(n, 101)), 4.0, axis=1, mode="nearest") * 10.0
    x[:, 20:41] += offset                           # a known offset over 20-40 % of the cycle
    return x


def test_spm_equals_spm1d_and_finds_the_planted_difference():
    spm1d = pytest.importorskip("spm1d")
    from slippipe.summary.spm import compare_curves

    rng = np.random.default_rng(27)
    a, b = _smooth_curves(rng, 15, offset=3.0), _smooth_curves(rng, 15)
    res = compare_curves(a, b, percent=np.arange(101.0))
    ref = spm1d.stats.ttest2(a, b).inference(0.05, two_tailed=True)
    np.testing.assert_allclose(res.t, ref.z, rtol=0, atol=1e-12)
    assert res.t_critical == pytest.approx(ref.zstar, rel=1e-12)
    # the t statistic itself, by hand (pooled variance)
    sp = np.sqrt(((a.var(0, ddof=1) + b.var(0, ddof=1)) / 2) * (2 / 15))
    np.testing.assert_allclose(res.t, (a.mean(0) - b.mean(0)) / sp, rtol=1e-10)
    assert res.clusters, "the planted offset was not found"
    for cl in res.clusters:                         # found where planted (threshold crossings within 1 %)...
        assert 19.0 <= cl["start_pct"] and cl["end_pct"] <= 41.0 and cl["sign"] == 1, cl
    covered = sum(cl["end_pct"] - cl["start_pct"] for cl in res.clusters)
    assert covered >= 15.0, res.clusters            # ...over most of 20-40 %
    null = compare_curves(_smooth_curves(rng, 15), _smooth_curves(rng, 15), percent=np.arange(101.0))
    assert not null.clusters
    paired = compare_curves(a, b, paired=True)
    np.testing.assert_allclose(paired.t, spm1d.stats.ttest_paired(a, b).inference(0.05).z, atol=1e-12)


def test_summary_cli_single_condition_and_without_spm1d(processed, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from slippipe import cli as cli_mod
    from slippipe.summary import dataset

    monkeypatch.setattr(dataset, "spm_available", lambda: False)
    out = tmp_path / "s"
    r = CliRunner().invoke(cli_mod.cli, ["summary", str(processed), "-o", str(out), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["n_trials"] == 1 and "one condition" in info["spm_note"]
    for name in ("dataset_curves", "dataset_spatiotemporal", "dataset_spatiotemporal_summary", "dataset_exclusions"):
        assert (out / f"{name}.parquet").is_file() and (out / f"{name}.csv").is_file()
    html = (out / "summary.html").read_text()
    assert "data:image/png;base64," in html and 'id="spatiotemporal"' in html
    # two conditions without spm1d: the tables are written and the page says how to get the figure
    res = dataset._spm_comparisons(pd.DataFrame(), ["a", "b"], [("knee_flexion", "cycle")], "auto", 0.05)
    assert res == ([], dataset.SPM_INSTALL_HINT)


def test_conditions_from_tsv_and_entities(tmp_path):
    from types import SimpleNamespace

    from slippipe.errors import ParameterError
    from slippipe.summary.conditions import assign_conditions, read_tsv_tables

    (tmp_path / "participants.tsv").write_text("participant_id\tgroup\nsub-01\tyoung\nsub-02\told\n")
    parts, sess = read_tsv_tables([tmp_path])
    trials = [SimpleNamespace(trial_id=f"sub-{p}_task-{t}", participant=p, session="", calibration_role="",
                              entities={"task": t}, source_c3d="") for p in ("01", "02") for t in ("dry", "oily")]
    by_group, how = assign_conditions(trials, "auto", parts, sess)
    assert by_group["sub-01_task-oily"] == "young" and by_group["sub-02_task-dry"] == "old" and "group" in how
    by_task, _ = assign_conditions(trials, "task", parts, sess)
    assert by_task["sub-02_task-oily"] == "oily"
    assert set(assign_conditions(trials, "none")[0].values()) == {"all"}
    with pytest.raises(ParameterError, match="not a BIDS entity"):
        assign_conditions(trials, "floor", parts, sess)


def _h5py():
    """h5py able to read slippipe's compressed datasets (Blosc through hdf5plugin, when installed)."""
    try:
        import hdf5plugin  # noqa: F401 - registers the Blosc filter
    except ImportError:
        pass
    return h5py


@pytest.fixture(scope="module")
def validated(processed, tmp_path_factory):
    """sub-btk01 ingested and validated (the model's closed-loop prediction in /model/predicted)."""
    from slippipe.summary import summarise_dataset

    out = tmp_path_factory.mktemp("v")
    shutil.copytree(processed, out / "p")
    run_slippipe("validate", out / "p", "--no-progress")
    res = summarise_dataset([out / "p"], out / "s", page=False, spm_variables="")
    return next((out / "p").rglob("*_trial.h5")), res


def test_model_curve_equals_numpy_interp_of_the_stored_prediction(validated):
    """model_q3 (knee) and model_grf_normal: a direct numpy.interp of /model/predicted between the stored strikes."""
    path, res = validated
    with _h5py().File(path) as f:
        g = f["model/predicted"]
        order = np.argsort(g["time"][()], kind="stable")      # phases are stored one after the other
        t = g["time"][()][order]
        q = np.degrees(g["q"][()][order])
        stance_side = g["stance_side"].asstr()[()][order]
        grf = g["grf"][()][order]
        mass = float(f["subject"].attrs["mass_kg"])
        s = f["steps"]
        side = s["side"].asstr()[()]
        strike, off = s["strike_time"][()], s["off_time"][()]
    c = res.curves
    got = c[(c.variable == "model_q3") & (c.phase == "cycle")]
    assert got.groupby(["side", "cycle"]).ngroups >= 2, "no model cycle to check"
    n_checked = 0
    for (foot, cyc), curve in got.groupby(["side", "cycle"]):
        k = np.argsort(strike[side == foot])
        t0, t1 = strike[side == foot][k][cyc], strike[side == foot][k][cyc + 1]
        expected = np.interp(np.linspace(t0, t1, 101), t, q[:, 2])
        rms = float(np.sqrt(np.mean((curve["value"].to_numpy() - expected) ** 2)))
        assert rms < 1e-9, (foot, cyc, rms)         # the bar is 1 deg RMS; same samples: exact
        n_checked += 1
    # the model's normal force on the stance foot, in body weights of /subject's mass, over the stance
    fn = np.where(stance_side == "left", grf[:, 1], grf[:, 3]) / (mass * 9.80665)
    k = np.argsort(strike[side == "left"])
    t0, t_off = strike[side == "left"][k][0], off[side == "left"][k][0]
    stance = c[(c.variable == "model_grf_normal") & (c.phase == "stance") & (c.side == "left") & (c.cycle == 0)]
    assert len(stance) == 101
    np.testing.assert_allclose(stance["value"], np.interp(np.linspace(t0, t_off, 101), t, fn), atol=1e-9)
    assert 0.9 < np.nanmax(stance["value"]) < 1.6        # a walking stance's peak: about 1.0-1.3 body weights
    assert n_checked >= 2


# walk, slip-recovery, slip-fall (with hip calibration trials), and a real walk with microslips and slides under 1 cm
SIMS = ("sub-sim01", "sub-sim02", "sub-sim04", "sub-btk02")


@pytest.fixture(scope="module")
def sims(samples_ingested, tmp_path_factory):
    """The simulated walk, slip-recovery and slip-fall and btk02 ingested, and their summary (issue 26 item 6)."""
    if not all((ROOT / "raw" / s).exists() for s in SIMS):
        pytest.skip("raw/sub-sim01, sub-sim02 or sub-sim04 is absent")
    from slippipe.summary import summarise_dataset

    out = tmp_path_factory.mktemp("sims")
    copy_samples(samples_ingested, out / "p", SIMS)
    return out / "p", summarise_dataset([out / "p"], out / "s", spm_variables="knee_flexion", page=False), out / "s"


def test_slip_tables_count_the_slips_tables(sims):
    """dataset_slips / dataset_slip_trials equal counts made directly from each trial's /slips and /outcome."""
    processed, res, out = sims
    expect = {}
    for path in sorted(processed.rglob("*_trial.h5")):
        with _h5py().File(path) as f:
            if f.attrs.get("calibration_role"):
                continue
            g = f["slips"]
            cls = g["class"].asstr()[()] if "class" in g else np.array([], dtype=str)
            dist = np.abs(g["distance_m"][()]) if "distance_m" in g else np.zeros(0)
            speed = np.abs(g["peak_velocity_m_s"][()]) if "peak_velocity_m_s" in g else np.zeros(0)
            real = np.isin(cls, ["microslip", "slide", "slip"])
            expect[str(f.attrs["trial_id"])] = {
                "n": {c: int((cls == c).sum()) for c in ("microslip", "slide", "slip")}, "dist": dist[real],
                "speed": speed[real], "outcome": f["outcome"].attrs["outcome"]}
    assert len(expect) == 4, sorted(expect)                  # the two hip calibration trials are left out
    tr = pd.read_parquet(out / "dataset_slip_trials.parquet").set_index("trial")
    for tid, e in expect.items():
        row = tr.loc[tid]
        assert {c: int(row[f"n_{c}"]) for c in e["n"]} == e["n"], tid
        assert int(row["n_slips"]) == e["dist"].size and row["outcome"] == e["outcome"]
        if e["dist"].size:
            assert row["max_distance_m"] == pytest.approx(e["dist"].max(), abs=1e-12)
            assert row["max_peak_speed_m_s"] == pytest.approx(e["speed"].max(), abs=1e-12)
    # the truth of the samples: the walk has no slip, the recovery one slide, the fall ends in a fall
    by_task = {tid.split("_task-")[1].split("_")[0]: tid for tid in expect if "sim" in tid}
    assert sum(expect[by_task["walk"]]["n"].values()) == 0
    assert expect[by_task["sliprecovery"]]["n"]["slide"] >= 1
    assert [expect[by_task[k]]["outcome"] for k in ("walk", "sliprecovery", "slipfall")] == \
        ["no slip", "slip, recovered", "fall"]
    btk = tr.loc[next(tid for tid in expect if "btk02" in tid)]
    assert btk["n_microslip"] >= 1 and btk["n_no_slip_rows"] >= 1      # the sub-1-cm slides are counted apart
    assert btk["n_rows"] == btk["n_slips"] + btk["n_no_slip_rows"]
    ds = pd.read_parquet(out / "dataset_slips.parquet")
    csv = pd.read_csv(out / "dataset_slips.csv")
    assert list(csv.columns) == list(ds.columns) and len(csv) == len(ds)
    np.testing.assert_allclose(csv["median_distance_m"], ds["median_distance_m"], rtol=1e-12)
    per = ds[ds.level == "participant"].set_index("participant")
    for tid, e in expect.items():
        pid = tid.split("_")[0].removeprefix("sub-")
        row = per.loc[pid]
        assert row["n_trials"] == 1 and row["n_slips"] == e["dist"].size
        assert row["slips_per_trial"] == pytest.approx(e["dist"].size)
        assert row["trials_with_any_slip"] == int(e["dist"].size > 0)
        for c, n in e["n"].items():
            assert row[f"n_{c}"] == n and row[f"trials_with_{c}"] == int(n > 0)
        if e["dist"].size:
            assert row["median_distance_m"] == pytest.approx(np.median(e["dist"]), abs=1e-12)
            assert row["max_peak_speed_m_s"] == pytest.approx(e["speed"].max(), abs=1e-12)
        else:
            assert np.isnan(row["median_distance_m"])
    # observed against predicted: every trial counted once; ingest only, so no prediction yet, and it says why
    conf = pd.read_parquet(out / "dataset_outcomes.parquet")
    assert conf["n_trials"].sum() == 4
    got = {(r.observed, r.predicted): r.n_trials for r in conf.itertuples() if r.n_trials}
    from collections import Counter

    assert got == dict(Counter((e["outcome"], "not predicted") for e in expect.values()))
    cond = ds[ds.level == "condition"].set_index("condition")     # per condition (the BIDS task): walk has two trials
    assert cond.loc["walk", "n_trials"] == 2 and cond.loc["walk", "n_microslip"] == btk["n_microslip"]
    assert (tr["predicted_source"] == "no /hzd (run slippipe validate)").all()
    assert "dataset_slips" in res.files.get("dataset_slips.parquet", Path()).name


def test_predicted_outcome_from_the_hzd_recovery_chain():
    from slippipe.summary.slips import predicted_outcome

    assert predicted_outcome({}, {"recovery": "success"}) == ("slip, recovered", "/hzd attr recovery = success")
    assert predicted_outcome({}, {"recovery": "failure"})[0] == "fall"
    assert predicted_outcome({"predicted_outcome": "fall"}, {"recovery": "success"})[0] == "fall"
    got, why = predicted_outcome({}, {"verdict": "no fixed point",
                                      "problems": ["hzd: other", "hzd: no recovery chain: no fixed point"]})
    assert got == "not predicted" and why == "no recovery chain: no fixed point"
    assert predicted_outcome({}, {}) == ("not predicted", "no /hzd (run slippipe validate)")


ZOO_PUBLIC = ROOT.parent / "shared" / "data" / "public" / "biomechzoo"     # the developers' public C3D set
ZOO_TRIALS = {"static": "HC002D02.c3d", "straight": "HC002D06.c3d", "turn": "HC002D25.c3d"}


@pytest.fixture(scope="module")
def zoo_straight_turn(tmp_path_factory):
    """biomechzoo's HC002D: a straight walk and a turning walk (and the static), as BIDS tasks of one session."""
    src = ZOO_PUBLIC
    if not all((src / f).exists() for f in ZOO_TRIALS.values()):
        pytest.skip("the public biomechzoo trials are absent")
    from slippipe.summary import summarise_dataset

    out = tmp_path_factory.mktemp("zoo")
    motion = out / "raw" / "sub-HC002D" / "ses-01" / "motion"
    motion.mkdir(parents=True)
    for task, name in ZOO_TRIALS.items():
        shutil.copy(src / name, motion / f"sub-HC002D_ses-01_task-{task}_run-01_tracksys-vicon_motion.c3d")
    run_slippipe("ingest", out / "raw", "-o", out / "p", "--no-progress")
    res = summarise_dataset([out / "p"], out / "s", condition="task", spm_variables="knee_flexion,grf_normal:stance",
                            page=False)
    return res


def test_biomechzoo_straight_against_turn(zoo_straight_turn):
    """Turning against walking straight (one trial each): slower, shorter strides, same cadence; SPM = spm1d."""
    spm1d = pytest.importorskip("spm1d")
    res = zoo_straight_turn
    live = {c for t, c in res.conditions.items() if "static" not in t}
    assert live == {"straight", "turn"} and res.conditions["sub-HC002D_ses-01_task-static_run-01"] == "static"
    st = res.spatiotemporal.set_index(["condition", "side"])
    for side in ("left", "right"):
        s, t = st.loc[("straight", side)], st.loc[("turn", side)]
        # measured: speed 1.32/1.31 -> 1.13/1.13 m/s (-14 %), stride 1.18/1.17 -> 1.03/1.01 m (-13 %),
        # cadence 134.5/134.1 -> 132.0/134.4 steps/min, stance 58.2/58.4 -> 59.0/59.0 %
        assert t["walking_speed_m_s"] < 0.92 * s["walking_speed_m_s"], side
        assert t["stride_length_m"] < 0.92 * s["stride_length_m"], side
        assert t["cadence_steps_min"] == pytest.approx(s["cadence_steps_min"], rel=0.03), side
        assert t["stance_pct"] == pytest.approx(s["stance_pct"], abs=2.0), side
    # the left step of the turn is twice as wide (0.138 against 0.067 m); the right one is not (0.065, 0.065)
    assert st.loc[("turn", "left"), "step_width_m"] > 1.5 * st.loc[("straight", "left"), "step_width_m"]
    assert st.loc[("turn", "right"), "step_width_m"] == pytest.approx(st.loc[("straight", "right"),
                                                                              "step_width_m"], abs=0.01)
    # SPM: the same arrays given to spm1d directly (the cycles are the observations: one trial per condition)
    done = 0
    for c in res.comparisons:
        assert "result" in c, c
        r = c["result"]
        assert c["observation"] == "cycle" and (c["condition_a"], c["condition_b"]) == ("straight", "turn")
        sel = res.curves[(res.curves.variable == c["variable"]) & (res.curves.phase == c["phase"])]
        wide = {k: np.stack([cyc.sort_values("percent")["value"].to_numpy() for _, cyc in
                             g.groupby(["trial", "side", "cycle"])]) for k, g in sel.groupby("condition")}
        a, b = wide["straight"], wide["turn"]
        keep = np.all(np.isfinite(a), axis=0) & np.all(np.isfinite(b), axis=0)
        ref = spm1d.stats.ttest2(a[:, keep], b[:, keep]).inference(0.05, two_tailed=True)
        assert (r.n_a, r.n_b) == (len(a), len(b))
        np.testing.assert_allclose(r.t, ref.z, rtol=0, atol=1e-10)
        assert r.t_critical == pytest.approx(ref.zstar, rel=1e-10)
        assert [(cl["start_pct"], cl["end_pct"]) for cl in r.clusters] == [
            tuple(float(np.arange(101.0)[keep][0] + e) for e in cl.endpoints) for cl in ref.clusters]
        done += 1
    assert done == 2
