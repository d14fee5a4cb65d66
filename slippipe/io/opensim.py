"""Writers of OpenSim files: .trc markers, .mot/.sto tables, .osim models, tool XML.

These functions only serialize what :mod:`slippipe.export.opensim` assembled;
they compute nothing. The formats are those read by OpenSim 4.x
(``TRCFileAdapter``, ``STOFileAdapter``, ``Model(file)``,
``ExternalLoads(file, True)``, ``InverseKinematicsTool(file)``):

* ``.trc``: ``PathFileType 4 (X/Y/Z)``, tab separated, a ``Frame#``/``Time``
  column pair and three columns per marker; missing samples are written as
  ``NaN`` (OpenSim reads them as NaN and the IK solver skips them).
* ``.mot``: the version-1 Storage header (``nRows``, ``nColumns``,
  ``inDegrees``, ``endheader``) and a tab-separated table whose first column
  is ``time``.
* ``.osim``, ``ExternalLoads`` and ``InverseKinematicsTool`` XML:
  ``OpenSimDocument Version="40000"`` documents.

Numbers are written with 17 significant digits (``repr`` precision), so a
file read back equals the arrays written to the last bit.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import OutputError, ShapeError

__all__ = [
    "OsimBody",
    "OsimJoint",
    "OsimCoordinate",
    "OsimMarker",
    "OsimModel",
    "ExternalForceSpec",
    "write_trc",
    "write_mot",
    "write_osim",
    "write_external_loads",
    "write_ik_setup",
    "write_id_setup",
]

_DOC_VERSION = "40000"


def _num(x: float) -> str:
    """A float as text that reads back to the same double (NaN as ``NaN``)."""
    x = float(x)
    if math.isnan(x):
        return "NaN"
    return repr(x)


def _vec(v: Sequence[float]) -> str:
    return " ".join(_num(x) for x in v)


def _open_for_write(path: Path):
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return open(path, "w", encoding="utf-8", newline="\n")
    except OSError as exc:  # pragma: no cover - depends on the file system
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}.") from exc


def _check_name(name: str, what: str) -> None:
    if not name or any(c.isspace() for c in name):
        raise ShapeError(f"{what} name {name!r} is empty or contains white space; OpenSim cannot read it.")


# ----------------------------------------------------------------------------------------------
# .trc
# ----------------------------------------------------------------------------------------------
def write_trc(path: str | os.PathLike, time: np.ndarray, markers: Mapping[str, np.ndarray], *,
              units: str = "m") -> Path:
    """Write marker trajectories as an OpenSim ``.trc`` file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (``.trc``); parent folders are created.
    time : ndarray, shape (n,)
        Frame times in s, uniformly sampled (the rate written is from the
        median interval).
    markers : mapping of str to ndarray, shape (n, 3)
        Marker positions in `units`, OpenSim ground axes (x forward, y up,
        z right). NaN marks a missing sample.
    units : {"m", "mm"}, default "m"
        Unit written in the header (the values must already be in it).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ShapeError
        If a marker is not (n, 3), a name contains white space, or there
        are fewer than two frames.
    """
    path = Path(path)
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"{path.name}: time must be (n,) with n >= 2, got shape {t.shape}.")
    if units not in ("m", "mm"):
        raise ShapeError(f"{path.name}: units must be 'm' or 'mm', got {units!r}.")
    names = list(markers)
    arrays = []
    for name in names:
        _check_name(name, "marker")
        a = np.asarray(markers[name], dtype=float)
        if a.shape != (t.size, 3):
            raise ShapeError(f"{path.name}: marker {name!r} has shape {a.shape}, expected ({t.size}, 3).")
        arrays.append(a)
    rate = 1.0 / float(np.median(np.diff(t)))
    n = t.size
    with _open_for_write(path) as fh:
        fh.write(f"PathFileType\t4\t(X/Y/Z)\t{path.name}\n")
        fh.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
                 "OrigNumFrames\n")
        fh.write(f"{_num(rate)}\t{_num(rate)}\t{n}\t{len(names)}\t{units}\t{_num(rate)}\t1\t{n}\n")
        fh.write("Frame#\tTime\t" + "\t".join(f"{m}\t\t" for m in names) + "\n")
        fh.write("\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names))) + "\n")
        fh.write("\n")
        data = np.concatenate(arrays, axis=1) if arrays else np.zeros((n, 0))
        for i in range(n):
            fh.write(f"{i + 1}\t{_num(t[i])}\t" + "\t".join(_num(x) for x in data[i]) + "\n")
    return path


# ----------------------------------------------------------------------------------------------
# .mot / .sto
# ----------------------------------------------------------------------------------------------
def write_mot(path: str | os.PathLike, time: np.ndarray, columns: Mapping[str, np.ndarray], *,
              name: str = "slippipe", in_degrees: bool = False) -> Path:
    """Write a table as an OpenSim Storage (``.mot``/``.sto``) file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    time : ndarray, shape (n,)
        Time column, s.
    columns : mapping of str to ndarray, shape (n,)
        Data columns in column order (e.g. ``fp1_ground_force_vx``).
    name : str, default "slippipe"
        Table name written on the first line.
    in_degrees : bool, default False
        Value of the ``inDegrees`` header entry (angles in the file).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ShapeError
        If a column is not (n,) or a name contains white space.
    """
    path = Path(path)
    t = np.asarray(time, dtype=float)
    if t.ndim != 1:
        raise ShapeError(f"{path.name}: time must be (n,), got shape {t.shape}.")
    names = list(columns)
    cols = []
    for c in names:
        _check_name(c, "column")
        a = np.asarray(columns[c], dtype=float)
        if a.shape != t.shape:
            raise ShapeError(f"{path.name}: column {c!r} has shape {a.shape}, expected {t.shape}.")
        cols.append(a)
    data = np.column_stack([t, *cols]) if cols else t[:, None]
    with _open_for_write(path) as fh:
        fh.write(f"{name}\nversion=1\nnRows={t.size}\nnColumns={len(names) + 1}\n")
        fh.write(f"inDegrees={'yes' if in_degrees else 'no'}\nendheader\n")
        fh.write("time\t" + "\t".join(names) + "\n")
        for row in data:
            fh.write("\t".join(_num(x) for x in row) + "\n")
    return path


# ----------------------------------------------------------------------------------------------
# .osim
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OsimBody:
    """A rigid body of an OpenSim model.

    Parameters
    ----------
    name : str
        Body name.
    mass : float
        Mass, kg.
    mass_center : tuple of float
        Centre of mass in the body frame, m.
    inertia : tuple of float
        ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the centre of mass, body
        axes, kg*m^2.
    """

    name: str
    mass: float
    mass_center: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class OsimCoordinate:
    """A generalized coordinate of a joint.

    Parameters
    ----------
    name : str
        Coordinate name.
    motion_type : {"rotational", "translational"}
        Rad or m.
    default_value : float
        Default value, rad or m.
    range : tuple of float
        (min, max), rad or m.
    """

    name: str
    motion_type: str
    default_value: float
    range: tuple[float, float]


@dataclass(frozen=True)
class OsimJoint:
    """A joint between two frames.

    Parameters
    ----------
    name : str
        Joint name.
    kind : {"PlanarJoint", "PinJoint"}
        OpenSim joint class. A PinJoint rotates about the z axis of its
        offset frames; a PlanarJoint has (rz, tx, ty).
    parent : str
        Parent body name, or ``"ground"``.
    child : str
        Child body name.
    coordinates : tuple of OsimCoordinate
        One (pin) or three (planar: rz, tx, ty) coordinates.
    parent_location, child_location : tuple of float
        Offset-frame origins in the parent and child body frames, m.
    parent_orientation, child_orientation : tuple of float
        Offset-frame orientations (body-fixed X-Y-Z Euler angles), rad.
    """

    name: str
    kind: str
    parent: str
    child: str
    coordinates: tuple[OsimCoordinate, ...]
    parent_location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    child_location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    parent_orientation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    child_orientation: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class OsimMarker:
    """A marker fixed in a body.

    Parameters
    ----------
    name : str
        Marker name (the ``.trc`` column it is matched to).
    body : str
        Body name.
    location : tuple of float
        Position in the body frame, m.
    """

    name: str
    body: str
    location: tuple[float, float, float]


@dataclass(frozen=True)
class OsimModel:
    """An OpenSim model: bodies, joints, markers.

    Parameters
    ----------
    name : str
        Model name.
    bodies : tuple of OsimBody
    joints : tuple of OsimJoint
    markers : tuple of OsimMarker
    gravity : float, default 9.81
        Gravitational acceleration along -y, m/s^2.
    credits, publications : str, default ""
        Free text stored in the model.
    """

    name: str
    bodies: tuple[OsimBody, ...]
    joints: tuple[OsimJoint, ...]
    markers: tuple[OsimMarker, ...] = ()
    gravity: float = 9.81
    credits: str = ""
    publications: str = ""


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrs) -> ET.Element:
    el = ET.SubElement(parent, tag, attrs)
    if text is not None:
        el.text = text
    return el


def _write_xml(path: Path, root: ET.Element) -> Path:
    ET.indent(root, space="\t")
    with _open_for_write(path) as fh:
        fh.write('<?xml version="1.0" encoding="UTF-8" ?>\n')
        fh.write(ET.tostring(root, encoding="unicode"))
        fh.write("\n")
    return path


def _frame_path(body: str) -> str:
    return "/ground" if body == "ground" else f"/bodyset/{body}"


def write_osim(path: str | os.PathLike, model: OsimModel) -> Path:
    """Write an OpenSim 4 model file (``.osim``).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; parent folders are created.
    model : OsimModel
        The model.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    doc = ET.Element("OpenSimDocument", Version=_DOC_VERSION)
    m = _sub(doc, "Model", name=model.name)
    _sub(m, "credits", model.credits)
    _sub(m, "publications", model.publications)
    _sub(m, "length_units", "meters")
    _sub(m, "force_units", "N")
    _sub(m, "gravity", _vec((0.0, -model.gravity, 0.0)))
    _sub(m, "Ground", name="ground")
    bodies = _sub(_sub(m, "BodySet", name="bodyset"), "objects")
    for b in model.bodies:
        _check_name(b.name, "body")
        el = _sub(bodies, "Body", name=b.name)
        _sub(el, "mass", _num(b.mass))
        _sub(el, "mass_center", _vec(b.mass_center))
        _sub(el, "inertia", _vec(b.inertia))
    joints = _sub(_sub(m, "JointSet", name="jointset"), "objects")
    for j in model.joints:
        _check_name(j.name, "joint")
        if j.kind not in ("PlanarJoint", "PinJoint"):
            raise ShapeError(f"joint {j.name!r}: kind must be PlanarJoint or PinJoint, got {j.kind!r}.")
        need = 3 if j.kind == "PlanarJoint" else 1
        if len(j.coordinates) != need:
            raise ShapeError(f"joint {j.name!r}: a {j.kind} has {need} coordinate(s), got {len(j.coordinates)}.")
        el = _sub(joints, j.kind, name=j.name)
        pname, cname = f"{j.parent}_offset", f"{j.child}_offset"
        _sub(el, "socket_parent_frame", pname)
        _sub(el, "socket_child_frame", cname)
        coords = _sub(el, "coordinates")
        for c in j.coordinates:
            _check_name(c.name, "coordinate")
            ce = _sub(coords, "Coordinate", name=c.name)
            _sub(ce, "default_value", _num(c.default_value))
            _sub(ce, "default_speed_value", "0")
            _sub(ce, "range", _vec(c.range))
            _sub(ce, "clamped", "false")
            _sub(ce, "locked", "false")
        frames = _sub(el, "frames")
        for fname, body, loc, ori in ((pname, j.parent, j.parent_location, j.parent_orientation),
                                      (cname, j.child, j.child_location, j.child_orientation)):
            fe = _sub(frames, "PhysicalOffsetFrame", name=fname)
            _sub(fe, "socket_parent", _frame_path(body))
            _sub(fe, "translation", _vec(loc))
            _sub(fe, "orientation", _vec(ori))
    markers = _sub(_sub(m, "MarkerSet", name="markerset"), "objects")
    for mk in model.markers:
        _check_name(mk.name, "marker")
        el = _sub(markers, "Marker", name=mk.name)
        _sub(el, "socket_parent_frame", _frame_path(mk.body))
        _sub(el, "location", _vec(mk.location))
        _sub(el, "fixed", "false")
    return _write_xml(path, doc)


