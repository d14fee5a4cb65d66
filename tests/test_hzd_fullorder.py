"""Zero dynamics vs an independent full-order closed loop (model.md §6 items 12-15; issue 13 tests).

The reference here shares no code with ``slippipe.hzd``: Bezier outputs from
``scipy.interpolate.BPoly``, computed-torque feedback linearization on the
virtual constraints with accelerations from ``slippipe.model.contact_solve``
(S3 as a KKT solve) and ``single_stance_rhs`` (S1), impacts from ``slippipe.model.impact_map`` with the
six impulsive torques solved here, and ``solve_ivp`` on the 18-state model.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import BPoly

import slippipe.model as m
from slippipe.hzd import RecoveryChain, demo_gaits
from slippipe.hzd.slip import SlipZeroDynamics

P = m.from_height_mass(1.75, 70.0)
T = np.asarray(m.RELABEL_MATRIX)
MU_FLOOR = 0.8
MU_SLIP = 0.1


# ----------------------------------------------------------------------------- independent reference
class RefConstraint:
    """y = q[1:7] - h(theta), theta = -q1, h a Bezier polynomial (BPoly) in s."""

    def __init__(self, gait):
        a = np.asarray(gait.alpha)
        self.tp, self.tm = float(gait.theta_plus), float(gait.theta_minus)
        dth = self.tm - self.tp
        self.h = BPoly(a.T[:, None, :], [0.0, 1.0], extrapolate=True)
        self.h1 = self.h.derivative(1)
        self.h2 = self.h.derivative(2)
        self.dth = dth

    def out(self, th):
        s = (th - self.tp) / self.dth
        return self.h(s), self.h1(s) / self.dth, self.h2(s) / self.dth**2

    def eta(self, q, qd):
        th, thd = -q[0], -qd[0]
        h, h1, _ = self.out(th)
        return q[1:7] - h, qd[1:7] - h1 * thd

    def surface(self, th, thd):
        h, h1, _ = self.out(th)
        q = np.zeros(9)
        qd = np.zeros(9)
        q[0], q[1:7] = -th, h
        qd[0], qd[1:7] = -thd, h1 * thd
        return q, qd


def closed_loop_rhs(con, mode, slip_sign=None, kp=400.0, kd=40.0):
    """Computed torque on the constraint: qdd = a0 + A u from contact_solve, y'' = -kp y - kd y'."""
    c = np.zeros(7)
    c[0] = -1.0
    H0 = np.hstack([np.zeros((6, 1)), np.eye(6)])
    mu = MU_SLIP if mode == "S3" else MU_FLOOR

    def accel(q, qd, u):
        if mode == "S1":  # the 7-DOF slice (equal to the KKT S1 solve, tests/test_model_contact.py); faster
            out = np.zeros(9)
            out[:7] = m.single_stance_rhs(np.concatenate([q[:7], qd[:7]]), u, P)[7:]
            return out
        return m.contact_solve(q, qd, u, P, mode=mode, mu=mu, slip_sign_st=slip_sign).qddot

    def rhs(t, x):
        q, qd = x[:9], x[9:]
        a0 = accel(q, qd, np.zeros(6))
        A = np.column_stack([accel(q, qd, e) - a0 for e in np.eye(6)])
        th, thd = c @ q[:7], c @ qd[:7]
        h, h1, h2 = con.out(th)
        J = H0 - np.outer(h1, c)
        y = H0 @ q[:7] - h
        yd = J @ qd[:7]
        v = -kp * y - kd * yd
        u = np.linalg.solve(J @ A[:7], v - J @ a0[:7] + h2 * thd * thd)
        qdd = a0 + A @ u
        return np.concatenate([qd, qdd])

    return rhs


def simulate_phase(con, q0, qd0, *, mode="S1", slip_sign=None, t_max=2.0, events=()):
    """Integrate one phase until theta = theta- (or another terminal event)."""
    def ev_end(t, x):
        return -x[0] - con.tm
    ev_end.terminal = True
    ev_end.direction = 1.0
    sol = solve_ivp(closed_loop_rhs(con, mode, slip_sign), (0.0, t_max), np.concatenate([q0, qd0]),
                    method="DOP853", rtol=1e-11, atol=1e-12, events=(ev_end, *events), dense_output=True)
    assert sol.status >= 0, sol.message
    return sol


def xi2_of(q, qd, n=7):
    D = m.mass_matrix(q, P)
    return float(D[0, :n] @ qd[:n])


