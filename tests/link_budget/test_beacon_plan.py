"""The board's beacon frequency plans: divisors locked to the sampling, read by the
one accessor (orvs.config.beacon_plan / beacon_plan_hz) and turned into Hz for the
host port's and the board's per-channel rate."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from link_budget import multibeacon as MB
from link_budget.frontend import load_frontend
from orvs import config
from orvs.errors import OrvsError


def test_board_plans_are_the_locked_divisors() -> None:
    assert config.beacon_plan("pair") == ((48, 24), 1e-4)
    assert config.beacon_plan("quad") == ((48, 24, 12, 6), 1e-4)
    fe = load_frontend()
    assert fe.beacon_plans["pair"].divisor == (48, 24)
    # the crystal clock the plans need is the board's default beacon clock; RC is the
    # named alternative (10x looser)
    assert fe.beacon_clock.frequency_tolerance == fe.beacon_plans["pair"].tolerance == 1e-4
    assert fe.beacon_clock.rc_frequency_tolerance == pytest.approx(1e-3)


def test_plan_in_hz_for_host_and_board() -> None:
    """core/README: host port 10638 ns per conversion -> pair 489.60 / 979.19 Hz;
    the board's timer-rounded 10750 ns -> quad 484.50 / 968.99 / 1937.98 / 3875.97 Hz."""
    host = config.beacon_plan_hz("pair", config.channel_rate_hz(10638))
    board = config.beacon_plan_hz("quad", config.channel_rate_hz(10750))
    assert host == pytest.approx((489.597, 979.194), abs=1e-3)
    assert board == pytest.approx((484.496, 968.992, 1937.984, 3875.969), abs=1e-3)
    fe = load_frontend()
    assert MB.conversion_period_ns("host") == 10638.0
    assert MB.conversion_period_ns("board") == 10750.0
    assert MB.plan_frequencies(fe, "pair") == pytest.approx(host, rel=1e-12)
    assert MB.plan_frequencies(fe, "quad", "board") == pytest.approx(board, rel=1e-12)
    with pytest.raises(OrvsError, match="port"):
        MB.conversion_period_ns("moon")


def test_plan_is_locked_to_the_synthesised_sampling() -> None:
    """Each beacon's period is an even number of the simulated frames' per-channel
    sample steps (the truth, measured on the frames, not the formula)."""
    fe = load_frontend()
    fr, _ = MB.synth_windows(fe, [MB.BeaconSpec(0, 1000.0, 1e-4)], n_frames=1, noise=False)
    ch = np.asarray(fr[0].channel)
    t = np.asarray(fr[0].t_ns, dtype=np.int64)[ch == ch[0]]
    fs = 1e9 / float(t[1] - t[0])
    for name in ("pair", "quad"):
        for f, m in zip(MB.plan_frequencies(fe, name), fe.beacon_plans[name].divisor, strict=True):
            assert fs / f == pytest.approx(m, abs=1e-9) and m % 2 == 0


def _doc_with(**plan: Any) -> dict[str, Any]:
    d = copy.deepcopy(config.load_frontend())
    d["beacon_plans"]["bad"] = plan
    return d


@pytest.mark.parametrize(
    ("plan", "msg"),
    [
        (
            {"divisor": [24, 13], "tolerance": 1e-4},
            r"beacon_plans\.bad\.divisor\[1\]: expected an even",
        ),
        ({"divisor": [24, 24], "tolerance": 1e-4}, "share a divisor"),
        ({"divisor": [24.0, 12], "tolerance": 1e-4}, r"divisor\[0\]"),
        ({"divisor": [], "tolerance": 1e-4}, r"bad\.divisor: expected a list"),
        ({"frequency_hz": [1000.0, 2000.0], "tolerance": 1e-3}, r"bad\.divisor"),
        ({"divisor": [24, 12], "tolerance": 0.7}, r"bad\.tolerance: expected a fraction"),
        ({"divisor": [24, 12]}, r"bad\.tolerance"),
    ],
)
def test_bad_plans_are_refused_naming_the_key(plan: dict[str, Any], msg: str) -> None:
    d = _doc_with(**plan)
    with pytest.raises(OrvsError, match=msg) as e:
        config.beacon_plan("bad", d)
    assert "frontend.toml" in str(e.value)
    assert config.beacon_plan("pair", d) == ((48, 24), 1e-4)  # the others still read


def test_unknown_plan_and_bad_rate() -> None:
    with pytest.raises(OrvsError, match=r"'trio'.*expected one of \['pair', 'quad'\]"):
        config.beacon_plan("trio")
    with pytest.raises(OrvsError, match="fs_channel_hz"):
        config.beacon_plan_hz("pair", 0.0)
    with pytest.raises(OrvsError, match="beacon plan"):
        MB.plan_frequencies(load_frontend(), "trio")


def test_board_file_with_a_bad_plan_fails_to_load(tmp_path: Any) -> None:
    src = config.FRONTEND_TOML.read_text(encoding="utf-8")
    bad = src.replace("pair = { divisor = [48, 24]", "pair = { divisor = [48, 23]")
    assert bad != src
    p = tmp_path / "fe.toml"
    p.write_text(bad, encoding="utf-8")
    with pytest.raises(OrvsError, match=r"fe\.toml: beacon_plans\.pair\.divisor\[1\]"):
        load_frontend(p)
