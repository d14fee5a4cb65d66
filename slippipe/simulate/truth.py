"""The truth file of ``slippipe simulate``: events, slips, outcome, gait figures and frames of a simulated trial."""

from __future__ import annotations

import math

import numpy as np

from .common import (
    HARNESS_LABEL,
    HARNESS_NOISE_N,
    LOG_RATE_HZ,
    MOCAP_RATE_HZ,
    SCENARIOS,
    SIM_RATE_HZ,
    _r,
    _slip_coordinate,
)
from .body import harness_slack_m, harness_stretch_m
from .hybrid import HARNESS_DAMPING_RATIO, SATURATION_FAIL_S, torque_limit_nm
from .record import foot_forces, segment_poses


def _decided_by(scenario, *, log, outcome, verdict, slips, failure, harness_bw, tm, p) -> dict:
    """How the truth's outcome and HZD verdict were decided (sentences with the numbers)."""
    slack = f"the harness stayed slack (peak {harness_bw:.2f} body weights)"
    if outcome == "fall":
        fall = next(e for e in log.events if e["kind"] == "fall")
        how = (f"{fall['reason']} at t = {tm(fall['time']):.3f} s in {fall['mode']} (a fall: the recovery failed); "
               f"the body then collapsed {harness_slack_m(p):.2f} m into the harness, which carried "
               f"{harness_bw:.2f} body weights at its peak")
    elif outcome == "recovered":
        main = max(slips, key=lambda s: abs(s["distance_m"]))
        after = [e for e in log.events if e["kind"] == "foot_strike" and tm(e["time"]) > main["end_s"]]
        how = (f"recovered: the {main['side']} foot slid {100 * main['distance_m']:.1f} cm from t = "
               f"{main['onset_s']:.3f} s to {main['end_s']:.3f} s, then {len(after)} foot strikes followed with no "
               f"failure (no joint torque above {torque_limit_nm(p) / p.total_mass:.3g} N*m/kg for "
               f"{SATURATION_FAIL_S * 1e3:.0f} ms, the hip above 0.6 leg lengths, the theta rate positive in every "
               f"single stance); {slack}")
    elif outcome == "skating":
        how = ("skating: the closed loop on the uniform slippery floor converged to its periodic orbit (every steady "
               f"stance slides both ways) with no failure; {slack}")
    else:
        how = f"walking: no foot slid (no slip event) and no failure; {slack}"
    if verdict == "fall":
        vhow = "fall: the closed loop failed (outcome_decided_by)"
    elif scenario == "skating":
        vhow = "stable: the periodic orbit's multipliers are inside the unit circle (periodic_orbit)"
    elif scenario == "walk":
        vhow = "stable: the closed loop walked its steps to the end without a failure"
    else:
        vhow = "recovered: the closed loop went on walking after the slip without a failure"
    return {"outcome_decided_by": how, "hzd_verdict_decided_by": vhow}


#: The outcome stage's fall threshold on the harness peak, body weights (slippipe.gait.outcome.harness_outcome).
OUTCOME_FALL_THRESHOLD_BW = 0.30


def _verdict_criteria(p, floor, harness_peak_bw: float, outcome: str) -> dict:
    """The criteria the outcome and verdict were decided by, with this subject's numbers: the failure rules of the
    closed loop, the harness slack, the slippery patch, and where the harness peak lies against the outcome stage's
    fall threshold (a fall's catch above it, a walk's or recovery's slack rope below)."""
    leg = p.thigh_length + p.shank_length
    patches = [{"length_m": round(b - a, 6) if math.isfinite(b - a) else None, "mu": pt[0]}
               for a, b, *pt in floor.patches]
    above = harness_peak_bw > OUTCOME_FALL_THRESHOLD_BW
    return {
        "failure": "a fall when a joint torque stays above the strength for saturation_s, the hip drops below "
                   "fall_hip_height_m, or the theta rate (the paper's xi2) reaches 0 in single stance; else recovered "
                   "(a slip) or walking (none)",
        "strength_nm_per_kg": round(torque_limit_nm(p) / p.total_mass, 6), "saturation_s": SATURATION_FAIL_S,
        "fall_hip_height_m": round(0.6 * leg, 6), "harness_slack_m": round(harness_slack_m(p), 6),
        "slippery_patches": patches,
        "outcome_stage_fall_threshold_bw": OUTCOME_FALL_THRESHOLD_BW,
        "harness_peak_above_threshold": bool(above),
        "harness_agrees_with_outcome": bool(above == (outcome == "fall")),
    }


