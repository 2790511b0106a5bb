"""The report of ``dcmg reproduce``: one self-contained HTML page (figures embedded as PNG data,
readable offline) plus every figure as PNG and PDF and every table as CSV."""

from __future__ import annotations

import base64
import html
import io
import platform
from datetime import UTC, datetime
from pathlib import Path

from .io import save_figures, to_json, write_frame, write_text

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1180px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}
td,th{border:1px solid #ccc;padding:.25em .5em;vertical-align:top}th{background:#f3f3f3}
figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#444}
.reproduced{background:#e3f6e3}.not-reproduced{background:#fbe3e3}.not-checkable{background:#f1f1f1}
code{background:#f4f4f4;padding:0 .2em}
"""

# marks the page once every image has decoded, and records script errors: checked by the tests
_SCRIPT = """
window.addEventListener('error',function(e){document.body.setAttribute('data-errors',
 (document.body.getAttribute('data-errors')||'')+e.message+';');});
window.addEventListener('load',function(){var im=document.images,ok=0;
 for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}
 document.body.setAttribute('data-figures',ok+'/'+im.length);});
"""

_TITLES = {"CS1": "Case Study 1: parameter-setting schemes and Assumption 4",
           "CS2": "Case Study 2: control performance under the stability constraints",
           "CS3": "Case Study 3: small-signal stability analysis",
           "CS4": "Case Study 4: the modified IEEE 33-bus feeder"}


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _versions() -> dict:
    import matplotlib
    import numba
    import numpy
    import scipy

    from . import __version__

    return {"dcmg": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__,
            "matplotlib": matplotlib.__version__, "platform": platform.platform()}


def write_report(r, out) -> list[Path]:
    """Write ``index.html``, ``figures/*.png|pdf``, ``tables/*.csv``, ``claims.csv``,
    ``report.json``."""
    out = Path(out)
    paths = []
    parts = []
    claims = r.claims_frame()
    counts = claims.verdict.value_counts().to_dict() if len(claims) else {}
    run = {"version": _versions(), "quick": r.quick, "settings": r.settings,
           "timings_s": {k: round(v, 2) for k, v in r.timings.items()},
           "written": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), "verdicts": counts}
    parts.append("<h1>dcmg: the paper's results, reproduced with open software</h1>")
    parts.append("<p>Skaga, Sadabadi and Bergna-Diaz, <i>Large-Signal Stability Guarantees for a DC "
                 "Microgrid with Nested Nonlinear Distributed Control: The Slow Communication "
                 "Scenario</i>. Every result of the paper that can be checked is set beside the figure "
                 "dcmg measures; the verdicts follow from the rule stated with each claim, nothing "
                 "is forced to agree. Modelling gaps are filled as in <code>NOTES.md</code>.</p>")
    summ = ", ".join(f"{v} {k}" for k, v in counts.items())
    parts.append(f"<p><b>{len(claims)} claims:</b> {html.escape(summ)}.</p>")
    parts.append("<h2 id='claims'>Claims</h2>")
    rows = ["<tr><th>id</th><th>case study</th><th>the paper says</th><th>dcmg measures</th>"
            "<th>verdict</th><th>rule / most likely reason</th></tr>"]
    for c in r.claims:
        cls = c.verdict.replace(" ", "-")
        note = html.escape(c.rule) + (f"<br><b>reason:</b> {html.escape(c.reason)}" if c.reason else "")
        rows.append(f"<tr class='{cls}'><td>{c.id}</td><td>{c.case_study}</td>"
                    f"<td>{html.escape(c.paper)}</td><td>{html.escape(c.measured)}</td>"
                    f"<td class='verdict'>{c.verdict}</td><td>{note}</td></tr>")
    parts.append("<table id='claims-table'>" + "".join(rows) + "</table>")
    for cs in dict.fromkeys([f.case_study for f in r.figures] + [t.case_study for t in r.tables]):
        parts.append(f"<h2 id='{cs}'>{html.escape(_TITLES.get(cs, cs))}</h2>")
        for t in (t for t in r.tables if t.case_study == cs):
            paths.append(write_frame(t.frame, out / "tables" / f"{t.id}.csv"))
            parts.append(f"<h3>{html.escape(t.title)}</h3><p>{html.escape(t.caption)} "
                         f"(<a href='tables/{t.id}.csv'>CSV</a>)</p>"
                         + t.frame.to_html(float_format=lambda x: f"{x:.4g}", border=0))
        for f in (f for f in r.figures if f.case_study == cs):
            b64 = _png(f.fig)
            paths += save_figures(f.fig, out / "figures" / f"{f.id}.png", out / "figures" / f"{f.id}.pdf")
            parts.append(f"<figure id='{f.id}'><img alt='{html.escape(f.title)}' "
                         f"src='data:image/png;base64,{b64}'><figcaption><b>{html.escape(f.title)}."
                         f"</b> {html.escape(f.caption)} (<a href='figures/{f.id}.png'>PNG</a>, "
                         f"<a href='figures/{f.id}.pdf'>PDF</a>)</figcaption></figure>")
    parts.append("<h2 id='run'>Run</h2><pre>" + html.escape(to_json(run)) + "</pre>")
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>dcmg reproduce"
            f"</title><style>{_CSS}</style><script>{_SCRIPT}</script></head><body>"
            + "\n".join(parts) + "</body></html>")
    paths.append(write_frame(claims.set_index("id"), out / "claims.csv"))
    paths.append(write_text(out / "report.json", to_json({**run, "claims": claims.to_dict("records")})))
    paths.append(write_text(out / "index.html", page))
    return paths
