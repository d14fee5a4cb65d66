"""Every measurable goal of issue 28 in one run: each ratio with its goal, the noise measured, PASS/FAIL.

Run: ``python benchmarks/goals.py [--quick] [--repeat N] [--skip report,demo,...]`` (``make bench``).

Each ratio is measured ``--repeat`` times (default 3), its two sides interleaved in each repeat so that
both see the same machine load; the value judged is the median of the per-repeat ratios, and the noise
is their largest distance from it. A ratio is:

* ``PASS``: it meets its goal;
* ``miss (noise)``: it misses by less than its noise (not judged: rerun on a quieter machine);
* ``FAIL``: it misses by more than its noise.

Each ratio is also compared with ``benchmarks/reference.json`` (the values of the last accepted run on
this machine for the same ingest set, written by ``--write-reference``): a ratio more than 25 % worse than its reference plus
its noise is a ``REGRESSION``. The exit status is 1 when a ratio FAILs or regresses, 0 otherwise.

Measured (baselines in the same run):

====================  ========================================================  ============
ratio                 what / against what                                       goal
====================  ========================================================  ============
ingest/py-c3d         ``ingest_batch --jobs 1`` / py-c3d plain read of every    <= 6
                      frame of the same files (``bench_ingest.pyc3d_read_all``,
                      best of 5 reads in each repeat)
MB trial/C3D          bytes of the trial files written / bytes of their C3D     <= 1.3
jobs1/jobs2           ``--jobs 1`` time / ``--jobs 2`` time (pool started once)  >= 1.7
Dask/jobs2            Dask LocalCluster of 2 workers / ``--jobs 2``             <= 1.2
report/ingest         ``bench_report.py`` (report of the same trials / ingest)  <= 1.5
MB report/trial       ``bench_report.py``                                       <= 1.2
hzd s/trial           the hzd stage on a validated sample slip, s / 1 s         <= 1
validate 10 s trial   validate of a model walk, extrapolated to 10 s / 5 s      <= 1
demo                  ``make demo``'s three commands into a temporary folder    <= 1
                      / 60 s
====================  ========================================================  ============

The default test suite's 5 minutes is not measured here (``make test``).

Self-check: ``SLIPPIPE_BENCH_PLANT=writer_sleep`` makes this harness (only) wrap the trial-file writer
with a sleep per file (1 s; ``writer_sleep:0.3`` for 0.3 s: :mod:`benchmarks._plant`); the ingest
ratio then regresses (``--regression-only`` judges the regressions alone, for this check while goals
are still missed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
PUBLIC = ROOT.parent / "shared" / "data" / "public"
REFERENCE = ROOT / "benchmarks" / "reference.json"
PY = sys.executable

#: name: (goal, "max" or "min")
GOALS = {
    "ingest/py-c3d": (6.0, "max"),
    "MB trial/C3D": (1.3, "max"),
    "jobs1/jobs2": (1.7, "min"),
    "Dask/jobs2": (1.2, "max"),
    "report/ingest": (1.5, "max"),
    "MB report/trial": (1.2, "max"),
    "hzd s/trial": (1.0, "max"),
    "validate 10 s trial / 5 s": (1.0, "max"),
    "demo / 60 s": (1.0, "max"),
}
#: A ratio this much worse than its reference (beyond its noise) is a regression.
REGRESSION = 0.25


def _summary(values: list[float]) -> tuple[float, float, list[float]]:
    med = statistics.median(values)
    return med, max(abs(v - med) for v in values), values


def _best_read(files: list[Path], n: int = 5) -> float:
    """The py-c3d read's best of `n` (it takes ~1 s: one run swings by +-40 % on a loaded machine)."""
    from bench_ingest import pyc3d_read_all

    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        pyc3d_read_all(files)
        best = min(best, time.perf_counter() - t0)
    return best


def _written_sizes(results) -> tuple[int, int]:
    """Bytes of the trial files written (ok and refused trials: a refused walk's file holds its /raw) and of
    their C3D files, pair by pair: a trial file whose C3D is not counted is not counted either."""
    size = c3d = 0
    for r in results:
        out = Path(r.output) if getattr(r, "output", None) else None
        if out is not None and out.is_file():
            size += out.stat().st_size
            c3d += Path(r.source).stat().st_size
    return size, c3d


