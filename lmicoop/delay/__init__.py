"""Public namespace of the time-delay part of lmicoop (Chapters 6 and 7).

Model, certificates, exact analysis, simulation and the thesis's closed-form
bounds, in one place::

    from lmicoop import delay as dl
    sys = dl.DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    dl.certify_max_delay(sys, method="bessel-legendre", order=2).value  # ~6.169 (certified)
    dl.exact_delay_margin(sys)                                           # 6.172581 (exact)

    ex = dl.thesis_example_ch6()
    err = ex.observer_error(0.06)                       # observer error (7.4), 4 delay groups
    dl.certify_max_delay(err, variation="fast", method="jensen")   # vs (7.11): 0.0106

Modules: :mod:`~lmicoop.delay.systems` (delay systems; observer error (7.4), predictor errors
(6.4), (6.17), (6.34)), :mod:`~lmicoop.delay.lk` (Lyapunov-Krasovskii programs),
:mod:`~lmicoop.delay.solve` (solve a program, re-check its point without the solver),
:mod:`~lmicoop.delay.bound` (:class:`DelayBound` and its certificate),
:mod:`~lmicoop.delay.search` (the certified searches ``certify_*``),
:mod:`~lmicoop.delay.refute` (instability certificates: a verified root with ``Re s > 0``),
:mod:`~lmicoop.delay.bracket` (two-sided margins ``certified <= true <= refuted``),
:mod:`~lmicoop.delay.crossing` (the exact margin's crossing ``(omega, h)``, verified),
:mod:`~lmicoop.delay.synthesis` (delay-aware design: ``mu`` and a phase-advance coupling
``exp(S theta)`` chosen for a delay range, ``lc.delay.design``),
:mod:`~lmicoop.delay.gain_synthesis` (descriptor-method synthesis of the observer gains
``G_i`` for a delay range, re-certified by analysis),
:mod:`~lmicoop.delay.decay` (certified decay rates at constant delays, kind
``delay-decay``), :mod:`~lmicoop.delay.tradeoff` (the certified decay-delay fronts,
``lmicoop tradeoff``), :mod:`~lmicoop.delay.gain_decay` (the scalar gain with the fastest
certified decay),
:mod:`~lmicoop.delay.spectrum` (exact delay margins, characteristic roots),
:mod:`~lmicoop.delay.closed_forms` (the thesis's closed-form bounds of ch. 6-7),
:mod:`~lmicoop.delay.decouple` (exact decoupling of identical-agent networks, kind
``delay-decoupled-max-h``), :mod:`~lmicoop.delay.structured` (agent-block-diagonal LK
matrices, first-order solvers), :mod:`~lmicoop.delay.ipm` (CVXOPT's interior-point method with
a structured normal-matrix KKT solver, ``solver="ipm"``, optional extra ``lmicoop[ipm]``),
:mod:`~lmicoop.delay.spectrum_sparse` (Krylov rightmost
roots and margins at network size),
:mod:`~lmicoop.delay.simulate` (delay-differential simulation), :mod:`~lmicoop.delay.cli`
(``lmicoop delay-margin`` / ``certify-delay``), :mod:`~lmicoop.delay.thesis` (the ch. 6 and 7
examples, ``lmicoop example ch6|ch7``), :mod:`~lmicoop.delay.network` (:class:`DelayNetwork`: a
CORP with a delay per link -> (7.4) and the closed loop), :mod:`~lmicoop.delay.network_file`
(the ``delay-network`` problem kind), :mod:`~lmicoop.delay.windows` (every stability window
certified), :mod:`~lmicoop.delay.cost` (LMI cost estimates behind ``method="auto"``),
:mod:`~lmicoop.delay.progress` (progress lines on stderr), :mod:`~lmicoop.delay.interval`
(stability for every constant delay of an interval, kind ``delay-interval-stability``),
:mod:`~lmicoop.delay.corp_design` (the whole CORP designed for a delay range: observer,
``K1`` by LMI, ``K2``; kind ``corp-delay-design``), :mod:`~lmicoop.delay.corp_envelope`
(the observer error's envelope ``kappa e^{-alpha t}`` from a ``delay-decay`` certificate,
checked by simulation).
"""