def _truth(scenario, *, p, tp, log, floor, design, options, frames, controller, orbit=None, harness=None, t_cap0, offset, drift_ppm, plates,
           layout, fforces, x_offset, n_log, dropped, c3d_name, log_name):
    """The truth file's contents (a dict for JSON): times in mocap time, ``t_cap0`` the sim time of frame 1."""
    t_all = log.time
    tm = lambda t: float(t - t_cap0)  # noqa: E731  sim time -> mocap time
    t_lo, t_hi = t_all[frames[0]], t_all[frames[-1]]
    events = [{"time_s": round(tm(e["time"]), 6), "kind": e["kind"], "side": e["side"]}
              for e in log.events if (t_lo - 1e-9 <= e["time"] <= t_hi + 1e-9 or e["kind"] == "harness_catch")
              and e["kind"] in ("foot_strike", "foot_off", "slip_start", "slip_end", "fall", "harness_catch")]
    slips = _truth_slips(log, p, tm, t_lo, t_hi)
    fall = next((e for e in log.events if e["kind"] == "fall"), None)
    if fall is not None:
        outcome = "fall"
    elif scenario == "skating":
        outcome = "skating"
    elif any(s["distance_m"] != 0 for s in slips):
        outcome = "recovered"
    else:
        outcome = "walking"
    failure = None if fall is None else _truth_failure(log, p, fall, tm)
    out = {
        "format": "slippipe-simulated-truth",
        "format_version": 1,
        "scenario": scenario,
        "description": SCENARIOS[scenario],
        "generator": "slippipe.simulate",
        "options": options,
        "files": {"c3d": c3d_name, "forcelog": log_name},
        "outcome": outcome,
        "hzd_verdict": {"walk": "stable", "skating": "stable" if fall is None else "fall",
                        "slip-recovery": "recovered" if fall is None else "fall",
                        "slip-fall": "fall" if fall is not None else "recovered"}[scenario],
        "outcome_message": log.message,
        "model_parameters": p.to_dict(),
        "foot_circle": {"radius_m": p.foot_radius, "centre_model_foot_frame_m": [p.foot_centre_x, p.foot_centre_y]},
        "controller": controller,
        "template": {"speed_m_s": design.speed_m_s, "step_length_m": tp.step_length_m,
                     "step_time_s": tp.step_time_s, "double_stance_s": tp.double_stance_s},
        "gait": _truth_gait(log, t_lo),
        "failure": failure,
        "floor": {"mu_dry": floor.mu,
                  "patches": [{"x_start_m": a if math.isfinite(a) else None, "x_end_m": b if math.isfinite(b) else None,
                               "mu_kinetic": pt[0], "mu_static_after_rest": pt[1] if len(pt) > 1 else pt[0]}
                              for a, b, *pt in floor.patches],
                  "c3d_x_offset_m": x_offset},
        "clock": {"offset_s": offset, "drift_ppm": drift_ppm, "rate_hz": LOG_RATE_HZ, "n_rows": n_log,
                  "dropped_rows": dropped, "convention": "t_mocap = (1 + drift_ppm 1e-6) t_log + offset_s"},
        "capture": {"rate_hz": MOCAP_RATE_HZ, "n_frames": int(frames.size), "first_frame": 1,
                    "sim_time_of_frame1_s": round(float(t_all[frames[0]]), 6), "analog_rate_hz": SIM_RATE_HZ},
        "force_plates": [{"name": f"fp{k + 1}", "side": pl["side"], "centre_lab_m": pl["centre_m"],
                          "strike_time_s": round(tm(pl["strike_time_sim_s"]), 6)} for k, pl in enumerate(plates)],
        "events": events,
        "slips": slips,
        "markers": {"labels": list(layout.labels), "segments": list(layout.segment),
                    "local_m": _r(layout.local, 5)},
        "frames": _truth_frames(log, p, frames, t_cap0, fforces),
    }
    bw = p.total_mass * p.gravity
    out["harness"] = _truth_harness(log, p, harness, tm)
    out.update(_decided_by(scenario, log=log, outcome=outcome, verdict=out["hzd_verdict"], slips=slips,
                           failure=failure, harness_bw=harness["peak_n"] / bw, tm=tm, p=p))
    out["verdict_criteria"] = _verdict_criteria(p, floor, out["harness"]["peak_bw"], outcome)
    if orbit is not None:  # the skating scenario only (the other truth files keep their keys)
        out["periodic_orbit"] = {k: v for k, v in orbit.items() if k != "controller"}
    return out


