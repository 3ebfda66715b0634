#!/usr/bin/env python3
"""Write the seed corpora for fuzz_window and fuzz_mavlink into
orvs_fw/tests/fuzz/corpus/<name>/ (committed; rerun after a format change).

fuzz_window seeds: a good stream, a thesis-plan stream, an extended header, a bad
magic, a wrong version, a truncated frame, an oversized frame, a bad channel, a
lost marker. fuzz_mavlink seeds: raw-mode packets (PARAM_*, ORVS_TABLE_*, a
foreign dialect's message, garbage) and script-mode programs (see fuzz_mavlink.c).
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO))

from orvs import protocol, windows  # noqa: E402

OUT = REPO / "orvs_fw" / "tests" / "fuzz" / "corpus"


def frame(seq: int, n: int = 16, ch: tuple[int, ...] = (1, 3, 2, 4)) -> windows.Frame:
    t = np.arange(n, dtype=np.uint32) * 10640
    v = (32768 + 8000 * np.sign(np.sin(2 * np.pi * 1000 * t * 1e-9))).astype(np.uint16)
    c = np.resize(np.array(ch, dtype=np.uint8), n)
    return windows.Frame(t0_us=1000 + 2000 * seq, seq=seq, t_ns=t, value=v, channel=c)


def window_seeds() -> dict[str, bytes]:
    good = windows.encode_header(1) + b"".join(windows.encode_frame(frame(i)) for i in range(3))
    hdr_ext = struct.pack("<4sHHB7x", b"ORVW", 1, 24, 1) + bytes(8) + windows.encode_frame(frame(0))
    big = windows.encode_frame(frame(1, n=4), check=False)
    big = big[:18] + struct.pack("<H", 2000) + big[20:]
    badch = windows.Frame(0, 5, np.zeros(4), np.zeros(4), np.array([1, 9, 0, 2]))
    seeds = {
        "good": bytes([255]) + good,
        "good_small_reads": bytes([3]) + good,
        "thesis": bytes([64])
        + windows.encode_header(0)
        + windows.encode_frame(frame(0, 40, (1, 2)))
        + windows.encode_frame(frame(1, 40, (3, 4))),
        "header_ext": bytes([255]) + hdr_ext,
        "bad_magic": bytes([255]) + b"ORVX" + good[4:],
        "bad_version": bytes([255]) + good[:4] + b"\x02\x00" + good[6:],
        "truncated": bytes([255]) + good[:-5],
        "oversized": bytes([255]) + windows.encode_header(1) + big + windows.encode_frame(frame(2)),
        "bad_channel": bytes([255])
        + windows.encode_header(1)
        + windows.encode_frame(badch, check=False)
        + windows.encode_frame(frame(6)),
        "lost_marker": bytes([255])
        + windows.encode_header(1)
        + b"xxORV"
        + windows.encode_frame(frame(7)),
    }
    return seeds


def table_bytes(n: int = 5, fov: float = 0.35, table_id: int = 7) -> bytes:
    """A small table in the caltable.h format (for seeds only)."""
    xm = np.linspace(-1, 1, n, dtype=np.float32)
    nodes = np.zeros((n, n, 2), dtype="<f4")
    nodes[..., 0] = xm[None, :] * 0.3
    nodes[..., 1] = xm[:, None] * 0.3
    head = struct.pack(
        "<4sHHHHfffffIIII", b"ORVC", 1, 48, n, n, -1, 1, -1, 1, fov, table_id, 0, 0, 0
    )
    body = head + nodes.tobytes()
    import zlib

    return body + struct.pack("<I", zlib.crc32(body))


def mavlink_seeds() -> dict[str, bytes]:
    enc = protocol.encoder()
    s, c = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID

    def pk(m: object) -> bytes:
        return m.pack(enc)  # type: ignore[attr-defined]

    tab = table_bytes()
    crc = struct.unpack("<I", tab[-4:])[0]
    upload = pk(enc.orvs_table_begin_encode(s, c, len(tab), crc, 7))
    for off in range(0, len(tab), 200):
        chunk = tab[off : off + 200]
        upload += pk(enc.orvs_table_data_encode(s, c, off, len(chunk), chunk.ljust(200, b"\0")))
    apm = protocol.encoder(apm=True)
    foreign = apm.ahrs2_encode(0.1, 0.2, 0.3, 10.0, 0, 0).pack(apm)
    raw = {
        "params": pk(enc.param_request_list_encode(s, c))
        + pk(enc.param_set_encode(s, c, b"ORVS_ESTIMATOR", 1.0, 9))
        + pk(enc.param_set_encode(s, c, b"ORVS_AVG", 500.0, 9))
        + pk(enc.param_request_read_encode(s, c, b"ORVS_PLAN", -1)),
        "upload": upload + pk(enc.orvs_table_read_encode(s, c, 0, 200)),
        "foreign": foreign + pk(enc.heartbeat_encode(6, 8, 0, 0, 4)) + b"\xfd\x09garbage",
    }
    seeds = {f"raw_{k}": bytes([0]) + v for k, v in raw.items()}
    # mode bit 1: the input is also the stored table at boot (good, and one that does not fit)
    seeds["stored_table"] = bytes([2]) + table_bytes(fov=0.2)
    seeds["stored_table_wide"] = bytes([2]) + table_bytes(fov=0.35)
    # script mode: op, split, target flag (1 = ours), then the op's arguments
    head = struct.pack("<ffff f III", -1, 1, -1, 1, 0.35, 9, 0, 0)  # 36 header bytes 12..47
    nodes = np.zeros((4, 4, 2), dtype="<f4").tobytes()
    begin = bytes([3, 0, 1, 4, 4]) + head + nodes + bytes([1, 1]) + struct.pack("<I", 9)
    data = bytes([4, 7, 1, 99, 255])
    read = bytes([6, 0, 1, 0, 0, 200])
    seeds["script_upload"] = bytes([1]) + begin + data + read
    seeds["script_params"] = (
        bytes([1])
        + bytes([0, 0, 1, 3])
        + struct.pack("<f", 4.0)
        + bytes([0, 5, 1, 0])
        + struct.pack("<f", float("nan"))
        + bytes([2, 0, 1, 1, 0, 1, 2])
    )
    return seeds


def main() -> int:
    for name, seeds in (("fuzz_window", window_seeds()), ("fuzz_mavlink", mavlink_seeds())):
        d = OUT / name
        d.mkdir(parents=True, exist_ok=True)
        for k, v in seeds.items():
            (d / f"seed_{k}").write_bytes(v)
        print(f"{d}: {len(seeds)} seeds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
