"""IEEE 33-bus data, MATPOWER / pandapower import, synthetic feeders, sparse paths."""

import os
from importlib import resources

import networkx as nx
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.casefile import build_case, load_case
from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.generate import generate
from dcmg.importers import feeder_to_raw, from_pandapower, read_matpower
from dcmg.model import Model
from dcmg.model.events import windows
from dcmg.model.integrate import Options, integrate_window
from dcmg.model.operating import Operating

from .test_jacobian import fd_jacobian, random_state

M_FILE = resources.files("dcmg.cases").joinpath("data/case33bw.m")
DGS = [(1, 3e6), (9, 1e6), (18, 0.75e6), (22, 0.75e6), (25, 0.75e6), (33, 1e6)]


@pytest.fixture(scope="module")
def ieee33():
    return load_case("ieee33")


def test_shipped_data_matches_published_totals():
    f = read_matpower(M_FILE)
    assert np.isclose(f.P.sum(), 3715e3) and np.isclose(f.Q.sum(), 2300e3)
    assert f.V_n == 12.66e3 and len(f.bus_ids) == 33
    assert len(f.branches) == 32 and f.open_branches == 5
    assert nx.is_tree(nx.Graph(f.branches))


def _same_network(a, b, shift=0):
    """The same grid; ``shift`` is added to every bus number of ``a`` (pandapower's 0-based bus
    indices against MATPOWER's 1-based bus numbers)."""
    import re

    na, nb = a.network, b.network

    def renumber(name):
        return re.sub(r"\d+", lambda m: str(int(m.group(0)) + shift), name)

    assert [renumber(n) for n in na.buses] == list(nb.buses) and na.dgs == nb.dgs
    assert [renumber(n) for n in na.lines] == list(nb.lines)
    for attr in ("C", "R_line", "L_line", "R_dg", "L_dg", "I_rated", "line_from", "line_to",
                 "dg_bus", "links"):
        np.testing.assert_allclose(getattr(na, attr), getattr(nb, attr), rtol=1e-12, err_msg=attr)
    np.testing.assert_allclose(Operating.base(na).G_bus, Operating.base(nb).G_bus, rtol=1e-12)


