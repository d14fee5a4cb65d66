"""The lab configuration file: discovery, checks, precedence default < file < option, provenance."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slippipe import config as cfg
from slippipe.config import ConfigError, dataset_root, find_config, format_config, load_config, resolve_params
from slippipe.errors import ParameterError
from slippipe.stages.base import StageParams, param

REPO = Path(__file__).resolve().parents[1]
RAW = REPO / "raw"


@dataclasses.dataclass(frozen=True)
class FakeParams(StageParams):
    """A stand-in stage's parameters (every kind of field)."""

    order: int = param(5, help="Order.", min=1, max=12)
    gamma: float = param(0.5, help="Weight.", min=0.0)
    switch: str = param("events", help="Switching.", choices=("events", "guards"))
    cutoff_hz: float | None = param(6.0, help="Cutoff; none: off.", min=0.0, min_open=True)
    robust: bool = param(False, help="Robust loss.")
    window_s: tuple[float, float] = param((0.0, 1.0), help="Window.", nargs=2)


# ----------------------------------------------------------------------------------------------
# resolve_params on a fake stage
# ----------------------------------------------------------------------------------------------
def test_precedence_and_sources_fake(tmp_path):
    path = tmp_path / "slippipe.toml"
    params, src = resolve_params(FakeParams, file_values={"order": 7, "switch": "guards"},
                                 cli_values={"order": 9, "robust": True}, file_path=path)
    assert params.order == 9 and src["order"] == "option"          # option beats file
    assert params.switch == "guards" and src["switch"] == f"file:{path}"  # file beats default
    assert params.robust is True and src["robust"] == "option"
    assert params.gamma == 0.5 and src["gamma"] == "default"
    assert set(src) == {f.name for f in dataclasses.fields(FakeParams)}


def test_unknown_key_did_you_mean_fake():
    with pytest.raises(ParameterError, match=r"unknown option key 'ordr'.*Did you mean 'order'"):
        resolve_params(FakeParams, cli_values={"ordr": 3})


def test_out_of_range_refused_fake():
    with pytest.raises(ParameterError, match="order"):
        resolve_params(FakeParams, file_values={"order": 40})


