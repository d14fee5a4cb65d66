"""Energy balance of passive simulations (model.md §6 items 5 and 6).

DOP853 with rtol = atol = 1e-10 (model.md §6 item 5 settings). Each
simulation is passive (u = 0) from a mid-stance pose with non-zero joint
rates; the chain is unactuated, so it collapses, which makes the test harder
(large velocities), not easier. The friction work is integrated as an extra
state, so the balance check is not limited by quadrature of samples.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from slippipe.model import (
    contact_jacobians,
    contact_solve,
    contact_vectors,
    energy,
    from_height_mass,
    mode_matrices,
    project_to_constraints,
    single_stance_rhs,
)

P = from_height_mass(1.75, 70.0)
X0 = np.array([0.1, 0.1, 0.2, -0.1, 0.3, 0.05, -0.1, -1.0, 0.5, 0.3, -0.4, 1.0, 0.2, 0.5])
ZERO = np.zeros(6)


def ds_state(mode, seed, slip_speed=(0.0, 0.0)):
    """Double-stance pose (swing foot on the floor ahead) projected on the mode's
    constraints, with the given tangential speeds (m/s) of sliding feet."""
    rng = np.random.default_rng(seed)
    q = np.zeros(9)
    q[[0, 1, 4, 5, 6]] = [-0.25, 0.05, 0.1, -0.1, 0.15]
    q[2] = q[0] + q[1] - 0.05

    def clearance(q4):
        qq = q.copy()
        qq[3] = q4
        return contact_vectors(qq, P)[1][1]

    q[3] = brentq(clearance, 0.0, 0.6)
    q, qd = project_to_constraints(q, rng.normal(0, 1.0, 9), P, mode=mode)
    rows, _ = mode_matrices(mode, slip_sign_st=1, slip_sign_sw=1)
    E, _ = contact_jacobians(q, qd, P)
    N = np.linalg.svd(E[rows])[2][len(rows):].T
    for speed, row in zip(slip_speed, (0, 2)):
        if row not in rows and speed:
            d = N @ np.linalg.lstsq(E[row][None, :] @ N, [1.0], rcond=None)[0]
            qd = qd + (speed - E[row] @ qd) * d
    return q, qd


def total_energy(q, qd):
    T, V = energy(q, qd, P)
    return T + V


def test_passive_single_stance_conserves_energy():
    # Threshold < 1e-8 relative over 1 s [prototype 1.1e-10].
    sol = solve_ivp(lambda t, x: single_stance_rhs(x, ZERO, P), (0.0, 1.0), X0, method="DOP853",
                    rtol=1e-10, atol=1e-10, t_eval=np.linspace(0, 1, 101))
    assert sol.success
    E = np.array([total_energy(np.r_[x[:7], 0, 0], np.r_[x[7:], 0, 0]) for x in sol.y.T])
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
    assert np.max(np.abs(sol.y[7:, -1])) > 1.0  # the passive chain did move


def _slip_run(mode, mu, x0, signs, t_end, stop_row=None):
    """Integrate [q, qdot, W_friction] in a contact mode with fixed slip signs."""
    def rhs(t, x):
        res = contact_solve(x[:9], x[9:18], ZERO, P, mode=mode, mu=mu, slip_sign_st=signs[0],
                            slip_sign_sw=signs[1])
        power = res.forces @ res.contact_velocity  # friction power of sliding feet (sticking rows: v = 0)
        return np.concatenate([x[9:18], res.qddot, [power]])

    events = None
    if stop_row is not None:
        def stop(t, x):
            return (contact_jacobians(x[:9], x[9:18], P)[0] @ x[9:18])[stop_row]
        stop.terminal = True
        events = stop
    sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([x0, [0.0]]), method="DOP853", rtol=1e-10, atol=1e-10,
                    events=events, dense_output=False)
    assert sol.success
    return sol


def _balance(sol):
    E = np.array([total_energy(x[:9], x[9:18]) for x in sol.y.T])
    return E, sol.y[18]


def test_passive_slip_without_friction_conserves_energy():
    # mu = 0: the sliding stance foot does no work [prototype 6.9e-13]; < 1e-8 over 0.5 s.
    x0 = np.zeros(18)
    x0[:7], x0[9:16] = X0[:7], X0[7:]
    x0[16] = 0.5  # forward slip 0.5 m/s
    sol = _slip_run("S3", 0.0, x0, (1.0, None), 0.5)
    E, W = _balance(sol)
    assert sol.t[-1] == 0.5 and np.max(np.abs(W)) < 1e-12  # only F_n * ydot_s ~ 0 remains
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
    assert np.max(np.abs(sol.y[8])) < 1e-9  # y_s stays on the floor (acceleration-level constraint)


def test_passive_slip_energy_loss_equals_friction_work():
    # mu = 0.05 [prototype 3.7e-6, quadrature-limited]: E(t) - E0 = W_f(t) with
    # W_f = int F_x xdot_s dt integrated as a state: < 1e-8 relative; the slip
    # is forward until it stops (terminal event xdot_s = 0) and W_f < 0.
    x0 = np.zeros(18)
    x0[:7], x0[9:16] = X0[:7], X0[7:]
    x0[16] = 1.0
    sol = _slip_run("S3", 0.05, x0, (1.0, None), 1.0, stop_row=0)
    E, W = _balance(sol)
    assert sol.t_events[0].size == 1 and sol.t[-1] > 0.05  # slipped for a while, then stopped
    assert W[-1] < -0.1  # joules dissipated
    assert np.max(np.abs(E - E[0] - W)) / E[0] < 1e-8
    assert np.max(np.abs(sol.y[8])) < 1e-9
    # every state on the way is a consistent slip (no Painleve, F_n > 0, slip forward)
    for x in sol.y.T[::10]:
        assert contact_solve(x[:9], x[9:18], ZERO, P, mode="S3", mu=0.05, slip_sign_st=1.0).valid


def test_passive_double_stance_slip_energy_balance():
    # S4 case (i): stance sticks, swing foot slides with mu = 0.03. Constraints
    # are at acceleration level from a projected initial state; the balance
    # E - E0 = W_f holds to < 1e-8 relative over 0.3 s.
    q, qd = ds_state("S4i", 1, (0.0, 0.4))
    sol = _slip_run("S4i", 0.03, np.concatenate([q, qd]), (None, 1.0), 0.3, stop_row=2)
    E, W = _balance(sol)
    assert W[-1] < 0
    assert np.max(np.abs(E - E[0] - W)) / E[0] < 1e-8


@pytest.mark.parametrize("mode", ["S2"])
def test_passive_double_stance_conserves_energy(mode):
    # S2 (both feet rolling without slip): conservative, < 1e-8 over 0.3 s.
    q, qd = ds_state(mode, 2)
    sol = _slip_run(mode, 0.0, np.concatenate([q, qd]), (None, None), 0.3)
    E, W = _balance(sol)
    assert np.max(np.abs(W)) < 1e-9 * E[0]  # sticking feet: zero power up to constraint drift
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
