"""The result of a trial's hybrid-zero-dynamics analysis and its ``/hzd`` group (issue 13 names)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..trial import Channel, Group, Table
from .chain import RecoveryResult
from .poincare import PoincareResult
from .sweep import SweepResult
from .verdict import PeriodicVerdict, periodic_verdict

__all__ = ["HzdResult", "sweep_table", "portrait_group", "gait_group"]

_UNITS = {"theta": "rad", "xi2": "kg*m^2/s", "x_s": "m"}
_FRAMES = {"theta": None, "xi2": None, "x_s": "lab"}


def portrait_group(portrait: dict, *, description: str) -> Group:
    """``{theta, xi2, x_s}`` channels of one phase portrait (rad, kg*m^2/s, m)."""
    items = {}
    for k in ("theta", "xi2", "x_s"):
        arr = np.asarray(portrait.get(k, np.zeros(0)), dtype=float)
        items[k] = Channel(arr, unit=_UNITS[k], frame=_FRAMES[k],
                           attrs={"description": {"theta": "phase variable c q",
                                                  "xi2": "angular momentum about the stance contact point "
                                                         "(D[0,:8] qdot_es, paper Eq. 16/23)",
                                                  "x_s": "stance-foot slip from its touchdown"}[k]})
    return Group(items, attrs={"description": description})


def sweep_table(sw: SweepResult) -> Table:
    """``/hzd/sweep`` as a table with the columns ``value``, ``verdict``, ``zeta_final``."""
    return Table(
        {"value": np.asarray(sw.value, dtype=float), "verdict": np.asarray(sw.verdict, dtype=str),
         "zeta_final": np.asarray(sw.zeta_final, dtype=float)},
        units={"value": "kg*m^2/s", "verdict": "1", "zeta_final": "kg^2*m^4/s^2"},
        attrs={"kind": sw.kind, "boundaries": np.asarray(sw.boundaries, dtype=float),
               "boundary_unit": "kg*m^2/s", "tolerance": sw.tolerance, "fixed_point_xi2": sw.fixed_point_xi2,
               "failure_phase": ",".join(sw.failure_phase), "failure_event": ",".join(sw.failure_event),
               "message": sw.message,
               "value_meaning": ("pre-slip xi2- (kg*m^2/s)" if sw.kind == "xi2" else
                                 "beta_b = D_a b_n added to xi2+ at the recovery touchdown (kg*m^2/s)")},
    )


def _gait_node(gait, description: str) -> Group:
    """``alpha`` (6, M+1, rad) and ``theta_plus``, ``theta_minus`` (rad), ``c`` of one analysed gait."""
    return Group({"alpha": Channel(np.asarray(gait.alpha, dtype=float), unit="rad",
                                   attrs={"description": "Bezier control points of q2..q7 in s = (theta - theta_plus) "
                                                         "/ (theta_minus - theta_plus)"})},
                 attrs={"theta_plus": float(gait.theta_plus), "theta_plus_unit": "rad",
                        "theta_minus": float(gait.theta_minus), "theta_minus_unit": "rad",
                        "c": np.asarray(gait.c, dtype=float), "order": int(gait.order), "name": str(gait.name),
                        "description": description})


def gait_group(record: dict) -> Group:
    """``/hzd/gait``: what the periodic map was computed on, enough to recompute it from the file.

    ``record`` keys: ``refit`` (the HZD re-fit of the fitted constraints,
    :data:`~slippipe.hzd.construction.HZD_ORDER`),
    ``restricted`` (ended at the model's touchdown), ``analysed`` (the gait of the map: made hybrid invariant
    for the impact map, started at the recorded double-stance exit for the map through it), ``double_stance``
    (:class:`~.double_stance.DoubleStance`), ``law`` (:class:`~.double_stance.DoubleStanceLaw`), ``model``,
    ``mu``, ``trailing``, ``n_bisect``, ``phase``, ``construction``.
    """
    items: dict = {}
    descr = {"refit": "the fitted single-stance constraints re-fitted by Eq. 9 for the zero dynamics",
             "restricted": "the re-fit ended (restricted or extended exactly) at the model's touchdown",
             "analysed": "the gait the periodic map was computed on"}
    for key in ("refit", "restricted", "analysed"):
        g = record.get(key)
        if g is not None:
            items[key] = _gait_node(g, descr[key] + (f" ({record['construction']})" if key == "analysed"
                                                     and record.get("construction") else ""))
    attrs = {"periodic_model": str(record.get("model", "")), "phase": str(record.get("phase", "")),
             "mu": float(record.get("mu", np.nan)), "trailing": str(record.get("trailing", "")),
             "construction": str(record.get("construction", "")),
             "description": "the normal gait of the periodic map; slippipe.hzd.poincare_map(analysed, p, mu=mu, "
                            "trailing=trailing) or slippipe.hzd.double_stance.poincare_map_ds(analysed, "
                            "double_stance, p, mu=mu, law=DoubleStanceLaw(law_*), n_bisect=n_bisect) with p from "
                            "/model/params recomputes its fixed point"}
    if record.get("refit_gamma") is not None:
        attrs["refit_gamma"] = float(record["refit_gamma"])
    ds = record.get("double_stance")
    if ds is not None:
        ds_items = {"alpha_all": Channel(np.asarray(ds.alpha, dtype=float), unit="rad",
                                         attrs={"description": "Bezier control points of q1..q7 in s = (t - t0) / T, "
                                                               "labels of the single stance that follows"})}
        if ds.trailing_load is not None:  # DoubleStance(..., trailing_load=): pins the law with law_trailing_load
            ds_items["trailing_load"] = Channel(np.asarray(ds.trailing_load, dtype=float), unit="N",
                                                attrs={"description": "the trailing foot's normal force the law "
                                                                      "pins (law_trailing_load): s, F_n (s in 1)"})
        if ds.forces is not None:  # validate's grf_measured: DoubleStance(..., forces=) pins the law
            ds_items["grf_measured"] = Channel(np.asarray(ds.forces, dtype=float), unit="N",
                                               attrs={"description": "both feet's measured forces: s, F_x_st, "
                                                                     "F_n_st, F_x_sw, F_n_sw (s in 1)"})
        items["double_stance"] = Group(ds_items, attrs={"duration_s": float(ds.duration_s), "duration_s_unit": "s",
                                                        "name": str(ds.name)})
        attrs["n_bisect"] = int(record.get("n_bisect", 4))
    law = record.get("law")
    if law is not None:
        attrs.update({"law_torque_weights": np.asarray(law.torque_weights, dtype=float),
                      "law_torque_weights_unit": "1/(N*m)^2", "law_damping": float(law.damping),
                      "law_kp": float(law.kp), "law_kp_unit": "1/s^2", "law_kd": float(law.kd), "law_kd_unit": "1/s",
                      "law_dt": float(law.dt), "law_dt_unit": "s", "law_mu_s": float(law.mu_s),
                      "law_replan": bool(law.replan), "law_force_weight": float(law.force_weight),
                      "law_use_forces": bool(law.use_forces), "law_trailing_load": bool(law.trailing_load)})
    return Group(items, attrs=attrs)


@dataclass(frozen=True)
class HzdResult:
    """Hybrid-zero-dynamics analysis of one trial.

    Attributes
    ----------
    periodic : PoincareResult
        Restricted Poincaré map of the normal gait.
    recovery : RecoveryResult or None
        The recovery chain of a slip trial (None for a trial without slip).
    measured, predicted : dict or None
        Phase portraits ``{theta, xi2, x_s}`` (rad, kg*m^2/s, m).
    sweep : SweepResult or None
    success : bool
        The analysis ran (the normal gait's map was computed).
    message : str
    problems : tuple of str
        Notes for the trial's problem list.
    chain_info : dict
        How the recovery chain was built: ``chain`` (its phases), ``entry`` (a recorded
        double-stance slip), ``mu_slip`` and ``mu_slip_source``, ``grf_checked`` (bool) and
        ``grf_note``; written as ``recovery_*`` attributes.
    chain : RecoveryChain or None
        The chain evaluated (not stored in the file).
    recorded_step_time_s : float
        Recorded heel-strike-to-heel-strike time of the normal gait, s (NaN if unknown): the
        step-time rule of the verdict (:mod:`.verdict`).
    gait_record : dict
        What the periodic map was computed on (:func:`gait_group`), written as ``/hzd/gait``.
    """

    periodic: PoincareResult
    recovery: RecoveryResult | None = None
    measured: dict | None = None
    predicted: dict | None = None
    sweep: SweepResult | None = None
    success: bool = True
    message: str = "ok"
    problems: tuple = field(default_factory=tuple)
    chain_info: dict = field(default_factory=dict)
    chain: object = None
    recorded_step_time_s: float = float("nan")
    gait_record: dict = field(default_factory=dict)

    def verdict(self) -> PeriodicVerdict:
        """The verdict on the periodic walking orbit (:func:`.verdict.periodic_verdict`)."""
        v = periodic_verdict(self.periodic, recorded_step_time_s=self.recorded_step_time_s, analysed=self.success,
                             why=self.message)
        if self.success and v.verdict == "stable" and not (self.chain_info or {}).get("verdict_robust", True):
            v = PeriodicVerdict(v.verdict, v.reason.rstrip(".") + ", but another legitimate map or construction "
                                "disagrees (verdict_robust = False).", v.admissible, v.violations, v.step_time_ratio)
        return v

    def to_group(self) -> Group:
        """The ``/hzd`` group: attributes and ``portrait``/``sweep`` children with the issue's names."""
        per = self.periodic
        attrs = {
            "fixed_point_xi2": float(per.fixed_point_xi2),
            "fixed_point_xi2_unit": "kg*m^2/s",
            "multiplier": float(per.multiplier),
            "stable": bool(per.stable),
            "invariant_region_zeta_min": float(per.invariant_region_zeta_min),
            "invariant_region_zeta_min_unit": "kg^2*m^4/s^2",
            "fixed_point_exists": bool(per.exists),
            "delta": float(per.delta),
            "F_minus": float(per.F_minus),
            "V_minus": float(per.V_minus),
            "V_max": float(per.V_max),
            "fixed_point_zeta": float(per.fixed_point_zeta),
            "step_time_s": float(per.step_time),
            "periodic_message": per.message,
            "periodic_model": per.model,
            "invariant_region_zeta_max": float(per.invariant_region_zeta_max),
            "invariant_region_zeta_max_unit": "kg^2*m^4/s^2",
            "success": bool(self.success),
            "message": self.message,
        }
        v = self.verdict()
        attrs.update({
            "verdict": v.verdict, "verdict_reason": v.reason,
            "periodic_admissible": bool(v.admissible) if v.admissible is not None else False,
            "periodic_violations": ",".join(v.violations),
            "periodic_min_fn_n": float(per.min_fn), "periodic_min_fn_n_unit": "N",
            "periodic_max_friction_ratio": float(per.max_friction_ratio), "periodic_max_friction_ratio_unit": "1",
            "periodic_friction_mu": float(per.friction_mu), "periodic_friction_mu_unit": "1",
            "periodic_step_time_s": float(per.step_time), "periodic_step_time_s_unit": "s",
            "recorded_step_time_s": float(self.recorded_step_time_s), "recorded_step_time_s_unit": "s",
            "periodic_theta_start": float(per.theta_start), "periodic_theta_start_unit": "rad",
            "periodic_xi2_start": float(per.xi2_start), "periodic_xi2_start_unit": "kg*m^2/s",
        })
        if per.double_stance:
            attrs["periodic_double_stance"] = per.double_stance
            attrs["periodic_double_stance_pinned"] = bool(per.double_stance_pinned)
            attrs["periodic_double_stance_note"] = str(per.double_stance_note)
        if self.recovery is not None:
            rec = self.recovery
            attrs["recovery"] = rec.verdict
            if not rec.success:
                attrs["failure_phase"] = rec.failure_phase
                attrs["failure_event"] = rec.failure_event
            attrs["recovery_message"] = rec.message
            attrs["recovery_xi2_minus"] = float(rec.xi2_minus)
            attrs["recovery_zeta_final"] = float(rec.zeta_final)
            info = self.chain_info or {}
            if "chain" in info:
                attrs["recovery_chain"] = str(info["chain"])
            if "entry" in info:
                attrs["recovery_entry"] = str(info["entry"])
            if "mu_slip" in info:
                attrs["recovery_mu_slip"] = float(info["mu_slip"])
                attrs["recovery_mu_slip_source"] = str(info.get("mu_slip_source", ""))
            if "grf_checked" in info:
                attrs["recovery_grf_checked"] = bool(info["grf_checked"])
                if not info["grf_checked"]:
                    attrs["recovery_flag"] = str(info.get("grf_note", ""))
        info = self.chain_info or {}
        if "verdict_robust" in info:
            attrs["verdict_robust"] = bool(info["verdict_robust"])
            attrs["verdict_alternative"] = str(info.get("alternative", ""))
        other = info.get("crosscheck_map")
        if other is not None:  # the other periodic map (impact or through the recorded double stance)
            attrs.update({
                "crosscheck_map_model": other.model, "crosscheck_map_exists": bool(other.exists),
                "crosscheck_map_stable": bool(other.stable),
                "crosscheck_map_fixed_point_xi2": float(other.fixed_point_xi2),
                "crosscheck_map_fixed_point_xi2_unit": "kg*m^2/s", "crosscheck_map_multiplier": float(other.multiplier),
                "crosscheck_map_step_time_s": float(other.step_time), "crosscheck_map_message": other.message})
        for key in ("crosscheck_map_verdict", "crosscheck_replan_verdict"):
            if info.get(key) is not None:
                attrs[key] = info[key].verdict
                attrs[key + "_reason"] = info[key].reason
        rp = info.get("crosscheck_replan")
        if rp is not None:  # the map through the double stance with the strike absorbed the other way
            attrs.update({"crosscheck_replan_stable": bool(rp.stable), "crosscheck_replan_multiplier": float(rp.multiplier),
                          "crosscheck_replan_fixed_point_xi2": float(rp.fixed_point_xi2),
                          "crosscheck_replan_message": rp.message})
        items: dict = {}
        if self.measured is not None or self.predicted is not None:
            items["portrait"] = Group({
                "measured": portrait_group(self.measured or {}, description="measured q, qdot mapped with the "
                                                                            "model's D"),
                "predicted": portrait_group(self.predicted or {}, description="zero-dynamics prediction"),
            })
        if self.sweep is not None:
            items["sweep"] = sweep_table(self.sweep)
        if self.gait_record:
            items["gait"] = gait_group(self.gait_record)
        return Group(items, attrs=attrs)
