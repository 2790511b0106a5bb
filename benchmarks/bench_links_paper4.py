"""Benchmark (issue 13): the paper4 scenario with every communication link sampled at 10 Hz.

Prints, side by side in one run:

- dcmg with ideal links (the baseline) and with every link sampled at 10 Hz, the packets applied
  inside the compiled integrator (``dcmg.simulate``; also with 50 % packet loss and with 20 ms
  jitter and a 50 ms delay);
- the usual way to simulate sampled links, restarting the integrator at every sample:
  dcmg's own integrator (Rodas4) window by window, scipy BDF and Radau with the analytic Jacobian,
  and SUNDIALS CVODE (scikit-sundae, n/a when it is not installed), each restarted at every sampling instant
  with the copies updated in between (the same model, the same packets).

Each restarted run's largest deviation from dcmg's sampled run is printed (normalized per state).
Compilation is excluded (a warm-up run first). Every run is timed as a whole call in ``--repeat``
interleaved rounds (the 400-s runs together, then the 100-s comparison; every run once per round,
so a change of the machine's load hits them alike): the minimum wall time and the minimum process
CPU time over the rounds, side by side, with the load average at the start and the end.

Run:  python benchmarks/bench_links_paper4.py [--repeat 3] [--t-end 400]
Target: 400 s with every link at 10 Hz under 2 s after compilation.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, cvode_available, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.components.links import init_copies, sources  # noqa: E402
from dcmg.model import Model  # noqa: E402
from dcmg.model.events import case_windows  # noqa: E402
from dcmg.model.integrate import Options, integrate_window  # noqa: E402
from dcmg.steady import network_steady_state, with_lambda_star  # noqa: E402


def _cvode_functions(m):
    def f(t, z, zp):
        zp[:] = m.rhs(t, z)

    def jac(t, z, zp, JJ):
        JJ[:, :] = m.jac(t, z).toarray()

    return f, jac


def restarted(case, t_eval, solver: str):
    """The scenario with the integrator restarted at every sample (period on every link, no
    delay, jitter or loss): between samples the model is autonomous, at each sample the copies
    take their sources' values. Returns ``(Y at t_eval, wall time of the loop, steps)``."""
    case = with_lambda_star(case)
    net, ctrl = case.network, case.controller
    T = float(net.link_model.period[0])
    wins = case_windows(case)
    y = network_steady_state(Model(net, ctrl, wins[0].op.replace(control_on=False)))
    lay = Model(net, ctrl, wins[0].op, links=True).layout
    src = sources(lay, net).ravel()
    rx = np.arange(lay.slice("rx").start, lay.slice("rx").stop)
    y = init_copies(y, lay, net)
    Ys, steps = [], 0
    t0 = time.perf_counter()
    t_stop = float(t_eval[-1])
    for w in wins:
        if w.start >= t_stop:
            break
        m = Model(net, ctrl, w.op, links=True)
        y = y.copy()
        y[lay.I_G][~w.op.dg_on] = 0.0
        y[lay.I_E][~w.op.line_on] = 0.0
        ks = np.arange(np.ceil(w.start / T - 1e-9), np.floor(w.end / T + 1e-9) + 1)
        end = min(w.end, t_stop)
        cuts = np.unique(np.concatenate([[w.start], ks * T, [end]]))
        cuts = cuts[(cuts >= w.start) & (cuts <= end)]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if abs(a / T - round(a / T)) < 1e-9:
                y[rx] = y[src]                    # a packet from every sender
            last = b >= t_eval[-1]
            sel = (t_eval >= a) & ((t_eval <= b) if last else (t_eval < b))
            if solver == "dcmg":
                r = integrate_window(m, y, a, b, t_eval[sel], Options(rtol=1e-6, atol=1e-6))
                Ys.append(r.Y)
                y, steps = r.y, steps + int(r.stats[0])
                continue
            if solver == "CVODE":
                from sksundae.cvode import CVODE

                f, jac = _cvode_functions(m)
                tspan = np.unique(np.concatenate([[a], t_eval[sel], [b]]))
                sol = CVODE(f, jacfn=jac, linsolver="dense", method="BDF", rtol=1e-6,
                            atol=1e-6).solve(tspan, y)
                Ys.append(sol.y[np.searchsorted(tspan, t_eval[sel])])
                y = sol.y[-1].copy()
                steps += int(getattr(sol, "nfev", 0))
                continue
            sol = solve_ivp(m.rhs, (a, b), y, method=solver, rtol=1e-6, atol=1e-6, jac=m.jac,
                            dense_output=True)
            Ys.append(sol.sol(t_eval[sel]).T if sel.any() else np.zeros((0, y.size)))
            y, steps = sol.y[:, -1], steps + sol.t.size - 1
    return np.concatenate(Ys), time.perf_counter() - t0, steps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--t-end", type=float, default=400.0,
                    help="run length [s] (the restarted peers take minutes at 400 s)")
    ap.add_argument("--peers-t-end", type=float, default=100.0,
                    help="run length of the restarted runs [s]")
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    base = dcmg.load_case("paper4")
    sampled = base.with_overrides({"communication.period": 0.1})
    runs = {"ideal links (baseline)": base, "every link sampled at 10 Hz": sampled,
            "10 Hz, 50 % packet loss": base.with_overrides({"communication.period": 0.1,
                                                           "communication.loss": 0.5}),
            "10 Hz, 20 ms jitter, 50 ms delay": base.with_overrides({
                "communication.period": 0.1, "communication.jitter": 0.02,
                "communication.delay": 0.05})}
    for c in runs.values():
        dcmg.simulate(c, t_end=20.0)                 # loads (or compiles) the kernels
    t_end = a.t_end
    print(f"paper4 (scheme {base.variant}), 0-{t_end:g} s, rtol = atol = 1e-6, minimum of "
          f"{a.repeat} interleaved rounds")
    print(f"  {'run':36s} {'wall [s]':>9s} {'CPU [s]':>9s} {'steps':>7s} {'x baseline':>11s} "
          f"{'CPU x':>7s}")
    T = interleaved({k: (lambda c=c: dcmg.simulate(c, t_end=t_end)) for k, c in runs.items()},
                    a.repeat)
    b = T[next(iter(runs))]
    for k in runs:
        r = T[k]
        tgt = ("   " + ("within" if r.wall < 2.0 else "NOT within") + " the 2 s target"
               if "sampled" in k and t_end >= 400 else "")
        print(f"  {k:36s} {r.wall:9.4f} {r.cpu:9.4f} {r.out.stats['steps']:7d} "
              f"{r.wall / b.wall:10.2f}x {r.cpu / b.cpu:6.2f}x{tgt}")
    te = a.peers_t_end
    t = np.linspace(0.0, te, 2001)
    peers = ["dcmg", "BDF", "Radau"] + (["CVODE"] if cvode_available() else [])
    names = {"dcmg": "dcmg Rodas4, restarted", "BDF": "scipy BDF+J, restarted",
             "Radau": "scipy Radau+J, restarted", "CVODE": "CVODE+J, restarted"}
    arms = {"loop": lambda: dcmg.simulate(sampled, t_end=te, t_eval=t)}
    arms |= {p: (lambda p=p: restarted(sampled, t, p)) for p in peers}
    T = interleaved(arms, a.repeat)
    tr, d = T["loop"].out, T["loop"]
    print(f"\n  0-{te:g} s with every link at 10 Hz: packets inside the integrator against "
          "restarting at every sample")
    print(f"  {'integrator':34s} {'wall [s]':>9s} {'CPU [s]':>9s} {'x dcmg':>8s} {'CPU x':>7s} "
          f"{'deviation':>10s}")
    print(f"  {'dcmg (packets in the loop)':34s} {d.wall:9.4f} {d.cpu:9.4f} {1.0:7.1f}x "
          f"{1.0:6.1f}x {0.0:10.1e}")
    scale = np.maximum(np.max(np.abs(tr.y), axis=0), 1e-3)
    for p in peers:
        r = T[p]
        dev = float(np.max(np.abs(r.out[0] - tr.y) / scale))
        print(f"  {names[p]:34s} {r.wall:9.4f} {r.cpu:9.4f} {r.wall / d.wall:7.1f}x "
              f"{r.cpu / d.cpu:6.1f}x {dev:10.1e}")
    print(f"  ({CPU_NOTE})")
    print(load_line("at the end"))
    if not cvode_available():
        print("  CVODE+J: n/a, scikit-sundae is not installed (pip install scikit-sundae)")


if __name__ == "__main__":
    main()
