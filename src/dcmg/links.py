"""Communication links as they really are: sampled, delayed, lossy (docs/model.md, Links).

A link carries each of its two DGs' broadcast states to the other. The paper's links are ideal:
continuous and instantaneous. A real link is described by four numbers (per link; a default in
``[communication]`` and overrides per link):

- ``period`` T [s]: the sender's states are sampled every T and held (zero-order hold) at the
  receiver until the next packet arrives; ``0`` is a continuous link;
- ``jitter`` [s]: each sample instant is late by a uniform random amount in ``[0, jitter)``;
- ``delay`` d [s]: a packet arrives d after it was sampled (a continuous link with ``d > 0`` is a
  pure transport delay, x(t - d));
- ``loss`` p: each packet is lost with probability p (Bernoulli, independent), and the receiver
  keeps the last value it received.

The random draws come from ``seed`` (``[communication] seed``): the same seed gives the same
packets, bit for bit, whatever the output times.

What a link carries is fixed per directed link: the sender's three controller slots (``v``,
``lambda``, ``zeta`` for the paper's controller), its current ``I_G`` and its bus voltage, the
:data:`CHANNELS`; each controller reads the ones it needs through
:meth:`dcmg.controllers.base.Assembly.recv`. With a non-ideal link the receiver's copy of each
channel is a state of the model (held between packets; block ``rx``), updated by the integrator at
the packet arrivals.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

#: what a directed link carries: the sender's controller slots, its current and its bus voltage
CHANNELS = ("v", "lambda", "zeta", "I_G", "V_bus")

#: link fields an event can set (``set link.<a>-<b>.<field>``)
LINK_FIELDS = ("period", "jitter", "delay", "loss")

#: the operating-state array of each link field
LINK_ATTR = {f: f"link_{f}" for f in LINK_FIELDS}


@dataclass(frozen=True)
class LinkModel:
    """The links' parameters (arrays over the undirected links, in ``Network.links`` order),
    the seed of the packet draws, and whether the model carries receiver copies (``copies``: some
    link is not ideal at some time of the scenario)."""

    period: np.ndarray
    jitter: np.ndarray
    delay: np.ndarray
    loss: np.ndarray
    seed: int = 0
    copies: bool = False

    @classmethod
    def ideal(cls, n_link: int) -> LinkModel:
        z = np.zeros(n_link)
        return cls(period=z, jitter=z.copy(), delay=z.copy(), loss=z.copy())

    def replace(self, **kw) -> LinkModel:
        return replace(self, **kw)

    @property
    def ideal_links(self) -> np.ndarray:
        return (self.period == 0) & (self.delay == 0)


def problems(period, jitter, delay, loss) -> str:
    """The first rule a link's parameters break ("" when none)."""
    if not (np.isfinite(period) and period >= 0):
        return f"period = {period!r}: must be >= 0 s (0: a continuous link)"
    if not (np.isfinite(delay) and delay >= 0):
        return f"delay = {delay!r}: must be >= 0 s"
    if not (np.isfinite(jitter) and jitter >= 0):
        return f"jitter = {jitter!r}: must be >= 0 s"
    if not (np.isfinite(loss) and 0 <= loss < 1):
        return f"loss = {loss!r}: must be in [0, 1)"
    if period == 0 and (jitter > 0 or loss > 0):
        return "jitter and loss need a sampled link (period > 0): a continuous link has no packets"
    if period > 0 and jitter >= period:
        return f"jitter = {jitter!r}: must be below the period ({period!r} s)"
    return ""


