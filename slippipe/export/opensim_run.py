"""Run OpenSim's own tools on an exported trial, and compare their answer with slippipe's.

``slippipe export --to opensim --run ik`` (or ``ik+id``) goes from a
processed trial to OpenSim inverse kinematics in one command: after the files
are written, OpenSim's ``InverseKinematicsTool`` runs from the exported setup
(and ``InverseDynamicsTool`` from its setup), and the IK result, mapped back to
q1..q7 with the trial's stance sides, is compared with the ``/coordinates``
slippipe stored. Needs the optional ``opensim`` package
(``pip install 'slippipe[opensim]'``).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import SlippipeError
from ._common import ExportResult, TrialReader

__all__ = ["RUN_CHOICES", "run_opensim_tools", "read_ik_motion"]

#: Values of ``--run``.
RUN_CHOICES = ("none", "ik", "ik+id")

_ROTATIONAL = ("hat_tilt", "hip_flexion_l", "knee_flexion_l", "ankle_flexion_l",
               "hip_flexion_r", "knee_flexion_r", "ankle_flexion_r")


def _opensim():
    try:
        import opensim
    except ImportError:
        raise SlippipeError("export --run: OpenSim's Python package is not installed. "
                            "Install it with: pip install 'slippipe[opensim]'") from None
    opensim.Logger.setLevelString("error")
    opensim.Logger.removeFileSink()  # no opensim.log in the user's working folder
    return opensim


@contextlib.contextmanager
def _capture_stdout(log: list[str]):
    """Capture OpenSim's C++ stdout (the model summary, its messages) into `log`, so ``--json`` stays clean."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured stdout (pytest, notebooks): nothing to redirect
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            os.dup2(tmp.fileno(), fd)
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            log.extend(tmp.read().decode("utf-8", "replace").splitlines())


def _failed(setup: Path, tool: str, log: list[str]) -> SlippipeError:
    said = [line.strip() for line in log if line.strip() and ":" in line and "MODEL" not in line][-3:]
    return SlippipeError(f"{setup}: OpenSim's {tool} failed" + (f" ({' | '.join(said)})" if said else "") +
                         ". Run the setup with OpenSim to see its full log.")


