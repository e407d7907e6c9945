"""One result protocol for every design or bound (issue 12, item 3).

Every result of a room answers the same names: ``.gains`` (where gains are designed),
``.certificate``, ``.verify(mode)``, ``.summary()`` (a table a person reads, the thesis value
beside ours where there is one) and ``.to_dict()`` (JSON-ready numbers). A result class lists
its headline numbers in ``_SUMMARY`` as ``(label, attribute)`` pairs; thesis values come from
``thesis_values()`` (empty unless the result knows them)::

    rd = lc.robust.design_robust_corp(problem, "state", unc)
    rd.verify("exact").ok
    print(rd.summary())
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ResultProtocol", "SummaryTable", "plain"]


def plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, (tuple, list)):
        return [plain(v) for v in x]
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    return x


def _cell(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, (int, float, np.floating, np.integer)):
        return f"{float(x):.6g}"
    return str(x)


class ResultProtocol:
    """Mixin giving a result ``verify``, ``summary`` and ``to_dict`` from its attributes."""

    #: headline numbers of :meth:`summary` / :meth:`to_dict`: (label, attribute name)
    _SUMMARY: tuple = ()

    def thesis_values(self) -> dict:
        """Thesis value per attribute name, where the thesis prints one."""
        info = getattr(self, "info", None)
        thesis = info.get("thesis") if isinstance(info, dict) else None
        return dict(thesis) if isinstance(thesis, dict) else {}

    def verify(self, mode: str = "auto"):
        """Re-check the certificate from its stored data alone (no solver).

        ``mode``: ``"auto"``, ``"exact"`` or ``"fast"`` (see :func:`lmicoop.verify`).
        """
        from .errors import CertificateError

        cert = getattr(self, "certificate", None)
        if cert is None:
            raise CertificateError(f"this {type(self).__name__} has no certificate "
                                   "(nothing was certified)")
        return cert.verify(mode=mode)

    def summary(self) -> str:
        """A table of the headline numbers: ours, and the thesis value where there is one."""
        thesis = self.thesis_values()
        rows = [(label, _cell(getattr(self, attr, None)), _cell(thesis.get(attr)))
                for label, attr in self._SUMMARY]
        cert = getattr(self, "certificate", None)
        rows.append(("certificate", "-" if cert is None else cert.kind, "-"))
        w = max([len(r[0]) for r in rows] + [8])
        v = max([len(r[1]) for r in rows] + [4])
        lines = [f"{type(self).__name__}", f"{'':<{w}}  {'ours':>{v}}  thesis"]
        lines += [f"{a:<{w}}  {b:>{v}}  {c}" for a, b, c in rows]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The headline numbers, the gains (where designed) and the certificate's hash."""
        d = {"result": type(self).__name__}
        for _, attr in self._SUMMARY:
            d[attr] = plain(getattr(self, attr, None))
        gains = getattr(self, "gains", None)
        if gains is not None:
            d["gains"] = plain(gains)
        cert = getattr(self, "certificate", None)
        d["certificate"] = None if cert is None else {"kind": cert.kind,
                                                      "sha256": cert.to_dict()["sha256"]}
        return d


@dataclass(frozen=True)
class BracketReport:
    """Verification of both sides of a two-sided result (issue 15), each certificate
    re-checked: ``lower`` the certified (stable) side, ``upper`` the refuted (unstable) side
    or None, ``beyond`` a proof that no instability exists beyond the certified value (None
    when there is none).  Used by :class:`lmicoop.delay.DelayBracket` and the switching
    brackets (:mod:`lmicoop.switching.bracket`)."""

    lower: object
    upper: object | None
    beyond: object | None = None

    @property
    def ok(self) -> bool:
        return all(r is None or r.ok for r in (self.lower, self.upper, self.beyond))

    def summary(self) -> str:
        out = ["-- certified side (stable) --", self.lower.summary()]
        if self.upper is not None:
            out += ["-- refuted side (unstable) --", self.upper.summary()]
        if self.beyond is not None:
            out += ["-- no instability beyond (stable) --", self.beyond.summary()]
        return "\n".join(out)


def two_sided_gap(certified, refuted) -> float | None:
    """``|refuted - certified| / min(certified, refuted)`` (None when a side is missing)."""
    if certified is None or refuted is None or min(certified, refuted) <= 0:
        return None
    return abs(refuted - certified) / min(certified, refuted)


def two_sided_lines(title: str, what: str, certified, refuted, lower_kind: str,
                    upper_text: str | None, note: str, *, below: bool = False,
                    unit: str = "") -> list:
    """Summary lines ``certified <= true <= refuted`` (or reversed, ``below=True``)."""
    lo = "-" if certified is None else f"{certified:.8g}{unit}"
    hi = "none" if refuted is None else f"{refuted:.8g}{unit}"
    lines = [title, f"  certified (stable)    {what} = {lo}   [{lower_kind}]"]
    if refuted is None:
        lines.append(f"  refuted (unstable)    none: {note}")
        return lines
    lines.append(f"  refuted (unstable)    {what} = {hi}   [{upper_text}]")
    g = two_sided_gap(certified, refuted)
    ineq = (f"{hi} <= true {what} <= {lo}" if below else f"{lo} <= true {what} <= {hi}")
    lines.append(f"  {ineq}   gap {100 * g:.3g} %" if g is not None else f"  {ineq}")
    if note:
        lines.append(f"  note: {note}")
    return lines


