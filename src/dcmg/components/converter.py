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

In the closed-loop model (:mod:`dcmg.model`) this module declares the converter's part:
:data:`STATES` (the state blocks the model lays out for the averaged DGs), :func:`terms` (the
linear equations as sparse triplets, with ``clip`` taken as the identity, and the packed
nonlinear terms), :func:`add_terms` and :func:`add_jacobian` (the nonlinear terms inside the
compiled kernels: the nested set-point's nonlinear part into the loops, and the duty-cycle
limits' ``clip(m) - m``), :meth:`Converter.steady` (the steady state) and :func:`duty_cycle`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba.extending import register_jitable

from .. import numba_cache  # noqa: F401  (numba's cache directory is set before anything is compiled)

#: the converter models, the first being the default
MODELS = ("zero-order", "averaged")
#: width of the duty-cycle limits' smooth transition, as a fraction of V_dc
W_D = 0.002
#: states of an averaged converter, in the order of the state vector's converter blocks
STATES = ("i_L", "v_C", "x_v", "x_c")
#: each state's absolute-tolerance group, by unit (``atol={"A": ..., "V": ...}``)
TOLERANCE_GROUPS = {"i_L": "A", "v_C": "V", "x_v": "A", "x_c": "V"}
#: each state's group in the global-stability probe's box (:data:`dcmg.analysis.DEFAULT_BOX`)
BOX_GROUPS = {"i_L": "I", "v_C": "V", "x_v": "x", "x_c": "x"}
#: the states forced to zero, and held, while the DG's breaker is open (its inductor current)
ZERO_WHEN_OUT = ("i_L",)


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


@dataclass
class Terms:
    """The averaged converters' part of a model (:func:`terms`).

    Attributes
    ----------
    A : list
        ``(rows, cols, vals)`` triplets of the linear equations.
    c : list
        ``(rows, vals)`` constants of their rows.
    Ci, Cf, Dptr, Di, Dc : np.ndarray
        The nonlinear terms packed for :func:`add_terms`: ``Ci`` (6 x n_cv, int) DG index, rows
        of x_v, i_L, x_c, nonlinear flag, limits flag; ``Cf`` (10 x n_cv) K_iv, K_pc K_pv / L_f,
        K_ic K_pv, K_pc K_pv, 1 / L_f, K_aw, the clip bounds and width, m0 (the constant of
        m); ``Dptr`` (n_cv + 1) delimits each converter's entries of ``m``'s gradient: ``Di``
        (5 x n_D, int) column, component of the set-point's nonlinear part it carries (-1 none,
        0 v, 1 lambda, 2 I_G) and the Jacobian positions of the x_v, i_L, x_c rows there (set by
        :meth:`place`), ``Dc`` (n_D) the linear coefficient.
    keys : np.ndarray
        Jacobian keys ``col * n + row`` of those positions (3 x n_D).
    """

    A: list
    c: list
    Ci: np.ndarray
    Cf: np.ndarray
    Dptr: np.ndarray
    Di: np.ndarray
    Dc: np.ndarray
    keys: np.ndarray

    @classmethod
    def none(cls) -> Terms:
        return cls([], [], np.zeros((6, 0), np.int64), np.zeros((10, 0)), np.zeros(1, np.int64),
                   np.zeros((5, 0), np.int64), np.zeros(0), np.zeros((3, 0), np.int64))

    def place(self, keys: np.ndarray) -> None:
        """Set the Jacobian positions in ``Di`` from the sorted keys of the whole pattern."""
        if self.Di.shape[1]:
            self.Di[2:] = np.searchsorted(keys, self.keys)

    @property
    def packed(self) -> tuple:
        """``(Ci, Cf, Dptr, Di, Dc)``, the kernels' arguments."""
        return self.Ci, self.Cf, self.Dptr, self.Di, self.Dc


def terms(conv: Converter, offsets: dict, n: int, dg_on: np.ndarray, inv_L: np.ndarray,
          nested: np.ndarray, U: list, u0: np.ndarray, set_point_offsets: tuple) -> Terms:
    """The averaged converters' equations in a model of ``n`` states (module docstring): the
    blocks :data:`STATES` at ``offsets``, ``dg_on`` and ``inv_L`` (``1 / L_G``, zero when out)
    per DG, ``nested`` the DGs whose set-point has a nonlinear part (the nested family's), the
    offsets of the per-DG blocks that part depends on (``set_point_offsets``, in the order of
    the rows of ``dNu`` in :func:`add_jacobian`), and the set-points' linear part
    ``u = U y + u0`` (triplets ``(dg_rows, cols, vals)``), which the loops track."""
    cv = conv.idx
    if not cv.size:
        return Terms.none()
    q = np.arange(cv.size)
    oI = offsets["I_G"]
    iL, vC, xv, xc = (offsets[b] + q for b in STATES)
    on = dg_on[cv].astype(float)
    g = {k: v[cv] for k, v in conv.gains().items()}
    Kpc, Kic, Kpv, Kiv, Kaw = g["K_pc"], g["K_ic"], g["K_pv"], g["K_iv"], g["K_aw"]
    gm = Kpc * Kpv
    iLf, iCf = on / conv.L_f[cv], on / conv.C_f[cv]
    Rf, kff = conv.R_f[cv], conv.k_ff[cv]
    A = [
        (oI + cv, vC, inv_L[cv]),                      # L_G dI_G: +v_C
        (vC, iL, iCf), (vC, oI + cv, -iCf),            # C_f dv_C: i_L - I_G
        (xv, vC, -on * Kiv),                           # dx_v: K_iv (u - v_C)
        # L_f di_L: m - R_f i_L - v_C,  m = K_pc e_i + x_c + v_C with e_i as below
        (iL, vC, -iLf * gm), (iL, xv, iLf * Kpc), (iL, iL, -iLf * (Kpc + Rf)), (iL, xc, iLf),
        (xc, vC, -on * Kic * Kpv), (xc, xv, on * Kic), (xc, iL, -on * Kic),  # dx_c: K_ic e_i
        (iL, oI + cv, iLf * Kpc * kff), (xc, oI + cv, on * Kic * kff),    # + k_ff I_G in e_i
    ]
    # m's linear part without u (the kernels need m itself when the duty cycle is limited)
    mc = [(q, vC, 1.0 - gm), (q, xv, Kpc), (q, iL, -Kpc), (q, xc, np.ones(cv.size)),
          (q, oI + cv, Kpc * kff)]
    pos = np.full(dg_on.size, -1)
    pos[cv] = q
    for r, col, v in U:                                # u's linear part, into the loops
        v = np.broadcast_to(v, r.shape)
        sel = pos[r] >= 0
        if not sel.any():
            continue
        k, cl, vv = pos[r[sel]], col[sel], v[sel]
        A += [(xv[k], cl, on[k] * Kiv[k] * vv), (iL[k], cl, iLf[k] * gm[k] * vv),
              (xc[k], cl, on[k] * Kic[k] * Kpv[k] * vv)]
        mc.append((k, cl, gm[k] * vv))
    u0c = u0[cv]
    c = [(xv, on * Kiv * u0c), (iL, iLf * gm * u0c), (xc, on * Kic * Kpv * u0c)]
    # nonlinear parts: the nested family's set-point (when its controller runs) and the clip
    nested = nested[cv]
    limited = conv.limited[cv]
    nl = (nested | limited) & (on > 0)
    rows_c = [np.asarray(t[0]) for t in mc]
    cols_c = [np.asarray(t[1]) for t in mc]
    coef_c = [np.broadcast_to(t[2], np.shape(t[0])) for t in mc]
    comp_c = [np.full(np.size(t[0]), -1) for t in mc]
    for comp, base in enumerate(set_point_offsets):
        kk = q[nested]
        rows_c.append(kk)
        cols_c.append(base + cv[kk])
        coef_c.append(np.zeros(kk.size))
        comp_c.append(np.full(kk.size, comp))
    R = np.concatenate(rows_c)
    Cc = np.concatenate(cols_c).astype(np.int64)
    V = np.concatenate(coef_c).astype(float)
    Q = np.concatenate(comp_c)
    keep = nl[R]
    R, Cc, V, Q = R[keep], Cc[keep], V[keep], Q[keep]
    key = R.astype(np.int64) * n + Cc
    uk, inv = np.unique(key, return_inverse=True)
    coef = np.zeros(uk.size)
    np.add.at(coef, inv, V)
    comp = np.full(uk.size, -1)
    np.maximum.at(comp, inv, Q)
    Rk, Ck = uk // n, uk % n
    Dptr = np.searchsorted(Rk, np.arange(cv.size + 1)).astype(np.int64)
    keys = np.vstack([Ck * n + xv[Rk], Ck * n + iL[Rk], Ck * n + xc[Rk]])
    Di = np.vstack([Ck, comp, np.zeros((3, Ck.size), np.int64)]).astype(np.int64)
    lo, hi, w = (a[cv] for a in conv.clip_bounds())
    m0 = gm * u0c
    Ci = np.ascontiguousarray(np.vstack([cv, xv, iL, xc, nl, limited & (on > 0)]), dtype=np.int64)
    Cf = np.ascontiguousarray(np.vstack([on * Kiv, iLf * gm, on * Kic * Kpv, gm, iLf, on * Kaw,
                                         lo, hi, w, m0]), dtype=float)
    return Terms(A, c, Ci, Cf, Dptr, Di, coef, keys)


@register_jitable(inline="always")
def add_terms(f, y, unl, Ci, Cf, Dptr, Di, Dc):
    """Add the averaged converters' nonlinear terms to the right-hand side ``f`` at ``y``: the
    set-points' nonlinear part ``unl`` (per DG) into the loops, and with duty-cycle limits
    ``clip(m) - m`` into the inductor and current-integrator rows (arrays of :class:`Terms`)."""
    for q in range(Ci.shape[1]):
        if Ci[4, q] == 0:
            continue
        Nu = unl[Ci[0, q]]
        f[Ci[1, q]] += Cf[0, q] * Nu
        f[Ci[2, q]] += Cf[1, q] * Nu
        f[Ci[3, q]] += Cf[2, q] * Nu
        if Ci[5, q] != 0:
            m = Cf[9, q] + Cf[3, q] * Nu
            for k in range(Dptr[q], Dptr[q + 1]):
                m += Dc[k] * y[Di[0, k]]
            ex = clip(m, Cf[6, q], Cf[7, q], Cf[8, q]) - m
            f[Ci[2, q]] += Cf[4, q] * ex
            f[Ci[3, q]] += Cf[5, q] * ex


@register_jitable(inline="always")
def add_jacobian(data, y, unl, dNu, Ci, Cf, Dptr, Di, Dc):
    """Add the derivatives of :func:`add_terms` to the Jacobian's data (``dNu``: the set-points'
    nonlinear part's derivatives in ``v``, ``lambda``, ``I_G`` per DG)."""
    for q in range(Ci.shape[1]):
        if Ci[4, q] == 0:
            continue
        i = Ci[0, q]
        dc = 0.0                              # d clip / dm - 1
        if Ci[5, q] != 0:
            m = Cf[9, q] + Cf[3, q] * unl[i]
            for k in range(Dptr[q], Dptr[q + 1]):
                m += Dc[k] * y[Di[0, k]]
            dc = d_clip(m, Cf[6, q], Cf[7, q], Cf[8, q]) - 1.0
        for k in range(Dptr[q], Dptr[q + 1]):
            dN = dNu[Di[1, k], i] if Di[1, k] >= 0 else 0.0
            dm = Dc[k] + Cf[3, q] * dN
            data[Di[2, k]] += Cf[0, q] * dN
            data[Di[3, k]] += Cf[1, q] * dN + Cf[4, q] * dc * dm
            data[Di[4, k]] += Cf[2, q] * dN + Cf[5, q] * dc * dm


def duty_cycle(conv: Converter, states: dict, I_G, u) -> np.ndarray:
    """Duty cycles of the averaged converters (arrays over ``conv.idx``, any leading axes) at
    their ``states`` (:data:`STATES` -> values), output currents ``I_G`` and set-points ``u``."""
    cv = conv.idx
    v_C, x_v, i_L, x_c = (states[b] for b in ("v_C", "x_v", "i_L", "x_c"))
    g = {k: v[cv] for k, v in conv.gains().items()}
    e_i = g["K_pv"] * (u - v_C) + x_v + conv.k_ff[cv] * I_G - i_L
    m = g["K_pc"] * e_i + x_c + v_C
    lo, hi, w = (a[cv] for a in conv.clip_bounds())
    return clip_vec(m, lo, hi, w) / conv.V_dc[cv]


def output_voltage(states: dict):
    """The averaged converters' output voltage [V] (the filter capacitor's) at their ``states``
    (:data:`STATES` -> values)."""
    return states["v_C"]


def scales(conv: Converter, I_rated: np.ndarray, V_n: float) -> dict[str, np.ndarray]:
    """The natural scale of each state of the averaged converters [SI units]: the inductor
    current its DG's rating ``I_rated`` (over ``conv.idx``), the capacitor voltage ``V_n``, the
    loop integrators 1 (the global-stability probe draws and measures on these)."""
    n = conv.idx.size
    return {"i_L": np.asarray(I_rated, float), "v_C": np.full(n, float(V_n)),
            "x_v": np.ones(n), "x_c": np.ones(n)}


def solve_scales(conv: Converter, I_rated: np.ndarray,
                 V_n: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per state, the ``(row, column)`` scales of the steady-state solve (p.u. of volts and
    amperes; ``I_rated`` over ``conv.idx``): rows turn a derivative into a p.u. residual, columns
    are the p.u. bases."""
    cv = conv.idx
    g = {k: v[cv] for k, v in conv.gains().items()}
    Ir = np.asarray(I_rated, float)
    return {"i_L": (conv.L_f[cv] / V_n, Ir), "v_C": (conv.C_f[cv] / Ir, V_n),
            "x_v": (1.0 / (g["K_iv"] * V_n), Ir), "x_c": (1.0 / (g["K_ic"] * Ir), V_n)}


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
