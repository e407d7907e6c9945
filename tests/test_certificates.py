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


def _ch4_state():
    from lmicoop.switching.design import design_switching
    from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains, ch4_topology

    return design_switching(ch4_topology(), ch4_signal(), "state", mu=1.5,
                            gains=ch4_thesis_gains("state")).certificate


FACTORIES = {
    "ch2-state": _ch2("state"),
    "ch2-output": _ch2("output"),
    "ch2-thesis-state": _ch2("state", thesis=True),
    "ch3-robust-state": _ch3("state"),
    "ch3-robust-output": _ch3("output"),
    "ch8-positive": _ch8_positive,
    "delay-ex1-wirtinger": _delay_ex1,
    "ch4-switching-state": _ch4_state,
}
_CACHE = {}


def cert_of(kind):
    if kind not in _CACHE:
        _CACHE[kind] = FACTORIES[kind]()
    return _CACHE[kind]


KINDS = sorted(FACTORIES)


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return d


# ---------------------------------------------------------------- common suite
@pytest.mark.parametrize("kind", KINDS)
def test_round_trip_and_both_modes(kind, tmp_path):
    cert = cert_of(kind)
    p = cert.save(tmp_path / "c.json")
    back = lc.Certificate.load(p)
    assert back.to_dict() == cert.to_dict() and back.hash_ok
    for mode in ("exact", "fast", "auto"):
        rep = back.verify(mode=mode)
        assert rep.ok, rep.summary()
        for c in rep.claims:
            for k in c.constraints:  # every claim tied to evidence, margin reported
                assert k.method and k.margin_decimal is not None


@pytest.mark.parametrize("kind", KINDS)
def test_numbers_are_strings_and_every_claim_has_evidence(kind):
    d = cert_of(kind).to_dict()
    for name, m in d["matrices"].items():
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
    code = ("import sys, lmicoop.certificate as c; r = c.Certificate.load(sys.argv[1]).verify();"
            "bad = [m for m in ('cvxpy', 'clarabel', 'scs') if m in sys.modules];"
            "print(r.ok, bad); sys.exit(0 if r.ok and not bad else 1)")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _falsify_margin(d, claim_name):
    """Inflate the claimed margin of the claim's first strict constraint far past the truth."""
    for c in d["claims"]:
        if c["name"] == claim_name:
            for k in c["constraints"]:
                if k["sense"] in ("<", ">"):
                    k["margin"] = "1000000"
                    return True
                if k["sense"] == "norm<=":
                    k["margin"] = "1/10000000000000000000000000000000000000000"
                    return True
    return False


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_each_claim_falsified_is_rejected(kind, mode):
    from lmicoop.verification.expr import matrix_names

    base = cert_of(kind).to_dict()
    for claim in base["claims"]:
        d = copy.deepcopy(base)
        if not _falsify_margin(d, claim["name"]):
            continue
        cert = lc.Certificate.from_dict(_rehash(d))
        if cert.verify(mode="exact")[claim["name"]].holds:
            # a residual that is exactly zero survives any margin: falsify its data instead
            d = copy.deepcopy(base)
            name = sorted(matrix_names(claim["constraints"][0]["expr"]))[0]
            x = d["matrices"][name]["data"]
            x[0] = str(Fraction(float.fromhex(x[0])) + Fraction(1, 1000))
            cert = lc.Certificate.from_dict(_rehash(d))
        rep = cert.verify(mode=mode)
        assert not rep[claim["name"]].holds, (claim["name"], rep[claim["name"]])
        if not claim["informative"]:
            assert claim["name"] in rep.failed and rep.exit_code == 1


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
            d = copy.deepcopy(base)
            d["matrices"][name]["data"][idx] = "-1000000"  # no longer positive
            rep = lc.Certificate.from_dict(_rehash(d)).verify()
            assert not rep[claim["name"]].holds, claim["name"]
            tested += 1
            break
    assert tested >= 1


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


