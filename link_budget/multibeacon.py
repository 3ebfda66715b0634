"""Several beacons in view: frequency plans, their checks, and sample windows.

Frequency division: each beacon is a square wave at its own frequency (board file
``[beacon_plans]``). A square wave holds its odd harmonics k f (k = 1, 3, 5 ...,
amplitude 1/k) and the front end weighs them by |G(k f)| (stage-1 low-pass 1 kHz,
stage-2 band-pass 1 - 20 kHz, stage-3 high-pass 225 Hz); each channel is sampled
uniformly at fs_ch (94 ksps over 2 channels in the thesis plan, 4 in the
simultaneous plan), so a line at F appears at F folded into [0, fs_ch / 2]. A
window of length T resolves two lines only ~1/T apart (their correlation over the
window is sinc(dF T), zero at dF T = 1 and <= 0.22 beyond). A plan works when no
line of one beacon (fitted or not, aliased) lies within 1/T of a line of another
that matters (:func:`plan_lines`, :func:`plan_collisions`), and its beacons are not
so far up the stage-1 low-pass that the later stages' noise dominates
(:func:`frequency_penalty_db`).

The separation itself is the firmware core's (another issue); what this module
offers the core and the validation:

- :func:`synth_windows`: ADC sample windows (``orvs.windows.Frame``, the .orvw
  records the host port reads) of several beacons, each with power, direction,
  frequency, drift and phase, on the core's acquisition schedule, plus a truth
  record per frame and beacon;
- :func:`oracle_lockin`: an ORACLE, a plain least-squares lock-in in Python that
  fits every beacon's harmonics jointly at the samples' true times. It exists to
  analyse plans and to check the core in tests; it is not the DSP (the C core in
  ``orvs_fw/core`` is, through ``orvs.dsp``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from link_budget.frontend import FrontEnd
from orvs import config
from orvs.errors import OrvsError

ArrayF = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BeaconSpec:
    """One beacon as the sensor sees it: id (index in the frequency plan), nominal
    square-wave frequency [Hz], clock offset (fraction: the drift within the plan's
    tolerance), power density at the aperture before the filter [W/m^2],
    direction in the sensor frame [rad], phase at t = 0 [rad] (None: random)."""

    beacon_id: int
    frequency_hz: float
    power_density_w_m2: float
    angle_x_rad: float = 0.0
    angle_y_rad: float = 0.0
    freq_offset: float = 0.0
    phase_rad: float | None = None

    @property
    def true_frequency_hz(self) -> float:
        return self.frequency_hz * (1.0 + self.freq_offset)


PORTS = ("host", "board")  # whose conversion period a plan is built to


def conversion_period_ns(port: str = "host") -> float:
    """One conversion's period [ns] of the simultaneous plan as a port runs it:
    ``host`` the core's own schedule (the host port and every simulation here,
    10638 ns), ``board`` the STM32F4 image's timer-rounded one (10750 ns,
    :func:`orvs.fwtool.armbench.image_period_ns`, orvs_fw/ports/stm32f4/README.md)."""
    if port not in PORTS:
        raise OrvsError(f"port {port!r}: expected one of {list(PORTS)}")
    core = _core("simultaneous")
    seen: list[Any] = []

    def fn(ch: Any, t: Any) -> Any:
        seen.append(np.asarray(t))
        return np.full(len(ch), 32768, dtype=np.uint16)

    core.acquire(fn, 1_000_000_000)
    t = seen[0]
    host = float(t[1] - t[0])
    if port == "host":
        return host
    from orvs.fwtool.armbench import image_period_ns

    return float(image_period_ns(host))


def plan_channel_rate_hz(port: str = "host") -> float:
    """fs_ch [Hz] the beacon plans are locked to: the simultaneous plan's
    per-channel rate at the port's conversion period (:func:`orvs.config.channel_rate_hz`)."""
    return config.channel_rate_hz(conversion_period_ns(port))


def plan_frequencies(fe: FrontEnd, plan: str, port: str = "host") -> tuple[float, ...]:
    """The beacons' nominal frequencies [Hz] of a ``[beacon_plans]`` entry for the
    sensor of ``port`` (fs_ch / M_b; the simulations sample as the host port)."""
    if plan not in fe.beacon_plans:
        raise OrvsError(
            f"beacon plan {plan!r}: expected one of {sorted(fe.beacon_plans)} ({fe.path} [beacon_plans])"
        )
    return fe.beacon_plans[plan].frequencies_hz(plan_channel_rate_hz(port))


