"""The Poincaré map through the recorded double stance (slippipe.hzd.double_stance).

The gaits are built from the truth of the committed simulated walk (raw/sub-sim01: the closed-loop model's
own trajectories at 100 Hz, no markers, no ingest), so the tests check the map, not the pipeline.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slippipe import model as _m
from slippipe.hzd.double_stance import (DoubleStance, DoubleStanceLaw, double_stance_step, poincare_map_ds,
                                        single_stance_from)
from slippipe.hzd.gait import Gait, HzdError
from slippipe.hzd.nonslip import NonslipZeroDynamics
from slippipe.hzd import analysis as A
from slippipe.hzd import construction as C
from slippipe.stages.hzd import HzdParams

from conftest import truth_steps

TRUTH = (Path(__file__).resolve().parents[1] / "raw" / "sub-sim01" / "ses-01" / "motion"
         / "sub-sim01_ses-01_task-walk_run-01_truth.json")

pytestmark = pytest.mark.skipif(not TRUTH.exists(), reason="the simulated walk is not in raw/")


def _steps():
    """``(p, [(DoubleStance, Gait, t_ds0, t_ss0, t_ss1)])``: each recorded double stance and the single stance after it."""
    p, t, _, steps = truth_steps(TRUTH)
    return p, [(ds, g, float(t[a0]), float(t[a]), float(t[b])) for ds, g, a0, a, b in steps]


def _pre_strike(g: Gait, zd: NonslipZeroDynamics, xi2_minus: float):
    """The 9-coordinate state at the end of single stance ``g`` on its surface with ``xi2-`` (rad, rad/s)."""
    q9 = np.zeros(9)
    qd9 = np.zeros(9)
    q9[:7] = g.q(g.theta_minus)
    qd9[:7] = g.dq(g.theta_minus) * (xi2_minus / zd.I_minus)
    return q9, qd9


@pytest.fixture(scope="module")
def walk():
    return _steps()


@pytest.fixture(scope="module")
def first_map(walk):
    p, steps = walk
    ds, g, *_ = steps[0]
    return p, ds, g, poincare_map_ds(g, ds, p, mu=0.8)


def test_replan_starts_where_asked_and_keeps_the_exit(walk):
    _, steps = walk
    ds = steps[0][0]
    q0 = ds.state(0.0)[0] + 0.01
    plan = ds.replan(q0)
    assert plan.order == ds.order and plan.duration_s == ds.duration_s
    np.testing.assert_allclose(plan.state(0.0)[0], q0, atol=1e-12)
    np.testing.assert_allclose(plan.exit_state[0], ds.exit_state[0], atol=1e-12)
    # beyond the first fifth the path stays within a third of the 0.01 rad shift of the recorded one (Eq. 9 least
    # squares on its 15 samples; measured 0.0022 rad); re-planned through the recorded start state it is the
    # recorded path up to the Eq. 9 smoothing (gamma 3e-5 on 15 samples: measured 0.0032 rad, 0.19 deg)
    err = max(np.max(np.abs(plan.state(v)[0] - ds.state(v)[0])) for v in np.linspace(0.2, 1.0, 17))
    assert err < 0.0033, err
    same = ds.replan(*ds.state(0.0))
    assert max(np.max(np.abs(same.state(v)[0] - ds.state(v)[0])) for v in np.linspace(0, 1, 21)) < 0.005


def test_fixed_point_maps_to_itself(first_map):
    """``P(xi2*) = xi2*`` with the step recomputed by the public functions, and the multiplier by a ten times
    wider central difference. The map is only piecewise smooth (the double stance's least-squares law changes
    its active contact constraints), so the two differences agree to 0.05, not to the step's O(h^2)
    (measured: -0.172 with h = 1e-3 |xi2*|, -0.135 with 1e-2)."""
    p, ds, g, r = first_map
    assert r.model == "double stance" and r.exists and r.double_stance == ds.name
    zd = NonslipZeroDynamics(g, p)
    law = DoubleStanceLaw()

    def P(x):
        st = double_stance_step(*_pre_strike(g, zd, x), ds, p, law=law)
        assert st.valid, st.message
        done, _, _, nxt = single_stance_from(zd, st)
        assert done
        return nxt

    x = r.fixed_point_xi2
    assert abs(P(x) - x) <= 1e-6 * abs(x)
    h = 1e-2 * abs(x)
    assert abs((P(x + h) - P(x - h)) / (2 * h) - r.multiplier) < 0.05
    assert r.stable == (abs(r.multiplier) < 1.0)
    # the invariant region contains the fixed point; the step time is single plus double stance
    assert r.invariant_region_zeta_min < r.fixed_point_zeta < r.invariant_region_zeta_max
    assert r.step_time > ds.duration_s


def test_single_stance_after_toe_off_matches_the_ode(first_map):
    """The closed form (tabulated F, V) against ``solve_ivp`` of the 2-D zero dynamics from the model's terms."""
    p, ds, g, r = first_map
    zd = NonslipZeroDynamics(g, p)
    st = double_stance_step(*_pre_strike(g, zd, r.fixed_point_xi2), ds, p)
    done, th_e, th_end, xi2_closed = single_stance_from(zd, st)
    assert done and th_end == pytest.approx(g.theta_minus)

    def end(t, x):
        return x[0] - g.theta_minus
    end.terminal = True
    sol = solve_ivp(zd.rhs_direct, (0.0, 3.0), [th_e, st.xi2_exit], events=end, rtol=1e-10, atol=1e-10)
    assert sol.status == 1
    assert sol.y_events[0][0][1] == pytest.approx(xi2_closed, rel=2e-4)


