"""Two beacons through the C core: distance, crosstalk, heading against its bound.

``orvs link-budget bench --beacons 2`` (issue 14, "Targets"). Every DSP figure
goes through the firmware core (``orvs.dsp``: ``lockin_multi`` for the joint
fit of both beacons per axis, ``caltable_lookup`` for the angles,
``pair_distance`` = ``orvs_los_pair_distance``); windows come from the
time-domain model (:func:`link_budget.multibeacon.synth_windows`) on the core's
simultaneous schedule, with the acquisition's beacon_hz the lowest beacon so a
window is two of its whole periods (core/README.md, "Several beacons").

Scene (the issue's): a pair of one preset (default B, 2 W, 95 deg beam: the
wide ground beacon) ``baseline`` apart along the sensor's x axis, the sensor
``height`` above their midpoint looking down, so the beacons are at
(-+atan(b / 2h), 0) and the distance to the midpoint is h. The beacons run the
board's ``[beacon_plans]`` plan at the host port's rate (the simulations
sample as the host port; :func:`link_budget.multibeacon.plan_frequencies`),
their clocks offset within the plan's tolerance (crystal, ``[beacon_clock]``).
The fit is given each beacon's true frequency, what a converged per-beacon
frequency tracker gives (the offset of a crystal is constant over a flight);
given the plan's nominal frequencies instead (no tracking), the strong
beacon's harmonic h sits h x offset off the fitted line and crystal clocks
leave ~0.017 deg of crosstalk (``crosstalk_untracked_deg``): the core must
track each beacon's frequency.

Calibration. The model's PSD compresses the ratio toward the electrodes
(``[nonlinearity]``): through the nominal lens model 7.13 deg reads 7.02 deg
and the pair's distance 1.5 % long (40.62 m for 40 m, noise-free). A sensor carries a calibration table
(orvs_cal); here it is the model's own PSD map inverted
(:func:`link_budget.timedomain.psd_angles`) on a 65 x 65 grid of ratios,
looked up by the core, so what remains of the calibration is its bilinear
interpolation (< 0.001 deg).

Figures (all per 50 Hz measurement, one window each):

- ``pair_distance_error_percent``: |mean of the core's distance / truth - 1|;
- ``crosstalk_deg``: beacon 1 (weak) alone, then with beacon 2 at 10x its power,
  noise off, random phases and clock offsets within the tolerance: the
  largest change of beacon 1's angles through the core (both fits given both
  frequencies, so the change is the neighbour's light alone);
  ``crosstalk_sigma_ratio``: beacon 1's angle spread with the neighbour at 10x
  (both fitted) over the one-beacon fit of beacon 1 alone, noise on with the
  same draws (jitter off);
- ``heading_gap_to_bound_db``: 20 log10 of the heading spread (direction of the
  image baseline, :func:`link_budget.pairgeom.image_heading_rad`) over its
  Cramer-Rao bound: :func:`link_budget.pairgeom.pair_bound` of each beacon's
  per-axis CRB (:func:`link_budget.crb.window_bound`, that beacon alone in the
  frame's samples: over the locked plan's window the beacons are orthogonal,
  and the neighbour costs the fit nothing measurable, ``crosstalk_sigma_ratio``
  ~1, so each beacon's own bound stands for the joint one). The bound counts every sample
  the acquisition takes; the core fits two whole periods of them (48 of 51 per
  channel: 0.26 dB of the gap).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from link_budget.frontend import FrontEnd
from link_budget.timedomain import model_caltable
from orvs.errors import OrvsError

ArrayF = npt.NDArray[np.float64]

PAIR_BEACON = "B"
HEIGHT_M = 40.0
BASELINE_M = 10.0
BENCH_VARIANT = "excess"  # as the one-beacon bench (link_budget.bench)
FRAME_PERIOD_NS = 20_000_000  # one window per 50 Hz output
FRAME_JITTER_NS = 1_000_000  # frames 20 .. 21 ms apart (as link_budget.sweep.phase_floor)
CRB_FRAMES = 8  # frames whose bound is averaged (pair_measurements)
# crosstalk scene (as tests/fw_core/test_multibeacon.py): beacon 1 weak, beacon 2 at
# 10x, their sum on stage 3 so no stage fallback muddles the comparison
CROSSTALK_WEAK_W_M2 = 0.02e-3
SIGMA_WEAK_W_M2 = 0.06e-3
POWER_RATIO = 10.0
CLOCKS = ("crystal", "rc")  # [beacon_clock] frequency_tolerance / rc_frequency_tolerance


@dataclass(frozen=True)
class PairScene:
    """The pair at nadir: beacon preset, height and baseline [m]; angles [rad]
    (ax1, ay1, ax2, ay2), slant range [m] and power density [W/m^2] per beacon."""

    beacon: str
    height_m: float
    baseline_m: float
    angles_rad: tuple[float, float, float, float]
    range_m: float
    power_density_w_m2: float

    @property
    def distance_m(self) -> float:
        """True distance to the baseline's midpoint [m] (what the pair measures)."""
        return self.height_m


