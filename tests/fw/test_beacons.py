"""Several beacons through the host port (issue 14): the beacon table as MAVLink
parameters, one ORVS_MEASUREMENT per beacon with its id, and LANDING_TARGET's
distance from a surveyed pair.

The windows are the time-domain model's (``link_budget.multibeacon.synth_windows``,
the virtual sensor's signal source) with two beacons at the sampling-locked pair
plan (fs_ch / 48, fs_ch / 24, hardware/frontend.toml [beacon_plans] pair;
orvs_fw/core/README.md "Several beacons"), seen from
40 m above a 10 m pair, 1 m along and 2 m across its bisector. The sensor runs
with a calibration table of the model's own PSD
(``link_budget.timedomain.model_caltable``): the table's job, so that the angles,
and with them the distance, are the sensor's and not the nominal lens model's
(uncalibrated, the pair reads long: tests/fw_core/test_pair_distance.py says
2.4 %, the teeth test below holds > 1.5 %).

LANDING_TARGET is decoded with STOCK pymavlink ``common`` (what an autopilot's
MAVLink library sees); ORVS_MEASUREMENT with our generated dialect. How the
autopilots use ``distance``: ArduPilot's ``AC_PrecLand_MAVLink::handle_msg``
keeps ``_distance_to_target = MAX(0, packet.distance)`` and
``AC_PrecLand::construct_pos_meas_using_rangefinder`` then takes
``alt_valid = (rangefinder_alt_valid && rangefinder_alt_m > 0.0f) ||
(_backend->distance_to_target() > 0.0f)`` and, with a distance, ``dist_to_target =
_backend->distance_to_target()``, ``_target_pos_rel_meas_NED = (target_vec_unit_ned
* dist_to_target) + ...``: the slant range along the line of sight sent, so the
distance must be the range to the point whose direction is sent. PX4's
``MavlinkReceiver::handle_message_landing_target`` (position_valid 0) copies only
``target_num``, ``angle_x/y`` and ``size_x/y`` into ``irlock_report``, and
``LandingTargetEstimator::_update_topics`` scales the ray by
``_vehicleLocalPosition.dist_bottom`` (the rangefinder), refusing reports while
``dist_bottom_valid`` is false: PX4 ignores ``distance`` (and ``q``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from orvs import protocol, status, windows

S, C = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID
H = 40.0  # m above the pair
BASE = 10.0  # m between the two beacons
SENSOR = np.array([1.0, 2.0, -H])  # NED about the pair's midpoint; sensor = body = NED axes
B1 = np.array([-BASE / 2, 0.0, 0.0])
B2 = np.array([BASE / 2, 0.0, 0.0])
ID1, ID2 = 7, 9  # survey ids, deliberately not the entry numbers
N_FRAMES = 120
# identity: each id's angles are its beacon's (the two are 14 deg apart); the
# beacons' 1-sigma here is 0.1 / 0.18 deg per measurement (0.3 mW/m^2 each)
ID_TOL_RAD = math.radians(0.15)
SETTLE = 20  # outputs before the trackers and noise estimates have settled


def ardupilot_los(angle_x: float, angle_y: float) -> np.ndarray:
    """ArduPilot's line of sight from LANDING_TARGET (position_valid 0, PLND_ORIENT
    down, PLND_YAW_ALIGN 0): ``Vector3f{-tanf(packet.angle_y), tanf(packet.angle_x),
    1.0f}`` (AC_PrecLand_MAVLink::handle_msg; test_landing_target.py quotes it)."""
    v = np.array([-math.tan(angle_y), math.tan(angle_x), 1.0])
    return v / np.linalg.norm(v)


def _angles(p: np.ndarray) -> tuple[float, float]:
    u = p - SENSOR
    return math.atan2(u[0], u[2]), math.atan2(u[1], u[2])


def _deg_between(a: np.ndarray, b: np.ndarray) -> float:
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b))))


@pytest.fixture(scope="module")
def model() -> Any:
    pytest.importorskip("scipy")
    from link_budget import multibeacon as mb
    from link_budget.frontend import load_frontend

    fe = load_frontend()
    fr, _ = mb.synth_windows(fe, [mb.BeaconSpec(0, 1000.0, 0.1e-3)], n_frames=1, noise=False)
    t = np.asarray(fr[0].t_ns)[np.asarray(fr[0].channel) == 1]
    fs_ch = 1e9 / float(t[1] - t[0])  # the host plan's per-channel rate
    m1, m2 = fe.beacon_plans["pair"].divisor
    return fe, mb, (fs_ch / m1, fs_ch / m2)


def _windows(model: Any, lit: tuple[bool, bool] = (True, True), seed: int = 4) -> bytes:
    fe, mb, freqs = model
    specs = []
    for k, (p, f, off, ph) in enumerate(((B1, freqs[0], 5e-5, 0.4), (B2, freqs[1], -7e-5, 2.0))):
        if lit[k]:
            specs.append(mb.BeaconSpec(k, f, 0.3e-3, *_angles(p), off, ph))
    frames, _ = mb.synth_windows(fe, specs, n_frames=N_FRAMES, seed=seed)
    return windows.encode_header(1) + b"".join(windows.encode_frame(f) for f in frames)


@pytest.fixture(scope="module")
def cal_table(model: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The model's PSD as a calibration table (link_budget.timedomain.model_caltable)."""
    from link_budget.timedomain import model_caltable

    path = tmp_path_factory.mktemp("bcn") / "model.orvc"
    path.write_bytes(model_caltable(model[0]))
    return path


