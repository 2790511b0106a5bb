"""dcmg reproduce: the quick report, its claims table, determinism, and a headless-browser render."""

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser

import pandas as pd
import pytest
from click.testing import CliRunner

from dcmg.cli import cli
from dcmg.errors import InputError
from dcmg.reproduce import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, reproduce


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    r = reproduce(str(out), quick=True)
    return r, out


class _Rows(HTMLParser):
    def __init__(self):
        super().__init__()
        self.rows, self._in, self.imgs = [], False, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("id") == "claims-table":
            self._in = True
        if tag == "tr" and self._in:
            self.rows.append(a.get("class"))
        if tag == "img":
            self.imgs += 1

    def handle_endtag(self, tag):
        if tag == "table":
            self._in = False


def test_quick_report_files_and_claims(report):
    r, out = report
    claims = pd.read_csv(out / "claims.csv")
    assert set(claims.columns) >= {"id", "case_study", "paper", "measured", "verdict", "rule", "reason"}
    assert claims.id.is_unique and len(claims) >= 20
    assert set(claims.case_study) == {"CS1", "CS2", "CS3", "CS4"}
    assert set(claims.verdict) <= {REPRODUCED, NOT_REPRODUCED, NOT_CHECKABLE}
    # every verdict that is not a reproduction says why
    assert claims[claims.verdict == NOT_REPRODUCED].reason.notna().all()
    # findings that do not depend on the quick settings
    v = claims.set_index("id").verdict
    assert v["cs3_equilibrium"] == REPRODUCED and v["cs2_containment_4"] == REPRODUCED
    assert v["cs1_scheme1"] == REPRODUCED and v["cs1_scheme5"] == NOT_REPRODUCED
    for f in r.figures:
        assert (out / "figures" / f"{f.id}.png").stat().st_size > 0
        assert (out / "figures" / f"{f.id}.pdf").stat().st_size > 0
    for t in r.tables:
        assert (out / "tables" / f"{t.id}.csv").exists()
    page = (out / "index.html").read_text()
    p = _Rows()
    p.feed(page)
    assert len(p.rows) - 1 == len(claims)  # header row + one per claim
    assert p.imgs == len(r.figures) and "src='data:image/png;base64," in page
    assert "http://" not in page and "https://" not in page  # self-contained, readable offline
    assert "&quot;quick&quot;: true" in page and "&quot;timings_s&quot;" in page


def test_deterministic():
    a = reproduce(None, only=["CS3"], quick=True).claims_frame()
    b = reproduce(None, only=["cs3"], quick=True).claims_frame()
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(InputError, match="unknown case study"):
        reproduce(None, only=["CS9"])


def test_cli_reproduce_only(tmp_path):
    r = CliRunner().invoke(cli, ["reproduce", "--only", "CS3", "--quick", "--out", str(tmp_path)])
    assert r.exit_code == 0 and "claims:" in r.output
    assert (tmp_path / "index.html").exists()
    r = CliRunner().invoke(cli, ["reproduce", "--only", "CS7"])
    assert r.exit_code == 2


def _browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


def test_report_renders_in_a_headless_browser(report, tmp_path):
    exe = _browser()
    if exe is None:
        if os.environ.get("DCMG_REQUIRE_BROWSER"):
            pytest.fail("DCMG_REQUIRE_BROWSER is set but no chromium was found")
        pytest.skip("no chromium on this machine (.ci/run installs Debian's)")
    r, out = report
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
           (out / "index.html").as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    n = len(r.figures)
    assert f'data-figures="{n}/{n}"' in dom, dom[:300]
    assert not re.search(r"<body[^>]*data-errors=", dom)
