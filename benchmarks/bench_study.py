"""Benchmark: studies on paper4, serially beside two workers (Dask LocalCluster and a process pool).

Two studies (docs/studies.md):

- ``eig``: 2,000 points, a 40 x 50 grid of tau_p and tau_d (log), eigenvalues at each (Scheme 4);
- ``mc``: a 200-point scenario Monte Carlo, the full 400-s scenario with random load-step factors
  and a random DG1 outage time (Scheme 5).

Each runs three ways through the same per-point function (``dcmg.studies.run.evaluate``):

- serial: ``dcmg.study(..., serial=True)``, every point in this process (the baseline);
- Dask: ``dcmg.study(..., workers=2)``, a LocalCluster of 2 worker processes started for the study
  (the time includes starting the cluster and the workers' first use of the compiled kernels);
- pool: ``concurrent.futures.ProcessPoolExecutor(2)`` mapping the same chunks and writing nothing
  (the strongest plain peer for one machine: no scheduler, no store).

Per-point overhead of a path = (its wall time x its processes - the points' own run times) / points:
the time a process spends on anything but computing points (start-up, scheduling, transfer and
writing the store).

CPU time beside wall time: for the serial path this process' (``time.process_time``); for Dask and
the pool this process' plus that of its child processes once they have ended and been joined
(``resource.RUSAGE_CHILDREN``: the Dask workers, the pool's workers; the Dask scheduler and client
run in this process). Each path runs once (no rounds: a study is long); the load average is printed
at the start and the end.

Run:  python benchmarks/bench_study.py [--eig-points 2000] [--mc-points 200]
Target (issue 15): a speed-up close to 2 with 2 workers on this 2-core machine.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import load_line, timed  # noqa: E402

import dcmg  # noqa: E402
from dcmg.studies import parse_study  # noqa: E402
from dcmg.studies.run import _chunk_size, evaluate, task_of  # noqa: E402
from dcmg.studies.store import value_kind  # noqa: E402


def eig_study(n: int) -> str:
    a = max(1, round(math.sqrt(n * 40 / 50)))
    b = max(1, n // a)
    return f"""
[study]
name = "bench-eig"
case = "paper4"
scheme = "4"
[[parameter]]
path = "controller.tau_p"
range = [0.1, 100.0, {a}]
log = true
[[parameter]]
path = "controller.tau_d"
range = [0.1, 100.0, {b}]
log = true
[analysis]
kind = "eig"
"""


def mc_study(n: int) -> str:
    return f"""
[study]
name = "bench-mc"
case = "paper4"
scheme = "5"
seed = 7
samples = {n}
[[parameter]]
path = "event.1.factor"
uniform = [0.7, 1.4]
[[parameter]]
path = "event.2.factor"
uniform = [0.8, 1.3]
[[parameter]]
path = "event.4.t"
uniform = [110.0, 200.0]
[analysis]
kind = "simulate"
metrics = ["voltage_containment", "u_min", "u_max", "bus_min", "sharing_spread_end", "steps"]
"""


def _pool_run(st, workers: int = 2) -> list[dict]:
    pts = st.points()
    kinds = {p: value_kind([v[p] for v in pts]) for p in st.params}
    task = task_of(st, kinds)
    size = _chunk_size(st, len(pts), workers, None)
    chunks = [[(i, pts[i]) for i in range(k, min(k + size, len(pts)))]
              for k in range(0, len(pts), size)]
    with ProcessPoolExecutor(workers) as ex:
        return [r for part in ex.map(evaluate, [task] * len(chunks), [st.raw_case] * len(chunks),
                                     chunks) for r in part]


def run(name: str, text: str, tmp: Path) -> dict:
    st = parse_study(text, f"<{name}>")
    n = st.n_points()
    ser = timed(lambda: dcmg.study(st, out=tmp / f"{name}-serial", serial=True), children=True)
    par = timed(lambda: dcmg.study(st, out=tmp / f"{name}-dask", workers=2), children=True)
    pool = timed(lambda: _pool_run(st, 2), children=True)
    t_ser, t_dask, t_pool = ser.wall, par.wall, pool.wall
    work_pool = sum(r["wall_s"] for r in pool.out)
    a, b = ser.out.to_frame(), par.out.to_frame()
    same = all(a[m].astype(float).equals(b[m].astype(float)) for m in st.metrics)
    work_ser, work_dask = a["wall_s"].sum(), b["wall_s"].sum()
    return {"study": name, "points": n, "serial": t_ser, "dask": t_dask, "pool": t_pool,
            "cpu_serial": ser.cpu, "cpu_dask": par.cpu, "cpu_pool": pool.cpu,
            "ovh_serial": (t_ser - work_ser) / n, "ovh_dask": (2 * t_dask - work_dask) / n,
            "ovh_pool": (2 * t_pool - work_pool) / n, "point_s": work_ser / n, "same": same,
            "failed": int((a["status"] != "ok").sum())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eig-points", type=int, default=2000)
    ap.add_argument("--mc-points", type=int, default=200)
    a = ap.parse_args()
    print(load_line("at the start"), flush=True)
    # warm the compiled kernels' cache once, so that no path pays for compiling them
    dcmg.simulate(dcmg.load_case("paper4", scheme="5"), t_end=60.0)
    dcmg.eig(dcmg.load_case("paper4", scheme="4"))
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for name, text in (("eig", eig_study(a.eig_points)), ("mc", mc_study(a.mc_points))):
            rows.append(run(name, text, Path(d)))
            r = rows[-1]
            print(f"{name}: done ({r['points']} points)", flush=True)
    print()
    print("| study | points | point [ms] | serial [s] | Dask, 2 workers [s] | speed-up | "
          "process pool, 2 [s] | speed-up | overhead per point [ms]: serial / Dask / pool | "
          "Dask = serial | CPU [s]: serial / Dask / pool |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['study']} | {r['points']} | {1e3 * r['point_s']:.1f} | {r['serial']:.1f} | "
              f"{r['dask']:.1f} | {r['serial'] / r['dask']:.2f}x | {r['pool']:.1f} | "
              f"{r['serial'] / r['pool']:.2f}x | {1e3 * r['ovh_serial']:.2f} / "
              f"{1e3 * r['ovh_dask']:.2f} / {1e3 * r['ovh_pool']:.2f} | "
              f"{'yes' if r['same'] else 'NO'} | {r['cpu_serial']:.1f} / {r['cpu_dask']:.1f} / "
              f"{r['cpu_pool']:.1f} |")
    print("\nDask's time includes starting the local cluster and the store's writes; the pool "
          "writes nothing. 'Dask = serial': every metric identical at every point. CPU: this "
          "process' user + system time, plus for Dask and the pool that of its joined worker "
          "processes (resource.RUSAGE_CHILDREN).")
    print(load_line("at the end"))


if __name__ == "__main__":
    main()
