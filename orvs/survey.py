"""The survey/config file of a validation flight (TOML).

Example (every key but the beacon positions has a default)::

    [[beacons]]               # one table per surveyed beacon (issue 14)
    id = 1                    # the id the sensor reports with its measurements (1..255)
    lat_deg = 40.0100000      # WGS84
    lon_deg = -105.2400000
    height_m = 1650.0         # same datum as the log's altitude (MSL for MAVLink/ArduPilot)
    model = "A"               # a beacon of hardware/frontend.toml [beacons.*]
    # power_w = 5.0           # override the model
    # beam_full_width_deg = 18.0
    # frequency_hz = 1000.0   # its square-wave frequency (frequency division)

    [[beacons]]               # a second beacon 10 m east of the first (a pair across a N-S track)
    id = 2
    lat_deg = 40.0100000
    lon_deg = -105.2398826
    height_m = 1650.0

    [mounting]
    rpy_deg = [0.0, 0.0, 0.0]        # R_BS (sensor to body), ZYX Euler
    lever_arm_m = [0.0, 0.0, 0.0]    # sensor aperture in body FRD
    gps_antenna_m = [0.0, 0.0, 0.0]  # GPS antenna in body FRD

    [expected]                 # expected attitude accuracy (thesis 7.3), 1-sigma
    roll_deg = 0.35
    pitch_deg = 0.55
    yaw_deg = 0.58

    [gps]                      # the receiver's error model (orvs_validate/error_model.py)
    grade = "thesis"           # "rtk", "cots" or "thesis": the defaults of the four keys below
                               # (not given: the grade nearest offset_sigma_m; thesis without it)
    drift_rate_mps = 0.4       # per-pass velocity error, 1-sigma (thesis 7.4: LEA-6H while stationary)
    latency_s = 0.1
    offset_sigma_m = 5.0       # absolute error, 1-sigma per axis: the verdict's GPS term (RTK: 0.02)
    noise_m = 0.2              # per-fix error beyond a pass's offset and drift, 1-sigma per axis
    noise_corr_s = 2.0         # its correlation time (first-order Gauss-Markov)

    [estimate]                 # the attitude estimate's error beyond a constant bias (Gauss-Markov)
    wander_deg = [0.05, 0.05, 0.15]   # slow wander, 1-sigma roll, pitch, yaw
    wander_corr_s = 60.0
    noise_deg = [0.01, 0.01, 0.03]    # fast noise, 1-sigma roll, pitch, yaw
    noise_corr_s = 0.1

    [time]                     # sensor clock -> autopilot clock, if known
    # sensor_offset_s = 1.37   # t_autopilot = offset + (1 + drift_ppm 1e-6) t_sensor
    # sensor_drift_ppm = 50.0

    [passes]
    min_samples = 10
    max_gap_s = 0.5
    fov_half_deg = 12.0        # the housing's field of view (6.2.1)
    max_sigma_deg = 0.5        # measurements with a larger own 1-sigma are not used

The one-beacon form of earlier surveys, a single ``[beacon]`` table with the
same keys but ``id``, still loads, as one beacon with id 1. Ids are unique.

A missing required key, an unknown (mistyped) key or a wrong type is one
OrvsError naming the file and the key (``beacons[2].lat_deg`` for the third
beacon).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orvs.errors import OrvsError

# Each GPS grade's error model, the defaults of the survey's [gps] keys (and the
# beacon planner's grades): per-pass offset (offset_sigma_m, 1-sigma per axis) and
# velocity error (drift_rate_mps), and the per-fix error beyond them (noise_m, a
# first-order Gauss-Markov process with correlation time noise_corr_s). "cots": a
# u-blox M8-class receiver, 2.5 m CEP (NEO-M8 data sheet UBX-15031086), whose error
# is a slowly varying bias (an Ornstein-Uhlenbeck process fits stationary L1 GPS far
# better than white noise: Soundy et al., Sensors 20(21) 6050, 2020): 3 m absolute,
# 0.1 m/s drift over a pass, and the roughness a pass's offset + drift cannot follow
# (its diffusion, 2 sigma^2 / tau = 0.017 m^2/s for a 1 m, 120 s wander, is
# 0.13 m over 2 s). "thesis": the thesis 7.4 receiver (LEA-6H, drift "as high as
# 0.4 m/s"), 5 m absolute; its roughness a 0.2 m/sqrt(s) random walk's (0.2 m
# over 2 s). "rtk": 2 cm, 0.01 m/s, 2 cm per fix.
GPS_GRADE_DEFAULTS: dict[str, dict[str, float]] = {
    "rtk": {"offset_sigma_m": 0.02, "drift_rate_mps": 0.01, "noise_m": 0.02, "noise_corr_s": 0.2},
    "cots": {"offset_sigma_m": 3.0, "drift_rate_mps": 0.1, "noise_m": 0.13, "noise_corr_s": 2.0},
    "thesis": {"offset_sigma_m": 5.0, "drift_rate_mps": 0.4, "noise_m": 0.2, "noise_corr_s": 2.0},
}

# section -> key -> (type, default or REQUIRED)
REQUIRED = object()
SCHEMA: dict[str, dict[str, tuple[type | tuple[type, ...], object]]] = {
    "beacon": {
        "lat_deg": ((int, float), REQUIRED),
        "lon_deg": ((int, float), REQUIRED),
        "height_m": ((int, float), REQUIRED),
        "model": (str, "A"),
        "power_w": ((int, float), None),
        "beam_full_width_deg": ((int, float), None),
    },
    "mounting": {
        "rpy_deg": (list, [0.0, 0.0, 0.0]),
        "lever_arm_m": (list, [0.0, 0.0, 0.0]),
        "gps_antenna_m": (list, [0.0, 0.0, 0.0]),
    },
    "expected": {
        "roll_deg": ((int, float), 0.35),
        "pitch_deg": ((int, float), 0.55),
        "yaw_deg": ((int, float), 0.58),
    },
    "gps": {
        "grade": (str, None),  # None: the grade nearest offset_sigma_m (thesis without it)
        "drift_rate_mps": ((int, float), None),  # None: the grade's (GPS_GRADE_DEFAULTS)
        "latency_s": ((int, float), 0.1),
        "offset_sigma_m": ((int, float), None),
        "noise_m": ((int, float), None),
        "noise_corr_s": ((int, float), None),
    },
    "estimate": {
        "wander_deg": (list, [0.05, 0.05, 0.15]),
        "wander_corr_s": ((int, float), 60.0),
        "noise_deg": (list, [0.01, 0.01, 0.03]),
        "noise_corr_s": ((int, float), 0.1),
    },
    "time": {
        "sensor_offset_s": ((int, float), None),
        "sensor_drift_ppm": ((int, float), 0.0),
    },
    "passes": {
        "min_samples": (int, 10),
        "max_gap_s": ((int, float), 0.5),
        "fov_half_deg": ((int, float), 12.0),
        "max_sigma_deg": ((int, float), 0.5),
    },
}


@dataclass
class Survey:
    path: Path
    beacon_lat_deg: float
    beacon_lon_deg: float
    beacon_height_m: float
    beacon_model: str
    beacon_power_w: float | None  # override of the model's (frontend.toml [beacons.*])
    beacon_beam_deg: float | None
    r_bs: np.ndarray  # (3, 3) sensor -> body
    mounting_rpy_deg: tuple[float, float, float]
    lever_arm_m: np.ndarray
    gps_antenna_m: np.ndarray
    expected_roll_deg: float
    expected_pitch_deg: float
    expected_yaw_deg: float
    gps_drift_rate_mps: float
    gps_latency_s: float
    gps_offset_sigma_m: float
    sensor_offset_s: float | None
    sensor_drift_ppm: float
    min_samples: int
    max_gap_s: float
    fov_half_deg: float
    max_sigma_deg: float
    raw: dict[str, dict[str, object]] = field(default_factory=dict)
    # the GPS's per-fix error (m, 1-sigma per axis) and its correlation time (s), and
    # the attitude estimate's wander and fast noise (deg roll, pitch, yaw; s): the
    # error model of orvs_validate.error_model beyond the per-pass offset and drift
    gps_grade: str = "thesis"
    gps_noise_m: float = 0.2
    gps_noise_corr_s: float = 2.0
    wander_deg: tuple[float, float, float] = (0.05, 0.05, 0.15)
    wander_corr_s: float = 60.0
    att_noise_deg: tuple[float, float, float] = (0.01, 0.01, 0.03)
    att_noise_corr_s: float = 0.1
    # every surveyed beacon; the beacon_* fields above are beacons[0] (one-beacon code)
    beacons: tuple[SurveyBeacon, ...] = ()

    def __post_init__(self) -> None:
        if not self.beacons:
            self.beacons = (
                SurveyBeacon(
                    1,
                    self.beacon_lat_deg,
                    self.beacon_lon_deg,
                    self.beacon_height_m,
                    self.beacon_model,
                    self.beacon_power_w,
                    self.beacon_beam_deg,
                ),
            )

    def beacon_ned_table(self) -> np.ndarray:
        """(n_beacons, 3) NED m of every surveyed beacon about the first (the
        NED origin of a validation and of the reference estimator)."""
        from orvs.geometry import geodetic_to_ned

        b = self.beacons
        return np.asarray(
            geodetic_to_ned(
                np.array([x.lat_deg for x in b]),
                np.array([x.lon_deg for x in b]),
                np.array([x.height_m for x in b]),
                b[0].lat_deg,
                b[0].lon_deg,
                b[0].height_m,
            ),
            float,
        ).reshape(-1, 3)

    def with_beacons(self, beacons: tuple[SurveyBeacon, ...]) -> Survey:
        """A copy with another beacon list (the first also in the beacon_* fields)."""
        import dataclasses

        b = beacons[0]
        return dataclasses.replace(
            self,
            beacons=tuple(beacons),
            beacon_lat_deg=b.lat_deg,
            beacon_lon_deg=b.lon_deg,
            beacon_height_m=b.height_m,
            beacon_model=b.model,
            beacon_power_w=b.power_w,
            beacon_beam_deg=b.beam_deg,
        )

    def settings(self) -> dict[str, object]:
        """Every value used, for the report's inputs-and-settings table."""
        out: dict[str, object] = {}
        for sec, keys in SCHEMA.items():
            if sec == "beacon" and len(self.beacons) > 1:
                continue  # every beacon below, not only the first
            for k in keys:
                out[f"{sec}.{k}"] = self.raw.get(sec, {}).get(k)
        if len(self.beacons) > 1:
            for i, b in enumerate(self.beacons):
                for k, v in vars(b).items():
                    out[f"beacons[{i}].{k}"] = v
        return out


