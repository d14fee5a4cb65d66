"""A small, independent C3D writer for tests (Intel processor; float or integer storage).

It writes exactly what the C3D standard describes (c3d.org, "The C3D File
Format User Guide"): a 512-byte header, a parameter section of group and
parameter records, then frames of 4 words per point followed by the analog
samples. It shares no code with slippipe's reader, so round trips through
it test the reader against the standard rather than against itself.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np


def _param_record(name: str, gid: int, value, *, kind: str | None = None, desc: str = "") -> bytes:
    """One parameter record (without the 'offset to next' fix-up; computed here)."""
    nm = name.upper().encode("ascii")
    if isinstance(value, str):
        value = [value]
    if kind is None:
        if isinstance(value, (list, tuple)) and value and isinstance(value[0], str):
            kind = "char"
        elif isinstance(value, (int, np.integer)) or (isinstance(value, np.ndarray) and value.dtype.kind in "iu"):
            kind = "int16"
        else:
            kind = "float"
    if kind == "char":
        strings = list(value)
        width = max([len(s) for s in strings] + [1])
        data = b"".join(s.encode("latin-1").ljust(width) for s in strings)
        array_names = ("LABELS", "UNITS", "DESCRIPTIONS", "LABELS2", "CONTEXTS")
        bpe = -1
        dims = [width] if len(strings) == 1 and name.upper() not in array_names else [width, len(strings)]
    else:
        arr = np.asarray(value)
        if kind == "int16":
            data = arr.astype("<i2").tobytes(order="F")
            bpe = 2
        elif kind == "uint8":
            data = arr.astype("u1").tobytes(order="F")
            bpe = 1
        else:
            data = arr.astype("<f4").tobytes(order="F")
            bpe = 4
        dims = list(arr.shape)
    d = desc.encode("latin-1")
    body = struct.pack("<bB", bpe, len(dims)) + bytes(dims) + data + struct.pack("<B", len(d)) + d
    return struct.pack("<bb", len(nm), gid) + nm + struct.pack("<h", len(body) + 2) + body


def _group_record(name: str, gid: int, desc: str = "") -> bytes:
    nm = name.upper().encode("ascii")
    d = desc.encode("latin-1")
    body = struct.pack("<B", len(d)) + d
    return struct.pack("<bb", len(nm), -gid) + nm + struct.pack("<h", len(body) + 2) + body


def write_c3d(path: str | Path, *, points: np.ndarray, labels: list[str], rate_hz: float,
              analog: np.ndarray | None = None, analog_labels: list[str] | None = None,
              analog_units: list[str] | None = None, analog_rate_hz: float | None = None,
              analog_scale: np.ndarray | None = None, analog_offset: np.ndarray | None = None,
              gen_scale: float = 1.0, unsigned: bool = False, units: str = "mm", first_frame: int = 1,
              storage: str = "float", point_scale: float = 0.1, forceplates: dict | None = None,
              extra: dict | None = None, invalid: np.ndarray | None = None, events: list | None = None) -> Path:
    """Write a C3D file.

    Parameters
    ----------
    points : ndarray, shape (n_frames, n_points, 3)
        Coordinates in ``units``.
    labels : list of str
        Point labels.
    rate_hz : float
        Point rate.
    analog : ndarray, shape (n_frames * per_frame, n_channels), optional
        Raw analog values (the reader must apply (raw - offset) * scale * gen_scale).
    forceplates : dict, optional
        ``{"TYPE": [...], "CORNERS": (n, 4, 3) in units, "ORIGIN": (n, 3), "CHANNEL": (n, 6) 1-based,
        "CAL_MATRIX": (n, 6, 6) optional}``.
    extra : dict, optional
        ``{"GROUP": {"NAME": value}}`` extra parameters.
    invalid : ndarray of bool, shape (n_frames, n_points), optional
        Points written with residual -1.
    storage : {"float", "int"}
        Data storage; integers use ``point_scale``.
    """
    pts = np.asarray(points, dtype=float)
    n_frames, n_points, _ = pts.shape
    n_analog = 0 if analog is None else analog.shape[1]
    per_frame = 0
    if n_analog:
        analog_rate_hz = analog_rate_hz or rate_hz
        per_frame = int(round(analog_rate_hz / rate_hz))
        assert analog.shape[0] == n_frames * per_frame
    is_float = storage == "float"
    scale = -abs(point_scale) if is_float else abs(point_scale)

    groups = {1: "POINT", 2: "ANALOG", 3: "FORCE_PLATFORM", 4: "TRIAL", 5: "EVENT"}
    params: list[tuple[int, str, object, str | None]] = [
        (1, "USED", n_points, "int16"), (1, "SCALE", scale, "float"), (1, "RATE", float(rate_hz), "float"),
        (1, "DATA_START", 0, "int16"), (1, "FRAMES", n_frames, "int16"), (1, "LABELS", list(labels), "char"),
        (1, "DESCRIPTIONS", [""] * max(n_points, 1), "char"), (1, "UNITS", units, "char"),
        (2, "USED", n_analog, "int16"), (2, "GEN_SCALE", float(gen_scale), "float"),
    ]
    if n_analog:
        params += [
            (2, "RATE", float(analog_rate_hz), "float"),
            (2, "LABELS", list(analog_labels or [f"A{i}" for i in range(n_analog)]), "char"),
            (2, "UNITS", list(analog_units or ["V"] * n_analog), "char"),
            (2, "SCALE", np.asarray(analog_scale if analog_scale is not None else np.ones(n_analog), float), "float"),
            (2, "OFFSET", np.asarray(analog_offset if analog_offset is not None else np.zeros(n_analog), int), "int16"),
            (2, "FORMAT", "UNSIGNED" if unsigned else "SIGNED", "char"),
        ]
    fp = forceplates or {}
    n_fp = len(fp.get("TYPE", []))
    params.append((3, "USED", n_fp, "int16"))
    if n_fp:
        params += [
            (3, "TYPE", np.asarray(fp["TYPE"], int), "int16"),
            # C3D dims are (3, 4, n) column-major: numpy (n, 4, 3) in C order is the same bytes
            (3, "CORNERS", np.asarray(fp["CORNERS"], float).transpose(2, 1, 0), "float"),
            (3, "ORIGIN", np.asarray(fp["ORIGIN"], float).T, "float"),
            (3, "CHANNEL", np.asarray(fp["CHANNEL"], int).T, "int16"),
        ]
        if "CAL_MATRIX" in fp:
            params.append((3, "CAL_MATRIX", np.asarray(fp["CAL_MATRIX"], float).transpose(2, 1, 0), "float"))
    params += [(4, "ACTUAL_START_FIELD", np.array([first_frame, 0]), "int16"),
               (4, "ACTUAL_END_FIELD", np.array([first_frame + n_frames - 1, 0]), "int16")]
    if events:
        params += [(5, "USED", len(events), "int16"),
                   (5, "TIMES", np.array([[0.0, t] for t, _, _ in events]).T, "float"),
                   (5, "LABELS", [lab for _, lab, _ in events], "char"),
                   (5, "CONTEXTS", [ctx for _, _, ctx in events], "char")]
    for gname, plist in (extra or {}).items():
        gid = next((k for k, v in groups.items() if v == gname.upper()), None)
        if gid is None:
            gid = max(groups) + 1
            groups[gid] = gname.upper()
        for pname, value in plist.items():
            params.append((gid, pname, value, None))

    def build(data_start):
        recs = [_group_record(name, gid) for gid, name in groups.items()]
        for gid, name, value, kind in params:
            if name == "DATA_START" and gid == 1:
                value = data_start
            recs.append(_param_record(name, gid, value, kind=kind))
        body = b"".join(recs)
        total = 4 + len(body) + 2
        n_blocks = (total + 511) // 512
        section = struct.pack("<BBBB", 1, 80, n_blocks, 84) + body + b"\x00\x00"
        return section.ljust(512 * n_blocks, b"\x00"), n_blocks

    section, n_blocks = build(0)
    data_start = 2 + n_blocks
    section, n_blocks2 = build(data_start)
    assert n_blocks2 == n_blocks

    header = bytearray(512)
    struct.pack_into("<BB", header, 0, 2, 80)
    struct.pack_into("<HHHHH", header, 2, n_points, n_analog * per_frame, first_frame, first_frame + n_frames - 1, 10)
    struct.pack_into("<f", header, 12, scale)
    struct.pack_into("<HH", header, 16, data_start, per_frame)
    struct.pack_into("<f", header, 20, float(rate_hz))

    inv = np.zeros((n_frames, n_points), bool) if invalid is None else np.asarray(invalid, bool)
    frames = []
    for i in range(n_frames):
        if is_float:
            w = np.empty((n_points, 4), "<f4")
            w[:, :3] = pts[i]
            w[:, 3] = np.where(inv[i], -1.0, 0.0 * 256 + 1.0)
            buf = w.tobytes()
            if n_analog:
                buf += np.asarray(analog[i * per_frame:(i + 1) * per_frame], "<f4").tobytes()
        else:
            w = np.empty((n_points, 4), "<i2")
            w[:, :3] = np.round(pts[i] / abs(scale))
            w[:, 3] = np.where(inv[i], -1, 1)
            buf = w.tobytes()
            if n_analog:
                a = np.asarray(analog[i * per_frame:(i + 1) * per_frame])
                buf += (a.astype("<u2") if unsigned else a.astype("<i2")).tobytes()
        frames.append(buf)
    data = b"".join(frames)
    data = data.ljust(((len(data) + 511) // 512) * 512, b"\x00")
    path = Path(path)
    path.write_bytes(bytes(header) + section + data)
    return path