def test_strike_keeps_the_trailing_foot_down(first_map):
    p, ds, g, r = first_map
    zd = NonslipZeroDynamics(g, p)
    st = double_stance_step(*_pre_strike(g, zd, r.fixed_point_xi2), ds, p)
    assert st.impulses[1] >= -1e-9 and st.impulses[3] > 0  # trailing, leading normal impulses (N*s)
    # the trailing foot unloads to toe-off (validate's cap) and the leading foot carries the body
    assert st.fn_min[0] >= -1e-6 and st.fn_min[1] >= -1e-6
    assert np.all(np.isfinite(st.q_exit)) and st.exit_error < 0.05


def test_law_options_are_checked():
    with pytest.raises(HzdError, match="torque_weights"):
        DoubleStanceLaw(torque_weights=[1.0, 2.0])
    with pytest.raises(HzdError, match="damping"):
        DoubleStanceLaw(damping=0.0)
    with pytest.raises(HzdError, match="alpha"):
        DoubleStance(np.zeros((6, 5)), 0.1)


@pytest.mark.slow  # about 20 s: the map on every step of the simulated walk
def test_every_step_of_the_exact_walk(walk):
    """On the model's own walk (truth trajectories) the map through the double stance is computed on every step
    and finds the truth's stable gait on most; the paper's impact map is singular on all of them (measured
    2026-12-15: stable on 3 of 5 steps, multipliers -0.29 to 1.23; impact map: I(theta) changes sign on 5 of 5)."""
    from slippipe.hzd.poincare import poincare_map

    p, steps = walk
    assert len(steps) >= 5
    stable = 0
    singular = 0
    for ds, g, t_ds, t_ss, t_next in steps:
        r = poincare_map_ds(g, ds, p, mu=0.8)
        stable += bool(r.stable)
        if r.stable:  # a stable fixed point is a step of about the recorded length
            assert 0.8 < r.step_time / (t_next - t_ds) < 1.2, (g.name, r.step_time, t_next - t_ds)
        try:
            gi, _, _ = C.make_invariant(g, p, previous=None, leading="stick", mu=0.8, problems=[], trailing="auto")
            poincare_map(gi, p, mu=0.8, trailing="auto")
        except HzdError as e:
            singular += "changes sign" in str(e)
    assert stable >= 3, stable
    assert singular == len(steps)


def test_stage_falls_back_to_the_impact_map_without_a_recorded_double_stance():
    """No /model/constraints to find a double stance in: the stage says so and uses the paper's map
    (the demonstration gait's fixed point, docs/hzd.md: xi2* = -104.49 kg*m^2/s, multiplier 0.8585)."""
    from slippipe.hzd import demo_gaits
    from slippipe.model import from_height_mass

    p = from_height_mass(1.75, 70.0)
    g = demo_gaits(p).normal
    problems: list = []
    res = A.analyze([("S1_01", "S1", g)], p, HzdParams(invariant="check"), problems=problems, constraints=None)
    assert res.periodic.model == "impact"
    assert res.periodic.fixed_point_xi2 == pytest.approx(-104.49, abs=0.01)
    assert res.periodic.multiplier == pytest.approx(0.8585, abs=1e-4)
    assert any("no recorded double stance" in t for t in res.problems)


def _truth_forces(ds: DoubleStance, t0: float):
    """The truth's per-foot forces over a double stance as a ``DoubleStance.forces`` table (stance = leading foot:
    the stance side of the single stance after it)."""
    d = json.loads(TRUTH.read_text())
    f = d["frames"]
    t = np.array(f["time_s"])
    side = np.array(f["stance_side"])
    k = int(np.searchsorted(t, t0 + ds.duration_s - 1e-9))
    lead = str(side[min(k, t.size - 1)])
    trail = "left" if lead == "right" else "right"
    s = np.linspace(0.0, 1.0, 21)
    tq = t0 + s * ds.duration_s
    cols = [s]
    for foot in (lead, trail):
        F = np.array(f[f"force_{foot}_N"], dtype=float)
        cols += [np.interp(tq, t, F[:, 0]), np.interp(tq, t, F[:, 1])]
    return np.column_stack(cols)


