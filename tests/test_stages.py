"""The stage interface, provenance, staleness, the lossless reader and the batch executors (issue 9)."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ingest_one

from slippipe.cli import main
from slippipe.errors import ParameterError, StageInputError
from slippipe.io.hdf5 import group_digest, read_group
from slippipe.io.paths import find_c3d_files, output_path, unique_trial_ids
from slippipe.io.trialfile import open_trial
from slippipe.runner import apply_stages, ingest_file, IngestOptions
from slippipe.stages import STAGES, get_stage
from slippipe.stages.base import Stage, StageParams, param
from slippipe.stages.kinetics import KineticsStageParams
from slippipe.trial import Channel, Group

ROOT = Path(__file__).resolve().parents[1]
RAW = ROOT / "raw"
SAMPLE = RAW / "sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"


@dataclasses.dataclass(frozen=True)
class ToyParams(StageParams):
    """Parameters of a stage written by a user."""

    scale: float = param(1.0, help="Scale of the mean.", min=0.0)


class ToyStage(Stage):
    """A foreign stage: the mean of q, owned by nobody in ingest."""

    name = "toy"
    version = 1
    reads = ("coordinates",)
    owns = ("toy",)
    Params = ToyParams

    def run(self, ctx, params):
        q = np.asarray(ctx.group("coordinates")["q"].data)
        return {"toy": Group({"mean_q": Channel(params.scale * np.nanmean(q, axis=0), "rad")}, {})}


@pytest.fixture
def toy_registered(monkeypatch):
    from slippipe import stages

    monkeypatch.setitem(STAGES, "toy", "tests.test_stages:ToyStage")
    stages._cache.pop("toy", None)
    yield
    stages._cache.pop("toy", None)


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    return ingest_one(SAMPLE, tmp_path_factory.mktemp("ingested"))


def test_reingest_keeps_foreign_group_and_marks_it_stale_only_when_inputs_change(ingested, tmp_path, toy_registered):
    path = tmp_path / ingested.name
    shutil.copy(ingested, path)
    res = apply_stages(path, ["toy"])
    assert res.status == "ok", res.error
    with open_trial(path) as t:
        assert t.has("toy") and t.stale == {}
        assert t.stages["toy"]["inputs"][0]["group"] == "coordinates"
        before = np.asarray(t.group("toy")["mean_q"].data)
    # re-ingest the same raw file with the same parameters: the foreign group is kept and is not stale
    r = ingest_file(SAMPLE, path, trial_id="sub-btk01_ses-01_task-walk_run-01",
                    options=IngestOptions(force=True, params={"kinetics": KineticsStageParams(n_boot=0)}))
    assert r.status == "ok", r.error
    with open_trial(path) as t:
        assert t.has("toy"), "re-ingest deleted another stage's group"
        np.testing.assert_array_equal(np.asarray(t.group("toy")["mean_q"].data), before)
        assert "toy" not in t.stale
    # re-ingest with another filter cutoff: the kinematics, hence q, change; the foreign group is stale
    assert main(["ingest", str(SAMPLE), "-o", str(tmp_path / "x"), "--no-progress", "--n-boot", "0"]) == 0
    r = ingest_file(SAMPLE, path, trial_id="sub-btk01_ses-01_task-walk_run-01",
                    options=IngestOptions(force=True, params={"kinematics": get_stage("kinematics").Params(cutoff_hz=3.0),
                                                              "kinetics": KineticsStageParams(n_boot=0)}))
    assert r.status == "ok", r.error
    with open_trial(path) as t:
        assert t.has("toy")
        assert "coordinates" in t.stale.get("toy", ""), t.stale
    # later commands refuse the stale input, and recompute with --force
    res = apply_stages(path, ["toy"])
    assert res.status == "skipped"  # /toy exists
    res = apply_stages(path, ["toy"], force=True)
    assert res.status == "ok", res.error
    with open_trial(path) as t:
        assert "toy" not in t.stale


def test_stale_input_is_refused_with_a_clear_message(ingested, tmp_path, toy_registered):
    path = tmp_path / ingested.name
    shutil.copy(ingested, path)
    with h5py.File(path, "a") as f:  # a user edits the kinematics by hand: events etc. become stale
        f["kinematics/time"][0] += 1e-3
    with open_trial(path) as t:
        assert "kinematics" in t.stale.get("events", "") and "coordinates" in t.stale
    res = apply_stages(path, ["toy"])
    assert res.status == "refused"   # the input cannot support the result (docs/cli.md)
    assert "/coordinates: stale" in res.error and "--force" in res.error
    assert main(["info", str(path)]) == 0


def test_same_inputs_give_same_ids_paths_and_digests(ingested, tmp_path):
    files = find_c3d_files([RAW])
    a = [(tp.trial_id, output_path(tmp_path, tp)) for tp in unique_trial_ids(files)]
    b = [(tp.trial_id, output_path(tmp_path, tp)) for tp in unique_trial_ids(list(files))]
    assert a == b
    # sanitized names that collide are made unique deterministically (no salted hash)
    d1, d2 = tmp_path / "a" / "x y", tmp_path / "a" / "x_y"
    for d in (d1, d2):
        d.mkdir(parents=True)
        shutil.copy(SAMPLE, d / "walk.c3d")
    ids1 = [tp.trial_id for tp in unique_trial_ids([d1 / "walk.c3d", d2 / "walk.c3d"])]
    ids2 = [tp.trial_id for tp in unique_trial_ids([d1 / "walk.c3d", d2 / "walk.c3d"])]
    assert ids1 == ids2 and len(set(ids1)) == 2
    out2 = tmp_path / "again"
    p2 = ingest_one(SAMPLE, out2)
    with h5py.File(ingested) as f1, h5py.File(p2) as f2:
        for g in f1:
            assert group_digest(f1[g]) == group_digest(f2[g]), g


def test_kinetics_stage_from_the_written_file_equals_ingest(ingested, tmp_path):
    from slippipe.runner import _file_context

    stage = get_stage("kinetics")
    root = open_trial(ingested).root
    with h5py.File(ingested) as f:
        ctx = _file_context(ingested, f, root, allow_stale=False)
        out = stage(ctx, KineticsStageParams(n_boot=0))
    written = read_group(ingested, "kinetics")

    def compare(a, b, where):
        if isinstance(a, Group):
            assert set(a.items) == set(b.items), where
            for k in a.items:
                compare(a.items[k], b.items[k], f"{where}/{k}")
            for k, v in a.attrs.items():
                if k in ("created", "inputs", "problems", "stage_params", "stage", "stage_version", "slippipe_version"):
                    continue
                if isinstance(v, float):
                    assert v == pytest.approx(b.attrs[k], rel=1e-12, abs=1e-12, nan_ok=True), f"{where}@{k}"
        elif hasattr(a, "columns"):
            for k in a.columns:
                x, y = np.asarray(a.columns[k]), np.asarray(b.columns[k])
                if x.dtype.kind in "fc":
                    np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f"{where}/{k}")
                else:
                    assert list(x) == list(y), f"{where}/{k}"
        else:
            x, y = np.asarray(a.data), np.asarray(b.data)
            if x.dtype.kind in "fc":
                np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=where)
            else:
                assert x.tolist() == y.tolist(), where

    compare(out["kinetics"], written, "kinetics")


def test_open_trial_gives_documented_frames(ingested):
    with open_trial(ingested) as t:
        assert list(t.events.columns) == ["time", "kind", "side", "source"]
        assert set(t.events["source"]) >= {"c3d"}
        steps = t.steps
        for col in ("side", "strike_time", "off_time", "peak_rcof", "rcof_source"):
            assert col in steps.columns
        assert steps["slip"].dtype == bool  # booleans come back as booleans
        assert (~steps["slip"]).all()
        assert t.coordinates["q"].data.shape[1] == 7 and t.coordinates["q"].unit == "rad"
        assert t.trial.points.channels["xyz"].frame == "lab"
        assert len(t.forceplates) == 2
        assert {"time", "phase"} <= set(t.phases.columns)


def test_stage_returning_a_group_it_does_not_own_is_refused():
    class Rogue(ToyStage):
        def run(self, ctx, params):
            return {"kinematics": Group({}, {})}

    from slippipe.stages.base import StageContext

    ctx = StageContext(lambda n: Group({"q": Channel(np.zeros((3, 7)), "rad")}, {}), {}, lambda: None)
    with pytest.raises(RuntimeError, match="does not own"):
        Rogue()(ctx, ToyParams())


def test_params_are_checked_with_did_you_mean():
    P = get_stage("events").Params
    with pytest.raises(ParameterError, match="Did you mean 'kinematic'"):
        P(source="kinematik")
    with pytest.raises(ParameterError, match="unknown key 'treshold_n'.*Did you mean 'threshold_n'"):
        P.from_mapping({"treshold_n": 10.0})
    with pytest.raises(ParameterError, match="out of range"):
        KineticsStageParams(n_boot=-1)


def test_missing_input_group_is_a_clear_error(tmp_path, ingested, toy_registered):
    path = tmp_path / ingested.name
    shutil.copy(ingested, path)
    with h5py.File(path, "a") as f:
        del f["coordinates"]
    res = apply_stages(path, ["toy"])
    assert res.status == "refused" and "coordinates" in res.error


def test_reingest_replaces_a_version_1_file_and_keeps_foreign_groups(ingested, tmp_path):
    path = tmp_path / ingested.name
    shutil.copy(ingested, path)
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 1
        f.create_group("lab_notes").attrs["who"] = "me"
        del f["kinetics"]   # an ingest group of the old file must not survive a re-ingest that recomputes it
    r = ingest_file(SAMPLE, path, trial_id="sub-btk01_ses-01_task-walk_run-01",
                    options=IngestOptions(force=True, params={"kinetics": KineticsStageParams(n_boot=0)}))
    assert r.status == "ok", r.error
    with open_trial(path) as t:
        assert t.root["format_version"] == 3
        assert t.attrs("lab_notes")["who"] == "me" and t.has("kinetics")


def test_a_digest_of_another_definition_is_not_called_stale(ingested, tmp_path):
    path = tmp_path / ingested.name
    shutil.copy(ingested, path)
    with h5py.File(path, "a") as f:
        inputs = json.loads(f["kinetics"].attrs["inputs"])
        for item in inputs:
            item["digest"] = "0" * 32
        f["kinetics"].attrs["inputs"] = json.dumps(inputs)
    with open_trial(path) as t:
        assert "kinetics" in t.stale          # same definition, another digest: stale
    with h5py.File(path, "a") as f:
        for item in inputs:
            item["digest_version"] = 999
        f["kinetics"].attrs["inputs"] = json.dumps(inputs)
    with open_trial(path) as t:
        assert "kinetics" not in t.stale      # another definition: not compared


def test_a_stage_without_run_cannot_be_made():
    class NoRun(Stage):
        name, owns = "norun", ("norun",)

    with pytest.raises(TypeError, match="abstract"):
        NoRun()
