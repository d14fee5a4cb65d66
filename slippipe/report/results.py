"""The outcome of one trial's report (:class:`ReportResult`), shared by the trial page builder and the dataset index."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ._access import jsonable

__all__ = ["ReportResult"]


@dataclass
class ReportResult:
    """Outcome of one trial's report (also one row of the dataset index; see :meth:`to_dict`).

    Attributes
    ----------
    source : str
        Trial file.
    trial_id : str
        Trial identity (root attribute ``trial_id``).
    status : str
        ``"ok"`` or ``"failed"``.
    page : str
        The page written (``.html`` or ``.pdf``), "" when none.
    error : str
        One-line reason when failed.
    subject : str
        Subject identity ("" when unknown).
    participant : str
        Participant (``/subject`` attr ``participant_id``, else the subject).
    calibration_role : str
        Root attr ``calibration_role`` ("" for a walk).
    calibration_used_by : list of str
        For a calibration trial: the walks that used it.
    calibration_uses : list of str
        For a walk: the calibration it used (``/calibration``).
    row : dict
        Key figures (see :data:`KEY_FIGURES`), SI units, None when not available.
    figures : dict of str to list of str
        Per figure drawn, the files written beside the page (its SVG with ``svg=True``; else none: the
        PNG is embedded in the page).
    missing : dict of str to str
        Stages missing from the file and why.
    stale : dict of str to str
        Stale stages and why.
    step_rcof : list of (str, float, bool)
        Per step: side, peak RCOF (weight acceptance), slipped.
    rollover_radius_m : float
        Pooled rollover radius (NaN when none).
    rollover_well_conditioned : bool
        Whether that fit is well conditioned.
    rollover_fits : list of dict
        Per foot, the shank-frame roll-over fit (:func:`slippipe.report.facts.rollover_fits`).
    available_cof : float
        Available friction given at ingest (NaN when not given).
    seconds : float
        Wall time.
    """

    source: str
    trial_id: str = ""
    status: str = "failed"
    page: str = ""
    error: str = ""
    subject: str = ""
    participant: str = ""
    calibration_role: str = ""
    calibration_used_by: list = field(default_factory=list)
    calibration_uses: list = field(default_factory=list)
    row: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    missing: dict = field(default_factory=dict)
    stale: dict = field(default_factory=dict)
    step_rcof: list = field(default_factory=list)
    rollover_radius_m: float = float("nan")
    rollover_well_conditioned: bool = False
    rollover_fits: list = field(default_factory=list)
    available_cof: float = float("nan")
    seconds: float = 0.0

    def to_dict(self) -> dict:
        """Plain dict for JSON (NaN becomes None)."""
        return jsonable(asdict(self))
