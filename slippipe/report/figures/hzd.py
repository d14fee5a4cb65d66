"""Hybrid-zero-dynamics figures: phase portraits (Figs. 10-11), Poincaré map (Eqs. 35-37), recovery sweep."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ._base import _el, _figure, _figure_axes, _note, _styled


# ------------------------------------------------------------------------------------------------
# Figs. 10-11: zero dynamics
# ------------------------------------------------------------------------------------------------

def _impact_breaks(theta: np.ndarray, *others: np.ndarray):
    """NaN inserted where theta jumps back (an impact resets the phase variable): no line across an impact."""
    th = np.asarray(theta, float)
    if th.size < 3:
        return (th, *[np.asarray(o, float) for o in others])
    d = np.abs(np.diff(th))
    typical = float(np.nanmedian(d)) if np.isfinite(d).any() else 0.0
    cut = np.flatnonzero(d > max(0.05, 10.0 * typical)) + 1
    return tuple(np.insert(np.asarray(a, float), cut, np.nan) for a in (th, *others))


def _portrait_handles(portraits):
    styles = {"measured": dict(ls="none", marker="o", ms=2.5, mfc="none", color="#d62728"),
              "predicted": dict(ls="-", lw=1.3, color="#1f77b4")}
    return styles


@_styled
def plot_phase_portrait_2d(portraits: Mapping[str, Mapping[str, np.ndarray]], *,
                           fixed_point_xi2: float | None = None, zeta_min: float | None = None,
                           sweep: Sequence[Mapping[str, np.ndarray]] = (), verdict: str | None = None) -> Figure:
    """Zero-dynamics phase portrait in the (theta, xi2) plane (paper Figs. 10b, 11b).

    Parameters
    ----------
    portraits : mapping of str to mapping
        ``"measured"`` and/or ``"predicted"``: ``theta`` (n,) rad, ``xi2`` (n,) kg*m^2/s.
    fixed_point_xi2 : float, optional
        Pre-impact xi2 of the periodic orbit (fixed point of the Poincaré map), kg*m^2/s.
    zeta_min : float, optional
        Lower bound of the invariant region R (zeta = xi2^2 / 2 > zeta_min, Eq. 37), (kg*m^2/s)^2;
        drawn as the recovery boundary xi2 = -sqrt(2 zeta_min) (forward walking has xi2 < 0).
    sweep : sequence of mapping, default ()
        Extra trajectories with ``theta``, ``xi2`` and ``verdict`` (success/failure).
    verdict : str, optional
        The hzd stage's periodic verdict (``/hzd`` attr ``verdict``), shown in the title.

    Returns
    -------
    Figure
    """
    fig, ax = _figure_axes("phase_portrait_2d", 3.6, 3.2, dict(left=0.62, bottom=0.55, top=0.28))
    st = _portrait_handles(portraits)
    for name, p in portraits.items():
        _el(ax.plot(*_impact_breaks(p["theta"], p["xi2"]), label=name, **st.get(name, {})), f"{name}_portrait")
    for s in sweep:
        ok = str(s.get("verdict", "")) == "success"
        _el(ax.plot(s["theta"], s["xi2"], "-" if ok else "--", color="k" if ok else "red", lw=0.8), "sweep")
    if fixed_point_xi2 is not None and np.isfinite(fixed_point_xi2):
        _el(ax.axhline(fixed_point_xi2, color="#2ca02c", lw=1.0, ls="-.",
                       label=f"fixed point xi2* = {fixed_point_xi2:.3g}"), "fixed_point")
    if zeta_min is not None and np.isfinite(zeta_min) and zeta_min >= 0:
        xb = -np.sqrt(2 * zeta_min)
        _el(ax.axhline(xb, color="k", lw=1.0, ls=":", label=f"recovery boundary (R): xi2 = {xb:.3g}"),
            "recovery_boundary")
    ax.axhline(0, color="0.4", lw=0.5)
    if not portraits:
        _note(ax, "no portrait stored under /hzd/portrait")
    ax.set_xlabel("theta = xi1 (rad)")
    ax.set_ylabel("xi2 (kg m^2/s)")
    ax.set_title("(b) zero dynamics, 2-D" + (f": {verdict}" if verdict else ""), loc="left")
    ax.legend(loc="best", frameon=False)
    return fig


@_styled
def plot_phase_portrait_3d(portraits: Mapping[str, Mapping[str, np.ndarray]], *, verdict: str | None = None) -> Figure:
    """Zero-dynamics phase portrait in (theta, xi2, x_s) (paper Figs. 10a, 11a).

    Parameters
    ----------
    portraits : mapping of str to mapping
        ``"measured"`` / ``"predicted"``: ``theta`` (n,) rad, ``xi2`` (n,) kg*m^2/s, ``x_s`` (n,) m
        (zeros or absent without slip).
    verdict : str, optional
        The hzd stage's periodic verdict (``/hzd`` attr ``verdict``), shown in the title.

    Returns
    -------
    Figure
    """
    fig = _figure(3.8, 3.5, left=0.0, right=0.3, bottom=0.05, top=0.25)
    ax = fig.add_subplot(projection="3d")
    st = _portrait_handles(portraits)
    for name, p in portraits.items():
        th = np.asarray(p["theta"], float)
        xs = np.asarray(p.get("x_s", np.zeros_like(th)), float)
        th, xi, xs = _impact_breaks(th, p["xi2"], xs)
        _el(ax.plot(th, xi, xs * 100, label=name, **dict(st.get(name, {}))), f"{name}_portrait")
    ax.set_xlabel("theta (rad)")
    ax.set_ylabel("xi2 (kg m^2/s)")
    ax.set_zlabel("slip x_s (cm)", labelpad=6)
    ax.set_box_aspect(None, zoom=0.82)
    ax.set_title("(a) zero dynamics, 3-D" + (f": {verdict}" if verdict else ""), loc="left")
    if portraits:
        ax.legend(loc="upper left", frameon=False)
    return fig


@_styled
def plot_poincare_map(*, fixed_point_xi2: float, multiplier: float, zeta_min: float | None = None,
                      xi2_start: float | None = None, n_iter: int = 8, delta: float | None = None,
                      F_minus: float | None = None, V_minus: float | None = None,
                      verdict: str | None = None) -> Figure:
    """Restricted Poincaré map in zeta = xi2^2/2 with its fixed point and a cobweb (model.md §4.2).

    With no impact input the map is affine in zeta, ``rho(zeta) = zeta* + m (zeta - zeta*)``, with slope
    ``m = delta^2 / F^-``, which equals d rho / d xi2 at the fixed point (Eq. 36): the stored fixed point
    and multiplier define it exactly.

    Parameters
    ----------
    fixed_point_xi2 : float
        Pre-impact xi2 of the fixed point, kg*m^2/s.
    multiplier : float
        d rho / d xi2 at the fixed point (1).
    zeta_min : float, optional
        Invariant region R = {zeta > zeta_min} (Eq. 37).
    xi2_start : float, optional
        Start of the cobweb (e.g. the measured pre-impact xi2); default 1.5 x the fixed point.
    n_iter : int, default 8
        Cobweb iterations.
    delta, F_minus, V_minus : float, optional
        The map's own terms, ``rho(zeta) = (delta^2 zeta - V^-) / F^-`` (model.md §4.2); when all three
        are given the map is drawn from them (its slope and fixed point then check the stored ones).
    verdict : str, optional
        The hzd stage's verdict (``/hzd`` attr ``verdict``: ``stable``, ``unstable``, ``no fixed point``,
        ``inadmissible``, ``not analysable``), shown in the title; default: ``stable`` when
        ``|multiplier| < 1`` else ``unstable`` (older files).

    Returns
    -------
    Figure
    """
    zs = 0.5 * fixed_point_xi2 ** 2
    m = float(multiplier)
    exact = all(v is not None and np.isfinite(v) for v in (delta, F_minus, V_minus)) and F_minus != 0
    if exact:
        m_map = delta ** 2 / F_minus
        zs_map = V_minus / (delta ** 2 - F_minus) if delta ** 2 != F_minus else np.nan
    z0 = 0.5 * (xi2_start if xi2_start is not None and np.isfinite(xi2_start) else 1.5 * fixed_point_xi2) ** 2
    hi = max(2.0 * zs, 1.3 * z0, 1e-12)
    z = np.linspace(0.0, hi, 200)
    rho = (delta ** 2 * z - V_minus) / F_minus if exact else zs + m * (z - zs)

    def step(zk):
        return (delta ** 2 * zk - V_minus) / F_minus if exact else zs + m * (zk - zs)

    fig, ax = _figure_axes("poincare_map", 3.6, 3.2, dict(left=0.62, bottom=0.55, top=0.28))
    _el(ax.plot(z, rho, "-", color="#1f77b4", lw=1.3,
                label=f"rho (slope {m_map if exact else m:.3g})" + (" from delta, F-, V-" if exact else "")), "map")
    if exact and not (np.isclose(m_map, m, rtol=1e-6) and np.isclose(zs_map, zs, rtol=1e-6)):
        ax.text(0.02, 0.02, f"inconsistent: stored multiplier {m:.4g}, fixed point zeta* {zs:.4g}",
                transform=ax.transAxes, fontsize=6.5, color="red")
    _el(ax.plot(z, z, "-", color="0.5", lw=0.8, label="identity"), "identity")
    _el(ax.plot([zs], [zs], "o", color="#2ca02c", ms=6, label=f"fixed point zeta* = {zs:.3g}"), "fixed_point")
    path_x, path_y = [z0], [z0]
    zk = z0
    for _ in range(n_iter):
        zn = step(zk)
        path_x += [zk, zn]
        path_y += [zn, zn]
        zk = zn
    # from the measured start on the identity, down to the map, across to the identity, ...; above the map line
    _el(ax.plot(path_x, path_y, "-", color="#d62728", lw=1.0, zorder=3, label="iterates"), "iterates")
    ax.plot([z0], [z0], "o", color="#d62728", ms=3.5, mfc="white", zorder=4)
    if zeta_min is not None and np.isfinite(zeta_min):
        _el(ax.axvspan(zeta_min, hi, color="#2ca02c", alpha=0.08, lw=0, label="invariant region R"),
            "invariant_region")
        ax.axvline(zeta_min, color="k", ls=":", lw=1.0)
    verdict = str(verdict) if verdict else ("stable" if abs(m) < 1 else "unstable")
    ax.set_title(f"Poincaré map ({verdict}, |m| = {abs(m):.3g})", loc="left")
    ax.set_xlabel("zeta- = xi2-^2/2 before impact (kg^2 m^4/s^2)")
    ax.set_ylabel("rho(zeta-) (kg^2 m^4/s^2)")
    ax.set_xlim(0, hi)
    ax.set_ylim(0, hi)
    ax.legend(loc="upper left", frameon=False)
    return fig


@_styled
def plot_recovery_sweep(value: np.ndarray, verdict: Sequence[str], zeta_final: np.ndarray, *,
                        parameter: str = "b_n", zeta_min: float | None = None,
                        boundaries: Sequence[float] | None = None) -> Figure:
    """Slip-recovery sweep: final zeta against the swept impact parameter, coloured by verdict.

    Parameters
    ----------
    value : ndarray, shape (n,)
        Swept parameter (``b_n`` or pre-slip ``xi2``), in its stored unit.
    verdict : sequence of str, length n
        ``"success"`` or ``"failure"``.
    zeta_final : ndarray, shape (n,)
        zeta at the end of the chain, (kg*m^2/s)^2 (NaN after a failure).
    parameter : str, default "b_n"
        Name of the swept parameter (axis label).
    zeta_min : float, optional
        Invariant region bound.
    boundaries : sequence of float, optional
        Stored recovery boundaries (refined by the sweep); default: midpoints between neighbouring
        values of different verdict.

    Returns
    -------
    Figure
    """
    value = np.asarray(value, float)
    zf = np.asarray(zeta_final, float)
    ok = np.array([str(v) == "success" for v in verdict])
    fig, ax = _figure_axes("recovery_sweep", 3.6, 3.0, dict(left=0.62, bottom=0.5, top=0.28))
    _el(ax.plot(value[ok], zf[ok], "o", color="#1f77b4", ms=3.5, label="recovered"), "recovered")
    fail_y = np.where(np.isfinite(zf[~ok]), zf[~ok], 0.0)
    _el(ax.plot(value[~ok], fail_y, "x", color="#d62728", ms=4, label="failed"), "failed")
    order = np.argsort(value)
    okv = ok[order]
    if boundaries is None:
        boundaries = [0.5 * (value[order][i] + value[order][i + 1]) for i in np.flatnonzero(okv[1:] != okv[:-1])]
    for b in np.asarray(boundaries, dtype=float).ravel():
        if not np.isfinite(b):
            continue
        _el(ax.axvline(b, color="k", ls="--", lw=1.0), "boundary")
        ax.annotate(f"boundary {b:.3g}", (b, ax.get_ylim()[1]), fontsize=7, va="top", ha="left",
                    xytext=(2, -2), textcoords="offset points")
    if zeta_min is not None and np.isfinite(zeta_min):
        _el(ax.axhline(zeta_min, color="k", ls=":", lw=1.0, label="zeta_min (R)"), "zeta_min")
    ax.set_xlabel(f"{parameter}")
    ax.set_ylabel("final zeta (kg^2 m^4/s^2)")
    ax.set_title("slip-recovery boundary", loc="left")
    ax.legend(loc="best", frameon=False)
    return fig


