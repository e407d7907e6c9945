"""Tests of lmicoop.verification.definiteness (rigorous definiteness decisions)."""

from __future__ import annotations

from fractions import Fraction

import mpmath
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from verif_helpers import BACKENDS, with_eigenvalues

from lmicoop.errors import CertificateFormatError, InputValueError
from lmicoop.verification import decision as DC
from lmicoop.verification import definiteness as D
from lmicoop.verification import exact_psd as XP
from lmicoop.verification import expr as X
from lmicoop.verification import numbers as nb
from lmicoop.verification import rump as R
from lmicoop.verification.decision import decimal_floor
from lmicoop.verification.definiteness import decide, decide_norm_bound
from lmicoop.verification.exact_matrix import ExactMatrix
from lmicoop.verification.numbers import parse_number

SKEW = [
    [0, 1, 2, -1, 3, 1],
    [0, 0, -2, 1, 1, 2],
    [0, 0, 0, 3, -1, 1],
    [0, 0, 0, 0, 2, -2],
    [0, 0, 0, 0, 0, 1],
    [0, 0, 0, 0, 0, 0],
]


def spd(n, seed=0, shift=1.0):
    rng = np.random.default_rng(seed)
    Y = rng.standard_normal((n, n))
    return Y @ Y.T / n + shift * np.eye(n)


def check_margin(d: DC.Decision, true_lmin: Fraction | None = None):
    """Invariants of every decision; true_lmin is lambda_min(H) when known exactly."""
    assert d.status in DC.STATUSES
    if d.status == "unknown":
        assert d.certified_margin is None and d.margin_decimal is None
    if d.certified_margin is not None:
        assert parse_number(d.margin_decimal) <= d.certified_margin
        if true_lmin is not None:
            assert d.certified_margin <= true_lmin


# ---------------------------------------------------------------- basics


def test_random_pd_nd_proved(backend):
    for seed, n in enumerate((1, 2, 5, 12, 30)):
        A = spd(n, seed)
        lam = float(np.linalg.eigvalsh(A)[0])
        for mode in ("exact", "fast"):
            d = decide(ExactMatrix.from_floats(-A), "<", "1/10", mode=mode)
            assert d.status == "proved", (mode, d)
            assert d.certified_margin >= Fraction(1, 10)
            assert float(d.certified_margin) <= lam * (1 + 1e-12)
            check_margin(d)
            d = decide(ExactMatrix.from_floats(A), ">", "1/10", mode=mode)
            assert d.proved
            d = decide(ExactMatrix.from_floats(A), ">=", 0, mode=mode)
            assert d.proved
        d = decide(ExactMatrix.from_floats(-A), "<", "1/10", mode="exact")
        assert d.method == "exact-residual-cholesky"
        assert float(d.certified_margin) >= 0.9 * lam
        assert "spectral norm <" in d.tolerance


def test_indefinite_refuted(backend):
    A = spd(6, 3)
    A[0, 0] = -1.0
    for mode in ("exact", "fast"):
        d = decide(ExactMatrix.from_floats(A), ">=", 0, mode=mode)
        assert d.status == "refuted", (mode, d)
        lam = float(np.linalg.eigvalsh(A)[0])
        assert d.certified_margin is not None and float(d.certified_margin) <= lam
        check_margin(d)
    d = decide(ExactMatrix.from_rows([[1, 2], [2, 1]]), ">=", 0, mode="exact")
    assert d.status == "refuted" and d.method == "exact-eigen-refute"
    assert d.certified_margin <= -1
    d = decide(ExactMatrix.from_rows([[1, 2], [2, 1]]), "<", "1/2")
    assert d.status == "refuted"


def test_margin_too_large_refuted(backend):
    A = ExactMatrix.from_rows([[2, 0], [0, 3]])
    assert decide(A, ">", 2).proved
    assert decide(A, ">", 2).certified_margin == 2 or decide(A, ">", 2).certified_margin >= 2
    d = decide(A, ">", "2.0000001")
    assert d.status == "refuted"
    assert decide(-A, "<", "1.999").proved


