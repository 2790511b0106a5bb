"""A user's own controller outside the package: the example plug-in through the CLI and Python,
against closed forms written from its docstring and nodal analysis of the raw tables; bad plug-in
files and registrations give one line; studies carry plug-ins to their workers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import dcmg
from dcmg import plugins
from dcmg.cli import cli
from dcmg.controllers import registry

from .conftest import case_of, nodal_admittance, random_grid

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "controllers" / "droop_restore.py"


@pytest.fixture(autouse=True)
def clean_registry():
    """Each test starts from the shipped controllers and leaves them so."""
    saved = (dict(registry.CONTROLLERS), dict(registry.PARAMS), dict(plugins.ORIGINS),
             dict(plugins.SOURCES))
    yield
    for d, s in zip((registry.CONTROLLERS, registry.PARAMS, plugins.ORIGINS, plugins.SOURCES),
                    saved, strict=True):
        d.clear()
        d.update(s)
    registry.VERSION[0] += 1


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def nodal_reference(raw: dict, V_ref: float):
    """Bus voltages and DG currents when every DG bus is held at ``V_ref`` (what the restoration
    integral enforces at rest), by dense nodal analysis of the raw case tables."""
    Y, I_load, k = nodal_admittance(raw)
    n = len(k)
    dg = [k[d["bus"]] for d in raw["dg"]]
    free = [i for i in range(n) if i not in dg]
    V = np.full(n, V_ref)
    if free:
        V[free] = np.linalg.solve(Y[np.ix_(free, free)],
                                  -I_load[free] - Y[np.ix_(free, dg)] @ V[dg])
    inj = Y @ V + I_load              # the current the DGs inject at each bus
    return V, inj[dg]


@pytest.mark.parametrize("seed", [1, 4, 9])
def test_the_example_restores_every_dg_bus_to_v_ref_by_nodal_analysis(seed):
    """At rest the integral pins every DG's bus at V_ref: bus voltages and DG currents are those
    of the network with the DG buses as ideal sources; xi = R_G I + m_d I / I_rated."""
    assert dcmg.load_plugin(EXAMPLE) == ["droop_restore"]
    raw, _, _ = random_grid(6, 2, seed)
    raw["controller"] = {"type": "droop_restore", "k_r": 3.0}
    raw.pop("communication")
    case = case_of(raw)
    eq = dcmg.equilibrium(case)
    V, I = nodal_reference(raw, case.controller.V_star)
    np.testing.assert_allclose(eq.block("V_N"), V, rtol=1e-9)
    np.testing.assert_allclose(eq.block("I_G"), I, rtol=1e-8, atol=1e-9)
    net = case.network
    xi = net.R_dg * I + case.controller.m_d * I / net.I_rated
    np.testing.assert_allclose(eq.block("xi"), xi, rtol=1e-8, atol=1e-9)
    # KCL: what the DGs inject is what the loads draw
    loads = sum(ld["G"] * V[[b["name"] for b in raw["bus"]].index(ld["bus"])] + ld["I_cte"]
                for ld in raw["load"])
    assert abs(I.sum() - loads) < 1e-9 * loads
    # and the closed loop gets there: the simulation's end is the equilibrium
    tr = dcmg.simulate(case, t_end=200.0, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(tr.y[-1][tr.layout.V_N], V, rtol=1e-6)


def test_the_example_runs_from_the_cli_in_simulate_and_compare(tmp_path):
    r = run("simulate", "paper4", "--plugin", EXAMPLE, "--set", "controller.type=droop_restore",
            "--t-end", "30", "--no-figures", "--out", tmp_path / "s", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)
    assert s["t_end"] == 30
    header = (tmp_path / "s" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert "xi[DG1]" in header
    r = run("compare", "paper4", "--plugin", EXAMPLE, "--controllers", "nested,droop_restore",
            "--t-end", "60", "--no-figures", "--out", tmp_path / "c", "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    rows = {c["controller"]: c for c in d["summary"]}
    assert d["controllers"] == ["nested", "droop_restore"] and all(
        r["completed"] for r in rows.values())
    # restoration: the DG buses settle at V_ref = V* in every window (to the solver's tolerance)
    assert rows["droop_restore"]["avg_voltage_error_max"] < 1e-4


def test_the_example_is_an_independent_process_too(tmp_path):
    """The console script, a fresh interpreter: the plug-in needs no edit of dcmg."""
    out = subprocess.run([sys.executable, "-m", "dcmg.cli", "equilibrium", "paper4", "--plugin",
                          str(EXAMPLE), "--set", "controller.type=droop_restore", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    np.testing.assert_allclose(d["V_N"], 48.0, rtol=1e-10)


def test_a_plugin_parameter_is_validated_listed_and_sweepable():
    r = run("equilibrium", "paper4", "--plugin", EXAMPLE, "--set",
            "controller.type=droop_restore", "--set", "controller.k_r=-1")
    assert r.exit_code == 2
    assert "controller.k_r = -1.0: must be in (0, 1e+06] 1/s" in r.output
    r = run("controllers", "--plugin", EXAMPLE, "--markdown")
    assert r.exit_code == 0
    assert "| `droop_restore` |" in r.output and "| `k_r` |" in r.output
    case = dcmg.load_case("paper4", overrides={"controller.type": "droop_restore"})
    sw = dcmg.sweep(case, "controller.k_r", [0.5, 50.0])
    assert len(sw.max_real) == 2 and np.all(np.asarray(sw.max_real) < 0)


def test_a_mixed_fleet_with_a_plugin_controller_solves():
    dcmg.load_plugin(EXAMPLE)
    case = dcmg.load_case("paper4", overrides={
        "controller.type": ["nested", "nested", "droop_restore", "droop_restore"]})
    eq = dcmg.equilibrium(case)
    net = case.network
    # the two restoring DGs' buses sit at V_ref; KCL holds at every bus
    np.testing.assert_allclose(eq.block("V_N")[net.dg_bus[2:]], case.controller.V_star,
                               rtol=1e-9)
    m = dcmg.model.Model(net, case.controller, eq.op)
    assert np.max(np.abs(m.rhs(0.0, eq.y)[~m.held])) < 1e-6


def _plugin(tmp_path, body: str, name: str = "p.py") -> Path:
    p = tmp_path / name
    p.write_text("import numpy as np\nimport dcmg\n" + body)
    return p


GOOD = '''
class Mine(dcmg.ControllerType):
    name = "{name}"
    states = ({states})
    params = ({params})

    def assemble(self, asm):
        part = dcmg.Part()
        part.u0 = [(asm.idx, np.full(asm.idx.size, asm.ctrl.V_star))]
        return part
'''


@pytest.mark.parametrize("body, match", [
    ("x = (\n", r"p\.py: line 3: SyntaxError"),
    ("raise RuntimeError('boom')\n", r"p\.py: line 3: RuntimeError: boom"),
    ("y = 1\n", r"p\.py: defines no controller"),
    (GOOD.format(name="Bad Name", states="", params=""), r"name = 'Bad Name': a controller's name"),
    (GOOD.format(name="droop", states="", params=""), r"name = 'droop': the name of a shipped"),
    (GOOD.format(name="mine", states=", ".join(f"dcmg.State('s{k}', 'V', '')" for k in range(65))
                 + ",", params=""), r"states: 65 states; a controller has at most 64"),
    (GOOD.format(name="mine", states="dcmg.State('s', 'V', '', box='w'),", params=""),
     r"states: 's': box 'w' is not one of"),
    (GOOD.format(name="mine", states="dcmg.State('V_N', 'V', ''),", params=""),
     r"states: 'V_N' cannot be a state's name"),
    (GOOD.format(name="mine", states="", params="dcmg.Param('tau', 't', 's', 2.0, 0, 1, True, "
                 "'other'),"), r"params: 'tau' is declared already, differently \(by nested\)"),
])
def test_a_bad_plugin_is_one_line_naming_the_file_exit_2(tmp_path, body, match):
    p = _plugin(tmp_path, body)
    r = run("equilibrium", "paper4", "--plugin", p)
    assert r.exit_code == 2
    line = r.output.strip()
    assert "\n" not in line and "Traceback" not in line
    import re

    assert re.search(match, line), line
    assert "mine" not in registry.CONTROLLERS and "Bad Name" not in registry.CONTROLLERS


def test_missing_and_non_python_plugin_files(tmp_path):
    for f, match in ((tmp_path / "none.py", "no such plug-in file"),
                     (_plugin(tmp_path, "", "x.txt"), "a plug-in is a Python file")):
        r = run("eig", "paper4", "--plugin", f)
        assert r.exit_code == 2 and match in r.output


def test_a_plugin_whose_terms_are_wrong_is_named_when_the_model_is_built(tmp_path):
    body = GOOD.format(name="mine", states="", params="").replace(
        "part.u0 = [(asm.idx, np.full(asm.idx.size, asm.ctrl.V_star))]",
        "part.U = [(asm.idx, asm.idx + 10**6, np.ones(asm.idx.size))]")
    r = run("equilibrium", "paper4", "--plugin", _plugin(tmp_path, body), "--set",
            "controller.type=mine")
    assert r.exit_code == 2
    assert "controller 'mine': Part.U[0]: index arrays of one shape within" in r.output


def test_reading_a_plugin_again_replaces_it_and_another_file_cannot_take_its_name(tmp_path):
    p = _plugin(tmp_path, GOOD.format(name="mine", states="", params=""))
    assert dcmg.load_plugin(p) == ["mine"] and dcmg.load_plugin(p) == ["mine"]
    q = _plugin(tmp_path, GOOD.format(name="mine", states="", params=""), "q.py")
    with pytest.raises(dcmg.InputError, match=r"controller 'mine' is registered by .*p\.py"):
        dcmg.load_plugin(q)


def test_register_controller_from_python_and_its_rules():
    class Hold(dcmg.ControllerType):
        name = "hold"
        title = "holds u = V*"

        def assemble(self, asm):
            part = dcmg.Part()
            part.u0 = [(asm.idx, np.full(asm.idx.size, asm.ctrl.V_star))]
            return part

    dcmg.register_controller(Hold())
    eq = dcmg.equilibrium(dcmg.load_case("paper4", overrides={"controller.type": "hold"}))
    assert np.all(eq.block("V_N") < 48.0)          # a passive grid below its sources
    with pytest.raises(dcmg.InputError, match="registered already"):
        dcmg.register_controller(Hold())
    with pytest.raises(dcmg.InputError, match="controller = 3"):
        dcmg.register_controller(3)


def test_a_study_carries_its_plugins_to_the_workers(tmp_path):
    """A study started with a plug-in: a worker process (not this one) registers it from the
    task's text and agrees with the serial run; a study file cannot name a plug-in itself."""
    spec = tmp_path / "s.toml"
    body = ('[study]\nname = "restore"\ncase = "paper4"\nscheme = "4"\n'
            '[set]\n"controller.type" = "droop_restore"\n'
            '[[parameter]]\npath = "controller.k_r"\nvalues = [1.0, 10.0]\n'
            '[analysis]\nkind = "eig"\n')
    spec.write_text(body)
    r = run("study", spec, "--plugin", EXAMPLE, "--serial", "--out", tmp_path / "serial")
    assert r.exit_code == 0, r.output
    a = dcmg.open_study(tmp_path / "serial").to_frame()
    b = dcmg.study(spec, out=tmp_path / "dask", workers=1, chunk=1).to_frame()
    assert a["status"].tolist() == b["status"].tolist() == ["ok", "ok"]
    assert a["max_real"].tolist() == b["max_real"].tolist()
    assert all(w.split(":")[1] != str(__import__("os").getpid()) for w in b["worker"])
    spec.write_text(body.replace('scheme = "4"\n', 'scheme = "4"\nplugins = ["x.py"]\n'))
    with pytest.raises(dcmg.InputError, match=r"study.plugins: unknown field"):
        dcmg.study(spec, out=tmp_path / "x", serial=True)


