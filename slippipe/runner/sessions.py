"""A session's calibration trials: the static (and hip range-of-motion) trial of each walk's session, and whom it fits."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import SlippipeError
from ..trial import Group
from .participants import _is_session_dir


@dataclass(frozen=True)
class SessionCalibration:
    """The static calibration of one session, and whom it applies to.

    Attributes
    ----------
    static_path : str
        The static trial ("" when the session has none).
    reason : str
        Why that trial was taken as the session's static trial (name, folder, BIDS task, data,
        ``--static``).
    calibration : object or None
        :class:`slippipe.gait.static.Calibration`, or None when it could not be computed.
    subject_name : str
        The C3D subject name of the static trial ("" when it has none).
    bids : bool
        The session comes from BIDS entities (sub, ses), not only a folder.
    error : str
        Why no calibration could be computed ("" when it was).
    looked : tuple of str
        The folders searched for the session's static trial.
    explicit : bool
        Given with ``--static FILE``: applied to every walk, whatever its C3D subject name.
    """

    static_path: str
    reason: str
    calibration: object = None
    subject_name: str = ""
    bids: bool = False
    error: str = ""
    looked: tuple = ()
    explicit: bool = False

    def group(self) -> Group:
        """The ``/calibration`` group."""
        g = self.calibration.to_group()
        g.attrs.update({"static_trial": self.static_path if getattr(self.calibration, "has_static", True) else "",
                        "static_reason": self.reason, "applied": self.applied()})
        return g

    def applied(self) -> str:
        """What the calibration gives the walk, in words (mass unknown said so)."""
        cal = self.calibration
        parts = []
        if getattr(cal, "has_static", True):
            parts.append("foot pitch offsets (kinematics)")
            mass = float(getattr(cal, "mass_kg", float("nan")))
            parts.append(f"mass {mass:.1f} kg" if math.isfinite(mass) else
                         f"mass unknown ({getattr(cal, 'mass_source', '') or 'not measured'})")
            height = float(getattr(cal, "height_m", float("nan")))
            parts.append(f"height {height:.3f} m" if math.isfinite(height) else "height unknown")
        else:
            parts.append("no static trial in the session (no foot offsets, mass or height)")
        hip = getattr(cal, "hip", None)
        if hip is not None:
            parts.append("hip centres (kinematics)" if hip.success else f"no hip centres ({hip.message})")
        return "; ".join(parts)

    def _where(self) -> str:
        return ", ".join(self.looked) if self.looked else "the trial's folder"

    def applies_to(self, trial, path: Path) -> tuple[bool, str]:
        """Whether this calibration is the trial's subject's, and the trial's one line about it."""
        if _same_file(path, self.static_path):
            return False, ""
        if not self.static_path:
            return False, (f"static calibration: none found (looked in {self._where()}: by name, folder, BIDS task "
                           "and data); pass --static FILE to give one")
        if self.calibration is None:
            return False, f"calibration: not applied: {self.static_path}: {self.error}"
        name = str(trial.subject.name or "")
        if not (self.bids or self.explicit) and self.subject_name and name and name != self.subject_name:
            return False, (f"calibration: not applied: the session's static trial {self.static_path} is of "
                           f"subject {self.subject_name!r}, this trial of {name!r}; pass --static FILE to choose")
        return True, f"calibration: {self.static_path} applied ({self.reason}): {self.applied()}"


def _calibration_role(path: Path, calibration) -> str:
    """What calibration a trial is for its session ("" for a walk): its file's root ``calibration_role``.

    Gait stages after ingest (validate, and those that read it) skip such trials.
    """
    from ..gait.static import hip_rom_name_reason

    why = hip_rom_name_reason(Path(path).name)
    if why:
        return f"hip range of motion ({why})"
    if calibration is not None and _same_file(path, calibration.static_path) and getattr(
            calibration.calibration, "has_static", True):
        return f"static ({calibration.reason})"
    return ""


def _same_file(a, b) -> bool:
    if not a or not b:
        return False
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return str(a) == str(b)


