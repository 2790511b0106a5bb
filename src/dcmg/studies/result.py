"""A study's results: the tidy table (one row per point) and plots of a metric against parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from .store import Store


@dataclass(eq=False)
class StudyResult:
    """What a study directory holds: ``info`` (study.json), ``points`` (every point's parameter
    values) and ``results`` (one row per finished point: parameters, status, metrics, error, run
    time, worker)."""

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

    def plot(self, metric: str, x: str | None = None, y: str | None = None, by: str | None = None):
        """``metric`` against one parameter (lines, one per value of ``by``, with the min-max
        band over the other parameters), two (a heat map of the mean) or none (a histogram)."""
        from ..plotting import plot_study

        agg = self.aggregate(metric, x, y, by)
        ok = self.results["status"] == "ok"
        return plot_study(self, metric, x, y, by, agg, self.results.loc[ok, metric].astype(float))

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


def open_study(root: str | Path) -> StudyResult:
    """The results of the study in ``root`` (finished or not)."""
    if not isinstance(root, str | Path):
        from ..errors import InputTypeError

        raise InputTypeError(f"open_study: root = {root!r:.60}: must be a directory path")
    store = Store.open(root)
    return StudyResult(root=Path(root), info=store.info, points=store.points(),
                       results=store.read())
