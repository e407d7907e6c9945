"""Certificates that cannot lie: round trip, schema, tamper and bad-input safety, fuzzing.

One parametrized suite over every certificate kind (add new kinds to FACTORIES).
"""

import copy
import json
import os
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import lmicoop as lc
from lmicoop.certificate import MAX_FILE_BYTES, canonical_hash
from lmicoop.claims import SPECIAL_SENSES
from lmicoop.verification.exact_matrix import decode_matrix


def _ch2(feedback, thesis=False):
    def make():
        prob = lc.examples.ch2_problem()
        gains = None
        if thesis:
            tg = lc.examples.ch2_thesis_gains()
            keys = ("K1", "G", "P") + (("H",) if feedback == "output" else ())
            gains = {k: tg[k] for k in keys}
        return lc.design_corp(prob, feedback=feedback, gains=gains).certificate
    return make


def _ch3(feedback):
    def make():
        from lmicoop.robust.design import design_robust_corp
        from lmicoop.robust.thesis import ch3_problem, ch3_thesis_gains, ch3_uncertainty

        prob = ch3_problem()
        return design_robust_corp(prob, feedback, ch3_uncertainty(prob),
                                  gains=ch3_thesis_gains(feedback)).certificate
    return make


def _ch8_positive():
    from lmicoop.microgrid import chain_graph
    from lmicoop.microgrid.certify import positive_certificate, positive_certificate_file

    cert = positive_certificate(chain_graph(4), 0.1153)
    return positive_certificate_file(cert, title="ch. 8 unknown-delay protocol, every delay")


def _delay_ex1():
    from lmicoop.delay import DelaySystem, certify_max_delay

    sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    return certify_max_delay(sys, variation="constant", method="wirtinger").certificate


def _ch4_design(feedback):
    def make():
        from lmicoop.switching import design_switching
        from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains, ch4_topology

        return design_switching(ch4_topology(), ch4_signal(), feedback, mu=1.5,
                                gains=ch4_thesis_gains(feedback)).certificate
    return make


def _ch4_state():
    return _ch4_design("state")()


def _gc():
    """Geromel & Colaneri's two stable modes (unstable under some periodic switching)."""
    from lmicoop.switching import SwitchedSystem

    return SwitchedSystem.from_matrices({1: [[0, 1], [-10, -1]], 2: [[0, 1], [-0.1, -0.5]]},
                                        description="Geromel-Colaneri example")


def _signal(d1, d2):
    from lmicoop.switching.topology import PeriodicSignal

    return PeriodicSignal((1, 2), (d1, d2))


def _sw_periodic_stable():
    from lmicoop.switching import SwitchedSystem, periodic_certificate

    s = SwitchedSystem.from_matrices({1: [[-1, 1], [0, -1]], 2: [[-1, 0], [1, -1]]},
                                     description="two stable modes")
    return periodic_certificate(s, _signal(0.5, 0.5), method="clock").certificate


def _sw_periodic_unstable():
    """The clock-dependent instability certificate (kind switching-periodic-unstable):
    equal dwell 0.7 s, rho(e^{0.7 A2} e^{0.7 A1}) = 1.51 > 1."""
    from lmicoop.switching import periodic_instability_certificate

    return periodic_instability_certificate(_gc(), _signal(0.7, 0.7), method="clock",
                                            steps=(16,)).certificate


def _sw_monodromy(stable):
    def make():
        from lmicoop.switching import monodromy_certificate

        sig = _signal(4.0, 4.0) if stable else _signal(0.7, 0.7)
        return monodromy_certificate(_gc(), sig).certificate
    return make


def _sw_dwell_refuted():
    """The refuted side of the Geromel-Colaneri minimum dwell time (issue 15): a periodic
    signal with every dwell >= 2.7077 whose Floquet multiplier is proved > 1 by a margin of
    only ~1e-6 (kind switching-monodromy-unstable, near the stability boundary)."""
    from lmicoop.switching import refute_min_dwell

    pc, _sig, _ = refute_min_dwell(_gc(), [1, 2], 2.75)
    return pc.certificate


def _sw_dwell():
    from lmicoop.switching import dwell_time_certificate
    from lmicoop.switching.topology import DwellTimeClass

    return dwell_time_certificate(_gc(), DwellTimeClass((1, 2), 4.0)).certificate


def _sw_nonconvergence():
    from lmicoop.switching import nonconvergence_certificate
    from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains, ch4_topology

    return nonconvergence_certificate(ch4_topology(), ch4_signal((1, 2, 4, 6)),
                                      ch4_thesis_gains()["G"], 1.5, agent=2)[0]


def _sw_averaged_R(name):
    def make():
        from lmicoop.switching.floquet import averaged_R_certificate
        from lmicoop.switching.thesis import averaging_counterexamples, ch4_topology

        c = averaging_counterexamples()[name]
        return averaged_R_certificate(ch4_topology(), c["signal"], c["G"], c["mu"])[0]
    return make


def _structured(feedback):
    def make():
        from lmicoop.scale import design_corp_large

        return design_corp_large(lc.examples.ch2_problem(), feedback=feedback).certificate
    return make


def _delay_gain():
    from lmicoop.delay import DelaySystem, certify_max_gain

    Ad = np.array([[-1.0, 0.0], [-1.0, -1.0]])
    return certify_max_gain(lambda mu: DelaySystem([[-2, 0], [0, -0.9]], [mu * Ad]), 3.0,
                            mu_min=0.1, mu_max=2.0, method="jensen", rtol=5e-2).certificate


