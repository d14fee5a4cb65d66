"""Ingest: one C3D file (and its shoe log) to a trial file in named steps, and a batch of them with its sessions."""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from ..errors import OutputExistsError, SlippipeError, capture_warnings
from ..gait.contacts import belt_correction_memo
from ..stages import INGEST_STAGES, get_stage
from ..stages.base import StageContext, StageParams
from ..trial import Group
from .apply import _record_digests, run_stages
from .executors import call_batch, make_executor
from .participants import participant_extras, participant_folder, shared_subject_names
from .results import TrialResult, trial_outcome
from .sessions import SessionCalibration, _calibration_role, _same_file, session_calibrations


@dataclass(frozen=True)
class IngestOptions:
    """Options of ``slippipe ingest`` that are not a stage's (see ``slippipe ingest --help``).

    Attributes
    ----------
    fz_min_n : float, default 20.0
        Force-plate COP is NaN below this vertical force, N (raw reader).
    force : bool, default False
        Replace the groups ingest writes in existing trial files.
    compress : bool, default True
        Compress large numeric datasets losslessly (:data:`slippipe.io.hdf5.CODEC`: Blosc zstd through
        ``hdf5plugin``, or LZF when it cannot be imported; ``--no-compress`` turns it off).
    debug : bool, default False
        Keep tracebacks of internal errors in the result.
    forcelog_rate_hz : float or None, default None
        Sampling rate of headerless force logs without a sidecar, Hz.
    params : mapping of str to StageParams, default {}
        Parameters per stage (missing stages use their defaults).
    mass_kg, height_m : float or None, default None
        The participant's body mass (kg) and height (m) from the command line (``--mass``,
        ``--height``): they win over every other source of ``/subject``.
    participant : str or None, default None
        The participant id from the command line (``--participant``): wins over every other rule
        (:func:`participant_id_rule`); made a BIDS label.
    shared_subject_names : mapping, default {}
        C3D subject name -> the participant folders of the batch whose trials carry it (set by
        :func:`ingest_batch`; a name in two or more folders does not name a participant).
    """

    fz_min_n: float = 20.0
    force: bool = False
    compress: bool = True
    debug: bool = False
    forcelog_rate_hz: float | None = None
    params: Mapping[str, StageParams] = field(default_factory=dict)
    mass_kg: float | None = None
    height_m: float | None = None
    participant: str | None = None
    shared_subject_names: Mapping[str, tuple] = field(default_factory=dict)


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _ingest_owned() -> set[str]:
    owned = {"raw", "calibration"}
    for name in INGEST_STAGES:
        owned.update(o.split("/")[0] for o in get_stage(name).owns)
    return owned


def _root_attrs(trial, source: Path, digest: str, entities: dict, log_path: Path | None) -> dict:
    prov = dict(trial.provenance)
    files = [{"path": str(source), "sha256": digest, "bytes": source.stat().st_size, "kind": "c3d"}]
    if log_path is not None:
        files.append({"path": str(log_path), "sha256": sha256_file(log_path), "bytes": log_path.stat().st_size,
                      "kind": "forcelog"})
    attrs = {
        "trial_id": trial.trial_id,
        "source_files": files,
        "subject_mass_kg": float(trial.subject.mass_kg),
        "subject_height_m": float(trial.subject.height_m),
        "subject_name": trial.subject.name,
        "lab_rotation": trial.lab_rotation,
        "lab_frame": prov.get("lab_frame", {}),
        "lab_frame_axes": "x forward (walking direction), y up, z = x cross y",
        "c3d_processor": prov.get("processor", ""),
        "c3d_storage": prov.get("storage", ""),
        "c3d_first_frame": int(prov.get("first_frame", 1)),
        "manufacturer": prov.get("manufacturer", ""),
    }
    for key in ("sub", "ses", "task", "run", "acq"):
        if key in entities:
            attrs[{"sub": "subject", "ses": "session"}.get(key, key)] = entities[key]
    return attrs


#: Folder names that name a condition or a session of one participant, not the participant.


def resolved_markerset(kinematics_params):
    """The kinematics' ``markerset`` option resolved: a file read into a :class:`MarkerSet`, a name kept."""
    from ..io.markersets import markerset_from_spec

    return markerset_from_spec(getattr(kinematics_params, "markerset", None))