FILTERED = '''
class Filtered(dcmg.ControllerType):
    """Droop on the DG current seen through four first-order filters in a chain."""
    name = "filtered_droop"
    params = (dcmg.controllers.droop.V_REF, dcmg.controllers.droop.M_D)
    states = tuple(dcmg.State(f"f{k}", "A", "filter stage", group="A") for k in range(1, 5))

    def assemble(self, asm):
        o, idx, c = asm.offsets, asm.idx, asm.ctrl
        on = asm.active[idx].astype(float)
        a = on / 0.01                                    # tau_f = 10 ms per stage
        prev = [o["I_G"] + idx] + [o[f"f{k}"] + idx for k in range(1, 4)]
        part = dcmg.Part()
        for k in range(1, 5):
            me = o[f"f{k}"] + idx
            part.A += [(me, prev[k - 1], a), (me, me, -a)]
        part.U = [(idx, o["f4"] + idx, -on * c.m_d[idx] * asm.Lam[idx])]
        part.u0 = [(idx, on * c.V_ref[idx] + (1 - on) * c.V_star)]
        return part
'''


def test_a_plugin_with_four_states_steadies_where_droop_does(tmp_path):
    """Any number of states: four filter stages on the measured current change the dynamics but
    not the steady state, which is the shipped droop's (an implementation this plug-in shares no
    code with); the layout carries exactly the four named blocks."""
    p = tmp_path / "filtered.py"
    p.write_text("import dcmg\nimport dcmg.controllers.droop\n" + FILTERED)
    assert dcmg.load_plugin(p) == ["filtered_droop"]
    case = dcmg.load_case("paper4", overrides={"controller.type": "filtered_droop"})
    ref = dcmg.equilibrium(dcmg.load_case("paper4", overrides={"controller.type": "droop"}))
    eq = dcmg.equilibrium(case)
    assert eq.layout.states == ("f1", "f2", "f3", "f4")
    np.testing.assert_allclose(eq.block("V_N"), ref.block("V_N"), rtol=1e-10)
    np.testing.assert_allclose(eq.block("I_G"), ref.block("I_G"), rtol=1e-9)
    for k in range(1, 5):           # every stage passes the DG current at rest
        np.testing.assert_allclose(eq.block(f"f{k}"), ref.block("I_G"), rtol=1e-9)
    e = dcmg.eig(case)
    assert e.max_real < 0 and e.eigenvalues.size == eq.y.size


