"""Stage ``validate``: virtual constraints, closed-loop hybrid simulation and the model against the experiment (issue 12).

The adapter between a trial file and :mod:`slippipe.validation`: it reads ``/coordinates`` (q, stance, x_s),
``/phases``, ``/slips``, ``/kinematics`` (joint centres, heading, sagittal rotation), ``/kinetics`` (per-foot
plate and in-shoe GRF, foot circle fits) and the root attributes (subject mass and height), builds the subject
model and the measured arrays, runs :func:`slippipe.validation.run.validate_trial`, returns ``{"model": Group}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..validation.measured import marker_com, parse_gamma, sagittal_grf
from .base import Stage, StageContext, StageParams, StageSkipped, check_option, param

__all__ = ["ValidateStage", "ValidateParams", "trial_data_from_context"]

_TABLES = ("winter", "deleva_m", "deleva_f")
_FOOT = ("auto", "circle", "rollover", "paper")


@dataclass(frozen=True)
class ValidateParams(StageParams):
    """Parameters of the validate stage (``slippipe validate --help``)."""

    order: int = param(12, help="Bezier order of the virtual constraints (a high order lets the fit follow the "
                       "measured curves with little smoothing; order 5 misses the measured accelerations at the "
                       "phase ends by 400-570 rad/s^2; docs/validate.md).", min=1, max=20)
    gamma: str = param("auto", help="Acceleration weight of the Eq. 9 fit (mean squared error in rad^2 plus gamma "
                       "times the mean squared d2h/ds2), or 'auto': per phase, the smallest of 1e-6, 3e-6, ..., "
                       "1e-3 for which the phase completes (the gamma used is stored per phase).")
    kp: float = param(400.0, help="Proportional gain of the output dynamics (1/s^2).", min=0.0)
    kd: float = param(40.0, help="Derivative gain of the output dynamics (1/s).", min=0.0)
    switch: str = param("events", help="Phase switching: at the recorded events, or at the model's own guards.",
                        choices=("events", "guards"))
    table: str = param("winter", help="Anthropometric table of the segment masses and inertias.",
                       choices=_TABLES, cli="--anthropometry")
    foot: str = param("auto", help="Foot circle (R, c): the trial's foot-frame circle fit when well conditioned "
                      "(auto), that fit or the shank-frame rollover fit (required), or the paper's "
                      "R = 0.22 m, c = (0.015, 0.096) m.", choices=_FOOT, cli="--foot-geometry")
    mass_kg: float | None = param(None, help="Body mass (kg): must agree with the trial's /subject mass within 2 % "
                                  "(one trial, one mass: re-ingest with --mass to change it). Default: /subject's.",
                                  min=5.0, max=400.0, cli="--mass")
    height_m: float | None = param(None, help="Body height (m): must agree with /subject's height within 2 %. "
                                   "Default: /subject's.", min=0.5, max=2.5, cli="--height")
    mu: float = param(0.3, help="Kinetic friction coefficient of sliding feet where the trial has no force under the "
                      "sliding foot (otherwise the median |F_x|/F_n over its recorded slip is used).", min=0.0)
    mu_s: float = param(0.8, help="Static friction coefficient of the friction-cone failure check.", min=0.0)
    dt: float = param(0.004, help="Integration step (s); 0.002 changes the metrics by < 0.05 deg, 0.001 BW.",
                      min=1e-4, max=0.01)
    hat: str = param("auto", help="HAT (trunk) angle for q3, q4: measured, or the pelvis angle when the trial has "
                     "no trunk markers (auto), or always the pelvis.", choices=("auto", "measured", "pelvis"),
                     cli="--hat-angle")
    ds_law: str = param("qp", help="Double-stance torques: weighted minimum norm tracking q_di exactly, the "
                        "paper's r_u^T u = 0, or qp: all seven joints tracked as well as the closed chain allows "
                        "with F_n >= 0 and the friction cone held (completes on real walks; tracking residual "
                        "reported).", choices=("weighted", "r_u", "qp"))
    start: str = param("recorded", help="Where each phase starts: recorded (every single stance and slip phase "
                       "from its recorded state, each double stance through the impact map of the simulated single "
                       "stance before it: phase-by-phase prediction), or chain (every phase from the simulated end "
                       "of the one before, through the transition maps; the recorded state only after a failure).",
                       choices=("recorded", "chain"))
    ds_forces: str = param("measured", help="Double stance with both feet's forces measured (plates, shoes): pin "
                           "the law's contact forces to them, or off (docs/validate.md).", choices=("measured", "off"))
    ds_force_weight: float = param(100.0, help="Weight of the measured forces (rad/s^2 per BW).", min=1e-6)
    hybrid_invariant: bool = param(False, help="Hybrid-invariant fits: the single stances fitted together with "
                                   "their end points tied to the impact map and impulsive ankle torques (nonlinear "
                                   "least squares), simulated with instantaneous double support (the recorded double "
                                   "stances are dropped).")


def trial_data_from_context(ctx: StageContext, *, hat: str = "auto"):
    """Measured arrays of one trial (:class:`slippipe.validation.run.TrialData`) and the subject inputs.

    Returns
    -------
    data : TrialData
    subject_inputs : dict
        Keyword arguments of :func:`slippipe.validation.subject.build_subject` (without the options).
    """
    from ..validation.run import TrialData

    coords = ctx.group("coordinates")
    time = np.asarray(coords["time"].data, dtype=float)
    q = np.asarray(coords["q"].data, dtype=float)
    if q.ndim != 2 or q.shape != (time.size, 7):
        raise StageSkipped(f"/coordinates/q has shape {q.shape}, expected ({time.size}, 7)")
    if not np.isfinite(q).any():
        raise StageSkipped("/coordinates/q is all NaN (no sagittal kinematics)")
    stance = np.asarray(coords["stance"].data).astype(str)
    kin = ctx.group("kinematics")
    hat_missing = np.isnan(q[:, 2:4]).all(axis=1) & np.isfinite(q[:, [0, 1, 4, 5, 6]]).all(axis=1)
    if hat == "pelvis" or (hat == "auto" and hat_missing.any()):
        from ..gait.segments import q_from_segment_angles

        sa = kin["segment_angles"] if "segment_angles" in kin else None
        if sa is None or "pelvis" not in sa:
            raise StageSkipped("q3/q4 need the HAT angle: no trunk markers and no pelvis angle in /kinematics")
        beta = {k: np.asarray(v.data, dtype=float) for k, v in sa.items.items()}
        beta["hat"] = beta["pelvis"]
        q_p = q_from_segment_angles(beta, stance)
        if q_p.shape == q.shape:
            rows = np.ones(len(q), dtype=bool) if hat == "pelvis" else hat_missing
            q = q.copy()
            q[rows, 2:4] = q_p[rows, 2:4]
            ctx.problem(f"validate: q3, q4 from the pelvis angle as the HAT angle on {int(rows.sum())} frames "
                        "(no trunk markers)" if hat == "auto" else "validate: q3, q4 from the pelvis angle (--hat-angle pelvis)")
    elif hat == "measured" and hat_missing.any():
        raise StageSkipped("q3/q4 are NaN (no trunk markers); use --hat-angle pelvis to take the pelvis angle as the HAT's")
    x_s = {sd: np.asarray(ch.data, dtype=float) for sd, ch in (coords["x_s"].items.items() if "x_s" in coords else ())}
    ph = ctx.group("phases")
    iv = ph["intervals"]
    intervals = tuple(zip(np.asarray(iv.columns["phase"]).astype(str), np.asarray(iv.columns["t_start"], float),
                          np.asarray(iv.columns["t_end"], float)))
    slips, slides = [], []
    sl = ctx.optional("slips")
    if sl is not None and hasattr(sl, "columns") and sl.n_rows:
        slides = [{"side": str(sl.columns["side"][i]), "t_start": float(sl.columns["t_start"][i]),
                   "t_end": float(sl.columns["t_end"][i]), "distance_m": float(sl.columns["distance_xs"][i])}
                  for i in range(sl.n_rows)]
        # /slips lists every slide; the model's slips (S3/S4) are the rows with model_phase
        model = (np.asarray(sl.columns["model_phase"], dtype=bool) if "model_phase" in sl.columns
                 else np.ones(sl.n_rows, dtype=bool))
        for i in np.flatnonzero(model):
            slips.append({"side": str(sl.columns["side"][i]), "strike_time": float(sl.columns["strike_time"][i]),
                          "t_start": float(sl.columns["t_start"][i]), "t_end": float(sl.columns["t_end"][i]),
                          "distance_m": float(sl.columns["distance_xs"][i]),
                          "peak_velocity_m_s": float(sl.columns["peak_velocity"][i]),
                          "direction": str(sl.columns["direction"][i]) if "direction" in sl.columns else ""})
    jc = kin["joint_centres"] if "joint_centres" in kin else (kin["points"] if "points" in kin else None)
    points = {k: np.asarray(v.data, dtype=float) for k, v in jc.items.items()} if jc is not None else {}
    heading = np.asarray(kin["heading"].data, dtype=float) if "heading" in kin else np.zeros(time.size)
    rot = np.asarray(kin["sagittal_rotation"].data, dtype=float) if "sagittal_rotation" in kin else None
    kin_time = np.asarray(kin["time"].data, dtype=float)
    # per-side sagittal GRF (force on the foot): F_x along the sagittal x axis, F_n vertical
    grf, grf_shoe = {}, {}
    foot_fits = {}
    kinetics = ctx.optional("kinetics")
    if kinetics is not None:
        for side in ("left", "right"):
            if side in kinetics and "grf" in kinetics[side]:
                tg = np.asarray(kinetics[side]["time"].data, dtype=float)
                F = np.asarray(kinetics[side]["grf"].data, dtype=float)
                grf[side] = sagittal_grf(tg, F, kin_time, heading)
            shoe = kinetics["shoe"] if "shoe" in kinetics else None
            if shoe is not None and side in shoe and "grf" in shoe[side]:  # in-shoe sensors, same frames
                tg, F = (np.asarray(shoe[side][k].data, dtype=float) for k in ("time", "grf"))
                grf_shoe[side] = sagittal_grf(tg, F, kin_time, heading)
        for name in ("circle", "rollover"):
            if name in kinetics:
                foot_fits[name] = dict(kinetics[name].attrs)
    # marker-COM in the sagittal frame
    sa = ({k: np.asarray(v.data, dtype=float) for k, v in kin["segment_angles"].items.items()}
          if "segment_angles" in kin else None)
    com = marker_com(points, rot, sa, time.size) if points else None
    data = TrialData(trial_id=str(ctx.root.get("trial_id", "trial")), time=time, q=q, stance=stance,
                     intervals=intervals, grf=grf, grf_shoe=grf_shoe, slips=tuple(slips), x_s=x_s, com=com,
                     harness=_harness(ctx), slides=tuple(slides))
    inputs = {"points": points, "foot_fits": foot_fits}
    return data, inputs


def _harness(ctx: StageContext):
    """The harness load cell ``(time, force)`` of the raw analog data (s, N), or None (none, or not in N)."""
    from ..gait.outcome import find_harness_channel

    if not ctx.has("raw"):
        return None
    analog = ctx.trial.analog
    if analog is None:
        return None
    labels = list(analog.attrs.get("labels", ()))
    units = list(analog.attrs.get("units", ()))
    i = find_harness_channel(labels)
    if i is None or (i < len(units) and units[i] not in ("N", "n", "")):
        return None
    return np.asarray(analog.time, dtype=float), np.asarray(analog.channels["data"].data, dtype=float)[:, i]


def subject_mass_height(ctx: StageContext, mass_kg: float | None, height_m: float | None):
    """The trial's one mass and height (``/subject``), checked against ``--mass``/``--height``.

    Returns
    -------
    mass_kg, height_m : float
        NaN where ``/subject`` has none and the option is not given.
    sources : dict
        ``mass``, ``height``: where each came from.

    Raises
    ------
    StageInputError
        An option that disagrees with ``/subject`` by more than 2 %: the kinetics were
        normalised by ``/subject``'s mass, so the trial would hold two masses.
    """
    from ..errors import StageInputError

    a = dict(ctx.group("subject").attrs)
    out, sources = [], {}
    for what, given, key, unit, opt in (("mass", mass_kg, "mass_kg", "kg", "--mass"),
                                         ("height", height_m, "height_m", "m", "--height")):
        have = float(a.get(key, float("nan")))
        src = str(a.get(f"{what}_source", "unknown"))
        if given is not None and math.isfinite(have) and abs(float(given) - have) > 0.02 * have:
            raise StageInputError(
                f"{ctx.path}: /subject {key} is {have:g} {unit} ({src}) and {opt} {float(given):g} {unit} disagrees by "
                f"more than 2 %; one trial has one {what}: re-ingest with `slippipe ingest {opt} "
                f"{float(given):g} --force`, or drop {opt}")
        if math.isfinite(have):
            out.append(have)
            est = " (an estimate)" if a.get(f"{what}_is_estimate") else ""
            sources[what] = f"/subject: {src}{est}"
        elif given is not None:
            out.append(float(given))
            sources[what] = f"{opt} (no {what} in /subject)"
        else:
            out.append(float("nan"))
            sources[what] = "unknown"
    return out[0], out[1], sources


class ValidateStage(Stage):
    """Bezier virtual constraints fitted per phase, the closed-loop hybrid simulation, and its errors."""

    name = "validate"
    version = 1
    reads = ("coordinates", "phases", "kinematics", "kinetics", "subject")
    optional = ("slips", "events", "steps", "calibration")
    owns = ("model",)
    Params = ValidateParams
    description = "virtual constraints, closed-loop hybrid simulation, model vs experiment"

    def run(self, ctx: StageContext, params: ValidateParams) -> dict:
        from ..validation.run import ValidateOptions, validate_trial
        from ..validation.subject import build_subject

        role = str(ctx.root.get("calibration_role", ""))
        if role:
            raise StageSkipped(f"a calibration trial ({role}): not a walk to validate")
        check_option("switch", params.switch, ("events", "guards"))
        check_option("anthropometry", params.table, _TABLES)
        check_option("foot-geometry", params.foot, _FOOT)
        gamma = parse_gamma(params.gamma)
        data, inputs = trial_data_from_context(ctx, hat=params.hat)
        mass, height, sources = subject_mass_height(ctx, params.mass_kg, params.height_m)
        subject = build_subject(mass_kg=mass, height_m=height, mass_source=sources["mass"],
                                height_source=sources["height"], table=params.table, foot_source=params.foot,
                                where=data.trial_id, **inputs)
        if subject.sources["foot"].startswith("paper") and params.foot == "auto":
            ctx.problem(f"validate: foot geometry from the paper ({subject.sources['foot']})")
        opts = ValidateOptions(order=params.order, gamma=gamma, kp=params.kp, kd=params.kd, switch=params.switch,
                               mu=params.mu, mu_s=params.mu_s, dt=params.dt, ds_law=params.ds_law,
                               hybrid_invariant=params.hybrid_invariant, start=params.start,
                               ds_forces=params.ds_forces, ds_force_weight=params.ds_force_weight)
        try:
            val = validate_trial(data, subject, opts)
        except ParameterError as exc:
            raise StageSkipped(str(exc)) from None
        for text in val.problems:
            ctx.problem(f"validate: {text}")
        return {"model": val.to_group()}


def summarize(groups: dict) -> dict:
    """Key numbers of a ``/model`` group for the batch table (``Validation.summary`` keys)."""
    g = groups.get("model")
    if g is None:
        return {}
    m = g["metrics"].attrs
    keys = ("status", "completed_fraction", "ss_completed_fraction_ok", "q_mean_rmse_deg", "q1_rmse_time_deg",
            "duration_ratio", "fn_rmse_bw", "fn_r", "fn_rmse_bw_id", "fn_r_id", "fn_rmse_bw_com", "fn_r_com",
            "fn_window_rmse_bw", "fx_rmse_bw", "rcof_peak_error", "slip_distance_error_m", "failure",
            "xi2_ds_error_median")
    return {k: m.get(k) for k in keys}
