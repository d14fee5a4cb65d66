"""Compiled derivatives of the bootstrap's count-weighted circle cost (numba), for resamples of many steps."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: numba's numpy error model: a float division is the plain IEEE one, without the zero-divisor check and
#: branch that the Python model adds to each (~12 % of the kernel's time on the public ingest). No divisor
#: here can be zero (``d >= 1e-12``, ``f_scale > 0``, ``1 + z >= 1``, ``z > 1`` in huber's branch), so the
#: numbers are the same bit for bit.
_JIT = dict(cache=True, error_model="numpy")

#: Codes of the robust losses in the kernel (the names of :data:`slippipe.methods.circlefit.fit._LOSS_RHO`).
LOSS_CODES = {"linear": 0, "soft_l1": 1, "huber": 2, "cauchy": 3, "arctan": 4}


@njit(**_JIT)
def _loss(code: int, z: float):
    """(rho(z), rho'(z), rho''(z)) of scipy's robust loss `code` (the formulas of ``fit._LOSS_*``)."""
    if code == 0:
        return z, 1.0, 0.0
    if code == 1:
        s = math.sqrt(1.0 + z)
        return 2.0 * (s - 1.0), 1.0 / s, -0.5 / ((1.0 + z) * s)
    if code == 2:
        if z <= 1.0:
            return z, 1.0, 0.0
        s = math.sqrt(z)
        return 2.0 * s - 1.0, 1.0 / s, -0.5 / (z * s)
    if code == 3:
        return math.log1p(z), 1.0 / (1.0 + z), -1.0 / (1.0 + z) ** 2
    return math.atan(z), 1.0 / (1.0 + z * z), -2.0 * z / (1.0 + z * z) ** 2


@njit(**_JIT)
def step_derivatives(x, y, offsets, counts, c, code, f_scale):
    """Newton Hessian, Gauss-Newton matrix, minus the gradient and cost / (0.5 f²) of each resample.

    Resample j holds step k ``counts[j, k]`` times; step k is samples ``offsets[k]:offsets[k + 1]`` of
    `x`, `y`; its circle is ``c[j]`` = (cx, cy, R). The same sums as ``bootstrap._derivatives`` with
    ``mult = counts[:, step_of]``, without the (m, n) temporaries and skipping the steps not drawn
    (a third of them on average).
    """
    m, n_steps = counts.shape
    newton = np.zeros((m, 3, 3))
    gauss = np.zeros((m, 3, 3))
    grad = np.zeros((m, 3))
    cost = np.zeros(m)
    for j in range(m):
        a, b, r0 = c[j, 0], c[j, 1], c[j, 2]
        g00 = g01 = g02 = g11 = g12 = g22 = 0.0
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        q0 = q1 = q2 = cst = 0.0
        for k in range(n_steps):
            cnt = float(counts[j, k])
            if cnt == 0.0:
                continue
            for i in range(offsets[k], offsets[k + 1]):
                dx, dy = x[i] - a, y[i] - b
                d = max(math.sqrt(dx * dx + dy * dy), 1e-12)
                ux, uy = dx / d, dy / d
                r = d - r0
                z = (r / f_scale) ** 2
                rho, d1, d2 = _loss(code, z)
                w1 = d1 * cnt
                wg = w1 + max(2.0 * d2 * z * cnt, -w1)
                wc = w1 * r / d
                wr = w1 * r
                q0 += wr * ux
                q1 += wr * uy
                q2 += wr
                g00 += w1 * ux * ux
                g01 += w1 * ux * uy
                g02 += w1 * ux
                g11 += w1 * uy * uy
                g12 += w1 * uy
                g22 += w1
                h00 += wg * ux * ux + wc * uy * uy
                h01 += wg * ux * uy - wc * ux * uy
                h02 += wg * ux
                h11 += wg * uy * uy + wc * ux * ux
                h12 += wg * uy
                h22 += wg
                cst += rho * cnt
        gauss[j, 0, 0], gauss[j, 1, 1], gauss[j, 2, 2] = g00, g11, g22
        gauss[j, 0, 1] = gauss[j, 1, 0] = g01
        gauss[j, 0, 2] = gauss[j, 2, 0] = g02
        gauss[j, 1, 2] = gauss[j, 2, 1] = g12
        newton[j, 0, 0], newton[j, 1, 1], newton[j, 2, 2] = h00, h11, h22
        newton[j, 0, 1] = newton[j, 1, 0] = h01
        newton[j, 0, 2] = newton[j, 2, 0] = h02
        newton[j, 1, 2] = newton[j, 2, 1] = h12
        grad[j, 0], grad[j, 1], grad[j, 2] = q0, q1, q2
        cost[j] = cst
    return newton, gauss, grad, cost
