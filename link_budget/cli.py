"""`orvs link-budget range|pair|plans|window-gain|noise|sweep|plot|bench`.

Every command takes ``--frontend PATH`` (default hardware/frontend.toml),
``--set section.key=value`` (any front-end parameter, repeatable), ``--beacon A|B``
with ``--power-w``, ``--beam-deg``, ``--alpha-l`` overrides, and ``--json [PATH]``
(the figures as JSON on stdout, or into PATH). Power densities on the command
line are in mW/m^2 (the unit of Fig. 6.8).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from orvs import cliargs as C
from orvs.errors import OrvsError

PLOT_EXTS = (".png", ".svg")  # what link_budget.plot.plot_sweep writes
# bench --n default by --beacons: the thesis's 400 per point; the pair's 2000 (its
# heading sigma to ~1.6 %, 0.14 dB, against the 1.5 dB target)
BENCH_N = {1: 400, 2: 2000}


def _variant_arg(p: argparse.ArgumentParser, default: str, text: str) -> None:
    """``--variant``: the noise model variants of link_budget.stages (their one list)."""
    from link_budget.stages import VARIANTS

    p.add_argument("--variant", choices=VARIANTS, default=default, help=text)


def _gain_args(p: argparse.ArgumentParser) -> None:
    """``--gains`` and ``--no-filter-loss``, shared by range and noise."""
    p.add_argument(
        "--gains",
        choices=("stated", "model"),
        default="stated",
        help="net gains at 1 kHz: the thesis's rounded ones or the transfer functions",
    )
    p.add_argument(
        "--no-filter-loss", action="store_true", help="ignore the filter's mismatch loss"
    )


def _common(p: argparse.ArgumentParser, beacon: bool = True) -> None:
    p.add_argument(
        "--frontend",
        type=C.text_file,
        default=None,
        help="front-end TOML (default: the board file, hardware/frontend.toml)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a front-end parameter, e.g. stage1.transimpedance_ohm=1e5 (repeatable)",
    )
    if beacon:
        p.add_argument(
            "--beacon", default="A", help="beacon preset from frontend.toml [beacons.*] (A, B)"
        )
        p.add_argument(
            "--power-w",
            type=C.positive_float("W"),
            default=None,
            help="beacon average optical power [W] (default: the preset's)",
        )
        p.add_argument(
            "--beam-deg",
            type=C.float_range(0.0, 180.0, lo_open=True, unit="deg"),
            default=None,
            help="beacon beam full width [deg] (default: the preset's)",
        )
        p.add_argument(
            "--alpha-l",
            type=C.float_range(0.0, 1.0, lo_open=True),
            default=None,
            help="beam loss factor of Eq. 6.10, (0, 1] (default: the preset's)",
        )
    C.add_json(p)


def _frontend(args: argparse.Namespace) -> Any:
    from link_budget.frontend import load_frontend

    fe = load_frontend(args.frontend)
    kw: dict[str, str] = {}
    for item in args.overrides:
        if "=" not in item:
            raise OrvsError(f"--set {item!r}: expected section.key=value")
        k, v = item.split("=", 1)
        kw[k.strip()] = v.strip()
    if kw:
        fe = fe.replace(**kw)
    return fe


def _beacon(fe: Any, args: argparse.Namespace) -> Any:
    if args.beacon not in fe.beacons:
        raise OrvsError(
            f"--beacon {args.beacon!r}: expected one of {sorted(fe.beacons)} (frontend [beacons.*])"
        )
    b = fe.beacons[args.beacon]
    kw = {}
    if args.power_w is not None:
        kw["power_w"] = args.power_w
    if args.beam_deg is not None:
        kw["beam_full_width_deg"] = args.beam_deg
    if args.alpha_l is not None:
        kw["alpha_l"] = args.alpha_l
    return b.replace(**kw) if kw else b


def _emit(args: argparse.Namespace, obj: dict[str, Any]) -> None:
    C.emit_json(args, obj)


def _in_fov(fe: Any, name: str, *angles_deg: float) -> None:
    """Refuse a beacon angle the sensor cannot see: beyond the housing's half
    field of view of the board file (optics.fov_half_housing_deg)."""
    fov = fe.optics.fov_half_housing_deg
    for a in angles_deg:
        if abs(a) > fov:
            raise OrvsError(
                f"{name} {a:g}: outside the field of view, expected |angle| <= {fov:g} deg "
                "(optics.fov_half_housing_deg of the front-end file)"
            )


def _configs_arg(text: str) -> str:
    """argparse type of --configs: checked while parsing, kept as text."""
    try:
        _parse_configs(text)
    except OrvsError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--configs ")) from None
    return text


def _positive(name: str, unit: str, v: float) -> float:
    if not math.isfinite(v) or v <= 0:
        raise OrvsError(f"{name}: expected > 0 {unit}, got {v:g} {unit}")
    return v


# ---- range ---------------------------------------------------------------------------


def cmd_range(args: argparse.Namespace) -> int:
    from link_budget import analytic as A

    fe = _frontend(args)
    b = _beacon(fe, args)
    acc = math.radians(_positive("--accuracy-deg", "deg", args.accuracy_deg))
    if args.bench_json is not None:
        phi, source = _phi_from_bench(Path(args.bench_json), args.config)
    else:
        phi = A.min_power_density_w_m2(
            fe, acc, criterion=args.criterion, filter_loss=not args.no_filter_loss, gains=args.gains
        )
        source = f"analytic, criterion {args.criterion}, gains {args.gains}, " + (
            "no filter loss"
            if args.no_filter_loss
            else f"{fe.filter.mismatch_loss_db:g} dB filter loss"
        )
    r = float(A.range_for_power_density(b, phi))
    obj = {
        "range_m": r,
        "power_density_min_w_m2": phi,
        "accuracy_deg": args.accuracy_deg,
        "source": source,
        "beacon": {
            "name": b.name,
            "power_w": b.power_w,
            "beam_full_width_deg": b.beam_full_width_deg,
            "alpha_l": b.alpha_l,
        },
    }
    if C.text_wanted(args):
        print(
            f"beacon {b.name}: {b.power_w:g} W, {b.beam_full_width_deg:g} deg beam, alpha_L {b.alpha_l:g}"
        )
        print(f"  {args.accuracy_deg:g} deg 1-sigma needs {phi * 1e3:.4g} mW/m^2 ({source})")
        print(f"  range: {r:.1f} m")
    _emit(args, obj)
    return 0


def _phi_from_bench(path: Path, label: str | None) -> tuple[float, str]:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise OrvsError(f"{path}: not a bench JSON ({exc})") from None
    rows = obj.get("results") if isinstance(obj, dict) else None
    if not isinstance(rows, list):
        raise OrvsError(f"{path}: expected an object with a list 'results'")
    for r in rows:
        lab = f"{r.get('plan')}/{r.get('estimator')}/x{r.get('windows_averaged')}"
        if (label is None and r.get("is_thesis_config")) or lab == label:
            phi = r.get("power_density_for_0p1deg_mw_m2")
            if not isinstance(phi, int | float):
                raise OrvsError(f"{path}: config {lab}: no power density for 0.1 deg")
            return float(phi) * 1e-3, f"simulated, {lab}, variant {obj.get('variant')} ({path})"
    raise OrvsError(f"{path}: no config {label or 'with is_thesis_config'}")


# ---- pair ----------------------------------------------------------------------------


def cmd_pair(args: argparse.Namespace) -> int:
    """Two beacons of one preset on the ground, the sensor at nadir above their
    midpoint: per-beacon noise and the heading/distance bound per 50 Hz output."""
    from link_budget import analytic as A
    from link_budget.pairgeom import pair_report

    fe = _frontend(args)
    b = _beacon(fe, args)
    h = _positive("--height-m", "m", args.height_m)
    base = _positive("--baseline-m", "m", args.baseline_m)
    half = math.degrees(math.atan2(base / 2, h))
    if half > fe.optics.fov_half_housing_deg:
        raise OrvsError(
            f"--baseline-m/--height-m: the beacons are {half:.2f} deg off axis, beyond the "
            f"{fe.optics.fov_half_housing_deg:g} deg field of view (optics.fov_half_housing_deg)"
        )
    if args.bench_json is not None:
        phi, source = _phi_from_bench(Path(args.bench_json), args.config)
    else:
        phi = A.min_power_density_w_m2(fe, math.radians(0.1), criterion="eq6.7", filter_loss=True)
        source = "analytic, criterion eq6.7, with the filter loss"
    from link_budget import multibeacon as MB
    from link_budget import pairbench as PB

    obj = pair_report(b, h, base, phi)
    obj["phi_0p1deg_mw_m2"] = phi * 1e3
    obj["phi_source"] = source
    freqs = MB.plan_frequencies(fe, args.plan)
    tol = PB.clock_tolerance(fe, args.clock)
    scene = PB.pair_scene(fe, b.name, h, base)
    ct = PB.crosstalk(fe, scene, freqs, tolerance=tol, n_frames=args.n_crosstalk)
    obj["crosstalk_deg"] = ct["max_deg"]
    obj["crosstalk"] = {
        **ct,
        "plan": args.plan,
        "frequencies_hz": list(freqs),
        "clock": args.clock,
        "clock_tolerance": tol,
        "n_frames": args.n_crosstalk,
        "note": (
            "through the core (orvs.dsp.lockin_multi, calibration lookup): beacon 0 at "
            f"{PB.CROSSTALK_WEAK_W_M2 * 1e3:g} mW/m^2 alone, then with beacon 1 at "
            f"{PB.POWER_RATIO:g}x, noise off, at the pair's directions; largest change of "
            "beacon 0's angles"
        ),
    }
    if args.plot is not None:
        from link_budget.plot import plot_pair_range

        heights = [
            x
            for x in PB.SWEEP_HEIGHTS_M
            if math.atan2(base / 2, x) <= math.radians(fe.optics.fov_half_housing_deg)
        ]
        rs = PB.range_sweep(
            fe,
            heights_m=heights,
            n=args.n,
            seed=args.seed,
            plan=args.plan,
            beacon=b.name,
            baseline_m=base,
            clock=args.clock,
        )
        obj["range_sweep"] = rs
        obj["plot"] = str(plot_pair_range(rs, Path(args.plot)))
    if C.text_wanted(args):
        print(
            f"pair of beacon {b.name} ({b.power_w:g} W, {b.beam_full_width_deg:g} deg), "
            f"baseline {base:g} m, sensor {h:g} m above the midpoint; 0.1 deg at "
            f"{phi * 1e3:.4g} mW/m^2 ({source})"
        )
        for r in obj["beacons"]:
            print(
                f"  beacon {r['beacon']}: ({r['angle_deg'][0]:+.2f}, {r['angle_deg'][1]:+.2f}) deg, "
                f"{r['range_m']:.1f} m, {r['power_density_mw_m2']:.4g} mW/m^2, sigma "
                f"{r['sigma_deg'][0]:.4f} / {r['sigma_deg'][1]:.4f} deg (x / y)"
            )
        print(
            f"  separation {obj['separation_deg']:.3f} deg; per measurement: heading sigma >= "
            f"{obj['heading_sigma_deg']:.4f} deg, distance {obj['distance_m']:.2f} m, sigma >= "
            f"{obj['distance_sigma_m'] * 100:.2f} cm ({obj['distance_sigma_percent']:.3f} %)"
        )
        print(
            f"  crosstalk_deg {obj['crosstalk_deg']:.4f} (plan {args.plan}, {args.clock} clocks: "
            f"{obj['crosstalk']['note']}; max of {args.n_crosstalk} frames; target <= 0.01)"
        )
        if "range_sweep" in obj:
            print(
                f"Fig. 6.8 for the pair through the core ({args.n} measurements per range), "
                "sigma per measurement, measured / bound:"
            )
            for r in obj["range_sweep"]["rows"]:
                be = "; ".join(
                    f"beacon {x['beacon']} {x['sigma_deg']:.4f} / {x['crb_deg']:.4f} deg"
                    for x in r["beacons"]
                )
                print(
                    f"  {r['range_m']:6.1f} m ({r['power_density_mw_m2']:.3f} mW/m^2, valid "
                    f"{r['valid_fraction']:.0%}): {be}; heading {r['heading_sigma_deg']:.4f} / "
                    f"{r['heading_crb_deg']:.4f} deg; distance {r['distance_sigma_percent']:.3f} / "
                    f"{r['distance_crb_percent']:.3f} %, mean error "
                    f"{r['distance_error_percent']:+.3f} %"
                )
            print(f"wrote {obj['plot']}")
    _emit(args, obj)
    return 0


# ---- plans, window-gain (analysis through the ORACLE lock-ins) -------------------------


def _f4(v: float | None) -> str:
    return "--" if v is None else f"{v:.4f}"


def cmd_plans(args: argparse.Namespace) -> int:
    """The board's beacon frequency plans: line collisions within the window's
    resolution, the noise price of each beacon (template ORACLE, Monte Carlo) and
    the crosstalk of a 10x beacon (harmonic and template ORACLEs, noise-free)."""
    from link_budget import multibeacon as MB

    fe = _frontend(args)
    plans = args.plan or sorted(fe.beacon_plans)
    out: dict[str, Any] = {"variant": args.variant, "plans": {}}
    for name in plans:
        freqs = MB.plan_frequencies(fe, name)
        board = MB.plan_frequencies(fe, name, "board")
        tol = fe.beacon_plans[name].tolerance
        per: dict[str, Any] = {
            "divisor": list(fe.beacon_plans[name].divisor),
            "frequency_hz": list(freqs),  # host port: what the simulations sample
            "frequency_hz_board": list(board),
            "conversion_period_ns": {
                "host": MB.conversion_period_ns("host"),
                "board": MB.conversion_period_ns("board"),
            },
            "tolerance": tol,
        }
        for acq in ("thesis", "simultaneous"):
            w = MB.window_s(fe, acq, min(freqs))
            per[acq] = {
                "window_s": w,
                "collisions_before_sampling": len(
                    MB.plan_collisions(fe, freqs, w, math.inf, tolerance=tol)["collisions"]
                ),
                "collisions_after_sampling": len(
                    MB.plan_collisions(fe, freqs, w, MB.channel_rate_hz(fe, acq), tolerance=tol)[
                        "collisions"
                    ]
                ),
                "min_separation_in_resolution": MB.plan_collisions(
                    fe, freqs, w, math.inf, tolerance=tol
                )["min_separation_in_resolution"],
                "noise": MB.noise_penalty(
                    fe, freqs, acq_plan=acq, n_frames=args.n, variant=args.variant, seed=args.seed
                ),
                "crosstalk_harmonic_oracle": MB.crosstalk(
                    fe, freqs, acq_plan=acq, n_frames=args.n_crosstalk, seed=args.seed
                ),
                "crosstalk_template_oracle": MB.crosstalk(
                    fe,
                    freqs,
                    acq_plan=acq,
                    n_frames=args.n_crosstalk,
                    seed=args.seed,
                    template=True,
                ),
            }
        out["plans"][name] = per
        if C.text_wanted(args):
            cp = per["conversion_period_ns"]
            print(
                f"plan {name}: fs_ch / ({', '.join(str(m) for m in per['divisor'])}) = "
                f"{', '.join(f'{f:.2f}' for f in freqs)} Hz (host port, {cp['host']:.0f} ns), "
                f"{', '.join(f'{f:.2f}' for f in board)} Hz (board, {cp['board']:.0f} ns), "
                f"tolerance {tol:g}"
            )
            for acq in ("thesis", "simultaneous"):
                a = per[acq]
                print(
                    f"  {acq:12s} window {a['window_s'] * 1e3:.2f} ms: closest lines of two beacons "
                    f"{a['min_separation_in_resolution']:.2f} x 1/T before sampling "
                    f"({a['collisions_before_sampling']} within 1/T; after aliasing "
                    f"{a['collisions_after_sampling']})"
                )
                sig = ", ".join(
                    f"{b['frequency_hz']:g} Hz {b['sigma_alone_xm'][0] * 1e4:.1f}e-4 x{b['ratio']:.2f}"
                    for b in a["noise"]["beacons"]
                )
                print(
                    f"    sigma_Xm alone at {a['noise']['power_density_w_m2'] * 1e3:g} mW/m^2 each, "
                    f"and joint/alone: {sig}"
                )
                print(
                    f"    crosstalk of a 10x beacon (noise-free, max): harmonic ORACLE (1,3,5) "
                    f"{a['crosstalk_harmonic_oracle']['crosstalk_max_deg']:.4f} deg, template ORACLE "
                    f"{a['crosstalk_template_oracle']['crosstalk_max_deg']:.4f} deg"
                )
    if args.plot is not None:
        from link_budget.plot import plot_two_beacons

        phis = [p * 1e-3 for p in (0.2, 0.35, 0.7, 1.4, 3.0)]
        tb = MB.two_beacon_sweep(
            fe, MB.plan_frequencies(fe, "pair"), phis, n_frames=args.n, seed=args.seed
        )
        out["two_beacon_sweep"] = tb
        out["plot"] = str(plot_two_beacons(tb, Path(args.plot)))
        if C.text_wanted(args):
            print("Fig. 6.8 for the pair (template ORACLE, thesis plan, variant excess), deg:")
            for r in tb["rows"]:
                print(
                    f"  {r['power_density_w_m2'] * 1e3:5.2f} mW/m^2: "
                    + "; ".join(
                        f"beacon {b['beacon']} alone {_f4(b['alone'])} with the other "
                        f"{_f4(b['joint'])} (clipped {b['joint_saturated_fraction']:.0%})"
                        for b in r["beacons"]
                    )
                )
            print(f"wrote {out['plot']}")
    _emit(args, out)
    return 0


def cmd_window_gain(args: argparse.Namespace) -> int:
    """Fitting the whole window against its whole periods only: CRB and template
    ORACLE, both plans."""
    from link_budget.wholewindow import whole_window_gain

    fe = _frontend(args)
    out = {
        acq: whole_window_gain(
            fe,
            acq_plan=acq,
            variant=args.variant,
            n_frames=args.n,
            seed=args.seed,
            power_density_w_m2=args.power_mw_m2 * 1e-3,
        )
        for acq in ("thesis", "simultaneous")
    }
    if C.text_wanted(args):
        for acq, r in out.items():
            print(
                f"{acq:12s}: {r['samples_whole']} samples, {r['samples_whole_periods']} in whole periods; "
                f"whole-window gain: CRB {r['crb_gain_db']['x']:.2f} / {r['crb_gain_db']['y']:.2f} dB (x / y), "
                f"template ORACLE {r['oracle_gain_db'][0]:.2f} / {r['oracle_gain_db'][1]:.2f} dB "
                f"({r['n_frames']} frames, variant {r['variant']}, {r['power_density_mw_m2']:g} mW/m^2)"
            )
    _emit(args, out)
    return 0


# ---- noise ---------------------------------------------------------------------------


def cmd_noise(args: argparse.Namespace) -> int:
    from link_budget import analytic as A
    from link_budget import stages as S

    fe = _frontend(args)
    if args.range_m is not None:
        b = _beacon(fe, args)
        phi = float(A.power_density(b, _positive("--range-m", "m", args.range_m)))
    else:
        phi = _positive("--power-mw-m2", "mW/m^2", args.power_mw_m2) * 1e-3
    _in_fov(fe, "--angle-deg", args.angle_deg)
    snr = float(A.snr(fe, phi, filter_loss=not args.no_filter_loss, gains=args.gains))
    ang = math.radians(args.angle_deg)
    sig = float(
        A.angle_sigma_rad(fe, phi, ang, filter_loss=not args.no_filter_loss, gains=args.gains)
    )
    exact2 = S.noise_rms_v(fe, stage=2, variant=args.variant)
    obj = {
        "power_density_w_m2": phi,
        "snr_linear": snr,  # amplitude ratio; snr_db = 20 log10 of it
        "snr_db": float(A.snr_db(snr)),
        "sigma_xm_eq67": float(A.sigma_xm(snr)),
        "angle_sigma_deg_eq67": math.degrees(sig),
        "required_snr_db": {
            c: float(A.snr_db(A.required_snr(fe, math.radians(0.1), c))) for c in A.CRITERIA
        },
        "eq68_terms_v": A.eq68_terms_v(fe),
        "eq68_total_v": A.eq68_noise_v(fe),
        "stage2_noise_v_stated": fe.noise.stage2_rms_v,
        "stage2_noise_v_transfer_functions": exact2,
        "variant": args.variant,
    }
    if C.text_wanted(args):
        print(
            f"power density {phi * 1e3:.4g} mW/m^2 at the aperture"
            + ("" if args.no_filter_loss else f", {fe.filter.mismatch_loss_db:g} dB filter loss")
        )
        print(
            f"  SNR (Eq. 6.9, {fe.noise.stage2_rms_v * 1e6:.0f} uV): {snr:.4g} = {obj['snr_db']:.2f} dB"
        )
        print(
            f"  sigma_Xm (Eq. 6.7): {obj['sigma_xm_eq67']:.4g}; angle 1-sigma at {args.angle_deg:g} deg: "
            f"{obj['angle_sigma_deg_eq67']:.4g} deg"
        )
        print(
            "  0.1 deg over +/-15 deg needs: "
            + ", ".join(f"{c} {v:.2f} dB" for c, v in obj["required_snr_db"].items())
        )
        print(f"  Eq. 6.8 at the stage-2 output: {obj['eq68_total_v'] * 1e6:.1f} uV RMS")
        for k, v in obj["eq68_terms_v"].items():
            print(f"    {k:24s} {v * 1e6:7.1f} uV")
        print(
            f"  transfer functions, 1 Hz .. 10 MHz, variant {args.variant}: {exact2['total'] * 1e6:.1f} uV RMS"
        )
    _emit(args, obj)
    return 0


# ---- sweep / plot / bench ----------------------------------------------------------------


def _parse_configs(text: str | None) -> list[Any]:
    from link_budget.sweep import ESTIMATORS, PLANS, Config, default_configs

    if not text:
        return default_configs()
    out = []
    for item in text.split(","):
        parts = item.strip().split("/")
        if len(parts) != 3 or parts[0] not in PLANS or parts[1] not in ESTIMATORS:
            raise OrvsError(
                f"--configs {item!r}: expected plan/estimator/xN with plan in {PLANS}, "
                f"estimator in {ESTIMATORS}, e.g. thesis/rectified/x1"
            )
        try:
            m = int(parts[2].lstrip("x"))
        except ValueError:
            raise OrvsError(f"--configs {item!r}: windows must be an integer, e.g. x9") from None
        if not 1 <= m <= 255:
            raise OrvsError(f"--configs {item!r}: windows averaged must be 1..255")
        out.append(Config(parts[0], parts[1], m))
    return out


def _spec(args: argparse.Namespace, fe: Any) -> Any:
    import numpy as np

    from link_budget.sweep import SweepSpec

    pmin = _positive("--pmin", "mW/m^2", args.pmin)
    pmax = _positive("--pmax", "mW/m^2", args.pmax)
    if pmax < pmin or args.points < 2:
        raise OrvsError("--pmin/--pmax/--points: need pmin <= pmax and at least 2 points")
    if args.n < 10:
        raise OrvsError(f"--n: expected >= 10 measurements per point, got {args.n}")
    if args.variant not in ("thesis", "excess", "rie"):
        raise OrvsError(f"--variant {args.variant!r}: expected thesis, excess or rie")
    return SweepSpec(
        configs=_parse_configs(args.configs),
        power_densities_w_m2=list(np.geomspace(pmin, pmax, args.points) * 1e-3),
        n_outputs=args.n,
        variant=args.variant,
        seed=args.seed,
        angle_x=math.radians(args.angle_deg[0]),
        angle_y=math.radians(args.angle_deg[1]),
        workers=args.workers,
        scheduler=args.scheduler,
        results=args.results,
        progress=C.bars_wanted(args),
        ambient=_ambient(fe, args.ambient),
    )


def _ambient(fe: Any, name: str) -> str:
    if name not in fe.ambients:
        raise OrvsError(
            f"--ambient {name!r}: expected one of {sorted(fe.ambients)} (frontend [ambient.*])"
        )
    return name


def _one_blas_thread() -> None:
    """Before numpy loads: the sweeps' matrices are small and the worker pool
    already uses every core."""
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def cmd_sweep(args: argparse.Namespace) -> int:
    _one_blas_thread()
    from link_budget.sweep import power_for_sigma, run_sweep, sweep_object

    fe = _frontend(args)
    _in_fov(fe, "--angle-deg", *args.angle_deg)
    spec = _spec(args, fe)
    res = run_sweep(fe, spec)
    obj = sweep_object(fe, spec, res)
    if C.text_wanted(args):
        for c in obj["configs"]:
            print(f"{c['label']}:")
            for p in c["points"]:
                s = p["sigma_deg"]
                b = p["crb_deg"]
                print(
                    f"  {p['power_density_w_m2'] * 1e3:9.4g} mW/m^2  sigma "
                    + (f"{s:.4g} deg" if s else "   --    ")
                    + (f"  bound {b:.4g} deg" if b else "")
                    + f"  valid {p['n_valid']}/{p['n_outputs']}"
                )
            phi = power_for_sigma([_pr(p) for p in c["points"]])
            print(
                f"  0.1 deg at {phi * 1e3:.4g} mW/m^2" if phi else "  0.1 deg: not reached in range"
            )
    _emit(args, obj)
    if args.plot:
        from link_budget.plot import plot_sweep

        print(plot_sweep(fe, obj, Path(args.plot)))
    return 0


def _pr(d: dict[str, Any]) -> Any:
    from link_budget.sweep import PointResult

    return PointResult(**d)


def cmd_plot(args: argparse.Namespace) -> int:
    from link_budget.plot import plot_sweep

    fe = _frontend(args)
    try:
        obj = json.loads(Path(args.input).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise OrvsError(f"{args.input}: not a sweep JSON ({exc})") from None
    extra = []
    if isinstance(obj, dict) and "sweep" in obj:  # a bench object
        if isinstance(obj.get("sweep_thesis_variant"), dict):
            extra.append(obj["sweep_thesis_variant"])
        if isinstance(obj.get("sweep_rie_variant"), dict):
            extra.append(obj["sweep_rie_variant"])
        obj = obj["sweep"]
    if not isinstance(obj, dict) or "configs" not in obj:
        raise OrvsError(f"{args.input}: expected the object of `orvs link-budget sweep --json`")
    out = plot_sweep(fe, obj, Path(args.out), extra=extra)
    print(out)
    _emit(args, {"plot": str(out)})
    return 0


def _frequencies_arg(text: str) -> tuple[float, ...]:
    """``--frequencies 1000,2000``: beacon frequencies [Hz], comma-separated."""
    try:
        out = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated frequencies in Hz, got {text!r}"
        ) from None
    if not all(math.isfinite(f) and f > 0 for f in out):
        raise argparse.ArgumentTypeError(f"expected frequencies > 0 Hz, got {text!r}")
    return out


def _cmd_bench_pair(args: argparse.Namespace, fe: Any) -> int:
    """``bench --beacons 2``: the pair through the core (link_budget.pairbench)."""
    from link_budget.pairbench import format_pair_table, run_pair_bench

    t0 = time.perf_counter()
    obj = run_pair_bench(
        fe,
        n=args.n,
        seed=args.seed,
        plan=args.plan,
        frequencies_hz=args.frequencies,
        clock=args.clock,
        beacon=args.pair_beacon,
        height_m=_positive("--height-m", "m", args.height_m),
        baseline_m=_positive("--baseline-m", "m", args.baseline_m),
        n_crosstalk=args.n_crosstalk,
    )
    obj["elapsed_s"] = time.perf_counter() - t0
    if C.text_wanted(args):
        print(format_pair_table(obj))
    _emit(args, obj)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    _one_blas_thread()
    from link_budget.bench import run_bench

    fe = _frontend(args)
    if args.n is None:
        args.n = BENCH_N[args.beacons]
    if args.beacons == 2:
        if args.plot:
            raise OrvsError(
                "--plot with --beacons 2: the pair's Fig. 6.8 is `orvs link-budget pair "
                "--beacon B --plot FILE`"
            )
        return _cmd_bench_pair(args, fe)
    if args.n < 10 or args.points < 2 or not args.pmin < args.pmax:
        raise OrvsError(
            "--n/--points/--pmin/--pmax: need n >= 10 measurements, >= 2 points, pmin < pmax"
        )
    t0 = time.perf_counter()
    obj = run_bench(
        fe,
        n=args.n,
        points=args.points,
        workers=args.workers,
        scheduler=args.scheduler,
        seed=args.seed,
        results_dir=args.results,
        progress=C.bars_wanted(args),
        plot=Path(args.plot) if args.plot else None,
        pmin_mw=_positive("--pmin", "mW/m^2", args.pmin),
        pmax_mw=_positive("--pmax", "mW/m^2", args.pmax),
    )
    obj["elapsed_s"] = time.perf_counter() - t0
    if C.text_wanted(args):
        from link_budget.bench import format_table

        print(format_table(obj))
    _emit(args, obj)
    return 0


def _sweep_args(
    p: argparse.ArgumentParser, n: int | None, points: int, n_help: str | None = None
) -> None:
    mw = C.positive_float("mW/m^2")
    p.add_argument("--pmin", type=mw, default=0.05, help="lowest power density [mW/m^2]")
    p.add_argument("--pmax", type=mw, default=50.0, help="highest power density [mW/m^2]")
    p.add_argument(
        "--points", type=C.int_range(2), default=points, help="log-spaced power densities"
    )
    p.add_argument(
        "--n",
        type=C.int_range(10),
        default=n,
        help=n_help or "measurements (50 Hz outputs) per point",
    )
    p.add_argument("--seed", type=int, default=1, help="random seed of the noise")
    from orvs import batch

    batch.add_options(p)  # --workers N | --scheduler ADDR, --results DIR
    C.add_progress(p)


def _pair_plan_args(p: argparse.ArgumentParser) -> None:
    """``--plan``, ``--clock``, ``--n-crosstalk``: the pair's beacons (pair, bench)."""
    from link_budget.pairbench import CLOCKS

    p.add_argument(
        "--plan", default="pair", help="the beacons' [beacon_plans] entry (default pair)"
    )
    p.add_argument(
        "--clock",
        choices=CLOCKS,
        default="crystal",
        help="beacon clocks: [beacon_clock] frequency_tolerance (crystal, the plans' "
        "requirement) or rc_frequency_tolerance",
    )
    p.add_argument(
        "--n-crosstalk",
        type=C.int_range(2),
        default=12,
        help="noise-free frames of the crosstalk case",
    )