_STATIC_TOKENS = ("static", "cal", "calib", "calibration", "standing", "stand")
#: Folders whose every C3D file is a calibration (static) trial of the session.
_STATIC_DIRS = ("static", "statics", "calibration", "calibrations", "cal", "calib", "standing", "stand")


def _is_static_dir(name: str) -> bool:
    low = name.lower()
    return low in _STATIC_DIRS or low.startswith(("static", "calib"))


def _named_static(tp) -> str:
    """Why a trial's name marks it as a static trial ("" when it does not)."""
    task = str(tp.entities.get("task", "")).lower()
    if task:
        return f"BIDS task {task!r}" if task.startswith(("static", "cal", "stand")) else ""
    import re

    stem = tp.source.name.lower()
    tokens = [t for t in re.split(r"[^a-z0-9]+", stem) if t]
    for t in tokens:
        if t in _STATIC_TOKENS or t.startswith(("static", "calib")):
            return f"name {tp.source.name!r}"
    return ""


def session_scope(tp) -> tuple[tuple, Path, list[Path]]:
    """The session of a trial: its key, its folder, and the folders searched for its calibration trials.

    * BIDS names: the session is (sub, ses); its folder is the ``ses-<label>`` (else ``sub-<label>``)
      folder above the trial, searched with its subfolders (``motion/``...).
    * A trial in a folder that names a condition or session (``Subject/Straight/``): the session is the
      folder above; the trial's folder and its sibling folders (``Static/``, ``Calibration/``,
      ``Turn/``...) are searched.
    * Otherwise (a Vicon Nexus session folder, every trial side by side): the trial's folder and its
      calibration subfolders (``Static/``...).
    """
    src = Path(tp.source).resolve()
    if tp.entities.get("sub"):
        sub, ses = tp.entities.get("sub"), tp.entities.get("ses", "")
        want = f"ses-{ses}" if ses else f"sub-{sub}"
        folder = next((p for p in src.parents if p.name == want), src.parent)
        return ("bids", sub, ses), folder, [folder] + sorted(p for p in folder.rglob("*") if p.is_dir())
    folder = src.parent
    if _is_session_dir(folder.name):
        root = folder.parent
        sibs = sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
        return ("dir", str(root)), root, [folder] + [p for p in sibs if p != folder]
    subs = sorted(p for p in folder.iterdir() if p.is_dir() and _is_static_dir(p.name)) if folder.is_dir() else []
    return ("dir", str(folder)), folder, [folder] + subs


def _session_files(folders: list[Path]) -> list[Path]:
    from ..io.paths import C3D_SUFFIXES

    out = []
    for d in folders:
        try:
            out += sorted(q for q in d.iterdir() if q.is_file() and q.name.lower().endswith(C3D_SUFFIXES))
        except OSError:
            continue
    return out


def _display(p: Path, base: Path) -> str:
    try:
        rel = Path(p).resolve().relative_to(base.resolve().parent)
        return rel.as_posix() + ("/" if Path(p).is_dir() else "")
    except ValueError:
        return str(p)


def _session_trials(folders: list[Path], members) -> list:
    """The session's trials: every C3D file of its folders (the batch's own TrialPaths where they are members), and
    the batch members outside those folders (a file given directly)."""
    from ..io.paths import parse_trial_path

    files = _session_files(folders)
    resolved = [str(f.resolve()) for f in files]
    by_path = {str(Path(tp.source).resolve()): tp for tp in members}
    tps = [by_path.get(r) or parse_trial_path(f) for f, r in zip(files, resolved)]
    scanned = set(resolved)
    for tp in members:  # a batch member outside the scanned folders (a file given directly)
        if str(Path(tp.source).resolve()) not in scanned:
            tps.append(tp)
    return tps


