"""Shared helpers: small hand-made and random grids as raw case dictionaries."""

from __future__ import annotations

import copy
import os
import shutil

import numpy as np
import pytest

from dcmg.casefile import build_case, load_case
from dcmg.cases import builtin_raw

SCHEMES = ["1", "2", "3", "4", "5", "pi"]


@pytest.fixture(autouse=True, scope="session")
def _working_directory_untouched():
    """No test may leave files in the directory the suite runs from (outputs go to tmp_path)."""
    before = set(os.listdir("."))
    yield
    new = sorted(set(os.listdir(".")) - before - {".pytest_cache", ".hypothesis", "__pycache__"})
    assert not new, f"tests wrote into the working directory: {new}"


def grid_raw(n_bus: int, lines: list[tuple[int, int]], dg_buses: list[int],
             comm: list[tuple[int, int]] | None = None, seed: int = 0, controller=None,
             events=None, t_end: float = 5.0) -> dict:
    """A raw case: buses B0.., lines L0.., DGs G0.. on ``dg_buses``, one ZI load per bus."""
    rng = np.random.default_rng(seed)
    n_dg = len(dg_buses)
    if comm is None:
        comm = [(i, i + 1) for i in range(n_dg - 1)]
    raw = {
        "case": {"name": "grid", "description": "test grid", "V_n": 48.0},
        "bus": [{"name": f"B{k}", "C": float(rng.uniform(1e-3, 3e-3))} for k in range(n_bus)],
        "line": [{"name": f"L{j}", "from": f"B{a}", "to": f"B{b}",
                  "R": float(rng.uniform(0.05, 0.4)), "L": float(rng.uniform(1e-4, 6e-4))}
                 for j, (a, b) in enumerate(lines)],
        "dg": [{"name": f"G{i}", "bus": f"B{k}", "I_rated": float(rng.uniform(4, 15)),
                "R": float(rng.uniform(0.05, 0.1)), "L": float(rng.uniform(5e-5, 2e-4))}
               for i, k in enumerate(dg_buses)],
        "load": [{"name": f"D{k}", "bus": f"B{k}", "G": float(rng.uniform(0.02, 0.2)),
                  "I_cte": float(rng.uniform(0.0, 1.5))} for k in range(n_bus)],
        "communication": {"links": [[f"G{a}", f"G{b}"] for a, b in comm]},
        "controller": {"alpha": 1e-11, "B_v": 1e-5, "B_zeta": 1e-3, **(controller or {})},
        "scenario": {"t_end": t_end},
        "event": events or [],
    }
    return raw


def nodal_admittance(raw: dict) -> tuple[np.ndarray, np.ndarray, dict]:
    """The bus admittance matrix of a raw case's lines and load conductances, the loads' constant
    currents per bus and the bus index by name: dense, from the raw tables (an independent
    reference for the model's network)."""
    k = {b["name"]: q for q, b in enumerate(raw["bus"])}
    n = len(k)
    Y = np.zeros((n, n))
    for ln in raw["line"]:
        a, b, g = k[ln["from"]], k[ln["to"]], 1.0 / ln["R"]
        Y[a, a] += g
        Y[b, b] += g
        Y[a, b] -= g
        Y[b, a] -= g
    I_cte = np.zeros(n)
    for ld in raw["load"]:
        Y[k[ld["bus"]], k[ld["bus"]]] += ld["G"]
        I_cte[k[ld["bus"]]] += ld["I_cte"]
    return Y, I_cte, k


def case_of(raw: dict, **kw):
    return build_case(copy.deepcopy(raw), "<test>", **kw)


@pytest.fixture(scope="session")
def paper4_raw():
    return builtin_raw("paper4")


@pytest.fixture(scope="session")
def paper4_cases():
    return {s: load_case("paper4", scheme=s) for s in SCHEMES}


def random_grid(n_bus: int, extra: int, seed: int):
    """A random connected grid of ``n_bus`` buses (a random tree plus ``extra`` chords), DGs on a
    random subset of the buses, a path communication graph: ``(raw, lines, dg_buses)``."""
    rng = np.random.default_rng(seed)
    lines = [(k, int(rng.integers(0, k))) for k in range(1, n_bus)]
    for _ in range(extra if n_bus > 1 else 0):
        a, b = rng.choice(n_bus, 2, replace=False)
        lines.append((int(b), int(a)))
    dg_buses = sorted(rng.choice(n_bus, int(rng.integers(1, n_bus + 1)), replace=False).tolist())
    comm = [(i, i + 1) for i in range(len(dg_buses) - 1)]
    return grid_raw(n_bus, lines, dg_buses, comm=comm, seed=seed), lines, dg_buses


def chromium_path() -> str:
    """The headless browser (Debian's chromium in CI): a skip where there is none, a failure
    where DCMG_REQUIRE_BROWSER says there must be one."""
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(n)), None)
    if exe is None:
        if os.environ.get("DCMG_REQUIRE_BROWSER"):
            pytest.fail("DCMG_REQUIRE_BROWSER is set but no chromium was found")
        pytest.skip("no chromium on this machine (.ci/run installs Debian's)")
    return exe


#: Chromium's flags on a machine without a network (no background connections)
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]


@pytest.fixture(scope="module")
def browser():
    exe = chromium_path()
    try:
        import playwright.sync_api as sync
    except ImportError:
        if os.environ.get("DCMG_REQUIRE_BROWSER"):
            pytest.fail("DCMG_REQUIRE_BROWSER is set but playwright is not installed")
        pytest.skip("playwright is not installed (the test extra has it)")
    with sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


def open_page(browser, path, ready: str = "document.body.getAttribute('data-plots') !== null"):
    """The page at ``path`` opened (until the script ``ready`` is true), with every console error,
    uncaught exception and request that leaves the machine (the pages work offline) recorded."""
    pg = browser.new_page(viewport={"width": 1300, "height": 1000})
    errors = []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("request", lambda q: None if q.url.startswith(
        ("file:", "data:", "blob:", "http://127.0.0.1", "http://localhost"))
        else errors.append(f"request to {q.url}"))
    pg.goto(path.as_uri())
    pg.wait_for_function(ready, timeout=60_000)
    return pg, errors
