"""The scenario names, rates, option error and small helpers shared by the rooms of ``slippipe simulate``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SlippipeError
from ..model import BipedParams, contact_vectors
from .hybrid import HybridLog

__all__ = ["SCENARIOS", "SimulatedTrial", "SimulationError", "SIM_RATE_HZ", "MOCAP_RATE_HZ", "LOG_RATE_HZ"]

#: Scenario name -> one-line description.
SCENARIOS = {
    "walk": "level walking on a dry floor (mu 0.8), about 1.2 m/s and 28 % double stance, two force plates",
    "slip-recovery": "heel strike on a slippery patch (mu 0.03): the heel slides about 6.6 cm, S1 -> S4 -> S3 -> S1, recovered",
    "slip-fall": "heel strike on a long, very slippery patch (mu about 0.02): the recovery fails, harness catch",
    "skating": "walking on ice (mu 0.05 everywhere): the periodic orbit of the slippery-floor closed loop, every "
               "stance slides",
}

#: Analog label, noise (N, s.d.) and the largest zero offset (N) of the harness load cell in every C3D, and the salt
#: of its own noise generator.
HARNESS_LABEL = "Harness"
HARNESS_NOISE_N = 1.0
HARNESS_OFFSET_N = 5.0
HARNESS_SEED_SALT = 2025
SIM_RATE_HZ = 500.0
MOCAP_RATE_HZ = 100.0
LOG_RATE_HZ = 1000.0
#: A walk captured for at least this long (s) is recorded on a long walkway with a force-plate pair near each
#: end (four plates) instead of one pair in the middle, so that the clock sync has evidence at both ends.
LONG_WALKWAY_S = 10.0


class SimulationError(SlippipeError, ValueError):
    """Bad simulate option."""


@dataclass(frozen=True)
class SimulatedTrial:
    """Files written by :func:`simulate_trial` and the truth they were made from.

    Attributes
    ----------
    c3d : Path
        Motion-capture file.
    forcelog : Path
        In-shoe force log (CSV; its JSON sidecar is next to it).
    truth : Path
        Truth file (JSON).
    truth_data : dict
        Contents of the truth file.
    """

    c3d: Path
    forcelog: Path
    truth: Path
    truth_data: dict = field(repr=False)


def _bids_stem(subject: str, task: str, run: int) -> str:
    return f"sub-{subject}_ses-01_task-{task}_run-{run:02d}"


def _slip_coordinate(log: HybridLog, p: BipedParams) -> dict:
    """Model-consistent slip coordinate of each physical foot per sample (m; NaN in swing).

    A foot that stays on the floor from one sample to the next keeps a continuous coordinate: when its rolling
    reference ``phi0`` changes meanwhile (the collapse after a failure, where a foot lifts under the other's impact
    and lands again within a sample, and its landing impact resets ``phi0``), ``foot_radius * (phi0 - phi0_before)``
    is added from there on. Without it the coordinate jumps by ``foot_radius`` times the change while the contact
    point stays put (measured 2026-12-25: 9.4 cm in 2 ms, "47 m/s", on a 1.95 m slip-fall whose contact points
    moved at most 1.9 m/s). A foot back on the floor after a swing starts afresh.
    """
    n = len(log.time)
    out = {"left": np.full(n, np.nan), "right": np.full(n, np.nan)}
    phi0 = {"left": np.full(n, np.nan), "right": np.full(n, np.nan)}
    for i in range(n):
        q = log.q[i]
        _, g_sw = contact_vectors(q, p, phi0_st=log.phi0[i, 0], phi0_sw=log.phi0[i, 1])
        st = "right" if log.stance_right[i] else "left"
        sw = "left" if st == "right" else "right"
        out[st][i], phi0[st][i] = q[7], log.phi0[i, 0]
        if log.mode[i] not in ("S1", "S3"):
            out[sw][i], phi0[sw][i] = g_sw[0], log.phi0[i, 1]
    for side, xs in out.items():
        step = np.diff(phi0[side])
        jump = np.flatnonzero(np.isfinite(step) & (step != 0.0))
        for j in jump:
            k = np.flatnonzero(~np.isfinite(xs[j + 1:]))
            end = j + 1 + (k[0] if k.size else n)
            xs[j + 1:end] += p.foot_radius * step[j]
    return out


def _r(a, nd=6):
    """Round for JSON (floats with nd significant decimals)."""
    return np.round(np.asarray(a, dtype=float), nd).tolist()