# ----------------------------------------------------------------------------------------------
# The file: syntax, unknown tables and keys, types
# ----------------------------------------------------------------------------------------------
def _write(tmp_path, text, name="slippipe.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_load_real_stages_and_conversions(tmp_path):
    p = _write(tmp_path, '[kinematics]\nmarkerset = "plug-in-gait"\ncutoff_hz = 8\nmax_gap = 4\n'
                         '[sync]\nmethod = "xcorr"\n[kinetics]\navailable_cof = "none"\n')
    values = load_config(p)
    assert values == {"kinematics": {"markerset": "plug-in-gait", "cutoff_hz": 8.0, "max_gap": 4},
                      "sync": {"method": "xcorr"}, "kinetics": {"available_cof": None}}
    assert isinstance(values["kinematics"]["cutoff_hz"], float)  # a TOML integer for a float parameter
    off = load_config(_write(tmp_path, '[kinematics]\ncutoff_hz = "none"\n', "b.toml"))
    assert off["kinematics"]["cutoff_hz"] is None                  # as --no-filter


@pytest.mark.parametrize("text, match", [
    ('[kinematics]\ncutof_hz = 6.0\n', r"slippipe.toml: \[kinematics\]: unknown key 'cutof_hz'.*Did you mean 'cutoff_hz'"),
    ('[kinematic]\ncutoff_hz = 6.0\n', r"\[kinematic\]: unknown table 'kinematic'.*Did you mean 'kinematics'"),
    ('[kinematics]\nmax_gap = "ten"\n', r"slippipe.toml: \[kinematics\]: max_gap = 'ten': expected an integer, got str"),
    ('[kinematics]\nmax_gap = 2.5\n', r"\[kinematics\]: max_gap = 2.5: expected an integer, got float"),
    ('[sync]\nmethod = "xcor"\n', r"\[sync\]: .*'xcor' is not allowed.*Did you mean 'xcorr'"),
    ('[kinetics]\nthreshold_bw = 3.0\n', r"\[kinetics\]: .*out of range"),
    ('[kinematics]\ncutoff_hz = true\n', r"cutoff_hz = True: expected a number or a string, got bool"),
    ('[kinematics]\ncutoff_hz = "fast"\n', r"\[kinematics\]: kinematics cutoff_hz: cutoff: expected 'residual', a frequency"),
    ('cutoff_hz = 6.0\n', r"slippipe.toml: cutoff_hz: top-level key 'cutoff_hz' is not a stage table"),
    ('[kinematics\n', r"slippipe.toml: TOML: syntax error"),
])
def test_bad_files_name_file_table_key(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=match) as info:
        load_config(p)
    assert str(p) in str(info.value)


def test_dataset_root_and_discovery(tmp_path):
    root = tmp_path / "study"
    a = root / "sub-01" / "ses-01" / "motion"
    b = root / "sub-02" / "ses-01" / "motion"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    (root / "dataset_description.json").write_text("{}")
    fa, fb = a / "x.c3d", b / "y.c3d"
    fa.write_bytes(b"")
    fb.write_bytes(b"")
    assert dataset_root([fa, fb]) == root
    assert find_config([fa, fb]) is None                   # BIDS root without a slippipe.toml: none
    (root / "slippipe.toml").write_text('[events]\nsource = "kinematic"\n')
    assert find_config([fa, fb]) == root / "slippipe.toml"
    assert find_config([a]) == root / "slippipe.toml"      # a folder input
    # a slippipe.toml nearer than the BIDS root wins (first found walking up)
    (root / "sub-01" / "slippipe.toml").write_text('[events]\nsource = "force"\n')
    assert find_config([fa]) == root / "sub-01" / "slippipe.toml"
    values, used = cfg.find_and_load([fa, fb])
    assert used == root / "slippipe.toml" and values == {"events": {"source": "kinematic"}}
    other = _write(tmp_path, '[events]\nsource = "c3d"\n', "lab.toml")
    values, used = cfg.find_and_load([fa], other)            # --config wins over discovery
    assert used == other and values["events"]["source"] == "c3d"
    with pytest.raises(ConfigError, match="--config: no such file"):
        find_config([fa], tmp_path / "missing.toml")


# ----------------------------------------------------------------------------------------------
# Every parameter of every real stage
# ----------------------------------------------------------------------------------------------
def _two_values(f: dataclasses.Field):
    """Two valid non-default values (file, option) for a parameter, from its declaration."""
    meta, d = f.metadata, f.default
    if meta.get("choices"):
        others = [c for c in meta["choices"] if c != d]
        return others[0], others[-1] if len(others) > 1 else d
    if isinstance(d, bool):
        return (not d), d
    kind = cfg._field_kind(f)[0]
    if kind == "bool":          # bool | None (detected when None): both explicit values
        return True, False
    lo, hi = meta.get("min"), meta.get("max")
    if kind == "int":
        base = d if d is not None else (lo or 0)
        a, b = base + 1, base + 2
        if hi is not None and b > hi:
            a, b = hi - 1, hi - 2
        return a, b
    if kind == "float":
        base = d if d is not None else (2.0 * lo if lo else 0.4)
        a, b = base * 1.5 + 0.01, base * 1.25 + 0.02
        if hi is not None:
            a, b = min(a, 0.9 * hi), min(b, 0.8 * hi)
        return float(a), float(b)
    if kind == "float|str":     # a frequency or a keyword
        return 8.0, 10.0
    if kind.startswith("tuple"):
        n = meta.get("nargs") or len(d)
        return tuple(float(i + 1) for i in range(n)), tuple(float(i + 2) for i in range(n))
    if kind == "str":
        return "plug-in-gait", "pig"
    raise AssertionError(f"no test values for {f.name} ({f.type})")


def _real_stage_params():
    out = []
    for name, cls in cfg.params_classes().items():
        for f in dataclasses.fields(cls):
            if f.metadata:
                out.append(pytest.param(name, cls, f, id=f"{name}.{f.name}"))
    return out


REAL = _real_stage_params()


def test_every_registered_stage_is_covered():
    from slippipe.stages import INGEST_STAGES

    covered = {p.values[0] for p in REAL}
    assert set(INGEST_STAGES) | {"ingest", "export"} <= covered


@pytest.mark.parametrize("stage, cls, f", REAL)
def test_precedence_every_stage_parameter(tmp_path, stage, cls, f):
    if f.name in cfg.SUBJECT_FIELDS:
        pytest.skip("a participant's data: refused in the lab file (test_subject_data_refused_in_the_lab_file)")
    a, b = _two_values(f)
    text = f"[{stage}]\n{cfg.config_key(f)} = {cfg._toml_value(a)}\n"
    path = _write(tmp_path, text)
    file_values = load_config(path)[stage]
    assert file_values[f.name] == a
    p0, s0 = resolve_params(cls, file_path=path)
    assert getattr(p0, f.name) == f.default and s0[f.name] == "default"
    p1, s1 = resolve_params(cls, file_values=file_values, file_path=path)
    assert getattr(p1, f.name) == a and s1[f.name] == f"file:{path}"
    p2, s2 = resolve_params(cls, file_values=file_values, cli_values={f.name: b}, file_path=path)
    assert getattr(p2, f.name) == b and s2[f.name] == "option"
    # the other parameters stay at their defaults
    for g in dataclasses.fields(cls):
        if g.metadata and g.name != f.name:
            assert getattr(p2, g.name) == g.default and s2[g.name] == "default"


def test_format_config_is_toml_that_reads_back(tmp_path):
    path = _write(tmp_path, '[kinematics]\ncutoff_hz = 8.0\nmarkerset = "plug-in-gait"\n[sync]\nmethod = "xcorr"\n')
    resolved = cfg.resolve_all(file_values=load_config(path), cli_values={"kinematics": {"max_gap": 3}},
                               file_path=path)
    text = format_config(resolved)
    assert 'cutoff = 8.0' in text and f"# file:{path}" in text
    assert "max_gap = 3" in text and "# option" in text
    back = tomllib.loads(text)
    assert set(back) == set(resolved)
    shown = _write(tmp_path, text, "shown.toml")
    again = load_config(shown)                        # the shown configuration is itself a valid file
    for stage, (params, _) in resolved.items():
        assert cls_values(params) == again[stage]


def cls_values(params):
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)
            if f.metadata and f.name not in cfg.SUBJECT_FIELDS}


