"""Sparse (shift-and-invert Arnoldi) rightmost roots and delay margins vs the dense analysis."""

import numpy as np
import pytest
from scipy.linalg import block_diag

import lmicoop.delay as dl
from lmicoop.delay.spectrum_sparse import (
    exact_delay_margin_sparse,
    rightmost_roots_sparse,
    spectral_abscissa_sparse,
)
from lmicoop.errors import InputValueError


def _hetero3():
    """Three observers (thesis ch. 7 measurement split) on a directed ring, three delays."""
    S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
    mu = 0.06
    P = [np.diag([1.0, 1, 0, 0]), np.diag([0.0, 0, 1, 1]), np.zeros((4, 4))]
    mats = [np.zeros((12, 12)) for _ in range(3)]
    for i in range(3):
        j = (i - 1) % 3
        A = mats[i]
        A[4 * i:4 * i + 4, 4 * j:4 * j + 4] += mu * np.eye(4)
        A[4 * i:4 * i + 4, 4 * i:4 * i + 4] -= mu * np.eye(4)
    mats[0] = mats[0] - mu * block_diag(*P)
    return dl.DelaySystem(np.kron(np.eye(3), S), mats, ratios=[1.0, 0.75, 0.5])


def test_rightmost_roots_agree_with_dense():
    s = _hetero3()
    dense = dl.rightmost_roots(s, 0.6, count=4)
    sparse = rightmost_roots_sparse(s, 0.6, count=4)
    for lam in dense:
        assert np.abs(sparse - lam).min() < 1e-8
    assert spectral_abscissa_sparse(s, 0.6) == pytest.approx(dense[0].real, abs=1e-9)


def test_margin_agrees_with_dense():
    s = _hetero3()
    h_dense = dl.exact_delay_margin(s)
    assert exact_delay_margin_sparse(s) == pytest.approx(h_dense, rel=1e-6)
    assert exact_delay_margin_sparse(s, h_start=0.5 * h_dense) == pytest.approx(h_dense,
                                                                                rel=1e-6)
    with pytest.raises(InputValueError, match="not a stable"):
        exact_delay_margin_sparse(s, h_start=1.5 * h_dense)


def test_a_root_the_arnoldi_shifts_miss_is_caught_by_the_sweep(monkeypatch):
    """The 100-agent ring's failure, reproduced small: when the shift-and-invert scan misses
    the crossing root (here: it is made to see only roots left of the axis), the frequency
    sweep's first crossing still gives the margin; without the cross-check the miss shows."""
    import lmicoop.delay.spectrum_sparse as ss

    s = _hetero3()
    h_dense = dl.exact_delay_margin(s)
    monkeypatch.setattr(ss, "rightmost_roots_sparse",
                        lambda *a, **k: np.array([complex(-1.0, 0.0)]))
    monkeypatch.setattr(ss, "spectral_abscissa_sparse", lambda *a, **k: -1.0)
    assert ss.exact_delay_margin_sparse(s, h_max=2.0, crosscheck=False) == float("inf")
    assert ss.exact_delay_margin_sparse(s, h_max=2.0) == pytest.approx(h_dense, rel=1e-6)