def directed(links: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sender and receiver of each directed link: ``2 l`` carries ``links[l, 0] -> links[l, 1]``,
    ``2 l + 1`` the reverse."""
    L = np.asarray(links, int).reshape(-1, 2)
    snd = np.empty(2 * len(L), int)
    rcv = np.empty(2 * len(L), int)
    snd[0::2], rcv[0::2] = L[:, 0], L[:, 1]
    snd[1::2], rcv[1::2] = L[:, 1], L[:, 0]
    return snd, rcv


def directed_index(links: np.ndarray, n_dg: int, sender: np.ndarray, receiver: np.ndarray
                   ) -> np.ndarray:
    """Index of the directed link ``sender -> receiver`` (-1 where there is none)."""
    snd, rcv = directed(links)
    keys = snd.astype(np.int64) * n_dg + rcv
    order = np.argsort(keys)
    q = np.asarray(sender, np.int64) * n_dg + np.asarray(receiver, np.int64)
    pos = np.searchsorted(keys[order], q)
    pos = np.minimum(pos, max(len(keys) - 1, 0))
    ok = (keys[order][pos] == q) if len(keys) else np.zeros(q.shape, bool)
    return np.where(ok, order[pos] if len(keys) else -1, -1)


@dataclass(frozen=True)
class Schedule:
    """Packet events of a run, time-ordered: at ``t[k]`` either a *capture* (``kind 1``: the
    sender's channel state ``a[k]`` into buffer slot ``b[k]``), a *delivery* (``kind 2``: buffer
    slot ``a[k]`` into the receiver's copy ``b[k]``) or both at once (``kind 0``: state ``a[k]``
    into copy ``b[k]``, a link without delay). ``n_slots`` buffer slots."""

    t: np.ndarray
    kind: np.ndarray
    a: np.ndarray
    b: np.ndarray
    n_slots: int

    def window(self, t0: float, t1: float, last: bool) -> tuple[np.ndarray, ...]:
        """The events in ``[t0, t1)`` (``[t0, t1]`` for the last window): arrays for the
        integrator."""
        lo = np.searchsorted(self.t, t0, side="left")
        hi = np.searchsorted(self.t, t1, side="right" if last else "left")
        return (self.t[lo:hi].copy(), np.ascontiguousarray(np.vstack(
            [self.kind[lo:hi], self.a[lo:hi], self.b[lo:hi]]), dtype=np.int64))


def empty_schedule() -> Schedule:
    z = np.zeros(0)
    zi = np.zeros(0, np.int64)
    return Schedule(z, zi, zi, zi, 0)


def schedule(windows, layout, net, t_end: float) -> Schedule:
    """The packets of every sampled link over the run's event windows.

    In each window a sampled link's packets are sent at ``t_k = start + k T`` (plus jitter; the
    grid restarts at a window boundary where its parameters change, and otherwise runs on), each
    directed link independently; a packet is lost with probability ``loss``, and a kept one
    arrives ``delay`` later (deliveries past ``t_end`` are dropped). Draws: one stream per
    (window, directed link) from ``SeedSequence([seed, window, directed link])``.
    """
    lm = net.link_model
    if not lm.copies or net.n_link == 0:
        return empty_schedule()
    nd = 2 * net.n_link
    nch = len(CHANNELS)
    src = sources(layout, net)          # the state of each (directed link, channel), its copy
    dst = layout.offsets["rx"] + np.arange(nd * nch).reshape(nd, nch)
    T_, K_, A_, B_ = [], [], [], []
    slot = 0
    phase = np.full(net.n_link, np.nan)     # the running sample grid's origin per link
    prev = None
    for w_i, w in enumerate(windows):
        op = w.op
        per, jit, dl, ls = (getattr(op, LINK_ATTR[f]) for f in LINK_FIELDS)
        cur = np.vstack([per, jit, dl, ls])
        changed = np.ones(net.n_link, bool) if prev is None else np.any(cur != prev, axis=0)
        phase = np.where(changed, w.start, phase)
        prev = cur
        for d in range(nd):
            link = d // 2
            T = per[link]
            if T <= 0:
                continue
            k0 = int(np.ceil((w.start - phase[link]) / T - 1e-12))
            k1 = int(np.ceil((w.end - phase[link]) / T - 1e-12))
            if w_i == len(windows) - 1:
                k1 = int(np.floor((w.end - phase[link]) / T + 1e-12)) + 1
            ks = np.arange(max(k0, 0), max(k1, 0))
            if ks.size == 0:
                continue
            rng = np.random.default_rng(np.random.SeedSequence([int(lm.seed), w_i, d]))
            ts = phase[link] + ks * T
            if jit[link] > 0:
                ts = ts + rng.uniform(0.0, jit[link], ts.size)
            kept = rng.random(ts.size) >= ls[link] if ls[link] > 0 else np.ones(ts.size, bool)
            ts = ts[kept & (ts <= t_end)]     # a jittered packet may be sent in the next window
            if dl[link] == 0:
                for ch in range(nch):
                    T_.append(ts)
                    K_.append(np.zeros(ts.size, np.int64))
                    A_.append(np.full(ts.size, src[d, ch]))
                    B_.append(np.full(ts.size, dst[d, ch]))
                continue
            arrive = ts + dl[link]
            ok = arrive <= t_end
            ts, arrive = ts[ok], arrive[ok]
            for ch in range(nch):
                sl = slot + np.arange(ts.size)
                slot += ts.size
                T_ += [ts, arrive]
                K_ += [np.ones(ts.size, np.int64), np.full(ts.size, 2, np.int64)]
                A_ += [np.full(ts.size, src[d, ch]), sl]
                B_ += [sl, np.full(ts.size, dst[d, ch])]
    if not T_:
        return empty_schedule()
    t = np.concatenate(T_)
    kind = np.concatenate(K_)
    a = np.concatenate(A_).astype(np.int64)
    b = np.concatenate(B_).astype(np.int64)
    order = np.argsort(t, kind="stable")   # captures read sources, deliveries write copies
    return Schedule(t[order], kind[order], a[order], b[order], slot)


def sources(layout, net) -> np.ndarray:
    """(n_directed, n_channels) the state each receiver copy mirrors."""
    snd, _ = directed(net.links)
    o = layout.offsets
    src = np.empty((snd.size, len(CHANNELS)), np.int64)
    for q, b in enumerate(("v", "lambda", "zeta")):
        src[:, q] = o[b] + snd
    src[:, 3] = o["I_G"] + snd
    src[:, 4] = o["V_N"] + net.dg_bus[snd]
    return src


def init_copies(y: np.ndarray, layout, net) -> np.ndarray:
    """``y`` with every receiver copy set to its sender's present state."""
    y = np.array(y, float, copy=True)
    if layout.n_rx:
        y[layout.slice("rx")] = y[sources(layout, net).ravel()]
    return y
