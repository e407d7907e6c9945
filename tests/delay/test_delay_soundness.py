"""Soundness on random systems, bad input, the CLI functions and the example models."""

import argparse
import json

import numpy as np
import pytest
from independent_margin import first_crossing_delay

import lmicoop.delay as dl
from lmicoop.cli import main as cli_main
from lmicoop.delay import cli as delay_cli
from lmicoop.delay.spectrum import spectral_abscissa
from lmicoop.errors import AssumptionError, DimensionError, InputValueError, LmicoopError


def _random_stable(rng, n, K):
    """A random delay system, Hurwitz without delay, with a finite delay margin."""
    while True:
        A0 = rng.standard_normal((n, n))
        Ad = [rng.standard_normal((n, n)) for _ in range(K)]
        ratios = [1.0] if K == 1 else sorted(rng.choice([0.25, 0.5, 0.75, 1.0], K,
                                                        replace=False).tolist())
        shift = np.max(np.linalg.eigvals(A0 + sum(Ad)).real) + rng.uniform(0.3, 1.5)
        A0 = A0 - shift * np.eye(n)
        s = dl.DelaySystem(A0, Ad, ratios=ratios)
        hstar = dl.exact_delay_margin(s)
        if np.isfinite(hstar) and 0.05 < hstar < 20:
            return s, hstar


CASES = [(seed, n, K) for seed, (n, K) in enumerate([(2, 1)] * 6 + [(3, 1)] * 3 + [(2, 2)] * 3)]
RUNS = [dict(method="jensen"), dict(method="bessel-legendre", order=1),
        dict(variation="fast", method="jensen")]
#: every run certifies on every case here (measured: 3 of 3 on all 12 cases)
MIN_CERTIFIED_PER_CASE = len(RUNS)


@pytest.mark.parametrize("seed, n, K", CASES)
def test_random_systems_certified_below_exact_margin(seed, n, K):
    """Sound against an independent upper bound: the first delay with a root on the
    imaginary axis, derived without lmicoop (tests/delay/independent_margin.py)."""
    rng = np.random.default_rng(1000 + seed)
    s, hstar = _random_stable(rng, n, K)
    h_indep = first_crossing_delay(s.A0, s.Ad, s.ratios)
    assert h_indep == pytest.approx(hstar, rel=1e-6)  # the module's margin agrees
    certified = 0
    for kw in RUNS:
        # search beyond the exact margin: nothing stops the bisection there but soundness
        b = dl.certify_max_delay(s, h_max=3.0 * hstar, rtol=2e-2, **kw)
        if not b.certified:
            continue
        certified += 1
        assert 0 < b.value < h_indep, (seed, kw, b.value, h_indep)
        for step in b.steps:
            if step["verdict"] is True:
                assert step["h"] < h_indep, (seed, kw, step)
                if kw.get("variation") is None:
                    assert spectral_abscissa(s, step["h"]) < 0, (seed, kw, step)
        assert b.certificate.verify(mode="fast").ok
    # a soundness test that certifies nothing proves nothing
    assert certified >= MIN_CERTIFIED_PER_CASE, (seed, certified)


# ---------------------------------------------------------------------------
# bad input: one-line lmicoop errors
# ---------------------------------------------------------------------------


def _one_line(call, exc=LmicoopError):
    with pytest.raises(exc) as info:
        call()
    msg = str(info.value)
    assert msg and "\n" not in msg
    return msg


