"""The reported 1-sigma of the angles against their measured spread, through the
core (orvs.dsp) on the link budget's time-domain front end (coloured noise: the
stage-1 low-pass leaves the 3rd and 5th harmonics less noise than the
fundamental, so a noise estimate pooled over harmonics understates sigma; it was
0.60 - 0.69 x the spread before the per-harmonic estimate).

N measurements: the spread's relative standard error is ~1/sqrt(2N) (4 % at
N = 300); the reported sigma's own noise averages out over the N. Tolerance
[0.85, 1.15]: ~3.5 standard errors plus the estimators' few-percent modelling
residue (harmonic cross terms; the rectified estimator's nonlinearity)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link_budget import sweep
from link_budget.frontend import load_frontend
from link_budget.timedomain import FrontEndModel
from orvs import dsp

N_MEAS = 300
SETTLE = 30  # frames: frequency acquisition and the noise smoothing's running mean


def sigma_over_spread(
    plan: str, estimator: str, variant: str, phi_w_m2: float, seed: int
) -> tuple[float, float, float]:
    """(reported RMS sigma / std of angle) for X and Y, and the median SNR_x."""
    fe = load_frontend()
    ax, ay = math.radians(3.0), math.radians(-2.0)
    model = FrontEndModel(
        fe, seed=seed, variant=variant, beacon_freq_offset=fe.beacon_clock.frequency_tolerance
    )
    core = dsp.Core(sweep.core_config(dsp, sweep.Config(plan, estimator, 1)))
    t0 = sweep.T0_NS
    rows = []
    for k in range(N_MEAS + SETTLE):
        _, m = core.acquire(lambda ch, t: model.sample(ch, t, ax, ay, phi_w_m2), t0)
        t0 = core.frame_end_ns + 1_000_000  # free-running beacon: phases vary
        if k >= SETTLE:
            assert m is not None and m.valid
            rows.append((m.angle_x, m.angle_y, m.sigma_x, m.sigma_y, m.snr_x))
    a = np.asarray(rows)
    rx = math.sqrt(np.mean(a[:, 2] ** 2)) / np.std(a[:, 0])
    ry = math.sqrt(np.mean(a[:, 3] ** 2)) / np.std(a[:, 1])
    return rx, ry, float(np.median(a[:, 4]))


# (variant, power density): SNR ~ 14 (near the detection threshold) and ~ 75
@pytest.mark.parametrize(
    ("variant", "phi", "snr_range"),
    [("excess", 6e-5, (9.0, 20.0)), ("thesis", 1e-4, (50.0, 110.0))],
)
@pytest.mark.parametrize("estimator", ["lockin", "rectified"])
@pytest.mark.parametrize("plan", ["thesis", "simultaneous"])
def test_reported_sigma_matches_spread(
    plan: str, estimator: str, variant: str, phi: float, snr_range: tuple[float, float]
) -> None:
    rx, ry, snr = sigma_over_spread(plan, estimator, variant, phi, seed=7)
    assert snr_range[0] < snr < snr_range[1]  # the SNR regime this case is about
    assert 0.85 < rx < 1.15, f"sigma_x / spread = {rx:.3f} at SNR {snr:.1f}"
    assert 0.85 < ry < 1.15, f"sigma_y / spread = {ry:.3f} at SNR {snr:.1f}"
