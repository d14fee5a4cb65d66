"""Eq. 9 fit of Bezier virtual constraints (model.md §3; issue 12 tests)."""

import numpy as np
import pytest
from scipy.optimize import least_squares, minimize

from slippipe.control.bezier import bernstein, bernstein_derivative, bezier
from slippipe.control.fit import GAMMA_GRID, eq9_cost, fit_eq9, trapezoid_weights
from slippipe.errors import ParameterError


def _data(n=80, seed=0):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 0.4, n))
    t[0], t[-1] = 0.0, 0.4
    s = t / 0.4
    y = np.c_[0.3 * np.sin(2.5 * s) + 0.02 * rng.normal(size=n), 0.1 - 0.4 * s**2 + 0.01 * rng.normal(size=n)]
    return t, s, y


@pytest.mark.parametrize("gamma", [0.0, 1e-5, 1e-3])
def test_equals_general_purpose_optimizers(gamma):
    t, s, y = _data()
    w = trapezoid_weights(t)
    fit = fit_eq9(s, y, order=5, gamma=gamma, weights=w)
    xg, wg = np.polynomial.legendre.leggauss(12)  # exact for the degree-6 integrand, other nodes than fit.py
    xg, wg = (xg + 1) / 2, wg / 2
    B0, B2 = bernstein(s, 5), bernstein_derivative(xg, 5, 2)
    for k in range(2):
        a0, a5 = y[0, k], y[-1, k]

        def full(free):
            return np.r_[a0, free, a5]

        def resid(free):  # J = |r|^2: stacked weighted residuals
            a = full(free)
            return np.r_[np.sqrt(w) * (B0 @ a - y[:, k]), np.sqrt(gamma * wg) * (B2 @ a)]

        ls = least_squares(resid, np.zeros(4), xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
        np.testing.assert_allclose(fit.alpha[k, 1:5], ls.x, atol=1e-6)
        bf = minimize(lambda f: resid(f) @ resid(f), ls.x + 0.05, method="BFGS", options={"gtol": 1e-12})
        np.testing.assert_allclose(fit.alpha[k, 1:5], bf.x, atol=1e-6)
        assert fit.cost[k] == pytest.approx(resid(ls.x) @ resid(ls.x), rel=1e-9, abs=1e-15)
    np.testing.assert_allclose(eq9_cost(fit.alpha, s, y, gamma=gamma, weights=w), fit.cost, rtol=1e-10)


def test_reproduces_exact_bezier_data():
    rng = np.random.default_rng(3)
    alpha = rng.normal(size=(6, 6))
    s = np.linspace(0, 1, 37)
    y = bezier(alpha, s)
    fit = fit_eq9(s, y, order=5, gamma=0.0)
    np.testing.assert_allclose(fit.alpha, alpha, atol=1e-10)
    assert np.max(fit.rmse) < 1e-12


@pytest.mark.parametrize("gamma", GAMMA_GRID)
def test_fixed_end_points_held(gamma):
    t, s, y = _data(seed=5)
    fit = fit_eq9(s, y, gamma=gamma, weights=trapezoid_weights(t))
    np.testing.assert_array_equal(fit.alpha[:, 0], y[0])
    np.testing.assert_array_equal(fit.alpha[:, -1], y[-1])
    v = bezier(fit.alpha, [0.0, 1.0])
    np.testing.assert_allclose(v, y[[0, -1]], atol=1e-15)
    # extra fixed coefficient (a start slope)
    fit2 = fit_eq9(s, y, gamma=gamma, fixed={1: y[0] + 0.01})
    np.testing.assert_array_equal(fit2.alpha[:, 1], y[0] + 0.01)


def test_gamma_means_the_same_at_any_sampling_rate():
    # the same smooth curve sampled at 100 Hz and 1000 Hz gives the same fit: the fit error is a
    # mean over samples and the acceleration term a mean over s, neither a sum
    f = lambda s: np.c_[np.sin(3 * s), s**3 - 0.5 * s]  # noqa: E731
    out = []
    for rate in (100, 1000):
        t = np.arange(0, 0.5 + 1e-12, 1 / rate)
        s = t / t[-1]
        out.append(fit_eq9(s, f(s), gamma=1e-3, weights=trapezoid_weights(t)).alpha)
    np.testing.assert_allclose(out[0], out[1], atol=2e-4)
    # and gamma does act: a larger gamma lowers the curvature
    t = np.arange(0, 0.5 + 1e-12, 0.01)
    s = t / t[-1]
    lo = fit_eq9(s, f(s), gamma=1e-6).accel_rms
    hi = fit_eq9(s, f(s), gamma=1e-1).accel_rms
    assert np.all(hi < 0.5 * lo)


def test_bad_input_is_refused():
    s = np.linspace(0, 1, 3)
    with pytest.raises(ParameterError, match="cannot determine"):
        fit_eq9(s, s, order=5, gamma=0.0)
    with pytest.raises(ParameterError, match="finite"):
        fit_eq9(np.linspace(0, 1, 10), np.r_[np.nan, np.zeros(9)])
    with pytest.raises(ParameterError, match="gamma"):
        fit_eq9(np.linspace(0, 1, 10), np.zeros(10), gamma=-1)
    with pytest.raises(ParameterError, match="increasing"):
        trapezoid_weights([0.0, 0.0, 1.0])
