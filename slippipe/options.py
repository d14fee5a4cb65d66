"""Option checking below the stages: the science may use it as well as the stages and the CLI.

:func:`check_option` refuses a value outside a list of allowed ones with a message that names the
option, lists the allowed values and suggests the closest (house style §3: validate first, "Did
you mean ...?"). :mod:`slippipe.stages.base` re-exports both functions for the stages; a science
module (``slippipe.hzd.sweep``) imports them from here, never from a stage.

:data:`HZD_DEFAULTS` holds the defaults of the hzd analysis's options as plain data: the analysis's
:class:`slippipe.hzd.AnalysisOptions` and the hzd stage's ``HzdParams`` both take them from here, so the
command line shows them (``--help``, ``slippipe config``) without importing :mod:`slippipe.hzd`, whose
import (numba, scipy.integrate) takes most of a second.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from types import MappingProxyType
from typing import Any

from .errors import ParameterError

__all__ = ["check_option", "suggest", "HZD_DEFAULTS"]

#: Defaults of the hzd analysis's options, field name -> value (read-only). The single declaration of
#: them: :class:`slippipe.hzd.AnalysisOptions` and ``slippipe.stages.hzd.HzdParams`` use these values.
HZD_DEFAULTS = MappingProxyType({
    "sweep": "none",
    "range": "auto",
    "n": 100,
    "mu_slip": 0.1,
    "mu_slip_static": 0.25,
    "mu_floor": 0.8,
    "invariant": "make",
    "mu_slip_source": "measured",
    "grf_tolerance_bw": 0.05,
    "trailing": "auto",
    "periodic_map": "double stance",
    "map_double_stance": "recorded",
    "ds_squeeze": "torque weights",
})


def suggest(value: str, allowed: Sequence[str]) -> str:
    """``" Did you mean 'x'?"`` for the closest allowed value, or ``""``."""
    close = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1, cutoff=0.5)
    return f" Did you mean {close[0]!r}?" if close else ""


def check_option(name: str, value, allowed: Sequence) -> Any:
    """Check that `value` is one of `allowed`.

    Parameters
    ----------
    name : str
        Option name, for the message (``"events"``, ``"[kinematics] markerset"``).
    value : object
        The value given.
    allowed : sequence
        The allowed values.

    Returns
    -------
    object
        `value`, unchanged.

    Raises
    ------
    ParameterError
        Naming the option, the value, the allowed values and the closest one.
    """
    if value in allowed:
        return value
    listed = ", ".join(repr(a) for a in allowed)
    raise ParameterError(f"{name}: {value!r} is not allowed; expected one of {listed}.{suggest(str(value), allowed)}")
