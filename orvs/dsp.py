"""Python binding of the firmware's C measurement core (``orvs_fw/core``).

Python runs the exact firmware arithmetic through this module; it is the one
implementation of demodulation, stage selection, ratio, calibration lookup and
status (the C core), not a copy. The compiled module ``orvs/_orvs_core*.so`` is
built by ``make binding`` (``python -m orvs.dsp_build``) or at ``pip install`` and imported lazily on
first use, so importing ``orvs.dsp`` is free.

Units: sample times in ns (frame-relative in a Frame, absolute ns since boot
for ``Core.acquire``), measurement time in us since boot, amplitudes in
stage-3-equivalent ADC counts, angles in rad in the sensor frame
(angle_x = atan2(ux, uz), angle_y = atan2(uy, uz)), frequencies in Hz.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cache
from typing import Any

import numpy as np

from orvs import status as _status
from orvs.errors import OrvsError

__all__ = [
    "MAX_BEACONS",
    "MAX_SAMPLES",
    "BeaconTable",
    "CalError",
    "Core",
    "CoreConfig",
    "Estimator",
    "Frame",
    "Measurement",
    "PairEst",
    "Plan",
    "caltable_check",
    "caltable_lookup",
    "crc32",
    "frame_window_s",
    "landing_target",
    "lockin",
    "lockin_multi",
    "mount_rpy_deg",
    "nominal_angle",
    "nominal_frame_ns",
    "pair_distance",
    "rectified",
    "track_freq",
]

MAX_SAMPLES = 1024  # ORVS_MAX_SAMPLES in frame.h (checked against the C at load)
MAX_BEACONS = 4  # ORVS_MB_MAX in config.h (checked against the C at load)


class Estimator(IntEnum):
    """orvs_estimator_t"""

    RECTIFIED = 0
    LOCKIN = 1


class Plan(IntEnum):
    """orvs_plan_kind_t"""

    THESIS = 0
    SIMULTANEOUS = 1


# Status and INVALID_MASK are orvs.status's (read from status.h through this
# binding), re-exported here on first use.
def __getattr__(name: str) -> Any:
    if name in ("Status", "INVALID_MASK"):
        return getattr(_status, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class CalError(IntEnum):
    """orvs_caltable_load results (caltable.h, ORVS_CAL_*)."""

    OK = 0
    SIZE = -1
    MAGIC = -2
    VERSION = -3
    GRID = -4
    CRC = -5
    FOV = -6
    NODE = -7


@cache
def _core() -> tuple[Any, Any]:
    """(ffi, lib) of the compiled core, checked against this module's constants."""
    try:
        _orvs_core = importlib.import_module("orvs._orvs_core")
    except ImportError as exc:
        raise OrvsError(
            "orvs/_orvs_core*.so (the C core binding) is missing or stale: "
            f"run `make binding` in a clone, or reinstall with `pip install .` [{exc}]"
        ) from exc
    ffi, lib = _orvs_core.ffi, _orvs_core.lib
    checks = [(lib.ORVS_MAX_SAMPLES, MAX_SAMPLES), (lib.ORVS_MB_MAX, MAX_BEACONS)]
    checks += [
        (getattr(lib, f"ORVS_CAL_{'OK' if e.name == 'OK' else 'E_' + e.name}"), int(e))
        for e in CalError
    ]
    if any(a != b for a, b in checks):
        raise OrvsError(
            "orvs/_orvs_core*.so does not match orvs/dsp.py: run `make binding` (or reinstall)"
        )
    return ffi, lib


_CFG_INT_FIELDS = ("sat_low", "sat_high", "estimator", "plan", "windows_averaged")


@dataclass(frozen=True)
class BeaconTable:
    """orvs_beacon_table_t (config.h): the configured beacons of the several-beacon
    mode. ids: nonzero, unique (1..255); freq_hz: each nominal frequency [Hz], any
    order; tol: each beacon clock's tolerance [fraction]. Checked by
    orvs_config_check (through CoreConfig.check)."""

    ids: tuple[int, ...]
    freq_hz: tuple[float, ...]
    tol: float = 1e-4

    def __post_init__(self) -> None:
        if len(self.ids) != len(self.freq_hz):
            raise OrvsError(
                f"beacon table: {len(self.ids)} ids but {len(self.freq_hz)} frequencies"
            )
        if not 1 <= len(self.ids) <= MAX_BEACONS:
            raise OrvsError(f"beacon table: expected 1..{MAX_BEACONS} beacons, got {len(self.ids)}")
        if any(not 0 <= int(i) <= 255 for i in self.ids):
            raise OrvsError(f"beacon table: ids {list(self.ids)} must fit 0..255")


