"""dcmg reproduce: the quick report's structure and its internal consistency (claims, checks,
verdicts, sensitivity, headline), determinism, the CLI and a headless-browser render.

No verdict of the run is asserted: the rules are tested on constructed inputs in
test_paper_rules.py; here every claim must obey its own rule and the page must say what the claims
say.
"""

import json
import re
import subprocess
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.paper.claims import VERDICTS, verdict_of_checks
from dcmg.paper.context import alternatives
from dcmg.paper.sensitivity import NO_RESULT
from dcmg.reproduce import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, reproduce


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    r = reproduce(str(out), quick=True)
    return r, out


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.rows, self.sens_rows, self.imgs, self._in, self.text = {}, 0, 0, None, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("id") in ("claims-table", "sensitivity-table"):
            self._in = a["id"]
        if tag == "tr" and self._in == "claims-table" and a.get("id"):
            self.rows[a["id"].removeprefix("claim-")] = a.get("class")
        if tag == "tr" and self._in == "sensitivity-table":
            self.sens_rows += 1
        if tag == "img":
            self.imgs += 1

    def handle_endtag(self, tag):
        if tag == "table":
            self._in = None

    def handle_data(self, data):
        self.text.append(data)


def test_every_claim_obeys_its_own_rule(report):
    r, _ = report
    ids = [c.id for c in r.claims]
    assert len(ids) == len(set(ids)) >= 30
    assert {c.case_study for c in r.paper_claims} == {"CS1", "CS2", "CS3", "CS4", "GES", "INTRO"}
    for c in r.paper_claims:
        assert c.verdict in VERDICTS
        assert c.where.startswith(("Sec. V", "Sec. I")) and c.paper and c.rule and c.measured
        figs = re.findall(r"Fig\. (\d+)", c.where)
        assert all(f in "3456" for f in figs), c.where        # the paper's own figure numbers
        counted = [ch for ch in c.checks if ch.counts]
        if counted and c.verdict != NOT_CHECKABLE:
            assert c.verdict == verdict_of_checks(c.checks), c.id
        if c.verdict == NOT_REPRODUCED:
            assert c.reason, c.id                              # says why
        if c.verdict == REPRODUCED:
            assert not c.reason and not c.finding, c.id        # no reason whose condition fails
        if c.finding:
            assert c.key and c.verdict == NOT_REPRODUCED, c.id
        assert "NOTES" not in " ".join([c.paper, c.rule, c.measured, c.reason, c.finding])


def test_sensitivity_covers_every_unreproduced_claim(report):
    r, _ = report
    s = r.sensitivity
    bad = {c.id for c in r.paper_claims if c.verdict == NOT_REPRODUCED and c.study}
    assert {c.id for c in s.claims} == bad
    ids = {a.id for a in alternatives()}
    allowed = {REPRODUCED, NOT_REPRODUCED, NO_RESULT, None}
    study = {c.id: c.study for c in r.paper_claims}
    covered = {st for a in alternatives() for st in a.studies}
    for cid in bad:
        row = s.table[cid]
        assert set(row) <= ids and set(row.values()) <= allowed
        # some alternative applies to every claim of a study the paper's open choices reach (the
        # introduction's comparison rests on no completion of the paper: none applies there)
        assert any(v is not None for v in row.values()) == (study[cid] in covered), cid
    h = r.headline
    assert sorted([c for c, _ in h.completion] + h.paper) == sorted(
        c.id for c in r.paper_claims if c.verdict == NOT_REPRODUCED)
    for cid, alts in h.completion:
        assert alts == s.reproduced_under(cid) and alts


