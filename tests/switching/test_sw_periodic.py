"""Exact periodic certificates: true (checked against Phi computed independently) and rejected
when the period or mu is changed to an unstable value."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from sw_helpers import rebuilt

from lmicoop.certificate import Certificate
from lmicoop.errors import CertificateError
from lmicoop.switching.floquet import floquet, rigorous_floquet
from lmicoop.switching.periodic import monodromy_certificate, periodic_certificate
from lmicoop.switching.systems import observer_error_system
from lmicoop.switching.thesis import ch4_signal


def _phi_independent(top, G, mu, sig):
    """Phi from the model by hand (not through SwitchedSystem)."""
    from scipy.linalg import block_diag

    N, q, S = top.N, top.q, top.S
    Phi = np.eye(N * q)
    for k, d in zip(sig.sequence, sig.durations):
        M = (np.kron(np.eye(N), S)
             - mu * block_diag(*[G[i] @ top.Cw_of(k, i + 1) for i in range(N)])
             - mu * np.kron(top.follower_laplacian(k), np.eye(q)))
        Phi = expm(M * d) @ Phi
    return Phi


@pytest.fixture(scope="module")
def clock_cert(top4, sig4, thesis_G):
    return periodic_certificate(observer_error_system(top4, thesis_G, 1.5), sig4, method="clock")


def test_clock_certificate_true_and_consistent_with_eigenvalues(clock_cert, top4, sig4, thesis_G):
    pc = clock_cert
    assert pc.method == "clock" and pc.stable and pc.verification.ok
    assert pc.certificate.verify(mode="fast").ok
    rho = max(abs(np.linalg.eigvals(_phi_independent(top4, thesis_G, 1.5, sig4))))
    assert rho == pytest.approx(pc.spectral_radius, rel=1e-12)
    floq = -math.log(rho) / sig4.period
    # soundness: the certified rate cannot exceed the true Floquet rate ...
    assert 0 < pc.rate < floq
    # ... and the certified envelope bounds Phi at the period: |Phi| <= kappa e^{-alpha T}
    assert np.linalg.norm(_phi_independent(top4, thesis_G, 1.5, sig4), 2) <= \
        pc.kappa * math.exp(-pc.rate * sig4.period)
    lo, hi = rigorous_floquet(observer_error_system(top4, thesis_G, 1.5), sig4)
    assert lo <= rho <= hi and hi < 1


def test_clock_certificate_survives_json(clock_cert, tmp_path):
    p = clock_cert.certificate.save(tmp_path / "c.json")
    back = Certificate.load(p)
    assert back.hash_ok and back.verify(mode="exact").ok


def test_monodromy_certificate_true(top4, sig4, thesis_G):
    obs = observer_error_system(top4, thesis_G, 1.5)
    pm = monodromy_certificate(obs, sig4)
    assert pm.stable and pm.verification.ok and pm.certificate.verify(mode="fast").ok
    r = pm.matrices["r"][0, 0]
    rho = max(abs(np.linalg.eigvals(_phi_independent(top4, thesis_G, 1.5, sig4))))
    assert rho < r < 1  # certified rho(Phi) <= r
    meth = [c.method for c in pm.verification["monodromy_stable"].constraints]
    assert any("exact-ball" in m for m in meth)


@pytest.fixture(scope="module", params=["clock", "monodromy"])
def base(request, top4, counterexamples):
    """A verified certificate of the counter-example gains at mu = 3, T = 1 (stable)."""
    G = counterexamples["R_hurwitz_unstable"]["G"]
    pc = periodic_certificate(observer_error_system(top4, G, 3.0), ch4_signal(period=1.0),
                              method=request.param)
    assert pc.verification.ok and pc.method == request.param
    return pc


def test_rejected_when_mu_changed_to_unstable(base, top4, counterexamples):
    G = counterexamples["R_hurwitz_unstable"]["G"]
    assert floquet(observer_error_system(top4, G, 15.0), ch4_signal()).rho > 1  # large mu
    bad = rebuilt(base.certificate, mu=15.0)
    for mode in ("exact", "fast"):
        rep = bad.verify(mode=mode)
        assert not rep.ok and rep.failed and bad.hash_ok


def test_rejected_when_period_changed_to_unstable(base, top4, counterexamples):
    G = counterexamples["R_hurwitz_unstable"]["G"]
    assert floquet(observer_error_system(top4, G, 3.0), ch4_signal(period=2.0)).rho > 1
    bad = rebuilt(base.certificate, **{f"tau_{j}": 2.0 / 6 for j in range(1, 7)})
    for mode in ("exact", "fast"):
        rep = bad.verify(mode=mode)
        assert not rep.ok and rep.failed


def test_rebuilt_with_the_same_data_still_verifies(base):
    # control for the two tests above: rebuilding alone does not break the certificate
    assert rebuilt(base.certificate, mu=3.0).verify(mode="fast").ok


def test_tampered_file_is_detected(clock_cert, tmp_path):
    import json

    p = clock_cert.certificate.save(tmp_path / "c.json")
    d = json.loads(p.read_text())
    d["matrices"]["mu"]["data"] = ["3"]
    p.write_text(json.dumps(d))
    rep = Certificate.load(p).verify(mode="fast")
    assert not rep.ok and not rep.hash_ok


def test_unstable_system_gets_no_stability_certificate(top4, counterexamples):
    c = counterexamples["R_hurwitz_unstable"]
    with pytest.raises(CertificateError, match="spectral radius"):
        periodic_certificate(observer_error_system(top4, c["G"], c["mu"]), c["signal"])