def _table_sets(enc: Any, model: Any, *, n: int = 2, base: float = BASE, lt_bcn: int | None = None,
                extra: list[tuple[str, float]] | None = None) -> list[tuple[str, float]]:  # fmt: skip
    freqs = model[2]
    sets = [
        (protocol.PARAM_BCN_ID[0], ID1),
        (protocol.PARAM_BCN_HZ[0], freqs[0]),
        (protocol.PARAM_BCN_ID[1], ID2),
        (protocol.PARAM_BCN_HZ[1], freqs[1]),
        (protocol.PARAM_BCN_BASE_M, base),
    ]
    if lt_bcn is not None:
        sets.append((protocol.PARAM_LT_BCN, lt_bcn))
    sets += extra or []
    sets.append((protocol.PARAM_BCN_N, n))  # last: the staged table switches here
    return sets


def _pack(enc: Any, sets: list[tuple[str, float]]) -> bytes:
    return b"".join(enc.param_set_encode(S, C, k.encode(), float(v), 9).pack(enc) for k, v in sets)


def _landing_targets(out: bytes) -> list[Any]:
    stock = common.MAVLink(None)
    stock.robust_parsing = True
    return [m for m in stock.parse_buffer(out) or [] if m.get_type() == "LANDING_TARGET"]


def _values(r: Any) -> dict[str, float]:
    return {protocol.param_id(m): m.param_value for m in r.of(protocol.PARAM_VALUE)}


def _direction_ok(lt: list[Any], truth: np.ndarray) -> None:
    """ArduPilot's line of sight of the LANDING_TARGETs: their mean within 0.05 deg
    of the true body direction, each within 0.6 deg (5 sigma of one beacon)."""
    los = np.array([ardupilot_los(t.angle_x, t.angle_y) for t in lt])
    assert _deg_between(los.mean(axis=0), truth) < 0.05
    assert max(_deg_between(v, truth) for v in los) < 0.6


def _valid(m: Any) -> bool:
    return m.status & status.INVALID_MASK == 0


@pytest.fixture(scope="module")
def pair_windows(model: Any) -> bytes:
    return _windows(model)


@pytest.fixture(scope="module")
def dark_windows(model: Any) -> bytes:
    """Beacon 2 dark (entry 2 configured, not there)."""
    return _windows(model, lit=(True, False))


@pytest.fixture()
def pair_run(run: Any, enc: Any, model: Any, cal_table: Path, pair_windows: bytes) -> Any:
    """Both beacons lit, the table set by PARAM_SET, baseline surveyed, default
    ORVS_LT_BCN 0 (the pair's midpoint)."""
    return run(pair_windows, mavlink_in=_pack(enc, _table_sets(enc, model)),
               args=["--table-file", str(cal_table)])  # fmt: skip


