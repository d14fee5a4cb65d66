"""Structure and physics of D, C, G (model.md §6 items 2, 3, 4, 7)."""

import numpy as np
import pytest

from slippipe.errors import ShapeError
from slippipe.model import (
    INPUT_MATRIX,
    ModelParameterError,
    angular_momentum,
    center_of_mass,
    com_acceleration,
    contact_solve,
    dynamics_terms,
    dynamics_vectors,
    energy,
    forward_kinematics,
    from_height_mass,
    kinetic_energy_gradient,
    mass_matrix,
    single_stance_grf,
    single_stance_rhs,
    single_stance_terms,
)
from slippipe.model.reference import single_stance_rhs_reference

P = from_height_mass(1.75, 70.0)
M = P.total_mass
COMS = ("com_shank_st", "com_thigh_st", "com_hat", "com_thigh_sw", "com_shank_sw", "com_foot_sw", "com_foot_st")
MASSES = (P.shank_mass, P.thigh_mass, P.hat_mass, P.thigh_mass, P.shank_mass, P.foot_mass, P.foot_mass)
INERTIAS = (P.shank_inertia, P.thigh_inertia, P.hat_inertia, P.thigh_inertia, P.shank_inertia,
            P.foot_inertia, P.foot_inertia)
# absolute angle of each body = A q_a (model.md §1.2), rows as in COMS order
A = np.array([
    [1, 0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0, 0], [1, 1, -1, 0, 0, 0, 0], [1, 1, -1, 1, 0, 0, 0],
    [1, 1, -1, 1, -1, 0, 0], [1, 1, -1, 1, -1, 1, 0], [1, 0, 0, 0, 0, 0, 1]], dtype=float)


def states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-1.5, 1.5, 7), rng.normal(0, 0.5, 2)])
        yield q, rng.normal(0, 2, 9)


def test_mass_matrix_spd_and_block_structure():
    # model.md §6 item 2 (prototype: pass, cond ~2.5e4) and §2.1 structure.
    conds = []
    for q, qd in states(200, 1):
        D, C, G = dynamics_terms(q, qd, P)
        assert np.max(np.abs(D - D.T)) <= 1e-14 * np.max(np.abs(D))  # symmetric up to rounding
        w = np.linalg.eigvalsh(D)
        assert w[0] > 0.0
        conds.append(w[-1] / w[0])
        # rows/columns 8-9 (0-based 7, 8): D_88 = D_99 = M, D_89 = 0, G_8 = 0, G_9 = M g (exact sums)
        assert D[7, 7] == pytest.approx(M, rel=1e-14) and D[8, 8] == pytest.approx(M, rel=1e-14)
        assert D[7, 8] == 0.0 and D[8, 7] == 0.0
        assert G[7] == 0.0 and G[8] == pytest.approx(M * P.gravity, rel=1e-14)
        # independent of the slip coordinates (bit-identical: x_s, y_s never enter)
        shifted = q.copy()
        shifted[7:] += (0.37, -0.21)
        for a, b in zip(dynamics_terms(shifted, qd, P), (D, C, G)):
            assert np.array_equal(a, b)
    assert 1e2 < np.median(conds) < 1e6


def test_ddot_minus_2c_is_skew():
    # model.md §6 item 3 [prototype 4.9e-9]. Ddot by central difference along qdot
    # with h = 1e-5: truncation ~h^2 |d3D| ~ 1e-10, rounding ~1e-16 |D| / h ~ 1e-11,
    # relative to |Ddot| >~ 1: threshold 1e-7.
    h = 1e-5
    worst = 0.0
    for q, qd in states(30, 2):
        Ddot = (mass_matrix(q + h * qd, P) - mass_matrix(q - h * qd, P)) / (2 * h)
        _, C, _ = dynamics_terms(q, qd, P)
        N = Ddot - 2 * C
        worst = max(worst, np.max(np.abs(N + N.T)) / np.max(np.abs(Ddot)))
    assert worst < 1e-7, worst


