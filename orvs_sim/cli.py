"""``orvs sim``: the virtual bench's devices on pseudo-terminals.

- ``orvs sim cnc``: a GRBL 1.1h controller alone (its clock follows the wall
  clock, times ``--speed``); point any GRBL sender at the printed port.
- ``orvs sim sensor``: the sensor with the CNC that carries its beacon (they
  share one simulated clock, so they come together): prints both ports.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path
from typing import Any


def _wait_forever(seconds: float | None) -> None:
    t_end = None if seconds is None else time.monotonic() + seconds
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass


def cmd_cnc(args: argparse.Namespace) -> int:
    from orvs_sim.clock import SimClock
    from orvs_sim.cnc.grbl import Grbl
    from orvs_sim.cnc.ptyport import PtyPort

    clock = SimClock()
    port = PtyPort(Path(args.link) if args.link else None)
    g = Grbl(clock, port)
    stop = threading.Event()

    def tick() -> None:  # no sensor to drive the clock: follow the wall clock
        w0 = time.monotonic()
        while not stop.is_set():
            clock.advance_to((time.monotonic() - w0) * args.speed)
            time.sleep(0.002)

    threading.Thread(target=tick, daemon=True).start()
    g.start()
    print(json.dumps({"cnc": port.path}) if args.json else f"GRBL 1.1h on {port.path}", flush=True)
    _wait_forever(args.seconds)
    stop.set()
    g.stop()
    port.close()
    return 0


def cmd_sensor(args: argparse.Namespace) -> int:
    from orvs_sim.vsensor.bench import VirtualBench

    vb = VirtualBench(Path(args.dir), realtime=args.realtime, seed=args.seed)
    for f in args.inject:
        vb.inject(f)
    with vb:
        d = vb.describe()
        print(
            json.dumps(d)
            if args.json
            else f"CNC (GRBL) on {d['cnc']}\nsensor (MAVLink) on {d['sensor']}",
            flush=True,
        )
        _wait_forever(args.seconds)
    return 0


def register(sub: Any) -> None:
    p = sub.add_parser("cnc", help="virtual GRBL 1.1h CNC on a pty")
    p.add_argument("--link", help="symlink to create for the pty")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_cnc)

    p = sub.add_parser("sensor", help="virtual sensor + its CNC on ptys (one simulated clock)")
    p.add_argument("--dir", default="out/vbench", help="where cnc.tty and sensor.tty go")
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--inject", action="append", default=[], help="fault kind@move[:arg]")
    p.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sensor)
    __import__("orvs_sim.flight.cli", fromlist=["register"]).register(
        sub
    )  # issue 6: synthetic flights
