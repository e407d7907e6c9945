"""The public namespace lmicoop.delay and the result objects."""

import dataclasses

import pytest

import lmicoop.delay as dl
from lmicoop.errors import InputValueError


def test_public_names():
    for name in ["DelaySystem", "certify_max_delay", "certify_max_gain", "exact_delay_margin",
                 "stability_windows", "rightmost_roots", "simulate_delay",
                 "observer_error_system", "predictor_error_system", "thesis_example_ch6",
                 "mu_bar_623", "mu_bar_643", "mu_bar_646", "D_bar_711", "mu_star_723",
                 "gamma_star", "alpha_lmi", "sigma_L", "sigma_G", "sigma_M", "c0_711"]:
        assert name in dl.__all__ and hasattr(dl, name)
    assert set(dl.__all__) <= set(dir(dl))


def test_delay_bound_is_frozen_and_reads_well(ex1):
    b = dl.certify_delay(ex1, 2.0, method="jensen")
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.value = 3.0
    r = repr(b)
    assert r.startswith("DelayBound(h=2") and "jensen" in r
    assert b.matrices()["A1"].shape == (2, 2)


@pytest.mark.parametrize(
    "call",
    [
        lambda s: dl.certify_max_delay(s, hmax=3.0),
        lambda s: dl.certify_delay(s, 1.0, solver="SCS"),
        lambda s: dl.certify_max_gain(lambda m: s, 1.0, mu_max=1.0, step=0.1),
        lambda s: dl.simulate_delay(s, h=1.0, x0=[1, 1], t_final=1.0, dt=0.1, rtol=1),
    ],
)
def test_unknown_keywords_rejected(ex1, call):
    with pytest.raises(InputValueError) as info:
        call(ex1)
    assert "unknown option" in str(info.value) and "\n" not in str(info.value)
