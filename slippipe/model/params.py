"""Parameters of the 7-link sagittal biped: segment inertia and foot geometry.

All values are plain floats in SI units, so a :class:`BipedParams` can be
fitted (``to_array``/``from_array``) and written to HDF5 attributes
(``to_dict``/``from_dict``). Both legs share one set of segment parameters.

Anthropometric tables (see ``docs/model-implementation.md`` and the shared
``docs/model.md`` §7):

- ``"winter"`` (default): Dempster's data as tabulated by Winter (2009),
  *Biomechanics and Motor Control of Human Movement*, 4th ed., Table 4.1, with
  Drillis & Contini segment lengths (Winter Fig. 4.1): thigh 0.245 H, shank
  0.246 H, HAT (greater trochanter to glenohumeral joint) 0.288 H.
- ``"deleva_m"``, ``"deleva_f"``: de Leva (1996), *J. Biomech.* 29:1223,
  Table 4 (male / female). Lengths are scaled from de Leva's reference
  statures (1741 mm male, 1735 mm female). The HAT is a composite of head
  (VERT-CERV), trunk (CERV-MIDH), both upper arms, forearms and hands hanging
  along the trunk line, with the shoulder joint centres at the MIDS-MIDH
  distance above the hip. Sagittal-plane radii of gyration use de Leva's
  "transverse" column (axis normal to the sagittal plane).

Assumptions not covered by the tables (all overridable): ankle height
0.039 H and foot length 0.152 H (Drillis & Contini), the ankle a quarter of
the foot length in front of the heel, the Winter foot centre of mass at
``f = (0.0370 H, -0.0140 H)`` and foot radius of gyration
``0.475 * 0.0775 H`` (``docs/model.md`` §7), and the paper's foot circle
``R = 0.22 m``, ``c = (0.015, 0.096) m`` (not scaled with height).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import asdict, dataclass, fields, replace
from functools import cached_property
from typing import Mapping

import numpy as np

from ..errors import SlippipeError

__all__ = [
    "BipedParams",
    "ModelParameterError",
    "from_height_mass",
    "PARAM_NAMES",
    "TABLES",
]


class ModelParameterError(SlippipeError, ValueError):
    """A model parameter, override, table or model option that is not valid."""


@dataclass(frozen=True)
class BipedParams:
    """Inertial and geometric parameters of the 7-link biped (SI units).

    Lengths are in m, masses in kg, moments of inertia in kg*m^2 about the
    segment centre of mass (sagittal axis), gravity in m/s^2. Foot-frame
    vectors (origin at the ankle, +x towards the toes, +y up in neutral
    standing; ``docs/model.md`` §1.1) are in m.

    Parameters
    ----------
    hat_mass, thigh_mass, shank_mass, foot_mass : float
        Segment masses in kg (one leg for thigh, shank, foot).
    hat_com : float
        Distance from the hip to the HAT centre of mass, along the HAT axis, m.
    thigh_com : float
        Distance from the hip to the thigh centre of mass, m.
    shank_com : float
        Distance from the knee to the shank centre of mass, m.
    thigh_length, shank_length : float
        Hip-knee and knee-ankle distances, m.
    hat_length : float
        Hip to shoulder distance, m (drawing only; no effect on dynamics).
    hat_inertia, thigh_inertia, shank_inertia, foot_inertia : float
        Moments of inertia about the segment centre of mass, kg*m^2.
    foot_com_x, foot_com_y : float
        Foot centre of mass ``f`` in the foot frame, m.
    foot_radius : float
        Radius ``R`` of the rolling foot circle, m (paper: 0.22).
    foot_centre_x, foot_centre_y : float
        Circle centre ``c`` in the foot frame, m (paper: 0.015, 0.096).
    heel_x, heel_y, toe_x, toe_y : float
        Heel and toe points in the foot frame, m (kinematics only).
    gravity : float
        Gravitational acceleration, m/s^2 (acts along -y of the world frame).
    """

    hat_mass: float
    thigh_mass: float
    shank_mass: float
    foot_mass: float
    hat_com: float
    thigh_com: float
    shank_com: float
    thigh_length: float
    shank_length: float
    hat_length: float
    hat_inertia: float
    thigh_inertia: float
    shank_inertia: float
    foot_inertia: float
    foot_com_x: float
    foot_com_y: float
    foot_radius: float
    foot_centre_x: float
    foot_centre_y: float
    heel_x: float
    heel_y: float
    toe_x: float
    toe_y: float
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ModelParameterError(
                    f"BipedParams.{f.name}: expected a real number, got {type(value).__name__} {value!r}."
                )
            value = float(value)
            if not math.isfinite(value):
                raise ModelParameterError(f"BipedParams.{f.name}: must be finite, got {value!r}.")
            object.__setattr__(self, f.name, value)
        for name in _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ModelParameterError(
                    f"BipedParams.{name}: must be > 0, got {getattr(self, name)!r}. "
                    "Masses, lengths, inertias, the foot radius and gravity are positive."
                )

    # -- conversions ---------------------------------------------------
    @cached_property
    def array(self) -> np.ndarray:
        """Read-only float64 vector of all fields in :data:`PARAM_NAMES` order.

        This is what the compiled kernels take; it is computed once per object.
        """
        arr = np.array([getattr(self, n) for n in PARAM_NAMES], dtype=np.float64)
        arr.flags.writeable = False
        return arr

    def to_array(self) -> np.ndarray:
        """Return a writable copy of :attr:`array` (``PARAM_NAMES`` order)."""
        return np.array(self.array)

    @classmethod
    def from_array(cls, values: np.ndarray) -> "BipedParams":
        """Build from a vector in :data:`PARAM_NAMES` order.

        Parameters
        ----------
        values : array_like, shape (n_params,)
            Parameter values, SI units.
        """
        v = np.asarray(values, dtype=float)
        if v.shape != (len(PARAM_NAMES),):
            raise ModelParameterError(
                f"BipedParams.from_array: expected shape ({len(PARAM_NAMES)},), got {v.shape}."
            )
        return cls(**{n: float(x) for n, x in zip(PARAM_NAMES, v)})

    def to_dict(self) -> dict[str, float]:
        """Return ``{name: value}`` with plain floats (JSON/HDF5-attribute ready)."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> "BipedParams":
        """Build from a mapping as returned by :meth:`to_dict`.

        Parameters
        ----------
        values : mapping of str to float
            Field values; unknown keys raise :class:`ModelParameterError`, a
            missing ``gravity`` takes its default, any other missing key raises.
        """
        _check_names(values.keys(), "BipedParams.from_dict")
        missing = [n for n in PARAM_NAMES if n not in values and n != "gravity"]
        if missing:
            raise ModelParameterError(f"BipedParams.from_dict: missing keys {missing}.")
        return cls(**{k: float(v) for k, v in values.items()})

    def replace(self, **overrides: float) -> "BipedParams":
        """Return a copy with some fields replaced.

        Parameters
        ----------
        **overrides : float
            Field names and new values (unknown names raise).
        """
        _check_names(overrides.keys(), "BipedParams.replace")
        return replace(self, **overrides)

    @property
    def total_mass(self) -> float:
        """Whole-body mass in kg (HAT + 2 x (thigh + shank + foot))."""
        return self.hat_mass + 2.0 * (self.thigh_mass + self.shank_mass + self.foot_mass)


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(BipedParams))
"""Field order of :attr:`BipedParams.array` (also the kernels' index order)."""

