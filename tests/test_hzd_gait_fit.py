"""The single-stance fit of the map (the order-9 re-fit, not validate's order-12 fit) and the double stance's squeeze
(``ds_squeeze``): issue 25, seventh pass (docs/hzd.md, "The squeeze between the feet and validate's fit, measured").

The exact walk is the truth of the committed simulated walk raw/sub-sim01: its first double stance and the single
stance after it, fitted directly (the double stance at order 7 as in tests/test_hzd_double_stance.py, the single
stance at validate's order 12), stored as a ``/model/constraints`` group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slippipe.control.fit import fit_eq9, trapezoid_weights
from slippipe.hzd import analysis as A
from slippipe.hzd.double_stance import DoubleStance, DoubleStanceLaw
from slippipe.hzd.gait import Gait
from slippipe.hzd.results import gait_group
from slippipe.hzd.trial_model import double_stance_law, gaits_from_model
from slippipe.stages.hzd import HzdParams
from slippipe.trial import Channel, Group

from conftest import truth_runs

TRUTH = (Path(__file__).resolve().parents[1] / "raw" / "sub-sim01" / "ses-01" / "motion"
         / "sub-sim01_ses-01_task-walk_run-01_truth.json")


def _first_step():
    """``(p, constraints)``: the truth's first double stance (S2_00, order 7 in time) and single stance after it
    (S1_01, order 12 in theta = -q1), as validate stores them."""
    p, t, q, runs, _ = truth_runs(TRUTH)
    (kp, a0, _), (k, a, b) = next(((r0, r1) for r0, r1 in zip(runs[:-1], runs[1:])
                                   if r0[0].startswith("S2") and r1[0].startswith("S1") and r0[1] > 0))
    s = (t[a0:a + 1] - t[a0]) / (t[a] - t[a0])
    ds = fit_eq9(s, q[a0:a + 1], order=7, gamma=3e-5, weights=trapezoid_weights(s))
    g = Gait.fit(-q[a:b, 0], q[a:b, 1:7], order=12, name="S1_01")
    cons = Group({
        "S2_00": Group({"alpha_all": Channel(np.asarray(ds.alpha), unit="rad")},
                       attrs={"kind": "S2", "parametrization": "time", "theta_range": [float(t[a0]), float(t[a])]}),
        "S1_01": Group({"alpha": Channel(np.asarray(g.alpha), unit="rad")},
                       attrs={"kind": "S1", "mode": "S1", "parametrization": "theta",
                              "theta_range": [g.theta_plus, g.theta_minus]}),
    })
    return p, cons


@pytest.fixture(scope="module")
def step():
    if not TRUTH.exists():
        pytest.skip("the simulated walk is not in raw/")
    return _first_step()


def test_the_map_runs_on_the_refit_whose_orbit_is_admissible(step):
    """The stage's map runs on the order-9 re-fit (regular_gaits): on the exact walk its fixed point through the
    recorded double stance is stable and admissible (m 0.41, min F_n 353 N, measured 2026-12-25). Validate's order-12
    fit as stored gives a fixed point 7 % away (xi2* -95.8 against -89.2) whose single stance needs the stance foot
    to pull on the floor (min F_n -1196 N): inadmissible. On fresh batteries that fit gave 3 wrong recovery
    verdicts of 20 (docs/hzd.md), so the option that used it was dropped."""
    p, cons = step
    raw = gaits_from_model(cons)
    assert raw[0][2].order == 12
    refit = A.analyze_regular(raw, p, HzdParams(), constraints=cons, cross_check=False).periodic
    as_fitted = A.analyze(raw, p, HzdParams(), constraints=cons, cross_check=False, problems=[]).periodic
    assert refit.model == as_fitted.model == "double stance"
    assert refit.stable and refit.grf_ok and refit.min_fn > 100.0, (refit.message, refit.min_fn)
    assert as_fitted.exists and not as_fitted.grf_ok and as_fitted.min_fn < -500.0, (as_fitted.message,
                                                                                     as_fitted.min_fn)
    assert abs(as_fitted.fixed_point_xi2 / refit.fixed_point_xi2 - 1) > 0.03


def _with_truth_forces(p, cons):
    """``cons`` with the truth's per-foot forces stored on S2_00 as validate's ``grf_measured`` table."""
    import test_hzd_double_stance as W  # the truth's forces over a double stance (tests/ is on sys.path)

    node = cons["S2_00"]
    ds = DoubleStance(np.asarray(node["alpha_all"].data), float(np.diff(node.attrs["theta_range"])[0]), name="S2_00")
    tab = W._truth_forces(ds, float(node.attrs["theta_range"][0]))
    items = dict(cons.items)
    items["S2_00"] = Group({"alpha_all": node["alpha_all"], "grf_measured": Channel(tab, unit="N")},
                           attrs=dict(node.attrs))
    return Group(items), tab


def test_ds_squeeze_trailing_load_pins_the_maps_double_stance(step):
    """ds_squeeze 'trailing load': the map's double stance (map_double_stance 'recorded', torque weights otherwise)
    pins the trailing foot's F_n to the measured one (here the truth's), and the map's note says so. The torque-weight
    law ignores the table (the same fixed point as without it: stable, m 0.41, measured 2026-12-25); pinned, the
    strike and double stance keep less xi2 (the torque weights keep ~4 % more than the truth,
    tests/test_hzd_ds_balance.py) and on the order-9 re-fit the map has no fixed point (measured: |xi2-'|/|xi2-|
    0.943-0.993 over the range): a more faithful double stance, a different verdict (docs/hzd.md)."""
    p, cons = step
    cons_f, _ = _with_truth_forces(p, cons)
    res = {}
    for squeeze in ("torque weights", "trailing load"):
        law = double_stance_law({}, squeeze=squeeze)
        res[squeeze] = r = A.analyze_regular(gaits_from_model(cons_f), p, HzdParams(ds_squeeze=squeeze),
                                             constraints=cons_f, cross_check=False, ds_law=law)
        assert r.gait_record["law"].trailing_load == (squeeze == "trailing load")
        note = "ds_squeeze 'trailing load'" if squeeze == "trailing load" else "torque-weight law"
        assert note in r.periodic.double_stance_note, r.periodic.double_stance_note
    plain = A.analyze_regular(gaits_from_model(cons), p, HzdParams(), constraints=cons, cross_check=False,
                              ds_law=double_stance_law({}))
    weights, pinned = res["torque weights"].periodic, res["trailing load"].periodic
    assert weights.stable and weights.fixed_point_xi2 == plain.periodic.fixed_point_xi2
    assert not pinned.exists and "no fixed point" in pinned.message, pinned.message


def test_analyze_trial_passes_the_squeeze_option_to_the_law(monkeypatch, step):
    """The stage's ds_squeeze reaches the map's law (analyze_trial -> double_stance_law(squeeze=))."""
    p, cons = step
    seen = []

    def fake(phases, p_, options, **kw):
        seen.append(kw["ds_law"].trailing_load)
        raise A.HzdError("stop")

    monkeypatch.setattr(A, "analyze_regular", fake)
    monkeypatch.setattr(A, "trial_params", lambda model: p)
    model = Group({"params": Group({}), "constraints": cons})
    for squeeze in ("trailing load", "torque weights"):
        with pytest.raises(A.HzdError, match="stop"):
            A.analyze_trial(model, HzdParams(ds_squeeze=squeeze))
    assert seen == [True, False]


def test_ds_squeeze_sets_the_trailing_load_law_and_the_file_says_so():
    """ds_squeeze 'trailing load' pins the trailing foot's load (DoubleStanceLaw.trailing_load); /hzd/gait stores the
    law's flag and the profile it pins."""
    assert double_stance_law({}, squeeze="trailing load").trailing_load
    assert not double_stance_law({}).trailing_load
    with pytest.raises(Exception, match="ds_squeeze"):
        double_stance_law({}, squeeze="weights")
    prof = np.column_stack([np.linspace(0, 1, 4), [500.0, 400, 200, 0]])
    ds = DoubleStance(np.zeros((7, 4)), 0.12, name="S2_00", trailing_load=prof)
    g = Gait(np.zeros((6, 5)), theta_plus=-0.2, theta_minus=0.2, name="S1_01")
    grp = gait_group({"model": "double stance", "analysed": g, "refit": g, "double_stance": ds,
                      "law": DoubleStanceLaw(trailing_load=True)})
    assert grp.attrs["law_trailing_load"] is True
    np.testing.assert_array_equal(grp["double_stance"]["trailing_load"].data, prof)
    assert HzdParams().ds_squeeze == "torque weights"  # the default (docs/hzd.md)
    with pytest.raises(Exception, match="ds_squeeze"):
        HzdParams(ds_squeeze="trailing")
