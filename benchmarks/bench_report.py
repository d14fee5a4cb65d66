"""Report speed and size against the ingest of the same trials, measured in the same run (issue 28).

Each repeat ingests the trials into a fresh folder (timed: ``ingest_batch``, in process), then
reports every trial file of the validated set (timed: ``build_trial_report`` on each, then
``build_index``). The validated set is made once, before the repeats, by ``slippipe validate`` on an
ingested copy (untimed; ``--no-validate`` reports the ingested files as they are), so that the
report draws every figure the model and the HZD allow. Ingest and report alternate in each repeat,
so both see the same machine load.

Printed: per repeat the ingest and report wall times and their ratio; the median ratio over the
repeats; the report's bytes per trial (pages and any file written beside them, plus the index
spread over the trials). Goals (defaults of ``--max-ratio`` and ``--max-mb``): report time at most
1.5 x the ingest time, at most 1.2 MB per trial. The exit status is 1 when a goal is missed.

The check checks itself: ``--plant-sleep 0.5`` makes every figure function sleep 0.5 s (a planted
slowdown the goals must catch).

Run: ``python benchmarks/bench_report.py [--quick] [--n-public 20] [--repeat 3]``; ``--quick``: the
repository's sample trials only (``raw/``).
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = ROOT.parent / "shared" / "data" / "public"


def _public_walks(n: int) -> list[Path]:
    """The first ``n`` walking trials of the public set (``trial_kind`` gait/walk/slip in ``manifest.json``)."""
    m = PUBLIC / "manifest.json"
    if not m.exists() or n <= 0:
        return []
    out = []
    for e in json.loads(m.read_text()):
        kind = str(e.get("trial_kind", "")).lower()
        if any(k in kind for k in ("gait", "walk", "slip")) and "static" not in kind:
            p = ROOT.parent / e["file"]
            if p.exists() and p.suffix.lower() == ".c3d":
                out.append(p)
    return out[:n]


def _plant_sleep(seconds: float) -> None:
    """Make every ``plot_*`` of the report's figures sleep ``seconds`` first (the self-check)."""
    from slippipe.report import figures as F

    def slow(fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            time.sleep(seconds)
            return fn(*a, **k)
        return wrapper

    for name in [n for n in dir(F) if n.startswith("plot_")]:
        setattr(F, name, slow(getattr(F, name)))


def _ingest(sources: list[Path], out: Path) -> tuple[float, list]:
    from slippipe.runner import IngestOptions, ingest_batch

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    res = ingest_batch(sources, out, options=IngestOptions(force=True))
    return time.perf_counter() - t0, [r for r in res if r.status == "ok"]


def _report(files: list[Path], out: Path) -> tuple[float, int]:
    from slippipe.report import build_index, build_trial_report

    try:                            # cold text caches, as in a fresh ``slippipe report`` (not the warm-up's)
        from slippipe.report._agg import clear_text_caches
    except ImportError:             # older code: no caches
        clear_text_caches = None
    if clear_text_caches is not None:
        clear_text_caches()
    try:                            # no kept figures either: the first trial builds each kind, as in a new process
        from slippipe.report.figures import clear_figure_pool
    except ImportError:             # older code: every figure built afresh
        clear_figure_pool = None
    if clear_figure_pool is not None:
        clear_figure_pool()
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    results = [build_trial_report(f, out) for f in files]
    build_index(results, out)
    wall = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return wall, size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the sample trials of raw/ only")
    ap.add_argument("--n-public", type=int, default=20, help="public walking trials added (default 20)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats; the median ratio is judged (default 3)")
    ap.add_argument("--no-validate", action="store_true", help="report the ingested files without /model, /hzd")
    ap.add_argument("--max-ratio", type=float, default=1.5, help="goal: report time / ingest time (default 1.5)")
    ap.add_argument("--max-mb", type=float, default=1.2, help="goal: MB per trial (default 1.2)")
    ap.add_argument("--plant-sleep", type=float, default=0.0, help="self-check: seconds slept per figure")
    args = ap.parse_args(argv)

    import slippipe
    from slippipe.io.paths import find_c3d_files

    print(f"slippipe {slippipe.__version__} from {Path(slippipe.__file__).parent}")
    sources = find_c3d_files([ROOT / "raw"]) + ([] if args.quick else _public_walks(args.n_public))
    tmp = Path(tempfile.mkdtemp(prefix="bench_report_"))
    try:
        # the set reported: ingested once, then validated (untimed)
        _, ok = _ingest(sources, tmp / "validated")
        if not ok:
            print("no trial ingested")
            return 1
        if not args.no_validate:
            subprocess.run([str(Path(sys.executable).parent / "slippipe"), "validate", str(tmp / "validated"),
                            "--no-progress"], check=False, capture_output=True)
        files = sorted((tmp / "validated").rglob("*_trial.h5"))
        print(f"{len(sources)} sources, {len(ok)} ingested, {len(files)} trial files reported"
              + ("" if args.no_validate else " (validated)"))
        from slippipe.report import build_trial_report

        build_trial_report(files[0], tmp / "warm")          # imports and font cache outside the timing
        # (the report's own text caches and kept figures are emptied before each timed report: see _report)
        if args.plant_sleep:
            _plant_sleep(args.plant_sleep)
            print(f"PLANTED: every figure sleeps {args.plant_sleep} s")
        ratios, sizes = [], []
        for k in range(args.repeat):
            t_ing, _ = _ingest(sources, tmp / "ingest")
            t_rep, size = _report(files, tmp / "reports")
            ratios.append(t_rep / t_ing)
            sizes.append(size / len(files) / 1e6)
            print(f"repeat {k + 1}: ingest {t_ing:6.1f} s, report {t_rep:6.1f} s, ratio {ratios[-1]:.2f}, "
                  f"{sizes[-1]:.2f} MB per trial", flush=True)
        ratio, mb = statistics.median(ratios), statistics.median(sizes)
        ok_ratio, ok_mb = ratio <= args.max_ratio, mb <= args.max_mb
        print(f"median report/ingest time: {ratio:.2f} (goal <= {args.max_ratio}) {'ok' if ok_ratio else 'MISSED'}")
        print(f"median MB per trial: {mb:.2f} (goal <= {args.max_mb}) {'ok' if ok_mb else 'MISSED'}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0 if ok_ratio and ok_mb else 1


if __name__ == "__main__":
    sys.exit(main())
