"""The ``/forces`` and ``/raw/forcelog`` groups: shoe loads on the mocap clock in ankle and lab frames."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..frames import foot_frames
from ..trial import SIDES, Channel, Group, Table, Trial
from .cop import compute_shoe_cop, estimate_sole, floor_height
from .feet import foot_points
from .resample import resample_to_mocap

if TYPE_CHECKING:
    from .sync import SyncResult

__all__ = ["forces_group", "raw_forcelog_group"]


def _log_feet(log) -> list[str]:
    return [f for f in SIDES if f in set(log.feet.values())]


def forces_group(trial: Trial, log, sync: "SyncResult", *, markers=None, cutoff_hz: float | None = None,
                 sole_height_m: float | Mapping[str, float] | None = None,
                 sole_pitch_rad: float | Mapping[str, float] | None = None, fz_min_n: float = 20.0,
                 pitch_offset_rad: float | Mapping[str, float] = 0.0) -> Group:
    """The ``/forces`` group: shoe loads on the mocap time base, in the ankle and lab frames.

    Per instrumented foot ``/forces/<foot>/`` holds ``time`` (s, mocap
    clock: the trial's frame times), ``force`` (N, lab), ``moment`` (N*m,
    lab, about the lab origin), ``cop`` (m, lab), ``force_ankle``,
    ``moment_ankle`` (about the ankle origin) and ``cop_ankle`` (ankle
    frame ``"ankle_<foot>"``), ``free_moment`` (N*m, about the sole normal
    at the COP) and ``filled`` (fraction of interpolated log samples in the
    frame's neighbourhood, 1).

    The ankle frame follows :func:`slippipe.frames.foot_frames` from the
    ankle, heel and toe points (:func:`foot_points`). Lab quantities:
    ``F_lab = R F_ankle``, ``M_lab,O = R M_ankle + a x F_lab`` (moment moved
    from the ankle point ``a`` to the lab origin), ``cop_lab = R cop + a``.

    Parameters
    ----------
    trial : Trial
        The trial.
    log : ForceLog
        The force log (:func:`slippipe.io.forcelog.read_forcelog`).
    sync : SyncResult
        Clock mapping (:func:`estimate_sync`).
    markers : MarkerSet, str, mapping or None, default None
        Marker set for the foot markers (None: Plug-in Gait).
    cutoff_hz : float, optional
        Anti-alias low-pass cutoff, Hz; default 0.4 x the motion-capture
        rate.
    sole_height_m : float or mapping of str to float, optional
        Distance of the ankle origin from the sole plane (m), per foot or
        for both. Default: the log sidecar's ``sole_height_m``, else the
        median ankle height above the floor (median plate COP height, or
        y = 0 without plates) over the foot-flat frames: the 30 % of the
        loaded frames (shoe normal force above half its 95th percentile)
        where the foot's pitch changes slowest.
    sole_pitch_rad : float or mapping of str to float, optional
        Tilt of the sole plane in the ankle frame (see
        :func:`compute_shoe_cop`), per foot or for both. Default: the
        sidecar's ``sole_pitch_rad``, else the median foot pitch over the
        same foot-flat frames (the sole is on the floor then); 0 when it
        cannot be estimated.
    fz_min_n : float, default 20.0
        COP is NaN below this normal force, N.
    pitch_offset_rad : float or mapping of str to float, default 0.0
        Foot-frame pitch correction (see :func:`slippipe.frames.foot_frames`),
        per foot or for both.

    Returns
    -------
    Group
        Children ``"left"`` and/or ``"right"``; attributes record the sync,
        the filter and the parameters.
    """
    t_m = np.asarray(trial.points.time, dtype=float)
    rate_m = float(trial.points.rate_hz)
    cutoff = 0.4 * rate_m if cutoff_hz is None else float(cutoff_hz)
    floor_y, floor_src = floor_height(trial)
    items: dict = {}
    for foot in _log_feet(log):
        fa, ma = log.foot_wrench(foot)
        filled = np.zeros(log.n_samples)
        for s in log.foot_sensors(foot):
            filled = np.maximum(filled, log.sensors[s].channels["filled"].data.astype(float))
        wr = resample_to_mocap(log.time, np.hstack([fa, ma]), t_m, sync, cutoff_hz=cutoff)
        fill_m = np.interp(sync.to_log(t_m), log.time, filled, left=0.0, right=0.0)
        F, M = wr[:, :3], wr[:, 3:]
        pts = foot_points(trial, foot, markers=markers)
        pitch = pitch_offset_rad.get(foot, 0.0) if isinstance(pitch_offset_rad, Mapping) else pitch_offset_rad
        tr = foot_frames(pts["ankle"], pts["heel"], pts["toe"], pitch_offset_rad=float(pitch), name=f"ankle_{foot}")
        h, h_src = _per_foot(sole_height_m, foot), "parameter"
        b, b_src = _per_foot(sole_pitch_rad, foot), "parameter"
        if h is None and foot in getattr(log, "sole_height_m", {}):
            h, h_src = log.sole_height_m[foot], "log sidecar"
        if b is None and foot in getattr(log, "sole_pitch_rad", {}):
            b, b_src = log.sole_pitch_rad[foot], "log sidecar"
        if h is None or b is None:
            h_est, b_est, n_flat = estimate_sole(tr.rotation, tr.translation, F[:, 1], floor_y, rate_m)
            what = f"estimated from {n_flat} foot-flat frames (floor: {floor_src})"
            if h is None:
                h, h_src = h_est, what
            if b is None:
                b, b_src = (b_est, what) if n_flat else (0.0, "default 0 (no foot-flat frames)")
        if np.isfinite(h):
            cop_a, free = compute_shoe_cop(F, M, sole_height_m=h, sole_pitch_rad=b, fz_min_n=fz_min_n)
        else:
            cop_a, free = np.full_like(F, np.nan), np.full(F.shape[0], np.nan)
        F_lab = tr.apply_vector(F)
        M_lab = tr.apply_vector(M) + np.cross(tr.translation, F_lab)
        cop_lab = tr.apply(cop_a)
        frame = f"ankle_{foot}"
        xyz = ("x", "y", "z")
        items[foot] = Group(
            items={
                "time": Channel(t_m.copy(), "s", None, (), {"clock": "mocap"}),
                "force": Channel(F_lab, "N", "lab", xyz, {"description": "load on the foot (GRF convention)"}),
                "moment": Channel(M_lab, "N*m", "lab", xyz, {"reference_point": "lab origin"}),
                "cop": Channel(cop_lab, "m", "lab", xyz, {"fz_min_n": fz_min_n}),
                "force_ankle": Channel(F, "N", frame, xyz),
                "moment_ankle": Channel(M, "N*m", frame, xyz, {"reference_point": "ankle origin"}),
                "cop_ankle": Channel(cop_a, "m", frame, xyz, {"plane": f"n.p = -{h:.4g} m, n = (sin b, cos b, 0), "
                                                                        f"b = {b:.4g} rad"}),
                "free_moment": Channel(free, "N*m", None, (), {"axis": "sole normal"}),
                "filled": Channel(fill_m, "1", None, (), {"description": "share of interpolated log samples"}),
            },
            attrs={"sensors": log.foot_sensors(foot), "sole_height_m": float(h), "sole_height_source": h_src,
                   "sole_pitch_rad": float(b), "sole_pitch_source": b_src,
                   "pitch_offset_rad": float(pitch), "ankle_point": "ankle marker(s) (foot_points)"},
        )
    attrs = {"sync_method": sync.method, "offset_s": sync.offset_s, "drift_ppm": sync.drift_ppm,
             "cutoff_hz": cutoff, "filter": "Butterworth order 8, zero phase (sosfiltfilt), then linear "
             "interpolation at the mapped frame times", "fz_min_n": fz_min_n, "floor_y_m": floor_y,
             "log_rate_hz": float(log.rate_hz), "mocap_rate_hz": rate_m, "source": str(log.path)}
    return Group(items=items, attrs=attrs)


def _per_foot(value, foot: str):
    if isinstance(value, Mapping):
        v = value.get(foot)
        return None if v is None else float(v)
    return None if value is None else float(value)


def raw_forcelog_group(log) -> Group:
    """The ``/raw/forcelog`` group: the file's rows as read, on the logger clock.

    Per sensor ``/raw/forcelog/<sensor>/{time, force, moment}`` (s on the
    logger clock as written; N and N*m in the sensor frame, about the sensor
    origin, converted to SI with ``orig_unit`` kept; no gap filling, no
    polarity), ``/raw/forcelog/trigger/{time, trigger}`` when present, and a
    ``gaps`` table. With one sensor per foot the sensor names are the feet.

    Parameters
    ----------
    log : ForceLog
        The force log.

    Returns
    -------
    Group
    """
    items: dict = {}
    for name, st in log.raw.items():
        ch = {"time": Channel(np.asarray(st.time), "s", None, (), {"clock": "logger"})}
        ch.update(st.channels)
        attrs = {"clock": "logger", "rate_hz": float(log.rate_hz)}
        if name in log.mounting:
            tr = log.mounting[name]
            attrs.update({"foot": log.feet[name], "mounting_src": tr.src, "mounting_dst": tr.dst,
                          "mounting_rotation": np.asarray(tr.rotation, dtype=float),
                          "mounting_translation_m": np.asarray(tr.translation, dtype=float),
                          "polarity": int(log.sensors[name].attrs.get("polarity", 1))})
        items[name] = Group(items=ch, attrs=attrs)
    gaps = list(log.gaps)
    items["gaps"] = Table({"sensor": np.array([g.sensor for g in gaps], dtype=str),
                           "t_start": np.array([g.t_start for g in gaps], dtype=float),
                           "n_samples": np.array([g.n_samples for g in gaps], dtype=int),
                           "filled": np.array([g.filled for g in gaps], dtype=bool)},
                          {"t_start": "s", "n_samples": "1"})
    attrs = {"source": str(log.path), "rate_hz": float(log.rate_hz), "n_samples_grid": int(log.n_samples),
             "problems": list(log.problems), "sidecar": dict(log.sidecar)}
    return Group(items=items, attrs=attrs)
