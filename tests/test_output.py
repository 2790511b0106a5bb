"""Output directories are units: validated before the work, replaced whole, listed in a manifest,
never half-written, and cleaned of what killed runs left behind."""

import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import dcmg
from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.io import MANIFEST, check_output_dir, output_dir, save, to_json


def _manifest_ok(d):
    m = json.loads((d / MANIFEST).read_text())
    assert m["complete"] is True
    listed = {f["path"] for f in m["files"]}
    on_disk = {p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()} - {MANIFEST}
    assert listed == on_disk
    for f in m["files"]:
        assert hashlib.sha256((d / f["path"]).read_bytes()).hexdigest() == f["sha256"]


def test_a_rerun_replaces_the_whole_directory(tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "12", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "dg_voltages.png").exists()
    _manifest_ok(out)
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "12", "--no-figures", "--out",
                                 str(out)])
    assert r.exit_code == 0, r.output
    assert not list(out.glob("*.png"))                       # no stale figures beside new data
    _manifest_ok(out)
    assert not [p for p in tmp_path.iterdir() if p.name != "run"]   # no temporary siblings
    t = pd.read_csv(out / "timeseries.csv", index_col=0).index
    assert t.is_unique and t.is_monotonic_increasing            # full-precision times


def test_out_is_checked_before_any_computation(tmp_path):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    for cmd in (["simulate", "paper4"], ["equilibrium", "paper4"], ["eig", "paper4"],
                ["certify", "paper4"], ["reproduce"]):
        r = CliRunner().invoke(cli, [*cmd, "--out", str(foreign)])
        assert r.exit_code == 2 and "not a dcmg output directory" in r.output, (cmd, r.output)
    assert (foreign / "notes.txt").read_text() == "keep me"
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        check_output_dir(f)
    for cmd in (["generate", "--buses", "5", "--dgs", "1"],):
        r = CliRunner().invoke(cli, [*cmd, "--out", str(tmp_path)])
        assert r.exit_code == 2 and "is a directory" in r.output


