"""The double stance's start state and whether it may be pinned: the momentum of a line after the strike, sliding feet."""

from __future__ import annotations

import numpy as np

from slippipe.model import fast as _k  # unchecked fast path (slippipe.model.fast)

__all__ = ["DS_START_FRAMES", "SLIDE_UNPIN_M", "momentum_line_start", "sliding_foot"]


#: A recorded slide of at least this much (m; the /slips class boundary of a microslip) during a double stance
#: that validate models as both feet sticking (S2) keeps the measured forces from pinning it.
SLIDE_UNPIN_M = 0.01


def sliding_foot(ph, data) -> str:
    """Why an S2 should not be pinned: a recorded slide of either foot over at least half of it, or "".

    The events stage makes a model slip (S3/S4) only of slides of 3 cm and more; a shorter one (a microslip, 1-3
    cm) stays in an S2. Measured on the 2026-12-25 battery: the S2 after each slip-recovery strike is the truth's
    S4i (the leading foot slides 1.7-2.8 cm), and pinned by the forces the sticking model gains 13-19 % of xi2
    where the recording loses 2-8 % (docs/validate.md, "Sliding double stances are not pinned").
    """
    dur = max(ph.t1 - ph.t0, 1e-9)
    for sl in data.slides:
        overlap = min(ph.t1, float(sl["t_end"])) - max(ph.t0, float(sl["t_start"]))
        d = abs(float(sl.get("distance_m", 0.0)))
        if overlap >= 0.5 * dur and d >= SLIDE_UNPIN_M:
            return (f"the {sl['side']} foot slides {100 * d:.1f} cm over {float(sl['t_start']):.3f}-"
                    f"{float(sl['t_end']):.3f} s in this double stance (a /slips slide, not a model slip)")
    return ""


#: Frames of a double stance (from its strike frame) whose straight-line fit gives its start momentum.
DS_START_FRAMES = 4


def momentum_line_start(t, q, qd, p, n: int = DS_START_FRAMES) -> np.ndarray:
    """Start rates of a double stance: ``qd`` with the q1 rate set to the momentum of a line fit after the strike.

    The ingest's zero-lag low-pass filter spreads the strike's velocity jump over the frames on both sides,
    so the one-sided difference at the strike frame misses ``xi2`` (the momentum conjugate to q1, what the
    impact sets). A least-squares line through the first ``n`` frames of each coordinate gives rates whose
    ``xi2 = D_e[0, :7] qdot`` is the estimate; only the q1 rate is changed to reach it (the joint rates of the
    difference are nearer the truth's: docs/validate.md, "The double stance's start state").

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        The phase's frame times, s (the strike frame first).
    q : numpy.ndarray, shape (N, 7)
        Its measured coordinates, rad.
    qd : numpy.ndarray, shape (7,)
        The rates at the first frame, rad/s.
    p : BipedParams
    n : int
        Frames of the line (at least 2).

    Returns
    -------
    numpy.ndarray, shape (7,)
        ``qd`` with the q1 rate replaced; ``qd`` itself where the phase has fewer than ``n`` finite frames.
    """
    t = np.asarray(t, dtype=float)[:n]
    q = np.asarray(q, dtype=float)[:n]
    qd = np.asarray(qd, dtype=float).copy()
    if t.size < max(n, 2) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        return qd
    slope = np.polyfit(t - t[0], q, 1)[0]
    q9 = np.zeros(9)
    q9[:7] = q[0]
    row = _k.dynamics_terms(q9, np.zeros(9), p.array)[0][0, :7]
    qd[0] += float(row @ (slope - qd)) / row[0]
    return qd
