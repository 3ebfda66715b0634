"""A synthetic validation flight, written as the real thing would be.

Truth from :func:`orvs_sim.aircraft.simulate_truth` (circuits or straight
passes over the beacon in Dryden turbulence), inertial/magnetic/GPS data from
:func:`orvs_sim.aircraft.instruments.simulate_sensors` (GPS with latency and a
random-walk drift, or RTK-grade), an attitude estimate with a known error
(:mod:`orvs_sim.flight.estimate`) and the beacon sensor
(:mod:`orvs_sim.flight.sensor`: the front end and the C core, or the one
beacon measurement model :mod:`orvs_sim.beacon`). Outputs in ``out``:

- ``flight.tlog``: autopilot + sensor on one clock (shared-clock case);
- ``sensor.tlog`` (``separate_sensor``): the sensor's messages alone on its own
  clock, ``t_autopilot = offset + (1 + drift_ppm 1e-6) t_sensor``;
- ``survey.toml``: the beacons' WGS84 positions (``[[beacons]]``, ids 1..n in
  ``layout_ne_m`` order) and the GPS settings;
- ``truth.npz`` + ``truth.json``: true attitude and position, the injected
  errors, the clock parameters and the attitude-induced angle error at each
  measurement (what a perfect sensor and GPS would see) for the tests.

Several beacons (issue 14): ``layout_ne_m`` gives each beacon's (north, east)
position in m relative to the point the passes cross; every beacon is measured
at every sensor instant (in view or not, with its status bits), one
ORVS_MEASUREMENT per beacon with its ``beacon_id``. Each beacon goes through
the one-beacon sensor model on its own (no crosstalk between beacons: the core
helper's frequency-division figures bound that separately).

The autopilot clock starts ``boot_s`` before the truth's t = 0.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orvs import geometry, status
from orvs_sim.flight.estimate import AttitudeErrorModel, attitude_estimate

GPS_GRADES = {
    # pos sigma h/v (m), vel sigma h/v (m/s), random-walk drift (m/s rms rate)
    "rtk": dict(
        gps_pos_sigma_h=0.02,
        gps_pos_sigma_v=0.02,
        gps_vel_sigma_h=0.02,
        gps_vel_sigma_v=0.02,
        gps_drift_mps=0.0,
    ),
    "thesis": dict(
        gps_pos_sigma_h=0.05,
        gps_pos_sigma_v=0.1,
        gps_vel_sigma_h=0.05,
        gps_vel_sigma_v=0.1,
        gps_drift_mps=0.2,
    ),
    # a COTS (u-blox M8-class) receiver: 2.5 m CEP (NEO-M8 data sheet UBX-15031086)
    # made of a constant (GPS_OFFSET_M) and a slowly varying error (Gauss-Markov,
    # 1 m / 1.5 m over 120 s: instruments.py cites why), with little fix-to-fix
    # noise (the receiver's navigation filter smooths its 5 Hz output)
    "cots": dict(
        gps_pos_sigma_h=0.03,
        gps_pos_sigma_v=0.06,
        gps_vel_sigma_h=0.05,
        gps_vel_sigma_v=0.1,
        gps_drift_mps=0.0,
        gps_gm_sigma_h=1.0,
        gps_gm_sigma_v=1.5,
        gps_gm_tau_s=120.0,
    ),
}
# constant absolute error per flight, 1-sigma per axis (m): horizontal, vertical
GPS_OFFSET_M = {"rtk": (0.0, 0.0), "thesis": (0.0, 0.0), "cots": (2.0, 3.0)}
# what the survey states for each grade: [gps] drift_rate_mps, offset_sigma_m
# (the COTS drift: the 1 m / 120 s wander moves ~0.16 m over a 1.6 s pass, 0.1 m/s)
GPS_SURVEY = {"rtk": (0.0, 0.02), "thesis": (0.4, 5.0), "cots": (0.1, 3.0)}


def gps_offset(grade: str, seed: int) -> np.ndarray:
    """The grade's constant absolute GPS error of one flight (NED m)."""
    h, v = GPS_OFFSET_M[grade]
    return np.random.default_rng(seed).standard_normal(3) * np.array([h, h, v])


