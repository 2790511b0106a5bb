"""Synthetic radial or meshed DC feeders a planner would accept (docs/feeders.md, Synthetic feeders).

The statistics and their sources (docs/feeders.md cites each):

- **Topology.** A random tree with a prescribed degree sequence (a Pruefer sequence), bus B1
  (a leaf) the substation end. Two styles:
  - ``overhead`` (default): chains with laterals like the Baran & Wu feeder; the fractions of
    degree-3 and degree->=4 nodes are drawn from ranges around its 3/33 and 0, the leaves follow
    from a tree's mean degree, and the rest are chain nodes;
  - ``cable``: the two-Gamma degree mixture Schweitzer et al. (2017) fitted to about 100 Dutch MV
    feeders (weight 0.85 on Gamma(1.49, 0.65), 0.15 on Gamma(4.42, 1.67), rounded up),
    exponentially tilted to a tree's mean degree (:func:`cable_degree_pmf`).
- **Loads.** Per bus, a lognormal active power with a median of 75 kW and a log-deviation of 0.7,
  and Q/P uniform on 0.3-0.9. Both are fitted to the Baran & Wu feeder (IEEE 33-bus: 45-420 kW,
  Q/P 0.62 overall). Scaled by ``loading``. The substation bus carries no load.
- **Line lengths.** Lognormal with a median of 0.35 km and a log-deviation of 0.7, clipped to
  0.05-3 km. Baran & Wu's branch resistances, read as lengths of the conductors below, span this
  range.
- **Conductors.** Overhead ACSR from the IEEE radial test feeders' conductor table (Kersting
  2001): 60 Hz resistance at 50 C and ampacity. The positive-sequence reactance is
  ``0.12134 ln(D_eq / GMR)`` ohm/mile with D_eq = 4.29 ft, the test feeders' spacing 500. Each
  branch gets the smallest conductor that carries its current at a utilization drawn from
  Schweitzer's exponential, mean 0.31, clipped to 0.05-0.9. Branches are then upgraded, and
  paralleled past the largest conductor, where the nominal voltage drop needs it.
- **DGs.** The tree is split into ``dgs`` connected regions of equal load: each step splits the
  heaviest region at the subtree closest to half its load. Each region's DG sits at the region's
  load-weighted median (its weighted centroid). The DG is rated ``dg_ratio`` (drawn in 1.3-1.8
  when not given) times the region's load current at V_n, so at nominal load every DG runs at
  the same share ``1 / dg_ratio`` of its rating, and power flows stay local.
- **DG filters.** R = 0.5 % of each DG's base impedance V_n / I_rated and L / R = 2 ms, so
  that a large DG's filter drops as little as a small one's (:func:`dcmg.importers.dg_filter`,
  the import's default too).
- **Voltage design.** The nominal flow (DG currents at the common share, constant-conductance
  loads) must keep every bus within ``drop_limit`` (3 % of V_n by default) of the DG buses' mean
  voltage, which the controller holds near the middle of its +-5 % band, with room for its
  knees. Until it does, the branch carrying the
  largest drop on the worst bus's path is upgraded.
- ``meshed`` adds tie lines between buses of neighbouring regions, with the conductor and a
  length of the lognormal.

Stressed grids on purpose: ``loading`` (> 1 loads every bus beyond what the design was made for)
and ``dg_ratio`` (< 1 leaves the DGs short of the load). The design loop always uses the nominal
loading, and the loading factor is applied afterwards.

**The scenario.** Control from t = 1 s, the largest load stepped x1.25 at half time. When the
DGs carry at most their ratings (``loading / dg_ratio <= 1``: every unstressed grid) the
controller starts warm, ``scenario.lambda0 = "equilibrium"``: lambda and zeta start at the
nominal equilibrium, v at zero. From lambda = 0 instead, ``sigma(0)`` = 1 p.u. asks every DG
for its whole rating (the design loads it to ``1 / dg_ratio``), every integrator winds up
against the top of the band, and the case-study-4 leakages (alpha = 1e-11, B_v = 1e-5) take
``tau / B_v`` = 1e4 s to unwind it. A stressed grid starts from lambda = 0: the equilibrium a
warm start needs may not exist.

**What is promised** (docs/feeders.md; tests/test_feeders.py checks it) for a grid that is not
stressed (``loading <= 1``, ``dg_ratio >= 1``): (1) the nominal equilibrium has no saturated DG,
every DG and bus voltage within the band, and a sharing spread below 1e-3; (2) the scenario's
own run, at the default ``t_end`` of 10 s, has no DG saturated at any time after the
activation, and a sharing spread below 1e-2 at ``t_end`` (the load step's disturbance decays
with the consensus over many DGs: 1.2e-3 left at 10,000 buses). The DG voltages stay in the
band by the controller's construction; the bus voltages in the run are not promised: after the
load step the DGs hold their current set-points and the voltage level comes back only through
the leakage B_v. Nothing is promised for a stressed grid.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from .arguments import Choice, Integer, Real, checked
from .errors import InputError
from .importers import Feeder, dg_filter, feeder_to_raw

#: the largest feeder generate makes, and the most tie lines
MAX_BUSES = 100_000
MAX_TIES = 100_000

#: Schweitzer et al. (2017), Table III: the node-degree mixture (weight, shape, scale) x 2
DEGREE_MIXTURE = ((0.85, 1.49, 0.65), (0.15, 4.42, 1.67))
#: Schweitzer et al. (2017): current utilization I / I_nom of MV cables, exponential mean
UTILIZATION_MEAN = 0.31
#: per-bus load, fitted to Baran & Wu (1989): lognormal median [W], log-deviation; Q/P range
LOAD_MEDIAN_W, LOAD_SIGMA, QP_RANGE = 75e3, 0.7, (0.3, 0.9)
#: the DG rating over the load current at V_n, drawn when not given (Baran & Wu as converted for
#: case study 4: 1.59)
DG_RATIO_RANGE = (1.3, 1.8)
#: line lengths [km]: lognormal median, log-deviation, clip range
LENGTH_MEDIAN_KM, LENGTH_SIGMA, LENGTH_RANGE_KM = 0.35, 0.7, (0.05, 3.0)
MILE_KM = 1.609344
#: IEEE radial test feeders (Kersting 2001), Table 3: name, R at 50 C [ohm/mile], GMR [ft],
#: ampacity [A]; positive-sequence X from GMR at the spacing-500 D_eq = 4.29 ft
CONDUCTORS = (("#4 ACSR", 2.55, 0.00452, 140.0), ("#2 ACSR", 1.69, 0.00418, 180.0),
              ("1/0 ACSR", 1.12, 0.00446, 230.0), ("4/0 6/1 ACSR", 0.592, 0.00814, 340.0),
              ("336,400 26/7 ACSR", 0.306, 0.0244, 530.0),
              ("556,500 26/7 ACSR", 0.1859, 0.0313, 730.0))
D_EQ_FT = 4.29


def conductor_table() -> list[dict]:
    """The conductor library in SI: name, R and X [ohm/km], ampacity [A]."""
    return [{"name": n, "R_per_km": r / MILE_KM,
             "X_per_km": 0.12134 * math.log(D_EQ_FT / gmr) / MILE_KM, "ampacity": a}
            for n, r, gmr, a in CONDUCTORS]


#: "overhead" style: the fraction of branch nodes of degree 3 and of degree >= 4 (uniform
#: ranges), fitted to the Baran & Wu feeder (3 of 33 nodes of degree 3, none above); the leaf
#: fraction then follows from the tree's mean degree 2 - 2/N
OVERHEAD_BRANCHING = ((0.04, 0.16), (0.0, 0.03))
STYLES = ("overhead", "cable")


def cable_degree_pmf(n: int, k_max: int = 30) -> np.ndarray:
    """P(degree = 1..k_max) of the "cable" style: the published mixture discretized as
    ``ceil(X)`` (its mean is 2.47), exponentially tilted to the mean degree 2 - 2/n that every
    tree on n nodes has (the distribution nearest to the published one, in relative entropy,
    that a tree can have)."""
    from scipy import optimize, stats

    k = np.arange(1, k_max + 1)
    pmf = sum(w * (stats.gamma.cdf(k, a, scale=b) - stats.gamma.cdf(k - 1, a, scale=b))
              for w, a, b in DEGREE_MIXTURE)
    pmf = pmf / pmf.sum()
    target = 2.0 - 2.0 / max(n, 2)

    def mean(logt):
        q = pmf * np.exp(logt * (k - 1))
        return float((k * q).sum() / q.sum()) - target

    logt = optimize.brentq(mean, -20.0, 5.0)
    q = pmf * np.exp(logt * (k - 1))
    return q / q.sum()


def _degrees(rng: np.random.Generator, n: int, style: str = "overhead") -> np.ndarray:
    """A degree sequence of a tree on ``n`` nodes: the "cable" style draws each degree from
    :data:`DEGREE_MIXTURE` (Schweitzer's MV cable feeders); the "overhead" style draws the
    fractions of degree-3 and degree->=4 nodes from :data:`OVERHEAD_BRANCHING`, the leaves from
    the tree's mean degree, and the rest are chain nodes of degree 2."""
    if style == "cable":
        pmf = cable_degree_pmf(n)
        d = rng.choice(np.arange(1, pmf.size + 1), size=n, p=pmf)
    else:
        f3 = rng.uniform(*OVERHEAD_BRANCHING[0])
        f4 = rng.uniform(*OVERHEAD_BRANCHING[1])
        f1 = min(0.9, f3 + 2 * f4 + 2.0 / n)
        p = np.array([f1, max(0.0, 1 - f1 - f3 - f4), f3, f4])
        d = rng.choice([1, 2, 3, 4], size=n, p=p / p.sum())
    d = np.minimum(d, n - 1)
    target = 2 * (n - 1)
    excess = int(d.sum() - target)
    while excess != 0:                  # nudge random nodes until the sum fits a tree
        i = rng.integers(n, size=max(1, abs(excess)))
        if excess > 0:
            i = i[d[i] > 1][:excess]
            np.subtract.at(d, i, 1)
        else:
            i = i[d[i] < n - 1][:-excess]
            np.add.at(d, i, 1)
        d = np.clip(d, 1, n - 1)
        excess = int(d.sum() - target)
    return d


def _tree(rng: np.random.Generator, n: int, style: str = "overhead"
          ) -> tuple[np.ndarray, np.ndarray]:
    """A random tree with the degree sequence of :func:`_degrees`: BFS order from a root of
    degree 1 where there is one, and the parent of each node (-1 for the root)."""
    import networkx as nx

    if n == 1:
        return np.array([0]), np.array([-1])
    if n == 2:
        return np.array([0, 1]), np.array([-1, 0])
    d = _degrees(rng, n, style)
    seq = np.repeat(np.arange(n), d - 1)
    rng.shuffle(seq)
    g = nx.from_prufer_sequence(seq.tolist())
    leaves = [v for v in g if g.degree(v) == 1]
    root = leaves[int(rng.integers(len(leaves)))]
    order = [root]
    parent = {root: -1}
    for u, v in nx.bfs_edges(g, root):
        parent[v] = u
        order.append(v)
    # relabel so that the BFS order is 0, 1, 2, ... (B1 the root, parents before children)
    new = {v: k for k, v in enumerate(order)}
    par = np.array([-1 if parent[v] < 0 else new[parent[v]] for v in order])
    return np.arange(n), par


def _subtree_sums(parent: np.ndarray, nodes: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Sum of ``w`` over each node's subtree within ``nodes`` (given in BFS order)."""
    acc = w.copy()
    inside = np.zeros(parent.size, bool)
    inside[nodes] = True
    for v in nodes[::-1]:
        p = parent[v]
        if p >= 0 and inside[p]:
            acc[p] += acc[v]
    return acc


def _regions(parent: np.ndarray, w: np.ndarray, k: int) -> np.ndarray:
    """Split the tree into ``k`` connected regions of about equal weight: the label (the head
    node) of each node's region."""
    n = parent.size
    label = np.zeros(n, int)
    heap = [(-float(w.sum()), 0)]
    heads = 1
    while heads < k and heap:
        negw, r = heapq.heappop(heap)
        nodes = np.flatnonzero(label == r)
        if nodes.size < 2:
            continue
        acc = _subtree_sums(parent, nodes, w)
        cand = nodes[nodes != r]
        half = -negw / 2
        c = int(cand[np.argmin(np.abs(acc[cand] - half))])
        sub = np.zeros(n, bool)             # c's subtree within r
        sub[c] = True
        for v in nodes:
            if v != c and parent[v] >= 0 and sub[parent[v]] and label[v] == r:
                sub[v] = True
        label[sub] = c
        heads += 1
        heapq.heappush(heap, (-float(w[sub].sum()), c))
        heapq.heappush(heap, (-float(w[(label == r)].sum()), r))
    if heads < k:
        raise InputError(f"dgs = {k}: a {n}-bus feeder cannot be split into {k} regions")
    return label


def _centroid(parent: np.ndarray, nodes: np.ndarray, head: int, w: np.ndarray) -> int:
    """The weighted centroid of a connected region (its load-weighted 1-median on the tree)."""
    acc = _subtree_sums(parent, nodes, w)
    total = acc[head]
    children: dict[int, list[int]] = {}
    for v in nodes:
        if v != head:
            children.setdefault(int(parent[v]), []).append(int(v))
    v = head
    while True:
        heavy = max(children.get(v, []), key=lambda c: acc[c], default=None)
        if heavy is None or acc[heavy] <= total / 2:
            return v
        v = heavy


@checked(buses=Integer(1, MAX_BUSES), dgs=Integer(1, MAX_BUSES), meshed=Integer(0, MAX_TIES),
         seed=Integer(0, 2**63 - 1), t_end=Real(2.0, 1e6, lo_open=True, unit="s"),
         V_n=Real(1.0, 1e6, unit="V"), loading=Real(0.05, 10.0), dg_ratio=Real(0.2, 10.0, none=True),
         drop_limit=Real(0.001, 0.2), style=Choice(*STYLES))
def generate(buses: int, dgs: int, meshed: int = 0, seed: int = 0, t_end: float = 10.0,
             V_n: float = 12.66e3, loading: float = 1.0, dg_ratio: float | None = None,
             drop_limit: float = 0.03, style: str = "overhead") -> dict:
    """A raw dcmg case of a synthetic feeder (see the module docstring).

    Parameters
    ----------
    buses, dgs : int
        Buses and DGs (``1 <= dgs <= buses``).
    meshed : int
        Tie lines added between neighbouring regions.
    seed : int
        Seed of every draw (the same seed gives the same feeder).
    t_end : float
        Length of the scenario [s] (control from 1 s, the load step at ``t_end / 2``; the run's
        promise is checked at the default 10 s).
    V_n : float
        Nominal voltage [V].
    loading : float
        Factor on every load after the design (1: nominal; > 1 stresses the grid).
    dg_ratio : float, optional
        Total DG rating over the total load current at V_n (< 1 leaves the DGs short); drawn
        from :data:`DG_RATIO_RANGE` when not given.
    drop_limit : float
        Largest deviation of a bus voltage from the DG buses' mean voltage in the nominal flow,
        as a fraction of V_n, that the design accepts.
    style : str
        ``overhead`` (default: US overhead feeders like Baran & Wu's, long chains with laterals)
        or ``cable`` (Schweitzer's Dutch MV cable feeders, many short spurs).

    Returns
    -------
    dict
        The raw case (:func:`feeder_statistics` measures it). Its scenario starts the controller
        warm unless the grid is stressed (:func:`warm_start`).

    Examples
    --------
    >>> import dcmg
    >>> raw = dcmg.generate(12, 3, seed=0)           # 12 buses, 3 DGs, radial: a raw case
    >>> eq = dcmg.equilibrium(dcmg.casefile.build_case(raw, "generated"))
    >>> eq.case.network.n_line, eq.voltage_ok, bool(eq.saturated.any())   # a tree; the promise
    (11, True, False)
    """
    if dgs > buses:
        raise InputError(f"buses = {buses}, dgs = {dgs}: need dgs <= buses")
    if meshed > max(0, buses * (buses - 1) // 2 - (buses - 1)):
        raise InputError(f"meshed = {meshed}: a {buses}-bus feeder has room for at most "
                         f"{max(0, buses * (buses - 1) // 2 - (buses - 1))} tie lines")
    rng = np.random.default_rng(seed)
    drawn_ratio = float(rng.uniform(*DG_RATIO_RANGE))
    dg_ratio = drawn_ratio if dg_ratio is None else float(dg_ratio)
    _, parent = _tree(rng, buses, style)
    n = buses
    # loads (the substation bus has none)
    P = LOAD_MEDIAN_W * np.exp(LOAD_SIGMA * rng.standard_normal(n))
    P[0] = 0.0 if n > 1 else P[0]
    Q = P * rng.uniform(*QP_RANGE, n)
    S = np.hypot(P, Q)
    I_load = S / V_n                         # load current at V_n [A]
    # DG regions, buses and ratings
    label = _regions(parent, I_load + 1e-9, dgs)
    heads = np.unique(label)
    dg_bus, dg_I = [], []
    for h in heads:
        nodes = np.flatnonzero(label == h)
        dg_bus.append(_centroid(parent, nodes, int(h), I_load))
        dg_I.append(dg_ratio * float(I_load[nodes].sum()))
    dg_bus = np.array(dg_bus)
    dg_I = np.maximum(np.array(dg_I), 1e-3 * max(float(I_load.sum()), 1.0))
    # branches: the tree's, then ties between neighbouring regions
    br = [(int(parent[v]), v) for v in range(1, n)]
    lengths = list(np.clip(LENGTH_MEDIAN_KM * np.exp(LENGTH_SIGMA * rng.standard_normal(len(br))),
                           *LENGTH_RANGE_KM))
    ties = _ties(rng, parent, label, meshed)
    br += ties
    lengths += list(np.clip(LENGTH_MEDIAN_KM * np.exp(LENGTH_SIGMA * rng.standard_normal(
        len(ties))), *LENGTH_RANGE_KM))
    lengths = np.array(lengths)
    cond = conductor_table()
    util = np.clip(rng.exponential(UTILIZATION_MEAN, len(br)), 0.05, 0.9)
    R_dg, _ = dg_filter(V_n, dg_I)
    kind, parallel = _design(n, br, lengths, util, cond, dg_bus, dg_I, I_load, V_n, dg_ratio,
                             drop_limit, R_dg)
    Rkm = np.array([c["R_per_km"] for c in cond])
    Xkm = np.array([c["X_per_km"] for c in cond])
    R = Rkm[kind] * lengths / parallel
    X = Xkm[kind] * lengths / parallel
    ids = list(range(1, n + 1))
    f = Feeder(name=f"synthetic{n}", V_n=V_n, bus_ids=ids, P=P * loading, Q=Q * loading,
               branches=[(a + 1, b + 1) for a, b in br], R=R, X=X,
               source=f"generate(buses={n}, dgs={dgs}, meshed={meshed}, seed={seed})")
    dg_list = [(int(b) + 1, float(i) * V_n) for b, i in zip(dg_bus, dg_I, strict=True)]
    order = np.argsort([b for b, _ in dg_list])
    dg_list = [dg_list[k] for k in order]
    kind_name = "meshed" if meshed else "radial"
    raw = feeder_to_raw(f, dg_list, comm="ring", name=f"synthetic{n}",
                        description=f"synthetic {kind_name} feeder, {n} buses, {dgs} DGs, seed "
                                    f"{seed}, loading {loading:g}, DG ratio {dg_ratio:g}")
    # communication between the DGs of neighbouring regions (the links a planner lays along
    # the feeder), which also keeps the graph's algebraic connectivity from collapsing as a ring
    # of many DGs would
    pos = {int(heads[k]): int(np.flatnonzero(order == k)[0]) for k in range(len(heads))}
    pairs = sorted({tuple(sorted((pos[int(label[v])], pos[int(label[parent[v]])])))
                    for v in range(1, n) if label[v] != label[parent[v]]})
    if pairs:
        raw["communication"] = {"links": [[f"DG{a + 1}", f"DG{b + 1}"] for a, b in pairs]}
    big = int(np.argmax(P)) + 1
    raw["scenario"] = {"t_end": float(t_end)}
    if warm_start(loading, dg_ratio):
        raw["scenario"]["lambda0"] = "equilibrium"
    raw["event"] = [{"t": 1.0, "action": "activate"},
                    {"t": float(t_end) / 2, "action": "scale", "target": f"load.Load{big}.G",
                     "factor": 1.25}]
    return raw


def warm_start(loading: float, dg_ratio: float) -> bool:
    """Whether the generated scenario starts the controller warm (``scenario.lambda0 =
    "equilibrium"``): when at nominal voltage every DG carries at most its rating, ``loading /
    dg_ratio <= 1`` (see the module docstring, The scenario)."""
    return loading / dg_ratio <= 1.0


def _ties(rng, parent: np.ndarray, label: np.ndarray, k: int) -> list[tuple[int, int]]:
    """``k`` tie lines between buses of different, neighbouring regions (or any two
    non-adjacent buses where regions run out)."""
    n = parent.size
    edges = {frozenset((int(parent[v]), v)) for v in range(1, n)}
    # region adjacency: tree edges whose ends are in different regions
    borders = [(int(parent[v]), v) for v in range(1, n) if label[v] != label[parent[v]]]
    out: list[tuple[int, int]] = []
    tries = 0
    while len(out) < k and tries < 200 * (k + 1):
        tries += 1
        if borders and rng.random() < 0.8:
            a, b = borders[int(rng.integers(len(borders)))]
            ra = np.flatnonzero(label == label[a])
            rb = np.flatnonzero(label == label[b])
            u, v = int(rng.choice(ra)), int(rng.choice(rb))
        else:
            u, v = (int(x) for x in rng.choice(n, 2, replace=False))
        if u == v or frozenset((u, v)) in edges:
            continue
        edges.add(frozenset((u, v)))
        out.append((u, v))
    if len(out) < k:
        raise InputError(f"meshed = {k}: only {len(out)} tie lines fit in {n} buses")
    return out


def _flow(n, br, R, G_load, inj):
    """Bus voltages of the DC network with current injections ``inj`` and load conductances."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    a = np.array([x for x, _ in br], int)
    b = np.array([y for _, y in br], int)
    g = 1.0 / R
    Y = sp.coo_matrix((np.concatenate([g, g, -g, -g]), (np.concatenate([a, b, a, b]),
                                                        np.concatenate([a, b, b, a]))),
                      shape=(n, n)).tocsc() + sp.diags(G_load)
    return spl.spsolve(Y.tocsc(), inj)


def _design(n, br, lengths, util, cond, dg_bus, dg_I, I_load, V_n, dg_ratio, drop_limit, R_dg):
    """Conductor per branch (index into ``cond``) and parallel count: the smallest conductor
    that carries the nominal branch current at the drawn utilization, then upgrades until every
    bus is within ``drop_limit`` of the mean voltage in the nominal flow."""
    m = len(br)
    amp = np.array([c["ampacity"] for c in cond])
    Rkm = np.array([c["R_per_km"] for c in cond])
    kind = np.zeros(m, int)
    parallel = np.ones(m)
    G_load = I_load / V_n
    inj = np.zeros(n)
    np.add.at(inj, dg_bus, dg_I / dg_ratio)
    if m == 0:
        return kind, parallel
    a = np.array([x for x, _ in br], int)
    b = np.array([y for _, y in br], int)
    # first pass: currents with a uniform conductor, then the ampacity rule
    V = _flow(n, br, Rkm[-1] * lengths, G_load, inj)
    I_br = np.abs(V[a] - V[b]) / (Rkm[-1] * lengths)
    need = I_br / util
    kind = np.searchsorted(amp, need).clip(0, len(cond) - 1)
    parallel = np.maximum(1.0, np.ceil(need / amp[-1]) * (need > amp[-1]))
    for _ in range(50 + 5 * int(math.sqrt(m))):
        R = Rkm[kind] * lengths / parallel
        V = _flow(n, br, R, G_load, inj)
        # the DGs hold their terminals (behind their filters) near V*, the middle of the band:
        # every bus must stay within the limit of the terminals' mean voltage
        terminal = V[dg_bus] + R_dg * dg_I / dg_ratio
        dev = np.abs(V - terminal.mean()) / V_n
        if dev.max() <= drop_limit:
            break
        # upgrade the branches that carry the most drop (the worst tenth, at least one)
        drop = np.abs(V[a] - V[b])
        worst = np.argsort(-drop)[:max(1, m // 10)]
        up = worst[kind[worst] < len(cond) - 1]
        kind[up] += 1
        top = worst[kind[worst] == len(cond) - 1]
        parallel[np.setdiff1d(top, up)] += 1
    return kind, parallel


def feeder_statistics(raw: dict) -> dict:
    """What :func:`generate` targets, measured on a raw case (generated or not).

    Returns the node-degree fractions (1, 2, 3, >= 4) and mean degree, the mean and largest hop
    distance from the first bus, the median and 90th percentile of the branch resistances [ohm]
    and of the per-bus loads [kW] (``G V_n^2`` of the loaded buses), the total load [kW], and
    the ratio of the total DG rating to the total load current at V_n.
    """
    import networkx as nx

    V_n = float(raw["case"]["V_n"])
    g = nx.Graph()
    g.add_nodes_from(b["name"] for b in raw["bus"])
    g.add_edges_from((ln["from"], ln["to"]) for ln in raw.get("line", []))
    deg = np.array([d for _, d in g.degree()])
    hops = nx.single_source_shortest_path_length(g, raw["bus"][0]["name"])
    R = np.array([float(ln["R"]) for ln in raw.get("line", []) if "R" in ln])
    load_w = np.array([float(ld.get("G", 0.0)) * V_n ** 2 for ld in raw.get("load", [])])
    loaded = load_w[load_w > 0]
    I_load = float(np.sum(load_w)) / V_n
    I_dg = float(sum(float(d["I_rated"]) for d in raw["dg"] if "I_rated" in d))
    return {
        "buses": len(raw["bus"]), "lines": len(raw.get("line", [])), "dgs": len(raw["dg"]),
        "degree_1": float(np.mean(deg == 1)), "degree_2": float(np.mean(deg == 2)),
        "degree_3": float(np.mean(deg == 3)), "degree_4_plus": float(np.mean(deg >= 4)),
        "degree_mean": float(deg.mean()),
        "hops_mean": float(np.mean(list(hops.values()))), "hops_max": int(max(hops.values())),
        "R_median_ohm": float(np.median(R)) if R.size else float("nan"),
        "R_p90_ohm": float(np.percentile(R, 90)) if R.size else float("nan"),
        "load_median_kW": float(np.median(loaded)) / 1e3 if loaded.size else 0.0,
        "load_p90_kW": float(np.percentile(loaded, 90)) / 1e3 if loaded.size else 0.0,
        "load_total_kW": float(np.sum(load_w)) / 1e3,
        "dg_ratio": I_dg / I_load if I_load > 0 else float("inf"),
    }