def test_kinetic_energy_gradient_analytic_vs_finite_difference():
    # model.md §6 item 4 [prototype 1.4e-7]: dT/dq analytic vs central difference
    # (h = 1e-6: error ~1e-12 truncation + ~1e-10 rounding relative). Also the
    # Lagrange identity dT/dq = Ddot qdot - C qdot with Ddot by difference.
    h = 1e-6
    for q, qd in states(20, 3):
        g = kinetic_energy_gradient(q, qd, P)
        fd = np.empty(9)
        for k in range(9):
            e = np.zeros(9)
            e[k] = h
            fd[k] = (energy(q + e, qd, P)[0] - energy(q - e, qd, P)[0]) / (2 * h)
        scale = max(np.max(np.abs(fd)), 1.0)
        assert np.max(np.abs(g - fd)) / scale < 1e-7
        assert g[7] == 0.0 and g[8] == 0.0
        Ddot = (mass_matrix(q + 1e-5 * qd, P) - mass_matrix(q - 1e-5 * qd, P)) / 2e-5
        _, Cq, _ = dynamics_vectors(q, qd, P)
        assert np.max(np.abs(g - (Ddot @ qd - Cq))) / scale < 1e-7


def _body_velocities(q, qd, h=1e-6):
    """Velocities of the 7 body COMs by central difference of forward_kinematics (independent path)."""
    plus = forward_kinematics(q + h * qd, P)
    minus = forward_kinematics(q - h * qd, P)
    return np.array([(plus[k] - minus[k]) / (2 * h) for k in COMS])


def test_kinetic_energy_and_gravity_from_forward_kinematics():
    # T = sum m |v|^2/2 + I w^2/2 with v from differenced FK; G = dV/dq with
    # V = g sum m y from FK. Central differences (h = 1e-6): ~1e-9 relative.
    for q, qd in states(20, 4):
        v = _body_velocities(q, qd)
        w = A @ qd[:7]
        T_fk = 0.5 * sum(m * vi @ vi for m, vi in zip(MASSES, v)) + 0.5 * sum(i * wi**2 for i, wi in zip(INERTIAS, w))
        T, V = energy(q, qd, P)
        assert T == pytest.approx(T_fk, rel=1e-8)
        pts = forward_kinematics(q, P)
        assert V == pytest.approx(P.gravity * sum(m * pts[k][1] for k, m in zip(COMS, MASSES)), rel=1e-13)
        _, _, G = dynamics_terms(q, qd, P)
        for k in range(9):
            e = np.zeros(9)
            e[k] = 1e-6
            dV = (energy(q + e, qd, P)[1] - energy(q - e, qd, P)[1]) / 2e-6
            assert G[k] == pytest.approx(dV, abs=1e-6 * M * P.gravity)


def test_rows_8_9_of_momentum_are_com_velocity():
    # model.md §2.1: row 8 of D qdot = M xdot_com, row 9 = M ydot_com (exact identity).
    for q, qd in states(20, 5):
        D = mass_matrix(q, P)
        _, vcom = center_of_mass(q, qd, P)
        assert np.allclose((D @ qd)[7:], M * vcom, rtol=1e-13, atol=1e-12 * M)
        pos, _ = center_of_mass(q, qd, P)
        assert np.allclose(pos, forward_kinematics(q, P)["com"], rtol=0, atol=1e-14)


def test_com_acceleration_matches_second_difference_of_fk():
    # a_com = d^2/dt^2 com(q + qd t + qdd t^2/2) at t = 0; second central
    # difference with h = 1e-4: error ~1e-8 (truncation) + ~1e-8 (rounding) m/s^2.
    rng = np.random.default_rng(6)
    for q, qd in states(10, 6):
        qdd = rng.normal(0, 5, 9)
        h = 1e-4
        path = lambda t: q + qd * t + 0.5 * qdd * t**2  # noqa: E731
        fd = (forward_kinematics(path(h), P)["com"] - 2 * forward_kinematics(path(0), P)["com"]
              + forward_kinematics(path(-h), P)["com"]) / h**2
        assert np.allclose(com_acceleration(q, qd, qdd, P), fd, atol=1e-6)


