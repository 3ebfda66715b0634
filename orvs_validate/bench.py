"""``orvs validate bench``: the issue's targets on synthetic flights.

1. RTK-grade GPS flight (900 s; 2 cm, no drift), bias roll +0.3 / pitch -0.2 deg:
   recovered biases within 0.05 deg; the bound contains the true error; its
   sensor also recorded separately with a 1.37 s / 50 ppm clock, recovered
   from the data (targets 5 ms, 5 ppm).
2. Thesis-grade GPS flight (600 s; 0.2 m/sqrt(s) random-walk drift, 0.1 s
   latency), survey band 0.4 m/s: the bound contains the true attitude error;
   the biases are stated with their uncertainty; the same clock recovery
   through this GPS is reported beside (COTS drift hides the clock too).
4. The bound test matrix's fast subset (:mod:`orvs_validate.matrix`):
   ``bound_coverage``, ``bound_excess_rtk_deg`` and the per-case records.
3. A one-hour flight (IMU 200 Hz, GPS 5 Hz, sensor 50 Hz; the statistical
   sensor stand-in, the core would take as long as the flight to simulate)
   processed end to end by ``orvs validate run``; read/process/report split.

"The true attitude error" is what a perfect sensor and GPS would see: the
angles predicted from the estimated attitude minus those from the true
attitude, both at the true position, over the measurements the report used.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np


def true_max_error_deg(t: np.ndarray, truth_npz: Path) -> float:
    """Largest true attitude-induced angle error (deg, either axis) at the
    measurement times ``t`` (autopilot clock) of a synthetic flight."""
    tr = np.load(truth_npz)
    j = np.clip(np.searchsorted(tr["t_meas"], t), 1, len(tr["t_meas"]) - 1)
    j = np.where(np.abs(tr["t_meas"][j - 1] - t) < np.abs(tr["t_meas"][j] - t), j - 1, j)
    e = np.concatenate([tr["att_err_angle_x"][j], tr["att_err_angle_y"][j]])
    return float(np.degrees(np.max(np.abs(e))))


def flight_bias_deg(t: np.ndarray, truth_npz: Path) -> dict[str, float]:
    """The flight's own bias [deg]: the estimate's mean Euler error (roll, pitch,
    yaw) over the measurement times ``t`` (autopilot clock) the report used,
    i.e. the injected bias plus what the attitude-error wander averaged to in
    this flight, which no data can tell from the injected bias (the bound
    matrix's truth, :mod:`orvs_validate.matrix`)."""
    tr = np.load(truth_npz)
    j = np.clip(np.searchsorted(tr["t_truth"], t), 0, len(tr["t_truth"]) - 1)
    m = np.degrees(tr["euler_err"][j].mean(axis=0))
    return {"roll": float(m[0]), "pitch": float(m[1]), "yaw": float(m[2])}


def synthesise(out: str, config: dict[str, Any]) -> dict[str, Any]:
    """One synthetic flight into ``out`` (a batch task): its truth.json."""
    from orvs_sim.flight.estimate import AttitudeErrorModel
    from orvs_sim.flight.simulate import FlightConfig, simulate_flight

    cfg = dict(config)
    if isinstance(cfg.get("attitude_error"), dict):
        cfg["attitude_error"] = AttitudeErrorModel(**cfg["attitude_error"])
    if "layout_ne_m" in cfg:
        cfg["layout_ne_m"] = tuple(tuple(p) for p in cfg["layout_ne_m"])
    return simulate_flight(FlightConfig(**cfg), out)


# several beacons (issue 14): biases roll/pitch/yaw 0.3 / -0.2 / 2 deg, 8 passes at 40 m
BEACON_BIAS = {"bias_roll_deg": 0.3, "bias_pitch_deg": -0.2, "bias_yaw_deg": 2.0}
BEACON_FLIGHTS = {
    "pair_cots": dict(layout="pair", gps="cots", seed=31),
    "square_thesis": dict(layout="square", gps="thesis", seed=32),
}


def flown_passes(a: Any) -> list[Any]:
    """Each pass of an analysis as flown (:class:`orvs_validate.beacon_plan.PassSpec`):
    the middle time, the estimate's median heading, the GPS ground track, speed
    and height over the beacons, for the planner to plan the flight that was flown."""
    from orvs.geometry import euler_from_quat
    from orvs_validate.beacon_plan import PassSpec

    s = a.samples
    out = []
    for k in range(int(s.pass_id.max()) + 1):
        m = s.pass_id == k
        t, p = s.t[m], s.p_ant[m]
        o = np.argsort(t, kind="stable")
        t, p = t[o], p[o]
        v = (p[-1] - p[0]) / max(float(t[-1] - t[0]), 1e-3)
        _r, _p, yaw = euler_from_quat(s.q[m])
        out.append(
            PassSpec(
                heading_deg=float(np.degrees(np.angle(np.mean(np.exp(1j * yaw))))),
                t_mid_s=0.5 * float(t[0] + t[-1]),
                speed_m_s=float(np.hypot(v[0], v[1])),
                height_m=float(-np.median(p[:, 2])),
                course_deg=float(np.degrees(np.arctan2(v[1], v[0]))),
            )
        )
    return out


def several_beacons(out: Path, opts: dict[str, Any]) -> dict[str, Any]:
    """The issue-14 targets: a 10 m cross-track pair with COTS GPS and a 6 m
    square with thesis GPS, each 8 passes (analytic sensor), recovered bias
    against the injected one and each recovered sigma against the planner's
    as a ratio: :func:`orvs_validate.beacon_plan.model_plan` on the passes as
    flown, under the survey's error model (the fit's, one solve for both), and
    the issue's Fisher table (:func:`orvs_validate.beacon_plan.plan`: GPS
    offset and drift only) beside it."""
    from orvs.survey import load_survey
    from orvs_sim.flight.layouts import LAYOUTS
    from orvs_validate.beacon_plan import model_plan, plan
    from orvs_validate.error_model import ErrorModel
    from orvs_validate.run import run_validation

    configs = {
        name: dict(
            duration_s=300.0, gps=f["gps"], seed=f["seed"], sensor_model="analytic",
            layout_ne_m=[list(p) for p in LAYOUTS[str(f["layout"])]], attitude_error=BEACON_BIAS,
        )
        for name, f in BEACON_FLIGHTS.items()
    }  # fmt: skip
    _flights(out, configs, opts)
    res: dict[str, Any] = {}
    truth = {"roll": BEACON_BIAS["bias_roll_deg"], "pitch": BEACON_BIAS["bias_pitch_deg"],
             "yaw": BEACON_BIAS["bias_yaw_deg"]}  # fmt: skip
    for name, f in BEACON_FLIGHTS.items():
        d = out / name
        r = run_validation(d / "flight.tlog", None, d / "survey.toml", d / "report",
                           progress=False, rrd=False)  # fmt: skip
        a = next(iter(r.analyses.values()))
        fj = a.fit_joint
        got = {"roll": fj.roll_bias, "pitch": fj.pitch_bias, "yaw": fj.yaw_bias}
        sig = {"roll": fj.roll_bias_sigma, "pitch": fj.pitch_bias_sigma, "yaw": fj.yaw_bias_sigma}
        model = ErrorModel.from_survey(load_survey(d / "survey.toml"))
        pl = model_plan(str(f["layout"]), model, pass_specs=flown_passes(a))
        fisher = plan(str(f["layout"]), str(f["gps"]), passes=len(a.passes))
        fb = flight_bias_deg(a.samples.t, d / "truth.npz")
        res[name] = {
            "passes": len(a.passes),
            "bias_deg": {k: float(np.degrees(v)) for k, v in got.items()},
            "bias_sigma_deg": {k: float(np.degrees(v)) for k, v in sig.items()},
            # against the injected constant (the wording): the wander's
            # flight average (yaw 0.085 deg 1-sigma over 300 s) is in it
            "bias_error_deg": {k: abs(float(np.degrees(got[k])) - truth[k]) for k in truth},
            # against the flight's own mean error (the matrix's truth)
            "flight_bias_deg": fb,
            "bias_error_vs_flight_deg": {k: abs(float(np.degrees(got[k])) - fb[k]) for k in truth},
            "planner_sigma_deg": pl.sigma_flight_deg,
            "fisher_table_sigma_deg": fisher.sigma_flight_deg,  # GPS offset + drift only
            "sigma_over_planner": {
                k: float(np.degrees(sig[k])) / pl.sigma_flight_deg[k] for k in truth
            },
            "verdict": a.verdict.as_dict(),
            "true_max_error_deg": (tmax := true_max_error_deg(a.samples.t, d / "truth.npz")),
            "bound_contains_truth": bool(a.verdict.attitude_error_bound_deg >= tmax),
        }
    res["yaw_bias_error_deg"] = res["pair_cots"]["bias_error_deg"]["yaw"]
    res["roll_bias_error_cots_pair_deg"] = res["pair_cots"]["bias_error_deg"]["roll"]
    res["square_max_bias_error_deg"] = max(res["square_thesis"]["bias_error_deg"].values())
    res["square_max_bias_error_vs_flight_deg"] = max(
        res["square_thesis"]["bias_error_vs_flight_deg"].values()
    )
    return res


def _flights(
    out: Path, configs: dict[str, dict[str, Any]], opts: dict[str, Any]
) -> tuple[dict[str, dict[str, Any]], dict[str, float]]:
    """The bench's flights as one batch (:mod:`orvs.batch`), in parallel;
    stored in ``out/results`` and reused by a rerun only while the code that
    synthesised them is unchanged and their files exist (an old flight is
    not reused across a change of the simulator). Returns (truth per name,
    synthesis seconds per name)."""
    from orvs.batch import Task, run_batch

    tasks = [
        Task(
            "orvs_validate.bench:synthesise",
            {"out": str((out / name).resolve()), "config": cfg},
            name,
            cost=cfg["duration_s"] * (20.0 if cfg.get("sensor_model") == "core" else 1.0),
            outputs=(str(out / name / "flight.tlog"), str(out / name / "truth.npz")),
        )
        for name, cfg in configs.items()
    ]
    rep = run_batch(tasks, results=opts.get("results") or out / "results", scheduler=opts.get("scheduler"),
                    workers=opts.get("workers"), progress=opts.get("progress"),
                    desc="validate bench flights")  # fmt: skip
    metas = rep.values()
    return dict(zip(configs, metas, strict=True)), {o.label: o.elapsed_s for o in rep.outcomes}


def run_bench(
    out: str | Path,
    hour_s: float = 3600.0,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    results: str | Path | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """The bench; its synthetic flights and the matrix's cases run as batches
    (``workers`` / ``scheduler`` / ``results``: :func:`orvs.batch.run_batch`'s)."""
    from orvs_validate.run import run_validation

    out = Path(out)
    res: dict[str, Any] = {}
    opts = {"workers": workers, "scheduler": scheduler, "results": results, "progress": progress}
    metas, synth_s = _flights(
        out,
        {
            "rtk": dict(duration_s=900.0, gps="rtk", seed=11, sensor_model="core", separate_sensor=True),
            "thesis": dict(duration_s=600.0, gps="thesis", seed=12, sensor_model="core", separate_sensor=True),
            "hour": dict(duration_s=hour_s, gps="thesis", seed=13, sensor_model="analytic"),
        },
        opts,
    )  # fmt: skip
    # 1. RTK flight
    f1 = out / "rtk"
    m1 = metas["rtk"]
    r1 = run_validation(
        f1 / "flight.tlog", None, f1 / "survey.toml", f1 / "report", progress=False, rrd=False
    )
    a1 = next(iter(r1.analyses.values()))
    s1 = a1.summary()
    res["roll_bias_error_deg"] = abs(s1["roll_bias_deg"] - m1["bias_roll_deg"])
    res["pitch_bias_error_deg"] = abs(s1["pitch_bias_deg"] - m1["bias_pitch_deg"])
    res["rtk_roll_bias_deg"] = [s1["roll_bias_deg"], s1["roll_bias_sigma_deg"]]
    res["rtk_pitch_bias_deg"] = [s1["pitch_bias_deg"], s1["pitch_bias_sigma_deg"]]
    true1 = true_max_error_deg(a1.samples.t, f1 / "truth.npz")
    res["rtk_verdict"] = a1.verdict.as_dict()
    res["rtk_comparison_figures_deg"] = a1.bound_deg
    res["rtk_true_max_error_deg"] = true1

    # 2. thesis-grade flight, sensor on its own clock
    f2 = out / "thesis"
    m2 = metas["thesis"]
    r2 = run_validation(
        f2 / "flight.tlog",
        f2 / "sensor.tlog",
        f2 / "survey.toml",
        f2 / "report",
        progress=False,
        rrd=False,
    )
    a2 = next(iter(r2.analyses.values()))
    s2 = a2.summary()
    true2 = true_max_error_deg(a2.samples.t, f2 / "truth.npz")
    # the clock, recovered from the RTK flight's separate sensor log
    r1s = run_validation(
        f1 / "flight.tlog",
        f1 / "sensor.tlog",
        f1 / "survey.toml",
        f1 / "report_sensorlog",
        progress=False,
        rrd=False,
    )
    al = next(iter(r1s.analyses.values())).alignment
    res["clock_offset_error_ms"] = abs(al.offset_s - m1["clock_offset_s"]) * 1e3
    res["clock_drift_error_ppm"] = abs(al.drift_ppm - m1["clock_drift_ppm"])
    res["clock_estimate"] = {
        "offset_s": al.offset_s,
        "offset_sigma_ms": al.offset_sigma_s * 1e3,
        "drift_ppm": al.drift_ppm,
        "drift_sigma_ppm": al.drift_sigma_ppm,
    }
    a2c = a2.alignment  # the same clock through the thesis-grade GPS
    res["thesis_flight_clock_error"] = {
        "offset_ms": abs(a2c.offset_s - m2["clock_offset_s"]) * 1e3,
        "offset_sigma_ms": a2c.offset_sigma_s * 1e3,
        "drift_ppm": abs(a2c.drift_ppm - m2["clock_drift_ppm"]),
        "drift_sigma_ppm": a2c.drift_sigma_ppm,
    }
    res["thesis_verdict"] = a2.verdict.as_dict()
    res["thesis_comparison_figures_deg"] = a2.bound_deg
    res["thesis_true_max_error_deg"] = true2
    res["thesis_roll_bias_deg"] = [s2["roll_bias_deg"], s2["roll_bias_sigma_deg"]]
    res["thesis_pitch_bias_deg"] = [s2["pitch_bias_deg"], s2["pitch_bias_sigma_deg"]]
    res["drift_estimate_tightening_deg"] = s2["bound_tightening_deg"]
    res["drift_estimate_tightening_vs_fixed_band_deg"] = s2["bound_tightening_vs_fixed_band_deg"]
    res["bound_contains_truth"] = bool(
        a1.verdict.attitude_error_bound_deg >= true1
        and a2.verdict.attitude_error_bound_deg >= true2
    )
    res["thesis_figure_contains_truth"] = bool(
        a1.bound_deg["thesis"] >= true1 and a2.bound_deg["thesis"] >= true2
    )

    # 3. one-hour flight, end to end
    f3 = out / "hour"
    res["one_hour_synthesis_seconds"] = synth_s["hour"]  # 0 when reused from out/results
    t1, c1 = time.perf_counter(), time.process_time()
    r3 = run_validation(
        f3 / "flight.tlog", None, f3 / "survey.toml", f3 / "report", progress=False, rrd=True
    )
    res["one_hour_seconds"] = time.perf_counter() - t1
    res["one_hour_cpu_seconds"] = time.process_time() - c1  # the machine may be shared
    res["one_hour_split_seconds"] = r3.timing_s
    a3 = next(iter(r3.analyses.values()))
    res["one_hour_passes"] = len(a3.passes)
    res["one_hour_duration_s"] = hour_s

    # 4. several beacons (issue 14)
    res["several_beacons"] = sb = several_beacons(out, opts)
    for k in ("yaw_bias_error_deg", "roll_bias_error_cots_pair_deg", "square_max_bias_error_deg"):
        res[k] = sb[k]

    # 5. the bound test matrix's fast subset (`orvs validate bench --matrix` runs all of it)
    from orvs.batch import mapper
    from orvs_validate import matrix

    mres = matrix.run_matrix(matrix.cases(fast=True), mapper("validate matrix", **opts))
    res["bound_matrix"] = "fast subset; `orvs validate bench --matrix` for the full matrix"
    res["bound_coverage"] = mres["bound_coverage"]
    res["bound_excess_rtk_deg"] = mres["bound_excess_rtk_deg"]
    res["bound_excess_median_by_grade_deg"] = mres["bound_excess_median_by_grade_deg"]
    # its several-beacon cases: coverage, separable counts and excess per layout/grade
    res["bound_several_beacons"] = mres["several_beacons"]
    res["bound_cases"] = mres["cases"]
    return res