def test_a_case_loaded_before_the_plugin_runs_it_with_the_plugins_defaults():
    """Python users may load a case first: a controller registered afterwards still runs on it,
    its parameters at their defaults."""
    case = dcmg.load_case("paper4", scheme="4")
    dcmg.load_plugin(EXAMPLE)
    cmp = dcmg.compare(case, ["droop_restore"], t_end=30.0)
    want = registry.PARAMS["k_r"].default
    assert cmp.runs["droop_restore"].case.controller.k_r.tolist() == [want] * 4


def test_a_plugin_state_declared_equilibrium_start_starts_at_its_equilibrium():
    """scenario.lambda0 = equilibrium starts, at activation, every state its controller declares
    with equilibrium_start (not only the nested family's): the example's restoration integral
    jumps to its value at the normal-operation equilibrium (that of dcmg.equilibrium); declared
    without it, it starts from zero."""
    import dataclasses

    plugins.load_plugin(EXAMPLE)
    base = registry.CONTROLLERS["droop_restore"]

    class Warm(type(base)):
        name = "droop_restore_warm"
        states = tuple(dataclasses.replace(s, equilibrium_start=True) for s in base.states)

    dcmg.register_controller(Warm())
    t_eval = np.array([9.0, 10.0, 12.0])
    for name, warm in (("droop_restore_warm", True), ("droop_restore", False)):
        case = dcmg.load_case("paper4", overrides={"scenario.lambda0": "equilibrium",
                                                   "controller.type": name})
        tr = dcmg.simulate(case, t_end=12.0, t_eval=t_eval)
        xi = tr.y[:, tr.layout.slice("xi")]
        assert np.all(xi[0] == 0.0)                         # held at zero before activation
        eq = dcmg.equilibrium(case).block("xi")
        assert np.abs(eq).max() > 1e-3                      # a start that differs from zero
        if warm:
            np.testing.assert_allclose(xi[1], eq, atol=1e-12)
        else:
            assert np.all(xi[1] == 0.0)
