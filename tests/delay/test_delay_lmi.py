"""Lyapunov–Krasovskii certificates: published figures, soundness and evidence."""

import json

import numpy as np
import pytest
from independent_margin import first_crossing_delay

from lmicoop import sdp
from lmicoop.claims import Claim, Constraint
from lmicoop.delay import lk as D
from lmicoop.delay import search, solve
from lmicoop.delay.bound import DelayBound
from lmicoop.delay.search import certify_delay, certify_max_delay, certify_max_gain
from lmicoop.delay.systems import DelaySystem
from lmicoop.errors import InputValueError, LmicoopError
from lmicoop.verification.numbers import parse_number

# ---------------------------------------------------------------------------
# published figures (REFERENCES.md)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "method, order, published, rel",
    [
        ("jensen", None, 4.4716, 1e-3),  # Fridman & Shaked 2002: 4.472
        ("wirtinger", None, 6.0593, 1e-3),  # Seuret & Gouaisbaut 2013: 6.059
        ("bessel-legendre", 2, 6.169, 1e-3),  # Seuret & Gouaisbaut 2015: ~6.169
    ],
)
def test_ex1_constant_published(ex1, h_star, method, order, published, rel):
    b = certify_max_delay(ex1, method=method, order=order, rtol=2e-4)
    assert b.certified
    assert b.value == pytest.approx(published, rel=rel)
    assert b.value < h_star
    assert b.bracket[0] == b.value <= b.bracket[1]


def test_ex1_bessel_legendre_3_reaches_exact_margin(ex1, h_star):
    b = certify_max_delay(ex1, method="bessel-legendre", order=3, rtol=5e-5)
    assert h_star - 1e-3 < b.value < h_star
    # default h_max is the exact margin: it is not tried (no strict LMI holds there), the
    # first probe is 95 % of the way up, and nothing at or above h* is ever verified
    assert b.steps[0]["h"] == pytest.approx(0.001 * h_star + 0.95 * 0.999 * h_star)
    assert all(s["h"] < h_star for s in b.steps)
    assert b.certificate.problem["search"]["h_max_is_exact_margin"] is True


@pytest.mark.parametrize(
    "variation, rate, published",
    [("rate", 0.5, 2.337), ("rate", 0.9, 1.873), ("fast", None, 1.868)],
)
def test_ex1_time_varying_jensen_rcc(ex1, h_star, variation, rate, published):
    """Park, Ko & Jeong 2011: 2.33 (d = 0.5), 1.87 (d = 0.9 and unknown d)."""
    b = certify_max_delay(ex1, variation=variation, rate=rate, method="jensen", h_max=4.0)
    assert b.value == pytest.approx(published, rel=1e-2)
    assert b.value <= published * (1 + 1e-3)
    assert b.value < h_star


@pytest.mark.parametrize(
    "variation, rate, published",
    [("rate", 0.1, 5.55), ("rate", 0.5, 1.27), ("rate", 0.8, 1.07), ("fast", None, 1.07)],
)
def test_ex3_time_varying_jensen_rcc(ex3, variation, rate, published):
    b = certify_max_delay(ex3, variation=variation, rate=rate, method="jensen", h_max=10.0)
    assert b.value == pytest.approx(published, rel=1e-2)


def test_wirtinger_rcc_improves_on_jensen_and_stays_sound(ex1, h_star):
    j = certify_max_delay(ex1, variation="fast", method="jensen", h_max=4.0, rtol=1e-2)
    w = certify_max_delay(ex1, variation="fast", method="wirtinger", h_max=4.0, rtol=1e-2)
    assert w.value > 1.05 * j.value
    assert w.value < h_star
    # a rate bound can only help
    wr = certify_max_delay(ex1, variation="rate", rate=0.5, method="wirtinger", h_max=4.0,
                           rtol=1e-2)
    assert wr.value >= w.value * (1 - 1e-2)


def test_interval_delay(ex1, h_star):
    """tau(t) in [1, h]: a smaller delay range certifies a larger h."""
    s = DelaySystem(ex1.A0, ex1.Ad, h_min=1.0)
    b = certify_max_delay(s, variation="fast", method="jensen", h_max=4.0, rtol=1e-2)
    assert 1.95 < b.value < h_star
    assert b.delays["tau_1_min"] == 1.0
    with pytest.raises(InputValueError):
        certify_max_delay(s, variation="fast", method="jensen", h_max=0.5)