@dataclass
class FlightConfig:
    duration_s: float = 240.0
    pattern: str = "passes"
    altitude_m: float = 40.0
    wind_mps: float = 3.0
    speed_mps: float = 12.0
    seed: int = 1
    gps: str = "thesis"  # a key of GPS_GRADES: "rtk", "cots" or "thesis"
    gps_latency_s: float = 0.1
    attitude_error: AttitudeErrorModel = field(default_factory=AttitudeErrorModel)
    sensor_model: str = "core"  # "core" (front end + C core) or "analytic"
    beacon: str = "A"
    imu_rate_hz: float = 200.0
    attitude_rate_hz: float = 50.0
    gps_rate_hz: float = 5.0
    sensor_rate_hz: float = 50.0
    shared_sensor: bool = True  # ORVS messages in flight.tlog
    separate_sensor: bool = False  # and/or in sensor.tlog on the sensor's own clock
    clock_offset_s: float = 1.37
    clock_drift_ppm: float = 50.0
    boot_s: float = 30.0
    lat0_deg: float = 40.0105
    lon0_deg: float = -105.2437
    h0_m: float = 1650.0
    # beacons (north, east) m from the pattern's crossing point; ids 1..n
    layout_ne_m: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    track_deg: float = 0.0  # ground track of the passes (0: north-south)


