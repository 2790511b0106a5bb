"""Converter models per DG (docs/model.md, Converters): zero-order (the paper's) or an averaged buck
converter with an output LC filter and cascaded inner voltage and current PI loops.

Zero-order: the DG's converter produces its set-point ``u`` instantly; ``u`` drives the DG's RL
filter ``(R_G, L_G)``. Averaged buck: the converter's switch node averages to ``d V_dc`` (duty cycle
``d``), an ``L_f``-``C_f`` filter smooths it, and the capacitor voltage ``v_C`` drives the RL
connection ``(R_G, L_G)`` to the bus. Two cascaded PI loops make ``v_C`` track ``u``::

    L_f di_L/dt = clip(m) - R_f i_L - v_C          m = K_pc e_i + x_c + v_C   (duty d = clip(m) / V_dc)
    C_f dv_C/dt = i_L - I_G
    dx_v/dt = K_iv e_v                              e_v = u - v_C
    dx_c/dt = K_ic e_i + K_aw (clip(m) - m)         e_i = K_pv e_v + x_v + k_ff I_G - i_L
    L_G dI_G/dt = v_C - V_bus - R_G I_G

``e_i`` is the current loop's error ``i_ref - i_L``; the current reference carries a feed-forward
``k_ff I_G`` of the DG's output current (1 by default: a load step is taken over at the current
loop's speed instead of the voltage loop's). The gains follow from the loops' bandwidths
(:func:`gains`): the current loop's PI zero cancels the inductor's pole, so with the ``v_C``
feed-forward ``i_L / i_ref = w_i / (s + w_i)`` exactly
(``K_pc = w_i L_f``, ``K_ic = w_i R_f``); the voltage loop is designed for an ideal current loop as
``v_C / u = (2 zeta w_n s + w_n^2) / (s^2 + 2 zeta w_n s + w_n^2)`` (``K_pv = 2 zeta w_n C_f``,
``K_iv = w_n^2 C_f``) with ``w_n`` chosen so that its -3 dB bandwidth is ``2 pi f_v``.

Duty-cycle limits (optional): ``clip`` is a smooth saturation of ``m`` to ``[d_min, d_max] V_dc``,
the identity to within ``w exp(-distance / w)`` inside (``w = W_D V_dc``), with back-calculation
anti-windup on the current integrator (``K_aw = w_i``). At a steady state the loops' integral action
makes the converter transparent: ``v_C = u`` and ``i_L = I_G``, provided the duty cycle it needs,
``(R_f I_G + u) / V_dc``, is inside its limits (else no steady state exists). The integrators
follow: ``m* = clip^-1(R_f I_G + u)``, the current error ``e_i = -K_aw (clip(m*) - m*) / K_ic``
(zero without limits, and within ``w exp(-distance / w)`` of it inside them), ``x_v = (1 - k_ff)
I_G + e_i`` and ``x_c = m* - u - K_pc e_i``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba.extending import register_jitable

from . import numba_cache  # noqa: F401  (numba's cache directory is set before anything is compiled)

#: the converter models, the first being the default
MODELS = ("zero-order", "averaged")
#: width of the duty-cycle limits' smooth transition, as a fraction of V_dc
W_D = 0.002
#: states of an averaged converter, in the order of the state vector's converter blocks
STATES = ("i_L", "v_C", "x_v", "x_c")


@dataclass(frozen=True)
class ConverterParam:
    """One converter parameter (per DG): name, unit, default, bounds and what it is."""

    name: str
    unit: str
    default: float | None
    lo: float
    hi: float
    doc: str
    lo_open: bool = True

    def check(self, v: float) -> bool:
        return bool(np.isfinite(v) and (v > self.lo if self.lo_open else v >= self.lo)
                    and v <= self.hi)

    @property
    def bounds_text(self) -> str:
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"


#: the averaged converter's parameters (typical values for a 48 V, 10 A DG switched at 20 kHz;
#: docs/model.md, Converters)
PARAMS: dict[str, ConverterParam] = {p.name: p for p in (
    ConverterParam("V_dc", "V", 96.0, 0.0, 1e6, "input (DC-link) voltage of the buck converter"),
    ConverterParam("L_f", "H", 1.0e-3, 1e-12, 10.0, "filter inductance", lo_open=False),
    ConverterParam("R_f", "ohm", 0.05, 1e-9, 1e3, "filter inductor resistance", lo_open=False),
    ConverterParam("C_f", "F", 2.2e-3, 1e-12, 10.0, "filter capacitance", lo_open=False),
    ConverterParam("f_i", "Hz", 1000.0, 1e-3, 1e6, "current-loop bandwidth (-3 dB)",
                   lo_open=False),
    ConverterParam("f_v", "Hz", 100.0, 1e-3, 1e5, "voltage-loop bandwidth (-3 dB, ideal current "
                                                   "loop)", lo_open=False),
    ConverterParam("zeta_v", "", 0.7, 1e-3, 10.0, "voltage-loop damping ratio", lo_open=False),
    ConverterParam("k_ff", "", 1.0, 0.0, 1.0, "feed-forward of the output current into the current "
                                              "reference", lo_open=False),
    ConverterParam("d_min", "", None, 0.0, 1.0, "lowest duty cycle (none: no limit)",
                   lo_open=False),
    ConverterParam("d_max", "", None, 0.0, 1.0, "highest duty cycle (none: no limit)"),
)}


@dataclass(frozen=True)
class Converter:
    """The converter of every DG (arrays of length n_dg; ``averaged`` marks the averaged model).

    ``d_min``/``d_max`` are ``-inf``/``+inf`` where no limit is set."""

    averaged: np.ndarray
    V_dc: np.ndarray
    L_f: np.ndarray
    R_f: np.ndarray
    C_f: np.ndarray
    f_i: np.ndarray
    f_v: np.ndarray
    zeta_v: np.ndarray
    k_ff: np.ndarray
    d_min: np.ndarray
    d_max: np.ndarray

    @classmethod
    def zero_order(cls, n_dg: int) -> Converter:
        """Every DG zero-order (the paper's model), with the default parameters."""
        kw = {name: np.full(n_dg, p.default if p.default is not None else np.nan)
              for name, p in PARAMS.items()}
        kw["d_min"] = np.full(n_dg, -np.inf)
        kw["d_max"] = np.full(n_dg, np.inf)
        return cls(averaged=np.zeros(n_dg, bool), **kw)

    def replace(self, **kw) -> Converter:
        return replace(self, **kw)

    @property
    def idx(self) -> np.ndarray:
        """Indices of the DGs with the averaged model."""
        return np.flatnonzero(self.averaged)

    @property
    def limited(self) -> np.ndarray:
        """DGs with a duty-cycle limit."""
        return np.isfinite(self.d_min) | np.isfinite(self.d_max)

    def gains(self) -> dict[str, np.ndarray]:
        """The PI gains from the bandwidths (per DG; see the module docstring)."""
        w_i = 2 * np.pi * self.f_i
        z = self.zeta_v
        a = 1.0 + 2.0 * z * z
        w_n = 2 * np.pi * self.f_v / np.sqrt(a + np.sqrt(a * a + 1.0))
        return {"K_pc": w_i * self.L_f, "K_ic": w_i * self.R_f, "K_pv": 2 * z * w_n * self.C_f,
                "K_iv": w_n * w_n * self.C_f, "K_aw": w_i, "w_n": w_n}

    def clip_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Limits of the modulating voltage ``m`` [V] and the transition width [V]."""
        return self.d_min * self.V_dc, self.d_max * self.V_dc, W_D * self.V_dc

    def steady(self, I_G: np.ndarray, u: np.ndarray, idx: np.ndarray | None = None) -> dict:
        """Steady states ``(i_L, v_C, x_v, x_c)`` of the converters ``idx`` (default: the averaged
        ones) carrying ``I_G`` at set-point ``u`` (arrays over ``idx``, any leading axes), and
        ``duty`` with ``feasible`` (the duty cycle needed is inside the limits)."""
        idx = self.idx if idx is None else idx
        lo, hi, w = (a[idx] for a in self.clip_bounds())
        need = self.R_f[idx] * I_G + u
        m, ok = clip_inverse(need, lo, hi, w)
        g = {k: v[idx] for k, v in self.gains().items()}
        e_i = -g["K_aw"] * (need - m) / g["K_ic"]     # dx_c/dt = 0 with the clip's residual
        return {"i_L": I_G, "v_C": u, "x_v": (1.0 - self.k_ff[idx]) * I_G + e_i,
                "x_c": m - u - g["K_pc"] * e_i, "duty": need / self.V_dc[idx], "feasible": ok}


def problems(conv: Converter, dgs: tuple[str, ...] | list[str], V_n: float) -> str:
    """The first rule the averaged converters of ``conv`` break ("" when none): the voltage loop
    slower than the current loop, ``d_min < d_max``, and an input voltage above ``V_n`` (a buck
    converter steps down)."""
    for i in np.flatnonzero(conv.averaged):
        where = f" (DG {dgs[i]})"
        if not conv.f_v[i] < conv.f_i[i]:
            return (f"converter.f_v = {conv.f_v[i]:g} Hz{where}: the voltage loop must be slower "
                    f"than the current loop (f_i = {conv.f_i[i]:g} Hz)")
        if not conv.d_min[i] < conv.d_max[i]:
            return (f"converter.d_min = {conv.d_min[i]:g}{where}: must be below converter.d_max = "
                    f"{conv.d_max[i]:g}")
        if not conv.V_dc[i] > V_n:
            return (f"converter.V_dc = {conv.V_dc[i]:g} V{where}: a buck converter needs an input "
                    f"voltage above V_n = {V_n:g} V")
    return ""


def _softplus(z, w):
    return w * (np.maximum(z, 0.0) + np.log1p(np.exp(-np.abs(z))))


@register_jitable
def clip(m, lo, hi, w):
    """Smooth saturation of ``m`` to ``[lo, hi]`` (width ``w``): ``m - sp(m - hi) + sp(lo - m)``
    with ``sp(z) = w log(1 + exp(z / w))``; an infinite bound is no bound."""
    out = m
    if np.isfinite(hi):
        z = (m - hi) / w
        out -= w * (max(z, 0.0) + np.log1p(np.exp(-abs(z))))
    if np.isfinite(lo):
        z = (lo - m) / w
        out += w * (max(z, 0.0) + np.log1p(np.exp(-abs(z))))
    return out


@register_jitable
def d_clip(m, lo, hi, w):
    """``d clip / dm`` (in (0, 1])."""
    d = 1.0
    if np.isfinite(hi):
        d -= 0.5 * (1.0 + np.tanh(0.5 * (m - hi) / w))
    if np.isfinite(lo):
        d -= 0.5 * (1.0 + np.tanh(0.5 * (lo - m) / w))
    return d


def clip_vec(m, lo, hi, w):
    """:func:`clip` on arrays."""
    m = np.asarray(m, float)
    out = m.copy()
    with np.errstate(invalid="ignore"):
        up = np.where(np.isfinite(hi), _softplus((m - hi) / w, 1.0) * w, 0.0)
        dn = np.where(np.isfinite(lo), _softplus((lo - m) / w, 1.0) * w, 0.0)
    return out - np.nan_to_num(up) + np.nan_to_num(dn)


def clip_inverse(target, lo, hi, w, iters: int = 200):
    """``m`` with ``clip(m) = target`` and whether it exists: ``target`` strictly inside
    ``(lo, hi)`` (the smooth saturation never reaches its bounds). Bisection on a bracket that
    holds every preimage down to a distance of 1e-300 from a bound (``clip`` is increasing; in
    its flat tails Newton's method would overflow), to the last bit."""
    t = np.asarray(target, float)
    lo, hi = np.broadcast_to(lo, t.shape), np.broadcast_to(hi, t.shape)
    w = np.broadcast_to(w, t.shape)
    ok = (t > lo) & (t < hi)
    lim = (np.isfinite(lo) | np.isfinite(hi)) & ok
    m = np.where(ok, t, np.clip(t, np.where(np.isfinite(lo), lo, t), np.where(np.isfinite(hi), hi,
                                                                             t)))
    if not np.any(lim):
        return m, ok
    span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    a = np.where(lim, t - span - 1000.0 * w, 0.0)
    b = np.where(lim, t + span + 1000.0 * w, 0.0)
    lo_, hi_, w_, t_ = (np.where(lim, x, 0.0) for x in (lo, hi, w, t))
    lo_ = np.where(lim & np.isfinite(lo), lo, -np.inf)
    hi_ = np.where(lim & np.isfinite(hi), hi, np.inf)
    w_ = np.where(lim, w, 1.0)
    for _ in range(iters):
        mid = 0.5 * (a + b)
        below = clip_vec(mid, lo_, hi_, w_) < t_
        a = np.where(below, mid, a)
        b = np.where(below, b, mid)
        if np.all(b - a <= 4 * np.finfo(float).eps * np.maximum(1.0, np.abs(a))):
            break
    return np.where(lim, 0.5 * (a + b), m), ok
