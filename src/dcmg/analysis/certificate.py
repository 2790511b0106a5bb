"""Stability certificate: Assumptions 1, 2 and 4 of the paper and the bounds of Theorem 2.

- Assumption 1: the communication graph is undirected and connected, in the base topology and
  after every scheduled disconnection (margin: the algebraic connectivity lambda_2).
- Assumption 4: ``M(lambda) = sigma(lambda) - Lambda h^{I_G}(lambda) + B_lambda (lambda - lambda*)``
  is strictly monotone, checked through the symmetric part ``S`` of ``dM/dlambda`` (smallest
  eigenvalue and diagonal-dominance margin) on (a) the consensus line ``lambda = s 1``, (b)
  one-DG-at-a-time sweeps around the equilibrium, (c) random samples in the box and (d) a worst-case
  search (``scipy.optimize.differential_evolution``) minimizing the smallest eigenvalue over the box.
  A point where h(lambda) did not converge is *not evaluated*: it never counts as a pass.
- Assumption 2: epsilon is the slowest time constant of the fast subsystem linearized about
  h(lambda), worst case over the consensus line, the sweeps and the equilibrium; the paper's
  inertia/damping estimates (L/R, C/G, tau) are reported beside it; the test is
  ``min(tau_p, tau_d) / epsilon >= threshold``.
- Theorem 2: ``nu`` (slope of omega2 in I_G), ``Phi`` (product of the slopes of omega1 and of the
  leakage, scaled by ``(K_v Lambda)^-1``), ``gamma`` (the monotonicity constant of M) and the
  boundary-layer rate ``2 Upsilon_min(P_f*) / Upsilon_max(Q_f*)``, evaluated at the quasi-steady
  states of the lambda set (local slopes: globally the secant slopes of the bounded tanh tend to 0).
- Averaged converters (:mod:`dcmg.components.converter`): h(lambda), and with it Assumption 4, is unchanged
  (their steady state is transparent, checked against their duty-cycle limits); epsilon includes
  their states; the Theorem-2 rate bound is not established for them (``converter`` says so).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.optimize as so
from pydantic import Field

from ..arguments import Callback, Flag, Integer, Real, Reals, checked, default_of
from ..controllers import nested_functions as ctl
from ..errors import InputError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..model import Model
from ..model.case import Case, case_rule
from ..model.events import case_windows, normal_operation
from ..steady import with_lambda_star
from ..steady.quasi_steady import FastSolution, FastSubsystem
from ..threads import dense_threads
from . import theorem2
from .equilibrium import equilibrium
from .proof import Proof, prove_fast
from .protocol import NotApplicable, Options, StudyAnalysis, number
from .theorem2 import paper_time_constants, slowest_fast_time_constant

# --- Assumption 1 ---------------------------------------------------------------------------------

def graph_check(adjacency: np.ndarray) -> dict:
    """Undirectedness, connectivity and algebraic connectivity of a weighted adjacency matrix."""
    A = np.asarray(adjacency, float)
    n = A.shape[0]
    undirected = bool(np.allclose(A, A.T, rtol=1e-12, atol=0))
    Asym = 0.5 * (A + A.T)
    L = np.diag(Asym.sum(1)) - Asym
    ev = np.sort(np.linalg.eigvalsh(L)) if n else np.zeros(0)
    lam2 = float(ev[1]) if n > 1 else 0.0
    tol = 1e-10 * max(1.0, float(np.abs(ev).max()) if n else 1.0)
    connected = bool(n == 1 or lam2 > tol)
    return {"undirected": undirected, "connected": connected, "algebraic_connectivity": lam2,
            "passed": undirected and connected}


def assumption1(case: Case) -> dict:
    """Assumption 1 in the base topology and in every event window of the scenario."""
    net = case.network
    out = []
    for w in case_windows(case):
        d = np.flatnonzero(w.op.dg_on)
        L = net.laplacian(w.op.link_on).toarray()[np.ix_(d, d)]
        A = np.diag(np.diag(L)) - L
        r = graph_check(A)
        r.update(start=w.start, end=w.end, dgs=[net.dgs[i] for i in d])
        out.append(r)
    return {"passed": all(r["passed"] for r in out), "base": out[0],
            "min_algebraic_connectivity": min(r["algebraic_connectivity"] for r in out),
            "windows": out}


# --- Assumption 4 ---------------------------------------------------------------------------------

def dM_sym(fs: FastSubsystem, sol: FastSolution) -> np.ndarray:
    """Symmetric part of dM/dlambda at the solved points, (N, m, m)."""
    c = fs.c
    d = fs.dgs
    dsig = ctl.d_sigma(sol.lam, fs.D_I)
    dM = -fs.Lam[None, :, None] * sol.dI_dlam
    ii = np.arange(fs.m)
    dM[:, ii, ii] += dsig + np.asarray(c.B_lambda)[d]
    return 0.5 * (dM + np.swapaxes(dM, 1, 2))


def _stats(S: np.ndarray):
    ev = np.linalg.eigvalsh(S)
    diag = np.diagonal(S, axis1=1, axis2=2)
    off = np.sum(np.abs(S), axis=2) - np.abs(diag)
    return ev[:, 0], np.min(diag - off, axis=1)


def evaluate(fs: FastSubsystem, lam: np.ndarray, lam_eq: np.ndarray, tol: float = 1e-10) -> dict:
    """h(lambda), S, its smallest eigenvalue and diagonal-dominance margin at the rows of ``lam``."""
    sol = fs.solve(lam, tol=tol, continuation_from=lam_eq)
    S = dM_sym(fs, sol)
    min_eig, dd = _stats(S)
    min_eig = np.where(sol.converged, min_eig, np.nan)
    dd = np.where(sol.converged, dd, np.nan)
    return {"lam": sol.lam, "S": S, "min_eig": min_eig, "dd_margin": dd,
            "converged": sol.converged, "residual": sol.residual, "sol": sol}


#: most lambda points per set a certificate evaluates
MAX_POINTS = 1_000_000
#: the largest |lambda| of a certificate box (lambda is in per unit of the set-point range)
LAMBDA_MAX = 1e3

#: population size (per dimension) of the worst-case search
POPSIZE = 15


def worst_case(objective, bounds: list[tuple[float, float]], seed: int = 0, maxiter: int = 60,
               popsize: int = POPSIZE) -> tuple[np.ndarray, float, int]:
    """Minimize a vectorized objective (``f(X)`` with X of shape (m, S) -> (S,)) over a box with
    differential evolution. Returns ``(x_best, f_best, evaluations)``."""
    res = so.differential_evolution(objective, bounds, seed=seed, maxiter=maxiter,
                                    popsize=popsize, tol=1e-8, polish=False, vectorized=True,
                                    updating="deferred", init="sobol")
    return np.asarray(res.x), float(res.fun), int(res.nfev)


# --- the certificate --------------------------------------------------------------------------

def not_applicable(case: Case) -> str:
    """Why the paper's certificate does not cover ``case`` ("" when it does): it is proved for
    the paper's nested controller on every DG."""
    from ..controllers import CONTROLLERS

    c, dgs = case.controller, case.network.dgs
    out = []
    for name, idx in c.groups.items():
        why = CONTROLLERS[name].certificate
        if why:
            out.append(f"{', '.join(dgs[i] for i in idx)} run{'s' if idx.size == 1 else ''} "
                       f"{name}: {why}")
    return "; ".join(out)


