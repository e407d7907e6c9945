"""Tests of lmicoop.verification.numbers (exact number / matrix codec)."""

from __future__ import annotations

import math
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError
from lmicoop.verification import exact_matrix as xm
from lmicoop.verification import numbers as nb
from lmicoop.verification.exact_matrix import ExactMatrix, decode_matrix, encode_matrix
from lmicoop.verification.numbers import (
    format_float,
    format_fraction,
    fraction_to_float,
    parse_number,
)

finite_floats = st.floats(allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize(
    "s, value",
    [
        ("-1.25", Fraction(-5, 4)),
        ("3", Fraction(3)),
        ("0", Fraction(0)),
        ("-0", Fraction(0)),
        ("007", Fraction(7)),
        ("1e-3", Fraction(1, 1000)),
        ("2.5E+4", Fraction(25000)),
        ("2.5e4", Fraction(25000)),
        ("-7/3", Fraction(-7, 3)),
        ("6/4", Fraction(3, 2)),
        ("0x1.8p+0", Fraction(3, 2)),
        ("0X1P-2", Fraction(1, 4)),
        ("-0x1.999999999999ap-4", Fraction(-0.1)),
        ("0x0.0000000000001p-1022", Fraction(1, 2**1074)),
        ("0x1.00000000000000000001p0", 1 + Fraction(1, 2**80)),
        ("1e400", Fraction(10) ** 400),
        ("1e-400", Fraction(1, 10**400)),
    ],
)
def test_parse_good(s, value):
    assert parse_number(s) == value


@pytest.mark.parametrize(
    "s",
    [
        "nan",
        "NaN",
        "-nan",
        "inf",
        "-inf",
        "Infinity",
        "infinity",
        "1e999999",
        "1e401",
        "1e-401",
        "0x1p1101",
        "0x1p-1101",
        "",
        " ",
        " 1",
        "1 ",
        "\t1",
        "1\n",
        "1/0",
        "-1/0",
        "1/-3",
        "+1/3",
        "0x1p",
        "0x1.8",
        "0x",
        "0x.8p0",
        "0xg",
        "1_0",
        "1_000.5",
        "0x1_0p0",
        "\u0661",
        "\uff11",
        "1.",
        ".5",
        "+1",
        "--1",
        "1e",
        "1e+",
        "e5",
        "0b101",
        "0o7",
        "1/2/3",
        "1.5/2",
        "1/2.0",
        "1,5",
        "1" * 401,
        "1" * 399 + "e5",
        "True",
        "None",
        "0x1.8p+0 ",
        "\u00bd",
        "1e\u0661",
    ],
)
def test_parse_rejects(s):
    with pytest.raises(CertificateFormatError) as exc:
        parse_number(s)
    msg = str(exc.value)
    assert msg.startswith("bad number ")
    assert "\n" not in msg


@pytest.mark.parametrize("obj", [None, 1, 1.5, b"1", ["1"], Fraction(1, 2), True])
def test_parse_rejects_non_strings(obj):
    with pytest.raises(CertificateFormatError, match="expected a string"):
        parse_number(obj)


def test_parse_error_names_string():
    with pytest.raises(CertificateFormatError, match="'1/0'"):
        parse_number("1/0")


@given(finite_floats)
def test_float_round_trip(x):
    s = format_float(x)
    assert parse_number(s) == Fraction(x)
    assert float.fromhex(s) == x


@given(st.fractions(max_denominator=10**30))
def test_fraction_round_trip(q):
    assert parse_number(format_fraction(q)) == q


@given(st.decimals(allow_nan=False, allow_infinity=False, min_value=-(10**300), max_value=10**300))
def test_decimal_strings(d):
    s = str(d)
    if len(s) > nb.MAX_NUMBER_LENGTH or "E" in s and abs(d.as_tuple().exponent) > 400:
        return
    assert parse_number(s) == Fraction(Decimal(s))


@given(st.fractions(max_denominator=10**20, min_value=-(10**20), max_value=10**20))
def test_fraction_to_float_correctly_rounded(q):
    f = fraction_to_float(q)
    assert f == float(q)  # Fraction.__float__ is correctly rounded too
    if f != 0:
        lo, hi = math.nextafter(f, -math.inf), math.nextafter(f, math.inf)
        assert abs(Fraction(f) - q) <= abs(Fraction(lo) - q)
        assert abs(Fraction(f) - q) <= abs(Fraction(hi) - q)


def test_fraction_to_float_overflow():
    assert fraction_to_float(Fraction(10) ** 400) == math.inf
    assert fraction_to_float(-(Fraction(10) ** 400)) == -math.inf
    assert fraction_to_float(Fraction(1, 10**400)) == 0.0


@pytest.mark.parametrize(
    "x", [math.nan, math.inf, -math.inf, np.float64("nan"), True, "1", 2**60 + 1]
)
def test_format_float_rejects(x):
    with pytest.raises(InputValueError):
        format_float(x)


def test_format_float_ints_and_numpy():
    assert format_float(3) == (3.0).hex()
    assert format_float(np.float32(0.5)) == (0.5).hex()
    assert parse_number(format_float(-0.0)) == 0


def test_format_fraction():
    assert format_fraction(Fraction(-7, 3)) == "-7/3"
    assert format_fraction(Fraction(4, 2)) == "2"
    assert format_fraction(5) == "5"
    with pytest.raises(InputValueError):
        format_fraction(0.5)


# ---------------------------------------------------------------- codec


@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=2, max_dims=2, min_side=0, max_side=4),
        elements=finite_floats,
    )
)
@settings(max_examples=50)
def test_encode_decode_float_arrays(a):
    d = encode_matrix(a)
    assert d["shape"] == list(a.shape)
    assert all(isinstance(s, str) for s in d["data"])
    M = decode_matrix(d, "A")
    assert M.shape == a.shape
    assert M.to_fractions() == [[Fraction(x) for x in row] for row in a.tolist()]
    assert np.array_equal(M.to_float(), a)