def measure_ingest(files: list[Path], repeat: int, parallel: bool, out: dict) -> None:
    """ingest/py-c3d, MB trial/C3D, and with `parallel` jobs1/jobs2 and Dask/jobs2, per repeat interleaved."""
    from bench_ingest import pyc3d_read_all
    from slippipe.runner import DaskExecutor, IngestOptions, ProcessExecutor, ingest_batch

    tmp = Path(tempfile.mkdtemp(prefix="slippipe-goals-"))
    count = iter(range(10**6))

    def ingest(**kw) -> tuple[float, list]:
        dest = tmp / f"o{next(count)}"
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = ingest_batch(files, dest, options=IngestOptions(), **kw)
        dt = time.perf_counter() - t0
        size, c3d = _written_sizes(res)
        shutil.rmtree(dest, ignore_errors=True)
        return dt, [size, c3d]

    pool = dask = None
    try:
        pyc3d_read_all(files)
        ingest(jobs=1)                                   # warm-up: imports, numba caches
        if parallel:
            pool = ProcessExecutor(2)
            ingest(executor=pool)
            try:
                dask = DaskExecutor("local", n_workers=2)
                ingest(executor=dask)
            except Exception as exc:  # noqa: BLE001 - dask is an optional extra
                print(f"  Dask not measured: {exc}")
        r_read, r_par, r_dask, sizes = [], [], [], None
        for k in range(repeat):
            t_read = _best_read(files)
            t1, sizes = ingest(jobs=1)
            r_read.append(t1 / t_read)
            line = f"  repeat {k + 1}: py-c3d read {t_read:6.2f} s, ingest --jobs 1 {t1:6.2f} s"
            if pool is not None:
                t2, _ = ingest(executor=pool)
                r_par.append(t1 / t2)
                line += f", --jobs 2 {t2:6.2f} s"
                if dask is not None:
                    td, _ = ingest(executor=dask)
                    r_dask.append(td / t2)
                    line += f", Dask {td:6.2f} s"
            print(line, flush=True)
        out["ingest/py-c3d"] = _summary(r_read)
        out["MB trial/C3D"] = (sizes[0] / sizes[1], 0.0, [sizes[0] / 1e6, sizes[1] / 1e6])
        if r_par:
            out["jobs1/jobs2"] = _summary(r_par)
        if r_dask:
            out["Dask/jobs2"] = _summary(r_dask)
    finally:
        for ex in (pool, dask):
            if ex is not None:
                ex.close()
        shutil.rmtree(tmp, ignore_errors=True)


def measure_report(repeat: int, out: dict) -> None:
    """report/ingest and MB report/trial from ``bench_report.py --quick`` (the sample trials, validated)."""
    import re

    proc = subprocess.run([PY, str(ROOT / "benchmarks" / "bench_report.py"), "--quick", "--repeat", str(repeat)],
                          capture_output=True, text=True, cwd=ROOT)
    ratios = [float(m) for m in re.findall(r"^repeat \d+: .* ratio ([0-9.]+)", proc.stdout, re.M)]
    mb = re.search(r"median MB per trial: ([0-9.]+)", proc.stdout)
    if not ratios or mb is None:
        print(f"  report not measured (bench_report.py exit {proc.returncode}): {proc.stderr.strip()[-300:]}")
        return
    out["report/ingest"] = _summary(ratios)
    out["MB report/trial"] = (float(mb.group(1)), 0.0, [float(mb.group(1))])


def _sample(name: str) -> Path:
    return next((ROOT / "raw").rglob(f"*{name}*.c3d"))


def measure_hzd(repeat: int, out: dict) -> None:
    """Seconds of the hzd stage on a validated sample slip (sub-sim02's slip recovery), against 1 s."""
    from slippipe.runner import IngestOptions, apply_stages, ingest_file

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "slip_trial.h5"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ingest_file(_sample("sub-sim02_ses-01_task-sliprecovery"), path, trial_id="slip", options=IngestOptions())
            apply_stages(path, ["validate"])
            apply_stages(path, ["hzd"])                  # warm-up
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                apply_stages(path, ["hzd"], force=True)
                times.append(time.perf_counter() - t0)
    out["hzd s/trial"] = _summary(times)


def measure_validate(repeat: int, out: dict) -> None:
    """validate of the model-simulated walk (``bench_validate.bench_long``) extrapolated to 10 s, against 5 s."""
    from bench_validate import bench_long

    bench_long()                                          # warm-up: numba caches, imports
    values = []
    for _ in range(repeat):
        dur, tv, _ = bench_long()
        values.append(10.0 * tv / dur / 5.0)
    out["validate 10 s trial / 5 s"] = _summary(values)


