"""Bounds and one-line errors of the newer surface (links, delays, run length, studies): each bad
value is refused before any work with one line naming it, and valid values that used to fail
run."""

from __future__ import annotations

import re

import numpy as np
import pytest
from click.testing import CliRunner

import dcmg
from dcmg.casefile import build_case
from dcmg.cases import builtin_raw
from dcmg.cli import cli
from dcmg.errors import InputError


def _one_line(e) -> str:
    msg = str(e.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("delay", [1e300, 5e-324, -1.0, float("nan"), 1e4 * 1.0001])
def test_a_common_delay_outside_its_range_is_refused(delay):
    case = dcmg.load_case("paper4")
    with pytest.raises(InputError, match=r"delay = .*: must be") as e:
        dcmg.delay_eig(case, delay)
    _one_line(e)


@pytest.mark.parametrize("d_max", [1e300, 5e-324, 0.0, 2e4])
def test_a_delay_margin_range_outside_the_links_bound_is_refused(d_max):
    with pytest.raises(InputError, match="d_max") as e:
        dcmg.delay_margin(dcmg.load_case("paper4"), d_max=d_max, simulate=False)
    _one_line(e)


@pytest.mark.parametrize("kw,rule", [({"t_end": 1e20}, "t_end"), ({"t_end": 1e30}, "t_end"),
                                     ({"max_steps": 2**63}, "max_steps")])
def test_run_length_and_step_limit_have_bounds(kw, rule):
    with pytest.raises(InputError, match=rule) as e:
        dcmg.simulate(dcmg.load_case("paper4"), **kw)
    _one_line(e)


def test_a_sampling_period_that_would_exhaust_memory_is_refused_before_the_run():
    """period = 1e-6 s over 12 s on paper4's 4 links: about 5e8 packet operations (24 GB once);
    refused at once, in one line naming the bound. The CLI says it with exit code 2."""
    case = dcmg.load_case("paper4", overrides={"communication.period": 1e-6})
    with pytest.raises(InputError, match="packet operations") as e:
        dcmg.simulate(case, t_end=12.0)
    _one_line(e)
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "12", "--set",
                                 "communication.period=1e-6", "--no-figures"])
    assert r.exit_code == 2 and "packet operations" in r.output


def _with_event(value, target="link.DG1-DG2.delay"):
    raw = builtin_raw("paper4")
    raw["event"].append({"t": 20.0, "action": "set", "target": target, "value": value})
    return raw


def test_a_delay_set_on_an_ideal_link_mid_run_runs():
    """A set event giving an ideal link a continuous delay (0.3 s, and the links' bound 1e4 s)
    used to end in an IndexError: the run completes, and after the event the link is delayed."""
    for value in (0.3, 1e4):
        case = build_case(_with_event(value), "<t>")
        tr = dcmg.simulate(case, t_end=40.0)
        assert tr.t[-1] == pytest.approx(40.0)
        w = next(w for w in tr.windows if w.start == 20.0)
        assert w.op.link_delay[0] == value and np.all(np.isfinite(tr.y))


@pytest.mark.parametrize("value,rule", [(5e4, r"delay = 50000.0: must be in \[0, 10000\]"),
                                        (1e-12, "needs more than max_steps")])
def test_link_values_set_by_events_obey_the_links_bounds(value, rule):
    """A set event cannot take a link past its bound (5e4 s > 1e4 s), and a continuous delay so
    short that the method of steps cannot cover the window is refused before the run."""
    with pytest.raises(InputError, match=rule) as e:
        dcmg.simulate(build_case(_with_event(value), "<t>"), t_end=40.0)
    _one_line(e)