def pair_scene(
    fe: FrontEnd,
    beacon: str = PAIR_BEACON,
    height_m: float = HEIGHT_M,
    baseline_m: float = BASELINE_M,
) -> PairScene:
    from link_budget.analytic import power_density
    from link_budget.pairgeom import nadir_pair_angles

    if beacon not in fe.beacons:
        raise OrvsError(f"beacon {beacon!r}: expected one of {sorted(fe.beacons)} ([beacons.*])")
    ang = nadir_pair_angles(height_m, baseline_m)
    rng = math.hypot(height_m, baseline_m / 2.0)
    a = (float(ang[0]), float(ang[1]), float(ang[2]), float(ang[3]))
    return PairScene(
        beacon, height_m, baseline_m, a, rng, float(power_density(fe.beacons[beacon], rng))
    )


def clock_tolerance(fe: FrontEnd, clock: str) -> float:
    """The beacons' clock offset bound [fraction]: ``crystal`` (the plans'
    requirement) or ``rc`` (the named alternative) of ``[beacon_clock]``."""
    if clock not in CLOCKS:
        raise OrvsError(f"beacon clock {clock!r}: expected one of {list(CLOCKS)}")
    bc = fe.beacon_clock
    return bc.frequency_tolerance if clock == "crystal" else bc.rc_frequency_tolerance


def core_ratios(fe: FrontEnd, frames: Sequence[Any], freqs_hz: Sequence[float]) -> ArrayF:
    """Per frame and beacon the ratios (Xm, Ym) from the core's joint fit
    (``orvs.dsp.lockin_multi`` on each axis's pair, the stage the core's plan
    chose, the stage-2 pair where stage 3 clipped); NaN where both clip.
    Shape (frames, beacons, 2)."""
    from link_budget.multibeacon import _axis_channels
    from link_budget.sweep import _dsp

    dsp = _dsp()
    out = np.full((len(frames), len(freqs_hz), 2), np.nan)
    for i, w in enumerate(frames):
        cf = w.to_core()
        for k, pair in enumerate(_axis_channels(w, fe).values()):
            if pair is None:
                continue
            est, _ = dsp.lockin_multi(cf, pair[0], pair[1], list(freqs_hz))
            for b, e in enumerate(est):
                s = float(e.amp[0]) + float(e.amp[1])
                if s != 0.0:
                    out[i, b, k] = (float(e.amp[0]) - float(e.amp[1])) / s
    return out


def core_angles(ratios: ArrayF, table: bytes) -> ArrayF:
    """Angles [rad] from ratios (..., 2) through the core's calibration lookup
    (``orvs.dsp.caltable_lookup``); NaN where a ratio is NaN or out of range."""
    from link_budget.sweep import _dsp

    dsp = _dsp()
    r = np.asarray(ratios, dtype=float)
    ok = np.isfinite(r).all(axis=-1)
    out = np.full(r.shape, np.nan)
    if ok.any():
        ax, ay, st = dsp.caltable_lookup(table, r[ok][:, 0], r[ok][:, 1])
        a = np.stack([ax, ay], axis=-1).astype(float)
        a[st != 0] = np.nan
        out[ok] = a
    return out


def _specs(
    freqs: Sequence[float],
    powers: Sequence[float],
    dirs: Sequence[tuple[float, float]],
    rng: np.random.Generator,
    tol: float,
) -> list[Any]:
    from link_budget.multibeacon import BeaconSpec

    off = rng.uniform(-tol, tol, len(freqs))
    ph = rng.uniform(0.0, 2 * math.pi, len(freqs))
    return [
        BeaconSpec(b, f, p, d[0], d[1], float(off[b]), float(ph[b]))
        for b, (f, p, d) in enumerate(zip(freqs, powers, dirs, strict=True))
    ]


