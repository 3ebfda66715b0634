"""Dryden turbulence (MIL-F-8785C, low altitude) as time series.

Linear gust velocities (u along the mean wind, v across it, w down) and the
roll-rate gust p, generated from white noise through the Dryden shaping filters
at the aircraft's airspeed (frozen turbulence, Taylor's hypothesis). Each
channel is scaled so its standard deviation is the MIL-F-8785C intensity.
Units: m/s, rad/s; frames: wind axes (x along the mean wind, z down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FT = 0.3048


@dataclass(frozen=True)
class DrydenParams:
    sigma_u: float  # m/s
    sigma_v: float
    sigma_w: float
    sigma_p: float  # rad/s
    l_u: float  # m
    l_v: float
    l_w: float


def dryden_params(wind20_mps: float, altitude_m: float, span_m: float = 1.4) -> DrydenParams:
    """Low-altitude (< 1000 ft) intensities and scale lengths (MIL-F-8785C).

    wind20_mps: mean wind at 20 ft (m/s); the thesis's mean wind speed is used.
    """
    h_ft = max(altitude_m / FT, 10.0)
    k = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * wind20_mps
    sigma_uv = sigma_w / k**0.4
    l_w = h_ft * FT
    l_uv = h_ft / k**1.2 * FT
    sigma_p = 1.9 * sigma_w / np.sqrt(l_w * span_m)
    return DrydenParams(sigma_uv, sigma_uv, sigma_w, float(sigma_p), l_uv, l_uv, l_w)


def _shaped(
    b_s: npt.ArrayLike,
    a_s: npt.ArrayLike,
    n: int,
    dt: float,
    sigma: float,
    rng: np.random.Generator,
) -> npt.NDArray[np.float64]:
    """White noise through continuous H(s) = b(s)/a(s) (bilinear), scaled to std sigma."""
    from scipy import signal

    if sigma <= 0.0 or n == 0:
        return np.zeros(n)
    bz, az, _ = signal.cont2discrete((b_s, a_s), dt, method="bilinear")
    bz = np.atleast_1d(np.squeeze(bz))
    # Variance of the filtered unit white noise from the impulse response energy.
    imp = signal.lfilter(bz, az, np.r_[1.0, np.zeros(min(200000, 20 * n + 1000))])
    gain = float(np.sqrt(np.sum(imp * imp)))
    x = signal.lfilter(bz, az, rng.standard_normal(n))
    return x * (sigma / gain)


def dryden_series(
    n: int,
    dt: float,
    airspeed_mps: float,
    params: DrydenParams,
    rng: np.random.Generator,
    span_m: float = 1.4,
) -> npt.NDArray[np.float64]:
    """Gust series (n, 4): u, v, w (m/s, wind axes) and p (rad/s)."""
    v = max(airspeed_mps, 1.0)
    tu, tv, tw = params.l_u / v, params.l_v / v, params.l_w / v
    tp = 4.0 * span_m / (np.pi * v)
    u = _shaped([1.0], [tu, 1.0], n, dt, params.sigma_u, rng)
    vv = _shaped([np.sqrt(3.0) * tv, 1.0], [tv * tv, 2 * tv, 1.0], n, dt, params.sigma_v, rng)
    w = _shaped([np.sqrt(3.0) * tw, 1.0], [tw * tw, 2 * tw, 1.0], n, dt, params.sigma_w, rng)
    p = _shaped([1.0], [tp, 1.0], n, dt, params.sigma_p, rng)
    return np.stack([u, vv, w, p], axis=-1)
