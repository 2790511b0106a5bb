"""The paper's Case Study 1 as a one-call study: load each scheme of a case, certify it, and set the
results beside what the paper says of each scheme (its variants' ``paper_says`` entries)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .. import certify
from ..arguments import FilePath, Items, Table, Text, Unchecked, checked
from ..casefile import load_case, variant_names
from ..errors import InputError
from ..io import save, save_figures, to_json, write_frame, write_text
from ..threads import dense_threads


@checked(case=FilePath(), schemes=Items(Text(), min_len=1, max_len=100, none=True),
         overrides=Table(Unchecked(), none=True))
@dense_threads
def case_study_1(case: str = "paper4", schemes: list[str] | None = None,
                 overrides: dict | None = None, **kw):
    """The paper's Case Study 1: the certificate for each parameter scheme, side by side with what
    the paper says of it (``paper_says`` / ``paper_assumption4`` of the case's variants).

    ``schemes`` defaults to the variants named ``1``..``9`` of the case (paper4: 1-5); ``kw`` go to
    :func:`dcmg.certify`.

    Examples
    --------
    >>> import dcmg
    >>> cs1 = dcmg.case_study_1("paper4", points=11, samples=0, search=False)   # a quick certify
    >>> df = cs1.to_frame()                          # one row per scheme
    >>> df.index.tolist()
    ['1', '2', '3', '4', '5']
    >>> df["paper_assumption4"].tolist()             # what the paper says (from the case file)
    ['fails', 'fails', 'inconclusive', 'likely holds', 'holds']
    >>> set(df["agreement"]) <= {"agrees", "differs", "paper inconclusive"}
    True
    """
    names = schemes or [v for v in variant_names(case) if v.isdigit()]
    if not names:
        raise InputError(f"{case}: no numbered schemes to compare (variants: "
                         f"{', '.join(variant_names(case)) or 'none'})")
    certs = {s: certify(load_case(case, scheme=s, overrides=overrides), **kw) for s in names}
    return CaseStudy1(certs)


def _agreement(ours: bool, paper: str | None) -> str:
    if not paper:
        return "no statement"
    if paper == "inconclusive":
        return "paper inconclusive"
    paper_holds = paper in ("holds", "likely holds")
    return "agrees" if paper_holds == ours else "differs"


@dataclass(eq=False)
class CaseStudy1:
    """Certificates of several schemes of one case (the paper's Case Study 1).

    Examples
    --------
    >>> import dcmg
    >>> cs1 = dcmg.case_study_1("paper4", schemes=["4", "5"], points=5, samples=0, search=False)
    >>> list(cs1.certificates), type(cs1.certificates["4"]).__name__
    (['4', '5'], 'Certificate')
    >>> cs1.to_dict()["table"][0]["scheme"]
    '4'
    >>> paths = cs1.save("out/cs1")                  # the table, the figure, each certificate
    >>> sorted(p.name for p in paths if p.parent.name == "cs1")
    ['case_study_1.csv', 'case_study_1.json', 'case_study_1.pdf', 'case_study_1.png', 'manifest.json']
    >>> sorted({p.parent.name for p in paths} - {"cs1"})
    ['scheme-4', 'scheme-5']
    """

    certificates: dict

    def to_frame(self):
        """Verdict table: one row per scheme, ours beside the paper's."""
        import pandas as pd

        rows = []
        for s, c in self.certificates.items():
            a4, a2 = c.assumption4, c.assumption2
            meta = c.case.params.get("variant_meta", {})
            rows.append({
                "scheme": s, "assumption4": a4["verdict"],
                "min_eig": a4["min_eig"], "diag_dominance_margin": a4["diag_dominance_margin"],
                "witness_lambda": a4["witness_lambda"], "not_converged": a4["not_converged"],
                "consensus_min_eig": a4["sets"]["consensus"].get("min_eig"),
                "assumption2": "holds" if a2["passed"] else "fails", "epsilon_s": a2["epsilon_s"],
                "epsilon_at_equilibrium_s": a2["epsilon_at_equilibrium_s"],
                "paper_assumption4": meta.get("paper_assumption4"),
                "agreement": (_agreement(a4["passed"], meta.get("paper_assumption4"))
                              if a4["verdict"] != "not evaluated" else "not evaluated"),
                "paper_says": meta.get("paper_says"),
                "proof": a4.get("decided", "not run"),
            })
        return pd.DataFrame(rows).set_index("scheme")

    def to_dict(self) -> dict:
        return {"schemes": {s: c.to_dict() for s, c in self.certificates.items()},
                "table": self.to_frame().reset_index().to_dict(orient="records")}

    def plot(self):
        """One panel per scheme (a grid of three columns): entries of dM/dlambda|sym on the
        consensus line, the smallest eigenvalue there and over the whole box."""
        from ..plotting import plot_monotonicity_grid

        return plot_monotonicity_grid(self.certificates, titles={
            s: f"Scheme {s}: Assumption 4 {c.assumption4['verdict']} (box min "
               f"{c.assumption4['min_eig']:.2f})" for s, c in self.certificates.items()})

    def save(self, out: str | Path) -> list[Path]:
        return save(out, self.write)

    def write(self, out: Path) -> list[Path]:
        """The files of :meth:`save` written into the directory ``out``: the table, the figure and
        each scheme's certificate in ``scheme-<s>``."""
        paths = [write_text(out / "case_study_1.json", to_json(self.to_dict())),
                 write_frame(self.to_frame(), out / "case_study_1.csv"),
                 *save_figures(self.plot(), out / "case_study_1.png", out / "case_study_1.pdf")]
        for s, c in self.certificates.items():
            paths += c.write(out / f"scheme-{s}")
        return paths
