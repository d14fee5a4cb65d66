"""The periodic verdict of /hzd (issue 22): its words and rules, the admissibility numbers, the portrait's
closure on the map's own fixed point, and the fixed point recomputed from the trial file alone."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

import slippipe.model as m
from slippipe.hzd import Gait, NonslipZeroDynamics, demo_gaits, poincare_map
from slippipe.hzd.double_stance import DoubleStance, DoubleStanceLaw, poincare_map_ds
from slippipe.hzd.results import HzdResult
from slippipe.hzd.verdict import STEP_TIME_FACTOR, VERDICTS, periodic_verdict
from slippipe.io.hdf5 import write_trial_file
from slippipe.model import PARAM_NAMES, BipedParams
from slippipe.stages.base import StageContext
from slippipe.hzd.analysis import periodic_portrait
from slippipe.hzd.trial_model import recorded_step_time
from slippipe.stages.hzd import HzdParams, HzdStage
from slippipe.trial import Channel, Group

P = m.from_height_mass(1.75, 70.0)


@pytest.fixture(scope="module")
def demo():
    g = demo_gaits(P)
    return g, poincare_map(g.normal, P, mu=0.8)


# ----------------------------------------------------------------------------- words and rules
def test_verdict_words_and_rules(demo):
    """Each verdict from a real map with one property changed; an inadmissible orbit is never 'stable'."""
    _, per = demo
    T = per.step_time
    assert per.exists and per.min_fn > 0 and per.max_friction_ratio < per.friction_mu == 0.8
    v = periodic_verdict(per, recorded_step_time_s=T)
    assert v.verdict == "stable" and v.admissible and v.step_time_ratio == pytest.approx(1.0, abs=1e-12)
    cases = {
        "contact": dataclasses.replace(per, min_fn=-8.4e7),          # the user's walk: F_n = -8.4e7 N
        "friction": dataclasses.replace(per, max_friction_ratio=0.81),
    }
    for rule, bad in cases.items():
        v = periodic_verdict(bad, recorded_step_time_s=T)
        assert v.verdict == "inadmissible" and v.violations == (rule,) and not v.admissible
    # step time: a factor STEP_TIME_FACTOR either way is the limit
    for factor, word in ((0.99 * STEP_TIME_FACTOR, "stable"), (1.01 * STEP_TIME_FACTOR, "inadmissible"),
                         (1.01 / STEP_TIME_FACTOR, "stable"), (0.99 / STEP_TIME_FACTOR, "inadmissible")):
        assert periodic_verdict(per, recorded_step_time_s=T / factor).verdict == word, factor
    # the user's walk: 1.83 s for a 0.5 s recorded step, with F_n < 0 and a stable multiplier
    v = periodic_verdict(dataclasses.replace(per, step_time=1.83, min_fn=-8.4e7, max_friction_ratio=1.9e16),
                         recorded_step_time_s=0.5)
    assert v.verdict == "inadmissible" and v.violations == ("contact", "friction", "step time")
    assert "1.83 s against the recorded 0.50 s" in v.reason
    # unstable only when admissible; inadmissible wins over unstable
    assert periodic_verdict(dataclasses.replace(per, multiplier=1.2), recorded_step_time_s=T).verdict == "unstable"
    assert periodic_verdict(dataclasses.replace(per, multiplier=-1.0), recorded_step_time_s=T).verdict == "unstable"
    assert periodic_verdict(dataclasses.replace(per, multiplier=1.2, min_fn=-1.0),
                            recorded_step_time_s=T).verdict == "inadmissible"
    # no fixed point is not "unstable"; no map is "not analysable"
    nofp = dataclasses.replace(per, exists=False, stable=False, multiplier=float("nan"))
    assert periodic_verdict(nofp, recorded_step_time_s=T).verdict == "no fixed point"
    v = periodic_verdict(per, analysed=False, why="the swing foot does not reach the floor")
    assert v.verdict == "not analysable" and "swing foot" in v.reason
    v = periodic_verdict(per, analysed=False, why="gait 'S1_01': misses the floor; no heel strike to map; gait "
                         "'S1_03': misses the floor; no heel strike to map; gait 'S1_05': misses the floor")
    assert v.reason.count("S1_") == 1 and "2 more single stances tried" in v.reason
    lossy = dataclasses.replace(nofp, model="double stance", message="no fixed point of the map through the double "
                                "stance ...; |xi2-'| / |xi2-| = 0.562-0.680 where the step completes")
    v = periodic_verdict(lossy, recorded_step_time_s=T)
    assert v.verdict == "no fixed point" and "less angular momentum" in v.reason
    # unknown recorded step: the other rules still decide, the reason says the time was not compared
    v = periodic_verdict(per)
    assert v.verdict == "stable" and "not compared" in v.reason
    for w in ("stable", "unstable", "no fixed point", "inadmissible", "not analysable"):
        assert w in VERDICTS
    assert len(VERDICTS) == 5


def test_impact_map_admissibility_numbers(demo):
    """The impact map's orbit starts at theta+ with delta xi2*; min F_n and |F_x|/F_n are the step's own."""
    g, per = demo
    zd = NonslipZeroDynamics(g.normal, P)
    assert per.theta_start == g.normal.theta_plus
    assert per.xi2_start == pytest.approx(per.delta * per.fixed_point_xi2, rel=1e-15)
    th = zd.table.theta
    z = (per.delta**2 * per.fixed_point_zeta - zd.table.V) / zd.table.F
    fx, fn = zd.ground_reaction(th, z)
    assert per.min_fn == fn.min() and per.max_friction_ratio == np.max(np.abs(fx) / fn)
    # body-weight scale: a 70 kg walker's single stance carries 0.3-2 body weights
    assert 0.3 * P.total_mass * P.gravity < per.min_fn < P.total_mass * P.gravity


# ----------------------------------------------------------------------------- the stage on a /model group
def _model(gait, t_recorded):
    cons = {"S1_00": Group({"alpha": Channel(np.asarray(gait.alpha), "rad")},
                           attrs={"theta_range": [gait.theta_plus, gait.theta_minus], "gamma": 0.0,
                                  "rmse_rad": [0.0] * 7, "parametrization": "theta", "mode": "S1"})}
    phases = Group({"name": Channel(np.array(["S1_00"]), "1"),
                    "t_start_recorded": Channel(np.array([1.0]), "s"),
                    "t_end_recorded": Channel(np.array([1.0 + t_recorded]), "s")})
    params = Group({}, attrs={f"param_{k}": v for k, v in P.to_dict().items()})
    return Group({"constraints": Group(cons), "params": params, "phases": phases})


def _run_stage(model):
    ctx = StageContext(lambda name: model if name == "model" else None, {"trial_id": "synthetic"}, lambda: None)
    return HzdStage().run(ctx, HzdParams(sweep="none"))["hzd"]


def _params_from_file(f) -> BipedParams:
    a = f["model/params"].attrs
    return BipedParams.from_dict({k: float(a[f"param_{k}"]) for k in PARAM_NAMES})


def test_stage_verdict_and_reproduce_from_the_file(tmp_path, demo):
    """The stage writes the verdict, the admissibility and /hzd/gait; the file alone (h5py) gives the fixed point."""
    g, per = demo
    # the demo gait with its start slopes bent by 0.02 rad, so that hybrid invariance ("make") changes alpha_1:
    # the analysed gait then differs from the stored re-fit, and only the analysed one gives the fixed point
    alpha = np.array(g.normal.alpha)
    alpha[:, 1] += 0.02
    model = _model(g.normal.replace(alpha=alpha), per.step_time)
    hzd = _run_stage(model)
    a = hzd.attrs
    assert np.max(np.abs(hzd["gait/analysed/alpha"].data - hzd["gait/refit/alpha"].data)) > 1e-3
    assert a["verdict"] == "stable" and a["verdict"] in VERDICTS and a["verdict_reason"].endswith(".")
    assert a["recorded_step_time_s"] == pytest.approx(per.step_time, rel=1e-12)
    assert a["periodic_min_fn_n_unit"] == "N" and a["periodic_step_time_s_unit"] == "s"
    path = write_trial_file(tmp_path / "t.h5", {"model": model, "hzd": hzd}, root_attrs={"trial_id": "synthetic"})
    with h5py.File(path, "r") as f:
        gg = f["hzd/gait"]
        node = gg["analysed"]
        assert node.attrs["theta_plus_unit"] == "rad" and node["alpha"].attrs.get("unit", "rad") == "rad"
        gait = Gait(node["alpha"][()], theta_plus=float(node.attrs["theta_plus"]),
                    theta_minus=float(node.attrs["theta_minus"]), c=node.attrs["c"])
        assert gg.attrs["periodic_model"] == "impact"
        again = poincare_map(gait, _params_from_file(f), mu=float(gg.attrs["mu"]), trailing=str(gg.attrs["trailing"]))
        stored = float(f["hzd"].attrs["fixed_point_xi2"])
        assert {"refit", "restricted", "analysed"} <= set(gg)
        xi2 = f["hzd/portrait/predicted/xi2"][()]
        theta = f["hzd/portrait/predicted/theta"][()]
    # the closed form from the same float64 coefficients: equal to rounding
    assert again.fixed_point_xi2 == pytest.approx(stored, rel=1e-12)
    assert again.multiplier == pytest.approx(float(a["multiplier"]), rel=1e-12)
    # the predicted portrait closes on the map's own fixed point (closed form; no integrator between them)
    assert theta[0] == pytest.approx(a["periodic_theta_start"], abs=1e-15)
    assert abs(xi2[-1] - stored) / abs(stored) < 1e-9


def test_stage_calls_a_too_slow_orbit_inadmissible(demo):
    """The same gait against a recorded step 2.2 times faster: a stable multiplier, but not this walk's gait."""
    g, per = demo
    hzd = _run_stage(_model(g.normal, per.step_time / 2.2))
    assert hzd.attrs["stable"] and hzd.attrs["verdict"] == "inadmissible"
    assert hzd.attrs["periodic_violations"] == "step time" and "recorded" in hzd.attrs["verdict_reason"]


