"""The thesis's link-budget numbers (6.1.2) from Eqs. 6.1 - 6.11 and frontend.toml."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link_budget import analytic as A
from link_budget.frontend import load_frontend


@pytest.fixture(scope="module")
def fe():  # type: ignore[no-untyped-def]
    return load_frontend()


def test_eq68_evaluates_to_thesis_300uV(fe) -> None:  # type: ignore[no-untyped-def]
    assert A.eq68_noise_v(fe) == pytest.approx(300e-6, rel=0.02)
    terms = A.eq68_terms_v(fe)
    # the thesis's three main contributors dominate
    top3 = sorted(terms, key=terms.get, reverse=True)[:3]  # type: ignore[arg-type]
    assert "I_n1 (detector)" in top3


def test_thesis_rule_is_49p5_db_and_exact_is_46p7_db(fe) -> None:  # type: ignore[no-untyped-def]
    acc = math.radians(0.1)
    assert A.snr_db(A.required_snr(fe, acc, "thesis-rule")) == pytest.approx(49.5, abs=0.05)
    # erratum 2: 49.5 dB is an amplitude ratio of ~298, not 10^4.95
    assert A.required_snr(fe, acc, "thesis-rule") == pytest.approx(10 ** (49.5 / 20), rel=0.01)
    assert A.snr_db(A.required_snr(fe, acc, "eq6.7")) == pytest.approx(46.7, abs=0.05)  # erratum 3


def test_minimum_power_density_124uW(fe) -> None:  # type: ignore[no-untyped-def]
    # erratum 1: A = 0.001 m^2; no optical loss; the thesis's rounded gains
    phi = A.min_power_density_w_m2(fe, criterion="thesis-rule", filter_loss=False)
    assert phi == pytest.approx(124e-6, rel=0.01)
    # with the 10 dB filter loss the same rule needs 10x
    assert A.min_power_density_w_m2(fe, filter_loss=True) == pytest.approx(10 * phi, rel=1e-9)
    # the exact transfer functions give 2 % less gain -> 2 % more power
    model = A.min_power_density_w_m2(fe, criterion="thesis-rule", filter_loss=False, gains="model")
    assert 1.01 < model / phi < 1.04


def test_ranges_513m_and_162m(fe) -> None:  # type: ignore[no-untyped-def]
    phi = A.min_power_density_w_m2(fe, criterion="thesis-rule", filter_loss=False)
    beam = math.radians(10.0)
    assert float(A.max_range_m(1.0, beam, phi, 1.0)) == pytest.approx(513.0, rel=0.01)
    assert float(A.max_range_m(1.0, beam, phi, 0.1)) == pytest.approx(162.0, rel=0.01)
    # Eq. 6.10 and 6.11 are inverses
    r = np.array([10.0, 100.0, 513.0])
    assert A.max_range_m(1.0, beam, A.beam_power_density(1.0, beam, r)) == pytest.approx(r)


def test_angle_sigma_at_min_power_is_the_accuracy(fe) -> None:  # type: ignore[no-untyped-def]
    acc = math.radians(0.1)
    phi = A.min_power_density_w_m2(fe, acc, criterion="eq6.7", filter_loss=True)
    assert float(A.angle_sigma_rad(fe, phi)) == pytest.approx(acc, rel=1e-9)
    # sigma ~ 1/phi (Eq. 6.7 with Eq. 6.9)
    assert float(A.angle_sigma_rad(fe, 2 * phi)) == pytest.approx(acc / 2, rel=1e-9)


def test_power_density_of_beacon_presets(fe) -> None:  # type: ignore[no-untyped-def]
    a = fe.beacons["A"]
    phi = float(A.power_density(a, 100.0))
    assert phi == pytest.approx(5.0 / (math.radians(18.0) ** 2 * 100.0**2))
    assert float(A.range_for_power_density(a, phi)) == pytest.approx(100.0)