def channel_rate_hz(fe: FrontEnd, acq_plan: str) -> float:
    """Per-channel sample rate [Hz]: the ADC's throughput over the channels one
    window converts round-robin (2: thesis plan's pair, 4: simultaneous plan)."""
    n = {"thesis": 2, "simultaneous": 4}.get(acq_plan)
    if n is None:
        raise OrvsError(f"acquisition plan {acq_plan!r}: expected thesis or simultaneous")
    return fe.adc.throughput_sps / n


def window_s(fe: FrontEnd, acq_plan: str, lowest_hz: float | None = None) -> float:
    """One window's length [s]: the thesis's 2.1 ms, or the simultaneous plan's
    ``firmware.simultaneous_periods`` periods of the nominal modulation, or of
    ``lowest_hz`` [Hz], the lowest beacon of a plan (the acquisition's beacon_hz
    with several beacons, so the window is whole periods of it)."""
    if acq_plan == "thesis":
        return fe.firmware.thesis_window_s
    f = fe.beacon_modulation.frequency_hz if lowest_hz is None else lowest_hz
    return fe.firmware.simultaneous_periods / f


def _fold(f: ArrayF, fs: float) -> ArrayF:
    r = np.mod(f, fs)
    return np.minimum(r, fs - r)


def relative_gain(fe: FrontEnd, f_hz: npt.ArrayLike, stage: int = 3) -> ArrayF:
    """|G(f)| / |G(f_mod)| of photocurrent -> stage output (the front end's shape)."""
    from link_budget.stages import gain_at

    g0 = gain_at(fe, fe.beacon_modulation.frequency_hz, stage)
    return np.array([gain_at(fe, float(f), stage) for f in np.atleast_1d(f_hz)]) / g0


def plan_lines(
    fe: FrontEnd,
    freqs: Sequence[float],
    fs_channel: float,
    *,
    min_rel_amplitude: float = 1e-3,
    max_harmonic: int = 99,
) -> list[dict[str, float]]:
    """Every line of every beacon that reaches the samples: beacon index, harmonic
    k, frequency k f [Hz], where it appears after sampling (folded) [Hz] and its
    amplitude relative to the strongest fundamental of the plan (1/k |G(k f)| at
    stage 3, equal beacon powers). Lines below ``min_rel_amplitude`` are dropped."""
    ks = np.arange(1, max_harmonic + 1, 2)
    out = []
    ref = max(float(relative_gain(fe, f)[0]) for f in freqs)
    for b, f in enumerate(freqs):
        amp = relative_gain(fe, ks * f) / ks / ref
        for k, a in zip(ks, amp, strict=True):
            if a >= min_rel_amplitude:
                out.append(
                    {
                        "beacon": b,
                        "harmonic": int(k),
                        "frequency_hz": float(k * f),
                        "aliased_hz": float(_fold(np.array([k * f]), fs_channel)[0]),
                        "rel_amplitude": float(a),
                    }
                )
    return out


def plan_collisions(
    fe: FrontEnd,
    freqs: Sequence[float],
    window: float,
    fs_channel: float,
    *,
    tolerance: float = 0.0,
    min_rel_amplitude: float = 1e-3,
    fitted_harmonics: int = 3,
) -> dict[str, Any]:
    """Pairs of lines of different beacons closer than the window's resolution 1/T
    (after folding, less each line's drift k f tolerance), where at least one
    of them is a fitted line (harmonic <= ``fitted_harmonics``' odd orders) of its
    beacon: those the lock-in cannot separate. Returns the collisions and the
    smallest separation between a fitted line and any other beacon's line [in
    units of 1/T]."""
    lines = plan_lines(fe, freqs, fs_channel, min_rel_amplitude=min_rel_amplitude)
    res = 1.0 / window
    coll = []
    min_sep = math.inf
    for i, a in enumerate(lines):
        for b in lines[i + 1 :]:
            if a["beacon"] == b["beacon"]:
                continue
            fitted = (
                a["harmonic"] <= 2 * fitted_harmonics - 1
                or b["harmonic"] <= 2 * fitted_harmonics - 1
            )
            if not fitted:
                continue
            drift = tolerance * (a["frequency_hz"] + b["frequency_hz"])
            sep = abs(a["aliased_hz"] - b["aliased_hz"]) - drift
            min_sep = min(min_sep, sep / res)
            if sep < res:
                coll.append({"a": a, "b": b, "separation_hz": sep})
    return {
        "resolution_hz": res,
        "min_separation_in_resolution": min_sep,
        "collisions": coll,
    }


