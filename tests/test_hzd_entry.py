"""Recovery chains of recorded slips (issue 13, session 2): a slip that begins in double stance (S4),
the same-leg continuation after the slip stops, and the stage's treatment of data gaits.

The full-order reference is the independent closed loop of ``tests/test_hzd_fullorder.py``
(BPoly constraints, computed torque with ``slippipe.model`` accelerations, ``solve_ivp``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest

import slippipe.model as m
from slippipe.hzd import Gait, RecoveryChain, demo_gaits
from slippipe.hzd.impacts import impact_on_surface
from slippipe.hzd.sweep import sweep_chain
from slippipe.stages.base import StageContext
from slippipe.hzd import sweep_recovery
from slippipe.hzd.trial_model import double_stance_exit, measured_slip_friction
from slippipe.stages.hzd import HzdParams, HzdStage
from slippipe.trial import Channel, Group, Table

from .test_hzd_fullorder import RefConstraint, simulate_phase

P = m.from_height_mass(1.75, 70.0)
MU_FLOOR = 0.8
MU_SLIP = 0.1
MU_STATIC = 0.25


@pytest.fixture(scope="module")
def gaits():
    return demo_gaits(P)


@pytest.fixture(scope="module")
def chain(gaits):
    return RecoveryChain(gaits.normal, gaits.slip, gaits.recovery, P, mu_slip=MU_SLIP, mu_floor=MU_FLOOR,
                         mu_slip_static=MU_STATIC)


def _post_slip_impact(gaits, chain, scale):
    """The state just after the demo slip impact from ``scale * xi2*`` (new labels, x_s = 0)."""
    g_n = gaits.normal
    thd = scale * chain.periodic.fixed_point_xi2 / chain.zd_normal.I_minus
    q9 = np.zeros(9)
    qd9 = np.zeros(9)
    q9[:7] = g_n.q(g_n.theta_minus)
    qd9[:7] = g_n.dq(g_n.theta_minus) * thd
    imp = impact_on_surface(q9, qd9, gaits.slip, P, mu=MU_SLIP, leading="slide")
    assert imp.valid
    q, qd = imp.q_plus.copy(), imp.qdot_plus.copy()
    q[7:] = 0.0
    return q, qd


def _entry_chain(gaits, entry, **kw):
    return RecoveryChain(gaits.normal, kw.pop("slip", gaits.slip), gaits.recovery, P, mu_slip=MU_SLIP,
                         mu_floor=MU_FLOOR, mu_slip_static=MU_STATIC, entry=entry, **kw)


@pytest.mark.parametrize("scale", [0.5, 0.8])
def test_entry_chain_equals_chain_through_the_slip_impact(gaits, chain, scale):
    """Entered at the state the slip impact produces, the chain gives the impact chain's verdict and rho_s."""
    q, qd = _post_slip_impact(gaits, chain, scale)
    g_s = gaits.slip
    entry = (float(g_s.c @ q[:7]), float(g_s.c @ qd[:7]), float(qd[7]))
    assert abs(entry[0] - g_s.theta_plus) < 1e-12  # the invariant slip gait starts at the impact configuration
    ch = _entry_chain(gaits, entry)
    ref = chain.evaluate(scale * chain.periodic.fixed_point_xi2)
    res = ch.evaluate_entry(1.0)
    assert (res.verdict, res.failure_phase, res.failure_event) == (ref.verdict, ref.failure_phase,
                                                                   ref.failure_event)
    # the entry state on Z_s (eta2+ = 0 after the invariant impact, so thetadot = c qdot exactly)
    x_ref = chain.slip_zd.state_from_full(q, qd)
    x_ent = ch.slip_entry_state(1.0)
    assert np.allclose(x_ent, x_ref, rtol=1e-9, atol=1e-9)
    if ref.success:
        assert res.zeta_final == pytest.approx(ref.zeta_final, rel=1e-8)
    # scaling the entry rates scales both momenta (K is linear in the rates)
    assert np.allclose(ch.slip_entry_state(1.3)[[1, 3]], 1.3 * x_ent[[1, 3]], rtol=1e-12)


