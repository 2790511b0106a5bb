"""Measurements on dcmg's results for the paper's claims (pure functions of result objects).

Each function returns numbers; the rules of :mod:`dcmg.paper.claims` turn them into verdicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import Trajectory


@dataclass
class WindowStats:
    """One event window of a trajectory: what the paper's statements about it need."""

    start: float
    end: float
    label: str                 # the events that opened it
    control_on: bool
    connected: list[str]
    error_end: float           # max_i |Lambda_i I_i - sigma(lambda_i)| at the window's end [p.u.]
    sharing_end: float         # max - min of I_i / I_rated,i at the window's end [p.u.]
    lambda_mean_end: float     # mean lambda over the connected DGs at the window's end
    lambda_spread_end: float
    saturated: list[str]       # DGs saturated (leakage active: v beyond a knee; with D2 = 0 the
    #                            voltage within v_tol of a band edge) somewhere in the window
    carried: list[str]         # ... already at the window's start (carried over from before)
    onset: float               # time after the start at which a DG not saturated at the start
    #                            first saturates (interpolated) [s]; nan if none does
    onset_dgs: list[str]       # the DGs that newly saturate in the window
    leak_end: list[str]        # DGs saturated at the end (Trajectory.summary's saturated_end)
    dg_off: np.ndarray         # the window's switch states
    load_off: np.ndarray


def saturation_margin(traj: Trajectory) -> np.ndarray:
    """(T, n_dg): distance of each connected nested-family DG's ``v`` from its nearer leakage
    knee (``v_pos - v`` or ``v - v_neg``); at or below zero = saturated, the definition of
    :func:`dcmg.metrics.saturated` (+inf for disconnected DGs and other controllers)."""
    c = traj.case.controller
    v = traj.block("v")
    m = np.minimum(c.v_pos - v, v - c.v_neg)
    return np.where(traj.dg_on & c.nested_family, m, np.inf)


def saturation_level_mask(traj: Trajectory) -> np.ndarray:
    """(T, n_dg): the DGs saturated at each output time (:attr:`Trajectory.saturated`)."""
    return traj.saturated


def _onset(t: np.ndarray, m: np.ndarray) -> float:
    """First time ``m`` reaches zero, linearly interpolated between samples (``m[0] > 0``)."""
    k = np.flatnonzero(m <= 0.0)
    if not k.size:
        return float("nan")
    k = int(k[0])
    m0, m1 = m[k - 1], m[k]
    return float(t[k - 1] + (t[k] - t[k - 1]) * m0 / (m0 - m1)) if np.isfinite(m0) else float(t[k])


def window_stats(traj: Trajectory) -> list[WindowStats]:
    """Per event window: end-of-window errors and sharing, lambda, and saturation inside it."""
    s = traj.summary()
    margin = saturation_margin(traj)
    lay, net = traj.layout, traj.case.network
    out = []
    for k, (w, ws, ye) in enumerate(zip(traj.windows, s["windows"], traj.window_end_states,
                                        strict=True)):
        sel = np.flatnonzero(traj.window_index == k)
        on = w.op.dg_on
        mw, tw = margin[sel], traj.t[sel]
        at = mw <= 0.0
        carried = at[0] if sel.size else np.zeros(net.n_dg, bool)
        onsets = np.array([_onset(tw, mw[:, i]) if not carried[i] else np.nan
                           for i in range(net.n_dg)])
        new = np.isfinite(onsets)
        lam = ye[lay.lam][on]
        out.append(WindowStats(
            start=w.start, end=w.end,
            label="; ".join(ws["events"]) or "start of the run",
            control_on=bool(w.op.control_on), connected=ws["connected_dgs"],
            error_end=float(ws["max_abs_integration_error_end"]),
            sharing_end=float(ws["sharing_spread_end"]),
            lambda_mean_end=float(np.mean(lam)) if lam.size else float("nan"),
            lambda_spread_end=float(ws["lambda_spread_end"]),
            saturated=[net.dgs[i] for i in np.flatnonzero(at.any(axis=0))],
            carried=[net.dgs[i] for i in np.flatnonzero(carried)],
            onset=float(np.nanmin(onsets) - w.start) if new.any() else float("nan"),
            onset_dgs=[net.dgs[i] for i in np.flatnonzero(new)],
            leak_end=list(ws["saturated_end"]),
            dg_off=w.op.dg_off.copy(), load_off=w.op.load_off.copy()))
    return out


def window_starting(stats: list[WindowStats], t: float) -> WindowStats | None:
    """The window that starts at ``t`` (an event time), or None."""
    return next((w for w in stats if abs(w.start - t) < 1e-9), None)


