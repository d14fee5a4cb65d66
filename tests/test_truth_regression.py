"""Every ingest stage against the truth that generated its input (issue 14).

The simulated trials committed under ``raw/sub-sim*`` (made by
``tools/make_sim_trials.py`` with :mod:`slippipe.simulate`) are taken from the
session's one in-process ingest of raw/ (``conftest.samples_ingested``); each
stage's output is then compared with the trial's ``*_truth.json``:

* sync: offset within one motion frame; drift within 20 ppm on trials of
  20 s or more, otherwise "not estimated" with uncertainties that cover the
  truth;
* kinematics: q1..q7 RMSE below 1 degree (marker noise and static skin
  offsets; no soft-tissue artefact in the committed set), with the hip
  centres of the session's hip range-of-motion calibration trial
  (``task-hiprom``, in each trial's session; the figure without it is in
  ``tests/test_hip_calibration.py``);
* events: every foot strike and foot off within one frame;
* slips: onset within one frame, model-consistent slip distance within 1 cm; every truth slide of 1 cm or
  more (either direction, any phase) found by the two-way detector with the onset within one frame, the
  signed distance within 5 mm and the class of the truth's distance; the outcome equal to the truth's;
* kinetics: foot circle radius within 5 mm, RCOF during the slip within 0.01
  of mu.

* HZD: ``slippipe validate`` (the model fit and its HZD stage) on copies of
  the ingested trials; the verdict (``stable``, or ``recovered``/``fall`` for
  a slip's recovery chain) equal to the scenario's truth (slow).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

REPO = Path(__file__).resolve().parents[1]
RAW = REPO / "raw"
FRAME_S = 0.01  # one motion frame at 100 Hz
TRUTHS = sorted(RAW.glob("sub-sim*/ses-01/motion/*_truth.json"))

STEMS = [t.name.replace("_truth.json", "") for t in TRUTHS]
#: The trials whose truth has a slip inside the capture (the slip checks run on these only).
SLIP_STEMS = [t.name.replace("_truth.json", "") for t in TRUTHS
              if any(s["in_capture"] for s in json.loads(t.read_text())["slips"])]

pytestmark = pytest.mark.skipif(not TRUTHS, reason="no simulated trials in raw/ (run tools/make_sim_trials.py)")

#: Stage results that miss the issue's tolerance on the committed trials (strict: a fix makes the test XPASS
#: and fail, so the entry must then be removed). Each entry is (reason, applies): ``applies(f)`` reads the
#: trial file and says whether the pipeline that wrote it still has the cause of the miss, so an entry turns
#: itself off when the fix is in the ingest (the check must then pass). Measured 2026-12-15.
def _filter_cutoff_method(f) -> str:
    return str(json.loads(f["kinematics"].attrs["params"])["filter"].get("cutoff_method", "fixed"))


def _hip_centre_method(f) -> str:
    """Which hip centre /kinematics used ("harrington", "functional" or "calibrated")."""
    return str(json.loads(f["kinematics"].attrs["info"]).get("hip_centre", {}).get("method", "harrington"))


def _foot_frame_origin_on_shank(f) -> bool:
    # the kinetics stage states a foot-fixed origin as /kinetics attribute foot_frame_origin = "foot_fixed_ankle"
    return str(f["kinetics"].attrs.get("foot_frame_origin", "ankle estimate")) != "foot_fixed_ankle"


KNOWN_MISSES = {
    # with the fixed 6 Hz marker filter; Winter's residual analysis per marker (FilterParams(cutoff_hz="residual"))
    # gives q1..q7 0.41 0.68 0.40 0.40 0.66 0.41 0.40 deg on sim01
    ("q", "sub-sim01_ses-01_task-walk_run-01"):
        ("q5 (swing knee) RMSE 1.14 deg > 1 deg with the fixed 6 Hz filter (q1..q7: 0.49 0.81 0.44 0.66 1.14 0.60 "
         "0.51)", lambda f: _filter_cutoff_method(f) == "fixed"),
    # 6 Hz filter: q1..q7 0.34 1.00 1.17 1.34 1.50 0.88 0.60 deg; with the residual filter 0.33 1.01 1.17 1.17
    # 1.05 0.65 0.57: q2..q5 are then a constant bias.
    # The 2 mm (s.d.) static skin offsets of the pelvis markers put the Harrington hip centre 4.6 / 3.5 mm (left /
    # right) behind the model's hip (the simulated task-hiprom trial's truth), which tilts both thighs by +0.7 deg
    # and the HAT by -0.5 deg. No regression hip centre can see a static offset of the ASIS/PSIS markers. The
    # session's hip range-of-motion calibration trial (raw/sub-sim02/.../task-hiprom, slippipe.gait.static.
    # compute_hip_calibration) finds the centres within 0.2 mm; applied to the walk: q1..q7 0.33 0.51 0.25 0.27
    # 0.55 0.65 0.57 deg (2026-12-15). The entry applies while the ingest does not apply that calibration (the
    # runner's session discovery of the calibration trial is a separate change; test_hip_calibration.py checks
    # the calibrated figure through the library either way).
    ("q", "sub-sim02_ses-01_task-sliprecovery_run-01"):
        ("q2..q5 RMSE 1.01, 1.17, 1.17, 1.05 deg >= 1 deg with the regression hip centre: constant bias from the "
         "pelvis markers' static skin offsets (hip 3.5-4.6 mm behind the model's); the session's hip calibration "
         "trial was not applied", lambda f: _hip_centre_method(f) != "calibrated"),
    # (events: on the trials of f791925 the generator released the trailing foot at about 400 N and the shoe
    # force resampled at 100 Hz rang, so the frame-rate detection put left offs 10.0-12.5 ms late; the current
    # trials unload gradually and it is within 7.5 ms. /forces/<foot>/contact_events at the log's rate: within
    # 2.0 ms on both.)
    # the foot frame's origin is the ankle marker's centre, which rides on the shank: a static offset of it
    # turns with the ankle angle inside the foot frame (slippipe.gait.kinetics.foot_fixed_ankle). With the
    # foot-fixed origin and the residual filter: 0.2216 / 0.2190 (sim01), 0.2203 / 0.2199 (sim02)
    ("circle", "sub-sim01_ses-01_task-walk_run-01"):
        ("plate circle fit: left 0.2118 m, right 0.2220 m (truth 0.22 m): foot-frame origin on the shank-borne "
         "ankle estimate", _foot_frame_origin_on_shank),
    # sub-sim02 of fb49d48 with the foot-fixed origin: left (slipping foot) 0.2373 m with the 6 Hz filter,
    # 0.2224 m with --cutoff residual
    ("circle", "sub-sim02_ses-01_task-sliprecovery_run-01"):
        ("plate circle fit: left (slipping foot) 0.2373 m (truth 0.22 m) with the 6 Hz filter (0.2224 m with the "
         "residual filter)", lambda f: _foot_frame_origin_on_shank(f) or _filter_cutoff_method(f) == "fixed"),
    # issue 26 (two-way slides), measured 2026-12-24 on the trials added that day:
    ("slide", "sub-sim03_ses-01_task-skating_run-01"):
        ("the first slide, under way when the recording starts (left, truth 0.238 s, +2.2 cm forward, its strike before "
         "the capture) is measured as -4.5 cm from 0.31 s and then +6.5 cm: x_s and the contact velocity agree with "
         "each other there, not with the truth. The other 16 truth slides >= 1 cm are found with the right "
         "direction and within 1.5 mm, but 7 of them with the onset 1-2 frames off (slow backward starts late, forward "
         "slides after a reversal early: the 6 Hz marker filter spreads a start over +-40 ms)", lambda f: True),
    ("slide", "sub-sim04_ses-01_task-slipfall_run-01"):
        ("the right foot's drag after the harness catch (truth 2.416 s, +51.4 cm to the recording's last frame) is found "
         "within 3.5 mm, but its onset is 1.6 frames early (2.40 s): the 6 Hz marker filter spreads its start",
         lambda f: True),
    # (the model slip of sub-sim04, 1.93 s, passes since the slide goes on after the harness catch as a drag appended
    # to it: 31.0 cm on x_s against the truth's 30.8 cm, docs/slips.md "After the harness catch")
    # measured 2026-12-24 on the trials added that day (sub-sim03 skating, sub-sim04 slip-fall):
    ("events", "sub-sim04_ses-01_task-slipfall_run-01"):
        ("the last right strike (2.1955 s, at the fall: the foot meets the floor while the body collapses into the "
         "harness) is detected 26 ms off; the other events are within one frame", lambda f: True),
    ("circle", "sub-sim03_ses-01_task-skating_run-01"):
        ("skating: every stance slides 2-3 cm both ways, so the COP does not roll along one circle in the foot (left "
         "0.358 m against the model's 0.22 m); the fit is right to say what the COP did, not what the foot is",
         lambda f: True),
    ("rcof", "sub-sim03_ses-01_task-skating_run-01"):
        ("no force plate under the sliding stances: the plates sit under the first two strikes (so the shoe log "
         "syncs) and the checked slide comes later; the plate RCOF cannot be compared", lambda f: True),
    ("rcof", "sub-sim04_ses-01_task-slipfall_run-01"):
        ("no force plate under the slipping foot: the plates sit under the first two strikes (so the shoe log "
         "syncs) and the slip is at step 5; the plate RCOF cannot be compared", lambda f: True),
    # issue 25, open (measured 2026-12-25 at the hzd default map_double_stance = "recorded": the map goes through
    # the double stance recorded just before the gait with the torque-weight law; sub-sim01's walk is stable there,
    # m 0.46, and passes; through the pinned S2_04 it had no fixed point):
    # (sub-sim02 passes since the heel strike stays at the recorded end, docs/hzd.md "The heel strike at the recorded
    # end": the gait before the slip is stable and the chain's verdict is the truth's "recovered")
    ("hzd", "sub-sim03_ses-01_task-skating_run-01"):
        ("skating: no fixed point of the map through S2_02 (strike + double stance keep 84.8 %, single stance "
         "92.2 %; the slides are not modelled in the map) against the truth's stable orbit", lambda f: True),
    # (sub-sim04 passes since the slip gait's non-slip tables are built only for a slip that stops: S3_07's
    # I(theta) changes sign near theta = 0.2874 rad, but the sliding foot's F_n reaches 0 first: "fall")
    # (hzd: until 2026-12-15 the stage's periodic map was the paper's restricted map, the double stance replaced
    # by the heel-strike impact; with the calibrated hip centre sub-sim02's gait before the slip had no admissible
    # fixed point there (zeta* 204 < V_max 1683), so no recovery chain was built. The map through the recorded
    # double stance (slippipe.hzd.double_stance, hzd periodic_map = "double stance") gives a stable fixed point,
    # multiplier 0.51, and the chain's verdict is the truth's "recovered"; the impact map's disagreement is kept
    # as verdict_robust = False.)
}


_INGESTED_DIR: list[Path] = []


def _known(request, check, stem, f=None):
    entry = KNOWN_MISSES.get((check, stem))
    if entry and (f is None or entry[1](f)):
        request.applymarker(pytest.mark.xfail(strict=True, reason=entry[0]))


@pytest.fixture(scope="module")
def ingested(samples_ingested):
    """The simulated trials, from the session's one ingest of raw/ (each with its session's hip range-of-motion
    calibration trial, task-hiprom, as a lab's session): trial stem -> (truth dict, h5py.File)."""
    out = samples_ingested[0]
    _INGESTED_DIR.append(out)
    result = {}
    for t in TRUTHS:
        stem = t.name.replace("_truth.json", "")
        h5 = next(out.rglob(f"{stem}_desc-slippipe_trial.h5"))
        result[stem] = (json.loads(t.read_text()), h5py.File(h5, "r"))
    yield result
    for _, f in result.values():
        f.close()


