"""Periodic slip gaits (issue 13, paper Sec. 5 "skating"): why a gait that slides through the whole step
has no fixed point for mu > 0, and the fixed point of a slip-stick gait (every touchdown slides, the slip
stops, the step goes on in S1) against Newton on the independent full-order hybrid map.
"""

from __future__ import annotations

import numpy as np
import pytest

import slippipe.model as m
from slippipe.hzd import demo_gaits
from slippipe.hzd.impacts import impact_on_surface
from slippipe.hzd.skating import skating_fixed_point, skating_step
from slippipe.hzd.slip import SlipZeroDynamics

from .test_hzd_fullorder import RefConstraint, impact_full, simulate_phase

P = m.from_height_mass(1.75, 70.0)
MU = 0.05  # kinetic friction of the slippery floor
MU_STATIC = 0.4  # static friction after the slip stops


@pytest.fixture(scope="module")
def gait():
    return demo_gaits(P).normal


def _post_impact(gait, thd_minus, mu):
    q = np.zeros(9)
    qd = np.zeros(9)
    q[:7] = gait.q(gait.theta_minus)
    qd[:7] = gait.dq(gait.theta_minus) * thd_minus
    imp = impact_on_surface(q, qd, gait, P, mu=mu, leading="slide")
    assert imp.valid, imp.message
    qp = imp.q_plus.copy()
    qp[7] = 0.0
    return qp, imp.qdot_plus


def _momenta(q, qd, mu, s=1.0):
    """(xi2s, x2s) from the model's mass matrix (Eq. 23): independent of slippipe.hzd."""
    D = m.mass_matrix(q, P)
    return np.array([D[0, :8] @ qd[:8], (D[7, :8] + mu * s * D[8, :8]) @ qd[:8]])


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_sliding_impact_keeps_x2s_whatever_the_joint_impulses(mu):
    """x2s = M (xdot_com + mu s ydot_com) and xi2s are unchanged by a sliding touchdown (dF_x = -mu s dF_n)."""
    rng = np.random.default_rng(7)
    g = demo_gaits(P).normal
    for _ in range(3):
        q = np.zeros(9)
        qd = np.zeros(9)
        q[:7] = g.q(g.theta_minus)
        qd[:7] = g.dq(g.theta_minus) * rng.uniform(0.5, 1.2)
        tau = rng.normal(0.0, 0.3, 6)
        r = m.impact_map(q, qd, P, mu=mu, tau_imp=tau, leading="slide", trailing="free", relabel=True)
        s = float(r.slip_sign[1])
        assert s == 1.0
        D0 = m.mass_matrix(q, P)
        D1 = m.mass_matrix(r.q_plus, P)
        x2s_before = (D0[7] + mu * s * D0[8]) @ qd
        x2s_after = (D1[7] + mu * s * D1[8]) @ r.qdot_plus
        assert abs(x2s_after - x2s_before) < 1e-10 * abs(x2s_before)
        # the COM momentum itself changes (a normal impulse of N*s; valid or not, the identity holds)
        assert abs(D1[8] @ r.qdot_plus - D0[8] @ qd) > 1.0


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_sustained_slide_has_no_fixed_point(gait, mu):
    """Sliding through the whole step with mu > 0 is refused with the impulse-balance reason."""
    res = skating_fixed_point(gait, P, mu=mu, guess=np.array([-100.0, 80.0]))
    assert not res.success and "no periodic orbit" in res.message and np.all(np.isnan(res.fixed_point))
    # the step map of such a gait (no stick allowed) fails at the stop of the slip: the slip cannot last
    # (with mu = 0.2 the demonstration heel strike does not slide at all: the friction impulse stops the foot)
    if mu >= 0.2:
        q = np.zeros(9)
        qd = np.zeros(9)
        q[:7] = gait.q(gait.theta_minus)
        qd[:7] = gait.dq(gait.theta_minus) * 0.72
        assert not impact_on_surface(q, qd, gait, P, mu=mu, leading="slide").valid
        return
    szd = SlipZeroDynamics(gait, P, mu=mu)
    qp, qdp = _post_impact(gait, 0.72, mu)
    nxt, phase, msg = skating_step(szd, szd.state_from_full(qp, qdp)[[1, 3]], P)
    assert nxt is None and phase.event == "stick"


