"""Contact modes S1-S4 by the bordered solve, friction checks, guards (model.md §2.3-2.4, §6 items 7, 10)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from slippipe.model import (
    MODES,
    ModelParameterError,
    com_acceleration,
    contact_jacobians,
    contact_rhs,
    contact_solve,
    contact_vectors,
    dynamics_vectors,
    evaluate_guards,
    from_height_mass,
    guard_events,
    mass_matrix,
    mode_matrices,
    mode_name,
    project_to_constraints,
    resolve_mode,
    stick_test,
)

P = from_height_mass(1.75, 70.0)
M, W = P.total_mass, P.total_mass * P.gravity


def step_pose(swing_height=0.0):
    """A walking pose with the swing foot ahead at the given clearance (m)."""
    q = np.zeros(9)
    q[[0, 1, 4, 5, 6]] = [-0.25, 0.05, 0.1, -0.1, 0.15]
    q[2] = q[0] + q[1] - 0.05  # HAT 0.05 rad forward of vertical

    def clearance(q4):
        qq = q.copy()
        qq[3] = q4
        return contact_vectors(qq, P)[1][1] - swing_height

    q[3] = brentq(clearance, 0.0, 0.6)
    return q


def ds_state(mode, seed, slip_speed=(0.0, 0.0)):
    """A state satisfying the mode's constraints, with given slip speeds of sliding feet."""
    rng = np.random.default_rng(seed)
    st, sw = resolve_mode(mode)
    lift = 0.03 if sw == "free" else 0.0  # a free swing foot is kept above the floor
    q = step_pose(lift) + np.concatenate([rng.normal(0, 0.02, 7), [0.0, 0.0]])
    qd = rng.normal(0, 1.0, 9)
    q, qd = project_to_constraints(q, qd, P, mode=mode)
    E, _ = contact_jacobians(q, qd, P)
    # add the requested slip velocity along a direction that keeps the enforced rows at 0
    rows, _ = mode_matrices(mode, slip_sign_st=1, slip_sign_sw=1)
    N = np.linalg.svd(E[rows])[2][len(rows):].T  # null space of the enforced rows
    for state, speed, row in ((st, slip_speed[0], 0), (sw, slip_speed[1], 2)):
        if state == "slide":
            d = N @ np.linalg.lstsq(E[row][None, :] @ N, [1.0], rcond=None)[0]
            qd = qd + (speed - E[row] @ qd) * d
    return q, qd


def dE_dt(q, qd, qdd, h=1e-6):
    """Time derivative of T + V with Ddot by central difference (independent of C)."""
    D = mass_matrix(q, P)
    Ddot = (mass_matrix(q + h * qd, P) - mass_matrix(q - h * qd, P)) / (2 * h)
    _, _, G = dynamics_vectors(q, qd, P)
    return qd @ D @ qdd + 0.5 * qd @ Ddot @ qd + G @ qd


def test_mode_matrices_follow_model_md_table():
    mu, s_st, s_sw = 0.3, -1.0, 1.0
    expect = {
        "S1": ([0, 1], [[1, 0], [0, 1], [0, 0], [0, 0]]),
        "S3": ([1], [[-mu * s_st], [1], [0], [0]]),
        "S2": ([0, 1, 2, 3], np.eye(4)),
        "S4i": ([0, 1, 3], [[1, 0, 0], [0, 1, 0], [0, 0, -mu * s_sw], [0, 0, 1]]),
        "S4ii": ([1, 3], [[-mu * s_st, 0], [1, 0], [0, -mu * s_sw], [0, 1]]),
    }
    for name, (rows, Cf) in expect.items():
        r, C = mode_matrices(name, mu=mu, slip_sign_st=s_st, slip_sign_sw=s_sw)
        assert r.tolist() == rows and np.array_equal(C, np.array(Cf, dtype=float)), name
        assert mode_name(MODES[name]) == name
    assert mode_name(("slide", "stick")) == ("slide", "stick")
    with pytest.raises(ModelParameterError, match="Allowed"):
        resolve_mode("S5")
    with pytest.raises(ModelParameterError, match="stance foot"):
        resolve_mode(("free", "stick"))


