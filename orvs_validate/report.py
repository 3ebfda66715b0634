"""Report of a validation: PNGs, a self-contained HTML page (PNGs inlined),
a JSON summary, and a one-screen text summary.

Plot conventions (thesis Fig. 7.9 - 7.11, REFERENCE.md): measured angle red in
a red 1-sigma band (SNR-based), predicted angle black in a grey GPS band
(drift rate x pass duration through the pass geometry, after removing the
per-pass most-likely drift); difference plot with dotted red lines at
+/-(sensor 1-sigma + GPS band) and solid red lines a further expected-attitude-
accuracy outside (x-z plane: pitch, y-z plane: roll).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from orvs import atomic
from orvs_validate.analysis import MODES, Analysis, Samples

D = np.degrees
GRID_ROWS = 8  # passes per grid page


def _save(fig: Any, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    atomic.write_bytes(path, buf.getvalue())


def _angle_axes(
    ax: Any, t: np.ndarray, m: np.ndarray, s: np.ndarray, p: np.ndarray, g: np.ndarray, label: str
) -> None:
    ax.fill_between(t, D(p - g), D(p + g), color="0.75", lw=0, label="GPS band")
    ax.fill_between(t, D(m - s), D(m + s), color="red", alpha=0.25, lw=0, label="sensor 1-sigma")
    ax.plot(t, D(p), "k-", lw=1.0, label="predicted")
    ax.plot(t, D(m), "r-", lw=0.9, label="measured")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)


def _diff_axes(
    ax: Any, t: np.ndarray, dx: np.ndarray, dy: np.ndarray, inner: np.ndarray, expected: float
) -> None:
    ax.plot(t, D(dx), "b-", lw=0.9, label="x-z plane")
    ax.plot(t, D(dy), "g-", lw=0.9, label="y-z plane")
    ax.plot(t, D(inner), "r:", lw=1.0)
    ax.plot(t, -D(inner), "r:", lw=1.0)
    ax.plot(t, D(inner) + expected, "r-", lw=1.0)
    ax.plot(t, -D(inner) - expected, "r-", lw=1.0)
    ax.set_ylabel("difference [deg]")
    ax.grid(alpha=0.3)


def _broken(s: Samples, mode: str) -> Samples:
    """The samples for drawing: with several beacons a pass holds one beacon's
    samples after another's, so a NaN row goes between them (lines and bands
    break there instead of jumping back to the next beacon's start)."""
    if s.beacon_id is None or len(s.t) < 2:
        return s
    ins = np.flatnonzero((np.diff(s.beacon_id) != 0) & (np.diff(s.pass_id) == 0)) + 1
    if not len(ins):
        return s

    def f(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.insert(x.astype(float), ins, np.nan)

    (px, py), (gx, gy) = s.pred[mode], s.band[mode]
    return dataclasses.replace(
        s, t=f(s.t), pass_id=np.insert(s.pass_id, ins, s.pass_id[ins]), mx=f(s.mx), my=f(s.my),
        sx=f(s.sx), sy=f(s.sy), pred={mode: (f(px), f(py))}, band={mode: (f(gx), f(gy))},
        beacon_id=np.insert(s.beacon_id, ins, s.beacon_id[ins]),
    )  # fmt: skip


def make_plots(a: Analysis, out: Path, mode: str = "thesis") -> dict[str, list[Path]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = _broken(a.samples, mode)
    px, py = s.pred[mode]
    gx, gy = s.band[mode]
    t0 = min((r.t0 for r in a.passes), default=0.0)  # the first pass's start
    paths: dict[str, list[Path]] = {"grid": [], "enlarged": []}
    for old in out.glob("passes_grid_*.png"):  # from an earlier run into the same folder
        old.unlink()
    # page 1: the first passes; page 2 (long flights): the passes with the largest bound
    pages = [a.passes[:GRID_ROWS]]
    if len(a.passes) > GRID_ROWS:
        rest = sorted(a.passes[GRID_ROWS:], key=lambda r: -r.bound_deg[mode])[:GRID_ROWS]
        pages.append(sorted(rest, key=lambda r: r.index))
    exp = min(a.expected_deg)  # one outer offset for both lines on the grid, like Fig. 7.9
    for pg, chunk in enumerate(pages):
        fig, axes = plt.subplots(len(chunk), 3, figsize=(13, 2.0 * len(chunk) + 0.8), squeeze=False)
        for row, pr in zip(axes, chunk, strict=True):
            m = s.pass_id == pr.index
            tt = s.t[m] - pr.t0
            _angle_axes(row[0], tt, s.mx[m], s.sx[m], px[m], gx[m], "x-z [deg]")
            _angle_axes(row[1], tt, s.my[m], s.sy[m], py[m], gy[m], "y-z [deg]")
            inner = np.maximum(s.sx[m] + gx[m], s.sy[m] + gy[m])
            _diff_axes(row[2], tt, s.mx[m] - px[m], s.my[m] - py[m], inner, exp)
            row[0].annotate(
                f"pass {pr.index}\nt={pr.t0 - t0:.0f} s",
                xy=(-0.32, 0.5),
                xycoords="axes fraction",
                va="center",
                fontsize=8,
            )
        for ax in axes[-1]:
            ax.set_xlabel("time in pass [s]")
        axes[0][0].set_title("angle in body x-z plane")
        axes[0][1].set_title("angle in body y-z plane")
        axes[0][2].set_title("measured - predicted")
        axes[0][0].legend(fontsize=6, loc="best")
        fig.tight_layout()
        p = out / f"passes_grid_{pg + 1}.png"
        _save(fig, p)
        plt.close(fig)
        paths["grid"].append(p)

    if a.passes:
        pr = max(a.passes, key=lambda r: r.n)  # the pass with most measurements
        m = s.pass_id == pr.index
        tt = s.t[m] - pr.t0
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        _angle_axes(axes[0], tt, s.mx[m], s.sx[m], px[m], gx[m], "x-z plane [deg]")
        _angle_axes(axes[1], tt, s.my[m], s.sy[m], py[m], gy[m], "y-z plane [deg]")
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"pass {pr.index} (Fig. 7.10 style), range >= {pr.min_range_m:.0f} m")
        axes[1].set_xlabel("time in pass [s]")
        fig.tight_layout()
        p1 = out / f"pass_{pr.index}_angles.png"
        _save(fig, p1)
        plt.close(fig)
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        for ax, d, sg, g, e, name in (
            (axes[0], s.mx[m] - px[m], s.sx[m], gx[m], a.expected_deg[0], "x-z plane (pitch)"),
            (axes[1], s.my[m] - py[m], s.sy[m], gy[m], a.expected_deg[1], "y-z plane (roll)"),
        ):
            ax.plot(tt, D(d), "b-" if ax is axes[0] else "g-", lw=0.9)
            ax.plot(tt, D(sg + g), "r:", tt, -D(sg + g), "r:")
            ax.plot(tt, D(sg + g) + e, "r-", tt, -D(sg + g) - e, "r-")
            ax.set_ylabel(f"{name} [deg]")
            ax.grid(alpha=0.3)
        axes[0].set_title(f"pass {pr.index}: measured - predicted (Fig. 7.11 style)")
        axes[1].set_xlabel("time in pass [s]")
        fig.tight_layout()
        p2 = out / f"pass_{pr.index}_difference.png"
        _save(fig, p2)
        plt.close(fig)
        paths["enlarged"] = [p1, p2]
    hp = heading_plot(a, out, plt)
    paths["heading"] = [hp] if hp is not None else []
    return paths


def heading_plot(a: Analysis, out: Path, plt: Any) -> Path | None:
    """``heading.png``: the heading (yaw) difference of each pass that saw
    several beacons (estimate minus beacons, that pass alone) with its K-sigma
    band, beside the flight's fitted yaw bias and its K-sigma band; None when
    no pass saw several beacons (nothing is drawn, an old file is removed)."""
    p = out / "heading.png"
    yd = [(r.index, *r.yaw_diff_deg) for r in a.passes if r.yaw_diff_deg is not None]
    if not yd:
        p.unlink(missing_ok=True)
        return None
    v = a.verdict
    k = v.k_sigma
    idx, val, band = (np.array(c, float) for c in zip(*yd, strict=True))
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.errorbar(idx, val, yerr=band, fmt="o", color="C0", capsize=3, ms=4,
                label=f"pass alone ({k:g}-sigma)")  # fmt: skip
    if "yaw" in v.bias_deg:
        b, s = v.bias_deg["yaw"], v.bias_sigma_deg["yaw"]
        ax.axhline(
            b, color="k", lw=1.0, label=f"flight: {b:+.2f} +/- {k * s:.2f} deg ({k:g}-sigma)"
        )
        ax.axhspan(b - k * s, b + k * s, color="0.8", lw=0)
    ax.axhline(0.0, color="0.4", lw=0.8, ls="--")
    ax.set_xlabel("pass")
    ax.set_ylabel("heading difference [deg]")
    ax.set_title("heading (yaw): estimate minus beacons, per pass")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    _save(fig, p)
    plt.close(fig)
    return p


def _img(p: Path) -> str:
    b64 = base64.b64encode(p.read_bytes()).decode()
    return f'<img alt="{html.escape(p.name)}" src="data:image/png;base64,{b64}" style="max-width:100%">'


def _f(v: Any, nd: int = 3) -> str:
    if isinstance(v, float):
        return "nan" if not np.isfinite(v) else f"{v:.{nd}f}"
    return html.escape(str(v))


def write_html(
    a: Analysis, out: Path, plots: dict[str, list[Path]], inputs: dict[str, Any]
) -> Path:
    al = a.alignment
    rows = []
    for p in a.passes:
        st = p.stats["thesis"]
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{_f(v)}</td>"
                for v in (
                    p.index,
                    p.t0,
                    p.duration_s,
                    p.n,
                    pass_beacons(a, p.index),
                    p.min_range_m,
                    p.sensor_sigma_deg[0],
                    p.link_budget_sigma_deg,
                    p.gps_band_deg["thesis"][0],
                    p.gps_band_deg["thesis"][1],
                    st["x"].mean_deg,
                    st["x"].rms_deg,
                    st["x"].max_abs_deg,
                    st["y"].mean_deg,
                    st["y"].rms_deg,
                    st["y"].max_abs_deg,
                    st["x"].frac_outside_dotted,
                    st["y"].frac_outside_dotted,
                    p.bound_deg["raw"],
                    p.bound_deg["thesis"],
                    p.bound_deg["estimated"],
                )
            )
            + "</tr>"
        )
    head = (
        "pass,t0 [s],duration [s],n,beacons,min range [m],sensor 1σ [deg],link-budget 1σ [deg],GPS band x [deg],GPS band y [deg],"
        "mean dx,RMS dx,max |dx|,mean dy,RMS dy,max |dy|,outside dotted x,outside dotted y,"
        "bound raw [deg],bound thesis [deg],bound estimated [deg]"
    ).split(",")
    settings = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{_f(v)}</td></tr>" for k, v in inputs.items()
    )
    b = a.bound_deg
    v = a.verdict
    bias_cells = ", ".join(
        f"{k} {v.bias_deg[k]:+.3f} &plusmn; {v.bias_sigma_deg[k]:.3f} deg" for k in v.bias_deg
    )
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>ORVS flight validation</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1300px}} table{{border-collapse:collapse;font-size:12px}}
td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}} th{{background:#eee}} .big{{font-size:20px}}
table.verdict td,table.verdict th{{text-align:left;font-size:14px}} img{{height:auto}}</style></head><body>
<h1>ORVS flight validation</h1>
<p class="big verdict">{html.escape(v.text)}</p>
<table class="verdict">
<tr><th>attitude validated</th><td>{html.escape(a.attitude_source)} (position: {html.escape(a.position_source)})</td></tr>
<tr><th>attitude-error bound ({v.k_sigma:g}-sigma)</th><td><b>{v.attitude_error_bound_deg:.2f} deg</b> (roll {v.attitude_error_bound_axes_deg["roll"]:.2f}, pitch {v.attitude_error_bound_axes_deg["pitch"]:.2f})</td></tr>
<tr><th>constant bias (1-sigma)</th><td>{bias_cells}</td></tr>
<tr><th>bias told apart from the GPS</th><td>{"yes" if v.bias_separable else "no: " + html.escape(_hidden_text(v))}</td></tr>
{"".join(f'<tr><th>{ax}</th><td class="axis">{html.escape(t)}</td></tr>' for ax, t in axis_verdicts(v.as_dict()))}
{f"<tr><th>heading per pass</th><td>{html.escape(heading_text(a))}</td></tr>" if heading_text(a) else ""}
<tr><th>within-pass variation</th><td>{max(v.within_pass_variation_deg.values()):.2f} deg (beyond the constant bias; a description, not a bound)</td></tr>
<tr><th>within expected accuracy</th><td>{html.escape(v.within_expected)}</td></tr>
<tr><th>measurements</th><td>{html.escape(in_view_text(a))}</td></tr>
{"".join(f"<tr><th>in view</th><td>{html.escape(t)}</td></tr>" for t in per_beacon_lines(a)) if len(a.per_beacon) > 1 else ""}
</table>
<h2>Other figures (thesis 7.4 comparison; not the verdict)</h2>
<p>Thesis 7.4 method (per-pass most-likely GPS drift removed, fixed {inputs.get("gps.drift_rate_mps", "?")} m/s band): {b["thesis"]:.2f} deg; removing a per-pass offset removes a constant
attitude bias with it, so this figure does not bound the attitude error.
With the jointly fitted drift uncertainty: {b["estimated"]:.2f} deg; GPS as logged: {b["raw"]:.2f} deg.
Time alignment: {html.escape(al.method)}, offset {al.offset_s:.4f} &plusmn; {al.offset_sigma_s * 1e3:.2f} ms,
drift {al.drift_ppm:.2f} &plusmn; {al.drift_sigma_ppm:.2f} ppm.
{a.n_valid} valid of {a.n_measurements} measurements in {len(a.passes)} passes ({a.dropped_runs} short runs dropped).</p>
<h2>Passes (Fig. 7.9 style)</h2>{"".join(_img(p) for p in plots["grid"])}
{"<p>(first grid: the first passes; second grid: the passes with the largest bound among the rest; the table has all)</p>" if len(a.passes) > GRID_ROWS else ""}
<h2>Enlarged pass (Fig. 7.10, 7.11 style)</h2>{"".join(_img(p) for p in plots["enlarged"])}
{"<h2>Heading (yaw) per pass</h2>" + "".join(_img(p) for p in plots.get("heading", [])) if plots.get("heading") else ""}
<h2>Summary per pass (thesis 7.4 comparison; all modes in summary.json)</h2>
<table><tr>{"".join(f"<th>{html.escape(h)}</th>" for h in head)}</tr>{"".join(rows)}</table>
<h2>Inputs and settings</h2><table>{settings}</table>
<h2>Notes</h2><ul>{"".join(f"<li>{html.escape(n)}</li>" for n in a.notes) or "<li>none</li>"}</ul>
<p>Bands: sensor 1σ from the measured SNR (link-budget 1σ at the pass's range beside it);
GPS band = drift rate x pass duration x |d angle / d position| (worst direction);
outer lines a further expected attitude accuracy (x-z: pitch {a.expected_deg[0]} deg, y-z: roll {a.expected_deg[1]} deg;
the grid uses {min(a.expected_deg)} deg for both as Fig. 7.9 does).
Bound per sample |d| + σ + G (d = e + n + g), maximum over the pass and the flight.</p>
</body></html>"""
    path = out / "report.html"
    atomic.write_bytes(path, body)
    return path


def write_json(summary: dict[str, Any], out: Path) -> Path:
    p = out / "summary.json"
    atomic.write_bytes(p, json.dumps(summary, indent=1, default=_json_default))
    return p


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def _hidden_text(v: Any) -> str:
    hid = max(v.k_sigma * v.bias_sigma_deg["roll"], v.k_sigma * v.bias_sigma_deg["pitch"])
    return f"with this GPS a constant bias up to {hid:.2f} deg cannot be told from a GPS offset"


def in_view_text(a: Analysis) -> str:
    """How many measurements were usable, and why a few percent is normal."""
    n_used = len(a.samples.t)
    frac = 100.0 * n_used / max(a.n_measurements, 1)
    ids = sorted(a.per_beacon)
    if len(ids) > 1:
        of = f" of beacons {', '.join(map(str, ids))}"
        why = "each beacon is"
    else:
        of = f" of beacon {ids[0]}" if ids else ""
        why = "the beacon is"
    return (
        f"{n_used} of {a.n_measurements} measurements{of} used ({frac:.1f} %), {a.n_valid} valid, "
        f"in {len(a.passes)} passes: {why} in the sensor's view only while the aircraft "
        "passes over it, so a few percent of a flight is normal"
    )


def per_beacon_lines(a: Analysis) -> list[str]:
    """One line per surveyed beacon: its measurements used, valid and in all,
    and the passes that saw it."""
    return [
        f"beacon {i}: {c['used']} of {c['measurements']} measurements used "
        f"({100.0 * c['used'] / max(c['measurements'], 1):.1f} %), {c['valid']} valid, "
        f"in {c['passes']} of {len(a.passes)} passes"
        for i, c in sorted(a.per_beacon.items())
    ]


def pass_beacons(a: Analysis, index: int) -> str:
    """The surveyed ids of the beacons pass ``index`` saw, e.g. "1 2 3 4"."""
    b = a.samples.beacon_id
    if b is None:
        return ""
    return " ".join(map(str, np.unique(b[a.samples.pass_id == index]).tolist()))


def axis_verdicts(v: dict[str, Any]) -> list[tuple[str, str]]:
    """The headline per axis (roll, pitch, yaw) from a verdict
    (:meth:`orvs_validate.bound.Verdict.as_dict`, as in summary.json): validated
    to +/- K sigma where the layout and the GPS tell the axis's constant error
    from a GPS offset, otherwise the size it cannot be told from, and yaw "not
    observed" where the verdict leaves it out."""
    k = float(v["k_sigma"])
    sep = v.get("bias_separable_axes") or {}
    out = []
    for ax in ("roll", "pitch", "yaw"):
        if ax not in v["bias_deg"]:
            out.append((ax, "not observed with this beacon layout and flight"))
            continue
        b, s = v["bias_deg"][ax], v["bias_sigma_deg"][ax]
        if sep.get(ax, v["bias_separable"] and ax != "yaw"):
            out.append((ax, f"validated: the estimate's constant {ax} error is {b:+.2f} deg, "
                            f"within +/- {k * s:.2f} deg ({k:g}-sigma)"))  # fmt: skip
        else:
            out.append((ax, f"cannot be told from the GPS: a constant {ax} error up to "
                            f"{k * s:.2f} deg ({k:g}-sigma) looks like a GPS offset "
                            f"(fitted {b:+.2f} +/- {s:.2f} deg)"))  # fmt: skip
    return out


def heading_text(a: Analysis) -> str:
    """The heading (yaw) difference per pass with its band, where the pass saw
    several beacons (empty otherwise)."""
    yd = [(p.index, p.yaw_diff_deg) for p in a.passes if p.yaw_diff_deg is not None]
    if not yd:
        return ""
    k = a.verdict.k_sigma
    return (
        f"heading difference per pass (estimate minus beacons, {k:g}-sigma band) [deg]: "
        + ", ".join(f"{i}: {v:+.2f} +/- {b:.2f}" for i, (v, b) in yd)
    )


def text_summary(a: Analysis, paths: dict[str, Any]) -> str:
    al = a.alignment
    v = a.verdict
    lines = [
        f"VERDICT ({a.attitude_source}): {v.text}",
        *(f"  {ax}: {t}" for ax, t in axis_verdicts(v.as_dict())),
        f"measurements: {in_view_text(a)}",
        *(f"  {t}" for t in (per_beacon_lines(a) if len(a.per_beacon) > 1 else [])),
        f"time alignment: {al.method}  offset {al.offset_s:.4f} s +/- {al.offset_sigma_s * 1e3:.2f} ms  "
        f"drift {al.drift_ppm:.2f} +/- {al.drift_sigma_ppm:.2f} ppm",
        f"attitude: {a.attitude_source}   position: {a.position_source}",
        "-- other figures: thesis 7.4 comparison per pass (not the verdict) --",
        "pass   t0[s]  dur[s]    n  range[m]  RMS dx  RMS dy  raw/raw-fixed-band/thesis/est [deg]",
    ]
    show = a.passes if len(a.passes) <= 12 else a.passes[:12]
    for p in show:
        st = p.stats["thesis"]
        lines.append(
            f"{p.index:4d} {p.t0:7.1f} {p.duration_s:6.1f} {p.n:5d} {p.min_range_m:8.1f}  {st['x'].rms_deg:6.3f}  {st['y'].rms_deg:6.3f}  "
            + "/".join(f"{p.bound_deg[m]:.2f}" for m in MODES)
        )
    if len(a.passes) > len(show):
        lines.append(f"... {len(a.passes) - len(show)} more passes in summary.json")
    yd = heading_text(a)
    if yd:
        lines.append(yd)
    b = a.bound_deg
    lines += [
        f"thesis 7.4 figure: {b['thesis']:.2f} deg (per-pass GPS offset removed: a constant bias goes with it); "
        f"{b['estimated']:.2f} deg (fitted drift uncertainty), {b['raw']:.2f} deg (GPS as logged)",
    ]
    lines += [f"note: {n}" for n in a.notes]
    lines += [f"{k}: {v}" for k, v in paths.items()]
    return "\n".join(lines)