def test_a_failure_while_writing_keeps_the_earlier_output(tmp_path):
    out = tmp_path / "res"
    eq = dcmg.equilibrium(dcmg.load_case("paper4"))
    eq.save(out)
    before = (out / "equilibrium.json").read_bytes()

    def broken(d):
        (d / "half.txt").write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        save(out, broken)
    assert (out / "equilibrium.json").read_bytes() == before and not (out / "half.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_what_a_killed_run_left_is_removed(tmp_path):
    dead = 2 ** 22 + 12345                                # no such process
    while True:
        try:
            os.kill(dead, 0)
            dead += 1
        except ProcessLookupError:
            break
        except PermissionError:
            dead += 1
    stale = tmp_path / f".res.dcmg-partial-{dead}-abc"
    stale.mkdir()
    (stale / "timeseries.csv").write_text("t\n")
    live = tmp_path / f".res.dcmg-partial-{os.getpid()}-xyz"   # a run still going: left alone
    live.mkdir()
    with output_dir(tmp_path / "res") as d:
        (d / "a.txt").write_text("a")
    assert not stale.exists() and live.exists()
    assert (tmp_path / "res" / "a.txt").read_text() == "a"


def test_a_solver_failure_names_the_state_and_keeps_the_partial_trajectory(tmp_path):
    from dcmg.errors import SolverError

    case = dcmg.load_case("paper4", scheme="4")
    with pytest.raises(SolverError, match=r"stopped at t = .* s .* fastest-moving state there is") as e:
        dcmg.simulate(case, h_max=1e-15)
    assert e.value.partial is not None and e.value.partial.t.size >= 1
    # the CLI: exit 3, one line, the partial trajectory saved and marked incomplete
    out = tmp_path / "fail"
    import subprocess
    import sys

    code = ("import sys, dcmg.cli as c; s = sys.modules['dcmg.simulate']; o = s.simulate;"
            "s.simulate = lambda *a, **k: o(*a, **{**k, 'h_max': 1e-15}); c.main()")
    p = subprocess.run([sys.executable, "-c", code, "simulate", "paper4", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 3 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "marked incomplete" in p.stderr
    m = json.loads((out / MANIFEST).read_text())
    assert m["complete"] is False and (out / "timeseries.csv").exists()


# --- output selection and thinning ---------------------------------------------------------


@pytest.fixture(scope="module")
def paper4_run():
    return dcmg.simulate(dcmg.load_case("paper4"), t_end=60.0)


def _windows(traj):
    """First and last row of every event window."""
    w = traj.window_index
    first = [int(i) for i in np.flatnonzero(np.r_[True, w[1:] != w[:-1]])]
    last = [*(i - 1 for i in first[1:]), traj.t.size - 1]
    return list(zip(first, last, strict=True))


def test_selected_and_thinned_output_keeps_what_was_asked(tmp_path, paper4_run):
    tr = paper4_run
    net = tr.case.network
    full = tr.to_frame()
    tr.save(tmp_path / "full", figures=False)
    tr.save(tmp_path / "thin", figures=False, select="dg,buses", every=10)
    thin = pd.read_csv(tmp_path / "thin" / "timeseries.csv", index_col=0,
                       float_precision="round_trip")
    want = (["window"] + [f"u[{d}]" for d in net.dgs]
            + [f"integration_error[{d}]" for d in net.dgs] + [f"I_G[{d}]" for d in net.dgs]
            + [f"V_N[{b}]" for b in net.buses])
    assert list(thin.columns) == want
    # the rows: every 10th of each window counted from its first, and each window's last
    rows = sorted({i for a, b in _windows(tr) for i in [*range(a, b + 1, 10), b]})
    assert len(thin) == len(rows) < tr.t.size / 5
    np.testing.assert_array_equal(thin.index.to_numpy(float), tr.t[rows])
    np.testing.assert_allclose(thin.to_numpy(float), full.iloc[rows][want].to_numpy(float),
                               rtol=1e-9, atol=1e-12)
    # summary.json comes from the whole run, which a summary of the kept rows would not match
    s_full = json.loads((tmp_path / "full" / "summary.json").read_text())
    s_thin = json.loads((tmp_path / "thin" / "summary.json").read_text())
    assert s_thin == s_full
    sub = dcmg.Trajectory(tr.case, tr.t[rows], tr.y[rows], tr.u[rows], tr.window_index[rows],
                          tr.windows, tr.window_end_states, tr.stats)
    assert json.loads(to_json(sub.summary())) != s_full


def test_thinning_by_a_time_spacing(paper4_run):
    tr = paper4_run
    df = tr.to_frame(select=["V_N"], dt=0.5)
    assert list(df.columns) == ["window"] + [f"V_N[{b}]" for b in tr.case.network.buses]
    t = df.index.to_numpy(float)
    ends = {tr.t[i] for ab in _windows(tr) for i in ab}
    assert ends <= set(t)                              # event instants and window ends kept
    others = np.array([x for x in t if x not in ends])
    k = np.floor(others / 0.5)
    assert len(set(k)) == len(k)                       # at most one more time per 0.5 s
    assert len(set(np.floor(t / 0.5))) >= 0.9 * 60 / 0.5
    assert len(t) < 0.1 * tr.t.size


def test_bad_selections_are_one_line_errors(paper4_run, tmp_path):
    for kw, match in (({"select": "V_N,nope"}, "'nope': not a quantity or group"),
                      ({"select": "v_C"}, "no v_C states"),
                      ({"select": ""}, "give quantity or group names"),
                      ({"every": 0}, "every = 0"), ({"dt": -1.0}, "dt = -1.0"),
                      ({"every": 2, "dt": 1.0}, "not both")):
        with pytest.raises(InputError, match=match):
            paper4_run.save(tmp_path / "x", **kw)
    assert not (tmp_path / "x").exists()                # refused before anything is written


def test_simulate_cli_save_and_thinning(tmp_path):
    base = ["simulate", "paper4", "--t-end", "12", "--no-figures"]
    r = CliRunner().invoke(cli, [*base, "--out", str(tmp_path / "full")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, [*base, "--format", "parquet", "--save", "u,lambda",
                                 "--dt-out", "1", "--out", str(tmp_path / "thin")])
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(tmp_path / "thin" / "timeseries.parquet")
    net = dcmg.load_case("paper4").network
    assert list(df.columns) == (["window"] + [f"u[{d}]" for d in net.dgs]
                                + [f"lambda[{d}]" for d in net.dgs])
    assert len(df) < 40 and f"{len(df)} of " in r.output
    s_full = json.loads((tmp_path / "full" / "summary.json").read_text())
    s_thin = json.loads((tmp_path / "thin" / "summary.json").read_text())
    s_full.pop("stats"), s_thin.pop("stats")           # wall times differ between runs
    assert s_thin == s_full
    _manifest_ok(tmp_path / "thin")
    for args, match in ((["--save", "nope"], "'nope'"), (["--every", "2", "--dt-out", "1"],
                                                          "give one of them")):
        r = CliRunner().invoke(cli, [*base, *args, "--out", str(tmp_path / "bad")])
        assert r.exit_code == 2 and match in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def _dead_pid() -> int:
    pid = 2 ** 22 + 54321
    while True:
        try:
            os.kill(pid, 0)
            pid += 1
        except ProcessLookupError:
            return pid
        except PermissionError:
            pid += 1


def test_a_run_killed_between_moving_the_earlier_output_aside_and_placing_its_own_loses_nothing(
        tmp_path):
    """Where no atomic exchange exists, replacing an output takes two renames; a run killed
    between them leaves the earlier output aside and none in place: the next run puts it back,
    and keeps it when that run fails too."""
    aside = tmp_path / f".res.dcmg-old-{_dead_pid()}-abc" / "res"
    aside.mkdir(parents=True)
    (aside / "equilibrium.json").write_text("earlier")
    with pytest.raises(RuntimeError), output_dir(tmp_path / "res") as d:
        (d / "half.txt").write_text("half")
        raise RuntimeError("killed again")
    assert (tmp_path / "res" / "equilibrium.json").read_text() == "earlier"
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_replacing_an_output_leaves_no_sibling_with_or_without_the_exchange(tmp_path,
                                                                           monkeypatch):
    import dcmg.io as io

    for exchange in (True, False):
        if not exchange:
            monkeypatch.setattr(io, "_exchange", lambda a, b: False)
        out = tmp_path / f"res-{exchange}"
        for k in range(3):
            with output_dir(out) as d:
                (d / "a.txt").write_text(str(k))
            assert (out / "a.txt").read_text() == str(k)
        assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(f".res-{exchange}")) \
            == []


@pytest.mark.parametrize("name", ["res**1", "r[1]", "a*b?"])
def test_output_names_with_glob_characters_are_plain_names(tmp_path, name):
    for k in range(2):
        with output_dir(tmp_path / name) as d:
            (d / "a.txt").write_text(str(k))
    assert (tmp_path / name / "a.txt").read_text() == "1"


def test_a_file_size_limit_while_writing_is_one_line_and_keeps_nothing_partial(tmp_path):
    """ulimit -f: the write fails with EFBIG (Python ignores SIGXFSZ): one line, exit 2."""
    import subprocess
    import sys

    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000)); "
            "from dcmg.cli import main; sys.argv = ['dcmg'] + sys.argv[1:]; main()")
    r = subprocess.run([sys.executable, "-c", code, "simulate", "paper4", "--t-end", "1",
                        "--out", str(tmp_path / "res")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0] and "File too large" in lines[0], lines
    assert not (tmp_path / "res").exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_out_that_cannot_be_a_path_is_refused_before_the_computation(tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "1", "--out", "a" * 300])
    assert r.exit_code == 2 and "at most 255" in r.output, r.output
    r = CliRunner().invoke(cli, ["simulate", "paper4", "--t-end", "1", "--out", ""])
    assert r.exit_code == 2 and "an empty path" in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="renameat2 is Linux's")
