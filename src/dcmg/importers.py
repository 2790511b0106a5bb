"""Network import: MATPOWER case files and pandapower networks into dcmg case files.

MATPOWER ``.m`` files are parsed as data, never executed: the ``mpc.baseMVA``, ``mpc.bus``,
``mpc.branch`` and ``mpc.gen`` tables are read; the two unit-conversion idioms MATPOWER's
distribution cases use (branch impedances in ohms divided by ``Vbase^2 / Sbase``, loads in kW
divided by ``1e3``) are recognized textually; any other statement that modifies ``mpc`` is an error
(name the units with ``branch_units`` / ``load_units`` instead).

The AC-to-DC conversion is the paper's (docs/model.md, Completion of the IEEE 33-bus case):
``G_k = sqrt(P_k^2 + Q_k^2) / V_n^2``, ``R_line = R``, ``L_line = X / (2 pi f)``, no
constant-current loads; only in-service branches are kept. DG placement, ratings
(``I_rated = S / V_n``), filters, bus capacitances and the communication graph are options.

Buses keep the source's own identifiers: MATPOWER bus number ``BUS_I`` k and pandapower bus index
k (``net.bus.index``) both become bus ``B{k}``, and a DG is placed by that identifier. A DG filter
not given is sized per unit of the DG (:func:`dg_filter`: 0.5 % of its base impedance
``V_n / I_rated``, ``L / R`` = 2 ms), so that it drops the same share of the voltage on a 400 V
feeder as on a 12.66 kV one.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .arguments import FilePath, Unchecked, checked
from .errors import InputError

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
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


#: controller of the paper's case study 4 (docs/model.md, Completion of the IEEE 33-bus case), the
#: default for imported feeders
FEEDER_CONTROLLER = {"mu": 0.05, "phi": 1.0, "tau": 0.1, "tau_p": 1.0, "tau_d": 1.0, "K_v": "V*",
                     "k": 10.0, "b": 5.0, "alpha": 1e-11, "k_p": 0.0, "D1": "D", "D2": 0.0,
                     "B_v": 1e-5, "B_zeta": 1e-3, "B_lambda": 0.0}


#: each DG's output filter when none is given: R as a fraction of its base impedance
#: V_n / I_rated, and L / R [s] (the IEEE 33-bus case's 0.5 ohm and 1 mH have the same L / R)
DG_FILTER_R_PU, DG_FILTER_L_OVER_R = 0.005, 2e-3


def dg_filter(V_n: float, I_rated, R: float | None = None, L: float | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Each DG's output filter ``(R [ohm], L [H])``.

    ``R`` defaults to :data:`DG_FILTER_R_PU` of each DG's base impedance ``V_n / I_rated`` (at its
    rated current the filter drops 0.5 % of V_n, whatever the voltage level or the DG's size);
    ``L`` defaults to ``R`` times :data:`DG_FILTER_L_OVER_R`. A value given is used for every DG.
    """
    I_rated = np.asarray(I_rated, float)
    r = DG_FILTER_R_PU * V_n / I_rated if R is None else np.full(I_rated.shape, float(R))
    ell = r * DG_FILTER_L_OVER_R if L is None else np.full(I_rated.shape, float(L))
    return r, ell


@dataclass
class Feeder:
    """An AC network's tables in engineering units, ready for the DC conversion.

    ``bus_ids`` are the source's own bus identifiers (bus ``B{id}`` of the case), and ``id_rule``
    says what they are, for error messages.
    """

    name: str
    V_n: float                       # [V]
    bus_ids: list[int]
    P: np.ndarray                    # [W]
    Q: np.ndarray                    # [var]
    branches: list[tuple[int, int]]  # in service, bus ids
    R: np.ndarray                    # [ohm]
    X: np.ndarray                    # [ohm]
    source: str = ""
    open_branches: int = 0
    notes: list[str] = field(default_factory=list)
    id_rule: str = "the feeder's bus numbers"


def id_summary(ids) -> str:
    """The identifiers ``ids`` in a few characters: ``1-33`` when consecutive, else the first few
    and the count."""
    u = sorted(set(int(i) for i in ids))
    if not u:
        return "none"
    if u[-1] - u[0] == len(u) - 1:
        return f"{u[0]}-{u[-1]}" if len(u) > 1 else f"{u[0]}"
    head = ", ".join(str(i) for i in u[:6])
    return f"{head}, ... ({len(u)} in all)" if len(u) > 6 else head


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
            if not re.fullmatch(_NUM, m.group(1).strip()):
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


