"""Benchmark: this checkout beside an earlier commit, on the runs a refactor must not slow down.

Issue 25 (one component protocol) moves code between modules and must keep performance within 5 %
of before. This script checks out ``--base`` (default: the commit whose snapshots the refactor is
checked against) into a temporary git worktree and times the same runs with both source trees,
each run in a fresh process with ``PYTHONPATH`` pointing at that tree's ``src`` (a warm-up run of
the same call first, so that numba's compilation and caches are not timed). Runs:

- ``paper4``: ``dcmg.simulate`` of paper4 scheme 4, the paper's 400 s scenario;
- ``ieee33``: ``dcmg.simulate`` of the DC IEEE 33-bus feeder's scenario;
- ``eig``: ``dcmg.eig`` of paper4 scheme 4 (equilibrium and eigenvalues);
- ``feeder-N``: a generated radial feeder of N buses (``dcmg generate``, seed 0), 10 s
  (bench_scaling.py's scenario).

The rounds are interleaved (base, head, base, head, ...) and the minimum wall and process-CPU
times over the rounds are kept; the load average is printed at the start and the end, since the
machine is shared.

``--same-process`` runs both trees in one process instead (the base imported as ``dcmg_base``, a
copy of its ``src/dcmg``), each run interleaved base, head, base, ... ``--rounds`` times, and
repeats that in ``--processes`` fresh processes, printing each process's ratios and their
median. On this machine a process runs at one of two speeds and a small kernel's time also
depends on where its arrays land, so single-run ratios between processes scatter by 10-30 %;
within one process both trees share the speed, and the scatter of the ratios is a few percent.

Run:  python benchmarks/bench_refactor.py [--base COMMIT] [--rounds 5] [--feeder 1000]
      [--runs paper4,ieee33,eig,feeder] [--same-process [--processes 5]]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
import dcmg
kind, arg = sys.argv[1], sys.argv[2]

def case():
    if kind == "paper4":
        return dcmg.load_case("paper4", scheme="4")
    if kind == "ieee33":
        return dcmg.load_case("ieee33")
    if kind == "eig":
        return dcmg.load_case("paper4", scheme="4")
    return dcmg.load_case(arg)

def run(c):
    if kind == "eig":
        return dcmg.eig(c).max_real
    return dcmg.simulate(c).y[-1].sum()

c = case()
run(c)                                  # warm-up: compilation and caches
t0, c0 = time.perf_counter(), time.process_time()
x = run(case())
print(json.dumps({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0,
                  "check": float(x)}))
"""


SAME = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
import dcmg, dcmg_base
kinds, feeder, rounds = sys.argv[1].split(","), sys.argv[2], int(sys.argv[3])
trees = {"base": dcmg_base, "head": dcmg}

def case(m, kind):
    if kind in ("paper4", "eig"):
        return m.load_case("paper4", scheme="4")
    return m.load_case("ieee33") if kind == "ieee33" else m.load_case(feeder)

def run(m, kind, c):
    return m.eig(c).max_real if kind == "eig" else m.simulate(c).y[-1].sum()

out = {}
for kind in kinds:
    checks = {k: float(run(m, kind, case(m, kind))) for k, m in trees.items()}   # warm-up
    best = {k: [1e99, 1e99] for k in trees}
    for _ in range(rounds):
        for k, m in trees.items():
            c = case(m, kind)
            t0, c0 = time.perf_counter(), time.process_time()
            run(m, kind, c)
            b = best[k]
            b[0], b[1] = min(b[0], time.perf_counter() - t0), min(b[1], time.process_time() - c0)
    out[kind] = {"best": best, "checks": checks}
