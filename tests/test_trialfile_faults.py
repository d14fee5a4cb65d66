"""Damaged trial files and odd inputs give one clear line and exit 1, never an internal error (issue 10)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ingest_one

from slippipe.cli import main

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "raw/sub-btk02/ses-01/motion/sub-btk02_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return ingest_one(SAMPLE, tmp_path_factory.mktemp("good"))


def _corrupt_metadata(f):
    pass  # handled below on the bytes


DAMAGE = {
    "no_raw": lambda f: f.__delitem__("raw"),
    "no_labels": lambda f: f.__delitem__("raw/points/labels"),
    "format_version_text": lambda f: f.attrs.__setitem__("format_version", "one"),
    "time_as_text": lambda f: (f["raw/points"].__delitem__("time"),
                               f["raw/points"].create_dataset("time", data=np.array(["a", "b"], dtype=object),
                                                              dtype=h5py.string_dtype())),
    "rate_as_text": lambda f: f["raw/points"].attrs.__setitem__("rate_hz", "fast"),
    "root_attr_not_json": lambda f: (f.attrs.__setitem__("problems", "{not json"),
                                     f.attrs.__setitem__("__json__", json.dumps(["problems"]))),
    "events_as_dataset": lambda f: (f.__delitem__("events"), f.create_dataset("events", data=np.arange(3.0))),
    "steps_column_missing": lambda f: f["steps"].__delitem__("side"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE) + ["corrupt_metadata", "truncated"])
def test_info_on_a_damaged_trial_file_is_one_line_exit_1(case, good, tmp_path, capsys):
    path = tmp_path / good.name
    shutil.copy(good, path)
    if case == "corrupt_metadata":
        data = bytearray(path.read_bytes())
        data[100:400] = b"\xff" * 300   # the superblock and root group header
        path.write_bytes(bytes(data))
    elif case == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    else:
        with h5py.File(path, "a") as f:
            DAMAGE[case](f)
    code = main(["info", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1, err
    assert len(err) == 1 and err[0].startswith("Error: ") and str(path) in err[0], err
    assert "internal error" not in err[0] and "Traceback" not in err[0]


def test_folder_named_like_a_c3d_file_is_listed_as_skipped(tmp_path, capsys):
    odd = tmp_path / "in" / "walk.c3d"
    odd.mkdir(parents=True)
    shutil.copy(SAMPLE, tmp_path / "in" / "real.c3d")
    code = main(["ingest", str(tmp_path / "in"), "-o", str(tmp_path / "out"), "--no-progress", "--json",
                 "--n-boot", "0"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    rows = {Path(t["source"]).name: t for t in out["trials"]}
    assert rows["walk.c3d"]["status"] == "skipped" and "folder" in rows["walk.c3d"]["error"]
    assert rows["real.c3d"]["status"] == "ok"


def test_markerset_of_the_kinematics_reaches_the_sync_stage():
    from slippipe.stages.base import StageContext
    from slippipe.stages.sync import _markerset
    from slippipe.trial import Group

    kin = Group({}, {"stage_params": {"markerset": "/lab/markers.json", "cutoff_hz": 6.0, "max_gap": 10}})
    ctx = StageContext(lambda name: kin if name == "kinematics" else None, {}, lambda: None)
    assert _markerset(ctx) == "/lab/markers.json"
