"""`orvs fw build`: cross-build the STM32F4 image and print its size report.

Runs CMake with the port's arm-none-eabi toolchain file into build/arm (as
`make arm` does), then `arm-none-eabi-size` on the .elf: flash = text + data,
RAM = data + bss (the stack and heap regions the linker script reserves are in
bss).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

from orvs.errors import OrvsError
from orvs.fwtool import paths


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("build", help="cross-build the STM32F4 image (build/arm) and print sizes")
    p.add_argument("--build-dir", type=Path, default=paths.ARM_BUILD)
    p.add_argument("--build-type", default="MinSizeRel")
    p.add_argument("--json", type=Path, help="write the size report as JSON here")
    p.set_defaults(func=run)


def elf_sizes(elf: Path) -> dict[str, int]:
    """text, data, bss [bytes] of an ARM .elf (Berkeley format of arm-none-eabi-size),
    with flash_bytes = text + data and ram_bytes = data + bss."""
    tool = shutil.which("arm-none-eabi-size")
    if tool is None:
        raise OrvsError("arm-none-eabi-size not found: install binutils-arm-none-eabi (make apt)")
    out = subprocess.run([tool, "-B", str(elf)], capture_output=True, text=True)
    if out.returncode != 0:
        raise OrvsError(f"{elf}: arm-none-eabi-size failed: {out.stderr.strip()}")
    lines = out.stdout.strip().splitlines()
    if len(lines) < 2:
        raise OrvsError(f"{elf}: unexpected arm-none-eabi-size output: {out.stdout!r}")
    text, data, bss = (int(v) for v in lines[1].split()[:3])
    return {
        "text": text,
        "data": data,
        "bss": bss,
        "flash_bytes": text + data,
        "ram_bytes": data + bss,
    }


def run(args: argparse.Namespace) -> int:
    if not paths.ARM_TOOLCHAIN.is_file():
        raise OrvsError(f"{paths.ARM_TOOLCHAIN}: toolchain file missing (the STM32F4 port)")
    bdir: Path = args.build_dir
    cfg = [
        "cmake", "-S", str(paths.FW), "-B", str(bdir), "-G", "Ninja",
        f"-DCMAKE_BUILD_TYPE={args.build_type}",
        f"-DCMAKE_TOOLCHAIN_FILE={paths.ARM_TOOLCHAIN}",
        f"-DPython3_EXECUTABLE={sys.executable}",
    ]  # fmt: skip
    for cmd in (cfg, ["cmake", "--build", str(bdir)]):
        r = subprocess.run(cmd)
        if r.returncode != 0:
            raise OrvsError(
                f"{' '.join(cmd[:2])} failed (exit {r.returncode}); see the output above"
            )
    elf = bdir / "ports" / "stm32f4" / "orvs_fw.elf"
    if not elf.is_file():
        raise OrvsError(f"{elf}: not produced by the build")
    sizes = elf_sizes(elf)
    print(f"{elf}")
    print(
        f"  flash {sizes['flash_bytes']:8d} bytes (text {sizes['text']} + data {sizes['data']}) of 1048576"
    )
    print(
        f"  RAM   {sizes['ram_bytes']:8d} bytes (data {sizes['data']} + bss {sizes['bss']}) of 196608 (128 K SRAM + 64 K CCM)"
    )
    if args.json:
        args.json.write_text(json.dumps({"elf": str(elf), **sizes}, indent=2) + "\n")
    return 0
