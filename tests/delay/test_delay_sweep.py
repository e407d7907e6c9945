"""The frequency-sweep delay margin (kind delay-sweep-max-h): tight, sound, tamper-proof."""

import copy
import math
from fractions import Fraction

import numpy as np
import pytest
from independent_margin import first_crossing_delay

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem, certify_max_delay_sweep, exact_delay_margin
from lmicoop.verification import frequency_sweep as CR

EX1 = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]], name="Ex1")


def _hetero3():
    """The bench's heterogeneous ch. 7 pattern: 3 agents, a ring, three delay classes."""
    from scipy.linalg import block_diag

    S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
    mu, N, q = 0.06, 3, 4
    gcs = [np.diag([1.0, 1, 0, 0]), np.diag([0.0, 0, 1, 1]), np.zeros((4, 4))]
    ratios = (1.0, 0.75, 0.5)
    As = {r: np.zeros((N * q, N * q)) for r in ratios}
    for li, (i, j) in enumerate([(i, (i - 1) % N) for i in range(N)]):
        Ak = As[ratios[li % 3]]
        Ak[i * q:(i + 1) * q, j * q:(j + 1) * q] += mu * np.eye(q)
        Ak[i * q:(i + 1) * q, i * q:(i + 1) * q] -= mu * np.eye(q)
    As[1.0] = As[1.0] - mu * block_diag(*gcs)
    return DelaySystem(np.kron(np.eye(N), S), [As[r] for r in ratios], ratios=list(ratios),
                       name="hetero N=3")


@pytest.fixture(scope="module")
def ex1():
    return certify_max_delay_sweep(EX1, progress=False)


def test_ex1_is_tight_and_below_the_independent_margin(ex1):
    true = first_crossing_delay(EX1.A0, list(EX1.Ad))
    assert abs(true - 6.172581) < 1e-5
    assert 0.995 * true <= ex1.value < true
    assert abs(ex1.info["crossing_estimate"] - true) < 1e-5 * true
    assert ex1.certificate.kind == "delay-sweep-max-h"
    assert ex1.verify(mode="fast").ok and ex1.method == "frequency-sweep"
    assert ex1.info["boxes"] == sum(
        len(v) for k, v in ex1.data.items() if k.startswith("boxes"))


def test_heterogeneous_network_certified_to_its_exact_margin():
    """Where Jensen's LK LMI certifies 0.4735 (ratio 0.68), the sweep reaches 0.999."""
    sys = _hetero3()
    true = exact_delay_margin(sys)
    b = certify_max_delay_sweep(sys, progress=False)
    assert 0.99 * true <= b.value < true
    assert b.verify(mode="auto").ok


@pytest.mark.parametrize("seed", range(6))
def test_random_systems_are_sound(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 4))
    A0 = rng.standard_normal((n, n)) - 1.5 * np.eye(n)
    Ad = [rng.standard_normal((n, n)) * rng.uniform(0.3, 2.0) for _ in range(2)]
    sys = DelaySystem(A0, Ad, ratios=[1.0, 0.5])
    if np.max(np.linalg.eigvals(sys.delay_free_matrix()).real) >= 0:
        with pytest.raises(lc.CertificateError, match="not Hurwitz"):
            certify_max_delay_sweep(sys, progress=False)
        return
    true = first_crossing_delay(A0, Ad, [1.0, 0.5])
    b = certify_max_delay_sweep(sys, h_max=50.0, progress=False)
    if math.isfinite(true) and true < 50:
        assert b.value < true and b.value >= 0.98 * true, (b.value, true)
    else:
        assert b.value == 50.0


def _dict(b):
    return copy.deepcopy(b.certificate.to_dict())


def _reload(d):
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_dict(d)


def test_tampered_matrix_is_rejected(ex1):
    """A1 tripled: the system now crosses inside the stored rectangle."""
    from lmicoop.verification.numbers import parse_number

    d = _dict(ex1)
    d["matrices"]["A1"]["data"] = [str(3 * parse_number(x)) for x in d["matrices"]["A1"]["data"]]
    rep = _reload(d).verify(mode="fast")
    assert not rep["no_imaginary_root"].holds and not rep.ok


def test_missing_box_and_low_wmax_are_rejected(ex1):
    d = _dict(ex1)
    d["matrices"]["boxes0"]["data"] = d["matrices"]["boxes0"]["data"][:-4]
    d["matrices"]["boxes0"]["shape"][0] -= 1
    rep = _reload(d).verify(mode="fast")
    assert not rep["no_imaginary_root"].holds
    assert "cover" in rep["no_imaginary_root"].constraints[0].detail
    d = _dict(ex1)
    d["matrices"]["wmax"]["data"] = ["1"]
    rep = _reload(d).verify(mode="fast")
    assert not rep["no_imaginary_root"].holds


