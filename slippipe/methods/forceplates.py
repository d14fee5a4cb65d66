"""Force-plate wrenches, centre of pressure and free moment (C3D plate types 1-4).

Conventions follow the C3D standard (c3d.org, "FORCE_PLATFORM") and
Visual3D's reading of it:

* Plate axes come from ``CORNERS``: corner 1 is in the plate's (+x, +y)
  quadrant, corner 2 in (-x, +y), corner 3 in (-x, -y), corner 4 in (+x, -y);
  z = x × y points down into the floor.
* ``ORIGIN`` (types 2 and 4) is the vector from the transducer origin to the
  centre of the working surface, in plate axes, so its z is negative. Vicon
  writes it with a positive z; as Visual3D does, a positive z means the whole
  vector is negated (:func:`plate_origin`).
* Type 3 (Kistler, 8 channels): ``ORIGIN`` = (a, b, az0), sensor offsets and
  the (negative) depth of the sensor plane below the surface.
* Type 1: channels Fx, Fy, Fz, COPx, COPy, Tz with the COP given relative to
  the plate centre.

All functions here are pure: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError

__all__ = ["PlateGeometry", "plate_axes", "plate_origin", "compute_plate_wrench", "compute_cop"]


@dataclass(frozen=True)
class PlateGeometry:
    """Geometry of one plate, in m.

    Parameters
    ----------
    plate_type : int
        FORCE_PLATFORM:TYPE.
    corners : ndarray, shape (4, 3)
        Corners in m, in the C3D lab frame, in C3D order.
    origin : ndarray, shape (3,)
        Transducer origin to surface centre (types 2, 4) or (a, b, az0)
        (type 3), m, plate axes, z negative.
    cal_matrix : ndarray, shape (6, 6) or None
        Type 4 calibration matrix (wrench = cal_matrix @ channels).
    """

    plate_type: int
    corners: np.ndarray
    origin: np.ndarray
    cal_matrix: np.ndarray | None = None


def plate_origin(origin: np.ndarray, plate_type: int) -> tuple[np.ndarray, bool]:
    """Apply the sign convention to a stored ``FORCE_PLATFORM:ORIGIN``.

    Parameters
    ----------
    origin : ndarray, shape (3,)
        As stored, in m.
    plate_type : int
        Plate type; type 3 values are used as stored.

    Returns
    -------
    origin : ndarray, shape (3,)
        With z <= 0 (types 1, 2, 4).
    flipped : bool
        True if the vector was negated.
    """
    o = np.asarray(origin, dtype=float).copy()
    if plate_type != 3 and o[2] > 0:
        return -o, True
    return o, False


def plate_axes(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plate axes and surface centre from its corners.

    Parameters
    ----------
    corners : ndarray, shape (4, 3)
        Corners in C3D order, m, any frame.

    Returns
    -------
    rotation : ndarray, shape (3, 3)
        Columns are the plate x, y, z axes in that frame.
    centre : ndarray, shape (3,)
        Centre of the working surface, m.
    """
    c = np.asarray(corners, dtype=float)
    if c.shape != (4, 3):
        raise ShapeError(f"corners must be (4, 3), got {c.shape}")
    x = (c[0] + c[3]) / 2 - (c[1] + c[2]) / 2
    y = (c[0] + c[1]) / 2 - (c[2] + c[3]) / 2
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.column_stack([x, y, z]), c.mean(axis=0)