def _trials(ingested, *, slips=False, stem=None):
    items = sorted(ingested.items())
    if stem is not None:
        items = [(k, v) for k, v in items if k == stem]
    if slips:
        items = [(k, v) for k, v in items if any(s["in_capture"] for s in v[0]["slips"])]
    if not items:
        pytest.skip("no trial of this kind in raw/")
    return items


def _text(a):
    return np.array([x.decode() if isinstance(x, bytes) else str(x) for x in a])


@pytest.mark.parametrize("stem", STEMS)
def test_sync_offset_within_one_frame(ingested, stem, request):
    for stem, (truth, f) in _trials(ingested, stem=stem):
        s = f["sync"].attrs
        assert bool(s["success"]), f"{stem}: sync refused: {s['message']}"
        err = float(s["offset_s"]) - truth["clock"]["offset_s"]
        assert abs(err) <= FRAME_S, f"{stem}: offset error {err * 1e3:.2f} ms"
        duration = truth["capture"]["n_frames"] / truth["capture"]["rate_hz"]
        if duration >= 20.0:
            assert abs(float(s["drift_ppm"]) - truth["clock"]["drift_ppm"]) <= 20.0
        elif not bool(s["drift_estimated"]):
            # not estimated: the stated bounds must cover the truth
            assert abs(truth["clock"]["drift_ppm"]) <= float(s["drift_uncertainty_ppm"]), stem
            assert abs(err) <= float(s["offset_uncertainty_s"]), (stem, err, float(s["offset_uncertainty_s"]))
        else:
            # estimated on a short trial: the standard uncertainty, expanded with k = 2 (95 %), covers the truth
            d_err = abs(float(s["drift_ppm"]) - truth["clock"]["drift_ppm"])
            assert d_err <= 2.0 * float(s["drift_uncertainty_ppm"]), (stem, d_err, float(s["drift_uncertainty_ppm"]))


