"""Several beacons by frequency division through the C core (orvs.dsp.lockin_multi).

Windows come from the physics helper's time-domain model (link_budget.multibeacon.
synth_windows: each beacon a square wave through the front end, sampled on the
core's simultaneous schedule). The frequency plan is locked to the per-channel
sample rate fs_ch (core/README.md, "Several beacons"): beacon b at fs_ch / M_b
with M_b in {24, 12} (pair) or {48, 24, 12, 6} (four), so every harmonic of a
beacon, its aliases included, falls on that beacon's own comb of DFT bins of the
48-sample window and the combs are disjoint. The 1 / 2 kHz plan (not locked) is
checked to fail the crosstalk target: the 23rd harmonic of 2 kHz folds onto 1 kHz
at fs_ch = 23.5 kHz.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

pytest.importorskip("scipy")

from link_budget import multibeacon as mb
from link_budget.frontend import load_frontend

P_WEAK = 0.02e-3  # W/m^2: beacon 1; beacon 2 at 10x stays within stage 3 (no fallback)
DIRS = [(2.0, 1.0), (-5.0, 3.0), (6.0, -4.0), (-3.0, -6.0)]
TOL = 1e-4  # beacon clock within +/-100 ppm: crystal-driven beacons (README)


@pytest.fixture(scope="module")
def fe() -> Any:
    return load_frontend()


def fs_channel(fe: Any) -> float:
    """Per-channel sample rate of the simultaneous plan [Hz], from a synthesized frame."""
    fr, _ = mb.synth_windows(fe, [mb.BeaconSpec(0, 1000.0, P_WEAK)], n_frames=1, noise=False)
    t = np.asarray(fr[0].t_ns)[np.asarray(fr[0].channel) == 1]
    return 1e9 / float(t[1] - t[0])


def locked_plan(fe: Any, n: int) -> list[float]:
    fs = fs_channel(fe)
    return [fs / m for m in (24, 12, 6, 48)[:n]] if n < 4 else [fs / m for m in (48, 24, 12, 6)]


def specs(freqs: list[float], powers: list[float], rng: np.random.Generator, tol: float) -> list:
    off = rng.uniform(-tol, tol, len(freqs))
    ph = rng.uniform(0.0, 2 * math.pi, len(freqs))
    return [
        mb.BeaconSpec(
            b,
            f,
            p,
            math.radians(DIRS[b][0]),
            math.radians(DIRS[b][1]),
            float(off[b]),
            float(ph[b]),
        )
        for b, (f, p) in enumerate(zip(freqs, powers, strict=True))
    ]


def angles(dsp: Any, frame: Any, freqs: list[float], b: int = 0) -> tuple[float, float, Any]:
    """Beacon b's nominal angles [deg] (X, Y) and its X pair estimate."""
    cfg = dsp.CoreConfig.default()
    cf = frame.to_core()
    ex = dsp.lockin_multi(cf, 1, 2, freqs)[0][b]
    ey = dsp.lockin_multi(cf, 3, 4, freqs)[0][b]
    ax = math.degrees(dsp.nominal_angle(cfg, (ex.amp[0] - ex.amp[1]) / (ex.amp[0] + ex.amp[1])))
    ay = math.degrees(dsp.nominal_angle(cfg, (ey.amp[0] - ey.amp[1]) / (ey.amp[0] + ey.amp[1])))
    return ax, ay, ex


