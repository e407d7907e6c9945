"""Tests of lmicoop.verification.expr (constraint expression trees)."""

from __future__ import annotations

import inspect
import re
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lmicoop.errors import CertificateFormatError
from lmicoop.verification import expr as X
from lmicoop.verification import expr_float as XF
from lmicoop.verification import expr_symmetry as XS
from lmicoop.verification import numbers as nb
from lmicoop.verification.exact_matrix import ExactMatrix
from lmicoop.verification.numbers import parse_number

BACKENDS = ["python"] + (["flint"] if nb.flint_available() else [])
SHAPES = {"A": (2, 2), "B": (2, 3), "P": (2, 2), "c": (3, 1)}


def ctx_err(tree, shapes=SHAPES):
    with pytest.raises(CertificateFormatError) as exc:
        X.infer_shape(tree, shapes, context="constraint 'lyap'")
    return str(exc.value)


def test_shapes_ok():
    t = X.add(X.matmul(X.T(X.mat("A")), X.mat("P")), X.matmul(X.mat("P"), X.mat("A")))
    assert X.infer_shape(t, SHAPES) == (2, 2)
    assert X.infer_shape(X.matmul(X.mat("B"), X.mat("c")), SHAPES) == (2, 1)
    assert X.infer_shape(X.kron(X.mat("B"), X.mat("c")), SHAPES) == (6, 3)
    assert X.infer_shape(X.blkdiag(X.mat("A"), X.mat("B")), SHAPES) == (4, 5)
    blk = X.block([[X.mat("A"), X.mat("B")], [X.T(X.mat("B")), X.eye(3)]])
    assert X.infer_shape(blk, SHAPES) == (5, 5)
    assert X.infer_shape(X.sym(X.mat("A")), SHAPES) == (2, 2)
    assert X.infer_shape(X.scale("-1e-3", X.zeros(0, 4)), SHAPES) == (0, 4)
    assert X.infer_shape(X.sub(X.eye(2), X.neg(X.mat("A"))), SHAPES) == (2, 2)


def test_error_message_path():
    t = X.add(X.mat("A"), X.neg(X.mat("Q")))
    assert ctx_err(t) == "constraint 'lyap': node args[1].arg: unknown matrix 'Q'"
    t = X.block([[X.mat("A"), X.mat("B")], [X.mat("B"), X.eye(3)]])
    msg = ctx_err(t)
    assert "node (root)" in msg and "rows[1][0] has width 3" in msg


@pytest.mark.parametrize(
    "tree, msg",
    [
        ({"op": "inv", "arg": {"op": "eye", "n": 1}}, "unknown op 'inv'"),
        ({"op": None}, "unknown op None"),
        ({"name": "A"}, "unknown op None"),
        ("A", "expected an object, got str"),
        (["mat", "A"], "expected an object, got list"),
        ({"op": "mat", "name": "A", "extra": 1}, "unexpected 'extra'"),
        ({"op": "mat"}, "missing 'name'"),
        ({"op": "mat", "name": 3}, "'name' must be a string"),
        ({"op": "eye", "n": -1}, "out of range"),
        ({"op": "eye", "n": True}, "must be an integer"),
        ({"op": "eye", "n": 2.0}, "must be an integer"),
        ({"op": "zeros", "rows": 1, "cols": "2"}, "must be an integer"),
        ({"op": "sub", "args": [X.mat("A")]}, "exactly 2 args, got 1"),
        ({"op": "sub", "args": [X.mat("A")] * 3}, "exactly 2 args, got 3"),
        ({"op": "add", "args": []}, "at least 1 args"),
        ({"op": "add", "args": X.mat("A")}, "'args' must be a list"),
        ({"op": "matmul", "args": [X.mat("A")]}, "at least 2 args"),
        ({"op": "kron", "args": [X.mat("A")]}, "exactly 2 args"),
        ({"op": "blkdiag", "args": []}, "at least 1 args"),
        (X.add(X.mat("A"), X.mat("B")), "args[1] has shape (2, 3)"),
        (X.matmul(X.mat("B"), X.mat("A")), "inner dimensions disagree at args[1]"),
        (X.sym(X.mat("B")), "'sym' needs a square argument"),
        ({"op": "scale", "factor": 2, "arg": X.mat("A")}, "'factor' must be a number string"),
        ({"op": "scale", "factor": "nan", "arg": X.mat("A")}, "bad number 'nan'"),
        ({"op": "block", "rows": []}, "non-empty list of lists"),
        ({"op": "block", "rows": [[]]}, "rows[0] must be a non-empty list"),
        ({"op": "block", "rows": [[X.mat("A")], [X.mat("A"), X.mat("A")]]}, "rows[1] has 2 blocks"),
        (X.block([[X.mat("A"), X.mat("c")]]), "rows[0][1] has height 3"),
        (X.kron(X.eye(20000), X.eye(2)), "exceeds the size limits"),
    ],
)
def test_structural_errors(tree, msg):
    text = ctx_err(tree)
    assert text.startswith("constraint 'lyap': node ")
    assert msg in text