def _right_part(gait: Gait, theta_j: float) -> Gait:
    """The same Bezier curve on [theta_j, theta-] (de Casteljau subdivision, right control points)."""
    s1 = float(gait.phase(theta_j))
    a = np.array(gait.alpha)
    right = [a[:, -1].copy()]
    for _ in range(gait.order):
        a = (1.0 - s1) * a[:, :-1] + s1 * a[:, 1:]
        right.append(a[:, -1].copy())
    return gait.replace(alpha=np.column_stack(right[::-1]), theta_plus=theta_j, name=gait.name + "_b")


@pytest.mark.parametrize("fraction, sliding", [(0.01, True), (0.5, False)])
def test_continuation_split_reproduces_the_unsplit_chain(gaits, chain, fraction, sliding):
    """The slip gait cut in two (same curve): the junction keeps the momenta, so rho_s is unchanged.

    At 1 % of the phase the foot still slides at the junction (the S3 phase goes on on the
    second piece); at 50 % it has stuck (S1 goes on with xi2 continuous).
    """
    g_s = gaits.slip
    th_j = g_s.theta_plus + fraction * g_s.delta_theta
    first = g_s.restrict(th_j).replace(name="slip_a")
    second = _right_part(g_s, th_j)
    th = np.linspace(th_j, g_s.theta_minus, 7)
    assert np.max(np.abs(second.q(th) - g_s.q(th))) < 1e-12
    split = RecoveryChain(gaits.normal, first, gaits.recovery, P, mu_slip=MU_SLIP, mu_floor=MU_FLOOR,
                          mu_slip_static=MU_STATIC, continuation=second)
    xi2 = 0.8 * chain.periodic.fixed_point_xi2
    ref = chain.evaluate(xi2)
    res = split.evaluate(xi2)
    assert ref.success and res.success
    assert res.phases[1].domain == ("S3+S3+S1" if sliding else "S3+S1+S1")
    # the slip ZD restarts at the junction (DOP853 rtol 1e-10): agreement to 1e-7
    assert res.zeta_final == pytest.approx(ref.zeta_final, rel=1e-7)
    with pytest.raises(Exception, match="continuation"):
        RecoveryChain(gaits.normal, first, gaits.recovery, P, mu_slip=MU_SLIP,
                      continuation=second.replace(theta_plus=th_j + 0.01))


def _entry_full_order(slip, entry, scale, t_max=1.0, slip_sign=1.0):
    """Full-order S3 closed loop of gait ``slip`` from the entry state with its rates scaled; events
    thetadot = 0, xdot_s = 0 (the slip stops)."""
    con_s = RefConstraint(slip)
    th, thd, xd = entry
    q0, qd0 = con_s.surface(th, scale * thd)
    qd0[7] = scale * xd

    def ev_fall(t, x):
        return -x[9]
    ev_fall.terminal = True
    ev_fall.direction = -1.0

    def ev_stick(t, x):
        return x[16]
    ev_stick.terminal = True
    ev_stick.direction = -slip_sign
    return simulate_phase(con_s, q0, qd0, mode="S3", slip_sign=slip_sign, t_max=t_max, events=(ev_fall, ev_stick))


@pytest.mark.slow
def test_entry_sweep_boundary_agrees_with_full_order(gaits, chain):
    """The entry-momentum sweep has a boundary: success above, slip fall-back below; full order agrees."""
    q, qd = _post_slip_impact(gaits, chain, 0.8)
    entry = (gaits.slip.theta_plus, float(gaits.slip.c @ qd[:7]), float(qd[7]))
    ch = _entry_chain(gaits, entry)
    sw = sweep_chain(ch, kind="xi2", value_range=(0.4, 1.0), n=7)
    assert sw.boundaries.size == 1, sw.message
    lam = float(sw.boundaries[0] / ch.slip_entry_state(1.0)[1])
    assert 0.4 < lam < 1.0
    assert sw.relative[0] == pytest.approx(0.4) and sw.verdict[0] == "failure" and sw.verdict[-1] == "success"
    assert ch.evaluate_entry(0.98 * lam).failure_event == "fall_back"
    assert ch.evaluate_entry(1.02 * lam).success
    below = _entry_full_order(gaits.slip, entry, 0.98 * lam)
    above = _entry_full_order(gaits.slip, entry, 1.02 * lam)
    assert below.t_events[1].size == 1 and below.t_events[2].size == 0  # falls back
    assert above.t_events[2].size == 1 and above.t_events[1].size == 0  # sticks


