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
import json
import math
from pathlib import Path
from typing import Any

import numpy as np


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


def write_report(
    path: Path,
    summary: dict[str, Any],
    maps_png: str,
    noise_png: str,
    flagged: list[dict[str, Any]],
    settings: dict[str, Any],
) -> None:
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
    doc = f"""<!doctype html><html><head><meta charset="utf-8"><title>ORVS calibration report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}pre{{background:#f4f4f4;padding:1em;overflow:auto}}</style>
</head><body><h1>ORVS bench calibration</h1>
<p>Chosen model: <b>{html.escape(summary.get("chosen", ""))}</b>, table {summary.get("table", {}).get("nx")} x
{summary.get("table", {}).get("ny")} nodes, id {summary.get("table", {}).get("table_id")}.
Errors are angle magnitudes |(dx, dy)| in degrees on the held-out grid (points never used in the fit).</p>
<img src="data:image/png;base64,{maps_png}" style="max-width:100%">
{table("Held-out error vs the fitted bench geometry (what a lab can measure)", summary.get("heldout", {}))}
{table("Held-out error vs the true angles (virtual bench only), averaged measurements", summary.get("heldout_truth", {}))}
{table("Held-out systematic error through the firmware table (virtual bench: noiseless chain)", summary.get("heldout_systematic", {}))}
<h2>Noise</h2><img src="data:image/png;base64,{noise_png}">
<p>Median per-measurement noise: {summary.get("noise", {}).get("median_deg", float("nan")):.4f} deg;
averaged over {settings.get("acquire", {}).get("samples")} measurements per point.</p>
<h2>Flagged points (recorded, not used)</h2><table><tr><th>index</th><th>grid</th><th>ix,iy</th><th>flags</th><th>valid</th></tr>{fl}</table>
<h2>Fitted bench pose and model</h2><pre>{html.escape(json.dumps(summary.get("smooth_params", {}), indent=1))}</pre>
<h2>Settings of the run</h2><pre>{html.escape(json.dumps(settings, indent=1))}</pre>
</body></html>"""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(doc)
    tmp.replace(path)