# ----------------------------------------------------------------------------------------------
# ExternalLoads and tool setups
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExternalForceSpec:
    """One ``ExternalForce`` of an ``ExternalLoads`` file.

    Parameters
    ----------
    name : str
        Force name.
    body : str
        Body it is applied to.
    prefix : str
        Column prefix in the ``.mot``: the force is ``<prefix>ground_force_v{x,y,z}``,
        the point ``<prefix>ground_force_p{x,y,z}``, the torque
        ``<prefix>ground_torque_{x,y,z}``; all expressed in ground.
    """

    name: str
    body: str
    prefix: str


def write_external_loads(path: str | os.PathLike, forces: Sequence[ExternalForceSpec], *, datafile: str,
                         name: str = "external_loads") -> Path:
    """Write an OpenSim ``ExternalLoads`` XML file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    forces : sequence of ExternalForceSpec
        The forces (force, point and torque expressed in ground).
    datafile : str
        The ``.mot`` holding the columns, relative to `path`'s folder.
    name : str, default "external_loads"
        Name of the ExternalLoads object.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    doc = ET.Element("OpenSimDocument", Version=_DOC_VERSION)
    el = _sub(doc, "ExternalLoads", name=name)
    objs = _sub(el, "objects")
    for f in forces:
        _check_name(f.name, "external force")
        fe = _sub(objs, "ExternalForce", name=f.name)
        _sub(fe, "applied_to_body", f.body)
        _sub(fe, "force_expressed_in_body", "ground")
        _sub(fe, "point_expressed_in_body", "ground")
        _sub(fe, "force_identifier", f"{f.prefix}ground_force_v")
        _sub(fe, "point_identifier", f"{f.prefix}ground_force_p")
        _sub(fe, "torque_identifier", f"{f.prefix}ground_torque_")
        _sub(fe, "data_source_name", "Unassigned")
    _sub(el, "groups")
    _sub(el, "datafile", datafile)
    return _write_xml(path, doc)


def write_ik_setup(path: str | os.PathLike, *, model_file: str, marker_file: str, output_motion_file: str,
                   weights: Mapping[str, float], time_range: tuple[float, float], accuracy: float = 1e-8,
                   name: str = "slippipe_ik") -> Path:
    """Write an ``InverseKinematicsTool`` setup file (``opensim-cmd run-tool FILE``).

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    model_file, marker_file, output_motion_file : str
        Paths relative to `path`'s folder.
    weights : mapping of str to float
        Marker name -> IK weight (markers not listed are not tracked).
    time_range : tuple of float
        (start, end) in s.
    accuracy : float, default 1e-8
        Solver accuracy.
    name : str, default "slippipe_ik"
        Tool name.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    doc = ET.Element("OpenSimDocument", Version=_DOC_VERSION)
    tool = _sub(doc, "InverseKinematicsTool", name=name)
    _sub(tool, "results_directory", ".")
    _sub(tool, "model_file", model_file)
    _sub(tool, "constraint_weight", "Inf")
    _sub(tool, "accuracy", _num(accuracy))
    tasks = _sub(_sub(tool, "IKTaskSet"), "objects")
    for marker, w in weights.items():
        te = _sub(tasks, "IKMarkerTask", name=marker)
        _sub(te, "apply", "true")
        _sub(te, "weight", _num(w))
    _sub(tool, "marker_file", marker_file)
    _sub(tool, "coordinate_file", "Unassigned")
    _sub(tool, "time_range", _vec(time_range))
    _sub(tool, "report_errors", "true")
    _sub(tool, "output_motion_file", output_motion_file)
    _sub(tool, "report_marker_locations", "false")
    return _write_xml(path, doc)


