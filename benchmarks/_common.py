"""Shared pieces of the benchmarks: run a case's scenario with scipy's solve_ivp or with SUNDIALS
CVODE (through scikit-sundae) on dcmg's model (same windows, same state resets at events) for
baselines, peers and references; time arms in interleaved rounds, wall and CPU time side by side;
print the machine's load."""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from dcmg.model import Model
from dcmg.model.events import case_windows, normal_operation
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


def cpu_time(children: bool = False) -> float:
    """This process' CPU time, user + system over all its threads [s] (``time.process_time``).

    With ``children``, plus the CPU time of its child processes that have ended and been waited
    for (``resource.RUSAGE_CHILDREN``: a process pool's or a Dask cluster's workers once they are
    joined, with their own waited-for children); a child still running is not counted.
    """
    c = time.process_time()
    if children:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        c += r.ru_utime + r.ru_stime
    return c


@dataclass
class Timing:
    """Wall and CPU time of an arm [s] (each the minimum over its calls) and the result of its
    call with the least wall time."""

    wall: float
    cpu: float
    out: Any = None


def timed(f: Callable[[], Any], children: bool = False) -> Timing:
    """One call of ``f``: wall time (``time.perf_counter``) and CPU time (:func:`cpu_time`).

    The CPU clock is read outside the wall clock's interval: reading it is a system call of about
    a microsecond, which would otherwise count in the wall time of a short call (it counts in its
    CPU time instead, read through the wall clock's 0.1 us).
    """
    c0 = cpu_time(children)
    t0 = time.perf_counter()
    out = f()
    wall = time.perf_counter() - t0
    return Timing(wall, cpu_time(children) - c0, out)


def interleaved(arms: dict[str, Callable[[], Any]], rounds: int,
                children: bool = False) -> dict[str, Timing]:
    """The callables ``arms`` run in ``rounds`` interleaved rounds (each arm once per round, so a
    change of the machine's load hits them alike): per arm the minimum wall time and the minimum
    CPU time over the rounds, and the result of its fastest call."""
    out: dict[str, Timing] = {}
    for _ in range(rounds):
        for k, f in arms.items():
            r, b = timed(f, children), out.get(k)
            out[k] = r if b is None else Timing(min(b.wall, r.wall), min(b.cpu, r.cpu),
                                                r.out if r.wall < b.wall else b.out)
    return out


def interleaved_best(arms: dict, rounds: int) -> dict:
    """``{name: (best wall time, best process CPU time)}`` of :func:`interleaved`."""
    return {k: (v.wall, v.cpu) for k, v in interleaved(arms, rounds).items()}


def load_line(when: str) -> str:
    """The machine's 1-, 5- and 15-minute load averages and its cores, labelled ``when``."""
    a = os.getloadavg()
    return (f"load average {when}: {a[0]:.2f} {a[1]:.2f} {a[2]:.2f} (1, 5, 15 min) on "
            f"{os.cpu_count()} cores")


CPU_NOTE = ("CPU: this process' user + system time over all its threads (time.process_time); "
            "each time is the minimum over the rounds")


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
