"""The bound test matrix: synthetic flights over a grid of attitude biases,
GPS grades, pass geometries, durations and attitude-error drift, each
validated in memory (no log files), the verdict compared with the truth.

A case is a plain dict (see :func:`cases`); :func:`run_case` maps one case to
one record and shares nothing with other cases but a per-process cache of the
truth trajectories, so any executor can map it (``map``, a process pool, a
Dask client). :func:`summarise` turns the records into the bench's figures.

The flights: straight passes at 40 m over the beacon at 12 m/s in 3 m/s
Dryden turbulence; "alternating" passes fly back and forth over the beacon
(orvs_sim pattern "passes"), "one-way" passes are a right-hand circuit whose
one leg crosses the beacon (pattern "circuits"). GPS grades are
:data:`orvs_sim.flight.simulate.GPS_GRADES` with the survey stating
:data:`~orvs_sim.flight.simulate.GPS_SURVEY`. The beacon sensor is the
analytic stand-in (true angles + the link budget's noise, FOV +/-12 deg), 50 Hz,
on the autopilot's clock. The attitude estimate's error: constant roll/pitch
bias, fast noise 0.01 deg, and with ``drift`` a 0.05 deg / 60 s Gauss-Markov
wander (:class:`orvs_sim.flight.estimate.AttitudeErrorModel`).

Several beacons (issue 14): a case's ``layout`` (a name of
:data:`orvs_sim.flight.layouts.LAYOUTS`; default "one") places the beacons
about the point the passes cross, "pair" 10 m across the track and "square"
the 6 m square of four, each measured at every instant with its own id and
noise draw. Their cases inject the same roll/pitch bias and a yaw bias of the
same size (yaw is what a layout makes observable); the one-beacon cases keep
yaw 0 (a one-beacon pass barely sees it).

"True max attitude error": the largest |angle error| a perfect sensor and GPS
would see over the measurements the report used (either axis, every beacon).
"The flight's bias" (what the recovered bias, its interval and its bound are
checked against): the mean Euler error of the estimate (roll, pitch, yaw) over
the measurements the report used, i.e. the injected bias plus what the
attitude-error drift averaged to in this flight. A wander slower than the
flight is a constant for that flight: no data can tell it from the injected
bias (with drift on, yaw's 0.15 deg wander averages to 0.2 deg in some
flights), so the injected value is kept beside (``injected_bias_deg``) but is
not the truth the interval is held to.
"""

from __future__ import annotations

import itertools
import tempfile
from collections.abc import Callable, Iterable
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

RATE_HZ = 50.0  # truth, attitude and sensor rate of the matrix flights
BIASES_DEG = (0.0, 0.3, -0.3, 1.0, -1.0, 3.0, -3.0, 5.0, -5.0)
GRADES = ("rtk", "cots", "thesis")
GEOMETRIES = {"alternating": "passes", "one-way": "circuits"}
DURATIONS_S = (300.0, 900.0)
# several-beacon layouts in the matrix, and their biases: fewer than the
# one-beacon grid (zero, each size up to 5 deg, both signs among them: each
# case costs 2-4 beacons' worth of run time), every grade, geometry, duration
# and drift
LAYOUTS = ("pair", "square")
LAYOUT_BIASES_DEG = (0.0, 0.3, -1.0, 3.0, -5.0)
LAT0, LON0, H0 = 40.0105, -105.2437, 1650.0


def cases(fast: bool = False) -> list[dict[str, Any]]:
    """The matrix (216 one-beacon cases and 240 several-beacon ones), or its
    fast subset for ``make test``: every grade and geometry, large and small
    biases; the RTK cases 5 min (the matrix's shortest: the bias target), the
    others 2 min; the several-beacon cases each layout with every grade."""
    if fast:
        return _fast_one() + _fast_layouts()
    one = [
        dict(bias_deg=b, gps=g, passes=p, duration_s=d, drift=dr, seed=1)
        for b, g, p, d, dr in itertools.product(
            BIASES_DEG, GRADES, GEOMETRIES, DURATIONS_S, (False, True)
        )
    ]
    several = [
        dict(bias_deg=b, gps=g, passes=p, duration_s=d, drift=dr, seed=1, layout=lay)
        for lay, b, g, p, d, dr in itertools.product(
            LAYOUTS, LAYOUT_BIASES_DEG, GRADES, GEOMETRIES, DURATIONS_S, (False, True)
        )
    ]
    return one + several


