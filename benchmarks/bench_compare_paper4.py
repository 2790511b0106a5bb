"""Benchmark: ``dcmg compare paper4`` over the four controllers and the full 400 s scenario.

Prints, side by side in one run: the time of one nested-controller run (``dcmg.simulate``), of the
whole comparison (four runs and their metrics), and of the same four runs with the strongest peers,
scipy's ``solve_ivp`` Radau and BDF and SUNDIALS CVODE (variable-order BDF, through the
scikit-sundae binding, dense direct solver at this size), all given dcmg's analytic Jacobian (same
model, windows, event resets and output grid). Accuracy: every integrator's largest deviation from a
tight reference (scipy Radau, rtol = atol = 1e-10) per controller. Compilation is excluded (a
warm-up run first). Without scikit-sundae installed (``pip install scikit-sundae``) the CVODE column
says so and the rest runs.

Run:  python benchmarks/bench_compare_paper4.py [--repeat 3] [--no-reference]
Target (issue 11): the comparison under 1 s in total after compilation.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from _common import best, cvode_available, deviation, run_cvode, run_solve_ivp  # noqa: E402

import dcmg  # noqa: E402
from dcmg.analysis.compare import DEFAULT, fleet  # noqa: E402
from dcmg.simulate import default_times  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-reference", action="store_true", help="skip the tight Radau reference")
    a = ap.parse_args()

    case = dcmg.load_case("paper4")
    t = default_times(case.scenario)
    tc = time.perf_counter()
    dcmg.compare(case, t_end=20.0)            # loads (or compiles) the kernels
    compile_s = time.perf_counter() - tc

    _, t_nested = best(lambda: dcmg.simulate(case), a.repeat)
    cmp, t_cmp = best(lambda: (lambda c: (c.to_frame(), c)[1])(dcmg.compare(case)), a.repeat)
    print(f"paper4 (scheme {case.variant}), 0-{case.scenario.t_end:g} s, {len(DEFAULT)} controllers; "
          f"warm-up (compilation or cache load) {compile_s:.2f} s, best of {a.repeat}")
    print(f"  one nested-controller run (dcmg.simulate):        {t_nested:8.3f} s")
    print(f"  dcmg.compare, four controllers + metrics:          {t_cmp:8.3f} s"
          f"   {'under' if t_cmp < 1.0 else 'OVER'} the 1 s target")

    have_cvode = cvode_available()
    rows = []
    for spec in DEFAULT:
        ck = fleet(case, spec)
        tr = cmp.runs[spec]
        peers = {"Radau+J": lambda ck=ck: run_solve_ivp(ck, t, "Radau", analytic_jac=True),
                 "BDF+J": lambda ck=ck: run_solve_ivp(ck, t, "BDF", analytic_jac=True)}
        if have_cvode:
            peers["CVODE+J"] = lambda ck=ck: run_cvode(ck, t)
        res = {k: best(f, 1) for k, f in peers.items()}       # (Y, stats), time
        ref = None
        if not a.no_reference:
            ref = run_solve_ivp(ck, t, "Radau", rtol=1e-10, atol=1e-10, analytic_jac=True)[0]
        rows.append((spec, cmp.wall_s[spec], tr.y, res, ref))
    names = ["Radau+J", "BDF+J", "CVODE+J"]
    head = f"  {'controller':12s} {'dcmg [s]':>9s}" + "".join(f" {k + ' [s]':>12s}" for k in names)
    head += "".join(f" {k + '/dcmg':>13s}" for k in names)
    if not a.no_reference:
        head += f" {'dev dcmg':>9s}" + "".join(f" {'dev ' + k:>12s}" for k in names)
    print("\n" + head)
    tot = dict.fromkeys(["dcmg", *names], 0.0)
    for spec, td, Y, res, ref in rows:
        tot["dcmg"] += td
        line = f"  {spec:12s} {td:9.3f}"
        for k in names:
            line += f" {res[k][1]:12.3f}" if k in res else f" {'n/a':>12s}"
            tot[k] += res[k][1] if k in res else np.nan
        for k in names:
            line += f" {res[k][1] / td:12.1f}x" if k in res else f" {'n/a':>13s}"
        if ref is not None:
            lay = cmp.runs[spec].layout
            line += f" {deviation(Y, ref, lay)['normalized']:9.1e}"
            for k in names:
                line += (f" {deviation(res[k][0][0], ref, lay)['normalized']:12.1e}" if k in res
                         else f" {'n/a':>12s}")
        print(line)
    print(f"  {'all four':12s} {tot['dcmg']:9.3f}" + "".join(f" {tot[k]:12.3f}" for k in names)
          + "".join(f" {tot[k] / tot['dcmg']:12.1f}x" for k in names))
    if not have_cvode:
        print("  CVODE: n/a, scikit-sundae is not installed (pip install scikit-sundae)")
    print("  (dev: largest deviation from the tight reference, each state normalized by its largest "
          "magnitude; all at rtol = atol = 1e-6)")


if __name__ == "__main__":
    main()