def test_on_linux_an_output_is_replaced_by_one_exchange_never_by_two_renames(tmp_path,
                                                                             monkeypatch):
    """With the exchange there is no moment without an output: replacing works even when a
    plain rename of the directories would fail (the fallback's two renames)."""
    import dcmg.io as io

    out = tmp_path / "res"
    with output_dir(out) as d:
        (d / "a.txt").write_text("old")

    def no_rename(a, b):
        if Path(a).is_dir():
            raise AssertionError("a directory was renamed: the exchange was not used")
        return os.rename(a, b)

    monkeypatch.setattr(io.os, "replace", no_rename)
    with output_dir(out) as d:
        (d / "a.txt").write_text("new")
    assert (out / "a.txt").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_a_complete_result_that_cannot_be_put_in_place_is_kept_and_named(tmp_path, monkeypatch):
    """The earlier output cannot be moved (a directory without write permission: moving it
    needs it): the new result is not deleted but kept beside it, and the one-line error names
    where."""
    import dcmg.io as io
    from dcmg.errors import WriteError

    out = tmp_path / "res"
    with output_dir(out) as d:
        (d / "a.txt").write_text("old")

    def refused(new, target):
        raise PermissionError(13, "Permission denied", str(target))

    monkeypatch.setattr(io, "_swap", refused)
    with pytest.raises(WriteError, match="kept in") as e, output_dir(out) as d:
        (d / "a.txt").write_text("new")
    kept = Path(str(e.value).rsplit("kept in ", 1)[1])
    assert (kept / "a.txt").read_text() == "new" and (kept / MANIFEST).is_file()
    assert (out / "a.txt").read_text() == "old"
