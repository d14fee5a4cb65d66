"""Virtual constraints, controllers and the closed-loop hybrid simulation (model.md §3)."""

from slippipe.control.bezier import (bernstein, bernstein_derivative, bezier, bezier_derivative,
                                     bezier_theta, derivative_coefficients, normalize_phase)

__all__ = ["bernstein", "bernstein_derivative", "bezier", "bezier_derivative", "bezier_theta",
           "derivative_coefficients", "normalize_phase"]
