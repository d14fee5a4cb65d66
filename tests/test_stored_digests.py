"""Stored content digests: a trial file unchanged since its commit is not hashed again, and any edit is caught."""

from __future__ import annotations

import json
import os
import shutil
import time
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from slippipe.io import hdf5
from slippipe.io.hdf5 import (DIGEST_VERSION, _DIGESTS_KEY, _trusted, group_digest, read_root_attrs, stored_digests,
                              write_groups, write_trial_file)
from slippipe.io.trialfile import find_stale, open_trial
from slippipe.runner.apply import _record_digests
from slippipe.trial import Channel, Group, Table


def _inputs(*names):
    return [{"group": n, "digest": None} for n in names]


def _groups():
    rng = np.random.default_rng(7)
    return {
        "raw": Group({"points": Group({
            "time": Channel(np.arange(50) / 100.0, "s"),
            "xyz": Channel(rng.normal(size=(50, 4, 3)), "m", "lab", ("x", "y", "z"), {"labels": list("ABCD")}),
        }, {"rate_hz": 100.0})}, {"created_by": "test"}),
        "kinematics": Group({"time": Channel(np.arange(50) / 100.0, "s"),
                             "angle": Channel(rng.normal(size=2000), "rad")},
                            {"stage": "kinematics", "inputs": _inputs("raw")}),
        "steps": Table({"side": np.array(["left", "right"], dtype=object), "t": np.array([0.1, 0.6])}, {"t": "s"},
                       {"stage": "events", "inputs": _inputs("raw", "kinematics")}),
    }


def _written(tmp_path):
    """A trial file written as ingest writes one, then a group added as validate adds one."""
    groups = _groups()
    path = write_trial_file(tmp_path / "t.h5", groups, root_attrs={"trial_id": "t"},
                            finalize=lambda f: _record_digests(f, groups=groups))
    model = {"model": Group({"q": Channel(np.linspace(0, 1, 3000), "rad")},
                            {"stage": "validate", "inputs": _inputs("kinematics", "steps")})}
    write_groups(path, model, finalize=lambda f: _record_digests(f, groups=model))
    return path


def _rehashed(path) -> dict:
    with h5py.File(path, "r") as f:
        return {k: group_digest(f[k]) for k in f.keys()}


def _stale_rehashed(path) -> dict:
    """find_stale as if nothing were stored (the groups hashed)."""
    copy = path.with_name("rehash.h5")
    shutil.copy(path, copy)              # a new modification time: nothing stored is trusted
    with h5py.File(copy, "r") as f:
        assert stored_digests(f) == {}
        return find_stale(f)


def test_stored_digests_are_those_of_the_groups_and_give_the_same_stale_answers(tmp_path):
    path = _written(tmp_path)
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
        assert sorted(stored) == ["kinematics", "model", "raw", "steps"]
        assert find_stale(f) == {}
    assert stored == _rehashed(path)
    assert _stale_rehashed(path) == {}
    assert _DIGESTS_KEY not in read_root_attrs(path)          # the record is not a root attribute readers see
    ns = os.stat(path).st_mtime_ns
    assert ns % 2_000_000_000 == 0 and ns <= time.time_ns() - 2_000_000_000
    # a subgroup replaced (as `slippipe hzd --sweep` does): its top group hashed at commit
    write_groups(path, {"model/extra": Group({"x": Channel(np.arange(5.0), "1")})}, force=True)
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
        assert find_stale(f) == {}
    assert stored == _rehashed(path) and len(stored) == 4


def test_groups_carried_over_by_a_forced_reingest_keep_right_digests(tmp_path):
    path = _written(tmp_path)
    groups = _groups()
    groups["kinematics"].items["angle"] = Channel(np.zeros(2000), "rad")   # the new ingest changed kinematics
    write_trial_file(path, groups, root_attrs={"trial_id": "t"}, force=True,
                     finalize=lambda f: _record_digests(f, groups=groups))
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
        assert sorted(stored) == ["kinematics", "model", "raw", "steps"]
        stale = find_stale(f)
    assert stored == _rehashed(path)
    assert stale == _stale_rehashed(path) and "kinematics" in stale["model"]


