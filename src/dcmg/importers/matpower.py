"""MATPOWER case files, parsed as data and never executed: the tables and the two unit idioms of
its distribution cases (docs/feeders.md)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from .feeder import Feeder

NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


#: what a MATPOWER case file may say, besides its tables (whitespace normalized)
_FUNCTION = re.compile(r"function\s+mpc\s*=\s*\w+")


_VERSION = re.compile(r"mpc\.version\s*=\s*'[^']*'")


_BASEMVA = re.compile(r"mpc\.baseMVA\s*=\s*(.*)")


_TABLE = re.compile(r"mpc\.(\w+)\s*=\s*([\[{])(.*)([\]}])", re.S)


_INDEX = re.compile(r"\[[\w\s,]*\]\s*=\s*(idx_bus|idx_brch|idx_gen|idx_cost)")


_HELPERS = {"define_constants", "return", "end"}


_VBASE = re.compile(r"Vbase\s*=\s*mpc\.bus\(\s*1\s*,\s*BASE_KV\s*\)\s*\*\s*1e3")


_SBASE = re.compile(r"Sbase\s*=\s*mpc\.baseMVA\s*\*\s*1e6")


_OHM = re.compile(r"mpc\.branch\(\s*:\s*,\s*\[\s*BR_R\s*,?\s*BR_X\s*\]\s*\)\s*=\s*mpc\.branch\(\s*:\s*,"
                  r"\s*\[\s*BR_R\s*,?\s*BR_X\s*\]\s*\)\s*/\s*\(\s*Vbase\s*\^\s*2\s*/\s*Sbase\s*\)")


_KW = re.compile(r"mpc\.bus\(\s*:\s*,\s*\[\s*PD\s*,?\s*QD\s*\]\s*\)\s*=\s*mpc\.bus\(\s*:\s*,\s*\[\s*PD"
                 r"\s*,?\s*QD\s*\]\s*\)\s*/\s*1e3")


def _statements(text: str) -> list[tuple[int, str]]:
    """Split MATLAB source into ``(line, statement)``: comments (``%``) and ``...`` continuations
    removed, statements ended by ``;``, ``,`` or a newline outside brackets; inside ``[...]`` and
    ``{...}`` a newline separates rows (kept as ``;``)."""
    out: list[tuple[int, str]] = []
    buf: list[str] = []
    line, start, depth, i, n = 1, None, 0, 0, len(text)

    def flush():
        nonlocal buf, start
        stmt = "".join(buf).strip()
        if stmt:
            out.append((start or line, stmt))
        buf, start = [], None

    while i < n:
        ch = text[i]
        if ch == "%":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if text.startswith("...", i):
            j = text.find("\n", i)
            i = n if j < 0 else j + 1
            line += 1
            buf.append(" ")
            continue
        if ch == "'":
            prev = "".join(buf).rstrip()[-1:]
            if not (prev and (prev.isalnum() or prev in ")]}_'.")):   # a string, not a transpose
                j = text.find("'", i + 1)
                j = n - 1 if j < 0 or "\n" in text[i:j] else j
                if start is None:
                    start = line
                buf.append(text[i:j + 1])
                i = j + 1
                continue
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth = max(depth - 1, 0)
        if ch == "\n":
            if depth > 0:
                buf.append(";")
            else:
                flush()
            line += 1
            i += 1
            continue
        if ch in ";," and depth == 0:
            flush()
            i += 1
            continue
        if start is None and not ch.isspace():
            start = line
        buf.append(ch)
        i += 1
    flush()
    return out


def _matrix(body: str, name: str, source: str, line: int) -> np.ndarray:
    rows = [r for r in re.split(r"[;\n]", body) if r.strip()]
    try:
        data = [[float(x) for x in r.replace(",", " ").split()] for r in rows]
    except ValueError as e:
        raise InputError(f"{source}:{line}: mpc.{name}: not a numeric table ({e})") from None
    width = {len(r) for r in data}
    if len(width) > 1:
        raise InputError(f"{source}:{line}: mpc.{name}: rows have different lengths "
                         f"{sorted(width)}")
    arr = np.array(data, float)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{source}:{line}: mpc.{name}: values must be finite")
    return arr


def read_matpower(path: str | Path, branch_units: str | None = None,
                  load_units: str | None = None) -> Feeder:
    """Parse a MATPOWER case file (data only) into a :class:`Feeder`.

    ``branch_units`` is ``"pu"`` (MATPOWER's convention) or ``"ohm"``; ``load_units`` ``"MW"`` or
    ``"kW"``. When omitted they are taken from the recognized conversion idioms, else the MATPOWER
    defaults (p.u., MW).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read MATPOWER file ({e.strerror or e})") from None
    if len(data) > 64 * 2 ** 20:
        raise InputError(f"{p}: {len(data)} bytes: a MATPOWER file may have at most 64 MiB")
    text = data.decode("utf-8", errors="replace")
    src = str(p)
    mats: dict[str, np.ndarray] = {}
    base_mva = None
    ohm = kw = False
    for line, stmt in _statements(text):
        st = " ".join(stmt.split())
        if _FUNCTION.fullmatch(st) or _VERSION.fullmatch(st) or _INDEX.fullmatch(st) \
                or st in _HELPERS or _VBASE.fullmatch(st) or _SBASE.fullmatch(st):
            continue
        if _OHM.fullmatch(st):
            ohm = True
            continue
        if _KW.fullmatch(st):
            kw = True
            continue
        m = _BASEMVA.fullmatch(st)
        if m:
            if not re.fullmatch(NUM, m.group(1).strip()):
                raise InputError(f"{src}:{line}: mpc.baseMVA = {m.group(1).strip()!r}: must be a "
                                 "literal number (dcmg reads data, it evaluates no expression)")
            base_mva = float(m.group(1))
            if not (math.isfinite(base_mva) and base_mva > 0):
                raise InputError(f"{src}:{line}: mpc.baseMVA = {base_mva!r}: must be > 0")
            continue
        m = _TABLE.fullmatch(stmt.strip())
        if m and ((m.group(2), m.group(4)) in (("[", "]"), ("{", "}"))):
            name = m.group(1)
            if name in mats:
                raise InputError(f"{src}:{line}: mpc.{name} is assigned twice")
            if name in ("bus", "branch", "gen"):
                if m.group(2) != "[":
                    raise InputError(f"{src}:{line}: mpc.{name}: must be a numeric table [...]")
                mats[name] = _matrix(m.group(3), name, src, line)
            continue
        raise InputError(f"{src}:{line}: unrecognized statement {stmt[:80]!r}: dcmg reads MATPOWER "
                         "files as data and understands only the tables, mpc.baseMVA and the "
                         "standard unit idioms (give branch_units / load_units for others)")
    for need in ("bus", "branch"):
        if need not in mats:
            raise InputError(f"{src}: no mpc.{need} table found (is this a MATPOWER case file?)")
    branch_units = branch_units or ("ohm" if ohm else "pu")
    load_units = load_units or ("kW" if kw else "MW")
    if branch_units not in ("pu", "ohm") or load_units not in ("MW", "kW"):
        raise InputError(f"{src}: branch_units must be pu or ohm and load_units MW or kW")
    bus, br = mats["bus"], mats["branch"]
    if bus.size == 0:
        raise InputError(f"{src}: mpc.bus is empty: a feeder needs at least one bus")
    if br.size == 0:                 # no branch: a feeder of one bus
        br = np.zeros((0, 13))
    if bus.ndim != 2 or br.ndim != 2 or bus.shape[1] < 10 or br.shape[1] < 11:
        raise InputError(f"{src}: mpc.bus needs >= 10 columns and mpc.branch >= 11 "
                         f"(got {bus.shape[-1]} and {br.shape[-1]})")
    base_mva = 100.0 if base_mva is None else base_mva   # MATPOWER's default
    kv = bus[:, 9]
    if np.any(kv <= 0) or np.ptp(kv) > 1e-9 * kv.max():
        raise InputError(f"{src}: mpc.bus BASE_KV must be one positive value for the whole feeder "
                         f"(got {sorted(set(kv.tolist()))}); transformers are not supported")
    if not 1e-3 <= kv[0] <= 1e4:
        raise InputError(f"{src}: mpc.bus BASE_KV = {kv[0]:g}: must be in [1e-3, 1e4] kV (the "
                         "nominal voltage's bounds, 1 V to 10 MV)")
    neg = np.flatnonzero(bus[:, 2] < 0)
    if neg.size:
        raise InputError(f"{src}: mpc.bus PD = {bus[neg[0], 2]:g} at bus {bus[neg[0], 0]:g}: a load "
                         "must draw real power (PD >= 0; dcmg imports no generation as a load)")
    V_n = float(kv[0]) * 1e3
    zbase = V_n**2 / (base_mva * 1e6)
    bus_i = bus[:, 0]
    bad = bus_i[(bus_i != np.round(bus_i)) | (bus_i < 1)]
    if bad.size or np.unique(bus_i).size != bus_i.size:
        what = f"{bad[0]:g} is not a positive integer" if bad.size else "a number repeats"
        raise InputError(f"{src}: mpc.bus BUS_I must be distinct positive integers ({what})")
    ids = [int(b) for b in bus_i]
    known = set(ids)
    ends = [("mpc.branch", "F_BUS/T_BUS", br[:, :2])]
    if mats.get("gen") is not None and mats["gen"].size:
        ends.append(("mpc.gen", "GEN_BUS", np.atleast_2d(mats["gen"])[:, :1]))
    for table, col, vals in ends:       # a bus number is an integer of the bus table, never rounded
        for row, v in zip(*np.nonzero((vals != np.round(vals)) | ~np.isin(vals, list(known))),
                          strict=True):
            raise InputError(f"{src}: {table} row {row + 1}: {col} = {vals[row, v]:g}: not a bus "
                             "number of mpc.bus (BUS_I)")
    lscale = 1e3 if load_units == "kW" else 1e6
    on = br[:, 10] != 0
    R = br[on, 2] * (1.0 if branch_units == "ohm" else zbase)
    X = br[on, 3] * (1.0 if branch_units == "ohm" else zbase)
    return Feeder(name=p.stem, V_n=V_n, bus_ids=ids, P=bus[:, 2] * lscale, Q=bus[:, 3] * lscale,
                  branches=[(int(a), int(b)) for a, b in br[on, :2]], R=R, X=X, source=src,
                  open_branches=int((~on).sum()),
                  notes=[f"branch impedances in {branch_units}, loads in {load_units}"],
                  id_rule="the file's MATPOWER bus numbers (BUS_I)")