# ----------------------------------------------------------------------------------------------
# Stored provenance equals `config --show`
# ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_stored_provenance_equals_shown_config(tmp_path):
    if not RAW.is_dir():
        pytest.skip("raw/ sample trials absent")
    from slippipe.io.trialfile import open_trial
    from slippipe.runner import IngestOptions, ingest_batch
    from slippipe.stages import INGEST_STAGES

    c3d = sorted(RAW.rglob("*.c3d"))[0]
    path = _write(tmp_path, '[kinematics]\ncutoff = 5.0\nmax_gap = 6\n[events]\nevent_threshold = 25.0\n'
                            '[kinetics]\nn_boot = 0\nthreshold_bw = 0.12\n[sync]\nsync_search = 1.5\n')
    resolved = cfg.resolve_all(INGEST_STAGES, file_values=load_config(path),
                               cli_values={"kinetics": {"threshold_bw": 0.15}}, file_path=path)
    shown = load_config(_write(tmp_path, format_config(resolved), "shown.toml"))
    params = {name: p for name, (p, _) in resolved.items()}
    (res,) = ingest_batch([c3d], tmp_path / "out", options=IngestOptions(force=True, params=params))
    assert res.status == "ok", res
    (h5,) = sorted((tmp_path / "out").rglob("*_trial.h5"))
    with open_trial(h5) as t:
        stages = t.stages
    seen = set()
    for group, prov in stages.items():
        stored = prov.get("stage_params")
        if isinstance(stored, str):
            stored = json.loads(stored)
        name = prov["stage"]
        if name not in shown:
            continue
        seen.add(name)
        expect = {k: (list(v) if isinstance(v, tuple) else v) for k, v in shown[name].items()}
        assert stored == expect, (group, stored, expect)
    assert seen == set(INGEST_STAGES)
    assert shown["kinetics"]["threshold_bw"] == 0.15 and shown["kinematics"]["cutoff_hz"] == 5.0


