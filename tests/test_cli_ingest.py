"""`slippipe ingest` and `slippipe info` end to end: outputs, errors, overwrite policy, raw/ untouched."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from conftest import RAW, public_file
from slippipe.cli import cli, main
from slippipe.io.hdf5 import read_group
from slippipe.io.c3d import read_trial

BROKEN = ["btkdata/Empty.c3d", "c3dorg/bad_parameter_section.c3d"]


def _run(args):
    runner = CliRunner()
    return runner.invoke(cli, args, catch_exceptions=False)


def _sha(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_ingest_bundled_samples_and_raw_untouched(tmp_path):
    before = _sha(RAW)
    mtimes = {p: p.stat().st_mtime_ns for p in RAW.rglob("*") if p.is_file()}
    out = tmp_path / "processed"
    r = _run(["ingest", str(RAW), "-o", str(out), "--json", "--no-progress"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["n_ok"] == 9 and summary["n_failed"] == 0
    files = sorted(out.rglob("*_desc-slippipe_trial.h5"))
    assert [f.name for f in files] == [
        "sub-btk01_ses-01_task-walk_run-01_desc-slippipe_trial.h5",
        "sub-btk02_ses-01_task-walk_run-01_desc-slippipe_trial.h5",
        "sub-sim01_ses-01_task-hiprom_run-01_desc-slippipe_trial.h5",
        "sub-sim01_ses-01_task-walk_run-01_desc-slippipe_trial.h5",
        "sub-sim02_ses-01_task-hiprom_run-01_desc-slippipe_trial.h5",
        "sub-sim02_ses-01_task-sliprecovery_run-01_desc-slippipe_trial.h5",
        "sub-sim03_ses-01_task-skating_run-01_desc-slippipe_trial.h5",
        "sub-sim04_ses-01_task-slipfall_run-01_desc-slippipe_trial.h5",
        "sub-zoo01_ses-01_task-walk_run-01_desc-slippipe_trial.h5"]
    assert files[0].parent == out / "sub-btk01" / "ses-01"
    # the hip range-of-motion trials are ingested, marked as calibration trials, and calibrate their session's walk
    for f in files:
        with h5py.File(f, "r") as h:
            role = str(h.attrs.get("calibration_role", ""))
            assert role.startswith("hip range of motion") == ("_task-hiprom_" in f.name), f.name
            has_rom = any(g.name.startswith(f.name.split("_")[0] + "_") and "_task-hiprom_" in g.name for g in files)
            if f.name.startswith("sub-sim") and "_task-hiprom_" not in f.name and has_rom:
                hip = json.loads(h["kinematics"].attrs["params"])["kinematics"]["hip_centre"]
                assert hip == "calibrated", (f.name, hip)
    assert _sha(RAW) == before
    assert {p: p.stat().st_mtime_ns for p in RAW.rglob("*") if p.is_file()} == mtimes
    assert not any(p.name.endswith(".tmp") for p in out.rglob("*"))


def test_hdf5_schema_and_round_trip(tmp_path):
    src = RAW / "sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    r = _run(["ingest", str(src), "-o", str(tmp_path), "--no-progress"])
    assert r.exit_code == 0, r.output
    h5 = next(tmp_path.rglob("*.h5"))
    trial = read_trial(src)
    with h5py.File(h5, "r") as f:
        assert f.attrs["format"] == "slippipe-trial" and f.attrs["format_version"] == 3
        assert f.attrs["created"].endswith("Z")
        sources = json.loads(f.attrs["source_files"])
        assert sources[0]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
        assert f.attrs["subject_mass_kg"] == pytest.approx(47.5, abs=0.1)
        assert np.allclose(f.attrs["lab_rotation"], trial.lab_rotation)
        xyz = f["raw/points/xyz"]      # the C3D's words (format 3); SI in the lab frame through read_group
        assert xyz.attrs["unit"] == "mm" and xyz.attrs["frame"] == "c3d" and xyz.attrs["to_si"] == 0.001
        si = read_group(h5, "raw/points/xyz")
        assert si.unit == "m" and si.frame == "lab"
        assert np.array_equal(si.data, trial.points.channels["xyz"].data, equal_nan=True)
        assert list(f["raw/points/labels"].asstr()[()]) == list(trial.marker_labels)
        assert f["raw/points/time"].attrs["unit"] == "s"
        fp = read_group(h5, "raw/forceplates/fp1")       # rebuilt from /raw/analog on read (format 3)
        for name, unit in (("force", "N"), ("moment", "N*m"), ("cop", "m")):
            assert fp[name].unit == unit and fp[name].frame == "lab"
        assert np.array_equal(fp["cop"].data, trial.forceplates[0].cop, equal_nan=True)
        # every dataset carries unit and frame
        missing = []
        f.visititems(lambda n, o: missing.append(n) if isinstance(o, h5py.Dataset) and
                     ("unit" not in o.attrs or "frame" not in o.attrs) else None)
        assert missing == []
        ev = f["events"]
        # one table: the C3D's own 12 events are rows with source "c3d"; detected events beside them
        src = ev["source"].asstr()[()]
        kind = ev["kind"].asstr()[()]
        assert (src == "c3d").sum() == 12 and set(kind[src == "c3d"]) == {"foot_strike", "foot_off"}
        assert set(kind) == {"foot_strike", "foot_off"}
        assert set(src) <= {"c3d", "shoe", "force", "kinematic"} and len(set(src)) > 1
        assert f["raw/events/time"].shape[0] == 12
        # every stage group records its provenance
        for g in ("kinematics", "events", "steps", "coordinates", "kinetics", "sync"):
            a = f[g].attrs
            assert {"stage", "stage_version", "slippipe_version", "created", "stage_params", "inputs"} <= set(a), g
        assert json.loads(f["kinetics"].attrs["stage_params"])["threshold_bw"] == 0.1
    g = read_group(h5, "raw/forceplates/fp1")
    assert g.attrs["plate_type"] == 2 and g["force"].unit == "N"


def test_existing_output_needs_force(tmp_path):
    src = RAW / "sub-btk02/ses-01/motion/sub-btk02_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    assert _run(["ingest", str(src), "-o", str(tmp_path), "--no-progress"]).exit_code == 0
    h5 = next(tmp_path.rglob("*.h5"))
    first = h5.read_bytes()
    r = _run(["ingest", str(src), "-o", str(tmp_path), "--no-progress", "--json"])
    assert r.exit_code == 0
    assert json.loads(r.stdout)["trials"][0]["status"] == "skipped"
    assert h5.read_bytes() == first
    r = _run(["ingest", str(src), "-o", str(tmp_path), "--no-progress", "--force"])
    assert r.exit_code == 0
    with h5py.File(h5, "r") as f:
        assert f.attrs["format"] == "slippipe-trial"


@pytest.mark.parametrize("rel", BROKEN)
def test_broken_file_one_line_exit_1(rel, tmp_path, capsys):
    path = public_file(rel)
    code = main(["ingest", str(path), "-o", str(tmp_path), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1
    err_lines = [line for line in captured.err.splitlines() if line.startswith("Error:")]
    assert len(err_lines) == 1 and str(path) in err_lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert list(tmp_path.rglob("*.h5")) == []


def test_batch_goes_on_past_bad_trials(tmp_path, public_dir):
    folder = tmp_path / "mixed"
    folder.mkdir()
    shutil.copy(public_dir / "btkdata/Empty.c3d", folder / "Empty.c3d")
    shutil.copy(public_dir / "c3dorg/Walk1.c3d", folder / "Walk1.c3d")
    shutil.copy(public_dir / "c3dorg/test1.c3d", folder / "test1.c3d")
    runner = CliRunner()
    r = runner.invoke(cli, ["ingest", str(folder), "-o", str(tmp_path / "out"), "--json", "--no-progress",
                            "--jobs", "2"])
    assert r.exit_code == 1
    summary = json.loads(r.stdout)
    status = {t["trial_id"]: t["status"] for t in summary["trials"]}
    assert status == {"Empty": "failed", "Walk1": "ok", "test1": "ok"}
    t1 = next(t for t in summary["trials"] if t["trial_id"] == "test1")
    assert "no force plates in this trial" in t1["problems"]


def test_trial_ids_unique_across_folders(tmp_path, public_dir):
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        shutil.copy(public_dir / "c3dorg/Walk1.c3d", tmp_path / sub / "Walk1.c3d")
    r = _run(["ingest", str(tmp_path / "a"), str(tmp_path / "b"), "-o", str(tmp_path / "out"), "--json",
              "--no-progress"])
    ids = [t["trial_id"] for t in json.loads(r.stdout)["trials"]]
    assert len(set(ids)) == 2 and all(i.endswith("Walk1") for i in ids)


def test_info_c3d_and_hdf5(tmp_path):
    src = RAW / "sub-zoo01/ses-01/motion/sub-zoo01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    r = _run(["info", str(src), "--json"])
    assert r.exit_code == 0
    d = json.loads(r.stdout)
    assert d["points"]["rate_hz"] == 100.0 and d["points"]["n_frames"] == 255
    assert len(d["forceplates"]) == 2 and d["analog"]["n_channels"] == 24
    _run(["ingest", str(src), "-o", str(tmp_path), "--no-progress"])
    h5 = next(tmp_path.rglob("*.h5"))
    r2 = _run(["info", str(h5)])
    assert r2.exit_code == 0
    assert "255 frames at 100 Hz" in r2.stdout and "fp2: type 2" in r2.stdout
    d2 = json.loads(_run(["info", str(h5), "--json"]).stdout)
    assert d2["points"]["labels"] == d["points"]["labels"]


def test_info_broken_file_exit_1(capsys):
    path = public_file("btkdata/Empty.c3d")
    assert main(["info", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is empty" in err


def test_help_documents_every_option():
    r = _run(["ingest", "--help"])
    assert r.exit_code == 0
    for opt in ("--output", "--force", "--jobs", "--fz-min", "--json", "--fail-fast", "--no-progress"):
        assert opt in r.output
    assert "default" in r.output and "Exit status" in r.output


def test_inverted_arc_fits_are_flagged(tmp_path):
    """A fit whose centre lies below the COP path is no rolling foot: convex=False and a problem line.

    c3d.org TYPE-2a (Motion Analysis, Helen Hayes markers) gives such a left-foot fit; the PiG
    sample's left rollover circle (R = 0.27 m, centre above the path) stays convex.
    """
    from slippipe.runner import IngestOptions, ingest_file

    r = ingest_file(public_file("c3dorg/TYPE-2a.c3d"), tmp_path / "a.h5", trial_id="a", options=IngestOptions())
    assert r.status == "ok" and "kinetics" in r.stages  # VSAC accepted as the sacral marker
    assert any("inverted arc" in p for p in r.problems)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert not f["kinetics/left/rollover"].attrs["convex"]
    src = RAW / "sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    r2 = ingest_file(src, tmp_path / "b.h5", trial_id="b", options=IngestOptions())
    with h5py.File(tmp_path / "b.h5", "r") as f:
        assert f["kinetics/left/circle"].attrs["convex"]
        # in the foot-fixed frame (origin rigid on the heel-toe line) the sole's arc is flat: R 0.40 m, a wide
        # but convex arc (0.27 m with the shank-borne ankle marker as the origin, before stage kinetics v3)
        assert 0.2 < f["kinetics/left/circle"].attrs["radius_m"] < 0.6
    assert not any("inverted arc" in p and "left circle" in p for p in r2.problems)


def test_fail_fast_stops_at_the_first_failure(tmp_path, public_dir):
    folder = tmp_path / "batch"
    folder.mkdir()
    shutil.copy(public_dir / "c3dorg/Walk1.c3d", folder / "a_Walk1.c3d")
    shutil.copy(public_dir / "btkdata/Empty.c3d", folder / "b_Empty.c3d")
    shutil.copy(public_dir / "c3dorg/test1.c3d", folder / "c_test1.c3d")
    r = CliRunner().invoke(cli, ["ingest", str(folder), "-o", str(tmp_path / "out"), "--json", "--no-progress",
                                 "--fail-fast", "--jobs", "2"])
    assert r.exit_code == 1
    status = [(t["trial_id"], t["status"]) for t in json.loads(r.stdout)["trials"]]
    assert status == [("a_Walk1", "ok"), ("b_Empty", "failed")]


# ------------------------------------------------------------------------------------------------
# Participants: BIDS labels, the rule, --participant; no input name leaves -o (issue 23, item 2)
# ------------------------------------------------------------------------------------------------
def _fake_trial(name):
    from types import SimpleNamespace

    return SimpleNamespace(subject=SimpleNamespace(name=name))


def test_participant_ids_are_bids_labels_and_the_mapping_is_recorded(tmp_path):
    from slippipe.runner import participant_extras

    src = tmp_path / "lab" / "walk01.c3d"
    problems: list = []
    ex = participant_extras(src, _fake_trial("P 01/../x"), {}, problems)
    assert ex["participant_id"] == "P01x" and ex["participant_id_original"] == "P 01/../x"
    assert "made a BIDS label" in ex["participant_id_source"] and any("'P01x' is used" in p for p in problems)
    ex = participant_extras(src, _fake_trial(""), {}, problems, override="sub-07_b")
    assert ex["participant_id"] == "07b" and ex["participant_id_source"].startswith("command line (--participant)")
    ex = participant_extras(src, _fake_trial("../.."), {}, [])
    assert ex["participant_id"].startswith("x") and len(ex["participant_id"]) == 9 and ex["participant_id"].isalnum()


def test_a_c3d_subject_name_shared_by_two_folders_does_not_merge_two_people(tmp_path):
    """Two participants' folders whose C3D files both say 'Treadmill': the folders are the participants."""
    from c3dwriter import write_c3d

    from slippipe.io.paths import unique_trial_ids
    from slippipe.runner import participant_id_rule, shared_subject_names

    rng = np.random.default_rng(1)
    files = []
    for who in ("P01", "P02"):
        for cond in ("Straight", "Static"):
            f = tmp_path / who / cond / f"{who}_{cond}.c3d"
            f.parent.mkdir(parents=True, exist_ok=True)
            write_c3d(f, points=rng.normal(0, 100, (20, 2, 3)), labels=["A", "B"], rate_hz=100.0,
                      extra={"SUBJECTS": {"NAMES": ["Treadmill"]}})
            files.append(f)
    solo = tmp_path / "P03" / "walk.c3d"
    solo.parent.mkdir()
    write_c3d(solo, points=rng.normal(0, 100, (20, 2, 3)), labels=["A", "B"], rate_hz=100.0,
              extra={"SUBJECTS": {"NAMES": ["Jane"]}})
    shared = shared_subject_names(unique_trial_ids(files + [solo]))
    assert shared == {"Treadmill": ("P01", "P02")}
    pid, rule, notes = participant_id_rule(files[0], _fake_trial("Treadmill"), {}, shared_names=shared)
    assert pid == "P01" and "shared by 2 folders" in rule and "--participant" in notes[0]
    pid, rule, notes = participant_id_rule(files[2], _fake_trial("Treadmill"), {}, shared_names=shared)
    assert pid == "P02"
    pid, rule, notes = participant_id_rule(solo, _fake_trial("Jane"), {}, shared_names=shared)
    assert (pid, rule, notes) == ("Jane", "C3D subject name (SUBJECTS:NAMES)", [])


