"""Communication links: sampled with zero-order hold, jitter, delayed samples, Bernoulli packet
loss, links changing mid-run; exact semantics of the received copies, convergence to the ideal
link, reproducibility, input rules."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import dcmg
from dcmg.components.links import directed, schedule, sources
from dcmg.errors import InputError
from dcmg.model import Layout
from dcmg.model.events import case_windows

from .conftest import case_of


def linked(period=0.1, **kw):
    ov = {"communication.period": period, **{f"communication.{k}": v for k, v in kw.items()}}
    return dcmg.load_case("paper4", scheme="pi", overrides=ov)


def copies(tr, ch="lambda"):
    """(T, n_directed) the receivers' copies of channel ``ch`` and (T, n_directed) the senders'
    states."""
    lay, net = tr.layout, tr.case.network
    q = lay.channels.index(ch)
    rx = tr.y[:, lay.slice("rx")].reshape(tr.t.size, -1, len(lay.channels))[:, :, q]
    src = tr.y[:, sources(lay, net)[:, q]]
    return rx, src


def test_ideal_links_add_no_state():
    """A case whose links are all continuous and instantaneous has no receiver copies: its state
    vector and results are those of the paper's model."""
    c = linked(period=0.0)
    p4 = dcmg.load_case("paper4")
    assert Layout.of(c.network, c.controller).n_rx == 0
    assert Layout.of(c.network, c.controller).n == Layout.of(p4.network, p4.controller).n


def test_zero_order_hold_semantics():
    """Between packets a receiver's copy is constant and equal to the sender's state at the last
    sampling instant (delay 0), or at the instant one delay earlier (delay d)."""
    for delay in (0.0, 0.25):
        c = linked(period=0.5, delay=delay)
        T = 0.5
        ks = np.arange(0, 60)
        t_samp = ks * T
        t_mid = t_samp + delay + 0.3 * T           # inside the hold interval of sample k
        t_eval = np.unique(np.concatenate([t_samp, t_mid]))
        tr = dcmg.simulate(c, t_end=31.0, t_eval=t_eval[t_eval <= 31.0])
        rx, src = copies(tr)
        for k, tk in enumerate(t_samp[:50]):
            i_mid = np.searchsorted(tr.t, tk + delay + 0.3 * T)
            i_smp = np.searchsorted(tr.t, tk)
            assert np.allclose(rx[i_mid], src[i_smp], rtol=0, atol=1e-12), (delay, k)


def test_sampled_link_converges_to_the_continuous_link():
    """As the period T -> 0 the sampled run approaches the ideal one, at first order in T (the
    hold lags by T / 2 on average): the error falls by about 10x per decade of T."""
    base = dcmg.load_case("paper4", scheme="pi")
    ref = dcmg.simulate(base, t_end=40.0)
    errs = []
    for T in (0.03, 0.003):
        tr = dcmg.simulate(linked(period=T), t_end=40.0)
        n = ref.y.shape[1]
        errs.append(np.max(np.abs(tr.y[:, ref.layout.lam] - ref.y[:, ref.layout.lam])))
        assert tr.y.shape[1] > n
    assert 5.0 < errs[0] / errs[1] < 20.0
    assert errs[1] < 1e-3


def test_loss_free_equals_lossless_and_seeds_reproduce():
    """loss = 0 gives the lossless run bit for bit (whatever the seed); with loss the same seed
    gives the same trajectory bit for bit and another seed another one."""
    a = dcmg.simulate(linked(period=0.2), t_end=60.0)
    b = dcmg.simulate(linked(period=0.2, loss=0.0, seed=123), t_end=60.0)
    assert np.array_equal(a.y, b.y)
    c1 = dcmg.simulate(linked(period=0.2, loss=0.3, seed=7), t_end=60.0)
    c2 = dcmg.simulate(linked(period=0.2, loss=0.3, seed=7), t_end=60.0)
    c3 = dcmg.simulate(linked(period=0.2, loss=0.3, seed=8), t_end=60.0)
    assert np.array_equal(c1.y, c2.y)
    assert not np.array_equal(c1.y, c3.y)
    assert not np.array_equal(a.y, c1.y)


