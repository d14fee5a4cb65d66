"""The C3D format: header and parameters through py-c3d, data blocks with numpy (:func:`read_c3d`).

py-c3d (``c3d``) decodes the header, the processor format (Intel, DEC,
SGI/MIPS) and each parameter record. Its ``Reader`` refuses or misreads some
valid real-world files, so this module drives those pieces itself:

* duplicate parameters (``PiG_Calibration``: two ``BODYMASS``) are kept once,
  the first record wins, and the duplication is reported;
* header / parameter disagreements that py-c3d asserts on (``evart``,
  ``FP1``) are reported as problems, the parameters win where they are
  consistent with the file size;
* parameters stored as scalars where an array is expected (files written by
  ezc3d) and arrays where a scalar is expected are both accepted;
* a missing ``POINT:LABELS`` or ``ANALOG:RATE`` gets a documented default;
* the residual word of floating-point files is read as a float: a negative
  value marks an invalid point; an out-of-range value (Biogesta writes
  1.7e38) keeps the point valid with an unknown residual — py-c3d casts it
  to int32 and so marks every point invalid;
* data blocks are decoded for all frames at once (numpy), which is also much
  faster than py-c3d's per-frame loop.

Invalid points become NaN (py-c3d zeroes them), and so do points stored as exactly
(0, 0, 0) with a valid residual, the way some writers mark gaps. Positions are converted to m
from ``POINT:UNITS``; angle outputs (``POINT:ANGLES``) to rad. Sample i of
the point stream is at ``t = (first_frame - 1 + i) / rate`` (C3D frame
numbers are 1-based), the time origin used by Vicon for its events.
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .c3d_params import Parameter, _fail, _import_c3d, _parse_parameters

__all__ = ["C3DContents", "read_c3d", "PROCESSORS", "Parameter"]

PROCESSORS = {84: "INTEL", 85: "DEC", 86: "MIPS"}

_LENGTH_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1, "in": 0.0254, "inch": 0.0254, "ft": 0.3048,
                "mms": 1e-3, "mmm": 1e-3}
#: Plausible point-frame rates, Hz (anything outside is a corrupt or unset rate)
_RATE_RANGE_HZ = (0.1, 1e5)
_ANGLE_TO_RAD = {"deg": np.pi / 180.0, "degree": np.pi / 180.0, "degrees": np.pi / 180.0, "rad": 1.0,
                 "radian": 1.0, "radians": 1.0}


@dataclass
class C3DContents:
    """Everything read from one C3D file, in the file's own frame but SI units.

    Attributes
    ----------
    path : Path
        The file.
    processor : str
        ``"INTEL"``, ``"DEC"`` or ``"MIPS"``.
    storage : str
        ``"integer"`` or ``"float"``.
    point_rate_hz, analog_rate_hz : float
        Sampling rates (analog 0 without analog data).
    first_frame : int
        1-based C3D number of the first frame.
    point_labels : list of str
        Labels of positional markers (angle and other model outputs excluded).
    points : ndarray, shape (n_frames, n_markers, 3)
        Marker positions in m, C3D lab frame; NaN where invalid.
    residuals : ndarray, shape (n_frames, n_markers)
        Residuals in m; NaN where invalid or unknown.
    outputs : dict of str to (labels, array, unit)
        Non-positional point outputs (``"angles"`` in rad, ``"forces"``,
        ``"moments"``, ``"powers"``, ``"scalars"`` in the file's units).
    analog_labels, analog_units : list of str
        Analog labels and units as stored.
    analog : ndarray, shape (n_analog_samples, n_channels)
        Scaled analog values ((raw - offset) * scale * gen_scale), file units.
    parameters : dict of str to dict of str to Parameter
        Every parameter, by group and name.
    events : list of (time_s, label, context)
        Events from the EVENT group (or the header when the group is absent).
    problems : list of str
        Everything that was odd and how it was handled.
    orig_point_unit : str
        ``POINT:UNITS`` as stored.
    words : dict
        The data words behind ``points``, ``residuals`` and ``analog``, for a lossless archive of them:
        ``points`` (float32, file units before POINT:SCALE, markers only, NaN where invalid),
        ``point_scale`` (abs(POINT:SCALE) for integer files, 1.0 for float files), ``residuals`` (float32
        residual bytes, NaN where invalid or unknown), ``residual_scale``; ``analog`` (float64 samples before
        the offset), ``analog_offsets``, ``analog_scales`` (float64 per channel), ``analog_gen_scale``.
    """

    path: Path
    processor: str
    storage: str
    point_rate_hz: float
    analog_rate_hz: float
    first_frame: int
    point_labels: list
    points: np.ndarray
    residuals: np.ndarray
    outputs: dict
    analog_labels: list
    analog_units: list
    analog: np.ndarray
    parameters: dict
    events: list
    problems: list = field(default_factory=list)
    orig_point_unit: str = "mm"
    dtypes: object = None
    length_scale: float = 1e-3
    all_point_labels: list = field(default_factory=list)
    sha256: str = ""
    analog_scale_unknown: bool = False
    words: dict = field(default_factory=dict)

    # -- parameter access -------------------------------------------------------------------------
    def get(self, key: str) -> Parameter | None:
        """Parameter ``"GROUP:NAME"``, or None."""
        group, _, name = key.upper().partition(":")
        return self.parameters.get(group, {}).get(name)

    def get_numbers(self, key: str, default=None) -> np.ndarray | None:
        """Numeric parameter ``"GROUP:NAME"`` (C-order array), or ``default``."""
        p = self.get(key)
        if p is None or p.is_string:
            return default
        try:
            return p.numbers(self.dtypes)
        except ValueError:
            self.problems.append(f"{key}: could not decode ({p.bytes_per_element} bytes/element, "
                                 f"dims {p.dimensions}); ignored")
            return default

    def get_strings(self, key: str, *, continued: bool = False) -> list[str] | None:
        """String parameter, with ``KEY2``, ``KEY3``... continuations when ``continued``."""
        p = self.get(key)
        if p is None:
            return None
        try:
            out = p.strings() if p.is_string else [str(v) for v in np.ravel(p.numbers(self.dtypes))]
        except ValueError:
            self.problems.append(f"{key}: could not decode ({p.bytes_per_element} bytes/element, dims "
                                 f"{p.dimensions}); ignored")
            return None
        if continued:
            k = 2
            while (q := self.get(f"{key}{k}")) is not None:
                out += q.strings() if q.is_string else []
                k += 1
        return out

    @property
    def n_frames(self) -> int:
        """Number of point frames."""
        return int(self.points.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration from the first to the last frame, s."""
        return (self.n_frames - 1) / self.point_rate_hz if self.n_frames and self.point_rate_hz else 0.0

    @property
    def point_time(self) -> np.ndarray:
        """Time of each point frame in s (C3D frame 1 is t = 0)."""
        return (self.first_frame - 1 + np.arange(self.n_frames)) / self.point_rate_hz

    @property
    def analog_time(self) -> np.ndarray:
        """Time of each analog sample in s."""
        n = self.analog.shape[0]
        if not n or not self.analog_rate_hz:
            return np.zeros(0)
        return (self.first_frame - 1) / self.point_rate_hz + np.arange(n) / self.analog_rate_hz


def _read_bytes(path: Path) -> bytes:
    """File contents; a ``.zip`` must hold exactly one ``.c3d`` member."""
    try:
        if path.suffix.lower() == ".zip":
            try:
                with zipfile.ZipFile(path) as zf:
                    members = [n for n in zf.namelist() if n.lower().endswith(".c3d") and not n.startswith("__MACOSX")]
                    if len(members) != 1:
                        _fail(path, "zip archive", f"holds {len(members)} .c3d files, expected exactly one.",
                              "Unzip it and ingest the C3D files themselves.")
                    return zf.read(members[0])
            except zipfile.BadZipFile:
                _fail(path, "zip archive", "is not a valid zip file.", "Re-create the archive or unzip it by hand.")
        return path.read_bytes()
    except OSError as exc:
        _fail(path, "file", f"cannot be read: {exc.strerror or exc}.", "Check the path and permissions.")


def _resolve_scale(buf, header, n_points, param_scale, dtypes, problems) -> float:
    """Integer files whose header and POINT:SCALE disagree: keep the scale giving a human-sized body.

    The C3D standard makes the parameter authoritative, but early Motion Analysis files
    (c3d.org MACsample.c3d) carry a wrong parameter: with it a shoulder marker sits 0.58 m high.
    The candidate whose median within-frame marker spread lies in 0.3-3 m wins; a tie keeps the
    parameter. The choice is reported.
    """
    offset = (header.data_block - 1) * 512
    n = min(200, (len(buf) - offset) // max(1, 8 * n_points + 2 * header.analog_count))
    if n <= 0 or n_points == 0:
        return param_scale
    words = 4 * n_points + header.analog_count
    raw = np.frombuffer(buf, dtype=dtypes.int16, count=n * words, offset=offset).reshape(n, words)
    pts = raw[:, : 4 * n_points].reshape(n, n_points, 4).astype(float)
    valid = raw[:, : 4 * n_points].reshape(n, n_points, 4)[..., 3] >= 0
    pts = np.where(valid[..., None], pts[..., :3], np.nan)
    seen = np.isfinite(pts[..., 0]).sum(axis=1) >= 2
    if not seen.any():
        return param_scale
    spread_units = float(np.max(np.median(np.nanmax(pts[seen], axis=1) - np.nanmin(pts[seen], axis=1), axis=0)))
    def plausible(s):
        extent = spread_units * abs(s) * 1e-3  # assume mm; the check is about a factor, not the unit
        return 0.7 <= extent <= 2.5
    if plausible(header.scale_factor) and not plausible(param_scale):
        problems.append(f"POINT:SCALE={param_scale:g} but header says {header.scale_factor:g}; the header scale "
                        f"gives a human-sized marker spread ({spread_units * header.scale_factor * 1e-3:.2f} m vs "
                        f"{spread_units * param_scale * 1e-3:.2f} m) and is used")
        return float(header.scale_factor)
    problems.append(f"POINT:SCALE={param_scale:g} but header says {header.scale_factor:g}; parameter used")
    return param_scale


def read_c3d(path: str | os.PathLike) -> C3DContents:
    """Read a C3D file into arrays.

    Parameters
    ----------
    path : str or os.PathLike
        The C3D file. It is only read.

    Returns
    -------
    C3DContents
        Points in m (C3D frame), scaled analog data, parameters, events and
        the list of problems found.

    Raises
    ------
    InputFileError
        If the file is empty, is not a C3D file, or its parameter section is
        corrupt. The message names the file and the problem.
    """
    path = Path(path)
    raw = _read_header_and_parameters(path)
    contents = C3DContents(path=path, processor=PROCESSORS[raw.proc_byte], storage="integer", point_rate_hz=0.0,
                           analog_rate_hz=0.0, first_frame=1, point_labels=[], points=np.zeros((0, 0, 3)),
                           residuals=np.zeros((0, 0)), outputs={}, analog_labels=[], analog_units=[],
                           analog=np.zeros((0, 0)), parameters=raw.params, events=[], problems=raw.problems,
                           dtypes=raw.dtypes, sha256=raw.digest)
    lay = _counts_and_rates(contents, raw)
    _frame_range(contents, raw, lay)
    values = _data_block(contents, raw, lay)
    xyz, residual, invalid = _decode_points(contents, raw, lay, values)
    _point_labels_and_outputs(contents, lay, xyz, residual, invalid)
    _decode_analog(contents, raw, lay, values)
    contents.events = _read_events(contents, raw.header)
    return contents


@dataclass
class _Raw:
    """The file's bytes, header and parameters (the first step of :func:`read_c3d`)."""

    path: Path
    buf: bytes
    digest: str
    c3d: object
    dtypes: object
    header: object
    pstart: int
    proc_byte: int
    params: dict
    problems: list


@dataclass
class _Layout:
    """Counts, rates and the frame range of the data section."""

    n_points: int = 0
    scale: float = -1.0
    is_float: bool = True
    rate: float = 0.0
    n_analog: int = 0
    per_frame: int = 0
    analog_rate: float = 0.0
    first: int = 1
    n_frames: int = 0


def _scalar(contents: C3DContents, key: str, default):
    arr = contents.get_numbers(key)
    if arr is None or np.size(arr) == 0:
        return default
    return float(np.ravel(arr)[0])


def _uscalar(contents: C3DContents, key: str, default):
    p = contents.get(key)
    if p is None or p.is_string:
        return default
    try:
        arr = p.uint16(contents.dtypes)
    except ValueError:
        return default
    return float(np.ravel(arr)[0]) if np.size(arr) else default


def _read_header_and_parameters(path: Path) -> _Raw:
    """The bytes, the header (through py-c3d) and every parameter; refuses what is not a C3D file."""
    c3d = _import_c3d()
    buf = _read_bytes(path)
    problems: list[str] = []
    digest = hashlib.sha256(path.read_bytes() if path.suffix.lower() == ".zip" else buf).hexdigest()
    if len(buf) == 0:
        _fail(path, "file", "is empty (0 bytes).", "Re-export the trial; the file holds no data.")
    if len(buf) < 512:
        _fail(path, "header", f"file is {len(buf)} bytes, shorter than one 512-byte header block.",
              "The file is truncated.")
    if buf[1] != 0x50:
        _fail(path, "header", f"byte 2 is {buf[1]}, not the C3D key 80.", "This is not a C3D file.")
    param_block = buf[0]
    pstart = (param_block - 1) * 512
    if param_block < 2 or pstart + 4 > len(buf):
        _fail(path, "header", f"parameter section pointer {param_block} lies outside the file.",
              "The file has no parameter section; it cannot be interpreted. Re-export it.")
    n_pblocks, proc_byte = buf[pstart + 2], buf[pstart + 3]
    if proc_byte not in PROCESSORS:
        _fail(path, "parameter section", f"processor byte is {proc_byte}, expected 84 (Intel), 85 (DEC) or 86 (SGI/MIPS).",
              "The parameter section is missing or corrupt.")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dtypes = c3d.c3d.DataTypes(proc_byte)
        header = c3d.c3d.Header(io.BytesIO(buf))
        if header.event_count > 18:
            # the header event block holds at most 18 events; py-c3d indexes past it (IndexError)
            problems.append(f"header event block: event count {header.event_count} exceeds the 18 the block holds; "
                            "header events ignored")
            header.event_count = 0
        try:
            header._processor_convert(dtypes, io.BytesIO(buf))
        except (IndexError, struct.error):  # a MIPS header is re-read big-endian, with its own event count
            problems.append(f"header event block unreadable (event count {header.event_count}, at most 18); "
                            "header events ignored")
            header.event_count = 0
            header.event_timings = np.zeros(0)
            header.event_disp_flags = np.zeros(0, dtype=bool)
            header.event_labels = np.empty(0, dtype=object)
    params = _parse_parameters(path, buf, pstart, n_pblocks, dtypes, c3d, problems, header.data_block)
    if "POINT" not in params and "ANALOG" not in params:
        # BTK reads such a file from its header (c3d.org phasespace_sample.c3d: parameter section empty)
        if (header.point_count > 0 and np.isfinite(header.frame_rate) and header.frame_rate > 0
                and header.data_block >= 2 and header.last_frame >= header.first_frame):
            problems.append(f"no POINT or ANALOG parameters: {header.point_count} points, "
                            f"{header.last_frame - header.first_frame + 1} frames at {header.frame_rate:g} Hz and "
                            f"scale {header.scale_factor:g} taken from the header; markers named M001..., "
                            "units assumed mm")
        else:
            _fail(path, "parameter section", "has neither a POINT nor an ANALOG group, and the header gives no "
                  f"usable point count / frame rate (points {header.point_count}, rate {header.frame_rate!r} Hz).",
                  "The file cannot be interpreted; re-export it.")

    return _Raw(path, buf, digest, c3d, dtypes, header, pstart, proc_byte, params, problems)


def _counts_and_rates(contents: C3DContents, raw: _Raw) -> _Layout:
    """Point and analog counts, the point scale (integer or float storage) and the rates."""
    path, header, buf, dtypes, problems = raw.path, raw.header, raw.buf, raw.dtypes, raw.problems
    n_points = int(_uscalar(contents, "POINT:USED", header.point_count))
    if n_points != header.point_count:
        problems.append(f"POINT:USED={n_points} but header says {header.point_count}; parameter used")
    scale = _scalar(contents, "POINT:SCALE", header.scale_factor)
    if (np.isfinite(header.scale_factor) and header.scale_factor != 0 and not np.isclose(scale, header.scale_factor, rtol=1e-6)
            and not (scale > 0 and header.scale_factor > 0)):
        problems.append(f"POINT:SCALE={scale:g} but header says {header.scale_factor:g}; parameter used")
    if scale == 0 or not np.isfinite(scale):
        scale = header.scale_factor if (header.scale_factor and np.isfinite(header.scale_factor)) else -1.0
        problems.append(f"POINT:SCALE is 0 or invalid; {scale:g} used")
    if (np.isfinite(header.scale_factor) and header.scale_factor != 0 and header.scale_factor != scale
            and (scale > 0) == (header.scale_factor > 0) and scale > 0):
        scale = _resolve_scale(buf, header, n_points, scale, dtypes, problems)
    is_float = scale < 0
    contents.storage = "float" if is_float else "integer"
    rate = _scalar(contents, "POINT:RATE", header.frame_rate)
    lo_hz, hi_hz = _RATE_RANGE_HZ
    if not (np.isfinite(rate) and lo_hz <= rate <= hi_hz):
        if np.isfinite(header.frame_rate) and lo_hz <= header.frame_rate <= hi_hz:
            problems.append(f"POINT:RATE is {rate:g} Hz, outside the plausible {lo_hz:g}-{hi_hz:g} Hz of motion "
                            f"capture; the header frame rate {header.frame_rate:g} Hz is used")
            rate = float(header.frame_rate)
        else:
            _fail(path, "POINT:RATE", f"is {rate:.6g} Hz (header: {header.frame_rate:.6g} Hz); expected a frame rate "
                  f"between {lo_hz:g} and {hi_hz:g} Hz.", "Set the frame rate in the capture software and re-export.")
    contents.point_rate_hz = rate

    n_analog = int(_uscalar(contents, "ANALOG:USED", 0 if header.analog_per_frame == 0 else
                           header.analog_count // max(header.analog_per_frame, 1)))
    analog_rate = _scalar(contents, "ANALOG:RATE", float("nan"))
    per_frame_header = header.analog_per_frame
    if not np.isfinite(analog_rate) or analog_rate <= 0 or analog_rate / rate > 1000 or analog_rate < rate * 0.999:
        found = analog_rate
        analog_rate = per_frame_header * rate
        if n_analog:
            problems.append(f"ANALOG:RATE {'missing' if not np.isfinite(found) else f'is {found:g} Hz'} (expected a "
                            f"whole multiple of the {rate:g} Hz frame rate); {analog_rate:g} Hz taken from the "
                            f"header ({per_frame_header} samples per frame)")
    per_frame = int(round(analog_rate / rate)) if n_analog else 0
    if n_analog and per_frame_header and per_frame != per_frame_header:
        # the header samples-per-frame describes the data layout on disk; trust it if it fits the file size
        problems.append(f"ANALOG:RATE/POINT:RATE = {analog_rate / rate:g} samples per frame, header says "
                        f"{per_frame_header}; header layout used")
        per_frame = per_frame_header
        analog_rate = per_frame * rate
    if n_analog and per_frame == 0:
        problems.append(f"ANALOG:USED={n_analog} but 0 analog samples per frame; analog data ignored")
        n_analog = 0
    if n_analog and header.analog_count and header.analog_count != n_analog * per_frame:
        problems.append(f"header analog count {header.analog_count} != ANALOG:USED {n_analog} x {per_frame} "
                        f"samples per frame; parameters used")
    contents.analog_rate_hz = analog_rate if n_analog else 0.0

    return _Layout(n_points=n_points, scale=scale, is_float=is_float, rate=rate, n_analog=n_analog,
                   per_frame=per_frame, analog_rate=analog_rate)


def _frame_range(contents: C3DContents, raw: _Raw, lay: _Layout) -> None:
    """First frame and frame count, by the same rules as py-c3d (TRIAL and POINT parameters)."""
    header, dtypes, problems = raw.header, raw.dtypes, raw.problems
    first = int(header.first_frame)
    last = int(header.last_frame)
    p = contents.get("TRIAL:ACTUAL_START_FIELD")
    if p is not None and not p.is_string and p.bytes_per_element == 2 and len(p.raw) >= 4:
        w = p.uint16(dtypes).ravel()
        first = int(w[0]) + int(w[1]) * 65536
    for key in ("TRIAL:ACTUAL_END_FIELD", "POINT:LONG_FRAMES", "POINT:FRAMES"):
        p = contents.get(key)
        if p is None or p.is_string:
            continue
        try:
            if key == "TRIAL:ACTUAL_END_FIELD" and p.bytes_per_element == 2 and len(p.raw) >= 4:
                w = p.uint16(dtypes).ravel()
                end_frame = int(w[0]) + int(w[1]) * 65536
            elif p.bytes_per_element == 4:
                v = float(np.ravel(p.numbers(dtypes))[0])
                if not (np.isfinite(v) and 0 <= v < 2**31):
                    raise ValueError(f"value {v!r}")
                end_frame = int(v)
            else:
                end_frame = int(np.ravel(p.uint16(dtypes))[0])
        except (ValueError, IndexError) as exc:
            problems.append(f"{key} cannot be decoded ({exc}; {p.bytes_per_element} bytes/element, dims "
                            f"{p.dimensions}); ignored")
            continue
        if key == "POINT:FRAMES":
            end_frame = first + end_frame - 1 if end_frame > 0 else last
        if end_frame >= last:
            last = end_frame
            break
    n_frames = max(last - first + 1, 0)
    contents.first_frame = first

    lay.first, lay.n_frames = first, n_frames


def _data_block(contents: C3DContents, raw: _Raw, lay: _Layout) -> np.ndarray:
    """The data section as one (frames, words) array of the file's storage type."""
    path, header, buf, dtypes, problems, c3d = raw.path, raw.header, raw.buf, raw.dtypes, raw.problems, raw.c3d
    pstart, n_points, n_analog, per_frame, is_float = raw.pstart, lay.n_points, lay.n_analog, lay.per_frame, lay.is_float
    n_frames = lay.n_frames
    data_start = _uscalar(contents, "POINT:DATA_START", header.data_block)
    if int(data_start) != header.data_block:
        problems.append(f"POINT:DATA_START={int(data_start)} but header says {header.data_block}; header used")
    offset = (header.data_block - 1) * 512
    word = 4 if is_float else 2
    if n_frames and (4 * n_points + n_analog * per_frame) and not (pstart < offset < len(buf)):
        alt = (int(data_start) - 1) * 512
        if int(data_start) != header.data_block and pstart < alt < len(buf):
            problems.append(f"header data block {header.data_block} lies outside the file ({len(buf)} bytes); "
                            f"POINT:DATA_START={int(data_start)} used")
            offset = alt
        else:
            _fail(path, "header", f"the data section starts at block {header.data_block} (byte {offset}), "
                  f"{'past the end of' if offset >= len(buf) else 'before the parameters of'} the file "
                  f"({len(buf)} bytes).", "The file is truncated or its header is corrupt; re-export it.")
    frame_words = 4 * n_points + n_analog * per_frame
    frame_bytes = frame_words * word
    available = max(len(buf) - offset, 0)
    if frame_bytes and n_frames * frame_bytes > available:
        fit = available // frame_bytes
        problems.append(f"file holds {fit} complete frames, parameters say {n_frames}; {fit} read")
        n_frames = fit
    elif frame_bytes:
        extra = available - n_frames * frame_bytes
        if extra >= 512:
            problems.append(f"{extra} bytes after the last data frame ignored")
    block = np.frombuffer(buf, dtype=np.uint8, count=n_frames * frame_bytes, offset=offset) if frame_bytes else \
        np.zeros(0, np.uint8)

    lay.n_frames = n_frames
    frame_words = 4 * n_points + n_analog * per_frame
    if is_float:
        if dtypes.is_dec:
            values = np.asarray(c3d.c3d.DEC_to_IEEE_BYTES(block.tobytes()), dtype=np.float32)
        else:
            values = block.view(dtypes.float32)
        return values.reshape(n_frames, frame_words) if frame_words else np.zeros((n_frames, 0))
    return block.view(dtypes.int16).reshape(n_frames, frame_words) if frame_words else np.zeros((n_frames, 0), np.int16)


def _decode_points(contents: C3DContents, raw: _Raw, lay: _Layout, values: np.ndarray):
    """Point coordinates (file units), residuals and the invalid mask (negative residual word, non-finite)."""
    problems, n_frames, n_points, scale = raw.problems, lay.n_frames, lay.n_points, lay.scale
    if lay.is_float:
        with np.errstate(invalid="ignore"):  # signalling NaNs of damaged float data stay NaN, silently
            pts = values[:, : 4 * n_points].reshape(n_frames, n_points, 4).astype(np.float64)
        word4 = pts[..., 3]
        with np.errstate(invalid="ignore"):
            invalid = ~(word4 >= 0) | ~np.all(np.isfinite(pts[..., :3]), axis=-1)
            in_range = (word4 >= 0) & (word4 < 65536)
        res_byte = np.where(in_range, np.floor(np.where(in_range, word4, 0)) % 256, np.nan)
        n_odd = int(np.count_nonzero((word4 >= 65536) & np.isfinite(word4)))
        if n_odd:
            problems.append(f"{n_odd} residual words out of range (e.g. {word4[word4 >= 65536].flat[0]:.3g}); "
                            "points kept valid with unknown residual")
        xyz = pts[..., :3]
        res_scale = abs(scale)
        contents.words.update(points=xyz, point_scale=1.0)
    else:
        raw_pts = values[:, : 4 * n_points].reshape(n_frames, n_points, 4)
        xyz = raw_pts[..., :3].astype(np.float64) * abs(scale)
        word4 = raw_pts[..., 3].astype(np.int32)
        invalid = word4 < 0
        res_byte = (word4 & 0xFF).astype(np.float64)
        res_scale = abs(scale)
        contents.words.update(points=raw_pts[..., :3], point_scale=abs(scale))
    contents.words.update(residuals=res_byte, residual_scale=res_scale)
    residual = res_byte * res_scale

    return xyz, residual, invalid


def _point_labels_and_outputs(contents: C3DContents, lay: _Layout, xyz, residual, invalid) -> None:
    """Labels and units of the points; markers in m (gaps NaN), model outputs (angles in rad) apart."""
    path, problems, n_points = contents.path, contents.problems, lay.n_points
    labels = contents.get_strings("POINT:LABELS", continued=True)
    if labels is None:
        labels = []
        if n_points:
            problems.append("POINT:LABELS missing; markers named M001, M002...")
    labels = [lab if lab else f"M{i + 1:03d}" for i, lab in enumerate(labels[:n_points])]
    labels += [f"M{i + 1:03d}" for i in range(len(labels), n_points)]
    unit_raw = (contents.get_strings("POINT:UNITS") or ["mm"])
    unit = (unit_raw[0] if unit_raw else "mm").strip().lower() or "mm"
    if unit not in _LENGTH_TO_M:
        # truncated unit strings occur (Peak Performance writes 'mete' for metres)
        for prefix, full in (("met", "m"), ("mil", "mm"), ("cen", "cm")):
            if unit.startswith(prefix):
                problems.append(f"POINT:UNITS {unit_raw[0]!r} read as {full!r}")
                unit = full
                break
    if unit not in _LENGTH_TO_M:
        _fail(path, "POINT:UNITS", f"expected a length unit such as 'mm' or 'm', got {unit_raw[0]!r}.",
              "Re-export the trial with POINT:UNITS set to mm or m.")
    contents.orig_point_unit = unit
    length = _LENGTH_TO_M[unit]
    contents.length_scale = length
    kinds = {}
    for kind in ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS"):
        names = contents.get_strings(f"POINT:{kind}") or []
        for nm in names:
            if nm:
                kinds.setdefault(nm, kind.lower())
    is_marker = np.array([kinds.get(lab, "markers") == "markers" for lab in labels], dtype=bool)
    # Exactly (0, 0, 0) with a valid residual is a gap written as zeros (Vicon Workstation, c3d.org
    # Vicon_analysis.c3d: 40 % of samples); no real marker sits exactly on the lab origin.
    zeros = ~invalid & np.all(xyz == 0.0, axis=-1)
    if zeros.any():
        problems.append(f"{int(zeros.sum())} point samples exactly at (0, 0, 0) with a valid residual: read as gaps")
        invalid = invalid | zeros
    xyz = np.where(invalid[..., None], np.nan, xyz)
    residual = np.where(invalid, np.nan, residual)
    contents.points = xyz[:, is_marker, :] * length
    contents.residuals = residual[:, is_marker] * length
    w = contents.words
    if "points" in w:
        w["points"] = np.where(invalid[:, is_marker, None], np.float32(np.nan),
                               np.asarray(w["points"])[:, is_marker, :]).astype(np.float32)
        w["residuals"] = np.where(invalid[:, is_marker], np.float32(np.nan),
                                  np.asarray(w["residuals"])[:, is_marker]).astype(np.float32)
    contents.point_labels = [lab for lab, m in zip(labels, is_marker) if m]
    contents.all_point_labels = list(labels)
    for kind in ("angles", "forces", "moments", "powers", "scalars", "reactions"):
        idx = [i for i, lab in enumerate(labels) if kinds.get(lab) == kind]
        if not idx:
            continue
        unit_key = {"angles": "ANGLE_UNITS", "forces": "FORCE_UNITS", "moments": "MOMENT_UNITS",
                    "powers": "POWER_UNITS", "scalars": "SCALAR_UNITS", "reactions": "FORCE_UNITS"}[kind]
        u = (contents.get_strings(f"POINT:{unit_key}") or [""])
        u = u[0].strip() if u else ""
        arr = xyz[:, idx, :]
        if kind == "angles":
            factor = _ANGLE_TO_RAD.get(u.lower() or "deg")
            if factor is None:
                problems.append(f"POINT:ANGLE_UNITS {u!r} unknown; angle outputs assumed in degrees")
                factor = np.pi / 180.0
            arr, u = arr * factor, "rad"
        contents.outputs[kind] = ([labels[i] for i in idx], arr, u or "unknown")



def _decode_analog(contents: C3DContents, raw: _Raw, lay: _Layout, values: np.ndarray) -> None:
    """Analog channels: ``(raw - OFFSET) * SCALE * GEN_SCALE``, labels and units as stored."""
    dtypes, problems, n_points, n_analog, n_frames = raw.dtypes, raw.problems, lay.n_points, lay.n_analog, lay.n_frames
    per_frame, is_float = lay.per_frame, lay.is_float
    if n_analog:
        araw = values[:, 4 * n_points:].reshape(n_frames * per_frame, n_analog)
        fmt = (contents.get_strings("ANALOG:FORMAT") or ["SIGNED"])
        unsigned = bool(fmt) and fmt[0].strip().upper() == "UNSIGNED"
        if not is_float and unsigned:
            araw = araw.view(dtypes.uint16)
        with np.errstate(invalid="ignore"):
            araw = araw.astype(np.float64, order="C")
        offsets = np.zeros(n_analog)
        p = contents.get("ANALOG:OFFSET")
        off_vals = []
        k = 1
        while p is not None:
            if not p.is_string:
                try:
                    off_vals.append(np.ravel(p.uint16(dtypes) if unsigned else p.numbers(dtypes)))
                except ValueError as exc:
                    problems.append(f"ANALOG:OFFSET{k if k > 1 else ''} cannot be decoded ({exc}); analog offsets "
                                    "unknown: the force plates are ignored")
                    contents.analog_scale_unknown = True
            k += 1
            p = contents.get(f"ANALOG:OFFSET{k}")
        if off_vals:
            ov = np.concatenate(off_vals)[:n_analog]
            offsets[: ov.size] = ov
        scales = np.ones(n_analog)
        sc_vals = []
        p = contents.get("ANALOG:SCALE")
        k = 1
        while p is not None:
            if not p.is_string:
                try:
                    sc_vals.append(np.ravel(p.numbers(dtypes)))
                except ValueError as exc:
                    problems.append(f"ANALOG:SCALE{k if k > 1 else ''} cannot be decoded ({exc}); analog values are "
                                    "stored unscaled (factor 1) and the force plates are ignored")
                    contents.analog_scale_unknown = True
            k += 1
            p = contents.get(f"ANALOG:SCALE{k}")
        if sc_vals:
            sv = np.concatenate(sc_vals)[:n_analog]
            scales[: sv.size] = sv
        gen = _scalar(contents, "ANALOG:GEN_SCALE", 1.0)
        if not np.isfinite(gen) or gen == 0:
            # the true factor is unknown (0.5 and 1 are both common): analog values are kept unscaled by it,
            # and force plates, whose newtons depend on it, are not computed
            problems.append(f"ANALOG:GEN_SCALE is {gen!r} (expected a non-zero factor, usually 1 or 0.5); it would "
                            f"{'zero' if gen == 0 else 'invalidate'} every analog channel: analog values are stored "
                            "without it (factor 1) and the force plates are ignored")
            gen = 1.0
            contents.analog_scale_unknown = True
        bad_sc = ~np.isfinite(scales)
        if np.any(bad_sc):
            problems.append(f"ANALOG:SCALE is not finite on {int(bad_sc.sum())} channel(s) "
                            f"({[alab for alab in range(n_analog) if bad_sc[alab]][:8]} 0-based); those channels "
                            "are NaN")
        if not unsigned:
            # An offset of -32768 in a SIGNED file is a wrapped +32768: the samples are offset-binary
            # (unsigned counts centred on 32768; 16bitanalog.c3d stores them as floats near 32767).
            # Integer samples of those channels are read as uint16 so that they keep their range.
            wrapped = offsets == -32768
            if np.any(wrapped):
                if not is_float:
                    u16 = values[:, 4 * n_points:].reshape(n_frames * per_frame, n_analog).view(dtypes.uint16)
                    araw[:, wrapped] = u16[:, wrapped].astype(np.float64)
                offsets[wrapped] = 32768.0
                problems.append(f"ANALOG:OFFSET -32768 on {int(wrapped.sum())} channel(s) of a SIGNED file: "
                                "read as offset-binary with offset +32768")
        contents.words.update(analog=araw.copy(), analog_offsets=offsets.copy(), analog_scales=scales.copy(),
                              analog_gen_scale=float(gen))
        araw -= offsets
        araw *= scales * gen
        contents.analog = araw
        alabels = contents.get_strings("ANALOG:LABELS", continued=True) or []
        alabels = [lab if lab else f"A{i + 1:03d}" for i, lab in enumerate(alabels[:n_analog])]
        alabels += [f"A{i + 1:03d}" for i in range(len(alabels), n_analog)]
        contents.analog_labels = alabels
        aunits = contents.get_strings("ANALOG:UNITS", continued=True) or []
        aunits = (aunits + [""] * n_analog)[:n_analog]
        contents.analog_units = aunits
    else:
        contents.analog = np.zeros((0, 0))



def _read_events(contents: C3DContents, header) -> list:
    """Events from the EVENT group, else from the header event block."""
    events = []
    times = contents.get_numbers("EVENT:TIMES")
    labels = contents.get_strings("EVENT:LABELS")
    contexts = contents.get_strings("EVENT:CONTEXTS") or []
    used = contents.get_numbers("EVENT:USED")
    if times is not None and labels:
        t = np.asarray(times, dtype=float)
        if t.ndim == 2 and t.shape[1] == 2:
            secs = t[:, 0] * 60.0 + t[:, 1]
        else:
            secs = np.ravel(t)
        n = int(np.ravel(used)[0]) if used is not None and np.size(used) else len(labels)
        n = min(n, len(labels), len(secs))
        for i in range(n):
            ctx = contexts[i] if i < len(contexts) else ""
            events.append((float(secs[i]), labels[i], ctx))
    else:
        try:
            for t, lab in header.events:
                events.append((float(t), str(lab).replace("\x00", "").strip(), ""))
        except (ValueError, TypeError, IndexError):
            contents.problems.append("header event block unreadable; ignored")
    bad = [e for e in events if not (np.isfinite(e[0]) and abs(e[0]) < 1e7)]
    if bad:
        contents.problems.append(f"{len(bad)} event(s) with a time that is not a finite number of seconds "
                                 f"(e.g. {bad[0][1]!r} at {bad[0][0]!r} s); ignored")
        events = [e for e in events if e not in bad]
    return events
