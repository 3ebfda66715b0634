"""What the firmware costs on the M4, from its ARM code (``orvs fw bench``).

Each case runs frames through ``orvs_core_bench.elf`` (the core and the app as
the image links them, ``make arm``) in Unicorn (:mod:`orvs.fwtool.armcount`):
ARM instructions counted, M4 cycles from the per-class model stated there. The
frames come from the core's own plan (``orvs.dsp.Core.acquire`` with
:func:`orvs.fwtool.bench.test_signal`), back to back, so their sample times and
channels are the firmware's.

Per measurement: inside ``orvs_frame_acquired`` (the frame's scan, made when it
is complete) and ``orvs_process_frame`` (the core). Per loop iteration:
what the image's loop does with one frame besides acquiring it (the plan calls,
``orvs_app_on_frame`` = core + MAVLink packing, the 1 Hz tick).

As the image runs (:data:`IMAGE`, the port's ``main.c``/``adc_spi.c``): frames
are acquired by the timer-paced SPI driver while the previous frame is
processed (double buffer), so the rate is the acquisition rate (1 / frame
duration) and each frame's slot is its own acquisition time. Load = (loop
iteration + sampling interrupts) cycles x rate / f_cpu. The sampling cost per
conversion is the driver's (:data:`IMAGE` ``sampling_cycles_per_conversion``,
from its ISRs' instruction counts and the TRM's exception entry/exit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

MCU_HZ = 168e6
PLANS = {0: "thesis", 1: "simultaneous"}
ESTIMATORS = {0: "rectified", 1: "lockin"}


@dataclass(frozen=True)
class ImageSchedule:
    """How the image runs frames (orvs_fw/ports/stm32f4/src/main.c, adc_spi.c)."""

    pipelined: bool  # acquisition of frame n+1 overlaps processing of frame n
    slot_us: float  # fixed slot per frame when not pipelined (ORVS_LOOP_PERIOD_US)
    sampling_cycles_per_conversion: float  # CPU cycles the driver spends per conversion
    sampling_note: str


EXCEPTION_ENTRY_EXIT = 24  # cycles: 12 to enter, 12 to return (TRM 3.9.1, no FPU context)
SAMPLING_ISRS = ("TIM2_IRQHandler", "DMA2_Stream2_IRQHandler")


def sampling_cycles(image_elf: Path, conversions: int = 64) -> float:
    """CPU cycles per conversion of the image's DMA sampling (adc_spi.c), run in
    Unicorn on the image itself: orvs_adc_init on a 168 MHz clock (the
    peripherals mapped as plain memory, TIM2's counter made to move so the
    driver takes its timer path), a 4-channel segment started, then per
    conversion the TIM2 update handler (starts the 3-byte SPI transfer on DMA2)
    and the DMA2 stream 2 transfer-complete handler (stores the sample). Their
    instructions by the cycle model, plus two exception entries and returns."""
    import struct

    import unicorn

    from orvs.fwtool import armcount

    r = armcount.ArmRunner(image_elf)
    uc = r.uc
    uc.mem_map(0x4000_0000, 0x0008_0000)  # APB/AHB1 peripherals: plain memory
    uc.mem_map(0xE000_0000, 0x0010_0000)  # core peripherals (SysTick, DWT, NVIC, SCB)
    tim2_cnt = 0x4000_0024

    def moving(u: Any, _access: int, addr: int, _size: int, _v: int, _d: Any) -> None:
        u.mem_write(
            addr,
            struct.pack("<I", (int(struct.unpack("<I", u.mem_read(addr, 4))[0]) + 7) & 0xFFFFFFFF),
        )

    uc.hook_add(unicorn.UC_HOOK_MEM_READ, moving, begin=tim2_cnt, end=tim2_cnt + 3)
    scratch = r.sym("_ebss") + 0x100  # the unused RAM between .bss and the stack block
    clk, seg, frame = scratch, scratch + 0x40, scratch + 0x80
    uc.mem_write(
        clk, struct.pack("<5I4B", 168_000_000, 42_000_000, 84_000_000, 84_000_000, 0, 0, 0, 0, 0)
    )
    uc.mem_write(seg, struct.pack("<B4B3BII", 4, 1, 3, 2, 4, 0, 0, 0, 10_638, conversions))
    uc.mem_write(frame, bytes(16))
    r.call("orvs_timebase_init", (168_000_000,))
    r.call("orvs_adc_init", (clk,))
    r.call("orvs_adc_start", (seg, frame))
    cycles = 0
    for _ in range(conversions):
        for isr in SAMPLING_ISRS:
            cycles += r.call(isr).cycles + EXCEPTION_ENTRY_EXIT
    n = struct.unpack("<H", uc.mem_read(frame + 12, 2))[0]
    if n != conversions:
        from orvs.errors import OrvsError

        raise OrvsError(f"{image_elf}: the DMA sampling path stored {n} of {conversions} samples")
    return cycles / conversions


IMAGE = ImageSchedule(
    pipelined=True,
    slot_us=0.0,
    sampling_cycles_per_conversion=0.0,  # from the image: sampling_cycles()
    sampling_note="DMA per conversion: TIM2 update ISR starts the 3-byte SPI1 transfer "
    "on DMA2 streams 2/3, the RX stream's transfer-complete ISR stores the sample "
    "(both run in Unicorn on orvs_fw.elf, + 2 x 24 cycles exception entry/exit); "
    "the polled alternative waits 384 cycles per conversion for the 24 SPI clocks",
)


TIM2_HZ = 84_000_000  # TIM2's counter clock at 168 MHz (APB1 42 MHz, x2), clock.c


def image_period_ns(plan_period_ns: float) -> float:
    """The conversion period the image's DMA path really runs (adc_spi.c
    start_timer): the plan's rounded up to whole timer ticks, then to a multiple
    of the ticks that make a whole number of ns (21 at 84 MHz: 250 ns), so the
    sample times are exactly uniform. 10638 ns -> 10750 ns."""
    g = TIM2_HZ // math.gcd(TIM2_HZ, 1_000_000_000)
    ticks = math.ceil(plan_period_ns * TIM2_HZ / 1e9)
    ticks = -(-ticks // g) * g
    return ticks * 1e9 / TIM2_HZ


@dataclass
class CaseResult:
    name: str
    plan: int
    estimator: int
    frames: int
    meas_instr: float
    meas_cycles: float
    meas_no_art: float
    iter_instr: float
    iter_cycles: float
    conversions: float
    frame_us: float

    def row(self, sched: ImageSchedule) -> dict[str, Any]:
        rate = 1e6 / self.frame_us if sched.pipelined else 1e6 / sched.slot_us
        slot_us = self.frame_us if sched.pipelined else sched.slot_us
        sampling = self.conversions * sched.sampling_cycles_per_conversion
        per_frame = self.iter_cycles + sampling
        load = per_frame * rate / MCU_HZ * 100.0
        if sched.pipelined:
            # processing of frame n must end within frame n+1's acquisition;
            # the sampling interrupts run during that time too
            busy_us = per_frame / MCU_HZ * 1e6
        else:
            # acquisition and processing in sequence inside one slot
            busy_us = self.frame_us + self.iter_cycles / MCU_HZ * 1e6
        return {
            "case": self.name,
            "plan": PLANS[self.plan],
            "estimator": ESTIMATORS[self.estimator],
            "frames": self.frames,
            "arm_instructions_per_measurement": round(self.meas_instr),
            "m4_cycles_per_measurement": round(self.meas_cycles),
            "m4_cycles_per_measurement_no_art": round(self.meas_no_art),
            "arm_instructions_per_iteration": round(self.iter_instr),
            "m4_cycles_per_iteration": round(self.iter_cycles),
            "conversions_per_frame": round(self.conversions, 1),
            "sampling_cycles_per_frame": round(sampling),
            "frame_us": round(self.frame_us, 1),
            "rate_hz": round(rate, 2),
            "cpu_load_percent": round(load, 2),
            "slot_percent": round(100.0 * busy_us / slot_us, 2),
        }


def _frames(plan: int, estimator: int, n: int, *, signal: Callable[..., np.ndarray] | None = None,
            seed: int = 1) -> list[Any]:  # fmt: skip
    """n frames back to back through the core's plan; `signal(ch, t_ns, cfg, rng)`
    replaces the bench's test signal (beacon at 2 deg, -1 deg)."""
    from orvs import dsp, windows
    from orvs.fwtool import bench

    cfg = dsp.CoreConfig.default().replace(plan=plan, estimator=estimator)
    core = dsp.Core(cfg)
    rng = np.random.default_rng(seed)
    ax, ay = math.radians(2.0), math.radians(-1.0)

    def fn(ch: Any, t_ns: Any) -> np.ndarray:
        if signal is not None:
            return signal(ch, t_ns, cfg, rng)
        return bench.test_signal(ch, t_ns, ax, ay, cfg, rng)

    out, t0 = [], 1_000_000
    for _ in range(n):
        fr, _m = core.acquire(fn, t0)
        out.append(windows.Frame.from_core(fr))
        t0 = core.frame_end_ns
    return out


