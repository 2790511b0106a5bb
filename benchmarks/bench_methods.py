"""Benchmark: dcmg's Rosenbrock methods side by side, Rodas3 against Rodas4 (the default).

On paper4 (Scheme 4, its full scenario), ieee33 (its full scenario) and a 1,000-bus synthetic
feeder (``dcmg generate``, seed 0, 100 DGs; the scaling benchmark's 10-s scenario with 101 output
times), at rtol = atol = 1e-6: steps, wall time and process CPU time, and the largest deviation
from a tight reference (Rodas3 at rtol = atol = 1e-10), normalized per state by its largest
magnitude. ``--methods`` adds others (``ros34pw2``). Every run is timed as a whole
``dcmg.simulate`` call in ``--rounds`` interleaved rounds (every run once per round, so a change of
the machine's load hits them alike): the minimum wall and CPU times over the rounds, side by side,
with the load average at the start and the end. Compilation is excluded (a warm-up run first).

Run:  python benchmarks/bench_methods.py [--rounds 3] [--methods rodas3,rodas4]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _common import CPU_NOTE, interleaved, load_line  # noqa: E402

import dcmg  # noqa: E402
from dcmg.casefile import build_case  # noqa: E402
from dcmg.generate import generate  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--methods", default="rodas3,rodas4")
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    p4 = dcmg.load_case("paper4", scheme="4")
    runs = {f"paper4 ({p4.scenario.t_end:g} s)": (p4, None),
            f"ieee33 ({dcmg.load_case('ieee33').scenario.t_end:g} s)": (dcmg.load_case("ieee33"),
                                                                       None),
            "1,000-bus feeder (10 s)": (build_case(generate(1000, 100, seed=0), "synthetic1000"),
                                        np.linspace(0.0, 10.0, 101))}
    arms = {}
    for name, (case, t) in runs.items():
        for m in methods:
            dcmg.simulate(case, t_end=1.5 if t is not None else 20.0, method=m)   # warm-up
            arms[name, m] = lambda case=case, t=t, m=m: dcmg.simulate(case, t_eval=t, method=m)
    T = interleaved(arms, a.rounds)
    print(f"rtol = atol = 1e-6, minimum of {a.rounds} interleaved rounds; deviation: the largest "
          "from Rodas3 at rtol = atol = 1e-10, normalized per state by its largest magnitude")
    head = f"{'run':26s}" + "".join(f" {m + ': steps':>15s} {'wall [s]':>9s} {'CPU [s]':>9s} "
                                    f"{'deviation':>9s}" for m in methods)
    print(head)
    for name, (case, t) in runs.items():
        ref = dcmg.simulate(case, t_eval=t, rtol=1e-10, atol=1e-10, method="rodas3").y
        scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-3)
        line = f"{name:26s}"
        for m in methods:
            r = T[name, m]
            dev = float(np.max(np.abs(r.out.y - ref) / scale))
            line += f" {r.out.stats['steps']:15d} {r.wall:9.4f} {r.cpu:9.4f} {dev:9.1e}"
        print(line, flush=True)
    print(f"({CPU_NOTE})")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
