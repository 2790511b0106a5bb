"""pandapower networks: a live ``pandapowerNet`` or its JSON file, read as plain data (a module
named by the file is never imported)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .feeder import Feeder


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