@pytest.mark.parametrize("sign", [1, -1])
def test_singular_psd_proved_exactly(backend, sign):
    S = ExactMatrix.from_rows([[sign, sign], [sign, sign]])
    sense = ">=" if sign > 0 else "<="
    d = decide(S, sense, 0, mode="exact")
    assert d.status == "proved"
    assert d.method in ("exact-charpoly", "exact-ldl")
    assert d.certified_margin == 0
    # the strict claim with any margin is false
    d = decide(S, ">" if sign > 0 else "<", "1e-30")
    assert d.status == "refuted"
    # fast mode can never prove a singular matrix PSD; it gives a tolerance
    d = decide(S, sense, 0, mode="fast")
    assert d.status == "within_tolerance"
    assert d.certified_margin < 0 and d.certified_margin > Fraction(-1, 10**10)
    assert "H + t I is PSD" in d.tolerance


def test_singular_psd_larger(backend):
    rng = np.random.default_rng(5)
    Y = rng.integers(-3, 4, size=(7, 4))
    M = ExactMatrix.from_rows((Y @ Y.T).tolist())  # rank 4, exactly PSD
    assert decide(M, ">=", 0, mode="exact").proved
    M2 = M - ExactMatrix.identity(7).scale(Fraction(1, 10**20))
    d = decide(M2, ">=", 0, mode="exact")
    assert d.status == "refuted"


@pytest.mark.parametrize("eps_exp", [12, 14])
def test_tiny_eigenvalues_decided_exactly(backend, eps_exp):
    eps = Fraction(1, 10**eps_exp)
    for n in (3, 6):
        S = [row[:n] for row in SKEW[:n]]
        base = [Fraction(k + 1) for k in range(n)]
        pos = with_eigenvalues([eps] + base[1:], S)
        neg = with_eigenvalues([-eps] + base[1:], S)
        P, N = ExactMatrix.from_rows(pos), ExactMatrix.from_rows(neg)
        for mode in ("exact",):
            d = decide(P, ">=", 0, mode=mode)
            assert d.proved, d
            check_margin(d, eps)
            d = decide(P, ">", eps / 2, mode=mode)
            assert d.proved, d
            check_margin(d, eps)
            assert decide(P, ">", 2 * eps, mode=mode).status == "refuted"
            d = decide(P, ">", eps, mode=mode)  # lambda_min == margin exactly: true
            assert d.proved and d.certified_margin == eps
            d = decide(N, ">=", 0, mode=mode)
            assert d.status == "refuted", d
            check_margin(d, -eps)
            d = decide(-N, "<=", 0, mode=mode)
            assert d.status == "refuted"
            assert decide(-P, "<", eps / 2, mode=mode).proved
        # fast mode must never contradict
        d = decide(N, ">=", 0, mode="fast")
        assert d.status != "proved"
        check_margin(d, -eps)


def test_exact_pure_python_and_flint_agree():
    if not nb.flint_available():
        pytest.skip("python-flint not installed")
    eps = Fraction(1, 10**13)
    cases = []
    for lam0 in (eps, -eps, Fraction(0)):
        rows = with_eigenvalues(
            [lam0, Fraction(1), Fraction(2), Fraction(5)], [r[:4] for r in SKEW[:4]]
        )
        cases.append(rows)
    cases.append([[1, 1], [1, 1]])
    cases.append([[0, 0], [0, 0]])
    cases.append([[0, 1], [1, 0]])
    cases.append([[4, 2, 0], [2, 1, 0], [0, 0, 0]])
    cases.append([[4, 2, 0], [2, 1, 0], [0, 0, -1]])
    cases.append([[0, 0, 0], [0, 2, 1], [0, 1, 0]])
    for rows in cases:
        res = {}
        for be in ("python", "flint"):
            with nb.use_backend(be):
                M = ExactMatrix.from_rows(rows)
                res[be] = (
                    decide(M, ">=", 0, mode="exact").status,
                    decide(M, "<=", 0, mode="exact").status,
                    decide(M, ">", eps / 4, mode="exact").status,
                )
        assert res["python"] == res["flint"], rows


def test_exact_ldl_zero_pivot_rule():
    with nb.use_backend("python"):
        for rows, psd in [
            ([[0, 1], [1, 0]], False),
            ([[0, 0], [0, 1]], True),
            ([[1, 1, 1], [1, 1, 1], [1, 1, 1]], True),
            ([[1, 1, 0], [1, 1, 1], [0, 1, 1]], False),
            ([[2, -1, 0], [-1, 2, -1], [0, -1, 2]], True),
        ]:
            M = ExactMatrix.from_rows(rows)
            N, d = M.numer_denom()
            assert XP._psd_ldl(XP._IntSym(len(rows), N, d))[0] is psd
            if nb.flint_available():
                assert XP._psd_charpoly(XP._IntSym(len(rows), N, d))[0] is psd