#: A foot that lifts and lands again within this time (s; one simulation sample) did not leave the floor: in the
#: collapse after a failure the rigid feet's impacts lift the other foot for 0.01-0.2 ms ("contact flickers"), under
#: the resolution of any lab system; a slide goes on through them (truth slide key ``contact_flickers``).
FLICKER_S = 1.0 / SIM_RATE_HZ


def _flickers(events) -> set:
    """Indices of the ``foot_off`` events of ``events`` whose foot lands again within ``FLICKER_S``."""
    out = set()
    for k, e in enumerate(events):
        if e["kind"] != "foot_off":
            continue
        nxt = next((f for f in events[k + 1:] if f["side"] == e["side"] and f["kind"] in ("foot_strike", "foot_off")),
                   None)
        if nxt is not None and nxt["kind"] == "foot_strike" and nxt["time"] - e["time"] < FLICKER_S:
            out.add(k)
    return out


def _truth_slips(log, p, tm, t_lo, t_hi) -> list:
    """Every slip: onset and end (mocap time, s), distance, peak distance and velocity on the model-consistent
    slip coordinate (m, m/s), the patch's mu, whether its onset is in the capture, and whether it starts after a
    failure (``after_fall``: the collapse with viscous joints) or after the harness rope became taut
    (``after_catch``). A slide goes on through a contact flicker (:data:`FLICKER_S`; counted in
    ``contact_flickers``) and through the failure (the foot does not know of it: ``through_fall`` and
    ``distance_at_fall_m``); a slide still under way when a fall's recording ends ends at its last captured frame
    (``end_kind`` "end").
    ``mean_normal_force_bw``: the foot's mean normal force over the slide, body weights (the feet of a body hanging
    in the harness drag over the floor under a few per cent).
    Without a failure a slide still under way at the end is left out, as before."""
    t_all = log.time
    xs = _slip_coordinate(log, p)
    t_fall = next((e["time"] for e in log.events if e["kind"] == "fall"), math.inf)
    t_taut = next((e["time"] for e in log.events if e["kind"] == "harness_catch"), math.inf)
    events = log.events
    flick = _flickers(events)
    fn = {k: np.asarray(v, dtype=float)[:, 1] for k, v in foot_forces(log.forces, log.stance_right, log.mode).items()}
    bw = p.total_mass * p.gravity
    slips = []
    open_slip = {}
    n_flick = {}
    skip_start = set()   # sides whose slide goes on through a flicker: the re-landing's slip_start is not a new one
    for k, e in enumerate(events):
        if k in flick and e["side"] in open_slip:
            n_flick[e["side"]] = n_flick.get(e["side"], 0) + 1
            skip_start.add(e["side"])
            continue
        if e["kind"] == "foot_strike" and e["side"] in skip_start:
            if e.get("outcome") == "slide":
                continue                     # lands sliding: the slide goes on
            skip_start.discard(e["side"])
            e = dict(e, kind="slip_end")     # lands sticking: the slide ends at the landing
        if e["kind"] == "slip_start":
            if e["side"] in skip_start:
                skip_start.discard(e["side"])
                continue
            open_slip[e["side"]] = e
            n_flick[e["side"]] = 0
        elif e["kind"] in ("slip_end", "foot_off") and e["side"] in open_slip or (
                e["kind"] == "end" and open_slip and math.isfinite(t_fall)):
            sides = [e["side"]] if e["side"] in open_slip else list(open_slip)
            for side in sides:
                skip_start.discard(side)
                s0 = open_slip.pop(side)
                # a slide under way when the recording ends ends at the last captured frame: the simulation runs
                # on 4-8 ms (0.8-1.3 cm of a 1.3-1.9 m/s drag) that no marker frame holds
                t_end = min(e["time"], t_hi) if e["kind"] == "end" else e["time"]
                i_a = int(round(s0["time"] * SIM_RATE_HZ))
                i_b = min(int(round(t_end * SIM_RATE_HZ)), len(t_all) - 1)
                seg = xs[side][i_a:i_b + 1]
                seg = seg[np.isfinite(seg)]
                if seg.size < 2:
                    continue
                dx = seg - seg[0]
                vel = np.gradient(seg, 1.0 / SIM_RATE_HZ)
                stance = [ev for ev in log.events if ev["kind"] == "foot_strike" and ev["side"] == side
                          and ev["time"] <= s0["time"] + 1e-9]
                mu_here = stance[-1].get("mu") if stance else None
                slips.append({"side": side, "onset_s": round(tm(s0["time"]), 6), "end_s": round(tm(t_end), 6),
                              "end_kind": e["kind"], "distance_m": round(float(dx[-1]), 6),
                              "peak_distance_m": round(float(dx[np.argmax(np.abs(dx))]), 6),
                              "peak_velocity_m_s": round(float(vel[np.argmax(np.abs(vel))]), 5), "mu": mu_here,
                              "in_capture": bool(t_lo <= s0["time"] <= t_hi),
                              "after_fall": bool(s0["time"] > t_fall), "after_catch": bool(s0["time"] >= t_taut),
                              "through_fall": bool(s0["time"] <= t_fall < e["time"]),
                              "distance_at_fall_m": (round(float(xs[side][round(t_fall * SIM_RATE_HZ)] - seg[0]), 6)
                                                     if s0["time"] <= t_fall < e["time"] else None),
                              "contact_flickers": n_flick.get(side, 0),
                              "mean_normal_force_bw": round(float(np.mean(fn[side][i_a:i_b + 1])) / bw, 4)})
    return slips


