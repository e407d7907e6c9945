"""Robust CORP with a p-copy internal model (thesis Chapter 3).

::

    from lmicoop import robust
    unc = robust.Uncertainty.along(problem, {1: {"A": dA}})   # perturbations (3.1)-(3.3)
    rd = robust.design_robust_corp(problem, feedback="state", uncertainty=unc)
    rd.certificate.verify().ok                                 # exact re-check, no solver
    traj = robust.simulate_robust(rd, perturbation="given", t_final=40.0)

Modules: :mod:`~lmicoop.robust.uncertainty` (perturbation directions, vertices (3.1)-(3.3)),
:mod:`~lmicoop.robust.internal_model` (p-copy internal model (3.5), Remark 3.4.1),
:mod:`~lmicoop.robust.residual` (closed loop (3.9) / (3.20), robust regulator equations,
residual error), :mod:`~lmicoop.robust.radius` (stability limits, common Lyapunov radius,
:func:`check_robust`), :mod:`~lmicoop.robust.segment` (exact two-sided margin along one
direction: guardian map, :func:`segment_margin`), :mod:`~lmicoop.robust.claims` (the
certificate's claims),
:mod:`~lmicoop.robust.design` (:func:`design_robust_corp`), :mod:`~lmicoop.robust.simulate` (the
original perturbed loop, Figs. 3.1-3.2), :mod:`~lmicoop.robust.thesis` (Example 3.6,
``lmicoop example ch3``).

Importing this package does not import a solver; the names that need one load on first use.
"""

from .._imports import lazy
from .uncertainty import MATRICES, MAX_VERTICES_GENERATORS, Generator, Uncertainty

_LAZY = {
    "InternalModel": ".internal_model", "rational_matrix": ".internal_model",
    "minimal_polynomial": ".internal_model", "exosystem_spectrum_on_axis": ".internal_model",
    "require_marginal_spectrum": ".internal_model",
    "augmented_pair": ".internal_model", "rank_condition_defects": ".internal_model",
    "internal_model_checks": ".internal_model",
    "robust_closed_loop": ".residual", "internal_model_gain": ".residual",
    "RobustRegulatorSolution": ".residual", "solve_robust_regulator": ".residual",
    "ResidualError": ".residual", "residual_error": ".residual", "common_period": ".residual",
    "stability_keys": ".residual",
    "check_robust": ".radius", "StabilityLimit": ".radius", "stability_limit_along": ".radius",
    "AgentRobustness": ".radius", "certify_common_lyapunov": ".radius",
    "SegmentMargin": ".segment", "segment_margin": ".segment",
    "segment_certificate": ".segment",
    "RobustDesign": ".design", "design_robust_corp": ".design",
    "RobustTrajectory": ".simulate", "ResidualMatch": ".simulate", "simulate_robust": ".simulate",
    "residual_match": ".simulate", "robust_loop_matrix": ".simulate",
    "run_ch3_example": ".thesis",
    # the modules themselves: lc.robust.<module>
    "claims": "", "design": "", "internal_model": "", "radius": "", "residual": "",
    "segment": "", "simulate": "", "thesis": "", "uncertainty": "",
}
__getattr__, __dir__ = lazy(__name__, _LAZY, globals())

__all__ = [
    "AgentRobustness", "Generator", "InternalModel", "MATRICES", "MAX_VERTICES_GENERATORS",
    "ResidualError", "ResidualMatch", "RobustDesign", "RobustRegulatorSolution",
    "RobustTrajectory", "StabilityLimit", "Uncertainty", "augmented_pair",
    "certify_common_lyapunov", "check_robust", "common_period", "design_robust_corp",
    "exosystem_spectrum_on_axis", "internal_model_checks",
    "internal_model_gain", "minimal_polynomial", "rank_condition_defects", "rational_matrix",
    "require_marginal_spectrum", "residual_error", "residual_match", "robust_closed_loop",
    "robust_loop_matrix", "run_ch3_example", "SegmentMargin", "segment_certificate",
    "segment_margin", "simulate_robust", "solve_robust_regulator",
    "stability_keys", "stability_limit_along",
]
