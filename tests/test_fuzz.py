"""Fuzz suites: generated case files, raw TOML texts and CLI argument vectors, each run under a limit
of process CPU time (not wall time: another process's load must not fail the suite); every one must
end in a result or a typed dcmg error (one line, exit 0-3 in the CLI), never a traceback, an
internal error or a hang.

The inputs are seeded mutations of the shipped cases and of valid command lines (types, NaN/inf,
1e+-300, unknown keys, unicode, deep nesting, non-UTF-8 bytes, huge counts). Counts per class are in
``N`` and in docs/robustness.md; set ``DCMG_FUZZ_SCALE`` to run more (or fewer) of each.
"""

from __future__ import annotations

import copy
import os
import random
import signal
import time
import warnings
from contextlib import contextmanager
from importlib import resources

import numpy as np
import pytest
from click.testing import CliRunner

import dcmg
from dcmg.casefile import build_case, read_toml
from dcmg.cases import builtin_raw
from dcmg.cli import cli
from dcmg.errors import DcmgError

SCALE = float(os.environ.get("DCMG_FUZZ_SCALE", "1"))
#: inputs per class (x DCMG_FUZZ_SCALE)
N = {"case_dicts": 7000, "computed": 100, "numeric": 250, "toml_texts": 1500, "cli_vectors": 1300,
     "study_files": 400, "links_converters_loads": 600, "links_computed": 60,
     "matpower_files": 600, "pandapower_files": 600}
#: process CPU seconds per input (generous: the slowest input of the suite takes about 4 s)
LIMIT_S = 30

JUNK = [0, -1, 1, 1e300, -1e300, 1e-300, float("nan"), float("inf"), -float("inf"), "x", "", "V*",
        "1e400", True, False, [], [1, 2], {}, {"a": 1}, "é☃\u202e", None, 2 ** 70, -2 ** 70, 0.0,
        1e-12, "0.5 D", [float("nan")] * 4, ["V*"] * 4, 10 ** 6, -0.0, "B1", "DG1", "load.Load1.G",
        "\x00", "a" * 5000, [[[[[[[[1]]]]]]]], 3.5e38, 5e-324]


class _Timeout(Exception):
    pass


@contextmanager
def time_limit(seconds: float):
    """Raise :class:`_Timeout` after ``seconds`` of this process's CPU time (user + system, every
    thread: ``ITIMER_PROF``), which load on the machine does not consume."""
    def on_alarm(signum, frame):
        raise _Timeout()

    old = signal.signal(signal.SIGPROF, on_alarm)
    signal.setitimer(signal.ITIMER_PROF, seconds)
    t0 = time.process_time()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old)
        CPU_MAX[0] = max(CPU_MAX[0], time.process_time() - t0)


def _paths(d, prefix=()):
    if len(prefix) > 30:
        return
    if isinstance(d, dict):
        for k, v in d.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _mutate(raw: dict, rng: random.Random) -> dict:
    raw = copy.deepcopy(raw)
    for _ in range(rng.randint(1, 3)):
        ps = list(_paths(raw))
        if not ps:
            break
        p = rng.choice(ps)
        node = raw
        for k in p[:-1]:
            node = node[k]
        op = rng.random()
        try:
            if op < 0.62:
                node[p[-1]] = copy.deepcopy(rng.choice(JUNK))
            elif op < 0.77:
                del node[p[-1]]
            elif op < 0.85 and isinstance(node, dict):
                node[rng.choice(["zz_unknown", "é", "", "a.b"])] = rng.choice(JUNK)
            elif op < 0.92 and isinstance(node, list) and node:   # huge counts
                node.extend(copy.deepcopy(node[-1:]) * rng.choice([1, 10, 2000]))
            else:                                                # deep nesting
                v = 1.0
                for _ in range(rng.choice([5, 50, 3000])):
                    v = [v]
                node[p[-1]] = v
        except (KeyError, IndexError, TypeError, RecursionError):
            pass
    return raw


def _bases():
    from .conftest import grid_raw

    return [builtin_raw("paper4"), builtin_raw("ieee33"),
            grid_raw(5, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)], [0, 2, 4],
                     events=[{"t": 1.0, "action": "activate"}])]


#: outcomes per class, printed at the end of each test (pytest -s shows them)
TALLY: dict = {}
#: the largest CPU time one input took so far [s] (printed with the tallies)
CPU_MAX = [0.0]


