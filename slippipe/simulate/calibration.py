"""A simulated hip range-of-motion calibration trial (functional hip centre) for a simulated session.

Labs locate the hip functionally from a dedicated calibration trial of the
session (Vicon SCoRE, CGM2.x "hip functional"): the subject stands on one leg
and swings the other thigh through a large range, then changes legs. This
module writes such a trial for a simulated subject, so that the ingest can
calibrate the walks of the same session
(:func:`slippipe.gait.static.compute_hip_calibration`).

The motion is kinematic (a calibration trial needs no dynamics): quiet
standing, then standing on the left leg while the right thigh swings from
-20 to +60 degrees of flexion relative to the trunk (the knee flexing with
it, 10 to 50 degrees, so that the foot clears the floor; the pelvis tilting
back by up to 6 degrees at full flexion, as people do), back to standing,
and the same with the other leg. The stance leg sways by 1.5 degrees. The
markers are those of the session's walk: the same Plug-in Gait layout on the
same model segments, with the **same static skin offsets**: the layout is
drawn by :func:`slippipe.simulate.record.default_layout` from a generator
seeded with the walk's seed, exactly as :func:`slippipe.simulate.simulate_trial`
draws it (its first draw), and :func:`write_hip_rom_trial` checks it against
the walk's truth file when one is given. White noise (0.5 mm) comes from the
calibration trial's own seed. The C3D file goes through the simulator's C3D
writer (Vicon axes, mm, 100 Hz, no force plates). Out-of-plane coordinates
are constant, as in the walks: the thigh swings in the sagittal plane (no
abduction), so a fit determines the centre's sagittal position only.

The truth (``*_rom-truth.json``; the name does not end in ``_truth.json``, the
suffix of the walking trials' truths) holds the hip centres in the
pelvis-marker frame of the noise-free markers (origin mid-ASIS, x anterior,
y superior, z right; what a calibration must recover), the Harrington
regression's centres from the same markers, the layout and the motion.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..model import from_height_mass
from .record import JOINT_Z, PELVIS_TILT, default_layout, marker_trajectories

__all__ = ["write_hip_rom_trial", "hip_rom_poses", "HIP_ROM_TASK"]

#: BIDS task label of the calibration trial.
HIP_ROM_TASK = "hiprom"
_RATE_HZ = 100.0


def _window(t: np.ndarray, t0: float, t1: float, ramp_s: float) -> np.ndarray:
    """0 outside [t0, t1], 1 inside with raised-cosine ramps of ramp_s at both ends."""
    w = np.zeros_like(t)
    up = (t >= t0) & (t < t0 + ramp_s)
    w[up] = 0.5 - 0.5 * np.cos(np.pi * (t[up] - t0) / ramp_s)
    w[(t >= t0 + ramp_s) & (t <= t1 - ramp_s)] = 1.0
    dn = (t > t1 - ramp_s) & (t <= t1)
    w[dn] = 0.5 - 0.5 * np.cos(np.pi * (t1 - t[dn]) / ramp_s)
    return w


def hip_rom_poses(p, *, flexion_range_deg: tuple[float, float] = (-20.0, 60.0), n_cycles: int = 2,
                  cycle_s: float = 2.0, stand_s: float = 1.0, ramp_s: float = 0.75):
    """Segment poses of the calibration motion, in the format of :func:`slippipe.simulate.record.segment_poses`.

    Parameters
    ----------
    p : BipedParams
        Model parameters (segment lengths, foot geometry).
    flexion_range_deg : tuple of float, default (-20.0, 60.0)
        Swinging thigh's angle relative to the trunk, deg (flexion positive).
    n_cycles : int, default 2
        Flexion-extension cycles per leg.
    cycle_s : float, default 2.0
        Period of a cycle, s.
    stand_s : float, default 1.0
        Quiet standing before, between and after the two legs, s.
    ramp_s : float, default 0.75
        Raised-cosine ramp into and out of each leg's swinging, s.

    Returns
    -------
    time : ndarray, shape (n,)
        s, from 0 at 100 Hz.
    poses : dict
        ``name -> (origin (n, 2) m, angle (n,) rad)`` for ``hat``, ``pelvis``,
        ``<side>_thigh``, ``<side>_shank``, ``<side>_foot`` (sagittal world
        frame; origins at the distal joint, the hip for hat and pelvis).
    hip_flexion : dict of str to ndarray, shape (n,)
        Each thigh's angle relative to the trunk, rad.
    """
    lo, hi = np.radians(flexion_range_deg[0]), np.radians(flexion_range_deg[1])
    mid, amp = 0.5 * (hi + lo), 0.5 * (hi - lo)
    swing_s = n_cycles * cycle_s + 2 * ramp_s
    t_total = 3 * stand_s + 2 * swing_s
    time = np.arange(int(round(t_total * _RATE_HZ)) + 1) / _RATE_HZ
    n = time.size
    omega = 2 * np.pi / cycle_s
    starts = {"right": stand_s, "left": 2 * stand_s + swing_s}  # the right thigh swings first (left stance)
    phi, psi, w_any = {}, {}, np.zeros(n)
    for side, t0 in starts.items():
        w = _window(time, t0, t0 + swing_s, ramp_s)
        s = np.sin(omega * (time - t0))
        phi[side] = w * (mid + amp * s)  # thigh relative to the trunk: 0 in standing
        psi[side] = w * np.radians(30.0 + 20.0 * s)  # knee flexion 10..50 deg with the thigh 60..-20 deg
        w_any = np.maximum(w_any, w)
    flex_max = max(hi, 1e-9)
    # the pelvis tilts back (posterior tilt, +beta) with hip flexion, up to 6 deg at full flexion
    b_hat = np.radians(6.0) * np.clip((phi["left"] + phi["right"]) / flex_max, 0.0, None)
    sway = np.radians(1.5) * np.sin(2 * np.pi * 0.35 * time) * w_any  # the stance leg sways
    ankle_h = p.foot_radius - p.foot_centre_y  # ankle height with the foot flat (contact at y = 0)
    ankle0 = np.column_stack([np.zeros(n), np.full(n, ankle_h)])

    def e(b):  # body up axis
        return np.column_stack([-np.sin(b), np.cos(b)])

    stance = np.where(time < starts["left"] - 0.5 * stand_s, "left", "right")  # standing leg of each half
    poses: dict = {}
    hip = np.empty((n, 2))
    b_leg = {}
    for side in ("left", "right"):
        st = stance == side
        b_thigh = np.where(st, sway, b_hat + phi[side])
        b_shank = np.where(st, sway - np.radians(2.0) * w_any, b_thigh - psi[side])
        b_leg[side] = (b_thigh, b_shank)
    # the hip from the stance leg (its ankle fixed on the floor), the swing leg hangs from the hip
    for side in ("left", "right"):
        st = stance == side
        bt, bs = b_leg[side]
        knee = ankle0 + p.shank_length * e(bs)
        hip[st] = (knee + p.thigh_length * e(bt))[st]
    for side in ("left", "right"):
        bt, bs = b_leg[side]
        knee = hip - p.thigh_length * e(bt)
        ankle = knee - p.shank_length * e(bs)
        poses[f"{side}_thigh"] = (knee, bt)
        poses[f"{side}_shank"] = (ankle, bs)
        poses[f"{side}_foot"] = (ankle, bs.copy())  # ankle neutral: the foot flat when the shank is vertical
    poses["hat"] = (hip, b_hat)
    poses["pelvis"] = (hip, b_hat - PELVIS_TILT)
    return time, poses, {side: phi[side] for side in ("left", "right")}


def _plate_under_feet(p, poses, time, *, x_room: float, rng, force_noise_n: float):
    """One type-2 plate under both feet, loaded quasi-statically (the body weight at the COM's ground point).

    The motion is slow (the thigh's angular acceleration peaks at about 7 rad/s^2, inertial forces about
    2 % of body weight), so the ground force is taken as the weight, its point of application the whole-body
    COM's x and, laterally, the stance foot (both feet's midline in double stance). Returns the analog
    arrays and FORCE_PLATFORM metadata of the simulator's writer (500 Hz, N and N*mm, plate axes x = lab x,
    y = lab z, z down).
    """
    from .record import lab_to_c3d
    from .common import SIM_RATE_HZ

    def e(b):
        return np.column_stack([-np.sin(b), np.cos(b)])

    def rot(b, v):
        c, s_ = np.cos(b), np.sin(b)
        return np.column_stack([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]])

    hip, b_hat = poses["hat"]
    parts = [(p.hat_mass, hip + p.hat_com * e(b_hat))]
    for side in ("left", "right"):
        knee, bt = poses[f"{side}_thigh"]
        ankle, bs = poses[f"{side}_shank"]
        _, bf = poses[f"{side}_foot"]
        parts += [(p.thigh_mass, hip - p.thigh_com * e(bt)), (p.shank_mass, knee - p.shank_com * e(bs)),
                  (p.foot_mass, ankle + rot(bf, (p.foot_com_x, p.foot_com_y)))]
    mass = sum(m for m, _ in parts)
    com = sum(m * c for m, c in parts) / mass
    # lateral point of application: over the foot that stands (the other foot's ankle is lifted)
    lift = {side: poses[f"{side}_shank"][0][:, 1] - poses[f"{side}_shank"][0][:, 1].min() for side in ("left", "right")}
    z_cop = np.where(lift["right"] > 0.005, -JOINT_Z, np.where(lift["left"] > 0.005, JOINT_Z, 0.0))
    per = int(round(SIM_RATE_HZ / _RATE_HZ))
    n = time.size
    ta = np.arange(n * per) / SIM_RATE_HZ
    g = 9.80665
    F_lab = np.column_stack([np.zeros(ta.size), np.full(ta.size, mass * g), np.zeros(ta.size)])
    r_lab = np.column_stack([np.interp(ta, time, com[:, 0]) + x_room, np.zeros(ta.size), np.interp(ta, time, z_cop)])
    cx = x_room + 0.05
    a, b = 0.508 / 2, 0.464 / 2
    Rp = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T  # columns: plate axes in lab (x, z, -y)
    origin_m = np.array([0.0, 0.0, -0.040])
    centre = np.array([cx, 0.0, 0.0])
    F_p = F_lab @ Rp
    r_p = (r_lab - centre) @ Rp
    r_p[:, 2] = 0.0
    M_t = np.cross(r_p, F_p) + np.cross(origin_m, F_p)
    ch = np.concatenate([F_p, M_t * 1000.0], axis=1)
    ch[:, :3] += rng.normal(0.0, force_noise_n, (ch.shape[0], 3))
    ch[:, 3:] += rng.normal(0.0, 500.0, (ch.shape[0], 3))
    corners_lab = np.array([[cx + a, 0, b], [cx - a, 0, b], [cx - a, 0, -b], [cx + a, 0, -b]])
    fp = {"TYPE": [2], "CORNERS": [lab_to_c3d(corners_lab) * 1000.0], "ORIGIN": [origin_m * 1000.0],
          "CHANNEL": [list(range(1, 7))]}
    return [ch], ["Fx1", "Fy1", "Fz1", "Mx1", "My1", "Mz1"], ["N", "N", "N", "Nmm", "Nmm", "Nmm"], fp


def _pelvis_frame_local(markers: np.ndarray, labels: tuple, points: np.ndarray) -> np.ndarray:
    """Points (n, 3) lab in the pelvis frame of the markers (origin mid-ASIS; x anterior, y superior, z right)."""
    la, ra = markers[:, labels.index("LASI")], markers[:, labels.index("RASI")]
    post = 0.5 * (markers[:, labels.index("LPSI")] + markers[:, labels.index("RPSI")])
    z = ra - la
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    o = 0.5 * (la + ra)
    d = o - post
    x = d - np.sum(d * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    axes = np.stack([x, y, z], axis=-1)
    return np.einsum("nji,nj->ni", axes, points - o)


def write_hip_rom_trial(out_dir, *, subject: str, walk_seed: int, seed: int, height_m: float = 1.75,
                        mass_kg: float = 70.0, skin_offset_m: float = 0.002, marker_noise_m: float = 0.0005,
                        walk_truth: "str | Path | None" = None, run: int = 1,
                        flexion_range_deg: tuple[float, float] = (-20.0, 60.0), force_noise_n: float = 0.5) -> dict:
    """Write a hip range-of-motion calibration trial (C3D and truth) for a simulated subject's session.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Root of a raw BIDS folder; files go to ``sub-<subject>/ses-01/motion/``.
    subject : str
        BIDS subject label (that of the session's walks).
    walk_seed : int
        The seed of the session's walk (``simulate_trial(..., seed=)``): the marker layout and its
        static skin offsets are drawn from it, as the walk's were.
    seed : int
        Seed of this trial's marker noise.
    height_m : float, default 1.75
        Body height, m (the walk's).
    mass_kg : float, default 70.0
        Body mass, kg (the walk's).
    skin_offset_m : float, default 0.002
        The walk's ``skin_offset_m``, m.
    marker_noise_m : float, default 0.0005
        Standard deviation of white marker noise per axis, m.
    walk_truth : str, os.PathLike or None, default None
        The walk's ``*_truth.json``; when given, the layout drawn here must equal the one recorded there
        (to 0.01 mm, the truth's rounding), else ValueError.
    run : int, default 1
        BIDS run index.
    flexion_range_deg : tuple of float, default (-20.0, 60.0)
        Swinging thigh's range relative to the trunk, deg.
    force_noise_n : float, default 0.5
        Force-plate channel noise, N (moments: 0.5 N*m).

    Returns
    -------
    dict
        ``{"c3d": Path, "truth": Path, "truth_data": dict}``.

    Raises
    ------
    ValueError
        If the layout differs from the walk's truth.
    """
    from .common import _bids_stem
    from .writers import _write_c3d  # the simulator's C3D writer (writers owns it)

    p = from_height_mass(height_m, mass_kg)
    layout = default_layout(p, skin_offset_m=skin_offset_m, rng=np.random.default_rng(walk_seed))
    if walk_truth is not None:
        recorded = json.loads(Path(walk_truth).read_text())["markers"]
        same = (tuple(recorded["labels"]) == layout.labels and
                np.allclose(np.asarray(recorded["local_m"]), layout.local, atol=1e-5, rtol=0))
        if not same:
            raise ValueError(f"{walk_truth}: markers: the walk's marker layout differs from the one drawn with seed "
                             f"{walk_seed}; pass the walk's seed and skin_offset_m.")
    time, poses, flexion = hip_rom_poses(p, flexion_range_deg=flexion_range_deg)
    true_markers = marker_trajectories(layout, poses)
    x_room = 1.0  # the subject stands 1 m into the lab's x
    true_markers[..., 0] += x_room
    rng = np.random.default_rng(seed)
    markers = true_markers + rng.normal(0.0, marker_noise_m, true_markers.shape)
    labels = layout.labels
    invalid = np.zeros(markers.shape[:2], bool)
    # the true hip centres in the pelvis-marker frame (constant: the pelvis markers are static on the pelvis)
    hip3 = {}
    for side, sz in (("left", -1.0), ("right", 1.0)):
        h = poses["hat"][0]
        hip3[side] = np.column_stack([h[:, 0] + x_room, h[:, 1], np.full(h.shape[0], sz * JOINT_Z)])
    truth_local = {side: _pelvis_frame_local(true_markers, labels, hip3[side]) for side in hip3}
    spread = max(float(np.max(np.ptp(v, axis=0))) for v in truth_local.values())
    if spread > 1e-9:
        raise AssertionError(f"the hip moves {spread} m in the pelvis-marker frame: the generator is broken")
    la, ra = true_markers[:, labels.index("LASI")], true_markers[:, labels.index("RASI")]
    post = 0.5 * (true_markers[:, labels.index("LPSI")] + true_markers[:, labels.index("RPSI")])
    pw = float(np.median(np.linalg.norm(ra - la, axis=1)))
    z = (ra - la) / np.linalg.norm(ra - la, axis=1, keepdims=True)
    d = 0.5 * (la + ra) - post
    pd = float(np.median(np.linalg.norm(d - np.sum(d * z, axis=1, keepdims=True) * z, axis=1)))
    reg = {side: [-0.24 * pd - 0.0099, -0.30 * pw - 0.0109, sz * (0.33 * pw + 0.0073)]
           for side, sz in (("left", -1.0), ("right", 1.0))}

    stem = _bids_stem(subject, HIP_ROM_TASK, run)
    motion = Path(out_dir) / f"sub-{subject}" / "ses-01" / "motion"
    motion.mkdir(parents=True, exist_ok=True)
    c3d_path = motion / f"{stem}_tracksys-vicon_motion.c3d"
    truth_path = motion / f"{stem}_rom-truth.json"
    analog, analog_labels, analog_units, fp = _plate_under_feet(p, poses, time, x_room=x_room, rng=rng,
                                                                force_noise_n=force_noise_n)
    _write_c3d(c3d_path, markers=markers, invalid=invalid, labels=labels, analog=analog, analog_labels=analog_labels,
               analog_units=analog_units, fp=fp, p=p, height_m=height_m, mass_kg=mass_kg, subject=subject,
               x_offset=0.0)
    r = lambda a, nd=6: np.round(np.asarray(a, dtype=float), nd).tolist()  # noqa: E731
    truth = {
        "format": "slippipe-simulated-calibration-truth",
        "format_version": 1,
        "scenario": "hip-rom",
        "description": ("hip range-of-motion calibration: standing on one leg, the other thigh swings "
                        f"{flexion_range_deg[0]:g}..{flexion_range_deg[1]:g} deg relative to the trunk, 2 cycles "
                        "per leg (right first); sagittal motion, kinematic"),
        "generator": "slippipe.simulate.calibration",
        "options": {"subject": subject, "walk_seed": int(walk_seed), "seed": int(seed), "height_m": height_m,
                    "mass_kg": mass_kg, "skin_offset_m": skin_offset_m, "marker_noise_m": marker_noise_m,
                    "flexion_range_deg": list(flexion_range_deg)},
        "files": {"c3d": c3d_path.name},
        "hip_centre_pelvis_m": {side: r(v[0], 7) for side, v in truth_local.items()},
        "regression_centre_pelvis_m": {side: r(v, 7) for side, v in reg.items()},
        "frame": "pelvis-marker frame of the noise-free markers: origin mid-ASIS, x anterior, y superior, z right",
        "lab": {"x_of_subject_m": x_room, "c3d_axes": "X forward, Y left, Z up, mm"},
        "capture": {"rate_hz": _RATE_HZ, "n_frames": int(time.size), "first_frame": 1},
        "markers": {"labels": list(labels), "segments": list(layout.segment), "local_m": r(layout.local, 5)},
        "frames": {"time_s": r(time, 4), "thigh_flexion_rad": {k: r(v, 6) for k, v in flexion.items()}},
    }
    truth_path.write_text(json.dumps(truth, indent=1) + "\n")
    return {"c3d": c3d_path, "truth": truth_path, "truth_data": truth}

