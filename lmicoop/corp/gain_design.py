"""Gains that exist whenever the problem is solvable (Chapter 2, generalised).

* :func:`lqr_gain` — ``K`` with ``A + B K`` Hurwitz with a decay rate found by search,
  from the Riccati equation (``scipy.linalg.solve_continuous_are``) in power-of-two
  balanced coordinates, so badly scaled but stabilizable pairs design; pole placement
  (``scipy.signal.place_poles``) and the decay LMI of Remark 2.4.3 are fallbacks.
* :func:`design_distributed_observer` — ``G_i`` (and, when free, ``mu``) for the
  distributed observer (2.4)-(2.5), maximising the true decay rate of the observer
  error (2.10)/(2.14) over two families:

  - **skew family** (``S`` diagonalisable with imaginary spectrum): ``P0`` with
    ``P0 S + S^T P0 = 0`` and ``G_i = g P0^{-1} Cw_i^T``; then every inequality of
    Lemma 2.4.3 holds with ``P = P0`` for every ``g > 0`` and ``mu > 0`` and ``R`` is
    Hurwitz by joint detectability; ``g`` is tuned for the decay rate;
  - **high-gain family** (any ``S``, Jordan blocks included): a centralised gain
    ``L`` with ``S - L col(Cw_i)`` Hurwitz at a prescribed rate (Riccati, dual LQR) is
    split as ``G_i = L_i / (mu zeta_i a_i0)``, so ``R = S - L col(Cw)`` exactly; the
    observer error is Hurwitz once ``mu`` dominates ``||L||`` (Kim, Shim & Seo 2016;
    Han, Trentelman, Wang & Shen 2019).

Nothing here is trusted: the design's certificate proves what it claims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, solve_continuous_are

from ..errors import InfeasibleError
from .numerics import log_search, state_scaling

__all__ = ["lqr_gain", "observer_gain_lqr", "ObserverChoice", "design_distributed_observer",
           "skew_lyapunov", "observer_decay"]


def _abscissa(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real)) if A.size else -math.inf


def _are_gain(A: np.ndarray, B: np.ndarray, shift: float) -> np.ndarray | None:
    n, m = B.shape
    try:
        P = solve_continuous_are(A + shift * np.eye(n), B, np.eye(n), np.eye(m))
    except (LinAlgError, ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(P)):
        return None
    return -B.T @ P


def lqr_gain(A: np.ndarray, B: np.ndarray, *, decay: float | None = None, who: str = "agent"
             ) -> np.ndarray:
    """``K`` with ``A + B K`` Hurwitz, decay rate ``>= decay`` when achievable.

    Balanced coordinates ``x = T z`` (``T = diag(2^d)``, inputs scaled alike) make the
    Riccati equation well conditioned; the shift ``decay`` (``A + decay I``) is halved
    until the shifted pair is stabilizable (uncontrollable stable modes cap the rate).

    Raises
    ------
    InfeasibleError
        When no stabilizing gain is found (``(A, B)`` not stabilizable).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = B.shape
    d, (du,), _ = state_scaling(A, [B], [])
    As = np.ldexp(A, (d[None, :] - d[:, None]))
    Bs = np.ldexp(B, (du[None, :] - d[:, None]))
    nrm = max(float(np.linalg.norm(As, 2)), float(np.linalg.norm(Bs, 2)), 1e-300)
    # time scaling to unit norm keeps the Riccati solver in its comfort zone
    shifts = []
    if decay is not None and decay > 0:
        s = float(decay)
        for _ in range(8):
            shifts.append(s)
            s *= 0.5
    shifts.append(0.0)
    best = None
    for sh in shifts:
        Ks = _are_gain(As / nrm, Bs / math.sqrt(nrm), sh / nrm)
        if Ks is None:
            continue
        Ks = Ks * math.sqrt(nrm)
        a = _abscissa(As + Bs @ Ks)
        if a < 0 and np.all(np.isfinite(Ks)):
            best = Ks
            break
    if best is None:
        best = _place_fallback(As, Bs, decay)
    if best is None:
        raise InfeasibleError(f"{who}: no stabilizing gain found for (A, B) "
                              "(Assumption 2.3.2: (A, B) must be stabilizable)")
    # back to the original coordinates: u = Du v, z = T^{-1} x  ->  K = Du Ks T^{-1}
    K = np.ldexp(best, (-d[None, :] + du[:, None]))
    return K


