"""The paper's Case Study 1 as a one-call study: load each scheme of a case, certify it, and set the
results beside what the paper says of each scheme (its variants' ``paper_says`` entries)."""

from __future__ import annotations

from ..analysis.certificate import certify
from ..arguments import FilePath, Items, Table, Text, Unchecked, checked
from ..casefile import load_case, variant_names
from ..errors import InputError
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
    """
    from ..results import CaseStudy1

    names = schemes or [v for v in variant_names(case) if v.isdigit()]
    if not names:
        raise InputError(f"{case}: no numbered schemes to compare (variants: "
                         f"{', '.join(variant_names(case)) or 'none'})")
    certs = {s: certify(load_case(case, scheme=s, overrides=overrides), **kw) for s in names}
    return CaseStudy1(certs)
