"""``orvs cal``: plan, run, fit, write, report, noise, bench."""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path
from typing import Any

from orvs import cliargs as C


def _emit(args: argparse.Namespace, obj: dict[str, Any], text: str) -> None:
    C.emit(args, obj, text)


def _plan_from_args(args: argparse.Namespace) -> Any:
    from orvs_cal.plan import Plan, make_plan
    from orvs_cal.rig import load_config

    if getattr(args, "plan", None):
        return Plan.load(Path(args.plan))
    cfg = load_config(Path(args.config) if args.config else None)
    return make_plan(cfg, args.nx, args.ny, args.fov_deg, args.heldout)


def cmd_plan(args: argparse.Namespace) -> int:
    from orvs_cal.plan import check_travel, estimate_s

    plan = _plan_from_args(args)
    check_travel(plan)
    est = estimate_s(plan)
    if args.out:
        plan.save(Path(args.out))
    n_cal = sum(p.kind == "cal" for p in plan.points)
    obj = {
        "points": len(plan.points),
        "calibration_points": n_cal,
        "heldout_points": len(plan.points) - n_cal,
        "grid": [plan.nx, plan.ny],
        "fov_half_deg": math.degrees(plan.fov_half_rad),
        "estimate_s": est,
        "plan": args.out,
        "sha": plan.sha,
    }
    _emit(
        args,
        obj,
        f"plan {plan.sha}: {plan.nx} x {plan.ny} serpentine over +/-"
        f"{obj['fov_half_deg']:.2f} deg + {obj['heldout_points']} held-out points; "
        f"estimated run time {est / 60:.1f} min" + (f"; written to {args.out}" if args.out else ""),
    )
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from orvs.errors import OrvsError
    from orvs_cal import record
    from orvs_cal.run import Bench, run_plan, virtual_bench, virtual_sensor

    rec_path = Path(args.record)
    if args.resume and not args.plan:
        plan = record.plan_of(record.read(rec_path))
    else:
        plan = _plan_from_args(args)
    from orvs_cal.plan import check_travel

    check_travel(plan)  # refused whole before any device is touched
    workdir = Path(args.workdir) if args.workdir else None
    devices: contextlib.AbstractContextManager[Any]
    if args.virtual:
        devices = virtual_bench(
            workdir, args.realtime, args.seed, args.inject, pulled=not args.realtime
        )
    elif args.virtual_sensor:
        if not args.cnc or args.sensor:
            raise OrvsError("--virtual-sensor needs --cnc PORT (the real CNC) and no --sensor")
        devices = virtual_sensor(args.cnc, workdir, args.seed)
    else:
        if not (args.cnc and args.sensor):
            raise OrvsError(
                "give --cnc PORT and --sensor PORT, --cnc PORT --virtual-sensor, or --virtual"
            )
        devices = contextlib.nullcontext(Bench(args.cnc, args.sensor))
    with devices as bench:
        out = run_plan(
            plan,
            rec_path,
            bench,
            args.resume,
            args.home,
            args.unlock,
            progress=C.progress_wanted(args),
            reset=args.reset,
        )
    _emit(
        args,
        out,
        f"{out['measured_now']} points measured; record {rec_path} "
        f"({'complete' if out['complete'] else 'incomplete'}); sensor time "
        f"{out['sensor_time_s']:.1f} s",
    )
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from orvs_cal.fit import fit_record

    s = fit_record(Path(args.record), Path(args.out), args.order, args.table_n, args.step)
    h = s["heldout"][s["chosen"]]
    _emit(
        args,
        s,
        f"chosen {s['chosen']}: held-out RMS {h['rms_deg']:.4f} deg, max "
        f"{h['max_deg']:.4f} deg; table {Path(args.out) / 'table.bin'}",
    )
    return 0


def cmd_write(args: argparse.Namespace) -> int:
    from orvs import dsp
    from orvs.caltable import CalTable
    from orvs_cal.sensorlink import SensorLink
    from orvs_cal.write import check_fits_sensor, write_and_verify

    tab = CalTable.load(Path(args.table))
    fov = dsp.CoreConfig.default().fov_half_rad
    check_fits_sensor(tab, fov, args.table)
    link = SensorLink(args.sensor)
    try:
        out = write_and_verify(link, tab, fov, args.table)
    finally:
        link.close()
    _emit(
        args,
        out,
        f"table {out['table_id']} written ({out['bytes']} bytes, CRC "
        f"{out['crc']}), read back equal",
    )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from orvs_cal.fit import report

    p = report(Path(args.record), Path(args.fit), Path(args.out))
    _emit(args, {"report": str(p)}, f"report: {p}")
    return 0


def cmd_noise(args: argparse.Namespace) -> int:
    from orvs_cal.noise import run_noise

    out = run_noise(
        Path(args.out),
        args.virtual,
        args.sensor,
        args.n,
        args.steps,
        args.angle_deg,
    )
    _emit(
        args,
        out,
        f"noise vs power: {out['plot']}; 0.1 deg RMS needs "
        f"{out['power_for_0p1deg_mw_m2']:.2f} mW/m^2 (measured)",
    )
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from orvs_cal.bench import run_bench

    out = run_bench(Path(args.out), args.nx, args.heldout, progress=C.progress_wanted(args))
    _emit(args, out, "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


def _plan_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        type=C.text_file,
        help="bench TOML ([bench], [acquire]; default: the built-in bench)",
    )
    p.add_argument(
        "--plan", type=C.text_file, help="plan JSON from `orvs cal plan --out` (instead)"
    )
    p.add_argument("--nx", type=C.int_range(2), default=25, help="grid nodes along X")
    p.add_argument("--ny", type=C.int_range(2), default=25, help="grid nodes along Y")
    p.add_argument(
        "--fov-deg",
        type=C.float_range(0.0, 60.0, lo_open=True, hi_open=True, unit="deg"),
        default=None,
        help="calibrated half FOV [deg] (default: the board file's housing cut, "
        "optics.fov_half_housing_deg, less a 0.5 deg soft edge)",
    )
    p.add_argument(
        "--heldout", type=C.int_range(0), default=12, help="held-out grid size (0: none)"
    )