def impact_full(q, qd, con_next, *, mu, leading):
    """Impact with the six impulsive torques that zero eta2+ of the next constraint (solved here)."""
    base = m.impact_map(q, qd, P, mu=mu, leading=leading, trailing="free")
    qp = base.q_plus

    def eta2(tau):
        r = m.impact_map(q, qd, P, mu=mu, tau_imp=tau, leading=leading, trailing="free")
        return con_next.eta(r.q_plus, r.qdot_plus)[1]

    e0 = eta2(np.zeros(6))
    Jt = np.column_stack([eta2(e) - e0 for e in np.eye(6)])
    tau = np.linalg.solve(Jt, -e0)
    r = m.impact_map(q, qd, P, mu=mu, tau_imp=tau, leading=leading, trailing="free")
    assert np.allclose(r.q_plus[:7], qp[:7])
    return r


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def gaits():
    return demo_gaits(P)


@pytest.fixture(scope="module")
def chain(gaits):
    return RecoveryChain(gaits.normal, gaits.slip, gaits.recovery, P, mu_slip=MU_SLIP, mu_floor=MU_FLOOR,
                         mu_slip_static=0.25)


# ----------------------------------------------------------------------------- item 12
def test_closed_form_matches_full_order_closed_loop(gaits, chain):
    """Item 12: one S1 step of the full-order FL loop started on Z follows zeta(theta) to 1e-6."""
    g = gaits.normal
    zd = chain.zd_normal
    con = RefConstraint(g)
    xi2p = chain.periodic.delta * chain.periodic.fixed_point_xi2
    thdp = xi2p / zd.terms(g.theta_plus)[0]
    q0, qd0 = con.surface(g.theta_plus, thdp)
    sol = simulate_phase(con, q0, qd0)
    assert sol.t_events[0].size == 1
    t = np.linspace(0, sol.t[-1], 40)
    X = sol.sol(t)
    th = -X[0]
    xi2_full = np.array([xi2_of(X[:9, i], X[9:, i]) for i in range(t.size)])
    xi2_cf = zd.xi2(th, xi2p)
    rel = np.max(np.abs(xi2_full - xi2_cf)) / np.max(np.abs(xi2_cf))
    assert rel < 1e-6, rel
    eta = max(np.max(np.abs(np.concatenate(con.eta(X[:9, i], X[9:, i])))) for i in range(t.size))
    assert eta < 1e-8, eta
    # the step time of the fixed point agrees too (closed-form quadrature vs event time)
    assert abs(sol.t[-1] - chain.periodic.step_time) < 1e-5 * sol.t[-1]


# ----------------------------------------------------------------------------- item 13
def full_order_return_map(gaits, xi2_minus):
    """Heel strike (independent torques) then one full-order step: xi2- -> xi2- (next)."""
    g = gaits.normal
    con = RefConstraint(g)
    q, qd = con.surface(g.theta_minus, 1.0)
    q, qd = con.surface(g.theta_minus, xi2_minus / xi2_of(q, qd))
    r = impact_full(q, qd, con, mu=MU_FLOOR, leading="stick")
    assert r.valid, r.message
    eta = np.concatenate(con.eta(r.q_plus, r.qdot_plus))
    q0 = r.q_plus.copy()
    q0[7:] = 0.0
    sol = simulate_phase(con, q0, r.qdot_plus)
    x = sol.y[:, -1]
    return xi2_of(x[:9], x[9:]), float(np.max(np.abs(eta)))


def test_full_order_steps_match_rho_iterates(gaits, chain):
    """Item 13: two full-order hybrid steps match the iterates of rho (<= 1e-6 relative); four under -m slow."""
    _steps_vs_rho(gaits, chain, 2)


@pytest.mark.slow
def test_four_full_order_steps_match_rho_iterates(gaits, chain):
    """Item 13 as in model.md §6: four full-order hybrid steps."""
    _steps_vs_rho(gaits, chain, 4)


def _steps_vs_rho(gaits, chain, n):
    per = chain.periodic
    xi2 = 0.8 * per.fixed_point_xi2
    xi2_rho = xi2
    for _ in range(n):
        xi2, eta = full_order_return_map(gaits, xi2)
        xi2_rho = float(per.rho_xi2(xi2_rho))
        assert abs(xi2 - xi2_rho) < 1e-6 * abs(xi2_rho)
        assert eta < 1e-10  # item 14 on the periodic impact, with independently solved torques
    # the iterates converge towards the fixed point at the predicted rate
    assert abs(xi2 - per.fixed_point_xi2) < abs(0.8 * per.fixed_point_xi2 - per.fixed_point_xi2)


