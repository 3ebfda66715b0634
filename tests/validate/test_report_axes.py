"""The report's verdict per axis and its in-view lines (issue 14), from both
sides: the figure printed is K sigma of the axis it names (a sigma scaled by
10, or an axis's flag ignored, fails here), and each beacon's counts are its
own."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from orvs_validate.report import axis_verdicts, in_view_text, per_beacon_lines


def _verdict(sep: dict[str, bool], yaw: bool = True) -> dict:
    axes = ["roll", "pitch"] + (["yaw"] if yaw else [])
    bias = {"roll": 0.31, "pitch": -0.22, "yaw": 2.04}
    sig = {"roll": 0.05, "pitch": 0.8, "yaw": 0.07}
    return {
        "k_sigma": 3.0,
        "bias_deg": {a: bias[a] for a in axes},
        "bias_sigma_deg": {a: sig[a] for a in axes},
        "bias_separable": all(sep[a] for a in ("roll", "pitch")),
        "bias_separable_axes": {a: sep[a] for a in axes},
    }


def test_each_axis_says_what_the_data_supports():
    got = dict(axis_verdicts(_verdict({"roll": True, "pitch": False, "yaw": True})))
    assert list(got) == ["roll", "pitch", "yaw"]
    assert got["roll"].startswith("validated") and "+0.31 deg" in got["roll"]
    assert "+/- 0.15 deg (3-sigma)" in got["roll"]  # 3 x 0.05, not 0.05 or 1.5
    assert got["pitch"].startswith("cannot be told from the GPS")
    assert "up to 2.40 deg" in got["pitch"] and "-0.22 +/- 0.80" in got["pitch"]
    assert got["yaw"].startswith("validated") and "+/- 0.21 deg" in got["yaw"]


def test_axis_flags_are_read_per_axis():
    """The other side: the same numbers with roll not separable and pitch
    separable swap the sentences; yaw left out of the verdict is not observed."""
    got = dict(axis_verdicts(_verdict({"roll": False, "pitch": True, "yaw": False}, yaw=False)))
    assert got["roll"].startswith("cannot be told") and "up to 0.15 deg" in got["roll"]
    assert got["pitch"].startswith("validated") and "+/- 2.40 deg" in got["pitch"]
    assert got["yaw"] == "not observed with this beacon layout and flight"


def _analysis(per_beacon: dict[int, dict[str, int]]) -> SimpleNamespace:
    used = sum(c["used"] for c in per_beacon.values())
    return SimpleNamespace(
        samples=SimpleNamespace(t=np.zeros(used)),
        n_measurements=sum(c["measurements"] for c in per_beacon.values()),
        n_valid=sum(c["valid"] for c in per_beacon.values()),
        passes=[object()] * 8,
        per_beacon=per_beacon,
    )


def test_in_view_names_the_beacons_and_each_has_its_line():
    a = _analysis({
        1: {"measurements": 15001, "valid": 459, "used": 453, "passes": 8},
        2: {"measurements": 15001, "valid": 300, "used": 290, "passes": 5},
    })  # fmt: skip
    txt = in_view_text(a)  # type: ignore[arg-type]
    assert "743 of 30002 measurements of beacons 1, 2 used (2.5 %)" in txt
    lines = per_beacon_lines(a)  # type: ignore[arg-type]
    assert lines == [
        "beacon 1: 453 of 15001 measurements used (3.0 %), 459 valid, in 8 of 8 passes",
        "beacon 2: 290 of 15001 measurements used (1.9 %), 300 valid, in 5 of 8 passes",
    ]


def test_one_beacon_in_view_text_names_it():
    a = _analysis({1: {"measurements": 15001, "valid": 461, "used": 454, "passes": 8}})
    txt = in_view_text(a)  # type: ignore[arg-type]
    assert "454 of 15001 measurements of beacon 1 used (3.0 %)" in txt
    assert "the beacon is in the sensor's view" in txt
