"""Compiled (numba) contact-consistent least-squares torque law (``law="qp"``) of one controller evaluation.

The same computation as :meth:`slippipe.control.controllers.PhaseController.evaluate` with ``law="qp"``
(bordered contact solve, outputs, least-squares objective, contact inequalities, the dual active-set
QP of :func:`~slippipe.control.controllers.solve_qp`) in one compiled call instead of about forty numpy
calls. It gives the same numbers up to rounding (about 1e-13 relative; tests/test_qp_kernel.py compares
them); the controller uses it only when asked (``PhaseController(compiled=True)``: the hzd stage's double
stance), so validate's numbers stay those of the numpy path. ``NUMBA_DISABLE_JIT=1`` runs it as Python.

Differences from the numpy path, none of which changes a solution: the QP's two solves with ``H`` share
one factorization, and the ``cond(S) > 1e12`` test of an active set's Schur complement
``S = G_a H^-1 G_a^T`` (symmetric positive semi-definite) uses its eigenvalues (``lambda_max >
1e12 lambda_min``; for one constraint ``S != 0``) instead of an SVD.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slippipe.model import fast as _mk  # the model's compiled kernels (fast.dhg, fast.contact_terms_kernel)

#: Codes of the foot states in the kernel.
STATE_CODES = {"stick": 0, "slide": 1, "free": 2}
#: Largest accepted condition number of an active set's Schur complement (as in ``solve_qp``).
KKT_MAX_CONDITION = 1e12


@njit(cache=True)
def _kkt(G, h, Hi_g, Hi_Gt, act, na):
    """KKT point of the active set ``act[:na]``: ``(ok, u, lambda)`` (``ok`` False: near-singular set)."""
    n = Hi_g.shape[0]
    if na == 0:
        return True, -Hi_g, np.zeros(0)
    Ga = np.empty((na, n))
    HGa = np.empty((n, na))
    rhs = np.empty(na)
    for i in range(na):
        Ga[i] = G[act[i]]
        HGa[:, i] = Hi_Gt[:, act[i]]
    S = Ga @ HGa
    r0 = Ga @ Hi_g
    for i in range(na):
        rhs[i] = -(h[act[i]] + r0[i])
    if na == 1:
        if S[0, 0] == 0.0:
            return False, Hi_g, np.zeros(0)
    else:
        ev = np.linalg.eigvalsh(0.5 * (S + S.T))
        if not (ev[0] > 0.0 and ev[-1] <= KKT_MAX_CONDITION * ev[0]):
            return False, Hi_g, np.zeros(0)
    lam = np.linalg.solve(S, rhs)
    return True, -(Hi_g + HGa @ lam), lam


@njit(cache=True)
def _min(x):
    m = np.inf
    for v in x:
        m = min(m, v)
    return m


@njit(cache=True)
def _fallback(H, g, G, h, Hi_g, Hi_Gt, eps):
    """Every active set of up to ``min(4, n, m)`` constraints, in ``itertools.combinations`` order: the KKT
    point of least objective, ``(u, act, na)``; ``u`` NaN when none is feasible."""
    n, m = H.shape[0], G.shape[0]
    best_val = np.inf
    best_u = np.full(n, np.nan)
    best_act = np.zeros(m, dtype=np.int64)
    best_na = -1
    for size in range(min(4, n, m) + 1):
        idx = np.arange(size)
        while True:
            ok, uu, lam = _kkt(G, h, Hi_g, Hi_Gt, idx, size)
            if ok and not (lam.size > 0 and _min(lam) < -eps) and np.max(G @ uu - h) <= eps:
                val = 0.5 * (uu @ (H @ uu)) + g @ uu
                if best_na < 0 or val < best_val:
                    best_val, best_u, best_na = val, uu, size
                    best_act[:size] = idx
            # next combination in lexicographic order
            i = size - 1
            while i >= 0 and idx[i] == i + m - size:
                i -= 1
            if i < 0:
                break
            idx[i] += 1
            for j in range(i + 1, size):
                idx[j] = idx[j - 1] + 1
        if best_na >= 0:
            return best_u, best_act, best_na
    return best_u, best_act, 0


@njit(cache=True)
def solve_qp_kernel(H, g, G, h, tol=1e-9, max_iter=30):
    """:func:`slippipe.control.controllers.solve_qp` compiled: ``(u, act, na)``, the active set ``act[:na]``."""
    n, m = H.shape[0], G.shape[0]
    B = np.empty((n, 1 + m))
    B[:, 0] = g
    B[:, 1:] = G.T
    X = np.linalg.solve(H, B)  # one factorization for H^-1 g and H^-1 G^T
    Hi_g = X[:, 0].copy()
    Hi_Gt = np.ascontiguousarray(X[:, 1:])
    u = -Hi_g
    act = np.zeros(m + 1, dtype=np.int64)
    if m == 0:
        return u, act, 0
    scale = max(1.0, np.max(np.abs(h)), np.max(np.abs(G @ u)))
    eps = tol * scale
    na = 0
    trial = np.zeros(m + 1, dtype=np.int64)
    settled = False
    ok = True
    uu = u
    for _ in range(max_iter):
        viol = G @ u - h
        for i in range(na):
            viol[act[i]] = -np.inf
        j = int(np.argmax(viol))
        if viol[j] <= eps:
            settled = True
            break
        trial[:na] = act[:na]
        trial[na] = j
        nt = na + 1
        while True:
            ok, uu, lam = _kkt(G, h, Hi_g, Hi_Gt, trial, nt)
            if not ok:
                break
            if lam.size == 0 or _min(lam) >= -eps:
                break
            k = int(np.argmin(lam))
            for i in range(k, nt - 1):
                trial[i] = trial[i + 1]
            nt -= 1
        if not ok:
            break
        act[:nt] = trial[:nt]
        na = nt
        u = uu
    if settled:
        return u, act, na
    return _fallback(H, g, G, h, Hi_g, Hi_Gt, eps)


@njit(cache=True)
def _outputs(q, qd, theta, time_param, c, H0, p0, p1, p2, theta_plus, dtheta):
    """``(y, ydot, J, b)`` of the constraint (``VirtualConstraint.h_all`` with its clamp, then the output law)."""
    s = (theta - theta_plus) / dtheta
    k = p0.shape[0]
    clamp = s < 0.0 or s > 1.0
    s_ev = min(max(s, 0.0), 1.0) if clamp else s
    if clamp:
        s_ev = (theta_plus + s_ev * dtheta - theta_plus) / dtheta
    h = np.zeros(k)
    dh = np.zeros(k)
    ddh = np.zeros(k)
    for i in range(p0.shape[1]):
        pw = s_ev**i
        h += p0[:, i] * pw
        if i < p1.shape[1]:
            dh += p1[:, i] * pw
        if i < p2.shape[1]:
            ddh += p2[:, i] * pw
    if clamp:
        h = h + dh * (s - min(max(s, 0.0), 1.0)) * dtheta
        ddh = np.zeros(k)
    q7 = np.ascontiguousarray(q[:7])
    qd7 = np.ascontiguousarray(qd[:7])
    y = H0 @ q7 - h
    if time_param:
        J = H0.copy()
        ydot = J @ qd7 - dh
        b = -ddh
    else:
        J = H0 - np.outer(dh, c)
        ydot = J @ qd7
        b = -ddh * (c @ qd7) ** 2
    return y, ydot, J, b


@njit(cache=True)
def _contact_rows(f0, F_u, states, mu_s, unload, cap):
    """``G u <= h`` of :func:`~slippipe.control.controllers.contact_constraints` (and the swing unloading row)."""
    G = np.zeros((6, 6))
    h = np.zeros(6)
    m = 0
    for i in range(2):
        ix, iy = 2 * i, 2 * i + 1
        if states[i] == 0:
            for sgn in (1.0, -1.0):
                G[m] = sgn * F_u[ix] - mu_s * F_u[iy]
                h[m] = -(sgn * f0[ix] - mu_s * f0[iy])
                m += 1
        elif states[i] == 1:
            G[m] = -F_u[iy]
            h[m] = f0[iy]
            m += 1
    if unload:
        G[m] = F_u[3]
        h[m] = cap - f0[3]
        m += 1
    return np.ascontiguousarray(G[:m]), h[:m].copy()


@njit(cache=True)
def qp_law(q, qd, pa, rows, Cf, theta, time_param, c, H0, p0, p1, p2, theta_plus, dtheta, kp, kd, wy, wu,
           damping, states, mu_s, weight, unload_swing, s_tab, F_tab, force_weight, condition):
    """One evaluation of the ``law="qp"`` controller (see the module docstring).

    Returns
    -------
    u (6,), qddot (9,), forces (4,), y (k,), ydot (k,), cond, residual, act (int), na, unloading
        ``cond`` NaN without ``condition``; ``u`` NaN when the contact constraints admit no torques;
        ``unloading``: the swing-unloading row was added (last constraint index).
    """
    D, hq, Gv = _mk.dhg(q, qd, pa)
    _, E, edq = _mk.contact_terms_kernel(q, qd, pa, 0.0, 0.0)
    k = rows.shape[0]
    K = np.zeros((9 + k, 9 + k))
    K[:9, :9] = D
    K[:9, 9:] = -(np.ascontiguousarray(E.T) @ Cf)
    for i in range(k):
        K[9 + i, :9] = E[rows[i]]
    R = np.zeros((9 + k, 7))
    R[:9, 0] = -hq - Gv
    for i in range(k):
        R[9 + i, 0] = -edq[rows[i]]
    for j in range(6):
        R[1 + j, 1 + j] = 1.0
    sol = np.linalg.solve(K, R)
    lam = np.ascontiguousarray(sol[9:])
    forces_all = Cf @ lam
    a0 = sol[:9, 0].copy()
    A_u = np.ascontiguousarray(sol[:9, 1:])
    f0 = forces_all[:, 0].copy()
    F_u = np.ascontiguousarray(forces_all[:, 1:])
    y, ydot, J, b = _outputs(q, qd, theta, time_param, c, H0, p0, p1, p2, theta_plus, dtheta)
    v = -kp * y - kd * ydot
    A7 = np.ascontiguousarray(A_u[:7])
    M = J @ A7
    rhs = v - J @ np.ascontiguousarray(a0[:7]) - b
    Mw = M * wy.reshape(-1, 1)
    H = np.ascontiguousarray(M.T) @ Mw + damping**2 * np.diag(wu)
    g = -(np.ascontiguousarray(Mw.T) @ rhs)
    s = min(max((theta - theta_plus) / dtheta, 0.0), 1.0)
    pinned = False
    if s_tab.shape[0] > 0:
        fsc = force_weight / weight
        for j in range(4):
            tj = np.interp(s, s_tab, F_tab[:, j])
            if math.isfinite(tj):
                pinned = True
                Fw = F_u[j] * fsc
                H = H + np.outer(Fw, Fw)
                g = g + Fw * ((f0[j] - tj) * fsc)
    unloading = unload_swing and not pinned and states[1] != 2
    G, hv = _contact_rows(f0, F_u, states, mu_s, unloading, weight * (1.0 - s))
    u, act, na = solve_qp_kernel(H, g, G, hv)
    cond = math.sqrt(np.linalg.cond(H)) if condition else np.nan
    qddot = a0 + A_u @ u
    forces = f0 + F_u @ u
    res = M @ u - rhs
    resid = math.sqrt(np.mean(res**2)) if res.size else 0.0
    return u, qddot, forces, y, ydot, cond, resid, act, na, unloading


@njit(cache=True)
def project_kernel(q, qd, pa, rows, phi0_st, phi0_sw, g_target, tol, max_iter):
    """:func:`slippipe.model.project_to_constraints` compiled (positions by Gauss-Newton on the enforced rows, then
    the ``D``-metric velocity projection); ``g_target`` (4,) NaN keeps a row's current value."""
    q = q.copy()
    qd = qd.copy()
    k = rows.shape[0]
    g0, _, _ = _mk.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
    target = g0.copy()
    target[1] = 0.0
    target[3] = 0.0
    for i in range(4):
        if not math.isnan(g_target[i]):
            target[i] = g_target[i]
    r = np.empty(k)
    K = np.empty((k, 9))
    for _ in range(max_iter):
        g, E, _ = _mk.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
        for i in range(k):
            r[i] = g[rows[i]] - target[rows[i]]
        if np.max(np.abs(r)) <= tol:
            break
        for i in range(k):
            K[i] = E[rows[i]]
        KT = np.ascontiguousarray(K.T)
        q -= KT @ np.linalg.solve(K @ KT, r)
    D, _, _ = _mk.dhg(q, qd, pa)
    _, E, _ = _mk.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
    for i in range(k):
        K[i] = E[rows[i]]
    DinvKt = np.linalg.solve(D, np.ascontiguousarray(K.T))
    qd = qd - DinvKt @ np.linalg.solve(K @ DinvKt, K @ qd)
    return q, qd


