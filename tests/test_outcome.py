"""The trial outcome (/outcome): harness load cell first, then the kinematic criterion, stated as such."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from slippipe.gait.outcome import find_harness_channel, harness_outcome, kinematic_fall

ROOT = Path(__file__).resolve().parents[1]
SIM01 = ROOT / "raw" / "sub-sim01" / "ses-01" / "motion" / "sub-sim01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
BW = 70.0 * 9.80665


def test_harness_peak_decides_with_its_offset_removed():
    t = np.linspace(0, 3, 3001)
    offset = 35.0                                   # an unloaded load cell reads its own offset
    calm = offset + 2.0 * np.sin(7 * t)
    caught = calm + 0.45 * BW * np.exp(-((t - 2.0) / 0.05) ** 2)
    res = harness_outcome(caught, BW, slipped=True, channel="Harness")
    assert res.outcome == "fall" and res.source == "harness"
    assert res.harness_peak_bw == pytest.approx(0.45, abs=0.01)   # the offset is not counted as load
    res = harness_outcome(calm + 0.2 * BW * np.exp(-((t - 2.0) / 0.05) ** 2), BW, slipped=True)
    assert res.outcome == "slip, recovered" and res.harness_peak_bw == pytest.approx(0.2, abs=0.01)
    assert harness_outcome(calm, BW, slipped=False).outcome == "no slip"


def test_harness_channel_found_by_name():
    labels = ["Fx1", "Fy1", "Fz1", "Harness Load Cell", "EMG1"]
    assert find_harness_channel(labels) == 3
    assert find_harness_channel(labels, "emg1") == 4
    assert find_harness_channel(["Fx1", "Fz1"]) is None


def test_kinematic_fall_by_drop_descent_and_lean():
    t = np.linspace(0, 2, 201)
    walk = 0.92 + 0.025 * np.sin(2 * np.pi * 1.8 * t)           # the hips bob ~2.5 cm at 1.8 Hz
    res = kinematic_fall(t, walk, np.radians(5) * np.ones_like(t), slipped=False)
    assert res.outcome == "no slip" and res.source == "kinematic" and "criterion" in res.reason
    falling = walk.copy()
    falling[t > 1.5] -= 1.2 * (t[t > 1.5] - 1.5)                # 1.2 m/s down for 0.5 s: 60 cm
    assert kinematic_fall(t, falling, slipped=True).outcome == "fall"
    slow = walk.copy()
    slow[t > 1.0] -= 0.2 * (t[t > 1.0] - 1.0)                   # 0.2 m/s: a crouch, 20 cm ... 78 %: a drop
    assert kinematic_fall(t, slow, slipped=True).outcome == "fall"
    lean = np.radians(np.where(t > 1.5, 75.0, 5.0))
    res = kinematic_fall(t, walk, lean, slipped=True)
    assert res.outcome == "fall" and "trunk" in res.reason
    assert kinematic_fall(t, np.full_like(t, np.nan), slipped=True).source == "none"


def _outcome(path: Path) -> dict:
    from slippipe import open_trial

    with open_trial(path) as t:
        return dict(t.group("outcome").attrs)


def _ingest(src, out, *args):
    from click.testing import CliRunner

    from slippipe.cli import cli

    res = CliRunner().invoke(cli, ["ingest", str(src), "-o", str(out), "--no-progress", *args])
    assert res.exit_code == 0, res.output
    return next(Path(out).rglob("*_trial.h5"))


def test_walk_without_harness_is_no_slip_by_the_kinematic_criterion(tmp_path):
    src = tmp_path / "raw"
    src.mkdir()
    shutil.copy(SIM01, src / SIM01.name)
    a = _outcome(_ingest(src, tmp_path / "p"))
    # the simulated trials carry a slack harness channel; the walk is no slip whichever decides
    assert a["outcome"] == "no slip" and a["outcome_source"] in ("harness", "kinematic"), a
    if a["outcome_source"] == "harness":
        assert a["harness_peak_bw"] < 0.1
    else:
        assert 0.9 < a["hip_min_fraction"] <= 1.0


def test_harness_channel_in_the_c3d_decides(tmp_path, monkeypatch):
    import slippipe.io.c3d as c3dmod
    from slippipe.trial import Channel, Stream

    real = c3dmod.read_trial

    def with_harness(*args, **kwargs):
        t = real(*args, **kwargs)
        a = t.analog
        tt = a.time
        load = 12.0 + 0.4 * BW * np.exp(-((tt - tt[-1] + 0.5) / 0.04) ** 2)   # caught: 40 % BW
        data = np.column_stack([a.channels["data"].data, load])
        attrs = dict(a.attrs, labels=tuple(a.attrs["labels"]) + ("Catch rope",), units=tuple(a.attrs["units"]) + ("N",))
        stream = Stream(tt, {"data": Channel(data, a.channels["data"].unit, None, (), dict(a.channels["data"].attrs))},
                        a.rate_hz, attrs)
        return dataclasses.replace(t, analog=stream)

    monkeypatch.setattr(c3dmod, "read_trial", with_harness)
    src = tmp_path / "raw"
    src.mkdir()
    shutil.copy(SIM01, src / SIM01.name)
    a = _outcome(_ingest(src, tmp_path / "p", "--harness-channel", "Catch rope"))
    assert a["outcome"] == "fall" and a["outcome_source"] == "harness" and a["harness_channel"] == "Catch rope"
    # the body weight is /subject's (70 kg in the sample's C3D); the peak is the load held for 20 ms (the stage's
    # harness_min_hold_s): of this Gaussian, its value 10 ms either side of the top
    assert a["harness_peak_bw"] == pytest.approx(0.4 * np.exp(-(0.01 / 0.04) ** 2), abs=0.005)


@pytest.mark.slow
def test_simulated_slip_fall_is_a_fall(tmp_path):
    from click.testing import CliRunner

    from slippipe.cli import cli

    res = CliRunner().invoke(cli, ["simulate", "slip-fall", "-o", str(tmp_path / "sim"), "--subject", "sim05",
                                   "--seed", "3"])
    assert res.exit_code == 0, res.output
    a = _outcome(_ingest(tmp_path / "sim", tmp_path / "p"))
    assert a["outcome"] == "fall", a
