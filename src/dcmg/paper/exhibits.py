"""The report's figures and tables for each case study, with captions that say what made them.

Tables carry their units in the column headers and have no index column; figures are numbered as
in the paper (Fig. 3 monotonicity, Fig. 4 simulations, Fig. 5 eigenvalues, Fig. 6 IEEE 33-bus).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .measure import eigen_spread


@dataclass
class Figure:
    """A figure of the report: the static one (``fig``, matplotlib) and its interactive
    counterparts (plotly figures; none where the report shows the static one only)."""

    id: str
    case_study: str
    title: str
    caption: str
    fig: object
    interactive: list = field(default_factory=list)


@dataclass
class Table:
    id: str
    case_study: str
    title: str
    caption: str
    frame: object


def _f(a) -> str:
    return f"{float(np.max(a)):g}"


def controller_caption(case) -> str:
    """The parameters of the case's controller(s), every registry parameter they read."""
    from ..controllers import PARAMS, used_by

    c = case.controller
    used = {t for t in c.types}
    parts = []
    for p in PARAMS.values():
        if p.name == "mu" or not used & set(used_by(p.name)):
            continue
        val = getattr(c, p.name)
        parts.append(f"{p.name} = {_f(val) if p.per_dg else f'{val:g}'}"
                     + (f" {p.unit}" if p.unit else ""))
    kinds = "" if c.uniform == "nested" else f" [{', '.join(sorted(used))}]"
    return (f"{case.label}{kinds}: " + ", ".join(parts)
            + f", I_rated = {np.round(case.network.I_rated, 2).tolist()} A")


def _lam(x) -> str:
    return "-" if x is None else "[" + ", ".join(f"{v:.2f}" for v in x) + "]"


def cs1(data: dict) -> tuple[list[Figure], list[Table]]:
    import pandas as pd

    from .figures import fig3_monotonicity

    certs, kw = data["certs"], data["settings"]
    figs = [Figure(
        "fig3_monotonicity", "CS1", "Fig. 3: entries of dM/dlambda|sym over lambda, Schemes 1-5",
        "Diagonal entries (solid, one colour per DG), off-diagonal entries (dashed, one colour per "
        "pair) and the smallest eigenvalue (black) along the consensus line lambda = s 1; the "
        "dotted red line is the smallest eigenvalue found anywhere in the box [-2, 2]^4 (line, "
        f"one-DG sweeps, {kw['samples']} random samples and a differential-evolution search, seed "
        f"{kw['seed']}), drawn apart from the line's curves. {kw['points']} points on the line. "
        "Panels (a)-(e) as in the paper. paper4 with B_v = 1e-5, B_zeta = 1e-3.",
        fig3_monotonicity(certs))]
    rows = []
    for s, c in certs.items():
        a4, a2 = c.assumption4, c.assumption2
        meta = c.case.params.get("variant_meta", {})
        rows.append({
            "scheme": s, "Assumption 4 (dcmg)": a4["verdict"],
            "smallest eigenvalue over the box [-]": a4["min_eig"],
            "witness lambda [-]": _lam(a4["witness_lambda"]),
            "smallest eigenvalue on the line [-]": a4["sets"]["consensus"].get("min_eig"),
            "epsilon at the equilibrium [s]": a2["epsilon_at_equilibrium_s"],
            "tau_p / epsilon [-]": a2["ratio_at_equilibrium"],
            "the paper says": meta.get("paper_says", "")})
    tabs = [Table("cs1_schemes", "CS1", "Case Study 1: the certificate per scheme",
                  "dcmg's Assumption 4 verdict over the lambda box and Assumption 2 at the "
                  "normal-operation equilibrium, beside the paper's statement for each scheme.",
                  pd.DataFrame(rows))]
    return figs, tabs


def _window_rows(stats: dict) -> list[dict]:
    rows = []
    for s, sts in stats.items():
        for w in sts:
            rows.append({"scheme": s, "window [s]": f"{w.start:g}-{w.end:g}", "events": w.label,
                         "control": "on" if w.control_on else "off",
                         "max |integration error| at end [p.u.]": w.error_end,
                         "sharing spread at end [p.u.]": w.sharing_end,
                         "lambda spread at end [-]": w.lambda_spread_end,
                         "DGs saturated during the window": ", ".join(w.saturated) or "-",
                         "DGs saturated at its end": ", ".join(w.leak_end) or "-"})
    return rows


