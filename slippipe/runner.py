"""The ingest job: raw files in, one HDF5 trial file out, stage by stage.

:func:`ingest_file` reads one C3D file (and its shoe force log, when one is
paired with it), runs the ingest stages and writes the trial file
atomically. :func:`ingest_batch` does that for many files, in parallel
processes, and never stops at a bad trial: each result says ``ok`` or
``failed`` with the reason.
"""

from __future__ import annotations

import hashlib
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import OutputExistsError, SlippipeError
from .trial import Channel, Group, Trial

__all__ = ["IngestOptions", "IngestResult", "ingest_file", "ingest_batch", "raw_groups", "sha256_file"]


@dataclass(frozen=True)
class IngestOptions:
    """Options of ``slippipe ingest`` (see ``slippipe ingest --help``).

    Attributes
    ----------
    fz_min_n : float, default 20.0
        COP threshold on the vertical plate force, N.
    force : bool, default False
        Replace existing outputs.
    compress : bool, default False
        gzip large datasets (files about 2x smaller, writing 3-4x slower).
    debug : bool, default False
        Keep tracebacks of internal errors in the result.
    markerset : str or None, default None
        Marker set name or mapping file (JSON/TOML); None: Plug-in Gait.
    cutoff_hz : float or None, default 6.0
        Marker low-pass cutoff (zero-lag Butterworth, two-pass corrected); None: no filter.
    max_gap : int, default 10
        Longest marker gap filled by cubic spline, frames.
    event_source : {"auto", "force", "kinematic", "c3d"}, default "auto"
        Where gait events come from (see :class:`slippipe.gait.events.EventParams`).
    event_threshold_n : float, default 20.0
        Vertical force threshold for force-based contacts, N.
    threshold_bw : float, default 0.10
        Normal force below which COP and RCOF are masked, fraction of body weight.
    available_cof : float or None, default None
        Available friction; steps whose early-stance RCOF exceeds it are marked (predicted slips).
    n_boot : int, default 200
        Bootstrap replicates (over steps) for the circle-fit confidence intervals.
    sync_method : {"auto", "trigger", "xcorr", "events"}, default "auto"
        Clock synchronization of paired shoe force logs (see :func:`slippipe.shoe.sync.estimate_sync`).
    sync_search_s : float, default 2.0
        Half-width of the clock-offset search window, s.
    forcelog_rate_hz : float or None, default None
        Sampling rate of headerless force logs without a sidecar, Hz.
    """

    fz_min_n: float = 20.0
    force: bool = False
    compress: bool = False
    debug: bool = False
    markerset: str | None = None
    cutoff_hz: float | None = 6.0
    max_gap: int = 10
    event_source: str = "auto"
    event_threshold_n: float = 20.0
    threshold_bw: float = 0.10
    available_cof: float | None = None
    n_boot: int = 200
    sync_method: str = "auto"
    sync_search_s: float = 2.0
    forcelog_rate_hz: float | None = None


