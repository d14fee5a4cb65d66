"""Fast evaluation of vector-valued cubic splines on a uniform grid (zero-dynamics tables)."""

from __future__ import annotations

import numba
import numpy as np
from scipy.interpolate import CubicSpline


@numba.njit(cache=True)
def _horner(c, x0, h, xk, xq):
    n = xk.shape[0]
    i = int((xq - x0) / h)
    if i < 0:
        i = 0
    elif i > n - 2:
        i = n - 2
    dx = xq - xk[i]
    k = c.shape[2]
    val = np.empty(k)
    der = np.empty(k)
    for j in range(k):
        c0 = c[i, 0, j]
        c1 = c[i, 1, j]
        c2 = c[i, 2, j]
        val[j] = ((c0 * dx + c1) * dx + c2) * dx + c[i, 3, j]
        der[j] = (3.0 * c0 * dx + 2.0 * c1) * dx + c2
    return val, der


class UniformCubic:
    """Not-a-knot cubic spline of several columns on a uniform grid, with a scalar fast path.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Uniform, increasing grid.
    y : ndarray, shape (n, k)
        Values.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray):
        x = np.asarray(x, dtype=float)
        spl = CubicSpline(x, np.asarray(y, dtype=float), axis=0)
        self.spline = spl
        self.x0 = float(x[0])
        self.h = float(x[1] - x[0])
        self.n = x.size
        self.xk = x
        # coefficients (n-1, 4, k): value = ((c0 dx + c1) dx + c2) dx + c3
        self.c = np.ascontiguousarray(np.transpose(spl.c, (1, 0, 2)))

    def __call__(self, xq: float) -> tuple[np.ndarray, np.ndarray]:
        """Values and first derivatives at one point (extrapolates with the end pieces)."""
        return _horner(self.c, self.x0, self.h, self.xk, float(xq))

    def values(self, xq) -> np.ndarray:
        """Values at many points, shape (m, k)."""
        return self.spline(np.asarray(xq, dtype=float))
