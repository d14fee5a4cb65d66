"""Stage ``hzd``: hybrid zero dynamics of the fitted gait (issue 13), written to ``/hzd``.

Reads the validate stage's ``/model`` (``constraints/<phase>`` with ``alpha``
(6 x (M+1)) and attributes ``theta_range``, ``mode``, ``parametrization``;
``params`` with the ``param_<name>`` model parameters) and ``/coordinates``
(measured ``q``, ``x_s``) and writes

- ``/hzd`` attributes ``verdict`` (stable | unstable | no fixed point |
  inadmissible | not analysable, :mod:`slippipe.hzd.verdict`) and
  ``verdict_reason`` on the periodic orbit, its admissibility
  (``periodic_min_fn_n``, ``periodic_max_friction_ratio``,
  ``periodic_step_time_s`` against ``recorded_step_time_s``),
  ``fixed_point_xi2``, ``multiplier``, ``stable`` (the multiplier test alone),
  ``invariant_region_zeta_min`` of the normal gait (the single-stance phase
  before the slip, or the first one), and for slip trials ``recovery``
  (``success``/``failure``) with ``failure_phase`` and ``failure_event``;
- ``/hzd/gait``: the analysed gait (Bezier coefficients, theta range, the
  double stance and its law), from which the fixed point is recomputed;
- ``/hzd/portrait/{measured,predicted}/{theta,xi2,x_s}``;
- ``/hzd/sweep/{value,verdict,zeta_final}`` when a sweep is asked for.

Fitted constraints are not hybrid invariant. With ``invariant = "positions"``
each gait gets ``alpha_0``, ``theta+`` from the pre-impact configuration and
keeps its fitted start slope; the six impulsive joint torques of every impact
cancel ``eta2+`` (they do not change ``xi2+``). ``"make"`` (the default) also
replaces ``alpha_1`` (Westervelt's formula with ankle impulses, model.md §3);
``"check"`` uses the fits as they are.

Slip trials are mapped onto their recorded phases: a slip that began in
double stance (S4 before the S3) enters the chain at the toe-off state of the
fitted S4 constraints (S4 is fully actuated: no zero dynamics); the S1 that
continues the same stance after the slip stops is the chain's continuation;
the next S1 is the recovery gait. The slip's kinetic friction is the measured
median ``|RCOF|`` of the sliding foot (``/slips``, ``/kinetics``), and the
chain's force checks decide the verdict only when validate's model ``F_n``
error on the recorded motion is within ``grf_tolerance_bw`` (else the verdict
is flagged: ``recovery_grf_checked = False``, ``recovery_flag``).
The science is in :mod:`slippipe.hzd` (:func:`slippipe.hzd.analyze_trial`); this module is its
adapter: the stage's parameters, the groups it reads, the skip, the groups it returns.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import SimpleNamespace

from ..options import HZD_DEFAULTS
from ..trial import Group
from .base import Stage, StageContext, StageParams, StageSkipped, check_option, param

__all__ = ["HzdStage", "HzdParams"]

#: The analysis's defaults (those of slippipe.hzd.AnalysisOptions, declared in slippipe.options so that the
#: command line shows them without importing slippipe.hzd): the parameters below declare its options for the
#: command line, the configuration file and the help texts. slippipe.hzd is imported when the stage runs.
_DEFAULT = SimpleNamespace(**HZD_DEFAULTS)


@dataclass(frozen=True)
class HzdParams(StageParams):
    """Parameters of the hzd stage (``slippipe validate --help``, ``slippipe hzd --help``)."""

    sweep: str = param(_DEFAULT.sweep, help="Recovery sweep: the pre-slip xi2 or b_n of Eq. 7 (none: no sweep).",
                       choices=("none", "xi2", "b_n"))
    range: str = param(_DEFAULT.range, help="Sweep range 'A B', relative to the normal gait's fixed point xi2* "
                       "(xi2: A*xi2* .. B*xi2*, default 0.3 1.6; b_n: A*|xi2*| .. B*|xi2*|, default -0.6 0.6).")
    n: int = param(_DEFAULT.n, help="Number of sweep values.", min=2, max=10000)
    mu_slip: float = param(_DEFAULT.mu_slip, help="Kinetic friction of the slippery floor (slip impact and phase).",
                           min=0.0)
    mu_slip_static: float = param(_DEFAULT.mu_slip_static, help="Static friction of the slippery floor (stick test).",
                                  min=0.0)
    mu_floor: float = param(_DEFAULT.mu_floor, help="Friction of the dry floor (touchdowns and non-slip phases).",
                            min=0.0)
    invariant: str = param(_DEFAULT.invariant, help="Hybrid invariance of the fitted gaits: 'positions' sets alpha_0 "
                           "and theta+ from the pre-impact configuration and keeps the fitted start slope (the six "
                           "impulsive joint torques of every impact cancel eta2+); 'make' (model.md §3) also "
                           "replaces alpha_1 (Westervelt, ankle impulses); 'check' uses them as fitted and reports "
                           "eta+. With 'make' or 'positions' the other construction is run too and a verdict that "
                           "differs between them is flagged (verdict_robust = False).",
                           choices=("positions", "make", "check"))
    mu_slip_source: str = param(_DEFAULT.mu_slip_source, help="Kinetic friction of the slip: 'measured' = median "
                                "|RCOF| of the sliding foot during the recorded slip (/slips, /kinetics; Coulomb: "
                                "RCOF = mu), falling back to mu_slip; 'param' = mu_slip.",
                                choices=("measured", "param"))
    grf_tolerance_bw: float = param(_DEFAULT.grf_tolerance_bw, help="Largest model F_n error on the recorded "
                                    "motion (validate's fn_rmse_bw_id_ss, body weights) for which the recovery "
                                    "chain's force checks (F_n > 0, friction cone, stick test) decide a verdict; "
                                    "above it they are reported but not applied, and the verdict is flagged.",
                                    min=0.0)
    trailing: str = param(_DEFAULT.trailing, help="Trailing foot at heel strike: 'free' lifts off (paper Sec. 4), "
                          "'auto' uses the 4-row impact when lifting off is impossible, then toes off at once.",
                          choices=("auto", "free"))
    periodic_map: str = param(_DEFAULT.periodic_map, help="Map of the normal gait and of the chain's touchdowns: "
                              "'double stance' goes through the recorded double stance that precedes the gait "
                              "(heel strike with both feet down, validate's double-stance closed loop, toe-off; "
                              "slippipe.hzd.double_stance) where one is recorded, else the impact; 'impact' is the "
                              "paper's restricted map (Eq. 35-37), the double stance replaced by the heel-strike "
                              "impact. The other map is computed too (crosscheck_map_* attributes) and a stable "
                              "verdict on which they disagree is flagged (verdict_robust = False).",
                              choices=("double stance", "impact"))
    map_double_stance: str = param(_DEFAULT.map_double_stance, help="The double stance of the normal gait's map: "
                                   "'recorded', the one recorded just before the gait with the torque-weight law; "
                                   "'measured', a double stance with both feet's forces measured, pinned by them "
                                   "(docs/hzd.md).", choices=("recorded", "measured"))
    ds_squeeze: str = param(_DEFAULT.ds_squeeze, help="The squeeze between the feet in the map's double stance: "
                            "'torque weights', the least-torque law with the trailing-load cap; 'trailing load', the "
                            "trailing foot's normal force pinned to its own measured one, else to the trial's "
                            "measured weight transfer (median over its double stances with both feet measured; the "
                            "torque weights without one). The default gave more verdicts on fresh batteries, none "
                            "wrong (docs/hzd.md).", choices=("torque weights", "trailing load"))


def with_microslip_verdict(result, model: Group, slips):
    """``result`` with the recovery verdict of a trial whose slides are all under the model-slip threshold
    (:func:`slippipe.hzd.microslip.microslip_recovery`: the normal gait decides), when it has one."""
    from ..hzd import trial_params
    from ..hzd.microslip import microslip_recovery

    problems = list(result.problems)
    got = microslip_recovery(result, model, slips, trial_params(model), problems)
    if got is None:
        return dataclasses.replace(result, problems=tuple(problems))
    rec, chain = got
    problems.append(f"hzd: recovery verdict {rec.verdict} by the normal gait: {rec.message}")
    return dataclasses.replace(result, recovery=rec, chain_info={**(result.chain_info or {}), "chain": chain},
                               problems=tuple(problems))


class HzdStage(Stage):
    """Hybrid zero dynamics of the fitted gait (issue 13)."""

    name = "hzd"
    version = 1
    reads = ("model",)
    optional = ("coordinates", "slips", "kinetics")
    owns = ("hzd",)
    Params = HzdParams

    def run(self, ctx: StageContext, params: HzdParams) -> dict[str, Group]:
        """Compute ``/hzd`` from ``/model`` (and ``/coordinates`` for the measured portrait)."""
        from ..hzd import SWEEP_KINDS, HzdError, HzdSkipped, analyze_trial, trial_params

        check_option("sweep", params.sweep, ("none",) + SWEEP_KINDS)
        model = ctx.group("model")
        try:
            trial_params(model)  # a /model without parameters skips before the optional groups are read
            friction = params.mu_slip_source == "measured" and ctx.has("slips") and ctx.has("kinetics")
            slips = ctx.group("slips") if friction else None
            kinetics = ctx.group("kinetics") if friction else None
            coordinates = ctx.group("coordinates") if ctx.has("coordinates") else None
            result = analyze_trial(model, params, coordinates=coordinates, slips=slips, kinetics=kinetics)
            result = with_microslip_verdict(result, model, ctx.group("slips") if ctx.has("slips") else None)
        except HzdSkipped as e:
            raise StageSkipped(str(e)) from None
        except HzdError as e:
            raise StageSkipped(f"hzd: {e}") from None
        for text in result.problems:
            ctx.problem(text)
        return {"hzd": result.to_group()}