def test_no_input_name_places_a_file_outside_the_output(tmp_path):
    from slippipe.errors import OutputError
    from slippipe.io.paths import TrialPath, output_path

    out = tmp_path / "out"
    out.mkdir()
    root = tmp_path / "in"
    evil = [TrialPath("../../escape", {}, root / "a" / "x.c3d"),
            TrialPath("/etc/passwd", {}, root / "x.c3d"),
            TrialPath("..", {}, root / ".." / "outside.c3d"),
            TrialPath("t", {"sub": "../../x", "ses": "/abs"}, root / "x.c3d"),
            TrialPath("t", {}, root / " .. " / "..." / "x.c3d")]
    for tp in evil:
        p = output_path(out, tp, root)
        assert out.resolve() in p.resolve().parents, (tp, p)
    assert output_path(out, evil[3], root).parent == out / "sub-x" / "ses-abs"
    link = out / "linked"
    link.symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    with pytest.raises(OutputError, match="outside the output folder"):
        output_path(out, TrialPath("t", {}, root / "linked" / "x.c3d"), root)


def test_participant_option_and_mirrored_folders(tmp_path):
    src = RAW / "sub-btk02/ses-01/motion/sub-btk02_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    lab = tmp_path / "study" / "Jane Doe" / "Straight"
    lab.mkdir(parents=True)
    shutil.copy2(src, lab / "walk 01.c3d")
    out = tmp_path / "processed"
    r = _run(["ingest", str(tmp_path / "study"), "-o", str(out), "--no-progress", "--participant", "../p 9",
              "--json"])
    assert r.exit_code == 0, r.output
    (h5,) = sorted(out.rglob("*_trial.h5"))
    assert h5.relative_to(out).parts[:2] == ("Jane_Doe", "Straight")           # the lab's folders, made safe
    sub = read_group(h5, "subject")
    assert sub.attrs["participant_id"] == "p9" and sub.attrs["participant_id_source"].startswith("command line")
    with h5py.File(h5) as f:
        assert f.attrs["participant_id_original"] == "../p 9"