@dataclass
class IngestResult:
    """Outcome of one trial.

    Attributes
    ----------
    source : str
        Input file.
    trial_id : str
        Identity used for the output.
    status : str
        ``"ok"``, ``"failed"`` or ``"skipped"`` (output exists, no ``--force``).
    output : str
        Written file ("" when none).
    error : str
        One-line reason when not ok.
    n_frames, n_markers, n_plates : int
        Sizes of what was read.
    rate_hz : float
        Point rate.
    duration_s : float
        Trial duration.
    problems : list of str
        Things found and handled (reader quirks, lab-frame notes).
    seconds : float
        Wall time.
    """

    source: str
    trial_id: str
    status: str = "failed"
    output: str = ""
    error: str = ""
    n_frames: int = 0
    n_markers: int = 0
    n_plates: int = 0
    rate_hz: float = 0.0
    duration_s: float = 0.0
    problems: list = field(default_factory=list)
    stages: list = field(default_factory=list)
    n_steps: int = 0
    forcelog: str = ""
    sync: str = ""
    seconds: float = 0.0
    internal: bool = False
    traceback: str = ""

    def to_dict(self) -> dict:
        """Plain dict for JSON."""
        d = asdict(self)
        if not d["traceback"]:
            d.pop("traceback")
        return d


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def raw_groups(trial: Trial) -> dict[str, Group]:
    """The ``/raw`` and ``/events`` groups of a trial (documented in ``docs/hdf5.md``).

    Parameters
    ----------
    trial : Trial
        As read by :func:`slippipe.io.c3d.read_trial`.

    Returns
    -------
    dict of str to Group
    """
    pts = trial.points
    p_items: dict = {"time": Channel(pts.time, "s", None, (), {"first_frame": int(pts.attrs.get("first_frame", 1))})}
    for name, ch in pts.channels.items():
        p_items[name] = ch
    p_items["labels"] = Channel(np.asarray(trial.marker_labels, dtype=object), "1")
    points = Group(p_items, {"rate_hz": pts.rate_hz, "n_frames": pts.n_samples, "clock": "mocap",
                             "first_frame": int(pts.attrs.get("first_frame", 1))})
    raw_items: dict = {"points": points}
    if trial.analog is not None:
        a = trial.analog
        data = a.channels["data"]
        raw_items["analog"] = Group({
            "time": Channel(a.time, "s"),
            "data": Channel(data.data, "mixed", None, (), {"units": list(data.attrs["units"]),
                                                          "orig_units": list(data.attrs["orig_units"])}),
            "labels": Channel(np.asarray(data.attrs["labels"], dtype=object), "1"),
            "units": Channel(np.asarray(data.attrs["units"], dtype=object), "1"),
        }, {"rate_hz": a.rate_hz, "n_samples": a.n_samples, "clock": "mocap"})
    fps: dict = {}
    for fp in trial.forceplates:
        fps[fp.name] = Group({
            "force": Channel(fp.force, "N", "lab", ("x", "y", "z"), {"quantity": "ground reaction force on the subject"}),
            "moment": Channel(fp.moment, "N*m", "lab", ("x", "y", "z"),
                              {"about": "centre of the plate's working surface"}),
            "cop": Channel(fp.cop, "m", "lab", ("x", "y", "z"), {"fz_min_n": fp.fz_min_n}),
            "free_moment": Channel(fp.free_moment, "N*m", "lab", (), {"axis": "vertical (+y)"}),
            "corners": Channel(fp.corners, "m", "lab", ("x", "y", "z")),
            "centre": Channel(fp.centre, "m", "lab", ("x", "y", "z")),
        }, {"plate_type": fp.plate_type, "fz_min_n": fp.fz_min_n, "time": "/raw/analog/time"})
    raw_items["forceplates"] = Group(fps, {"n_plates": len(fps)})
    raw = Group(raw_items, {"stage_version": 1, "inputs": [], "created_by": "slippipe.io.c3d.read_trial"})
    ev = trial.events
    events = Group({
        "time": Channel(np.array([e.time for e in ev], dtype=float), "s"),
        "kind": Channel(np.array([e.kind for e in ev], dtype=object), "1"),
        "side": Channel(np.array([e.side for e in ev], dtype=object), "1"),
        "source": Channel(np.array([e.source for e in ev], dtype=object), "1"),
    }, {"stage_version": 1, "clock": "mocap"})
    return {"raw": raw, "events": events}


def _root_attrs(trial: Trial, source: Path, digest: str, entities: dict) -> dict:
    prov = dict(trial.provenance)
    attrs = {
        "trial_id": trial.trial_id,
        "source_files": [{"path": str(source), "sha256": digest, "bytes": source.stat().st_size, "kind": "c3d"}],
        "subject_mass_kg": trial.subject.mass_kg,
        "subject_height_m": trial.subject.height_m,
        "subject_name": trial.subject.name,
        "lab_rotation": trial.lab_rotation,
        "lab_frame": prov.get("lab_frame", {}),
        "lab_frame_axes": "x forward (walking direction), y up, z = x cross y",
        "c3d_processor": prov.get("processor", ""),
        "c3d_storage": prov.get("storage", ""),
        "c3d_first_frame": int(prov.get("first_frame", 1)),
        "problems": list(prov.get("problems", [])),
        "manufacturer": prov.get("manufacturer", ""),
    }
    for key in ("sub", "ses", "task", "run", "acq"):
        if key in entities:
            attrs[{"sub": "subject", "ses": "session"}.get(key, key)] = entities[key]
    return attrs