def ingest_file(path: str | os.PathLike, out_path: str | os.PathLike, *, trial_id: str,
                entities: dict | None = None, options: IngestOptions = IngestOptions(),
                calibration: "SessionCalibration | None" = None) -> TrialResult:
    """Ingest one trial: read the raw files, run the ingest stages, write the trial file.

    Parameters
    ----------
    path : str or os.PathLike
        C3D file (read only).
    out_path : str or os.PathLike
        HDF5 file to write. An existing file is replaced only with ``options.force``;
        then its groups that ingest does not own are kept.
    trial_id : str
        Identity of the trial.
    entities : dict, optional
        BIDS entities of the name.
    options : IngestOptions
        See :class:`IngestOptions`.
    calibration : SessionCalibration or None, default None
        The session's static calibration (:func:`session_calibrations`); applied to the
        kinematics and stored as ``/calibration`` when it belongs to this trial's subject.

    Returns
    -------
    TrialResult
        Never raises for bad input: the reason is in ``error``.
    """
    from ..io.hdf5 import write_trial_file

    path, out_path = Path(path), Path(out_path)
    res = TrialResult(str(path), trial_id)
    caught: list[str] = []
    cw = None
    with trial_outcome(res, str(path)):
        try:
            if out_path.exists() and not options.force:
                raise OutputExistsError(f"{out_path}: output exists. Use --force to replace it.")
            cw = capture_warnings(caught)
            cw.__enter__()
            trial, groups, problems, extras, log_path = _read_raw(path, options, res)
            root = _ingest_root(trial, path, entities or {}, options, log_path)
            role = _calibration_role(path, calibration)
            if role:
                root["calibration_role"] = role
            if calibration is not None:
                _apply_calibration(calibration, trial, path, groups, extras, problems, res)
            _stage_extras(path, trial, entities or {}, options, root, extras, problems)
            ctx = StageContext(_memory_getter(groups), root, lambda: trial, path=out_path, extras=extras)
            ctx.problems = problems
            with belt_correction_memo():   # the events and kinetics stages correct the belts once
                run_stages(INGEST_STAGES, ctx, options.params, groups, res)
            cw.__exit__(None, None, None)
            cw = None
            ctx.problems.extend(p for p in caught if p not in ctx.problems)
            res.n_steps = int(ctx.extras.get("n_steps", 0))
            res.sync = ctx.extras.get("sync_summary", "")
            root["problems"] = list(ctx.problems)
            write_trial_file(out_path, groups, root_attrs=root, force=options.force, compress=options.compress,
                             keep=_kept_groups(out_path), finalize=partial(_record_digests, groups=groups))
            _record_ingest(res, path, out_path, ctx, extras, role, caught)
        finally:
            if cw is not None:
                cw.__exit__(None, None, None)
                res.problems.extend(p for p in caught if p not in res.problems)
    return res


def _read_raw(path: Path, options: IngestOptions, res: TrialResult):
    """Read the C3D file and its shoe force log: ``(trial, groups, problems, extras, log_path)``; ``/raw`` built."""
    from ..io.c3d import read_trial
    from ..io.forcelog import find_forcelog, read_forcelog
    from ..io.trialfile import raw_groups

    trial = read_trial(path, fz_min_n=options.fz_min_n, trial_id=res.trial_id)
    res.n_frames = trial.points.n_samples
    res.n_markers = len(trial.marker_labels)
    res.n_plates = len(trial.forceplates)
    res.rate_hz = float(trial.points.rate_hz)
    res.duration_s = float(trial.points.time[-1] - trial.points.time[0]) if res.n_frames else 0.0
    groups = raw_groups(trial)
    problems = list(trial.provenance.get("problems", []))
    if not trial.forceplates:
        problems.append("no force plates in this trial")
    extras: dict = {}
    log_path = find_forcelog(path)
    if log_path is not None:
        from ..shoe.sync import raw_forcelog_group

        log = read_forcelog(log_path, rate_hz=options.forcelog_rate_hz)
        res.forcelog = str(log_path)
        groups["raw"].items["forcelog"] = raw_forcelog_group(log)
        problems.extend(f"force log: {p}" for p in log.problems)
        extras["forcelog"] = log
    res.stages = ["raw"]
    return trial, groups, problems, extras, log_path


def _ingest_root(trial, path: Path, entities: dict, options: IngestOptions, log_path: Path | None) -> dict:
    """The trial file's root attributes from the raw files and the reader's options."""
    root = _root_attrs(trial, path, trial.provenance.get("sha256") or sha256_file(path), entities, log_path)
    root["reader_params"] = {"fz_min_n": float(options.fz_min_n), "forcelog_rate_hz": options.forcelog_rate_hz,
                             "compress": bool(options.compress)}
    return root


