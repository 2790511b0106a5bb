"""The refactoring snapshot tool (tools/snapshots.py): its comparison finds every kind of change.
Whether today's code matches the stored snapshot is checked by running the tool (a snapshot is
valid for one machine and one set of library versions), not here."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("snapshots", ROOT / "tools" / "snapshots.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_comparison_finds_one_ulp_a_shape_a_missing_entry_and_an_error_kind():
    tool = _tool()
    old = {"a": np.array([1.0, np.nan, 3.0]), "b": np.zeros((2, 2)), "c": np.array(1.0),
           "d/error": np.asarray("SolverError")}
    assert tool.compare(old, dict(old), exact=True) == []
    ulp = dict(old, a=np.array([1.0, np.nan, np.nextafter(3.0, 4.0)]))
    assert tool.compare(old, ulp, exact=True) and not tool.compare(old, ulp, exact=False)
    assert tool.compare(old, dict(old, a=np.array([1.0, np.nan, 3.0 * (1 + 1e-9)])), exact=False)
    assert tool.compare(old, dict(old, b=np.zeros((2, 3))), exact=False)
    assert tool.compare(old, {k: v for k, v in old.items() if k != "c"}, exact=False)
    assert tool.compare(old, dict(old, **{"d/error": np.asarray("InputError")}), exact=False)
    # a layout that drops trailing states the old one held at zero (droop's unused slots) keeps
    # the rest; dropping a state that was not zero is a difference
    y = np.array([[1.0, 2.0, 0.0, 0.0], [3.0, 4.0, 0.0, 0.0]])
    assert tool.compare({"y": y}, {"y": y[:, :2]}, exact=True) == []
    assert tool.compare({"y": y}, {"y": y[:, :1]}, exact=True)


def test_the_stored_snapshot_covers_every_component_family():
    with np.load(ROOT / "tests" / "data" / "snapshots-issue-25.npz") as f:
        keys = set(f.files)
    for label in ("paper4-s4", "paper4-pi", "paper4-droop", "paper4-secondary",
                  "paper4-predecessor", "paper4-cpl", "paper4-averaged", "ieee33"):
        assert f"{label}/trajectory" in keys, label
    assert "paper4-s4/equilibrium/jacobian" in keys and "paper4-s4/certificate/random/S" in keys
