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
- the one-off set-up: tables of the three gaits (``RecoveryChain``);
- the slip tables' model terms of one gait (``slip_terms`` on the 1201-point grid of ``SlipZeroDynamics``, one
  compiled loop) vs the loop of checked model calls it replaced, and the touchdown search (``touchdown_end``);
- one closed-loop double stance of the map through the double stance (the ``law="qp"`` controller, RK4 steps
  of 4 ms; the first recorded double stance of raw/sub-sim01's truth), interleaved: the map's loop
  (``hzd.double_stance._closed_loop`` with the compiled law, the default), the same loop with the numpy law (bit for
  bit the generic loop), the generic :func:`simulate_hybrid` numpy loop (what validate uses) and its opt-in
  compiled path (``compiled_qp=True``, ``SLIPPIPE_COMPILED_HZD=1``).

Goals (issue 13): rho < 1 ms, one slip phase < 50 ms, 100-point sweep < 10 s.
"""

from __future__ import annotations

import argparse
import time

from scipy.integrate import solve_ivp

from slippipe.hzd import RecoveryChain, check_invariance, demo_gaits
from slippipe.hzd.impacts import touchdown_end
from slippipe.hzd.skating import skating_fixed_point
from slippipe.hzd.slip import SlipZeroDynamics, slip_terms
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


def slip_terms_checked(gait, p, th, mu, s):
    """Baseline: the slip tables' terms by checked model calls at each grid point (before the compiled loop)."""
    import numpy as np

    from slippipe import model as m

    qs, dqs = gait.q(th), gait.dq(th)
    out = np.empty((th.size, 5))
    zero, ex = np.zeros(9), np.zeros(9)
    ex[7] = 1.0
    for i in range(th.size):
        q, w = np.zeros(9), np.zeros(9)
        q[:7], w[:7] = qs[i], dqs[i]
        D, _, G = m.dynamics_vectors(q, zero, p)
        out[i, 0] = D[0, :7] @ dqs[i]
        out[i, 1] = (D[7, :7] + mu * s * D[8, :7]) @ dqs[i]
        out[i, 2] = m.kinetic_energy_gradient(q, w, p)[0]
        out[i, 3] = m.kinetic_energy_gradient(q, w + ex, p)[0]
        out[i, 4] = m.kinetic_energy_gradient(q, ex, p)[0]
    return out


def double_stance_times(repeat: int):
    """Seconds of one closed-loop double stance by each loop (best of ``repeat``, dict), or None without raw/."""
    import json
    from pathlib import Path

    import numpy as np

    from slippipe.control.constraints import DEFAULT_C, VirtualConstraint
    from slippipe.control.fit import fit_eq9, trapezoid_weights
    from slippipe.control.hybrid import HybridOptions, PhaseSpec, simulate_hybrid
    from slippipe.model import BipedParams

    truth = (Path(__file__).resolve().parents[1] / "raw" / "sub-sim01" / "ses-01" / "motion"
             / "sub-sim01_ses-01_task-walk_run-01_truth.json")
    if not truth.exists():
        return None
    d = json.loads(truth.read_text())
    p = BipedParams.from_dict(d["model_parameters"])
    t, q, mode = (np.array(d["frames"][k]) for k in ("time_s", "q_rad", "mode"))
    i0 = int(np.argmax(mode == "S2"))
    i1 = i0 + int(np.argmax(mode[i0:] != "S2"))
    s = (t[i0:i1 + 1] - t[i0]) / (t[i1] - t[i0])
    alpha = fit_eq9(s, q[i0:i1 + 1, :7], order=7, gamma=3e-5, weights=trapezoid_weights(s)).alpha
    T = float(t[i1] - t[i0])
    vc = VirtualConstraint(H0=np.eye(7), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T, phase="S2",
                           mode="S2", parametrization="time", alpha_all=alpha)
    q0, qd0 = np.zeros(9), np.zeros(9)
    q0[:7], qd0[:7] = vc.h_d(0.0), vc.dh_d(0.0)
    spec = PhaseSpec(name="S2", kind="S2", mode="S2", t_start=0.0, t_end=T, stance_side="left", constraint=vc,
                     q0=q0, qdot0=qd0, law="qp", torque_weights=np.full(6, 1e-4), unload_swing=True)
    from slippipe.hzd import double_stance as dsm

    opts = HybridOptions(dt=4e-3, restart=False)

    def lean(kernel):
        def run():
            saved = dsm.KERNEL_LAW
            dsm.KERNEL_LAW = kernel
            try:
                return dsm._closed_loop(spec, p, opts)
            finally:
                dsm.KERNEL_LAW = saved
        return run

    runs = {"compiled_qp": lambda: simulate_hybrid([spec], p, options=HybridOptions(dt=4e-3, restart=False,
                                                                                  compiled_qp=True)),
            "generic": lambda: simulate_hybrid([spec], p, options=opts), "lean numpy": lean(False),
            "lean kernel": lean(True)}
    for f in runs.values():
        f()  # compilation or the numba caches
    times = {k: [] for k in runs}
    for _ in range(repeat):
        for k, f in runs.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: min(v) for k, v in times.items()}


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

    gs = G.slip
    th_tab = szd.grid
    t_terms = best(lambda: slip_terms(gs, p, th_tab, mu=0.1, slip_sign=1.0), args.repeat)
    t_terms_checked = best(lambda: slip_terms_checked(gs, p, th_tab, 0.1, 1.0), 1)
    g_ext = g.restrict(g.theta_minus + 0.05)
    t_touch = best(lambda: touchdown_end(g_ext, p), args.repeat)

    print(f"slippipe.hzd benchmark (demonstration gaits; best of {args.repeat})")
    print(f"  set-up (tables of 3 gaits + periodic map): {t_setup * 1e3:8.1f} ms")
    print(f"  rho once (after tabulation):               {t_rho * 1e6:8.1f} us   goal < 1000 us")
    print(f"    baseline: one step of the 2-D ZD, direct ODE  {t_ode_direct * 1e3:8.1f} ms  "
          f"(ratio {t_ode_direct / t_rho:,.0f}x); tabulated ODE {t_ode_table * 1e3:.1f} ms "
          f"(ratio {t_ode_table / t_rho:,.0f}x)")
    print(f"  one slip phase ({res.event}, {res.duration:.3f} s):          {t_slip * 1e3:8.1f} ms    goal < 50 ms")
    print(f"    baseline: same phase on the model every step  {t_slip_direct * 1e3:8.1f} ms  "
          f"(ratio {t_slip_direct / t_slip:.1f}x)")
    print(f"  slip tables' model terms ({th_tab.size} points):      {t_terms * 1e3:8.1f} ms   "
          f"(checked calls {t_terms_checked * 1e3:.1f} ms, ratio {t_terms_checked / t_terms:.1f}x)")
    print(f"  touchdown search (touchdown_end):          {t_touch * 1e3:8.1f} ms")
    print(f"  one recovery chain evaluation:             {t_chain * 1e3:8.1f} ms")
    print(f"  100-point sweep:                           {t_sweep:8.2f} s     goal < 10 s "
          f"({sw.message})")
    print(f"  100-point sweep, chain entered in S3:      {t_esweep:8.2f} s     goal < 10 s ({esw.message})")
    print(f"  slip-stick periodic gait, Newton:          {t_skate * 1e3:8.1f} ms   ({sk.message}, "
          f"{sk.n_iter} iterations)")
    ds = double_stance_times(args.repeat)
    if ds is not None:
        g = ds["generic"]
        print(f"  one closed-loop double stance, the map's:  {ds['lean kernel'] * 1e3:8.1f} ms   (generic numpy loop "
              f"{g * 1e3:.1f} ms, ratio {g / ds['lean kernel']:.1f}x; lean numpy loop {ds['lean numpy'] * 1e3:.1f} ms, "
              f"{g / ds['lean numpy']:.2f}x; generic compiled_qp {ds['compiled_qp'] * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