def _apply_calibration(calibration, trial, path: Path, groups: dict, extras: dict, problems: list,
                       res: TrialResult) -> None:
    """The session's calibration for the kinematics and as ``/calibration``, when it is this trial's subject's."""
    applied, note = calibration.applies_to(trial, path)
    if applied:
        extras["calibration"] = calibration.calibration
        groups["calibration"] = calibration.group()
        res.stages.append("calibration")
    if note:
        problems.append(note)


def _stage_extras(path: Path, trial, entities: dict, options: IngestOptions, root: dict, extras: dict,
                  problems: list) -> None:
    """What the ingest stages get beside the groups: a --markerset file read, the participant, the overrides."""
    markerset = resolved_markerset(options.params.get("kinematics"))
    if markerset is not None and not isinstance(markerset, str):
        extras["markerset_object"] = markerset   # a --markerset file, read here (the science reads no file)
    extras.update(participant_extras(path, trial, entities, problems, override=options.participant,
                                     shared_names=options.shared_subject_names))
    root["participant_id"] = extras["participant_id"]
    root["participant_id_source"] = extras["participant_id_source"]
    root["participant_id_original"] = extras["participant_id_original"]
    extras["subject_overrides"] = {"mass_kg": options.mass_kg, "height_m": options.height_m}


def _memory_getter(groups: dict) -> Callable:
    """``get(name)`` of a StageContext over the groups computed in memory (``"kinematics/flexion"`` included)."""

    def get(name):
        key = name.strip("/")
        top, _, rest = key.partition("/")
        node = groups.get(top)
        if node is None or not rest:
            return node
        return node[rest] if (isinstance(node, Group) and rest in node) else None

    return get


def _kept_groups(out_path: Path) -> list[str] | None:
    """The groups of an existing trial file that ingest does not own (carried over; never stale ingest groups)."""
    if not out_path.exists():
        return None
    import h5py

    try:
        with h5py.File(out_path, "r") as f_old:
            owned = _ingest_owned()
            return [k for k in f_old.keys() if k not in owned]
    except OSError:
        return None


def _record_ingest(res: TrialResult, path: Path, out_path: Path, ctx: StageContext, extras: dict, role: str,
                   caught: list) -> None:
    """The ingested trial's result: ok (refused when no kinematics could be made), its problems and summary."""
    res.status, res.output, res.problems = "ok", str(out_path), list(ctx.problems)
    cal_line = next((p for p in ctx.problems if p.startswith(("calibration:", "static calibration:"))), "")
    res.summary = {"n_steps": res.n_steps, "sync": res.sync, "participant_id": extras["participant_id"],
                   "calibration_role": role, "calibration": cal_line, "n_warnings": len(caught)}
    if "kinematics" in res.skipped_stages:
        # the trial file is written (its /raw, plates, shoe log), but no gait result can come from it
        res.status = "refused"
        res.error = f"{path}: kinematics: {res.skipped_stages['kinematics']}"


def _ingest_job(task):
    path, out, tid, entities, options, calibration = task
    return ingest_file(path, out, trial_id=tid, entities=entities, options=options, calibration=calibration)


