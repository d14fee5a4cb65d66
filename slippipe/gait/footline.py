"""The feet's heel-toe line: a trial's heel and toe markers, and the distance of points (a COP) to that line."""

from __future__ import annotations

import numpy as np

from ..trial import SIDES, Trial
from .markersets import KEYS_FEET, resolve_markers

__all__ = ["foot_points", "segment_distance"]


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (n, 2) to segments ``a``-``b`` (n, 2), NaN-propagating."""
    ab = b - a
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.sum((p - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    proj = a + t[:, None] * ab
    return np.hypot(*(p - proj).T)


def foot_points(trial: Trial, markers) -> dict[str, dict[str, np.ndarray]]:
    """Heel and toe marker positions (n_frames, 3; m, lab) per side, resolved from `markers` (a marker set or None)."""
    xyz = trial.points.channels["xyz"].data
    res = resolve_markers(trial.marker_labels, markers, keys=KEYS_FEET, xyz=xyz, trial_id=trial.trial_id)
    return {s: {"heel": res.position(xyz, f"{s}.heel"), "toe": res.position(xyz, f"{s}.toe")} for s in SIDES}
