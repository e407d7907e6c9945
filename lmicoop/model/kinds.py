"""Problem kinds: the ``kind:`` key of a problem file names the room that reads it.

A problem file is a YAML/JSON mapping; ``kind`` (default ``corp``) selects a *kind module*
that turns the mapping into a problem object and knows how to check, design and simulate
it. The CLI (``lmicoop check | design | verify | simulate FILE``) only dispatches here.

A kind module exposes four pure functions (the contract every room implements)::

    parse(data: dict, *, source: str) -> problem file object
        # frozen; raises InputValueError with a one-line message naming the key
    check(pf, **options) -> report
        # report has .ok (bool), str(report) (one line per assumption), .to_dict()
    design(pf, **options) -> result
        # the common result protocol (lmicoop.results.ResultProtocol): .certificate,
        # .verify(mode), .summary(), .to_dict(), .gains where gains are designed
    simulate(certificate, *, t_final: float | None, dt: float | None, plot: str | None)
        -> (ok: bool, message: str)
        # simulate the certified system and compare with the certificate's claims
        # (None: the kind's own default horizon / step)

and two names the CLI reads:

    CERTIFICATE_KINDS: tuple[str, ...]
        # prefixes of the certificate kinds its ``simulate`` knows (``lmicoop simulate CERT``
        # dispatches on them, see :func:`kind_for_certificate`)
    describe(pf, result) -> str          # optional: what ``lmicoop design`` prints
        # (default: ``result.summary()``)

``design`` also accepts ``feedback=`` and ``use_thesis_gains=`` where the class has them and
``progress=`` (a :class:`lmicoop.progress.Progress`, for long designs).

Kind modules are imported lazily (their rooms import cvxpy).
"""

from __future__ import annotations

import importlib

from ..errors import InputValueError

__all__ = ["KINDS", "kind_module", "kind_of", "kind_for_certificate"]

#: ``kind:`` value -> the module implementing the contract above
KINDS: dict[str, str] = {
    "corp": "lmicoop.corp.problem_file",
    "robust": "lmicoop.robust.problem_file",
    "switching": "lmicoop.switching.problem_file",
    "delay-network": "lmicoop.delay.network_file",
    "microgrid": "lmicoop.microgrid.problem_file",
}


def kind_of(data, *, source: str = "problem") -> str:
    """The ``kind`` of a parsed problem mapping (``corp`` when absent), validated."""
    if not isinstance(data, dict):
        raise InputValueError(f"{source}: the top level must be a mapping")
    kind = data.get("kind", "corp")
    if kind not in KINDS:
        raise InputValueError(f"{source}: unknown kind {kind!r}; known: {sorted(KINDS)}")
    return kind


def kind_module(kind: str):
    """Import the module implementing ``kind`` (see the module docstring for its contract)."""
    if kind not in KINDS:
        raise InputValueError(f"unknown problem kind {kind!r}; known: {sorted(KINDS)}")
    try:
        return importlib.import_module(KINDS[kind])
    except ModuleNotFoundError as exc:  # a room that does not implement its kind yet
        if exc.name == KINDS[kind]:
            raise InputValueError(f"problem kind {kind!r} is not implemented yet") from None
        raise


def kind_for_certificate(cert_kind: str) -> str:
    """The problem kind whose ``simulate`` reads certificates of kind ``cert_kind``.

    Every implemented kind module lists its certificate-kind prefixes in
    ``CERTIFICATE_KINDS``; a kind that is not implemented yet is skipped.

    Raises
    ------
    InputValueError
        No kind simulates this certificate kind (named, with the kinds that do).
    """
    known = []
    for kind, modname in KINDS.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue
            raise
        prefixes = tuple(getattr(mod, "CERTIFICATE_KINDS", ()))
        known += list(prefixes)
        if any(cert_kind.startswith(p) for p in prefixes):
            return kind
    raise InputValueError(f"no simulator for certificates of kind {cert_kind!r}; simulated "
                          f"kinds: {', '.join(p + '*' for p in known)}")