# ----------------------------------------------------------------------------- the stage on recorded phases
def _node(g: Gait, mode: str) -> Group:
    return Group({"alpha": Channel(np.asarray(g.alpha), "rad")},
                 attrs={"theta_range": [g.theta_plus, g.theta_minus], "parametrization": "theta", "mode": mode,
                        "kind": mode})


def _s4_node(q_a, qd_a, *, t0=1.0, t1=1.14, order=5) -> Group:
    """A time-parametrized S4 phase (alpha_all, 7 rows) ending at (q_a, qd_a) in its own (trailing) labels."""
    a = np.tile(np.asarray(q_a, dtype=float)[:, None], (1, order + 1))
    a[:, order - 1] = q_a - qd_a * (t1 - t0) / order
    a[:, : order - 1] = a[:, [order - 1]]
    return Group({"alpha": Channel(a[[1, 2, 3, 4, 5, 6]], "rad"), "alpha_all": Channel(a, "rad")},
                 attrs={"theta_range": [t0, t1], "parametrization": "time", "mode": "('stick', 'slide')",
                        "kind": "S4"})


def _model_with_s4(gaits, chain, fn_error_bw):
    q, qd = _post_slip_impact(gaits, chain, 0.8)
    T = np.asarray(m.RELABEL_MATRIX)
    q_old, qd_old = T @ q[:7], T @ qd[:7]  # trailing-stance labels of S4
    cons = {"S1_00": _node(gaits.normal, "S1"), "S2_01": Group({}, attrs={"kind": "S2"}),
            "S1_02": _node(gaits.normal, "S1"), "S4_03": _s4_node(q_old, qd_old),
            "S3_04": _node(gaits.slip, "S3"), "S1_05": _node(gaits.recovery, "S1")}
    params = Group({}, attrs={f"param_{k}": v for k, v in P.to_dict().items()})
    metrics = Group({}, attrs={"fn_rmse_bw_id_ss": fn_error_bw})
    return Group({"constraints": Group(cons), "params": params, "metrics": metrics}), (q_old, qd_old)


def test_double_stance_exit_is_the_bezier_end():
    q = np.linspace(-0.3, 0.4, 7)
    qd = np.linspace(1.0, -2.0, 7)
    ex = double_stance_exit(_s4_node(q, qd))
    assert np.allclose(ex[0], q, atol=1e-14) and np.allclose(ex[1], qd, atol=1e-12)
    assert double_stance_exit(Group({}, attrs={"parametrization": "theta"})) is None


@pytest.mark.parametrize("fn_error_bw, checked", [(0.01, True), (0.2, False)])
def test_stage_enters_the_chain_from_a_recorded_s4(gaits, chain, fn_error_bw, checked):
    """S1 -> S4 -> S3 -> S1 recorded: the chain starts at the S4 toe-off; force checks follow the GRF error."""
    model, (q_old, qd_old) = _model_with_s4(gaits, chain, fn_error_bw)
    ctx = StageContext(lambda name: model if name == "model" else None, {"trial_id": "synthetic"}, lambda: None)
    grp = HzdStage().run(ctx, HzdParams(sweep="none", mu_slip=MU_SLIP, mu_slip_static=MU_STATIC,
                                        mu_slip_source="param"))["hzd"]
    # the expected entry: toe-off (identity) and relabel of the S4 end, trailing foot at rest
    qn, qdn = m.relabel(np.r_[q_old, 0.0, 0.0], np.r_[qd_old, 0.0, 0.0], P)
    entry = (gaits.slip.theta_plus, float(-qdn[0]), float(qdn[7]))
    ref = _entry_chain(gaits, entry, grf_checks=checked, trailing="auto",
                       slip_sign=float(np.sign(entry[2]))).evaluate_entry(1.0)
    assert grp.attrs["recovery"] == ref.verdict
    assert "S4 (recorded)" in grp.attrs["recovery_chain"]
    assert bool(grp.attrs["recovery_grf_checked"]) is checked
    assert ("recovery_flag" in grp.attrs) is (not checked)
    if ref.success:
        assert grp.attrs["recovery_zeta_final"] == pytest.approx(ref.zeta_final, rel=1e-6)
    # the normal gait is the step whose recorded heel strike was dry (S1_00 -> S2_01), not S1_02 (-> S4)
    assert any("S4_03" in p for p in ctx.problems)
    sw, table = sweep_recovery(model, sweep="xi2", value_range=(0.4, 1.0), n=3,
                               params=HzdParams(mu_slip=MU_SLIP, mu_slip_static=MU_STATIC, mu_slip_source="param"))
    assert table.n_rows == 3 and np.allclose(sw.relative, [0.4, 0.7, 1.0])


