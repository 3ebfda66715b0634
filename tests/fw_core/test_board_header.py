"""orvs_board.h generation from hardware/frontend.toml (the script CMake and
orvs.dsp_build run): values, and errors that name the file and key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GEN = REPO / "orvs_fw" / "core" / "gen_board_header.py"
TOML = REPO / "hardware" / "frontend.toml"


def run(src: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(GEN), str(src), str(out)], capture_output=True, text=True
    )


def test_header_from_the_board_file(tmp_path):
    out = tmp_path / "orvs_board.h"
    assert run(TOML, out).returncode == 0
    text = out.read_text()
    assert "#define ORVS_BOARD_ADC_RATE_SPS 94000.0f" in text
    assert "#define ORVS_BOARD_SAT_HIGH 65533u" in text
    assert "#define ORVS_BOARD_FOV_HALF_RAD 0.261799388f" in text  # 15 deg in rad
    mtime = out.stat().st_mtime_ns
    assert run(TOML, out).returncode == 0
    assert out.stat().st_mtime_ns == mtime  # unchanged: not rewritten (no rebuild)


def test_errors_name_the_key(tmp_path):
    src = tmp_path / "frontend.toml"
    src.write_text(TOML.read_text().replace("throughput_sps = 94000.0", "throughput_sps = 'fast'"))
    r = run(src, tmp_path / "h.h")
    assert r.returncode == 2 and "adc.throughput_sps" in r.stderr and str(src) in r.stderr
    src.write_text(TOML.read_text().replace("sat_low_counts = 2", "sat_low_counts = 2.5"))
    r = run(src, tmp_path / "h.h")
    assert r.returncode == 2 and "adc.sat_low_counts" in r.stderr
    src.write_text(TOML.read_text().replace("[beacon_modulation]", "[beacon]"))
    r = run(src, tmp_path / "h.h")
    assert r.returncode == 2 and "beacon_modulation.frequency_hz missing" in r.stderr
    assert not (tmp_path / "h.h").exists()


def test_stage_gain_ratio_is_derived_from_stage3(tmp_path):
    out = tmp_path / "h.h"
    # the board file's [stage3]: 45 V/V with a 225 Hz high-pass -> 43.90 at 1 kHz
    assert run(TOML, out).returncode == 0
    assert "#define ORVS_BOARD_STAGE_GAIN_RATIO 43.9024" in out.read_text()
    src = tmp_path / "frontend.toml"
    text = TOML.read_text()
    assert "stage_gain_ratio" not in text  # derived, not typed
    # a change of stage 3 moves it
    src.write_text(text.replace("highpass_hz = 225.0", "highpass_hz = 500.0"))
    assert run(src, out).returncode == 0
    assert "#define ORVS_BOARD_STAGE_GAIN_RATIO 40.2492" in out.read_text()
    # a hand-typed copy that disagrees with [stage3] is refused
    src.write_text(text.replace("[firmware]\n", "[firmware]\nstage_gain_ratio = 45.0\n"))
    r = run(src, tmp_path / "h2.h")
    assert r.returncode == 2 and "firmware.stage_gain_ratio" in r.stderr and str(src) in r.stderr
