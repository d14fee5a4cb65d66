"""The two-way slip detector against the simulator's truth, over fresh simulated trials (issue 26).

For each trial of the battery (scenario, seed, subject, friction; none of them the committed
trials'), ``slippipe simulate`` writes it, ``slippipe ingest`` processes it, and every truth slide
of at least 1 cm whose onset is inside the capture is matched with the ``/slips`` row (or one of
its stick-slip fragments) of the same foot nearest in onset (within 0.2 s). The table gives, per
scenario and overall: the truth slides, the share found with the right direction, the share with
|signed distance error| <= 1 cm, and the share with the onset within one frame (and two). The slides
after a slip-fall's fall (the collapse into the harness: the truth's ``after_fall``; ``through_fall``, under way at
the failure; ``after_catch``, once the rope is taut) are scored apart: the rows "all before a fall" (slides that
end before the failure) and "all after a fall".

The trial outcome: every trial's ``/outcome`` (``outcome``, ``outcome_source``, ``harness_peak_bw``) against its
truth, as a confusion table (truth scenario / outcome x observed outcome, with the sources) and a count of the
trials that get what their scenario must (:data:`EXPECTED`: a slip-fall is a ``fall`` from its harness, a walk or
a recovered slip is no fall). The reported slides of 1 cm or more with no truth slide near them are listed.
``--json`` prints ``{"slides": [...], "outcomes": [...], "unmatched": [...]}``.

    .venv/bin/python tools/slip_battery.py              # the small default battery (4 trials)
    .venv/bin/python tools/slip_battery.py --n 20       # 20 trials over the four scenarios
    .venv/bin/python tools/slip_battery.py --ingested DIR   # re-score trials simulated and ingested in DIR

Fresh subjects and friction (issue 26): ``--set A`` (24 trials, seeds 2001-2024) and ``--set B``
(13 trials, seeds 3001-3013, disjoint: a detector tuned on A is checked on B) draw each trial's
height (1.55-1.95 m), mass (45-110 kg) and friction (0.02-0.1; the walks have none) from the set's
own generator; ``--set C`` (seeds 4101-4106) and ``--set D`` (4301-4306) are six slip-falls each chosen by hand.
``--simulate-only`` writes the trials to ``WORK/raw`` (a trial already there is reused); ``--processed NAME``
ingests (or, with ``--ingested``, re-scores) ``WORK/NAME`` instead of ``WORK/processed``, so one
simulated battery is scored with two versions of the detector:

    .venv/bin/python tools/slip_battery.py --set A --work /tmp/bat --simulate-only
    .venv/bin/python tools/slip_battery.py --set A --work /tmp/bat --processed proc_new
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("skating", "slip-recovery", "slip-fall", "walk")
#: Friction of the slippery floor per scenario for the battery (other than the committed trials' 0.04).
MU = {"skating": (0.05, 0.045, 0.055), "slip-recovery": (0.05, 0.06, 0.03), "slip-fall": (0.02, 0.03, 0.025),
      "walk": (None,)}


def battery(n: int) -> list[tuple[str, int, str, float | None]]:
    """``n`` trials: (scenario, seed, subject, mu), cycling over the scenarios, seeds from 101."""
    out = []
    for i in range(n):
        sc = SCENARIOS[i % len(SCENARIOS)]
        k = i // len(SCENARIOS)
        mus = MU[sc]
        out.append((sc, 101 + i, f"bat{i:02d}", mus[k % len(mus)]))
    return out


#: The fresh sets: (first seed, trials). Their seeds are disjoint from each other, from battery()'s
#: (101-) and from the committed trials' (1401-1404).
#: The third number: the scenarios cycle over the first that many trials, and skating (a periodic orbit to find
#: first: several minutes a trial) is left out of the cycle after them.
SETS = {"A": (2001, 24, 8), "B": (3001, 10, 10), "C": (4101, 0, 0), "D": (4301, 0, 0)}


#: Trials added to a set by hand: set B's three drawn skating trials (mu 0.084, 0.078, 0.035) have no periodic
#: orbit, so B gets skating trials near the subjects and friction that have one (the committed 1.75 m, 70 kg,
#: 0.05; set A's 1.72 m, 58.2 kg, 0.058): 1.70 m, 65 kg, 0.05 has an unstable orbit (multiplier 10.4).
EXTRA = {"B": [("skating", 3011, "setb10", 0.05, 1.70, 65.0), ("skating", 3012, "setb11", 0.06, 1.74, 58.0),
               ("skating", 3013, "setb12", 0.055, 1.75, 70.0)],
         # set C: six slip-falls chosen by hand over 1.55-1.95 m, 45-110 kg and mu 0.02-0.05, the out-of-sample check
         # of the slides after the harness catch (docs/slips.md)
         "C": [("slip-fall", 4101, "c4101", 0.03, 1.60, 52.0), ("slip-fall", 4102, "c4102", 0.025, 1.85, 98.0),
               ("slip-fall", 4103, "c4103", 0.045, 1.70, 75.0), ("slip-fall", 4104, "c4104", 0.02, 1.95, 108.0),
               ("slip-fall", 4105, "c4105", 0.04, 1.55, 47.0), ("slip-fall", 4106, "c4106", 0.035, 1.78, 64.0)],
         # set D: six more slip-falls, simulated after the landing rule of the harness drags was written (the check
         # of that rule out of sample)
         "D": [("slip-fall", 4301, "d4301", 0.03, 1.66, 58.0), ("slip-fall", 4302, "d4302", 0.02, 1.88, 95.0),
               ("slip-fall", 4303, "d4303", 0.045, 1.57, 47.0), ("slip-fall", 4304, "d4304", 0.035, 1.75, 72.0),
               ("slip-fall", 4305, "d4305", 0.05, 1.93, 108.0), ("slip-fall", 4306, "d4306", 0.025, 1.70, 64.0)]}


def battery_set(name: str) -> list[tuple[str, int, str, float | None, float, float]]:
    """The trials of a fresh set: (scenario, seed, subject, mu, height m, mass kg), cycling the scenarios (skating
    only among the first ``SETS[name][2]``)."""
    seed0, n, n_cycle = SETS[name]
    rng = np.random.default_rng(seed0)
    out = []
    for i in range(n):
        sc = SCENARIOS[i % len(SCENARIOS)] if i < n_cycle else SCENARIOS[1 + (i - n_cycle) % (len(SCENARIOS) - 1)]
        height = round(float(rng.uniform(1.55, 1.95)), 2)
        mass = round(float(rng.uniform(45.0, 110.0)), 1)
        mu = round(float(rng.uniform(0.02, 0.10)), 3)
        out.append((sc, seed0 + i, f"set{name.lower()}{i:02d}", None if sc == "walk" else mu, height, mass))
    return out + list(EXTRA.get(name, ()))


def _text(a):
    return np.array([x.decode() if isinstance(x, bytes) else str(x) for x in a])


def score(h5_path: Path, truth: dict, *, frame_s: float) -> list[dict]:
    """One row per truth slide >= 1 cm in the capture: found, direction, distance error, onset error."""
    import h5py

    with h5py.File(h5_path, "r") as f:
        g = f.get("slips")
        rows = []
        if g is not None and "side" in g and g["side"].shape[0]:
            side = _text(g["side"][()])
            onset = g["onset_s"][()] if "onset_s" in g else g["t_start"][()]
            dist = g["distance_m"][()] if "distance_m" in g else g["distance_xs"][()]
            frags = _text(g["fragments"][()]) if "fragments" in g else np.full(side.size, "[]")
            for i in range(side.size):
                rows.append((side[i], float(onset[i]), float(dist[i])))
                fr = json.loads(frags[i])
                if len(fr) > 1:
                    rows += [(side[i], float(a), float(d)) for a, _, d in fr]
        t_end = truth["capture"]["n_frames"] / truth["capture"]["rate_hz"]
        t_last = t_end - 1.0 / truth["capture"]["rate_hz"]
    # after a fall the joints are only viscous and the body collapses into the harness (the truth file's failure
    # note): no gait; these slides, and a slide under way at the failure, are scored apart. The truth flags them
    # (after_fall, through_fall, after_catch); a truth file written before the flags: the onset after the failure
    fall_s = (truth.get("failure") or {}).get("time_s")
    out = []
    for s in truth["slips"]:
        if not s["in_capture"] or abs(s["distance_m"]) < 0.01 or s["onset_s"] > t_end - 0.05:
            continue
        cands = [r for r in rows if r[0] == s["side"] and abs(r[1] - s["onset_s"]) <= 0.2]
        after = s.get("after_fall", fall_s is not None and s["onset_s"] > fall_s) or s.get("through_fall", False)
        tag = " after catch" if s.get("after_catch") else " through fall" if s.get("through_fall") else \
            " after fall" if after else ""
        rec = {"scenario": truth["scenario"] + tag, "after_fall": bool(after), "side": s["side"],
               "mean_normal_force_bw": s.get("mean_normal_force_bw", np.nan),
               "onset_s": s["onset_s"], "distance_m": s["distance_m"], "peak_velocity_m_s": s["peak_velocity_m_s"],
               "found": False, "direction": False, "distance_ok": False, "onset_1": False, "onset_2": False,
               "distance_error_m": np.nan, "onset_error_s": np.nan,
               # a slide under way when the simulation ends, up to a frame after the capture's last frame: the truth
               # counts that part, which no marker sees (s)
               "unseen_s": max(0.0, s["end_s"] - t_last) if s.get("end_kind") == "end" else 0.0}
        if cands:
            # the nearest in onset; among equally near rows (a slide and its first fragment) the closest in distance
            best = min(cands, key=lambda r: (round(abs(r[1] - s["onset_s"]), 6), abs(r[2] - s["distance_m"])))
            rec["found"] = True
            rec["direction"] = bool(np.sign(best[2]) == np.sign(s["distance_m"]))
            rec["distance_error_m"] = best[2] - s["distance_m"]
            rec["onset_error_s"] = best[1] - s["onset_s"]
            rec["distance_ok"] = rec["direction"] and abs(rec["distance_error_m"]) <= 0.01
            rec["onset_1"] = abs(rec["onset_error_s"]) <= frame_s + 1e-9
            rec["onset_2"] = abs(rec["onset_error_s"]) <= 2 * frame_s + 1e-9
        out.append(rec)
    return out


def unmatched(h5_path: Path, truth: dict) -> list[dict]:
    """The ``/slips`` rows of 1 cm or more with no truth slide of the same foot (any distance) within 0.2 s of
    their onset: slides the detector reports that the simulator did not make."""
    import h5py

    with h5py.File(h5_path, "r") as f:
        g = f.get("slips")
        if g is None or "side" not in g or not g["side"].shape[0]:
            return []
        side, onset, dist = _text(g["side"][()]), g["onset_s"][()], g["distance_m"][()]
    out = []
    for i in range(side.size):
        if abs(dist[i]) < 0.01:
            continue
        if not any(s["side"] == side[i] and abs(s["onset_s"] - onset[i]) <= 0.2 for s in truth["slips"]):
            out.append({"trial": h5_path.name.split("_desc-")[0], "scenario": truth["scenario"], "side": str(side[i]),
                        "onset_s": float(onset[i]), "distance_m": float(dist[i])})
    return out


def table(records: list[dict]) -> str:
    """The per-scenario and overall table."""
    lines = [("scenario                truth>=1cm  found+dir  |d err|<=1cm  onset<=1fr  onset<=2fr  median|d err| mm"
              "  median load BW"), "-" * 120]
    groups = sorted({r["scenario"] for r in records}) + ["all", "all before a fall", "all after a fall"]
    for sc in groups:
        rs = [r for r in records if sc == "all" or r["scenario"] == sc
              or (sc == "all before a fall" and not r["after_fall"]) or (sc == "all after a fall" and r["after_fall"])]
        if not rs:
            continue
        n = len(rs)

        def pct(k):
            return f"{100.0 * sum(bool(r[k]) and r['direction'] for r in rs) / n:6.1f} %"

        err = [abs(r["distance_error_m"]) * 1e3 for r in rs if r["found"] and r["direction"]]
        med = f"{np.median(err):.1f}" if err else "-"
        load = np.array([r.get("mean_normal_force_bw", np.nan) for r in rs], dtype=float)
        load_s = f"{np.nanmedian(load):.3f}" if np.isfinite(load).any() else "-"
        lines.append(f"{sc:<23} {n:>10}  {pct('found'):>9}  {pct('distance_ok'):>12}  {pct('onset_1'):>10}  "
                     f"{pct('onset_2'):>10}  {med:>14}  {load_s:>14}")
    return "\n".join(lines)


#: The outcome each scenario must get (issue 26): a slip-fall is a ``fall`` from its harness; a walk or a recovered
#: slip is never a fall (a walk is ``no slip``; a recovered slip of 1 cm or more ``slip, recovered`` or, under 3 cm,
#: ``no slip``: microslips are not slips); skating (slides of 2-3 cm) is no fall.
EXPECTED = {"walk": ({"no slip"}, None), "slip-recovery": ({"slip, recovered", "no slip"}, None),
            "slip-fall": ({"fall"}, "harness"), "skating": ({"no slip", "slip, recovered"}, None)}
OUTCOMES = ("no slip", "slip, recovered", "fall")


def score_outcome(h5_path: Path, truth: dict) -> dict:
    """The trial's ``/outcome`` against its truth: observed outcome and source, harness peaks, and whether it is
    what the scenario must get (:data:`EXPECTED`)."""
    import h5py

    with h5py.File(h5_path, "r") as f:
        a = dict(f["outcome"].attrs) if "outcome" in f else {}
    txt = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in a.items()}
    obs, src = str(txt.get("outcome", "(none)")), str(txt.get("outcome_source", "(none)"))
    want, want_src = EXPECTED[truth["scenario"]]
    ok = obs in want and (want_src is None or src == want_src)
    harness = truth.get("harness") or {}
    return {"trial": h5_path.name.split("_desc-")[0], "scenario": truth["scenario"], "truth_outcome": truth["outcome"],
            "outcome": obs, "outcome_source": src, "reason": str(txt.get("outcome_reason", "")),
            "harness_peak_bw": float(txt.get("harness_peak_bw", np.nan)),
            "truth_harness_peak_bw": float(harness.get("peak_bw", np.nan)), "ok": bool(ok)}


def outcome_table(rows: list[dict]) -> str:
    """Confusion table: truth scenario / outcome x observed outcome (source), then the wrong trials."""
    lines = [f"{'truth scenario / outcome':<28} {'trials':>6}  " + "  ".join(f"{o:>16}" for o in OUTCOMES)
             + "  sources                     as required", "-" * 124]
    for sc in sorted({r["scenario"] for r in rows}):
        rs = [r for r in rows if r["scenario"] == sc]
        label = f"{sc} / {'/'.join(sorted({r['truth_outcome'] for r in rs}))}"
        cells = "  ".join(f"{sum(r['outcome'] == o for r in rs):>16}" for o in OUTCOMES)
        srcs = ", ".join(f"{k} {sum(r['outcome_source'] == k for r in rs)}"
                         for k in sorted({r["outcome_source"] for r in rs}))
        lines.append(f"{label:<28} {len(rs):>6}  {cells}  {srcs:<27} {sum(r['ok'] for r in rs)}/{len(rs)}")
    bad = [r for r in rows if not r["ok"]]
    lines.append(f"as required: {len(rows) - len(bad)} of {len(rows)} trials")
    lines += [f"  WRONG {r['trial']} ({r['scenario']}): {r['outcome']} from {r['outcome_source']} "
              f"(harness {r['harness_peak_bw']:.3f} BW, truth {r['truth_harness_peak_bw']:.3f} BW): {r['reason']}"
              for r in bad]
    falls = [r for r in rows if r["scenario"] == "slip-fall"]
    if falls:
        err = [abs(r["harness_peak_bw"] - r["truth_harness_peak_bw"]) for r in falls]
        lines.append(f"slip-fall harness peak, observed - truth: at most {max(err):.3f} BW over {len(falls)} trials")
    calm = [r["harness_peak_bw"] for r in rows if r["scenario"] != "slip-fall"]
    if calm:
        lines.append(f"harness peak of the other trials: at most {np.nanmax(calm):.3f} BW (fall above 0.30)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4, help="trials in the battery (default 4: one per scenario)")
    ap.add_argument("--work", type=Path, default=None, help="work folder (default: a temporary one)")
    ap.add_argument("--ingested", type=Path, default=None,
                    help="score the trials already simulated (raw/) and ingested (processed/) in this folder")
    ap.add_argument("--json", action="store_true", help="print the per-slide records as JSON too")
    ap.add_argument("--set", choices=sorted(SETS), default=None,
                    help="a fresh set of trials (subjects, friction drawn per trial) instead of --n")
    ap.add_argument("--simulate-only", action="store_true", help="write the trials to WORK/raw, do not ingest")
    ap.add_argument("--processed", default="processed", help="name of the processed folder in WORK")
    a = ap.parse_args(argv)
    exe = Path(sys.executable).parent / "slippipe"
    work = a.ingested or a.work or Path(tempfile.mkdtemp(prefix="slip_battery_"))
    raw, out = work / "raw", work / a.processed
    trials = battery_set(a.set) if a.set else [t + (None, None) for t in battery(a.n)]
    if a.ingested is None:
        for sc, seed, subj, mu, height, mass in trials:
            refused = work / f"sub-{subj}.refused"
            if any((raw / f"sub-{subj}").rglob("*_truth.json")) or refused.exists():
                continue  # simulated (or refused) already: the same seed gives the same files
            cmd = [str(exe), "simulate", sc, "-o", str(raw), "--seed", str(seed), "--subject", subj]
            if mu is not None:
                cmd += ["--mu", str(mu)]
            if height is not None:
                cmd += ["--height", str(height), "--mass", str(mass)]
            r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if r.returncode:  # the simulator refuses options without a gait (e.g. no periodic orbit): say so, go on
                why = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[-1][:200]
                print(f"{sc} seed {seed} mu {mu} height {height} mass {mass}: not simulated: {why}", file=sys.stderr)
                if a.set:
                    refused.parent.mkdir(parents=True, exist_ok=True)   # the first trial may be the refused one
                    refused.write_text(why + "\n")
    if a.simulate_only:
        return 0
    if a.ingested is None:
        subprocess.run([str(exe), "ingest", str(raw), "-o", str(out), "--no-progress"], check=True,
                       stdout=subprocess.DEVNULL)
    records, outcomes, extra = [], [], []
    for t in sorted(raw.rglob("*_truth.json")):
        truth = json.loads(t.read_text())
        stem = t.name.replace("_truth.json", "")
        h5 = next(out.rglob(f"{stem}_desc-slippipe_trial.h5"), None)
        if h5 is None:
            print(f"{stem}: not ingested", file=sys.stderr)
            continue
        records += score(h5, truth, frame_s=1.0 / truth["capture"]["rate_hz"])
        outcomes.append(score_outcome(h5, truth))
        extra += unmatched(h5, truth)
    print(f"{len(list(raw.rglob('*_truth.json')))} trials in {work}")
    print(table(records))
    late = [r for r in records if r["found"] and not r["distance_ok"] and r["unseen_s"] > 0]
    if late:
        ms = [1000 * r["unseen_s"] for r in late]
        print(f"of the distances off by more than 1 cm, {len(late)} are slides under way when the simulation ends, "
              f"{min(ms):.0f}-{max(ms):.0f} ms after the last frame (the truth counts that part; errors "
              f"{100 * min(r['distance_error_m'] for r in late):+.1f} to "
              f"{100 * max(r['distance_error_m'] for r in late):+.1f} cm)")
    print(f"reported slides >= 1 cm with no truth slide of the foot within 0.2 s: {len(extra)}")
    for r in extra:
        print(f"  {r['trial']} ({r['scenario']}) {r['side']} at {r['onset_s']:.2f} s: {100 * r['distance_m']:+.1f} cm")
    print()
    print(outcome_table(outcomes))
    if a.json:
        print(json.dumps({"slides": records, "outcomes": outcomes, "unmatched": extra}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
