"""``orvs cal fit`` and ``orvs cal report`` over a record: fit every model,
choose by held-out error, export the firmware table, summarise, report.

Outputs in the fit folder: ``table.bin`` (the firmware's inverse table),
``fit.json`` (summary: held-out statistics per model, choice, table), and
``model.json`` (the smooth model's coefficients and the fitted bench pose).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic
from orvs.errors import OrvsError
from orvs_cal import models, record, table
from orvs_cal.rig import Config


def noiseless_ratios(
    ax: np.ndarray, ay: np.ndarray, pd_w_m2: float, frames: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """What the sensor reads with every noise source off: the time-domain model
    without noise through the firmware core (virtual bench: the systematic part)."""
    from link_budget.frontend import load_frontend
    from link_budget.timedomain import FrontEndModel
    from orvs import dsp

    fe = load_frontend()
    model = FrontEndModel(fe, seed=0, noise=False, jitter=False)
    core = dsp.Core(dsp.CoreConfig.default())
    xs, ys = np.full(ax.shape, np.nan), np.full(ax.shape, np.nan)
    t = 1000
    for i, (a, b) in enumerate(zip(ax, ay, strict=True)):
        m = None

        def sample_fn(ch: np.ndarray, tn: np.ndarray, a: float = a, b: float = b) -> np.ndarray:
            return model.sample(ch, tn, float(a), float(b), pd_w_m2)

        for _ in range(frames):
            _, mm = core.acquire(sample_fn, t)
            t += 20_000_000
            m = mm or m
        if m is not None:
            xs[i], ys[i] = m.xm, m.ym
    return xs, ys


def fit_record(
    rec_path: Path, out: Path, order: int = 5, table_n: int = 65, grid_step: int = 1
) -> dict[str, Any]:
    """Fit a record; ``grid_step`` 2 uses every other calibration node (13 x 13
    from 25 x 25)."""
    rec = record.read(rec_path)
    plan = record.plan_of(rec)
    cfg = Config.from_dict(plan.config)
    cal = models.points_from_record(rec.points, "cal")
    held = models.points_from_record(rec.points, "heldout")
    if len(cal.xm) < 9:
        raise OrvsError(f"{rec_path}: {len(cal.xm)} usable calibration points; need at least 9")
    if len(held.xm) == 0:
        raise OrvsError(f"{rec_path}: no usable held-out points; the fit cannot be judged")
    check_readings_vary(cal, str(rec_path))
    nx, ny = plan.nx, plan.ny
    if grid_step > 1:
        cal = models.subgrid(cal, grid_step)
        nx, ny = (nx - 1) // grid_step + 1, (ny - 1) // grid_step + 1
    res = models.fit_all(cfg.bench, nx, ny, cal, held, order)
    tab = table.make_table(res.models[res.chosen], cal, plan.fov_half_rad, table_n)
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(out / "table.bin", tab.to_bytes(), fsync=True)
    hax, hay = models.sensor_angles(cfg.bench, res.smooth.pose, held.x_mm, held.y_mm)
    tx, ty = table.lookup(tab, held.xm, held.ym)
    rec_err = np.degrees(np.hypot(tx - hax, ty - hay))
    sx, sy = _mean_sigma(rec.points, "heldout")
    noise = noise_through_table(tab, held.xm, held.ym, sx, sy)
    summary: dict[str, Any] = {
        "record": str(rec_path),
        "grid": [nx, ny],
        "chosen": res.chosen,
        "heldout": res.heldout,
        "heldout_truth": res.heldout_truth,
        "heldout_table": models.stats(rec_err),
        "heldout_decomposition": decompose(rec_err, noise),
        "table": {
            "nx": tab.nx,
            "ny": tab.ny,
            "xm": [tab.xm_min, tab.xm_max],
            "ym": [tab.ym_min, tab.ym_max],
            "fov_half_deg": math.degrees(tab.fov_half_rad),
            "table_id": int(tab.table_id),
            "valid_nodes": int(np.isfinite(np.asarray(tab.nodes)[..., 0]).sum()),
        },
        "smooth_params": res.smooth.params(),
        "flagged": [p["index"] for p in rec.points if p["xm"] is None],
        "noise": noise_summary(rec.points),
    }
    summary["uncalibrated"] = models.stats(uncalibrated_error_deg(held, hax, hay))
    if held.truth_ax is not None and held.truth_ay is not None:
        summary["uncalibrated_truth"] = models.stats(
            uncalibrated_error_deg(held, held.truth_ax, held.truth_ay)
        )
        pd = cfg.bench.power_density_w_m2
        sx, sy = noiseless_ratios(held.truth_ax, held.truth_ay, pd)
        sys_stats = {}
        for name, inv in res.models.items():
            ax, ay = inv(sx, sy)
            sys_stats[name] = models.stats(
                np.degrees(np.hypot(ax - held.truth_ax, ay - held.truth_ay))
            )
        lx, ly = table.lookup(tab, sx, sy)
        sys_stats["table(" + res.chosen + ")"] = models.stats(
            np.degrees(np.hypot(lx - held.truth_ax, ly - held.truth_ay))
        )
        summary["heldout_systematic"] = sys_stats
        # the same decomposition against the true angles: closes with the noise-free
        # systematic part (a check of the noise part, virtual bench only)
        summary["heldout_decomposition_truth"] = decompose(
            np.degrees(np.hypot(tx - held.truth_ax, ty - held.truth_ay)), noise
        )
        summary["heldout_noiseless"] = {"xm": sx.tolist(), "ym": sy.tolist()}
    atomic.write_json(out / "fit.json", summary, default=float, allow_nan=True)
    atomic.write_json(out / "model.json", res.smooth.params(), default=float, allow_nan=True)
    return summary


def _mean_sigma(points: list[dict[str, Any]], kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-point 1-sigma of the averaged Xm, Ym (the per-measurement deviation over
    sqrt(n_used)), for the usable points of one grid in record order."""
    sel = [p for p in points if p["kind"] == kind and p["xm"] is not None]
    n = np.array([max(int(p["n_used"]), 1) for p in sel], float)
    sx = np.array([p["xm_std"] or 0.0 for p in sel], float) / np.sqrt(n)
    sy = np.array([p["ym_std"] or 0.0 for p in sel], float) / np.sqrt(n)
    return sx, sy


