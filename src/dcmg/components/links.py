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

What a link carries is fixed per directed link: the sender's controller states (the blocks of
the controllers present, ``v``, ``lambda``, ``zeta`` for the paper's controller), its current
``I_G`` and its bus voltage, the layout's :attr:`~dcmg.model.Layout.channels`; each controller
reads the ones it needs through :meth:`dcmg.controllers.base.Assembly.recv`. With a non-ideal
link the receiver's copy of each channel is a state of the model (held between packets; block
``rx``), updated by the integrator at the packet arrivals.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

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


#: the largest link period and delay [s] (the case file's bound, also for ``set`` events)
LINK_SECONDS_MAX = 1e4


def problems(period, jitter, delay, loss) -> str:
    """The first rule a link's parameters break ("" when none)."""
    if not (np.isfinite(period) and 0 <= period <= LINK_SECONDS_MAX):
        return (f"period = {period!r}: must be in [0, {LINK_SECONDS_MAX:g}] s (0: a continuous "
                "link)")
    if not (np.isfinite(delay) and 0 <= delay <= LINK_SECONDS_MAX):
        return f"delay = {delay!r}: must be in [0, {LINK_SECONDS_MAX:g}] s"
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
    """Packet events of a run, time-ordered. At ``t[k]`` one of:

    - a *capture* (``kind 1``): the sender's channel state ``a[k]`` into buffer slot ``b[k]``,
      and the capture time into ``c[k]``;
    - a *delivery* (``kind 2``): buffer slot ``a[k]`` into the receiver's copy ``b[k]`` if its
      capture time (at ``d[k]``) is not older than the copy's stamp (at ``c[k]``): a packet
      overtaken by a newer one (after the delay fell) is dropped;
    - both at once (``kind 0``, a link without delay): state ``a[k]`` into copy ``b[k]``, stamp
      ``c[k]``.

    The integrator's buffer holds ``n_slots`` values, their ``n_slots`` capture times and one
    stamp per copy (``n_rx``): see :meth:`buffer`."""

    t: np.ndarray
    op: np.ndarray          # (5, n): kind, a, b, c, d
    n_slots: int
    n_rx: int

    @property
    def kind(self) -> np.ndarray:
        return self.op[0]

    @property
    def a(self) -> np.ndarray:
        return self.op[1]

    @property
    def b(self) -> np.ndarray:
        return self.op[2]

    def window(self, t0: float, t1: float, last: bool) -> tuple[np.ndarray, np.ndarray]:
        """The events in ``[t0, t1)`` (``[t0, t1]`` for the last window): arrays for the
        integrator."""
        lo = np.searchsorted(self.t, t0, side="left")
        hi = np.searchsorted(self.t, t1, side="right" if last else "left")
        return self.t[lo:hi].copy(), np.ascontiguousarray(self.op[:, lo:hi], dtype=np.int64)

    def buffer(self) -> np.ndarray:
        """The packets in flight (values, capture times) and the copies' stamps (-inf)."""
        return np.concatenate([np.zeros(self.n_slots), np.full(self.n_slots + self.n_rx,
                                                               -np.inf)])


def empty_schedule(n_rx: int = 0) -> Schedule:
    """No packet; ``n_rx`` copy stamps (the copies of links that are delayed but not sampled are
    stamped when they turn non-ideal at a window boundary: :func:`refresh_copies`)."""
    return Schedule(np.zeros(0), np.zeros((5, 0), np.int64), 0, n_rx)


def _uniform(seed: int, link: int, epoch: int, k: np.ndarray, stream: int) -> np.ndarray:
    """Uniform draws in [0, 1) keyed by (seed, directed link, grid epoch, packet index, stream)
    (a counter-based generator, SplitMix64 finalizer): a packet's draws do not depend on the run
    length, the other events or the output times."""
    with np.errstate(over="ignore"):
        key = (np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
               ^ np.uint64(link) * np.uint64(0xBF58476D1CE4E5B9)
               ^ np.uint64(epoch) * np.uint64(0x94D049BB133111EB)
               ^ np.uint64(stream) * np.uint64(0xD6E8FEB86659FD93))
        z = k.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15) + key
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 2.0**53)


