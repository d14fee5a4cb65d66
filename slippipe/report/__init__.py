"""``slippipe report``: figures and HTML/PDF pages per trial and per dataset.

:mod:`.figures` draws (pure: arrays in, Figure out), :mod:`.build` writes pages.
Public entry points: :func:`build_trial_report` and :func:`build_index`.
"""

from .build import FORMATS, KEY_FIGURES, ReportResult, build_index, build_trial_report

__all__ = ["FORMATS", "KEY_FIGURES", "ReportResult", "build_index", "build_trial_report"]