def _dirs(scene: PairScene) -> list[tuple[float, float]]:
    a = scene.angles_rad
    return [(a[0], a[1]), (a[2], a[3])]


LOOP_SETTLE = 30  # frames before the loop's figures count: tracking, noise smoothing


def loop_core(fe: FrontEnd, freqs: Sequence[float], tolerance: float, table: bytes) -> Any | None:
    """The core's several-beacon measurement loop (``orvs.dsp.Core`` with a beacon
    table: ids 1, 2, ... at ``freqs``, the clocks' ``tolerance`` as its tracking
    range; simultaneous plan, lock-in, one window per output) with the
    calibration ``table`` loaded; None when the core refuses the table (a plan
    whose window would not fit its buffer, e.g. the free 1 / 2 kHz plan)."""
    from link_budget.sweep import _dsp

    dsp = _dsp()
    try:
        cfg = dsp.CoreConfig.default().replace(
            plan=dsp.Plan.SIMULTANEOUS,
            estimator=dsp.Estimator.LOCKIN,
            windows_averaged=1,
            beacons=dsp.BeaconTable(
                tuple(range(1, len(freqs) + 1)), tuple(float(f) for f in freqs), tolerance
            ),
        )
    except OrvsError:
        return None
    return dsp.Core(cfg, table=table)


def _acquisition(
    fe: FrontEnd, freqs: Sequence[float], tolerance: float, table: bytes
) -> dict[str, Any]:
    """synth_windows keywords for the frames of a plan: the loop's own acquisition
    when the core takes the table, else the one-beacon simultaneous plan at the
    lowest beacon (two of its periods)."""
    core = loop_core(fe, freqs, tolerance, table)
    return {"core": core} if core is not None else {"core_beacon_hz": min(freqs)}


def pair_measurements(
    fe: FrontEnd,
    scene: PairScene,
    freqs: Sequence[float],
    *,
    n_frames: int,
    tolerance: float,
    seed: int,
    variant: str = BENCH_VARIANT,
    table: bytes | None = None,
) -> dict[str, Any]:
    """The pair through the core, noise on: per frame and beacon the core's angles
    [rad], per frame its distance [m] (``orvs.dsp.pair_distance``) and heading
    [rad]; the truth (angles, distance); the Cramer-Rao bound per beacon and axis
    [rad] in the frames' samples (module docstring). The angles are the core's
    several-beacon measurement loop's (:func:`loop_core`: its own acquisition,
    stage choice, frequency tracking, calibration lookup; invalid or before
    :data:`LOOP_SETTLE` frames: NaN), with its reported sigmas; where the core
    refuses the table, the joint fit's (``lockin_multi`` at the true
    frequencies, then the lookup) on the one-beacon plan's frames."""
    from link_budget.crb import window_bound
    from link_budget.multibeacon import synth_windows
    from link_budget.pairgeom import image_heading_rad
    from link_budget.sweep import _dsp
    from link_budget.timedomain import FrontEndModel

    dsp = _dsp()
    rng = np.random.default_rng(seed)
    sp = _specs(freqs, [scene.power_density_w_m2] * 2, _dirs(scene), rng, tolerance)
    table = model_caltable(fe) if table is None else table
    acq = _acquisition(fe, freqs, tolerance, table)
    loop = "core" in acq
    settle = LOOP_SETTLE if loop else 1  # the one-beacon plan: its stage settling
    ms: list[Any] = []
    frames, truth = synth_windows(
        fe,
        sp,
        n_frames=n_frames + settle,
        seed=seed,
        variant=variant,
        frame_period_ns=FRAME_PERIOD_NS,
        frame_jitter_ns=FRAME_JITTER_NS,
        measurements=ms,
        **acq,
    )
    frames, truth, ms = frames[settle:], truth[settle:], ms[settle:]
    reported = np.full((len(frames), 2, 2), np.nan)
    if loop:
        from orvs import status

        mask = status.invalid_mask()
        ang = np.full((len(frames), 2, 2), np.nan)
        for i, row in enumerate(ms):
            for m in row:
                b = int(m.beacon_id) - 1
                if 0 <= b < 2 and not int(m.status) & mask:
                    ang[i, b] = (m.angle_x, m.angle_y)
                    reported[i, b] = (m.sigma_x, m.sigma_y)
    else:
        tracked = [s.true_frequency_hz for s in sp]
        ang = core_angles(core_ratios(fe, frames, tracked), table)  # (frames, 2, 2)
    flat = ang.reshape(len(frames), 4)
    dist = np.array(
        [
            dsp.pair_distance(*row, scene.baseline_m) if np.isfinite(row).all() else np.nan
            for row in flat
        ]
    )
    heading = image_heading_rad(flat)
    # the bound: each beacon alone, in the frames' own samples; its variance averaged
    # over CRB_FRAMES frames, since the window's information depends on where the
    # square wave's edges fall between samples (the beacon's phase), which changes
    # from frame to frame as the measured spread does
    var = np.zeros((2, 2))
    picks = np.linspace(0, len(frames) - 1, min(CRB_FRAMES, len(frames))).round().astype(int)
    for b, s in enumerate(sp):
        model = FrontEndModel(
            fe.replace(**{"beacon_modulation.frequency_hz": s.frequency_hz}),
            seed=0,
            variant=variant,
            beacon_freq_offset=s.freq_offset,
            beacon_phase_rad=s.phase_rad,
            noise=True,
            jitter=False,
        )
        for i in picks:
            w = frames[i]
            t_abs = np.asarray(w.t_ns, dtype=np.int64) + int(w.t0_us) * 1000
            wb = window_bound(
                model, w.channel, t_abs, s.angle_x_rad, s.angle_y_rad, s.power_density_w_m2
            )
            var[b] += np.array([wb["x"].sigma_angle_rad, wb["y"].sigma_angle_rad]) ** 2
    crb = np.sqrt(var / len(picks))
    return {
        "demodulator": "loop" if loop else "fit",
        "angles_rad": ang,
        "reported_sigma_rad": reported,
        "distance_m": dist,
        "heading_rad": heading,
        "true_angles_rad": np.array(scene.angles_rad).reshape(2, 2),
        "true_distance_m": scene.distance_m,
        "crb_rad": crb,
        "true_frequency_hz": [b["true_frequency_hz"] for b in truth[0]["beacons"]],
    }


