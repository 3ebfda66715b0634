"""The calibration report: one self-contained HTML file (PNGs embedded as base64).

Fig. 6.7-style maps of the angular error over the field of view before
calibration (the nominal lens model tan(angle) = Xm (L/2)/f) and after (the
table written to the sensor, looked up by the firmware's own code), residual
statistics on the held-out grid for every model, per-point noise, and the
run's settings.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from orvs import atomic


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def error_maps(
    ax_deg: np.ndarray,
    ay_deg: np.ndarray,
    before: np.ndarray,
    after: np.ndarray,
    title_after: str,
    systematic: np.ndarray | None = None,
) -> str:
    """Error magnitude before and after at the held-out points; with
    ``systematic`` (virtual bench: the noiseless chain) a third panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(before, "before calibration (nominal lens model)"), (after, title_after)]
    if systematic is not None:
        rms = float(np.sqrt(np.nanmean(systematic**2)))
        panels.append((systematic, f"after, systematic part (noiseless), RMS {rms:.4f} deg"))
    fig, axs = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.8), layout="constrained")
    for a, (err, title) in zip(axs, panels, strict=True):
        sc = a.scatter(ax_deg, ay_deg, c=err, s=60, marker="s", cmap="viridis")
        fig.colorbar(sc, ax=a, label="angle error [deg]")
        a.set_xlabel("angle_x [deg]")
        a.set_ylabel("angle_y [deg]")
        a.set_title(title, fontsize=9)
        a.set_aspect("equal")
    fig.suptitle("Fig. 6.7 style: error over the field of view (held-out points)")
    return _png(fig)


def noise_map(ax_deg: np.ndarray, ay_deg: np.ndarray, noise_deg: np.ndarray) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, a = plt.subplots(figsize=(5.5, 4.6))
    sc = a.scatter(ax_deg, ay_deg, c=noise_deg, s=30, marker="s", cmap="magma")
    fig.colorbar(sc, ax=a, label="1-sigma per measurement [deg]")
    a.set_xlabel("angle_x [deg]")
    a.set_ylabel("angle_y [deg]")
    a.set_title("per-point noise (calibration grid)", fontsize=10)
    a.set_aspect("equal")
    return _png(fig)


GOAL_DEG = 0.1  # thesis: the sensor's angle error goal over the field of view
HELDOUT_TARGET_RMS_DEG = 0.01  # the calibration's held-out RMS target (issue 13)


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return html.escape(str(v))
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else "&ndash;"
    if isinstance(v, list | tuple):
        return ", ".join(_fmt(x) for x in v)
    if isinstance(v, dict):
        return ", ".join(f"{html.escape(str(k))}: {_fmt(x)}" for k, x in v.items())
    return html.escape(str(v))


def kv_table(rows: list[tuple[str, Any]], head: tuple[str, str] = ("", "")) -> str:
    """A two-column table of names and values (lists and dicts inline)."""
    th = (
        f"<tr><th>{html.escape(head[0])}</th><th>{html.escape(head[1])}</th></tr>"
        if any(head)
        else ""
    )
    body = "".join(f"<tr><td class=k>{html.escape(k)}</td><td>{_fmt(v)}</td></tr>" for k, v in rows)
    return f"<table class=kv>{th}{body}</table>"


def verdict(summary: dict[str, Any]) -> tuple[bool, str]:
    """Pass/fail against the 0.1 deg goal (every held-out point through the table)
    and the held-out RMS target; a missing figure fails."""
    h = summary.get("heldout_table", {})
    rms, mx = h.get("rms_deg", math.nan), h.get("max_deg", math.nan)
    ok_goal = isinstance(mx, float) and mx <= GOAL_DEG
    ok_rms = isinstance(rms, float) and rms <= HELDOUT_TARGET_RMS_DEG
    ok = ok_goal and ok_rms and not h.get("missing")
    text = (
        f"{'PASS' if ok else 'FAIL'}: held-out error through the table RMS {rms:.4f} deg "
        f"({'&le;' if ok_rms else '&gt;'} target {HELDOUT_TARGET_RMS_DEG} deg), max {mx:.4f} deg "
        f"({'&le;' if ok_goal else '&gt;'} goal {GOAL_DEG} deg)"
    )
    if h.get("missing"):
        text += f"; {h['missing']} held-out points without an answer"
    return ok, text


