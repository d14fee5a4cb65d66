"""Unchecked fast path to the model's compiled kernels, for closed-loop right-hand sides (issue 24).

The public functions of :mod:`slippipe.model` (``dynamics_vectors``, ``contact_jacobians``,
``absolute_angles`` ...) check every argument: shape, dtype, finiteness and that ``p`` is a
:class:`~slippipe.model.BipedParams`. Inside an integrator that evaluates the model thousands of times
per phase those checks cost more than the physics (about 10x in ``slippipe.control``). The functions
here call the same compiled kernels with **no checks at all**. They give the same numbers as the checked
functions (tests/test_validate_house.py compares them).

What the caller must guarantee (nothing is checked; a violation gives wrong numbers or a numba
``TypingError``, never a clear message):

- ``q``, ``qdot``: C-contiguous ``float64`` arrays of shape ``(9,)`` (the extended coordinates
  ``[q1..q7, x_s, y_s]`` of model.md §2.1, rad and m; rates in rad/s and m/s), finite;
- ``pa``: the kernel parameter vector of a :class:`~slippipe.model.BipedParams`, ``p.array`` (validated
  when the ``BipedParams`` was built);
- ``phi0_st``, ``phi0_sw``: Python floats (rad), the absolute foot angles at which the stance and swing
  circles' contact abscissae are zero (model.md §1.3).

Use the checked functions everywhere else (user code, tests of the physics, one-off evaluations).
"""

from __future__ import annotations

import numpy as np

from . import _kernels as _k

__all__ = ["dynamics_terms", "contact_terms", "absolute_angles", "body_states", "circle_centre", "dhg",
           "contact_terms_kernel", "kinetic_gradient"]

#: The compiled kernels themselves, for other compiled (numba) code, which cannot call the wrappers below
#: (same caller guarantees): ``dhg(q, qdot, pa)`` is :func:`dynamics_terms`, ``contact_terms_kernel(q, qdot, pa,
#: phi0_st, phi0_sw)`` is :func:`contact_terms` (``phi0`` floats), ``kinetic_gradient(q, qdot, pa)`` is
#: :func:`slippipe.model.kinetic_energy_gradient`.
dhg = _k.dhg
contact_terms_kernel = _k.contact_terms
kinetic_gradient = _k.kinetic_gradient


def dynamics_terms(q: np.ndarray, qdot: np.ndarray, pa: np.ndarray):
    """``D`` (9, 9), ``h = C qdot`` (9,), ``G`` (9,) of the extended model (unchecked; see the module docstring).

    Same numbers as :func:`slippipe.model.mass_matrix` and :func:`slippipe.model.dynamics_vectors`.
    """
    return _k.dhg(q, qdot, pa)


def contact_terms(q: np.ndarray, qdot: np.ndarray, pa: np.ndarray, phi0_st: float = 0.0, phi0_sw: float = 0.0):
    """Contact vectors ``g`` (4,), Jacobian ``E_all`` (4, 9) and ``Edot qdot`` (4,) (unchecked).

    Rows: stance x, stance y, swing x, swing y (m; model.md §1.3), as :func:`slippipe.model.contact_vectors`
    and :func:`slippipe.model.contact_jacobians`.
    """
    return _k.contact_terms(q, qdot, pa, float(phi0_st), float(phi0_sw))


def absolute_angles(q: np.ndarray) -> np.ndarray:
    """Absolute segment angles ``beta`` (7,), rad, from ``q`` (at least 7 entries; unchecked)."""
    return _k.absolute_angles(q)


def body_states(q: np.ndarray, qdot: np.ndarray, pa: np.ndarray, phi0_st: float = 0.0):
    """Positions (8, 2) and velocities (8, 2) of the 7 body COMs and the swing circle centre (m, m/s), the
    absolute angular rates (7,), masses (7,) and inertias (7,) (unchecked)."""
    return _k.body_states(q, qdot, pa, float(phi0_st))


def circle_centre(q: np.ndarray, pa: np.ndarray, phi0_st: float = 0.0) -> np.ndarray:
    """Stance circle centre ``O`` (2,), m, world frame (unchecked)."""
    return _k.circle_centre(q, pa, float(phi0_st))
