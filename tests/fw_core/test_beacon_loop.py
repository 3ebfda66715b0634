"""Several beacons through the measurement loop (orvs_process_frame_beacons via
orvs.dsp.Core.process_beacons): a beacon table of the sampling-locked plan
(core/README.md "Several beacons"), frames from the physics helper's
time-domain model on the core's schedule with the frame sized by the lowest
beacon. Identity, separation, crosstalk and sigma, switching, tracking, stage
selection, the bad-table codes, and n = 0 being orvs_process_frame."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("scipy")

from link_budget import multibeacon as mb
from link_budget.frontend import load_frontend

# the scenes of the joint-fit tests (tests run in importlib mode: no package path)
_spec = importlib.util.spec_from_file_location(
    "_fw_core_multibeacon", Path(__file__).with_name("test_multibeacon.py")
)
assert _spec is not None and _spec.loader is not None
_mbt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mbt)
DIRS, P_WEAK, TOL = _mbt.DIRS, _mbt.P_WEAK, _mbt.TOL
locked_plan, specs = _mbt.locked_plan, _mbt.specs

IDS = (11, 22, 33, 44)


@pytest.fixture(scope="module")
def fe() -> Any:
    return load_frontend()


def table_config(dsp: Any, freqs: list[float], windows: int = 4) -> Any:
    table = dsp.BeaconTable(IDS[: len(freqs)], tuple(freqs), TOL)
    return dsp.CoreConfig.default().replace(beacons=table, windows_averaged=windows)


def run(dsp: Any, cfg: Any, frames: list) -> list:
    core = dsp.Core(cfg)
    out = []
    for w in frames:
        out += core.process_beacons(w.to_core())
    return out


def frames_of(fe: Any, sp: list, freqs: list[float], n: int, **kw: Any) -> list:
    """n frames of the scene sp on the several-beacon frame of a table at freqs
    (orvs_config_window_s: 96 samples per channel for the locked plans), made by
    the model's one-beacon acquisition at the beacon_hz that gives that frame."""
    from orvs import dsp

    d = dsp.CoreConfig.default()
    win = dsp.frame_window_s(table_config(dsp, freqs))
    hz = d.sim_periods / (win * (1.0 - d.freq_tol))
    fr, _ = mb.synth_windows(fe, sp, n_frames=n, core_beacon_hz=hz, **kw)
    return fr


def test_without_table_it_is_process_frame(dsp, fe) -> None:
    freqs = locked_plan(fe, 2)
    sp = specs(freqs, [3 * P_WEAK, 0.0], np.random.default_rng(1), TOL)[:1]
    fr = frames_of(fe, sp, freqs, 8)
    cfg = dsp.CoreConfig.default().replace(beacon_hz=freqs[0])
    a, b = dsp.Core(cfg), dsp.Core(cfg)
    for w in fr:
        m1 = a.process(w.to_core())
        m2 = b.process_beacons(w.to_core())
        assert m1 is not None and len(m2) == 1
        d1, d2 = dataclasses.asdict(m1), dataclasses.asdict(m2[0])
        assert d1.pop("amp").tobytes() == d2.pop("amp").tobytes()
        assert d1 == d2 and m2[0].beacon_id == 0


def test_bad_table_rejected(dsp) -> None:
    from orvs.errors import OrvsError

    c = dsp.CoreConfig.default()
    fs = c.adc_rate_sps / 4
    good = dsp.BeaconTable((1, 2), (fs / 24, fs / 12), 1e-4)
    c.replace(beacons=good)  # accepted
    bad = {
        "beacons.id": [
            dsp.BeaconTable((0, 2), good.freq_hz),
            dsp.BeaconTable((5, 5), good.freq_hz),
        ],
        "beacons.freq_hz": [
            dsp.BeaconTable((1, 2), (fs / 24, fs / 24 * 1.05)),
            dsp.BeaconTable((1, 2), (150.0, fs / 12)),
            dsp.BeaconTable((1, 2), (fs / 24, 0.45 * fs)),
        ],
        "beacons.tol": [dsp.BeaconTable((1, 2), good.freq_hz, 0.02)],
    }
    for name, tables in bad.items():
        for t in tables:
            with pytest.raises(OrvsError, match=name.replace(".", r"\.")):
                c.replace(beacons=t)
    with pytest.raises(OrvsError, match="plan"):
        c.replace(beacons=good, plan=dsp.Plan.THESIS)
    with pytest.raises(OrvsError, match=r"1\.\.4 beacons"):
        dsp.BeaconTable((1, 2, 3, 4, 5), (1.0,) * 5)


