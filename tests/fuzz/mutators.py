"""Seeded mutators of C3D files, force logs (CSV + JSON sidecar) and HDF5 trial files.

Every mutator takes the original bytes (or text) and a ``numpy.random.Generator`` and returns the
mutated content plus a short description, so that a failing case can be replayed from its seed.
They know the layout of the formats (C3D header words, parameter records; force-log columns and
sidecar keys; HDF5 objects) only as far as needed to aim the damage: truncation, byte flips in
the header, the parameters and the data, huge / zero / negative / NaN counts, dimensions and
rates, broken records, text that is not UTF-8 or not JSON. They share no code with slippipe.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["C3D_MUTATORS", "FORCELOG_MUTATORS", "TRIALFILE_MUTATORS", "mutate_c3d", "mutate_forcelog",
           "mutate_trialfile", "c3d_parameter_records"]


# ----------------------------------------------------------------------------------------------
# C3D
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParamRecord:
    """Where one C3D parameter record lies in the file (byte offsets)."""

    group: str
    name: str
    start: int        # first byte of the record (name-length byte)
    bpe_at: int       # byte offset of the bytes-per-element byte
    ndim_at: int      # byte offset of the number-of-dimensions byte
    data_at: int      # first data byte
    n_data: int       # data bytes
    bpe: int
    dims: tuple


def c3d_parameter_records(buf: bytes) -> list[ParamRecord]:
    """Parameter records of an Intel/DEC/MIPS C3D file (an independent, minimal parser)."""
    out: list[ParamRecord] = []
    if len(buf) < 512 or buf[1] != 0x50:
        return out
    start = (buf[0] - 1) * 512
    if start + 4 > len(buf):
        return out
    big = buf[start + 3] == 86
    pos = start + 4
    groups: dict[int, str] = {}
    pending = []
    for _ in range(5000):
        if pos + 2 > len(buf):
            break
        n_chars, gid = struct.unpack("bb", buf[pos:pos + 2])
        if n_chars == 0 or gid == 0:
            break
        name_end = pos + 2 + abs(n_chars)
        if name_end + 2 > len(buf):
            break
        name = buf[pos + 2:name_end].decode("latin-1")
        (nxt,) = struct.unpack(">h" if big else "<h", buf[name_end:name_end + 2])
        if gid < 0:
            groups[-gid] = name
        elif name_end + 4 <= len(buf):
            bpe = struct.unpack("b", buf[name_end + 2:name_end + 3])[0]
            ndim = buf[name_end + 3]
            dims = tuple(buf[name_end + 4:name_end + 4 + ndim])
            n_el = int(np.prod(dims)) if dims else 1
            pending.append((gid, name, pos, name_end + 2, name_end + 3, name_end + 4 + ndim, n_el * abs(bpe), bpe,
                            dims))
        if nxt <= 0:
            break
        pos = name_end + nxt
    for gid, name, *rest in pending:
        out.append(ParamRecord(groups.get(gid, f"GROUP{gid}"), name, *rest))
    return out


def _set(buf: bytearray, at: int, data: bytes) -> None:
    if 0 <= at and at + len(data) <= len(buf):
        buf[at:at + len(data)] = data


def _c3d_truncate(buf: bytes, rng) -> tuple[bytes, str]:
    cut = int(rng.integers(0, len(buf)))
    return buf[:cut], f"truncated to {cut} of {len(buf)} bytes"


def _c3d_flip_region(region: str) -> Callable:
    def mutate(buf: bytes, rng) -> tuple[bytes, str]:
        b = bytearray(buf)
        if region == "header":
            lo, hi = 0, min(512, len(b))
        elif region == "parameters":
            lo = (b[0] - 1) * 512 if b[0] >= 1 else 512
            recs = c3d_parameter_records(buf)
            hi = max([r.data_at + r.n_data for r in recs], default=lo + 512)
        else:
            recs = c3d_parameter_records(buf)
            lo = max([r.data_at + r.n_data for r in recs], default=1024)
            hi = len(b)
        lo, hi = max(0, min(lo, len(b) - 1)), max(1, min(hi, len(b)))
        if hi <= lo:
            lo, hi = 0, len(b)
        n = int(rng.integers(1, 9))
        at = rng.integers(lo, hi, size=n)
        for a in at:
            b[int(a)] ^= 1 << int(rng.integers(0, 8))
        return bytes(b), f"{n} bit flips in the {region} at bytes {sorted(int(a) for a in at)}"
    return mutate


_HEADER_WORDS = {  # 1-based 16-bit word of the header -> meaning
    1: "parameter block / key", 2: "point count", 3: "analog count", 4: "first frame", 5: "last frame",
    6: "max interpolation gap", 9: "data block", 10: "analog per frame", 150: "events key",
    151: "event count"}


def _c3d_header_word(buf: bytes, rng) -> tuple[bytes, str]:
    b = bytearray(buf)
    word = int(rng.choice(list(_HEADER_WORDS) + [7, 11, 12]))  # 7-8 scale (float), 11-12 frame rate (float)
    at = 2 * (word - 1)
    big = len(b) > 512 and b[(b[0] - 1) * 512 + 3] == 86 if b[0] >= 1 and (b[0] - 1) * 512 + 3 < len(b) else False
    if word in (7, 11):
        val = float(rng.choice([0.0, -1.0, 1e-30, 1e30, np.nan, np.inf, -0.0]))
        _set(b, at, struct.pack(">f" if big else "<f", val))
        return bytes(b), f"header float word {word} ({'scale' if word == 7 else 'frame rate'}) = {val!r}"
    val = int(rng.choice([0, 1, 2, 255, 32767, 65535, int(rng.integers(0, 65536))]))
    _set(b, at, struct.pack(">H" if big else "<H", val))
    return bytes(b), f"header word {word} ({_HEADER_WORDS.get(word, '?')}) = {val}"


def _c3d_event_block(buf: bytes, rng) -> tuple[bytes, str]:
    """Corrupt the header event block (words 150-234): the count, the times, the display flags."""
    b = bytearray(buf)
    big = False
    if b[0] >= 1 and (b[0] - 1) * 512 + 3 < len(b):
        big = b[(b[0] - 1) * 512 + 3] == 86
    what = int(rng.integers(0, 3))
    if what == 0:
        _set(b, 2 * 149, struct.pack(">H" if big else "<H", 0x3039))   # events key present
        n = int(rng.choice([18, 19, 255, 32767, 65535]))
        _set(b, 2 * 150, struct.pack(">H" if big else "<H", n))
        return bytes(b), f"header event count {n}"
    if what == 1:
        for k in range(int(rng.integers(1, 40))):
            _set(b, 2 * 150 + 4 + 4 * int(rng.integers(0, 18)), struct.pack("<f", float(rng.choice(
                [np.nan, np.inf, -1e30, 1e30]))))
        return bytes(b), "header event times NaN/inf/huge"
    for a in rng.integers(2 * 149, 2 * 234, size=int(rng.integers(4, 40))):
        b[int(a)] = int(rng.integers(0, 256))
    return bytes(b), "random bytes in the header event block"


def _c3d_param_value(buf: bytes, rng) -> tuple[bytes, str]:
    """Set a numeric parameter (rates, counts, scales, frame numbers) to a hostile value."""
    recs = [r for r in c3d_parameter_records(buf) if r.bpe in (1, 2, 4) and r.n_data]
    if not recs:
        return _c3d_truncate(buf, rng)
    favoured = [r for r in recs if r.name.strip() in ("RATE", "USED", "FRAMES", "SCALE", "GEN_SCALE", "DATA_START",
                                                       "OFFSET", "CHANNEL", "CORNERS", "ORIGIN", "TYPE",
                                                       "ACTUAL_START_FIELD", "ACTUAL_END_FIELD", "LONG_FRAMES",
                                                       "TIMES", "CAL_MATRIX")]
    pool = favoured if favoured and rng.random() < 0.8 else recs
    r = pool[int(rng.integers(0, len(pool)))]
    b = bytearray(buf)
    big = b[(b[0] - 1) * 512 + 3] == 86
    k = int(rng.integers(0, max(1, r.n_data // abs(r.bpe))))
    at = r.data_at + k * abs(r.bpe)
    if r.bpe == 4:
        val = float(rng.choice([0.0, -1.0, 1e-30, 1e30, 3.4e38, np.nan, np.inf, -np.inf]))
        data = struct.pack(">f" if big else "<f", val)
    elif r.bpe == 2:
        val = int(rng.choice([0, -1, -32768, 32767, 1, int(rng.integers(-32768, 32768))]))
        data = struct.pack(">h" if big else "<h", val)
    else:
        val = int(rng.choice([0, -1, -128, 127]))
        data = struct.pack("b", val)
    _set(b, at, data)
    return bytes(b), f"{r.group}:{r.name.strip()}[{k}] = {val!r}"


def _c3d_param_shape(buf: bytes, rng) -> tuple[bytes, str]:
    """Corrupt a parameter's bytes-per-element or its dimensions (count or sizes)."""
    recs = c3d_parameter_records(buf)
    if not recs:
        return _c3d_truncate(buf, rng)
    favoured = [r for r in recs if r.name.strip() in ("LABELS", "FRAMES", "USED", "RATE", "UNITS", "SCALE",
                                                       "CHANNEL", "CORNERS", "DESCRIPTIONS")]
    pool = favoured if favoured and rng.random() < 0.8 else recs
    r = pool[int(rng.integers(0, len(pool)))]
    b = bytearray(buf)
    what = int(rng.integers(0, 3))
    if what == 0:
        val = int(rng.choice([-1, 1, 2, 4, 3, 0, 8, -128]))
        b[r.bpe_at] = val & 0xFF
        return bytes(b), f"{r.group}:{r.name.strip()} bytes per element {r.bpe} -> {val}"
    if what == 1:
        val = int(rng.choice([0, 1, 2, 3, 7, 255]))
        b[r.ndim_at] = val
        return bytes(b), f"{r.group}:{r.name.strip()} dimension count {len(r.dims)} -> {val}"
    if r.dims:
        j = int(rng.integers(0, len(r.dims)))
        val = int(rng.choice([0, 1, 255, int(rng.integers(0, 256))]))
        b[r.ndim_at + 1 + j] = val
        return bytes(b), f"{r.group}:{r.name.strip()} dimension {j} {r.dims[j]} -> {val}"
    b[r.ndim_at] = 1
    b[r.ndim_at + 1] = int(rng.choice([2, 255]))
    return bytes(b), f"{r.group}:{r.name.strip()} scalar given a dimension"


