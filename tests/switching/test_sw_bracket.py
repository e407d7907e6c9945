"""Two-sided switching results (issue 15): dwell-time classes, period and gain brackets.

Every refuted side is re-checked here independently of the producer: the stored signal is
admissible (durations against the refuted bound), its float monodromy has spectral radius
above 1, and the certificate fails when its durations are moved to the stable side.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.linalg import expm

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.errors import CertificateError, InputValueError
from lmicoop.switching.bracket import bracket_period, bracket_switching_gain
from lmicoop.switching.dwell import maximum_dwell_time, minimum_dwell_time
from lmicoop.switching.systems import SwitchedSystem, observer_error_system
from lmicoop.switching.topology import PeriodicSignal
from lmicoop.verification.exact_matrix import encode_matrix

A1 = np.array([[0.0, 1.0], [-10.0, -1.0]])
A2 = np.array([[0.0, 1.0], [-0.1, -0.5]])
MODES = {1: A1, 2: A2}


def _rho(mats, signal):
    Phi = np.eye(next(iter(mats.values())).shape[0])
    for k, d in zip(signal.sequence, signal.durations):
        Phi = expm(mats[k] * d) @ Phi
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


def _with_durations(cert, durations):
    """The certificate's dict with its stored durations ``tau_j`` replaced, hash recomputed."""
    d = copy.deepcopy(cert.to_dict())
    for j, x in enumerate(durations, start=1):
        d["matrices"][f"tau_{j}"] = encode_matrix(np.array([[float(x)]]))
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_dict(d)


@pytest.fixture(scope="module")
def gc():
    return SwitchedSystem.from_matrices(MODES, description="GC example")


@pytest.fixture(scope="module")
def gc_min(gc):
    return minimum_dwell_time(gc, [1, 2], lo=0.05, hi=6.0, rtol=1e-3)


def test_minimum_dwell_both_sides(gc_min):
    b = gc_min
    assert b.bound == "min" and b.refutation is not None
    sig = b.unstable_signal
    assert b.refuted == min(sig.durations) < b.certified
    assert _rho(MODES, sig) > 1  # independent float check of the refuted signal
    # sound: signals with every dwell >= certified are stable (the same cycle, stretched)
    assert _rho(MODES, PeriodicSignal(sig.sequence, tuple(
        d * b.certified / b.refuted for d in sig.durations))) < 1
    assert b.gap == pytest.approx((b.certified - b.refuted) / b.refuted)
    assert b.gap < 0.03
    for mode in ("exact", "fast"):
        assert b.verify(mode).ok
    assert b.refutation.certificate.kind == "switching-monodromy-unstable"
    text = b.summary()
    assert "<= true minimum dwell <=" in text and "gap" in text
    d = b.to_dict()
    assert d["refuted"] == b.refuted and len(d["certificates"]) == 2


def test_refutation_with_moved_durations_is_rejected(gc_min):
    """The refuted signal's durations stretched into the certified class: rho < 1, so the
    instability claim must fail (both modes)."""
    b = gc_min
    sig = b.unstable_signal
    moved = [d * b.certified / b.refuted for d in sig.durations]
    forged = _with_durations(b.refutation.certificate, moved)
    for mode in ("exact", "fast"):
        assert not forged.verify(mode=mode).ok


def test_maximum_dwell_both_sides():
    B1 = np.array([[0.1, 1.0], [-1.0, 0.1]])  # an unstable spiral
    B2 = np.array([[-1.0, 0.5], [0.0, -1.0]])
    s = SwitchedSystem.from_matrices({1: B1, 2: B2})
    b = maximum_dwell_time(s, [1, 2], 0.5, hi=5.0, steps=(4,), rtol=5e-2)
    assert b.bound == "max" and b.refutation is not None
    sig = b.unstable_signal
    assert min(sig.durations) >= 0.5 and max(sig.durations) == b.refuted > b.certified
    assert _rho({1: B1, 2: B2}, sig) > 1
    assert b.verify("exact").ok
    assert "<= true maximum dwell <=" in b.summary()


def test_maximum_dwell_without_instability_is_proved():
    """Two Hurwitz modes with a common quadratic Lyapunov function: no maximum dwell
    destabilizes, and the class 'dwell >= min_dwell' is certified (``beyond``)."""
    s = SwitchedSystem.from_matrices({1: [[-1.0, 0.2], [0.0, -2.0]],
                                      2: [[-2.0, 0.0], [0.2, -1.0]]})
    b = maximum_dwell_time(s, [1, 2], 0.5, hi=2.0, steps=(2,), rtol=0.2)
    assert b.refuted is None and b.refutation is None
    assert b.beyond is not None and b.beyond.dwell_class.max_dwell is None
    assert "no instability at any maximum dwell" in b.note
    rep = b.verify("exact")
    assert rep.ok and rep.beyond is not None


def test_period_bracket_of_the_resonance(top4, counterexamples):
    """'R Hurwitz but unstable' gains: stable at T = 1, unstable at T = 2 (docs/switching.md);
    the bracket closes the crossing to a relative gap of 2e-6."""
    c = counterexamples["R_hurwitz_unstable"]
    obs = observer_error_system(top4, c["G"], c["mu"])
    sig = PeriodicSignal.uniform(c["signal"].sequence, 1.0)
    b = bracket_period(obs, sig)
    assert 1.0 < b.certified < b.estimate < b.refuted < 2.0
    assert b.gap < 1e-5
    mats = obs.floats
    for T, side in ((b.certified, -1), (b.refuted, 1)):
        r = _rho(mats, PeriodicSignal.uniform(sig.sequence, T))
        assert (r - 1) * side > 0
    assert b.lower.stable and not b.upper.stable
    for mode in ("exact", "fast"):
        assert b.verify(mode).ok
    # the unstable side with the stable side's durations is rejected
    n = len(sig.sequence)
    forged = _with_durations(b.refutation, [b.certified / n] * n)
    assert not forged.verify(mode="exact").ok
    assert "<= true T <=" in b.summary()


def test_gain_bracket_without_a_crossing(top4, sig4, thesis_G):
    b = bracket_switching_gain(lambda m: observer_error_system(top4, thesis_G, m), sig4, 1.5,
                               mu_max=10.0, samples=30)
    assert b.refuted is None and b.upper is None and b.gap is None
    assert b.certified == pytest.approx(10.0) and "nothing refuted" in b.note
    assert b.verify("fast").ok


def test_period_bracket_stops_where_rho_is_one(top4, sig4, thesis_G):
    """On long intervals the leader's marginal modes dominate: rho(Phi) = 1 to working
    precision, and the scan says so instead of 'certifying' a rounding artefact."""
    obs = observer_error_system(top4, thesis_G, 1.5)
    b = bracket_period(obs, sig4, period_max=200.0, samples=300)
    assert b.refuted is None and "to working precision" in b.note
    assert 10.0 < b.certified < 200.0


def test_bad_input(gc, top4, counterexamples):
    c = counterexamples["R_hurwitz_unstable"]
    obs = observer_error_system(top4, c["G"], c["mu"])
    with pytest.raises(CertificateError, match="not stable at the nominal"):
        bracket_period(obs, c["signal"])  # T = 2: unstable
    with pytest.raises(InputValueError):
        bracket_switching_gain("mu", c["signal"], 1.0, mu_max=2.0)
    with pytest.raises(InputValueError):
        bracket_period(gc, PeriodicSignal((1, 3), (1.0, 1.0)))
