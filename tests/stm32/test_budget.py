"""The image's budgets: the reports exist, agree with binutils, and the check
really fails the build when a budget is exceeded."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

BUDGET = ["orvs_fw", "ports", "stm32f4", "budget.py"]


def su_dirs(elf: Path) -> list[str]:
    """The object folders of what elf links, as CMake passes them to budget.py."""
    build = elf.parents[2]
    port = elf.parent / "CMakeFiles"
    dirs = [port / f"{elf.stem}.dir", port / "orvs_port_drivers.dir",
            build / "core" / "CMakeFiles" / "orvs_core.dir",
            build / "app" / "CMakeFiles" / "orvs_app.dir"]  # fmt: skip
    return [a for d in dirs for a in ("--su-dir", str(d))]


def budget(repo: Path, elf: Path, tmp: Path, *, dirs: list[str] | None = None,
           **over: float) -> subprocess.CompletedProcess[str]:  # fmt: skip
    lim = {"flash_kib": 128.0, "ram_kib": 96.0, "stack_bytes": 6144.0} | over
    cmd = [sys.executable, str(repo.joinpath(*BUDGET)), "--elf", str(elf),
           *(dirs if dirs is not None else su_dirs(elf)), "--flash-kib", str(lim["flash_kib"]),
           "--ram-kib", str(lim["ram_kib"]), "--stack-bytes", str(int(lim["stack_bytes"])),
           "--report-dir", str(tmp)]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_reports_agree_with_binutils(arm_images: dict[str, Path]) -> None:
    elf = arm_images["elf"]
    summary = json.loads(elf.with_name("orvs_fw_size.json").read_text())
    out = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    sec = {m[1]: int(m[2]) for m in re.finditer(r"^(\.\S+)\s+(\d+)", out, re.M)}
    assert (
        summary["flash_bytes"]
        == sec[".isr_vector"] + sec[".text"] + sec[".ARM.exidx"] + sec[".data"]
    )
    assert summary["ram_bytes"] == sec[".data"] + sec[".bss"] + sec[".stack"]
    assert summary["stack_reserved_bytes"] >= 8192
    chain = summary["stack_worst_main_chain"]
    # the measurement is the deepest chain: orvs_process_frame, or since the app
    # calls it (issue 14) orvs_process_frame_beacons, whichever path is deeper
    assert chain[:2] == ["Reset_Handler", "main"]
    assert {"orvs_process_frame", "orvs_process_frame_beacons"} & set(chain)
    # Within budgets (else the build would have failed), with the frame of the core visible.
    assert summary["stack_worst_bytes"] <= summary["budget_stack_bytes"]
    assert summary["flash_bytes"] <= summary["budget_flash_bytes"]
    report = arm_images["stack_report"].read_text()
    assert "worst case" in report and "isr TIM2_IRQHandler" in report


def test_budget_check_fails_when_exceeded(
    repo: Path, arm_images: dict[str, Path], tmp_path: Path
) -> None:
    elf = arm_images["elf"]
    assert budget(repo, elf, tmp_path).returncode == 0
    for over, word in (({"flash_kib": 16}, "flash"), ({"ram_kib": 32}, "RAM"),
                       ({"stack_bytes": 1024}, "stack worst case")):  # fmt: skip
        r = budget(repo, elf, tmp_path, **over)
        assert r.returncode == 1, over
        assert f"OVER BUDGET: {word}" in r.stderr


def test_stack_report_is_the_images_own(repo: Path, arm_images: dict[str, Path],
                                        tmp_path: Path) -> None:  # fmt: skip
    """budget.py reads only the .su files of the objects the ELF links: the board
    image's worst case is what the build reported, whatever else (the QEMU twin,
    whose main.c differs) sits in the build tree; with the whole tree instead it
    would take frames from the twin's objects."""
    elf = arm_images["elf"]
    built = json.loads(elf.with_name("orvs_fw_size.json").read_text())["stack_worst_bytes"]
    assert budget(repo, elf, tmp_path).returncode == 0
    own = json.loads((tmp_path / "orvs_fw_size.json").read_text())["stack_worst_bytes"]
    assert own == built
    twin = elf.parent / "CMakeFiles" / "orvs_fw_qemu.dir"
    assert list(twin.rglob("main.c.su")), "the twin's objects are in the same tree"


def test_stack_block_at_the_top_of_sram(arm_images: dict[str, Path]) -> None:
    """The stack grows down from the end of SRAM (0x20020000), above a gap, not
    directly above .bss: an overflow does not land in the ADC and app state."""
    for elf in (arm_images["elf"], arm_images["qemu_elf"]):
        out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                             check=True).stdout  # fmt: skip
        sym = {p[2]: int(p[0], 16) for p in (ln.split() for ln in out.splitlines()) if len(p) == 3}
        assert sym["_estack"] == 0x2002_0000
        assert sym["_sstack"] == 0x2002_0000 - 8192
        assert sym["_ebss"] < sym["_sstack"] - 4096  # a gap, not adjacent
