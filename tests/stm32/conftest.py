"""Fixtures for the STM32F4 port's tests: the vendor SVD (fetched once, cached
under build/) and a parser for the port's register header (regs.h). The SVD is
test data only: nothing in the firmware is generated from it, so checking
against it is independent. Helper functions are reached through the `stm32`
fixture (test modules cannot import a conftest under --import-mode=importlib)."""

from __future__ import annotations

import fcntl
import math
import re
import subprocess
import sys
import tarfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import pytest

SVD_PKG = "cmsis-svd==0.4"
SVD_MEMBER = "cmsis_svd/data/STMicro/STM32F40x.svd"


def fetch_svd(repo: Path) -> Path:
    """build/stm32-svd/STM32F40x.svd, downloading the cmsis-svd sdist on first use.
    A lock keeps parallel test workers from fetching twice."""
    cache = repo / "build" / "stm32-svd"
    cache.mkdir(parents=True, exist_ok=True)
    out = cache / "STM32F40x.svd"
    with open(cache / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if out.is_file():
            return out
        sdists = list(cache.glob("cmsis-svd-0.4.tar.gz"))
        if not sdists:
            cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                   SVD_PKG, "-d", str(cache)]  # fmt: skip
            subprocess.run(cmd, check=True, capture_output=True, timeout=300)
            sdists = list(cache.glob("cmsis-svd-0.4.tar.gz"))
        with tarfile.open(sdists[0]) as tf:
            member = next(m for m in tf.getmembers() if m.name.endswith(SVD_MEMBER))
            data = tf.extractfile(member)
            assert data is not None
            tmp = out.with_suffix(".tmp")
            tmp.write_bytes(data.read())
            tmp.replace(out)
    return out


@dataclass
class Svd:
    """Peripherals by name: base, registers {name: offset}, fields {reg: {field: (pos, width)}}."""

    base: dict[str, int] = field(default_factory=dict)
    regs: dict[str, dict[str, int]] = field(default_factory=dict)
    fields: dict[str, dict[str, dict[str, tuple[int, int]]]] = field(default_factory=dict)
    irq: dict[str, int] = field(default_factory=dict)


def load_svd(path: Path) -> Svd:
    root = ET.parse(path).getroot()
    svd = Svd()
    derived: dict[str, str] = {}
    for p in root.iter("peripheral"):
        name = p.findtext("name", "")
        svd.base[name] = int(p.findtext("baseAddress", "0"), 0)
        if p.get("derivedFrom"):
            derived[name] = p.get("derivedFrom", "")
        regs: dict[str, int] = {}
        flds: dict[str, dict[str, tuple[int, int]]] = {}
        for r in p.iter("register"):
            rn = r.findtext("name", "")
            regs[rn] = int(r.findtext("addressOffset", "0"), 0)
            flds[rn] = {
                f.findtext("name", ""): (
                    int(f.findtext("bitOffset", "0")),
                    int(f.findtext("bitWidth", "0")),
                )
                for f in r.iter("field")
            }
        svd.regs[name] = regs
        svd.fields[name] = flds
        for i in p.iter("interrupt"):
            svd.irq[i.findtext("name", "")] = int(i.findtext("value", "-1"))
    for name, src in derived.items():  # derivedFrom: same registers as the source
        if not svd.regs[name]:
            svd.regs[name] = svd.regs[src]
            svd.fields[name] = svd.fields[src]
    return svd


@dataclass
class Header:
    """What regs.h defines, by kind."""

    svd_layout: dict[str, str] = field(default_factory=dict)  # layout -> SVD peripheral
    arm_layout: set[str] = field(default_factory=set)
    base: dict[str, int] = field(default_factory=dict)
    offset: dict[str, int] = field(default_factory=dict)  # LAYOUT_REG -> offset
    fields: dict[str, tuple[int, int]] = field(default_factory=dict)  # LAYOUT_REG_FIELD
    irq: dict[str, int] = field(default_factory=dict)
    other: dict[str, str] = field(default_factory=dict)  # every other #define