@dataclass(frozen=True)
class CoreConfig:
    """orvs_config_t (same field names and units; see config.h)."""

    beacon_hz: float
    freq_tol: float
    adc_rate_sps: float
    sat_low: int
    sat_high: int
    stage_gain_ratio: float
    focal_length_m: float
    detector_half_m: float
    fov_half_rad: float
    thesis_window_s: float
    sim_periods: float
    min_snr: float
    estimator: int
    plan: int
    windows_averaged: int
    beacons: BeaconTable | None = None  # several beacons (None: the single-beacon mode)

    @classmethod
    def default(cls) -> CoreConfig:
        """The board defaults (orvs_config_default, from hardware/frontend.toml)."""
        ffi, lib = _core()
        c = ffi.new("orvs_config_t *")
        lib.orvs_config_default(c)
        return cls._from_c(c)

    @classmethod
    def _from_c(cls, c: Any) -> CoreConfig:
        kw: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name == "beacons":
                n = int(c.beacons.n)
                kw["beacons"] = (
                    BeaconTable(
                        tuple(int(c.beacons.id[i]) for i in range(n)),
                        tuple(float(str(np.float32(c.beacons.freq_hz[i]))) for i in range(n)),
                        float(str(np.float32(c.beacons.tol))),
                    )
                    if 0 < n <= MAX_BEACONS
                    else None
                )
                continue
            v = getattr(c, f.name)
            # float32 fields as their shortest decimal (0.05, not 0.05000000074505806):
            # the same float32 goes back to C
            kw[f.name] = int(v) if f.name in _CFG_INT_FIELDS else float(str(np.float32(v)))
        kw["estimator"] = Estimator(kw["estimator"])
        kw["plan"] = Plan(kw["plan"])
        return cls(**kw)

    def _to_c(self) -> Any:
        ffi, lib = _core()
        c = ffi.new("orvs_config_t *")
        lib.orvs_config_default(c)  # every field is set below; the table's defaults stay
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "beacons":
                if v is not None:
                    c.beacons.n = len(v.ids)
                    for i, (b, fq) in enumerate(zip(v.ids, v.freq_hz, strict=True)):
                        c.beacons.id[i] = int(b)
                        c.beacons.freq_hz[i] = float(fq)
                    c.beacons.tol = float(v.tol)
                continue
            if f.name in _CFG_INT_FIELDS:
                iv = int(v)
                lim = 0xFFFF if f.name.startswith("sat_") else 0xFF
                if not 0 <= iv <= lim:
                    raise OrvsError(f"core config: {f.name} = {v!r} out of range 0..{lim}")
                setattr(c, f.name, iv)
            else:
                setattr(c, f.name, float(v))
        return c

    def check(self) -> CoreConfig:
        """Validate through orvs_config_check; OrvsError names the first bad field."""
        _, lib = _core()
        rc = lib.orvs_config_check(self._to_c())
        if rc != 0:
            ffi, _ = _core()
            name = ffi.string(lib.orvs_config_field_name(rc)).decode()
            what = getattr(self, name.split(".")[0].split(" ")[0], "?")
            raise OrvsError(f"core config: {name} = {what!r} out of range")
        return self

    def replace(self, **kw: Any) -> CoreConfig:
        """A copy with fields changed, validated."""
        bad = set(kw) - {f.name for f in dataclasses.fields(self)}
        if bad:
            raise OrvsError(f"core config: unknown field(s) {', '.join(sorted(bad))}")
        return dataclasses.replace(self, **kw).check()


@dataclass
class Frame:
    """The samples of one measurement (orvs_frame_t). t_ns relative to t0_us * 1000."""

    t0_us: int
    seq: int
    channels: np.ndarray  # uint8, 1..8
    values: np.ndarray  # uint16 raw ADC
    t_ns: np.ndarray  # uint32
    flags: int = 0

    @property
    def n(self) -> int:
        return len(self.values)


