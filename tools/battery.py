"""Battery of fresh simulated slips: generate -> ingest -> validate (+ hzd) -> table (issue 25).

Each trial is ``slippipe simulate <scenario> --seed N`` (its truth JSON states the outcome), ingested and
validated with the defaults (the hzd stage runs after validate). The table gives, over the battery:

- validate: status ``ok`` share, completion (``completed_fraction``, minimum over phases) and the failures
  of the double-stance slip S4;
- the momentum balance of every recorded double stance: ``xi2_exit_error`` of ``/model/phases``, the model's
  ``xi2`` at the phase's last frame against the recording's (each double stance starts from its recorded
  state), with the source of its contact forces (``force_source``: measured or assumed);
- the HZD stage: the recovery verdict (``/hzd`` attr ``recovery``: success/failure, or none) against the
  truth's (``hzd_verdict``: recovered/fell), as a confusion table, and the periodic verdict.

Usage::

    .venv/bin/python tools/battery.py --n 4 -o /tmp/battery            # a few minutes per trial on a busy machine
    .venv/bin/python tools/battery.py --n 20 --seed0 100 -o /tmp/bat20 --json /tmp/bat20.json
    .venv/bin/python tools/battery.py -o /tmp/bat20 --reuse              # re-validate the trials already there
    .venv/bin/python tools/battery.py -o /tmp/bat20 --table-only         # the table of the files as they are

``--table-only`` runs nothing: it tabulates the trial files in OUT as they are, e.g. after the hzd stage alone
was re-run on them with other options
(``tools/ds_balance.py OUT/processed --rerun-hzd --option "ds_squeeze=trailing load"``).
Steady walks (truth ``hzd_verdict`` "stable") are counted by their periodic verdict: an admissible, stable fixed
point ("stable") or not.

Options for another floor or subject go to the simulator through ``--heights``, ``--masses``, ``--mu``
(cycled over the trials). The subject label of trial ``seed`` is ``b<seed>``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SLIPPIPE = [sys.executable, "-m", "slippipe.cli"] if not (ROOT / ".venv/bin/slippipe").exists() \
    else [str(ROOT / ".venv/bin/slippipe")]

#: The truth's verdict word -> the hzd stage's recovery word.
TRUTH_TO_HZD = {"recovered": "success", "fell": "failure", "fall": "failure", "failed": "failure"}


def _run(cmd, log, cwd=None):
    t0 = time.time()
    # run outside the repository: with the working directory on sys.path a --validate-cmd with another tree's
    # PYTHONPATH would still import this tree's slippipe
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=cwd)
    log.write(f"$ {' '.join(map(str, cmd))}  ({time.time() - t0:.0f} s, exit {r.returncode})\n{r.stdout[-4000:]}"
              f"{r.stderr[-4000:]}\n")
    log.flush()
    return r


def trial_plan(n, *, seed0, scenarios, heights, masses, mus):
    """The battery's trials: ``(subject, scenario, seed, options)`` cycled over the lists."""
    plan = []
    for i in range(n):
        opts = {}
        if heights:
            opts["--height"] = heights[i % len(heights)]
        if masses:
            opts["--mass"] = masses[i % len(masses)]
        if mus:
            opts["--mu"] = mus[i % len(mus)]
        plan.append((f"b{seed0 + i}", scenarios[i % len(scenarios)], seed0 + i, opts))
    return plan


