"""Session calibrations computed in a parallel executor's workers, and the workers' thread pools.

With a parallel executor, :func:`slippipe.runner.session_calibrations` computes each session in a
worker: the calibrations, their sharing between a session's members and the warnings (in the serial
order) must be those of the serial search; a session whose task failed is computed in the parent.
Workers of a :class:`ProcessExecutor` run numpy's BLAS on one thread.
"""

from __future__ import annotations

import glob
import json
import os
import pickle
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_PUBLIC

from slippipe.errors import capture_warnings
from slippipe.io.paths import unique_trial_ids
from slippipe.runner import ProcessExecutor, session_calibrations
from slippipe.runner import sessions as sessions_mod


def _two_sessions(root: Path) -> list[Path]:
    """biomechzoo's HC002D (Static/ beside Straight/) and btkdata's flat-foot pair in one folder: 2 sessions."""
    need = [SHARED_PUBLIC / "biomechzoo" / n for n in ("HC002D02.c3d", "HC002D06.c3d")] + \
        [SHARED_PUBLIC / "btkdata" / n for n in ("PiG_Calibration-FlatFoot-Full.c3d", "PiG_Motion-FlatFoot-Full.c3d")]
    if not all(p.exists() for p in need):
        pytest.skip(f"public data not found: {SHARED_PUBLIC}")
    dest = [root / "zoo" / "HC002D" / "Static" / need[0].name, root / "zoo" / "HC002D" / "Straight" / need[1].name,
            root / "btk" / "S1" / need[2].name, root / "btk" / "S1" / need[3].name]
    for src, dst in zip(need, dest):
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    return [dest[1], dest[3], dest[0]]


def _flat(sc) -> dict:
    """A SessionCalibration as plain values: its fields and its ``/calibration`` group, pickled (every array's bytes)."""
    out = {k: getattr(sc, k) for k in ("static_path", "reason", "subject_name", "bids", "error", "looked",
                                       "explicit")}
    out["group"] = pickle.dumps(sc.group()) if sc.calibration is not None else None
    return out


def test_sessions_in_worker_processes_equal_the_serial_search(tmp_path):
    walks = _two_sessions(tmp_path)
    tps = unique_trial_ids(walks)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        serial = session_calibrations(tps)
        ex = ProcessExecutor(2)
        try:
            parallel = session_calibrations(tps, executor=ex)
        finally:
            ex.close()
    assert sorted(serial) == sorted(parallel) and len(serial) == 3
    assert all(serial[k].calibration is not None for k in serial)       # both sessions found their static trial
    for k in serial:
        assert _flat(parallel[k]) == _flat(serial[k]), k
    # a session's members share one calibration object, as in the serial search (the batch tells them by `is`)
    z_walk, z_static = str(walks[0]), str(walks[2])
    assert parallel[z_walk] is parallel[z_static] and parallel[z_walk] is not parallel[str(walks[1])]


class _InlineParallel:
    """A parallel executor in this process (not an InProcessExecutor): runs each task, or fails the chosen ones."""

    def __init__(self, fail=()):
        self.fail = set(fail)

    def map_unordered(self, fn, tasks):
        for i in reversed(range(len(tasks))):          # out of order, as workers finish
            yield i, RuntimeError("worker died") if i in self.fail else fn(tasks[i])


def _warning_session(key, base, folders, members, *, markerset, static_override=None):
    warnings.warn(f"session {key[1]} first", UserWarning)
    warnings.warn(f"session {key[1]} second", UserWarning)
    return sessions_mod.SessionCalibration("", "", None, "", False, error=f"none found {key[1]}")


@pytest.mark.parametrize("fail", [(), (0,), (1,)])
def test_worker_warnings_come_back_in_the_serial_order_and_a_failed_task_is_computed_here(tmp_path, monkeypatch,
                                                                                         fail):
    walks = _two_sessions(tmp_path)
    tps = unique_trial_ids(walks)
    monkeypatch.setattr(sessions_mod, "_compute_session", _warning_session)
    serial_lines: list[str] = []
    with capture_warnings(serial_lines):
        serial = session_calibrations(tps)
    lines: list[str] = []
    with capture_warnings(lines):
        parallel = session_calibrations(tps, executor=_InlineParallel(fail))
    assert len(serial_lines) == 4 and lines == serial_lines
    assert {k: v.error for k, v in parallel.items()} == {k: v.error for k, v in serial.items()}


def _blas_threads(_=None) -> dict:
    """Threads of each OpenBLAS that numpy and scipy bundle, as the library reports them."""
    import ctypes

    import numpy  # noqa: F401 - loads numpy's OpenBLAS
    import scipy.linalg  # noqa: F401 - and scipy's

    site = Path(np.__file__).resolve().parents[1]
    out = {}
    for lib in glob.glob(str(site / "numpy.libs" / "*openblas*.so*")) + glob.glob(str(site / "scipy.libs" /
                                                                                        "*openblas*.so*")):
        h = ctypes.CDLL(lib)
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads", "openblas_get_num_threads"):
            f = getattr(h, name, None)
            if f is not None:
                out[Path(lib).name] = int(f())
                break
    return out


def test_process_workers_run_blas_on_one_thread():
    if not _blas_threads():
        pytest.skip("no bundled OpenBLAS found (numpy.libs / scipy.libs)")
    if "forkserver" not in __import__("multiprocessing").get_all_start_methods():
        pytest.skip("the one-thread environment is given through the forkserver")
    before = dict(os.environ)
    ex = ProcessExecutor(2)
    try:
        seen = [r for _, r in ex.map_unordered(_blas_threads, [0, 1, 2, 3])]
    finally:
        ex.close()
    assert all(isinstance(r, dict) and r for r in seen)
    # one thread unless the user's environment says how many: executors._one_thread_environ sets only unset
    # variables (make test-variations runs with OPENBLAS_NUM_THREADS=4), and OpenBLAS reads its own variable
    # first: then the workers run as a process started with this environment does. That is measured in a fresh
    # process, not read from this one: OpenBLAS read the variable when this process loaded it, and another test
    # of the same pytest worker may have set it since (the count here was 2 where the workers' was 1)
    if "OPENBLAS_NUM_THREADS" in before:
        code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
                "from test_sessions_parallel import _blas_threads; print(json.dumps(_blas_threads()))")
        run = subprocess.run([sys.executable, "-c", code], env=before, capture_output=True, text=True, check=True)
        expected = json.loads(run.stdout.strip().splitlines()[-1])
    else:
        expected = {k: 1 for k in seen[0]}
    assert all(r == expected for r in seen), (seen, expected)
    assert dict(os.environ) == before           # the variables were set for the forkserver's start only
