"""`slippipe hzd PATH`: the recovery boundary of a sample slip trial, and one clear line when there is none."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import pytest

from slippipe.cli import main

RAW = Path(__file__).resolve().parents[1] / "raw"


def _validated(tmp_path, subject):
    src = RAW / subject
    if not src.is_dir():
        pytest.skip(f"raw/{subject} absent")
    raw = tmp_path / "raw"
    # the walk or slip only: with the session's hip range-of-motion trial the slip's HZD verdict is a known miss
    # (tests/test_truth_regression.py); the machinery is checked on the regression hip centre
    shutil.copytree(src, raw / subject, ignore=shutil.ignore_patterns("*_task-hiprom_*"))
    out = tmp_path / "processed"
    assert main(["ingest", str(raw), "-o", str(out), "--no-progress"]) == 0
    assert main(["validate", str(out), "--no-progress"]) == 0
    return next(p for p in out.rglob("*_trial.h5") if "_task-hiprom_" not in p.name)


@pytest.mark.slow
def test_hzd_prints_the_recovery_boundary_of_the_sample_slip_trial(tmp_path, capsys):
    path = _validated(tmp_path, "sub-sim02")
    capsys.readouterr()
    assert main(["hzd", str(path), "--sweep", "xi2", "--n", "12"]) == 0
    out = capsys.readouterr().out
    assert "recovery boundary:" in out and "none in the range" not in out
    with h5py.File(path) as f:
        verdicts = f["hzd/sweep/verdict"].asstr()[()]
        values = f["hzd/sweep/value"][()]
        assert f["hzd"].attrs["recovery"] == "success"          # the scenario's truth: recovered
    assert {"success", "failure"} <= set(verdicts)             # a boundary: both verdicts in the range
    boundary = float(out.split("recovery boundary:")[1].split()[0].rstrip(","))
    assert values.min() < boundary < values.max()
    # a second sweep is refused without --force
    assert main(["hzd", str(path), "--sweep", "xi2", "--n", "12"]) == 1
    assert "exists. Use --force" in capsys.readouterr().err


@pytest.mark.slow
def test_hzd_without_a_slip_is_one_clear_line(tmp_path, capsys):
    path = _validated(tmp_path, "sub-sim01")
    capsys.readouterr()
    assert main(["hzd", str(path), "--sweep", "xi2", "--n", "5"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "/hzd/sweep: not computed:" in err
    assert "internal error" not in err and "Traceback" not in err
    with h5py.File(path) as f:
        assert "hzd/sweep" not in f