def crosstalk(
    fe: FrontEnd,
    scene: PairScene,
    freqs: Sequence[float],
    *,
    tolerance: float,
    n_frames: int = 12,
    seed: int = 7,
    table: bytes | None = None,
    tracked: bool = True,
) -> dict[str, float]:
    """Noise-free: the largest and RMS change [deg] of beacon 1's angles when beacon
    2 joins at :data:`POWER_RATIO` x its power (module docstring); the fit given
    the true frequencies (``tracked``) or the nominal ones."""
    from link_budget.multibeacon import synth_windows

    table = model_caltable(fe) if table is None else table
    rng = np.random.default_rng(seed)
    d = []
    for i in range(n_frames):
        sp = _specs(
            freqs,
            [CROSSTALK_WEAK_W_M2, POWER_RATIO * CROSSTALK_WEAK_W_M2],
            _dirs(scene),
            rng,
            tolerance,
        )
        ff = [s.true_frequency_hz for s in sp] if tracked else list(freqs)
        res = []
        for sub in (sp[:1], sp):
            fr, _ = synth_windows(
                fe,
                sub,
                n_frames=1,
                noise=False,
                jitter=False,
                t0_ns=10**9 + i * FRAME_PERIOD_NS,
                **_acquisition(fe, freqs, tolerance, table),
            )
            if np.any(fe.channels.stage[np.asarray(fr[0].channel, dtype=np.int64)] != 3):
                raise OrvsError("crosstalk: the beacons leave stage 3; lower their power")
            res.append(core_angles(core_ratios(fe, fr, ff), table)[0, 0])
        d.append(res[1] - res[0])
    a = np.degrees(np.abs(np.array(d)))
    return {"max_deg": float(a.max()), "rms_deg": float(np.sqrt(np.mean(a**2)))}