@pytest.fixture(scope="module")
def orbit(gait):
    szd = SlipZeroDynamics(gait, P, mu=MU)
    qp, qdp = _post_impact(gait, 0.72, MU)
    res = skating_fixed_point(gait, P, mu=MU, mu_static=MU_STATIC, guess=szd.state_from_full(qp, qdp)[[1, 3]],
                              szd=szd)
    return szd, res


def test_slip_stick_gait_has_a_stable_fixed_point(gait, orbit):
    """Every touchdown slides and sticks: a fixed point, multipliers (lambda, 0), perturbations contract."""
    szd, res = orbit
    assert res.success, res.message
    lam = np.sort(np.abs(res.multipliers))
    assert lam[0] < 1e-6  # after the stick the state is xi2 alone: the map has rank 1
    assert 0.0 < lam[1] < 1.0 and res.stable
    assert res.slip_distance > 0 and res.step_time > 0
    # a perturbed start converges at the rate of the multiplier
    x = res.fixed_point * 1.01
    errs = []
    for _ in range(6):
        x, _, msg = skating_step(szd, x, P, mu_static=MU_STATIC)
        assert x is not None, msg
        errs.append(abs(x[0] - res.fixed_point[0]))
    ratios = np.array(errs[2:]) / np.array(errs[1:-1])
    assert np.allclose(ratios, lam[1], atol=2e-3), ratios
    # and a start with too little momentum falls back (diverges from the orbit)
    nxt, _, msg = skating_step(szd, 0.3 * res.fixed_point, P, mu_static=MU_STATIC)
    assert nxt is None and "fall" in msg


def _full_order_step(gait, thd_minus):
    """Independent full-order step: sliding touchdown (six torques solved here), S3 to the stick, S1 to theta-."""
    con = RefConstraint(gait)
    q, qd = con.surface(gait.theta_minus, thd_minus)
    r = impact_full(q, qd, con, mu=MU, leading="slide")
    q0 = r.q_plus.copy()
    q0[7:] = 0.0

    def ev_stick(t, x):
        return x[16]
    ev_stick.terminal = True
    ev_stick.direction = -1.0
    import tests.test_hzd_fullorder as ref
    mu_saved = ref.MU_SLIP
    ref.MU_SLIP = MU  # the reference loop reads the sliding friction from its module constant
    try:
        s3 = simulate_phase(con, q0, r.qdot_plus, mode="S3", slip_sign=1.0, t_max=1.0, events=(ev_stick,))
    finally:
        ref.MU_SLIP = mu_saved
    assert s3.t_events[1].size == 1
    x = s3.y[:, -1]
    qs, qds = x[:9].copy(), x[9:].copy()
    qds[7] = 0.0
    s1 = simulate_phase(con, qs, qds, mode="S1")
    assert s1.t_events[0].size == 1
    return float(-s1.y[9, -1]), (q0, r.qdot_plus)


@pytest.mark.slow
def test_fixed_point_matches_newton_on_the_full_order_map(gait, orbit):
    """Secant/Newton on the full-order return map thetadot- -> thetadot- finds the ZD fixed point and multiplier."""
    szd, res = orbit
    x = 0.72
    for _ in range(8):
        f0, _ = _full_order_step(gait, x)
        h = 1e-5
        fp, _ = _full_order_step(gait, x + h)
        slope = (fp - f0) / h
        step = (f0 - x) / (slope - 1.0)
        x -= step
        if abs(step) < 1e-10:
            break
    f_plus, _ = _full_order_step(gait, x + 1e-5)
    f_minus, _ = _full_order_step(gait, x - 1e-5)
    mult_full = (f_plus - f_minus) / 2e-5
    _, (q0, qd0) = _full_order_step(gait, x)
    full_state = _momenta(q0, qd0, MU)
    # momenta after the touchdown at the full-order fixed point vs the ZD fixed point
    assert np.allclose(full_state, res.fixed_point, rtol=1e-6), (full_state, res.fixed_point)
    assert mult_full == pytest.approx(np.max(np.abs(res.multipliers)), abs=1e-4)