def test_schedule_statistics():
    """The packet schedule: send times on the period grid plus jitter in [0, jitter); a fraction
    1 - p of the packets kept (within 4 standard deviations); arrivals one delay later."""
    T, jit, p, d = 0.1, 0.03, 0.3, 0.05
    c = linked(period=T, jitter=jit, loss=p, delay=d, seed=1)
    wins = case_windows(c)
    lay = Layout.of(c.network, c.controller)
    sch = schedule(wins, lay, c.network, c.scenario.t_end)
    cap = sch.kind == 1
    t_cap = sch.t[cap]
    frac = (t_cap / T) % 1.0 * T
    assert np.all(frac < jit + 1e-9)
    n_dir = 2 * c.network.n_link
    t_on = 150.0                     # every link is up until DG1's disconnection at 150 s
    sent = n_dir * len(lay.channels) * (t_on / T)
    kept = np.sum(t_cap < t_on) / sent
    dg1 = [d for d, (a, b) in enumerate(zip(*directed(c.network.links), strict=True)) if 0 in (a, b)]
    rx0 = lay.offsets["rx"]
    # a disconnected link sends nothing: no delivery into DG1's links' copies while it is out
    dl_t = sch.t[sch.kind == 2]
    dl_copy = (sch.b[sch.kind == 2] - rx0) // len(lay.channels)
    assert not np.any(np.isin(dl_copy, dg1) & (dl_t > 150.0 + d + 1e-9) & (dl_t < 220.0))
    sd = np.sqrt(p * (1 - p) / (sent / len(lay.channels)))
    assert abs(kept - (1 - p)) < 4 * sd
    deliver = sch.t[sch.kind == 2]
    slots = sch.b[cap]
    t_of_slot = np.empty(sch.n_slots)
    t_of_slot[slots] = t_cap
    assert np.allclose(deliver - t_of_slot[sch.a[sch.kind == 2]], d)


