"""The real STM32F4 port under QEMU (netduinoplus2: STM32F405, Cortex-M4F): the
QEMU twin of the image replays sample windows linked into its flash through the
same plan/acquire/app loop as the board, exits through semihosting, and its
USART2 MAVLink must equal the host port's output for the same windows, field
for field (ORVS_MEASUREMENT and LANDING_TARGET). The emulator's RCC never
reports HSE ready, so the image also proves the clock fallback path: every
measurement carries ORVS_ST_CLOCK_FALLBACK, which the host port (no clock) never
sets; that bit is the one expected difference."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from orvs import protocol
from orvs.fwtool import paths
from orvs.windows import Frame, write_windows

CLOCK_FALLBACK = 1 << 9  # ORVS_ST_CLOCK_FALLBACK, orvs_fw/core/include/orvs/status.h
OVERRUN = 1 << 7  # ORVS_ST_OVERRUN
INVALID = 0x19F  # ORVS_ST_INVALID_MASK
QEMU = "qemu-system-arm"
N_FRAMES = 24


def simultaneous_segment(repo: Path) -> tuple[list[int], int, int]:
    """Oracle of the default (simultaneous) plan from the board file, as plan.c
    documents it: channels Xa, Ya, Xb, Yb at stage 3, one conversion every
    round(1e9 / rate) ns, enough whole turns for sim_periods beacon periods at the
    low end of the frequency tolerance. If the firmware's plan differs, the
    replay flags every frame OVERRUN and the test fails."""
    hw = tomllib.loads((repo / "hardware" / "frontend.toml").read_text())
    rate = hw["adc"]["throughput_sps"]
    f0 = hw["beacon_modulation"]["frequency_hz"]
    periods = hw["firmware"]["simultaneous_periods"]
    tol = hw["firmware"]["freq_tol"]
    period_ns = int(1e9 / rate + 0.5)
    turns = math.ceil(periods / (f0 * (1.0 - tol)) * rate / 4 - 1e-4)
    return [1, 3, 2, 4], period_ns, 4 * turns


def make_windows(repo: Path, path: Path) -> None:
    """Square-wave beacon at 1 kHz on the four stage-3 channels, amplitudes giving
    a spread of angles over the frames, with deterministic noise, no saturation."""
    chans, period_ns, n = simultaneous_segment(repo)
    rng = np.random.default_rng(4)
    frames = []
    for i in range(N_FRAMES):
        t_ns = np.arange(n, dtype=np.int64) * period_ns
        ch = np.array([chans[k % 4] for k in range(n)], dtype=np.uint8)
        xm, ym = 0.6 * math.sin(0.3 * i), 0.5 * math.cos(0.2 * i)
        amp = {1: 3000 * (1 + xm), 2: 3000 * (1 - xm), 3: 2500 * (1 + ym), 4: 2500 * (1 - ym)}
        sq = np.sign(np.sin(2 * np.pi * 1000.0 * (t_ns * 1e-9) + 0.4 + 0.05 * i))
        a = np.array([amp[int(c)] for c in ch])
        v = 30000 + a * sq + rng.normal(0.0, 20.0, n)
        frames.append(
            Frame(
                t0_us=1_000_000 + 10_000 * i,
                seq=i,
                t_ns=t_ns.astype(np.uint32),
                value=np.clip(np.rint(v), 100, 65000).astype(np.uint16),
                channel=ch,
            )
        )
    write_windows(path, frames, plan=1)


def build_qemu_image(repo: Path, windows: Path, bdir: Path) -> Path:
    toolchain = repo / "orvs_fw" / "ports" / "stm32f4" / "toolchain-arm-none-eabi.cmake"
    cfg = [
        "cmake", "-S", str(repo / "orvs_fw"), "-B", str(bdir), "-G", "Ninja",
        "-DCMAKE_BUILD_TYPE=MinSizeRel", f"-DCMAKE_TOOLCHAIN_FILE={toolchain}",
        f"-DPython3_EXECUTABLE={sys.executable}", f"-DORVS_QEMU_WINDOWS={windows}",
    ]  # fmt: skip
    for cmd in (cfg, ["cmake", "--build", str(bdir), "--target", "orvs_fw_qemu"]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return bdir / "ports" / "stm32f4" / "orvs_fw_qemu.elf"


def run_qemu(elf: Path, out: Path) -> subprocess.CompletedProcess[str]:
    cmd = [
        QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
        "-semihosting-config", "enable=on,target=native", "-icount", "shift=auto",
        "-serial", "null", "-serial", f"file:{out}", "-kernel", str(elf),
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


# Fields that come from integers, times and decisions: must be bit-identical.
EXACT = ("time_usec", "seq", "status", "n_samples", "stage_x", "stage_y", "estimator",
         "plan", "windows", "xy_skew_us")  # fmt: skip


def assert_same_measurement(q: dict[str, Any], h: dict[str, Any]) -> None:
    """Exact where the value is integer/time arithmetic; the float results differ
    only by libm rounding (newlib-nano's sinf/cosf on the MCU, glibc's on the host,
    amplified by the lock-in's frequency search), so they are held to bounds far
    inside the measurement's own uncertainty: angles within 1e-2 of their 1-sigma,
    ratios within 1e-5 (their 1-sigma here is ~7e-4), amplitudes 1e-4 relative, the tracked frequency 1e-6 relative,
    the noise-derived SNR and sigma 1e-2 relative."""
    for k in EXACT:
        assert q[k] == h[k], k
    assert set(q) == set(h)
    for ax in ("x", "y"):
        tol = 1e-2 * h[f"sigma_{ax}"]
        assert abs(q[f"angle_{ax}"] - h[f"angle_{ax}"]) <= tol, (ax, q, h)
        assert abs(q[f"{ax}m"] - h[f"{ax}m"]) <= 1e-5, (ax, q, h)
        for k in (f"snr_{ax}", f"sigma_{ax}"):
            assert q[k] == pytest.approx(h[k], rel=1e-2), k
    assert q["amp"] == pytest.approx(h["amp"], rel=1e-4)
    assert q["freq_hz"] == pytest.approx(h["freq_hz"], rel=1e-6)


def fields(msgs: list[Any], kind: str) -> list[dict[str, Any]]:
    out = []
    for m in msgs:
        if m.get_type() == kind:
            d = m.to_dict()
            d.pop("mavpackettype", None)
            out.append(d)
    return out


@pytest.fixture(scope="module")
def runs(repo: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    assert shutil.which(QEMU), "qemu-system-arm is installed by `make apt`"
    host = paths.host_binary()
    assert host.is_file(), f"{host}: build the host port first (make host)"
    tmp = tmp_path_factory.mktemp("qemu")
    windows = tmp / "replay.orvw"
    make_windows(repo, windows)
    elf = build_qemu_image(repo, windows, tmp / "build")
    qemu_out = tmp / "qemu_usart2.bin"
    q = run_qemu(elf, qemu_out)
    host_out = tmp / "host.bin"
    h = subprocess.run(
        [str(host), "--windows", str(windows), "--out", str(host_out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert h.returncode == 0, h.stderr
    return {
        "qemu_rc": q.returncode,
        "qemu_stderr": q.stderr,
        "qemu": protocol.parse(qemu_out.read_bytes()),
        "host": protocol.parse(host_out.read_bytes()),
    }


def test_qemu_image_exits_cleanly_through_semihosting(runs: dict[str, Any]) -> None:
    assert runs["qemu_rc"] == 0, runs["qemu_stderr"]
    status = fields(runs["qemu"], protocol.STATUS)
    assert status, "final ORVS_STATUS missing"
    assert status[-1]["frames"] == N_FRAMES
    assert status[-1]["bad_frames"] == 0


def test_qemu_measurements_equal_host_port_field_for_field(runs: dict[str, Any]) -> None:
    q = fields(runs["qemu"], protocol.MEASUREMENT)
    h = fields(runs["host"], protocol.MEASUREMENT)
    assert len(h) == N_FRAMES and len(q) == len(h)
    for mq, mh in zip(q, h, strict=True):
        assert mq["status"] & CLOCK_FALLBACK and not mh["status"] & CLOCK_FALLBACK
        assert mq["status"] & OVERRUN == 0, "replay found the plan's segments differ"
        mq["status"] &= ~CLOCK_FALLBACK
        assert_same_measurement(mq, mh)
    # Not vacuous: the windows give valid, varied angles.
    valid = [m for m in h if m["status"] & INVALID == 0]
    assert len(valid) == N_FRAMES
    assert np.ptp([m["angle_x"] for m in valid]) > 0.05


def test_qemu_landing_target_equals_host_port(runs: dict[str, Any]) -> None:
    q = fields(runs["qemu"], protocol.LANDING_TARGET)
    h = fields(runs["host"], protocol.LANDING_TARGET)
    meas = fields(runs["host"], protocol.MEASUREMENT)
    assert len(h) == N_FRAMES and len(q) == len(h)
    for lq, lh, m in zip(q, h, meas, strict=True):
        for k in lh:
            if k in ("angle_x", "angle_y"):
                assert abs(lq[k] - lh[k]) <= 1e-2 * m[k.replace("angle", "sigma")], k
            else:
                assert lq[k] == lh[k], k


def test_qemu_reports_the_clock_fallback(runs: dict[str, Any]) -> None:
    """HSE never ready in QEMU: STATUSTEXT says so and ORVS_STATUS carries the bit."""
    texts = [m.text for m in runs["qemu"] if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("CLOCK FALLBACK") for t in texts), texts
    assert all(s["status"] & CLOCK_FALLBACK for s in fields(runs["qemu"], protocol.STATUS))