def _edit_attr(f):
    f["kinematics"].attrs["note"] = "by hand"


def _edit_value(f):
    f["kinematics/angle"][3] += 1e-9


def _delete_group(f):
    del f["kinematics"]


def _edit_nothing(f):
    pass


@pytest.mark.parametrize("edit", [_edit_attr, _edit_value, _delete_group, _edit_nothing])
def test_an_edit_with_h5py_is_caught(tmp_path, edit):
    path = _written(tmp_path)
    with h5py.File(path, "r+") as f:
        edit(f)
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {}                          # the modification time moved: hashed again
        stale = find_stale(f)
    assert stale == _stale_rehashed(path)
    if edit is _edit_nothing:
        assert stale == {}
    elif edit is _delete_group:
        assert stale == {"steps": "its input /kinematics is gone", "model": "its input /kinematics is gone"}
    else:
        assert stale == {"steps": "its input /kinematics changed after it was computed",
                         "model": "its input /kinematics changed after it was computed"}
    with open_trial(path) as t:
        assert t.stale == stale


def _forge(path, group: str) -> int:
    """Store a wrong digest for `group` and put back the modification time of the commit."""
    with h5py.File(path, "r+") as f:
        rec = json.loads(f.attrs[_DIGESTS_KEY])
        rec["groups"][group] = "0" * 32
        f.attrs[_DIGESTS_KEY] = json.dumps(rec)
    os.utime(path, ns=(rec["written_ns"], rec["written_ns"]))
    return rec["written_ns"]


def test_stored_digests_are_trusted_only_at_the_modification_time_of_the_commit(tmp_path):
    path = _written(tmp_path)
    written_ns = _forge(path, "kinematics")
    with h5py.File(path, "r") as f:     # the forged record is believed: it is what the file says it holds
        assert find_stale(f)["steps"] == "its input /kinematics changed after it was computed"
    os.utime(path, ns=(written_ns, written_ns + 1000))       # touched: its digests are not trusted
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {} and find_stale(f) == {}


def test_copies_keep_the_digests_only_with_the_modification_time(tmp_path):
    path = _written(tmp_path)
    for copy, trusted in ((shutil.copy2, True), (shutil.copy, False)):   # cp -p, cp
        dest = tmp_path / f"{copy.__name__}.h5"
        copy(path, dest)
        with h5py.File(dest, "r") as f:
            assert bool(stored_digests(f)) is trusted and find_stale(f) == {}


def test_files_without_stored_digests_are_hashed(tmp_path):
    path = _written(tmp_path)
    with h5py.File(path, "r+") as f:        # as written before digests were stored, or with another version
        rec = json.loads(f.attrs[_DIGESTS_KEY])
        rec["digest_version"] = DIGEST_VERSION + 1
        f.attrs[_DIGESTS_KEY] = json.dumps(rec)
    os.utime(path, ns=(rec["written_ns"], rec["written_ns"]))
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {}
    with h5py.File(path, "r+") as f:
        del f.attrs[_DIGESTS_KEY]
        f["kinematics/angle"][0] = 5.0
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {} and "kinematics" in find_stale(f)["steps"]


def test_groups_carried_from_an_edited_file_are_hashed_again(tmp_path):
    path = _written(tmp_path)
    with h5py.File(path, "r+") as f:                   # edited by hand, then a stage adds a group
        f["kinematics/angle"][0] = 5.0
        f["model/q"][0] = 5.0
    write_groups(path, {"hzd": Group({"x": Channel(np.arange(3.0), "1")}, {"stage": "hzd"})})
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
        stale = find_stale(f)
    assert stored == _rehashed(path) and len(stored) == 5
    assert stale == _stale_rehashed(path) and "kinematics" in stale["steps"]
    with h5py.File(path, "r+") as f:                   # then a forced re-ingest carries /model and /hzd over
        f["model/q"][1] = 6.0
    groups = _groups()
    write_trial_file(path, groups, root_attrs={"trial_id": "t"}, force=True,
                     finalize=lambda f: _record_digests(f, groups=groups))
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
    assert stored == _rehashed(path) and len(stored) == 5


