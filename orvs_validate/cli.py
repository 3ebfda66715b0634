"""``orvs validate run|bench|survey-template``: post-flight validation against the beacon."""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from pathlib import Path

import numpy as np

from orvs import atomic
from orvs import cliargs as C
from orvs.errors import OrvsError

SURVEY_EPILOG = (
    "The survey TOML has [beacon] (lat_deg, lon_deg, height_m required; model, power_w, "
    "beam_full_width_deg), [mounting], [expected], [gps], [time] and [passes]; "
    "`orvs validate survey-template` writes a commented example with every key and its default."
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from orvs_validate.attitude_sources import sources

    names = list(sources())
    p = sub.add_parser(
        "run",
        help="validate a flight: autopilot log [+ sensor log] + survey -> report",
        description="Compare the sensor's measured beacon direction with the one predicted from the "
        "attitude estimate, GPS and the surveyed beacon, pass by pass (thesis 7.4). Writes report.html, "
        "PNGs, summary.json and flight.rrd (Rerun) into --out.",
        epilog=SURVEY_EPILOG,
    )
    p.add_argument(
        "log",
        type=C.existing_file,
        help="autopilot log: ArduPilot .bin, MAVLink .tlog or PX4 .ulg",
    )
    p.add_argument(
        "sensor_log",
        nargs="?",
        type=C.existing_file,
        help="separate sensor recording (.tlog from `orvs fw monitor --record`)",
    )
    p.add_argument(
        "--survey",
        type=C.text_file,
        required=True,
        help="survey TOML (see below and `orvs validate survey-template`)",
    )
    p.add_argument("--out", type=C.output_dir, required=True, help="output folder")
    p.add_argument(
        "--attitude",
        type=C.choice_list(names),
        default="log",
        help=f"attitude to validate, comma-separated: {', '.join(names)} "
        "('log' is the autopilot's own estimate)",
    )
    p.add_argument(
        "--attitude-source",
        help="which of the log's attitude series (e.g. XKQ, ATT, ATTITUDE_QUATERNION; "
        "default: the preferred one the log has)",
    )
    p.add_argument(
        "--position-source",
        help="which of the log's position series (e.g. GPS, GPS_RAW_INT; default: the preferred one)",
    )
    p.add_argument(
        "--align",
        choices=("auto", "shared", "estimate"),
        default="auto",
        help="sensor clock: shared (same tlog), estimate from the data, or auto (shared if possible, "
        "else the survey's [time] if given, else estimate)",
    )
    p.add_argument("--no-rrd", action="store_true", help="skip the Rerun recording")
    C.add_progress(p)
    C.add_json(p, "the summary")
    p.set_defaults(func=_run)

    b = sub.add_parser(
        "bench",
        help="synthetic-flight checks: bias recovery, bound, clock alignment, one-hour timing",
    )
    b.add_argument(
        "--out",
        type=C.output_dir,
        default="build/validate-bench",
        help="work folder for the synthetic flights",
    )
    b.add_argument(
        "--hour-s",
        type=C.float_range(60.0, unit="s"),
        default=3600.0,
        help="duration of the timed flight [s], at least 60 (two passes over the beacon)",
    )
    b.add_argument(
        "--matrix",
        action="store_true",
        help="run the bound test matrix instead (456 synthetic flights: bias x GPS grade x "
        "passes x duration x drift, one beacon and the pair and square layouts; analytic "
        "sensor, in memory) and print its per-case table",
    )
    b.add_argument(
        "--fast", action="store_true", help="with --matrix: only the subset `make test` runs"
    )
    from orvs import batch

    batch.add_options(b)  # --workers N | --scheduler ADDR, --results DIR
    C.add_progress(b)
    C.add_json(b, "the bench figures")
    b.set_defaults(func=_bench)

    t = sub.add_parser(
        "survey-template",
        help="write a commented example survey TOML (every key, its unit and default)",
        description="The survey format of `orvs validate run --survey`, as a commented example "
        "that loads as it is (edit the beacon's position). " + SURVEY_EPILOG,
    )
    t.add_argument(
        "path",
        nargs="?",
        type=C.output_file(".toml"),
        help="where to write it (default: stdout)",
    )
    t.add_argument("--force", action="store_true", help="overwrite an existing PATH")
    t.set_defaults(func=_survey_template)
    _register_plan_beacons(sub)
    __import__("orvs_validate.campaign_cli", fromlist=["register"]).register(sub)  # issue 15


def survey_template() -> str:
    """The commented example of orvs/survey.py's docstring (the format's one
    description), with a header saying what it is."""
    import orvs.survey

    lines = (orvs.survey.__doc__ or "").splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.rstrip().endswith("::")) + 1
    body: list[str] = []
    for ln in lines[start:]:
        if ln.strip() and not ln.startswith(" "):
            break
        body.append(ln)
    text = textwrap.dedent("\n".join(body)).strip("\n")
    return (
        "# ORVS validation survey: `orvs validate run LOG --survey THIS.toml --out DIR`.\n"
        "# Every key but the beacon position has a default; commented keys are optional.\n"
        "# Units are in the key names (deg, m, s, mps, ppm). Format: orvs/survey.py.\n\n"
        + text
        + "\n"
    )


