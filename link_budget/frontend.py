"""The board as typed data: load and validate ``hardware/frontend.toml``.

Every number of the optical and analog chain lives in that file; this module
turns it into frozen dataclasses (SI units, the unit in each field's metadata)
and refuses a bad file with one :class:`orvs.errors.OrvsError` that names the
file, the key and its unit. ``FrontEnd.replace(**{"stage1.transimpedance_ohm": 1e5})``
returns a validated copy with overrides (the CLI's ``--set key=value``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orvs import config
from orvs.channels import ChannelMap, from_doc
from orvs.errors import OrvsError

# The board file's one location (orvs.resources: packaged, hardware/ in the checkout).
DEFAULT_PATH = config.FRONTEND_TOML


def _f(unit: str, lo: float | None = 0.0, *, strict: bool = True, hi: float | None = None) -> Any:
    """A float field with its unit and allowed range (strict: lo excluded)."""
    return field(metadata={"unit": unit, "lo": lo, "strict": strict, "hi": hi})


def _list(unit: str) -> Any:
    return field(metadata={"unit": unit, "list": True})


def _s() -> Any:
    return field(default="", metadata={"unit": "text", "optional": True})


@dataclass(frozen=True)
class Detector:
    width_m: float = _f("m")
    responsivity_a_per_w: float = _f("A/W")
    shunt_resistance_ohm: float = _f("ohm")
    capacitance_f: float = _f("F", strict=False)
    dark_current_a: float = _f("A", strict=False)
    current_noise_a_rthz: float = _f("A/rtHz", strict=False)
    interelectrode_resistance_ohm: float = _f("ohm")  # R_ie, typical (variant "rie")
    interelectrode_resistance_min_ohm: float = _f("ohm")  # datasheet range
    interelectrode_resistance_max_ohm: float = _f("ohm")
    part: str = _s()
    source: str = _s()


@dataclass(frozen=True)
class BeaconPlan:
    """A frequency-division plan locked to the sampling (``[beacon_plans]``, read by
    :func:`orvs.config.beacon_plan`): beacon b (id = index) at fs_ch / divisor[b],
    and the tolerance of every beacon's clock (fraction)."""

    name: str
    divisor: tuple[int, ...]
    tolerance: float

    def frequencies_hz(self, fs_channel_hz: float) -> tuple[float, ...]:
        """Nominal frequencies [Hz] at the per-channel rate fs_channel_hz [Hz]
        (the one conversion: fs_ch / M_b, as :func:`orvs.config.beacon_plan_hz`)."""
        return config.plan_hz(self.divisor, fs_channel_hz, self.name)


@dataclass(frozen=True)
class Nonlinearity:
    edge_cubic: float = _f("1", None, hi=0.3)
    cross_quadratic: float = _f("1", None, hi=0.3)
    source: str = _s()


@dataclass(frozen=True)
class Optics:
    aperture_area_m2: float = _f("m^2")
    fov_half_deg: float = _f("deg", hi=60.0)
    fov_half_housing_deg: float = _f("deg", hi=60.0)
    vignetting_edge_deg: float = _f("deg")
    focal_length_m: float = _f("m")
    lens_diameter_m: float = _f("m")
    source: str = _s()


@dataclass(frozen=True)
class Filter:
    centre_nm: float = _f("nm")
    bandwidth_nm: float = _f("nm")
    mismatch_loss_db: float = _f("dB", strict=False)
    source: str = _s()

    @property
    def transmission(self) -> float:
        """Power fraction through the filter for the beacon's LEDs (linear)."""
        return 10.0 ** (-self.mismatch_loss_db / 10.0)


@dataclass(frozen=True)
class Stage1:
    transimpedance_ohm: float = _f("ohm")
    lowpass_hz: float = _f("Hz")
    net_gain_stated_ohm: float = _f("ohm")
    supply_v: float = _f("V")
    anode_bias_v: float = _f("V")
    cathode_bias_v: float = _f("V")
    source: str = _s()