print(json.dumps(out))
"""


def _same_process(base: Path, tmp: Path, runs: list, feeder: Path, rounds: int,
                  processes: int) -> None:
    """Both trees in each of ``processes`` fresh processes (see the module docstring)."""
    import shutil
    import statistics

    pkgs = tmp / "pkgs"
    shutil.copytree(base / "src" / "dcmg", pkgs / "dcmg_base")
    for f in (pkgs / "dcmg_base").rglob("*.py"):       # the registry finds modules by name
        text = f.read_text(encoding="utf-8")
        if 'f"dcmg.analysis.' in text:
            f.write_text(text.replace('f"dcmg.analysis.', 'f"dcmg_base.analysis.'),
                         encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=f"{ROOT / 'src'}{os.pathsep}{pkgs}", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1")
    kinds = [k if not k.startswith("feeder") else "feeder" for k, _ in runs]
    ratios: dict[str, list] = {k: [] for k in kinds}
    for p in range(processes):
        r = subprocess.run([sys.executable, "-c", SAME, ",".join(kinds), str(feeder), str(rounds)],
                           env=env, capture_output=True, text=True, timeout=3600)
        if r.returncode != 0:
            raise SystemExit(f"same-process run: {r.stderr.strip().splitlines()[-1]}")
        res = json.loads(r.stdout.strip().splitlines()[-1])
        line = []
        for k in kinds:
            b, h = res[k]["best"]["base"], res[k]["best"]["head"]
            same = res[k]["checks"]["base"] == res[k]["checks"]["head"]
            ratios[k].append(h[1] / b[1])
            line.append(f"{k} {b[1]:.3f}/{h[1]:.3f} = {h[1] / b[1]:.3f}"
                        + ("" if same else " (results differ)"))
        print(f"process {p + 1}/{processes} (CPU s, base/head, min of {rounds}): "
              + "; ".join(line) + f"  (load {_load()})", flush=True)
    print(f"\nmedian over {processes} processes of the head/base CPU ratio:")
    for k in kinds:
        print(f"  {k:12s} {statistics.median(ratios[k]):.3f}  "
              f"(range {min(ratios[k]):.3f}-{max(ratios[k]):.3f})")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _time(tree: Path, kind: str, arg: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, kind, arg], env=env, capture_output=True,
                         text=True, timeout=3600)
    if out.returncode != 0:
        raise SystemExit(f"{tree}: {kind}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="bbf0ad1", help="the commit to compare with")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--feeder", type=int, default=1000, help="buses of the generated feeder")
    ap.add_argument("--runs", default="paper4,ieee33,eig,feeder",
                    help="which runs (comma-separated: paper4, ieee33, eig, feeder)")
    ap.add_argument("--same-process", action="store_true",
                    help="both trees in one process (see the module docstring)")
    ap.add_argument("--processes", type=int, default=5,
                    help="fresh processes with --same-process")
    a = ap.parse_args(argv)
    print(f"load average at start: {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), a.base],
                       check=True, capture_output=True)
        try:
            feeder = Path(tmp) / f"feeder{a.feeder}.toml"
            subprocess.run([sys.executable, "-m", "dcmg.cli", "generate", "--buses",
                            str(a.feeder), "--dgs", str(max(1, a.feeder // 10)), "--seed", "0",
                            "--t-end", "10", "--out", str(feeder)], check=True,
                           capture_output=True, env=dict(os.environ, PYTHONPATH=str(ROOT / "src")))
            runs = [(k if k != "feeder" else f"feeder-{a.feeder}", str(feeder) if k == "feeder"
                     else "") for k in a.runs.split(",")]
            if a.same_process:
                _same_process(base, Path(tmp), runs, feeder, a.rounds, a.processes)
                print(f"load average at end: {_load()}")
                return 0
            best = {}
            for r in range(a.rounds):
                for kind, arg in runs:
                    for label, tree in (("base", base), ("head", ROOT)):
                        k = "feeder" if kind.startswith("feeder") else kind
                        t = _time(tree, k, arg)
                        key = (kind, label)
                        b = best.setdefault(key, {"wall": 1e99, "cpu": 1e99, "check": t["check"]})
                        b["wall"], b["cpu"] = min(b["wall"], t["wall"]), min(b["cpu"], t["cpu"])
                print(f"round {r + 1}/{a.rounds} done (load {_load()})", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           capture_output=True)
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True).stdout.strip()
    print(f"\nminimum over {a.rounds} interleaved rounds; base = {a.base}, head = {head} "
          "(+ uncommitted changes)")
    print(f"{'run':14s} {'base wall':>10s} {'head wall':>10s} {'ratio':>7s} {'base CPU':>10s} "
          f"{'head CPU':>10s} {'ratio':>7s}  same result")
    for kind, _ in runs:
        b, h = best[(kind, "base")], best[(kind, "head")]
        same = "yes" if b["check"] == h["check"] else f"no ({b['check']!r} vs {h['check']!r})"
        print(f"{kind:14s} {b['wall']:10.3f} {h['wall']:10.3f} {h['wall'] / b['wall']:7.3f} "
              f"{b['cpu']:10.3f} {h['cpu']:10.3f} {h['cpu'] / b['cpu']:7.3f}  {same}")
    print(f"load average at end: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
