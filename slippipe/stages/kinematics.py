"""Stage ``kinematics``: filtered markers, joint centres and sagittal segment angles (``/kinematics``).

The science is in :mod:`slippipe.gait.sagittal`; this module declares the
stage's inputs, outputs and parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import MarkerSetError, ParameterError
from .base import Stage, StageContext, StageParams, StageSkipped, param

__all__ = ["KinematicsStage", "KinematicsStageParams"]


@dataclass(frozen=True)
class KinematicsStageParams(StageParams):
    """Parameters of the kinematics stage (``slippipe ingest --help``)."""

    markerset: str | None = param(None, help="Marker set: a built-in name or a JSON/TOML mapping file "
                                  "(default: chosen from the labels, Plug-in Gait first).", cli="--markerset")
    cutoff_hz: float | str | None = param("residual", help="Marker low-pass cutoff, zero-lag Butterworth, order 4, "
                                          "two-pass corrected: 'residual' (per marker by Winter's residual analysis, "
                                          "4-15 Hz) or a frequency in Hz.", cli="--cutoff", flag="--no-filter")
    max_gap: int = param(10, help="Longest marker gap filled by cubic spline (frames); longer gaps stay NaN.",
                         min=0)
    plane: str = param("body", help="Sagittal plane: follow the body's heading frame by frame (body), the lab x-y "
                       "plane (lab), or the plane of the overall progression (progression).",
                       choices=("body", "lab", "progression"))
    treadmill: bool | None = param(None, help="The trial is on a treadmill (--treadmill) or overground "
                                   "(--overground); speeds, slips and kinematic events are then relative to the belt.",
                                   cli="--treadmill", flag="--overground", tristate=True)

    def __post_init__(self):
        # one type whatever the source: "8" (command line), 8 (TOML) and 8.0 are the frequency 8.0 Hz
        from ..methods.filtering import parse_cutoff

        try:
            object.__setattr__(self, "cutoff_hz", parse_cutoff(self.cutoff_hz))
        except ValueError as exc:
            raise ParameterError(f"kinematics cutoff_hz: {exc}") from None
        super().__post_init__()


class KinematicsStage(Stage):
    """Sagittal kinematics of the 7-link model's segments (no stance labelling: see ``events``)."""

    name = "kinematics"
    version = 4
    reads = ("raw",)
    optional = ("calibration",)
    owns = ("kinematics",)
    Params = KinematicsStageParams
    description = "joint centres and sagittal segment angles"

    def run(self, ctx: StageContext, params: KinematicsStageParams) -> dict:
        from ..gait.sagittal import KinematicsParams, compute_sagittal
        from ..methods.filtering import FilterParams, parse_cutoff

        ctx.group("raw")
        trial = ctx.trial
        if trial.points.n_samples < 2 or not trial.marker_labels:
            raise StageSkipped("the trial has no marker trajectories")
        kp = KinematicsParams(markerset=ctx.extras.get("markerset_object", params.markerset),
                              filter=FilterParams(cutoff_hz=parse_cutoff(params.cutoff_hz), max_gap=params.max_gap),
                              plane=params.plane, treadmill=params.treadmill)
        calibration = ctx.extras.get("calibration")
        if calibration is not None:
            kp = calibration.apply(kp)
        try:
            sag = compute_sagittal(trial, params=kp)
        except MarkerSetError as exc:
            raise StageSkipped(str(exc)) from None
        ctx.extras["sagittal"] = sag
        return {"kinematics": sag.to_group()}
