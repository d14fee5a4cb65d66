"""The hzd tables' compiled loops and grid searches give the numbers of the checked model calls they replace."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import slippipe.model as m
from slippipe.hzd import demo_gaits
from slippipe.hzd.gait import Gait, HzdError
from slippipe.hzd.impacts import _swing_clearances, touchdown_at_end, touchdown_end
from slippipe.hzd.slip import _COLS, slip_terms

P = m.from_height_mass(1.75, 70.0)


@pytest.fixture(scope="module")
def gaits():
    return demo_gaits(P)


def _slip_terms_reference(gait, p, th, mu, s):
    """The loop of checked model calls that :func:`slip_terms` was (the previous implementation)."""
    qs, dqs = gait.q(th), gait.dq(th)
    out = {k: np.empty(th.size) for k in _COLS}
    zero, ex = np.zeros(9), np.zeros(9)
    ex[7] = 1.0
    for i in range(th.size):
        q, w = np.zeros(9), np.zeros(9)
        q[:7], w[:7] = qs[i], dqs[i]
        D, _, G = m.dynamics_vectors(q, zero, p)
        out["I"][i] = D[0, :7] @ dqs[i]
        out["D07"][i] = D[0, 7]
        out["k21"][i] = (D[7, :7] + mu * s * D[8, :7]) @ dqs[i]
        out["k22"][i] = D[7, 7] + mu * s * D[8, 7]
        f_w = m.kinetic_energy_gradient(q, w, p)[0]
        f_wx = m.kinetic_energy_gradient(q, w + ex, p)[0]
        f_x = m.kinetic_energy_gradient(q, ex, p)[0]
        out["A"][i] = 2.0 * f_w
        out["Bx"][i] = f_wx - f_w - f_x
        out["G1"][i] = G[0]
        out["Px"][i] = D[7, :7] @ dqs[i]
        out["Py"][i] = D[8, :7] @ dqs[i]
    return out


@pytest.mark.parametrize("mu, s", [(0.1, 1.0), (0.25, -1.0), (0.0, 1.0)])
def test_slip_terms_are_bit_identical_to_the_checked_loop(gaits, mu, s):
    # the slip tables feed /hzd digests: the compiled loop must not move a bit (same kernels, same products)
    g = gaits.slip
    th = np.linspace(g.theta_plus - 0.1, g.theta_minus + 0.1, 61)
    new = slip_terms(g, P, th, mu=mu, slip_sign=s)
    ref = _slip_terms_reference(g, P, th, mu, s)
    for k in _COLS:
        assert np.array_equal(new[k], ref[k]), k
    one = slip_terms(g, P, float(th[7]), mu=mu, slip_sign=s)  # a scalar theta is a grid of one
    ref1 = _slip_terms_reference(g, P, th[7:8], mu, s)
    assert all(one[k].shape == (1,) and one[k][0] == ref1[k][0] for k in _COLS)


def _height(g, t):
    return float(m.contact_vectors(np.r_[g.q(t), 0.0, 0.0], P)[1][1])


def test_swing_clearances_are_the_checked_heights(gaits):
    # the grid's heights equal the scalar calls to rounding (the vectorised Bezier may differ in the last bit:
    # 1e-15 m is a few ulps of a clearance of 0.1 m), and never differ in sign away from a root
    for g in (gaits.normal, gaits.slip, gaits.recovery):
        th = g.theta_plus + g.delta_theta * np.linspace(0.0, 1.3, 150)
        h = _swing_clearances(g, P, th)
        ref = np.array([_height(g, t) for t in th])
        assert np.max(np.abs(h - ref)) < 1e-15
        assert np.array_equal(np.sign(h[np.abs(ref) > 1e-12]), np.sign(ref[np.abs(ref) > 1e-12]))


def _touchdown_end_reference(gait, extend=0.3, n=400):
    th = gait.theta_plus + gait.delta_theta * np.linspace(0.5, 1.0 + extend, n)
    h = np.array([_height(gait, t) for t in th])
    down = np.nonzero((h[:-1] > 0) & (h[1:] <= 0))[0]
    if down.size == 0:
        return None
    k = int(down[0])
    return float(brentq(lambda t: _height(gait, t), th[k], th[k + 1], xtol=1e-13)) if h[k + 1] < 0 else float(th[k + 1])


def test_touchdown_end_is_the_scalar_search(gaits):
    cases = []
    for g in (gaits.normal, gaits.slip, gaits.recovery):
        cases += [g, g.restrict(g.theta_minus + 0.05), g.restrict(g.theta_plus + 0.6 * g.delta_theta)]
        a = np.array(g.alpha)
        a[3, -2:] += 0.08  # knee flexed at the end: the foot stays above the floor longer
        cases.append(Gait(a, theta_plus=g.theta_plus, theta_minus=g.theta_minus))
    found = 0
    for g in cases:
        new, ref = touchdown_end(g, P), _touchdown_end_reference(g)
        assert new == ref  # the same bracket, then the same scalar root search: identical
        found += new is not None
    assert found >= 6  # the cases do cross the floor (a search that never finds one would pass trivially)


def test_touchdown_at_end_closes_and_refuses(gaits):
    g = gaits.normal
    out = touchdown_at_end(g, P)
    assert out is not None and abs(_height(out[0], out[0].theta_minus)) < 1e-9
    # extended by 5 %: the foot is below the floor at the new end (the grid check of the second half refuses)
    assert touchdown_at_end(g.restrict(g.theta_minus + 0.05 * g.delta_theta), P) is None


def test_slip_terms_refuses_a_model_with_xdot_s_squared(gaits, monkeypatch):
    import slippipe.hzd.slip as slip

    real = slip._model_rows

    def fake(*a):
        out = list(real(*a))
        out[6] = out[6] + 1.0  # dT/dq1 at qdot = e_x no longer zero
        return tuple(out)

    monkeypatch.setattr(slip, "_model_rows", fake)
    with pytest.raises(HzdError, match="depends on xdot_s"):
        slip_terms(gaits.slip, P, np.array([0.1, 0.2]), mu=0.1, slip_sign=1.0)


def test_double_stance_kernel_linear_algebra_is_numpys():
    # the double stance's compiled law (hzd/_kernels.py: plain loops, no LAPACK) against numpy: the LU solve, the
    # eigenvalue range of the QP's Schur complements and the QP itself (controllers.solve_qp), to rounding
    from slippipe.control.controllers import solve_qp
    from slippipe.hzd._kernels import _lu_solve, _qp, _sym_eig_range

    rng = np.random.default_rng(11)
    A, B = rng.normal(size=(13, 13)), rng.normal(size=(13, 7))
    X, ok = _lu_solve(A, B)
    assert ok and np.max(np.abs(X - np.linalg.solve(A, B))) < 1e-12
    assert not _lu_solve(np.zeros((3, 3)), np.ones((3, 1)))[1]
    for n in (2, 3, 5):  # condition up to 1e9: the range to 1e-15 of the largest eigenvalue
        Q = rng.normal(size=(n, n))
        S = Q @ Q.T + np.diag(np.geomspace(1.0, 1e-9, n))
        ev = np.linalg.eigvalsh(S)
        lo, hi = _sym_eig_range(S)
        assert abs(lo - ev[0]) < 1e-15 * ev[-1] and abs(hi - ev[-1]) < 1e-15 * ev[-1]
    # the QP: where its active-set iterations settle, solve_qp's minimizer; where they do not (solve_qp then tries
    # every active set), it says so and the caller takes the numpy law
    worst, constrained, unsettled = 0.0, 0, 0
    for _ in range(400):
        m = int(rng.integers(0, 6))
        L = rng.normal(size=(6, 6))
        H = L @ L.T + 1e-3 * np.eye(6)
        g, G, h = 10.0 * rng.normal(size=6), rng.normal(size=(m, 6)), rng.normal(size=m)
        ref, act = solve_qp(H, g, G, h)
        u, ok = _qp(H, g, G, h)
        if not ok:
            unsettled += 1
            continue
        assert np.all(np.isfinite(ref))
        worst = max(worst, float(np.max(np.abs(u - ref))) / max(1.0, float(np.max(np.abs(ref)))))
        constrained += len(act) > 0
    assert worst < 1e-10 and constrained > 200 and unsettled < 40, (worst, constrained, unsettled)
