"""Instability certificates for delay systems: a verified characteristic root with ``Re s > 0``.

The other side of :func:`~lmicoop.delay.search.certify_max_delay`: at a given delay scale
``h`` (constant delays ``tau_k = r_k h``), :func:`delay_instability_certificate` takes the
rightmost root of the spectral method (:func:`~lmicoop.delay.spectrum.rightmost_roots`:
collocation + Newton, floating point), encloses it rigorously (Krawczyk test in ball
arithmetic, :mod:`lmicoop.verification.roots`) and writes a certificate of kind
``delay-instability``: the system data ``A0, A1, ..., AK``, the 1x1 matrix ``h``, the box
``[[re_lo, re_hi], [im_lo, im_hi]]`` and one claim

    ``det(s I - A0 - sum_k A_k e^{-s r_k h}) = 0`` *for some* ``s`` *in the box, with*
    ``Re s >= margin > 0``

(constraint sense ``"root"``; the delays are the trees ``scale(r_k, h)``, so editing ``h``,
a ratio, a matrix or the box changes what is checked).  ``lmicoop verify`` re-derives the
enclosure from these data alone.  Such a root gives the solution ``x(t) = Re(e^{st} v)``,
which grows like ``e^{margin t}``: the system is unstable at this ``h`` (for constant delays,
and therefore for every class of time-varying delays that contains the constant one).

:func:`instability_above` searches the smallest certifiable ``h`` just above a crossing of
the spectral method (``h* (1 + d)`` for ``d = 1e-6, 1e-5, ...``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..errors import CertificateError, InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from ..verification import expr as E
from .systems import DelaySystem

__all__ = ["DelayInstability", "delay_instability_certificate", "instability_above",
           "autonomous_blocks", "matrix_instability_certificate", "REFUTE_STEPS"]

#: relative steps above a spectral crossing tried by :func:`instability_above`
REFUTE_STEPS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)


@dataclass(frozen=True, eq=False)
class DelayInstability(ResultProtocol):
    """A verified characteristic root with ``Re s > 0`` at delay scale ``h``.

    Attributes
    ----------
    h : float
        Delay scale (constant delays ``tau_k = r_k h``).
    gain : float or None
        The gain ``mu`` of the family the system came from (gain brackets), else None.
    root : complex
        Floating-point root (Newton), inside the certified box.
    box : tuple of float
        ``(re_lo, re_hi, im_lo, im_hi)`` stored in the certificate.
    growth : float
        Certified lower bound of ``Re s`` (the margin the verifier proved, rounded down).
    certificate : Certificate
        Kind ``delay-instability``; verified before it is returned.
    verification : VerificationReport
    system_name : str
    """

    _SUMMARY = (("h (unstable)", "h"), ("gain", "gain"), ("Re s >=", "growth"),
                ("root", "root"))

    h: float
    gain: float | None
    root: complex
    box: tuple
    growth: float
    certificate: object
    verification: object
    system_name: str = ""

    def __repr__(self) -> str:
        g = "" if self.gain is None else f", gain={self.gain:.8g}"
        return (f"DelayInstability(h={self.h:.10g}{g}, root={self.root:.6g}, "
                f"Re s >= {self.growth:.3g}, verified={self.verification.ok})")


def _exact(a) -> list:
    return [[Fraction(float(x)) for x in row] for row in np.atleast_2d(np.asarray(a, float))]


def _down(x: float) -> float:
    return float(np.nextafter(x, -np.inf))


def _up(x: float) -> float:
    return float(np.nextafter(x, np.inf))


def autonomous_blocks(system: DelaySystem) -> list:
    """Index sets ``I`` with ``A_k[I, not I] = 0`` for every ``k`` (exactly): the dependency
    closure of each state, smallest first.  ``x_I`` then obeys its own delay equation, and
    ``det Delta`` contains the factor ``det Delta_II`` (block-triangular after a permutation),
    so a root of the block's characteristic equation is a root of the system's."""
    mats = [np.asarray(system.A0, float), *[np.asarray(a, float) for a in system.Ad]]
    dep = np.zeros_like(mats[0], dtype=bool)
    for M in mats:
        dep |= M != 0
    out = []
    for i in range(dep.shape[0]):
        seen, todo = {i}, [i]
        while todo:
            j = todo.pop()
            for k in np.nonzero(dep[j])[0]:
                if int(k) not in seen:
                    seen.add(int(k))
                    todo.append(int(k))
        blk = tuple(sorted(seen))
        if blk not in out:
            out.append(blk)
    return sorted(out, key=len)


def _sub_system(system: DelaySystem, block) -> DelaySystem:
    ix = np.ix_(block, block)
    return DelaySystem(np.asarray(system.A0, float)[ix],
                       [np.asarray(a, float)[ix] for a in system.Ad], ratios=system.ratios,
                       name=f"{system.name} [states {list(block)}]")


def _box_and_margin(enc, frac: float, what: str):
    """``(s, box, margin)`` from a Krawczyk enclosure: the stored box (the enclosure widened
    by ``1e-9 (1 + |s|)``, never across ``Re s = 0``) and the claimed margin."""
    rl, rh, il, ih = (float(x) for x in enc)
    if not rl > 0:
        raise CertificateError(f"{what} is not certified in Re s > 0 (Re s in [{rl:.3g}, "
                               f"{rh:.3g}])")
    s = complex(0.5 * (rl + rh), 0.5 * (il + ih))
    w = 1e-9 * (1.0 + abs(s))
    box = (_down(rl - min(w, 0.5 * rl)), _up(rh + w), _down(il - w), _up(ih + w))
    return s, box, _down(frac * rl)


def _pick_root(system: DelaySystem, h: float) -> complex:
    from .spectrum import rightmost_roots

    roots = rightmost_roots(system, h, count=6)
    best = max(roots, key=lambda z: (round(z.real, 12), z.imag))
    return complex(best.real, abs(best.imag))


def delay_instability_certificate(system: DelaySystem, h: float, *, root: complex | None = None,
                                  gain: float | None = None, margin_fraction: float = 0.5,
                                  verify_mode: str = "auto",
                                  block: tuple | None = None) -> DelayInstability:
    """Certify that ``system`` is unstable at the constant delay scale ``h``.

    Parameters
    ----------
    system : DelaySystem
    h : float
        Delay scale, ``>= 0`` (``tau_k = r_k h``).
    root : complex, optional
        Approximate root to enclose (default: the rightmost root of
        :func:`~lmicoop.delay.spectrum.rightmost_roots`, upper half-plane).
    gain : float, optional
        Recorded in the certificate (a member of a gain family).
    margin_fraction : float
        The claimed margin is this fraction of the certified ``Re s`` (in ``(0, 1]``).
    verify_mode : {"auto", "exact", "fast"}
    block : tuple of int, optional
        An autonomous block ``I`` (:func:`autonomous_blocks`: ``A_k[I, not I] = 0``): the root
        is enclosed for the block's characteristic matrix ``Delta_II`` (a factor of
        ``det Delta``), and the certificate adds the exact equalities ``A_k[I, not I] = 0``
        (decided in exact mode only: kind ``delay-instability-block``).  This certifies roots
        that are multiple for the whole system but simple for the block (e.g. a chain of
        identical scalar loops).

    Returns
    -------
    DelayInstability

    Raises
    ------
    CertificateError
        No root with ``Re s > 0`` near the guess, or the Krawczyk test fails (e.g. a multiple
        root), or the certificate does not verify.
    """
    from ..certificate import Certificate
    from ..verification.roots import enclose_delay_root
    from .bound import _system_dict

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    h = check_scalar(h, name="h", low=0.0)
    frac = check_scalar(margin_fraction, name="margin_fraction", low=0.0, high=1.0,
                        strict_low=True)
    full = system
    if block is not None:
        n = system.A0.shape[0]
        block = tuple(sorted({int(i) for i in block}))
        if not block or block[0] < 0 or block[-1] >= n:
            raise InputValueError(f"block must list state indices in 0..{n - 1}")
        rest = [i for i in range(n) if i not in block]
        for M in (system.A0, *system.Ad):
            if rest and np.any(np.asarray(M, float)[np.ix_(block, rest)] != 0):
                raise InputValueError(f"states {list(block)} are not an autonomous block "
                                      "(A_k[I, not I] != 0)")
        system = _sub_system(system, block)
    s0 = _pick_root(system, h) if root is None else complex(root)
    if not s0.real > 0:
        raise CertificateError(f"{system.name}: no characteristic root with Re s > 0 at h = "
                               f"{h:.10g} (rightmost {s0:.6g}); nothing to certify as unstable")
    mats_f = [system.A0, *system.Ad]
    exact = [_exact(a) for a in mats_f]
    hq = Fraction(h)
    taus = [Fraction(float(r)) * hq for r in system.ratios]
    enc = enclose_delay_root(exact, taus, s0)
    if enc is None:
        raise CertificateError(f"{system.name}: the Krawczyk test fails at h = {h:.10g} near "
                               f"s = {s0:.6g} (multiple or ill-conditioned root?)")
    s, box, margin = _box_and_margin(enc, frac, f"{system.name}: the enclosed root at h = "
                                                f"{h:.10g}")
    full_f = [full.A0, *full.Ad]
    names = [f"A{k}" for k in range(len(full_f))]
    mats = {nm: np.asarray(a, float) for nm, a in zip(names, full_f)}
    mats["h"] = np.array([[h]])
    mats["box"] = np.array([[box[0], box[1]], [box[2], box[3]]])
    tau_trees = [E.scale(number_str(float(r)), E.mat("h")) for r in system.ratios]
    a_trees = [E.mat(nm) for nm in names]
    extra = ()
    if block is not None:
        rest = [i for i in range(full.A0.shape[0]) if i not in block]
        a_trees = [{"op": "select", "arg": t, "rows": list(block), "cols": list(block)}
                   for t in a_trees]
        extra = tuple(Constraint(f"autonomous_block_{nm}", {"op": "select", "arg": E.mat(nm),
                                                             "rows": list(block),
                                                             "cols": rest}, "norm<=", "0")
                      for nm in names if rest)
    con = Constraint("characteristic_root", E.delay_char(a_trees, tau_trees, E.mat("box")),
                     "root", number_str(margin))
    g = "" if gain is None else f" (gain {gain:.10g})"
    claim = Claim(
        name="delay_unstable",
        reference="characteristic equation of x' = A0 x + sum_k A_k x(t - r_k h) (constant "
                  "delays); Krawczyk (1969) / Moore (1977) in ball arithmetic",
        kind="instability",
        values={"h": h, "re_s": s.real, "im_s": s.imag, "growth_rate": margin,
                **({} if gain is None else {"gain": gain})},
        statement=(f"{system.name}{g} at h = {h:.12g}: det(s I - A0 - sum_k A_k exp(-s r_k h)) "
                   "= 0 for some s in the stored box with Re s >= margin > 0, so "
                   "x(t) = Re(exp(s t) v) is a solution growing like exp(margin t): the system "
                   "is unstable at this h"
                   + ("" if block is None else
                      f" (the root is one of the block of states {list(block)}: "
                      "A_k[I, not I] = 0 exactly, so det Delta_II divides det Delta)"))[:2000],
        constraints=(con, *extra))
    problem = {"system": _system_dict(full), "h": float(h).hex(),
               "block": None if block is None else list(block),
               "gain": None if gain is None else float(gain).hex(),
               "root_estimate": [float(s0.real).hex(), float(s0.imag).hex()]}
    provenance = {"generator": "lmicoop.delay.refute",
                  "method": "spectral collocation + Newton (rightmost_roots), Krawczyk "
                            "enclosure (python-flint acb, lmicoop.verification.roots)"}
    title = f"{system.name}: unstable at h = {h:.10g}{g} (a characteristic root in Re s > 0)"
    kind = "delay-instability" if block is None else "delay-instability-block"
    cert = Certificate.build(kind=kind, title=title[:500], matrices=mats,
                             claims=[claim], problem=problem, provenance=provenance)
    ver = cert.verify(mode=verify_mode)
    if not ver.ok:
        raise CertificateError(f"the delay-instability certificate of {system.name!r} at h = "
                               f"{h:.10g} does not verify ({', '.join(ver.failed)})")
    cm = next(c for c in ver["delay_unstable"].constraints
              if c.name == "characteristic_root").certified_margin
    growth = float(Fraction(cm)) if cm is not None else margin
    return DelayInstability(h=float(h), gain=gain, root=s, box=box, growth=_down(growth),
                            certificate=cert, verification=ver, system_name=full.name)


def instability_above(system_at, x_star: float, *, steps=REFUTE_STEPS, h: float | None = None,
                      verify_mode: str = "auto", block: tuple | None = None):
    """The first ``x = x_star (1 + d)`` (``d`` in ``steps``) at which instability is certified.

    ``system_at(x)`` gives ``(system, h, gain)``: for a delay search ``x`` is ``h``, for a gain
    search the gain.  Returns ``(DelayInstability, tried)`` with the list of points tried;
    the result is None when no point could be certified.  ``block``: an autonomous block
    (see :func:`delay_instability_certificate`).
    """
    tried = []
    for d in steps:
        x = float(x_star) * (1.0 + d)
        if not math.isfinite(x):
            break
        system, hh, gain = system_at(x)
        try:
            res = delay_instability_certificate(system, hh, gain=gain, verify_mode=verify_mode,
                                                block=block)
        except CertificateError as exc:
            tried.append({"x": x, "certified": False, "reason": str(exc)[:200]})
            continue
        tried.append({"x": x, "certified": True, "growth": res.growth})
        return res, tried
    return None, tried


def matrix_instability_certificate(A, *, name: str = "x' = A x", margin_fraction: float = 0.5,
                                   verify_mode: str = "auto",
                                   problem: dict | None = None) -> DelayInstability:
    """Certify that ``x' = A x`` is unstable: an eigenvalue with ``Re s > 0``, enclosed
    rigorously (kind ``matrix-instability``).

    The delay-free case of :func:`delay_instability_certificate` (op ``delay_char`` with no
    delay term: ``det(s I - A) = 0`` for some ``s`` in the stored box with
    ``Re s >= margin > 0``), decided by the same Krawczyk / exclusion code
    (:mod:`lmicoop.verification.roots`).  For static, robust or microgrid closed loops at a
    parameter just beyond a certified one.

    Parameters
    ----------
    A : array_like, square
    name : str
        Recorded in the title and statement.
    margin_fraction : float
        The claimed margin is this fraction of the certified ``Re s``.
    verify_mode : {"auto", "exact", "fast"}
    problem : dict, optional
        Extra data recorded in the certificate's problem section.

    Returns
    -------
    DelayInstability
        ``h = 0``; the certificate has kind ``matrix-instability``.

    Raises
    ------
    CertificateError
        No eigenvalue with ``Re s > 0``, a multiple one (Krawczyk fails), or no verification.
    """
    from ..certificate import Certificate
    from ..validation import check_matrix
    from ..verification.roots import enclose_delay_root

    A = check_matrix(A, name="A", square=True, allow_empty=False)
    frac = check_scalar(margin_fraction, name="margin_fraction", low=0.0, high=1.0,
                        strict_low=True)
    ev = np.linalg.eigvals(A)
    s0 = max(ev, key=lambda z: (round(z.real, 12), z.imag))
    s0 = complex(s0.real, abs(s0.imag))
    if not s0.real > 0:
        raise CertificateError(f"{name}: no eigenvalue with Re s > 0 (rightmost {s0:.6g}); "
                               "nothing to certify as unstable")
    enc = enclose_delay_root([_exact(A)], [], s0)
    if enc is None:
        raise CertificateError(f"{name}: the Krawczyk test fails near s = {s0:.6g} (multiple "
                               "or ill-conditioned eigenvalue?)")
    s, box, margin = _box_and_margin(enc, frac, f"{name}: the enclosed eigenvalue")
    mats = {"A": np.asarray(A, float), "box": np.array([[box[0], box[1]], [box[2], box[3]]])}
    con = Constraint("eigenvalue", E.delay_char([E.mat("A")], [], E.mat("box")), "root",
                     number_str(margin))
    claim = Claim(
        name="matrix_unstable",
        reference="eigenvalue enclosure: Krawczyk (1969) / Moore (1977) in ball arithmetic",
        kind="instability", values={"re_s": s.real, "im_s": s.imag, "growth_rate": margin},
        statement=(f"{name}: det(s I - A) = 0 for some s in the stored box with Re s >= "
                   "margin > 0, so x(t) = Re(exp(s t) v) is a solution growing like "
                   "exp(margin t): the system is unstable")[:2000],
        constraints=(con,))
    cert = Certificate.build(
        kind="matrix-instability", title=f"{name}: unstable (an eigenvalue in Re s > 0)"[:500],
        matrices=mats, claims=[claim],
        problem={"n": int(A.shape[0]), "root_estimate": [float(s0.real).hex(),
                                                         float(s0.imag).hex()],
                 **(problem or {})},
        provenance={"generator": "lmicoop.delay.refute.matrix_instability_certificate",
                    "method": "numpy eigenvalues, Krawczyk enclosure (python-flint acb)"})
    ver = cert.verify(mode=verify_mode)
    if not ver.ok:
        raise CertificateError(f"the matrix-instability certificate of {name!r} does not "
                               f"verify ({', '.join(ver.failed)})")
    cm = ver["matrix_unstable"].constraints[0].certified_margin
    growth = float(Fraction(cm)) if cm is not None else margin
    return DelayInstability(h=0.0, gain=None, root=s, box=box, growth=_down(growth),
                            certificate=cert, verification=ver, system_name=name)