@dataclass(frozen=True)
class Stage2:
    gain: float = _f("V/V")
    highpass_hz: float = _f("Hz")
    lowpass_hz: float = _f("Hz")
    input_resistance_ohm: float = _f("ohm")
    net_gain_stated: float = _f("V/V")
    source: str = _s()


@dataclass(frozen=True)
class Stage3:
    gain: float = _f("V/V")
    highpass_hz: float = _f("Hz")
    input_resistance_ohm: float = _f("ohm")
    source: str = _s()


@dataclass(frozen=True)
class OpAmp:
    voltage_noise_v_rthz: float = _f("V/rtHz", strict=False)
    gbw_hz: float = _f("Hz")
    output_margin_v: float = _f("V", strict=False)
    part: str = _s()
    source: str = _s()


@dataclass(frozen=True)
class Noise:
    temperature_k: float = _f("K")
    stage2_rms_v: float = _f("V")
    excess_current_a_rthz: float = _f("A/rtHz", strict=False)
    source: str = _s()


@dataclass(frozen=True)
class Adc:
    bits: int = _f("bit", 1.0, strict=False, hi=24.0)
    throughput_sps: float = _f("1/s")
    sat_low_counts: int = _f("counts", strict=False)
    sat_high_counts: int = _f("counts")
    reference_v: float = _f("V")
    input_noise_lsb_rms: float = _f("LSB", strict=False)
    midscale_bias_v: float = _f("V")
    analog_supply_v: float = _f("V")
    part: str = _s()
    source: str = _s()

    @property
    def full_scale(self) -> int:
        return (1 << int(self.bits)) - 1


@dataclass(frozen=True)
class Modulation:
    frequency_hz: float = _f("Hz")
    source: str = _s()


@dataclass(frozen=True)
class BeaconClock:
    frequency_tolerance: float = _f("1", strict=False, hi=0.5)  # crystal: the locked plans
    rc_frequency_tolerance: float = _f("1", strict=False, hi=0.5)  # RC alternative, one beacon
    phase_jitter_rad_per_rts: float = _f("rad/rts", strict=False)
    source: str = _s()


@dataclass(frozen=True)
class Beacon:
    name: str = field(metadata={"unit": "text"})
    power_w: float = _f("W")
    beam_full_width_deg: float = _f("deg", hi=180.0)
    alpha_l: float = _f("1", hi=1.0)
    wavelength_nm: float = _f("nm")
    source: str = _s()

    def replace(self, **kw: Any) -> Beacon:
        b = dataclasses.replace(self, **kw)
        _check_fields(b, f"beacon {b.name}", f"beacons.{b.name}")
        return b


@dataclass(frozen=True)
class Ambient:
    name: str = field(metadata={"unit": "text"})
    photocurrent_a: float = _f("A", strict=False)
    flicker_hz: float = _f("Hz")
    flicker_depth: tuple[float, ...] = _list("1")
    centroid_x: float = _f("1", -1.0, strict=False, hi=1.0)
    centroid_y: float = _f("1", -1.0, strict=False, hi=1.0)
    source: str = _s()


@dataclass(frozen=True)
class Supply:
    main_v: float = _f("V")
    bias_v: float = _f("V")
    mcu_board: str = _s()
    source: str = _s()


@dataclass(frozen=True)
class ThesisLoop:
    period_s: float = _f("s")
    source: str = _s()


@dataclass(frozen=True)
class Firmware:
    thesis_window_s: float = _f("s")
    simultaneous_periods: float = _f("periods")
    freq_tol: float = _f("1", hi=0.5)
    min_snr: float = _f("1", strict=False)
    source: str = _s()


_SECTIONS: dict[str, type] = {
    "detector": Detector,
    "nonlinearity": Nonlinearity,
    "optics": Optics,
    "filter": Filter,
    "stage1": Stage1,
    "stage2": Stage2,
    "stage3": Stage3,
    "opamp": OpAmp,
    "noise": Noise,
    "adc": Adc,
    "beacon_modulation": Modulation,
    "beacon_clock": BeaconClock,
    "supply": Supply,
    "thesis_loop": ThesisLoop,
    "firmware": Firmware,
}


