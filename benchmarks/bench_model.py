"""Benchmark of slippipe.model: compiled kernels vs the plain-numpy reference, same run.

Usage: ``python benchmarks/bench_model.py [--repeat N]``

Prints, per evaluation (best of ``repeat`` timing rounds, in microseconds):

- D, C, G of the 9-DOF model (``dynamics_terms`` vs ``reference.dynamics_terms_reference``);
- one 7-DOF single-stance right-hand side (``single_stance_rhs`` vs the reference);
- one heel-strike impact map (``impact_map`` with a fixed outcome and with the
  automatic outcome rule, vs ``reference.heel_strike_reference``, which solves
  the same 2-row Eq. 6 system without checks or relabeling);
- extras: a double-stance contact solve with checks and the fast contact RHS.

Targets (issue 6): D, C, G <= 20 us; single-stance RHS <= 40 us.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit

import numpy as np
from scipy.optimize import brentq

from slippipe.model import (
    contact_rhs,
    contact_solve,
    contact_vectors,
    dynamics_terms,
    from_height_mass,
    impact_map,
    single_stance_rhs,
)
from slippipe.model.reference import (
    dynamics_terms_reference,
    heel_strike_reference,
    single_stance_rhs_reference,
)


def best_us(fn, repeat: int, target_s: float = 0.2) -> float:
    """Best time per call in microseconds over ``repeat`` rounds of ~target_s each."""
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    number = max(1, int(target_s / one))
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def touchdown_state(p):
    q = np.zeros(9)
    q[[0, 1, 4, 5, 6]] = [-0.25, 0.05, 0.1, -0.1, 0.15]
    q[2] = q[0] + q[1] - 0.05

    def clearance(q4):
        qq = q.copy()
        qq[3] = q4
        return contact_vectors(qq, p)[1][1]

    q[3] = brentq(clearance, 0.0, 0.6)
    qd = np.zeros(9)
    qd[:7] = [-1.5, 0.3, -0.4, -1.0, -0.5, 0.6, -3.0]
    return q, qd


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timing rounds per figure (default 7)")
    args = parser.parse_args(argv)
    p = from_height_mass(1.75, 70.0)
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-1, 1, 7), [0.0, 0.0]])
    qd = rng.normal(0, 2, 9)
    x = np.concatenate([q[:7], qd[:7]])
    u = rng.normal(0, 20, 6)
    qi, qdi = touchdown_state(p)

    t0 = time.perf_counter()
    dynamics_terms(q, qd, p)
    single_stance_rhs(x, u, p)
    impact_map(qi, qdi, p, mu=0.6)
    contact_rhs(np.concatenate([q, qd]), u, p, mode="S2")
    first = time.perf_counter() - t0

    rows = [
        ("D, C, G (9-DOF)", lambda: dynamics_terms(q, qd, p), lambda: dynamics_terms_reference(q, qd, p), 20.0),
        ("single-stance RHS (7-DOF)", lambda: single_stance_rhs(x, u, p),
         lambda: single_stance_rhs_reference(x, u, p), 40.0),
        ("impact map, fixed outcome", lambda: impact_map(qi, qdi, p, mu=0.6, leading="stick", trailing="free"),
         lambda: heel_strike_reference(qi, qdi, p), None),
        ("impact map, auto rule", lambda: impact_map(qi, qdi, p, mu=0.6),
         lambda: heel_strike_reference(qi, qdi, p), None),
    ]
    out = sys.stdout
    out.write(f"first calls (numba cache load or compile): {first:.2f} s\n")
    out.write(f"{'evaluation':30s} {'slippipe us':>12s} {'numpy ref us':>13s} {'ratio':>7s} {'target':>8s}\n")
    for name, fast, ref, target in rows:
        tf = best_us(fast, args.repeat)
        tr = best_us(ref, args.repeat)
        tgt = f"<= {target:.0f}" if target else "-"
        flag = "" if target is None or tf <= target else "  MISSED"
        out.write(f"{name:30s} {tf:12.1f} {tr:13.1f} {tr / tf:6.1f}x {tgt:>8s}{flag}\n")
    xs = np.concatenate([q, qd])
    extras = [
        ("contact_solve S2 (checks)", lambda: contact_solve(q, qd, u, p, mode="S2", mu=1.0)),
        ("contact_rhs S2 (fast)", lambda: contact_rhs(xs, u, p, mode="S2")),
    ]
    for name, fn in extras:
        out.write(f"{name:30s} {best_us(fn, args.repeat):12.1f}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
