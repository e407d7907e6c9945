"""Analysis of switched observers and closed loops (thesis ch. 4): Floquet data, averaging.

* :func:`floquet` -- monodromy matrix, multipliers and rate (floating point, for reports);
* :func:`rigorous_floquet` -- rigorous bounds ``lo <= rho(Phi) <= hi`` of the spectral radius of
  the monodromy matrix of the *stored data* (exact rationals, ``arb_mat`` enclosures), an
  independent check of the certificates;
* :func:`averaging_report` -- the thesis's averaged matrix ``R`` (corrected and as printed),
  the averaged system matrix ``M_bar`` and the true periodic behaviour side by side;
* :func:`averaged_R_certificate` -- an exactly verifiable certificate that ``R`` *is* Hurwitz
  (``P > 0``, ``sym(P R) < 0``) or that it is *not* (``sym(X R) > 0`` and ``z^T X z > 0``: then
  ``R`` has an eigenvalue with positive real part, Ostrowski-Schneider).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..errors import CertificateError

__all__ = [
    "FloquetReport",
    "floquet",
    "rigorous_floquet",
    "averaging_report",
    "averaged_R_certificate",
]


@dataclass(frozen=True)
class FloquetReport:
    """Monodromy ``Phi``, its multipliers, ``rho = max |multiplier|`` and ``ln(rho) / T``."""

    Phi: np.ndarray
    multipliers: np.ndarray
    rho: float
    exponent: float
    period: float

    @property
    def stable(self) -> bool:
        return self.rho < 1


def floquet(system, signal) -> FloquetReport:
    """Floating-point Floquet data of ``system`` under the periodic ``signal``."""
    from .systems import monodromy

    Phi = monodromy(system, signal)
    mult = np.linalg.eigvals(Phi)
    rho = float(np.max(np.abs(mult)))
    return FloquetReport(Phi, mult, rho, math.log(rho) / signal.period if rho > 0 else -math.inf,
                         signal.period)


def _exact_modes(system):
    """Every mode matrix evaluated exactly from the stored data (what certificates speak of)."""
    from ..verification.exact_matrix import ExactMatrix
    from ..verification.expr import eval_exact

    env = {k: ExactMatrix.from_floats(np.asarray(v, dtype=float))
           for k, v in system.matrices.items()}
    return {k: eval_exact(t, env) for k, t in system.trees.items()}


def rigorous_floquet(system, signal, *, prec: int = 128) -> tuple[float, float]:
    """Rigorous ``(lo, hi)`` with ``lo <= rho(Phi) <= hi`` for the stored data and durations.

    Independent of the certificates: the mode matrices are evaluated exactly from the stored
    data, ``Phi`` is enclosed with ``arb_mat.exp`` and its eigenvalues with ``acb_mat.eig``.
    """
    from ..verification.rigorous_expm import monodromy_enclosure, spectral_radius_bounds
    from .systems import _segments

    segs = _segments(signal)
    modes = _exact_modes(system)
    B = monodromy_enclosure([modes[k] for k, _ in segs], [d for _, d in segs], prec=prec)
    return spectral_radius_bounds(B, prec=prec)


def averaging_report(topology, signal, G, mu: float) -> dict:
    """Averaged conditions vs. the periodic truth for observer gains ``G`` and ``mu``.

    Returns a dict with ``R`` (corrected, ``T S - mu sum zeta_i G_i C*_i``), ``R_printed``
    (``N T S - ...``), their spectral abscissas divided by ``T`` (rates), the averaged observer
    matrix ``M_bar = (1/T) int M dt`` and its abscissa, the monodromy spectral radius and the
    Floquet exponent ``ln(rho)/T`` (negative: converges).
    """
    from .averaged import averaged_matrix, thesis_averaged_matrix
    from .systems import _segments, observer_error_system

    T = signal.period
    R = averaged_matrix(topology, signal, G, mu)
    Rp = thesis_averaged_matrix(topology, signal, G, mu)
    obs = observer_error_system(topology, G, mu)
    Mbar = sum(d * obs.floats[k] for k, d in _segments(signal)) / T
    fl = floquet(obs, signal)
    return {
        "R": R, "R_printed": Rp,
        "R_abscissa": float(np.max(np.linalg.eigvals(R).real)) / T,
        "R_printed_abscissa": float(np.max(np.linalg.eigvals(Rp).real)) / T,
        "R_hurwitz": bool(np.max(np.linalg.eigvals(R).real) < 0),
        "M_bar_abscissa": float(np.max(np.linalg.eigvals(Mbar).real)),
        "rho": fl.rho, "floquet_exponent": fl.exponent, "converges": fl.stable,
    }


def averaged_R_certificate(topology, signal, G, mu: float, *, verify_mode: str = "exact"):
    """Exact certificate of the averaged condition of Lemma 4.3.2, whichever way it goes.

    ``R`` Hurwitz: ``P > 0``, ``P R + R^T P < 0``.  ``R`` not Hurwitz: ``X R + R^T X > 0`` and
    ``z^T X z > 0`` (if ``R`` were Hurwitz, ``X = -int e^{R^T t} (X R + R^T X) e^{R t} dt``
    would be negative definite).  ``R`` is built in the certificate from the stored data
    (durations, ``C_w``, ``G_i``, ``zeta``, ``mu``); ``zeta`` is stored as computed.

    Returns
    -------
    (Certificate, VerificationReport, bool)
        The last item is True when ``R`` was certified Hurwitz.

    Raises
    ------
    CertificateError
        ``R`` has an eigenvalue on the imaginary axis (no strict certificate either way).
    """
    from scipy.linalg import solve_continuous_lyapunov

    from ..verification import expr as E
    from .averaged import averaged_matrix, averaged_zeta
    from .periodic import _store_durations
    from .systems import _certify, _one, _segments, _tok

    segs = _segments(signal)
    N, q = topology.N, topology.q
    R = averaged_matrix(topology, signal, G, mu)
    ev = np.linalg.eigvals(R)
    if np.min(np.abs(ev.real)) < 1e-9 * max(1.0, float(np.max(np.abs(ev)))):
        raise CertificateError("R has an eigenvalue on the imaginary axis; no strict certificate")
    mats = {"S": topology.S, "mu": _one(mu)}
    tau = _store_durations(segs, mats)
    z = averaged_zeta(topology, signal)
    lead = []
    for i in range(1, N + 1):
        Gi = np.asarray(G[i - 1], float)
        terms = []
        for tn, (k, _) in zip(tau, segs):
            C = topology.Cw_of(k, i)
            if C.size and np.any(C != 0) and np.any(Gi != 0):
                mats[f"Cw_{_tok(k)}_{i}"] = C
                terms.append(E.kron(E.mat(tn), E.mat(f"Cw_{_tok(k)}_{i}")))
        if terms:
            mats[f"G_{i}"] = Gi
            mats[f"zeta_{i}"] = _one(z[i - 1])
            lead.append(E.kron(E.mat(f"zeta_{i}"), E.matmul(E.mat(f"G_{i}"), E.add(*terms))))
    Rt = E.kron(E.add(*[E.mat(t) for t in tau]), E.mat("S"))
    if lead:
        Rt = E.sub(Rt, E.kron(E.mat("mu"), E.add(*lead)))
    hurwitz = bool(np.max(ev.real) < 0)
    if hurwitz:
        P = solve_continuous_lyapunov(R.T, -np.eye(q))
        P = (P + P.T) / 2
        mats["P"] = P
        F = P @ R + R.T @ P
        cons = (Constraint("P_pos", E.mat("P"), ">",
                           number_str(0.5 * float(np.min(np.linalg.eigvalsh(P))))),
                Constraint("decrease", E.sym(E.matmul(E.mat("P"), Rt)), "<",
                           number_str(-0.5 * float(np.max(np.linalg.eigvalsh(F))))))
        claim = Claim("R_hurwitz", "Lemma 4.3.2, eq. (4.8) (corrected: T S)",
                      "the averaged matrix R = T S - mu sum zeta_i G_i C*_i is Hurwitz: P > 0, "
                      "P R + R^T P < 0", cons, kind="hurwitz")
    else:
        X = solve_continuous_lyapunov(R.T, np.eye(q))
        X = (X + X.T) / 2
        w, V = np.linalg.eigh(X)
        zv = V[:, -1:]
        mats.update({"X": X, "z": zv})
        F = X @ R + R.T @ X
        cons = (Constraint("increase", E.sym(E.matmul(E.mat("X"), Rt)), ">",
                           number_str(0.5 * float(np.min(np.linalg.eigvalsh(F))))),
                Constraint("witness", E.matmul(E.T(E.mat("z")), E.mat("X"), E.mat("z")), ">",
                           number_str(0.5 * float(w[-1]))))
        claim = Claim("R_not_hurwitz", "Lemma 4.3.2, eq. (4.8) (corrected: T S)",
                      "the averaged matrix R = T S - mu sum zeta_i G_i C*_i is NOT Hurwitz: "
                      "X R + R^T X > 0 with z^T X z > 0 (Lyapunov / Ostrowski-Schneider)",
                      cons, kind="not-hurwitz")
    cert, ver = _certify("switching-averaged-R", f"{topology.name}: averaged matrix R", mats,
                         [claim], {"sequence": [str(k) for k, _ in segs],
                                   "durations": [number_str(d) for _, d in segs]}, verify_mode)
    return cert, ver, hurwitz