def test_quick_report_files_and_page(report):
    r, out = report
    claims = pd.read_csv(out / "claims.csv")
    assert list(claims.id) == [c.id for c in r.claims]
    assert set(claims.columns) >= {"id", "case_study", "where", "paper", "rule", "measured",
                                   "verdict", "reason", "checks"}
    for f in r.figures:
        assert (out / "figures" / f"{f.id}.png").stat().st_size > 0
        assert (out / "figures" / f"{f.id}.pdf").stat().st_size > 0
        assert re.match(r"(Fig\. [3-6]|dcmg's reading of Fig\. 5|Beyond the paper|Theorem 2, "
                        r"probed|Benchmark grid|The existence condition)", f.title)
    for t in r.tables:
        df = pd.read_csv(out / "tables" / f"{t.id}.csv")
        assert len(df) == len(t.frame)
    page = (out / "index.html").read_text()
    p = _Page()
    p.feed(page)
    text = " ".join(p.text)
    # the title says what the page is, not its outcome; the conclusion is computed from the claims
    title = re.search(r"<h1>(.*?)</h1>", page).group(1)
    assert "attempt" in title and "reproduced" not in title
    h = r.headline
    assert h.summary() in text
    n = {v: sum(c.verdict == v for c in r.paper_claims) for v in VERDICTS}
    assert f"{n[REPRODUCED]} reproduced, {n[NOT_REPRODUCED]} not reproduced, " \
           f"{n[NOT_CHECKABLE]} not checkable" in text
    for _, sentence, _ in h.findings:
        assert sentence in text
    assert p.rows == {c.id: c.verdict.replace(" ", "-") for c in r.claims}
    assert p.sens_rows == len(r.sensitivity.claims) + 1
    assert p.imgs == len(r.figures) and "src='data:image/png;base64," in page
    from dcmg.plotting.web import plotly_js

    own = page.replace(plotly_js(), "")          # plotly.js's code names URLs it never fetches here
    assert "http://" not in own and "https://" not in own   # self-contained, readable offline
    assert "NOTES" not in page and "docs/model.md" in page
    d = json.loads((out / "report.json").read_text())
    assert d["quick"] is True and d["headline"]["summary"] == h.summary()
    assert (out / "sensitivity.csv").exists() == bool(r.sensitivity.claims)


def test_deterministic():
    a = reproduce(None, only=["CS3"], quick=True, sensitivity=False).claims_frame()
    b = reproduce(None, only=["cs3"], quick=True, sensitivity=False).claims_frame()
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(InputError, match="unknown case study"):
        reproduce(None, only=["CS9"])


