"""Sample windows: the .orvw stream the host port (orvs_host) reads.

One frame is the raw ADC samples one measurement is computed from, each at its
true time. The format (version 1, little-endian) is defined in
``orvs_fw/ports/host/src/window_reader.h`` and orvs_fw/README.md:

    file header (16 bytes): magic b"ORVW", u16 version = 1, u16 header_size = 16,
                            u8 plan (ORVS_PLAN_*, 255 = not stated), 7 reserved bytes
    frame (20 + 8 n bytes): b"ORVF", u64 t0_us, u32 seq, u16 flags, u16 n,
                            n records of (u32 t_ns, u16 value, u8 channel 1..8, u8 0)

Simulators write frames here (from ``orvs.dsp`` plans) to feed the host port.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from orvs import atomic
from orvs.errors import OrvsError

MAGIC = b"ORVW"
MARKER = b"ORVF"
VERSION = 1
HEADER_SIZE = 16
FRAME_HEADER_SIZE = 20
MAX_SAMPLES = 1024  # ORVS_MAX_SAMPLES in orvs_fw/core/include/orvs/frame.h
NUM_CHANNELS = 8
PLAN_UNSET = 0xFF
FLAG_OVERRUN = 1

RECORD_DTYPE = np.dtype([("t_ns", "<u4"), ("value", "<u2"), ("channel", "u1"), ("reserved", "u1")])
_HEADER = struct.Struct("<4sHHB7x")
_FRAME = struct.Struct("<4sQIHH")


@dataclass
class Frame:
    """One sample window. t0_us: frame start [us since boot]; t_ns: each sample's
    time after t0 [ns]; value: raw 16-bit ADC result; channel: ADC channel 1..8."""

    t0_us: int
    seq: int
    t_ns: np.ndarray
    value: np.ndarray
    channel: np.ndarray
    flags: int = 0

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.uint32)
        self.value = np.asarray(self.value, dtype=np.uint16)
        self.channel = np.asarray(self.channel, dtype=np.uint8)
        if not (self.t_ns.shape == self.value.shape == self.channel.shape):
            raise ValueError("t_ns, value and channel must have the same length")

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def from_core(cls, f: Any) -> Frame:
        """From an ``orvs.dsp.Frame`` (e.g. what ``Core.acquire`` returns)."""
        return cls(int(f.t0_us), int(f.seq), f.t_ns, f.values, f.channels, int(f.flags))

    def to_core(self) -> Any:
        """As an ``orvs.dsp.Frame``, for the core's functions (the inverse of
        :meth:`from_core`)."""
        from orvs import dsp

        return dsp.Frame(self.t0_us, self.seq, self.channel, self.value, self.t_ns, self.flags)


@dataclass
class WindowHeader:
    version: int = VERSION
    plan: int | None = None  # ORVS_PLAN_* the frames were acquired with
    extra: bytes = field(default=b"", repr=False)


def encode_header(plan: int | None = None) -> bytes:
    return _HEADER.pack(MAGIC, VERSION, HEADER_SIZE, PLAN_UNSET if plan is None else plan)


def encode_frame(f: Frame, *, check: bool = True) -> bytes:
    """Bytes of one frame. check=False lets tests write deliberately bad frames
    (n > MAX_SAMPLES, channels out of range)."""
    if check:
        if f.n > MAX_SAMPLES:
            raise OrvsError(f"frame seq {f.seq}: {f.n} samples, at most {MAX_SAMPLES}")
        bad = (f.channel < 1) | (f.channel > NUM_CHANNELS)
        if np.any(bad):
            raise OrvsError(f"frame seq {f.seq}: channel {int(f.channel[bad][0])}, expected 1..8")
    rec = np.zeros(f.n, dtype=RECORD_DTYPE)
    rec["t_ns"], rec["value"], rec["channel"] = f.t_ns, f.value, f.channel
    return _FRAME.pack(MARKER, f.t0_us, f.seq, f.flags, f.n & 0xFFFF) + rec.tobytes()


class WindowWriter:
    """Streams frames to a binary file object (a pipe to orvs_host, say), flushing
    after each frame so the reader sees whole frames promptly."""

    def __init__(self, fh: BinaryIO, plan: int | None = None) -> None:
        self._fh = fh
        fh.write(encode_header(plan))
        fh.flush()

    def write(self, f: Frame) -> None:
        self._fh.write(encode_frame(f))
        self._fh.flush()


def write_windows(path: str | Path, frames: Iterable[Frame], plan: int | None = None) -> None:
    """Write a whole .orvw file atomically (:mod:`orvs.atomic`)."""
    with atomic.replacing(path) as tmp, open(tmp, "wb") as fh:
        w = WindowWriter(fh, plan)
        for f in frames:
            w.write(f)


def iter_windows(data: bytes, name: str = "<bytes>") -> tuple[WindowHeader, Iterator[Frame]]:
    """Parse .orvw bytes. Errors raise OrvsError naming the byte offset."""
    if len(data) < HEADER_SIZE:
        raise OrvsError(
            f"{name}: byte {len(data)}: expected a {HEADER_SIZE}-byte header, file ends"
        )
    magic, version, hsize, plan = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise OrvsError(f"{name}: byte 0: expected magic {MAGIC!r}, got {magic!r}")
    if version != VERSION:
        raise OrvsError(f"{name}: byte 4: expected version {VERSION}, got {version}")
    if not HEADER_SIZE <= hsize <= 4096 or hsize > len(data):
        raise OrvsError(
            f"{name}: byte 6: expected header_size 16..4096 within the file, got {hsize}"
        )
    header = WindowHeader(version, None if plan == PLAN_UNSET else plan, data[HEADER_SIZE:hsize])

    def frames() -> Iterator[Frame]:
        off = hsize
        while off < len(data):
            if off + FRAME_HEADER_SIZE > len(data):
                raise OrvsError(f"{name}: byte {off}: frame header truncated")
            marker, t0, seq, flags, n = _FRAME.unpack_from(data, off)
            if marker != MARKER:
                raise OrvsError(
                    f"{name}: byte {off}: expected frame marker {MARKER!r}, got {marker!r}"
                )
            if n > MAX_SAMPLES:
                raise OrvsError(f"{name}: byte {off + 18}: expected n <= {MAX_SAMPLES}, got {n}")
            body = off + FRAME_HEADER_SIZE
            end = body + n * RECORD_DTYPE.itemsize
            if end > len(data):
                raise OrvsError(f"{name}: byte {off}: frame seq {seq} truncated ({n} samples)")
            rec = np.frombuffer(data, dtype=RECORD_DTYPE, count=n, offset=body)
            yield Frame(
                t0, seq, rec["t_ns"].copy(), rec["value"].copy(), rec["channel"].copy(), flags
            )
            off = end

    return header, frames()


def read_windows(path: str | Path) -> tuple[WindowHeader, list[Frame]]:
    """Read a whole .orvw file."""
    path = Path(path)
    header, frames = iter_windows(path.read_bytes(), str(path))
    return header, list(frames)
