"""The hzd analysis of one trial: periodic map of the normal gait, recovery chain, portraits, sweep.

The public entry points (exported by :mod:`slippipe.hzd`):

- :func:`analyze_trial` (the hzd stage): ``/model`` (and ``/coordinates``, ``/slips``, ``/kinetics``)
  -> :class:`~slippipe.hzd.results.HzdResult`, whose ``to_group()`` is ``/hzd``;
- :func:`sweep_recovery` (``slippipe hzd``): the recovery boundary of a trial's fitted gaits;
- :func:`analyze`: the analysis on gaits already read (:func:`~slippipe.hzd.trial_model.gaits_from_model`).

``options`` is an :class:`AnalysisOptions` or any object with its attributes (the stage passes its
``HzdParams``, whose fields and defaults are these). :func:`analyze` runs in named steps:
:func:`normal_candidates` (which single stance is the normal gait), :func:`first_normal_map` (its
hybrid-invariant construction, :func:`normal_gait`, and its map), :func:`chosen_map` (the impact map or the
map through the recorded double stance, :func:`double_stance_map`), :func:`gait_record` (``/hzd/gait``),
:func:`evaluate_recovery` (the chain of a recorded slip, :mod:`slippipe.hzd.recovery`, and the sweep), and
the cross-checks :func:`cross_check_construction` and :func:`cross_check_maps` (``verdict_robust``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..model import RELABEL_MATRIX, BipedParams
from ..options import HZD_DEFAULTS, check_option
from ..trial import Group
from .construction import (HZD_GAMMA, SMOOTHING_GAMMAS, constraint_change, end_at_touchdown, make_invariant,
                           positions_invariant, regular_gaits)
from .double_stance import DoubleStanceLaw, poincare_map_ds
from .gait import HzdError
from .nonslip import NonslipZeroDynamics
from .poincare import PoincareResult, poincare_map
from .recovery import NotApplicable, recovery_chain
from .results import HzdResult, sweep_table
from .sweep import SWEEP_KINDS, SweepResult, sweep_chain
from .trial_model import (HzdSkipped, double_stance_before, double_stance_for_map, double_stance_law, gaits_from_model, grf_error,
                          measured_portrait, measured_slip_friction, recorded_phases, recorded_step_time,
                          trial_params)
from .verdict import periodic_verdict

__all__ = ["AnalysisOptions", "analyze_trial", "sweep_recovery", "sweep_unavailable", "analyze", "analyze_regular",
           "periodic_portrait", "double_stance_map", "DS_N_BISECT"]

#: Bisection steps at each end of the invariant region of the map through the double stance (stored in /hzd/gait).
DS_N_BISECT = 4


@dataclass(frozen=True)
class AnalysisOptions:
    """Options of the analysis (the hzd stage's ``HzdParams`` has the same fields, defaults and help texts).

    The defaults are :data:`slippipe.options.HZD_DEFAULTS` (declared there so that the command line can
    show them without importing this package).

    Attributes
    ----------
    sweep : {"none", "xi2", "b_n"}, default "none"
        Recovery sweep of the pre-slip ``xi2`` or of ``b_n`` (Eq. 7).
    range : str, default "auto"
        Sweep range ``"A B"`` relative to the normal gait's fixed point (:func:`~slippipe.hzd.sweep.sweep_chain`).
    n : int, default 100
        Number of sweep values.
    mu_slip, mu_slip_static, mu_floor : float, defaults 0.1, 0.25, 0.8
        Kinetic and static friction of the slippery floor, friction of the dry floor.
    invariant : {"positions", "make", "check"}, default "make"
        Hybrid-invariant construction of the fitted gaits (:mod:`slippipe.hzd.construction`).
    mu_slip_source : {"measured", "param"}, default "measured"
        The slip's kinetic friction: median ``|RCOF|`` of the sliding foot, or ``mu_slip``.
    grf_tolerance_bw : float, default 0.05
        Largest model ``F_n`` error on the recorded motion (body weights) for which the chain's force
        checks decide a verdict.
    trailing : {"auto", "free"}, default "auto"
        Trailing foot at heel strike.
    periodic_map : {"double stance", "impact"}, default "double stance"
        Map of the normal gait and of the chain's touchdowns.
    map_double_stance : {"recorded", "measured"}, default "recorded"
        The double stance of the normal gait's map: the one recorded just before the gait, with the
        torque-weight law, or a measured one pinned by both feet's forces
        (:func:`~slippipe.hzd.trial_model.double_stance_for_map`). The default is the one that gave the
        truth's verdict more often on fresh batteries (docs/hzd.md, "Which double stance the map goes through").
    ds_squeeze : {"torque weights", "trailing load"}, default "torque weights"
        The free internal force (the squeeze between the feet) of the map's double stance: the torque-weight law
        with the trailing-load cap, or the trailing foot's normal force pinned to its own measured one, else to
        the trial's measured weight transfer (``DoubleStanceLaw(trailing_load=True)``,
        :func:`~slippipe.hzd.trial_model.trailing_load_profile`; the torque weights where the trial has no double
        stance with both feet measured). The default gave more verdicts on fresh batteries, none wrong; the
        other keeps the truth's ``xi2`` over a double stance more closely (docs/hzd.md, "The squeeze between the
        feet and validate's fit, measured").
    """

    sweep: str = HZD_DEFAULTS["sweep"]
    range: str = HZD_DEFAULTS["range"]
    n: int = HZD_DEFAULTS["n"]
    mu_slip: float = HZD_DEFAULTS["mu_slip"]
    mu_slip_static: float = HZD_DEFAULTS["mu_slip_static"]
    mu_floor: float = HZD_DEFAULTS["mu_floor"]
    invariant: str = HZD_DEFAULTS["invariant"]
    mu_slip_source: str = HZD_DEFAULTS["mu_slip_source"]
    grf_tolerance_bw: float = HZD_DEFAULTS["grf_tolerance_bw"]
    trailing: str = HZD_DEFAULTS["trailing"]
    periodic_map: str = HZD_DEFAULTS["periodic_map"]
    map_double_stance: str = HZD_DEFAULTS["map_double_stance"]
    ds_squeeze: str = HZD_DEFAULTS["ds_squeeze"]


def analyze_trial(model: Group, options, *, coordinates: Group | None = None, slips=None,
                  kinetics: Group | None = None) -> HzdResult:
    """The hzd analysis of one trial from its groups (what the hzd stage writes as ``/hzd``).

    Parameters
    ----------
    model : Group
        ``/model`` (validate stage): ``params`` and ``constraints``, optionally ``metrics`` and ``phases``.
    options : AnalysisOptions or HzdParams
        Analysis options.
    coordinates : Group, optional
        ``/coordinates``: the measured portrait (:func:`~slippipe.hzd.trial_model.measured_portrait`).
    slips, kinetics : Table, Group, optional
        ``/slips`` and ``/kinetics``: with ``mu_slip_source = "measured"`` the slip's kinetic friction is
        their median ``|RCOF|`` (:func:`~slippipe.hzd.trial_model.measured_slip_friction`).

    Returns
    -------
    HzdResult
        Its ``problems`` start with the measured portrait's notes.

    Raises
    ------
    HzdSkipped
        ``/model`` lacks its parameters or constraints, or has no single-stance phase.
    HzdError
        The analysis cannot run on the fitted gaits.
    """
    p = trial_params(model)
    phases = gaits_from_model(model["constraints"])
    mu_meas = None
    if options.mu_slip_source == "measured" and slips is not None and kinetics is not None:
        mu_meas = measured_slip_friction(slips, kinetics, body_weight_n=p.total_mass * p.gravity)
    notes: list[str] = []
    measured = measured_portrait(coordinates, p, notes)
    result = analyze_regular(phases, p, options, measured=measured, constraints=model["constraints"],
                             mu_slip_measured=mu_meas, grf_error_bw=grf_error(model),
                             ds_law=double_stance_law(dict(model["params"].attrs),
                                                      squeeze=getattr(options, "ds_squeeze", "torque weights")),
                             step_time_of=lambda name: recorded_step_time(model, name))
    return dataclasses.replace(result, problems=tuple(notes) + tuple(result.problems))


def sweep_recovery(model: Group, *, sweep: str = "xi2", value_range=None, n: int = 100,
                   params=None, slips=None, kinetics=None) -> tuple[SweepResult, Group]:
    """The recovery boundary of a trial's fitted gaits (``slippipe hzd PATH --sweep ... --range A B --n N``).

    Parameters
    ----------
    model : Group
        The trial's ``/model`` group (validate stage).
    sweep : {"xi2", "b_n"}, default "xi2"
        Parameter to sweep.
    value_range : (float, float), optional
        Range relative to the normal gait's fixed point (see :class:`AnalysisOptions`); default per kind.
    n : int, default 100
        Number of values.
    params : AnalysisOptions or HzdParams, optional
        Friction and invariance options; default :class:`AnalysisOptions` ().
    slips, kinetics : Table, Group, optional
        The trial's ``/slips`` and ``/kinetics``: with ``mu_slip_source = "measured"`` the slip's
        kinetic friction is measured from them as in the stage (else ``mu_slip`` is used).

    Returns
    -------
    sweep : SweepResult
        Values, verdicts, ``zeta_final`` and the refined ``boundaries`` (kg*m^2/s).
    group : Group
        The ``/hzd/sweep`` table to write (columns ``value``, ``verdict``, ``zeta_final``).

    Raises
    ------
    HzdSkipped
        The trial has no slip phase with single-stance phases around it, or no fixed point.
    """
    check_option("sweep", sweep, SWEEP_KINDS)
    params = AnalysisOptions() if params is None else params
    if value_range is not None:
        a, b = (float(v) for v in value_range)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise HzdError(f"range: expected finite values, got {value_range!r}.")
    p = trial_params(model)
    phases = gaits_from_model(model["constraints"])
    rng = "auto" if value_range is None else f"{value_range[0]} {value_range[1]}"
    mu_meas = None
    if params.mu_slip_source == "measured" and slips is not None and kinetics is not None:
        mu_meas = measured_slip_friction(slips, kinetics, body_weight_n=p.total_mass * p.gravity)
    result = analyze_regular(phases, p, dataclasses.replace(params, sweep=sweep, range=rng, n=int(n)),
                             constraints=model["constraints"], grf_error_bw=grf_error(model),
                             mu_slip_measured=mu_meas, cross_check=False,
                             step_time_of=lambda name: recorded_step_time(model, name))
    if result.sweep is None:
        raise HzdSkipped("hzd sweep: " + sweep_unavailable(result, has_slip=any(m == "S3" for _, m, _ in phases)))
    return result.sweep, sweep_table(result.sweep)


def sweep_unavailable(result: HzdResult, *, has_slip: bool) -> str:
    """Why a recovery sweep cannot run on a trial, and what would help (one line, for ``slippipe hzd``)."""
    v = result.verdict()
    verdict = f"verdict: {v.verdict} — {v.reason.rstrip('.')}"
    admissible = v.verdict in ("stable", "unstable")
    if not has_slip:
        if admissible:
            return (f"this trial has no recorded slip (no S3 phase in /model/constraints), and the recovery sweep "
                    f"starts from one (periodic {verdict}); run it on a trial with a recorded slip")
        return (f"no admissible fixed point of the periodic map on this trial ({verdict}), and no recorded slip; "
                "a sweep needs both: try --periodic-map impact, or a trial with a recorded slip")
    if not admissible:
        return (f"no admissible fixed point of the periodic map on this trial ({verdict}); a sweep needs one: try "
                "--periodic-map impact or --invariant positions")
    notes = [t.removeprefix("hzd: ") for t in result.problems if "recovery" in t or "chain" in t]
    why = notes[-1] if notes else "the recovery chain was not built"
    return f"the recovery chain of this trial's slip was not built ({why}; periodic {verdict})"


_SINGULAR = "changes sign"


def analyze_regular(raw_phases, p: BipedParams, params, **kw) -> HzdResult:
    """:func:`analyze` on :func:`~slippipe.hzd.construction.regular_gaits`; where a gait made hybrid invariant
    (its ``alpha_1`` set by the impact) has singular zero dynamics, again with the gaits smoothed by the next of
    :data:`~slippipe.hzd.construction.SMOOTHING_GAMMAS` (the smoothing used is in the problems)."""
    last = None
    for gamma in (HZD_GAMMA,) + SMOOTHING_GAMMAS:
        problems: list[str] = []
        phases = regular_gaits(raw_phases, p, problems, gamma=gamma)
        try:
            result = analyze(phases, p, params, problems=problems, **kw)
        except HzdError as e:
            if _SINGULAR not in str(e):
                raise
            last = e
            continue
        if not any(_SINGULAR in t and "no restricted Poincare map" in t for t in result.problems):
            return result
        last = result
    if isinstance(last, Exception):
        raise last
    return last


def parse_range(text: str):
    """``"A B"`` -> ``(A, B)``; ``"auto"`` (or empty) -> None."""
    if text in ("auto", "", None):
        return None
    parts = str(text).replace(",", " ").split()
    try:
        a, b = (float(v) for v in parts)
    except ValueError:
        raise HzdError(f"range: expected two numbers 'A B', got {text!r}.") from None
    return a, b


def failed_result(message: str, measured, problems) -> HzdResult:
    """A result without a periodic map (NaN numbers, ``stable`` False) and the reason."""
    nan = float("nan")
    per = PoincareResult(delta=nan, F_minus=nan, V_minus=nan, V_max=nan, fixed_point_zeta=nan, fixed_point_xi2=nan,
                         multiplier=nan, stable=False, exists=False, invariant_region_zeta_min=nan,
                         fixed_point_thetadot=nan, step_time=nan, grf_ok=False, tau_gain=np.full(6, np.nan),
                         eta_plus=nan, success=False, message=message)
    problems.append(f"hzd: no restricted Poincare map: {message}")
    return HzdResult(per, None, measured, None, None, success=False, message=message, problems=tuple(problems))


def analyze(phases, p: BipedParams, params, *, measured=None, problems=None, constraints=None,
            mu_slip_measured: float | None = None, grf_error_bw: float | None = None,
            cross_check: bool = True, ds_law=None, ds_result=None, step_time_of=None) -> HzdResult:
    """The hzd analysis on gaits already read: periodic map, recovery chain, portraits, optional sweep.

    Parameters
    ----------
    phases : list of (name, mode, Gait)
        Single-stance phases in order (:func:`~slippipe.hzd.trial_model.gaits_from_model`).
    p : BipedParams
        Model parameters.
    params : AnalysisOptions or HzdParams
        Analysis options.
    measured : dict, optional
        Measured portrait (:func:`slippipe.hzd.portrait.measured_zero_dynamics`).
    problems : list, optional
        Appended with notes.
    constraints : Group, optional
        ``/model/constraints`` (all recorded phases); needed to enter the chain from a
        recorded double-stance slip (S4 before the S3).
    mu_slip_measured : float, optional
        Kinetic friction measured during the recorded slip (:func:`~slippipe.hzd.trial_model.measured_slip_friction`).
    grf_error_bw : float, optional
        Model ``F_n`` error on the recorded motion, body weights (validate's ``fn_rmse_bw_id_ss``).
    cross_check : bool, default True
        With ``invariant`` "make" or "positions", also run the other construction and flag a
        verdict (periodic ``stable``, ``recovery``) that differs (``chain_info["verdict_robust"]``);
        the periodic ``stable`` of the impact map and of the map through the recorded double stance
        (:func:`double_stance_map`) are compared too.
    ds_law : slippipe.hzd.double_stance.DoubleStanceLaw, optional
        Validate's double-stance closed loop (:func:`~slippipe.hzd.trial_model.double_stance_law`); default
        its defaults.
    ds_result : tuple, optional
        :func:`double_stance_map` of the normal gait, already computed (the cross-check reuses it).
    step_time_of : callable, optional
        ``name -> recorded heel-strike-to-heel-strike time`` of a single-stance phase, s
        (:func:`~slippipe.hzd.trial_model.recorded_step_time`): the step-time rule of the verdict. The
        cross-checks compare verdicts (an inadmissible orbit is not "stable" on either side).

    Returns
    -------
    HzdResult
    """
    problems = [] if problems is None else problems
    s3 = [i for i, (_, mode, _) in enumerate(phases) if mode == "S3"]
    s1 = [i for i, (_, mode, _) in enumerate(phases) if mode == "S1"]
    if not s1:
        raise HzdSkipped("/model/constraints: no theta-parametrized single-stance (S1) phase")
    candidates = normal_candidates(phases, s1, s3, constraints)
    tried, reasons, impact_failure, ds_result = first_normal_map(candidates, phases, p, params,
                                                                 constraints=constraints, ds_law=ds_law,
                                                                 ds_result=ds_result)
    if tried is not None:
        _, normal, per, trial_problems, i_n = tried
        problems.extend(trial_problems)
    if tried is None or (per is None and ds_result is None):
        return failed_result("; ".join(reasons), measured, problems)
    if len(reasons):
        problems.append("hzd: single-stance phases skipped for the normal gait: " + "; ".join(reasons))
    if per is not None and per.eta_plus > 1e-8:
        problems.append(f"hzd: the heel strike of {normal.name!r} leaves |eta+| = {per.eta_plus:.3g} "
                        "(not hybrid invariant); the restricted map is approximate")
    if per is None:
        problems.append(f"hzd: the impact map (Eq. 35-37) of {phases[i_n][0]} was not computed: {impact_failure}")
    # the map through the recorded double stance: the chosen map (periodic_map = "double stance") or the check
    per_impact = per
    ds_map = ds_result if ds_result is not None else (
        double_stance_map(phases[i_n], p, constraints, mu=params.mu_floor, law=ds_law, problems=problems,
                          choice=params.map_double_stance)
        if (cross_check or params.periodic_map == "double stance") else None)
    per, normal, double_stances = chosen_map(per, normal, ds_map, params, problems)
    zd = zero_dynamics_of(normal, p)
    predicted = periodic_portrait(zd, per)
    record = gait_record(phases[i_n], p, per, normal, params, double_stances=double_stances, ds_law=ds_law)
    t_rec = float(step_time_of(phases[i_n][0])) if step_time_of is not None else float("nan")

    def is_stable(r) -> bool:  # the verdict's "stable": an admissible fixed point with |multiplier| < 1
        return periodic_verdict(r, recorded_step_time_s=t_rec).verdict == "stable"
    info: dict = {}
    chain = recovery = sweep = None
    if s3:
        chain, recovery, predicted, sweep, info = evaluate_recovery(
            phases, s3[0], s1, normal, p, params, per=per, predicted=predicted, constraints=constraints,
            mu_slip_measured=mu_slip_measured, grf_error_bw=grf_error_bw, problems=problems,
            double_stances=double_stances, ds_law=ds_law,
            orbit_ok=periodic_verdict(per, recorded_step_time_s=t_rec).verdict in ("stable", "unstable"))
    msg = per.message if recovery is None else f"{per.message}; recovery: {recovery.message}"
    if cross_check and params.invariant in ("make", "positions"):
        cross_check_construction(phases, p, params, per=per, recovery=recovery, is_stable=is_stable, info=info,
                                 problems=problems, constraints=constraints, mu_slip_measured=mu_slip_measured,
                                 grf_error_bw=grf_error_bw, ds_law=ds_law, ds_map=ds_map, step_time_of=step_time_of)
    if cross_check and ds_map is not None:
        cross_check_maps(phases[i_n], p, params, per=per, per_impact=per_impact, ds_map=ds_map,
                         constraints=constraints, ds_law=ds_law, is_stable=is_stable, t_rec=t_rec, info=info,
                         problems=problems)
    return HzdResult(per, recovery, measured, predicted, sweep, success=True, message=msg,
                     problems=tuple(problems), chain_info=info, chain=chain, gait_record=record,
                     recorded_step_time_s=t_rec)


def normal_candidates(phases, s1: list, s3: list, constraints: Group | None) -> list:
    """Indices of the single stances that may be the normal gait, in the order they are tried.

    The nearest normal step before the slip first (else every S1 in order); with the recorded phases,
    steps whose recorded heel strike was a normal one (not followed by the slip: S3 or S4) first.
    """
    before = [i for i in s1 if s3 and i < s3[0]]
    candidates = before[::-1] if before else s1
    if constraints is not None and s3:
        order = [n for n, _ in recorded_phases(constraints)]
        kinds = dict(recorded_phases(constraints))

        def dry(i):
            name = phases[i][0]
            k = order.index(name) if name in order else -1
            return not (0 <= k < len(order) - 1 and kinds[order[k + 1]] in ("S3", "S4"))
        candidates = [i for i in candidates if dry(i)] + [i for i in candidates if not dry(i)]
    return candidates


def normal_gait(gait, p: BipedParams, params, problems: list):
    """The normal gait with the construction of ``params.invariant`` and the largest change of its constraints."""
    change = 0.0
    if params.invariant == "make":
        gait, _, change = make_invariant(gait, p, previous=None, leading="stick", mu=params.mu_floor,
                                         problems=problems, trailing=params.trailing)
        problems.append(f"hzd: gait {gait.name!r} made hybrid invariant (alpha_0, alpha_1 changed "
                        f"by up to {change:.3g} rad)")
    elif params.invariant == "positions":
        fitted = gait
        gait = ended_at_touchdown(gait, p, problems)
        gait, _ = positions_invariant(gait, RELABEL_MATRIX @ gait.q(gait.theta_minus))
        change = constraint_change(fitted, gait)
        problems.append(f"hzd: gait {gait.name!r}: alpha_0, theta+ set from its heel-strike "
                        f"configuration (q changed by up to {change:.3g} rad)")
    return gait, change


def first_normal_map(candidates: list, phases, p: BipedParams, params, *, constraints, ds_law, ds_result):
    """The first candidate whose impact map (Eq. 35-37) can be computed, or whose map through the double stance can.

    The impact map needs the fitted gait made hybrid invariant for a heel strike; the map through the
    recorded double stance (``periodic_map = "double stance"``) does not, so it may still exist for a
    gait whose construction failed.

    Returns
    -------
    tried : (float, Gait, PoincareResult or None, list, int) or None
        Change of the constraints, the gait, its impact map (None: only the double-stance map exists),
        its notes and its index; None if no candidate works.
    reasons : list of str
        Why the candidates before it were skipped.
    impact_failure : str
        Why the impact map of the chosen gait failed ("" if it did not).
    ds_result : tuple or None
        The map through the double stance, if it was computed here (else the one given).
    """
    reasons: list[str] = []
    for i_n in candidates:
        trial_problems: list[str] = []
        try:
            normal, change = normal_gait(phases[i_n][2], p, params, trial_problems)
            per = poincare_map(normal, p, mu=params.mu_floor, trailing=params.trailing)
        except HzdError as e:
            if params.periodic_map == "double stance":
                if ds_result is not None:
                    ds_try = ds_result if ds_result[1].name == phases[i_n][0] else None
                else:
                    ds_try = double_stance_map(phases[i_n], p, constraints, mu=params.mu_floor, law=ds_law,
                                               problems=[], choice=params.map_double_stance)
                if ds_try is not None:
                    return (0.0, phases[i_n][2], None, trial_problems, i_n), reasons, str(e), ds_try
            reasons.append(str(e))
            continue
        return (change, normal, per, trial_problems, i_n), reasons, "", ds_result
    return None, reasons, "", ds_result


def chosen_map(per, normal, ds_map, params, problems: list):
    """The normal gait's map: through the recorded double stance (``periodic_map = "double stance"``) or the impact.

    Returns
    -------
    (PoincareResult, Gait, dict or None)
        The map, the gait it was computed on, ``{"normal": DoubleStance}`` for the map through the double stance.
    """
    double_stances = None
    if params.periodic_map == "double stance" and ds_map is not None:
        per, normal, ds_normal = ds_map
        double_stances = {"normal": ds_normal}
        problems.append(f"hzd: normal gait {normal.name!r}: Poincare map through the recorded double stance "
                        f"{ds_normal.name} ({per.message})")
    elif params.periodic_map == "double stance":
        problems.append(f"hzd: normal gait {normal.name!r}: no recorded double stance before it; the restricted "
                        "map of Eq. 35-37 (double stance as an impact) is used")
    return per, normal, double_stances


def gait_record(phase, p: BipedParams, per, normal, params, *, double_stances, ds_law) -> dict:
    """What the periodic map was computed on (``/hzd/gait``, :func:`slippipe.hzd.results.gait_group`)."""
    record = {"phase": phase[0], "refit": phase[2], "model": per.model, "analysed": normal,
              "mu": params.mu_floor, "trailing": params.trailing}
    try:
        record["restricted"] = ended_at_touchdown(phase[2], p, [])
    except HzdError:
        pass
    if per.model == "double stance" and double_stances is not None:
        record.update(double_stance=double_stances["normal"], n_bisect=DS_N_BISECT,
                      law=ds_law if ds_law is not None else DoubleStanceLaw(),
                      construction="the re-fit ended at the model's touchdown, alpha_0 and theta+ set from the "
                                   "recorded double-stance exit configuration")
    else:
        record["construction"] = {"make": "the re-fit made hybrid invariant (alpha_0, alpha_1, ankle impulses; "
                                          "model.md §3)",
                                  "positions": "the re-fit ended at the model's touchdown, alpha_0 and theta+ set "
                                               "from its heel-strike configuration",
                                  "check": "the re-fit as it is"}[params.invariant]
    return record


def evaluate_recovery(phases, i_s, s1, normal, p: BipedParams, params, *, per, predicted, constraints,
                      mu_slip_measured, grf_error_bw, problems: list, double_stances, ds_law, orbit_ok=None):
    """The recovery chain of the recorded slip (phase ``i_s``), its verdict and the optional sweep.

    ``orbit_ok``: the normal gait's periodic verdict is "stable" or "unstable" (an admissible fixed point; default:
    the fixed point exists). Without one, a chain entered at the recorded S4 toe-off decides only a failure before it
    uses the normal gait (:func:`decided_without_orbit`); otherwise it gives no verdict.

    Returns
    -------
    (RecoveryChain or None, RecoveryResult or None, dict or None, SweepResult or None, dict)
        Chain, recovery, predicted portrait (the chain's where it ran), sweep, ``chain_info``.
    """
    info: dict = {}
    recovery = None
    sweep = None
    orbit_ok = bool(per.exists) if orbit_ok is None else bool(orbit_ok)
    try:
        chain, info = recovery_chain(phases, i_s, s1, normal, p, params, constraints=constraints,
                                     mu_slip_measured=mu_slip_measured, grf_error_bw=grf_error_bw,
                                     problems=problems, double_stances=double_stances, periodic=per, ds_law=ds_law)
    except HzdError as e:
        problems.append(f"hzd: recovery chain not evaluated: {e}")
        chain = None
    except NotApplicable:
        chain = None
    if chain is not None and not orbit_ok and chain.entry is None:  # it would start from that fixed point
        problems.append(f"hzd: no recovery chain: the normal gait has no admissible fixed point to start the chain "
                        f"from: {per.message}")
    elif chain is not None:
        try:
            recovery = chain.evaluate_entry(1.0) if chain.entry is not None else chain.evaluate(per.fixed_point_xi2)
            if chain.entry is None and (recovery.failure_phase, recovery.failure_event) == (
                    "slip_impact", "invalid_impact"):
                # the model's slip touchdown is not the chain's (e.g. the trailing foot stays down: S4)
                problems.append(f"hzd: recovery chain not applicable: {recovery.message}")
                recovery = None
            elif recovery.failure_event == "double_stance_touchdown":
                # a touchdown whose trailing foot stays down begins a double stance the chain has no phase for
                problems.append(f"hzd: recovery chain not applicable: {recovery.message} (the trailing foot stays "
                                "down: the touchdown begins a double stance, which the chain models only where one "
                                "is recorded)")
                recovery = None
            elif recovery.failure_event == "undecided_pull":
                problems.append(f"hzd: no recovery verdict: {recovery.message}")
                recovery = None
            elif recovery.failure_event == "unstable_gait":
                # the region of recovery is that of a stable fixed point; an unstable one says that the model's walk
                # before the slip is no stable walk of the model, against the recording's steady steps (the microslip
                # rule asks for a stable orbit too)
                problems.append(f"hzd: no recovery verdict: the normal gait's orbit is unstable "
                                f"({recovery.message.split(': ', 1)[-1]}), so the model's walk before the slip is not a "
                                "stable walk of it, which the recorded steps were: the region of recovery does not "
                                "decide")
                predicted = recovery.portrait()
                recovery = None
            elif not orbit_ok and not decided_without_orbit(recovery, chain):
                # entered at the recorded S4 toe-off, the chain reached a phase on the normal gait (its touchdown,
                # its step, its region): a gait without a fixed point is not a validated walk of the model there
                problems.append("hzd: no recovery verdict: the recovery chain entered at the recorded toe-off reaches the "
                                f"normal gait {chain.normal.name!r} ({recovery.failure_phase}: "
                                f"{recovery.failure_event or 'completed'}), and that gait has no admissible fixed point, "
                                f"so what it does there does not decide: {per.message}")
                predicted = recovery.portrait()
                recovery = None
            elif not orbit_ok:
                # a fall before the chain uses the normal gait: it does not depend on the normal gait's orbit
                problems.append(f"hzd: recovery verdict {recovery.verdict} in {recovery.failure_phase} "
                                f"({recovery.failure_event}), before the chain uses the normal gait, whose map has no "
                                f"admissible fixed point ({per.message})")
                predicted = recovery.portrait()
                if not chain.grf_checks:
                    problems.append("hzd: recovery verdict flagged: " + info["grf_note"])
            else:
                predicted = recovery.portrait()
                if not chain.grf_checks:
                    problems.append("hzd: recovery verdict flagged: " + info["grf_note"])
                if params.sweep != "none":
                    sweep = sweep_chain(chain, kind=params.sweep, value_range=parse_range(params.range), n=params.n)
        except HzdError as e:
            problems.append(f"hzd: recovery chain not evaluated: {e}")
            recovery = None
    return chain, recovery, predicted, sweep, info


def decided_without_orbit(recovery, chain) -> bool:
    """Whether a chain's failure stands when the normal gait's map has no fixed point.

    Only a failure in a phase that does not use the normal gait: the slip, or the recovery touchdown and step
    onto a recorded recovery gait. The normal touchdown, the normal step and the region use the normal gait,
    and so do the recovery touchdown and step where the normal gait stands in for a recovery step the recording
    lacks; a gait without a fixed point is not a validated walk of the model (a fresh recovered trial's normal
    step needed F_n = -101 BW on it).
    """
    if recovery.success:
        return False
    if recovery.failure_phase in ("slip_impact", "slip"):
        return True
    stand_in = chain.recovery is chain.normal or chain.recovery.name == chain.normal.name
    return recovery.failure_phase in ("recovery_impact", "recovery") and not stand_in


def cross_check_construction(phases, p: BipedParams, params, *, per, recovery, is_stable, info: dict,
                             problems: list, constraints, mu_slip_measured, grf_error_bw, ds_law, ds_map,
                             step_time_of) -> None:
    """Run the other hybrid-invariant construction ("make" <-> "positions") and flag a verdict that differs."""
    other = "positions" if params.invariant == "make" else "make"
    alt = analyze(phases, p, dataclasses.replace(params, invariant=other, sweep="none"),
                  constraints=constraints, mu_slip_measured=mu_slip_measured, grf_error_bw=grf_error_bw,
                  problems=[], cross_check=False, ds_law=ds_law, ds_result=ds_map, step_time_of=step_time_of)
    mine = (is_stable(per), None if recovery is None else recovery.verdict)
    theirs = (alt.success and is_stable(alt.periodic), None if alt.recovery is None else alt.recovery.verdict)
    info["verdict_robust"] = mine == theirs
    info["alternative"] = (f"invariant = {other!r}: stable = {theirs[0]}"
                           + ("" if theirs[1] is None else f", recovery = {theirs[1]}")
                           + ("" if alt.recovery is None or alt.recovery.success else
                              f" ({alt.recovery.failure_phase}: {alt.recovery.failure_event})"))
    if mine != theirs:
        problems.append(f"hzd: verdict not robust: with invariant = {params.invariant!r} stable = {mine[0]}"
                        + ("" if mine[1] is None else f", recovery = {mine[1]}") + "; with "
                        + info["alternative"] + " (the two hybrid-invariant constructions of the fitted "
                        "constraints disagree; the data do not decide)")


def cross_check_maps(phase, p: BipedParams, params, *, per, per_impact, ds_map, constraints, ds_law, is_stable,
                     t_rec: float, info: dict, problems: list) -> None:
    """Compare the impact map with the map through the double stance, and that map with its other law.

    The double stance's other way of absorbing the heel strike (re-planned through the post-impact state,
    validate's refit, or tracked from it): the map through the double stance must not hinge on it.

    The verdicts are compared word for word (``stable``, ``unstable``, ``inadmissible``, ``no fixed point``):
    "unstable" where the other map finds no fixed point is not the same finding, and is flagged as well as a
    disagreement on stability (a fresh 1.70 m steady walk was called "unstable", m 1.09, while the re-planned
    map had no fixed point).
    """

    def word(r) -> str:
        return periodic_verdict(r, recorded_step_time_s=t_rec).verdict
    mine = word(per)
    other_map = per_impact if per is not per_impact else ds_map[0]
    if other_map is not None:
        info["crosscheck_map"] = other_map
        info["crosscheck_map_verdict"] = periodic_verdict(other_map, recorded_step_time_s=t_rec)
    if other_map is not None and (is_stable(other_map) != is_stable(per) or word(other_map) != mine):
        info["verdict_robust"] = False
        problems.append(f"hzd: verdict not robust: the map {per.model!r} gives {mine} (stable = {is_stable(per)}), "
                        f"the map {other_map.model!r} gives {info['crosscheck_map_verdict'].verdict} "
                        f"({info['crosscheck_map_verdict'].reason})")
    law = ds_law if ds_law is not None else DoubleStanceLaw()
    alt_ds = double_stance_map(phase, p, constraints, mu=params.mu_floor, law=law.replace(replan=not law.replan),
                               problems=[], choice=params.map_double_stance, reuse=ds_map, region=False)
    if alt_ds is not None:
        info["crosscheck_replan"] = alt_ds[0]
        info["crosscheck_replan_verdict"] = periodic_verdict(alt_ds[0], recorded_step_time_s=t_rec)
        if is_stable(alt_ds[0]) != is_stable(ds_map[0]) or word(alt_ds[0]) != word(ds_map[0]):
            info["verdict_robust"] = False
            how = "re-planned through the post-impact state" if not law.replan else "tracked from it"
            problems.append(f"hzd: verdict not robust: the map through the double stance gives "
                            f"{word(ds_map[0])}; with the double stance {how} it gives {word(alt_ds[0])} "
                            f"(stable = {bool(alt_ds[0].stable)}: {alt_ds[0].message}); the double stance's "
                            "controller decides, not the data")


_ZD_CACHE: list = []  # (gait, params, NonslipZeroDynamics), most recent last; holds the gaits (identity keys)


def zero_dynamics_of(gait, p: BipedParams) -> NonslipZeroDynamics:
    """``NonslipZeroDynamics(gait, p)``, the same object again for the same gait and parameter objects (the map
    through the double stance, its cross-check and the portrait tabulate one gait; the tables are deterministic)."""
    for g, pp, zd in _ZD_CACHE:
        if g is gait and pp is p:
            return zd
    zd = NonslipZeroDynamics(gait, p)
    _ZD_CACHE.append((gait, p, zd))
    del _ZD_CACHE[:-4]
    return zd


_END_CACHE: list = []  # (gait, params, ended gait, its notes), most recent last


def ended_at_touchdown(gait, p: BipedParams, problems: list):
    """:func:`~slippipe.hzd.construction.end_at_touchdown`, computed once per gait and parameter objects (the map
    through the double stance, ``/hzd/gait`` and the "positions" construction all end the same fitted gait); its
    notes are appended to ``problems`` each time."""
    for g, pp, ended, notes in _END_CACHE:
        if g is gait and pp is p:
            problems.extend(notes)
            return ended
    notes: list[str] = []
    try:
        ended = end_at_touchdown(gait, p, notes)
    finally:
        problems.extend(notes)
    _END_CACHE.append((gait, p, ended, tuple(notes)))
    del _END_CACHE[:-8]
    return ended


def periodic_portrait(zd: NonslipZeroDynamics, per: PoincareResult, n: int = 801) -> dict | None:
    """The fixed point's single stance in ``(theta, xi2)``, started where the map starts it.

    The map through the recorded double stance starts the single stance at the simulated toe-off
    (``per.theta_start = c q_exit``, ``xi2 = per.xi2_start``), not at the gait's ``theta+`` (the recorded
    exit); the impact map at ``theta+`` with ``delta xi2*``. The portrait ends at ``theta-`` on the map's
    own fixed point (closed form, the map's formula). None without a fixed point.
    """
    if not per.exists or not (np.isfinite(per.theta_start) and np.isfinite(per.xi2_start)):
        return None
    th = np.linspace(per.theta_start, zd.gait.theta_minus, int(n))
    z = zd.zeta_from(th, per.theta_start, 0.5 * per.xi2_start**2)
    with np.errstate(invalid="ignore"):
        xi2 = np.where(z >= 0, np.sign(per.xi2_start) * np.sqrt(2.0 * np.maximum(z, 0.0)), np.nan)
    return {"theta": th, "xi2": xi2, "x_s": np.zeros_like(th)}


def double_stance_map(phase, p: BipedParams, constraints: Group | None, *, mu: float, law=None, problems=None,
                      choice: str = "recorded", reuse=None, region: bool = True):
    """The map through the recorded double stance before a normal gait (:mod:`slippipe.hzd.double_stance`).

    ``phase`` is ``(name, mode, Gait)`` as fitted (before any hybrid-invariant construction). The gait is
    ended at the model's touchdown and started at the double stance's recorded exit configuration.

    Returns
    -------
    (PoincareResult, Gait, DoubleStance) or None
        The map, the gait it was computed on and the double stance; None (with a note in ``problems``)
        where the trial has no such double stance or the map cannot run. The double stance is
        :func:`~slippipe.hzd.trial_model.double_stance_for_map`'s (a measured one, pinned, where the trial has
        one); the map's ``double_stance_note`` says which and why.

    ``reuse``: a result of this function for the same ``phase`` and ``choice`` (another law): its gait is
    used instead of constructing it again when its double stance is the one chosen here.

    ``region=False``: the map's invariant region is not searched (NaN; :func:`poincare_map_ds`), for a map whose
    region is not stored (the cross-check's re-planned map).
    """
    problems = [] if problems is None else problems
    name, _, gait = phase
    law = DoubleStanceLaw() if law is None else law
    if choice == "measured":
        ds, note = double_stance_for_map(constraints, name, gait.q(gait.theta_plus), problems)
    else:   # the double stance recorded just before the gait, its squeeze set by the law (ds_squeeze)
        ds = double_stance_before(constraints, name, problems)
        law = law.replace(use_forces=False)
        if ds is None:
            note = ""
        elif ds.load_target(law) is not None:  # ds_squeeze "trailing load"
            note = (f"{ds.name}: recorded just before the gait, the trailing foot's F_n pinned to "
                    + ("its own measured one" if ds.forces is not None else "the trial's measured weight transfer")
                    + " (hzd map_double_stance 'recorded', ds_squeeze 'trailing load')")
        else:
            note = (f"{ds.name}: recorded just before the gait, torque-weight law "
                    "(hzd map_double_stance 'recorded')")
    if ds is None:
        return None
    if ds.forces is not None and not law.use_forces:
        note = note or f"{ds.name}: assumed: torque-weight law (validate's ds_forces off)"
    try:
        if reuse is not None and reuse[2].name == ds.name and np.array_equal(reuse[2].alpha, ds.alpha) \
                and reuse[2].duration_s == ds.duration_s:
            g = reuse[1]  # the same gait construction, already done for the map `reuse`
        else:
            g = ended_at_touchdown(gait, p, [])
            g, _ = positions_invariant(g, ds.exit_state[0])
        per = poincare_map_ds(g, ds, p, mu=mu, law=law, n_bisect=DS_N_BISECT, zd=zero_dynamics_of(g, p),
                              region=region)
        return dataclasses.replace(per, double_stance_note=note), g, ds
    except HzdError as e:
        problems.append(f"hzd: the map through the double stance {ds.name} was not computed: {e}")
        return None
