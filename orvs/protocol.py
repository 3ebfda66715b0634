"""The ORVS MAVLink dialect in Python: generated code, connections, names.

The dialect is generated from ``orvs_fw/protocol/orvs.xml`` by pymavlink's mavgen
(``make gen``) into ``orvs/_generated``: ``orvs_mavlink`` (common.xml + ORVS) and
``orvs_apm`` (ardupilotmega.xml + ORVS, so one parser reads an ArduPilot tlog and
the sensor's messages). Nothing here packs or parses bytes by hand.

Units on the wire (see orvs_fw/README.md): times in microseconds since the
sensor's boot, angles in radians in the sensor frame (angle_x = atan2(ux, uz),
angle_y = atan2(uy, uz)).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterable, Iterator
from types import ModuleType
from typing import Any

from orvs.errors import OrvsError

# Message names (as pymavlink's msg.get_type() returns them).
MEASUREMENT = "ORVS_MEASUREMENT"
RAW_SAMPLES = "ORVS_RAW_SAMPLES"
STATUS = "ORVS_STATUS"
TABLE_BEGIN = "ORVS_TABLE_BEGIN"
TABLE_DATA = "ORVS_TABLE_DATA"
TABLE_ACK = "ORVS_TABLE_ACK"
TABLE_READ = "ORVS_TABLE_READ"
HEARTBEAT = "HEARTBEAT"
LANDING_TARGET = "LANDING_TARGET"
PARAM_VALUE = "PARAM_VALUE"

# Sensor parameters (standard MAVLink parameter protocol, REAL32 values).
PARAM_ESTIMATOR = "ORVS_ESTIMATOR"  # 0 rectified, 1 lockin
PARAM_PLAN = "ORVS_PLAN"  # 0 thesis, 1 simultaneous
PARAM_OUT_RATE = "ORVS_OUT_RATE"  # Hz, 0 = every measurement
PARAM_AVG = "ORVS_AVG"  # frames averaged per measurement, 1..50
PARAM_LT_EN = "ORVS_LT_EN"  # 1 = also send LANDING_TARGET
PARAM_RAW_EN = "ORVS_RAW_EN"  # 1 = also send ORVS_RAW_SAMPLES
PARAM_MNT_ROLL = "ORVS_MNT_ROLL"  # mounting R_BS (sensor to body), ZYX Euler [deg]
PARAM_MNT_PITCH = "ORVS_MNT_PITCH"
PARAM_MNT_YAW = "ORVS_MNT_YAW"
PARAM_LT_TAN = "ORVS_LT_TAN"  # LANDING_TARGET angles: 0 radians (ArduPilot), 1 tangents (PX4)
# The beacon table (orvs_fw/README.md "Several beacons"): entries staged, switched
# whole when ORVS_BCN_N is written; PARAM_BCN_ID[k] / PARAM_BCN_HZ[k] of entry k + 1.
PARAM_BCN_N = "ORVS_BCN_N"  # beacons in the table, 0 = the one-beacon path (id 0)
PARAM_BCN_ID = tuple(f"ORVS_BCN{k}_ID" for k in range(1, 5))  # ids 1..255
PARAM_BCN_HZ = tuple(f"ORVS_BCN{k}_HZ" for k in range(1, 5))  # nominal frequencies [Hz]
PARAM_BCN_TOL = "ORVS_BCN_TOL"  # the beacons' clock tolerance, fraction
PARAM_BCN_BASE_M = "ORVS_BCN_BASE_M"  # surveyed baseline of entries 1 and 2 [m], 0 = none
PARAM_LT_BCN = "ORVS_LT_BCN"  # LANDING_TARGET: 0 midpoint of entries 1 and 2, k entry k
PARAMS = (
    PARAM_ESTIMATOR,
    PARAM_PLAN,
    PARAM_OUT_RATE,
    PARAM_AVG,
    PARAM_LT_EN,
    PARAM_RAW_EN,
    PARAM_MNT_ROLL,
    PARAM_MNT_PITCH,
    PARAM_MNT_YAW,
    PARAM_LT_TAN,
    PARAM_BCN_N,
    *(p for k in range(4) for p in (PARAM_BCN_ID[k], PARAM_BCN_HZ[k])),
    PARAM_BCN_TOL,
    PARAM_BCN_BASE_M,
    PARAM_LT_BCN,
)

# The sensor's default MAVLink identity (orvs_app_init): system 1, MAV_COMP_ID_PERIPHERAL.
# The sensor's USART rate (ORVS_USART_BAUD in orvs_fw/ports/stm32f4/src/usart.h;
# tests/fw checks the two agree): the default for serial connections.
SENSOR_BAUD = 460800
SENSOR_SYSID = 1
SENSOR_COMPID = 158
TABLE_CHUNK = 200  # bytes per ORVS_TABLE_DATA

_MODULES = {False: "orvs._generated.orvs_mavlink", True: "orvs._generated.orvs_apm"}


def mavlink(apm: bool = False) -> ModuleType:
    """The generated dialect module: ``orvs_mavlink`` (common + ORVS), or with
    ``apm=True`` ``orvs_apm`` (ardupilotmega + ORVS)."""
    name = _MODULES[bool(apm)]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        raise OrvsError(
            f"{name} not found: the MAVLink dialect is generated at build time; run `make gen` in a clone, or reinstall with `pip install .`"
        ) from exc


def encoder(apm: bool = False, source_system: int = 255, source_component: int = 190) -> Any:
    """A MAVLink packer/parser of our dialect with no transport (file=None):
    ``enc.param_set_encode(...).pack(enc)`` gives bytes, ``enc.parse_buffer(b)`` messages.
    Defaults identify a ground station (255, MAV_COMP_ID_MISSIONPLANNER)."""
    mod = mavlink(apm)
    enc = mod.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
    enc.robust_parsing = True
    return enc


def parse(data: bytes, apm: bool = False) -> list[Any]:
    """Every message decodable from a byte string (bad bytes skipped)."""
    dec = encoder(apm)
    out = dec.parse_buffer(bytes(data)) or []
    return [m for m in out if m.get_type() != "BAD_DATA"]


def connection(device_or_path: str, *, apm: bool = False, **kwargs: Any) -> Any:
    """A pymavlink ``mavutil`` connection (serial port, pty, tlog file, udp:...)
    that decodes with our dialect.

    mavutil only knows the dialects inside pymavlink, so the connection is made
    as usual and its parser (``.mav``) replaced by our module's ``MAVLink``;
    pinning WIRE_PROTOCOL_VERSION to 2.0 stops mavutil from swapping the parser
    back when it sees the first MAVLink 2 byte. Extra keyword arguments go to
    ``mavutil.mavlink_connection`` (baud, source_system, write, ...)."""
    from pymavlink import mavutil

    mod = mavlink(apm)
    # A plain file that is not a .tlog is a raw MAVLink stream (orvs_host --out):
    # no 8-byte timestamps before each packet.
    p = str(device_or_path)
    if os.path.isfile(p) and not p.lower().endswith(".tlog"):
        kwargs.setdefault("notimestamps", True)
    kwargs.setdefault("baud", SENSOR_BAUD)
    # pymavlink's mmap tlog reader indexes the file by message id as it opens it,
    # with mavutil's module-global dialect: point that at ours while opening, so
    # our messages are in the index (a typed recv_match would skip them otherwise).
    old_global = mavutil.mavlink
    mavutil.mavlink = mod
    try:
        conn = mavutil.mavlink_connection(device_or_path, **kwargs)
    except OSError as exc:
        raise OrvsError(f"{device_or_path}: {exc.strerror or exc}") from exc
    finally:
        mavutil.mavlink = old_global
    if not hasattr(conn, "mav"):  # a DataFlash or other non-MAVLink log reader
        return conn
    old = conn.mav
    new = mod.MAVLink(conn, srcSystem=conn.source_system, srcComponent=conn.source_component)
    new.robust_parsing = conn.robust_parsing
    new.callback, new.callback_args, new.callback_kwargs = (
        old.callback,
        old.callback_args,
        old.callback_kwargs,
    )
    conn.mav = new
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False
    return conn


def messages(conn: Any, types: Iterable[str] | None = None) -> Iterator[Any]:
    """Every message of a (file) connection in order, optionally only some types.
    Asks for all types in one recv_match and filters here: pymavlink fixes the
    type set at the first typed recv_match."""
    wanted = None if types is None else set(types)
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            return
        t = m.get_type()
        if t == "BAD_DATA":
            continue
        if wanted is None or t in wanted:
            yield m


def param_id(msg: Any) -> str:
    """PARAM_VALUE.param_id as str (pymavlink returns str or bytes by version)."""
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return str(pid).rstrip("\x00")