def _truth_gait(log, t_lo) -> dict:
    """Speed, cycle time and double-stance fraction of the simulated gait, and the step and double-stance times
    after each side's heel strike (steps inside the capture)."""
    strikes = [e for e in log.events if e["kind"] == "foot_strike"]
    if len(strikes) >= 3:
        step_t = np.diff([e["time"] for e in strikes])
        step_x = np.diff([e["x_contact_m"] for e in strikes])
        speed = float(np.sum(step_x) / np.sum(step_t))
    else:
        speed = float("nan")
    ds = [e["time"] - s["time"] for s in strikes for e in log.events
          if e["kind"] == "foot_off" and 0 < e["time"] - s["time"] < 0.4]
    cycle = 2 * float(np.mean(np.diff([e["time"] for e in strikes]))) if len(strikes) > 1 else float("nan")
    # symmetry: step time and double stance after each side's heel strike (steps inside the capture)
    by_side = {}
    for a, b in zip(strikes[:-1], strikes[1:]):
        if a["time"] < t_lo:
            continue
        d = by_side.setdefault(a["side"], {"step_time_s": [], "double_stance_s": []})
        d["step_time_s"].append(round(b["time"] - a["time"], 6))
        off = [e["time"] - a["time"] for e in log.events if e["kind"] == "foot_off" and 0 < e["time"] - a["time"] <
               b["time"] - a["time"]]
        if off:
            d["double_stance_s"].append(round(off[0], 6))
    return {"speed_m_s": round(speed, 4), "cycle_s": round(cycle, 4),
            "double_stance_fraction": round(2 * float(np.mean(ds)) / cycle, 4) if ds else None,
            "after_strike": by_side}


