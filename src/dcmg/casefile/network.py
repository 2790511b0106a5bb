"""The validated tables built into the grid: buses, lines, DGs and loads in SI units, the averaged
converters and the communication links."""

from __future__ import annotations

import numpy as np

from ..components.converter import MODELS as CONVERTER_MODELS
from ..components.converter import PARAMS as CONVERTER_PARAMS
from ..components.converter import Converter
from ..components.converter import problems as converter_problems
from ..components.links import LINK_FIELDS, LinkModel
from ..components.links import problems as link_problems
from ..components.loads import V_P_DEFAULT
from ..controllers.params import Band, resolve_symbolic
from ..errors import InputError
from ..model.network import Network
from .schema import CaseIn, CommIn, PerUnit, RLIn


def resolve(value, band: Band, source: str, path: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{source}: {path} = {value!r}: must be a number")
    if isinstance(value, int | float):
        return float(value)
    v = resolve_symbolic(str(value), band) if band is not None else None
    if v is None:
        raise InputError(
            f"{source}: {path} = {value!r}: must be a number or '<factor> <symbol>' with symbol "
            "one of V*, V_max, V_min, V_n, D"
        )
    return v


def per_dg(value, n: int, symbols: Band | None, source: str, path: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != n:
            raise InputError(
                f"{source}: {path} = {value!r}: a per-DG list needs {n} entries, got {len(value)}"
            )
        arr = np.array([resolve(v, symbols, source, f"{path}[{i}]") for i, v in enumerate(value)])
    else:
        arr = np.full(n, resolve(value, symbols, source, path))
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{source}: {path} = {value!r}: must be finite")
    return arr


def require(ok, source, path, value, rule):
    if not np.all(ok):
        raise InputError(f"{source}: {path} = {value!r}: {rule}")


def rl_of(item: RLIn, base: PerUnit, source: str, where: str) -> tuple[float, float]:
    out = []
    for q in ("R", "L"):
        si, pu = getattr(item, q), getattr(item, f"{q}_pu")
        if (si is None) == (pu is None):
            raise InputError(f"{source}: {where}: give exactly one of {q} (SI) or {q}_pu")
        if pu is not None:
            b = getattr(base, q)
            if b is None:
                raise InputError(
                    f"{source}: {where}.{q}_pu = {pu!r}: needs a base per_unit.{q} in [per_unit]"
                )
            out.append(pu * b)
        else:
            out.append(si)
    return out[0], out[1]


def _names(items, kind, source):
    names = [it.name for it in items]
    seen = set()
    for n in names:
        if n in seen:
            raise InputError(f"{source}: {kind}[{n}].name = {n!r}: names must be unique")
        seen.add(n)
    return names


def build_network(c: CaseIn, source: str) -> Network:
    buses = _names(c.bus, "bus", source)
    bidx = {n: i for i, n in enumerate(buses)}

    def bus_of(name, where):
        if name not in bidx:
            raise InputError(f"{source}: {where} = {name!r}: no such bus (known: "
                             f"{', '.join(buses)})")
        return bidx[name]

    lines = _names(c.line, "line", source)
    lf, lt, R_E, L_E = [], [], [], []
    for ln in c.line:
        a = bus_of(ln.from_, f"line[{ln.name}].from")
        b = bus_of(ln.to, f"line[{ln.name}].to")
        if a == b:
            raise InputError(f"{source}: line[{ln.name}].to = {ln.to!r}: a line needs two buses")
        r, l = rl_of(ln, c.per_unit, source, f"line[{ln.name}]")
        lf.append(a), lt.append(b), R_E.append(r), L_E.append(l)
    dgs = _names(c.dg, "dg", source)
    if not dgs:
        raise InputError(f"{source}: dg: at least one DG is required")
    dbus, R_G, L_G, Ir = [], [], [], []
    for d in c.dg:
        dbus.append(bus_of(d.bus, f"dg[{d.name}].bus"))
        r, l = rl_of(d, c.per_unit, source, f"dg[{d.name}]")
        R_G.append(r), L_G.append(l), Ir.append(d.I_rated * c.scale.I_rated)
    loads = _names(c.load, "load", source)
    lb = [bus_of(ld.bus, f"load[{ld.name}].bus") for ld in c.load]
    G = [ld.G * c.scale.G for ld in c.load]
    Ic = [ld.I_cte * c.scale.I_cte for ld in c.load]
    Pc = [ld.P * c.scale.P for ld in c.load]
    VP = [V_P_DEFAULT * c.case.V_n if ld.V_P is None else ld.V_P for ld in c.load]
    for ld, v in zip(c.load, VP, strict=True):
        if not v < c.case.V_n:
            raise InputError(f"{source}: load[{ld.name}].V_P = {v!r}: the constant-power threshold "
                             f"must be below case.V_n = {c.case.V_n:g} V")
    links, weights = _build_links(c.communication, dgs, source)
    f = np.array
    conv = _build_converter(c, dgs, source)
    lm = _build_link_model(c.communication, dgs, links, source)
    return Network(
        V_n=c.case.V_n, buses=tuple(buses), C=f([b.C for b in c.bus], float),
        lines=tuple(lines), line_from=f(lf, int), line_to=f(lt, int),
        R_line=f(R_E, float), L_line=f(L_E, float),
        dgs=tuple(dgs), dg_bus=f(dbus, int), R_dg=f(R_G, float), L_dg=f(L_G, float),
        I_rated=f(Ir, float), loads=tuple(loads), load_bus=f(lb, int),
        G_load=f(G, float), I_load=f(Ic, float), P_load=f(Pc, float), V_P_load=f(VP, float),
        links=f(links, int).reshape(-1, 2), link_weight=f(weights, float), converter=conv,
        link_model=lm,
    )


def _build_link_model(comm: CommIn, dgs: list[str], links: list, source: str) -> LinkModel:
    """``[communication]`` period, jitter, delay, loss, seed and the per-link overrides."""
    n = len(links)
    names = [f"{dgs[a]}-{dgs[b]}" for a, b in links]
    vals = {f: np.full(n, float(getattr(comm, f))) for f in LINK_FIELDS}
    given: dict[tuple[int, str], str] = {}        # (link, field) -> the key that set it
    for key, ov in comm.link.items():
        ab = key.split("-")
        k = next((q for q, (a, b) in enumerate(links) if len(ab) == 2
                  and {dgs[a], dgs[b]} == set(ab)), None)
        if k is None:
            raise InputError(f"{source}: communication.link.{key}: no such link (known: "
                             f"{', '.join(names) or 'none'})")
        for f in LINK_FIELDS:
            v = getattr(ov, f)
            if v is not None:
                if (k, f) in given:        # both orders of one link: which one counts is unsaid
                    raise InputError(f"{source}: communication.link.{key}.{f}: the link "
                                     f"{names[k]} is given twice (also as "
                                     f"communication.link.{given[k, f]}): give it once")
                given[k, f] = key
                vals[f][k] = float(v)
    for k in range(n):
        why = link_problems(*(vals[f][k] for f in LINK_FIELDS))
        if why:
            raise InputError(f"{source}: communication (link {names[k]}): {why}")
    lm = LinkModel(**vals, seed=int(comm.seed))
    return lm.replace(copies=bool(n and not lm.ideal_links.all()))


def _build_converter(c: CaseIn, dgs: list[str], source: str) -> Converter:
    """``[converter]``: the model per DG and its parameters (bounds and the loops' rules)."""
    ci, n = c.converter, len(dgs)
    models = names_per_dg(ci.model, n, CONVERTER_MODELS, "converter.model", "converter model",
                           source)
    vals = {}
    for name, p in CONVERTER_PARAMS.items():
        raw, path = getattr(ci, name), f"converter.{name}"
        if raw is None:
            vals[name] = np.full(n, -np.inf if name == "d_min" else np.inf)
            continue
        arr = per_dg(raw, n, None, source, path)
        ok = np.array([p.check(x) for x in arr])
        bad = raw if not isinstance(raw, list) else raw[int(np.argmin(ok))]
        require(ok, source, path, bad, f"must be in {p.bounds_text} {p.unit}".rstrip())
        vals[name] = arr
    conv = Converter(averaged=np.array([m == "averaged" for m in models]), **vals)
    why = converter_problems(conv, dgs, c.case.V_n)
    if why:
        raise InputError(f"{source}: {why}")
    return conv


def _build_links(comm: CommIn, dgs: list[str], source: str):
    didx = {n: i for i, n in enumerate(dgs)}
    if comm.links is None and comm.adjacency is None:
        return [], []      # no communication (checked against the controllers by the caller)
    if (comm.links is None) == (comm.adjacency is None):
        raise InputError(f"{source}: communication: give exactly one of links or adjacency")
    pairs: dict[tuple[int, int], float] = {}
    if comm.adjacency is not None:
        A = np.array(comm.adjacency, float)
        if A.shape != (len(dgs), len(dgs)):
            raise InputError(f"{source}: communication.adjacency: must be {len(dgs)} x "
                             f"{len(dgs)} (one row per DG), got shape {A.shape}")
        if not np.allclose(A, A.T, rtol=1e-12, atol=0):
            i, j = np.argwhere(~np.isclose(A, A.T, rtol=1e-12, atol=0))[0]
            raise InputError(
                f"{source}: communication.adjacency[{i}][{j}] = {float(A[i, j])!r}: the "
                f"communication graph must be undirected (a_ij = a_ji, but a_ji = {float(A[j, i])!r};"
                " Assumption 1)")
        if np.any(np.diag(A) != 0):
            raise InputError(f"{source}: communication.adjacency: diagonal must be zero")
        for i, j in zip(*np.nonzero(np.triu(A)), strict=True):
            pairs[(int(i), int(j))] = float(A[i, j])
    else:
        w = comm.weights if comm.weights is not None else [1.0] * len(comm.links)
        if len(w) != len(comm.links):
            raise InputError(f"{source}: communication.weights: needs {len(comm.links)} entries "
                             f"(one per link), got {len(w)}")
        for k, ((a, b), wk) in enumerate(zip(comm.links, w, strict=True)):
            for n in (a, b):
                if n not in didx:
                    raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: no DG "
                                     f"named {n!r} (known: {', '.join(dgs)})")
            i, j = didx[a], didx[b]
            if i == j:
                raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: a link needs "
                                 "two distinct DGs")
            key = (min(i, j), max(i, j))
            if key in pairs:
                if pairs[key] != wk:
                    raise InputError(
                        f"{source}: communication.links[{k}] = {[a, b]!r}: weight {wk!r} differs "
                        f"from the reverse link's {pairs[key]!r}: the communication graph must be "
                        "undirected (Assumption 1)")
                raise InputError(f"{source}: communication.links[{k}] = {[a, b]!r}: duplicate "
                                 "link (links are undirected; list each pair once)")
            pairs[key] = float(wk)
    return [list(k) for k in pairs], list(pairs.values())


def names_per_dg(raw, n: int, known: tuple[str, ...], path: str, what: str, source: str
                  ) -> tuple[str, ...]:
    """One name for every DG, or a list of one per DG, each among ``known``."""
    names = raw if isinstance(raw, list) else [raw] * n
    if len(names) != n:
        raise InputError(f"{source}: {path} = {raw!r}: a per-DG list needs {n} entries, got "
                         f"{len(names)}")
    for t in names:
        if t not in known:
            raise InputError(f"{source}: {path} = {t!r}: unknown {what} (known: "
                             f"{', '.join(known)})")
    return tuple(names)
