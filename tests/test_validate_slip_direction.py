"""Validate refuses a model slip that slides backward (issue 26 item 3): the S3/S4 zero dynamics model a forward slide."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from slippipe.errors import ParameterError
from slippipe.validation.phases import check_slip_directions


def _slip(**kw):
    return {"side": "left", "strike_time": 0.30, "t_start": 0.312, "t_end": 0.40, "distance_m": 0.065, **kw}


def test_a_backward_model_slip_is_refused_with_its_side_onset_and_distance():
    check_slip_directions(SimpleNamespace(slips=(_slip(direction="forward"), _slip(direction=""))))
    with pytest.raises(ParameterError, match=r"validate: the right slip at 0\.890 s slides backward \(distance "
                                             r"-0\.027 m\); the S3 zero dynamics model a forward slide only"):
        check_slip_directions(SimpleNamespace(slips=(_slip(), _slip(side="right", t_start=0.89, distance_m=-0.0272,
                                                                   direction="backward"))))
    # files written before /slips had a direction: the sign of the distance decides
    with pytest.raises(ParameterError, match="slides backward"):
        check_slip_directions(SimpleNamespace(slips=(_slip(distance_m=-0.03),)))
    # the direction column wins over a distance that the detector measured forward at the heel
    check_slip_directions(SimpleNamespace(slips=(_slip(distance_m=-0.001, direction="forward"),)))