def test_measured_slip_friction_is_the_median_rcof_while_sliding():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 2.0, 0.002)
    fn = np.where((t > 0.9) & (t < 1.5), 600.0, 5.0)
    rcof = np.where((t >= 1.0) & (t <= 1.2), 0.07 + 0.002 * rng.standard_normal(t.size), 0.4)
    rcof[(t >= 1.0) & (t <= 1.2) & (np.arange(t.size) % 10 == 0)] = np.nan
    grf = np.column_stack([rcof * fn, fn, np.zeros_like(t)])
    kin = Group({"left": Group({"time": Channel(t, "s"), "rcof": Channel(rcof, "1"),
                                "grf": Channel(grf, "N", "lab", ("x", "y", "z"))})})
    slips = Table({"side": np.array(["left"]), "t_start": np.array([1.0]), "t_end": np.array([1.2])})
    mu = measured_slip_friction(slips, kin, body_weight_n=686.0)
    sel = (t >= 1.0) & (t <= 1.2) & np.isfinite(rcof)
    assert mu == pytest.approx(float(np.median(np.abs(rcof[sel]))), rel=1e-12)
    assert abs(mu - 0.07) < 0.002
    assert measured_slip_friction(None, kin, body_weight_n=686.0) is None
    # unloaded samples (F_n < 0.1 BW) do not count
    fn2 = fn.copy()
    fn2[(t >= 1.0) & (t <= 1.2)] = 10.0
    kin2 = Group({"left": Group({"time": Channel(t, "s"), "rcof": Channel(rcof, "1"),
                                 "grf": Channel(np.column_stack([grf[:, 0], fn2, grf[:, 2]]), "N", "lab",
                                                ("x", "y", "z"))})})
    assert measured_slip_friction(slips, kin2, body_weight_n=686.0) is None


# ----------------------------------------------------------------------------- the sample slip trial
RAW_SLIP = Path(__file__).resolve().parents[1] / "raw" / "sub-sim02"


