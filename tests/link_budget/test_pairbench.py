"""Two beacons through the C core (link_budget.pairbench, `orvs link-budget bench
--beacons 2`): each headline figure against its truth and its target, from both
sides, and a deliberately broken input that makes it fail."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from link_budget import multibeacon as MB
from link_budget import pairbench as PB
from link_budget.frontend import load_frontend
from link_budget.pairgeom import pair_bound
from link_budget.timedomain import model_caltable

pytest.importorskip("scipy")  # the CRB's Cholesky


@pytest.fixture(scope="module")
def fe() -> Any:
    return load_frontend()


@pytest.fixture(scope="module")
def bench(fe: Any) -> dict[str, Any]:
    """The bench's own defaults (2000 measurements), the crosstalk with its 12 frames."""
    return PB.run_pair_bench(fe)


@pytest.fixture(scope="module")
def fs() -> float:
    return MB.plan_channel_rate_hz()


def test_scene_is_the_issue_s(bench: dict[str, Any]) -> None:
    s = bench["scene"]
    assert (s["beacon"], s["height_m"], s["baseline_m"]) == ("B", 40.0, 10.0)
    assert s["distance_m"] == 40.0 and s["range_m"] == pytest.approx(math.hypot(40, 5))
    assert bench["frequencies_hz"] == pytest.approx([489.597, 979.194], abs=1e-3)  # (48, 24)
    assert bench["clock_tolerance"] == 1e-4
    # the pair's sum sits just under stage 3's clip (0.97 mW/m^2; 490 Hz passes
    # stage 1 more than 979 Hz, likely): seed 1 has two windows
    # that clip, each followed by the loop's 8-frame switch guard, 0.9 % invalid
    assert 0.98 <= bench["valid_fraction"] < 1.0, bench["valid_fraction"]
    # each beacon on its side of the axis, at atan(5 / 40)
    a = math.degrees(math.atan2(5, 40))
    assert bench["per_beacon"][0]["angle_deg"] == pytest.approx([-a, 0.0])
    assert bench["per_beacon"][1]["angle_deg"] == pytest.approx([a, 0.0])


def test_pair_distance_within_1_percent(bench: dict[str, Any]) -> None:
    """Target <= 1 % at 40 m. Per measurement the distance scatters by ~2 % (its
    bound 1.7 %), so 2000 measurements know the mean to ~0.05 %: the calibrated
    core's error is well inside 0.3 %, and it is not exactly zero."""
    e = bench["pair_distance_error_percent"]
    assert 0.0 <= e < 0.3, e
    assert bench["pair_distance_m"] == pytest.approx(40.0, rel=0.003)
    # the per-measurement scatter is the bound's, within the estimator's loss
    assert 1.0 <= bench["pair_distance_sigma_percent"] / bench["pair_distance_crb_percent"] < 1.4


def test_pair_distance_uncalibrated_reads_long(fe: Any) -> None:
    """The broken input: angles through the nominal lens model (a table of the
    ideal PSD, no nonlinearity) read the separation short and the distance long,
    by ~1.5 % (7.13 deg reads 7.02 deg: 40.62 m noise-free): beyond the 1 % target."""
    scene = PB.pair_scene(fe)
    freqs = MB.plan_frequencies(fe, "pair")
    nominal = model_caltable(
        fe.replace(**{"nonlinearity.edge_cubic": 0.0, "nonlinearity.cross_quadratic": 0.0})
    )
    m = PB.pair_measurements(fe, scene, freqs, n_frames=200, tolerance=1e-4, seed=2, table=nominal)
    err = 100.0 * (float(np.nanmean(m["distance_m"])) / 40.0 - 1.0)
    assert 1.1 < err < 2.0, err


def test_crosstalk_within_target_and_not_zero(bench: dict[str, Any]) -> None:
    """Target <= 0.01 deg (beacon 2 at 10x); the figure is a real change (the
    aliased harmonics' residue, quantisation), not a zero by construction."""
    assert 5e-4 < bench["crosstalk_deg"] <= 0.01, bench["crosstalk_deg"]
    assert bench["crosstalk_rms_deg"] <= bench["crosstalk_deg"]