def cs2(data: dict) -> tuple[list[Figure], list[Table]]:
    import pandas as pd

    from .figures import fig4_simulations

    trajs = data["trajs"]
    figs = [Figure(
        "fig4_simulations", "CS2", "Fig. 4: Scheme 4, Scheme 5 and the PI variant through the events",
        "DG voltages u, DG currents I_G and integration errors Lambda I_G - sigma(lambda) through the "
        "events of Table II (control at 10 s; Load 1 I_cte x1.25 at 50 s and x0.85 at 100 s; Load 3 "
        "G x1.15 at 75 s; DG1 out 150-220 s; Load 4 out 300-370 s; grey lines mark the events). A "
        "disconnected DG is a gap. Rows: " + "; ".join(controller_caption(t.case)
                                                       for t in trajs.values()),
        fig4_simulations(trajs),
        [t.plot(["dg_voltages", "dg_currents", "integration_errors"], interactive=True)
         for t in trajs.values()])]
    tabs = [Table("cs2_windows", "CS2", "Case Study 2: the end of every event window",
                  "Largest |integration error| and sharing spread max(I/I_rated) - min(I/I_rated) at "
                  "the end of each window, the lambda spread, and the DGs saturated (anti-windup "
                  "leakage active: v beyond a knee; with D2 = 0 the voltage within v_tol of a "
                  "band edge) during the window and at its end, as `dcmg simulate` lists them.",
                  pd.DataFrame(_window_rows(data["stats"])))]
    return figs, tabs


def cs3(data: dict) -> tuple[list[Figure], list[Table]]:
    import pandas as pd

    from .cs3 import TAU_BASE
    from .figures import NEGLIGIBLE_REL, fig5_alpha, fig5_margins, fig5_tau, sweep_damping

    st, sa, case = data["tau_sweep"], data["alpha_sweep"], data["case"]
    cap = controller_caption(case)
    flat = []
    for what, v in (("slowest decay rate", -st.max_real), ("smallest damping ratio",
                                                           sweep_damping(st))):
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        if hi - lo <= NEGLIGIBLE_REL * max(abs(lo), abs(hi)):
            flat.append(f" The {what} changes by only {(hi - lo) / max(abs(lo), abs(hi), 1e-300):.1e} "
                        f"of its value over the sweep ({lo:.6g} to {hi:.6g}): negligible; its "
                        "panel spans +-5 % of the value.")
    figs = [
        Figure("fig5ab_tau_sweep", "CS3", "Fig. 5(a)-(b): eigenvalues over tau_p = tau_d",
               f"{st.values.size} log-spaced values in [{st.values.min():g}, {st.values.max():g}] s, "
               "normal operation, Scheme 4; colour: tau_p = tau_d; hollow circles: the smallest "
               "value, dots: the largest, red crosses: the base case. " + cap, fig5_tau(st, TAU_BASE),
               [st.plot(interactive=True)]),
        Figure("fig5_margins", "CS3", "dcmg's reading of Fig. 5(a)-(b): margins over tau_p = tau_d",
               "The slowest decay rate -max Re and the smallest damping ratio of the oscillatory "
               "modes at each point of the sweep above." + "".join(flat),
               fig5_margins(st, TAU_BASE)),
    ]
    ptp, _ = eigen_spread(sa.eigenvalues)
    figs.append(Figure(
        "fig5c_alpha", "CS3", "Fig. 5(c): eigenvalues over alpha at the normal-operation equilibrium",
        f"{sa.values.size} log-spaced alpha in [{sa.values.min():g}, {sa.values.max():g}]; the "
        f"largest change of an eigenvalue over the sweep is {ptp:.2e} 1/s"
        + (", so the loci of all values coincide (hollow circles: the smallest alpha, dots: the "
           "largest)" if ptp <= 1e-6 else "") + ". " + cap,
        fig5_alpha(sa, "(c) normal-operation equilibrium"), [sa.plot(interactive=True)]))
    if "alpha_frozen" in data:
        sf = data["alpha_frozen"]
        fp, _ = eigen_spread(sf.eigenvalues)
        figs.append(Figure(
            "cs3_alpha_saturated_state", "CS3",
            f"Beyond the paper: eigenvalues over alpha at a saturated state (t = {data['frozen_t']:g} s)",
            f"The Jacobian at the simulated Scheme 4 state at t = {data['frozen_t']:g} s (DGs wound "
            "up into saturation during the DG1 outage; a frozen state, not an equilibrium, so these "
            f"are not a stability verdict), alpha swept as in Fig. 5(c): eigenvalues move by up to "
            f"{fp:.3g} 1/s. `dcmg eig paper4 --state-at {data['frozen_t']:g} --sweep "
            "controller.alpha=1e-11:50:40:log`.",
            fig5_alpha(sf, f"saturated state at t = {data['frozen_t']:g} s")))
    eqt = data["eig"].equilibrium_table
    tab = pd.DataFrame({"DG": list(eqt["lambda"]), "lambda [-]": list(eqt["lambda"].values()),
                        "zeta [-]": list(eqt["zeta"].values()),
                        "paper: lambda [-]": -0.31, "paper: zeta [-]": 0.0})
    tabs = [Table("cs3_equilibrium", "CS3", "Table III: the equilibrium with B_zeta = 1e-3, B_v = 1e-5",
                  "lambda and zeta per DG at the normal-operation equilibrium of Scheme 4, beside "
                  "the paper's Table III.", tab)]
    return figs, tabs