def _place_fallback(As, Bs, decay):
    from scipy.signal import place_poles

    n = As.shape[0]
    target = max(decay or 1.0, 1e-3)
    poles = -target * (1.0 + 0.1 * np.arange(n))
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = place_poles(As, Bs, poles)
    except (ValueError, LinAlgError, np.linalg.LinAlgError):
        return None
    K = -res.gain_matrix
    return K if _abscissa(As + Bs @ K) < 0 else None


def observer_gain_lqr(A: np.ndarray, C: np.ndarray, *, decay: float | None = None,
                      who: str = "agent") -> np.ndarray:
    """``H`` with ``A + H C`` Hurwitz (eq. (2.24)), by duality with :func:`lqr_gain`."""
    return lqr_gain(np.asarray(A, float).T, np.asarray(C, float).T, decay=decay, who=who).T


# ---------------------------------------------------------------------------------------
# distributed observer
# ---------------------------------------------------------------------------------------


def skew_lyapunov(S: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
    """``P0 > 0`` with ``P0 S + S^T P0 = 0`` (exists iff ``S`` is diagonalisable with
    imaginary spectrum), normalised to ``lambda_min = 1``; ``None`` when there is none.

    The null space of ``P -> P S + S^T P`` on symmetric matrices is computed by an SVD
    (robust for repeated eigenvalues, where eigenvectors are ill-determined), then the
    best conditioned positive definite element of it by a small SDP.
    """
    q = S.shape[0]
    scale = max(float(np.linalg.norm(S, 2)), 1e-300)
    Sn = S / scale
    # basis of symmetric matrices
    basis = []
    for i in range(q):
        for j in range(i, q):
            E = np.zeros((q, q))
            E[i, j] = E[j, i] = 1.0 if i == j else math.sqrt(0.5)
            basis.append(E)
    Lmat = np.column_stack([(E @ Sn + Sn.T @ E).ravel() for E in basis])
    _, sv, vh = np.linalg.svd(Lmat)
    null = list(range(np.sum(sv > tol), len(basis)))
    if not null:
        return None
    Ns = [sum(vh[k, j] * basis[j] for j in range(len(basis))) for k in null]
    if len(Ns) == 1:
        P = Ns[0]
        ev = np.linalg.eigvalsh(P)
        if ev[0] < 0:
            P, ev = -P, -ev[::-1]
        if not ev[0] > 0:
            return None
    else:
        import cvxpy as cp

        from .. import sdp

        c = cp.Variable(len(Ns))
        t = cp.Variable()
        Pe = sum(c[k] * Ns[k] for k in range(len(Ns)))
        res = sdp.solve(cp.Maximize(t), [Pe >> t * np.eye(q), Pe << np.eye(q)],
                        variables={"c": c}, solvers=("CLARABEL",))
        if "c" not in res.values:
            return None
        P = sum(res.values["c"][k] * Ns[k] for k in range(len(Ns)))
        P = (P + P.T) / 2
    ev = np.linalg.eigvalsh(P)
    if not ev[0] > 1e-6 * ev[-1]:
        return None
    P = P / ev[0]
    F = P @ Sn + Sn.T @ P
    if np.linalg.norm(F, 2) > 1e3 * tol * ev[-1] / ev[0]:
        return None
    return P


@dataclass(frozen=True)
class ObserverChoice:
    """Designed observer: gains ``G`` (per agent), ``mu``, family, decay of (2.14)."""

    G: tuple
    mu: float
    family: str
    decay: float
    parameter: float
    P0: np.ndarray | None
    tried: tuple = ()


def observer_decay(problem, G, mu: float) -> float:
    """True decay rate (``-`` spectral abscissa) of the observer error matrix (2.10)/(2.14)."""
    from .observer import observer_error_matrix

    return -_abscissa(observer_error_matrix(problem, G, mu))


def _moderate(f, lo: float, hi: float, keep: float = 0.9):
    """Smallest parameter ``x`` in ``[lo, hi]`` whose ``f(x)`` is ``>= keep`` x the best.

    Larger observer gains buy little decay near the optimum but cost conditioning (the
    envelope's ``kappa``) and robustness; this keeps the gains moderate.  A geometric
    grid is scanned (robust to plateaus and several local maxima), the best value
    refined, then the first grid point reaching ``keep`` x best is refined by bisection.
    """
    xs = np.geomspace(lo, hi, 41)
    vals = np.array([f(x) for x in xs])
    kb = int(np.argmax(vals))
    xb, vb = log_search(f, xs[max(kb - 1, 0)], xs[min(kb + 1, len(xs) - 1)], maximize=True,
                        steps=20)
    if vals[kb] > vb:
        xb, vb = xs[kb], vals[kb]
    if not vb > 0:
        return xb, vb
    k = int(np.argmax(vals >= keep * vb))
    if vals[k] < keep * vb:
        return xb, vb
    if k == 0:
        return xs[0], vals[0]
    a, b = xs[k - 1], xs[k]
    for _ in range(30):
        m = math.sqrt(a * b)
        if f(m) >= keep * vb:
            b = m
        else:
            a = m
        if b / a < 1.01:
            break
    return b, f(b)


def _skew_gains(problem, P0, g):
    Pinv = np.linalg.inv(P0)
    out = []
    for ag in problem.agents:
        if ag.measures_leader:
            out.append(g * Pinv @ ag.Cw.T)
        else:
            out.append(np.zeros((problem.q, ag.Cw.shape[0])))
    return tuple(out)


def _centralised_gain(problem, beta: float):
    """``L`` (blocks ``L_i``) with ``S - L col(Cw_i)`` Hurwitz at rate ``beta`` (dual LQR)."""
    S = problem.S
    meas = [i for i in problem.active if problem.agent(i).measures_leader]
    Cw = np.vstack([problem.agent(i).Cw for i in meas])
    H = observer_gain_lqr(S, Cw, decay=beta)  # S + H Cw Hurwitz
    L = -H
    blocks, off = {}, 0
    for i in meas:
        p = problem.agent(i).Cw.shape[0]
        blocks[i] = L[:, off:off + p]
        off += p
    return blocks


def _highgain_gains(problem, blocks, mu):
    z = problem.zeta
    k_of = {i: k for k, i in enumerate(problem.active)}
    a0 = problem.graph.leader_weights
    out = []
    for i, ag in enumerate(problem.agents, start=1):
        if i in blocks:
            out.append(blocks[i] / (mu * z[k_of[i]] * a0[i - 1]))
        else:
            out.append(np.zeros((problem.q, ag.Cw.shape[0])))
    return tuple(out)


def design_distributed_observer(problem, *, mu: float | None = None, mu_given: bool = True
                                ) -> ObserverChoice:
    """Observer gains ``G_i`` maximising the true decay of the observer error.

    Parameters
    ----------
    problem : CORP
    mu : float, optional
        Coupling gain (2.4); default 1.0.
    mu_given : bool
        When False, ``mu`` may be raised (high-gain family) if no gain works at ``mu``.

    Raises
    ------
    InfeasibleError
        When no observer is found; names ``mu`` when a larger one would design.
    """
    mu = 1.0 if mu is None else float(mu)
    S = problem.S
    scale = max(float(np.linalg.norm(S, 2)), 1e-12)
    from .checks import _check_combined_detectability

    det = _check_combined_detectability(problem)
    if not det.ok:
        raise InfeasibleError(f"the distributed observer design is infeasible: {det.reason} "
                              f"({det.reference})")
    cands = []
    tried = []
    P0 = skew_lyapunov(S)
    if P0 is not None:
        def f_skew(g):
            return observer_decay(problem, _skew_gains(problem, P0, g), mu)
        # g scales the leader-injection term; search over a wide log range
        g, dec = _moderate(f_skew, 1e-4 * scale / mu + 1e-6, 1e4 * (scale + 1) / mu)
        tried.append(("skew", g, dec))
        if dec > 0:
            cands.append(ObserverChoice(_skew_gains(problem, P0, g), mu, "skew", dec, g, P0))

    def hg_at(mu_, beta):
        try:
            blocks = _centralised_gain(problem, beta)
        except InfeasibleError:
            return None, -math.inf
        G = _highgain_gains(problem, blocks, mu_)
        return G, observer_decay(problem, G, mu_)

    def best_hg(mu_):
        lo = 1e-3 * (scale + 1e-3)
        hi = 1e2 * (scale + mu_)
        b, dec = _moderate(lambda beta: hg_at(mu_, beta)[1], lo, hi)
        G, dec = hg_at(mu_, b)
        return G, dec, b

    G, dec, b = best_hg(mu)
    tried.append(("high-gain", b, dec))
    if G is not None and dec > 0:
        cands.append(ObserverChoice(G, mu, "high-gain", dec, b, None))
    if not mu_given:
        # mu is free: for a few rates of R, the smallest mu (doubling) at which the
        # network keeps up (observer error decay >= 0.8 x the rate of R)
        for beta in (0.1 * (scale + 0.1), 0.3 * (scale + 0.1)):
            try:
                blocks = _centralised_gain(problem, beta)
            except InfeasibleError:
                continue
            m = mu
            for _ in range(16):
                G = _highgain_gains(problem, blocks, m)
                dec = observer_decay(problem, G, m)
                if dec >= 0.8 * beta:
                    break
                m *= 2.0
            tried.append((f"high-gain mu={m:g}", beta, dec))
            if dec > 0:
                cands.append(ObserverChoice(G, m, "high-gain", dec, beta, None))
    if not cands:
        hint = ("" if not mu_given else
                "; a larger coupling gain mu may design (leave mu unset to search it)")
        raise InfeasibleError(
            f"no distributed observer gain makes the observer error (2.10) Hurwitz at "
            f"mu = {mu:g}{hint}")
    # prefer the fastest design among those with moderate gains
    cap = 1e3 * max(1.0, scale)

    def gmax(c):
        return max((float(np.max(np.abs(g))) * c.mu for g in c.G if g.size), default=0.0)

    from .observer import averaged_matrix

    cands = [c for c in cands if c.decay > 1e-9 * scale
             and _abscissa(averaged_matrix(problem, c.G, c.mu)) < -1e-9 * scale]
    if not cands:
        raise InfeasibleError(
            f"the distributed observer design is infeasible: no gain makes the observer "
            f"error (2.10) Hurwitz at mu = {mu:g}")
    ok = [c for c in cands if gmax(c) <= cap]
    # the coupling gain asked for (or the thesis's 1.0) is kept when it gives at least a
    # twentieth of the best rate found; otherwise the smallest raised mu that does
    top = max((c.decay for c in ok), default=0.0)
    good = [c for c in ok if c.decay >= 0.05 * top]
    at_mu = [c for c in good if c.mu == mu]
    if at_mu:
        best = max(at_mu, key=lambda c: c.decay)
    elif good:
        best = min(good, key=lambda c: (c.mu, -c.decay))
    else:
        best = min(cands, key=gmax)
    return ObserverChoice(best.G, best.mu, best.family, best.decay, best.parameter, best.P0,
                          tuple(tried))