@dataclass
class PairEst:
    """orvs_pair_est_t: one pair's estimate. amp [counts], noise_var = var(amp0+amp1)."""

    amp: np.ndarray
    noise_var: float
    freq_hz: float
    t_centre_ns: float
    n: np.ndarray
    saturated: bool
    phase_rad: float = 0.0  # lockin: sum's fundamental ~ cos(2 pi f (t - t_ref) + phase)
    t_ref_ns: int = 0  # lockin: that reference time [ns from frame t0]
    noise_scale: float = 1.0  # noise_var / noise_scale: along a unit template (lockin)


@dataclass
class Measurement:
    """orvs_measurement_t (see measure.h for units)."""

    t_us: int
    seq: int
    status: int  # an orvs.status.Status (IntFlag)
    amp: np.ndarray = field(repr=False)  # A1x, A2x, A1y, A2y, float32
    xm: float
    ym: float
    angle_x: float
    angle_y: float
    snr_x: float
    snr_y: float
    sigma_x: float
    sigma_y: float
    freq_hz: float
    xy_skew_us: float
    n_samples: int
    stage_x: int
    stage_y: int
    estimator: int
    plan: int
    windows: int
    beacon_id: int = 0  # the beacon table's id (0: the single-beacon mode)

    @property
    def valid(self) -> bool:
        """Angles usable: no bit of orvs.status.invalid_mask() set."""
        return not (self.status & _status.invalid_mask())


_MEAS_FLOATS = (
    "xm", "ym", "angle_x", "angle_y", "snr_x", "snr_y",
    "sigma_x", "sigma_y", "freq_hz", "xy_skew_us",
)  # fmt: skip
_MEAS_INTS = ("n_samples", "stage_x", "stage_y", "estimator", "plan", "windows", "beacon_id")


def _measurement(m: Any) -> Measurement:
    kw: dict[str, Any] = {k: float(getattr(m, k)) for k in _MEAS_FLOATS}
    kw.update({k: int(getattr(m, k)) for k in _MEAS_INTS})
    return Measurement(
        t_us=int(m.t_us),
        seq=int(m.seq),
        status=_status.status_type()(int(m.status)),
        amp=np.array(list(m.amp), dtype=np.float32),
        **kw,
    )


def _as(a: Any, dtype: type[np.integer[Any]], what: str) -> np.ndarray:
    """a as a contiguous array of dtype; values that do not fit are an error
    (numpy's cast would wrap them silently)."""
    arr = np.asarray(a)
    if arr.dtype != dtype and arr.size:
        info = np.iinfo(dtype)
        lo, hi = arr.min(), arr.max()
        if not (lo >= info.min and hi <= info.max):
            raise OrvsError(f"{what}: values {lo}..{hi} do not fit {np.dtype(dtype).name}")
        if arr.dtype.kind == "f" and not np.array_equal(arr, np.rint(arr)):
            raise OrvsError(f"{what}: expected integers, got fractional values")
    return np.ascontiguousarray(arr, dtype=dtype)


def _frame_to_c(frame: Frame, cf: Any) -> None:
    ffi, lib = _core()
    n = len(frame.values)
    if not (len(frame.channels) == n == len(frame.t_ns)):
        raise OrvsError(
            f"frame {frame.seq}: channels, values, t_ns lengths differ "
            f"({len(frame.channels)}, {n}, {len(frame.t_ns)})"
        )
    if n > MAX_SAMPLES:
        raise OrvsError(f"frame {frame.seq}: {n} samples, at most {MAX_SAMPLES} fit a frame")
    ch = _as(frame.channels, np.uint8, f"frame {frame.seq}: channels")
    val = _as(frame.values, np.uint16, f"frame {frame.seq}: values")
    t = _as(frame.t_ns, np.uint32, f"frame {frame.seq}: t_ns")
    lib.orvs_py_frame_set(
        cf,
        int(frame.t0_us),
        int(frame.seq) & 0xFFFFFFFF,
        int(frame.flags) & 0xFFFF,
        ffi.from_buffer("uint8_t[]", ch),
        ffi.from_buffer("uint16_t[]", val),
        ffi.from_buffer("uint32_t[]", t),
        n,
    )


