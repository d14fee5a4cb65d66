"""From a simulated motion to what a lab records: markers, force plates, an in-shoe log, the truth.

Everything here is geometry applied to the simulated model state: marker
positions on the model's segments (Plug-in Gait lower body and trunk), force
plates under chosen contacts, two 6-axis in-shoe sensors on their own clock.
The out-of-plane coordinates (hip width, marker offsets) are constants.

Frames: the model's sagittal world frame is the lab's (x forward, y up); the
lab's z points to the walker's right, so the right leg is at ``+z``. The C3D
file uses Vicon's axes: X forward, Y to the walker's left, Z up, millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import BipedParams, forward_kinematics

__all__ = ["MarkerLayout", "SEGMENT_OF", "marker_trajectories", "lab_to_c3d", "ankle_frames",
           "contact_points", "foot_forces"]

#: Lateral position of the hip, knee and ankle joint centres (m, + right); Harrington's hip
#: regression with the pelvis width below gives the same value (0.33 * 0.24 + 0.0073).
JOINT_Z = 0.33 * 0.24 + 0.0073
PELVIS_WIDTH = 0.24  # inter-ASIS distance, m
PELVIS_DEPTH = 0.155  # mid-ASIS to mid-PSIS, m
PELVIS_TILT = 0.20  # anterior tilt of the ASIS-PSIS line from the HAT's normal, rad
KNEE_WIDTH = 0.100
ANKLE_WIDTH = 0.070
MARKER_RADIUS = 0.007

#: Segment of each marker (without side prefix for bilateral markers).
SEGMENT_OF = {
    "ASI": "pelvis", "PSI": "pelvis", "THI": "thigh", "KNE": "thigh", "TIB": "shank", "ANK": "shank",
    "HEE": "foot", "TOE": "foot", "C7": "hat", "T10": "hat", "CLAV": "hat", "STRN": "hat", "SHO": "hat",
    "RBAK": "hat",
}


@dataclass(frozen=True)
class MarkerLayout:
    """Marker positions in their segment frames.

    Attributes
    ----------
    labels : tuple of str
        Plug-in Gait labels.
    segment : tuple of str
        ``"<side>_<segment>"`` or ``"hat"``/``"pelvis"`` per marker.
    local : ndarray, shape (n_markers, 3)
        Position in the segment frame, m: (body x, body y) in the sagittal
        plane (shank/thigh/HAT: origin at the distal joint, +y along the
        segment; foot: the model's foot frame; pelvis: origin at the hip,
        axes of the pelvis) and z (lateral, + right) absolute.
    """

    labels: tuple
    segment: tuple
    local: np.ndarray


def default_layout(p: BipedParams, *, skin_offset_m: float, rng: np.random.Generator) -> MarkerLayout:
    """Plug-in Gait markers on the model's segments, with static skin offsets.

    Parameters
    ----------
    p : BipedParams
        Model parameters (segment lengths, foot landmarks).
    skin_offset_m : float
        Standard deviation of the static offset of each marker from its
        nominal place, per axis, m.
    rng : numpy.random.Generator
        Random source of the offsets.

    Returns
    -------
    MarkerLayout
    """
    labels, segs, local = [], [], []
    kn = KNEE_WIDTH / 2 + MARKER_RADIUS
    an = ANKLE_WIDTH / 2 + MARKER_RADIUS
    # Harrington HJC in the pelvis frame (origin mid-ASIS, x anterior, y superior)
    hx = -0.24 * PELVIS_DEPTH - 0.0099
    hy = -0.30 * PELVIS_WIDTH - 0.0109
    foot_y = p.heel_y + 0.045  # heel and toe markers at the same height above the sole: parallel to the foot x axis
    for side, sz in (("L", -1.0), ("R", 1.0)):
        sidename = "left" if side == "L" else "right"
        # pelvis markers relative to the hip (pelvis frame): mid-ASIS = hip - (hx, hy)
        labels += [f"{side}ASI", f"{side}PSI"]
        segs += ["pelvis", "pelvis"]
        local += [(-hx, -hy, sz * PELVIS_WIDTH / 2), (-hx - PELVIS_DEPTH, -hy, sz * 0.045)]
        labels += [f"{side}THI", f"{side}KNE", f"{side}TIB", f"{side}ANK", f"{side}HEE", f"{side}TOE"]
        segs += [f"{sidename}_thigh", f"{sidename}_thigh", f"{sidename}_shank", f"{sidename}_shank",
                 f"{sidename}_foot", f"{sidename}_foot"]
        local += [
            (0.035, 0.45 * p.thigh_length, sz * (JOINT_Z + 0.075)),
            (0.0, 0.0, sz * (JOINT_Z + kn)),
            (0.030, 0.45 * p.shank_length, sz * (JOINT_Z + 0.060)),
            (0.0, 0.0, sz * (JOINT_Z + an)),
            (p.heel_x - 0.008, foot_y, sz * JOINT_Z),
            (p.toe_x - 0.035, foot_y, sz * (JOINT_Z - 0.01)),
        ]
    L = p.hat_length
    for lab, xyz in (("C7", (-0.075, L + 0.03, 0.0)), ("CLAV", (0.075, L - 0.03, 0.0)),
                     ("T10", (-0.10, 0.55 * L, 0.0)), ("STRN", (0.10, 0.60 * L, 0.0)),
                     ("RBAK", (-0.09, 0.75 * L, 0.08)), ("LSHO", (0.0, L + 0.02, -0.18)),
                     ("RSHO", (0.0, L + 0.02, 0.18))):
        labels.append(lab)
        segs.append("hat")
        local.append(xyz)
    local = np.array(local, dtype=float)
    if skin_offset_m > 0:
        local = local + rng.normal(0.0, skin_offset_m, local.shape)
    # keep the mean of C7 and CLAV on the HAT axis (the pipeline's HAT runs hip -> mean(C7, CLAV)): the
    # trunk markers' offsets move both together
    i7, ic = labels.index("C7"), labels.index("CLAV")
    mid_x = 0.5 * (local[i7, 0] + local[ic, 0])
    local[i7, 0] -= mid_x
    local[ic, 0] -= mid_x
    return MarkerLayout(tuple(labels), tuple(segs), local)


def _rot2(beta):
    c, s = np.cos(beta), np.sin(beta)
    return c, s


def segment_poses(q: np.ndarray, stance_right: np.ndarray, phi0_st: np.ndarray, p: BipedParams) -> dict:
    """Origin (n, 2) and angle (n,) of every physical segment, world frame.

    Parameters
    ----------
    q : ndarray, shape (n, 9)
        Model coordinates (labels per sample).
    stance_right : ndarray of bool, shape (n,)
        True where the stance label is the right leg.
    phi0_st : ndarray, shape (n,)
        Stance touchdown angle per sample, rad.
    p : BipedParams
        Model parameters.

    Returns
    -------
    dict
        ``name -> (origin, angle)`` for hat, pelvis, left/right thigh, shank and foot;
        plus ``"points"``: the forward-kinematics dict.
    """
    n = q.shape[0]
    pts = {k: np.empty((n, 2)) for k in ("hip", "knee_st", "ankle_st", "knee_sw", "ankle_sw", "contact_st",
                                         "contact_sw", "com")}
    for i in range(n):
        fk = forward_kinematics(q[i], p, phi0_st=float(phi0_st[i]))
        for k in pts:
            pts[k][i] = fk[k]
    b = q[:, :7] @ np.array([
        [1, 0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0, 0], [1, 1, -1, 0, 0, 0, 0], [1, 1, -1, 1, 0, 0, 0],
        [1, 1, -1, 1, -1, 0, 0], [1, 1, -1, 1, -1, 1, 0], [1, 0, 0, 0, 0, 0, 1]], dtype=float).T
    r = stance_right
    out = {"hat": (pts["hip"], b[:, 2]), "pelvis": (pts["hip"], b[:, 2] - PELVIS_TILT)}
    for side, is_st in (("right", r), ("left", ~r)):
        sel = lambda a, b_: np.where(is_st[:, None], a, b_) if a.ndim == 2 else np.where(is_st, a, b_)  # noqa: E731
        out[f"{side}_thigh"] = (sel(pts["knee_st"], pts["knee_sw"]), sel(b[:, 1], b[:, 3]))
        out[f"{side}_shank"] = (sel(pts["ankle_st"], pts["ankle_sw"]), sel(b[:, 0], b[:, 4]))
        out[f"{side}_foot"] = (sel(pts["ankle_st"], pts["ankle_sw"]), sel(b[:, 6], b[:, 5]))
        out[f"{side}_contact"] = (sel(pts["contact_st"], pts["contact_sw"]), None)
    out["com"] = (pts["com"], None)
    return out


def marker_trajectories(layout: MarkerLayout, poses: dict) -> np.ndarray:
    """Lab-frame marker positions (n, n_markers, 3), m (no noise).

    Parameters
    ----------
    layout : MarkerLayout
        Markers in segment frames.
    poses : dict
        From :func:`segment_poses`.

    Returns
    -------
    ndarray, shape (n, n_markers, 3)
    """
    n = poses["hat"][0].shape[0]
    out = np.empty((n, len(layout.labels), 3))
    for j, seg in enumerate(layout.segment):
        o, beta = poses[seg]
        c, s = _rot2(beta)
        lx, ly, lz = layout.local[j]
        out[:, j, 0] = o[:, 0] + c * lx - s * ly
        out[:, j, 1] = o[:, 1] + s * lx + c * ly
        out[:, j, 2] = lz
    return out


def lab_to_c3d(xyz: np.ndarray) -> np.ndarray:
    """Lab (x forward, y up, z right) to Vicon C3D axes (X forward, Y left, Z up); same unit."""
    out = np.empty_like(xyz)
    out[..., 0] = xyz[..., 0]
    out[..., 1] = -xyz[..., 2]
    out[..., 2] = xyz[..., 1]
    return out


def ankle_frames(markers: np.ndarray, labels: tuple, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The pipeline's ankle frame of one foot, built from the (noise-free) markers.

    Origin at the lateral ankle marker (no medial marker in Plug-in Gait), x
    from the heel to the toe marker, y up when the foot is flat, z = x × y
    (docs/forcelog.md §3).

    Parameters
    ----------
    markers : ndarray, shape (n, n_markers, 3)
        Lab-frame markers, m.
    labels : tuple of str
        Marker labels.
    side : {"left", "right"}
        Foot.

    Returns
    -------
    rot : ndarray, shape (n, 3, 3)
        Columns: the frame's axes in lab coordinates.
    origin : ndarray, shape (n, 3)
        m, lab frame.
    """
    P = "L" if side == "left" else "R"
    ank = markers[:, labels.index(f"{P}ANK")]
    hee = markers[:, labels.index(f"{P}HEE")]
    toe = markers[:, labels.index(f"{P}TOE")]
    x = toe - hee
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    z = np.cross(x, np.array([0.0, 1.0, 0.0]))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1), ank


