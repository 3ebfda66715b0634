"""The lock-in estimator against the Cramer-Rao bound of its window.

The link budget (issue 3) relies on it: the best estimator within 1.5 dB of the
CRB of Xm wherever no stage saturates. The bound is computed here for the same
band-passed square wave the scene generates (known shape; unknown offsets,
amplitudes and beacon phase), from all samples of the frame, so the estimator's
whole-period window and its harmonic truncation count against it.
"""

from __future__ import annotations

import numpy as np
import pytest


def wave(th):
    w, dw = np.sin(th), np.cos(th)
    for n in range(3, 17, 2):
        g = 2.0 / (1 + n * n)
        w = w + g * np.sin(n * th - 0.2 * n)
        dw = dw + g * n * np.cos(n * th - 0.2 * n)
    return w, dw


def crb_xm(frame, a1, a2, freq, phase, sigma, ch=(1, 2)):
    """CRB of Xm = (A1 - A2)/(A1 + A2) for params (o1, o2, A1, A2, phase)."""
    fim = np.zeros((5, 5))
    t_abs = (frame.t0_us * 1000 + frame.t_ns.astype(np.int64)) * 1e-9
    for c, (amp, oi, ai) in enumerate(((a1, 0, 2), (a2, 1, 3))):
        sel = frame.channels == ch[c]
        w, dw = wave(2 * np.pi * freq * t_abs[sel] + phase)
        J = np.zeros((sel.sum(), 5))
        J[:, oi] = 1.0
        J[:, ai] = w
        J[:, 4] = amp * dw
        fim += J.T @ J / sigma**2
    s = a1 + a2
    g = np.array([0, 0, 2 * a2 / s**2, -2 * a1 / s**2, 0])
    return g @ np.linalg.solve(fim, g)


@pytest.mark.parametrize("plan", [1, 0])
def test_lockin_within_1p5_db_of_crb(dsp, make_scene, plan):
    a1, a2, sigma, freq, phase = 900.0, 450.0, 40.0, 1013.0, 0.4
    fn = make_scene((a1, a2, 700.0, 700.0), freq_hz=freq, phase=phase, noise=sigma, seed=11)
    res = {}
    for est in (dsp.Estimator.LOCKIN, dsp.Estimator.RECTIFIED):
        core = dsp.Core(dsp.CoreConfig.default().replace(plan=plan, estimator=est))
        t = 0
        xs, crbs = [], []
        for i in range(1300):
            frame, m = core.acquire(fn, t)
            t = core.frame_end_ns
            if i < 20:
                continue  # tracking and noise smoothing settle
            assert m.valid
            xs.append(m.xm)
            if i % 100 == 0:
                crbs.append(crb_xm(frame, a1, a2, freq, phase, sigma))
        var = float(np.var(xs))
        res[est.name] = 10 * np.log10(var / np.mean(crbs))
    print(f"plan {plan}: dB above the CRB of Xm: {res}")
    assert res["LOCKIN"] < 1.5
    assert res["LOCKIN"] > -0.3  # a bound: never (much) below it
    assert res["LOCKIN"] < res["RECTIFIED"]
