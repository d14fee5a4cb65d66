"""Centre of pressure of a shoe on its sole plane, and the sole plane estimated from foot-flat frames."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ShapeError
from ..trial import Trial

__all__ = ["compute_shoe_cop", "floor_height", "estimate_sole"]


def compute_shoe_cop(force: np.ndarray, moment: np.ndarray, *, sole_height_m: float, sole_pitch_rad: float = 0.0,
                     fz_min_n: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Centre of pressure of a shoe on its sole plane, in the ankle frame.

    The sole is the plane ``n . p = -sole_height_m`` of the ankle frame (x to
    the toes, y up, origin at the ankle) with unit normal
    ``n = (sin b, cos b, 0)``, ``b = sole_pitch_rad``; for ``b = 0`` it is the
    plane ``y = -h``. In axes rotated by ``b`` about z (``n`` becomes y), the
    load ``(F, M)`` about the ankle origin, the COP ``p = (px, -h, pz)`` and
    the free moment ``T`` about the normal satisfy ``M = p x F + T n``, so
    ``px = (Mz - h Fx) / Fy`` and ``pz = -(Mx + h Fz) / Fy``.

    Parameters
    ----------
    force : ndarray, shape (n, 3)
        Load on the foot in N, ankle frame.
    moment : ndarray, shape (n, 3)
        Moment about the ankle-frame origin in N*m, ankle frame.
    sole_height_m : float
        Distance of the ankle origin from the sole plane, m.
    sole_pitch_rad : float, default 0.0
        Tilt of the sole normal towards +x (rad): the foot frame's pitch
        while the foot is flat, when the heel-toe marker line is not parallel
        to the sole.
    fz_min_n : float, default 20.0
        COP is NaN where the normal force ``F . n`` is below this, N.

    Returns
    -------
    cop : ndarray, shape (n, 3)
        COP in m, ankle frame; NaN where unloaded.
    free_moment : ndarray, shape (n,)
        Moment about the sole normal through the COP, N*m.

    Raises
    ------
    ShapeError
        If ``force`` and ``moment`` are not both (n, 3).
    """
    F = np.asarray(force, dtype=float)
    M = np.asarray(moment, dtype=float)
    if F.shape != M.shape or F.ndim != 2 or F.shape[1] != 3:
        raise ShapeError(f"force and moment must both be (n, 3), got {F.shape} and {M.shape}")
    h = float(sole_height_m)
    c, s_ = math.cos(sole_pitch_rad), math.sin(sole_pitch_rad)
    q = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])  # maps n to y
    Fr, Mr = F @ q.T, M @ q.T
    fy = Fr[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        loaded = fy >= fz_min_n
        den = np.where(loaded, fy, 1.0)
        px = np.where(loaded, (Mr[:, 2] - h * Fr[:, 0]) / den, np.nan)
        pz = np.where(loaded, -(Mr[:, 0] + h * Fr[:, 2]) / den, np.nan)
    pr = np.column_stack([px, np.where(loaded, -h, np.nan), pz])
    free = Mr[:, 1] - (pr[:, 2] * Fr[:, 0] - pr[:, 0] * Fr[:, 2])
    return pr @ q, free


def floor_height(trial: Trial) -> tuple[float, str]:
    if trial.forceplates:
        ys = [float(np.nanmedian(p.cop[:, 1])) for p in trial.forceplates if np.any(np.isfinite(p.cop[:, 1]))]
        if ys:
            return float(np.median(ys)), "median force-plate COP height"
        return float(np.median([p.centre[1] for p in trial.forceplates])), "force-plate surface"
    return 0.0, "lab origin (y = 0)"


def estimate_sole(rot: np.ndarray, ankle: np.ndarray, fn: np.ndarray, floor_y: float, rate_hz: float):
    """Sole height and pitch from the foot-flat frames: (h, pitch_rad, n_frames)."""
    pitch = np.arcsin(np.clip(rot[:, 1, 0], -1.0, 1.0))
    ok = np.isfinite(fn) & np.all(np.isfinite(ankle), axis=1) & np.isfinite(pitch)
    if ok.sum() < 5:
        return float("nan"), 0.0, 0
    loaded = ok & (np.nan_to_num(fn) >= max(0.5 * np.percentile(fn[ok], 95), 1.0))
    if loaded.sum() < 5:
        return float("nan"), 0.0, 0
    rate = np.abs(np.gradient(np.where(ok, pitch, 0.0))) * rate_hz
    idx = np.flatnonzero(loaded)
    flat = idx[np.argsort(rate[idx])[: max(3, int(0.3 * idx.size))]]
    return float(np.median(ankle[flat, 1] - floor_y)), float(np.median(pitch[flat])), int(flat.size)
