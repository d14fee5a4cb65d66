"""The file writers of ``slippipe simulate``: the C3D (markers, force plates, harness) and the shoe log."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .common import (
    HARNESS_LABEL,
    HARNESS_NOISE_N,
    HARNESS_OFFSET_N,
    HARNESS_SEED_SALT,
    LOG_RATE_HZ,
    LONG_WALKWAY_S,
    MOCAP_RATE_HZ,
    SIM_RATE_HZ,
    SimulatedTrial,
    SimulationError,
    _bids_stem,
    _r,
)
from .hybrid import HybridLog
from .record import (
    ANKLE_WIDTH,
    MARKER_RADIUS,
    ankle_frames,
    contact_points,
    default_layout,
    foot_forces,
    lab_to_c3d,
    marker_trajectories,
    segment_poses,
)
from .truth import _truth


#: Transducer origin of every force plate below its surface centre, m (plate coordinates).
_PLATE_ORIGIN_M = np.array([0.0, 0.0, -0.040])


@dataclass(frozen=True)
class _Capture:
    """The motion-capture window in the simulation's samples.

    ``t_all``: simulation time of every sample (s); ``t_cap0``, ``t_cap1``: simulation times of the start and end
    of the capture (s); ``frames``: the simulation sample of each motion frame; ``step``: simulation samples per
    motion frame.
    """

    t_all: np.ndarray
    t_cap0: float
    t_cap1: float
    frames: np.ndarray
    step: int

    @property
    def n_frames(self) -> int:
        return self.frames.size

    @property
    def analog(self) -> slice:
        """The simulation samples of the analog channels (one per analog sample)."""
        return slice(int(self.frames[0]), int(self.frames[-1]) + self.step)


@dataclass(frozen=True)
class _Mocap:
    """Segment poses and markers: the layout, the true trajectories (every sample) and the recorded ones (per
    frame, with soft tissue and noise; ``invalid`` marks the gaps)."""

    poses: dict
    layout: object
    true_markers: np.ndarray
    markers: np.ndarray
    invalid: np.ndarray


@dataclass
class _Analog:
    """The C3D's analog channels (one array per plate, then the harness), labels, units and force-plate metadata."""

    channels: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    units: list = field(default_factory=list)
    fp_meta: dict = field(default_factory=lambda: {"TYPE": [], "CORNERS": [], "ORIGIN": [], "CHANNEL": []})


@dataclass(frozen=True)
class _Clock:
    """The shoe logger's clock: drift (ppm), offset (s), its timestamps and their simulation times (s)."""

    drift_ppm: float
    offset: float
    n_log: int
    t_log: np.ndarray
    t_sim_of_log: np.ndarray