def _c3d_record_links(buf: bytes, rng) -> tuple[bytes, str]:
    """Break the chain of parameter records: next-record offsets, name lengths, group ids."""
    recs = c3d_parameter_records(buf)
    if not recs:
        return _c3d_truncate(buf, rng)
    r = recs[int(rng.integers(0, len(recs)))]
    b = bytearray(buf)
    big = b[(b[0] - 1) * 512 + 3] == 86
    what = int(rng.integers(0, 3))
    n_chars = abs(struct.unpack("b", b[r.start:r.start + 1])[0])
    if what == 0:
        val = int(rng.choice([0, 1, -1, -32768, 32767, int(rng.integers(-2000, 2000))]))
        _set(b, r.start + 2 + n_chars, struct.pack(">h" if big else "<h", val))
        return bytes(b), f"record {r.name.strip()} next-offset -> {val}"
    if what == 1:
        val = int(rng.choice([0, 1, 127, -127]))
        b[r.start] = val & 0xFF
        return bytes(b), f"record {r.name.strip()} name length {n_chars} -> {val}"
    val = int(rng.choice([0, 1, -1, 127, -128, 99]))
    b[r.start + 1] = val & 0xFF
    return bytes(b), f"record {r.name.strip()} group id -> {val}"


def _c3d_param_pointer(buf: bytes, rng) -> tuple[bytes, str]:
    b = bytearray(buf)
    val = int(rng.choice([0, 1, 2, 3, 255, int(rng.integers(0, 256))]))
    b[0] = val
    return bytes(b), f"header parameter-block pointer -> {val}"