def frequency_penalty_db(
    fe: FrontEnd, f_hz: float, *, variant: str = "rie", stage: int = 3
) -> float:
    """How much worse a beacon's amplitude estimate is at fundamental f than at the
    nominal 1 kHz [dB of sigma]: sqrt(S_n(f) / S_n(f_mod)) |G(f_mod)| / |G(f)|,
    S_n the noise PSD at the stage output (variant's sources). Input-referred
    current noise cancels (it goes through the same chain as the signal); what
    remains is the later stages' noise as the stage-1 low-pass cuts the signal."""
    from link_budget.stages import noise_psd

    f0 = fe.beacon_modulation.frequency_hz
    pf = noise_psd(fe, np.array([f0, f_hz]), stage=stage, variant=variant, difference=True)
    s = np.sum(np.stack(list(pf.values())), axis=0)
    g = relative_gain(fe, [f_hz], stage)[0]
    return float(20 * math.log10(math.sqrt(s[1] / s[0]) / g))


# ---- sample windows -----------------------------------------------------------


def _core(
    acq_plan: str,
    estimator: str = "lockin",
    windows_averaged: int = 1,
    beacon_hz: float | None = None,
) -> Any:
    from link_budget.sweep import Config, _dsp, core_config

    dsp = _dsp()
    cfg = core_config(dsp, Config(acq_plan, estimator, windows_averaged))
    if beacon_hz is not None:
        cfg = cfg.replace(beacon_hz=float(beacon_hz))
    return dsp.Core(cfg)