def crosstalk_sigma_ratio(
    fe: FrontEnd,
    scene: PairScene,
    freqs: Sequence[float],
    *,
    tolerance: float,
    n_frames: int = 150,
    seed: int = 3,
    variant: str = BENCH_VARIANT,
    table: bytes | None = None,
) -> dict[str, float]:
    """Beacon 1's angle spread (RMS of both axes) [deg] alone (the one-beacon fit:
    only its frequency) and with beacon 2 at :data:`POWER_RATIO` x (both fitted),
    noise on with the same draws (jitter off: the model's noise does not depend
    on the beacons then), and their ratio: the neighbour's light and the extra
    parameters together (a neighbour within the window's resolution, not
    orthogonal, inflates it)."""
    from link_budget.multibeacon import synth_windows

    table = model_caltable(fe) if table is None else table
    rng = np.random.default_rng(seed)
    sp = _specs(
        freqs,
        [SIGMA_WEAK_W_M2, POWER_RATIO * SIGMA_WEAK_W_M2],
        _dirs(scene),
        rng,
        tolerance,
    )
    sig = []
    for sub in (sp[:1], sp):
        fr, _ = synth_windows(
            fe,
            sub,
            n_frames=n_frames + 1,
            seed=seed,
            variant=variant,
            jitter=False,
            **_acquisition(fe, freqs, tolerance, table),
            frame_period_ns=FRAME_PERIOD_NS,
            frame_jitter_ns=FRAME_JITTER_NS,
        )
        ff = [s.true_frequency_hz for s in sub]
        a = core_angles(core_ratios(fe, fr[1:], ff), table)[:, 0]
        sig.append(float(np.degrees(np.sqrt(np.nanmean(np.nanvar(a, axis=0))))))
    return {"alone_deg": sig[0], "with_neighbour_deg": sig[1], "ratio": sig[1] / sig[0]}


def phase_floor(
    fe: FrontEnd,
    scene: PairScene,
    freqs: Sequence[float],
    *,
    tolerance: float,
    n_frames: int = 100,
    seed: int = 5,
    table: bytes | None = None,
    oracle: bool = False,
) -> ArrayF:
    """Noise off, both beacons at the scene's power: each beacon's angle error
    spread [deg] (beacons, axes) over frames 20 .. 21 ms apart, i.e. over the
    beacons' phases at the window: the core's deterministic, phase-dependent
    error, which adds to the noise as noise does. A beacon at fs_ch / M has its
    harmonics M -+ 1 folded onto its fundamental (and M -+ 3 ... onto 3, 5), the
    lines the fit keeps; the round-robin's offset between a pair's channels gives
    them a different phase in each channel, so unlike a lone beacon's unfitted
    harmonics they do not cancel in the ratio (the lower M, the stronger).
    ``oracle``: the same frames through the template ORACLE
    (:class:`link_budget.multibeacon.TemplateOracle`, analysis only: each
    beacon's whole waveform at each channel's own sample times, aliases
    included), to show what a whole-waveform fit would leave."""
    from link_budget.multibeacon import synth_windows

    table = model_caltable(fe) if table is None else table
    rng = np.random.default_rng(seed)
    sp = _specs(freqs, [scene.power_density_w_m2] * 2, _dirs(scene), rng, tolerance)
    fr, _ = synth_windows(
        fe,
        sp,
        n_frames=n_frames + 1,
        noise=False,
        jitter=False,
        seed=seed,
        **_acquisition(fe, freqs, tolerance, table),
        frame_period_ns=FRAME_PERIOD_NS,
        frame_jitter_ns=FRAME_JITTER_NS,
    )
    ff = [x.true_frequency_hz for x in sp]
    if oracle:
        from link_budget.multibeacon import TemplateOracle

        orc = TemplateOracle(fe)
        r = np.array(
            [[o["xm"], o["ym"]] for o in (orc.fit(w, ff) for w in fr[1:])], dtype=float
        ).transpose(0, 2, 1)
    else:
        r = core_ratios(fe, fr[1:], ff)
    a = core_angles(r, table)
    e = a - np.array(scene.angles_rad).reshape(2, 2)[None]
    return np.degrees(np.nanstd(e, axis=0))


def _mean(x: ArrayF) -> float:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else math.nan


def _std(x: ArrayF) -> float:
    x = x[np.isfinite(x)]
    return float(np.std(x, ddof=1)) if x.size > 2 else math.nan