def _c3d_processor(buf: bytes, rng) -> tuple[bytes, str]:
    b = bytearray(buf)
    at = (b[0] - 1) * 512 + 3 if b[0] >= 1 else 3
    if at < len(b):
        old = b[at]
        b[at] = int(rng.choice([84, 85, 86, 0, 87]))
        return bytes(b), f"processor byte {old} -> {b[at]}"
    return bytes(b), "processor byte out of range (unchanged)"


def _c3d_data_garbage(buf: bytes, rng) -> tuple[bytes, str]:
    """NaN, inf and huge values written over runs of the data section."""
    recs = c3d_parameter_records(buf)
    lo = max([r.data_at + r.n_data for r in recs], default=1024)
    if lo >= len(buf) - 8:
        return _c3d_truncate(buf, rng)
    b = bytearray(buf)
    at = int(rng.integers(lo, len(b) - 4)) & ~3
    n = int(rng.integers(1, 200))
    pat = bytes(rng.choice([b"\x00\x00\xc0\x7f", b"\x00\x00\x80\x7f", b"\xff\xff\xff\xff", b"\xff\x7f\xff\x7f"]))
    for k in range(n):
        _set(b, at + 4 * k, pat)
    return bytes(b), f"{n} words of {pat.hex()} in the data from byte {at}"