def test_table_by_param_set_gives_one_measurement_per_beacon_with_its_id(
    pair_run: Any, model: Any
) -> None:
    r = pair_run
    assert r.rc == 0, r.stderr
    assert _values(r)[protocol.PARAM_BCN_N] == 2.0
    meas = r.of(protocol.MEASUREMENT)
    ids = [m.beacon_id for m in meas]
    assert set(ids) == {ID1, ID2}
    assert ids.count(ID1) == ids.count(ID2) == len(meas) // 2 >= N_FRAMES - 2
    # one output = one message per beacon, in table order, of the same frames
    for a, b in zip(meas[0::2], meas[1::2], strict=True):
        assert (a.beacon_id, b.beacon_id) == (ID1, ID2) and a.time_usec == b.time_usec
        assert b.seq == a.seq + 1
    # each id carries its own beacon's direction and frequency (never swapped)
    for bid, p, f in ((ID1, B1, 0), (ID2, B2, 1)):
        got = [m for m in meas[2 * SETTLE :] if m.beacon_id == bid]
        assert got and all(_valid(m) for m in got), [m.status for m in got]
        ax, ay = _angles(p)
        assert abs(np.mean([m.angle_x for m in got]) - ax) < ID_TOL_RAD
        assert abs(np.mean([m.angle_y for m in got]) - ay) < ID_TOL_RAD
        for m in got:
            assert abs(m.freq_hz / model[2][f] - 1.0) < 1e-3
            assert abs(m.angle_x - ax) < 5 * m.sigma_x + ID_TOL_RAD
            assert abs(m.angle_y - ay) < 5 * m.sigma_y + ID_TOL_RAD
        assert {m.status & int(status.bit("UNCALIBRATED")) for m in got} == {0}
    assert r.status.bad_mavlink == 0
    assert r.status.table_state == 1  # the model's calibration table in use


def test_pair_distance_within_1_percent_at_40m_and_the_midpoint_direction(pair_run: Any) -> None:
    """ORVS_LT_BCN 0: LANDING_TARGET carries the pair's midpoint direction and the
    distance to the midpoint; within 1 % at 40 m (the truth: |SENSOR|)."""
    lt = _landing_targets(pair_run.out)
    meas = pair_run.of(protocol.MEASUREMENT)
    assert len(lt) >= len(meas) // 2 - SETTLE  # every output once the pair is valid
    d_true = float(np.linalg.norm(SENSOR))
    got = np.array([t.distance for t in lt[SETTLE:]])
    err = abs(float(got.mean()) / d_true - 1.0)
    print(f"pair_distance_error_percent {100 * err:.3f} (host port, {len(got)} outputs)")
    assert err < 0.01
    # each output's distance carries that output's noise (1.4 % at these SNRs)
    assert 0.002 < float(np.std(got)) / d_true < 0.03
    mid = -SENSOR  # body FRD = the NED axes here (default mounting, level)
    for t in lt[SETTLE:]:
        assert t.frame == common.MAV_FRAME_BODY_FRD and t.position_valid == 0
        assert t.q[0] == 1.0 and t.x == t.y == t.z == 0.0  # read by neither autopilot
    _direction_ok(lt[SETTLE:], mid)
    # it is the midpoint, not either beacon (those are 7 deg away)
    t = lt[-1]
    assert _deg_between(ardupilot_los(t.angle_x, t.angle_y), B1 - SENSOR) > 5.0


def test_the_distance_check_has_teeth(
    pair_run: Any, run: Any, enc: Any, model: Any, pair_windows: bytes
) -> None:
    """Scaled by 1.1, or from the uncalibrated sensor (the nominal lens model: the
    model's PSD compresses 7 deg, so the pair reads long), the 1 % check fails."""
    d_true = float(np.linalg.norm(SENSOR))
    lt = _landing_targets(pair_run.out)[SETTLE:]
    d = float(np.mean([t.distance for t in lt]))
    assert abs(1.1 * d / d_true - 1.0) > 0.01
    r = run(pair_windows, mavlink_in=_pack(enc, _table_sets(enc, model)))  # no table
    lt = _landing_targets(r.out)[SETTLE:]
    assert lt and float(np.mean([t.distance for t in lt])) / d_true - 1.0 > 0.015


