"""``slippipe export --to c3d``: a copy of the trial's C3D with slippipe's results, for Nexus, Mokka, Visual3D.

The copy (``<trial_id>_slippipe.c3d``) is written with py-c3d's writer and holds:

* the C3D's own points and analog channels, **bit for bit** (their stored numbers are copied,
  not re-scaled; checked by reading both files back with py-c3d and ezc3d);
* the ``EVENT`` group: slippipe's gait events (``/steps``' chosen strikes and offs as
  ``Foot Strike`` / ``Foot Off`` with the context ``Left`` / ``Right``, icon ids 1 and 2 as Nexus
  writes them) and the slips (``Slip Start`` / ``Slip End``, general events: icon id 0, with the
  slipping foot's context); the file's own events move to the group ``EVENT_ORIGINAL``;
* angle points (``POINT:ANGLES``, degrees in x, y = z = 0): ``L/RHipFlexion``, ``L/RKneeFlexion``,
  ``L/RAnkleFlexion`` (``/kinematics/flexion``) and ``q1``..``q7`` (``/coordinates/q``);
* the joint centres as virtual markers (``SLP_<name>``: ``SLP_left_hip``...), in the C3D's
  frame and point unit;
* each foot's GRF in % of body weight (``/subject`` mass x 9.80665) at the point rate (the mean
  over the frame period centred on each frame, as Nexus averages the analog samples), in the
  C3D's frame, as Nexus writes ``LNormalisedGRF`` / ``RNormalisedGRF`` (``POINT:FORCES``); a label
  the file already has gets the suffix ``_slp`` (the originals are never touched);
* the points' labels and descriptions past the 255th (``LABELS2``, ``DESCRIPTIONS2``...) kept, so
  a file of more than 255 points (a full-body Plug-in Gait model) keeps every label on its point.

Added points are valid (residual 0) where finite and invalid (residual -1) elsewhere. Non-Intel
files (DEC, MIPS) are refused: py-c3d writes Intel only, and their stored numbers would change.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ._common import ExportResult, TrialReader

__all__ = ["export_c3d", "find_source_c3d", "STANDARD_GRAVITY"]

STANDARD_GRAVITY = 9.80665
_LENGTH = {"mm": 1000.0, "cm": 100.0, "m": 1.0}


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def find_source_c3d(reader: TrialReader) -> Path:
    """The C3D file a trial was ingested from (``source_files``), checked by its SHA-256.

    Relative paths are tried from the working folder and from each folder above the trial file.

    Raises
    ------
    InputFileError
        If the file is not found or its content changed since ingest.
    """
    import json

    sources = reader.root.get("source_files") or []
    if isinstance(sources, str):
        sources = json.loads(sources)
    src = next((s for s in sources if isinstance(s, dict) and s.get("kind") == "c3d"), None)
    if src is None:
        raise InputFileError(reader.path, "source_files", "names no C3D file.")
    rel = Path(src["path"])
    for base in (Path.cwd(), *reader.path.resolve().parents):
        cand = rel if rel.is_absolute() else base / rel
        if cand.is_file():
            if src.get("sha256") and _sha256(cand) != src["sha256"]:
                raise InputFileError(cand, "sha256", "differs from the file that was ingested.",
                                     "Re-ingest the trial (`slippipe ingest --force`).")
            return cand
    raise InputFileError(reader.path, "source_files", f"the C3D file {rel} was not found.",
                         "Run the export from the folder you ingested from.")


def _writer_class():
    import c3d

    class _CopyWriter(c3d.Writer):
        """py-c3d's writer, writing the stored numbers of the frames it is given as they are.

        Frames are ``(points, analog)``: points scaled as py-c3d reads them (x, y, z, residual,
        camera bits), analog **unscaled** (``analog_transform=False``). Integer storage is rounded,
        not truncated, so a copied point is the same integer it was read from.
        """

        def _write_frames(self, handle):
            is_float = self.point_scale < 0
            dtype = self._dtypes.float32 if is_float else self._dtypes.int16
            scale = 1.0 if is_float else abs(self.point_scale)
            mag = abs(self.point_scale)
            for points, analog in self._frames:
                raw = np.zeros((len(points), 4), dtype)
                valid = points[:, 3] >= 0.0
                xyz = points[valid, :3] / scale
                raw[valid, :3] = xyz if is_float else np.rint(xyz)
                raw[~valid, 3] = -1
                raw[valid, 3] = np.bitwise_or(np.rint(points[valid, 3] / mag).astype(np.uint8),
                                              points[valid, 4].astype(np.uint16) << 8, dtype=np.uint16)
                a = analog.T if is_float else np.rint(analog.T)
                handle.write(raw.tobytes())
                handle.write(np.ascontiguousarray(a).astype(dtype).tobytes())
            self._pad_block(handle)

    return _CopyWriter


def _point_labels(point_group, n_points: int) -> list[str]:
    """The labels of the file's `n_points` points: ``POINT:LABELS``, ``LABELS2``...; unnamed ones ``POINT<k>``."""
    labels = _get_str_array(point_group, "LABELS")[:n_points]
    return labels + [f"POINT{k + 1}" for k in range(len(labels), n_points)]


