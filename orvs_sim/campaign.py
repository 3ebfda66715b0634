"""A synthetic flight campaign: N flights over one beacon, written as a real
campaign would be, with the manifest ``orvs validate campaign`` reads.

Each flight is :func:`orvs_sim.flight.simulate.simulate_flight` (real .tlog,
survey.toml, the truth) with its own seed, wind, GPS grade and attitude
bias. The bias follows a story a campaign is flown to find: two airframes
with their own mounting offset, and a firmware update halfway through the
campaign that adds a roll bias; on top, a small flight-to-flight scatter.
So the campaign report's plots of bias against date, airframe and firmware
have something to show, and the injected truth of every flight is in the
manifest to check the recovered biases against.

Layout of ``out``::

    campaign.toml             the manifest (format: orvs_validate/campaign.py)
    flights/fNN/flight.tlog   autopilot (+ sensor, one clock) log
    flights/fNN/sensor.tlog   with separate_sensor: the sensor's own log and clock
    flights/fNN/survey.toml   the beacon survey and the GPS grade's settings
    flights/fNN/truth.json    injected errors and clock (and truth.npz)

Flights are synthesised as one batch (:mod:`orvs.batch`: a local Dask
cluster or ``scheduler``). Units: degrees, m/s, seconds.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic

AIRFRAMES = {  # name -> mounting (roll, pitch) bias of its autopilot, deg
    "X8-alpha": (0.25, -0.15),
    "X8-bravo": (-0.35, 0.30),
}
FIRMWARES = ("4.4.4", "4.5.1")  # the second adds FIRMWARE_ROLL_STEP_DEG of roll bias
FIRMWARE_ROLL_STEP_DEG = 0.6
GRADES = ("rtk", "cots", "thesis")
GRADE_WEIGHTS = (0.5, 0.3, 0.2)
START_DATE = dt.date(2026, 3, 2)
MANIFEST = "campaign.toml"


@dataclass(frozen=True)
class CampaignSpec:
    flights: int = 20
    duration_s: float = 240.0
    seed: int = 1
    sensor: str = "analytic"  # "analytic" (fast) or "core" (the firmware core)
    separate_sensor: bool = False  # sensor on its own clock in sensor.tlog
    scatter_deg: float = 0.1  # flight-to-flight bias scatter (1-sigma)
    days_between: int = 2


def plan(spec: CampaignSpec) -> list[dict[str, Any]]:
    """The flights: name, metadata and the flight configuration's arguments
    (plain values; :func:`flight_config` builds the FlightConfig)."""
    rng = np.random.default_rng(spec.seed)
    names = list(AIRFRAMES)
    out = []
    for k in range(spec.flights):
        airframe = names[k % len(names)]
        firmware = FIRMWARES[0] if k < (spec.flights + 1) // 2 else FIRMWARES[1]
        mr, mp = AIRFRAMES[airframe]
        step = FIRMWARE_ROLL_STEP_DEG if firmware == FIRMWARES[1] else 0.0
        roll = mr + step + float(rng.normal(0.0, spec.scatter_deg))
        pitch = mp + float(rng.normal(0.0, spec.scatter_deg))
        grade = str(rng.choice(GRADES, p=GRADE_WEIGHTS))
        wind = float(np.round(rng.uniform(1.0, 7.0), 1))
        out.append(
            {
                "name": f"f{k + 1:02d}",
                "date": START_DATE + dt.timedelta(days=spec.days_between * k),
                "airframe": airframe,
                "firmware": firmware,
                "gps_grade": grade,
                "wind_mps": wind,
                "config": {
                    "duration_s": spec.duration_s,
                    "wind_mps": wind,
                    "gps": grade,
                    "seed": spec.seed * 1000 + k,
                    "sensor_model": spec.sensor,
                    "separate_sensor": spec.separate_sensor,
                    "shared_sensor": not spec.separate_sensor,
                    "bias_roll_deg": round(roll, 4),
                    "bias_pitch_deg": round(pitch, 4),
                },
            }
        )
    return out


def flight_config(c: dict[str, Any]) -> Any:
    from orvs_sim.flight.estimate import AttitudeErrorModel
    from orvs_sim.flight.simulate import FlightConfig

    kw = dict(c)
    err = AttitudeErrorModel(
        bias_roll_deg=kw.pop("bias_roll_deg"), bias_pitch_deg=kw.pop("bias_pitch_deg")
    )
    return FlightConfig(attitude_error=err, **kw)


def synthesise(config: dict[str, Any], out: str) -> dict[str, Any]:
    """One flight into ``out`` (the batch task): its truth.json content."""
    from orvs_sim.flight.simulate import simulate_flight

    meta = simulate_flight(flight_config(config), out)
    return {
        k: meta[k]
        for k in ("bias_roll_deg", "bias_pitch_deg", "clock_offset_s", "clock_drift_ppm", "n_valid")
        if k in meta
    } | {"max_att_err_angle_deg": _finite(meta.get("max_att_err_angle_deg"))}


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def write_campaign(
    out: str | Path,
    spec: CampaignSpec,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    results: str | Path | None = None,
) -> dict[str, Any]:
    """Synthesise the flights and write the manifest. Returns {"manifest",
    "flights": [...], "failed": [...]}. With ``results`` (a folder), a flight
    already synthesised by the same code with the same configuration, whose
    files are still there, is not synthesised again."""
    from orvs.batch import Task, run_batch

    out = Path(out)
    flights = plan(spec)
    tasks = [
        Task(
            "orvs_sim.campaign:synthesise",
            {"config": f["config"], "out": str((out / "flights" / f["name"]).resolve())},
            f["name"],
            cost=f["config"]["duration_s"],
            outputs=tuple(
                str(out / "flights" / f["name"] / n) for n in ("flight.tlog", "truth.json")
            ),
        )
        for f in flights
    ]
    report = run_batch(
        tasks,
        results=results,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        desc="sim campaign",
    )
    ok = []
    failed = []
    for f, o in zip(flights, report.outcomes, strict=True):
        if o.ok:
            ok.append({**f, "truth": o.value})
        else:
            failed.append({"name": f["name"], "error": o.error})
    man = out / MANIFEST
    atomic.write_text(man, manifest_toml(ok, spec))
    return {"manifest": str(man), "flights": [f["name"] for f in ok], "failed": failed}


def manifest_toml(flights: list[dict[str, Any]], spec: CampaignSpec) -> str:
    """The manifest, in the format orvs_validate/campaign.py reads."""
    lines = [
        "# A synthetic ORVS flight campaign (orvs sim campaign); format: orvs_validate/campaign.py",
        f"# {len(flights)} flights of {spec.duration_s:g} s, sensor {spec.sensor}, seed {spec.seed}",
        'name = "synthetic campaign"',
        "",
    ]
    for f in flights:
        d = f"flights/{f['name']}"
        c = f["config"]
        lines += [
            "[[flight]]",
            f'name = "{f["name"]}"',
            f'log = "{d}/flight.tlog"',
        ]
        if c["separate_sensor"]:
            lines.append(f'sensor_log = "{d}/sensor.tlog"')
        lines += [
            f'survey = "{d}/survey.toml"',
            f"date = {f['date'].isoformat()}",
            f'airframe = "{f["airframe"]}"',
            f'firmware = "{f["firmware"]}"',
            f'gps_grade = "{f["gps_grade"]}"',
            f"wind_mps = {f['wind_mps']}",
            "[flight.truth]",
            f"bias_roll_deg = {c['bias_roll_deg']}",
            f"bias_pitch_deg = {c['bias_pitch_deg']}",
            "",
        ]
    return "\n".join(lines)


def spec_dict(spec: CampaignSpec) -> dict[str, Any]:
    return asdict(spec)
