"""`dcmg import`'s defaults: DG filters per unit of each DG, and buses named by the source's own
identifiers (MATPOWER's BUS_I, pandapower's net.bus.index)."""

import numpy as np
import pytest
from click.testing import CliRunner

import dcmg
from dcmg.casefile import build_case, load_case
from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.importers import import_case, read_matpower

# A 400 V cable feeder: 13 buses, NAYY 4x150 SE sections (0.208 + j0.080 ohm/km, the usual
# European LV cable), household loads of 5-13 kW at Q = 0.33 P (cos phi 0.95), 104 kW in all.
SECTIONS = [(1, 2, 35), (2, 3, 40), (3, 4, 30), (4, 5, 45), (5, 6, 25), (6, 7, 50), (4, 8, 30),
            (8, 9, 40), (9, 10, 35), (2, 11, 60), (11, 12, 30), (12, 13, 40)]   # from, to, m
LOADS_KW = {2: 8, 3: 11, 4: 6, 5: 9, 6: 12, 7: 7, 8: 10, 9: 5, 10: 9, 11: 13, 12: 6, 13: 8}
R_KM, X_KM = 0.208, 0.080
#: a 100 kVA unit at the feeder's head and a 30 kVA one at its far end (rating / load 1.19)
LV_DGS = [(1, 100e3), (7, 30e3)]


def _lv_file(path, base_kv=0.4, ids=None):
    """The feeder as a MATPOWER case in MATPOWER's own units (branches in p.u. on 1 MVA and
    400 V, loads in MW); ``base_kv`` sets BASE_KV, i.e. the same per-unit feeder at another
    voltage level; ``ids`` renumbers the buses."""
    ids = ids or {b: b for b in range(1, 14)}
    base_mva = 1.0
    zb = 400.0 ** 2 / (base_mva * 1e6)
    bus = [f" {ids[b]} {3 if b == 1 else 1} {LOADS_KW.get(b, 0) / 1e3:.6g} "
           f"{0.33 * LOADS_KW.get(b, 0) / 1e3:.6g} 0 0 1 1 0 {base_kv:g} 1 1.1 0.9;"
           for b in range(1, 14)]
    br = [f" {ids[a]} {ids[b]} {R_KM * m / 1e3 / zb:.12g} {X_KM * m / 1e3 / zb:.12g} 0 0 0 0 0 0 1 "
          "-360 360;" for a, b, m in SECTIONS]
    path.write_text(f"function mpc = lv\nmpc.version = '2';\nmpc.baseMVA = {base_mva:g};\n"
                    "mpc.bus = [\n" + "\n".join(bus) + "\n];\nmpc.branch = [\n" + "\n".join(br)
                    + "\n];\n")
    return path


def _dg_args(dgs):
    return [a for b, s in dgs for a in ("--dg", f"{b}:{s:g}")]


def test_import_of_a_400_V_feeder_is_in_band(tmp_path):
    """With the default filters the nominal equilibrium of a 400 V feeder lies in the band, no DG
    saturated, sharing in proportion. (The former default, 0.5 ohm for every DG, drops
    0.5 ohm x 250 A = 125 V, 31 % of V_n, at the larger DG's rated current.)"""
    m = _lv_file(tmp_path / "lv.m")
    out = tmp_path / "lv.toml"
    r = CliRunner().invoke(cli, ["import", str(m), *_dg_args(LV_DGS), "--out", str(out)])
    assert r.exit_code == 0, r.output
    case = load_case(out)
    net, c = case.network, case.controller
    assert net.V_n == 400.0
    eq = dcmg.equilibrium(case)
    V = eq.block("V_N")
    assert eq.bus_voltage_ok, f"buses at {V.min():.1f}-{V.max():.1f} V, band {c.V_min}-{c.V_max} V"
    assert eq.voltage_ok and not eq.saturated.any()
    assert eq.sharing_spread < 1e-3
    # the rule of the default: at its rated current each filter drops 0.5 % of V_n, L / R = 2 ms
    np.testing.assert_allclose(net.R_dg * net.I_rated, 0.005 * net.V_n, rtol=1e-12)
    np.testing.assert_allclose(net.L_dg / net.R_dg, 2e-3, rtol=1e-12)
    assert "DG filters R = 0.5 % of V_n / I_rated" in out.read_text().splitlines()[1]


def test_the_default_filters_make_the_import_independent_of_the_voltage_level(tmp_path):
    """The same per-unit feeder at 400 V and at 12.66 kV has the same per-unit equilibrium: the
    default filter is a fixed share of each DG's base impedance, so nothing else sets a scale."""
    per_unit = {}
    for kv in (0.4, 12.66):
        raw = import_case(_lv_file(tmp_path / f"lv{kv:g}.m", base_kv=kv), LV_DGS)
        eq = dcmg.equilibrium(build_case(raw, "lv"))
        Vn = kv * 1e3
        I_rated = np.array([s / Vn for _, s in LV_DGS])
        per_unit[kv] = np.concatenate([eq.block("V_N") / Vn, eq.block("I_G") / I_rated])
        assert eq.bus_voltage_ok and not eq.saturated.any(), kv
    np.testing.assert_allclose(per_unit[0.4], per_unit[12.66], rtol=1e-9)