def test_depth_and_node_limits():
    t = X.mat("A")
    for _ in range(X.MAX_DEPTH + 1):
        t = X.neg(t)
    assert "deeper than 64" in ctx_err(t)
    t = X.mat("A")
    for _ in range(X.MAX_DEPTH):
        t = X.neg(t)
    X.infer_shape(t, SHAPES)
    wide = X.add(*([X.mat("A")] * (X.MAX_NODES + 1)))
    assert "more than 10000 nodes" in ctx_err(wide)


def test_no_eval_in_source():
    src = inspect.getsource(X)
    assert re.search(r"(?<![\w.])eval\s*\(", src) is None
    assert "exec(" not in src


def test_helpers():
    assert X.scale(Fraction(1, 3), X.mat("A"))["factor"] == "1/3"
    assert X.scale(2, X.mat("A"))["factor"] == "2"
    assert parse_number(X.scale(0.1, X.mat("A"))["factor"]) == Fraction(0.1)
    assert X.scale("1e-3", X.mat("A"))["factor"] == "1e-3"
    with pytest.raises(CertificateFormatError):
        X.scale("bad", X.mat("A"))
    assert X.block([(X.eye(1),)]) == {"op": "block", "rows": [[{"op": "eye", "n": 1}]]}


def _env(backend_rows):
    return {k: ExactMatrix.from_rows(v) for k, v in backend_rows.items()}


def test_eval_exact_small(backend):
    env = _env(
        {
            "A": [[1, 2], [3, 4]],
            "B": [["1/2", 0, 1], [0, "-1", "1e-3"]],
            "P": [[2, 1], [1, 2]],
            "c": [[1], [2], [3]],
        }
    )
    t = X.add(X.matmul(X.T(X.mat("A")), X.mat("P")), X.matmul(X.mat("P"), X.mat("A")))
    F = X.eval_exact(t, env)
    A = np.array([[1, 2], [3, 4]])
    P = np.array([[2, 1], [1, 2]])
    assert F.to_fractions() == [[Fraction(int(x)) for x in r] for r in (A.T @ P + P @ A)]
    blk = X.eval_exact(X.block([[X.mat("A"), X.mat("B")], [X.T(X.mat("B")), X.eye(3)]]), env)
    assert blk.shape == (5, 5) and blk.entry(3, 1) == Fraction(-1) and blk.entry(4, 4) == 1
    k = X.eval_exact(X.kron(X.mat("c"), X.scale("1/2", X.mat("A"))), env)
    assert k.entry(5, 1) == Fraction(3 * 4, 2)
    s = X.eval_exact(X.sym(X.mat("A")), env)
    assert s.to_fractions() == [[2, 5], [5, 8]]
    bd = X.eval_exact(X.blkdiag(X.mat("c"), X.eye(1)), env)
    assert bd.shape == (4, 2) and bd.entry(3, 1) == 1 and bd.entry(0, 1) == 0
    assert X.eval_exact(X.sub(X.mat("A"), X.mat("A")), env) == ExactMatrix.zeros(2, 2)


# ---------------------------------------------------------------- random trees

