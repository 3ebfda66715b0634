"""The real STM32F4 port under QEMU (netduinoplus2: STM32F405, Cortex-M4F): the
QEMU twin of the image replays sample windows linked into its flash through the
same plan/acquire/app loop as the board, exits through semihosting, and its
USART2 MAVLink must equal the host port's output for the same windows, field
for field (ORVS_MEASUREMENT and LANDING_TARGET). The emulator's RCC never
reports HSE ready, so the image also proves the clock fallback path: every
measurement carries ORVS_ST_CLOCK_FALLBACK, which the host port (no clock) never
sets; that bit is the one expected difference."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from orvs import protocol, resources, status

QEMU = "qemu-system-arm"
N_FRAMES = 24  # = conftest.QEMU_FRAMES
SATURATED = (5, 6, 13)  # = conftest.QEMU_SATURATED: X stage 3 clips, the plan moves X to stage 2
TABLE_ID = 0x5EED  # = conftest.QEMU_TABLE_ID


def run_qemu(elf: Path, out: Path, append: str = "") -> subprocess.CompletedProcess[str]:
    """Run the QEMU twin; `append` reaches its test hooks through semihosting
    (SYS_GET_CMDLINE): "budget=US" sets the loop budget, "fault=N" executes an
    undefined instruction after N frames."""
    cmd = [
        QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
        "-semihosting-config", "enable=on,target=native", "-icount", "shift=0",
        "-serial", "null", "-serial", f"file:{out}", "-kernel", str(elf), "-append", append,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def assert_same_measurement(q: dict[str, Any], h: dict[str, Any]) -> None:
    """Bit-identical, every field: the core computes its sines, cosines,
    arctangents and exponential itself (orvs_fw/core/src/fmath.c) in plain
    binary32 arithmetic, so newlib-nano on the MCU and glibc on the host cannot
    round them differently (they did: 20 of 22 angle pairs equal, the worst
    3e-8 rad apart). The one expected difference is ORVS_ST_CLOCK_FALLBACK,
    masked by the caller."""
    assert set(q) == set(h)
    for k in h:
        assert q[k] == h[k], (k, q[k], h[k])


def fields(msgs: list[Any], kind: str) -> list[dict[str, Any]]:
    out = []
    for m in msgs:
        if m.get_type() == kind:
            d = m.to_dict()
            d.pop("mavpackettype", None)
            out.append(d)
    return out


@pytest.fixture(scope="module")
def runs(
    tmp_path_factory: pytest.TempPathFactory, stm32: ModuleType, arm_images: dict[str, Path]
) -> dict[str, Any]:
    assert shutil.which(QEMU), "qemu-system-arm is installed by `make apt`"
    host = resources.host_binary(must_exist=False)
    assert host.is_file(), f"{host}: build the host port first (make host)"
    tmp = tmp_path_factory.mktemp("qemu")
    images = arm_images
    windows, table, elf = images["windows"], images["table"], images["qemu_elf"]
    qemu_out = tmp / "qemu_usart2.bin"
    q = run_qemu(elf, qemu_out)
    host_out = tmp / "host.bin"
    h = subprocess.run(
        [
            str(host),
            "--windows",
            str(windows),
            "--out",
            str(host_out),
            "--quiet",
            "--table-file",
            str(shutil.copy(table, tmp / "host_table.orvc")),
        ],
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
    # The table linked into the emulated sector 11 was read and accepted at boot.
    assert status[-1]["table_state"] == 1 and status[-1]["table_id"] == TABLE_ID


def test_qemu_measurements_equal_host_port_field_for_field(runs: dict[str, Any]) -> None:
    q = fields(runs["qemu"], protocol.MEASUREMENT)
    h = fields(runs["host"], protocol.MEASUREMENT)
    assert len(h) == N_FRAMES and len(q) == len(h)
    for mq, mh in zip(q, h, strict=True):
        assert mq["status"] & status.bit("CLOCK_FALLBACK") and not mh["status"] & status.bit(
            "CLOCK_FALLBACK"
        )
        assert mq["status"] & status.bit("OVERRUN") == 0, "replay found the plan's segments differ"
        mq["status"] &= ~status.bit("CLOCK_FALLBACK")
        assert_same_measurement(mq, mh)
    # Not vacuous: calibrated, varied angles, and the stage switch was replayed.
    valid = [m for m in h if m["status"] & status.invalid_mask() == 0]
    assert len(valid) >= N_FRAMES - 2 * len(SATURATED)
    assert all(m["status"] & status.bit("UNCALIBRATED") == 0 for m in q)
    assert np.ptp([m["angle_x"] for m in valid]) > 0.05
    assert {m["stage_x"] for m in q} >= {2, 3}


def test_qemu_landing_target_equals_host_port(runs: dict[str, Any]) -> None:
    """LANDING_TARGET goes out for valid measurements only: same count, and
    bit-identical fields (the mapping through the mounting uses the core's own
    tan and atan, orvs_fw/core/src/los.c)."""
    q = fields(runs["qemu"], protocol.LANDING_TARGET)
    h = fields(runs["host"], protocol.LANDING_TARGET)
    meas = [
        m
        for m in fields(runs["host"], protocol.MEASUREMENT)
        if m["status"] & status.invalid_mask() == 0
    ]
    assert len(h) == len(meas) >= N_FRAMES - 2 * len(SATURATED) and len(q) == len(h)
    for lq, lh, m in zip(q, h, meas, strict=True):
        assert lh["time_usec"] == m["time_usec"]
        assert lq == lh


def test_qemu_reports_the_clock_fallback(runs: dict[str, Any]) -> None:
    """HSE never ready in QEMU: STATUSTEXT says so and ORVS_STATUS carries the bit."""
    texts = [m.text for m in runs["qemu"] if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("CLOCK FALLBACK") for t in texts), texts
    assert all(
        s["status"] & status.bit("CLOCK_FALLBACK") for s in fields(runs["qemu"], protocol.STATUS)
    )


def test_qemu_loop_budget_counts_every_overrun(
    arm_images: dict[str, Path], runs: dict[str, Any], tmp_path: Path
) -> None:
    """Pipelined: each frame's processing must end before the next frame is
    acquired. At the recorded acquisition times (2.1-4.2 ms per frame; -icount
    shift=0, 1 ns per instruction) none overruns; every
    one does at 5 us per segment (all but the last, which has no next frame), and ORVS_STATUS says so
    (never silent)."""
    normal = fields(runs["qemu"], protocol.STATUS)[-1]
    assert normal["overruns"] == 0 and 0.0 < normal["load"] < 100.0
    out = tmp_path / "tight.bin"
    r = run_qemu(arm_images["qemu_elf"], out, "budget=5")
    assert r.returncode == 0, r.stderr
    tight = fields(protocol.parse(out.read_bytes()), protocol.STATUS)[-1]
    assert tight["frames"] == N_FRAMES and tight["overruns"] == N_FRAMES - 1
    assert tight["load"] > 100.0


def test_qemu_fault_is_reported_over_the_usart(arm_images: dict[str, Path], tmp_path: Path) -> None:
    """An undefined instruction after 3 frames: the UsageFault handler reports the
    stacked PC and CFSR (UNDEFINSTR, bit 16) as STATUSTEXT, then ends the run."""
    out = tmp_path / "fault.bin"
    r = run_qemu(arm_images["qemu_elf"], out, "fault=3")
    assert r.returncode == 3, r.stderr
    msgs = protocol.parse(out.read_bytes())
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    fault = [t for t in texts if t.startswith("FAULT pc=")]
    assert len(fault) == 1 and any(t.startswith("cfsr=00010000") for t in texts), texts
    assert all(m.severity == 2 for m in msgs if m.get_type() == "STATUSTEXT" and "FAULT" in m.text)
    pc = int(fault[0].split("pc=")[1].split()[0], 16)
    assert 0x08000000 <= pc < 0x080E0000  # inside the image
    assert len(fields(msgs, protocol.MEASUREMENT)) == 3


def test_vector_table_points_at_the_handlers(arm_images: dict[str, Path], tmp_path: Path) -> None:
    """The board image's vector table: initial SP at the top of the stack block,
    reset and the used interrupts at their handlers (Thumb bit set), every other
    slot at Default_Handler (never 0)."""
    elf = arm_images["elf"]
    nm = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True)
    sym = {
        p[2]: int(p[0], 16) for p in (ln.split() for ln in nm.stdout.splitlines()) if len(p) == 3
    }
    raw = tmp_path / "vectors.bin"
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", "-j", ".isr_vector", str(elf), str(raw)],
                   check=True)  # fmt: skip
    vec = np.frombuffer(raw.read_bytes(), dtype="<u4")
    assert len(vec) == 16 + 82
    assert vec[0] == sym["_estack"]
    want = {1: "Reset_Handler", 3: "HardFault_Handler", 15: "SysTick_Handler",
            16 + 17: "DMA1_Stream6_IRQHandler", 16 + 28: "TIM2_IRQHandler",
            16 + 38: "USART2_IRQHandler", 16 + 58: "DMA2_Stream2_IRQHandler"}  # fmt: skip
    for slot, name in want.items():
        assert vec[slot] == sym[name] | 1, name
    others = [int(v) for i, v in enumerate(vec) if i not in want and i not in (0, 4, 5, 6) and
              i not in (7, 8, 9, 10, 13)]  # fmt: skip
    assert set(others) == {sym["Default_Handler"] | 1}


def test_qemu_thesis_plan_multi_segment_frames_equal_host_port(
    arm_images: dict[str, Path], tmp_path: Path, stm32: ModuleType
) -> None:
    """Replay set 1 (thesis plan, from its window header): each frame is X3, then
    X2 only when X3 clipped, then Y3, decided by orvs_plan_next on the MCU from
    the samples so far; the stream equals the host port's as above."""
    out = tmp_path / "thesis.bin"
    r = run_qemu(arm_images["qemu_elf"], out, "windows=1")
    assert r.returncode == 0, r.stderr
    host_out = tmp_path / "thesis_host.bin"
    h = subprocess.run(
        [str(resources.host_binary()), "--windows", str(arm_images["windows_thesis"]),
         "--out", str(host_out), "--quiet",
         "--table-file", str(shutil.copy(arm_images["table"], tmp_path / "t.orvc"))],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert h.returncode == 0, h.stderr
    q = fields(protocol.parse(out.read_bytes()), protocol.MEASUREMENT)
    hm = fields(protocol.parse(host_out.read_bytes()), protocol.MEASUREMENT)
    assert len(hm) == stm32.QEMU_THESIS_FRAMES and len(q) == len(hm)
    assert all(m["plan"] == 0 for m in q)
    for mq, mh in zip(q, hm, strict=True):
        assert mq["status"] & status.bit("OVERRUN") == 0, "replay found the plan's segments differ"
        mq["status"] &= ~status.bit("CLOCK_FALLBACK")
        assert_same_measurement(mq, mh)
    # X and Y 2.1 ms apart (thesis design limit 5), and stage 2 inside a frame.
    assert all(abs(m["xy_skew_us"]) > 2000 for m in q)
    assert 2 in {m["stage_x"] for m in q}


def test_qemu_beacon_table_equals_host_port(
    arm_images: dict[str, Path], tmp_path: Path, stm32: ModuleType
) -> None:
    """Replay set 2 (two beacons) with the default beacon table of two entries and
    a 10 m baseline ("bcn=2 base=1000", as PARAM_SETs before the first frame; the
    host port with the same --param): one ORVS_MEASUREMENT per beacon with its id,
    and the LANDING_TARGET of the pair (the midpoint, formed with sqrtf and the
    core's mapping; the distance from orvs_los_pair_distance), field for field
    the host port's (issue 14)."""
    out = tmp_path / "beacons.bin"
    r = run_qemu(arm_images["qemu_elf"], out, "windows=2 bcn=2 base=1000")
    assert r.returncode == 0, r.stderr
    host_out = tmp_path / "beacons_host.bin"
    h = subprocess.run(
        [str(resources.host_binary()), "--windows", str(arm_images["windows_beacons"]),
         "--out", str(host_out), "--quiet", "--param", "ORVS_BCN_BASE_M=10",
         "--param", "ORVS_BCN_N=2",
         "--table-file", str(shutil.copy(arm_images["table"], tmp_path / "t.orvc"))],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert h.returncode == 0, h.stderr
    qmsgs, hmsgs = protocol.parse(out.read_bytes()), protocol.parse(host_out.read_bytes())
    q, hm = fields(qmsgs, protocol.MEASUREMENT), fields(hmsgs, protocol.MEASUREMENT)
    assert len(hm) == 2 * stm32.QEMU_BEACON_FRAMES and len(q) == len(hm)
    assert [m["beacon_id"] for m in hm[:4]] == [1, 2, 1, 2]
    for mq, mh in zip(q, hm, strict=True):
        assert mq["status"] & status.bit("OVERRUN") == 0, "replay found the plan's segments differ"
        mq["status"] &= ~status.bit("CLOCK_FALLBACK")
        assert_same_measurement(mq, mh)
    lq, lh = fields(qmsgs, protocol.LANDING_TARGET), fields(hmsgs, protocol.LANDING_TARGET)
    assert len(lh) >= stm32.QEMU_BEACON_FRAMES // 2 and lq == lh
    assert all(t["distance"] > 0.0 for t in lh)  # the pair's, with the baseline


class QemuLink:
    """The QEMU twin's USART2 on a pair of FIFOs (-chardev pipe): a reader thread
    collects its output; write() sends MAVLink into the emulated USART RX."""

    def __init__(self, elf: Path, tmp: Path, append: str) -> None:
        import os
        import threading

        base = tmp / "usart2"
        for suffix in (".in", ".out"):
            os.mkfifo(f"{base}{suffix}")
        self.out_fd = os.open(f"{base}.out", os.O_RDONLY | os.O_NONBLOCK)
        cmd = [
            QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
            "-semihosting-config", "enable=on,target=native", "-icount", "shift=auto",
            "-chardev", f"pipe,id=u2,path={base}", "-serial", "null", "-serial", "chardev:u2",
            "-kernel", str(elf), "-append", append,
        ]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.in_fd = os.open(f"{base}.in", os.O_WRONLY)  # blocks until QEMU opens it
        self.buf = bytearray()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        import os
        import select

        while True:
            r, _, _ = select.select([self.out_fd], [], [], 0.05)
            if r:
                try:
                    chunk = os.read(self.out_fd, 65536)
                except BlockingIOError:
                    continue
                if not chunk and self.proc.poll() is not None:
                    return
                with self.lock:
                    self.buf += chunk
            elif self.proc.poll() is not None:
                return

    def messages(self) -> list[Any]:
        with self.lock:
            return protocol.parse(bytes(self.buf))

    def wait_for(self, pred: Any, timeout: float = 20.0) -> list[Any]:
        import time

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msgs = self.messages()
            if pred(msgs):
                return msgs
            time.sleep(0.05)
        raise AssertionError(f"timeout; got {[m.get_type() for m in self.messages()][-20:]}")

    def write(self, data: bytes) -> None:
        import os

        os.write(self.in_fd, data)

    def close(self) -> int:
        import os

        if self.proc.poll() is None:  # lingering: the test is done with it
            self.proc.terminate()
        rc = self.proc.wait(timeout=60)
        self.thread.join(timeout=5)
        os.close(self.in_fd)
        os.close(self.out_fd)
        return rc


def test_qemu_mavlink_input_params_and_table_upload(
    arm_images: dict[str, Path], tmp_path: Path, stm32: ModuleType
) -> None:
    """MAVLink into the emulated USART2 RX (interrupt, ring, app): PARAM_SET is
    answered with PARAM_VALUE; a table upload is received whole and verified, and
    storing it fails on QEMU's stub flash interface (erase/program "succeed",
    the read-back still holds the linked table, not the new one), so the sensor
    answers ERR_STORE and keeps its table: never a false COMMITTED."""
    link = QemuLink(arm_images["qemu_elf"], tmp_path, "linger=60000")
    try:
        link.wait_for(lambda ms: any(m.get_type() == protocol.STATUS for m in ms))
        enc = protocol.encoder()
        link.write(enc.param_set_encode(1, 158, b"ORVS_OUT_RATE", 25.0, 9).pack(enc))
        msgs = link.wait_for(lambda ms: any(
            m.get_type() == protocol.PARAM_VALUE and protocol.param_id(m) == "ORVS_OUT_RATE"
            for m in ms))  # fmt: skip
        pv = [m for m in msgs if m.get_type() == protocol.PARAM_VALUE][-1]
        assert pv.param_value == 25.0
        table = stm32.make_table(tmp_path / "new.orvc", table_id=0x77)
        assert table != arm_images["table"].read_bytes()
        crc = int.from_bytes(table[-4:], "little")
        link.write(enc.orvs_table_begin_encode(1, 158, len(table), crc, 0x77).pack(enc))
        for off in range(0, len(table), protocol.TABLE_CHUNK):
            chunk = table[off : off + protocol.TABLE_CHUNK]
            data = chunk + bytes(protocol.TABLE_CHUNK - len(chunk))
            link.write(enc.orvs_table_data_encode(1, 158, off, len(chunk), data).pack(enc))
        msgs = link.wait_for(lambda ms: any(
            m.get_type() == protocol.TABLE_ACK and m.result >= 1 for m in ms))  # fmt: skip
        n_ack = len(msgs)
        msgs = link.wait_for(lambda ms: any(m.get_type() == protocol.STATUS for m in ms[n_ack:]))
    finally:
        link.close()
    final = [m.result for m in msgs if m.get_type() == protocol.TABLE_ACK and m.result >= 1]
    assert final == [8], final  # ORVS_TABLE_RESULT_ERR_STORE
    status = fields(msgs, protocol.STATUS)[-1]
    assert status["table_id"] == TABLE_ID and status["table_state"] == 1  # the old one kept


def test_qemu_sequence_numbers_continuous_from_boot(runs: dict[str, Any], arm_images: dict[str, Path],
                                                    tmp_path: Path) -> None:  # fmt: skip
    """Every packet the image sends, the boot STATUSTEXT (CLOCK FALLBACK) first,
    carries the link's next sequence number (they all carried 0 before), and a
    fault's STATUSTEXT continue it: a receiver sees no gap and no repeat."""
    msgs = runs["qemu"]
    assert msgs[0].get_type() == "STATUSTEXT" and msgs[0].text.startswith("CLOCK FALLBACK")
    seqs = [m.get_seq() for m in msgs]
    assert seqs == [k % 256 for k in range(len(seqs))]
    out = tmp_path / "fault.bin"
    assert run_qemu(arm_images["qemu_elf"], out, "fault=3").returncode == 3
    fault = protocol.parse(out.read_bytes())
    assert sum(m.get_type() == "STATUSTEXT" and "FAULT" in m.text for m in fault) == 1
    seqs = [m.get_seq() for m in fault]
    assert seqs == [k % 256 for k in range(len(seqs))]