def _point_unit_scale(reader) -> float:
    p = reader.get("POINT:UNITS")
    unit = (p.string_value.strip().lower() if p is not None else "mm") or "mm"
    return _LENGTH.get(unit, 1000.0)


def _get_str_array(group, name: str) -> list[str]:
    """A string-array parameter with its continuations NAME2, NAME3... (C3D's 255-entry limit; py-c3d's
    ``point_labels`` reads ``LABELS`` only, so a file with more than 255 points has ``LABELS2``)."""
    out: list[str] = []
    for k in range(1, 100):
        p = group.get(name if k == 1 else f"{name}{k}")
        if p is None:
            break
        out += [str(x).strip() for x in p.string_array]
    return out


def _put_str_array(group, name: str, values: list[str], desc: str) -> None:
    """A string-array parameter, split into NAME, NAME2, NAME3... of <= 255 entries (C3D's limit)."""
    for k in range(2, 100):
        if f"{name}{k}" in group.param_keys():
            group.remove_param(f"{name}{k}")
    if name in group.param_keys():
        group.remove_param(name)
    width = max([len(v) for v in values] + [1])
    for k in range(0, max(len(values), 1), 255):
        chunk = values[k:k + 255]
        key = name if k == 0 else f"{name}{k // 255 + 1}"
        group.add_str(key, desc, "".join(v.ljust(width) for v in chunk), width, len(chunk))


def _event_rows(reader: TrialReader) -> list[tuple[str, str, float, int, str]]:
    """(label, context, time s, icon id, description) of every event written."""
    rows = []
    steps = reader.table("steps") if reader.has("steps") else None
    if steps is not None:
        for _, s in steps.iterrows():
            ctx = str(s["side"]).capitalize()
            if np.isfinite(s["strike_time"]):
                rows.append(("Foot Strike", ctx, float(s["strike_time"]), 1, f"slippipe ({s.get('strike_source', '')})"))
            if np.isfinite(s.get("off_time", np.nan)):
                rows.append(("Foot Off", ctx, float(s["off_time"]), 2, f"slippipe ({s.get('off_source', '')})"))
            if bool(s.get("slip", False)):
                for label, key in (("Slip Start", "slip_start_time"), ("Slip End", "slip_end_time")):
                    if np.isfinite(s.get(key, np.nan)):
                        rows.append((label, ctx, float(s[key]), 0, "slippipe slip (general event)"))
    return sorted(rows, key=lambda r: r[2])


def _write_events(writer, reader: TrialReader, subject: str) -> int:
    if writer.get("EVENT") is not None:
        if writer.get("EVENT_ORIGINAL") is not None:
            writer.remove_group("EVENT_ORIGINAL")
        writer.rename_group("EVENT", "EVENT_ORIGINAL")
    rows = _event_rows(reader)
    g = writer.add_group(writer.numeric_key_next, "EVENT", "gait events detected by slippipe")
    n = len(rows)
    g.add("USED", "number of events", 2, "<H", n)
    _put_str_array(g, "LABELS", [r[0] for r in rows], "event labels")
    _put_str_array(g, "CONTEXTS", [r[1] for r in rows], "event contexts")
    _put_str_array(g, "DESCRIPTIONS", [r[4] for r in rows], "event descriptions")
    _put_str_array(g, "SUBJECTS", [subject] * n, "event subjects")
    times = np.zeros((n, 2), np.float32)
    times[:, 1] = [r[2] for r in rows]                     # (minutes, seconds): Vicon's clock, frame 1 = 0 s
    g.add_param("TIMES", desc="event times (minutes, seconds)", bytes_per_element=4,
                bytes=times.tobytes(), dimensions=[2, n])
    g.add_param("ICON_IDS", desc="event icons (0 general, 1 strike, 2 off)", bytes_per_element=2,
                bytes=np.array([r[3] for r in rows], np.int16).tobytes(), dimensions=[n])
    g.add_param("GENERIC_FLAGS", desc="generic event flags", bytes_per_element=2,
                bytes=np.array([1 if r[3] == 0 else 0 for r in rows], np.int16).tobytes(), dimensions=[n])
    return n


