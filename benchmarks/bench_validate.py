"""Validate speed: wall time per trial against the ingest time of the same trial (issue 12).

1. Public walks (one to a few gait cycles): ``ingest_file`` then ``apply_stages([... "validate"])``
   on the same file; both wall times, and validate seconds per second of trial.
   The 30 s treadmill walk (added to the public set on 2026-12-15) gives the long-trial figure directly.
2. A walk simulated by the model itself (8 single stances joined by impacts, about 2.2 s: the
   round-trip generator of tests/test_validate.py; its hand-made gait is not periodic and slows down
   after ~9 steps, so a true 10 s model walk is not available), validated from arrays; the time per
   second of trial is extrapolated to 10 s. Goal: a 10 s trial under 10 s on one core.

Run: ``python benchmarks/bench_validate.py``. One run each (the 2-core machine is shared; expect
+-20 % noise). Numba kernels are warmed up first.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = ROOT.parent / "shared" / "data" / "public"
sys.path.insert(0, str(ROOT))

WALKS = ["btkdata/PiG_Motion-FlatFoot-Full.c3d", "biomechzoo/HC002D06.c3d", "c3dorg/PlugInC3D.c3d",
         "gaitkit/fukuchi_WBDS19walkT01.c3d"]  # the last: a real 30 s treadmill walk (31 double stances)


def bench_public():
    from slippipe.runner import IngestOptions, apply_stages, ingest_file

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rel in WALKS:
            src = PUBLIC / rel
            if not src.is_file():
                continue
            out = Path(tmp) / (src.stem + "_desc-slippipe_trial.h5")
            t0 = time.perf_counter()
            r = ingest_file(src, out, trial_id=src.stem, options=IngestOptions())
            t_ing = time.perf_counter() - t0
            if r.status != "ok":
                continue
            t0 = time.perf_counter()
            res = apply_stages(out, ["validate"])
            t_val = time.perf_counter() - t0
            import h5py

            with h5py.File(out, "r") as f:
                tt = f["coordinates/time"][()]
            dur = float(tt[-1] - tt[0])
            rows.append((src.stem, dur, t_ing, t_val, res.status))
    return rows


def bench_long():
    from tests.test_validate import MU_S, _subject, generate_walk
    from slippipe.validation.run import ValidateOptions, validate_trial

    plan = tuple(("S1", "left" if i % 2 == 0 else "right") for i in range(8))
    data, sim = generate_walk(plan)
    t0 = time.perf_counter()
    v = validate_trial(data, _subject(), ValidateOptions(mu_s=MU_S))
    return float(data.time[-1] - data.time[0]), time.perf_counter() - t0, v


def main():
    from tests.test_validate import generate_walk

    generate_walk()  # warm the numba cache and the imports
    print("public walks: trial duration, ingest s, validate s, validate s per trial s")
    for name, dur, ti, tv, st in bench_public():
        print(f"  {name:28s} {dur:5.2f} s  ingest {ti:6.2f} s  validate {tv:6.2f} s  ({tv / dur:5.2f} s/s)  {st}")
    dur, tv, v = bench_long()
    print(f"model-simulated walk of {dur:.1f} s ({v.metrics['n_phases']} phases validated): validate {tv:.2f} s, "
          f"{tv / dur:.2f} s per s -> {10 * tv / dur:.1f} s for 10 s ({'meets' if 10 * tv / dur < 10 else 'misses'} "
          f"the goal); status {v.status}")


if __name__ == "__main__":
    main()
