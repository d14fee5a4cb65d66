"""Ingest speed, as ratios against baselines measured in the same run.

1. For the three largest gait files of the public set: wall time of ``ingest_file`` (read,
   every ingest stage, HDF5 write) against a plain py-c3d read of all frames of the same file
   (``Reader.read_frames`` collected into arrays). Goal: ratio <= 1.5.
2. A batch of 40 trials: ``--jobs 2`` and a Dask LocalCluster of 2 workers against ``--jobs 1``.
   Goals: ``--jobs 2`` >= 1.7x faster; Dask within 20 % of ``--jobs 2`` (its cluster start-up is
   reported separately, not counted).
3. Storage: trial-file bytes against the C3D bytes, and write time, with LZF (the default) and
   without compression (``--no-compress``). Goal: files no larger than their C3D, at a write-time
   cost under 10 %.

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
        sources = [PUBLIC / r for r in ("c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d",
                                        "btkdata/PiG_Motion-FlatFoot-Full.c3d", "biomechzoo/HC002D06.c3d",
                                        "btkdata/PiG_Motion3_FF.c3d")]
        files = []
        for i in range(40):
            dst = batch / f"trial{i:02d}.c3d"
            shutil.copy(sources[i % len(sources)], dst)
            files.append(dst)
        from slippipe.runner import DaskExecutor, ProcessExecutor

        timings = {}

        def run_batch(label, **kw):
            out_dir = tmp / f"out-{label}-{next(counter)}"
            res = ingest_batch(files, out_dir, options=IngestOptions(), **kw)
            assert all(r.status == "ok" for r in res), [r.error for r in res if r.status != "ok"]

        n_rep = max(2, repeat // 3)
        timings["jobs1"] = _median_time(lambda: run_batch("j1", jobs=1), n_rep)
        pool = ProcessExecutor(2)
        timings["jobs2"] = _median_time(lambda: run_batch("j2", executor=pool), n_rep)
        try:
            dask_ex = DaskExecutor("local", n_workers=2)
        except Exception as exc:  # noqa: BLE001 - dask is an optional extra
            dask_ex = None
            print(f"dask: not measured ({exc})")
        if dask_ex is not None:
            try:
                timings["dask"] = _median_time(lambda: run_batch("dask", executor=dask_ex), n_rep)
            finally:
                dask_ex.close()
        print(f"batch of {len(files)} trials (median of {n_rep} runs after a warm-up):")
        print(f"  --jobs 1            {timings['jobs1']:7.2f} s")
        print(f"  --jobs 2            {timings['jobs2']:7.2f} s   speed-up {timings['jobs1'] / timings['jobs2']:.2f} "
              "(goal >= 1.7)")
        if "dask" in timings:
            print(f"  dask LocalCluster 2 {timings['dask']:7.2f} s   speed-up {timings['jobs1'] / timings['dask']:.2f}; "
                  f"{timings['dask'] / timings['jobs2']:.2f} x the time of --jobs 2 (goal <= 1.2); cluster start-up "
                  f"{dask_ex.startup_s:.2f} s (not counted)")

        print("storage (the public gait files above, one trial each):")
        print(f"{'file':45s} {'C3D MB':>7s} {'LZF MB':>7s} {'none MB':>7s} {'LZF/C3D':>7s} {'t LZF':>7s} {'t none':>7s}")
        for src in sources:
            sizes, times = {}, {}
            for label, compress in (("lzf", True), ("none", False)):
                outs = []

                def one(compress=compress, outs=outs):
                    out = tmp / f"store{next(counter)}.h5"
                    r = ingest_file(src, out, trial_id="s", options=IngestOptions(compress=compress))
                    assert r.status == "ok", r.error
                    outs.append(out)

                times[label] = _median_time(one, 3)
                sizes[label] = outs[-1].stat().st_size
            c3d_mb = src.stat().st_size / 1e6
            print(f"{src.parent.name + '/' + src.name:45s} {c3d_mb:7.2f} {sizes['lzf'] / 1e6:7.2f} "
                  f"{sizes['none'] / 1e6:7.2f} {sizes['lzf'] / 1e6 / c3d_mb:7.2f} {times['lzf']:7.2f} "
                  f"{times['none']:7.2f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