def _noise_only(ch: Any, t_ns: Any, cfg: Any, rng: np.random.Generator) -> np.ndarray:
    """No beacon in view: mid-scale plus the bench's noise."""
    from orvs.fwtool import bench

    v = bench.SIGNAL_MID + rng.normal(0.0, bench.SIGNAL_NOISE, np.shape(t_ns))
    out: np.ndarray = np.clip(np.rint(v), 0, 65535).astype(np.uint16)
    return out


def _saturating(ch: Any, t_ns: Any, cfg: Any, rng: np.random.Generator) -> np.ndarray:
    """Both axes saturate stage 3 (a beacon 12x brighter than the bench's): the
    thesis plan samples all four segments, X3 X2 Y3 Y2."""
    from orvs.fwtool import bench

    old = bench.SIGNAL_PAIR_AMP
    try:
        bench.SIGNAL_PAIR_AMP = 12.0 * old
        return bench.test_signal(ch, t_ns, math.radians(2.0), math.radians(-1.0), cfg, rng)
    finally:
        bench.SIGNAL_PAIR_AMP = old


# What one measurement costs in the core: the frame's scan and next-stage decision
# when the frame is complete (orvs_frame_acquired, the pipelined port calls it
# first), then orvs_process_frame.
MEASUREMENT_SCOPES = ("orvs_frame_acquired", "orvs_process_frame")