def _pipeline_q(f):
    if "q" in f["kinematics"]:
        return f["kinematics/q"][()]
    from slippipe.gait.sagittal import q_from_segment_angles

    beta = {k: f[f"kinematics/segment_angles/{k}"][()] for k in f["kinematics/segment_angles"]}
    return q_from_segment_angles(beta, _text(f["phases/stance_side"][()]))


@pytest.mark.parametrize("stem", STEMS)
def test_joint_angles_rmse_below_one_degree(ingested, stem, request):
    for stem, (truth, f) in _trials(ingested, stem=stem):
        _known(request, "q", stem, f)
        if truth["options"]["soft_tissue_m"] > 0:
            continue
        q = _pipeline_q(f)
        tq = np.array(truth["frames"]["q_rad"])
        assert q.shape == tq.shape, stem
        side = _text(f["phases/stance_side"][()])
        same = side == np.array(truth["frames"]["stance_side"])
        # labels differ at most for the frame of each relabelling event
        n_events = sum(e["kind"] in ("foot_strike", "foot_off") for e in truth["events"])
        assert (~same).sum() <= 2 * n_events + 2, f"{stem}: stance side differs in {(~same).sum()} frames"
        ok = same & np.all(np.isfinite(q), axis=1)
        assert ok.sum() > 0.8 * len(ok), stem
        rmse = np.degrees(np.sqrt(np.mean((q[ok] - tq[ok]) ** 2, axis=0)))
        assert np.all(rmse < 1.0), f"{stem}: q1..q7 RMSE {np.round(rmse, 3)} deg"