def _fast_layouts() -> list[dict[str, Any]]:
    """Each layout with each grade, both geometries between them, 5 min
    (eight alternating passes: the issue's targets are per 8 passes)."""
    return [
        dict(bias_deg=b, gps=g, passes=p, duration_s=300.0, drift=True, seed=7, layout=lay)
        for lay, b, g, p in (
            ("pair", 3.0, "cots", "alternating"),
            ("pair", -1.0, "thesis", "one-way"),
            ("pair", 0.3, "rtk", "alternating"),
            ("square", -3.0, "thesis", "alternating"),
            ("square", 1.0, "cots", "one-way"),
            ("square", 0.3, "rtk", "one-way"),
            # 5 deg of yaw ramps the angle error along the pass by 1 deg: the
            # case that caught the bound's one-sided average at the run ends
            ("square", -5.0, "rtk", "alternating"),
        )
    ]


def _fast_one() -> list[dict[str, Any]]:
    return [
        dict(bias_deg=b, gps=g, passes=p, duration_s=300.0 if g == "rtk" else 120.0, drift=dr,
             seed=5)
        for b, g, p, dr in (
            (3.0, "rtk", "alternating", True),
            (-5.0, "rtk", "one-way", False),
            (0.3, "rtk", "alternating", True),
            (3.0, "cots", "alternating", True),
            (-3.0, "cots", "one-way", False),
            (5.0, "thesis", "alternating", True),
            (0.0, "thesis", "one-way", True),
        )
    ]  # fmt: skip


@lru_cache(maxsize=8)
def _truth(pattern: str, duration_s: float, seed: int) -> Any:
    from orvs_sim.aircraft import TruthConfig, simulate_truth

    cfg = TruthConfig(
        duration_s=duration_s, pattern=pattern, altitude_m=40.0, speed_mps=12.0,
        wind_mps=3.0, seed=seed,
    )  # fmt: skip
    return simulate_truth(cfg, rate_hz=RATE_HZ)


@lru_cache(maxsize=12)
def _survey(grade: str, layout: str = "one") -> Any:
    import pymap3d

    from orvs.survey import load_survey
    from orvs_sim.flight.layouts import LAYOUTS as NAMED
    from orvs_sim.flight.simulate import GPS_SURVEY, survey_toml

    rate, sig = GPS_SURVEY[grade]
    ne = np.asarray(NAMED[layout], float)
    blat, blon, bh = pymap3d.ned2geodetic(ne[:, 0], ne[:, 1], 0.0 * ne[:, 0], LAT0, LON0, H0)
    beacons = list(zip(np.atleast_1d(blat).tolist(), np.atleast_1d(blon).tolist(),
                       np.atleast_1d(bh).tolist(), strict=True))  # fmt: skip
    text = survey_toml(LAT0, LON0, H0, model="A", drift_rate_mps=rate, latency_s=0.1,
                       offset_sigma_m=sig, beacons=beacons)  # fmt: skip
    d = Path(tempfile.mkdtemp(prefix="orvs-matrix-"))
    (d / f"survey_{grade}_{layout}.toml").write_text(text)
    return load_survey(d / f"survey_{grade}_{layout}.toml")