def _write_trial(scenario, out_dir: Path, *, p, tp, log: HybridLog, floor, rng, design, options, clock_offset_s,
                 clock_drift_ppm, subject, run, slip_step, controller, orbit=None):
    """Write the trial's C3D, shoe log and truth file under ``out_dir`` and return them (:class:`SimulatedTrial`).

    The random draws come from ``rng`` in a fixed order (markers, plates, logger clock, shoe sensors, dropped
    packets; the harness load cell has its own generator), so that the same seed gives the same files.
    """
    task = scenario.replace("-", "")
    stem = _bids_stem(subject, task, run)
    motion = out_dir / f"sub-{subject}" / "ses-01" / "motion"
    motion.mkdir(parents=True, exist_ok=True)
    c3d_path = motion / f"{stem}_tracksys-vicon_motion.c3d"
    log_path = motion / f"{stem}_tracksys-forceshoe_motion.csv"
    truth_path = motion / f"{stem}_truth.json"

    cap = _capture_window(log, options)
    # poses and markers at every simulation sample (forces and shoe need them at 500 Hz)
    mocap = _mocap(log, p, cap, options, rng)
    labels = mocap.layout.labels

    # force plates under two contacts in the capture window
    chosen = _plate_strikes(scenario, log, cap, slip_step)
    plates = []
    for e in chosen:
        xc = e["x_contact_m"]
        plates.append({"centre_m": [xc + 0.10, 0.0, 0.0], "size_m": [0.508, 0.464], "side": e["side"],
                       "strike_time_sim_s": e["time"]})
    fforces = foot_forces(log.forces, log.stance_right, log.mode)
    cpts = contact_points(mocap.poses)
    analog = _plate_analog(plates, cap, fforces, cpts, options, rng)

    harness = _harness_channel(log, cap.analog, cap.n_frames * cap.step, seed=options["seed"])
    analog.channels.append(harness["channel"][:, None])
    analog.labels.append(HARNESS_LABEL)
    analog.units.append("N")

    markers = mocap.markers
    x_offset = -float(np.floor(markers[:, labels.index("LASI"), 0].min() * 10) / 10)
    _write_c3d(c3d_path, markers=markers, invalid=mocap.invalid, labels=labels, analog=analog.channels,
               analog_labels=analog.labels, analog_units=analog.units, fp=analog.fp_meta, p=p,
               height_m=options["height_m"], mass_kg=options["mass_kg"], subject=subject, x_offset=x_offset)

    # in-shoe log on its own clock
    clock = _clock(cap, rng, clock_offset_s, clock_drift_ppm)
    dropped = _write_shoe_log(log_path, p, cap, clock, mocap, fforces, cpts, options, rng,
                              extra={"simulated": {"generator": "slippipe.simulate", "scenario": scenario,
                                                   "seed": options["seed"], "truth": truth_path.name}})

    truth = _truth(scenario, p=p, tp=tp, log=log, floor=floor, design=design, options=options, frames=cap.frames,
                   controller=controller, orbit=orbit, harness=harness,
                   t_cap0=cap.t_cap0, offset=clock.offset, drift_ppm=clock.drift_ppm, plates=plates,
                   layout=mocap.layout, fforces=fforces, x_offset=x_offset, n_log=clock.n_log, dropped=dropped,
                   c3d_name=c3d_path.name, log_name=log_path.name)
    truth_path.write_text(json.dumps(truth, indent=1, sort_keys=False) + "\n")
    return SimulatedTrial(c3d_path, log_path, truth_path, truth)


def _capture_window(log: HybridLog, options: dict) -> _Capture:
    """The capture window: from the first foot off after 0.5 s (the start-up transient is over) to the end."""
    t_all = log.time
    offs = [e["time"] for e in log.events if e["kind"] == "foot_off" and e["time"] > 0.5]
    t_cap0 = math.floor((offs[0] if offs else 0.5) * 100) / 100 + 0.02
    fall = next((e for e in log.events if e["kind"] == "fall"), None)
    # a fall is recorded through the collapse until the harness catches the subject (the end of the simulation)
    t_cap1 = t_all[-1] - (0.15 if fall is None else 0.0)
    if options.get("duration_s") is not None:
        t_cap1 = min(t_cap1, t_cap0 + float(options["duration_s"]))
    step = int(round(SIM_RATE_HZ / MOCAP_RATE_HZ))
    i0 = int(round(t_cap0 * SIM_RATE_HZ))
    i1 = int(math.floor(t_cap1 * SIM_RATE_HZ / step)) * step
    frames = np.arange(i0, i1 + 1, step)
    n_frames = frames.size
    if n_frames < 50:
        raise SimulationError(f"the simulation ended too early ({log.message}); no capture window")
    return _Capture(t_all, t_cap0, t_cap1, frames, step)


def _mocap(log: HybridLog, p, cap: _Capture, options: dict, rng) -> _Mocap:
    """Poses, marker layout (skin offsets) and the recorded markers: soft tissue, noise and gaps (``rng``)."""
    frames, n_frames = cap.frames, cap.n_frames
    poses = segment_poses(log.q, log.stance_right, log.phi0[:, 0], p)
    layout = default_layout(p, skin_offset_m=options["skin_offset_m"], rng=rng)
    true_markers = marker_trajectories(layout, poses)
    markers = true_markers[frames].copy()
    labels = layout.labels
    if options["soft_tissue_m"] > 0:
        amp = options["soft_tissue_m"]
        b_knee = {}
        for side in ("left", "right"):
            b_knee[side] = poses[f"{side}_thigh"][1][frames] - poses[f"{side}_shank"][1][frames]
        for j, seg in enumerate(layout.segment):
            if seg.endswith("_thigh") or seg.endswith("_shank"):
                side = seg.split("_")[0]
                direction = rng.normal(size=3)
                direction /= np.linalg.norm(direction)
                k = b_knee[side]
                markers[:, j] += amp * ((k - k.mean()) / max(np.ptp(k), 1e-9))[:, None] * 2 * direction
    markers += rng.normal(0.0, options["marker_noise_m"], markers.shape)
    invalid = np.zeros(markers.shape[:2], bool)
    candidates = [j for j, lab in enumerate(labels) if lab[1:] in ("THI", "TIB", "PSI") or lab in ("T10", "RBAK")]
    for _ in range(int(options["n_gaps"])):
        j = int(rng.choice(candidates))
        length = int(rng.integers(2, 9))
        start = int(rng.integers(5, max(6, n_frames - length - 5)))
        invalid[start:start + length, j] = True
    return _Mocap(poses, layout, true_markers, markers, invalid)