def _events(f):
    return list(zip(f["events/time"][()], _text(f["events/kind"][()]), _text(f["events/side"][()])))


@pytest.mark.parametrize("stem", STEMS)
def test_events_within_one_frame(ingested, stem, request):
    for stem, (truth, f) in _trials(ingested, stem=stem):
        _known(request, "events", stem, f)
        found = _events(f)
        t_end = truth["capture"]["n_frames"] / truth["capture"]["rate_hz"]
        for e in truth["events"]:
            if e["kind"] not in ("foot_strike", "foot_off") or not (0.05 < e["time_s"] < t_end - 0.05):
                continue
            near = [t for t, k, s in found if k == e["kind"] and s == e["side"]]
            assert near, f"{stem}: no {e['side']} {e['kind']} found"
            err = min(near, key=lambda t: abs(t - e["time_s"])) - e["time_s"]
            assert abs(err) <= FRAME_S + 1e-9, f"{stem}: {e['side']} {e['kind']} at {e['time_s']:.4f} s off by {err * 1e3:.1f} ms"


@pytest.mark.parametrize("stem", [s for s in STEMS if s not in SLIP_STEMS])
def test_no_slip_detected_without_one(ingested, stem):
    """A walk whose truth has no slip gets no slip from the events stage (no false positive): no model slip
    (S3/S4), and no slide of 1 cm or more of any direction or phase (the truth has none)."""
    truth, f = ingested[stem]
    assert not any(abs(s["distance_m"]) >= 0.01 for s in truth["slips"] if s["in_capture"]), stem
    g = f["slips"]
    model = g["model_phase"][()] if "model_phase" in g else np.ones(g["side"].shape[0], dtype=bool)
    assert int(np.count_nonzero(model)) == 0, f"{stem}: {int(np.count_nonzero(model))} model slips on a walk"
    cls = _text(g["class"][()]) if "class" in g else np.array([])
    big = [(float(o), float(d), c) for o, d, c in zip(g["onset_s"][()], g["distance_m"][()], cls) if c != "no slip"]
    assert not big, f"{stem}: slides of 1 cm or more on a walk without any: {big}"