def ingest_file(path: str | os.PathLike, out_path: str | os.PathLike, *, trial_id: str,
                entities: dict | None = None, options: IngestOptions = IngestOptions()) -> IngestResult:
    """Ingest one trial.

    Parameters
    ----------
    path : str or os.PathLike
        C3D file (read only).
    out_path : str or os.PathLike
        HDF5 file to write.
    trial_id : str
        Identity of the trial.
    entities : dict, optional
        BIDS entities of the name.
    options : IngestOptions
        See :class:`IngestOptions`.

    Returns
    -------
    IngestResult
        Never raises for bad input: the reason is in ``error``.
    """
    from .io.c3d import read_trial
    from .io.hdf5 import write_trial_file

    t0 = time.perf_counter()
    path, out_path = Path(path), Path(out_path)
    res = IngestResult(str(path), trial_id)
    try:
        if out_path.exists() and not options.force:
            raise OutputExistsError(f"{out_path}: output exists. Use --force to replace it.")
        trial = read_trial(path, fz_min_n=options.fz_min_n, trial_id=trial_id)
        res.n_frames = trial.points.n_samples
        res.n_markers = len(trial.marker_labels)
        res.n_plates = len(trial.forceplates)
        res.rate_hz = float(trial.points.rate_hz)
        res.duration_s = float(trial.points.time[-1] - trial.points.time[0]) if res.n_frames else 0.0
        groups = raw_groups(trial)
        problems = list(trial.provenance.get("problems", []))
        if not trial.forceplates:
            problems.append("no force plates in this trial")
        res.stages = ["raw"]
        shoe = _run_forcelog(path, trial, options, problems, res, groups)
        kin = _run_kinematics(trial, options, problems, res, shoe_forces=shoe)
        if kin is not None:
            groups.update(kin.groups())
            kinetics = _run_kinetics(trial, kin, options, problems, res, groups.get("forces"))
            if kinetics is not None:
                groups["kinetics"] = kinetics
                groups["steps"] = _join_step_rcof(groups["steps"], kinetics)
        trial = _with_problems(trial, problems)
        root = _root_attrs(trial, path, trial.provenance.get("sha256") or sha256_file(path), entities or {})
        write_trial_file(out_path, groups, root_attrs=root, force=options.force, compress=options.compress)
        res.status, res.output, res.problems = "ok", str(out_path), problems
    except OutputExistsError as exc:
        res.status, res.error = "skipped", str(exc)
    except SlippipeError as exc:
        res.status, res.error = "failed", str(exc)
    except Exception as exc:  # an internal bug: report it, keep the batch going
        res.status, res.internal = "failed", True
        res.error = f"{path}: internal error ({type(exc).__name__}: {exc}); rerun with --debug"
        res.traceback = traceback.format_exc()
    res.seconds = time.perf_counter() - t0
    return res


def _run_forcelog(path: Path, trial: Trial, options: IngestOptions, problems: list, res: "IngestResult",
                  groups: dict) -> dict | None:
    """Pair, read and synchronize the trial's shoe force log, if it has one.

    Adds ``raw/forcelog`` (logger clock, untouched), ``sync`` and ``forces`` to ``groups`` and
    returns the per-foot (time, normal force) on the mocap clock for event detection. A sync
    that is ambiguous or impossible is refused: the log is stored raw, ``/sync`` records the
    refusal, and the trial goes on without shoe forces.
    """
    from .errors import SyncError
    from .io.forcelog import find_forcelog, read_forcelog
    from .shoe.sync import estimate_sync, forces_group, raw_forcelog_group
    from .trial import Group

    log_path = find_forcelog(path)
    if log_path is None:
        return None
    log = read_forcelog(log_path, rate_hz=options.forcelog_rate_hz)
    res.forcelog = str(log_path)
    groups["raw/forcelog"] = raw_forcelog_group(log)
    problems.extend(f"force log: {p}" for p in log.problems)
    try:
        sync = estimate_sync(trial, log, method=options.sync_method, search_s=options.sync_search_s,
                             threshold_n=options.event_threshold_n)
    except SyncError as exc:
        problems.append(f"force log not synchronized: {exc}")
        res.sync = "refused"
        groups["sync"] = Group({}, {"success": False, "method": options.sync_method, "message": str(exc),
                                    "stage_version": 1})
        return None
    groups["sync"] = sync.to_group()
    forces = forces_group(trial, log, sync, markers=options.markerset, fz_min_n=options.event_threshold_n)
    groups["forces"] = forces
    res.stages += ["sync", "forces"]
    res.sync = f"{sync.method} offset {sync.offset_s:+.4f} s"
    shoe = {}
    for foot, g in forces.items.items():
        if foot in ("left", "right") and "force" in g.items:
            shoe[foot] = (np.asarray(g["time"].data), np.asarray(g["force"].data)[:, 1])
    return shoe or None