def _plate_strikes(scenario: str, log: HybridLog, cap: _Capture, slip_step: int) -> list:
    """The foot strikes that get a force plate (two contacts in the capture window, by scenario)."""
    t_cap0, t_cap1 = cap.t_cap0, cap.t_cap1
    strikes = [e for e in log.events if e["kind"] == "foot_strike" and t_cap0 + 0.3 < e["time"] < t_cap1 - 0.5]
    if scenario in ("slip-recovery", "slip-fall"):
        all_strikes = [e for e in log.events if e["kind"] == "foot_strike"]
        target = all_strikes[slip_step - 1] if len(all_strikes) >= slip_step else None
        chosen = [e for e in all_strikes if e is target or (target is not None and all_strikes.index(e) ==
                                                               all_strikes.index(target) - 1)]
        chosen = [e for e in chosen if t_cap0 + 0.05 < e["time"] < t_cap1]
    elif scenario == "skating" and len(strikes) >= 2:
        # the first two clean strikes of the capture, still in the start-up: on the converged orbit the left and
        # right steps are alike, and a left-right swap of the shoe log shifted by one step would fit the plates
        # as well as the true labels (the sync then refuses it: "feet swapped?")
        chosen = strikes[:2]
    elif t_cap1 - t_cap0 >= LONG_WALKWAY_S and len(strikes) >= 4:
        # a long walkway (a lab built for long walks): a plate pair near each end, under the first two and the
        # last two clean strikes of the capture, so that force-plate evidence for the clock sync spans the
        # trial (a drift is identifiable only from evidence far apart in time)
        chosen = strikes[:2] + strikes[-2:]
    else:
        mid = len(strikes) // 2
        chosen = strikes[max(mid - 1, 0):mid + 1]
    if not chosen:  # a short trial (early fall): one plate under the last strike in the capture
        chosen = [e for e in log.events if e["kind"] == "foot_strike" and t_cap0 < e["time"] < t_cap1][-1:]
    if not chosen:
        raise SimulationError(f"no foot strike inside the capture window ({log.message}); nothing to record")
    return chosen


def _plate_analog(plates: list, cap: _Capture, fforces: dict, cpts: dict, options: dict, rng) -> _Analog:
    """The force plates' analog channels (N and N*mm, with noise from ``rng``) and C3D metadata; each plate's
    corners are added to its entry of ``plates``."""
    out = _Analog()
    fp_meta = out.fp_meta
    for k, pl in enumerate(plates):
        cx = pl["centre_m"][0]
        a, b = pl["size_m"][0] / 2, pl["size_m"][1] / 2
        ch = _plate_channels(pl, cap, fforces, cpts)
        ch[:, :3] += rng.normal(0.0, options["force_noise_n"], (ch.shape[0], 3))
        ch[:, 3:] += rng.normal(0.0, 500.0, (ch.shape[0], 3))
        out.channels.append(ch)
        n0 = len(out.labels)
        for nm in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"):
            out.labels.append(f"{nm}{k + 1}")
            out.units.append("N" if nm[0] == "F" else "Nmm")
        corners_lab = np.array([[cx + a, 0, b], [cx - a, 0, b], [cx - a, 0, -b], [cx + a, 0, -b]])
        fp_meta["TYPE"].append(2)
        fp_meta["CORNERS"].append(lab_to_c3d(corners_lab) * 1000.0)
        fp_meta["ORIGIN"].append(_PLATE_ORIGIN_M * 1000.0)
        fp_meta["CHANNEL"].append(list(range(n0 + 1, n0 + 7)))
        pl["corners_c3d_mm"] = _r(fp_meta["CORNERS"][-1], 3)
    return out