def test_pinned_law_follows_the_table_and_only_with_use_forces(walk):
    """The map's double stance runs validate's pinned law when ``DoubleStance.forces`` is given: a table whose
    squeeze between the feet is changed by 100 N changes the toe-off state; with ``use_forces=False`` the table is
    ignored (the same exit as without one, bit for bit)."""
    from slippipe.hzd.double_stance import measured_forces_of

    p, steps = walk
    ds, g, t_ds0, *_ = steps[0]
    tab = _truth_forces(ds, t_ds0)
    assert np.all(np.isfinite(tab)) and tab[:, 2].max() > 0.5 * p.total_mass * p.gravity
    squeezed = tab.copy()
    squeezed[:, 1] += 100.0
    squeezed[:, 3] -= 100.0
    zd = NonslipZeroDynamics(g, p)
    pre = _pre_strike(g, zd, -1.0 * abs(float(_m.mass_matrix(np.r_[ds.exit_state[0], 0, 0], p)[0, :7]
                                              @ ds.exit_state[1])))
    ds_a = DoubleStance(ds.alpha, ds.duration_s, name=ds.name, forces=tab)
    ds_b = DoubleStance(ds.alpha, ds.duration_s, name=ds.name, forces=squeezed)
    a = double_stance_step(*pre, ds_a, p)
    b = double_stance_step(*pre, ds_b, p)
    off = double_stance_step(*pre, ds_b, p, law=DoubleStanceLaw(use_forces=False))
    plain = double_stance_step(*pre, ds, p)
    assert a.valid and b.valid and off.valid, (a.message, b.message, off.message)
    assert abs(a.xi2_exit - b.xi2_exit) > 1e-3 * abs(a.xi2_exit) or np.max(np.abs(a.q_exit - b.q_exit)) > 1e-4
    np.testing.assert_array_equal(off.q_exit, plain.q_exit)
    np.testing.assert_array_equal(ds_a.replan(*ds.state(0.0)).forces, ds_a.forces)
    with pytest.raises(HzdError, match="forces"):
        DoubleStance(ds.alpha, ds.duration_s, forces=tab[::-1])
    assert measured_forces_of(object()) is None


def _constraints(measured: dict):
    """A ``/model/constraints`` group S2_00 S1_01 S4_02 S3_03 S1_04 S2_05 S1_06 S2_07: S2 ``k`` exits at q = k/100 rad
    (every coordinate), with a ``grf_measured`` table where ``measured[name]`` is True."""
    from slippipe.trial import Channel, Group

    tab = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.full(5, 600.0), np.zeros(5), np.full(5, 100.0)])
    items = {}
    for name in ("S2_00", "S1_01", "S4_02", "S3_03", "S1_04", "S2_05", "S1_06", "S2_07"):
        kind, k = name.split("_")
        if kind in ("S2", "S4"):
            sub = {"alpha_all": Channel(np.full((7, 5), int(k) / 100.0), unit="rad")}
            if measured.get(name):
                sub["grf_measured"] = Channel(tab, unit="N")
            items[name] = Group(sub, attrs={"kind": kind, "parametrization": "time", "theta_range": [0.0, 0.1]})
        else:
            items[name] = Group({}, attrs={"kind": kind, "parametrization": "theta"})
    return Group(items)


def test_map_goes_through_a_measured_double_stance_when_there_is_one():
    """Issue 25: the normal gait's map through a double stance with both feet measured (pinned), said in the note;
    the one nearest before the slip first, else the measured one whose exit is nearest to the gait's start; the
    unmeasured double stance before the gait only without one, and then the note says the law was assumed."""
    from slippipe.hzd.trial_model import NOT_PINNED, double_stance_for_map

    ds, note = double_stance_for_map(_constraints({}), "S1_01", np.zeros(7))
    assert ds.name == "S2_00" and ds.forces is None and note == f"S2_00: {NOT_PINNED}"
    ds, note = double_stance_for_map(_constraints({"S2_00": True, "S2_05": True}), "S1_01", np.full(7, 0.05))
    assert ds.name == "S2_00" and ds.forces is not None and "nearest before the slip" in note
    # none measured before the slip: the measured one whose recorded exit is nearest to the gait's start
    for q0, want in ((0.05, "S2_05"), (0.07, "S2_07"), (0.062, "S2_07")):
        ds, note = double_stance_for_map(_constraints({"S2_05": True, "S2_07": True}), "S1_01", np.full(7, q0))
        assert ds.name == want and ds.forces is not None, (q0, ds.name)
        assert note.startswith(f"{want}: pinned by both feet's measured forces") and "none before the slip" in note
    law = A.double_stance_law({"option_ds_forces": "off", "option_ds_force_weight": 250.0})
    assert not law.use_forces and law.force_weight == 250.0
    assert A.double_stance_law({}).use_forces and A.double_stance_law({}).force_weight == 100.0