@pytest.mark.parametrize("mode, slip", [("S2", (0, 0)), ("S4i", (0, 0.4)), ("S4ii", (-0.3, 0.5)),
                                        ("S3", (0.6, 0)), ("S1", (0, 0))])
def test_constraints_newton_and_power_balance(mode, slip):
    # model.md §6 items 7 and 10 [prototype: 2e-13 N, power 1e-12].
    # - enforced constraint accelerations vanish (1e-9 m/s^2, rounding x cond);
    # - sum of contact forces = M (a_com + g e_y) (1e-9 of body weight);
    # - dE/dt = u . qdot_joints + sum F_x v_slide with Ddot by difference
    #   (h = 1e-6: ~1e-8 relative to the largest power term);
    # - a sliding foot obeys F_x = -mu s F_n exactly.
    rng = np.random.default_rng(3)
    mu = 0.05
    for seed in range(4):
        q, qd = ds_state(mode, seed, slip)
        u = rng.normal(0, 20, 6)
        res = contact_solve(q, qd, u, P, mode=mode, mu=mu, mu_s=1.0)
        rows, _ = mode_matrices(mode, slip_sign_st=1, slip_sign_sw=1)
        assert np.max(np.abs(res.contact_acceleration[rows])) < 1e-9
        assert np.max(np.abs(res.contact_velocity[rows])) < 1e-12  # state was projected
        F = res.forces
        a = com_acceleration(q, qd, res.qddot, P)
        assert np.allclose([F[0] + F[2], F[1] + F[3]], M * (a + [0, P.gravity]), atol=1e-9 * W)
        v = res.contact_velocity
        power_in = u @ qd[1:7] + F @ v
        terms = max(abs(u @ qd[1:7]), abs(F @ v), 1.0)
        assert dE_dt(q, qd, res.qddot) == pytest.approx(power_in, abs=1e-7 * terms)
        st, sw = res.mode
        for i, state in enumerate((st, sw)):
            if state == "slide":
                s = np.sign(v[2 * i])
                assert res.slip_sign[i] == s
                assert F[2 * i] == pytest.approx(-mu * s * F[2 * i + 1], rel=1e-15, abs=1e-12)
            if state == "free":
                assert F[2 * i] == 0.0 and F[2 * i + 1] == 0.0


def test_single_stance_slip_x2s_rate():
    # model.md §2.2 S3 identity (§6 item 6, [exact: -34.335]):
    # d/dt[M (xdot_com + mu s ydot_com)] = -mu s M g for any state and torque.
    rng = np.random.default_rng(4)
    for s in (1.0, -1.0):
        q, qd = ds_state("S3", 5, (0.4 * s, 0))
        res = contact_solve(q, qd, rng.normal(0, 20, 6), P, mode="S3", mu=0.05)
        a = com_acceleration(q, qd, res.qddot, P)
        assert M * (a[0] + 0.05 * s * a[1]) == pytest.approx(-0.05 * s * M * P.gravity, rel=1e-10)
        assert res.qddot[8] == pytest.approx(0.0, abs=1e-10)  # y_s stays on the floor


def test_contact_rhs_matches_contact_solve():
    """Consistency check, not a physics check: ``contact_rhs`` and ``contact_solve`` wrap the same
    ``kkt_solve``, so this confirms the state-vector wrapper (layout, qdot passthrough), nothing more.
    The physics of the solve is checked by the Newton, power-balance and finite-difference tests."""
    q, qd = ds_state("S4ii", 6, (0.2, -0.3))
    u = np.linspace(-10, 10, 6)
    x = np.concatenate([q, qd])
    res = contact_solve(q, qd, u, P, mode="S4ii", mu=0.04)
    fast = contact_rhs(x, u, P, mode="S4ii", mu=0.04)
    assert np.array_equal(fast[:9], qd)
    assert np.allclose(fast[9:], res.qddot, rtol=1e-12, atol=1e-12)


