"""The per-trial jobs of the commands that read trial files (report, export), in one job wrapper."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import OutputExistsError, RefusedError, capture_warnings
from .results import TRIAL_SUFFIX, TrialResult, trial_outcome


def _trial_root_and_stale(path: Path) -> tuple[dict, dict]:
    """Root attributes and stale groups of a trial file (InputFileError for a file that is not one)."""
    import h5py

    from ..io.hdf5 import check_format
    from ..io.trialfile import find_stale

    root = check_format(path)
    with h5py.File(path, "r") as f:
        stale = find_stale(f)
    return root, stale


def _stale_refusal(path: Path, stale: dict, command: str) -> RefusedError:
    g, why = sorted(stale.items())[0]
    more = f" (and {len(stale) - 1} more)" if len(stale) > 1 else ""
    return RefusedError(f"{path}: /{g}: stale ({why}){more}. Re-run the stage that writes it (`slippipe validate "
                        f"--force` for /model), or pass `slippipe {command} --force` to use it, marked stale.")


def trial_file_job(path, *, command: str, force: bool, existing: Callable[[str], list], replace: str,
                   make: Callable[[Path, dict, dict], object],
                   record: Callable[[TrialResult, object, dict, dict, list], None]) -> TrialResult:
    """One command on one trial file, the way every such command does it (docs/cli.md).

    The file's root and stale groups are read; the trial is ``skipped`` when ``existing(trial_id)`` names
    an output and not `force` (``"<file>: exists. Use --force to replace <replace>."``), ``refused`` when a
    group is stale and not `force`; else ``make(path, root, stale)`` makes the result with Python
    warnings caught, and ``record(res, made, root, stale, caught)`` fills the result in. Any error
    becomes the result's status (:func:`slippipe.runner.results.trial_outcome`).
    """
    res = TrialResult(str(path), Path(path).name.removesuffix(TRIAL_SUFFIX))
    caught: list[str] = []
    with trial_outcome(res, str(path)):
        root, stale = _trial_root_and_stale(Path(path))
        res.trial_id = str(root.get("trial_id") or res.trial_id)
        there = existing(res.trial_id)
        if there and not force:
            raise OutputExistsError(f"{there[0]}: exists. Use --force to replace {replace}.")
        if stale and not force:
            raise _stale_refusal(Path(path), stale, command)
        with capture_warnings(caught):
            made = make(Path(path), root, stale)
        record(res, made, root, stale, caught)
    return res


def report_job(task) -> TrialResult:
    """``slippipe report`` on one trial file: ``task = (path, out_dir, fmt[, force[, svg]])``.

    Without ``force``: a trial whose page exists is skipped (exists), one with a stale group is refused.
    """
    path, out_dir, fmt, *rest = task
    force = bool(rest[0]) if rest else True
    svg = bool(rest[1]) if len(rest) > 1 else False

    def existing(trial_id):
        page = Path(out_dir) / f"{trial_id}.{fmt}"
        return [page] if page.exists() else []

    def make(path, root, stale):
        from ..report.build import build_trial_report

        return build_trial_report(path, out_dir, fmt=fmt, svg=svg, stale=stale)   # the inputs hashed once

    def record(res, rr, root, stale, caught):
        res.trial_id = rr.trial_id or res.trial_id
        res.status, res.output, res.error = rr.status, rr.page, rr.error
        res.problems = list(caught)
        res.summary = {"missing": dict(rr.missing), "stale": dict(rr.stale), "row": rr.to_dict().get("row", {}),
                       "participant_id": str(root.get("participant_id") or getattr(rr, "subject", "") or ""),
                       "calibration_role": str(root.get("calibration_role") or "")}
        res.payload = rr

    return trial_file_job(path, command="report", force=force, existing=existing, replace="it", make=make,
                          record=record)


def export_job(task) -> TrialResult:
    """``slippipe export`` on one trial file: ``task = (path, out_dir, to, units, options[, force])``.

    Without ``force``: a trial whose files exist is skipped (exists), one with a stale group is refused;
    with it, stale groups are exported and marked (a ``stale`` column of the tables). A trial without
    kinematics is refused (the input cannot support OpenSim files or gait tables).
    """
    path, out_dir, to, units, options, *rest = task
    force = bool(rest[0]) if rest else True

    def existing(trial_id):
        from ..export import existing_outputs

        return existing_outputs(trial_id, out_dir, to=to)

    def make(path, root, stale):
        from ..export import export_trial

        if to == "opensim":
            _refuse_without_kinematics(path)
        return export_trial(path, out_dir, to=to, units=units, stale=stale or None, **options)

    return trial_file_job(path, command="export", force=force, existing=existing, replace="the trial's files",
                          make=make, record=_record_export)


def _refuse_without_kinematics(path: Path) -> None:
    """OpenSim files need /kinematics: a trial without it is refused."""
    import h5py

    with h5py.File(path, "r") as f:
        has_kin = "kinematics" in f
    if not has_kin:
        raise RefusedError(f"{path}: /kinematics: missing (ingest found no recognised marker set, or it "
                           "was skipped); no OpenSim files can be made. Re-ingest with --markerset.")


def _record_export(res: TrialResult, er, root: dict, stale: dict, caught: list) -> None:
    """The export's result: its files and checks; refused or skipped as the export says (with its reason)."""
    path = res.source
    res.trial_id = er.trial_id or res.trial_id
    res.problems = list(er.problems) + caught
    res.output = ", ".join(str(p) for p in er.files.values())
    res.summary = {"files": {k: str(v) for k, v in er.files.items()}, "checks": dict(er.checks),
                   "stale": dict(stale)}
    res.payload = er
    if er.status == "refused":
        res.status = "refused"
        res.error = next((p for p in er.problems if str(path) in p), f"{path}: nothing to export")
    elif er.status == "skipped":
        res.status = "skipped"
        res.error = f"{path}: " + next((p for p in er.problems if p.startswith("calibration trial")),
                                       "nothing to export")
    else:
        res.status = "ok"
