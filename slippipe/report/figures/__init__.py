"""Report figures (pure): arrays in, a :class:`matplotlib.figure.Figure` out.

Every function takes arrays in SI units (angles in rad, lengths in m, forces in
N, time in s), converts to the units shown on the axes (degrees, cm, body
weights), labels every axis with its unit, and returns a Figure built with the
object-oriented API (no pyplot state, no backend selection, no file I/O; the
caller renders it with Agg, see :mod:`slippipe.report.build`). Inside :func:`reuse_figures` (the
report's pages) a function may return the Figure it returned last time, cleared and redrawn with the
new data: render it before the next call of the same function.

The figures follow the paper (Trkov, Chen & Yi 2019): COP path and rolling
circle in the ankle frame (Fig. 4a), joint angles q1..q7 (Figs. 4, 7, 9),
normal and tangential GRF (Figs. 5, 8a-b), RCOF (Fig. 8c), slip distance
(Fig. 7h), each slide's marker track and velocity (docs/slips.md), stick figures (Fig. 6), zero-dynamics phase portraits and the
Poincaré map (Figs. 10-11); plus sync diagnostics and a gait-event timeline.
"""

from ._base import (PAPER_FOOT_CENTRE_M, PAPER_FOOT_RADIUS_M, PHASE_STYLE, SIDE_COLOR, STYLE, clear_figure_pool,
                    drawn_elements, figure_notes, place_labels, reuse_figures, shade_phases)
from .dataset import plot_dataset_rcof, plot_dataset_rollover
from .diagnostics import plot_event_timeline, plot_sync
from .hzd import plot_phase_portrait_2d, plot_phase_portrait_3d, plot_poincare_map, plot_recovery_sweep
from .kinematics import model_pose, plot_joint_angles, plot_slip_distance, plot_stick_figures
from .kinetics import plot_cop_circle, plot_grf, plot_plate_forces, plot_rcof
from .slips import plot_slips

__all__ = [
    "STYLE",
    "PHASE_STYLE",
    "SIDE_COLOR",
    "PAPER_FOOT_RADIUS_M",
    "PAPER_FOOT_CENTRE_M",
    "plot_cop_circle",
    "plot_joint_angles",
    "plot_grf",
    "plot_plate_forces",
    "plot_rcof",
    "plot_slip_distance",
    "plot_slips",
    "plot_stick_figures",
    "plot_phase_portrait_2d",
    "plot_phase_portrait_3d",
    "plot_poincare_map",
    "plot_recovery_sweep",
    "plot_sync",
    "plot_event_timeline",
    "plot_dataset_rcof",
    "plot_dataset_rollover",
    "model_pose",
    "shade_phases",
    "drawn_elements",
    "figure_notes",
    "place_labels",
    "reuse_figures",
    "clear_figure_pool",
]