def _plate_channels(pl: dict, cap: _Capture, fforces: dict, cpts: dict) -> np.ndarray:
    """One plate's noiseless channels ``Fx Fy Fz Mx My Mz`` (N, N*mm) at the analog samples of the capture."""
    t_all, n_frames, step = cap.t_all, cap.n_frames, cap.step
    origin_m = _PLATE_ORIGIN_M
    cx = pl["centre_m"][0]
    a, b = pl["size_m"][0] / 2, pl["size_m"][1] / 2
    # plate axes in lab coordinates: x = lab x, y = lab z (C3D -Y), z = -lab y (down)
    Rp = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T  # columns: plate axes in lab (x, z, -y)
    centre = np.array([cx, 0.0, 0.0])
    F_p = np.zeros((len(t_all), 3))
    M_c = np.zeros((len(t_all), 3))  # moment of the forces on the subject about the surface centre
    for side in ("left", "right"):
        # each foot on the plate adds its force and its moment (both feet share a plate with short steps, as
        # in skating, or in a fall; before 2026-12-24 the moment took the summed force at one foot's point)
        c = cpts[side]
        on = (np.abs(c[:, 0] - cx) <= a) & (np.abs(c[:, 2]) <= b) & (fforces[side][:, 1] > 0)
        F_lab = np.zeros((len(t_all), 3))
        F_lab[on, 0] = fforces[side][on, 0]
        F_lab[on, 1] = fforces[side][on, 1]
        r_p = (np.where(on[:, None], c, 0.0) - centre) @ Rp
        r_p[:, 2] = 0.0
        F_p += F_lab @ Rp
        M_c += np.cross(r_p, F_lab @ Rp)
    M_t = M_c + np.cross(origin_m, F_p)  # the reader takes M_C = M_T - origin x F
    ch = np.concatenate([F_p, M_t * 1000.0], axis=1)[cap.analog]  # N and N*mm
    if ch.shape[0] < n_frames * step:  # the simulation ended inside the last frame (a fall): hold
        ch = np.concatenate([ch, np.repeat(ch[-1:], n_frames * step - ch.shape[0], axis=0)])
    return ch


def _clock(cap: _Capture, rng, clock_offset_s: float | None, clock_drift_ppm: float | None) -> _Clock:
    """The logger's clock (random drift and start from ``rng`` unless given): it runs from sim time 0.05 s to the
    end of the simulation; mocap time of sim time t is t - t_cap0."""
    t_all, t_cap0 = cap.t_all, cap.t_cap0
    drift_ppm = float(rng.uniform(-60, 60)) if clock_drift_ppm is None else float(clock_drift_ppm)
    t_log_first = float(rng.uniform(5.0, 50.0))
    # mocap time of sim time t: t - t_cap0; the logger runs from sim time 0.05 s to the end of the simulation
    t_first_mocap = 0.05 - t_cap0
    if clock_offset_s is None:
        offset = t_first_mocap - (1 + drift_ppm * 1e-6) * t_log_first
    else:
        offset = float(clock_offset_s)
        t_log_first = (t_first_mocap - offset) / (1 + drift_ppm * 1e-6)
    n_log = int(math.floor((t_all[-1] - 0.06) * LOG_RATE_HZ))
    t_log = t_log_first + np.arange(n_log) / LOG_RATE_HZ
    t_sim_of_log = (1 + drift_ppm * 1e-6) * t_log + offset + t_cap0
    return _Clock(drift_ppm, offset, n_log, t_log, t_sim_of_log)


