"""One validation: measured vs predicted beacon angles, pass by pass, with the
thesis 7.4 bands and the bound on the attitude error the data supports.

Per sample i (axis x: body x-z plane, mostly pitch; axis y: y-z plane, roll):
    d_i = measured_i - predicted_i = e_i (attitude error) + n_i (sensor) + g_i (GPS)
so |e_i| <= |d_i| + sigma_i + G_i with sigma_i the sensor 1-sigma (from SNR)
and G_i the GPS band. The pass bound is the largest such value over the pass,
the flight bound the largest over passes (the thesis's "<= 0.9 deg").

Three ways to handle the GPS, all reported (G through the pass geometry,
|d angle / d position| in the worst direction):
- ``raw``: GPS as logged; G = drift rate x pass duration + 2 x the GPS's
  absolute 1-sigma (``gps.offset_sigma_m``);
- ``thesis`` (the headline, Fig. 7.9 - 7.11): per-pass most-likely GPS drift
  (offset) removed, G = drift rate x pass duration (the thesis's band). With a
  GPS that does not drift (drift rate 0, RTK) nothing is removed and G is the
  absolute 2-sigma. Removing a per-pass offset also removes any constant
  attitude error from d, so this bound leans on the band covering it, as the
  thesis's does;
- ``estimated``: offsets fitted jointly with roll/pitch biases, G = 2-sigma of
  the fitted offsets;
- ``raw_fixed_band``: GPS as logged with only the thesis's drift-rate band
  (no absolute term): for comparison, not a valid bound once the GPS has drifted.
What the per-pass drift estimate buys over the fixed band alone: raw - thesis.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import numpy.typing as npt

from orvs.errors import OrvsError
from orvs.flightlog import AttitudeSeries, PositionSeries, SensorSeries
from orvs.survey import Survey
from orvs_validate import beacons as beacons_mod
from orvs_validate import predict
from orvs_validate.align import Alignment
from orvs_validate.bound import K_SIGMA, Verdict, fitted_gps, verdict
from orvs_validate.expected_sigma import link_budget_sigma
from orvs_validate.fit import FitResult, joint_fit, per_pass_offsets
from orvs_validate.passes import find_passes
from orvs_validate.predict import apply_bias, make_track, position_jacobian, predict_angles

ArrayF = npt.NDArray[np.float64]
MODES = ("raw", "raw_fixed_band", "thesis", "estimated")
D = np.degrees


@dataclass
class AxisStats:
    mean_deg: float
    rms_deg: float
    max_abs_deg: float
    frac_outside_dotted: float  # |d| > sigma + G
    frac_outside_solid: float  # |d| > sigma + G + expected accuracy
    bound_deg: float


@dataclass
class PassResult:
    index: int
    t0: float
    t1: float
    duration_s: float
    n: int
    min_range_m: float
    height_m: float
    sensor_sigma_deg: tuple[float, float]  # median over the pass, x and y
    link_budget_sigma_deg: float  # median at the pass's ranges (nan if unavailable)
    gps_band_deg: dict[str, tuple[float, float]]  # mode -> median band x, y
    offset_thesis_m: tuple[float, float, float]
    offset_joint_m: tuple[float, float, float]
    offset_joint_sigma_m: tuple[float, float, float]
    stats: dict[str, dict[str, AxisStats]]  # mode -> "x"/"y" -> stats
    bound_deg: dict[str, float]  # mode -> max over axes
    # several beacons in the pass: the heading (yaw) difference estimate minus
    # beacons from this pass alone (bias and GPS offset of the pass), deg, and
    # its K-sigma band; None with one beacon (yaw not observed in one pass)
    yaw_diff_deg: tuple[float, float] | None = None


@dataclass
class Samples:
    """Per-measurement arrays of the passes (for plots and the replay)."""

    t: ArrayF
    pass_id: npt.NDArray[np.int64]
    mx: ArrayF
    my: ArrayF
    sx: ArrayF
    sy: ArrayF
    lb_sigma: ArrayF
    pred: dict[str, tuple[ArrayF, ArrayF]]
    band: dict[str, tuple[ArrayF, ArrayF]]
    q: ArrayF
    p_ant: ArrayF
    rng: ArrayF
    verdict: dict[str, ArrayF] = field(
        default_factory=dict
    )  # per-sample estimate, sd, bound (n, 2)
    beacon_id: npt.NDArray[np.int64] | None = None  # surveyed id of each sample's beacon


@dataclass
class Analysis:
    attitude_source: str
    position_source: str
    alignment: Alignment
    passes: list[PassResult]
    dropped_runs: int
    n_measurements: int
    n_valid: int
    fit_joint: FitResult
    fit_thesis: FitResult
    bound_deg: dict[str, float]
    expected_deg: tuple[float, float]  # outer band for x (pitch) and y (roll)
    samples: Samples
    verdict: Verdict
    notes: list[str] = field(default_factory=list)
    # surveyed beacon id -> measurements, valid, used (in the passes) and passes seen
    per_beacon: dict[int, dict[str, int]] = field(default_factory=dict)

    def summary(self) -> dict[str, object]:
        """Everything but the per-sample arrays, JSON-ready."""
        fj = self.fit_joint
        fb = self.bound_deg
        return {
            "verdict": self.verdict.as_dict(),
            "attitude_source": self.attitude_source,
            "position_source": self.position_source,
            "alignment": asdict(self.alignment),
            "n_measurements": self.n_measurements,
            "n_valid": self.n_valid,
            "n_used": len(self.samples.t),
            "n_passes": len(self.passes),
            "dropped_short_runs": self.dropped_runs,
            # the thesis 7.4 figure and its variants, per MODES: comparisons, not the verdict
            # (the thesis figure removes a constant bias with the per-pass offset)
            "comparison_figures_deg": fb,
            # what removing the per-pass most-likely drift gains over the fixed band alone
            "bound_tightening_deg": fb["raw"] - fb["thesis"],
            # the same against the raw GPS with only the thesis's drift-rate band
            "bound_tightening_vs_fixed_band_deg": fb["raw_fixed_band"] - fb["thesis"],
            "roll_bias_deg": D(fj.roll_bias),
            "roll_bias_sigma_deg": D(fj.roll_bias_sigma),
            "pitch_bias_deg": D(fj.pitch_bias),
            "pitch_bias_sigma_deg": D(fj.pitch_bias_sigma),
            "yaw_bias_deg": D(fj.yaw_bias),
            "yaw_bias_sigma_deg": D(fj.yaw_bias_sigma),
            "fit": {
                "chi2_red": fj.chi2_red,
                "residual_lag1_autocorrelation": fj.rho,
                "converged": fj.success,
                "error_floor_deg": fj.floor_deg,
                "inflation": fj.inflation,
            },
            "expected_deg": {"x_pitch": self.expected_deg[0], "y_roll": self.expected_deg[1]},
            "passes": [asdict(p) for p in self.passes],
            "per_beacon": {str(k): v for k, v in self.per_beacon.items()},
            "notes": self.notes,
        }


def _check_beacon_near(pos: PositionSeries, survey: Survey) -> None:
    """A beacon far outside the flight is a survey error, not a log error: say so."""
    p = predict.position_ned(pos, survey)
    ok = predict.plausible_fixes(pos.t, p)
    if ok.sum() < 2:
        return
    h = p[ok, :2]
    dist = float(np.min(np.hypot(h[:, 0], h[:, 1])))
    extent = float(np.max(np.hypot(*(h - np.median(h, axis=0)).T)))
    if dist > max(2.0 * extent, 1000.0):
        raise OrvsError(
            f"{survey.path}: beacon is {dist / 1000:.1f} km from the flight (which spans "
            f"{extent:.0f} m): check beacon.lat_deg/lon_deg"
        )


def _timing_sigma(t: ArrayF, pid: npt.NDArray[np.int64], pred: ArrayF, al: Alignment) -> ArrayF:
    """1-sigma (n, 2) rad of the angles from the clock alignment's uncertainty:
    the predicted angle's rate within its pass x the time 1-sigma at t."""
    sig_t = np.hypot(al.offset_sigma_s, al.drift_sigma_ppm * 1e-6 * t)
    if not np.any(sig_t > 0):
        return np.zeros((len(t), 2))
    rate = np.zeros((len(t), 2))
    for k in np.unique(pid):
        m = np.flatnonzero(pid == k)
        if len(m) > 1:
            rate[m] = np.gradient(np.nan_to_num(pred[m]), t[m], axis=0)
    return np.abs(rate) * sig_t[:, None]


