"""Symbolic derivation (sympy) of the biped dynamics in absolute coordinates: the test oracle.

Run offline: ``python -m slippipe.model.derive``. It derives, from the point
definitions of ``docs/model.md`` §1.3 only (no code shared with the numeric
kernels), the kinetic and potential energy of the 7 bodies in the absolute
coordinates ``z = [x_o, y_o, beta_SS, beta_ST, beta_HAT, beta_WT, beta_WS,
beta_WF, beta_SF]`` and

- ``D_z = d^2 T / d zdot^2`` (Hessian of the kinetic energy),
- ``h_z = C_z zdot`` by Christoffel symbols
  (``h_i = sum_jk (dD_ij/dz_k - 1/2 dD_jk/dz_i) zdot_j zdot_k``),
- ``G_z = dV/dz``,

with every parameter symbolic. It writes plain-Python code (``math`` only) to
``slippipe/model/_generated/absolute_oracle.py``, stamped with the sympy
version, the SHA-256 of this file and of the parameter list; a test fails
when the stamp does not match (stale code). The extended-model terms follow
from the constant map ``z = P q_e + z0``: ``D_e = P^T D_z P``,
``C_e qdot_e = P^T h_z``, ``G_e = P^T G_z`` (the foot radius ``R`` enters only
through ``P``).

Nothing in the library imports this module or sympy at run time.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

__all__ = ["ORACLE_PARAMS", "derive_absolute", "generate_source", "write_generated", "source_sha256"]

#: Symbol names of the oracle's parameter vector, in order.
ORACLE_PARAMS = (
    "m_hat", "m_thigh", "m_shank", "m_foot",
    "l_thigh", "l_shank", "d_thigh", "d_shank", "d_hat",
    "f_x", "f_y", "c_x", "c_y",
    "I_hat", "I_thigh", "I_shank", "I_foot", "g",
)

GENERATED_PATH = Path(__file__).resolve().parent / "_generated" / "absolute_oracle.py"


def source_sha256() -> str:
    """SHA-256 of this file's text (the derivation's definition)."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def params_sha256() -> str:
    """SHA-256 of the parameter name list."""
    return hashlib.sha256(",".join(ORACLE_PARAMS).encode()).hexdigest()


def derive_absolute():
    """Derive D_z (9, 9), h_z (9,), G_z (9,) symbolically.

    Returns
    -------
    D, h, G : sympy Matrix
        Mass matrix, Coriolis/centrifugal vector and gravity vector in the
        absolute coordinates ``z``.
    z, zd : list of Symbol
        Coordinates ``[x_o, y_o, b0..b6]`` and rates.
    params : list of Symbol
        In :data:`ORACLE_PARAMS` order.
    """
    import sympy as sp

    x_o, y_o = sp.symbols("x_o y_o", real=True)
    b = sp.symbols("b0:7", real=True)
    xd_o, yd_o = sp.symbols("xd_o yd_o", real=True)
    bd = sp.symbols("bd0:7", real=True)
    params = sp.symbols(" ".join(ORACLE_PARAMS), real=True)
    (m_hat, m_t, m_s, m_f, l_t, l_s, d_t, d_s, d_h, f_x, f_y, c_x, c_y, I_hat, I_t, I_s, I_f, g) = params
    SS, ST, HAT, WT, WS, WF, SF = range(7)

    def rot(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])

    def e(a):  # body "up" axis
        return sp.Matrix([-sp.sin(a), sp.cos(a)])

    c = sp.Matrix([c_x, c_y])
    f = sp.Matrix([f_x, f_y])
    O = sp.Matrix([x_o, y_o])
    # docs/model.md §1.3, point by point
    A_s = O - rot(b[SF]) * c
    K_s = A_s + l_s * e(b[SS])
    H = K_s + l_t * e(b[ST])
    K_w = H - l_t * e(b[WT])
    A_w = K_w - l_s * e(b[WS])
    bodies = [
        (m_s, I_s, SS, K_s - d_s * e(b[SS])),
        (m_t, I_t, ST, H - d_t * e(b[ST])),
        (m_hat, I_hat, HAT, H + d_h * e(b[HAT])),
        (m_t, I_t, WT, H - d_t * e(b[WT])),
        (m_s, I_s, WS, K_w - d_s * e(b[WS])),
        (m_f, I_f, WF, A_w + rot(b[WF]) * f),
        (m_f, I_f, SF, A_s + rot(b[SF]) * f),
    ]
    z = [x_o, y_o, *b]
    zd = [xd_o, yd_o, *bd]
    zd_vec = sp.Matrix(zd)
    T = sp.Integer(0)
    V = sp.Integer(0)
    for m, inertia, k, r in bodies:
        v = r.jacobian(z) * zd_vec
        T += m * (v[0] ** 2 + v[1] ** 2) / 2 + inertia * bd[k] ** 2 / 2
        V += m * g * r[1]
    T = sp.expand(T)
    n = len(z)
    D = sp.zeros(n, n)
    for i in range(n):
        dTi = sp.diff(T, zd[i])
        for j in range(i, n):
            D[i, j] = sp.diff(dTi, zd[j])
            D[j, i] = D[i, j]
    dD = [D.diff(zk) for zk in z]
    h = sp.zeros(n, 1)
    for i in range(n):
        s = sp.Integer(0)
        for j in range(n):
            for k in range(n):
                term = dD[k][i, j] - dD[i][j, k] / 2
                if term != 0:
                    s += term * zd[j] * zd[k]
        h[i] = s
    G = sp.Matrix([sp.diff(V, zi) for zi in z])
    return D, h, G, z, zd, list(params)


