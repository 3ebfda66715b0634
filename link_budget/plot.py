"""Fig. 6.8-style plot: 1-sigma angle noise versus power density, log-log, with
the thesis's predicted line, simulated points per configuration and the bound."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from link_budget.frontend import FrontEnd
from orvs import atomic
from orvs.errors import OrvsError

_MARKERS = {"rectified": "o", "lockin": "s"}
_DEMOD = {  # link_budget.pairbench's demodulator names, as the pair plot says them
    "loop": "several-beacon loop: tracking, stage choice, calibration lookup",
    "fit": "joint fit lockin_multi, calibration lookup",
}


def _pyplot(out: Path) -> Any:
    """matplotlib.pyplot on the file backend, after checking the format of
    ``out`` (from its suffix: .png or .svg)."""
    if out.suffix.lower() not in (".png", ".svg"):
        raise OrvsError(f"{out}: plot format from the file name: expected .png or .svg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, out: Path) -> Path:
    """Write the figure through a temporary file and a rename (a reader never sees
    half a PNG) and close it."""
    try:
        with atomic.replacing(out) as tmp:
            fig.savefig(tmp, dpi=140)
    finally:
        plt.close(fig)
    return out


def plot_sweep(
    fe: FrontEnd,
    sweep: dict[str, Any],
    out: Path,
    *,
    title: str | None = None,
    extra: list[dict[str, Any]] | None = None,
) -> Path:
    """Write the figure (format from the suffix: .png or .svg) and return its path.

    ``sweep`` is the object `orvs link-budget sweep --json` writes: ``configs``
    (list of {label, plan, estimator, windows_averaged, points: [...]}) and
    ``power_densities_w_m2``."""
    plt = _pyplot(out)

    from link_budget import analytic

    phis = np.asarray(sweep.get("power_densities_w_m2") or [], dtype=float)
    if phis.size == 0:
        raise OrvsError("sweep results hold no power densities")
    grid = np.geomspace(phis.min(), phis.max(), 200)
    fig, ax = plt.subplots(figsize=(10.5, 5.6))
    pred = np.degrees(analytic.angle_sigma_rad(fe, grid, filter_loss=True, gains="stated"))
    ax.plot(grid * 1e3, pred, "k-", lw=1.6, label="Predicted (Eq. 6.7, 300 uV, 10 dB loss)")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    plans_bound: dict[str, bool] = {}
    for i, c in enumerate(sweep.get("configs", [])):
        pts = [p for p in c["points"] if p.get("sigma_deg")]
        if not pts:
            continue
        col = colours[i % len(colours)]
        x = np.array([p["power_density_w_m2"] for p in pts]) * 1e3
        y = np.array([p["sigma_deg"] for p in pts])
        ax.plot(
            x,
            y,
            _MARKERS.get(c["estimator"], "^"),
            color=col,
            ms=5,
            ls=":",
            lw=0.8,
            label=f"{c['plan']}, {c['estimator']}, {c['windows_averaged']} window(s)"
            + (" [thesis]" if c.get("is_thesis_config") else ""),
        )
        key = f"{c['plan']}/{c['windows_averaged']}"
        bpts = [p for p in c["points"] if p.get("crb_deg")]
        if bpts and key not in plans_bound:
            plans_bound[key] = True
            bx = np.array([p["power_density_w_m2"] for p in bpts]) * 1e3
            by = np.array([p["crb_deg"] for p in bpts])
            ax.plot(
                bx,
                by,
                "--",
                color=col,
                lw=1.0,
                alpha=0.8,
                label=f"Cramer-Rao bound, {c['plan']}, {c['windows_averaged']} window(s)",
            )
    for ex in extra or []:
        for c in ex.get("configs", []):
            pts = [p for p in c["points"] if p.get("sigma_deg")]
            if not pts:
                continue
            x = np.array([p["power_density_w_m2"] for p in pts]) * 1e3
            y = np.array([p["sigma_deg"] for p in pts])
            ax.plot(
                x,
                y,
                _MARKERS.get(c["estimator"], "^"),
                mfc="none",
                color="k",
                ms=6,
                ls=":",
                lw=0.7,
                label=f"{c['plan']}, {c['estimator']}, {c['windows_averaged']} window(s), "
                f"variant '{ex.get('variant', '?')}'",
            )
    ax.axhline(0.1, color="0.5", lw=0.8)
    ax.axvline(0.7, color="0.5", lw=0.8, ls="-.")
    ax.text(0.7, 0.1, " thesis: 0.1 deg at 0.7 mW/m^2", fontsize=7, va="bottom", color="0.3")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("Beacon average power density at sensor [mW/m^2]")
    ax.set_ylabel("1-sigma angle noise [deg]")
    variant = sweep.get("variant", "?")
    ax.set_title(
        title or f"Angle noise vs power density (Fig. 6.8), model variant '{variant}', 50 Hz output"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    _save(plt, fig, out)
    if not math.isfinite(float(pred[0])):
        raise OrvsError("prediction not finite")
    return out


def plot_two_beacons(sweep: dict[str, Any], out: Path) -> Path:
    """Fig. 6.8-style plot of :func:`link_budget.multibeacon.two_beacon_sweep`
    (the template ORACLE, labelled so): each beacon alone and with the others."""
    plt = _pyplot(out)

    rows = sweep["rows"]
    phi = np.array([r["power_density_w_m2"] for r in rows]) * 1e3
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    for b, f in enumerate(sweep["frequencies_hz"]):
        alone = [
            np.nan if r["beacons"][b]["alone"] is None else r["beacons"][b]["alone"] for r in rows
        ]
        joint = [
            np.nan if r["beacons"][b]["joint"] is None else r["beacons"][b]["joint"] for r in rows
        ]
        (ln,) = ax.plot(phi, alone, "o--", ms=5, lw=0.8, label=f"beacon {b} ({f:g} Hz) alone")
        ax.plot(phi, joint, "s-", ms=5, color=ln.get_color(), label=f"beacon {b} with the others")
    ax.axhline(0.1, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("Each beacon's average power density at sensor [mW/m^2]")
    ax.set_ylabel("1-sigma angle noise [deg]")
    ax.set_title(
        "Several beacons: ORACLE template lock-in (analysis, not the core)\n"
        f"plan {', '.join(f'{f:g}' for f in sweep['frequencies_hz'])} Hz, {sweep['acq_plan']} "
        f"acquisition plan, variant '{sweep['variant']}', one frame per 50 Hz output, "
        "clipped frames left out",
        fontsize=8,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(plt, fig, out)


def plot_pair_range(sweep: dict[str, Any], out: Path) -> Path:
    """Fig. 6.8-style plot for a pair (:func:`link_budget.pairbench.range_sweep`,
    through the core) against range: left, each beacon's angle sigma and the
    heading sigma [deg]; right, the distance sigma [% of distance]; points
    measured, lines the Cramer-Rao bounds."""
    plt = _pyplot(out)

    rows = sweep["rows"]
    rng = np.array([r["range_m"] for r in rows])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.8))
    for b, f in enumerate(sweep["frequencies_hz"]):
        s = [r["beacons"][b]["sigma_deg"] for r in rows]
        c = [r["beacons"][b]["crb_deg"] for r in rows]
        (ln,) = ax.plot(rng, s, "o", ms=5, label=f"beacon {b} ({f:.2f} Hz) angle, core")
        ax.plot(rng, c, "-", lw=0.9, color=ln.get_color(), label=f"beacon {b} angle, CRB")
    (ln,) = ax.plot(rng, [r["heading_sigma_deg"] for r in rows], "s", ms=5, label="heading, core")
    ax.plot(
        rng, [r["heading_crb_deg"] for r in rows], "-", color=ln.get_color(), label="heading, CRB"
    )
    ax.axhline(0.1, color="0.5", lw=0.8)
    ax.set_ylabel("1-sigma per 50 Hz measurement [deg]")
    bx.plot(rng, [r["distance_sigma_percent"] for r in rows], "D", ms=5, label="distance, core")
    bx.plot(rng, [r["distance_crb_percent"] for r in rows], "-", label="distance, CRB")
    bx.plot(
        rng,
        [abs(r["distance_error_percent"]) for r in rows],
        "x",
        ms=6,
        label="|mean distance error|, core",
    )
    bx.axhline(1.0, color="0.5", lw=0.8)
    bx.set_ylabel("distance 1-sigma per measurement [% of distance]")
    for a in (ax, bx):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("Slant range to each beacon [m]")
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(
        f"Pair of beacon {sweep['beacon']} {sweep['baseline_m']:g} m apart, sensor above the "
        f"midpoint: through the core ({_DEMOD.get(sweep.get('demodulator', 'fit'), '?')}, "
        "pair_distance)\n"
        f"plan {sweep['plan']} ({', '.join(f'{f:.2f}' for f in sweep['frequencies_hz'])} Hz), "
        f"{sweep['clock']} clocks, variant '{sweep['variant']}', {sweep['n']} measurements "
        "per range; lines: Cramer-Rao bounds",
        fontsize=8,
    )
    fig.tight_layout()
    return _save(plt, fig, out)