def _write_shoe_log(log_path: Path, p, cap: _Capture, clock: _Clock, mocap: _Mocap, fforces: dict, cpts: dict,
                    options: dict, rng, *, extra: dict) -> int:
    """Write the in-shoe force log (sensor noise and dropped packets from ``rng``); returns the rows dropped."""
    from ..io.forcelog import write_forcelog

    t_all, labels, layout = cap.t_all, mocap.layout.labels, mocap.layout
    n_log, t_log, t_sim_of_log = clock.n_log, clock.t_log, clock.t_sim_of_log
    sensors, mounting, sole_h, sole_pitch = {}, {}, {}, {}
    for side in ("left", "right"):
        R_a, o_a = ankle_frames(mocap.true_markers, labels, side)
        F_lab = np.column_stack([fforces[side][:, 0], fforces[side][:, 1], np.zeros(len(t_all))])
        lever = cpts[side] - o_a
        F_a = np.einsum("nji,nj->ni", R_a, F_lab)
        M_a = np.einsum("nji,nj->ni", R_a, np.cross(lever, F_lab))
        sz = 1.0 if side == "right" else -1.0
        rot_m = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # sensor z along the foot's +y (sole normal)
        t_m = np.array([0.035, -0.085, -sz * (ANKLE_WIDTH / 2 + MARKER_RADIUS)])
        F_s = F_a @ rot_m
        M_s = (M_a - np.cross(t_m, F_a)) @ rot_m
        Fi = np.column_stack([np.interp(t_sim_of_log, t_all, F_s[:, j]) for j in range(3)])
        Mi = np.column_stack([np.interp(t_sim_of_log, t_all, M_s[:, j]) for j in range(3)])
        Fi += rng.normal(0.0, options["shoe_noise_n"], Fi.shape)
        Mi += rng.normal(0.0, 0.02, Mi.shape)
        sensors[side] = (Fi, Mi)
        mounting[side] = (rot_m, t_m)
        # sole plane of the pipeline's ankle frame at foot flat: from the marker layout
        P = "L" if side == "left" else "R"
        la = layout.local[labels.index(f"{P}ANK")]
        lh, lt = layout.local[labels.index(f"{P}HEE")], layout.local[labels.index(f"{P}TOE")]
        sole_h[side] = float(la[1] + p.foot_radius - p.foot_centre_y)
        sole_pitch[side] = float(-math.atan2(lt[1] - lh[1], lt[0] - lh[0]))
    keep = np.ones(n_log, bool)
    for _ in range(int(options["dropped_packets"])):
        start = int(rng.integers(10, n_log - 10))
        keep[start:start + int(rng.integers(1, 4))] = False
    write_forcelog(log_path, time=t_log[keep], sensors={k: (v[0][keep], v[1][keep]) for k, v in sensors.items()},
                   rate_hz=LOG_RATE_HZ, mounting=mounting, sole_height_m=sole_h, sole_pitch_rad=sole_pitch,
                   digits=7, extra=extra)
    return int((~keep).sum())