C3D_MUTATORS: dict[str, Callable] = {
    "truncate": _c3d_truncate,
    "flip_header": _c3d_flip_region("header"),
    "flip_parameters": _c3d_flip_region("parameters"),
    "flip_data": _c3d_flip_region("data"),
    "header_word": _c3d_header_word,
    "event_block": _c3d_event_block,
    "param_value": _c3d_param_value,
    "param_shape": _c3d_param_shape,
    "record_links": _c3d_record_links,
    "param_pointer": _c3d_param_pointer,
    "processor": _c3d_processor,
    "data_garbage": _c3d_data_garbage,
}


def mutate_c3d(buf: bytes, rng: np.random.Generator, *, n_mutations: int | None = None) -> tuple[bytes, list[str]]:
    """Apply 1-3 random C3D mutations; returns the new bytes and what was done."""
    names = list(C3D_MUTATORS)
    k = int(rng.integers(1, 4)) if n_mutations is None else n_mutations
    what = []
    for _ in range(k):
        name = names[int(rng.integers(0, len(names)))]
        buf, desc = C3D_MUTATORS[name](buf, rng)
        what.append(f"{name}: {desc}")
        if len(buf) < 512:
            break
    return buf, what


# ----------------------------------------------------------------------------------------------
# force logs
# ----------------------------------------------------------------------------------------------
def _fl_truncate(csv: bytes, side: bytes, rng):
    cut = int(rng.integers(0, len(csv)))
    return csv[:cut], side, f"CSV truncated to {cut} of {len(csv)} bytes"


def _fl_not_utf8(csv: bytes, side: bytes, rng):
    if rng.random() < 0.5:
        at = int(rng.integers(0, len(side))) if side else 0
        return csv, side[:at] + b"\xff\xfe\xc3" + side[at:], "sidecar not UTF-8"
    at = int(rng.integers(0, len(csv)))
    return csv[:at] + b"\xff\xc3\x28" + csv[at:], side, "CSV not UTF-8"