def flight(case: dict[str, Any]) -> dict[str, Any]:
    """The series of one case, in memory: sensor (every beacon's measurements
    in one time-ordered stream, ids 1..n in layout order), attitude, position,
    survey and the per-measurement true attitude-induced angle error
    (``att_err`` (n, 2) rad, aligned with the sensor series)."""
    from orvs import geometry
    from orvs.flightlog import AttitudeSeries, PositionSeries, SensorSeries
    from orvs_sim.aircraft.instruments import SensorConfig, simulate_sensors
    from orvs_sim.flight import sensor as sensor_mod
    from orvs_sim.flight.estimate import AttitudeErrorModel, attitude_estimate
    from orvs_sim.flight.layouts import LAYOUTS as NAMED
    from orvs_sim.flight.simulate import GPS_GRADES, gps_offset

    seed = int(case.get("seed", 1))
    grade = str(case["gps"])
    layout = str(case.get("layout", "one"))
    truth = _truth(GEOMETRIES[case["passes"]], float(case["duration_s"]), seed)
    b = float(case["bias_deg"])
    yaw = b if layout != "one" else 0.0
    model = AttitudeErrorModel(
        bias_roll_deg=b, bias_pitch_deg=-b, bias_yaw_deg=yaw,
        drift_deg=0.05 if case["drift"] else 0.0,
    )  # fmt: skip
    q_est, err = attitude_estimate(truth.t, truth.q_nb, model, seed=seed + 2)
    sc = SensorConfig(
        imu_rate_hz=RATE_HZ,
        mag_rate_hz=RATE_HZ,
        gps_latency_s=0.1,
        **GPS_GRADES[grade],  # type: ignore[arg-type]
    )
    sens = simulate_sensors(truth, sc, seed=seed + 1)
    gps_ned = sens.gps_pos + gps_offset(grade, seed + 4)
    per = []
    for k, (bn, be) in enumerate(NAMED[layout]):
        bned = np.array([bn, be, 0.0])
        ax, ay, rng_m, uz = sensor_mod.true_direction(truth.q_nb, truth.pos_ned, bned,
                                                      geometry.R_BS_DOWN)  # fmt: skip
        # beacon 1 keeps the one-beacon seed (the simulator's convention)
        f = sensor_mod.analytic_sensor(ax, ay, rng_m, uz, "A", seed + 3 + 1000 * k)
        ex, ey, _r, _u = sensor_mod.true_direction(q_est, truth.pos_ned, bned,
                                                   geometry.R_BS_DOWN)  # fmt: skip
        f["att_err_x"], f["att_err_y"] = ex - ax, ey - ay
        f["beacon_id"] = np.full(len(truth.t), k + 1, np.int64)
        f["t"] = truth.t
        per.append(f)
    # one stream in time order; at one instant the beacons in id order
    order = np.argsort(np.concatenate([f["t"] for f in per]), kind="stable")
    cat = {key: np.concatenate([f[key] for f in per])[order] for key in per[0]}
    import pymap3d

    lat, lon, alt = pymap3d.ned2geodetic(
        gps_ned[:, 0], gps_ned[:, 1], gps_ned[:, 2], LAT0, LON0, H0
    )
    n = len(cat["t"])
    sensor = SensorSeries(
        t=cat["t"], seq=np.arange(n, dtype=np.int64), status=cat["status"].astype(np.int64),
        angle_x=cat["angle_x"], angle_y=cat["angle_y"], sigma_x=cat["sigma_x"],
        sigma_y=cat["sigma_y"], snr_x=cat["snr_x"], snr_y=cat["snr_y"], clock="autopilot",
        beacon_id=cat["beacon_id"] if layout != "one" else None,
    )  # fmt: skip
    return {
        "sensor": sensor,
        "attitude": AttitudeSeries(t=truth.t.copy(), q=q_est, source="sim"),
        "position": PositionSeries(
            t=sens.gps_t,
            lat=np.asarray(lat),
            lon=np.asarray(lon),
            alt=np.asarray(alt),
            source="sim",
        ),
        "survey": _survey(grade, layout),
        "t": truth.t,
        "att_err": np.stack([cat["att_err_x"], cat["att_err_y"]], -1),
        "bias_deg": {"roll": b, "pitch": -b, "yaw": yaw},
        "euler_err": err,
    }


