"""The campaign report: ``campaign.json``, ``campaign.html`` and its PNGs.

- a table of per-flight verdicts: roll / pitch / yaw bias with its 1-sigma
  uncertainty, the sound attitude-error bound, whether the bias is told apart
  from the GPS, whether the estimate is within its expected accuracy, passes
  and valid measurements, the GPS grade, the metadata (date, airframe,
  firmware), the injected bias where the manifest gives it (synthetic
  campaigns), and a link to the flight's own report;
- the flights that failed, and why (the error of each);
- ``campaign_bias_date.png``: recovered roll and pitch bias (error bars
  k-sigma, k of the verdict) and the attitude-error bound against flight date;
- ``campaign_bias_meta.png``: the same biases against airframe, firmware and
  GPS grade, with the group means;
- per-group statistics.

The fields come from each flight's ``verdict`` block (summary.json, issue
11); a summary without one gives its bias fields and the thesis 7.4 figure,
and the report says which it used. The page carries a small load-time
self-check (images decoded, elements wider than the page) in ``<body>``
attributes that the rendering test reads. Units: degrees.
"""

from __future__ import annotations

import datetime as dt
import html
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

K_DEFAULT = 3.0
PLOT_DATE = "campaign_bias_date.png"
PLOT_META = "campaign_bias_meta.png"
MARKERS = "osD^vP*X"
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def write(obj: dict[str, Any], out: Path) -> dict[str, str]:
    """Write the three outputs atomically; returns their paths."""
    from orvs.atomic import write_bytes

    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, data in (
        (PLOT_DATE, plot_by_date(obj)),
        (PLOT_META, plot_by_meta(obj)),
    ):
        write_bytes(out / name, data)
        paths[name.removesuffix(".png")] = str(out / name)
    write_bytes(out / "campaign.html", page(obj))
    paths["html"] = str(out / "campaign.html")
    write_bytes(out / "campaign.json", json.dumps(obj, indent=1, allow_nan=False) + "\n")
    paths["json"] = str(out / "campaign.json")
    return paths


# ---- numbers of a row ---------------------------------------------------------------------


def _ax(r: dict[str, Any], key: str, ax: str) -> float | None:
    d = r.get("verdict", {}).get(key)
    v = d.get(ax) if isinstance(d, dict) else None
    return float(v) if isinstance(v, int | float) else None


def _k(r: dict[str, Any]) -> float:
    k = r.get("verdict", {}).get("k_sigma")
    return float(k) if isinstance(k, int | float) else K_DEFAULT


def _bound(r: dict[str, Any]) -> float | None:
    v = r.get("verdict", {})
    b = v.get("attitude_error_bound_deg")
    return float(b) if isinstance(b, int | float) else None


def _separable(r: dict[str, Any]) -> bool:
    return r.get("verdict", {}).get("bias_separable") is True


def _limits(rows: list[dict[str, Any]], axis: str) -> tuple[float, float] | None:
    """y-limits that show the flights whose bias is told apart from the GPS
    (bias +/- k sigma, and the injected truth), padded; None (autoscale) when
    no flight is separable. A flight whose bias the GPS hides has error bars
    of degrees that would flatten every other flight onto one line."""
    lo, hi = [], []
    for r in rows:
        t = (r.get("truth") or {}).get(f"bias_{axis}_deg")
        if isinstance(t, int | float):
            lo.append(float(t))
            hi.append(float(t))
        b, s = _ax(r, "bias_deg", axis), _ax(r, "bias_sigma_deg", axis)
        if b is None or not _separable(r):
            continue
        e = _k(r) * (s or 0.0)
        lo.append(b - e)
        hi.append(b + e)
    if not any(_separable(r) for r in rows):
        return None
    pad = max(0.25, 0.1 * (max(hi) - min(lo)))
    return min(lo) - pad, max(hi) + pad


def _date(r: dict[str, Any]) -> dt.date | None:
    d = r.get("date")
    return dt.date.fromisoformat(d) if isinstance(d, str) else None


