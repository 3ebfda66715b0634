#!/usr/bin/env python3
"""Write the seed corpora of fuzz_caltable and fuzz_frame (committed; rerun to
regenerate): valid tables of a few sizes (the real writer, orvs.caltable), one
with invalid nodes, one with a bad CRC; frames in both input modes."""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from orvs.caltable import CalTable  # noqa: E402


def table(n: int, invalid: bool = False) -> bytes:
    x = np.linspace(-1, 1, n)
    X, Y = np.meshgrid(x, x)
    nodes = np.stack([np.arctan(0.268 * X), np.arctan(0.268 * Y)], -1).astype(np.float32)
    if invalid:
        nodes[0, 0] = nodes[-1, -1] = np.nan
    return CalTable(n, n, -1.0, 1.0, -1.0, 1.0, math.radians(15.0), 1, 0, nodes).to_bytes()


def main() -> None:
    cal = HERE / "corpus" / "fuzz_caltable"
    cal.mkdir(parents=True, exist_ok=True)
    (cal / "t2x2.bin").write_bytes(table(2))
    (cal / "t5x5_invalid.bin").write_bytes(table(5, invalid=True))
    (cal / "t25x25.bin").write_bytes(table(25))
    bad = bytearray(table(3))
    bad[60] ^= 1
    (cal / "t3x3_badcrc.bin").write_bytes(bytes(bad))
    fr = HERE / "corpus" / "fuzz_frame"
    fr.mkdir(parents=True, exist_ok=True)
    k = np.arange(200)
    sine = (32768 + 3000 * np.sin(2 * np.pi * k / 23.5)).astype("<u2").tobytes()
    for cfg in (0b0010, 0b0011, 0b0001, 0b0110):  # estimator, plan, averaging
        (fr / f"planned_{cfg}.bin").write_bytes(bytes([cfg, 1]) + sine * 4)
    raw = b"".join(
        struct.pack(
            "<IHBB", i * 10638, 32768 + int(2000 * math.sin(i / 3.7)), (1, 3, 2, 4)[i % 4], 0
        )
        for i in range(200)
    )
    (fr / "raw_200.bin").write_bytes(bytes([0b0010, 0]) + struct.pack("<H", 200) + raw)
    (fr / "raw_claims_more.bin").write_bytes(bytes([0, 0]) + struct.pack("<H", 60000) + raw[:80])
    (fr / "zeros.bin").write_bytes(bytes(64))


if __name__ == "__main__":
    main()
