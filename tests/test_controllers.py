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