def _delay_at_h():
    from lmicoop.delay import DelaySystem, certify_delay

    return certify_delay(DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]]), 2.0,
                         method="jensen").certificate


def _delay_decay():
    """Ex1 at h = 1: the largest certified decay rate (z = exp(alpha t) x, kind delay-decay;
    the trees rebuild A0 + alpha I and exp(alpha h) A1 from the stored A0, A1 and alpha)."""
    from lmicoop.delay import DelaySystem
    from lmicoop.delay.decay import certify_max_decay

    sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    return certify_max_decay(sys, 1.0, rtol=5e-2, progress=False).certificate


def _delay_decay_fast():
    """Ex1, every fast-varying delay in [0, 1]: a certified decay rate (the exponentially
    weighted Jensen functional; its weights exp(-2 alpha tau) are expm trees over alpha)."""
    from lmicoop.delay import DelaySystem
    from lmicoop.delay.decay import certify_max_decay

    sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    return certify_max_decay(sys, 1.0, rtol=5e-2, progress=False,
                             variation="fast").certificate


def _delay_instability():
    """Ex1 just above its delay margin (6.172581): a verified root with Re s > 0."""
    from lmicoop.delay import DelaySystem
    from lmicoop.delay.refute import delay_instability_certificate

    sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    return delay_instability_certificate(sys, 6.18).certificate


def _delay_sweep():
    """x' = -x/2 - x(t - h): stable for every constant h in [0, 2.4184) (frequency sweep)."""
    from lmicoop.delay import DelaySystem
    from lmicoop.delay.sweep import certify_max_delay_sweep

    sys = DelaySystem([[-0.5]], [[[-1.0]]], name="scalar")
    return certify_max_delay_sweep(sys, backoff=1e-2, progress=False).certificate


def _ch8_instability_block():
    """The refuted side of the ch. 8 gain limit (issue 15): the chain's characteristic roots
    are 4-fold, so the root is enclosed for DG 1's autonomous scalar loop, with the exact
    equalities A_k[I, not I] = 0 (kind delay-instability-block: exact mode only)."""
    from lmicoop.delay.refute import delay_instability_certificate
    from lmicoop.microgrid import chain_graph, error_system

    sys = error_system(chain_graph(), 3.2, protocol="known")
    return delay_instability_certificate(sys, 0.5, gain=3.2, block=(0,)).certificate


def _matrix_instability():
    """An eigenvalue 0.1 + 1j of an unstable spiral, enclosed (kind matrix-instability: the
    delay-free case of delay_char)."""
    from lmicoop.delay.refute import matrix_instability_certificate

    return matrix_instability_certificate([[0.1, 1.0], [-1.0, 0.1]]).certificate


def _delay_interval():
    """PIETOOLS B, stable exactly on (0.100168, 1.717858): every constant h in [0.12, 1.70]."""
    from lmicoop.delay import benchmarks, certify_interval

    return certify_interval(benchmarks.example_B(), 0.12, 1.70).certificate


def _corp_delay_design():
    """Two double integrators, harmonic leader, leader -> 1 -> 2, one common constant delay:
    the whole CORP designed for h in [0, 0.5] (observer interval + LK point with its envelope
    + the agents' K1 decay and regulator claims, kind corp-delay-design)."""
    from lmicoop.delay.corp_design import design_corp_for_delay
    from lmicoop.delay.network import DelayNetwork
    from lmicoop.model import CORP, Agent, Digraph, Exosystem

    S = np.array([[0.0, 1.0], [-1.0, 0.0]])
    kw = dict(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=0,
              E=np.zeros((2, 2)), F=[[-1.0, 0.0]])
    agents = [Agent(Cw=[[1.0, 0.0]], **kw), Agent(Cw=[[1.0, 0.0]], **kw)]
    corp = CORP(Exosystem(S), agents, Digraph.from_edges(2, [(0, 1), (1, 2)]), name="toy")
    net = DelayNetwork(corp, [np.array([[1.0], [0.0]]), np.zeros((2, 1))], 1.0, 1.0)
    return design_corp_for_delay(net, (0.0, 0.5), mu=1.0, thetas=(0.0,),
                                 points=(0.5,)).certificate


def _corp_delay_design_rate():
    """The toy CORP of ``_corp_delay_design`` for rate-bounded delays (tau' <= 0.3) in
    [0, 0.3]: the observer's stability certificate and the weighted-Jensen decay point with
    its envelope, beside the agents' claims."""
    from lmicoop.delay.corp_design import design_corp_for_delay
    from lmicoop.delay.network import DelayNetwork
    from lmicoop.model import CORP, Agent, Digraph, Exosystem

    S = np.array([[0.0, 1.0], [-1.0, 0.0]])
    kw = dict(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=0,
              E=np.zeros((2, 2)), F=[[-1.0, 0.0]])
    agents = [Agent(Cw=[[1.0, 0.0]], **kw), Agent(Cw=[[1.0, 0.0]], **kw)]
    corp = CORP(Exosystem(S), agents, Digraph.from_edges(2, [(0, 1), (1, 2)]), name="toy")
    net = DelayNetwork(corp, [np.array([[1.0], [0.0]]), np.zeros((2, 1))], 1.0, 1.0,
                       variation="rate", rate=0.3)
    return design_corp_for_delay(net, (0.0, 0.3), mu=1.0, thetas=(0.0,), method="jensen",
                                 rtol=5e-2).certificate


