"""Read a C3D trial: :func:`read_trial` turns the file's contents into a :class:`~slippipe.trial.Trial`.

The file itself is decoded by :mod:`slippipe.io.c3d_format` (:func:`read_c3d`); this module
converts it to SI units and the standard lab frame (x forward, y up), computes the force plates
(types 1-4, baselines removed, impossible geometry refused) and reads the events and the subject.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from .c3d_format import PROCESSORS, C3DContents, read_c3d

__all__ = ["C3DContents", "read_c3d", "read_trial", "PROCESSORS", "words_to_si", "lab_points", "analog_from_words",
           "analog_si", "plate_from_recipe", "archive_words"]


# ---------------------------------------------------------------------------------------------------
# Trial assembly: SI units, standard lab frame, force plates
# ---------------------------------------------------------------------------------------------------

_ANALOG_UNIT_TO_SI = {
    "n": ("N", 1.0), "nmm": ("N*m", 1e-3), "n.mm": ("N*m", 1e-3), "n*mm": ("N*m", 1e-3), "n-mm": ("N*m", 1e-3),
    "nm": ("N*m", 1.0), "n.m": ("N*m", 1.0), "n*m": ("N*m", 1.0), "n-m": ("N*m", 1.0),
    "nt": ("N", 1.0), "ntmm": ("N*m", 1e-3), "ntm": ("N*m", 1.0),
    "v": ("V", 1.0), "mv": ("V", 1e-3), "uv": ("V", 1e-6), "µv": ("V", 1e-6),
    "mm": ("m", 1e-3), "m": ("m", 1.0), "deg": ("rad", np.pi / 180), "rad": ("rad", 1.0), "kn": ("N", 1e3),
}


def _moment_factor(unit: str, length_scale: float) -> float:
    """Factor from a moment channel's unit to N*m; unknown units assume N*(POINT:UNITS)."""
    u = unit.strip().lower().replace(" ", "")
    si = _ANALOG_UNIT_TO_SI.get(u)
    if si and si[0] == "N*m":
        return si[1]
    return length_scale