def synth_windows(
    fe: FrontEnd,
    beacons: Sequence[BeaconSpec],
    *,
    n_frames: int,
    acq_plan: str = "simultaneous",
    seed: int | None = 0,
    variant: str = "rie",
    ambient: str = "dark",
    noise: bool = True,
    nonlinearity: bool = True,
    jitter: bool = True,
    t0_ns: int = 1_000_000_000,
    core_beacon_hz: float | None = None,
    frame_period_ns: int | None = None,
    frame_jitter_ns: int = 0,
    core: Any | None = None,
    measurements: list[Any] | None = None,
) -> tuple[list[Any], list[dict[str, Any]]]:
    """ADC sample windows with several beacons in view, on the core's schedule.

    Returns (frames, truth): ``frames`` are ``orvs.windows.Frame`` (write them with
    ``orvs.windows.write_windows`` for the host port), back to back from
    ``t0_ns``; ``truth[i]`` is frame i's record: ``t0_ns`` and per beacon its id,
    true frequency [Hz], phase [cycles] at the frame start, direction [rad], power
    density [W/m^2], average electrode currents X1, X2, Y1, Y2 [A] and the true
    ratios (Xm, Ym). The noise and ambient are the model's (once, not per beacon);
    with ``noise=False`` the windows of several beacons are the sum of each alone
    (less one mid-scale offset) up to quantisation. The stage each axis uses
    follows the core's own saturation fallback. ``jitter``: the clocks' random
    walk (the model's one random stream: with it on, a different set of beacons
    draws a different noise; off, the noise is the same for any beacons).
    ``core_beacon_hz``: the acquisition's beacon_hz [Hz] (default the board's;
    the locked plans want the lowest beacon, so a window is whole periods of it,
    core/README.md). ``frame_period_ns``: start frames this far apart (e.g.
    20 ms, one per 50 Hz output, so a beacon's phase differs frame to frame)
    instead of back to back, each start later by a uniform 0 .. ``frame_jitter_ns``
    (its own random stream from ``seed``: the loop's timing, so the frames
    sample every phase of the beacons as in flight). ``core``: an ``orvs.dsp.Core``
    to acquire with instead of a fresh one of ``acq_plan`` (e.g. configured with
    a beacon table and a calibration table); with ``measurements`` a list, each
    frame's measurements are appended to it (with a beacon table the core's
    several-beacon loop, ``Core.acquire_beacons``: one per beacon; else the
    one-beacon loop's, a list of 0 or 1)."""
    from link_budget.timedomain import BeaconInView, FrontEndModel
    from orvs import windows

    if not beacons:
        raise OrvsError("synth_windows: expected at least one beacon")
    ids = [b.beacon_id for b in beacons]
    if len(set(ids)) != len(ids):
        raise OrvsError(f"synth_windows: beacon ids repeat: {ids}")
    b0 = beacons[0]
    model = FrontEndModel(
        fe.replace(**{"beacon_modulation.frequency_hz": b0.frequency_hz}),
        seed=seed,
        variant=variant,
        beacon_freq_offset=b0.freq_offset,
        ambient=ambient,
        noise=noise,
        nonlinearity=nonlinearity,
        jitter=jitter,
        beacon_phase_rad=b0.phase_rad,
    )
    clocks = [0] + [
        model.add_beacon(b.true_frequency_hz, phase_rad=b.phase_rad) for b in beacons[1:]
    ]
    views = [
        BeaconInView(c, b.angle_x_rad, b.angle_y_rad, b.power_density_w_m2)
        for c, b in zip(clocks, beacons, strict=True)
    ]
    if core is None:
        core = _core(acq_plan, beacon_hz=core_beacon_hz)
    several = getattr(core.config, "beacons", None) is not None
    starts = np.random.default_rng([0 if seed is None else seed, 14]).integers(
        0, int(frame_jitter_ns) + 1, n_frames
    )
    frames: list[Any] = []
    truth: list[dict[str, Any]] = []
    t0 = int(t0_ns)
    for k in range(n_frames):
        if frame_period_ns is not None and k > 0:
            t0 += int(starts[k])
        recs: list[dict[str, Any]] = []
        rec: dict[str, Any] = {"t0_ns": t0, "beacons": recs}
        for c, b in zip(clocks, beacons, strict=True):
            xm, ym = model.psd_ratio(b.angle_x_rad, b.angle_y_rad)
            recs.append(
                {
                    **asdict(b),
                    "true_frequency_hz": model.beacon_frequency_hz(c),
                    "phase_cycles_at_t0": float(
                        model.beacon_phase_cycles(c, np.array([t0], dtype=np.int64))[0] % 1.0
                    ),
                    "electrode_currents_a": model.electrode_currents(
                        b.angle_x_rad, b.angle_y_rad, b.power_density_w_m2
                    ).tolist(),
                    "xm": float(xm),
                    "ym": float(ym),
                }
            )
        fn = lambda ch, t: model.sample_beacons(ch, t, views)  # noqa: E731
        if several:
            fr, ms = core.acquire_beacons(fn, t0)
        else:
            fr, m = core.acquire(fn, t0)
            ms = [] if m is None else [m]
        if measurements is not None:
            measurements.append(ms)
        frames.append(windows.Frame.from_core(fr))
        truth.append(rec)
        t0 = (
            int(core.frame_end_ns)
            if frame_period_ns is None
            else max(int(core.frame_end_ns), t0 + int(frame_period_ns))
        )
    return frames, truth


# ---- the ORACLE lock-in ---------------------------------------------------------


def _axis_channels(frame: Any, fe: FrontEnd | None) -> dict[str, tuple[int, int] | None]:
    """Per axis, the pair's channels the ratio uses, as the core selects them: the
    stage-3 pair unless one of its samples is outside the saturation limits, else
    the stage-2 pair, else None (saturated)."""
    from link_budget.frontend import load_frontend

    fe = fe if fe is not None else load_frontend()
    cmap = fe.channels
    ch = np.asarray(frame.channel, dtype=np.int64)
    val = np.asarray(frame.value, dtype=np.int64)
    lo, hi = fe.adc.sat_low_counts, fe.adc.sat_high_counts
    out: dict[str, tuple[int, int] | None] = {}
    for axis, (ea, eb) in (("xm", (0, 1)), ("ym", (2, 3))):
        out[axis] = None
        for stage in (3, 2):
            pair: list[int] = []
            for e in (ea, eb):
                pair += [
                    int(c)
                    for c in np.unique(ch)
                    if cmap.electrode[c] == e and cmap.stage[c] == stage
                ][:1]
            if len(pair) < 2:
                continue
            v = val[np.isin(ch, pair)]
            if int(v.min()) >= lo and int(v.max()) <= hi:
                out[axis] = (pair[0], pair[1])
                break
    return out