def test_two_constant_delays(ex1):
    """K = 2 delays (ratios 1 and 1/2): certified below the exact margin 4.593338."""
    Ad = ex1.Ad[0]
    s = DelaySystem(ex1.A0, [Ad, 0.3 * Ad], ratios=[1.0, 0.5])
    hstar = first_crossing_delay(ex1.A0, [Ad, 0.3 * Ad], [1.0, 0.5])  # independent
    assert hstar == pytest.approx(4.593338, abs=1e-6)
    j = certify_max_delay(s, method="jensen", rtol=1e-3)
    bl = certify_max_delay(s, method="bessel-legendre", order=2, rtol=1e-3)
    assert j.value < bl.value < hstar
    assert bl.value > 0.985 * hstar  # 4.544 (98.9 %)
    assert set(bl.delays) == {"tau_1", "tau_2"}
    assert bl.delays["tau_2"] == pytest.approx(0.5 * bl.value)
    jt = certify_max_delay(s, variation="fast", method="jensen", h_max=hstar, rtol=1e-2)
    assert 0 < jt.value < hstar


# ---------------------------------------------------------------------------
# the thesis example (Ch. 7): LK certificates vs (7.11) and vs the exact margin
# ---------------------------------------------------------------------------


def test_ch7_constant_delay_certificates(thesis):
    s = thesis.observer_error(0.06, delays="common")
    exact = first_crossing_delay(s.A0, s.Ad, s.ratios)  # independent derivation: 0.562468
    assert exact == pytest.approx(0.562468, abs=1e-6)
    bl = certify_max_delay(s, method="bessel-legendre", order=2, h_lo=0.3, rtol=2e-3)
    assert 0.995 * exact < bl.value < exact
    assert bl.value / 0.0105566 > 50
    # the system decouples exactly into two parts, solved separately; the certificate's LMIs
    # are over the whole system with the parts' decision matrices assembled
    names = {c.name for c in bl.constraints}
    assert {"lk_derivative", "lk_positivity", "S1_pos", "R1_pos"} == names
    assert "decouples exactly into 2 subsystems" in bl.statement
    assert bl.matrices()["A0"].shape == (12, 12) and bl.decision["P"].shape == (36, 36)


def test_ch7_heterogeneous_fast_varying_certificate(thesis):
    """Four delay functions, no rate bound (the setting of Theorem 7.2.1, (7.11): 0.0106)."""
    s = thesis.observer_error(0.06)
    b = certify_max_delay(s, variation="fast", method="jensen", h_lo=0.3, h_max=0.562468,
                          rtol=5e-2)
    assert 0.34 < b.value < 0.562468
    assert b.value / 0.0105566 > 30
    assert sum(1 for c in b.constraints if c.name.startswith("rcc_")) == 4


def test_ch6_predictor_gain_certificate(thesis):
    """Predictor observer (6.17), tau1 = tau2 = 1.2 (thesis bound mu < 0.0147)."""

    def family(mu):
        return thesis.predictor_error(mu, tau1=1.2, tau2=1.2)

    b = certify_max_gain(family, 1.2, mu_min=0.3, mu_max=0.6, method="bessel-legendre",
                         rtol=2e-2)
    assert b.parameter == "gain" and b.h == 1.2
    assert 0.45 < b.gain < 0.49225  # exact loss of stability at mu ~ 0.49225
    assert b.gain / 0.0147 > 30
    # Jensen certifies nothing for this predictor form at tau = 1.2
    j = certify_max_gain(family, 1.2, mu_min=0.01, mu_max=0.1, method="jensen", rtol=0.1)
    assert not j.certified and j.claims() == []


# ---------------------------------------------------------------------------
# evidence: claims, matrices and expression trees
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wirtinger_point(ex1):
    return certify_delay(ex1, 5.0, method="wirtinger")


def _lmi_matrices(bound, evaluate):
    env = bound.matrices()
    return {c.name: (evaluate(c.expr, env), c) for c in bound.constraints}