def _fmt(v: float | None, sig: float | None = None, signed: bool = True) -> str:
    if v is None:
        return "&ndash;"
    s = f"{v:+.2f}" if signed else f"{v:.2f}"
    return s + (f" &plusmn; {sig:.2f}" if sig is not None else "")


# ---- plots ----------------------------------------------------------------------------------


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def _style(values: list[str], palette: Any) -> dict[str, Any]:
    return {v: palette[i % len(palette)] for i, v in enumerate(sorted(set(values)))}


def _point(
    ax: Any,
    x: Any,
    b: float,
    s: float | None,
    r: dict[str, Any],
    lim: tuple[float, float] | None,
    marker: str,
    colour: str,
    ms: float,
    label: str | None,
) -> None:
    """One flight's bias: filled with its k-sigma error bar where the bias is
    told apart from the GPS; hollow without the bar (degrees wide) where it
    is not, and as a triangle on the edge when off the scale."""
    if _separable(r) or lim is None:
        ax.errorbar([x], [b], yerr=[_k(r) * s] if s is not None else None, fmt=marker,
                    color=colour, ms=ms, capsize=3, label=label,
                    mfc=colour if _separable(r) else "white")  # fmt: skip
        return
    m = marker
    y = b
    if b < lim[0]:
        m, y = "v", lim[0]
    elif b > lim[1]:
        m, y = "^", lim[1]
    ax.plot([x], [y], m, color=colour, mfc="white", ms=ms, label=label, clip_on=False)


