"""Sagittal kinematics of the 7-link model: joint centres, segment angles, q1..q7.

Frame and sign convention
-------------------------
The standard lab frame has x forward (walking direction), y up and
z = x × y, which points to the walker's **right**. ``docs/model.md`` §1.1
measures every angle counter-clockwise positive "with z out of the page":
an observer on the +z side, i.e. standing on the walker's right and looking
towards -z (to the walker's left), sees x pointing to the right of the page
and y up, so counter-clockwise on the page is the right-handed rotation
about +z. The walker moves to the right of the page.

A segment angle ``beta`` is the angle of the segment's body axis from the
lab axes, right-handed about +z:

* shank, thigh, HAT ("up" segments): the body y axis runs from the distal to
  the proximal point (ankle→knee, knee→hip, mid-hip→trunk top) and equals
  ``e(beta) = (-sin beta, cos beta)``, so ``beta = atan2(-u_x, u_y)``. A
  segment leaning back (proximal point behind the distal one) has
  ``beta > 0``: the stance shank at heel strike, with the knee behind the
  ankle, is positive (model.md §1.2).
* foot: the body x axis runs from the heel marker to the toe marker
  (rotated by ``foot_pitch_offset_rad``), ``(cos beta, sin beta)``, so
  ``beta = atan2(f_y, f_x)``; toes up is positive.
* pelvis (clinical hip angle only): its x axis runs from the posterior
  pelvis point (mid-PSIS or SACR) to the mid-ASIS point; posterior tilt
  (ASIS up) is positive.

Only the x and y components enter, i.e. every point is projected on the
lab's sagittal (x-y) plane. With ``plane="progression"`` the points are first
rotated about the vertical so that the pelvis's overall horizontal
displacement points along +x (for recordings whose lab frame is not aligned
with the walk).

Generalized coordinates (model.md §1.2), with S = stance, W = swing side::

    q1 = beta_SS              q5 = beta_WT - beta_WS   (swing knee flexion)
    q2 = beta_ST - beta_SS    q6 = beta_WF - beta_WS   (swing ankle dorsiflexion)
    q3 = beta_ST - beta_HAT   q7 = beta_SF - beta_SS   (stance ankle dorsiflexion)
    q4 = beta_WT - beta_HAT

Differences are wrapped to (-pi, pi]. The stance side of each frame comes
from the events (:func:`slippipe.gait.events.stance_side`: the leg of the latest
foot strike, relabelled at touchdown; a foot that slips from touchdown in
double stance becomes the stance leg when the other foot lifts off, as in
model.md §8.2).

Clinical angles per side (rad, flexion and dorsiflexion positive)::

    hip   = beta_thigh - beta_pelvis
    knee  = beta_thigh - beta_shank
    ankle = beta_foot  - beta_shank

Joint centres
-------------
* Hip: Harrington et al. (2007, *J Biomech* 40:595-602), regression on pelvis
  width PW (inter-ASIS distance) and depth PD (mid-ASIS to mid-PSIS, or to
  SACR), in the pelvis frame (origin mid-ASIS; x anterior, y superior,
  z right; ISB): ``x = -0.24 PD - 9.9 mm``, ``y = -0.30 PW - 10.9 mm``,
  ``z = ±(0.33 PW + 7.3 mm)`` (+ right, - left). PW and PD are the trial
  medians (the pelvis is rigid).
* Knee and ankle: the mid-point of the lateral and medial markers when the
  medial marker is there. With only the lateral marker (Plug-in Gait), the
  centre is the lateral marker moved medially by half the joint width plus
  the marker radius (defaults: knee 0.100 m and ankle 0.070 m, typical adult
  widths, and Plug-in Gait's 14 mm marker diameter; set the subject's
  measured widths in :class:`KinematicsParams`), along the pelvis's
  mediolateral axis. This replaces Plug-in Gait's chord function (which
  needs the thigh/tibia wands and the static trial): the offset is
  perpendicular to the sagittal plane up to the pelvis's transverse
  rotation, so it changes the sagittal coordinates by at most
  ``offset * sin(rotation)`` (about 5 mm at 5 degrees).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import SlippipeError, SlippipeWarning
from ..methods.filtering import FilterParams, clean_markers
from .markersets import KEYS_KINEMATICS, MarkerSet, ResolvedMarkers, resolve_markers
from ..trial import SIDES, Channel, Group, Table, Trial

__all__ = [
    "KinematicsParams",
    "Sagittal",
    "KinematicsResult",
    "hip_joint_centres",
    "pelvis_frame",
    "segment_angle_up",
    "segment_angle_forward",
    "wrap_angle",
    "q_from_segment_angles",
    "compute_sagittal",
    "compute_kinematics",
    "clinical_flexion",
    "KinematicsParameterError",
    "SEGMENTS",
    "Q_NAMES",
]

STAGE_VERSION = 1
#: Names of the generalized coordinates.
Q_NAMES = ("q1", "q2", "q3", "q4", "q5", "q6", "q7")
#: Segment-angle names stored in /kinematics/segment_angles.
SEGMENTS = ("hat", "pelvis", "left_thigh", "left_shank", "left_foot", "right_thigh", "right_shank", "right_foot")

_HARRINGTON = {"x": (-0.24, -0.0099), "y": (-0.30, -0.0109), "z": (0.33, 0.0073)}


@dataclass(frozen=True)
class KinematicsParams:
    """Parameters of :func:`compute_kinematics`.

    Parameters
    ----------
    markerset : MarkerSet, str, mapping or None, default None
        Marker set (None: built-in Plug-in Gait); see
        :func:`slippipe.gait.markersets.load_markerset`.
    filter : FilterParams, default FilterParams()
        Gap filling and low-pass filter of the markers (6 Hz, order 4
        zero-lag, gaps up to 10 frames).
    plane : {"lab", "progression"}, default "lab"
        Sagittal plane: the lab x-y plane, or the vertical plane through the
        pelvis's overall horizontal displacement.
    knee_width_m : float, default 0.100
        Knee width used when the medial knee marker is missing, m.
    ankle_width_m : float, default 0.070
        Ankle width used when the medial ankle marker is missing, m.
    marker_diameter_m : float, default 0.014
        Marker diameter, m.
    foot_pitch_offset_rad : tuple of float, default (0.0, 0.0)
        (left, right) rotation added to the heel-toe direction to give the
        foot's x axis (rad, toes up positive), e.g. from a static trial so
        that the foot angle is 0 in neutral standing.
    """

    markerset: "MarkerSet | str | Mapping | None" = None
    filter: FilterParams = FilterParams()
    plane: str = "lab"
    knee_width_m: float = 0.100
    ankle_width_m: float = 0.070
    marker_diameter_m: float = 0.014
    foot_pitch_offset_rad: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if self.plane not in ("lab", "progression"):
            hint = " Did you mean 'progression'?" if self.plane.startswith("p") else ""
            raise KinematicsParameterError(f"plane must be 'lab' or 'progression', got {self.plane!r}.{hint}")
        for name in ("knee_width_m", "ankle_width_m", "marker_diameter_m"):
            if not getattr(self, name) >= 0:
                raise KinematicsParameterError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if len(self.foot_pitch_offset_rad) != 2:
            raise KinematicsParameterError(
                f"foot_pitch_offset_rad must be (left, right), got {self.foot_pitch_offset_rad!r}")

    def to_attrs(self) -> dict[str, object]:
        """The parameters as a JSON-able dict (without the marker set)."""
        return {
            "plane": self.plane,
            "knee_width_m": self.knee_width_m,
            "ankle_width_m": self.ankle_width_m,
            "marker_diameter_m": self.marker_diameter_m,
            "foot_pitch_offset_rad": {"left": self.foot_pitch_offset_rad[0], "right": self.foot_pitch_offset_rad[1]},
            "hip_joint_centre": "Harrington et al. 2007 (PW, PD regression)",
        }


class KinematicsParameterError(SlippipeError, ValueError):
    """A kinematics parameter is out of range."""


# ----------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi].

    Parameters
    ----------
    a : ndarray
        Angles in rad.

    Returns
    -------
    ndarray
        Same angles in (-pi, pi], rad; NaN stays NaN.
    """
    a = np.asarray(a, dtype=float)
    with np.errstate(invalid="ignore"):
        w = np.mod(a + np.pi, 2 * np.pi) - np.pi
        return np.where(w == -np.pi, np.pi, w)