@checked(case=case_rule(), lambda_min=Real(-LAMBDA_MAX, LAMBDA_MAX),
         lambda_max=Real(-LAMBDA_MAX, LAMBDA_MAX), points=Integer(2, MAX_POINTS),
         samples=Integer(0, MAX_POINTS), search=Flag(), seed=Integer(0, 2**63 - 1),
         threshold=Real(0.0, 1e12, lo_open=True), maxiter=Integer(1, 10_000),
         tol=Real(0.0, 1e-2, lo_open=True), include=Reals(min_len=0, max_len=MAX_POINTS,
                                                           none=True, flat=False),
         prove=Flag(), budget=Real(0.0, 1e7, lo_open=True, unit="s"), progress=Callback())
@dense_threads
def certify(case: Case, lambda_min: float = -2.0, lambda_max: float = 2.0, points: int = 201,
            samples: int = 2000, search: bool = True, seed: int = 0, threshold: float = 10.0,
            maxiter: int = 60, tol: float = 1e-10, include: np.ndarray | None = None,
            prove: bool = False, budget: float = 300.0, progress=None):
    """Check Assumptions 1, 2 and 4 and evaluate the bounds of Theorem 2 (normal operation).

    Parameters
    ----------
    case : Case
    lambda_min, lambda_max : float
        The lambda box (same bounds for every DG).
    points : int
        Points on the consensus line and on each one-DG sweep.
    samples : int
        Random points in the box.
    search : bool
        Run the worst-case search (differential evolution) for the smallest eigenvalue.
    seed : int
        Seed of the random samples and of the search (deterministic results).
    threshold : float
        Required ``min(tau_p, tau_d) / epsilon`` for Assumption 2.
    include : array (K, m), optional
        Further lambda points to evaluate (set ``included``), e.g. a witness found before.
    prove : bool
        Also decide Assumption 4 over the whole box with validated numerics
        (:mod:`dcmg.analysis.proof`): ``assumption4["proof"]`` says proved, refuted or
        undecided; a proof or a refutation decides ``assumption4["passed"]``.
    budget : float
        Time budget of the proof [s].
    progress : callable, optional
        ``progress(done, total)`` as lambda points are evaluated (the search's share is estimated
        from its population size and iteration limit); with ``prove``, then the decided share of
        the proof's chart in thousandths (``progress(k, 1000)``).

    Returns
    -------
    Certificate or NotApplicable
        :class:`~dcmg.analysis.protocol.NotApplicable` (with the reason) when a DG runs another controller
        than the paper's nested one.

    Examples
    --------
    >>> import dcmg
    >>> case = dcmg.load_case("paper4", scheme="4")
    >>> cert = dcmg.certify(case, points=11, samples=0, search=False)     # a quick sampled check
    >>> cert.assumption1["passed"]                      # the ring of links is connected
    True
    >>> sorted(cert.results)                            # the lambda sets evaluated
    ['consensus', 'sweeps']
    >>> proof = dcmg.certify(case, points=5, samples=0, search=False, prove=True, budget=10.0)
    >>> proof.assumption4["proof"]["verdict"] in ("proved", "refuted", "undecided")
    True
    """

    if not lambda_min < lambda_max:
        raise InputError(f"{case.source}: lambda_min = {lambda_min!r} / lambda_max = {lambda_max!r}:"
                         " need lambda_min < lambda_max")
    reason = not_applicable(case)
    if reason:
        return NotApplicable(case, reason)
    case = with_lambda_star(case)
    eq = equilibrium(case, loadability=False)
    op = normal_operation(case)
    model = Model(case.network, case.controller, op)
    fs = FastSubsystem(model, start=eq.y)
    m = fs.m
    lam_eq = eq.block("lambda")[fs.dgs]
    rng = np.random.default_rng(seed)
    s = np.linspace(lambda_min, lambda_max, points)
    sets = _lambda_sets(case, s, lam_eq, m, lambda_min, lambda_max, samples, rng, include)
    n_search = (maxiter + 1) * POPSIZE * m if search else 0
    total = sum(v.shape[0] for v in sets.values()) + n_search + points * (m + 1) + 1
    done = {"n": 0}

    def tick(k):
        done["n"] = min(done["n"] + k, total)
        if progress is not None:
            progress(done["n"], total)

    results = {}
    for k, v in sets.items():
        results[k] = evaluate(fs, v, lam_eq, tol)
        tick(v.shape[0])
    worst = None
    if search:
        x, account = _worst_case(fs, lam_eq, tol, lambda_min, lambda_max, seed, maxiter, tick)
        done["n"] = max(done["n"], total - points * (m + 1) - 1)   # it may stop early
        tick(0)
        results["worst_case"] = r = evaluate(fs, x[None], lam_eq, tol)
        worst = {"lambda": x.tolist(), "min_eig": float(r["min_eig"][0]), **account}
    a4, min_eig = _assumption4(results, worst, tol, lambda_min, lambda_max)
    if prove:
        start = [a4["witness_lambda"]] if a4["witness_lambda"] is not None else None
        bar = (lambda f, _t: progress(int(1000 * f), 1000)) if progress is not None else None
        proof = prove_fast(fs, lambda_min, lambda_max, budget_s=budget, start_points=start,
                           progress=bar)
        _decide(a4, proof)
    # Assumption 2 and Theorem 2 on the consensus line, the sweeps and the equilibrium
    line_sol = fs.solve(np.concatenate([sets["consensus"], sets["sweeps"], lam_eq[None]]), tol=tol,
                        continuation_from=lam_eq, sensitivity=False)
    tc = slowest_fast_time_constant(fs, line_sol)
    tick(total)
    a2 = _assumption2(case, model, fs, line_sol, tc, threshold)
    bounds = theorem2.bounds(fs, line_sol, min_eig, a2["not_converged"])
    a1 = assumption1(case)
    conv = _converter_statement(fs, results, line_sol, tc, a2, bounds)
    theorem2.honest_rate(bounds, model, eq.y, a1["passed"] and a2["passed"] and a4["passed"])
    return Certificate(case=case, results=results, lam_eq=lam_eq,
                       dgs=[case.network.dgs[i] for i in fs.dgs], assumption1=a1, assumption2=a2,
                       assumption4=a4, bounds=bounds, line_time_constants=tc[:points], line_s=s,
                       converter=conv, equilibrium=eq)