def plot_by_date(obj: dict[str, Any]) -> bytes:
    """Roll bias, pitch bias (error bars k sigma) and the attitude-error bound
    against flight date (flight order where dates are missing); marker per
    airframe, colour per firmware, hollow where the bias is not told apart
    from the GPS (the y-scale follows the others; such a flight may sit on
    the edge, its error bar clipped), injected bias as black crosses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = obj["flights"]
    fig, axs = plt.subplots(3, 1, figsize=(11, 8.4), sharex=True, constrained_layout=True)
    dated = bool(rows) and all(_date(r) for r in rows)
    xs = [_date(r) if dated else i + 1 for i, r in enumerate(rows)]
    mk = _style([str(r.get("airframe")) for r in rows], MARKERS)
    col = _style([str(r.get("firmware")) for r in rows], COLOURS)
    seen: set[tuple[str, str]] = set()
    for x, r in zip(xs, rows, strict=True):
        a, f = str(r.get("airframe")), str(r.get("firmware"))
        seen.add((a, f))
        for ax, axis in zip(axs[:2], ("roll", "pitch"), strict=True):
            b, s = _ax(r, "bias_deg", axis), _ax(r, "bias_sigma_deg", axis)
            if b is None:
                continue
            _point(ax, x, b, s, r, _limits(rows, axis), mk[a], col[f], 6, None)
            t = (r.get("truth") or {}).get(f"bias_{axis}_deg")
            if isinstance(t, int | float):
                ax.plot([x], [t], "x", color="k", ms=7)
        bd = _bound(r)
        if bd is not None:
            axs[2].plot([x], [bd], mk[a], color=col[f], ms=6)
    for a, f in sorted(seen):  # the legend: one filled marker per airframe and firmware
        axs[0].plot([], [], mk[a], color=col[f], ms=6, label=f"{a}, fw {f}")
    if any(not _separable(r) for r in rows):
        axs[0].plot([], [], "o", color="0.4", mfc="white", ms=6, label="bias hidden by the GPS")
    if any(isinstance((r.get("truth") or {}).get("bias_roll_deg"), int | float) for r in rows):
        axs[0].plot([], [], "x", color="k", label="injected (manifest truth)")
    for ax, axis in zip(axs[:2], ("roll", "pitch"), strict=True):
        lim = _limits(rows, axis)
        if lim is not None:
            ax.set_ylim(*lim)
    axs[0].set_ylabel("roll bias [deg]")
    axs[1].set_ylabel("pitch bias [deg]")
    axs[2].set_ylabel("attitude-error bound [deg]")
    axs[2].set_xlabel("flight date" if dated else "flight (order in the campaign; no dates given)")
    k = _k(rows[0]) if rows else K_DEFAULT
    axs[0].set_title(
        f"recovered constant bias, error bars {k:g} sigma; hollow: not told apart from the GPS "
        "(triangle: off the scale)",
        fontsize=10,
    )
    for ax in axs:
        ax.grid(True, alpha=0.3)
    if rows:
        fig.legend(loc="outside upper center", fontsize=8, ncol=5)
    else:
        axs[0].text(0.5, 0.5, "no flight validated", ha="center", transform=axs[0].transAxes)
    if dated:
        fig.autofmt_xdate()
    return _png(fig)


def plot_by_meta(obj: dict[str, Any]) -> bytes:
    """Roll and pitch bias against airframe, firmware and GPS grade: each
    flight (error bar k sigma, jittered; hollow where not told apart from the
    GPS) and the group's inverse-variance weighted mean (a bar)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = obj["flights"]
    keys = ("airframe", "firmware", "gps_grade")
    fig, axs = plt.subplots(2, 3, figsize=(11, 6.4), sharey="row", constrained_layout=True)
    rng = np.random.default_rng(0)  # jitter only
    for j, key in enumerate(keys):
        cats = sorted({str(r.get(key)) for r in rows})
        for i, axis in enumerate(("roll", "pitch")):
            ax = axs[i, j]
            for c, cat in enumerate(cats):
                rs = [r for r in rows if str(r.get(key)) == cat]
                bs = []
                for r in rs:
                    b, s = _ax(r, "bias_deg", axis), _ax(r, "bias_sigma_deg", axis)
                    if b is None:
                        continue
                    if s:
                        bs.append((b, s))
                    _point(ax, c + rng.uniform(-0.15, 0.15), b, s, r, _limits(rows, axis),
                           "o", COLOURS[c % len(COLOURS)], 4, None)  # fmt: skip
                if bs:
                    w = np.array([1.0 / e**2 for _, e in bs])
                    m = float(np.sum(w * np.array([b for b, _ in bs])) / np.sum(w))
                    ax.hlines(m, c - 0.3, c + 0.3, color="k", lw=2)
                    ax.annotate(f"{m:+.2f}", (c + 0.32, m), fontsize=8, va="center")
            lim = _limits(rows, axis)
            if lim is not None:
                ax.set_ylim(*lim)
            ax.set_xticks(range(len(cats)), cats, fontsize=8)
            ax.set_xlim(-0.6, max(len(cats) - 0.4, 0.6))
            ax.grid(True, axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel(f"{axis} bias [deg]")
            if i == 0:
                ax.set_title(f"by {key.replace('_', ' ')} (bar: weighted mean)", fontsize=10)
    return _png(fig)


# ---- the page -------------------------------------------------------------------------------

_CSS = """
body{font-family:sans-serif;margin:16px;max-width:1180px;color:#222}
h1{font-size:22px;margin:4px 0} h2{font-size:17px;margin:18px 0 6px}
table{border-collapse:collapse;font-size:12px;margin:4px 0;table-layout:auto;max-width:100%}
td,th{border:1px solid #bbb;padding:2px 4px;text-align:right;white-space:nowrap}
th{background:#eee;white-space:normal;vertical-align:bottom} td.l,th.l{text-align:left}
td.err{white-space:normal;text-align:left;max-width:640px;word-break:break-word}
.no{color:#b00;font-weight:bold} .yes{color:#070} .und{color:#a60}
.big{font-size:15px} .note{font-size:12px;color:#555;max-width:1100px}
img{max-width:100%;height:auto;display:block;margin:6px 0}
"""

# Load-time self-check for the rendering test: images decoded, elements wider
# than the page. Invisible; changes nothing.
_SELF_CHECK = """<script>
window.addEventListener('load', function () {
  var im = Array.prototype.slice.call(document.images);
  var ok = im.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  var w = document.documentElement.clientWidth, wide = [];
  document.querySelectorAll('table,img,p,h1,h2').forEach(function (e) {
    if (e.getBoundingClientRect().right > w + 1) wide.push(e.tagName + (e.id ? '#' + e.id : ''));
  });
  document.body.setAttribute('data-images', ok + '/' + im.length);
  document.body.setAttribute('data-overflow', wide.join(',') || 'none');
});
</script>"""


def _yes_no(v: Any) -> str:
    if v is True or v == "yes":
        return '<span class="yes">yes</span>'
    if v is False or v == "no":
        return '<span class="no">no</span>'
    if v is None:
        return "&ndash;"
    return f'<span class="und">{html.escape(str(v))}</span>'


def _flight_table(rows: list[dict[str, Any]]) -> str:
    truth = any(r.get("truth") for r in rows)
    head = [
        ("flight", "l"), ("date", "l"), ("airframe", "l"), ("firmware", "l"), ("GPS", "l"),
        ("roll bias &plusmn; 1&sigma;", ""), ("pitch bias &plusmn; 1&sigma;", ""),
        ("yaw bias &plusmn; 1&sigma;", ""),
    ]  # fmt: skip
    if truth:
        head += [("injected roll / pitch", "")]
    head += [
        ("error bound", ""), ("bias told from GPS", "l"), ("within expected", "l"),
        ("passes", ""), ("valid", ""), ("report", "l"),
    ]  # fmt: skip
    out = ['<table id="flights"><tr>']
    out += [f'<th class="{c}">{h}</th>' for h, c in head]
    out.append("</tr>")
    for r in rows:
        v = r.get("verdict", {})
        cells = [
            (html.escape(r["name"]), "l"),
            (html.escape(str(r.get("date") or "")), "l"),
            (html.escape(str(r.get("airframe") or "")), "l"),
            (html.escape(str(r.get("firmware") or "")), "l"),
            (html.escape(str(r.get("gps_grade") or "")), "l"),
        ]
        for axis in ("roll", "pitch", "yaw"):
            cells.append((_fmt(_ax(r, "bias_deg", axis), _ax(r, "bias_sigma_deg", axis)), ""))
        if truth:
            t = r.get("truth") or {}
            tr, tp = t.get("bias_roll_deg"), t.get("bias_pitch_deg")
            cells.append((f"{_fmt(tr)} / {_fmt(tp)}", ""))
        bd = _bound(r)
        if bd is None and v.get("thesis_figure_deg") is not None:
            bcell = f"({v['thesis_figure_deg']:.2f} thesis 7.4)"
        else:
            bcell = _fmt(bd, signed=False)
        cells += [
            (bcell, ""),
            (_yes_no(v.get("bias_separable")), "l"),
            (_yes_no(v.get("within_expected")), "l"),
            (str(r.get("n_passes") if r.get("n_passes") is not None else "&ndash;"), ""),
            (
                f"{r.get('n_valid')}/{r.get('n_measurements')}"
                if r.get("n_valid") is not None
                else "&ndash;",
                "",
            ),
            (f'<a href="{html.escape(r["report"])}">report</a>', "l"),
        ]
        title = html.escape(str(v.get("text") or ""), quote=True)
        out.append(
            f'<tr title="{title}">'
            + "".join(f'<td class="{c}">{x}</td>' for x, c in cells)
            + "</tr>"
        )
    out.append("</table>")
    return "".join(out)


def _failed_table(failed: list[dict[str, Any]]) -> str:
    if not failed:
        return "<p>None: every flight was validated.</p>"
    out = ['<table id="failed"><tr><th class="l">flight</th><th class="l">log</th>'
           '<th class="l">date</th><th class="l">why</th></tr>']  # fmt: skip
    for f in failed:
        out.append(
            f'<tr><td class="l">{html.escape(f["name"])}</td><td class="l">{html.escape(str(f["log"]))}</td>'
            f'<td class="l">{html.escape(str(f.get("date") or ""))}</td>'
            f'<td class="err">{html.escape(str(f.get("error")))}</td></tr>'
        )
    out.append("</table>")
    return "".join(out)


def _groups_table(groups: dict[str, Any]) -> str:
    out = ['<table id="groups"><tr><th class="l">by</th><th class="l">group</th><th>flights</th>'
           "<th>bias told from GPS</th><th>roll bias: weighted mean &plusmn; 1&sigma; "
           "(spread of the told)</th><th>pitch bias: weighted mean &plusmn; 1&sigma; "
           "(spread of the told)</th></tr>"]  # fmt: skip
    for key, gs in groups.items():
        for name, g in gs.items():
            cols = []
            for ax in ("roll", "pitch"):
                m, e = g.get(f"{ax}_bias_mean_deg"), g.get(f"{ax}_bias_mean_sigma_deg")
                sd = g.get(f"{ax}_bias_sd_separable_deg")
                cols.append(_fmt(m, e) + (f" ({sd:.2f})" if sd is not None else ""))
            out.append(
                f'<tr><td class="l">{html.escape(key.replace("_", " "))}</td>'
                f'<td class="l">{html.escape(name)}</td><td>{g["flights"]}</td>'
                f"<td>{g.get('separable_flights', 0)}</td><td>{cols[0]}</td><td>{cols[1]}</td></tr>"
            )
    out.append("</table>")
    return "".join(out)


def page(obj: dict[str, Any]) -> str:
    rows, failed = obj["flights"], obj["failed"]
    src = obj.get("fields_source") or []
    if src == ["verdict"]:
        src_note = (
            "Figures from each flight's verdict (summary.json <code>verdict</code>): the bound is "
            "the sound bound on the absolute roll/pitch attitude error; the bias is the constant "
            "part with its 1-sigma uncertainty."
        )
    elif src:
        src_note = (
            "Some summaries have no verdict block: for those the bias fields of the summary and "
            "the thesis 7.4 figure (a comparison that removes per-pass GPS offsets, not a bound on "
            f"a constant bias) are shown. Sources: {html.escape(', '.join(src))}."
        )
    else:
        src_note = ""
    partial = (
        '<p class="big no">PARTIAL: the run was interrupted; rerun the same command to finish '
        "(finished flights are kept).</p>"
        if obj.get("partial")
        else ""
    )
    run = obj.get("run", {})
    run_line = ""
    if run:
        run_line = (
            f"{run.get('ran', 0)} flights validated in this run, {run.get('from_results', 0)} taken "
            f"from the results folder; {run.get('elapsed_s', 0.0):.0f} s on {run.get('workers', 0)} "
            f"workers ({html.escape(str(run.get('scheduler')))})."
        )
    head = (
        f"{obj['n_validated']} of {obj['n_flights']} flights validated, {obj['n_failed']} failed."
    )
    return f"""<!DOCTYPE html><html><head><meta charset="utf-8">
<title>ORVS campaign: {html.escape(obj["campaign"])}</title><style>{_CSS}</style></head><body>
<h1>ORVS validation campaign: {html.escape(obj["campaign"])}</h1>
{partial}<p class="big">{head}</p>
<p class="note">{src_note} {run_line}</p>
<h2>Flights</h2>
{_flight_table(rows)}
<p class="note">Hover a row for the flight's verdict in words; "report" opens its own validation report.</p>
<h2>Failed flights</h2>
{_failed_table(failed)}
<h2>Bias against date</h2>
<img src="{PLOT_DATE}" alt="roll and pitch bias and bound against flight date" width="990">
<h2>Bias against airframe, firmware and GPS grade</h2>
<img src="{PLOT_META}" alt="bias against metadata" width="990">
<h2>Groups</h2>
{_groups_table(obj.get("groups", {}))}
{_SELF_CHECK}
</body></html>
"""