def test_a_link_given_in_both_orders_is_refused():
    raw = builtin_raw("paper4")
    raw["communication"]["link"] = {"DG1-DG2": {"delay": 0.1}, "DG2-DG1": {"delay": 0.2}}
    with pytest.raises(InputError, match="given twice") as e:
        build_case(raw, "<t>")
    _one_line(e)
    raw["communication"]["link"] = {"DG1-DG2": {"delay": 0.1}, "DG2-DG1": {"period": 0.2}}
    lm = build_case(raw, "<t>").network.link_model       # different fields: both apply
    assert lm.delay[0] == 0.1 and lm.period[0] == 0.2


def test_a_study_directory_that_cannot_be_made_is_one_line(tmp_path):
    from pathlib import Path

    study = Path(__file__).resolve().parents[1] / "examples" / "studies" / "tau-coarse.toml"
    f = tmp_path / "a_file"
    f.write_text("x")
    for out in (f / "sub", Path("/proc/dcmg-no-such-dir")):
        r = CliRunner().invoke(cli, ["study", str(study), "--serial", "--out", str(out)])
        assert r.exit_code == 2, r.output
        assert "cannot create the study directory" in r.output
        assert len(r.output.strip().splitlines()) == 1


def test_an_equilibrium_is_checked_against_the_maximum_principle():
    """A steady state of the resistive network with current-drawing loads has no bus above the
    highest DG output: the check passes every solved equilibrium and refuses a state that breaks
    it (a bus lifted above the sources), in one line."""
    from dcmg.errors import SolverError
    from dcmg.model import Model
    from dcmg.steady import check_steady_state

    for scheme in ("4", "pi"):
        case = dcmg.load_case("paper4", scheme=scheme)
        eq = dcmg.equilibrium(case)
        m = Model(case.network, case.controller, eq.op)
        check_steady_state(m, eq.y)
        assert eq.block("V_N").max() <= eq.u.max()
        y = eq.y.copy()
        y[eq.layout.V_N.start + 2] = 1.01 * eq.u.max()
        with pytest.raises(SolverError, match="above the highest DG output") as e:
            check_steady_state(m, y)
        _one_line(e)


@pytest.mark.parametrize("args", [["study-plot"], ["study-plot", "somewhere"],
                                  ["study-plot", "d", "m", "--bogus"],
                                  ["study-plot", "d", "m", "--x"],
                                  ["simulate", "paper4", "--bogus"],
                                  ["eig", "paper4", "--at", "x"], ["nonsense"]])
def test_usage_errors_are_one_line_in_the_projects_format(args):
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dcmg: error: "), r.output
    assert "--help" in lines[0]


def test_help_and_version_still_exit_0():
    for args in (["--help"], ["simulate", "--help"], ["--version"]):
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 0 and r.output.strip(), args


