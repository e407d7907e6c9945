"""Microgrid case study of thesis Chapter 8: delayed secondary control of inverter-based DGs.

::

    from lmicoop import microgrid as mg
    g, table = mg.chain_graph(), mg.table_8_1()          # Fig. 8.7 / (8.60), Table 8.1
    mg.thesis_bounds_ch8(g, 0.5)                          # (8.43), (8.58) and ingredients
    mg.certify_mu(g, 0.5, protocol="known")               # LK certificate (delay module)
    mg.positive_certificate(g, 0.1153)                    # (8.46): any mu, any bounded delay
    mg.design_gain(g, 0.5).mu                             # ~1.0: 11x the thesis's decay rate
    ctl = mg.SecondaryControl(g, table, mu=0.1153, protocol="unknown")
    traj = mg.simulate_microgrid(mg.thesis_microgrid(), ctl, t_final=80.0)

Modules: :mod:`~lmicoop.microgrid.params` (8.59), :mod:`~lmicoop.microgrid.comm`
(graph, delay table), :mod:`~lmicoop.microgrid.linear` (error systems (8.25),
(8.48)), :mod:`~lmicoop.microgrid.bounds` ((8.43), (8.58)),
:mod:`~lmicoop.microgrid.certify` (LK certificates, exact limits, two-sided ``bracket_mu``),
:mod:`~lmicoop.microgrid.positive` (LP certificates of positive delay systems),
:mod:`~lmicoop.microgrid.design` (``mu`` designed for the fastest certified decay),
:mod:`~lmicoop.microgrid.network` (large-signal model (8.2)-(8.19)),
:mod:`~lmicoop.microgrid.plots`, :mod:`~lmicoop.microgrid.thesis` (the ch. 8 example,
``lmicoop example ch8``).
"""

from .bounds import (
    PRINTED,
    ThesisBoundsCh8,
    c0_839,
    c1_854,
    degrees,
    lyapunov_P,
    mu_bar_843,
    mu_bar_858,
    sigma_H,
    thesis_bounds_ch8,
)
from .certify import (
    bracket_mu,
    certify_mu,
    certify_tau,
    exact_mu_limit,
    exact_tau_limit,
    graph_tie_claim,
    lk_certificate_file,
    positive_certificate,
    positive_certificate_file,
    refute_gain,
    yorke_mu_limit,
)
from .comm import DelayTable, chain_graph, check_communication, table_8_1
from .design import design_gain
from .linear import PROTOCOLS, LinearTrajectory, error_system, simulate_linear
from .network import (
    FREQUENCY_LAWS,
    MicrogridModel,
    MicrogridTrajectory,
    SecondaryControl,
    simulate_microgrid,
)
from .params import DGParams, Line, Load, MicrogridParams, thesis_microgrid
from .positive import (
    PositiveCertificate,
    certify_positive,
    positive_claims,
    positive_decay_rate,
    sign_violations,
)

__all__ = [
    "DGParams", "DelayTable", "FREQUENCY_LAWS", "Line", "LinearTrajectory", "Load",
    "MicrogridModel", "MicrogridParams", "MicrogridTrajectory", "PRINTED", "PROTOCOLS",
    "PositiveCertificate", "SecondaryControl", "ThesisBoundsCh8", "bracket_mu", "c0_839", "c1_854",
    "certify_mu", "certify_positive", "certify_tau", "chain_graph", "check_communication",
    "degrees", "design_gain", "error_system", "exact_mu_limit", "exact_tau_limit",
    "graph_tie_claim", "lk_certificate_file", "lyapunov_P", "mu_bar_843", "mu_bar_858",
    "positive_certificate", "positive_certificate_file", "positive_claims", "positive_decay_rate",
    "refute_gain", "sigma_H", "sign_violations", "simulate_linear", "simulate_microgrid",
    "table_8_1", "thesis_bounds_ch8", "thesis_microgrid", "yorke_mu_limit",
]
