"""``orvs cal noise``: the thesis's noise-versus-power test (6.2.3) as a bench
procedure. The beacon stays at one angle; its power density at the aperture is
stepped (virtual bench: set directly; real bench: the operator changes the ND
filter when asked); at each step at least 400 measurements give the 1-sigma
angle noise per axis. The plot is the measured version of Fig. 6.8, on the same
axes as the link budget's prediction (link_budget.analytic, with the 10 dB filter
loss).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic
from orvs.errors import OrvsError


def _measure(link: Any, n: int) -> dict[str, float]:
    from orvs.status import invalid_mask

    ms = link.collect(n, 0.3)
    ok = [m for m in ms if not m.status & invalid_mask()]
    if len(ok) < n // 2:
        return {"n": len(ok), "sigma_x_deg": math.nan, "sigma_y_deg": math.nan}
    ax = np.array([m.angle_x for m in ok])
    ay = np.array([m.angle_y for m in ok])
    return {
        "n": len(ok),
        "sigma_x_deg": float(np.degrees(ax.std(ddof=1))),
        "sigma_y_deg": float(np.degrees(ay.std(ddof=1))),
    }


def plot(path: Path, steps: list[dict[str, Any]], angle_rad: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from link_budget.analytic import angle_sigma_rad
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    pd = np.logspace(math.log10(0.05e-3), math.log10(50e-3), 200)
    fig, a = plt.subplots(figsize=(6.5, 4.5))
    a.loglog(
        pd * 1e3,
        np.degrees(angle_sigma_rad(fe, pd, angle_rad)),
        "k-",
        label="predicted (link budget, Eq. 6.7/6.9, 10 dB filter loss)",
    )
    x = [s["power_density_mw_m2"] for s in steps]
    a.loglog(x, [s["sigma_x_deg"] for s in steps], "ro", label="measured, angle_x")
    a.loglog(x, [s["sigma_y_deg"] for s in steps], "bs", mfc="none", label="measured, angle_y")
    a.axhline(0.1, color="grey", ls=":")
    a.set_xlabel("power density at the sensor [mW/m^2]")
    a.set_ylabel("1-sigma angle noise [deg]")
    a.set_title(f"noise vs power density, >= {min(s['n'] for s in steps)} measurements/step")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)
    try:
        with atomic.replacing(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)


def power_for(steps: list[dict[str, Any]], target_deg: float = 0.1) -> float:
    """Power density [mW/m^2] where the measured noise crosses target (log interp)."""
    pts = sorted(
        (s["power_density_mw_m2"], max(s["sigma_x_deg"], s["sigma_y_deg"]))
        for s in steps
        if math.isfinite(s["sigma_x_deg"])
    )
    for (p0, s0), (p1, s1) in itertools.pairwise(pts):
        if s0 >= target_deg >= s1:
            f = math.log(s0 / target_deg) / math.log(s0 / s1)
            return math.exp(math.log(p0) + f * math.log(p1 / p0))
    return math.nan


def run_noise(
    out: Path,
    virtual: bool,
    sensor: str | None,
    n: int,
    steps_mw: list[float],
    angle_deg: float = 0.0,
) -> dict[str, Any]:
    from orvs_cal.grbl import GrblDriver
    from orvs_cal.rig import BenchConfig, machine_target
    from orvs_cal.run import prepare_cnc, virtual_bench
    from orvs_cal.sensorlink import SensorLink

    if n < 400:
        raise OrvsError(f"--n {n}: the thesis's procedure takes at least 400 measurements/step")
    out.mkdir(parents=True, exist_ok=True)
    res: list[dict[str, Any]] = []
    a = math.radians(angle_deg)
    if virtual:
        with virtual_bench() as bench:
            assert bench.virtual is not None
            link = SensorLink(bench.sensor_port)
            cnc = GrblDriver(bench.cnc_port, wait=link.wait)
            prepare_cnc(cnc, home=False, unlock=True)
            x, y = machine_target(BenchConfig(), a, 0.0)
            cnc.move_to(float(x), float(y), 8000)
            cnc.wait_idle((float(x), float(y)), 0.05, 30.0)
            for p in steps_mw:
                bench.virtual.set_power(p * 1e-3)
                res.append({"power_density_mw_m2": p, **_measure(link, n)})
            cnc.close()
            link.close()
    else:
        if sensor is None:
            raise OrvsError("give --sensor PORT, or --virtual")
        link = SensorLink(sensor)
        for p in steps_mw:
            input(f"set the ND filter for {p} mW/m^2 at the sensor, then press Enter: ")
            res.append({"power_density_mw_m2": p, **_measure(link, n)})
        link.close()
    plot(out / "noise_vs_power.png", res, a)
    summary = {
        "steps": res,
        "angle_deg": angle_deg,
        "plot": str(out / "noise_vs_power.png"),
        "power_for_0p1deg_mw_m2": power_for(res),
    }
    (out / "noise.json").write_text(json.dumps(summary, indent=1))
    return summary