def generate_source() -> str:
    """Python source of the generated oracle module (deterministic for one sympy version).

    Returns
    -------
    str
    """
    import sympy as sp
    from sympy.printing.pycode import pycode

    D, h, G, z, zd, params = derive_absolute()
    n = D.shape[0]
    upper = [(i, j) for i in range(n) for j in range(i, n)]
    exprs = [D[i, j] for i, j in upper] + list(h) + list(G)
    subexprs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), order="canonical")
    lines = []
    for sym, ex in subexprs:
        lines.append(f"    {sym} = {pycode(ex, fully_qualified_modules=True)}")
    body = "\n".join(lines)
    out = []
    for (i, j), ex in zip(upper, reduced[: len(upper)]):
        code = pycode(ex, fully_qualified_modules=True)
        out.append(f"    D[{i}][{j}] = {code}")
        if i != j:
            out.append(f"    D[{j}][{i}] = D[{i}][{j}]")
    for i, ex in enumerate(reduced[len(upper): len(upper) + n]):
        out.append(f"    h[{i}] = {pycode(ex, fully_qualified_modules=True)}")
    for i, ex in enumerate(reduced[len(upper) + n:]):
        out.append(f"    G[{i}] = {pycode(ex, fully_qualified_modules=True)}")
    unpack_z = ", ".join(str(s) for s in z[2:])
    unpack_zd = ", ".join(str(s) for s in zd)
    unpack_p = ", ".join(str(s) for s in params)
    header = f'''"""GENERATED by ``python -m slippipe.model.derive``; do not edit.

Biped dynamics in absolute coordinates z = [x_o, y_o, beta_0..beta_6]
(SS, ST, HAT, WT, WS, WF, SF): D_z (9x9), h_z = C_z zdot (9,), G_z (9,).
Used only as a test oracle; pure Python (math), no sympy.
"""

import math

SYMPY_VERSION = "{sp.__version__}"
DERIVE_SHA256 = "{source_sha256()}"
PARAMS_SHA256 = "{params_sha256()}"
PARAMS = {tuple(str(s) for s in params)!r}


def evaluate(beta, zdot, params):
    """Return (D, h, G) as nested lists for beta (7,), zdot (9,), params (len(PARAMS),)."""
    {unpack_z}, = beta
    {unpack_zd}, = zdot
    {unpack_p}, = params
    D = [[0.0] * 9 for _ in range(9)]
    h = [0.0] * 9
    G = [0.0] * 9
'''
    return header + body + "\n" + "\n".join(out) + "\n    return D, h, G\n"


def write_generated(path: Path = GENERATED_PATH) -> Path:
    """Regenerate the oracle module.

    Parameters
    ----------
    path : pathlib.Path, default GENERATED_PATH
        Output file (``slippipe/model/_generated/absolute_oracle.py``).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    init = path.parent / "__init__.py"
    if not init.exists():
        init.write_text('"""Code generated by slippipe.model.derive (test oracle only)."""\n')
    path.write_text(generate_source())
    return path


if __name__ == "__main__":  # pragma: no cover - offline tool
    written = write_generated()
    sys.stdout.write(f"wrote {written}\n")