#: at most this many packet operations in one run (each takes five integers and a time: about
#: 48 bytes: about 1 GB at the bound): a run that would need more is refused before it starts
PACKETS_MAX = 20_000_000


def packet_count(windows, net, n_channels: int) -> float:
    """An upper bound of the packet operations :func:`schedule` would make over ``windows``:
    per directed link and window, the window's length over the period, times the channels, and
    three operations (capture, delivery, copy) per packet on a delayed link. Cheap arithmetic, for
    refusing a run before its memory is taken."""
    if not net.link_model.copies or net.n_link == 0:
        return 0.0
    total = 0.0
    for w in windows:
        op = w.op
        per, dl = getattr(op, LINK_ATTR["period"]), getattr(op, LINK_ATTR["delay"])
        on = (per > 0) & op.link_on
        if on.any():
            n = (w.end - w.start) / per[on] + 2.0
            total += float(np.sum(2.0 * n * n_channels * np.where(dl[on] > 0, 3.0, 1.0)))
    return total


def schedule(windows, layout, net, t_end: float) -> Schedule:
    """The packets of every sampled link over the run's event windows.

    A sampled link's packets are sent at ``t_k = t0 + k T`` (plus jitter), each directed link
    independently. The grid's origin ``t0`` (an *epoch*) restarts at a window boundary where the
    link's parameters change, and otherwise runs on. A link that is disconnected sends nothing.
    A packet is lost with probability ``loss``, and a kept one arrives ``delay`` later
    (deliveries past ``t_end`` are dropped). The draws are keyed by (seed, directed link, epoch,
    packet index) (:func:`_uniform`), so they do not change with the run length, the other
    events or the output times.
    """
    lm = net.link_model
    if not lm.copies or net.n_link == 0:
        return empty_schedule()
    nd = 2 * net.n_link
    nch = len(layout.channels)
    src = sources(layout, net)          # the state of each (directed link, channel), its copy
    rx0 = layout.offsets["rx"]
    dst = rx0 + np.arange(nd * nch).reshape(nd, nch)
    T_, O_ = [], []
    slot = 0
    pending = []                        # (t, a, b, d) deliveries, their stamps set below
    phase = np.full(net.n_link, np.nan)
    epoch = np.full(net.n_link, -1)
    prev = None
    for w_i, w in enumerate(windows):
        op = w.op
        per, jit, dl, ls = (getattr(op, LINK_ATTR[f]) for f in LINK_FIELDS)
        cur = np.vstack([per, jit, dl, ls])
        changed = np.ones(net.n_link, bool) if prev is None else np.any(cur != prev, axis=0)
        phase = np.where(changed, w.start, phase)
        epoch = np.where(changed, epoch + 1, epoch)
        prev = cur
        last = w_i == len(windows) - 1
        for d in range(nd):
            link = d // 2
            T = per[link]
            if T <= 0 or not op.link_on[link]:
                continue
            k0 = max(int(np.ceil((w.start - phase[link]) / T - 1e-9)), 0)
            k1 = (int(np.floor((w.end - phase[link]) / T + 1e-9)) + 1 if last else
                  max(int(np.ceil((w.end - phase[link]) / T - 1e-9)), 0))
            ks = np.arange(k0, max(k1, k0))
            if ks.size == 0:
                continue
            ts = phase[link] + ks * T
            if jit[link] > 0:
                ts = ts + jit[link] * _uniform(lm.seed, d, int(epoch[link]), ks, 0)
            kept = (_uniform(lm.seed, d, int(epoch[link]), ks, 1) >= ls[link] if ls[link] > 0
                    else np.ones(ts.size, bool))
            ts = ts[kept & (ts <= t_end)]     # a jittered packet may be sent in the next window
            if dl[link] == 0:
                for ch in range(nch):
                    T_.append(ts)
                    O_.append(np.vstack([np.zeros(ts.size, np.int64),
                                         np.full(ts.size, src[d, ch]), np.full(ts.size, dst[d, ch]),
                                         np.full(ts.size, -1 - (dst[d, ch] - rx0)),
                                         np.zeros(ts.size, np.int64)]))
                continue
            arrive = ts + dl[link]
            ok = arrive <= t_end
            ts, arrive = ts[ok], arrive[ok]
            for ch in range(nch):
                sl = slot + np.arange(ts.size)
                slot += ts.size
                T_.append(ts)
                O_.append(np.vstack([np.ones(ts.size, np.int64), np.full(ts.size, src[d, ch]), sl,
                                     -1 - sl, np.zeros(ts.size, np.int64)]))
                pending.append((arrive, sl, np.full(ts.size, dst[d, ch])))
    n_rx = nd * nch
    for arrive, sl, cp in pending:
        T_.append(arrive)
        O_.append(np.vstack([np.full(arrive.size, 2, np.int64), sl, cp, -1 - (cp - rx0), -1 - sl]))
    if not T_:
        return empty_schedule(n_rx)
    t = np.concatenate(T_)
    op = np.concatenate(O_, axis=1).astype(np.int64)
    # buffer positions: values [0, ns), capture times [ns, 2 ns), stamps [2 ns, 2 ns + n_rx);
    # above, -1 - x marks "capture time of slot x" (rows d of deliveries, c of captures) or
    # "stamp of copy x" (row c of copies and deliveries)
    ns = slot
    c, dd = op[3].copy(), op[4].copy()
    kind = op[0]
    cap_time = kind == 1
    c[cap_time] = ns + (-1 - c[cap_time])
    c[~cap_time] = 2 * ns + (-1 - c[~cap_time])
    dd[kind == 2] = ns + (-1 - dd[kind == 2])
    op[3], op[4] = c, dd
    order = np.argsort(t, kind="stable")   # captures read sources, deliveries write copies
    return Schedule(t[order], np.ascontiguousarray(op[:, order]), ns, n_rx)


