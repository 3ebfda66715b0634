"""Appendix 4.2 sensor models, each at its own rate."""

from __future__ import annotations

import numpy as np
import pytest

from orvs import geometry
from orvs_sim.aircraft import SensorConfig, simulate_sensors


def test_rates_latency_and_noise_levels(legs3):
    sd = simulate_sensors(legs3, SensorConfig(), seed=5)
    assert np.median(np.diff(sd.imu_t)) == pytest.approx(0.01)
    assert np.median(np.diff(sd.gps_t)) == pytest.approx(0.2)
    # GPS velocity is the truth at (log time - 0.1 s) plus 0.05/0.1 m/s noise.
    tm = sd.gps_t - 0.1
    v = np.stack([np.interp(tm, legs3.t, legs3.vel_ned[:, i]) for i in range(3)], axis=-1)
    err = sd.gps_vel - v
    assert np.std(err[:, 0]) == pytest.approx(0.05, rel=0.2)
    assert np.std(err[:, 2]) == pytest.approx(0.10, rel=0.2)
    # Gyro: 1 deg/sqrt(h) ARW at 100 Hz plus 12-bit quantisation over +/-5 rad/s.
    m = 2
    true = legs3.omega_b[: len(sd.imu_t) * m].reshape(-1, m, 3).mean(axis=1)
    e = sd.gyro - true - sd.gyro_bias
    arw = np.radians(1.0) / 60.0 / np.sqrt(0.01)
    lsb = 10.0 / 4096
    assert np.std(e) == pytest.approx(np.sqrt(arw**2 + lsb**2 / 12), rel=0.1)
    assert np.allclose(np.round(sd.gyro / lsb) * lsb, sd.gyro)
    # Accelerometer: 0.1 g.
    ea = sd.accel - legs3.specific_force_b[::m][: len(sd.imu_t)]
    assert np.std(ea) == pytest.approx(0.1 * 9.80665, rel=0.05)


def test_soft_and_hard_iron():
    from orvs_sim.aircraft import TruthConfig, simulate_truth

    tr = simulate_truth(TruthConfig(duration_s=20, wind_mps=0, pattern="legs"))
    a = ((1.1, 0.02, 0.0), (0.02, 0.95, 0.01), (0.0, 0.01, 1.02))
    b = (0.05, -0.02, 0.1)
    sd = simulate_sensors(tr, SensorConfig(mag_a=a, mag_b=b, scale=0.0), seed=1)
    hb = np.einsum(
        "nji,j->ni", geometry.quat_to_dcm(tr.q_nb[::2][: len(sd.mag_t)]), sd.mag_field_ned
    )
    assert np.allclose(sd.mag, hb @ np.asarray(a).T + b, atol=1e-12)


def test_clipping_is_flagged(legs3):
    sd = simulate_sensors(legs3, SensorConfig(accel_range_g=1.0), seed=2)
    assert sd.imu_clipped.mean() > 0.3  # 1 g full scale clips in flight
    assert np.all(np.abs(sd.accel) <= 9.80665 + 1e-9)
