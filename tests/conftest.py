"""Shared fixtures: the public C3D set in ../shared (skipped when absent), its reader, and the bundled samples
(ingested once per session)."""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path

import pytest

# tests write only to temporary folders: hypothesis keeps its storage in one, and no example database. The
# folder is this process's (each xdist worker has its own) and is removed when it exits: left behind, every
# run of the suite added one per worker to the temporary folder (387 after a day of runs).
if "HYPOTHESIS_STORAGE_DIRECTORY" not in os.environ:
    _HYPOTHESIS_DIR = tempfile.mkdtemp(prefix="slippipe-hypothesis-")
    os.environ["HYPOTHESIS_STORAGE_DIRECTORY"] = _HYPOTHESIS_DIR
    atexit.register(shutil.rmtree, _HYPOTHESIS_DIR, ignore_errors=True)
try:
    from hypothesis import settings

    settings.register_profile("slippipe", database=None)
    settings.load_profile("slippipe")
except ImportError:  # hypothesis is a test extra
    pass

ROOT = Path(__file__).resolve().parents[1]
SHARED_PUBLIC = ROOT.parent / "shared" / "data" / "public"
RAW = ROOT / "raw"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/c3dwriter.py


def public_manifest() -> list[dict]:
    """Entries of ../shared/data/public/manifest.json with a ``path`` relative to the public folder."""
    mf = SHARED_PUBLIC / "manifest.json"
    if not mf.exists():
        return []
    out = []
    for m in json.loads(mf.read_text()):
        rel = m["file"].split("data/public/", 1)[1]
        out.append(dict(m, rel=rel))
    return out


@pytest.fixture(scope="session")
def public_dir() -> Path:
    if not SHARED_PUBLIC.exists():
        pytest.skip(f"public C3D set not found at {SHARED_PUBLIC}")
    return SHARED_PUBLIC


def public_file(rel: str) -> Path:
    p = SHARED_PUBLIC / rel
    if not p.exists():
        pytest.skip(f"{p} not available")
    return p