@pytest.mark.slow
def test_sample_slip_trial_verdict_and_boundary_checked_by_full_order(tmp_path):
    """raw/sub-sim02 (truth: recovered): when the pipeline detects its slip, the stored recovery verdict is
    the truth or is flagged as not robust; the entry sweep's boundary (of the construction that recovers)
    separates a full-order slip that falls back (below) from one that does not (above)."""
    if not RAW_SLIP.is_dir():
        pytest.skip("raw/sub-sim02 absent")
    import json
    import shutil

    from slippipe.cli import main
    from slippipe.io.hdf5 import read_group
    from slippipe.hzd.analysis import analyze
    from slippipe.hzd.construction import regular_gaits
    from slippipe.hzd.trial_model import gaits_from_model, grf_error as _grf_error, params_from_model

    import tests.test_hzd_fullorder as ref

    out = tmp_path / "processed"
    # the slip trial only: with the session's hip range-of-motion trial the verdict is a known miss
    # (tests/test_truth_regression.py); the machinery is checked on the regression hip centre
    raw = tmp_path / "raw" / "sub-sim02"
    shutil.copytree(RAW_SLIP, raw, ignore=shutil.ignore_patterns("*_task-hiprom_*"))
    # with the residual-analysis marker filter: with the default 6 Hz the normal gait fitted before the slip has
    # no admissible fixed point and no chain is built (a strict known miss of tests/test_truth_regression.py)
    for args in (["ingest", str(raw), "-o", str(out), "--cutoff", "residual"], ["validate", str(out)]):
        try:
            main(args)
        except SystemExit as exc:
            assert exc.code in (0, None), (args, exc.code)
    path = next(p for p in out.rglob("*_trial.h5") if "_task-hiprom_" not in p.name)
    truth = json.loads(next(RAW_SLIP.rglob("*_truth.json")).read_text())
    assert truth["hzd_verdict"] == "recovered"
    with h5py.File(path, "r") as f:
        attrs = dict(f["hzd"].attrs)
        kinds = [str(f["model/constraints"][n].attrs.get("kind", "")) for n in f["model/constraints"]]
        n_slips = f["slips/side"].shape[0] if "slips/side" in f else 0
    if "S3" not in kinds:
        pytest.skip(f"the pipeline detects no slip single stance in this trial ({n_slips} slips in /slips, "
                    f"phases {kinds}): no recovery chain to check")
    assert "recovery" in attrs, attrs.get("message")
    assert attrs["recovery"] == "success" or not attrs["verdict_robust"], attrs.get("recovery_message")
    assert "S4 (recorded)" in str(attrs["recovery_chain"])
    # the slip's friction is the measured one (the simulated patch's mu, from the truth)
    mu_true = max((s for s in truth["slips"] if s["in_capture"]), key=lambda s: abs(s["distance_m"]))["mu"]
    assert abs(float(attrs["recovery_mu_slip"]) - mu_true) < 0.005
    model = read_group(path, "model")
    p = params_from_model(dict(model["params"].attrs))
    # the stage's gaits: validate's order-12 fits re-fitted at the HZD order (slippipe.hzd.construction.regular_gaits)
    gaits_hzd = regular_gaits(gaits_from_model(model["constraints"]), p, [])
    res = [analyze(gaits_hzd, p,
                   HzdParams(mu_slip=float(attrs["recovery_mu_slip"]), mu_slip_source="param", invariant=mode),
                   constraints=model["constraints"], grf_error_bw=_grf_error(model), cross_check=False)
           for mode in ("make", "positions")]
    res = [r for r in res if r.recovery is not None and r.recovery.success]
    assert res, "neither construction recovers"
    chain = res[0].chain
    assert chain.entry is not None
    sw = sweep_chain(chain, kind="xi2", value_range=(0.2, 1.0), n=9)
    assert sw.boundaries.size >= 1, sw.message
    lam = float(sw.boundaries[0] / chain.slip_entry_state(1.0)[1])
    assert chain.evaluate_entry(0.98 * lam).failure_event == "fall_back"
    assert chain.evaluate_entry(1.02 * lam).success
    saved = ref.MU_SLIP, ref.P
    ref.MU_SLIP, ref.P = chain.mu_slip, p  # the reference loop reads friction and parameters from its module
    try:
        sols = [_entry_full_order(chain.slip, chain.entry, scale, t_max=0.5, slip_sign=chain.slip_sign)
                for scale in (0.98 * lam, 1.02 * lam)]
    finally:
        ref.MU_SLIP, ref.P = saved
    assert sols[0].t_events[1].size == 1  # below the boundary: thetadot reaches 0 in the slip
    assert sols[1].t_events[1].size == 0  # above: no fall back in the slip phase (it sticks or ends the step)
    assert sols[1].t_events[0].size + sols[1].t_events[2].size == 1


# ------------------------------------------------- an entry chain when the normal gait has no fixed point
def _no_orbit(per):
    """``per`` as a map that found no fixed point (what the stage gets when every step loses xi2)."""
    nan = float("nan")
    return dataclasses.replace(per, exists=False, stable=False, success=False, fixed_point_xi2=nan,
                               fixed_point_zeta=nan, multiplier=nan, invariant_region_zeta_min=nan,
                               invariant_region_zeta_max=nan, message="no fixed point (planted)")


def _entry_at(gaits, chain, scale, **kw):
    q, qd = _post_slip_impact(gaits, chain, scale)
    g_s = gaits.slip
    return _entry_chain(gaits, (float(g_s.c @ q[:7]), float(g_s.c @ qd[:7]), float(qd[7])), **kw)


@pytest.mark.parametrize("scale", [0.5, 0.8, 1.3])
def test_entry_chain_without_a_fixed_point_decides_only_a_fall_before_the_region(gaits, chain, scale):
    """The entry does not start from the fixed point: a fall in the slip or a later step is the same failure
    without the orbit; a chain that reaches the end needs the orbit's region and fails only there."""
    ref = _entry_at(gaits, chain, scale).evaluate_entry(1.0)
    res = _entry_at(gaits, chain, scale, periodic=_no_orbit(chain.periodic)).evaluate_entry(1.0)
    if ref.failure_phase not in ("", "region"):  # 0.5: falls back in the slip; 1.3: the recovery step's friction
        assert (res.verdict, res.failure_phase, res.failure_event) == (ref.verdict, ref.failure_phase,
                                                                       ref.failure_event)
    else:  # 0.8: recovered with the orbit; without it only the region test is missing
        assert ref.success
        assert (res.verdict, res.failure_phase, res.failure_event) == ("failure", "region", "unstable_gait")
        assert res.zeta_final == pytest.approx(ref.zeta_final, rel=1e-12)