DEFINE_RE = re.compile(r"^#define\s+(\w+)(\([^)]*\))?\s*(.*?)\s*(?:/\*.*)?$")


def _num(s: str) -> int:
    return int(s.rstrip("uU"), 0)


def parse_header(path: Path) -> Header:
    h = Header()
    for line in path.read_text().splitlines():
        m = DEFINE_RE.match(line.strip())
        if not m:
            continue
        name, params, value = m.group(1), m.group(2), m.group(3)
        if params:
            h.other[name] = value
        elif name.startswith("ORVS_SVD_"):
            h.svd_layout[name[len("ORVS_SVD_") :]] = value.strip('"')
        elif name.startswith("ORVS_ARM_"):
            h.arm_layout.add(name[len("ORVS_ARM_") :])
        elif name.startswith("ORVS_IRQ_") and name != "ORVS_IRQ_":
            h.irq[name[len("ORVS_IRQ_") :]] = _num(value)
        elif name.endswith("_BASE") and re.fullmatch(r"0x[0-9A-Fa-f]+u?", value):
            h.base[name[: -len("_BASE")]] = _num(value)
        elif name.endswith("_OFF") and re.fullmatch(r"0x[0-9A-Fa-f]+u?", value):
            h.offset[name[: -len("_OFF")]] = _num(value)
        elif fm := re.fullmatch(r"(\d+),\s*(\d+)", value):
            h.fields[name] = (int(fm.group(1)), int(fm.group(2)))
        else:
            h.other[name] = value
    return h


def split_reg(h: Header, key: str) -> tuple[str, str]:
    """LAYOUT_REG -> (layout, reg), the longest known layout prefix."""
    layouts = sorted(set(h.svd_layout) | h.arm_layout, key=len, reverse=True)
    for lay in layouts:
        if key.startswith(lay + "_"):
            return lay, key[len(lay) + 1 :]
    raise KeyError(f"{key}: no layout prefix")


def split_field(h: Header, key: str) -> tuple[str, str, str]:
    """LAYOUT_REG_FIELD -> (layout, reg, field), the longest known register prefix."""
    for reg_key in sorted(h.offset, key=len, reverse=True):
        if key.startswith(reg_key + "_"):
            lay, reg = split_reg(h, reg_key)
            return lay, reg, key[len(reg_key) + 1 :]
    raise KeyError(f"{key}: no register prefix")


def svd_field(svd: Svd, periph: str, reg: str, name: str) -> tuple[int, int] | None:
    """(pos, width) of a field, also when the SVD splits it into single bits
    NAME0..NAMEk (RCC PLLM0..PLLM5): then they must be contiguous."""
    flds = svd.fields[periph].get(reg, {})
    if name in flds:
        return flds[name]
    bits = sorted(
        (pos, int(n[len(name):])) for n, (pos, w) in flds.items()
        if n.startswith(name) and n[len(name):].isdigit() and w == 1
    )  # fmt: skip
    if not bits:
        return None
    pos0 = bits[0][0]
    if [b for b, _ in bits] != list(range(pos0, pos0 + len(bits))) or [i for _, i in bits] != list(
        range(len(bits))
    ):
        return None
    return pos0, len(bits)


@pytest.fixture(scope="session")
def stm32() -> ModuleType:
    """This module: the parsers and SVD helpers."""
    return sys.modules[__name__]


@pytest.fixture(scope="session")
def svd(repo: Path) -> Svd:
    return load_svd(fetch_svd(repo))


@pytest.fixture(scope="session")
def regs(repo: Path) -> Header:
    return parse_header(repo / "orvs_fw" / "ports" / "stm32f4" / "src" / "regs.h")


# ---- sample windows and a table for the emulated and monitored runs ----------