def _record_used_by(results: list[TrialResult], cals: dict, tasks, earlier: Mapping[str, Path] = {}) -> None:
    """Write, into each calibration trial's file, which walks of this batch used it (root ``calibration_used_by``:
    ``[{trial_id, file, source}]``) and what it gave them (root ``calibration_summary``: role, reason, applied,
    mass_kg, mass_source, height_m, foot_pitch_offset_deg [left, right]).

    Only files of this batch's output (the calibration trial's own, when it was ingested now or before);
    earlier entries of other walks are kept.
    """
    from ..io.hdf5 import _read_attrs, _set_attrs, write_groups

    out_of = {**{k: Path(v) for k, v in earlier.items()}, **{str(Path(t[0]).resolve()): Path(t[1]) for t in tasks}}
    used: dict[str, list] = {}
    summaries: dict[str, dict] = {}
    for r in results:
        sc = cals.get(r.source)
        if sc is None or not sc.static_path or r.status != "ok" or _same_file(r.source, sc.static_path):
            continue
        if "calibration" not in r.stages:
            continue
        key = str(Path(sc.static_path).resolve())
        used.setdefault(key, []).append({"trial_id": r.trial_id, "file": Path(r.output).name, "source": r.source})
        cal = sc.calibration
        summaries[key] = {"role": "static" if getattr(cal, "has_static", True) else "hip range of motion",
                          "reason": sc.reason, "applied": sc.applied(),
                          "mass_kg": float(getattr(cal, "mass_kg", float("nan"))),
                          "mass_source": str(getattr(cal, "mass_source", "")),
                          "height_m": float(getattr(cal, "height_m", float("nan"))),
                          "foot_pitch_offset_deg": [math.degrees(float(v)) for v in
                                                    getattr(cal, "foot_pitch_offset_rad", (0.0, 0.0))]}
    for static, walks in used.items():
        target = out_of.get(static)
        if target is None or not target.exists():
            continue
        def record(f, walks=walks, summary=summaries.get(static, {})):
            old = _read_attrs(f).get("calibration_used_by") or []
            keep = [w for w in old if isinstance(w, dict) and w.get("trial_id") not in {x["trial_id"] for x in walks}]
            _set_attrs(f, {"calibration_used_by": sorted(keep + walks, key=lambda w: w["trial_id"]),
                           "calibration_summary": summary})

        try:    # atomically (a copy renamed over the file), so that its stored digests stay trusted (docs/hdf5.md)
            write_groups(target, {}, finalize=record)
        except (OSError, SlippipeError):
            continue


def _earlier_outputs(out_dir: Path, tps) -> dict[str, Path]:
    """Trial files already in `out_dir` made from these sources (non-BIDS): source (resolved) -> file.

    A walk re-ingested alone replaces its file where the batch put it, not a second copy elsewhere.
    """
    wanted = {f"{tp.trial_id}_desc-slippipe_trial.h5": str(Path(tp.source).resolve()) for tp in tps
              if not tp.entities.get("sub")}
    out: dict[str, Path] = {}
    if not wanted or not out_dir.is_dir():
        return out
    for f, source in _trial_files_and_sources(out_dir, lambda f: f.name in wanted):
        src = wanted[f.name]
        if _same_file(source, src):
            out.setdefault(src, f)
    return out


def _trial_files_and_sources(out_dir: Path, want: Callable[[Path], bool]):
    """``(trial file, its C3D source path)`` for the readable trial files below `out_dir` that `want` accepts."""
    import h5py

    from ..io.hdf5 import _read_attrs

    for f in out_dir.rglob("*_desc-slippipe_trial.h5"):
        if not want(f):
            continue
        try:
            with h5py.File(f, "r") as h:
                files = _read_attrs(h).get("source_files") or []
        except (OSError, SlippipeError):
            continue
        if files and isinstance(files[0], dict):
            yield f, str(files[0].get("path", ""))


def _implied_roots(out_dir: Path) -> list[Path]:
    """The input roots of the earlier runs into `out_dir` (non-BIDS files mirror their folders below one), deepest
    first: for each trial file, its source's folder with as many levels removed as the file lies below `out_dir`."""
    roots: set[Path] = set()
    if not out_dir.is_dir():
        return []

    def non_bids(f: Path) -> bool:
        rel = f.parent.relative_to(out_dir)
        return not (rel.parts and rel.parts[0].startswith("sub-"))

    for f, source in _trial_files_and_sources(out_dir, non_bids):
        rel = f.parent.relative_to(out_dir)
        src = Path(source).resolve()
        ups = src.parents
        n = len(rel.parts)
        if n < len(ups) and [p.name for p in [src.parent, *src.parent.parents][:n]][::-1] == list(rel.parts):
            roots.add(ups[n])
    return sorted(roots, key=lambda r: -len(r.parts))


