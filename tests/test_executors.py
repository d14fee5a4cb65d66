"""The batch runner's executors give the same files and summary (issue 9).

A Dask LocalCluster of two workers and local processes against the in-process run of the same
batch: every dataset and every attribute of every trial file equal (the same code on the same
inputs in another process must give the same bits; provenance times excluded), the same summary
rows; a task that raises inside a worker gives a failed trial, not a hung batch.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from slippipe.io.hdf5 import PROVENANCE_ATTRS, _read_attrs
from slippipe.io.paths import find_c3d_files
from slippipe.runner import (
    DaskExecutor,
    IngestOptions,
    InProcessExecutor,
    ProcessExecutor,
    TrialResult,
    ingest_batch,
    run_batch,
)

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw"
OPTIONS = IngestOptions()  # the defaults: the reference is the session's ingest of raw/ (conftest)
# the Dask cluster ingests a slip with its shoe log and its session's calibration trial, and a real walk with
# plates: its two workers' start-up (imports) costs more than the trials, so the whole set is the slow test's
SUBSET = ("sub-sim02", "sub-btk01")
VOLATILE = set(PROVENANCE_ATTRS) - {"stage", "stage_version", "stage_params"}


def _contents(path: Path) -> dict:
    out = {}
    with h5py.File(path) as f:
        def visit(name, obj):
            attrs = {k: v for k, v in _read_attrs(obj).items() if k not in VOLATILE}
            if isinstance(obj, h5py.Dataset):
                data = obj.asstr()[()] if h5py.check_string_dtype(obj.dtype) is not None else obj[()]
                out[name] = (np.asarray(data), attrs)
            else:
                out[name] = (None, attrs)
        f.visititems(visit)
        out["/"] = (None, {k: v for k, v in _read_attrs(f).items() if k not in VOLATILE})
    return out


def _same_files(a: Path, b: Path) -> None:
    ca, cb = _contents(a), _contents(b)
    assert sorted(ca) == sorted(cb)
    for k in ca:
        (da, aa), (db, ab) = ca[k], cb[k]
        if da is not None:
            assert da.shape == db.shape, k
            if da.dtype.kind in "fc":
                np.testing.assert_array_equal(da, db, err_msg=k)
            else:
                assert da.tolist() == db.tolist(), k
        assert repr(aa) == repr(ab), k


def _summary(results):
    return [(r.trial_id, r.status, r.n_frames, r.n_steps, r.sync, r.stages, sorted(r.problems)) for r in results]


@pytest.fixture(scope="module")
def reference(samples_ingested):
    """raw/ ingested in-process with the defaults (``--jobs 1``): the session's shared ingest."""
    out, results = samples_ingested
    return find_c3d_files([RAW]), out, results


def _check_same(reference, out, results):
    """``results`` (and their files) equal the reference's trials of the same sources."""
    ref_results = reference[2]
    by_source = {r.source: r for r in ref_results}
    ref_results = [by_source[r.source] for r in results]
    assert _summary(results) == _summary(ref_results)
    for r_ref, r in zip(ref_results, results):
        _same_files(Path(r_ref.output), Path(r.output))


@pytest.mark.slow
def test_processes_give_the_same_files_and_summary(reference, tmp_path):
    files, _, _ = reference
    results = ingest_batch(files, tmp_path, options=OPTIONS, jobs=2)
    _check_same(reference, tmp_path, results)


def test_dask_local_cluster_gives_the_same_files_and_summary(reference, tmp_path):
    pytest.importorskip("dask.distributed")  # an optional extra of slippipe, installed for the tests
    files = [f for f in reference[0] if f.relative_to(RAW).parts[0] in SUBSET]
    assert len(files) == 3
    ex = DaskExecutor("local", n_workers=2)
    try:
        results = ingest_batch(files, tmp_path, options=OPTIONS, executor=ex)
        _check_same(reference, tmp_path, results)
        # a task that raises inside a worker gives a failed trial, and the batch goes on
        failed = run_batch(_explode_on_two, [1, 2, 3], describe=lambda t: (f"task{t}", f"t{t}"), executor=ex)
        assert [r.status for r in failed] == ["ok", "failed", "ok"]
        assert "worker failed (RuntimeError: boom)" in failed[1].error and failed[1].internal
    finally:
        ex.close()


def _explode_on_two(task):
    if task == 2:
        raise RuntimeError("boom")
    return TrialResult(f"task{task}", f"t{task}", "ok")


@pytest.mark.parametrize("make", [InProcessExecutor, lambda: ProcessExecutor(2)], ids=["in-process", "processes"])
def test_a_raising_task_is_a_failed_trial_with_every_executor(make):
    res = run_batch(_explode_on_two, [1, 2, 3], describe=lambda t: (f"task{t}", f"t{t}"), executor=make())
    assert [r.status for r in res] == ["ok", "failed", "ok"]
    assert "worker failed (RuntimeError: boom)" in res[1].error


def _pid_of(task):
    import os

    return TrialResult(str(task), Path(task).name, "ok", error=str(os.getpid()))


def test_parallel_batches_start_largest_first_and_reuse_the_workers(tmp_path):
    """Tasks go to a parallel executor largest input first; results keep the order of the tasks; one pool
    serves every batch until it is closed."""
    files = []
    for i, size in enumerate([10, 5000, 300, 90000, 1]):
        p = tmp_path / f"f{i}.c3d"
        p.write_bytes(b"x" * size)
        files.append(p)
    seen = []

    class Spy(ProcessExecutor):
        def map_unordered(self, fn, tasks):
            seen.extend(tasks)
            yield from super().map_unordered(fn, tasks)

    ex = Spy(2)
    try:
        res = run_batch(_pid_of, files, describe=lambda t: (t, Path(t).name), executor=ex)
        assert [r.source for r in res] == [str(p) for p in files]
        assert seen == [files[3], files[1], files[2], files[0], files[4]]
        pool = ex._pool
        res2 = run_batch(_pid_of, files, describe=lambda t: (t, Path(t).name), executor=ex)
        assert ex._pool is pool and [r.status for r in res2] == ["ok"] * 5
    finally:
        ex.close()
    assert ex._pool is None
