"""The host tools' default serial rate is the board's USART rate."""

from __future__ import annotations

import re
from pathlib import Path

from orvs import protocol


def test_sensor_baud_matches_the_stm32_port(repo: Path) -> None:
    header = (repo / "orvs_fw/ports/stm32f4/src/usart.h").read_text()
    m = re.search(r"#define\s+ORVS_USART_BAUD\s+(\d+)u?", header)
    assert m is not None, "ORVS_USART_BAUD not found in usart.h"
    assert protocol.SENSOR_BAUD == int(m.group(1))