def test_negative_and_nan_delays(ex1):
    _one_line(lambda: dl.DelaySystem(ex1.A0, ex1.Ad, ratios=[-1.0]), InputValueError)
    _one_line(lambda: dl.DelaySystem(ex1.A0, ex1.Ad, ratios=[float("nan")]), InputValueError)
    _one_line(lambda: dl.DelaySystem(ex1.A0, ex1.Ad, h_min=-0.1), InputValueError)
    _one_line(lambda: dl.DelaySystem(ex1.A0, ex1.Ad, h_min=float("nan")), InputValueError)
    _one_line(lambda: dl.certify_delay(ex1, -1.0), InputValueError)
    _one_line(lambda: dl.certify_delay(ex1, float("nan")), InputValueError)
    _one_line(lambda: dl.certify_max_delay(ex1, h_max=float("nan")), InputValueError)
    _one_line(lambda: dl.certify_max_gain(lambda m: ex1, -1.0, mu_max=1.0), InputValueError)
    _one_line(lambda: dl.simulate_delay(ex1, h=-1.0, x0=[1, 1], t_final=1, dt=0.1),
              InputValueError)
    _one_line(lambda: dl.simulate_delay(ex1, delays=[lambda t: -0.5], x0=[1, 1], t_final=1,
                                        dt=0.1), InputValueError)
    _one_line(lambda: dl.simulate_delay(ex1, delays=[float("nan")], x0=[1, 1], t_final=1,
                                        dt=0.1), InputValueError)


@pytest.mark.parametrize("rate", [1.0, 1.5, -0.1, float("nan")])
def test_rate_bound_must_be_below_one(ex1, rate):
    msg = _one_line(lambda: dl.certify_max_delay(ex1, variation="rate", rate=rate),
                    InputValueError)
    assert "rate" in msg


def test_wrong_shapes():
    A0 = np.eye(2) * -1
    _one_line(lambda: dl.DelaySystem(A0, [np.eye(3)]), DimensionError)
    _one_line(lambda: dl.DelaySystem(A0, [np.eye(2), np.ones((2, 3))]), DimensionError)
    _one_line(lambda: dl.DelaySystem(np.ones((2, 3)), [np.eye(2)]), DimensionError)
    _one_line(lambda: dl.DelaySystem(A0, [np.eye(2)], ratios=[1.0, 0.5]), DimensionError)


def test_unstable_without_delay(tmp_path):
    s = dl.DelaySystem([[0.5, 0.0], [0.0, -1.0]], [[[-0.2, 0.0], [0.0, -0.1]]], name="unstable")
    msg = _one_line(lambda: dl.certify_max_delay(s), AssumptionError)
    assert "not Hurwitz" in msg
    _one_line(lambda: dl.certify_max_delay(s, variation="fast"), AssumptionError)
    assert dl.exact_delay_margin(s) == 0.0  # documented: margin 0
    f = tmp_path / "unstable.yaml"
    f.write_text("A0: [[0.5, 0], [0, -1]]\nAd: [[[-0.2, 0], [0, -0.1]]]\n")
    assert cli_main_delay(["delay-margin", str(f)]) == 1


# ---------------------------------------------------------------------------
# the CLI functions over problem files
# ---------------------------------------------------------------------------


def _parser():
    p = argparse.ArgumentParser(prog="lmicoop")
    sub = p.add_subparsers(dest="command", required=True)
    delay_cli.add_delay_parsers(sub)
    return p


def cli_main_delay(argv):
    """What lmicoop.cli.main does with the delay commands (exit codes of lmicoop.cli)."""
    from lmicoop import errors

    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except (errors.InfeasibleError, errors.SolverError, errors.CertificateError):
        return 4
    except errors.AssumptionError:
        return 1
    except errors.LmicoopError:
        return 2