class TwoSided:
    """Mixin of the two-sided results (issue 15): ``lower`` (the certified side, with a
    ``.certificate``) and ``upper`` (the refuted side or None), ``certified`` / ``refuted``
    values; gives ``gap``, ``certificate``, ``refutation``, ``certificates`` and a
    ``verify`` that re-checks both (:class:`BracketReport`)."""

    @property
    def gap(self) -> float | None:
        """``|refuted - certified| / min(certified, refuted)`` (None when a side is missing)."""
        return two_sided_gap(self.certified, self.refuted)

    @property
    def certificate(self):
        """The certificate of the certified (stable) side."""
        return self.lower.certificate

    @property
    def refutation(self):
        """The certificate of the refuted (unstable) side, or None."""
        return None if self.upper is None else self.upper.certificate

    @property
    def certificates(self) -> tuple:
        return tuple(c for c in (self.certificate, self.refutation) if c is not None)

    def verify(self, mode: str = "auto") -> BracketReport:
        """Re-check both certificates from their stored data (no solver)."""
        from .errors import CertificateError

        if self.certificate is None:
            raise CertificateError("nothing was certified: the bracket has no stable side")
        up = None if self.refutation is None else self.refutation.verify(mode=mode)
        return BracketReport(self.certificate.verify(mode=mode), up)


@dataclass(frozen=True)
class SummaryTable:
    """A table of headline numbers, our certified value beside the thesis's and the exact one.

    Built from result objects (:meth:`from_results`) or from rows a runner computed; shows as
    text (``str``), as Markdown (:meth:`to_markdown`) and as HTML in notebooks and in the
    documentation gallery (``_repr_html_``).  Cells are formatted with :func:`_cell`; a string
    cell (``"> 10 (searched up to 10)"``) is shown as it is.

    Parameters
    ----------
    title : str
    rows : tuple of tuple
        One row per quantity, one cell per column.
    columns : tuple of str
        Default: quantity, thesis, certified (ours), exact, refuted.

    Examples
    --------
    >>> t = SummaryTable.from_results([design])                    # doctest: +SKIP
    >>> t = SummaryTable("ch. 7", (("h, constant delay", 0.0106, 0.5623, 0.5625, "-"),))
    """

    title: str
    rows: tuple
    columns: tuple = ("quantity", "thesis", "certified (ours)", "exact", "refuted")

    @classmethod
    def from_results(cls, results, *, title: str | None = None, labels=None) -> SummaryTable:
        """One row per headline number of each result (its ``_SUMMARY``), thesis beside ours.

        ``labels``: optional prefix per result (e.g. ``"state feedback"``).  The exact and
        refuted columns stay empty: results do not know them; add rows for those.
        """
        rows = []
        results = list(results)
        for k, r in enumerate(results):
            thesis = r.thesis_values()
            pre = f"{labels[k]}: " if labels else ""
            for label, attr in r._SUMMARY:
                rows.append((pre + label, thesis.get(attr), getattr(r, attr, None), None, None))
            cert = getattr(r, "certificate", None)
            rows.append((pre + "certificate", None, "-" if cert is None else cert.kind,
                         None, None))
        return cls(title or ", ".join(type(r).__name__ for r in results), tuple(rows))

    @classmethod
    def from_certificates(cls, paths, *, mode: str = "fast",
                          title: str = "Certificates written by this run") -> SummaryTable:
        """One row per certificate file: its kind, what it states (its title, which carries the
        certified number) and the verdict of re-checking *the file* in ``mode`` (no solver)."""
        from .certificate import Certificate

        rows = []
        for p in paths:
            cert = Certificate.load(p)
            rep = cert.verify(mode=mode)
            rows.append((getattr(p, "name", str(p)), cert.kind, cert.to_dict().get("title", ""),
                         f"{rep.verdict} ({len(cert.claims)} claims)"))
        return cls(title, tuple(rows), ("file", "kind", "states", f"re-checked ({mode})"))

    def _text_rows(self) -> list:
        return [[_cell(c) if not isinstance(c, str) else c for c in row] for row in self.rows]

    def to_markdown(self) -> str:
        """A Markdown (pipe) table."""
        out = [f"**{self.title}**", "", "| " + " | ".join(self.columns) + " |",
               "|" + "---|" * len(self.columns)]
        out += ["| " + " | ".join(r) + " |" for r in self._text_rows()]
        return "\n".join(out)

    def __str__(self) -> str:
        rows = [list(self.columns)] + self._text_rows()
        w = [max(len(r[j]) for r in rows) for j in range(len(self.columns))]
        lines = [self.title] + ["  ".join(c.ljust(k) for c, k in zip(r, w)).rstrip()
                                for r in rows]
        lines.insert(2, "  ".join("-" * k for k in w))
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        import html

        head = "".join(f"<th>{html.escape(c)}</th>" for c in self.columns)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                       for r in self._text_rows())
        return (f"<table class=\"lmicoop-summary docutils\"><caption>"
                f"{html.escape(self.title)}</caption><thead><tr>{head}</tr></thead>"
                f"<tbody>{body}</tbody></table>")