def test_lt_beacon_k_carries_that_beacon_and_its_range(
    run: Any, enc: Any, model: Any, cal_table: Path, pair_windows: bytes
) -> None:
    """ORVS_LT_BCN 1: entry 1's direction; its range sqrt(d^2 + (b/2)^2) (exact on
    the bisector plane) within 1 %."""
    r = run(pair_windows, mavlink_in=_pack(enc, _table_sets(enc, model, lt_bcn=1)),
            args=["--table-file", str(cal_table)])  # fmt: skip
    assert r.rc == 0, r.stderr
    lt = _landing_targets(r.out)[SETTLE:]
    assert lt
    r1 = float(np.linalg.norm(B1 - SENSOR))
    assert abs(float(np.mean([t.distance for t in lt])) / r1 - 1.0) < 0.01
    _direction_ok(lt, B1 - SENSOR)


def test_no_baseline_or_one_beacon_keeps_distance_zero(
    run: Any, enc: Any, model: Any, cal_table: Path, pair_windows: bytes, dark_windows: bytes
) -> None:
    args = ["--table-file", str(cal_table)]
    # baseline 0 (not surveyed): the midpoint is still sent, distance 0
    r = run(pair_windows, mavlink_in=_pack(enc, _table_sets(enc, model, base=0.0)), args=args)
    lt = _landing_targets(r.out)
    assert len(lt) > SETTLE and all(t.distance == 0.0 for t in lt)
    # beacon 2 dark, LANDING_TARGET on entry 1: sent, distance 0; beacon 2's own
    # messages say NO_SIGNAL, beacon 1's do not (status per beacon)
    dark = dark_windows
    r = run(dark, mavlink_in=_pack(enc, _table_sets(enc, model, lt_bcn=1)), args=args)
    lt = _landing_targets(r.out)
    assert len(lt) > SETTLE and all(t.distance == 0.0 for t in lt)
    meas = r.of(protocol.MEASUREMENT)[2 * SETTLE :]
    no_sig = int(status.bit("NO_SIGNAL_X")) | int(status.bit("NO_SIGNAL_Y"))
    assert all(m.status & no_sig == no_sig for m in meas if m.beacon_id == ID2)
    assert all(_valid(m) for m in meas if m.beacon_id == ID1)
    # the same with the midpoint: no pair, no LANDING_TARGET (the one left would
    # move the target by half the baseline)
    r = run(dark, mavlink_in=_pack(enc, _table_sets(enc, model)), args=args)
    assert _landing_targets(r.out) == [] and len(r.of(protocol.MEASUREMENT)) >= N_FRAMES


def test_staged_entries_do_not_run_until_bcn_n_is_written(
    run: Any, enc: Any, model: Any, pair_windows: bytes
) -> None:
    """The entries alone change nothing: still the one-beacon path (id 0)."""
    sets = _table_sets(enc, model)[:-1]
    read_n = enc.param_request_read_encode(S, C, protocol.PARAM_BCN_N.encode(), -1).pack(enc)
    r = run(pair_windows, mavlink_in=_pack(enc, sets) + read_n)
    v = _values(r)
    assert v[protocol.PARAM_BCN_ID[0]] == ID1 and v[protocol.PARAM_BCN_N] == 0.0
    assert {m.beacon_id for m in r.of(protocol.MEASUREMENT)} == {0}


BAD_ENTRIES = [
    (protocol.PARAM_BCN_N, 5.0),
    (protocol.PARAM_BCN_N, 1.5),
    (protocol.PARAM_BCN_N, -1.0),
    (protocol.PARAM_BCN_ID[0], 0.0),  # id 0 is the one-beacon path's
    (protocol.PARAM_BCN_ID[1], 256.0),
    (protocol.PARAM_BCN_ID[2], 2.5),
    (protocol.PARAM_BCN_HZ[0], 100.0),  # below the core's 200 Hz
    (protocol.PARAM_BCN_HZ[3], 2e4),
    (protocol.PARAM_BCN_HZ[1], math.nan),
    (protocol.PARAM_BCN_TOL, 0.5),
    (protocol.PARAM_BCN_TOL, 0.0),
    (protocol.PARAM_BCN_BASE_M, -1.0),
    (protocol.PARAM_BCN_BASE_M, math.inf),
    (protocol.PARAM_LT_BCN, 5.0),
]