def _frame_from_c(cf: Any) -> Frame:
    ffi, lib = _core()
    n = min(int(cf.n), MAX_SAMPLES)
    ch = np.empty(n, np.uint8)
    val = np.empty(n, np.uint16)
    t = np.empty(n, np.uint32)
    if n:
        lib.orvs_py_frame_get(
            cf,
            ffi.from_buffer("uint8_t[]", ch),
            ffi.from_buffer("uint16_t[]", val),
            ffi.from_buffer("uint32_t[]", t),
        )
    return Frame(int(cf.t0_us), int(cf.seq), ch, val, t, int(cf.flags))


def _cframe(frame: Frame) -> Any:
    ffi, _ = _core()
    cf = ffi.new("orvs_frame_t *")
    _frame_to_c(frame, cf)
    return cf


SampleFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class Core:
    """One sensor's measurement core: config, optional calibration table, state.

    ``table``: calibration table bytes (orvs.caltable format); a table that fails
    to load leaves the core uncalibrated with ``table_error`` set (an ORVS_CAL_E_*
    code) and every measurement flagged TABLE_CORRUPT | UNCALIBRATED.
    """

    def __init__(self, config: CoreConfig | None = None, table: bytes | None = None) -> None:
        ffi, lib = _core()
        self.config = (config or CoreConfig.default()).check()
        self._cfg = self.config._to_c()
        self._st = ffi.new("orvs_state_t *")
        lib.orvs_state_init(self._cfg, self._st)
        self._plan = ffi.addressof(self._st, "plan")
        self._frame = ffi.new("orvs_frame_t *")
        self._meas = ffi.new("orvs_measurement_t *")
        self._mout = ffi.new("orvs_measurement_t[]", MAX_BEACONS)
        self._seg = ffi.new("orvs_segment_t *")
        self._table = ffi.NULL
        self._tbuf: Any = None
        self.table_error = 0
        self.frame_end_ns = 0
        self._seq = 0
        self._ramp: dict[tuple[int, int, bytes], tuple[np.ndarray, np.ndarray]] = {}
        if table is not None:
            self.load_table(table)

    def load_table(self, data: bytes | None) -> int:
        """Offer a calibration table (None removes it). Returns 0 or ORVS_CAL_E_*."""
        ffi, lib = _core()
        if data is None:
            self._table, self._tbuf, self.table_error = ffi.NULL, None, 0
            self._st.table_error = 0
            return 0
        buf = ffi.new("uint8_t[]", max(len(data), 1))
        ffi.memmove(buf, data, len(data))
        t = ffi.new("orvs_caltable_t *")
        rc = int(lib.orvs_caltable_load(buf, len(data), self._cfg, t))
        self.table_error = rc
        self._st.table_error = rc
        if rc == 0:
            self._table, self._tbuf = t, buf  # t points into buf: keep both
        else:
            self._table, self._tbuf = ffi.NULL, None
        return rc

    @property
    def freq_hz(self) -> float:
        """Tracked beacon frequency [Hz]."""
        return float(self._st.freq_hz)

    @property
    def frames(self) -> int:
        return int(self._st.frames)

    @property
    def bad_frames(self) -> int:
        return int(self._st.bad_frames)

    @property
    def next_stages(self) -> tuple[int, int]:
        """Stages (X, Y) the next simultaneous-plan frame samples."""
        return int(self._st.plan.stage_x), int(self._st.plan.stage_y)

    def process(self, frame: Frame) -> Measurement | None:
        """orvs_process_frame; a Measurement every windows_averaged frames."""
        _, lib = _core()
        _frame_to_c(frame, self._frame)
        if lib.orvs_process_frame(self._cfg, self._table, self._st, self._frame, self._meas):
            return _measurement(self._meas)
        return None

    def process_beacons(self, frame: Frame) -> list[Measurement]:
        """orvs_process_frame_beacons: with a beacon table (config.beacons), every
        windows_averaged frames one Measurement per configured beacon, in table
        order, each with its beacon_id; without one, orvs_process_frame's (0 or 1,
        beacon_id 0)."""
        _frame_to_c(frame, self._frame)
        return self._beacons_out()

    def _beacons_out(self) -> list[Measurement]:
        """orvs_process_frame_beacons on self._frame."""
        _, lib = _core()
        k = int(
            lib.orvs_process_frame_beacons(
                self._cfg, self._table, self._st, self._frame, self._mout
            )
        )
        return [_measurement(self._mout[i]) for i in range(k)]

    @property
    def beacon_freqs_hz(self) -> list[float]:
        """Tracked frequency of each configured beacon [Hz], table order."""
        n = len(self.config.beacons.ids) if self.config.beacons is not None else 0
        return [float(self._st.mb.b[i].freq_hz) for i in range(n)]

    @property
    def fit_rebuilds(self) -> int:
        """Factorisations the several-beacon fit has made (a cost counter)."""
        return int(self._st.mb.fit.rebuilds)

    def _run_plan(self, sample_fn: SampleFn, t0_ns: int) -> Frame:
        """The acquisition plan's segments from t0_ns into self._frame (see acquire)."""
        ffi, lib = _core()
        cf, seg = self._frame, self._seg
        t0_ns = int(t0_ns)
        t0_us = t0_ns // 1000
        cf.t0_us = t0_us
        cf.seq = self._seq & 0xFFFFFFFF
        cf.n = 0
        cf.flags = 0
        self._seq += 1
        base = t0_us * 1000
        t = t0_ns
        lib.orvs_plan_begin(self._cfg, self._plan, seg)
        while True:
            n, per, nch = int(seg.n_conv), int(seg.period_ns), int(seg.nch)
            key = (n, per, bytes(ffi.buffer(seg.ch))[:nch])
            cached = self._ramp.get(key)
            if cached is None:
                ramp = np.arange(n, dtype=np.int64) * per
                chans = np.resize(np.frombuffer(key[2], dtype=np.uint8), n)
                ramp.flags.writeable = chans.flags.writeable = False  # shared across calls
                cached = self._ramp[key] = (ramp, chans)
            ramp, chans = cached
            vals = np.asarray(sample_fn(chans, t + ramp))
            if vals.shape != (n,):
                raise OrvsError(f"sample_fn returned shape {vals.shape}, expected ({n},)")
            vals = _as(vals, np.uint16, "sample_fn result (ADC codes)")
            lib.orvs_py_append(cf, seg, t - base, ffi.from_buffer("uint16_t[]", vals), n)
            t += n * per
            if not lib.orvs_plan_next(self._cfg, self._plan, cf, seg):
                break
        self.frame_end_ns = t
        return _frame_from_c(cf)

    def acquire(self, sample_fn: SampleFn, t0_ns: int) -> tuple[Frame, Measurement | None]:
        """Run the acquisition plan from t0_ns (absolute ns since boot) as a port does.

        ``sample_fn(channels uint8[n], t_ns int64[n] absolute) -> uint16[n]`` is
        called once per segment (conversion k of a segment at its start + k *
        period). Back-to-back frames: start the next at ``self.frame_end_ns``.
        """
        _, lib = _core()
        frame = self._run_plan(sample_fn, t0_ns)
        m = None
        if lib.orvs_process_frame(self._cfg, self._table, self._st, self._frame, self._meas):
            m = _measurement(self._meas)
        return frame, m

    def acquire_beacons(self, sample_fn: SampleFn, t0_ns: int) -> tuple[Frame, list[Measurement]]:
        """:meth:`acquire` through orvs_process_frame_beacons: the measurements of
        every configured beacon (see :meth:`process_beacons`)."""
        frame = self._run_plan(sample_fn, t0_ns)
        return frame, self._beacons_out()