def test_a_record_that_does_not_list_exactly_the_files_groups_is_not_trusted(tmp_path):
    path = _written(tmp_path)
    with h5py.File(path, "r+") as f:
        rec = json.loads(f.attrs[_DIGESTS_KEY])
        del rec["groups"]["model"]
        f.attrs[_DIGESTS_KEY] = json.dumps(rec)
    os.utime(path, ns=(rec["written_ns"], rec["written_ns"]))    # the commit's time put back
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {} and find_stale(f) == {}


def _stat(mtime_ns: int, ctime_ns: int):
    return SimpleNamespace(st_mtime_ns=mtime_ns, st_ctime_ns=ctime_ns)


def test_the_rule_on_the_times_alone():
    """Commit at t (written_ns = even second <= t - 2 s); what each later event leaves in the status."""
    w = 1_798_200_308_000_000_000
    rec = {"digest_version": DIGEST_VERSION, "written_ns": w, "groups": {"raw": "a" * 32}}
    assert _trusted(rec, _stat(w, w + 2_300_000_000), ['raw']) == {"raw": "a" * 32}     # as committed (os.utime at t)
    assert _trusted(rec, _stat(w, w + 9_000_000_000), ['raw']) == {"raw": "a" * 32}     # cp -p, tar, rsync -t later
    assert _trusted(rec, _stat(w + 2_400_000_000, w + 2_400_000_000), ['raw']) == {}   # a write (or touch) after the commit
    assert _trusted(rec, _stat(w + 2_000_000_000, w + 2_000_000_000), ['raw']) == {}   # the same on whole-second times
    # a write whose time is the commit's own (a clock stepped back, or times coarser than 2 s): a write sets
    # the status time with the modification time, so the status is not later
    assert _trusted(rec, _stat(w, w), ['raw']) == {}
    assert _trusted(rec, _stat(w, w - 1), ['raw']) == {}
    assert _trusted(rec, _stat(w - 1, w + 5_000_000_000), ['raw']) == {}                 # touch -d to another time
    assert _trusted(None, _stat(w, w + 2_300_000_000), ['raw']) == {}                   # no record (older files)


def test_the_commit_time_is_a_whole_even_second_at_least_two_seconds_back(monkeypatch):
    for now in (1_798_200_310.0, 1_798_200_310.999, 1_798_200_311.0, 1_798_200_311.5):
        monkeypatch.setattr(hdf5.time, "time", lambda now=now: now)
        ns = hdf5._seal_time_ns()
        assert ns % 2_000_000_000 == 0 and now - 4 < ns / 1e9 <= now - 2, (now, ns)


def _repack_with_h5py(src, dest):
    """What h5repack makes: a new file with every object and attribute copied."""
    with h5py.File(src, "r") as a, h5py.File(dest, "w", track_order=True) as b:
        for key in a.keys():
            a.copy(a[key], b, name=key)
        for key, value in a.attrs.items():
            b.attrs[key] = value


def test_a_repacked_file_is_hashed(tmp_path):
    path = _written(tmp_path)
    with h5py.File(path, "r") as f:
        want = {k: group_digest(f[k]) for k in f.keys()}
    dest = tmp_path / "repacked.h5"
    _repack_with_h5py(path, dest)
    repacks = [dest]
    if shutil.which("h5repack"):                                 # HDF5's own tool, when installed
        import hdf5plugin
        import subprocess

        env = dict(os.environ, HDF5_PLUGIN_PATH=hdf5plugin.PLUGINS_PATH)
        subprocess.run(["h5repack", str(path), str(tmp_path / "h5repack.h5")], check=True, env=env)
        repacks.append(tmp_path / "h5repack.h5")
    for p in repacks:
        with h5py.File(p, "r") as f:
            assert _DIGESTS_KEY in f.attrs and stored_digests(f) == {}, p   # the record copied, not trusted
            assert {k: group_digest(f[k]) for k in f.keys()} == want and find_stale(f) == {}