def test_out_of_range_entries_refused_unchanged(run: Any, enc: Any, synth: Any) -> None:
    msgs = _pack(enc, BAD_ENTRIES)
    r = run(synth.stream(synth(3)), mavlink_in=msgs)
    pv = r.of(protocol.PARAM_VALUE)
    assert [protocol.param_id(m) for m in pv] == [n for n, _ in BAD_ENTRIES]
    defaults = _values(
        run(synth.stream([]), mavlink_in=enc.param_request_list_encode(S, C).pack(enc))
    )
    for m in pv:
        assert m.param_value == defaults[protocol.param_id(m)], protocol.param_id(m)
    assert r.status.bad_mavlink == len(BAD_ENTRIES)


def test_a_bad_table_is_refused_and_the_old_one_kept(
    run: Any, enc: Any, model: Any, pair_windows: bytes
) -> None:
    """Each entry in range, the table not: repeated ids, or two beacons the fit
    cannot tell apart (within 10 %). ORVS_BCN_N is refused with its old value and
    the table running stays the good one (its ids, its frequencies)."""
    freqs = model[2]
    good = _table_sets(enc, model)
    bad_ids = [(protocol.PARAM_BCN_ID[1], ID1), (protocol.PARAM_BCN_N, 2.0)]
    bad_freq = [(protocol.PARAM_BCN_ID[1], ID2), (protocol.PARAM_BCN_HZ[1], freqs[0] * 1.05),
                (protocol.PARAM_BCN_N, 2.0)]  # fmt: skip
    r = run(pair_windows, mavlink_in=_pack(enc, good + bad_ids + bad_freq))
    n_answers = [m.param_value for m in r.of(protocol.PARAM_VALUE)
                 if protocol.param_id(m) == protocol.PARAM_BCN_N]  # fmt: skip
    assert n_answers == [2.0, 2.0, 2.0]  # accepted, then twice refused with the value kept
    assert r.status.bad_mavlink == 2
    meas = r.of(protocol.MEASUREMENT)
    assert {m.beacon_id for m in meas} == {ID1, ID2}
    late = [m for m in meas[2 * SETTLE :] if m.beacon_id == ID2]
    assert all(abs(m.freq_hz / freqs[1] - 1.0) < 1e-3 for m in late)
    # from the one-beacon path a bad table leaves the one-beacon path
    r = run(pair_windows, mavlink_in=_pack(enc, good[:-1] + bad_ids))
    assert _values(r)[protocol.PARAM_BCN_N] == 0.0
    assert {m.beacon_id for m in r.of(protocol.MEASUREMENT)} == {0}


def test_a_table_needs_the_simultaneous_plan_and_the_lockin(
    run: Any, enc: Any, model: Any, pair_windows: bytes
) -> None:
    """The core's check: a table with the thesis plan or the rectified estimator is
    refused, and so is leaving the lock-in while a table runs."""
    good = _table_sets(enc, model)
    r = run(pair_windows, mavlink_in=_pack(enc, [(protocol.PARAM_ESTIMATOR, 0.0), *good]))
    assert _values(r)[protocol.PARAM_BCN_N] == 0.0
    r = run(pair_windows, mavlink_in=_pack(enc, [*good, (protocol.PARAM_ESTIMATOR, 0.0)]))
    v = _values(r)
    assert v[protocol.PARAM_BCN_N] == 2.0 and v[protocol.PARAM_ESTIMATOR] == 1.0


def test_output_rate_is_per_beacon(run: Any, enc: Any, model: Any, pair_windows: bytes) -> None:
    """ORVS_OUT_RATE limits outputs: each beacon gets the rate (both ids, equal
    counts), not a share of it."""
    sets = _table_sets(enc, model, extra=[(protocol.PARAM_OUT_RATE, 100.0)])
    r = run(pair_windows, mavlink_in=_pack(enc, sets))
    meas = r.of(protocol.MEASUREMENT)
    t = [m.time_usec for m in meas if m.beacon_id == ID1]
    span_s = (t[-1] - t[0]) * 1e-6
    per_beacon_hz = (len(t) - 1) / span_s
    assert 80.0 < per_beacon_hz <= 100.5
    assert len(t) == len([m for m in meas if m.beacon_id == ID2])


