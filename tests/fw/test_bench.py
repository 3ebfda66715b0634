"""`orvs fw bench --json` on a few frames: the figures exist and the plans meet
the issue's timing requirements (simultaneous: >= 200 Hz, X/Y centres <= 100 us
apart; thesis: pair windows 2.1 ms apart)."""

from __future__ import annotations

import json
import os

import pytest

from orvs import resources
from orvs.cli import main


@pytest.fixture(scope="module")
def bench_res(tmp_path_factory: pytest.TempPathFactory) -> dict:
    exe = str(resources.host_binary(release=True, must_exist=False))  # $ORVS_HOST overrides
    if not os.path.isfile(exe):
        pytest.fail(f"{exe} not built: run `make release`")
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    assert main(["fw", "bench", "--frames", "4", "--host", exe, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_bench_json(bench_res: dict) -> None:
    """The issue's keys, from ARM counts: one row per plan and estimator with
    arm_instructions_per_measurement, m4_cycles_per_measurement, rate_hz and
    cpu_load_percent as the image runs, and the worst slot at the top level."""
    res = bench_res
    assert {"flash_bytes", "ram_bytes", "results", "cases", "worst_case_slot_percent"} <= set(res)
    rows = {(r["plan"], r["estimator"]): r for r in res["results"]}
    assert set(rows) == {
        (p, e) for p in ("thesis", "simultaneous") for e in ("rectified", "lockin")
    }
    for r in [*res["results"], *res["cases"]]:
        ipm, cyc = r["arm_instructions_per_measurement"], r["m4_cycles_per_measurement"]
        # a core measurement is thousands of instructions, not millions; the
        # model's cycles per instruction lie between single-issue and all-loads
        assert 5_000 < ipm < 1_000_000
        assert 1.0 * ipm <= cyc <= 2.5 * ipm
        assert r["arm_instructions_per_iteration"] >= ipm
        assert r["m4_cycles_per_measurement_no_art"] >= cyc
        load = (r["m4_cycles_per_iteration"] + r["sampling_cycles_per_frame"]) * r["rate_hz"]
        assert r["cpu_load_percent"] == pytest.approx(load / 168e6 * 100, abs=0.006)
    for r in res["results"]:
        assert r["valid_fraction"] == 1.0
    cases = {(c["case"], c["plan"], c["estimator"]) for c in res["cases"]}
    assert ("acquisition", "simultaneous", "lockin") in cases
    assert ("no_beacon", "simultaneous", "lockin") in cases
    sat = [c for c in res["cases"] if c["case"] == "saturated"]
    assert sat and all(c["conversions_per_frame"] == 4 * 198 for c in sat)  # X3 X2 Y3 Y2
    worst = max(r["slot_percent"] for r in [*res["results"], *res["cases"]])
    assert res["worst_case_slot_percent"] == worst
    # the DMA sampling path ran (in Unicorn, on orvs_fw.elf): two short interrupts
    # per conversion, far from the polled path's 384 cycles of waiting
    spc = res["image_schedule"]["sampling_cycles_per_conversion"]
    assert 60 < spc < 384
    sim = rows[("simultaneous", "lockin")]
    # the targets, as the image runs (from both sides: a cost scaled by 10
    # or a rate halved fails)
    assert 450.0 <= sim["rate_hz"] <= 480.0
    assert 10_000 < sim["arm_instructions_per_measurement"] <= 30_000
    assert 5.0 < sim["cpu_load_percent"] <= 25.0  # core + sampling interrupts + MAVLink
    assert res["worst_case_slot_percent"] <= 80.0
    assert abs(sim["xy_skew_us"]) <= 100.0
    # several beacons (issue 14), through the measurement loop
    # (orvs_process_frame_beacons, armbench.bench_multi): per beacon count the
    # image's frames at the locked plan, averaged to about 50 Hz output; the
    # one-beacon rows above keep their keys and values
    mb = {r["beacons"]: r for r in res["beacons"]}
    assert set(mb) == {1, 2, 4}
    assert mb[1]["arm_instructions_per_frame"] < mb[2]["arm_instructions_per_frame"]
    assert mb[2]["arm_instructions_per_frame"] < mb[4]["arm_instructions_per_frame"]
    for nb, r in mb.items():
        ipf, cyc = r["arm_instructions_per_frame"], r["m4_cycles_per_frame"]
        assert 10_000 < ipf < 1_000_000
        assert 1.0 * ipf <= cyc <= 2.5 * ipf
        assert r["arm_instructions_per_output"] == pytest.approx(
            ipf * r["windows_averaged"], rel=0.01
        )
        assert r["arm_instructions_per_measurement"] == pytest.approx(
            r["arm_instructions_per_output"] / nb, rel=0.01
        )
        per_frame = cyc + r["sampling_cycles_per_frame"] + r["app_cycles_per_frame"]
        assert r["cpu_load_percent"] == pytest.approx(
            per_frame * r["rate_hz"] / 168e6 * 100, abs=0.01
        )
        assert 50.0 <= r["output_hz"] <= 100.0  # "at 50 Hz output"
        assert r["measurements"] > 0  # the loop produced measurements in Unicorn
    thesis = rows[("thesis", "lockin")]
    assert thesis["xy_skew_us"] == pytest.approx(2100.0, rel=0.02)  # 2.1 ms per pair window


def test_arm_count_scales_with_the_work() -> None:
    """The counter has teeth: orvs_crc32 over 4x the bytes executes ~4x the
    instructions (its loop), and the cycle model charges loads 2, taken
    branches 1 + 2."""
    from orvs.fwtool import armcount, bench

    runner = armcount.ArmRunner(bench.bench_elf())
    buf = runner.sym("g_bench_frame")
    runner.uc.mem_write(buf, bytes(range(256)) * 16)
    small = runner.call("orvs_crc32", (buf, 256))
    large = runner.call("orvs_crc32", (buf, 1024))
    assert 3.8 < large.instructions / small.instructions < 4.1
    assert armcount.classify("ldr.w", "r3, [r2, #4]") == ("load", False)
    assert armcount.classify("bne.n", "8000100 <x>") == ("branch", True)
    assert armcount.classify("vfma.f32", "s0, s1, s2") == ("fpu_mac", False)
    assert armcount.classify("pop", "{r4, pc}") == ("load", True)
    assert armcount.CYCLES["load"] == 2 and armcount.BRANCH_REFILL == 2


def test_four_beacons_at_50hz_within_the_load_budget(bench_res: dict) -> None:
    """The issue's target: four beacons at 50 Hz output within the 25 % load
    budget of the one-beacon path (above), as the image runs (24.7 % at 60 Hz
    output, 240 frames/s averaged by 4, when written); more beacons cost more."""
    mb = {r["beacons"]: r for r in bench_res["beacons"]}
    assert mb[4]["output_hz"] >= 50.0
    assert 5.0 < mb[4]["cpu_load_percent"] <= 25.0
    assert mb[1]["cpu_load_percent"] < mb[2]["cpu_load_percent"] < mb[4]["cpu_load_percent"]