def simulate_flight(cfg: FlightConfig, out: str | Path, progress: bool = False) -> dict[str, Any]:
    from orvs_sim.aircraft import TruthConfig, simulate_truth
    from orvs_sim.aircraft.instruments import SensorConfig, simulate_sensors
    from orvs_sim.flight import sensor as sensor_mod
    from orvs_sim.flight.writer import Stream, encoders, sensor_streams, write_tlog

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    truth = simulate_truth(
        TruthConfig(
            duration_s=cfg.duration_s,
            wind_mps=cfg.wind_mps,
            pattern=cfg.pattern,
            altitude_m=cfg.altitude_m,
            speed_mps=cfg.speed_mps,
            seed=cfg.seed,
            track_deg=cfg.track_deg,
        ),
        rate_hz=cfg.imu_rate_hz,
    )
    sc = SensorConfig(
        imu_rate_hz=cfg.imu_rate_hz,
        mag_rate_hz=cfg.imu_rate_hz,
        gps_rate_hz=cfg.gps_rate_hz,
        gps_latency_s=cfg.gps_latency_s,
        **GPS_GRADES[cfg.gps],  # type: ignore[arg-type]  # the grade's float fields only
    )
    sens = simulate_sensors(truth, sc, seed=cfg.seed + 1)
    sens.gps_pos = sens.gps_pos + gps_offset(cfg.gps, cfg.seed + 4)
    q_est, err = attitude_estimate(truth.t, truth.q_nb, cfg.attitude_error, seed=cfg.seed + 2)

    # beacon sensor at its rate, on the truth grid
    step = round(cfg.imu_rate_hz / cfg.sensor_rate_hz)
    si = np.arange(0, len(truth.t), step)
    per: list[dict[str, Any]] = []
    for k, (bn, be) in enumerate(cfg.layout_ne_m):
        beacon_ned = np.array([bn, be, 0.0])
        ax, ay, rng_m, uz = sensor_mod.true_direction(
            truth.q_nb[si], truth.pos_ned[si], beacon_ned, geometry.R_BS_DOWN
        )
        seed_k = cfg.seed + 3 + 1000 * k  # beacon 1 keeps the one-beacon seed
        if cfg.sensor_model == "core":
            fk = sensor_mod.core_sensor(
                truth.t[si], ax, ay, rng_m, uz, cfg.beacon, seed_k, progress
            )
            tk = fk.pop("time")
        else:
            fk = sensor_mod.analytic_sensor(ax, ay, rng_m, uz, cfg.beacon, seed_k)
            tk = truth.t[si]
        # attitude-induced angle error a perfect sensor and GPS would see
        ex, ey, _r, _u = sensor_mod.true_direction(
            q_est[si], truth.pos_ned[si], beacon_ned, geometry.R_BS_DOWN
        )
        fk["beacon_id"] = np.full(len(tk), k + 1, np.int64)
        per.append(dict(f=fk, t=tk, ax=ax, ay=ay, ex=ex, ey=ey, rng=rng_m))
    # one time-ordered stream of every beacon's measurements (stable: id order at a tie)
    t_meas = np.concatenate([d["t"] for d in per])
    order = np.argsort(t_meas, kind="stable")
    t_meas = t_meas[order]
    f = {key: np.concatenate([d["f"][key] for d in per])[order] for key in per[0]["f"]}
    ax, ay, ex, ey, rng_m = (
        np.concatenate([d[key] for d in per])[order] for key in ("ax", "ay", "ex", "ey", "rng")
    )

    mod, ap, sn = encoders()
    boot = cfg.boot_s
    att_i = np.arange(0, len(truth.t), round(cfg.imu_rate_hz / cfg.attitude_rate_hz))
    lat, lon, alt = _geodetic(sens.gps_pos, cfg)
    t_att = truth.t[att_i] + boot
    t_imu = sens.imu_t + boot
    t_gps = sens.gps_t + boot
    om = truth.omega_b

    def att_msg(i: int) -> Any:
        k = att_i[i]
        q = q_est[k]
        return mod.MAVLink_attitude_quaternion_message(
            round(t_att[i] * 1e3),
            *map(float, q),
            float(om[k, 0]),
            float(om[k, 1]),
            float(om[k, 2]),
            [0.0] * 4,
        )

    mag_i = np.clip(np.searchsorted(sens.mag_t, sens.imu_t), 0, len(sens.mag_t) - 1)

    def imu_msg(i: int) -> Any:
        a, g, m = sens.accel[i], sens.gyro[i], sens.mag[mag_i[i]]
        return mod.MAVLink_highres_imu_message(
            round(t_imu[i] * 1e6),
            *map(float, a),
            *map(float, g),
            *map(float, m),
            0.0,
            0.0,
            0.0,
            20.0,
            0x1FF,
            0,
        )

    vel = sens.gps_vel
    fix = 6 if cfg.gps == "rtk" else 3

    def gps_msg(i: int) -> Any:
        vn, ve = float(vel[i, 0]), float(vel[i, 1])
        cog = (math.degrees(math.atan2(ve, vn)) + 360.0) % 360.0
        return mod.MAVLink_gps_raw_int_message(
            round(t_gps[i] * 1e6), fix, round(lat[i] * 1e7), round(lon[i] * 1e7),
            round(alt[i] * 1e3), 80, 120, round(math.hypot(vn, ve) * 100), round(cog * 100) % 36000, 14,
        )  # fmt: skip

    def gpi_msg(i: int) -> Any:
        return mod.MAVLink_global_position_int_message(
            round(t_gps[i] * 1e3), round(lat[i] * 1e7), round(lon[i] * 1e7),
            round(alt[i] * 1e3), round((alt[i] - cfg.h0_m) * 1e3),
            *(round(v * 100) for v in vel[i]), 65535,
        )  # fmt: skip

    t_hb = np.arange(0.0, truth.t[-1], 1.0) + boot

    def hb_msg(i: int) -> Any:
        return mod.MAVLink_heartbeat_message(1, 3, 209, 10, 4, 3)

    streams = [
        Stream(t_hb, hb_msg, ap),
        Stream(t_att, att_msg, ap),
        Stream(t_imu, imu_msg, ap),
        Stream(t_gps, gps_msg, ap),
        Stream(t_gps, gpi_msg, ap),
    ]
    t_ap_meas = t_meas + boot
    if cfg.shared_sensor:
        streams += sensor_streams(mod, sn, t_ap_meas, np.round(t_ap_meas * 1e6).astype(np.int64), f)
    paths = {"tlog": out / "flight.tlog", "survey": out / "survey.toml", "truth": out / "truth.npz"}
    n_msgs = write_tlog(paths["tlog"], streams)
    if cfg.separate_sensor:
        t_s = (t_ap_meas - cfg.clock_offset_s) / (1 + cfg.clock_drift_ppm * 1e-6)
        paths["sensor_tlog"] = out / "sensor.tlog"
        write_tlog(
            paths["sensor_tlog"],
            sensor_streams(mod, sn, t_s, np.round(t_s * 1e6).astype(np.int64), f),
            epoch_s=1_773_100_000.0,
        )

    drift_rate, offset_sigma = GPS_SURVEY[cfg.gps]
    ne = np.asarray(cfg.layout_ne_m, float).reshape(-1, 2)
    blat, blon, bh = _geodetic(np.column_stack([ne, np.zeros(len(ne))]), cfg)
    paths["survey"].write_text(
        survey_toml(
            cfg.lat0_deg, cfg.lon0_deg, cfg.h0_m, model=cfg.beacon,
            drift_rate_mps=drift_rate, latency_s=cfg.gps_latency_s, offset_sigma_m=offset_sigma,
            beacons=list(zip(blat.tolist(), blon.tolist(), bh.tolist(), strict=True)),
            grade=cfg.gps, estimate=cfg.attitude_error,
        )
    )  # fmt: skip
    valid = (f["status"].astype(np.int64) & status.invalid_mask()) == 0
    np.savez_compressed(
        paths["truth"],
        t_meas=t_ap_meas,
        valid=valid,
        true_angle_x=ax,
        true_angle_y=ay,
        att_err_angle_x=ex - ax,
        att_err_angle_y=ey - ay,
        range_m=rng_m,
        beacon_id=f["beacon_id"],
        t_truth=truth.t[att_i] + boot,
        pos_ned=truth.pos_ned[att_i],
        q_true=truth.q_nb[att_i],
        q_est=q_est[att_i],
        euler_err=err[att_i],
        gps_t=t_gps,
        gps_err_ned=sens.gps_pos
        - np.stack(
            [
                np.interp(sens.gps_t - cfg.gps_latency_s, truth.t, truth.pos_ned[:, k])
                for k in range(3)
            ],
            -1,
        ),
    )
    meta = {
        "config": _jsonable(asdict(cfg)),
        "bias_roll_deg": cfg.attitude_error.bias_roll_deg,
        "bias_pitch_deg": cfg.attitude_error.bias_pitch_deg,
        "bias_yaw_deg": cfg.attitude_error.bias_yaw_deg,
        "n_beacons": len(cfg.layout_ne_m),
        "clock_offset_s": cfg.clock_offset_s,
        "clock_drift_ppm": cfg.clock_drift_ppm,
        "n_messages": n_msgs,
        "n_measurements": len(t_meas),
        "n_valid": int(valid.sum()),
        "max_att_err_angle_deg": float(
            np.degrees(np.max(np.abs(np.concatenate([(ex - ax)[valid], (ey - ay)[valid]]))))
            if valid.any()
            else float("nan")
        ),
        "paths": {k: str(v) for k, v in paths.items()},
    }
    (out / "truth.json").write_text(json.dumps(meta, indent=1))
    return meta


