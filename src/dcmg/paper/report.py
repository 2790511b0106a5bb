"""The report of ``dcmg reproduce``: one self-contained HTML page (figures embedded as PNG data,
readable offline; the trajectories, loci and comparisons also interactive, drawn with the page's
one copy of plotly.js when their section is opened) plus every figure as PNG and PDF and every
table as CSV.

The page opens with a conclusion computed from the claims (never fixed text), then the claims
table, the assumption-sensitivity table, the case studies' figures and tables, the vocabulary that
gives the paper's qualitative words their quantitative meaning, and the run's metadata.
"""

from __future__ import annotations

import base64
import html
import io
import platform
from datetime import UTC, datetime
from pathlib import Path

from ..io import save_figures, to_json, write_bytes, write_frame, write_text
from ..plotting import LAZY_SCRIPT, lazy_figure, plotly_js
from .claims import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, VOCABULARY

PAPER = ("C. Skaga, M. S. Sadabadi and G. Bergna-Diaz, \"Large-Signal Stability Guarantees for a DC "
         "Microgrid with Nested Nonlinear Distributed Control: The Slow Communication Scenario\"")

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1180px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.55em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;
margin-top:2em}h3{font-size:1.05em}
table{border-collapse:collapse;font-size:.82em;margin:.6em 0}
td,th{border:1px solid #ccc;padding:.25em .45em;vertical-align:top;text-align:left}
th{background:#f3f3f3}
figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#444}
.reproduced{background:#e3f6e3}.not-reproduced{background:#fbe3e3}.not-checkable{background:#f1f1f1}
.na{color:#999}#sensitivity-table{font-size:.76em}#sensitivity-table th{white-space:nowrap}
.conclusion{border:2px solid #444;padding:.6em 1em;background:#fafafa}
details summary{cursor:pointer;color:#235}details.interactive{margin:.4em 0}
code{background:#f4f4f4;padding:0 .2em}
@media print{figure,table{page-break-inside:avoid}details{display:block}}
"""

# marks the page once every image has decoded, and records script errors: checked by the tests
_SCRIPT = """
window.addEventListener('error',function(e){document.body.setAttribute('data-errors',
 (document.body.getAttribute('data-errors')||'')+e.message+';');});
window.addEventListener('load',function(){var im=document.images,ok=0;
 for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}
 document.body.setAttribute('data-figures',ok+'/'+im.length);});
"""

_TITLES = {"CS1": "Case Study 1 (Sec. V-A): parameter-setting schemes and Assumption 4",
           "CS2": "Case Study 2 (Sec. V-B): control performance under the stability constraints",
           "CS3": "Case Study 3 (Sec. V-C): small-signal stability analysis",
           "CS4": "Case Study 4 (Sec. V-D): the modified IEEE 33-bus feeder",
           "INTRO": "Sec. I: the paper's controller beside the alternatives it argues with",
           "GES": "Theorem 2's conclusion tested empirically: the global-stability probe",
           "BEYOND": "Beyond the paper: constant-power loads, converters with inner loops, delayed "
                     "and lossy links (its future work; measurements, no claims)",
           "CERTIFIED": "Beyond the paper: Assumption 4 proved or refuted over the box, and "
                        "tuning to a certificate (measurements, no claims)",
           "FIELD": "The field's benchmark grids against their sources (tucci6, nahata-cpl, "
                    "zip-ring4; the sources' statements, not the paper's: outside the headline)"}

_e = html.escape


def _png(fig, dpi: int = 130) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _versions() -> dict:
    import matplotlib
    import numba
    import numpy
    import scipy

    from .. import __version__

    return {"dcmg": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__,
            "matplotlib": matplotlib.__version__, "platform": platform.platform()}


def _cls(verdict: str | None) -> str:
    return "na" if verdict is None else verdict.replace(" ", "-")


def _frame_html(df) -> str:
    return df.to_html(index=False, border=0, na_rep="-",
                      float_format=lambda x: f"{x:.4g}", escape=True)


def _kv_table(d: dict, key: str = "item", val: str = "value") -> str:
    rows = "".join(f"<tr><td>{_e(str(k))}</td><td>{_e(str(v))}</td></tr>" for k, v in d.items())
    return f"<table><tr><th>{key}</th><th>{val}</th></tr>{rows}</table>"


def conclusion_html(r) -> str:
    """The page's opening conclusion (HTML) of the report ``r``."""
    h = r.headline
    parts = ["<div class='conclusion' id='conclusion'><h2 style='margin-top:.3em'>Conclusion</h2>",
             f"<p>{_e(h.summary())}</p>"]
    if r.sources_summary():
        parts.append(f"<p>{_e(r.sources_summary())} <a href='#FIELD'>(the benchmark grids)</a>"
                     "</p>")
    if h.findings:
        parts.append("<p><b>Findings that change how the paper reads:</b></p><ul>")
        for cid, text, under in h.findings:
            tail = (f" Under the alternatives it reproduces with: {', '.join(under)}." if under else
                    " It is not reproduced under any of the alternatives tried."
                    if h.sensitivity_run else "")
            parts.append(f"<li>{_e(text)}{_e(tail)} <a href='#claim-{cid}'>({cid})</a></li>")
        parts.append("</ul>")
    if h.reproduced:
        parts.append(f"<p><b>What reproduces</b> ({len(h.reproduced)} statements; the key ones "
                     "first):</p><ul>")
        for cid, text in h.reproduced:
            parts.append(f"<li>{_e(text)} <a href='#claim-{cid}'>({cid})</a></li>")
        parts.append("</ul>")
    if h.completion:
        parts.append("<p><b>Gaps that an alternative completion closes</b> (they may belong to "
                     "dcmg's completion of the paper, not to the paper): "
                     + "; ".join(f"<a href='#claim-{cid}'>{cid}</a> ({_e(', '.join(alts))})"
                                 for cid, alts in h.completion) + ".</p>")
    parts.append("</div>")
    return "".join(parts)


def _claims_table(r) -> str:
    rows = ["<tr><th>claim</th><th>where in the paper</th><th>the paper says</th><th>rule</th>"
            "<th>dcmg measures</th><th>verdict</th><th>reason</th></tr>"]
    for c in r.claims:
        detail = ""
        if c.checks:
            items = "".join(
                f"<li class='{_cls(REPRODUCED if ch.ok else NOT_REPRODUCED)}'>{_e(ch.label)}: "
                f"{_e(ch.measured)}{'' if ch.counts else ' <i>(reported, not counted)</i>'}</li>"
                for ch in c.checks)
            detail = (f"<details><summary>{sum(ch.counts for ch in c.checks)} counted, "
                      f"{sum(not ch.counts for ch in c.checks)} reported</summary><ul>{items}"
                      "</ul></details>")
        rows.append(f"<tr class='{_cls(c.verdict)}' id='claim-{c.id}'><td>{c.id}</td>"
                    f"<td>{_e(c.where)}</td><td>{_e(c.paper)}"
                    + (" <i>(hedged: scored as the possibility it states)</i>" if c.hedged else "")
                    + f"</td><td>{_e(c.rule)}</td>"
                    f"<td>{_e(c.measured)}{detail}</td><td class='verdict'>{c.verdict}</td>"
                    f"<td>{_e(c.reason)}</td></tr>")
    return "<table id='claims-table'>" + "".join(rows) + "</table>"


_SHORT = {REPRODUCED: "yes", NOT_REPRODUCED: "no", None: "n/a"}


def _sensitivity(r) -> str:
    s = r.sensitivity
    if s is None:
        return "<p>Not run.</p>"
    if not s.claims:
        return "<p>Every checkable claim is reproduced: nothing to rerun.</p>"
    alts = s.alternatives
    head = "<tr><th>claim</th>" + "".join(f"<th>{_e(a.id)}</th>" for a in alts) + \
        "<th>reproduced under</th></tr>"
    rows = [head]
    for c in s.claims:
        cells = []
        for a in alts:
            v = s.table[c.id].get(a.id)
            cells.append(f"<td class='{_cls(v)}'>{_SHORT.get(v, v)}</td>")
        under = s.reproduced_under(c.id)
        rows.append(f"<tr><td><a href='#claim-{c.id}'>{c.id}</a></td>{''.join(cells)}"
                    f"<td>{_e(', '.join(under)) or 'none'}</td></tr>")
    errs = "".join(f"<li>{_e(study)} under {_e(alt)}: {_e(msg)}</li>"
                   for (study, alt), msg in s.errors.items())
    errs = f"<p>Reruns without a result:</p><ul>{errs}</ul>" if errs else ""
    legend = ("<table><tr><th>alternative</th><th>the open choice</th><th>value</th>"
              "<th>why it is plausible</th></tr>" + "".join(
                  f"<tr><td>{_e(a.id)}</td><td>{_e(a.choice)}</td><td>{_e(a.value)}</td>"
                  f"<td>{_e(a.source)}</td></tr>" for a in alts) + "</table>")
    return ("<p>Each claim dcmg does not reproduce, rerun with one choice the paper leaves open "
            "changed at a time (dcmg's completion is in docs/model.md). A cell says whether the "
            "claim is reproduced under that alternative: yes, no, n/a (the choice does not enter "
            "the claim) or no result (the rerun failed, listed below). Certificates are rerun on "
            "the line and the sweeps with the baseline's witness first, and only if Assumption 4 "
            "holds there with the coarse search"
            + ("; a pass there is confirmed on the full grid" if not r.quick else
               " (quick run: passes are not confirmed on the full grid)") + ".</p>"
            "<table id='sensitivity-table'>" + "".join(rows) + "</table>" + errs + legend)


def _summary(f, g, k: int) -> str:
    title = getattr(getattr(g.layout, "title", None), "text", None)
    n = len(f.interactive)
    return ("Interactive version" + (f" {k + 1} of {n}" if n > 1 else "")
            + (f": {title}" if title and n > 1 else "") + " (zoom, hover, toggle units)")


def write_report(r, out, progress=None) -> list[Path]:
    """Write ``index.html``, ``figures/*.png|pdf``, ``tables/*.csv``, ``claims.csv``,
    ``sensitivity.csv``, ``report.json``."""
    out = Path(out)
    n_fig = len(r.figures)

    def tick(k):
        if progress is not None:
            progress("writing the report", k, n_fig + 1)

    tick(0)
    paths = []
    claims = r.claims_frame()
    h = r.headline
    run = {"version": _versions(), "quick": r.quick, "settings": r.settings,
           "timings_s": {k: round(v, 2) for k, v in r.timings.items()},
           "written": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), "verdicts": h.counts}
    parts = ["<h1>A reproduction attempt with dcmg</h1>",
             f"<p><i>{_e(PAPER)}</i>, its Case Studies 1-4, checked statement by statement with "
             "open software. Each statement of the paper that can be checked is set beside what "
             "dcmg measures, with the rule (and its thresholds) that turns the measurement into a "
             "verdict; the paper's gaps are completed as documented in docs/model.md of the dcmg "
             "repository, and the sensitivity table shows how each unreproduced verdict moves "
             "under the other plausible completions.</p>",
             conclusion_html(r),
             f"<h2 id='claims'>Claims ({len(r.claims)})</h2>",
             f"<p>Of the paper's {h.total}: {h.counts[REPRODUCED]} {REPRODUCED}, "
             f"{h.counts[NOT_REPRODUCED]} {NOT_REPRODUCED}, {h.counts[NOT_CHECKABLE]} "
             f"{NOT_CHECKABLE}. {_e(r.sources_summary())} Where the paper speaks of several events "
             "the verdict needs each of them (open a row's detail for the per-event checks); "
             "windows the paper does not speak of are reported, not counted.</p>",
             _claims_table(r),
             "<h2 id='sensitivity'>Assumption sensitivity</h2>", _sensitivity(r)]
    for cs in dict.fromkeys([f.case_study for f in r.figures] + [t.case_study for t in r.tables]):
        parts.append(f"<h2 id='{cs}'>{_e(_TITLES.get(cs, cs))}</h2>")
        for f in (f for f in r.figures if f.case_study == cs):
            tick(r.figures.index(f))
            png = _png(f.fig)          # one rendering, embedded and written
            b64 = base64.b64encode(png).decode("ascii")
            paths.append(write_bytes(out / "figures" / f"{f.id}.png", png))
            paths += save_figures(f.fig, out / "figures" / f"{f.id}.pdf")
            parts.append(f"<figure id='{f.id}'><img alt='{_e(f.title)}' "
                         f"src='data:image/png;base64,{b64}'><figcaption><b>{_e(f.title)}."
                         f"</b> {_e(f.caption)} (<a href='figures/{f.id}.png'>PNG</a>, "
                         f"<a href='figures/{f.id}.pdf'>PDF</a>)</figcaption>"
                         + "".join(lazy_figure(g, f"{f.id}-interactive-{k}", _summary(f, g, k))
                                   for k, g in enumerate(f.interactive)) + "</figure>")
        for t in (t for t in r.tables if t.case_study == cs):
            paths.append(write_frame(t.frame.set_index(t.frame.columns[0]),
                                     out / "tables" / f"{t.id}.csv"))
            parts.append(f"<h3>{_e(t.title)}</h3><p>{_e(t.caption)} "
                         f"(<a href='tables/{t.id}.csv'>CSV</a>)</p>" + _frame_html(t.frame))
    parts.append("<h2 id='vocabulary'>Vocabulary</h2><p>The paper's qualitative words, each with "
                 "the one quantitative meaning every rule above uses.</p>"
                 + _kv_table(VOCABULARY, "the paper says", "dcmg tests"))
    timings = {k: f"{v:.1f} s" for k, v in r.timings.items()}
    settings = {k: (v if isinstance(v, str) else to_json(v, indent=None))
                for k, v in r.settings.items()}
    parts.append("<h2 id='run'>Run</h2>"
                 + _kv_table({**run["version"], "quick": r.quick, "written": run["written"]},
                             "software", "version")
                 + _kv_table(settings, "setting", "value") + _kv_table(timings, "step", "time"))
    js = (f"<script type='text/javascript'>{plotly_js()}</script>{LAZY_SCRIPT}"
          if any(f.interactive for f in r.figures) else "")
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>dcmg: a "
            f"reproduction attempt</title><style>{_CSS}</style><script>{_SCRIPT}</script>{js}"
            "</head>"
            "<body>" + "\n".join(parts) + "</body></html>")
    paths.append(write_frame(claims.set_index("id"), out / "claims.csv"))
    if r.sensitivity is not None and r.sensitivity.claims:
        paths.append(write_frame(r.sensitivity.to_frame().set_index("claim"), out / "sensitivity.csv"))
    sens = ({c: dict(v) for c, v in r.sensitivity.table.items()} if r.sensitivity else None)
    paths.append(write_text(out / "report.json", to_json({
        **run, "headline": {"summary": h.summary(), "sources": r.sources_summary(),
                            "findings": h.findings,
                            "completion": h.completion, "paper": h.paper},
        "claims": claims.to_dict("records"), "sensitivity": sens})))
    paths.append(write_text(out / "index.html", page))
    tick(n_fig + 1)
    return paths
