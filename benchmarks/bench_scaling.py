"""Benchmark: cost of a 10-s scenario with one load step against grid size.

Synthetic radial feeders (``dcmg generate``, seed 0) of N = 33, 100, 300, 1000, 3000 buses with one
DG per 10 buses: control from t = 1 s, the largest load x1.25 at t = 5 s. Each size runs in its own
process (after a warm-up run of its kernels), reporting the simulation's wall time, the equilibrium
solve time and the peak resident memory of the process; then a least-squares fit of
log(time) = a + p log(N).

Run:  python benchmarks/bench_scaling.py [--sizes 33,100,300,1000,3000]
Targets (issue 5): exponent p below 1.3; N = 1000 under 60 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, resource, sys, time
import numpy as np
import dcmg
from dcmg.casefile import build_case
from dcmg.generate import generate
N = int(sys.argv[1])
case = build_case(generate(N, max(1, N // 10), seed=0), f"synthetic{N}")
dcmg.simulate(case, t_end=1.5, t_eval=np.array([0.0]))          # warm-up: kernels
t0 = time.perf_counter()
tr = dcmg.simulate(case, t_eval=np.linspace(0, 10, 101))
sim = time.perf_counter() - t0
t0 = time.perf_counter()
eq = dcmg.equilibrium(case)
t_eq = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"N": N, "states": int(tr.y.shape[1]), "sim_s": sim, "steps": tr.stats["steps"],
                  "eq_s": t_eq, "eq_residual": eq.residual, "peak_MiB": rss,
                  "contained": tr.summary()["voltage_containment"]}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="33,100,300,1000,3000")
    a = ap.parse_args()
    rows = []
    for N in (int(s) for s in a.sizes.split(",")):
        out = subprocess.run([sys.executable, "-c", CHILD, str(N)], capture_output=True, text=True,
                             check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"N = {r['N']:5d}: {r['states']:6d} states, simulate {r['sim_s']:7.2f} s "
              f"({r['steps']} steps), equilibrium {r['eq_s']:6.2f} s (residual {r['eq_residual']:.1e}),"
              f" peak {r['peak_MiB']:6.0f} MiB, containment {r['contained']}", flush=True)
    N = np.array([r["N"] for r in rows], float)
    for key, label in (("sim_s", "simulation"), ("eq_s", "equilibrium")):
        T = np.array([r[key] for r in rows])
        p = np.polyfit(np.log(N), np.log(T), 1)[0]
        print(f"fitted exponent of {label} time against N: {p:.2f}")
        if key == "sim_s":
            p_sim = p
    print(f"target exponent below 1.3: {'met' if p_sim < 1.3 else 'NOT met'} ({p_sim:.2f})")
    n1000 = [r for r in rows if r["N"] == 1000]
    if n1000:
        t = n1000[0]["sim_s"]
        print(f"target N = 1000 under 60 s: {'met' if t < 60 else 'NOT met'} ({t:.1f} s)")


if __name__ == "__main__":
    main()
