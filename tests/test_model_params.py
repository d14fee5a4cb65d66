"""Anthropometric parameters of the biped (slippipe.model.params)."""

import json

import numpy as np
import pytest

from slippipe.errors import SlippipeError
from slippipe.model import PARAM_NAMES, TABLES, BipedParams, ModelParameterError, forward_kinematics, from_height_mass
from slippipe.model import _kernels


def test_winter_default_matches_model_md_table():
    # docs/model.md §7 table for H = 1.75 m, M = 70 kg. Each value is compared to
    # half a unit of its last printed digit (the table's rounding).
    p = from_height_mass(1.75, 70.0)
    expected = {
        "hat_mass": "47.46", "thigh_mass": "7.00", "shank_mass": "3.255", "foot_mass": "1.015",
        "hat_length": "0.504", "thigh_length": "0.4288", "shank_length": "0.4305",
        "hat_com": "0.3155", "thigh_com": "0.1856", "shank_com": "0.1864",
        "hat_inertia": "2.966", "thigh_inertia": "0.1342", "shank_inertia": "0.0550", "foot_inertia": "0.0042",
        "foot_com_x": "0.0648", "foot_com_y": "-0.0245",
        "foot_radius": "0.22", "foot_centre_x": "0.015", "foot_centre_y": "0.096",
    }
    for name, text in expected.items():
        half_unit = 0.5 * 10.0 ** -len(text.split(".")[1])
        assert getattr(p, name) == pytest.approx(float(text), abs=half_unit), name
    assert p.gravity == 9.81


@pytest.mark.parametrize("table", TABLES)
def test_segment_masses_sum_to_body_mass(table):
    # Exact bookkeeping: only float rounding (1e-12 relative).
    p = from_height_mass(1.62, 58.3, table=table)
    assert p.total_mass == pytest.approx(58.3, rel=1e-12)


def test_standing_hip_height_is_model_md_caveat():
    # model.md §1.3 caveat: with Winter lengths and the paper's foot the standing
    # hip is at R - c_y + l_s + l_t = 0.983 m for H = 1.75 m (exact arithmetic).
    p = from_height_mass(1.75, 70.0)
    hip = forward_kinematics(np.zeros(9), p)["hip"]
    assert hip[0] == pytest.approx(-p.foot_centre_x, abs=1e-15)
    assert hip[1] == pytest.approx(0.22 - 0.096 + 0.246 * 1.75 + 0.245 * 1.75, rel=1e-14)


def test_deleva_male_reference_subject_by_hand():
    # At de Leva's reference stature (1741 mm) the lengths are the table's mm
    # values; the composite HAT is recomputed here by hand (same arithmetic,
    # independent code), to 1e-12.
    p = from_height_mass(1.741, 73.0, table="deleva_m")
    assert p.thigh_length == pytest.approx(0.4222, rel=1e-12)
    assert p.shank_length == pytest.approx(0.4403, rel=1e-12)
    assert p.hat_length == pytest.approx(0.5155, rel=1e-12)
    assert p.thigh_com == pytest.approx(0.4095 * 0.4222, rel=1e-12)
    assert p.shank_com == pytest.approx(0.4395 * 0.4403, rel=1e-12)
    assert p.thigh_mass == pytest.approx(0.1416 * 73.0, rel=1e-12)
    assert p.thigh_inertia == pytest.approx(0.1416 * 73.0 * (0.329 * 0.4222) ** 2, rel=1e-12)
    # composite HAT: heights above the hip (m) and masses (fraction)
    parts = [
        (0.4346, (1 - 0.5138) * 0.6033, (0.306 * 0.6033) ** 2),  # trunk CERV-MIDH
        (0.0694, 0.6033 + (1 - 0.5002) * 0.2429, (0.315 * 0.2429) ** 2),  # head VERT-CERV
        (2 * 0.0271, 0.5155 - 0.5772 * 0.2817, (0.269 * 0.2817) ** 2),  # upper arms
        (2 * 0.0162, 0.5155 - 0.2817 - 0.4574 * 0.2689, (0.265 * 0.2689) ** 2),  # forearms
        (2 * 0.0061, 0.5155 - 0.2817 - 0.2689 - 0.79 * 0.0862, (0.513 * 0.0862) ** 2),  # hands
    ]
    m_frac = sum(a for a, _, _ in parts)
    assert m_frac == pytest.approx(0.6028, rel=1e-12)  # model.md §7
    y = sum(a * b for a, b, _ in parts) / m_frac
    inertia = 73.0 * sum(a * (r2 + (b - y) ** 2) for a, b, r2 in parts)
    assert p.hat_mass == pytest.approx(0.6028 * 73.0, rel=1e-12)
    assert p.hat_com == pytest.approx(y, rel=1e-12)
    assert p.hat_inertia == pytest.approx(inertia, rel=1e-12)
    # plausibility: the HAT COM is between the hip and the shoulders, 0.2-0.4 m up
    assert 0.2 < p.hat_com < 0.4


