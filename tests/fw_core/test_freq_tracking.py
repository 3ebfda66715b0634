"""Frequency acquisition and tracking of the lock-in, through the core (orvs.dsp)
on the link budget's noiseless time-domain front end.

The acquisition (3-point search) leaves ~1.3 Hz; the phase loop removes it on
the next frames. A beacon phase jump between frames is not a frequency error:
before the loop's gate it pulled the tracked frequency up to 9 Hz off and Xm by
up to 7e-4 (back-to-back simultaneous frames, 0.5 rad)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link_budget import sweep
from link_budget.frontend import load_frontend
from link_budget.timedomain import FrontEndModel
from orvs import dsp

AX, AY = math.radians(4.0), math.radians(-7.0)
PHI = 0.5e-3  # W/m^2: stage 3 on both axes


def model(offset: float, phase: float = 1.0) -> FrontEndModel:
    return FrontEndModel(
        load_frontend(),
        noise=False,
        jitter=False,
        beacon_phase_rad=phase,
        beacon_freq_offset=offset,
    )


@pytest.mark.parametrize("offset", [0.0, 0.03, -0.03])
@pytest.mark.parametrize("plan", ["thesis", "simultaneous"])
def test_tracked_frequency_settles_within_0p05_hz(plan: str, offset: float) -> None:
    m_ = model(offset)
    core = dsp.Core(sweep.core_config(dsp, sweep.Config(plan, "lockin", 1)))
    t0 = sweep.T0_NS
    errs = []
    for _ in range(15):
        _, m = core.acquire(lambda ch, t: m_.sample(ch, t, AX, AY, PHI), t0)
        t0 = core.frame_end_ns  # back to back: the shortest phase-loop interval
        assert m is not None and m.valid
        errs.append(core.freq_hz - m_.f_beacon)
    assert abs(errs[0]) < 3.0  # the acquisition's parabola
    assert np.max(np.abs(errs[3:])) < 0.05, errs


@pytest.mark.parametrize("gap_ns", [0, 20_000_000])
@pytest.mark.parametrize("jump", [0.5, 3.0])
@pytest.mark.parametrize("plan", ["thesis", "simultaneous"])
def test_phase_jump_does_not_corrupt_xm(plan: str, jump: float, gap_ns: int) -> None:
    before, after = model(0.001, 1.0), model(0.001, 1.0 + jump)
    xm_true, ym_true = before.psd_ratio(AX, AY)
    core = dsp.Core(sweep.core_config(dsp, sweep.Config(plan, "lockin", 1)))
    t0 = sweep.T0_NS
    dxm, df = [], []
    for k in range(30):
        src = before if k < 15 else after
        _, m = core.acquire(lambda ch, t, src=src: src.sample(ch, t, AX, AY, PHI), t0)
        t0 = t0 + gap_ns if gap_ns else core.frame_end_ns
        assert m is not None and m.valid
        dxm.append(max(abs(m.xm - float(xm_true)), abs(m.ym - float(ym_true))))
        df.append(abs(core.freq_hz - before.f_beacon))
    # after the jump as good as before it (1e-4: the noiseless model's floor)
    assert max(dxm[15:]) < 1e-4, dxm
    assert max(df[15:]) < 0.05, df