def test_sigterm_on_a_study_unwinds_releases_the_lock_and_the_study_resumes(tmp_path):
    """SIGTERM unwinds like Ctrl-C: one line, exit 143, no stale lock; --resume finishes the
    points that were left, and every point is present once."""
    import subprocess
    import sys
    import time

    spec = tmp_path / "s.toml"
    spec.write_text('[study]\nname = "s"\ncase = "paper4"\nscheme = "4"\nchunk = 1\n'
                    '[[parameter]]\npath = "controller.tau_p"\nrange = [5.0, 50.0, 30]\n'
                    '[analysis]\nkind = "simulate"\nt_end = 12.0\n')
    out = tmp_path / "store"
    cmd = [sys.executable, "-c", "import sys; from dcmg.cli import main; main(sys.argv[1:])",
           "study", str(spec), "--serial", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not list((out / "results").glob("*.parquet")) if (out / "results").is_dir() else True:
        assert time.monotonic() - t0 < 240 and p.poll() is None
        time.sleep(0.2)
    p.terminate()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("dcmg: error: terminated"), err
    assert not (out / ".lock").exists()
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    res = dcmg.open_study(out)
    assert sorted(res.results["point"]) == list(range(30))


def test_a_trajectory_beyond_any_grid_of_its_scale_is_refused_not_reported():
    """The rule of simulate's last check: a normal run passes it, and the same run with one bus
    voltage lifted to 1e7 V (what --t-end 1e20 reported on a 48 V grid) or a DG current lifted
    past a thousand ratings is a one-line SolverError naming the state and the time."""
    from dcmg.errors import SolverError
    from dcmg.model import Layout
    from dcmg.simulate import check_trajectory

    case = dcmg.load_case("paper4", scheme="4")
    tr = dcmg.simulate(case, t_end=2.0)
    lay = Layout.of(case.network, case.controller)
    check_trajectory(case, lay, tr.t, tr.y)
    for block, value, where in (("V_N", -1.16e7, "V_N[B2]"), ("I_G", 5e5, "I_G[DG3]")):
        Y = tr.y.copy()
        j = 1 if block == "V_N" else 2
        Y[len(tr.t) // 2, lay.slice(block).start + j] = value
        with pytest.raises(SolverError, match=rf"{re.escape(where)} = .* at t = ") as e:
            check_trajectory(case, lay, tr.t, Y)
        _one_line(e)


def test_the_largest_link_seed_runs_and_one_past_it_is_refused():
    raw = builtin_raw("paper4")
    raw["communication"].update({"period": 0.01, "loss": 0.1, "jitter": 0.001,
                                 "seed": 2**63 - 1})
    tr = dcmg.simulate(build_case(raw, "<seed>"), t_end=1.0)
    assert tr.t[-1] == 1.0
    raw["communication"]["seed"] = 2**63
    with pytest.raises(InputError, match="seed") as e:
        build_case(raw, "<seed>")
    _one_line(e)


@pytest.mark.parametrize("name", ["L_f", "C_f", "R_f", "f_i", "f_v", "zeta_v"])
def test_converter_values_too_small_to_mean_anything_are_refused(name):
    """1e-300 H or Hz was accepted: the state matrix had entries near 1e300 (a residual of
    2.2e285 reported with exit 0; a segfault in the sparse solve)."""
    case = dcmg.load_case("paper4")
    with pytest.raises(InputError, match=f"converter.{name} = 1e-300") as e:
        dcmg.with_converter(case, **{name: 1e-300})
    _one_line(e)


@pytest.mark.parametrize("args, rule", [
    (["cpl-sweep", "paper4", "--shares", "0:1:100000000", "--no-simulate"],
     "--shares '0:1:100000000': N = 100000000: at most 10000"),
    (["converter-sweep", "paper4", "--f-v", "1:10:100000000"], "--f-v"),
    (["eig", "paper4", "--sweep", "controller.tau_p=1:10:1000000000"], "at most 100000"),
])
def test_command_line_sweeps_are_bounded_before_their_values_are_made(args, rule):
    """--shares 0:1:100000000 grew to 2.5 GB before: N is checked first."""
    import time

    t0 = time.process_time()
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and rule in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1
    assert time.process_time() - t0 < 5.0


def test_an_interrupt_inside_compiled_code_ends_the_study_not_the_point(monkeypatch):
    """Ctrl-C (or SIGTERM) landing in numba code comes back as a SystemError whose cause is the
    KeyboardInterrupt: it was recorded as a failed point and the study went on."""
    import dcmg.studies.run as run
    from dcmg.errors import interrupted
    from dcmg.studies import load_study

    def compiled_code_interrupted(*a, **k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("CPUDispatcher returned a result with an exception set") from ki

    try:
        compiled_code_interrupted()
    except SystemError as e:
        assert interrupted(e) and not interrupted(ValueError("x"))
    st = load_study(_example("tau-coarse.toml"))
    pts = st.points()
    kinds = {p: run.value_kind([v[p] for v in pts]) for p in st.params}
    import dcmg.studies.analyses as analyses

    monkeypatch.setattr(analyses, "run_analysis", compiled_code_interrupted)
    with pytest.raises(KeyboardInterrupt):
        run.evaluate(run.task_of(st, kinds), st.raw_case, [(0, pts[0])])


def _example(name: str):
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "examples" / "studies" / name