def _forceplate_geometry(contents: C3DContents, refused: list | None = None):
    """Per plate: (index, type, channel indices 0-based, PlateGeometry in C3D frame); problems noted.

    A plate whose corners cannot be a force plate (:func:`~slippipe.methods.forceplates.check_plate_geometry`)
    is left out, noted in ``contents.problems`` and appended to ``refused`` as a
    :class:`~slippipe.trial.RefusedPlate`.
    """
    from ..methods.forceplates import PlateGeometry, check_plate_geometry, plate_origin
    from ..trial import RefusedPlate

    used = contents.get_numbers("FORCE_PLATFORM:USED")
    n_used = int(np.ravel(used)[0]) if used is not None and np.size(used) and np.isfinite(np.ravel(used)[0]) else 0
    if n_used <= 0 or contents.analog_scale_unknown:
        return []
    types = contents.get_numbers("FORCE_PLATFORM:TYPE")
    corners = contents.get_numbers("FORCE_PLATFORM:CORNERS")
    origins = contents.get_numbers("FORCE_PLATFORM:ORIGIN")
    channel = contents.get_numbers("FORCE_PLATFORM:CHANNEL")
    cal = contents.get_numbers("FORCE_PLATFORM:CAL_MATRIX")
    if types is None or corners is None or channel is None:
        missing = [k for k, v in (("TYPE", types), ("CORNERS", corners), ("CHANNEL", channel)) if v is None]
        contents.problems.append(f"FORCE_PLATFORM:USED={n_used} but {', '.join(missing)} missing; plates ignored")
        return []
    with np.errstate(invalid="ignore"):
        bad = [k for k, v in (("TYPE", types), ("CORNERS", corners), ("ORIGIN", origins), ("CHANNEL", channel))
               if v is not None and not np.all(np.isfinite(v))]
    sizes = [k for k, v, m in (("CORNERS", corners, 12), ("ORIGIN", origins, 3)) if v is not None and np.size(v) % m]
    if bad or sizes or np.size(channel) == 0:
        contents.problems.append(f"FORCE_PLATFORM: {', '.join(bad + sizes) or 'CHANNEL'} "
                                 f"{'not finite' if bad else 'of the wrong size'} "
                                 f"(CORNERS needs 12 numbers per plate, ORIGIN 3); plates ignored")
        return []
    types = np.ravel(types).astype(int)
    corners = np.asarray(corners, dtype=float).reshape(-1, 4, 3)
    origins = np.zeros((n_used, 3)) if origins is None else np.asarray(origins, dtype=float).reshape(-1, 3)
    channel = np.asarray(channel, dtype=float)
    channel = channel.reshape(channel.shape[0], -1) if channel.ndim > 1 else channel.reshape(1, -1)
    plates = []
    n_analog = len(contents.analog_labels)
    cal_index = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no marker seen
        marker_centre = (np.nanmedian(contents.points.reshape(-1, 3), axis=0) if contents.points.size
                         else np.full(3, np.nan))
    for k in range(n_used):
        if k >= len(types) or k >= corners.shape[0] or k >= channel.shape[0]:
            contents.problems.append(f"FORCE_PLATFORM: plate {k + 1} lacks TYPE/CORNERS/CHANNEL entries; ignored")
            continue
        t = int(types[k])
        n_ch = 8 if t == 3 else 6
        idx = channel[k, :n_ch].astype(int) - 1
        if t not in (1, 2, 3, 4):
            contents.problems.append(f"FORCE_PLATFORM:TYPE {t} of plate {k + 1} not supported (1-4 are); ignored")
            continue
        if len(idx) < n_ch or np.any(idx < 0) or np.any(idx >= n_analog):
            contents.problems.append(f"FORCE_PLATFORM:CHANNEL of plate {k + 1} points outside the {n_analog} analog "
                                     "channels; plate ignored")
            continue
        origin_raw = origins[k] * contents.length_scale if k < origins.shape[0] else np.zeros(3)
        origin, flipped = plate_origin(origin_raw, t)
        if flipped:
            contents.problems.append(f"FORCE_PLATFORM:ORIGIN of plate {k + 1} has z > 0 (Vicon convention); negated "
                                     "as Visual3D does")
        cal_matrix = None
        if t == 4:
            if cal is None:
                contents.problems.append(f"plate {k + 1} is type 4 but FORCE_PLATFORM:CAL_MATRIX is missing; ignored")
                continue
            if np.size(cal) % 36 or not np.all(np.isfinite(cal)):
                contents.problems.append(f"FORCE_PLATFORM:CAL_MATRIX has {np.size(cal)} numbers (36 per type-4 "
                                         f"plate, all finite expected); plate {k + 1} ignored")
                continue
            cm = np.asarray(cal, dtype=float).reshape(-1, 6, 6)
            if cal_index >= cm.shape[0]:
                contents.problems.append(f"FORCE_PLATFORM:CAL_MATRIX has no entry for plate {k + 1}; ignored")
                continue
            # C3D stores CAL_MATRIX(6, 6, plates) column-major: numpy's reversed shape gives its transpose
            cal_matrix = cm[cal_index].T
            cal_index += 1
        corners_m = corners[k] * contents.length_scale
        reason = check_plate_geometry(corners_m, reference_m=marker_centre)
        if reason:
            contents.problems.append(f"plate {k + 1} refused: {reason}; kept in /raw/refused_forceplates, "
                                     "ignored by every stage and by the lab frame")
            if refused is not None:
                refused.append(RefusedPlate(f"fp{k + 1}", t, reason, corners_m, idx.copy()))
            continue
        geometry = PlateGeometry(t, corners_m, origin, cal_matrix)
        plates.append((k, t, idx, geometry))
    return plates


_EVENT_CODES = {"HS": "foot_strike", "FS": "foot_strike", "IC": "foot_strike", "ON": "foot_strike",
                "TO": "foot_off", "FO": "foot_off", "OFF": "foot_off"}


def _event_kind_side(label: str, context: str) -> tuple[str, str]:
    """Kind and side of a C3D event from its label and context.

    Vicon writes ``Foot Strike`` / ``Foot Off`` with context ``Left``/``Right``;
    other systems write codes such as ``LHS``, ``RTO``, ``LON``, ``ROFF`` in the
    label, or, with an empty label, in the context. A label that is not a known
    gait event is kept as it is.
    """
    lab, ctx = label.strip(), context.strip()
    side = {"left": "left", "right": "right"}.get(ctx.lower(), "")
    kind = {"foot strike": "foot_strike", "foot off": "foot_off"}.get(lab.lower())
    if kind is not None:
        return kind, side
    code = lab if lab else ctx
    m = re.fullmatch(r"([LR])[._ ]?(HS|FS|IC|ON|TO|FO|OFF)", code.upper())
    if m and (not side or side == {"L": "left", "R": "right"}[m.group(1)]):
        return _EVENT_CODES[m.group(2)], {"L": "left", "R": "right"}[m.group(1)]
    if not lab and ctx and not side and ctx.lower() != "general":
        return ctx, ""
    return lab, side


