"""Shared pieces of the benchmarks: run a case's scenario with scipy's solve_ivp or with SUNDIALS
CVODE (through scikit-sundae) on dcmg's model (same windows, same state resets at events) for
baselines, peers and references."""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from dcmg.events import case_windows, normal_operation
from dcmg.model import Model
from dcmg.steady import equilibrium_of, network_steady_state, with_lambda_star


def run_solve_ivp(case, t_eval, method="BDF", rtol=1e-6, atol=1e-6, analytic_jac=False,
                  t_end=None):
    """Integrate the scenario window by window with ``scipy.integrate.solve_ivp``.

    Returns ``(Y at t_eval, stats dict)``. Without ``analytic_jac`` scipy builds the Jacobian by
    finite differences (its default).
    """
    def solve(m, y0, start, end, t_out):
        kw = {"jac": m.jac} if analytic_jac else {}
        sol = solve_ivp(m.rhs, (start, end), y0, method=method, rtol=rtol, atol=atol,
                        dense_output=True, **kw)
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed in [{start}, {end}]: {sol.message}")
        Y = sol.sol(t_out).T if t_out.size else np.zeros((0, y0.size))
        return Y, sol.y[:, -1], {"steps": sol.t.size - 1, "rhs_evals": sol.nfev,
                                 "jac_evals": sol.njev, "lu_decompositions": sol.nlu}
    return _window_loop(case, t_eval, t_end, solve)


def best(f, repeat: int):
    """``(result of the last call, best wall time)`` of ``repeat`` calls of ``f``."""
    out, times = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return out, min(times)


def interleaved_best(arms: dict, rounds: int) -> dict:
    """``{name: (best wall time, best process CPU time)}`` of the callables ``arms``, run in
    ``rounds`` interleaved rounds (each arm once per round, so a change of the machine's load hits
    them alike). The CPU time is the process' (all its threads)."""
    out = {k: (float("inf"), float("inf")) for k in arms}
    for _ in range(rounds):
        for k, f in arms.items():
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            w, c = time.perf_counter() - t0, time.process_time() - c0
            out[k] = (min(out[k][0], w), min(out[k][1], c))
    return out


def cvode_available() -> bool:
    """Whether SUNDIALS (the ``scikit-sundae`` binding) can be imported."""
    try:
        import sksundae  # noqa: F401
    except ImportError:
        return False
    return True


def _window_loop(case, t_eval, t_end, solve):
    """The scenario window by window, started as ``dcmg.simulate`` starts it (``scenario.start``
    and ``scenario.lambda0``); ``solve(model, y0, start, end, t_out)`` returns
    ``(Y at t_out, y at end, stats)``. Returns ``(Y at t_eval, stats summed, wall time)``."""
    case = with_lambda_star(case)
    net, ctrl, scen = case.network, case.controller, case.scenario
    wins = case_windows(case)
    t_end = scen.t_end if t_end is None else t_end
    warm = scen.start == "equilibrium" or scen.lambda0 == "equilibrium"
    y_eq = equilibrium_of(Model(net, ctrl, normal_operation(case)))["y"] if warm else None
    if scen.start == "equilibrium":
        y = y_eq.copy()
    else:
        y = network_steady_state(Model(net, ctrl, wins[0].op.replace(control_on=False)))
    started = False
    Ys, st = [], {}
    t0 = time.perf_counter()
    for w in wins:
        if w.start >= t_end:
            break
        end = min(w.end, t_end)
        m = Model(net, ctrl, w.op)
        lay = m.layout
        y = y.copy()
        if scen.lambda0 == "equilibrium" and w.op.control_on and not started:
            fam = ctrl.nested_family            # lambda, zeta from the equilibrium at activation
            y[lay.lam] = np.where(fam, y_eq[lay.lam], y[lay.lam])
            y[lay.zeta] = np.where(fam, y_eq[lay.zeta], y[lay.zeta])
        started = started or w.op.control_on
        y[lay.I_G][~w.op.dg_on] = 0.0
        y[lay.I_E][~w.op.line_on] = 0.0
        if lay.n_cv:                      # an averaged converter is off with its DG
            y[lay.slice("i_L")][~w.op.dg_on[net.converter.idx]] = 0.0
        last = end >= t_end
        sel = (t_eval >= w.start) & ((t_eval <= end) if last else (t_eval < end))
        Yw, y, s = solve(m, y, w.start, end, t_eval[sel])
        Ys.append(Yw)
        for k, v in s.items():
            st[k] = st.get(k, 0) + v
    st["wall_s"] = time.perf_counter() - t0
    return np.concatenate(Ys), st


def run_cvode(case, t_eval, rtol=1e-6, atol=1e-6, linsolver="auto", t_end=None):
    """Integrate the scenario window by window with SUNDIALS CVODE (variable-order BDF, Newton)
    given dcmg's analytic Jacobian.

    ``linsolver``: ``"dense"``, ``"sparse"`` (SuperLU_MT on the Jacobian's pattern) or ``"auto"``
    (dense below 200 states, as SUNDIALS' own guidance for small systems). Returns
    ``(Y at t_eval, stats dict)``; stats count steps as the right-hand-side and Jacobian evaluations
    the binding reports.
    """
    import scipy.sparse as sp
    from sksundae.cvode import CVODE

    def solve(m, y0, start, end, t_out):
        n = m.layout.n
        kind = linsolver if linsolver != "auto" else ("dense" if n < 200 else "sparse")
        rhs = m.rhs

        def f(t, y, yp):
            yp[:] = rhs(t, y)

        opts = {"method": "BDF", "rtol": rtol, "atol": atol, "max_num_steps": 1_000_000}
        if kind == "dense":
            def jac(t, y, yp, JJ):
                JJ[:, :] = m.jac(t, y).toarray()
        else:
            J = m.jac(start, y0)
            pat = sp.csc_matrix((np.arange(1, J.nnz + 1, dtype=float), J.indices, J.indptr),
                                shape=J.shape)
            pat.sort_indices()
            perm = pat.data.astype(np.int64) - 1          # CVODE's CSC order -> dcmg's data order
            opts.update(sparsity=sp.csc_matrix((np.ones(J.nnz), pat.indices, pat.indptr),
                                               shape=J.shape))

            def jac(t, y, yp, JJ):
                JJ[:] = m.jac(t, y).data[perm]
        tspan = np.unique(np.concatenate([[start], t_out, [end]]))
        sol = CVODE(f, jacfn=jac, linsolver=kind, **opts).solve(tspan, y0)
        if not sol.success:
            raise RuntimeError(f"CVODE failed in [{start}, {end}]: {sol.message}")
        Y = sol.y[np.searchsorted(tspan, t_out)] if t_out.size else np.zeros((0, n))
        return Y, sol.y[-1].copy(), {"rhs_evals": sol.nfev, "jac_evals": sol.njev}
    return _window_loop(case, t_eval, t_end, solve)


def deviation(Y, Yref, layout):
    """Largest deviations from a reference: per state block (abs) and normalized overall."""
    out = {}
    for b in ("I_G", "I_E", "V_N", "v", "lambda", "zeta"):
        s = layout.slice(b)
        out[b] = float(np.max(np.abs(Y[:, s] - Yref[:, s])))
    scale = np.maximum(np.max(np.abs(Yref), axis=0), 1e-3)
    out["normalized"] = float(np.max(np.abs(Y - Yref) / scale))
    return out