def test_encode_lists_and_exact():
    d = encode_matrix([[Fraction(1, 3), 2], [0.5, "-1e-3"]])
    assert d == {"shape": [2, 2], "data": ["1/3", "2", (0.5).hex(), "-1e-3"]}
    M = decode_matrix(d, "X")
    assert encode_matrix(M)["data"] == ["1/3", "2", "1/2", "-1/1000"]
    assert encode_matrix(np.array([[1, 2]]))["data"] == ["1", "2"]


@pytest.mark.parametrize("bad", [np.zeros(3), [1.0, 2.0], np.zeros((1, 1, 1))])
def test_encode_rejects_non_2d(bad):
    with pytest.raises(DimensionError):
        encode_matrix(bad)


@pytest.mark.parametrize(
    "d, msg",
    [
        ([1], "expected an object"),
        ({"shape": [1, 1]}, "missing 'data'"),
        ({"shape": [1, 1], "data": ["1"], "x": 1}, "unexpected 'x'"),
        ({"shape": [1], "data": ["1"]}, "shape must be a list of two integers"),
        ({"shape": [1, 1, 1], "data": ["1"]}, "shape must be"),
        ({"shape": [1.0, 1], "data": ["1"]}, "shape must be"),
        ({"shape": [True, 1], "data": ["1"]}, "shape must be"),
        ({"shape": "1x1", "data": ["1"]}, "shape must be"),
        ({"shape": [-1, 1], "data": []}, "negative shape"),
        ({"shape": [5001, 1], "data": []}, "exceeds the limits"),
        ({"shape": [3000, 3000], "data": []}, "exceeds the limits"),
        ({"shape": [1, 1], "data": "1"}, "data must be a list"),
        ({"shape": [4, 4], "data": ["1"] * 15}, "expected 16 entries for shape [4, 4], got 15"),
        ({"shape": [1, 2], "data": ["1", 2]}, "entry 1"),
        ({"shape": [2, 1], "data": ["1", "nan"]}, "entry 1 (row 1)"),
    ],
)
def test_decode_errors(d, msg):
    with pytest.raises(CertificateFormatError) as exc:
        decode_matrix(d, "P")
    text = str(exc.value)
    assert text.startswith("matrix 'P':")
    assert msg in text


def test_decode_message_exact():
    with pytest.raises(CertificateFormatError) as exc:
        decode_matrix({"shape": [4, 4], "data": ["0"] * 15}, "P")
    assert str(exc.value) == "matrix 'P': expected 16 entries for shape [4, 4], got 15"


def test_decode_empty():
    M = decode_matrix({"shape": [0, 3], "data": []}, "E")
    assert M.shape == (0, 3)
    assert M.to_float().shape == (0, 3)


# ---------------------------------------------------------------- ExactMatrix


def _rand_frac_rows(rng, r, c):
    return [
        [Fraction(int(rng.integers(-20, 21)), int(rng.integers(1, 9))) for _ in range(c)]
        for _ in range(r)
    ]


def _mul(A, B):
    return [[sum((a * b for a, b in zip(row, col)), Fraction(0)) for col in zip(*B)] for row in A]