def _pair(e: Any) -> PairEst:
    return PairEst(
        amp=np.array(list(e.amp), dtype=np.float32),
        noise_var=float(e.noise_var),
        freq_hz=float(e.freq_hz),
        t_centre_ns=float(e.t_centre_ns),
        n=np.array(list(e.n), dtype=np.int64),
        saturated=bool(e.saturated),
        phase_rad=float(e.phase_rad),
        t_ref_ns=int(e.t_ref_ns),
        noise_scale=float(e.noise_scale),
    )


def _sat(config: CoreConfig | None) -> tuple[int, int]:
    c = config or CoreConfig.default()
    return int(c.sat_low), int(c.sat_high)


def rectified(frame: Frame, ch_a: int, ch_b: int, config: CoreConfig | None = None) -> PairEst:
    """orvs_demod_rectified (+ its noise estimate at config.beacon_hz)."""
    ffi, lib = _core()
    cf = _cframe(frame)
    e = ffi.new("orvs_pair_est_t *")
    lo, hi = _sat(config)
    lib.orvs_demod_rectified(cf, ch_a, ch_b, lo, hi, e)
    lib.orvs_demod_rectified_noise(cf, ch_a, ch_b, (config or CoreConfig.default()).beacon_hz, e)
    return _pair(e)