def test_cli_reproduce(tmp_path):
    r = CliRunner().invoke(cli, ["reproduce", "--only", "CS3", "--quick", "--no-sensitivity",
                                 "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert "statements of the paper" in r.output and (tmp_path / "index.html").exists()
    assert "CS3 sweep of tau_p = tau_d" in r.output                 # a line per finished step
    r = CliRunner().invoke(cli, ["reproduce", "--only", "CS7"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    f = tmp_path / "a-file"
    f.write_text("x")
    r = CliRunner().invoke(cli, ["reproduce", "--quick", "--out", str(f)])
    assert r.exit_code == 2 and "--out" in r.output and "Traceback" not in r.output


def test_report_renders_in_a_headless_browser(report, tmp_path):
    from .conftest import CHROMIUM_ARGS, chromium_path

    exe = chromium_path()
    r, out = report
    cmd = [exe, "--headless", *CHROMIUM_ARGS, f"--user-data-dir={tmp_path / 'profile'}",
           "--virtual-time-budget=5000", "--dump-dom", (out / "index.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    n = len(r.figures)
    assert f'data-figures="{n}/{n}"' in dom, dom[:300]
    assert not re.search(r"<body[^>]*data-errors=", dom)


def test_reports_interactive_figures_draw_in_chromium_without_errors(report, browser):
    """Every interactive figure of the report draws when its section opens, with the page's one
    copy of plotly.js, and the page raises no console error; its size is its PNGs plus the
    stated limit of its series."""
    from dcmg.plotting import page_limit

    from .conftest import open_page

    r, out = report
    html = (out / "index.html").read_text()
    n = sum(len(f.interactive) for f in r.figures)
    assert n >= 5 and html.count("class='interactive'") == n
    assert html.count("<script type='text/javascript'>") == 1          # plotly.js once
    pngs = sum(p.stat().st_size for p in (out / "figures").glob("*.png"))
    traces = [t for f in r.figures for g in f.interactive for t in g.data]
    series = sum(1 for t in traces if t.mode != "markers")
    points = sum(len(t.x) for t in traces if t.mode == "markers")
    assert len(html.encode()) <= 4 / 3 * pngs + page_limit(series, n_points=points)
    pg, errors = open_page(browser, out / "index.html", "document.readyState === 'complete'")
    summaries = pg.locator("details.interactive > summary")
    assert summaries.count() == n
    for k in range(n):
        summaries.nth(k).click()
    pg.wait_for_function(f"document.body.getAttribute('data-lazy-drawn') === '{n}'",
                         timeout=120_000)
    drawn = pg.evaluate("Array.from(document.querySelectorAll('.lazy-plot'))"
                        ".filter(g => g._fullLayout && g.data.length > 0).length")
    assert drawn == n
    assert not errors, errors
    pg.close()


def test_beyond_the_paper_section(report):
    """The constant-power section reports measurements, not claims: a figure and a table per
    scheme and share, and the stability verdicts it shows agree with its own nudged runs."""
    r, out = report
    assert not [c for c in r.claims if c.case_study == "BEYOND"]
    figs = [f for f in r.figures if f.case_study == "BEYOND"]
    tabs = [t for t in r.tables if t.case_study == "BEYOND"]
    assert figs and tabs
    df = tabs[0].frame
    assert set(df["scheme"]) == {"4", "5", "pi"}
    assert (df["stable"] == ~df["departs when nudged"].astype(bool)).all()
    assert "Beyond the paper" in (out / "index.html").read_text()
    cv = next(t.frame for t in tabs if t.id == "beyond_converters")
    assert set(cv["scheme"]) == {"4", "5", "pi"}
    # a voltage loop three decades faster than tau is invisible on the fast subsystem's time
    # scale, and a separation limit found on the grid lies below the default bandwidth
    assert np.allclose(cv["epsilon at f_v = 100 Hz [s]"], cv["epsilon zero-order [s]"], rtol=1e-2)
    lims = [x for x in cv["separation limit [Hz]"] if x != "none"]
    assert all(0.01 <= x < 100.0 for x in lims)
    dl = next(t.frame for t in tabs if t.id == "beyond_delay")
    assert {"paper4 Scheme 4", "paper4 Scheme 5", "paper4 Scheme pi", "ieee33"} <= set(dl["case"])
    found = dl["delay margin [s]"].astype(str).str.match(r"^[0-9.]")
    # a margin found is checked by simulation on both sides; none found: stable at the largest
    assert all(a in ("yes / yes",) for a in dl.loc[found, "simulation agrees (0.9x / 1.1x)"])
    assert (dl.loc[~found, "stable at the largest delay, max Re [1/s]"] < 0).all()
    ls = next(t.frame for t in tabs if t.id == "beyond_loss")
    assert ls["u in band"].all()              # the tanh bounds u whatever the links do


def test_benchmark_grids_section(report):
    """The benchmark grids' claims follow their rules and stay out of the paper's headline; the
    magnitude form of the existence condition, which the contraction argument proves sufficient,
    must be conservative and hold dcmg's equilibrium in every reported check."""
    r, out = report
    grid = [c for c in r.claims if c.case_study == "FIELD"]
    assert {c.id for c in grid} >= {"field_closed_form", "field_pnp_steady_state",
                                    "field_pnp_stability", "field_existence_interval"}
    assert not {c.id for c in grid} & {c.id for c in r.paper_claims}
    assert r.headline.total == len(r.paper_claims)
    for c in grid:
        assert c.verdict in VERDICTS and c.paper and c.rule and c.measured and not c.finding
        if c.verdict != NOT_CHECKABLE:
            assert c.verdict == verdict_of_checks(c.checks), c.id
        if c.verdict == NOT_REPRODUCED:
            assert c.reason, c.id
    c = next(x for x in grid if x.id == "field_existence_interval")
    beside = [ch for ch in c.checks if not ch.counts]
    assert beside and all(ch.ok for ch in beside)
    assert r.sources_summary() in " ".join(_text(out / "index.html"))
    assert {t.id for t in r.tables} >= {"field_comparison", "field_existence"}


def _text(path):
    p = _Page()
    p.feed(path.read_text())
    return p.text