def _hurwitz_segment():
    """Ch. 3, thesis output-feedback loop of agent 1 along (3.27): the exact margin 13.985."""
    from lmicoop.robust.internal_model import internal_model
    from lmicoop.robust.residual import robust_closed_loop
    from lmicoop.robust.segment import segment_certificate
    from lmicoop.robust.thesis import ch3_perturbation, ch3_problem, ch3_thesis_gains

    prob, g = ch3_problem(), ch3_thesis_gains("output")
    im, ag = internal_model(prob.S, 1), prob.agent(1)
    A0 = robust_closed_loop(ag, g, im, "output")
    D = robust_closed_loop(ag, g, im, "output", ch3_perturbation(1)) - A0
    return segment_certificate(A0, D, eps_max=20.0, title="ch. 3 agent 1").certificate


def _delay_decoupled():
    """Three identical observers on a directed ring, common delay (kind delay-decoupled-max-h:
    blocks certified separately, the network's own LMI proved through W)."""
    from lmicoop.delay import DelaySystem
    from lmicoop.delay.decouple import certify_max_delay_decoupled

    S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
    GC = np.outer([1.0, 0.5, 1.0, 0.5], [1.0, 0.0, 1.0, 0.0])
    L = np.array([[1, 0, -1], [-1, 1, 0], [0, -1, 1]], dtype=float)
    net = DelaySystem(np.kron(np.eye(3), S), [-0.5 * (np.kron(L, np.eye(4))
                                                      + np.kron(np.eye(3), GC))])
    return certify_max_delay_decoupled(net, 4, method="jensen", rtol=5e-2).certificate


def _ch8_lk():
    from lmicoop import microgrid as mg

    g = mg.chain_graph(3)
    b = mg.certify_mu(g, 0.5, protocol="known", variation="fast", method="jensen", rtol=0.2)
    return mg.lk_certificate_file(b, mg.error_system(g, b.value, protocol="known"),
                                  title="ch. 8 known-delay protocol, LK certificate")


ALL_MODES = {"exact": "verified", "fast": "verified", "auto": "verified"}
#: exact-only: the claim is a set of exact equalities (norm <= 0); rigorous floating point
#: cannot prove a residual is exactly zero, so fast mode reports it undecided (CLI exit 5)
EXACT_ONLY = {"exact": "verified", "fast": "undecided", "auto": "verified"}

#: factory name -> (factory, certificate kind, expected verdict per mode, fuzz examples).
#: Every kind the package can emit is here (test_every_emitted_kind_is_in_the_suite).
SUITE = {
    "ch2-state": (_ch2("state"), "corp-static-state", ALL_MODES, 40),
    "ch2-output": (_ch2("output"), "corp-static-output", ALL_MODES, 10),
    "ch2-thesis-state": (_ch2("state", thesis=True), "corp-static-state", ALL_MODES, 10),
    "ch3-robust-state": (_ch3("state"), "robust-corp-state", ALL_MODES, 6),
    "ch3-robust-output": (_ch3("output"), "robust-corp-output", ALL_MODES, 6),
    "ch2-structured-state": (_structured("state"), "corp-structured-state", ALL_MODES, 10),
    "ch2-structured-output": (_structured("output"), "corp-structured-output", ALL_MODES, 6),
    "ch4-switching-state": (_ch4_design("state"), "corp-switching-periodic-state", ALL_MODES,
                            2),
    "ch4-switching-output": (_ch4_design("output"), "corp-switching-periodic-output",
                             ALL_MODES, 2),
    "sw-periodic-stable": (_sw_periodic_stable, "switching-periodic-stable", ALL_MODES, 10),
    "sw-periodic-unstable": (_sw_periodic_unstable, "switching-periodic-unstable", ALL_MODES,
                             6),
    "sw-monodromy-stable": (_sw_monodromy(True), "switching-monodromy-stable", ALL_MODES, 10),
    "sw-monodromy-unstable": (_sw_monodromy(False), "switching-monodromy-unstable", ALL_MODES,
                              10),
    "sw-dwell-time": (_sw_dwell, "switching-dwell-time", ALL_MODES, 10),
    "sw-dwell-refuted": (_sw_dwell_refuted, "switching-monodromy-unstable", ALL_MODES, 6),
    "sw-nonconvergence": (_sw_nonconvergence, "switching-nonconvergence", EXACT_ONLY, 10),
    "sw-averaged-R-hurwitz": (_sw_averaged_R("R_hurwitz_unstable"), "switching-averaged-R",
                              ALL_MODES, 10),
    "sw-averaged-R-not-hurwitz": (_sw_averaged_R("R_unstable_converges"),
                                  "switching-averaged-R", ALL_MODES, 10),
    "delay-ex1-wirtinger": (_delay_ex1, "delay-max-h", ALL_MODES, 10),
    "delay-ex1-gain": (_delay_gain, "delay-max-gain", ALL_MODES, 10),
    "delay-ex1-at-h": (_delay_at_h, "delay-at-h", ALL_MODES, 10),
    "delay-ex1-instability": (_delay_instability, "delay-instability", ALL_MODES, 10),
    "delay-sweep": (_delay_sweep, "delay-sweep-max-h", ALL_MODES, 6),
    "delay-ex1-decay": (_delay_decay, "delay-decay", ALL_MODES, 10),
    "delay-ex1-decay-fast": (_delay_decay_fast, "delay-decay", ALL_MODES, 10),
    "ch8-instability-block": (_ch8_instability_block, "delay-instability-block", EXACT_ONLY,
                              6),
    "matrix-instability": (_matrix_instability, "matrix-instability", ALL_MODES, 10),
    "ch3-hurwitz-segment": (_hurwitz_segment, "hurwitz-segment", ALL_MODES, 6),
    "delay-interval": (_delay_interval, "delay-interval-stability", ALL_MODES, 10),
    "corp-delay-design": (_corp_delay_design, "corp-delay-design", ALL_MODES, 6),
    "corp-delay-design-rate": (_corp_delay_design_rate, "corp-delay-design", ALL_MODES, 6),


    "delay-decoupled": (_delay_decoupled, "delay-decoupled-max-h", ALL_MODES, 6),
    "ch8-positive": (_ch8_positive, "microgrid-positive-delay", ALL_MODES, 10),
    "ch8-lk": (_ch8_lk, "microgrid-lk-delay", ALL_MODES, 6),
}
FACTORIES = {name: spec[0] for name, spec in SUITE.items()}
_CACHE = {}


