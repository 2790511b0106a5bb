"""Proof mode of the certificate: Assumption 4 decided over the whole lambda box.

The question: is the symmetric part ``S(lambda)`` of ``dM/dlambda`` positive definite for every
lambda in the box ``[lambda_min, lambda_max]^m``? Sampling answers "no counterexample found"; this
module answers **proved**, **refuted** or **undecided** with validated numerics (outward-rounded
interval arithmetic, :mod:`dcmg.numerics.intervals`). docs/certificate.md gives the argument; in
short:

1. **The quasi-steady states are charted by p**, the fast subsystem's well-conditioned substitute
   for v (:mod:`dcmg.steady.variables`): for a given p the reduced fast subsystem is explicit
   (``k_p = 0``): ``t = tanh(v(p) / D1)``, ``u = V* + D1 t``, ``I_G = A_u u + b`` and
   ``sigma(lambda) = e(p) + Lambda I_G`` with ``e(p) = (gamma(v) + B_v v) / K_v``. So a box of p
   maps to an enclosure of the states, of sigma(lambda) and of lambda, with no equation to solve;
   ``v(p)`` is bracketed by floats whose images under ``p(v)`` are checked in interval arithmetic.
   Charting by lambda instead would need boxes of width 1e-6 where a DG enters saturation
   (``dv/dlambda ~ K_v / B_v``); in p the same knee is resolved by bisecting that DG's p alone.
   With ``k_p != 0`` the chart is ``(p, q)``, ``q = k_p (Lambda I_G - lambda)``, and the equation
   ``q = k_p (Lambda I_G(p, q) - lambda(p, q))`` is contracted on each box by the Krawczyk
   operator (:func:`dcmg.numerics.verified.krawczyk` proves a refutation point's q).
2. **Every quasi-steady state is charted**: with linear loads the reduced equations in ``I_G``
   have a P-matrix Jacobian ``I + A_u D`` (``A_u`` is a Schur complement of the admittance matrix,
   symmetric positive semidefinite, and ``D >= 0`` diagonal) and a bounded nonlinearity, so h(lambda)
   exists and is unique for every lambda (Gale-Nikaido and properness) when ``g(v) = gamma(v) + B_v
   v`` is strictly increasing; :meth:`Chart.premises` checks that with intervals.
3. **S from local quantities**: by the implicit function theorem
   ``S = B_lambda + sym(Phi P2^-1 Sigma')`` with ``P2 = I + G Theta``, ``G = Lambda A_u Delta - I``,
   ``Theta = diag(theta)``, ``Phi = I - Theta`` and ``Sigma' = diag(sigma'(lambda))``, where
   ``theta_i = a_i / (Delta_i + a_i)`` in [0, 1], ``a_i = K_v sech^2(v_i / D1) / g'(v_i)`` and
   ``Delta_i = 1 / (Lambda A_u)_ii``: bounded across saturation, and free of cancellation (a
   regulating DG has ``phi ~ 0``, a saturated one ``theta ~ 0``). An interval linear solve encloses
   ``P2^-1 Sigma'`` and a congruence-plus-Gershgorin bound the smallest eigenvalue of S.
4. **Branch and bound** over p-boxes: a box is *excluded* (its sigma enclosure misses the box's
   sigma range: no lambda of the box has its state there), *certified* (the lower bound of the
   smallest eigenvalue exceeds the target) or split along the DG whose local quantities are the
   widest. A box whose midpoint has a verified negative Rayleigh quotient at a state whose lambda is
   verified inside the box *refutes* the assumption.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..numerics.branch_bound import Bounds, branch_and_bound
from ..numerics.intervals import TINY, Interval, down, eye_minus, matmul, matvec, up
from ..numerics.verified import inverse, krawczyk, min_eig_lower, rayleigh_upper, solve
from ..steady.quasi_steady import FastSubsystem
from ..steady.variables import v_of_p

__all__ = ["Chart", "Proof", "fast_subsystem", "prove_fast"]

#: most buses the verified Kron reduction handles (dense interval products)
MAX_BUSES = 250


# --- the nested controller's static functions in interval arithmetic ----------------------------

def _rho(V: Interval, alpha, b, vp, vn) -> Interval:
    return alpha * (1.0 + 0.5 * ((b * (V - vp)).tanh() - (b * (V - vn)).tanh()))


def _d_rho(V: Interval, alpha, b, vp, vn) -> Interval:
    return (Interval(alpha) * b * 0.5) * ((b * (V - vp)).sech2() - (b * (V - vn)).sech2())


class Chart:
    """The p-chart of a fast subsystem's quasi-steady states over a lambda box, in intervals.

    Parameters
    ----------
    fs : FastSubsystem
        The reduced fast subsystem (normal operation).
    lambda_min, lambda_max : float
        The lambda box (the same bounds for every DG).
    """

    def __init__(self, fs: FastSubsystem, lambda_min: float, lambda_max: float):
        self.fs = fs
        c, d = fs.c, fs.dgs
        self.m = m = fs.m
        self.lambda_box = (float(lambda_min), float(lambda_max))
        sub = lambda a: np.asarray(a, float)[d]  # noqa: E731
        self.K_v, self.alpha, self.B_v, self.D1 = fs.K_v, fs.alpha, fs.B_v, fs.D1
        self.K_I, self.D_I = fs.K_I, fs.D_I
        self.k_p, self.D2 = fs.k_p, fs.D2
        self.b_, self.vp, self.vn, self.V_star = float(c.b), float(c.v_pos), float(c.v_neg), \
            float(c.V_star)
        self.B_lambda = sub(c.B_lambda)
        self.reasons = self._scope()
        if self.reasons:
            return
        try:
            self.K, self.bvec = self._kron()
        except ArithmeticError as e:
            self.reasons = [str(e)]
            return
        self.Lam = Interval(1.0) / Interval(sub(fs.model.net.I_rated))
        self.LamK = self.Lam[:, None] * self.K
        self.Delta = 1.0 / self.LamK.mid[np.arange(m), np.arange(m)]
        self.G = (self.LamK * self.Delta[None, :]) - Interval(np.eye(m))   # zero diagonal
        lo, hi = self.lambda_box
        s_lo = self.K_I + self.D_I * (Interval(lo) / self.D_I).tanh()
        s_hi = self.K_I + self.D_I * (Interval(hi) / self.D_I).tanh()
        # outer bounds of sigma over the box (exclusion) and inner ones (a lambda verified inside)
        self.sig_lo, self.sig_hi = s_lo.lo, s_hi.hi
        self.sig_in_lo, self.sig_in_hi = s_lo.hi, s_hi.lo
        # a priori: u in V* +- (D1 + D2), so I_G in A_u u + b and p = t + e in [-1, 1] + e
        self.pi = bool(np.any(self.k_p != 0))
        w2 = Interval(self.D1) + (Interval(self.D2) if self.pi else 0.0)
        I0 = matvec(self.K, Interval(self.V_star) + Interval(-w2.hi, w2.hi)) + self.bvec
        e_lo = Interval(self.sig_lo) - self.Lam * I0
        e_hi = Interval(self.sig_hi) - self.Lam * I0
        lo_, hi_ = down(-1.0 + e_lo.lo), up(1.0 + e_hi.hi)
        if self.pi:         # the chart's second half: q = k_p (Lambda I_G - lambda)
            Q0 = self.k_p * (self.Lam * I0 - Interval(lo, hi))
            lo_, hi_ = np.concatenate([lo_, Q0.lo]), np.concatenate([hi_, Q0.hi])
        self.box = (lo_, hi_)
        self.reasons = self.premises()

    # --- scope and premises ----------------------------------------------------------------------
    def _scope(self) -> list[str]:
        fs = self.fs
        out = []
        if fs.cpl:
            out.append("constant-power loads make the network part of h nonlinear; the proof mode "
                       "covers linear (constant-impedance and constant-current) loads")
        if np.any(self.k_p != 0) and not np.all(self.k_p > 0):
            out.append("k_p = 0 on some DGs and not on others: the chart covers all or none")
        conv = fs.model.net.converter
        if np.any(conv.averaged[fs.dgs] & conv.limited[fs.dgs]):
            out.append("averaged converters with duty-cycle limits: their feasibility is not "
                       "enclosed")
        if fs.bus_idx.size > MAX_BUSES:
            out.append(f"{fs.bus_idx.size} energized buses: the verified Kron reduction is dense "
                       f"(at most {MAX_BUSES})")
        return out

    def premises(self) -> list[str]:
        """Why h(lambda) might not be unique (empty when ``g' > 0`` is verified on the real line
        for every DG's parameters)."""
        out = []
        span = max(abs(self.vp), abs(self.vn)) + 60.0 / self.b_
        edges = np.concatenate([-np.geomspace(1e9 * span, span, 200), np.linspace(-span, span, 8001),
                                np.geomspace(span, 1e9 * span, 200)])
        edges = np.unique(edges)
        V = Interval(edges[:-1], edges[1:])[:, None]
        gp = self._gprime(V)
        ok = np.all(gp.lo > 0)
        # beyond +-1e9 span: rho'(v) v decays like exp(-2 b |v|) and g' -> alpha + B_v
        tail = bool(np.all(self.alpha + self.B_v > 0))
        if not (ok and tail):
            out.append("g'(v) = gamma'(v) + B_v is not verified positive on the real line: "
                       "h(lambda) may not be unique")
        return out

    def _kron(self) -> tuple[Interval, Interval]:
        """Verified ``A_u`` and ``b`` of the reduced network (docs/certificate.md)."""
        fs = self.fs
        net, op = fs.model.net, fs.model.op
        lines = np.flatnonzero(op.line_on)
        bE = np.asarray(fs.beta_E.todense(), float)
        bG = np.asarray(fs.beta_G.todense(), float)
        iRE = Interval(1.0) / Interval(net.R_line[lines])
        iRG = Interval(1.0) / Interval(net.R_dg[fs.dgs])
        Gb = Interval(op.G_bus[fs.bus_idx])
        Y = matmul(Interval(bE.T), Interval(bE) * iRE[:, None]) + matmul(
            Interval(bG.T), Interval(bG) * iRG[:, None])
        n = Y.shape[0]
        Y = Y + Interval(np.eye(n)) * Gb[None, :]
        rhs = Interval(bG.T) * iRG[None, :]
        Ib = Interval(op.I_bus[fs.bus_idx])[:, None]
        big = Interval(np.concatenate([rhs.lo, Ib.lo], 1), np.concatenate([rhs.hi, Ib.hi], 1))
        X, ok = solve(Y[None], big[None])
        if not ok[0]:
            raise ArithmeticError("the verified solve of the bus admittance matrix failed")
        X = X[0]
        m = fs.m
        BX = matmul(Interval(bG), X)
        K = Interval(np.eye(m)) * iRG[None, :] - iRG[:, None] * BX[:, :m]
        K = K.intersect(Interval(K.lo.T, K.hi.T))      # A_u is symmetric
        bvec = iRG * BX[:, m]
        return K, bvec

    # --- the nested functions of one DG, vectorized over boxes --------------------------------
    def _g(self, V: Interval) -> Interval:
        return (_rho(V, self.alpha, self.b_, self.vp, self.vn) + self.B_v) * V

    def _gprime(self, V: Interval) -> Interval:
        return (_rho(V, self.alpha, self.b_, self.vp, self.vn) + self.B_v
                + _d_rho(V, self.alpha, self.b_, self.vp, self.vn) * V)

    def _p_of_v(self, V: Interval) -> Interval:
        return (V / self.D1).tanh() + self._g(V) / self.K_v

    def _v_bounds(self, p: np.ndarray, side: int) -> np.ndarray:
        """A float ``v`` with ``v <= v(p)`` (side -1) or ``v >= v(p)`` (side +1), checked."""
        v = v_of_p(p, self.fs.c, self.fs.dgs)
        for k in range(8):
            pv = self._p_of_v(Interval(v))
            good = (pv.hi <= p) if side < 0 else (pv.lo >= p)
            if good.all():
                return v
            step = (np.abs(v) + self.D1) * 2.0 ** (-44 + 4 * k)
            v = np.where(good, v, v + side * step)
        pv = self._p_of_v(Interval(v))
        good = (pv.hi <= p) if side < 0 else (pv.lo >= p)
        return np.where(good, v, -np.inf if side < 0 else np.inf)

    # --- enclosures over chart boxes -------------------------------------------------------------
    def _p_part(self, P: Interval):
        """v, t = tanh(v / D1) and e(p) over the p-boxes (e increasing in p: its endpoints)."""
        vlo = self._v_bounds(P.lo, -1)
        vhi = self._v_bounds(P.hi, +1)
        V = Interval(vlo, vhi)
        E = Interval(self._g(Interval(vlo)).lo, self._g(Interval(vhi)).hi) / self.K_v
        return V, (V / self.D1).tanh(), E

    def _network(self, T: Interval, E: Interval, Q: Interval | None) -> dict:
        """I_G, sigma' and (with k_p != 0) lambda of the states in the boxes; ``empty`` where
        no state of the boxes has its lambda in the box, ``inside`` where every one has."""
        U = self.V_star + self.D1 * T
        if Q is not None:
            U = U - Interval(self.D2) * Q.tanh()
        I = matvec(self.K[None], U) + self.bvec
        if Q is None:                  # sigma(lambda) = e(p) + Lambda I_G
            raw = E + self.Lam * I
            sig = raw.intersect(Interval(self.sig_lo, self.sig_hi))
            empty = np.any(sig.empty(), axis=1)
            sig = Interval(np.where(empty[:, None], self.sig_lo, sig.lo),
                           np.where(empty[:, None], self.sig_hi, sig.hi))
            inside = np.all((raw.lo >= self.sig_in_lo) & (raw.hi <= self.sig_in_hi), axis=1)
            return {"I": I, "sigma": sig, "dsigma": self.dsigma(sig), "lam": None,
                    "empty": empty, "inside": inside}
        # k_p != 0: lambda = Lambda I_G - q / k_p, and sigma(lambda) = e(p) + Lambda I_G
        lo, hi = self.lambda_box
        raw = self.Lam * I - Q / self.k_p
        lam = raw.intersect(Interval(lo, hi))
        empty = np.any(lam.empty(), axis=1)
        lam = Interval(np.where(empty[:, None], lo, lam.lo), np.where(empty[:, None], hi, lam.hi))
        H = self._sigma(lam) - E - self.Lam * I
        empty |= np.any((H.lo > 0) | (H.hi < 0), axis=1)
        inside = np.all((raw.lo >= lo) & (raw.hi <= hi), axis=1)
        return {"I": I, "sigma": self._sigma(lam), "dsigma": (lam / self.D_I).sech2(),
                "lam": lam, "empty": empty, "inside": inside}

    def _sigma(self, lam: Interval) -> Interval:
        return self.K_I + self.D_I * (lam / self.D_I).tanh()

    def dsigma(self, sig: Interval) -> Interval:
        """sigma'(lambda) = 1 - ((sigma - K_I) / D_I)^2 over a sigma enclosure."""
        y = (sig - self.K_I) / self.D_I
        d = 1.0 - y.square()
        return Interval(np.maximum(d.lo, 0.0), d.hi)

    def _h_jac(self, T, E, Q):
        """The PI variant's equation in q, ``H(q) = sigma(lambda) - e(p) - Lambda I_G`` with
        ``lambda = Lambda I_G - q / k_p`` (defined for every q: nothing clipped), and dH/dq."""
        U = self.V_star + self.D1 * T - Interval(self.D2) * Q.tanh()
        I = matvec(self.K[None], U) + self.bvec
        lam = self.Lam * I - Q / self.k_p
        H = self._sigma(lam) - E - self.Lam * I
        LdI = -(self.LamK[None] * (Interval(self.D2) * Q.sech2())[:, None, :])  # Lambda dI/dq
        m = self.m
        dl = LdI - Interval(np.eye(m)) * (Interval(1.0) / self.k_p)[None, :]    # dlambda/dq
        J = (lam / self.D_I).sech2()[:, :, None] * dl - LdI
        return H, J

    def _contract_q(self, T, E, Q: Interval, iterations: int = 2):
        """Shrink the q-boxes to what H(q) = 0 allows (the Krawczyk operator: every root in the
        box lies in its image); ``dead`` where no root is left."""
        dead = np.zeros(Q.shape[0], bool)
        for _ in range(iterations):
            qm = Q.mid
            Hm, _ = self._h_jac(T, E, Interval(qm))
            _, J = self._h_jac(T, E, Q)
            C, okC = inverse(J.mid)
            Kq = Interval(qm) - matvec(C, Hm) + matvec(eye_minus(matmul(C, J)), Q - Interval(qm))
            Kq = Interval(np.where(okC[:, None], Kq.lo, -np.inf),
                          np.where(okC[:, None], Kq.hi, np.inf))
            Q = Q.intersect(Kq)
            dead |= np.any(Q.empty(), axis=1)
            Q = Interval(np.where(dead[:, None], qm, Q.lo), np.where(dead[:, None], qm, Q.hi))
        return Q, dead

    def enclose(self, X: Interval) -> dict:
        """Enclosures over the chart boxes ``X`` (N, m), or (N, 2m) ``(p, q)`` with k_p != 0.

        Returns a dict with ``excluded`` (no state of a lambda in the box is in the chart box),
        ``inside`` (every state of the box has its lambda in the lambda box), ``sigma``,
        ``theta``, ``score`` (the split preference per chart coordinate), ``S`` and ``lower``
        (a lower bound of lambda_min(S) over the box; NaN if not enclosed).
        """
        m = self.m
        N = X.shape[0]
        P = X[:, :m]
        V, T, E = self._p_part(P)
        Q = None
        dead = np.zeros(N, bool)
        if self.pi:
            Q, dead = self._contract_q(T, E, X[:, m:])
        net = self._network(T, E, Q)
        sig, inside = net["sigma"], net["inside"]
        excluded = net["empty"] | dead
        dsig = net["dsigma"]
        gp = self._gprime(V)
        a = self.K_v * (V / self.D1).sech2() / Interval(np.maximum(gp.lo, 0.0), gp.hi)
        a = Interval(np.maximum(a.lo, 0.0), np.where(gp.lo > 0, a.hi, np.inf))
        ii = np.arange(m)
        # the right-hand side Sigma' - Lambda A_u C (1 - Sigma'), C = diag(dw2/d(Lambda I))
        M = Interval(np.zeros((N, m, m)))
        M[:, ii, ii] = dsig
        if self.pi:
            c = (Interval(self.D2) * self.k_p) * Q.sech2()
            a = a + c
            M = M - self.LamK[None] * (c * (1.0 - dsig))[:, None, :]
        phi = self.Delta / (self.Delta + a)                  # 1 - theta, accurate near 0
        phi = Interval(np.clip(phi.lo, 0.0, 1.0), np.clip(phi.hi, 0.0, 1.0))
        theta = 1.0 - phi
        # S = B_lambda + sym(Phi P2^-1 M), P2 = I + G Theta (no cancellation: unsaturated DGs
        # have phi ~ 0, saturated ones P2 ~ I)
        P2 = Interval(np.eye(m)) + self.G[None] * theta[:, None, :]
        Z, ok = solve(P2, M)
        R = phi[:, :, None] * Z
        S = 0.5 * (R + Interval(np.swapaxes(R.lo, 1, 2), np.swapaxes(R.hi, 1, 2)))
        S[:, ii, ii] = S[:, ii, ii] + self.B_lambda
        lower = np.where(ok, min_eig_lower(S), np.nan)
        score = theta.width
        if self.pi:
            score = np.concatenate([score, (c.width / (self.D2 * self.k_p))], axis=1)
        return {"excluded": excluded, "inside": inside & ~excluded, "sigma": sig,
                "lam": net["lam"], "theta": theta, "score": score, "S": S, "lower": lower,
                "V": V, "Q": Q}

    def settle(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, Interval | None]:
        """Chart points on the manifold: with k_p != 0, q solved (float Newton on H from the
        given q) for each point's p and proved by the Krawczyk operator to be the only root in
        the returned enclosure. Returns the points, whether each was proved (always with
        k_p = 0) and the q enclosures (None with k_p = 0)."""
        x = np.atleast_2d(np.asarray(x, float))
        if not self.pi:
            return x, np.ones(x.shape[0], bool), None
        m = self.m
        _, T, E = self._p_part(Interval(x[:, :m]))
        q = x[:, m:].copy()
        for _ in range(40):
            H, J = self._h_jac(T, E, Interval(q))
            try:
                dq = np.linalg.solve(J.mid, H.mid[..., None])[..., 0]
            except np.linalg.LinAlgError:
                break
            q = q - np.where(np.isfinite(dq), dq, 0.0)
            if np.all(np.abs(dq) <= 1e-14 * (1 + np.abs(q))):
                break
        H0, J0 = self._h_jac(T, E, Interval(q))
        C, okC = inverse(J0.mid)

        def jac(Xq, act):
            return self._h_jac(T[act], E[act], Xq)[1]

        Xq, ok = krawczyk(q, H0, jac, C, 1e-10 * (1.0 + np.abs(q)))
        ok &= okC & np.all(np.isfinite(Xq.lo) & np.isfinite(Xq.hi), axis=1)
        q = np.where(ok[:, None], Xq.mid, q)
        Xq = Interval(np.where(ok[:, None], Xq.lo, q), np.where(ok[:, None], Xq.hi, q))
        return np.concatenate([x[:, :m], q], axis=1), ok, Xq

    def lam_of_sigma(self, sig: Interval) -> Interval:
        """The lambda enclosure of a sigma enclosure (``lambda = D_I artanh((sigma - K_I) / D_I)``),
        within the box."""
        y = (sig - self.K_I) / self.D_I
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = np.arctanh(np.clip(y.lo, -1.0, 1.0)) * self.D_I
            hi = np.arctanh(np.clip(y.hi, -1.0, 1.0)) * self.D_I
        w = 2.0 ** -40            # artanh is not correctly rounded: widened as tanh is
        lo, hi = down(lo - np.abs(lo) * w - TINY), up(hi + np.abs(hi) * w + TINY)
        L = self.lambda_box
        return Interval(np.clip(lo, L[0], L[1]), np.clip(hi, L[0], L[1]))

    def refute(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """At chart points (N, m or 2m): an upper bound of lambda_min(S) (a verified Rayleigh
        quotient at the midpoint's eigenvector) and whether the point is verified to be a
        quasi-steady state with its lambda inside the box."""
        x, proved, Xq = self.settle(x)
        if self.pi:          # the q of the point: its Krawczyk enclosure
            m = self.m
            X = Interval(np.concatenate([x[:, :m], Xq.lo], 1), np.concatenate([x[:, :m], Xq.hi], 1))
        else:
            X = Interval(x)
        r = self.enclose(X)
        S = r["S"]
        M = S.mid
        fin = np.all(np.isfinite(M), axis=(1, 2))
        M = np.where(fin[:, None, None], 0.5 * (M + np.swapaxes(M, 1, 2)), 0.0)
        _, Q = np.linalg.eigh(M)
        upper = np.where(fin, rayleigh_upper(S, Q[:, :, 0]), np.inf)
        return upper, r["inside"] & ~r["excluded"] & proved

    def bounds(self, lo: np.ndarray, hi: np.ndarray) -> Bounds:
        """:class:`~dcmg.numerics.branch_bound.Bounds` of the p-boxes ``[lo, hi]``: the split
        preference is the width of theta (a DG in its saturation knee is split first)."""
        r = self.enclose(Interval(lo, hi))
        M = r["S"].mid
        fin = np.all(np.isfinite(M), axis=(1, 2)) & ~r["excluded"]
        est = np.full(lo.shape[0], np.inf)
        if fin.any():
            Mf = M[fin]
            est[fin] = np.linalg.eigvalsh(0.5 * (Mf + np.swapaxes(Mf, 1, 2)))[:, 0]
        return Bounds(excluded=r["excluded"], lower=r["lower"], estimate=est, score=r["score"])

    def witness(self, x: np.ndarray, upper: float) -> dict:
        """The refuting state: its lambda enclosure, its chart point, and the verified bound."""
        x, _, _ = self.settle(np.asarray(x, float)[None])
        r = self.enclose(Interval(x))
        lam = r["lam"] if r["lam"] is not None else self.lam_of_sigma(r["sigma"])
        return {"lambda": lam.mid[0].tolist(), "lambda_lo": lam.lo[0].tolist(),
                "lambda_hi": lam.hi[0].tolist(), "p": x[0, :self.m].tolist(),
                "chart_point": x[0].tolist(), "min_eig_upper": float(upper)}

    def lambda_share(self, lo: np.ndarray, hi: np.ndarray, batch: int = 4096) -> float:
        """An upper bound of the share of the lambda box whose states lie in the p-boxes."""
        vol = (self.lambda_box[1] - self.lambda_box[0]) ** self.m
        tot = 0.0
        for s in range(0, lo.shape[0], batch):
            r = self.enclose(Interval(lo[s:s + batch], hi[s:s + batch]))
            keep = np.flatnonzero(~r["excluded"])
            if keep.size:
                lam = (r["lam"][keep] if r["lam"] is not None else
                       self.lam_of_sigma(r["sigma"][keep]))
                tot += float(np.sum(np.prod(lam.width, axis=1)))
        return min(tot / vol, 1.0)


def fast_subsystem(case) -> FastSubsystem:
    """The reduced fast subsystem of ``case`` in normal operation (lambda* set, the equilibrium
    as the continuation start of h)."""
    from ..model import Model
    from ..model.events import normal_operation
    from ..steady import with_lambda_star
    from .equilibrium import equilibrium

    case = with_lambda_star(case)
    eq = equilibrium(case, loadability=False)
    return FastSubsystem(Model(case.network, case.controller, normal_operation(case)), start=eq.y)


@dataclass
class Proof:
    """The answer of the proof mode for Assumption 4 over the lambda box.

    ``verdict``: ``proved`` (every p-box excluded or certified, so ``lambda_min(S) >= gamma_lower
    > target`` on the whole box; ``gamma_lower`` is valid but not tight: a box is accepted as soon
    as its bound exceeds the target), ``refuted`` (``witness``: a lambda in the box where a
    Rayleigh quotient of S is verified below the target), ``undecided`` (the time budget or the
    finest box size was reached: ``undecided_fraction`` bounds the share of the lambda box left,
    ``chart_fraction_left`` is the share of the p-chart left) or ``not applicable``
    (``reasons``).
    """

    verdict: str
    target: float = 0.0
    box: tuple = (-2.0, 2.0)
    reasons: list = field(default_factory=list)
    gamma_lower: float = float("nan")
    boxes: int = 0
    certified: int = 0
    excluded: int = 0
    undecided_boxes: int = 0
    undecided_fraction: float = float("nan")
    chart_fraction_left: float = float("nan")
    finest_width: float = float("nan")
    max_depth: int = 0
    seconds: float = 0.0
    budget_s: float = 0.0
    witness: dict | None = None

    METHOD = ("branch and bound over the p-chart of the quasi-steady states with outward-rounded "
              "interval arithmetic (docs/certificate.md, The proof mode)")

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "target": self.target, "box": list(self.box),
                "reasons": self.reasons, "gamma_lower": self.gamma_lower, "boxes": self.boxes,
                "certified": self.certified, "excluded": self.excluded,
                "undecided_boxes": self.undecided_boxes,
                "undecided_fraction": self.undecided_fraction,
                "chart_fraction_left": self.chart_fraction_left,
                "finest_width": self.finest_width, "max_depth": self.max_depth,
                "seconds": self.seconds, "budget_s": self.budget_s, "witness": self.witness,
                "method": self.METHOD}


def prove_fast(fs: FastSubsystem, lambda_min: float = -2.0, lambda_max: float = 2.0,
               target: float = 0.0, budget_s: float = 300.0, batch: int = 4096,
               min_width: float = 1e-13, start_points: np.ndarray | None = None,
               progress=None) -> Proof:
    """Decide ``lambda_min(S(lambda)) > target`` over ``[lambda_min, lambda_max]^m``.

    Parameters
    ----------
    fs : FastSubsystem
    target : float
        The bound to prove (0: Assumption 4).
    budget_s : float
        Time budget [s]; at its end the answer is ``undecided`` with what is left.
    batch : int
        Boxes per vectorized step.
    min_width : float
        p-boxes narrower than this (relative to the chart) are not split: they stay undecided.
    start_points : array (K, m), optional
        lambda points tried first for a refutation (e.g. the sampled certificate's witness).
    progress : callable, optional
        ``progress(decided_fraction_of_the_chart, 1.0)`` after every batch.
    """
    t0 = time.perf_counter()
    chart = Chart(fs, lambda_min, lambda_max)
    box = (float(lambda_min), float(lambda_max))
    if chart.reasons:
        return Proof("not applicable", target, box, chart.reasons, budget_s=budget_s)
    if start_points is not None and np.size(start_points):
        # a point on the box's face is moved inside by 1e-9 of its width, so that its lambda
        # enclosure is verified inside the box
        eps = 1e-9 * (box[1] - box[0])
        lam = np.clip(np.atleast_2d(np.asarray(start_points, float)), box[0] + eps, box[1] - eps)
        sol = fs.solve(lam, sensitivity=False)
        if sol.converged.any():
            p = sol.p[sol.converged]
            if chart.pi:       # q = k_p (Lambda I_G - lambda) of the state
                q = fs.k_p * (sol.I_G[sol.converged] / fs.model.net.I_rated[fs.dgs]
                              - sol.lam[sol.converged])
                p = np.concatenate([p, q], axis=1)
            up_, ins = chart.refute(p)
            hit = np.flatnonzero(ins & (up_ < target))
            if hit.size:
                k = hit[np.argmin(up_[hit])]
                return Proof("refuted", target, box, seconds=time.perf_counter() - t0,
                             budget_s=budget_s, witness=chart.witness(p[k], up_[k]))
    res = branch_and_bound(chart.bounds, chart.refute, *chart.box, target=target,
                           budget_s=max(budget_s - (time.perf_counter() - t0), 0.0),
                           batch=batch, min_width=min_width, progress=progress)
    secs = time.perf_counter() - t0
    common = dict(boxes=res.boxes, certified=res.certified, excluded=res.excluded,
                  max_depth=res.max_depth, seconds=secs, budget_s=budget_s,
                  finest_width=res.finest)
    if res.verdict == "refuted":
        return Proof("refuted", target, box, witness=chart.witness(res.witness, res.witness_upper),
                     **common)
    if res.verdict == "proved":
        return Proof("proved", target, box, gamma_lower=res.lower, undecided_boxes=0,
                     undecided_fraction=0.0, chart_fraction_left=0.0, **common)
    return Proof("undecided", target, box, gamma_lower=res.lower,
                 undecided_boxes=int(res.left_lo.shape[0]),
                 undecided_fraction=chart.lambda_share(res.left_lo, res.left_hi, batch),
                 chart_fraction_left=max(0.0, 1.0 - res.decided_fraction), **common)