def write_id_setup(path: str | os.PathLike, *, model_file: str, coordinates_file: str, external_loads_file: str,
                   output_gen_force_file: str, time_range: tuple[float, float],
                   lowpass_cutoff_frequency_hz: float = -1.0, name: str = "slippipe_id") -> Path:
    """Write an ``InverseDynamicsTool`` setup file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    model_file, coordinates_file, external_loads_file, output_gen_force_file : str
        Paths relative to `path`'s folder (the output is written in it).
    time_range : tuple of float
        (start, end) in s.
    lowpass_cutoff_frequency_hz : float, default -1.0
        Low-pass filter of the coordinates in Hz; -1 (OpenSim's "none")
        because slippipe's markers are already filtered.
    name : str, default "slippipe_id"
        Tool name.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    doc = ET.Element("OpenSimDocument", Version=_DOC_VERSION)
    tool = _sub(doc, "InverseDynamicsTool", name=name)
    _sub(tool, "results_directory", ".")
    _sub(tool, "model_file", model_file)
    _sub(tool, "time_range", _vec(time_range))
    _sub(tool, "forces_to_exclude", "Muscles")
    _sub(tool, "external_loads_file", external_loads_file)
    _sub(tool, "coordinates_file", coordinates_file)
    _sub(tool, "lowpass_cutoff_frequency_for_coordinates", _num(lowpass_cutoff_frequency_hz))
    _sub(tool, "output_gen_force_file", output_gen_force_file)
    return _write_xml(path, doc)
