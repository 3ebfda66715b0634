"""The calibration table file: inverse map (Xm, Ym) -> (angle_x, angle_y).

The binary format (version 1, little-endian, CRC-32) is documented in
``orvs_fw/core/include/orvs/caltable.h``; this module writes and reads it for
the tools (orvs_cal writes, the firmware and orvs.dsp read). The lookup itself
is the firmware's: ``CalTable.lookup`` calls the C core through ``orvs.dsp``.

Nodes are float32 radians, shape (ny, nx, 2): node (i, j) = nodes[j, i] at
Xm = xm_min + i (xm_max - xm_min)/(nx - 1), Ym likewise; NaN marks a node outside
the calibrated region (written as the invalid sentinel ORVS_CAL_INVALID_RAD).
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orvs import atomic
from orvs.errors import OrvsError

MAGIC = b"ORVC"
VERSION = 1
HEADER_SIZE = 48
MAX_N = 129
INVALID_RAD = 4.0  # |angle| >= this: node outside the calibrated region
_BOUND = 2.0  # ratio grid bounds within +/- 2 (caltable.c CAL_BOUND)
_MIN_SPAN = 1e-4
_HDR = struct.Struct("<4sHHHHfffffIIII")  # 48 bytes


def _f32(x: float) -> float:
    return float(np.float32(x))


@dataclass
class CalTable:
    """One table. Bounds are ratios; fov_half_rad is the half FOV it was made for."""

    nx: int
    ny: int
    xm_min: float
    xm_max: float
    ym_min: float
    ym_max: float
    fov_half_rad: float
    table_id: int = 0
    sensor_id: int = 0
    nodes: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if self.nodes is None:
            raise OrvsError("calibration table: nodes missing (array of shape (ny, nx, 2))")
        self.nodes = np.asarray(self.nodes, dtype=np.float32)

    def _validate(self, where: str) -> None:
        if not (2 <= self.nx <= MAX_N and 2 <= self.ny <= MAX_N):
            raise OrvsError(
                f"{where}: grid {self.nx} x {self.ny}: expected 2..{MAX_N} nodes per axis"
            )
        if self.nodes.shape != (self.ny, self.nx, 2):
            raise OrvsError(
                f"{where}: nodes shape {self.nodes.shape}, expected ({self.ny}, {self.nx}, 2)"
            )
        for name, lo, hi in (("xm", self.xm_min, self.xm_max), ("ym", self.ym_min, self.ym_max)):
            lo32, hi32 = _f32(lo), _f32(hi)
            if not (np.isfinite(lo32) and np.isfinite(hi32) and -_BOUND <= lo32 and hi32 <= _BOUND
                    and hi32 - lo32 >= _MIN_SPAN):  # fmt: skip
                raise OrvsError(
                    f"{where}: {name}_min {lo!r}, {name}_max {hi!r}: expected finite, "
                    f"within +/-{_BOUND}, max - min >= {_MIN_SPAN}"
                )
        if not (np.isfinite(self.fov_half_rad) and 0.0 < self.fov_half_rad < 1.5):
            raise OrvsError(
                f"{where}: fov_half_rad {self.fov_half_rad!r}: expected 0 < fov < 1.5 rad"
            )
        if not (0 <= self.table_id < 2**32 and 0 <= self.sensor_id < 2**32):
            raise OrvsError(f"{where}: table_id / sensor_id must fit uint32")
        if np.isinf(self.nodes).any():
            j, i, c = np.argwhere(np.isinf(self.nodes))[0]
            raise OrvsError(
                f"{where}: node (i={i}, j={j}) component {c} is infinite (NaN marks invalid)"
            )

    def to_bytes(self) -> bytes:
        """The table in the firmware's format (header, nodes, CRC-32)."""
        self._validate("calibration table")
        nodes = self.nodes.copy()
        invalid = np.isnan(nodes).any(axis=2)
        nodes[invalid] = INVALID_RAD
        head = _HDR.pack(
            MAGIC, VERSION, HEADER_SIZE, self.nx, self.ny,
            self.xm_min, self.xm_max, self.ym_min, self.ym_max, self.fov_half_rad,
            self.table_id, self.sensor_id, 0, 0,
        )  # fmt: skip
        body = head + nodes.astype("<f4").tobytes()
        return body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)

    @classmethod
    def from_bytes(cls, data: bytes, source: str = "<bytes>") -> CalTable:
        """Parse and verify; OrvsError names the byte offset and field at fault.
        Longer data (a flash sector) is accepted, as the firmware does."""
        n = len(data)
        if n < HEADER_SIZE + 4:
            raise OrvsError(
                f"{source}: {n} bytes: expected at least {HEADER_SIZE + 4} (header + CRC)"
            )
        magic, ver, hsize, nx, ny, x0, x1, y0, y1, fov, tid, sid, _flags, _res = _HDR.unpack_from(
            data
        )
        if magic != MAGIC:
            raise OrvsError(f"{source}: byte 0: magic: expected {MAGIC!r}, got {magic!r}")
        if ver != VERSION:
            raise OrvsError(f"{source}: byte 4: version: expected {VERSION}, got {ver}")
        if hsize != HEADER_SIZE:
            raise OrvsError(f"{source}: byte 6: header_size: expected {HEADER_SIZE}, got {hsize}")
        if not 2 <= nx <= MAX_N:
            raise OrvsError(f"{source}: byte 8: nx: expected 2..{MAX_N}, got {nx}")
        if not 2 <= ny <= MAX_N:
            raise OrvsError(f"{source}: byte 10: ny: expected 2..{MAX_N}, got {ny}")
        total = HEADER_SIZE + 8 * nx * ny + 4
        if n < total:
            raise OrvsError(f"{source}: {n} bytes: a {nx} x {ny} table needs {total}")
        (crc,) = struct.unpack_from("<I", data, total - 4)
        calc = zlib.crc32(data[: total - 4]) & 0xFFFFFFFF
        if crc != calc:
            raise OrvsError(
                f"{source}: byte {total - 4}: CRC-32: stored 0x{crc:08X}, computed 0x{calc:08X}"
            )
        for off, name, lo, hi in ((12, "xm", x0, x1), (20, "ym", y0, y1)):
            if not (np.isfinite(lo) and np.isfinite(hi) and -_BOUND <= lo and hi <= _BOUND
                    and hi - lo >= _MIN_SPAN):  # fmt: skip
                raise OrvsError(
                    f"{source}: byte {off}: {name}_min/{name}_max: expected finite, increasing, "
                    f"within +/-{_BOUND}, got {lo!r}, {hi!r}"
                )
        if not (np.isfinite(fov) and 0.0 < fov < 1.5):
            raise OrvsError(f"{source}: byte 28: fov_half_rad: expected 0..1.5 rad, got {fov!r}")
        raw = np.frombuffer(data, dtype="<f4", count=2 * nx * ny, offset=HEADER_SIZE)
        bad = ~np.isfinite(raw)
        if bad.any():
            k = int(np.argmax(bad))
            raise OrvsError(
                f"{source}: byte {HEADER_SIZE + 4 * k}: node (i={(k // 2) % nx}, j={k // 2 // nx}): "
                f"expected a finite angle, got {raw[k]!r}"
            )
        nodes = raw.astype(np.float32).reshape(ny, nx, 2).copy()
        invalid = (np.abs(nodes) >= INVALID_RAD).any(axis=2)
        nodes[invalid] = np.nan
        return cls(nx, ny, x0, x1, y0, y1, fov, tid, sid, nodes)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically and flushed to the disk (:mod:`orvs.atomic`): a power cut
        leaves the old table or the new one."""
        atomic.write_bytes(Path(path), self.to_bytes(), fsync=True)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CalTable:
        try:
            data = Path(path).read_bytes()
        except OSError as exc:
            raise OrvsError(f"{path}: cannot read calibration table: {exc.strerror}") from exc
        return cls.from_bytes(data, source=str(path))

    def lookup(
        self, xm: np.ndarray | float, ym: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Angles [rad] at (Xm, Ym) by the firmware's own bilinear lookup (C core);
        NaN where outside the calibrated region."""
        from orvs import dsp

        ax, ay, st = dsp.caltable_lookup(self.to_bytes(), xm, ym)
        out = st != 0
        ax64, ay64 = ax.astype(np.float64), ay.astype(np.float64)
        ax64[out] = np.nan
        ay64[out] = np.nan
        return ax64, ay64

    def node_coords(self) -> tuple[np.ndarray, np.ndarray]:
        """(Xm of each column i, Ym of each row j) of the grid, float64."""
        return (
            np.linspace(self.xm_min, self.xm_max, self.nx),
            np.linspace(self.ym_min, self.ym_max, self.ny),
        )