def test_asymmetric_refuted(backend):
    M = ExactMatrix.from_rows([[1, "1/3"], ["0.3333", 1]])
    d = decide(M, ">=", 0)
    assert d.status == "refuted" and d.method == "exact-symmetry"
    assert "not symmetric" in d.detail
    d = decide(M, ">=", 0, mode="fast")
    assert d.status == "refuted"


def test_float_pair_symmetry_rules():
    A = spd(5, 1)
    E = np.full_like(A, 1e-15)
    assert decide((A, E), ">", "1/10").status == "unknown"  # symmetry not established
    assert decide((A, E), ">", "1/10", symmetric=True).proved
    B = A.copy()
    B[0, 1] += 1e-3
    d = decide((B, E), ">", "1/10")
    assert d.status == "refuted" and "not symmetric" in d.detail
    with pytest.raises(InputValueError):
        decide((A, E), ">", 1, mode="exact")
    with pytest.raises(InputValueError):
        decide((A, -E), ">", 1)


def test_fast_error_bound_is_used():
    A = np.eye(3)
    # value says lambda_min = 1, but the exact matrix may be anything within 2 of it
    E = np.full((3, 3), 2.0)
    d = decide((A, E), ">", "1/10", symmetric=True)
    assert d.status != "proved"
    d = decide((A, np.full((3, 3), 1e-3)), ">", "1/2", symmetric=True)
    assert d.proved and d.certified_margin <= 1 - Fraction(3, 1000) + Fraction(1, 10**9)


def test_fast_mode_size_500():
    A = spd(500, 11)
    d = decide((-A, np.zeros_like(A)), "<", "1/2", mode="fast", symmetric=True)
    assert d.proved and d.method == "rump-isspd"
    # lambda_min(A) >= 1 by construction and <= min_i A_ii
    assert 0.5 <= float(d.certified_margin) <= float(np.min(np.diagonal(A)))
    assert float(d.certified_margin) >= 0.5
    d2 = decide(
        (-A, np.zeros_like(A)), "<", "1/2", mode="fast", symmetric=True, improve_margin=False
    )
    assert d2.proved and d2.certified_margin >= Fraction(1, 2)


def test_auto_mode_dispatch():
    F = ExactMatrix.from_floats(-spd(40, 2))
    assert decide(F, "<", "1/2", mode="auto", exact_limit=10).method == "rump-isspd"
    assert decide(F, "<", "1/2", mode="auto").method == "exact-residual-cholesky"
    assert decide(F, "<", "1/2", mode="exact", exact_limit=10).status == "unknown"


def test_badly_scaled(backend):
    A = np.diag([1e-8, 1.0, 1e8])
    A[0, 1] = A[1, 0] = 1e-9
    lam = float(np.linalg.eigvalsh(A)[0])
    for mode in ("exact", "fast"):
        d = decide(ExactMatrix.from_floats(A), ">", "1e-9", mode=mode)
        assert d.proved, (mode, d)
        assert float(d.certified_margin) <= lam


def test_fp_selftest_gate(monkeypatch):
    assert DC.fp_environment_ok(refresh=True)[0]
    monkeypatch.setattr(DC, "_FP_STATE", (False, "simulated flush-to-zero"))
    d = decide((np.eye(2), np.zeros((2, 2))), ">", "1/2", symmetric=True)
    assert d.status == "unknown" and "self-test" in d.detail
    assert decide(ExactMatrix.from_rows([[1, 0], [0, 1]]), ">", "1/2", mode="exact").proved


def test_size_and_time_guards(backend):
    A = spd(12, 2)
    F = ExactMatrix.from_floats(A)
    d = decide(F, ">", "1/10", mode="exact", exact_limit=5)
    assert d.status == "unknown" and "gave up" in d.detail and d.certified_margin is None
    S = ExactMatrix.from_rows([[1, 1, 0], [1, 1, 0], [0, 0, 2]])
    d = decide(S, ">=", 0, mode="exact", fallback_limit=2)
    assert d.status == "within_tolerance"
    assert d.certified_margin < 0
    d = decide(S, ">=", 0, mode="exact", time_budget=0.0)
    assert d.status == "within_tolerance"
    d = decide(S, ">", "1/10", mode="exact", time_budget=0.0)
    assert d.status in ("refuted", "unknown")


