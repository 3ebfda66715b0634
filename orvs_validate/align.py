"""Time alignment of a separately recorded sensor stream to the autopilot clock.

Clock model: ``t_autopilot = offset + (1 + drift_ppm * 1e-6) * t_sensor``.

1. Coarse: cross-correlate "beacon predicted in view" (attitude + GPS + survey)
   with "valid measurement" on a 20 Hz grid (FFT), over every lag.
2. Fine: least squares of measured minus predicted angles over the valid
   measurements, in offset, drift and one constant angle offset per axis (so
   an attitude bias does not pull the clock), robust (soft-L1) loss.
The uncertainty is the Gauss-Newton covariance scaled by the reduced
chi-square and the residuals' lag-1 autocorrelation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from orvs.errors import OrvsError
from orvs_validate.flightlog import AttitudeSeries, PositionSeries, SensorSeries
from orvs_validate.predict import make_track, predict_angles
from orvs_validate.survey import Survey

ArrayF = npt.NDArray[np.float64]


@dataclass
class Alignment:
    method: str  # "shared clock", "survey", "estimated"
    offset_s: float
    drift_ppm: float
    offset_sigma_s: float = 0.0
    drift_sigma_ppm: float = 0.0
    residual_rms_deg: float = float("nan")
    n_used: int = 0

    def to_autopilot(self, t_sensor: ArrayF) -> ArrayF:
        return self.offset_s + (1.0 + self.drift_ppm * 1e-6) * np.asarray(t_sensor, float)


def _grid_prediction(
    att: AttitudeSeries, pos: PositionSeries, survey: Survey, rate_hz: float
) -> tuple[ArrayF, ArrayF, ArrayF]:
    t0 = max(att.t[0], pos.t[0] - survey.gps_latency_s)
    t1 = min(att.t[-1], pos.t[-1] - survey.gps_latency_s)
    if t1 - t0 < 1.0:
        raise OrvsError(
            "attitude and position series do not overlap in time: nothing to align against"
        )
    tg = np.arange(t0, t1, 1.0 / rate_hz)
    tr = make_track(att, pos, survey, tg)
    ax, ay, _ = predict_angles(tr.q, tr.p_ant, survey)
    ax[~tr.ok] = np.nan
    ay[~tr.ok] = np.nan
    return tg, ax, ay


def estimate_alignment(
    sensor: SensorSeries,
    att: AttitudeSeries,
    pos: PositionSeries,
    survey: Survey,
    sensor_name: str = "sensor log",
    log_name: str = "flight log",
) -> Alignment:
    from scipy.optimize import least_squares
    from scipy.signal import fftconvolve

    valid = sensor.valid()
    if valid.sum() < survey.min_samples:
        raise OrvsError(
            f"{sensor_name}: only {int(valid.sum())} valid measurements: the beacon was never in view"
        )
    tg, gx, gy = _grid_prediction(att, pos, survey, rate_hz=100.0)
    fov = np.radians(survey.fov_half_deg)
    inview = np.isfinite(gx) & (np.abs(gx) < fov) & (np.abs(gy) < fov)

    # 1. coarse lag on a 20 Hz grid
    dt = 0.05
    ts = sensor.t
    span_s = (ts[0], ts[-1])
    n_a = int((tg[-1] - tg[0]) / dt) + 1
    n_s = int((span_s[1] - span_s[0]) / dt) + 1
    a = np.zeros(n_a)
    ia = ((tg[inview] - tg[0]) / dt).astype(int)
    a[ia] = 1.0
    s = np.zeros(n_s)
    s[((ts[valid] - span_s[0]) / dt).astype(int)] = 1.0
    a -= a.mean()
    s -= s.mean()
    xc = fftconvolve(a, s[::-1], mode="full")  # xc[k] peaks at lag (k - (n_s - 1)) samples
    k = int(np.argmax(xc))
    lag = (k - (n_s - 1)) * dt + tg[0] - span_s[0]  # t_ap ~= t_s + lag

    # 2. fine fit: t_ap = c + (1 + d 1e-6)(t_s - t_ref), plus angle offsets
    tv = ts[valid]
    mx, my = sensor.angle_x[valid], sensor.angle_y[valid]
    sx = np.hypot(sensor.sigma_x[valid], np.radians(0.05))
    sy = np.hypot(sensor.sigma_y[valid], np.radians(0.05))
    t_ref = float(np.mean(tv))

    def pred(x: ArrayF) -> tuple[ArrayF, ArrayF]:
        t_ap = x[0] + (1 + x[1] * 1e-6) * (tv - t_ref)
        px = np.interp(t_ap, tg, gx, left=np.nan, right=np.nan)
        py = np.interp(t_ap, tg, gy, left=np.nan, right=np.nan)
        return px + x[2], py + x[3]

    def fun(x: ArrayF) -> ArrayF:
        px, py = pred(x)
        r = np.concatenate([(mx - px) / sx, (my - py) / sy])
        return np.nan_to_num(
            r, nan=30.0
        )  # unpredicted samples: a constant, large (soft-L1) residual

    x0 = np.array([t_ref + lag, 0.0, 0.0, 0.0])
    # refine the coarse lag on the angles before the local fit (+/- 0.3 s, 10 ms steps)
    best = min(
        np.arange(-0.3, 0.301, 0.01),
        key=lambda d: float(np.sum(np.minimum(fun(x0 + np.array([d, 0.0, 0.0, 0.0])) ** 2, 900))),
    )
    x0[0] += best
    res = least_squares(
        fun,
        x0,
        method="trf",
        loss="soft_l1",
        f_scale=3.0,
        x_scale=[0.01, 1.0, 1e-3, 1e-3],
        diff_step=[1e-9, 1e-3, 1e-4, 1e-4],
    )
    px, py = pred(res.x)
    ok = np.isfinite(px) & np.isfinite(py)
    dx, dy = (mx - px)[ok], (my - py)[ok]
    rms = (
        float(np.degrees(np.sqrt(np.mean(np.concatenate([dx, dy]) ** 2))))
        if ok.any()
        else float("inf")
    )
    if ok.sum() < max(survey.min_samples, 0.5 * len(tv)) or rms > 2.0:
        raise OrvsError(
            f"{sensor_name}: no time alignment with {log_name} fits (best: {int(ok.sum())} of {len(tv)} valid "
            f"measurements predicted, residual {rms:.2f} deg RMS): the sensor log does not overlap the flight"
        )
    r = res.fun
    dof = max(len(r) - 4, 1)
    chi2 = float(np.sum(r**2) / dof)
    rr = np.concatenate([dx, dy])
    rho = float(np.clip(np.corrcoef(rr[1:], rr[:-1])[0, 1], 0.0, 0.95)) if len(rr) > 10 else 0.0
    J = res.jac
    cov = np.linalg.pinv(J.T @ J) * max(chi2, 1.0) * (1 + rho) / (1 - rho)
    c, d = float(res.x[0]), float(res.x[1])
    # offset at t_sensor = 0: c - (1 + d) t_ref; its variance from c and d
    g = np.array([1.0, -t_ref * 1e-6])
    var_off = float(g @ cov[:2, :2] @ g)
    return Alignment(
        method="estimated",
        offset_s=c - (1 + d * 1e-6) * t_ref,
        drift_ppm=d,
        offset_sigma_s=float(np.sqrt(max(var_off, 0.0))),
        drift_sigma_ppm=float(np.sqrt(max(cov[1, 1], 0.0))),
        residual_rms_deg=rms,
        n_used=int(ok.sum()),
    )
