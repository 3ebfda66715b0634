"""Noise alone is NO_SIGNAL: 3000 frames of the link budget's front end without a
beacon (excess-noise variant), both plans, both estimators on the same samples.
At min_snr = 3 with the pooled noise estimate one axis passed in 2.6 % (lockin)
/ 6.9 % (rectified) of frames; min_snr = 5 with the per-harmonic noise and the
dof-aware threshold: p ~ 4e-6 per axis-frame, so none is expected."""

from __future__ import annotations

import pytest

from link_budget import sweep
from link_budget.frontend import load_frontend
from link_budget.timedomain import FrontEndModel
from orvs import dsp


@pytest.mark.parametrize("plan", ["thesis", "simultaneous"])
def test_noise_only_frames_are_no_signal(plan: str) -> None:
    model = FrontEndModel(load_frontend(), seed=11, variant="excess")
    lock = dsp.Core(sweep.core_config(dsp, sweep.Config(plan, "lockin", 1)))
    rect = dsp.Core(sweep.core_config(dsp, sweep.Config(plan, "rectified", 1)))
    both = dsp.Status.NO_SIGNAL_X | dsp.Status.NO_SIGNAL_Y
    t0 = sweep.T0_NS
    passed = {"lockin": 0, "rectified": 0}
    for _ in range(3000):
        frame, m = lock.acquire(lambda ch, t: model.sample(ch, t, 0.0, 0.0, 0.0), t0)
        m2 = rect.process(frame)  # the same samples (no beacon: both stay at stage 3)
        assert m is not None and m2 is not None
        passed["lockin"] += (m.status & both) != both
        passed["rectified"] += (m2.status & both) != both
        t0 = lock.frame_end_ns + 1_000_000
    assert passed == {"lockin": 0, "rectified": 0}