def read_trial(path: str | os.PathLike, *, fz_min_n: float = 20.0, trial_id: str | None = None,
               plates: bool = True):
    """Read a C3D file as a :class:`~slippipe.trial.Trial` in SI units and the standard lab frame.

    Parameters
    ----------
    path : str or os.PathLike
        C3D file (or a ``.c3d.zip`` holding one).
    fz_min_n : float, default 20.0
        COP is NaN where the vertical plate force is below this, N.
    trial_id : str, optional
        Identity; default from the file name (BIDS entities or the stem).
    plates : bool, default True
        False skips the analog channels and the force plates (a quick look at the markers: the plates'
        geometry still orients the lab frame, so the points are the same).

    Returns
    -------
    Trial
        Points in m, lab frame (x forward, y up, z = x × y); analog channels
        in SI where the unit is known (as read: no baseline removed); force
        plates (GRF on the subject, moment about the plate centre, COP) in
        the lab frame on the analog time base, each with its unloaded
        baseline removed (``ForcePlate.zero_offset_n``); plates of
        impossible geometry in ``refused_plates`` only; the C3D's events;
        subject mass and height when stored.

    Raises
    ------
    InputFileError
        If the file cannot be read (see :func:`read_c3d`).
    """
    from ..methods.forceplates import plate_axes
    from ..methods.labframe import detect_lab_frame
    from ..trial import Trial
    from .paths import parse_trial_path

    path = Path(path)
    c = read_c3d(path)
    tid = trial_id or parse_trial_path(path).trial_id
    refused: list = []
    geoms = _forceplate_geometry(c, refused) if c.analog.size else []
    plate_down = [plate_axes(g.corners)[0][:, 2] for _, _, _, g in geoms]
    screen = (c.get_strings("POINT:Y_SCREEN") or [None])[0]
    lab = detect_lab_frame(c.points, plate_down=plate_down, screen_up=screen)
    R = lab.rotation
    problems = list(c.problems) + lab.notes
    points = _points_stream(c, R)
    analog, fps = None, []
    if c.analog.size and plates:
        analog = _analog_stream(c)
        guard = max(1, int(round(_ZERO_GUARD_S * c.analog_rate_hz)))
        fps = [_force_plate(c, k, t, idx, g, R, fz_min_n, guard, problems) for k, t, idx, g in geoms]
    archive = archive_words(c, points.channels["xyz"].data, None if analog is None else analog.channels["data"].data)
    provenance = {
        "source_file": str(path),
        "processor": c.processor,
        "storage": c.storage,
        "first_frame": c.first_frame,
        "sha256": c.sha256,
        "problems": problems,
        "lab_frame": {"vertical_axis": lab.vertical_axis, "forward_axis": lab.forward_axis,
                      "vertical_source": lab.vertical_source, "forward_source": lab.forward_source,
                      "travel_m": lab.travel_m, "heading_deviation_rad": lab.heading_deviation_rad},
        "manufacturer": " ".join((c.get_strings("MANUFACTURER:COMPANY") or []) +
                                 (c.get_strings("MANUFACTURER:SOFTWARE") or [])).strip(),
    }
    return Trial(tid, points, analog, tuple(fps), _events(c), _subject(c), R, provenance, tuple(refused), archive)


# ---------------------------------------------------------------------------------------------------
# The C3D's words and the SI values derived from them: one expression for the reader and the trial file
# ---------------------------------------------------------------------------------------------------

def words_to_si(words, word_scale: float, to_si: float) -> np.ndarray:
    """SI values of stored point words: ``float64(words) * word_scale * to_si``, in that order.

    The reader's own expression (``slippipe.io.c3d_format``: integer words times abs(POINT:SCALE),
    then POINT:UNITS to m), so the result is the reader's float64 bit for bit; NaN words stay NaN.

    Parameters
    ----------
    words : ndarray
        float32 words in the file's units before POINT:SCALE (``/raw/points/xyz`` in the C3D frame, or
        ``/raw/points/residual``); NaN where invalid.
    word_scale : float
        abs(POINT:SCALE) for integer C3Ds (and for residuals), 1.0 for float point words.
    to_si : float
        POINT:UNITS to m (0.001 for mm).

    Returns
    -------
    ndarray, float64
    """
    x = np.asarray(words).astype(np.float64)
    if word_scale != 1.0:
        x = x * word_scale
    return x * to_si


