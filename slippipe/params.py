"""Parameters of the commands that are not stages: ingest's raw reader, and export.

They are declared like a stage's parameters (:func:`slippipe.stages.base.param`),
so one declaration gives the command-line option, its ``--help`` text with
the default, the value check, and the key of a ``[ingest]`` or ``[export]``
table in ``slippipe.toml`` (:mod:`slippipe.config`). Subject data (mass,
height) are not lab parameters and stay command-line options.
"""

from __future__ import annotations

from dataclasses import dataclass

from .stages.base import StageParams, param

__all__ = ["ReaderParams", "ExportParams", "SummaryParams", "COMMAND_TABLES"]


@dataclass(frozen=True)
class ReaderParams(StageParams):
    """How ``slippipe ingest`` reads and writes a trial (table ``[ingest]``).

    Stored as the root attribute ``reader_params`` of every trial file.
    """

    fz_min_n: float = param(20.0, min=0.0, cli="--fz-min",
                            help="Force-plate COP is NaN where |vertical force| is below this (N).")
    forcelog_rate_hz: float | None = param(None, min=0.0, min_open=True, cli="--forcelog-rate",
                                           help="Sampling rate of headerless force logs without a JSON "
                                                "sidecar (Hz); none: from the sidecar.")
    compress: bool = param(True, flag="--no-compress", help="Compress large numeric datasets, losslessly: Blosc (zstd, "
                           "bit-shuffle) through hdf5plugin, or LZF + shuffle when hdf5plugin cannot be imported. "
                           "Plain h5py readers must `import hdf5plugin` first (docs/hdf5.md, Storage).")


@dataclass(frozen=True)
class ExportParams(StageParams):
    """What ``slippipe export`` writes (table ``[export]``)."""

    units: str = param("m", choices=("m", "mm"), help="Length unit of the .trc markers (OpenSim only).")
    frame: str = param("sagittal", choices=("sagittal", "lab"),
                       help="Coordinates of the OpenSim files: slippipe's sagittal path frame (what the "
                            "7-link model moves in), or the lab frame.")
    table: str = param("winter", choices=("winter", "deleva_m", "deleva_f"),
                       help="Anthropometric table of the .osim model when the trial has no /model/params.")
    ik_markers: str = param("chain", choices=("chain", "joint-centres", "markers"),
                            help="Markers the exported IK setup tracks: chain (m7_: the measured segment "
                                 "directions on the model's lengths; IK returns slippipe's q), joint-centres "
                                 "(slp_: the measured joint centres, OpenSim's least-squares fit), or markers "
                                 "(the marker set's own markers placed on the bodies).")
    run: str = param("none", choices=("none", "ik", "ik+id"),
                     help="Run OpenSim's InverseKinematicsTool (ik), and InverseDynamicsTool (ik+id), on the "
                          "exported files, and compare OpenSim's IK with slippipe's q1..q7 (needs the opensim "
                          "package).")


@dataclass(frozen=True)
class SummaryParams(StageParams):
    """What ``slippipe summary`` compares (table ``[summary]``; docs/summary.md)."""

    condition: str = param("auto", help="Condition of each trial: auto, none, task, acq, run, ses, folder, or a "
                                        "column of sessions.tsv / participants.tsv.")
    spm_variables: str = param("hip_flexion,knee_flexion,ankle_flexion,grf_normal:stance,grf_ap:stance,rcof:stance",
                               help="Curves compared by SPM between each pair of conditions (variable[:phase], "
                                    "comma separated; phase cycle or stance, default cycle).")
    spm_unit: str = param("auto", choices=("auto", "participant", "trial", "cycle"),
                          help="Observation of the SPM tests: participant means, trial means or cycles (auto: "
                               "participants when >= 3 per condition, else trials, else cycles).")
    alpha: float = param(0.05, min=0.0, max=0.5, min_open=True, help="Family-wise alpha of the SPM tests.")
    normative: str = param("", help="CSV of normative bands (variable, phase, percent, mean, sd) drawn behind "
                                    "the curves; empty: none.")


#: Configuration tables that are not stages: name -> parameters class.
COMMAND_TABLES = {"ingest": ReaderParams, "export": ExportParams, "summary": SummaryParams}