def register(sub: Any) -> None:
    p = sub.add_parser("plan", help="make a grid plan and estimate its run time")
    _plan_args(p)
    p.add_argument("--out", type=C.output_file(".json"), help="write the plan JSON here")
    C.add_json(p, "the plan's figures")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("run", help="acquire a plan into an append-only record")
    _plan_args(p)
    p.add_argument(
        "--record", type=C.output_file(), required=True, help="JSON-lines record (append-only)"
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted record")
    p.add_argument("--cnc", type=C.device, help="GRBL serial port")
    p.add_argument("--sensor", type=C.device, help="sensor serial port")
    p.add_argument("--virtual", action="store_true", help="run on the virtual bench")
    p.add_argument(
        "--virtual-sensor",
        action="store_true",
        help="dry run on a real CNC (--cnc): a virtual sensor computes readings from "
        "the positions the CNC reports",
    )
    p.add_argument("--realtime", action="store_true", help="virtual bench in real time")
    p.add_argument("--workdir", type=C.output_dir, help="virtual bench: where its ptys live")
    p.add_argument("--seed", type=int, default=1, help="virtual bench noise seed")
    p.add_argument(
        "--inject",
        action="append",
        default=[],
        help="virtual bench fault kind@move[:arg] (alarm, stall, unplug, restart, "
        "homefail, saturate, nosignal, stop)",
    )
    p.add_argument("--home", action="store_true", help="home the CNC ($H) first")
    p.add_argument(
        "--unlock",
        action="store_true",
        help="unlock the CNC ($X) if in alarm, or accept the position it reports",
    )
    p.add_argument(
        "--reset",
        action="store_true",
        help="soft-reset GRBL (Ctrl-X) at connect if it does not answer: after a "
        "limit alarm it ignores everything until a reset (--home/--unlock allow it too)",
    )
    C.add_progress(p)
    C.add_json(p, "the run's summary")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("fit", help="fit the record, choose by held-out error, export table")
    p.add_argument("--record", type=C.text_file, required=True, help="record from `orvs cal run`")
    p.add_argument(
        "--out",
        type=C.output_dir,
        required=True,
        help="folder for table.bin, fit.json, model.json",
    )
    p.add_argument(
        "--order", type=C.int_range(1), default=5, help="smooth model's polynomial order"
    )
    p.add_argument(
        "--table-n", type=C.int_range(2, 129), default=65, help="table nodes per axis (2..129)"
    )
    p.add_argument("--step", type=C.int_range(1), default=1, help="use every step-th grid node")
    C.add_json(p, "the fit's figures")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("write", help="upload a table to the sensor, read back, verify")
    p.add_argument(
        "--table", type=C.existing_file, required=True, help="table.bin from `orvs cal fit`"
    )
    p.add_argument("--sensor", type=C.device, required=True, help="sensor serial port")
    C.add_json(p, "the upload's result")
    p.set_defaults(func=cmd_write)

    p = sub.add_parser("report", help="HTML report (Fig. 6.7 maps, statistics, noise)")
    p.add_argument("--record", type=C.text_file, required=True, help="record from `orvs cal run`")
    p.add_argument(
        "--fit", type=C.existing_dir, required=True, help="folder written by `orvs cal fit`"
    )
    p.add_argument("--out", type=C.output_file(".html"), required=True, help="report .html")
    C.add_json(p, "the report's path")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("noise", help="noise vs power density at a fixed angle (6.2.3)")
    p.add_argument("--out", type=C.output_dir, required=True, help="output folder")
    p.add_argument("--virtual", action="store_true", help="run on the virtual bench")
    p.add_argument(
        "--sensor", type=C.device, help="sensor serial port (real bench: ND steps by hand)"
    )
    p.add_argument("--n", type=C.int_range(400), default=400, help="measurements per step (>= 400)")
    p.add_argument(
        "--steps",
        type=C.number_list,
        default="0.2,0.4,0.7,1.5,3,6,12",
        help="power densities at the aperture [mW/m^2], comma-separated",
    )
    p.add_argument(
        "--angle-deg",
        type=C.finite_float,
        default=0.0,
        help="beacon angle on both axes [deg]",
    )
    C.add_json(p, "the noise figures")
    p.set_defaults(func=cmd_noise)

    p = sub.add_parser("bench", help="full virtual 25 x 25 calibration and its figures")
    p.add_argument(
        "--out", type=C.output_dir, default="out/cal-bench", help="folder for every output"
    )
    p.add_argument("--nx", type=C.int_range(2), default=25, help="grid nodes per axis")
    p.add_argument(
        "--heldout", type=C.int_range(0), default=12, help="held-out grid size (0: none)"
    )
    C.add_progress(p)
    C.add_json(p, "the calibration figures")
    p.set_defaults(func=cmd_bench)
