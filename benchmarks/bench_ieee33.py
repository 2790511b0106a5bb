"""Benchmark: the modified IEEE 33-bus feeder (case study 4).

1. The full scenario (0-100 s, 9 event windows) with dcmg's simulator. Target: under 5 s.
2. The first 2 s after the first load event (t = 20-22 s, lightly damped kHz LC modes excited) from
   the same state: dcmg against scipy.integrate.solve_ivp(method="BDF") with its finite-difference
   Jacobian at the same tolerances, both measured against a tight reference (scipy Radau with the
   analytic Jacobian, rtol = atol = 1e-10).

The three timed runs (the full scenario, and the segment with dcmg and with the baseline) are timed
in ``--rounds`` interleaved rounds (each once per round, so a change of the machine's load hits
them alike): the minimum wall time and the minimum process CPU time over the rounds, side by side,
with the load average at the start and the end.

Run:  python benchmarks/bench_ieee33.py [--rtol 1e-6] [--atol 1e-6] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.model import Model  # noqa: E402
from dcmg.model.events import windows  # noqa: E402
from dcmg.model.integrate import Options, integrate_window  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-6)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    case = dcmg.load_case("ieee33")
    dcmg.simulate(case, t_end=6.0)  # warm-up (kernels)
    full = dcmg.simulate(case, rtol=a.rtol, atol=a.atol)

    # the segment: state just after the load event at t = 20 s
    w = next(w for w in windows(case.network, case.scenario) if w.start == 20.0)
    k_end = next(i for i, ww in enumerate(full.windows) if ww.start == 20.0) - 1
    y20 = full.window_end_states[k_end]
    m = Model(case.network, case.controller, w.op)
    t = np.linspace(20.0, 22.0, 2001)
    opts = Options(rtol=a.rtol, atol=a.atol)
    integrate_window(m, y20, 20.0, 20.01, t[:1], opts)

    def baseline():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return solve_ivp(m.rhs, (20.0, 22.0), y20, method="BDF", rtol=a.rtol, atol=a.atol,
                             t_eval=t)

    T = interleaved({"full": lambda: dcmg.simulate(case, rtol=a.rtol, atol=a.atol),
                     "dcmg": lambda: integrate_window(m, y20, 20.0, 22.0, t, opts),
                     "base": baseline}, a.rounds)
    st = T["full"].out.stats
    _, Yd, sd, status, _ = T["dcmg"].out
    sb = T["base"].out
    t_d, t_b, c_d, c_b = T["dcmg"].wall, T["base"].wall, T["dcmg"].cpu, T["base"].cpu
    t0 = time.perf_counter()
    sr = solve_ivp(m.rhs, (20.0, 22.0), y20, method="Radau", rtol=1e-10, atol=1e-10, t_eval=t,
                   jac=m.jac)
    t_r = time.perf_counter() - t0
    Yref = sr.y.T
    scale = np.maximum(np.abs(Yref).max(axis=0), 1e-3)
    dev_d = float(np.max(np.abs(Yd - Yref) / scale))
    dev_b = float(np.max(np.abs(sb.y.T - Yref) / scale)) if sb.success else float("nan")
    lay = m.layout
    dvd = float(np.max(np.abs(Yd[:, lay.V_N] - Yref[:, lay.V_N])))
    dvb = float(np.max(np.abs(sb.y.T[:, lay.V_N] - Yref[:, lay.V_N]))) if sb.success else float("nan")

    print(f"ieee33: {case.network.n_bus} buses, {case.network.n_line} lines, {case.network.n_dg} DGs, "
          f"{lay.n} states, rtol = {a.rtol:g}, atol = {a.atol:g}, minimum of {a.rounds} "
          "interleaved rounds")
    tw, tc = T["full"].wall, T["full"].cpu
    print(f"1. full scenario 0-100 s: {tw:.2f} s wall, {tc:.2f} s CPU ({st['steps']} steps, "
          f"{st['rhs_evals']} RHS, {st['jac_evals']} Jacobians); target under 5 s: "
          f"{'met' if tw < 5 else 'NOT met'}")
    print("2. t = 20-22 s after the first load event, same initial state:")
    print(f"{'':30s}{'dcmg Rodas4':>14s}{'scipy BDF (FD jac)':>21s}{'ratio':>9s}")
    print(f"{'wall time [s]':30s}{t_d:14.4f}{t_b:21.3f}{t_b / t_d:8.0f}x")
    print(f"{'CPU time [s]':30s}{c_d:14.4f}{c_b:21.3f}{c_b / c_d:8.0f}x")
    print(f"{'rhs evaluations':30s}{int(sd[2]):14d}{sb.nfev:21d}")
    print(f"{'Jacobian evaluations':30s}{int(sd[3]):14d}{sb.njev:21d}")
    print(f"{'LU decompositions':30s}{int(sd[4]):14d}{sb.nlu:21d}")
    print(f"{'max normalized deviation':30s}{dev_d:14.2e}{dev_b:21.2e}")
    print(f"{'max |dev| V_N [V]':30s}{dvd:14.2e}{dvb:21.2e}")
    print(f"   (reference: scipy Radau, analytic Jacobian, rtol = atol = 1e-10, {t_r:.1f} s; dcmg took "
          f"{int(sd[0])} steps, status {int(status)}; baseline success: {sb.success})")
    print(f"({CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
