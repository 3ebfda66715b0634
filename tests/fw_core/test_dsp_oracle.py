"""Each estimator of the C core against a numpy oracle on the same buffers.

The oracles are independent double-precision implementations of the documented
algorithms (orvs_fw/core/src/demod.c): rectified = mean removal + mean absolute
deviation; lockin = least-squares fit of offset + odd harmonics over the whole
periods, template from the pair sum with harmonic shrinkage, projection, noise
from the difference orthogonal to the sum, per harmonic.
"""

from __future__ import annotations

import numpy as np
import pytest

HARM = (1, 3, 5)
WIENER_K = 6.0


def frames(dsp, make_scene, plan, n=3, **kw):
    cfg = dsp.CoreConfig.default().replace(plan=plan)
    core = dsp.Core(cfg)
    fn = make_scene((3000.0, 1200.0, 500.0, 2500.0), **kw)
    out = []
    t = 10_000_000
    for _ in range(n):
        f, _m = core.acquire(fn, t)
        t = core.frame_end_ns
        out.append(f)
    return cfg, out


def oracle_rectified(f, a, b):
    amps = []
    for ch in (a, b):
        v = f.values[f.channels == ch].astype(np.float64)
        amps.append(np.mean(np.abs(v - v.mean())))
    return np.array(amps)


def _chan(f, ch):
    sel = f.channels == ch
    return f.t_ns[sel].astype(np.int64), f.values[sel].astype(np.float64)


def oracle_lockin(f, a, b, freq):
    ta, va = _chan(f, a)
    tb, vb = _chan(f, b)
    lo, hi = min(ta[0], tb[0]), max(ta[-1], tb[-1])
    t_ref = lo + (hi - lo) // 2
    d = [(t[-1] - t[0]) * 1e-9 / (len(t) - 1) for t in (ta, tb)]
    cov = min(len(ta) * d[0], len(tb) * d[1])
    periods = np.floor(cov * freq + 1e-3)
    wins = []
    for t, v, dc in ((ta, va, d[0]), (tb, vb, d[1])):
        m = min(int(periods / (freq * dc) + 0.5), len(t))
        skip = (len(t) - m) // 2
        wins.append((t, v, skip, m))
    mmin = min(w[3] for w in wins)
    nh = 1
    while nh < 3 and HARM[nh] * freq * max(d) < 0.4 and mmin >= 2 * (1 + 2 * (nh + 1)):
        nh += 1
    coefs, used = [], []
    for t, v, skip, m in wins:
        mean_all = v.mean()
        tt, vv = t[skip : skip + m], v[skip : skip + m]
        th = 2 * np.pi * freq * (tt - t_ref) * 1e-9
        cols = [np.ones_like(th)]
        for h in HARM[:nh]:
            cols += [np.cos(h * th), np.sin(h * th)]
        X = np.stack(cols, axis=1)
        c, *_ = np.linalg.lstsq(X, vv - mean_all, rcond=None)
        coefs.append(c[1:])
        used.append(m)
    ca, cb = coefs
    T, D = ca + cb, ca - cb
    perp = D @ D - (D @ T) ** 2 / (T @ T)
    v = max(perp / (2 * nh - 1), (2 / used[0] + 2 / used[1]) / 12)
    tw = T.copy()
    for h in range(1, nh):
        e = T[2 * h] ** 2 + T[2 * h + 1] ** 2
        w = 1 - WIENER_K * v / e if e > WIENER_K * v else 0.0
        tw[2 * h : 2 * h + 2] *= w
    k = np.hypot(tw[0], tw[1]) / (tw @ tw)
    amp = np.array([ca @ tw * k, cb @ tw * k])
    # per-harmonic noise of D orthogonal to T: E|q_h|^2 = 2 v_h - f_h sum_k f_k v_k
    q = D - (D @ T) / (T @ T) * T
    e = np.array([q[2 * h : 2 * h + 2] @ q[2 * h : 2 * h + 2] for h in range(nh)])
    fh = np.array([T[2 * h : 2 * h + 2] @ T[2 * h : 2 * h + 2] for h in range(nh)]) / (T @ T)
    vh = 0.5 * (e + fh * (fh @ e) / (2 - fh @ fh))
    vh = np.maximum(vh, (2 / used[0] + 2 / used[1]) / 12)
    share = np.array([tw[2 * h : 2 * h + 2] @ tw[2 * h : 2 * h + 2] for h in range(nh)]) / (tw @ tw)
    noise = (vh @ share) * (tw[0] ** 2 + tw[1] ** 2) / (tw @ tw)
    return amp, noise, used


