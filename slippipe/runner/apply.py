"""Running stages on trials: a stage's provenance, the stages in order on one context, and apply_stages on a file."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path

from .._version import __version__
from ..errors import OutputExistsError, StageInputError
from ..stages import StageSkipped, get_stage
from ..stages.base import StageContext, StageParams
from ..trial import Group
from .executors import call_batch
from .results import TRIAL_SUFFIX, TrialResult, trial_outcome


def stage_params(name: str, params: Mapping[str, StageParams] | None) -> StageParams:
    """The parameters of stage `name` from a mapping, or the stage's defaults."""
    stage = get_stage(name)
    p = (params or {}).get(name)
    return stage.Params() if p is None else p


def _provenance(stage, params: StageParams, ctx: StageContext, problems: list[str]) -> dict:
    from ..io.hdf5 import utc_now

    return {"stage": stage.name, "stage_version": int(stage.version), "slippipe_version": __version__,
            "created": utc_now(), "stage_params": params.to_attrs(),
            "inputs": [{"group": g, "digest": None} for g in ctx.read], "problems": list(problems)}


def run_stages(names: Sequence[str], ctx: StageContext, params: Mapping[str, StageParams] | None,
               groups: dict, res: TrialResult) -> None:
    """Run stages in order on one context, adding their groups (with provenance) to `groups`.

    A stage that raises :class:`StageSkipped`, or whose required inputs are
    missing, is recorded in ``res.skipped_stages`` with the reason; the others go on.
    """
    for name in names:
        stage = get_stage(name)
        missing = [g for g in stage.reads if not ctx.has(g)]
        if missing:
            why = next((f"{s} was skipped" for s in res.skipped_stages if
                        any(g in get_stage(s).owns for g in missing)), f"no /{missing[0]}")
            res.skipped_stages[name] = f"needs /{missing[0]} ({why})" if "skipped" in why else why
            continue
        p = stage_params(name, params)
        ctx.read = []
        n_problems = len(ctx.problems)
        try:
            out = stage(ctx, p)
        except StageSkipped as exc:
            res.skipped_stages[name] = str(exc)
            ctx.problems.append(f"{name} not computed: {exc}")
            continue
        if not out:
            continue
        prov = _provenance(stage, p, ctx, ctx.problems[n_problems:])
        for key, node in out.items():
            if hasattr(node, "attrs"):
                node.attrs.update(prov)
            groups[key] = node
        res.stages.append(name)


def _record_digests(f, groups: Mapping | None = None) -> None:
    """Fill the digests of every stage group's ``inputs`` from the file about to be committed.

    `groups`, when given, are the groups just written into `f` (``{name: Group}``): their ``inputs`` are taken
    from memory instead of being read back (the same values: the writer stores them losslessly); the other
    groups of the file are read.
    """
    from ..io.hdf5 import DIGEST_VERSION, _read_attrs, _set_attrs, group_digest

    written = {k.strip("/"): v for k, v in (groups or {}).items() if "/" not in k.strip("/")}
    if len(written) != len(groups or {}):   # a subgroup path was written: its top group changed in the file
        written = {}
    cache: dict[str, str] = {}
    for key in f.keys():
        node = written.get(key)
        inputs = node.attrs.get("inputs") if node is not None and hasattr(node, "attrs") \
            else _read_attrs(f[key]).get("inputs")
        if not isinstance(inputs, list) or not any(i.get("digest") is None for i in inputs if isinstance(i, dict)):
            continue
        new = []
        for item in inputs:
            name = item.get("group")
            if item.get("digest") is None and name in f:
                if name not in cache:
                    cache[name] = group_digest(f[name])
                item = {"group": name, "digest": cache[name], "digest_version": DIGEST_VERSION}
            new.append(item)
        _set_attrs(f[key], {"inputs": new})


def _has_group(path: Path, name: str) -> bool:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return name in f
    except OSError:
        return False


def _file_context(path: Path, f, root: dict, *, allow_stale: bool, extras: dict | None = None) -> StageContext:
    from ..io.hdf5 import _read_node
    from ..io.trialfile import find_stale, trial_from_groups

    cache: dict = {}

    def get(name):
        key = name.strip("/")
        if key not in f:
            return None
        if key not in cache:
            cache[key] = _read_node(f[key])
        return cache[key]

    def trial():
        return trial_from_groups(get("raw"), root)

    return StageContext(get, root, trial, path=path, stale=find_stale(f), allow_stale=allow_stale, extras=extras)


