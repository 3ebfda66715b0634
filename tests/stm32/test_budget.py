"""The image's budgets: the reports exist, agree with binutils, and the check
really fails the build when a budget is exceeded."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

BUDGET = ["orvs_fw", "ports", "stm32f4", "budget.py"]


def budget(repo: Path, elf: Path, tmp: Path, **over: float) -> subprocess.CompletedProcess[str]:
    lim = {"flash_kib": 128.0, "ram_kib": 96.0, "stack_bytes": 6144.0} | over
    cmd = [sys.executable, str(repo.joinpath(*BUDGET)), "--elf", str(elf),
           "--su-dir", str(elf.parents[2]), "--flash-kib", str(lim["flash_kib"]),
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
    assert chain[:2] == ["Reset_Handler", "main"] and "orvs_process_frame" in chain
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