def _added_points(reader: TrialReader, ptime: np.ndarray, rot: np.ndarray, length: float) -> list:
    """(label, kind, values (n_frames, 3), description) of every point added; kind angle/marker/force."""
    out = []

    def on_frames(time, values):
        return np.stack([np.interp(ptime, time, values[:, k], left=np.nan, right=np.nan)
                         for k in range(values.shape[1])], axis=1)

    if reader.has("kinematics/flexion"):
        kin = reader.group("kinematics")
        for side, p in (("left", "L"), ("right", "R")):
            for joint, name in (("hip", "Hip"), ("knee", "Knee"), ("ankle", "Ankle")):
                key = f"{side}_{joint}"
                if key in kin["flexion"].items:
                    v = np.degrees(kin["flexion"][key].data)[:, None]
                    v = np.concatenate([v, np.zeros_like(v), np.zeros_like(v)], axis=1)
                    out.append((f"{p}{name}Flexion", "angle", on_frames(kin["time"].data, v),
                                f"slippipe {joint} flexion (deg, sagittal)"))
        jc = kin.items.get("joint_centres") or kin.items.get("points")
        for name, ch in (jc.items.items() if jc is not None else []):
            xyz = on_frames(kin["time"].data, ch.data) @ rot * length     # lab -> C3D frame: R^T x
            out.append((f"SLP_{name}", "marker", xyz, f"slippipe joint centre {name}"))
    if reader.has("coordinates/q"):
        co = reader.group("coordinates")
        q = np.degrees(co["q"].data)
        for k in range(q.shape[1]):
            v = np.stack([q[:, k], np.zeros(len(q)), np.zeros(len(q))], axis=1)
            out.append((f"q{k + 1}", "angle", on_frames(co["time"].data, v), f"slippipe model coordinate q{k + 1} (deg)"))
    return out


def _frame_means(ptime: np.ndarray, time: np.ndarray, values: np.ndarray) -> np.ndarray:
    """`values` (sampled at `time`, e.g. 1000 Hz) averaged over the point frame centred on each of `ptime`.

    Nexus' Plug-in Gait writes a frame's ``NormalisedGRF`` as the mean of the analog samples of a
    window one frame period long centred on the frame (on ``sub-zoo01`` this reproduces its right
    foot within 0.11 % BW; a point sample at the frame time differs by up to 20 % BW at the strike,
    where the force rises by that much in 10 ms). NaN where the window is not covered by finite samples.
    """
    dt_point = float(np.median(np.diff(ptime))) if len(ptime) > 1 else 0.0
    dt = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    n_sub = max(int(round(dt_point / dt)), 1) if dt > 0 and dt_point > 0 else 1
    offsets = (np.arange(n_sub) - 0.5 * (n_sub - 1)) * dt
    return np.stack([np.mean([np.interp(ptime + o, time, values[:, k], left=np.nan, right=np.nan) for o in offsets],
                             axis=0) for k in range(values.shape[1])], axis=1)


def _grf_points(reader: TrialReader, ptime: np.ndarray, rot: np.ndarray) -> tuple[list, str]:
    sub = reader.group("subject").attrs if reader.has("subject") else {}
    mass = float(sub.get("mass_kg", np.nan))
    if not np.isfinite(mass) or not reader.has("kinetics"):
        return [], "no normalised GRF (no /kinetics or no /subject mass)"
    weight = mass * STANDARD_GRAVITY
    out = []
    kin = reader.group("kinetics")
    for side, p in (("left", "L"), ("right", "R")):
        if side in kin.items and "grf" in kin[side].items:
            g = kin[side]
            grf = _frame_means(ptime, g["time"].data, g["grf"].data)
            out.append((f"{p}NormalisedGRF", "force", 100.0 * (grf @ rot) / weight,
                        f"slippipe GRF on the {side} foot, % of body weight ({mass:g} kg, {sub.get('mass_source', '')})"))
    return out, ""