def oracle_ess(f, a, b, freq):
    """Explained energy of the harmonic fit over all samples (tracking criterion)."""
    e = 0.0
    for ch in (a, b):
        t, v = _chan(f, ch)
        th = 2 * np.pi * freq * (t - t.mean()) * 1e-9
        X = np.stack([np.ones_like(th)] + [g(h * th) for h in HARM for g in (np.cos, np.sin)], 1)
        y = v - v.mean()
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        e += c @ (X.T @ y)
    return e


@pytest.mark.parametrize("plan", [0, 1])
def test_rectified_matches_oracle(dsp, make_scene, plan):
    cfg, fs = frames(dsp, make_scene, plan, noise=5.0)
    for f in fs:
        for a, b in ((1, 2), (3, 4)):
            e = dsp.rectified(f, a, b, cfg)
            np.testing.assert_allclose(e.amp, oracle_rectified(f, a, b), rtol=2e-5)
            assert list(e.n) == [np.sum(f.channels == a), np.sum(f.channels == b)]
            assert not e.saturated


@pytest.mark.parametrize("plan", [0, 1])
@pytest.mark.parametrize("offset", [-0.03, 0.0, 0.03])
def test_lockin_matches_oracle(dsp, make_scene, plan, offset):
    freq = 1000.0 * (1 + offset)
    cfg, fs = frames(dsp, make_scene, plan, freq_hz=freq, noise=8.0, phase=1.1 + offset)
    for f in fs:
        for a, b in ((1, 2), (3, 4)):
            e = dsp.lockin(f, a, b, freq, cfg)
            amp, noise, used = oracle_lockin(f, a, b, freq)
            np.testing.assert_allclose(e.amp, amp, rtol=1e-4)
            # the fundamental's noise is a ~1e-4 residual of the coefficients
            # (SNR ~ 2e4 here): float rounding leaves ~0.5 % in its square
            assert e.noise_var == pytest.approx(noise, rel=1e-2)
            assert list(e.n) == used
            assert e.freq_hz == pytest.approx(freq)


@pytest.mark.parametrize("plan", [0, 1])
@pytest.mark.parametrize("offset", [-0.03, 0.012, 0.03])
def test_track_freq_against_dense_search(dsp, make_scene, plan, offset):
    freq = 1000.0 * (1 + offset)
    cfg, fs = frames(dsp, make_scene, plan, n=1, freq_hz=freq, noise=3.0)
    f = fs[0]
    got = dsp.track_freq(f, 1, 2, 1000.0, cfg.freq_tol)
    grid = np.linspace(950.0, 1050.0, 2001)
    best = grid[np.argmax([oracle_ess(f, 1, 2, g) for g in grid])]
    assert got == pytest.approx(best, abs=0.6)
    assert got == pytest.approx(freq, abs=2.0)


def test_pure_sine_amplitude_exact(dsp, make_scene):
    """No unmodelled harmonics, no noise: the fit returns the amplitudes."""
    cfg, fs = frames(dsp, make_scene, 1, n=1, harmonics=False, freq_hz=1013.0, phase=0.7)
    f = fs[0]
    e = dsp.lockin(f, 1, 2, 1013.0, cfg)
    np.testing.assert_allclose(e.amp, [3000.0, 1200.0], atol=0.6)
    # the reported phase: sin(th) = cos(th - pi/2), th = 2 pi f t_abs + 0.7
    t_ref_abs = (f.t0_us * 1000 + e.t_ref_ns) * 1e-9
    want = (2 * np.pi * 1013.0 * t_ref_abs + 0.7 - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi
    assert e.phase_rad == pytest.approx(want, abs=1e-3)


@pytest.mark.parametrize("plan", [0, 1])
def test_lockin_matches_oracle_jittered_times(dsp, make_scene, plan):
    """Sample times off the regular grid (clock jitter): the core takes the
    direct normal-equation path instead of the closed form for uniform steps."""
    cfg, fs = frames(dsp, make_scene, plan, n=2, freq_hz=1021.0, noise=8.0)
    rng = np.random.default_rng(5)
    for f in fs:
        jit = rng.integers(-400, 400, f.n)
        jit[0] = 0
        f.t_ns = (f.t_ns.astype(np.int64) + jit).astype(np.uint32)
        for a, b in ((1, 2), (3, 4)):
            e = dsp.lockin(f, a, b, 1021.0, cfg)
            amp, noise, used = oracle_lockin(f, a, b, 1021.0)
            np.testing.assert_allclose(e.amp, amp, rtol=1e-4)
            assert e.noise_var == pytest.approx(noise, rel=2e-3)
            assert list(e.n) == used
