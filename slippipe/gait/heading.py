"""Walking heading from the body, frame by frame.

The sagittal plane of a walker is the vertical plane through their walking
direction. Lab recordings rarely keep it fixed: subjects turn, walk curved
paths, or stand on a treadmill where the net marker travel says nothing about
the direction they face. The heading here is taken from the body:

* the pelvis: the horizontal direction of (mid-ASIS - posterior pelvis point)
  and the horizontal normal of the inter-ASIS line, averaged (unit vectors);
* the feet, where the pelvis is not seen: the mean of the two heel-to-toe
  horizontal directions (the toe-out angles of the two feet cancel).

The per-frame heading ``h`` (rad, right-handed about the lab's vertical +y,
``0`` along lab +x; the forward unit vector is ``(cos h, 0, -sin h)``) is
unwrapped, interpolated across gaps, and low-pass filtered (zero-lag
Butterworth, default 0.5 Hz, below the stride frequency of walking, ~0.8-1 Hz,
so that the pelvis's own transverse rotation of about ±5 degrees per stride is
attenuated to about ±1 degree while a turn lasting a second or more is
followed).

Two per-frame flags mark frames whose sagittal angles cannot be trusted; the
angles themselves are **kept** (not set to NaN), so that a user can see and
choose (``/kinematics/flags/*``):

* ``fast_turn``: the smoothed heading changes faster than
  ``max_heading_rate_rad_s`` (default 60 deg/s, i.e. a 90-degree turn in
  1.5 s; straight and gently curved walking stays below 20 deg/s on the
  public set);
* ``out_of_plane``: the raw pelvis heading is more than
  ``max_out_of_plane_rad`` (default 30 deg) from the smoothed plane, or a
  thigh or shank makes more than that angle with the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError
from ..methods.filtering import design_cutoff_hz

__all__ = [
    "HeadingResult",
    "heading_from_vectors",
    "pelvis_heading",
    "feet_heading",
    "estimate_heading",
    "out_of_plane_angle",
]


def heading_from_vectors(v: np.ndarray) -> np.ndarray:
    """Heading of horizontal directions.

    Parameters
    ----------
    v : ndarray, shape (n, 3)
        Vectors in the lab frame (y up); only x and z are used.

    Returns
    -------
    ndarray, shape (n,)
        ``atan2(-v_z, v_x)`` in rad (right-handed about +y, 0 along +x); NaN
        where ``v`` is NaN or has no horizontal part.
    """
    v = np.asarray(v, dtype=float)
    with np.errstate(invalid="ignore"):
        h = np.arctan2(-v[..., 2], v[..., 0])
        return np.where(np.hypot(v[..., 0], v[..., 2]) > 0, h, np.nan)


def _unit_h(v: np.ndarray) -> np.ndarray:
    w = np.array(v, dtype=float)
    w[..., 1] = 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        return w / np.linalg.norm(w, axis=-1, keepdims=True)


def pelvis_heading(asis_left: np.ndarray, asis_right: np.ndarray, posterior: np.ndarray) -> np.ndarray:
    """Facing direction of the pelvis per frame.

    Parameters
    ----------
    asis_left, asis_right, posterior : ndarray, shape (n, 3)
        LASI, RASI and the posterior pelvis point (mid-PSIS or sacrum), m,
        lab frame (y up).

    Returns
    -------
    ndarray, shape (n,)
        Heading in rad: the direction of the sum of the horizontal unit
        vectors of (mid-ASIS - posterior) and of ``up × (RASI - LASI)``; of
        the first alone at frames where the two point more than 90 degrees
        apart (left and right ASIS labels swapped).
    """
    a = _unit_h(0.5 * (asis_left + asis_right) - posterior)
    r = asis_right - asis_left
    b = _unit_h(np.stack([r[..., 2], np.zeros_like(r[..., 0]), -r[..., 0]], axis=-1))  # up × right
    with np.errstate(invalid="ignore"):
        agree = np.sum(a * b, axis=-1) > 0
    return heading_from_vectors(np.where(agree[..., None], a + b, a))


def feet_heading(heel_left: np.ndarray, toe_left: np.ndarray, heel_right: np.ndarray,
                 toe_right: np.ndarray) -> np.ndarray:
    """Mean heel-to-toe direction of the two feet per frame.

    Parameters
    ----------
    heel_left, toe_left, heel_right, toe_right : ndarray, shape (n, 3)
        Heel and toe points, m, lab frame (y up).

    Returns
    -------
    ndarray, shape (n,)
        Heading in rad of the sum of the two horizontal heel-to-toe unit
        vectors (the feet's toe-out angles, of opposite sign, cancel).
    """
    return heading_from_vectors(_unit_h(toe_left - heel_left) + _unit_h(toe_right - heel_right))


def out_of_plane_angle(distal: np.ndarray, proximal: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Angle of a segment with the sagittal plane.

    Parameters
    ----------
    distal, proximal : ndarray, shape (n, 3)
        Segment end points, m, lab frame.
    rotation : ndarray, shape (n, 3, 3)
        Lab to sagittal-frame rotation per frame.

    Returns
    -------
    ndarray, shape (n,)
        ``atan2(|u_z|, hypot(u_x, u_y))`` in rad, ``u`` the segment in the
        sagittal frame; 0 for a segment in the plane.
    """
    u = np.einsum("nij,nj->ni", rotation, np.asarray(proximal, dtype=float) - np.asarray(distal, dtype=float))
    return np.arctan2(np.abs(u[:, 2]), np.hypot(u[:, 0], u[:, 1]))


@dataclass(frozen=True)
class HeadingResult:
    """Outcome of :func:`estimate_heading`.

    Parameters
    ----------
    heading : ndarray, shape (n,)
        Smoothed, unwrapped heading of the sagittal plane, rad (right-handed
        about lab +y, 0 along lab +x).
    raw : ndarray, shape (n,)
        The unsmoothed body heading (pelvis, else feet), rad, unwrapped; NaN
        where neither is seen.
    rate : ndarray, shape (n,)
        Time derivative of ``heading``, rad/s.
    source : ndarray of str, shape (n,)
        ``"pelvis"``, ``"feet"`` or ``"interpolated"`` per frame.
    feet_minus_pelvis_rad : float
        Median of (feet heading - pelvis heading) where both are seen, rad
        (NaN if never): a check of the marker labels (a value near ±pi means
        swapped or mislabelled markers).
    cutoff_hz : float
        Low-pass cutoff used, Hz.
    """

    heading: np.ndarray
    raw: np.ndarray
    rate: np.ndarray
    source: np.ndarray
    feet_minus_pelvis_rad: float
    cutoff_hz: float


def _wrap(a):
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi


def _unwrap_nan(h: np.ndarray) -> np.ndarray:
    out = np.full_like(h, np.nan)
    ok = np.flatnonzero(np.isfinite(h))
    if ok.size:
        out[ok] = np.unwrap(h[ok])
    return out


def smooth_heading(heading: np.ndarray, *, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Zero-lag low-pass of an unwrapped, gap-free heading.

    A 4th-order zero-lag Butterworth (2nd order per pass, -3 dB of the whole
    filter at ``cutoff_hz``, as :func:`slippipe.methods.filtering.lowpass`),
    with both ends padded by odd reflection over up to 3 s (or the whole
    signal): a slow filter needs a long padding, and odd reflection keeps a
    steady turn (a linear ramp) exact up to the ends.

    Parameters
    ----------
    heading : ndarray, shape (n,)
        Unwrapped heading, rad, no NaN.
    cutoff_hz : float
        Cutoff of the whole filter, Hz.
    fs_hz : float
        Frame rate, Hz.

    Returns
    -------
    ndarray, shape (n,)
        Smoothed heading, rad.
    """
    x = np.asarray(heading, dtype=float)
    if x.size < 4:
        return x.copy()
    from scipy.signal import butter, sosfiltfilt   # imported on first use (~0.5 s; not at CLI start-up)

    sos = butter(2, design_cutoff_hz(cutoff_hz, fs_hz=fs_hz, order=4, n_passes=2), fs=fs_hz, output="sos")
    return sosfiltfilt(sos, x, padtype="odd", padlen=int(min(x.size - 1, round(3.0 * fs_hz))))


def estimate_heading(
    time: np.ndarray,
    *,
    pelvis: np.ndarray,
    feet: np.ndarray | None = None,
    fs_hz: float,
    cutoff_hz: float = 0.5,
) -> HeadingResult:
    """Smoothed per-frame heading of the walker.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    pelvis : ndarray, shape (n,)
        Pelvis heading per frame (:func:`pelvis_heading`), rad; NaN where not
        seen.
    feet : ndarray, shape (n,), optional
        Feet heading per frame (:func:`feet_heading`), rad, used where the
        pelvis is not seen.
    fs_hz : float
        Frame rate, Hz.
    cutoff_hz : float, default 0.5
        Low-pass cutoff of the heading, Hz (zero-lag Butterworth, order 4).

    Returns
    -------
    HeadingResult
        With all-NaN heading when the body is never seen.

    Raises
    ------
    ShapeError
        If the arrays do not have the length of ``time``.
    """
    time = np.asarray(time, dtype=float)
    n = time.size
    pelvis = np.asarray(pelvis, dtype=float)
    feet = np.full(n, np.nan) if feet is None else np.asarray(feet, dtype=float)
    if pelvis.shape != (n,) or feet.shape != (n,):
        raise ShapeError(f"pelvis and feet headings must be ({n},), got {pelvis.shape} and {feet.shape}")
    both = np.isfinite(pelvis) & np.isfinite(feet)
    diff = float(np.median(_wrap(feet[both] - pelvis[both]))) if both.any() else float("nan")
    src = np.full(n, "interpolated", dtype="<U12")
    raw = np.where(np.isfinite(pelvis), pelvis, np.nan)
    src[np.isfinite(pelvis)] = "pelvis"
    use_feet = ~np.isfinite(pelvis) & np.isfinite(feet)
    # the feet fill pelvis gaps, corrected by their median offset from the pelvis where both are seen
    raw[use_feet] = feet[use_feet] - (diff if np.isfinite(diff) else 0.0)
    src[use_feet] = "feet"
    raw = _unwrap_nan(raw)
    ok = np.isfinite(raw)
    if not ok.any():
        nan = np.full(n, np.nan)
        return HeadingResult(nan, nan.copy(), nan.copy(), src, diff, float(cutoff_hz))
    filled = np.interp(time, time[ok], raw[ok])  # constant beyond the ends
    smooth = smooth_heading(filled, cutoff_hz=cutoff_hz, fs_hz=fs_hz)
    rate = np.gradient(smooth, time) if n > 1 else np.zeros(n)
    return HeadingResult(smooth, raw, rate, src, diff, float(cutoff_hz))
