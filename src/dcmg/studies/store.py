"""A study's results store: a directory with the study, its points and a partitioned Parquet dataset.

Layout of ``DIR``::

    study.json        what the study is (name, digest, points, column types, dcmg version)
    study.toml        the study file as given
    points.parquet    every point's parameter values (point id = row)
    results/          one Parquet part per batch of finished points (atomic: written to a
                      temporary name and renamed), all with the same schema
    results.csv       the tidy table, written when the study completes
    .lock             the process running the study (two runs of one directory are refused)

A point is done once its row is in a part; a killed run loses only the points in flight, and
``resume`` computes only the points that have no row.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import atomic_write, to_json

#: Parquet types of the column kinds
_ARROW = {"float": "float64", "int": "int64", "bool": "bool", "str": "string", "json": "string"}
#: the bookkeeping columns of every row
BOOK = {"point": "int", "status": "str", "error": "str", "wall_s": "float", "worker": "str"}


def value_kind(values: list) -> str:
    """The column kind of a parameter's values: bool, int, float, str, or json (anything else)."""
    import numbers

    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "json"


def encode(value, kind: str):
    if kind == "json":
        return json.dumps(value, sort_keys=True, default=str)
    if kind == "float":
        return float(value)
    return value


def schema(columns: dict[str, str]):
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, _ARROW[k])() if _ARROW[k] != "bool" else pa.bool_())
                      for name, k in columns.items()])


