"""The two-way slip detector against the simulator's truth, over fresh simulated trials (issue 26).

For each trial of the battery (scenario, seed, subject, friction; none of them the committed
trials'), ``slippipe simulate`` writes it, ``slippipe ingest`` processes it, and every truth slide
of at least 1 cm whose onset is inside the capture is matched with the ``/slips`` row (or one of
its stick-slip fragments) of the same foot nearest in onset (within 0.2 s). The table gives, per
scenario and overall: the truth slides, the share found with the right direction, the share with
|signed distance error| <= 1 cm, and the share with the onset within one frame (and two). The slides
after a slip-fall's fall (the collapse into the harness) are scored apart, and the last row leaves them out.

    .venv/bin/python tools/slip_battery.py              # the small default battery (4 trials)
    .venv/bin/python tools/slip_battery.py --n 20       # 20 trials over the four scenarios
    .venv/bin/python tools/slip_battery.py --ingested DIR   # re-score trials simulated and ingested in DIR

Fresh subjects and friction (issue 26): ``--set A`` (24 trials, seeds 2001-2024) and ``--set B``
(13 trials, seeds 3001-3013, disjoint: a detector tuned on A is checked on B) draw each trial's
height (1.55-1.95 m), mass (45-110 kg) and friction (0.02-0.1; the walks have none) from the set's
own generator. ``--simulate-only`` writes the trials to ``WORK/raw`` (a trial already there is reused); ``--processed NAME``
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
SETS = {"A": (2001, 24, 8), "B": (3001, 10, 10)}


#: Trials added to a set by hand: set B's three drawn skating trials (mu 0.084, 0.078, 0.035) have no periodic
#: orbit, so B gets skating trials near the subjects and friction that have one (the committed 1.75 m, 70 kg,
#: 0.05; set A's 1.72 m, 58.2 kg, 0.058): 1.70 m, 65 kg, 0.05 has an unstable orbit (multiplier 10.4).
EXTRA = {"B": [("skating", 3011, "setb10", 0.05, 1.70, 65.0), ("skating", 3012, "setb11", 0.06, 1.74, 58.0),
               ("skating", 3013, "setb12", 0.055, 1.75, 70.0)]}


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
    # after a fall the joints are only viscous and the body collapses into the harness (the truth file's failure
    # note): its feet's contacts chatter (strikes and offs 0.01-30 ms apart, slip speeds up to 47 m/s), which is no
    # gait; these slides are scored apart
    fall_s = (truth.get("failure") or {}).get("time_s")
    out = []
    for s in truth["slips"]:
        if not s["in_capture"] or abs(s["distance_m"]) < 0.01 or s["onset_s"] > t_end - 0.05:
            continue
        cands = [r for r in rows if r[0] == s["side"] and abs(r[1] - s["onset_s"]) <= 0.2]
        after = fall_s is not None and s["onset_s"] > fall_s
        rec = {"scenario": truth["scenario"] + (" after fall" if after else ""), "side": s["side"], "onset_s": s["onset_s"], "distance_m": s["distance_m"],
               "found": False, "direction": False, "distance_ok": False, "onset_1": False, "onset_2": False,
               "distance_error_m": np.nan, "onset_error_s": np.nan}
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


def table(records: list[dict]) -> str:
    """The per-scenario and overall table."""
    lines = ["scenario              truth>=1cm  found+dir  |d err|<=1cm  onset<=1fr  onset<=2fr  median|d err| mm",
             "-" * 102]
    groups = sorted({r["scenario"] for r in records}) + ["all", "all before a fall"]
    for sc in groups:
        rs = [r for r in records if sc == "all" or r["scenario"] == sc
              or (sc == "all before a fall" and not r["scenario"].endswith("after fall"))]
        if not rs:
            continue
        n = len(rs)

        def pct(k):
            return f"{100.0 * sum(bool(r[k]) and r['direction'] for r in rs) / n:6.1f} %"

        err = [abs(r["distance_error_m"]) * 1e3 for r in rs if r["found"] and r["direction"]]
        med = f"{np.median(err):.1f}" if err else "-"
        lines.append(f"{sc:<21} {n:>10}  {pct('found'):>9}  {pct('distance_ok'):>12}  {pct('onset_1'):>10}  "
                     f"{pct('onset_2'):>10}  {med:>8}")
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
                    refused.write_text(why + "\n")
    if a.simulate_only:
        return 0
    if a.ingested is None:
        subprocess.run([str(exe), "ingest", str(raw), "-o", str(out), "--no-progress"], check=True,
                       stdout=subprocess.DEVNULL)
    records = []
    for t in sorted(raw.rglob("*_truth.json")):
        truth = json.loads(t.read_text())
        stem = t.name.replace("_truth.json", "")
        h5 = next(out.rglob(f"{stem}_desc-slippipe_trial.h5"), None)
        if h5 is None:
            print(f"{stem}: not ingested", file=sys.stderr)
            continue
        records += score(h5, truth, frame_s=1.0 / truth["capture"]["rate_hz"])
    print(f"{len(list(raw.rglob('*_truth.json')))} trials in {work}")
    print(table(records))
    if a.json:
        print(json.dumps(records, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
