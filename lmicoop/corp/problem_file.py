"""Problem kind ``corp`` (thesis ch. 2): the contract of :mod:`lmicoop.model.kinds` for CORP files.

The format is the one of :mod:`lmicoop.model.io` (``docs/problem-files.md``); ``kind: corp`` is
the default when the key is absent. ``design`` is :func:`lmicoop.design_corp`, ``simulate``
is :func:`lmicoop.simulate` on the certificate (the closed loop against its envelope).
"""

from __future__ import annotations

from ..errors import InputValueError
from ..model.io import ProblemFile, problem_from_dict

__all__ = ["CERTIFICATE_KINDS", "parse", "check", "design", "simulate", "describe"]

#: certificate kinds (prefixes) whose closed loop :func:`simulate` knows
CERTIFICATE_KINDS = ("corp-static-",)


def parse(data: dict, *, source: str = "problem") -> ProblemFile:
    """The :class:`~lmicoop.model.io.ProblemFile` of a ``corp`` mapping."""
    return problem_from_dict(data, source=source)


def _feedback(pf: ProblemFile, feedback: str | None) -> str:
    fb = feedback or pf.design.get("feedback", "state")
    if fb not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {fb!r}")
    return fb


def check(pf: ProblemFile, *, feedback: str | None = None):
    """Assumptions 2.3.1-2.3.5 (and 2.5.1 for output feedback): a :class:`CheckReport`."""
    from .checks import check as corp_check

    return corp_check(pf.problem, feedback=_feedback(pf, feedback))


def design(pf: ProblemFile, *, feedback: str | None = None, use_thesis_gains: bool = False,
           **options):
    """:func:`lmicoop.design_corp` with the file's ``design`` options (``options`` win).

    ``gains`` in the file (or ``thesis_gains`` with ``use_thesis_gains``) are checked
    instead of designed.
    """
    from .design import design_corp

    fb = _feedback(pf, feedback)
    opts = {k: v for k, v in pf.design.items() if k != "feedback"}
    opts.update(options)
    gains = pf.gains
    if use_thesis_gains:
        if "thesis_gains" not in pf.raw:
            raise InputValueError("this problem file has no 'thesis_gains'")
        gains = pf.raw["thesis_gains"]
    if gains:
        g = dict(gains)
        if fb == "state":
            g.pop("H", None)
        opts["gains"] = g
    return design_corp(pf.problem, feedback=fb, **opts)


def describe(pf: ProblemFile, result) -> str:
    """The lines ``lmicoop design`` prints about a ch. 2 design (headline and gains)."""
    import numpy as np

    lines = [f"designed {result.feedback} feedback for {pf.problem.name}: certified decay rate "
             f"{result.decay_rate:.4g}, kappa {result.kappa:.4g}"]
    for i, g in enumerate(result.gains, start=1):
        parts = [f"K1={np.round(g['K1'], 4).tolist()}", f"K2={np.round(g['K2'], 4).tolist()}"]
        if g["G"].size:
            parts.append(f"G={np.round(g['G'], 4).tolist()}")
        if g.get("H") is not None:
            parts.append(f"H={np.round(g['H'], 4).tolist()}")
        lines.append(f"  agent {i}: " + ", ".join(parts))
    return "\n".join(lines)


def simulate(certificate, *, t_final: float | None = None, dt: float | None = None,
             plot: str | None = None) -> tuple[bool, str]:
    """Simulate the certified closed loop against the certified envelope (defaults 40 s, 0.01 s)."""
    from .simulate import simulate as corp_simulate

    t_final = 40.0 if t_final is None else t_final
    traj = corp_simulate(certificate, t_final=t_final, dt=0.01 if dt is None else dt)
    msg = f"simulated {t_final:g} s: {traj.check}"
    if plot:
        from pathlib import Path

        from ..plots import plot_error_envelope, plot_regulated_errors

        p = Path(plot)
        p2 = p.with_name(p.stem + "_errors" + p.suffix)
        plot_error_envelope(traj, p)
        plot_regulated_errors(traj, p2)
        msg += f"\nplots written to {p} and {p2}"
    return traj.check.ok, msg
