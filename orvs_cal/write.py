"""Writing a table to the sensor over MAVLink and reading it back.

ORVS_TABLE_BEGIN (size, CRC, id) -> ORVS_TABLE_ACK; ORVS_TABLE_DATA chunks of
200 bytes, each acknowledged with the next offset expected (a sequence error is
resent from there); the last ACK says COMMITTED with the stored CRC. Then
ORVS_TABLE_READ walks the stored table and the bytes must equal what was sent.
A table whose grid or field of view does not fit the sensor is refused before
anything is sent.
"""

from __future__ import annotations

import math
from typing import Any

from orvs import protocol
from orvs.errors import OrvsError
from orvs_cal.sensorlink import SensorLink

RESULTS = {
    0: "OK",
    1: "COMMITTED",
    2: "ERR_SEQUENCE",
    3: "ERR_SIZE",
    4: "ERR_CRC",
    5: "ERR_FORMAT",
    6: "ERR_FOV",
    7: "ERR_NO_UPLOAD",
    8: "ERR_STORE",
}


def check_fits_sensor(table: Any, sensor_fov_half_rad: float, where: str) -> None:
    if not (2 <= table.nx <= 129 and 2 <= table.ny <= 129):
        raise OrvsError(
            f"{where}: grid {table.nx} x {table.ny}: the sensor takes 2..129 nodes per axis"
        )
    if not (
        -1.0 <= table.xm_min < table.xm_max <= 1.0 and -1.0 <= table.ym_min < table.ym_max <= 1.0
    ):
        raise OrvsError(
            f"{where}: grid Xm [{table.xm_min}, {table.xm_max}] Ym "
            f"[{table.ym_min}, {table.ym_max}] is not inside the ratio range -1..1"
        )
    if table.fov_half_rad > sensor_fov_half_rad + 1e-6:
        raise OrvsError(
            f"{where}: table made for a half FOV of {math.degrees(table.fov_half_rad):.2f} deg, "
            f"the sensor's is {math.degrees(sensor_fov_half_rad):.2f} deg; refusing to write it"
        )


def _ack(link: SensorLink, timeout_s: float) -> Any:
    m = link.recv(protocol.TABLE_ACK, timeout_s)
    if m is None:
        raise OrvsError(f"{link.port}: no ORVS_TABLE_ACK from the sensor within {timeout_s} s")
    return m


def upload(link: SensorLink, data: bytes, table_id: int, timeout_s: float = 3.0) -> int:
    """Send the table; returns the CRC the sensor stored."""
    mod = protocol.mavlink()
    crc = int.from_bytes(data[-4:], "little")
    sysid, comp = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID
    link.send(mod.MAVLink_orvs_table_begin_message(sysid, comp, len(data), crc, table_id))
    a = _ack(link, timeout_s)
    if a.result != 0:
        raise OrvsError(f"sensor refused the table upload: {RESULTS.get(a.result, a.result)}")
    off, tries = 0, 0
    while True:
        chunk = data[off : off + protocol.TABLE_CHUNK]
        link.send(
            mod.MAVLink_orvs_table_data_message(
                sysid,
                comp,
                off,
                len(chunk),
                list(chunk) + [0] * (protocol.TABLE_CHUNK - len(chunk)),
            )
        )
        a = _ack(link, timeout_s)
        if a.result == 1:
            if a.crc != crc:
                raise OrvsError(f"sensor stored CRC {a.crc:08x}, sent {crc:08x}")
            return int(a.crc)
        if a.result == 0:
            off, tries = int(a.offset), 0
        elif a.result == 2 and tries < 5:
            off, tries = int(a.offset), tries + 1
        else:
            raise OrvsError(
                f"sensor refused the table at byte {off}: {RESULTS.get(a.result, a.result)}"
            )


def read_back(link: SensorLink, size: int, timeout_s: float = 3.0) -> bytes:
    mod = protocol.mavlink()
    out = bytearray()
    sysid, comp = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID
    while len(out) < size:
        want = min(protocol.TABLE_CHUNK, size - len(out))
        off = len(out)
        link.send(mod.MAVLink_orvs_table_read_message(sysid, comp, off, want))
        m = link.recv(protocol.TABLE_DATA, timeout_s, pred=lambda m, off=off: m.offset == off)
        if m is None:
            raise OrvsError(f"{link.port}: no ORVS_TABLE_DATA for offset {off}")
        if m.len == 0:
            raise OrvsError(f"sensor's stored table ends at byte {off}, expected {size}")
        out += bytes(m.data[: m.len])
    return bytes(out)


def write_and_verify(
    link: SensorLink, table: Any, sensor_fov_half_rad: float, where: str
) -> dict[str, Any]:
    check_fits_sensor(table, sensor_fov_half_rad, where)
    data = table.to_bytes()
    crc = upload(link, data, int(table.table_id))
    back = read_back(link, len(data))
    if back != data:
        first = next(i for i, (a, b) in enumerate(zip(back, data, strict=True)) if a != b)
        raise OrvsError(f"read-back differs from the table written at byte {first}")
    from orvs.caltable import CalTable

    CalTable.from_bytes(back)  # the read-back parses and its CRC checks
    # the sensor's health message must then name this table as the one in use
    tid = int(table.table_id)
    st = link.recv(protocol.STATUS, 5.0, pred=lambda m: m.table_id == tid)
    if st is None or st.table_state != 1 or st.table_crc != crc:
        raise OrvsError(
            f"{link.port}: the sensor does not report table {tid} (CRC {crc:08x}) in use "
            "after writing it"
        )
    return {
        "bytes": len(data),
        "crc": f"{crc:08x}",
        "table_id": tid,
        "readback_equal": True,
        "in_use": True,
    }