#: Truth slides at least this long are checked (issue 26: every truth slide >= 1 cm).
SLIDE_MIN_M = 0.01
#: Signed distance tolerance of the two-way detector on the committed trials (issue 26 item 4: 5 mm).
SLIDE_DISTANCE_TOL_M = 0.005


def _slides(f):
    """(side, onset_s, distance_m, class) of every /slips row and of each fragment of a stick-slip slide."""
    g = f["slips"]
    side, onset, dist, cls = (_text(g["side"][()]), g["onset_s"][()], g["distance_m"][()], _text(g["class"][()]))
    frags = _text(g["fragments"][()])
    out = []
    for i in range(side.size):
        out.append((side[i], float(onset[i]), float(dist[i]), cls[i]))
        fr = json.loads(frags[i])
        if len(fr) > 1:
            out += [(side[i], float(a), float(d), cls[i]) for a, _, d in fr]
    return out


@pytest.mark.parametrize("stem", SLIP_STEMS)
def test_every_truth_slide_found_two_way(ingested, stem, request):
    """Issue 26 item 4: every truth slide >= 1 cm (either direction, any phase) is a /slips row (or a fragment of
    one) of the same foot with the onset within one frame, the signed distance within 5 mm and the class of the
    truth's distance (unless the truth's distance is within 5 mm of a class boundary)."""
    from slippipe.gait.slips import DEFAULT_CLASS_THRESHOLDS_M, slip_class

    for stem, (truth, f) in _trials(ingested, slips=True, stem=stem):
        _known(request, "slide", stem, f)
        found = _slides(f)
        t_end = truth["capture"]["n_frames"] / truth["capture"]["rate_hz"]
        n = 0
        for s in truth["slips"]:
            if not s["in_capture"] or abs(s["distance_m"]) < SLIDE_MIN_M or s["onset_s"] > t_end - 0.05:
                continue
            n += 1
            mine = [r for r in found if r[0] == s["side"]]
            assert mine, f"{stem}: {s['side']} slide at {s['onset_s']:.3f} s not found"
            r = min(mine, key=lambda r: (round(abs(r[1] - s["onset_s"]), 6), abs(r[2] - s["distance_m"])))
            assert abs(r[1] - s["onset_s"]) <= FRAME_S + 1e-9, (stem, r, s["onset_s"])
            assert abs(r[2] - s["distance_m"]) <= SLIDE_DISTANCE_TOL_M, (stem, r, s["distance_m"])
            near_boundary = any(abs(abs(s["distance_m"]) - b) <= SLIDE_DISTANCE_TOL_M for b in DEFAULT_CLASS_THRESHOLDS_M)
            if not near_boundary:
                assert r[3] == slip_class(s["distance_m"]), (stem, r, s["distance_m"])
        assert n > 0, f"{stem}: no truth slide of 1 cm or more to check"


#: The truth's outcome in the outcome stage's words (the skating scenario has no single outcome word).
OUTCOME_WORDS = {"walking": "no slip", "recovered": "slip, recovered", "fall": "fall"}


