"""Scoring detected gait events against reference events.

Used to check kinematic events against force-plate events within a trial
(:func:`slippipe.gait.events.compute_events` reports the bias) and to score
detectors against hand-set events (``docs/accuracy.md``).

Matching is greedy and one-to-one, per (kind, side): each reference event,
in time order, takes the nearest unmatched detection of the same kind and
side within ``tolerance_s``. Detections left over *inside the span of the
references* (from the first reference minus the tolerance to the last plus
the tolerance) are *extra*: hand-set events usually cover only part of a
trial, and detections outside that part cannot be judged.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..trial import Event

__all__ = ["EventScore", "match_events"]


@dataclass(frozen=True)
class EventScore:
    """Outcome of :func:`match_events`.

    Parameters
    ----------
    n_reference : int
        Reference events.
    n_matched : int
        References matched by a detection within the tolerance.
    n_extra : int
        Unmatched detections inside the span of the references.
    errors_s : dict of str to ndarray
        Signed errors (detected - reference), s, per kind
        (``"foot_strike"``, ``"foot_off"``).
    tolerance_s : float
        Matching tolerance, s.
    """

    n_reference: int
    n_matched: int
    n_extra: int
    errors_s: dict[str, np.ndarray] = field(default_factory=dict)
    tolerance_s: float = 0.06

    def all_errors(self) -> np.ndarray:
        """All signed errors, s."""
        parts = [np.asarray(v, dtype=float) for v in self.errors_s.values()]
        return np.concatenate(parts) if parts else np.zeros(0)

    @property
    def mean_abs_error_s(self) -> float:
        """Mean absolute error of the matched events, s (NaN without any)."""
        e = self.all_errors()
        return float(np.mean(np.abs(e))) if e.size else float("nan")

    def bias_s(self, kind: str) -> float:
        """Mean signed error of one kind, s (NaN without any)."""
        e = np.asarray(self.errors_s.get(kind, []), dtype=float)
        return float(np.mean(e)) if e.size else float("nan")

    def __add__(self, other: "EventScore") -> "EventScore":
        kinds = set(self.errors_s) | set(other.errors_s)
        return EventScore(self.n_reference + other.n_reference, self.n_matched + other.n_matched,
                          self.n_extra + other.n_extra,
                          {k: np.concatenate([np.asarray(self.errors_s.get(k, []), dtype=float),
                                              np.asarray(other.errors_s.get(k, []), dtype=float)]) for k in kinds},
                          self.tolerance_s)

    def to_attrs(self) -> dict[str, object]:
        """JSON-able summary (errors in s)."""
        out: dict[str, object] = {"n_reference": self.n_reference, "n_matched": self.n_matched,
                                  "n_extra": self.n_extra, "tolerance_s": self.tolerance_s,
                                  "mean_abs_error_s": self.mean_abs_error_s}
        for k, e in self.errors_s.items():
            e = np.asarray(e, dtype=float)
            out[k] = {"n": int(e.size), "bias_s": float(np.mean(e)) if e.size else float("nan"),
                      "sd_s": float(np.std(e, ddof=1)) if e.size > 1 else float("nan")}
        return out


def match_events(detected: Iterable[Event], reference: Sequence[Event], *, tolerance_s: float = 0.06,
                 kinds: Sequence[str] = ("foot_strike", "foot_off")) -> EventScore:
    """Match detected events to reference events of the same kind and side.

    Parameters
    ----------
    detected, reference : iterable of Event
        Events with ``kind`` in `kinds` and ``side`` ``"left"``/``"right"``;
        others are ignored.
    tolerance_s : float, default 0.06
        Largest |detected - reference| of a match, s.
    kinds : sequence of str, default ("foot_strike", "foot_off")
        Kinds scored.

    Returns
    -------
    EventScore
    """
    det = [e for e in detected if e.kind in kinds]
    ref = [e for e in reference if e.kind in kinds]
    if not ref:
        return EventScore(0, 0, 0, {k: np.zeros(0) for k in kinds}, tolerance_s)
    lo = min(e.time for e in ref) - tolerance_s
    hi = max(e.time for e in ref) + tolerance_s
    errors: dict[str, list[float]] = {k: [] for k in kinds}
    n_matched = n_extra = 0
    for kind in kinds:
        for side in ("left", "right"):
            d = sorted(e.time for e in det if e.kind == kind and e.side == side)
            r = sorted(e.time for e in ref if e.kind == kind and e.side == side)
            used = [False] * len(d)
            for tr in r:
                best, bj = tolerance_s, -1
                for j, td in enumerate(d):
                    if not used[j] and abs(td - tr) <= best:
                        best, bj = abs(td - tr), j
                if bj >= 0:
                    used[bj] = True
                    errors[kind].append(d[bj] - tr)
                    n_matched += 1
            n_extra += sum(1 for j, td in enumerate(d) if not used[j] and lo <= td <= hi)
    return EventScore(len(ref), n_matched, n_extra, {k: np.asarray(v) for k, v in errors.items()}, tolerance_s)