def noise_through_table(
    tab: Any, xm: np.ndarray, ym: np.ndarray, sx: np.ndarray, sy: np.ndarray, h: float = 1e-3
) -> np.ndarray:
    """Each point's expected squared angle error (deg^2) from its own averaged
    noise: the 1-sigma of its mean Xm, Ym through the table's local Jacobian
    (central differences of the firmware lookup, step ``h`` in Xm/Ym), summed
    over both angle axes (E|(dx, dy)|^2 of zero-mean noise)."""
    xp, yp = table.lookup(tab, xm + h, ym)
    xn, yn = table.lookup(tab, xm - h, ym)
    xq, yq = table.lookup(tab, xm, ym + h)
    xr, yr = table.lookup(tab, xm, ym - h)
    j11, j21 = (xp - xn) / (2 * h), (yp - yn) / (2 * h)  # d(ax, ay)/dXm
    j12, j22 = (xq - xr) / (2 * h), (yq - yr) / (2 * h)  # d(ax, ay)/dYm
    var_rad = (j11 * sx) ** 2 + (j12 * sy) ** 2 + (j21 * sx) ** 2 + (j22 * sy) ** 2
    return np.asarray(var_rad * np.degrees(1.0) ** 2, float)


def decompose(err_deg: np.ndarray, noise_var_deg2: np.ndarray) -> dict[str, float]:
    """Recorded held-out error = the table's systematic part (+) the held-out points'
    own measurement noise, in quadrature: RMS_rec^2 = RMS_sys^2 + RMS_noise^2
    (noise independent of the table's error). ``err_deg``: recorded error
    magnitudes; ``noise_var_deg2``: each point's expected squared error from its
    noise (:func:`noise_through_table`). The systematic part is what is left, with
    a one-sided 95 % upper bound from the scatter of e_i^2 - v_i over the points
    (the estimate is 0 when the noise explains all of the recorded error)."""
    ok = np.isfinite(err_deg) & np.isfinite(noise_var_deg2)
    n = int(ok.sum())
    keys = ("recorded_rms_deg", "noise_rms_deg", "systematic_rms_deg")
    if n == 0:
        return {"n": 0, **dict.fromkeys(keys, math.nan), "systematic_rms_upper95_deg": math.nan}
    e2, v = err_deg[ok] ** 2, noise_var_deg2[ok]
    rec2, nz2 = float(np.mean(e2)), float(np.mean(v))
    sd = float(np.std(e2 - v, ddof=1) / math.sqrt(n)) if n > 1 else math.inf
    return {
        "n": n,
        "recorded_rms_deg": math.sqrt(rec2),
        "noise_rms_deg": math.sqrt(nz2),
        "systematic_rms_deg": math.sqrt(max(rec2 - nz2, 0.0)),
        "systematic_rms_upper95_deg": math.sqrt(max(rec2 - nz2 + 1.645 * sd, 0.0)),
    }


def check_readings_vary(p: models.Points, where: str) -> None:
    """Refuse data that cannot be fitted: readings that do not follow the stage
    (a sensor that did not see the beacon move: a virtual sensor following
    nothing, a blocked beacon, a stage that did not move). Each axis's reading
    must span more than 1e-4 (normalised Xm, Ym) and correlate with the machine
    position along it (|r| >= 0.9)."""
    for name, v, pos in (("Xm", p.xm, p.x_mm), ("Ym", p.ym, p.y_mm)):
        span = float(np.ptp(v))
        r = 0.0
        if span > 1e-4 and float(np.ptp(pos)) > 0:
            r = float(np.corrcoef(v, pos)[0, 1])
        if span <= 1e-4 or not abs(r) >= 0.9:
            raise OrvsError(
                f"{where}: the calibration readings do not follow the stage: {name} spans "
                f"{span:.2g} over {len(v)} points (correlation with the machine position "
                f"{r:.2f}, need |r| >= 0.9); nothing to fit. Did the sensor see the beacon "
                "move?"
            )