@pytest.mark.parametrize(
    "sense, margin",
    [("<", 0), (">", "-1"), ("<=", "1/2"), (">=", 1), ("==", 0), ("<", "nan"), ("<", True)],
)
def test_bad_claims(sense, margin):
    with pytest.raises(CertificateFormatError):
        decide(ExactMatrix.from_rows([[1]]), sense, margin)


def test_bad_shapes():
    with pytest.raises(CertificateFormatError):
        decide(ExactMatrix.from_rows([[1, 2]]), ">=", 0)
    with pytest.raises(CertificateFormatError):
        decide(ExactMatrix.zeros(0, 0), ">=", 0)
    with pytest.raises(InputValueError):
        decide(ExactMatrix.from_rows([[1]]), ">=", 0, mode="slow")


def test_decision_to_dict():
    d = decide(ExactMatrix.from_rows([[2]]), ">", 1)
    out = d.to_dict()
    assert out["status"] == "proved" and parse_number(out["certified_margin"]) == d.certified_margin
    assert out["claimed_margin"] == "1"


# ---------------------------------------------------------------- decimal_floor


@given(st.fractions(max_denominator=10**40).filter(lambda q: q != 0))
def test_decimal_floor_never_exceeds(q):
    s = decimal_floor(q)
    v = parse_number(s)
    assert v <= q
    assert abs(q - v) <= abs(q) * Fraction(1, 10**5)


def test_decimal_floor_examples():
    assert decimal_floor(Fraction(0)) == "0"
    assert decimal_floor(Fraction(1)) == "1e0"
    assert decimal_floor(Fraction(-1, 3)) == "-3.33334e-1"
    assert decimal_floor(Fraction(2, 3)) == "6.66666e-1"
    assert decimal_floor(Fraction(-(10**6))) == "-1e6"


# ---------------------------------------------------------------- norm bounds


def test_norm_bound(backend):
    M = ExactMatrix.from_rows([[3, 4]])
    d = decide_norm_bound(M, 5)
    assert d.proved and d.certified_margin == 0
    assert decide_norm_bound(M, "4.9999999").status == "refuted"
    R = ExactMatrix.from_rows([["1e-10", "-2e-10"], ["0", "1e-11"]])
    d = decide_norm_bound(R, "1e-9")
    assert d.proved and d.certified_margin > 0
    check_margin(d)
    d = decide_norm_bound(R, "1e-9", mode="fast")
    assert d.proved
    assert decide_norm_bound(R, "1e-10", mode="fast").status == "refuted"
    V = np.array([[1.0, 0.0]])
    assert decide_norm_bound((V, np.array([[0.5, 0.0]])), "1.2").status == "unknown"
    assert decide_norm_bound((V, np.array([[0.1, 0.0]])), "1.2").proved
    assert decide_norm_bound((V, np.array([[0.1, 0.0]])), "0.8").status == "refuted"
    with pytest.raises(CertificateFormatError):
        decide_norm_bound(M, "-1")


# ---------------------------------------------------------------- constraints


def test_decide_constraint_lyapunov(backend):
    rng = np.random.default_rng(4)
    n = 8
    A = np.round(rng.standard_normal((n, n)) / 3 - 2 * np.eye(n), 3)
    P = sla.solve_continuous_lyapunov(A.T, -np.eye(n))
    P = (P + P.T) / 2
    env = {
        "A": ExactMatrix.from_rows([[f"{x:.3f}" for x in r] for r in A.tolist()]),
        "P": ExactMatrix.from_floats(P),
    }
    tree = X.add(X.matmul(X.T(X.mat("A")), X.mat("P")), X.matmul(X.mat("P"), X.mat("A")))
    for mode in ("exact", "fast"):
        d = D.decide_constraint(tree, env, "<", "1/2", mode=mode)
        assert d.proved, (mode, d)
    assert D.decide_constraint(tree, env, "<", "2").status == "refuted"
    pos = X.matmul(X.mat("P"), X.mat("A"))  # not symmetric
    assert D.decide_constraint(pos, env, "<", "1/2", mode="fast").status != "proved"
    res = X.sub(tree, X.neg(X.eye(n)))
    d = D.decide_norm_constraint(res, env, "1e-9")
    assert d.proved