def crosstalk_deg(
    dsp: Any, fe: Any, freqs: list[float], n_frames: int = 6, tol: float = TOL
) -> float:
    """Largest change of beacon 1's angles [deg] when every other beacon is added at
    10x its power (noise-free windows, clocks drifting within tol, random phases);
    the fit is given the true frequencies."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for i in range(n_frames):
        sp = specs(freqs, [P_WEAK] + [10 * P_WEAK] * (len(freqs) - 1), rng, tol)
        true = [f * (1 + s.freq_offset) for f, s in zip(freqs, sp, strict=True)]
        res = []
        for sub in (sp[:1], sp):
            fr, _ = mb.synth_windows(
                fe, sub, n_frames=1, noise=False, jitter=False, t0_ns=10**9 + i * 2 * 10**7
            )
            assert set(np.unique(fr[0].channel).tolist()) == {1, 2, 3, 4}  # stage 3
            res.append(angles(dsp, fr[0], true)[:2])
        worst = max(worst, abs(res[1][0] - res[0][0]), abs(res[1][1] - res[0][1]))
    return worst


def test_crosstalk_locked_pair_within_target(dsp, fe) -> None:
    """Issue 14: beacon 2 at 10x beacon 1's power moves beacon 1 by <= 0.01 deg."""
    x = crosstalk_deg(dsp, fe, locked_plan(fe, 2))
    assert 1e-5 < x <= 0.01, x


def test_crosstalk_locked_four_within_target(dsp, fe) -> None:
    x = crosstalk_deg(dsp, fe, locked_plan(fe, 4), n_frames=4)
    assert 1e-5 < x <= 0.01, x


def test_crosstalk_unlocked_plan_and_drift_fail(dsp, fe) -> None:
    """The checks above can fail: the 1 / 2 kHz plan (aliases of the strong beacon's
    harmonics on beacon 1's lines) and RC-grade clocks (0.1 %) exceed 0.01 deg."""
    assert crosstalk_deg(dsp, fe, [1000.0, 2000.0], n_frames=3) > 0.02
    assert crosstalk_deg(dsp, fe, locked_plan(fe, 2), n_frames=6, tol=1e-3) > 0.01


def _spread(dsp: Any, fe: Any, sp: list, freqs: list[float], n: int) -> tuple[float, float]:
    # jitter off: the model's noise is then the same draw with or without beacon 2,
    # so the ratio measures the neighbour's effect, not two draws' scatter
    fr, tr = mb.synth_windows(fe, sp, n_frames=n, seed=3, jitter=False)
    xs, nv = [], []
    for f, t in zip(fr, tr, strict=True):
        true = [b["true_frequency_hz"] for b in t["beacons"]]
        true += [freqs[k] for k in range(len(true), len(freqs))]
        ax, _, ex = angles(dsp, f, true)
        xs.append(ax)
        nv.append(ex.noise_var / (ex.amp[0] + ex.amp[1]) ** 2)
    return float(np.std(xs)), float(np.sqrt(np.mean(nv)))


def test_sigma_with_strong_neighbour_within_10_percent(dsp, fe) -> None:
    """Beacon 1's angle spread and reported noise with beacon 2 at 10x vs alone
    (the one-beacon fit): within 10 % (the neighbour's shot noise and the extra
    parameters cost little at this power)."""
    freqs = locked_plan(fe, 2)
    rng = np.random.default_rng(11)
    sp = specs(freqs, [3 * P_WEAK, 30 * P_WEAK], rng, TOL)
    s1, r1 = _spread(dsp, fe, sp[:1], freqs[:1], 150)
    s2, r2 = _spread(dsp, fe, sp, freqs, 150)
    assert 0.9 <= s2 / s1 <= 1.1, (s1, s2)
    assert 0.9 <= r2 / r1 <= 1.1, (r1, r2)


GUARD_LIMIT = 16.0  # guard power / noise: chi2(2)/2 exceeds it with p = e^-16 per line


