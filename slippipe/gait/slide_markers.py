"""The feet's markers filtered less, for the slide detector's onsets (docs/slips.md)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..methods.filtering import clean_markers
from ..trial import SIDES, Trial
from .segments import segment_angle_forward, wrap_angle

__all__ = ["ONSET_CUTOFF_HZ", "onset_markers"]

#: Low-pass cutoff of the onset markers, Hz. The kinematics' filter (6 Hz, or 4-15 Hz by residual analysis)
#: spreads a slide's start over +-40 ms, and fills the 20-40 ms stop between a slide and its reversal; at 20 Hz
#: the stop is 2-4 frames at rest while 0.5 mm of marker noise leaves about 0.3 mm on the contact coordinate.
ONSET_CUTOFF_HZ = 20.0


def onset_markers(trial: Trial, sag, *, cutoff_hz: float = ONSET_CUTOFF_HZ) -> dict | None:
    """Per foot, the heel and toe markers in the sagittal frame of ``sag`` and the foot angle, filtered at
    ``cutoff_hz`` (at most 0.4 times the frame rate) instead of the kinematics' cutoff.

    Parameters
    ----------
    trial : Trial
        The trial ``sag`` was computed from (markers in m, lab frame).
    sag : Sagittal
        Its kinematics (:func:`slippipe.gait.sagittal.compute_sagittal`): the resolved markers, the
        gap filling, the sagittal frame and the feet's pitch offsets are taken from it.
    cutoff_hz : float, default :data:`ONSET_CUTOFF_HZ`
        Cutoff, Hz.

    Returns
    -------
    dict or None
        ``{side: (heel (n, 3), toe (n, 3), phi (n,))}`` in m and rad, lab-fixed (not belt-relative);
        None when the trial has no points or a foot lacks its heel or toe marker.
    """
    points = trial.points
    if points is None or "xyz" not in points.channels:
        return None
    res = sag.resolved
    keys = [f"{s}.{m}" for s in SIDES for m in ("heel", "toe")]
    if any(k not in res.indices for k in keys):
        return None
    xyz_all = np.asarray(points.channels["xyz"].data, dtype=float)
    if xyz_all.shape[0] != sag.time.size:
        return None
    idx = sorted({int(i) for k in keys for i in np.atleast_1d(res.indices[k])})
    rate = float(points.rate_hz)
    params = dataclasses.replace(sag.params.filter, cutoff_hz=float(min(cutoff_hz, 0.4 * rate)))
    labels = trial.marker_labels
    clean, _ = clean_markers(xyz_all[:, idx, :], [labels[i] for i in idx], fs_hz=rate, params=params,
                             time=np.asarray(points.time, dtype=float))
    xyz = np.full_like(xyz_all, np.nan)
    xyz[:, idx, :] = clean
    pts = {k.replace(".", "_"): res.position(xyz, k) for k in keys}
    plane = dataclasses.replace(sag, points={**sag.points, **pts})
    out = {}
    for i, s in enumerate(SIDES):
        heel, toe = (np.einsum("nij,nj->ni", sag.rotation, pts[f"{s}_{m}"]) for m in ("heel", "toe"))
        phi = wrap_angle(segment_angle_forward(heel, toe) + sag.params.foot_pitch_offset_rad[i])
        out[s] = (plane.in_plane(f"{s}_heel"), plane.in_plane(f"{s}_toe"), phi)
    return out
