"""orvs_host on a pty, as the virtual sensor uses it: messages flushed as they are
made, input and output on one link, clean exit on EOF and SIGTERM, no deadlock
when nobody reads."""

from __future__ import annotations

import signal
import subprocess
import time

from orvs import protocol, windows

S, C = protocol.SENSOR_SYSID, protocol.SENSOR_COMPID


def test_measurements_arrive_per_frame(pty_host, synth) -> None:
    h = pty_host()
    for f in synth(5):
        h.feed_windows(windows.encode_frame(f))
        m = h.wait_for(protocol.MEASUREMENT, seq=f.seq)  # before the next frame is sent
        assert m.time_usec >= f.t0_us
    rc, err = h.close()  # EOF on the windows: clean exit
    assert rc == 0, err


def test_sigterm_exits_cleanly_and_removes_the_link(host_bin, tmp_path) -> None:
    link = tmp_path / "sensor.tty"
    p = subprocess.Popen(
        [str(host_bin), "--pty-link", str(link), "--windows", "-"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert p.stdout is not None
    assert p.stdout.readline().startswith(b"PTY /dev/pts/")
    assert link.is_symlink()
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=10) == 0
    assert not link.exists()
    assert p.stdin is not None
    p.stdin.close()


def test_no_reader_does_not_block_the_windows(host_bin, synth) -> None:
    """Nobody opens the pty: once its buffer is full, whole packets are dropped and
    the windows keep being processed to the end."""
    data = synth.stream(synth(3000), plan=None)
    t = time.monotonic()
    r = subprocess.run(
        [str(host_bin), "--pty", "--windows", "-"], input=data, capture_output=True, timeout=60
    )
    assert r.returncode == 0
    assert "dropping messages" in r.stderr.decode()
    assert "3000 frames, 3000 measurements" in r.stderr.decode()
    assert time.monotonic() - t < 30


def test_table_readback_over_the_pty_after_foreign_noise(pty_host, enc) -> None:
    h = pty_host()
    h.send_raw(b"\xfe\x05garbage\xfd\x01")  # v1 start byte, junk, a truncated v2 packet
    h.send_raw(bytes(20))  # completes the truncated packet as garbage
    h.send(enc.orvs_table_read_encode(S, C, 0, 50))
    d = h.wait_for(protocol.TABLE_DATA)
    assert d.len == 0
    rc, err = h.close()
    assert rc == 0, err


def test_recorded_input_then_the_pty(pty_host, enc, tmp_path) -> None:
    """--mavlink-in FILE is applied at start; the pty stays the live input."""
    rec = tmp_path / "setup.mavlink"
    rec.write_bytes(enc.param_set_encode(S, C, b"ORVS_RAW_EN", 1.0, 9).pack(enc))
    h = pty_host(["--mavlink-in", str(rec)])
    m = h.wait_for(protocol.PARAM_VALUE)  # the recorded PARAM_SET's answer, on the pty
    assert protocol.param_id(m) == "ORVS_RAW_EN" and m.param_value == 1.0
    h.send(enc.param_request_read_encode(S, C, b"ORVS_RAW_EN", -1))
    assert h.wait_for(protocol.PARAM_VALUE).param_value == 1.0
    rc, err = h.close()
    assert rc == 0, err