def lockin(
    frame: Frame, ch_a: int, ch_b: int, freq_hz: float, config: CoreConfig | None = None
) -> PairEst:
    """orvs_demod_lockin at freq_hz [Hz]."""
    ffi, lib = _core()
    cf = _cframe(frame)
    e = ffi.new("orvs_pair_est_t *")
    lo, hi = _sat(config)
    lib.orvs_demod_lockin(cf, ch_a, ch_b, float(freq_hz), lo, hi, e)
    return _pair(e)


def lockin_multi(
    frame: Frame,
    ch_a: int,
    ch_b: int,
    freqs_hz: Sequence[float],
    config: CoreConfig | None = None,
    *,
    cached: bool = False,
) -> tuple[list[PairEst], float]:
    """orvs_demod_lockin_multi: several beacons at freqs_hz [Hz] fitted jointly
    over whole periods of the lowest; one PairEst per beacon, in order, and the
    window's guard power [counts^2] (mean: one channel's per-sample noise
    variance in a stationary window; a beacon switching within it raises it).
    ``cached``: through the measurement loop's path instead
    (orvs_demod_lockin_multi_fit: factorisation cached, Goertzel right-hand side;
    guard -1 when the pair is not uniformly sampled)."""
    ffi, lib = _core()
    nb = len(freqs_hz)
    if not 1 <= nb <= MAX_BEACONS:
        raise OrvsError(f"lockin_multi: expected 1..{MAX_BEACONS} beacon frequencies, got {nb}")
    cf = _cframe(frame)
    out = ffi.new("orvs_pair_est_t[]", nb)
    fr = ffi.new("float[]", [float(f) for f in freqs_hz])
    lo, hi = _sat(config)
    if cached:
        fit = ffi.new("orvs_mb_fit_t *")
        scan = ffi.new("fs_frame_t *")
        lib.fs_scan(cf, scan)
        guard = float(
            lib.orvs_demod_lockin_multi_fit(cf, scan, ch_a, ch_b, nb, fr, lo, hi, fit, out)
        )
    else:
        guard = float(lib.orvs_demod_lockin_multi(cf, ch_a, ch_b, nb, fr, lo, hi, out))
    return [_pair(out[i]) for i in range(nb)], guard


def track_freq(frame: Frame, ch_a: int, ch_b: int, f0: float, tol: float) -> float:
    """orvs_demod_track_freq: beacon frequency [Hz] in f0 * (1 +/- tol)."""
    _, lib = _core()
    return float(lib.orvs_demod_track_freq(_cframe(frame), ch_a, ch_b, float(f0), float(tol)))


def nominal_angle(cfg: CoreConfig, ratio: float) -> float:
    """orvs_nominal_angle: atan(ratio * L/2 / f) [rad]."""
    _, lib = _core()
    return float(lib.orvs_nominal_angle(cfg._to_c(), float(ratio)))


def frame_window_s(cfg: CoreConfig) -> float:
    """orvs_config_window_s: the simultaneous plan's frame duration [s]
    (sim_periods periods of beacon_hz at -freq_tol, or with a beacon table an
    even number of the lowest's periods filling at least ORVS_MB_WIN_MIN samples
    per channel)."""
    _, lib = _core()
    return float(lib.orvs_config_window_s(cfg._to_c()))


def nominal_frame_ns(cfg: CoreConfig) -> int:
    """orvs_plan_nominal_frame_ns: frame length [ns] when nothing saturates."""
    _, lib = _core()
    return int(lib.orvs_plan_nominal_frame_ns(cfg._to_c()))


def crc32(data: bytes) -> int:
    """orvs_crc32 (= zlib.crc32)."""
    ffi, lib = _core()
    return int(lib.orvs_crc32(ffi.from_buffer(data), len(data)))


def caltable_check(data: bytes, config: CoreConfig | None = None) -> int:
    """orvs_caltable_load result for these bytes (0 or a CalError); config None
    skips the sensor fit check."""
    ffi, lib = _core()
    buf = ffi.new("uint8_t[]", max(len(data), 1))
    ffi.memmove(buf, data, len(data))
    t = ffi.new("orvs_caltable_t *")
    cfg = config._to_c() if config is not None else ffi.NULL
    return int(lib.orvs_caltable_load(buf, len(data), cfg, t))