def measure_demo(out: dict) -> None:
    """``make demo``'s ingest, validate and report of raw/ into a temporary folder, against 60 s (one run).

    As the Makefile: ``--jobs`` 1 (its ``JOBS``), or the environment's ``JOBS``.
    """
    exe = str(Path(PY).with_name("slippipe"))
    jobs = os.environ.get("JOBS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        for cmd in (["ingest", "raw/", "-o", f"{tmp}/processed", "--force"],
                    ["validate", f"{tmp}/processed", "--force"],
                    ["report", f"{tmp}/processed", "-o", f"{tmp}/reports", "--force"]):
            proc = subprocess.run([exe, *cmd, "--jobs", jobs], capture_output=True, text=True, cwd=ROOT)
            if proc.returncode not in (0, 1):   # 1: some trial refused or not analysable, as in the demo
                print(f"  demo: slippipe {cmd[0]} exit {proc.returncode}: {proc.stderr.strip()[-300:]}")
                return
        out["demo / 60 s"] = ((time.perf_counter() - t0) / 60.0, 0.0, [])


def judge(name: str, value: float, noise: float, reference: dict) -> tuple[str, bool]:
    """The verdict of one ratio against its goal and its reference: (text, failed)."""
    goal, kind = GOALS[name]
    miss = value - goal if kind == "max" else goal - value
    verdict = "PASS" if miss <= 0 else ("miss (noise)" if miss <= noise else "FAIL")
    failed = verdict == "FAIL"
    ref = reference.get(name)
    if ref is not None:
        worse = value - ref if kind == "max" else ref - value
        if worse > REGRESSION * abs(ref) + noise:
            verdict += f", REGRESSION (reference {ref:.3g})"
            failed = True
    return verdict, failed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repeats per ratio (default 3)")
    ap.add_argument("--quick", action="store_true", help="the ingest ratios on raw/ instead of the public set")
    ap.add_argument("--data", type=Path, default=None, help="C3D folder of the ingest ratios")
    ap.add_argument("--skip", default="", help="comma-separated: parallel, report, hzd, validate, demo")
    ap.add_argument("--only", default="", help="comma-separated: ingest, report, hzd, validate, demo")
    ap.add_argument("--write-reference", action="store_true", help=f"store the ratios in {REFERENCE.name}")
    ap.add_argument("--regression-only", action="store_true",
                    help="exit 1 only on a regression against the reference (goals printed, not judged)")
    args = ap.parse_args(argv)
    import _plant

    planted = _plant.apply()
    skip = set(filter(None, args.skip.split(",")))
    only = set(filter(None, args.only.split(",")))
    want = (lambda k: k in only) if only else (lambda k: k not in skip)
    data = args.data or (ROOT / "raw" if args.quick or not PUBLIC.exists() else PUBLIC)
    from slippipe.io.paths import find_c3d_files

    out: dict = {}
    print(f"issue 28 goals: {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, repeat {args.repeat}"
          + (f"; PLANTED: {planted}" if planted else ""), flush=True)
    steps = [("ingest", lambda: measure_ingest(find_c3d_files([data]), args.repeat, "parallel" not in skip, out)),
             ("report", lambda: measure_report(args.repeat, out)), ("hzd", lambda: measure_hzd(args.repeat, out)),
             ("validate", lambda: measure_validate(args.repeat, out)), ("demo", lambda: measure_demo(out))]
    for key, fn in steps:
        if want(key):
            print(f"{key} ...", flush=True)
            fn()
    refs = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else {}
    ref_key = "raw" if data == ROOT / "raw" else ("public" if data == PUBLIC else str(data))
    reference = {} if args.write_reference else refs.get(ref_key, {})
    print(f"\n{'ratio':28s} {'value':>8s} {'noise':>7s}  goal     verdict   (load {os.getloadavg()[0]:.1f}; "
          f"ingest set {data})")
    failed = False
    for name, (goal, kind) in GOALS.items():
        if name not in out:
            print(f"{name:28s} {'-':>8s} {'':7s}  {'<=' if kind == 'max' else '>='} {goal:<5g}  not measured")
            continue
        value, noise, _ = out[name]
        verdict, bad = judge(name, value, noise, reference)
        failed |= bad and (not args.regression_only or "REGRESSION" in verdict)
        print(f"{name:28s} {value:8.3f} {noise:7.3f}  {'<=' if kind == 'max' else '>='} {goal:<5g}  {verdict}")
    print("default test suite <= 5 min: not measured here (make test)")
    if args.write_reference:
        refs[ref_key] = {**refs.get(ref_key, {}), **{k: round(v[0], 4) for k, v in out.items()}}
        REFERENCE.write_text(json.dumps(refs, indent=1, sort_keys=True) + "\n")
        print(f"reference written: {REFERENCE}")
    print("a ratio failed its goal or regressed" if failed else "no ratio failed beyond its noise")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
