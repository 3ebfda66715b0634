"""The demo's four-beacon flight (scripts/demo.d/60-several-beacons.sh, its
own command lines): thesis-grade GPS over the 6 m square, biases 0.3 / -0.2 /
2 deg, and the report validates all three axes (issue 14's "done when"), each
recovered within its 3 sigma of the flight's true mean error and that 3 sigma
within the axis's separable limit (the README's figures)."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np

from orvs.cli import main

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "demo.d" / "60-several-beacons.sh"


def _commands(d: Path) -> list[list[str]]:
    """The script's `orvs` command lines, its $D folder replaced by ``d``."""
    text = SCRIPT.read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        m = re.match(r'\s*"\$ORVS" (.*?)( >/dev/null)?$', line)
        if m:
            out.append([a.replace("$D", str(d)) for a in shlex.split(m[1])])
    return out


def test_demo_square_validates_every_axis(tmp_path: Path) -> None:
    from orvs_validate.bound import SEPARABLE_DEG, SEPARABLE_YAW_DEG
    from orvs_validate.report import axis_verdicts

    cmds = _commands(tmp_path)
    assert [c[:2] for c in cmds] == [["sim", "flight"], ["validate", "run"]]
    assert {"--layout", "square", "--gps", "thesis", "--bias-yaw", "2"} <= set(cmds[0])
    assert main(cmds[0]) == 0
    assert main([*cmds[1], "--no-rrd"]) == 0
    s = json.loads((tmp_path / "report_square" / "summary.json").read_text())
    v = s["verdict"]
    assert v["bias_separable"] and all(
        v["bias_separable_axes"][a] for a in ("roll", "pitch", "yaw")
    )
    assert all(t.startswith("validated") for _a, t in axis_verdicts(v))
    tr = np.load(tmp_path / "square" / "truth.npz")
    t = tr["t_truth"]
    used = np.zeros(len(t), bool)
    for p in next(iter(s["results"].values()))["passes"]:
        used |= (t >= p["t0"]) & (t <= p["t1"])
    truth = np.degrees(tr["euler_err"][used].mean(0))
    lim = {"roll": SEPARABLE_DEG, "pitch": SEPARABLE_DEG, "yaw": SEPARABLE_YAW_DEG}
    for k, ax in enumerate(("roll", "pitch", "yaw")):
        sig3 = 3 * v["bias_sigma_deg"][ax]
        assert abs(v["bias_deg"][ax] - truth[k]) <= sig3, ax
        assert 0.02 <= sig3 <= lim[ax], ax  # told apart, and not implausibly tight
    res = next(iter(s["results"].values()))
    assert sorted(res["per_beacon"], key=int) == ["1", "2", "3", "4"]
    assert (tmp_path / "report_square" / "heading.png").stat().st_size > 10_000
