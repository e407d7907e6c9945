"""Exact decoupling of identical-agent delay networks (issue 13, item 1).

The blocks are certified separately, the certificate proves the *network's* LMI: every
tampered matrix (network data, the transformation W, a block matrix, h) makes it fail.
"""

import copy

import numpy as np
import pytest

import lmicoop.delay as dl
from lmicoop.certificate import canonical_hash
from lmicoop.delay.decouple import (
    KIND,
    agent_decoupling,
    certify_max_delay_decoupled,
    decoupled_delay_margin,
)
from lmicoop.errors import AssumptionError, DimensionError
from lmicoop.scale.certificate import StructuredCertificate
from lmicoop.verification.numbers import parse_number

S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
GC = np.outer([1.0, 0.5, 1.0, 0.5], [1.0, 0.0, 1.0, 0.0])


def ring_laplacian(N):
    """Directed ring (agent i hears i-1) plus the chord i - N//2 for N > 3."""
    A = np.zeros((N, N))
    for i in range(N):
        A[i, (i - 1) % N] = 1.0
        if N > 3:
            A[i, (i - N // 2) % N] = 1.0
    return np.diag(A.sum(1)) - A


def identical_network(N, mu=0.5, gcs=None):
    """Observer error (7.4) of identical agents, common delay: A1 = -mu(L(x)I + blkdiag GC)."""
    gcs = [GC] * N if gcs is None else gcs
    from scipy.linalg import block_diag

    A1 = -mu * (np.kron(ring_laplacian(N), np.eye(4)) + block_diag(*gcs))
    return dl.DelaySystem(np.kron(np.eye(N), S), [A1], name=f"identical ring N={N}")


@pytest.fixture(scope="module")
def net3():
    return identical_network(3)


@pytest.fixture(scope="module")
def bound3(net3):
    return certify_max_delay_decoupled(net3, 4, method="jensen", rtol=1e-2)


def test_decoupling_blocks_and_residual():
    sys5 = identical_network(5)
    dec = agent_decoupling(sys5, 4)
    assert dec.N == 5 and dec.q == 4 and dec.residual < 1e-12
    assert sorted(len(g) for g in dec.groups) == [1, 2, 2]  # eigenvalue 0 and two pairs
    assert np.allclose(dec.W @ dec.T, np.eye(5))
    sz = dec.transformed(sys5)
    assert sorted(len(c) for c in sz.components()) == [4, 8, 8]
    # the transformed system has the network's spectrum (similarity)
    ev_net = np.linalg.eigvals(sys5.delay_free_matrix())
    ev_z = np.linalg.eigvals(sz.delay_free_matrix())
    assert max(np.abs(ev_z - lam).min() for lam in ev_net) < 1e-8
    assert max(np.abs(ev_net - lam).min() for lam in ev_z) < 1e-8


def test_refuses_what_does_not_decouple(net3):
    hetero = identical_network(3, gcs=[GC, 2 * GC, np.zeros((4, 4))])
    with pytest.raises(AssumptionError, match="does not decouple"):
        agent_decoupling(hetero, 4)
    # two delay groups that split the ring's links: no common eigenbasis
    L = ring_laplacian(3)
    first = np.zeros((3, 3))
    first[0, 2], first[0, 0] = 1.0, -1.0
    A1 = -0.5 * np.kron(-first, np.eye(4))
    A2 = -0.5 * (np.kron(L + first, np.eye(4)) + np.kron(np.eye(3), GC))
    per_link = dl.DelaySystem(net3.A0, [A1, A2])
    with pytest.raises(AssumptionError, match="does not decouple"):
        agent_decoupling(per_link, 4)
    with pytest.raises(DimensionError):
        agent_decoupling(net3, 5)


def test_margin_of_the_blocks_is_the_network_margin(net3):
    h_blocks, per = decoupled_delay_margin(net3, 4)
    assert len(per) == 2
    assert h_blocks == pytest.approx(dl.exact_delay_margin(net3), rel=1e-9)


def test_certificate_is_the_network_lmi(bound3, net3):
    b = bound3
    cert = b.certificate
    assert isinstance(cert, StructuredCertificate) and cert.kind == KIND
    assert b.value < dl.exact_delay_margin(net3)
    assert {"A0", "A1"} <= set(cert.sparse_matrices) and {"h", "W"} <= set(cert.matrices)
    # the stored data are the network's own matrices
    assert np.array_equal(cert.matrix("A0").toarray(), net3.A0)
    assert np.array_equal(cert.matrix("A1").toarray(), net3.Ad[0])
    assert parse_number(cert.claims[0].values["h"]) == b.h
    for mode in ("exact", "fast"):
        rep = cert.verify(mode=mode)
        assert rep.ok, rep.summary()


def test_agrees_with_the_monolithic_certificate(bound3, net3):
    mono = dl.certify_max_delay(net3, method="jensen", rtol=1e-2)
    assert bound3.value >= 0.97 * mono.value


def _edited(cert, name, k=0, factor=1.05):
    d = copy.deepcopy(cert.to_dict())
    m = d["matrices"].get(name) or d["sparse_matrices"][name]
    x = parse_number(m["data"][k])
    m["data"][k] = str(x * factor + (1 if x == 0 else 0) * factor)
    d["sha256"] = canonical_hash(d)
    return StructuredCertificate.from_dict(d)


@pytest.mark.parametrize("name", ["A0", "A1", "W", "P_z", "R1_z", "h"])
def test_tampered_matrix_fails(bound3, name):
    cert = bound3.certificate
    factor = {"h": 1.5, "W": 3.0, "P_z": -1.0}.get(name, 1.5)
    bad = _edited(cert, name, 0, factor)
    for mode in ("exact", "fast"):
        assert not bad.verify(mode=mode).ok, (name, mode)


def test_fast_varying_common_delay(net3):
    b = certify_max_delay_decoupled(net3, 4, variation="fast", method="jensen", rtol=2e-2)
    assert b.certified and b.value < dl.exact_delay_margin(net3)
    assert b.certificate.verify(mode="exact").ok
    assert b.certificate.problem["variation"] == "fast"


def test_saved_certificate_passes_lmicoop_verify(bound3, tmp_path):
    from lmicoop.cli import main as cli_main

    path = bound3.certificate.save(tmp_path / "net3.json")
    assert cli_main(["verify", str(path)]) == 0
    d = bound3.certificate.to_dict()
    d["sparse_matrices"]["A0"]["data"][0] = "5"  # hash left alone: integrity failure
    bad = tmp_path / "bad.json"
    bad.write_text(__import__("json").dumps(d))
    assert cli_main(["verify", str(bad)]) != 0