def _lambda_sets(case: Case, s: np.ndarray, lam_eq: np.ndarray, m: int, lambda_min: float,
                 lambda_max: float, samples: int, rng, include) -> dict:
    """The lambda points evaluated: the consensus line, one-DG sweeps through the equilibrium,
    random points in the box and the ``include`` ones."""
    points = s.size
    sets = {"consensus": np.repeat(s[:, None], m, axis=1)}
    sweeps = []
    for i in range(m):
        L = np.tile(np.clip(lam_eq, lambda_min, lambda_max), (points, 1))
        L[:, i] = s
        sweeps.append(L)
    sets["sweeps"] = np.concatenate(sweeps)
    if samples:
        sets["random"] = rng.uniform(lambda_min, lambda_max, (samples, m))
    if include is not None and np.size(include):
        try:
            inc = np.atleast_2d(np.asarray(include, float))
        except (TypeError, ValueError):
            raise InputError(f"{case.source}: include = {include!r:.60}: must be lambda points "
                             "(numbers)") from None
        if inc.ndim != 2 or inc.shape[1] != m or not np.all(np.isfinite(inc)):
            raise InputError(f"{case.source}: include: need finite rows of {m} lambda values")
        sets["included"] = np.clip(inc, lambda_min, lambda_max)
    return sets