def test_exact_ops(backend):
    rng = np.random.default_rng(3)
    a = _rand_frac_rows(rng, 2, 3)
    b = _rand_frac_rows(rng, 3, 2)
    A, B = ExactMatrix.from_rows(a), ExactMatrix.from_rows(b)
    assert A.backend == backend
    assert (A @ B).to_fractions() == _mul(a, b)
    assert (A + A).to_fractions() == [[2 * x for x in r] for r in a]
    assert (A - A) == ExactMatrix.zeros(2, 3)
    assert (-A).to_fractions() == [[-x for x in r] for r in a]
    assert A.scale("-7/3").to_fractions() == [[Fraction(-7, 3) * x for x in r] for r in a]
    assert (A * 2) == A + A
    assert A.T.to_fractions() == [list(r) for r in zip(*a)]
    assert A.T.T == A
    K = A.kron(B)
    assert K.shape == (6, 6)
    assert K.entry(1 * 3 + 2, 2 * 2 + 1) == a[1][2] * b[2][1]
    I3 = ExactMatrix.identity(3)
    assert A @ I3 == A
    assert (A @ B).shape == (2, 2)
    S = A @ A.T
    assert S.is_symmetric() and not (A @ B + ExactMatrix.from_rows([[0, 1], [0, 0]])).is_symmetric()
    assert not A.is_symmetric()
    blk = xm.block([[A, ExactMatrix.zeros(2, 2)], [ExactMatrix.zeros(3, 3), B]])
    assert blk.shape == (5, 5)
    assert blk == xm.blkdiag([A, B])
    N, d = A.numer_denom()
    assert [Fraction(x, d) for x in N] == [x for r in a for x in r]
    f = A.to_float()
    assert np.array_equal(f, np.array([[float(x) for x in r] for r in a]))
    with pytest.raises(DimensionError):
        A + B
    with pytest.raises(DimensionError):
        A @ A


def test_exact_empty_and_degenerate(backend):
    Z = ExactMatrix.zeros(0, 3)
    Y = ExactMatrix.zeros(3, 2)
    assert (Z @ Y).shape == (0, 2)
    assert (Y.T @ ExactMatrix.zeros(3, 0)).shape == (2, 0)
    assert (ExactMatrix.zeros(2, 0) @ ExactMatrix.zeros(0, 2)) == ExactMatrix.zeros(2, 2)


def test_immutable(backend):
    A = ExactMatrix.from_rows([[1]])
    with pytest.raises(AttributeError):
        A._q = None
    with pytest.raises(AttributeError):
        A.foo = 1
    f = A.to_float()
    f[0, 0] = 5.0
    assert A.to_float()[0, 0] == 1.0


def test_from_floats_lazy(backend):
    a = np.array([[0.1, -2.5e-300], [1e300, 3.0]])
    M = ExactMatrix.from_floats(a)
    assert M.is_float_exact
    assert M.to_fractions() == [[Fraction(x) for x in r] for r in a.tolist()]
    assert (M - M) == ExactMatrix.zeros(2, 2)
    with pytest.raises(InputValueError):
        ExactMatrix.from_floats(np.array([[np.nan]]))
    with pytest.raises(DimensionError):
        ExactMatrix.from_floats(np.zeros(3))


def test_to_float_rounding_and_overflow(backend):
    M = ExactMatrix.from_rows([["1/3", "1e400", "-1e400", "1e-400", "0x1p-1074"]])
    f = M.to_float()
    assert f[0, 0] == 1 / 3
    assert f[0, 1] == math.inf and f[0, 2] == -math.inf
    assert f[0, 3] == 0.0 and f[0, 4] == 5e-324
    assert not M.is_float_exact


def test_backends_agree():
    if not nb.flint_available():
        pytest.skip("python-flint not installed")
    rng = np.random.default_rng(7)
    a, b = _rand_frac_rows(rng, 3, 3), _rand_frac_rows(rng, 3, 3)
    out = {}
    for be in ("python", "flint"):
        with nb.use_backend(be):
            A, B = ExactMatrix.from_rows(a), ExactMatrix.from_rows(b)
            out[be] = ((A @ B - B.scale("1/7")).kron(A) + ExactMatrix.identity(9)).to_fractions()
    assert out["python"] == out["flint"]
    with nb.use_backend("python"):
        P = ExactMatrix.from_rows(a)
    with nb.use_backend("flint"):
        F = ExactMatrix.from_rows(a)
    assert P == F
    assert (P + F).backend == "python" and (F + P).backend == "flint"


def test_set_backend_errors():
    with pytest.raises(InputValueError):
        nb.set_backend("numpy")
