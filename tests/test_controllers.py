"""Output controllers in every contact mode (model.md §3; issue 12 tests)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slippipe.control.constraints import DEFAULT_C, OUTPUTS, VirtualConstraint, selection_matrix
from slippipe.control.controllers import (Gains, PhaseController, affine_dynamics, torque_constraint_condition,
                                          torque_direction)
from slippipe.model import contact_solve, from_height_mass, project_to_constraints

P = from_height_mass(1.75, 70.0)

#: A hand-made single stance (rad): q2..q7 from heel-off of the other foot to the next strike.
SS_ALPHA = np.array([
    [0.15, 0.12, 0.08, 0.05, 0.04, 0.05],      # q2 stance knee
    [0.30, 0.20, 0.05, -0.10, -0.20, -0.25],   # q3 stance hip
    [-0.30, -0.15, 0.05, 0.20, 0.30, 0.35],    # q4 swing hip
    [0.60, 0.90, 1.00, 0.70, 0.30, 0.10],      # q5 swing knee
    [-0.20, -0.10, 0.00, 0.05, 0.05, 0.05],    # q6 swing ankle
    [0.00, 0.03, 0.06, 0.10, 0.13, 0.15],      # q7 stance ankle
])
THETA = (-0.20, 0.25)


def ss_constraint(alpha=SS_ALPHA, theta=THETA, mode="S1"):
    return VirtualConstraint(H0=selection_matrix(OUTPUTS["S1"]), c=DEFAULT_C, alpha=alpha, theta_plus=theta[0],
                             theta_minus=theta[1], phase="S1_t", mode=mode)


def on_surface(vc, theta, thetadot):
    q = np.zeros(9)
    qd = np.zeros(9)
    q[:7] = vc.manifold_point(theta)
    qd[:7] = vc.manifold_velocity(theta, thetadot)
    return q, qd


def _closed_loop(ctrl, q0, qd0, T, constrain=None):
    def f(t, x):
        r = ctrl.evaluate(t, x[:9], x[9:], condition=False)
        return np.r_[x[9:], r.qddot]

    sol = solve_ivp(f, (0, T), np.r_[q0, qd0], method="DOP853", rtol=1e-11, atol=1e-11, dense_output=False,
                    t_eval=np.linspace(0, T, 20))
    assert sol.success
    ys = np.array([ctrl.constraint.output(x[:7], x[9:16])[0] for x in sol.y.T])
    return sol, ys


@pytest.mark.parametrize("mode", ["S1", "S2", "S3", "S4i", "S4ii"])
def test_affine_dynamics_matches_contact_solve(mode):
    rng = np.random.default_rng(1)
    q = np.r_[0.1, 0.2, 0.1, -0.1, 0.4, 0.05, 0.1, 0.0, 0.0]
    qd = np.r_[rng.normal(size=7), 0.0, 0.0]
    if mode != "S1" and mode != "S3":
        q, qd = project_to_constraints(q, qd, P, mode="S2")
    signs = dict(slip_sign_st=1.0, slip_sign_sw=-1.0)
    u = rng.normal(size=6) * 20
    a = affine_dynamics(q, qd, P, mode=mode, mu=0.2, **signs)
    r = contact_solve(q, qd, u, P, mode=mode, mu=0.2, **signs)
    np.testing.assert_allclose(a.a0 + a.A_u @ u, r.qddot, atol=1e-9 * np.abs(r.qddot).max())
    np.testing.assert_allclose(a.f0 + a.F_u @ u, r.forces, atol=1e-9 * P.total_mass * P.gravity)


def test_feedback_linearization_S1_stays_on_surface():
    vc = ss_constraint()
    ctrl = PhaseController(vc, P, mode="S1", gains=Gains(400, 40))
    q0, qd0 = on_surface(vc, -0.2, 1.2)
    sol, ys = _closed_loop(ctrl, q0, qd0, 0.3)
    assert np.max(np.abs(ys)) < 1e-8
    assert sol.y[0, -1] < q0[0] - 0.1  # the stance leg rotated forward (q1 decreased)
    np.testing.assert_allclose(sol.y[7:9, -1], 0.0, atol=1e-9)  # the foot rolls without slipping
    # the linearized output dynamics: yddot = -kp y - kd ydot from an off-surface start
    q1, qd1 = q0.copy(), qd0.copy()
    q1[3] += 0.02
    r = ctrl.evaluate(0.0, q1, qd1)
    h, dh, ddh = vc.h_all(vc.theta(q1[:7]))
    J = vc.H0 - np.outer(dh, vc.c)
    yddot = J @ r.qddot[:7] - ddh * (vc.c @ qd1[:7]) ** 2
    y, ydot, _ = vc.output(q1[:7], qd1[:7])
    np.testing.assert_allclose(yddot, -400 * y - 40 * ydot, atol=1e-8)
    assert np.isfinite(r.condition) and r.condition < 1e6


def test_feedback_linearization_S3_stays_on_surface():
    vc = ss_constraint(mode="S3")
    ctrl = PhaseController(vc, P, mode="S3", mu=0.1, slip_sign_st=1.0)
    q0, qd0 = on_surface(vc, -0.2, 1.2)
    qd0[7] = 0.6  # the stance foot slides forward; it stops after about 0.038 s (s = +1 holds before)
    sol, ys = _closed_loop(ctrl, q0, qd0, 0.03)
    assert np.all(sol.y[16] > 0)
    assert np.max(np.abs(ys)) < 1e-8
    assert sol.y[7, -1] > 0.01  # x_s moved: q1 and x_s are the unactuated coordinates
    np.testing.assert_allclose(sol.y[8], 0.0, atol=1e-9)
    r = ctrl.evaluate(0.0, q0, qd0)
    np.testing.assert_allclose(r.forces[0], -0.1 * r.forces[1], rtol=1e-12)  # Coulomb, s = +1


def _ds_state():
    q = np.r_[-0.22, 0.08, -0.2, 0.3, 0.2, 0.1, 0.12, 0.0, 0.0]
    qd = np.r_[-1.0, 0.3, -0.5, 0.8, -1.5, 0.5, 0.2, 0.0, 0.0]
    return project_to_constraints(q, qd, P, mode="S2")


def _time_constraint(kind, q, T=0.12):
    outs = OUTPUTS[kind]
    a0 = q[list(outs)]
    alpha = np.array([a0 + k * np.linspace(-0.01, 0.02, len(outs)) for k in range(6)]).T
    return VirtualConstraint(H0=selection_matrix(outs), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T,
                             parametrization="time", phase=f"{kind}_t", mode=kind)


def test_double_stance_torque_constraint():
    q, qd = _ds_state()
    vc = _time_constraint("S2", q)
    r_u = torque_direction(np.random.default_rng(2).normal(size=(40, 6)) * [10, 30, 20, 5, 8, 40])
    ctrl = PhaseController(vc, P, mode="S2", r_u=r_u[None, :])
    for t in (0.0, 0.05, 0.11):
        r = ctrl.evaluate(t, q, qd)
        assert abs(r_u @ r.u) < 1e-9 * max(1.0, np.abs(r.u).max())
        # the outputs follow the linear dynamics and both feet keep contact
        y, ydot, J = vc.output(q[:7], qd[:7], t)
        yddot = J @ r.qddot[:7] - vc.h_all(t)[2]
        np.testing.assert_allclose(yddot, -400 * y - 40 * ydot, atol=1e-7 * (1 + np.abs(yddot).max()))
        aff = affine_dynamics(q, qd, P, mode="S2")
        np.testing.assert_allclose(aff.E @ r.qddot, -(aff.E @ np.zeros(9)) - _edq(q, qd), atol=1e-8)
    # the condition of the torque constraint (model.md §3: r_u^T n != 0)
    aff = affine_dynamics(q, qd, P, mode="S2")
    M5 = vc.H0 @ aff.A_u[:7]
    assert torque_constraint_condition(M5, r_u) > 0


def _edq(q, qd):
    from slippipe.model import contact_jacobians

    return contact_jacobians(q, qd, P)[1]


def test_weighted_minimum_norm_law():
    q, qd = _ds_state()
    vc = _time_constraint("S2", q)
    w = np.array([1e-2, 1e-3, 1e-3, 1e-2, 1e-2, 1e-3])
    ctrl = PhaseController(vc, P, mode="S2", torque_weights=w)
    r = ctrl.evaluate(0.03, q, qd)
    aff = affine_dynamics(q, qd, P, mode="S2")
    A = vc.H0 @ aff.A_u[:7]
    # every other torque with the same output accelerations costs more: u + k n, n in null(A)
    n = np.linalg.svd(A)[2][-1]
    cost = lambda u: np.sum(w * u**2)  # noqa: E731
    for k in (-1e-3, 1e-3, 1.0):
        assert cost(r.u + k * n) > cost(r.u)
    np.testing.assert_allclose(A @ r.u, A @ r.u, atol=0)  # (shape check)
    # equivalent to the constraint r^T u = 0 with r = W n_w (first-order optimality)
    assert abs((w * r.u) @ n) < 1e-9 * np.abs(w * r.u).max() * np.abs(n).max() + 1e-12


def test_ds_slip_law_is_model_md_formula():
    """u = (S Dext^-1 Bext)^-1 (qddot_i* + S Dext^-1 [C qdot + G; Kdot qdot]) with Dext the bordered matrix."""
    from slippipe.model import contact_jacobians, dynamics_vectors, mode_matrices

    q, qd = _ds_state()
    vc = _time_constraint("S4", q)
    ctrl = PhaseController(vc, P, mode="S4i", mu=0.2, slip_sign_sw=1.0)
    t = 0.04
    r = ctrl.evaluate(t, q, qd)
    D, hq, G = dynamics_vectors(q, qd, P)
    E, edq = contact_jacobians(q, qd, P)
    rows, Cf = mode_matrices("S4i", mu=0.2, slip_sign_sw=1.0)
    k = rows.size
    Dext = np.block([[D, -E.T @ Cf], [E[rows], np.zeros((k, k))]])
    Bext = np.r_[np.eye(9)[:, 1:7], np.zeros((k, 6))]
    S = np.zeros((6, 9 + k))
    S[:, :7] = vc.H0
    y, ydot, _ = vc.output(q[:7], qd[:7], t)
    qdd_star = vc.h_all(t)[2] - 400 * y - 40 * ydot
    Dinv = np.linalg.inv(Dext)
    u = np.linalg.solve(S @ Dinv @ Bext, qdd_star + S @ Dinv @ np.r_[hq + G, edq[rows]])
    np.testing.assert_allclose(r.u, u, rtol=1e-8, atol=1e-8)


def test_torque_direction_finds_the_unused_direction():
    rng = np.random.default_rng(4)
    n = rng.normal(size=6)
    n /= np.linalg.norm(n)
    U = rng.normal(size=(50, 6)) * 30
    U -= np.outer(U @ n, n)  # the profiles never use n
    r = torque_direction(U)
    assert abs(abs(r @ n) - 1) < 1e-10


# -- the contact-consistent least-squares law (law="qp") -----------------------------------------
def _slsqp(H, g, G, h, x0):
    from scipy.optimize import minimize

    res = minimize(lambda u: 0.5 * u @ H @ u + g @ u, x0, jac=lambda u: H @ u + g, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda u: h - G @ u, "jac": lambda u: -G}],
                   options={"ftol": 1e-12, "maxiter": 500})
    return res.x if res.success else None


def test_solve_qp_equals_a_general_purpose_optimizer():
    """The small active-set QP against scipy's SLSQP on random strictly convex problems with active constraints."""
    from slippipe.control.controllers import solve_qp

    rng = np.random.default_rng(7)
    n_active = n_ref = 0
    for _ in range(25):
        A = rng.normal(size=(8, 6))
        H = A.T @ A + 0.1 * np.eye(6)
        g = rng.normal(size=6) * 5
        G = rng.normal(size=(4, 6))
        h = rng.normal(size=4)  # some constraints cut the unconstrained minimum off
        u, act = solve_qp(H, g, G, h)
        assert np.max(G @ u - h) < 1e-8
        # KKT conditions, independent of the algorithm: H u + g + G_a^T lam = 0 with lam >= 0 on active rows
        if act:
            lam = np.linalg.lstsq(G[act].T, -(H @ u + g), rcond=None)[0]
            assert lam.min() > -1e-8
            np.testing.assert_allclose(G[act] @ u, h[act], atol=1e-8)
            np.testing.assert_allclose(G[act].T @ lam, -(H @ u + g), atol=1e-7 * (1 + np.abs(g).max()))
        else:
            np.testing.assert_allclose(H @ u, -g, atol=1e-9 * (1 + np.abs(g).max()))
        ref = _slsqp(H, g, G, h, np.linalg.lstsq(G, np.minimum(h, 0) - 1.0, rcond=None)[0])
        if ref is not None and np.max(G @ ref - h) < 1e-8:
            f = lambda x: 0.5 * x @ H @ x + g @ x  # noqa: E731
            assert f(u) <= f(ref) + 1e-7 * (1 + abs(f(ref)))
            np.testing.assert_allclose(u, ref, atol=1e-4 * (1 + np.abs(ref).max()))
            n_ref += 1
        n_active += len(act)
    assert n_active >= 10  # the test exercised the constrained branch
    assert n_ref >= 15


