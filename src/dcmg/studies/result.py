"""A study's results: the tidy table (one row per point) and plots of a metric against parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..arguments import FilePath, checked
from ..errors import InputError
from .store import Store


@dataclass(eq=False)
class StudyResult:
    """What a study directory holds: ``info`` (study.json), ``points`` (every point's parameter
    values) and ``results`` (one row per finished point: parameters, status, metrics, error, run
    time, worker).

    Examples
    --------
    >>> import dcmg
    >>> from pathlib import Path
    >>> _ = Path("grid.toml").write_text('''
    ... [study]
    ... name = "grid"
    ... case = "paper4"
    ...
    ... [[parameter]]
    ... path = "scheme"
    ... values = ["4", "5"]
    ...
    ... [[parameter]]
    ... path = "controller.tau_p"
    ... values = [5.0, 20.0]
    ...
    ... [analysis]
    ... kind = "eig"
    ... ''')
    >>> res = dcmg.study("grid.toml", out="out/grid", serial=True)
    >>> res.params, res.complete
    (['scheme', 'controller.tau_p'], True)
    >>> res.to_frame()[["scheme", "controller.tau_p"]].values.tolist()   # the last varies fastest
    [['4', 5.0], ['4', 20.0], ['5', 5.0], ['5', 20.0]]
    >>> res.aggregate("max_real", x="controller.tau_p", y="scheme").shape   # mean, min, max, count
    (4, 4)
    >>> res.label("max_real"), res.label("controller.tau_p")
    ('max_real [1/s]', 'controller.tau_p [s]')
    >>> fig = res.plot("max_real", x="controller.tau_p", y="scheme")    # a heat map
    >>> sorted(p.name for p in res.save("out/grid-summary"))
    ['manifest.json', 'results.csv', 'results.parquet', 'summary.json']
    """

    root: Path
    info: dict
    points: object
    results: object

    @property
    def params(self) -> list[str]:
        return list(self.info["params"])

    @property
    def metrics(self) -> list[str]:
        return list(self.info["metrics"])

    @property
    def counts(self) -> dict:
        """Points in all, done (with a row), failed, and remaining."""
        n = int(self.info["points"])
        done = len(self.results)
        failed = int((self.results["status"] != "ok").sum()) if done else 0
        return {"points": n, "done": done, "failed": failed, "remaining": n - done}

    @property
    def complete(self) -> bool:
        return self.counts["remaining"] == 0

    def to_frame(self):
        """The tidy table: one row per finished point, in point order."""
        return self.results.copy()

    def summary(self, by: str | list[str] | None = None):
        """Count, mean, min and max of every numeric metric over the points that succeeded,
        grouped by the parameters ``by`` (default: over every point)."""
        df = self.results[self.results["status"] == "ok"]
        num = [m for m in self.metrics if m in df and _numeric(df[m])]
        if by is None:
            return df[num].astype(float).agg(["count", "mean", "min", "max"]).T
        by = [by] if isinstance(by, str) else list(by)
        for b in by:
            self._check_param(b)
        return df.groupby(by)[num].agg(["mean", "min", "max"])

    def _check_param(self, name: str) -> None:
        if name not in self.params:
            raise InputError(f"{self.root}: {name!r} is not a parameter of this study (parameters: "
                             f"{', '.join(self.params) or 'none'})")

    def _check_metric(self, name: str) -> None:
        if name not in self.metrics:
            raise InputError(f"{self.root}: {name!r} is not a metric of this study (metrics: "
                             f"{', '.join(self.metrics)})")
        if len(self.results) and not _numeric(self.results[name]):
            raise InputError(f"{self.root}: metric {name!r} is text: it cannot be plotted (count "
                             "its values with StudyResult.to_frame())")

    def aggregate(self, metric: str, x: str | None = None, y: str | None = None,
                  by: str | None = None):
        """``metric`` over the points that succeeded, averaged over every parameter but ``x``,
        ``y`` and ``by`` (booleans average to a fraction): a frame with mean, min, max, count."""
        self._check_metric(metric)
        keys = [k for k in (by, x, y) if k is not None]
        for k in keys:
            self._check_param(k)
        if len(set(keys)) != len(keys):
            raise InputError(f"{self.root}: x, y and by must be different parameters")
        df = self.results[self.results["status"] == "ok"]
        vals = df[metric].astype(float)
        if not keys:
            return vals.agg(["mean", "min", "max", "count"]).to_frame().T
        return vals.groupby([df[k] for k in keys]).agg(["mean", "min", "max", "count"])

    def unit(self, name: str) -> str | None:
        """The unit of a parameter (a controller parameter's from the registry, ``-`` for a
        ``scale.*`` factor) or of a metric (the ``[unit]`` its analysis declares); None where
        none is known."""
        import re

        from ..controllers.registry import PARAMS
        from .analyses import COMPARE_COLUMNS, METRICS

        if name in self.params:
            p = PARAMS.get(name.removeprefix("controller.")) if name.startswith(
                "controller.") else None
            return (p.unit or "-") if p is not None else "-" if name.startswith("scale.") else None
        kind = self.info.get("analysis")
        decl = (COMPARE_COLUMNS.get(name.split(".", 1)[-1]) if kind == "compare"
                else METRICS.get(kind, {}).get(name))
        if decl is None or decl[0] not in ("float", "int"):
            return None
        m = re.search(r"\[([^\],]+)\]", decl[1])
        return m.group(1) if m else None

    def label(self, name: str) -> str:
        """``name [unit]`` (``name`` alone where no unit is known; a boolean metric averages to
        the fraction of points where it holds)."""
        if name in self.metrics and self.info.get("columns", {}).get(name) == "bool":
            return f"{name} (fraction of points)"
        u = self.unit(name)
        return f"{name} [{u}]" if u else name

    def plot(self, metric: str, x: str | None = None, y: str | None = None, by: str | None = None,
             interactive: bool = False):
        """``metric`` against one parameter (lines, one per value of ``by``, with the min-max
        band over the other parameters), two (a heat map of the mean) or none (a histogram);
        axes labelled with their units where known (:meth:`label`); a plotly figure with
        ``interactive``."""
        from ..plotting import plot_study, study_figure

        agg = self.aggregate(metric, x, y, by)
        ok = self.results["status"] == "ok"
        labels = {k: self.label(k) for k in (metric, x, y, by) if k is not None}
        draw = study_figure if interactive else plot_study
        return draw(self, metric, x, y, by, agg, self.results.loc[ok, metric].astype(float),
                    labels=labels)

    def describe(self, agg, metric: str, full_up_to: int = 20, extremes: int = 3) -> str:
        """A short text of an aggregated table (:meth:`aggregate`): the table itself when it has at
        most ``full_up_to`` rows, else its size, the points behind it, the min, median and max of
        the mean, and the ``extremes`` rows of the lowest and of the highest mean."""
        import numpy as np

        def fmt(df):
            flat = df.reset_index() if any(n is not None for n in df.index.names) else df
            return flat.to_string(index=flat is df, float_format=lambda v: f"{v:.6g}")

        c = self.counts
        head = (f"{metric}: {len(agg)} rows from {c['done'] - c['failed']} points that succeeded "
                f"({c['failed']} failed, {c['remaining']} not run)")
        if len(agg) <= full_up_to:
            return head + "\n" + fmt(agg)
        m = agg["mean"].to_numpy(float)
        fin = np.isfinite(m)
        lines = [head]
        if not fin.any():
            return "\n".join([*lines, "the mean is NaN in every row"])
        u = self.unit(metric)
        unit = f" {u}" if u else ""
        lines.append(f"mean per row: min {np.min(m[fin]):.6g}{unit}, median "
                     f"{np.median(m[fin]):.6g}{unit}, max {np.max(m[fin]):.6g}{unit}"
                     + (f"; NaN in {int((~fin).sum())} rows" if not fin.all() else ""))
        order = agg.iloc[np.flatnonzero(fin)].sort_values("mean", kind="stable")
        k = min(extremes, len(order) // 2)
        lines += [f"lowest {k} rows:", fmt(order.head(k)), f"highest {k} rows:",
                  fmt(order.tail(k).iloc[::-1])]
        return "\n".join(lines)

    def save(self, out: str | Path) -> list[Path]:
        """``results.csv``, ``results.parquet`` and ``summary.json`` into ``out``."""
        from ..io import atomic_write, save, to_json, write_text

        def writer(d):
            return [atomic_write(d / "results.csv", lambda p: self.results.to_csv(
                        p, index=False, float_format="%.10g")),
                    atomic_write(d / "results.parquet", lambda p: self.results.to_parquet(
                        p, index=False)),
                    write_text(d / "summary.json", to_json({**self.info, **self.counts}))]

        return save(out, writer)


def _numeric(s) -> bool:
    import pandas as pd

    return bool(pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s))


@checked(root=FilePath())
def open_study(root: str | Path) -> StudyResult:
    """The results of the study in ``root`` (finished or not).

    Examples
    --------
    >>> import dcmg
    >>> from pathlib import Path
    >>> _ = Path("tau.toml").write_text('''
    ... [study]
    ... name = "tau"
    ... case = "paper4"
    ... [[parameter]]
    ... path = "controller.tau_p"
    ... values = [10.0, 20.0]
    ... [analysis]
    ... kind = "equilibrium"
    ... ''')
    >>> _ = dcmg.study("tau.toml", out="out/tau", serial=True)
    >>> res = dcmg.open_study("out/tau")              # later, or from another process
    >>> res.info["name"], res.info["analysis"], res.counts
    ('tau', 'equilibrium', {'points': 2, 'done': 2, 'failed': 0, 'remaining': 0})
    >>> bool(res.to_frame()["voltage_ok"].all())      # the nested controller's containment
    True
    """
    store = Store.open(root)
    return StudyResult(root=Path(root), info=store.info, points=store.points(),
                       results=store.read())