@pytest.mark.slow
def test_newton_on_full_order_map_finds_closed_form_fixed_point(gaits, chain):
    """Item 13: Newton (finite differences) on the full-order map = closed-form fixed point and multiplier."""
    per = chain.periodic
    x = 0.9 * per.fixed_point_xi2
    h = 1e-4 * abs(per.fixed_point_xi2)
    for _ in range(4):
        f0 = full_order_return_map(gaits, x)[0] - x
        fp = full_order_return_map(gaits, x + h)[0] - (x + h)
        fm = full_order_return_map(gaits, x - h)[0] - (x - h)
        slope = (fp - fm) / (2 * h)
        x = x - f0 / slope
        if abs(f0) < 1e-9 * abs(x):
            break
    assert abs(x - per.fixed_point_xi2) < 1e-6 * abs(per.fixed_point_xi2)
    assert abs((slope + 1.0) - per.multiplier) < 1e-5


# ----------------------------------------------------------------------------- item 14
def test_eta_vanishes_after_each_impact_of_the_chain(gaits, chain):
    """Item 14: |eta| < 1e-10 after the slip, recovery and normal touchdowns (torques solved independently)."""
    xi2m = 0.8 * chain.periodic.fixed_point_xi2
    g_n, g_s, g_r = gaits.normal, gaits.slip, gaits.recovery
    con_n, con_s, con_r = RefConstraint(g_n), RefConstraint(g_s), RefConstraint(g_r)
    q, qd = con_n.surface(g_n.theta_minus, xi2m / chain.zd_normal.I_minus)
    r = impact_full(q, qd, con_s, mu=MU_SLIP, leading="slide")
    assert r.valid and r.mode_after == "S3"
    assert np.max(np.abs(np.concatenate(con_s.eta(r.q_plus, r.qdot_plus)))) < 1e-10
    # recovery touchdown from a slipping state (xdot_s != 0): six torques still make it invariant
    q, qd = con_s.surface(g_s.theta_minus, 1.0)
    qd[7] = 0.05
    r = impact_full(q, qd, con_r, mu=MU_FLOOR, leading="stick")
    assert np.max(np.abs(np.concatenate(con_r.eta(r.q_plus, r.qdot_plus)))) < 1e-10
    q, qd = con_r.surface(g_r.theta_minus, 1.0)
    r = impact_full(q, qd, con_n, mu=MU_FLOOR, leading="stick")
    assert np.max(np.abs(np.concatenate(con_n.eta(r.q_plus, r.qdot_plus)))) < 1e-10


# ----------------------------------------------------------------------------- item 15
def slip_full_order(gaits, chain, scale, t_max=1.0):
    """Slip impact + full-order S3 closed loop with events thetadot = 0 and xdot_s = 0."""
    g_n, g_s = gaits.normal, gaits.slip
    con_n, con_s = RefConstraint(g_n), RefConstraint(g_s)
    xi2m = scale * chain.periodic.fixed_point_xi2
    q, qd = con_n.surface(g_n.theta_minus, xi2m / chain.zd_normal.I_minus)
    r = impact_full(q, qd, con_s, mu=MU_SLIP, leading="slide")
    q0 = r.q_plus.copy()
    q0[7:] = 0.0

    def ev_fall(t, x):
        return -x[9]
    ev_fall.terminal = True
    ev_fall.direction = -1.0

    def ev_stick(t, x):
        return x[16]
    ev_stick.terminal = True
    ev_stick.direction = -1.0
    sol = simulate_phase(con_s, q0, r.qdot_plus, mode="S3", slip_sign=1.0, t_max=t_max, events=(ev_fall, ev_stick))
    return sol, (q0, r.qdot_plus)


