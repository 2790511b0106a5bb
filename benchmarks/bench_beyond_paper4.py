"""Benchmark (issue 12): the paper4 scenario with half of every load as constant power, and with
every DG on the averaged converter model, beside today's zero-order, linear-load run.

Prints, side by side in one run: dcmg's zero-order, linear-load run (the baseline); the same
scenario with half of every load's demand at V_n turned into constant power
(``dcmg.with_constant_power(case, 0.5)``); with every DG on the averaged buck converter with inner
loops (``dcmg.with_converter(case)``: f_i = 1 kHz, f_v = 100 Hz), without and with duty-cycle
limits [0, 1]; and the constant-power and converter runs with the strongest peers given the same
analytic Jacobian (scipy BDF and Radau, SUNDIALS CVODE through scikit-sundae, n/a when it is not
installed), with each run's largest deviation from a tight reference (scipy Radau,
rtol = atol = 1e-10). Compilation is excluded (a warm-up run first). Every run is timed as a whole
call in ``--repeat`` interleaved rounds (every run once per round, so a change of the machine's
load hits them alike): the minimum wall time and the minimum process CPU time over the rounds, side
by side, with the load average at the start and the end.

Run:  python benchmarks/bench_beyond_paper4.py [--repeat 5] [--no-reference]
Targets: the constant-power run within 2x, the averaged-converter run within 5x the baseline.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import (  # noqa: E402
    CPU_NOTE,
    cvode_available,
    deviation,
    interleaved,
    load_line,
    run_cvode,
    run_solve_ivp,
)

import dcmg  # noqa: E402
from dcmg.simulate import default_times  # noqa: E402


def peer_arms(case, t) -> dict:
    """The runs of ``case`` by scipy BDF/Radau and CVODE, all with the analytic Jacobian."""
    runs = {"scipy BDF+J": lambda: run_solve_ivp(case, t, "BDF", analytic_jac=True),
            "scipy Radau+J": lambda: run_solve_ivp(case, t, "Radau", analytic_jac=True)}
    if cvode_available():
        runs["CVODE+J"] = lambda: run_cvode(case, t)
    return runs


def peers(label, case, T, t, reference: bool):
    """dcmg's run of ``case`` (``T[label]``) beside the peers' (``T[label, peer]``), wall and CPU
    time, and each run's deviation from a tight Radau reference."""
    ref = (run_solve_ivp(case, t, "Radau", rtol=1e-10, atol=1e-10, analytic_jac=True)[0]
           if reference else None)
    tr = T[label].out
    print(f"\n  {label}, peers with the same analytic Jacobian:")
    print(f"  {'integrator':16s} {'wall [s]':>9s} {'CPU [s]':>9s} {'x dcmg':>8s} {'CPU x':>8s}"
          + ("" if ref is None else f" {'deviation':>10s}"))
    rows = [("dcmg Rodas4", T[label], tr.y)]
    rows += [(name, T[label, name], T[label, name].out[0]) for name in peer_arms(case, t)]
    for name, r, Y in rows:
        line = (f"  {name:16s} {r.wall:9.4f} {r.cpu:9.4f} {r.wall / T[label].wall:7.1f}x "
                f"{r.cpu / T[label].cpu:7.1f}x")
        if ref is not None:
            line += f" {deviation(Y, ref, tr.layout)['normalized']:10.1e}"
        print(line)
    if not cvode_available():
        print("  CVODE+J: n/a, scikit-sundae is not installed (pip install scikit-sundae)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-reference", action="store_true", help="skip the tight Radau reference")
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)

    base = dcmg.load_case("paper4")
    cases = {"zero-order, linear loads (baseline)": (base, None),
             "half of every load constant power": (dcmg.with_constant_power(base, 0.5), 2.0),
             "averaged converters (1 kHz / 100 Hz)": (dcmg.with_converter(base), 5.0),
             "averaged converters, duty in [0, 1]": (dcmg.with_converter(base, d_min=0.0,
                                                                         d_max=1.0), 5.0)}
    t = default_times(base.scenario)
    for c, _ in cases.values():                      # loads (or compiles) the kernels
        dcmg.simulate(c, t_end=20.0)
    with_peers = ("half of every load constant power", "averaged converters (1 kHz / 100 Hz)")
    arms = {k: (lambda c=c: dcmg.simulate(c, t_eval=t)) for k, (c, _) in cases.items()}
    for k in with_peers:
        arms |= {(k, name): f for name, f in peer_arms(cases[k][0], t).items()}
    T = interleaved(arms, a.repeat)
    first = next(iter(cases))
    t0, c0 = T[first].wall, T[first].cpu
    print(f"paper4 (scheme {base.variant}), 0-{base.scenario.t_end:g} s, "
          f"{len(base.scenario.events)} events, rtol = atol = 1e-6, minimum of {a.repeat} "
          "interleaved rounds")
    print(f"  {'run':40s} {'states':>6s} {'wall [s]':>9s} {'CPU [s]':>9s} {'steps':>7s} "
          f"{'x baseline':>11s} {'CPU x':>7s}")
    for k in cases:
        tr, w, c = T[k].out, T[k].wall, T[k].cpu
        target = cases[k][1]
        verdict = "" if target is None else (f"   {'within' if w <= target * t0 else 'NOT within'}"
                                             f" the {target:g}x target")
        print(f"  {k:40s} {tr.y.shape[1]:6d} {w:9.4f} {c:9.4f} {tr.stats['steps']:7d} "
              f"{w / t0:10.2f}x {c / c0:6.2f}x" + verdict)
    print("  (deviation below: largest from the tight reference, each state normalized by its "
          "largest magnitude)")
    for k in with_peers:
        peers(k, cases[k][0], T, t, not a.no_reference)
    print(f"\n  ({CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