def _mutate(d, kind, rnd, num):
    mats = sorted(d["matrices"])
    m = d["matrices"][mats[rnd.randrange(len(mats))]]
    claims = d["claims"]
    cl = claims[rnd.randrange(len(claims))]
    con = cl["constraints"][rnd.randrange(len(cl["constraints"]))]
    if kind == "entry" and m["data"]:
        m["data"][rnd.randrange(len(m["data"]))] = num
    elif kind == "scale_entry" and m["data"]:
        j = rnd.randrange(len(m["data"]))
        x = float(decode_matrix(m, "m").to_float().ravel()[j])
        m["data"][j] = (x * rnd.choice([0.0, -1.0, 0.5, 1.000001, 2.0, 1e6]) + rnd.choice(
            [0.0, 1e-9, -1e-3])).hex()
    elif kind == "shape":
        m["shape"] = [m["shape"][1], m["shape"][0] + rnd.choice([0, 1])]
    elif kind == "drop_key":
        d.pop(rnd.choice(sorted(d)))
    elif kind == "add_key":
        d[rnd.choice(["extra", "__proto__", "claims2"])] = {}
    elif kind == "type":
        target = rnd.choice(["title", "matrices", "claims", "sha256"])
        d[target] = rnd.choice([1, None, [], "x", {"a": 1}])
    elif kind == "sense":
        con["sense"] = rnd.choice(["<", ">", "<=", ">=", "norm<=", "=="])
    elif kind == "margin":
        con["margin"] = num
    elif kind == "op":
        con["expr"] = rnd.choice([{"op": "mat", "name": mats[0]}, {"op": "eye", "n": 2},
                                  {"op": "sym", "arg": con["expr"]}, {"op": "neg"},
                                  {"op": "T", "arg": con["expr"]}, 5])
    elif kind == "name":
        cl["name"] = rnd.choice(["", "a" * 300, claims[0]["name"]])
    elif kind == "claim_drop":
        claims.pop(rnd.randrange(len(claims)))
    elif kind == "informative":
        cl["informative"] = not cl["informative"]


def _true_by_floats(cert, rep):
    """Independent float sanity check of every proved constraint (eigenvalues via numpy)."""
    from lmicoop.verification.expr import eval_exact

    env = {k: decode_matrix(v, k) for k, v in cert.matrices.items()}
    for c in cert.claims:
        r = rep[c.name]
        for con, res in zip(c.constraints, r.constraints):
            if res.status != "proved":
                continue
            F = eval_exact(con.expr, env).to_float()
            m = float(Fraction(con.margin)) if "/" in con.margin or "x" not in con.margin \
                else float.fromhex(con.margin)
            # float eigenvalues are only accurate to ~ n eps ||F||: allow that much
            slack = 1e-9 * max(1, abs(m)) + 64 * F.shape[0] * 2.0**-52 * np.linalg.norm(F)
            if con.sense == "norm<=":
                assert np.linalg.norm(F) <= m * (1 + 1e-9) + 1e-300
            elif con.sense in ("<", "<="):
                assert np.max(np.linalg.eigvalsh((F + F.T) / 2)) <= -m + slack
            else:
                assert np.min(np.linalg.eigvalsh((F + F.T) / 2)) >= m - slack


FUZZ_EXAMPLES = int(os.environ.get("LMICOOP_FUZZ_EXAMPLES", "60"))


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(kinds=st.lists(MUTATIONS, min_size=1, max_size=3), num=_numbers(None),
       seed=st.integers(0, 2**32 - 1), rehash=st.booleans())
def test_fuzzed_certificates_never_crash_or_lie(kinds, num, seed, rehash):
    import random

    rnd = random.Random(seed)
    d = copy.deepcopy(cert_of("ch2-state").to_dict())
    try:
        for k in kinds:
            _mutate(d, k, rnd, num)
    except (KeyError, IndexError, TypeError, AttributeError, ValueError):
        return  # the mutation itself did not apply to this structure
    if rehash and isinstance(d, dict):
        try:
            d["sha256"] = canonical_hash(d)
        except (TypeError, ValueError):
            pass
    try:
        cert = lc.Certificate.from_json(json.dumps(d))
    except lc.CertificateFormatError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    try:
        fast = cert.verify(mode="fast")
        exact = cert.verify(mode="exact")
    except lc.CertificateFormatError as exc:  # rejected cleanly at verification time
        assert str(exc) and "\n" not in str(exc)
        return
    # no false accept: whatever fast proves, exact proves too; both are true by floats
    for cf, ce in zip(fast.claims, exact.claims):
        if cf.holds:
            assert ce.holds or ce.status == "unknown", (cf.name, cf, ce)
    _true_by_floats(cert, exact)
    if fast.ok or exact.ok:
        assert cert.hash_ok