def cert_of(kind):
    if kind not in _CACHE:
        _CACHE[kind] = FACTORIES[kind]()
    return _CACHE[kind]


KINDS = sorted(FACTORIES)


def _from_dict(d):
    """Load a certificate dict with the loader `lmicoop verify` uses (standard/structured)."""
    from lmicoop.scale.certificate import STRUCTURED_VERSION, StructuredCertificate

    if isinstance(d, dict) and d.get("certificate_version") == STRUCTURED_VERSION:
        return StructuredCertificate.from_dict(d)
    return lc.Certificate.from_dict(d)


def _from_json(text):
    from lmicoop.certificate import parse_json_strict

    return _from_dict(parse_json_strict(text))


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return d


# ---------------------------------------------------------------- common suite
@pytest.mark.parametrize("kind", KINDS)
def test_round_trip_and_every_mode(kind, tmp_path):
    """Saved, loaded by the CLI's loader, verified from the file in every mode: the verdict
    is the kind's expected one (exact-only kinds are undecided, never 'failed', in fast)."""
    from lmicoop.scale.certificate import load_certificate

    _f, expected_kind, modes, _n = SUITE[kind]
    cert = cert_of(kind)
    assert cert.kind == expected_kind
    p = cert.save(tmp_path / "c.json")
    back = load_certificate(p)
    assert type(back) is type(cert)
    assert back.to_dict() == cert.to_dict() and back.hash_ok
    assert back.to_json() == cert.to_json()
    for mode, verdict in modes.items():
        rep = back.verify(mode=mode)
        assert rep.verdict == verdict, (mode, rep.summary())
        assert rep.ok == (verdict == "verified")
        for c in rep.claims:
            for k in c.constraints:  # every claim tied to evidence, margin reported
                assert k.method and (k.status != "proved" or k.margin_decimal is not None)


def test_every_emitted_kind_is_in_the_suite():
    """Every certificate kind the package's sources can emit has a factory in SUITE."""
    import re
    from pathlib import Path

    root = Path(lc.__file__).parent
    lit = re.compile(r"""["']((?:corp|robust|switching|delay|microgrid)-[A-Za-z0-9_.{}-]*)["']""")
    emitted = set()
    for f in root.rglob("*.py"):
        for line in f.read_text().splitlines():
            if "kind" in line or "_certify(" in line or "KINDS" in line:
                emitted |= set(lit.findall(line))
    assert len(emitted) >= 12, sorted(emitted)  # the scan itself works
    covered = {spec[1] for spec in SUITE.values()}
    for k in sorted(emitted):
        # f"corp-static-{feedback}" and "switching-periodic-" + (...) are families
        pattern = "".join("[A-Za-z]+" if part.startswith("{") else re.escape(part)
                          for part in re.split(r"(\{[^}]*\})", k))
        if k.endswith("-"):
            pattern += "[A-Za-z]+"
        hits = sorted(c for c in covered if re.fullmatch(pattern, c))
        assert hits, f"kind {k!r} is emitted by lmicoop but has no factory in SUITE"
        if pattern != re.escape(k):
            assert len(hits) >= 2, (k, hits)  # every member of the family: both feedbacks,
    assert len(covered) >= 19, sorted(covered)  # stable and unstable


@pytest.mark.parametrize("kind", KINDS)
def test_numbers_are_strings_and_every_claim_has_evidence(kind):
    d = cert_of(kind).to_dict()
    for name, m in {**d["matrices"], **d.get("sparse_matrices", {})}.items():
        assert all(isinstance(x, str) for x in m["data"]), name
    for c in d["claims"]:
        assert c["constraints"] and c["reference"] and c["statement"]
    text = json.dumps(d)
    assert "NaN" not in text and "Infinity" not in text


@pytest.mark.parametrize("kind", KINDS)
def test_verify_never_imports_a_solver(kind, tmp_path):
    import subprocess
    import sys

    p = cert_of(kind).save(tmp_path / "c.json")
    code = ("import sys, lmicoop.scale.certificate as c; "
            "r = c.load_certificate(sys.argv[1]).verify(mode='exact');"
            "bad = [m for m in ('cvxpy', 'clarabel', 'scs') if m in sys.modules];"
            "print(r.ok, bad); sys.exit(0 if r.ok and not bad else 1)")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _data(d, name):
    """The entry list of matrix ``name`` (dense or sparse) of a certificate dict."""
    if name in d["matrices"]:
        return d["matrices"][name]["data"]
    return d["sparse_matrices"][name]["data"]


