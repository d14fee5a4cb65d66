"""Bezier basis, evaluation and derivatives (model.md §3)."""

import math

import numpy as np
import pytest

from slippipe.control.bezier import (bernstein, bernstein_derivative, bezier, bezier_derivative,
                                     bezier_theta, normalize_phase)


def _power_form(alpha, s):
    """Independent evaluation: expand each Bernstein term with math.comb in pure Python."""
    order = len(alpha) - 1
    return sum(alpha[j] * math.comb(order, j) * s**j * (1 - s) ** (order - j)
               for j in range(order + 1))


@pytest.mark.parametrize("order", [1, 2, 5, 8])
def test_bernstein_partition_of_unity_and_endpoints(order):
    s = np.linspace(-0.2, 1.2, 29)
    b = bernstein(s, order)
    assert b.shape == (29, order + 1)
    np.testing.assert_allclose(b.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(bernstein(0.0, order)[0], np.eye(order + 1)[0])
    np.testing.assert_array_equal(bernstein(1.0, order)[0], np.eye(order + 1)[-1])


def test_bezier_matches_independent_expansion():
    rng = np.random.default_rng(1)
    alpha = rng.normal(size=(3, 6))
    s = rng.uniform(0, 1, 11)
    got = bezier(alpha, s)
    want = np.array([[_power_form(alpha[k], si) for k in range(3)] for si in s])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_derivatives_against_finite_differences(n):
    rng = np.random.default_rng(2)
    alpha = rng.normal(size=(6, 6))
    s = np.linspace(0.05, 0.95, 13)
    h = 1e-3
    # central difference of the (n-1)-th analytic derivative: O(h^2) error
    fd = (bezier_derivative(alpha, s + h, n - 1) - bezier_derivative(alpha, s - h, n - 1)) / (2 * h)
    scale = np.abs(bezier_derivative(alpha, s, n)).max()
    # truncation error of the central difference: h^2 / 6 * max|d^(n+2) h / ds^(n+2)|
    s_dense = np.linspace(0, 1, 201)
    bound = h**2 / 6 * np.abs(bezier_derivative(alpha, s_dense, n + 2)).max() + 1e-9 * scale
    np.testing.assert_allclose(bezier_derivative(alpha, s, n), fd, rtol=0, atol=bound)
    np.testing.assert_allclose(bernstein_derivative(s, 5, n) @ alpha.T,
                               bezier_derivative(alpha, s, n), atol=1e-12 * scale)


def test_endpoint_formulas_and_high_order_zero():
    alpha = np.arange(12.0).reshape(2, 6) ** 2
    np.testing.assert_allclose(bezier_derivative(alpha, 0.0)[0], 5 * (alpha[:, 1] - alpha[:, 0]))
    np.testing.assert_allclose(bezier_derivative(alpha, 1.0)[0], 5 * (alpha[:, 5] - alpha[:, 4]))
    np.testing.assert_allclose(bezier_derivative(alpha, 0.0, 2)[0],
                               20 * (alpha[:, 2] - 2 * alpha[:, 1] + alpha[:, 0]))
    np.testing.assert_array_equal(bezier_derivative(alpha, [0.3, 0.7], 6), np.zeros((2, 2)))


def test_polynomial_reproduction():
    # a cubic written as an order-5 Bezier (degree elevation) has a constant 3rd derivative
    s = np.linspace(0, 1, 50)
    y = 2 - s + 3 * s**2 - 4 * s**3
    b = bernstein(s, 5)
    alpha, *_ = np.linalg.lstsq(b, y, rcond=None)
    np.testing.assert_allclose(bezier(alpha, s)[:, 0], y, atol=1e-12)
    np.testing.assert_allclose(bezier_derivative(alpha, s, 3)[:, 0], -24.0, atol=1e-9)
    np.testing.assert_allclose(bezier_derivative(alpha, s, 4)[:, 0], 0.0, atol=1e-8)


def test_theta_chain_rule():
    rng = np.random.default_rng(3)
    alpha = rng.normal(size=(2, 6))
    tp, tm = -0.3, 0.25
    theta = np.linspace(tp, tm, 9)
    s = normalize_phase(theta, theta_plus=tp, theta_minus=tm)
    np.testing.assert_allclose(s[[0, -1]], [0, 1], atol=1e-15)
    for n in range(3):
        np.testing.assert_allclose(bezier_theta(alpha, theta, theta_plus=tp, theta_minus=tm, n=n),
                                   bezier_derivative(alpha, s, n) / (tm - tp) ** n, atol=1e-12)
    with pytest.raises(ValueError, match="must differ"):
        normalize_phase(theta, theta_plus=0.1, theta_minus=0.1)