def _worst_case(fs: FastSubsystem, lam_eq, tol, lambda_min, lambda_max, seed, maxiter, tick):
    """The differential-evolution search for the smallest eigenvalue of the symmetric part over
    the box: its optimum and its account (points not evaluated count as 1e3)."""
    not_eval = {"n": 0}
    evals = {"n": 0}

    def obj(X):
        r = evaluate(fs, np.asarray(X).T, lam_eq, tol)
        not_eval["n"] += int(np.sum(~r["converged"]))
        evals["n"] += r["converged"].size
        tick(r["converged"].size)
        return np.where(r["converged"], r["min_eig"], 1e3)

    x, f, nfev = worst_case(obj, [(lambda_min, lambda_max)] * fs.m, seed=seed, maxiter=maxiter)
    return x, {"evaluations": evals["n"], "not_converged": not_eval["n"]}


def _assumption4(results: dict, worst: dict | None, tol: float, lambda_min: float,
                 lambda_max: float) -> tuple[dict, float]:
    """Assumption 4's verdict over every evaluated point: the smallest eigenvalue, a witness
    where it fails (or a point not evaluated), the margins; and that smallest eigenvalue."""
    allv = np.concatenate([r["min_eig"] for r in results.values()])
    conv = np.concatenate([r["converged"] for r in results.values()])
    lam_all = np.concatenate([r["lam"] for r in results.values()])
    n_bad = int(np.sum(~conv)) + (worst["not_converged"] if worst else 0)
    k = int(np.nanargmin(allv)) if np.any(conv) else None
    min_eig = float(allv[k]) if k is not None else float("nan")
    a4_pass = bool(k is not None and n_bad == 0 and min_eig > 0)
    dd_all = np.concatenate([r["dd_margin"] for r in results.values()])
    if a4_pass:
        witness = None
    elif k is not None and min_eig <= 0:
        witness = lam_all[k].tolist()          # a point where S is not positive definite
    elif np.any(~conv):
        witness = lam_all[int(np.flatnonzero(~conv)[0])].tolist()  # a point not evaluated
    else:
        witness = None
    a4 = {
        "passed": a4_pass, "min_eig": min_eig,
        "verdict": ("holds" if a4_pass else "fails" if (k is not None and min_eig <= 0)
                    else "not evaluated"),
        "witness_lambda": witness,
        "min_lambda": lam_all[k].tolist() if k is not None else None,
        "diag_dominance_margin": float(np.nanmin(dd_all)) if np.any(conv) else float("nan"),
        "points": int(np.sum(conv)), "not_converged": n_bad,
        "max_residual": float(np.nanmax(np.concatenate([r["residual"] for r in results.values()]))),
        "sets": {name: _set_summary(r) for name, r in results.items()},
        "box": [lambda_min, lambda_max], "worst_case_search": worst,
    }
    n_duty = sum(int(np.sum(~r["sol"].duty_ok & (r["residual"] <= tol))) for r in
                 results.values() if r["sol"].duty_ok is not None)
    if n_bad:
        a4["note"] = (f"{n_bad} point(s) where h(lambda) did not converge are not evaluated; the "
                      "assumption is not certified over the box")
        if n_duty:
            rest = n_bad - n_duty
            a4["note"] = (f"{n_bad} point(s) are not evaluated: at {n_duty} an averaged converter "
                          "would need a duty cycle beyond its limits (no quasi-steady state with "
                          "its output at the set-point)"
                          + (f", at {rest} h(lambda) did not converge" if rest else "")
                          + "; the assumption is not certified over the box")
    a4["duty_infeasible"] = n_duty
    return a4, min_eig