def _survey_template(args: argparse.Namespace) -> int:
    text = survey_template()
    if args.path is None:
        sys.stdout.write(text)
        return 0
    path: Path = args.path
    if path.exists() and not args.force:
        raise OrvsError(f"{path}: exists; give --force to overwrite it")
    atomic.write_text(path, text)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _run(args: argparse.Namespace) -> int:
    from orvs_validate.report import text_summary
    from orvs_validate.run import run_validation

    res = run_validation(
        args.log,
        args.sensor_log,
        args.survey,
        args.out,
        attitude=args.attitude if isinstance(args.attitude, list) else [args.attitude],
        attitude_source=args.attitude_source,
        position_source=args.position_source,
        align=args.align,
        progress=C.bars_wanted(args),
        rrd=not args.no_rrd,
    )
    if C.text_wanted(args):
        a = next(iter(res.analyses.values()))
        print(text_summary(a, res.paths))
        for name, other in list(res.analyses.items())[1:]:  # one verdict per attitude source
            print(f"VERDICT ({name}): {other.verdict.text}")
        t = res.timing_s
        print(
            f"time: read {t['read']:.1f} s, process {t['process']:.1f} s, report {t['report']:.1f} s"
        )
    C.emit_json(args, {**res.summary, "paths": res.paths})
    return 0


def _bench(args: argparse.Namespace) -> int:
    from orvs_validate.bench import run_bench

    if args.matrix:
        from orvs import batch
        from orvs_validate import matrix

        cases = matrix.cases(fast=args.fast)
        mres = matrix.run_matrix(cases, batch.mapper("validate matrix", **batch.options(args)))
        C.emit(args, mres, lambda: matrix.table(mres))
        return 0 if mres["bound_coverage"] == 1.0 else 1
    from orvs import batch

    res = run_bench(args.out, hour_s=args.hour_s, **batch.options(args))
    C.emit(args, res, lambda: "\n".join(f"{k}: {v}" for k, v in res.items()))
    return 0


def _layout(text: str) -> str | list[tuple[float, float]]:
    """A preset name, or beacons as "N,E;N,E;..." in m."""
    from orvs_validate.beacon_plan import LAYOUTS

    if text in LAYOUTS:
        return text
    try:
        pts = [tuple(float(v) for v in item.split(",")) for item in text.split(";")]
    except ValueError:
        pts = []
    if not pts or any(len(pt) != 2 or not all(map(math.isfinite, pt)) for pt in pts):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected a preset ({', '.join(LAYOUTS)}) or beacons as N,E;N,E in m"
        )
    return [(pt[0], pt[1]) for pt in pts]


