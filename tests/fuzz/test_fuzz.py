"""Fuzzing the reader and ingest with seeded mutations of real files (oracle: tests/fuzz/oracle.py).

Profiles:

* quick (default, part of ``make test``, under a minute): 24 mutated C3D files of the small seeds and 8
  mutated force logs;
* long (``SLIPPIPE_FUZZ=long``, for ``make fuzz``): ``SLIPPIPE_FUZZ_CASES`` cases (default 2,000: three
  quarters C3D, one quarter force logs) plus 200 damaged trial files through ``slippipe info``;
  ``SLIPPIPE_FUZZ_START`` offsets the case seeds (to split a run over processes) and
  ``SLIPPIPE_FUZZ_LOG=<file>`` appends one line per case.

Each case is reproducible from its seed (printed on failure with what was mutated). A hypothesis test
drives the same mutators with shrinking on the fastest seed file.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import RAW, SHARED_PUBLIC
from fuzz.mutators import mutate_c3d, mutate_forcelog, mutate_trialfile
from fuzz.oracle import check_outputs, run_cli

LONG = os.environ.get("SLIPPIPE_FUZZ", "") == "long"
N_LONG = int(os.environ.get("SLIPPIPE_FUZZ_CASES", "2000"))
#: first case index (to split a long run over processes) and a progress file (one line per case)
START = int(os.environ.get("SLIPPIPE_FUZZ_START", "0"))
PROGRESS = os.environ.get("SLIPPIPE_FUZZ_LOG", "")
TIMEOUT_S, MAX_MB = 30.0, 500.0
#: seed files: Intel/DEC/MIPS, integer/float, with plates, with Plug-in Gait feet, header events, zip
C3D_SEEDS = ["c3dorg/Eb015pi.c3d", "c3dorg/Eb015pr.c3d", "c3dorg/Eb015si.c3d", "c3dorg/gait-raw.c3d",
             "btkdata/shd01.c3d", "ezc3d/Optotrak.c3d", "btkdata/PiG_Motion-FlatFoot-Full.c3d",
             "biomechzoo/HC002D06.c3d"]
QUICK_SEEDS = 6  # the quick profile uses the first six (small files)
#: sample trials with a force log (raw/): C3D + CSV + JSON sidecar
LOG_SAMPLE = RAW / "sub-btk01" / "ses-01" / "motion"
INGEST_ARGS = ["--no-progress", "--n-boot", "0"]


def _seed_bytes(rel: str) -> bytes:
    p = SHARED_PUBLIC / rel
    if not p.exists():
        pytest.skip(f"{p} not available")
    return p.read_bytes()


def _c3d_case(i: int, tmp: Path) -> list[str]:
    rng = np.random.default_rng(i)
    seeds = C3D_SEEDS if LONG else C3D_SEEDS[:QUICK_SEEDS]
    rel = seeds[i % len(seeds)]
    buf, what = mutate_c3d(_seed_bytes(rel), rng)
    case = tmp / f"c{i}"
    case.mkdir()
    path = case / "trial.c3d"
    path.write_bytes(buf)
    out = run_cli(["ingest", str(path), "-o", str(case / "out"), *INGEST_ARGS], timeout_s=TIMEOUT_S)
    bad = out.problems(timeout_s=TIMEOUT_S, max_mb=MAX_MB) + (check_outputs(case / "out") if out.code == 0 else [])
    shutil.rmtree(case, ignore_errors=True)
    return [f"c3d case {i} ({rel}; {'; '.join(what)}): {b}" for b in bad]


def _log_case(i: int, tmp: Path) -> list[str]:
    if not LOG_SAMPLE.exists():
        pytest.skip("sample trials with force logs not found in raw/")
    rng = np.random.default_rng(10**6 + i)
    case = tmp / f"l{i}"
    shutil.copytree(LOG_SAMPLE, case)
    csv = next(case.glob("*forceshoe_motion.csv"))
    side = csv.with_suffix(".json")
    new_csv, new_side, what = mutate_forcelog(csv.read_bytes(), side.read_bytes(), rng)
    csv.write_bytes(new_csv)
    side.write_bytes(new_side)
    out = run_cli(["ingest", str(case), "-o", str(case / "out"), *INGEST_ARGS], timeout_s=TIMEOUT_S)
    bad = out.problems(timeout_s=TIMEOUT_S, max_mb=MAX_MB) + (check_outputs(case / "out") if out.code == 0 else [])
    shutil.rmtree(case, ignore_errors=True)
    return [f"force-log case {i} ({'; '.join(what)}): {b}" for b in bad]


def _trialfile_case(i: int, tmp: Path, good: Path) -> list[str]:
    rng = np.random.default_rng(2 * 10**6 + i)
    path = tmp / f"t{i}.h5"
    shutil.copy(good, path)
    what = mutate_trialfile(path, rng)
    out = run_cli(["info", str(path)], timeout_s=TIMEOUT_S)
    path.unlink()
    return [f"trial-file case {i} ({'; '.join(what)}): {b}" for b in out.problems(timeout_s=TIMEOUT_S, max_mb=MAX_MB)]


def _run_cases(kind: str, fn, n: int, *args) -> list[str]:
    failures = []
    for i in range(START, START + n):
        bad = fn(i, *args)
        failures += bad
        if PROGRESS:
            with open(PROGRESS, "a") as fh:
                fh.write(f"{kind} {i} {'ok' if not bad else 'FAIL ' + ' | '.join(bad)}\n")
    return failures


def _report(kind: str, n: int, failures: list[str]) -> None:
    print(f"\n{kind}: {n} cases, {len(failures)} failures")
    for f in failures[:50]:
        print("  " + f)


@pytest.fixture(scope="module", autouse=True)
def _warm(tmp_path_factory):
    """One clean ingest first: imports and numba's cache load are not the first fuzz case's time."""
    if LOG_SAMPLE.exists():
        run_cli(["ingest", str(LOG_SAMPLE), "-o", str(tmp_path_factory.mktemp("warm")), *INGEST_ARGS])


def test_fuzz_c3d_quick(tmp_path):
    n = 24 if not LONG else (3 * N_LONG) // 4
    failures = _run_cases("c3d", _c3d_case, n, tmp_path)
    _report("C3D", n, failures)
    assert not failures


def test_fuzz_forcelog_quick(tmp_path):
    n = 8 if not LONG else N_LONG - (3 * N_LONG) // 4
    failures = _run_cases("forcelog", _log_case, n, tmp_path)
    _report("force log", n, failures)
    assert not failures


def test_fuzz_trialfile_quick(tmp_path):
    n = 12 if not LONG else 200
    good_dir = tmp_path / "good"
    code = run_cli(["ingest", str(LOG_SAMPLE), "-o", str(good_dir), *INGEST_ARGS]).code
    assert code == 0
    good = next(good_dir.rglob("*.h5"))
    failures = _run_cases("trialfile", _trialfile_case, n, tmp_path, good)
    _report("trial file", n, failures)
    assert not failures


@settings(max_examples=10 if not LONG else 300, deadline=None, derandomize=not LONG,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_c3d_hypothesis(tmp_path, data):
    """Hypothesis picks the mutations (byte positions and values) on the smallest seed, and shrinks failures."""
    buf = bytearray(_seed_bytes("ezc3d/Optotrak.c3d"))
    n = data.draw(st.integers(1, 6), label="n_edits")
    for _ in range(n):
        at = data.draw(st.integers(0, len(buf) - 1), label="at")
        buf[at] = data.draw(st.integers(0, 255), label="value")
    cut = data.draw(st.one_of(st.none(), st.integers(0, len(buf))), label="truncate")
    if cut is not None:
        buf = buf[:cut]
    case = tmp_path / f"h{abs(hash(bytes(buf))) % 10**9}"
    case.mkdir(exist_ok=True)
    path = case / "trial.c3d"
    path.write_bytes(bytes(buf))
    out = run_cli(["ingest", str(path), "-o", str(case / "out"), *INGEST_ARGS, "--force"], timeout_s=TIMEOUT_S)
    bad = out.problems(timeout_s=TIMEOUT_S, max_mb=MAX_MB) + (check_outputs(case / "out") if out.code == 0 else [])
    shutil.rmtree(case, ignore_errors=True)
    assert not bad, bad
