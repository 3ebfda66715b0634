"""``orvs ahrs``: the reference attitude estimator (run), magnetometer
calibration (magcal) and the Table 4.3 Monte Carlo bench (bench)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic
from orvs import cliargs as C
from orvs.errors import OrvsError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "run",
        help="run the 7-state EKF on a log (or a simulated flight) and report consistency",
        description="Run the reference attitude EKF (thesis 4.2, 7.3) on an autopilot log's raw "
        "IMU/magnetometer/GPS, or on a simulated flight (--sim) where the error against truth is known.",
    )
    p.add_argument(
        "log", nargs="?", type=C.existing_file, help="ArduPilot .bin, MAVLink .tlog or PX4 .ulg"
    )
    p.add_argument("--sim", action="store_true", help="simulate a flight instead of reading a log")
    p.add_argument(
        "--wind", type=C.float_range(0.0, unit="m/s"), default=6.0, help="(sim) mean wind [m/s]"
    )
    p.add_argument(
        "--duration", type=C.positive_float("s"), default=120.0, help="(sim) flight time [s]"
    )
    p.add_argument(
        "--pattern",
        default="passes",
        choices=("circuits", "passes", "legs"),
        help="(sim) flight pattern",
    )
    p.add_argument(
        "--speed", type=C.positive_float("m/s"), default=12.0, help="(sim) airspeed [m/s]"
    )
    p.add_argument("--seed", type=int, default=0, help="(sim) random seed")
    p.add_argument(
        "--config",
        type=C.text_file,
        help="EKF tuning TOML (default: orvs_ahrs/default.toml)",
    )
    p.add_argument(
        "--accel-model",
        choices=("gps_differenced", "rotation_rate"),
        help="centripetal acceleration from differenced GPS or from the rotation rate "
        "(default: the config's)",
    )
    p.add_argument("--beacon", action="store_true", help="use the beacon sensor as an observation")
    p.add_argument(
        "--survey",
        type=C.text_file,
        help="(log) survey TOML: NED origin, latency, mounting; needed for --beacon",
    )
    p.add_argument(
        "--skip",
        type=C.float_range(0.0, unit="s"),
        default=30.0,
        help="seconds excluded from statistics (convergence)",
    )
    p.add_argument(
        "--out", type=C.output_dir, help="folder for result.npz, summary.json and figures"
    )
    C.add_progress(p)
    C.add_json(p, "the summary")
    p.set_defaults(func=cmd_run)

    m = sub.add_parser(
        "magcal",
        help="3- and 12-coefficient magnetometer calibration (thesis 7.1.2)",
        description="Magnetometer calibration from a log's MAG series or an .npz with 'mag' (n, 3) "
        "gauss [and 't', 'accel'], with the field magnitude before/after (Fig. 7.2/7.3).",
    )
    m.add_argument("input", type=C.existing_file, help="log (.bin/.tlog/.ulg) or .npz")
    m.add_argument(
        "--field-gauss",
        type=C.positive_float("G"),
        help="local field magnitude [G] (default: from the data)",
    )
    m.add_argument(
        "--every",
        type=C.float_range(0.0, unit="s"),
        default=0.5,
        help="use one sample per this many seconds (thesis: 0.5; 0: every sample)",
    )
    m.add_argument("--out", type=C.output_dir, help="folder for magcal.png and magcal.json")
    C.add_json(m, "the calibration")
    m.set_defaults(func=cmd_magcal)

    b = sub.add_parser(
        "bench",
        help="Monte Carlo of Table 4.3 (and the beacon observation)",
        description="Monte Carlo over simulated flights at several winds: roll/pitch RMS for the GPS-"
        "differenced, rotation-rate and beacon-aided filters beside the thesis's Table 4.3.",
    )
    b.add_argument("--runs", type=C.int_range(1), default=20, help="flights per case")
    b.add_argument(
        "--winds", type=C.number_list, default="3,6,12", help="mean winds [m/s], comma-separated"
    )
    b.add_argument(
        "--duration", type=C.positive_float("s"), default=150.0, help="seconds per flight"
    )
    b.add_argument(
        "--skip",
        type=C.float_range(0.0, unit="s"),
        default=30.0,
        help="seconds excluded (convergence)",
    )
    b.add_argument("--seed", type=int, default=0, help="random seed of the first flight")
    b.add_argument(
        "--beacon-gps-sigma",
        type=C.positive_float("m"),
        default=0.02,
        help="GPS position 1-sigma [m] in beacon runs",
    )
    from orvs import batch

    batch.add_options(b)  # --workers N | --scheduler ADDR, --results DIR
    b.add_argument(
        "--no-timing", action="store_true", help="skip the CPU-per-flight-hour measurement"
    )
    C.add_progress(b)
    C.add_json(b, "the bench figures")
    b.set_defaults(func=cmd_bench)


def _write_json(obj: Any, path: Path) -> None:
    """JSON-safe (NaN/inf to null, numpy and paths to Python), written atomically."""
    atomic.write_text(path, C.dumps(obj) + "\n")


def cmd_run(args: argparse.Namespace) -> int:
    from orvs_ahrs.bench import attitude_errors_deg
    from orvs_ahrs.config import load_config
    from orvs_ahrs.consistency import all_consistency
    from orvs_ahrs.ekf import run_ekf

    if args.sim and args.skip >= args.duration:
        raise OrvsError(
            f"--skip {args.skip:g} s: expected less than --duration {args.duration:g} s "
            "(the statistics would have no samples)"
        )
    cfg = load_config(args.config)
    if args.accel_model:
        cfg = cfg.with_accel_model(args.accel_model)
    truth = None
    if args.sim:
        from orvs_ahrs.inputs import from_sensor_data
        from orvs_sim.aircraft import TruthConfig, simulate_sensors, simulate_truth
        from orvs_sim.beacon import UNMODELLED_SIGMA_RAD, simulate_beacon

        truth = simulate_truth(
            TruthConfig(
                duration_s=args.duration,
                wind_mps=args.wind,
                pattern=args.pattern,
                speed_mps=args.speed,
                seed=args.seed,
            )
        )
        sd = simulate_sensors(truth, seed=args.seed + 1)
        bm = (
            simulate_beacon(truth, seed=args.seed + 2, sigma_floor_rad=UNMODELLED_SIGMA_RAD)
            if args.beacon
            else None
        )
        res = run_ekf(
            from_sensor_data(sd, bm, truth.config.beacon_ned),
            cfg,
            use_beacon=args.beacon,
            progress=C.bars_wanted(args),
        )
        source = f"simulation ({args.pattern}, wind {args.wind} m/s, {args.duration} s)"
    else:
        if not args.log:
            raise OrvsError("ahrs run: give a log file or --sim")
        from orvs.readers import read_log
        from orvs_ahrs.reference import reference_result

        survey = None
        if args.survey:
            from orvs.survey import load_survey

            survey = load_survey(args.survey)
        log = read_log(args.log, progress=C.bars_wanted(args))
        res = reference_result(log, cfg, args.beacon, survey, progress=C.bars_wanted(args))
        source = str(args.log)

    t_min = float(res.t[0]) + args.skip
    left = int(np.sum(res.t >= t_min))
    if t_min >= float(res.t[-1]) or left < MIN_SAMPLES_AFTER_SKIP:
        # statistics of nothing are nan: refuse, and say what would work
        raise OrvsError(
            f"--skip {args.skip:g} s: the estimate spans only {res.t[-1] - res.t[0]:.1f} s, "
            f"{left} samples would be left (need {MIN_SAMPLES_AFTER_SKIP}); give a smaller --skip"
        )
    stats = {k: v.to_dict() for k, v in all_consistency(res, t_min).items()}
    summary: dict[str, Any] = {
        "source": source,
        "accel_model": res.accel_model,
        "beacon": res.use_beacon,
        "samples": len(res.t),
        "t_span_s": [float(res.t[0]), float(res.t[-1])],
        "consistency": stats,
        "diverged": res.diverged,
        "flags": [
            {"t0": f.t0, "t1": f.t1, "kind": f.kind, "message": f.message} for f in res.flags
        ],
        "notes": res.notes,
    }
    err = None
    if truth is not None:
        err = attitude_errors_deg(res.q, truth.q_nb[np.searchsorted(truth.t, res.t)])
        sel = res.t >= t_min
        rms = np.sqrt(np.mean(err[sel] ** 2, axis=0))
        sig = np.degrees(
            np.sqrt(np.median(np.diagonal(res.att_cov, axis1=1, axis2=2)[sel], axis=0))
        )
        summary["error_rms_deg"] = {"roll": rms[0], "pitch": rms[1], "yaw": rms[2]}
        summary["predicted_sigma_deg"] = {"roll": sig[0], "pitch": sig[1], "yaw": sig[2]}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        from orvs_ahrs.plots import plot_errors, plot_innovations

        figs = [str(p) for p in plot_innovations(res, out)]
        if err is not None:
            sd_deg = np.degrees(np.sqrt(np.diagonal(res.att_cov, axis1=1, axis2=2)))
            figs.append(str(plot_errors(res.t, err, sd_deg, out)))
        with atomic.replacing(out / "result.npz") as tmp:
            np.savez_compressed(tmp, t=res.t, q=res.q, att_cov=res.att_cov, bias=res.bias)
        summary["files"] = [*figs, str(out / "result.npz"), str(out / "summary.json")]
        _write_json(summary, out / "summary.json")
    C.emit_json(args, summary)
    if C.text_wanted(args):
        print(
            f"{source}: {len(res.t)} IMU samples, accel model {res.accel_model}, beacon {res.use_beacon}"
        )
        for name, st in stats.items():
            print(
                f"  {name:<7} n={st['n']:<7} NIS mean {st['nis_mean']:.2f} (dof {st['dof']}), windows in 95 % bounds "
                f"{100 * st['nis_window_fraction_in_bounds']:.0f} %, white {st['white']}, mean {np.round(st['mean'], 4).tolist()}, "
                f"std {np.round(st['std'], 4).tolist()}"
            )
        if "error_rms_deg" in summary:
            e = summary["error_rms_deg"]
            print(
                f"  error vs truth (RMS after {args.skip:g} s): roll {e['roll']:.3f}, pitch {e['pitch']:.3f}, yaw {e['yaw']:.3f} deg"
            )
        kinds: dict[str, int] = {}
        for f in res.flags:
            kinds[f.kind] = kinds.get(f.kind, 0) + 1
        if kinds:
            print("  flags: " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
        for n in res.notes:
            print(f"  note: {n}")
        if res.diverged:
            print("  WARNING: divergence or gross inconsistency flagged (see flags)")
    return 0


def _load_mag(path: str, every: float) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    p = Path(path)
    if not p.exists():
        raise OrvsError(f"{p}: no such file")
    t = accel = None
    if p.suffix == ".npz":
        try:
            d = np.load(p)
        except Exception as exc:
            raise OrvsError(f"{p}: not a readable .npz ({exc})") from None
        if "mag" not in d:
            raise OrvsError(
                f"{p}: expected an array 'mag' (n, 3) in gauss; have {', '.join(d.files) or 'none'}"
            )
        mag = np.asarray(d["mag"], float)
        t = np.asarray(d["t"], float) if "t" in d else None
        accel = np.asarray(d["accel"], float) if "accel" in d else None
        if accel is not None and len(accel) != len(mag):
            raise OrvsError(f"{p}: 'accel' has {len(accel)} rows but 'mag' {len(mag)}")
    else:
        from orvs.readers import read_log

        log = read_log(p, progress=False)
        if not log.mag:
            raise OrvsError(f"{p}: log has no magnetometer series")
        s = next(iter(log.mag.values()))
        mag, t = s.field, s.t
        if log.imu:
            imu = next(iter(log.imu.values()))
            accel = np.stack([np.interp(t, imu.t, imu.accel[:, i]) for i in range(3)], axis=-1)
    if mag.ndim != 2 or mag.shape[1] != 3:
        raise OrvsError(f"{p}: 'mag' must have shape (n, 3), got {mag.shape}")
    if t is not None and every > 0 and len(t) > 1:
        keep = np.r_[True, np.diff(np.floor((t - t[0]) / every)) > 0]
        mag, t = mag[keep], t[keep]
        accel = None if accel is None else accel[keep]
    return mag, t, accel


MIN_SAMPLES_AFTER_SKIP = 20  # statistics (RMS, NIS windows) of fewer are not worth printing


def cmd_magcal(args: argparse.Namespace) -> int:
    from orvs_ahrs.magcal import (
        calibrate_3,
        calibrate_12,
        diversity,
        plot_magnitude,
        problems,
        require_diversity,
    )

    mag, t, accel = _load_mag(args.input, args.every)
    require_diversity(mag, str(args.input))
    c3 = calibrate_3(mag, what=args.input)
    c12 = calibrate_12(mag, field_gauss=args.field_gauss, what=args.input)
    bad = problems(c3) + problems(c12)
    if bad:  # never print or write coefficients as if usable
        raise OrvsError(f"{args.input}: " + "; ".join(bad) + ": no calibration written")
    div = diversity(mag, accel)
    out: dict[str, Any] = {
        "input": args.input,
        "samples": len(mag),
        "three": c3.to_dict(),
        "twelve": c12.to_dict(),
        "direction_eig_min": div.direction_eig_min,
        "roll_span_deg": div.roll_span_deg,
        "warnings": div.warnings,
    }
    if args.out:
        d = Path(args.out)
        d.mkdir(parents=True, exist_ok=True)
        plot_magnitude(mag, [c3, c12], str(d / "magcal.png"), t, args.field_gauss)
        _write_json(out, d / "magcal.json")
        out["files"] = [str(d / "magcal.png"), str(d / "magcal.json")]
    for w in div.warnings:
        print(f"warning: {w}", file=sys.stderr)
    C.emit_json(args, out)
    if C.text_wanted(args):
        print(f"{args.input}: {len(mag)} samples")
        for c in (c3, c12):
            print(
                f"  {c.method:>2}-coefficient: |h| std {1e3 * c.magnitude_std_before:.2f} -> {1e3 * c.magnitude_std_after:.3f} mG, "
                f"b_cal {np.round(c.b_cal, 4).tolist()} G, iterations {c.iterations}, converged {c.converged}"
            )
        print(f"  A_cal (12) = {np.round(c12.a_cal, 4).tolist()}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from orvs_ahrs.bench import BenchParams, format_table, run_bench

    if args.skip >= args.duration:
        raise OrvsError(
            f"--skip {args.skip:g} s: expected less than --duration {args.duration:g} s"
        )
    winds = tuple(args.winds)
    if any(w < 0 for w in winds):
        raise OrvsError(f"--winds {args.winds}: expected speeds >= 0 m/s")
    bp = BenchParams(
        runs=args.runs,
        winds=winds,
        duration_s=args.duration,
        skip_s=args.skip,
        seed=args.seed,
        beacon_gps_sigma_m=args.beacon_gps_sigma,
    )
    import time

    t0 = time.perf_counter()
    summary = run_bench(
        bp,
        workers=args.workers,
        scheduler=args.scheduler,
        results=args.results,
        progress=C.bars_wanted(args),
        with_timing=not args.no_timing,
    )
    summary["elapsed_s"] = time.perf_counter() - t0
    C.emit_json(args, summary)
    if not C.text_wanted(args):
        return 0
    print(format_table(summary))
    print(f"({args.runs} runs per case, {args.duration:g} s flights, {summary['elapsed_s']:.0f} s)")
    tm = summary.get("timing")
    if tm:
        print(
            f"CPU per flight hour: truth (200 Hz) {tm['truth_cpu_s_per_flight_hour_200hz']:.1f} s, "
            f"sensors {tm['sensors_cpu_s_per_flight_hour']:.1f} s, "
            f"EKF (100 Hz IMU) {tm['ekf_cpu_s_per_flight_hour_100hz']:.1f} s"
        )
    return 0