def run_pair_bench(
    fe: FrontEnd,
    *,
    n: int = 2000,
    seed: int = 1,
    plan: str = "pair",
    frequencies_hz: Sequence[float] | None = None,
    clock: str = "crystal",
    beacon: str = PAIR_BEACON,
    height_m: float = HEIGHT_M,
    baseline_m: float = BASELINE_M,
    variant: str = BENCH_VARIANT,
    n_crosstalk: int = 12,
    n_sigma: int = 150,
) -> dict[str, Any]:
    """The two-beacon bench (module docstring): the figures, their targets and the
    scene. ``frequencies_hz`` overrides the plan (e.g. the free 1 / 2 kHz plan,
    to see it fail), ``clock`` the beacons' clock grade."""
    from link_budget import multibeacon as MB
    from link_budget.pairgeom import beacon_sigma_rad, pair_bound

    scene = pair_scene(fe, beacon, height_m, baseline_m)
    if scene.angles_rad[2] > math.radians(fe.optics.fov_half_housing_deg):
        raise OrvsError(
            f"--baseline-m/--height-m: the beacons are {math.degrees(scene.angles_rad[2]):.2f} deg "
            f"off axis, beyond the {fe.optics.fov_half_housing_deg:g} deg field of view"
        )
    freqs = tuple(frequencies_hz) if frequencies_hz is not None else MB.plan_frequencies(fe, plan)
    if len(freqs) != 2:
        raise OrvsError(f"pair bench: expected 2 beacon frequencies, got {len(freqs)}")
    tol = clock_tolerance(fe, clock)
    table = model_caltable(fe)
    m = pair_measurements(
        fe, scene, freqs, n_frames=n, tolerance=tol, seed=seed, variant=variant, table=table
    )
    ang = m["angles_rad"]
    valid = np.isfinite(ang.reshape(len(ang), 4)).all(axis=1)
    if valid.sum() < max(10, n // 2):
        raise OrvsError(
            f"pair bench: beacon {beacon} at {scene.range_m:.1f} m ({scene.power_density_w_m2 * 1e3:.3g} "
            f"mW/m^2 each) clips both stages in {1 - valid.mean():.0%} of the windows; "
            "choose a dimmer beacon (--pair-beacon) or a larger --height-m"
        )
    sig = np.array([[_std(ang[:, b, k]) for k in range(2)] for b in range(2)])  # rad
    crb = m["crb_rad"]
    tr = m["true_angles_rad"]
    hb = pair_bound(tr.reshape(4), crb.reshape(4), baseline_m)
    d = m["distance_m"]
    d_mean = _mean(d)
    d_true = m["true_distance_m"]
    h_sig = _std(np.unwrap(m["heading_rad"][valid]))
    d_sig = _std(d)
    ct = crosstalk(fe, scene, freqs, tolerance=tol, n_frames=n_crosstalk, table=table)
    ctu = crosstalk(
        fe, scene, freqs, tolerance=tol, n_frames=n_crosstalk, table=table, tracked=False
    )
    sr = crosstalk_sigma_ratio(
        fe, scene, freqs, tolerance=tol, n_frames=n_sigma, variant=variant, table=table
    )
    floor = phase_floor(fe, scene, freqs, tolerance=tol, table=table)
    floor_orc = phase_floor(fe, scene, freqs, tolerance=tol, table=table, n_frames=40, oracle=True)
    beacons = []
    for b in range(2):
        bias = np.array([_mean(ang[:, b, k]) for k in range(2)]) - tr[b]
        beacons.append(
            {
                "beacon": b,
                "frequency_hz": freqs[b],
                "angle_deg": np.degrees(tr[b]).tolist(),
                "sigma_deg": np.degrees(sig[b]).tolist(),
                "crb_deg": np.degrees(crb[b]).tolist(),
                "gap_to_bound_db": (20 * np.log10(sig[b] / crb[b])).tolist(),
                "bias_deg": np.degrees(bias).tolist(),
                "reported_sigma_deg": [
                    math.degrees(_mean(m["reported_sigma_rad"][:, b, k])) for k in range(2)
                ],
                "phase_floor_deg": floor[b].tolist(),
                "phase_floor_template_oracle_deg": floor_orc[b].tolist(),
            }
        )
    # the link budget's own per-beacon sigma (pair CLI: Eq. 6.7 scaling, analytic)
    from link_budget import analytic as A

    phi01 = A.min_power_density_w_m2(fe, math.radians(0.1), criterion="eq6.7", filter_loss=True)
    for b in range(2):
        sx, sy = beacon_sigma_rad(fe.beacons[beacon], scene.range_m, tr[b][0], tr[b][1], phi01)
        beacons[b]["sigma_eq67_deg"] = [math.degrees(sx), math.degrees(sy)]
    return {
        "beacons_in_view": 2,
        "demodulator": m["demodulator"],
        "variant": variant,
        "plan": plan if frequencies_hz is None else None,
        "frequencies_hz": list(freqs),
        "clock": clock,
        "clock_tolerance": tol,
        "scene": {
            "beacon": beacon,
            "height_m": height_m,
            "baseline_m": baseline_m,
            "range_m": scene.range_m,
            "power_density_mw_m2": scene.power_density_w_m2 * 1e3,
            "distance_m": d_true,
        },
        "n": n,
        "valid_fraction": float(valid.mean()),
        "seed": seed,
        "per_beacon": beacons,
        "pair_distance_m": d_mean,
        "pair_distance_error_percent": 100.0 * abs(d_mean / d_true - 1.0),
        "pair_distance_sigma_percent": 100.0 * d_sig / d_true,
        "pair_distance_crb_percent": hb.distance_sigma_percent,
        "distance_gap_to_bound_db": 20 * math.log10(d_sig / hb.distance_sigma_m),
        "heading_sigma_deg": math.degrees(h_sig),
        "heading_crb_deg": hb.heading_sigma_deg,
        "heading_gap_to_bound_db": 20 * math.log10(math.degrees(h_sig) / hb.heading_sigma_deg),
        # 1-sigma of that figure from the sample's size alone: a sample standard
        # deviation of n Gaussian draws scatters by 1 / sqrt(2 (n - 1))
        "heading_gap_se_db": 20 * math.log10(1.0 + 1.0 / math.sqrt(2.0 * (int(valid.sum()) - 1))),
        "crosstalk_deg": ct["max_deg"],
        "crosstalk_rms_deg": ct["rms_deg"],
        "crosstalk_untracked_deg": ctu["max_deg"],
        "crosstalk_sigma_ratio": sr["ratio"],
        "crosstalk_sigma_deg": {
            "alone": sr["alone_deg"],
            "with_neighbour": sr["with_neighbour_deg"],
        },
        "crosstalk_scene": {
            "weak_mw_m2": CROSSTALK_WEAK_W_M2 * 1e3,
            "sigma_weak_mw_m2": SIGMA_WEAK_W_M2 * 1e3,
            "power_ratio": POWER_RATIO,
            "n_frames": n_crosstalk,
            "n_sigma_frames": n_sigma,
        },
        "targets": {
            "pair_distance_error_percent": 1.0,
            "crosstalk_deg": 0.01,
            "crosstalk_sigma_ratio": [0.9, 1.1],
            "heading_gap_to_bound_db": 1.5,
        },
    }


def format_pair_table(obj: dict[str, Any]) -> str:
    s = obj["scene"]
    how = (
        "the core's several-beacon loop"
        if obj["demodulator"] == "loop"
        else "the core's joint fit (lockin_multi; the loop refuses this table)"
    )
    lines = [
        f"two beacons through {how}: pair of beacon {s['beacon']}, baseline {s['baseline_m']:g} m, "
        f"{s['height_m']:g} m above the midpoint ({s['power_density_mw_m2']:.4g} mW/m^2 each), "
        f"{', '.join(f'{f:.2f}' for f in obj['frequencies_hz'])} Hz, {obj['clock']} clocks "
        f"(+/-{obj['clock_tolerance']:g}), variant {obj['variant']}, {obj['n']} measurements",
    ]
    for b in obj["per_beacon"]:
        lines.append(
            f"  beacon {b['beacon']} at ({b['angle_deg'][0]:+.2f}, {b['angle_deg'][1]:+.2f}) deg: sigma "
            f"{b['sigma_deg'][0]:.4f} / {b['sigma_deg'][1]:.4f} deg (x / y), CRB "
            f"{b['crb_deg'][0]:.4f} / {b['crb_deg'][1]:.4f}, Eq. 6.7 "
            f"{b['sigma_eq67_deg'][0]:.4f} / {b['sigma_eq67_deg'][1]:.4f}; reported "
            f"{b['reported_sigma_deg'][0]:.4f} / {b['reported_sigma_deg'][1]:.4f}; noise-free phase floor "
            f"{b['phase_floor_deg'][0]:.4f} / {b['phase_floor_deg'][1]:.4f} (template ORACLE "
            f"{b['phase_floor_template_oracle_deg'][0]:.4f} / "
            f"{b['phase_floor_template_oracle_deg'][1]:.4f})"
        )
    t = obj["targets"]
    lines += [
        f"  pair_distance_error_percent {obj['pair_distance_error_percent']:.3f} (target <= "
        f"{t['pair_distance_error_percent']:g}); per measurement sigma "
        f"{obj['pair_distance_sigma_percent']:.3f} %, bound {obj['pair_distance_crb_percent']:.3f} %",
        f"  heading sigma {obj['heading_sigma_deg']:.4f} deg, bound {obj['heading_crb_deg']:.4f} deg: "
        f"heading_gap_to_bound_db {obj['heading_gap_to_bound_db']:.2f} "
        f"+-{obj['heading_gap_se_db']:.2f} (target <= "
        f"{t['heading_gap_to_bound_db']:g})",
        f"  crosstalk_deg {obj['crosstalk_deg']:.4f} (10x neighbour, noise-free, max of "
        f"{obj['crosstalk_scene']['n_frames']} frames; target <= {t['crosstalk_deg']:g}); "
        f"crosstalk_sigma_ratio {obj['crosstalk_sigma_ratio']:.3f} (target 0.9 .. 1.1); "
        f"fitted at the nominal frequencies (no tracking) {obj['crosstalk_untracked_deg']:.4f} deg",
    ]
    return "\n".join(lines)


# Heights of the range sweep [m]: from where the 10 m pair is just inside the 12 deg
# housing FOV (11.8 deg at 24 m) to where each beacon is near 1 deg of noise.
SWEEP_HEIGHTS_M = (24.0, 30.0, 40.0, 55.0, 75.0, 100.0, 130.0)


def range_sweep(
    fe: FrontEnd,
    *,
    heights_m: Sequence[float] = SWEEP_HEIGHTS_M,
    n: int = 150,
    seed: int = 1,
    plan: str = "pair",
    beacon: str = PAIR_BEACON,
    baseline_m: float = BASELINE_M,
    variant: str = BENCH_VARIANT,
    clock: str = "crystal",
) -> dict[str, Any]:
    """Fig. 6.8 for the pair, against range (each beacon's power density falls as
    1/r^2 with the preset's beam): per height, through the core, each beacon's
    angle sigma (RMS of x and y) [deg] and its CRB, the heading sigma [deg] and
    the distance sigma [% of the distance] per measurement with their bounds,
    and the distance's mean error [%]. The core's plan picks each axis's stage
    (stage 2 where the pair's sum clips stage 3, at the lowest heights)."""
    from link_budget import multibeacon as MB
    from link_budget.pairgeom import pair_bound

    freqs = MB.plan_frequencies(fe, plan)
    tol = clock_tolerance(fe, clock)
    table = model_caltable(fe)
    rows = []
    demod = "fit"
    for j, h in enumerate(heights_m):
        scene = pair_scene(fe, beacon, float(h), baseline_m)
        if scene.angles_rad[2] > math.radians(fe.optics.fov_half_housing_deg):
            raise OrvsError(
                f"height {h:g} m: the {baseline_m:g} m pair is beyond the "
                f"{fe.optics.fov_half_housing_deg:g} deg field of view"
            )
        m = pair_measurements(
            fe, scene, freqs, n_frames=n, tolerance=tol, seed=seed + j, variant=variant, table=table
        )
        demod = m["demodulator"]
        ang = m["angles_rad"]
        valid = np.isfinite(ang.reshape(len(ang), 4)).all(axis=1)
        crb = m["crb_rad"]
        hb = pair_bound(m["true_angles_rad"].reshape(4), crb.reshape(4), baseline_m)
        per = []
        for b in range(2):
            s = [_std(ang[:, b, k]) for k in range(2)]
            per.append(
                {
                    "beacon": b,
                    "sigma_deg": math.degrees(math.sqrt((s[0] ** 2 + s[1] ** 2) / 2)),
                    "crb_deg": math.degrees(math.sqrt((crb[b, 0] ** 2 + crb[b, 1] ** 2) / 2)),
                }
            )
        d = m["distance_m"]
        rows.append(
            {
                "height_m": float(h),
                "range_m": scene.range_m,
                "power_density_mw_m2": scene.power_density_w_m2 * 1e3,
                "valid_fraction": float(valid.mean()),
                "beacons": per,
                "heading_sigma_deg": math.degrees(_std(np.unwrap(m["heading_rad"][valid]))),
                "heading_crb_deg": hb.heading_sigma_deg,
                "distance_sigma_percent": 100.0 * _std(d) / scene.distance_m,
                "distance_crb_percent": hb.distance_sigma_percent,
                "distance_error_percent": 100.0 * (_mean(d) / scene.distance_m - 1.0),
            }
        )
    return {
        "plan": plan,
        "frequencies_hz": list(freqs),
        "beacon": beacon,
        "baseline_m": baseline_m,
        "variant": variant,
        "clock": clock,
        "n": n,
        "demodulator": demod,
        "rows": rows,
    }
