"""Distance to a surveyed beacon pair from its angular separation
(orvs.dsp.pair_distance = core los.c orvs_los_pair_distance), the LANDING_TARGET
distance of issue 14: the formula against exact geometry, and the whole chain
(two beacons' ADC windows from the time-domain model -> the core's joint lock-in
-> nominal angles -> distance) within 1 % at 40 m."""

from __future__ import annotations

import math

import numpy as np
import pytest

H = 40.0  # m above the pair
BASE = 10.0  # m baseline


def _angles(sensor: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """Sensor looking straight down (z to the ground): angle_x = atan2(ux, uz)."""
    u = p - sensor
    return math.atan2(u[0], u[2]), math.atan2(u[1], u[2])


def _case(dx: float, dy: float) -> tuple[float, float, float, float, float]:
    sensor = np.array([dx, dy, -H])
    b1, b2 = np.array([-BASE / 2, 0.0, 0.0]), np.array([BASE / 2, 0.0, 0.0])
    d_true = float(np.linalg.norm(-sensor))  # to the midpoint
    return (*_angles(sensor, b1), *_angles(sensor, b2), d_true)


def test_symmetric_pair_is_exact(dsp) -> None:
    for dy in (0.0, 3.0, 8.0):  # on the bisector plane: the formula is exact
        ax1, ay1, ax2, ay2, d = _case(0.0, dy)
        assert dsp.pair_distance(ax1, ay1, ax2, ay2, BASE) == pytest.approx(d, rel=1e-5)


def test_offset_along_the_baseline_stays_within_1_percent(dsp) -> None:
    """Off the bisector the pair is seen foreshortened: 3 m along the baseline at
    40 m costs < 1 %, 12 m more than 1 % (the bound is the geometry's, both ways)."""
    ax1, ay1, ax2, ay2, d = _case(3.0, 2.0)
    assert abs(dsp.pair_distance(ax1, ay1, ax2, ay2, BASE) / d - 1.0) < 0.01
    ax1, ay1, ax2, ay2, d = _case(12.0, 0.0)
    assert abs(dsp.pair_distance(ax1, ay1, ax2, ay2, BASE) / d - 1.0) > 0.01


def test_undefined_is_zero(dsp) -> None:
    assert dsp.pair_distance(0.1, 0.0, 0.1, 0.0, BASE) == 0.0  # one direction
    assert dsp.pair_distance(0.1, 0.0, -0.1, 0.0, 0.0) == 0.0  # no baseline
    assert dsp.pair_distance(float("nan"), 0.0, -0.1, 0.0, BASE) == 0.0


def test_distance_through_the_core_within_1_percent_at_40m(dsp) -> None:
    pytest.importorskip("scipy")
    from link_budget import multibeacon as mb
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    fr, _ = mb.synth_windows(fe, [mb.BeaconSpec(0, 1000.0, 0.1e-3)], n_frames=1, noise=False)
    t = np.asarray(fr[0].t_ns)[np.asarray(fr[0].channel) == 1]
    fs = 1e9 / float(t[1] - t[0])
    freqs = [fs / 24, fs / 12]  # the sampling-locked pair (core/README.md)
    ax1, ay1, ax2, ay2, d = _case(1.0, 2.0)
    beacons = [
        mb.BeaconSpec(0, freqs[0], 0.3e-3, ax1, ay1, 5e-5, 0.4),
        mb.BeaconSpec(1, freqs[1], 0.3e-3, ax2, ay2, -7e-5, 2.0),
    ]
    frames, truth = mb.synth_windows(fe, beacons, n_frames=40, seed=4)
    cfg = dsp.CoreConfig.default()
    got = []
    for w, tr in zip(frames, truth, strict=True):
        f = w.to_core()
        true_f = [b["true_frequency_hz"] for b in tr["beacons"]]
        ex, _ = dsp.lockin_multi(f, 1, 2, true_f)
        ey, _ = dsp.lockin_multi(f, 3, 4, true_f)
        ang = []
        for b in range(2):
            xm = (ex[b].amp[0] - ex[b].amp[1]) / (ex[b].amp[0] + ex[b].amp[1])
            ym = (ey[b].amp[0] - ey[b].amp[1]) / (ey[b].amp[0] + ey[b].amp[1])
            tb = tr["beacons"][b]
            # the calibration table's job, done exactly at this point: the model's
            # PSD maps 7 deg to 6.89 deg of the nominal lens model (uncalibrated,
            # the pair's distance would read 2.4 % long)
            cal_x = tb["angle_x_rad"] - dsp.nominal_angle(cfg, tb["xm"])
            cal_y = tb["angle_y_rad"] - dsp.nominal_angle(cfg, tb["ym"])
            ang += [dsp.nominal_angle(cfg, xm) + cal_x, dsp.nominal_angle(cfg, ym) + cal_y]
        got.append(dsp.pair_distance(*ang, BASE))
    err = abs(float(np.mean(got)) / d - 1.0)
    print(f"pair_distance_error_percent {100 * err:.3f}")
    assert err <= 0.01, (float(np.mean(got)), d)
    assert 0.0 < float(np.std(got)) / d < 0.05  # the frames' noise is there, and small