def _only(d, claim_name):
    """The certificate dict reduced to one claim (rehashed): verifies just that claim."""
    d = copy.deepcopy(d)
    d["claims"] = [c for c in d["claims"] if c["name"] == claim_name]
    return _rehash(d)


def _falsify_margin(d, claim_name):
    """Inflate the claimed margin of the claim's first strict constraint far past the truth."""
    for c in d["claims"]:
        if c["name"] == claim_name:
            for k in c["constraints"]:
                if k["sense"] in ("<", ">", "root", "interval-stable"):
                    k["margin"] = "1000000"
                    return True
                if k["sense"] == "norm<=":
                    k["margin"] = "1/10000000000000000000000000000000000000000"
                    return True
    return False


def _tampered(base, claim):
    """Falsifications of one claim: its margin inflated, then entries of each matrix its
    constraints read shifted, negated, blown up or zeroed (what an editor of the file could
    do)."""
    from lmicoop.verification.expr import matrix_names
    from lmicoop.verification.numbers import parse_number

    d = copy.deepcopy(base)
    if _falsify_margin(d, claim["name"]):
        yield "margin", d
    names = sorted(set().union(*(matrix_names(k["expr"]) for k in claim["constraints"])))
    for name in names:
        for how in ("shift", "negate", "blow-up", "zero"):
            d = copy.deepcopy(base)
            x = _data(d, name)
            if not x:
                continue
            v = [parse_number(e) for e in x]
            if how == "shift":
                x[0] = str(v[0] + Fraction(1, 1000) * (1 + abs(v[0])))
            elif how == "negate":
                x[:] = [str(-e) for e in v]
            elif how == "blow-up":
                x[:] = [str(e * 10**6 + 10**6) for e in v]
            else:  # e.g. the point of an instability claim moved to the stable nominal one
                x[:] = ["0"] * len(x)
            yield f"{how} {name}", d
        if name in base.get("sparse_matrices", {}):  # a structural zero made nonzero
            d = copy.deepcopy(base)
            m = d["sparse_matrices"][name]
            have = set(zip(m["rows"], m["cols"]))
            r, c = m["shape"]
            for i in range(r):
                for j in range(c):
                    if (i, j) not in have and i != j:
                        m["rows"].append(i)
                        m["cols"].append(j)
                        m["data"].append("1")
            yield f"fill {name}", d


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_each_claim_falsified_is_rejected(kind, mode):
    """Every claim (informative ones included) is rejected once its data is falsified; a
    required one makes the certificate fail (exit 1), never pass."""
    base = cert_of(kind).to_dict()
    for claim in base["claims"]:
        found = None
        for how, d in _tampered(base, claim):
            try:
                one = _from_dict(_only(d, claim["name"]))
            except lc.CertificateFormatError:  # e.g. the edit breaks a structural rule
                continue
            if not one.verify(mode="exact")[claim["name"]].holds:
                found = how, one
                break
        assert found, f"no falsification of {claim['name']} is rejected"
        how, one = found
        rep = one.verify(mode=mode)
        assert not rep[claim["name"]].holds, (claim["name"], how, rep[claim["name"]])
        assert rep[claim["name"]].status != "holds"
        if not claim["informative"]:
            assert claim["name"] in rep.failed and rep.exit_code == 1 and not rep.ok


@pytest.mark.parametrize("kind", KINDS)
def test_tampered_without_rehash_never_verifies(kind):
    """An edited number, hash left alone: the sha256 check trips (exit 3) if the claims
    still hold, else the claim fails (exit 1); never exit 0."""
    base = cert_of(kind).to_dict()
    d = copy.deepcopy(base)
    name = sorted(d["matrices"])[0]
    x = d["matrices"][name]["data"]
    x[0] = "7/3" if x[0] != "7/3" else "5/3"
    cert = _from_dict(d)
    assert not cert.hash_ok
    for mode in ("exact", "fast"):
        rep = cert.verify(mode=mode)
        assert not rep.ok and rep.exit_code in (1, 3), rep.summary()


