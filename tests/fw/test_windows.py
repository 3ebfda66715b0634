"""orvs.windows: the .orvw format written in Python and read back; the reader's
errors name the byte."""

from __future__ import annotations

import numpy as np
import pytest

from orvs import windows
from orvs.errors import OrvsError


def test_round_trip(tmp_path, synth) -> None:
    fr = synth(4)
    fr[2].flags = windows.FLAG_OVERRUN
    p = tmp_path / "w.orvw"
    windows.write_windows(p, fr, plan=0)
    head, back = windows.read_windows(p)
    assert head.plan == 0 and head.version == 1
    assert len(back) == 4
    for a, b in zip(fr, back, strict=True):
        assert (a.t0_us, a.seq, a.flags, a.n) == (b.t0_us, b.seq, b.flags, b.n)
        np.testing.assert_array_equal(a.t_ns, b.t_ns)
        np.testing.assert_array_equal(a.value, b.value)
        np.testing.assert_array_equal(a.channel, b.channel)
    assert p.stat().st_size == 16 + sum(20 + 8 * f.n for f in fr)


def test_writer_refuses_what_the_firmware_would(synth) -> None:
    f = synth(1)[0]
    f.channel[0] = 0
    with pytest.raises(OrvsError, match="channel 0"):
        windows.encode_frame(f)
    big = windows.Frame(0, 1, np.zeros(1025), np.zeros(1025), np.ones(1025))
    with pytest.raises(OrvsError, match="at most 1024"):
        windows.encode_frame(big)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: b"XXXX" + d[4:], "byte 0: expected magic"),
        (lambda d: d[:4] + b"\x07\x00" + d[6:], "byte 4: expected version 1, got 7"),
        (lambda d: d[:-3], "truncated"),
        (lambda d: d[:16] + b"ORVX" + d[20:], "byte 16: expected frame marker"),
    ],
)
def test_reader_errors_name_the_byte(synth, mutate, message) -> None:
    data = windows.encode_header(1) + b"".join(windows.encode_frame(f) for f in synth(2))
    with pytest.raises(OrvsError, match=message):
        _, it = windows.iter_windows(mutate(data), "w.orvw")
        list(it)


def test_frame_to_core_and_back() -> None:
    """windows.Frame <-> orvs.dsp.Frame: the one conversion each way, field for field."""
    w = windows.Frame(12, 3, [0, 10638], [100, 65000], [1, 2], flags=1)
    c = w.to_core()
    assert (c.t0_us, c.seq, c.flags) == (12, 3, 1)
    assert c.channels.tolist() == [1, 2] and c.values.tolist() == [100, 65000]
    back = windows.Frame.from_core(c)
    assert back.t_ns.tolist() == [0, 10638] and back.value.tolist() == [100, 65000]
    assert back.channel.tolist() == [1, 2] and (back.t0_us, back.seq, back.flags) == (12, 3, 1)