def _snr_per_beacon(dsp: Any, frames: list, freqs: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and beacon (A1 + A2) / sqrt(mean noise_var), and per frame the guard
    power over its mean: the noise smoothed over the frames, as measure.c smooths
    it, so the thresholds are min_snr and GUARD_LIMIT."""
    a, v, g = [], [], []
    for w in frames:
        e, guard = dsp.lockin_multi(w.to_core(), 1, 2, freqs)
        a.append([x.amp[0] + x.amp[1] for x in e])
        v.append([x.noise_var for x in e])
        g.append(guard)
    snr = np.abs(np.array(a)) / np.sqrt(np.mean(np.array(v), axis=0))
    return snr, np.array(g)


def _dark_guard(dsp: Any, fe: Any, freqs: list[float]) -> float:
    """Mean guard power of noise-only windows [counts^2] (the smoothed noise)."""
    fr, _ = mb.synth_windows(fe, [mb.BeaconSpec(0, freqs[0], 0.0)], n_frames=60, seed=9)
    return float(_snr_per_beacon(dsp, fr, freqs)[1].mean())


def test_noise_only_is_no_signal_per_beacon(dsp, fe) -> None:
    freqs = locked_plan(fe, 4)
    fr, _ = mb.synth_windows(fe, [mb.BeaconSpec(0, freqs[0], 0.0)], n_frames=100, seed=5)
    snr, _ = _snr_per_beacon(dsp, fr, freqs)
    assert snr.max() < dsp.CoreConfig.default().min_snr, snr.max()


def _spliced(fe: Any, a: list, b: list, t_switch_frac: float, seed: int) -> Any:
    """One frame whose samples before t_switch come from scene a, after from b
    (same noise: jitter off, the model's noise does not depend on the beacons)."""
    fa, _ = mb.synth_windows(fe, a, n_frames=1, seed=seed, jitter=False)
    fb, _ = mb.synth_windows(fe, b, n_frames=1, seed=seed, jitter=False)
    t = np.asarray(fa[0].t_ns)
    cut = t < t_switch_frac * float(t.max())
    v = np.where(cut, np.asarray(fa[0].value), np.asarray(fb[0].value))
    w = fa[0]
    return type(w)(w.t0_us, w.seq, w.t_ns, v.astype(np.uint16), w.channel, w.flags)


def test_switching_never_gives_the_wrong_id(dsp, fe) -> None:
    """Beacon 1 off, beacon 2 (10x) on all along or switching on or off at a random
    point of the window, clocks drifting within the tolerance: every window either
    shows beacon 1 below min_snr or trips the guard (its measurements refused);
    steady windows with both beacons and noise-only ones never trip it. Beacon 2
    off gives NO_SIGNAL for beacon 2 while beacon 1 is seen."""
    freqs = locked_plan(fe, 2)
    min_snr = dsp.CoreConfig.default().min_snr
    g0 = _dark_guard(dsp, fe, freqs)
    rng = np.random.default_rng(2)
    switched, steady, b2_off = [], [], []
    dark = [mb.BeaconSpec(0, freqs[0], 0.0)]
    for i in range(40):
        sp = specs(freqs, [P_WEAK, 10 * P_WEAK], rng, TOL)
        only2 = [mb.BeaconSpec(0, freqs[0], 0.0), sp[1]]
        a, b = (dark, only2) if i % 2 else (only2, dark)  # on, then off
        switched.append(_spliced(fe, a, b, float(rng.uniform(0, 1)), seed=100 + i))
        steady.append(_spliced(fe, sp, sp, 0.5, seed=300 + i))
        b2_off.append(_spliced(fe, sp[:1], sp[:1], 0.5, seed=200 + i))
    s, g = _snr_per_beacon(dsp, switched, freqs)
    refused = g / g0 > GUARD_LIMIT
    assert np.all(refused | (s[:, 0] < min_snr)), (s[:, 0][~refused], g[~refused] / g0)
    assert refused.sum() >= 10 and (s[:, 0] >= min_snr).sum() >= 10  # both branches taken
    _, gs = _snr_per_beacon(dsp, steady, freqs)
    assert (gs / g0).max() < GUARD_LIMIT, (gs / g0).max()
    s2, g2 = _snr_per_beacon(dsp, b2_off, freqs)
    assert s2[:, 1].max() < min_snr, s2[:, 1].max()
    assert s2[:, 0].min() > min_snr and (g2 / g0).max() < GUARD_LIMIT