def run_case(runner: Any, name: str, plan: int, est: int, frames: list[Any],
             skip: int, take: int | None = None) -> CaseResult:  # fmt: skip
    """Init the app, run every frame in order; average the frames [skip:skip+take]."""
    from orvs.fwtool import armcount

    runner.call("orvs_bench_init", (est, plan))
    rows = []
    for f in frames:
        runner.write("g_bench_frame", armcount.frame_bytes(f))
        c = runner.call("orvs_bench_iteration", scopes=MEASUREMENT_SCOPES)
        m = [sum(c.scopes[s][i] for s in MEASUREMENT_SCOPES) for i in range(3)]
        rows.append((m[0], m[1], m[2], c.instructions, c.cycles, len(f.t_ns), f.t_ns[-1] / 1e3))
    sel = rows[skip : (skip + take) if take else None]
    a = np.asarray(sel, dtype=float).mean(axis=0)
    # frame duration as the image acquires it: its conversions at the driver's
    # period (the plan's, rounded as adc_spi.c does), back to back
    plan_period_ns = float(np.median(np.diff(frames[0].t_ns)))
    conv = float(np.mean([len(f.t_ns) for f in frames[skip:]]))
    dur = conv * image_period_ns(plan_period_ns) / 1e3
    return CaseResult(name, plan, est, len(sel), a[0], a[1], a[2], a[3], a[4], a[5], dur)


# Several beacons (core/README.md, "Several beacons"): the plan locked to the
# simultaneous plan's per-channel rate, beacon b at fs_ch / M_b, the divisors M_b
# from hardware/frontend.toml [beacon_plans] (one beacon: the pair's first).
OUTPUT_HZ = 50.0  # the output rate for several beacons
BEACON_COUNTS = {1: "pair", 2: "pair", 4: "quad"}  # beacons -> [beacon_plans] entry
MULTI_FRAMES = 40  # frames per beacon count: the tracker converges, then steady state
MULTI_STEADY = 12  # the last frames averaged (the fit's factorisation no longer rebuilt)


def multi_divisors(n: int) -> tuple[int, ...]:
    """The divisors M_b of n beacons from the board file's [beacon_plans]
    (orvs.config.beacon_plan), the first n of the plan BEACON_COUNTS names."""
    from orvs import config

    name = BEACON_COUNTS[n]
    try:
        div, _tol = config.beacon_plan(name)
    except AttributeError:  # an orvs.config without the accessor: the raw key
        entry = config.load_frontend().get("beacon_plans", {}).get(name, {})
        div = tuple(int(m) for m in entry.get("divisor", _DIVISORS_FALLBACK[name]))
    return tuple(div[:n])


_DIVISORS_FALLBACK = {"pair": (48, 24), "quad": (48, 24, 12, 6)}  # README "Several beacons"


