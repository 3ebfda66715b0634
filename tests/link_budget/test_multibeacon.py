"""Several beacons: window synthesis (linearity, truth, frequencies present), the
frequency plans (no harmonic collision within the resolution), and the ORACLE
lock-ins' crosstalk that the README's plan section quotes."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from link_budget import multibeacon as MB
from link_budget.frontend import load_frontend
from orvs import windows

DEG = math.pi / 180


def _specs(p0: float = 0.3e-3, p1: float = 0.3e-3) -> list[MB.BeaconSpec]:
    return [
        MB.BeaconSpec(0, 1000.0, p0, 3 * DEG, 1 * DEG, 0.0004, 0.3),
        MB.BeaconSpec(1, 2000.0, p1, -5 * DEG, 2 * DEG, -0.0007, 1.1),
    ]


@pytest.mark.parametrize("acq", ["simultaneous", "thesis"])
def test_two_beacons_are_the_sum_of_each_alone(acq: str) -> None:
    fe = load_frontend()
    a, b = _specs()
    off = [MB.BeaconSpec(0, 1000.0, 0.0, 0.0, 0.0, 0.0004, 0.3)]
    kw: dict[str, Any] = {"n_frames": 3, "acq_plan": acq, "seed": 5, "jitter": False}
    for noise in (False, True):
        both, _ = MB.synth_windows(fe, [a, b], noise=noise, **kw)
        one, _ = MB.synth_windows(fe, [a], noise=noise, **kw)
        # beacon b alone, on the same clock slot as in the pair (its phase fixed)
        two, _ = MB.synth_windows(
            fe, [MB.BeaconSpec(0, 1000.0, 0.0, 0.0, 0.0, 0.0004, 0.3), b], noise=noise, **kw
        )
        base, _ = MB.synth_windows(fe, off, noise=noise, **kw)
        for fb, f1, f2, f0 in zip(both, one, two, base, strict=True):
            assert np.array_equal(fb.t_ns, f1.t_ns) and np.array_equal(fb.channel, f2.channel)
            d = fb.value.astype(int) - (
                f1.value.astype(int) + f2.value.astype(int) - f0.value.astype(int)
            )
            # noise-free: quantisation only (floor of a sum); with noise (the same draws):
            # the shot noise goes as the sqrt of the total current, a few LSB against the
            # ~200 LSB of noise at stage 3
            assert np.abs(d).max() <= (1 if not noise else 8)
            if noise:
                assert float(np.sqrt(np.mean(d.astype(float) ** 2))) < 3.0
                assert float(np.std(f0.value.astype(float))) > 20.0
            assert np.abs(f1.value.astype(int) - f0.value.astype(int)).max() > 1000


def test_frequencies_present_and_truth() -> None:
    fe = load_frontend()
    frames, truth = MB.synth_windows(fe, _specs(), n_frames=4, noise=False, seed=1)
    orc = MB.TemplateOracle(fe)
    for f, t in zip(frames, truth, strict=True):
        fr = [b["true_frequency_hz"] for b in t["beacons"]]
        assert fr == pytest.approx([1000.4, 1998.6])
        h = MB.oracle_lockin(f, [*fr, 1500.0], harmonics=(1, 3, 5))
        for c, z in h["amp"].items():
            assert abs(z[0]) > 1000 and abs(z[1]) > 500, c  # both beacons there
            assert abs(z[2]) < 0.03 * abs(z[0])  # a frequency nobody sends: ~nothing
        o = orc.fit(f, fr)
        for b in range(2):
            assert o["xm"][b] == pytest.approx(t["beacons"][b]["xm"], abs=2e-4)
            assert o["ym"][b] == pytest.approx(t["beacons"][b]["ym"], abs=2e-4)
        cur = np.array(t["beacons"][0]["electrode_currents_a"])
        assert (cur[0] - cur[1]) / (cur[0] + cur[1]) == pytest.approx(t["beacons"][0]["xm"])


def test_windows_write_the_orvw_format(tmp_path: Path) -> None:
    fe = load_frontend()
    frames, _ = MB.synth_windows(fe, _specs(), n_frames=2, seed=2)
    p = tmp_path / "two.orvw"
    windows.write_windows(p, frames)
    _, back = windows.read_windows(p)
    assert len(back) == 2 and np.array_equal(back[1].value, frames[1].value)


@pytest.mark.parametrize("plan", ["pair", "quad"])
def test_board_plans_have_no_collision_before_sampling(plan: str) -> None:
    fe = load_frontend()
    fr = MB.plan_frequencies(fe, plan)
    tol = fe.beacon_plans[plan].tolerance
    # the thesis window (2.1 ms): every fitted line (k <= 5) of a beacon >= 1/T from
    # every line of another, drift included (the (48, 24) pair's 490 / 979 Hz
    # fundamentals are 1.03 x 1/T apart there, 2.00 x in the simultaneous window)
    r = MB.plan_collisions(fe, fr, fe.firmware.thesis_window_s, math.inf, tolerance=tol)
    if plan == "pair":
        assert r["collisions"] == [] and r["min_separation_in_resolution"] > 1.0
    else:
        # the quad's 500 Hz beacon: its 25th and higher harmonics (amplitude < 1e-3
        # of the fundamental... but counted) are within 1/T of the 4 kHz beacon's lines
        assert all(c["a"]["harmonic"] >= 25 for c in r["collisions"])


def test_bad_plans_collide() -> None:
    fe = load_frontend()
    for bad in ((1000.0, 3000.0), (1000.0, 1200.0), (1000.0, 1500.0, 2500.0)):
        r = MB.plan_collisions(fe, bad, 0.0021, math.inf, tolerance=0.001)
        assert r["collisions"], bad
        assert r["min_separation_in_resolution"] < 1.0


def test_crosstalk_template_oracle_small_harmonic_oracle_large() -> None:
    """The README's plan finding: with beacon 1 at 10x beacon 0's power, a harmonic
    lock-in (k = 1, 3, 5) moves beacon 0 by ~0.1 deg through beacon 1's unfitted,
    aliased harmonics; the whole-waveform template fit by < 0.01 deg. On the 1 / 2 kHz
    plan the finding was made on (not locked to the sampling, RC clocks)."""
    fe = load_frontend()
    fr = (1000.0, 2000.0)
    h = MB.crosstalk(fe, fr, acq_plan="thesis", n_frames=4, tolerance=1e-3)
    assert h["crosstalk_max_deg"] > 0.03
    t = MB.crosstalk(fe, fr, acq_plan="thesis", n_frames=4, template=True, tolerance=1e-3)
    assert t["crosstalk_max_deg"] < 0.005


def test_two_beacon_fig68_oracle(tmp_path: Path) -> None:
    from link_budget.plot import plot_two_beacons

    fe = load_frontend()
    tb = MB.two_beacon_sweep(fe, (1000.0, 2000.0), [0.3e-3, 3e-3], n_frames=25)
    lo, hi = tb["rows"]
    for b in range(2):
        # noise-limited: ten times the power, about ten times less noise
        assert 5.0 < lo["beacons"][b]["alone"] / hi["beacons"][b]["alone"] < 20.0
        # the other beacon in view costs little (25 frames: +-20 %)
        assert 0.6 < lo["beacons"][b]["joint"] / lo["beacons"][b]["alone"] < 1.6
    p = plot_two_beacons(tb, tmp_path / "two.png")
    assert p.stat().st_size > 10_000
