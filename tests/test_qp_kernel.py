"""The compiled ``law="qp"`` controller and zero-dynamics rows against the numpy path they replace.

slippipe.control._qp_kernel must give the numbers of ``PhaseController._evaluate_qp`` / ``solve_qp`` up to
rounding: the two differ only in the order of floating-point operations (BLAS/LAPACK calls from numba vs numpy,
one factorization for two solves), about 1e-13 relative per evaluation. Over a closed-loop double stance of
about 30 RK4 steps that grows to a few 1e-12 (measured 5e-12 on the simulated slip trial); the tolerances
below are 1e-9, far above that and far below any change of the law (a wrong sign or row moves the torques
by percent). slippipe.hzd._kernels calls the model's own kernels, so its rows are bit-identical.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slippipe import model as _m
from slippipe.control import _qp_kernel as K
from slippipe.control.constraints import DEFAULT_C, VirtualConstraint
from slippipe.control.controllers import Gains, PhaseController, force_target_of, solve_qp
from slippipe.control.fit import fit_eq9, trapezoid_weights
from slippipe.control.hybrid import HybridOptions, PhaseSpec, simulate_hybrid
from slippipe.model import BipedParams

TRUTH = (Path(__file__).resolve().parents[1] / "raw" / "sub-sim01" / "ses-01" / "motion"
         / "sub-sim01_ses-01_task-walk_run-01_truth.json")
pytestmark = pytest.mark.skipif(not TRUTH.exists(), reason="the simulated walk is not in raw/")
RTOL = 1e-9
WEIGHTS = np.array([1 / 40.0**2, 1 / 60.0**2, 1 / 50.0**2, 1 / 60.0**2, 1 / 30.0**2, 1 / 20.0**2])


@pytest.fixture(scope="module")
def ds_path():
    """``(p, alpha (7, 8), T, q0, qd0)``: the first recorded double stance of the simulated walk, fitted."""
    d = json.loads(TRUTH.read_text())
    p = BipedParams.from_dict(d["model_parameters"])
    f = d["frames"]
    t, q = np.array(f["time_s"]), np.array(f["q_rad"])
    mode = np.array(f["mode"])
    i0 = int(np.argmax(mode == "S2"))
    i1 = i0 + int(np.argmax(mode[i0:] != "S2"))
    tt = t[i0:i1 + 1]
    s = (tt - tt[0]) / (tt[-1] - tt[0])
    fit = fit_eq9(s, q[i0:i1 + 1, :7], order=7, gamma=3e-5, weights=trapezoid_weights(s))
    return p, fit.alpha, float(tt[-1] - tt[0])


def _controller(p, alpha, T, *, compiled, force_target=None, mode="S2"):
    vc = VirtualConstraint(H0=np.eye(7), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T, phase="S2",
                           mode="S2", parametrization="time", alpha_all=alpha)
    return PhaseController(vc, p, mode=mode, gains=Gains(400.0, 40.0), law="qp", torque_weights=WEIGHTS,
                           damping=1.0, unload_swing=True, force_target=force_target, compiled=compiled)


def _states(p, alpha, T, n=7):
    """States along the path (off it by a perturbation, so that the outputs are not zero), at times s T."""
    from slippipe.control.bezier import bezier_derivative

    rng = np.random.default_rng(5)
    for s in np.linspace(-0.1, 1.1, n):  # past both ends: the clamped constraint
        sc = min(max(s, 0.0), 1.0)
        q = np.zeros(9)
        qd = np.zeros(9)
        q[:7] = bezier_derivative(alpha, np.array([sc]), 0)[0] + 0.02 * rng.standard_normal(7)
        qd[:7] = bezier_derivative(alpha, np.array([sc]), 1)[0] / T + 0.2 * rng.standard_normal(7)
        yield s * T, q, qd


def _close(a, b, rtol=RTOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.all(np.isnan(a) == np.isnan(b))
    m = ~np.isnan(b)
    scale = max(1.0, float(np.max(np.abs(b[m])))) if m.any() else 1.0
    assert np.max(np.abs(a[m] - b[m]), initial=0.0) <= rtol * scale, (a, b)


@pytest.mark.slow  # compiles the qp kernels: about 75 s of CPU on a fresh checkout
@pytest.mark.parametrize("pinned", [False, True])
def test_compiled_qp_law_matches_numpy(ds_path, pinned):
    p, alpha, T = ds_path
    table = None
    if pinned:  # measured forces: a load moving from the trailing (swing) to the leading (stance) foot
        s = np.linspace(0, 1, 11)
        w = p.total_mass * p.gravity
        table = np.column_stack([s, 0.1 * w * s, w * s, -0.1 * w * (1 - s), w * (1 - s)])
        table[3:5, 1] = np.nan  # stance F_x not pinned near s = 0.35 (NaN entries are left free)
    ft = None if table is None else force_target_of(table)
    fast = _controller(p, alpha, T, compiled=True, force_target=ft)
    slow = _controller(p, alpha, T, compiled=False, force_target=ft)
    actives = set()
    for t, q, qd in _states(p, alpha, T):
        a, b = fast.evaluate(t, q, qd), slow.evaluate(t, q, qd)
        for f in ("u", "qddot", "forces", "y", "ydot"):
            _close(getattr(a, f), getattr(b, f))
        _close([a.condition, a.tracking_residual, a.theta], [b.condition, b.tracking_residual, b.theta])
        assert a.active == b.active
        actives.add(b.active)
    assert len(actives) > 1  # the states reach different active sets (else the QP's logic is not exercised)


@pytest.mark.slow  # compiles the qp kernels: about 75 s of CPU on a fresh checkout
def test_compiled_qp_law_single_stance_theta_phase(ds_path):
    """A theta-parametrized phase with one foot down (two cone rows, the ``c qdot`` term of ``b``)."""
    p, alpha, T = ds_path
    th0, th1 = float(-alpha[0, 0]), float(-alpha[0, -1])
    vc = VirtualConstraint(H0=np.eye(7)[1:], c=DEFAULT_C, alpha=alpha[1:], theta_plus=th0, theta_minus=th1,
                           phase="S1", mode="S1", parametrization="theta")
    kw = dict(mode="S1", gains=Gains(), law="qp", torque_weights=WEIGHTS, damping=0.5)
    fast, slow = PhaseController(vc, p, compiled=True, **kw), PhaseController(vc, p, compiled=False, **kw)
    for t, q, qd in _states(p, alpha, T):
        a, b = fast.evaluate(t, q, qd), slow.evaluate(t, q, qd)
        for f in ("u", "qddot", "forces", "y", "ydot"):
            _close(getattr(a, f), getattr(b, f))
        assert a.active == b.active


def test_solve_qp_kernel_matches_solve_qp():
    """Random small QPs: the active-set iterations, the fallback enumeration and an infeasible set."""
    rng = np.random.default_rng(11)
    kinds = set()
    for trial in range(300):
        n, m = 6, int(rng.integers(1, 6))
        A = rng.standard_normal((n, n))
        H = A @ A.T + 0.1 * np.eye(n)
        g = rng.standard_normal(n) * 10
        G = rng.standard_normal((m, n))
        h = rng.standard_normal(m) * (0.1 if trial % 3 else 5.0)
        if trial % 50 == 7:  # contradictory constraints: no feasible point
            G = np.vstack([G[:1], -G[:1]])
            h = np.array([-1.0, -1.0])
        it = 30 if trial % 4 else 1  # max_iter 1 forces the fallback enumeration on some
        u0, act0 = solve_qp(H, g, G, h, max_iter=it)
        u1, act1, na = K.solve_qp_kernel(H, g, G, h, 1e-9, it)
        _close(u1, u0)
        assert list(act1[:na]) == list(act0)
        kinds.add(("nan" if np.isnan(u0).any() else len(act0)))
    assert "nan" in kinds and len(kinds) >= 4


@pytest.mark.slow  # compiles the qp kernels: about 75 s of CPU on a fresh checkout
def test_compiled_double_stance_matches_numpy(ds_path):
    """A closed-loop double stance (RK4 steps and projections compiled) ends where the numpy loop ends."""
    p, alpha, T = ds_path
    vc = VirtualConstraint(H0=np.eye(7), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T, phase="S2",
                           mode="S2", parametrization="time", alpha_all=alpha)
    t, q0, qd0 = next(_states(p, alpha, T, n=3))
    q0[:7] = vc.h_d(0.0)
    qd0[:7] = vc.dh_d(0.0) * 1.05
    spec = PhaseSpec(name="S2", kind="S2", mode="S2", t_start=0.0, t_end=T, stance_side="left", constraint=vc,
                     q0=q0, qdot0=qd0, law="qp", torque_weights=WEIGHTS, damping=1.0, unload_swing=True)
    res = [simulate_hybrid([spec], p, options=HybridOptions(dt=4e-3, restart=False, compiled_qp=c))
           for c in (True, False)]
    assert res[0].phases[0].status == res[1].phases[0].status == "ok"
    assert res[0].q.shape == res[1].q.shape and res[0].q.shape[0] > 20
    for f in ("q", "qdot", "u", "forces"):
        _close(getattr(res[0], f), getattr(res[1], f))
    _close(res[0].condition, res[1].condition)


def test_zero_dynamics_rows_are_the_model_functions(ds_path):
    from slippipe.hzd._kernels import zero_dynamics_rows

    p, alpha, T = ds_path
    rng = np.random.default_rng(3)
    qs, dqs = rng.normal(0, 0.4, (25, 7)), rng.normal(0, 1.0, (25, 7))
    D0, D7, D8, dT1, G0 = zero_dynamics_rows(qs, dqs, p.array)
    for i in range(qs.shape[0]):
        q, qd = np.zeros(9), np.zeros(9)
        q[:7], qd[:7] = qs[i], dqs[i]
        D, _, G = _m.dynamics_vectors(q, np.zeros(9), p)
        assert np.array_equal(D0[i], D[0, :7]) and np.array_equal(D7[i], D[7, :7]) and np.array_equal(D8[i], D[8, :7])
        assert G0[i] == G[0] and dT1[i] == _m.kinetic_energy_gradient(q, qd, p)[0]


# ------------------------------------------------------------ the numpy law's shortcuts: the same numbers, bit for bit
def _contact_constraints_loop(f0, F_u, states, *, mu_s):
    """The rows as the loop built them before the vectorised path for sticking and free feet."""
    G, h, labels = [], [], []
    for i, (state, name) in enumerate(zip(states, ("stance", "swing"))):
        ix, iy = 2 * i, 2 * i + 1
        if state == "stick":
            for sgn, tag in ((1.0, "+"), (-1.0, "-")):
                G.append(sgn * F_u[ix] - mu_s * F_u[iy])
                h.append(-(sgn * f0[ix] - mu_s * f0[iy]))
                labels.append(f"{name} cone {tag}")
        elif state == "slide":
            G.append(-F_u[iy])
            h.append(f0[iy])
            labels.append(f"{name} F_n")
    if not G:
        return np.zeros((0, 6)), np.zeros(0), labels
    return np.array(G), np.array(h), labels


def test_contact_constraints_rows_are_the_loop_bit_for_bit():
    from slippipe.control.controllers import contact_constraints

    rng = np.random.default_rng(5)
    for states in [(a, b) for a in ("stick", "slide", "free") for b in ("stick", "slide", "free")]:
        for _ in range(20):
            f0, F_u = rng.standard_normal(4) * 300, rng.standard_normal((4, 6)) * 5
            F_u[rng.integers(4), rng.integers(6)] = 0.0   # signed zeros must survive too
            got, want = contact_constraints(f0, F_u, states, mu_s=0.8), _contact_constraints_loop(f0, F_u, states,
                                                                                                  mu_s=0.8)
            assert got[0].shape == want[0].shape and got[0].tobytes() == want[0].tobytes(), states
            assert got[1].tobytes() == want[1].tobytes() and got[2] == want[2], states


def test_small_active_sets_skip_the_svd_only_where_it_cannot_decide():
    """1 x 1 and 2 x 2 Schur complements: where the SVD is skipped, the condition is below the solver's 1e12 (the
    bound |S|_F^2 / |det S| >= cond); it is skipped on ordinary ones, and not on nearly singular or non-finite ones."""
    from slippipe.control.controllers import _well_conditioned

    rng = np.random.default_rng(9)
    skipped = 0
    for k in range(4000):
        n = 1 + k % 2
        A = rng.standard_normal((n, n))
        S = A @ A.T * 10.0 ** rng.uniform(-6, 6)
        if k % 3 == 0 and n == 2:   # nearly singular: condition 1e6 .. 1e16
            u = rng.standard_normal(2)
            S = np.outer(u, u) + 10.0 ** rng.uniform(-16, -6) * np.eye(2)
        if _well_conditioned(S):
            skipped += 1
            assert np.linalg.cond(S) < 1e11, S
    assert skipped > 2000
    for S in (np.zeros((1, 1)), np.array([[np.nan]]), np.array([[np.inf]]), np.ones((2, 2)),
              np.array([[1.0, 0.0], [0.0, 1e-13]]), np.array([[np.inf, 0.0], [0.0, 1.0]]), np.eye(3)):
        assert not _well_conditioned(S)
    assert _well_conditioned(np.array([[2.0]])) and _well_conditioned(np.eye(2))


def test_solve_qp_is_unchanged_by_the_skipped_svd(monkeypatch):
    """Random small QPs: the same minimiser and active set, bit for bit, as with the SVD at every active set."""
    from slippipe.control import controllers as C

    rng = np.random.default_rng(13)
    cases = []
    for trial in range(300):
        n, m = 6, int(rng.integers(1, 6))
        A = rng.standard_normal((n, n))
        H = A @ A.T + 0.1 * np.eye(n)
        G = rng.standard_normal((m, n))
        if trial % 7 == 3 and m >= 2:  # two nearly parallel rows: an ill-conditioned 2 x 2 active set
            G[1] = G[0] * (1 + 1e-13)
        cases.append((H, rng.standard_normal(n) * 10, G, rng.standard_normal(m) * (0.1 if trial % 3 else 5.0),
                       30 if trial % 4 else 1))
    fast = [C.solve_qp(H, g, G, h, max_iter=it) for H, g, G, h, it in cases]
    monkeypatch.setattr(C, "_well_conditioned", lambda S: False)
    for (H, g, G, h, it), (u, act) in zip(cases, fast):
        u0, act0 = C.solve_qp(H, g, G, h, max_iter=it)
        assert u.tobytes() == u0.tobytes() and act == act0
