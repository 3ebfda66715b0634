"""Where the firmware's sources and the Makefile's build trees are."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FW = REPO / "orvs_fw"
HOST_BUILD = REPO / "build" / "host"
RELEASE_BUILD = REPO / "build" / "host-release"
ARM_BUILD = REPO / "build" / "arm"
ARM_TOOLCHAIN = FW / "ports" / "stm32f4" / "toolchain-arm-none-eabi.cmake"
ARM_ELF = ARM_BUILD / "ports" / "stm32f4" / "orvs_fw.elf"


def host_binary(release: bool = False) -> Path:
    """orvs_host of the sanitized (default) or release build; $ORVS_HOST overrides."""
    env = os.environ.get("ORVS_HOST")
    if env:
        return Path(env)
    return (RELEASE_BUILD if release else HOST_BUILD) / "ports" / "host" / "orvs_host"
