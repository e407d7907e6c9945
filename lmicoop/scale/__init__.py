"""Large-scale CORP: structure-exploiting design and structured certificates (issue #8).

::

    from lmicoop import scale
    problem = scale.random_large_problem(N=500, seed=0)     # generators: digraphs, agents
    d = scale.design_corp_large(problem)                      # grouped design, one SDP a group
    scale.load_certificate(path).verify().ok                  # structured certificate, no solver
    traj = scale.simulate_large(d, t_final=20.0)              # vectorised simulation

Modules: :mod:`~lmicoop.scale.problem` (:class:`LargeCORP`, checks),
:mod:`~lmicoop.scale.design` (grouped design), :mod:`~lmicoop.scale.certificate` (structured
certificates), :mod:`~lmicoop.scale.simulate` (vectorised closed-loop simulation),
:mod:`~lmicoop.scale.generators` (random problems), :mod:`~lmicoop.scale.sweep`
(``lmicoop sweep``: parameter sweeps).

Importing this package does not import a solver; :func:`design_corp_large` loads cvxpy
on first use.
"""

from .._imports import lazy
from .certificate import STRUCTURED_VERSION, StructuredCertificate, load_certificate
from .problem import LargeCORP, as_large, check_large

_LAZY = {
    "design_corp_large": ".design", "LargeDesign": ".design", "observer_matrix": ".design",
    "VectorTrajectory": ".simulate", "simulate_large": ".simulate",
    "simulate_network": ".simulate",
    "random_digraph": ".generators", "random_large_problem": ".generators",
    "agent_family": ".generators", "thesis_exosystem": ".generators",
    "run_sweep": ".sweep",
    # the modules themselves: lc.scale.<module>
    "design": "", "observer": "", "claims": "", "generators": "", "simulate": "", "sweep": "",
}
__getattr__, __dir__ = lazy(__name__, _LAZY, globals())

__all__ = ["LargeCORP", "LargeDesign", "StructuredCertificate", "STRUCTURED_VERSION",
           "VectorTrajectory", "agent_family", "as_large", "check_large", "design_corp_large",
           "load_certificate", "random_digraph", "random_large_problem", "run_sweep",
           "simulate_large", "simulate_network", "thesis_exosystem"]
