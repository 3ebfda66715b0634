"""`orvs fw monitor PORT`: the sensor live, from a serial port or a pty (the host
port's ``orvs_host --pty``, the virtual sensor).

Shows measurement rate, the beacon id, angles [deg], SNR, stage per axis, status
bits (with a beacon table, ORVS_BCN_N > 0: one line per beacon id, its last
measurement) and the sensor's health (ORVS_STATUS: table state, overruns, load) in a plain-ANSI view
refreshed four times a second; ``--count N`` (or ``--once``) stops after N
measurements and prints the view once (``--json`` as JSON) for scripts.
``--set NAME=VALUE`` sets parameters through the standard PARAM_SET / PARAM_VALUE
exchange before monitoring. ``--record FILE`` writes every received packet in
pymavlink's tlog format (8-byte big-endian receive time in us, then the packet),
which ``orvs validate`` reads; it is written to FILE.part and renamed at the end.

May import: orvs (protocol, errors). pymavlink is imported when the command runs.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from orvs import cliargs, protocol
from orvs.errors import OrvsError

DEFAULT_BAUD = protocol.SENSOR_BAUD
REFRESH_S = 0.25
PARAM_TRIES = 3
PARAM_WAIT_S = 1.0
MAV_PARAM_TYPE_REAL32 = 9


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "monitor",
        help="live view of the sensor on a serial port or pty; set parameters; record a tlog",
        description="Connect to the sensor (serial port or pty), show rate, angles, SNR, stage "
        "and status live, optionally set parameters and record the stream as a .tlog.",
    )
    p.add_argument(
        "port",
        type=cliargs.device,
        help="serial device or pty path (e.g. /dev/ttyUSB0, /dev/pts/3), or udp:HOST:PORT",
    )
    p.add_argument(
        "--baud", type=cliargs.int_range(1), default=DEFAULT_BAUD, help="serial baud rate"
    )
    p.add_argument(
        "--record",
        type=cliargs.output_file(".tlog"),
        help="write the raw MAVLink stream here (.tlog)",
    )
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter first (repeatable), e.g. ORVS_AVG=4")  # fmt: skip
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--count",
        type=cliargs.int_range(1),
        help="stop after N measurements, print the view once",
    )
    g.add_argument("--once", action="store_true", help="same as --count 1")
    p.add_argument(
        "--timeout",
        type=cliargs.positive_float("s"),
        default=5.0,
        help="seconds without data = error",
    )
    cliargs.add_json(p, "with --count/--once: the view")
    p.set_defaults(func=run)


@dataclass
class View:
    """What the monitor knows; times are this host's monotonic seconds."""

    measurements: int = 0
    last: dict[str, Any] | None = None
    # the last measurement of each beacon id (ORVS_MEASUREMENT.beacon_id: 0 on the
    # one-beacon path, the table's ids with ORVS_BCN_N > 0)
    beacons: dict[int, dict[str, Any]] = field(default_factory=dict)
    status: dict[str, Any] | None = None
    texts: deque[str] = field(default_factory=lambda: deque(maxlen=3))
    params: dict[str, float] = field(default_factory=dict)
    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    packets: int = 0

    def rate_hz(self) -> float:
        """Measurements per second over the last (up to) 200 arrivals."""
        a = self.arrivals
        if len(a) < 2 or a[-1] <= a[0]:
            return 0.0
        return (len(a) - 1) / (a[-1] - a[0])

    def snapshot(self) -> dict[str, Any]:
        m, s = self.last or {}, self.status or {}
        return {
            "measurements": self.measurements,
            "packets": self.packets,
            "rate_hz": round(self.rate_hz(), 2),
            "sensor_meas_rate_hz": s.get("meas_rate_hz"),
            "time_usec": m.get("time_usec"),
            "seq": m.get("seq"),
            "beacon_id": m.get("beacon_id"),
            "angle_x_deg": math.degrees(m["angle_x"]) if m else None,
            "angle_y_deg": math.degrees(m["angle_y"]) if m else None,
            "sigma_x_deg": math.degrees(m["sigma_x"]) if m else None,
            "sigma_y_deg": math.degrees(m["sigma_y"]) if m else None,
            "snr_x_db": snr_db(m.get("snr_x")),
            "snr_y_db": snr_db(m.get("snr_y")),
            "stage_x": m.get("stage_x"),
            "stage_y": m.get("stage_y"),
            "windows": m.get("windows"),
            "status": m.get("status"),
            "status_bits": status_names(m.get("status", 0)),
            "sensor_status_bits": status_names(s.get("status", 0)),
            "table_state": table_state_name(s.get("table_state")),
            "overruns": s.get("overruns"),
            "bad_frames": s.get("bad_frames"),
            "bad_mavlink": s.get("bad_mavlink"),
            "load_percent": s.get("load"),
            "params": dict(self.params),
            "texts": list(self.texts),
            "beacons": {str(k): _beacon_view(b) for k, b in sorted(self.beacons.items())},
        }