@dataclass(frozen=True)
class FrontEnd:
    """Every parameter of the sensor's optical and analog chain (SI units)."""

    detector: Detector
    nonlinearity: Nonlinearity
    optics: Optics
    filter: Filter
    stage1: Stage1
    stage2: Stage2
    stage3: Stage3
    opamp: OpAmp
    noise: Noise
    adc: Adc
    beacon_modulation: Modulation
    beacon_clock: BeaconClock
    supply: Supply
    thesis_loop: ThesisLoop
    firmware: Firmware
    beacons: dict[str, Beacon]
    ambients: dict[str, Ambient]
    channels: ChannelMap  # [adc_channels] map (orvs.channels)
    path: str = "hardware/frontend.toml"
    beacon_plans: dict[str, BeaconPlan] = field(default_factory=dict)  # [beacon_plans]

    def replace(self, **overrides: Any) -> FrontEnd:
        """A validated copy. Keys are ``"section.key"`` (``"stage1.transimpedance_ohm"``,
        ``"beacons.A.power_w"``) or whole sections (``stage1=Stage1(...)``); keyword
        spelling ``stage1__transimpedance_ohm`` is accepted too."""
        fe = self
        for key, value in overrides.items():
            fe = fe._replace_one(key.replace("__", "."), value)
        validate(fe)
        return fe

    def _replace_one(self, key: str, value: Any) -> FrontEnd:
        parts = key.split(".")
        if len(parts) == 1:
            if parts[0] not in {f.name for f in dataclasses.fields(self)}:
                raise OrvsError(f"unknown front-end section {key!r}")
            return dataclasses.replace(self, **{key: value})  # type: ignore[arg-type]
        if parts[0] in ("beacons", "ambients") and len(parts) == 3:
            table = dict(getattr(self, parts[0]))
            if parts[1] not in table:
                raise OrvsError(f"{key}: no {parts[0][:-1]} named {parts[1]!r}")
            table[parts[1]] = _set_field(table[parts[1]], parts[2], value, key)
            return dataclasses.replace(self, **{parts[0]: table})  # type: ignore[arg-type]
        if len(parts) != 2 or parts[0] not in _SECTIONS:
            raise OrvsError(f"unknown front-end parameter {key!r} (expected section.key)")
        sec = getattr(self, parts[0])
        new = _set_field(sec, parts[1], value, key)
        return dataclasses.replace(self, **{parts[0]: new})  # type: ignore[arg-type]

    # Derived values used throughout (documented once, here).
    @property
    def detector_half_m(self) -> float:
        return self.detector.width_m / 2.0

    @property
    def lens_fov_half_rad(self) -> float:
        """Largest half angle that puts the spot on the detector: atan((L/2)/f)."""
        return math.atan(self.detector_half_m / self.optics.focal_length_m)


def _set_field(obj: Any, name: str, value: Any, key: str) -> Any:
    names = {f.name: f for f in dataclasses.fields(obj)}
    if name not in names:
        raise OrvsError(f"unknown front-end parameter {key!r}")
    f = names[name]
    if f.metadata.get("unit") == "text":
        return dataclasses.replace(obj, **{name: str(value)})
    if f.metadata.get("list"):
        return dataclasses.replace(obj, **{name: tuple(float(v) for v in value)})
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OrvsError(f"{key}: expected a number [{f.metadata['unit']}], got {value!r}") from None
    if f.type in ("int", int):
        v = int(v)
    return dataclasses.replace(obj, **{name: v})


