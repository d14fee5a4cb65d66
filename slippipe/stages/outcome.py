"""Stage ``outcome``: the trial's outcome — no slip, a slip and its recovery, or a fall (``/outcome``).

The science is in :mod:`slippipe.gait.outcome`. The harness channel is read from the C3D's
analog channels (label from ``--harness-channel``, or any label that names a harness or a load
cell); without one the kinematic criterion is used and said. The model's predicted outcome is
the hzd stage's (``/hzd`` attr ``recovery``: ``success``/``failure``), written after ``slippipe validate``: this
group records where to find it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..trial import Group
from .base import Stage, StageContext, StageParams, StageSkipped, param

__all__ = ["OutcomeStage", "OutcomeParams"]


@dataclass(frozen=True)
class OutcomeParams(StageParams):
    """Parameters of the outcome stage (``slippipe ingest --help``)."""

    harness_channel: str = param("auto", help="Analog label of the harness load cell (N); auto: the first label "
                                 "naming a harness, load cell, catch or tether.")
    harness_threshold_bw: float = param(0.30, help="A fall: the harness carries more than this fraction of body "
                                        "weight (Yang & Pai 2011).", min=0.0, min_open=True, max=2.0)
    harness_min_hold_s: float = param(0.02, help="The harness peak is the largest load held this long (s): a "
                                      "knock on the rope or an electrical spike shorter than this is no fall.",
                                      min=0.0, max=1.0)
    hip_drop_fraction: float = param(0.85, help="Without a harness, a fall: the hips drop below this fraction of "
                                     "their initial height (slippipe's kinematic criterion).", min=0.0,
                                     min_open=True, max=1.0)
    hip_descent_m_s: float = param(0.8, help="Without a harness, a fall: the hips descend faster than this (m/s).",
                                   min=0.0, min_open=True)
    trunk_lean_deg: float = param(60.0, help="Without a harness, a fall: the trunk leans more than this from the "
                                  "vertical (deg).", min=0.0, min_open=True, max=90.0)


class OutcomeStage(Stage):
    """No slip, slip and recovery, or fall: from a harness load cell, else from the hip and trunk."""

    name = "outcome"
    version = 2
    reads = ("raw",)
    optional = ("kinematics", "slips", "subject")
    owns = ("outcome",)
    Params = OutcomeParams
    description = "trial outcome (no slip, slip and recovery, fall)"

    def run(self, ctx: StageContext, params: OutcomeParams) -> dict:
        from ..gait.outcome import find_harness_channel, harness_outcome, kinematic_fall

        if ctx.root.get("calibration_role"):
            raise StageSkipped(f"a calibration trial ({ctx.root['calibration_role']})")
        trial = ctx.trial
        slipped = _slipped(ctx.optional("slips"))
        subj = ctx.optional("subject")
        mass = float(subj.attrs.get("mass_kg", np.nan)) if isinstance(subj, Group) else float("nan")
        res = None
        if trial.analog is not None:
            labels = list(trial.analog.attrs.get("labels", ()))
            units = list(trial.analog.attrs.get("units", ()))
            i = find_harness_channel(labels, params.harness_channel)
            if i is None and params.harness_channel != "auto":
                ctx.problem(f"outcome: no analog channel labelled {params.harness_channel!r} (--harness-channel); "
                            "the kinematic criterion is used")
            if i is not None:
                unit = units[i] if i < len(units) else ""
                if unit not in ("N", "n", ""):
                    ctx.problem(f"outcome: harness channel {labels[i]!r} is in {unit!r}, not N; it is not used")
                elif not (np.isfinite(mass) and mass > 0):
                    ctx.problem("outcome: harness channel found but no body mass in /subject; it is not used")
                else:
                    from ..gait.kinetics import GRAVITY_M_S2

                    f = np.asarray(trial.analog.channels["data"].data, dtype=float)[:, i]
                    hold = max(1, round(params.harness_min_hold_s * float(trial.analog.rate_hz)))
                    if np.isfinite(f).sum() < hold:
                        ctx.problem(f"outcome: harness channel {labels[i]!r} has no samples (all missing); the "
                                    "kinematic criterion is used")
                    else:
                        res = harness_outcome(f, mass * GRAVITY_M_S2, threshold_bw=params.harness_threshold_bw,
                                              slipped=slipped, channel=labels[i], min_samples=hold)
        if res is None:
            hip, trunk, t = _hip_and_trunk(ctx.optional("kinematics"))
            res = kinematic_fall(t, hip, trunk, hip_drop_fraction=params.hip_drop_fraction,
                                 hip_descent_m_s=params.hip_descent_m_s, trunk_lean_deg=params.trunk_lean_deg,
                                 slipped=slipped)
        attrs = {"outcome": res.outcome, "outcome_source": res.source, "outcome_reason": res.reason,
                 "harness_peak_bw": float(res.harness_peak_bw), "harness_channel": res.harness_channel,
                 "harness_threshold_bw": float(params.harness_threshold_bw),
                 "harness_min_hold_s": float(params.harness_min_hold_s),
                 "hip_min_fraction": float(res.hip_min_fraction),
                 "trunk_max_lean_deg": float(res.trunk_max_lean_deg),
                 "predicted_outcome": "", "predicted_outcome_source": "/hzd attr recovery (slippipe validate)",
                 "units": {"harness_peak_bw": "1 (body weights)", "hip_min_fraction": "1",
                           "trunk_max_lean_deg": "deg"}}
        return {"outcome": Group({}, attrs)}


def _slipped(slips) -> bool:
    """Whether the events stage found a slip (a model slip, or a slide of 3 cm or more: not a microslip)."""
    cols = getattr(slips, "columns", None)
    if not cols or not getattr(slips, "n_rows", 0):
        return False
    if "model_phase" in cols and np.asarray(cols["model_phase"], dtype=bool).any():
        return True
    if "class" in cols:
        return bool(np.isin(np.asarray(cols["class"]).astype(str), ("slide", "slip")).any())
    return "model_phase" not in cols   # files written before the column existed hold only model slips


def _hip_and_trunk(kin):
    """(hip height above the floor in m, trunk angle from the vertical in rad, time) from /kinematics."""
    if not isinstance(kin, Group) or "time" not in kin.items:
        return np.zeros(0), None, np.zeros(0)
    t = np.asarray(kin["time"].data, dtype=float)
    hip = np.full(t.size, np.nan)
    jc = kin.items.get("joint_centres")
    if isinstance(jc, Group):
        for name in ("mid_hip", "pelvis_centre"):
            if name in jc.items:
                hip = np.asarray(jc[name].data, dtype=float)[:, 1]
                break
        # the floor: the feet's lowest markers (the standard lab frame has y up, its origin on the floor)
        feet = [np.asarray(jc[k].data, dtype=float)[:, 1] for k in ("left_heel", "right_heel", "left_toe",
                                                                      "right_toe") if k in jc.items]
        if feet and np.isfinite(np.concatenate(feet)).any():
            hip = hip - float(np.nanpercentile(np.concatenate(feet), 1))
    trunk = None
    sa = kin.items.get("segment_angles")
    if isinstance(sa, Group) and "hat" in sa.items:
        trunk = np.asarray(sa["hat"].data, dtype=float)
    return hip, trunk, t
