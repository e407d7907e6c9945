"""Certified delay margins of any size by a rigorous frequency sweep (constant delays).

For ``x' = A_0 x + sum_k A_k x(t - r_k h)`` with constant delays, the rightmost
characteristic roots move continuously with ``h`` and can reach ``Re s >= 0`` only across the
imaginary axis (retarded type).  So the system is exponentially stable for *every* constant
``h in [0, h_b]`` when

1. ``A_0 + sum_k A_k`` is Hurwitz (the delay-free system; a Lyapunov certificate), and
2. ``M(omega, h) = i omega I - A_0 - sum_k A_k e^{-i omega r_k h}`` is nonsingular on
   ``[0, wmax] x [0, h_b]`` with ``wmax >= ||A_0|| + sum_k ||A_k||`` (no imaginary root
   for any ``h`` in the range; :mod:`lmicoop.verification.frequency_sweep`: a cover by boxes, each
   excluded by a small-gain test with rigorous floating-point bounds).

:func:`certify_max_delay_sweep` finds the first crossing by a floating-point branch and
bound in ``h`` order (no spectral method needed), backs off by ``backoff`` and proves the
rectangle below it.  The certificate (kind ``delay-sweep-max-h``) stores the system, the
Lyapunov matrix of the delay-free system and the boxes; ``lmicoop verify`` re-derives both
claims from these data alone.

Unlike a Lyapunov–Krasovskii LMI the cost does not grow like a power of the LMI size: one
``n x n`` factorisation per box, a few hundred boxes on the thesis's and the bench's
networks (40-200 states), so heterogeneous networks of 10-50 agents are certified to
within ``backoff`` of their exact margin.  It speaks of constant delays only: time-varying
delays need the LK certificates of :mod:`lmicoop.delay.search`.

References: J. K. Hale & S. M. Verduyn Lunel, *Introduction to Functional Differential
Equations* (1993), ch. 7 (continuity of the spectrum in the delays); W. Michiels &
S.-I. Niculescu, *Stability, Control, and Computation for Time-Delay Systems* (2014), ch. 1.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg as sla

from ..claims import Claim, Constraint
from ..errors import CertificateError, InputValueError
from ..validation import check_scalar
from ..verification import expr as E
from ..verification import frequency_sweep as CR
from ..verification.expr_float import float_up
from .bound import DelayBound, _jsonable, _system_dict
from .progress import Progress
from .systems import DelaySystem

__all__ = ["certify_max_delay_sweep", "SweepBound", "first_crossing_estimate", "KIND"]

#: certificate kind
KIND = "delay-sweep-max-h"

#: relative extra room the producer keeps in every box test (another machine's BLAS may round
#: differently; the verifier then still passes)
_SLACK = 1e-3

#: boxes per stored matrix (a certificate matrix has at most 5000 rows)
_CHUNK = 4000


@dataclass(frozen=True, eq=False)
class SweepBound(DelayBound):
    """A :class:`~lmicoop.delay.bound.DelayBound` proved by the frequency sweep.

    ``value`` (= ``h``) is the certified end ``h_b``: stable for every constant delay scale in
    ``[0, h_b]``.  ``info`` holds ``boxes`` (the cover's size), ``crossing_estimate`` (the
    floating-point first crossing, the exact margin to the sweep's resolution), ``wmax`` and
    the times of the two phases.
    """

    def claims(self) -> list[Claim]:
        return [] if self.certificate is None else list(self.certificate.claims)


def _mats(system: DelaySystem) -> list[np.ndarray]:
    return [np.asarray(system.A0, float), *[np.asarray(a, float) for a in system.Ad]]


def _sigma_min_est(data: CR.SweepData, w: float, h: float) -> float:
    """Floating-point estimate of ``sigma_min(M(w, h))`` (LU + inverse iteration)."""
    n = data.n
    M = 1j * w * np.eye(n) - data.A[0]
    for A, r in zip(data.A[1:], data.ratios):
        M = M - np.exp(-1j * w * float(r) * h) * A
    if n <= 24:
        return float(np.linalg.svd(M, compute_uv=False)[-1])
    try:
        lu = sla.lu_factor(M, check_finite=False)
    except (ValueError, np.linalg.LinAlgError):
        return 0.0
    if not np.all(np.isfinite(lu[0])) or np.min(np.abs(np.diagonal(lu[0]))) == 0:
        return 0.0
    # a random start (seeded): a symmetric start such as ones(n) is orthogonal, on networks
    # of identical agents, to the Fourier modes that carry the smallest singular value
    rng = np.random.default_rng(20261218)
    x = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    x /= np.linalg.norm(x)
    est = 0.0
    for _ in range(12):
        y = sla.lu_solve(lu, x, trans=2, check_finite=False)   # M^H y = x
        z = sla.lu_solve(lu, y, check_finite=False)             # M z = y
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0):
            return 0.0
        new = 1.0 / math.sqrt(nz)
        x = z / nz
        if est and abs(new - est) <= 1e-3 * est:
            est = new
            break
        est = new
    return est


def _dyadic(x: float, up: bool, bits: int = 16) -> float:
    """``x`` rounded up (or down) to a double with a ``bits``-bit mantissa, so that the box
    ends of a halving cover stay exact doubles for ~``52 - bits`` halvings per axis."""
    m, e = math.frexp(x)
    scaled = math.ldexp(m, bits)
    r = math.ceil(scaled) if up else math.floor(scaled)
    return math.ldexp(r, e - bits)


def _split(data: CR.SweepData, box):
    """The two halves of ``box`` along the side that widens ``M`` more (None when a midpoint
    is not an exact double)."""
    wlo, whi, hlo, hhi = box
    wc, hc = CR.exact_midpoint(wlo, whi), CR.exact_midpoint(hlo, hhi)
    if wc is None or hc is None:
        return None
    dw, dh = (whi - wlo) / 2, (hhi - hlo) / 2
    C = data.consts
    cw = dw * (1 + sum(a * r * hc for a, r in zip(C.nrm[1:], C.r)))
    ch = dh * sum(a * r * abs(wc) for a, r in zip(C.nrm[1:], C.r))
    if cw >= ch:
        return [(wlo, wc, hlo, hhi), (wc, whi, hlo, hhi)]
    return [(wlo, whi, hlo, hc), (wlo, whi, hc, hhi)]


def first_crossing_estimate(system: DelaySystem, h_hi: float, *, wmax: float | None = None,
                            tol: float = 1e-9, max_boxes: int = 200_000
                            ) -> tuple[float, float, int]:
    """Floating-point first imaginary-axis crossing in ``h in [0, h_hi]`` (branch and bound).

    Boxes of ``[0, wmax] x [0, h_hi]`` are taken in increasing ``h``; a box is cleared when the
    estimated ``sigma_min`` of ``M`` at its centre exceeds the small-gain bound of ``M``'s
    variation on it (with 1 % room).  The first box that cannot be cleared down to relative
    size ``tol`` marks a crossing.  Returns ``(h, omega, boxes)``: ``h = inf`` when the whole
    rectangle clears.  Floating point: an estimate, not a certificate.
    """
    data = CR.sweep_data(_mats(system), [Fraction(float(r)) for r in system.ratios])
    return _first_crossing(data, h_hi, wmax=wmax, tol=tol, max_boxes=max_boxes)


def _first_crossing(data: CR.SweepData, h_hi: float, *, wmax: float | None = None,
                    tol: float = 1e-9, max_boxes: int = 200_000) -> tuple[float, float, int]:
    """:func:`first_crossing_estimate` on prepared :class:`~lmicoop.verification.
    frequency_sweep.SweepData`."""
    # short mantissas: the halvings stay exact
    wm = _dyadic(float(data.wmax_bound) * (1 + 1e-9) if wmax is None else float(wmax), up=True)
    h_hi = _dyadic(float(h_hi), up=True)
    heap = [(0.0, 0.0, wm, 0.0, h_hi)]
    count = 0
    while heap:
        hlo, wlo, whi, _, hhi = heapq.heappop(heap)
        box = (wlo, whi, hlo, hhi)
        count += 1
        if count > max_boxes:
            return hlo, (wlo + whi) / 2, count
        wc, hc = (wlo + whi) / 2, (hlo + hhi) / 2
        dw, dh = (whi - wlo) / 2, (hhi - hlo) / 2
        if _sigma_min_est(data, wc, hc) > 1.01 * CR.variation_bound(data, wc, dw, hc, dh):
            continue
        kids = _split(data, box)
        if kids is None or (dw <= tol * wm and dh <= tol * max(h_hi, 1e-300)):
            return hlo, wc, count
        for b in kids:
            heapq.heappush(heap, (b[2], b[0], b[1], 0.0, b[3]))
    return math.inf, math.nan, count


def _rigorous_cover(data: CR.SweepData, wmax: float, h_b: float, max_boxes: int, say):
    """A halving partition of ``[0, wmax] x [0, h_b]`` whose boxes pass the rigorous test,
    or ``(None, box)`` at the first box that cannot be cleared."""
    stack = [(0.0, wmax, 0.0, h_b)]
    leaves = []
    tried = 0
    while stack:
        box = stack.pop()
        tried += 1
        if CR.box_test(data, *box, slack=_SLACK):
            leaves.append(box)
            continue
        kids = _split(data, box)
        if kids is None or len(leaves) + len(stack) >= max_boxes or (
                box[1] - box[0] <= 1e-12 * wmax and box[3] - box[2] <= 1e-12 * h_b):
            return None, box, tried
        stack += kids
        if tried % 2000 == 0:
            say(f"rigorous cover: {len(leaves)} boxes cleared, {len(stack)} open")
    return leaves, None, tried


def _hurwitz_claim(system: DelaySystem, mats: dict):
    from ..corp.claims import hurwitz_claim
    from ..corp.evidence import lyapunov_evidence

    A = system.delay_free_matrix()
    X = lyapunov_evidence(A)
    mats["X0"] = X
    names = [f"A{k}" for k in range(system.K + 1)]
    tree = E.add(*[E.mat(nm) for nm in names]) if len(names) > 1 else E.mat(names[0])
    return hurwitz_claim(
        "delay_free_hurwitz", "Lyapunov: X0 > 0, X0 (A0 + sum_k A_k) + (.)^T < 0",
        f"{system.name}: the delay-free matrix A0 + sum_k A_k is Hurwitz (h = 0)",
        "X0", tree, A, X)


def certify_max_delay_sweep(system: DelaySystem, *, h_max: float | None = None,
                            backoff: float = 1e-3, max_boxes: int = 100_000,
                            verify_mode: str = "auto", progress=None) -> SweepBound:
    """Largest certified constant delay scale by the rigorous frequency sweep.

    Parameters
    ----------
    system : DelaySystem
        Constant delays ``tau_k = r_k h``; ``A0 + sum_k A_k`` must be Hurwitz.
    h_max : float, optional
        Upper end of the search (default 100, like
        :func:`~lmicoop.delay.search.certify_max_delay`).  When no crossing is found up to
        ``h_max`` the certificate covers ``[0, h_max]``.
    backoff : float
        The certified end is ``(1 - backoff)`` times the first crossing found (``0 <
        backoff <= 0.5``); a failed cover backs off ten times more (three tries).
    max_boxes : int
        Largest cover (the certificate stores four numbers per box).
    verify_mode : {"auto", "exact", "fast"}
        Mode of the final check of the certificate.
    progress : bool or lmicoop.progress.Progress, optional

    Returns
    -------
    SweepBound
        ``value`` = ``h`` = the certified end; ``bracket = (h_b, crossing estimate)``;
        ``info["boxes"]``, ``info["crossing_estimate"]``, ``info["omega_crossing"]``.

    Raises
    ------
    InputValueError
        Not a DelaySystem, or a bad option.
    CertificateError
        The delay-free system is not Hurwitz (use
        :func:`~lmicoop.delay.windows.certify_windows`), or no cover could be proved.
    """
    from ..certificate import Certificate

    t0 = time.perf_counter()
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    H = 100.0 if h_max is None else check_scalar(h_max, name="h_max", low=0.0,
                                                 strict_low=True)
    backoff = check_scalar(backoff, name="backoff", low=0.0, high=0.5, strict_low=True)
    if isinstance(max_boxes, bool) or not isinstance(max_boxes, int) or max_boxes < 1:
        raise InputValueError(f"max_boxes must be a positive integer, got {max_boxes!r}")
    say = Progress("delay sweep", progress)
    A = system.delay_free_matrix()
    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise CertificateError(
            f"{system.name}: the delay-free system A0 + sum_k A_k is not Hurwitz; the "
            "frequency sweep certifies [0, h] only (stability windows away from h = 0: "
            "lmicoop.delay.certify_windows)")
    mats_f = _mats(system)
    data = CR.sweep_data(mats_f, [Fraction(float(r)) for r in system.ratios])
    wmax = _dyadic(float_up(data.wmax_bound * (1 + Fraction(1, 2**30))), up=True)
    say(f"{system.name}: {system.n} states, {system.K} delays, |omega| <= {wmax:.6g}; "
        f"first crossing in h <= {H:g} ...")
    h_cross, w_cross, n_est = _first_crossing(data, H, wmax=wmax)
    t1 = time.perf_counter()
    say(f"first crossing h ~ {h_cross:.8g} (omega ~ {w_cross:.6g}), {n_est} boxes, "
        f"{t1 - t0:.1f} s")
    h_b = _dyadic(H if math.isinf(h_cross) else h_cross * (1 - backoff), up=False)
    leaves, tries, steps = None, 0, []
    bo = backoff
    while True:
        leaves, bad, tried = _rigorous_cover(data, wmax, h_b, max_boxes, say)
        steps.append({"h": h_b, "verified": leaves is not None, "boxes_tried": tried})
        if leaves is not None:
            break
        tries += 1
        if tries >= 3:
            raise CertificateError(
                f"{system.name}: no rigorous cover of [0, {wmax:.6g}] x [0, {h_b:.6g}] "
                f"({tried} boxes tried; a box near omega = {(bad[0] + bad[1]) / 2:.6g}, "
                f"h = {(bad[2] + bad[3]) / 2:.6g} cannot be cleared)")
        bo = min(0.5, 10 * bo)
        h_b = _dyadic(min(h_b, bad[2]) * (1 - bo) if bad[2] > 0 else h_b * (1 - bo),
                      up=False)
        say(f"cover failed; backing off to h = {h_b:.8g}")
    t2 = time.perf_counter()
    say(f"rigorous cover of [0, {h_b:.8g}]: {len(leaves)} boxes, {t2 - t1:.1f} s")
    mats = {f"A{k}": a for k, a in enumerate(mats_f)}
    hurwitz = _hurwitz_claim(system, mats)
    mats["ratios"] = np.array([[float(r) for r in system.ratios]])
    mats["h"] = np.array([[h_b]])
    mats["wmax"] = np.array([[wmax]])
    leaves.sort(key=lambda b: (b[2], b[0]))
    chunks = [np.array(leaves[i:i + _CHUNK], dtype=float) for i in range(0, len(leaves), _CHUNK)]
    box_names = [f"boxes{j}" for j in range(len(chunks))]
    mats.update(zip(box_names, chunks))
    names = [f"A{k}" for k in range(system.K + 1)]
    con = Constraint("no_imaginary_root",
                     E.delay_sweep([E.mat(nm) for nm in names], E.mat("ratios"), E.mat("h"),
                                   E.mat("wmax"), [E.mat(b) for b in box_names]),
                     "no-crossing", "0")
    sweep_claim = Claim(
        name="no_imaginary_root",
        reference="small-gain exclusion of M(omega, h) = i omega I - A0 - sum_k A_k "
                  "exp(-i omega r_k h) on a cover of [0, wmax] x [0, h] (rigorous floating "
                  "point, Rump's Cholesky test)",
        kind="frequency-sweep",
        values={"h": h_b, "wmax": wmax, "boxes": len(leaves)},
        statement=(f"{system.name}: no characteristic root on the imaginary axis for any "
                   f"constant delay scale h in [0, {h_b:.12g}]; with the delay-free matrix "
                   "Hurwitz, the system is exponentially stable for every such h (retarded "
                   "type: roots reach Re s >= 0 only across the axis)")[:2000],
        constraints=(con,))
    claims = [hurwitz, sweep_claim]
    problem = {"system": _system_dict(system), "variation": "constant", "method":
               "frequency-sweep", "parameter": "h", "h_max": float(H).hex(),
               "backoff": float(backoff).hex(),
               "crossing_estimate": None if math.isinf(h_cross) else float(h_cross).hex(),
               "steps": _jsonable(steps)}
    provenance = {"generator": "lmicoop.delay.sweep",
                  "method": "floating-point branch and bound in h order (first crossing), "
                            "then a rigorous halving cover (lmicoop.verification.frequency_sweep)",
                  "time_s": round(t2 - t0, 3)}
    title = (f"{system.name}: stable for every constant delay scale in [0, {h_b:.10g}] "
             "(frequency sweep)")
    cert = Certificate.build(kind=KIND, title=title[:500], matrices=mats, claims=claims,
                             problem=problem, provenance=provenance)
    ver = cert.verify(mode=verify_mode)
    if not ver.ok:
        raise CertificateError(f"the {KIND} certificate of {system.name!r} does not verify "
                               f"({', '.join(ver.failed) or 'hash mismatch'}); please report "
                               "this")
    t3 = time.perf_counter()
    say(f"certified h = {h_b:.8g} (verified in {t3 - t2:.1f} s)")
    delays = {f"tau{k + 1}": float(r) * h_b for k, r in enumerate(system.ratios)}
    info = {"boxes": len(leaves), "crossing_estimate": h_cross, "omega_crossing": w_cross,
            "wmax": wmax, "estimate_boxes": n_est, "time_estimate_s": t1 - t0,
            "time_cover_s": t2 - t1, "time_verify_s": t3 - t2}
    return SweepBound(
        parameter="h", value=h_b, h=h_b, gain=None, variation="constant", rate=None,
        method="frequency-sweep", order=None, delays=delays,
        bracket=(h_b, h_cross), steps=tuple(steps), margin=0.0,
        constraints=(con,), decision={"X0": mats["X0"]},
        data={k: v for k, v in mats.items() if k != "X0"},
        statement=sweep_claim.statement, reference=sweep_claim.reference,
        time_s=t3 - t0, system_name=system.name, certificate=cert, exact_delays=delays,
        info=info)
