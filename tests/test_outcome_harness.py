"""The harness load cell's verdict on synthetic signals: the 30 % BW edge, short spikes, a reversed or missing channel."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from slippipe.gait.outcome import harness_outcome

ROOT = Path(__file__).resolve().parents[1]
SIM01 = ROOT / "raw" / "sub-sim01" / "ses-01" / "motion" / "sub-sim01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
BW = 70.0 * 9.80665
RATE = 500.0
#: the stage's default hold (0.02 s) at the simulated analog rate
HOLD = 10


def _load(level_bw: float, width_s: float, *, offset_n=5.0, noise_n=1.0, seed=0):
    """3 s of an unloaded load cell (offset + noise) with a flat-topped load of ``level_bw`` lasting ``width_s``
    from t = 2 s (a 20 ms ramp either side)."""
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    ramp = np.clip(np.minimum(t - 2.0, 2.0 + width_s - t) / 0.02 + 1.0, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    return offset_n + noise_n * rng.standard_normal(t.size) + level_bw * BW * ramp


@pytest.mark.parametrize("seed", range(5))
def test_threshold_edges_29_and_31_percent(seed):
    # 1 N noise is 0.15 % BW: a held load of 29 % (31 %) is under (over) 30 % by 7 noise s.d.
    below = harness_outcome(_load(0.29, 0.3, seed=seed), BW, slipped=True, min_samples=HOLD)
    above = harness_outcome(_load(0.31, 0.3, seed=seed), BW, slipped=True, min_samples=HOLD)
    assert below.outcome == "slip, recovered" and below.source == "harness"
    assert above.outcome == "fall" and above.source == "harness"
    # the held peak is the plateau less about 2-3 noise s.d. (the lowest of 10 samples): within 0.6 % BW
    assert below.harness_peak_bw == pytest.approx(0.29, abs=0.006)
    assert above.harness_peak_bw == pytest.approx(0.31, abs=0.006)
    assert harness_outcome(_load(0.29, 0.3, seed=seed), BW, slipped=False, min_samples=HOLD).outcome == "no slip"


def test_a_short_spike_is_no_fall_a_held_load_is():
    sig = _load(0.0, 0.0)
    sig[1000:1003] += 0.8 * BW                       # 6 ms at 80 % BW: a knock on the rope
    res = harness_outcome(sig, BW, slipped=False, min_samples=HOLD)
    assert res.outcome == "no slip" and res.harness_peak_bw < 0.02
    # without the hold the single samples decide (the stage's 1-sample behaviour before the hold)
    assert harness_outcome(sig, BW, slipped=False, min_samples=1).outcome == "fall"
    held = _load(0.0, 0.0)
    held[1000:1000 + HOLD] += 0.8 * BW               # held for exactly the hold: a fall
    assert harness_outcome(held, BW, slipped=False, min_samples=HOLD).harness_peak_bw == pytest.approx(0.8, abs=0.01)


def test_a_load_cell_wired_in_compression_reads_the_same():
    sig = _load(0.45, 0.2)
    res = harness_outcome(2 * 5.0 - sig, BW, slipped=True, min_samples=HOLD)   # the sign flipped about its offset
    assert res.outcome == "fall" and res.harness_peak_bw == pytest.approx(0.45, abs=0.006)


def test_no_samples_is_an_error_not_a_verdict():
    with pytest.raises(ValueError, match="missing"):
        harness_outcome(np.full(100, np.nan), BW, slipped=False)


def _ingest_with_harness(tmp_path, monkeypatch, load_fn, *args):
    """Ingest the committed walk sim01 with its harness channel replaced by ``load_fn(time)``; the /outcome attrs."""
    from click.testing import CliRunner

    import slippipe.io.c3d as c3dmod
    from slippipe import open_trial
    from slippipe.cli import cli
    from slippipe.trial import Channel, Stream

    real = c3dmod.read_trial

    def patched(*a, **k):
        t = real(*a, **k)
        an = t.analog
        labels = list(an.attrs["labels"])
        data = np.array(an.channels["data"].data, dtype=float)
        data[:, labels.index("Harness")] = load_fn(an.time)
        ch = an.channels["data"]
        stream = Stream(an.time, {"data": Channel(data, ch.unit, None, (), dict(ch.attrs))}, an.rate_hz,
                        dict(an.attrs))
        return dataclasses.replace(t, analog=stream)

    monkeypatch.setattr(c3dmod, "read_trial", patched)
    src = tmp_path / "raw"
    src.mkdir(parents=True)
    shutil.copy(SIM01, src / SIM01.name)
    res = CliRunner().invoke(cli, ["ingest", str(src), "-o", str(tmp_path / "p"), "--no-progress", *args])
    assert res.exit_code == 0, res.output
    with open_trial(next((tmp_path / "p").rglob("*_trial.h5"))) as t:
        return dict(t.group("outcome").attrs)


def test_stage_a_missing_harness_channel_falls_back_to_the_kinematic_criterion(tmp_path, monkeypatch):
    # the channel is there but every sample is missing (a disconnected load cell): no crash, the kinematics decide
    a = _ingest_with_harness(tmp_path, monkeypatch, lambda t: np.full(t.size, np.nan))
    assert a["outcome"] == "no slip" and a["outcome_source"] == "kinematic", a
    assert 0.9 < a["hip_min_fraction"] <= 1.0


def test_stage_a_spike_on_the_walk_is_no_fall_a_held_31_percent_is(tmp_path, monkeypatch):
    bw = 70.0 * 9.80665     # sim01's /subject mass
    spike = _ingest_with_harness(tmp_path / "a", monkeypatch,
                                 lambda t: 3.0 + 0.9 * bw * ((t > 1.0) & (t < 1.008)))
    assert spike["outcome"] == "no slip" and spike["outcome_source"] == "harness", spike
    assert spike["harness_peak_bw"] < 0.01 and spike["harness_min_hold_s"] == 0.02
    held = _ingest_with_harness(tmp_path / "b", monkeypatch, lambda t: 3.0 + 0.31 * bw * ((t > 1.0) & (t < 1.3)))
    assert held["outcome"] == "fall" and held["harness_peak_bw"] == pytest.approx(0.31, abs=0.002), held