# one beacon's keys in the [[beacons]] array (the old [beacon] table has them but id)
BEACON_SCHEMA: dict[str, tuple[type | tuple[type, ...], object]] = {
    "id": (int, REQUIRED),
    **SCHEMA["beacon"],
    "frequency_hz": ((int, float), None),
}
BEACON_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "id": (1.0, 255.0, True, True),
    "lat_deg": (-90.0, 90.0, True, True),
    "lon_deg": (-180.0, 360.0, True, True),
    "height_m": (-500.0, 9000.0, True, True),
    "power_w": (0.0, 1000.0, False, True),
    "beam_full_width_deg": (0.0, 180.0, False, True),
    "frequency_hz": (0.0, 1e6, False, True),
}


@dataclass(frozen=True)
class SurveyBeacon:
    """One surveyed beacon: WGS84 position (height on the log's datum) and model."""

    id: int
    lat_deg: float
    lon_deg: float
    height_m: float
    model: str = "A"
    power_w: float | None = None  # override of the model's (frontend.toml [beacons.*])
    beam_deg: float | None = None
    frequency_hz: float | None = None


# key -> (low, high, low inclusive, high inclusive): every number must be finite and in range
RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "beacon.lat_deg": (-90.0, 90.0, True, True),
    "beacon.lon_deg": (-180.0, 360.0, True, True),
    "beacon.height_m": (-500.0, 9000.0, True, True),
    "beacon.power_w": (0.0, 1000.0, False, True),
    "beacon.beam_full_width_deg": (0.0, 180.0, False, True),
    "mounting.rpy_deg": (-360.0, 360.0, True, True),
    "mounting.lever_arm_m": (-10.0, 10.0, True, True),
    "mounting.gps_antenna_m": (-10.0, 10.0, True, True),
    "expected.roll_deg": (0.0, 45.0, False, True),
    "expected.pitch_deg": (0.0, 45.0, False, True),
    "expected.yaw_deg": (0.0, 180.0, False, True),
    "gps.drift_rate_mps": (0.0, 50.0, True, True),
    "gps.latency_s": (0.0, 5.0, True, True),
    "gps.offset_sigma_m": (0.0, 1000.0, True, True),
    "gps.noise_m": (0.0, 100.0, True, True),
    "gps.noise_corr_s": (0.0, 1e5, False, True),
    "estimate.wander_deg": (0.0, 45.0, True, True),
    "estimate.wander_corr_s": (0.0, 1e6, False, True),
    "estimate.noise_deg": (0.0, 45.0, True, True),
    "estimate.noise_corr_s": (0.0, 1e4, False, True),
    "time.sensor_offset_s": (-1e9, 1e9, True, True),
    "time.sensor_drift_ppm": (-1e5, 1e5, True, True),
    "passes.min_samples": (1.0, 1e6, True, True),
    "passes.max_gap_s": (0.0, 3600.0, False, True),
    "passes.fov_half_deg": (0.0, 90.0, False, False),
    "passes.max_sigma_deg": (0.0, 90.0, False, True),
}


