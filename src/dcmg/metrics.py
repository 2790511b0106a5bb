"""Performance metrics of the paper's two control objectives (pure functions on arrays)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "average_voltage", "band_report", "consensus_spread", "saturated", "settling_time",
    "sharing_spread", "voltage_containment",
]


def sharing_spread(I_G: np.ndarray, I_rated: np.ndarray, on: np.ndarray) -> float:
    """Proportional current sharing spread ``max_i(I_i / I_rated,i) - min_i(...)`` over connected DGs."""
    on = np.asarray(on, bool)
    if not on.any():
        return float("nan")
    r = np.asarray(I_G)[..., on] / I_rated[on]
    return float(np.max(r) - np.min(r))


def consensus_spread(x: np.ndarray, on: np.ndarray) -> float:
    """``max - min`` of a consensus state over the connected DGs."""
    on = np.asarray(on, bool)
    if not on.any():
        return float("nan")
    xs = np.asarray(x)[..., on]
    return float(np.max(xs) - np.min(xs))


def voltage_containment(u: np.ndarray, on: np.ndarray, V_min: float, V_max: float
                        ) -> tuple[bool, float, float]:
    """Whether every connected DG voltage lies in ``[V_min, V_max]`` at every sample.

    ``u`` is (T, n_dg), ``on`` the matching (T, n_dg) connection mask. Returns
    ``(contained, u_min, u_max)`` over connected samples.
    """
    on = np.asarray(on, bool)
    if not on.any():
        return True, float("nan"), float("nan")
    vals = np.asarray(u)[on]
    lo, hi = float(vals.min()), float(vals.max())
    return bool(lo >= V_min and hi <= V_max), lo, hi


def saturated(v: np.ndarray, v_pos: float, v_neg: float) -> np.ndarray:
    """Saturated DGs: their anti-windup leakage is active, ``v`` beyond a knee (``v > v_pos`` or
    ``v < v_neg``). The one definition of "saturated" in dcmg (docs/model.md, Saturation); with
    ``D1 = D`` and ``D2 = 0`` it is the DG voltage within ``v_tol`` of a band edge."""
    v = np.asarray(v)
    return (v > v_pos) | (v < v_neg)


def band_report(t: np.ndarray, V: np.ndarray, on: np.ndarray, lo: float, hi: float) -> dict:
    """Per column of ``V`` (T, n): min and max over the samples where ``on``, and the time spent
    outside ``[lo, hi]`` (each sample stands for the interval to the next one)."""
    on = np.asarray(on, bool)
    dt = np.diff(t, append=t[-1]) if t.size else np.zeros(0)
    outside = on & ((V < lo) | (V > hi))
    with np.errstate(all="ignore"):
        vmin = np.nanmin(np.where(on, V, np.inf), axis=0)
        vmax = np.nanmax(np.where(on, V, -np.inf), axis=0)
    vmin = np.where(np.isfinite(vmin), vmin, np.nan)
    vmax = np.where(np.isfinite(vmax), vmax, np.nan)
    return {"min": vmin, "max": vmax, "time_outside": (outside * dt[:, None]).sum(axis=0),
            "within": bool(not outside.any())}


def settling_time(t: np.ndarray, X: np.ndarray, on: np.ndarray, tol: np.ndarray | float,
                  tail: float = 0.1) -> float:
    """Time from ``t[0]`` until every connected column of ``X`` (T, n) stays within ``tol`` of its
    final value; NaN when the last excursion lies in the final ``tail`` fraction of the span (the
    signal has not settled by the end, or is still drifting), 0 when it never leaves the band."""
    on = np.asarray(on, bool)
    if t.size < 2 or not on.any():
        return float("nan")
    dev = np.abs(X[:, on] - X[-1, on]) > np.broadcast_to(tol, X.shape[1:])[on]
    out = np.flatnonzero(dev.any(axis=1))
    if not out.size:
        return 0.0
    k = int(out[-1])
    span = t[-1] - t[0]
    if t[k] > t[-1] - tail * span:
        return float("nan")
    return float(t[k + 1] - t[0])


def average_voltage(V_dg: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Mean over the connected DGs of their bus voltages, per sample (the quantity average-voltage
    regulation drives to its set-point); ``V_dg`` (T, n_dg), ``on`` (T, n_dg)."""
    on = np.asarray(on, bool)
    n = on.sum(axis=-1)
    with np.errstate(invalid="ignore"):
        return np.where(n > 0, np.sum(np.where(on, V_dg, 0.0), axis=-1) / np.maximum(n, 1), np.nan)
