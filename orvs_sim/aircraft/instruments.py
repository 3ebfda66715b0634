"""Sensor error models of thesis Appendix 4.2, each sensor at its own rate.

- Gyro: mean body rate over each sample interval (a rate-integrating sample),
  sinusoidal zero-point drift, angular random walk, 12-bit quantisation over
  +/-5 rad/s, clipping flagged.
- Accelerometer: specific force sampled at the sample instant, 0.1 g white
  noise, 12-bit quantisation over +/-5 g, clipping flagged.
- Magnetometer: earth field in body axes through soft/hard iron ``A h + b``,
  a fixed zero-point error N(0, 0.005 G), 0.003 G white noise, saturation flagged.
- GPS: 5 Hz, measured at t_m and reported (logged) at t_m + latency (0.1 s),
  velocity noise 0.05/0.1 m/s (horizontal/vertical), position noise 0.5/1 m
  plus an optional random-walk drift and an optional slowly varying error, a
  first-order Gauss-Markov (Ornstein-Uhlenbeck) process: a single-frequency
  receiver's position error is dominated by such a correlated error, not by
  white noise (Soundy et al., "Comparison of Enhanced Noise Model Performance
  Based on Analysis of Civilian GPS Data", Sensors 20(21) 6050, 2020: an OU
  or autoregressive model fits stationary L1 GPS series far better than white
  noise; D. L. Wilson's 20-day Garmin 12XL test, erols.com/dlwilson/gpscorr.htm,
  shows the autocorrelation's knee near one minute).
- Beacon sensor: not here; every simulator uses the one beacon measurement
  model, :mod:`orvs_sim.beacon` (``simulate_beacon`` along a Truth).

Optional 2nd-order sensor dynamics (Appendix 4.2: 10 Hz, zeta 0.707) are off by
default: their 16 ms group delay is an unmodelled lag for the estimator.

Units: rad/s, m/s^2, gauss, m, m/s, s. Frames: body FRD, NED, sensor S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from orvs import geometry
from orvs.errors import OrvsError
from orvs_sim.aircraft.truth import G, Truth

ArrayF = npt.NDArray[np.float64]
ArrayB = npt.NDArray[np.bool_]


def earth_field_ned(
    total_gauss: float = 0.52, inclination_deg: float = 66.0, declination_deg: float = 0.0
) -> ArrayF:
    """Earth magnetic field in NED (gauss); defaults near Boulder, CO (thesis 7.1.3: 66 deg)."""
    i, d = math.radians(inclination_deg), math.radians(declination_deg)
    return total_gauss * np.array(
        [math.cos(i) * math.cos(d), math.cos(i) * math.sin(d), math.sin(i)]
    )


@dataclass(frozen=True)
class SensorConfig:
    """Appendix 4.2 'standard' error levels (override for the 1/4x, 4x cases)."""

    imu_rate_hz: float = 100.0
    gyro_arw_deg_rt_h: float = 1.0
    # Appendix 4.2 prints the drift amplitude as "1.7 rad/s^2", which cannot be a
    # rate bias; 0.17 mrad/s (35 deg/h, about twice the ADIS16448 in-run bias
    # stability that 4.2.5 bases the sensor set on) is used. Frequency 0.01 Hz.
    gyro_bias_amp_rad_s: float = 1.7e-4
    gyro_bias_hz: float = 0.01
    gyro_range_rad_s: float = 5.0
    accel_noise_g: float = 0.1
    accel_range_g: float = 5.0
    adc_bits: int = 12
    dynamics_hz: float | None = None  # gyro/accel 2nd-order response; None = off
    mag_rate_hz: float = 100.0
    mag_noise_gauss: float = 0.003
    mag_bias_sigma_gauss: float = 0.005
    mag_range_gauss: float = 4.0
    mag_a: tuple[tuple[float, ...], ...] | None = None  # soft iron (3x3); None = identity
    mag_b: tuple[float, float, float] | None = None  # hard iron (gauss)
    mag_field_ned: tuple[float, float, float] = tuple(earth_field_ned())  # type: ignore[assignment]
    gps_rate_hz: float = 5.0
    gps_latency_s: float = 0.1
    gps_vel_sigma_h: float = 0.05
    gps_vel_sigma_v: float = 0.10
    gps_pos_sigma_h: float = 0.5
    gps_pos_sigma_v: float = 1.0
    gps_drift_mps: float = 0.0  # random-walk position drift, rms rate (thesis 7.4: up to 0.4)
    gps_gm_sigma_h: float = 0.0  # slowly varying (Gauss-Markov) position error, 1-sigma (m)
    gps_gm_sigma_v: float = 0.0
    gps_gm_tau_s: float = 120.0  # its correlation time
    scale: float = 1.0  # multiplies every noise and drift level (Tables 4.1/4.2 columns)


@dataclass
class SensorData:
    """Simulated sensor records, each with its own timestamps (s)."""

    imu_t: ArrayF
    gyro: ArrayF  # (N, 3) rad/s
    accel: ArrayF  # (N, 3) m/s^2
    imu_clipped: ArrayB  # (N,) any axis at full scale
    mag_t: ArrayF
    mag: ArrayF  # (M, 3) gauss
    mag_saturated: ArrayB
    gps_t: ArrayF  # report (log) time; measured at gps_t - gps_latency_s
    gps_vel: ArrayF  # (K, 3) NED m/s
    gps_pos: ArrayF  # (K, 3) NED m
    gps_latency_s: float
    mag_field_ned: ArrayF
    gyro_bias: ArrayF  # (N, 3) true bias at imu_t
    mag_bias: ArrayF  # (3,) total additive error (hard iron + zero point)
    config: SensorConfig = field(default_factory=SensorConfig)


def _quantise(x: ArrayF, full_scale: float, bits: int) -> tuple[ArrayF, ArrayB]:
    lsb = 2.0 * full_scale / 2**bits
    lo, hi = -full_scale, full_scale - lsb
    clipped = np.any((x <= lo) | (x >= hi), axis=-1)
    return np.clip(np.round(x / lsb) * lsb, lo, hi), clipped


def decimation(truth: Truth, rate_hz: float) -> int:
    """Truth samples per sensor sample at rate_hz (an integer divisor, or OrvsError)."""
    m = truth.rate_hz / rate_hz
    if abs(m - round(m)) > 1e-6 or round(m) < 1:
        raise OrvsError(
            f"sensor rate {rate_hz} Hz: expected a divisor of the truth rate {truth.rate_hz:g} Hz"
        )
    return round(m)


def _dynamics(x: ArrayF, fs: float, fn: float | None) -> ArrayF:
    if fn is None:
        return x
    from scipy import signal

    w = 2 * math.pi * fn
    bz, az, _ = signal.cont2discrete(
        ([w * w], [1.0, 2 * 0.707 * w, w * w]), 1 / fs, method="bilinear"
    )
    return signal.lfilter(np.squeeze(bz), az, x, axis=0)


def simulate_sensors(truth: Truth, cfg: SensorConfig | None = None, seed: int = 0) -> SensorData:
    """Sensor records for ``truth`` with the Appendix 4.2 error models."""
    cfg = cfg or SensorConfig()
    rng = np.random.default_rng(seed)
    s = cfg.scale
    fs = truth.rate_hz
    r_nb = geometry.quat_to_dcm(truth.q_nb)

    # IMU.
    m = decimation(truth, cfg.imu_rate_hz)
    n = (len(truth.t) - 1) // m
    omega = _dynamics(truth.omega_b, fs, cfg.dynamics_hz)
    sf = _dynamics(truth.specific_force_b, fs, cfg.dynamics_hz)
    imu_t = truth.t[: n * m : m].copy()
    gyro_true = omega[: n * m].reshape(n, m, 3).mean(axis=1)
    dt = 1.0 / cfg.imu_rate_hz
    phase = rng.uniform(0, 2 * math.pi, 3)
    bias = (
        s
        * cfg.gyro_bias_amp_rad_s
        * np.sin(2 * math.pi * cfg.gyro_bias_hz * imu_t[:, None] + phase)
    )
    arw = s * math.radians(cfg.gyro_arw_deg_rt_h) / 60.0  # rad/sqrt(s)
    gyro = gyro_true + bias + rng.standard_normal((n, 3)) * (arw / math.sqrt(dt))
    gyro, gclip = _quantise(gyro, cfg.gyro_range_rad_s, cfg.adc_bits)
    accel = sf[: n * m : m] + rng.standard_normal((n, 3)) * (s * cfg.accel_noise_g * G)
    accel, aclip = _quantise(accel, cfg.accel_range_g * G, cfg.adc_bits)

    # Magnetometer.
    mm = decimation(truth, cfg.mag_rate_hz)
    idx = np.arange(0, len(truth.t), mm)
    h_ned = np.asarray(cfg.mag_field_ned, float)
    h_b = np.einsum("nji,j->ni", r_nb[idx], h_ned)
    a = np.eye(3) if cfg.mag_a is None else np.asarray(cfg.mag_a, float)
    b_hard = np.zeros(3) if cfg.mag_b is None else np.asarray(cfg.mag_b, float)
    zero_point = rng.standard_normal(3) * (s * cfg.mag_bias_sigma_gauss)
    mag = (
        h_b @ a.T
        + b_hard
        + zero_point
        + rng.standard_normal((len(idx), 3)) * (s * cfg.mag_noise_gauss)
    )
    msat = np.any(np.abs(mag) >= cfg.mag_range_gauss, axis=-1)
    mag = np.clip(mag, -cfg.mag_range_gauss, cfg.mag_range_gauss)

    # GPS: measured on a 5 Hz grid, logged `latency` later.
    t_end = float(truth.t[-1])
    t_meas = np.arange(rng.uniform(0, 1 / cfg.gps_rate_hz), t_end, 1 / cfg.gps_rate_hz)
    t_meas = t_meas[t_meas + cfg.gps_latency_s <= t_end]
    k = len(t_meas)
    vel = np.stack([np.interp(t_meas, truth.t, truth.vel_ned[:, i]) for i in range(3)], axis=-1)
    pos = np.stack([np.interp(t_meas, truth.t, truth.pos_ned[:, i]) for i in range(3)], axis=-1)
    vsig = s * np.array([cfg.gps_vel_sigma_h, cfg.gps_vel_sigma_h, cfg.gps_vel_sigma_v])
    psig = s * np.array([cfg.gps_pos_sigma_h, cfg.gps_pos_sigma_h, cfg.gps_pos_sigma_v])
    drift = np.cumsum(rng.standard_normal((k, 3)), axis=0) * (
        cfg.gps_drift_mps / math.sqrt(cfg.gps_rate_hz)
    )
    gps_vel = vel + rng.standard_normal((k, 3)) * vsig
    gps_pos = pos + rng.standard_normal((k, 3)) * psig + drift
    if cfg.gps_gm_sigma_h > 0 or cfg.gps_gm_sigma_v > 0:
        # drawn last: the other grades' streams are unchanged
        gsig = s * np.array([cfg.gps_gm_sigma_h, cfg.gps_gm_sigma_h, cfg.gps_gm_sigma_v])
        phi = math.exp(-1.0 / (cfg.gps_rate_hz * cfg.gps_gm_tau_s))
        e = rng.standard_normal((k, 3)) * gsig * math.sqrt(1 - phi * phi)
        e[0] = rng.standard_normal(3) * gsig
        from scipy.signal import lfilter

        gps_pos = gps_pos + lfilter([1.0], [1.0, -phi], e, axis=0)

    return SensorData(
        imu_t=imu_t,
        gyro=gyro,
        accel=accel,
        imu_clipped=gclip | aclip,
        mag_t=truth.t[idx].copy(),
        mag=mag,
        mag_saturated=msat,
        gps_t=t_meas + cfg.gps_latency_s,
        gps_vel=gps_vel,
        gps_pos=gps_pos,
        gps_latency_s=cfg.gps_latency_s,
        mag_field_ned=h_ned,
        gyro_bias=bias,
        mag_bias=b_hard + zero_point,
        config=cfg,
    )
