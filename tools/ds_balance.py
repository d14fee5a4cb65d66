#!/usr/bin/env python
"""Where the map through the double stance keeps or loses xi2, per part of the step, against the recording and the truth.

Usage (from the repository root, on validated trial files of simulated walks)::

    .venv/bin/python tools/ds_balance.py PROCESSED_DIR [--raw RAW_DIR] [--all-steps] [--law FIELD=VALUE ...] \
        [--fit refit|validate]
    .venv/bin/python tools/ds_balance.py PROCESSED_DIR --rerun-hzd [--option FIELD=VALUE ...] [--jobs N]

``--rerun-hzd`` replaces ``/hzd`` of every trial file under PROCESSED_DIR (the hzd stage alone, its defaults
changed by ``--option``, e.g. ``--option "ds_squeeze=trailing load"``); tabulate the
files against their truth afterwards with ``tools/battery.py -o DIR --table-only``.

For the step the hzd stage analyses (the first single stance with a double stance recorded before it; every
recorded step with ``--all-steps``) the map's three parts are run from the RECORDED ``xi2-`` (the measured
portrait at the last frame of the single stance, about its stance contact), and the share of ``xi2`` each keeps
is printed:

- strike: ``xi2+ / xi2-`` of the heel-strike impact (4 rows, both feet stick);
- ds: ``xi2_exit / xi2+`` of the closed-loop double stance (``slippipe.hzd.double_stance``);
- ss: ``xi2-' / xi2_exit`` of the single stance (closed form).

The recording's shares come from validate's ``/model/phases`` (``xi2_start_rec``, ``xi2_end_rec`` of the double
stance: the S2 start's momentum line and the fitted exit) and the measured portrait at the single stance's last
frame; the truth's from the truth JSON found under ``--raw`` (``frames/q_rad`` differentiated inside each contact
mode, ``xi2 = D[0, :7](q) qdot`` with the truth's model parameters, extrapolated to the strike and toe-off events).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from slippipe import model as _m  # noqa: E402
from slippipe.hzd.analysis import ended_at_touchdown  # noqa: E402
from slippipe.hzd.construction import positions_invariant, regular_gaits  # noqa: E402
from slippipe.hzd.double_stance import _q9, _strike, double_stance_step, single_stance_from  # noqa: E402
from slippipe.hzd.gait import HzdError  # noqa: E402
from slippipe.hzd.nonslip import NonslipZeroDynamics  # noqa: E402
from slippipe.hzd.trial_model import (double_stance_before, double_stance_law, gaits_from_model,  # noqa: E402
                                      measured_portrait, trial_params)
from slippipe.io.trialfile import open_trial  # noqa: E402
from slippipe.model import BipedParams  # noqa: E402


def truth_xi2(truth: dict):
    """Per contact segment of the truth: ``(t0, t1, mode, xi2 at t0, xi2 at t1)`` extrapolated to the segment's ends.

    Segments are runs of frames with the same mode and stance side; their ends are the truth's events (foot_strike
    starts an S2, foot_off an S1), found as the nearest event within one frame before the first frame.
    """
    p = BipedParams.from_dict(truth["model_parameters"])
    fr = truth["frames"]
    t = np.asarray(fr["time_s"], float)
    q = np.asarray(fr["q_rad"], float)
    key = [f"{m}/{s}" for m, s in zip(fr["mode"], fr["stance_side"])]
    ev = sorted(e["time_s"] for e in truth["events"] if e["kind"] in ("foot_strike", "foot_off"))
    cut = [0] + [i for i in range(1, t.size) if key[i] != key[i - 1]] + [t.size]
    segs = []
    for a, b in zip(cut[:-1], cut[1:]):
        if b - a < 4:
            continue
        qd = np.gradient(q[a:b], t[a:b], axis=0, edge_order=2)
        xi = np.array([_m.mass_matrix(_q9(qq), p)[0, :7] @ v for qq, v in zip(q[a:b], qd)])
        t_lo = max([e for e in ev if t[a] - 0.0101 < e <= t[a] + 1e-9], default=t[a])
        t_hi = min([e for e in ev if t[b - 1] - 1e-9 <= e < t[b - 1] + 0.0101], default=t[b - 1])
        x0 = xi[0] + (xi[1] - xi[0]) / (t[a + 1] - t[a]) * (t_lo - t[a])
        x1 = xi[-1] + (xi[-1] - xi[-2]) / (t[b - 1] - t[b - 2]) * (t_hi - t[b - 1])
        segs.append((t_lo, t_hi, fr["mode"][a], float(x0), float(x1)))
    return segs


def _col(ph, name):
    v = np.asarray(ph[name].data)
    return [x.decode() if isinstance(x, bytes) else x for x in v] if v.dtype.kind in "SO" else v.astype(float)


def map_parts(gait, ds, p, law, xi2m: float):
    """The map's shares from ``xi2-`` (kg*m^2/s): ``(strike, ds, ss, xi2-', step)``."""
    zd = NonslipZeroDynamics(gait, p)
    q9m = _q9(gait.q(gait.theta_minus))
    w = _q9(gait.dq(gait.theta_minus))
    qd9 = w * (xi2m / zd.I_minus)
    imp, _ = _strike(q9m, qd9, p, mu_s=law.mu_s)
    xp = float(_m.mass_matrix(imp.q_plus, p)[0, :7] @ imp.qdot_plus[:7])
    st = double_stance_step(q9m, qd9, ds, p, law=law)
    done, _, _, nxt = single_stance_from(zd, st)
    return xp / xi2m, st.xi2_exit / xp, (nxt / st.xi2_exit if done else np.nan), nxt, st


def trial_rows(path: Path, raw: Path | None, all_steps: bool, law_changes: dict, fit: str = "refit"):
    """One row per analysed step of a trial file; ``fit`` "refit" (the order-9 re-fit) or "validate" (as fitted)."""
    with open_trial(path) as tr:
        model = tr.group("model")
        coords = tr.group("coordinates")
    p = trial_params(model)
    cons = model["constraints"]
    law = double_stance_law(dict(model["params"].attrs)).replace(**{"use_forces": False, **law_changes})
    ph = model["phases"]
    names, t0s, t1s = _col(ph, "name"), _col(ph, "t_start_recorded"), _col(ph, "t_end_recorded")
    xs0, xs1 = _col(ph, "xi2_start_rec"), _col(ph, "xi2_end_rec")
    meas = measured_portrait(coords, p, [])
    tc = np.asarray(coords["time"].data, float)
    truth = None
    if raw is not None:
        sub = path.name.split("_")[0]
        js = sorted(raw.glob(f"{sub}/**/*_truth.json"))
        truth = truth_xi2(json.load(open(js[0]))) if js else None
    rows = []
    gaits = gaits_from_model(cons)
    for name, mode, gait in (regular_gaits(gaits, p, []) if fit == "refit" else gaits):
        if mode != "S1" or name not in names:
            continue
        ds = double_stance_before(cons, name, [])
        if ds is None:
            continue
        k = names.index(name)
        try:
            g = ended_at_touchdown(gait, p, [])
            g, _ = positions_invariant(g, ds.exit_state[0])
            NonslipZeroDynamics(g, p)
        except HzdError as e:  # no heel strike to map, or singular zero dynamics: say so in the summary
            rows.append({"trial": path.name.split("_")[0], "step": name, "ds": ds.name, "error": str(e)})
            continue
        i_end = int(np.nonzero(tc <= t1s[k] + 1e-9)[0][-1]) - 1  # last frame of the single stance
        xm = float(meas["xi2"][i_end])
        i_next = names.index(name) + 1
        rec_strike = xs0[i_next] / xm if i_next < len(names) and np.isfinite(xs0[i_next]) else np.nan
        rec = (rec_strike, xs1[k - 1] / xs0[k - 1], xm / xs1[k - 1])
        tru = (np.nan,) * 3
        if truth:
            s2 = min(truth, key=lambda s: abs(s[0] - t0s[k - 1]))
            s1 = min(truth, key=lambda s: abs(s[0] - t0s[k]))
            nx = min(truth, key=lambda s: abs(s[0] - t1s[k]))
            if s2[2] == "S2" and s1[2] == "S1" and nx[2] == "S2":
                tru = (nx[3] / s1[4], s2[4] / s2[3], s1[4] / s1[3])
        sk, dk, ssk, nxt, st = map_parts(g, ds, p, law, xm)
        rows.append({"trial": path.name.split("_")[0], "step": name, "ds": ds.name, "xi2m": xm,
                     "map": (sk, dk, ssk), "rec": rec, "truth": tru, "step_ratio": nxt / xm,
                     "valid": st.valid, "fn_trail_min": float(st.fn_min[0])})
        if not all_steps:
            break
    return rows


def rerun_hzd(processed: Path, options: dict | None = None, jobs: int = 1) -> int:
    """The hzd stage alone (its defaults changed by ``options``, replacing ``/hzd``) on every trial file under
    ``processed``; prints each trial's periodic verdict, step time against the recorded and recovery verdict."""
    import h5py

    from slippipe.runner import apply_batch
    from slippipe.stages.hzd import HzdParams

    files = sorted(processed.rglob("*_trial.h5"))
    params = {"hzd": HzdParams(**(options or {}))}
    for path, r in zip(files, apply_batch(files, ["hzd"], force=True, params=params, jobs=jobs)):
        with h5py.File(path, "r") as f:
            a = dict(f["hzd"].attrs) if "hzd" in f else {}
            pinned = bool(f["hzd/gait"].attrs.get("law_trailing_load", False)) if "hzd/gait" in f else False
        name = f"{path.name.split('_')[0]} [{r.status}]"
        print(f"{name}: {a.get('verdict', '-')} (step {float(a.get('periodic_step_time_s', np.nan)):.3f} s, "
              f"recorded {float(a.get('recorded_step_time_s', np.nan)):.3f} s, m {float(a.get('multiplier', np.nan)):.3f}); "
              f"recovery {a.get('recovery', '-')}; squeeze {'trailing load' if pinned else 'torque weights'}",
              flush=True)
    return 0