def foot_forces(forces: np.ndarray, stance_right: np.ndarray, mode: list) -> dict:
    """Per physical foot, the contact force ``(F_x, F_n)`` on the foot, N (0 in swing).

    Parameters
    ----------
    forces : ndarray, shape (n, 4)
        ``[F_x_st, F_n_st, F_x_sw, F_n_sw]``.
    stance_right : ndarray of bool, shape (n,)
        Stance label is the right leg.
    mode : list of str
        Contact mode per sample (unused; forces of a free foot are 0).

    Returns
    -------
    dict
        ``{"left": (n, 2), "right": (n, 2)}``.
    """
    r = stance_right[:, None]
    right = np.where(r, forces[:, 0:2], forces[:, 2:4])
    left = np.where(r, forces[:, 2:4], forces[:, 0:2])
    return {"left": left, "right": right}


def contact_points(poses: dict) -> dict:
    """World contact points of each foot (lowest point of its sole circle), (n, 3) m, lab."""
    out = {}
    for side in ("left", "right"):
        c2 = poses[f"{side}_contact"][0]
        z = JOINT_Z if side == "right" else -JOINT_Z
        out[side] = np.column_stack([c2[:, 0], np.maximum(c2[:, 1], 0.0), np.full(c2.shape[0], z)])
    return out