@np.errstate(invalid="ignore", over="ignore")  # NaN/inf samples stay NaN/inf: no warning
def compute_plate_wrench(channels: np.ndarray, geometry: PlateGeometry, *, moment_to_nm: float) -> tuple[np.ndarray, np.ndarray]:
    """Force and moment applied to the plate, about the surface centre.

    Parameters
    ----------
    channels : ndarray, shape (n, 6) or (n, 8)
        The plate's analog channels, scaled, in FORCE_PLATFORM:CHANNEL order:
        type 1 (Fx Fy Fz COPx COPy Tz), 2 (Fx Fy Fz Mx My Mz), 3 (fx12 fx34
        fy14 fy23 fz1 fz2 fz3 fz4), 4 (raw, multiplied by ``cal_matrix``).
        Forces in N.
    geometry : PlateGeometry
        Plate geometry in m.
    moment_to_nm : float
        Factor taking the moment channels (types 2, 4) to N*m, or for type 1
        the COP channels to m.

    Returns
    -------
    force : ndarray, shape (n, 3)
        Force applied to the plate, N, plate axes.
    moment : ndarray, shape (n, 3)
        Moment applied to the plate about the centre of its working surface,
        N*m, plate axes.
    """
    ch = np.asarray(channels, dtype=float)
    t = geometry.plate_type
    o = np.asarray(geometry.origin, dtype=float)
    if t in (2, 4):
        if ch.shape[1] < 6:
            raise ShapeError(f"type {t} plate needs 6 channels, got {ch.shape[1]}")
        w = ch[:, :6]
        if t == 4:
            w = w @ np.asarray(geometry.cal_matrix, dtype=float).T
        force = w[:, :3]
        m_t = w[:, 3:6] * moment_to_nm
        # about the surface centre C: M_C = M_T + (T - C) x F, with C - T = origin
        moment = m_t - np.cross(o, force)
    elif t == 3:
        if ch.shape[1] < 8:
            raise ShapeError(f"type 3 plate needs 8 channels, got {ch.shape[1]}")
        fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 = ch[:, :8].T
        a, b, az0 = o
        force = np.column_stack([fx12 + fx34, fy14 + fy23, fz1 + fz2 + fz3 + fz4])
        mx = b * (fz1 + fz2 - fz3 - fz4)
        my = a * (-fz1 + fz2 + fz3 - fz4)
        mz = b * (-fx12 + fx34) + a * (fy14 - fy23)
        m_sensor = np.column_stack([mx, my, mz])
        # sensor-plane centre S lies at (0, 0, -az0) from the surface centre C: M_C = M_S + (S - C) x F
        moment = m_sensor + np.cross(np.array([0.0, 0.0, -az0]), force)
    elif t == 1:
        if ch.shape[1] < 6:
            raise ShapeError(f"type 1 plate needs 6 channels, got {ch.shape[1]}")
        force = ch[:, :3]
        r = np.column_stack([ch[:, 3] * moment_to_nm, ch[:, 4] * moment_to_nm, np.zeros(len(ch))])
        moment = np.cross(r, force)
        moment[:, 2] += ch[:, 5]
    else:
        raise ShapeError(f"force plate type {t} is not supported (1, 2, 3, 4 are)")
    return force, moment


@np.errstate(invalid="ignore", over="ignore")  # NaN/inf samples stay NaN/inf: no warning
def compute_cop(force: np.ndarray, moment: np.ndarray, *, fz_min_n: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Centre of pressure on the plate surface, and the free moment.

    Parameters
    ----------
    force : ndarray, shape (n, 3)
        Force applied to the plate, N, plate axes (z down).
    moment : ndarray, shape (n, 3)
        Moment applied to the plate about its surface centre, N*m, plate axes.
    fz_min_n : float, default 20.0
        Samples with |Fz| below this (N) get NaN.

    Returns
    -------
    cop : ndarray, shape (n, 3)
        COP relative to the surface centre, m, plate axes (z = 0).
    free_moment : ndarray, shape (n,)
        Moment about the plate z axis at the COP, N*m; NaN where the COP is.

    Notes
    -----
    With the COP r = (x, y, 0) on the surface, M = r × F + Tz ẑ gives
    x = -My / Fz, y = Mx / Fz and Tz = Mz - (x Fy - y Fx).
    """
    f = np.asarray(force, dtype=float)
    m = np.asarray(moment, dtype=float)
    if f.shape != m.shape or f.ndim != 2 or f.shape[1] != 3:
        raise ShapeError(f"force and moment must both be (n, 3); got {f.shape} and {m.shape}")
    fz = f[:, 2]
    ok = np.abs(fz) >= fz_min_n
    safe = np.where(ok, fz, 1.0)
    x = np.where(ok, -m[:, 1] / safe, np.nan)
    y = np.where(ok, m[:, 0] / safe, np.nan)
    cop = np.column_stack([x, y, np.where(ok, 0.0, np.nan)])
    tz = m[:, 2] - (x * f[:, 1] - y * f[:, 0])
    return cop, tz