@pytest.mark.parametrize("scale, event", [(0.55, "fall_back"), (0.8, "stick")])
def test_slip_zero_dynamics_match_full_order(gaits, chain, scale, event):
    """Item 15: theta, x_s and the momenta of the slip ZD follow the full-order S3 loop (1e-5), same event time."""
    sol, (q0, qd0) = slip_full_order(gaits, chain, scale)
    ev_index = {"fall_back": 1, "stick": 2}[event]
    assert sol.t_events[ev_index].size == 1, [e.size for e in sol.t_events]
    t_full = float(sol.t_events[ev_index][0])
    szd: SlipZeroDynamics = chain.slip_zd
    x0 = szd.state_from_full(q0, qd0)
    res = szd.integrate(x0)
    assert res.event == event
    assert abs(res.duration - t_full) < 1e-5 * t_full + 1e-9
    t = np.linspace(0.0, min(res.duration, t_full), 25)
    X = sol.sol(t)
    Z = np.array([szd.state_from_full(X[:9, i], X[9:, i]) for i in range(t.size)])
    zsol = solve_ivp(szd.rhs, (0, t[-1]), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    Zp = zsol.sol(t).T
    for k, name in enumerate(("theta", "xi2s", "x_s", "x2s")):
        scale_k = np.max(np.abs(Z[:, k])) + (1e-3 if name == "x_s" else 0.0)
        err = np.max(np.abs(Z[:, k] - Zp[:, k])) / scale_k
        assert err < 1e-5, (name, err)
    # x2s is exactly affine in time (Eq. 27, k_3s = -mu s M g)
    rate = np.polyfit(t, Z[:, 3], 1)[0]
    assert abs(rate + MU_SLIP * P.total_mass * P.gravity) < 1e-6 * P.total_mass * P.gravity


# ----------------------------------------------------------------------------- recovery verdicts
def test_recovery_verdicts_and_boundary(chain):
    """A chain built to succeed and one built to fail (too little xi2) are classified; the boundary lies between."""
    from slippipe.hzd.sweep import sweep_chain

    ok = chain.evaluate(0.8 * chain.periodic.fixed_point_xi2)
    slow = chain.evaluate(0.5 * chain.periodic.fixed_point_xi2)
    assert ok.success and ok.verdict == "success"
    assert ok.zeta_final > chain.periodic.invariant_region_zeta_min
    assert not slow.success and (slow.failure_phase, slow.failure_event) == ("slip", "fall_back")
    sw = sweep_chain(chain, kind="xi2", value_range=(0.5, 0.8), n=7)
    assert sw.boundaries.size == 1
    b = sw.boundaries[0] / chain.periodic.fixed_point_xi2
    assert 0.5 < b < 0.8
    assert list(sw.verdict[:1]) == ["failure"] and list(sw.verdict[-1:]) == ["success"]


@pytest.mark.slow
def test_lower_boundary_agrees_with_full_order(gaits, chain):
    """Full-order S3 on either side of the lower boundary: just below it falls back, just above it sticks."""
    from slippipe.hzd.sweep import sweep_chain

    sw = sweep_chain(chain, kind="xi2", value_range=(0.5, 0.8), n=4)
    b = sw.boundaries[0] / chain.periodic.fixed_point_xi2
    # full order on either side of the boundary: just below falls back, just above sticks
    below, _ = slip_full_order(gaits, chain, b * 0.98)
    above, _ = slip_full_order(gaits, chain, b * 1.02)
    assert below.t_events[1].size == 1 and below.t_events[2].size == 0
    assert above.t_events[2].size == 1 and above.t_events[1].size == 0


def test_too_much_xi2_fails_in_the_recovery_step(chain):
    """Built to fail with too much xi2: the recovery step needs more friction than the floor has."""
    fast = chain.evaluate(1.3 * chain.periodic.fixed_point_xi2)
    assert not fast.success
    assert (fast.failure_phase, fast.failure_event) == ("recovery", "friction")


@pytest.mark.slow
def test_upper_boundary_agrees_with_full_order_recovery_step(gaits, chain):
    """Either side of the upper boundary: the full-order recovery step's RCOF crosses mu_floor only above it."""
    from slippipe.hzd.sweep import sweep_chain

    sw = sweep_chain(chain, kind="xi2", value_range=(0.9, 1.3), n=5)
    assert sw.boundaries.size == 1
    b = sw.boundaries[0] / chain.periodic.fixed_point_xi2
    g_s, g_r = gaits.slip, gaits.recovery
    con_r = RefConstraint(g_r)
    peaks = []
    for scale in (0.98 * b, 1.02 * b):
        sol, _ = slip_full_order(gaits, chain, scale)
        x = sol.y[:, -1]  # stuck: finish the slip step in S1 then the recovery touchdown
        con_s = RefConstraint(g_s)
        q1 = x[:9].copy()
        s1 = simulate_phase(con_s, q1, x[9:], mode="S1")
        xe = s1.y[:, -1]
        r = impact_full(xe[:9], xe[9:], con_r, mu=MU_FLOOR, leading="stick")
        q0 = r.q_plus.copy()
        q0[7:] = 0.0
        s2 = simulate_phase(con_r, q0, r.qdot_plus)
        ratios = []
        for i in range(0, s2.t.size):
            xx = s2.y[:, i]
            rhs = closed_loop_rhs(con_r, "S1")(0.0, xx)
            qdd = rhs[9:]
            D, h, G = m.dynamics_vectors(xx[:9], xx[9:], P)
            F = D[7:9] @ qdd + h[7:9] + G[7:9]
            ratios.append(abs(F[0]) / F[1])
        peaks.append(max(ratios))
    assert peaks[0] <= MU_FLOOR < peaks[1], peaks