def _table(
    given: dict[str, Any],
    schema: dict[str, tuple[type | tuple[type, ...], object]],
    path: Path,
    name: str,
) -> dict[str, Any]:
    """One TOML table against its schema: unknown keys refused (with the nearest
    known one), types checked, defaults filled in, required keys demanded."""
    for k in given:
        if k not in schema:
            near = difflib.get_close_matches(k, schema, n=1)
            hint = f" (did you mean {name}.{near[0]}?)" if near else ""
            raise OrvsError(f"{path}: unknown key {name}.{k}{hint}")
    vals: dict[str, Any] = {}
    for k, (ty, default) in schema.items():
        if k in given:
            v = given[k]
            if isinstance(v, bool) or not isinstance(v, ty):
                want = ty.__name__ if isinstance(ty, type) else "a number"
                raise OrvsError(f"{path}: {name}.{k}: expected {want}, got {v!r}")
        elif default is REQUIRED:
            raise OrvsError(f"{path}: missing required key {name}.{k}")
        else:
            v = default
        vals[k] = v
    return vals


def _check_ranges(vals: dict[str, dict[str, object]], path: Path) -> None:
    """Every number finite and in its range, one error naming key and value."""
    for key, (lo, hi, lo_in, hi_in) in RANGES.items():
        sec, k = key.split(".")
        v = vals[sec][k]
        if v is None:
            continue
        for x in v if isinstance(v, list) else [v]:
            if not isinstance(x, int | float) or isinstance(x, bool):
                continue  # the type check names it
            bad = (
                not math.isfinite(x)
                or x < lo
                or x > hi
                or (x == lo and not lo_in)
                or (x == hi and not hi_in)
            )
            if bad:
                lb, hb = "[" if lo_in else "(", "]" if hi_in else ")"
                raise OrvsError(
                    f"{path}: {key} = {v!r}: expected a finite number in {lb}{lo:g}, {hi:g}{hb}"
                )


