"""Certified decay rates (z = exp(alpha t) x), objective='decay' and the trade-off front
(issue 14, items 1-2)."""

import csv
import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem
from lmicoop.delay.decay import (
    certify_decay,
    certify_max_decay,
    certify_max_delay_at_rate,
    decay_system,
    exact_decay,
    exact_delay_at_rate,
)
from lmicoop.delay.spectrum import rightmost_roots

EX1 = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]], name="Ex1")
S_TOY = np.array([[0.0, 1.0], [-1.0, 0.0]])


def _toy(mu):
    """One agent, harmonic leader, full measurement: eta~' = S eta~ - mu eta~(t - h)."""
    return DelaySystem(S_TOY, [-mu * np.eye(2)], name="toy observer error")


def test_transform_shifts_every_root_by_alpha():
    """The roots of the transformed system are those of the original plus alpha."""
    a, h = 0.3, 1.0
    r0 = rightmost_roots(EX1, h, count=3)
    r1 = rightmost_roots(decay_system(EX1, a, h), h, count=3)
    assert np.allclose(sorted(r0.real + a), sorted(r1.real), atol=1e-8)
    assert exact_decay(EX1, h) == pytest.approx(-r0[0].real)


def test_max_decay_is_certified_below_the_exact_rate_and_verifies():
    r = certify_max_decay(EX1, 1.0, progress=False)
    assert r.alpha is not None and 0.95 * r.exact <= r.alpha < r.exact
    assert r.certificate.kind == "delay-decay"
    for mode in ("exact", "fast"):
        assert r.verify(mode).ok
    d = r.certificate.to_dict()
    claim = d["claims"][0]
    assert claim["name"] == "delay_decay" and "decay rate" in claim["statement"]
    from lmicoop.verification.exact_matrix import decode_matrix

    # the certificate stores the original matrices and alpha; the trees transform them
    assert np.array_equal(decode_matrix(d["matrices"]["A0"], "A0").to_float(), EX1.A0)
    assert decode_matrix(d["matrices"]["alpha"], "alpha").to_float()[0, 0] == r.alpha
    assert "expm" in json.dumps(claim["constraints"])
    assert "certified decay rate" in r.summary()


def test_simulation_stays_in_the_certified_envelope():
    """e^{alpha t} |x(t)| stays bounded at the certified rate, and grows at 1.5 x the exact."""
    from lmicoop.delay import simulate_delay

    r = certify_max_decay(EX1, 1.0, progress=False, rtol=5e-2)
    tr = simulate_delay(EX1, t_final=30.0, dt=0.01, h=1.0, x0=[1.0, -1.0])
    n = np.linalg.norm(tr.x, axis=1)
    early, late = tr.t <= 10, tr.t >= 20
    z = n * np.exp(r.alpha * tr.t)
    assert z[late].max() <= z[early].max()
    w = n * np.exp(1.5 * r.exact * tr.t)
    assert w[late].max() > 10 * w[early].max()
    from lmicoop.delay.network_file import simulate  # what `lmicoop simulate CERT` runs

    ok, msg = simulate(r.certificate, t_final=30.0)
    assert ok and "does not grow" in msg


def test_a_rate_above_the_exact_one_is_not_certified_and_an_edited_alpha_fails(tmp_path):
    assert certify_decay(EX1, 1.05 * exact_decay(EX1, 1.0), 1.0).alpha is None
    r = certify_max_decay(EX1, 1.0, progress=False, rtol=5e-2)
    path = r.certificate.save(tmp_path / "d.json")
    assert lc.Certificate.load(path).verify(mode="exact").ok
    data = json.loads(path.read_text())
    data["matrices"]["alpha"]["data"] = [str(1.1 * exact_decay(EX1, 1.0))]
    data["sha256"] = canonical_hash(data)  # consistent edit: only the LMIs can catch it
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    for mode in ("exact", "fast"):
        assert not lc.Certificate.load(bad).verify(mode=mode).ok


def test_unstable_delay_certifies_nothing():
    h = 7.0  # above Ex1's exact margin 6.1726
    r = certify_max_decay(EX1, h, progress=False)
    assert r.exact < 0 and r.alpha is None and r.certificate is None


