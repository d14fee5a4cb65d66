"""Static calibration trials: recognise them, calibrate the subject, apply it to the walks.

Labs record a standing trial per session; Plug-in Gait and pyCGM2 calibrate
their models from it. slippipe takes from it:

* the **foot offsets**: the heel-to-toe pitch of each foot in quiet standing,
  so that the foot angle is 0 with the foot flat on the floor (Plug-in Gait's
  "foot flat" static plantar-flexion offset). Without it, the ankle angle
  carries the markers' heel-toe height difference (up to 15 degrees on the
  public Plug-in Gait walks);
* the **segment lengths** from the joint centres (thigh: hip to knee, shank:
  knee to ankle, foot: heel to toe marker) and the **leg length** (hip joint
  centre to the floor under the ankle: hip-knee + knee-ankle + ankle height
  above the floor), medians over the standing frames. The floor is the
  plates' top surface, else the lab's y = 0;
* the **body mass** from the plates: total vertical force / g over the
  frames where both feet are on plates (heel and toe markers inside a plate
  outline), else NaN with the reason;
* the **height** from the head markers (``*FHD``/``*BHD``/``HEAD``/``VERTEX``
  labels): their highest point plus ``head_top_offset_m`` (default 0.05 m,
  head band to vertex; on the two public Plug-in Gait subjects with a
  measured height this gives -1.4 and +1.4 cm), else NaN with the reason.

A static trial is recognised (:func:`is_static_trial`) by its name (a
``static``/``cal``/``calib``/``standing`` token, or BIDS ``task-static`` /
``task-cal*``), or by its data: the pelvis travels less than
``max_travel_m`` (0.10 m) and no heel moves more than ``max_step_m``
(0.05 m).

The calibration is applied through the kinematics parameters
(:meth:`Calibration.apply`), which then record the static trial's id.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..trial import SIDES, Group, Trial
from .sagittal import KinematicsParams, compute_sagittal

__all__ = ["Calibration", "is_static_trial", "find_static_trial", "compute_static_calibration", "GRAVITY_M_S2"]

GRAVITY_M_S2 = 9.80665
_NAME = re.compile(r"(^|[^a-z])(static|statique|cal|calib|calibration|standing|stand)([^a-z]|\d|$)")
_HEAD = re.compile(r"(fhd|bhd|head|vertex|top_?head)$")


def is_static_trial(trial: Trial, *, max_travel_m: float = 0.10, max_step_m: float = 0.05) -> tuple[bool, str]:
    """Whether a trial is a static (standing) calibration trial, and why.

    Parameters
    ----------
    trial : Trial
        Any trial.
    max_travel_m : float, default 0.10
        Largest net horizontal travel of the pelvis markers' centroid of a
        static trial, m.
    max_step_m : float, default 0.05
        Largest horizontal range of any heel marker in a static trial, m.

    Returns
    -------
    is_static : bool
    reason : str
        ``"name: ..."``, ``"BIDS task ..."``, ``"data: ..."`` or why not.
    """
    name = str(trial.trial_id).lower()
    m = re.search(r"task-([a-z0-9]+)", name)
    if m:
        task = m.group(1)
        if task.startswith(("static", "cal", "stand")):
            return True, f"BIDS task {task!r}"
        return False, f"BIDS task {task!r} is not a static task"
    if _NAME.search(name):
        return True, f"name {trial.trial_id!r}"
    xyz = np.asarray(trial.points.channels["xyz"].data, dtype=float)
    labels = [lab.rsplit(":", 1)[-1].upper() for lab in trial.marker_labels]
    if xyz.shape[0] < 2:
        return False, "fewer than 2 frames"
    pel = [i for i, lab in enumerate(labels) if lab in ("LASI", "RASI", "L.ASIS", "R.ASIS", "LPSI", "RPSI", "SACR",
                                                        "L.PSIS", "R.PSIS")]
    heels = [i for i, lab in enumerate(labels) if lab in ("LHEE", "RHEE", "L.HEEL", "R.HEEL", "LCAL", "RCAL")]
    if not pel or not heels:
        return False, "no pelvis or heel markers to judge by the data"
    c = np.nanmean(xyz[:, pel, :], axis=1)
    ok = np.flatnonzero(np.all(np.isfinite(c), axis=1))
    if ok.size < 2:
        return False, "pelvis markers not seen"
    travel = float(np.hypot(*(c[ok[-1]] - c[ok[0]])[[0, 2]]))
    steps = [float(np.nanmax(np.ptp(xyz[np.all(np.isfinite(xyz[:, i, :]), axis=1)][:, i, :][:, [0, 2]], axis=0)))
             for i in heels if np.sum(np.all(np.isfinite(xyz[:, i, :]), axis=1)) >= 2]
    step = max(steps) if steps else np.inf
    if travel < max_travel_m and step < max_step_m:
        return True, f"data: pelvis travels {travel:.3f} m, heels move {step:.3f} m"
    return False, f"data: pelvis travels {travel:.2f} m, heels move {step:.2f} m"


def find_static_trial(trials: Sequence[Trial]) -> tuple[Trial | None, str]:
    """The static trial of a session: the first named one, else the first whose data say so.

    Parameters
    ----------
    trials : sequence of Trial
        The session's trials.

    Returns
    -------
    trial : Trial or None
    reason : str
        Why it was chosen, or why none was.
    """
    judged = [(t, *is_static_trial(t)) for t in trials]
    for t, ok, why in judged:
        if ok and not why.startswith("data"):
            return t, why
    for t, ok, why in judged:
        if ok:
            return t, why
    return None, f"no static trial among {len(trials)} trials (by name, BIDS task or data)"


@dataclass(frozen=True)
class Calibration:
    """A subject's calibration from a static trial.

    Parameters
    ----------
    source : str
        The static trial's id.
    foot_pitch_offset_rad : tuple of float
        (left, right) offsets added to the heel-toe pitch so that the foot
        angle is 0 in standing, rad.
    segment_lengths_m : dict of str to float
        ``<side>_thigh``, ``<side>_shank``, ``<side>_foot``, m.
    leg_length_m : dict of str to float
        Per side, hip joint centre to the floor under the ankle, m.
    mass_kg : float
        Body mass from the plates, kg (NaN when not measured).
    mass_source : str
        How the mass was found, or why not.
    height_m : float
        Body height from the head markers, m (NaN when not measured).
    height_source : str
        How the height was found, or why not.
    n_frames : int
        Standing frames used.
    """

    source: str
    foot_pitch_offset_rad: tuple[float, float]
    segment_lengths_m: dict[str, float] = field(default_factory=dict)
    leg_length_m: dict[str, float] = field(default_factory=dict)
    mass_kg: float = float("nan")
    mass_source: str = ""
    height_m: float = float("nan")
    height_source: str = ""
    n_frames: int = 0

    def apply(self, params: KinematicsParams = KinematicsParams()) -> KinematicsParams:
        """Kinematics parameters with this calibration's foot offsets.

        Parameters
        ----------
        params : KinematicsParams, default KinematicsParams()
            The parameters to calibrate.

        Returns
        -------
        KinematicsParams
            A copy with ``foot_pitch_offset_rad`` and ``calibration_source``
            set.
        """
        return dataclasses.replace(params, foot_pitch_offset_rad=tuple(float(v) for v in self.foot_pitch_offset_rad),
                                   calibration_source=self.source)

    def to_group(self) -> Group:
        """The ``/calibration`` group (attributes only, SI units in the names)."""
        attrs: dict[str, object] = {"source": self.source, "mass_kg": float(self.mass_kg),
                                    "mass_source": self.mass_source, "height_m": float(self.height_m),
                                    "height_source": self.height_source, "n_frames": int(self.n_frames),
                                    "foot_pitch_offset_left_rad": float(self.foot_pitch_offset_rad[0]),
                                    "foot_pitch_offset_right_rad": float(self.foot_pitch_offset_rad[1]),
                                    "definition": "docs: slippipe.gait.static"}
        for k, v in self.segment_lengths_m.items():
            attrs[f"length_{k}_m"] = float(v)
        for k, v in self.leg_length_m.items():
            attrs[f"leg_length_{k}_m"] = float(v)
        return Group({}, attrs)

    @classmethod
    def from_group(cls, group: Group) -> "Calibration":
        """Inverse of :meth:`to_group`.

        Parameters
        ----------
        group : Group
            As written by :meth:`to_group` (possibly read back from HDF5).

        Returns
        -------
        Calibration
        """
        a = group.attrs
        seg = {k[len("length_"):-2]: float(v) for k, v in a.items() if k.startswith("length_") and k.endswith("_m")}
        leg = {k[len("leg_length_"):-2]: float(v) for k, v in a.items()
               if k.startswith("leg_length_") and k.endswith("_m")}
        return cls(source=str(a["source"]), foot_pitch_offset_rad=(float(a["foot_pitch_offset_left_rad"]),
                                                                    float(a["foot_pitch_offset_right_rad"])),
                   segment_lengths_m=seg, leg_length_m=leg, mass_kg=float(a["mass_kg"]),
                   mass_source=str(a["mass_source"]), height_m=float(a["height_m"]),
                   height_source=str(a["height_source"]), n_frames=int(a["n_frames"]))


def _inside(corners_xz: np.ndarray, p_xz: np.ndarray, margin: float) -> np.ndarray:
    c = np.asarray(corners_xz, dtype=float)
    lo, hi = c.min(axis=0) - margin, c.max(axis=0) + margin  # plates are axis-aligned in the public set;
    with np.errstate(invalid="ignore"):                        # the bounding box is exact for them
        return np.all((p_xz >= lo) & (p_xz <= hi), axis=-1)


def compute_static_calibration(
    static_trial: Trial,
    *,
    params: KinematicsParams = KinematicsParams(),
    head_top_offset_m: float = 0.05,
    plate_margin_m: float = 0.02,
) -> Calibration:
    """Calibrate a subject from a static standing trial.

    Parameters
    ----------
    static_trial : Trial
        The standing trial (markers in m, lab frame; plates if any).
    params : KinematicsParams, default KinematicsParams()
        Marker set and filter for the joint centres (the foot offsets of
        `params` are ignored: they are what is computed here).
    head_top_offset_m : float, default 0.05
        Head markers' top to the vertex, m.
    plate_margin_m : float, default 0.02
        Tolerance of the feet-on-plates test, m.

    Returns
    -------
    Calibration

    Raises
    ------
    MarkerSetError
        If the marker set's markers are missing.
    """
    base = dataclasses.replace(params, foot_pitch_offset_rad=(0.0, 0.0), plane="lab", calibration_source="")
    sag = compute_sagittal(static_trial, params=base)
    p = sag.points
    offsets = []
    for side in SIDES:
        # the pitch of the heel-toe line in quiet standing, taken along the foot's own horizontal direction
        d = p[f"{side}_toe"] - p[f"{side}_heel"]
        pitch = np.arctan2(d[:, 1], np.hypot(d[:, 0], d[:, 2]))
        offsets.append(float(-np.nanmedian(pitch)) if np.any(np.isfinite(pitch)) else 0.0)

    def med_len(a, b):
        v = np.linalg.norm(p[a] - p[b], axis=1)
        return float(np.nanmedian(v)) if np.any(np.isfinite(v)) else float("nan")

    seg, leg = {}, {}
    # the floor: the plates' top surface where there are plates, else the lab's y = 0 (the standard lab frame has
    # its origin on the floor); the heel and toe markers sit 2-3 cm above it
    floor = (float(np.mean([np.asarray(pl.centre, dtype=float)[1] for pl in static_trial.forceplates]))
             if static_trial.forceplates else 0.0)
    for side in SIDES:
        seg[f"{side}_thigh"] = med_len(f"{side}_hip", f"{side}_knee")
        seg[f"{side}_shank"] = med_len(f"{side}_knee", f"{side}_ankle")
        seg[f"{side}_foot"] = med_len(f"{side}_heel", f"{side}_toe")
        ankle_h = float(np.nanmedian(p[f"{side}_ankle"][:, 1])) - floor
        leg[side] = seg[f"{side}_thigh"] + seg[f"{side}_shank"] + ankle_h

    # mass: total vertical force / g while both feet stand on plates
    mass, mass_src = float("nan"), "no force plates"
    if static_trial.forceplates and static_trial.analog is not None:
        pt, at = sag.time, static_trial.analog.time
        on = np.ones(pt.size, dtype=bool)
        for side in SIDES:
            for m in ("heel", "toe"):
                xz = static_trial.points.channels["xyz"].data[:, list(sag.resolved.indices[f"{side}.{m}"]), :]
                xz = np.nanmean(xz, axis=1)[:, [0, 2]]
                on &= np.any([_inside(pl.corners[:, [0, 2]], xz, plate_margin_m) for pl in static_trial.forceplates],
                             axis=0)
        if on.sum() >= 5:
            total = np.sum([np.asarray(pl.force, dtype=float)[:, 1] for pl in static_trial.forceplates], axis=0)
            ia = np.clip(np.searchsorted(at, pt[on]), 0, at.size - 1)
            mass = float(np.nanmedian(total[ia]) / GRAVITY_M_S2)
            mass_src = f"plates: total vertical force / g over {int(on.sum())} frames with both feet on plates"
        else:
            mass_src = "the feet are not both on force plates"
    # height: head markers + offset
    labels = [lab.rsplit(":", 1)[-1].lower() for lab in static_trial.marker_labels]
    head = [i for i, lab in enumerate(labels) if _HEAD.search(lab)]
    height, height_src = float("nan"), "no head markers (FHD/BHD/HEAD/VERTEX)"
    if head:
        xyz = static_trial.points.channels["xyz"].data[:, head, 1]
        top = np.nanmax(xyz, axis=1) if np.any(np.isfinite(xyz)) else np.array([np.nan])
        if np.any(np.isfinite(top)):
            height = float(np.nanmedian(top)) - floor + head_top_offset_m
            height_src = (f"head markers ({', '.join(static_trial.marker_labels[i] for i in head[:4])}) top above the "
                          f"floor + {head_top_offset_m:g} m")
    return Calibration(source=str(static_trial.trial_id), foot_pitch_offset_rad=(offsets[0], offsets[1]),
                       segment_lengths_m=seg, leg_length_m=leg, mass_kg=mass, mass_source=mass_src, height_m=height,
                       height_source=height_src, n_frames=int(sag.time.size))