def oracle_lockin(
    frame: Any,
    freqs_hz: Sequence[float],
    *,
    harmonics: Sequence[int] = (1, 3, 5),
    fe: FrontEnd | None = None,
) -> dict[str, Any]:
    """ORACLE (analysis and tests only; the C core is the DSP): per channel, a
    least-squares fit at the samples' true times of a DC level plus, for every
    beacon, cos/sin at each of its ``harmonics``; the beacons' fits are joint,
    over the whole window. Per axis and beacon, the pair's fundamentals projected
    on their common phase give the amplitudes A1, A2 and Xm = (A1 - A2)/(A1 + A2).

    frame: an ``orvs.windows.Frame`` (t_ns relative to t0_us). Returns
    ``{"xm": [per beacon], "ym": [...], "amp": {channel: [complex per beacon]}}``."""
    t = (np.asarray(frame.t_ns, dtype=np.float64) + frame.t0_us * 1000.0) * 1e-9
    t = t - t[0]  # phases are relative; keeps the arguments small
    y = np.asarray(frame.value, dtype=np.float64)
    ch = np.asarray(frame.channel, dtype=np.int64)
    amp: dict[int, list[complex]] = {}
    nb = len(freqs_hz)
    for c in np.unique(ch):
        sel = ch == c
        tc, yc = t[sel], y[sel]
        cols = [np.ones_like(tc)]
        for f in freqs_hz:
            for k in harmonics:
                w = 2 * math.pi * k * f * tc
                cols += [np.cos(w), np.sin(w)]
        x = np.stack(cols, axis=1)
        coef, *_ = np.linalg.lstsq(x, yc, rcond=None)
        per = 2 * len(harmonics)
        amp[int(c)] = [complex(coef[1 + b * per], -coef[2 + b * per]) for b in range(nb)]
    out: dict[str, Any] = {"amp": amp}
    for axis, sel_pair in _axis_channels(frame, fe).items():
        if sel_pair is None:
            out[axis] = [None] * nb
            continue
        vals = []
        for b in range(nb):
            za, zb = amp[sel_pair[0]][b], amp[sel_pair[1]][b]
            ref = za + zb
            ref = ref / abs(ref) if abs(ref) > 0 else 1.0
            a1 = (za * np.conj(ref)).real
            a2 = (zb * np.conj(ref)).real
            vals.append(float((a1 - a2) / (a1 + a2)) if a1 + a2 != 0 else None)
        out[axis] = vals
    return out