def test_cli_certify_and_verify(tmp_path, capsys):
    f = tmp_path / "ex1.yaml"
    f.write_text("name: Ex1\nA0: [[-2, 0], [0, -0.9]]\nAd: [[[-1, 0], [-1, -1]]]\n"
                 "method: jensen\nrtol: 1.0e-2\n")
    out = tmp_path / "cert.json"
    assert cli_main_delay(["certify-delay", str(f), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "certified h = 4.4" in text and "exact constant-delay margin 6.17258" in text
    assert cli_main(["verify", str(out)]) == 0
    assert json.loads(out.read_text())["kind"] == "delay-max-h"
    # command-line options override the file
    out2 = tmp_path / "cert2.json"
    assert cli_main_delay(["certify-delay", str(f), "--out", str(out2), "--variation", "rate",
                           "--rate", "0.5"]) == 0
    assert json.loads(out2.read_text())["problem"]["variation"] == "rate"
    assert cli_main_delay(["delay-margin", str(f), "--json"]) == 0
    assert '"exact_delay_margin": 6.17258' in capsys.readouterr().out


def test_cli_example_files_load():
    from pathlib import Path

    files = sorted(Path(__file__).parents[2].joinpath("examples").glob("delay_*.yaml"))
    assert files
    for f in files:
        system, opts = delay_cli.load_delay_file(f)
        assert system.n >= 1 and "variation" in opts


@pytest.mark.parametrize(
    "text, exc",
    [
        ("A0: [[-1]]\n", InputValueError),  # missing Ad
        ("A0: [[-1]]\nAd: [[[0.5, 1]]]\n", DimensionError),  # wrong shape
        ("A0: [[-1]]\nAd: [[[0.5]]]\nratios: [-1]\n", InputValueError),
        ("A0: [[-1]]\nAd: [[[0.5]]]\nratios: [.nan]\n", InputValueError),
        ("A0: [[-1]]\nAd: [[[0.5]]]\ndelay: 3\n", InputValueError),  # unknown key
        ("A0: [[-1]\nAd: x\n", InputValueError),  # bad YAML
        ("- 1\n- 2\n", InputValueError),
    ],
)
def test_cli_bad_files(tmp_path, text, exc):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    msg = _one_line(lambda: delay_cli.load_delay_file(f), exc)
    assert str(f) in msg
    assert cli_main_delay(["certify-delay", str(f), "--out", str(tmp_path / "c.json")]) == 2


def test_cli_bad_rate_and_missing_file(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text("A0: [[-2, 0], [0, -0.9]]\nAd: [[[-1, 0], [-1, -1]]]\nvariation: rate\n"
                 "rate: 1.2\n")
    assert cli_main_delay(["certify-delay", str(f)]) == 2
    _one_line(lambda: delay_cli.load_delay_file(tmp_path / "nope.yaml"), InputValueError)


# ---------------------------------------------------------------------------
# the example models of lmicoop.delay.thesis
# ---------------------------------------------------------------------------


def test_followers_K2_from_regulator_equations(thesis):
    from lmicoop.delay.thesis import K2_THESIS, followers_ch6

    _A, _B, K1, K2 = followers_ch6(thesis)
    np.testing.assert_allclose(K2, K2_THESIS, atol=1e-10)
    assert K1.tolist() == [[-8.0, -4.0]]


def _eta_error(thesis, t, z):
    from lmicoop.delay.thesis import _errors

    eta, _e = _errors(thesis, t, z)
    return eta.reshape(len(t), -1)


def test_closed_loops_contain_the_observer_error_systems(thesis):
    """eta~ of the closed loops (6.3)/(7.3) follows the error systems (6.34)/(7.4)."""
    from lmicoop.delay.thesis import W0, _history, closed_loop_ch6, closed_loop_ch7

    loop = closed_loop_ch6(thesis, 0.3, tau1=0.8, tau2=1.2)
    t, z = dl.simulate_delay(loop, h=1.2, history=_history(thesis, loop.n), t_final=4.0,
                             dt=0.01)
    err = thesis.predictor_error(0.3, tau1=0.8, tau2=1.2)
    S = thesis.S
    from scipy.linalg import expm

    def hist(th):
        return -np.tile(expm(th * S) @ W0, 3)

    t2, y = dl.simulate_delay(err, h=1.2, history=hist, t_final=4.0, dt=0.01)
    np.testing.assert_allclose(_eta_error(thesis, t, z), y, atol=1e-6)
    loop7, keys = closed_loop_ch7(thesis, 0.06)
    assert keys == list(thesis.observer_error(0.06).meta["groups"])
    t, z = dl.simulate_delay(loop7, h=0.3, history=_history(thesis, loop7.n), t_final=3.0,
                             dt=0.01)
    t2, y = dl.simulate_delay(thesis.observer_error(0.06), h=0.3, history=hist, t_final=3.0,
                              dt=0.01)
    np.testing.assert_allclose(_eta_error(thesis, t, z), y, atol=1e-6)
