"""Write a synthetic flight as real MAVLink telemetry logs (.tlog: 8-byte
big-endian receive time in microseconds + the packed frame), packed by the
mavgen-generated dialect from :mod:`orvs.protocol` (pymavlink).

The autopilot (system 1, component 1) sends HEARTBEAT, ATTITUDE_QUATERNION,
HIGHRES_IMU, GPS_RAW_INT and GLOBAL_POSITION_INT; the sensor (system 1,
component ``protocol.SENSOR_COMPID``) ORVS_MEASUREMENT and ORVS_STATUS.
Written to a temporary file and moved into place.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from orvs import atomic

ArrayF = npt.NDArray[np.float64]
EPOCH_S = 1_773_000_000.0  # receive clock (unix s) at autopilot boot


@dataclass
class Stream:
    """One message type at its times: ``make(i)`` returns the i-th message."""

    t_rx: ArrayF  # receive time, s on the recorder's clock
    make: Any  # callable(i) -> MAVLink message
    encoder: Any


def write_tlog(path: Path, streams: list[Stream], epoch_s: float = EPOCH_S) -> int:
    """Merge ``streams`` by receive time and write them; returns messages written."""
    t = np.concatenate([s.t_rx for s in streams])
    which = np.concatenate([np.full(len(s.t_rx), k) for k, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s.t_rx)) for s in streams])
    order = np.argsort(t, kind="stable")
    usec = np.round((t[order] + epoch_s) * 1e6).astype(np.int64)
    pack_t = struct.Struct(">Q").pack
    with atomic.replacing(path) as tmp, open(tmp, "wb") as f:
        buf: list[bytes] = []
        for j, k, i in zip(
            usec.tolist(), which[order].tolist(), index[order].tolist(), strict=True
        ):
            s = streams[k]
            buf.append(pack_t(j) + s.make(i).pack(s.encoder))
            if len(buf) >= 20000:
                f.write(b"".join(buf))
                buf.clear()
        f.write(b"".join(buf))
    return len(order)


def encoders() -> tuple[Any, Any, Any]:
    """(dialect module, autopilot encoder, sensor encoder)."""
    from orvs import protocol

    mod = protocol.mavlink()
    ap = mod.MAVLink(None, srcSystem=1, srcComponent=1)
    sn = mod.MAVLink(None, srcSystem=1, srcComponent=protocol.SENSOR_COMPID)
    return mod, ap, sn


def sensor_streams(
    mod: Any, enc: Any, t_rx: ArrayF, t_usec: npt.NDArray[np.int64], f: dict[str, ArrayF]
) -> list[Stream]:
    """ORVS_MEASUREMENT at every sample and ORVS_STATUS at 1 Hz."""
    n = len(t_rx)

    def meas(i: int) -> Any:
        return mod.MAVLink_orvs_measurement_message(
            int(t_usec[i]),
            i,
            int(f["status"][i]),
            [0.0, 0.0, 0.0, 0.0],
            float(f["xm"][i]),
            float(f["ym"][i]),
            float(f["angle_x"][i]),
            float(f["angle_y"][i]),
            float(f["snr_x"][i]),
            float(f["snr_y"][i]),
            float(f["sigma_x"][i]),
            float(f["sigma_y"][i]),
            1000.0,
            0.0,
            int(f.get("n_samples", np.zeros(1))[0]) if "n_samples" in f else 0,
            int(f["stage_x"][i]),
            int(f["stage_y"][i]),
            1,
            1,
            1,
            int(f["beacon_id"][i]) if "beacon_id" in f else 0,
        )

    ts = np.arange(np.ceil(t_rx[0]), t_rx[-1], 1.0) if n else np.zeros(0)
    j = np.clip(np.searchsorted(t_rx, ts), 0, max(n - 1, 0))

    def status(i: int) -> Any:
        return mod.MAVLink_orvs_status_message(
            int(t_usec[j[i]]),
            0x000100,
            0,
            0,
            int(j[i]),
            int(j[i]),
            0,
            0,
            0,
            0,
            50.0,
            50.0,
            20.0,
            1,
            1,
            0,
        )

    return [Stream(t_rx, meas, enc), Stream(ts, status, enc)]
