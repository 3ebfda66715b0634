"""Heading and distance bounds of a beacon pair against a Monte Carlo of the
geometry, and the CLI that reports them."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from link_budget import pairgeom as PG


def test_nadir_geometry_is_exact() -> None:
    ang = PG.nadir_pair_angles(40.0, 10.0)
    s = float(PG.separation_rad(ang))
    assert math.degrees(s) == pytest.approx(2 * math.degrees(math.atan(5 / 40)), rel=1e-12)
    assert float(PG.distance_from_pair(s, 10.0)) == pytest.approx(40.0, rel=1e-12)


@pytest.mark.parametrize(
    ("height", "sigmas_deg"),
    [(40.0, (0.01, 0.01, 0.01, 0.01)), (60.0, (0.02, 0.005, 0.01, 0.03))],
)
def test_bounds_match_monte_carlo(height: float, sigmas_deg: tuple[float, ...]) -> None:
    base = 10.0
    ang = PG.nadir_pair_angles(height, base)
    sig = np.radians(sigmas_deg)
    b = PG.pair_bound(ang, sig, base)
    rng = np.random.default_rng(7)
    noisy = ang[None, :] + rng.standard_normal((40000, 4)) * sig[None, :]
    h = PG.image_heading_rad(noisy)
    d = PG.distance_from_pair(PG.separation_rad(noisy), base)
    # 40000 draws: a standard deviation to ~0.4 %
    assert math.degrees(float(np.std(h))) == pytest.approx(b.heading_sigma_deg, rel=0.02)
    assert float(np.std(d)) == pytest.approx(b.distance_sigma_m, rel=0.02)
    assert float(np.mean(d)) == pytest.approx(b.distance_m, rel=1e-3)
    # the small-angle form: sqrt(sy1^2 + sy2^2) / separation (cross-baseline sigmas)
    approx = math.degrees(math.hypot(sig[1], sig[3]) / math.radians(b.separation_deg))
    assert b.heading_sigma_deg == pytest.approx(approx, rel=0.02)
    # and distance: sigma_d / d = sigma_sep / sin(sep), sigma_sep from the along-baseline sigmas
    sep = math.radians(b.separation_deg)
    assert b.distance_sigma_percent == pytest.approx(
        100 * math.hypot(sig[0], sig[2]) / math.sin(sep), rel=0.03
    )


def test_cli_pair_json_and_field_of_view() -> None:
    run = [sys.executable, "-m", "orvs.cli", "link-budget", "pair"]
    r = subprocess.run([*run, "--json"], capture_output=True, text=True, check=True)
    obj = json.loads(r.stdout)
    assert obj["distance_m"] == pytest.approx(40.0, rel=1e-9)
    # through the core's joint fit (link_budget.pairbench.crosstalk): the target 0.01 deg
    assert 5e-4 < obj["crosstalk_deg"] <= 0.01
    assert obj["crosstalk"]["frequencies_hz"] == pytest.approx([489.597, 979.194], abs=1e-3)
    assert obj["crosstalk"]["clock_tolerance"] == 1e-4
    # ten times the 0.1 deg power density -> ten times less noise (noise-limited scaling)
    s1 = obj["beacons"][0]["sigma_deg"][1]
    assert s1 == pytest.approx(
        0.1
        * obj["phi_0p1deg_mw_m2"]
        / obj["beacons"][0]["power_density_mw_m2"]
        * math.cos(math.radians(obj["beacons"][0]["angle_deg"][0])) ** -1,
        rel=1e-6,
    )
    bad = subprocess.run([*run, "--baseline-m", "30"], capture_output=True, text=True)
    assert bad.returncode == 2 and "field of view" in bad.stderr and "Traceback" not in bad.stderr
