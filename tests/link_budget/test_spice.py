"""The ngspice netlist of one channel agrees with the Python transfer functions
and the thesis's noise figure (ngspice from Debian, batch mode)."""

from __future__ import annotations

from pathlib import Path

import pytest

from link_budget import spice
from link_budget import stages as S
from link_budget.frontend import load_frontend


def test_ngspice_gain_and_noise_match_model(tmp_path: Path) -> None:
    fe = load_frontend()
    r = spice.run(fe, tmp_path)
    assert r["g2"] == pytest.approx(S.gain_at(fe, 1000.0, 2), rel=0.10)
    assert r["g3"] == pytest.approx(S.gain_at(fe, 1000.0, 3), rel=0.10)
    n2 = S.noise_rms_v(fe, stage=2, f_lo=1.0, f_hi=1e7)["total"]
    n3 = S.noise_rms_v(fe, stage=3, f_lo=1.0, f_hi=1e7)["total"]
    assert r["onoise2"] == pytest.approx(n2, rel=0.10)
    assert r["onoise3"] == pytest.approx(n3, rel=0.10)
    # thesis 6.1.2: 36,000 V/A x 32 V/V at 1 kHz; 300 uV RMS at the stage-2 output
    assert r["g2"] == pytest.approx(36000 * 32, rel=0.05)
    assert r["onoise2"] == pytest.approx(300e-6, rel=0.10)


def test_ngspice_follows_frontend_toml(tmp_path: Path) -> None:
    # double the transimpedance (its corner stays 1 kHz): the netlist must follow,
    # its values are not in the .cir
    base = spice.run(load_frontend(), tmp_path / "base")
    fe = load_frontend().replace(**{"stage1.transimpedance_ohm": 100000.0})
    r = spice.run(fe, tmp_path / "double")
    assert r["g2"] == pytest.approx(S.gain_at(fe, 1000.0, 2), rel=0.10)
    assert r["g2"] / base["g2"] == pytest.approx(2.0, rel=0.01)