def survey_toml(
    lat_deg: float,
    lon_deg: float,
    height_m: float,
    *,
    model: str,
    drift_rate_mps: float,
    latency_s: float,
    offset_sigma_m: float,
    beacons: list[tuple[float, float, float]] | None = None,
    grade: str | None = None,
    estimate: AttitudeErrorModel | None = None,
) -> str:
    """The flight's survey file, in the format orvs/survey.py documents: one
    ``[beacon]`` (the old form) or, with ``beacons`` (lat, lon, height each),
    a ``[[beacons]]`` array with ids 1..n. ``grade``: the [gps] grade (the
    defaults of its per-fix error); ``estimate``: the attitude error model, as
    the survey's [estimate] section states it (yaw 3x, as simulated)."""
    if beacons is None or len(beacons) <= 1:
        b = (
            f'[beacon]\nlat_deg = {lat_deg:.9f}\nlon_deg = {lon_deg:.9f}\nheight_m = {height_m:.3f}\nmodel = "{model}"\n\n'
        )  # fmt: skip
        if beacons:
            la, lo, h = beacons[0]
            b = f'[beacon]\nlat_deg = {la:.9f}\nlon_deg = {lo:.9f}\nheight_m = {h:.3f}\nmodel = "{model}"\n\n'
    else:
        b = "".join(
            f'[[beacons]]\nid = {i + 1}\nlat_deg = {la:.9f}\nlon_deg = {lo:.9f}\nheight_m = {h:.3f}\nmodel = "{model}"\n\n'
            for i, (la, lo, h) in enumerate(beacons)
        )  # fmt: skip
    return (
        "# survey of a synthetic validation flight (format: orvs/survey.py)\n"
        + b
        + "[mounting]\nrpy_deg = [0.0, 0.0, 0.0]\nlever_arm_m = [0.0, 0.0, 0.0]\ngps_antenna_m = [0.0, 0.0, 0.0]\n\n"
        "[expected]\nroll_deg = 0.35\npitch_deg = 0.55\nyaw_deg = 0.58\n\n"
        f"[gps]\ndrift_rate_mps = {drift_rate_mps}\nlatency_s = {latency_s}\noffset_sigma_m = {offset_sigma_m}\n"
        + (f'grade = "{grade}"\n' if grade else "")
        + (
            ""
            if estimate is None
            else "\n[estimate]\n"
            f"wander_deg = [{estimate.drift_deg:g}, {estimate.drift_deg:g}, {3 * estimate.drift_deg:g}]\n"
            f"wander_corr_s = {estimate.drift_tau_s}\n"
            f"noise_deg = [{estimate.noise_deg:g}, {estimate.noise_deg:g}, {3 * estimate.noise_deg:g}]\n"
            f"noise_corr_s = {estimate.noise_tau_s}\n"
        )
    )


def _geodetic(p_ned: np.ndarray, cfg: FlightConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import pymap3d

    lat, lon, h = pymap3d.ned2geodetic(
        p_ned[:, 0], p_ned[:, 1], p_ned[:, 2], cfg.lat0_deg, cfg.lon0_deg, cfg.h0_m
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(h)


def _jsonable(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_jsonable(v) for v in d]
    return d