def test_friction_cone_violation_and_stick_test():
    # S1 with a tiny static friction coefficient: the required |F_x|/F_n exceeds it,
    # the check fails and stick_test says slide with s = -sign(F_x).
    q, qd = ds_state("S1", 7)
    u = np.zeros(6)
    ok = contact_solve(q, qd, u, P, mode="S1", mu=1.0)
    ratio = abs(ok.forces[0]) / ok.forces[1]
    assert ok.valid and ok.friction_margin[0] > 0
    bad = contact_solve(q, qd, u, P, mode="S1", mu=0.5 * ratio)
    assert not bad.valid and "would slip" in bad.message
    state, s = stick_test(q, qd, u, P, mode="S1", mu=0.5 * ratio)
    assert state == "slide" and s == -np.sign(ok.forces[0])
    assert stick_test(q, qd, u, P, mode="S1", mu=2.0 * ratio) == ("stick", 0.0)
    g = evaluate_guards(q, qd, u, P, mode="S1", mu=0.5 * ratio)
    assert g.stick_margin_st == pytest.approx(0.5 * ratio * ok.forces[1] - abs(ok.forces[0]), rel=1e-12)
    assert np.isnan(g.normal_force_sw) and np.isnan(g.stick_margin_sw)


def test_negative_normal_force_is_flagged():
    # Scan states with fast rotations: the check must be True exactly when F_n >= 0.
    rng = np.random.default_rng(8)
    flagged = 0
    for _ in range(60):
        q = np.concatenate([rng.uniform(-1, 1, 7), [0.0, 0.0]])
        qd = np.concatenate([rng.normal(0, 6, 7), [0.0, 0.0]])
        res = contact_solve(q, qd, np.zeros(6), P, mode="S1", mu=10.0)
        assert ("lift off" in res.message) == (res.forces[1] < -1e-9 * W)
        flagged += res.forces[1] < 0
    assert flagged > 0  # the scan did exercise the failing branch


def test_slip_sign_checks_and_painleve():
    q, qd = ds_state("S3", 9, (0.5, 0))
    good = contact_solve(q, qd, np.zeros(6), P, mode="S3", mu=0.05)
    assert good.slip_sign[0] == 1.0
    wrong = contact_solve(q, qd, np.zeros(6), P, mode="S3", mu=0.05, slip_sign_st=-1)
    assert not wrong.valid and "against" in wrong.message
    # Passive chain with large friction: the sliding-contact matrix is not a
    # P-matrix (Painleve); found for mu = 0.3 on this state in the design study.
    x = np.array([0.1, 0.1, 0.2, -0.1, 0.3, 0.05, -0.1, -1.0, 0.5, 0.3, -0.4, 1.0, 0.2, 0.5])
    q2 = np.concatenate([x[:7], [0.0, 0.0]])
    qd2 = np.concatenate([x[7:], [0.3, 0.0]])
    assert contact_solve(q2, qd2, np.zeros(6), P, mode="S3", mu=0.05).valid
    res = contact_solve(q2, qd2, np.zeros(6), P, mode="S3", mu=0.3)
    assert not res.valid and "Painleve" in res.message
    qd_rest = qd.copy()
    qd_rest[7] = 0.0
    with pytest.raises(ModelParameterError, match="slip_sign_st"):
        contact_solve(q, qd_rest, np.zeros(6), P, mode="S3", mu=0.05)
    with pytest.raises(ModelParameterError, match=">= 0"):
        contact_solve(q, qd, np.zeros(6), P, mode="S3", mu=-0.1)


def test_swing_below_floor_is_flagged():
    q = step_pose(swing_height=-0.01)
    res = contact_solve(q, np.zeros(9), np.zeros(6), P, mode="S1", mu=1.0)
    assert not res.valid and "below the floor" in res.message
    assert res.swing_height == pytest.approx(-0.01, abs=1e-12)


def test_project_to_constraints():
    rng = np.random.default_rng(10)
    q = step_pose() + np.concatenate([rng.normal(0, 0.01, 7), [0.003, 0.002]])
    qd = rng.normal(0, 1, 9)
    q2, qd2 = project_to_constraints(q, qd, P, mode="S2")
    g_st, g_sw = contact_vectors(q2, P)
    assert abs(g_st[1]) < 1e-12 and abs(g_sw[1]) < 1e-12
    E, _ = contact_jacobians(q2, qd2, P)
    assert np.max(np.abs(E @ qd2)) < 1e-12
    assert np.max(np.abs(q2 - q)) < 0.05  # a small correction


