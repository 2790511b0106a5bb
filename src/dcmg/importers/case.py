"""A feeder made into a dcmg case: DGs, ZIP loads, the communication graph, and the case file
written (:func:`import_case`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..arguments import FilePath, Unchecked, checked
from ..errors import InputError
from .feeder import DG_FILTER_L_OVER_R, DG_FILTER_R_PU, FEEDER_CONTROLLER, Feeder, dg_filter, id_summary
from .matpower import read_matpower
from .pandapower import from_pandapower, read_pandapower_json


def parse_dg(spec: str) -> tuple[int, float]:
    """``BUS:RATING_VA`` (e.g. ``18:0.75e6``)."""
    try:
        b, s = spec.split(":")
        bus, rating = int(b), float(s)
    except ValueError:
        raise InputError(f"--dg {spec!r}: expected BUS:RATING_VA, e.g. 18:0.75e6") from None
    if not (rating > 0 and math.isfinite(rating)):
        raise InputError(f"--dg {spec!r}: the rating must be a positive number of VA")
    return bus, rating


def comm_links(kind: str, n: int, source: str = "--comm") -> list[tuple[int, int]]:
    """Links between DG positions 0..n-1 for ``ring``, ``path`` or ``complete``, or read from a
    file with one ``i j`` pair of 1-based DG positions per line."""
    if kind == "ring":
        return [(i, (i + 1) % n) for i in range(n)] if n > 2 else comm_links("path", n)
    if kind == "path":
        return [(i, i + 1) for i in range(n - 1)]
    if kind == "complete":
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    p = Path(kind)
    if not p.is_file():
        raise InputError(f"{source} {kind!r}: not ring, path, complete or an existing file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{source} {kind!r}: cannot read it as text ({e})") from None
    out = []
    for k, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].split()
        if not s:
            continue
        try:
            a, b = int(s[0]) - 1, int(s[1]) - 1
        except (ValueError, IndexError):
            raise InputError(f"{p}:{k}: expected two 1-based DG positions, got {line!r}") from None
        if not (0 <= a < n and 0 <= b < n) or a == b:
            raise InputError(f"{p}:{k}: DG positions must be distinct and within 1..{n}")
        out.append((a, b))
    return out


def feeder_to_raw(f: Feeder, dgs: list[tuple[int, float]], comm: str = "ring", f_hz: float = 60.0,
                  R_dg: float | None = None, L_dg: float | None = None, C_bus: float = 10e-6,
                  loads_on_every_bus: bool = True, name: str | None = None,
                  description: str | None = None, controller: dict | None = None,
                  zip_shares: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> dict:
    """A raw dcmg case (TOML-ready dict) from a feeder, with the paper's DC conversion.

    ``dgs`` lists ``(bus, rating_VA)`` with the feeder's own bus identifiers (``f.bus_ids``).
    ``R_dg`` [ohm] and ``L_dg`` [H], when given, are every DG's filter; by default each DG's is
    sized per unit of its rating (:func:`dg_filter`). Every bus gets a load entry (zero where the
    feeder has none), so events can name any bus's load. ``controller`` defaults to the paper's
    case-study-4 settings (:data:`FEEDER_CONTROLLER`). ``zip_shares = (z, i, p)`` splits each
    load's apparent power ``|S|`` at ``V_n`` into a constant conductance ``z |S| / V_n^2``, a
    constant current ``i |S| / V_n`` and a constant power ``p |S|`` (shares >= 0 summing to 1; the
    default is the paper's conversion, all conductance).
    """
    z_s, i_s, p_s = check_zip_shares(zip_shares, f.source)
    if not dgs:
        raise InputError(f"{f.source}: at least one --dg BUS:RATING_VA is required")
    idset = set(f.bus_ids)
    for b, s in dgs:
        if b not in idset:
            raise InputError(f"{f.source}: --dg {b}:{s:g}: bus {b} is not one of {f.id_rule}: "
                             f"{id_summary(f.bus_ids)}")
    if len({b for b, _ in dgs}) != len(dgs):
        raise InputError(f"{f.source}: --dg lists a bus twice")
    for q, v in (("f_hz", f_hz), ("R_dg", R_dg), ("L_dg", L_dg), ("C_bus", C_bus)):
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise InputError(f"{f.source}: {q} = {v!r}: must be > 0")
    Vn = f.V_n
    I_rated = [s / Vn for _, s in dgs]
    R_G, L_G = dg_filter(Vn, I_rated, R_dg, L_dg)
    G = np.sqrt(f.P**2 + f.Q**2) / Vn**2
    raw = {
        "case": {"name": name or f.name,
                 "description": description or (f"{f.name}: DC conversion of {f.source} "
                                                f"({len(f.bus_ids)} buses, {len(dgs)} DGs)"),
                 "V_n": Vn},
        "bus": [{"name": f"B{b}", "C": C_bus} for b in f.bus_ids],
        "line": [{"name": f"L{a}-{b}", "from": f"B{a}", "to": f"B{b}", "R": float(r),
                  "L": float(x) / (2 * math.pi * f_hz)}
                 for (a, b), r, x in zip(f.branches, f.R, f.X, strict=True)],
        "dg": [{"name": f"DG{k + 1}", "bus": f"B{b}", "I_rated": i, "R": float(r), "L": float(ell)}
               for k, ((b, _), i, r, ell) in enumerate(zip(dgs, I_rated, R_G, L_G, strict=True))],
        "load": [_zip_load(b, g, Vn, z_s, i_s, p_s)
                 for b, g in zip(f.bus_ids, G, strict=True) if g > 0 or loads_on_every_bus],
        "communication": {"links": [[f"DG{a + 1}", f"DG{b + 1}"]
                                    for a, b in comm_links(comm, len(dgs))]},
        "controller": dict(FEEDER_CONTROLLER if controller is None else controller),
    }
    for ln in raw["line"]:
        if ln["R"] <= 0 or ln["L"] <= 0:
            raise InputError(f"{f.source}: branch {ln['name']}: R and X must be > 0 for an RL line "
                             f"(got R = {ln['R']!r} ohm)")
    return raw


def _zip_load(bus: int, g: float, Vn: float, z: float, i: float, p: float) -> dict:
    """One load entry whose parts draw the shares z, i, p of ``g V_n^2`` at ``V_n``."""
    d = {"name": f"Load{bus}", "bus": f"B{bus}", "G": float(z * g), "I_cte": float(i * g * Vn)}
    if p:
        d["P"] = float(p * g * Vn * Vn)
    return d


def check_zip_shares(shares, source: str = "zip_shares") -> tuple[float, float, float]:
    """Validate ``(z, i, p)``: three finite shares >= 0 summing to 1 (within 1e-9)."""
    from ..errors import InputTypeError

    try:
        z, i, p = (float(x) for x in shares)
    except (TypeError, ValueError):
        raise InputTypeError(f"{source}: zip_shares = {shares!r:.60}: must be three numbers "
                             "(Z, I, P)") from None
    if not all(math.isfinite(x) and x >= 0 for x in (z, i, p)) or abs(z + i + p - 1.0) > 1e-9:
        raise InputError(f"{source}: zip_shares = {shares!r:.60}: the Z, I and P shares must be "
                         ">= 0 and sum to 1")
    return z, i, p


def write_case(raw: dict, path: str | Path, header: str = "") -> Path:
    """Write a raw case as readable TOML, atomically (:func:`dcmg.casewriter.write_case`)."""
    from ..casewriter import write_case as write

    return write(raw, path, header)


@checked(path=FilePath(), dgs=Unchecked(), comm=FilePath(), out=FilePath(none=True))
def import_case(path: str | Path, dgs: list[tuple[int, float]], comm: str = "ring",
                out: str | Path | None = None, **kw) -> dict:
    """Import a MATPOWER ``.m`` file (or a pandapower ``.json`` network) as a dcmg case.

    ``dgs`` lists ``(bus, rating_VA)``, ``bus`` the source's own identifier (MATPOWER's bus number
    ``BUS_I``, pandapower's bus index); ``kw`` are the options of :func:`feeder_to_raw` plus
    ``branch_units`` / ``load_units`` for MATPOWER files. Writes ``out`` (TOML) when given and
    returns the raw case (validated by building it once).

    Examples
    --------
    >>> import dcmg
    >>> from importlib import resources
    >>> feeder = resources.files("dcmg.cases") / "data/case33bw.m"     # Baran & Wu's 33 buses
    >>> raw = dcmg.import_case(str(feeder), [(18, 0.75e6), (22, 1.0e6)], comm="ring",
    ...                        out="case33.toml")
    >>> len(raw["bus"]), [dg["bus"] for dg in raw["dg"]]    # the DGs at MATPOWER's buses 18, 22
    (33, ['B18', 'B22'])
    >>> case = dcmg.load_case("case33.toml")                # the written case file
    >>> case.network.n_bus, case.network.dgs
    (33, ('DG1', 'DG2'))
    """
    import numbers

    from ..casefile import build_case
    from ..errors import InputTypeError

    ok = isinstance(dgs, list | tuple) and all(
        isinstance(d, list | tuple) and len(d) == 2 and all(
            isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in d)
        for d in dgs)
    if not ok:
        raise InputTypeError(f"import_case: dgs = {dgs!r:.60}: must be a list of (bus, rating_VA) "
                             "pairs")
    if out is not None:
        from ..io import check_output_file

        check_output_file(out)
    p = Path(path)
    units = {k: kw.pop(k) for k in ("branch_units", "load_units") if k in kw}
    if p.suffix == ".json":
        feeder = from_pandapower(read_pandapower_json(p), name=p.stem)
        feeder.source = str(p)            # errors name the file
    else:
        feeder = read_matpower(p, **units)
    raw = feeder_to_raw(feeder, dgs, comm=comm, **kw)
    raw.setdefault("scenario", {"t_end": 10.0})
    build_case(raw, str(out or p))
    if out is not None:
        from ..version import __version__

        R_dg, L_dg = kw.get("R_dg"), kw.get("L_dg")
        dg_text = " ".join(f"--dg {b}:{r:g}" for b, r in dgs)
        dg_text += "".join(f" {o} {v:g}" for o, v in (("--r-dg", R_dg), ("--l-dg", L_dg))
                           if v is not None)
        filt = ("R = " + (f"{R_dg:g} ohm" if R_dg is not None else
                          f"{100 * DG_FILTER_R_PU:g} % of V_n / I_rated")
                + ", " + (f"L = {L_dg:g} H" if L_dg is not None else
                          f"L / R = {1e3 * DG_FILTER_L_OVER_R:g} ms"))
        write_case(raw, out, f"# Imported by dcmg {__version__} from {p.name}: {dg_text} --comm "
                             f"{comm if isinstance(comm, str) else 'pairs'}\n"
                             f"# {'; '.join([*feeder.notes, f'DG filters {filt}'])} "
                             "(docs/feeders.md)")
    return raw