def test_a_file_changed_by_the_previous_writer_is_hashed(tmp_path):
    """The writer before stored digests (947c934) added a group as write_groups does, without setting the time."""
    path = _written(tmp_path)
    tmp = tmp_path / "t.h5.x.tmp"
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "a") as f:
        f["kinematics/angle"][0] = 5.0
        f.attrs["modified"] = "2026-12-01T00:00:00Z"
    os.replace(tmp, path)
    with h5py.File(path, "r") as f:
        assert stored_digests(f) == {}
        assert "kinematics" in find_stale(f)["steps"]


def _forged_and_trusted(tmp_path):
    """A written file whose stored digest of /raw is wrong but trusted (its time put back after the forging)."""
    path = _written(tmp_path)
    _forge(path, "raw")
    with h5py.File(path, "r") as f:
        assert stored_digests(f)["raw"] == "0" * 32
    return path


def test_digests_are_not_taken_from_a_file_that_changed_while_it_was_copied(tmp_path, monkeypatch):
    """write_groups copies the file and keeps its stored digests only if the file's status did not move."""
    path = _forged_and_trusted(tmp_path)
    copyfile = shutil.copyfile

    def touched_then_copied(src, dst):      # another process writes the file just before it is copied
        os.utime(src)
        return copyfile(src, dst)

    monkeypatch.setattr(hdf5.shutil, "copyfile", touched_then_copied)
    write_groups(path, {"hzd": Group({"x": Channel(np.arange(3.0), "1")}, {"stage": "hzd"})})
    monkeypatch.undo()
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
    assert stored == _rehashed(path) and stored["raw"] != "0" * 32


def test_digests_are_not_carried_from_a_file_that_changed_while_it_was_copied(tmp_path, monkeypatch):
    """A forced re-ingest copies the groups it does not write from the old file, with their stored digests only
    if the old file did not move meanwhile."""
    path = _forged_and_trusted(tmp_path)
    copy = h5py.Group.copy

    def copy_then_touch(self, source, dest, *args, **kwargs):
        os.utime(path)
        return copy(self, source, dest, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "copy", copy_then_touch)
    groups = {"kinematics": _groups()["kinematics"], "steps": _groups()["steps"]}   # /raw and /model carried
    write_trial_file(path, groups, root_attrs={"trial_id": "t"}, force=True,
                     finalize=lambda f: _record_digests(f, groups=groups))
    monkeypatch.undo()
    with h5py.File(path, "r") as f:
        stored = stored_digests(f)
    assert stored == _rehashed(path) and stored["raw"] != "0" * 32
    # the same without the change: the (forged) stored digest is carried, as it is believed for the old file
    path2 = _forged_and_trusted(tmp_path / "b")
    write_trial_file(path2, groups, root_attrs={"trial_id": "t"}, force=True,
                     finalize=lambda f: _record_digests(f, groups=groups))
    with h5py.File(path2, "r") as f:
        assert stored_digests(f)["raw"] == "0" * 32


def test_a_calibration_trial_keeps_trusted_digests_after_its_walks_are_recorded(tmp_path):
    """The batch writes into the static/hip-range trial which walks used it (``calibration_used_by``) after the
    trial itself was committed: atomically, with the digests sealed again, so they stay trusted and right."""
    from pathlib import Path

    from slippipe.runner import ingest_batch

    session = Path(__file__).resolve().parents[1] / "raw" / "sub-sim01"
    if not session.is_dir():
        pytest.skip("the sample session raw/sub-sim01 is not in this checkout")
    results = ingest_batch(sorted(session.rglob("*.c3d")), tmp_path)
    assert all(r.status == "ok" for r in results), [r.error for r in results]
    files = sorted(tmp_path.rglob("*_trial.h5"))
    used = []
    for path in files:
        with h5py.File(path, "r") as f:
            if "calibration_used_by" in f.attrs:
                used.append(path)
            stored = stored_digests(f)
            assert stored and stored == {k: group_digest(f[k]) for k in f.keys()}, path.name
    assert len(used) == 1 and "hiprom" in used[0].name
