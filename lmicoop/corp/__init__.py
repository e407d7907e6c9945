"""Cooperative output regulation with a static graph (thesis Chapter 2).

::

    from lmicoop import corp
    report = corp.check(problem)                       # Assumptions 2.3.1-2.3.5, with reasons
    design = corp.design_corp(problem, feedback="state")
    design.certificate.verify().ok                     # exact re-check, no solver
    traj = corp.simulate(design, t_final=30.0)         # regulated errors vs the certified decay

Modules: :mod:`~lmicoop.corp.checks` (Assumptions 2.3.1-2.3.5, 2.5.1; PBH tests),
:mod:`~lmicoop.corp.regulator` (regulator equations (2.3), (2.9)),
:mod:`~lmicoop.corp.stabilize` (stabilizing gains ``K1``, ``H`` by LMI, Remark 2.4.3),
:mod:`~lmicoop.corp.observer` (distributed observer gains ``G_i`` and ``P``, Lemma 2.4.3,
(2.10)-(2.15)), :mod:`~lmicoop.corp.closed_loop` (closed loop (2.16); output feedback
(2.23)-(2.26)), :mod:`~lmicoop.corp.gains` (user-given gains, per agent),
:mod:`~lmicoop.corp.evidence` (Lyapunov evidence and margins of a claim),
:mod:`~lmicoop.corp.claims` (the claims of a ch. 2 certificate, Theorems 2.4.4 / 2.5.1),
:mod:`~lmicoop.corp.design` (:func:`design_corp`), :mod:`~lmicoop.corp.simulate`
(closed-loop simulation), :mod:`~lmicoop.corp.thesis` (Example 2.6, ``lmicoop example ch2``).

Importing this package does not import a solver; the names that need one load on first use.
"""

from .._imports import lazy
from .checks import CheckItem, CheckReport, check, pbh_defects
from .regulator import RegulatorSolution, feedforward_gain, solve_regulator
from .simulate import Trajectory, simulate

_LAZY = {
    "Design": ".design", "design_corp": ".design",
    "state_feedback_gain": ".stabilize", "observer_gain": ".stabilize",
    "spectral_abscissa": ".stabilize",
    "design_observer": ".observer", "ObserverDesign": ".observer",
    "closed_loop_matrix": ".closed_loop",
    "corp_claims": ".claims",
    "run_ch2_example": ".thesis",
}
__getattr__, __dir__ = lazy(__name__, _LAZY, globals())

__all__ = [
    "CheckItem", "CheckReport", "Design", "ObserverDesign", "RegulatorSolution", "Trajectory",
    "check", "closed_loop_matrix", "corp_claims", "design_corp", "design_observer",
    "feedforward_gain", "observer_gain", "pbh_defects", "run_ch2_example", "simulate",
    "solve_regulator", "spectral_abscissa", "state_feedback_gain",
]