def _decide(a4: dict, proof: Proof) -> None:
    """Put the proof's answer into Assumption 4's verdict: a proof or a refutation decides
    ``passed``; undecided leaves the sampled verdict."""
    a4["proof"] = proof.to_dict()
    a4["decided"] = proof.verdict
    if proof.verdict == "proved":
        a4["passed"] = True
    elif proof.verdict == "refuted":
        a4["passed"] = False
        if a4["verdict"] != "fails":        # the samples had missed it
            a4["verdict"] = "fails"
            a4["witness_lambda"] = proof.witness["lambda"]
            a4["note"] = ("the proof mode found a counterexample the samples missed "
                          f"(min eigenvalue <= {proof.witness['min_eig_upper']:.3e})")
    a4["assumption2_over_the_box"] = (
        "sampled (consensus line, one-DG sweeps, equilibrium): the proof mode does not enclose "
        "the fast subsystem's slowest mode over the box")


def _assumption2(case: Case, model: Model, fs: FastSubsystem, line_sol: FastSolution,
                 tc: np.ndarray, threshold: float) -> dict:
    """Assumption 2 (time-scale separation): the fast subsystem's slowest time constant
    epsilon on the consensus line, the sweeps and the equilibrium against min(tau_p, tau_d)."""
    a2_bad = int(np.sum(~line_sol.converged))
    eps = float(np.nanmax(tc)) if np.any(line_sol.converged) else float("nan")
    eps_eq = float(tc[-1])
    paper = paper_time_constants(case, model)
    eps_paper = max(v for v in paper.values() if np.isfinite(v))
    c = case.controller
    d = fs.dgs
    slow = float(min(np.min(c.tau_p[d]), np.min(c.tau_d[d])))
    a2 = {"passed": bool(a2_bad == 0 and slow / eps >= threshold), "epsilon_s": eps,
          "ratio": slow / eps, "not_converged": a2_bad,
          "threshold": threshold, "min_tau_p_tau_d": slow,
          "epsilon_at_equilibrium_s": eps_eq, "ratio_at_equilibrium": slow / eps_eq,
          "epsilon_paper_estimate_s": eps_paper, "ratio_paper_estimate": slow / eps_paper,
          "paper_estimates_s": paper,
          "lambda_at_worst": (line_sol.lam[int(np.nanargmax(tc))].tolist()
                              if np.any(line_sol.converged) else None)}
    if a2_bad:
        a2["note"] = (f"{a2_bad} point(s) where h(lambda) did not converge are not evaluated: "
                      "epsilon is not certified over the lambda set")
    return a2