def _truth_failure(log, p, fall: dict, tm) -> dict:
    """The failure of a fall: time, reason, phase, hip height, and the end of the collapse into the harness."""
    t_all = log.time
    catch = next((e for e in reversed(log.events) if e["kind"] == "end"), None) or next(
        (e for e in log.events if e["kind"] == "harness_catch"), None)
    i_f = int(np.searchsorted(t_all, fall["time"]))
    hip = segment_poses(log.q[i_f:], log.stance_right[i_f:], log.phi0[i_f:, 0], p)["hat"][0][:, 1]
    return {"time_s": round(tm(fall["time"]), 6), "reason": fall["reason"], "phase": str(fall["mode"]),
            "stance_side": fall["stance_side"], "touchdowns_before": fall["touchdowns"],
            "hip_height_at_failure_m": round(float(fall["hip_height_m"]), 4),
            "end_s": round(tm(t_all[-1]), 6), "end_reason": catch["reason"] if catch else log.message,
            "hip_drop_to_end_m": round(float(hip[0] - hip[-1]), 4),
            "note": "after the failure the joints are only viscous (the subject no longer holds a posture) "
                    "and the body falls until the harness rope is taut; the rope then catches the hip "
                    "(harness) and the recording ends when it holds the body",
            "slides_note": "slides with after_fall start after the failure (the collapse: no gait, the joints viscous) "
                           "and those with after_catch after the rope became taut; in the collapse an impact of one "
                           "rigid foot can lift the other for under a sample (a contact flicker, 0.01-0.2 ms), which "
                           "no lab system resolves: a slide goes on through it (contact_flickers), and its slip "
                           "coordinate is kept continuous through the landing's reset of the rolling reference"}


def _truth_frames(log, p, frames, t_cap0, fforces) -> dict:
    """The truth per motion frame: time (mocap, s), joint angles, slip coordinate, stance side and mode, centre of
    mass, foot forces, joint torques and the harness rope's tension."""
    t_all = log.time
    q = log.q[frames]
    com = segment_poses(log.q[frames], log.stance_right[frames], log.phi0[frames, 0], p)["com"][0]
    return {
        "time_s": _r(t_all[frames] - t_cap0, 4),
        "q_rad": _r(q[:, :7], 6),
        "x_s_m": _r(q[:, 7], 6),
        "stance_side": ["right" if r else "left" for r in log.stance_right[frames]],
        "mode": [str(m) for m in (log.mode[i] for i in frames)],
        "com_m": _r(com, 5),
        "force_left_N": _r(fforces["left"][frames], 3),
        "force_right_N": _r(fforces["right"][frames], 3),
        "torque_Nm": _r(log.u[frames], 3),
        "harness_N": _r(np.zeros(frames.size) if log.harness is None else log.harness[frames], 3),
    }


def _truth_harness(log, p, harness: dict, tm) -> dict:
    """The harness channel and rope of the truth: offset, noise, peak (N, body weights), taut time, rope model."""
    bw = p.total_mass * p.gravity
    return {
        "channel": HARNESS_LABEL, "unit": "N", "analog_rate_hz": SIM_RATE_HZ,
        "offset_n": round(harness["offset_n"], 4), "noise_n": HARNESS_NOISE_N,
        "peak_n": round(harness["peak_n"], 3), "peak_bw": round(harness["peak_n"] / bw, 4),
        "peak_time_s": None if harness["peak_time_sim_s"] is None else round(tm(harness["peak_time_sim_s"]), 6),
        "taut_time_s": next((round(tm(e["time"]), 6) for e in log.events if e["kind"] == "harness_catch"), None),
        "slack_m": harness_slack_m(p), "stiffness_n_per_m": round(bw / harness_stretch_m(p), 3),
        "damping_ratio": HARNESS_DAMPING_RATIO,
        "model": "a rope to an overhead trolley: slack until the hip has dropped slack_m below its height at the "
                 "failure, then a vertical spring-damper on the hip (hybrid.harness_force); the channel is its "
                 "tension plus the load cell's zero offset and noise",
    }