def test_qp_law_without_active_contacts_is_the_exact_law():
    """Where the contact forces are inside the cone, law="qp" with 5 outputs tracks exactly (residual ~ 0)."""
    # a mirror-symmetric double stance (the COM between the feet), nearly at rest: both feet carry weight
    q = np.r_[0.25, 0.1, 0.35, -0.35, 0.1, 0.45, -0.25, 0.0, 0.0]
    qd = np.r_[-0.2, 0.05, -0.1, 0.1, -0.1, 0.1, 0.05, 0.0, 0.0]
    q, qd = project_to_constraints(q, qd, P, mode="S2")
    outs = list(OUTPUTS["S2"])
    alpha = np.array([q[outs] + 0.002 * k * np.linspace(-1, 1, 5) for k in range(6)]).T
    vc = VirtualConstraint(H0=selection_matrix(outs), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=0.12,
                           parametrization="time", phase="S2_t", mode="S2")
    w = np.full(6, 1e-4)
    exact = PhaseController(vc, P, mode="S2", torque_weights=w)
    qp = PhaseController(vc, P, mode="S2", torque_weights=w, law="qp", damping=1e-4, mu_s=5.0)
    for t in (0.0, 0.05):
        a, b = exact.evaluate(t, q, qd), qp.evaluate(t, q, qd)
        assert a.forces[1] > 0 and a.forces[3] > 0
        assert b.active == "" and b.tracking_residual < 1e-6
        np.testing.assert_allclose(b.qddot, a.qddot, atol=1e-5 * (1 + np.abs(a.qddot).max()))


