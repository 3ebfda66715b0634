"""Readers on the three real logs of ../shared/data/logs (see its README)."""

from __future__ import annotations

import numpy as np
import pytest

from orvs.geometry import euler_from_quat
from orvs_validate.readers import read_log


def _rate(t: np.ndarray) -> float:
    return (len(t) - 1) / (t[-1] - t[0])


@pytest.fixture(scope="module")
def log171(logs_dir):
    return read_log(logs_dir / "log171.bin", progress=False)


def test_dataflash_old_format_log171(log171):
    log = log171
    assert log.kind == "dataflash"
    # ATT Euler only (old format): no quaternion sources, ATT preferred
    assert list(log.attitude)[:2] == ["ATT", "AHR2"]
    assert not any(k.startswith(("XKQ", "NKQ")) for k in log.attitude)
    att = log.attitude["ATT"]
    assert 240 < att.t[-1] - att.t[0] < 245  # about 242 s
    assert 9.5 < _rate(att.t) < 10.5
    assert np.allclose(np.linalg.norm(att.q, axis=1), 1.0)
    imu = log.imu["IMU"]
    assert 48 < _rate(imu.t) < 50  # ~49 Hz
    # at rest before take-off the accelerometer reads about -g on z (FRD)
    assert -10.5 < np.median(imu.accel[:100, 2]) < -9.0
    assert "MAG" in log.mag and np.all(np.abs(log.mag["MAG"].field) < 2.0)  # gauss


def test_log171_gps_time_is_boot_time_not_week_ms(log171):
    """GPS.TimeMS in the old format is GPS week-ms; GPS.T is boot ms."""
    gps = log171.position["GPS"]
    imu = log171.imu["IMU"]
    assert imu.t[0] - 1 < gps.t[0] and gps.t[-1] < imu.t[-1] + 1  # same clock as IMU
    assert 4.8 < _rate(gps.t) < 5.1  # 4.9 Hz
    assert np.all(np.abs(gps.lat + 35.36) < 0.01) and np.all(np.abs(gps.lon - 149.165) < 0.01)
    v = log171.gps_vel["GPS"].vel_ned
    assert np.nanmax(np.linalg.norm(v, axis=1)) < 30  # a copter, m/s


def test_tlog_vtol(logs_dir):
    log = read_log(logs_dir / "vtol.tlog", progress=False)
    assert log.kind == "tlog"
    assert "ATTITUDE_QUATERNION" not in log.attitude
    assert next(iter(log.attitude)) == "ATTITUDE"
    att = log.attitude["ATTITUDE"]
    assert 205 < att.t[-1] - att.t[0] < 212  # about 208 s, boot-time seconds
    assert 3.5 < _rate(att.t) < 5
    assert {"GPS_RAW_INT", "GLOBAL_POSITION_INT"} <= set(log.position)
    p = log.position["GPS_RAW_INT"]
    assert np.all(np.abs(p.lat + 35.36) < 0.02) and 500 < np.median(p.alt) < 700  # Canberra, m MSL
    assert {"RAW_IMU", "SCALED_IMU2"} <= set(log.imu)
    acc = log.imu["SCALED_IMU2"].accel
    assert -10.5 < np.median(acc[:20, 2]) < -9.0  # mG -> m/s^2
    r = euler_from_quat(att.q)[0]
    assert np.max(np.abs(np.degrees(r))) < 90
    assert log.sensor is None  # no ORVS messages in this log


def test_ulog_px4(logs_dir):
    log = read_log(logs_dir / "sample_log_small.ulg", progress=False)
    assert log.kind == "ulog"
    att = log.attitude["vehicle_attitude"]
    assert 6.0 < att.t[-1] - att.t[0] < 7.0  # about 6.5 s
    assert 190 < _rate(att.t) < 210  # 200 Hz
    gps = log.position["vehicle_gps_position"]
    assert 4.5 < _rate(gps.t) < 5.5
    assert -90 < gps.lat[0] < 90 and gps.lat[0] != 0  # int 1e-7 deg converted
    assert "vehicle_global_position" not in log.position
    assert 190 < _rate(log.imu["sensor_combined"].t) < 210
    assert 0.1 < np.median(np.linalg.norm(log.mag["vehicle_magnetometer"].field, axis=1)) < 1.0
    assert "vehicle_gps_position" in log.gps_vel
