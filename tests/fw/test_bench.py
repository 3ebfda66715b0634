"""`orvs fw bench --json` on a few frames: the figures exist and the plans meet
the issue's timing requirements (simultaneous: >= 200 Hz, X/Y centres <= 100 us
apart; thesis: pair windows 2.1 ms apart)."""

from __future__ import annotations

import json
import os

import pytest

from orvs.cli import main
from orvs.fwtool import paths


def test_bench_json(tmp_path) -> None:
    exe = os.environ.get("ORVS_HOST_RELEASE") or str(paths.host_binary(release=True))
    if not os.path.isfile(exe):
        pytest.fail(f"{exe} not built: run `make release`")
    out = tmp_path / "bench.json"
    assert main(["fw", "bench", "--frames", "4", "--host", exe, "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert {"flash_bytes", "ram_bytes", "results"} <= set(res)
    rows = {(r["plan"], r["estimator"]): r for r in res["results"]}
    assert set(rows) == {
        (p, e) for p in ("thesis", "simultaneous") for e in ("rectified", "lockin")
    }
    for r in rows.values():
        assert r["instructions_per_measurement"] > 1000
        assert r["app_instructions_per_frame"] > r["instructions_per_measurement"]
        assert r["cpu_load_percent"] == pytest.approx(
            r["instructions_per_measurement"] * res["cpi_assumed"] * r["rate_hz"] / 168e6 * 100,
            abs=0.051,  # printed to 0.1 %
        )
        assert r["valid_fraction"] == 1.0
    sim = rows[("simultaneous", "lockin")]
    assert sim["rate_hz"] >= 200.0 and abs(sim["xy_skew_us"]) <= 100.0
    thesis = rows[("thesis", "lockin")]
    assert thesis["xy_skew_us"] == pytest.approx(2100.0, rel=0.02)  # 2.1 ms per pair window