class Store:
    """The results directory of one study (see the module docstring)."""

    def __init__(self, root: Path, info: dict):
        self.root = Path(root)
        self.info = info
        self._next = None               # the next part's number (counted once, then kept)

    @property
    def columns(self) -> dict[str, str]:
        """Every column of a results row and its kind, in order."""
        return self.info["columns"]

    @property
    def parts(self) -> Path:
        return self.root / "results"

    # --- opening ---------------------------------------------------------------------------
    @classmethod
    def open(cls, root: str | Path) -> Store:
        """An existing store (one-line InputError if ``root`` holds none)."""
        root = Path(root)
        f = root / "study.json"
        if not f.is_file():
            raise InputError(f"{root}: not a study directory (no study.json; run dcmg study first)")
        try:
            info = json.loads(f.read_text("utf-8"))
        except (OSError, ValueError) as e:
            raise InputError(f"{f}: unreadable ({e})") from None
        return cls(root, info)

    @classmethod
    def prepare(cls, root: str | Path, info: dict, text: str, points, resume: bool) -> Store:
        """Create the store for a new study, or reopen it to resume the same study."""
        root = Path(root)
        if (root / "study.json").is_file():
            st = cls.open(root)
            if not resume:
                raise InputError(f"{root}: holds a study already ({st.info.get('name')}, "
                                 f"{len(st.done())} of {st.info.get('points')} points done): "
                                 "pass --resume to continue it, or choose another --out")
            if st.info.get("digest") != info["digest"]:
                raise InputError(f"{root}: the study there differs from this one (the study "
                                 "file or its case changed since it started): choose another "
                                 "--out, or remove the directory to start again")
            try:                                # the points are the study's: rewrite if lost
                st.points()
            except InputError:
                atomic_write(root / "points.parquet",
                             lambda p: points.to_parquet(p, index=False))
            return st
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise InputError(f"{root}: exists and is not a study directory: choose another --out")
        # made in a temporary sibling and renamed into place: a study directory is complete or
        # absent, never half-made
        import shutil
        import tempfile

        try:
            root.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.dcmg-new-", dir=root.parent))
        except OSError as e:
            raise InputError(f"{root}: cannot create the study directory under {root.parent} "
                             f"({e.strerror or e})") from None
        try:
            (tmp / "results").mkdir()
            (tmp / "study.toml").write_text(text, encoding="utf-8")
            points.to_parquet(tmp / "points.parquet", index=False)
            (tmp / "study.json").write_text(to_json(info), encoding="utf-8")
            if root.exists():
                root.rmdir()                    # empty (checked above)
            os.rename(tmp, root)
        except OSError as e:
            shutil.rmtree(tmp, ignore_errors=True)
            raise InputError(f"{root}: cannot create the study directory ({e.strerror or e}; "
                             "another run may have created it meanwhile)") from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return cls(root, info)

    # --- the lock ----------------------------------------------------------------------------
    def lock(self) -> None:
        """Refuse a second live run of this directory (``.lock`` holds the running pid; a lock
        left by a process that is gone is taken over)."""
        from ..io import process_alive

        f = self.root / ".lock"
        for _ in range(2):
            try:
                fd = os.open(f, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(f.read_text().strip())
                except (OSError, ValueError):
                    pid = None
                if pid is not None and pid != os.getpid() and process_alive(pid):
                    raise InputError(f"{self.root}: process {pid} is running this study now") \
                        from None
                f.unlink(missing_ok=True)       # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as h:
                h.write(str(os.getpid()))
            return
        raise InputError(f"{self.root}: another process took the study's lock meanwhile")

    def unlock(self) -> None:
        (self.root / ".lock").unlink(missing_ok=True)

    # --- rows --------------------------------------------------------------------------------
    def _table(self, f: Path, **kw):
        """One part, or None when it cannot be read (truncated, emptied, not Parquet)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            return pq.read_table(f, **kw)
        except PermissionError as e:     # readable parts are not damage: say so, move nothing
            raise InputError(f"{f}: cannot read it ({e.strerror})") from None
        except (OSError, pa.ArrowException):
            return None

    def damaged(self) -> list[Path]:
        """The parts that cannot be read."""
        return [f for f in sorted(self.parts.glob("part-*.parquet"))
                if self._table(f, columns=["point"]) is None]

    def set_aside(self) -> list[Path]:
        """Rename every damaged part to ``<name>.damaged`` (kept for inspection, no longer a part),
        so that its points count as not done and a resumed run computes them again."""
        moved = []
        for f in self.damaged():
            target = f.with_name(f.name + ".damaged")
            os.replace(f, target)
            moved.append(target)
        return moved

    def _tables(self, **kw) -> list:
        """Every part, each read once (a damaged one is an InputError: :meth:`set_aside`)."""
        files = sorted(self.parts.glob("part-*.parquet"))
        tables = [self._table(f, **kw) for f in files]
        bad = [f for f, t in zip(files, tables, strict=True) if t is None]
        if bad:
            raise InputError(f"{bad[0]}: a results part is damaged (cannot be read as Parquet; "
                             f"{len(bad)} such): run the study again with --resume on "
                             f"{self.root} to set the damaged parts aside and recompute their "
                             "points")
        return tables

    def done(self) -> set[int]:
        """Ids of the points with a row."""
        out: set[int] = set()
        for t in self._tables(columns=["point"]):
            out.update(t.column("point").to_pylist())
        return out

    def write(self, rows: list[dict]) -> Path | None:
        """Write ``rows`` as one new part (atomically)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return None
        cols = self.columns
        table = pa.Table.from_pydict({c: [r.get(c) for r in rows] for c in cols},
                                     schema=schema(cols))
        if self._next is None:
            self._next = len(list(self.parts.glob("part-*.parquet")))
        first = min(r["point"] for r in rows)
        path = self.parts / f"part-{self._next:06d}-{first:08d}.parquet"
        while path.exists():
            self._next += 1
            path = self.parts / f"part-{self._next:06d}-{first:08d}.parquet"
        self._next += 1
        return atomic_write(path, lambda p: pq.write_table(table, p))

    def read(self):
        """The tidy table: one row per finished point, in point order."""
        import pyarrow as pa

        sch = schema(self.columns)
        tables = self._tables(schema=sch)
        table = pa.concat_tables(tables) if tables else sch.empty_table()
        df = table.to_pandas()
        df = df.drop_duplicates("point").sort_values("point").reset_index(drop=True)
        for c, k in self.columns.items():   # missing values (failed points) stay typed
            df[c] = df[c].astype({"float": "float64", "int": "Int64", "bool": "boolean"}.get(
                k, "object"))
        return df

    def raw_points(self) -> list[int]:
        """The point id of every row in every part, duplicates kept (a check of the store)."""
        import pyarrow.parquet as pq

        return [p for f in sorted(self.parts.glob("part-*.parquet"))
                for p in pq.read_table(f, columns=["point"]).column("point").to_pylist()]

    def points(self):
        """Every point's parameter values (one-line InputError if the table is lost or damaged)."""
        import pandas as pd
        import pyarrow as pa

        f = self.root / "points.parquet"
        try:
            return pd.read_parquet(f)
        except (OSError, pa.ArrowException, ValueError) as e:
            raise InputError(f"{f}: the study's points table is missing or damaged "
                             f"({type(e).__name__}); run the study again with --resume on "
                             f"{self.root} to rewrite it from the study file") from None

    def finish(self, df) -> None:
        """Write the tidy table as ``results.csv`` (when the study completes)."""
        atomic_write(self.root / "results.csv",
                     lambda p: df.to_csv(p, index=False, float_format="%.10g"))


def nan_to_none(v):
    return None if isinstance(v, float) and np.isnan(v) else v
