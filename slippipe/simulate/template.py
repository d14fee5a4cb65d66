"""Hand-designed periodic walking template for the virtual constraints of the simulator.

The template is a kinematic design, not data: the hip moves forward at the
walking speed with a sinusoidal vertical excursion, the trunk keeps a small
forward lean, each stance foot rolls on its circular sole from a heel-strike
pitch to a toe-off pitch (so its ankle path follows from the model's rolling
geometry), and each swing ankle follows a quintic Hermite path with a
clearance bump between its toe-off and its next heel strike. Both legs are
solved by two-link inverse kinematics (knee in front of the hip-ankle line),
and the angles are expressed in the model's coordinates q1..q7
(``docs/model.md`` §1.2; stance = the leg of the latest heel strike).

The closed-loop simulator (:mod:`.hybrid`) only uses this template to build
Bezier virtual constraints; the simulated motion is whatever the controlled
hybrid model does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import BipedParams

__all__ = ["GaitDesign", "GaitTemplate", "design_template"]


@dataclass(frozen=True)
class GaitDesign:
    """Parameters of the walking template (all SI).

    Parameters
    ----------
    speed_m_s : float, default 1.2
        Mean walking speed, m/s.
    step_length_m : float or None, default None
        Step length (contact to contact), m; default 0.343 x height.
    double_stance_fraction : float, default 0.28
        Total double-stance time as a fraction of the gait cycle (two double
        stances per cycle).
    pitch_strike_rad : float, default 0.30
        Foot pitch at heel strike (toes up positive), rad.
    pitch_off_rad : float, default -0.8
        Foot pitch at toe-off, rad.
    trunk_lean_rad : float, default -0.06
        HAT angle from the vertical (negative = forward lean), rad.
    hip_bob_m : float, default 0.02
        Half peak-to-peak vertical hip excursion, m.
    clearance_m : float, default 0.035
        Extra swing-ankle lift at mid-swing, m.
    hip_offset : float, default -0.45
        Hip abscissa at heel strike relative to the new contact, in step lengths.
    pitch_rate_strike_rad_s : float or None, default None
        Foot pitch rate just after heel strike (rolling onto the sole), rad/s;
        None: the rate that gives zero pitch acceleration at heel strike.
    heel_velocity_m_s : tuple of float, default (0.10, -0.10)
        Ankle velocity at touchdown in excess of the rolling velocity of
        early stance (forward, vertical), m/s: the contact point still slides
        forward and moves down when the heel lands.
    leg_reach : float, default 0.985
        Largest hip-ankle distance of a supporting leg, fraction of the leg
        length (sets the mean hip height).
    swing_reach : float or None, default None
        If given, the swing leg's hip-ankle distance must stay below this
        fraction of the leg length too (short, slow steps whose early swing
        would otherwise stretch the swing leg straight); None checks the
        supporting legs only.
    """

    speed_m_s: float = 1.2
    step_length_m: float | None = None
    double_stance_fraction: float = 0.28
    pitch_strike_rad: float = 0.30
    pitch_off_rad: float = -0.8
    trunk_lean_rad: float = -0.06
    hip_bob_m: float = 0.02
    clearance_m: float = 0.035
    hip_offset: float = -0.45
    pitch_rate_strike_rad_s: float | None = None
    heel_velocity_m_s: tuple = (0.10, -0.10)
    leg_reach: float = 0.985
    swing_reach: float | None = None


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def _rot(b, w):
    c, s = np.cos(b), np.sin(b)
    return np.stack([c * w[0] - s * w[1], s * w[0] + c * w[1]], axis=-1)


def _quintic(p0, v0, a0, p1, v1, a1, T, s):
    """Quintic Hermite on [0, T] evaluated at s in [0, 1] (value only)."""
    t = s * T
    A = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    b = np.array([p1 - p0 - v0 * T - 0.5 * a0 * T**2, v1 - v0 - a0 * T, a1 - a0])
    c3, c4, c5 = np.linalg.solve(A, b)
    return p0 + v0 * t + 0.5 * a0 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5


@dataclass(frozen=True)
class GaitTemplate:
    """One template step from a heel strike to the next one (model coordinates).

    Attributes
    ----------
    time : ndarray, shape (n,)
        s from the heel strike.
    q : ndarray, shape (n, 9)
        Model coordinates (stance = the leg that has just struck; ``x_s`` is
        the stance contact abscissa at touchdown, ``y_s = 0``).
    step_time_s, double_stance_s : float
        Step duration and double-stance duration per step, s.
    step_length_m : float
        Contact-to-contact distance, m.
    phi0 : float
        Stance foot pitch at touchdown, rad (``phi0_st``).
    """

    time: np.ndarray
    q: np.ndarray
    step_time_s: float
    double_stance_s: float
    step_length_m: float
    phi0: float


def _ik(hip, ankle, l_t, l_s):
    """Thigh and shank absolute angles with the knee in front of the hip-ankle line."""
    d = hip - ankle
    r = np.linalg.norm(d, axis=-1)
    r = np.minimum(r, (l_t + l_s) * 0.99999)
    # angle at the ankle between the ankle->hip line and the shank
    cos_a = (l_s**2 + r**2 - l_t**2) / (2 * l_s * r)
    a = np.arccos(np.clip(cos_a, -1, 1))
    line = np.arctan2(d[..., 1], d[..., 0])
    shank_dir = line - a  # rotate clockwise: knee forward for a walker moving to +x
    knee = ankle + l_s * np.stack([np.cos(shank_dir), np.sin(shank_dir)], axis=-1)
    u_s = knee - ankle
    u_t = hip - knee
    beta_s = np.arctan2(-u_s[..., 0], u_s[..., 1])
    beta_t = np.arctan2(-u_t[..., 0], u_t[..., 1])
    return beta_t, beta_s, np.linalg.norm(d, axis=-1) / (l_t + l_s)


def design_template(p: BipedParams, design: GaitDesign = GaitDesign(), *, n: int = 541,
                    height_m: float = 1.75) -> GaitTemplate:
    """Build the template step.

    Parameters
    ----------
    p : BipedParams
        Model parameters.
    design : GaitDesign, default GaitDesign()
        Template parameters.
    n : int, default 541
        Samples over the step.
    height_m : float, default 1.75
        Body height, m (scales the default step length).

    Returns
    -------
    GaitTemplate
    """
    L = design.step_length_m if design.step_length_m is not None else 0.343 * height_m
    T = L / design.speed_m_s
    T_ds = design.double_stance_fraction * T  # 2 T_ds per cycle of 2 T
    T_st = T + T_ds
    T_sw = T - T_ds
    R = p.foot_radius
    c = np.array([p.foot_centre_x, p.foot_centre_y])
    b_hs, b_to = design.pitch_strike_rad, design.pitch_off_rad

    t_flat = 0.3 * T_st
    # zero pitch acceleration at heel strike unless a rate is given
    rate0 = -1.5 * b_hs / t_flat if design.pitch_rate_strike_rad_s is None else design.pitch_rate_strike_rad_s

    def stance_pitch(tau):
        tau = np.asarray(tau, dtype=float)
        u = tau / T_st
        # heel rocker: cubic Hermite from (b_hs, rate0) to foot flat (0, 0) at t_flat
        x = np.clip(tau / t_flat, 0.0, 1.0)
        h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
        heel = b_hs * h00 + rate0 * t_flat * h10
        return heel + b_to * _smoothstep((u - 0.55) / 0.45)

    def stance_ankle(tau, x_c):
        b = stance_pitch(tau)
        O = np.stack([x_c - R * (b - b_hs), np.full_like(b, R)], axis=-1)
        return O - _rot(b, c), b

    def d_dt(f, t, h=1e-5):
        return (f(t + h) - f(t - h)) / (2 * h), (f(t + h) - 2 * f(t) + f(t - h)) / h**2

    # swing path of the foot whose stance (contact x_c) ended at tau = T_st: to contact x_c + 2 L
    def swing(tau_sw, x_c):
        s = np.clip(np.asarray(tau_sw) / T_sw, 0.0, 1.0)
        out_a = np.empty(s.shape + (2,))
        f_end = lambda tt: stance_ankle(np.atleast_1d(tt), x_c)[0][0]  # noqa: E731
        p0 = f_end(T_st)
        v0, a0 = d_dt(f_end, T_st)
        f_land = lambda tt: stance_ankle(np.atleast_1d(tt), x_c + 2 * L)[0][0]  # noqa: E731
        p1 = f_land(0.0)
        # land with the rolling velocity of early stance plus a small forward-down heel velocity
        v1 = (f_land(1e-5) - p1) / 1e-5 + np.array(design.heel_velocity_m_s)
        a1 = np.array([0.0, 0.0])
        for k in range(2):
            out_a[..., k] = _quintic(p0[k], v0[k], a0[k], p1[k], v1[k], a1[k], T_sw, s)
        out_a[..., 1] += design.clearance_m * np.sin(np.pi * s) ** 2 * (1 - 0.3 * s)
        fb = lambda tt: stance_pitch(np.atleast_1d(tt))[0]  # noqa: E731
        bv0, ba0 = d_dt(fb, T_st)
        b = _quintic(b_to, bv0, ba0, b_hs, rate0, 0.0, T_sw, s)
        return out_a, b

    t = np.linspace(0.0, T, n)
    # stance leg: contact 0 at x = 0, tau = t; other leg: contact -L, tau = t + T (DS) then swing
    a_st, b_st = stance_ankle(t, 0.0)
    a_sw = np.empty_like(a_st)
    b_sw = np.empty_like(b_st)
    ds = t < T_ds
    a_sw[ds], b_sw[ds] = stance_ankle(t[ds] + T, -L)
    a_sw[~ds], b_sw[~ds] = swing(t[~ds] - T_ds, -L)
    # hip: forward at speed, lowest in the middle of double stance
    leg = p.thigh_length + p.shank_length
    x_h = design.speed_m_s * t + design.hip_offset * L
    phase = 2 * np.pi * (t - 0.5 * T_ds) / T
    # choose the mean hip height so that the most extended leg reaches 0.985 of its length
    best = None
    for y0 in np.linspace(0.6 * leg, leg + R, 800):
        y_h = y0 - design.hip_bob_m * np.cos(phase)
        hip = np.stack([x_h, y_h], axis=-1)
        ext = max(np.max(np.linalg.norm(hip - a_st, axis=-1)), np.max(np.linalg.norm(hip[ds] - a_sw[ds], axis=-1)))
        ok = ext <= design.leg_reach * leg
        if ok and design.swing_reach is not None:
            ok = np.max(np.linalg.norm(hip[~ds] - a_sw[~ds], axis=-1)) <= design.swing_reach * leg
        if ok:
            best = hip
    if best is None:
        raise ValueError("design: no hip height lets both legs reach the floor; shorten the step")
    hip = best
    bt_st, bs_st, _ = _ik(hip, a_st, p.thigh_length, p.shank_length)
    bt_sw, bs_sw, _ = _ik(hip, a_sw, p.thigh_length, p.shank_length)
    hat = np.full_like(t, design.trunk_lean_rad)
    q = np.zeros((n, 9))
    q[:, 0] = bs_st
    q[:, 1] = bt_st - bs_st
    q[:, 2] = bt_st - hat
    q[:, 3] = bt_sw - hat
    q[:, 4] = bt_sw - bs_sw
    q[:, 5] = b_sw - bs_sw
    q[:, 6] = b_st - bs_st
    q[:, 7] = 0.0
    q[:, 8] = 0.0
    return GaitTemplate(time=t, q=q, step_time_s=T, double_stance_s=T_ds, step_length_m=L, phi0=b_hs)