@pytest.mark.parametrize("kind", KINDS)
def test_perturbed_lyapunov_evidence_is_rejected(kind):
    """Make positive evidence (a Lyapunov matrix, an LP vector entry) negative: claim fails."""
    from lmicoop.verification.expr import matrix_names

    base = cert_of(kind).to_dict()
    tested = 0
    for claim in base["claims"]:
        for con in claim["constraints"]:
            e = con["expr"]
            if con["sense"] != ">":
                continue
            if e.get("op") == "mat":  # a positive definite evidence matrix: break its (0, 0)
                name, idx = e["name"], 0
            elif e.get("op") == "select" and e["arg"].get("op") == "mat":  # an entry of a
                name = e["arg"]["name"]                                     # positive vector
                idx = e["rows"][0] * base["matrices"][name]["shape"][1] + e["cols"][0]
            elif e.get("op") == "matmul" and len(matrix_names(e)) == 1:  # I^T X I congruence
                name, idx = next(iter(matrix_names(e))), 0
            else:
                continue
            if name not in base["matrices"]:
                continue
            d = copy.deepcopy(base)
            d["matrices"][name]["data"][idx] = "-1000000"  # no longer positive
            rep = _from_dict(_only(d, claim["name"])).verify()
            assert not rep[claim["name"]].holds, claim["name"]
            tested += 1
            break
    if not tested:
        pytest.skip(f"{kind}: no positive-definite evidence matrix stored as such (its "
                    "claims are covered by test_each_claim_falsified_is_rejected)")


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("edit, text", [
    (lambda d: d["matrices"]["S"]["data"].__setitem__(0, "abc"), "S"),
    (lambda d: d["matrices"]["S"]["data"].__setitem__(0, "nan"), "S"),
    (lambda d: d["matrices"]["S"]["data"].__setitem__(0, "1e99999999"), "S"),
    (lambda d: d["matrices"]["S"]["data"].pop(), "expected 16"),
    (lambda d: d["matrices"]["S"].__setitem__("shape", [3, 3]), "S"),
    (lambda d: d["matrices"].pop("P"), "unknown matrix 'P'"),
    (lambda d: d["claims"][0]["constraints"][0].__setitem__("sense", "<<"), "schema"),
    (lambda d: d["claims"][0]["constraints"][0]["expr"].__setitem__("op", "eval"), "unknown op"),
    (lambda d: d.__setitem__("certificate_version", "2.0"), "unknown certificate_version"),
    (lambda d: d.pop("sha256"), "schema"),
    (lambda d: d["matrices"]["S"]["data"].__setitem__(0, 1.0), "schema"),
])
def test_malformed_certificates_rejected_with_reason(edit, text):
    d = copy.deepcopy(cert_of("ch2-state").to_dict())
    edit(d)
    with pytest.raises(lc.CertificateFormatError, match=text):
        lc.Certificate.from_json(json.dumps(d))


def test_json_level_attacks_rejected(tmp_path):
    good = cert_of("ch2-state").to_json()
    with pytest.raises(lc.CertificateFormatError, match="NaN"):
        lc.Certificate.from_json(good.replace('"title"', '"nan_field": NaN, "title"', 1))
    with pytest.raises(lc.CertificateFormatError, match="duplicate key"):
        lc.Certificate.from_json(good.replace('"title"', '"title": "x", "title"', 1))
    with pytest.raises(lc.CertificateFormatError, match="UTF-8"):
        lc.Certificate.from_json(b"\xff\xfe" + good.encode())
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.seek(MAX_FILE_BYTES + 1)
        fh.write(b"0")
    with pytest.raises(lc.CertificateFormatError, match="over the limit"):
        lc.Certificate.load(big)
    deep = "[" * 100000 + "]" * 100000
    with pytest.raises(lc.CertificateFormatError):
        lc.Certificate.from_json(deep)