def test_largest_delay_at_a_rate_is_below_the_exact_one():
    a = 0.2
    d = certify_max_delay_at_rate(EX1, a, h_max=6.0, progress=False)
    assert d.h is not None and d.h <= d.exact_h
    assert exact_decay(EX1, d.exact_h * 0.999) >= a > exact_decay(EX1, d.exact_h * 1.01)
    assert d.certificate.verify(mode="fast").ok
    assert exact_delay_at_rate(EX1, a, 6.0) == pytest.approx(d.exact_h)
    # A0 + A1 has decay 1.9: no delay range keeps a rate 2 (h -> 0 is the delay-free system)
    assert exact_delay_at_rate(EX1, 2.0, 6.0) == 0.0
    assert certify_max_delay_at_rate(EX1, 2.0, h_max=6.0, progress=False).h is None


def test_design_objective_decay_at_one_delay_and_over_a_range():
    one = lc.delay.design(_toy, S_TOY, 1, 1.0, mu=0.5, objective="decay")
    assert one.objective == "decay" and one.bound is None and len(one.decay) == 1
    thesis = one.info["thesis_exact_decay"][0]
    assert one.certified_decay > thesis  # the phase advance buys decay at h = 1
    assert one.certified_decay <= one.decay[0].exact
    assert one.verify("exact").ok and one.certificate.kind == "delay-decay"
    rng = lc.delay.design(_toy, S_TOY, 1, (0.0, 1.0), mu=0.5, objective="decay",
                          points=(0.5, 1.0), thetas=np.linspace(0.0, 1.2, 7))  # arrays too
    assert [r.h for r in rng.decay] == [0.5, 1.0]
    assert rng.certified_decay == min(r.alpha for r in rng.decay)
    assert "certified decay" in rng.summary()
    with pytest.raises(lc.InputValueError, match="constant"):
        lc.delay.design(_toy, S_TOY, 1, 1.0, mu=0.5, objective="decay", variation="fast")
    with pytest.raises(lc.InputValueError, match="mus must be a sequence"):
        lc.delay.design(_toy, S_TOY, 1, 1.0, objective="decay", mus="abc")
    with pytest.raises(lc.InputValueError, match="thetas must be a sequence"):
        lc.delay.design(_toy, S_TOY, 1, 1.0, objective="decay", thetas=[-1.0])
    with pytest.raises(lc.InputValueError, match="points"):
        lc.delay.design(_toy, S_TOY, 1, (0.0, 1.0), mu=0.5, objective="decay", points=(2.0,))


def test_tradeoff_front_on_a_toy(tmp_path):
    f = lc.delay.tradeoff(_toy, S_TOY, 1, thesis_mu=0.5, hs=(0.5, 1.0), alphas=(0.2,),
                          mus=(0.5, 1.0), progress=False, name="toy")
    for r in (*f.decay_rows, *f.rate_rows):
        assert r["certified"] is not None and r["certified"] <= r["exact"]
    for _h, dc, te, ok in f.target():
        assert ok == (dc >= te)
    assert f.target_holds  # on this toy the phase advance more than covers the gap
    assert f.verify("fast").ok and len(f.certificates) == 2 * 2 * 2 + 2
    rows = list(csv.DictReader(f.write_csv(tmp_path / "t.csv").open()))
    assert {r["front"] for r in rows} == {"decay-at-h", "h-at-decay"} and len(rows) == 6
    f.plot(tmp_path / "t.png")
    assert (tmp_path / "t.png").stat().st_size > 10_000
    assert "target" in f.summary() and json.dumps(f.to_dict())
    with pytest.raises(lc.InputValueError, match="fractions of h"):
        lc.delay.tradeoff(_toy, S_TOY, 1, thesis_mu=0.5, points=(2.0,))
    with pytest.raises(lc.InputValueError, match="positive"):
        lc.delay.tradeoff(_toy, S_TOY, 1, thesis_mu=0.5, hs=(-1.0,))


TOY_FILE = """
kind: delay-network
name: toy network
leader:
  S: [[0, 1], [-1, 0]]
defaults: {A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], D: 0, E: [[0, 0], [0, 0]],
           F: [[-1, 0]]}
agents:
  - {Cw: [[1, 0], [0, 1]]}
graph:
  edges: [[0, 1]]
delays:
  h: 0.1
  variation: constant
thesis_gains:
  mu: 0.5
  G: [[[1, 0], [0, 1]]]
"""


