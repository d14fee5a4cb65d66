"""Regenerate the golden regression summaries: ``python -m tests.regen_golden`` (review the diff!).

For each bundled real sample trial in ``raw/`` (the simulated ``sub-sim*`` trials are checked
against their truth in ``tests/test_truth_regression.py`` instead), ingest writes an HDF5 file; every numeric dataset is
summarized (shape, NaN count, first/last finite value, mean, min, max), every attribute of every
group and dataset is kept (circle fits, sync offset, drift and quality, stage parameters), and so
are the root attributes, into ``tests/golden/<trial_id>.json`` (``--out DIR`` writes elsewhere).
``tests/test_golden.py`` compares a fresh ingest against them; the tolerance of a circle fit's numbers
comes from the fit's own stored attributes (``conditioning``, ``radius_se_m``, ``n_samples``,
``flat_arc_rad``), which are kept with the others. Provenance that changes from run to run (creation times, the slippipe
version, absolute paths, input digests) is left out.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).resolve().parent / "golden"
#: groups that are summarized (raw inputs, every ingest stage)
GROUPS = ("raw", "kinematics", "sync", "forces", "events", "plate_contacts", "slips", "phases", "steps", "coordinates",
          "subject", "kinetics", "outcome")
#: attributes that describe the run, not the result
VOLATILE_ATTRS = {"created", "modified", "slippipe_version", "inputs", "source_files", "__json__", "__lists__"}


def _relative(v):
    """Paths inside the repository written relative to it: the summaries hold for any clone."""
    if isinstance(v, str):
        return v.replace(str(ROOT) + "/", "")
    if isinstance(v, list):
        return [_relative(x) for x in v]
    if isinstance(v, dict):
        return {k: _relative(x) for k, x in v.items()}
    return v


def summarize_attrs(obj) -> dict:
    """Every attribute, decoded, as JSON-able values (numbers, strings, lists, dicts)."""
    from slippipe.io.hdf5 import _jsonable, _read_attrs

    out = {}
    for k, v in _read_attrs(obj).items():
        if k in VOLATILE_ATTRS:
            continue
        v = _relative(_jsonable(v))
        if isinstance(v, float) and not math.isfinite(v):
            v = str(v)
        out[k] = v
    return out


def summarize_dataset(ds: h5py.Dataset) -> dict | None:
    """Shape, NaN count and robust statistics of a numeric dataset (None for text)."""
    if ds.dtype.kind not in "fiub":
        return {"shape": list(ds.shape), "kind": "text", "values": [str(v) for v in ds.asstr()[()].ravel()[:50]]}
    return summarize_array(ds[()], str(ds.attrs.get("unit", "")))


def summarize_array(values, unit: str) -> dict:
    """Shape, NaN count and robust statistics of a numeric array."""
    a = np.asarray(values, dtype=float)
    finite = a[np.isfinite(a)]
    out = {"shape": list(a.shape), "unit": unit, "nan": int(a.size - finite.size)}
    if finite.size:
        flat = a.ravel()
        fin_idx = np.flatnonzero(np.isfinite(flat))
        out.update(first=float(flat[fin_idx[0]]), last=float(flat[fin_idx[-1]]), mean=float(finite.mean()),
                   min=float(finite.min()), max=float(finite.max()))
    return out


def summarize_file(path: Path) -> dict:
    """Summaries of every dataset below :data:`GROUPS` and of every attribute, keyed by HDF5 path.

    Datasets are keyed ``group/path``; the attributes of a group or dataset ``group/path@attrs``;
    the root attributes ``/@attrs``.
    """
    out = {}
    with h5py.File(path, "r") as f:
        out["/@attrs"] = summarize_attrs(f)
        for g in GROUPS:
            if g not in f:
                continue
            obj = f[g]
            out[f"{g}@attrs"] = summarize_attrs(obj)
            if isinstance(obj, h5py.Dataset):
                out[g] = summarize_dataset(obj)
                continue

            def visit(name, o, g=g):
                out[f"{g}/{name}@attrs"] = summarize_attrs(o)
                if isinstance(o, h5py.Dataset):
                    out[f"{g}/{name}"] = summarize_dataset(o)

            obj.visititems(visit)
    out.update(summarize_decoded_raw(path, out))
    return out


def summarize_decoded_raw(path: Path, stored: dict) -> dict:
    """The numeric arrays of ``/raw`` that readers get but the file does not store as such (format 3 stores
    the C3D's words and the plates' recipes), keyed ``raw/...@decoded``: the plate forces, COP and moments,
    the analog channels and the points in SI, so that the golden still checks them."""
    from slippipe.io.hdf5 import read_group
    from slippipe.trial import Channel, Group

    out = {}

    def walk(node, prefix):
        for k, v in node.items.items():
            key = f"{prefix}/{k}"
            if isinstance(v, Group):
                walk(v, key)
            elif isinstance(v, Channel) and key not in stored and np.asarray(v.data).dtype.kind in "fiub":
                out[key + "@decoded"] = summarize_array(v.data, str(v.unit))

    walk(read_group(path, "raw"), "raw")
    return out


def ingest_samples(out_dir: Path) -> dict[str, Path]:
    """Ingest raw/ into out_dir; returns {trial_id: h5 path}."""
    from slippipe.io.paths import find_c3d_files
    from slippipe.runner import IngestOptions, ingest_batch

    # the real trials; the simulated ones (sub-sim*) are checked against their truth instead
    files = [p for p in find_c3d_files([ROOT / "raw"]) if not p.name.startswith("sub-sim")]
    results = ingest_batch(files, out_dir, options=IngestOptions(force=True))
    bad = [r.error for r in results if r.status != "ok"]
    if bad:
        raise RuntimeError(f"ingest of the samples failed: {bad}")
    return {r.trial_id: Path(r.output) for r in results}


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.regen_golden [--out DIR]``: write the summaries to tests/golden/ (or DIR)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m tests.regen_golden", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=GOLDEN,
                        help="folder for the summaries (default tests/golden/; another folder to try a change "
                             "without touching the reviewed files)")
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for tid, path in ingest_samples(Path(tmp)).items():
            (out / f"{tid}.json").write_text(json.dumps(summarize_file(path), indent=1, sort_keys=True) + "\n")
            print(f"wrote {_relative(str(out / f'{tid}.json'))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