@njit(cache=True)
def rk4_qp(t, x, h, qddot0, t_new, pa, prow, phi0_st, phi0_sw, g_target, offset, rows, Cf, time_param, c, H0, p0, p1,
           p2, theta_plus, dtheta, kp, kd, wy, wu, damping, states, mu_s, weight, unload_swing, s_tab, F_tab,
           force_weight):
    """One classical Runge-Kutta step of the ``law="qp"`` closed loop re-projected on the contact rows ``prow``
    (``_PhaseRun.rk4`` and ``project`` with both feet on the floor); ``qddot0``: the accelerations at ``(t, x)``.

    Returns the new state (18,), its phase variable at the time ``t_new`` and :func:`qp_law` there (with the
    condition number), the controller's sample of the new state.
    """
    # the stages call qp_law from this one loop (no helper between): every numba function that calls qp_law
    # compiles the whole linked module again, which was most of the first compilation's cost
    ks = np.empty((4, 18))
    ks[0, :9] = x[9:]
    ks[0, 9:] = qddot0
    for j in range(1, 4):
        tj = t + h if j == 3 else t + h / 2
        xj = x + h * ks[2] if j == 3 else x + h / 2 * ks[j - 1]
        qj = np.ascontiguousarray(xj[:9])
        qdj = np.ascontiguousarray(xj[9:])
        thj = tj + offset if time_param else c @ qj[:7]
        oj = qp_law(qj, qdj, pa, rows, Cf, thj, time_param, c, H0, p0, p1, p2, theta_plus, dtheta, kp, kd, wy, wu,
                    damping, states, mu_s, weight, unload_swing, s_tab, F_tab, force_weight, False)
        ks[j, :9] = qdj
        ks[j, 9:] = oj[1]
    xn = x + h / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    q, qd = project_kernel(np.ascontiguousarray(xn[:9]), np.ascontiguousarray(xn[9:]), pa, prow, phi0_st, phi0_sw,
                           g_target, 1e-11, 20)
    out = np.empty(18)
    out[:9] = q
    out[9:] = qd
    theta = t_new + offset if time_param else c @ q[:7]
    sample = qp_law(q, qd, pa, rows, Cf, theta, time_param, c, H0, p0, p1, p2, theta_plus, dtheta, kp, kd, wy, wu,
                    damping, states, mu_s, weight, unload_swing, s_tab, F_tab, force_weight, True)
    return out, theta, sample