def make_windows(
    path: Path, n_frames: int, saturate: tuple[int, ...] = (), plan: int | None = None
) -> int:
    """Write an .orvw of n_frames acquired by the firmware's own plan (orvs.dsp
    Core.acquire, back to back with 7 ms idle): a 1 kHz square-wave beacon with
    amplitudes that sweep the angles, stage 2 at 1/stage_gain_ratio of stage 3,
    deterministic noise. In the frames listed in `saturate` the beacon is three
    times brighter, so the X stage-3 pair clips and the plan samples X at stage 2
    until it would not (the thesis plan: within the same frame). `plan`: the
    ORVS_PLAN to acquire with (default: the board's). Returns the plan used."""
    import numpy as np

    from orvs import dsp
    from orvs.windows import Frame, write_windows

    cfg = dsp.CoreConfig.default()
    if plan is not None:
        cfg = cfg.replace(plan=plan)
    core = dsp.Core(cfg)
    rng = np.random.default_rng(4)
    state = {"i": 0}

    def sample(ch: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
        i = state["i"]
        xm, ym = 0.6 * math.sin(0.3 * i), 0.5 * math.cos(0.2 * i)
        a3 = np.array([0, 12e3 * (1 + xm), 12e3 * (1 - xm), 10e3 * (1 + ym), 10e3 * (1 - ym)])
        if i in saturate:
            a3[1:3] *= 3.0
        amp = np.concatenate([a3, a3[1:] / cfg.stage_gain_ratio])[ch.astype(int)]
        sq = np.sign(np.sin(2 * np.pi * 1000.0 * (t_ns * 1e-9) + 0.4))
        v = 30000 + amp * sq + rng.normal(0.0, 20.0, ch.shape[0])
        return np.clip(np.rint(v), 0, 65535).astype(np.uint16)

    frames = []
    t = 1_000_000_000  # 1 s after boot [ns]
    for i in range(n_frames):
        state["i"] = i
        f, _ = core.acquire(sample, t)
        t = core.frame_end_ns + 7_000_000  # 7 ms idle between frames
        frames.append(Frame.from_core(f))
    write_windows(path, frames, plan=cfg.plan)
    return int(cfg.plan)


def make_table(path: Path, table_id: int = 0x5EED) -> bytes:
    """A 17 x 17 table of the nominal lens model over the full ratio range."""
    import numpy as np

    from orvs import dsp
    from orvs.caltable import CalTable

    cfg = dsp.CoreConfig.default()
    g = np.linspace(-1.0, 1.0, 17)
    k = cfg.detector_half_m / cfg.focal_length_m
    ax = np.arctan(g * k)
    nodes = np.stack(np.broadcast_arrays(ax[None, :], ax[:, None]), axis=-1)
    t = CalTable(17, 17, -1.0, 1.0, -1.0, 1.0, cfg.fov_half_rad, table_id=table_id, nodes=nodes)
    t.save(path)
    return path.read_bytes()


def make_windows_beacons(path: Path, n_frames: int) -> None:
    """Write an .orvw of n_frames with two beacons at the app's default beacon
    table (entries 1, 2: the board's pair plan at the core plan's conversion
    period, orvs_app_beacon_defaults), acquired by the core's plan for that table
    (Core.acquire_beacons: the frame sized by the lowest beacon), each beacon its
    own direction and phase (harmonics 1, 3, 5 of its square wave), deterministic
    noise; plan 1 in the header."""
    import numpy as np

    from orvs import config, dsp
    from orvs.windows import Frame, write_windows

    cfg = dsp.CoreConfig.default()
    period_ns = round(1e9 / cfg.adc_rate_sps)
    freqs = config.beacon_plan_hz("pair", config.channel_rate_hz(period_ns))
    table = dsp.BeaconTable((1, 2), tuple(freqs), config.beacon_plan("pair")[1])
    core = dsp.Core(cfg.replace(beacons=table))
    rng = np.random.default_rng(5)
    # per beacon: pair-sum amplitude [counts] and its (xm, ym)
    beacons = ((8e3, -0.3, 0.2, 0.4), (6e3, 0.35, -0.15, 1.9))

    def sample(ch: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
        v = np.full(ch.shape[0], 30000.0)
        for (a, xm, ym, ph), f in zip(beacons, freqs, strict=True):
            a3 = np.array([0, a * (1 + xm), a * (1 - xm), a * (1 + ym), a * (1 - ym)]) / 2
            amp = np.concatenate([a3, a3[1:] / cfg.stage_gain_ratio])[ch.astype(int)]
            # the square wave's harmonics 1, 3, 5 (those the fit models; the front
            # end's low-pass leaves little above): no aliased comb in the noise
            x = 2 * np.pi * f * (t_ns * 1e-9) + ph
            v += amp * (4 / np.pi) * (np.sin(x) + np.sin(3 * x) / 3 + np.sin(5 * x) / 5)
        v += rng.normal(0.0, 20.0, ch.shape[0])
        return np.clip(np.rint(v), 0, 65535).astype(np.uint16)

    frames = []
    t = 1_000_000_000
    for _ in range(n_frames):
        f, _m = core.acquire_beacons(sample, t)
        t = core.frame_end_ns + 7_000_000
        frames.append(Frame.from_core(f))
    write_windows(path, frames, plan=1)


QEMU_FRAMES = 24
QEMU_SATURATED = (5, 6, 13)
QEMU_TABLE_ID = 0x5EED
QEMU_THESIS_FRAMES = 12  # replay set 1: the thesis plan (X3 [X2] Y3 [Y2] per frame)
QEMU_THESIS_SATURATED = (3, 8)
QEMU_BEACON_FRAMES = 40  # replay set 2: two beacons (the default table, "bcn=2")


def _write_if_changed(path: Path, data: bytes) -> None:
    """Keep the mtime when the content is the same, so ninja has nothing to redo."""
    if path.is_file() and path.read_bytes() == data:
        return
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


@pytest.fixture(scope="session")
def arm_images(repo: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A cross build of both images, the QEMU twin with replay windows and a
    table, in its own dir build/stm32-test (never the Makefile's build/arm). The
    xdist workers share it under a lock: the first builds, the others find it up
    to date; the inputs are deterministic and rewritten only when they change."""
    tmp = tmp_path_factory.mktemp("arm")
    bdir = repo / "build" / "stm32-test"
    bdir.mkdir(parents=True, exist_ok=True)
    windows, table = bdir / "replay.orvw", bdir / "table.orvc"
    thesis = bdir / "replay_thesis.orvw"
    make_windows(tmp / "replay.orvw", QEMU_FRAMES, saturate=QEMU_SATURATED)
    make_windows(tmp / "replay_thesis.orvw", QEMU_THESIS_FRAMES, QEMU_THESIS_SATURATED, plan=0)
    beacons = bdir / "replay_beacons.orvw"
    make_windows_beacons(tmp / "replay_beacons.orvw", QEMU_BEACON_FRAMES)
    make_table(tmp / "table.orvc", QEMU_TABLE_ID)
    toolchain = repo / "orvs_fw" / "ports" / "stm32f4" / "toolchain-arm-none-eabi.cmake"
    cfg = [
        "cmake", "-S", str(repo / "orvs_fw"), "-B", str(bdir / "build"), "-G", "Ninja",
        "-DCMAKE_BUILD_TYPE=MinSizeRel", f"-DCMAKE_TOOLCHAIN_FILE={toolchain}",
        f"-DPython3_EXECUTABLE={sys.executable}",
        f"-DORVS_QEMU_WINDOWS={windows};{thesis};{beacons}",
        f"-DORVS_QEMU_TABLE={table}",
    ]  # fmt: skip
    with open(bdir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _write_if_changed(windows, (tmp / "replay.orvw").read_bytes())
        _write_if_changed(thesis, (tmp / "replay_thesis.orvw").read_bytes())
        _write_if_changed(beacons, (tmp / "replay_beacons.orvw").read_bytes())
        _write_if_changed(table, (tmp / "table.orvc").read_bytes())
        for cmd in (cfg, ["cmake", "--build", str(bdir / "build")]):
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    port = bdir / "build" / "ports" / "stm32f4"
    return {
        "windows": windows,
        "windows_thesis": thesis,
        "windows_beacons": beacons,
        "table": table,
        "elf": port / "orvs_fw.elf",
        "qemu_elf": port / "orvs_fw_qemu.elf",
        "stack_report": port / "orvs_fw_stack_report.txt",
        "size_report": port / "orvs_fw_size_report.txt",
    }
