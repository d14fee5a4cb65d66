"""The double stance's share of xi2 in the map: the blended entry path and the trailing-load pin (issue 25, sixth pass).

The exact walk is the truth of the committed simulated walk raw/sub-sim01 (its trajectories fitted directly, as in
tests/test_hzd_double_stance.py); the truth's xi2 is ``D[0, :7](q) qdot`` of its differentiated ``q``
(tools/ds_balance.py).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from slippipe import model as _m
from slippipe.hzd.double_stance import DoubleStance, DoubleStanceLaw, _strike, double_stance_step
from slippipe.hzd.gait import HzdError, bezier_eval
from slippipe.hzd.nonslip import NonslipZeroDynamics
from slippipe.hzd.trial_model import PROFILE_POINTS, trailing_load_profile

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
import test_hzd_double_stance as W  # noqa: E402  (the exact walk's steps and forces)


def _tool():
    spec = importlib.util.spec_from_file_location("ds_balance", ROOT / "tools" / "ds_balance.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_blended_path_starts_at_the_entry_and_ends_on_the_recorded_exit():
    rng = np.random.default_rng(7)
    ds = DoubleStance(rng.normal(size=(7, 9)), 0.14, name="S2_x")
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    b = ds.blended(q0, qd0)
    assert b.order == 8 and b.duration_s == ds.duration_s
    np.testing.assert_allclose(b.state(0.0)[0], q0, atol=1e-12)
    np.testing.assert_allclose(b.state(0.0)[1], qd0, atol=1e-9)
    for n in range(3):   # position, rate and acceleration of the exit are the recorded ones (rounding: 1e-10)
        np.testing.assert_allclose(bezier_eval(b.alpha, 1.0, n), bezier_eval(ds.alpha, 1.0, n), atol=1e-9)
    s = 0.37
    w = 1.0 - s**3 * (10 - 15 * s + 6 * s * s)
    want = ds.state(s)[0] + (q0 - ds.state(0.0)[0] + 0.14 * s * (qd0 - ds.state(0.0)[1])) * w
    np.testing.assert_allclose(b.state(s)[0], want, atol=1e-12)
    assert DoubleStance(rng.normal(size=(7, 4)), 0.1).blended(q0, qd0).order == 6   # order max(M, 6)
    with pytest.raises(HzdError, match="entry"):
        DoubleStanceLaw(entry="jump")


def test_load_target_pins_only_the_trailing_normal_force():
    rng = np.random.default_rng(3)
    alpha = rng.normal(size=(7, 6))
    tab = np.column_stack([np.linspace(0, 1, 5), np.full(5, -20.0), np.full(5, 600.0), np.full(5, 5.0),
                           np.array([300.0, 250, 150, 60, -4])])
    on, off = DoubleStanceLaw(trailing_load=True, use_forces=False), DoubleStanceLaw(use_forces=False)
    measured = DoubleStance(alpha, 0.1, forces=tab)
    assert measured.load_target(DoubleStanceLaw()) is measured.forces          # pinned: all four
    assert measured.load_target(off) is None                                   # torque weights
    got = measured.load_target(on)                                             # its own trailing F_n, >= 0
    np.testing.assert_array_equal(got[:, 0], tab[:, 0])
    np.testing.assert_array_equal(got[:, 4], np.maximum(tab[:, 4], 0.0))
    assert np.all(np.isnan(got[:, 1:4]))
    prof = DoubleStance(alpha, 0.1, trailing_load=tab[:, [0, 4]])
    np.testing.assert_array_equal(prof.load_target(on)[:, 4], np.maximum(tab[:, 4], 0.0))
    assert prof.load_target(off) is None and prof.blended(alpha[:, 0], alpha[:, 1]).trailing_load is not None
    with pytest.raises(HzdError, match="trailing_load"):
        DoubleStance(alpha, 0.1, trailing_load=tab[::-1, [0, 4]])


def test_trailing_load_profile_is_the_median_of_the_measured_double_stances():
    from slippipe.trial import Channel, Group

    def s2(fn_trail):
        tab = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.full(5, 600.0), np.zeros(5), fn_trail])
        return Group({"alpha_all": Channel(np.zeros((7, 5)), unit="rad"), "grf_measured": Channel(tab, unit="N")},
                     attrs={"kind": "S2", "parametrization": "time", "theta_range": [0.0, 0.1]})
    ramp = np.linspace(400.0, 0.0, 5)
    cons = Group({"S2_00": Group({"alpha_all": Channel(np.zeros((7, 5)), unit="rad")},
                                 attrs={"kind": "S2", "parametrization": "time", "theta_range": [0.0, 0.1]}),
                  "S1_01": Group({}, attrs={"kind": "S1", "parametrization": "theta"}),
                  "S2_02": s2(ramp), "S2_04": s2(ramp + 100.0), "S2_06": s2(ramp + 30.0)})
    prof = trailing_load_profile(cons)
    assert prof.shape == (PROFILE_POINTS, 2)
    np.testing.assert_allclose(prof[:, 1], np.linspace(430.0, 30.0, PROFILE_POINTS), atol=1e-9)  # the median
    assert trailing_load_profile(Group({"S1_01": Group({}, attrs={"kind": "S1"})})) is None
    from slippipe.hzd.trial_model import double_stance_before
    ds = double_stance_before(cons, "S1_01")
    assert ds.name == "S2_00" and ds.forces is None
    np.testing.assert_array_equal(ds.trailing_load, prof)


@pytest.mark.skipif(not W.TRUTH.exists(), reason="the simulated walk is not in raw/")
def test_trailing_load_gives_the_exact_walks_double_stance_momentum():
    """On the model's own walk, the double stance from the truth's pre-strike xi2 with the truth's trailing-foot
    load pinned keeps the truth's share of xi2 within 1 % on every step (measured 0.01-0.8 %); with the squeeze
    of the torque weights it keeps 3.6-4.0 % more than the truth (measured 2026-12-25). Off, the law is the
    torque-weight one bit for bit."""
    p, steps = W._steps()
    segs = _tool().truth_xi2(json.loads(W.TRUTH.read_text()))
    for ds, g, t_ds0, *_ in steps:
        s2 = min(segs, key=lambda s: abs(s[0] - t_ds0))
        before = [s for s in segs if s[2] == "S1" and abs(s[1] - s2[0]) < 0.011]
        assert s2[2] == "S2" and abs(s2[0] - t_ds0) < 0.011 and before
        truth_share = s2[4] / s2[3]
        pre = W._pre_strike(g, NonslipZeroDynamics(g, p), before[0][4])
        imp, _ = _strike(*pre, p, mu_s=0.8)
        xi2_plus = float(_m.mass_matrix(imp.q_plus, p)[0, :7] @ imp.qdot_plus[:7])
        tab = W._truth_forces(ds, t_ds0)
        pinned = DoubleStance(ds.alpha, ds.duration_s, trailing_load=tab[:, [0, 4]])
        on = double_stance_step(*pre, pinned, p, law=DoubleStanceLaw(trailing_load=True))
        weights = double_stance_step(*pre, ds, p)
        assert on.valid and weights.valid, (on.message, weights.message)
        assert abs(on.xi2_exit / xi2_plus - truth_share) < 0.01, (t_ds0, on.xi2_exit / xi2_plus, truth_share)
        assert abs(on.xi2_exit / xi2_plus - truth_share) < abs(weights.xi2_exit / xi2_plus - truth_share)
        off = double_stance_step(*pre, pinned, p)
        np.testing.assert_array_equal(off.q_exit, weights.q_exit)
