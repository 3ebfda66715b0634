"""Survey with several beacons (issue 14): the [[beacons]] array, the old [beacon] form, checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from orvs.errors import OrvsError
from orvs.survey import load_survey
from orvs_validate.cli import survey_template

OLD = """[beacon]
lat_deg = 40.01
lon_deg = -105.24
height_m = 1650.0
"""


def _two(extra: str = "") -> str:
    return f"""[[beacons]]
id = 3
lat_deg = 40.01
lon_deg = -105.24
height_m = 1650.0
frequency_hz = 1000.0
{extra}
[[beacons]]
id = 7
lat_deg = 40.0101
lon_deg = -105.24
height_m = 1651.0
model = "A"
power_w = 2.0
"""


def test_old_single_beacon_loads_as_id_1(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text(OLD)
    s = load_survey(p)
    assert len(s.beacons) == 1 and s.beacons[0].id == 1
    assert s.beacons[0].lat_deg == s.beacon_lat_deg == 40.01


def test_beacon_array(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text(_two())
    s = load_survey(p)
    assert [b.id for b in s.beacons] == [3, 7]
    assert s.beacons[1].height_m == 1651.0 and s.beacons[1].power_w == 2.0
    assert s.beacons[0].frequency_hz == 1000.0 and s.beacons[1].frequency_hz is None
    assert s.beacon_lat_deg == 40.01  # the first beacon feeds the one-beacon fields


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (_two().replace("id = 7", "id = 3"), r"beacons\[1\]\.id = 3: ids must be unique"),
        (_two().replace("lat_deg = 40.0101", "lat_deg = nan"), r"beacons\[1\]\.lat_deg = nan"),
        (_two().replace("id = 7", "id = 0"), r"beacons\[1\]\.id = 0: expected a finite number"),
        (_two("frequency_hz = -1.0").replace("frequency_hz = 1000.0\n", ""), r"frequency_hz"),
        (
            _two().replace("lon_deg = -105.24\nheight_m = 1651.0", "lon_deg = -105.24"),
            r"missing required key beacons\[1\]\.height_m",
        ),
        (_two().replace("power_w", "pwer_w"), r"unknown key beacons\[1\]\.pwer_w \(did you mean"),
        (_two() + OLD, r"both \[beacon\] and \[\[beacons\]\]"),
        (_two().replace('model = "A"', "model = 3"), r"beacons\[1\]\.model: expected str"),
    ],
)
def test_beacon_array_bad_values(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(OrvsError, match=match):
        load_survey(p)


def test_template_shows_the_array_and_loads(tmp_path: Path) -> None:
    text = survey_template()
    assert "[[beacons]]" in text and "id = 2" in text
    p = tmp_path / "s.toml"
    p.write_text(text)
    s = load_survey(p)
    assert [b.id for b in s.beacons] == [1, 2]


def test_settings_list_every_beacon(tmp_path: Path) -> None:
    """The report's inputs table shows each surveyed beacon, not only the first."""
    p = tmp_path / "s.toml"
    p.write_text(_two())
    st = load_survey(p).settings()
    assert st["beacons[0].id"] == 3 and st["beacons[1].id"] == 7
    assert st["beacons[1].lat_deg"] == 40.0101 and st["beacons[1].power_w"] == 2.0
    assert not any(k.startswith("beacon.") for k in st)
    p.write_text(OLD)
    one = load_survey(p).settings()
    assert one["beacon.lat_deg"] == 40.01 and not any(k.startswith("beacons[") for k in one)
