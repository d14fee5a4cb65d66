"""Compiled (numba) loops of the hzd stage: the zero-dynamics tables' model terms, the double stance's torque law."""

from __future__ import annotations

import numpy as np
from numba import njit

from slippipe.model import fast as _mk  # the model's compiled kernels


@njit(cache=True)
def model_rows(qs, dqs, pa, slip):
    """Rows ``D[0]``, ``D[7]``, ``D[8]``, ``G[0]`` and ``dT/dq1`` of the extended model on a grid.

    One compiled loop for both tables (:mod:`.nonslip` and :mod:`.slip`), so the model's kernels are
    linked into one function only (each numba function that calls them compiles them again).

    Parameters
    ----------
    qs, dqs : ndarray, shape (n, 7)
        ``q_a(theta)`` (rad) and ``q_a'(theta)`` (rad per rad of theta) at the grid points.
    pa : ndarray
        ``BipedParams.array``.
    slip : bool
        Also ``dT/dq1`` at ``qdot = q' + e_x`` and at ``qdot = e_x`` (``e_x`` the unit rate of ``x_s``).

    Returns
    -------
    D0, D7, D8 : ndarray, shape (n, 9)
        The mass matrix rows at ``q = (q_a, 0, 0)``.
    G0 : ndarray, shape (n,)
        Gravity torque on q1, N*m.
    f_w, f_wx, f_x : ndarray, shape (n,)
        ``dT/dq1`` (J/rad) at ``qdot = q'``, ``q' + e_x`` and ``e_x`` (the last two zero without ``slip``).
        The same kernels as :func:`slippipe.model.dynamics_vectors` (at ``qdot = 0``) and
        :func:`slippipe.model.kinetic_energy_gradient`, so the same numbers.
    """
    n = qs.shape[0]
    D0 = np.empty((n, 9))
    D7 = np.empty((n, 9))
    D8 = np.empty((n, 9))
    G0 = np.empty(n)
    f_w = np.zeros(n)
    f_wx = np.zeros(n)
    f_x = np.zeros(n)
    zero = np.zeros(9)
    ex = np.zeros(9)
    ex[7] = 1.0
    q = np.zeros(9)
    qd = np.zeros(9)
    for i in range(n):
        q[:7] = qs[i]
        qd[:7] = dqs[i]
        D, _, G = _mk.dhg(q, zero, pa)
        D0[i] = D[0]
        D7[i] = D[7]
        D8[i] = D[8]
        G0[i] = G[0]
        f_w[i] = _mk.kinetic_gradient(q, qd, pa)[0]
        if slip:
            f_wx[i] = _mk.kinetic_gradient(q, qd + ex, pa)[0]
            f_x[i] = _mk.kinetic_gradient(q, ex, pa)[0]
    return D0, D7, D8, G0, f_w, f_wx, f_x


def zero_dynamics_rows(qs, dqs, pa):
    """Rows ``D[0, :7]``, ``D[7, :7]``, ``D[8, :7]``, ``dT/dq1`` and ``G[0]`` of the extended model on a grid.

    Parameters
    ----------
    qs, dqs : ndarray, shape (n, 7)
        ``q_a(theta)`` (rad) and ``q_a'(theta)`` (rad per rad of theta) at the grid points.
    pa : ndarray
        ``BipedParams.array``.

    Returns
    -------
    D0, D7, D8 : ndarray, shape (n, 7)
    dT1, G0 : ndarray, shape (n,)
        ``dT/dq1`` at ``qdot = q'`` (J/rad per (rad/s)^2) and the gravity torque on q1 (N*m), from
        :func:`model_rows`.
    """
    D0, D7, D8, G0, f_w, _, _ = model_rows(np.ascontiguousarray(qs, dtype=float),
                                           np.ascontiguousarray(dqs, dtype=float),
                                           np.ascontiguousarray(pa, dtype=float), False)
    return (np.ascontiguousarray(D0[:, :7]), np.ascontiguousarray(D7[:, :7]), np.ascontiguousarray(D8[:, :7]),
            f_w, G0)