def test_single_stance_slice_and_rhs_match_reference():
    """The numba single-stance RHS against the slow reference, and the 7-DOF slice against the S1 solve.

    The block-slice asserts (``Ds == D[:7, :7]`` ...) are consistency checks of the slicing; the
    reference comparison is an independent-implementation check, and the S1 comparison checks that
    the enforced stance constraint reduces the 9-DOF KKT solve to the 7-DOF model (model.md §2.3).
    """
    rng = np.random.default_rng(7)
    for q, qd in states(10, 7):
        qa, qda = q[:7], qd[:7]
        Ds, Cs, Gs = single_stance_terms(qa, qda, P)
        qe = np.concatenate([qa, [0.0, 0.0]])
        qde = np.concatenate([qda, [0.0, 0.0]])
        D, C, G = dynamics_terms(qe, qde, P)
        assert np.array_equal(Ds, D[:7, :7]) and np.array_equal(Cs, C[:7, :7]) and np.array_equal(Gs, G[:7])
        u = rng.normal(0, 30, 6)
        x = np.concatenate([qa, qda])
        fast = single_stance_rhs(x, u, P)
        ref = single_stance_rhs_reference(x, u, P)
        assert np.max(np.abs(fast - ref)) <= 1e-10 * np.max(np.abs(ref))  # cond(D_s) ~1e4 x eps
        # the 7-DOF slice equals the 9-DOF KKT solve in S1 (model.md §2.3 table)
        res = contact_solve(qe, qde, u, P, mode="S1", mu=1.0)
        assert np.allclose(res.qddot[:7], fast[7:], rtol=1e-9, atol=1e-9)
        assert np.allclose(res.qddot[7:], 0.0, atol=1e-9)


def test_single_stance_grf_is_newton_on_com():
    # model.md §6 item 7 [prototype 2e-13 N]: F = M (a_com + g e_y) from rows 8-9.
    # Tolerance 1e-10 of body weight (float64 with cond(D) ~1e4).
    rng = np.random.default_rng(8)
    for q, qd in states(20, 8):
        qa, qda = q[:7], qd[:7]
        u = rng.normal(0, 30, 6)
        qdda = single_stance_rhs(np.concatenate([qa, qda]), u, P)[7:]
        F = single_stance_grf(qa, qda, qdda, P)
        qe, qde = np.concatenate([qa, [0, 0]]), np.concatenate([qda, [0, 0]])
        a = com_acceleration(qe, qde, np.concatenate([qdda, [0, 0]]), P)
        assert np.allclose(F, M * (a + [0.0, P.gravity]), atol=1e-10 * M * P.gravity)
        res = contact_solve(qe, qde, u, P, mode="S1", mu=1.0)
        assert np.allclose(res.forces[:2], F, atol=1e-8 * M * P.gravity)
        assert np.array_equal(res.forces[2:], [0.0, 0.0])


def test_joint_torques_are_internal():
    # B u does no work on the whole-body momenta: an impulsive joint torque
    # changes neither linear nor angular momentum (free floating, no contact).
    rng = np.random.default_rng(9)
    for q, qd in states(5, 9):
        D = mass_matrix(q, P)
        tau = rng.normal(0, 5, 6)
        qd2 = qd + np.linalg.solve(D, INPUT_MATRIX @ tau)
        for point in ([0.0, 0.0], [0.4, -0.3]):
            assert angular_momentum(q, qd2, P, point) == pytest.approx(angular_momentum(q, qd, P, point),
                                                                      abs=1e-10 * M)
        assert np.allclose(center_of_mass(q, qd2, P)[1], center_of_mass(q, qd, P)[1], atol=1e-12)


def test_input_validation():
    with pytest.raises(ShapeError, match=r"q: expected shape \(9,\)"):
        mass_matrix(np.zeros(7), P)
    with pytest.raises(ShapeError, match="qdot"):
        dynamics_terms(np.zeros(9), np.zeros((9, 1)), P)
    with pytest.raises(ModelParameterError, match="BipedParams"):
        mass_matrix(np.zeros(9), P.to_array())
    with pytest.raises(ShapeError, match="x"):
        single_stance_rhs(np.zeros(18), np.zeros(6), P)