def summary(rows: list) -> list[str]:
    """Map minus truth per part (percentage points of ``xi2`` kept: median (min..max)) and the step ratio."""
    ok = [r for r in rows if "map" in r]
    out = []
    for i, part in enumerate(("strike", "double stance", "single stance")):
        d = np.array([100 * (r["map"][i] - r["truth"][i]) for r in ok])
        d = d[np.isfinite(d)]
        if d.size:
            out.append(f"map - truth, {part}: {np.median(d):+.1f} ({d.min():+.1f}..{d.max():+.1f}) pp, n {d.size}")
    sr = np.array([r["step_ratio"] for r in ok])
    sr = sr[np.isfinite(sr)]
    if sr.size:
        out.append(f"step ratio: median {np.median(sr):.3f} ({sr.min():.3f}-{sr.max():.3f}); >= 1 on "
                   f"{int(np.sum(sr >= 1))}/{sr.size}")
    bad = [r for r in rows if "error" in r]
    if bad:
        out.append(f"{len(bad)} step(s) without zero dynamics: " + "; ".join(
            f"{r['trial']} {r['step']}: {r['error']}" for r in bad))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("processed", type=Path)
    ap.add_argument("--raw", type=Path, default=None, help="raw folder with the truth JSONs (default PROCESSED/../raw)")
    ap.add_argument("--all-steps", action="store_true", help="every recorded step, not only the stage's")
    ap.add_argument("--law", action="append", default=[], metavar="FIELD=VALUE",
                    help="a DoubleStanceLaw field for the map (entry=blend, trailing_load=True, use_forces=True); "
                         "default validate's law with use_forces=False, as the stage's 'recorded' map")
    ap.add_argument("--fit", choices=("refit", "validate"), default="refit",
                    help="the single stance's gait: the order-9 re-fit (refit) or validate's fit as stored (validate)")
    ap.add_argument("--rerun-hzd", action="store_true", help="re-run the hzd stage (its defaults, changed by --option; "
                    "--force) on every trial file under PROCESSED instead, with the slippipe of this script's tree, "
                    "and print the verdicts")
    ap.add_argument("--option", action="append", default=[], metavar="FIELD=VALUE",
                    help="with --rerun-hzd: an hzd stage parameter (e.g. 'ds_squeeze=trailing load')")
    ap.add_argument("--jobs", type=int, default=1, help="with --rerun-hzd: parallel worker processes (default 1)")
    a = ap.parse_args(argv)
    if a.rerun_hzd:
        return rerun_hzd(a.processed, dict(item.partition("=")[::2] for item in a.option), jobs=a.jobs)
    raw = a.raw or (a.processed.parent / "raw")
    changes = {}
    for item in a.law:
        key, _, val = item.partition("=")
        changes[key] = {"True": True, "False": False}.get(val, val)
    print("| trial | step (S2) | xi2- rec | map strike / ds / ss % | recording % | truth % | map step ratio |")
    print("|---|---|---|---|---|---|---|")
    every = []
    for path in sorted(a.processed.rglob("*_trial.h5")):
        for r in trial_rows(path, raw if raw.exists() else None, a.all_steps, changes, a.fit):
            every.append(r)
            if "error" in r:
                continue
            f = lambda v: " / ".join("–" if not np.isfinite(x) else f"{100 * x:.1f}" for x in v)  # noqa: E731
            print(f"| {r['trial']} | {r['step']} ({r['ds']}) | {r['xi2m']:.1f} | {f(r['map'])} | {f(r['rec'])} | "
                  f"{f(r['truth'])} | {r['step_ratio']:.3f}{'' if r['valid'] else ' (invalid)'} |", flush=True)
    for line in summary(every):
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