def _count(cls: str, outcome: str) -> None:
    TALLY.setdefault(cls, {}).setdefault(outcome, 0)
    TALLY[cls][outcome] += 1


def _run_case(raw, compute: bool, failures: list, where: str):
    try:
        with time_limit(LIMIT_S):
            case = build_case(raw, "<fuzz>")
            _count("case_dicts", "built")
            if compute:
                dcmg.equilibrium(case)
                dcmg.simulate(case, t_end=min(case.scenario.t_end, 3.0))
                _count("case_dicts", "computed")
    except DcmgError as e:
        _count("case_dicts", type(e).__name__)
    except _Timeout:
        failures.append((where, "time limit"))
    except Exception as e:  # noqa: BLE001 - the point of the test
        failures.append((where, f"{type(e).__name__}: {str(e)[:120]}"))


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        yield


def test_fuzz_case_dicts():
    """Mutated case dictionaries: built (and some computed) without an untyped error or a hang."""
    rng = random.Random(20261215)
    bases = _bases()
    failures = []
    n = int(N["case_dicts"] * SCALE)
    budget = int(N["computed"] * SCALE)
    for k in range(n):
        raw = _mutate(bases[k % len(bases)], rng)
        computed = TALLY.get("case_dicts", {}).get("computed", 0) + \
            sum(v for key, v in TALLY.get("case_dicts", {}).items() if key.startswith("Solver"))
        _run_case(raw, compute=computed < budget, failures=failures, where=f"case dict #{k}")
    print("\nfuzz case dicts:", n, TALLY.get("case_dicts"),
          f"slowest input {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


def test_fuzz_study_files():
    """Mutated example study files: a Study or a typed error at parse; for the ones that parse,
    the points, and the first point evaluated (a failure is a row, never an exception)."""
    from pathlib import Path

    import tomli_w

    from dcmg.studies import parse_study
    from dcmg.studies.run import evaluate, task_of
    from dcmg.studies.store import value_kind

    root = Path(__file__).resolve().parents[1] / "examples" / "studies"
    import tomllib

    bases = [tomllib.loads(f.read_text()) for f in sorted(root.glob("*.toml"))]
    rng = random.Random(20261216)
    failures = []
    n = int(N["study_files"] * SCALE)
    for k in range(n):
        raw = _mutate(bases[k % len(bases)], rng)
        try:
            text = tomli_w.dumps(raw)
        except (TypeError, ValueError, RecursionError):
            _count("study_files", "not TOML")
            continue
        try:
            with time_limit(LIMIT_S):
                st = parse_study(text, f"<fuzz {k}>")
                _count("study_files", "parsed")
                if st.n_points() <= 5000 and st.kind in ("eig", "equilibrium", "simulate"):
                    pts = st.points()
                    kinds = {p: value_kind([v[p] for v in pts]) for p in st.params}
                    if st.kind == "simulate":
                        st.options["t_end"] = 1.0
                    row = evaluate(task_of(st, kinds), st.raw_case, [(0, pts[0])])[0]
                    _count("study_files", f"point {row['status']}")
        except DcmgError as e:
            _count("study_files", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001 - the point of the test
            failures.append((k, f"{type(e).__name__}: {str(e)[:160]}"))
    print("\nfuzz study files:", n, TALLY.get("study_files"),
          f"slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


#: (section, field, low, high) of the numbers the numeric fuzz draws, log-uniformly, from a
#: decade inside the plausibility bounds to just past them
NUMERIC = [("controller", "tau", 1e-9, 1e7), ("controller", "tau_p", 1e-9, 1e7),
           ("controller", "tau_d", 1e-9, 1e7), ("controller", "K_v", 1e-9, 1e9),
           ("controller", "alpha", 1e-13, 1e9), ("controller", "B_v", 1e-13, 1e9),
           ("controller", "B_zeta", 1e-13, 1e9), ("controller", "B_lambda", 1e-13, 1e9),
           ("controller", "k", 1e-9, 1e9), ("controller", "b", 1e-6, 1e6),
           ("controller", "phi", 1e-6, 1e3), ("controller", "k_p", 1e-13, 1e9)]


def test_fuzz_numeric_extremes():
    """Every number of paper4 drawn across (and just past) its plausibility range, then solved
    and simulated: a result or a typed error, within the time limit."""
    rng = random.Random(5)
    base = builtin_raw("paper4")
    failures = []

    def logu(lo, hi):
        return float(10 ** rng.uniform(np.log10(lo) - 0.5, np.log10(hi) + 0.5))

    for k in range(int(N["numeric"] * SCALE)):
        raw = copy.deepcopy(base)
        for _ in range(rng.randint(1, 3)):
            r = rng.random()
            if r < 0.5:
                sec, f, lo, hi = rng.choice(NUMERIC)
                raw[sec][f] = logu(lo, hi)
            elif r < 0.7:
                raw["load"][rng.randrange(4)][rng.choice(["G", "I_cte"])] = logu(1e-12, 1e6)
            elif r < 0.8:
                raw["line"][rng.randrange(5)][rng.choice(["R_pu", "L_pu"])] = logu(1e-8, 1e8)
            elif r < 0.9:
                raw["bus"][rng.randrange(4)]["C"] = logu(1e-12, 1e3)
            else:
                raw["dg"][rng.randrange(4)][rng.choice(["R_pu", "L_pu"])] = logu(1e-8, 1e8)
        raw["case"]["default_variant"] = rng.choice(["1", "4", "5", "pi"])
        try:
            with time_limit(LIMIT_S):
                case = build_case(raw, "<fuzz>")
                dcmg.equilibrium(case)
                dcmg.simulate(case, t_end=11.0)     # through the activation transient
            _count("numeric", "solved and simulated")
        except DcmgError as e:
            _count("numeric", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001
            failures.append((k, f"{type(e).__name__}: {str(e)[:120]}"))
    print("\nfuzz numeric:", int(N["numeric"] * SCALE), TALLY.get("numeric"),
          f"slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


def test_fuzz_toml_texts(tmp_path):
    """Raw case files: byte flips, truncations, non-UTF-8 bytes, deep nesting, huge sizes."""
    rng = random.Random(7)
    texts = [resources.files("dcmg.cases").joinpath(f"{c}.toml").read_bytes()
             for c in ("paper4", "ieee33")]
    failures = []
    f = tmp_path / "fuzz.toml"
    for k in range(int(N["toml_texts"] * SCALE)):
        b = bytearray(rng.choice(texts))
        op = k % 6
        if op == 0:                                    # byte flips
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 1:                                  # truncation
            b = b[: rng.randrange(len(b))]
        elif op == 2:                                  # invalid UTF-8 somewhere
            i = rng.randrange(len(b))
            b[i:i] = bytes([0xFF, 0xFE, 0xC3])
        elif op == 3:                                  # deep nesting
            depth = rng.choice([10, 500, 20000])
            b += b"\nzz = " + b"[" * depth + b"1" + b"]" * depth + b"\n"
        elif op == 4:                                  # a line duplicated many times
            lines = bytes(b).split(b"\n")
            i = rng.randrange(len(lines))
            b = b"\n".join(lines[:i] + [lines[i]] * rng.choice([2, 500]) + lines[i:])
        else:                                          # unicode in names and strings
            b = bytes(b).replace(b'"B1"', '"B☃1"'.encode()).replace(b'"DG1"', '"D\u202eG1"'.encode())
        f.write_bytes(bytes(b))
        try:
            with time_limit(LIMIT_S):
                build_case(read_toml(f), str(f))
            _count("toml_texts", "built")
        except DcmgError as e:
            _count("toml_texts", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001
            failures.append((k, f"{type(e).__name__}: {str(e)[:120]}"))
    print("\nfuzz TOML texts:", int(N["toml_texts"] * SCALE), TALLY.get("toml_texts"),
          f"slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


def _cli_bases(tmp):
    m = str(resources.files("dcmg.cases").joinpath("data/case33bw.m"))
    st = f"{tmp}/st.toml"
    with open(st, "w") as f:
        f.write('[study]\nname = "f"\ncase = "paper4"\n[[parameter]]\npath = "controller.tau_p"\n'
                'values = [1.0, 2.0]\n[analysis]\nkind = "eig"\n')
    from dcmg.studies import study

    study(st, out=f"{tmp}/stdone", serial=True)
    return [
        ["probe", "paper4", "-s", "5", "--samples", "1", "--t-end", "2", "--no-certificate",
         "--seed", "1", "--out", f"{tmp}/pr"],
        # --serial thrice: a mutation that drops one must not start a cluster under the alarm
        ["study", st, "--serial", "--serial", "--serial", "--chunk", "1", "--out", f"{tmp}/st"],
        ["study-plot", f"{tmp}/stdone", "max_real", "--x", "controller.tau_p", "--out",
         f"{tmp}/p.png"],
        ["equilibrium", "paper4", "--scheme", "4", "--at", "160", "--json"],
        ["simulate", "paper4", "--t-end", "2", "--no-figures", "--rtol", "1e-6", "--atol", "1e-6",
         "--out", f"{tmp}/sim", "--set", "controller.tau_p=20"],
        ["eig", "paper4", "--scheme", "5", "--operating-point", "outage", "--json"],
        ["certify", "paper4", "--points", "5", "--samples", "0", "--no-search", "--lambda-min",
         "-1", "--lambda-max", "1", "--seed", "3", "--threshold", "10"],
        ["generate", "--buses", "12", "--dgs", "3", "--meshed", "2", "--seed", "1", "--t-end", "5",
         "--out", f"{tmp}/g.toml"],
        ["import", m, "--dg", "1:3e6", "--dg", "18:0.75e6", "--comm", "ring", "--out",
         f"{tmp}/i.toml", "--f-hz", "60"],
        ["cases"],
        # --only thrice: no mutation of at most three arguments can drop them all and start the
        # whole reproduction
        ["reproduce", "--only", "CS9", "--only", "CS9", "--only", "CS9", "--quick"],
    ]


ARG_JUNK = ["nan", "inf", "-inf", "1e300", "-1e300", "1e-300", "-1", "0", "", "x", "é☃", "1:2:3",
            "controller.tau_p", "controller.tau_p=nan", "controller.nope=1", "dg.DG9.R=1",
            "a=b=c", "/proc/x", "/", ".", "paper4", "1e-12", "99999999999", "[1,2]", "--json",
            "\x00", "..", "scale.G=-1", "controller.alpha=1e300", "load.Load1.G=1e6"]


def test_fuzz_cli_vectors(tmp_path, monkeypatch):
    """Mutated command lines: exit 0-3 with at most a one-line error, never 4 or a traceback."""
    monkeypatch.chdir(tmp_path)          # junk --out values are relative paths: keep them here
    rng = random.Random(11)
    runner = CliRunner()
    failures = []
    bases = _cli_bases(tmp_path)
    for k in range(int(N["cli_vectors"] * SCALE)):
        args = list(bases[k % len(bases)])
        for _ in range(rng.randint(1, 3)):
            op = rng.random()
            i = rng.randrange(len(args))
            if op < 0.6:
                args[i] = rng.choice(ARG_JUNK)
            elif op < 0.75 and len(args) > 1:
                del args[i]
            elif op < 0.9:
                args.insert(i, rng.choice(["--set", "--scheme", "--out", "--at", "--t-end"]))
            else:
                args.append(rng.choice(ARG_JUNK))
        try:
            with time_limit(LIMIT_S):
                r = runner.invoke(cli, args, catch_exceptions=True)
        except _Timeout:
            failures.append((args, "time limit"))
            continue
        _count("cli_vectors", f"exit {r.exit_code}")
        err = r.output.strip().splitlines()
        bad_exc = r.exception is not None and not isinstance(r.exception, SystemExit)
        if r.exit_code not in (0, 1, 2, 3) or bad_exc or "Traceback" in r.output or \
                any("internal error" in e for e in err):
            failures.append((args, r.exit_code, (err or [""])[-1][:160]))
    print("\nfuzz CLI vectors:", int(N["cli_vectors"] * SCALE), TALLY.get("cli_vectors"),
          f"slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


def test_api_misuse_raises_typed_errors(tmp_path, monkeypatch):
    """The public Python API called with wrong types and values, argument by argument: a result
    or a typed dcmg error (InputError, InputTypeError, ...), never a raw TypeError/AttributeError."""
    monkeypatch.chdir(tmp_path)          # junk output paths are relative: keep them here
    case = dcmg.load_case("paper4", scheme="4")
    calls = {
        "load_case": (dcmg.load_case, {"case": "paper4", "scheme": "4", "overrides": {}}),
        "simulate": (dcmg.simulate, {"case": case, "t_end": 11.0, "rtol": 1e-6, "atol": 1e-6,
                                     "t_eval": None, "h_max": np.inf}),
        "equilibrium": (dcmg.equilibrium, {"case": case, "at": None, "tol": 1e-9}),
        "certify": (dcmg.certify, {"case": case, "lambda_min": -1.0, "lambda_max": 1.0,
                                   "points": 3, "samples": 0, "search": False, "seed": 0}),
        "eig": (dcmg.eig, {"case": case, "operating_point": "normal", "at": None}),
        "sweep": (dcmg.sweep, {"case": case, "path": "controller.tau_p", "values": [1.0, 2.0]}),
        "generate": (dcmg.generate, {"buses": 6, "dgs": 2, "meshed": 0, "seed": 0, "t_end": 5.0}),
        "import_case": (dcmg.import_case, {
            "path": str(resources.files("dcmg.cases").joinpath("data/case33bw.m")),
            "dgs": [(1, 3e6)]}),
        "save": (lambda out: dcmg.equilibrium(case).save(out), {"out": str(tmp_path / "s")}),
    }
    junk = [None, "x", 3, -1, 1e300, float("nan"), [], {}, object(), b"bytes", ("a",), True]
    failures = []
    n = 0
    for name, (fn, kwargs) in calls.items():
        for arg in kwargs:
            for bad in junk:
                n += 1
                kw = {**kwargs, arg: bad}
                try:
                    with time_limit(LIMIT_S):
                        fn(**kw)
                except DcmgError:
                    pass
                except _Timeout:
                    failures.append((name, arg, repr(bad), "time limit"))
                except Exception as e:  # noqa: BLE001
                    failures.append((name, arg, repr(bad)[:40], f"{type(e).__name__}: {str(e)[:80]}"))
    print(f"\nAPI misuse: {n} calls, slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:12]


#: the link, converter and constant-power fields the class below sets (junk or extreme values)
LINK_FIELDS = ("period", "delay", "jitter", "loss")
CONVERTER_FIELDS = ("V_dc", "L_f", "R_f", "C_f", "f_i", "f_v", "zeta_v", "k_ff", "d_min", "d_max")


def test_fuzz_links_converters_loads():
    """paper4 with its links, converters and constant-power loads set to junk or to extremes
    (per-link overrides, sometimes in both orders; set events on links; averaged converters;
    constant power and its threshold): a case or a typed error at build; the first that build
    are solved and simulated through the activation, within the CPU limit."""
    rng = random.Random(20261218)
    base = builtin_raw("paper4")
    failures = []
    links = [f"DG{a}-DG{b}" for a, b in ((1, 2), (2, 3), (3, 4), (4, 1))]

    def value():
        r = rng.random()
        if r < 0.35:
            return copy.deepcopy(rng.choice(JUNK))
        return float(10 ** rng.uniform(-13, 5)) * (1 if r < 0.9 else -1)

    for k in range(int(N["links_converters_loads"] * SCALE)):
        raw = copy.deepcopy(base)
        comm = raw.setdefault("communication", {})
        for _ in range(rng.randint(1, 4)):
            r = rng.random()
            if r < 0.25:
                comm[rng.choice((*LINK_FIELDS, "seed"))] = value()
            elif r < 0.45:
                name = rng.choice(links)
                per = comm.setdefault("link", {})
                per.setdefault(name, {})[rng.choice(LINK_FIELDS)] = value()
                if rng.random() < 0.2:          # the same link in the other order
                    a, b = name.split("-")
                    per.setdefault(f"{b}-{a}", {})[rng.choice(LINK_FIELDS)] = value()
            elif r < 0.7:
                conv = raw.setdefault("converter", {})
                conv["model"] = rng.choice(["averaged", "averaged", "zero-order", value()])
                conv[rng.choice(CONVERTER_FIELDS)] = value() if rng.random() < 0.8 else \
                    [value() for _ in range(rng.choice([3, 4]))]
            elif r < 0.9:
                ld = raw["load"][rng.randrange(len(raw["load"]))]
                ld[rng.choice(["P", "P", "V_P"])] = value()
            else:
                raw.setdefault("event", []).append(
                    {"t": rng.choice([0.5, 2.0, value()]), "action": "set",
                     "target": f"link.{rng.choice(links)}.{rng.choice(LINK_FIELDS)}",
                     "value": value()})
        raw["case"]["default_variant"] = rng.choice(["4", "5", "pi"])
        compute = TALLY.get("links_converters_loads", {}).get("computed", 0) + sum(
            v for key, v in TALLY.get("links_converters_loads", {}).items()
            if key.startswith(("Solver", "NonUnique"))) < N["links_computed"] * SCALE
        try:
            with time_limit(LIMIT_S):
                case = build_case(raw, "<fuzz>")
                _count("links_converters_loads", "built")
                if compute:
                    dcmg.equilibrium(case)
                    dcmg.simulate(case, t_end=min(case.scenario.t_end, 3.0))
                    _count("links_converters_loads", "computed")
        except DcmgError as e:
            _count("links_converters_loads", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001 - the point of the test
            failures.append((k, f"{type(e).__name__}: {str(e)[:160]}"))
    print("\nfuzz links, converters, loads:", int(N["links_converters_loads"] * SCALE),
          TALLY.get("links_converters_loads"), f"slowest input so far {CPU_MAX[0]:.2f} s CPU")
    assert not failures, failures[:10]


#: tokens a crafted MATPOWER file puts where a number or a statement was
MATPOWER_JUNK = ["nan", "NaN", "inf", "-Inf", "1e400", "-1", "0", "2.5", "1e-300", "x", "[", "]",
                 ";", "'", "...", "%", "{", "}", "eval('1')", "1,2", "1e9", "-0", "\x00", "é"]
MATPOWER_LINES = ["mpc.bus = [1 2 3];", "mpc.baseMVA = x;", "a = 1;", "eval('rm -rf')",
                  "mpc.gen = [];", "mpc.branch = {};", "define_constants;", "mpc.extra = [1 2];",
                  "mpc.bus(2, 3) = 5;", "function mpc = other", "mpc.baseMVA = 1e400;"]


def test_fuzz_matpower_files(tmp_path):
    """Crafted MATPOWER files (numbers replaced by junk tokens, lines deleted, duplicated,
    truncated, statements inserted): a feeder or a one-line InputError naming the file; every
    feeder that reads is imported into a case or refused the same way."""
    import re

    from dcmg.importers import feeder_to_raw, read_matpower

    base = resources.files("dcmg.cases").joinpath("data/case33bw.m").read_text()
    number = re.compile(r"(?<![\w.])-?\d+(\.\d*)?(e[-+]?\d+)?")
    rng = random.Random(20261219)
    failures = []
    f = tmp_path / "m.m"
    for k in range(int(N["matpower_files"] * SCALE)):
        lines = base.splitlines()
        for _ in range(rng.randint(1, 4)):
            r = rng.random()
            i = rng.randrange(len(lines))
            if r < 0.5:
                hits = list(number.finditer(lines[i]))
                if hits:
                    h = rng.choice(hits)
                    lines[i] = lines[i][:h.start()] + rng.choice(MATPOWER_JUNK) + lines[i][h.end():]
            elif r < 0.65:
                del lines[i]
            elif r < 0.8:
                lines.insert(i, lines[i] if rng.random() < 0.5 else rng.choice(MATPOWER_LINES))
            elif r < 0.9:
                lines = lines[:i]
            else:
                lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]
            if not lines:
                lines = [""]
        f.write_text("\n".join(lines), encoding="utf-8")
        try:
            with time_limit(LIMIT_S):
                feeder = read_matpower(f)
                _count("matpower_files", "read")
                build_case(feeder_to_raw(feeder, [(feeder.bus_ids[0], 3e6)]), str(f))
                _count("matpower_files", "imported")
        except DcmgError as e:
            if "\n" in str(e):
                failures.append((k, f"two lines: {e}"))
            _count("matpower_files", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001 - the point of the test
            failures.append((k, f"{type(e).__name__}: {str(e)[:160]}"))
    print("\nfuzz MATPOWER files:", int(N["matpower_files"] * SCALE), TALLY.get("matpower_files"))
    assert not failures, failures[:10]


def _pandapower_doc() -> dict:
    """A two-bus pandapower network as pandapower's to_json writes it (DataFrames, orient split)."""
    import json

    def frame(columns, index, data):
        return {"_module": "pandas.core.frame", "_class": "DataFrame", "orient": "split",
                "_object": json.dumps({"columns": columns, "index": index, "data": data}),
                "dtype": {}, "is_multiindex": False, "is_multicolumn": False}

    return {"_module": "pandapower.auxiliary", "_class": "pandapowerNet", "_object": {
        "bus": frame(["vn_kv", "in_service"], [0, 1], [[0.4, True], [0.4, True]]),
        "line": frame(["from_bus", "to_bus", "length_km", "r_ohm_per_km", "x_ohm_per_km",
                       "parallel", "in_service"], [0], [[0, 1, 0.1, 0.2, 0.1, 1, True]]),
        "load": frame(["bus", "p_mw", "q_mvar", "scaling", "in_service"], [0],
                      [[1, 0.01, 0.002, 1.0, True]])}}


def _crafted_pandapower(rng: random.Random, evil: dict) -> dict:
    """The small network mutated: inside its tables, at the top, an object envelope anywhere."""
    import json

    doc = _pandapower_doc()
    tables = doc["_object"]
    for _ in range(rng.randint(1, 3)):
        r = rng.random()
        name = rng.choice(list(tables) or ["bus"])
        if r < 0.4 and isinstance(tables.get(name, {}).get("_object"), str):   # inside a table
            body = _mutate(json.loads(tables[name]["_object"]), rng)
            tables[name]["_object"] = json.dumps(body) if rng.random() < 0.9 else body
        elif r < 0.6:
            doc = _mutate(doc, rng)
            tables = doc.get("_object") if isinstance(doc.get("_object"), dict) else {}
        elif r < 0.8:                                # an object envelope anywhere
            where = rng.choice(["table", "cell", "top", "key"])
            if where == "table":
                tables[name] = copy.deepcopy(evil)
            elif where == "cell" and isinstance(tables.get(name, {}).get("_object"), str):
                body = json.loads(tables[name]["_object"])
                if isinstance(body, dict) and body.get("data") and body["data"][0]:
                    body["data"][0][0] = rng.choice([evil, json.dumps(evil)])
                tables[name]["_object"] = json.dumps(body)
            elif where == "top":
                doc[rng.choice(["_module", "extra", " _module"])] = "evil_fuzz_mod"
            else:
                tables[rng.choice([" load", "lo\u0061d", "load ", "_module"])] = copy.deepcopy(evil)
        else:
            tables.pop(name, None)
    return doc


def test_fuzz_pandapower_files(tmp_path, monkeypatch):
    """Crafted pandapower files: the envelope and the tables (decoded, mutated and re-encoded)
    mutated like case dictionaries, object envelopes naming a planted module put anywhere, keys
    escaped or spaced, the text cut: a feeder or a one-line InputError, and the planted module is
    never imported."""
    import json

    from dcmg.importers import from_pandapower, read_pandapower_json

    marker = tmp_path / "imported"
    (tmp_path / "evil_fuzz_mod.py").write_text(f"open({str(marker)!r}, 'w').write('x')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    evil = {"_module": "evil_fuzz_mod", "_class": "X", "_object": "{}"}
    rng = random.Random(20261220)
    failures = []
    f = tmp_path / "net.json"
    for k in range(int(N["pandapower_files"] * SCALE)):
        try:
            doc = _crafted_pandapower(rng, evil)
            text = json.dumps(doc)
        except (TypeError, ValueError, RecursionError, AttributeError, KeyError):
            _count("pandapower_files", "not JSON")
            continue
        if rng.random() < 0.15:
            text = text.replace('"_module"', '"\\u005fmodule"') if rng.random() < 0.5 \
                else text[: rng.randrange(len(text) + 1)]
        f.write_text(text, encoding="utf-8")
        try:
            with time_limit(LIMIT_S):
                from_pandapower(read_pandapower_json(f), name=str(f))
                _count("pandapower_files", "read")
        except DcmgError as e:
            if "\n" in str(e):
                failures.append((k, f"two lines: {e}"))
            _count("pandapower_files", type(e).__name__)
        except _Timeout:
            failures.append((k, "time limit"))
        except Exception as e:  # noqa: BLE001 - the point of the test
            failures.append((k, f"{type(e).__name__}: {str(e)[:160]}"))
        assert not marker.exists(), f"input #{k} imported the planted module"
    print("\nfuzz pandapower files:", int(N["pandapower_files"] * SCALE),
          TALLY.get("pandapower_files"))
    assert not failures, failures[:10]