def _run_kinematics(trial: Trial, options: IngestOptions, problems: list, res: "IngestResult",
                    shoe_forces: dict | None = None):
    """Kinematics, events, phases and steps; a trial without the needed markers keeps its raw data."""
    from .errors import MarkerSetError
    from .gait.events import EventParams
    from .methods.filtering import FilterParams
    from .gait.sagittal import KinematicsParams, compute_kinematics

    if trial.points.n_samples < 2 or not trial.marker_labels:
        problems.append("kinematics not computed: the trial has no marker trajectories")
        return None
    params = KinematicsParams(markerset=options.markerset,
                              filter=FilterParams(cutoff_hz=options.cutoff_hz, max_gap=options.max_gap))
    event_params = EventParams(source=options.event_source, threshold_n=options.event_threshold_n)
    try:
        if shoe_forces:
            from .gait.events import compute_events
            from .gait.sagittal import compute_sagittal

            evr = compute_events(trial, sagittal=compute_sagittal(trial, params=params), params=event_params,
                                 shoe_forces=shoe_forces)
            kin = compute_kinematics(trial, params=params, events=evr)
        else:
            kin = compute_kinematics(trial, params=params, event_params=event_params)
    except MarkerSetError as exc:
        problems.append(f"kinematics not computed: {exc}")
        return None
    res.stages += ["kinematics", "events", "phases", "steps"]
    res.n_steps = int(kin.events.steps.n_rows)
    q = np.asarray(kin.q)
    if q.size and np.all(np.isnan(q[:, 2])) and np.any(np.isfinite(q[:, 0])):
        problems.append("kinematics: q3 and q4 (hip angles against the trunk) are NaN: no trunk markers found "
                        "for the marker set's 'trunk' key; the clinical hip flexion (against the pelvis) is computed")
    return kin


def _run_kinetics(trial: Trial, kin, options: IngestOptions, problems: list, res: "IngestResult",
                  forces: Group | None = None):
    """Per-foot GRF, ankle-frame COP, RCOF and rollover-circle fits, from force plates and shoe sensors.

    Two circle fits are stored per foot: ``circle``, of the COP in the foot ("ankle") frame of
    docs/model.md §1.1, and ``rollover``, of the COP in the shank-based ankle frame of the roll-over
    shape literature (Hansen et al. 2004), over heel contact to 80 % of stance. A real foot lies flat
    while the COP runs along the sole, so the foot-frame path is nearly straight; the shank-frame
    path is the arc the paper's circle (R = 0.22 m) describes.

    The clean plate contacts give ``/kinetics/<side>/...``, ``/kinetics/{circle,rollover,steps}``.
    With shoe forces (``forces``, the ``/forces`` group of :func:`slippipe.shoe.sync.forces_group`), the
    shoe stances give the same layout under ``/kinetics/shoe/`` (:func:`_kinetics_two_frames`), also for a
    trial without plates. Returns None when the trial has neither.
    """
    from .frames import foot_frames
    from .gait.kinetics import STAGE_VERSION, compute_kinetics, shank_frames

    has_shoe = forces is not None and any(isinstance(forces.items.get(s), Group) for s in ("left", "right"))
    if not trial.forceplates and not has_shoe:
        return None
    pts = kin.sagittal.points
    sides = [s for s in ("left", "right") if all(f"{s}_{k}" in pts for k in ("ankle", "heel", "toe", "knee"))]
    foot = {s: foot_frames(pts[f"{s}_ankle"], pts[f"{s}_heel"], pts[f"{s}_toe"], name=f"ankle_{s}") for s in sides}
    shank = {s: shank_frames(pts[f"{s}_ankle"], pts[f"{s}_knee"], pts[f"{s}_heel"], pts[f"{s}_toe"]) for s in sides}
    if trial.forceplates:
        common = dict(contacts=kin.events.plate_contacts, threshold_bw=options.threshold_bw,
                      available_cof=options.available_cof, frames_time=kin.time, n_boot=options.n_boot)
        g = _kinetics_two_frames(lambda **kw: compute_kinetics(trial, **kw), foot, shank, problems, "kinetics",
                                 **common)
    else:
        g = Group({}, {"stage_version": STAGE_VERSION, "n_contacts": 0, "n_clean_contacts": 0,
                       "plates": "none: kinetics from the shoe sensors only (/kinetics/shoe)"})
    if has_shoe:
        from .gait.kinetics import GRAVITY_M_S2, compute_shoe_kinetics

        mass = float(trial.subject.mass_kg)
        common = dict(body_weight_n=mass * GRAVITY_M_S2 if np.isfinite(mass) and mass > 0 else None,
                      threshold_bw=options.threshold_bw, available_cof=options.available_cof, frames_time=kin.time,
                      n_boot=options.n_boot, contact_threshold_n=options.event_threshold_n)
        g.items["shoe"] = _kinetics_two_frames(lambda **kw: compute_shoe_kinetics(forces, **kw), foot, shank,
                                               problems, "kinetics (shoe)", **common)
    res.stages.append("kinetics")
    return g