def _fl_not_json(csv: bytes, side: bytes, rng):
    choices = [b"", b"{", b"[1, 2]", b"null", b"\"text\"", side[: max(1, len(side) // 2)], b"{\"units\": 5}",
               b"{\"sensors\": [1]}", b"NaN"]
    return csv, choices[int(rng.integers(0, len(choices)))], "sidecar not JSON / not an object"


_HOSTILE_NUMBERS = [0, -1, 1e-30, 1e308, -1e308, float("nan"), float("inf"), 1e9, "", "x", None, True, [], {}]


def _fl_sidecar_value(csv: bytes, side: bytes, rng):
    try:
        meta = json.loads(side.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return csv, side, "sidecar unchanged (not JSON)"
    if not isinstance(meta, dict):
        return csv, side, "sidecar unchanged (not an object)"
    key = str(rng.choice(["SamplingFrequency", "format_version", "units.force", "units.moment", "units.time",
                          "sensors", "sensor.rotation", "sensor.translation_m", "sensor.foot", "sensor.polarity",
                          "trigger", "sole_height_m", "sole_pitch_rad", "columns"]))
    val = _HOSTILE_NUMBERS[int(rng.integers(0, len(_HOSTILE_NUMBERS)))]
    if key == "units.force" and rng.random() < 0.5:
        val = str(rng.choice(["kN", "lbf", "N", "mN", "Newton"]))
    if key == "units.time" and rng.random() < 0.5:
        val = str(rng.choice(["ms", "us", "min"]))
    if key == "format_version" and rng.random() < 0.5:
        val = int(rng.choice([2, 99, 0]))
    if key.startswith("sensor.") and isinstance(meta.get("sensors"), dict) and meta["sensors"]:
        s = sorted(meta["sensors"])[int(rng.integers(0, len(meta["sensors"])))]
        if isinstance(meta["sensors"][s], dict):
            sub = key.split(".", 1)[1]
            if sub == "rotation" and rng.random() < 0.5:
                val = (np.eye(3) * float(rng.choice([-1.0, 2.0, 0.0]))).tolist()
            if sub == "foot" and rng.random() < 0.5:
                val = str(rng.choice(["left", "right", "both"]))
            meta["sensors"][s][sub] = val
    elif "." in key:
        a, b = key.split(".", 1)
        if isinstance(meta.get(a), dict):
            meta[a][b] = val
        else:
            meta[a] = {b: val}
    else:
        meta[key] = val
    return csv, json.dumps(meta, allow_nan=True).encode("utf-8"), f"sidecar {key} = {val!r}"


def _fl_cells(csv: bytes, side: bytes, rng):
    """Replace cells with hostile numbers or text."""
    lines = csv.decode("utf-8", errors="replace").split("\n")
    if len(lines) < 3:
        return csv, side, "CSV unchanged (too short)"
    n = int(rng.integers(1, 30))
    vals = ["1e308", "-1e308", "nan", "inf", "-inf", "", "x", "1e-320", "0", "1,2", "\"3\"", "1e30", "NaN"]
    col_time = rng.random() < 0.3
    for _ in range(n):
        i = int(rng.integers(1, len(lines) - 1))
        cells = lines[i].split(",")
        if not cells:
            continue
        j = 0 if col_time else int(rng.integers(0, len(cells)))
        cells[j] = str(rng.choice(vals))
        lines[i] = ",".join(cells)
    return "\n".join(lines).encode("utf-8"), side, f"{n} hostile cells{' in the time column' if col_time else ''}"


def _fl_rows(csv: bytes, side: bytes, rng):
    """Shuffle, duplicate, drop or break rows; repeat the header; add columns."""
    lines = csv.decode("utf-8", errors="replace").split("\n")
    if len(lines) < 4:
        return csv, side, "CSV unchanged (too short)"
    what = int(rng.integers(0, 6))
    i = int(rng.integers(1, len(lines) - 2))
    if what == 0:
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
        d = f"rows {i} and {i + 1} swapped"
    elif what == 1:
        lines.insert(i, lines[i])
        d = f"row {i} duplicated"
    elif what == 2:
        k = int(rng.integers(1, max(2, len(lines) // 2)))
        del lines[i:i + k]
        d = f"{k} rows dropped at {i}"
    elif what == 3:
        lines[i] = lines[i] + ",7"
        d = f"row {i} given an extra field"
    elif what == 4:
        lines.insert(i, lines[0])
        d = f"header repeated at row {i}"
    else:
        lines[0] = ",".join(reversed(lines[0].split(",")))
        d = "header columns reversed"
    return "\n".join(lines).encode("utf-8"), side, d


def _fl_time_scale(csv: bytes, side: bytes, rng):
    """Time stamps scaled, shifted to huge values or made non-uniform."""
    lines = csv.decode("utf-8", errors="replace").split("\n")
    factor = float(rng.choice([1e-3, 1e3, -1.0, 1e300, 1.01]))
    shift = float(rng.choice([0.0, 1e12, -1e6]))
    out = [lines[0]]
    for ln in lines[1:]:
        cells = ln.split(",")
        try:
            cells[0] = repr(float(cells[0]) * factor + shift)
        except ValueError:
            pass
        out.append(",".join(cells))
    return "\n".join(out).encode("utf-8"), side, f"time x {factor:g} + {shift:g}"


def _fl_flip(csv: bytes, side: bytes, rng):
    b = bytearray(csv)
    n = int(rng.integers(1, 20))
    for a in rng.integers(0, len(b), size=n):
        b[int(a)] ^= 1 << int(rng.integers(0, 8))
    return bytes(b), side, f"{n} bit flips in the CSV"


FORCELOG_MUTATORS: dict[str, Callable] = {
    "truncate": _fl_truncate,
    "not_utf8": _fl_not_utf8,
    "not_json": _fl_not_json,
    "sidecar_value": _fl_sidecar_value,
    "cells": _fl_cells,
    "rows": _fl_rows,
    "time_scale": _fl_time_scale,
    "flip": _fl_flip,
}


def mutate_forcelog(csv: bytes, sidecar: bytes, rng: np.random.Generator) -> tuple[bytes, bytes, list[str]]:
    """Apply 1-2 random force-log mutations to a CSV and its sidecar."""
    names = list(FORCELOG_MUTATORS)
    what = []
    for _ in range(int(rng.integers(1, 3))):
        name = names[int(rng.integers(0, len(names)))]
        csv, sidecar, d = FORCELOG_MUTATORS[name](csv, sidecar, rng)
        what.append(f"{name}: {d}")
    return csv, sidecar, what


# ----------------------------------------------------------------------------------------------
# trial files (HDF5): structural damage through h5py, byte damage on the file
# ----------------------------------------------------------------------------------------------
def _tf_bytes(path, rng) -> str:
    data = bytearray(path.read_bytes())
    what = int(rng.integers(0, 3))
    if what == 0:
        cut = int(rng.integers(0, len(data)))
        path.write_bytes(bytes(data[:cut]))
        return f"truncated to {cut} bytes"
    lo, hi = (0, min(4096, len(data))) if what == 1 else (0, len(data))
    n = int(rng.integers(1, 16))
    for a in rng.integers(lo, hi, size=n):
        data[int(a)] ^= 1 << int(rng.integers(0, 8))
    path.write_bytes(bytes(data))
    return f"{n} bit flips in {'the superblock / metadata' if what == 1 else 'the file'}"


def _tf_structure(path, rng) -> str:
    import h5py  # noqa: PLC0415  (a hard dependency of slippipe; imported here to keep the module light)

    with h5py.File(path, "r+") as f:
        groups, datasets = [], []
        f.visititems(lambda name, obj: (groups if isinstance(obj, h5py.Group) else datasets).append(name))
        what = int(rng.integers(0, 7))
        if what == 0 and groups:
            name = str(rng.choice(["raw", "raw/points"] + groups))
            if name in f:
                del f[name]
            return f"deleted group /{name}"
        if what == 1 and datasets:
            name = str(rng.choice(datasets))
            del f[name]
            f[name] = "text instead of numbers"
            return f"dataset /{name} replaced by a string"
        if what == 2:
            key = str(rng.choice(list(f.attrs) or ["format_version"]))
            f.attrs[key] = str(rng.choice(["one", "{not json", "99", ""]))
            return f"root attribute {key} = text"
        if what == 3:
            f.attrs["format_version"] = int(rng.choice([0, 2, 99, -1]))
            return f"format_version = {f.attrs['format_version']}"
        if what == 4 and "events" in f:
            del f["events"]
            f["events"] = np.arange(5.0)
            return "/events replaced by a dataset"
        if what == 5 and datasets:
            name = str(rng.choice(datasets))
            obj = f[name]
            if obj.attrs:
                key = str(rng.choice(list(obj.attrs)))
                obj.attrs[key] = str(rng.choice(["fast", "{", "nan"]))
                return f"attribute {key} of /{name} = text"
            return f"/{name} has no attributes (unchanged)"
        if datasets:
            name = str(rng.choice(datasets))
            obj = f[name]
            if obj.dtype.kind == "f" and obj.size:
                arr = obj[()]
                flat = np.ravel(arr)
                flat[rng.integers(0, flat.size, size=min(10, flat.size))] = rng.choice([np.nan, np.inf, -1e308])
                obj[...] = flat.reshape(arr.shape)
                return f"NaN/inf written into /{name}"
        return "unchanged"


TRIALFILE_MUTATORS: dict[str, Callable] = {"bytes": _tf_bytes, "structure": _tf_structure}


def mutate_trialfile(path, rng: np.random.Generator) -> list[str]:
    """Damage an HDF5 trial file in place (1-2 mutations); returns what was done."""
    what = []
    for _ in range(int(rng.integers(1, 3))):
        name = "structure" if rng.random() < 0.7 else "bytes"
        try:
            what.append(f"{name}: {TRIALFILE_MUTATORS[name](path, rng)}")
        except OSError as exc:  # h5py cannot open a file the previous byte mutation broke: that is fine
            what.append(f"{name}: skipped ({exc.__class__.__name__})")
            break
    return what
