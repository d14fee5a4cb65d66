"""Compiled (numba) kernels of the 9-DOF biped: D, C, G, contact Jacobians, solves.

Private module: the public wrappers live in :mod:`.dynamics`, :mod:`.kinematics`
and :mod:`.contact`. Every kernel takes the parameter vector
``p = BipedParams.array`` (runtime values, so parameters can be fitted).

Formulation (``docs/model.md`` §2.1, "absolute-angle structure"). With the
absolute angles ``beta = A q_a`` and the stance circle centre
``O = (x_s - R (beta_SF - phi0), y_s + R)``, every body centre of mass is
``r_i = O + sum_j Rot(beta_j) w_ij`` with constant vectors ``w_ij``. In the
coordinates ``z = [x_o, y_o, beta] = P q_e + z0`` (``P`` constant):

- ``D_z[O, O] = M I``, ``D_z[O, beta_j] = Rot(beta_j) S mw_j``,
  ``D_z[beta_j, beta_k] = cos(b_k - b_j) P_jk + sin(b_k - b_j) Q_jk + I_j delta_jk``
  with ``mw_j = sum_i m_i w_ij``, ``P_jk = sum_i m_i w_ij . w_ik``,
  ``Q_jk = sum_i m_i w_ij^T S w_ik``;
- the Jacobian-form ``C_z = sum_i m_i J_i^T Jdot_i``:
  ``C_z[O, beta_k] = -Rot(beta_k) mw_k betadot_k``,
  ``C_z[beta_j, beta_k] = betadot_k (cos(b_k - b_j) Q_jk - sin(b_k - b_j) P_jk)``;
- ``G_z[y_o] = M g``, ``G_z[beta_j] = g (Rot(beta_j) S mw_j)_y``;

and ``D = P^T D_z P``, ``C = P^T C_z P``, ``G = P^T G_z``. This ``C`` makes
``Ddot - 2 C`` skew and gives the same ``C qdot`` as the Christoffel form.

Index conventions (0-based): ``q[0..6]`` are model.md's ``q1..q7``,
``q[7] = x_s`` (model.md row 8), ``q[8] = y_s`` (row 9). Absolute angles
``beta[0..6]`` = SS, ST, HAT, WT, WS, WF, SF. Contact rows: 0 stance x,
1 stance y, 2 swing x, 3 swing y.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Parameter vector indices (must match params.PARAM_NAMES; checked by a test).
HAT_MASS, THIGH_MASS, SHANK_MASS, FOOT_MASS = 0, 1, 2, 3
HAT_COM, THIGH_COM, SHANK_COM = 4, 5, 6
THIGH_LENGTH, SHANK_LENGTH, HAT_LENGTH = 7, 8, 9
HAT_INERTIA, THIGH_INERTIA, SHANK_INERTIA, FOOT_INERTIA = 10, 11, 12, 13
FOOT_COM_X, FOOT_COM_Y = 14, 15
FOOT_RADIUS, FOOT_CENTRE_X, FOOT_CENTRE_Y = 16, 17, 18
HEEL_X, HEEL_Y, TOE_X, TOE_Y = 19, 20, 21, 22
GRAVITY = 23
N_PARAMS = 24

# Absolute angle indices.
SS, ST, HAT, WT, WS, WF, SF = 0, 1, 2, 3, 4, 5, 6

#: beta = A q_a (docs/model.md §1.2).
A_MATRIX = np.array(
    [
        [1, 0, 0, 0, 0, 0, 0],
        [1, 1, 0, 0, 0, 0, 0],
        [1, 1, -1, 0, 0, 0, 0],
        [1, 1, -1, 1, 0, 0, 0],
        [1, 1, -1, 1, -1, 0, 0],
        [1, 1, -1, 1, -1, 1, 0],
        [1, 0, 0, 0, 0, 0, 1],
    ],
    dtype=np.float64,
)


@njit(cache=True)
def body_offsets(p):
    """Constant chain vectors w[i, j] (m) of the 7 body COMs and the swing circle centre.

    Returns ``W`` (8, 7, 2): bodies 0..6 in angle order (SS, ST, HAT, WT, WS,
    WF, SF), row 7 = swing circle centre ``O_w``; ``m`` (7,) masses and
    ``inertia`` (7,) of bodies 0..6.
    """
    W = np.zeros((8, 7, 2))
    ls = p[SHANK_LENGTH]
    lt = p[THIGH_LENGTH]
    cx = p[FOOT_CENTRE_X]
    cy = p[FOOT_CENTRE_Y]
    fx = p[FOOT_COM_X]
    fy = p[FOOT_COM_Y]
    for i in range(8):
        if i != 6:
            W[i, SF, 0] = -cx  # stance ankle A_s = O - Rot(beta_SF) c
            W[i, SF, 1] = -cy
    W[0, SS, 1] = ls - p[SHANK_COM]  # stance shank COM: d_s below the knee
    for i in (1, 2, 3, 4, 5, 7):
        W[i, SS, 1] = ls  # K_s = A_s + l_s e(beta_SS)
    W[1, ST, 1] = lt - p[THIGH_COM]  # stance thigh COM: d_t below the hip
    for i in (2, 3, 4, 5, 7):
        W[i, ST, 1] = lt  # H = K_s + l_t e(beta_ST)
    W[2, HAT, 1] = p[HAT_COM]  # HAT COM = H + d_h e(beta_HAT)
    W[3, WT, 1] = -p[THIGH_COM]  # swing thigh COM = H - d_t e(beta_WT)
    for i in (4, 5, 7):
        W[i, WT, 1] = -lt  # K_w = H - l_t e(beta_WT)
    W[4, WS, 1] = -p[SHANK_COM]  # swing shank COM = K_w - d_s e(beta_WS)
    for i in (5, 7):
        W[i, WS, 1] = -ls  # A_w = K_w - l_s e(beta_WS)
    W[5, WF, 0] = fx  # swing foot COM = A_w + Rot(beta_WF) f
    W[5, WF, 1] = fy
    W[7, WF, 0] = cx  # O_w = A_w + Rot(beta_WF) c
    W[7, WF, 1] = cy
    W[6, SF, 0] = fx - cx  # stance foot COM = A_s + Rot(beta_SF) f
    W[6, SF, 1] = fy - cy
    m = np.empty(7)
    inertia = np.empty(7)
    m[SS] = m[WS] = p[SHANK_MASS]
    m[ST] = m[WT] = p[THIGH_MASS]
    m[HAT] = p[HAT_MASS]
    m[WF] = m[SF] = p[FOOT_MASS]
    inertia[SS] = inertia[WS] = p[SHANK_INERTIA]
    inertia[ST] = inertia[WT] = p[THIGH_INERTIA]
    inertia[HAT] = p[HAT_INERTIA]
    inertia[WF] = inertia[SF] = p[FOOT_INERTIA]
    return W, m, inertia


@njit(cache=True)
def mass_moments(p):
    """Dynamic constants: mw (7, 2), Pm (7, 7), Qm (7, 7), inertia (7,), total mass."""
    W, m, inertia = body_offsets(p)
    mw = np.zeros((7, 2))
    Pm = np.zeros((7, 7))
    Qm = np.zeros((7, 7))
    mtot = 0.0
    for i in range(7):
        mi = m[i]
        mtot += mi
        for j in range(7):
            wjx = W[i, j, 0]
            wjy = W[i, j, 1]
            if wjx == 0.0 and wjy == 0.0:
                continue
            mw[j, 0] += mi * wjx
            mw[j, 1] += mi * wjy
            for k in range(7):
                wkx = W[i, k, 0]
                wky = W[i, k, 1]
                Pm[j, k] += mi * (wjx * wkx + wjy * wky)
                Qm[j, k] += mi * (wjy * wkx - wjx * wky)
    return mw, Pm, Qm, inertia, mtot


@njit(cache=True)
def pullback_matrix(p):
    """P (9, 9) with z = [x_o, y_o, beta] = P q_e + z0."""
    P = np.zeros((9, 9))
    R = p[FOOT_RADIUS]
    for c in range(7):
        P[0, c] = -R * A_MATRIX[SF, c]
        for j in range(7):
            P[2 + j, c] = A_MATRIX[j, c]
    P[0, 7] = 1.0
    P[1, 8] = 1.0
    return P


@njit(cache=True)
def absolute_angles(q):
    """beta (7,) from q (>= 7 entries)."""
    b = np.empty(7)
    for j in range(7):
        s = 0.0
        for c in range(7):
            s += A_MATRIX[j, c] * q[c]
        b[j] = s
    return b


@njit(cache=True)
def _congruence(P, Mz):
    """P^T Mz P for 9x9 matrices (P sparse-ish, dense loops)."""
    T = np.zeros((9, 9))
    for i in range(9):
        for c in range(9):
            s = 0.0
            for k in range(9):
                pk = P[k, c]
                if pk != 0.0:
                    s += Mz[i, k] * pk
            T[i, c] = s
    out = np.zeros((9, 9))
    for r in range(9):
        for k in range(9):
            pk = P[k, r]
            if pk != 0.0:
                for c in range(9):
                    out[r, c] += pk * T[k, c]
    return out


@njit(cache=True)
def _pt_vec(P, v):
    out = np.zeros(9)
    for r in range(9):
        s = 0.0
        for k in range(9):
            s += P[k, r] * v[k]
        out[r] = s
    return out


@njit(cache=True)
def _z_terms(q, qd, p, want_c):
    """D_z, C_z (if want_c), h_z = C_z zdot, G_z, and P."""
    mw, Pm, Qm, inertia, mtot = mass_moments(p)
    P = pullback_matrix(p)
    g = p[GRAVITY]
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    cb = np.cos(b)
    sb = np.sin(b)
    Dz = np.zeros((9, 9))
    Cz = np.zeros((9, 9))
    hz = np.zeros(9)
    Gz = np.zeros(9)
    Dz[0, 0] = mtot
    Dz[1, 1] = mtot
    Gz[1] = mtot * g
    for j in range(7):
        # Rot(b) S mw = Rot(b) (-mw_y, mw_x)
        ax = -mw[j, 1]
        ay = mw[j, 0]
        vx = cb[j] * ax - sb[j] * ay
        vy = sb[j] * ax + cb[j] * ay
        Dz[0, 2 + j] = vx
        Dz[2 + j, 0] = vx
        Dz[1, 2 + j] = vy
        Dz[2 + j, 1] = vy
        Gz[2 + j] = g * vy
        # Rot(b) mw
        ux = cb[j] * mw[j, 0] - sb[j] * mw[j, 1]
        uy = sb[j] * mw[j, 0] + cb[j] * mw[j, 1]
        w2 = bd[j] * bd[j]
        hz[0] -= ux * w2
        hz[1] -= uy * w2
        if want_c:
            Cz[0, 2 + j] = -ux * bd[j]
            Cz[1, 2 + j] = -uy * bd[j]
    for j in range(7):
        for k in range(7):
            # cos(b_k - b_j), sin(b_k - b_j)
            cd = cb[k] * cb[j] + sb[k] * sb[j]
            sd = sb[k] * cb[j] - cb[k] * sb[j]
            Dz[2 + j, 2 + k] = cd * Pm[j, k] + sd * Qm[j, k]
            f = cd * Qm[j, k] - sd * Pm[j, k]
            hz[2 + j] += f * bd[k] * bd[k]
            if want_c:
                Cz[2 + j, 2 + k] = f * bd[k]
        Dz[2 + j, 2 + j] += inertia[j]
    return Dz, Cz, hz, Gz, P


@njit(cache=True)
def dcg(q, qd, p):
    """D (9, 9), C (9, 9), G (9,) of the extended model (docs/model.md §2.1)."""
    Dz, Cz, hz, Gz, P = _z_terms(q, qd, p, True)
    return _congruence(P, Dz), _congruence(P, Cz), _pt_vec(P, Gz)


@njit(cache=True)
def dhg(q, qd, p):
    """D (9, 9), h = C qdot (9,), G (9,) without forming C."""
    Dz, Cz, hz, Gz, P = _z_terms(q, qd, p, False)
    return _congruence(P, Dz), _pt_vec(P, hz), _pt_vec(P, Gz)


@njit(cache=True)
def kinetic_gradient(q, qd, p):
    """dT/dq_e (9,) with T = qdot^T D qdot / 2 (analytic)."""
    mw, Pm, Qm, inertia, mtot = mass_moments(p)
    P = pullback_matrix(p)
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    R = p[FOOT_RADIUS]
    oxd = qd[7] - R * bd[SF]
    oyd = qd[8]
    cb = np.cos(b)
    sb = np.sin(b)
    gz = np.zeros(9)
    for m in range(7):
        ux = cb[m] * mw[m, 0] - sb[m] * mw[m, 1]
        uy = sb[m] * mw[m, 0] + cb[m] * mw[m, 1]
        s = -(oxd * ux + oyd * uy)
        for j in range(7):
            cd = cb[m] * cb[j] + sb[m] * sb[j]  # cos(b_m - b_j)
            sd = sb[m] * cb[j] - cb[m] * sb[j]  # sin(b_m - b_j)
            s += bd[j] * (cd * Qm[j, m] - sd * Pm[j, m])
        gz[2 + m] = bd[m] * s
    return _pt_vec(P, gz)


@njit(cache=True)
def circle_centre(q, p, phi0_st):
    """Stance circle centre O (2,), m, world frame."""
    R = p[FOOT_RADIUS]
    beta_sf = q[0] + q[6]
    out = np.empty(2)
    out[0] = q[7] - R * (beta_sf - phi0_st)
    out[1] = q[8] + R
    return out


@njit(cache=True)
def com_state(q, qd, p, phi0_st):
    """Whole-body COM position (2,), velocity (2,), and total mass."""
    mw, Pm, Qm, inertia, mtot = mass_moments(p)
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    R = p[FOOT_RADIUS]
    O = circle_centre(q, p, phi0_st)
    r = np.zeros(2)
    v = np.zeros(2)
    for j in range(7):
        c = np.cos(b[j])
        s = np.sin(b[j])
        r[0] += c * mw[j, 0] - s * mw[j, 1]
        r[1] += s * mw[j, 0] + c * mw[j, 1]
        # Rot S mw betadot
        v[0] += (-c * mw[j, 1] - s * mw[j, 0]) * bd[j]
        v[1] += (-s * mw[j, 1] + c * mw[j, 0]) * bd[j]
    pos = np.empty(2)
    vel = np.empty(2)
    pos[0] = O[0] + r[0] / mtot
    pos[1] = O[1] + r[1] / mtot
    vel[0] = qd[7] - R * bd[SF] + v[0] / mtot
    vel[1] = qd[8] + v[1] / mtot
    return pos, vel, mtot


@njit(cache=True)
def com_acceleration(q, qd, qdd, p):
    """Whole-body COM acceleration (2,), m/s^2 (J_com qddot + Jdot_com qdot)."""
    mw, Pm, Qm, inertia, mtot = mass_moments(p)
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    bdd = absolute_angles(qdd)
    R = p[FOOT_RADIUS]
    a = np.zeros(2)
    for j in range(7):
        c = np.cos(b[j])
        s = np.sin(b[j])
        ux = c * mw[j, 0] - s * mw[j, 1]
        uy = s * mw[j, 0] + c * mw[j, 1]
        # d/dt(Rot S mw bd) = Rot S mw bdd - Rot mw bd^2 ; Rot S mw = (-uy, ux)
        a[0] += -uy * bdd[j] - ux * bd[j] * bd[j]
        a[1] += ux * bdd[j] - uy * bd[j] * bd[j]
    out = np.empty(2)
    out[0] = qdd[7] - R * bdd[SF] + a[0] / mtot
    out[1] = qdd[8] + a[1] / mtot
    return out


@njit(cache=True)
def potential_energy(q, p):
    """V = g sum_i m_i y_i (J), floor at y = 0."""
    mw, Pm, Qm, inertia, mtot = mass_moments(p)
    b = absolute_angles(q)
    y = mtot * (q[8] + p[FOOT_RADIUS])
    for j in range(7):
        y += np.sin(b[j]) * mw[j, 0] + np.cos(b[j]) * mw[j, 1]
    return p[GRAVITY] * y


@njit(cache=True)
def contact_terms(q, qd, p, phi0_st, phi0_sw):
    """Contact vectors g (4,), Jacobian E_all (4, 9) and Edot qdot (4,).

    Rows: stance x, stance y (g_st = q_s, E_st = [0 I2]), swing x, swing y
    (g_sw = (O_w,x + R (beta_WF - phi0_sw), O_w,y - R), E_sw = J_Ow + R [a_WF; 0]).
    """
    W, m, inertia = body_offsets(p)
    R = p[FOOT_RADIUS]
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    O = circle_centre(q, p, phi0_st)
    gvec = np.zeros(4)
    E = np.zeros((4, 9))
    edq = np.zeros(4)
    gvec[0] = q[7]
    gvec[1] = q[8]
    E[0, 7] = 1.0
    E[1, 8] = 1.0
    ox = O[0]
    oy = O[1]
    # J_O = [e_xs - R a_SF; e_ys]
    for c in range(7):
        E[2, c] = -R * A_MATRIX[SF, c] + R * A_MATRIX[WF, c]
    E[2, 7] = 1.0
    E[3, 8] = 1.0
    for j in range(7):
        wx = W[7, j, 0]
        wy = W[7, j, 1]
        if wx == 0.0 and wy == 0.0:
            continue
        c = np.cos(b[j])
        s = np.sin(b[j])
        ux = c * wx - s * wy
        uy = s * wx + c * wy
        ox += ux
        oy += uy
        # Rot S w = (-uy, ux)
        for col in range(7):
            a = A_MATRIX[j, col]
            if a != 0.0:
                E[2, col] += -uy * a
                E[3, col] += ux * a
        w2 = bd[j] * bd[j]
        edq[2] -= ux * w2
        edq[3] -= uy * w2
    gvec[2] = ox + R * (b[WF] - phi0_sw)
    gvec[3] = oy - R
    return gvec, E, edq


@njit(cache=True)
def _cholesky_solve(A, rhs):
    n = A.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def single_stance_rhs(x, u, p):
    """S1 right-hand side (14,) of x = [q_a, qdot_a] (paper Eq. 1, 7-DOF slice)."""
    q = np.zeros(9)
    qd = np.zeros(9)
    for i in range(7):
        q[i] = x[i]
        qd[i] = x[7 + i]
    D, h, G = dhg(q, qd, p)
    Ds = np.empty((7, 7))
    rhs = np.empty(7)
    for i in range(7):
        for j in range(7):
            Ds[i, j] = D[i, j]
        rhs[i] = -h[i] - G[i]
    for k in range(6):
        rhs[1 + k] += u[k]
    qdd = _cholesky_solve(Ds, rhs)
    out = np.empty(14)
    for i in range(7):
        out[i] = x[7 + i]
        out[7 + i] = qdd[i]
    return out


@njit(cache=True)
def kkt_solve(D, dyn_rhs, E, edq, rows, Cf, vel_target):
    """Bordered solve [[D, -E^T Cf], [E[rows], 0]] [x; lam] = [dyn_rhs; vel_target - edq[rows]].

    With ``dyn_rhs = B u - C qdot - G`` and ``vel_target = 0`` this is the
    contact-mode dynamics (docs/model.md §2.3); with ``dyn_rhs = D qdot^- + M``,
    ``edq = 0`` and ``vel_target`` the post-impact row velocities it is the
    impact map (§2.5).
    """
    k = rows.shape[0]
    n = 9 + k
    K = np.zeros((n, n))
    r = np.zeros(n)
    for i in range(9):
        for j in range(9):
            K[i, j] = D[i, j]
        r[i] = dyn_rhs[i]
        for c in range(k):
            s = 0.0
            for row in range(4):
                s += E[row, i] * Cf[row, c]
            K[i, 9 + c] = -s
    for a in range(k):
        for j in range(9):
            K[9 + a, j] = E[rows[a], j]
        r[9 + a] = vel_target[a] - edq[rows[a]]
    sol = np.linalg.solve(K, r)
    return sol[:9].copy(), sol[9:].copy()


@njit(cache=True)
def contact_rhs(x, u, p, rows, Cf):
    """Right-hand side (18,) of x = [q_e, qdot_e] in a contact mode (Eq. 3, 5, 12)."""
    q = x[:9].copy()
    qd = x[9:].copy()
    D, h, G = dhg(q, qd, p)
    gvec, E, edq = contact_terms(q, qd, p, 0.0, 0.0)
    dyn = -h - G
    for k in range(6):
        dyn[1 + k] += u[k]
    qdd, lam = kkt_solve(D, dyn, E, edq, rows, Cf, np.zeros(rows.shape[0]))
    out = np.empty(18)
    out[:9] = qd
    out[9:] = qdd
    return out


@njit(cache=True)
def body_states(q, qd, p, phi0_st):
    """Positions r (8, 2) and velocities v (8, 2) of the 7 body COMs and the swing circle centre.

    Also returns the absolute angular rates (7,), masses (7,) and inertias (7,).
    """
    W, m, inertia = body_offsets(p)
    b = absolute_angles(q)
    bd = absolute_angles(qd)
    R = p[FOOT_RADIUS]
    O = circle_centre(q, p, phi0_st)
    odx = qd[7] - R * bd[SF]
    ody = qd[8]
    r = np.zeros((8, 2))
    v = np.zeros((8, 2))
    cb = np.cos(b)
    sb = np.sin(b)
    for i in range(8):
        r[i, 0] = O[0]
        r[i, 1] = O[1]
        v[i, 0] = odx
        v[i, 1] = ody
        for j in range(7):
            wx = W[i, j, 0]
            wy = W[i, j, 1]
            if wx == 0.0 and wy == 0.0:
                continue
            ux = cb[j] * wx - sb[j] * wy
            uy = sb[j] * wx + cb[j] * wy
            r[i, 0] += ux
            r[i, 1] += uy
            v[i, 0] -= uy * bd[j]
            v[i, 1] += ux * bd[j]
    return r, v, bd, m, inertia


@njit(cache=True)
def angular_momentum(q, qd, p, phi0_st, px, py):
    """Angular momentum (kg*m^2/s, +z) of the whole body about the world point (px, py)."""
    r, v, bd, m, inertia = body_states(q, qd, p, phi0_st)
    H = 0.0
    for i in range(7):
        H += m[i] * ((r[i, 0] - px) * v[i, 1] - (r[i, 1] - py) * v[i, 0]) + inertia[i] * bd[i]
    return H