def _converter_statement(fs: FastSubsystem, results: dict, line_sol: FastSolution,
                         tc: np.ndarray, a2: dict, bounds: dict) -> dict | None:
    """What the certificate still says with averaged converters (None when every DG is
    zero-order): which assumptions the fast subsystem with inner loops meets, and how."""
    model = fs.model
    net = model.net
    cv = [int(i) for i in fs.dgs if net.converter.averaged[i]]
    if not cv:
        return None
    duty = np.concatenate([fs.duty(r["sol"]) for r in results.values() if "sol" in r]
                          + [fs.duty(line_sol)])
    fin = np.isfinite(duty)
    fs0 = FastSubsystem(Model(net.zero_order(), model.ctrl, model.op), start=None)
    tc0 = slowest_fast_time_constant(fs0, line_sol)
    eps0 = float(np.nanmax(tc0)) if np.any(np.isfinite(tc0)) else float("nan")
    bounds["rate_applies"] = False
    return {
        "averaged_dgs": [net.dgs[i] for i in cv],
        "assumption4": ("checked as for the zero-order model: at every quasi-steady state the "
                        "inner loops' integral action makes the converter output equal its "
                        "set-point (v_C = u), so h(lambda) and M(lambda) are unchanged; a point "
                        "where a converter would need a duty cycle beyond its limits has no such "
                        "state and counts as not evaluated"),
        "duty_range": ([float(np.min(duty[fin])), float(np.max(duty[fin]))] if fin.any()
                       else None),
        "assumption2": ("epsilon includes the converters' states (LC filter and inner loops); "
                        "the paper's estimates (L/R, C/G, tau) do not"),
        "epsilon_zero_order_s": eps0,
        "epsilon_s": a2["epsilon_s"],
        "slowdown": a2["epsilon_s"] / eps0 if eps0 > 0 else float("nan"),
        "theorem2": ("the boundary-layer rate bound 2 Upsilon_min(P_f) / Upsilon_max(Q_f) is "
                     "derived for the zero-order fast subsystem (its Lyapunov function has no "
                     "term for the inner loops): with averaged converters it is reported for the "
                     "zero-order model only and does not bound the rate"),
    }


