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
        modes = truth["frames"]["mode"]
        seq = [modes[0]]
        for m in modes[1:]:
            if m != seq[-1]:
                seq.append(m)
        names = ["S4" if m.startswith("(") or m.startswith("S4") else m for m in seq]
        i = names.index("S4")
        assert names[i - 1] == "S1" and names[i + 1] == "S3" and names[i + 2] == "S1", names
        assert truth["outcome"] == "recovered"
    if not found:
        pytest.skip("no slip-recovery trial committed")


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
            fy = np.interp(t, tr.analog.time, fp.force[:, 1])
            on = (fy > 50) & _away_from_events(truth, t, 0.015)
            assert on.sum() > 20
            # the plate sees the whole load of its foot while that foot is on it (noise 0.5 N)
            np.testing.assert_allclose(fy[on], f_truth[on, 1], atol=3.0)
            cop = fp.cop[np.isfinite(fp.cop[:, 0])]
            assert np.all(np.abs(cop[:, 0] - fp.centre[0]) <= 0.254 + 1e-3)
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
            # |F| does not depend on the sensor frame; noise 0.8 N per axis
            np.testing.assert_allclose(mag[ok], np.hypot(f_truth[ok, 0], f_truth[ok, 1]), atol=6.0)


# ---------------------------------------------------------------------------------------------------
# options and errors
# ---------------------------------------------------------------------------------------------------

def test_scenarios_have_descriptions():
    assert set(SCENARIOS) == {"walk", "slip-recovery", "slip-fall", "skating"}
    assert all(isinstance(v, str) and 20 < len(v) < 120 for v in SCENARIOS.values())


def test_bad_options_are_refused_with_a_hint(tmp_path):
    with pytest.raises(SimulationError, match="Did you mean 'slip-fall'"):
        simulate_trial("slip-fal", tmp_path)
    with pytest.raises(SimulationError, match="height_m"):
        simulate_trial("walk", tmp_path, height_m=3.0)
    with pytest.raises(SimulationError, match="mu"):
        simulate_trial("slip-recovery", tmp_path, mu=0.9)
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_same_seed_gives_byte_identical_files(tmp_path):
    a = simulate_trial("walk", tmp_path / "a", n_steps=3, seed=7)
    b = simulate_trial("walk", tmp_path / "b", n_steps=3, seed=7)
    c = simulate_trial("walk", tmp_path / "c", n_steps=3, seed=8)
    for fa, fb, fc in zip((a.c3d, a.forcelog, a.truth), (b.c3d, b.forcelog, b.truth), (c.c3d, c.forcelog, c.truth)):
        assert fa.read_bytes() == fb.read_bytes(), fa.name
        assert fa.read_bytes() != fc.read_bytes(), fa.name
