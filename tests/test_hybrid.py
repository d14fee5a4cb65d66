"""Closed-loop hybrid simulation (model.md §2.4-2.5, §3; issue 12 tests)."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq

from slippipe.control.constraints import DEFAULT_C, OUTPUTS, VirtualConstraint, selection_matrix
from slippipe.control.hybrid import HybridOptions, PhaseSpec, simulate_hybrid
from slippipe.model import contact_jacobians, contact_vectors

from .test_controllers import P, SS_ALPHA, THETA, on_surface, ss_constraint


def walking_alpha():
    """The template single stance with the swing hip's end value set so that the swing foot lands at theta^-."""

    def alpha_for(x):
        a = SS_ALPHA.copy()
        a[2, -1], a[2, -2] = x, x  # swing hip and knee at rest relative to theta at touchdown
        a[3] = [0.60, 0.90, 1.00, 0.45, 0.20, 0.20]
        return a

    def height(x):
        q = np.zeros(9)
        q[:7] = ss_constraint(alpha=alpha_for(x)).manifold_point(THETA[1])
        return contact_vectors(q, P)[1][1]

    return alpha_for(brentq(height, 0.0, 0.8, xtol=1e-12))


def ss_spec(name="S1_00", side="left", thetadot=1.2, t0=0.0, T=0.4, alpha=None, mode="S1", kind="S1"):
    vc = ss_constraint(alpha=walking_alpha() if alpha is None else alpha, mode=mode)
    q0, qd0 = on_surface(vc, THETA[0], thetadot)
    return PhaseSpec(name=name, kind=kind, mode=mode, t_start=t0, t_end=t0 + T, stance_side=side, constraint=vc,
                     q0=q0, qdot0=qd0)


def test_single_stance_completes_on_the_surface():
    res = simulate_hybrid([ss_spec()], P, options=HybridOptions(dt=2e-3))
    rec = res.phases[0]
    assert rec.status == "ok" and rec.end_reason == "theta"
    assert rec.completed_fraction == 1.0
    assert np.nanmax(np.abs(res.y)) < 1e-4  # RK4, 2 ms: the closed loop stays on the constraint surface
    np.testing.assert_allclose(res.q[:, 7:9], 0.0, atol=1e-12)  # rolling without slip
    assert res.q[-1, :7] @ DEFAULT_C >= THETA[1] - 1e-12
    assert abs(res.q[-1, :7] @ DEFAULT_C - THETA[1]) < 0.01
    assert np.all(res.forces[:, 1] > 0)
    assert 0.5 < rec.duration_ratio < 2.0
    np.testing.assert_allclose(rec.duration_ratio, (rec.t_end - rec.t_start) / 0.4)


def test_guards_end_at_touchdown():
    res = simulate_hybrid([ss_spec()], P, options=HybridOptions(dt=2e-3, switch="guards"))
    rec = res.phases[0]
    assert rec.status == "ok" and rec.end_reason == "guard"
    assert abs(contact_vectors(res.q[-1], P)[1][1]) < 4e-3  # swing foot on the floor (one step of 2 ms)


def test_failures_are_reported_with_time_and_phase():
    res = simulate_hybrid([ss_spec(name="S1_07", t0=1.5)], P, options=HybridOptions(dt=2e-3, mu_s=0.01))
    rec = res.phases[0]
    assert rec.status == "failed" and "friction cone" in rec.failure
    assert rec.failure_time == pytest.approx(1.5, abs=2e-3)
    assert rec.completed_fraction < 0.05
    assert res.failures[0].startswith("S1_07 at t = 1.50")
    # falling back: too little momentum to reach theta^- -> the phase does not complete
    res = simulate_hybrid([ss_spec(thetadot=0.05)], P, options=HybridOptions(dt=2e-3))
    rec = res.phases[0]
    assert rec.status == "failed" and rec.completed_fraction < 0.9
    assert "did not complete" in rec.failure or "fall" in rec.failure or "F_n" in rec.failure


def test_step_with_impact_and_restart():
    a = ss_spec()
    b = dataclasses.replace(ss_spec(name="S1_01", side="right", t0=0.4), refit=None)
    res = simulate_hybrid([a, b], P, options=HybridOptions(dt=2e-3))
    first, second = res.phases
    assert first.status == "ok"
    assert second.transition.startswith("impact (free/stick)")
    # after the impact the new stance foot is at rest on the floor (relabelled: it is the stance foot)
    i = np.flatnonzero(res.phase_index == 1)[0]
    E, _ = contact_jacobians(res.q[i], res.qdot[i], P)
    np.testing.assert_allclose((E @ res.qdot[i])[:2], 0.0, atol=1e-9)
    # the new q1 is the old swing shank angle (relabel; the touchdown projection moves q by ~1e-3 rad at 2 ms steps)
    j = np.flatnonzero(res.phase_index == 0)[-1]
    qo = res.q[j]
    assert res.q[i, 0] == pytest.approx(qo[0] + qo[1] - qo[2] + qo[3] - qo[4], abs=2e-3)
    assert abs(first.touchdown_clearance_m) < 2e-3 if np.isfinite(first.touchdown_clearance_m) else True
    # a failed phase is followed by a restart from the measured state
    res = simulate_hybrid([dataclasses.replace(a, name="S1_00"), b], P, options=HybridOptions(dt=2e-3, mu_s=0.01))
    assert res.phases[0].status == "failed" and res.phases[1].restarted


def test_gamma_candidates_are_tried_in_order():
    good = ss_spec()
    bad_alpha = walking_alpha().copy()
    bad_alpha[0, 1:5] += 1.2  # the stance knee folds: the body falls or the foot leaves the cone
    bad = ss_spec(alpha=bad_alpha).constraint
    spec = dataclasses.replace(good, constraint=bad, alternatives=(good.constraint,))
    res = simulate_hybrid([spec], P, options=HybridOptions(dt=2e-3))
    assert res.phases[0].status == "ok" and res.phases[0].candidate == 1
    assert res.constraints[0] is good.constraint
    assert res.phases[0].tried.startswith("0:failed")


def test_a_diverging_closed_loop_fails_the_phase():
    """A sample whose joint rate passes HybridOptions.max_rate_rad_s (50 rad/s) fails the phase ("the closed loop
    diverged"): validate once accepted an S4 whose last step reached 2.8e5 rad/s as its slip stop. The template
    single stance runs at a few rad/s: it completes with the default and fails with a guard below its own rate."""
    res = simulate_hybrid([ss_spec()], P, options=HybridOptions(dt=2e-3))
    top = float(np.max(np.abs(res.qdot[:, :7])))
    assert res.phases[0].status == "ok" and 0.5 < top < HybridOptions().max_rate_rad_s / 5
    res = simulate_hybrid([ss_spec()], P, options=HybridOptions(dt=2e-3, max_rate_rad_s=0.5 * top))
    rec = res.phases[0]
    assert rec.status == "failed" and rec.failure.startswith("the closed loop diverged: a joint rate of")
    assert float(rec.failure.split("rate of ")[1].split(" rad/s")[0]) > 0.5 * top