def _beacons_signal(freqs: list[float], seed: int = 3) -> Callable[..., np.ndarray]:
    """test_signal's square waves, one per beacon at freqs [Hz] (+50 ppm, its own
    phase and direction), their sum within stage 3 (SIGNAL_PAIR_AMP shared)."""
    from orvs.channels import channel_map
    from orvs.fwtool import bench

    dirs = [(2.0, -1.0), (-5.0, 3.0), (6.0, -4.0), (-3.0, -6.0)]
    cm = channel_map()

    def fn(ch: Any, t_ns: Any, cfg: Any, rng: np.random.Generator) -> np.ndarray:
        ch = np.asarray(ch)
        t = np.asarray(t_ns, dtype=float) * 1e-9
        k = float(cfg.focal_length_m) / float(cfg.detector_half_m)
        v = bench.SIGNAL_MID + rng.normal(0.0, bench.SIGNAL_NOISE, t.shape)
        gain = np.where(cm.stage[ch] == 3, 1.0, 1.0 / float(cfg.stage_gain_ratio))
        for b, f in enumerate(freqs):
            ax, ay = (math.radians(d) for d in dirs[b])
            u = np.array([math.tan(ax) * k, math.tan(ay) * k])
            sq = np.where(np.sin(2 * np.pi * f * (1 + 5e-5) * t + 0.7 * b) >= 0.0, 1.0, -1.0)
            share = np.where(cm.which[ch] == 0, (1 + u[cm.axis[ch]]) / 2, (1 - u[cm.axis[ch]]) / 2)
            v = v + bench.SIGNAL_PAIR_AMP / len(freqs) * share * gain * sq
        out: np.ndarray = np.clip(np.rint(v), 0, 65535).astype(np.uint16)
        return out

    return fn


def _beacon_frames(freqs: list[float], n: int, windows: int) -> tuple[list[Any], Any]:
    """n frames back to back through the core's plan with a beacon table at freqs
    (ids 1..), the frame sized by the lowest (orvs.dsp.Core.acquire_beacons)."""
    from orvs import dsp
    from orvs import windows as win

    table = dsp.BeaconTable(tuple(range(1, len(freqs) + 1)), tuple(freqs))
    cfg = dsp.CoreConfig.default().replace(beacons=table, windows_averaged=windows)
    core = dsp.Core(cfg)
    rng = np.random.default_rng(3)
    sig = _beacons_signal(freqs)
    out, t0 = [], 1_000_000
    for _ in range(n):
        fr, _m = core.acquire_beacons(lambda ch, t: sig(ch, t, cfg, rng), t0)
        out.append(win.Frame.from_core(fr))
        t0 = core.frame_end_ns
    return out, cfg


