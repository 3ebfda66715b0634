"""An attitude estimate with a known error: what an autopilot would log.

Error model (Euler angles, rad, added to the truth's roll/pitch/yaw):
constant bias + first-order Gauss-Markov drift (slow wander, time constant
``drift_tau_s``) + fast noise. The noise is Gauss-Markov too (``noise_tau_s``,
a fraction of a second): a filter's estimate is smooth between samples, and
white noise at the log's sample instants would make interpolated attitudes
look better between samples than at them (which biases a clock fit). The
truth is the synthetic flight's (:mod:`orvs_sim.aircraft`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from orvs.geometry import euler_from_quat, quat_from_euler

ArrayF = npt.NDArray[np.float64]


@dataclass(frozen=True)
class AttitudeErrorModel:
    bias_roll_deg: float = 0.3
    bias_pitch_deg: float = -0.2
    bias_yaw_deg: float = 0.0
    noise_deg: float = (
        0.01  # fast Gauss-Markov, per axis (yaw 3x): gyro integration is precise short-term
    )
    noise_tau_s: float = 0.1
    drift_deg: float = 0.05  # Gauss-Markov 1-sigma, per axis (yaw 3x)
    drift_tau_s: float = 60.0


def gauss_markov(n: int, dt: float, sigma: float, tau: float, rng: np.random.Generator) -> ArrayF:
    """Stationary first-order Gauss-Markov sequence (n samples, step dt)."""
    from scipy.signal import lfilter

    a = float(np.exp(-dt / tau))
    w = rng.standard_normal(n) * sigma * np.sqrt(1 - a * a)
    w[0] = rng.standard_normal() * sigma
    return lfilter([1.0], [1.0, -a], w)


def attitude_estimate(
    t: ArrayF, q_true: ArrayF, model: AttitudeErrorModel, seed: int = 0
) -> tuple[ArrayF, ArrayF]:
    """(q_est [n, 4], euler error [n, 3] rad: roll, pitch, yaw) at times ``t``."""
    rng = np.random.default_rng(seed)
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    r, p, y = euler_from_quat(q_true)
    bias = np.radians([model.bias_roll_deg, model.bias_pitch_deg, model.bias_yaw_deg])
    scale = np.array([1.0, 1.0, 3.0])
    err = np.empty((n, 3))
    for k in range(3):
        err[:, k] = (
            bias[k]
            + gauss_markov(n, dt, np.radians(model.drift_deg) * scale[k], model.drift_tau_s, rng)
            + gauss_markov(n, dt, np.radians(model.noise_deg) * scale[k], model.noise_tau_s, rng)
        )
    return quat_from_euler(r + err[:, 0], p + err[:, 1], y + err[:, 2]), err