@pytest.mark.parametrize(
    ("what", "kw", "lo"),
    [
        ("free 1 / 2 kHz plan", {"freqs": (1000.0, 2000.0)}, 0.03),
        ("RC clocks (0.1 %)", {"tolerance": 1e-3}, 0.015),
        ("no frequency tracking", {"tracked": False}, 0.012),
    ],
)
def test_crosstalk_broken_inputs_fail(fe: Any, what: str, kw: dict[str, Any], lo: float) -> None:
    scene = PB.pair_scene(fe)
    args: dict[str, Any] = {
        "freqs": MB.plan_frequencies(fe, "pair"),
        "tolerance": 1e-4,
        "n_frames": 8,
        **kw,
    }
    freqs = args.pop("freqs")
    x = PB.crosstalk(fe, scene, freqs, **args)["max_deg"]
    assert x > lo > 0.01, (what, x)


def test_crosstalk_sigma_ratio(bench: dict[str, Any], fe: Any) -> None:
    """Target: within 10 % of the one-beacon fit. The locked plan's combs are
    orthogonal, so the truth is ~1: held to 2 %, and a neighbour within the
    window's resolution (600 Hz, 110 Hz from 489.6 Hz where 1 / T = 245 Hz over
    the 4.1 ms window: not orthogonal) fails it."""
    assert 0.98 < bench["crosstalk_sigma_ratio"] < 1.02
    sig = bench["crosstalk_sigma_deg"]
    assert 0.5 < sig["alone"] < 3.0  # the weak beacon: ~1.4 deg at 0.06 mW/m^2
    bad = PB.crosstalk_sigma_ratio(
        fe, PB.pair_scene(fe), (MB.plan_frequencies(fe, "pair")[0], 600.0), tolerance=1e-4
    )
    assert bad["ratio"] > 1.1, bad


def test_heading_gap_to_bound(bench: dict[str, Any]) -> None:
    """Through the core's several-beacon loop the (48, 24) pair's heading sits
    0.29 dB above its bound (seeds 2, 3: 0.76, 0.62 dB; floors 0.006 - 0.017 deg
    against ~0.115 deg of noise in the loop's 4.1 ms window): held from both
    sides, +-0.14 dB of Monte Carlo; it cannot beat the bound by more than that."""
    assert bench["demodulator"] == "loop"
    g = bench["heading_gap_to_bound_db"]
    assert -0.3 < g < 1.0, g
    assert 0.1 < bench["heading_gap_se_db"] < 0.2  # 2000 measurements
    assert g == pytest.approx(
        20 * math.log10(bench["heading_sigma_deg"] / bench["heading_crb_deg"])
    )


def test_heading_gap_target_1p5_db(bench: dict[str, Any], fe: Any, fs: float) -> None:
    """Issue 14's target, heading within 1.5 dB of its bound: met by the board's
    (48, 24) pair; the (12, 6) pair (both beacons above fs_ch / 24, their folded
    harmonics M -+ 1 on their own fundamentals) through the same loop misses it."""
    assert bench["heading_gap_to_bound_db"] <= 1.5
    bad = PB.run_pair_bench(fe, n=300, frequencies_hz=(fs / 12, fs / 6), n_crosstalk=2, n_sigma=20)
    assert bad["demodulator"] == "loop"
    assert bad["heading_gap_to_bound_db"] > 1.5, bad["heading_gap_to_bound_db"]


def test_heading_gap_of_the_former_24_12_pair(fe: Any, fs: float) -> None:
    """Why the board's pair is (48, 24): the former (24, 12) pair's beacon at
    fs_ch / 12 has a 0.08 deg phase floor (link_budget/README.md "The core's
    phase floor"), which keeps its heading 1.5 - 1.6 dB from its bound through
    the same loop (1.54 dB at seed 1, at the target within its +-0.14 dB), and its
    distance and crosstalk meet theirs."""
    o = PB.run_pair_bench(fe, frequencies_hz=(fs / 24, fs / 12), n_crosstalk=2, n_sigma=20)
    assert o["demodulator"] == "loop"
    assert 1.0 < o["heading_gap_to_bound_db"] < 2.2, o["heading_gap_to_bound_db"]
    f1 = o["per_beacon"][1]["phase_floor_deg"]
    assert 0.04 < min(f1) and max(f1) < 0.12, f1
    assert o["pair_distance_error_percent"] < 0.3