def _set_summary(r: dict) -> dict:
    conv = r["converged"]
    if not conv.any():
        return {"points": int(conv.size), "not_converged": int(conv.size)}
    k = int(np.nanargmin(r["min_eig"]))
    return {"points": int(conv.size), "not_converged": int(np.sum(~conv)),
            "min_eig": float(r["min_eig"][k]), "at": r["lam"][k].tolist(),
            "max_eig_min": float(np.nanmax(r["min_eig"])),
            "diag_dominance_margin": float(np.nanmin(r["dd_margin"]))}


# --- as a study runs it (dcmg.analysis.protocol) ------------------------------------------------

class CertifyOptions(Options):
    lambda_min: float = default_of(certify, "lambda_min")
    lambda_max: float = default_of(certify, "lambda_max")
    points: int = Field(default_of(certify, "points"), ge=2)
    samples: int = Field(default_of(certify, "samples"), ge=0)
    search: bool = default_of(certify, "search")
    seed: int = Field(default_of(certify, "seed"), ge=0)
    prove: bool = default_of(certify, "prove")
    budget: float = Field(default_of(certify, "budget"), gt=0)


#: the scalar metrics of a certificate in a study: name -> (type, meaning)
METRICS: dict[str, tuple[str, str]] = {
    "passed": ("bool", "Assumptions 1, 2 and 4 hold"),
    "assumption1": ("bool", "Assumption 1 (connected communication) holds"),
    "assumption2": ("bool", "Assumption 2 (time-scale separation) holds"),
    "assumption4": ("str", "Assumption 4 verdict (sampled)"),
    "proof": ("str", "Assumption 4 decided over the box: proved, refuted, undecided, not "
              "applicable, or not run"),
    "min_eig": ("float", "smallest eigenvalue of the symmetric part of dM/dlambda"),
    "dd_margin": ("float", "smallest diagonal-dominance margin"),
    "epsilon_s": ("float", "time-scale separation epsilon [s]"),
    "rate": ("float", "Theorem 2 rate lower bound at the equilibrium [1/s]; NaN where not shown "
             "(the certificate does not hold, or the bound exceeds the slowest mode)"),
    "rate_at_equilibrium": ("float", "Theorem 2's fast-subsystem (boundary-layer) rate at the "
                            "equilibrium [1/s], shown or not; not a rate of the whole loop"),
    "slowest_mode_rate": ("float", "slowest decay rate of the full linearization [1/s]"),
}


def study_point(case: Case, o: CertifyOptions) -> dict:
    """One study point: the certificate's verdicts and margins as :data:`METRICS`."""
    c = certify(case, lambda_min=o.lambda_min, lambda_max=o.lambda_max, points=o.points,
                samples=o.samples, search=o.search, seed=o.seed, prove=o.prove, budget=o.budget)
    if not c.applicable:
        raise InputError(f"{case.source}: the certificate does not apply: {c.reason}")
    a4, b = c.assumption4, c.bounds
    return {"passed": c.passed, "assumption1": bool(c.assumption1["passed"]),
            "assumption2": bool(c.assumption2["passed"]), "assumption4": str(a4["verdict"]),
            "proof": str(a4.get("decided", "not run")),
            "min_eig": number(a4["min_eig"]), "dd_margin": number(a4["diag_dominance_margin"]),
            "epsilon_s": number(c.assumption2["epsilon_s"]),
            "rate": number(b["rate_bound"]["value"]),
            "rate_at_equilibrium": number((b.get("at_equilibrium") or {}).get("rate")),
            "slowest_mode_rate": number(b.get("slowest_mode_rate"))}