def cs4(data: dict) -> tuple[list[Figure], list[Table]]:
    import pandas as pd

    from .figures import fig6_ieee33

    tr = data["traj"]
    figs = [Figure(
        "fig6_ieee33", "CS4", "Fig. 6: the modified IEEE 33-bus feeder",
        "(a) generator voltages, (b) integration errors, (c) bus voltages (one colour per bus along "
        "the feeder; a disconnected bus is a gap). Loads on buses 1, 12, 13, 28 x1.25 for 20-30 s, "
        "buses 8, 23 x0.5 for 35-45 s, DG3 out 55-65 s, buses 21-22 (and DG4) out 80-90 s; control "
        "activated at 5 s (dcmg's completion). " + controller_caption(tr.case), fig6_ieee33(tr),
        [tr.plot(["dg_voltages", "integration_errors", "bus_voltages"], interactive=True)])]
    rows = _window_rows({"ieee33": data["stats"]})
    for r in rows:
        r.pop("scheme")
    tabs = [Table("cs4_windows", "CS4", "Case Study 4: the end of every event window",
                  "As the Case Study 2 table, for the IEEE 33-bus feeder.", pd.DataFrame(rows))]
    return figs, tabs


def ges(data: dict) -> tuple[list[Figure], list[Table]]:
    """The global-stability probe: each scheme's distance curves and the summary table."""
    import pandas as pd

    from .ges import DAY

    figs, rows = [], []
    for s, p in data["probes"].items():
        name = "PI" if s == "pi" else f"Scheme {s}"
        figs.append(Figure(
            f"ges_probe_{s}", "GES", f"Theorem 2, probed: global stability of paper4, {name}",
            f"`dcmg probe paper4 -s {s} --samples {p.samples}`: the scaled RMS distance of every "
            "random start to the normal-operation equilibrium (blue: reached, red: not; dotted: "
            "the reach tolerance; dashed: the linearization's slowest mode).", p.plot()))
        m = p.metrics()
        rows.append({"scheme": name, "samples": m["samples"], "reached": m["reached"],
                     "failed runs": m["failed"], "slowest mode [1/s]": p.eig_rate,
                     "slowest time constant [days]": 1.0 / p.eig_rate / DAY,
                     "fitted rate, median [1/s]": m["rate_median"],
                     "largest overshoot [x initial distance]": m["overshoot_max"],
                     "run length [s]": m["t_end"]})
    tabs = [Table("ges_probe", "GES", "Theorem 2's conclusion, probed",
                  "Random initial states far from the equilibrium, each simulated for ten of the "
                  "linearization's slowest time constants (docs/studies.md, The global-stability "
                  "probe): evidence, not a proof.", pd.DataFrame(rows))]
    return figs, tabs


