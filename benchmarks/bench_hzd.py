"""Benchmark of slippipe.hzd on the demonstration gaits, with baselines measured in the same run.

Usage: ``python benchmarks/bench_hzd.py [--repeat N]``

Prints (best of ``repeat`` rounds):

- rho once after tabulation (``PoincareResult.rho_xi2``) vs the strongest
  baseline: one step of the 2-D zero dynamics integrated directly
  (``solve_ivp`` DOP853 on ``rhs_direct``, rtol 1e-10) and the same with the tables;
- one slip-phase integration (``SlipZeroDynamics.integrate``, tables) vs the same
  integration on the model at every step (``rhs_direct``);
- a 100-point recovery sweep (``sweep_chain``, no bisection) and one chain evaluation;
- the same sweep for a chain entered from a recorded double-stance slip (``entry``: S3 entry
  state scaled), and the slip-stick periodic gait's fixed point (``skating_fixed_point``);
- the one-off set-up: tables of the three gaits (``RecoveryChain``).

Goals (issue 13): rho < 1 ms, one slip phase < 50 ms, 100-point sweep < 10 s.
"""

from __future__ import annotations

import argparse
import time

from scipy.integrate import solve_ivp

from slippipe.hzd import RecoveryChain, check_invariance, demo_gaits
from slippipe.hzd.skating import skating_fixed_point
from slippipe.hzd.slip import SlipZeroDynamics
from slippipe.hzd.sweep import sweep_chain
from slippipe.model import from_height_mass


def best(fn, repeat, number=1):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    p = from_height_mass(1.75, 70.0)
    t0 = time.perf_counter()
    G = demo_gaits(p)
    chain = RecoveryChain(G.normal, G.slip, G.recovery, p, mu_slip=0.1, mu_floor=0.8, mu_slip_static=0.25)
    t_setup = time.perf_counter() - t0
    per = chain.periodic
    zd = chain.zd_normal
    g = G.normal
    x0 = 0.8 * per.fixed_point_xi2

    t_rho = best(lambda: per.rho_xi2(x0), args.repeat, number=2000)

    def ode(rhs):
        def end(t, x):
            return x[0] - g.theta_minus
        end.terminal = True
        return solve_ivp(rhs, (0, 3), [g.theta_plus, per.delta * x0], method="DOP853", rtol=1e-10, atol=1e-10,
                         events=end)
    t_ode_direct = best(lambda: ode(zd.rhs_direct), args.repeat)
    t_ode_table = best(lambda: ode(zd.rhs), args.repeat)

    szd = chain.slip_zd
    thd = 0.55 * per.fixed_point_xi2 / zd.I_minus
    r = check_invariance(G.normal, G.slip, p, thetadot_minus=thd, mu=0.1, leading="slide")
    q0 = r.q_plus.copy()
    q0[7] = 0.0
    s0 = szd.state_from_full(q0, r.qdot_plus)
    res = szd.integrate(s0)
    t_slip = best(lambda: szd.integrate(s0), args.repeat)

    def slip_direct():
        return solve_ivp(szd.rhs_direct, (0, res.duration), s0, method="DOP853", rtol=1e-10, atol=1e-12)
    t_slip_direct = best(slip_direct, 1)

    t_chain = best(lambda: chain.evaluate(x0, dense=False), args.repeat)
    t0 = time.perf_counter()
    sw = sweep_chain(chain, kind="xi2", value_range=(0.4, 1.4), n=100, refine=False)
    t_sweep = time.perf_counter() - t0

    # chain entered in S3 (a recorded double-stance slip): the state the slip impact gives at 0.8 xi2*
    r8 = check_invariance(G.normal, G.slip, p, thetadot_minus=x0 / zd.I_minus, mu=0.1, leading="slide")
    entry = (G.slip.theta_plus, float(G.slip.c @ r8.qdot_plus[:7]), float(r8.qdot_plus[7]))
    echain = RecoveryChain(G.normal, G.slip, G.recovery, p, mu_slip=0.1, mu_floor=0.8, mu_slip_static=0.25,
                           entry=entry)
    t0 = time.perf_counter()
    esw = sweep_chain(echain, kind="xi2", value_range=(0.4, 1.4), n=100, refine=False)
    t_esweep = time.perf_counter() - t0
    # slip-stick periodic gait (every touchdown slides, mu 0.05; static 0.4)
    kzd = SlipZeroDynamics(G.normal, p, mu=0.05)
    rk = check_invariance(G.normal, G.normal, p, thetadot_minus=0.72, mu=0.05, leading="slide")
    qk = rk.q_plus.copy()
    qk[7] = 0.0
    guess = kzd.state_from_full(qk, rk.qdot_plus)[[1, 3]]
    t0 = time.perf_counter()
    sk = skating_fixed_point(G.normal, p, mu=0.05, mu_static=0.4, guess=guess, szd=kzd)
    t_skate = time.perf_counter() - t0

    print(f"slippipe.hzd benchmark (demonstration gaits; best of {args.repeat})")
    print(f"  set-up (tables of 3 gaits + periodic map): {t_setup * 1e3:8.1f} ms")
    print(f"  rho once (after tabulation):               {t_rho * 1e6:8.1f} us   goal < 1000 us")
    print(f"    baseline: one step of the 2-D ZD, direct ODE  {t_ode_direct * 1e3:8.1f} ms  "
          f"(ratio {t_ode_direct / t_rho:,.0f}x); tabulated ODE {t_ode_table * 1e3:.1f} ms "
          f"(ratio {t_ode_table / t_rho:,.0f}x)")
    print(f"  one slip phase ({res.event}, {res.duration:.3f} s):          {t_slip * 1e3:8.1f} ms    goal < 50 ms")
    print(f"    baseline: same phase on the model every step  {t_slip_direct * 1e3:8.1f} ms  "
          f"(ratio {t_slip_direct / t_slip:.1f}x)")
    print(f"  one recovery chain evaluation:             {t_chain * 1e3:8.1f} ms")
    print(f"  100-point sweep:                           {t_sweep:8.2f} s     goal < 10 s "
          f"({sw.message})")
    print(f"  100-point sweep, chain entered in S3:      {t_esweep:8.2f} s     goal < 10 s ({esw.message})")
    print(f"  slip-stick periodic gait, Newton:          {t_skate * 1e3:8.1f} ms   ({sk.message}, "
          f"{sk.n_iter} iterations)")


if __name__ == "__main__":
    main()