def test_heading_sigma_is_the_geometry_of_the_beacons_sigmas(bench: dict[str, Any]) -> None:
    """The truth of the heading figure from the other side: the image baseline's
    direction scatters as the beacons' across-baseline (y) sigmas over the
    separation (pairgeom's bound evaluated at the measured sigmas), within the
    Monte Carlo's few %; and the bound is pairgeom's at the CRBs."""
    b0, b1 = bench["per_beacon"]
    ang = np.radians(b0["angle_deg"] + b1["angle_deg"])
    meas = np.radians(b0["sigma_deg"] + b1["sigma_deg"])
    crb = np.radians(b0["crb_deg"] + b1["crb_deg"])
    assert bench["heading_sigma_deg"] == pytest.approx(
        pair_bound(ang, meas, 10.0).heading_sigma_deg, rel=0.06
    )
    assert bench["heading_crb_deg"] == pytest.approx(
        pair_bound(ang, crb, 10.0).heading_sigma_deg, rel=1e-6
    )
    # near the axis: sqrt(sy1^2 + sy2^2) / separation
    sep = ang[2] - ang[0]
    assert bench["heading_crb_deg"] == pytest.approx(
        math.degrees(math.hypot(crb[1], crb[3]) / sep), rel=0.02
    )


def test_heading_gap_broken_by_a_beacon_at_fs_over_6(fe: Any, fs: float) -> None:
    """The broken input: beacon 1 at fs_ch / 6 (the quad's highest) has its 5th and
    7th harmonics folded onto its fundamental with the round-robin's phase, a
    ~0.35 deg phase-dependent error: the heading gap goes far past 1.5 dB."""
    o = PB.run_pair_bench(fe, n=300, frequencies_hz=(fs / 24, fs / 6), n_crosstalk=2, n_sigma=20)
    assert o["heading_gap_to_bound_db"] > 3.0
    assert o["per_beacon"][1]["phase_floor_deg"][1] > 0.2


def test_per_beacon_noise_against_its_bound(bench: dict[str, Any]) -> None:
    """Each beacon's sigma is at or above its CRB (by the 2000 measurements'
    3 % at most below) and within 3 dB of it; the phase floor explains part of
    beacon 1's gap: sigma^2 >= CRB^2 + floor^2 - Monte Carlo; the loop's own
    reported sigma is the measured spread within 25 %."""
    for b in bench["per_beacon"]:
        for s, c, f, g in zip(
            b["sigma_deg"], b["crb_deg"], b["phase_floor_deg"], b["gap_to_bound_db"], strict=True
        ):
            assert 0.97 < s / c < 10 ** (3.0 / 20), (b["beacon"], s, c)
            assert g == pytest.approx(20 * math.log10(s / c))
            assert s * s > 0.9 * (c * c + f * f)
        for r, m in zip(b["reported_sigma_deg"], b["sigma_deg"], strict=True):
            assert 0.8 < r / m < 1.25, (b["beacon"], r, m)
    f0, f1 = (b["phase_floor_deg"] for b in bench["per_beacon"])
    # fs/48 vs fs/24: the figures link_budget/README.md "Two beacons through the core"
    # quotes (the fs/12 floor: test_heading_gap_of_the_former_24_12_pair)
    assert 0.005 < min(f0) and max(f0) < 0.025, (f0, "README's phase floor changed")
    assert 0.003 < min(f1) and max(f1) < 0.015, (f1, "README's phase floor changed")
    # a whole-waveform fit (the template ORACLE, each channel at its own sample
    # times) has no such floor: the core's harmonic fit is what leaves it
    for b in bench["per_beacon"]:
        assert max(b["phase_floor_template_oracle_deg"]) < 0.002