def test_deleva_female_rescales_fractions():
    # de Leva's female fractions sum to 0.9999; they are rescaled so the
    # segments sum to the body mass.
    p = from_height_mass(1.735, 61.9, table="deleva_f")
    total = 0.0668 + 0.4257 + 2 * (0.0255 + 0.0138 + 0.0056 + 0.1478 + 0.0481 + 0.0129)
    assert p.thigh_mass == pytest.approx(0.1478 / total * 61.9, rel=1e-12)
    assert p.thigh_length == pytest.approx(0.3685, rel=1e-12)


def test_tables_differ_but_are_close():
    # Same subject, different tables: leg masses differ (de Leva's thigh is
    # heavier), whole-body mass identical; lengths within 10% of Winter.
    w = from_height_mass(1.75, 70.0)
    d = from_height_mass(1.75, 70.0, table="deleva_m")
    assert d.thigh_mass > w.thigh_mass
    for name in ("thigh_length", "shank_length"):
        assert getattr(d, name) == pytest.approx(getattr(w, name), rel=0.1)


def test_overrides_and_replace():
    p = from_height_mass(1.75, 70.0, foot_radius=0.25, foot_centre_x=0.02)
    assert p.foot_radius == 0.25 and p.foot_centre_x == 0.02
    q = p.replace(hat_mass=50.0)
    assert q.hat_mass == 50.0 and q.thigh_mass == p.thigh_mass
    assert p.hat_mass != 50.0  # frozen original unchanged


def test_unknown_override_suggests_name():
    with pytest.raises(ModelParameterError, match="Did you mean 'foot_radius'"):
        from_height_mass(1.75, 70.0, foot_raduis=0.2)
    with pytest.raises(ModelParameterError, match="unknown parameter"):
        from_height_mass(1.75, 70.0).replace(nonsense=1.0)


def test_unknown_table_and_bad_inputs():
    with pytest.raises(ModelParameterError, match="Did you mean 'deleva_m'"):
        from_height_mass(1.75, 70.0, table="deleva_male")
    with pytest.raises(ModelParameterError, match="height_m"):
        from_height_mass(175.0, 70.0)  # cm instead of m
    with pytest.raises(ModelParameterError, match="mass_kg"):
        from_height_mass(1.75, -70.0)
    with pytest.raises(ModelParameterError, match="must be > 0"):
        from_height_mass(1.75, 70.0, thigh_length=0.0)
    with pytest.raises(ModelParameterError, match="finite"):
        from_height_mass(1.75, 70.0, hat_com=float("nan"))
    with pytest.raises(ModelParameterError, match="real number"):
        from_height_mass(1.75, 70.0).replace(gravity="9.81")
    assert issubclass(ModelParameterError, SlippipeError) and issubclass(ModelParameterError, ValueError)


def test_dict_and_array_round_trip_json():
    p = from_height_mass(1.68, 64.0, table="deleva_f")
    d = p.to_dict()
    assert list(d) == list(PARAM_NAMES)
    assert all(type(v) is float for v in d.values())
    restored = BipedParams.from_dict(json.loads(json.dumps(d)))
    assert restored == p
    assert BipedParams.from_array(p.to_array()) == p
    with pytest.raises(ModelParameterError, match="missing keys"):
        BipedParams.from_dict({k: v for k, v in d.items() if k != "hat_mass"})
    with pytest.raises(ModelParameterError, match="expected shape"):
        BipedParams.from_array(np.ones(3))


def test_array_is_read_only_and_cached():
    p = from_height_mass(1.75, 70.0)
    assert p.array is p.array
    with pytest.raises(ValueError):
        p.array[0] = 1.0
    p.to_array()[0] = 1.0  # a copy: allowed, no effect
    assert p.array[0] == p.hat_mass


def test_kernel_index_constants_match_field_order():
    # The numba kernels index p.array by constants; they must follow PARAM_NAMES.
    for name in PARAM_NAMES:
        assert getattr(_kernels, name.upper()) == PARAM_NAMES.index(name), name
    assert _kernels.N_PARAMS == len(PARAM_NAMES)
