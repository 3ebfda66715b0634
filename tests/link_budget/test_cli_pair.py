"""`orvs link-budget bench --beacons 2` and `pair --plot` end to end: the JSON keys
the issue names, a broken input through the CLI, the pair's Fig. 6.8 PNG."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orvs.cli import main

pytest.importorskip("scipy")

KEYS = {
    "pair_distance_error_percent",
    "crosstalk_deg",
    "crosstalk_sigma_ratio",
    "heading_gap_to_bound_db",
    "per_beacon",
    "targets",
}


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(["link-budget", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_bench_two_beacons_json(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "bench", "--beacons", "2", "--n", "300", "--json")
    assert rc == 0
    obj = json.loads(out)
    assert KEYS <= set(obj) and obj["n"] == 300 and obj["beacons_in_view"] == 2
    assert obj["pair_distance_error_percent"] <= 1.0
    assert 5e-4 < obj["crosstalk_deg"] <= 0.01
    assert 0.9 <= obj["crosstalk_sigma_ratio"] <= 1.1
    assert 0.0 < obj["heading_gap_to_bound_db"] < 2.5  # 300 measurements: +-0.4 dB
    for b in obj["per_beacon"]:
        assert {"sigma_deg", "crb_deg", "phase_floor_deg", "frequency_hz"} <= set(b)
        assert all(0.05 < s < 0.5 for s in b["sigma_deg"])  # ~0.15 - 0.2 deg at 40 m


@pytest.mark.slow
def test_bench_two_beacons_broken_plan_fails_crosstalk(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(
        capsys, "bench", "--beacons", "2", "--n", "50", "--n-crosstalk", "4",
        "--frequencies", "1000,2000", "--json",
    )  # fmt: skip
    obj = json.loads(out)
    assert rc == 0 and obj["plan"] is None and obj["frequencies_hz"] == [1000.0, 2000.0]
    assert obj["crosstalk_deg"] > 0.03
    rc, out, _ = run(
        capsys, "bench", "--beacons", "2", "--n", "50", "--n-crosstalk", "4", "--clock", "rc",
        "--json",
    )  # fmt: skip
    obj = json.loads(out)
    assert obj["clock_tolerance"] == pytest.approx(1e-3) and obj["crosstalk_deg"] > 0.015


@pytest.mark.slow
def test_bench_two_beacons_text_and_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rc, out, _ = run(capsys, "bench", "--beacons", "2", "--n", "50", "--n-crosstalk", "2")
    assert rc == 0 and "pair_distance_error_percent" in out and "heading_gap_to_bound_db" in out
    rc, _, err = run(capsys, "bench", "--beacons", "2", "--plot", str(tmp_path / "x.png"))
    assert rc == 2 and "link-budget pair" in err and "Traceback" not in err
    rc, _, err = run(capsys, "bench", "--beacons", "2", "--frequencies", "1000,x")
    assert rc == 2 and "--frequencies" in err and "'1000,x'" in err
    rc, _, err = run(capsys, "bench", "--beacons", "2", "--plan", "trio")
    assert rc == 2 and "trio" in err
    # beacon A's 31 mW/m^2 at 40 m clips both stages: refused, not a table of NaN
    rc, _, err = run(capsys, "bench", "--beacons", "2", "--pair-beacon", "A", "--n", "20")
    assert rc == 2 and "clips both stages" in err and "Traceback" not in err


@pytest.mark.slow
def test_pair_plot_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The pair's Fig. 6.8 against range through the core: a PNG of the expected
    size, and its data: noise grows with range (1/phi at ~r^2), the bound below."""
    import matplotlib.image as mpimg

    png = tmp_path / "pair.png"
    js = tmp_path / "pair.json"
    rc, out, _ = run(
        capsys, "pair", "--beacon", "B", "--n", "40", "--plot", str(png), "--json", str(js)
    )
    assert rc == 0 and "Fig. 6.8 for the pair" in out
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 30_000
    img = mpimg.imread(png)
    assert img.shape[:2] == (672, 1540)  # 11 x 4.8 in at 140 dpi
    assert float(np.std(img[..., :3])) > 0.05  # not blank
    rows = json.loads(js.read_text())["range_sweep"]["rows"]
    r = [x["range_m"] for x in rows]
    assert r == sorted(r) and r[0] < 25 and r[-1] > 120
    s = [x["beacons"][0]["sigma_deg"] for x in rows]
    assert s[-1] / s[2] > 5  # 40 -> 130 m: (130 / 40)^2 ~ 10 less power
    assert all(x["beacons"][0]["sigma_deg"] > 0.8 * x["beacons"][0]["crb_deg"] for x in rows)
    assert all(x["heading_sigma_deg"] > x["beacons"][0]["sigma_deg"] for x in rows)


def test_plans_json_states_divisors_and_both_ports(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "plans", "--plan", "pair", "--n", "10", "--n-crosstalk", "2", "--json")
    assert rc == 0
    p = json.loads(out)["plans"]["pair"]
    assert p["divisor"] == [48, 24] and p["tolerance"] == 1e-4
    assert p["conversion_period_ns"] == {"host": 10638.0, "board": 10750.0}
    assert p["frequency_hz"] == pytest.approx([489.597, 979.194], abs=1e-3)
    assert p["frequency_hz_board"] == pytest.approx([484.496, 968.992], abs=1e-3)
    # locked: every alias on its own beacon's comb, none within 1/T of the other's
    for acq in ("thesis", "simultaneous"):
        assert p[acq]["collisions_after_sampling"] == 0
    assert p["simultaneous"]["window_s"] == pytest.approx(2 * 48 / 23500.658, rel=1e-6)