def from_pandapower(net, name: str = "pandapower") -> Feeder:
    """A pandapower network (single voltage level, lines and loads) as a :class:`Feeder`.

    pandapower bus index i (``net.bus.index``) becomes bus ``B{i}``: DGs are placed by the
    network's own indices."""
    try:
        return _from_pandapower(net, name)
    except InputError:
        raise
    except (AttributeError, KeyError, TypeError, ValueError, IndexError) as e:
        raise InputError(f"{name}: not a pandapower network with bus, line and load tables "
                         f"({type(e).__name__}: {str(e)[:60]})") from None


def _finite(x, where: str, positive: bool = False) -> np.ndarray:
    x = np.asarray(x, float)
    bad = ~np.isfinite(x) | ((x <= 0) if positive else False)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"{where}[{k}] = {x[k]!r}: must be a finite number"
                         + (" > 0" if positive else ""))
    return x


def _from_pandapower(net, name: str) -> Feeder:
    if len(getattr(net, "trafo", [])) and net.trafo.in_service.any():
        raise InputError(f"{name}: transformers are not supported (one voltage level only)")
    if not len(net.bus):
        raise InputError(f"{name}: the bus table is empty")
    kv = _finite(net.bus.vn_kv.to_numpy(), f"{name}: bus.vn_kv", positive=True)
    if np.ptp(kv) > 1e-9 * kv.max():
        raise InputError(f"{name}: buses have different nominal voltages {sorted(set(kv))}")
    if not 1e-3 <= kv[0] <= 1e4:
        raise InputError(f"{name}: bus.vn_kv = {kv[0]!r}: must be in [1e-3, 1e4] kV")
    ids = [int(i) for i in net.bus.index]
    P = np.zeros(len(ids))
    Q = np.zeros(len(ids))
    pos = {b: k for k, b in enumerate(net.bus.index)}
    for k, ld in net.load.iterrows():
        if ld.in_service:
            if ld.bus not in pos:
                raise InputError(f"{name}: load {k}: bus {ld.bus} is not in the bus table")
            s = ld.scaling if "scaling" in ld and np.isfinite(ld.scaling) else 1.0  # null: 1
            pq = _finite([ld.p_mw * s, ld.q_mvar * s], f"{name}: load {k}: p_mw, q_mvar")
            if pq[0] < 0:
                raise InputError(f"{name}: load {k}: p_mw = {ld.p_mw!r}: a load must draw "
                                 "power (p_mw >= 0)")
            P[pos[ld.bus]] += pq[0] * 1e6
            Q[pos[ld.bus]] += pq[1] * 1e6
    lines = net.line[net.line.in_service]
    par = lines.parallel.to_numpy() if "parallel" in lines else 1.0
    R = lines.r_ohm_per_km.to_numpy() * lines.length_km.to_numpy() / par
    X = lines.x_ohm_per_km.to_numpy() * lines.length_km.to_numpy() / par
    R = _finite(R, f"{name}: line R (r_ohm_per_km x length_km / parallel)")
    X = _finite(X, f"{name}: line X (x_ohm_per_km x length_km / parallel)")
    for a_, b_ in zip(lines.from_bus, lines.to_bus, strict=True):
        for bb in (a_, b_):
            if bb not in pos:
                raise InputError(f"{name}: a line ends at bus {bb}, which is not in the bus table")
    br = [(int(a), int(b)) for a, b in zip(lines.from_bus, lines.to_bus, strict=True)]
    return Feeder(name=name, V_n=float(kv[0]) * 1e3, bus_ids=ids, P=P, Q=Q, branches=br, R=R, X=X,
                  source=name, open_branches=int((~net.line.in_service).sum()),
                  id_rule="the network's pandapower bus indices (net.bus.index)")


#: the pandapower element tables dcmg reads (the others are checked for shape, never read)
PANDAPOWER_TABLES = ("bus", "line", "load", "trafo")
#: the columns read from each table, with their kinds (f: number, i: integer, b: boolean)
PANDAPOWER_COLUMNS = {
    "bus": {"vn_kv": "f", "in_service": "b"},
    "line": {"from_bus": "i", "to_bus": "i", "length_km": "f", "r_ohm_per_km": "f",
             "x_ohm_per_km": "f", "parallel": "i", "in_service": "b"},
    "load": {"bus": "i", "p_mw": "f", "q_mvar": "f", "scaling": "f", "in_service": "b"},
    "trafo": {"in_service": "b"},
}
#: the keys of a DataFrame as pandapower's ``to_json`` writes it
_FRAME_KEYS = {"_module", "_class", "_object", "orient", "dtype", "is_multiindex",
               "is_multicolumn"}
