"""frontend.toml loads into typed dataclasses; bad values and missing keys give
one OrvsError that names the key and its unit."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from link_budget.frontend import DEFAULT_PATH, load_frontend
from orvs.errors import OrvsError


def test_thesis_values_load() -> None:
    fe = load_frontend()
    assert fe.detector.width_m == 0.010
    assert fe.detector.responsivity_a_per_w == 0.63
    assert fe.optics.aperture_area_m2 == 0.001  # erratum 1
    assert fe.stage1.transimpedance_ohm == 50000.0
    assert fe.stage2.gain == 45.0 and fe.stage3.highpass_hz == 225.0
    assert fe.beacons["A"].power_w == 5.0 and fe.beacons["A"].beam_full_width_deg == 18.0
    assert fe.beacons["B"].power_w == 2.0 and fe.beacons["B"].beam_full_width_deg == 95.0
    assert math.isclose(fe.filter.transmission, 0.1)
    assert math.isclose(math.degrees(fe.lens_fov_half_rad), 15.0, abs_tol=1e-3)
    assert fe.adc.bits == 16 and isinstance(fe.adc.bits, int)


def test_replace_returns_validated_copy() -> None:
    fe = load_frontend()
    fe2 = fe.replace(**{"stage1.transimpedance_ohm": 1e5, "beacons.A.power_w": 1.0})
    assert fe2.stage1.transimpedance_ohm == 1e5 and fe.stage1.transimpedance_ohm == 5e4
    assert fe2.beacons["A"].power_w == 1.0 and fe.beacons["A"].power_w == 5.0


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("beacons.A.power_w", -1.0, r"beacons\.A\.power_w: expected > 0 W"),
        (
            "beacons.B.beam_full_width_deg",
            0.0,
            r"beacons\.B\.beam_full_width_deg: expected > 0 deg",
        ),
        ("optics.fov_half_deg", 20.0, r"optics\.fov_half_deg: 20 deg is beyond the lens"),
        (
            "stage1.transimpedance_ohm",
            "abc",
            r"stage1\.transimpedance_ohm: expected a number \[ohm\]",
        ),
        (
            "noise.temperature_k",
            float("nan"),
            r"noise\.temperature_k: expected a finite number \[K\]",
        ),
    ],
)
def test_bad_parameter_names_key_and_unit(key: str, value: object, pattern: str) -> None:
    with pytest.raises(OrvsError, match=pattern):
        load_frontend().replace(**{key: value})


def _write_without(tmp_path: Path, section: str, key: str) -> Path:
    text = DEFAULT_PATH.read_text()
    lines, in_sec, removed = [], False, False
    for line in text.splitlines():
        if line.startswith("["):
            in_sec = line.strip() == f"[{section}]"
        if in_sec and re.match(rf"{key}\s*=", line):
            removed = True
            continue
        lines.append(line)
    assert removed
    p = tmp_path / "frontend.toml"
    p.write_text("\n".join(lines))
    return p


@pytest.mark.parametrize(
    ("section", "key", "unit"),
    [
        ("stage2", "gain", "V/V"),
        ("adc_part", "reference_v", "V"),
        ("detector", "responsivity_a_per_w", "A/W"),
    ],
)
def test_missing_key_is_named(tmp_path: Path, section: str, key: str, unit: str) -> None:
    p = _write_without(tmp_path, section, key)
    with pytest.raises(OrvsError) as ei:
        load_frontend(p)
    msg = str(ei.value)
    assert f"missing key {section}.{key} [{unit}]" in msg and str(p) in msg


def test_bad_toml_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "x.toml"
    p.write_text("schema_version = 1\n[detector\n")
    with pytest.raises(OrvsError, match="not valid TOML"):
        load_frontend(p)
    with pytest.raises(OrvsError, match="no such front-end file"):
        load_frontend(tmp_path / "nope.toml")