def lab_points(points: np.ndarray, R: np.ndarray, n_frames: int) -> np.ndarray:
    """Markers (frames, markers, 3) rotated from the C3D frame into the lab frame: ``x_lab = R @ x_c3d``."""
    return np.einsum("ij,fmj->fmi", R, points) if points.size else points.reshape(n_frames, 0, 3)


def analog_from_words(words, offsets, scales, gen_scale: float) -> np.ndarray:
    """``(float64(words) - OFFSET) * (SCALE * GEN_SCALE)``: the reader's analog values (C3D units) bit for bit."""
    a = np.asarray(words).astype(np.float64, order="C")
    a -= np.asarray(offsets, dtype=np.float64)
    a *= np.asarray(scales, dtype=np.float64) * np.float64(gen_scale)
    return a


def analog_si(analog: np.ndarray, to_si) -> np.ndarray:
    """The analog channels in SI where the unit is known (``to_si`` per channel), float32."""
    return (analog * np.asarray(to_si, dtype=np.float64)).astype(np.float32)


def _analog_si_factors(units) -> tuple[list, np.ndarray]:
    """SI unit and factor per analog channel (as read, factor 1, where the unit is not known)."""
    units_si, factors = [], np.ones(len(units))
    for i, u in enumerate(units):
        si = _ANALOG_UNIT_TO_SI.get(u.strip().lower().replace(" ", ""))
        if si:
            units_si.append(si[0])
            factors[i] = si[1]
        else:
            units_si.append(u.strip() or "unknown")
    return units_si, factors


def _bits_equal(a, b) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a.view(np.uint8), b.view(np.uint8))