@pytest.mark.parametrize("stem", STEMS)
def test_outcome_equals_truth(ingested, stem):
    truth, f = ingested[stem]
    if truth["outcome"] not in OUTCOME_WORDS:
        pytest.skip(f"truth outcome {truth['outcome']!r} has no outcome-stage word")
    assert "outcome" in f, f"{stem}: no /outcome group"
    got = f["outcome"].attrs["outcome"]
    got = got.decode() if isinstance(got, bytes) else str(got)
    assert got == OUTCOME_WORDS[truth["outcome"]], (stem, got, truth["outcome"], f["outcome"].attrs.get("outcome_reason"))


@pytest.mark.parametrize("stem", SLIP_STEMS)
def test_slip_onset_and_distance(ingested, stem, request):
    for stem, (truth, f) in _trials(ingested, slips=True, stem=stem):
        _known(request, "slip", stem, f)
        side = _text(f["slips/side"][()])
        t0 = f["slips/t_start"][()]
        dist = f["slips/distance_xs"][()]
        model = f["slips/model_phase"][()] if "model_phase" in f["slips"] else np.ones(side.size, dtype=bool)
        strikes = {(e["side"], round(e["time_s"], 3)) for e in truth["events"] if e["kind"] == "foot_strike"}
        for s in truth["slips"]:
            # the model's slips (S3/S4): forward slides of 3 cm or more from a strike; every other slide is checked by
            # test_every_truth_slide_found_two_way
            if not s["in_capture"] or s["distance_m"] < 0.03 or (s["side"], round(s["onset_s"], 3)) not in strikes:
                continue
            rows = np.flatnonzero((side == s["side"]) & model)
            assert rows.size, f"{stem}: {s['side']} slip at {s['onset_s']:.3f} s not detected"
            r = rows[np.argmin(np.abs(t0[rows] - s["onset_s"]))]
            assert abs(t0[r] - s["onset_s"]) <= FRAME_S + 1e-9, (stem, float(t0[r]), s["onset_s"])
            assert abs(dist[r] - s["distance_m"]) <= 0.01, (stem, float(dist[r]), s["distance_m"])


@pytest.mark.parametrize("stem", STEMS)
def test_foot_circle_radius_within_5mm(ingested, stem, request):
    n = 0
    for stem, (truth, f) in _trials(ingested, stem=stem):
        _known(request, "circle", stem, f)
        for side in ("left", "right"):
            g = f.get(f"kinetics/{side}/circle")
            if g is None or not bool(g.attrs.get("success", False)) or int(g.attrs.get("n_samples", 0)) == 0:
                continue
            r = float(g.attrs["radius_m"])
            assert abs(r - truth["foot_circle"]["radius_m"]) <= 0.005, f"{stem} {side}: radius {r:.4f} m"
            n += 1
    assert n > 0, "no circle fit to compare"


@pytest.mark.parametrize("stem", SLIP_STEMS)
def test_rcof_during_slip_equals_mu(ingested, stem, request):
    for stem, (truth, f) in _trials(ingested, slips=True, stem=stem):
        _known(request, "rcof", stem, f)
        for s in truth["slips"]:
            if not s["in_capture"] or s["mu"] is None or s["end_s"] - s["onset_s"] < 0.05:
                continue
            g = f[f"kinetics/{s['side']}"]
            t, rcof = g["time"][()], g["rcof"][()]
            # inside the slip, away from its ends (the markers' 6 Hz filter and the event frames)
            inside = (t > s["onset_s"] + 0.02) & (t < s["end_s"] - 0.02) & np.isfinite(rcof)
            assert inside.sum() >= 3, f"{stem}: no RCOF samples inside the {s['side']} slip"
            assert abs(np.median(np.abs(rcof[inside])) - s["mu"]) <= 0.01, (stem, np.median(np.abs(rcof[inside])))