def test_guard_events_swing_touchdown_and_slip_stop():
    # S1: the swing foot 1 cm above the floor, body rotating forward: the
    # touchdown event fires with the foot on the floor (event tolerance ~1e-10 m).
    q = step_pose(swing_height=0.01)
    qd = np.zeros(9)
    qd[0] = -1.5
    x0 = np.concatenate([q[:7], qd[:7]])
    events = guard_events(P, mode="S1", mu=1.0)
    names = [e.name for e in events]
    assert names == ["stance_slip", "stance_lift", "swing_touchdown"]
    zero = np.zeros(6)
    from slippipe.model import single_stance_rhs

    sol = solve_ivp(lambda t, x: single_stance_rhs(x, zero, P), (0, 0.5), x0, events=events, rtol=1e-10, atol=1e-10)
    assert sol.status == 1 and sol.t_events[2].size == 1
    xe = sol.y_events[2][0]
    assert abs(contact_vectors(np.concatenate([xe[:7], [0, 0]]), P)[1][1]) < 1e-8
    # S3: forward slip decelerated by friction stops (stance_stop event, xdot_s -> 0)
    qs, qds = ds_state("S3", 11, (0.3, 0))
    ev = guard_events(P, mode="S3", mu=0.05, slip_sign_st=1.0)
    assert [e.name for e in ev] == ["stance_stop", "stance_lift", "swing_touchdown"]
    sol = solve_ivp(lambda t, x: contact_rhs(x, zero, P, mode="S3", mu=0.05, slip_sign_st=1.0), (0, 1.0),
                    np.concatenate([qs, qds]), events=ev, rtol=1e-10, atol=1e-10)
    assert sol.status == 1 and sol.t_events[0].size == 1  # stance_stop fired (at t = 0.288 s)
    assert sol.t_events[1].size == 0 and sol.t_events[2].size == 0
    assert abs(sol.y_events[0][0][16]) < 1e-8
    with pytest.raises(ModelParameterError, match="slip_sign_st"):
        guard_events(P, mode="S3", mu=0.05)


def _contact_points(q):
    g_st, g_sw = contact_vectors(q, P)
    return np.concatenate([g_st, g_sw])


@pytest.mark.parametrize("mode, slip", [("S1", (0, 0)), ("S2", (0, 0)), ("S3", (0.6, 0)), ("S4i", (0, 0.4)),
                                        ("S4ii", (-0.3, 0.5))])
def test_contact_accelerations_equal_finite_differences_of_contact_points(mode, slip):
    """E qddot + Edot qdot against the second time derivative of the contact-point positions.

    Along q(t) = q + qdot t + qddot t^2 / 2 the contact points' acceleration at t = 0 is exactly
    E qddot + Edot qdot, for every row (enforced or not). It is computed here from positions only
    (``contact_vectors``), by a fourth-order central difference (h = 5e-4 s: truncation ~h^4 g^(6), below
    1e-7 of the largest contact acceleration even at these fast rotations; rounding ~1e-16 / h^2 = 4e-10
    m/s^2), so it shares nothing with the Edot qdot terms of the solve. A sign error in any Edot qdot term (e.g. the swing-x one) shows as an error of the
    size of that term (~1-10 m/s^2).
    """
    rng = np.random.default_rng(12)
    h = 5e-4
    for seed in range(3):
        q, qd = ds_state(mode, 20 + seed, slip)
        qd = qd + rng.normal(0, 0.5, 9) * np.r_[np.ones(7), 0.0, 0.0]  # faster rotations: larger Edot qdot
        q, qd = project_to_constraints(q, qd, P, mode=mode)
        res = contact_solve(q, qd, rng.normal(0, 20, 6), P, mode=mode, mu=0.05, mu_s=1.0)
        path = lambda t: q + qd * t + 0.5 * res.qddot * t * t  # noqa: E731
        g = {k: _contact_points(path(k * h)) for k in (-2, -1, 0, 1, 2)}
        fd = (-g[2] + 16 * g[1] - 30 * g[0] + 16 * g[-1] - g[-2]) / (12 * h * h)
        scale = max(1.0, float(np.max(np.abs(fd))))  # truncation scales with the largest derivative
        np.testing.assert_allclose(res.contact_acceleration, fd, rtol=0, atol=1e-7 * scale)