def test_qp_law_keeps_contact_forces_physical_with_seven_outputs():
    """Seven outputs on the 5-DOF double stance: forces stay in the friction cone whatever the reference asks."""
    q, qd = _ds_state()
    H0 = np.eye(7)
    T = 0.12
    alpha = np.tile(q[:7, None], (1, 6))
    alpha[4, 3:] += 0.6  # the trailing knee asked to flex by 0.6 rad in 0.12 s: not possible with both feet down
    alpha[0, 3:] -= 0.3
    vc = VirtualConstraint(H0=H0, c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T, parametrization="time",
                           phase="S2_t", mode="S2")
    weight = P.total_mass * P.gravity
    ctrl = PhaseController(vc, P, mode="S2", torque_weights=np.full(6, 1e-4), law="qp", mu_s=0.6)
    actives = 0
    for t in np.linspace(0.0, T, 7):
        r = ctrl.evaluate(t, q, qd)
        for i in (0, 1):
            fx, fn = r.forces[2 * i], r.forces[2 * i + 1]
            assert fn >= -1e-7 * weight
            assert abs(fx) <= 0.6 * fn + 1e-7 * weight
        # the contact constraints of the model hold: no acceleration of either contact point
        aff = affine_dynamics(q, qd, P, mode="S2")
        np.testing.assert_allclose(aff.E @ r.qddot + _edq(q, qd), 0.0, atol=1e-8)
        actives += bool(r.active)
        # the residual reported is the one of the accelerations returned
        y, ydot, J = vc.output(q[:7], qd[:7], t)
        v = -400 * y - 40 * ydot
        res = J @ r.qddot[:7] - vc.h_all(t)[2] - v
        assert r.tracking_residual == pytest.approx(np.sqrt(np.mean(res**2)), rel=1e-9, abs=1e-9)
    assert actives >= 1  # the cone was active somewhere: the law did not simply track