def test_separation_ids_and_angles(dsp, fe) -> None:
    """Every output has one measurement per beacon in table order with its id;
    after the guard's warm-up each is valid and at its own beacon's angle (not
    the other's)."""
    freqs = locked_plan(fe, 2)
    sp = specs(freqs, [3 * P_WEAK, 30 * P_WEAK], np.random.default_rng(2), TOL)
    out = run(dsp, table_config(dsp, freqs), frames_of(fe, sp, freqs, 48, seed=4))
    assert [m.beacon_id for m in out] == list(IDS[:2]) * 12
    own = [math.degrees(s.angle_x_rad) for s in sp]
    for b, bid in enumerate(IDS[:2]):
        ms = [m for m in out if m.beacon_id == bid][4:]
        assert all(m.valid for m in ms)
        ax = np.degrees([m.angle_x for m in ms])
        assert abs(ax.mean() - own[b]) < 0.2, (b, ax.mean())
        assert abs(ax.mean() - own[1 - b]) > 5.0


def _alone_and_with(
    dsp: Any, fe: Any, n: int, p1: float, noise: bool, frames: int, seed: int
) -> tuple:
    """Beacon 1's measurements (after the warm-up) with the others dark, and with
    them at 10x its power p1 [W/m^2] (all within stage 3)."""
    freqs = locked_plan(fe, n)
    rng = np.random.default_rng(seed)
    powers = [p1] + [10 * p1] * (n - 1)
    sp = specs(freqs, powers, rng, TOL)
    off = [mb.BeaconSpec(s.beacon_id, s.frequency_hz, 0.0, s.angle_x_rad, s.angle_y_rad,
                         s.freq_offset, s.phase_rad) for s in sp[1:]]  # fmt: skip
    kw: dict[str, Any] = {"noise": noise, "jitter": False, "seed": seed}
    cfg = table_config(dsp, freqs)
    res = []
    for scene in ([sp[0], *off], sp):
        ms = run(dsp, cfg, frames_of(fe, scene, freqs, frames, **kw))
        assert all(m.stage_x == 3 and m.stage_y == 3 for m in ms[4 * n :])
        res.append([m for m in ms if m.beacon_id == IDS[0]][4:])
    return res


@pytest.mark.parametrize(("n", "seed"), [(2, 7), (2, 8), (4, 7), (4, 9)])
def test_crosstalk_through_the_loop(dsp, fe, n, seed) -> None:
    """Issue 14: the other beacons at 10x beacon 1's power move beacon 1's angles
    by <= 0.01 deg (noise-free windows, clocks within +/-100 ppm, tracked by the
    loop; 0.0016 - 0.0049 deg); and not by nothing (the check can fail)."""
    alone, both = _alone_and_with(dsp, fe, n, P_WEAK, noise=False, frames=40, seed=seed)
    d = max(
        max(abs(math.degrees(a.angle_x - b.angle_x)), abs(math.degrees(a.angle_y - b.angle_y)))
        for a, b in zip(alone, both, strict=True)
    )
    assert 1e-6 < d <= 0.01, d


def test_sigma_with_strong_neighbour_within_10_percent(dsp, fe) -> None:
    """Beacon 1's reported sigma and its spread with beacon 2 at 10x vs beacon 2
    dark (same noise draw): within 10 %."""
    alone, both = _alone_and_with(dsp, fe, 2, 3 * P_WEAK, noise=True, frames=200, seed=3)
    s1 = np.mean([m.sigma_x for m in alone])
    s2 = np.mean([m.sigma_x for m in both])
    assert 0.9 <= s2 / s1 <= 1.1, (s1, s2)
    d1 = np.std([m.angle_x for m in alone])
    d2 = np.std([m.angle_x for m in both])
    assert 0.9 <= d2 / d1 <= 1.1, (d1, d2)
    assert all(m.valid for m in both)


def test_switching_never_valid_with_the_wrong_id(dsp, fe) -> None:
    """Beacon 1 dark all along; beacon 2 (10x) switches on and off at random
    points of random frames: no measurement of beacon 1 is ever valid, beacon 2's
    are valid while it is on (after the guard's warm-up) and NO_SIGNAL while it
    is off, and the switching windows are flagged SWITCHING."""
    freqs = locked_plan(fe, 2)
    min_snr = dsp.CoreConfig.default().min_snr
    rng = np.random.default_rng(5)
    sp = specs(freqs, [0.0, 10 * P_WEAK], rng, TOL)
    dark = [sp[0], mb.BeaconSpec(1, freqs[1], 0.0)]
    n = 160
    kw: dict[str, Any] = {"jitter": False, "seed": 6}
    on = frames_of(fe, sp, freqs, n, **kw)
    off = frames_of(fe, dark, freqs, n, **kw)
    frames, state = [], []
    level, k = False, 0
    while k < n:
        run_len = int(rng.integers(6, 20))
        for _ in range(run_len):
            if k >= n:
                break
            frames.append(on[k] if level else off[k])
            state.append(level)
            k += 1
        if k < n:  # the switch inside frame k
            a, b = (on[k], off[k]) if level else (off[k], on[k])
            t = np.asarray(a.t_ns)
            cut = t < rng.uniform(0.05, 0.95) * float(t.max())
            v = np.where(cut, np.asarray(a.value), np.asarray(b.value)).astype(np.uint16)
            frames.append(type(a)(a.t0_us, a.seq, a.t_ns, v, a.channel, a.flags))
            state.append(None)
            level = not level
            k += 1
    cfg = table_config(dsp, freqs, windows=1)
    out = run(dsp, cfg, frames)
    b1 = [m for m in out if m.beacon_id == IDS[0]]
    b2 = [m for m in out if m.beacon_id == IDS[1]]
    assert not any(m.valid for m in b1), [m.snr_x for m in b1 if m.valid]
    sw = dsp.Status.SWITCHING
    on2 = [m for m, s in zip(b2[8:], state[8:], strict=True) if s is True]
    off2 = [m for m, s in zip(b2[8:], state[8:], strict=True) if s is False]
    switched = [m for m, s in zip(b2[8:], state[8:], strict=True) if s is None]
    assert len(on2) > 20 and len(off2) > 20 and len(switched) > 4
    assert np.mean([m.valid for m in on2]) > 0.9
    assert not any(m.valid for m in off2)
    assert sum(bool(m.status & sw) for m in switched) >= len(switched) // 2
    assert all(m.snr_x >= min_snr for m in on2 if m.valid)


