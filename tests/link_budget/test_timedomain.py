"""Time-domain front-end model: deterministic map, noise statistics, timing rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link_budget import stages as S
from link_budget.frontend import load_frontend
from link_budget.timedomain import FrontEndModel, psd_angles, psd_ratio

FE = load_frontend()
F0 = FE.beacon_modulation.frequency_hz


def ratio(a: float, b: float) -> float:
    return (a - b) / (a + b)


@pytest.mark.parametrize("angles_deg", [(0.0, 0.0), (5.0, -3.0), (-10.0, 8.0), (11.0, 11.0)])
def test_noiseless_window_gives_ideal_xm(oracle, angles_deg) -> None:  # type: ignore[no-untyped-def]
    ax, ay = (math.radians(a) for a in angles_deg)
    m = FrontEndModel(FE, seed=3, noise=False)
    xm_true, ym_true = m.psd_ratio(ax, ay)
    ch, t = oracle.pair_window(1, 2, 10**9, 188)
    codes = m.sample(ch, t, ax, ay, 0.4e-3)
    assert codes.min() > 2 and codes.max() < 65533  # no stage saturates
    xm = ratio(*oracle.template_amplitudes(m, codes, ch, t, (1, 2)))
    assert xm == pytest.approx(float(xm_true), abs=1e-4)
    ch, t = oracle.pair_window(3, 4, 10**9 + 5_000_000, 188)
    codes = m.sample(ch, t, ax, ay, 0.4e-3)
    ym = ratio(*oracle.template_amplitudes(m, codes, ch, t, (3, 4)))
    assert ym == pytest.approx(float(ym_true), abs=1e-4)


def test_stage2_and_stage3_give_the_same_xm(oracle) -> None:  # type: ignore[no-untyped-def]
    ax, ay = math.radians(6.0), math.radians(-2.0)
    m = FrontEndModel(FE, seed=4)
    x3, x2 = [], []
    for k in range(150):
        t0 = 10**9 + k * 20_000_000
        ch, t = oracle.pair_window(1, 2, t0, 198)
        x3.append(
            ratio(*oracle.lockin_amplitudes(m.sample(ch, t, ax, ay, 0.6e-3), ch, t, F0, (1, 2)))
        )
        ch, t = oracle.pair_window(5, 6, t0 + 3_000_000, 198)
        x2.append(
            ratio(*oracle.lockin_amplitudes(m.sample(ch, t, ax, ay, 0.6e-3), ch, t, F0, (5, 6)))
        )
    x3a, x2a = np.array(x3), np.array(x2)
    # stage 2 is noisier in counts (fewer LSB of signal), the mean must agree
    err = math.hypot(x3a.std() / math.sqrt(len(x3a)), x2a.std() / math.sqrt(len(x2a)))
    assert abs(x3a.mean() - x2a.mean()) < 4 * err + 2e-4
    assert abs(x3a.mean() - float(m.psd_ratio(ax, ay)[0])) < 1e-3


def test_snr_scales_linearly_with_power_density(oracle) -> None:  # type: ignore[no-untyped-def]
    snrs = []
    for phi in (0.1e-3, 0.4e-3):
        m = FrontEndModel(FE, seed=5)
        sums = []
        for k in range(120):
            ch, t = oracle.pair_window(1, 2, 10**9 + k * 20_000_000, 198)
            a, b = oracle.lockin_amplitudes(m.sample(ch, t, 0.0, 0.0, phi), ch, t, F0, (1, 2))
            sums.append(a + b)
        s = np.array(sums)
        snrs.append(s.mean() / s.std())
    # the analytic model (Eq. 6.9) is linear in phi: 4x the power, 4x the SNR
    assert snrs[1] / snrs[0] == pytest.approx(4.0, rel=0.2)


@pytest.mark.parametrize(("channel", "stage"), [(1, 3), (5, 2)])
def test_sampled_noise_matches_the_spectrum(channel: int, stage: int) -> None:
    m = FrontEndModel(FE, seed=6)
    t = 10**9 + np.arange(40000, dtype=np.int64) * 21276
    codes = m.sample(np.full(t.size, channel, dtype=np.uint8), t, 0.0, 0.0, 0.0).astype(float)
    lsb = FE.adc.reference_v / 65536
    expect_v = S.noise_rms_v(FE, stage=stage)["total"]
    expect = math.sqrt((expect_v / lsb) ** 2 + FE.adc.input_noise_lsb_rms**2 + 1 / 12)
    assert codes.std() == pytest.approx(expect, rel=0.05)
    # an ADC truncates: the mean code sits half an LSB below V / LSB
    assert codes.mean() == pytest.approx(
        FE.adc.midscale_bias_v / lsb - 0.5, abs=4 * codes.std() / 50
    )


def test_excess_variant_is_noisier_near_1khz() -> None:
    f = np.array([1000.0])
    base = sum(S.noise_psd(FE, f, stage=2).values())
    exc = sum(S.noise_psd(FE, f, stage=2, variant="excess").values())
    assert exc[0] > 3 * base[0]


def test_nonlinearity_size_smoothness_and_inverse() -> None:
    k = FE.detector_half_m / FE.optics.focal_length_m
    a = np.radians(np.linspace(-15, 15, 61))
    xm, _ = psd_ratio(FE, a, 0.0)
    err_deg = np.degrees(np.arctan(xm * k) - a)
    edge12 = np.abs(err_deg[np.isclose(np.abs(np.degrees(a)), 12.0)])
    assert np.all((edge12 > 0.3) & (edge12 < 1.0))  # thesis Fig. 6.7 scale
    assert np.abs(err_deg).max() < 1.5
    assert np.all(np.diff(xm) > 0)  # monotonic -> invertible
    assert np.abs(np.diff(err_deg, 2)).max() < 0.05  # smooth
    ax, ay = np.meshgrid(np.radians(np.linspace(-14, 14, 9)), np.radians(np.linspace(-14, 14, 9)))
    bx, by = psd_angles(FE, *psd_ratio(FE, ax, ay))
    assert np.abs(bx - ax).max() < 1e-9 and np.abs(by - ay).max() < 1e-9
    # the cross term couples the axes: Xm depends on angle_y off axis
    assert abs(float(psd_ratio(FE, 0.2, 0.2)[0] - psd_ratio(FE, 0.2, 0.0)[0])) > 1e-3


def test_times_must_increase_and_inputs_checked() -> None:
    m = FrontEndModel(FE, seed=1)
    ch = np.array([1, 2], dtype=np.uint8)
    m.sample(ch, np.array([1000, 2000]), 0.0, 0.0, 1e-3)
    with pytest.raises(ValueError, match="increase"):
        m.sample(ch, np.array([1500, 2500]), 0.0, 0.0, 1e-3)
    with pytest.raises(ValueError, match="increase"):
        m.sample(ch, np.array([5000, 5000]), 0.0, 0.0, 1e-3)
    with pytest.raises(ValueError, match=r"1\.\.8"):
        m.sample(np.array([9, 1], dtype=np.uint8), np.array([9000, 9500]), 0.0, 0.0, 1e-3)
    with pytest.raises(ValueError, match="power_density"):
        m.sample(ch, np.array([10000, 10500]), 0.0, 0.0, -1.0)
    with pytest.raises(ValueError, match="finite"):
        m.sample(ch, np.array([11000, 11500]), float("nan"), 0.0, 1e-3)
    # a refused call leaves the model usable
    assert m.sample(ch, np.array([12000, 12500]), 0.0, 0.0, 1e-3).dtype == np.uint16


def test_seed_reproduces() -> None:
    t = 10**9 + np.arange(200, dtype=np.int64) * 10638
    ch = np.tile(np.array([1, 2], dtype=np.uint8), 100)
    a = FrontEndModel(FE, seed=11).sample(ch, t, 0.1, 0.0, 1e-3)
    b = FrontEndModel(FE, seed=11).sample(ch, t, 0.1, 0.0, 1e-3)
    c = FrontEndModel(FE, seed=12).sample(ch, t, 0.1, 0.0, 1e-3)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_beacon_frequency_offset_moves_the_fundamental() -> None:
    t = np.arange(20000, dtype=np.int64) * 20000  # 50 ksps, 0.4 s
    ch = np.full(t.size, 1, dtype=np.uint8)
    for off in (0.0, 0.03):
        m = FrontEndModel(FE, seed=2, beacon_freq_offset=off, jitter=False)
        x = m.sample(ch, t + 1000, 0.0, 0.0, 0.3e-3).astype(float)
        spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size)))
        f = np.fft.rfftfreq(x.size, 20e-6)
        assert f[np.argmax(spec)] == pytest.approx(F0 * (1 + off), abs=5.0)


def test_fluorescent_light_adds_in_band_flicker() -> None:
    t = 10**9 + np.arange(20000, dtype=np.int64) * 21276
    ch = np.full(t.size, 1, dtype=np.uint8)
    dark = FrontEndModel(FE, seed=8).sample(ch, t, 0.0, 0.0, 0.0).astype(float)
    fl = FrontEndModel(FE, seed=8, ambient="fluorescent").sample(ch, t, 0.0, 0.0, 0.0).astype(float)
    assert fl.std() > 1.5 * dark.std()
    spec = np.abs(np.fft.rfft((fl - fl.mean()) * np.hanning(fl.size)))
    f = np.fft.rfftfreq(fl.size, 21276e-9)
    peak = f[np.argmax(spec)]
    assert abs(peak / 100.0 - round(peak / 100.0)) < 0.02  # a harmonic of 100 Hz


def test_stage3_saturates_before_stage2() -> None:
    m = FrontEndModel(FE, seed=9)
    t = 10**9 + np.arange(200, dtype=np.int64) * 10638
    ch = np.tile(np.array([1, 5], dtype=np.uint8), 100)
    c = m.sample(ch, t, 0.0, 0.0, 5e-3)
    s3, s2 = c[ch == 1], c[ch == 5]
    assert s3.min() < FE.adc.sat_low_counts or s3.max() > FE.adc.sat_high_counts
    assert FE.adc.sat_low_counts <= s2.min() and s2.max() <= FE.adc.sat_high_counts
