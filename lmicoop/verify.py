"""Re-check every claim of a certificate from the stored data alone.

No SDP solver is called and no stored eigenvalue is trusted: each constraint's
matrix is recomputed from the certificate's exact matrices (every number read as
the rational it spells) and its definiteness is *proved* or *refuted* by
:mod:`lmicoop.verification.definiteness`:

- ``mode="exact"``: exact rational evaluation, then a floating Cholesky with an
  exact residual bound, or an exact decision when no margin can be shown;
- ``mode="fast"``: floating-point evaluation with a rigorous error bound and
  Rump's Cholesky test;
- ``mode="auto"``: exact for blocks up to :data:`EXACT_AUTO_LIMIT` rows, else fast.

A claim holds only when every constraint is proved.  Non-strict claims that
cannot be decided exactly are reported "within tolerance", never as true.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from .claims import _by_name
from .errors import CertificateFormatError, InputValueError, VerificationError

__all__ = ["verify", "verify_file", "VerificationReport", "ClaimResult", "ConstraintResult",
           "EXACT_AUTO_LIMIT"]

#: ``mode="auto"`` uses exact arithmetic for blocks with at most this many rows.
EXACT_AUTO_LIMIT = 300

EXIT_OK, EXIT_CLAIM_FAILED, EXIT_INVALID, EXIT_TAMPERED = 0, 1, 2, 3


@dataclass(frozen=True)
class ConstraintResult:
    """Decision on one constraint: status, certified margin (exact and decimal), method."""

    name: str
    sense: str
    claimed_margin: str
    status: str
    certified_margin: str | None
    margin_decimal: str
    method: str
    detail: str
    size: tuple
    tolerance: str = ""

    def to_dict(self) -> dict:
        return dict(self.__dict__, size=list(self.size))


@dataclass(frozen=True)
class ClaimResult:
    """Decision on one claim: it ``holds`` iff every constraint is ``proved``."""

    name: str
    reference: str
    statement: str
    informative: bool
    status: str  # "holds" | "fails" | "within_tolerance" | "unknown"
    constraints: tuple

    @property
    def holds(self) -> bool:
        return self.status == "holds"

    def to_dict(self) -> dict:
        return {
            "name": self.name, "reference": self.reference, "statement": self.statement,
            "informative": self.informative, "status": self.status,
            "constraints": [c.to_dict() for c in self.constraints],
        }


@dataclass(frozen=True)
class VerificationReport:
    """Outcome of :func:`verify`.

    ``ok`` is True iff every non-informative claim holds and the content hash matches.
    """

    mode: str
    claims: tuple
    hash_ok: bool

    @property
    def failed(self) -> list:
        """Names of required (non-informative) claims that do not hold."""
        return [c.name for c in self.claims if not c.informative and not c.holds]

    @property
    def undecided(self) -> list:
        """Names of required claims this mode could not decide (status ``unknown``)."""
        return [c.name for c in self.claims if not c.informative and c.status == "unknown"]

    @property
    def ok(self) -> bool:
        return not self.failed and self.hash_ok

    @property
    def verdict(self) -> str:
        """One word: ``verified``, ``failed`` (a required claim is refuted or only holds
        within a tolerance), ``undecided`` (no required claim fails but some could not be
        decided in this mode) or ``tampered`` (claims hold, content hash mismatch)."""
        if self.failed:
            return "undecided" if len(self.undecided) == len(self.failed) else "failed"
        return "tampered" if not self.hash_ok else "verified"

    @property
    def exit_code(self) -> int:
        """0 all hold; 1 a required claim fails (or is undecided; the CLI reports that as 5,
        "could not be carried out"); 3 claims hold but the content hash mismatches."""
        if self.failed:
            return EXIT_CLAIM_FAILED
        if not self.hash_ok:
            return EXIT_TAMPERED
        return EXIT_OK

    def __getitem__(self, name: str) -> ClaimResult:
        return _by_name(self.claims, name)

    def summary(self) -> str:
        """Readable report: required claims, then informative claims (which never affect
        validity), then the verdict."""
        def line(c, tag):
            margins = ", ".join(
                f"{k.name}: {k.status}"
                + ("" if k.margin_decimal is None else f" margin>={k.margin_decimal}")
                + f" [{k.method}]" for k in c.constraints
            )
            return f"[{tag}] {c.name} — {c.reference}: {margins}"

        lines = [line(c, {"holds": "OK  ", "fails": "FAIL", "within_tolerance": "TOL ",
                          "unknown": "??? "}[c.status])
                 for c in self.claims if not c.informative]
        info = [c for c in self.claims if c.informative]
        if info:
            lines.append("informative claims (reported only; they do not affect validity):")
            lines += [line(c, {"holds": "info: holds", "fails": "info: does not hold",
                               "within_tolerance": "info: within tolerance only",
                               "unknown": "info: undecided"}[c.status]) for c in info]
        if not self.hash_ok:
            lines.append("[FAIL] sha256: the content was edited after the certificate was written")
        v = self.verdict
        if v == "verified":
            verdict = "VERIFIED"
        elif v == "undecided":
            verdict = (f"UNDECIDED: {', '.join(self.undecided)} could not be decided in mode "
                       f"{self.mode} (neither proved nor refuted; exact mode may decide)")
        elif v == "failed":
            verdict = "FAILED: " + ", ".join(self.failed)
        else:
            verdict = "FAILED: content hash mismatch"
        lines.append(f"{verdict} (mode {self.mode})")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"ok": self.ok, "verdict": self.verdict, "mode": self.mode,
                "hash_ok": self.hash_ok, "failed": self.failed, "undecided": self.undecided,
                "claims": [c.to_dict() for c in self.claims]}


def _decide_constraint(con, env, mode: str):
    """Evaluate one constraint (exactly or with rigorous float error) and decide it."""
    from .verification import definiteness, expr, expr_float, expr_symmetry
    from .verification.numbers import parse_number

    margin = parse_number(con.margin)
    rows, cols = _shape_of(con, env)
    use = mode if mode != "auto" else ("exact" if rows <= EXACT_AUTO_LIMIT else "fast")
    ctx = f"constraint '{con.name}'"
    if con.sense == "root":  # [two-sided] a characteristic root of a delay system
        from .verification.roots import decide_root_constraint

        return decide_root_constraint(con, env, margin), use
    if con.sense == "interval-stable":  # [interval] every constant delay of an interval
        from .verification.delay_interval import decide_interval_constraint

        return decide_interval_constraint(con, env, margin), use
    if con.sense in ("segment-hurwitz", "segment-unstable"):  # [two-sided] guardian map
        from .verification.segment import decide_segment_constraint

        return decide_segment_constraint(con, env), use
    if con.sense == "no-crossing":  # [issue 13] a rigorous frequency sweep of a delay system
        from .verification.frequency_sweep import decide_sweep_constraint

        return decide_sweep_constraint(con, env), use
    from .verification.sparse_decide import maybe_decide  # large sparse blocks (issue 8)

    if (d := maybe_decide(con, env, margin, use, rows)) is not None:
        return d, use
    if use == "exact" and expr.contains_expm(con.expr):  # [switching] expm: a rigorous ball
        return _decide_ball(con, env, margin, ctx), use
    if con.sense == "norm<=":
        return definiteness.decide_norm_constraint(con.expr, env, margin, mode=use,
                                                   context=ctx), use
    if use == "exact":
        F = expr.eval_exact(con.expr, env, context=ctx)
        return definiteness.decide(F, con.sense, margin, mode="exact"), use
    V, E = expr_float.eval_float(con.expr, env, context=ctx)
    symmetric = rows == cols == 1 or expr_symmetry.structurally_symmetric(con.expr, env,
                                                                          context=ctx)
    return definiteness.decide((V, E), con.sense, margin, mode="fast", symmetric=symmetric), use


def _decide_ball(con, env, margin, ctx):
    """[switching] Exact-mode decision of a constraint whose tree contains ``expm``.

    ``eval_ball`` gives the exact center ``C`` and a radius ``R`` with ``|F - C| <= R``; with
    ``rho >= ||R||_F >= ||F - C||_2`` (and ``F - C`` symmetric when ``F`` and ``C`` are),
    ``C <= -(m + rho) I`` proves ``F <= -m I`` (likewise for the other senses), and
    ``||C||_F <= b - rho`` proves ``||F||_F <= b``.  A ball never refutes: failures are unknown.
    """
    from .verification import definiteness, expr_float
    from .verification.decision import Decision, _sqrt_up, decimal_floor

    try:
        C, R = expr_float.eval_ball(con.expr, env, context=ctx)
    except VerificationError as exc:  # e.g. the enclosure overflows double precision
        return Decision("unknown", None, None, "exact-ball", "", str(exc), con.sense, margin)
    if not all(map(lambda x: x == x and x != float("inf"), R.ravel().tolist())):
        return Decision("unknown", None, None, "exact-ball", "", "the enclosure is not finite",
                        con.sense, margin)
    rho = _sqrt_up(sum((Fraction(x) ** 2 for x in R.ravel().tolist()), Fraction(0)))
    if con.sense == "norm<=":
        if margin - rho < 0:
            return Decision("unknown", None, None, "exact-ball", "", "radius exceeds the bound",
                            con.sense, margin)
        d = definiteness.decide_norm_bound(C, margin - rho, mode="exact")
    else:
        strict = {"<": "<", "<=": "<", ">": ">", ">=": ">"}[con.sense]
        need = margin + rho
        d = definiteness.decide(C, strict if need > 0 else con.sense, need, mode="exact")
    if d.status != "proved":
        return Decision("unknown", None, None, f"exact-ball:{d.method}", d.tolerance,
                        f"center not proved with the radius {float(rho):.3g} added ({d.detail})",
                        con.sense, margin)
    cm = d.certified_margin if con.sense == "norm<=" else d.certified_margin - rho
    return Decision("proved", cm, decimal_floor(cm), f"exact-ball:{d.method}", d.tolerance,
                    f"center proved with margin + radius bound {float(rho):.3g}", con.sense,
                    margin)


def _shape_of(con, env):
    from .verification.expr import infer_shape

    return infer_shape(con.expr, {k: tuple(v.shape) for k, v in env.items()})


def _claim_status(decisions) -> str:
    st = [d.status for d in decisions]
    if all(s == "proved" for s in st):
        return "holds"
    if any(s == "refuted" for s in st):
        return "fails"
    if any(s == "unknown" for s in st):
        return "unknown"
    return "within_tolerance"


def verify(cert, *, mode: str = "auto") -> VerificationReport:
    """Re-check every claim of ``cert`` without any solver.

    Parameters
    ----------
    cert : Certificate
    mode : {"auto", "exact", "fast"}

    Returns
    -------
    VerificationReport
    """
    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"verify mode must be 'auto', 'exact' or 'fast', got {mode!r}")
    from .verification.exact_matrix import decode_matrix

    try:
        env = {name: decode_matrix(enc, name) for name, enc in cert.matrices.items()}
    except CertificateFormatError:
        raise
    results = []
    for claim in cert.claims:
        cres = []
        for con in claim.constraints:
            d, used = _decide_constraint(con, env, mode)
            cm = d.certified_margin
            cres.append(ConstraintResult(
                name=con.name, sense=con.sense, claimed_margin=con.margin, status=d.status,
                certified_margin=None if cm is None else _frac_str(cm),
                margin_decimal=d.margin_decimal, method=f"{used}:{d.method}", detail=d.detail,
                size=tuple(_shape_of(con, env)), tolerance=d.tolerance,
            ))
        results.append(ClaimResult(
            name=claim.name, reference=claim.reference, statement=claim.statement,
            informative=claim.informative, status=_claim_status(cres), constraints=tuple(cres),
        ))
    return VerificationReport(mode=mode, claims=tuple(results), hash_ok=cert.hash_ok)


def verify_file(path, *, mode: str = "auto") -> VerificationReport:
    """Load a certificate file (standard or structured) and verify it, as ``lmicoop verify``.

    What a report or an example prints as VERIFIED must be what this accepts: the file,
    through the loader's schema and structure checks, not the in-memory object.

    Raises
    ------
    CertificateFormatError
        The file does not load (unreadable, schema violation, ...).
    """
    from .scale.certificate import load_certificate

    return load_certificate(path).verify(mode=mode)


def _frac_str(q) -> str:
    q = Fraction(q)
    return f"{q.numerator}/{q.denominator}" if q.denominator != 1 else str(q.numerator)
