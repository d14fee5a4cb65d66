"""Input checks shared by the model's public functions (private)."""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError
from .params import BipedParams, ModelParameterError


def vector(value, n: int, name: str) -> np.ndarray:
    """Return ``value`` as a C-contiguous float64 array of shape (n,), or raise ShapeError."""
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), got {arr.shape}.")
    return arr


def batch(value, n: int, name: str) -> np.ndarray:
    """Return ``value`` as float64 of shape (n,) or (m, n), or raise ShapeError."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != n:
        raise ShapeError(f"{name}: expected shape ({n},) or (n_samples, {n}), got {arr.shape}.")
    return arr


def params(p) -> np.ndarray:
    """The kernel parameter vector of a BipedParams."""
    if not isinstance(p, BipedParams):
        raise ModelParameterError(
            f"p: expected a BipedParams (see slippipe.model.from_height_mass), got {type(p).__name__}."
        )
    return p.array