def test_hash_mismatch_detected_and_not_blessed_on_resave(tmp_path):
    d = cert_of("ch2-state").to_dict()
    d["title"] = "someone else's"
    c = lc.Certificate.from_dict(d)
    assert not c.hash_ok and c.verify().exit_code == 3
    p = c.save(tmp_path / "re.json")
    assert not lc.Certificate.load(p).hash_ok


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    cert = cert_of("ch2-state")
    target = tmp_path / "c.json"
    target.write_text("old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        cert.save(target)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]


def test_schema_copy_in_certificates_folder_is_the_packaged_one():
    from importlib import resources

    packaged = resources.files("lmicoop.data").joinpath("certificate-v1.schema.json").read_text()
    with open("certificates/schema/certificate-v1.schema.json") as fh:
        assert json.loads(fh.read()) == json.loads(packaged)


# ---------------------------------------------------------------- fuzzer
def _numbers(draw_from):
    return st.one_of(
        st.floats(allow_nan=False, allow_infinity=False).map(lambda x: x.hex()),
        st.floats(allow_nan=False, allow_infinity=False).map(repr),
        st.integers(-10**6, 10**6).map(str),
        st.sampled_from(["1/3", "-0", "0x1p-1074", "1e-12", "1e300", "nan", "inf", "", " 1",
                         "0x", "1/0", "١", "1_0", "--1"]),
    )


MUTATIONS = st.sampled_from(["entry", "scale_entry", "shape", "drop_key", "add_key", "type",
                             "sense", "margin", "op", "name", "claim_drop", "informative"])


def _pick(rnd, seq):
    return seq[rnd.randrange(len(seq))] if seq else None


def _mutate(d, kind, rnd, num):
    """Apply one mutation where it applies; total (never raises), so no fuzz case is dropped:
    a mutation with nothing to act on (e.g. after ``drop_key`` removed the claims) is a no-op
    and the case still goes through loading and verification."""
    if not isinstance(d, dict):
        return
    pools = [d.get(k) for k in ("matrices", "sparse_matrices")]
    mats = [(p, n) for p in pools if isinstance(p, dict) for n in sorted(p)]
    pool, mname = _pick(rnd, mats) or (None, None)
    m = pool[mname] if pool is not None and isinstance(pool[mname], dict) else {}
    data = m.get("data") if isinstance(m.get("data"), list) else []
    claims = d.get("claims") if isinstance(d.get("claims"), list) else []
    cl = _pick(rnd, [c for c in claims if isinstance(c, dict)]) or {}
    cons = cl.get("constraints") if isinstance(cl.get("constraints"), list) else []
    con = _pick(rnd, [c for c in cons if isinstance(c, dict)]) or {}
    if kind == "entry" and data:
        data[rnd.randrange(len(data))] = num
    elif kind == "scale_entry" and data:
        from lmicoop.verification.numbers import parse_number

        j = rnd.randrange(len(data))
        try:
            x = float(parse_number(data[j]))
        except (lc.CertificateFormatError, OverflowError):
            x = 1.0
        data[j] = (x * rnd.choice([0.0, -1.0, 0.5, 1.000001, 2.0, 1e6]) + rnd.choice(
            [0.0, 1e-9, -1e-3])).hex()
    elif kind == "shape" and isinstance(m.get("shape"), list) and len(m["shape"]) == 2:
        m["shape"] = [m["shape"][1], m["shape"][0] + rnd.choice([0, 1])]
    elif kind == "drop_key" and d:
        d.pop(rnd.choice(sorted(d)))
    elif kind == "add_key":
        d[rnd.choice(["extra", "__proto__", "claims2"])] = {}
    elif kind == "type":
        target = rnd.choice(["title", "matrices", "claims", "sha256"])
        d[target] = rnd.choice([1, None, [], "x", {"a": 1}])
    elif kind == "sense" and con:
        con["sense"] = rnd.choice(["<", ">", "<=", ">=", "norm<=", "=="])
    elif kind == "margin" and con:
        con["margin"] = num
    elif kind == "op" and con:
        first = mats[0][1] if mats else "X"
        con["expr"] = rnd.choice([{"op": "mat", "name": first}, {"op": "eye", "n": 2},
                                  {"op": "sym", "arg": con.get("expr")}, {"op": "neg"},
                                  {"op": "T", "arg": con.get("expr")}, 5])
    elif kind == "name" and cl:
        cl["name"] = rnd.choice(["", "a" * 300, claims[0].get("name", "") if claims else ""])
    elif kind == "claim_drop" and claims:
        claims.pop(rnd.randrange(len(claims)))
    elif kind == "informative" and cl:
        cl["informative"] = not cl.get("informative")


def _float_value(cert, con, env):
    """Float value ``V`` of a constraint's matrix and a bound on its error (from the rigorous
    error bound ``E`` plus rounding slack): an independent numpy check of a proof."""
    from lmicoop.scale.certificate import StructuredCertificate

    if isinstance(cert, StructuredCertificate):
        from lmicoop.verification.sparse_float import eval_float_sparse

        V, E = eval_float_sparse(con.expr, env)
        V = V.toarray() if hasattr(V, "toarray") else np.asarray(V)
        E = E.toarray() if hasattr(E, "toarray") else np.asarray(E)
    else:
        from lmicoop.verification.expr_float import eval_float

        V, E = eval_float(con.expr, env)
    return np.asarray(V, dtype=float), float(np.linalg.norm(np.asarray(E, dtype=float)))


def _special_true_by_floats(con, env, res):
    """Independent float check of a proved special claim: the root (numpy Newton from the
    box centre) lies in the box with Re s >= margin; a Hurwitz segment has Hurwitz samples;
    an unstable point has an eigenvalue with Re >= 0 (up to rounding)."""
    from lmicoop.verification.expr_float import eval_float
    from lmicoop.verification.numbers import parse_number

    def val(tree):
        return np.asarray(eval_float(tree, env)[0], dtype=float)

    node = con.expr
    if con.sense == "interval-stable":  # float spectra at points of the interval
        from lmicoop.delay import DelaySystem
        from lmicoop.delay.spectrum import spectral_abscissa

        mats = [val(a) for a in node["A"]]
        ratios = [float(val(t)[0, 0]) for t in node["r"]]
        lo, hi = float(val(node["lo"])[0, 0]), float(val(node["hi"])[0, 0])
        sys = DelaySystem(mats[0], mats[1:], ratios=ratios)
        alpha = float(parse_number(con.margin))
        worst = max(spectral_abscissa(sys, h) for h in np.linspace(lo, hi, 9))
        assert worst < -alpha + 1e-7, (con.name, worst, alpha)
        return
    if con.sense == "root":
        mats = [val(a) for a in node["A"]]
        taus = [float(val(t)[0, 0]) for t in node["tau"]]
        (rl, rh), (il, ih) = val(node["box"])
        n = mats[0].shape[0]
        s = complex(0.5 * (rl + rh), 0.5 * (il + ih))
        for _ in range(60):
            D = s * np.eye(n) - mats[0] - sum(A * np.exp(-s * t) for A, t in zip(mats[1:], taus))
            Dp = np.eye(n) + sum(t * A * np.exp(-s * t) for A, t in zip(mats[1:], taus))
            try:
                s = s - 1.0 / np.trace(np.linalg.solve(D, Dp))
            except np.linalg.LinAlgError:  # Newton landed exactly on the root
                break
        slack = 1e-7 * (1 + abs(s))
        assert rl - slack <= s.real <= rh + slack and il - slack <= s.imag <= ih + slack, s
        assert s.real >= float(parse_number(con.margin)) - slack, (s, con.margin)
        return
    if con.sense == "no-crossing":  # sampled boxes: numpy's sigma_min beats the variation
        mats = [val(a) for a in node["A"]]
        r = val(node["ratios"]).ravel()
        boxes = np.vstack([val(b) for b in node["boxes"]])
        nk = [np.linalg.norm(a, 2) for a in mats[1:]]
        for wlo, whi, hlo, hhi in boxes[:: max(1, len(boxes) // 100)]:
            wc, hc, dw, dh = (wlo + whi) / 2, (hlo + hhi) / 2, (whi - wlo) / 2, (hhi - hlo) / 2
            M = 1j * wc * np.eye(len(mats[0])) - mats[0] - sum(
                A * np.exp(-1j * wc * rk * hc) for A, rk in zip(mats[1:], r))
            p = dw + sum(a * rk * (abs(wc) * dh + hc * dw + dw * dh) for a, rk in zip(nk, r))
            assert np.linalg.svd(M, compute_uv=False)[-1] >= p * (1 - 1e-9), (wc, hc)
        return
    A, Dm = val(node["A"]), val(node["D"])
    lo, hi = float(val(node["lo"])[0, 0]), float(val(node["hi"])[0, 0])
    absc = [max(np.linalg.eigvals(A + t * Dm).real) for t in np.linspace(lo, hi, 41)]
    tol = 1e-7 * max(1.0, np.linalg.norm(A) + np.linalg.norm(Dm) * max(abs(lo), abs(hi)))
    if con.sense == "segment-hurwitz":
        assert max(absc) < tol, (con.name, max(absc))
    elif lo == hi:
        assert absc[0] > -tol, (con.name, absc[0])


def _true_by_floats(cert, rep):
    """Independent float sanity check of every proved constraint (eigenvalues via numpy)."""
    from lmicoop.verification.numbers import parse_number

    env = cert.environment() if hasattr(cert, "environment") else {
        k: decode_matrix(v, k) for k, v in cert.matrices.items()}
    checked = 0
    for c in cert.claims:
        r = rep[c.name]
        for con, res in zip(c.constraints, r.constraints):
            if res.status != "proved":
                continue
            if con.sense in SPECIAL_SENSES:
                _special_true_by_floats(con, env, res)
                checked += 1
                continue
            F, err = _float_value(cert, con, env)
            if not np.all(np.isfinite(F)) or not np.isfinite(err):
                continue  # a proof over numbers beyond double range: not checkable by floats
            m = float(parse_number(con.margin))
            # float eigenvalues are only accurate to ~ n eps ||F||: allow that much
            slack = err + 1e-9 * max(1, abs(m)) + 64 * F.shape[0] * 2.0**-52 * np.linalg.norm(F)
            if con.sense == "norm<=":
                assert np.linalg.norm(F) <= m * (1 + 1e-9) + err + 1e-300, (c.name, con.name)
            elif con.sense in ("<", "<="):
                assert np.max(np.linalg.eigvalsh((F + F.T) / 2)) <= -m + slack, (c.name,
                                                                                 con.name)
            else:
                assert np.min(np.linalg.eigvalsh((F + F.T) / 2)) >= m - slack, (c.name,
                                                                                con.name)
            checked += 1
    return checked


#: errors verification may raise on purpose (documented); anything else is a failure
DOCUMENTED = (lc.CertificateFormatError, lc.VerificationError)
FUZZ_SCALE = float(os.environ.get("LMICOOP_FUZZ_SCALE", "1"))


def _fuzz_case(kind, kinds, num, seed, rehash):
    import random

    rnd = random.Random(seed)
    d = copy.deepcopy(cert_of(kind).to_dict())
    for k in kinds:
        _mutate(d, k, rnd, num)
    if rehash and isinstance(d, dict):
        try:
            d["sha256"] = canonical_hash(d)
        except (TypeError, ValueError):  # a mutation put a non-JSON value: keep the old hash
            pass
    try:
        cert = _from_json(json.dumps(d))
    except lc.CertificateFormatError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    try:
        fast = cert.verify(mode="fast")
        exact = cert.verify(mode="exact")
    except DOCUMENTED as exc:  # rejected cleanly at verification time
        assert str(exc) and "\n" not in str(exc)
        return
    for cf, ce in zip(fast.claims, exact.claims):
        # the two modes never contradict each other ...
        assert not (cf.holds and ce.status == "fails"), (cf.name, cf, ce)
        assert not (ce.holds and cf.status == "fails"), (ce.name, cf, ce)
    # ... and whatever either proves is true by an independent float check; an exact
    # "unknown" next to a fast proof is not taken as agreement: the fast proof is checked
    _true_by_floats(cert, exact)
    _true_by_floats(cert, fast)
    if fast.ok or exact.ok:
        assert cert.hash_ok


@pytest.mark.parametrize("kind", KINDS)
def test_fuzzed_certificates_never_crash_or_lie(kind):
    n = max(1, int(SUITE[kind][3] * FUZZ_SCALE))

    # derandomized in CI (a failure is then reproducible); LMICOOP_FUZZ_RANDOM=1 explores
    @settings(max_examples=n, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow],
              derandomize=not os.environ.get("LMICOOP_FUZZ_RANDOM"),
              phases=[Phase.explicit, Phase.reuse, Phase.generate])
    @given(kinds=st.lists(MUTATIONS, min_size=1, max_size=3), num=_numbers(None),
           seed=st.integers(0, 2**32 - 1), rehash=st.booleans())
    def case(kinds, num, seed, rehash):
        _fuzz_case(kind, kinds, num, seed, rehash)

    case()


def test_unmutated_certificate_passes_the_fuzz_oracle():
    """The oracle is not vacuous: on the true certificate it checks every constraint."""
    cert = cert_of("ch2-state")
    assert _true_by_floats(cert, cert.verify(mode="exact")) == sum(
        len(c.constraints) for c in cert.claims)
