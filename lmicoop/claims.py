"""Claims and constraints: what a certificate asserts, in plain data.

A :class:`Claim` is a statement (with its thesis reference) backed by one or
more :class:`Constraint` objects.  Each constraint is a symmetric matrix
expression over named matrices of the certificate (an expression tree, see
:mod:`lmicoop.verification.expr`), a sense and a claimed margin:

===========  ==========================================================
sense        meaning proved by :mod:`lmicoop.verify`
===========  ==========================================================
``"<"``      ``expr <= -margin * I`` with ``margin > 0`` (negative definite)
``">"``      ``expr >= margin * I`` with ``margin > 0`` (positive definite)
``"<="``     ``expr`` negative semidefinite (margin 0)
``">="``     ``expr`` positive semidefinite (margin 0)
``"norm<="`` ``||expr||_F <= margin`` (e.g. a residual of the regulator equations)
``"root"``   (op ``delay_char``) a characteristic root ``s`` of the delay system in the
             stored box with ``Re s >= margin > 0`` (:mod:`lmicoop.verification.roots`)
``"segment-hurwitz"``   (op ``segment``) ``A + t D`` Hurwitz for every ``t in [lo, hi]``
             (margin 0; exact guardian-map decision, :mod:`lmicoop.verification.segment`)
``"segment-unstable"``  (op ``segment``) ``A + t D`` not Hurwitz for some ``t in [lo, hi]``
             (margin 0; exact)
``"no-crossing"``  (op ``delay_sweep``) no characteristic root of the delay system on the
             imaginary axis for any ``h in [0, h_max]`` (margin 0; a rigorous cover,
             :mod:`lmicoop.verification.frequency_sweep`)
``"interval-stable"``   (op ``delay_interval``) for every constant delay scale ``h in [lo, hi]``
             every characteristic root has ``Re s < -margin`` (``margin >= 0``, the decay
             rate; :mod:`lmicoop.verification.delay_interval`)
===========  ==========================================================

Claims are built by the synthesis modules and never talk about solver variables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

from .errors import InputValueError

__all__ = ["Constraint", "Claim", "SENSES", "SPECIAL_SENSES", "number_str", "sense_rule"]

#: [two-sided] senses decided by a dedicated decider, each with its top-level op
SPECIAL_SENSES = {"root": "delay_char", "segment-hurwitz": "segment",
                  "segment-unstable": "segment", "no-crossing": "delay_sweep",
                  "interval-stable": "delay_interval"}

SENSES = ("<", ">", "<=", ">=", "norm<=", *SPECIAL_SENSES)

_NEED = {"<": "> 0", ">": "> 0", "<=": "= 0", ">=": "= 0", "norm<=": ">= 0", "root": "> 0",
         "segment-hurwitz": "= 0", "segment-unstable": "= 0", "no-crossing": "= 0",
         "interval-stable": ">= 0"}


def sense_rule(sense: str, margin, expr) -> str | None:
    """Why ``(sense, margin, expr)`` is not a well-formed constraint, or None.

    The margin rule of each sense (``"<"``: ``margin > 0``, ...) and the pairing of the
    special senses with their top-level ops (a ``"root"`` constraint is a ``delay_char``
    tree and a ``delay_char`` tree is only ever a ``"root"`` constraint; likewise
    ``segment``).  Used on load of both certificate formats.
    """
    ok = {">": margin > 0, "<": margin > 0, "root": margin > 0, "norm<=": margin >= 0,
          "interval-stable": margin >= 0}
    if not ok.get(sense, margin == 0):
        return f"sense {sense!r} needs a margin {_NEED[sense]}, got {margin}"
    op = expr.get("op") if isinstance(expr, dict) else None
    want = SPECIAL_SENSES.get(sense)
    if want is not None and op != want:
        return f"sense {sense!r} needs an expression with op {want!r} at its root"
    if want is None and op in SPECIAL_SENSES.values():
        return f"op {op!r} belongs to the sense(s) " + ", ".join(
            repr(k) for k, v in SPECIAL_SENSES.items() if v == op)
    return None


def number_str(x) -> str:
    """Exact string for a number stored in a certificate (float -> ``float.hex``)."""
    if isinstance(x, str):
        return x
    if isinstance(x, Fraction):
        return f"{x.numerator}/{x.denominator}" if x.denominator != 1 else str(x.numerator)
    if isinstance(x, bool):
        raise InputValueError("a boolean is not a number")
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if x != x or x in (float("inf"), float("-inf")):
        raise InputValueError(f"cannot store the non-finite number {x} in a certificate")
    return x.hex()


@dataclass(frozen=True)
class Constraint:
    """One matrix inequality (or norm bound) of a claim.

    Parameters
    ----------
    name : str
        Short identifier, unique within the claim.
    expr : dict
        Expression tree over the certificate's named matrices.
    sense : str
        One of :data:`SENSES`.
    margin : str
        Claimed margin as an exact number string (see :func:`number_str`).
    """

    name: str
    expr: dict
    sense: str
    margin: str = "0"

    def __post_init__(self):
        if self.sense not in SENSES:
            raise InputValueError(f"constraint {self.name}: unknown sense {self.sense!r}")
        object.__setattr__(self, "margin", number_str(self.margin))

    def to_dict(self) -> dict:
        return {"name": self.name, "expr": self.expr, "sense": self.sense, "margin": self.margin}


@dataclass(frozen=True)
class Claim:
    """A statement a certificate makes, with its evidence constraints.

    Parameters
    ----------
    name : str
        Identifier, unique in the certificate (e.g. ``"closed_loop_hurwitz"``).
    reference : str
        Thesis reference, e.g. ``"Lemma 2.4.3, eq. (2.11)"``.
    statement : str
        What is claimed, in words a control engineer reads.
    constraints : tuple of Constraint
        All must hold for the claim to hold.
    kind : str
        ``"lmi"``, ``"hurwitz"``, ``"residual"``, ``"bound"``, ... (for reports).
    values : dict
        Named numbers the claim asserts (e.g. ``{"decay_rate": "0x1.0p-3"}``), as strings.
    informative : bool
        True for claims reported honestly but not required for the design to be
        valid (e.g. the thesis's non-strict Lemma 2.4.3 inequalities): a failure is
        reported, not fatal.
    """

    name: str
    reference: str
    statement: str
    constraints: tuple = ()
    kind: str = "lmi"
    values: dict = field(default_factory=dict)
    informative: bool = False

    def __post_init__(self):
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "values", {k: number_str(v) for k, v in self.values.items()})
        names = [c.name for c in self.constraints]
        if len(set(names)) != len(names):
            raise InputValueError(f"claim {self.name}: duplicate constraint names {names}")

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "reference": self.reference,
            "statement": self.statement,
            "kind": self.kind,
            "informative": self.informative,
            "values": dict(self.values),
            "constraints": [c.to_dict() for c in self.constraints],
        }


def _by_name(items, name: str):
    """The item of ``items`` (claims, check items, claim results) whose ``name`` is ``name``;
    :class:`KeyError` if there is none."""
    for it in items:
        if it.name == name:
            return it
    raise KeyError(name)