ENTRY = st.one_of(
    st.fractions(min_value=-100, max_value=100, max_denominator=50),
    st.sampled_from(
        [
            "1e-310",
            "-3e-320",
            "1/3",
            "-7/3",
            "1e200",
            "0x1.fffffffffffffp+1023",
            "0.1",
            "123456789.123456789",
            "0",
            "1e-30",
            "-2.5E+4",
        ]
    ),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
).map(lambda x: parse_number(x) if isinstance(x, str) else Fraction(x))

FACTORS = st.sampled_from(["-7/3", "1e-3", "0x1.8p+0", "3", "-0.1", "1/3", "1e150", "1e-200"])


@st.composite
def tree_of_shape(draw, shape, names, depth):
    r, c = shape
    leaf_ops = ["mat", "zeros"] + (["eye"] if r == c else [])
    ops = (
        leaf_ops
        if depth <= 0
        else leaf_ops
        + ["add", "sub", "neg", "scale", "T", "matmul", "kron", "blkdiag", "block"]
        + (["sym"] if r == c else [])
    )
    op = draw(st.sampled_from(ops))
    sub = lambda s: tree_of_shape(s, names, depth - 1)  # noqa: E731
    if op == "mat":
        return X.mat(names[(r, c)])
    if op == "zeros":
        return X.zeros(r, c)
    if op == "eye":
        return X.eye(r)
    if op == "add":
        k = draw(st.integers(1, 3))
        return X.add(*[draw(sub((r, c))) for _ in range(k)])
    if op == "sub":
        return X.sub(draw(sub((r, c))), draw(sub((r, c))))
    if op == "neg":
        return X.neg(draw(sub((r, c))))
    if op == "scale":
        return X.scale(draw(FACTORS), draw(sub((r, c))))
    if op == "T":
        return X.T(draw(sub((c, r))))
    if op == "sym":
        return X.sym(draw(sub((r, r))))
    if op == "matmul":
        k = draw(st.integers(1, 3))
        return X.matmul(draw(sub((r, k))), draw(sub((k, c))))
    if op == "kron":
        if r % 2 == 0 and c % 2 == 0:
            return X.kron(draw(sub((r // 2, c // 2))), draw(sub((2, 2))))
        return X.kron(draw(sub((r, c))), draw(sub((1, 1))))
    if op == "blkdiag" and r >= 2 and c >= 2:
        return X.blkdiag(draw(sub((1, 1))), draw(sub((r - 1, c - 1))))
    if op == "block" and r >= 2:
        r1 = draw(st.integers(1, r - 1))
        return X.block([[draw(sub((r1, c)))], [draw(sub((r - r1, c)))]])
    return X.mat(names[(r, c)])


SIZES = [(a, b) for a in range(1, 4) for b in range(1, 4)]
NAMES = {s: f"M{s[0]}{s[1]}" for s in SIZES}


@st.composite
def env_and_tree(draw):
    env = {}
    for (r, c), name in NAMES.items():
        if draw(st.booleans()):
            rows = [[draw(ENTRY) for _ in range(c)] for _ in range(r)]
            env[name] = ExactMatrix.from_rows(rows)
        else:
            seed = draw(st.integers(0, 2**32 - 1))
            scale = 10.0 ** draw(st.sampled_from([-300, -150, -3, 0, 0, 0, 5, 150]))
            vals = np.random.default_rng(seed).standard_normal((r, c)) * scale
            env[name] = ExactMatrix.from_floats(vals)
    shape = draw(st.sampled_from(SIZES))
    tree = draw(tree_of_shape(shape, NAMES, draw(st.integers(0, 4))))
    return env, tree


@pytest.mark.parametrize("be", BACKENDS)
@given(data=env_and_tree())
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_float_enclosure_contains_exact(be, data):
    env, tree = data
    with nb.use_backend(be):
        exact = X.eval_exact(tree, env)
    V, E = XF.eval_float(tree, env)
    assert V.shape == E.shape == exact.shape
    assert not np.any(E < 0) and not np.any(np.isnan(E))
    for (i, j), x in np.ndenumerate(V):
        e = E[i, j]
        if not np.isfinite(e):
            continue
        assert np.isfinite(x)
        assert abs(Fraction(float(x)) - exact.entry(i, j)) <= Fraction(float(e))


def test_float_enclosure_cancellation(backend):
    third = ExactMatrix.from_rows([["1/3", "1e-320"], ["2/3", "0.1"]])
    env = {"T": third}
    t = X.sub(X.matmul(X.scale("3", X.mat("T")), X.eye(2)), X.scale("3", X.mat("T")))
    V, E = XF.eval_float(t, env)
    exact = X.eval_exact(t, env)
    assert exact == ExactMatrix.zeros(2, 2)
    assert np.all(np.abs(V) <= E)


def test_float_matmul_rounding_is_bounded():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 10, 50):
        a, b = rng.standard_normal((4, n)), rng.standard_normal((n, 3))
        env = {"a": ExactMatrix.from_floats(a), "b": ExactMatrix.from_floats(b)}
        t = X.matmul(X.mat("a"), X.mat("b"))
        V, E = XF.eval_float(t, env)
        exact = X.eval_exact(t, env)
        for (i, j), x in np.ndenumerate(V):
            assert abs(Fraction(float(x)) - exact.entry(i, j)) <= Fraction(float(E[i, j]))
        # the bound is not absurdly pessimistic
        assert np.all(E <= 4 * (n + 10) * 2.0**-53 * (np.abs(a) @ np.abs(b)) + 1e-300)


def test_float_exact_leaves_have_zero_error():
    env = {"P": ExactMatrix.from_floats(np.array([[1.5, 0.25], [0.25, 2.0]]))}
    V, E = XF.eval_float(X.neg(X.T(X.mat("P"))), env)
    assert not E.any()
    V, E = XF.eval_float(X.matmul(X.mat("P"), X.mat("P")), env)
    assert np.all(E > 0)


def test_overflow_gives_infinite_bound():
    env = {"H": ExactMatrix.from_rows([["1e300"]])}
    V, E = XF.eval_float(X.matmul(X.mat("H"), X.mat("H")), env)
    assert np.isinf(E[0, 0])


# ---------------------------------------------------------------- structural symmetry


def test_structurally_symmetric_cases(backend):
    env = _env(
        {
            "A": [[1, 2], [3, 4]],
            "P": [[2, 1], [1, 2]],
            "B": [[1, 2, 3], [4, 5, 6]],
            "S3": [[1, 0, 2], [0, 1, 0], [2, 0, 5]],
        }
    )
    A, P, B, S3 = (X.mat(n) for n in ("A", "P", "B", "S3"))
    yes = [
        X.add(X.matmul(X.T(A), P), X.matmul(P, A)),
        X.sym(X.matmul(P, A)),
        X.matmul(X.T(B), P, B),
        X.matmul(B, X.T(B)),
        X.block([[P, B], [X.T(B), S3]]),
        X.blkdiag(P, S3),
        X.kron(P, S3),
        X.sub(X.scale("2", P), X.eye(2)),
        X.neg(X.T(P)),
        X.zeros(3, 3),
        {"op": "select", "arg": S3, "rows": [0, 2], "cols": [0, 2]},  # principal submatrix
    ]
    no = [
        A,
        {"op": "select", "arg": S3, "rows": [0, 2], "cols": [2, 0]},
        X.add(X.matmul(X.T(A), P), X.matmul(A, P)),
        X.matmul(A, P, A),
        X.block([[P, B], [X.zeros(3, 2), S3]]),
        X.matmul(X.T(B), A, B),
    ]
    for t in yes:
        assert XS.structurally_symmetric(t, env), t
        assert X.eval_exact(t, env).is_symmetric()
    for t in no:
        assert not XS.structurally_symmetric(t, env), t


@given(env_and_tree())
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_structural_symmetry_is_sound(data):
    env, tree = data
    shapes = {k: v.shape for k, v in env.items()}
    r, c = X.infer_shape(tree, shapes)
    candidates = [
        tree,
        X.sym(tree) if r == c else tree,
        X.matmul(X.T(tree), tree),
        X.add(tree, X.T(tree)) if r == c else tree,
    ]
    for t in candidates:
        if XS.structurally_symmetric(t, env):
            assert X.eval_exact(t, env).is_symmetric()