def intro(data: dict) -> tuple[list[Figure], list[Table]]:
    """The controllers compared on the paper's grids (Sec. I)."""
    import pandas as pd

    figs, rows = [], []
    for name, cmp in data["compare"].items():
        figs.append(Figure(
            f"intro_{name}_dg_voltages", "INTRO",
            f"Beyond the paper: DG voltages under the paper's controller and under average-voltage "
            f"regulation, {name}",
            "Same grid, same events, same start (controller states zero at activation). Left: "
            "the paper's nested controller; right: droop with distributed secondary control "
            "(Nasirian et al. 2015; dcmg's default gains kp_v = 0, ki_v = 2 1/s, kp_i = 0, "
            "ki_i = 2 D V/s, tau_o = 0.02 s, m_d = D per p.u.). Dashed: the band. "
            f"`dcmg compare {name} --controllers nested,secondary`.",
            cmp.plot("dg_voltages"), [cmp.plot("dg_voltages", interactive=True)]))
        df = cmp.to_frame().reset_index()
        df.insert(0, "grid", name)
        rows.append(df)
    tab = pd.concat(rows, ignore_index=True)
    keep = {"grid": "grid", "controller": "controller", "u_min": "u min [V]", "u_max": "u max [V]",
            "V_min": "V_min [V]", "V_max": "V_max [V]", "u_outside_s": "u outside band [s]",
            "bus_min": "bus min [V]", "bus_max": "bus max [V]",
            "sharing_spread_max": "sharing spread at window ends, max [p.u.]",
            "avg_voltage_error_max": "|mean DG voltage - V*| at window ends, max [V]",
            "current_overshoot_pu": "current overshoot, max [p.u.]",
            "certificate": "certificate"}
    tabs = [Table("intro_comparison", "INTRO", "The paper's controller beside average-voltage "
                  "regulation on its two grids",
                  "Per controller over the windows with the controller on (`dcmg compare`).",
                  tab[list(keep)].rename(columns=keep))]
    return figs, tabs


