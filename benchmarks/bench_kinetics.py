"""Speed of the circle-fit bootstrap of the kinetics stage, as a ratio against the previous per-replicate loop.

Usage::

    .venv/bin/python benchmarks/bench_kinetics.py [--plant-slowdown] [--min-ratio 5] [--treadmill] [--previous]

The step sets are those the kinetics stage bootstraps on the sample trials (``raw/``, ingested in a
temporary folder): every well-conditioned per-foot and pooled circle fit, foot and shank frames. Each
set is bootstrapped (``n_boot`` 200, seed 0) by :func:`slippipe.methods.circlefit.bootstrap_circle_ci`
and by :func:`loop_bootstrap`, the previous implementation (one IRLS Gauss-Newton fit per replicate,
``least_squares`` where it fails), in the same run; the medians of 3 repeats are compared. Drawn
intervals (more than 5 steps) must agree to 1e-6 m (the same draws); exact ones (the enumerated
distinct replicates, 5 steps or fewer) within 4 Monte-Carlo SDs of the drawn 200 (the SD over 20
seeds). Exit status 1 when the total ratio is below ``--min-ratio`` (default 5). ``--plant-slowdown``
runs the new code with its savings undone (every replicate fitted, one at a time) to show that the
check fails (ratio ~1). ``--treadmill``: the 15-step fits of the 30 s treadmill walk instead;
``--previous``: against the bootstrap of :data:`PREVIOUS` (batched, numpy) instead of the loop.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def loop_bootstrap(pts, *, n_boot=200, ci_level=0.95, seed=0, loss="soft_l1", f_scale_m=0.002, start="pratt",
                   max_nfev=200):
    """The bootstrap before the batched fits (slippipe 3a80381): one replicate at a time."""
    from slippipe.methods.circlefit.fit import _fit_core, _fit_irls

    rng = np.random.default_rng(seed)
    full = _fit_core(np.concatenate(pts), loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev,
                     min_arc_rad=0.0, min_samples=3)
    x0 = None if not full.success else np.array([*full.center_m, full.radius_m])
    draws = []
    for _ in range(int(n_boot)):
        idx = rng.integers(0, len(pts), size=len(pts))
        sample = np.concatenate([pts[i] for i in idx])
        if x0 is not None:
            c, ok = _fit_irls(sample[:, 0], sample[:, 1], x0, loss=loss, f_scale_m=f_scale_m)
            if ok:
                draws.append((c[2], c[0], c[1]))
                continue
        fit = _fit_core(sample, loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev, min_arc_rad=0.0,
                        min_samples=3, x0=x0)
        if fit.success:
            draws.append((fit.radius_m, fit.center_m[0], fit.center_m[1]))
    d = np.asarray(draws)
    if d.shape[0] == 0:
        return {"radius_ci_m": np.full(2, np.nan), "center_ci_m": np.full((2, 2), np.nan)}
    q = 100.0 * np.array([(1.0 - ci_level) / 2.0, (1.0 + ci_level) / 2.0])
    lo_hi = np.percentile(d, q, axis=0)
    return {"radius_ci_m": lo_hi[:, 0], "center_ci_m": lo_hi[:, 1:].T}


def step_sets(folder: Path = ROOT / "raw") -> list[tuple[str, list[np.ndarray]]]:
    """The COP step sets of the trials' bootstrapped circle fits (per foot and pooled, two frames)."""
    import h5py

    from slippipe.gait.kinetics import split_steps
    from slippipe.io.paths import find_c3d_files
    from slippipe.runner import IngestOptions, ingest_batch

    out = Path(tempfile.mkdtemp()) / "processed"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ingest_batch(find_c3d_files([folder]), out, options=IngestOptions())
    sets = []
    for path in sorted(out.rglob("*_trial.h5")):
        with h5py.File(path, "r") as f:
            if "kinetics" not in f:
                continue
            for src in ("", "shoe/"):
                for circle, cop in (("circle", "cop_ankle"), ("rollover", "cop_shank")):
                    pooled = []
                    for side in ("left", "right"):
                        key = f"kinetics/{src}{side}"
                        if key not in f or cop not in f[key]:
                            continue
                        steps = [s for s in split_steps(f[key][cop][()], f[key]["contact"][()]) if len(s)]
                        pooled += steps
                        if len(steps) >= 2 and f[key][circle].attrs.get("well_conditioned", 0):
                            sets.append((f"{path.name[:24]} {src}{side} {circle}", steps))
                    if len(pooled) >= 2 and f[f"kinetics/{src}{circle}"].attrs.get("well_conditioned", 0):
                        sets.append((f"{path.name[:24]} {src}pooled {circle}", pooled))
    return sets


