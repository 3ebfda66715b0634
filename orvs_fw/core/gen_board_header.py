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
    # several beacons: the default table's clock tolerance (the locked pair plan's)
    ("ORVS_BOARD_BEACON_TOL", "beacon_plans.pair.tolerance", "f"),
    ("ORVS_BOARD_STAGE3_GAIN", "stage3.gain", "f"),
    ("ORVS_BOARD_STAGE3_HIGHPASS_HZ", "stage3.highpass_hz", "f"),
]

# Derived: stage 3's gain at the beacon frequency (inverting, R_in + C_in in series:
# a single-pole high-pass), i.e. stage-3 / stage-2 amplitude at the ADC. 45 V/V with
# the 225 Hz corner is 43.90 at 1 kHz (the board file's old hand-typed 45 was 2.5 %
# off). A hand-typed firmware.stage_gain_ratio is refused unless it agrees.
RATIO_KEY = "firmware.stage_gain_ratio"
RATIO_REL_TOL = 1e-3


def stage_gain_ratio(doc: dict, src: str) -> float:
    vals = {}
    for key in ("stage3.gain", "stage3.highpass_hz", "beacon_modulation.frequency_hz"):
        v = lookup(doc, key, src)
        if isinstance(v, bool) or not isinstance(v, int | float) or not float(v) > 0.0:
            fail(f"{src}: key {key}: expected a positive number, got {v!r}")
        vals[key] = float(v)
    g = vals["stage3.gain"] / math.sqrt(
        1.0 + (vals["stage3.highpass_hz"] / vals["beacon_modulation.frequency_hz"]) ** 2
    )
    fw = doc.get("firmware")
    if isinstance(fw, dict) and "stage_gain_ratio" in fw:
        v = fw["stage_gain_ratio"]
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (abs(float(v) - g) <= RATIO_REL_TOL * g)
        ):
            fail(
                f"{src}: key {RATIO_KEY} = {v!r} disagrees with [stage3] at the beacon "
                f"frequency ({g:.4g}); it is derived: set it to {g:.4g} or remove it"
            )
    return g


# The channel map: [adc_channels] map, one entry per ADC input. The firmware gets
# the input of [axis X, Y][stage 3, 2][electrode 1, 2] as a C initializer.
CHANNEL_KEY = "adc_channels.map"
ELECTRODES = ("X1", "X2", "Y1", "Y2")
STAGES = (3, 2)


def channel_map(doc: dict, src: str) -> list[list[list[int]]]:
    """ADC input of [axis][stage index (3, 2)][electrode of the pair], validated:
    inputs 1..n each once, every (electrode, stage) of ELECTRODES x STAGES once."""
    entries = lookup(doc, CHANNEL_KEY, src)
    if not isinstance(entries, list) or not entries:
        fail(f"{src}: key {CHANNEL_KEY}: expected a list of {{adc, electrode, stage}} tables")
    table: list[list[list[int]]] = [[[0, 0], [0, 0]], [[0, 0], [0, 0]]]
    seen: set[int] = set()
    for i, e in enumerate(entries):
        where = f"{src}: key {CHANNEL_KEY}[{i}]"
        if not isinstance(e, dict) or set(e) != {"adc", "electrode", "stage"}:
            fail(f"{where}: expected a table with exactly adc, electrode, stage, got {e!r}")
        adc, el, st = e["adc"], e["electrode"], e["stage"]
        if isinstance(adc, bool) or not isinstance(adc, int) or not 1 <= adc <= len(entries):
            fail(f"{where}: adc: expected an input number 1..{len(entries)}, got {adc!r}")
        if adc in seen:
            fail(f"{where}: adc {adc} appears twice")
        if el not in ELECTRODES:
            fail(f"{where}: electrode: expected one of {', '.join(ELECTRODES)}, got {el!r}")
        if st not in STAGES or isinstance(st, bool):
            fail(f"{where}: stage: expected 3 or 2, got {st!r}")
        seen.add(adc)
        k = ELECTRODES.index(el)
        slot = table[k // 2][STAGES.index(st)]
        if slot[k % 2]:
            fail(f"{where}: electrode {el} at stage {st} is already on adc {slot[k % 2]}")
        slot[k % 2] = adc
    for ax in range(2):
        for si, st in enumerate(STAGES):
            for w in range(2):
                if not table[ax][si][w]:
                    fail(
                        f"{src}: key {CHANNEL_KEY}: no input for {ELECTRODES[2 * ax + w]} stage {st}"
                    )
    return table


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
    g = stage_gain_ratio(doc, src)
    lines.append(
        f"#define ORVS_BOARD_STAGE_GAIN_RATIO {g:.9g}f"
        "  /* stage3.gain / sqrt(1 + (stage3.highpass_hz / beacon Hz)^2) */"
    )
    table = channel_map(doc, src)
    n = sum(len(stage) for axis in table for stage in axis)
    init = ", ".join(
        "{" + ", ".join("{" + ", ".join(f"{c}u" for c in pair) + "}" for pair in axis) + "}"
        for axis in table
    )
    lines += [
        "",
        f"/* {CHANNEL_KEY}: ADC input of [axis X, Y][stage 3, 2][electrode 1, 2 of the pair] */",
        f"#define ORVS_BOARD_ADC_NUM_CHANNELS {n}u",
        f"#define ORVS_BOARD_ADC_CHANNEL_MAP {{{init}}}",
    ]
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
