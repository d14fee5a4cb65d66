"""Report speed: time per trial and for a 40-trial dataset, beside the ingest time of the same trials.

1. Every walking trial of the public set (``trial_kind`` gait/walk in ``manifest.json``), and the
   repository's sample trials (with shoe logs), are ingested into a temporary folder; the ingest
   time of each is kept.
2. ``build_trial_report`` (HTML, every figure the file allows, PNG + SVG of each) is timed on each
   trial file, wall and CPU time, then ``build_index`` on the whole set. A 40-trial dataset is
   made of those trials (cycled when the set has fewer than 40); its total time is reported.
   Goal: under 2 s per trial.
3. A CPU calibration (``sum(range(10**7))``, about 0.12 s on an idle 2020s laptop core) is printed
   so that times from a loaded or slow machine can be compared.

Run: ``python benchmarks/bench_report.py [--n 40] [--quick]`` (``--quick``: the sample trials only).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = ROOT.parent / "shared" / "data" / "public"


def _calibration() -> float:
    t0 = time.process_time()
    sum(range(10 ** 7))
    return time.process_time() - t0


def _walking_c3d() -> list[Path]:
    m = PUBLIC / "manifest.json"
    if not m.exists():
        return []
    out = []
    for e in json.loads(m.read_text()):
        kind = str(e.get("trial_kind", "")).lower()
        if any(k in kind for k in ("gait", "walk", "slip")) and "static" not in kind:
            p = ROOT.parent / e["file"]
            if p.exists() and p.suffix.lower() == ".c3d":
                out.append(p)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="trials in the dataset run (default 40)")
    ap.add_argument("--quick", action="store_true", help="sample trials only")
    args = ap.parse_args(argv)

    from slippipe.io.paths import find_c3d_files
    from slippipe.report import build_index, build_trial_report
    from slippipe.runner import IngestOptions, ingest_batch

    print(f"CPU calibration: sum(range(1e7)) = {_calibration():.3f} s CPU (idle laptop core: ~0.12 s)")
    sources = find_c3d_files([ROOT / "raw"]) + ([] if args.quick else _walking_c3d())
    tmp = Path(tempfile.mkdtemp(prefix="bench_report_"))
    try:
        t0 = time.perf_counter()
        res = ingest_batch(sources, tmp / "processed", options=IngestOptions(force=True))
        ingest_wall = time.perf_counter() - t0
        ok = [r for r in res if r.status == "ok"]
        print(f"ingest: {len(ok)} of {len(res)} trials ok, {ingest_wall:.1f} s wall "
              f"(median {statistics.median([r.seconds for r in ok]):.2f} s per trial)")
        if not ok:
            return 1
        # warm-up (imports, font cache) outside the timing
        build_trial_report(ok[0].output, tmp / "warm")

        rows = []
        print(f"\n{'trial':44s} {'ingest s':>9s} {'report s':>9s} {'cpu s':>7s} {'figures':>7s}")
        for r in ok:
            c0, w0 = time.process_time(), time.perf_counter()
            rep = build_trial_report(r.output, tmp / "reports")
            w, c = time.perf_counter() - w0, time.process_time() - c0
            rows.append((r.trial_id, r.seconds, w, c, len(rep.figures)))
            print(f"{r.trial_id[:44]:44s} {r.seconds:9.2f} {w:9.2f} {c:7.2f} {len(rep.figures):7d}")
        med_ing = statistics.median(x[1] for x in rows)
        med_rep = statistics.median(x[2] for x in rows)
        print(f"\nper trial (median): ingest {med_ing:.2f} s, report {med_rep:.2f} s "
              f"(CPU {statistics.median(x[3] for x in rows):.2f} s); goal < 2 s")

        # the dataset: n trials (cycled), each its own page, then the index
        n = max(1, args.n)
        files = [ok[i % len(ok)].output for i in range(n)]
        out = tmp / "dataset"
        results = []
        w0, c0 = time.perf_counter(), time.process_time()
        for i, f in enumerate(files):
            sub = out if i < len(ok) else out / f"copy{i // len(ok)}"   # cycled trials in their own folder
            results.append(build_trial_report(f, sub))
        t_pages = time.perf_counter() - w0
        w1 = time.perf_counter()
        build_index(results, out)
        t_index = time.perf_counter() - w1
        cpu = time.process_time() - c0
        ing_total = sum(ok[i % len(ok)].seconds for i in range(n))
        print(f"dataset of {n} trials: pages {t_pages:.1f} s + index {t_index:.2f} s "
              f"= {t_pages + t_index:.1f} s wall ({(t_pages + t_index) / n:.2f} s per trial, CPU {cpu:.1f} s); "
              f"ingest of the same trials {ing_total:.1f} s")
        print(f"CPU calibration at the end: {_calibration():.3f} s")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