def beyond(data: dict) -> tuple[list[Figure], list[Table]]:
    """Constant-power loads on paper4 (not a claim of the paper: measurements only)."""
    import matplotlib.pyplot as plt
    import pandas as pd

    sweeps = data["sweeps"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
    for s, sw in sweeps.items():
        df = sw.to_frame()
        x = df.index.to_numpy(float)
        axes[0].plot(x, df["max_real"], "o-", ms=3, lw=1.1, label=f"Scheme {s}")
        ld = df["loadability"].to_numpy(float)
        stall = df["limit_end"].astype(str).str.startswith("solver stall").to_numpy()
        (ln,) = axes[1].plot(x, np.where(np.isfinite(ld) & ~stall, ld, np.nan), "o-", ms=3,
                             lw=1.1, label=f"Scheme {s}")
        if stall.any():
            axes[1].plot(x[stall], ld[stall], "^", ms=6, mfc="none", color=ln.get_color(),
                         label=f"Scheme {s}: lower bound (solver stall)")
        if sw.limit and sw.limit.get("share") is not None:
            axes[0].axvline(sw.limit["share"], color=axes[0].lines[-1].get_color(), ls=":",
                            lw=0.9)
    axes[0].axhline(0.0, color="k", lw=0.7)
    axes[0].set_ylabel("rightmost eigenvalue, Re [1/s]")
    axes[1].axhline(1.0, color="k", lw=0.7)
    axes[1].set_ylabel("loadability limit [x constant power]")
    for a in axes:
        a.set_xlabel("constant-power share of every load")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    figs = [Figure("beyond_cpl", "BEYOND", "Beyond the paper: constant-power loads on paper4",
                   "A share of every load's demand at V_n turned into constant power "
                   "(`dcmg cpl-sweep paper4 -s S`). Left: the rightmost non-conserved eigenvalue "
                   "(dotted: the share where stability is lost, by bisection to 1e-3). Right: the "
                   "factor on the constant power where the constant-power branch ends: a bus at "
                   "its load's threshold V_P, a fold, or the DGs' set-point range (missing: no "
                   "end found up to 100; see the table for what ends it and for solver stalls).",
                   fig)]
    rows = []
    for s, sw in sweeps.items():
        lim = sw.limit or {}
        for share, r in sw.to_frame().iterrows():
            rows.append({"scheme": s, "share": share, "stable": r["stable"],
                         "max Re [1/s]": r["max_real"], "departs when nudged": r["departs"],
                         "served as constant power": r["served"],
                         "loadability [x P]": r["loadability"], "branch end": r["limit_end"],
                         "u in band (scenario)": r["u_in_band"],
                         "bus min [p.u.]": r["bus_min_pu"],
                         "window-end spread, max": r["spread_end_max"],
                         "stability lost at share": (lim.get("share") if lim.get("share")
                                                     is not None else "not up to 1"),
                         "stable again at": ", ".join(f"{x:g}" for x in lim.get("regained", []))})
    tabs = [Table("beyond_cpl", "BEYOND", "Constant-power loads on paper4, Schemes 4, 5 and PI",
                  "Per share: the small-signal verdict (checked by a nudged run from the "
                  "equilibrium), the loadability limit, and the paper's event scenario run with "
                  "that load (docs/beyond.md).", pd.DataFrame(rows))]
    if data.get("converters"):
        f2, t2 = _beyond_converters(data)
        figs += f2
        tabs += t2
    if data.get("delay_margins"):
        f3, t3 = _beyond_links(data)
        figs += f3
        tabs += t3
    return figs, tabs


def _beyond_links(data: dict) -> tuple[list[Figure], list[Table]]:
    """Delay margins and packet loss (measurements only)."""
    import matplotlib.pyplot as plt
    import pandas as pd

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
    for label, dm in data["delay_margins"].items():
        (ln,) = axes[0].semilogx(dm.delays, dm.max_real, "o-", ms=3, lw=1.0, label=label)
        if dm.margin_s is not None:
            axes[0].axvline(dm.margin_s, color=ln.get_color(), ls=":", lw=0.9)
    axes[0].axhline(0.0, color="k", lw=0.7)
    axes[0].set_xlabel("delay of every link [s]")
    axes[0].set_ylabel("rightmost root, Re [1/s]")
    axes[0].set_yscale("symlog", linthresh=1e-6)
    loss = pd.DataFrame(data["loss"])
    for name, g in loss.groupby("case", sort=False):
        axes[1].plot(g["loss"], g["window-end spread, max"], "o-", ms=3, lw=1.0, label=name)
    axes[1].set_xlabel("packet-loss probability (links sampled at 10 Hz)")
    axes[1].set_ylabel("worst window-end sharing spread")
    for a in axes:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    figs = [Figure("beyond_links", "BEYOND", "Beyond the paper: delayed and lossy links",
                   "Left: the rightmost non-conserved characteristic root with every link delayed "
                   "alike (`dcmg delay-margin CASE`; dotted: the delay margin where one is found). "
                   "Right: the paper's event scenario with every link sampled at 10 Hz and "
                   "losing packets with the given probability (seed 1).", fig)]
    rows = []
    for label, dm in data["delay_margins"].items():
        r = dm.result
        ch = dm.checks
        rows.append({"case": label, "delay margin [s]": (f"{r['margin_s']:.4g}" if r["margin_s"]
                                                         is not None else
                                                         f"none up to {r['d_max']:g}"),
                     "frequency past it [Hz]": r.get("frequency_hz"),
                     "stable at the largest delay, max Re [1/s]": float(dm.max_real[-1]),
                     "simulation agrees (0.9x / 1.1x)": (" / ".join(
                         "yes" if c["agrees"] else "NO" for c in ch) if ch else "-"),
                     "delays evaluated": r["evaluations"]})
    tabs = [Table("beyond_delay", "BEYOND", "Delay margins (every link delayed alike)",
                  "The smallest common transport delay at which small-signal stability is lost "
                  "(spectral method on the delayed characteristic equation, a scan up to the "
                  "largest delay and bisection to 1e-3), checked by nudged simulations with the "
                  "delayed links at 0.9 and 1.1 times the margin (docs/beyond.md).",
                  pd.DataFrame(rows)),
            Table("beyond_loss", "BEYOND", "Packet loss on links sampled at 10 Hz",
                  "The paper's event scenario with every link sampled at 10 Hz (zero-order hold) "
                  "and each packet lost with the given probability (seed 1).", loss)]
    return figs, tabs


def _beyond_converters(data: dict) -> tuple[list[Figure], list[Table]]:
    """Averaged converters with inner loops on paper4 (measurements only)."""
    import matplotlib.pyplot as plt
    import pandas as pd

    fig, ax = plt.subplots(figsize=(7.5, 3.8), layout="constrained")
    for s, sw in data["converters"].items():
        df = sw.to_frame()
        (ln,) = ax.loglog(df.index, df["epsilon_s"], "o-", ms=3, lw=1.1, label=f"Scheme {s}")
        ax.axhline(sw.zero_order["epsilon_s"], color=ln.get_color(), lw=0.8, ls="--")
        if sw.separation_limit_hz is not None:
            ax.axvline(sw.separation_limit_hz, color=ln.get_color(), ls=":", lw=0.9)
    c = next(iter(data["converters"].values())).case.controller
    ax.axhline(float(min(np.min(c.tau_p), np.min(c.tau_d))), color="k", lw=0.8, ls=":",
               label="min(tau_p, tau_d)")
    ax.set_xlabel("voltage-loop bandwidth f_v [Hz]")
    ax.set_ylabel("epsilon [s] (slowest fast mode\nat the equilibrium)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    figs = [Figure("beyond_converters", "BEYOND",
                   "Beyond the paper: averaged converters with inner loops on paper4",
                   "Every DG on the averaged buck converter (`dcmg converter-sweep paper4 -s S`): "
                   "the slowest time constant of the fast subsystem at the equilibrium against "
                   "the voltage-loop bandwidth (current loop 1 kHz). Dashed: the zero-order "
                   "model's; dotted verticals: the separation limit, below which the inner loops "
                   "slow the fast subsystem by more than 10 %.", fig)]
    rows = []
    for s, sw in data["converters"].items():
        df = sw.to_frame()
        at = df.loc[100.0] if 100.0 in df.index else df.iloc[-1]
        sc = sw.scenario or {}
        zo, av = sc.get("zero-order", {}), sc.get("averaged", {})
        lim0 = data["sweeps"][s].limit if s in data.get("sweeps", {}) else None
        lim1 = data.get("cpl_limit_with_converters", {}).get(s) or {}
        rows.append({
            "scheme": s, "epsilon zero-order [s]": sw.zero_order["epsilon_s"],
            "epsilon at f_v = 100 Hz [s]": at["epsilon_s"],
            "ratio min(tau_p, tau_d)/epsilon": at["ratio"],
            "separation limit [Hz]": (sw.separation_limit_hz if sw.separation_limit_hz
                                      is not None else "none"),
            "stable at every f_v": bool(df["stable"].all()),
            "u in band (averaged)": av.get("u_in_band"),
            "v_C in band (averaged)": av.get("output_in_band"),
            "v_C range [V]": (f"{av['output_min']:.3f} - {av['output_max']:.3f}" if av else ""),
            "duty range": (f"{av['duty_min']:.3f} - {av['duty_max']:.3f}" if av else ""),
            "window-end spread, max (zero-order / averaged)":
                (f"{zo['spread_end_max']:.4g} / {av['spread_end_max']:.4g}" if av else ""),
            "CPL stability limit (zero-order / averaged)":
                f"{_share(lim0)} / {_share(lim1)}",
        })
    tabs = [Table("beyond_converters", "BEYOND",
                  "Averaged converters with inner loops on paper4, Schemes 4, 5 and PI",
                  "Assumption 2's epsilon with the converters (default design: f_i = 1 kHz, "
                  "f_v = 100 Hz, zeta_v = 0.7), the bandwidth below which they set it, the paper's "
                  "event scenario with either model (containment of the set-points u and of the "
                  "converter outputs v_C, duty cycles, sharing), and the constant-power share "
                  "where small-signal stability is lost with either model (docs/beyond.md).",
                  pd.DataFrame(rows))]
    return figs, tabs


def _share(lim: dict | None) -> str:
    if not lim:
        return "-"
    return "not up to 1" if lim.get("share") is None else f"{lim['share']:.3f}"