def _check_beacon_ranges(b: dict[str, object], path: Path, name: str) -> None:
    for k, (lo, hi, lo_in, hi_in) in BEACON_RANGES.items():
        x = b.get(k)
        if x is None or not isinstance(x, int | float) or isinstance(x, bool):
            continue
        if (
            not math.isfinite(x)
            or x < lo
            or x > hi
            or (x == lo and not lo_in)
            or (x == hi and not hi_in)
        ):
            lb, hb = "[" if lo_in else "(", "]" if hi_in else ")"
            raise OrvsError(
                f"{path}: {name}.{k} = {x!r}: expected a finite number in {lb}{lo:g}, {hi:g}{hb}"
            )


def _load_beacons(data: dict[str, object], path: Path) -> tuple[SurveyBeacon, ...]:
    """The [[beacons]] array, or the old single [beacon] table as id 1."""
    arr = data.get("beacons")
    if arr is None:
        return ()
    if "beacon" in data:
        raise OrvsError(f"{path}: both [beacon] and [[beacons]]: give the beacons in one form")
    if not (isinstance(arr, list) and arr and all(isinstance(x, dict) for x in arr)):
        raise OrvsError(f"{path}: beacons: expected an array of [[beacons]] tables")
    out: list[SurveyBeacon] = []
    for i, given in enumerate(arr):
        name = f"beacons[{i}]"
        vals = _table(given, BEACON_SCHEMA, path, name)
        _check_beacon_ranges(vals, path, name)
        bid = int(vals["id"])
        if any(b.id == bid for b in out):
            raise OrvsError(f"{path}: {name}.id = {bid}: ids must be unique")

        def _opt(k: str, vals: dict[str, object] = vals) -> float | None:
            v = vals[k]
            return None if v is None else float(v)  # type: ignore[arg-type]

        out.append(
            SurveyBeacon(
                id=bid,
                lat_deg=float(vals["lat_deg"]),
                lon_deg=float(vals["lon_deg"]),
                height_m=float(vals["height_m"]),
                model=str(vals["model"]),
                power_w=_opt("power_w"),
                beam_deg=_opt("beam_full_width_deg"),
                frequency_hz=_opt("frequency_hz"),
            )
        )
    return tuple(out)