def test_no_fixed_point_gives_no_recovery_verdict_unless_the_chain_falls_first(gaits, chain, monkeypatch):
    """The analysis: without the orbit, a chain that reaches the region gives no verdict (the reason says why),
    a chain that falls in the slip keeps its failure."""
    import slippipe.hzd.analysis as an

    per = _no_orbit(chain.periodic)
    got = {}
    for scale in (0.5, 0.8):
        ch = _entry_at(gaits, chain, scale, periodic=per)
        monkeypatch.setattr(an, "recovery_chain", lambda *a, _ch=ch, **k: (_ch, {"grf_note": ""}))
        probs: list = []
        _, rec, _, _, _ = an.evaluate_recovery(None, 0, [], gaits.normal, P, HzdParams(sweep="none"), per=per,
                                               predicted=None, constraints=None, mu_slip_measured=None,
                                               grf_error_bw=None, problems=probs, double_stances=None, ds_law=None)
        got[scale] = (None if rec is None else (rec.verdict, rec.failure_phase), probs)
    assert got[0.5][0] == ("failure", "slip")
    assert any("before the chain uses the normal gait" in p for p in got[0.5][1])
    assert got[0.8][0] is None
    assert any("no recovery verdict" in p and "no fixed point (planted)" in p for p in got[0.8][1])


def test_without_an_orbit_only_phases_off_the_normal_gait_decide(gaits, chain):
    """decided_without_orbit: the slip, and the recovery step onto a recorded recovery gait, decide; the normal
    touchdown, step and region do not, nor the recovery step where the normal gait stands in for it."""
    from slippipe.hzd.analysis import decided_without_orbit
    from slippipe.hzd.chain import RecoveryResult

    def failed(phase):
        return RecoveryResult(False, "failure", phase, "lift_off", "", -1.0, 0.0, float("nan"), float("nan"), ())

    stand_in = RecoveryChain(gaits.normal, gaits.slip, gaits.normal, P, mu_slip=MU_SLIP, mu_floor=MU_FLOOR,
                             mu_slip_static=MU_STATIC)
    for phase, own, with_stand_in in (("slip", True, True), ("recovery_impact", True, False),
                                      ("recovery", True, False), ("normal_impact", False, False),
                                      ("normal", False, False), ("region", False, False)):
        assert decided_without_orbit(failed(phase), chain) is own, phase
        assert decided_without_orbit(failed(phase), stand_in) is with_stand_in, phase
    ok = RecoveryResult(True, "success", "", "", "", -1.0, 0.0, -1.0, 0.5, ())
    assert not decided_without_orbit(ok, chain)


def test_singular_stick_tables_of_the_slip_gait_matter_only_after_the_slip_stops(gaits, chain, monkeypatch):
    """A slip gait whose non-slip zero dynamics are singular (I(theta) changes sign) still decides a fall back in
    the slip; a slip that stops needs those tables, and the chain then refuses (HzdError), as before."""
    import slippipe.hzd.chain as ch_mod
    from slippipe.hzd import NonslipZeroDynamics
    from slippipe.hzd.gait import HzdError

    def singular_for_slip(gait, p, n_grid=801):
        if gait is gaits.slip:
            raise HzdError(f"gait {gait.name!r}: I(theta) = D_s[0,:] q'(theta) changes sign (planted)")
        return NonslipZeroDynamics(gait, p, n_grid=n_grid)

    ref_low = _entry_at(gaits, chain, 0.5).evaluate_entry(1.0)
    ref_mid = _entry_at(gaits, chain, 0.8).evaluate_entry(1.0)
    assert (ref_low.failure_phase, ref_low.failure_event) == ("slip", "fall_back")
    assert ref_mid.success and "slip stopped" in ref_mid.phases[0].message
    monkeypatch.setattr(ch_mod, "NonslipZeroDynamics", singular_for_slip)
    low = _entry_at(gaits, chain, 0.5).evaluate_entry(1.0)
    assert (low.verdict, low.failure_phase, low.failure_event) == ("failure", "slip", "fall_back")
    with pytest.raises(HzdError, match="the slip stops, and the stance after it has no zero dynamics.*planted"):
        _entry_at(gaits, chain, 0.8).evaluate_entry(1.0)
