"""The simulated-trial generator (slippipe.simulate): controller algebra, physics of the truth, file round trips.

The fast tests use the committed simulated trials (``raw/sub-sim*``, written by
``tools/make_sim_trials.py``) and short closed-loop runs; the full
``simulate_trial`` determinism check is slow.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slippipe.model import contact_solve, from_height_mass
from slippipe.simulate import SCENARIOS, simulate_trial
from slippipe.simulate.hybrid import Floor, _Mode, _Plant, build_constraints, fit_bezier, simulate_hybrid
from slippipe.simulate.scenarios import SimulationError
from slippipe.simulate.template import design_template

REPO = Path(__file__).resolve().parents[1]
TRUTHS = sorted((REPO / "raw").glob("sub-sim*/ses-01/motion/*_truth.json"))
needs_trials = pytest.mark.skipif(not TRUTHS, reason="no simulated trials in raw/ (run tools/make_sim_trials.py)")


@pytest.fixture(scope="module")
def model():
    p = from_height_mass(1.75, 70.0)
    tp = design_template(p)
    return p, tp, build_constraints(tp)


def _truths():
    return [(t, json.loads(t.read_text())) for t in TRUTHS]


# ---------------------------------------------------------------------------------------------------
# controller algebra
# ---------------------------------------------------------------------------------------------------

def test_bezier_fit_keeps_endpoints_and_slopes_and_derivatives_are_exact():
    s = np.linspace(0.0, 1.0, 201)
    y = np.column_stack([np.sin(2 * s) + s**3, np.exp(-s)])
    bz = fit_bezier(s, y, 7)
    np.testing.assert_allclose(bz(0.0)[0], y[0], atol=1e-12)
    np.testing.assert_allclose(bz(1 - 1e-15)[0], y[-1], atol=1e-9)
    for x in (0.1, 0.37, 0.8):
        h = 1e-5
        d_fd = (bz(x + h)[0] - bz(x - h)[0]) / (2 * h)
        dd_fd = (bz(x + h)[0] - 2 * bz(x)[0] + bz(x - h)[0]) / h**2
        np.testing.assert_allclose(bz(x)[1], d_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(bz(x)[2], dd_fd, rtol=1e-4, atol=1e-4)
    # a degree-7 curve reproduces a smooth function to well below a milliradian
    fit = np.array([bz(min(x, 1 - 1e-12))[0] for x in s])
    assert np.max(np.abs(fit - y)) < 1e-3


@pytest.mark.parametrize("mode,signs", [(("stick", "free"), (0, 0)), (("stick", "stick"), (0, 0)),
                                        (("slide", "free"), (1, 0)), (("stick", "slide"), (0, 1)),
                                        (("slide", "stick"), (-1, 0))])
def test_affine_dynamics_equal_the_model_contact_solve(model, mode, signs):
    """qddot = a0 + A u and F = f0 + Fu u of the controller equal slippipe.model.contact_solve."""
    p, tp, vc = model
    rng = np.random.default_rng(3)
    q = tp.q[60].copy()
    qd = rng.normal(0, 0.5, 9)
    mu = 0.3
    m = _Mode(mode[0], mode[1], s_st=float(signs[0]), s_sw=float(signs[1]), mu_st=mu, mu_sw=mu)
    a0, A, f0, Fu = _Plant(p, vc, 400.0, 40.0).affine(q, qd, m)
    for _ in range(3):
        u = rng.normal(0, 30, 6)
        ref = contact_solve(q, qd, u, p, mode=mode, mu=mu, slip_sign_st=signs[0] or None,
                            slip_sign_sw=signs[1] or None)
        np.testing.assert_allclose(a0 + A @ u, ref.qddot, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(f0 + Fu @ u, ref.forces, rtol=1e-9, atol=1e-6)


def test_short_closed_loop_is_deterministic_and_tracks(model):
    p, tp, vc = model
    a = simulate_hybrid(p, vc, tp, floor=Floor(), duration_s=0.3, dt_s=0.002)
    b = simulate_hybrid(p, vc, tp, floor=Floor(), duration_s=0.3, dt_s=0.002)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.forces, b.forces)
    assert a.outcome == "completed", a.message
    # the trailing foot lifts off in the template's double stance and the stance foot stays loaded
    offs = [e["time"] for e in a.events if e["kind"] == "foot_off"]
    assert offs and 0.05 < offs[0] < 0.2
    assert np.all(a.forces[:, 1] > 0)


# ---------------------------------------------------------------------------------------------------
# physics of the committed truth
# ---------------------------------------------------------------------------------------------------

def _frames(truth):
    fr = truth["frames"]
    return (np.array(fr["time_s"]), np.array(fr["com_m"]), np.array(fr["force_left_N"]),
            np.array(fr["force_right_N"]))


def _away_from_events(truth, t, margin):
    ok = np.ones(t.size, bool)
    for e in truth["events"]:
        ok &= np.abs(t - e["time_s"]) > margin
    for s in truth["slips"]:
        for key in ("onset_s", "end_s"):
            ok &= np.abs(t - s[key]) > margin
    return ok


@needs_trials
def test_contact_forces_equal_total_mass_times_com_acceleration():
    for path, truth in _truths():
        t, com, fl, fr = _frames(truth)
        mp = truth["model_parameters"]
        M = mp["hat_mass"] + 2 * (mp["thigh_mass"] + mp["shank_mass"] + mp["foot_mass"])
        h = t[1] - t[0]
        acc = (com[2:] - 2 * com[1:-1] + com[:-2]) / h**2
        f = (fl + fr)[1:-1]
        # the harness rope pulls the hip up (0 while slack: every trial but a fall)
        f[:, 1] += np.asarray(truth["frames"]["harness_N"])[1:-1]
        newton = M * (acc + np.array([0.0, mp["gravity"]]))
        ok = _away_from_events(truth, t[1:-1], 0.025)
        err = np.abs(f[ok] - newton[ok])
        # COM rounded to 10 um: 2 * 1e-5 m / h^2 * M ~ 14 N of rounding noise on a second difference
        assert np.percentile(err, 95) < 0.02 * M * mp["gravity"], (path.name, np.percentile(err, 95, axis=0))
        assert np.median(err) < 0.01 * M * mp["gravity"], path.name


@needs_trials
def test_normal_forces_nonnegative_and_friction_cone():
    for path, truth in _truths():
        t, _, fl, fr = _frames(truth)
        for side, f in (("left", fl), ("right", fr)):
            assert np.all(f[:, 1] >= -1e-3), path.name
            sliding = np.zeros(t.size, bool)
            for s in truth["slips"]:
                if s["side"] == side:
                    sliding |= (t > s["onset_s"] + 0.005) & (t < s["end_s"] - 0.005)
            loaded = f[:, 1] > 50.0
            stick = loaded & ~sliding
            # sticking feet: inside the dry cone (the patch's kinetic limit applies only while sliding)
            assert np.all(np.abs(f[stick, 0]) <= truth["floor"]["mu_dry"] * f[stick, 1] + 1e-2), path.name
            slide = loaded & sliding
            for s in truth["slips"]:
                if s["side"] == side and s["mu"] is not None:
                    sel = slide & (t > s["onset_s"]) & (t < s["end_s"])
                    if sel.any():
                        # Coulomb: |F_x| = mu F_n while sliding (forces rounded to 1 mN)
                        np.testing.assert_allclose(np.abs(f[sel, 0]), s["mu"] * f[sel, 1], atol=5e-3)


@needs_trials
def test_slip_distances_match_the_slip_coordinate():
    n = 0
    for path, truth in _truths():
        if truth["scenario"] not in ("walk", "slip-recovery"):
            # skating stances slide both ways (test_simulate_skating), and a fall's foot slides on after the
            # collapse: neither has a heel slip that stops and sticks
            continue
        t = np.array(truth["frames"]["time_s"])
        xs = np.array(truth["frames"]["x_s_m"])
        side = np.array(truth["frames"]["stance_side"])
        for s in truth["slips"]:
            if not s["in_capture"] or s["end_kind"] != "slip_end":
                continue
            n += 1
            assert 0.0 < s["distance_m"] < 0.3, (path.name, s)
            assert s["peak_velocity_m_s"] > 0, "forward slip expected at heel strike"
            # after the slip the slipping foot is the stance foot; its x_s is constant and equals the
            # touchdown abscissa plus the slip distance
            after = (t > s["end_s"] + 0.02) & (t < s["end_s"] + 0.1) & (side == s["side"])
            assert after.any()
            assert np.ptp(xs[after]) < 1e-6, "a sticking stance foot keeps its slip coordinate"
    if TRUTHS and not any(tr["slips"] for _, tr in _truths()):
        pytest.skip("no slip trial committed")
    assert n > 0


@needs_trials
def test_slip_recovery_follows_the_paper_sequence():
    found = False
    for path, truth in _truths():
        if truth["scenario"] != "slip-recovery":
            continue
        found = True
        names = _paper_sequence(truth["frames"]["mode"])  # S4i, S4ii and (...) named S4, repeats merged
        i = names.index("S4")
        assert names[i - 1] == "S1" and names[i + 1] == "S3" and names[i + 2] == "S1", names
        assert truth["outcome"] == "recovered"
    if not found:
        pytest.skip("no slip-recovery trial committed")


def _paper_sequence(modes):
    """Contact modes with S4i/S4ii/(...) named S4, consecutive repeats merged."""
    names = ["S4" if m.startswith("(") or m.startswith("S4") else m for m in modes]
    seq = [names[0]]
    for m in names[1:]:
        if m != seq[-1]:
            seq.append(m)
    return seq


def _main_slip(truth):
    """The largest slip inside the capture."""
    slips = [s for s in truth["slips"] if s["in_capture"]]
    assert slips, "no slip in the capture"
    return max(slips, key=lambda s: abs(s["distance_m"]))


def _check_clear_slip(truth):
    """The slip-recovery goal: an unmistakable, recovered slip (lab slips that are recovered: 5-20 cm, peak
    0.5-1.5 m/s; the events stage's minimum is 3 cm)."""
    s = _main_slip(truth)
    assert truth["outcome"] == "recovered" and truth["failure"] is None
    assert 0.05 <= s["distance_m"] <= 0.15, s
    assert 0.5 <= s["peak_velocity_m_s"] <= 1.5, s
    assert s["end_kind"] == "slip_end" and s["mu"] == truth["options"]["mu"], s
    seq = _paper_sequence(truth["frames"]["mode"])
    i = seq.index("S4")
    assert seq[i - 1:i + 3] == ["S1", "S4", "S3", "S1"], seq
    # after the recovery the walker goes on: at least two more steps after the slip, no other slip
    strikes = [e for e in truth["events"] if e["kind"] == "foot_strike" and e["time_s"] > s["end_s"]]
    assert len(strikes) >= 2, strikes
    others = [o for o in truth["slips"] if o is not s and o["in_capture"]]
    assert all(abs(o["distance_m"]) < 0.002 for o in others), others


@needs_trials
def test_committed_slip_recovery_slips_clearly_and_recovers():
    """raw/sub-sim02: measured 6.59 cm at 0.69 m/s peak over 0.21 s on mu 0.03 (2026-12-24; on mu 0.04 6.96 cm
    before the friction-sign fix of a reversing slide and 4.91 cm after it; 3.0 cm before the double-stance-slip
    weight transfer, at the events stage's 3 cm minimum)."""
    found = [tr for _, tr in _truths() if tr["scenario"] == "slip-recovery"]
    if not found:
        pytest.skip("no slip-recovery trial committed")
    for truth in found:
        _check_clear_slip(truth)


@pytest.mark.slow  # about 15 s: the closed loop simulated afresh
def test_default_slip_recovery_slips_clearly_and_recovers(tmp_path):
    """The scenario's defaults (not only the committed file) give the clear, recovered slip, from another
    slip step (measured 6.57 cm on the default mu 0.03; 4.93 cm on the former 0.04); without the weight transfer
    in double-stance slip the heel slid 3.1 cm (measured)."""
    from slippipe.simulate import scenarios

    scenarios._CACHE.clear()
    tr = simulate_trial("slip-recovery", tmp_path, slip_step=4, seed=11)
    _check_clear_slip(tr.truth_data)


# ---------------------------------------------------------------------------------------------------
# file round trips (reading is allowed in tests)
# ---------------------------------------------------------------------------------------------------

@needs_trials
def test_c3d_reads_back_with_the_truth():
    from slippipe.io.c3d import read_trial

    for path, truth in _truths():
        tr = read_trial(path.parent / truth["files"]["c3d"])
        assert tr.points.time.shape[0] == truth["capture"]["n_frames"]
        np.testing.assert_allclose(np.diff(tr.points.time), 0.01, atol=1e-9)
        assert tr.subject.mass_kg == pytest.approx(truth["options"]["mass_kg"])
        assert tr.subject.height_m == pytest.approx(truth["options"]["height_m"])
        np.testing.assert_allclose(tr.lab_rotation, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
        assert len(tr.forceplates) == len(truth["force_plates"])
        t = np.array(truth["frames"]["time_s"])
        for fp, meta in zip(tr.forceplates, truth["force_plates"]):
            f_truth = np.array(truth["frames"][f"force_{meta['side']}_N"])
            f_other = np.array(truth["frames"][f"force_{'right' if meta['side'] == 'left' else 'left'}_N"])
            fy = np.interp(t, tr.analog.time, fp.force[:, 1])
            on = (fy > 50) & _away_from_events(truth, t, 0.015)
            if truth["failure"] is not None:  # the collapsing body's feet slide off the plates
                on &= t < truth["failure"]["time_s"]
            assert on.sum() > (10 if truth["failure"] else 20)
            # the plate sees the whole load of its foot while that foot is on it (noise 0.5 N); with short steps
            # (skating: 0.32 m, the plate is 0.51 m long) or a foot sliding on (a fall) the other foot can share
            # the plate: then it sees both
            err = np.abs(fy[on] - f_truth[on, 1])
            if truth["scenario"] in ("skating", "slip-fall"):
                err = np.minimum(err, np.abs(fy[on] - f_truth[on, 1] - f_other[on, 1]))
            assert err.max() < 3.0, (path.name, err.max())
            ok_cop = np.isfinite(fp.cop[:, 0])
            cop = fp.cop[ok_cop]
            # the moment noise (0.5 N*m s.d.) moves the COP by 0.5 / F_n m: up to 16 mm at the 31 N of a collapsing
            # foot's last contact (sub-sim04, measured); 4 s.d. of it on top of 1 mm
            fn = np.abs(fp.force[ok_cop, 1])
            assert np.all(np.abs(cop[:, 0] - fp.centre[0]) <= 0.254 + 1e-3 + 2.0 / fn), path.name
        xyz = tr.points.channels["xyz"].data
        assert np.isnan(xyz).any(), "the generator leaves a few gaps"
        assert np.isfinite(xyz).mean() > 0.98


@needs_trials
def test_shoe_log_reads_back_with_its_clock_and_drops():
    from slippipe.io.forcelog import read_forcelog

    for path, truth in _truths():
        log = read_forcelog(path.parent / truth["files"]["forcelog"])
        side = json.loads((path.parent / truth["files"]["forcelog"]).with_suffix(".json").read_text())
        assert side["SamplingFrequency"] == truth["clock"]["rate_hz"]
        missing = sum(g.n_samples for g in log.gaps if g.sensor == "*")
        assert missing == truth["clock"]["dropped_rows"]
        t = np.array(truth["frames"]["time_s"])
        c = truth["clock"]
        t_log = (t - c["offset_s"]) / (1 + c["drift_ppm"] * 1e-6)
        for foot in ("left", "right"):
            f_truth = np.array(truth["frames"][f"force_{foot}_N"])
            F, _ = log.foot_wrench(foot)
            tl = log.time
            mag = np.interp(t_log, tl, np.linalg.norm(F, axis=1))
            ok = _away_from_events(truth, t, 0.015) & np.isfinite(mag)
            # a burst of dropped rows is interpolated over (up to 3 ms): not a truth comparison where the force
            # changes fast (the skating trial's 15 N at a 3-row drop in a push-off, measured)
            for g in log.gaps:
                ok &= ~((t_log > g.t_start - 0.002) & (t_log < g.t_start + (g.n_samples + 1) / c["rate_hz"]))
            # nor across a force jump of more than 40 N between frames (the skating gait's slip reversals are not
            # in the truth's events: up to 250 N between frames, 15-26 N of interpolation error, measured)
            jump = np.abs(np.diff(np.hypot(f_truth[:, 0], f_truth[:, 1]))) > 40.0
            ok[1:] &= ~jump
            ok[:-1] &= ~jump
            # |F| does not depend on the sensor frame; noise 0.8 N per axis
            np.testing.assert_allclose(mag[ok], np.hypot(f_truth[ok, 0], f_truth[ok, 1]), atol=6.0)


# ---------------------------------------------------------------------------------------------------
# options and errors
# ---------------------------------------------------------------------------------------------------

def test_scenarios_have_descriptions():
    assert set(SCENARIOS) == {"walk", "slip-recovery", "slip-fall", "skating"}
    assert all(isinstance(v, str) and 20 < len(v) < 120 for v in SCENARIOS.values())


def test_duration_is_a_walk_option(tmp_path):
    with pytest.raises(SimulationError, match="duration_s: only the walk"):
        simulate_trial("slip-recovery", tmp_path, duration_s=25.0)
    with pytest.raises(SimulationError, match=r"duration_s: .* outside \[2, 120\]"):
        simulate_trial("walk", tmp_path, duration_s=500.0)
    assert not any(tmp_path.iterdir())


def test_bad_options_are_refused_with_a_hint(tmp_path):
    with pytest.raises(SimulationError, match="Did you mean 'slip-fall'"):
        simulate_trial("slip-fal", tmp_path)
    with pytest.raises(SimulationError, match="height_m"):
        simulate_trial("walk", tmp_path, height_m=3.0)
    with pytest.raises(SimulationError, match="mu"):
        simulate_trial("slip-recovery", tmp_path, mu=0.9)
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("scenario,opts", [("walk", {"n_steps": 3}), ("slip-recovery", {"slip_step": 2, "n_steps": 3}),
                                           ("slip-fall", {"slip_step": 2})])
def test_same_seed_gives_byte_identical_files(tmp_path, scenario, opts):
    """Every scenario: the same seed gives byte-identical files, with the closed loop simulated afresh."""
    from slippipe.simulate import scenarios

    files = {}
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        scenarios._CACHE.clear()  # re-run the simulation itself, not only the recording noise
        tr = simulate_trial(scenario, tmp_path / name, seed=seed, **opts)
        files[name] = (tr.c3d, tr.forcelog, tr.forcelog.with_suffix(".json"), tr.truth)
    for fa, fb, fc in zip(files["a"], files["b"], files["c"]):
        assert fa.read_bytes() == fb.read_bytes(), fa.name
        if fa.suffix != ".json" or fa.name.endswith("_truth.json"):
            assert fa.read_bytes() != fc.read_bytes(), fa.name


# ---------------------------------------------------------------------------------------------------
# the walk: symmetric and periodic at the paper's figures
# ---------------------------------------------------------------------------------------------------

def _walk_truth():
    walks = [tr for _, tr in _truths() if tr["scenario"] == "walk"]
    if not walks:
        pytest.skip("no walk trial committed")
    return walks[0]


@needs_trials
def test_walk_has_the_papers_speed_and_double_stance():
    """About 1.2 m/s and about 28 % double stance (the paper's subject); measured 1.19 m/s and 27.9 %."""
    g = _walk_truth()["gait"]
    assert 1.12 <= g["speed_m_s"] <= 1.28, g
    assert 0.25 <= g["double_stance_fraction"] <= 0.31, g
    # the walker puts its feet where the template's virtual constraints put them and holds each double stance for
    # the template's time: the speed is the template's step length over the measured step time (0.60025 m /
    # 0.5041 s = 1.1907 m/s; the 4-decimal rounding of the truth and step times spread by 2 ms allow 0.005), and
    # every double stance lasts the template's 0.14097 s (to the truth's 1e-6 s rounding)
    tp = _walk_truth()["template"]
    steps = [dt for side in g["after_strike"].values() for dt in side["step_time_s"]]
    assert abs(g["speed_m_s"] - tp["step_length_m"] / np.mean(steps)) < 0.005, (g["speed_m_s"], tp, steps)
    ds = [dt for side in g["after_strike"].values() for dt in side["double_stance_s"]]
    assert np.allclose(ds, tp["double_stance_s"], atol=2e-6), (ds, tp["double_stance_s"])
    # the speed from the step lengths agrees with the centre of mass's own progression
    tr = _walk_truth()
    t, com, _, _ = _frames(tr)
    v_com = (com[-1, 0] - com[0, 0]) / (t[-1] - t[0])
    assert abs(v_com - g["speed_m_s"]) < 0.03, (v_com, g["speed_m_s"])


@needs_trials
def test_walk_is_symmetric_and_periodic():
    """Left and right steps and double stances equal within 2 ms; every step within 3 ms of the mean."""
    sides = _walk_truth()["gait"]["after_strike"]
    assert set(sides) == {"left", "right"}
    steps = {k: np.array(v["step_time_s"]) for k, v in sides.items()}
    ds = {k: np.array(v["double_stance_s"]) for k, v in sides.items()}
    assert all(a.size >= 2 for a in steps.values())
    assert abs(steps["left"].mean() - steps["right"].mean()) < 0.002, steps
    assert abs(ds["left"].mean() - ds["right"].mean()) < 0.002, ds
    allsteps = np.concatenate(list(steps.values()))
    assert np.max(np.abs(allsteps - allsteps.mean())) < 0.003, allsteps


@needs_trials
def test_walk_trailing_foot_unloads_before_it_lifts():
    """Weight transfer: the trailing foot's normal force falls to zero at toe-off (no loaded foot is lifted)."""
    tr = _walk_truth()
    t, _, fl, fr = _frames(tr)
    n = 0
    for e in tr["events"]:
        if e["kind"] != "foot_off":
            continue
        f = fl if e["side"] == "left" else fr
        before = (t < e["time_s"]) & (t > e["time_s"] - 0.0101)
        if not before.any():
            continue
        n += 1
        mg = 9.81 * sum(tr["model_parameters"][k] * (1 if k == "hat_mass" else 2)
                        for k in ("hat_mass", "thigh_mass", "shank_mass", "foot_mass"))
        # in the last motion frame before toe-off the foot carries under 15 % of body weight (measured 3-10 %:
        # the weight transfer is a least-squares trade against the trailing knee's tracking, see
        # hybrid.LOAD_SIGMA_FRACTION; with a constant force scale 30 %, without weight transfer 65-80 %)
        assert np.all(f[before, 1][-1:] < 0.15 * mg), (e, f[before, 1])
    assert n >= 3


# ---------------------------------------------------------------------------------------------------
# the failed recovery and the long walk (generated at run time)
# ---------------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_slip_fall_is_a_failed_recovery_recorded_through_the_harness_catch(tmp_path):
    from slippipe.io.c3d import read_trial

    tr = simulate_trial("slip-fall", tmp_path, seed=3)
    d = tr.truth_data
    assert d["outcome"] == "fall" and d["hzd_verdict"] == "fall"
    fail = d["failure"]
    slip = next(s for s in d["slips"] if s["in_capture"])
    # the heel slipped first; the recovery failed later, in a slipping phase, for a physical reason
    assert slip["onset_s"] < fail["time_s"] < slip["onset_s"] + 0.6
    assert fail["phase"] in ("S3", "S4i", "S4ii")
    assert any(k in fail["reason"] for k in ("joint strength", "falls back", "hip height"))
    # the body then falls: the hip drops by the harness's slack before the catch ends the recording
    assert fail["end_reason"].startswith("harness catch")
    assert fail["hip_drop_to_end_m"] >= 0.14
    kinds = [e["kind"] for e in d["events"]]
    assert "fall" in kinds and "harness_catch" in kinds and kinds.index("fall") < kinds.index("harness_catch")
    # the rope catches the hip: taut 0.15 m below the failure's hip height, then well over the 30 % of body
    # weight of a fall (Yang & Pai 2011; measured 1.76 body weights 0.12 s after it became taut, seed 3)
    h = d["harness"]
    assert fail["time_s"] < h["taut_time_s"] < h["peak_time_s"] <= fail["end_s"]
    # (a rope stretching 0.10 m per body weight; with a 100 times softer one the peak is 0.32: test caught)
    assert 1.2 < h["peak_bw"] < 2.5, h
    rope = np.array(d["frames"]["harness_N"])
    t_fr = np.array(d["frames"]["time_s"])
    assert np.all(rope[t_fr < h["taut_time_s"] - 1e-9] == 0.0) and np.all(rope >= 0.0)
    # the recorded tension is the force that held the body: Newton's law of the centre of mass, m a_y = F_y,left +
    # F_y,right + T - m g, gives the rope's tension from the truth's COM and foot forces alone. Central second
    # differences at the 100 Hz frames of the spring-damper's smooth peak: measured 0.004 BW off on sub-sim04, 0.0007
    # on seed 3; a tension recorded 10 % high (planted: fails) or not applied to the body misses it by >= 0.1 BW
    mp = d["model_parameters"]
    mass = mp["hat_mass"] + 2 * (mp["thigh_mass"] + mp["shank_mass"] + mp["foot_mass"])
    com_y = np.array(d["frames"]["com_m"])[:, 1]
    a_y = np.gradient(np.gradient(com_y, t_fr), t_fr)
    fy = np.array(d["frames"]["force_left_N"])[:, 1] + np.array(d["frames"]["force_right_N"])[:, 1]
    k = int(np.argmax(rope))
    implied_bw = (mass * a_y[k] - fy[k]) / (mass * 9.81) + 1.0
    assert implied_bw == pytest.approx(rope[k] / (mass * 9.81), abs=0.02), (implied_bw, rope[k] / (mass * 9.81))
    assert h["peak_bw"] == pytest.approx(rope[k] / (mass * 9.81), abs=0.002)
    # the C3D covers the fall to the catch (not cut at the failure)
    c3d = read_trial(tr.c3d)
    t_last = c3d.points.time[-1] - c3d.points.time[0]
    assert t_last > fail["time_s"] + 0.1
    assert abs(t_last - fail["end_s"]) < 0.011
    # the centre of mass drops with the hip (the truth of the frames in the C3D)
    t, com, _, _ = _frames(d)
    at_fail = np.argmin(np.abs(t - fail["time_s"]))
    assert com[at_fail, 1] - com[-1, 1] > 0.08, (com[at_fail, 1], com[-1, 1])


def test_hip_jacobian_is_the_derivative_of_the_hip_position():
    """hybrid.hip_jacobian against central differences of model.forward_kinematics (the harness's lever)."""
    from slippipe.model import forward_kinematics
    from slippipe.simulate.hybrid import hip_jacobian

    p = from_height_mass(1.62, 58.0)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.concatenate([rng.normal(0, 0.4, 7), rng.normal(0, 0.1, 2)])
        J = hip_jacobian(q, p)
        num = np.zeros((2, 9))
        for j in range(9):
            dq = np.zeros(9)
            dq[j] = 1e-6
            num[:, j] = (forward_kinematics(q + dq, p, phi0_st=0.3)["hip"]
                         - forward_kinematics(q - dq, p, phi0_st=0.3)["hip"]) / 2e-6
        np.testing.assert_allclose(J, num, atol=1e-8)


def test_harness_rope_is_slack_above_its_length_and_a_spring_damper_below():
    from slippipe.simulate import hybrid
    from slippipe.simulate.hybrid import _hip_height, harness_force, hip_jacobian

    p = from_height_mass(1.75, 70.0)
    tp = design_template(p)
    q, qd = tp.q[0].copy(), np.zeros(9)
    y = _hip_height(q, p, None)
    mg = p.total_mass * p.gravity
    assert harness_force(q, qd, p, None) == 0.0
    assert harness_force(q, qd, p, y - 0.01) == 0.0             # slack
    # 5 cm of stretch at rest: k d = M g d / HARNESS_STRETCH_M
    assert harness_force(q, qd, p, y + 0.05) == pytest.approx(mg * 0.05 / hybrid.HARNESS_STRETCH_M, rel=1e-12)
    # falling: the damper adds c |v| once the stretch exceeds the ramp; rising fast: the rope only pulls (>= 0)
    J = hip_jacobian(q, p)[1]
    v = -J / (J @ J)  # a velocity with hip speed -1 m/s
    k = mg / hybrid.HARNESS_STRETCH_M
    c = 2 * hybrid.HARNESS_DAMPING_RATIO * np.sqrt(k * p.total_mass)
    assert harness_force(q, v, p, y + 0.05) == pytest.approx(k * 0.05 + c * 1.0, rel=1e-9)
    assert harness_force(q, -10 * v, p, y + 0.05) == 0.0


@pytest.mark.slow  # about 2 min: ingest of three committed trials
def test_outcome_stage_calls_the_slip_fall_a_fall_from_its_harness(tmp_path):
    """Issue 25 item 3: every simulated C3D carries the harness load cell (``Harness``, N). The slip-fall's
    harness catches the collapse (measured peak 1.7-1.8 body weights), so /outcome says ``fall`` from the
    harness; the recovered slip and the walk keep it slack (noise and offset: under 1 % of body weight)."""
    import shutil

    from click.testing import CliRunner

    from slippipe import open_trial
    from slippipe.cli import cli

    want = {"slip-fall": "fall", "slip-recovery": "slip, recovered", "walk": "no slip"}
    found = {}
    for path, truth in _truths():
        sc = truth["scenario"]
        if sc not in want or sc in found:
            continue
        src = tmp_path / sc / "raw"
        src.mkdir(parents=True)
        stem = path.name.replace("_truth.json", "")
        for f in path.parent.glob(stem + "_tracksys-*"):
            shutil.copy(f, src / f.name)
        res = CliRunner().invoke(cli, ["ingest", str(src), "-o", str(tmp_path / sc / "p"), "--no-progress"])
        assert res.exit_code == 0, res.output
        with open_trial(next((tmp_path / sc / "p").rglob("*_trial.h5"))) as t:
            found[sc] = (dict(t.group("outcome").attrs), truth)
    if "slip-fall" not in found:
        pytest.skip("no slip-fall trial committed")
    for sc, (a, truth) in found.items():
        assert a["outcome_source"] == "harness" and a["harness_channel"] == "Harness", (sc, a)
        assert a["outcome"] == want[sc], (sc, a)
        # the stage's peak (offset removed by the median) is the truth's rope peak within the load cell's noise
        bw = truth["harness"]["peak_n"] / truth["harness"]["peak_bw"] if truth["harness"]["peak_bw"] else None
        if sc == "slip-fall":
            assert a["harness_peak_bw"] > 1.0 and truth["harness"]["peak_bw"] > 1.0
            assert abs(a["harness_peak_bw"] - truth["harness"]["peak_bw"]) < 5.0 / bw
        else:
            assert a["harness_peak_bw"] < 0.01 and truth["harness"]["peak_n"] == 0.0, (sc, a)


@needs_trials
def test_truth_states_how_its_outcome_was_decided():
    for path, truth in _truths():
        how = truth["outcome_decided_by"]
        assert truth["hzd_verdict_decided_by"]
        h = truth["harness"]
        assert h["channel"] == "Harness" and h["unit"] == "N"
        if truth["outcome"] == "fall":
            f = truth["failure"]
            assert f["reason"] in how and f"{h['peak_bw']:.2f} body weights" in how, how
            assert h["taut_time_s"] is not None and f["time_s"] < h["taut_time_s"] < h["peak_time_s"] <= f["end_s"]
            assert h["peak_bw"] > 0.3
        else:
            assert h["peak_n"] == 0.0 and h["taut_time_s"] is None and "slack" in how, how
            if truth["outcome"] == "recovered":
                assert how.startswith("recovered:") and "foot strikes followed" in how, how


@needs_trials
def test_harness_channel_in_the_c3d_is_the_rope_force_plus_offset_and_noise():
    from slippipe.io.c3d import read_trial

    for path, truth in _truths():
        tr = read_trial(path.parent / truth["files"]["c3d"])
        labels = list(tr.analog.attrs["labels"])
        i = labels.index("Harness")
        assert list(tr.analog.attrs["units"])[i] == "N"
        f = np.asarray(tr.analog.channels["data"].data, dtype=float)[:, i]
        t = np.array(truth["frames"]["time_s"])
        rope = np.array(truth["frames"]["harness_N"])
        fi = np.interp(t, tr.analog.time, f)
        err = fi - rope - truth["harness"]["offset_n"]
        # noise 1 N s.d. (the frame samples are analog samples: no interpolation error)
        assert np.std(err) < 1.3 and abs(np.mean(err)) < 0.3, (path.name, np.std(err), np.mean(err))


# ---------------------------------------------------------------------------------------------------
# other subjects and floors (issue 25 item 3)
# ---------------------------------------------------------------------------------------------------

def test_joint_strength_scales_with_the_leg():
    """5 N*m/kg at 1.75 m exactly; in proportion to the leg length otherwise (a constant tau / (m g l))."""
    from slippipe.simulate.hybrid import TORQUE_LIMIT_NM_PER_KG, torque_limit_nm

    for m in (45.0, 70.0, 110.0):
        assert torque_limit_nm(from_height_mass(1.75, m)) == TORQUE_LIMIT_NM_PER_KG * m
    for h in (1.55, 1.95):
        p = from_height_mass(h, 70.0)
        assert torque_limit_nm(p) / 70.0 == pytest.approx(5.0 * h / 1.75, rel=1e-8)


@pytest.mark.slow  # about 1 min
def test_body_mass_changes_nothing_but_the_scale(tmp_path):
    """Every force of the controller, the strength, the harness and the thresholds scale with body weight and
    Winter's segment masses with body mass, so a 45 kg subject of 1.75 m slips as the 70 kg one of raw/sub-sim02
    (6.5927 cm; measured the same at 45, 70 and 110 kg on mu 0.05: 3.95 cm)."""
    committed = [tr for _, tr in _truths() if tr["scenario"] == "slip-recovery"]
    if not committed:
        pytest.skip("no slip-recovery trial committed")
    ref = committed[0]
    o = ref["options"]
    tr = simulate_trial("slip-recovery", tmp_path, mass_kg=45.0, mu=o["mu"], slip_step=o["slip_step"],
                        n_steps=o["n_steps"], seed=5)
    a, b = _main_slip(tr.truth_data), _main_slip(ref)
    assert a["distance_m"] == pytest.approx(b["distance_m"], abs=2e-6)
    assert a["onset_s"] == pytest.approx(b["onset_s"], abs=1e-6)


@pytest.mark.slow  # about 1 min
def test_tall_heavy_subject_recovers_with_the_leg_scaled_strength(tmp_path):
    """1.95 m, 110 kg on mu 0.05: refused with a flat 5 N*m/kg (the stance hip above 550 N*m for 4 ms at 1.78 s,
    measured), recovered with 5.57 N*m/kg (the slip 5.7 cm at 70 kg, mass-invariant)."""
    tr = simulate_trial("slip-recovery", tmp_path, height_m=1.95, mass_kg=110.0, mu=0.05, seed=2)
    d = tr.truth_data
    assert d["outcome"] == "recovered" and d["failure"] is None
    assert 0.04 < _main_slip(d)["distance_m"] < 0.08


@pytest.mark.slow  # about 30 s
def test_a_slip_recovery_without_a_slip_is_refused_in_one_line(tmp_path):
    with pytest.raises(SimulationError, match=r"^slip-recovery: not generated for 1\.75 m, 70\.0 kg, mu 0\.5: .*"
                                              r"no slip to recover from") as exc:
        simulate_trial("slip-recovery", tmp_path, mu=0.5)
    assert "\n" not in str(exc.value)
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_long_walk_for_the_drift_check_carries_its_clock_drift(tmp_path):
    """A walk of 20+ s (issue: drift within 20 ppm on trials of 20 s or longer): the log's clock drift is in the
    data. Heel strikes seen in the shoe log, mapped to motion time with the truth's offset and drift, agree
    with the truth's strikes at the start and at the end of the trial; with the drift ignored they slide by
    drift x duration (300 ppm x 20 s = 6 ms)."""
    from slippipe.io.forcelog import read_forcelog

    tr = simulate_trial("walk", tmp_path, duration_s=21.0, clock_drift_ppm=300.0, seed=5)
    d = tr.truth_data
    n = d["capture"]["n_frames"]
    assert 20.0 <= n / d["capture"]["rate_hz"] <= 21.05
    # a long walkway: a plate pair near each end of the capture, so that the sync's evidence spans the trial
    t_fp = sorted(pl["strike_time_s"] for pl in d["force_plates"])
    assert len(t_fp) == 4 and t_fp[1] < 2.5 and t_fp[2] > n / d["capture"]["rate_hz"] - 2.5, t_fp
    xc = sorted(pl["centre_lab_m"][0] for pl in d["force_plates"])
    assert np.all(np.diff(xc) > 0.508), xc  # the plates (0.508 m long) do not overlap
    assert d["clock"]["drift_ppm"] == 300.0 and d["outcome"] == "walking"
    log = read_forcelog(tr.forcelog)
    c = d["clock"]
    errs_true, errs_nodrift, times = [], [], []
    for e in d["events"]:
        if e["kind"] != "foot_strike":
            continue
        F, _ = log.foot_wrench(e["side"])
        mag = np.linalg.norm(F, axis=1)
        t_m = (1 + c["drift_ppm"] * 1e-6) * log.time + c["offset_s"]
        t_m0 = log.time + c["offset_s"]
        # first logger sample above 100 N after the foot was unloaded (the strike loads it within 2 ms)
        win = np.flatnonzero((t_m > e["time_s"] - 0.05) & (t_m < e["time_s"] + 0.05))
        above = win[mag[win] > 100.0]
        if above.size == 0 or mag[win[0]] > 100.0:
            continue
        i = above[0]
        errs_true.append(t_m[i] - e["time_s"])
        errs_nodrift.append(t_m0[i] - e["time_s"])
        times.append(e["time_s"])
    times, errs_true, errs_nodrift = map(np.array, (times, errs_true, errs_nodrift))
    assert times.size >= 30 and times[-1] - times[0] > 18.0
    early, late = times < times[0] + 3.0, times > times[-1] - 3.0
    # with the truth clock the detection delay is the same at both ends (sampling, within 1 ms)
    assert abs(errs_true[late].mean() - errs_true[early].mean()) < 1e-3, errs_true
    assert np.all(np.abs(errs_true) < 3e-3), errs_true
    # ignoring the drift moves the late strikes by about drift x elapsed time
    slide = errs_nodrift[late].mean() - errs_nodrift[early].mean()
    expected = -300e-6 * (times[late].mean() - times[early].mean()) / (1 + 300e-6)
    assert abs(slide - expected) < 1e-3, (slide, expected)


def test_harness_is_adjusted_to_the_subject():
    """The rope's slack and stretch are 0.15 m and 0.10 m at 1.75 m exactly (the committed trials unchanged) and in
    proportion to the leg otherwise, so that every subject's rope is taut after the same drop in leg lengths and
    the catch has the same time in sqrt(l / g)."""
    from slippipe.simulate.body import harness_slack_m, harness_stretch_m
    from slippipe.simulate.hybrid import _hip_height, harness_force

    for m in (45.0, 110.0):
        p = from_height_mass(1.75, m)
        assert harness_slack_m(p) == 0.15 and harness_stretch_m(p) == 0.10
    for h in (1.55, 1.95):
        p = from_height_mass(h, 70.0)
        leg = p.thigh_length + p.shank_length
        assert harness_slack_m(p) / leg == pytest.approx(0.15 / (0.491 * 1.75), rel=1e-8)
        assert harness_slack_m(p) == pytest.approx(0.15 * h / 1.75, rel=1e-8)  # Winter's leg is 0.491 H
        # 5 cm of stretch at rest: k d with k = M g / stretch
        q, qd = design_template(p, height_m=h).q[0].copy(), np.zeros(9)
        y = _hip_height(q, p, None)
        k = p.total_mass * p.gravity / (0.10 * h / 1.75)
        assert harness_force(q, qd, p, y + 0.05) == pytest.approx(k * 0.05, rel=1e-8)


def test_template_and_gains_are_dynamically_similar_across_subjects():
    """Lengths of the design scale with the height, speeds with its square root, the PD gains with g / l and
    sqrt(g / l); at 1.75 m every factor is exactly 1 (the committed trials unchanged)."""
    from slippipe.simulate.scenarios import _DESIGNS, _gains, _scaled_design
    from slippipe.simulate.template import GaitDesign

    for name in _DESIGNS:
        assert _scaled_design(name, 1.75) == GaitDesign(**_DESIGNS[name])
    assert _gains(1.75) == (400.0, 40.0)
    d = _scaled_design("slip-recovery", 1.95)
    r = 1.95 / 1.75
    assert d.speed_m_s == pytest.approx(1.34 * np.sqrt(r), rel=1e-12)
    assert d.hip_bob_m == pytest.approx(0.02 * r, rel=1e-12)
    assert d.clearance_m == pytest.approx(0.035 * r, rel=1e-12)
    assert d.heel_velocity_m_s == pytest.approx((0.10 * np.sqrt(r), -0.10 * np.sqrt(r)), rel=1e-12)
    kp, kd = _gains(1.55)
    assert kp == pytest.approx(400.0 * 1.75 / 1.55, rel=1e-12)
    assert kd == pytest.approx(40.0 * np.sqrt(1.75 / 1.55), rel=1e-12)
    # the same damping ratio kd / (2 sqrt(kp)) = 1 for everyone
    assert kd / (2 * np.sqrt(kp)) == pytest.approx(1.0, rel=1e-12)


def _shoe_peak_bw(tr) -> float:
    """Largest force component of the trial's shoe log, body weights."""
    import pandas as pd

    df = pd.read_csv(tr.forcelog, comment="#")
    cols = [c for c in df.columns if c.endswith(("_Fx", "_Fy", "_Fz"))]
    return float(df[cols].abs().to_numpy().max()) / (tr.truth_data["options"]["mass_kg"] * 9.81)


#: (height m, mass kg, slip-recovery mu, slip-fall mu) of a light short and a heavy tall subject; measured
#: 2026-12-25 (raw/README.md, "Other subjects").
_SUBJECTS = [(1.55, 45.0, 0.02, 0.02), (1.95, 110.0, 0.05, 0.05)]


@pytest.mark.slow  # about 4 min: four closed loops
@pytest.mark.parametrize("height,mass,mu_rec,mu_fall", _SUBJECTS)
def test_light_short_and_heavy_tall_subjects_recover_and_fall(tmp_path, height, mass, mu_rec, mu_fall):
    """Each subject's slip-recovery is recovered with a slack rope (the load cell's noise: 0.005 BW measured) and its
    slip-fall a fall whose harness catch is above the outcome stage's 30 % body weight; the truth says so and how,
    the harness is the subject's (slack 0.15 m x H / 1.75 m) and no shoe records a rigid-contact jam."""
    rec = simulate_trial("slip-recovery", tmp_path, height_m=height, mass_kg=mass, mu=mu_rec, seed=61, subject="r")
    fall = simulate_trial("slip-fall", tmp_path, height_m=height, mass_kg=mass, mu=mu_fall, seed=62, subject="f")
    r, f = rec.truth_data, fall.truth_data
    assert (r["outcome"], r["hzd_verdict"], r["failure"]) == ("recovered", "recovered", None)
    assert (f["outcome"], f["hzd_verdict"]) == ("fall", "fall")
    assert _main_slip(r)["distance_m"] >= 0.01
    assert r["harness"]["peak_bw"] < 0.05 and r["harness"]["taut_time_s"] is None
    assert f["harness"]["peak_bw"] > 0.30 and f["harness"]["taut_time_s"] is not None
    assert f["harness"]["slack_m"] == pytest.approx(0.15 * height / 1.75, rel=1e-8)
    for d in (r, f):
        assert d["verdict_criteria"]["harness_agrees_with_outcome"] is True
        assert d["outcome_decided_by"] and d["hzd_verdict_decided_by"]
    assert f["verdict_criteria"]["harness_peak_above_threshold"] is True
    # the largest foot load of a walk, slip or collapse is 1.4-3.3 BW (raw/README); a jam was 32 BW
    for tr in (rec, fall):
        assert _shoe_peak_bw(tr) < 6.0


@pytest.mark.slow  # about 40 s
def test_a_collapse_with_a_jammed_foot_leaves_the_valid_range(tmp_path, monkeypatch):
    """A collapse whose foot force exceeds COLLAPSE_MAX_FOOT_FORCE_BW ends there and the slip-fall is refused in
    one line (lowered to 0.1 BW here so that the fall of sim04 reaches it: its feet carry 0.11-0.14 BW in the first
    ms of the collapse, measured 2026-12-25)."""
    from slippipe.simulate import hybrid

    monkeypatch.setattr(hybrid, "COLLAPSE_MAX_FOOT_FORCE_BW", 0.1)
    with pytest.raises(SimulationError, match=r"^slip-fall: .*valid range \(a foot force of [0-9.]+ body weights, "
                                              r"above 0\.1: the jam of a rigid sliding foot\)") as exc:
        simulate_trial("slip-fall", tmp_path, mu=0.02, slip_step=5, seed=7)
    assert "\n" not in str(exc.value)
    assert not any(tmp_path.iterdir())
