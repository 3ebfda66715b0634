"""The HTML report in a real browser (headless Chromium): every image loads,
nothing sticks out of the page, the verdict is at the top; with four beacons
also the verdict per axis, a line per beacon and the heading plot."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

CHECK = """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  const ok = imgs.filter(i => i.complete && i.naturalWidth > 0).length;
  const w = document.documentElement.clientWidth;
  const cut = [...document.querySelectorAll('img, table, p, h1, h2')]
    .filter(e => e.getBoundingClientRect().right > w + 1).length;
  const first = document.querySelector('p');
  const axes = document.querySelectorAll('td.axis').length;
  const heading = imgs.filter(i => i.alt === 'heading.png' && i.naturalWidth > 0).length;
  document.body.setAttribute('data-check',
    `imgs=${ok}/${imgs.length} cut=${cut} first=${first ? first.className : ''} axes=${axes} heading=${heading}`);
});
</script></body>"""


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("chromium not installed (Makefile APT_PKGS has it: make deps)")
    return exe


@pytest.mark.parametrize("layout", ["one", "square"])
def test_report_renders_in_chromium(tmp_path, layout):
    from orvs_validate import matrix
    from orvs_validate.align import Alignment
    from orvs_validate.analysis import analyse
    from orvs_validate.report import make_plots, write_html

    fl = matrix.flight(
        dict(bias_deg=1.0, gps="rtk", passes="alternating", duration_s=120.0, drift=True, seed=3,
             layout=layout)
    )  # fmt: skip
    a = analyse(fl["sensor"], fl["attitude"], fl["position"], fl["survey"],
                Alignment(method="shared clock", offset_s=0.0, drift_ppm=0.0))  # fmt: skip
    page = write_html(a, tmp_path, make_plots(a, tmp_path), {"log": "matrix flight"})
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", CHECK))
    exe = _chromium()
    args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1400,1000",
            "--virtual-time-budget=10000"]  # fmt: skip
    r = subprocess.run([*args, "--dump-dom", probe.as_uri()], capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    m = re.search(
        r'data-check="imgs=(\d+)/(\d+) cut=(\d+) first=([^"]*) axes=(\d+) heading=(\d+)"', r.stdout
    )
    assert m, r.stderr[-1000:]
    ok, n, cut, first = int(m[1]), int(m[2]), int(m[3]), m[4]
    axes, heading = int(m[5]), int(m[6])
    several = layout != "one"
    assert n >= 3 + several and ok == n  # the grid, the two enlarged plots (+ heading)
    assert cut == 0
    assert "verdict" in first  # the verdict is the page's first paragraph
    assert axes == 3  # roll, pitch, yaw: each validated, not told apart, or not observed
    assert heading == int(several)  # the heading plot only where passes saw several beacons
    html = page.read_text()
    assert ("beacon 4:" in html) == several  # a line per beacon in view
    assert ("<td>1 2 3 4</td>" in html) == several  # each pass's beacons in its table row
    shot = tmp_path / "report.png"
    subprocess.run([*args, f"--screenshot={shot}", page.as_uri()], capture_output=True,
                   timeout=120)  # fmt: skip
    assert shot.stat().st_size > 20_000