def _kinetics_two_frames(compute, foot: dict, shank: dict, problems: list, prefix: str, **common) -> Group:
    """Run one kinetics source (plates or shoes) in the foot and in the shank frames and merge the two.

    ``compute(ankle_frames=..., fit_window=..., **common)`` is :func:`slippipe.gait.kinetics.compute_kinetics`
    or :func:`slippipe.gait.kinetics.compute_shoe_kinetics` with its data bound. The foot-frame result is
    returned, with each side's ``rollover`` circle and ``cop_shank`` and the pooled ``rollover`` of the
    shank-frame run added; fit warnings become ``problems`` (prefixed by `prefix`).
    """
    import warnings

    from .errors import SlippipeWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SlippipeWarning)
        g = compute(ankle_frames=foot, **common)
        g_roll = compute(ankle_frames=shank, fit_window=(0.0, 0.8), **common)
    for w in caught:
        if issubclass(w.category, SlippipeWarning):
            msg = str(w.message).split(" Pass warn_poorly_conditioned")[0]
            problems.append(f"{prefix}: {msg}")
    for s in foot:
        if s in g.items and s in g_roll.items:
            roll = g_roll.items[s].items["circle"]
            roll.attrs["frame"] = f"shank_{s}"
            roll.attrs["fit_window"] = [0.0, 0.8]
            g.items[s].items["rollover"] = roll
            g.items[s].items["cop_shank"] = g_roll.items[s].items["cop_ankle"]
    if "circle" in g_roll.items:
        g.items["rollover"] = g_roll.items["circle"]
    g.attrs["rollover_definition"] = ("circle fit of the COP in the shank-based ankle frame (origin ankle joint "
                                      "centre, y along the shank), heel contact to 80 % of stance; Hansen et al. 2004")
    _check_convex(g, problems, prefix)
    return g


def _check_convex(g: Group, problems: list, prefix: str) -> None:
    """Mark circle fits whose centre lies below the COP path: an inverted arc is no rolling foot.

    A rolling foot's contact path is the bottom of its circle, so the centre must lie above the
    path; a fit through a path that bends the other way can still be well conditioned numerically
    (c3d.org TYPE-2a: R = 0.14 m, centre 17 cm below the ankle). Sets the attribute ``convex`` and
    reports the fit.
    """
    for side in ("left", "right"):
        sg = g.items.get(side)
        if not isinstance(sg, Group):
            continue
        for circle_key, cop_key in (("circle", "cop_ankle"), ("rollover", "cop_shank")):
            c, cop = sg.items.get(circle_key), sg.items.get(cop_key)
            if not isinstance(c, Group) or cop is None:
                continue
            centre = np.asarray(c.attrs.get("center_m", [np.nan, np.nan]), dtype=float)
            y = np.asarray(cop.data, dtype=float)[:, 1]
            y = y[np.isfinite(y)]
            if not (centre.size == 2 and np.isfinite(centre[1]) and y.size):
                continue
            convex = bool(centre[1] > np.median(y))
            c.attrs["convex"] = convex
            if not convex:
                problems.append(f"{prefix}: {side} {circle_key} fit has its centre {centre[1]:.3f} m, below the COP "
                                f"path (median {np.median(y):.3f} m): an inverted arc, not a rolling-foot shape")


