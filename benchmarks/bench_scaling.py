"""Benchmark: cost of a 10-s scenario against grid size, dcmg beside scipy and SUNDIALS.

Synthetic radial feeders (``dcmg generate``, seed 0) of N = 100 ... 10,000 buses with one DG per 10
buses: the realistic feeders (nominal loading, unsaturated equilibrium within the band) and,
side by side, the same feeders stressed (``--loading 1.6 --dg-ratio 1.0``: every DG at 1.6 times
its rating); control from t = 1 s, the largest load x1.25 at t = 5 s, 101 output points.
Every run is its own process (after a warm-up run of its kernels), reporting
wall time and CPU time (that process' own, ``time.process_time``, over the timed run only: not its
start-up, warm-up or reference), steps, LU factorizations, peak resident memory and, up to
``--ref-max`` buses, the largest deviation from a tight reference (dcmg's Rodas3 at
rtol = atol = 1e-10), normalized per state by its largest magnitude. With ``--rounds R`` dcmg's
runs (realistic and stressed, a fresh process each) are repeated in R interleaved rounds and the
minimum wall and CPU times are kept; the peers run once. Then the fitted exponents of dcmg's wall
and CPU times against N. The load average is printed at the start and the end.

Peers (up to ``--peer-max`` buses; a run that exceeds ``--peer-timeout`` seconds is reported as
such): scipy's BDF and Radau given dcmg's analytic sparse Jacobian (``dcmg.simulate(method=...)``,
the same windows and outputs), and SUNDIALS CVODE (BDF, Newton) with its sparse direct solver
(SuperLU_MT) given the same Jacobian, through scikit-sundae (``pip install dcmg[bench]``).

"before" is dcmg as of commit 3ae4275 (a Python step loop around SuperLU above 200 states),
measured with this script's scenario on this machine on 2026-12-15 on the feeders of the
generator of that time (a record, not a rerun; those feeders were pathological: docs/feeders.md).

Run:  python benchmarks/bench_scaling.py [--sizes 100,300,1000,3000,10000] [--peer-max 1000]
      [--peer-timeout 600] [--rounds 1]
Targets (issue 14): 3,000 buses under 10 s; 10,000 under 60 s with peak memory under 2 GiB;
exponent at most 1.1 from 100 to 10,000 buses; 100 and 300 buses 5x faster than before.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _common import load_line  # noqa: E402

#: dcmg before issue 14 (commit 3ae4275), seconds, this scenario, this machine
BEFORE = {100: 1.66, 300: 3.91, 1000: 13.72, 3000: 87.0}

CHILD = r"""
import json, resource, sys, time, warnings
import numpy as np
sys.path.insert(0, sys.argv[4])
import dcmg
from dcmg.casefile import build_case
from dcmg.generate import generate
from dcmg.model import Layout
N, who, want_ref = int(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
stress = {"loading": 1.6, "dg_ratio": 1.0} if sys.argv[5] == "stressed" else {}
case = build_case(generate(N, max(1, N // 10), seed=0, **stress), f"synthetic{N}")
t_eval = np.linspace(0, 10, 101)
lay = Layout.of(case.network, case.controller)
if who == "cvode":
    from _common import run_cvode
    run_cvode(case, t_eval[:1], t_end=1.5, linsolver="sparse")
    t0, c0 = time.perf_counter(), time.process_time()
    Y, st = run_cvode(case, t_eval, linsolver="sparse")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps, lus = None, st.get("jac_evals")
else:
    method = "auto" if who == "dcmg" else who
    dcmg.simulate(case, t_end=1.5, t_eval=np.array([0.0]), method=method)      # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    tr = dcmg.simulate(case, t_eval=t_eval, method=method)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    Y, steps, lus = tr.y, tr.stats["steps"], tr.stats["lu_decompositions"]
dev = None
if want_ref:
    ref = dcmg.simulate(case, t_eval=t_eval, rtol=1e-10, atol=1e-10, method="rodas3").y
    dev = float(np.max(np.abs(Y - ref) / np.maximum(np.max(np.abs(ref), axis=0), 1e-3)))
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"N": N, "who": who, "states": lay.n, "wall_s": wall, "cpu_s": cpu, "steps": steps,
                  "lu": lus, "peak_MiB": rss, "dev": dev}))
"""


def run(N: int, who: str, ref: bool, timeout: float | None, grid: str = "realistic") -> dict:
    here = str(Path(__file__).parent)
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, str(N), who, "1" if ref else "0",
                              here, grid], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"N": N, "who": who, "timeout": timeout}
    if out.returncode != 0:
        return {"N": N, "who": who, "error": out.stderr.strip().splitlines()[-1:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _fmt(r: dict) -> str:
    if "timeout" in r:
        return f"> {r['timeout']:.0f} s"
    if "error" in r:
        return f"failed: {r['error']}"
    s = f"{r['wall_s']:8.2f} s wall {r['cpu_s']:7.2f} s CPU"
    if r.get("steps") is not None:
        s += f" {r['steps']:6d} steps"
    if r.get("lu") is not None:
        s += f" {r['lu']:6d} LU"
    s += f" {r['peak_MiB']:6.0f} MiB"
    if r.get("dev") is not None:
        s += f"  dev {r['dev']:.1e}"
    return s


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,300,1000,3000,10000")
    ap.add_argument("--peer-max", type=int, default=1000, help="largest N the peers run")
    ap.add_argument("--ref-max", type=int, default=1000, help="largest N with a tight reference")
    ap.add_argument("--peer-timeout", type=float, default=600.0)
    ap.add_argument("--rounds", type=int, default=1,
                    help="interleaved rounds of dcmg's runs (minimum kept)")
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    try:
        import sksundae  # noqa: F401
        peers = ["bdf", "radau", "cvode"]
    except ImportError:
        peers = ["bdf", "radau"]
        print("scikit-sundae not installed: no CVODE column (pip install dcmg[bench])")
    rows = {}
    for N in (int(s) for s in a.sizes.split(",")):
        r = z = None
        for k in range(a.rounds):                 # the reference only in the first round
            r = _least(r, run(N, "dcmg", k == 0 and N <= a.ref_max, None))
            z = _least(z, run(N, "dcmg", k == 0 and N <= a.ref_max, None, "stressed"))
        rows[N] = r
        line = f"N = {N:5d} ({r['states']:6d} states): dcmg {_fmt(r)}"
        if "wall_s" in z:
            line += (f" | stressed {_fmt(z)} ({z['wall_s'] / r['wall_s']:.2f}x wall, "
                     f"{z['cpu_s'] / r['cpu_s']:.2f}x CPU)")
        if N in BEFORE:
            line += f" | before (old feeders) {BEFORE[N]:6.2f} s"
        print(line, flush=True)
        if N <= a.peer_max:
            for p in peers:
                q = run(N, p, N <= a.ref_max, a.peer_timeout)
                ratio = (f" ({q['wall_s'] / r['wall_s']:.1f}x dcmg's wall, "
                         f"{q['cpu_s'] / r['cpu_s']:.1f}x its CPU)" if "wall_s" in q else "")
                print(f"    {p:6s} {_fmt(q)}{ratio}", flush=True)
    Ns = np.array(sorted(rows), float)
    T = np.array([rows[int(n)]["wall_s"] for n in Ns])
    Tc = np.array([rows[int(n)]["cpu_s"] for n in Ns])
    if Ns.size >= 2:
        p = np.polyfit(np.log(Ns), np.log(T), 1)[0]
        pc = np.polyfit(np.log(Ns), np.log(Tc), 1)[0]
        print(f"fitted exponent of dcmg's time against N: {p:.2f} wall, {pc:.2f} CPU (target <= 1.1: "
              f"{'met' if p <= 1.1 else 'NOT met'})")
        st = np.array([rows[int(n)]["steps"] for n in Ns], float)
        q = np.polyfit(np.log(Ns), np.log(T / st), 1)[0]
        qc = np.polyfit(np.log(Ns), np.log(Tc / st), 1)[0]
        print(f"  of which steps grow as N^{np.polyfit(np.log(Ns), np.log(st), 1)[0]:.2f} and "
              f"time per step as N^{q:.2f} wall, N^{qc:.2f} CPU")
    for N, lim in ((3000, 10.0), (10000, 60.0)):
        if N in rows:
            t = rows[N]["wall_s"]
            print(f"target N = {N} under {lim:.0f} s: {'met' if t < lim else 'NOT met'} "
                  f"({t:.1f} s wall, {rows[N]['cpu_s']:.1f} s CPU, peak "
                  f"{rows[N]['peak_MiB']:.0f} MiB)")
    print(f"(CPU: each run's process, user + system time over the timed run; minimum of "
          f"{a.rounds} interleaved round(s) for dcmg)")
    print(load_line("at the end"))


def _least(best: dict | None, r: dict) -> dict:
    """``r`` with the least wall and CPU times of ``best`` and ``r`` (its other fields from the
    first round: the reference's deviation, memory and counts)."""
    if best is None or "wall_s" not in best:
        return r
    if "wall_s" not in r:
        return best
    return best | {"wall_s": min(best["wall_s"], r["wall_s"]), "cpu_s": min(best["cpu_s"], r["cpu_s"])}


if __name__ == "__main__":
    main()