# ----------------------------------------------------------------------------------------------
# The command line: `slippipe config --show`
# ----------------------------------------------------------------------------------------------
def test_cli_config_show_equals_format_config(tmp_path, capsys):
    from slippipe.cli import main

    path = _write(tmp_path, '[kinematics]\ncutoff_hz = 8.0\n[sync]\nmethod = "xcorr"\n')
    assert main(["config", "--show", "--config", str(path), "--max-gap", "3"]) == 0
    out = capsys.readouterr().out
    names = [n for n in ("ingest", "kinematics", "sync", "events", "subject", "kinetics", "validate", "hzd", "export",
                         "summary") if n in cfg.params_classes()]
    expect = format_config(cfg.resolve_all(names, file_values=load_config(path),
                                           cli_values={"kinematics": {"max_gap": 3}}, file_path=path))
    assert out.strip() == expect.strip()
    assert "max_gap = 3" in out and "# option" in out and f"# file:{path}" in out


def test_cli_config_show_has_the_summary_table(tmp_path, capsys):
    """`[summary]` is shown with its defaults, a file's values and the options, and reads back as TOML."""
    from slippipe.cli import main
    from slippipe.params import SummaryParams

    assert main(["config", "--show", "--config", str(_write(tmp_path, "[kinematics]\n"))]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    defaults = {f.name: f.default for f in dataclasses.fields(SummaryParams) if f.metadata}
    assert set(defaults) == {"condition", "spm_variables", "spm_unit", "alpha", "normative"}
    assert shown["summary"] == defaults
    path = _write(tmp_path, '[summary]\ncondition = "group"\nnormative = "norms.csv"\n', "lab.toml")
    assert main(["config", "--show", "--config", str(path), "--spm-unit", "trial", "--alpha", "0.01"]) == 0
    out = capsys.readouterr().out
    table = out[out.index("[summary]"):]
    assert 'condition = "group"' in table and f"# file:{path}" in table
    assert 'spm_unit = "trial"' in table and "alpha = 0.01" in table and "# option" in table
    assert tomllib.loads(out)["summary"] == {**defaults, "condition": "group", "normative": "norms.csv",
                                             "spm_unit": "trial", "alpha": 0.01}


def test_cli_config_unknown_key_exit_1_names_the_file(tmp_path, capsys):
    from slippipe.cli import main

    path = _write(tmp_path, '[kinetics]\nthreshold_bv = 0.1\n')
    assert main(["config", "--show", "--config", str(path)]) == 1
    err = capsys.readouterr().err
    assert str(path) in err and "Did you mean 'threshold_bw'" in err and err.count("\n") == 1


# ----------------------------------------------------------------------------------------------
# The command tables: [ingest] (the raw reader) and [export]
# ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_ingest_and_export_tables_drive_the_commands(tmp_path, capsys):
    """`[ingest]` and `[export]` of slippipe.toml reach the reader, the writer and the exporter; options win."""
    if not RAW.is_dir():
        pytest.skip("raw/ sample trials absent")
    import shutil

    import h5py

    from slippipe.cli import main

    c3d = next(p for p in sorted(RAW.rglob("*.c3d")) if "sim" not in p.name)
    data = tmp_path / "study"
    (data / "motion").mkdir(parents=True)
    for f in c3d.parent.glob(c3d.name.split("_tracksys")[0] + "*"):
        shutil.copy2(f, data / "motion" / f.name)
    (data / "slippipe.toml").write_text('[ingest]\nfz_min = 35.0\ncompress = false\n'
                                        '[export]\nunits = "mm"\nik_markers = "joint-centres"\n')
    out = tmp_path / "processed"
    assert main(["ingest", str(data), "-o", str(out), "--no-progress", "--fz-min", "30"]) == 0
    (h5,) = sorted(out.rglob("*_trial.h5"))
    with h5py.File(h5) as f:
        reader = json.loads(f.attrs["reader_params"]) if isinstance(f.attrs["reader_params"], str) \
            else dict(f.attrs["reader_params"])
        assert reader == {"fz_min_n": 30.0, "forcelog_rate_hz": None, "compress": False}   # option > file
        compressed = []
        f.visititems(lambda n, o: compressed.append(n) if isinstance(o, h5py.Dataset) and o.compression else None)
        assert not compressed                                                               # compress = false
        # lab frame: y up
    from slippipe.io.hdf5 import read_group   # the plates are rebuilt from /raw/analog on read (format 3)

    fps = read_group(h5, "raw/forceplates").items.values()
    plates = [(g["force"].data[:, 1], g["cop"].data) for g in fps]
    assert all(g["cop"].attrs["fz_min_n"] == 30.0 for g in fps)
    assert plates
    for fz, cop in plates:
        # the reader's threshold: no COP where |Fz| < 30 N, a COP wherever |Fz| >= 30 N
        assert np.isnan(cop[np.abs(fz) < 30.0]).all()
        assert np.isfinite(cop[np.abs(fz) >= 30.0]).all()
    capsys.readouterr()
    assert main(["config", "--show", str(data), "--fz-min", "30"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert shown["ingest"] == {"fz_min": 30.0, "forcelog_rate": "none", "compress": False}  # stored == shown
    assert shown["export"]["units"] == "mm" and shown["export"]["ik_markers"] == "joint-centres"
    pytest.importorskip("opensim")
    exp = tmp_path / "osim"
    assert main(["export", str(out), "--to", "opensim", "-o", str(exp), "--no-progress",
                 "--config", str(data / "slippipe.toml")]) == 0
    (trc,) = exp.glob("*.trc")
    assert "\tmm\t" in trc.read_text().splitlines()[2]                                  # [export] units
    setup = next(exp.glob("*_ik_setup.xml")).read_text()
    assert "slp_" in setup and "m7_" not in setup                                          # [export] ik_markers


# ----------------------------------------------------------------------------------------------
# One name per parameter; subject data stay out of the lab file
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("stage, cls, f", REAL)
def test_the_key_is_the_option_name(stage, cls, f):
    from slippipe.cli import _option_name

    assert cfg.config_key(f) == _option_name(f)[2:].replace("-", "_")


def test_old_keys_are_read_with_a_note(tmp_path):
    path = _write(tmp_path, '[validate]\nfoot = "paper"\ntable = "deleva_m"\n[kinetics]\ncontact_threshold_n = 15.0\n')
    values = load_config(path)
    assert values["validate"] == {"foot": "paper", "table": "deleva_m"}
    assert values["kinetics"] == {"contact_threshold_n": 15.0}
    notes = " | ".join(values.notes)
    assert "'foot' is the old name of 'foot_geometry'" in notes and "'table' is the old name of 'anthropometry'" in notes
    assert "'contact_threshold_n' is the old name of 'shoe_threshold'" in notes and str(path) in notes
    new = load_config(_write(tmp_path, '[validate]\nfoot_geometry = "paper"\n', "new.toml"))
    assert new["validate"] == {"foot": "paper"} and not new.notes
    with pytest.raises(ConfigError, match="'foot' and 'foot_geometry' are the same parameter"):
        load_config(_write(tmp_path, '[validate]\nfoot = "paper"\nfoot_geometry = "auto"\n', "both.toml"))


@pytest.mark.parametrize("key", ["mass", "mass_kg", "height", "height_m"])
def test_subject_data_refused_in_the_lab_file(tmp_path, key):
    path = _write(tmp_path, f"[validate]\n{key} = 70.0\n")
    with pytest.raises(ConfigError, match=rf"\[validate\]: {key}: a participant's body data, not a lab parameter.*"
                                          "participants.tsv"):
        load_config(path)
    assert "mass" not in format_config(cfg.resolve_all(["validate"]))


def test_cli_prints_one_note_per_old_key(tmp_path, capsys):
    from slippipe.cli import main

    path = _write(tmp_path, '[kinematics]\ncutoff_hz = 8.0\n')
    assert main(["config", "--show", "--config", str(path)]) == 0
    captured = capsys.readouterr()
    assert "cutoff = 8.0" in captured.out
    assert captured.err.count("\n") == 1 and "'cutoff_hz' is the old name of 'cutoff'" in captured.err
