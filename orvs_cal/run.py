"""``orvs cal run``: connect (real ports or the virtual bench), check the plan,
bring the CNC out of alarm when asked, and acquire into the record."""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orvs.errors import OrvsError
from orvs_cal import acquire, record
from orvs_cal.benchgeom import Config
from orvs_cal.grbl import GrblDriver
from orvs_cal.plan import Plan, check_travel
from orvs_cal.sensorlink import SensorLink


@dataclass
class Bench:
    cnc_port: str
    sensor_port: str
    virtual: Any = None  # orvs_sim VirtualBench when virtual


@contextlib.contextmanager
def virtual_bench(
    workdir: Path | None = None,
    realtime: bool = False,
    seed: int = 1,
    faults: list[str] | None = None,
    cnc_settings: dict[int, float] | None = None,
) -> Iterator[Bench]:
    """Start the virtual bench (orvs_sim) for the length of a with-block;
    ``cnc_settings`` are GRBL $N settings of the virtual controller."""
    from orvs_sim.vsensor.bench import VirtualBench

    tmp = None
    if workdir is None:
        tmp = Path(tempfile.mkdtemp(prefix="orvs-bench-"))
        workdir = tmp
    vb = VirtualBench(workdir, realtime=realtime, seed=seed, cnc_settings=cnc_settings)
    try:
        for f in faults or []:
            vb.inject(f)
        vb.start()
        yield Bench(vb.cnc_path, vb.sensor_path, vb)
    finally:
        vb.stop()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def prepare_cnc(cnc: GrblDriver, home: bool, unlock: bool) -> None:
    st = cnc.status()
    if st.state == "Alarm":
        if home:
            cnc.home()
        elif unlock:
            cnc.unlock()
        else:
            raise OrvsError(
                f"{cnc.port}: CNC is in alarm (position unknown after power-up, "
                "reset or a fault); run with --home to home it or --unlock to "
                "trust its position"
            )
    elif home:
        cnc.home()


def run_plan(
    plan: Plan,
    rec_path: Path,
    bench: Bench,
    resume: bool,
    home: bool,
    unlock: bool,
    progress: bool = True,
) -> dict[str, Any]:
    check_travel(plan)  # the whole plan, before anything moves
    if resume:
        rec = record.read(rec_path, plan)
        if rec.next_index >= len(plan.points):
            return {
                "points": len(plan.points),
                "measured_now": 0,
                "sensor_time_s": 0.0,
                "complete": True,
            }
    else:
        rec = record.create(
            rec_path,
            plan,
            {
                "cnc": bench.cnc_port,
                "sensor": bench.sensor_port,
                "virtual": bench.virtual is not None,
            },
        )
    cfg = Config.from_dict(plan.config)
    sensor = SensorLink(bench.sensor_port, timeout_s=cfg.acquire.sensor_timeout_s)
    cnc = GrblDriver(bench.cnc_port, wait=sensor.wait)
    try:
        prepare_cnc(cnc, home, unlock)
        truth = bench.virtual.truth if bench.virtual is not None else None
        out = acquire.run(plan, rec, cnc, sensor, truth=truth, progress=progress)
    finally:
        cnc.close()
        sensor.close()
    out["complete"] = rec.next_index >= len(plan.points)
    out["record"] = str(rec_path)
    return out