_POSITIVE = (
    "hat_mass", "thigh_mass", "shank_mass", "foot_mass",
    "thigh_length", "shank_length", "hat_length",
    "hat_inertia", "thigh_inertia", "shank_inertia", "foot_inertia",
    "foot_radius", "gravity",
)


def _check_names(names, where: str) -> None:
    for name in names:
        if name not in PARAM_NAMES:
            close = difflib.get_close_matches(name, PARAM_NAMES, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ModelParameterError(
                f"{where}: unknown parameter {name!r}.{hint} Allowed: {', '.join(PARAM_NAMES)}."
            )


# ---------------------------------------------------------------------------
# Anthropometric tables
# ---------------------------------------------------------------------------

#: Tables accepted by :func:`from_height_mass`.
TABLES = ("winter", "deleva_m", "deleva_f")

# Foot geometry shared by all tables (fractions of body height H).
_ANKLE_HEIGHT = 0.039  # Drillis & Contini (Winter Fig. 4.1)
_FOOT_LENGTH = 0.152  # heel to toe tip, Drillis & Contini
_ANKLE_FROM_HEEL = 0.25  # assumed fraction of foot length
_PAPER_FOOT = dict(foot_radius=0.22, foot_centre_x=0.015, foot_centre_y=0.096)

# Winter (2009) Table 4.1: (mass fraction, COM from proximal / length, Rg about COM / length)
_WINTER = {
    "hat": (0.678, 0.626, 0.496),  # greater trochanter -> glenohumeral joint; COM from the hip
    "thigh": (0.100, 0.433, 0.323),  # greater trochanter -> femoral condyles
    "shank": (0.0465, 0.433, 0.302),  # femoral condyles -> medial malleolus
    "foot": (0.0145, 0.50, 0.475),  # lateral malleolus -> head of metatarsal II
}
_WINTER_LENGTH = {"hat": 0.818 - 0.530, "thigh": 0.530 - 0.285, "shank": 0.285 - 0.039, "foot": 0.0775}
_WINTER_FOOT_COM = (0.0648 / 1.75, -0.0245 / 1.75)  # docs/model.md §7, fractions of H

# de Leva (1996) Table 4: (length mm, mass fraction, COM from first endpoint / length,
# radius of gyration about the axis normal to the sagittal plane / length).
_DELEVA = {
    "m": {
        "stature": 1741.0,
        "head": (242.9, 0.0694, 0.5002, 0.315),  # VERT -> CERV
        "trunk": (603.3, 0.4346, 0.5138, 0.306),  # CERV -> MIDH
        "shoulder": 515.5,  # MIDS -> MIDH length (places the shoulder joints)
        "upper_arm": (281.7, 0.0271, 0.5772, 0.269),  # SJC -> EJC
        "forearm": (268.9, 0.0162, 0.4574, 0.265),  # EJC -> WJC
        "hand": (86.2, 0.0061, 0.7900, 0.513),  # WJC -> MET3
        "thigh": (422.2, 0.1416, 0.4095, 0.329),  # HJC -> KJC
        "shank": (440.3, 0.0433, 0.4395, 0.246),  # KJC -> AJC
        "foot": (258.1, 0.0137, 0.4415, 0.245),  # HEEL -> TTIP
    },
    "f": {
        "stature": 1735.0,
        "head": (243.7, 0.0668, 0.4841, 0.295),
        "trunk": (614.8, 0.4257, 0.4964, 0.292),
        "shoulder": 497.9,
        "upper_arm": (275.1, 0.0255, 0.5754, 0.260),
        "forearm": (264.3, 0.0138, 0.4559, 0.257),
        "hand": (78.0, 0.0056, 0.7474, 0.454),
        "thigh": (368.5, 0.1478, 0.3612, 0.364),
        "shank": (438.6, 0.0481, 0.4352, 0.263),
        "foot": (228.3, 0.0129, 0.4014, 0.279),
    },
}


def _foot_landmarks(height: float, foot_length: float) -> dict[str, float]:
    heel_x = -_ANKLE_FROM_HEEL * foot_length
    return dict(
        heel_x=heel_x,
        heel_y=-_ANKLE_HEIGHT * height,
        toe_x=heel_x + foot_length,
        toe_y=-_ANKLE_HEIGHT * height,
    )


def _winter(height: float, mass: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for seg, (mfrac, com, rg) in _WINTER.items():
        length = _WINTER_LENGTH[seg] * height
        m = mfrac * mass
        out[f"{seg}_mass"] = m
        out[f"{seg}_inertia"] = m * (rg * length) ** 2
        if seg in ("hat", "thigh", "shank"):
            out[f"{seg}_com"] = com * length
            out[f"{seg}_length"] = length
    out["foot_com_x"] = _WINTER_FOOT_COM[0] * height
    out["foot_com_y"] = _WINTER_FOOT_COM[1] * height
    out.update(_foot_landmarks(height, _FOOT_LENGTH * height))
    return out


def _deleva(height: float, mass: float, sex: str) -> dict[str, float]:
    t = _DELEVA[sex]
    scale = height / (t["stature"] * 1e-3)  # mm of the reference subject -> m of this subject
    segs = ("head", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
    total_frac = sum(t[s][1] * (2.0 if s in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot") else 1.0)
                     for s in segs)

    def seg(name):
        length_mm, mfrac, com, rg = t[name]
        length = length_mm * 1e-3 * scale
        m = mfrac / total_frac * mass
        return length, m, com, m * (rg * length) ** 2

    # HAT composite: heights above the hip (mid hip joint centres) along the trunk axis.
    parts = []  # (mass, height of COM, inertia about own COM)
    l_tr, m_tr, com_tr, i_tr = seg("trunk")
    parts.append((m_tr, (1.0 - com_tr) * l_tr, i_tr))
    l_hd, m_hd, com_hd, i_hd = seg("head")
    parts.append((m_hd, l_tr + (1.0 - com_hd) * l_hd, i_hd))
    shoulder = t["shoulder"] * 1e-3 * scale
    y = shoulder
    for name in ("upper_arm", "forearm", "hand"):
        length, m, com, inertia = seg(name)
        parts.append((2.0 * m, y - com * length, 2.0 * inertia))
        y -= length
    m_hat = sum(p[0] for p in parts)
    y_hat = sum(p[0] * p[1] for p in parts) / m_hat
    i_hat = sum(p[2] + p[0] * (p[1] - y_hat) ** 2 for p in parts)

    l_th, m_th, com_th, i_th = seg("thigh")
    l_sh, m_sh, com_sh, i_sh = seg("shank")
    l_ft, m_ft, com_ft, i_ft = seg("foot")
    land = _foot_landmarks(height, l_ft)
    return dict(
        hat_mass=m_hat, hat_com=y_hat, hat_length=shoulder, hat_inertia=i_hat,
        thigh_mass=m_th, thigh_com=com_th * l_th, thigh_length=l_th, thigh_inertia=i_th,
        shank_mass=m_sh, shank_com=com_sh * l_sh, shank_length=l_sh, shank_inertia=i_sh,
        foot_mass=m_ft, foot_inertia=i_ft,
        foot_com_x=land["heel_x"] + com_ft * l_ft,
        foot_com_y=_WINTER_FOOT_COM[1] * height,
        **land,
    )


def from_height_mass(height_m: float, mass_kg: float, *, table: str = "winter", **overrides: float) -> BipedParams:
    """Biped parameters for a subject from an anthropometric table.

    Parameters
    ----------
    height_m : float
        Body height H in m (0.5 to 2.5).
    mass_kg : float
        Body mass in kg (5 to 400); the segment masses sum to it.
    table : {"winter", "deleva_m", "deleva_f"}, default "winter"
        Winter (2009) Table 4.1 (Dempster), or de Leva (1996) Table 4 male or
        female (see the module docstring for the composite HAT).
    **overrides : float
        Any :class:`BipedParams` field, replacing the table value (for example
        ``foot_radius=0.25``). Unknown names raise.

    Returns
    -------
    BipedParams
        Frozen, plain-float parameters.

    Raises
    ------
    ModelParameterError
        Unknown table or override name, or height/mass out of range.
    """
    if table not in TABLES:
        close = difflib.get_close_matches(str(table), TABLES, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ModelParameterError(f"from_height_mass: table: unknown table {table!r}.{hint} Allowed: {TABLES}.")
    for name, value, lo, hi, unit in (("height_m", height_m, 0.5, 2.5, "m"), ("mass_kg", mass_kg, 5.0, 400.0, "kg")):
        v = float(value)
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ModelParameterError(
                f"from_height_mass: {name}: expected {lo} to {hi} {unit}, got {value!r}. Give SI units."
            )
    _check_names(overrides.keys(), "from_height_mass")
    h, m = float(height_m), float(mass_kg)
    values = _winter(h, m) if table == "winter" else _deleva(h, m, table[-1])
    values.update(_PAPER_FOOT)
    values.update({k: float(v) for k, v in overrides.items()})
    return BipedParams(**values)
