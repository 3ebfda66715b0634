"""Readers on damaged input: one summary line, never a flood; truncated,
random and headers-only files named for what they are."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from orvs.errors import OrvsError
from orvs.readers import read_log


def _corrupt(src: bytes, seed: int, n: int, size: int) -> bytes:
    rng = np.random.default_rng(seed)
    b = bytearray(src)
    for _ in range(n):
        i = int(rng.integers(1000, len(b) - 2000))
        b[i : i + size] = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
    return bytes(b)


def test_corrupt_dataflash_gives_one_line_not_a_flood(tmp_path, logs_dir, capfd):
    """pymavlink's indexer prints a line per bad byte to the process's fd 2;
    the reader catches it at the fd level and notes count and byte ranges."""
    p = tmp_path / "corrupt.bin"
    p.write_bytes(_corrupt((logs_dir / "log171.bin").read_bytes(), 0, 40, 500))
    log = read_log(p, progress=False)
    out, err = capfd.readouterr()
    assert "bad header" not in out + err and len((out + err).splitlines()) < 3
    line = [n for n in log.notes if "corrupt stretches" in n]
    assert len(line) == 1 and "bytes " in line[0]
    assert log.attitude and log.position


def test_random_bytes_named_tlog_are_not_a_tlog(tmp_path):
    p = tmp_path / "random.tlog"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 200_000, dtype=np.uint8).tobytes())
    with pytest.raises(OrvsError, match=r"random\.tlog: not a tlog"):
        read_log(p, progress=False)


def test_headers_only_dataflash_has_no_data_records(tmp_path, logs_dir):
    from pymavlink import DFReader

    src = logs_dir / "log171.bin"
    df = DFReader.DFReader_binary(str(src), zero_time_base=False)
    while True:
        off = df.offset
        m = df.recv_msg()
        if m is None or m.get_type() not in ("FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG"):
            break
    p = tmp_path / "headers.bin"
    p.write_bytes(src.read_bytes()[:off])
    with pytest.raises(OrvsError, match=r"headers\.bin: no data records"):
        read_log(p, progress=False)


@pytest.mark.parametrize("name", ["log171.bin", "vtol.tlog", "sample_log_small.ulg"])
def test_truncated_file_is_named_truncated(tmp_path, logs_dir, name):
    src = (logs_dir / name).read_bytes()
    p = tmp_path / name
    p.write_bytes(src[: len(src) // 2 + 7])  # ends mid-record
    log = read_log(p, progress=False)
    assert any("truncated" in n for n in log.notes), log.notes


def test_survey_numbers_finite_and_in_range(tmp_path):
    from orvs.survey import load_survey

    base = (
        "[beacon]\nlat_deg = 40.0\nlon_deg = -105.0\nheight_m = {h}\n[passes]\nfov_half_deg = {f}\n"
    )
    for h, f, key in (("nan", "12.0", "beacon.height_m"), ("1600.0", "-3.0", "passes.fov_half_deg"),
                      ("1600.0", "90.0", "passes.fov_half_deg"), ("inf", "12.0", "beacon.height_m")):  # fmt: skip
        p = tmp_path / "s.toml"
        p.write_text(base.format(h=h, f=f))
        with pytest.raises(OrvsError, match=rf"s\.toml: {key} = .*expected a finite number in"):
            load_survey(p)
    p.write_text(base.format(h="1600.0", f="12.0") + "[mounting]\nlever_arm_m = [0.0, nan, 0.0]\n")
    with pytest.raises(OrvsError, match=r"mounting\.lever_arm_m"):
        load_survey(p)


def _matrix_flight():
    from orvs_validate import matrix

    return matrix.flight(
        dict(bias_deg=0.3, gps="rtk", passes="alternating", duration_s=120.0, drift=False, seed=2)
    )


def _analyse(fl, survey=None):
    from orvs_validate.align import Alignment
    from orvs_validate.analysis import analyse

    return analyse(fl["sensor"], fl["attitude"], fl["position"], survey or fl["survey"],
                   Alignment(method="shared clock", offset_s=0.0, drift_ppm=0.0))  # fmt: skip


def test_gps_glitch_is_rejected_and_noted_with_its_pass():
    """A corrupt fix 2,500 km off inside a pass: rejected, counted, the pass
    named; the predictions around it stay (without the check they vanish or
    the bound explodes)."""
    fl = _matrix_flight()
    clean = _analyse(fl)
    p0 = clean.passes[1]
    pos = fl["position"]
    k = int(np.searchsorted(pos.t, 0.5 * (p0.t0 + p0.t1) + 0.1))
    pos.lat = pos.lat.copy()
    pos.lat[k] += 22.7  # ~2,500 km north
    pos.lon = pos.lon.copy()
    pos.lon[k + 3] = np.nan
    a = _analyse(fl)
    note = [n for n in a.notes if "GPS fixes rejected" in n]
    assert len(note) == 1 and note[0].startswith("2 GPS fixes") and "passes touched: 1" in note[0]
    assert len(a.samples.t) == len(clean.samples.t)
    assert a.verdict.attitude_error_bound_deg == pytest.approx(
        clean.verdict.attitude_error_bound_deg, abs=0.02
    )


def test_beacon_far_from_the_flight_names_the_survey_keys():
    import dataclasses

    fl = _matrix_flight()
    far = dataclasses.replace(fl["survey"], beacon_lat_deg=fl["survey"].beacon_lat_deg + 1.0)
    with pytest.raises(
        OrvsError, match=r"beacon is 11[01]\.\d km from the flight.*check beacon\.lat_deg/lon_deg"
    ):
        _analyse(fl, far)


def test_tlog_zero_fix_is_dropped_and_counted(tmp_path):
    """A GPS_RAW_INT with a 3-D fix at 0,0 (a corrupt record): dropped, one note."""
    import struct

    from orvs import protocol
    from orvs.cli import main

    d = tmp_path / "f"
    assert main(["sim", "flight", "--out", str(d), "--sensor", "analytic", "--duration", "30",
                 "--gps", "rtk", "--no-progress"]) == 0  # fmt: skip
    conn = protocol.connection(str(d / "flight.tlog"), apm=True)
    enc = protocol.mavlink().MAVLink(None, srcSystem=1, srcComponent=1)
    out = tmp_path / "zero.tlog"
    n_gps = 0
    with open(out, "wb") as f:
        for m in protocol.messages(conn):
            buf = m.get_msgbuf()
            if m.get_type() == "GPS_RAW_INT":
                n_gps += 1
                if n_gps in (40, 41, 42):
                    m.lat, m.lon = 0, 0
                    buf = m.pack(enc)
            f.write(struct.pack(">Q", int(m._timestamp * 1e6)) + bytes(buf))
    log = read_log(out, progress=False, raw=False)
    assert any("3 GPS_RAW_INT 3-D fixes at lat/lon 0,0 dropped" in n for n in log.notes)
    assert len(log.position["GPS_RAW_INT"].t) == n_gps - 3


def test_bytes_that_break_pymavlinks_index_are_not_a_tlog(tmp_path: Path) -> None:
    """Random bytes whose look-alike frames make pymavlink's mmap index raise as it
    opens the file (seed 36: an AttributeError inside pymavlink) are named as
    not a tlog, like any other random file (the campaign test's bad flight drew
    such bytes about one run in three)."""
    import random

    from orvs.readers.tlog import read_tlog

    r = random.Random(36)
    p = tmp_path / "noise.tlog"
    p.write_bytes(bytes(r.getrandbits(8) for _ in range(30000)))
    with pytest.raises(OrvsError, match=r"noise\.tlog: not a tlog: pymavlink cannot index"):
        read_tlog(p, progress=False)
