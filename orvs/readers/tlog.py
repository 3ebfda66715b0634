"""MAVLink telemetry logs (``.tlog``: 8-byte receive time + frame) through
pymavlink, with the ORVS dialect from :mod:`orvs.protocol` (ardupilotmega +
ORVS messages, a superset of common).

Clocks: each message's own boot-time field (``time_boot_ms`` / ``time_usec``)
is used when it is on the autopilot's boot clock; messages without one
(AHRS2) or with another clock (a GPS_RAW_INT stamped in UTC) are placed through
the receive time. ORVS_MEASUREMENT keeps the sensor's clock; when the same
tlog also holds autopilot messages, the receive times (a clock both streams
share) map it onto the autopilot's clock, and the mapping is reported.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from orvs.errors import OrvsError
from orvs.flightlog import (
    AttitudeSeries,
    FlightLog,
    GpsVelSeries,
    ImuSeries,
    MagSeries,
    PositionSeries,
    SensorSeries,
    sort_unique,
)
from orvs.geometry import GRAVITY_M_S2, quat_from_euler, quat_normalize
from orvs.readers.progress import Progress

G0 = GRAVITY_M_S2
ATT_TYPES = ("ATTITUDE_QUATERNION", "ATTITUDE", "AHRS2")
POS_TYPES = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")
IMU_TYPES = ("HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "SCALED_IMU2", "SCALED_IMU3")
SENSOR_TYPE = "ORVS_MEASUREMENT"


def _row(m: Any, ty: str) -> tuple[float, ...] | None:
    """(boot time s or nan, values...) for a wanted message; None to drop it."""
    if ty == "ATTITUDE_QUATERNION":
        return (m.time_boot_ms * 1e-3, m.q1, m.q2, m.q3, m.q4)
    if ty == "ATTITUDE":
        return (m.time_boot_ms * 1e-3, m.roll, m.pitch, m.yaw)
    if ty == "AHRS2":
        return (np.nan, m.roll, m.pitch, m.yaw)
    if ty == "GPS_RAW_INT":
        if m.fix_type < 3 or (m.lat == 0 and m.lon == 0):
            return None
        return (
            m.time_usec * 1e-6,
            m.lat * 1e-7,
            m.lon * 1e-7,
            m.alt * 1e-3,
            m.vel * 1e-2,
            m.cog * 1e-2,
        )
    if ty == "GLOBAL_POSITION_INT":
        if m.lat == 0 and m.lon == 0:
            return None
        return (
            m.time_boot_ms * 1e-3,
            m.lat * 1e-7,
            m.lon * 1e-7,
            m.alt * 1e-3,
            m.vx * 1e-2,
            m.vy * 1e-2,
            m.vz * 1e-2,
        )
    if ty == "HIGHRES_IMU":
        return (
            m.time_usec * 1e-6,
            m.xgyro, m.ygyro, m.zgyro,
            m.xacc, m.yacc, m.zacc,
            m.xmag, m.ymag, m.zmag,
        )  # fmt: skip
    if ty in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "RAW_IMU"):
        tb = m.time_usec * 1e-6 if ty == "RAW_IMU" else m.time_boot_ms * 1e-3
        return (
            tb,
            m.xgyro * 1e-3, m.ygyro * 1e-3, m.zgyro * 1e-3,
            m.xacc * 1e-3 * G0, m.yacc * 1e-3 * G0, m.zacc * 1e-3 * G0,
            m.xmag * 1e-3, m.ymag * 1e-3, m.zmag * 1e-3,
        )  # fmt: skip
    if ty == SENSOR_TYPE:
        return (
            m.time_usec * 1e-6,
            m.seq, m.status,
            m.angle_x, m.angle_y, m.sigma_x, m.sigma_y, m.snr_x, m.snr_y,
            getattr(m, "beacon_id", 0),  # dialect version 2 extension (0 from a v1 sender)
        )  # fmt: skip
    return None


WANTED = frozenset((*ATT_TYPES, *POS_TYPES, *IMU_TYPES, SENSOR_TYPE))


def _place(rx: np.ndarray, tb: np.ndarray, ap_offset: float | None) -> np.ndarray:
    """Autopilot-clock times of one message type: its own boot time if that is
    on the autopilot clock (receive - boot agrees with the autopilot's within
    5 s), else receive time mapped through the autopilot offset."""
    if ap_offset is None:
        return tb if np.all(np.isfinite(tb)) else rx - rx[0]
    if np.all(np.isfinite(tb)) and abs(np.nanmedian(rx - tb) - ap_offset) < 5.0:
        return tb
    return rx - ap_offset


def _scan(path: Path, wanted: set[str], indexed: bool, progress: bool) -> tuple[Any, ...]:
    """One pass over the file: (rows, receive times, messages, bad frames,
    clean, notes). ``indexed``: jump through pymavlink's mmap index (fast);
    else parse every frame in order (robust on corrupt files). ``clean`` is
    False when the indexed pass saw fewer wanted messages than its index lists."""
    from orvs import protocol

    try:
        conn = protocol.connection(str(path), apm=True)
        if not indexed:
            if hasattr(conn, "skip_to_type"):
                conn.skip_to_type = None
    except OrvsError:
        raise
    except Exception as exc:
        # pymavlink's mmap reader indexes every frame as it opens the file and
        # can trip over bytes that only look like frames (random data: an
        # AttributeError on a None message): the file holds no tlog it can read
        raise OrvsError(
            f"{path}: not a tlog: pymavlink cannot index its frames ({type(exc).__name__}: {exc})"
        ) from exc
    use_index = indexed and callable(getattr(conn, "skip_to_type", None))
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in WANTED}
    rxs: dict[str, list[float]] = {k: [] for k in WANTED}
    notes: list[str] = []
    size = path.stat().st_size
    bar = Progress(total=size, desc=f"read {path.name}", enabled=progress)
    n_all = n_bad = n_got = n_unknown = n_zero_fix = 0
    fh = getattr(conn, "f", None)
    stalled = 0
    try:
        last_good: float | None = None
        while True:
            if last_good is not None:
                # pymavlink resyncs after a bad frame by scanning for a record time
                # near the last one it saw: make that the last sane one, or a corrupt
                # time sends the scan byte by byte through the rest of the file
                conn._last_timestamp = last_good
            # one typed call for every wanted type (the first typed recv_match fixes
            # the set); the index then skips the other messages unparsed
            m = conn.recv_match(type=wanted) if use_index else conn.recv_msg()
            if use_index and conn.mav.total_receive_errors:
                stalled = 1  # damaged: the frame-by-frame pass resyncs far better
                break
            if m is None:
                # pymavlink also returns None mid-file after a corrupt frame (its
                # buffer then asks for 0 bytes): only the end of the file ends the log
                if use_index:  # the end: every indexed message of the wanted types visited
                    done = all(
                        conn.indexes[i] >= conn.counts[k] for i, k in enumerate(conn.type_nums)
                    )
                    pos = size if done else int(conn.offset)
                else:
                    pos = fh.tell() if fh is not None else size
                if pos >= size or stalled > (2 if use_index else 100):  # indexed: fall back soon
                    break
                stalled += 1
                continue
            n_all += 1
            ts = m._timestamp
            ty = m.get_type()
            if last_good is not None and abs(ts - last_good) > 3600.0:
                ts = np.nan  # a corrupt record time
            elif ty != "BAD_DATA":
                last_good = ts
            if n_all % Progress.EVERY == 0:
                bar.update_to(int(conn.offset) if use_index else (fh.tell() if fh else 0))
            if ty not in wanted:
                n_bad += ty == "BAD_DATA"
                n_unknown += ty.startswith("UNKNOWN_")  # random bytes with a lucky CRC
                continue
            n_got += 1
            r = _row(m, ty)
            if r is None and ty == "GPS_RAW_INT" and m.fix_type >= 3:
                n_zero_fix += 1  # a 3-D fix at 0,0: corrupt
            if r is not None:
                rows[ty].append(r)
                rxs[ty].append(ts)
    except Exception as exc:
        notes.append(
            f"{path}: stopped reading ({type(exc).__name__}: {exc}); kept the data before it"
        )
    finally:
        bar.close()
    clean = True
    if use_index:
        expect = sum(c for k, c in conn.counts.items() if conn.id_to_name.get(k) in wanted)
        clean = stalled == 0 and n_got >= expect
    try:
        conn.close()
    except Exception:
        pass
    if n_zero_fix:
        notes.append(f"{path}: {n_zero_fix} GPS_RAW_INT 3-D fixes at lat/lon 0,0 dropped")
    return rows, rxs, n_all - n_unknown, n_bad, clean, notes


def _truncated_at(path: Path, tail: int = 600) -> tuple[int, int] | None:
    """(start of the last record, bytes missing) if the file ends inside a
    frame. A tlog record is an 8-byte big-endian microsecond time then one
    MAVLink frame (v1: FE len seq sys comp id payload crc2; v2: FD len incompat
    compat seq sys comp id3 payload crc2 [+13-byte signature if incompat & 1];
    mavlink.io, serialization). The last record is the last frame start in the
    tail whose time stamp is within a day of the file's first."""
    import struct

    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(8)
        f.seek(max(0, size - tail))
        base = max(0, size - tail)
        b = f.read()
    if len(head) < 8:
        return None
    (t0,) = struct.unpack(">Q", head)
    last = None
    for i in range(8, len(b) - 1):
        if b[i] not in (0xFE, 0xFD):
            continue
        (ts,) = struct.unpack_from(">Q", b, i - 8)
        if abs(ts - t0) > 86_400e6:
            continue
        ln = b[i + 1]
        if b[i] == 0xFE:
            need = 8 + 6 + ln + 2
        else:
            sig = 13 if i + 2 < len(b) and b[i + 2] & 1 else 0
            need = 8 + 10 + ln + 2 + sig
        last = (i - 8, need)
    if last is None:
        return None
    start, need = last
    missing = start + need - len(b)
    return (base + start, missing) if missing > 0 else None