def _planted_slow_fits(pts, x0, unique, *, loss, f_scale_m, start, max_nfev):
    """The batched fit without its savings: each replicate fitted on its own row, as often as the 200 draws
    would fit it (a planted slowdown: replaces ``bootstrap._fit_multisets``)."""
    import slippipe.methods.circlefit.bootstrap as boot

    p = np.concatenate(pts)
    step_of = np.repeat(np.arange(len(pts)), [s.shape[0] for s in pts])
    fits, ok = np.full((unique.shape[0], 3), np.nan), np.zeros(unique.shape[0], dtype=bool)
    for _ in range(max(1, 200 // unique.shape[0])):
        for u, row in enumerate(unique):
            c, good = boot._newton_batch(p[:, 0], p[:, 1], row[None, step_of].astype(float), x0, loss=loss,
                                         f_scale_m=f_scale_m)
            fits[u], ok[u] = c[0, [2, 0, 1]], good[0]
    return fits, ok


def previous_bootstrap():
    """``bootstrap_circle_ci`` of :data:`PREVIOUS`, the commit before the exact enumeration and the compiled
    derivatives (607769f), loaded from git into the package, for a same-run comparison."""
    import importlib.util
    import subprocess

    src = subprocess.run(["git", "show", f"{PREVIOUS}:slippipe/methods/circlefit/bootstrap.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    spec = importlib.util.spec_from_loader("slippipe.methods.circlefit._bootstrap_previous", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "slippipe.methods.circlefit"
    exec(compile(src, "bootstrap_previous.py", "exec"), mod.__dict__)
    return mod.bootstrap_circle_ci


#: The commit whose bootstrap ``--previous`` compares against.
PREVIOUS = "4d74552"


def treadmill_sets() -> list[tuple[str, list[np.ndarray]]]:
    """The step sets of the 30 s treadmill walk's fits (gaitkit/fukuchi_WBDS19walkT01: 15 steps a foot)."""
    import shutil

    src = ROOT.parent / "shared" / "data" / "public" / "gaitkit" / "fukuchi_WBDS19walkT01.c3d"
    tmp = Path(tempfile.mkdtemp())
    shutil.copy(src, tmp / src.name)
    return step_sets(tmp)


def _median_time(fn, repeat=3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _mc_sd(steps, boot, seeds=20) -> np.ndarray:
    """SD over `seeds` seeds of the drawn (Monte-Carlo, 200 draws) radius interval: its Monte-Carlo error."""
    from slippipe.methods.circlefit.fit import _fit_core

    full = _fit_core(np.concatenate(steps), loss="soft_l1", f_scale_m=0.002, start="pratt", max_nfev=200,
                     min_arc_rad=0.0, min_samples=3)
    x0 = np.array([*full.center_m, full.radius_m])
    kw = dict(loss="soft_l1", f_scale_m=0.002, start="pratt", max_nfev=200)
    cis = [boot._percentile_ci(boot._replicate_circles(steps, x0, n_boot=200, seed=k, **kw), 0.95, len(steps),
                               200)["radius_ci_m"] for k in range(seeds)]
    return np.std(cis, axis=0, ddof=1)


def _agree(name, new, old, steps, boot) -> bool:
    """Drawn intervals: the same draws, 1e-6 m. Exact ones: within 4 Monte-Carlo SDs of the drawn 200 (+1e-6 m)."""
    if np.all(np.isnan(old["radius_ci_m"])) and not np.any(np.isnan(new["radius_ci_m"])):
        # the loop keeps a replicate whose fit came out flat (NaN radius) where the batched fits (of
        # 4d74552 too: the same interval) converge to a circle: not compared
        print(f"  {name}: loop interval NaN (a flat replicate), new {np.round(new['radius_ci_m'], 4)} m: not compared")
        return True
    if not np.array_equal(np.isnan(new["radius_ci_m"]), np.isnan(old["radius_ci_m"])):
        print(f"{name}: intervals {new['radius_ci_m']} and {old['radius_ci_m']} m: NaN in one only")
        return False
    diff = np.nan_to_num(np.abs(new["radius_ci_m"] - old["radius_ci_m"]))
    tol = np.nan_to_num(1e-6 + (4.0 * _mc_sd(steps, boot) if new.get("exact") else 0.0), nan=1e-6)
    if not new.get("exact"):
        diff = np.maximum(diff, np.nanmax(np.abs(new["center_ci_m"] - old["center_ci_m"]), initial=0.0))
    if not np.all(diff <= tol):
        print(f"{name}: intervals differ by {diff} m (allowed {tol})")
        return False
    if new.get("exact") and len(steps) > 2:
        print(f"  {name}: exact interval {np.round(new['radius_ci_m'], 4)} vs drawn {np.round(old['radius_ci_m'], 4)}"
              f" m: {np.round(diff / np.maximum(tol - 1e-6, 1e-12) * 4, 2)} Monte-Carlo SDs")
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant-slowdown", action="store_true", help="undo the savings of the new code")
    ap.add_argument("--min-ratio", type=float, default=5.0)
    ap.add_argument("--treadmill", action="store_true", help="the 15-step fits of the 30 s treadmill walk")
    ap.add_argument("--previous", action="store_true", help=f"against the bootstrap of {PREVIOUS}, not the loop")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import slippipe.methods.circlefit.bootstrap as boot

    if args.plant_slowdown:
        boot._fit_multisets = _planted_slow_fits
    sets = treadmill_sets() if args.treadmill else step_sets()
    base_name = f"previous ({PREVIOUS})" if args.previous else "loop"
    base = previous_bootstrap() if args.previous else (lambda steps, n_boot: loop_bootstrap(steps, n_boot=n_boot))
    print(f"{len(sets)} bootstrapped step sets from {'the treadmill walk' if args.treadmill else 'raw/'} "
          f"(n_boot 200), against the {base_name}")
    boot.bootstrap_circle_ci(sets[0][1], n_boot=200)     # warm-up: numba import and cache
    t_old = t_new = 0.0
    for name, steps in sets:
        new = boot.bootstrap_circle_ci(steps, n_boot=200)
        old = base(steps, n_boot=200)
        if not _agree(name, new, old, steps, boot):
            return 1
        a = _median_time(lambda: base(steps, n_boot=200), args.repeat)
        b = _median_time(lambda: boot.bootstrap_circle_ci(steps, n_boot=200), args.repeat)
        t_old, t_new = t_old + a, t_new + b
        print(f"{name:48s} {len(steps):2d} steps {sum(map(len, steps)):6d} samples  {base_name[:8]} {a * 1e3:8.1f} ms  "
              f"new {b * 1e3:7.1f} ms  x{a / b:6.1f}  {'exact' if new.get('exact') else 'drawn'}", flush=True)
    ratio = t_old / t_new if t_new else float("nan")
    print(f"total: {base_name} {t_old:.3f} s, new {t_new:.3f} s, speed-up x{ratio:.1f} (goal >= x{args.min_ratio:g})")
    return 0 if ratio >= args.min_ratio else 1


if __name__ == "__main__":
    sys.exit(main())
