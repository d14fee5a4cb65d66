"""In-shoe force logs: format round trip, the public ASCII export, every malformed-log error, gaps, pairing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_PUBLIC as PUBLIC

from slippipe.errors import InputFileError
from slippipe.frames import Transform
from slippipe.io.forcelog import (
    COMPONENTS,
    find_forcelog,
    read_forcelog,
    write_forcelog,
)
from slippipe.shoe.sync import raw_forcelog_group

ASC = PUBLIC / "btkdata" / "Trial1-FxFyFzMxMyMz.asc"


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _sample_log(tmp_path: Path, n: int = 200, rate: float = 500.0, **kw) -> tuple[Path, dict]:
    rng = np.random.default_rng(1)
    t = 3.25 + np.arange(n) / rate
    sensors = {s: (rng.normal(0, 50, (n, 3)), rng.normal(0, 5, (n, 3))) for s in ("left", "right")}
    mounting = {"left": Transform("sensor_left", "ankle_left", _rot_z(10.0), np.array([0.03, -0.05, 0.01])),
                "right": (np.eye(3), np.array([0.02, -0.06, -0.01]))}
    p = write_forcelog(tmp_path / "walk01_forcelog.csv", time=t, sensors=sensors, rate_hz=rate, mounting=mounting,
                       trigger=(np.arange(n) % 50 < 5) * 5.0, trigger_info={"c3d_channel": "Sync"}, **kw)
    return p, {"t": t, "sensors": sensors}


def test_round_trip(tmp_path):
    p, truth = _sample_log(tmp_path, sole_height_m={"left": 0.07, "right": 0.072})
    log = read_forcelog(p)
    assert log.rate_hz == 500.0
    assert log.n_samples == 200 and not log.gaps
    # 8 significant digits are written: values agree to 1e-7 relative
    np.testing.assert_allclose(log.time, truth["t"], rtol=0, atol=1e-9)
    for s in ("left", "right"):
        f, m = truth["sensors"][s]
        np.testing.assert_allclose(log.sensors[s].channels["force"].data, f, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(log.sensors[s].channels["moment"].data, m, rtol=1e-7, atol=1e-9)
        assert log.sensors[s].channels["force"].frame == f"sensor_{s}"
        assert log.feet[s] == s
    np.testing.assert_allclose(log.mounting["left"].rotation, _rot_z(10.0), atol=1e-12)
    assert log.mounting["left"].dst == "ankle_left"
    assert log.trigger is not None and log.trigger.unit == "V"
    assert log.trigger_info["c3d_channel"] == "Sync"
    assert log.sole_height_m == {"left": 0.07, "right": 0.072}
    # raw keeps the file rows; the group carries units and frames
    g = raw_forcelog_group(log)
    assert g["left/force"].unit == "N" and g["left/force"].frame == "sensor_left"
    assert g["left/time"].unit == "s" and g["trigger/trigger"].data.shape == (200,)
    assert g["gaps"].n_rows == 0


def test_foot_wrench_moves_moment_to_the_ankle(tmp_path):
    """M_ankle = R M_s + t x (R F_s), checked against a hand-computed wrench; two sensors of one foot add up."""
    n = 10
    t = np.arange(n) / 100.0
    F = np.tile([10.0, 20.0, 600.0], (n, 1))
    M = np.tile([1.0, -2.0, 0.5], (n, 1))
    R = _rot_z(90.0)
    tr = np.array([0.05, -0.06, 0.0])
    p = write_forcelog(tmp_path / "a_forcelog.csv", time=t, sensors={"left_heel": (F, M), "left_fore": (F, 0 * M)},
                       rate_hz=100.0, mounting={"left_heel": (R, tr), "left_fore": (np.eye(3), np.zeros(3))})
    log = read_forcelog(p)
    assert log.foot_sensors("left") == ["left_heel", "left_fore"]
    f, m = log.foot_wrench("left")
    Fa = R @ F[0]
    expect_m = R @ M[0] + np.cross(tr, Fa)
    np.testing.assert_allclose(f[0], Fa + F[0], atol=1e-9)
    np.testing.assert_allclose(m[0], expect_m, atol=1e-9)
    with pytest.raises(KeyError, match="right"):
        log.foot_wrench("right")


@pytest.mark.skipif(not ASC.exists(), reason=f"{ASC} not available")
def test_public_ascii_export():
    log = read_forcelog(ASC, rate_hz=200.0, sensor="left")
    assert log.n_samples == 200 and log.rate_hz == 200.0
    np.testing.assert_allclose(log.time[[0, -1]], [0.0, 0.995])
    # first row of the file: 0.000,-0.491,-0.521,1.079,0.098,0.000,0.255
    np.testing.assert_allclose(log.sensors["left"].channels["force"].data[0], [-0.491, -0.521, 1.079])
    np.testing.assert_allclose(log.sensors["left"].channels["moment"].data[0], [0.098, 0.0, 0.255])
    assert any("headerless" in p for p in log.problems)
    assert any("no units" in p for p in log.problems)
    # rate inferred from the stamps when not given
    assert read_forcelog(ASC, sensor="right").rate_hz == 200.0
    with pytest.raises(InputFileError, match=r"Trial1-FxFyFzMxMyMz\.asc: line 1: headerless .* sensor='left'"):
        read_forcelog(ASC, rate_hz=200.0)
    with pytest.raises(InputFileError, match=r"5 ms apart .* option says 100 Hz"):
        read_forcelog(ASC, rate_hz=100.0, sensor="left")


HEADER = "time," + ",".join(f"left_{c}" for c in COMPONENTS)


def _row(t: float, v: float = 1.0) -> str:
    return f"{t:.3f}," + ",".join(f"{v:g}" for _ in COMPONENTS)


def _good_rows(n: int = 6) -> list[str]:
    return [_row(k / 100.0) for k in range(n)]


MALFORMED = {
    # name: (file lines, sidecar or None, regex the message must match)
    "too_many_fields": ([HEADER] + _good_rows(3) + [_row(0.03) + ",7"] + [_row(0.04)],
                        None, r"line 5: malformed row: 8 fields, expected 7"),
    "text_field": ([HEADER] + _good_rows(2) + ["0.020,1,2,abc,4,5,6"], None,
                   r"line 4: malformed row: field 4 is 'abc', not a number"),
    "missing_time_value": ([HEADER] + _good_rows(2) + [",1,2,3,4,5,6"], None, r"line 4: .*time value is missing"),
    "repeated_time": ([HEADER] + _good_rows(3) + [_row(0.02)], None,
                      r"line 5: repeated time stamp: 0\.02 s after 0\.02 s at line 4\. Time must increase"),
    "time_goes_back": ([HEADER] + _good_rows(3) + [_row(0.015)], None,
                       r"line 5: non-monotonic .*0\.015 s after 0\.02 s at line 4"),
    "missing_column": (["time,left_Fx,left_Fy,left_Fz,left_Mx,left_My"]
                       + [f"{k / 100:.2f},1,2,3,4,5" for k in range(4)],
                       None, r"line 1: sensor 'left' lacks columns \['left_Mz'\]"),
    "unknown_column": (["time,left_Fx,left_Fy,left_Fz,left_Mx,left_My,left_Mz,trigr"] +
                       [f"{k / 100:.2f},1,2,3,4,5,6,0" for k in range(4)], None,
                       r"line 1: unknown column 'trigr'.*Did you mean 'trigger'\?"),
    "no_time_column": (["t,left_Fx,left_Fy,left_Fz,left_Mx,left_My,left_Mz"]
                       + [f"{k / 100:.2f},1,2,3,4,5,6" for k in range(4)],
                       None, r"line 1: (unknown column 't'|no 'time' column)"),
    "unknown_force_unit": ([HEADER] + _good_rows(), {"units": {"force": "kgf"}},
                           r"units\.force: unknown unit 'kgf'; expected one of"),
    "unknown_moment_unit": ([HEADER] + _good_rows(), {"units": {"moment": "Nm2"}},
                            r"units\.moment: unknown unit 'Nm2'.*Did you mean 'Nm'\?"),
    "rate_contradicts": ([HEADER] + _good_rows(), {"SamplingFrequency": 1000.0},
                         r"time: time stamps are 10 ms apart .* sidecar says 1000 Hz"),
    "off_grid": ([HEADER] + _good_rows(4) + [_row(0.035)], None,
                 r"line 6: time stamp 0\.035 s is 0\.50 sample periods off the 100 Hz sample grid"),
    "bad_rotation": ([HEADER] + _good_rows(), {"sensors": {"left": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}}},
                     r"sensors\.left\.rotation: not a proper rotation .*polarity"),
    "sidecar_sensor_absent": ([HEADER] + _good_rows(), {"sensors": {"left": {}, "right": {}}},
                              r"sidecar describes sensor 'right' but the file has no right_Fx"),
    "bad_foot": ([HEADER] + _good_rows(), {"sensors": {"left": {"foot": "lft"}}},
                 r"sensors\.left\.foot: expected 'left' or 'right', got 'lft'.*Did you mean 'left'\?"),
    "empty": (["# only a comment"], None, r"file: empty"),
    "bad_trigger_threshold": ([HEADER] + _good_rows(), {"trigger": {"threshold": "high"}},
                              r"trigger\.threshold: expected a number, got 'high'"),
    "unknown_trigger_key": ([HEADER] + _good_rows(), {"trigger": {"chanel": "Sync"}},
                            r"trigger\.chanel: unknown key.*Did you mean 'c3d_channel'\?"),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_logs_name_file_line_and_fix(tmp_path, name):
    lines, sidecar, pattern = MALFORMED[name]
    p = tmp_path / f"{name}_forcelog.csv"
    p.write_text("\n".join(lines) + "\n")
    if sidecar is not None:
        p.with_suffix(".json").write_text(json.dumps(sidecar))
    with pytest.raises(InputFileError, match=pattern) as info:
        read_forcelog(p)
    msg = str(info.value)
    assert msg.startswith(str(p.with_suffix("")))  # names the log (or its sidecar, same stem)
    assert "\n" not in msg


def test_bad_sidecar_json(tmp_path):
    p = tmp_path / "x_forcelog.csv"
    p.write_text("\n".join([HEADER] + _good_rows()) + "\n")
    p.with_suffix(".json").write_text('{"SamplingFrequency": 100,\n "units": {"force": "N",}}')
    with pytest.raises(InputFileError, match=r"x_forcelog\.json: line 2: not valid JSON"):
        read_forcelog(p)


def test_dropped_samples_short_filled_long_nan(tmp_path):
    rate = 1000.0
    n = 400
    k = np.arange(n)
    t = 10.0 + k / rate
    f = np.column_stack([k * 1.0, -k * 2.0, 500.0 + k])  # linear: interpolation is exact
    m = np.column_stack([k * 0.01, k * 0.0, -k * 0.02])
    drop = np.zeros(n, dtype=bool)
    drop[50:53] = True      # 3 samples: filled
    drop[100:105] = True    # 5 samples: filled (limit is inclusive)
    drop[200:212] = True    # 12 samples: NaN
    f_nan = f.copy()
    f_nan[300, 1] = np.nan  # one empty field: that sensor's sample is missing, filled
    keep = ~drop
    p = write_forcelog(tmp_path / "d_forcelog.csv", time=t[keep], sensors={"right": (f_nan[keep], m[keep])},
                       rate_hz=rate)
    log = read_forcelog(p)
    assert log.n_samples == n
    F = log.sensors["right"].channels["force"].data
    filled = log.sensors["right"].channels["filled"].data
    np.testing.assert_allclose(F[50:53], f[50:53], atol=1e-6)
    np.testing.assert_allclose(F[100:105], f[100:105], atol=1e-6)
    assert np.all(np.isnan(F[200:212])) and np.all(np.isfinite(F[199])) and np.all(np.isfinite(F[212]))
    np.testing.assert_allclose(F[300], f[300], atol=1e-6)
    assert filled[50:53].all() and filled[100:105].all() and filled[300] and not filled[200:212].any()
    assert int(filled.sum()) == 3 + 5 + 1
    rows = sorted((g.sensor, round(g.t_start, 4), g.n_samples, g.filled) for g in log.gaps)
    assert rows == [("*", 10.05, 3, True), ("*", 10.1, 5, True), ("*", 10.2, 12, False), ("right", 10.3, 1, True)]
    assert any("20 dropped samples" in s and "3 gaps" in s for s in log.problems)
    # raw stays untouched: only the rows of the file, with the empty field as NaN
    assert log.raw["right"].time.size == keep.sum()
    assert np.isnan(log.raw["right"].channels["force"].data).sum() == 1
    # no filling at all
    log0 = read_forcelog(p, max_fill_samples=0)
    assert np.isnan(log0.sensors["right"].channels["force"].data).any(axis=1).sum() == 21


def test_counter_mismatch_is_reported(tmp_path):
    rate = 100.0
    t = np.arange(20) / rate
    p = write_forcelog(tmp_path / "c_forcelog.csv", time=t, sensors={"left": (np.ones((20, 3)), np.zeros((20, 3)))},
                       rate_hz=rate, counter=True)
    assert not any("counter" in s for s in read_forcelog(p).problems)
    text = p.read_text().splitlines()
    cols = text[11].split(",")
    cols[1] = "99"
    text[11] = ",".join(cols)
    p.write_text("\n".join(text) + "\n")
    assert any("counter disagrees" in s and "line 12" in s for s in read_forcelog(p).problems)


def test_headerless_with_sidecar_columns(tmp_path):
    t = np.arange(30) / 250.0
    f = np.tile([1.0, 2.0, 3.0], (30, 1))
    p = write_forcelog(tmp_path / "h_forcelog.asc", time=t, sensors={"right": (f, 0.1 * f)}, rate_hz=250.0,
                       header=False)
    log = read_forcelog(p)
    assert list(log.sensors) == ["right"] and log.rate_hz == 250.0
    np.testing.assert_allclose(log.sensors["right"].channels["moment"].data[3], [0.1, 0.2, 0.3])


def test_find_forcelog_pairs_by_name(tmp_path):
    c3d = tmp_path / "walk03.c3d"
    c3d.write_bytes(b"")
    assert find_forcelog(c3d) is None
    log = tmp_path / "walk03_forcelog.csv"
    log.write_text(HEADER + "\n")
    assert find_forcelog(c3d) == log
    zipped = tmp_path / "walk03.c3d.zip"
    assert find_forcelog(zipped) == log
    bids = tmp_path / "sub-01_ses-01_task-walk_run-03_tracksys-vicon_motion.c3d"
    blog = tmp_path / "sub-01_ses-01_task-walk_run-03_tracksys-forceshoe_motion.csv"
    blog.write_text(HEADER + "\n")
    assert find_forcelog(bids) == blog
    (tmp_path / "sub-01_ses-01_task-walk_run-03_tracksys-forcelog_motion.CSV").write_text(HEADER + "\n")
    with pytest.raises(InputFileError, match="several logs match this trial"):
        find_forcelog(bids)


# ----------------------------------------------------------------------------------------------
# hostile sidecars and values (issue 10): one clear error, or a note with the number found
# ----------------------------------------------------------------------------------------------
def test_sidecar_not_utf8(tmp_path):
    p, _ = _sample_log(tmp_path)
    side = p.with_suffix(".json")
    side.write_bytes(side.read_bytes().replace(b'"N"', b'"\xff\xfeN"'))
    with pytest.raises(InputFileError, match=r"sidecar: not UTF-8 text") as info:
        read_forcelog(p)
    assert str(side) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("version,needle", [(99, "is 99; this slippipe reads version 1"),
                                            ("one", "expected a positive integer, got 'one'"),
                                            (0, "expected a positive integer, got 0")])
def test_sidecar_format_version(tmp_path, version, needle):
    p, _ = _sample_log(tmp_path)
    side = p.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["format_version"] = version
    side.write_text(json.dumps(meta))
    with pytest.raises(InputFileError, match="format_version") as info:
        read_forcelog(p)
    assert needle in str(info.value)


def test_sidecar_with_nan_is_refused(tmp_path):
    p, _ = _sample_log(tmp_path)
    side = p.with_suffix(".json")
    side.write_text(side.read_text().replace('"SamplingFrequency": 500.0', '"SamplingFrequency": NaN'))
    with pytest.raises(InputFileError, match="NaN is not a JSON number"):
        read_forcelog(p)


def _walking_log(tmp_path, *, peak_n: float = 800.0, unit: str = "N"):
    """A log whose left shoe carries a 0.6 s stance of ``peak_n`` (in the file's unit)."""
    rate, n = 1000.0, 2000
    t = np.arange(n) / rate
    fy = np.where((t > 0.5) & (t < 1.1), peak_n * np.sin(np.pi * (t - 0.5) / 0.6), 0.0)
    zero = np.zeros((n, 3))
    f = np.column_stack([0.1 * fy, fy, 0.02 * fy])
    p = write_forcelog(tmp_path / "w_forcelog.csv", time=t, sensors={"left": (f, zero)}, rate_hz=rate)
    side = p.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["units"]["force"] = unit
    side.write_text(json.dumps(meta))
    return p


def test_force_unit_kn_on_newton_values_is_refused(tmp_path):
    """The issue's case: a log in N whose sidecar says kN gives 800 kN peaks: refused, naming the unit."""
    p = _walking_log(tmp_path, peak_n=800.0, unit="kN")
    with pytest.raises(InputFileError, match=r"units\.force: sensor 'left' peaks at 80\d\.?\d* kN") as info:
        read_forcelog(p)
    assert "Read as N, the peak would be 80" in str(info.value)
    # the same values in N are fine, and kN on kN values too
    for sub, peak, unit in (("n", 800.0, "N"), ("kn", 0.8, "kN")):
        (tmp_path / sub).mkdir()
        log = read_forcelog(_walking_log(tmp_path / sub, peak_n=peak, unit=unit))
        f, _ = log.foot_wrench("left")
        assert np.max(f[:, 1]) == pytest.approx(800.0, rel=1e-6)


def test_huge_values_never_become_inf(tmp_path):
    """1e308 in a force cell (x 1000 for kN would be inf): the sample is dropped as missing, with a note."""
    p = _walking_log(tmp_path)
    lines = p.read_text().splitlines()
    cells = lines[800].split(",")
    cells[2] = "1e308"
    lines[800] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    log = read_forcelog(p)
    f, m = log.foot_wrench("left")
    assert not np.isinf(f).any() and not np.isinf(m).any()
    assert any("beyond +-1e+06" in s and "1e+308" in s for s in log.problems)
    # one sample missing: filled from its neighbours (a short gap), flagged
    assert log.sensors["left"].channels["filled"].data.sum() == 1
    # many such rows: the log is refused
    for i in range(100, 400):
        cells = lines[i].split(",")
        cells[2] = "1e308"
        lines[i] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFileError, match="rows of sensor 'left' hold values beyond"):
        read_forcelog(p)


def test_time_stamps_spanning_ages_are_refused(tmp_path):
    p = _walking_log(tmp_path)
    lines = p.read_text().splitlines()
    lines[-1] = ",".join(["1e12"] + lines[-1].split(",")[1:])
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFileError, match="more than 90 % of the log would be missing"):
        read_forcelog(p)
