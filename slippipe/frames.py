"""Coordinate frames: rigid transforms, the standard lab frame, foot frames.

The standard lab frame (``"lab"``) has x forward (walking direction), y up
and z = x × y (to the walker's right). Sagittal-plane quantities use its
(x, y) components; angles are counter-clockwise positive seen from +z, as in
``docs/model.md`` §1.1 of the shared design.

A :class:`Transform` maps coordinates from frame ``src`` to frame ``dst``:
``p_dst = R @ p_src + t``. Composing transforms whose frames do not chain
raises :class:`~slippipe.errors.FrameError` naming both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FrameError, ShapeError

__all__ = ["Transform", "foot_frames", "to_local", "to_global", "rotation_about_y"]


@dataclass(frozen=True)
class Transform:
    """Rigid transform from frame ``src`` to frame ``dst``.

    Parameters
    ----------
    src, dst : str
        Frame names.
    rotation : ndarray, shape (3, 3) or (n, 3, 3)
        Rotation matrix (or one per sample); columns are the ``src`` axes
        expressed in ``dst``.
    translation : ndarray, shape (3,) or (n, 3)
        Origin of ``src`` in ``dst``, in m.
    """

    src: str
    dst: str
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map points from ``src`` to ``dst``.

        Parameters
        ----------
        points : ndarray, shape (n, 3) or (3,)
            Coordinates in m, frame ``src``.

        Returns
        -------
        ndarray, same shape
            Coordinates in m, frame ``dst``.
        """
        p = np.asarray(points, dtype=float)
        return np.einsum("...ij,...j->...i", self.rotation, p) + self.translation

    def apply_vector(self, vectors: np.ndarray) -> np.ndarray:
        """Rotate free vectors (forces, moments) from ``src`` to ``dst``."""
        v = np.asarray(vectors, dtype=float)
        return np.einsum("...ij,...j->...i", self.rotation, v)

    def inverse(self) -> "Transform":
        """The transform from ``dst`` back to ``src``."""
        rt = np.swapaxes(self.rotation, -1, -2)
        return Transform(self.dst, self.src, rt, -np.einsum("...ij,...j->...i", rt, self.translation))

    def __matmul__(self, other: "Transform") -> "Transform":
        """``self @ other`` maps ``other.src`` to ``self.dst``."""
        if other.dst != self.src:
            raise FrameError(
                f"cannot compose {self.src}->{self.dst} after {other.src}->{other.dst}: "
                f"frame {other.dst!r} is not {self.src!r}"
            )
        rot = np.einsum("...ij,...jk->...ik", self.rotation, other.rotation)
        return Transform(other.src, self.dst, rot, self.apply(other.translation))


def rotation_about_y(angle_rad: float) -> np.ndarray:
    """Rotation matrix about the vertical (y) axis of the lab frame.

    Parameters
    ----------
    angle_rad : float
        Angle in rad, counter-clockwise seen from +y.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def foot_frames(ankle: np.ndarray, heel: np.ndarray, toe: np.ndarray, *, pitch_offset_rad: float = 0.0,
                name: str = "ankle") -> Transform:
    """Foot ("ankle") frames along a trial, from three foot points.

    The frame follows ``docs/model.md`` §1.1: origin at the ankle joint
    centre, +x towards the toes, +y up when the foot is flat, +z = x × y
    (lab right). The x axis is the heel-to-toe marker direction rotated by
    ``pitch_offset_rad`` about z, so a static trial can zero the foot angle
    in neutral standing (the heel marker usually sits higher than the toe
    marker).

    Parameters
    ----------
    ankle, heel, toe : ndarray, shape (n, 3)
        Ankle joint centre and heel and toe markers in m, lab frame.
    pitch_offset_rad : float, default 0.0
        Rotation of the x axis about z, added to the heel-toe direction (rad,
        counter-clockwise positive, i.e. toes up).
    name : str, default "ankle"
        Name of the foot frame (the transform's ``src``).

    Returns
    -------
    Transform
        From the foot frame to ``"lab"``, with shapes (n, 3, 3) and (n, 3);
        NaN where a point is missing.

    Raises
    ------
    ShapeError
        If the three arrays are not all (n, 3).
    """
    ankle, heel, toe = (np.asarray(a, dtype=float) for a in (ankle, heel, toe))
    if not (ankle.shape == heel.shape == toe.shape) or ankle.ndim != 2 or ankle.shape[1] != 3:
        raise ShapeError(f"ankle, heel and toe must all be (n, 3); got {ankle.shape}, {heel.shape}, {toe.shape}")
    x = _unit(toe - heel)
    up = np.array([0.0, 1.0, 0.0])
    z = _unit(np.cross(x, up))
    y = np.cross(z, x)
    if pitch_offset_rad:
        c, s = np.cos(pitch_offset_rad), np.sin(pitch_offset_rad)
        x, y = c * x + s * y, -s * x + c * y
    rot = np.stack([x, y, z], axis=-1)
    return Transform(name, "lab", rot, ankle)


def to_local(transform: Transform, points: np.ndarray) -> np.ndarray:
    """Express lab points in the moving frame ``transform.src``.

    Parameters
    ----------
    transform : Transform
        From the local frame to the lab frame.
    points : ndarray, shape (n, 3)
        Points in m, frame ``transform.dst``.

    Returns
    -------
    ndarray, shape (n, 3)
        Points in m, frame ``transform.src``.
    """
    return transform.inverse().apply(points)


def to_global(transform: Transform, points: np.ndarray) -> np.ndarray:
    """Express local points (frame ``transform.src``) in ``transform.dst``."""
    return transform.apply(points)
