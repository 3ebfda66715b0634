"""Time alignment of a separately recorded sensor stream to the autopilot clock.

Clock model: ``t_autopilot = offset + (1 + drift_ppm * 1e-6) * t_sensor``.

1. Coarse: cross-correlate "beacon predicted in view" (attitude + GPS + survey)
   with "valid measurement" on a 20 Hz grid (FFT), over every lag.
2. Fine: a grid search and then least squares of measured minus predicted
   angles over the valid measurements, in offset, drift and one constant angle
   offset per pass and axis (so GPS offsets and attitude biases do not pull the
   clock: within a straight pass they look like a time shift; the turbulence
   wiggles both streams share do not), robust (soft-L1) loss.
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

    fov = np.radians(survey.fov_half_deg)
    valid = (
        sensor.valid()
        & (np.abs(sensor.angle_x) < fov)
        & (np.abs(sensor.angle_y) < fov)
        & (np.maximum(sensor.sigma_x, sensor.sigma_y) <= np.radians(survey.max_sigma_deg))
    )
    if valid.sum() < survey.min_samples:
        raise OrvsError(
            f"{sensor_name}: only {int(valid.sum())} valid measurements: the beacon was never in view"
        )
    tg, gx, gy = _grid_prediction(att, pos, survey, rate_hz=100.0)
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

    # 2. fine fit: t_ap = c + (1 + d 1e-6)(t_s - t_ref), plus one constant angle
    # offset per pass and axis (GPS offsets move whole passes; the clock shows in
    # the turbulence wiggles both streams share)
    tv = ts[valid]
    mx, my = sensor.angle_x[valid], sensor.angle_y[valid]
    sx = np.hypot(sensor.sigma_x[valid], np.radians(0.05))
    sy = np.hypot(sensor.sigma_y[valid], np.radians(0.05))
    t_ref = float(np.mean(tv))
    pid = np.concatenate([[0], np.cumsum(np.diff(tv) > survey.max_gap_s)])
    k = int(pid[-1]) + 1
    cnt = np.bincount(pid, minlength=k).astype(float)

    def pred(x: ArrayF) -> tuple[ArrayF, ArrayF]:
        t_ap = x[0] + (1 + x[1] * 1e-6) * (tv - t_ref)
        px = np.interp(t_ap, tg, gx, left=np.nan, right=np.nan)
        py = np.interp(t_ap, tg, gy, left=np.nan, right=np.nan)
        return px, py

    def demeaned_cost(c: float) -> float:
        px, py = pred(np.array([c, 0.0]))
        tot = 0.0
        for m, p_, sg in ((mx, px, sx), (my, py, sy)):
            r = np.nan_to_num((m - p_) / sg, nan=30.0)
            r = r - (np.bincount(pid, r, minlength=k) / cnt)[pid]
            tot += float(np.sum(np.minimum(r * r, 900.0)))
        return tot

    c0 = t_ref + lag
    for span, stepc in ((0.6, 0.01), (0.012, 0.0005)):
        grid = np.arange(c0 - span, c0 + span + stepc / 2, stepc)
        c0 = float(grid[int(np.argmin([demeaned_cost(c) for c in grid]))])

    def fun(x: ArrayF) -> ArrayF:
        px, py = pred(x[:2])
        ox, oy = x[2 : 2 + k], x[2 + k :]
        r = np.concatenate([(mx - px - ox[pid]) / sx, (my - py - oy[pid]) / sy])
        return np.nan_to_num(
            r, nan=30.0
        )  # unpredicted samples: a constant, large (soft-L1) residual

    from scipy.sparse import lil_matrix

    n = len(tv)
    sp = lil_matrix((2 * n, 2 + 2 * k), dtype=int)
    sp[:, 0:2] = 1
    sp[np.arange(n), 2 + pid] = 1
    sp[n + np.arange(n), 2 + k + pid] = 1
    x0 = np.concatenate([[c0, 0.0], np.zeros(2 * k)])
    px0, py0 = pred(x0[:2])
    x0[2 : 2 + k] = np.bincount(pid, np.nan_to_num(mx - px0), minlength=k) / cnt
    x0[2 + k :] = np.bincount(pid, np.nan_to_num(my - py0), minlength=k) / cnt
    res = least_squares(
        fun, x0, jac_sparsity=sp.tocsr(), method="trf", loss="soft_l1", f_scale=3.0,
        x_scale=np.concatenate([[1e-3, 1.0], np.full(2 * k, 1e-3)]),
        diff_step=np.concatenate([[1e-10, 1e-3], np.full(2 * k, 1e-4)]),
    )  # fmt: skip
    px, py = pred(res.x[:2])
    px, py = px + res.x[2 : 2 + k][pid], py + res.x[2 + k :][pid]
    ok = np.isfinite(px) & np.isfinite(py)
    dx, dy = (mx - px)[ok], (my - py)[ok]
    rms = (
        float(np.degrees(np.sqrt(np.mean(np.concatenate([dx, dy]) ** 2))))
        if ok.any()
        else float("inf")
    )
    if ok.sum() < max(survey.min_samples, 0.5 * len(tv)) or rms > 1.0:
        raise OrvsError(
            f"{sensor_name}: no time alignment with {log_name} fits (best: {int(ok.sum())} of {len(tv)} valid "
            f"measurements predicted, residual {rms:.2f} deg RMS): the sensor log does not overlap the flight"
        )
    r = res.fun
    dof = max(len(r) - len(res.x), 1)
    chi2 = float(np.sum(r**2) / dof)
    rr = np.concatenate([dx, dy])
    rho = float(np.clip(np.corrcoef(rr[1:], rr[:-1])[0, 1], 0.0, 0.95)) if len(rr) > 10 else 0.0
    J = res.jac
    jtj = J.T @ J
    jtj = jtj.toarray() if hasattr(jtj, "toarray") else np.asarray(jtj)
    cov = np.linalg.pinv(jtj) * max(chi2, 1.0) * (1 + rho) / (1 - rho)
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