def test_cli_tradeoff_writes_csv_png_and_certificates(tmp_path, capsys):
    from lmicoop.cli import main

    p = tmp_path / "toy.yaml"
    p.write_text(TOY_FILE)
    out = tmp_path / "out"
    assert main(["--quiet", "tradeoff", str(p), "--out", str(out), "--hs", "0.5,1.0",
                 "--alphas", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "target" in text and "holds at 2/2 delays" in text
    assert (out / "tradeoff.csv").exists() and (out / "tradeoff.png").exists()
    certs = sorted((out / "certificates").glob("*.json"))
    assert certs
    assert main(["verify", str(certs[0])]) == 0
    assert main(["tradeoff", str(tmp_path / "missing.yaml")]) == 2


@pytest.mark.slow
def test_ch7_front_designed_certified_vs_thesis_exact():
    """Issue 14 target on the ch. 7 observer (constant common delays): the designed gains'
    certified decay against the thesis gains' exact decay at every grid point."""
    from lmicoop.delay.tradeoff import tradeoff_from_file

    f = tradeoff_from_file("examples/ch7.yaml", progress=False)
    assert f.info["thesis_exact_margin"] == pytest.approx(0.5625, abs=1e-3)
    for r in (*f.decay_rows, *f.rate_rows):
        if r["certified"] is not None:
            assert r["certified"] <= r["exact"] * (1 + 1e-9)
    assert f.verify("fast").ok
    assert f.target_holds, f.summary()


# ---------------------------------------------------------------------------
# time-varying delays: the exponentially weighted Jensen functional
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ex1_fast():
    return certify_max_decay(EX1, 1.0, variation="fast", rtol=2e-2, progress=False)


def test_time_varying_decay_is_below_every_constant_rate_and_verifies(ex1_fast, tmp_path):
    r = ex1_fast
    assert r.certified and r.certificate.kind == "delay-decay"
    assert r.certificate.problem["variation"] == "fast"
    # a constant delay in [0, 1] is one of the admissible delay functions
    for h in (0.25, 0.5, 1.0):
        assert r.alpha < exact_decay(EX1, h)
    assert r.exact == pytest.approx(min(exact_decay(EX1, h) for h in (0.25, 0.5, 0.75, 1.0)))
    path = r.certificate.save(tmp_path / "fast.json")
    back = lc.Certificate.load(path)
    for mode in ("exact", "fast"):
        assert back.verify(mode=mode).ok
    tree = json.dumps(back.to_dict()["claims"][0]["constraints"])
    assert "expm" in tree  # the weights exp(-2 alpha tau) are enclosed by the verifier


def test_time_varying_decay_rejects_a_raised_alpha(ex1_fast, tmp_path):
    data = ex1_fast.certificate.to_dict()
    data["matrices"]["alpha"]["data"] = [str(3.0 * ex1_fast.alpha)]
    data["sha256"] = canonical_hash(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    for mode in ("exact", "fast"):
        assert not lc.Certificate.load(bad).verify(mode=mode).ok


def test_time_varying_envelope_holds_for_switching_and_sinusoidal_delays(ex1_fast):
    """|x(t)| <= kappa e^{-alpha t} ||phi|| (constant history) along delays that jump between
    the range's ends and along a fast sinusoid; and the rate-bounded certificate is at least
    as good on the sinusoid's rate bound."""
    import math

    from lmicoop.delay import simulate_delay
    from lmicoop.delay.corp_envelope import decay_envelope

    env = decay_envelope(ex1_fast.certificate)
    assert env.variation == "fast" and env.kappa > 1.0 and env.alpha == ex1_fast.alpha
    assert env.transform  # the default functional: z = e^{alpha t} x at the vertices
    x0 = np.array([1.0, -1.0])
    for tau in (lambda t: 1.0 if int(t / 0.7) % 2 else 0.0,
                lambda t: 0.5 + 0.5 * math.sin(5.0 * t)):
        tr = simulate_delay(EX1, t_final=25.0, dt=0.005, delays=[tau], x0=x0)
        n = np.linalg.norm(tr.x, axis=1)
        assert np.all(n <= env.bound(tr.t, float(np.linalg.norm(x0))))
        assert n[-1] < 1e-3 * n[0]
    rr = certify_max_decay(EX1, 1.0, variation="rate", rate=0.5, rtol=2e-2, progress=False)
    assert rr.alpha >= 0.97 * ex1_fast.alpha
    assert decay_envelope(rr.certificate).variation == "rate"


def test_time_varying_decay_with_a_lower_delay_bound():
    """tau(t) in [0.4, 1] (h_min = 0.4): its own certificate, never above the constant rates."""
    from dataclasses import replace

    sys = replace(EX1, h_min=0.4)
    r = certify_max_decay(sys, 1.0, variation="fast", rtol=5e-2, progress=False)
    assert r.certified and r.alpha < min(exact_decay(EX1, 0.4), exact_decay(EX1, 1.0))
    assert r.verify("exact").ok
    with pytest.raises(lc.InputValueError, match="h_min"):
        certify_max_decay(sys, 0.4, variation="fast", progress=False)


def test_time_varying_decay_functionals_vertex_and_weighted():
    """auto: Wirtinger on z = e^{alpha t} x at the coefficient vertices (one delay: 2 x 2
    derivative LMIs); method='jensen': the single weighted Jensen LMI, smaller and weaker."""
    from lmicoop.delay.corp_envelope import decay_envelope

    v = certify_max_decay(EX1, 1.0, variation="fast", rtol=2e-2, progress=False)
    w = certify_max_decay(EX1, 1.0, variation="fast", method="jensen", rtol=2e-2,
                          progress=False)
    assert v.certificate.problem["functional"] == "vertex" and v.method == "wirtinger"
    assert w.certificate.problem["functional"] == "weighted" and w.method == "jensen"
    names = [c.name for c in v.certificate.claim("delay_decay").constraints]
    assert sum(n.startswith("lk_derivative") for n in names) == 4
    assert w.alpha < v.alpha < exact_decay(EX1, 1.0)
    for r in (v, w):
        assert r.verify("fast").ok and r.verify("exact").ok
    ev, ew = decay_envelope(v.certificate), decay_envelope(w.certificate)
    assert ev.transform and ev.positivity == "lk_positivity"
    assert not ew.transform and ew.positivity == "P_pos"


def test_time_varying_decay_bad_method_is_one_line():
    with pytest.raises(lc.InputValueError, match="method must be"):
        certify_max_decay(EX1, 1.0, variation="fast", method="bessel-legendre",
                          progress=False)
    many = DelaySystem(-3 * np.eye(2), [0.1 * np.eye(2)] * 3, ratios=(1.0, 0.7, 0.4))
    with pytest.raises(lc.InputValueError, match="vertex LMIs"):
        certify_max_decay(many, 1.0, variation="fast", method="wirtinger", progress=False)
    r = certify_max_decay(many, 1.0, variation="fast", rtol=5e-2, progress=False)
    assert r.method == "jensen" and r.certificate.problem["functional"] == "weighted"
    with pytest.raises(lc.InputValueError, match="rate"):
        certify_max_decay(EX1, 1.0, variation="rate", rate=1.5, progress=False)


@pytest.mark.parametrize("variation", ["constant", "fast"])
def test_tightening_lowers_kappa_and_the_envelope_still_holds(variation):
    """tighten=True re-solves at the certified rate for a better-conditioned functional: same
    rate, smaller kappa, a certificate that verifies, and simulations inside the smaller
    envelope (constant delay 1, and switching delays in [0, 1] for the fast version)."""
    import math

    from lmicoop.delay import simulate_delay
    from lmicoop.delay.corp_envelope import decay_envelope

    kw = dict(variation=variation, rtol=2e-2, progress=False)
    r0 = certify_max_decay(EX1, 1.0, **kw)
    r1 = certify_max_decay(EX1, 1.0, tighten=True, **kw)
    assert r1.alpha == r0.alpha
    info = r1.certificate.problem["search"]["tightened"]
    env0, env1 = decay_envelope(r0.certificate), decay_envelope(r1.certificate)
    assert env1.kappa == pytest.approx(info["kappa"]) and env1.kappa < env0.kappa
    for mode in ("exact", "fast"):
        assert r1.verify(mode).ok
    x0 = np.array([1.0, -1.0])
    taus = [1.0] if variation == "constant" else [lambda t: 1.0 if int(t / 0.7) % 2 else 0.0]
    tr = simulate_delay(EX1, t_final=20.0, dt=0.005, delays=taus, x0=x0)
    n = np.linalg.norm(tr.x, axis=1)
    assert np.all(n <= env1.bound(tr.t, math.sqrt(2.0)))