@dataclass
class Peak:
    """The current transient after an event, over the connected DGs."""

    deviation: float    # largest |I_G(t) - I_G(t_event^-)| in the span [A] (the step included)
    overshoot: float    # largest excursion beyond the level the current settles to (its value
    #                     at t_event + span), in the direction of the step [A]: the peak
    dg: int             # the DG of that largest overshoot in amperes
    time: float         # when it occurs after the event [s]
    error_peak: float   # largest |Lambda I_G - sigma(lambda)| in the span [p.u.]
    overshoot_pu: float  # largest overshoot per unit of its own DG's rating (over the DGs)
    dg_pu: int          # the DG of that largest per-unit overshoot (not always ``dg``)
    overshoot_pu_A: float  # that DG's overshoot [A]


def peak_after(traj: Trajectory, t_event: float, span: float = 2.0) -> Peak:
    """The current peak an event causes (see :class:`Peak`)."""
    t = traj.t
    before = np.flatnonzero(t < t_event)
    sel = np.flatnonzero((t >= t_event) & (t <= t_event + span))
    nan = float("nan")
    if not before.size or not sel.size:
        return Peak(nan, nan, -1, nan, nan, nan, -1, nan)
    on = traj.dg_on[sel]
    I = traj.I_G[sel]
    I0, I1 = traj.I_G[before[-1]], I[-1]
    dev = np.where(on, np.abs(I - I0), 0.0)
    step = I1 - I0
    small = np.abs(step) <= 1e-6 * np.maximum(np.abs(I1), 1.0)
    beyond = np.where(small, np.abs(I - I1), (I - I1) * np.sign(step))   # past the new level
    over = np.where(on, np.maximum(beyond, 0.0), 0.0)
    k, i = np.unravel_index(int(np.argmax(over)), over.shape)
    err = np.where(on, np.abs(traj.integration_error[sel]), 0.0)
    per_dg = over.max(axis=0)                       # each DG's overshoot [A]
    pu = per_dg / traj.case.network.I_rated
    j = int(np.argmax(pu))
    return Peak(float(dev.max()), float(over.max()), int(i), float(t[sel][k] - t_event),
                float(err.max()), float(pu[j]), j, float(per_dg[j]))


def common_mode_time_constant(case) -> float:
    """The integrators' common mode through the load, ``tau sum(I_rated) / (K_v sum(G))`` [s]:
    all v up by dv raise every u by about dv, the load current by sum(G) dv and, shared in
    proportion, every Lambda I_G by sum(G) dv / sum(I_rated). An estimate, set beside the
    measured epsilon (it neglects the constant-current loads and the line losses)."""
    net, c = case.network, case.controller
    G = float(np.sum(net.G_load))
    if G <= 0:
        return float("nan")
    return float(np.mean(c.tau) * net.I_rated.sum() / (np.mean(c.K_v) * G))


def line_entries(S: np.ndarray) -> dict:
    """Per point of a lambda set: smallest and largest diagonal entry, largest |off-diagonal|
    and the diagonal-dominance margin of ``S`` (N, m, m)."""
    m = S.shape[1]
    diag = np.diagonal(S, axis1=1, axis2=2)
    off = np.abs(S.copy())
    off[:, np.arange(m), np.arange(m)] = 0.0
    return {"diag_min": diag.min(axis=1), "diag_max": diag.max(axis=1), "diag_mean": diag.mean(axis=1),
            "off_max": off.max(axis=(1, 2)) if m > 1 else np.zeros(S.shape[0]),
            "dd_margin": np.min(diag - off.sum(axis=2), axis=1)}


def track_eigenvalues(eigs: np.ndarray) -> np.ndarray:
    """Order the eigenvalues of each sweep point so that column j follows one eigenvalue: each
    point is matched to the previous one by the assignment of least total distance
    (``scipy.optimize.linear_sum_assignment``)."""
    from scipy.optimize import linear_sum_assignment

    e = np.asarray(eigs)
    out = e.copy()
    for k in range(1, e.shape[0]):
        _, col = linear_sum_assignment(np.abs(out[k - 1][:, None] - e[k][None, :]))
        out[k] = e[k][col]
    return out


def eigen_spread(eigs: np.ndarray) -> tuple[float, float]:
    """Largest change of one eigenvalue over a sweep (eigenvalues tracked from point to point):
    absolute [1/s] and relative to its magnitude at the first point."""
    e = track_eigenvalues(eigs)
    ptp = np.abs(e - e[:1]).max(axis=0)
    rel = ptp / np.maximum(np.abs(e[0]), 1e-300)
    return float(ptp.max()), float(rel.max())