def _register_plan_beacons(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from orvs_validate.beacon_plan import GPS_GRADES, LAYOUTS

    p = sub.add_parser(
        "plan-beacons",
        help="before a flight: how well candidate beacon layouts validate roll, pitch and yaw",
        description="Fisher information of the validation's own measurement model (thesis 7.4 "
        "with per-pass GPS offset and velocity error, several beacons): the achievable 1-sigma "
        "of a constant roll/pitch/yaw bias per pass and per flight, for each layout; the "
        "survey accuracy each needs; a recommendation; and a plot of the layouts with the "
        "regions from which each beacon is in view. Layouts are (north, east) in m around "
        "the point the passes cross.",
    )
    p.add_argument(
        "--layout",
        type=_layout,
        action="append",
        help=f"candidate layout, repeatable: a preset ({', '.join(LAYOUTS)}) or beacons as "
        "'N,E;N,E;...' in m (default: every preset)",
    )
    p.add_argument("--gps", choices=sorted(GPS_GRADES), default="thesis", help="GPS grade")
    p.add_argument("--height-m", type=C.positive_float("m"), default=40.0, help="pass height")
    p.add_argument("--speed-mps", type=C.positive_float("m/s"), default=12.0, help="ground speed")
    p.add_argument(
        "--headings-deg",
        type=C.number_list,
        default=[0.0, 180.0],
        help="pass headings, cycled (0,180: alternating passes)",
    )
    p.add_argument("--passes", type=C.int_range(1, 1000), default=8, help="passes per flight")
    p.add_argument(
        "--pass-interval-s",
        type=C.positive_float("s"),
        default=40.0,
        help="time between passes (the full error model's wander persists from pass to pass)",
    )
    p.add_argument(
        "--fov-half-deg",
        type=C.float_range(0.0, 60.0),
        default=None,
        help="sensor half field of view (default: the board file's housing value)",
    )
    p.add_argument(
        "--beacon",
        default="A",
        help="beacon preset of the board file whose link budget gives the noise at each range",
    )
    p.add_argument(
        "--sigma-deg",
        type=C.positive_float("deg"),
        default=None,
        help="white angle noise per axis in place of the link budget's",
    )
    p.add_argument(
        "--survey-m",
        type=C.float_range(0.0, 100.0),
        default=0.005,
        help="beacon survey 1-sigma per coordinate",
    )
    p.add_argument(
        "--cal-residual-deg",
        type=C.float_range(0.0, 5.0),
        default=0.003,
        help="calibration residual over the field of view (correlated, 3 deg scale)",
    )
    p.add_argument(
        "--att-variation-deg",
        type=C.float_range(0.0, 10.0),
        default=0.0,
        help="attitude-error variation within a pass (correlated, 2 s scale)",
    )
    p.add_argument(
        "--target-deg",
        type=C.positive_float("deg"),
        default=0.1,
        help="validation goal: a 3-sigma bias bound within this on every axis",
    )
    p.add_argument(
        "--out", type=C.output_dir, default=None, help="folder for plan.png and plan.json"
    )
    C.add_json(p, "the plan")
    p.set_defaults(func=_plan_beacons)


def _plan_beacons(args: argparse.Namespace) -> int:
    import dataclasses

    from orvs.config import load_frontend, number
    from orvs_validate import beacon_plan as bp

    fov = args.fov_half_deg
    if fov is None:
        fov = number(load_frontend(), "optics.fov_half_housing_deg")
    pattern = bp.Pattern(
        height_m=args.height_m,
        speed_m_s=args.speed_mps,
        headings_deg=tuple(args.headings_deg),
        fov_half_deg=fov,
    )
    errors = bp.Errors(
        sigma_deg=args.sigma_deg or 0.0,
        survey_m=args.survey_m,
        cal_residual_deg=args.cal_residual_deg,
        att_variation_deg=args.att_variation_deg,
    )
    sigma_fn = None if args.sigma_deg else bp.link_budget_sigma(args.beacon)
    layouts = args.layout or list(bp.LAYOUTS)
    from orvs_validate.error_model import ErrorModel

    infos, results, needs, full = [], [], [], []
    for lay in layouts:
        fi = bp.flight_information(lay, args.gps, pattern, errors, args.passes, sigma_fn)
        if not np.any(np.all(fi.geometry.in_view, axis=0)):
            raise OrvsError(
                f"layout {lay}: the beacons are never in view together at "
                f"{args.height_m:g} m with +/-{fov:g} deg; bring them closer"
            )
        r = bp.plan(lay, args.gps, pattern, errors, args.passes, sigma_fn)
        # the validation's own error model (what `orvs validate run` fits): the
        # grade's per-fix GPS error and the estimate's wander added
        full.append(
            bp.model_plan(lay, ErrorModel.from_grade(args.gps), pattern, errors, args.passes,
                          sigma_fn, pass_interval_s=args.pass_interval_s)
        )  # fmt: skip
        infos.append(fi)
        results.append(r)
        needs.append(bp.survey_requirement(fi, errors, args.target_deg))
    best = bp.recommend(results, args.target_deg)
    out = {
        "gps": args.gps,
        "pattern": dataclasses.asdict(pattern),
        "errors": dataclasses.asdict(errors),
        "noise": f"white {args.sigma_deg} deg"
        if args.sigma_deg
        else f"link budget, beacon {args.beacon}",
        "target_deg": args.target_deg,
        "layouts": [
            {
                **dataclasses.asdict(r),
                "beacons_ne_m": fi.beacons.tolist(),
                # per axis: the survey 1-sigma that keeps 3-sigma within the target;
                # null where any survey does, and target_reachable false where none does
                "survey_needed_m": {k: (None if math.isinf(v) else v) for k, v in need.items()},
                "target_reachable": {k: v > 0 for k, v in need.items()},
                # under the validation's full error model (orvs_validate/error_model.py)
                "full_model": {
                    "sigma_pass_deg": m.sigma_pass_deg,
                    "sigma_flight_deg": m.sigma_flight_deg,
                },
            }
            for r, fi, need, m in zip(results, infos, needs, full, strict=True)
        ],
        "recommended": best.layout,
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        bp.plot_layouts(infos, results, str(args.out / "plan.png"))
        atomic.write_text(args.out / "plan.json", C.dumps(out) + "\n")

    def text() -> str:
        lines = [
            f"bias 1-sigma [deg] with {args.gps} GPS, {args.passes} passes at "
            f"{args.height_m:g} m, noise: {out['noise']}",
            f"{'layout':10s} {'in view':>8s}  {'per pass r/p/y':>23s}  {'per flight r/p/y':>23s}  survey needed",
        ]
        for r, need, m in zip(results, needs, full, strict=True):
            sp, sf = r.sigma_pass_deg, r.sigma_flight_deg
            finite = [v for v in need.values() if 0 < v < math.inf]
            lost = [k for k, v in need.items() if v == 0]
            need_txt = f"<= {min(finite) * 1000:.1f} mm" if finite else "-" if lost else "any"
            if lost:
                need_txt += f" ({'/'.join(lost)}: not within the target even if exact)"
            lines.append(
                f"{r.layout:10s} {r.n_all_in_view:8d}  "
                f"{sp['roll']:7.3f} {sp['pitch']:7.3f} {sp['yaw']:7.3f}  "
                f"{sf['roll']:7.3f} {sf['pitch']:7.3f} {sf['yaw']:7.3f}  {need_txt}"
            )
            mp, mf = m.sigma_pass_deg, m.sigma_flight_deg
            lines.append(
                f"{'  + model':10s} {'':8s}  "
                f"{mp['roll']:7.3f} {mp['pitch']:7.3f} {mp['yaw']:7.3f}  "
                f"{mf['roll']:7.3f} {mf['pitch']:7.3f} {mf['yaw']:7.3f}"
            )
        ok = 3 * max(best.sigma_flight_deg.values()) <= args.target_deg
        lines.append(
            "  + model: with the validation's full error model (the grade's per-fix GPS error, "
            "the estimate's wander; what `orvs validate run` fits; without the beacon survey and "
            "calibration residual of the row above)"
        )
        lines.append(
            f"recommended: {best.layout} "
            + (
                f"(3-sigma within {args.target_deg:g} deg on every axis)"
                if ok
                else f"(no layout reaches {args.target_deg:g} deg on every axis; this one comes closest)"
            )
        )
        if args.out is not None:
            lines.append(f"wrote {args.out / 'plan.png'}, {args.out / 'plan.json'}")
        return "\n".join(lines)

    C.emit(args, out, text)
    return 0