def caltable_lookup(
    data: bytes, xm: np.ndarray | float, ym: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """orvs_caltable_lookup over arrays: (angle_x, angle_y [rad], status bits).
    Where status is nonzero (OUT_OF_RANGE) the angles are 0."""
    ffi, lib = _core()
    buf = ffi.new("uint8_t[]", max(len(data), 1))
    ffi.memmove(buf, data, len(data))
    t = ffi.new("orvs_caltable_t *")
    rc = int(lib.orvs_caltable_load(buf, len(data), ffi.NULL, t))
    if rc != 0:
        raise OrvsError(f"calibration table refused by the core: {CalError(rc).name}")
    x = np.ascontiguousarray(np.atleast_1d(np.asarray(xm, dtype=np.float32)))
    y = np.ascontiguousarray(np.atleast_1d(np.asarray(ym, dtype=np.float32)))
    x, y = (np.ascontiguousarray(a) for a in np.broadcast_arrays(x, y))
    ax = np.empty(x.shape, np.float32)
    ay = np.empty(x.shape, np.float32)
    st = np.empty(x.shape, np.uint32)
    lib.orvs_py_lookup_many(
        t,
        ffi.from_buffer("float[]", x),
        ffi.from_buffer("float[]", y),
        x.size,
        ffi.from_buffer("float[]", ax),
        ffi.from_buffer("float[]", ay),
        ffi.from_buffer("uint32_t[]", st),
    )
    return ax, ay, st


def pair_distance(ax1: float, ay1: float, ax2: float, ay2: float, baseline_m: float) -> float:
    """orvs_los_pair_distance: distance [m] to a beacon pair with a baseline
    [m] from the two beacons' sensor angles [rad]; 0 when undefined."""
    _, lib = _core()
    return float(
        lib.orvs_los_pair_distance(
            float(ax1), float(ay1), float(ax2), float(ay2), float(baseline_m)
        )
    )


def mount_rpy_deg(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """orvs_los_mount_rpy_deg: the mounting R_BS (sensor to body, (3, 3), float32
    as the firmware holds it) from ZYX Euler angles [deg], the firmware's
    ORVS_MNT_ROLL/PITCH/YAW (= orvs.geometry.rotation_from_rpy_deg)."""
    ffi, lib = _core()
    r = np.empty(9, np.float32)
    lib.orvs_los_mount_rpy_deg(
        float(roll_deg), float(pitch_deg), float(yaw_deg), ffi.from_buffer("float[]", r)
    )
    return r.reshape(3, 3)


def landing_target(
    angle_x: np.ndarray | float,
    angle_y: np.ndarray | float,
    r_bs: np.ndarray,
    *,
    tangent: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """orvs_los_landing_target over arrays: the LANDING_TARGET (angle_x, angle_y)
    the firmware sends for sensor-frame angles [rad] under mounting r_bs (3, 3),
    sensor to body. Image x is toward body right, image y toward body back; in
    radians (``tangent=False``, ArduPilot and the MAVLink definition) or as the
    tangents PX4 reads (``tangent=True``). Third array: True where the direction
    is representable (below the body's horizontal plane); elsewhere 0, 0."""
    ffi, lib = _core()
    ax, ay = np.broadcast_arrays(
        np.atleast_1d(np.asarray(angle_x, np.float32)),
        np.atleast_1d(np.asarray(angle_y, np.float32)),
    )
    ax, ay = np.ascontiguousarray(ax), np.ascontiguousarray(ay)
    r = np.ascontiguousarray(np.asarray(r_bs, np.float32).reshape(9))
    lx = np.empty(ax.shape, np.float32)
    ly = np.empty(ax.shape, np.float32)
    rc = np.empty(ax.shape, np.int32)
    lib.orvs_py_landing_target_many(
        ffi.from_buffer("float[]", r),
        ffi.from_buffer("float[]", ax),
        ffi.from_buffer("float[]", ay),
        ax.size,
        lib.ORVS_LT_TANGENT if tangent else lib.ORVS_LT_RADIANS,
        ffi.from_buffer("float[]", lx),
        ffi.from_buffer("float[]", ly),
        ffi.from_buffer("int32_t[]", rc),
    )
    return lx, ly, rc == 0