def read_ik_motion(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """An IK ``.mot`` as (time, coordinate -> values in rad and m).

    Parameters
    ----------
    path : str or os.PathLike
        OpenSim motion file (``inDegrees=yes`` is converted to radians).

    Returns
    -------
    time : ndarray
    coords : dict of str to ndarray
    """
    osim = _opensim()
    table = osim.TimeSeriesTable(str(path))
    in_degrees = table.hasTableMetaDataKey("inDegrees") and table.getTableMetaDataAsString("inDegrees") == "yes"
    t = np.array(table.getIndependentColumn(), dtype=float)
    mat = table.getMatrix().to_numpy()
    coords = {}
    for j, label in enumerate(table.getColumnLabels()):
        v = np.array(mat[:, j], dtype=float)
        coords[str(label)] = np.radians(v) if in_degrees and label in _ROTATIONAL else v
    return t, coords


def run_opensim_tools(res: ExportResult, *, run: str = "ik") -> ExportResult:
    """Run OpenSim's IK (and ID) tools from a trial's exported setups.

    Parameters
    ----------
    res : ExportResult
        What :func:`slippipe.export.opensim.export_opensim` wrote.
    run : {"ik", "ik+id"}, default "ik"
        The tools to run. ``"none"`` does nothing.

    Returns
    -------
    ExportResult
        `res`, with the files written (``ik``, ``ik_errors``, ``id``) and,
        in ``checks``, ``ik_q_max_abs_diff_deg`` and ``ik_q_rms_diff_deg``
        (OpenSim's IK against slippipe's q1..q7, over the frames where both
        exist) and ``ik_frames``.

    Raises
    ------
    SlippipeError
        If the ``opensim`` package is missing, or a tool fails.
    """
    if run not in RUN_CHOICES:
        raise SlippipeError(f"export --run: {run!r} is not one of {', '.join(RUN_CHOICES)}.")
    if run == "none":
        return res
    osim = _opensim()
    tid = res.trial_id
    if "ik_setup" not in res.files:
        res.problems.append("OpenSim IK not run: no IK setup (no frame has every tracked marker)")
        return res
    out = res.files["ik_setup"].parent.resolve()
    tool = osim.InverseKinematicsTool(str(res.files["ik_setup"]))
    tool.set_model_file(str(out / tool.get_model_file()))
    tool.setMarkerDataFileName(str(out / tool.getMarkerDataFileName()))
    tool.setOutputMotionFileName(str(out / f"{tid}_ik.mot"))
    tool.setResultsDir(str(out))
    log: list[str] = []
    with _capture_stdout(log):
        try:
            ok = tool.run()
        except RuntimeError as exc:  # OpenSim's C++ exceptions
            log.append(f"error: {str(exc).strip().splitlines()[-1] if str(exc).strip() else exc!r}")
            ok = False
    if not ok:
        raise _failed(res.files["ik_setup"], "InverseKinematicsTool", log)
    res.files["ik"] = out / f"{tid}_ik.mot"
    errors = out / f"{tool.getName()}_ik_marker_errors.sto"
    if errors.is_file():
        res.files["ik_errors"] = errors
    _compare_ik(res)
    if run == "ik+id":
        if "id_setup" not in res.files:
            res.problems.append("OpenSim ID not run: no ID setup (no trunk markers, or no plate loads)")
            return res
        idt = osim.InverseDynamicsTool(str(res.files["id_setup"]))
        idt.setModelFileName(str(out / idt.getModelFileName()))
        idt.setCoordinatesFileName(str(out / idt.getCoordinatesFileName()))
        idt.setExternalLoadsFileName(str(out / idt.getExternalLoadsFileName()))
        idt.setResultsDir(str(out))
        idt.setOutputGenForceFileName(f"{tid}_id.sto")
        with _capture_stdout(log):
            try:
                ok = idt.run()
            except RuntimeError as exc:
                log.append(f"error: {str(exc).strip().splitlines()[-1] if str(exc).strip() else exc!r}")
                ok = False
        if not ok:
            raise _failed(res.files["id_setup"], "InverseDynamicsTool", log)
        res.files["id"] = out / f"{tid}_id.sto"
    return res


def _compare_ik(res: ExportResult) -> None:
    """OpenSim's IK mapped to q1..q7 against the trial's /coordinates."""
    from .opensim import q_from_opensim

    reader = TrialReader(res.path)
    if not reader.has("coordinates"):
        res.notes.append("OpenSim IK ran; the trial has no /coordinates to compare with")
        return
    coords = reader.group("coordinates")
    t_q = np.asarray(coords["time"].data, dtype=float)
    q = np.asarray(coords["q"].data, dtype=float)
    stance = np.asarray(coords["stance"].data).astype(str)
    t_ik, ik = read_ik_motion(res.files["ik"])
    idx = np.searchsorted(t_q, t_ik).clip(0, t_q.size - 1)
    back = (idx - 1).clip(0)
    idx = np.where(np.abs(t_q[back] - t_ik) < np.abs(t_q[idx] - t_ik), back, idx)
    matched = np.abs(t_q[idx] - t_ik) < 1e-6
    q_os = q_from_opensim({k: v[matched] for k, v in ik.items()}, stance[idx[matched]])
    ref = q[idx[matched]]
    both = np.isfinite(ref) & np.isfinite(q_os)
    if not both.any():
        res.notes.append("OpenSim IK ran; no frame to compare with slippipe's q")
        return
    d = np.degrees(np.abs(q_os - ref))[both]
    res.checks.update(ik_q_max_abs_diff_deg=float(d.max()), ik_q_rms_diff_deg=float(np.sqrt(np.mean(d ** 2))),
                      ik_frames=int(both.any(axis=1).sum()))
    res.notes.append(f"OpenSim IK vs slippipe q1..q7: max |dq| {d.max():.2g} deg, RMS {np.sqrt(np.mean(d ** 2)):.2g} deg "
                     f"over {res.checks['ik_frames']} frames")