def _beacon_view(m: dict[str, Any]) -> dict[str, Any]:
    """One beacon's last measurement: angles and sigma [deg], SNR [dB], status."""
    return {
        "seq": m.get("seq"),
        "angle_x_deg": math.degrees(m["angle_x"]),
        "angle_y_deg": math.degrees(m["angle_y"]),
        "sigma_x_deg": math.degrees(m["sigma_x"]),
        "sigma_y_deg": math.degrees(m["sigma_y"]),
        "snr_x_db": snr_db(m.get("snr_x")),
        "snr_y_db": snr_db(m.get("snr_y")),
        "freq_hz": m.get("freq_hz"),
        "status_bits": status_names(m.get("status", 0)),
    }


def snr_db(snr: float | None) -> float | None:
    """The sensor's amplitude SNR (a ratio) in dB, 20 log10, as the link budget
    states it; None without a measurement or with no signal."""
    if not snr or snr <= 0:
        return None
    return 20.0 * math.log10(snr)


def status_names(bits: int) -> list[str]:
    """Names of the set ORVS_STATUS_FLAGS bits, from the generated dialect."""
    enum = protocol.mavlink().enums["ORVS_STATUS_FLAGS"]
    names = [
        e.name.replace("ORVS_ST_", "")
        for v, e in sorted(enum.items())
        if bits & v and v & (v - 1) == 0
    ]
    return names


def table_state_name(v: int | None) -> str | None:
    if v is None:
        return None
    e = protocol.mavlink().enums["ORVS_TABLE_STATE"].get(v)
    return e.name.replace("ORVS_TABLE_", "") if e else str(v)


