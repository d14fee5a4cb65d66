"""Sync speed: a 60 s shoe log at 1 kHz against a 100 Hz trial, as a ratio against a baseline of the same run.

The trial is ``biomechzoo/HC002D06.c3d`` (100 Hz points, 1 kHz analog) repeated to 60 s on a split-belt
treadmill (``tests/generators/shoelog.repeat_gait``: about 110 plate contacts), the log is synthesized at 1 kHz
with a known offset and drift. Timed (medians of repeated runs):

* ``estimate_sync`` (method xcorr: coarse correlation + per-contact sub-sample lags + drift fit);
* baseline: one plain FFT cross-correlation (``scipy.signal.correlate(method="fft")``) of the same two
  full-rate signals per foot (shoe ``|F|`` at 1 kHz against plate ``|F|`` at 1 kHz), i.e. what a naive
  integer-sample sync costs;
* for information, ``read_forcelog`` of the 60 s CSV and ``forces_group`` (filter, resample, frames).

Run: ``python benchmarks/bench_sync.py``. The machine's noise is a few percent.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = ROOT.parent / "shared" / "data" / "public"
TRIAL = "biomechzoo/HC002D06.c3d"


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(repeat: int = 5) -> dict:
    """Run the benchmark, print the results and return them."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from generators.shoelog import repeat_gait, synthesize_forcelog  # the test-input generator (no pipeline code)
    from slippipe.io.c3d import read_trial
    from slippipe.io.forcelog import read_forcelog, write_forcelog
    from slippipe.shoe.sync import estimate_sync, forces_group

    path = PUBLIC / TRIAL
    if not path.exists():
        print(f"skipped: {path} not found")
        return {}
    trial = read_trial(path)
    long_trial, long_contacts = repeat_gait(trial, duration_s=60.0, seed=1)
    syn = synthesize_forcelog(long_trial, contacts=long_contacts, rate_hz=1000.0, offset_s=-1.3, drift_ppm=150.0,
                              noise_force_n=2.0, seed=2)
    with tempfile.TemporaryDirectory() as tmp:
        csv = write_forcelog(Path(tmp) / "bench_forcelog.csv", **syn.write_kwargs())
        t_read = _median_time(lambda: read_forcelog(csv), max(1, repeat // 2))
        log = read_forcelog(csv)

    res = estimate_sync(long_trial, log, contacts=long_contacts)
    t_sync = _median_time(lambda: estimate_sync(long_trial, log, contacts=long_contacts), repeat)

    # baseline: plain full-rate FFT cross-correlation of the same signals, one per foot
    shoe = {f: np.nan_to_num(np.linalg.norm(log.foot_wrench(f)[0], axis=1)) for f in ("left", "right")}
    plate = {p.name.split("_")[1]: np.linalg.norm(p.force, axis=1) for p in long_trial.forceplates}

    def baseline():
        lags = []
        for f in ("left", "right"):
            c = signal.correlate(shoe[f], plate[f], mode="full", method="fft")
            lags.append(int(np.argmax(c)))
        return lags

    t_base = _median_time(baseline, repeat)
    t_forces = _median_time(lambda: forces_group(long_trial, log, res), max(1, repeat // 2))
    out = {"log_s": float(log.time[-1] - log.time[0]), "log_rate_hz": log.rate_hz,
           "trial_rate_hz": long_trial.points.rate_hz, "n_contacts": res.n_matches, "sync_s": t_sync,
           "baseline_fft_xcorr_s": t_base, "ratio": t_sync / t_base, "read_forcelog_s": t_read,
           "forces_group_s": t_forces, "offset_error_ms": 1e3 * (res.offset_s - syn.offset_s),
           "drift_error_ppm": res.drift_ppm - syn.drift_ppm}
    print(f"sync of a {out['log_s']:.0f} s log at {log.rate_hz:g} Hz against a {out['trial_rate_hz']:g} Hz trial "
          f"({res.n_matches} plate contacts):")
    print(f"  estimate_sync (xcorr)         {1e3 * t_sync:8.1f} ms")
    print(f"  baseline FFT xcorr (1 kHz x2) {1e3 * t_base:8.1f} ms   ratio {out['ratio']:.2f}")
    print(f"  read_forcelog (60 s CSV)      {1e3 * t_read:8.1f} ms")
    print(f"  forces_group                  {1e3 * t_forces:8.1f} ms")
    print(f"  offset error {out['offset_error_ms']:+.4f} ms, drift error {out['drift_error_ppm']:+.2f} ppm")
    return out


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