def _hip_calibration(roms, markerset):
    """The session's hip centres from its first hip range-of-motion trial: ``(HipCalibration or None, subject)``."""
    from ..gait.sagittal import KinematicsParams
    from ..gait.static import HipCalibration, compute_hip_calibration
    from ..io.c3d import read_trial

    if not roms:
        return None, ""
    rom_tp, rom_why = roms[0]
    rom_subject = ""
    try:
        rom_trial = read_trial(rom_tp.source, trial_id=rom_tp.trial_id)
        rom_subject = str(rom_trial.subject.name or "")
        hip = compute_hip_calibration(rom_trial, params=KinematicsParams(markerset=markerset),
                                      source=str(rom_tp.source), reason=rom_why)
    except Exception as exc:  # noqa: BLE001 - a bad calibration trial is a note, not a failure of the walks
        hip = HipCalibration.refused(str(rom_tp.source), rom_why, str(exc) if isinstance(exc, SlippipeError)
                                     else f"{type(exc).__name__}: {exc}")
    return hip, rom_subject


def _find_static(tps, rom_paths: set, own: Path, bids: bool):
    """The session's static trial, by name or folder (the walk's own folder first), else by data:
    ``(TrialPath or None, reason, Trial read or None)``."""
    from ..gait.static import is_static_trial
    from ..io.c3d import read_trial

    named = []
    for tp in tps:
        if str(tp.source) in rom_paths:
            continue
        why = _named_static(tp)
        parent = Path(tp.source).resolve().parent
        if not why and not bids and _is_static_dir(parent.name):
            why = f"in the session's {parent.name + '/'!r} folder"
        if why:
            rank = 0 if parent == own else 1
            named.append((rank, str(tp.source), tp, why))
    if named:
        named.sort(key=lambda x: (x[0], x[1]))
        return named[0][2], named[0][3], None
    # by data: a static recording is short; only the three smallest files of the session are read, their
    # markers only (the one found is read whole for its calibration)
    cands = [tp for tp in tps if str(tp.source) not in rom_paths]
    if len(cands) > 1:
        by_size = sorted(cands, key=lambda tp: tp.source.stat().st_size if tp.source.exists() else 0)
        for tp in by_size[:3]:
            try:
                t = read_trial(tp.source, trial_id=tp.trial_id, plates=False)
            except Exception:  # noqa: BLE001 - the trial's own ingest reports it
                continue
            if t.points.n_samples and float(t.points.time[-1] - t.points.time[0]) < 60.0:
                ok, why = is_static_trial(t)
                if ok:
                    try:
                        return tp, why, read_trial(tp.source, trial_id=tp.trial_id)
                    except Exception:  # noqa: BLE001 - as above
                        continue
    return None, "", None


def _compute_session(key, base: Path, folders: list[Path], members, *, markerset, static_override=None):
    """The SessionCalibration of one session (see :func:`session_calibrations`)."""
    from ..gait.sagittal import KinematicsParams
    from ..gait.static import Calibration, compute_static_calibration, hip_rom_name_reason
    from ..io.c3d import read_trial
    from ..io.paths import parse_trial_path

    bids = key[0] == "bids"
    looked = tuple(_display(d, base) for d in folders)
    tps = _session_trials(folders, members)
    roms = [(tp, why) for tp in tps if (why := hip_rom_name_reason(tp.source.name))]
    hip, rom_subject = _hip_calibration(roms, markerset)
    rom_paths = {str(tp.source) for tp, _ in roms}
    own = Path(members[0].source).resolve().parent if members else base
    if static_override is not None:
        static, reason, trial = parse_trial_path(static_override), "given with --static", None
    else:
        static, reason, trial = _find_static(tps, rom_paths, own, bids)
    if static is None and hip is None:
        return SessionCalibration("", "", None, "", bids, error="none found", looked=looked)
    if static is None:  # only a hip calibration trial: its centres for the session's walks
        return SessionCalibration(hip.source, hip.reason, Calibration.from_hip(hip), rom_subject, bids, looked=looked)
    try:
        if trial is None:
            trial = read_trial(static.source, trial_id=static.trial_id)
        cal = compute_static_calibration(trial, params=KinematicsParams(markerset=markerset)).with_hip(hip)
        return SessionCalibration(str(static.source), reason, cal, str(trial.subject.name or ""), bids,
                                  looked=looked, explicit=static_override is not None)
    except Exception as exc:  # noqa: BLE001 - a bad static trial is a note, not a failure of the walks
        return SessionCalibration(str(static.source), reason, None, "", bids,
                                  error=f"{type(exc).__name__}: {exc}" if not isinstance(exc, SlippipeError)
                                  else str(exc), looked=looked, explicit=static_override is not None)