# ---------------------------------------------------------------- soundness properties


@st.composite
def near_boundary(draw):
    n = draw(st.integers(2, 5))
    S = [[draw(st.integers(-3, 3)) for _ in range(n)] for _ in range(n)]
    k = draw(st.sampled_from([0, 6, 10, 13, 15, 18]))
    sgn = draw(st.sampled_from([-1, 0, 1]))
    lam0 = Fraction(sgn, 10**k) if k else Fraction(sgn)
    rest = [Fraction(draw(st.integers(1, 40)), draw(st.integers(1, 7))) for _ in range(n - 1)]
    lams = [lam0] + rest
    return with_eigenvalues(lams, S), min(lams)


@pytest.mark.parametrize("be", BACKENDS)
@given(
    case=near_boundary(),
    sense=st.sampled_from([">", ">=", "<", "<="]),
    mexp=st.sampled_from([6, 13, 16, 19]),
)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_decisions_agree_with_exact_eigenvalues(be, case, sense, mexp):
    rows, lmin = case
    with nb.use_backend(be):
        H = ExactMatrix.from_rows(rows)
        F = -H if sense in ("<", "<=") else H
        m = Fraction(1, 10**mexp) if sense in ("<", ">") else Fraction(0)
        truth = lmin >= m
        for mode in ("exact", "fast"):
            d = decide(F, sense, m, mode=mode)
            if d.status == "proved":
                assert truth, (mode, d)
            if d.status == "refuted":
                assert not truth, (mode, d)
            check_margin(d, lmin)
        assert decide(F, sense, m, mode="exact").status in ("proved", "refuted")


@st.composite
def random_symmetric_near_singular(draw):
    n = draw(st.integers(2, 4))
    vals = [
        [Fraction(draw(st.integers(-50, 50)), draw(st.integers(1, 10))) for _ in range(n)]
        for _ in range(n)
    ]
    A = [[vals[i][j] + vals[j][i] for j in range(n)] for i in range(n)]
    lam = float(np.linalg.eigvalsh(np.array(A, dtype=float))[0])
    shift = Fraction(lam) + Fraction(draw(st.integers(-5, 5)), 10 ** draw(st.integers(8, 17)))
    return [[A[i][j] - (shift if i == j else 0) for j in range(n)] for i in range(n)]


@given(rows=random_symmetric_near_singular())
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_proved_implies_true_high_precision(rows):
    mpmath.mp.dps = 80
    ev = mpmath.eigsy(
        mpmath.matrix([[mpmath.mpf(x.numerator) / x.denominator for x in r] for r in rows]),
        eigvals_only=True,
    )
    lmin = min(ev)
    M = ExactMatrix.from_rows(rows)
    for mode in ("exact", "fast"):
        d = decide(M, ">=", 0, mode=mode)
        if d.status == "proved":
            assert lmin > -(mpmath.mpf(10) ** -60)
        if d.status == "refuted":
            assert lmin < mpmath.mpf(10) ** -60
        if d.certified_margin is not None:
            assert (
                mpmath.mpf(d.certified_margin.numerator) / d.certified_margin.denominator
                <= lmin + mpmath.mpf(10) ** -60
            )
        if mode == "exact":
            exact_status = d.status
        elif d.status == "proved":
            assert exact_status == "proved"


@given(
    n=st.integers(2, 30),
    seed=st.integers(0, 10**6),
    delta=st.sampled_from([-1e-6, -1e-10, -1e-14, 1e-14, 1e-10, 1e-6]),
)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fast_never_proves_what_exact_refutes(n, seed, delta):
    A = spd(n, seed, shift=0.0)
    lam = float(np.linalg.eigvalsh(A)[0])
    G = A - (lam - delta) * np.eye(n)
    G = (G + G.T) / 2
    F = ExactMatrix.from_floats(G)
    ex = decide(F, ">=", 0, mode="exact")
    fa = decide(F, ">=", 0, mode="fast")
    fa2 = decide((G, np.zeros_like(G)), ">=", 0, mode="fast", symmetric=True)
    for d in (fa, fa2):
        if ex.status == "refuted":
            assert d.status != "proved"
        if d.status == "refuted":
            assert ex.status != "proved"
        if d.status == "proved":
            assert ex.status == "proved"
        check_margin(d)


