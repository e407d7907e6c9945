"""Why user-supplied gains fail: the property named, for a :class:`~lmicoop.errors.ClaimError`.

:func:`lmicoop.design_corp` with ``gains=...`` *checks* the user's gains.  When they do not
stabilise, that is a claim failing on the user's data (CLI exit 1), not a design failure
(exit 4).  :func:`given_gains_failure` names the failing property from the block-triangular
structure of the closed loop (2.16): its spectrum is the union of the spectra of
``A_i + B_i K1_i``, ``A_i + H_i Cx_i`` (output feedback) and the observer error matrix ``M``
of (2.10), whose convergence needs the averaged matrix ``R`` of (2.15) Hurwitz.
"""

from __future__ import annotations

import numpy as np

from ..errors import ClaimError

__all__ = ["given_gains_failure", "claim_failure"]

#: which given gain a certificate claim rests on (claim-name prefix -> gains keys)
_CLAIM_GAINS = {"K1_": {"K1"}, "H_": {"H"}, "R_hurwitz": {"G", "P"},
                "closed_loop_hurwitz": {"K1", "H", "G", "P"}}


def _abscissa(M) -> float:
    M = np.asarray(M, dtype=float)
    return float(np.max(np.linalg.eigvals(M).real)) if M.size else -np.inf


def given_gains_failure(problem, gains, G, mu: float, feedback: str, given) -> ClaimError | None:
    """A :class:`ClaimError` naming each property the *given* gains break, or ``None``.

    Parameters
    ----------
    gains : sequence of dict
        Per agent ``K1`` (and ``H`` for output feedback), given or designed.
    G : sequence of array or None
        Observer gains ``G_i`` (``None`` when not yet known).
    given : collection of str
        The keys the user supplied (``K1``, ``H``, ``G``, ``P``); only those are blamed.
    """
    from .observer import averaged_matrix, observer_error_matrix

    bad = []
    for key, label, closed, claim, ref in (
            ("K1", "A_i + B_i K1_i", lambda ag, g: ag.A + ag.B @ g["K1"], "K1_i_stabilizes",
             "Remark 2.4.3"),
            ("H", "A_i + H_i Cx_i", lambda ag, g: ag.A + g["H"] @ ag.Cx, "H_i_stabilizes",
             "eq. (2.24)")):
        if key not in given or (key == "H" and feedback != "output"):
            continue
        worst = {i: _abscissa(closed(ag, g)) for i, (ag, g) in
                 enumerate(zip(problem.agents, gains), start=1) if g.get(key) is not None}
        who = [i for i, a in worst.items() if not a < 0]
        if who:
            bad.append(f"{key} does not stabilise {label} for agent(s) "
                       f"{', '.join(map(str, who))} (spectral abscissa up to "
                       f"{max(worst[i] for i in who):.4g}; claim {claim}, {ref})")
    if "G" in given and G is not None:
        a = _abscissa(averaged_matrix(problem, G, mu))
        if not a < 0:
            bad.append(f"the observer gains G_i with mu = {mu:g} make the averaged matrix R "
                       f"of (2.15) not Hurwitz (spectral abscissa {a:.4g}; claim R_hurwitz, "
                       "Lemma 2.4.3)")
        else:
            a = _abscissa(observer_error_matrix(problem, G, mu))
            if not a < 0:
                bad.append(f"the observer gains G_i with mu = {mu:g} make the observer error "
                           f"system (2.10) not Hurwitz (spectral abscissa {a:.4g}; claim "
                           "closed_loop_hurwitz)")
    if not bad:
        return None
    return ClaimError("the given gains fail: " + "; ".join(bad))


def claim_failure(report, given) -> ClaimError | None:
    """A :class:`ClaimError` when a failing claim of ``report`` rests on given gains."""
    blamed = []
    for name in report.failed:
        for prefix, keys in _CLAIM_GAINS.items():
            if name.startswith(prefix) and keys & set(given):
                c = report[name]
                blamed.append(f"{name} ({c.reference})")
                break
    if not blamed:
        return None
    return ClaimError("the given gains fail claim(s) " + ", ".join(blamed)
                      + " of their certificate")