from .bound import DelayBound
from .bracket import BracketReport, DelayBracket, bracket_max_delay, bracket_max_gain
from .closed_forms import (
    D_bar_711,
    ThesisDelayExample,
    alpha_lmi,
    c0_711,
    eps_d,
    gamma_star,
    mu_bar_623,
    mu_bar_633,
    mu_bar_643,
    mu_bar_645,
    mu_bar_646,
    mu_star_723,
    observer_M,
    omega_prop1,
    sigma_G,
    sigma_L,
    sigma_M,
    thesis_bounds_ch6,
    thesis_bounds_ch7,
    thesis_example_ch6,
    thesis_example_ch7,
)
from .corp_design import CorpDelayDesign, agent_decay_gain, design_corp_for_delay
from .corp_envelope import DecayEnvelope, EnvelopeCheck, check_envelope, decay_envelope
from .cost import choose_spec, estimate_cost, estimate_decoupled_cost
from .crossing import CrossingEnclosure, margin_crossing
from .decay import (
    DecayRate,
    DelayAtRate,
    certify_decay,
    certify_max_decay,
    certify_max_delay_at_rate,
    decay_system,
    exact_decay,
    exact_delay_at_rate,
)
from .decouple import (
    AgentDecoupling,
    agent_decoupling,
    certify_max_delay_decoupled,
    decoupled_delay_margin,
    detect_decoupling,
)
from .gain_decay import GainDecayDesign, fastest_certified_gain
from .gain_synthesis import GainSynthesis, synthesize_observer_gains
from .interval import IntervalStability, certify_interval
from .lk import METHODS, delay_lmi_program, evaluate_expr
from .network import DelayNetwork, network_links
from .refute import (
    DelayInstability,
    delay_instability_certificate,
    instability_above,
    matrix_instability_certificate,
)
from .search import certify_delay, certify_max_delay, certify_max_gain
from .simulate import DelayTrajectory, simulate_delay
from .spectrum import (
    Crossing,
    delay_crossings,
    exact_delay_margin,
    exact_gain_margin,
    rightmost_roots,
    spectral_abscissa,
    stability_windows,
)
from .spectrum_sparse import (
    exact_delay_margin_sparse,
    rightmost_roots_sparse,
    spectral_abscissa_sparse,
)
from .structured import certify_max_delay_structured
from .sweep import SweepBound, certify_max_delay_sweep, first_crossing_estimate
from .synthesis import DelayDesign, coupled_error_system, design_delay_observer
from .systems import (
    VARIATIONS,
    DelaySystem,
    check_variation,
    observer_error_system,
    predictor_error_system,
)
from .tradeoff import TradeoffFront, tradeoff, tradeoff_from_file
from .windows import DelayWindows, WindowBound, certify_windows

#: ``lc.delay.design``: the delay-aware observer design (issue 14)
design = design_delay_observer

__all__ = [
    "DelayDesign", "coupled_error_system", "design",
    "CorpDelayDesign", "agent_decay_gain", "design_corp_for_delay",
    "DecayEnvelope", "EnvelopeCheck", "check_envelope", "decay_envelope",
    "GainSynthesis", "synthesize_observer_gains",
    "DecayRate", "DelayAtRate", "certify_decay", "certify_max_decay",
    "certify_max_delay_at_rate", "decay_system", "exact_decay", "exact_delay_at_rate",
    "TradeoffFront", "tradeoff", "tradeoff_from_file",
    "IntervalStability", "certify_interval", "GainDecayDesign", "fastest_certified_gain",
    "BracketReport", "DelayBracket", "DelayInstability", "bracket_max_delay",
    "bracket_max_gain", "delay_instability_certificate", "instability_above",
    "CrossingEnclosure", "margin_crossing", "matrix_instability_certificate",
    "Crossing", "D_bar_711", "DelayBound", "DelayNetwork", "DelaySystem", "DelayTrajectory",
    "DelayWindows", "METHODS", "WindowBound", "certify_windows", "choose_spec", "estimate_cost",
    "network_links",
    "AgentDecoupling", "agent_decoupling", "certify_max_delay_decoupled",
    "certify_max_delay_structured", "decoupled_delay_margin", "detect_decoupling",
    "estimate_decoupled_cost", "exact_delay_margin_sparse",
    "rightmost_roots_sparse", "spectral_abscissa_sparse",
    "SweepBound", "certify_max_delay_sweep", "first_crossing_estimate",
    "ThesisDelayExample", "VARIATIONS", "alpha_lmi", "c0_711", "certify_delay",
    "certify_max_delay", "certify_max_gain", "check_variation", "delay_crossings",
    "delay_lmi_program", "eps_d",
    "evaluate_expr", "exact_delay_margin", "exact_gain_margin", "gamma_star", "mu_bar_623",
    "mu_bar_633", "mu_bar_643", "mu_bar_645", "mu_bar_646", "mu_star_723", "observer_M",
    "observer_error_system", "omega_prop1", "predictor_error_system", "rightmost_roots",
    "sigma_G", "sigma_L", "sigma_M", "simulate_delay", "spectral_abscissa", "stability_windows",
    "thesis_bounds_ch6", "thesis_bounds_ch7", "thesis_example_ch6", "thesis_example_ch7",
]