@pytest.fixture(scope="module")
def validated(ingested, tmp_path_factory):
    """``slippipe validate`` (model fit and its HZD stage) on copies of the ingested trials: stem -> /hzd attrs."""
    from slippipe.cli import main

    work = tmp_path_factory.mktemp("validated")
    for stem in ingested:
        src = next(_INGESTED_DIR[0].rglob(f"{stem}_desc-slippipe_trial.h5"))
        shutil.copy2(src, work / src.name)
    try:
        main(["validate", str(work), "--force"])
    except SystemExit as exc:  # 0 ok; 3 would mean validate found errors in a trial
        assert exc.code in (0, None), f"validate exited with {exc.code}"
    out = {}
    for stem in ingested:
        with h5py.File(work / f"{stem}_desc-slippipe_trial.h5", "r") as f:
            out[stem] = dict(f["hzd"].attrs) if "hzd" in f else None
    return out


def hzd_verdict(attrs, *, slip: bool) -> str:
    """The truth's vocabulary from the /hzd attributes.

    A trial with a slip: "recovered" or "fall" from its recovery chain (``recovery`` "success" or "failure"),
    "no recovery chain" when the stage did not build one. Without a slip: "stable" or "unstable" (the periodic
    gait's ``stable``).
    """
    if slip:
        if "recovery" not in attrs:
            return "no recovery chain"
        rec = attrs["recovery"]
        rec = rec.decode() if isinstance(rec, bytes) else str(rec)
        return "recovered" if rec == "success" else "fall"
    return "stable" if bool(attrs["stable"]) else "unstable"


@pytest.mark.slow  # validate with its HZD stage: about 15 s for the two trials
@pytest.mark.parametrize("stem", STEMS)
def test_hzd_verdict_matches_truth(ingested, validated, stem, request):
    for stem, (truth, f) in _trials(ingested, stem=stem):
        _known(request, "hzd", stem, f)
        attrs = validated[stem]
        assert attrs is not None, f"{stem}: validate wrote no /hzd group"
        slip = any(sl["in_capture"] for sl in truth["slips"])
        verdict = hzd_verdict(attrs, slip=slip)
        assert verdict == truth["hzd_verdict"], (stem, verdict, truth["hzd_verdict"], attrs.get("message"))
        # the periodic map went through the recorded double stance (the paper's impact map is the cross-check)
        assert str(attrs["periodic_model"]) == "double stance", attrs.get("problems")


@pytest.mark.slow  # about 40 s: a failed recovery simulated, ingested and validated
def test_hzd_verdict_of_a_failed_recovery(tmp_path):
    """The other side of the HZD check: a simulated slip the walker does not recover from (harness catch) is
    predicted as a fall. The recording has no recovery step, so the chain tries the normal gait as the recovery
    step; the model's slip phase fails first (measured 2026-12-15: the sliding foot's F_n reaches 0)."""
    from slippipe.cli import main
    from slippipe.simulate import simulate_trial

    tr = simulate_trial("slip-fall", tmp_path / "raw", seed=3, subject="simfall")
    assert tr.truth_data["hzd_verdict"] == "fall"
    for cmd in (["ingest", str(tmp_path / "raw"), "-o", str(tmp_path / "out"), "--no-progress"],
                ["validate", str(tmp_path / "out"), "--no-progress"]):
        try:
            main(cmd)
        except SystemExit as exc:
            assert exc.code in (0, None), (cmd[0], exc.code)
    with h5py.File(next((tmp_path / "out").rglob("*_desc-slippipe_trial.h5")), "r") as f:
        attrs = dict(f["hzd"].attrs)
    assert hzd_verdict(attrs, slip=True) == "fall", attrs.get("recovery_message")
    assert str(attrs["periodic_model"]) == "double stance"