def read_tlog(path: Path, progress: bool = True, raw: bool = True) -> FlightLog:
    """``raw=False`` skips the IMU/magnetometer messages (pymavlink's index jumps
    over them unparsed), which is most of a log and not needed for validation.
    A file the indexed pass finds damaged is read again frame by frame."""
    wanted = set(WANTED) if raw else set(WANTED) - set(IMU_TYPES)
    rows, rxs, n_all, n_bad, clean, notes = _scan(path, wanted, True, progress)
    if not clean:
        rows, rxs, n_all, n_bad, _, notes = _scan(path, wanted, False, progress)
    log = FlightLog(path=path, kind="tlog", notes=notes)
    if n_all == 0 or n_all == n_bad:
        raise OrvsError(
            f"{path}: not a tlog: no valid MAVLink frame in {path.stat().st_size} bytes "
            f"({n_bad} corrupt frames)"
        )
    if n_bad or not clean:
        log.notes.append(
            f"{path}: corrupt frames skipped ({n_bad} bad); every readable message kept"
        )
    cut = _truncated_at(path)
    if cut is not None:
        log.notes.append(
            f"{path}: truncated: the last frame (from byte {cut[0]}) needs {cut[1]} bytes more "
            "than the file has; kept every whole frame"
        )

    arr = {k: np.asarray(v, float) for k, v in rows.items() if len(v) > 1}
    rx = {k: np.asarray(rxs[k], float) for k in arr}
    # autopilot clock: receive time minus boot time of boot-stamped autopilot messages
    ref = [
        k
        for k in ("ATTITUDE_QUATERNION", "ATTITUDE", "GLOBAL_POSITION_INT", "SCALED_IMU")
        if k in arr
    ]
    ref = [k for k in ref if np.isfinite(rx[k]).sum() > 1]
    ap_offset = float(np.nanmedian(rx[ref[0]] - arr[ref[0]][:, 0])) if ref else None
    for k in list(arr):
        if k != SENSOR_TYPE:
            arr[k][:, 0] = _place(rx[k], arr[k][:, 0], ap_offset)
        keep = np.isfinite(arr[k][:, 0])
        arr[k], rx[k] = arr[k][keep], rx[k][keep]
        if len(arr[k]) < 2:
            del arr[k], rx[k]

    if "ATTITUDE_QUATERNION" in arr:
        a = arr["ATTITUDE_QUATERNION"]
        t, q = sort_unique(a[:, 0], quat_normalize(a[:, 1:5]))
        log.attitude["ATTITUDE_QUATERNION"] = AttitudeSeries(t, q, "tlog:ATTITUDE_QUATERNION")
    for k in ("ATTITUDE", "AHRS2"):
        if k in arr:
            a = arr[k]
            t, q = sort_unique(a[:, 0], quat_from_euler(a[:, 1], a[:, 2], a[:, 3]))
            log.attitude[k] = AttitudeSeries(t, q, f"tlog:{k}")
    if "GPS_RAW_INT" in arr:
        a = arr["GPS_RAW_INT"]
        t, lat, lon, alt, vel, cog = sort_unique(a[:, 0], *a[:, 1:].T)
        log.position["GPS_RAW_INT"] = PositionSeries(t, lat, lon, alt, "tlog:GPS_RAW_INT")
        c = np.radians(cog)
        v = np.stack([vel * np.cos(c), vel * np.sin(c), np.full_like(vel, np.nan)], axis=-1)
        log.gps_vel["GPS_RAW_INT"] = GpsVelSeries(t, v, "tlog:GPS_RAW_INT (no vertical)")
    if "GLOBAL_POSITION_INT" in arr:
        a = arr["GLOBAL_POSITION_INT"]
        t, lat, lon, alt, vn, ve, vd = sort_unique(a[:, 0], *a[:, 1:].T)
        log.position["GLOBAL_POSITION_INT"] = PositionSeries(
            t, lat, lon, alt, "tlog:GLOBAL_POSITION_INT"
        )
        log.gps_vel["GLOBAL_POSITION_INT"] = GpsVelSeries(
            t, np.stack([vn, ve, vd], axis=-1), "tlog:GLOBAL_POSITION_INT"
        )
    for k in IMU_TYPES:
        if k in arr:
            a = arr[k]
            t, g, acc, mag = sort_unique(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10])
            log.imu[k] = ImuSeries(t, g, acc, f"tlog:{k}")
            if np.any(mag != 0):
                log.mag[k] = MagSeries(t, mag, f"tlog:{k}")
    if SENSOR_TYPE in arr:
        a = arr[SENSOR_TYPE]
        s = _sensor_series(a)
        if ap_offset is not None:
            # shared receive clock: sensor clock -> autopilot clock, lower 5 % of
            # the receive delays (the least-delayed messages) of each stream
            srx = rx[SENSOR_TYPE][np.argsort(a[:, 0], kind="stable")][: len(s.t)]
            d_s = np.nanpercentile(srx - s.t, 5)
            d_a = np.nanpercentile(rx[ref[0]] - arr[ref[0]][:, 0], 5)
            off = float(d_s - d_a)
            log.sensor = s.with_time(s.t + off, clock="autopilot")
            log.sensor_clock = {"offset_s": off, "method": "shared tlog receive clock"}
        else:
            log.sensor = s
    return log


def _sensor_series(a: np.ndarray) -> SensorSeries:
    order = np.argsort(a[:, 0], kind="stable")
    a = a[order]
    return SensorSeries(
        t=a[:, 0],
        seq=a[:, 1].astype(np.int64),
        status=a[:, 2].astype(np.int64),
        angle_x=a[:, 3],
        angle_y=a[:, 4],
        sigma_x=a[:, 5],
        sigma_y=a[:, 6],
        snr_x=a[:, 7],
        snr_y=a[:, 8],
        beacon_id=a[:, 9].astype(np.int64),
    )