#: at most this many rows per table, and this many bytes per file
PANDAPOWER_MAX_ROWS = 1_000_000
PANDAPOWER_MAX_BYTES = 256 * 2**20


def _strict_json(text: str, where: str):
    """``json.loads`` that refuses duplicated keys and the non-standard constants NaN, Infinity
    (a key given twice would leave which one counts to the reader)."""
    import json

    def pairs(items):
        out = {}
        for k, v in items:
            if k in out:
                raise InputError(f"{where}: key {k!r} is given twice")
            out[k] = v
        return out

    def constant(name):
        raise InputError(f"{where}: {name} is not JSON")

    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except (ValueError, RecursionError) as e:
        if isinstance(e, InputError):
            raise
        raise InputError(f"{where}: not valid JSON ({str(e)[:80]})") from None


def _is_envelope(obj) -> bool:
    return isinstance(obj, dict) and bool({"_module", "_class", "_object"} & set(obj))


def _plain(obj, where: str, depth: int = 0) -> None:
    """Refuse any object envelope (``_module`` / ``_class`` / ``_object``) in plain data."""
    if depth > 50:
        raise InputError(f"{where}: nested too deeply")
    if _is_envelope(obj):
        raise InputError(f"{where}: names an object ({str(obj.get('_module'))[:40]}."
                         f"{str(obj.get('_class'))[:40]}): only pandapower networks of plain "
                         "tables are imported")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _plain(v, f"{where}.{k}", depth + 1)
    elif isinstance(obj, list):
        for v in obj:
            _plain(v, where, depth + 1)


def _frame(env, where: str, read: dict | None):
    """A table as pandapower writes it (a DataFrame, orient ``split``), read as plain data into
    a pandas DataFrame of the ``read`` columns (None: checked for shape only)."""
    import pandas as pd

    if _is_envelope(env) and (env.get("_module"), env.get("_class")) != ("pandas.core.frame",
                                                                         "DataFrame"):
        raise InputError(f"{where}: names an object ({str(env.get('_module'))[:40]}."
                         f"{str(env.get('_class'))[:40]}) where a table belongs: only pandapower "
                         "networks of plain tables are imported")
    if not (isinstance(env, dict) and set(env) <= _FRAME_KEYS
            and env.get("_module") == "pandas.core.frame" and env.get("_class") == "DataFrame"
            and isinstance(env.get("_object"), str) and env.get("orient") == "split"
            and not env.get("is_multiindex") and not env.get("is_multicolumn")):
        raise InputError(f"{where}: not a plain table (a pandas DataFrame saved by pandapower's "
                         "to_json, orient 'split')")
    dt = env.get("dtype", {})
    if not (isinstance(dt, dict) and all(isinstance(v, str) for v in dt.values())):
        raise InputError(f"{where}.dtype: must map column names to type names")
    body = _strict_json(env["_object"], where)
    if not (isinstance(body, dict) and set(body) == {"columns", "index", "data"}
            and isinstance(body["columns"], list) and isinstance(body["index"], list)
            and isinstance(body["data"], list)):
        raise InputError(f"{where}: a table needs exactly columns, index and data")
    cols, index, data = body["columns"], body["index"], body["data"]
    if len(data) > PANDAPOWER_MAX_ROWS:
        raise InputError(f"{where}: {len(data)} rows, more than {PANDAPOWER_MAX_ROWS}")
    if not all(isinstance(c, str) for c in cols) or len(set(cols)) != len(cols):
        raise InputError(f"{where}.columns: must be distinct names")
    if len(index) != len(data) or not all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i < 2**31 for i in index):
        raise InputError(f"{where}.index: one integer in [0, 2**31) per row")
    if len(set(index)) != len(index):
        raise InputError(f"{where}.index: an index is given twice")
    for r, row in enumerate(data):
        if not (isinstance(row, list) and len(row) == len(cols)):
            raise InputError(f"{where}.data[{r}]: must be a list of {len(cols)} cells")
        for c, cell in zip(cols, row, strict=True):
            if isinstance(cell, dict | list):
                raise InputError(f"{where}.data[{r}].{c}: a cell must be a number, a string, "
                                 "true, false or null (nested objects are not read)")
    if read is None:
        return None
    out = {}
    for c, kind in read.items():
        if c not in cols:
            out[c] = None
            continue
        j = cols.index(c)
        vals = [row[j] for row in data]
        for r, v in enumerate(vals):
            ok = (isinstance(v, bool) if kind == "b" else
                  v is None or (isinstance(v, int | float) and not isinstance(v, bool)))
            if kind == "i" and ok and v is not None and not float(v).is_integer():
                ok = False
            if not ok:
                raise InputError(f"{where}.data[{r}].{c} = {v!r:.40}: must be "
                                 + {"b": "true or false", "i": "an integer",
                                    "f": "a number"}[kind])
        out[c] = vals
    frame = pd.DataFrame({c: (pd.array(v, dtype="boolean") if read[c] == "b" else
                              np.array([np.nan if x is None else x for x in v], float))
                          for c, v in out.items() if v is not None},
                         index=pd.Index(index, dtype="int64"))
    for c, kind in read.items():
        if kind == "i" and c in frame:
            if frame[c].isna().any():
                raise InputError(f"{where}.{c}: an integer is missing (null)")
            frame[c] = frame[c].astype("int64")
        if kind == "b" and c in frame:
            frame[c] = frame[c].fillna(True).astype(bool)
    return frame