def test_claims_and_trees(wirtinger_point, tree_evaluator, strings_only):
    b = wirtinger_point
    assert isinstance(b, DelayBound) and b.value == 5.0
    claims = b.claims()
    assert len(claims) == 1 and isinstance(claims[0], Claim)
    cl = claims[0]
    assert cl.values["h"] == (5.0).hex() and parse_number(cl.values["tau_1"]) == 5
    assert "Seuret" in cl.reference
    mats = b.matrices()
    assert {"A0", "A1", "P", "S1", "R1"} <= set(mats)
    for c in cl.constraints:
        assert isinstance(c, Constraint) and c.sense in ("<", ">")
        assert strings_only(c.expr)
        M = tree_evaluator(c.expr, mats)
        M = 0.5 * (M + M.T)
        ev = np.linalg.eigvalsh(M)
        m = float(parse_number(c.margin))
        assert m > 0
        assert (ev[-1] <= -m) if c.sense == "<" else (ev[0] >= m)
    # the trees are plain JSON
    json.dumps([c.to_dict() for c in cl.constraints])
    d = b.to_dict()
    assert d["value"] == (5.0).hex() and d["claims"][0]["name"] == "delay_stability"


def test_tree_reproduces_the_solved_lmi(ex1, tree_evaluator):
    """Evaluating the tree equals the LMI built for the solver (numpy side of each term)."""
    prog = D.delay_lmi_program(ex1, 3.0, method="bessel-legendre", order=2)
    rng = np.random.default_rng(0)
    vals = {}
    for name, (r, c, symm) in prog.variables.items():
        X = rng.standard_normal((r, c))
        vals[name] = X + X.T if symm else X
    env = {**prog.data, **vals}
    for lmi in prog.lmis:
        direct = sum(t.value(vals[t.var]) for t in lmi.terms)
        np.testing.assert_allclose(tree_evaluator(lmi.tree(), env), direct, atol=1e-10)
        np.testing.assert_allclose(D.evaluate_expr(lmi.tree(), env), direct, atol=1e-10)


def test_trees_accepted_by_the_verification_parser(ex1, thesis):
    E = pytest.importorskip("lmicoop.verification.expr")
    b1 = certify_delay(ex1, 2.0, variation="rate", rate=0.5, method="wirtinger")
    b2 = certify_delay(thesis.observer_error(0.06, delays="common"), 0.2, method="jensen")
    for b in (b1, b2):
        assert b.certified
        shapes = {k: np.shape(v) for k, v in b.matrices().items()}
        for c in b.constraints:
            r, cc = E.infer_shape(c.expr, shapes)
            assert r == cc or c.sense == "norm<="


def test_tampered_matrix_fails_the_check(ex1, wirtinger_point):
    b = wirtinger_point
    prog = D.delay_lmi_program(ex1, 5.0, method="wirtinger")
    ok, _ = solve._check_point(prog, b.decision, b.margin)
    assert ok
    bad = dict(b.decision)
    bad["R1"] = 0.01 * bad["R1"]
    ok, slack = solve._check_point(prog, bad, b.margin)
    assert not ok and min(slack.values()) < 0