def summarize_trial(h5: Path, truth: Path | None) -> dict:
    """The battery's numbers of one validated trial file (and its truth JSON)."""
    from slippipe.io.hdf5 import read_group

    row = {"trial": h5.name.split("_desc-")[0], "status": "not validated", "completed_fraction": float("nan"),
           "failure": "", "s4": [], "ds": [], "hzd_recovery": "", "hzd_verdict": "", "hzd_reason": "",
           "truth": "", "truth_outcome": ""}
    if truth is not None and truth.exists():
        t = json.loads(truth.read_text())
        row["truth"] = str(t.get("hzd_verdict", ""))
        row["truth_outcome"] = str(t.get("outcome", ""))
        row["height_m"] = t.get("options", {}).get("height_m")
        row["mu_floor"] = t.get("options", {}).get("mu")
    try:
        model = read_group(h5, "/model")
    except Exception as exc:  # noqa: BLE001 -- a trial that validate refused: say so in the table
        row["failure"] = f"no /model ({exc})"
        return row
    row["status"] = str(model.attrs.get("status", ""))
    met = model["metrics"].attrs
    row["completed_fraction"] = float(met.get("completed_fraction", float("nan")))
    row["failure"] = str(met.get("failure", ""))
    ph = model["phases"]
    col = {k: np.asarray(ph[k].data) for k in ph.items}
    row["ended_with_recording"] = sorted({str(x) for x in col["status"]} & {"fell", "caught", "unmodelled"})
    for k in range(col["name"].size):
        kind = str(col["kind"][k])
        if kind not in ("S2", "S4"):
            continue
        d = {"name": str(col["name"][k]), "kind": kind, "status": str(col["status"][k]),
             "completed": float(col["completed_fraction"][k]), "failure": str(col["failure"][k]),
             "xi2_exit_error": float(col["xi2_exit_error"][k]) if "xi2_exit_error" in col else float("nan"),
             "xi2_change_rec": float(col["xi2_change_rec"][k]) if "xi2_change_rec" in col else float("nan"),
             "force_source": str(col["force_source"][k]) if "force_source" in col else ""}
        row["ds"].append(d)
        if kind == "S4":
            row["s4"].append(d)
    try:
        hzd = read_group(h5, "/hzd")
        row["hzd_recovery"] = str(hzd.attrs.get("recovery", "") or "")
        row["hzd_verdict"] = str(hzd.attrs.get("verdict", ""))
        row["hzd_reason"] = str(hzd.attrs.get("verdict_reason", hzd.attrs.get("message", "")))[:300]
    except Exception:  # noqa: BLE001
        row["hzd_verdict"] = "no /hzd"
    return row