def bench_multi(runner: Any, sched: ImageSchedule, app_cycles_per_frame: float
                ) -> list[dict[str, Any]]:  # fmt: skip
    """Per beacon count (1, 2, 4): ARM instructions and M4 cycles per frame of the
    several-beacon measurement loop (``orvs_bench_beacons_iteration`` =
    orvs_frame_acquired + orvs_process_frame_beacons with a beacon table of the
    locked plan, cfg.windows_averaged frames per 50 Hz output) on frames
    acquired through the core's plan with that table (the frame spans two
    periods of the lowest beacon). Steady state: the mean of the last
    MULTI_STEADY of MULTI_FRAMES frames, after the tracker settled (the fit's
    factorisation rebuilt only while it does: ``rebuilds_in_steady`` counts them);
    ``worst_frame_*``: the costliest frame, a rebuild. Load as the image runs:
    (loop + the sampling interrupts + the app's per-frame work measured on the
    single-beacon case, app_cycles_per_frame) x frame rate / f_cpu."""
    from orvs import dsp
    from orvs.fwtool import armcount

    probe = _frames(1, 1, 1)[0]
    t = np.asarray(probe.t_ns)[np.asarray(probe.channel) == 1]
    fs_ch = 1e9 / float(t[1] - t[0])  # the simultaneous plan's per-channel rate
    rows = []
    for nb in BEACON_COUNTS:
        freqs = [fs_ch / m for m in multi_divisors(nb)]
        plan_ns = 1e9 / dsp.CoreConfig.default().adc_rate_sps
        frames, _cfg = _beacon_frames(freqs, 1, 1)
        conv = len(frames[0].t_ns)
        frame_us = conv * image_period_ns(plan_ns) / 1e3
        rate = 1e6 / frame_us
        windows = max(1, int(rate // OUTPUT_HZ))
        frames, _cfg = _beacon_frames(freqs, MULTI_FRAMES, windows)
        fr32 = np.zeros(4, dtype="<f4")
        fr32[:nb] = freqs
        runner.write("g_bench_freqs", fr32.tobytes())
        runner.call("orvs_bench_beacons_init", (nb, windows))
        ins, cyc, reb, outs = [], [], [], []
        for f in frames:
            runner.write("g_bench_frame", armcount.frame_bytes(f))
            c = runner.call("orvs_bench_beacons_iteration")
            ins.append(c.instructions)
            cyc.append(c.cycles)
            reb.append(runner.read_u32("g_bench_bytes"))
            outs.append(runner.read_u32("g_bench_meas"))
        i = float(np.mean(ins[-MULTI_STEADY:]))
        cy = float(np.mean(cyc[-MULTI_STEADY:]))
        sampling = conv * sched.sampling_cycles_per_conversion
        per_frame = cy + sampling + app_cycles_per_frame
        load = per_frame * rate / MCU_HZ * 100.0
        rows.append(
            {
                "beacons": nb,
                "plan": "simultaneous",
                "estimator": "lockin_multi",
                "divisors": list(multi_divisors(nb)),
                "frequencies_hz": [round(float(x), 2) for x in freqs],
                "conversions_per_frame": conv,
                "frame_us": round(frame_us, 1),
                "rate_hz": round(rate, 2),
                "windows_averaged": windows,
                "output_hz": round(rate / windows, 2),
                "arm_instructions_per_frame": round(i),
                "m4_cycles_per_frame": round(cy),
                "arm_instructions_per_measurement": round(i * windows / nb),
                "arm_instructions_per_output": round(i * windows),
                "worst_frame_arm_instructions": int(max(ins)),
                "worst_frame_slot_percent": round(
                    100.0 * (max(cyc) + sampling + app_cycles_per_frame) / MCU_HZ * rate, 2
                ),
                "rebuilds_in_steady": int(reb[-1] - reb[-MULTI_STEADY - 1]),
                "rebuilds_total": int(reb[-1]),
                "measurements": int(sum(outs)),
                "sampling_cycles_per_frame": round(sampling),
                "app_cycles_per_frame": round(app_cycles_per_frame),
                "cpu_load_percent": round(load, 2),
            }
        )
    return rows


def bench_arm(elf: Path, frames: int = 12, progress: Callable[[], None] | None = None
              ) -> dict[str, Any]:  # fmt: skip
    """Every plan x estimator (steady state: the frames after the first two), and
    the cases: an acquisition frame (the lock-in's first), a no-beacon frame and
    the thesis plan with both axes saturated. Returns the JSON object's ARM part."""
    import dataclasses

    from orvs.fwtool import armcount

    global IMAGE
    image_elf = elf.with_name("orvs_fw.elf")
    if image_elf.is_file():
        IMAGE = dataclasses.replace(
            IMAGE, sampling_cycles_per_conversion=sampling_cycles(image_elf)
        )
    runner = armcount.ArmRunner(elf)
    results, cases = [], []
    for plan in PLANS:
        for est in ESTIMATORS:
            fr = _frames(plan, est, frames + 2)
            r = run_case(runner, "steady", plan, est, fr, skip=2)
            results.append(r.row(IMAGE))
            if est == 1:
                a = run_case(runner, "acquisition", plan, est, fr[:1], skip=0)
                cases.append(a.row(IMAGE))
            if progress:
                progress()
    for est in ESTIMATORS:
        dark = _frames(1, est, 4, signal=_noise_only)
        cases.append(run_case(runner, "no_beacon", 1, est, dark, skip=1).row(IMAGE))
        sat = _frames(0, est, 4, signal=_saturating)
        cases.append(run_case(runner, "saturated", 0, est, sat, skip=1).row(IMAGE))
        if progress:
            progress()
    sim = next(r for r in results if r["plan"] == "simultaneous" and r["estimator"] == "lockin")
    # the app's own work per frame besides the core (plan calls, packing, tick),
    # from the single-beacon case: what the several-beacon loop adds it to
    app = sim["m4_cycles_per_iteration"] - sim["m4_cycles_per_measurement"]
    beacons = bench_multi(runner, IMAGE, float(app))
    worst = max((*results, *cases), key=lambda r: r["slot_percent"])
    return {
        "results": results,
        "cases": cases,
        "beacons": beacons,
        "worst_case_slot_percent": worst["slot_percent"],
        "worst_case": f"{worst['case']} {worst['plan']}/{worst['estimator']}",
        "image_schedule": {
            "pipelined": IMAGE.pipelined,
            "slot_us": None if IMAGE.pipelined else IMAGE.slot_us,
            "sampling_cycles_per_conversion": IMAGE.sampling_cycles_per_conversion,
            "sampling": IMAGE.sampling_note,
        },
        "cycle_model": {
            "classes": armcount.CYCLES,
            "taken_branch_refill": armcount.BRANCH_REFILL,
            "flash_wait_states": armcount.FLASH_WAIT_STATES,
            "art": "prefetch + instruction cache assumed to hide the wait states "
            "(m4_cycles_*); *_no_art: every taken branch and literal load pays them",
        },
        "bench_elf": str(elf),
    }