def test_bad_pair_inputs(fe: Any) -> None:
    from orvs.errors import OrvsError

    with pytest.raises(OrvsError, match="field of view"):
        PB.run_pair_bench(fe, n=20, height_m=15.0)
    with pytest.raises(OrvsError, match="expected 2 beacon frequencies"):
        PB.run_pair_bench(fe, n=20, frequencies_hz=(1000.0,))
    with pytest.raises(OrvsError, match="beacon clock"):
        PB.clock_tolerance(fe, "atomic")
    with pytest.raises(OrvsError, match="beacon 'Z'"):
        PB.pair_scene(fe, "Z")


def test_model_caltable_inverts_the_psd(fe: Any) -> None:
    """The bench's calibration: the core's lookup in the model's table returns the
    angles the model's PSD map was fed, to < 0.001 deg inside the housing FOV."""
    from link_budget.timedomain import psd_ratio
    from orvs import dsp

    rng = np.random.default_rng(0)
    ax, ay = np.radians(rng.uniform(-11.5, 11.5, (2, 300)))
    xm, ym = psd_ratio(fe, ax, ay)
    gx, gy, st = dsp.caltable_lookup(model_caltable(fe), xm, ym)
    assert not st.any()
    err = np.degrees(np.hypot(gx - ax, gy - ay))
    assert err.max() < 1e-3
    assert err.max() > 1e-6  # a real interpolation, not the identity


def _lone_beacon_floor_deg(fe: Any, f_hz: float, offset_conversions: int, n: int = 24) -> float:
    """Noise-free spread over the beacon's phase [deg] of one beacon's X angle from
    the core's fit of a hand-built pair window: channel 1 every 4 conversions,
    channel 2 ``offset_conversions`` later (2 in the simultaneous plan)."""
    from link_budget.timedomain import FrontEndModel
    from orvs import dsp

    per = int(MB.conversion_period_ns())
    ax = math.radians(7.13)
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(n):
        ph = float(rng.uniform(0, 2 * math.pi))
        fe_b = fe.replace(**{"beacon_modulation.frequency_hz": f_hz})
        ma, mb = (
            FrontEndModel(fe_b, seed=0, noise=False, jitter=False, beacon_phase_rad=ph)
            for _ in range(2)
        )
        t0 = 10**9
        ta = t0 + np.arange(51, dtype=np.int64) * 4 * per
        tb = ta + offset_conversions * per
        v = np.concatenate([ma.sample(np.ones(51, np.uint8), ta, ax, 0.0, 0.45e-3),
                            mb.sample(np.full(51, 2, np.uint8), tb, ax, 0.0, 0.45e-3)])  # fmt: skip
        ch = np.repeat(np.array([1, 2], np.uint8), 51)
        t = np.concatenate([ta, tb])
        o = np.argsort(t, kind="stable")
        t0_us = t0 // 1000
        fr = dsp.Frame(
            t0_us, 0, ch[o], v[o].astype(np.uint16), (t[o] - t0_us * 1000).astype(np.uint32), 0
        )
        e = dsp.lockin_multi(fr, 1, 2, [f_hz])[0][0]
        xm = (e.amp[0] - e.amp[1]) / (e.amp[0] + e.amp[1])
        errs.append(xm - float(ma.psd_ratio(ax, 0.0)[0]))
    return math.degrees(float(np.std(errs)) * fe.detector_half_m / fe.optics.focal_length_m)


def test_phase_floor_is_the_pairs_sampling_offset(fe: Any, fs: float) -> None:
    """The README's mechanism: at fs_ch / 12 the folded harmonics sit on the
    fitted lines; with the pair's channels sampled at the same instants they are
    common to both and cancel in the ratio (no floor); two conversions apart, as
    the simultaneous plan samples them, they do not (~0.065 deg)."""
    assert _lone_beacon_floor_deg(fe, fs / 12, 0) < 0.002
    assert 0.03 < _lone_beacon_floor_deg(fe, fs / 12, 2) < 0.15