def table(rows) -> str:
    """Markdown summary of a battery."""
    n = len(rows)
    ok = sum(r["status"] == "ok" for r in rows)
    comp = [r["completed_fraction"] for r in rows if np.isfinite(r["completed_fraction"])]
    s4 = [d for r in rows for d in r["s4"]]
    s4_ok = sum(d["status"] == "ok" for d in s4)
    s4_with = sum(d["status"] in ("fell", "caught", "unmodelled") for d in s4)  # ended with the recording: a fall,
    # the catch or a slide the model does not have
    cut = {w: sum(r["status"] == "ok" and w in r.get("ended_with_recording", ()) for r in rows)
           for w in ("fell", "caught", "unmodelled")}
    gave = sum(r["hzd_recovery"] in ("success", "failure") for r in rows)
    right = sum(r["hzd_recovery"] == TRUTH_TO_HZD.get(r["truth"], "?") for r in rows)
    walks = [r for r in rows if r["truth"] == "stable"]
    words = sorted({r["hzd_verdict"] for r in walks})
    lines = [f"trials: {n}", f"validate ok: {ok}/{n} ({100 * ok / max(n, 1):.0f} %); of them, a phase's comparison "
             f"ended with the recording's fall on {cut['fell']}, at the harness catch on {cut['caught']}, at a slide "
             f"the model does not have on {cut['unmodelled']}",
             f"completion (min over phases): median {np.median(comp) if comp else float('nan'):.2f}, "
             f"min {min(comp) if comp else float('nan'):.2f}",
             f"S4 phases ok: {s4_ok}/{len(s4)}" + (f" (+ {s4_with} fell, caught or at an unmodelled slide with the recording)" if s4_with else ""),
             f"HZD recovery verdict given: {gave}/{n} ({100 * gave / max(n, 1):.0f} %); truth's verdict: {right}/{n} "
             f"({100 * right / max(n, 1):.0f} %), wrong {gave - right}"]
    if walks:
        stable = sum(r["hzd_verdict"] == "stable" for r in walks)
        counts = ", ".join(f"{w or 'none'} {sum(r['hzd_verdict'] == w for r in walks)}" for w in words)
        lines.append(f"steady walks (truth: stable): periodic verdict stable {stable}/{len(walks)} ({counts})")
    lines.append("")
    truths = sorted({r["truth"] for r in rows})
    verdicts = ["success", "failure", ""]
    lines.append("| truth \\ hzd recovery | " + " | ".join(v or "none" for v in verdicts) + " |")
    lines.append("|---" * (len(verdicts) + 1) + "|")
    for t in truths:
        lines.append(f"| {t or '?'} | " + " | ".join(str(sum(r["truth"] == t and r["hzd_recovery"] == v
                                                             for r in rows)) for v in verdicts) + " |")
    lines.append("")
    for kind in ("S2", "S4"):
        for src in ("measured", "assumed"):
            e = [abs(d["xi2_exit_error"]) for r in rows for d in r["ds"]
                 if d["kind"] == kind and d["force_source"].startswith(src) and np.isfinite(d["xi2_exit_error"])]
            if e:
                lines.append(f"xi2 exit error {kind} ({src} forces): n {len(e)}, median {100 * np.median(e):.2f} %, "
                             f"90th pct {100 * np.percentile(e, 90):.2f} %, max {100 * max(e):.2f} %, "
                             f"within 2 %: {sum(v <= 0.02 for v in e)}/{len(e)}")
    lines.append("")
    lines.append("| trial | truth | status | completion | S4 | hzd recovery | periodic verdict | xi2 exit errors % |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for r in rows:
        s4txt = "; ".join(f"{d['status']} {d['completed']:.0%}" + (f" ({d['failure'][:60]})" if d["failure"] else "")
                          for d in r["s4"]) or "-"
        xe = " ".join(f"{d['kind']}:{100 * d['xi2_exit_error']:+.1f}" for d in r["ds"]
                      if np.isfinite(d["xi2_exit_error"]))
        lines.append(f"| {r['trial']} | {r['truth']} | {r['status']} | {r['completed_fraction']:.2f} | {s4txt} | "
                     f"{r['hzd_recovery'] or 'none'} | {r['hzd_verdict']} | {xe} |")
    return "\n".join(lines)


def rates(rows) -> dict:
    """The done-when rates of issue 25 over a battery."""
    n = max(len(rows), 1)
    walks = [r for r in rows if r["truth"] == "stable"]
    e = [abs(d["xi2_exit_error"]) for r in rows for d in r["ds"] if np.isfinite(d["xi2_exit_error"])]
    return {"n": len(rows), "validate_ok": sum(r["status"] == "ok" for r in rows) / n,
            # ok with every phase compared to its end (no comparison cut at a slide the model does not have)
            "validate_ok_to_end": sum(r["status"] == "ok" and "unmodelled" not in r.get("ended_with_recording", ())
                                      for r in rows) / n,
            "recovery_verdict": sum(r["hzd_recovery"] in ("success", "failure") for r in rows) / n,
            "truth_verdict": sum(r["hzd_recovery"] == TRUTH_TO_HZD.get(r["truth"], "?") for r in rows) / n,
            "wrong": sum(r["hzd_recovery"] in ("success", "failure")
                         and r["hzd_recovery"] != TRUTH_TO_HZD.get(r["truth"], "?") for r in rows),
            "xi2_within_2pct": (sum(v <= 0.02 for v in e) / len(e)) if e else float("nan"),
            "walks_stable": (sum(r["hzd_verdict"] == "stable" for r in walks) / len(walks)) if walks else float("nan")}


def run_battery(out: Path, plan, *, reuse: bool = False, validate_args=(), log=None, validate_cmd=None,
                table_only: bool = False) -> list:
    """Generate (unless ``reuse``), ingest, validate (none of them with ``table_only``); return the per-trial rows."""
    out = Path(out).resolve()
    if log is None and not table_only:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "battery.log", "a") as own:   # closed when the battery has run (a ResourceWarning before)
            return run_battery(out, plan, reuse=reuse, validate_args=validate_args, log=own,
                               validate_cmd=validate_cmd, table_only=table_only)
    raw, proc = out / "raw", out / "processed"
    if not reuse and not table_only:
        for subject, scenario, seed, opts in plan:
            if (raw / f"sub-{subject}").exists():
                continue
            extra = [x for k, v in opts.items() for x in (k, v)]
            _run(SLIPPIPE + ["simulate", scenario, "-o", raw, "--subject", subject, "--seed", seed, *extra], log)
        _run(SLIPPIPE + ["ingest", raw, "-o", proc], log)
    if not table_only:
        _run((validate_cmd or SLIPPIPE) + ["validate", proc, "--force", "--no-progress", *validate_args], log, cwd=out)
    rows = []
    subjects = [subject for subject, _, _, _ in plan]
    if (reuse or table_only) and not any((proc / f"sub-{s}").exists() for s in subjects):
        # --reuse without the plan the trials were made with: every trial already in OUT
        subjects = sorted(d.name[4:] for d in proc.glob("sub-*") if d.is_dir())
    for subject in subjects:
        for h5 in sorted(proc.glob(f"sub-{subject}/**/*_desc-slippipe_trial.h5")):
            truth = next(iter(sorted(raw.glob(f"sub-{subject}/**/*{h5.name.split('_desc-')[0]}*_truth.json"))), None)
            if truth is None:
                truth = next(iter(sorted(raw.glob(f"sub-{subject}/**/*_truth.json"))), None)
            rows.append(summarize_trial(h5, truth))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, required=True, help="working folder (raw/, processed/, battery.log)")
    ap.add_argument("--n", type=int, default=4, help="number of trials (default 4: a few minutes each)")
    ap.add_argument("--seed0", type=int, default=100, help="first seed (trial i has seed seed0 + i)")
    ap.add_argument("--scenarios", default="slip-recovery,slip-fall", help="cycled: comma-separated scenarios")
    ap.add_argument("--heights", default="", help="cycled body heights, m (comma-separated; default the simulator's)")
    ap.add_argument("--masses", default="", help="cycled body masses, kg")
    ap.add_argument("--mu", default="", help="cycled friction coefficients of the slippery floor")
    ap.add_argument("--reuse", action="store_true", help="validate the trials already in OUT without generating "
                    "(the table: the plan's trials, or every trial in OUT when none of the plan's is there)")
    ap.add_argument("--table-only", action="store_true", help="run nothing: the table of the trial files in OUT as "
                    "they are (e.g. after re-running the hzd stage on them with other options)")
    ap.add_argument("--validate-args", default="", help="extra options of slippipe validate (one string)")
    ap.add_argument("--validate-cmd", default="", help="command that runs slippipe for the validate step (e.g. an "
                    "older tree: 'env PYTHONPATH=/tmp/base .venv/bin/python -m slippipe.cli'); default this tree's")
    ap.add_argument("--json", type=Path, help="write the rows and rates here")
    a = ap.parse_args(argv)
    out = a.out
    out.mkdir(parents=True, exist_ok=True)

    def floats(text):
        return [float(x) for x in text.split(",") if x.strip()]

    plan = trial_plan(a.n, seed0=a.seed0, scenarios=[s for s in a.scenarios.split(",") if s],
                      heights=floats(a.heights), masses=floats(a.masses), mus=floats(a.mu))
    t0 = time.time()
    rows = run_battery(out, plan, reuse=a.reuse, validate_args=a.validate_args.split(),
                       validate_cmd=a.validate_cmd.split() or None, table_only=a.table_only)
    print(table(rows))
    r = rates(rows)
    print("\nrates: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) and math.isfinite(v) else f"{k} {v}"
                                  for k, v in r.items()) + f"  ({time.time() - t0:.0f} s)")
    if a.json:
        a.json.write_text(json.dumps({"rows": rows, "rates": r}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
