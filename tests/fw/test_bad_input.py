"""Bad input to orvs_host: malformed window streams and MAVLink. Counted, reported
(ORVS_STATUS and stderr with the byte offset), never a crash (this binary runs
under ASan/UBSan in the test build)."""

from __future__ import annotations

import struct

import numpy as np

from orvs import protocol, windows

S, C = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID
HDR = windows.HEADER_SIZE
FRAME = windows.FRAME_HEADER_SIZE


def test_wrong_magic_refused(run, synth) -> None:
    data = b"RIFF" + synth.stream(synth(3))[4:]
    r = run(data)
    assert r.rc == 2
    assert "byte 0: expected magic" in r.stderr
    assert r.of(protocol.MEASUREMENT) == [] and r.status.bad_frames == 1


def test_wrong_version_refused(run, synth) -> None:
    data = bytearray(synth.stream(synth(3)))
    data[4:6] = struct.pack("<H", 2)
    r = run(bytes(data))
    assert r.rc == 2 and "byte 4: expected version 1, got 2" in r.stderr
    assert r.of(protocol.MEASUREMENT) == []


def test_truncated_frame_counted_with_offset(run, synth) -> None:
    fr = synth(3)
    data = synth.stream(fr)
    r = run(data[:-100])
    assert r.rc == 0
    assert len(r.of(protocol.MEASUREMENT)) == 2
    off = HDR + 2 * (FRAME + 8 * fr[0].n)
    assert f"byte {off}: frame seq 2 truncated" in r.stderr
    assert r.status.bad_frames == 1 and r.status.frames == 2


def test_truncated_header(run) -> None:
    r = run(b"ORVW\x01\x00")
    assert "inside the 16-byte file header" in r.stderr and r.status.bad_frames == 1


def test_oversized_frame_skipped_and_stream_continues(run, synth) -> None:
    fr = synth(3)
    big = windows.Frame(0, 99, np.zeros(1100), np.zeros(1100), np.ones(1100), 0)
    data = (
        windows.encode_header(1)
        + windows.encode_frame(fr[0])
        + windows.encode_frame(big, check=False)
        + windows.encode_frame(fr[1])
    )
    r = run(data)
    off = HDR + FRAME + 8 * fr[0].n + 18
    assert f"byte {off}: frame seq 99: n = 1100 exceeds ORVS_MAX_SAMPLES (1024)" in r.stderr
    assert [m.seq for m in r.of(protocol.MEASUREMENT)] == [0, 1]
    assert r.status.bad_frames == 1


def test_channel_out_of_range_frame_dropped(run, synth) -> None:
    fr = synth(3)
    fr[1].channel[5] = 9
    r = run(windows.encode_header(1) + b"".join(windows.encode_frame(f, check=False) for f in fr))
    off = HDR + FRAME + 8 * fr[0].n + FRAME + 8 * 5 + 6
    assert f"byte {off}: frame seq 1 sample 5: channel 9, expected 1..8" in r.stderr
    assert len(r.of(protocol.MEASUREMENT)) == 2 and r.status.bad_frames == 1


def test_garbage_between_frames_resynchronises(run, synth) -> None:
    fr = synth(3)
    data = (
        windows.encode_header(1)
        + windows.encode_frame(fr[0])
        + b"\x00garbageORV"
        + windows.encode_frame(fr[1])
        + windows.encode_frame(fr[2])
    )
    r = run(data)
    assert f"byte {HDR + FRAME + 8 * fr[0].n}: expected frame marker" in r.stderr
    assert len(r.of(protocol.MEASUREMENT)) == 3 and r.status.bad_frames == 1


def test_random_bytes_never_crash(run) -> None:
    rng = np.random.default_rng(7)
    body = rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes()
    r = run(windows.encode_header(1) + body + b"ORVF" + body[:3000])
    assert r.rc == 0 and r.status.bad_frames >= 1


def test_malformed_and_foreign_mavlink_ignored_and_counted(run, synth, enc) -> None:
    good = enc.param_request_read_encode(S, C, b"ORVS_AVG", -1).pack(enc)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    apm = protocol.encoder(apm=True)
    foreign = apm.ahrs2_encode(0.1, 0.2, 0.3, 10.0, 0, 0).pack(apm)  # not in our dialect
    bad_flags = bytearray(good)
    bad_flags[2] = 0x80  # unknown incompatibility flag
    junk = b"\xfd\x10" + bytes(30)  # a 16-byte "packet" of zeros: bad CRC
    hb = enc.heartbeat_encode(6, 8, 0, 0, 4).pack(enc)  # a GCS heartbeat: fine, not for us
    data = junk + bytes(bad_crc) + foreign + bytes(bad_flags) + hb + good
    r = run(synth.stream(synth(3)), mavlink_in=data)
    # the good request after all that is answered
    pv = r.of(protocol.PARAM_VALUE)
    assert [protocol.param_id(m) for m in pv] == ["ORVS_AVG"]
    st = r.status
    assert st.bad_mavlink == 4  # junk, bad CRC, foreign id, bad flags
    assert st.frames == 3 and st.measurements == 3