def _write_c3d(path: Path, *, markers, invalid, labels, analog, analog_labels, analog_units, fp, p, height_m,
               mass_kg, subject, x_offset):
    import c3d

    per_frame = int(round(SIM_RATE_HZ / MOCAP_RATE_HZ))
    w = c3d.Writer(point_rate=MOCAP_RATE_HZ, analog_rate=SIM_RATE_HZ if analog else 0.0, point_scale=-1.0,
                   point_units="mm  ")
    w.set_point_labels(list(labels))
    xyz = lab_to_c3d(markers) * 1000.0
    xyz[..., 0] += x_offset * 1000.0
    n_frames, n_markers, _ = xyz.shape
    ana = np.concatenate(analog, axis=1) if analog else np.zeros((n_frames * per_frame, 0))
    if analog:
        w.set_analog_labels(list(analog_labels))
        w.analog_group.add_str("UNITS", "Analog units", "".join(u.ljust(4) for u in analog_units), 4,
                               len(analog_units))
        w.set_analog_scales(np.ones(len(analog_labels)))
        w.set_analog_offsets(np.zeros(len(analog_labels)))
        g = w.add_group(3, "FORCE_PLATFORM", "Force platforms")
        n_fp = len(fp["TYPE"])
        _scalar(g, "USED", "Number of plates", n_fp, np.int16)
        g.add_array("TYPE", "Plate types", np.array(fp["TYPE"], dtype=np.int16))
        corners = np.array(fp["CORNERS"], dtype=np.float32)
        corners[..., 0] += x_offset * 1000.0
        # C3D dims (3, 4, n) column-major are the bytes of numpy (n, 4, 3) in C order
        g.add_param("CORNERS", desc="Plate corners", bytes_per_element=4, bytes=corners.tobytes(),
                    dimensions=[3, 4, n_fp])
        g.add_param("ORIGIN", desc="Transducer origin", bytes_per_element=4,
                    bytes=np.array(fp["ORIGIN"], dtype=np.float32).tobytes(), dimensions=[3, n_fp])
        g.add_param("CHANNEL", desc="Analog channels", bytes_per_element=2,
                    bytes=np.array(fp["CHANNEL"], dtype=np.int16).tobytes(), dimensions=[6, n_fp])
        g.add_array("ZERO", "Baseline frames", np.array([1, 10], dtype=np.int16))
    else:
        g = w.add_group(3, "FORCE_PLATFORM", "Force platforms")
        _scalar(g, "USED", "Number of plates", 0, np.int16)
    sg = w.add_group(4, "SUBJECTS", "Subjects")
    _scalar(sg, "USED", "Number of subjects", 1, np.int16)
    sg.add_str("NAMES", "Subject names", subject.ljust(8), 8, 1)
    sg.add_str("MARKER_SETS", "Marker sets", "PlugInGait".ljust(16), 16, 1)
    _scalar(sg, "USES_PREFIXES", "Labels have prefixes", 0, np.int16)
    pg = w.add_group(5, "PROCESSING", "Subject measurements")
    _scalar(pg, "Bodymass", "Body mass (kg)", mass_kg, np.float32)
    _scalar(pg, "Height", "Height (mm)", height_m * 1000.0, np.float32)
    _scalar(pg, "LegLength", "Leg length (mm)",
            (p.thigh_length + p.shank_length + p.foot_radius - p.foot_centre_y) * 1000, np.float32)
    mg = w.add_group(6, "MANUFACTURER", "Writer")
    mg.add_str("COMPANY", "Company", "slippipe", 8)
    mg.add_str("SOFTWARE", "Software", "slippipe.simulate (py-c3d writer)", 33)
    frames_out = []
    for i in range(n_frames):
        pts = np.zeros((n_markers, 5), dtype=np.float32)
        pts[:, :3] = xyz[i]
        pts[:, 3] = 1.0
        pts[:, 4] = 7
        bad = invalid[i]
        pts[bad, :3] = 0.0
        pts[bad, 3] = -1.0
        pts[bad, 4] = 0
        a = ana[i * per_frame:(i + 1) * per_frame].T.astype(np.float32) if analog else np.zeros((0, per_frame))
        frames_out.append((pts, a))
    w.add_frames(frames_out)
    with open(path, "wb") as fh:
        w.write(fh)


def _scalar(group, name, desc, value, dtype):
    """A 0-dimensional C3D parameter (as Vicon writes USED, Bodymass...)."""
    group.add_param(name, desc=desc, bytes_per_element=np.dtype(dtype).itemsize,
                    bytes=np.array(value, dtype=dtype).tobytes(), dimensions=[])


def _harness_channel(log: HybridLog, sl: slice, n: int, *, seed: int) -> dict:
    """The harness load cell's analog channel (N, at the analog rate) and what it was made from.

    The rope tension of the simulation (``HybridLog.harness``: 0 while slack) plus the load cell's zero offset
    and noise, drawn from their own generator (seeded with the trial's seed and :data:`HARNESS_SEED_SALT`), so
    that the channel adds nothing to the draws of the markers, plates and shoe log.
    """
    rope = np.zeros(len(log.time)) if log.harness is None else np.asarray(log.harness, dtype=float)
    ch = rope[sl]
    if ch.shape[0] < n:  # the simulation ended inside the last frame (a fall): hold
        ch = np.concatenate([ch, np.repeat(ch[-1:], n - ch.shape[0])])
    g = np.random.default_rng([int(seed), HARNESS_SEED_SALT])
    offset = float(g.uniform(-HARNESS_OFFSET_N, HARNESS_OFFSET_N))
    out = ch + offset + g.normal(0.0, HARNESS_NOISE_N, ch.shape[0])
    i = int(np.argmax(rope)) if rope.size else 0
    return {"channel": out, "offset_n": offset, "peak_n": float(rope.max()) if rope.size else 0.0,
            "peak_time_sim_s": float(log.time[i]) if rope.size and rope[i] > 0 else None}
