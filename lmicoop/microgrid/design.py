"""Designing the secondary-control gain ``mu`` for the delay bound (issue 14, ch. 8 part).

The thesis picks ``mu = 0.1153`` for the known-delay protocol (8.23) from the bound (8.58): a
gain that is *safe* for delays up to ``tau_bar = 0.5``, not one that is *fast*.  The error
system (8.25) is ``mu`` times a fixed delay system, so its decay rate at constant delays
``tau_bar`` is ``mu alpha_1(mu tau_bar)``: it grows with ``mu``, then falls as ``mu tau_bar``
nears the margin.  :func:`design_gain` finds the best gain by certificate
(:func:`lmicoop.delay.fastest_certified_gain`): the largest certified decay rate at constant
delays ``tau_bar`` among gains that are also certified stable for every *time-varying* delay in
``[0, tau_bar]`` (Table 8.1's jumps included).  Only the known-delay protocol is designed: the
unknown-delay protocol (8.46) is stable for every ``mu`` and every bounded delay
(:func:`lmicoop.microgrid.positive_certificate`), and no room certifies its decay rate yet.
"""

from __future__ import annotations

import math

import numpy as np

from ..delay.gain_decay import GainDecayDesign, fastest_certified_gain
from ..errors import InputValueError
from ..model import Digraph
from ..validation import check_scalar
from .certify import exact_mu_limit
from .comm import check_communication
from .linear import error_system

__all__ = ["design_gain"]


def design_gain(graph: Digraph, tau_bar: float, *, protocol: str = "known",
                thesis_mu: float = 0.1153, mus=None, order: int = 2,
                rtol: float = 1e-2, refine: int = 4) -> GainDecayDesign:
    """Design ``mu`` of the protocol (8.23) for the fastest certified decay at the delay bound.

    Parameters
    ----------
    graph : Digraph
        Communication digraph (Assumption 8.2.1: a spanning tree rooted at the reference).
    tau_bar : float
        Delay bound (Table 8.1: 0.5).
    protocol : {"known"}
        Only the known-delay protocol (8.23), error system (8.25); see the module docstring.
    thesis_mu : float
        The gain compared with (the thesis's 0.1153).
    mus : sequence of float, optional
        The gains tried (default: 12 geometric points from ``thesis_mu / 2`` to 0.95 x the
        exact constant-delay limit of ``mu``, refined between the best one's neighbours).
    order, rtol, refine
        As in :func:`lmicoop.delay.fastest_certified_gain`.

    Returns
    -------
    GainDecayDesign
        ``time_varying`` holds the certificate for every time-varying delay in
        ``[0, tau_bar]``; ``info["mu_limit_constant"]`` the exact constant-delay limit.
    """
    check_communication(graph)
    tau_bar = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)
    thesis_mu = check_scalar(thesis_mu, name="thesis_mu", low=0.0, strict_low=True)
    if protocol != "known":
        raise InputValueError('design_gain designs the known-delay protocol (8.23) only '
                              '(protocol="known"); the unknown-delay protocol (8.46) is stable '
                              'for every mu (positive_certificate)')
    mu_lim = exact_mu_limit(graph, tau_bar, protocol=protocol)
    if mus is None:
        top = 0.95 * mu_lim if math.isfinite(mu_lim) else 100.0 * thesis_mu
        mus = np.geomspace(min(thesis_mu, top) / 2, top, 12)
    else:
        refine = 0
    d = fastest_certified_gain(lambda m: error_system(graph, m, protocol=protocol), tau_bar,
                               mus=mus, thesis_mu=thesis_mu, refine=refine, order=order,
                               rtol=rtol, time_varying=True)
    d.info.update({"mu_limit_constant": mu_lim, "protocol": protocol})
    return d
