"""`orvs fw monitor` with a beacon table: the view keeps each beacon id's last
measurement and shows one line per id (the one-beacon view shows its id, 0)."""

from __future__ import annotations

import math

from orvs import protocol
from orvs.fwtool import monitor


def _meas(enc, seq: int, beacon_id: int, ax_deg: float):  # type: ignore[no-untyped-def]
    return enc.orvs_measurement_encode(
        1000 + seq, seq, 0, [1.0, 1.0, 1.0, 1.0], 0.1, 0.2, math.radians(ax_deg), 0.01,
        30.0, 30.0, 1e-4, 1e-4, 979.19, 10.6, 200, 3, 3, 1, 1, 1, beacon_id=beacon_id,
    )  # fmt: skip


def test_view_keeps_every_beacon_and_renders_a_line_each() -> None:
    enc = protocol.encoder()
    v = monitor.View()
    for seq, (bid, ax) in enumerate([(7, 2.0), (9, -3.0), (7, 2.5), (9, -3.5)]):
        msg = protocol.parse(_meas(enc, seq, bid, ax).pack(enc))[0]
        monitor._handle(v, msg, None)
    snap = v.snapshot()
    assert snap["beacon_id"] == 9 and set(snap["beacons"]) == {"7", "9"}
    assert snap["beacons"]["7"]["angle_x_deg"] == pure(2.5)
    text = monitor.render(v, "/dev/pts/9")
    lines = [ln for ln in text.splitlines() if ln.startswith("beacon")]
    assert len(lines) == 2 and "+2.5000" in lines[0] and "-3.5000" in lines[1]


def test_one_beacon_view_names_its_id() -> None:
    enc = protocol.encoder()
    v = monitor.View()
    monitor._handle(v, protocol.parse(_meas(enc, 0, 0, 1.0).pack(enc))[0], None)
    assert "beacon     0" in monitor.render(v, "p")


def pure(deg: float) -> float:
    """The angle as it survives the float32 wire field, in degrees."""
    import numpy as np

    return math.degrees(float(np.float32(math.radians(deg))))