def test_given_filters_are_used_for_every_dg(tmp_path):
    m = _lv_file(tmp_path / "lv.m")
    raw = import_case(m, LV_DGS, R_dg=0.01)
    assert [d["R"] for d in raw["dg"]] == [0.01, 0.01]
    assert [d["L"] for d in raw["dg"]] == pytest.approx([2e-5, 2e-5], rel=1e-12)   # L / R = 2 ms
    raw = import_case(m, LV_DGS, R_dg=0.01, L_dg=1e-4)
    assert [d["L"] for d in raw["dg"]] == [1e-4, 1e-4]
    with pytest.raises(InputError, match="R_dg = -1: must be > 0"):
        import_case(m, LV_DGS, R_dg=-1)


def test_matpower_dgs_are_placed_by_the_files_bus_numbers(tmp_path):
    ids = {b: 100 + 7 * b for b in range(1, 14)}              # BUS_I 107, 114, ..., 191
    m = _lv_file(tmp_path / "lv.m", ids=ids)
    out = tmp_path / "lv.toml"
    r = CliRunner().invoke(cli, ["import", str(m), "--dg", "107:100e3", "--dg", "149:30e3",
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    net = load_case(out).network
    assert [net.buses[k] for k in net.dg_bus] == ["B107", "B149"]
    assert list(net.buses) == [f"B{ids[b]}" for b in range(1, 14)]
    # a bus the file does not have: one line naming the file, the option, the value and the rule
    r = CliRunner().invoke(cli, ["import", str(m), "--dg", "1:100e3", "--out", str(out)])
    assert r.exit_code == 2
    err = r.output.strip()
    assert "\n" not in err and "Traceback" not in err
    assert "lv.m: --dg 1:100000: bus 1 is not one of the file's MATPOWER bus numbers (BUS_I)" in err
    assert "107, 114, 121, 128, 135, 142, ... (13 in all)" in err
    r = CliRunner().invoke(cli, ["import", str(_lv_file(tmp_path / "c.m")), "--dg", "14:1e5",
                                 "--out", str(out)])
    assert r.exit_code == 2 and "(BUS_I): 1-13" in r.output


@pytest.mark.parametrize("first,rule", [("1.5", "1.5 is not a positive integer"),
                                        ("0", "0 is not a positive integer"),
                                        ("2", "a number repeats")])
def test_matpower_bus_numbers_must_be_distinct_positive_integers(tmp_path, first, rule):
    m = _lv_file(tmp_path / "lv.m")
    text = m.read_text().replace("\n 1 3 ", f"\n {first} 3 ", 1)
    m.write_text(text)
    with pytest.raises(InputError, match=f"lv.m: mpc.bus BUS_I must be distinct positive integers "
                                         f"\\({rule}\\)"):
        read_matpower(m)


def _pp_network(index):
    """The LV feeder as a pandapower network whose buses have the indices ``index``."""
    pp = pytest.importorskip("pandapower")
    net = pp.create_empty_network()
    for b in range(1, 14):
        pp.create_bus(net, vn_kv=0.4, index=index[b])
    for a, b, m in SECTIONS:
        pp.create_line_from_parameters(net, index[a], index[b], m / 1e3, R_KM, X_KM, 0.0, 0.27)
    for b, kw in LOADS_KW.items():
        pp.create_load(net, index[b], p_mw=kw / 1e3, q_mvar=0.33 * kw / 1e3)
    return net


@pytest.mark.parametrize("offset,step", [(0, 1), (5, 10)])
def test_pandapower_dgs_are_placed_by_the_networks_bus_indices(tmp_path, offset, step):
    """pandapower numbers its buses from 0 (and may skip numbers): --dg takes net.bus.index,
    the case names bus i ``B{i}``, and the grid is the MATPOWER file's."""
    pp = pytest.importorskip("pandapower")
    index = {b: offset + step * (b - 1) for b in range(1, 14)}
    f = tmp_path / "lv.json"
    pp.to_json(_pp_network(index), str(f))
    out = tmp_path / "pp.toml"
    dgs = [(index[b], s) for b, s in LV_DGS]
    r = CliRunner().invoke(cli, ["import", str(f), *_dg_args(dgs), "--out", str(out)])
    assert r.exit_code == 0, r.output
    case = load_case(out)
    net = case.network
    assert list(net.buses) == [f"B{index[b]}" for b in range(1, 14)]
    assert [net.buses[k] for k in net.dg_bus] == [f"B{index[b]}" for b, _ in LV_DGS]
    # the same grid as the MATPOWER file of the same feeder, bus for bus
    ref = build_case(import_case(_lv_file(tmp_path / "lv.m"), LV_DGS), "m")
    for attr in ("R_line", "L_line", "R_dg", "L_dg", "I_rated", "G_load", "dg_bus", "line_from",
                 "line_to"):
        np.testing.assert_allclose(getattr(net, attr), getattr(ref.network, attr), rtol=1e-10,
                                   err_msg=attr)
    # an index the network does not have
    missing = max(index.values()) + 1
    r = CliRunner().invoke(cli, ["import", str(f), "--dg", f"{missing}:1e5", "--out", str(out)])
    assert r.exit_code == 2
    err = r.output.strip()
    assert "\n" not in err
    assert (f"lv.json: --dg {missing}:100000: bus {missing} is not one of the network's "
            "pandapower bus indices (net.bus.index): ") in err
    assert err.endswith("0-12" if step == 1 else "5, 15, 25, 35, 45, 55, ... (13 in all)")
