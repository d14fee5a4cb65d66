"""Ingest speed, as ratios against baselines measured in the same run.

1. For the three largest gait files of the public set: wall time of ``ingest_file`` (read,
   every ingest stage, HDF5 write) against a plain py-c3d read of all frames of the same file
   (``Reader.read_frames`` collected into arrays). Goal: ratio <= 1.5.
2. A batch of 20 trials: ``--jobs 2`` against ``--jobs 1``. Goal: speed-up >= 1.7 (2 cores).

Run: ``python benchmarks/bench_ingest.py`` (or ``make bench``). Medians of repeated runs; the
machine's noise is a few percent, so differences below ~10 % mean nothing.
"""

from __future__ import annotations

import io
import shutil
import statistics
import sys
import tempfile
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = ROOT.parent / "shared" / "data" / "public"
LARGEST_GAIT = ["ktk/walk.c3d.zip", "c3dorg/codamotion_gaitwands_20150204.c3d",
                "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d"]


def _pyc3d_read(data: bytes):
    import c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = c3d.Reader(io.BytesIO(data))
        pts, ana = [], []
        for _, p, a in r.read_frames():
            pts.append(p)
            ana.append(a)
    return np.stack(pts), (np.concatenate(ana, axis=1) if ana and np.size(ana[0]) else None)


def _median_time(fn, repeat: int) -> float:
    fn()  # warm-up (imports, caches, JIT)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(repeat: int = 7) -> int:
    if not PUBLIC.exists():
        print(f"public data not found at {PUBLIC}; nothing to measure")
        return 0
    from slippipe.runner import IngestOptions, ingest_batch, ingest_file

    print("ingest vs plain py-c3d read (median of", repeat, "runs)")
    print(f"{'file':45s} {'MB':>5s} {'frames':>6s} {'py-c3d ms':>9s} {'ingest ms':>9s} {'ratio':>6s}")
    tmp = Path(tempfile.mkdtemp(prefix="slippipe-bench-"))
    ratios = []
    counter = iter(range(10**6))
    try:
        for rel in LARGEST_GAIT:
            path = PUBLIC / rel
            data = path.read_bytes()
            if rel.endswith(".zip"):
                with zipfile.ZipFile(path) as z:
                    data = z.read([n for n in z.namelist() if n.lower().endswith(".c3d")][0])
                local = tmp / Path(rel).name.replace(".zip", "")
                local.write_bytes(data)
                path = local
            pts, _ = _pyc3d_read(data)
            t_read = _median_time(lambda: _pyc3d_read(path.read_bytes()), repeat)
            # a fresh output each run: deleting an earlier output (--force) is not part of ingesting
            def run_ingest(path=path):
                res = ingest_file(path, tmp / f"out{next(counter)}.h5", trial_id="bench", options=IngestOptions())
                assert res.status == "ok", res.error

            t_ingest = _median_time(run_ingest, repeat)
            ratios.append(t_ingest / t_read)
            print(f"{rel:45s} {len(data) / 1e6:5.2f} {pts.shape[0]:6d} {t_read * 1e3:9.1f} {t_ingest * 1e3:9.1f} "
                  f"{t_ingest / t_read:6.2f}")
        print(f"ratio ingest / py-c3d read: max {max(ratios):.2f} (goal <= 1.5)")

        batch = tmp / "batch"
        batch.mkdir()
        src = PUBLIC / "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d"
        files = []
        for i in range(20):
            dst = batch / f"trial{i:02d}.c3d"
            shutil.copy(src, dst)
            files.append(dst)
        timings = {}
        for jobs in (1, 2):
            def run(jobs=jobs):
                out_dir = tmp / f"out{jobs}"
                shutil.rmtree(out_dir, ignore_errors=True)
                res = ingest_batch(files, out_dir, options=IngestOptions(force=True), jobs=jobs)
                assert all(r.status == "ok" for r in res), [r.error for r in res if r.status != "ok"]
            timings[jobs] = _median_time(run, max(3, repeat // 2))
        print(f"batch of 20 trials: --jobs 1 {timings[1]:.2f} s, --jobs 2 {timings[2]:.2f} s, "
              f"speed-up {timings[1] / timings[2]:.2f} (goal >= 1.7)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
