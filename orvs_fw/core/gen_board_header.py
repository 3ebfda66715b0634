#!/usr/bin/env python3
"""Generate orvs_board.h from hardware/frontend.toml.

The board file is the one source of every hardware number; the firmware gets
its defaults (orvs_config_default) from the macros written here. Standalone on
purpose (stdlib tomllib only): it runs from CMake for the host, fuzz and ARM
builds and from orvs.dsp_build for the Python binding.

usage: gen_board_header.py FRONTEND_TOML OUTPUT_H
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import tomllib
from pathlib import Path

# macro name -> (dotted key, kind). Kinds: f = float, u = unsigned int, deg = degrees
# converted to radians (the firmware is SI inside).
KEYS: list[tuple[str, str, str]] = [
    ("ORVS_BOARD_DETECTOR_WIDTH_M", "detector.width_m", "f"),
    ("ORVS_BOARD_FOCAL_LENGTH_M", "optics.focal_length_m", "f"),
    ("ORVS_BOARD_FOV_HALF_RAD", "optics.fov_half_deg", "deg"),
    ("ORVS_BOARD_ADC_BITS", "adc.bits", "u"),
    ("ORVS_BOARD_ADC_RATE_SPS", "adc.throughput_sps", "f"),
    ("ORVS_BOARD_SAT_LOW", "adc.sat_low_counts", "u"),
    ("ORVS_BOARD_SAT_HIGH", "adc.sat_high_counts", "u"),
    ("ORVS_BOARD_BEACON_HZ", "beacon_modulation.frequency_hz", "f"),
    ("ORVS_BOARD_THESIS_WINDOW_S", "firmware.thesis_window_s", "f"),
    ("ORVS_BOARD_SIM_PERIODS", "firmware.simultaneous_periods", "f"),
    ("ORVS_BOARD_FREQ_TOL", "firmware.freq_tol", "f"),
    ("ORVS_BOARD_MIN_SNR", "firmware.min_snr", "f"),
    ("ORVS_BOARD_STAGE_GAIN_RATIO", "firmware.stage_gain_ratio", "f"),
]


def fail(msg: str) -> None:
    print(f"gen_board_header: {msg}", file=sys.stderr)
    sys.exit(2)


def lookup(doc: dict, key: str, src: str) -> object:
    node: object = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            fail(f"{src}: key {key} missing")
        node = node[part]
    return node


def render(doc: dict, src: str) -> str:
    lines = [
        "/* Generated from hardware/frontend.toml by orvs_fw/core/gen_board_header.py.",
        " * Do not edit: change the board file. */",
        "#ifndef ORVS_BOARD_H",
        "#define ORVS_BOARD_H",
        "",
    ]
    for macro, key, kind in KEYS:
        v = lookup(doc, key, src)
        if isinstance(v, bool) or not isinstance(v, int | float):
            fail(f"{src}: key {key}: expected a number, got {v!r}")
        if not math.isfinite(float(v)):
            fail(f"{src}: key {key}: expected a finite number, got {v!r}")
        if kind == "u":
            if float(v) != int(v) or int(v) < 0 or int(v) > 65535:
                fail(f"{src}: key {key}: expected an integer in 0..65535, got {v!r}")
            text = f"{int(v)}u"
        else:
            x = math.radians(float(v)) if kind == "deg" else float(v)
            text = f"{x:.9g}f"
            if "e" not in text and "." not in text:
                text = text[:-1] + ".0f"
        lines.append(f"#define {macro} {text}  /* {key} */")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        fail("usage: gen_board_header.py FRONTEND_TOML OUTPUT_H")
    src, out = Path(argv[1]), Path(argv[2])
    try:
        doc = tomllib.loads(src.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        fail(f"{src}: {exc}")
    text = render(doc, str(src))
    # Rewrite only on change (no needless rebuilds), atomically (parallel builds).
    if out.exists() and out.read_text(encoding="utf-8") == text:
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=".orvs_board.", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