def uncalibrated_error_deg(p: models.Points, ax: np.ndarray, ay: np.ndarray) -> np.ndarray:
    """Error of the nominal lens model tan(angle) = Xm (L/2)/f (no table)."""
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    k = fe.detector_half_m / fe.optics.focal_length_m
    return np.degrees(np.hypot(np.arctan(p.xm * k) - ax, np.arctan(p.ym * k) - ay))


def noise_summary(points: list[dict[str, Any]]) -> dict[str, float]:
    from link_budget.analytic import dangle_dxm
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    sel = [p for p in points if p["xm_std"] is not None and p["kind"] == "cal"]
    if not sel:
        return {"median_deg": math.nan}
    sx = np.array([p["xm_std"] for p in sel]) * dangle_dxm(
        fe, np.array([p["angle_x"] for p in sel])
    )
    return {
        "median_deg": float(np.degrees(np.median(sx))),
        "max_deg": float(np.degrees(np.max(sx))),
    }


def report(rec_path: Path, fit_dir: Path, out_html: Path) -> Path:
    from link_budget.analytic import dangle_dxm
    from link_budget.frontend import load_frontend
    from orvs.caltable import CalTable
    from orvs_cal import report as rep

    rec = record.read(rec_path)
    plan = record.plan_of(rec)
    cfg = Config.from_dict(plan.config)
    try:
        summary = json.loads((fit_dir / "fit.json").read_text())
    except FileNotFoundError as exc:
        raise OrvsError(f"{fit_dir}/fit.json: no fit; run `orvs cal fit` first") from exc
    tab = CalTable.load(fit_dir / "table.bin")
    held = models.points_from_record(rec.points, "heldout")
    if held.truth_ax is not None and held.truth_ay is not None:
        rx, ry = held.truth_ax, held.truth_ay
    else:
        pose = models.BenchPose(
            **{k: v for k, v in summary["smooth_params"]["pose"].items() if k.startswith("offset")}
        )
        p = summary["smooth_params"]["pose"]
        pose.tilt_x, pose.tilt_y, pose.roll = (
            math.radians(p["tilt_x_deg"]),
            math.radians(p["tilt_y_deg"]),
            math.radians(p["roll_deg"]),
        )
        rx, ry = models.sensor_angles(cfg.bench, pose, held.x_mm, held.y_mm)
    fe = load_frontend()
    k = fe.detector_half_m / fe.optics.focal_length_m
    bx, by = np.arctan(held.xm * k), np.arctan(held.ym * k)
    before = np.degrees(np.hypot(bx - rx, by - ry))
    lx, ly = table.lookup(tab, held.xm, held.ym)
    after = np.degrees(np.hypot(lx - rx, ly - ry))
    systematic = None
    if "heldout_noiseless" in summary:
        nl = summary["heldout_noiseless"]
        sx, sy = table.lookup(tab, np.array(nl["xm"]), np.array(nl["ym"]))
        systematic = np.degrees(np.hypot(sx - rx, sy - ry))
    maps = rep.error_maps(
        np.degrees(rx),
        np.degrees(ry),
        before,
        after,
        f"after: table ({summary['chosen']}), measured, RMS "
        f"{np.sqrt(np.nanmean(after**2)):.4f} deg",
        systematic,
    )
    cal = [p for p in rec.points if p["kind"] == "cal" and p["xm_std"] is not None]
    ax = np.array([p["angle_x"] for p in cal])
    ay = np.array([p["angle_y"] for p in cal])
    nz = np.degrees(
        np.hypot(
            np.array([p["xm_std"] for p in cal]) * dangle_dxm(fe, ax),
            np.array([p["ym_std"] for p in cal]) * dangle_dxm(fe, ay),
        )
    )
    noise_png = rep.noise_map(np.degrees(ax), np.degrees(ay), nz)
    summary["before"] = {
        "rms_deg": float(np.sqrt(np.nanmean(before**2))),
        "max_deg": float(np.nanmax(before)),
    }
    flagged = [p for p in rec.points if p["xm"] is None]
    settings = {
        **plan.config,
        "grid": [plan.nx, plan.ny],
        "held-out grid": plan.heldout_n,
        "calibrated half FOV [deg]": math.degrees(plan.fov_half_rad),
        "points measured": len(rec.points),
        "plan hash": rec.header.get("plan_sha"),
    }
    rep.write_report(out_html, summary, maps, noise_png, flagged, settings, rec.header)
    return out_html