def segment_angle_up(distal: np.ndarray, proximal: np.ndarray) -> np.ndarray:
    """Sagittal angle of a segment whose body y axis runs distal → proximal.

    Parameters
    ----------
    distal, proximal : ndarray, shape (n, 3) or (n, 2)
        Points in m; only x (forward) and y (up) are used.

    Returns
    -------
    ndarray, shape (n,)
        ``beta = atan2(-u_x, u_y)`` with ``u = proximal - distal``, rad,
        counter-clockwise positive about +z (leaning back is positive).
    """
    u = np.asarray(proximal, dtype=float) - np.asarray(distal, dtype=float)
    return np.arctan2(-u[..., 0], u[..., 1])


def segment_angle_forward(rear: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Sagittal angle of a segment whose body x axis runs rear → front.

    Parameters
    ----------
    rear, front : ndarray, shape (n, 3) or (n, 2)
        Points in m; only x and y are used.

    Returns
    -------
    ndarray, shape (n,)
        ``beta = atan2(f_y, f_x)`` with ``f = front - rear``, rad (front up
        is positive).
    """
    f = np.asarray(front, dtype=float) - np.asarray(rear, dtype=float)
    return np.arctan2(f[..., 1], f[..., 0])


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def pelvis_frame(asis_left: np.ndarray, asis_right: np.ndarray, posterior: np.ndarray) -> np.ndarray:
    """Pelvis axes (ISB: x anterior, y superior, z right) in the lab frame.

    Parameters
    ----------
    asis_left, asis_right, posterior : ndarray, shape (n, 3)
        LASI, RASI and the posterior point (mid-PSIS or SACR), m, lab frame.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        Columns are the pelvis x, y, z axes in the lab frame (unit vectors):
        z from LASI to RASI, x the part of (mid-ASIS - posterior)
        perpendicular to z, y = z × x.
    """
    z = _unit(asis_right - asis_left)
    d = 0.5 * (asis_left + asis_right) - posterior
    x = _unit(d - np.sum(d * z, axis=-1, keepdims=True) * z)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def hip_joint_centres(asis_left: np.ndarray, asis_right: np.ndarray, posterior: np.ndarray) -> dict[str, np.ndarray]:
    """Hip joint centres by the Harrington et al. (2007) regression.

    In the pelvis frame of :func:`pelvis_frame` (origin mid-ASIS), with PW
    the inter-ASIS distance and PD the mid-ASIS to posterior-point depth
    (both the medians over the frames, m)::

        x = -0.24 PD - 0.0099,  y = -0.30 PW - 0.0109,  z = ±(0.33 PW + 0.0073)

    (+z right hip, -z left hip).

    Parameters
    ----------
    asis_left, asis_right, posterior : ndarray, shape (n, 3)
        LASI, RASI and mid-PSIS (or SACR), m, lab frame.

    Returns
    -------
    dict
        ``"left"``, ``"right"``: ndarray (n, 3), m, lab frame;
        ``"pw_m"``, ``"pd_m"``: the pelvis width and depth used (float).
    """
    axes = pelvis_frame(asis_left, asis_right, posterior)
    origin = 0.5 * (asis_left + asis_right)
    pw_t = np.linalg.norm(asis_right - asis_left, axis=-1)
    d = origin - posterior
    pd_t = np.abs(np.sum(d * axes[..., 0], axis=-1))
    pw = float(np.nanmedian(pw_t)) if np.any(np.isfinite(pw_t)) else np.nan
    pd = float(np.nanmedian(pd_t)) if np.any(np.isfinite(pd_t)) else np.nan
    out: dict[str, np.ndarray] = {"pw_m": pw, "pd_m": pd}
    for side, sz in (("right", 1.0), ("left", -1.0)):
        local = np.array([
            _HARRINGTON["x"][0] * pd + _HARRINGTON["x"][1],
            _HARRINGTON["y"][0] * pw + _HARRINGTON["y"][1],
            sz * (_HARRINGTON["z"][0] * pw + _HARRINGTON["z"][1]),
        ])
        out[side] = origin + np.einsum("nij,j->ni", axes, local)
    return out


def q_from_segment_angles(beta: Mapping[str, np.ndarray], stance: np.ndarray) -> np.ndarray:
    """Generalized coordinates q1..q7 from segment angles and the stance side.

    Parameters
    ----------
    beta : mapping of str to ndarray, shape (n,)
        Segment angles in rad: ``"hat"``, ``"<side>_thigh"``,
        ``"<side>_shank"``, ``"<side>_foot"`` for both sides.
    stance : ndarray of str, shape (n,)
        ``"left"``, ``"right"`` or ``""`` (unknown: q is NaN).

    Returns
    -------
    ndarray, shape (n, 7)
        q1..q7 in rad (model.md §1.2), differences wrapped to (-pi, pi].
    """
    stance = np.asarray(stance)
    n = stance.shape[0]
    q = np.full((n, 7), np.nan)
    for s, w in (("left", "right"), ("right", "left")):
        m = stance == s
        if not np.any(m):
            continue
        ss, st, sf = beta[f"{s}_shank"][m], beta[f"{s}_thigh"][m], beta[f"{s}_foot"][m]
        ws, wt, wf = beta[f"{w}_shank"][m], beta[f"{w}_thigh"][m], beta[f"{w}_foot"][m]
        hat = beta["hat"][m]
        q[m, 0] = wrap_angle(ss)
        q[m, 1] = wrap_angle(st - ss)
        q[m, 2] = wrap_angle(st - hat)
        q[m, 3] = wrap_angle(wt - hat)
        q[m, 4] = wrap_angle(wt - ws)
        q[m, 5] = wrap_angle(wf - ws)
        q[m, 6] = wrap_angle(sf - ss)
    return q


# ----------------------------------------------------------------------------------------------
# Sagittal kinematics (everything that does not need the events)
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sagittal:
    """Filtered markers, joint centres and segment angles of one trial.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Frame times, s.
    points : dict of str to ndarray, shape (n, 3)
        Filtered marker-set points and joint centres in m, lab frame:
        ``pelvis_centre``, ``mid_asis``, ``posterior_pelvis``, ``mid_hip``,
        ``trunk_top`` (when present), ``<side>_hip``, ``<side>_knee``,
        ``<side>_ankle``, ``<side>_heel``, ``<side>_toe``.
    angles : dict of str to ndarray, shape (n,)
        Segment angles (:data:`SEGMENTS`) in rad.
    rotation : ndarray, shape (3, 3)
        Rotation from the lab frame to the frame whose x-y plane is the
        sagittal plane used (identity for ``plane="lab"``).
    direction : float
        +1 if the pelvis moves towards +x of that frame over the trial, else -1.
    gap_report : Table
        Per-marker gap and filter report (:func:`slippipe.methods.filtering.clean_markers`).
    resolved : ResolvedMarkers
        Which trial labels were used for each marker-set key.
    params : KinematicsParams
        Parameters used.
    rate_hz : float
        Frame rate, Hz.
    pelvis_size_m : dict
        ``{"pw_m": ..., "pd_m": ...}`` used by the hip regression.
    """

    time: np.ndarray
    points: dict[str, np.ndarray]
    angles: dict[str, np.ndarray]
    rotation: np.ndarray
    direction: float
    gap_report: Table
    resolved: ResolvedMarkers
    params: KinematicsParams
    rate_hz: float
    pelvis_size_m: dict[str, float] = field(default_factory=dict)

    def sagittal_xy(self, name: str) -> np.ndarray:
        """A point in the sagittal-plane frame.

        Parameters
        ----------
        name : str
            Key of :attr:`points`.

        Returns
        -------
        ndarray, shape (n, 2)
            (x forward, y up) in m, in the frame rotated by :attr:`rotation`.
        """
        p = self.points[name] @ self.rotation.T
        return p[:, :2]


def _heading_rotation(pelvis: np.ndarray) -> np.ndarray:
    ok = np.all(np.isfinite(pelvis), axis=1)
    if ok.sum() < 2:
        return np.eye(3)
    idx = np.flatnonzero(ok)
    d = pelvis[idx[-1]] - pelvis[idx[0]]
    if np.hypot(d[0], d[2]) < 1e-6:
        return np.eye(3)
    # rotation about +y taking (dx, dz) onto +x: angle a with R @ d = (|d|, ., 0)
    a = np.arctan2(-d[2], d[0])  # heading measured about +y (right-handed)
    c, s = np.cos(a), np.sin(a)
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return ry.T  # inverse: brings heading to +x


def compute_sagittal(trial: Trial, *, params: KinematicsParams = KinematicsParams()) -> Sagittal:
    """Filter the markers and compute joint centres and sagittal segment angles.

    Parameters
    ----------
    trial : Trial
        Markers in m, standard lab frame.
    params : KinematicsParams, default KinematicsParams()
        Marker set, filter, plane and joint-centre options.

    Returns
    -------
    Sagittal

    Raises
    ------
    MarkerSetError
        If required markers are missing (one message listing all of them).
    """
    xyz_all = trial.points.channels["xyz"].data
    labels = trial.marker_labels
    resolved = resolve_markers(labels, params.markerset, keys=KEYS_KINEMATICS, xyz=xyz_all, trial_id=trial.trial_id)
    used = resolved.used_indices()
    rate = float(trial.points.rate_hz)
    time = np.asarray(trial.points.time, dtype=float)
    clean, report = clean_markers(xyz_all[:, used, :], [labels[i] for i in used], fs_hz=rate,
                                  params=params.filter, time=time)
    xyz = np.full_like(xyz_all, np.nan, dtype=float)
    xyz[:, used, :] = clean
    pos = {k: resolved.position(xyz, k) for k in resolved.indices}

    lasi, rasi, post = pos["pelvis.asis_left"], pos["pelvis.asis_right"], pos["pelvis.posterior"]
    hips = hip_joint_centres(lasi, rasi, post)
    axes = pelvis_frame(lasi, rasi, post)
    lateral_right = axes[..., 2]  # pelvis z: towards the right
    pts: dict[str, np.ndarray] = {
        "mid_asis": 0.5 * (lasi + rasi),
        "posterior_pelvis": post,
        "pelvis_centre": 0.5 * (0.5 * (lasi + rasi) + post),
        "left_hip": hips["left"],
        "right_hip": hips["right"],
        "mid_hip": 0.5 * (hips["left"] + hips["right"]),
    }
    r_marker = 0.5 * params.marker_diameter_m
    for side in SIDES:
        # medial direction: towards -z for the right side, +z for the left
        medial = -lateral_right if side == "right" else lateral_right
        for joint, width in (("knee", params.knee_width_m), ("ankle", params.ankle_width_m)):
            lat = pos[f"{side}.{joint}_lateral"]
            if resolved.has(f"{side}.{joint}_medial"):
                centre = 0.5 * (lat + pos[f"{side}.{joint}_medial"])
            else:
                centre = lat + (0.5 * width + r_marker) * medial
            pts[f"{side}_{joint}"] = centre
        pts[f"{side}_heel"] = pos[f"{side}.heel"]
        pts[f"{side}_toe"] = pos[f"{side}.toe"]
    has_trunk = resolved.has("trunk.top")
    if has_trunk:
        pts["trunk_top"] = pos["trunk.top"]

    rot = np.eye(3) if params.plane == "lab" else _heading_rotation(pts["pelvis_centre"])
    sag = {k: v @ rot.T for k, v in pts.items()}
    pc = sag["pelvis_centre"][:, 0]
    okp = np.flatnonzero(np.isfinite(pc))
    direction = 1.0 if okp.size < 2 or pc[okp[-1]] >= pc[okp[0]] else -1.0
    if direction < 0:
        warnings.warn(
            f"trial {trial.trial_id!r}: the pelvis moves towards -x; sagittal angles assume walking towards +x. "
            "Use KinematicsParams(plane='progression') or a reader lab frame with x forward.",
            SlippipeWarning, stacklevel=2,
        )
    angles: dict[str, np.ndarray] = {}
    n = time.size
    angles["hat"] = (segment_angle_up(sag["mid_hip"], sag["trunk_top"]) if has_trunk else np.full(n, np.nan))
    angles["pelvis"] = segment_angle_forward(sag["posterior_pelvis"], sag["mid_asis"])
    for i, side in enumerate(SIDES):
        angles[f"{side}_thigh"] = segment_angle_up(sag[f"{side}_knee"], sag[f"{side}_hip"])
        angles[f"{side}_shank"] = segment_angle_up(sag[f"{side}_ankle"], sag[f"{side}_knee"])
        angles[f"{side}_foot"] = wrap_angle(
            segment_angle_forward(sag[f"{side}_heel"], sag[f"{side}_toe"]) + params.foot_pitch_offset_rad[i])
    return Sagittal(time=time, points=pts, angles=angles, rotation=rot, direction=direction, gap_report=report,
                    resolved=resolved, params=params, rate_hz=rate, pelvis_size_m={"pw_m": hips["pw_m"],
                                                                                    "pd_m": hips["pd_m"]})


def clinical_flexion(angles: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Clinical hip, knee and ankle flexion per side from segment angles.

    Parameters
    ----------
    angles : mapping of str to ndarray, shape (n,)
        Segment angles in rad (``pelvis``, ``<side>_thigh``,
        ``<side>_shank``, ``<side>_foot``).

    Returns
    -------
    dict of str to ndarray, shape (n,)
        ``<side>_hip`` (thigh - pelvis), ``<side>_knee`` (thigh - shank),
        ``<side>_ankle`` (foot - shank), rad, flexion and dorsiflexion
        positive.
    """
    out = {}
    for side in SIDES:
        out[f"{side}_hip"] = wrap_angle(angles[f"{side}_thigh"] - angles["pelvis"])
        out[f"{side}_knee"] = wrap_angle(angles[f"{side}_thigh"] - angles[f"{side}_shank"])
        out[f"{side}_ankle"] = wrap_angle(angles[f"{side}_foot"] - angles[f"{side}_shank"])
    return out


# ----------------------------------------------------------------------------------------------
# Full kinematics stage
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KinematicsResult:
    """Output of :func:`compute_kinematics`.

    Parameters
    ----------
    sagittal : Sagittal
        Filtered points, joint centres and segment angles.
    q : ndarray, shape (n, 7)
        q1..q7 in rad (model.md §1.2); NaN where the stance side is unknown
        or a marker is missing.
    stance : ndarray of str, shape (n,)
        Stance side per frame (``""`` unknown).
    flexion : dict of str to ndarray, shape (n,)
        Clinical angles ``<side>_<joint>`` in rad.
    x_s : dict of str to ndarray, shape (n,)
        Model-consistent slip coordinate of each foot (m, sagittal x), reset
        at each of its strikes; NaN outside its stance.
    events : EventsResult
        Events, phases, slips and steps used.
    """

    sagittal: Sagittal
    q: np.ndarray
    stance: np.ndarray
    flexion: dict[str, np.ndarray]
    x_s: dict[str, np.ndarray]
    events: object

    @property
    def time(self) -> np.ndarray:
        """Frame times, s."""
        return self.sagittal.time

    def to_group(self) -> Group:
        """The ``/kinematics`` group."""
        sag = self.sagittal
        items: dict[str, object] = {
            "time": Channel(sag.time, "s"),
            "q": Channel(self.q, "rad", "sagittal", Q_NAMES,
                         attrs={"convention": "docs/model.md §1.2; angles counter-clockwise positive about lab +z "
                                              "(seen from the walker's right)"}),
            "stance_side": Channel(np.asarray(self.stance, dtype=str), "1"),
            "flexion": Group({k: Channel(v, "rad", None, attrs={"convention": "flexion/dorsiflexion positive"})
                              for k, v in self.flexion.items()},
                             attrs={"definition": "hip = thigh - pelvis, knee = thigh - shank, ankle = foot - shank "
                                                  "(sagittal segment angles)"}),
            "segment_angles": Group({k: Channel(v, "rad", "sagittal") for k, v in sag.angles.items()},
                                    attrs={"definition": "up segments atan2(-u_x, u_y), foot/pelvis atan2(f_y, f_x); "
                                                         "counter-clockwise positive about +z"}),
            "joint_centres": Group({k: Channel(v, "m", "lab", ("x", "y", "z")) for k, v in sag.points.items()},
                                   attrs={"hip": "Harrington et al. 2007",
                                          "pelvis_width_m": sag.pelvis_size_m.get("pw_m", np.nan),
                                          "pelvis_depth_m": sag.pelvis_size_m.get("pd_m", np.nan)}),
            "x_s": Group({k: Channel(v, "m", "sagittal") for k, v in self.x_s.items()},
                         attrs={"definition": "x_s = ankle_x + (Rot(phi) c)_x + R (phi - phi0), phi0 at strike "
                                              "(docs/model.md §5)"}),
            "gap_report": sag.gap_report,
        }
        params = {
            "kinematics": sag.params.to_attrs(),
            "filter": sag.params.filter.to_attrs(fs_hz=sag.rate_hz),
            "markerset": sag.resolved.markerset.to_attrs(),
            "markers_used": sag.resolved.to_attrs(),
            "sagittal_rotation": sag.rotation,
            "direction": sag.direction,
        }
        ev = self.events
        if ev is not None:
            params["events"] = ev.params_attrs()
        return Group(items, attrs={"stage_version": STAGE_VERSION, "params": params, "inputs": ["raw"],
                                   "angle_unit": "rad"})

    def groups(self) -> dict[str, object]:
        """All stage groups: ``kinematics``, ``events``, ``phases``, ``steps``."""
        out: dict[str, object] = {"kinematics": self.to_group()}
        if self.events is not None:
            out.update(self.events.to_groups())
        return out


def compute_kinematics(
    trial: Trial,
    *,
    events=None,
    params: KinematicsParams = KinematicsParams(),
    event_params=None,
) -> KinematicsResult:
    """Sagittal kinematics of the 7-link model for one trial.

    Parameters
    ----------
    trial : Trial
        Markers in m, standard lab frame; force plates on the analog clock.
    events : EventsResult, sequence of Event, or None, default None
        Gait events. None detects them (:func:`slippipe.gait.events.compute_events`
        with ``event_params``); a sequence of :class:`~slippipe.trial.Event`
        (kinds ``foot_strike``, ``foot_off``, ``slip_start``, ``slip_end``)
        uses them as given.
    params : KinematicsParams, default KinematicsParams()
        Marker set, filter and joint-centre options.
    event_params : EventParams or None, default None
        Event-detection options (None: defaults).

    Returns
    -------
    KinematicsResult
        With ``groups()`` giving the ``/kinematics``, ``/events``,
        ``/phases`` and ``/steps`` trees.

    Raises
    ------
    MarkerSetError
        If required markers are missing.
    """
    from . import events as ev_mod  # local import: events builds on this module

    sag = compute_sagittal(trial, params=params)
    if events is None or not isinstance(events, ev_mod.EventsResult):
        evr = ev_mod.compute_events(trial, sagittal=sag, params=event_params or ev_mod.EventParams(),
                                    events=None if events is None else tuple(events))
    else:
        evr = events
    stance = ev_mod.stance_side(sag.time, evr.events)
    q = q_from_segment_angles(sag.angles, stance)
    flex = clinical_flexion(sag.angles)
    return KinematicsResult(sagittal=sag, q=q, stance=stance, flexion=flex, x_s=evr.x_s, events=evr)