def read_pandapower_json(path: str | Path):
    """The tables of a pandapower network file, read as plain data: nothing in the file is handed
    to a decoder that could import a module or build a class it names.

    The file is parsed by a strict JSON reader (no duplicated keys). Its top level must be
    exactly ``{"_module": "pandapower.auxiliary", "_class": "pandapowerNet", "_object": {...}}``;
    every table in ``_object`` must be a DataFrame saved with orient ``split`` whose cells are
    plain values; every other entry must be plain data without any object envelope. The columns
    dcmg uses (:data:`PANDAPOWER_COLUMNS`) of the ``bus``, ``line``, ``load`` and ``trafo`` tables
    are read into pandas DataFrames indexed as in the network; nothing else is read. pandapower
    itself is not needed. Returns a namespace with those four tables.
    """
    import types

    p = Path(path)
    try:
        if p.stat().st_size > PANDAPOWER_MAX_BYTES:
            raise InputError(f"{p}: larger than {PANDAPOWER_MAX_BYTES >> 20} MiB")
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{p}: cannot read pandapower file ({e.strerror or e})") from None
    if not data.strip():
        raise InputError(f"{p}: empty file (expected a pandapower network saved with to_json)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: not UTF-8 text") from None
    doc = _strict_json(text, str(p))
    if not (isinstance(doc, dict) and set(doc) == {"_module", "_class", "_object"}
            and doc["_module"] == "pandapower.auxiliary" and doc["_class"] == "pandapowerNet"
            and isinstance(doc["_object"], dict)):
        raise InputError(f"{p}: not a pandapower network (the top level must be exactly a "
                         "pandapowerNet saved with pandapower.to_json)")
    tables = {}
    for key, val in doc["_object"].items():
        where = f"{p}: {key}"
        if key in PANDAPOWER_TABLES:
            tables[key] = _frame(val, where, PANDAPOWER_COLUMNS[key])
        elif _is_envelope(val):
            _frame(val, where, None)       # another element table: its shape only
        else:
            _plain(val, where)
    for key in ("bus", "line", "load"):
        if key not in tables:
            raise InputError(f"{p}: the network has no {key} table")
    if "trafo" not in tables:
        tables["trafo"] = _frame({"_module": "pandas.core.frame", "_class": "DataFrame",
                                  "_object": '{"columns":[],"index":[],"data":[]}',
                                  "orient": "split"}, f"{p}: trafo", PANDAPOWER_COLUMNS["trafo"])
    return types.SimpleNamespace(**tables)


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
    from .errors import InputTypeError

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
    from .casewriter import write_case as write

    return write(raw, path, header)


@checked(path=FilePath(), dgs=Unchecked(), comm=FilePath(), out=FilePath(none=True))
def import_case(path: str | Path, dgs: list[tuple[int, float]], comm: str = "ring",
                out: str | Path | None = None, **kw) -> dict:
    """Import a MATPOWER ``.m`` file (or a pandapower ``.json`` network) as a dcmg case.

    ``dgs`` lists ``(bus, rating_VA)``, ``bus`` the source's own identifier (MATPOWER's bus number
    ``BUS_I``, pandapower's bus index); ``kw`` are the options of :func:`feeder_to_raw` plus
    ``branch_units`` / ``load_units`` for MATPOWER files. Writes ``out`` (TOML) when given and
    returns the raw case (validated by building it once).
    """
    import numbers

    from .casefile import build_case
    from .errors import InputTypeError

    ok = isinstance(dgs, list | tuple) and all(
        isinstance(d, list | tuple) and len(d) == 2 and all(
            isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in d)
        for d in dgs)
    if not ok:
        raise InputTypeError(f"import_case: dgs = {dgs!r:.60}: must be a list of (bus, rating_VA) "
                             "pairs")
    if out is not None:
        from .io import check_output_file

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
        from . import __version__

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