def test_a_cover_across_the_crossing_is_refuted():
    """A uniform grid over [0, 1.2 h*]: some box holds the crossing and fails."""
    data_mats = [np.asarray(EX1.A0, float), np.asarray(EX1.Ad[0], float)]
    wm, hm = 4, 8
    k = 32
    boxes = [(Fraction(wm * i, k), Fraction(wm * (i + 1), k), Fraction(hm * j, k),
              Fraction(hm * (j + 1), k)) for i in range(k) for j in range(k)]
    assert CR.partition_ok(boxes, Fraction(wm), Fraction(hm)) is None
    dec = CR.decide_sweep(data_mats, [Fraction(1)], Fraction(hm), Fraction(wm), boxes)
    assert dec.status == "refuted" and "not excluded" in dec.detail


def test_partition_check_catches_overlap_and_gaps():
    one = Fraction(1)
    half = one / 2
    full = [(0, one, 0, half), (0, one, half, one)]
    assert CR.partition_ok([tuple(Fraction(x) for x in b) for b in full], one, one) is None
    assert CR.partition_ok([*full, (0, one, 0, one)], one, one) is not None
    dup = [(0, one, 0, half), (0, one, 0, half), (0, one, half, one)]
    assert CR.partition_ok(dup, one, one) is not None
    gap = [(0, one, 0, half)]
    assert "no box covers" in CR.partition_ok(gap, one, one)


def test_bad_input_is_refused():
    with pytest.raises(lc.InputValueError, match="DelaySystem"):
        certify_max_delay_sweep([[1.0]])
    with pytest.raises(lc.InputValueError, match="backoff"):
        certify_max_delay_sweep(EX1, backoff=0.9)
    unstable = DelaySystem([[0.5]], [[[-0.2]]])
    with pytest.raises(lc.CertificateError, match="not Hurwitz.*certify_windows"):
        certify_max_delay_sweep(unstable, progress=False)


def test_delay_independent_system_covers_the_whole_range():
    sys = DelaySystem([[-2.0]], [[[1.0]]])  # |b| < |a|: stable for every h
    b = certify_max_delay_sweep(sys, h_max=20.0, progress=False)
    assert b.value == 20.0 and math.isinf(b.info["crossing_estimate"])
    assert b.verify().ok


def test_certify_max_delay_dispatches_to_the_sweep(ex1):
    from lmicoop.delay import SweepBound, certify_max_delay

    b = certify_max_delay(EX1, method="frequency-sweep", progress=False)
    assert isinstance(b, SweepBound) and b.value == ex1.value
    # "auto" takes the sweep when no LK method fits the budget (constant delays only)
    a = certify_max_delay(EX1, time_budget=1e-9, progress=False)
    assert a.method == "frequency-sweep" and a.value == ex1.value
    assert a.info["method_choice"]["chosen"] == "frequency-sweep"
    with pytest.raises(lc.InputValueError, match="constant delays only"):
        certify_max_delay(EX1, method="frequency-sweep", variation="fast")
    with pytest.raises(lc.InputValueError, match="no h_lo"):
        certify_max_delay(EX1, method="frequency-sweep", h_lo=1.0)


def test_bracket_with_the_sweep_meets_the_gap():
    from lmicoop.delay import bracket_max_delay

    br = bracket_max_delay(_hetero3(), method="frequency-sweep")
    assert br.certified < br.refuted and br.gap <= 1e-3
    assert br.lower.certificate.kind == "delay-sweep-max-h"
    assert br.upper.certificate.kind == "delay-instability"


def test_progress_false_is_honoured_through_the_dispatch(capsys):
    """certify_max_delay(progress=False) stays silent when it hands over to the sweep; with
    progress on, the sweep's lines carry the caller's label."""
    from lmicoop.delay import certify_max_delay
    from lmicoop.progress import set_quiet

    set_quiet(False)
    try:
        certify_max_delay(EX1, method="frequency-sweep", progress=False)
        assert capsys.readouterr().err == ""
        certify_max_delay(EX1, method="frequency-sweep", progress=True)
        err = capsys.readouterr().err
        assert "certify_max_delay(Ex1)" in err and "delay sweep: certified h" in err
    finally:
        set_quiet(None)
