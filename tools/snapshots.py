"""Snapshots of dcmg's numbers before a refactor, and the check that a refactor kept them.

Issue 25 (one component protocol) moves every controller, load and converter onto one module each
and must leave the numbers bit-identical: equilibria, Jacobians at them, eigenvalues, trajectories
and certificate arrays. This tool records them (``make``) on the code before the change and
compares (``check``) the code after it, entry by entry: identical bits, or the largest relative
difference. It is a refactoring invariant, not a statement about the physics (the tests assert
that); a snapshot is valid for one machine and one set of library versions.

    python tools/snapshots.py make tests/data/snapshots-issue-25.npz
    python tools/snapshots.py check tests/data/snapshots-issue-25.npz [--exact]
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np

#: (label, case, scheme, overrides): every controller family, a load model and a converter model
CASES = [
    ("paper4-s1", "paper4", "1", {}),
    ("paper4-s4", "paper4", "4", {}),
    ("paper4-s5", "paper4", "5", {}),
    ("paper4-pi", "paper4", "pi", {}),
    ("paper4-predecessor", "paper4", "4", {"controller.type": "predecessor"}),
    ("paper4-droop", "paper4", "4", {"controller.type": "droop"}),
    ("paper4-secondary", "paper4", "4", {"controller.type": "secondary"}),
    ("paper4-cpl", "paper4", "4", {"load.Load1.P": 300.0, "load.Load3.P": 200.0}),
    ("paper4-averaged", "paper4", "4", {"converter.model": "averaged"}),
    ("ieee33", "ieee33", None, {}),
]
#: output times of the snapshot trajectories [s] (through the activation and the first event)
T_EVAL = np.linspace(0.0, 12.0, 241)


def record() -> dict[str, np.ndarray]:
    """Every snapshot entry, by name."""
    import dcmg
    from dcmg.model import Model

    out: dict[str, np.ndarray] = {}

    def attempt(key: str, fn) -> None:
        """Record ``fn()``'s arrays under ``key``, or the kind of error it ends in (a refactor
        must keep that too)."""
        try:
            for k, v in fn().items():
                out[f"{key}{k}"] = np.asarray(v)
        except dcmg.DcmgError as e:
            out[f"{key}/error"] = np.asarray(type(e).__name__)

    for label, name, scheme, over in CASES:
        case = dcmg.load_case(name, scheme=scheme, overrides=over)

        def equilibrium(case=case):
            eq = dcmg.equilibrium(case, loadability=False)
            m = Model(eq.case.network, eq.case.controller, eq.op)
            return {"": eq.y, "/jacobian": m.jac(0.0, eq.y).toarray()}

        def certificate(case=case):
            cert = dcmg.certify(case, points=21, samples=20, search=False)
            if not cert.applicable:
                return {"/not_applicable": True}
            return {f"/{s}/{k}": r[k] for s, r in cert.results.items()
                    for k in ("lam", "S", "min_eig", "dd_margin") if k in r}

        attempt(f"{label}/equilibrium", equilibrium)
        attempt(f"{label}/eigenvalues", lambda case=case: {"": np.sort_complex(
            dcmg.eig(case).eigenvalues)})
        attempt(f"{label}/trajectory", lambda case=case: {"": dcmg.simulate(
            case, t_end=12.0, t_eval=T_EVAL).y})
        attempt(f"{label}/certificate", certificate)
    return out


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Identical entries (NaN equal to NaN for numbers)."""
    numeric = a.dtype.kind in "fc" and b.dtype.kind in "fc"
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=numeric))


def without_held_zeros(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """``a`` cut to ``b``'s shape when what is cut is all zero: the states a layout no longer
    carries (issue 25 lays out only the controller states the case's controllers have, where the
    old layout held three zero slots per DG for droop). None when that is not so."""
    if a.ndim != b.ndim or any(m < n for m, n in zip(a.shape, b.shape, strict=True)):
        return None
    keep = tuple(slice(0, n) for n in b.shape)
    rest = a.copy()
    rest[keep] = 0
    return a[keep] if not np.any(rest) else None


def compare(old: dict, new: dict, exact: bool) -> list[str]:
    """The entries that differ (missing, another shape, other bits or beyond 1e-12 relative); an
    entry whose new shape drops only trailing all-zero (held) states is compared on the rest."""
    bad = []
    for key in sorted(set(old) | set(new)):
        if key not in old or key not in new:
            bad.append(f"{key}: only in the {'snapshot' if key in old else 'new run'}")
            continue
        a, b = np.asarray(old[key]), np.asarray(new[key])
        if a.shape != b.shape and a.dtype.kind in "fc":
            cut = without_held_zeros(a, b)
            if cut is not None:
                print(f"  {key}: {a.shape} -> {b.shape}, the states dropped all zero")
                a = cut
        if a.shape != b.shape:
            bad.append(f"{key}: shape {a.shape} -> {b.shape}")
        elif not same(a, b):
            if a.dtype.kind not in "fciub":
                bad.append(f"{key}: {a} -> {b}")
                continue
            scale = np.maximum(np.abs(a), np.finfo(float).tiny)
            rel = float(np.nanmax(np.abs(a - b) / scale))
            if exact or not rel <= 1e-12:
                bad.append(f"{key}: largest relative difference {rel:.3g}")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=["make", "check"])
    ap.add_argument("file")
    ap.add_argument("--exact", action="store_true", help="require identical bits (check)")
    a = ap.parse_args(argv)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        new = record()
    if a.action == "make":
        np.savez_compressed(a.file, **new)
        print(f"{a.file}: {len(new)} entries")
        return 0
    with np.load(a.file) as f:
        old = {k: f[k] for k in f.files}
    bad = compare(old, new, a.exact)
    n_same = len([k for k in old if k in new]) - len([b for b in bad if "only in" not in b])
    print(f"{len(old)} entries: {n_same} bit-identical, {len(bad)} differing")
    for line in bad:
        print("  " + line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