# -- the double stance's torque law (slippipe.hzd.double_stance._KernelQP) ------------------------------------------
# Plain loops only: no numpy.linalg, no matrix products, no calls into other modules' kernels. A numba function
# links and optimises again the code of every compiled function it calls (LAPACK wrappers, the model's kernels, the
# compiled qp law of slippipe.control._qp_kernel), and the first compilation of the qp law's QP and problem cost
# about 40 s of CPU (solve_qp_kernel 23 s); these compile in about 12 s of CPU (measured with the model's kernels
# cached), once: numba caches them. The same operations as the numpy law (PhaseController.evaluate,
# controllers.solve_qp up to its rare fallback, which the numpy law then runs), the same numbers up to rounding
# (tests/test_hzd_ds_loop.py).

#: Largest accepted condition number of an active set's Schur complement (as in ``controllers.solve_qp``).
_KKT_MAX_CONDITION = 1e12


@njit(cache=True)
def _lu_solve(A, B):
    """``X`` with ``A X = B`` (``A`` (n, n), ``B`` (n, r)) by Gaussian elimination with partial pivoting (what
    LAPACK's ``gesv`` does, unblocked); ``(X, ok)``, ``ok`` False where a pivot is zero or not finite."""
    n, r = A.shape[0], B.shape[1]
    M = A.copy()
    X = B.copy()
    for k in range(n):
        p = k
        best = abs(M[k, k])
        for i in range(k + 1, n):
            v = abs(M[i, k])
            if v > best:
                best, p = v, i
        if not (best > 0.0 and best < np.inf):
            return X, False
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            for j in range(r):
                X[k, j], X[p, j] = X[p, j], X[k, j]
        piv = M[k, k]
        for i in range(k + 1, n):
            f = M[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
                for j in range(r):
                    X[i, j] -= f * X[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(r):
            acc = X[k, j]
            for i in range(k + 1, n):
                acc -= M[k, i] * X[i, j]
            X[k, j] = acc / M[k, k]
    return X, True


@njit(cache=True)
def _sym_eig_range(S):
    """Least and largest eigenvalue of the symmetric part of the small square ``S`` (cyclic Jacobi rotations)."""
    n = S.shape[0]
    A = 0.5 * (S + S.T)
    for _ in range(60):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += A[i, i] * A[i, i]
            for j in range(i + 1, n):
                off += A[i, j] * A[i, j]
        if not off > 1e-34 * diag:
            break
        for p in range(n - 1):
            for r in range(p + 1, n):
                apr = A[p, r]
                if apr == 0.0:
                    continue
                tau = (A[r, r] - A[p, p]) / (2.0 * apr)
                t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + np.sqrt(1.0 + tau * tau))
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = t * c
                for k in range(n):
                    akp, akr = A[k, p], A[k, r]
                    A[k, p] = c * akp - sn * akr
                    A[k, r] = sn * akp + c * akr
                for k in range(n):
                    apk, ark = A[p, k], A[r, k]
                    A[p, k] = c * apk - sn * ark
                    A[r, k] = sn * apk + c * ark
    lo, hi = np.inf, -np.inf
    for i in range(n):
        lo = min(lo, A[i, i])
        hi = max(hi, A[i, i])
    return lo, hi


@njit(cache=True)
def _kkt(G, h, Hi_g, Hi_Gt, act, na):
    """KKT point of the active set ``act[:na]``: ``(ok, u, lambda)`` (``ok`` False: a near-singular set)."""
    n = Hi_g.shape[0]
    if na == 0:
        return True, -Hi_g, np.zeros(0)
    S = np.zeros((na, na))
    rhs = np.zeros((na, 1))
    for i in range(na):
        gi = act[i]
        acc = 0.0
        for c in range(n):
            acc += G[gi, c] * Hi_g[c]
        rhs[i, 0] = -(h[gi] + acc)
        for j in range(na):
            acc = 0.0
            for c in range(n):
                acc += G[gi, c] * Hi_Gt[c, act[j]]
            S[i, j] = acc
    if na == 1:
        if S[0, 0] == 0.0:
            return False, Hi_g, np.zeros(0)
    else:
        lo, hi = _sym_eig_range(S)
        if not (lo > 0.0 and hi <= _KKT_MAX_CONDITION * lo):
            return False, Hi_g, np.zeros(0)
    X, ok = _lu_solve(S, rhs)
    if not ok:
        return False, Hi_g, np.zeros(0)
    lam = X[:, 0].copy()
    u = np.empty(n)
    for c in range(n):
        acc = Hi_g[c]
        for i in range(na):
            acc += Hi_Gt[c, act[i]] * lam[i]
        u[c] = -acc
    return True, u, lam


@njit(cache=True)
def _max_violation(G, h, u, act, na):
    """``(j, G_j u - h_j)`` of the most violated constraint not in ``act[:na]`` (the first of equals; ``(0, -inf)``
    where every constraint is active), as ``argmax`` of ``G u - h`` with the active rows at ``-inf``."""
    m, n = G.shape
    best, jbest = -np.inf, 0
    for j in range(m):
        active = False
        for i in range(na):
            if act[i] == j:
                active = True
        if active:
            continue
        acc = 0.0
        for c in range(n):
            acc += G[j, c] * u[c]
        v = acc - h[j]
        if v > best:
            best, jbest = v, j
    return jbest, best


@njit(cache=True)
def _qp(H, g, G, h, tol=1e-9, max_iter=30):
    """:func:`slippipe.control.controllers.solve_qp` (``min 1/2 u^T H u + g^T u`` subject to ``G u <= h``) up to its
    fallback: the dual active-set iterations from the unconstrained minimum. ``(u, ok)``; ``ok`` False where ``H``
    is singular or the iterations do not settle (an active set near-singular, ``max_iter`` reached), where
    ``solve_qp`` would try every active set: the caller then takes the numpy law, whose ``solve_qp`` does."""
    n, m = H.shape[0], G.shape[0]
    B = np.empty((n, 1 + m))
    for c in range(n):
        B[c, 0] = g[c]
        for j in range(m):
            B[c, 1 + j] = G[j, c]
    X, ok = _lu_solve(H, B)
    if not ok:
        return np.full(n, np.nan), False
    Hi_g = X[:, 0].copy()
    Hi_Gt = X[:, 1:].copy()
    u = -Hi_g
    if m == 0:
        return u, True
    scale = 1.0
    for j in range(m):
        scale = max(scale, abs(h[j]))
        acc = 0.0
        for c in range(n):
            acc += G[j, c] * u[c]
        scale = max(scale, abs(acc))
    eps = tol * scale
    act = np.zeros(m + 1, dtype=np.int64)
    trial = np.zeros(m + 1, dtype=np.int64)
    na = 0
    settled = False
    for _ in range(max_iter):
        j, vj = _max_violation(G, h, u, act, na)
        if vj <= eps:
            settled = True
            break
        trial[:na] = act[:na]
        trial[na] = j
        nt = na + 1
        ok = True
        uu = u
        while True:
            ok, uu, lam = _kkt(G, h, Hi_g, Hi_Gt, trial, nt)
            if not ok:
                break
            if lam.size == 0:
                break
            kmin = 0
            for i in range(1, lam.size):
                if lam[i] < lam[kmin]:
                    kmin = i
            if lam[kmin] >= -eps:
                break
            for i in range(kmin, nt - 1):
                trial[i] = trial[i + 1]
            nt -= 1
        if not ok:
            break
        act[:nt] = trial[:nt]
        na = nt
        u = uu
    return u, settled


@njit(cache=True)
def _interp(x, xp, fp):
    """``numpy.interp(x, xp, fp)`` for increasing ``xp`` (clamped at its ends; NaN where ``fp`` is)."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    i = 0
    while xp[i + 1] <= x:
        i += 1
    slope = (fp[i + 1] - fp[i]) / (xp[i + 1] - xp[i])
    return slope * (x - xp[i]) + fp[i]


@njit(cache=True)
def ds_qp_law(D, hq, Gv, E, edq, q, qd, theta, Cf, H0, p0, p1, p2, theta_plus, dtheta, kp, kd, wy, wu, damping,
              mu_s, weight, unload_swing, s_tab, F_tab, force_weight):
    """The double stance's ``law="qp"`` controller at ``(q, qd)`` (both feet sticking, time-parametrized path):
    :meth:`slippipe.control.controllers.PhaseController.evaluate` from the model's terms.

    Parameters
    ----------
    D, hq, Gv : ndarray
        :func:`slippipe.model.fast.dhg` at ``(q, qd)`` (9, 9), (9,), (9,).
    E, edq : ndarray
        :func:`slippipe.model.fast.contact_terms_kernel` at ``(q, qd)`` (4, 9), (4,).
    q, qd : ndarray, shape (9,)
    theta : float
        The path's time, s.
    Cf : ndarray, shape (4, 4)
        Force basis of the mode (both feet sticking: every row of ``E`` enforced).
    H0, p0, p1, p2, theta_plus, dtheta
        The path (:class:`slippipe.control.constraints.VirtualConstraint`: ``H0`` (k, 7) and the power-basis
        coefficients of ``h``, ``dh``, ``ddh``).
    kp, kd, wy, wu, damping, mu_s, weight, unload_swing, force_weight
        The controller's gains, output weights (k,), torque weights (6,), regularization, static friction, body
        weight (N), trailing-load cap, force weight.
    s_tab, F_tab : ndarray, shape (N,), (N, 4)
        The pinned forces' table (N = 0: none; NaN columns are not pinned).

    Returns
    -------
    status : int
        0: solved; 1: ``q``, ``qd`` or a term not finite, or a solve met a singular matrix (the caller takes the
        numpy law); 2: the contact constraints admit no torques (``u`` NaN).
    u (6,), qddot (9,), forces (4,), H (6, 6)
        Torques, accelerations, contact forces and the QP's Hessian.
    trace : float
        ``trace(H)`` (the caller's bound on its condition number).
    """
    nan6 = np.full(6, np.nan)
    for i in range(9):
        if not (np.isfinite(q[i]) and np.isfinite(qd[i])):
            return 1, nan6, np.full(9, np.nan), np.full(4, np.nan), np.zeros((6, 6)), np.nan
    nc = Cf.shape[1]
    N = 9 + nc
    K = np.zeros((N, N))
    R = np.zeros((N, 7))
    for i in range(9):
        for j in range(9):
            K[i, j] = D[i, j]
        for j in range(nc):
            acc = 0.0
            for r in range(4):
                acc += E[r, i] * Cf[r, j]
            K[i, 9 + j] = -acc
        R[i, 0] = -hq[i] - Gv[i]
    for r in range(nc):
        for j in range(9):
            K[9 + r, j] = E[r, j]
        R[9 + r, 0] = -edq[r]
    for j in range(6):
        R[1 + j, 1 + j] = 1.0
    sol, ok = _lu_solve(K, R)
    if not ok:
        return 1, nan6, np.full(9, np.nan), np.full(4, np.nan), np.zeros((6, 6)), np.nan
    a0 = sol[:9, 0].copy()
    A_u = sol[:9, 1:].copy()
    f0 = np.zeros(4)
    F_u = np.zeros((4, 6))
    for r in range(4):
        for j in range(nc):
            f0[r] += Cf[r, j] * sol[9 + j, 0]
            for c in range(6):
                F_u[r, c] += Cf[r, j] * sol[9 + j, 1 + c]
    # outputs y = H0 q - h(theta), ydot = H0 qd - h'(theta), b = -h''(theta) (linear continuation outside [0, 1])
    k = H0.shape[0]
    s = (theta - theta_plus) / dtheta
    clamp = s < 0.0 or s > 1.0
    s_ev = min(max(s, 0.0), 1.0) if clamp else s
    if clamp:
        s_ev = (theta_plus + s_ev * dtheta - theta_plus) / dtheta
    hv = np.zeros(k)
    dh = np.zeros(k)
    ddh = np.zeros(k)
    for i in range(p0.shape[1]):
        pw = s_ev**i
        for r in range(k):
            hv[r] += p0[r, i] * pw
            if i < p1.shape[1]:
                dh[r] += p1[r, i] * pw
            if i < p2.shape[1]:
                ddh[r] += p2[r, i] * pw
    if clamp:
        for r in range(k):
            hv[r] = hv[r] + dh[r] * (s - min(max(s, 0.0), 1.0)) * dtheta
            ddh[r] = 0.0
    M = np.zeros((k, 6))
    rhs = np.zeros(k)
    for r in range(k):
        y = -hv[r]
        ydot = -dh[r]
        ja0 = 0.0
        for c in range(7):
            y += H0[r, c] * q[c]
            ydot += H0[r, c] * qd[c]
            ja0 += H0[r, c] * a0[c]
        for j in range(6):
            acc = 0.0
            for c in range(7):
                acc += H0[r, c] * A_u[c, j]
            M[r, j] = acc
        rhs[r] = (-kp * y - kd * ydot) - ja0 + ddh[r]
    H = np.zeros((6, 6))
    g = np.zeros(6)
    d2 = damping**2
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for r in range(k):
                acc += M[r, i] * M[r, j] * wy[r]
            H[i, j] = acc
        H[i, i] += d2 * wu[i]
        acc = 0.0
        for r in range(k):
            acc += M[r, i] * wy[r] * rhs[r]
        g[i] = -acc
    sn = min(max((theta - theta_plus) / dtheta, 0.0), 1.0)
    pinned = False
    if s_tab.shape[0] > 0:
        fsc = force_weight / weight
        for j in range(4):
            tj = _interp(sn, s_tab, F_tab[:, j])
            if np.isfinite(tj):
                pinned = True
                for a in range(6):
                    fa = F_u[j, a] * fsc
                    for b in range(6):
                        H[a, b] += fa * (F_u[j, b] * fsc)
                    g[a] += fa * ((f0[j] - tj) * fsc)
    unloading = unload_swing and not pinned
    m = 5 if unloading else 4
    G = np.zeros((m, 6))
    hh = np.zeros(m)
    row = 0
    for foot in range(2):
        ix, iy = 2 * foot, 2 * foot + 1
        for sgn in (1.0, -1.0):
            for c in range(6):
                G[row, c] = sgn * F_u[ix, c] - mu_s * F_u[iy, c]
            hh[row] = -(sgn * f0[ix] - mu_s * f0[iy])
            row += 1
    if unloading:
        for c in range(6):
            G[4, c] = F_u[3, c]
        hh[4] = weight * (1.0 - sn) - f0[3]
    trace = 0.0
    for i in range(6):
        trace += H[i, i]
    u, ok = _qp(H, g, G, hh)
    if not ok:
        return 1, nan6, np.full(9, np.nan), np.full(4, np.nan), H, trace
    for c in range(6):
        if not np.isfinite(u[c]):
            return 2, u, np.full(9, np.nan), np.full(4, np.nan), H, trace
    qddot = a0.copy()
    forces = f0.copy()
    for c in range(6):
        uc = u[c]
        for i in range(9):
            qddot[i] += A_u[i, c] * uc
        for r in range(4):
            forces[r] += F_u[r, c] * uc
    return 0, u, qddot, forces, H, trace


@njit(cache=True)
def ds_position_step(q, g, E, target, tol):
    """One Gauss-Newton step of :func:`slippipe.model.project_to_constraints` with both feet sticking (every row of
    ``g`` (4,) enforced, to ``target``): True where ``max |g - target| <= tol`` (``q`` unchanged), else ``q`` (9,) moved
    by ``-E^T (E E^T)^-1 (g - target)`` in place and False. Raises ``ZeroDivisionError`` on a singular ``E E^T``."""
    r = np.empty((4, 1))
    converged = True
    for i in range(4):
        r[i, 0] = g[i] - target[i]
        if not abs(r[i, 0]) <= tol:   # NaN is not converged (numpy.max propagates it)
            converged = False
    if converged:
        return True
    EEt = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for c in range(9):
                acc += E[i, c] * E[j, c]
            EEt[i, j] = acc
    X, ok = _lu_solve(EEt, r)
    if not ok:
        raise ZeroDivisionError("singular contact Jacobian")
    for c in range(9):
        acc = 0.0
        for i in range(4):
            acc += E[i, c] * X[i, 0]
        q[c] -= acc
    return False


@njit(cache=True)
def ds_velocity_projection(D, E, qd):
    """The velocity projection of :func:`slippipe.model.project_to_constraints` with both feet sticking:
    ``qd - D^-1 E^T (E D^-1 E^T)^-1 E qd`` (9,). Raises ``ZeroDivisionError`` on a singular matrix."""
    Et = np.ascontiguousarray(E.T)
    DinvEt, ok = _lu_solve(D, Et)
    if not ok:
        raise ZeroDivisionError("singular mass matrix")
    S = np.zeros((4, 4))
    v = np.zeros((4, 1))
    for i in range(4):
        acc = 0.0
        for c in range(9):
            acc += E[i, c] * qd[c]
        v[i, 0] = acc
        for j in range(4):
            acc = 0.0
            for c in range(9):
                acc += E[i, c] * DinvEt[c, j]
            S[i, j] = acc
    X, ok = _lu_solve(S, v)
    if not ok:
        raise ZeroDivisionError("singular contact matrix")
    out = qd.copy()
    for c in range(9):
        acc = 0.0
        for i in range(4):
            acc += DinvEt[c, i] * X[i, 0]
        out[c] -= acc
    return out