def test_a_link_degrading_mid_run(paper4_raw):
    """An event sets a link's period: its packets follow the old period before and the new one
    after; `until` restores it."""
    raw = copy.deepcopy(paper4_raw)
    raw["communication"]["period"] = 0.1
    raw["event"].append({"t": 120.0, "action": "set", "target": "link.DG1-DG2.period",
                         "value": 1.0, "until": 140.0})
    c = case_of(raw)
    lay = Layout.of(c.network, c.controller)
    sch = schedule(case_windows(c), lay, c.network, c.scenario.t_end)
    snd, rcv = directed(c.network.links)
    k = 0                                      # link DG1-DG2 is the first link
    rx0 = Layout.of(c.network, c.controller).offsets["rx"]
    mine = (sch.b >= rx0) & ((sch.b - rx0) // len(lay.channels) // 2 == k) & (sch.kind == 0)
    t = np.unique(sch.t[mine])
    gaps_before = np.diff(t[(t > 100) & (t < 120)])
    gaps_during = np.diff(t[(t >= 120) & (t < 140)])
    gaps_after = np.diff(t[(t >= 140) & (t < 160)])
    assert np.allclose(gaps_before, 0.1) and np.allclose(gaps_during, 1.0)
    assert np.allclose(gaps_after, 0.1)
    tr = dcmg.simulate(c, t_end=150.0)
    assert tr.summary()["voltage_containment"]


@pytest.mark.parametrize("comm,msg", [
    ({"jitter": 0.2, "period": 0.1}, "below the period"),
    ({"loss": 0.2}, "need a sampled link"),
    ({"loss": 1.0, "period": 0.1}, "loss"),
    ({"link": {"DG1-DG3": {"period": 0.1}}}, "no such link"),
    ({"period": -1.0}, "communication.period"),
])
def test_link_input_rules(paper4_raw, comm, msg):
    raw = copy.deepcopy(paper4_raw)
    raw["communication"].update(comm)
    with pytest.raises(InputError, match=msg):
        case_of(raw)


def test_per_link_override_and_bad_event(paper4_raw):
    raw = copy.deepcopy(paper4_raw)
    raw["communication"]["link"] = {"DG2-DG1": {"period": 0.05, "delay": 0.01}}
    c = case_of(raw)
    lm = c.network.link_model
    assert lm.period.tolist() == [0.05, 0.0, 0.0, 0.0] and lm.delay[0] == 0.01
    raw["event"].append({"t": 50.0, "action": "set", "target": "link.DG1-DG2.jitter",
                         "value": 0.1})
    with pytest.raises(InputError, match="below the period"):
        case_of(raw)


# --- continuous delayed links and delay margins --------------------------------------------------

from scipy.special import lambertw  # noqa: E402

from dcmg.analysis import delays  # noqa: E402
from dcmg.analysis.delays import margin_of  # noqa: E402
from dcmg.numerics import dde  # noqa: E402
from dcmg.numerics.dde import count_roots, rightmost_roots  # noqa: E402


def delayed_consensus_verdict(L):
    def verdict(d):
        r, _ = rightmost_roots(np.zeros(L.shape), [-L], [d], N=24, k=6)
        r = np.delete(r, np.argmin(np.abs(r)))        # the consensus mode s = 0
        return bool(r.real.max() < 0)
    return verdict


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_margin_search_finds_the_delayed_consensus_closed_form(seed):
    """x' = -L x(t - d) is stable exactly for d < pi / (2 lambda_max(L)) (the consensus mode
    excluded): the spectral roots and the margin search find it to 1e-6 on random weighted
    graphs, and at the margin the rightmost roots sit on the imaginary axis at +-j lambda_max."""
    rng = np.random.default_rng(seed)
    n = 5
    W = np.triu(rng.uniform(0.2, 2.0, (n, n)) * (rng.random((n, n)) < 0.7), 1)
    W[np.arange(n - 1), np.arange(1, n)] = rng.uniform(0.2, 2.0, n - 1)   # connected (a path)
    W = W + W.T
    L = np.diag(W.sum(1)) - W
    lmax = float(np.linalg.eigvalsh(L).max())
    d_star = np.pi / (2 * lmax)
    m, _ = margin_of(delayed_consensus_verdict(L), 10.0 * d_star, tol=1e-7)
    assert m == pytest.approx(d_star, rel=1e-6)
    r, res = rightmost_roots(np.zeros((n, n)), [-L], [d_star], N=24, k=4)
    top = r[np.argsort(-np.abs(r.imag))][:2]
    assert np.allclose(top.real, 0.0, atol=1e-9) and np.allclose(np.abs(top.imag), lmax, rtol=1e-9)
    assert np.all(res < 1e-12)


def test_spectral_roots_converge_and_match_the_characteristic_equation():
    """The refined roots solve det(s I - A0 - A1 exp(-s d)) = 0; without refinement the
    discretization's rightmost root converges as N grows (spectral accuracy)."""
    rng = np.random.default_rng(3)
    A0 = rng.normal(size=(4, 4)) - 2 * np.eye(4)
    A1 = 0.8 * rng.normal(size=(4, 4))
    d = 0.7
    exact, _ = rightmost_roots(A0, [A1], [d], N=48, k=3)
    s = exact[0]
    assert abs(np.linalg.det(s * np.eye(4) - A0 - A1 * np.exp(-s * d))) < 1e-9
    errs = [abs(rightmost_roots(A0, [A1], [d], N=N, k=1, refine=False)[0][0] - s)
            for N in (4, 8, 16)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-8


def same_roots(r, q, rtol=1e-9):
    """Equal up to the member of a conjugate pair a truncation to k roots keeps."""
    r = r[np.lexsort((np.abs(r.imag), r.real))]
    q = q[np.lexsort((np.abs(q.imag), q.real))]
    return (np.allclose(r.real, q.real, rtol=rtol, atol=1e-12)
            and np.allclose(np.abs(r.imag), np.abs(q.imag), rtol=rtol, atol=1e-12))


def scalar_roots(alpha, tau, branches=400):
    """The characteristic roots of x' = -alpha x(t - tau), s + alpha exp(-s tau) = 0: s tau
    exp(s tau) = -alpha tau, so s = W_k(-alpha tau) / tau on the branches k of Lambert's W (the
    principal branch k = 0 gives the rightmost root)."""
    return np.array([lambertw(-alpha * tau, k) / tau for k in range(-branches, branches + 1)])


@pytest.mark.parametrize("alpha,tau,a", [(1.0, 1.0, -0.5), (1.0, 2.0, -1.0), (1.0, 2.0, -2.0),
                                         (0.3, 10.0, -0.5), (0.3, 10.0, -0.05), (2.0, 0.5, -1.0),
                                         (2.0, 0.5, -0.05)])
def test_root_count_matches_lambert_w(alpha, tau, a):
    """The argument-principle count of the roots right of Re s = a equals the number of Lambert-W
    roots there (an independent closed form), from none to 142."""
    ref = int(np.sum(scalar_roots(alpha, tau).real > a))
    assert count_roots(np.zeros((1, 1)), [np.array([[-alpha]])], [tau], a) == ref


def test_root_count_declines_an_unaffordable_line():
    """A line where the delayed loop gain stays large up to high frequencies would need more
    evaluations than allowed: the count says so (None) instead of guessing."""
    assert count_roots(np.zeros((1, 1)), [np.array([[-0.3]])], [10.0], -2.0) is None


@pytest.mark.parametrize("seed", range(8))
def test_root_count_with_two_delays_matches_the_discretization(seed):
    """x' = A0 x + A1 x(t - d1) + A2 x(t - d2) on random systems (some states not delayed): the
    argument-principle count and the eigenvalues of the 96-node generator (an unrelated method)
    agree on the number of roots right of lines between the rightmost ones, and the sparse
    search returns the dense search's roots."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    A0 = rng.normal(size=(n, n)) - rng.uniform(0.5, 3.0) * np.eye(n)
    delayed = rng.random(n) < 0.6
    delayed[0] = True
    As = [rng.normal(size=(n, n)) * delayed * rng.uniform(0.3, 1.5),
          rng.normal(size=(n, n)) * delayed * rng.uniform(0.1, 1.0)]
    taus = sorted(rng.uniform(0.1, 3.0, 2).tolist())
    ev = np.linalg.eigvals(dde.generator(A0, As, taus, 96))
    re = np.sort(ev.real)[::-1]
    lines = [0.5 * (re[j - 1] + re[j]) for j in range(1, 9) if re[j - 1] - re[j] > 1e-6]
    assert len(lines) >= 3
    for a in lines:
        assert count_roots(A0, As, taus, a) == int(np.sum(re > a))
    info = {}
    r, _ = rightmost_roots(A0, As, taus, N=48, k=4, solver="sparse", info=info)
    assert info["verified"] is True
    assert same_roots(r, rightmost_roots(A0, As, taus, N=48, k=4, solver="dense")[0])


@pytest.mark.parametrize("alpha,tau", [(1.0, 1.0), (1.2, 2.0), (0.3, 10.0)])
def test_sparse_rightmost_roots_match_lambert_w(alpha, tau):
    """The sparse search (shift-invert Arnoldi on the generator, checked by the count) returns
    the Lambert-W rightmost roots, as the dense one does."""
    ref = scalar_roots(alpha, tau)
    ref = ref[np.argsort(-ref.real)][:4]                  # two conjugate pairs
    for solver in ("sparse", "dense"):
        info = {}
        r, _ = rightmost_roots(np.zeros((1, 1)), [np.array([[-alpha]])], [tau], N=96, k=4,
                               solver=solver, info=info)
        assert info["solver"] == solver and info["verified"] is True
        assert np.allclose(np.sort_complex(r), np.sort_complex(ref), rtol=1e-10, atol=1e-12)
        assert np.all(np.abs(r + alpha * np.exp(-r * tau)) < 1e-12)


def paper4_delayed(delay, **over):
    c = dcmg.load_case("paper4", scheme="4", overrides=over or None)
    _, m, y = delays.delayed_model(c, delay)
    return delays.delay_system(m, y)[:3]


@pytest.mark.parametrize("delay,over", [(0.78, {"controller.tau_d": 0.2}), (0.05, {}),
                                        (1.0, {})])
def test_sparse_and_dense_rightmost_roots_agree_on_paper4(delay, over):
    """On paper4's 793-row generator (N = 96) the sparse search finds the same rightmost roots as
    LAPACK's dense eigenvalues, and the count confirms both (one near the delay margin)."""
    A0, As, taus = paper4_delayed(delay, **over)
    out = {}
    for solver in ("sparse", "dense"):
        info = {}
        out[solver] = rightmost_roots(A0, As, taus, N=96, k=6, solver=solver, info=info)[0]
        assert info["solver"] == solver and info["size"] == 793
        assert info["verified"] is True and info["count"] == info["found"]
    assert same_roots(out["sparse"], out["dense"])


def test_sparse_search_falls_back_to_dense_when_the_count_disagrees(monkeypatch):
    """When the count finds more roots right of the line than the sparse search did (here a
    count forced one higher), the dense eigenvalues are taken and the result says it is not
    verified."""
    A0, As, taus = paper4_delayed(0.5)
    true_count = dde.count_roots
    monkeypatch.setattr(dde, "count_roots", lambda *a, **k: true_count(*a, **k) + 1)
    info = {}
    r, _ = rightmost_roots(A0, As, taus, N=96, k=6, solver="sparse", info=info)
    assert info["solver"] == "dense (fallback)" and info["verified"] is False
    monkeypatch.setattr(dde, "count_roots", true_count)
    ref, _ = rightmost_roots(A0, As, taus, N=96, k=6, solver="dense")
    assert same_roots(r, ref)


def test_delay_eig_reports_the_root_count():
    """delay_eig's roots are trusted because the count right of the line equals the roots found;
    the JSON says so."""
    dm = dcmg.delay_eig(dcmg.load_case("paper4", scheme="4"), 0.5)
    assert dm.verified is True and dm.converged
    assert dm.check["count"] == dm.check["found"] >= 6
    assert dm.check["abscissa"] < dm.roots.real.min()
    assert dm.to_dict()["check"]["count"] == dm.check["count"]


def test_delay_zero_is_the_ordinary_eigenproblem():
    c = dcmg.load_case("paper4", scheme="pi")
    dm = dcmg.delay_eig(c, 0.0)
    er = dcmg.eig(c)
    assert dm.max_real == pytest.approx(er.max_real, rel=1e-9)
    assert dm.stable == er.stable


def test_continuous_delayed_link_reads_the_past():
    """With a continuous delayed link every copy is its source d earlier (the method of steps on
    the run's history), and as d -> 0 the run approaches the ideal one linearly in d."""
    d = 0.05
    c = dcmg.load_case("paper4", scheme="pi", overrides={"communication.delay": d})
    t = np.linspace(0.0, 20.0, 4001)
    tr = dcmg.simulate(c, t_end=20.0, t_eval=t)
    rx, src = copies(tr)
    shift = int(round(d / (t[1] - t[0])))
    assert np.max(np.abs(rx[shift:] - src[:-shift])) < 1e-5
    ref = dcmg.simulate(dcmg.load_case("paper4", scheme="pi"), t_end=20.0, t_eval=t)
    lay = ref.layout
    e = [np.max(np.abs(dcmg.simulate(dcmg.load_case("paper4", scheme="pi", overrides={
        "communication.delay": dd}), t_end=20.0, t_eval=t).y[:, lay.lam] - ref.y[:, lay.lam]))
        for dd in (0.02, 0.002)]
    assert 5.0 < e[0] / e[1] < 20.0


def test_delay_margin_is_checked_by_simulation(tmp_path):
    """A faster dual channel (tau_d = 0.2 s) gives paper4 a finite delay margin; the nudged
    delayed runs decay just below it and grow just above it, as the roots say."""
    c = dcmg.load_case("paper4", scheme="4", overrides={"controller.tau_d": 0.2})
    dm = dcmg.delay_margin(c, d_max=5.0)
    assert dm.margin_s is not None and 0.05 < dm.margin_s < 5.0
    assert [ch["grows"] for ch in dm.checks] == [False, True]
    assert all(ch["agrees"] for ch in dm.checks)
    paths = dm.save(tmp_path / "dm")
    assert {p.name for p in paths} >= {"delay_margin.csv", "delay_margin.json"}


def test_eig_of_the_case_links_uses_their_equivalent_delays():
    """``--delay case``: each link's delay plus half its sampling period (the zero-order hold's
    average age), the same as the explicit common delay when every link is alike; a bad value is
    a one-line input error (exit code 2)."""
    from click.testing import CliRunner

    from dcmg.cli import cli

    c = linked(period=0.2, delay=0.1)
    a = dcmg.delay_eig(c, None)
    b = dcmg.delay_eig(dcmg.load_case("paper4", scheme="pi"), 0.2)
    assert a.delay == pytest.approx(0.2)
    assert np.allclose(a.roots[:4], b.roots[:4], rtol=1e-9, atol=1e-12)
    r = CliRunner().invoke(cli, ["eig", "paper4", "--delay", "soon"])
    assert r.exit_code == 2 and "--delay 'soon'" in r.output


def _degrading(paper4_raw, events):
    raw = copy.deepcopy(paper4_raw)
    raw["variants"] = {}
    raw["case"]["default_variant"] = None
    raw["event"] = [e for e in raw["event"] if e["t"] < 25.0] + events
    raw["scenario"]["t_end"] = 40.0
    return case_of(raw)


def test_a_link_turning_sampled_starts_from_its_source(paper4_raw):
    """A link that was ideal and becomes sampled and delayed mid-run: until its first packet
    arrives the receiver holds the sender's state at the event, not a stale value."""
    c = _degrading(paper4_raw, [{"t": 30.0, "action": "set", "target": "link.DG1-DG2.period",
                                 "value": 0.5},
                                {"t": 30.0, "action": "set", "target": "link.DG1-DG2.delay",
                                 "value": 0.3}])
    t = np.array([29.9, 30.0, 30.1, 30.2, 30.29])
    tr = dcmg.simulate(c, t_eval=t)
    rx, src = copies(tr)
    # directed link 0 carries DG1 -> DG2: held at DG1's lambda at t = 30 until 30.3
    assert np.allclose(rx[1:, 0], src[1, 0], rtol=0, atol=1e-12)
    assert abs(src[1, 0]) > 1e-3


def test_a_newer_packet_is_not_overwritten_by_an_older_one(paper4_raw):
    """When the delay falls from 0.5 s to 0 the packets still in flight are older than the fresh
    ones and are dropped: the copy always holds the latest sample."""
    c = _degrading(paper4_raw, [{"t": 30.0, "action": "set", "target": "link.DG1-DG2.delay",
                                 "value": 0.0}])
    raw_case = c.with_overrides({"communication.period": 0.1, "communication.delay": 0.5})
    t = np.round(np.arange(30.05, 30.5, 0.1), 10)
    samp = np.round(np.arange(30.0, 30.5, 0.1), 10)
    tr = dcmg.simulate(raw_case, t_eval=np.unique(np.concatenate([t, samp])))
    rx, src = copies(tr)
    for tt in t:
        i = np.searchsorted(tr.t, tt)
        j = np.searchsorted(tr.t, np.floor(tt * 10 + 1e-9) / 10)
        assert np.allclose(rx[i, 0], src[j, 0], rtol=0, atol=1e-12), tt


def test_packet_draws_do_not_depend_on_the_run_length():
    """The jitter and loss draws are keyed per packet: a longer run has the same packets where
    the two overlap."""
    c = linked(period=0.1, loss=0.3, jitter=0.02, seed=5)
    s60 = schedule(case_windows(c.replace(scenario=c.scenario.__class__(
        t_end=60.0, events=tuple(e for e in c.scenario.events if e.t <= 60.0)))),
        Layout.of(c.network, c.controller), c.network, 60.0)
    s61 = schedule(case_windows(c.replace(scenario=c.scenario.__class__(
        t_end=61.0, events=tuple(e for e in c.scenario.events if e.t <= 61.0)))),
        Layout.of(c.network, c.controller), c.network, 61.0)
    a, b = s60.t[s60.t < 55.0], s61.t[s61.t < 55.0]
    assert a.size > 1000 and np.array_equal(a, b)


def test_outputs_at_a_window_start_see_the_packet():
    """An output at a packet time that is also a window start (a scenario event) gets the state
    after the packet, like any other packet time."""
    c = linked(period=0.5)
    tr = dcmg.simulate(c, t_end=60.0, t_eval=np.array([49.0, 50.0, 50.25]))
    rx, src = copies(tr)
    assert np.allclose(rx[1], src[1], rtol=0, atol=1e-12)


def test_delayed_links_integrate_to_tolerance():
    """The method of steps converges with the tolerance: the error against a tight run falls by
    more than 10x over two decades of rtol (steps end on the breakpoints the activation leaves one
    to three delays later)."""
    c = dcmg.load_case("paper4", scheme="pi", overrides={"communication.delay": 0.3})
    t = np.linspace(0.0, 20.0, 201)
    ref = dcmg.simulate(c, t_end=20.0, t_eval=t, rtol=1e-9, atol=1e-9)
    lay = ref.layout
    e = [np.max(np.abs(dcmg.simulate(c, t_end=20.0, t_eval=t, rtol=r, atol=r).y[:, lay.lam]
                       - ref.y[:, lay.lam])) for r in (1e-5, 1e-7)]
    assert e[0] / e[1] > 10.0 and e[1] < 1e-6
