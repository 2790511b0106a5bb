"""Synthetic radial or meshed DC feeders of any size, for scaling studies.

Values are drawn to resemble the Baran & Wu feeder (12.66 kV): branch resistances 0.1-1.0 ohm with
X/R 0.5-1.2, loads 30-420 kW with Q/P 0.3-0.7 (converted to conductances as in
:mod:`dcmg.importers`). The tree grows like a feeder: each new bus hangs from the previous one with
probability 0.7, otherwise from a random earlier bus (a lateral). DGs sit on the root and on buses
spread evenly along the bus order, rated in total 1.6x the apparent load; ``meshed`` adds tie lines
of 0.5-2 ohm between random non-adjacent buses. The scenario: control from t = 1 s, the largest
load stepped x1.25 at half time.
"""

from __future__ import annotations

import numpy as np

from .case import require_number
from .errors import InputError
from .importers import Feeder, feeder_to_raw

#: the largest feeder generate makes, and the most tie lines
MAX_BUSES = 100_000
MAX_TIES = 100_000


def generate(buses: int, dgs: int, meshed: int = 0, seed: int = 0, t_end: float = 10.0,
             V_n: float = 12.66e3) -> dict:
    """A raw dcmg case of a synthetic feeder (see the module docstring)."""
    for name, val in (("buses", buses), ("dgs", dgs), ("meshed", meshed), ("seed", seed)):
        require_number(val, name, "generate", integer=True)
    require_number(t_end, "t_end", "generate")
    require_number(V_n, "V_n", "generate")
    if not (1 <= buses <= MAX_BUSES) or not (1 <= dgs <= buses) or meshed < 0:
        raise InputError(f"buses = {buses}, dgs = {dgs}, meshed = {meshed}: need 1 <= buses <= "
                         f"{MAX_BUSES}, 1 <= dgs <= buses and meshed >= 0")
    if meshed > max(0, buses * (buses - 1) // 2 - (buses - 1)):
        raise InputError(f"meshed = {meshed}: a {buses}-bus feeder has room for at most "
                         f"{max(0, buses * (buses - 1) // 2 - (buses - 1))} tie lines")
    if meshed > MAX_TIES:
        raise InputError(f"meshed = {meshed}: at most {MAX_TIES} tie lines")
    if seed < 0:
        raise InputError(f"seed = {seed}: must be >= 0")
    if not (2 < t_end <= 1e6) or not (1.0 <= V_n <= 1e6):
        raise InputError(f"t_end = {t_end!r}, V_n = {V_n!r}: need 2 s < t_end <= 1e6 s (control "
                         "starts at 1 s) and 1 V <= V_n <= 1 MV")
    rng = np.random.default_rng(seed)
    ids = list(range(1, buses + 1))
    edges = set()
    branches = []
    for k in range(2, buses + 1):
        parent = k - 1 if rng.random() < 0.7 else int(rng.integers(1, k))
        branches.append((parent, k))
        edges.add(frozenset((parent, k)))
    R = list(rng.uniform(0.1, 1.0, len(branches)))
    X = [r * x for r, x in zip(R, rng.uniform(0.5, 1.2, len(branches)), strict=True)]
    tries = 0
    added = 0
    while added < meshed and buses > 2 and tries < 100 * (meshed + 1):
        tries += 1
        a, b = (int(v) for v in rng.choice(ids, 2, replace=False))
        if frozenset((a, b)) in edges:
            continue
        edges.add(frozenset((a, b)))
        branches.append((a, b))
        r = float(rng.uniform(0.5, 2.0))
        R.append(r)
        X.append(r)
        added += 1
    if added < meshed:
        raise InputError(f"meshed = {meshed}: only {added} extra lines fit in {buses} buses")
    P = rng.uniform(30e3, 420e3, buses)
    if buses > 1:
        P[0] = 0.0  # the root (substation) bus carries no load, as in Baran & Wu
    Q = P * rng.uniform(0.3, 0.7, buses)
    f = Feeder(name=f"synthetic{buses}", V_n=V_n, bus_ids=ids, P=P, Q=Q, branches=branches,
               R=np.array(R), X=np.array(X), source=f"generate(buses={buses}, dgs={dgs}, "
               f"meshed={meshed}, seed={seed})")
    where = [1] + [int(round(x)) for x in np.linspace(1, buses, dgs + 1)[1:-1]] if dgs > 1 else [1]
    where = sorted(set(where))
    while len(where) < dgs:  # rounding collisions on tiny grids
        where.append(next(b for b in ids if b not in where))
    S_load = float(np.sum(np.hypot(P, Q)))
    share = rng.uniform(0.5, 1.5, len(where))
    ratings = 1.6 * S_load * share / share.sum()
    raw = feeder_to_raw(f, list(zip(where, ratings.tolist(), strict=True)), comm="ring",
                        name=f"synthetic{buses}",
                        description=f"synthetic {'meshed' if meshed else 'radial'} feeder, "
                                    f"{buses} buses, {dgs} DGs, seed {seed}")
    big = int(np.argmax(P)) + 1
    raw["scenario"] = {"t_end": float(t_end)}
    raw["event"] = [{"t": 1.0, "action": "activate"},
                    {"t": float(t_end) / 2, "action": "scale", "target": f"load.Load{big}.G",
                     "factor": 1.25}]
    return raw