def session_calibrations(tps, *, markerset=None, on_problem: Callable[[str], None] | None = None,
                         static: str | os.PathLike | None = None, executor=None) -> dict:
    """The static calibration of each trial's session.

    The session and the folders searched are :func:`session_scope`'s: the trial's folder, its sibling
    folders when it sits in a condition folder (``Subject/Static/`` beside ``Subject/Straight/``), the
    BIDS session folder; the files there are searched whether they are in the batch or not, so a walk
    ingested alone finds its session's static trial. The static trial is the first whose name says so
    (``static``, ``cal``, ``calibration``..., or a BIDS task ``static``/``cal``/``stand``) or that lies in a
    calibration folder (``Static/``, ``Calibration/``...), the trial's own folder first; with none, a short
    trial (under 60 s, among the session's three smallest files) whose data show no travel and no stepping
    (:func:`slippipe.gait.static.is_static_trial`). Outside BIDS, a folder may hold several subjects: the
    calibration is applied only to trials of the same C3D subject name. ``static`` (``--static FILE``)
    is every trial's static trial, whatever its subject name.

    With a parallel `executor` (:class:`~slippipe.runner.executors.ProcessExecutor`, Dask), the sessions are
    computed in its workers, one task each, and their warnings raised again here in the order of the
    sessions: the same calibrations and warnings as without it.

    Returns
    -------
    dict
        Trial source path (str) -> :class:`SessionCalibration` (``static_path`` "" when the session has
        none; ``looked`` lists where it was searched).
    """
    sessions: dict = {}
    for tp in tps:
        key, base, folders = session_scope(tp)
        entry = sessions.setdefault(key, [base, folders, []])
        entry[2].append(tp)
    jobs = [(key, base, folders, members, markerset, static) for key, (base, folders, members) in sessions.items()]
    out = {}
    for (key, base, folders, members, _, _), sc in zip(jobs, _computed_sessions(jobs, executor)):
        for tp in members:
            out[str(tp.source)] = sc
    if static is not None:  # the static trial itself, given or in the batch, is its session's calibration trial
        for sc in list(out.values()):
            out.setdefault(sc.static_path, sc)
    return out


def _session_job(job) -> tuple:
    """A worker's :func:`_compute_session` of one session: ``(SessionCalibration, its warnings)``."""
    import warnings

    key, base, folders, members, markerset, static = job
    with warnings.catch_warnings(record=True) as log:
        warnings.simplefilter("always")
        sc = _compute_session(key, base, folders, members, markerset=markerset, static_override=static)
    return sc, [(w.message, w.category, w.filename, w.lineno) for w in log]


def _computed_sessions(jobs: list, executor) -> list:
    """The SessionCalibration of each job, in order: in this process, or in the workers of a parallel `executor`.

    A session whose task failed (its worker died, an error outside the calibration's own handling) is
    computed here instead, so that it ends as it would without the executor.
    """
    import warnings

    from .executors import InProcessExecutor

    def here(job):
        key, base, folders, members, markerset, static = job
        return _compute_session(key, base, folders, members, markerset=markerset, static_override=static)

    if executor is None or isinstance(executor, InProcessExecutor) or len(jobs) < 2:
        return [here(job) for job in jobs]
    done = dict(executor.map_unordered(_session_job, jobs))
    out = []
    for i, job in enumerate(jobs):
        r = done.get(i)
        if isinstance(r, BaseException) or r is None:
            out.append(here(job))
            continue
        sc, caught = r
        for message, category, filename, lineno in caught:   # raised again here, in the serial order
            warnings.warn_explicit(message, category, filename, lineno)
        out.append(sc)
    return out