def crosstalk(
    fe: FrontEnd,
    freqs: Sequence[float],
    *,
    acq_plan: str = "simultaneous",
    harmonics: Sequence[int] = (1, 3, 5),
    power_ratio: float = 10.0,
    weak_power_density_w_m2: float = 0.02e-3,
    n_frames: int = 40,
    tolerance: float | None = None,
    seed: int = 0,
    template: bool = False,
) -> dict[str, Any]:
    """Noise-free crosstalk of a plan through an ORACLE (the harmonic lock-in with
    ``harmonics``, or with ``template`` the whole-waveform fit): beacon 0 (weak,
    at (2, 1) deg) alone, then with every other beacon at ``power_ratio`` x its
    power (at (-5, 3), (6, -4), (-3, -6) deg ...), clocks drifting within the
    tolerance (default: the board's crystal beacon_clock.frequency_tolerance), random phases; the same frames' schedule. Returns the largest and
    RMS change of beacon 0's angles [deg] (X and Y), and the oracle's own error
    alone (its floor: unfitted harmonics, quantisation)."""
    rng = np.random.default_rng(seed)
    if tolerance is None:
        tolerance = fe.beacon_clock.frequency_tolerance
    orc = TemplateOracle(fe) if template else None
    dirs = [(2.0, 1.0), (-5.0, 3.0), (6.0, -4.0), (-3.0, -6.0), (4.0, 5.0), (-6.0, -2.0)]
    deg_per_xm = math.degrees(fe.detector_half_m / fe.optics.focal_length_m)
    d_alone, d_with = [], []
    for i in range(n_frames):
        offs = rng.uniform(-tolerance, tolerance, len(freqs))
        ph = rng.uniform(0, 2 * math.pi, len(freqs))
        specs = [
            BeaconSpec(
                b,
                f,
                weak_power_density_w_m2 * (1.0 if b == 0 else power_ratio),
                math.radians(dirs[b % len(dirs)][0]),
                math.radians(dirs[b % len(dirs)][1]),
                float(offs[b]),
                float(ph[b]),
            )
            for b, f in enumerate(freqs)
        ]
        t0 = 1_000_000_000 + i * 20_000_000
        res = []
        for sub in (specs[:1], specs):
            fr, tr = synth_windows(
                fe,
                sub,
                n_frames=1,
                acq_plan=acq_plan,
                noise=False,
                jitter=False,
                seed=seed + i,
                t0_ns=t0,
                core_beacon_hz=min(freqs),
            )
            freqs_true = [b["true_frequency_hz"] for b in tr[0]["beacons"]]
            o = (
                orc.fit(fr[0], freqs_true)
                if orc is not None
                else oracle_lockin(fr[0], freqs_true, harmonics=harmonics, fe=fe)
            )
            v = fr[0].value
            if int(v.min()) < 2 or int(v.max()) > 65533 or bool(np.any(fr[0].channel > 4)):
                raise OrvsError(
                    f"crosstalk: beacons {list(freqs)} at {weak_power_density_w_m2 * 1e3:g} mW/m^2 "
                    f"x {power_ratio:g} saturate stage 3; lower weak_power_density_w_m2"
                )
            truth = tr[0]["beacons"][0]
            res.append((o["xm"][0] - truth["xm"], o["ym"][0] - truth["ym"]))
        d_alone.append(res[0])
        d_with.append((res[1][0] - res[0][0], res[1][1] - res[0][1]))
    a = np.abs(np.array(d_alone)) * deg_per_xm
    w = np.abs(np.array(d_with)) * deg_per_xm
    return {
        "frequencies_hz": list(freqs),
        "acq_plan": acq_plan,
        "demodulator": "template" if template else f"harmonics {list(harmonics)}",
        "power_ratio": power_ratio,
        "crosstalk_max_deg": float(w.max()),
        "crosstalk_rms_deg": float(np.sqrt((w**2).mean())),
        "oracle_floor_max_deg": float(a.max()),
    }