def _check_value(where: str, name: str, meta: dict[str, Any], v: Any) -> None:
    unit = meta["unit"]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise OrvsError(f"{where}: {name}: expected a number [{unit}], got {v!r}")
    if not math.isfinite(v):
        raise OrvsError(f"{where}: {name}: expected a finite number [{unit}], got {v!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None:
        if meta.get("strict", True) and not v > lo:
            raise OrvsError(f"{where}: {name}: expected > {lo:g} {unit}, got {v:g} {unit}")
        if not meta.get("strict", True) and not v >= lo:
            raise OrvsError(f"{where}: {name}: expected >= {lo:g} {unit}, got {v:g} {unit}")
    if hi is not None and v > hi:
        raise OrvsError(f"{where}: {name}: expected <= {hi:g} {unit}, got {v:g} {unit}")


def _check_fields(obj: Any, where: str, prefix: str) -> None:
    for f in dataclasses.fields(obj):
        meta = f.metadata
        if meta.get("unit") == "text":
            continue
        v = getattr(obj, f.name)
        if meta.get("list"):
            for i, x in enumerate(v):
                _check_value(
                    where, f"{prefix}.{f.name}[{i}]", {**meta, "lo": 0.0, "strict": False}, x
                )
            continue
        _check_value(where, f"{prefix}.{f.name}", dict(meta), v)


def validate(fe: FrontEnd) -> None:
    """Field ranges and the relations between fields; raises OrvsError."""
    where = fe.path
    for sec in _SECTIONS:
        _check_fields(getattr(fe, sec), where, sec)
    for name, b in fe.beacons.items():
        _check_fields(b, where, f"beacons.{name}")
    for name, a in fe.ambients.items():
        _check_fields(a, where, f"ambients.{name}")
    lens_deg = math.degrees(fe.lens_fov_half_rad)
    if fe.optics.fov_half_deg > lens_deg * 1.001:
        raise OrvsError(
            f"{where}: optics.fov_half_deg: {fe.optics.fov_half_deg:g} deg is beyond the lens: "
            f"atan((L/2)/f) = {lens_deg:.3f} deg for L = {fe.detector.width_m:g} m, "
            f"f = {fe.optics.focal_length_m:g} m"
        )
    if fe.optics.fov_half_housing_deg > fe.optics.fov_half_deg * 1.001:
        raise OrvsError(
            f"{where}: optics.fov_half_housing_deg: {fe.optics.fov_half_housing_deg:g} deg "
            f"exceeds optics.fov_half_deg = {fe.optics.fov_half_deg:g} deg"
        )
    lens_area = math.pi * (fe.optics.lens_diameter_m / 2.0) ** 2
    if fe.optics.aperture_area_m2 > lens_area * 1.01:
        raise OrvsError(
            f"{where}: optics.aperture_area_m2: {fe.optics.aperture_area_m2:g} m^2 is larger than "
            f"the lens (optics.lens_diameter_m = {fe.optics.lens_diameter_m:g} m gives {lens_area:.4g} m^2)"
        )
    d = fe.detector
    if not (
        d.interelectrode_resistance_min_ohm
        <= d.interelectrode_resistance_ohm
        <= d.interelectrode_resistance_max_ohm
    ):
        raise OrvsError(
            f"{where}: detector.interelectrode_resistance_ohm: {d.interelectrode_resistance_ohm:g} ohm "
            f"outside its range {d.interelectrode_resistance_min_ohm:g} .. "
            f"{d.interelectrode_resistance_max_ohm:g} ohm"
        )
    nl = fe.nonlinearity
    if 3.0 * (nl.edge_cubic + nl.cross_quadratic) >= 1.0:
        raise OrvsError(
            f"{where}: nonlinearity.edge_cubic + cross_quadratic: {nl.edge_cubic + nl.cross_quadratic:g} "
            "must be < 1/3 for an invertible PSD map"
        )
    if not fe.adc.sat_low_counts < fe.adc.sat_high_counts <= fe.adc.full_scale:
        raise OrvsError(
            f"{where}: adc.sat_high_counts: expected sat_low_counts < sat_high_counts <= "
            f"{fe.adc.full_scale} counts, got {fe.adc.sat_low_counts}, {fe.adc.sat_high_counts}"
        )
    if fe.stage2.lowpass_hz <= fe.stage2.highpass_hz:
        raise OrvsError(
            f"{where}: stage2.lowpass_hz: {fe.stage2.lowpass_hz:g} Hz must exceed "
            f"stage2.highpass_hz = {fe.stage2.highpass_hz:g} Hz"
        )
    if not 0.0 < fe.adc.midscale_bias_v < fe.adc.reference_v:
        raise OrvsError(
            f"{where}: adc_part.midscale_bias_v: expected between 0 and reference_v = "
            f"{fe.adc.reference_v:g} V, got {fe.adc.midscale_bias_v:g} V"
        )


_ADC_PART_KEYS = {
    "reference_v",
    "input_noise_lsb_rms",
    "midscale_bias_v",
    "analog_supply_v",
    "part",
}


def _build(
    cls: type, table: Any, where: str, prefix: str, extra: dict[str, Any] | None = None
) -> Any:
    if not isinstance(table, dict):
        raise OrvsError(f"{where}: missing table [{prefix}]")
    kw: dict[str, Any] = dict(extra or {})
    for f in dataclasses.fields(cls):
        if f.name in kw:
            continue
        meta = f.metadata
        if f.name not in table:
            if meta.get("optional"):
                continue
            sec = "adc_part" if cls is Adc and f.name in _ADC_PART_KEYS else prefix
            raise OrvsError(f"{where}: missing key {sec}.{f.name} [{meta.get('unit', '')}]")
        v = table[f.name]
        if meta.get("unit") == "text":
            kw[f.name] = str(v)
        elif meta.get("list"):
            if not isinstance(v, list):
                raise OrvsError(f"{where}: {prefix}.{f.name}: expected a list [{meta['unit']}]")
            for i, x in enumerate(v):
                _check_value(
                    where,
                    f"{prefix}.{f.name}[{i}]",
                    {"unit": meta["unit"], "lo": 0.0, "strict": False},
                    x,
                )
            kw[f.name] = tuple(float(x) for x in v)
        else:
            _check_value(where, f"{prefix}.{f.name}", dict(meta), v)
            kw[f.name] = int(v) if f.type in ("int", int) else float(v)
    return cls(**kw)


def load_frontend(path: str | Path | None = None) -> FrontEnd:
    """Read (:func:`orvs.config.load_frontend`, the one reader) and validate the
    front-end file (default ``hardware/frontend.toml``) into typed dataclasses."""
    p = Path(path) if path is not None else DEFAULT_PATH
    where = str(p)
    raw = config.load_frontend(p)
    plans = _beacon_plans(raw)
    raw.pop("_source", None)
    if raw.get("schema_version") != 1:
        raise OrvsError(f"{where}: schema_version: expected 1, got {raw.get('schema_version')!r}")
    adc_table = {**raw.get("adc", {}), **raw.get("adc_part", {})} if "adc" in raw else None
    secs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        table = adc_table if name == "adc" else raw.get(name)
        secs[name] = _build(cls, table, where, name)
    beacons = {
        k: _build(Beacon, v, where, f"beacons.{k}", {"name": k})
        for k, v in raw.get("beacons", {}).items()
    }
    if not beacons:
        raise OrvsError(f"{where}: missing table [beacons.A] (at least one beacon)")
    ambients = {
        k: _build(Ambient, v, where, f"ambient.{k}", {"name": k})
        for k, v in raw.get("ambient", {}).items()
    }
    if "dark" not in ambients:
        raise OrvsError(f"{where}: missing table [ambient.dark]")
    fe = FrontEnd(
        **secs,
        beacons=beacons,
        ambients=ambients,
        channels=from_doc(raw, where),
        path=where,
        beacon_plans=plans,
    )
    validate(fe)
    return fe


def _beacon_plans(doc: dict[str, Any]) -> dict[str, BeaconPlan]:
    """[beacon_plans]: name = { divisor = [M, ...], tolerance = x } (source: text),
    each entry read by :func:`orvs.config.beacon_plan` (the one reader)."""
    table = doc.get("beacon_plans", {})
    if not isinstance(table, dict):
        raise OrvsError(f"{doc.get('_source')}: beacon_plans: expected a table")
    out: dict[str, BeaconPlan] = {}
    for name, v in table.items():
        if name == "source":
            continue
        if not isinstance(v, dict):
            raise OrvsError(
                f"{doc.get('_source')}: beacon_plans.{name}: expected "
                "{ divisor = [M, ...], tolerance = x }"
            )
        div, tol = config.beacon_plan(name, doc)
        out[name] = BeaconPlan(name, div, tol)
    return out