def ingest_batch(paths: list[Path], out_dir: Path, *, options: IngestOptions = IngestOptions(), jobs: int = 1,
                 scheduler: str | None = None, executor=None,
                 on_result: Callable[[TrialResult], None] | None = None,
                 fail_fast: bool = False, calibrate: bool = True, static: str | os.PathLike | None = None,
                 inputs: Sequence[Path] | None = None) -> list[TrialResult]:
    """Ingest many trials; a bad trial is reported, not fatal.

    Parameters
    ----------
    paths : list of Path
        C3D files.
    out_dir : Path
        Output folder (``processed/``): BIDS trials under ``sub-XX/ses-YY/``, other trials in the folders
        they have below the input root (:func:`slippipe.io.paths.input_root`).
    options : IngestOptions
        Passed to every trial.
    jobs : int, default 1
        Worker processes (ignored when `executor` or `scheduler` is given).
    scheduler : str or None, default None
        Dask scheduler address, or ``"local"``.
    executor : executor or None, default None
        An executor to reuse (it is not closed here).
    on_result : callable, optional
        Called with each result as it arrives.
    fail_fast : bool, default False
        Stop at the first failed trial.
    calibrate : bool, default True
        Find each session's static trial and apply its calibration (:func:`session_calibrations`).
    static : path-like or None, default None
        ``--static FILE``: the static trial of every trial given.
    inputs : sequence of Path, optional
        The PATHS given on the command line (for the input root; default `paths`).

    Returns
    -------
    list of TrialResult
        In the order of `paths`.
    """
    import dataclasses as _dc

    from ..io.paths import input_root, unique_trial_ids

    paths = list(paths)
    if static is not None and not any(_same_file(p, static) for p in paths):
        paths.append(Path(static))  # the static trial given is ingested too (skipped when its file exists)
    tps = unique_trial_ids(paths)
    root = input_root(paths, list(inputs) if inputs else None)
    kin = options.params.get("kinematics")
    caught: list[str] = []
    own = executor is None   # the batch's executor, made here (and closed) unless given: the sessions use it too
    ex = make_executor(jobs=jobs, scheduler=scheduler) if own else executor
    try:
        with capture_warnings(caught):
            # a parallel executor computes the sessions in its workers (fail-fast runs every task here)
            cals = session_calibrations(tps, markerset=resolved_markerset(kin), static=static,
                                        executor=None if fail_fast else ex) if calibrate else {}
            shared = shared_subject_names(tps) if options.participant is None else {}
        if shared:
            options = _dc.replace(options, shared_subject_names=shared)
        out_path, earlier = _output_paths(Path(out_dir), tps, cals, root)
        tasks = [(tp.source, out_path(tp), tp.trial_id, tp.entities, options, cals.get(str(tp.source)))
                 for tp in tps]
        results = call_batch(_ingest_job, tasks, describe=lambda t: (t[0], t[2]), executor=ex, on_result=on_result,
                             fail_fast=fail_fast)
    finally:
        if own:
            ex.close()
    if caught:  # warnings of the session search (reading the static trials): the walks' problems
        for r in results:
            if r.source in cals:
                r.problems.extend(f"calibration search: {w}" for w in caught if w not in r.problems)
    _record_used_by(results, cals, tasks, earlier)
    _note_calibration_trials(results, cals)
    return results


def _output_paths(out_dir: Path, tps, cals: dict, root: Path | None) -> tuple[Callable, dict[str, Path]]:
    """``(out_path(tp), earlier)``: each trial's file below `out_dir` (its earlier file when a run made one), and
    those earlier files (source, resolved -> file)."""
    from ..io.paths import output_path, parse_trial_path

    statics = [parse_trial_path(sc.static_path) for sc in {id(v): v for v in cals.values()}.values()
               if sc.static_path]
    earlier = _earlier_outputs(out_dir, list(tps) + statics)
    implied = _implied_roots(out_dir) if any(not tp.entities.get("sub") and
                                             str(Path(tp.source).resolve()) not in earlier for tp in tps) else []

    def out_path(tp):
        src = Path(tp.source).resolve()
        if str(src) in earlier:
            return earlier[str(src)]
        # a trial new to this output folder, whose folders an earlier run mirrored (a walk ingested alone):
        # the earlier run's root, so that it lands beside its session's trials
        base = next((r for r in implied if r in src.parents and (root is None or r in root.parents)), root)
        if base is not None and not tp.entities.get("sub"):
            pf = participant_folder(src)   # the participant's folder is always mirrored (Subject/Straight/...)
            if base not in pf.parents:
                base = pf.parent
        return output_path(out_dir, tp, base)

    return out_path, earlier


def _note_calibration_trials(results: list[TrialResult], cals: dict) -> None:
    """A calibration trial's summary line: its role and the walks of this run that used it."""
    for r in results:
        sc = cals.get(r.source)
        if sc is not None and _same_file(r.source, sc.static_path):
            users = [x.trial_id for x in results if cals.get(x.source) is sc and "calibration" in x.stages]
            r.summary["calibration"] = (f"calibration trial ({sc.reason}); used by {len(users)} walk(s) of this run"
                                        + (f": {', '.join(users[:6])}" if users else ""))