def test_recorded_step_time_includes_the_double_stance_before():
    names = np.array(["S2_00", "S1_01", "S2_02", "S1_03"])
    t0 = np.array([0.30, 0.44, 0.86, 1.00])
    t1 = np.array([0.44, 0.86, 1.00, 1.41])
    model = Group({"phases": Group({"name": Channel(names, "1"), "t_start_recorded": Channel(t0, "s"),
                                    "t_end_recorded": Channel(t1, "s")})})
    assert recorded_step_time(model, "S1_03") == pytest.approx(0.55, abs=1e-12)
    assert recorded_step_time(model, "S1_01") == pytest.approx(0.56, abs=1e-12)
    assert np.isnan(recorded_step_time(model, "S1_09")) and np.isnan(recorded_step_time(Group({}), "S1_01"))


# ----------------------------------------------------------------------------- the map through the double stance
@pytest.fixture(scope="module")
def ds_map():
    from .test_hzd_double_stance import TRUTH, _steps

    if not TRUTH.exists():
        pytest.skip("the simulated walk is not in raw/")
    p, steps = _steps()
    ds, g, *_ = steps[0]
    return p, ds, g, poincare_map_ds(g, ds, p, mu=0.8, n_bisect=4)


def test_portrait_closes_on_the_double_stance_fixed_point(ds_map):
    """The portrait starts at the simulated toe-off (the map's start), not at the recorded exit theta+, and
    ends on xi2*. The gap is the map's own root-finding residual: Brent to xtol 1e-8 |xi2_rec| (xi2_rec
    within 0.4-2.5 |xi2*|) times |1 - multiplier| (< 2 for an admissible stable orbit): < 1e-7 relative."""
    p, ds, g, per = ds_map
    assert per.exists and per.model == "double stance"
    zd = NonslipZeroDynamics(g, p)
    por = periodic_portrait(zd, per)
    assert por["theta"][0] == per.theta_start and por["xi2"][0] == pytest.approx(per.xi2_start, rel=1e-12)
    assert abs(por["theta"][0] - g.theta_plus) > 1e-4   # the two starts differ on this walk
    gap = abs(por["xi2"][-1] - per.fixed_point_xi2) / abs(per.fixed_point_xi2)
    assert gap < 1e-7, gap
    # the old portrait (from the recorded exit theta+ with the same xi2) does not close: the test can tell
    old = zd.xi2(zd.table.theta, per.xi2_start)
    assert abs(old[-1] - per.fixed_point_xi2) / abs(per.fixed_point_xi2) > 1e-4