def used_index(sensor: Any, t: np.ndarray, mx: np.ndarray) -> np.ndarray:
    """Index into ``sensor`` of each used sample (time ``t``, angle ``mx``): at
    one instant several beacons share the time, the angle tells them apart."""
    j0 = np.searchsorted(sensor.t, t, side="left")
    j1 = np.searchsorted(sensor.t, t, side="right")
    out = j0.copy()
    for k in range(int(np.max(j1 - j0, initial=1))):
        c = np.minimum(j0 + k, len(sensor.t) - 1)
        hit = (c < j1) & (sensor.angle_x[c] == mx)
        out = np.where(hit, c, out)
    return out


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    """One case -> one record (JSON-ready): the truth, every reported figure,
    and whether each bound contains the truth (the bias bound and interval on
    every axis the verdict reports: roll, pitch, and yaw where observable,
    against the flight's bias; ``bias_error_deg`` is recovered minus it)."""
    from orvs_validate.align import Alignment
    from orvs_validate.analysis import analyse

    fl = flight(case)
    a = analyse(fl["sensor"], fl["attitude"], fl["position"], fl["survey"],
                Alignment(method="shared clock", offset_s=0.0, drift_ppm=0.0))  # fmt: skip
    j = used_index(fl["sensor"], a.samples.t, a.samples.mx)
    e = np.degrees(np.abs(fl["att_err"][j]))
    true_axes = {"pitch": float(e[:, 0].max()), "roll": float(e[:, 1].max())}
    true_max = max(true_axes.values())
    v = a.verdict
    axes = list(v.bias_deg)  # roll, pitch (+ yaw where observable)
    jt = np.clip(np.searchsorted(fl["t"], a.samples.t), 0, len(fl["t"]) - 1)
    mean_err = np.degrees(fl["euler_err"][jt].mean(axis=0))
    flight_bias = {"roll": float(mean_err[0]), "pitch": float(mean_err[1]),
                   "yaw": float(mean_err[2])}  # fmt: skip
    bias_err = {k: v.bias_deg[k] - flight_bias[k] for k in axes}
    rec: dict[str, Any] = dict(case)
    rec.setdefault("layout", "one")
    rec.update(
        true_max_error_deg=true_max,
        true_max_error_axes_deg=true_axes,
        injected_bias_deg=fl["bias_deg"],
        flight_bias_deg=flight_bias,
        bound_deg=v.attitude_error_bound_deg,
        bound_axes_deg=v.attitude_error_bound_axes_deg,
        bound_excess_deg=v.attitude_error_bound_deg - true_max,
        recovered_bias_deg=v.bias_deg,
        bias_sigma_deg=v.bias_sigma_deg,
        bias_error_deg=bias_err,
        bias_separable=v.bias_separable,
        bias_separable_axes=v.bias_separable_axes,
        within_pass_variation_deg=v.within_pass_variation_deg,
        comparison_figures_deg=a.bound_deg,
        n_passes=len(a.passes),
        n_used=len(a.samples.t),
        covered={
            "attitude_error_bound": bool(v.attitude_error_bound_deg >= true_max),
            "attitude_error_bound_axes": bool(
                all(v.attitude_error_bound_axes_deg[k] >= true_axes[k] for k in true_axes)
            ),
            "bias_bound": bool(all(v.bias_bound_deg[k] >= abs(flight_bias[k]) for k in axes)),
            "bias_interval": bool(
                all(abs(bias_err[k]) <= v.k_sigma * v.bias_sigma_deg[k] for k in axes)
            ),
        },
    )
    return rec


def run_matrix(
    case_list: Iterable[dict[str, Any]] | None = None,
    mapper: Callable[..., Iterable[dict[str, Any]]] = map,
) -> dict[str, Any]:
    """Map :func:`run_case` over the cases (``mapper(run_case, cases)``, e.g.
    ``map``, ``ProcessPoolExecutor().map`` or a Dask client's) and summarise."""
    recs = list(mapper(run_case, list(case_list if case_list is not None else cases())))
    return summarise(recs)


