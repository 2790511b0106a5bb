"""The report's opening: a conclusion computed from the claims and the sensitivity table."""

from __future__ import annotations

from dataclasses import dataclass, field

from .claims import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, Claim


@dataclass
class Headline:
    """``counts`` per verdict; ``findings``: (claim id, sentence, alternatives under which it
    reproduces); ``reproduced``: (claim id, sentence) of the claims that reproduce, the key ones
    first, in plain words (the claim's summary, else the paper's statement); ``completion``:
    unreproduced claims that some alternative reproduces; ``paper``: those no alternative tried
    reproduces."""

    counts: dict
    total: int
    findings: list
    completion: list
    paper: list
    sensitivity_run: bool
    reproduced: list = field(default_factory=list)

    def summary(self) -> str:
        """One paragraph, plain text."""
        c = self.counts
        out = (f"dcmg checked {self.total} statements of the paper: {c[REPRODUCED]} reproduced, "
               f"{c[NOT_REPRODUCED]} not reproduced, {c[NOT_CHECKABLE]} not checkable.")
        if self.sensitivity_run and c[NOT_REPRODUCED]:
            out += (f" Rerun under the alternative completions of the paper's open choices, "
                    f"{len(self.completion)} of the {c[NOT_REPRODUCED]} unreproduced claims "
                    f"reproduce under at least one alternative (their gap may belong to dcmg's "
                    f"completion) and {len(self.paper)} under none (no alternative tried closes "
                    "their gap).")
        return out


def headline(claims: list[Claim], sensitivity=None) -> Headline:
    counts = {v: 0 for v in (REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE)}
    for c in claims:
        counts[c.verdict] += 1
    under = (lambda cid: sensitivity.reproduced_under(cid)) if sensitivity else (lambda cid: [])
    bad = [c for c in claims if c.verdict == NOT_REPRODUCED]
    findings = [(c.id, c.finding, under(c.id)) for c in bad if c.key and c.finding]
    completion = [(c.id, under(c.id)) for c in bad if under(c.id)]
    paper = [c.id for c in bad if not under(c.id)]
    ok = [c for c in claims if c.verdict == REPRODUCED]
    reproduced = [(c.id, c.summary or f"{c.paper} ({c.where})")
                  for c in sorted(ok, key=lambda c: not c.key)]       # the key claims first
    return Headline(counts=counts, total=len(claims), findings=findings, completion=completion,
                    paper=paper, sensitivity_run=sensitivity is not None, reproduced=reproduced)
