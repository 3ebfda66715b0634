"""The whole calibration on the virtual bench, the real chain end to end:
virtual GRBL (pty) -> bench geometry -> time-domain model -> firmware core via
the host port (pty, MAVLink) -> the driver; fit, table written over MAVLink and
read back, the sensor's calibrated output, the HTML report. Targets from the
issue; the thesis's premise (Fig. 6.7: uncalibrated error well over 0.1 deg at
the edges)."""

from __future__ import annotations

import json
import re

from orvs.cli import main
from orvs_cal.bench import run_bench


def test_full_25x25_calibration_fit_write_readback_report(tmp_path) -> None:
    # 25 x 25 as the thesis; to keep the test's wall time down a 6 x 6 held-out
    # grid, 12 measurements per point (default 25) and a fast CNC
    r = run_bench(tmp_path, 25, 6, progress=False, samples=12, fast_cnc=True)
    assert r["points"] == 625 + 36 and r["flagged"] == 0
    assert r["uncalibrated_max_deg"] > 0.3  # Fig. 6.7: non-linearity well over 0.1 deg
    assert r["heldout_rms_deg"] <= 0.01  # systematic, through the firmware's table
    assert r["heldout_max_deg"] <= 0.03
    assert r["smooth_13x13_heldout_rms_deg"] <= r["baseline_25x25_heldout_rms_deg"]
    assert r["baseline_nominal_25x25_heldout_rms_deg"] > 0.1  # the bench pose matters
    assert r["write"]["readback_equal"]
    assert r["live_calibrated_error_deg"] < 0.05  # the sensor now reports true angles
    html = (tmp_path / "report.html").read_text()
    assert len(re.findall(r"data:image/png;base64,[A-Za-z0-9+/]{1000}", html)) == 2
    assert "Held-out" in html and "RMS" in html and "Settings of the run" in html
    fit = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert fit["table"]["nx"] == 65 and fit["chosen"] in fit["heldout"]
    model = json.loads((tmp_path / "fit" / "model.json").read_text())
    assert abs(model["pose"]["roll_deg"] - 0.30) < 0.05  # the bench's true roll
    # the CLI's report over the same record and fit
    out = tmp_path / "again.html"
    assert (
        main(
            [
                "cal",
                "report",
                "--record",
                str(tmp_path / "record.jsonl"),
                "--fit",
                str(tmp_path / "fit"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert out.stat().st_size > 10_000


def test_noise_versus_power_procedure(tmp_path, capsys) -> None:
    assert (
        main(
            [
                "cal",
                "noise",
                "--virtual",
                "--out",
                str(tmp_path),
                "--n",
                "400",
                "--steps",
                "0.3,1,4",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    steps = out["steps"]
    assert [s["n"] for s in steps] == [400, 400, 400]  # the thesis's ~400 per point
    sig = [s["sigma_x_deg"] for s in steps]
    assert sig[0] > sig[1] > sig[2]  # noise falls with power
    assert sig[0] / sig[2] > 4  # about 1/P: 13x the power, > 4x less noise
    assert (tmp_path / "noise_vs_power.png").stat().st_size > 10_000
