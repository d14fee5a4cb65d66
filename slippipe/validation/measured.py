"""Measured inputs of the validation from a trial's arrays: sagittal GRF, marker COM and the ``--gamma`` value.

Used by the ``validate`` stage adapter (:mod:`slippipe.stages.validate`), which reads the trial's groups and
passes plain arrays here; nothing in this module touches a trial file.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["parse_gamma", "sagittal_grf", "marker_com"]


def parse_gamma(value: str):
    """The ``--gamma`` option: ``"auto"`` or a finite number >= 0.

    Raises
    ------
    ParameterError
        Anything else (the message names the option and the value given).
    """
    if str(value).strip().lower() == "auto":
        return "auto"
    try:
        g = float(value)
    except ValueError:
        raise ParameterError(f"validate: gamma: expected a number >= 0 or 'auto', got {value!r}") from None
    if not (math.isfinite(g) and g >= 0):
        raise ParameterError(f"validate: gamma: expected a number >= 0 or 'auto', got {value!r}")
    return g


def sagittal_grf(tg: np.ndarray, force: np.ndarray, kin_time: np.ndarray, heading: np.ndarray):
    """One foot's GRF (force on the foot, N) in the sagittal frame of the walk.

    Parameters
    ----------
    tg : (m,) array
        Times of the force samples (s).
    force : (m, 3) array
        Force in the lab frame (x, y vertical, z; N).
    kin_time, heading : (n,) arrays
        Times (s) and heading (rad) of the kinematics; the heading is unwrapped and interpolated to ``tg``.

    Returns
    -------
    tg, fx, fn : (m,) arrays
        The times, the force along the sagittal x axis and the vertical force (N).
    """
    h = np.interp(tg, kin_time, np.unwrap(heading))
    return tg, force[:, 0] * np.cos(h) - force[:, 2] * np.sin(h), force[:, 1]


def marker_com(points: dict, rot, segment_angles: dict | None, n_frames: int):
    """Whole-body COM from joint centres with Winter's segment fractions (sagittal x, y; m); None if incomplete.

    Parameters
    ----------
    points : dict of (n, 3) arrays
        Joint centres and foot markers in the lab frame (m): ``{left,right}_{hip,knee,ankle,heel,toe}`` needed,
        ``trunk_top`` optional.
    rot : (n, 3, 3) array or None
        Lab-to-sagittal rotation per frame.
    segment_angles : dict of (n,) arrays or None
        Segment angles (rad); ``hat`` (or ``pelvis`` when the trial has no trunk markers) gives the HAT
        direction when ``trunk_top`` is missing.
    n_frames : int
        Number of frames of the trial; a COM of another length is refused (None).
    """
    need = [f"{s}_{k}" for s in ("left", "right") for k in ("hip", "knee", "ankle", "heel", "toe")]
    if not all(k in points for k in need) or rot is None:
        return None
    sag = {k: np.einsum("nij,nj->ni", rot, v)[:, :2] for k, v in points.items()}
    mid_hip = 0.5 * (sag["left_hip"] + sag["right_hip"])
    sa = segment_angles or {}
    if "trunk_top" in sag:
        hat_dir = sag["trunk_top"] - mid_hip
        hat_dir /= np.linalg.norm(hat_dir, axis=1, keepdims=True)
        hat_len = np.nanmedian(np.linalg.norm(sag["trunk_top"] - mid_hip, axis=1))
    elif "hat" in sa or "pelvis" in sa:
        b = np.asarray(sa["hat"], dtype=float) if "hat" in sa else np.full(n_frames, np.nan)
        if not np.isfinite(b).any() and "pelvis" in sa:
            b = np.asarray(sa["pelvis"], dtype=float)  # no trunk markers: the pelvis as the HAT
        hat_dir = np.c_[-np.sin(b), np.cos(b)]
        hat_len = 0.288 / 0.491 * np.nanmedian(np.linalg.norm(sag["left_hip"] - sag["left_ankle"], axis=1))
    else:
        return None
    # Winter (2009) Table 4.1 fractions: HAT 0.678 (COM 0.626 from the hip), thigh 0.100 (0.433 from the hip),
    # shank 0.0465 (0.433 from the knee), foot 0.0145 (0.5 heel-toe)
    com = 0.678 * (mid_hip + 0.626 * hat_len * hat_dir)
    for s in ("left", "right"):
        hip, knee, ankle = sag[f"{s}_hip"], sag[f"{s}_knee"], sag[f"{s}_ankle"]
        com = com + 0.100 * (hip + 0.433 * (knee - hip)) + 0.0465 * (knee + 0.433 * (ankle - knee))
        com = com + 0.0145 * 0.5 * (sag[f"{s}_heel"] + sag[f"{s}_toe"])
    if com.shape[0] != n_frames:
        return None
    return com