def test_decoupled_parts_are_assembled(thesis, tree_evaluator):
    """Parts solved separately; the stored decision matrices do not couple the parts."""
    s = thesis.observer_error(0.06, delays="common")
    comps = s.components()
    assert len(comps) == 2
    b = certify_delay(s, 0.2, method="jensen")
    n = s.n
    for name, X in b.decision.items():
        for bi in range(X.shape[0] // n):
            for bj in range(X.shape[1] // n):
                blk = X[bi * n:(bi + 1) * n, bj * n:(bj + 1) * n]
                assert np.all(blk[np.ix_(comps[0], comps[1])] == 0.0), name
    env = b.matrices()
    for c in b.constraints:
        M = tree_evaluator(c.expr, env)
        assert M.shape[0] == M.shape[1] and c.sense in ("<", ">")


# ---------------------------------------------------------------------------
# verification rules of the bisection
# ---------------------------------------------------------------------------


def test_an_inaccurate_status_counts_only_through_the_rigorous_check(ex1, monkeypatch):
    """The solver only proposes: a point whose solve is "inaccurate" is verified only by the
    solver-free check (and an inaccurate solve never says "infeasible"), so the searches
    stay sound and are not cut short by a backend that stops shy of its tolerances."""
    real = sdp.solve_problem

    def fake(prob, **kw):
        res = real(prob, **kw)
        if fake.h > 3.0:
            return sdp.SolveResult("inaccurate", res.values, None, res.solver, res.attempts)
        return res

    fake.h = 0.0
    real_build = D._program_for

    def build(system, h, spec):
        fake.h = h
        return real_build(system, h, spec)

    monkeypatch.setattr(solve.sdp, "solve_problem", fake)
    monkeypatch.setattr(search, "_program_for", build)
    for lift in (False, True):
        b = certify_max_delay(ex1, method="jensen", h_max=4.4, rtol=1e-2, lift=lift)
        above = [s for s in b.steps if s["h"] > 3.0 and s["status"] == "inaccurate"]
        assert above, "the search must have probed above 3"
        assert all(s["verdict"] is not False for s in above)      # never "infeasible"
        assert all("check_s" in s for s in above if s["verdict"])  # verified by the check
        assert b.value > 3.0 and b.value <= 4.4716                # Jensen's bound: sound
        assert b.certificate.verify(mode="fast").ok


def test_failed_check_is_never_verified(ex1, monkeypatch):
    monkeypatch.setattr(solve, "_check_point", lambda prog, values, margin: (False, {"x": -1.0}))
    b = certify_max_delay(ex1, method="jensen", h_max=4.0)
    assert not b.certified and b.claims() == [] and b.constraints == ()
    assert all(s["verdict"] is not True for s in b.steps)


def test_reported_value_is_a_verified_step(ex1):
    b = certify_max_delay(ex1, method="jensen", rtol=1e-2)
    verified = [s["h"] for s in b.steps if s["verdict"] is True]
    assert b.value == max(verified)
    assert all(s["h"] > b.value for s in b.steps if s["verdict"] is not True)


# ---------------------------------------------------------------------------
# bad input: one-line lmicoop errors
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"method": "newton"},
        {"variation": "slow"},
        {"variation": "rate"},
        {"variation": "fast", "rate": 0.3},
        {"variation": "fast", "method": "bessel-legendre"},
        {"method": "jensen", "order": 2},
        {"method": "wirtinger", "order": 0},
        {"order": -1},
        {"variation": "fast", "order": 1},
        {"h_max": -1.0},
        {"h_max": 1.0, "h_lo": 2.0},
        {"rtol": 0.0},
        {"margin": -1e-9},
        {"tolerance": 1e-3},
    ],
)
def test_bad_options(ex1, kwargs):
    with pytest.raises(InputValueError) as info:
        certify_max_delay(ex1, **kwargs)
    assert "\n" not in str(info.value)


def test_bad_arguments(ex1):
    with pytest.raises(InputValueError):
        certify_max_delay("not a system")
    with pytest.raises(InputValueError):
        certify_delay(ex1, 0.0)
    with pytest.raises(InputValueError):
        certify_max_gain(42, 1.0, mu_max=1.0)
    with pytest.raises(InputValueError):
        certify_max_gain(lambda mu: "nope", 1.0, mu_max=1.0)
    with pytest.raises(InputValueError):
        certify_max_gain(lambda mu: ex1, 1.0, mu_max=1.0, mu_min=2.0)

    def broken(mu):
        raise ZeroDivisionError("boom")

    with pytest.raises(LmicoopError) as info:
        certify_max_gain(broken, 1.0, mu_max=1.0)
    assert "boom" in str(info.value)


# ---------------------------------------------------------------------------
# the search
# ---------------------------------------------------------------------------


class _P:
    def __init__(self, t):
        self.t = t


@pytest.mark.parametrize("edge", [0.003, 0.3, 0.72, 0.97, 0.9995])
@pytest.mark.parametrize("power", [1, 2])
@pytest.mark.parametrize("test_hi", [True, False])
def test_search_finds_the_edge_and_reports_only_verified_points(edge, power, test_hi):
    calls = []

    def test(x):
        calls.append(x)
        if x > edge:
            return False, _P(-1e-12)
        if 0.9 * edge < x <= edge and int(x * 1e6) % 3 == 0:
            return None, _P(1e-12)  # sporadic "unknown" (solver trouble) near the edge
        return True, _P(min(1.0, (edge - x) ** power))

    res = search._search(test, 1e-3, 1.0, rtol=1e-3, max_steps=60, test_hi=test_hi)
    assert (1.0 in calls) == test_hi
    assert len(calls) == len(set(calls)) <= 25  # no point solved twice
    assert res.best is not None and res.best <= edge
    assert test(res.best)[0] is True
    a, b = res.bracket
    assert a == res.best and b - a <= 1e-3 * b + 1e-15


def test_search_with_nothing_verified():
    res = search._search(lambda x: (None, _P(None)), 0.01, 1.0, rtol=1e-3, max_steps=40)
    assert res.best is None and res.best_payload is None