def test_frequency_tracked_within_tolerance(dsp, fe) -> None:
    """The strong beacons' tracked frequencies approach their true (drifted)
    clocks, stay within the table's tolerance, and the output reports them."""
    freqs = locked_plan(fe, 4)
    sp = specs(freqs, [3 * P_WEAK] + [30 * P_WEAK] * 3, np.random.default_rng(8), TOL)
    fr = frames_of(fe, sp, freqs, 120, seed=8)
    core = dsp.Core(table_config(dsp, freqs))
    out = []
    for w in fr:
        out += core.process_beacons(w.to_core())
    for b in range(1, 4):
        true = sp[b].true_frequency_hz
        got = core.beacon_freqs_hz[b]
        assert abs(got - freqs[b]) <= TOL * freqs[b] * 1.0001
        assert abs(got - true) < 0.3 * max(abs(true - freqs[b]), 0.02 * TOL * freqs[b]), (b, got)
        last = [m for m in out if m.beacon_id == IDS[b]][-1]
        assert abs(last.freq_hz - got) < 2e-5 * freqs[b]
        assert not last.status & dsp.Status.FREQ_UNLOCKED
    assert core.fit_rebuilds < 20  # the fit follows in steps, not every frame


def test_stage_two_with_several_beacons(dsp, fe) -> None:
    """Bright enough together to saturate stage 3: both axes fall back to stage 2
    for every beacon, and each is still valid at its own angle."""
    freqs = locked_plan(fe, 2)
    sp = specs(freqs, [100 * P_WEAK, 1000 * P_WEAK], np.random.default_rng(9), TOL)
    out = run(dsp, table_config(dsp, freqs), frames_of(fe, sp, freqs, 48, seed=10))
    for b, bid in enumerate(IDS[:2]):
        ms = [m for m in out if m.beacon_id == bid][4:]
        assert all(m.stage_x == 2 and m.stage_y == 2 for m in ms)
        assert all(m.valid for m in ms)
        assert abs(np.degrees(np.mean([m.angle_x for m in ms])) - DIRS[b][0]) < 0.3


@pytest.mark.parametrize("switching", [3, 2])
def test_switching_far_beacon_of_the_quad(dsp, fe, switching) -> None:
    """The quad with only one beacon lit (the 3.9 or 2.0 kHz one, 30x the weak
    power) switching on and off: the dark beacons never get a valid measurement.
    The guard comb of orvs_demod_lockin_multi sits next to the low beacons only
    and let the 3.9 kHz one give them 13 / 13 / 8 valid of 60; the loop's switch
    test sees every beacon."""
    freqs = locked_plan(fe, 4)
    rng = np.random.default_rng(5)
    powers = [0.0] * 4
    powers[switching] = 30 * P_WEAK
    sp = specs(freqs, powers, rng, TOL)
    dark = [mb.BeaconSpec(i, freqs[i], 0.0) for i in range(4)]
    n = 120
    kw: dict[str, Any] = {"jitter": False, "seed": 6}
    on, off = frames_of(fe, sp, freqs, n, **kw), frames_of(fe, dark, freqs, n, **kw)
    frames, level, k = [], False, 0
    while k < n:
        for _ in range(int(rng.integers(4, 10))):
            if k < n:
                frames.append(on[k] if level else off[k])
                k += 1
        if k < n:
            a, b = (on[k], off[k]) if level else (off[k], on[k])
            t = np.asarray(a.t_ns)
            cut = t < rng.uniform(0.05, 0.95) * float(t.max())
            v = np.where(cut, np.asarray(a.value), np.asarray(b.value)).astype(np.uint16)
            frames.append(type(a)(a.t0_us, a.seq, a.t_ns, v, a.channel, a.flags))
            level = not level
            k += 1
    out = run(dsp, table_config(dsp, freqs, windows=1), frames)
    for b, bid in enumerate(IDS):
        valid = sum(m.valid for m in out if m.beacon_id == bid)
        if b == switching:
            assert valid > 20  # lit about half the time, after the warm-up
        else:
            assert valid == 0, (bid, valid)
