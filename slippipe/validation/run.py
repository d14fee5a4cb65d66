"""Validate one trial from arrays: fit, simulate, compare (issue 12; paper Secs. 2.2-2.4, 3.2-3.3, 5).

:func:`validate_trial` takes a :class:`TrialData` (measured q in model.md §1.2 conventions,
the recorded phases, per-foot sagittal GRF) and a :class:`~slippipe.validation.subject.SubjectModel`,
and returns a :class:`Validation`: the fitted constraints, the closed-loop hybrid simulation
and the metrics, printable, with :meth:`Validation.summary` and :meth:`Validation.to_group`
(the ``/model`` group with the names of issue 12).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from slippipe.control.constraints import Q_LABELS
from slippipe.control.controllers import Gains
from slippipe.control.hybrid import DS_KINDS, SS_KINDS, HybridOptions, simulate_hybrid
from slippipe.errors import ParameterError
from slippipe.validation.metrics import (N_NORMALIZED, force_metrics, q_metrics, rcof_window_stats, resample_window,
                                         rmse)
from slippipe.validation.subject import SubjectModel
from slippipe.validation.compare import _NO_PEAK, _frame_average, phase_force_peaks, slip_distance_series
from slippipe.validation.ds_forces import _NO_XI2, ds_momentum_balance
from slippipe.validation.falls import CAUGHT, FELL, NOT_FAILED, UNMODELLED, harness_catch_time, judge_falls, unmodelled_slide
from slippipe.validation.phases import (FN_LIMIT_BW, FN_PEAK_RATIO_MAX, MIN_PHASE_SAMPLES, RCOF_FN_MIN_BW, TrialData,
                                        ValidateOptions, _derivatives, _outputs, build_phases, inverse_dynamics_grf,
                                        surface_velocity, touchdown_end_point)
from slippipe.validation.result import Validation, _nanstat

__all__ = ["TrialData", "ValidateOptions", "Validation", "validate_trial", "inverse_dynamics_grf",
           "build_phases", "MIN_PHASE_SAMPLES", "FN_LIMIT_BW", "FN_PEAK_RATIO_MAX", "RCOF_FN_MIN_BW",
           "slip_distance_series", "phase_force_peaks", "surface_velocity", "touchdown_end_point"]


def validate_trial(data: TrialData, subject: SubjectModel, options: ValidateOptions = ValidateOptions()) -> Validation:
    """Fit, simulate and compare one trial (issue 12 steps 2-5).

    The named steps: the options checked, the recorded phases fitted (:func:`build_phases`), the closed loop
    simulated, the constraints used and the predicted series collected, then the comparisons with the recording
    (joint angles, forces, impulses, RCOF, slips, force peaks, the double stances' momentum balance) and the
    ``/model/phases`` table and metrics.

    Parameters
    ----------
    data : TrialData
    subject : SubjectModel
    options : ValidateOptions

    Returns
    -------
    Validation
    """
    _check_options(options)
    state = SimpleNamespace(data=data, subject=subject, options=options)
    for step in _STEPS[:-1]:
        step(state)
    return _STEPS[-1](state)


def _check_options(options: ValidateOptions) -> None:
    """Refuse option values :class:`ValidateOptions` cannot run with (ParameterError naming the option)."""
    if options.start not in ("recorded", "chain"):
        raise ParameterError(f"start: expected 'recorded' or 'chain', got {options.start!r}")
    if options.ds_forces not in ("measured", "off"):
        raise ParameterError(f"ds_forces: expected 'measured' or 'off', got {options.ds_forces!r}")
    if not (math.isfinite(float(options.ds_force_weight)) and float(options.ds_force_weight) > 0):
        raise ParameterError(f"ds_force_weight: must be > 0, got {options.ds_force_weight!r}")
    if options.ds_start not in ("momentum-line", "gradient"):
        raise ParameterError(f"ds_start: expected 'momentum-line' or 'gradient', got {options.ds_start!r}")
    if options.ds_law not in ("weighted", "r_u", "qp"):
        raise ParameterError(f"ds_law: expected 'weighted', 'r_u' or 'qp', got {options.ds_law!r}")
    if options.gamma != "auto":
        g = float(options.gamma)
        if not (math.isfinite(g) and g >= 0):
            raise ParameterError(f"gamma: must be >= 0 or 'auto', got {options.gamma!r}")


def _step_simulate(state) -> None:
    """Run the closed loop through every chain (phase specs from the fits)."""
    data, options, subject = state.data, state.options, state.subject
    p = subject.params
    weight = p.total_mass * p.gravity
    problems: list = []
    chains, fits, r_u, r_src, U, phases, deriv, w_u = build_phases(data, subject, options, problems)
    hopts = HybridOptions(gains=Gains(options.kp, options.kd), switch=options.switch, dt=options.dt,
                          mu_s=options.mu_s, restart=options.restart,
                          start_measured=("S1", "S3", "S4") if options.start == "recorded"
                          and not options.hybrid_invariant else ())
    # start="recorded": every phase starts from its recorded state, the double stances too. A double stance
    # entered through the model's impact map starts 5-8 rad/s off the measured joint rates (the rigid circle foot
    # stops at once where the heel pad decelerates over tens of ms), and the phase's constraint re-tied to that
    # state asks for 700-1400 rad/s^2 at both ends of a 60-100 ms phase: 2.1-6.9 BW on the public walks
    # (docs/validate.md, "Forces"). The impact of each simulated strike is still computed and stored
    # (/model/impacts, used = 0); it is not sampled into the force series.
    if options.start == "recorded" and not options.hybrid_invariant:
        hopts = HybridOptions(gains=hopts.gains, switch=hopts.switch, dt=hopts.dt, mu_s=hopts.mu_s,
                              restart=hopts.restart, start_measured=("S1", "S2", "S3", "S4"))
    sims = []
    for chain in chains:
        sims.append(simulate_hybrid(chain, p, options=hopts))
    # a model fall (|q1| guard) where the recording falls too is the model agreeing with it, not a failure
    # (and a failure after the harness caught the recorded body: the model has no harness)
    state.t_catch = harness_catch_time(data.harness, weight)
    # (and a failure after the recording starts a slide the model does not have: its foot sticks)
    state.slide = unmodelled_slide(data.slides, data.slips)
    state.fall_notes = judge_falls(sims, data.time, np.asarray(data.q, dtype=float)[:, 0], t_catch=state.t_catch,
                                   slide=state.slide)
    state.chains, state.deriv, state.fits, state.p = chains, deriv, fits, p
    state.phases, state.problems, state.r_src, state.r_u = phases, problems, r_src, r_u
    state.sims, state.w_u, state.weight = sims, w_u, weight


def _step_constraints_used(state) -> None:
    """The constraint each phase ran with (after the ``--gamma auto`` choice), per phase."""
    fits, options, phases, sims = state.fits, state.options, state.phases, state.sims
    # --- constraints actually used
    constraints = {}
    records = {}
    for sim in sims:
        for rec in sim.phases:
            records[rec.name] = rec
    for ph in phases:
        rec = records.get(ph.name)
        ci = rec.candidate if rec is not None else 0
        gamma, vc, fit = fits[ph.name][ci]
        constraints[ph.name] = {
            "alpha": vc.alpha_all[1:], "alpha_all": vc.alpha_all, "theta_range": (vc.theta_plus, vc.theta_minus),
            "gamma": gamma, "rmse_rad": fit.rmse, "parametrization": vc.parametrization,
            "outputs": [Q_LABELS[i] for i in _outputs(ph.kind, options.ds_law)], "kind": ph.kind, "mode": vc.mode,
            "order": vc.order, "grf_measured": ph.force_table, "force_source": ph.force_source}
    state.constraints, state.records = constraints, records


def _step_predicted_series(state) -> None:
    """The simulated series of all chains, and the recorded clock of each sample."""
    chains, phases, records, sims = state.chains, state.phases, state.records, state.sims
    # --- predicted series
    pieces = {k: [] for k in ("time", "q", "qdot", "grf", "phase", "stance_side", "u", "x_s", "condition", "cx",
                              "tracking_residual")}
    spec_by_name = {s.name: s for chain in chains for s in chain}
    mu_source = {ph.name: ph.mu_source for ph in phases}
    chains_first = {chain[0].name: chain[0] for chain in chains}
    for sim in sims:
        names = np.array([sim.phases[i].name for i in sim.phase_index])
        pieces["time"].append(sim.time)
        pieces["q"].append(sim.q[:, :7])
        pieces["qdot"].append(sim.qdot[:, :7])
        pieces["grf"].append(sim.forces)
        pieces["phase"].append(names)
        pieces["stance_side"].append(np.array([spec_by_name[n].stance_side for n in names]))
        pieces["u"].append(sim.u)
        pieces["x_s"].append(sim.q[:, 7:9])
        pieces["condition"].append(sim.condition)
        pieces["tracking_residual"].append(sim.tracking_residual if sim.tracking_residual is not None
                                           else np.zeros(sim.time.size))
        pieces["cx"].append(sim.contact_x)
    predicted = {k: np.concatenate(v) for k, v in pieces.items()}
    cx = predicted.pop("cx")
    # the recorded clock: each simulated phase mapped linearly onto its recorded interval
    t_rec = np.empty_like(predicted["time"])
    segment = np.zeros(predicted["time"].size, dtype=int)
    seg = -1
    for name in dict.fromkeys(predicted["phase"]):
        m = predicted["phase"] == name
        rec = records[name]
        if rec.restarted or seg < 0 or spec_by_name[name] is chains_first.get(name):
            seg += 1
        dur_sim = max(rec.t_end - rec.t_start, 1e-12)
        frac = 1.0 if rec.status == "ok" else rec.completed_fraction
        if rec.status in (FELL, CAUGHT, UNMODELLED):  # the model's clock is the recording's up to the fall (both start together)
            frac = dur_sim / max(rec.t_end_recorded - rec.t_start_recorded, 1e-12)
        t_rec[m] = rec.t_start_recorded + (predicted["time"][m] - rec.t_start) / dur_sim * frac * (
            rec.t_end_recorded - rec.t_start_recorded)
        segment[m] = seg
    predicted["time_recorded"] = t_rec
    predicted["segment"] = segment
    state.cx, state.mu_source, state.predicted, state.spec_by_name = cx, mu_source, predicted, spec_by_name
    state.t_rec = t_rec


def _step_recorded_clock(state) -> None:
    """``model_on``: the model's series on recorded times, phase by phase."""
    data, predicted, t_rec = state.data, state.predicted, state.t_rec
    # --- the model on the recorded clock (phase by phase, NaN where a phase was not reached)
    names_in_order = list(dict.fromkeys(predicted["phase"]))
    phase_rows = {n: np.flatnonzero(predicted["phase"] == n) for n in names_in_order}

    def model_on(tq, values, names=None):
        tq = np.atleast_1d(np.asarray(tq, dtype=float))
        vals = values.reshape(values.shape[0], -1)
        out = np.full((tq.size, vals.shape[1]), np.nan)
        for n in (names_in_order if names is None else names):
            rows = phase_rows.get(n)
            if rows is None or rows.size < 2:
                continue
            tr = t_rec[rows]
            inside = (tq >= tr[0] - 1e-9) & (tq <= tr[-1] + 1e-9)
            if inside.any():
                for j in range(vals.shape[1]):
                    out[inside, j] = np.interp(tq[inside], tr, vals[rows, j])
        return out if values.ndim > 1 else out[:, 0]

    stance_data = np.asarray(data.stance).astype(str)
    state.model_on, state.names_in_order = model_on, names_in_order
    state.phase_rows, state.stance_data = phase_rows, stance_data


def _step_joint_windows(state) -> None:
    """Joint angles over normalized steps (strike to strike), single and double stances."""
    chains, data, model_on, predicted = state.chains, state.data, state.model_on, state.predicted
    problems, spec_by_name, stance_data = state.problems, state.spec_by_name, state.stance_data
    # --- joint angles over normalized windows: one window per relabelled step (strike to strike)
    seq = [(s.t_start, s.t_end, s.stance_side, ci, s.name) for ci, chain in enumerate(chains) for s in chain]
    starts = [i for i in range(1, len(seq)) if seq[i][2] != seq[i - 1][2] and seq[i][3] == seq[i - 1][3]]
    mw, xw = [], []
    for a, b in zip(starts[:-1], starts[1:]):
        if any(seq[k][3] != seq[a][3] for k in range(a, b)):
            continue
        t0, t1 = seq[a][0], seq[b][0]
        names = [seq[k][4] for k in range(a, b)]
        side = seq[a][2]
        m = (data.time >= t0 - 1e-9) & (data.time <= t1 + 1e-9) & (stance_data == side)
        grid = np.linspace(t0, t1, N_NORMALIZED)
        xw.append(resample_window(data.time[m], data.q[m], t0, t1))
        mw.append(model_on(grid, predicted["q"], names))
    mw_ss, xw_ss, mw_ds, xw_ds = [], [], [], []
    for nm, spec in spec_by_name.items():
        m = (data.time >= spec.t_start - 1e-9) & (data.time <= spec.t_end + 1e-9) & (stance_data == spec.stance_side)
        grid = np.linspace(spec.t_start, spec.t_end, N_NORMALIZED)
        (mw_ss if spec.kind in SS_KINDS else mw_ds).append(model_on(grid, predicted["q"], [nm]))
        (xw_ss if spec.kind in SS_KINDS else xw_ds).append(resample_window(data.time[m], data.q[m], spec.t_start,
                                                                           spec.t_end))
    qm = q_metrics(mw, xw)
    if not mw:  # no complete step (strike to strike): fall back to the phases themselves
        qm = q_metrics(mw_ss + mw_ds, xw_ss + xw_ds)
        problems.append("no complete step (strike to strike) in a simulated chain: joint-angle metrics over phases")
    q_ss = q_metrics(mw_ss, xw_ss)
    q_ds = q_metrics(mw_ds, xw_ds)
    state.q_ds, state.q_ss, state.qm = q_ds, q_ss, qm


def _step_q1_real_time(state) -> None:
    """q1 in real time over each simulated segment (a restart re-synchronizes the clock)."""
    data, predicted, stance_data = state.data, state.predicted, state.stance_data
    # --- q1 in real time (the simulation clock of each segment; a restart re-synchronizes it)
    err = []
    for sgi in np.unique(predicted["segment"]):
        rows = np.flatnonzero(predicted["segment"] == sgi)
        ts = predicted["time"][rows]
        keep = np.r_[True, np.diff(ts) > 0]
        rows, ts = rows[keep], ts[keep]
        if rows.size < 2:
            continue
        mm = (data.time >= ts[0]) & (data.time <= ts[-1])
        i_near = rows[np.clip(np.searchsorted(ts, data.time[mm]), 0, rows.size - 1)]
        same = predicted["stance_side"][i_near] == stance_data[mm]
        q1s = np.interp(data.time[mm], ts, predicted["q"][rows, 0])
        err.append((q1s - data.q[mm, 0])[same])
    err = np.concatenate(err) if err else np.array([])
    q1_rt = math.degrees(rmse(err, 0.0 * err)) if err.size else float("nan")
    state.q1_rt = q1_rt


def _step_force_comparison(state) -> None:
    """Forces per side on the frame clock: model, inverse dynamics, marker COM against the plates."""
    data, deriv, model_on, names_in_order = state.data, state.deriv, state.model_on, state.names_in_order
    options, p, phases, predicted = state.options, state.p, state.phases, state.predicted
    r_u, spec_by_name, w_u, weight = state.r_u, state.spec_by_name, state.w_u, state.weight
    # --- GRF per side on the frame clock (recorded clock of the model)
    t_f = data.time
    pred_side = {s: np.full((t_f.size, 2), np.nan) for s in ("left", "right")}
    for nm in names_in_order:
        spec = spec_by_name[nm]
        other = "left" if spec.stance_side == "right" else "right"
        f = model_on(t_f, predicted["grf"], [nm])
        ok = np.isfinite(f[:, 1])
        pred_side[spec.stance_side][ok] = f[ok, :2]
        pred_side[other][ok] = f[ok, 2:]
    in_sim = np.isfinite(pred_side["left"][:, 1]) | np.isfinite(pred_side["right"][:, 1])
    # inverse dynamics and marker-COM baselines on the frame clock
    id_side = {s: np.full((t_f.size, 2), np.nan) for s in ("left", "right")}
    com_side = {s: np.full((t_f.size, 2), np.nan) for s in ("left", "right")}
    com_acc = None
    if data.com is not None and np.isfinite(data.com).any():
        _, com_acc = _derivatives(t_f, np.asarray(data.com, dtype=float))
    for ph in phases:
        qd, qdd = deriv[ph.name]
        other = "left" if ph.side == "right" else "right"
        for k, i in enumerate(ph.idx):
            f, _ = inverse_dynamics_grf(data.q[i], qd[k], qdd[k], p, kind=ph.kind, r_u=r_u,
                                        torque_weights=w_u if options.ds_law == "weighted" else None)
            id_side[ph.side][i] = f[:2]
            id_side[other][i] = f[2:] if ph.kind in DS_KINDS else (0.0, 0.0)
            if com_acc is not None and ph.kind in SS_KINDS:
                com_side[ph.side][i] = p.total_mass * np.array([com_acc[i, 0], com_acc[i, 1] + p.gravity])
                com_side[other][i] = (0.0, 0.0)
    meas_side = {}
    for s in ("left", "right"):
        if s in data.grf:
            tg, fx, fn = data.grf[s]
            meas_side[s] = np.c_[_frame_average(tg, fx, t_f), _frame_average(tg, fn, t_f)]
    sim_phase_mask = in_sim

    def pooled(src, col, mask_extra=None, need_id=True):
        a, b = [], []
        for s, meas in meas_side.items():
            m = np.isfinite(meas[:, col]) & np.isfinite(src[s][:, col]) & sim_phase_mask
            m &= np.isfinite(pred_side[s][:, col])
            if need_id:
                m &= np.isfinite(id_side[s][:, col])
            if mask_extra is not None:
                m &= mask_extra
            a.append(src[s][m, col])
            b.append(meas[m, col])
        if not a:
            return float("nan"), float("nan"), 0
        return force_metrics(np.concatenate(a), np.concatenate(b), weight_n=weight)

    # The comparison frames: single stance, where the model's inverse dynamics is determinate (in double
    # stance the split between the feet of a measured motion that does not close the model's chain is not),
    # so model, inverse dynamics and marker COM are compared on the same frames; *_all adds the double stance
    # frames of the simulation.
    ss_frames = np.zeros(t_f.size, dtype=bool)
    for ph in phases:
        if ph.kind in SS_KINDS:
            ss_frames[ph.idx] = True
    fn_rmse, fn_r, n_fn = pooled(pred_side, 1, ss_frames)
    fx_rmse, fx_r, _ = pooled(pred_side, 0, ss_frames)
    fn_id, fn_r_id, _ = pooled(id_side, 1, ss_frames)
    fx_id, fx_r_id, _ = pooled(id_side, 0, ss_frames)
    fn_all, fn_r_all, _ = pooled(pred_side, 1, None, need_id=False)
    fn_ss, fn_r_ss, fn_id_ss, fn_r_id_ss = fn_rmse, fn_r, fn_id, fn_r_id
    if com_acc is not None:
        fn_com, fn_r_com, _ = pooled(com_side, 1, ss_frames & np.isfinite(com_side["left"][:, 1]))
    else:
        fn_com = fn_r_com = float("nan")
    state.fn_all, state.fn_com, state.fn_id, state.fn_id_ss = fn_all, fn_com, fn_id, fn_id_ss
    state.fn_r, state.fn_r_all, state.fn_r_com, state.fn_r_id = fn_r, fn_r_all, fn_r_com, fn_r_id
    state.fn_r_id_ss, state.fn_r_ss, state.fn_rmse, state.fn_ss = fn_r_id_ss, fn_r_ss, fn_rmse, fn_ss
    state.fx_id, state.fx_r, state.fx_r_id, state.fx_rmse = fx_id, fx_r, fx_r_id, fx_rmse
    state.meas_side, state.n_fn, state.pred_side, state.t_f = meas_side, n_fn, pred_side, t_f


def _step_force_windows(state) -> None:
    """Impulses over tenths of each phase, model against plates."""
    data, names_in_order, phase_rows, predicted = state.data, state.names_in_order, state.phase_rows, state.predicted
    spec_by_name, t_rec, weight = state.spec_by_name, state.t_rec, state.weight
    # --- impulses over tenths of each simulated phase (recorded clock): the mean F_n over each window, model
    # against plates, for both feet; every sample is in a window, and an impact transient a few ms off in time
    # is compared through its impulse instead of sample by sample
    from scipy.integrate import trapezoid as _trapz

    win_err = []
    for nm in names_in_order:
        rows = phase_rows[nm]
        if rows.size < 3:
            continue
        spec = spec_by_name[nm]
        other = "left" if spec.stance_side == "right" else "right"
        tt = t_rec[rows]
        edges = np.linspace(tt[0], tt[-1], 11)
        for side, col in ((spec.stance_side, 1), (other, 3)):
            if side not in data.grf:
                continue
            tg, _, fn_p = (np.asarray(a, dtype=float) for a in data.grf[side])
            for a, b in zip(edges[:-1], edges[1:]):
                g = np.linspace(a, b, 33)
                meas = np.interp(g, tg, fn_p, left=np.nan, right=np.nan)
                if b <= a or not np.all(np.isfinite(meas)):
                    continue
                model = np.interp(g, tt, predicted["grf"][rows, col])
                win_err.append(float(_trapz(model - meas, g)) / (b - a) / weight)
    fn_window = float(np.sqrt(np.mean(np.square(win_err)))) if win_err else float("nan")
    state.fn_window = fn_window


def _step_rcof_early_stance(state) -> None:
    """RCOF over early stance per plate contact, model against plates."""
    data, pred_side, t_f, weight = state.data, state.pred_side, state.t_f, state.weight
    # --- RCOF over early stance (strike to 25 % of the plate contact), per plate contact
    rcof_err, rcof_rows = [], []
    for s, (tg, fx, fn) in data.grf.items():
        tg = np.asarray(tg, dtype=float)
        on = np.isfinite(fn) & (np.asarray(fn) > 0.1 * weight)
        if not on.any():
            continue
        edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            t0, t1 = tg[a], tg[b - 1]
            if t1 - t0 < 0.2:
                continue
            te = t0 + 0.25 * (t1 - t0)
            mean_x, peak_x = rcof_window_stats(tg, fx, fn, t0, te, fn_min=0.1 * weight)
            mean_m, peak_m = rcof_window_stats(t_f, pred_side[s][:, 0], pred_side[s][:, 1], t0, te, fn_min=0.1 * weight)
            rcof_rows.append({"side": s, "t_strike": t0, "rcof_mean_exp": mean_x, "rcof_peak_exp": peak_x,
                              "rcof_mean_model": mean_m, "rcof_peak_model": peak_m})
            if np.isfinite(peak_m) and np.isfinite(peak_x):
                rcof_err.append(peak_m - peak_x)
    state.rcof_err, state.rcof_rows = rcof_err, rcof_rows


def _step_slips(state) -> None:
    """The model's slides against the recorded slips."""
    cx, data, predicted, spec_by_name = state.cx, state.data, state.predicted, state.spec_by_name
    # --- slips
    slip_err = []
    slip_rows = []
    side_of_sample = predicted["stance_side"]
    for sl in data.slips:
        s = sl["side"]
        t_td = sl.get("strike_time", sl.get("t_start"))
        in_slip = [nm for nm, sp in spec_by_name.items() if sp.kind in ("S3", "S4") and sp.t_start < sl["t_end"] + 0.05
                   and sp.t_end > sl["t_start"] - 0.05]
        # the foot's contact point over the simulated slip phases in which it is on the floor (both feet in
        # S4; the stance foot in S3), phase by phase: a phase restarted from its measured state starts its
        # own contact abscissa, so the slide is the sum of the displacements within the phases
        d_model, v_peak, t_on, t_off = 0.0, 0.0, np.nan, np.nan
        for nm in in_slip:
            m = predicted["phase"] == nm
            both = spec_by_name[nm].kind == "S4"
            on = m & ((side_of_sample == s) | both)
            if on.sum() < 2:
                continue
            x_foot = np.where(side_of_sample[on] == s, cx[on, 0], cx[on, 1])
            tt = predicted["time"][on]
            d_model += float(x_foot[-1] - x_foot[0])
            step = np.r_[True, np.diff(tt) > 0]
            if step.sum() > 2:
                v_peak = max(v_peak, float(np.nanmax(np.abs(np.gradient(x_foot[step], tt[step])))))
            t_on = tt[0] if not np.isfinite(t_on) else t_on
            t_off = tt[-1]
        if not np.isfinite(t_on):
            continue
        row = {"side": s, "t_strike": t_td, "distance_exp_m": sl.get("distance_m", np.nan),
               "distance_model_m": abs(d_model), "peak_velocity_exp_m_s": sl.get("peak_velocity_m_s", np.nan),
               "peak_velocity_model_m_s": v_peak, "onset_exp": sl["t_start"],
               "stop_exp": sl["t_end"], "onset_model": float(t_on), "stop_model": float(t_off)}
        slip_rows.append(row)
        if np.isfinite(row["distance_exp_m"]):
            slip_err.append(row["distance_model_m"] - row["distance_exp_m"])
    state.slip_err, state.slip_rows = slip_err, slip_rows


def _step_force_outputs(state) -> None:
    """Slide series, model RCOF, peak forces per phase, impact rows."""
    cx, data, predicted, records = state.cx, state.data, state.predicted, state.records
    sims, spec_by_name, t_rec, weight = state.sims, state.spec_by_name, state.t_rec, state.weight
    # --- forces: slide of each foot, model RCOF, peak normal forces per phase and overall
    predicted["slip_distance"] = slip_distance_series(predicted["phase"], predicted["stance_side"], cx,
                                                      {n: sp.mode for n, sp in spec_by_name.items()})
    fn_cols = predicted["grf"][:, [1, 3]]
    with np.errstate(invalid="ignore", divide="ignore"):
        rcof = np.abs(predicted["grf"][:, [0, 2]]) / fn_cols
    predicted["rcof"] = np.where(fn_cols >= RCOF_FN_MIN_BW * weight, rcof, np.nan)
    meas_fn = {s: (np.asarray(v[0], dtype=float), np.asarray(v[2], dtype=float)) for s, v in data.grf.items()}
    peaks = phase_force_peaks(predicted, t_rec, records, meas_fn, weight)
    impact_rows = []
    for sim in sims:
        for imp in sim.impacts:
            before = imp["stance_side_before"]
            other = "left" if before == "right" else "right"
            for k, (foot, role) in enumerate(((before, "trailing"), (other, "leading"))):
                impact_rows.append({"time": float(imp["time"]),
                                    "time_recorded": float(spec_by_name[imp["phase"]].t_start),
                                    "phase": imp["phase"], "foot": foot, "role": role,
                                    "impulse_x_n_s": float(imp["impulses"][2 * k]),
                                    "impulse_n_n_s": float(imp["impulses"][2 * k + 1]),
                                    "used": float(imp["used"]), "outcome": imp["outcome"]})
    state.impact_rows, state.peaks = impact_rows, peaks


def _step_momentum_balance(state) -> None:
    """xi2 over each double stance, the model against the recording."""
    data, deriv, p, phase_rows = state.data, state.deriv, state.p, state.phase_rows
    phases, predicted, records, t_rec = state.phases, state.predicted, state.records, state.t_rec
    # --- xi2 over each double stance, the model against the recording (recorded clock)
    by_phase = {ph.name: ph for ph in phases}
    balance = {}
    for ph in phases:
        rows = phase_rows.get(ph.name)
        # not across the harness catch (the recorded exit is then held by a force the model does not have) nor an
        # unmodelled slide
        caught = ph.t0 < state.t_catch < ph.t1 or ph.t0 < state.slide[0] < ph.t1
        if ph.kind in DS_KINDS and rows is not None and rows.size >= 2 and records[ph.name].status == "ok" \
                and not caught:
            balance[ph.name] = ds_momentum_balance(ph, data, deriv[ph.name][0], t_rec[rows], predicted["q"][rows],
                                                   predicted["qdot"][rows], p)
    state.balance, state.by_phase = balance, by_phase


def _step_phase_table(state) -> None:
    """The ``/model/phases`` rows."""
    balance, by_phase, constraints, mu_source = state.balance, state.by_phase, state.constraints, state.mu_source
    peaks, sims, spec_by_name = state.peaks, state.sims, state.spec_by_name
    # --- phases table
    table = []
    for sim in sims:
        for rec in sim.phases:
            table.append({"name": rec.name, "kind": rec.kind, "mode": rec.mode, "status": rec.status,
                          "t_start_recorded": rec.t_start_recorded, "t_end_recorded": rec.t_end_recorded,
                          "t_start": rec.t_start, "t_end": rec.t_end, "completed_fraction": rec.completed_fraction,
                          "duration_ratio": rec.duration_ratio, "timing_error_s": (rec.t_end - rec.t_start)
                          - (rec.t_end_recorded - rec.t_start_recorded), "theta_progress": rec.theta_progress,
                          "max_condition": rec.max_condition, "gamma": constraints[rec.name]["gamma"],
                          "restarted": float(rec.restarted), "failure": rec.failure,
                          "failure_time": rec.failure_time, "transition": rec.transition,
                          "touchdown_clearance_m": rec.touchdown_clearance_m, "end_reason": rec.end_reason,
                          "tracking_rms": rec.tracking_rms, "output_rms_rad": rec.output_rms,
                          "mu": spec_by_name[rec.name].mu if rec.kind in ("S3", "S4") else float("nan"),
                          "mu_source": mu_source.get(rec.name, ""), **peaks["phases"].get(rec.name, _NO_PEAK),
                          "force_source": by_phase[rec.name].force_source if rec.name in by_phase else "",
                          **balance.get(rec.name, _NO_XI2)})
    state.table = table


def _step_metrics(state) -> Validation:
    """The ``/model/metrics`` attributes, and the result."""
    balance, constraints, data, fn_all = state.balance, state.constraints, state.data, state.fn_all
    fn_com, fn_id, fn_id_ss, fn_r = state.fn_com, state.fn_id, state.fn_id_ss, state.fn_r
    fn_r_all, fn_r_com, fn_r_id, fn_r_id_ss = state.fn_r_all, state.fn_r_com, state.fn_r_id, state.fn_r_id_ss
    fn_r_ss, fn_rmse, fn_ss, fn_window = state.fn_r_ss, state.fn_rmse, state.fn_ss, state.fn_window
    fx_id, fx_r, fx_r_id, fx_rmse = state.fx_id, state.fx_r, state.fx_r_id, state.fx_rmse
    impact_rows, meas_side, n_fn, options = state.impact_rows, state.meas_side, state.n_fn, state.options
    peaks, phases, predicted, problems = state.peaks, state.phases, state.predicted, state.problems
    q1_rt, q_ds, q_ss, qm = state.q1_rt, state.q_ds, state.q_ss, state.qm
    r_src, r_u, rcof_err, rcof_rows = state.r_src, state.r_u, state.rcof_err, state.rcof_rows
    sims, slip_err, slip_rows, subject = state.sims, state.slip_err, state.slip_rows, state.subject
    table, w_u = state.table, state.w_u
    ss = [r for r in table if r["kind"] in SS_KINDS]
    completed = min((r["completed_fraction"] for r in table if r["status"] not in (CAUGHT, UNMODELLED) or
                     np.isfinite(r["completed_fraction"])), default=float("nan"))
    ss_ok = float(np.mean([r["completed_fraction"] >= 0.9 for r in ss])) if ss else float("nan")
    dr = [r["duration_ratio"] for r in ss if np.isfinite(r["duration_ratio"])]
    failures = [f"{r.name} at t = {r.failure_time:.3f} s: {r.failure}" for sim in sims for r in sim.phases
                if r.status not in NOT_FAILED]
    metrics = {
        "q_rmse_deg": qm["q_rmse_deg"], "q_r": qm["q_r"], "q_nrmse": qm["q_nrmse"],
        "q_peak_timing_pct": qm["q_peak_timing_pct"], "q_mean_rmse_deg": qm["q_mean_rmse_deg"],
        "q_rmse_deg_ss": q_ss["q_rmse_deg"], "q_rmse_deg_ds": q_ds["q_rmse_deg"], "n_windows": qm["n_windows"],
        "q1_rmse_time_deg": q1_rt, "duration_ratio": float(np.median(dr)) if dr else float("nan"),
        "completed_fraction": completed, "ss_completed_fraction_ok": ss_ok,
        "fn_rmse_bw": fn_rmse, "fx_rmse_bw": fx_rmse, "fn_r": fn_r, "fx_r": fx_r, "n_force_samples": n_fn,
        "fn_rmse_bw_id": fn_id, "fn_r_id": fn_r_id, "fx_rmse_bw_id": fx_id, "fx_r_id": fx_r_id,
        "fn_rmse_bw_ss": fn_ss, "fn_r_ss": fn_r_ss, "fn_rmse_bw_id_ss": fn_id_ss, "fn_r_id_ss": fn_r_id_ss,
        "fn_rmse_bw_all": fn_all, "fn_r_all": fn_r_all,
        "fn_rmse_bw_com": fn_com, "fn_r_com": fn_r_com, "fn_window_rmse_bw": fn_window,
        "rcof_peak_error": float(np.mean(rcof_err)) if rcof_err else float("nan"),
        "rcof": {"contacts": rcof_rows},
        "slip_distance_error_m": float(np.mean(slip_err)) if slip_err else float("nan"),
        "slips": {"slips": slip_rows},
        "status": "ok" if not failures else "failed", "failure": "; ".join(failures),
        "falls": "; ".join(state.fall_notes), "n_phases_fell": sum(r["status"] == FELL for r in table),
        "n_phases_caught": sum(r["status"] == CAUGHT for r in table), "harness_catch_time": state.t_catch,
        "n_phases_unmodelled": sum(r["status"] == UNMODELLED for r in table),
        "unmodelled_slide_time": state.slide[0], "unmodelled_slide": state.slide[1],
        "n_phases": len(table), "r_u": list(map(float, r_u)), "r_u_source": r_src,
        "ds_torque_weights": list(map(float, w_u)),
        "q_fit_rmse_deg": float(np.degrees(np.mean([np.mean(c["rmse_rad"]) for c in constraints.values()]))),
        **peaks["metrics"], "fn_limit_bw": FN_LIMIT_BW, "fn_peak_ratio_max": FN_PEAK_RATIO_MAX,
        "rcof_fn_min_bw": RCOF_FN_MIN_BW, "n_impacts": len(impact_rows) // 2,
        "xi2_ds_error_median": _nanstat(np.median, [abs(v["xi2_exit_error"]) for v in balance.values()]),
        "xi2_ds_error_max": _nanstat(np.max, [abs(v["xi2_exit_error"]) for v in balance.values()]),
        "n_ds_pinned": int(sum(ph.force_table is not None for ph in phases)),
    }
    problems.extend(peaks["problems"])
    if not meas_side:
        problems.append("no plate GRF for either foot: force metrics are NaN")
    return Validation(trial_id=data.trial_id, subject=subject, options=options, constraints=constraints,
                      simulations=sims, metrics=metrics, phase_table=table, predicted=predicted, problems=problems,
                      impacts=impact_rows)


#: The steps of :func:`validate_trial`, in order (each reads and sets attributes of one namespace).
_STEPS = (
    _step_simulate,
    _step_constraints_used,
    _step_predicted_series,
    _step_recorded_clock,
    _step_joint_windows,
    _step_q1_real_time,
    _step_force_comparison,
    _step_force_windows,
    _step_rcof_early_stance,
    _step_slips,
    _step_force_outputs,
    _step_momentum_balance,
    _step_phase_table,
    _step_metrics,
)