def render(v: View, port: str) -> str:
    s = v.snapshot()

    def f(x: Any, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    def db(x: Any) -> str:
        return "-" if x is None else f"{x:5.1f} dB"

    lines = [
        f"ORVS monitor  {port}   packets {s['packets']}   measurements {s['measurements']}",
        f"rate       {s['rate_hz']:7.1f} Hz received   sensor {f(s['sensor_meas_rate_hz'], '.1f')} Hz",
    ]
    if len(s["beacons"]) <= 1:
        lines += [
            f"beacon     {f(s['beacon_id'], 'd')}",
            f"angle x    {f(s['angle_x_deg'], '+9.4f')} deg  +/- {f(s['sigma_x_deg'], '.4f')}   "
            f"SNR {db(s['snr_x_db'])}   stage {f(s['stage_x'], 'd')}",
            f"angle y    {f(s['angle_y_deg'], '+9.4f')} deg  +/- {f(s['sigma_y_deg'], '.4f')}   "
            f"SNR {db(s['snr_y_db'])}   stage {f(s['stage_y'], 'd')}",
            f"status     {' '.join(s['status_bits']) or 'OK'}",
        ]
    else:  # a beacon table: one line per beacon id
        for bid, b in s["beacons"].items():
            lines.append(
                f"beacon {int(bid):3d} x {b['angle_x_deg']:+8.4f} y {b['angle_y_deg']:+8.4f} deg "
                f"+/- {max(b['sigma_x_deg'], b['sigma_y_deg']):.4f}  SNR {db(b['snr_x_db'])} "
                f"{db(b['snr_y_db'])}  {f(b['freq_hz'], '.2f')} Hz  "
                f"{' '.join(b['status_bits']) or 'OK'}"
            )
    lines += [
        f"sensor     table {s['table_state'] or '-'}   {' '.join(s['sensor_status_bits']) or 'OK'}   "
        f"overruns {f(s['overruns'], 'd')}   load {f(s['load_percent'], '.1f')} %",
    ]
    if s["params"]:
        lines.append(
            "params     " + "  ".join(f"{k}={val:g}" for k, val in sorted(s["params"].items()))
        )
    lines += [f"text       {t}" for t in s["texts"]]
    return "\n".join(lines)


class Recorder:
    """tlog writer: 8-byte big-endian receive time [us since the epoch] + packet."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.part = path.with_name(path.name + ".part")
        try:
            self.fh: BinaryIO = open(self.part, "wb")
        except OSError as exc:
            raise OrvsError(f"{path}: cannot write ({exc.strerror})") from exc
        self.n = 0

    def write(self, msg: Any) -> None:
        self.fh.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(msg.get_msgbuf()))
        self.n += 1
        if self.n % 50 == 0:
            self.fh.flush()

    def close(self) -> None:
        self.fh.close()
        os.replace(self.part, self.path)


def parse_sets(items: list[str]) -> list[tuple[str, float]]:
    out = []
    for it in items:
        name, sep, val = it.partition("=")
        if not sep or not name:
            raise OrvsError(f"--set {it}: expected NAME=VALUE")
        if len(name) > 16:
            raise OrvsError(f"--set {it}: parameter names are at most 16 characters")
        try:
            out.append((name, float(val)))
        except ValueError:
            raise OrvsError(f"--set {it}: value {val!r} is not a number") from None
    return out


def _handle(v: View, m: Any, rec: Recorder | None) -> None:
    v.packets += 1
    if rec is not None:
        rec.write(m)
    t = m.get_type()
    if t == protocol.MEASUREMENT:
        v.measurements += 1
        v.last = m.to_dict()
        v.beacons[int(v.last.get("beacon_id", 0))] = v.last
        v.arrivals.append(time.monotonic())
    elif t == protocol.STATUS:
        v.status = m.to_dict()
    elif t == protocol.PARAM_VALUE:
        v.params[protocol.param_id(m)] = float(m.param_value)
    elif t == "STATUSTEXT":
        v.texts.append(str(m.text))


def set_params(conn: Any, v: View, sets: list[tuple[str, float]], rec: Recorder | None) -> None:
    """PARAM_SET each, wait for the PARAM_VALUE echo; the sensor answers a refused
    value with the value it kept."""
    for name, value in sets:
        got: float | None = None
        for _ in range(PARAM_TRIES):
            conn.mav.param_set_send(
                protocol.SENSOR_SYSID, protocol.SENSOR_COMPID, name.encode(), value,
                MAV_PARAM_TYPE_REAL32,
            )  # fmt: skip
            end = time.monotonic() + PARAM_WAIT_S
            while time.monotonic() < end:
                m = conn.recv_match(blocking=True, timeout=0.1)
                if m is None or m.get_type() == "BAD_DATA":
                    continue
                _handle(v, m, rec)
                if m.get_type() == protocol.PARAM_VALUE and protocol.param_id(m) == name:
                    got = float(m.param_value)
                    break
            if got is not None:
                break
        if got is None:
            raise OrvsError(
                f"{name}: no PARAM_VALUE from the sensor (unknown parameter or no link)"
            )
        if not math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-9):
            raise OrvsError(f"{name}={value:g} refused by the sensor (kept {got:g})")


def run(args: argparse.Namespace) -> int:
    count = 1 if args.once else args.count
    if count is not None and count < 1:
        raise OrvsError(f"--count {count}: expected at least 1")
    sets = parse_sets(args.set)
    conn = protocol.connection(args.port, baud=args.baud, source_system=255, source_component=190)
    rec = Recorder(args.record) if args.record else None
    v = View()
    live = count is None and sys.stdout.isatty()
    try:
        set_params(conn, v, sets, rec)
        last_data = time.monotonic()
        next_draw = 0.0
        while count is None or v.measurements < count:
            m = conn.recv_match(blocking=True, timeout=0.1)
            now = time.monotonic()
            if m is not None and m.get_type() != "BAD_DATA":
                _handle(v, m, rec)
                last_data = now
            elif now - last_data > args.timeout:
                raise OrvsError(
                    f"{args.port}: no MAVLink from the sensor in {args.timeout:g} s "
                    f"(is it running, baud {args.baud}?)"
                )
            if now >= next_draw and (live or count is None):
                next_draw = now + REFRESH_S
                text = render(v, args.port)
                print("\x1b[H\x1b[2J" + text if live else text + "\n", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        if rec is not None:
            rec.close()
        conn.close()
    cliargs.emit(args, v.snapshot(), lambda: render(v, args.port))
    if rec is not None:
        print(f"recorded {rec.n} packets to {rec.path}", file=sys.stderr)
    return 0