def _append_points(writer, frames: list, added: list, existing: list[str]) -> list[str]:
    labels, used = list(existing), set(existing)
    kinds: dict = {"angle": [], "force": [], "marker": []}
    for label, kind, _, _ in added:
        lab = label if label not in used else f"{label}_slp"
        used.add(lab)
        labels.append(lab)
        kinds[kind].append(lab)
    extra = np.stack([v for _, _, v, _ in added], axis=1) if added else np.zeros((len(frames), 0, 3))
    for i, (points, analog) in enumerate(frames):
        new = np.zeros((extra.shape[1], 5))
        ok = np.all(np.isfinite(extra[i]), axis=1)
        new[ok, :3] = extra[i][ok]
        new[~ok, 3] = -1.0
        frames[i] = (np.concatenate([points, new]), analog)
    pg = writer.point_group
    desc = _get_str_array(pg, "DESCRIPTIONS")[:len(existing)]
    desc += [""] * (len(existing) - len(desc)) + [d for _, _, _, d in added]
    _put_str_array(pg, "LABELS", labels, "point labels")
    _put_str_array(pg, "DESCRIPTIONS", desc, "point descriptions")
    for key, kind, unit in (("ANGLES", "angle", "deg"), ("FORCES", "force", "%BW")):
        if kinds[kind]:
            _put_str_array(pg, key, _get_str_array(pg, key) + kinds[kind], f"{kind} outputs")
            if pg.get(f"{key[:-1]}_UNITS") is None:
                pg.add_str(f"{key[:-1]}_UNITS", f"{kind} units", unit, len(unit))
    return labels


def export_c3d(trial_path: str | os.PathLike, out_dir: str | os.PathLike) -> ExportResult:
    """Write ``<trial_id>_slippipe.c3d``: the trial's C3D with slippipe's events, angles, joint centres and GRF.

    Parameters
    ----------
    trial_path : str or os.PathLike
        A slippipe trial file.
    out_dir : str or os.PathLike
        Output folder (created).

    Returns
    -------
    ExportResult
        ``files["c3d"]``; ``checks``: the number of points and events added.

    Raises
    ------
    InputFileError
        The source C3D is missing, changed since ingest, or not Intel.
    """
    import c3d

    reader = TrialReader(trial_path)
    src = find_source_c3d(reader)
    res = ExportResult(trial_id=reader.trial_id, path=reader.path)
    with src.open("rb") as fh:
        r = c3d.Reader(fh)
        if r._dtypes.proc_type != "INTEL":
            raise InputFileError(src, "processor", f"{r._dtypes.proc_type} files cannot be copied bit for bit "
                                 "(py-c3d writes Intel only).", "Convert it to Intel in Nexus or Mokka first.")
        frames = [(p, a) for _, p, a in r.read_frames(copy=True, analog_transform=False, check_nan=False)]
        existing = _point_labels(r.get("POINT"), frames[0][0].shape[0] if frames else r.point_used)
        length = _point_unit_scale(r)
        subj = r.get("SUBJECTS:NAMES")
        subject = str(subj.string_array[0]).strip() if subj is not None and len(subj.string_array) else ""
        w = c3d.Writer.from_reader(r, "copy_metadata")
    w.__class__ = _writer_class()
    rot = np.asarray(reader.root["lab_rotation"], dtype=float)
    ptime = reader.group("raw/points")["time"].data
    added = _added_points(reader, ptime, rot, length)
    grf, why = _grf_points(reader, ptime, rot)
    if why:
        res.problems.append(why)
    labels = _append_points(w, frames, added + grf, existing)
    for f in frames:
        w.add_frames(f)
    n_events = _write_events(w, reader, subject)
    path = Path(out_dir) / f"{res.trial_id}_slippipe.c3d"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".c3d.tmp")
    with tmp.open("wb") as fh:
        w.write(fh)
    tmp.replace(path)
    res.files["c3d"] = path
    res.checks = {"n_points_original": len(existing), "n_points_added": len(labels) - len(existing),
                  "n_events": n_events, "source_c3d": str(src)}
    return res