def test_double_stance_fixed_point_from_the_file_alone(tmp_path, ds_map):
    """/hzd/gait holds the analysed gait, the double stance and its law: h5py + /model/params give the fixed point.
    Same code on the same float64 inputs: equal to the root finder's own tolerance (xtol 1e-8 |xi2_rec|)."""
    p, ds, g, per = ds_map
    law = DoubleStanceLaw()
    res = HzdResult(per, predicted=periodic_portrait(NonslipZeroDynamics(g, p), per),
                    gait_record={"phase": "S1_01", "refit": g, "analysed": g, "model": per.model, "mu": 0.8,
                                 "trailing": "auto", "double_stance": ds, "law": law, "n_bisect": 4},
                    recorded_step_time_s=per.step_time)
    params = Group({}, attrs={f"param_{k}": v for k, v in p.to_dict().items()})
    path = write_trial_file(tmp_path / "ds.h5", {"model": Group({"params": params}), "hzd": res.to_group()},
                            root_attrs={"trial_id": "synthetic"})
    with h5py.File(path, "r") as f:
        gg = f["hzd/gait"]
        a = gg.attrs
        node = gg["analysed"]
        gait = Gait(node["alpha"][()], theta_plus=float(node.attrs["theta_plus"]),
                    theta_minus=float(node.attrs["theta_minus"]), c=node.attrs["c"])
        dsn = gg["double_stance"]
        ds2 = DoubleStance(dsn["alpha_all"][()], float(dsn.attrs["duration_s"]), name=str(dsn.attrs["name"]))
        law2 = DoubleStanceLaw(torque_weights=a["law_torque_weights"], damping=float(a["law_damping"]),
                               kp=float(a["law_kp"]), kd=float(a["law_kd"]), dt=float(a["law_dt"]),
                               mu_s=float(a["law_mu_s"]), replan=bool(a["law_replan"]))
        again = poincare_map_ds(gait, ds2, _params_from_file(f), mu=float(a["mu"]), law=law2,
                                n_bisect=int(a["n_bisect"]))
        stored = float(f["hzd"].attrs["fixed_point_xi2"])
        assert f["hzd"].attrs["verdict"] in VERDICTS
    assert abs(again.fixed_point_xi2 - stored) / abs(stored) < 1e-8
    assert again.multiplier == pytest.approx(per.multiplier, rel=1e-6)