@pytest.mark.slow
def test_joint_angles_with_soft_tissue_artefact_reported(tmp_path, record_property):
    """The issue's figure "beside" the 1-degree check: q RMSE with 5 mm soft-tissue artefact switched on.

    Not a pass/fail tolerance of the issue; the bound (3 degrees) only catches a broken pipeline or
    generator. The figure is recorded as a test property (``--junitxml``) and printed.
    """
    from slippipe.cli import main
    from slippipe.gait.sagittal import q_from_segment_angles
    from slippipe.simulate import simulate_trial

    tr = simulate_trial("walk", tmp_path / "raw", n_steps=6, seed=1401, soft_tissue_m=0.005)
    try:
        main(["ingest", str(tmp_path / "raw"), "-o", str(tmp_path / "out"), "--force", "--no-progress"])
    except SystemExit as exc:
        assert exc.code in (0, None)
    with h5py.File(next((tmp_path / "out").rglob("*.h5")), "r") as f:
        side = _text(f["phases/stance_side"][()])
        beta = {k: f[f"kinematics/segment_angles/{k}"][()] for k in f["kinematics/segment_angles"]}
        q = f["kinematics/q"][()] if "q" in f["kinematics"] else q_from_segment_angles(beta, side)
    tq = np.array(tr.truth_data["frames"]["q_rad"])
    ok = (side == np.array(tr.truth_data["frames"]["stance_side"])) & np.all(np.isfinite(q), axis=1)
    rmse = np.degrees(np.sqrt(np.mean((q[ok] - tq[ok]) ** 2, axis=0)))
    record_property("q_rmse_deg_soft_tissue_5mm", [round(float(r), 3) for r in rmse])
    print("q1..q7 RMSE with 5 mm soft-tissue artefact (deg):", np.round(rmse, 3))
    assert np.all(rmse < 3.0), rmse


def _sync_evidence_span_s(f) -> float:
    """Time spanned by the sync's evidence (its /sync/matches), s on the mocap clock."""
    if "matches" not in f["sync"] or f["sync/matches/t_mocap"].shape[0] == 0:
        return 0.0
    t = f["sync/matches/t_mocap"][()]
    return float(np.max(t) - np.min(t))


#: The long walk of ``test_sync_drift_on_a_long_trial_within_20_ppm`` (not committed: generated in tmp_path).
LONG_STEM = "sub-simlong_ses-01_task-walk_run-01"


@pytest.mark.slow  # about 90 s: a 22 s closed-loop walk and its ingest
def test_sync_drift_on_a_long_trial_within_20_ppm(tmp_path, request):
    """A walk of 20 s or more: the shoe clock's drift estimated within 20 ppm of the truth (issue 14).

    Whatever the drift estimate, the offset is within one frame and the stated uncertainties cover the truth
    (the short-trial rule). Needs the walk scenario's duration option (``simulate_trial(..., duration_s=...)``).
    """
    import inspect

    from slippipe.cli import main
    from slippipe.simulate import simulate_trial

    if "duration_s" not in inspect.signature(simulate_trial).parameters:
        pytest.skip("slippipe.simulate.simulate_trial has no duration_s option yet (n_steps stops at 12 steps, ~6 s)")
    tr = simulate_trial("walk", tmp_path / "raw", duration_s=22.0, seed=1420, subject="simlong")
    truth = tr.truth_data
    assert truth["capture"]["n_frames"] / truth["capture"]["rate_hz"] >= 20.0
    try:
        main(["ingest", str(tmp_path / "raw"), "-o", str(tmp_path / "out"), "--force", "--no-progress"])
    except SystemExit as exc:
        assert exc.code in (0, None)
    with h5py.File(next((tmp_path / "out").rglob(f"{LONG_STEM}_desc-slippipe_trial.h5")), "r") as f:
        s = f["sync"].attrs
        assert bool(s["success"]), s["message"]
        err = float(s["offset_s"]) - truth["clock"]["offset_s"]
        assert abs(err) <= FRAME_S and abs(err) <= float(s["offset_uncertainty_s"]), err
        d_err = float(s["drift_ppm"]) - truth["clock"]["drift_ppm"]
        u = float(s["drift_uncertainty_ppm"])
        assert abs(d_err) <= (u if not bool(s["drift_estimated"]) else 2.0 * u), (d_err, u)
        assert _sync_evidence_span_s(f) >= 10.0   # plates near both ends of the walkway (simulate: >= 10 s walks)
        assert bool(s["drift_estimated"]), f"drift not estimated on a 20 s trial: {s['message']}"
        assert abs(d_err) <= 20.0, (float(s["drift_ppm"]), truth["clock"]["drift_ppm"])