def sources(layout, net) -> np.ndarray:
    """(n_directed, n_channels) the state each receiver copy mirrors."""
    snd, _ = directed(net.links)
    o = layout.offsets
    nq = len(layout.states)
    src = np.empty((snd.size, len(layout.channels)), np.int64)
    for q, b in enumerate(layout.states):
        src[:, q] = o[b] + snd
    src[:, nq] = o["I_G"] + snd
    src[:, nq + 1] = o["V_N"] + net.dg_bus[snd]
    return src


def init_copies(y: np.ndarray, layout, net) -> np.ndarray:
    """``y`` with every receiver copy set to its sender's present state."""
    y = np.array(y, float, copy=True)
    if layout.n_rx:
        y[layout.slice("rx")] = y[sources(layout, net).ravel()]
    return y


def refresh_copies(y: np.ndarray, layout, net, before, after, buf: np.ndarray, t: float,
                   n_slots: int) -> np.ndarray:
    """At a window boundary: the copies of every link that was ideal before it (its copies were
    not read, the receiver saw the source itself) and is not after it take their sources' present
    values, stamped ``t`` in ``buf`` (so older packets in flight do not overwrite them)."""
    was = (before.link_period == 0) & (before.link_delay == 0)
    now = (after.link_period == 0) & (after.link_delay == 0)
    turn = was & ~now
    if not turn.any():
        return y
    y = np.array(y, float, copy=True)
    nch = len(layout.channels)
    d = np.flatnonzero(np.repeat(turn, 2))
    idx = (d[:, None] * nch + np.arange(nch)[None, :]).ravel()
    y[layout.offsets["rx"] + idx] = y[sources(layout, net).ravel()[idx]]
    buf[2 * n_slots + idx] = t
    return y