def test_impact_map_without_fixed_point_says_where_xi2_goes(demo):
    """The impact map's 'no fixed point' names the heel strike's and the single stance's share of xi2; the step
    ratios are rho's own (the slowest completing step, zeta- = V_max / delta^2, and the fast-step limit)."""
    import re

    _, per = demo
    lossy = dataclasses.replace(per, delta=0.6, exists=False, stable=False, multiplier=float("nan"))
    v = periodic_verdict(lossy, recorded_step_time_s=per.step_time)
    assert v.verdict == "no fixed point" and "the heel strike keeps 60.0 % of xi2" in v.reason
    fast = float(re.search(r"for fast steps \(step ratio ([0-9.]+)\)", v.reason).group(1))
    slow = float(re.search(r"V_max = [0-9.e+]+; step ratio ([0-9.]+)\)", v.reason).group(1))
    z0 = per.V_max / 0.6**2  # zeta- of the slowest step whose single stance passes the barrier
    assert slow == pytest.approx(np.sqrt(lossy.rho(z0) / z0), abs=6e-4)  # printed to 3 decimals
    z_big = 1e12  # gravity's work negligible
    assert fast == pytest.approx(np.sqrt(lossy.rho(z_big) / z_big), abs=6e-4)
    assert slow < 1 and fast < 1  # every completing step loses xi2: no fixed point, as the map says


# --- the maps' cross-check compares verdict words -----------------------------------------------------------
def _ds_result(*, exists: bool, multiplier: float = float("nan")) -> "PoincareResult":
    from slippipe.hzd.poincare import PoincareResult

    nan = float("nan")
    return PoincareResult(delta=nan, F_minus=nan, V_minus=nan, V_max=nan, fixed_point_zeta=nan,
                          fixed_point_xi2=-50.0 if exists else nan, multiplier=multiplier,
                          stable=bool(exists and abs(multiplier) < 1), exists=exists,
                          invariant_region_zeta_min=nan, fixed_point_thetadot=nan, step_time=0.55 if exists else nan,
                          grf_ok=exists, tau_gain=np.full(6, nan), eta_plus=nan, success=False,
                          message="" if exists else "no fixed point of the map through the double stance",
                          model="double stance", min_fn=400.0 if exists else nan,
                          max_friction_ratio=0.3 if exists else nan, friction_mu=0.8)


@pytest.mark.parametrize("mine, other, robust", [
    (dict(exists=True, multiplier=1.09), dict(exists=False), False),          # unstable vs no fixed point
    (dict(exists=False), dict(exists=True, multiplier=1.2), False),           # no fixed point vs unstable
    (dict(exists=True, multiplier=0.4), dict(exists=True, multiplier=0.7), True),   # stable both
    (dict(exists=False), dict(exists=False), True),                           # no fixed point both
])
def test_map_cross_check_flags_a_different_verdict_word(monkeypatch, mine, other, robust):
    """"unstable" where the re-planned double stance finds no fixed point is not one finding (a fresh 1.70 m,
    55 kg steady walk: m 1.09 against no fixed point, stored as robust before)."""
    import slippipe.hzd.analysis as an

    per, alt = _ds_result(**mine), _ds_result(**other)
    monkeypatch.setattr(an, "double_stance_map", lambda *a, **k: (alt,))
    info, problems = {}, []
    t_rec = 0.55

    def is_stable(r):
        return periodic_verdict(r, recorded_step_time_s=t_rec).verdict == "stable"
    from types import SimpleNamespace

    params = SimpleNamespace(mu_floor=0.8, map_double_stance="recorded")
    an.cross_check_maps(None, None, params, per=per, per_impact=per, ds_map=(per,), constraints=None, ds_law=None,
                        is_stable=is_stable, t_rec=t_rec, info=info, problems=problems)
    assert info.get("verdict_robust", True) is robust
    assert bool(problems) is (not robust)
    if not robust:
        words = [periodic_verdict(r, recorded_step_time_s=t_rec).verdict for r in (per, alt)]
        assert all(w in problems[0] for w in words), problems