def apply_stages(path: str | os.PathLike, names: Sequence[str], *, params: Mapping[str, StageParams] | None = None,
                 force: bool = False, allow_stale: bool = False, compress: bool = True,
                 summarize: Callable[[dict], dict] | None = None) -> TrialResult:
    """Run stages on an existing trial file and add their groups to it, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        A trial file written by ``slippipe ingest``.
    names : sequence of str
        Stages to run, in order (``["validate", "hzd"]``).
    params : mapping of str to StageParams, optional
        Parameters per stage.
    force : bool, default False
        Replace the stages' groups when they exist, and use stale inputs.
    allow_stale : bool, default False
        Use stale input groups (implied by `force`).
    compress : bool, default True
        Compress large numeric datasets losslessly (:data:`slippipe.io.hdf5.CODEC`: Blosc zstd through
        ``hdf5plugin``, or LZF when it cannot be imported).
    summarize : callable, optional
        ``summarize(groups) -> dict`` of key figures for the batch summary.

    Returns
    -------
    TrialResult
        Never raises for bad input.
    """
    from ..io.hdf5 import check_format, write_groups

    path = Path(path)
    res = TrialResult(str(path), path.name.removesuffix(TRIAL_SUFFIX))
    with trial_outcome(res, str(path)):
        root = check_format(path)
        res.trial_id = str(root.get("trial_id", res.trial_id))
        groups, ctx = _run_on_file(path, root, names, params, res, force=force, allow_stale=allow_stale)
        if not groups:
            _nothing_computed(path, root, res)
            return res
        write_groups(path, groups, force=True, compress=compress, finalize=partial(_record_digests, groups=groups))
        res.status, res.output, res.problems = "ok", str(path), list(ctx.problems)
        if summarize is not None:
            res.summary = summarize(groups)
    return res


def _run_on_file(path: Path, root: dict, names: Sequence[str], params, res: TrialResult, *, force: bool,
                 allow_stale: bool) -> tuple[dict, StageContext]:
    """Run the stages on the file's groups (and the groups computed earlier in this run): ``(groups, context)``.

    Existing groups of the stages are refused (:class:`OutputExistsError`) without `force`.
    """
    import h5py

    owned = [o for n in names for o in get_stage(n).owns]
    groups: dict = {}
    with h5py.File(path, "r") as f:
        existing = [g for g in owned if g in f]
        if existing and not force:
            raise OutputExistsError(f"{path}: /{existing[0]} exists. Use --force to replace it.")
        ctx = _file_context(path, f, root, allow_stale=allow_stale or force)
        from_file = ctx._get

        def get(name, from_file=from_file):
            # groups computed earlier in this run (validate's /model for hzd) before the file's
            key = name.strip("/")
            top, _, rest = key.partition("/")
            if top in groups:
                node = groups[top]
                return node if not rest else (node[rest] if isinstance(node, Group) and rest in node else None)
            return from_file(name)

        ctx._get = get
        for top in {o.split("/")[0] for o in owned}:
            ctx.stale.pop(top, None)   # a stage's own old groups are being replaced
        ctx.problems = []
        run_stages(names, ctx, params, groups, res)
    return groups, ctx


def _nothing_computed(path: Path, root: dict, res: TrialResult) -> None:
    """No stage wrote a group: a calibration trial is skipped; otherwise the input is refused, saying why."""
    reasons = "; ".join(f"{k}: {v}" for k, v in res.skipped_stages.items())
    if root.get("calibration_role"):  # a session's calibration trial: nothing to do is not a failure
        res.status, res.error = "skipped", f"{path}: calibration trial ({root['calibration_role']})"
        return
    if "kinematics" not in root.get("__groups__", ()) and not _has_group(path, "kinematics"):
        raise StageInputError(f"{path}: /kinematics: missing (ingest found no recognised marker set); nothing "
                              "computed. Re-ingest with --markerset FILE naming this trial's markers.")
    raise StageInputError(f"{path}: nothing computed ({reasons or 'no stage ran'}).")


def _apply_job(task):
    path, names, params, force, allow_stale, summarize = task
    return apply_stages(path, names, params=params, force=force, allow_stale=allow_stale, summarize=summarize)


def apply_batch(paths: list[Path], names: Sequence[str], *, params: Mapping[str, StageParams] | None = None,
                force: bool = False, allow_stale: bool = False, summarize: Callable | None = None,
                jobs: int = 1, scheduler: str | None = None, executor=None,
                on_result: Callable[[TrialResult], None] | None = None, fail_fast: bool = False) -> list[TrialResult]:
    """Run stages on many trial files (``slippipe validate``); see :func:`apply_stages`."""
    tasks = [(Path(p), tuple(names), dict(params or {}), force, allow_stale, summarize) for p in paths]
    return call_batch(_apply_job, tasks, describe=lambda t: (t[0], Path(t[0]).name), jobs=jobs, scheduler=scheduler,
                      executor=executor, on_result=on_result, fail_fast=fail_fast)
