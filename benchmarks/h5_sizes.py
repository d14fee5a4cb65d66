"""Bytes per dataset of trial files after compression (which datasets take the space; issue 28).

Usage: ``python benchmarks/h5_sizes.py FILE.h5 [FILE.h5 ...] [--top 25] [--by-group]``

For every dataset: its stored bytes (``get_storage_size``, after the filter), its raw bytes, shape,
dtype and filter; sorted by stored bytes, with the file's total, the sum of the datasets and the
C3D size when the file's ``source_files`` attribute names a readable C3D. ``--by-group`` sums the stored
bytes per group (two levels) instead. With several files, a last line gives their total against their C3D.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import h5py


def _filter_name(ds: h5py.Dataset) -> str:
    """``blosc-bit`` / ``blosc-byte`` (Blosc with bit- or byte-shuffle), ``lzf``, ``gzip``..., or ``""``."""
    filters = ds._filters
    if "32001" in filters:
        opts = filters["32001"]
        return "blosc-" + {1: "byte", 2: "bit"}.get(opts[5] if len(opts) > 5 else 0, "none")
    return ds.compression if ds.compression in ("lzf", "gzip", "szip") else ""


def dataset_sizes(path: Path) -> list[tuple[str, int, int, tuple, str, str]]:
    """(name, stored bytes, raw bytes, shape, dtype, filter) of every dataset in `path`."""
    rows = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            filt = _filter_name(obj)
            rows.append((name, obj.id.get_storage_size(), obj.size * obj.dtype.itemsize, obj.shape,
                         str(obj.dtype), filt or "-"))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--by-group", action="store_true")
    args = ap.parse_args(argv)
    import hdf5plugin  # noqa: F401 - the Blosc filter

    all_files = all_c3d = 0
    for path in args.files:
        rows = dataset_sizes(path)
        total = path.stat().st_size
        stored = sum(r[1] for r in rows)
        c3d = _c3d_size(path)
        all_files += total
        all_c3d += c3d or 0
        print(f"{path.name}: file {total / 1e3:.1f} kB, datasets {stored / 1e3:.1f} kB "
              f"({len(rows)} datasets; the rest is metadata: {(total - stored) / 1e3:.1f} kB)"
              + (f", C3D {c3d / 1e3:.1f} kB, ratio {total / c3d:.2f}" if c3d else ""))
        if args.by_group:
            groups = defaultdict(int)
            for r in rows:
                groups["/".join(r[0].split("/")[:2])] += r[1]
            for g, b in sorted(groups.items(), key=lambda kv: -kv[1])[:args.top]:
                print(f"  {b / 1e3:9.1f} kB  {100 * b / total:5.1f} %  {g}")
        else:
            for name, b, raw, shape, dt, filt in sorted(rows, key=lambda r: -r[1])[:args.top]:
                print(f"  {b / 1e3:9.1f} kB  {100 * b / total:5.1f} %  raw {raw / 1e3:9.1f} kB  {filt:10s} "
                      f"{dt:8s} {str(shape):16s} {name}")
    if len(args.files) > 1:
        print(f"total: {len(args.files)} files, {all_files / 1e6:.2f} MB"
              + (f", their C3D {all_c3d / 1e6:.2f} MB, ratio {all_files / all_c3d:.3f}" if all_c3d else ""))
    return 0


def _c3d_size(path: Path) -> int | None:
    """Bytes of the trial's C3D file (root ``source_files``, or ``source`` in older files), None when unreadable."""
    import json

    with h5py.File(path, "r") as f:
        raw = f.attrs.get("source_files", f.attrs.get("source", ""))
    raw = raw.decode() if isinstance(raw, bytes) else str(raw)
    try:
        files = json.loads(raw)
        src = next((Path(s["path"]) for s in files if isinstance(s, dict) and s.get("kind") == "c3d"), None)
    except (ValueError, TypeError):
        src = Path(raw) if raw else None
    return src.stat().st_size if src is not None and src.is_file() else None


if __name__ == "__main__":
    sys.exit(main())