def _join_step_rcof(steps, kinetics):
    """Add each step's RCOF to the step table: from its clean plate contact, else from its shoe stance.

    Steps are matched by side and strike time within 60 ms to the clean rows of ``kinetics["steps"]``
    (plates) and then of ``kinetics["shoe/steps"]`` (shoes); plate values take precedence. The
    ``rcof_source`` column says which one was used (``"plate"``, ``"shoe"`` or ``""``).
    """
    from .trial import Table

    cols = dict(steps.columns)
    n = steps.n_rows
    add = {"plate": np.full(n, "", dtype=object), "peak_rcof": np.full(n, np.nan), "peak_rcof_x": np.full(n, np.nan),
           "mean_rcof": np.full(n, np.nan), "exceeds_available": np.zeros(n, dtype=bool),
           "rcof_source": np.full(n, "", dtype=object)}
    sources = [(name, kinetics[key]) for name, key in (("plate", "steps"), ("shoe", "shoe/steps")) if key in kinetics]
    for i in range(n):
        side, t = cols["side"][i], float(cols["strike_time"][i])
        for name, ks_table in sources:
            ks = ks_table.columns
            best, best_dt = None, 0.06
            for j in range(ks_table.n_rows):
                if ks["side"][j] == side and bool(ks["clean"][j]) and abs(float(ks["t_strike"][j]) - t) < best_dt:
                    best, best_dt = j, abs(float(ks["t_strike"][j]) - t)
            if best is None:
                continue
            if name == "plate":
                add["plate"][i] = ks["plate"][best]
            for k in ("peak_rcof", "peak_rcof_x", "mean_rcof"):
                add[k][i] = ks[k][best]
            add["exceeds_available"][i] = bool(ks["exceeds_available"][best])
            add["rcof_source"][i] = name
            break
    cols.update(add)
    units = dict(steps.units)
    units.update({"peak_rcof": "1", "peak_rcof_x": "1", "mean_rcof": "1"})
    attrs = dict(steps.attrs)
    attrs["rcof"] = ("from /kinetics/steps (clean plate contacts), else /kinetics/shoe/steps (clean shoe stances), "
                     "matched by side and strike time (60 ms); rcof_source says which")
    return Table(cols, units, attrs)


def _with_problems(trial: Trial, problems: list) -> Trial:
    from dataclasses import replace

    prov = dict(trial.provenance)
    prov["problems"] = problems
    return replace(trial, provenance=prov)


def _ingest_job(args):
    path, out, tid, entities, options = args
    return ingest_file(path, out, trial_id=tid, entities=entities, options=options)


def ingest_batch(paths: list[Path], out_dir: Path, *, options: IngestOptions = IngestOptions(), jobs: int = 1,
                 on_result: Callable[[IngestResult], None] | None = None,
                 fail_fast: bool = False) -> list[IngestResult]:
    """Ingest many trials; a bad trial is reported, not fatal.

    Parameters
    ----------
    paths : list of Path
        C3D files.
    out_dir : Path
        Output folder (``processed/``).
    options : IngestOptions
        Passed to every trial.
    jobs : int, default 1
        Worker processes.
    on_result : callable, optional
        Called with each result as it arrives (progress bars).
    fail_fast : bool, default False
        Stop at the first failed trial (trials run one after the other); the
        results returned are those of the trials run.

    Returns
    -------
    list of IngestResult
        In the order of ``paths``.
    """
    from .io.paths import output_path, unique_trial_ids

    tps = unique_trial_ids(list(paths))
    tasks = [(tp.source, output_path(out_dir, tp), tp.trial_id, tp.entities, options) for tp in tps]
    results: list[IngestResult | None] = [None] * len(tasks)
    if jobs <= 1 or len(tasks) <= 1 or fail_fast:
        for i, task in enumerate(tasks):
            results[i] = _ingest_job(task)
            if on_result:
                on_result(results[i])
            if fail_fast and results[i].status == "failed":
                break
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_ingest_job, task): i for i, task in enumerate(tasks)}
            from concurrent.futures import as_completed

            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except Exception as exc:  # a worker died
                    results[i] = IngestResult(str(tasks[i][0]), tasks[i][2], "failed",
                                              error=f"{tasks[i][0]}: worker failed ({exc})", internal=True)
                if on_result:
                    on_result(results[i])
    return [r for r in results if r is not None]