def _spans(t: ArrayF, join_s: float = 2.0, most: int = 5) -> str:
    """'t0-t1 s, ...' for the runs of times ``t`` (sorted), at most ``most``."""
    if len(t) == 0:
        return ""
    brk = np.flatnonzero(np.diff(t) > join_s) + 1
    runs = [(r[0], r[-1]) for r in np.split(t, brk)]
    txt = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in runs[:most])
    return txt + (f" and {len(runs) - most} more" if len(runs) > most else "")


def _vec3(v: ArrayF) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _stats(d: ArrayF, s: ArrayF, g: ArrayF, expected: float) -> AxisStats:
    a = np.abs(d)
    return AxisStats(
        mean_deg=float(D(np.mean(d))),
        rms_deg=float(D(np.sqrt(np.mean(d * d)))),
        max_abs_deg=float(D(np.max(a))),
        frac_outside_dotted=float(np.mean(a > s + g)),
        frac_outside_solid=float(np.mean(a > s + g + np.radians(expected))),
        bound_deg=float(D(np.max(a + s + g))),
    )


def analyse(
    sensor: SensorSeries,
    att: AttitudeSeries,
    pos: PositionSeries,
    survey: Survey,
    alignment: Alignment,
    sensor_name: str = "sensor",
) -> Analysis:
    """``sensor.t`` must already be on the autopilot clock."""
    notes: list[str] = []
    valid = sensor.valid()
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise OrvsError(
            f"{sensor_name}: none of {len(sensor)} ORVS measurements is valid: the beacon was never in view"
        )
    _check_beacon_near(pos, survey)
    track = make_track(att, pos, survey, sensor.t)
    # several beacons (issue 14): each measurement predicts its own beacon, by id
    bidx, unmatched = beacons_mod.match(sensor, survey)
    if unmatched:
        notes.append(
            "measurements of beacon ids not in the survey are not used: "
            + ", ".join(f"id {i}: {n}" for i, n in unmatched.items())
        )
    n_beacons = len(survey.beacons)
    if n_beacons > 1:
        track.p_ant = track.p_ant - beacons_mod.beacon_ned(survey)[np.maximum(bidx, 0)]
    # measurements outside the housing's field of view are not used (the thesis
    # saw its one excursion at the edge of the calibrated view)
    fov = np.radians(survey.fov_half_deg)
    inside = (np.abs(sensor.angle_x) < fov) & (np.abs(sensor.angle_y) < fov)
    # and a measurement whose own 1-sigma is larger than max_sigma_deg cannot
    # speak to a sub-degree attitude error (weak signal at the edge of the beam)
    sharp = np.maximum(sensor.sigma_x, sensor.sigma_y) <= np.radians(survey.max_sigma_deg)
    usable = valid & track.ok & inside & sharp & (bidx >= 0)
    if not usable.any():
        raise OrvsError(
            f"{sensor_name}: {n_valid} valid measurements, but none while the log has both attitude and "
            "position: the sensor stream does not overlap the flight"
        )
    for what, gap, limit in (
        ("attitude", track.attitude_gap, "MAX_ATTITUDE_GAP_S"),
        ("GPS position", track.position_gap, "MAX_GPS_GAP_S"),
    ):
        hit = valid & gap if gap is not None else np.zeros(len(valid), bool)
        if hit.any():
            notes.append(
                f"{int(hit.sum())} valid measurements fall in {what} gaps longer than "
                f"{getattr(predict, limit)} s ({_spans(sensor.t[hit])}): not interpolated, not used"
            )
    lost = int((valid & ~track.ok).sum())
    if lost:
        notes.append(
            f"{lost} valid measurements fall outside the attitude/GPS coverage and are not used"
        )
    passes, dropped = find_passes(sensor.t, usable, survey.max_gap_s, survey.min_samples)
    bad_t = track.rejected_fix_t
    if bad_t is not None and len(bad_t):
        near = predict.MAX_GPS_GAP_S
        touch = [p.index for p in passes if np.any((bad_t >= p.t0 - near) & (bad_t <= p.t1 + near))]
        notes.append(
            f"{len(bad_t)} GPS fixes rejected as impossible motion (NaN, zero fix, or beyond "
            f"{predict.MAX_SPEED_MPS:g} m/s / {predict.MAX_CLIMB_MPS:g} m/s climb from their "
            f"neighbours) at {_spans(np.sort(bad_t))}; passes touched: "
            + (", ".join(map(str, touch)) if touch else "none")
        )
    if not passes:
        raise OrvsError(
            f"{sensor_name}: valid measurements never form a pass of >= {survey.min_samples} samples "
            f"(gaps <= {survey.max_gap_s} s): the beacon was never in view long enough"
        )
    idx = np.concatenate([p.idx for p in passes])
    pid = np.concatenate([np.full(len(p.idx), p.index) for p in passes])
    # within a pass, one beacon's samples after another's (each in time order):
    # the within-pass averages of the verdict run over one beacon at a time
    order = np.lexsort((bidx[idx], pid))
    idx, pid = idx[order], pid[order]
    bid = bidx[idx]
    sids = np.array([b.id for b in survey.beacons], np.int64)
    run_id = pid * n_beacons + bid
    t = sensor.t[idx]
    q, p_ant = track.q[idx], track.p_ant[idx]
    mx, my = sensor.angle_x[idx], sensor.angle_y[idx]
    # sensor 1-sigma from the measured SNR; never below 0.01 deg (calibration residual)
    floor = np.radians(0.01)
    sx = np.maximum(sensor.sigma_x[idx], floor)
    sy = np.maximum(sensor.sigma_y[idx], floor)
    k = len(passes)

    px0, py0, rng = predict_angles(q, p_ant, survey)
    jac = position_jacobian(q, p_ant, survey)  # (n, 2, 3) rad/m
    jn = np.linalg.norm(jac, axis=2)  # worst-direction sensitivity, (n, 2)
    dur = np.array([p.duration for p in passes])[pid]
    # the GPS keeps drifting within a pass (drift rate x time from the pass
    # centre, through the geometry): an error the per-pass offset cannot take
    # out, so it weighs the fit (without it the fit reads bias from that drift)
    mid = np.array([(p.t0 + p.t1) / 2 for p in passes])[pid]
    wander = jn * (survey.gps_drift_rate_mps * np.abs(t - mid))[:, None]
    fsx, fsy = np.hypot(sx, wander[:, 0]), np.hypot(sy, wander[:, 1])
    fit_t = per_pass_offsets(q, p_ant, mx, my, fsx, fsy, pid, k, survey)
    # the full error model (t given): per-pass offset and drift, the GPS's per-fix
    # error and the estimate's wander, on the sensor's own noise (orvs_validate.error_model)
    fit_j = joint_fit(q, p_ant, mx, my, fsx, fsy, pid, k, survey, noise=np.stack([sx, sy], -1), t=t)
    drifting = survey.gps_drift_rate_mps > 0
    if drifting:
        pxt, pyt, _ = predict_angles(q, p_ant, survey, fit_t.offsets[pid])
    else:  # a GPS that does not drift (RTK): no per-pass drift to remove
        pxt, pyt = px0, py0
        fit_t.offsets[:] = 0.0
    pxj, pyj, _ = predict_angles(q, p_ant, survey, fit_j.offsets[pid])
    qb = apply_bias(q, fit_j.roll_bias, fit_j.pitch_bias, fit_j.yaw_bias)
    pxb, pyb, _ = predict_angles(qb, p_ant, survey, fit_j.offsets[pid])
    timing = _timing_sigma(t, pid, np.stack([px0, py0], -1), alignment)
    if np.any(timing > 0):
        # a clock error is a time shift: it moves the angles by their rate, the
        # same way on every pass (the beacon sweeps the view front to back), so
        # the bias takes the mean of it (x: pitch, y: roll)
        fit_j.pitch_bias_sigma = float(np.hypot(fit_j.pitch_bias_sigma, abs(np.mean(timing[:, 0]))))
        fit_j.roll_bias_sigma = float(np.hypot(fit_j.roll_bias_sigma, abs(np.mean(timing[:, 1]))))
    verd, verd_arrays = verdict(
        t=t,
        pass_id=run_id,
        d_raw=np.stack([mx - px0, my - py0], -1),
        resid=np.stack([mx - pxb, my - pyb], -1),
        jac_pos=jac,
        wander=wander,
        fit=fit_j,
        gps_sigma_m=survey.gps_offset_sigma_m,
        expected_deg={"roll": survey.expected_roll_deg, "pitch": survey.expected_pitch_deg},
        n_pass=k,
        timing=timing,
        gps_fit=fitted_gps(fit_j, t, pid, bid),
        gps_noise_m=survey.gps_noise_m,
    )

    g_drift = jn * (survey.gps_drift_rate_mps * dur)[:, None]  # the thesis's fixed band
    g_abs = jn * (2.0 * survey.gps_offset_sigma_m)  # GPS absolute error (2-sigma of its grade)
    g_thesis = g_drift if drifting else g_abs
    g_raw = g_drift + g_abs
    # estimated: 2-sigma of the fitted offsets through the geometry
    osig = fit_j.offset_sigma[pid]
    g_est = 2.0 * np.sqrt(np.einsum("nak,nk->na", jac**2, osig**2))
    lb = link_budget_sigma(survey, rng)

    pred = {
        "raw": (px0, py0),
        "raw_fixed_band": (px0, py0),
        "thesis": (pxt, pyt),
        "estimated": (pxj, pyj),
    }
    band = {
        "raw": (g_raw[:, 0], g_raw[:, 1]),
        "raw_fixed_band": (g_drift[:, 0], g_drift[:, 1]),
        "thesis": (g_thesis[:, 0], g_thesis[:, 1]),
        "estimated": (g_est[:, 0], g_est[:, 1]),
    }
    exp_x, exp_y = survey.expected_pitch_deg, survey.expected_roll_deg
    results: list[PassResult] = []
    finite = np.ones(len(t), bool)
    for (ppx, ppy), (gx, gy) in zip(pred.values(), band.values(), strict=True):
        finite &= np.isfinite(ppx) & np.isfinite(ppy) & np.isfinite(gx) & np.isfinite(gy)
    for p in passes:
        m = (pid == p.index) & finite
        if m.sum() < survey.min_samples:
            notes.append(
                f"pass {p.index} at {p.t0:.1f} s dropped: no usable prediction (fit diverged or beacon behind)"
            )
            continue
        stats: dict[str, dict[str, AxisStats]] = {}
        bounds: dict[str, float] = {}
        for mode in MODES:
            (ppx, ppy), (gx, gy) = pred[mode], band[mode]
            sxm = _stats((mx - ppx)[m], sx[m], gx[m], exp_x)
            sym = _stats((my - ppy)[m], sy[m], gy[m], exp_y)
            stats[mode] = {"x": sxm, "y": sym}
            bounds[mode] = max(sxm.bound_deg, sym.bound_deg)
        yaw_diff = None
        mp = pid == p.index
        if len(np.unique(bid[mp])) >= 2:
            fp = joint_fit(
                q[mp], p_ant[mp], mx[mp], my[mp], fsx[mp], fsy[mp],
                np.zeros(int(mp.sum()), np.int64), 1, survey,
                noise=np.stack([sx[mp], sy[mp]], -1), t=t[mp],
            )  # fmt: skip
            if fp.success and np.isfinite(fp.yaw_bias_sigma):
                yaw_diff = (float(D(fp.yaw_bias)), float(K_SIGMA * D(fp.yaw_bias_sigma)))
        results.append(
            PassResult(
                yaw_diff_deg=yaw_diff,
                index=p.index,
                t0=p.t0,
                t1=p.t1,
                duration_s=p.duration,
                n=int(m.sum()),
                min_range_m=float(np.min(rng[m])),
                height_m=float(-np.median(p_ant[m, 2])),
                sensor_sigma_deg=(float(D(np.median(sx[m]))), float(D(np.median(sy[m])))),
                link_budget_sigma_deg=float(D(np.nanmedian(lb[m])))
                if np.isfinite(lb[m]).any()
                else float("nan"),
                gps_band_deg={
                    md: (float(D(np.median(band[md][0][m]))), float(D(np.median(band[md][1][m]))))
                    for md in MODES
                },
                offset_thesis_m=_vec3(fit_t.offsets[p.index]),
                offset_joint_m=_vec3(fit_j.offsets[p.index]),
                offset_joint_sigma_m=_vec3(fit_j.offset_sigma[p.index]),
                stats=stats,
                bound_deg=bounds,
            )
        )
    if not results:
        raise OrvsError(f"{sensor_name}: no pass has a usable prediction")
    flight_bound = {md: max(r.bound_deg[md] for r in results) for md in MODES}
    if not np.isfinite(lb).any():
        notes.append("link-budget sigma unavailable (link_budget package not importable)")
    samples = Samples(
        t=t,
        pass_id=pid,
        mx=mx,
        my=my,
        sx=sx,
        sy=sy,
        lb_sigma=lb,
        pred=pred,
        band=band,
        q=q,
        p_ant=p_ant,
        rng=rng,
        verdict=verd_arrays,
        beacon_id=sids[bid],
    )
    per_beacon = {
        int(sids[j]): {
            "measurements": int(np.sum(bidx == j)),
            "valid": int(np.sum(valid & (bidx == j))),
            "used": int(np.sum(bid == j)),
            "passes": len(np.unique(pid[bid == j])),
        }
        for j in range(n_beacons)
    }
    return Analysis(
        per_beacon=per_beacon,
        attitude_source=att.source,
        position_source=pos.source,
        alignment=alignment,
        passes=results,
        dropped_runs=dropped,
        n_measurements=len(sensor),
        n_valid=n_valid,
        fit_joint=fit_j,
        fit_thesis=fit_t,
        bound_deg=flight_bound,
        expected_deg=(exp_x, exp_y),
        samples=samples,
        verdict=verd,
        notes=notes,
    )