def _compact_words(words: np.ndarray) -> np.ndarray:
    """The analog words in the smallest of int16, uint16, float32 that holds every one exactly (else float64)."""
    for dt in (np.int16, np.uint16, np.float32):
        with np.errstate(invalid="ignore", over="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            c = words.astype(dt)
        if _bits_equal(c.astype(np.float64), words):
            return c
    return words


def archive_words(c: C3DContents, xyz_lab: np.ndarray, analog_data: np.ndarray | None) -> dict:
    """The C3D's words that give the trial's points and analog channels back bit for bit (:attr:`Trial.archive`).

    ``points`` (float32 words, C3D frame, file units before POINT:SCALE; residual bytes; their scales and
    POINT:UNITS) when :func:`words_to_si` of them is the reader's float64; ``analog`` (the samples as
    int16, uint16 or float32, OFFSET, SCALE, GEN_SCALE, the SI factors) when :func:`analog_from_words` of
    them is. ``for`` holds the arrays they stand for (the trial file uses the words only for those).
    """
    w, out = c.words, {}
    if "points" in w and _bits_equal(words_to_si(w["points"], w["point_scale"], c.length_scale), c.points) and \
            _bits_equal(words_to_si(w["residuals"], w["residual_scale"], c.length_scale), c.residuals):
        out["points"] = {"xyz": w["points"], "xyz_scale": float(w["point_scale"]), "residual": w["residuals"],
                         "residual_scale": float(w["residual_scale"]), "unit": c.orig_point_unit,
                         "to_si": float(c.length_scale), "for": xyz_lab}
    if analog_data is not None and "analog" in w:
        words = _compact_words(w["analog"])
        if _bits_equal(analog_from_words(words, w["analog_offsets"], w["analog_scales"], w["analog_gen_scale"]),
                       c.analog):
            out["analog"] = {"words": words, "offset": w["analog_offsets"], "scale": w["analog_scales"],
                             "gen_scale": float(w["analog_gen_scale"]),
                             "to_si": _analog_si_factors(c.analog_units)[1], "for": analog_data}
    return out


def _points_stream(c: C3DContents, R: np.ndarray):
    """Markers rotated into the lab frame (m), residuals, and the C3D's model outputs (not rotated)."""
    from ..trial import Channel, Stream

    xyz = lab_points(c.points, R, c.n_frames)
    p_channels = {
        "xyz": Channel(xyz, "m", "lab", ("x", "y", "z"), {"labels": list(c.point_labels), "orig_unit": c.orig_point_unit}),
        "residual": Channel(c.residuals, "m", None, (), {"labels": list(c.point_labels)}),
    }
    for kind, (labels, arr, unit) in c.outputs.items():
        # model outputs (angles, moments...) are in the model's anatomical frames, not rotated
        p_channels[kind] = Channel(arr, unit, "c3d_model", ("x", "y", "z"), {"labels": list(labels)})
    return Stream(c.point_time, p_channels, c.point_rate_hz,
                  {"labels": list(c.point_labels), "first_frame": c.first_frame, "clock": "mocap"})


def _analog_stream(c: C3DContents):
    """Analog channels in SI where the unit is known (as read otherwise), float32, on the analog clock."""
    from ..trial import Channel, Stream

    units_si, factors = _analog_si_factors(c.analog_units)
    # float32, as the analog data always were: a scaled integer sample is not always float32-exact (38 of
    # the 61 public files with analog data). The trial file stores the C3D's words instead (archive_words),
    # from which analog_from_words and analog_si give these values back bit for bit.
    return Stream(c.analog_time, {"data": Channel(analog_si(c.analog, factors), "mixed", None, (),
                                                  {"labels": list(c.analog_labels), "units": units_si,
                                                   "orig_units": list(c.analog_units)})},
                  c.analog_rate_hz, {"labels": list(c.analog_labels), "units": units_si,
                                     "first_frame": c.first_frame, "clock": "mocap"})


def _force_plate(c: C3DContents, k: int, t: int, idx, g, R: np.ndarray, fz_min_n: float, guard: int,
                 problems: list):
    """One plate: its wrench with the unloaded baseline removed, its COP, all in the lab frame."""
    from ..methods.forceplates import PlateGeometry, plate_axes

    # the geometry as plate_from_recipe rebuilds it from the trial file (C-ordered corners and origin; the
    # type-4 matrix Fortran-ordered, the transpose of the C3D's column-major words, as read), so that the
    # plate rebuilt on read is this one bit for bit
    g = PlateGeometry(t, np.ascontiguousarray(g.corners, dtype=float), np.ascontiguousarray(g.origin, dtype=float),
                      None if g.cal_matrix is None else np.asfortranarray(g.cal_matrix, dtype=float))
    ch = c.analog[:, idx]
    if t == 1:
        factor = c.length_scale
    else:
        factor = _moment_factor(c.analog_units[idx[3]], c.length_scale) if t in (2, 4) else 1.0
    wrench = _plate_wrench(ch, g, factor, guard, fz_min_n)
    if t in (2, 4):
        rot_p, _ = plate_axes(g.corners)
        factor2 = _check_moment_unit(c, k, ch, g, factor, wrench[3], rot_p, fz_min_n, c.analog_units[idx[3]],
                                     guard)
        if factor2 != factor:
            factor = factor2
            wrench = _plate_wrench(ch, g, factor, guard, fz_min_n)
    recipe = {"channels": np.asarray(idx, dtype=np.int64), "geometry": g, "moment_to_n_m": float(factor),
              "zero_guard_samples": int(guard)}
    fp = _plate_in_lab(f"fp{k + 1}", g, R, fz_min_n, wrench, recipe)
    zero = wrench[2]
    rot_p, _ = plate_axes(g.corners)
    if rot_p[:, 2] @ (R.T @ np.array([0.0, 1.0, 0.0])) > 0:
        problems.append(f"plate {k + 1}: CORNERS order gives an upward z axis; forces may have flipped signs")
    fy = fp.force[:, 1]
    if np.nanmin(fy) < -max(2 * fz_min_n, 0.5 * np.nanmax(fy)):
        problems.append(f"plate {k + 1}: vertical force reaches {np.nanmin(fy):.0f} N downward "
                        f"(up to {np.nanmax(fy):.0f} N upward); check its channel polarity or CORNERS")
    zero_lab = fp.zero_offset_n
    if not zero.found:
        problems.append(f"plate {k + 1}: {zero.message}")
    elif np.linalg.norm(zero.force_n) > _ZERO_REPORT_N or np.linalg.norm(zero.moment_n_m) > _ZERO_REPORT_N_M:
        problems.append(f"plate {k + 1}: unloaded baseline of {np.linalg.norm(zero.force_n):.1f} N removed "
                        f"(lab x, y, z {zero_lab[0]:.1f}, {zero_lab[1]:.1f}, {zero_lab[2]:.1f} N; moment "
                        f"{np.linalg.norm(zero.moment_n_m):.2f} N*m), from {zero.n_unloaded} unloaded samples")
    return fp


def _plate_wrench(ch, g, factor: float, guard: int, fz_min_n: float):
    """Plate-axes force and moment with the baseline removed, the baseline, and the COP and free moment."""
    from ..methods.forceplates import compute_cop

    force_p, moment_p, zero = _zeroed_wrench(ch, g, factor, guard)
    cop_p, tz = compute_cop(force_p, moment_p, fz_min_n=fz_min_n)
    return force_p, moment_p, zero, cop_p, tz


def _plate_in_lab(name: str, g, R: np.ndarray, fz_min_n: float, wrench, recipe: dict):
    """The :class:`~slippipe.trial.ForcePlate` in the lab frame from its plate-axes wrench (:func:`_plate_wrench`)."""
    from ..methods.forceplates import plate_axes
    from ..trial import ForcePlate

    force_p, moment_p, zero, cop_p, tz = wrench
    rot_p, centre = plate_axes(g.corners)
    R_pl = R @ rot_p
    centre_lab = R @ centre
    # Plate channels hold the reaction on the subject in plate axes (Fz < 0 while loaded, z down),
    # as every vendor of the public set writes them; see docs/hdf5.md.
    with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf samples of damaged channels stay so
        force = force_p @ R_pl.T
        moment = moment_p @ R_pl.T
    cop = cop_p @ R_pl.T + centre_lab
    corners_lab = g.corners @ R.T
    recipe = dict(recipe, arrays=(force, moment, cop, tz))
    return ForcePlate(name, g.plate_type, force, moment, cop, tz, corners_lab, centre_lab, fz_min_n,
                      R_pl @ zero.force_n, R_pl @ zero.moment_n_m, zero.n_unloaded,
                      zero.method if zero.found else zero.message, recipe)


def plate_from_recipe(name: str, analog: np.ndarray, plate_type: int, channels, corners, origin, cal_matrix,
                      moment_to_n_m: float, zero_guard_samples: int, fz_min_n: float, R: np.ndarray):
    """A force plate rebuilt from the analog channels, as :func:`read_trial` computed it (bit for bit).

    Parameters
    ----------
    name : str
        ``"fp1"`` ...
    analog : ndarray, shape (n_samples, n_channels)
        ``(words - OFFSET) * SCALE * GEN_SCALE`` in the C3D's units (:func:`analog_from_words`).
    plate_type : int
        FORCE_PLATFORM:TYPE.
    channels : array of int
        The plate's 0-based analog columns.
    corners, origin, cal_matrix : ndarray
        Geometry in the C3D frame, m (``cal_matrix`` None except for type 4).
    moment_to_n_m : float
        The moment channels' factor to N*m that the reader chose.
    zero_guard_samples : int
        Samples next to loaded ones left out of the baseline.
    fz_min_n : float
        COP threshold, N.
    R : ndarray, shape (3, 3)
        ``lab_rotation``.

    Returns
    -------
    ForcePlate
    """
    from ..methods.forceplates import PlateGeometry

    g = PlateGeometry(int(plate_type), np.ascontiguousarray(corners, dtype=float),
                      np.ascontiguousarray(origin, dtype=float),
                      None if cal_matrix is None else np.asfortranarray(cal_matrix, dtype=float))
    idx = np.asarray(channels, dtype=np.int64)
    wrench = _plate_wrench(analog[:, idx], g, float(moment_to_n_m), int(zero_guard_samples), float(fz_min_n))
    return _plate_in_lab(name, g, np.asarray(R, dtype=float), float(fz_min_n), wrench,
                         {"channels": idx, "geometry": g, "moment_to_n_m": float(moment_to_n_m),
                          "zero_guard_samples": int(zero_guard_samples)})


def _events(c: C3DContents) -> tuple:
    """The C3D's events (foot strike and off where the label or context says so), in time order."""
    from ..trial import Event

    events = [Event(t_s, *_event_kind_side(label, ctx), "c3d") for t_s, label, ctx in c.events]
    events.sort(key=lambda e: e.time)
    return tuple(events)


def _subject(c: C3DContents):
    """The subject's mass (kg), height (m; mm and cm recognised) and name as the C3D stores them."""
    from ..trial import Subject

    mass = _first_number(c, ("PROCESSING:BODYMASS", "PROCESSING:MASS", "SUBJECTS:MASS", "SUBJECT:WEIGHT",
                             "SUBJECT:MASS"))
    height = _first_number(c, ("PROCESSING:HEIGHT", "SUBJECTS:HEIGHT", "SUBJECT:HEIGHT"))
    if np.isfinite(height) and height > 300.0:  # Vicon stores height in mm
        height = height / 1000.0
    elif np.isfinite(height) and height > 3.0:  # BTS and Biogesta store it in cm
        height = height / 100.0
    names = c.get_strings("SUBJECTS:NAMES") or []
    return Subject(mass if np.isfinite(mass) and mass > 0 else float("nan"),
                   height if np.isfinite(height) and height > 0 else float("nan"),
                   names[0] if names else "")


#: Samples this long (s) next to a loaded sample are not used for the plate's baseline.
_ZERO_GUARD_S = 0.005
#: A removed baseline larger than this (N, or N*m for the moment) is a problem line.
_ZERO_REPORT_N = 5.0
_ZERO_REPORT_N_M = 5.0


def _zeroed_wrench(ch, g, factor, guard):
    """The plate's force and moment (plate axes) with its unloaded baseline removed, and the baseline.

    Every use of a plate's data goes through here (via :func:`read_trial`): contacts, COP, GRF,
    sync and kinetics all see the corrected wrench. The analog channels are not changed.
    """
    from ..methods.forceplates import compute_plate_wrench, estimate_zero_offset, remove_zero_offset

    force_p, moment_p = compute_plate_wrench(ch, g, moment_to_nm=factor)
    zero = estimate_zero_offset(force_p, moment_p, guard=guard)
    force_p, moment_p = remove_zero_offset(force_p, moment_p, zero)
    return force_p, moment_p, zero


def _inside_fraction(cop_p: np.ndarray, corners_plate: np.ndarray) -> float:
    ok = np.isfinite(cop_p[:, 0])
    if not ok.any():
        return float("nan")
    lo = corners_plate.min(axis=0)[:2] - 0.01
    hi = corners_plate.max(axis=0)[:2] + 0.01
    xy = cop_p[ok, :2]
    return float(np.mean(np.all((xy >= lo) & (xy <= hi), axis=1)))


def _check_moment_unit(c, k, ch, g, factor, cop_p, rot_p, fz_min_n, unit, guard=1) -> float:
    """Keep the moment unit if the COP lies on the plate; otherwise try N*m / N*mm / N*um and report.

    ``ANALOG:UNITS`` of moment channels is missing ('V') in old Vicon files and wrong in some ('Nm' on
    values in N*mm, c3d.org Vicon_analysis.c3d); the COP must lie on the plate, which decides.
    """
    from ..methods.forceplates import compute_cop

    corners_plate = (g.corners - g.corners.mean(axis=0)) @ rot_p
    frac = _inside_fraction(cop_p, corners_plate)
    if not np.isfinite(frac) or frac >= 0.9:
        return factor
    best, best_frac = factor, frac
    for cand in (1.0, 1e-3, 1e-6):
        if cand == factor:
            continue
        f2, m2, _ = _zeroed_wrench(ch, g, cand, guard)
        cp, _ = compute_cop(f2, m2, fz_min_n=fz_min_n)
        fr = _inside_fraction(cp, corners_plate)
        if fr > best_frac + 0.2:
            best, best_frac = cand, fr
    if best != factor:
        c.problems.append(f"plate {k + 1}: moment channels labelled {unit!r} put the COP off the plate "
                          f"({100 * frac:.0f} % on it); read as {best:g} N*m per unit ({100 * best_frac:.0f} % on it)")
    else:
        c.problems.append(f"plate {k + 1}: only {100 * frac:.0f} % of loaded COP samples lie on the plate; "
                          "check FORCE_PLATFORM:CORNERS/ORIGIN")
    return best


def _first_number(c: C3DContents, keys) -> float:
    for key in keys:
        arr = c.get_numbers(key)
        if arr is not None and np.size(arr):
            v = float(np.ravel(arr)[0])
            if np.isfinite(v) and v != 0:
                return v
    return float("nan")