def test_defaults_are_the_one_beacon_path_and_the_board_plan(
    run: Any, enc: Any, synth: Any, model: Any
) -> None:
    """ORVS_BCN_N 0 (today's behaviour), ids 1..4, the frequencies the board's
    [beacon_plans] at the host's per-channel rate (entries 1, 2 the pair plan, 3, 4
    the quad plan's others), the pair plan's tolerance, no baseline, midpoint."""
    from orvs import config

    pair, tol = config.beacon_plan("pair")
    fs_ch = model[2][0] * pair[0]
    quad, _ = config.beacon_plan("quad")
    div = list(pair) + [m for m in quad if m not in pair]
    hz = config.plan_hz(div, fs_ch)
    r = run(synth.stream([]), mavlink_in=enc.param_request_list_encode(S, C).pack(enc))
    v = _values(r)
    assert v[protocol.PARAM_BCN_N] == 0.0
    assert [v[p] for p in protocol.PARAM_BCN_ID] == [1.0, 2.0, 3.0, 4.0]
    assert [v[p] for p in protocol.PARAM_BCN_HZ] == pytest.approx(hz, rel=1e-6)
    # the board's plan, (48, 24) then the quad's others (12, 6): orvs_fw/README.md
    assert hz == pytest.approx([489.597, 979.194, 1958.388, 3916.777], abs=1e-3)
    assert v[protocol.PARAM_BCN_TOL] == pytest.approx(tol, rel=1e-6)
    assert v[protocol.PARAM_BCN_BASE_M] == 0.0 and v[protocol.PARAM_LT_BCN] == 0.0


def test_a_thesis_plan_header_does_not_break_a_running_table(
    run: Any, enc: Any, model: Any, pair_windows: bytes
) -> None:
    """The host port applies a window file's stated plan as ORVS_PLAN; with a table
    running that is refused (the table needs the simultaneous plan), said so on
    stderr, and the table keeps running."""
    thesis_header = windows.encode_header(0)
    r = run(thesis_header + pair_windows[len(thesis_header) :],
            mavlink_in=_pack(enc, _table_sets(enc, model)))  # fmt: skip
    assert r.rc == 0
    assert "plan 0 refused (a beacon table needs plan 1" in r.stderr
    assert {m.beacon_id for m in r.of(protocol.MEASUREMENT)} == {ID1, ID2}


def test_four_beacons_each_with_its_id(run: Any, enc: Any, model: Any, cal_table: Path) -> None:
    """A square of four (6 m, 40 m below) at the board's default frequencies (the
    table's entries left at their defaults: only the ids and ORVS_BCN_N set): four
    messages per output, each id with its own beacon's direction. Identity only:
    the corners are 4.3 deg apart, the tolerance 1 deg, since the core's fit leaves
    0.3-0.4 deg at fs_ch / 6 (3.9 kHz; link_budget/README.md, the phase floor at low
    divisors)."""
    fe, mb, freqs = model
    fs_ch = freqs[0] * fe.beacon_plans["pair"].divisor[0]
    div = (48, 24, 12, 6)  # the defaults' order (test_defaults_are_...)
    ids = (11, 12, 13, 14)
    corners = [np.array([x, y, 0.0]) for x, y in ((-3, -3), (-3, 3), (3, 3), (3, -3))]
    specs = [
        mb.BeaconSpec(k, fs_ch / m, 0.3e-3, *_angles(p), 3e-5 * (k - 1.5), 0.7 * k)
        for k, (m, p) in enumerate(zip(div, corners, strict=True))
    ]
    frames, _ = mb.synth_windows(fe, specs, n_frames=80, seed=9)
    data = windows.encode_header(1) + b"".join(windows.encode_frame(f) for f in frames)
    sets: list[tuple[str, float]] = [(protocol.PARAM_BCN_ID[k], ids[k]) for k in range(4)]
    sets.append((protocol.PARAM_BCN_N, 4))
    r = run(data, mavlink_in=_pack(enc, sets), args=["--table-file", str(cal_table)])
    assert r.rc == 0, r.stderr
    meas = r.of(protocol.MEASUREMENT)
    assert [m.beacon_id for m in meas[:8]] == [*ids, *ids]
    for bid, p in zip(ids, corners, strict=True):
        got = [m for m in meas[4 * SETTLE :] if m.beacon_id == bid]
        assert len(got) >= 80 - SETTLE - 2 and all(_valid(m) for m in got)
        ax, ay = _angles(p)
        assert abs(np.mean([m.angle_x for m in got]) - ax) < math.radians(1.0)
        assert abs(np.mean([m.angle_y for m in got]) - ay) < math.radians(1.0)