def study_check(o: CertifyOptions, case: Case) -> None:
    if not o.lambda_min < o.lambda_max:
        raise InputError(f"lambda_min = {o.lambda_min!r}: must be below lambda_max = "
                         f"{o.lambda_max!r}")


STUDY = StudyAnalysis("certify", 3, certify, "dcmg.certify", CertifyOptions, METRICS,
                      study_point, study_check)


@dataclass(eq=False)
class Certificate:
    """Result of :func:`dcmg.certify`: Assumptions 1, 2, 4 and the bounds of Theorem 2.

    ``results`` maps each lambda set (``consensus``, ``sweeps``, ``random``, ``worst_case``) to its
    points: ``lam`` (N, m), ``S`` (N, m, m) the symmetric part of dM/dlambda, ``min_eig``,
    ``dd_margin``, ``converged``, ``residual``.

    Examples
    --------
    >>> import dcmg
    >>> cert = dcmg.certify(dcmg.load_case("paper4", scheme="4"), points=11, samples=0, search=False)
    >>> cert.dgs, cert.lam_eq.shape
    (['DG1', 'DG2', 'DG3', 'DG4'], (4,))
    >>> cert.results["consensus"]["S"].shape            # 11 points, one m x m matrix each
    (11, 4, 4)
    >>> cert.passed == (cert.assumption1["passed"] and cert.assumption2["passed"]
    ...                 and cert.assumption4["passed"])
    True
    >>> sorted(p.name for p in cert.save("out/cert"))
    ['certificate.json', 'manifest.json', 'monotonicity.png', 'points.csv']
    """

    case: Case
    results: dict
    lam_eq: np.ndarray
    dgs: list
    assumption1: dict
    assumption2: dict
    assumption4: dict
    bounds: dict
    line_time_constants: np.ndarray
    line_s: np.ndarray
    #: with averaged converters: what the certificate still states (None when all zero-order)
    converter: dict | None = None
    #: the normal-operation equilibrium the certificate is evaluated around (an Equilibrium)
    equilibrium: object = None

    applicable = True

    @property
    def passed(self) -> bool:
        return bool(self.assumption1["passed"] and self.assumption2["passed"]
                    and self.assumption4["passed"])

    def to_dict(self) -> dict:
        a1 = {k: v for k, v in self.assumption1.items()}
        return {"case": self.case.name, "scheme": self.case.variant, "dgs": self.dgs,
                "lambda_equilibrium": self.lam_eq.tolist(),
                "assumption1": a1, "assumption2": self.assumption2,
                "assumption4": self.assumption4, "bounds": self.bounds, "passed": self.passed,
                "converter": self.converter}

    def to_frame(self):
        """One row per evaluated lambda point: set, lambda, smallest eigenvalue, margin, S entries."""
        import pandas as pd

        rows = []
        m = len(self.dgs)
        for name, r in self.results.items():
            df = pd.DataFrame(r["lam"], columns=[f"lambda[{d}]" for d in self.dgs])
            df.insert(0, "set", name)
            df["converged"] = r["converged"]
            df["residual"] = r["residual"]
            df["min_eig"] = r["min_eig"]
            df["dd_margin"] = r["dd_margin"]
            for i in range(m):
                for j in range(i, m):
                    df[f"S[{self.dgs[i]},{self.dgs[j]}]"] = r["S"][:, i, j]
            rows.append(df)
        return pd.concat(rows, ignore_index=True)

    def save(self, out: str | Path) -> list[Path]:
        """``certificate.json``, ``points.csv`` and ``monotonicity.png`` into ``out``."""
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``."""
        return [write_text(out / "certificate.json", to_json(self.to_dict())),
                write_frame(self.to_frame().set_index("set"), out / "points.csv"),
                *save_figures(self.plot(), out / "monotonicity.png")]

    def plot(self, ax=None):
        """Selected entries of dM/dlambda|sym on the consensus line (the Case Study 1 panel)."""
        from ..plotting import plot_certificate

        return plot_certificate(self, ax=ax)