class TemplateOracle:
    """ORACLE (analysis and tests only): each beacon's whole waveform as the front
    end shapes it (the square wave's exact steady state through the chain, every
    harmonic and its aliases at the true sample times) is one template per
    channel; the fit is per channel DC + sum_b A_bc w_bc(t; phi_b) +
    B_bc dw_bc/dphi, jointly for all beacons, with each beacon's clock phase phi_b
    (shared by its channels) refined by Gauss-Newton from the harmonic fit's
    fundamental. The harmonic lock-in (:func:`oracle_lockin`) leaves the aliased
    harmonics unfitted; they cancel in a lone beacon's ratio but not in another
    beacon's (crosstalk), which is what this one removes."""

    def __init__(self, fe: FrontEnd) -> None:
        from link_budget.timedomain import FrontEndModel

        self.fe = fe
        self._m = FrontEndModel(fe, seed=0, noise=False, jitter=False)

    def _w(self, f: float, phase_cyc: float, t: ArrayF, row: npt.NDArray[np.int64]) -> ArrayF:
        m = self._m._m
        cyc = t * f + phase_cyc
        frac = cyc - np.floor(cyc)
        high = frac < 0.5
        tau = np.where(high, frac, frac - 0.5) / f
        e = np.exp(tau[:, None] * m.lam[None, :])
        den = 1.0 + np.exp(m.lam * (0.5 / f))
        y = (self._m._sq_coef[row] * (-1.0 + 2.0 * e / den[None, :])).sum(axis=1).real
        return np.where(high, 1.0, -1.0) * y

    def fit(self, frame: Any, freqs_hz: Sequence[float], *, iterations: int = 4) -> dict[str, Any]:
        """Per axis and beacon Xm = (A1 - A2)/(A1 + A2) from the template amplitudes;
        also each beacon's clock phase [cycles at the frame's first sample]."""
        cmap = self.fe.channels
        t = (np.asarray(frame.t_ns, dtype=np.float64) + frame.t0_us * 1000.0) * 1e-9
        t = t - t[0]
        y = np.asarray(frame.value, dtype=np.float64)
        ch = np.asarray(frame.channel, dtype=np.int64)
        row_all = (cmap.stage[ch] == 3).astype(np.int64)
        nb = len(freqs_hz)
        pairs = _axis_channels(frame, self.fe)
        use = sorted({c for p in pairs.values() if p is not None for c in p})
        if not use:
            return {"amp": {}, "phase_cycles": [None] * nb, "xm": [None] * nb, "ym": [None] * nb}
        # start: the harmonic fit's fundamental phase (the channels the ratio uses),
        # corrected by the template's own
        h = oracle_lockin(frame, freqs_hz, harmonics=(1, 3, 5), fe=self.fe)
        phases = np.zeros(nb)
        tt = np.arange(64) / 64.0
        for b, f in enumerate(freqs_hz):
            z = sum(h["amp"][c][b] for c in use)
            c0 = use[0]
            w0 = self._w(f, 0.0, tt / f, np.full(64, int(cmap.stage[c0] == 3)))
            zt = complex(np.sum(w0 * np.cos(2 * np.pi * tt)), -np.sum(w0 * np.sin(2 * np.pi * tt)))
            phases[b] = (np.angle(z) - np.angle(zt)) / (2 * np.pi)
        amps: dict[int, ArrayF] = {}
        dph = 1e-4
        for _ in range(iterations):
            num = np.zeros(nb)
            den = np.zeros(nb)
            for c in use:
                sel = ch == c
                tc, yc, rc = t[sel], y[sel], row_all[sel]
                cols = [np.ones_like(tc)]
                for b, f in enumerate(freqs_hz):
                    w = self._w(f, phases[b], tc, rc)
                    wp = (self._w(f, phases[b] + dph, tc, rc) - w) / dph
                    cols += [w, wp]
                coef, *_ = np.linalg.lstsq(np.stack(cols, axis=1), yc, rcond=None)
                a = coef[1::2]
                bb = coef[2::2]
                amps[int(c)] = a
                num += a * bb
                den += a * a
            step = np.where(den > 0, num / np.maximum(den, 1e-300), 0.0)
            phases = phases + step
        out: dict[str, Any] = {"amp": amps, "phase_cycles": (phases % 1.0).tolist()}
        for axis, sel_pair in pairs.items():
            if sel_pair is None:
                out[axis] = [None] * nb
                continue
            a1, a2 = amps[sel_pair[0]], amps[sel_pair[1]]
            out[axis] = [
                float((a1[b] - a2[b]) / (a1[b] + a2[b])) if a1[b] + a2[b] != 0 else None
                for b in range(nb)
            ]
        return out


def noise_penalty(
    fe: FrontEnd,
    freqs: Sequence[float],
    *,
    acq_plan: str = "simultaneous",
    power_density_w_m2: float | None = None,
    n_frames: int = 150,
    variant: str = "rie",
    seed: int = 0,
) -> dict[str, Any]:
    """Monte Carlo through the template ORACLE: every beacon at the same power
    density, beacon b at its own direction; sigma of each beacon's Xm, Ym with
    all beacons in view over sigma with that beacon alone (same noise model and
    frame schedule). Above 1: the price of fitting the other beacons jointly
    (their templates' correlation over the window) and of its frequency (the
    later stages' noise as the stage-1 low-pass cuts the signal). Returns the
    ratio per beacon (RMS over both axes) and the absolute sigmas [Xm]."""
    orc = TemplateOracle(fe)
    # default: 0.6 mW/m^2 shared by the beacons, so their sum stays below stage 3's
    # clipping (0.97 mW/m^2 on axis) and both cases use stage 3
    phi = 0.6e-3 / len(freqs) if power_density_w_m2 is None else power_density_w_m2
    dirs = [(2.0, 1.0), (-5.0, 3.0), (6.0, -4.0), (-3.0, -6.0), (4.0, 5.0), (-6.0, -2.0)]
    specs = [
        BeaconSpec(
            b,
            f,
            phi,
            math.radians(dirs[b % len(dirs)][0]),
            math.radians(dirs[b % len(dirs)][1]),
            0.0005 * (b + 1),
        )
        for b, f in enumerate(freqs)
    ]

    def sig(sub: list[BeaconSpec], idx: int) -> tuple[float, float]:
        fr, tr = synth_windows(
            fe,
            sub,
            n_frames=n_frames,
            acq_plan=acq_plan,
            seed=seed,
            variant=variant,
            core_beacon_hz=min(freqs),
        )
        e = []
        for f, r in zip(fr, tr, strict=True):
            o = orc.fit(f, [b["true_frequency_hz"] for b in r["beacons"]])
            used = _axis_channels(f, fe)
            if any(p is None or fe.channels.stage[p[0]] != 3 for p in used.values()):
                raise OrvsError(
                    f"noise_penalty: {len(sub)} beacon(s) at {phi * 1e3:g} mW/m^2 leave stage 3; "
                    "lower power_density_w_m2"
                )
            e.append((o["xm"][idx], o["ym"][idx]))
        a = np.array(e, dtype=float)
        return float(a[:, 0].std()), float(a[:, 1].std())

    out = []
    for b in range(len(freqs)):
        alone = sig([specs[b]], 0)
        joint = sig(specs, b)
        out.append(
            {
                "beacon": b,
                "frequency_hz": freqs[b],
                "sigma_alone_xm": alone,
                "sigma_joint_xm": joint,
                "ratio": float(
                    math.sqrt((joint[0] ** 2 + joint[1] ** 2) / (alone[0] ** 2 + alone[1] ** 2))
                ),
            }
        )
    return {
        "frequencies_hz": list(freqs),
        "acq_plan": acq_plan,
        "power_density_w_m2": phi,
        "beacons": out,
    }


