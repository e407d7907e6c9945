"""Certificates: claims + evidence + provenance, as plain data and JSON.

A :class:`Certificate` holds named matrices (every entry an exact number string),
a list of :class:`~lmicoop.claims.Claim` objects whose constraints are expression
trees over those matrices, the problem description and provenance.  The JSON
form is validated against ``certificate-v1.schema.json`` on load and carries a
SHA-256 over a canonical serialization of its content.

Loading never executes anything: plain :func:`json.loads` with NaN/Infinity
literals and duplicate keys rejected, a size limit, schema validation, then
structural validation of every matrix and expression.  Writing is atomic
(temporary file + rename), so a certificate is never half-written.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import platform
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import ClassVar

import numpy as np

from .claims import Claim, Constraint, _by_name, sense_rule
from .errors import CertificateFormatError

__all__ = ["Certificate", "CERTIFICATE_VERSION", "MAX_FILE_BYTES", "canonical_hash",
           "claims_from_dicts", "read_limited", "schema_check", "write_atomic"]

CERTIFICATE_VERSION = "1.0"
#: Files larger than this are rejected before parsing.
MAX_FILE_BYTES = 64 * 1024 * 1024


def _schema() -> dict:
    text = resources.files("lmicoop.data").joinpath("certificate-v1.schema.json").read_text()
    return json.loads(text)


_VALIDATOR = []


def schema_check(data: dict, *, source: str = "certificate") -> None:
    """Validate a certificate's JSON form against ``certificate-v1.schema.json``.

    Used on load *and* on build, so a certificate that cannot be loaded is never written.

    Raises
    ------
    CertificateFormatError
        The best-matching schema violation, in one line.
    """
    import jsonschema

    if not _VALIDATOR:
        _VALIDATOR.append(jsonschema.Draft202012Validator(_schema()))
    err = jsonschema.exceptions.best_match(_VALIDATOR[0].iter_errors(data))
    if err is not None:
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        raise CertificateFormatError(f"{source}: schema violation at {where}: "
                                     f"{err.message[:200]}")


def canonical_hash(content: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of ``content`` minus ``sha256``."""
    body = {k: v for k, v in content.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def parse_json_strict(raw: bytes | str, *, source: str = "certificate"):
    """Parse certificate JSON safely: size limit, UTF-8 only, no NaN/Infinity literals,
    no duplicate keys; every failure is a one-line :class:`CertificateFormatError`."""
    if isinstance(raw, bytes):
        if len(raw) > MAX_FILE_BYTES:
            raise CertificateFormatError(f"{source}: over the size limit")
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CertificateFormatError(f"{source}: not UTF-8 text ({exc.reason})") from None

    def no_constants(name):
        raise CertificateFormatError(f"{source}: the literal {name} is not allowed")

    def no_duplicates(pairs):
        keys = [k for k, _ in pairs]
        if len(set(keys)) != len(keys):
            dup = sorted({k for k in keys if keys.count(k) > 1})
            raise CertificateFormatError(f"{source}: duplicate key(s) {dup}")
        return dict(pairs)

    try:
        return json.loads(raw, parse_constant=no_constants, object_pairs_hook=no_duplicates)
    except CertificateFormatError:
        raise
    except (json.JSONDecodeError, RecursionError) as exc:
        raise CertificateFormatError(f"{source}: not valid JSON ({exc})") from None


def _versions() -> dict:
    out = {"python": platform.python_version(), "numpy": np.__version__}
    try:
        from importlib.metadata import version

        out["lmicoop"] = version("lmicoop")
    except Exception:  # pragma: no cover - not installed as a distribution
        out["lmicoop"] = "unknown"
    return out


def write_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically: a temporary file in the same folder, then
    ``os.replace`` (never a half-written certificate); the file gets the usual mode."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give a normal file mode
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_limited(path) -> bytes:
    """The bytes of a certificate file, refusing files over :data:`MAX_FILE_BYTES`."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise CertificateFormatError(f"cannot read {path}: {exc.strerror}") from None
    if size > MAX_FILE_BYTES:
        raise CertificateFormatError(
            f"{path}: file is {size} bytes, over the limit of {MAX_FILE_BYTES}"
        )
    try:
        return path.read_bytes()
    except OSError as exc:
        raise CertificateFormatError(f"cannot read {path}: {exc.strerror}") from None


def claims_from_dicts(items, *, source: str = "certificate") -> tuple:
    """:class:`Claim` objects from their JSON form (the ``claims`` list of a certificate)."""
    try:
        return tuple(
            Claim(
                name=c["name"], reference=c["reference"], statement=c["statement"],
                kind=c["kind"], informative=bool(c["informative"]), values=c["values"],
                constraints=tuple(Constraint(k["name"], k["expr"], k["sense"], k["margin"])
                                  for k in c["constraints"]),
            )
            for c in items
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CertificateFormatError(f"{source}: bad claim ({exc})") from None


@dataclass(frozen=True)
class _CertificateFields:
    """What every certificate format stores (:class:`Certificate`, the structured
    certificates of :mod:`lmicoop.scale.certificate`); ``hash_ok`` is set on loading:
    whether the stored hash matched the content."""

    kind: str
    title: str
    matrices: dict
    claims: tuple
    problem: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    sha256: str = ""
    hash_ok: bool = True
    #: the format's ``certificate_version`` and its matrix fields, in JSON order
    _VERSION: ClassVar[str] = CERTIFICATE_VERSION
    _MATRIX_FIELDS: ClassVar[tuple] = ("matrices",)

    def _content(self) -> dict:
        """The JSON object the hash covers (everything but ``sha256``)."""
        return {
            "certificate_version": self._VERSION,
            "kind": self.kind,
            "title": self.title,
            **{name: getattr(self, name) for name in self._MATRIX_FIELDS},
            "claims": [c.to_dict() for c in self.claims],
            "problem": self.problem,
            "provenance": self.provenance,
        }


@dataclass(frozen=True)
class Certificate(_CertificateFields):
    """A certificate: named exact matrices, claims, problem data and provenance.

    Build one with :meth:`build` (from numpy arrays) or :meth:`load` (from JSON).
    ``matrices`` maps names to the encoded form ``{"shape": [r, c], "data": [...]}``
    so what is verified is exactly what is stored; ``hash_ok`` (set by :meth:`load`): whether
    the stored hash matched the content.
    """

    # construction -------------------------------------------------------------
    @classmethod
    def build(cls, *, kind: str, title: str, matrices: dict, claims, problem: dict | None = None,
              provenance: dict | None = None) -> Certificate:
        """Encode numpy matrices exactly (``float.hex``) and assemble a certificate.

        The result is validated as :meth:`load` would validate its file (schema, then
        structure), so every certificate built can be saved and loaded back.

        Raises
        ------
        CertificateFormatError
            The certificate would violate the schema (e.g. a ``kind`` or name it does not
            allow) or its structure is inconsistent.
        """
        from .verification.exact_matrix import encode_matrix

        enc = {}
        for name, M in matrices.items():
            arr = np.asarray(M)
            if arr.dtype != np.int8:  # int8: small-integer tables (subdivision trees) as ints
                arr = arr.astype(float)
            if arr.ndim != 2:
                arr = arr.reshape(1, -1) if arr.ndim < 2 else arr
            enc[name] = encode_matrix(arr)
        prov = {"versions": _versions(), **(provenance or {})}
        cert = cls(kind=kind, title=title, matrices=enc, claims=tuple(claims),
                   problem=dict(problem or {}), provenance=prov)
        cert.validate_structure()
        d = cert._content()
        d["sha256"] = canonical_hash(d)
        try:
            as_json = json.loads(json.dumps(d, allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise CertificateFormatError(f"certificate {kind!r}: not JSON data ({exc})") from None
        schema_check(as_json, source=f"certificate {kind!r}")
        return cls(kind=kind, title=title, matrices=enc, claims=tuple(claims),
                   problem=dict(problem or {}), provenance=prov, sha256=d["sha256"])

    def to_dict(self) -> dict:
        """JSON-ready dict (a deep copy) including ``sha256``.

        The hash is recomputed from the content, except for a loaded certificate whose
        stored hash did not match: that one keeps its stored hash, so re-saving an
        edited certificate never blesses it.
        """
        d = copy.deepcopy(self._content())
        d["sha256"] = self.sha256 if (self.sha256 and not self.hash_ok) else canonical_hash(d)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"

    def save(self, path) -> Path:
        """Write atomically: a temporary file in the same folder, then ``os.replace``."""
        return write_atomic(path, self.to_json())

    # loading ------------------------------------------------------------------
    @classmethod
    def load(cls, path) -> Certificate:
        """Read and validate a certificate file (never executes anything).

        Raises
        ------
        CertificateFormatError
            Unreadable, too large, invalid JSON, NaN/Infinity literals, duplicate keys,
            schema violation, unknown version, malformed matrices or expressions.
        """
        raw = read_limited(path)
        return cls.from_json(raw, source=str(path))

    @classmethod
    def from_json(cls, raw: bytes | str, *, source: str = "certificate") -> Certificate:
        """Parse JSON text/bytes into a validated certificate (see :meth:`load`)."""
        return cls.from_dict(parse_json_strict(raw, source=source), source=source)

    @classmethod
    def from_dict(cls, data, *, source: str = "certificate") -> Certificate:
        """Validate a parsed JSON object (schema, version, structure) into a certificate."""
        if not isinstance(data, dict):
            raise CertificateFormatError(f"{source}: top level must be a JSON object")
        ver = data.get("certificate_version")
        if ver != CERTIFICATE_VERSION:
            raise CertificateFormatError(
                f"{source}: unknown certificate_version {ver!r} (this lmicoop reads "
                f"{CERTIFICATE_VERSION!r})"
            )
        schema_check(data, source=source)
        claims = claims_from_dicts(data["claims"], source=source)
        cert = cls(
            kind=data["kind"], title=data["title"], matrices=data["matrices"], claims=claims,
            problem=data["problem"], provenance=data["provenance"], sha256=data["sha256"],
        )
        cert.validate_structure(source=source)
        ok = canonical_hash(data) == data["sha256"]
        return cls(
            kind=cert.kind, title=cert.title, matrices=cert.matrices, claims=cert.claims,
            problem=cert.problem, provenance=cert.provenance, sha256=data["sha256"], hash_ok=ok,
        )

    def validate_structure(self, *, source: str = "certificate") -> None:
        """Decode every matrix and infer every expression's shape (no arithmetic)."""
        from .verification.exact_matrix import decode_matrix
        from .verification.expr import infer_shape

        shapes = {}
        for name, enc in self.matrices.items():
            shapes[name] = tuple(decode_matrix(enc, name).shape)
        names = [c.name for c in self.claims]
        if len(set(names)) != len(names):
            raise CertificateFormatError(f"{source}: duplicate claim names")
        from .verification.numbers import parse_number

        for claim in self.claims:
            for key, val in claim.values.items():
                try:
                    parse_number(val)
                except CertificateFormatError as exc:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', value '{key}': {exc}") from None
            for con in claim.constraints:
                try:
                    m = parse_number(con.margin)
                except CertificateFormatError as exc:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}', margin: {exc}"
                    ) from None
                why = sense_rule(con.sense, m, con.expr)
                if why is not None:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': "
                        f"{why}"[:400])
                try:
                    r, c = infer_shape(con.expr, shapes)
                except CertificateFormatError as exc:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': {exc}"
                    ) from None
                if con.sense != "norm<=" and r != c:
                    raise CertificateFormatError(
                        f"{source}: claim '{claim.name}', constraint '{con.name}': "
                        f"a definiteness constraint needs a square matrix, got {r}x{c}"
                    )

    # convenience ----------------------------------------------------------------
    def matrix(self, name: str) -> np.ndarray:
        """A stored matrix as float64 (for simulation and plotting, not for proofs)."""
        from .verification.exact_matrix import decode_matrix

        if name not in self.matrices:
            raise CertificateFormatError(f"certificate has no matrix {name!r}")
        return decode_matrix(self.matrices[name], name).to_float()

    def claim(self, name: str) -> Claim:
        return _by_name(self.claims, name)

    def verify(self, *, mode: str = "auto"):
        """Re-check every claim from the stored data alone (no solver); see
        :func:`lmicoop.verify.verify`."""
        from .verify import verify

        return verify(self, mode=mode)

    def __repr__(self) -> str:
        return (f"Certificate(kind={self.kind!r}, title={self.title!r}, "
                f"{len(self.matrices)} matrices, claims={[c.name for c in self.claims]})")
