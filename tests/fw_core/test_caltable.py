"""Calibration tables written by Python (orvs.caltable), loaded and looked up by
the C core, against a numpy bilinear oracle; refusals with the right code and
messages naming the byte; atomic save/load."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest

from orvs.caltable import CalTable
from orvs.errors import OrvsError


def make_table(nx=25, ny=25, lo=-1.0, hi=1.0, invalid=()) -> CalTable:
    xs, ys = np.linspace(lo, hi, nx), np.linspace(lo, hi, ny)
    X, Y = np.meshgrid(xs, ys)  # (ny, nx)
    nodes = np.stack([np.arctan(0.268 * X) + 0.01 * Y**2, np.arctan(0.268 * Y) - 0.02 * X], -1)
    nodes = nodes.astype(np.float32)
    for i, j in invalid:
        nodes[j, i] = np.nan
    return CalTable(nx, ny, lo, hi, lo, hi, math.radians(15.0), 77, 5, nodes)


def bilinear_oracle(t: CalTable, xm, ym):
    u = (xm - t.xm_min) / (t.xm_max - t.xm_min) * (t.nx - 1)
    v = (ym - t.ym_min) / (t.ym_max - t.ym_min) * (t.ny - 1)
    i = np.clip(np.floor(u).astype(int), 0, t.nx - 2)
    j = np.clip(np.floor(v).astype(int), 0, t.ny - 2)
    fx, fy = u - i, v - j
    n = t.nodes.astype(np.float64)
    w = [((1 - fx) * (1 - fy), 0, 0), (fx * (1 - fy), 1, 0), ((1 - fx) * fy, 0, 1), (fx * fy, 1, 1)]
    out = np.zeros((*np.shape(xm), 2))
    bad = (u < 0) | (u > t.nx - 1) | (v < 0) | (v > t.ny - 1)
    for wk, di, dj in w:
        node = n[np.clip(j + dj, 0, t.ny - 1), np.clip(i + di, 0, t.nx - 1)]
        bad |= (wk > 0) & np.isnan(node).any(-1)
        out += wk[..., None] * np.nan_to_num(node)
    out[bad] = np.nan
    return out[..., 0], out[..., 1]


def test_python_table_loads_and_looks_up_in_c(dsp):
    t = make_table(invalid=[(24, 24), (0, 3)])
    data = t.to_bytes()
    assert len(data) == 48 + 8 * 25 * 25 + 4
    assert dsp.caltable_check(data, dsp.CoreConfig.default()) == dsp.CalError.OK
    assert dsp.crc32(data[:-4]) == zlib.crc32(data[:-4])
    rng = np.random.default_rng(3)
    xm = np.concatenate([rng.uniform(-1.05, 1.05, 3000), [1.0, -1.0, 1.0, 0.0]])
    ym = np.concatenate([rng.uniform(-1.05, 1.05, 3000), [-1.0, 1.0, 1.0, 1.0]])
    xm, ym = xm.astype(np.float32).astype(np.float64), ym.astype(np.float32).astype(np.float64)
    ax, ay = t.lookup(xm, ym)
    ox, oy = bilinear_oracle(t, xm, ym)
    np.testing.assert_array_equal(np.isnan(ax), np.isnan(ox))
    ok = ~np.isnan(ox)
    assert ok.sum() > 2500
    np.testing.assert_allclose(ax[ok], ox[ok], atol=2e-6)
    np.testing.assert_allclose(ay[ok], oy[ok], atol=2e-6)
    # the far corner (the listing's i = 24 edge) is reachable and exact at a valid node
    ax1, _ = t.lookup(1.0, -1.0)
    assert ax1[0] == pytest.approx(float(t.nodes[0, 24, 0]), abs=1e-7)


def test_round_trip_file(tmp_path):
    t = make_table(nx=9, ny=7, lo=-0.8, hi=0.8, invalid=[(2, 3)])
    p = tmp_path / "cal.orvc"
    t.save(p)
    assert not [q for q in tmp_path.iterdir() if q.name != "cal.orvc"]  # no temp left
    u = CalTable.load(p)
    assert (u.nx, u.ny, u.table_id, u.sensor_id) == (9, 7, 77, 5)
    assert u.xm_min == pytest.approx(-0.8) and u.ym_max == pytest.approx(0.8)
    np.testing.assert_array_equal(np.isnan(u.nodes), np.isnan(t.nodes))
    np.testing.assert_array_equal(np.nan_to_num(u.nodes), np.nan_to_num(t.nodes))
    assert u.to_bytes() == t.to_bytes()


def corrupt(data: bytes, off: int, new: bytes, fix_crc: bool = True) -> bytes:
    b = bytearray(data)
    b[off : off + len(new)] = new
    if fix_crc:
        n = len(b) - 4
        b[n:] = struct.pack("<I", zlib.crc32(bytes(b[:n])))
    return bytes(b)


@pytest.mark.parametrize(
    ("off", "new", "fix", "code", "msg"),
    [
        (0, b"XRVC", True, "MAGIC", "byte 0: magic"),
        (4, struct.pack("<H", 2), True, "VERSION", "byte 4: version"),
        (6, struct.pack("<H", 40), True, "VERSION", "byte 6: header_size"),
        (8, struct.pack("<H", 1), True, "GRID", "byte 8: nx"),
        (10, struct.pack("<H", 200), True, "GRID", "byte 10: ny"),
        (16, struct.pack("<f", -1.0), True, "GRID", "byte 12: xm_min/xm_max"),
        (20, struct.pack("<f", float("nan")), True, "GRID", "byte 20: ym_min/ym_max"),
        (28, struct.pack("<f", 15.0), True, "FOV", "byte 28: fov_half_rad"),  # degrees
        (48 + 8 * 40, struct.pack("<f", float("inf")), True, "NODE", f"byte {48 + 8 * 40}: node"),
        (48 + 8 * 40, b"\x01", False, "CRC", f"byte {48 + 8 * 625}: CRC-32"),
        (36, b"\x07", False, "CRC", "byte 5048: CRC-32"),
    ],
)
def test_corrupt_tables_refused(dsp, off, new, fix, code, msg):
    data = corrupt(make_table().to_bytes(), off, new, fix)
    assert dsp.caltable_check(data, dsp.CoreConfig.default()) == dsp.CalError[code]
    with pytest.raises(OrvsError, match=f"t.bin: {msg}"):
        CalTable.from_bytes(data, source="t.bin")
    core = dsp.Core(table=data)
    assert core.table_error == dsp.CalError[code]


def test_truncated_and_unfit(dsp):
    data = make_table().to_bytes()
    assert dsp.caltable_check(data[:-1]) == dsp.CalError.SIZE
    assert dsp.caltable_check(data[:30]) == dsp.CalError.SIZE
    assert dsp.caltable_check(b"") == dsp.CalError.SIZE
    with pytest.raises(OrvsError, match="needs 5052"):
        CalTable.from_bytes(data[:-1], source="t.bin")
    with pytest.raises(OrvsError, match="expected at least 52"):
        CalTable.from_bytes(b"ORVC", source="t.bin")
    assert dsp.caltable_check(data + b"\xff" * 64) == dsp.CalError.OK  # a flash sector
    # a table for a 30 deg sensor does not fit this one (15 deg); without a config it loads
    wide = make_table()
    wide.fov_half_rad = math.radians(30.0)
    assert dsp.caltable_check(wide.to_bytes(), dsp.CoreConfig.default()) == dsp.CalError.FOV
    assert dsp.caltable_check(wide.to_bytes()) == dsp.CalError.OK
    narrow = make_table()
    narrow.fov_half_rad = math.radians(12.0)  # the housing's FOV: fits
    assert dsp.caltable_check(narrow.to_bytes(), dsp.CoreConfig.default()) == dsp.CalError.OK


def test_writer_refuses_bad_tables():
    t = make_table(nx=5, ny=5)
    with pytest.raises(OrvsError, match="nodes shape"):
        CalTable(5, 6, -1, 1, -1, 1, 0.26, nodes=t.nodes).to_bytes()
    bad = t.nodes.copy()
    bad[1, 1, 0] = np.inf
    with pytest.raises(OrvsError, match=r"node \(i=1, j=1\)"):
        CalTable(5, 5, -1, 1, -1, 1, 0.26, nodes=bad).to_bytes()
    with pytest.raises(OrvsError, match="xm_min"):
        CalTable(5, 5, 1, -1, -1, 1, 0.26, nodes=t.nodes).to_bytes()
    with pytest.raises(OrvsError, match="missing"):
        CalTable(5, 5, -1, 1, -1, 1, 0.26)
    with pytest.raises(OrvsError, match="cannot read"):
        CalTable.load("/nonexistent/cal.orvc")


def test_core_uses_the_table(dsp, make_scene):
    t = make_table(lo=-0.9, hi=0.9)
    core = dsp.Core(table=t.to_bytes())
    assert core.table_error == 0
    _, m = core.acquire(make_scene((3000.0, 1000.0, 1500.0, 2500.0)), 0)
    assert m.status == 0 and m.valid
    ax, ay = t.lookup(m.xm, m.ym)
    assert (m.angle_x, m.angle_y) == (
        pytest.approx(ax[0], abs=1e-7),
        pytest.approx(ay[0], abs=1e-7),
    )
    # outside the table's grid: OUT_OF_RANGE, nominal angles
    _, m = core.acquire(make_scene((3000.0, 50.0, 1500.0, 2500.0)), core.frame_end_ns)
    assert m.status & dsp.Status.OUT_OF_RANGE and not m.valid
    assert m.angle_x == pytest.approx(dsp.nominal_angle(core.config, m.xm), abs=1e-6)
    # a corrupt table: uncalibrated and says so
    bad = corrupt(t.to_bytes(), 100, b"\x00", fix_crc=False)
    core = dsp.Core(table=bad)
    _, m = core.acquire(make_scene((3000.0, 1000.0, 1500.0, 2500.0)), 0)
    assert core.table_error == dsp.CalError.CRC
    assert m.status == dsp.Status.UNCALIBRATED | dsp.Status.TABLE_CORRUPT
    assert m.valid  # less accurate, not wrong
