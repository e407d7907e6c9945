"""Switching communication topologies (thesis Chapters 4 and 5).

::

    from lmicoop import switching as sw
    top, sig = sw.thesis.ch4_topology(), sw.thesis.ch4_signal()  # Example 4.5, T* = 1 s
    sw.check_switching(top, sig)                                  # assumptions, with reasons
    d = sw.design_switching(top, sig, "output", mu=1.5)           # averaged design + certificate
    d.certificate.verify(mode="fast").ok                          # exact re-check, no solver
    traj = sw.simulate_switched(d, sig, t_final=120.0)

Modules: :mod:`~lmicoop.switching.topology` (topologies, periodic and dwell-time signals,
the checks), :mod:`~lmicoop.switching.systems` (switched systems per mode: observer error
(4.5), closed loop, monodromy), :mod:`~lmicoop.switching.averaged` (averaged observer design,
Lemma 4.3.2, (4.8), (4.15)), :mod:`~lmicoop.switching.periodic` (clock-dependent Lyapunov
and monodromy certificates of periodic signals), :mod:`~lmicoop.switching.dwell` (dwell-time
classes, both sides), :mod:`~lmicoop.switching.bracket` (two-sided results: an unstable
admissible signal beside every certified class; period and gain brackets),
:mod:`~lmicoop.switching.design` (:func:`design_switching`),
:mod:`~lmicoop.switching.floquet` (Floquet data and the averaged-matrix certificate),
:mod:`~lmicoop.switching.simulate` (the original switched loop),
:mod:`~lmicoop.switching.thesis` (Examples of ch. 4 and 5, ``lmicoop example ch4|ch5``).

Importing this package does not import a solver; the names that need one load on first use.
"""

from .._imports import lazy
from .floquet import (
    FloquetReport,
    averaged_R_certificate,
    averaging_report,
    floquet,
    rigorous_floquet,
)
from .simulate import SwitchedLoop, SwitchedTrajectory, loop_from_design, simulate_switched
from .topology import (
    DwellTimeClass,
    PeriodicSignal,
    SwitchingTimes,
    SwitchingTopology,
    check_switching,
    combined_detectability_item,
    individual_detectability,
    joint_connectivity_item,
)

_LAZY = {
    "SwitchedSystem": ".systems", "observer_error_system": ".systems",
    "closed_loop_system": ".systems", "prior_observer_matrices": ".systems",
    "prior_method_applicable": ".systems", "monodromy": ".systems",
    "integrated_laplacian": ".averaged", "averaged_zeta": ".averaged",
    "averaged_matrix": ".averaged", "thesis_averaged_matrix": ".averaged",
    "AveragedObserver": ".averaged", "design_averaged_observer": ".averaged",
    "PeriodicCertificate": ".periodic", "periodic_certificate": ".periodic",
    "periodic_instability_certificate": ".periodic", "monodromy_certificate": ".periodic",
    "DwellTimeCertificate": ".dwell", "DwellBisection": ".dwell",
    "dwell_time_certificate": ".dwell", "minimum_dwell_time": ".dwell",
    "maximum_dwell_time": ".dwell",
    "SwitchingBracket": ".bracket", "bracket_period": ".bracket",
    "bracket_switching_gain": ".bracket", "refute_min_dwell": ".bracket",
    "refute_max_dwell": ".bracket",
    "nonconvergence_certificate": ".design", "SwitchingDesign": ".design",
    "design_switching": ".design", "cascade_lyapunov": ".design",
    "run_ch4_example": ".thesis", "run_ch5_example": ".thesis",
    # the modules themselves: lc.switching.<module>
    "averaged": "", "bracket": "", "design": "", "dwell": "", "periodic": "", "simulate": "",
    "systems": "", "thesis": "", "topology": "",
}
__getattr__, __dir__ = lazy(__name__, _LAZY, globals())

__all__ = [
    "AveragedObserver", "DwellBisection", "DwellTimeCertificate", "DwellTimeClass",
    "FloquetReport", "PeriodicCertificate", "PeriodicSignal", "SwitchedLoop", "SwitchedSystem",
    "SwitchedTrajectory", "SwitchingBracket", "SwitchingDesign", "SwitchingTimes",
    "SwitchingTopology", "averaged_R_certificate", "averaged_matrix", "averaged_zeta",
    "averaging_report", "bracket_period", "bracket_switching_gain", "cascade_lyapunov",
    "check_switching", "closed_loop_system", "combined_detectability_item",
    "design_averaged_observer", "design_switching", "dwell_time_certificate", "floquet",
    "individual_detectability", "integrated_laplacian", "joint_connectivity_item",
    "loop_from_design", "maximum_dwell_time", "minimum_dwell_time", "monodromy",
    "monodromy_certificate", "nonconvergence_certificate", "observer_error_system",
    "periodic_certificate", "periodic_instability_certificate", "prior_method_applicable",
    "prior_observer_matrices", "refute_max_dwell", "refute_min_dwell", "rigorous_floquet",
    "run_ch4_example", "run_ch5_example", "simulate_switched", "thesis_averaged_matrix",
]