def test_fast_margin_respects_error_bound():
    # every symmetric X with |X - I| <= J/6 entrywise has lambda_min(X) >= 1/2, and
    # X = I - J/6 attains it: no certified margin may exceed 1/2
    V, E = np.eye(3), np.full((3, 3), 1.0 / 6.0)
    for improve in (True, False):
        d = decide((V, E), ">=", 0, symmetric=True, improve_margin=improve)
        assert d.certified_margin is not None
        assert d.certified_margin <= Fraction(1, 2) * (1 + Fraction(1, 10**15))


def test_residual_bound_uses_true_matrix(backend):
    # the float matrix handed to the residual bound is wrong on purpose: the exact
    # residual must expose it (lambda_min of the exact matrix is 1)
    G = ExactMatrix.from_rows([[1, 0], [0, 1]])
    N, d = G.numer_denom()
    Gi = XP._IntSym(2, N, d)
    use_flint = backend == "flint"
    beta = XP._residual_bound(Gi, np.diag([3.0, 3.0]), 2.5, None, use_flint)
    assert beta is not None and beta <= 1
    beta = XP._residual_bound(Gi, np.eye(2), 0.5, None, use_flint)
    assert beta is not None and Fraction(49, 100) <= beta <= Fraction(1, 2)


def test_rump_bound_small_cases():
    W = np.array([[2.0, 0.0], [5.0, 2.0]])  # lower triangle defines [[2, 5], [5, 2]]
    assert R._rump(W, 0.0, Fraction(0)) is None  # indefinite: Cholesky must fail
    W = np.array([[2.0, 0.0], [1.0, 2.0]])  # eigenvalues 1 and 3
    beta, _ = R._rump(W, 0.5, Fraction(0))
    assert Fraction(49, 100) < beta <= Fraction(1, 2)
    beta, _ = R._rump(W, 0.5, Fraction(1, 4))
    assert beta <= Fraction(1, 4)


def test_rump_constant_not_below_the_theorem():
    # Rump (BIT 2006) / Higham Thm 10.3 need at least (n+1)u / (1 - 2(n+1)u)
    for n in (1, 10, 1000, 10**6):
        assert R._kappa(n) >= Fraction(n + 1, 2**53) / (1 - Fraction(2 * (n + 1), 2**53))


@pytest.mark.parametrize("seed", range(12))
def test_fast_vs_exact_tiny_eigenvalue_floats(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 30))
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam0 = float(rng.choice([-1.0, 1.0])) * 10.0 ** rng.uniform(-17, -12)
    G = (Q * np.concatenate([[lam0], rng.uniform(1, 2, n - 1)])) @ Q.T
    G = (G + G.T) / 2
    ex = decide(ExactMatrix.from_floats(G), ">=", 0, mode="exact")
    assert ex.status in ("proved", "refuted")
    fa = decide((G, np.zeros_like(G)), ">=", 0, mode="fast", symmetric=True)
    if fa.status == "proved":
        assert ex.status == "proved"
    if fa.status == "refuted":
        assert ex.status == "refuted"
    if ex.status == "refuted" and fa.certified_margin is not None:
        assert fa.certified_margin < 0


def test_proved_margin_never_below_claim(backend):
    M = ExactMatrix.from_rows([["1e300", "0"], ["0", "1e-300"]])
    d = decide(M, ">", "1e-300")
    assert d.proved and d.certified_margin >= Fraction(1, 10**300)
    d = decide(M, ">", "1e-300", mode="fast")
    assert d.status != "proved" or d.certified_margin >= Fraction(1, 10**300)
    d = decide(-M, "<", "1/3")
    assert d.status == "refuted"
    S = ExactMatrix.from_rows([["1e-400", "0"], ["0", "1"]])
    d = decide(S, ">", "1e-400")
    assert d.proved and d.certified_margin >= Fraction(1, 10**400)


def test_extreme_magnitudes_do_not_crash(backend):
    for rows in (
        [["1e400", "0"], ["0", "1e-400"]],
        [["1e200", "1e200"], ["1e200", "1e200"]],
        [["1e-320", "0"], ["0", "3e-320"]],
        [["0", "0"], ["0", "0"]],
    ):
        M = ExactMatrix.from_rows(rows)
        ex = decide(M, ">=", 0, mode="exact")
        assert ex.proved
        fa = decide(M, ">=", 0, mode="fast")
        assert fa.status in ("proved", "within_tolerance", "unknown")
        check_margin(fa)