def read_public_trial(rel: str, tmp_path: Path | None = None):
    """The :class:`~slippipe.trial.Trial` of public file ``rel`` (skipped when absent), reader warnings ignored.

    A ``.zip`` (one C3D inside) is extracted into ``tmp_path`` first; the reader's notes about the
    vendors' files are not what these tests check (``test_c3d_public.py`` tests the reader).
    """
    from slippipe.io import c3d as c3d_io

    path = public_file(rel)
    if path.suffix == ".zip":
        if tmp_path is None:
            raise ValueError(f"read_public_trial({rel!r}): a .zip needs tmp_path to extract into")
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp_path)
            path = tmp_path / z.namelist()[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return c3d_io.read_trial(path)


def run_slippipe(*args) -> None:
    """``python -m slippipe ARGS`` in this process, from the repository's folder: its exit status must be 0.

    For fixtures that need a command's output, not its own behaviour: the same command line, without a new
    interpreter's start-up and imports (about 1.6 s CPU each). Python warnings are ignored, as they are for a
    child process (they are not the suite's ``filterwarnings = error``: the command reports its own).
    """
    from slippipe.cli import main

    with warnings.catch_warnings(), contextlib.chdir(ROOT):
        warnings.simplefilter("ignore")
        rc = main([str(a) for a in args])
    assert rc == 0, f"slippipe {' '.join(map(str, args))}: exit status {rc}"


def ingest_one(c3d: Path, out: Path) -> Path:
    """Ingest one C3D with the command line (no progress bar, no bootstrap) into ``out``; its one trial file."""
    from slippipe.cli import main

    assert main(["ingest", str(c3d), "-o", str(out), "--no-progress", "--n-boot", "0"]) == 0
    (path,) = list(out.rglob("*_trial.h5"))
    return path


@pytest.fixture(scope="session")
def samples_ingested(tmp_path_factory):
    """Every trial of raw/ ingested once per session with the default options: ``(folder, results)``.

    Many modules need the bundled samples ingested the same way (``slippipe ingest raw`` with the defaults);
    ingesting them once saves the suite a minute. The folder is shared: a test that writes to a trial file
    (validate, hzd, ``h5py`` in ``r+``) works on :func:`copy_samples` instead. Every file is hashed here and
    again at the end of the session, and a change fails the run (tests run as root in CI, where read-only
    permissions would not stop a write).
    """
    from slippipe import __version__
    from slippipe.io.paths import find_c3d_files, write_dataset_description
    from slippipe.runner import IngestOptions, ingest_batch

    if not RAW.exists():
        pytest.skip("raw/ (the bundled sample trials) is absent")
    out = tmp_path_factory.mktemp("samples_ingested")
    results = ingest_batch(find_c3d_files([RAW]), out, options=IngestOptions())
    assert all(r.status == "ok" for r in results), [(r.trial_id, r.error) for r in results]
    write_dataset_description(out, version=__version__)   # as `slippipe ingest` does
    before = _hashes(out)
    yield out, results
    changed = sorted(k for k, v in _hashes(out).items() if before.get(k) != v)
    assert not changed, f"a test wrote into the shared samples_ingested folder (use copy_samples): {changed}"


def _hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def copy_samples(samples_ingested, dest: Path, subjects=None) -> Path:
    """A writable copy of the session's ingested samples in ``dest``: every subject, or only ``subjects``.

    ``subjects`` are the folder names under raw/ (``"sub-sim01"``...); the dataset files at the top of the
    processed folder are copied too. Returns ``dest``.
    """
    src = samples_ingested[0]
    keep = None if subjects is None else set(subjects)

    def ignore(folder, names):
        if keep is None or Path(folder) != src:
            return []
        return [n for n in names if n.startswith("sub-") and n not in keep]

    shutil.copytree(src, dest, ignore=ignore)
    return dest


def load_tool(name: str):
    """The module of the script ``tools/NAME.py`` (the tools are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def truth_runs(truth: Path):
    """``(p, t, q, runs, frames)`` of a simulated trial's truth JSON: the model's parameters (BipedParams), the
    frames' times (s) and joint angles q (rad, (n, 9)), the runs of equal mode and stance side as ``(key, i0, i1)``
    (``key`` "S2/left"; frames ``i0:i1``), and the JSON's ``frames`` (forces, stance side)."""
    import json

    import numpy as np

    from slippipe.model import BipedParams

    d = json.loads(Path(truth).read_text())
    p = BipedParams.from_dict(d["model_parameters"])
    f = d["frames"]
    t, q = np.array(f["time_s"]), np.array(f["q_rad"])
    key = np.array([f"{m}/{s}" for m, s in zip(f["mode"], f["stance_side"])])
    cut = np.r_[0, np.nonzero(key[1:] != key[:-1])[0] + 1, key.size]
    return p, t, q, list(zip(key[cut[:-1]], cut[:-1], cut[1:])), f


def truth_steps(truth: Path):
    """``(p, t, frames, steps)``: each recorded double stance of a simulated truth (not the first frames) followed by
    a single stance of at least 12 frames, as ``(ds, g, a0, a, b)``: the double stance fitted by Eq. 9 at order 7
    in time over frames ``a0..a`` (its exit sample included), the single stance ``a:b`` as a Gait of order 9 ended
    at the model's touchdown and started at the double stance's exit (see :func:`truth_runs`)."""
    from slippipe.control.fit import fit_eq9, trapezoid_weights
    from slippipe.hzd import construction as C
    from slippipe.hzd.double_stance import DoubleStance
    from slippipe.hzd.gait import Gait

    p, t, q, runs, frames = truth_runs(truth)
    steps = []
    for (kp, a0, _), (k, a, b) in zip(runs[:-1], runs[1:]):
        if not (kp.startswith("S2") and k.startswith("S1")) or b - a < 12 or a0 == 0:
            continue
        tt = t[a0:a + 1]
        s = (tt - tt[0]) / (tt[-1] - tt[0])
        fit = fit_eq9(s, q[a0:a + 1], order=7, gamma=3e-5, weights=trapezoid_weights(s))
        ds = DoubleStance(fit.alpha, float(tt[-1] - tt[0]), name=f"S2@{tt[0]:.2f}")
        g = Gait.fit(-q[a:b, 0], q[a:b, 1:7], order=9, name=f"S1@{t[a]:.2f}")
        g = C.end_at_touchdown(g, p, [])
        g, _ = C.positions_invariant(g, ds.exit_state[0])
        steps.append((ds, g, int(a0), int(a), int(b)))
    return p, t, frames, steps
