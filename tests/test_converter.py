"""Averaged buck converters with inner loops: the smooth duty-cycle clip, the analytic Jacobian,
the closed-loop bandwidths against their design values (closed-form transfer functions), the
transparent steady state, duty-cycle limits, held states, input rules, the certificate's
statement and the bandwidth study."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import dcmg
from dcmg.analysis.inner_loops import fast_time_constant, with_converter
from dcmg.cli import cli
from dcmg.components.converter import W_D, clip, clip_inverse, clip_vec, d_clip
from dcmg.controllers.nested_functions import d_omega1
from dcmg.errors import InputError, SolverError
from dcmg.model import Model
from dcmg.model.events import normal_operation

from .conftest import case_of, grid_raw


def model_of(case, op=None) -> Model:
    return Model(case.network, case.controller, normal_operation(case) if op is None else op)


def fd_jacobian(m: Model, y: np.ndarray) -> np.ndarray:
    eps = 1e-6 * np.maximum(1.0, np.abs(y))
    return np.column_stack([(m.rhs(0, y + e) - m.rhs(0, y - e)) / (2 * e[k])
                            for k, e in enumerate(np.diag(eps))])


# --- the duty-cycle clip -------------------------------------------------------------------------


@given(m=st.floats(-500.0, 500.0), lo=st.floats(-50.0, 40.0), width=st.floats(5.0, 100.0))
@settings(max_examples=300, deadline=None)
def test_clip_is_a_smooth_saturation(m, lo, width):
    """The clip stays inside its bounds, is the identity deep inside them (to w exp(-d / w) per
    side), and its derivative is in (0, 1] and matches central differences."""
    hi, w = lo + width, W_D * 96.0
    c = clip(m, lo, hi, w)
    assert lo - 1e-12 <= c <= hi + 1e-12
    d = min(m - lo, hi - m)
    if d > 0:
        assert abs(c - m) <= 2 * w * np.exp(-d / w) + 1e-12
    g = d_clip(m, lo, hi, w)
    assert 0.0 <= g <= 1.0
    h = 1e-6 * max(1.0, abs(m))
    assert g == pytest.approx((clip(m + h, lo, hi, w) - clip(m - h, lo, hi, w)) / (2 * h),
                              abs=1e-5)
    assert clip_vec(np.array([m]), lo, hi, w)[0] == pytest.approx(c, abs=1e-12)
    assert clip(m, -np.inf, np.inf, w) == m


@given(t=st.floats(0.0, 1.0), lo=st.floats(-10.0, 10.0))
@settings(max_examples=200, deadline=None)
def test_clip_inverse(t, lo):
    """clip(clip_inverse(t)) = t strictly inside the bounds; outside them no preimage exists."""
    hi, w = lo + 20.0, 0.2
    target = lo + t * (hi - lo)
    m, ok = clip_inverse(np.array([target]), lo, hi, w)
    if lo < target < hi:
        assert ok[0]
        assert clip(m[0], lo, hi, w) == pytest.approx(target, abs=1e-9)
    m2, ok2 = clip_inverse(np.array([hi + 1.0, lo - 1.0]), lo, hi, w)
    assert not ok2.any()


# --- the model and its Jacobian ------------------------------------------------------------------


@given(seed=st.integers(0, 10_000), limits=st.booleans(), control=st.booleans(),
       drop=st.booleans())
@settings(max_examples=25, deadline=None)
def test_jacobian_with_converters_matches_fd(seed, limits, control, drop):
    """On random grids with a random mix of converter models and controllers, with or without
    duty-cycle limits, controller on or off, a DG disconnected or not, the analytic Jacobian
    matches central differences (states around the operating range and in saturation)."""
    rng = np.random.default_rng(seed)
    raw = grid_raw(5, [(0, 1), (1, 2), (2, 3), (1, 4)], [0, 2, 3], seed=seed,
                   comm=[(0, 1), (1, 2), (0, 2)])
    models = ["averaged" if rng.random() < 0.7 else "zero-order" for _ in range(3)]
    models[0] = "averaged"
    raw["converter"] = {"model": models, "f_v": float(rng.uniform(5, 200)),
                        "k_ff": float(rng.uniform(0, 1))}
    if limits:
        raw["converter"].update(d_min=0.3, d_max=0.6)
    raw["controller"]["type"] = [str(rng.choice(["nested", "predecessor", "secondary"]))
                                 for _ in range(3)]
    raw["controller"]["D2"] = "0.5 D"
    raw["controller"]["D1"] = "0.5 D"
    raw["controller"]["k_p"] = 2.0
    for ld in raw["load"][:2]:
        ld["P"] = 50.0
    case = case_of(raw)
    op = normal_operation(case).replace(control_on=control)
    if drop:
        off = op.dg_off.copy()
        off[1] = True
        op = op.replace(dg_off=off)
    m = model_of(case, op)
    y = rng.normal(size=m.layout.n)
    y[m.layout.V_N] = rng.uniform(40.0, 55.0, case.network.n_bus)
    y[m.layout.slice("v_C")] = rng.uniform(40.0, 55.0, case.network.n_cv)
    y[m.layout.slice("x_c")] = rng.uniform(-5.0, 5.0, case.network.n_cv)
    J = m.jac(0.0, y).toarray()
    assert np.max(np.abs(J - fd_jacobian(m, y))) <= 1e-6 * np.max(np.abs(J))
    held = m.held
    assert np.all(m.rhs(0.0, y)[held] == 0.0) and np.all(J[held] == 0.0)
    if drop:                          # the disconnected DG's converter is held
        lay, cv = m.layout, case.network.converter.idx
        for b in ("i_L", "v_C", "x_v", "x_c"):
            assert np.all(held[lay.slice(b)] == (cv == 1))


def documented_converter_rhs(case, op, y):
    """The converter rows and the DG-current rows of the averaged DGs, written directly from the
    equations of docs/model.md (Converters), independently of the model's assembly: gains from
    the documented design rules, the clip from its definition."""
    net, cv = case.network, case.network.converter
    m = Model(case.network, case.controller, op)
    lay = m.layout
    idx = cv.idx
    on = op.dg_on[idx]
    u = m.u(y)[idx]
    I_G = y[lay.I_G][idx]
    iL, vC, xv, xc = (y[lay.slice(b)] for b in ("i_L", "v_C", "x_v", "x_c"))
    w_i, w_b, z = 2 * np.pi * cv.f_i[idx], 2 * np.pi * cv.f_v[idx], cv.zeta_v[idx]
    a = 1 + 2 * z * z
    w_n = w_b / np.sqrt(a + np.sqrt(a * a + 1))
    K_pc, K_ic = w_i * cv.L_f[idx], w_i * cv.R_f[idx]
    K_pv, K_iv = 2 * z * w_n * cv.C_f[idx], w_n**2 * cv.C_f[idx]
    e_v = u - vC
    e_i = K_pv * e_v + xv + cv.k_ff[idx] * I_G - iL
    mm = K_pc * e_i + xc + vC
    V_dc = cv.V_dc[idx]
    lo, hi, w = cv.d_min[idx] * V_dc, cv.d_max[idx] * V_dc, W_D * V_dc
    with np.errstate(invalid="ignore"):
        up = np.where(np.isfinite(hi), w * np.logaddexp(0.0, (mm - hi) / w), 0.0)
        dn = np.where(np.isfinite(lo), w * np.logaddexp(0.0, (lo - mm) / w), 0.0)
    cl = mm - up + dn
    V_bus = y[lay.V_N][net.dg_bus[idx]]
    f = {"i_L": (cl - cv.R_f[idx] * iL - vC) / cv.L_f[idx], "v_C": (iL - I_G) / cv.C_f[idx],
         "x_v": K_iv * e_v, "x_c": K_ic * e_i + w_i * (cl - mm),
         "I_G": (vC - V_bus - net.R_dg[idx] * I_G) / net.L_dg[idx]}
    return {k: np.where(on, v, 0.0) for k, v in f.items()}, m


@given(seed=st.integers(0, 10_000), limits=st.booleans(), control=st.booleans(),
       drop=st.booleans())
@settings(max_examples=30, deadline=None)
def test_rhs_is_the_documented_converter(seed, limits, control, drop):
    """The model's right-hand side on the averaged DGs' rows equals the documented equations
    (feed-forwards, clip, anti-windup, v_C driving the DG's RL connection, masking of a
    disconnected DG, u = V* before activation), on a random mix of converter models."""
    rng = np.random.default_rng(seed)
    raw = grid_raw(4, [(0, 1), (1, 2), (2, 3)], [0, 1, 3], seed=seed,
                   comm=[(0, 1), (1, 2), (0, 2)])
    raw["converter"] = {"model": ["averaged", str(rng.choice(["averaged", "zero-order"])),
                                  "averaged"],
                        "f_v": [float(x) for x in rng.uniform(5, 200, 3)],
                        "k_ff": float(rng.uniform(0, 1)), "R_f": float(rng.uniform(0.01, 0.2))}
    if limits:
        raw["converter"].update(d_min=0.35, d_max=0.6)
    case = case_of(raw)
    op = normal_operation(case).replace(control_on=control)
    if drop:
        off = op.dg_off.copy()
        off[2] = True
        op = op.replace(dg_off=off)
    n = Model(case.network, case.controller, op).layout.n
    y = rng.normal(size=n)
    ref_m = Model(case.network, case.controller, op)
    lay = ref_m.layout
    y[lay.V_N] = rng.uniform(40.0, 55.0, case.network.n_bus)
    y[lay.slice("v_C")] = rng.uniform(40.0, 55.0, case.network.n_cv)
    y[lay.slice("x_c")] = rng.uniform(-5.0, 5.0, case.network.n_cv)
    ref, m = documented_converter_rhs(case, op, y)
    f = m.rhs(0.0, y)
    for b in ("i_L", "v_C", "x_v", "x_c"):
        assert np.allclose(f[lay.slice(b)], ref[b], rtol=1e-10, atol=1e-8), b
    idx = case.network.converter.idx
    assert np.allclose(f[lay.I_G][idx], ref["I_G"], rtol=1e-10, atol=1e-8)


# --- the inner loops against their design --------------------------------------------------------


def converter_block(case, dg: int = 0):
    """The linearization of DG ``dg``'s converter with its output current frozen: ``A`` over
    (i_L, v_C, x_v, x_c), ``B`` the column of the set-point u (through the nested controller's
    ``u = omega1(v)``: ``d rhs / d v = B d omega1 / dv`` on the converter rows)."""
    m = model_of(case)
    eq = dcmg.equilibrium(case, loadability=False)
    lay = m.layout
    q = int(np.flatnonzero(case.network.converter.idx == dg)[0])
    rows = [lay.slice(b).start + q for b in ("i_L", "v_C", "x_v", "x_c")]
    J = m.jac(0.0, eq.y).toarray()
    A = J[np.ix_(rows, rows)]
    c = case.controller
    v = eq.y[lay.v][dg]
    B = J[rows, lay.v.start + dg] / d_omega1(v, c.D1[dg])
    return A, B


def design(case, dg: int = 0):
    """The documented gain design (docs/model.md, Converters) from the bandwidths."""
    cv = case.network.converter
    w_i, w_b, z = 2 * np.pi * cv.f_i[dg], 2 * np.pi * cv.f_v[dg], cv.zeta_v[dg]
    a = 1 + 2 * z * z
    w_n = w_b / np.sqrt(a + np.sqrt(a * a + 1))
    return {"w_i": w_i, "w_n": w_n, "K_pv": 2 * z * w_n * cv.C_f[dg], "K_iv": w_n**2 * cv.C_f[dg],
            "C_f": cv.C_f[dg], "L_f": cv.L_f[dg], "R_f": cv.R_f[dg]}


def response(A, B, out: int, f):
    s = 2j * np.pi * np.asarray(f)
    return np.array([np.linalg.solve(sk * np.eye(4) - A, B)[out] for sk in s])


def minus3db(A, B, out=1):
    """The -3 dB frequency [Hz] of |H(j 2 pi f)| (bisection on a log scale)."""
    lo, hi = 1e-3, 1e6
    for _ in range(200):
        mid = np.sqrt(lo * hi)
        if abs(response(A, B, out, [mid])[0]) > 1 / np.sqrt(2):
            lo = mid
        else:
            hi = mid
    return np.sqrt(lo * hi)


@pytest.mark.parametrize("f_i,f_v,zeta", [(1000.0, 100.0, 0.7), (2000.0, 30.0, 1.0),
                                           (500.0, 100.0, 0.5)])
def test_voltage_response_is_the_cascaded_design(f_i, f_v, zeta):
    """With the output current frozen, the model's u -> v_C response equals the closed form of the
    cascade: ideal PI current loop w_i / (s + w_i) (pole-zero cancellation, v_C feed-forward)
    inside the PI voltage loop, T = G C / (C_f s + G C) with C = K_pv + K_iv / s; and the poles
    are -R_f / L_f and the roots of C_f s^3 + C_f w_i s^2 + w_i K_pv s + w_i K_iv."""
    case = with_converter(dcmg.load_case("paper4"), f_i=f_i, f_v=f_v, zeta_v=zeta)
    A, B = converter_block(case)
    d = design(case)
    f = np.geomspace(0.1, 1e4, 60)
    s = 2j * np.pi * f
    G = d["w_i"] / (s + d["w_i"])
    C = d["K_pv"] + d["K_iv"] / s
    T = G * C / (d["C_f"] * s + G * C)
    assert np.max(np.abs(response(A, B, 1, f) - T) / np.abs(T)) < 1e-8
    poles = np.sort_complex(np.linalg.eigvals(A))
    ref = np.sort_complex(np.concatenate([[-d["R_f"] / d["L_f"]], np.roots(
        [d["C_f"], d["C_f"] * d["w_i"], d["w_i"] * d["K_pv"], d["w_i"] * d["K_iv"]])]))
    assert np.allclose(poles, ref, rtol=1e-7)


def test_loop_bandwidths_meet_their_design_values():
    """The current loop's -3 dB bandwidth is f_i exactly (i_L / i_ref, recovered from the model's
    responses); the voltage loop's tends to f_v as the current loop gets faster (within 2 % at
    f_i = 1000 f_v) and stays within 25 % of it at the default ratio f_i = 10 f_v."""
    base = dcmg.load_case("paper4")
    for ratio, tol in ((1000.0, 0.02), (10.0, 0.25)):
        case = with_converter(base, f_v=50.0, f_i=50.0 * ratio)
        A, B = converter_block(case)
        assert minus3db(A, B) == pytest.approx(50.0, rel=tol)
    case = with_converter(base)
    A, B = converter_block(case)
    d = design(case)
    f_i = case.network.converter.f_i[0]
    f = np.array([0.1, 1.0, 10.0, f_i, 3 * f_i])
    s = 2j * np.pi * f
    i_ref = (d["K_pv"] + d["K_iv"] / s) * (1.0 - response(A, B, 1, f))
    H = response(A, B, 0, f) / i_ref
    assert abs(H[3]) == pytest.approx(1 / np.sqrt(2), rel=1e-7)
    assert np.allclose(H, d["w_i"] / (s + d["w_i"]), rtol=1e-7)


# --- steady state --------------------------------------------------------------------------------


@pytest.mark.parametrize("share", [0.0, 0.5])
def test_steady_state_is_transparent(share):
    """The equilibrium with averaged converters is the zero-order one (the inner loops' integral
    action makes v_C = u), with i_L = I_G, x_v = (1 - k_ff) I_G and the duty cycle
    (R_f I_G + u) / V_dc; KCL holds at every bus; also with constant-power loads."""
    base = dcmg.with_constant_power(dcmg.load_case("paper4", scheme="pi"), share)
    case = with_converter(base, k_ff=0.4)
    e0 = dcmg.equilibrium(base, loadability=False)
    e1 = dcmg.equilibrium(case, loadability=False)
    n0 = e0.y.size
    assert np.allclose(e1.y[:n0], e0.y, rtol=1e-7, atol=1e-8)
    m = model_of(case)
    lay, cv = m.layout, case.network.converter
    u, IG = m.u(e1.y), e1.y[lay.I_G]
    assert np.allclose(e1.y[lay.slice("v_C")], u, rtol=1e-10)
    assert np.allclose(e1.y[lay.slice("i_L")], IG, rtol=1e-8, atol=1e-9)
    assert np.allclose(e1.y[lay.slice("x_v")], 0.6 * IG, rtol=1e-7, atol=1e-8)
    assert np.allclose(m.duty(e1.y), (cv.R_f * IG + u) / cv.V_dc, rtol=1e-9)
    assert np.max(np.abs(m.rhs(0.0, e1.y))) < 1e-6


def test_steady_state_near_a_duty_limit():
    """Next to a duty-cycle limit the clip is no longer the identity: the documented steady state
    (with the anti-windup's residual current error) still zeroes every converter row, and the
    equilibrium exists while the duty cycle it needs is inside the limits even where u = V*
    would need more; beyond them there is none, and the error names the DG and its duty cycle."""
    base = dcmg.load_case("paper4", scheme="pi")
    e0 = dcmg.equilibrium(base, loadability=False)
    need = None
    for d_max in (0.50465, 0.5043):           # 0.5 mV and 0.15 mV above what DG1 needs
        case = with_converter(base, d_min=0.0, d_max=d_max)
        m = model_of(case)
        y = np.zeros(m.layout.n)
        y[:e0.y.size] = e0.y
        y = m.converter_steady(y)
        assert np.max(np.abs(m.rhs(0.0, y))) < 1e-6
        assert abs(y[m.layout.slice("x_v")][0]) > 1e-3    # the clip's residual is visible
        eq = dcmg.equilibrium(case, loadability=False)
        assert eq.residual < 1e-6
        need = eq.to_dict()["converters"]["duty"]
        assert max(need) < d_max
    with pytest.raises(SolverError, match="DG DG1's converter would need a duty cycle of 0.5041"):
        dcmg.equilibrium(with_converter(base, d_min=0.0, d_max=0.504), loadability=False)


def test_slow_dynamics_agree_with_the_zero_order_model():
    """With inner loops three orders of magnitude faster than the controller, the slow behaviour
    of the scenario is the zero-order model's: the states at the end of every event window agree
    (DG currents to 1 mA, lambda to 1e-5)."""
    c0 = dcmg.load_case("paper4", scheme="4")
    t0, t1 = dcmg.simulate(c0), dcmg.simulate(with_converter(c0))
    lay = t0.layout
    d = np.abs(t0.window_end_states - t1.window_end_states[:, :t0.y.shape[1]])
    assert d[:, lay.I_G].max() < 1e-3 and d[:, lay.lam].max() < 1e-5
    s = t1.summary()["converters"]
    assert s["dgs"] == list(c0.network.dgs)
    assert 0.0 < s["duty_min"] <= s["duty_max"] < 1.0
    mixed = dcmg.simulate(c0.with_overrides({"converter.model": ["averaged", "zero-order",
                                                                  "averaged", "zero-order"]}),
                          t_end=60.0)
    vo = mixed.output_voltage
    assert np.array_equal(vo[:, [1, 3]], mixed.u[:, [1, 3]])
    assert np.array_equal(vo[:, [0, 2]], mixed.block("v_C"))
    assert not np.allclose(vo[:, 0], mixed.u[:, 0], atol=1e-3)     # the loop lags in transients


def test_duty_cycle_limits_bind_in_transients():
    """A ceiling that the unlimited run exceeds in its transients holds the duty cycle at the
    ceiling there (the limited run rides on it), and the run still reaches the same window-end
    states: the anti-windup lets the current integrator recover."""
    base = dcmg.load_case("paper4", scheme="pi")
    free = dcmg.simulate(with_converter(base))
    tr = dcmg.simulate(with_converter(base, d_min=0.0, d_max=0.6))
    assert free.summary()["converters"]["duty_max"] > 0.65
    assert 0.6 - 0.01 < tr.summary()["converters"]["duty_max"] <= 0.6
    d = np.abs(tr.window_end_states - free.window_end_states)
    assert d[:, tr.layout.I_G].max() < 1e-3


# --- input rules ---------------------------------------------------------------------------------


@pytest.mark.parametrize("conv,msg", [
    ({"model": "switched"}, "unknown converter model"),
    ({"model": ["averaged", "zero-order"]}, "per-DG list needs 4"),
    ({"model": "averaged", "f_v": 2000.0}, "slower than the current loop"),
    ({"model": "averaged", "d_min": 0.6, "d_max": 0.5}, "must be below converter.d_max"),
    ({"model": "averaged", "V_dc": 40.0}, "input voltage above"),
    ({"model": "averaged", "R_f": 0.0}, "converter.R_f = 0.0"),
    ({"model": "averaged", "C_f": -1.0}, "converter.C_f"),
])
def test_converter_input_rules(paper4_raw, conv, msg):
    raw = copy.deepcopy(paper4_raw)
    raw["converter"] = conv
    with pytest.raises(InputError, match=msg):
        case_of(raw)


def test_bad_converter_setting_is_one_line_exit_2():
    r = CliRunner().invoke(cli, ["eig", "paper4", "--set", "converter.model=averaged", "--set",
                                 "converter.f_v=5000"])
    assert r.exit_code == 2
    assert "converter.f_v = 5000" in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1


# --- certificate and the bandwidth study ---------------------------------------------------------


def test_certificate_states_what_still_holds():
    """Assumption 4 is evaluated on the same h(lambda) (identical smallest eigenvalues), the
    converter statement is present, epsilon includes the converter (never smaller than the
    zero-order one) and the Theorem-2 rate is marked as not applying."""
    base = dcmg.load_case("paper4", scheme="pi")
    kw = dict(samples=50, search=False, points=21)
    c0 = dcmg.certify(base, **kw)
    c1 = dcmg.certify(with_converter(base, f_v=0.5), **kw)
    assert c1.assumption4["min_eig"] == pytest.approx(c0.assumption4["min_eig"], rel=1e-9)
    assert c0.converter is None and c1.converter is not None
    assert c1.converter["averaged_dgs"] == list(base.network.dgs)
    assert c1.assumption2["epsilon_at_equilibrium_s"] > c0.assumption2["epsilon_at_equilibrium_s"]
    assert c1.converter["epsilon_zero_order_s"] == pytest.approx(c0.assumption2["epsilon_s"])
    assert c1.bounds["rate_applies"] is False
    lo, hi = c1.converter["duty_range"]
    assert 0 < lo <= hi < 1


def test_epsilon_falls_to_the_zero_order_value_as_the_voltage_loop_speeds_up():
    """epsilon at the equilibrium decreases with the voltage-loop bandwidth towards the zero-order
    model's (a slow inner loop is the slowest fast mode; a fast one is invisible)."""
    base = dcmg.load_case("paper4", scheme="4")
    m0 = model_of(base)
    eps0 = fast_time_constant(m0, dcmg.equilibrium(base, loadability=False).y)
    eps = []
    for fv in (0.05, 0.5, 5.0, 200.0):
        c = with_converter(base, f_v=fv)
        eps.append(fast_time_constant(model_of(c), dcmg.equilibrium(c, loadability=False).y))
    assert all(a > b for a, b in zip(eps, eps[1:], strict=False))
    assert eps[0] > 10 * eps0 and eps[-1] == pytest.approx(eps0, rel=1e-3)


def test_converter_sweep_result_and_cli(tmp_path):
    base = dcmg.load_case("paper4", scheme="4")
    sw = dcmg.converter_sweep(base, f_v=[0.1, 1.0, 10.0], simulate=False)
    df = sw.to_frame()
    assert list(df.index) == [0.1, 1.0, 10.0]
    assert {"epsilon_s", "ratio", "slowdown", "stable", "max_real"} <= set(df.columns)
    lim = sw.separation_limit_hz
    assert lim is not None and 1.0 <= lim <= 10.0       # slowdown > 1.1 at 1 Hz, not at 10 Hz
    assert df.loc[1.0, "slowdown"] > 1.1 > df.loc[10.0, "slowdown"]
    paths = sw.save(tmp_path / "cv")
    assert {p.name for p in paths} >= {"converter_sweep.csv", "converter_sweep.json",
                                       "converter_sweep.png"}
    r = CliRunner().invoke(cli, ["converter-sweep", "paper4", "--f-v", "1:10:2", "--no-simulate",
                                 "--out", str(tmp_path / "cli")])
    assert r.exit_code == 0, r.output
    assert "separation limit" in r.output
    with pytest.raises(InputError):
        dcmg.converter_sweep(base, f_v=[-1.0])


def test_a_sweep_of_a_network_path_keeps_the_converter_and_the_constant_power():
    """with_converter and with_constant_power change the built case; a sweep of a path that
    rebuilds the case from its file (scale.G) must keep both changes: each point equals the
    changes applied to the case built with that value directly."""
    base = dcmg.load_case("paper4", scheme="4")
    changed = dcmg.with_constant_power(dcmg.with_converter(base, f_v=50.0), 0.3)
    values = [4.0, 6.0]
    sw = dcmg.sweep(changed, "scale.G", values)
    for v, got in zip(values, sw.max_real, strict=True):
        direct = dcmg.with_constant_power(dcmg.with_converter(
            dcmg.load_case("paper4", scheme="4", overrides={"scale.G": v}), f_v=50.0), 0.3)
        # the same to the equilibrium's tolerance (the sweep starts each solve from the last)
        assert abs(got - dcmg.eig(direct).max_real) <= 1e-4 * abs(got)
    rebuilt = changed.with_overrides({"scale.G": 6.0})
    assert rebuilt.network.converter.averaged.all() and rebuilt.network.P_load.sum() > 0