def _nearest_grade(offset_sigma_m: object) -> str:
    """The grade whose absolute error is nearest (log scale) a stated one; thesis if none."""
    if not isinstance(offset_sigma_m, int | float) or isinstance(offset_sigma_m, bool):
        return "thesis"
    x = math.log(max(float(offset_sigma_m), 1e-4))
    return min(
        GPS_GRADE_DEFAULTS,
        key=lambda g: abs(math.log(GPS_GRADE_DEFAULTS[g]["offset_sigma_m"]) - x),
    )


def _vec3(v: object, path: Path, key: str) -> np.ndarray:
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, int | float) for x in v)):
        raise OrvsError(f"{path}: {key}: expected a list of 3 numbers, got {v!r}")
    return np.asarray(v, float)


def load_survey(path: str | Path) -> Survey:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise OrvsError(f"{path}: survey file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise OrvsError(f"{path}: not valid TOML ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise OrvsError(f"{path}: not a text file") from exc
    vals: dict[str, dict[str, Any]] = {}  # checked per key above: numbers, strings, lists
    beacons = _load_beacons(data, path)
    if beacons:
        b0 = beacons[0]
        data = {k: v for k, v in data.items() if k != "beacons"}
        data["beacon"] = {
            "lat_deg": b0.lat_deg,
            "lon_deg": b0.lon_deg,
            "height_m": b0.height_m,
            "model": b0.model,
        }
        if b0.power_w is not None:
            data["beacon"]["power_w"] = b0.power_w
        if b0.beam_deg is not None:
            data["beacon"]["beam_full_width_deg"] = b0.beam_deg
    for sec in data:
        if sec not in SCHEMA:
            near = difflib.get_close_matches(sec, SCHEMA, n=1)
            hint = f" (did you mean [{near[0]}]?)" if near else ""
            raise OrvsError(
                f"{path}: unknown section [{sec}]{hint}; expected one of "
                f"{', '.join(s for s in SCHEMA if s != 'beacon')}, [[beacons]]"
            )
        if not isinstance(data[sec], dict):
            raise OrvsError(f"{path}: {sec}: expected a [{sec}] table")
    for sec, keys in SCHEMA.items():
        vals[sec] = _table(data.get(sec, {}), keys, path, sec)
    grade = str(vals["gps"]["grade"] or _nearest_grade(vals["gps"]["offset_sigma_m"]))
    vals["gps"]["grade"] = grade
    if grade not in GPS_GRADE_DEFAULTS:
        raise OrvsError(
            f"{path}: gps.grade = {grade!r}: expected one of {', '.join(GPS_GRADE_DEFAULTS)}"
        )
    for k, v in GPS_GRADE_DEFAULTS[grade].items():
        if vals["gps"][k] is None:
            vals["gps"][k] = v
    _check_ranges(vals, path)
    b = vals["beacon"]
    model = str(b["model"])
    if not (-90 <= float(b["lat_deg"]) <= 90 and -180 <= float(b["lon_deg"]) <= 360):
        raise OrvsError(
            f"{path}: beacon.lat_deg/lon_deg out of range: {b['lat_deg']}, {b['lon_deg']}"
        )
    m = vals["mounting"]
    rpy = _vec3(m["rpy_deg"], path, "mounting.rpy_deg")
    from orvs.geometry import rotation_from_rpy_deg

    g, e, ps, tm = vals["gps"], vals["expected"], vals["passes"], vals["time"]
    est = vals["estimate"]
    wander = _vec3(est["wander_deg"], path, "estimate.wander_deg")
    att_noise = _vec3(est["noise_deg"], path, "estimate.noise_deg")
    for sec, k in (("gps", "drift_rate_mps"), ("gps", "latency_s"), ("gps", "offset_sigma_m")):
        if float(vals[sec][k]) < 0:
            raise OrvsError(f"{path}: {sec}.{k}: expected >= 0, got {vals[sec][k]}")
    return Survey(
        path=path,
        beacon_lat_deg=float(b["lat_deg"]),
        beacon_lon_deg=float(b["lon_deg"]),
        beacon_height_m=float(b["height_m"]),
        beacon_model=model,
        beacon_power_w=None if b["power_w"] is None else float(b["power_w"]),
        beacon_beam_deg=None
        if b["beam_full_width_deg"] is None
        else float(b["beam_full_width_deg"]),
        r_bs=rotation_from_rpy_deg(*rpy),
        mounting_rpy_deg=(float(rpy[0]), float(rpy[1]), float(rpy[2])),
        lever_arm_m=_vec3(m["lever_arm_m"], path, "mounting.lever_arm_m"),
        gps_antenna_m=_vec3(m["gps_antenna_m"], path, "mounting.gps_antenna_m"),
        expected_roll_deg=float(e["roll_deg"]),
        expected_pitch_deg=float(e["pitch_deg"]),
        expected_yaw_deg=float(e["yaw_deg"]),
        gps_drift_rate_mps=float(g["drift_rate_mps"]),
        gps_latency_s=float(g["latency_s"]),
        gps_offset_sigma_m=max(float(g["offset_sigma_m"]), 1e-4),
        sensor_offset_s=None if tm["sensor_offset_s"] is None else float(tm["sensor_offset_s"]),
        sensor_drift_ppm=float(tm["sensor_drift_ppm"]),
        min_samples=int(ps["min_samples"]),
        max_gap_s=float(ps["max_gap_s"]),
        fov_half_deg=float(ps["fov_half_deg"]),
        max_sigma_deg=float(ps["max_sigma_deg"]),
        raw=vals,
        beacons=beacons,
        gps_grade=grade,
        gps_noise_m=float(g["noise_m"]),
        gps_noise_corr_s=float(g["noise_corr_s"]),
        wander_deg=(float(wander[0]), float(wander[1]), float(wander[2])),
        wander_corr_s=float(est["wander_corr_s"]),
        att_noise_deg=(float(att_noise[0]), float(att_noise[1]), float(att_noise[2])),
        att_noise_corr_s=float(est["noise_corr_s"]),
    )