def summarise(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """``bound_coverage``: fraction of (case, bound) pairs whose bound contains
    the truth, over every bound the report calls one; ``bound_excess_rtk_deg``:
    median of bound minus true max error over the RTK cases; per grade the
    same median; the RTK bias error; the per-case table. The RTK figures and
    the per-grade medians are over the one-beacon cases (the issue-11 keys, as
    before); the several-beacon cases have their own keys under
    ``several_beacons``: their coverage, and per layout and grade the cases
    whose bias is separable (roll and pitch, and each axis), the median excess
    and the largest bias error."""
    checks = [c for r in recs for c in r["covered"].values()]
    several = [r for r in recs if r.get("layout", "one") != "one"]
    recs_all, recs = recs, [r for r in recs if r.get("layout", "one") == "one"]
    rtk = [r for r in recs if r["gps"] == "rtk"]
    by_grade = {
        g: float(np.median([r["bound_excess_deg"] for r in recs if r["gps"] == g]))
        for g in sorted({r["gps"] for r in recs})
    }
    # roll and pitch (issue 11's target; one beacon's weakly observed yaw is not in it)
    worst_bias = max(
        (abs(r["bias_error_deg"][k]) for r in rtk for k in ("roll", "pitch")),
        default=float("nan"),
    )
    return {
        "bound_coverage": float(np.mean(checks)) if checks else float("nan"),
        "bound_excess_rtk_deg": float(np.median([r["bound_excess_deg"] for r in rtk]))
        if rtk
        else float("nan"),
        "bound_excess_median_by_grade_deg": by_grade,
        "rtk_bias_error_max_deg": worst_bias,
        "several_beacons": _several(several),
        "n_cases": len(recs_all),
        "cases": recs_all,
    }


def _several(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """The several-beacon cases' figures (see :func:`summarise`)."""
    checks = [c for r in recs for c in r["covered"].values()]
    groups: dict[str, dict[str, Any]] = {}
    for lay in sorted({r["layout"] for r in recs}):
        for g in GRADES:
            rs = [r for r in recs if r["layout"] == lay and r["gps"] == g]
            if not rs:
                continue
            axes = ("roll", "pitch", "yaw")
            groups[f"{lay}/{g}"] = {
                "n_cases": len(rs),
                "separable": sum(bool(r["bias_separable"]) for r in rs),
                "separable_axes": {
                    a: sum(bool((r["bias_separable_axes"] or {}).get(a)) for r in rs) for a in axes
                },
                "bound_excess_median_deg": float(np.median([r["bound_excess_deg"] for r in rs])),
                "bias_error_max_deg": {
                    a: max(
                        (abs(r["bias_error_deg"][a]) for r in rs if a in r["bias_error_deg"]),
                        default=float("nan"),
                    )
                    for a in axes
                },
                "covered": sum(all(r["covered"].values()) for r in rs),
            }
    return {
        "bound_coverage": float(np.mean(checks)) if checks else float("nan"),
        "n_cases": len(recs),
        "by_layout_grade": groups,
    }


def table(res: dict[str, Any]) -> str:
    """The per-case table as text (one line a case)."""
    head = (
        f"{'layout':>6} {'bias':>5} {'gps':>6} {'passes':>11} {'dur':>4} {'drift':>5} {'true':>6} {'bound':>7} "
        f"{'excess':>7} {'roll b^':>8} {'+/-':>5} {'pitch b^':>8} {'+/-':>5} {'yaw b^':>7} {'+/-':>5} {'sep':>3} {'within':>6} ok"
    )
    lines = [head]
    for r in res["cases"]:
        ok = all(r["covered"].values())
        lines.append(
            f"{r.get('layout', 'one'):>6} {r['bias_deg']:+5.1f} {r['gps']:>6} {r['passes']:>11} {r['duration_s'] / 60:4.0f} "
            f"{'on' if r['drift'] else 'off':>5} {r['true_max_error_deg']:6.2f} {r['bound_deg']:7.2f} "
            f"{r['bound_excess_deg']:7.2f} {r['recovered_bias_deg']['roll']:+8.3f} {r['bias_sigma_deg']['roll']:5.2f} "
            f"{r['recovered_bias_deg']['pitch']:+8.3f} {r['bias_sigma_deg']['pitch']:5.2f} "
            + (
                f"{r['recovered_bias_deg']['yaw']:+7.3f} {r['bias_sigma_deg']['yaw']:5.2f} "
                if "yaw" in r["recovered_bias_deg"]
                else f"{'-':>7} {'-':>5} "  # yaw not observed
            )
            + f"{'y' if r['bias_separable'] else 'n':>3} {max(r['within_pass_variation_deg'].values()):6.2f} "
            f"{'ok' if ok else 'MISS'}"
        )
    lines.append(
        f"bound_coverage {res['bound_coverage']:.3f}  bound_excess_rtk_deg {res['bound_excess_rtk_deg']:.3f}  "
        f"rtk bias error max {res['rtk_bias_error_max_deg']:.3f} deg  cases {res['n_cases']}"
    )
    sb = res.get("several_beacons") or {}
    if sb.get("n_cases"):
        lines.append(
            f"several beacons: bound_coverage {sb['bound_coverage']:.3f} over {sb['n_cases']} cases"
        )
        lines.append(
            f"{'layout/gps':>13} {'cases':>5} {'sep':>4} {'roll':>4} {'pitch':>5} {'yaw':>4} "
            f"{'excess':>7} {'|roll e|':>8} {'|pitch e|':>9} {'|yaw e|':>7}"
        )
        for key, g in sb["by_layout_grade"].items():
            sa, be = g["separable_axes"], g["bias_error_max_deg"]
            lines.append(
                f"{key:>13} {g['n_cases']:5d} {g['separable']:4d} {sa['roll']:4d} {sa['pitch']:5d} "
                f"{sa['yaw']:4d} {g['bound_excess_median_deg']:7.2f} {be['roll']:8.3f} "
                f"{be['pitch']:9.3f} {be['yaw']:7.3f}"
            )
    return "\n".join(lines)