def register(sub: Any) -> None:
    p = sub.add_parser("range", help="range for a beacon at an accuracy (Eqs. 6.9 - 6.11)")
    _common(p)
    p.add_argument(
        "--accuracy-deg",
        type=C.positive_float("deg"),
        default=0.1,
        help="angle 1-sigma [deg]",
    )
    p.add_argument(
        "--criterion",
        choices=("thesis-rule", "eq6.7"),
        default="thesis-rule",
        help="SNR criterion: thesis's 49.5 dB rule or exact from Eq. 6.7 and the FOV",
    )
    _gain_args(p)
    p.add_argument(
        "--bench-json",
        type=C.text_file,
        default=None,
        help="use a simulated power density from a bench JSON (`orvs link-budget bench --json F`)",
    )
    p.add_argument(
        "--config", default=None, help="config label in --bench-json (default: the thesis config)"
    )
    p.set_defaults(func=cmd_range)

    p = sub.add_parser(
        "pair", help="two beacons at nadir: per-beacon noise, heading and distance bounds"
    )
    _common(p)
    p.add_argument("--height-m", type=C.positive_float("m"), default=40.0, help="sensor height [m]")
    p.add_argument(
        "--baseline-m", type=C.positive_float("m"), default=10.0, help="beacon spacing [m]"
    )
    p.add_argument(
        "--bench-json",
        type=C.text_file,
        default=None,
        help="0.1 deg power density from a bench JSON (default: analytic, Eq. 6.7)",
    )
    p.add_argument(
        "--config", default=None, help="config label in --bench-json (default: the thesis config)"
    )
    _pair_plan_args(p)
    p.add_argument(
        "--plot",
        type=C.output_file(*PLOT_EXTS),
        default=None,
        help="also Fig. 6.8 for the pair against range through the core (.png/.svg)",
    )
    p.add_argument(
        "--n", type=C.int_range(10), default=150, help="measurements per range for --plot"
    )
    p.add_argument("--seed", type=int, default=1, help="random seed of the noise (--plot)")
    p.set_defaults(func=cmd_pair)

    p = sub.add_parser(
        "plans", help="beacon frequency plans: collisions, noise and crosstalk (ORACLE lock-ins)"
    )
    _common(p, beacon=False)
    p.add_argument(
        "--plan", action="append", default=None, help="a [beacon_plans] name (repeatable)"
    )
    p.add_argument("--n", type=C.int_range(10), default=150, help="noisy frames per case")
    p.add_argument(
        "--n-crosstalk",
        type=C.int_range(2),
        default=12,
        help="noise-free frames per crosstalk case",
    )
    _variant_arg(
        p,
        "rie",
        "noise model variant (link_budget.stages.VARIANTS: thesis, + fitted excess, + the PSD's R_ie)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the noise")
    p.add_argument(
        "--plot",
        type=C.output_file(*PLOT_EXTS),
        default=None,
        help="also the pair's Fig. 6.8 through the template ORACLE (.png/.svg)",
    )
    p.set_defaults(func=cmd_plans)

    p = sub.add_parser(
        "window-gain", help="whole window vs whole periods: CRB and the template ORACLE"
    )
    _common(p, beacon=False)
    p.add_argument("--n", type=C.int_range(10), default=400, help="noisy frames per plan")
    _variant_arg(
        p,
        "excess",
        "noise model variant (link_budget.stages.VARIANTS: thesis, + fitted excess, + the PSD's R_ie)",
    )
    p.add_argument(
        "--power-mw-m2",
        type=C.positive_float("mW/m^2"),
        default=0.5,
        help="power density at the aperture [mW/m^2]",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the noise")
    p.set_defaults(func=cmd_window_gain)

    p = sub.add_parser("noise", help="SNR, Eq. 6.7 noise and the Eq. 6.8 budget at a power density")
    _common(p)
    p.add_argument(
        "--power-mw-m2",
        type=C.positive_float("mW/m^2"),
        default=0.7,
        help="power density at the aperture [mW/m^2]",
    )
    p.add_argument(
        "--range-m",
        type=C.positive_float("m"),
        default=None,
        help="or: range from the beacon [m] (instead of --power-mw-m2)",
    )
    p.add_argument(
        "--angle-deg",
        type=C.finite_float,
        default=0.0,
        help="beacon angle on the axis [deg], within the board's field of view",
    )
    _gain_args(p)
    _variant_arg(p, "thesis", "noise model variant for the transfer-function noise")
    p.set_defaults(func=cmd_noise)

    p = sub.add_parser(
        "sweep", help="Monte-Carlo angle noise vs power density through the firmware core"
    )
    _common(p, beacon=False)
    _sweep_args(p, n=400, points=10)
    p.add_argument(
        "--configs",
        default=None,
        type=_configs_arg,
        help="comma list plan/estimator/xN (default: the bench's eight configurations)",
    )
    _variant_arg(p, "excess", "model variant: the thesis's noise or with the measured excess")
    p.add_argument(
        "--angle-deg",
        type=C.finite_float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("AX", "AY"),
        help="beacon angles on the X and Y axes [deg], within the field of view",
    )
    p.add_argument(
        "--ambient",
        default="dark",
        help="ambient light preset of the front end's [ambients.*]: dark, outdoor, fluorescent",
    )
    p.add_argument(
        "--plot",
        type=C.output_file(*PLOT_EXTS),
        default=None,
        help="also write the Fig. 6.8 plot (.png/.svg)",
    )
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("plot", help="Fig. 6.8-style plot from a sweep JSON")
    _common(p, beacon=False)
    p.add_argument(
        "input",
        type=C.text_file,
        help="JSON from `orvs link-budget sweep --json PATH` or bench",
    )
    p.add_argument(
        "--out", type=C.output_file(*PLOT_EXTS), required=True, help="figure path (.png or .svg)"
    )
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "bench", help="the Fig. 6.8 comparison of configurations at 50 Hz (< 5 min, 2 cores)"
    )
    _common(p, beacon=False)
    _sweep_args(
        p,
        n=None,
        points=10,
        n_help=f"measurements (50 Hz outputs) per point (default {BENCH_N[1]}; with --beacons 2 "
        f"the pair's measurements, default {BENCH_N[2]})",
    )
    p.add_argument(
        "--plot",
        type=C.output_file(*PLOT_EXTS),
        default=None,
        help="also write the Fig. 6.8 plot (.png/.svg; one beacon)",
    )
    p.add_argument(
        "--beacons",
        type=int,
        choices=(1, 2),
        default=1,
        help="1: the configurations' Fig. 6.8 comparison; 2: a pair through the core "
        "(distance, crosstalk, heading vs its bound; --n measurements, --seed)",
    )
    p.add_argument(
        "--pair-beacon", default="B", help="--beacons 2: the pair's preset ([beacons.*], default B)"
    )
    p.add_argument(
        "--height-m",
        type=C.positive_float("m"),
        default=40.0,
        help="--beacons 2: sensor height [m]",
    )
    p.add_argument(
        "--baseline-m",
        type=C.positive_float("m"),
        default=10.0,
        help="--beacons 2: beacon spacing [m]",
    )
    p.add_argument(
        "--frequencies",
        type=_frequencies_arg,
        default=None,
        metavar="HZ,HZ",
        help="--beacons 2: beacon frequencies instead of the plan (e.g. 1000,2000: a free plan)",
    )
    _pair_plan_args(p)
    p.set_defaults(func=cmd_bench)