def two_beacon_sweep(
    fe: FrontEnd,
    freqs: Sequence[float],
    power_densities_w_m2: Sequence[float],
    *,
    n_frames: int = 100,
    acq_plan: str = "thesis",
    variant: str = "excess",
    seed: int = 0,
) -> dict[str, Any]:
    """Fig. 6.8 for several beacons through the template ORACLE (not the core):
    per power density (every beacon the same), the 1-sigma angle noise [deg, RMS
    of the X and Y axes] of each beacon alone and with the others in view, near
    the axis (beacon b at (+-0.5, +-0.5) deg), one frame per 50 Hz output (the
    thesis plan's cadence). Each axis uses stage 3 unless it clips, then stage 2,
    as the core; frames where both clip are left out and counted
    (``*_saturated_fraction``)."""
    orc = TemplateOracle(fe)
    deg_per_xm = math.degrees(fe.detector_half_m / fe.optics.focal_length_m)
    dirs = [(0.5, 0.5), (-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5)]
    rows = []
    for j, phi in enumerate(power_densities_w_m2):
        specs = [
            BeaconSpec(
                b,
                f,
                float(phi),
                math.radians(dirs[b % 4][0]),
                math.radians(dirs[b % 4][1]),
                0.0005 * (b + 1),
            )
            for b, f in enumerate(freqs)
        ]
        row: dict[str, Any] = {"power_density_w_m2": float(phi), "beacons": []}
        for b in range(len(freqs)):
            out = {}
            for name, sub, idx in (("alone", [specs[b]], 0), ("joint", specs, b)):
                fr, tr = synth_windows(
                    fe,
                    sub,
                    n_frames=n_frames,
                    acq_plan=acq_plan,
                    seed=seed + j,
                    variant=variant,
                    core_beacon_hz=min(freqs),
                )
                e = []
                sat = 0
                for f_, r in zip(fr[1:], tr[1:], strict=True):  # the first: stage settling
                    o = orc.fit(f_, [x["true_frequency_hz"] for x in r["beacons"]])
                    if o["xm"][idx] is None or o["ym"][idx] is None:
                        sat += 1  # both stages clipped on an axis: the core's SAT
                        continue
                    t = r["beacons"][idx]
                    e.append((o["xm"][idx] - t["xm"], o["ym"][idx] - t["ym"]))
                a = np.array(e, dtype=float).reshape(-1, 2)
                out[name] = (
                    float(np.sqrt(np.mean(a.var(axis=0)))) * deg_per_xm if len(a) > 2 else None
                )
                out[f"{name}_saturated_fraction"] = sat / max(len(fr) - 1, 1)
            row["beacons"].append({"beacon": b, "frequency_hz": freqs[b], **out})
        rows.append(row)
    return {"frequencies_hz": list(freqs), "acq_plan": acq_plan, "variant": variant, "rows": rows}