def write_report(
    path: Path,
    summary: dict[str, Any],
    maps_png: str,
    noise_png: str,
    flagged: list[dict[str, Any]],
    settings: dict[str, Any],
    header: dict[str, Any] | None = None,
) -> None:
    """``settings``: the plan's config ([bench], [acquire]) and the grid;
    ``header``: the record's header (date, ports, sensor and controller identity)."""
    from datetime import UTC, datetime

    hdr = header or {}

    def row(name: str, s: dict[str, float]) -> str:
        cells = "".join(
            f"<td>{s[k]:.4f}</td>"
            if isinstance(s[k], float) and math.isfinite(s[k])
            else f"<td>{s[k]}</td>"
            for k in ("mean_deg", "rms_deg", "p95_deg", "max_deg")
        )
        return (
            f"<tr><td>{html.escape(name)}</td><td>{s['n']}</td>{cells}<td>{s['missing']}</td></tr>"
        )

    def table(title: str, d: dict[str, dict[str, float]]) -> str:
        if not d:
            return ""
        rows = "".join(row(k, v) for k, v in d.items())
        return (
            f"<h3>{html.escape(title)}</h3><table><tr><th>model</th><th>n</th><th>mean</th>"
            f"<th>RMS</th><th>95 %</th><th>max</th><th>no answer</th></tr>{rows}</table>"
        )

    fl = (
        "".join(
            f"<tr><td>{p['index']}</td><td>{p['kind']}</td><td>{p['ix']},{p['iy']}</td>"
            f"<td>{', '.join(p['flags'])}</td><td>{p['n_valid']}/{p['n']}</td></tr>"
            for p in flagged
        )
        or "<tr><td colspan=5>none</td></tr>"
    )
    ok, verdict_text = verdict(summary)
    sensor = hdr.get("sensor_status") or {}
    ident = kv_table(
        [
            ("record created (UTC)", hdr.get("created_utc", "not recorded")),
            ("report made (UTC)", datetime.now(UTC).isoformat(timespec="seconds")),
            ("sensor", "virtual sensor" if hdr.get("virtual") or hdr.get("virtual_sensor") else "real"),
            ("sensor port", hdr.get("sensor")),
            ("MAVLink system / component", f"{sensor.get('system_id', '?')} / {sensor.get('component_id', '?')}"),
            ("firmware", sensor.get("fw_version", "unknown")),
            ("estimator / plan", f"{sensor.get('estimator', '?')} / {sensor.get('plan', '?')}"),
            ("table in the sensor before", f"id {sensor.get('table_id', '?')}, CRC {sensor.get('table_crc', '?')}"),
            ("CNC port", hdr.get("cnc")),
            ("CNC controller", _grbl(hdr.get("grbl"))),
        ]
    )  # fmt: skip
    dec = summary.get("heldout_decomposition", {})
    sysd = summary.get("heldout_systematic", {})
    chosen = summary.get("chosen", "")
    nf = sysd.get(f"table({chosen})", {})
    decomp = kv_table(
        [
            ("recorded held-out RMS (the figure a lab measures)", dec.get("recorded_rms_deg")),
            ("- of it: measurement noise of the held-out points (their own sigma / sqrt(n))", dec.get("noise_rms_deg")),
            ("- of it: the table's systematic part (what is left, in quadrature)", dec.get("systematic_rms_deg")),
            ("- systematic part, one-sided 95 % upper bound", dec.get("systematic_rms_upper95_deg")),
            ("noise-free systematic RMS / max (virtual bench: noiseless chain vs true angles)",
             [nf.get("rms_deg"), nf.get("max_deg")] if nf else "real bench: not available"),
        ],
        ("held-out error through the firmware table", "deg"),
    )  # fmt: skip
    sp = summary.get("smooth_params", {})
    pose = sp.get("pose", {})
    pose_t = kv_table(
        [
            ("sensor axis on the stage, X offset [mm]", pose.get("offset_x_mm")),
            ("sensor axis on the stage, Y offset [mm]", pose.get("offset_y_mm")),
            ("tilt about x [deg]", pose.get("tilt_x_deg")),
            ("tilt about y [deg]", pose.get("tilt_y_deg")),
            ("roll about the optical axis [deg]", pose.get("roll_deg")),
            ("forward-model fit residual RMS (ratio units)", sp.get("rms_ratio")),
        ],
        ("fitted bench pose", "value"),
    )
    coef = ""
    if sp.get("cx") is not None:
        rows = "".join(
            f"<tr><td>{i}</td><td>{_fmt(x)}</td><td>{_fmt(y)}</td></tr>"
            for i, (x, y) in enumerate(zip(sp["cx"], sp.get("cy", []), strict=False))
        )
        coef = (
            f"<p>Smooth model, order {sp.get('order')}: {html.escape(str(sp.get('terms', '')))}</p>"
            f"<table><tr><th>term</th><th>cx</th><th>cy</th></tr>{rows}</table>"
        )
    cfg_tables = "".join(
        f"<h3>[{html.escape(sec)}]</h3>" + kv_table(list(settings.get(sec, {}).items()))
        for sec in ("bench", "acquire")
        if isinstance(settings.get(sec), dict)
    )
    run_t = kv_table([(k, v) for k, v in settings.items() if k not in ("bench", "acquire")])
    tab = summary.get("table", {})
    doc = f"""<!doctype html><html><head><meta charset="utf-8"><title>ORVS calibration report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}
table.kv td.k{{text-align:left}} table.kv td{{text-align:left;overflow-wrap:anywhere}}
img{{max-width:100%;height:auto}}
.verdict{{font-size:1.2em;font-weight:bold;padding:.5em 1em;border-radius:4px}}
.pass{{background:#d7f5d7;color:#135e13}} .fail{{background:#f9d6d6;color:#8a1111}}</style>
</head><body><h1>ORVS bench calibration</h1>
<p class="verdict {"pass" if ok else "fail"}" id="verdict">{verdict_text}</p>
<h2>Sensor and bench</h2>{ident}
<p>Chosen model: <b>{html.escape(chosen)}</b>, table {tab.get("nx")} x {tab.get("ny")} nodes,
id {tab.get("table_id")}. Errors are angle magnitudes |(dx, dy)| in degrees on the held-out
grid (points never used in the fit).</p>
{decomp}
<img id="maps" alt="error maps" src="data:image/png;base64,{maps_png}">
{table("Held-out error vs the fitted bench geometry (what a lab can measure)", summary.get("heldout", {}))}
{table("Held-out error vs the true angles (virtual bench only), averaged measurements", summary.get("heldout_truth", {}))}
{table("Held-out systematic error through the firmware table (virtual bench: noiseless chain)", sysd)}
<h2>Noise</h2><img id="noise" alt="noise map" src="data:image/png;base64,{noise_png}">
<p>Median per-measurement noise: {summary.get("noise", {}).get("median_deg", float("nan")):.4f} deg;
averaged over {settings.get("acquire", {}).get("samples")} measurements per point.</p>
<h2>Flagged points (recorded, not used)</h2><table><tr><th>index</th><th>grid</th><th>ix,iy</th><th>flags</th><th>valid</th></tr>{fl}</table>
<h2>Fitted bench pose and model</h2>{pose_t}{coef}
<h2>Settings of the run</h2>{run_t}{cfg_tables}
</body></html>"""
    atomic.write_text(path, doc)


def _grbl(g: Any) -> str:
    if not isinstance(g, dict):
        return "not recorded"
    spm = g.get("steps_per_mm") or []
    return (
        f"GRBL {g.get('version', '?')}, {', '.join(f'{v:g}' for v in spm[:2])} steps/mm, "
        f"soft limits {'on' if g.get('soft_limits') else 'off'}, homing "
        f"{'on' if g.get('homing') else 'off'}"
    )
