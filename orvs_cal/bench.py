"""``orvs cal bench``: the full virtual calibration and its figures.

25 x 25 (thesis) plus the held-out grid on the virtual bench at the thesis's
0.8 mW/m^2, fit (every model), the same data thinned to 13 x 13 for the smooth
model, the chosen table written to the virtual sensor over MAVLink and read
back, the sensor's calibrated output checked against the true angles, and the
HTML report. Bench time is the simulated time the 25 x 25 grid took.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def run_bench(
    out: Path,
    nx: int = 25,
    heldout: int = 12,
    progress: bool = True,
    faults: list[str] | None = None,
    samples: int | None = None,
    fast_cnc: bool = False,
) -> dict[str, Any]:
    """``samples`` overrides the measurements averaged per point and
    ``fast_cnc`` uses a small stiff machine (20 m/min, 2 m/s^2) in place of the
    large gantry: tests use them to save wall time; the bench figures use the
    defaults."""
    from orvs import dsp
    from orvs.caltable import CalTable
    from orvs.status import invalid_mask
    from orvs_cal import record
    from orvs_cal.fit import fit_record, report
    from orvs_cal.plan import estimate_s, make_plan
    from orvs_cal.rig import Config
    from orvs_cal.run import run_plan, virtual_bench
    from orvs_cal.sensorlink import SensorLink
    from orvs_cal.write import write_and_verify

    out.mkdir(parents=True, exist_ok=True)
    rec_path = out / "record.jsonl"
    rec_path.unlink(missing_ok=True)
    cfg = Config()
    if samples is not None:
        cfg.acquire.samples = samples
    cnc: dict[int, float] | None = None
    if fast_cnc:
        cfg.bench.feed_mm_min, cfg.bench.accel_mm_s2 = 20000.0, 2000.0
        cnc = {110: 20000.0, 111: 20000.0, 120: 2000.0, 121: 2000.0}
    plan = make_plan(cfg, nx, nx, None, heldout)
    with virtual_bench(faults=faults, cnc_settings=cnc, pulled=True) as bench:
        run_plan(plan, rec_path, bench, resume=False, home=False, unlock=True, progress=progress)
        s = fit_record(rec_path, out / "fit")
        s13 = fit_record(rec_path, out / "fit13", grid_step=2) if nx == 25 else None
        tab = CalTable.load(out / "fit" / "table.bin")
        link = SensorLink(bench.sensor_port)
        try:
            wr = write_and_verify(
                link, tab, dsp.CoreConfig.default().fov_half_rad, str(out / "fit" / "table.bin")
            )
            ms = link.collect(50, 0.5)
            assert bench.virtual is not None
            tx, ty = bench.virtual.truth()
        finally:
            link.close()
    good = [m for m in ms if not m.status & invalid_mask()]
    live_err = (
        float(
            np.degrees(
                np.hypot(
                    np.mean([m.angle_x for m in good]) - tx, np.mean([m.angle_y for m in good]) - ty
                )
            )
        )
        if good
        else math.nan
    )
    html = report(rec_path, out / "fit", out / "report.html")
    rec = record.read(rec_path)
    cal_t = [p["t_us"] for p in rec.points if p["kind"] == "cal"]
    held_t = [p["t_us"] for p in rec.points if p["kind"] == "heldout"]
    per_point = (cal_t[-1] - cal_t[0]) / 1e6 / max(len(cal_t) - 1, 1)
    bench_time = (held_t[0] - cal_t[0]) / 1e6 if held_t else per_point * len(cal_t)
    sysd = s.get("heldout_systematic", {})
    chosen_sys = sysd.get(f"table({s['chosen']})", {})
    dec = s["heldout_decomposition"]
    res: dict[str, Any] = {
        "heldout_rms_deg": s["heldout_table"]["rms_deg"],
        "heldout_max_deg": s["heldout_table"]["max_deg"],
        "heldout_noise_rms_deg": dec["noise_rms_deg"],
        "heldout_systematic_rms_deg": dec["systematic_rms_deg"],
        "heldout_systematic_upper95_deg": dec["systematic_rms_upper95_deg"],
        "systematic_heldout_rms_deg": chosen_sys.get("rms_deg"),
        "systematic_heldout_max_deg": chosen_sys.get("max_deg"),
        "chosen_model": s["chosen"],
        "baseline_25x25_heldout_rms_deg": sysd.get("bilinear", {}).get("rms_deg"),
        "baseline_25x25_heldout_max_deg": sysd.get("bilinear", {}).get("max_deg"),
        "baseline_nominal_25x25_heldout_rms_deg": sysd.get("bilinear_nominal", {}).get("rms_deg"),
        "smooth_13x13_heldout_rms_deg": (s13 or {})
        .get("heldout_systematic", {})
        .get("smooth", {})
        .get("rms_deg"),
        "smooth_13x13_heldout_max_deg": (s13 or {})
        .get("heldout_systematic", {})
        .get("smooth", {})
        .get("max_deg"),
        "uncalibrated_rms_deg": s.get("uncalibrated_truth", s["uncalibrated"])["rms_deg"],
        "uncalibrated_max_deg": s.get("uncalibrated_truth", s["uncalibrated"])["max_deg"],
        "bench_time_s": bench_time,
        "estimate_s": estimate_s(make_plan(cfg, nx, nx, None, 0)),
        "samples_per_point": cfg.acquire.samples,
        "points": len(rec.points),
        "flagged": len(s["flagged"]),
        "write": wr,
        "live_calibrated_error_deg": live_err,
        "report": str(html),
        "sensor": rec.header.get("sensor_status"),
        "notes": "error magnitudes |(dx, dy)| on the held-out grid (inset half a cell). "
        "heldout_rms_deg/max: the recorded held-out points through the written firmware "
        "table against the fitted bench geometry (what a lab measures), = "
        "heldout_systematic_rms_deg (+) heldout_noise_rms_deg in quadrature, the noise part "
        "from each held-out point's own sigma over sqrt(n) through the table "
        "(heldout_systematic_*: what the recorded data alone say of the table's part). "
        "systematic_heldout_*, *_heldout_* of the models: noise-free, the sensor's "
        "noiseless reading through each model (systematic_*: the written table) against "
        "the true angles (virtual bench only). bench_time_s: simulated time of the "
        "25 x 25 grid",
    }
    if res["smooth_13x13_heldout_rms_deg"] and res["baseline_25x25_heldout_rms_deg"]:
        res["smooth13_vs_bilinear25_ratio"] = (
            res["smooth_13x13_heldout_rms_deg"] / res["baseline_25x25_heldout_rms_deg"]
        )
    import json

    (out / "bench.json").write_text(json.dumps(res, indent=1, default=float))
    return res
