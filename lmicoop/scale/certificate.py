"""Structured certificates: per-type claims plus sparse network claims.

A :class:`StructuredCertificate` is the large-N counterpart of
:class:`lmicoop.Certificate`.  Same claims/constraints (:mod:`lmicoop.claims`), same
exact number strings, same SHA-256 integrity rule, plus

* ``sparse_matrices``: triplet matrices ``{"shape", "rows", "cols", "data"}`` for the
  network data (adjacency, ``Sigma = diag(zeta)``, type index, ...), with no dense
  size limit;
* the extra ops of :mod:`lmicoop.verification.sparse` (``diag``, ``blkdiag_index``,
  ``permute``, ``range``) in constraint trees.

JSON: ``"certificate_version": "structured-1.0"`` (the standard loader rejects it
with a one-line message; :func:`load_certificate` reads both kinds).  Verification
(:meth:`StructuredCertificate.verify`) never calls a solver: small constraints go to
the standard exact/fast deciders, large sparse ones to the banded-Cholesky decider.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..certificate import (
    Certificate,
    _CertificateFields,
    _schema,
    _versions,
    canonical_hash,
    claims_from_dicts,
    parse_json_strict,
    read_limited,
)
from ..claims import SPECIAL_SENSES, sense_rule
from ..errors import CertificateFormatError, InputValueError

__all__ = ["StructuredCertificate", "STRUCTURED_VERSION", "load_certificate"]

STRUCTURED_VERSION = "structured-1.0"
_TOP = {"certificate_version", "kind", "title", "matrices", "sparse_matrices", "claims",
        "problem", "provenance", "sha256"}


def _check_top(data: dict, source: str) -> None:
    """The top-level rules of the structured format (keys, types, the schema's ``kind`` and
    claim-name patterns); used on load and on build, so what is built can be loaded."""
    import re

    keys = set(data)
    if keys != _TOP:
        raise CertificateFormatError(f"{source}: keys must be {sorted(_TOP)}; got extra "
                                     f"{sorted(keys - _TOP)} missing {sorted(_TOP - keys)}")
    for k in ("kind", "title", "sha256"):
        if not isinstance(data[k], str):
            raise CertificateFormatError(f"{source}: {k} must be a string")
    for k in ("matrices", "sparse_matrices", "problem", "provenance"):
        if not isinstance(data[k], dict):
            raise CertificateFormatError(f"{source}: {k} must be an object")
    if not isinstance(data["claims"], list) or not data["claims"]:
        raise CertificateFormatError(f"{source}: claims must be a non-empty list")
    props = _schema()["properties"]
    if not re.fullmatch(props["kind"]["pattern"].strip("^$"), data["kind"]):
        raise CertificateFormatError(f"{source}: kind {data['kind']!r} does not match "
                                     f"{props['kind']['pattern']!r}")
    name_pat = _schema()["$defs"]["claim"]["properties"]["name"]["pattern"].strip("^$")
    for c in data["claims"]:
        name = c.get("name") if isinstance(c, dict) else None
        if not isinstance(name, str) or not re.fullmatch(name_pat, name):
            raise CertificateFormatError(f"{source}: claim name {name!r} does not match "
                                         f"{name_pat!r}")


@dataclass(frozen=True)
class StructuredCertificate(_CertificateFields):
    """Claims over dense (small) and sparse (network) matrices, with provenance.

    Build with :meth:`build`, read with :meth:`load`; :meth:`verify` re-checks every
    claim without a solver and returns a :class:`lmicoop.VerificationReport`.
    """

    sparse_matrices: dict = field(default_factory=dict)
    _VERSION: ClassVar[str] = STRUCTURED_VERSION
    _MATRIX_FIELDS: ClassVar[tuple] = ("matrices", "sparse_matrices")

    # what does not depend on the format: Certificate's own methods (they use the shared
    # fields, _content and from_dict only)
    to_dict = Certificate.to_dict
    save = Certificate.save
    load = Certificate.__dict__["load"]
    from_json = Certificate.__dict__["from_json"]
    claim = Certificate.claim

    # construction -------------------------------------------------------------
    @classmethod
    def build(cls, *, kind, title, matrices: dict, sparse_matrices: dict, claims,
              problem=None, provenance=None) -> StructuredCertificate:
        from ..verification.exact_matrix import encode_matrix
        from ..verification.sparse import encode_sparse

        enc = {}
        for name, M in matrices.items():
            arr = np.asarray(M, dtype=float)
            if arr.ndim < 2:
                arr = arr.reshape(1, -1)
            enc[name] = encode_matrix(arr)
        senc = {name: encode_sparse(M) for name, M in sparse_matrices.items()}
        prov = {"versions": _versions(), **(provenance or {})}
        fields = {"kind": kind, "title": title, "matrices": enc, "sparse_matrices": senc,
                  "claims": tuple(claims), "problem": dict(problem or {}), "provenance": prov}
        cert = cls(**fields)
        cert.validate_structure()
        d = cert._content()
        d["sha256"] = canonical_hash(d)
        _check_top(d, f"structured certificate {kind!r}")
        return cls(**fields, sha256=d["sha256"])

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, data, *, source="certificate") -> StructuredCertificate:
        if not isinstance(data, dict):
            raise CertificateFormatError(f"{source}: top level must be a JSON object")
        if data.get("certificate_version") != STRUCTURED_VERSION:
            raise CertificateFormatError(
                f"{source}: unknown certificate_version {data.get('certificate_version')!r} "
                f"(structured certificates have {STRUCTURED_VERSION!r})")
        _check_top(data, source)
        claims = claims_from_dicts(data["claims"], source=source)
        cert = cls(kind=data["kind"], title=data["title"], matrices=data["matrices"],
                   sparse_matrices=data["sparse_matrices"], claims=claims,
                   problem=data["problem"], provenance=data["provenance"], sha256=data["sha256"])
        cert.validate_structure(source=source)
        return replace(cert, hash_ok=canonical_hash(data) == data["sha256"])

    # structure ------------------------------------------------------------------
    def environment(self) -> dict:
        """Decode every matrix: dense ones to ExactMatrix, sparse ones to SparseExact."""
        from ..verification.exact_matrix import decode_matrix
        from ..verification.sparse import decode_sparse

        env = {}
        for name, enc in self.matrices.items():
            env[name] = decode_matrix(enc, name)
        for name, enc in self.sparse_matrices.items():
            if name in env:
                raise CertificateFormatError(f"matrix {name!r} is both dense and sparse")
            env[name] = decode_sparse(enc, name)
        return env

    def validate_structure(self, *, source="certificate", env=None) -> None:
        from ..verification.numbers import parse_number
        from ..verification.sparse import _int_vectors, _shapes, infer_shape_sparse

        env = env if env is not None else self.environment()
        shapes, iv = _shapes(env), _int_vectors(env)
        names = [c.name for c in self.claims]
        if len(set(names)) != len(names):
            raise CertificateFormatError(f"{source}: duplicate claim names")
        for claim in self.claims:
            for val in claim.values.values():
                parse_number(val)
            for con in claim.constraints:
                m = parse_number(con.margin)
                if con.sense in SPECIAL_SENSES:  # [two-sided] dense certificates only
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': sense "
                        f"{con.sense!r} is not available in structured certificates")
                why = sense_rule(con.sense, m, con.expr)
                if why is not None:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': sense "
                        f"{con.sense!r} with margin {con.margin!r} ({why})"[:400])
                r, c = infer_shape_sparse(con.expr, shapes, int_vectors=iv,
                                          context=f"claim '{claim.name}', constraint "
                                                  f"'{con.name}'")
                if con.sense != "norm<=" and r != c:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': a "
                        f"definiteness constraint needs a square matrix, got {r}x{c}")

    # convenience ------------------------------------------------------------------
    def matrix(self, name: str) -> np.ndarray:
        """A stored matrix as a float64 array (dense) or scipy CSR (sparse)."""
        from ..verification.exact_matrix import decode_matrix
        from ..verification.sparse import decode_sparse

        if name in self.matrices:
            return decode_matrix(self.matrices[name], name).to_float()
        if name in self.sparse_matrices:
            return decode_sparse(self.sparse_matrices[name], name).to_csr()
        raise CertificateFormatError(f"certificate has no matrix {name!r}")

    def value(self, claim: str, key: str) -> float:
        from ..verification.numbers import fraction_to_float, parse_number

        return fraction_to_float(parse_number(self.claim(claim).values[key]))

    def verify(self, *, mode: str = "auto"):
        """Re-check every claim from the stored data alone (no solver).

        ``mode``: ``"auto"`` (exact up to 300 rows, rigorous float above), ``"exact"``
        (exact evaluation everywhere; large sparse blocks are then decided by the banded
        test on the exactly rounded matrix) or ``"fast"``.
        """
        from ..verification.sparse_decide import decide_constraint_sparse
        from ..verify import (
            ClaimResult,
            ConstraintResult,
            VerificationReport,
            _claim_status,
            _frac_str,
        )

        if mode not in ("auto", "exact", "fast"):
            raise InputValueError(f"verify mode must be 'auto', 'exact' or 'fast', got {mode!r}")
        env = self.environment()
        from ..verification.sparse import _int_vectors, _shapes, infer_shape_sparse

        shapes, iv = _shapes(env), _int_vectors(env)
        results = []
        for claim in self.claims:
            cres = []
            for con in claim.constraints:
                d, used = decide_constraint_sparse(con, env, mode)
                size = infer_shape_sparse(con.expr, shapes, int_vectors=iv)
                cm = d.certified_margin
                cres.append(ConstraintResult(
                    name=con.name, sense=con.sense, claimed_margin=con.margin, status=d.status,
                    certified_margin=None if cm is None else _frac_str(cm),
                    margin_decimal=d.margin_decimal, method=f"{used}:{d.method}",
                    detail=d.detail, size=tuple(size), tolerance=d.tolerance))
            results.append(ClaimResult(
                name=claim.name, reference=claim.reference, statement=claim.statement,
                informative=claim.informative, status=_claim_status(cres),
                constraints=tuple(cres)))
        return VerificationReport(mode=mode, claims=tuple(results), hash_ok=self.hash_ok)

    def __repr__(self) -> str:
        return (f"StructuredCertificate(kind={self.kind!r}, {len(self.matrices)} dense + "
                f"{len(self.sparse_matrices)} sparse matrices, {len(self.claims)} claims)")


def load_certificate(path):
    """Load a standard (:class:`lmicoop.Certificate`) or structured certificate file."""
    path = Path(path)
    data = parse_json_strict(read_limited(path), source=str(path))
    if isinstance(data, dict) and data.get("certificate_version") == STRUCTURED_VERSION:
        return StructuredCertificate.from_dict(data, source=str(path))
    return Certificate.from_dict(data, source=str(path))