def test_import_gives_the_builtin_grid(ieee33, tmp_path):
    # the built-in case's filters are the paper completion's 0.5 ohm and 1 mH (docs/model.md),
    # not the import's per-unit default
    out = tmp_path / "imp.toml"
    r = CliRunner().invoke(cli, ["import", str(M_FILE), *sum((["--dg", f"{b}:{s:g}"] for b, s in DGS),
                                                          []), "--r-dg", "0.5", "--l-dg", "1e-3",
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    _same_network(load_case(out), ieee33)


def test_independent_pandapower_data_gives_the_same_grid(ieee33):
    """pandapower's copy of the feeder numbers its buses from 0: the DGs are placed by those
    indices, and bus i of pandapower is bus i + 1 of MATPOWER."""
    pn = pytest.importorskip("pandapower.networks")
    raw = feeder_to_raw(from_pandapower(pn.case33bw(), name="pp33"), [(b - 1, s) for b, s in DGS],
                        R_dg=0.5, L_dg=1e-3)
    _same_network(build_case(raw, "pp33"), ieee33, shift=1)


def test_dc_conversion_and_settings(ieee33):
    net, c = ieee33.network, ieee33.controller
    f = read_matpower(M_FILE)
    Vn = 12.66e3
    np.testing.assert_allclose(Operating.base(net).G_bus, np.hypot(f.P, f.Q) / Vn**2, rtol=1e-12)
    np.testing.assert_allclose(net.L_line, f.X / (2 * np.pi * 60), rtol=1e-12)
    np.testing.assert_allclose(net.R_line, f.R, rtol=1e-12)
    np.testing.assert_allclose(net.I_rated, [s / Vn for _, s in DGS], rtol=1e-12)
    assert [net.buses[k] for k in net.dg_bus] == ["B1", "B9", "B18", "B22", "B25", "B33"]
    assert np.allclose(net.I_load, 0) and np.allclose(net.C, 10e-6)
    assert np.allclose(net.R_dg, 0.5) and np.allclose(net.L_dg, 1e-3)
    assert np.isclose(c.v_tol, 0.1 * Vn / 48) and np.allclose(c.tau, 0.1)
    assert np.allclose(c.tau_p, 1) and np.allclose(c.tau_d, 1) and np.allclose(c.alpha, 1e-11)
    assert np.allclose(c.B_v, 1e-5) and np.allclose(c.B_zeta, 1e-3)
    ring = sorted(tuple(sorted(p)) for p in net.links.tolist())
    assert ring == [(0, 1), (0, 5), (1, 2), (2, 3), (3, 4), (4, 5)]


def test_ieee33_events(ieee33):
    ws = {w.start: w for w in windows(ieee33.network, ieee33.scenario)}
    net = ieee33.network
    assert not ws[0.0].op.control_on and ws[5.0].op.control_on
    G0 = net.G_load
    k12 = net.loads.index("Load12")
    assert np.isclose(ws[20.0].op.G_load[k12], 1.25 * G0[k12]) and np.isclose(ws[30.0].op.G_load[k12],
                                                                            G0[k12])
    assert not ws[55.0].op.dg_on[2] and ws[65.0].op.dg_on[2]
    op = ws[80.0].op
    assert not op.dg_on[3] and not op.bus_on[20] and not op.bus_on[21]  # DG4 sits on bus 22
    assert op.line_on.sum() == 32 - 2


def test_matpower_parsing_units_and_errors(tmp_path):
    text = M_FILE.read_text()
    p = tmp_path / "pu.m"
    # the same feeder in MATPOWER's standard units (p.u. on 10 MVA / 12.66 kV, MW): no idioms
    zb = 12.66e3**2 / 10e6
    f0 = read_matpower(M_FILE)
    body = text.split("%%-----  OPF Data")[0]
    import re

    def conv_branch(m):
        cols = m.group(0).split("\t")
        cols[3], cols[4] = f"{float(cols[3]) / zb:.12g}", f"{float(cols[4]) / zb:.12g}"
        return "\t".join(cols)

    body = re.sub(r"^\t\d+\t\d+\t[0-9.]+\t[0-9.]+\t.*$", conv_branch, body, flags=re.M)
    p.write_text(body)
    f1 = read_matpower(p, load_units="kW")
    np.testing.assert_allclose(f1.R, f0.R, rtol=1e-9)
    assert f1.notes == ["branch impedances in pu, loads in kW"]
    nob = tmp_path / "nob.m"
    nob.write_text("mpc.baseMVA = 10;\n")
    with pytest.raises(InputError, match="no mpc.bus table"):
        read_matpower(nob)
    # every statement is understood or refused, with its true line number
    n_lines = body.count("\n") + 2           # the line of the appended statement
    for extra, rule in (("mpc.bus(:, 3) = 2 * mpc.bus(:, 3);", "unrecognized statement"),
                        ("eval('mpc.baseMVA = 1;');", "unrecognized statement"),
                        ("x = 10; mpc.baseMVA = x;", "unrecognized statement"),
                        ("mpc.gen = [1 2 3];", "assigned twice")):
        bad = tmp_path / "bad.m"
        bad.write_text(body + "\n" + extra + "\n")
        with pytest.raises(InputError, match=f"bad.m:{n_lines}: .*{rule}"):
            read_matpower(bad)


@pytest.mark.parametrize("statement,base", [("mpc.baseMVA = 10", 10.0), ("mpc.baseMVA = 10;", 10.0),
                                            ("mpc.baseMVA=1e1 % MVA", 10.0), ("", 100.0)])
def test_matpower_basemva_forms(tmp_path, statement, base):
    """baseMVA with or without a semicolon, or absent (MATPOWER's default 100): the p.u. branch
    impedances scale with it; an expression or a non-positive value is refused."""
    table = ("mpc.bus = [\n 1 3 0 0 0 0 1 1 0 12.66 1 1.1 0.9;\n 2 1 100 50 0 0 1 1 0 12.66 1 1.1 0.9;"
             "\n];\nmpc.branch = [\n 1 2 0.01 0.02 0 0 0 0 0 0 1 -360 360;\n];\n")
    p = tmp_path / "c.m"
    p.write_text(f"function mpc = c\n{statement}\n{table}")
    f = read_matpower(p)
    assert np.isclose(f.R[0], 0.01 * 12.66e3 ** 2 / (base * 1e6))
    for bad, rule in (("mpc.baseMVA = 0;", "must be > 0"), ("mpc.baseMVA = -5", "must be > 0"),
                      ("mpc.baseMVA = 2*5;", "literal number"), ("mpc.baseMVA = Sb;", "literal")):
        p.write_text(f"function mpc = c\n{bad}\n{table}")
        with pytest.raises(InputError, match=f"c.m:2: mpc.baseMVA = .*{rule}"):
            read_matpower(p)


@pytest.mark.parametrize("buses,dgs,meshed", [(33, 3, 0), (100, 10, 0), (60, 6, 5), (1, 1, 0)])
def test_generated_grids_validate(buses, dgs, meshed):
    raw = generate(buses, dgs, meshed=meshed, seed=3)
    case = build_case(raw, "gen")
    net = case.network
    assert net.n_bus == buses and net.n_dg == dgs and net.n_line == buses - 1 + meshed
    g = nx.Graph(list(zip(net.line_from.tolist(), net.line_to.tolist(), strict=True)))
    if buses > 1:
        assert nx.is_connected(g) and (nx.is_tree(g) if meshed == 0 else not nx.is_tree(g))
    assert raw == generate(buses, dgs, meshed=meshed, seed=3)     # deterministic
    if buses > 1:
        assert raw != generate(buses, dgs, meshed=meshed, seed=4)
    with pytest.raises(InputError):
        generate(5, 6)


def test_sparse_and_dense_paths_agree(ieee33, monkeypatch):
    m = Model(ieee33.network, ieee33.controller, Operating.base(ieee33.network))
    y = random_state(m, np.random.default_rng(0))
    J = m.jac(0, y)
    Jn = fd_jacobian(m, y)
    np.testing.assert_allclose(J.toarray(), Jn, atol=2e-7 * np.abs(Jn).max())
    ws = windows(ieee33.network, ieee33.scenario)
    w = ws[1]
    m = Model(ieee33.network, ieee33.controller, w.op)
    y0 = dcmg.steady.network_steady_state(
        Model(ieee33.network, ieee33.controller, ws[0].op))
    t = np.linspace(5, 6, 11)
    yd, Yd, sd, _, _ = integrate_window(m, y0, 5.0, 6.0, t, Options(rtol=1e-8, atol=1e-8,
                                                                    solver="dense"))
    ys, Ys, ss, _, _ = integrate_window(m, y0, 5.0, 6.0, t, Options(rtol=1e-8, atol=1e-8,
                                                                    solver="sparse"))
    assert sd[0] == ss[0]  # same steps: the two loops are one method
    np.testing.assert_allclose(Ys, Yd, rtol=1e-8, atol=1e-6)
    from dcmg.steady import newton as E

    dense = dcmg.equilibrium(ieee33)
    monkeypatch.setattr(E, "DENSE_MAX", 10)
    sparse = dcmg.equilibrium(ieee33)
    np.testing.assert_allclose(sparse.block("I_G"), dense.block("I_G"), rtol=1e-8)


def test_ieee33_simulation_contains_and_shares(ieee33):
    traj = dcmg.simulate(ieee33, t_eval=np.linspace(0, 100, 1001))
    s = traj.summary()
    assert s["voltage_containment"]
    # after the activation transient (its window ends with DG1 still unwinding) every event window
    # ends in near-optimal sharing and consensus
    assert s["windows"][1]["sharing_spread_end"] > 0.05
    for w in s["windows"][2:]:
        assert w["sharing_spread_end"] < 0.01 and w["lambda_spread_end"] < 0.01
    assert traj.V_N.shape == (1001, 33)


def test_cli_generate(tmp_path):
    out = tmp_path / "g.toml"
    r = CliRunner().invoke(cli, ["generate", "--buses", "40", "--dgs", "4", "--meshed", "2",
                                 "--out", str(out)])
    assert r.exit_code == 0
    assert load_case(out).network.n_line == 41
    r = CliRunner().invoke(cli, ["generate", "--buses", "4", "--dgs", "9", "--out", str(out)])
    assert r.exit_code == 2


def _planted(tmp_path, monkeypatch):
    """A module on sys.path whose import would leave a marker file."""
    marker = tmp_path / "imported"
    (tmp_path / "evil_mod.py").write_text(f"open({str(marker)!r}, 'w').write('x')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return marker


def _pp_doc(tables: dict) -> dict:
    return {"_module": "pandapower.auxiliary", "_class": "pandapowerNet", "_object": tables}


def _frame_env(columns, index, data, **extra) -> dict:
    import json

    return {"_module": "pandas.core.frame", "_class": "DataFrame", "orient": "split",
            "_object": json.dumps({"columns": columns, "index": index, "data": data}),
            "dtype": {}, "is_multiindex": False, "is_multicolumn": False, **extra}


def _small_net() -> dict:
    return {"bus": _frame_env(["vn_kv", "in_service"], [0, 1], [[0.4, True], [0.4, True]]),
            "line": _frame_env(["from_bus", "to_bus", "length_km", "r_ohm_per_km",
                                "x_ohm_per_km", "parallel", "in_service"], [0],
                               [[0, 1, 0.1, 0.2, 0.1, 1, True]]),
            "load": _frame_env(["bus", "p_mw", "q_mvar", "scaling", "in_service"], [0],
                               [[1, 0.01, 0.002, 1.0, True]])}


def test_pandapower_json_is_read_as_plain_data_and_never_imports_what_it_names(tmp_path,
                                                                              monkeypatch):
    """No input can make dcmg import a module it names: an object where a table belongs, objects
    hidden in string cells, escaped or spaced keys, nested cells, duplicated keys, an extra
    top-level key. Each is refused in one line, or (a string cell in a column dcmg does not read)
    read as the plain string it is; the planted module is never imported."""
    import json
    import sys

    from dcmg.importers import import_case

    marker = _planted(tmp_path, monkeypatch)
    evil = {"_module": "evil_mod", "_class": "Anything", "_object": "{}"}
    f = tmp_path / "net.json"
    good = _small_net()

    def refused(text, rule):
        f.write_text(text)
        with pytest.raises(InputError, match=rule) as e:
            import_case(f, [(0, 1e4)])
        assert "\n" not in str(e.value)

    refused(json.dumps(_pp_doc({**good, "bus": evil})), r"names an object \(evil_mod")
    refused(json.dumps(_pp_doc({**good, "sgen": evil})), r"names an object \(evil_mod")
    refused(json.dumps(_pp_doc({**good, "std_types": {"line": evil}})), "names an object")
    refused(json.dumps(_pp_doc({**good, "bus": json.dumps(evil)})), "not a plain table")
    # escaped keys: JSON decodes \u005f to "_", so this is the same envelope
    refused(json.dumps(_pp_doc({**good, "sgen": evil})).replace('"_module": "evil',
                                                                '"\\u005fmodule": "evil'),
            r"names an object \(evil_mod")
    # a key with a leading space is not a table's key: refused as a foreign object envelope
    spaced = {" _module": "evil_mod", "_class": "X", "_object": "{}"}
    refused(json.dumps(_pp_doc({**good, "sgen": spaced})), "names an object|not a plain table")
    refused(json.dumps(_pp_doc({**good, " bus": good["bus"]})).replace('"bus": {', '"zbus": {'),
            "no bus table")
    # a nested cell (an object inside a table) is refused
    nested = _frame_env(["vn_kv", "geo"], [0, 1], [[0.4, evil], [0.4, None]])
    refused(json.dumps(_pp_doc({**good, "bus": nested})), "a cell must be a number")
    # a string cell holding an encoded object, in a column dcmg does not read: a plain string
    cell = _frame_env(["vn_kv", "name"], [0, 1], [[0.4, json.dumps(evil)], [0.4, "b"]])
    f.write_text(json.dumps(_pp_doc({**good, "bus": cell})))
    import_case(f, [(0, 1e4)])
    # duplicated keys and extra top-level keys
    refused(json.dumps(_pp_doc(good))[:-1] + ', "_object": {}}', "given twice")
    refused(json.dumps({**_pp_doc(good), "_module2": "evil_mod"}), "not a pandapower network")
    refused(json.dumps(_pp_doc(good)).replace("0.01", "NaN", 1), "not JSON")
    for text, rule in (("", "empty file"), ('{"_module": "pandapower.aux', "not valid JSON"),
                       ('{"a": 1}', "not a pandapower network"), ("[1, 2]", "not a pandapower")):
        refused(text, rule)
    with pytest.raises(InputError, match="cannot read"):
        import_case(tmp_path / "missing.json", [(1, 1e6)])
    assert not marker.exists() and "evil_mod" not in sys.modules


def test_pandapower_values_are_checked(tmp_path):
    """Bad values in the tables dcmg reads give one line naming the table, row and column."""
    import json

    from dcmg.importers import import_case

    f = tmp_path / "net.json"
    for table, col, val, rule in (("bus", "vn_kv", 0.0, "finite number > 0"),
                                  ("bus", "vn_kv", "x", "must be a number"),
                                  ("load", "p_mw", -0.1, "must draw power"),
                                  ("line", "from_bus", 0.5, "must be an integer"),
                                  ("line", "in_service", 1, "true or false")):
        net = _small_net()
        body = json.loads(net[table]["_object"])
        body["data"][0][body["columns"].index(col)] = val
        net[table]["_object"] = json.dumps(body)
        f.write_text(json.dumps(_pp_doc(net)))
        with pytest.raises(InputError, match=rule):
            import_case(f, [(0, 1e4)])


def test_a_real_pandapower_file_passes_the_check(tmp_path):
    pp = pytest.importorskip("pandapower")
    pn = pytest.importorskip("pandapower.networks")
    from dcmg.importers import read_pandapower_json

    f = tmp_path / "case33.json"
    pp.to_json(pn.case33bw(), str(f))
    net = read_pandapower_json(f)
    assert len(net.bus) == 33


# --- readable case files ---------------------------------------------------------------------


def _header(text: str) -> str:
    out = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        out.append(line)
    return "\n".join(out)


def _check_layout(text: str, raw: dict):
    import re

    from dcmg.casewriter import ORDER, WIDTH

    heads = [m.group(1) for m in re.finditer(r"^\[\[?([A-Za-z_]+)", text, re.M)]
    rank = [ORDER.index(h) for h in heads if h in ORDER]
    assert rank == sorted(rank), "tables out of the documented order"
    for kind in ("bus", "line", "dg", "load", "event"):
        assert text.count(f"\n[[{kind}]]\n") == len(raw.get(kind) or []), kind
    for line in text.splitlines():
        if line.startswith("    "):                      # wrapped arrays stay within the width
            assert len(line) <= WIDTH
        assert "\n" not in line


@pytest.mark.parametrize("name", ["paper4", "ieee33"])
def test_shipped_cases_round_trip_through_the_writer(name):
    import tomllib
    from importlib import resources

    from dcmg.casewriter import case_text

    text = resources.files("dcmg.cases").joinpath(f"{name}.toml").read_text("utf-8")
    raw = tomllib.loads(text)
    out = case_text(raw, "made by a test")
    assert tomllib.loads(out) == raw                     # the same case
    assert case_text(tomllib.loads(out), "made by a test") == out   # the same file
    _check_layout(out, raw)
    if name == "ieee33":      # the shipped file is itself written by the writer
        assert case_text(raw, _header(text)) == text


@settings(max_examples=25, deadline=None)
@given(buses=st.integers(2, 120), dgs=st.integers(1, 8), meshed=st.integers(0, 3),
       seed=st.integers(0, 10_000))
def test_generated_case_files_round_trip(tmp_path_factory, buses, dgs, meshed, seed):
    import tomllib

    from dcmg.casewriter import case_text, write_case

    dgs = min(dgs, buses)
    raw = generate(buses, dgs, meshed=min(meshed, max(0, buses - 3)), seed=seed)
    path = tmp_path_factory.mktemp("rt") / "g.toml"
    write_case(raw, path, "# generated by a test")
    text = path.read_text()
    back = tomllib.loads(text)
    assert back == raw
    assert case_text(back, _header(text)) == text          # write, load, write: the same file
    _check_layout(text, raw)


def test_cli_generate_and_import_write_readable_files(tmp_path):
    import tomllib
    from importlib import resources

    from dcmg.casewriter import case_text

    g = tmp_path / "g.toml"
    r = CliRunner().invoke(cli, ["generate", "--buses", "30", "--dgs", "3", "--seed", "2",
                                 "--out", str(g)])
    assert r.exit_code == 0, r.output
    m = str(resources.files("dcmg.cases").joinpath("data/case33bw.m"))
    i = tmp_path / "i.toml"
    r = CliRunner().invoke(cli, ["import", m, "--dg", "1:3e6", "--dg", "18:1e6", "--out", str(i)])
    assert r.exit_code == 0, r.output
    for f, first in ((g, "# Generated by dcmg"), (i, "# Imported by dcmg")):
        text = f.read_text()
        assert text.startswith(first)
        raw = tomllib.loads(text)
        assert case_text(raw, _header(text)) == text
        _check_layout(text, raw)
        assert "--dg" in text.splitlines()[0] or "--buses 30" in text.splitlines()[0]


# --- synthetic feeders a planner would accept ------------------------------------------------


def _planning_criteria(raw):
    """The nominal equilibrium of a generated feeder: unsaturated, every DG and bus voltage in
    the band, proportional sharing (to the consensus leakage's precision)."""
    case = build_case(raw, "gen")
    eq = dcmg.equilibrium(case)
    assert not eq.saturated.any(), "a DG saturated at nominal load"
    assert eq.voltage_ok and eq.bus_voltage_ok
    assert eq.sharing_spread < 1e-3
    return case, eq


def _conductor_of_every_line(raw):
    from dcmg.generate import conductor_table

    # a line's R / X (= R / (2 pi 60 L)) is its conductor's, whatever its length or paralleling
    ratios = np.array([c["R_per_km"] / c["X_per_km"] for c in conductor_table()])
    for ln in raw["line"]:
        rx = ln["R"] / (2 * np.pi * 60.0 * ln["L"])
        assert np.min(np.abs(ratios / rx - 1)) < 1e-9, ln["name"]


# CI runs a fixed set of 20 examples (derandomized, so that it is repeatable); set
# DCMG_FEEDER_EXAMPLES=300 to explore fresh random ones
@settings(max_examples=int(os.environ.get("DCMG_FEEDER_EXAMPLES", "20")), deadline=None,
          derandomize="DCMG_FEEDER_EXAMPLES" not in os.environ)
@given(buses=st.sampled_from([33, 60, 100, 200, 500, 1000]), per_dg=st.integers(5, 40),
       seed=st.integers(0, 100_000), meshed=st.integers(0, 4))
def test_generated_feeders_meet_the_planning_criteria(buses, per_dg, seed, meshed):
    from dcmg.generate import DG_RATIO_RANGE, OVERHEAD_BRANCHING, feeder_statistics

    dgs = max(1, buses // per_dg)
    raw = generate(buses, dgs, seed=seed, meshed=meshed)
    _planning_criteria(raw)
    _conductor_of_every_line(raw)
    s = feeder_statistics(raw)
    assert DG_RATIO_RANGE[0] <= s["dg_ratio"] <= DG_RATIO_RANGE[1]
    if meshed == 0:            # the degree targets hold for the tree (ties add degree)
        lo, hi = OVERHEAD_BRANCHING[0]
        slack = 3 * np.sqrt(0.25 / buses) + 2 / buses      # sampling and the sum's nudges
        assert lo - slack <= s["degree_3"] <= hi + slack
        assert s["degree_4_plus"] <= OVERHEAD_BRANCHING[1][1] + slack
        assert s["degree_mean"] == pytest.approx(2 - 2 / buses)


def _run_keeps_the_promise(raw):
    """The generated scenario's own run (docs/feeders.md, What generate promises): after the
    activation no DG saturated at any output time, the DG voltages within the band throughout,
    and a sharing spread below 1e-2 at t_end."""
    from dcmg import metrics

    case = build_case(raw, "gen")
    t_act = next(e["t"] for e in raw["event"] if e["action"] == "activate")
    t_end = case.scenario.t_end
    tr = dcmg.simulate(case, t_eval=np.linspace(0.0, t_end, 1001))
    c = case.controller
    sat = metrics.saturated(tr.block("v"), c.v_pos, c.v_neg) & c.nested_family & tr.dg_on
    sat[tr.t < t_act] = False
    hit = np.flatnonzero(sat.any(axis=1))
    assert not hit.size, (f"{sat[hit[0]].sum()} of {case.network.n_dg} DGs saturated at "
                          f"t = {tr.t[hit[0]]:g} s")
    s = tr.summary()
    assert s["voltage_containment"], (s["u_min"], s["u_max"])
    spread = metrics.sharing_spread(tr.I_G[-1], case.network.I_rated, tr.dg_on[-1])
    assert tr.t[-1] == t_end and spread < 1e-2, f"sharing spread {spread:.3g} at t = {t_end:g} s"


def test_the_generated_scenario_of_the_issue_keeps_the_promise():
    """``dcmg generate --buses 200 --dgs 20`` simulated: from lambda = 0 (the former scenario) 17
    of its 20 DGs were saturated at t = 10 s and the spread was 0.17."""
    _run_keeps_the_promise(generate(200, 20, seed=0))


@settings(max_examples=int(os.environ.get("DCMG_FEEDER_EXAMPLES", "6")), deadline=None,
          derandomize="DCMG_FEEDER_EXAMPLES" not in os.environ)
@given(buses=st.sampled_from([33, 60, 100, 200, 500, 1000]), per_dg=st.integers(1, 40),
       seed=st.integers(0, 100_000), meshed=st.integers(0, 4),
       style=st.sampled_from(["overhead", "cable"]),
       loading=st.just(1.0) | st.floats(0.3, 1.0), dg_ratio=st.none() | st.floats(1.0, 2.0))
def test_generated_scenarios_keep_the_promise(buses, per_dg, seed, meshed, style, loading,
                                              dg_ratio):
    """Both promises on the same unstressed grid: its nominal equilibrium and its own run."""
    raw = generate(buses, max(1, buses // per_dg), seed=seed, meshed=meshed, style=style,
                   loading=loading, dg_ratio=dg_ratio)
    _planning_criteria(raw)
    _run_keeps_the_promise(raw)


@pytest.mark.parametrize("loading,dg_ratio", [(10.0, 0.2), (1.6, 1.0)])
def test_stressed_generated_scenarios_run(loading, dg_ratio):
    """A stressed grid may have no equilibrium to start warm from (here the load needs up to 50
    times the DGs' ratings): its scenario must still run to its end."""
    case = build_case(generate(60, 6, seed=0, loading=loading, dg_ratio=dg_ratio), "stressed")
    tr = dcmg.simulate(case, t_eval=np.linspace(0.0, 10.0, 11))
    assert tr.t[-1] == 10.0


@pytest.mark.parametrize("buses", [3000, 10000])
def test_large_generated_feeders_meet_the_planning_criteria(buses):
    from dcmg.generate import DG_RATIO_RANGE, OVERHEAD_BRANCHING, feeder_statistics

    raw = generate(buses, buses // 10, seed=1)
    case, eq = _planning_criteria(raw)
    assert case.network.n_bus == buses
    _conductor_of_every_line(raw)
    s = feeder_statistics(raw)
    assert DG_RATIO_RANGE[0] <= s["dg_ratio"] <= DG_RATIO_RANGE[1]
    slack = 3 * np.sqrt(0.25 / buses) + 2 / buses
    assert OVERHEAD_BRANCHING[0][0] - slack <= s["degree_3"] <= OVERHEAD_BRANCHING[0][1] + slack
    assert s["degree_4_plus"] <= OVERHEAD_BRANCHING[1][1] + slack


def test_ieee33_sits_inside_the_generated_distribution():
    from dcmg.cases import builtin_raw
    from dcmg.generate import feeder_statistics

    ref = feeder_statistics(builtin_raw("ieee33"))
    gen = [feeder_statistics(generate(33, 6, seed=s)) for s in range(200)]
    for key in ("degree_1", "degree_2", "degree_3", "degree_4_plus", "hops_mean", "hops_max",
                "R_median_ohm", "R_p90_ohm", "load_median_kW", "load_p90_kW", "load_total_kW",
                "dg_ratio"):
        vals = np.array([g[key] for g in gen])
        lo, hi = np.percentile(vals, [2, 98])
        assert lo <= ref[key] <= hi, f"{key}: ieee33 {ref[key]:.4g} outside [{lo:.4g}, {hi:.4g}]"


def test_cable_style_follows_the_published_degree_mixture():
    from scipy import optimize, stats

    from dcmg.generate import DEGREE_MIXTURE, feeder_statistics

    # the reference: the mixture's ceil-discretized pmf from scipy's Gamma, tilted here (by root
    # finding on the tilt itself, not on its logarithm) to a tree's mean degree
    n = 10_000
    k = np.arange(1, 31)
    pmf = sum(w * (stats.gamma.cdf(k, a, scale=b) - stats.gamma.cdf(k - 1, a, scale=b))
              for w, a, b in DEGREE_MIXTURE)
    t = optimize.brentq(lambda t: (k * pmf * t ** k).sum() / (pmf * t ** k).sum()
                        - (2 - 2 / n), 1e-6, 10.0)
    ref = pmf * t ** k / (pmf * t ** k).sum()
    s = feeder_statistics(generate(n, 100, seed=2, style="cable"))
    assert s["degree_1"] == pytest.approx(ref[0], abs=0.015)
    assert s["degree_2"] == pytest.approx(ref[1], abs=0.015)
    assert s["degree_3"] == pytest.approx(ref[2], abs=0.015)
    assert s["degree_4_plus"] == pytest.approx(ref[3:].sum(), abs=0.015)


def test_stress_options_change_what_they_say():
    from dcmg.generate import feeder_statistics

    base = feeder_statistics(generate(200, 10, seed=5, dg_ratio=1.5))
    heavy = feeder_statistics(generate(200, 10, seed=5, dg_ratio=1.5, loading=1.4))
    assert heavy["load_total_kW"] == pytest.approx(1.4 * base["load_total_kW"], rel=1e-12)
    assert base["dg_ratio"] == pytest.approx(1.5, rel=1e-12)
    assert heavy["dg_ratio"] == pytest.approx(1.5 / 1.4, rel=1e-12)
    short = generate(200, 10, seed=5, dg_ratio=0.8, loading=1.5)
    eq = dcmg.equilibrium(build_case(short, "short"))
    assert eq.to_dict()["I_G_pu"][0] > 1.0          # every DG above its rating: stressed


_MP = """function mpc = t
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
{bus}
];
mpc.branch = [
{branch}
];
"""
_LINE12 = "1 2 0.01 0.02 0 0 0 0 0 0 1 -360 360"


@pytest.mark.parametrize("bus,branch,rule", [
    ("", _LINE12, "mpc.bus is empty"),
    ("1 3 0 0 0 0 1 1 0 1e300 1 1.1 0.9\n2 1 100 50 0 0 1 1 0 1e300 1 1.1 0.9", _LINE12,
     r"BASE_KV = 1e\+300: must be in"),
    ("1 3 0 0 0 0 1 1 0 12.66 1 1.1 0.9\n2.5 1 100 50 0 0 1 1 0 12.66 1 1.1 0.9",
     "1 2.5 0.01 0.02 0 0 0 0 0 0 1 -360 360", "2.5 is not a positive integer"),
    ("1 3 0 0 0 0 1 1 0 12.66 1 1.1 0.9\n2 1 -100 50 0 0 1 1 0 12.66 1 1.1 0.9", _LINE12,
     "a load must draw real power"),
])
def test_matpower_files_that_cannot_be_a_feeder_are_refused_in_one_line(tmp_path, bus, branch,
                                                                         rule):
    from dcmg.importers import import_case

    f = tmp_path / "t.m"
    f.write_text(_MP.format(bus=bus, branch=branch))
    with pytest.raises(InputError, match=rule) as e:
        import_case(f, [(1, 1e6)])
    assert "\n" not in str(e.value)


def test_a_one_bus_matpower_feeder_imports(tmp_path):
    """One bus and no branch is a feeder: its DG feeds the bus's own load."""
    from dcmg.importers import import_case

    f = tmp_path / "t.m"
    f.write_text(_MP.format(bus="1 3 100 0 0 0 1 1 0 12.66 1 1.1 0.9", branch=""))
    case = build_case(import_case(f, [(1, 1e6)]), "t")
    assert case.network.n_bus == 1 and case.network.n_line == 0
    assert case.network.G_load[0] == pytest.approx(100e6 / 12660.0**2)


@pytest.mark.parametrize("table, bad", [("branch", "2.5"), ("gen", "1.5"), ("branch", "7")])
def test_a_bus_number_that_is_not_in_the_bus_table_is_refused_not_rounded(tmp_path, table, bad):
    """A branch end or a generator bus of 2.5 was rounded to bus 2 in silence."""
    from dcmg.importers import read_matpower

    rows = {"branch": ["1 2 0.01 0.01 0 0 0 0 0 0 1", "2 3 0.01 0.01 0 0 0 0 0 0 1"],
            "gen": ["1 0 0 0 0 1 100 1"]}
    if table == "branch":
        rows["branch"][1] = f"{bad} 3 0.01 0.01 0 0 0 0 0 0 1"
    else:
        rows["gen"][0] = f"{bad} 0 0 0 0 1 100 1"
    f = tmp_path / "m.m"
    f.write_text("function mpc = m\nmpc.version = '2';\nmpc.baseMVA = 10;\nmpc.bus = [\n"
                 "1 3 0 0 0 0 1 1 0 12.66 1 1.1 0.9;\n2 1 0.1 0.05 0 0 1 1 0 12.66 1 1.1 0.9;\n"
                 "3 1 0.1 0.05 0 0 1 1 0 12.66 1 1.1 0.9;\n];\n"
                 "mpc.gen = [\n" + ";\n".join(rows["gen"]) + ";\n];\n"
                 "mpc.branch = [\n" + ";\n".join(rows["branch"]) + ";\n];\n")
    with pytest.raises(InputError, match=f"= {bad}: not a bus number") as e:
        read_matpower(f)
    assert "\n" not in str(e.value)
