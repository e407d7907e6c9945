"""lmicoop: certified LMI/SDP designs for cooperative output regulation of multi-agent systems.

Public API (see README)::

    import lmicoop as lc
    problem = lc.CORP(lc.Exosystem(S), agents, lc.Digraph.from_edges(N, edges))
    report = lc.check(problem)
    design = lc.design_corp(problem, feedback="state")
    design.certificate.save("cert.json")
    lc.Certificate.load("cert.json").verify().ok
    traj = lc.simulate(design, t_final=30.0)
    pf = lc.load_problem("examples/ch4.yaml")    # any kind: pf.kind == "switching"
"""

from . import _imports, examples
from .certificate import Certificate
from .claims import Claim, Constraint
from .corp.checks import CheckItem, CheckReport, check
from .corp.simulate import Trajectory, simulate
from .errors import (
    AssumptionError,
    CertificateError,
    CertificateFormatError,
    ClaimError,
    DimensionError,
    InfeasibleError,
    InputValueError,
    LmicoopError,
    SolverError,
    VerificationError,
)
from .model import CORP, Agent, Digraph, Exosystem
from .model.io import load_problem, load_problem_file
from .verify import VerificationReport, verify

__version__ = "0.1.0"

_imports.install()  # old import paths (lmicoop.design, lmicoop.synthesis.*, ...) warn

# Names whose modules import cvxpy are loaded on first use, so that verifying a
# certificate (``lmicoop.Certificate.load(...).verify()``) never imports a solver.
_LAZY = {
    "Design": ("lmicoop.corp.design", "Design"),
    "design_corp": ("lmicoop.corp.design", "design_corp"),
    # one room per problem class, as namespaces: lc.delay.certify_max_delay(...)
    "corp": ("lmicoop.corp", None),
    "robust": ("lmicoop.robust", None),
    "switching": ("lmicoop.switching", None),
    "delay": ("lmicoop.delay", None),
    "scale": ("lmicoop.scale", None),
    "microgrid": ("lmicoop.microgrid", None),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        module = importlib.import_module(mod)
        value = module if attr is None else getattr(module, attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'lmicoop' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

__all__ = [
    "Agent", "AssumptionError", "CORP", "Certificate", "CertificateError",
    "CertificateFormatError", "CheckItem", "CheckReport", "Claim", "ClaimError", "Constraint",
    "Design",
    "Digraph", "DimensionError", "Exosystem", "InfeasibleError", "InputValueError",
    "LmicoopError", "SolverError", "Trajectory", "VerificationError", "VerificationReport",
    "check", "corp", "delay", "design_corp", "examples", "load_problem", "load_problem_file",
    "microgrid", "robust", "scale", "simulate", "switching", "verify",
]
